//! The bytes of a model file, laid out as the table in [`super`] says:
//! [`encode`] and [`decode`].

use super::{
    check_content, crc64, ModelFile, ModelFileError, Result, HEADER_LEN, MAGIC, MAX_FRAME_INDEX,
    MAX_PARAMS_TEXT, MAX_PIXELS, TRAILER_LEN, VERSION,
};
use crate::layout::Model;
use crate::params::{Params, MAX_K, PARAM_NAMES};

// ---------------------------------------------------------------- encode

fn params_text(params: &Params) -> String {
    params
        .entries()
        .iter()
        .map(|(n, v)| format!("{n}={v}\n"))
        .collect()
}

/// The bytes of a model file. Writes whatever `file` holds; a file that
/// fails [`ModelFile::check`] does not decode.
pub fn encode(file: &ModelFile) -> Vec<u8> {
    let text = params_text(&file.params);
    let m = &file.model;
    let cap = HEADER_LEN + text.len() + 4 * (m.protos.len() + m.weights.len()) + TRAILER_LEN;
    let mut out = Vec::with_capacity(cap);
    out.extend_from_slice(&MAGIC);
    out.extend_from_slice(&VERSION.to_le_bytes());
    out.extend_from_slice(&file.width.to_le_bytes());
    out.extend_from_slice(&file.height.to_le_bytes());
    out.extend_from_slice(&(m.k as u32).to_le_bytes());
    out.extend_from_slice(&file.frame_index.to_le_bytes());
    out.extend_from_slice(&(text.len() as u32).to_le_bytes());
    out.extend_from_slice(&0u32.to_le_bytes());
    let header_crc = crc64(&out);
    out.extend_from_slice(&header_crc.to_le_bytes());
    out.extend_from_slice(text.as_bytes());
    for p in &m.protos {
        out.extend_from_slice(&p.to_le_bytes());
    }
    for w in &m.weights {
        out.extend_from_slice(&w.to_bits().to_le_bytes());
    }
    let file_crc = crc64(&out);
    out.extend_from_slice(&file_crc.to_le_bytes());
    out
}

// ---------------------------------------------------------------- decode

fn u32_at(b: &[u8], at: usize) -> u32 {
    let mut w = [0u8; 4];
    w.copy_from_slice(&b[at..at + 4]);
    u32::from_le_bytes(w)
}

fn u64_at(b: &[u8], at: usize) -> u64 {
    let mut w = [0u8; 8];
    w.copy_from_slice(&b[at..at + 8]);
    u64::from_le_bytes(w)
}

/// What the fixed header says, once magic, version and header checksum
/// have passed and the sizes are within bounds.
pub(super) struct Header {
    width: u32,
    height: u32,
    k: u32,
    frame_index: u64,
    params_len: usize,
    npix: usize,
}

fn truncated(expected: usize, got: usize) -> ModelFileError {
    ModelFileError::Truncated {
        expected: expected as u64,
        got: got as u64,
    }
}

pub(super) fn decode_header(bytes: &[u8]) -> Result<Header> {
    let got = bytes.len();
    if got < MAGIC.len() {
        return Err(truncated(HEADER_LEN + TRAILER_LEN, got));
    }
    if bytes[..8] != MAGIC {
        let mut found = [0u8; 8];
        found.copy_from_slice(&bytes[..8]);
        return Err(ModelFileError::BadMagic { found });
    }
    if got < 12 {
        return Err(truncated(HEADER_LEN + TRAILER_LEN, got));
    }
    let version = u32_at(bytes, 8);
    if version != VERSION {
        return Err(ModelFileError::UnsupportedVersion {
            found: version,
            supported: VERSION,
        });
    }
    if got < HEADER_LEN {
        return Err(truncated(HEADER_LEN + TRAILER_LEN, got));
    }
    let stored = u64_at(bytes, 40);
    let computed = crc64(&bytes[..40]);
    if stored != computed {
        return Err(ModelFileError::Checksum {
            region: "header",
            stored,
            computed,
        });
    }
    let (width, height, k) = (u32_at(bytes, 12), u32_at(bytes, 16), u32_at(bytes, 20));
    let frame_index = u64_at(bytes, 24);
    let params_len = u32_at(bytes, 32);
    let flags = u32_at(bytes, 36);
    let corrupt = |s: String| Err(ModelFileError::Corrupt(s));
    if flags != 0 {
        return corrupt(format!("reserved flags {flags:#x} are not 0"));
    }
    if width == 0 || height == 0 {
        return corrupt(format!("frame size {width}x{height}"));
    }
    if frame_index > MAX_FRAME_INDEX {
        return corrupt(format!(
            "frame counter {frame_index} is over {MAX_FRAME_INDEX}"
        ));
    }
    let npix = u64::from(width) * u64::from(height);
    if npix > MAX_PIXELS {
        return corrupt(format!("{width}x{height} is over {MAX_PIXELS} pixels"));
    }
    if k == 0 || k > MAX_K {
        return corrupt(format!("k = {k} is outside 1..={MAX_K}"));
    }
    if params_len > MAX_PARAMS_TEXT {
        return corrupt(format!(
            "parameter text of {params_len} bytes, over {MAX_PARAMS_TEXT}"
        ));
    }
    // Bounded above by 48 + 64 Ki + 8·16·2^31 + 8 < 2^39: no overflow in u64.
    let total =
        HEADER_LEN as u64 + u64::from(params_len) + 8 * u64::from(k) * npix + TRAILER_LEN as u64;
    if (got as u64) < total {
        return Err(ModelFileError::Truncated {
            expected: total,
            got: got as u64,
        });
    }
    if got as u64 > total {
        return corrupt(format!(
            "{} bytes after the end of the model",
            got as u64 - total
        ));
    }
    // `total` fits in memory (it is `bytes.len()`), so these do too.
    Ok(Header {
        width,
        height,
        k,
        frame_index,
        params_len: params_len as usize,
        npix: npix as usize,
    })
}

fn decode_params(text: &[u8]) -> Result<Params> {
    let corrupt = |s: String| ModelFileError::Corrupt(s);
    let text = std::str::from_utf8(text)
        .map_err(|e| corrupt(format!("parameter text is not UTF-8: {e}")))?;
    let mut params = Params::default();
    let mut seen = [false; PARAM_NAMES.len()];
    for line in text.lines() {
        let (name, value) = line
            .split_once('=')
            .ok_or_else(|| corrupt(format!("parameter line `{line}` has no `=`")))?;
        let i = PARAM_NAMES
            .iter()
            .position(|n| *n == name)
            .ok_or_else(|| corrupt(format!("unknown parameter `{name}`")))?;
        if seen[i] {
            return Err(corrupt(format!("parameter `{name}` appears twice")));
        }
        seen[i] = true;
        params
            .set(name, value)
            .map_err(|e| corrupt(e.to_string()))?;
    }
    // Files written before the output calibration existed lack its two
    // names: their streams reported the raw p, so the map stays off.
    for (name, off) in [("calibration_a", "1"), ("calibration_b", "0")] {
        if let Some(i) = PARAM_NAMES.iter().position(|n| *n == name) {
            if !seen[i] {
                seen[i] = true;
                params.set(name, off).map_err(|e| corrupt(e.to_string()))?;
            }
        }
    }
    if let Some(i) = seen.iter().position(|s| !s) {
        return Err(corrupt(format!(
            "parameter `{}` is missing",
            PARAM_NAMES[i]
        )));
    }
    params.validate().map_err(|e| corrupt(e.to_string()))?;
    Ok(params)
}

/// Parses and checks a model file's bytes. Never panics and never
/// allocates more than the input's size, whatever the bytes.
pub fn decode(bytes: &[u8]) -> Result<ModelFile> {
    let h = decode_header(bytes)?;
    let body = bytes.len() - TRAILER_LEN;
    let stored = u64_at(bytes, body);
    let computed = crc64(&bytes[..body]);
    if stored != computed {
        return Err(ModelFileError::Checksum {
            region: "file",
            stored,
            computed,
        });
    }
    let text_end = HEADER_LEN + h.params_len;
    let params = decode_params(&bytes[HEADER_LEN..text_end])?;
    if params.k != h.k {
        return Err(ModelFileError::Corrupt(format!(
            "header k = {} but parameter k = {}",
            h.k, params.k
        )));
    }
    let n = h.npix * h.k as usize;
    let payload = &bytes[text_end..body];
    let (pb, wb) = payload
        .split_at_checked(4 * n)
        .ok_or_else(|| ModelFileError::Corrupt("payload shorter than its header says".into()))?;
    let protos = pb
        .chunks_exact(4)
        .map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect();
    let weights = wb
        .chunks_exact(4)
        .map(|c| f32::from_bits(u32::from_le_bytes([c[0], c[1], c[2], c[3]])))
        .collect();
    let model = Model {
        npix: h.npix,
        k: h.k as usize,
        protos,
        weights,
    };
    check_content(&model).map_err(ModelFileError::Corrupt)?;
    Ok(ModelFile {
        width: h.width,
        height: h.height,
        frame_index: h.frame_index,
        params,
        model,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn small() -> ModelFile {
        let params = Params {
            k: 3,
            ..Params::default()
        };
        let npix = 4 * 2;
        let n = npix * 3;
        ModelFile {
            width: 4,
            height: 2,
            frame_index: 77,
            params,
            model: Model {
                npix,
                k: 3,
                protos: (0..n as u32)
                    .map(|i| {
                        if i % 3 == 0 {
                            0
                        } else {
                            0xFF00_0000 | (i * 0x0103)
                        }
                    })
                    .collect(),
                weights: (0..n).map(|i| i as f32 / n as f32).collect(),
            },
        }
    }

    /// A frame counter past 2⁶³ − 1 can only be damage (it would wrap the
    /// stream's counter): refused as corrupt, with the header checksum
    /// intact.
    #[test]
    fn a_frame_counter_out_of_range_is_refused() {
        let mut file = small();
        file.frame_index = MAX_FRAME_INDEX;
        assert!(decode(&encode(&file)).is_ok());
        file.frame_index = MAX_FRAME_INDEX + 1;
        let e = decode(&encode(&file)).err().map(|e| e.to_string());
        assert!(
            e.as_deref().is_some_and(|m| m.contains("frame counter")),
            "{e:?}"
        );
    }

    #[test]
    fn round_trip() {
        let f = small();
        assert!(f.check().is_ok());
        let bytes = encode(&f);
        let g = decode(&bytes);
        assert!(matches!(g, Ok(ref g) if *g == f), "{g:?}");
    }

    #[test]
    fn every_truncation_fails() {
        let bytes = encode(&small());
        for n in 0..bytes.len() {
            let r = decode(&bytes[..n]);
            assert!(
                matches!(r, Err(ModelFileError::Truncated { .. })),
                "length {n}: {r:?}"
            );
        }
    }

    #[test]
    fn every_flipped_bit_fails() {
        let bytes = encode(&small());
        for i in 0..bytes.len() {
            for bit in 0..8 {
                let mut b = bytes.clone();
                b[i] ^= 1 << bit;
                assert!(decode(&b).is_err(), "byte {i} bit {bit}");
            }
        }
    }

    #[test]
    fn hostile_sizes_are_refused_before_allocation() {
        let mut bytes = encode(&small());
        bytes[12..16].copy_from_slice(&u32::MAX.to_le_bytes());
        bytes[16..20].copy_from_slice(&2u32.to_le_bytes());
        bytes[20..24].copy_from_slice(&16u32.to_le_bytes());
        let crc = crc64(&bytes[..40]);
        bytes[40..48].copy_from_slice(&crc.to_le_bytes());
        // u32::MAX·2 pixels exceed MAX_PIXELS.
        assert!(matches!(decode(&bytes), Err(ModelFileError::Corrupt(_))));
        bytes[12..16].copy_from_slice(&40_000u32.to_le_bytes());
        bytes[16..20].copy_from_slice(&40_000u32.to_le_bytes());
        let crc = crc64(&bytes[..40]);
        bytes[40..48].copy_from_slice(&crc.to_le_bytes());
        assert!(matches!(
            decode(&bytes),
            Err(ModelFileError::Truncated { expected, .. }) if expected > 1 << 34
        ));
    }
}
