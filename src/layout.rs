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

/// Model buffers a stream binds at most, per model array (prototypes,
/// weights): the size of the descriptor arrays of glsl/common.glsl
/// (`MODEL_CHUNKS`).
pub const MODEL_CHUNKS: usize = 8;

/// How the model's slots are split over device buffers (chunks), each
/// within the device's maxStorageBufferRange and maxTexelBufferElements.
///
/// The slots form groups of `per` slots (the last group may have fewer),
/// each group prototype-major within 32-pixel blocks. Where the whole
/// model fits one buffer there are two groups, the halves of
/// [`model_index`], in that one buffer (`buffers == 1`): today's layout.
/// Otherwise every group is a buffer of its own, from block 0.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ModelChunks {
    /// Prototypes per pixel.
    pub k: usize,
    /// Pixels.
    pub npix: usize,
    /// Slots per group (all but the last).
    pub per: usize,
    /// Groups of slots.
    pub groups: usize,
    /// Buffers: 1 (both groups in it) or `groups`.
    pub buffers: usize,
}

impl ModelChunks {
    /// The split of a model of `k` slots for `npix` pixels into buffers of
    /// at most `max_bytes` bytes and `max_texels` one-word texels, or why
    /// there is none.
    pub fn new(k: usize, npix: usize, max_bytes: u64, max_texels: u64) -> Result<Self, String> {
        let words = npix.next_multiple_of(32) as u64;
        let one = ModelChunks {
            k,
            npix,
            per: k.div_ceil(2),
            groups: 2,
            buffers: 1,
        };
        if 4 * k as u64 * words <= max_bytes && k as u64 * words <= max_texels {
            return Ok(one);
        }
        let fit = (max_bytes / (4 * words)).min(max_texels / words) as usize;
        // What the model needs and what the device's buffers hold, in MiB.
        let need = format!(
            "the model's prototypes take {} MiB (and its weights as much) in buffers of at \
             most {} MiB (the device's maxStorageBufferRange and maxTexelBufferElements)",
            mib(4 * k as u64 * words),
            mib(max_bytes.min(4 * max_texels))
        );
        if fit == 0 {
            return Err(format!(
                "{need}, and one prototype of every pixel takes {} MiB",
                mib(4 * words)
            ));
        }
        let groups = k.div_ceil(fit);
        if groups > MODEL_CHUNKS {
            return Err(format!(
                "{need} that hold {fit} of the {k} slots each: {groups} buffers, more than \
                 the {MODEL_CHUNKS} a stream binds"
            ));
        }
        let per = k.div_ceil(groups);
        Ok(ModelChunks {
            per,
            groups: k.div_ceil(per),
            buffers: k.div_ceil(per),
            ..one
        })
    }

    /// Slots of group `g`.
    pub fn slots(&self, g: usize) -> usize {
        if g + 1 < self.groups {
            self.per
        } else {
            self.k - (self.groups - 1) * self.per
        }
    }

    /// The first block of the last group in its buffer: after the first
    /// half where both share one buffer.
    pub fn last_base(&self) -> usize {
        if self.buffers == 1 {
            self.npix.div_ceil(32) * self.per
        } else {
            0
        }
    }

    /// `u32` words of buffer `j`.
    pub fn words(&self, j: usize) -> usize {
        let slots = if self.buffers == 1 {
            self.k
        } else {
            self.slots(j)
        };
        slots * self.npix.next_multiple_of(32)
    }

    /// (buffer, word) of slot `i` of pixel `p` (glsl/common.glsl
    /// `model_block`). With one buffer the word is [`model_index`]'s.
    pub fn locate(&self, i: usize, p: usize) -> (usize, usize) {
        let g = i / self.per;
        let base = if g + 1 < self.groups {
            0
        } else {
            self.last_base()
        };
        let block = base + (p >> 5) * self.slots(g) + (i - g * self.per);
        let buffer = if self.buffers == 1 { 0 } else { g };
        (buffer, block * 32 + (p & 31))
    }

    /// The shaders' multiplier for the group of a slot without division:
    /// `(i * mul) >> 8 == i / per` for every slot `i < 16` (`per <= 8`).
    pub fn mul(&self) -> u32 {
        256u32.div_ceil(self.per as u32)
    }
}

/// Why a stream of `need` device bytes (`width` x `height` at `k`) does
/// not fit the device's memory `heaps` (size, device-local): over the
/// largest device-local heap, or the largest heap if none is.
pub(crate) fn memory_refusal(
    width: u32,
    height: u32,
    k: u64,
    need: u64,
    heaps: &[(u64, bool)],
) -> Option<String> {
    let local = heaps.iter().filter(|h| h.1).map(|h| h.0).max();
    let heap = local.unwrap_or_else(|| heaps.iter().map(|h| h.0).max().unwrap_or(0));
    (need > heap).then(|| {
        format!(
            "{width}x{height} at k = {k} needs {} MiB of device memory; the device has {} MiB",
            mib(need),
            heap >> 20
        )
    })
}

fn mib(bytes: u64) -> u64 {
    bytes.div_ceil(1 << 20)
}

/// The model in the device's layout, one `Vec` per buffer of `chunks`:
/// prototypes or weights (as bits), every padding word 0.
pub fn to_device(words: &[u32], chunks: &ModelChunks) -> Vec<Vec<u32>> {
    let n = chunks.npix;
    let mut dev: Vec<Vec<u32>> = (0..chunks.buffers)
        .map(|j| vec![0u32; chunks.words(j)])
        .collect();
    for (j, &word) in words.iter().enumerate().take(chunks.k * n) {
        let (b, w) = chunks.locate(j / n, j % n);
        dev[b][w] = word;
    }
    dev
}

/// The inverse of [`to_device`]: prototype-major words of the pixels.
pub fn from_device(dev: &[Vec<u32>], chunks: &ModelChunks) -> Vec<u32> {
    let n = chunks.npix;
    (0..chunks.k)
        .flat_map(|i| {
            (0..n).map(move |p| {
                let (b, w) = chunks.locate(i, p);
                dev.get(b).and_then(|d| d.get(w)).copied().unwrap_or(0)
            })
        })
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
                let Ok(one) = ModelChunks::new(k, n, u64::MAX, u64::MAX) else {
                    panic!("k {k}, n {n}: one buffer refused");
                };
                assert_eq!(one.buffers, 1);
                let dev = to_device(&words, &one);
                assert_eq!(from_device(&dev, &one), words);
                for (j, &w) in words.iter().enumerate() {
                    assert_eq!(dev[0][model_index(j / n, j % n, k, n)], w);
                }
            }
        }
    }

    #[test]
    fn chunks_split_the_slots_into_buffers_that_fit() {
        for k in [1usize, 2, 3, 10, 16] {
            for n in [1usize, 33, 1000, 3072] {
                let slot = 4 * n.next_multiple_of(32) as u64;
                for fit in 1..=k as u64 {
                    let Ok(c) = ModelChunks::new(k, n, fit * slot + 3, u64::MAX) else {
                        assert!(k.div_ceil(fit as usize) > MODEL_CHUNKS);
                        continue;
                    };
                    assert!(c.buffers <= MODEL_CHUNKS && c.per <= 8, "{c:?}");
                    for j in 0..c.buffers {
                        assert!(4 * c.words(j) as u64 <= fit * slot + 3, "{c:?}");
                    }
                    for i in 0..16u32 {
                        assert_eq!((i * c.mul()) >> 8, i / c.per as u32, "{c:?}");
                    }
                    let mut seen: Vec<Vec<bool>> =
                        (0..c.buffers).map(|j| vec![false; c.words(j)]).collect();
                    for i in 0..k {
                        for p in 0..n {
                            let (b, w) = c.locate(i, p);
                            assert!(!seen[b][w], "{c:?}: slot {i} of pixel {p}");
                            seen[b][w] = true;
                        }
                    }
                    let words: Vec<u32> = (0..(k * n) as u32).collect();
                    assert_eq!(from_device(&to_device(&words, &c), &c), words);
                }
            }
        }
        assert!(ModelChunks::new(16, 1000, 4 * 1024, u64::MAX).is_err());
    }

    #[test]
    fn the_shaders_declare_the_same_split() {
        let common = include_str!("../glsl/common.glsl");
        let chunks = format!("const uint MODEL_CHUNKS = {MODEL_CHUNKS}u;");
        assert!(common.contains(&chunks), "{chunks}");
        let id = crate::kernels::SPLIT_MODEL_ID;
        let split = format!("layout(constant_id = {id}) const bool SPLIT_MODEL");
        assert!(common.contains(&split), "{split}");
    }

    #[test]
    fn a_stream_over_the_device_memory_is_refused_in_mib() {
        let heaps = [(8 << 30, false), (4 << 30, true), (1 << 30, true)];
        assert_eq!(memory_refusal(3840, 2160, 16, 4 << 30, &heaps), None);
        assert_eq!(
            memory_refusal(3840, 2160, 16, (4 << 30) + 1, &heaps).as_deref(),
            Some("3840x2160 at k = 16 needs 4097 MiB of device memory; the device has 4096 MiB")
        );
        // No device-local heap (some CPU devices): the largest.
        assert_eq!(
            memory_refusal(64, 48, 10, 5 << 30, &[(8 << 30, false)]),
            None
        );
    }
}
