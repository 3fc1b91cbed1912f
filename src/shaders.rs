//! SPIR-V of every module in `src/shader_table.rs`, compiled by build.rs
//! and embedded as `u32` words (so always 4-byte aligned, as
//! vkCreateShaderModule needs).

include!(concat!(env!("OUT_DIR"), "/shaders.rs"));
