//! The model and its layout on the device: what a stream keeps per pixel,
//! how [`Stream::model`](crate::Stream::model) and model files see it, and
//! where each prototype lies in the device's buffers.
//!
//! - frames and prototypes are packed RGBA8 in a `u32` (R in the low byte);
//!   a prototype's alpha byte is 255 when the slot is occupied, 0 when empty;
//! - a [`Model`] is prototype-major: slot `i` of pixel `p` at `i * npix + p`;
//!   the device splits the slots in two halves, each prototype-major within
//!   32-pixel blocks ([`model_index`]);
//! - the classification aux byte holds the winner index (bits 0..4), the
//!   active flag (bit 6) and "has a prototype" (bit 7).

/// Alpha byte of an occupied prototype slot.
pub const OCCUPIED: u32 = 0xFF00_0000;
/// Aux bit: the net has at least one prototype (the winner index is valid).
pub const AUX_HAS: u8 = 0x80;
/// Aux bit: the net is active (best activation ≥ θ_act).
pub const AUX_ACTIVE: u8 = 0x40;
/// Aux mask of the winner index.
pub const AUX_INDEX: u8 = 0x1F;

/// p(obstacle) reported for a known (masked) pixel: outside [0, 1], so a
/// planner can tell "robot" from "free" and from "unknown obstacle".
pub const KNOWN: f32 = -1.0;

/// One pixel model: k prototypes and weights per pixel, prototype-major.
#[derive(Clone, Debug, PartialEq)]
pub struct Model {
    /// Number of pixels.
    pub npix: usize,
    /// Prototypes per pixel.
    pub k: usize,
    /// Packed RGBA8 prototypes, `k * npix`, alpha 0 = empty slot.
    pub protos: Vec<u32>,
    /// Weights w_i = p(b | v_i), `k * npix`.
    pub weights: Vec<f32>,
}

impl Model {
    /// An empty model: every slot free, every weight 0.
    pub fn empty(npix: usize, k: usize) -> Self {
        Model {
            npix,
            k,
            protos: vec![0; npix * k],
            weights: vec![0.0; npix * k],
        }
    }
}

/// Where prototype (or weight) `i` of pixel `p` lies in the device's model
/// buffers, `k` prototypes for each of `n` pixels: the first `ceil(k/2)`
/// slots of every pixel, then the rest, each half prototype-major within
/// blocks of 32 pixels (glsl/common.glsl `model_index`). A bijection onto
/// `0..k·ceil(n/32)·32`.
pub fn model_index(i: usize, p: usize, k: usize, n: usize) -> usize {
    let (h, b, blocks) = (k.div_ceil(2), p >> 5, n.div_ceil(32));
    let block = if i < h {
        b * h + i
    } else {
        blocks * h + b * (k - h) + (i - h)
    };
    block * 32 + (p & 31)
}

/// The model in the device's layout: `k·ceil(n/32)·32` words, prototypes
/// or weights (as bits), every padding word 0.
pub fn to_device(words: &[u32], k: usize, n: usize) -> Vec<u32> {
    let mut dev = vec![0u32; k * n.next_multiple_of(32)];
    for (j, &word) in words.iter().enumerate().take(k * n) {
        dev[model_index(j / n, j % n, k, n)] = word;
    }
    dev
}

/// The inverse of [`to_device`]: prototype-major words of `n` pixels.
pub fn from_device(dev: &[u32], k: usize, n: usize) -> Vec<u32> {
    (0..k)
        .flat_map(|i| (0..n).map(move |p| dev.get(model_index(i, p, k, n)).copied().unwrap_or(0)))
        .collect()
}

/// The slots-in-use buffer of a model: per pixel, 1 + its highest occupied
/// slot (0 for none), one byte each, padded to whole words.
pub fn slots_in_use(model: &Model) -> Vec<u8> {
    let n = model.npix;
    let mut out = vec![0u8; n.next_multiple_of(4)];
    for (p, o) in out.iter_mut().enumerate().take(n) {
        let used = (0..model.k)
            .rev()
            .find(|&i| model.protos[i * n + p] & OCCUPIED != 0);
        // k is at most MAX_K = 16 (Params::validate): the count fits a byte.
        *o = used.map_or(0, |i| i as u8 + 1);
    }
    out
}

/// Little-endian bytes as `u32` words.
pub fn words(bytes: &[u8]) -> Vec<u32> {
    bytes
        .chunks_exact(4)
        .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect()
}

/// `u32` words as little-endian bytes.
pub fn bytes(words: &[u32]) -> Vec<u8> {
    words.iter().flat_map(|w| w.to_le_bytes()).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn model_index_is_a_bijection_onto_the_buffer() {
        for k in [1usize, 2, 3, 10, 16] {
            for n in [1usize, 31, 32, 33, 100, 1000] {
                let len = k * n.next_multiple_of(32);
                let mut seen = vec![false; len];
                for i in 0..k {
                    for p in 0..n {
                        let j = model_index(i, p, k, n);
                        assert!(
                            j < len && !seen[j],
                            "k {k}, n {n}: slot {i} of pixel {p} at {j}"
                        );
                        seen[j] = true;
                    }
                }
                // The first half of a block's slots is contiguous.
                let h = k.div_ceil(2);
                assert_eq!(model_index(h - 1, 0, k, n), (h - 1) * 32);
                let words: Vec<u32> = (0..(k * n) as u32).collect();
                assert_eq!(from_device(&to_device(&words, k, n), k, n), words);
            }
        }
    }
}
