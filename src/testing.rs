//! Hooks for riskseg's own tests and benchmarks, not part of the API: they
//! force a GPU's paths on a CPU device, so that lavapipe in CI runs what a
//! GPU runs, and expose what a test checks against the reference.

pub use crate::kernels::Buf;
pub use crate::layout::{model_index, slots_in_use, words, ModelChunks, MODEL_CHUNKS};
pub use crate::profile::GpuPaths;
pub use crate::stream::pack_rgba_row;
pub use crate::vk::memory::inject_allocation_failure;

use crate::engine::{Engine, EngineConfig};
use crate::error::Result;
use crate::profile::AnnealShape;

/// An engine that runs the paths of `paths` whatever its device.
pub fn engine_with_gpu_paths(config: &EngineConfig, paths: GpuPaths) -> Result<Engine> {
    Engine::with_paths(config, paths)
}

/// The paths an engine runs, as [`GpuPaths`] names them (all true on a
/// GPU), and whether the annealing kernel uses subgroup shuffles.
pub fn paths(engine: &Engine) -> (GpuPaths, bool) {
    let p = &engine.ctx.profile;
    (
        GpuPaths {
            rows_anneal: matches!(p.anneal, AnnealShape::Rows { .. }),
            replace_pass: !p.walk_learning,
            staging_copies: !p.direct_frames,
        },
        p.uses_subgroups(),
    )
}

/// Caps the bytes of each model buffer of the streams `engine` creates
/// from now on (below the device's limits), so that a small frame's model
/// spans several buffers; `None` lifts the cap.
pub fn cap_model_chunks(engine: &Engine, bytes: Option<u64>) {
    let cap = bytes.unwrap_or(u64::MAX);
    engine
        .ctx
        .model_chunk_cap
        .store(cap, std::sync::atomic::Ordering::Relaxed);
}

/// How the model of `stream` is split over buffers.
pub fn model_chunks(stream: &crate::Stream) -> ModelChunks {
    stream.model_chunks()
}
