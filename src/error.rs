//! Typed errors. Every Vulkan call maps its `vk::Result` at the call site
//! with the name of the call, so a failure says which call failed.

use ash::vk;

/// Everything that can go wrong in riskseg. New variants may be added.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A parameter is NaN, infinite or outside its documented range.
    #[error("invalid parameter `{field}`: {reason}")]
    InvalidParam {
        /// The `Params` field at fault.
        field: &'static str,
        /// What is wrong with its value.
        reason: String,
    },
    /// A parameter name that does not exist.
    #[error("unknown parameter `{name}`; valid names: {valid}")]
    UnknownParam {
        /// The name given.
        name: String,
        /// Every valid name, comma-separated.
        valid: String,
    },
    /// A frame size is zero or too large for the device.
    #[error("invalid frame size {width}x{height}: {reason}")]
    InvalidFrameSize {
        /// Requested width in pixels.
        width: u32,
        /// Requested height in pixels.
        height: u32,
        /// Why the size was refused.
        reason: String,
    },
    /// A frame or model buffer handed in has the wrong length.
    #[error("{what} has {got} elements, expected {expected}")]
    BufferLength {
        /// Which buffer.
        what: &'static str,
        /// Its required length.
        expected: usize,
        /// The length given.
        got: usize,
    },
    /// Frames in flight on this stream prevent the call: a submit while
    /// [`crate::FRAMES_IN_FLIGHT`] are, anything else (process, model
    /// access, stage runs, recording, batches) while any is. Wait first.
    #[error("frames in flight on this stream prevent this; wait for them first")]
    InFlight,
    /// A batch named a stream of another engine.
    #[error("the stream belongs to another engine")]
    ForeignStream,
    /// `wait` was called with no frame in flight.
    #[error("no frame is in flight on this stream")]
    NothingInFlight,
    /// The Vulkan loader (libvulkan) could not be loaded.
    #[error("cannot load the Vulkan loader: {0}")]
    Loader(String),
    /// No Vulkan device matches the request (or none exists).
    #[error("no usable Vulkan device: {0}")]
    NoDevice(String),
    /// The chosen device lacks a feature the shaders need.
    #[error("device `{device}` lacks {feature}")]
    MissingFeature {
        /// Device name.
        device: String,
        /// The missing feature, extension or limit.
        feature: String,
    },
    /// A Vulkan call returned an error code.
    #[error("{call} failed: {result}")]
    Vulkan {
        /// The Vulkan entry point.
        call: &'static str,
        /// The error code it returned.
        result: vk::Result,
    },
    /// gpu-allocator could not allocate or free device memory.
    #[error("device memory allocation failed for `{what}`: {source}")]
    Allocation {
        /// The buffer being allocated.
        what: &'static str,
        /// The allocator's error.
        #[source]
        source: gpu_allocator::AllocationError,
    },
    /// A broken invariant of riskseg itself (a kernel the device's profile
    /// has no pipeline for); please report it.
    #[error("internal error: no pipeline for the {0} kernel")]
    Internal(&'static str),
}

/// `Result` with riskseg's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Attaches the name of the Vulkan call to its error code.
pub(crate) trait VkCall<T> {
    fn vk(self, call: &'static str) -> Result<T>;
}

impl<T> VkCall<T> for std::result::Result<T, vk::Result> {
    fn vk(self, call: &'static str) -> Result<T> {
        self.map_err(|result| Error::Vulkan { call, result })
    }
}

pub(crate) fn invalid(field: &'static str, reason: impl Into<String>) -> Error {
    Error::InvalidParam {
        field,
        reason: reason.into(),
    }
}
