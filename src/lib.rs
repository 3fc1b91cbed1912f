//! riskseg: per-pixel obstacle probabilities from color video, on Vulkan
//! compute.
//!
//! Per frame: edges (a Scharr-weighted Sobel, eq. 8 couplings), a
//! background-modeling neural network (BNN) classification, spatial
//! coherence by deterministic annealing, and conditional learning. Every
//! kernel has a plain-Rust twin in [`reference`](mod@reference), the
//! executable specification; docs/algorithm.md gives the math and
//! ARCHITECTURE.md the code's shape.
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

mod bandwidth;
pub mod capi;
mod context;
mod engine;
mod error;
mod kernels;
mod layout;
pub mod model_file;
mod params;
mod plan;
mod profile;
pub mod reference;
mod shaders;
mod stream;
#[doc(hidden)]
pub mod testing;
mod vk;

pub use bandwidth::{CopyBandwidth, MAX_COPY_BYTES};
pub use engine::{BatchItem, Engine, EngineConfig, ExternalDevice, VALIDATION_ENV};
pub use error::{Error, Result};
pub use layout::{Model, KNOWN};
pub use params::{
    Criterion, FrameLearning, Learning, NewWeight, Params, G_NORM2, MAX_K, PARAM_NAMES,
};
#[doc(hidden)]
pub use stream::Stage;
pub use stream::{FrameInput, FrameOutput, PixelFormat, Stream, Timings, FRAMES_IN_FLIGHT};
pub use vk::device::{DeviceInfo, DeviceSelector};
