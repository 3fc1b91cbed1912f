//! The `repr(C)` structs and enums of the C API and their conversions.
//!
//! This file holds the version constants, the enums and their conversions;
//! the structs are in submodules by what they describe: `params` (detector
//! parameters), `device` (engine configuration and the caller's Vulkan
//! device), `frames` (frames, frame info, timings), and `sizes` (the
//! published sizes of every versioned struct). cbindgen reads this file,
//! then the submodules in the order declared below, so the header's order
//! of items rests on it.

use std::ffi::c_int;

use super::status::{riskseg_status, Fail};
use crate::PixelFormat;

/// The current version of `riskseg_params`.
pub const RISKSEG_PARAMS_VERSION: u32 = 1;
/// The current version of `riskseg_engine_config`.
pub const RISKSEG_ENGINE_CONFIG_VERSION: u32 = 1;
/// The current version of `riskseg_external_device`.
pub const RISKSEG_EXTERNAL_DEVICE_VERSION: u32 = 1;
/// The current version of `riskseg_frame`.
pub const RISKSEG_FRAME_VERSION: u32 = 1;
/// The current version of `riskseg_frame_info`.
pub const RISKSEG_FRAME_INFO_VERSION: u32 = 1;
/// p(obstacle) reported in `float` output for a pixel marked known in
/// `riskseg_frame.known_mask`: outside [0, 1], so "known" (e.g. the
/// robot itself) is told apart from "free" and "obstacle". `uint8_t`
/// output has no spare value and writes 0 there: the mask tells them apart.
/// (The header declares it by hand, as `(-1.0f)`: see cbindgen.toml.)
pub const RISKSEG_KNOWN: f32 = -1.0;
const _: () = assert!(RISKSEG_KNOWN == crate::KNOWN);

/// Layouts an input frame can have (8 bits per channel; alpha is ignored).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum riskseg_pixel_format {
    /// R, G, B: 3 bytes per pixel.
    Rgb8 = 0,
    /// B, G, R (OpenCV's order): 3 bytes per pixel.
    Bgr8 = 1,
    /// R, G, B, A: 4 bytes per pixel.
    Rgba8 = 2,
    /// B, G, R, A: 4 bytes per pixel.
    Bgra8 = 3,
}

/// How p(obstacle) is written.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum riskseg_output_type {
    /// `float` in [0, 1], 4 bytes per pixel.
    F32 = 0,
    /// `uint8_t`, round(p * 255), 1 byte per pixel.
    U8 = 1,
}

/// Which prototype a full net evicts (see docs/algorithm.md).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum riskseg_criterion {
    /// The prototype least likely background (smallest weight).
    LeastBackground = 0,
    /// Paper eq. 3 as printed: the half-learned prototype.
    PaperEq3 = 1,
}

/// How learning is gated.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum riskseg_learning {
    /// Paper eq. 9: learning rate beta * p(background).
    Conditional = 0,
    /// Paper eq. 2: fixed learning rate, unconditional replacement.
    Traditional = 1,
}

/// The weight of a prototype created after the bootstrap.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum riskseg_new_weight {
    /// `w_init`, as the paper gives it.
    Init = 0,
    /// Under conditional learning, max(w_init, p(background)).
    Posterior = 1,
}

/// Enum values as they arrive from C, where any int may be passed; each is
/// declared with its enum type in the header.
pub type RawPixelFormat = c_int;
/// See [`RawPixelFormat`].
pub type RawOutputType = c_int;
/// See [`RawPixelFormat`].
pub type RawCriterion = c_int;
/// See [`RawPixelFormat`].
pub type RawLearning = c_int;
/// See [`RawPixelFormat`].
pub type RawNewWeight = c_int;

fn bad_enum(what: &str, v: c_int) -> Fail {
    Fail::new(
        riskseg_status::UnsupportedFormat,
        format!("{what} is {v}, not one of its enum values"),
    )
}

/// The pixel format with this value.
pub fn pixel_format(v: RawPixelFormat) -> Result<PixelFormat, Fail> {
    Ok(match v {
        0 => PixelFormat::Rgb8,
        1 => PixelFormat::Bgr8,
        2 => PixelFormat::Rgba8,
        3 => PixelFormat::Bgra8,
        v => return Err(bad_enum("pixel format", v)),
    })
}

/// The output type with this value.
pub fn output_type(v: RawOutputType) -> Result<riskseg_output_type, Fail> {
    Ok(match v {
        0 => riskseg_output_type::F32,
        1 => riskseg_output_type::U8,
        v => return Err(bad_enum("output type", v)),
    })
}

impl riskseg_output_type {
    /// Bytes per output pixel.
    pub fn bytes(self) -> usize {
        match self {
            riskseg_output_type::F32 => 4,
            riskseg_output_type::U8 => 1,
        }
    }
}

// The header lists the items in this order; blank lines keep rustfmt from
// sorting these.
mod params;

mod device;

mod frames;

mod sizes;

pub use device::*;
pub use frames::*;
pub use params::*;
