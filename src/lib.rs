//! riskseg: per-pixel obstacle probabilities from color video, on Vulkan
//! compute.
//!
//! Per frame: edges (a Scharr-weighted Sobel, eq. 8 couplings), a
//! background-modeling neural network (BNN) classification, spatial
//! coherence by deterministic annealing, and conditional learning. Every
//! shader has a plain-Rust twin in [`reference`](mod@reference), the executable
//! specification; docs/algorithm.md gives the math.
//!
//! ```no_run
//! use riskseg::{Engine, EngineConfig, Params};
//! let engine = Engine::new(&EngineConfig::default())?;
//! let mut stream = engine.create_stream(320, 240, &Params::default())?;
//! let frame = vec![0u8; 320 * 240 * 3]; // RGB8
//! let (p_obstacle, timings) = stream.process(&frame)?;
//! # Ok::<(), riskseg::Error>(())
//! ```

#![deny(unsafe_op_in_unsafe_fn)]

pub mod bandwidth;
pub mod capi;
pub mod engine;
pub mod error;
pub mod model_file;
pub mod params;
pub mod reference;
mod shaders;
pub mod stages;
pub mod stream;
pub mod vk;

pub use bandwidth::CopyBandwidth;
pub use engine::{AnnealChoice, BatchItem, Engine, EngineConfig, ExternalDevice};
pub use error::{Error, Result};
pub use params::{Criterion, Learning, NewWeight, Params, MAX_K, PARAM_NAMES};
pub use stages::Stage;
pub use stream::{
    Buf, FrameInput, FrameOutput, PixelFormat, Stream, Timings, FRAMES_IN_FLIGHT, KNOWN,
};
pub use vk::device::{DeviceInfo, DeviceSelector};
pub use vk::pipeline::AnnealKernel;
