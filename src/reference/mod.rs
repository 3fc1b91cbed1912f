//! The CPU reference: the executable specification of every shader, in
//! plain f32 Rust, readable first. GPU output is tested against it.
//!
//! Layouts match the GPU buffers exactly:
//! - frames and prototypes are packed RGBA8 in a `u32` (R in the low byte);
//!   a prototype's alpha byte is 255 when the slot is occupied, 0 when empty;
//! - prototypes and weights are prototype-major: slot `i` of pixel `p` is at
//!   `i * npix + p` (the device splits the slots in two halves and blocks
//!   each by 32 pixels, `stream::model_index`; `Stream::model` and
//!   `set_model` convert);
//! - edge flags are one bit per pixel, pixel `p` at bit `p % 32` of word `p / 32`;
//! - the classification aux byte holds the winner index (bits 0..4), the
//!   active flag (bit 6) and "has a prototype" (bit 7).

pub mod anneal;
pub mod bnn;
pub mod edges;
pub mod learn;

use crate::params::Params;

/// Alpha byte of an occupied prototype slot.
pub const OCCUPIED: u32 = 0xFF00_0000;
/// Aux bit: the net has at least one prototype (the winner index is valid).
pub const AUX_HAS: u8 = 0x80;
/// Aux bit: the net is active (best activation ≥ θ_act).
pub const AUX_ACTIVE: u8 = 0x40;
/// Aux mask of the winner index.
pub const AUX_INDEX: u8 = 0x1F;

/// Packs tightly packed RGB8 bytes into RGBA8 words (alpha 255).
pub fn pack_rgb(rgb: &[u8]) -> Vec<u32> {
    rgb.chunks_exact(3)
        .map(|c| u32::from(c[0]) | u32::from(c[1]) << 8 | u32::from(c[2]) << 16 | OCCUPIED)
        .collect()
}

/// The RGB channels of a packed word, as integers.
pub fn unpack(q: u32) -> [i32; 3] {
    [
        (q & 0xFF) as i32,
        (q >> 8 & 0xFF) as i32,
        (q >> 16 & 0xFF) as i32,
    ]
}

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

/// The whole pipeline on the CPU: edges, classification, annealing,
/// learning, frame after frame.
#[derive(Clone, Debug)]
pub struct Reference {
    /// Frame width.
    pub width: usize,
    /// Frame height.
    pub height: usize,
    /// Parameters.
    pub params: Params,
    /// The pixel models.
    pub model: Model,
    /// Frames processed so far.
    pub frame_index: u64,
}

/// Everything one reference frame computes, for stage-by-stage comparison.
#[derive(Clone, Debug)]
pub struct FrameResult {
    /// Edge bits.
    pub bits: Vec<u32>,
    /// p(b|v) from the BNN.
    pub stat: Vec<f32>,
    /// Aux bytes from classification.
    pub aux: Vec<u8>,
    /// Final annealed p(b).
    pub pb: Vec<f32>,
    /// The output: p(obstacle), or `learn::KNOWN` for known pixels.
    pub out: Vec<f32>,
}

impl Reference {
    /// An empty model for `width × height` frames.
    pub fn new(width: usize, height: usize, params: Params) -> Self {
        let model = Model::empty(width * height, params.k as usize);
        Reference {
            width,
            height,
            params,
            model,
            frame_index: 0,
        }
    }

    /// Processes one packed frame; returns p(obstacle) = 1 − p(b) per pixel.
    pub fn process(&mut self, frame: &[u32]) -> Vec<f32> {
        self.process_full(frame, None).out
    }

    /// Processes one packed frame with optional known-pixel mask bits (one
    /// bit per pixel, as edge bits) and returns every intermediate.
    pub fn process_full(&mut self, frame: &[u32], known: Option<&[u32]>) -> FrameResult {
        let (w, h, p) = (self.width, self.height, &self.params);
        let none = anneal::no_mask(w * h);
        let known = known.unwrap_or(&none);
        let bits = edges::edge_bits(frame, w, h, p.edge_threshold());
        let (stat, aux) = bnn::classify(frame, &self.model, p);
        let pb = anneal::anneal(&stat, &bits, known, w, h, p);
        let mode = learn::FrameLearning::for_frame(p, self.frame_index);
        let out = learn::learn(frame, &pb, &aux, known, &mut self.model, p, mode);
        self.frame_index += 1;
        FrameResult {
            bits,
            stat,
            aux,
            pb,
            out,
        }
    }
}
