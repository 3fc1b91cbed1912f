//! Hooks for riskseg's own tests and benchmarks, not part of the API: they
//! force a GPU's paths on a CPU device, so that lavapipe in CI runs what a
//! GPU runs, and expose what a test checks against the reference.

pub use crate::kernels::Buf;
pub use crate::layout::{model_index, slots_in_use, words};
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
