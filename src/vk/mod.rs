//! The Vulkan layer: instance and debug messenger, device selection and
//! creation, buffers, pipelines, command recording and barriers.

pub(crate) mod command;
pub(crate) mod device;
pub(crate) mod instance;
pub(crate) mod memory;
pub(crate) mod pipeline;
