//! The CRC-64/XZ checksum that guards a model file's header and body.

/// CRC-64/XZ (ECMA-182 polynomial, reflected, init and final xor all ones).
const CRC64_POLY: u64 = 0xC96C_5795_D787_0F42;

const CRC64_TABLE: [u64; 256] = {
    let mut t = [0u64; 256];
    let mut i = 0;
    while i < 256 {
        let mut c = i as u64;
        let mut b = 0;
        while b < 8 {
            c = if c & 1 == 1 {
                (c >> 1) ^ CRC64_POLY
            } else {
                c >> 1
            };
            b += 1;
        }
        t[i] = c;
        i += 1;
    }
    t
};

/// CRC-64/XZ of `bytes` (check value of `b"123456789"`:
/// `0x995d_c9bb_df19_39fa`).
pub fn crc64(bytes: &[u8]) -> u64 {
    !bytes.iter().fold(!0u64, |c, &b| {
        CRC64_TABLE[((c ^ u64::from(b)) & 0xFF) as usize] ^ (c >> 8)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc64_check_value() {
        assert_eq!(crc64(b"123456789"), 0x995D_C9BB_DF19_39FA);
        assert_eq!(crc64(b""), 0);
    }
}
