//! Shader modules, the one descriptor-set layout and pipeline layout all
//! stages share, and the compute pipelines of the four stages.

use ash::vk;

use crate::error::{Result, VkCall};
use crate::shaders;
use crate::vk::command::dispatch_size;

/// Storage-buffer bindings of the shared set layout (glsl/common.glsl),
/// 0 to `BINDINGS - 1`.
pub const BINDINGS: u32 = 12;
/// Read-only storage-texel-buffer bindings that follow them, `BINDINGS` to
/// `BINDINGS + TEXEL_BINDINGS - 1`: the views the shaders load through
/// (glsl/common.glsl `*_t`). On lavapipe an image load costs a quarter of
/// a storage-buffer load (docs/performance.md).
pub const TEXEL_BINDINGS: u32 = 14;
/// Size of the push-constant block (glsl/common.glsl `Push`).
pub const PUSH_SIZE: u32 = 92;
const _: () = assert!(std::mem::size_of::<crate::stages::Push>() == PUSH_SIZE as usize);

/// Steps and tile width of glsl/anneal_tiles.comp (`STEPS`, `TILE_W`);
/// the tile height is chosen per frame size ([`tile_rows`]).
pub const TILE_STEPS: u32 = 4;
pub const TILE_W: u32 = 16;
/// Loop passes a SIMD group of a CPU device may make in one dispatch:
/// llvmpipe ends every loop of a shader after 65,535 passes in all
/// (gallivm's `LP_MAX_TGSI_LOOP_ITERATIONS`, one count shared by all
/// loops), silently, so a loop whose length comes from data must stay
/// well under that ([`learn_groups`], [`MAX_TILE_ROWS`]).
pub const CPU_LOOP_PASSES: u32 = 32_768;
/// The tallest tile: its row loop makes a pass per 4 rows, so at most half
/// of [`CPU_LOOP_PASSES`].
pub const MAX_TILE_ROWS: u32 = 2 * CPU_LOOP_PASSES;
/// Quads per run of learn4's walk on a CPU device (glsl/learn4.comp `RUN`):
/// 1,024 pixels, the run a thread took in a row before (4 workgroups of 64
/// quads, `vk::command::WG_CHUNK`).
pub const LEARN_RUN: u32 = 256;

/// Loop passes one SIMD group of learn4 makes per run of `run` quads walked
/// `lanes` at a time: per step the walk's pass and the mask load's loop
/// (one pass and one with every lane off), one spare; the run loop's own
/// pass and the walk's exit.
fn learn_passes_per_run(run: u32, lanes: u32) -> u32 {
    run.div_ceil(lanes.max(1)) * 4 + 2
}

/// Workgroups of learn4's walk over `quads` quads in runs of `run` on a
/// CPU device (glsl/learn4.comp), its walkers the workgroup's SIMD groups.
/// Each workgroup walks a contiguous share of the runs and then learns the
/// quads it listed, as many as its whole share in the worst case (a first
/// frame), one an invocation at a time, at `k` + 4 passes each (the walk's,
/// the mask load's loop and its pass with every lane off, the slot loop's
/// k and one more). The fewest workgroups, in a multiple of `threads`
/// (llvmpipe deals a dispatch's workgroups out evenly), that keep every
/// SIMD group's passes of both within [`CPU_LOOP_PASSES`].
pub fn learn_groups(quads: u32, run: u32, lanes: u32, workgroup: u32, threads: u32, k: u32) -> u32 {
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

/// The tile height of glsl/anneal_tiles.comp for a `width` × `height`
/// frame, in workgroups of `workgroup` tiles, on a device that runs a
/// dispatch on `threads` CPU threads (0 for a GPU).
///
/// A tile walks its height plus `2·TILE_STEPS` apron rows, so taller tiles
/// waste less; but llvmpipe hands each of its threads one equal run of a
/// dispatch's workgroups, so a thread takes `ceil(groups / threads)` of
/// them, one after the other, and too few workgroups leave threads idle.
/// The height (a multiple of 4, the kernel's row unroll) minimizes that
/// per-thread walk, then the total: on 2 threads four tile rows of 60 at
/// 320×240 and two of 540 at 1920×1080 (80 and 240 tiles, 5 and 15
/// workgroups a thread, 340 and 8,220 rows walked a thread against 360
/// and 9,216 for 64-row tiles). A GPU (threads 0) is taken as 256
/// threads, which keeps many short tiles; its default is the rows kernel
/// anyway.
pub fn tile_rows(width: u32, height: u32, workgroup: u32, threads: u32) -> u32 {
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

/// Which annealing kernel a device runs, and its block shape.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AnnealKernel {
    /// glsl/anneal_tiles.comp: each invocation steps its own TILE_W ×
    /// [`tile_rows`] tile, streamed row by row through a few rows of registers,
    /// no shared memory (CPU devices, where the SIMD lanes are
    /// invocations).
    Tiles,
    /// glsl/anneal.comp (or anneal_portable.comp): a workgroup is one row
    /// of `width` invocations, each owning `rows + 2·halo` pixels of a
    /// column, exchanging left and right neighbors through subgroup
    /// shuffles and shared memory, `halo` steps a dispatch (GPUs).
    Rows { width: u32, rows: u32, halo: u32 },
}

impl AnnealKernel {
    /// Annealing steps one dispatch runs.
    pub fn steps(&self) -> u32 {
        match *self {
            AnnealKernel::Tiles => TILE_STEPS,
            AnnealKernel::Rows { halo, .. } => halo,
        }
    }

    /// Dispatches for `k_max` steps.
    pub fn dispatches(&self, k_max: u32) -> u32 {
        k_max.div_ceil(self.steps())
    }

    /// Workgroups covering a `width` × `height` image; `tile_rows` is the
    /// tiles kernel's tile height ([`tile_rows`]), `workgroup` the kernel's
    /// workgroup size (`Pipelines::anneal_workgroup`), `max_groups` the
    /// device's. Tiles are not interleaved over a CPU device's threads
    /// (`dispatch_size` with one thread: each thread walks one contiguous
    /// half): every tile costs the same, and at 1920×1080 the contiguous
    /// halves were faster than chunks of 4 or single workgroups dealt
    /// alternately (docs/performance.md).
    pub fn groups(
        &self,
        width: u32,
        height: u32,
        tile_rows: u32,
        workgroup: u32,
        max_groups: [u32; 3],
    ) -> [u32; 3] {
        match *self {
            AnnealKernel::Tiles => {
                let tiles = width.div_ceil(TILE_W) * height.div_ceil(tile_rows.max(4));
                dispatch_size(tiles, workgroup, 1, max_groups)
            }
            AnnealKernel::Rows {
                width: wg,
                rows,
                halo,
            } => [width.div_ceil(wg - 2 * halo), height.div_ceil(rows), 1],
        }
    }

    /// Shared memory the kernel declares.
    pub fn shared_bytes(&self) -> u32 {
        match *self {
            AnnealKernel::Tiles => 0,
            // Two copies of (rows + 2 halo) × (width + 2) f32.
            AnnealKernel::Rows { width, rows, halo } => 2 * (rows + 2 * halo) * (width + 2) * 4,
        }
    }
}

/// The compute pipelines of the four stages.
pub struct Pipelines {
    pub set_layout: vk::DescriptorSetLayout,
    pub layout: vk::PipelineLayout,
    pub edges: vk::Pipeline,
    pub classify: vk::Pipeline,
    pub anneal: vk::Pipeline,
    /// The tiles kernel specialized for widths that are a multiple of 4
    /// (`WIDE`: four-pixel loads and stores); null for the rows kernel.
    pub anneal_wide: vk::Pipeline,
    /// The same for widths that are a multiple of 8 (`PAIRS`: two output
    /// quads to a 32-byte store), on devices with 64-bit integers; null
    /// otherwise.
    pub anneal_pairs: vk::Pipeline,
    pub learn: vk::Pipeline,
    /// Classification and learning with four pixels per invocation
    /// (glsl/classify4.comp, learn4.comp), for pixel counts that are a
    /// multiple of 4.
    pub classify4: vk::Pipeline,
    pub learn4: vk::Pipeline,
    /// Prototype replacement for the quads learn4 lists on a GPU
    /// (glsl/replace4.comp), a fixed grid walking the list; null on a CPU
    /// device, whose learn4 does it itself.
    pub replace4: vk::Pipeline,
    /// Edges one invocation per 32-pixel word of edge bits
    /// (glsl/edges4.comp), for widths that are a multiple of 4.
    pub edges4: vk::Pipeline,
    /// Invocations per workgroup (specialization constant 0).
    pub workgroup: u32,
    /// Invocations per workgroup of the annealing kernel.
    pub anneal_workgroup: u32,
    /// Quads per run of learn4's walk on a CPU device ([`LEARN_RUN`]); 0
    /// on a GPU, one invocation per quad.
    pub learn_run: u32,
    /// The SIMD width learn4 walks its runs in: the subgroup size.
    pub lanes: u32,
    /// The annealing kernel and its block shape.
    pub anneal_kernel: AnnealKernel,
}

impl Pipelines {
    /// Builds every pipeline. `use_subgroup` selects the annealing shader
    /// with subgroup shuffles (glsl/anneal.comp) over the portable one
    /// (glsl/anneal_portable.comp, which declares no subgroup capability).
    ///
    /// `subgroup` is the device's subgroup size, the tiles kernel's
    /// workgroup: a small image has few tiles (80 at 320×240), which
    /// workgroups of 64 would deal out to a CPU driver's threads unevenly.
    /// `walk`: learn4 walks the frame in runs and learns its own
    /// replacement lists (a CPU device's way; a GPU's is one invocation
    /// per quad, then replace4).
    pub fn new(
        device: &ash::Device,
        workgroup: u32,
        subgroup: u32,
        anneal_kernel: AnnealKernel,
        use_subgroup: bool,
        int64: bool,
        walk: bool,
    ) -> Result<Self> {
        let mut p = Pipelines {
            set_layout: vk::DescriptorSetLayout::null(),
            layout: vk::PipelineLayout::null(),
            edges: vk::Pipeline::null(),
            classify: vk::Pipeline::null(),
            anneal: vk::Pipeline::null(),
            anneal_wide: vk::Pipeline::null(),
            anneal_pairs: vk::Pipeline::null(),
            learn: vk::Pipeline::null(),
            classify4: vk::Pipeline::null(),
            learn4: vk::Pipeline::null(),
            replace4: vk::Pipeline::null(),
            edges4: vk::Pipeline::null(),
            workgroup,
            anneal_workgroup: match anneal_kernel {
                AnnealKernel::Tiles => subgroup,
                AnnealKernel::Rows { width, .. } => width,
            },
            anneal_kernel,
            learn_run: if walk { LEARN_RUN } else { 0 },
            lanes: subgroup.clamp(1, workgroup.max(1)),
        };
        // On error, destroy what was made (null handles are ignored).
        match p.build(device, use_subgroup, int64) {
            Ok(()) => Ok(p),
            Err(e) => {
                p.destroy(device);
                Err(e)
            }
        }
    }

    fn build(&mut self, device: &ash::Device, use_subgroup: bool, int64: bool) -> Result<()> {
        // The INT64 variants store four values as two 64-bit components
        // (glsl/common.glsl `store_dst4`): same bytes, fewer store steps on
        // lavapipe. Only where the device has shaderInt64 enabled.
        let pick = |plain: &'static [u32], wide: &'static [u32]| if int64 { wide } else { plain };
        let bindings: Vec<_> = (0..BINDINGS + TEXEL_BINDINGS)
            .map(|b| {
                let ty = if b < BINDINGS {
                    vk::DescriptorType::STORAGE_BUFFER
                } else {
                    vk::DescriptorType::STORAGE_TEXEL_BUFFER
                };
                vk::DescriptorSetLayoutBinding::default()
                    .binding(b)
                    .descriptor_type(ty)
                    .descriptor_count(1)
                    .stage_flags(vk::ShaderStageFlags::COMPUTE)
            })
            .collect();
        let info = vk::DescriptorSetLayoutCreateInfo::default().bindings(&bindings);
        // SAFETY: valid device and create info.
        self.set_layout = unsafe { device.create_descriptor_set_layout(&info, None) }
            .vk("vkCreateDescriptorSetLayout")?;
        let ranges = [vk::PushConstantRange::default()
            .stage_flags(vk::ShaderStageFlags::COMPUTE)
            .size(PUSH_SIZE)];
        let layouts = [self.set_layout];
        let info = vk::PipelineLayoutCreateInfo::default()
            .set_layouts(&layouts)
            .push_constant_ranges(&ranges);
        // SAFETY: as above.
        self.layout =
            unsafe { device.create_pipeline_layout(&info, None) }.vk("vkCreatePipelineLayout")?;
        let wg = [self.workgroup];
        self.edges = self.pipeline(device, shaders::EDGES, &wg)?;
        self.classify = self.pipeline(device, shaders::CLASSIFY, &wg)?;
        self.anneal = match self.anneal_kernel {
            AnnealKernel::Tiles => {
                let awg = self.anneal_workgroup;
                let code = pick(shaders::ANNEAL_TILES, shaders::ANNEAL_TILES_INT64);
                self.anneal_wide = self.pipeline(device, code, &[awg, 1])?;
                if int64 {
                    self.anneal_pairs = self.pipeline(device, code, &[awg, 1, 1])?;
                }
                self.pipeline(device, shaders::ANNEAL_TILES, &[awg])?
            }
            AnnealKernel::Rows { width, rows, halo } => {
                let code = if use_subgroup {
                    shaders::ANNEAL
                } else {
                    shaders::ANNEAL_PORTABLE
                };
                self.pipeline(device, code, &[width, rows, halo])?
            }
        };
        self.learn = self.pipeline(device, shaders::LEARN, &wg)?;
        let code = pick(shaders::CLASSIFY4, shaders::CLASSIFY4_INT64);
        self.classify4 = self.pipeline(device, code, &wg)?;
        let code = pick(shaders::LEARN4, shaders::LEARN4_INT64);
        self.learn4 = self.pipeline(device, code, &[self.workgroup, self.learn_run, self.lanes])?;
        // A CPU device's learn4 learns its own lists (learn_run > 0): no
        // replace4 to compile there.
        if self.learn_run == 0 {
            self.replace4 = self.pipeline(device, shaders::REPLACE4, &wg)?;
        }
        self.edges4 = self.pipeline(device, shaders::EDGES4, &wg)?;
        Ok(())
    }

    /// A pipeline of `code` with u32 specialization constants 0, 1, … set
    /// to `spec` (constant 0 is always the workgroup width).
    fn pipeline(&self, device: &ash::Device, code: &[u32], spec: &[u32]) -> Result<vk::Pipeline> {
        let info = vk::ShaderModuleCreateInfo::default().code(code);
        // SAFETY: `code` is SPIR-V from build.rs.
        let module =
            unsafe { device.create_shader_module(&info, None) }.vk("vkCreateShaderModule")?;
        let entries: Vec<_> = (0..spec.len() as u32)
            .map(|i| {
                vk::SpecializationMapEntry::default()
                    .constant_id(i)
                    .offset(4 * i)
                    .size(4)
            })
            .collect();
        let data: Vec<u8> = spec.iter().flat_map(|v| v.to_ne_bytes()).collect();
        let spec_info = vk::SpecializationInfo::default()
            .map_entries(&entries)
            .data(&data);
        let stage = vk::PipelineShaderStageCreateInfo::default()
            .stage(vk::ShaderStageFlags::COMPUTE)
            .module(module)
            .name(c"main")
            .specialization_info(&spec_info);
        let info = [vk::ComputePipelineCreateInfo::default()
            .stage(stage)
            .layout(self.layout)];
        // SAFETY: valid module and layout.
        let result =
            unsafe { device.create_compute_pipelines(vk::PipelineCache::null(), &info, None) };
        // SAFETY: the module is no longer needed once the pipeline exists.
        unsafe { device.destroy_shader_module(module, None) };
        let pipes = result.map_err(|(_, e)| e).vk("vkCreateComputePipelines")?;
        Ok(pipes[0])
    }

    /// Destroys everything. The device must be idle.
    pub fn destroy(&mut self, device: &ash::Device) {
        // SAFETY: the caller waited for the device; null handles are no-ops.
        unsafe {
            for p in [
                self.edges,
                self.classify,
                self.anneal,
                self.anneal_wide,
                self.anneal_pairs,
                self.learn,
                self.classify4,
                self.learn4,
                self.replace4,
                self.edges4,
            ] {
                device.destroy_pipeline(p, None);
            }
            device.destroy_pipeline_layout(self.layout, None);
            device.destroy_descriptor_set_layout(self.set_layout, None);
        }
        self.edges = vk::Pipeline::null();
        self.classify = vk::Pipeline::null();
        self.anneal = vk::Pipeline::null();
        self.anneal_wide = vk::Pipeline::null();
        self.anneal_pairs = vk::Pipeline::null();
        self.learn = vk::Pipeline::null();
        self.classify4 = vk::Pipeline::null();
        self.learn4 = vk::Pipeline::null();
        self.replace4 = vk::Pipeline::null();
        self.edges4 = vk::Pipeline::null();
        self.layout = vk::PipelineLayout::null();
        self.set_layout = vk::DescriptorSetLayout::null();
    }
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

    /// Every SIMD group of learn4's walk stays within the loop-pass budget,
    /// up to 2^28 pixels (more than any device's texel-buffer limit lets a
    /// stream have), in a multiple of the threads.
    #[test]
    fn learn_groups_keep_each_simd_group_under_the_loop_limit() {
        let (run, lanes, wg) = (LEARN_RUN, 8, 64);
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
