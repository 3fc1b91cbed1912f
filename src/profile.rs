//! A device's profile: the facts about a device that decide which kernels
//! run and how their dispatches are shaped, taken once when an engine is
//! made. Every frame plan (src/plan.rs) is built from it; nothing in it
//! changes a result.

use ash::vk;

use crate::vk::device::Caps;

/// How the annealing kernel (glsl/anneal.comp) runs on a device.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum AnnealShape {
    /// The tiles path: each invocation steps its own `TILE_W` ×
    /// [`tile_rows`] tile, streamed row by row through a few rows of
    /// registers, no shared memory (CPU devices, where the SIMD lanes are
    /// invocations), `workgroup` tiles a workgroup.
    Tiles { workgroup: u32 },
    /// The rows path: a workgroup is one row of `width` invocations, each
    /// owning `rows + 2·halo` pixels of a column, exchanging left and right
    /// neighbors through subgroup shuffles (`subgroups`) and shared memory,
    /// `halo` steps a dispatch (GPUs).
    Rows {
        width: u32,
        rows: u32,
        halo: u32,
        subgroups: bool,
    },
}

/// Steps and tile width of the tiles path (glsl/anneal_tiles.glsl `STEPS`,
/// `TILE_W`); the tile height is chosen per frame size ([`tile_rows`]).
pub(crate) const TILE_STEPS: u32 = 4;
pub(crate) const TILE_W: u32 = 16;
/// Loop passes a SIMD group of a CPU device may make in one dispatch:
/// llvmpipe ends every loop of a shader after 65,535 passes in all
/// (gallivm's `LP_MAX_TGSI_LOOP_ITERATIONS`, one count shared by all
/// loops), silently, so a loop whose length comes from data must stay
/// well under that ([`learn_groups`], [`MAX_TILE_ROWS`]).
pub(crate) const CPU_LOOP_PASSES: u32 = 32_768;
/// The tallest tile: its row loop makes a pass per 4 rows, so at most half
/// of [`CPU_LOOP_PASSES`].
pub(crate) const MAX_TILE_ROWS: u32 = 2 * CPU_LOOP_PASSES;

impl AnnealShape {
    /// Annealing steps one dispatch runs.
    pub(crate) fn steps(&self) -> u32 {
        match *self {
            AnnealShape::Tiles { .. } => TILE_STEPS,
            AnnealShape::Rows { halo, .. } => halo,
        }
    }

    /// Dispatches for `k_max` steps.
    pub(crate) fn dispatches(&self, k_max: u32) -> u32 {
        k_max.div_ceil(self.steps())
    }

    /// Invocations per workgroup.
    pub(crate) fn workgroup(&self) -> u32 {
        match *self {
            AnnealShape::Tiles { workgroup } => workgroup,
            AnnealShape::Rows { width, .. } => width,
        }
    }

    /// Workgroups covering a `width` × `height` image; `tile_rows` is the
    /// tiles path's tile height ([`tile_rows`]), `max_groups` the
    /// device's. Tiles are not interleaved over a CPU device's threads:
    /// every tile costs the same, so each thread walks one contiguous share.
    pub(crate) fn groups(
        &self,
        width: u32,
        height: u32,
        tile_rows: u32,
        max_groups: [u32; 3],
    ) -> [u32; 3] {
        match *self {
            AnnealShape::Tiles { workgroup } => {
                let tiles = width.div_ceil(TILE_W) * height.div_ceil(tile_rows.max(4));
                crate::vk::command::dispatch_size(tiles, workgroup, 1, max_groups)
            }
            AnnealShape::Rows {
                width: wg,
                rows,
                halo,
                ..
            } => [width.div_ceil(wg - 2 * halo), height.div_ceil(rows), 1],
        }
    }

    /// Shared memory the kernel uses.
    pub(crate) fn shared_bytes(&self) -> u32 {
        match *self {
            AnnealShape::Tiles { .. } => 0,
            // Two copies of (rows + 2 halo) × (width + 2) f32.
            AnnealShape::Rows {
                width, rows, halo, ..
            } => 2 * (rows + 2 * halo) * (width + 2) * 4,
        }
    }
}

/// The paths a test forces on any device, so that lavapipe in CI runs what
/// a GPU runs ([`crate::testing`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct GpuPaths {
    /// The annealing kernel's rows path instead of the tiles path.
    pub rows_anneal: bool,
    /// Learning as on a GPU: learn one invocation per quad, then
    /// replace's grid over one replacement list.
    pub replace_pass: bool,
    /// Frames and outputs through staging copies instead of the device's
    /// host-visible buffers.
    pub staging_copies: bool,
}

/// What a device runs.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Profile {
    /// Invocations per workgroup of every kernel but annealing's: 64
    /// rounded up to a multiple of the subgroup size.
    pub workgroup: u32,
    /// The device's subgroup size.
    pub subgroup: u32,
    /// The CPU threads a CPU device runs a dispatch on, taken as the host's
    /// available parallelism (llvmpipe starts one thread per CPU); 0 for a
    /// GPU. The dispatches' shapes depend on it, never a result.
    pub cpu_threads: u32,
    pub anneal: AnnealShape,
    /// Learn walks the frame in runs and learns its own replacement lists
    /// (a CPU device), instead of one invocation per quad and replace.
    pub walk_learning: bool,
    /// The host writes frames into and reads outputs from the device's
    /// buffers directly (a CPU device, where device memory is host
    /// memory), instead of staging copies.
    pub direct_frames: bool,
}

impl Profile {
    /// The profile of a device with `caps`; `disable_subgroups` keeps the
    /// rows path off subgroup shuffles; `force` the GPU's paths.
    pub(crate) fn new(caps: &Caps, disable_subgroups: bool, force: GpuPaths) -> Profile {
        let cpu = caps.props.device_type == vk::PhysicalDeviceType::CPU;
        let subgroup = caps.info.subgroup_size.clamp(1, 128);
        // Workgroups a multiple of the subgroup size, so that no subgroup
        // is partial.
        let workgroup = 64u32.div_ceil(subgroup) * subgroup;
        let anneal = if cpu && !force.rows_anneal {
            // A small image has few tiles (80 at 320×240), which workgroups
            // of 64 would deal out to a CPU driver's threads unevenly.
            AnnealShape::Tiles {
                workgroup: subgroup,
            }
        } else {
            rows_shape(
                &caps.props.limits,
                subgroup,
                caps.subgroup_shuffle && !disable_subgroups,
            )
        };
        let cpu_threads = if cpu {
            std::thread::available_parallelism().map_or(1, |n| n.get().min(1024) as u32)
        } else {
            0
        };
        Profile {
            workgroup,
            subgroup,
            cpu_threads,
            anneal,
            walk_learning: cpu && !force.replace_pass,
            direct_frames: cpu && !force.staging_copies,
        }
    }

    /// The threads a dispatch's groups are interleaved over
    /// (`vk::command::dispatch_size`): 1 on a GPU.
    pub(crate) fn dispatch_threads(&self) -> u32 {
        self.cpu_threads.max(1)
    }

    /// The SIMD width learn's walk goes in.
    pub(crate) fn lanes(&self) -> u32 {
        self.subgroup.clamp(1, self.workgroup.max(1))
    }

    /// Whether the annealing kernel uses subgroup shuffles.
    pub(crate) fn uses_subgroups(&self) -> bool {
        matches!(
            self.anneal,
            AnnealShape::Rows {
                subgroups: true,
                ..
            }
        )
    }
}

/// The rows path's shape: a width that is a multiple of the subgroup size,
/// and rows and halo that fit the device's shared memory and workgroup
/// limits.
fn rows_shape(limits: &vk::PhysicalDeviceLimits, sg: u32, subgroups: bool) -> AnnealShape {
    let width = 64u32.div_ceil(sg) * sg;
    let shape = |rows, halo| AnnealShape::Rows {
        width,
        rows,
        halo,
        subgroups,
    };
    let fits = |k: &AnnealShape| match *k {
        AnnealShape::Tiles { .. } => true,
        AnnealShape::Rows {
            width, rows, halo, ..
        } => {
            halo >= 1
                && rows >= 1
                && width > 2 * halo
                && width <= limits.max_compute_work_group_invocations
                && width <= limits.max_compute_work_group_size[0]
                && k.shared_bytes() <= limits.max_compute_shared_memory_size
        }
    };
    let (mut rows, mut halo) = (16, 4);
    while !fits(&shape(rows, halo)) && rows > 1 {
        rows /= 2;
    }
    while !fits(&shape(rows, halo)) && halo > 1 {
        halo -= 1;
    }
    shape(rows, halo)
}

/// Loop passes one SIMD group of learn makes per run of `run` quads walked
/// `lanes` at a time: per step the walk's pass and the mask load's loop
/// (one pass and one with every lane off), one spare; the run loop's own
/// pass and the walk's exit.
fn learn_passes_per_run(run: u32, lanes: u32) -> u32 {
    run.div_ceil(lanes.max(1)) * 4 + 2
}

/// Workgroups of learn's walk over `quads` quads in runs of `run` on a
/// CPU device (glsl/learn.comp), its walkers the workgroup's SIMD groups.
/// Each workgroup walks a contiguous share of the runs and then learns the
/// quads it listed, as many as its whole share in the worst case (a first
/// frame), one an invocation at a time, at `k` + 4 passes each (the walk's,
/// the mask load's loop and its pass with every lane off, the slot loop's
/// k and one more). The fewest workgroups, in a multiple of `threads`
/// (llvmpipe deals a dispatch's workgroups out evenly), that keep every
/// SIMD group's passes of both within [`CPU_LOOP_PASSES`].
pub(crate) fn learn_groups(
    quads: u32,
    run: u32,
    lanes: u32,
    workgroup: u32,
    threads: u32,
    k: u32,
) -> u32 {
    let run = run.max(1);
    let runs = quads.div_ceil(run).max(1);
    let simd_groups = u64::from((workgroup / lanes.max(1)).max(1));
    let t = threads.max(1);
    let passes = |groups: u32| {
        let share = u64::from(runs.div_ceil(groups));
        let walk = share.div_ceil(simd_groups) * u64::from(learn_passes_per_run(run, lanes));
        let list = (share * u64::from(run)).div_ceil(u64::from(workgroup.max(1)));
        walk + list * u64::from(k + 4)
    };
    // The passes fall as the workgroups grow, to one run a share.
    let mut groups = t;
    while passes(groups) > u64::from(CPU_LOOP_PASSES) && runs.div_ceil(groups) > 1 {
        groups = groups.saturating_add(t);
    }
    groups
}

/// The tile height of the tiles path for a `width` × `height` frame, in
/// workgroups of `workgroup` tiles, on a device that runs a dispatch on
/// `threads` CPU threads (0 for a GPU).
///
/// A tile walks its height plus `2·TILE_STEPS` apron rows, so taller tiles
/// waste less; but llvmpipe hands each of its threads one equal run of a
/// dispatch's workgroups, so a thread takes `ceil(groups / threads)` of
/// them, one after the other, and too few workgroups leave threads idle.
/// The height (a multiple of 4, the kernel's row unroll) minimizes that
/// per-thread walk, then the total: on 2 threads four tile rows of 60 at
/// 320×240 and two of 540 at 1920×1080. A GPU (threads 0) is taken as 256
/// threads, which keeps many short tiles.
pub(crate) fn tile_rows(width: u32, height: u32, workgroup: u32, threads: u32) -> u32 {
    let threads = if threads == 0 { 256 } else { threads };
    let tiles_x = width.div_ceil(TILE_W);
    let walk = |n: u32| {
        let rows = height.div_ceil(n).next_multiple_of(4);
        let groups = (tiles_x * height.div_ceil(rows)).div_ceil(workgroup.max(1));
        let apron = rows + 2 * TILE_STEPS;
        (
            u64::from(groups.div_ceil(threads)) * u64::from(apron),
            u64::from(groups) * u64::from(apron),
            rows,
        )
    };
    (1..=height.div_ceil(4))
        .filter(|&n| height.div_ceil(n).next_multiple_of(4) <= MAX_TILE_ROWS)
        .map(walk)
        .min()
        .map_or(4, |(_, _, rows)| rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tile_rows_cover_the_frame_in_multiples_of_four() {
        for (w, h) in [
            (1, 1),
            (17, 5),
            (320, 240),
            (640, 480),
            (1280, 720),
            (1920, 1080),
        ] {
            for threads in [0, 1, 2, 16] {
                let rows = tile_rows(w, h, 8, threads);
                assert!(
                    rows >= 4 && rows % 4 == 0,
                    "{w}x{h}, {threads} threads: {rows}"
                );
                // No tile row past the frame.
                assert!(rows < h + 4, "{w}x{h}, {threads} threads: {rows}");
            }
        }
        // A frame taller than the loop limit allows one tile to be.
        for threads in [0, 2] {
            let rows = tile_rows(4, 4_000_000, 8, threads);
            assert!(rows <= MAX_TILE_ROWS && rows % 4 == 0, "{rows}");
        }
        // The choices docs/algorithm.md §1 gives (60, 540), and a GPU's
        // (taken as 256 threads).
        assert_eq!(tile_rows(320, 240, 8, 2), 60);
        assert_eq!(tile_rows(1920, 1080, 8, 2), 540);
        assert_eq!(tile_rows(1920, 1080, 8, 0), 64);
    }

    /// Every SIMD group of learn's walk stays within the loop-pass budget,
    /// up to 2^28 pixels (more than any device's texel-buffer limit lets a
    /// stream have), in a multiple of the threads.
    #[test]
    fn learn_groups_keep_each_simd_group_under_the_loop_limit() {
        let (run, lanes, wg) = (crate::kernels::LEARN_RUN, 8, 64);
        for k in [1u32, 10, 16, crate::params::MAX_K] {
            for quads in [1u32, 99, 256, 257, 19_200, 518_400, 2_073_600, 67_108_864] {
                for threads in [1, 2, 3, 16] {
                    let groups = learn_groups(quads, run, lanes, wg, threads, k);
                    assert_eq!(groups % threads, 0, "{quads} quads, {threads} threads");
                    let runs = quads.div_ceil(run);
                    let share = runs.div_ceil(groups);
                    // A workgroup's SIMD group: its runs of the share, then its
                    // entries of a list of the whole share.
                    let walk = share.div_ceil(wg / lanes) * learn_passes_per_run(run, lanes);
                    let list = (share * run).div_ceil(wg) * (k + 4);
                    assert!(
                        walk + list <= CPU_LOOP_PASSES,
                        "{quads} quads, k = {k}: {walk} + {list} passes"
                    );
                }
            }
        }
        // On two threads at k = 10: 6 workgroups at 1920x1080, 2 at 320x240.
        assert_eq!(learn_groups(518_400, run, lanes, wg, 2, 10), 6);
        assert_eq!(learn_groups(19_200, run, lanes, wg, 2, 10), 2);
    }
}
