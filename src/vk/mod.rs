//! The Vulkan layer: instance and debug messenger, device selection and
//! creation, buffers, pipelines, command recording and barriers, and a CPU
//! device's worker threads and the spinners that keep its CPUs awake.

pub mod command;
pub mod device;
pub mod instance;
pub mod memory;
pub mod pipeline;
pub mod spin;
pub mod workers;
