//! The CPU reference: the executable specification of every shader, in
//! plain f32 Rust, readable first. GPU output is tested against it.
//!
//! Layouts match the GPU buffers exactly (src/layout.rs): frames and
//! prototypes packed RGBA8, models prototype-major (`Stream::model` and
//! `set_model` convert from and to the device's blocked layout), edge flags
//! one bit per pixel, pixel `p` at bit `p % 32` of word `p / 32`.
//!
//! Runtime code never calls into this module; tests and the reference
//! example do.

pub mod anneal;
pub mod bnn;
pub mod edges;
pub mod learn;

use crate::params::Params;

pub use crate::layout::{Model, AUX_ACTIVE, AUX_HAS, AUX_INDEX, OCCUPIED};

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
