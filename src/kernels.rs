//! The kernel registry: every compute kernel with the buffers it reads and
//! writes and how its dispatch is sized, the buffers of a stream, the
//! push constants all kernels share, and which SPIR-V and specialization
//! constants each kernel gets on a device ([`pipeline_specs`]).
//!
//! The frame plan (src/plan.rs) is built from these declarations: its
//! barriers come from the read and write sets, so a kernel that reads or
//! writes a buffer it does not declare here is a bug that synchronization
//! validation reports.

use crate::params::{Criterion, FrameLearning, Params};
use crate::profile::{AnnealShape, Profile};
use crate::shaders;

/// The device buffers of a stream, numbered as the storage bindings of
/// glsl/common.glsl. Every per-pixel buffer is padded to whole quads.
#[doc(hidden)]
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Buf {
    /// Frame, packed RGBA8, 4 B/px.
    Frame = 0,
    /// Prototypes, packed RGBA8, the slots in two halves, each
    /// prototype-major within 32-pixel blocks
    /// ([`model_index`](crate::layout::model_index)), 4k B/px; where that
    /// exceeds a buffer, groups of slots in buffers of their own
    /// ([`ModelChunks`](crate::layout::ModelChunks)), this the first.
    Protos = 1,
    /// Weights, f32, laid out (and split) as the prototypes, 4k B/px.
    Weights = 2,
    /// Edge flags, 1 bit/px.
    Bits = 3,
    /// p(b|v) from classification, f32.
    Stat = 4,
    /// Annealing state A, f32.
    StateA = 5,
    /// Annealing state B, f32.
    StateB = 6,
    /// Classification winner and flags, 1 B/px.
    Aux = 7,
    /// Known-pixel mask (the robot), 1 bit/px.
    Mask = 8,
    /// The quads learning listed for prototype replacement, one `u32`
    /// each (glsl/learn.comp), 1 B/px.
    Replace = 9,
    /// The lengths of `Replace`'s lists, one `u32` each: one list on a GPU,
    /// one per learn workgroup where learning walks the frame (a CPU
    /// device).
    ReplaceCount = 10,
    /// Slots in use per pixel, 1 B/px: 1 + the highest occupied slot, 0
    /// for none (every slot from it on is empty; the prototype loops stop
    /// there). Kept by glsl/replace.glsl, derived by `Stream::set_model`.
    Slots = 11,
}

/// Every buffer, in binding order.
pub(crate) const ALL_BUFS: [Buf; 12] = [
    Buf::Frame,
    Buf::Protos,
    Buf::Weights,
    Buf::Bits,
    Buf::Stat,
    Buf::StateA,
    Buf::StateB,
    Buf::Aux,
    Buf::Mask,
    Buf::Replace,
    Buf::ReplaceCount,
    Buf::Slots,
];

impl Buf {
    /// What the buffer is, for allocation errors.
    pub(crate) fn name(self) -> &'static str {
        match self {
            Buf::Frame => "frame",
            Buf::Protos => "prototypes",
            Buf::Weights => "weights",
            Buf::Bits => "edge bits",
            Buf::Stat => "p(b|v)",
            Buf::StateA => "state A",
            Buf::StateB => "state B",
            Buf::Aux => "aux",
            Buf::Mask => "known mask",
            Buf::Replace => "replacement list",
            Buf::ReplaceCount => "replacement count",
            Buf::Slots => "slots in use",
        }
    }

    /// Bytes of the buffer for `npix` pixels of `k` prototypes, with
    /// `lists` replacement lists.
    pub(crate) fn bytes(self, npix: u64, k: u64, lists: u64) -> u64 {
        let quads = npix.div_ceil(4);
        match self {
            // Whole quads: the quad kernels load and store four at a time.
            Buf::Frame | Buf::Stat | Buf::StateA | Buf::StateB => 16 * quads,
            // Whole 32-pixel blocks (`model_index`).
            Buf::Protos | Buf::Weights => 4 * k * npix.next_multiple_of(32),
            Buf::Bits | Buf::Mask => 4 * npix.div_ceil(32),
            Buf::Aux | Buf::Replace | Buf::Slots => 4 * quads,
            Buf::ReplaceCount => 4 * lists.max(1),
        }
    }
}

/// What a kernel binds: a stream buffer, or the state buffers a
/// descriptor set routes as its source and destination (the annealing
/// ping-pong; src/plan.rs `Route`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Binding {
    Buf(Buf),
    /// Storage binding 5 and its texel views: the pass's input state.
    Src,
    /// Storage binding 6: the pass's output state (or a readback buffer).
    Dst,
}

use Binding::{Dst, Src};
const fn b(buf: Buf) -> Binding {
    Binding::Buf(buf)
}

/// The compute kernels, one per stage and replacement's second pass on a
/// GPU.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub(crate) enum Kernel {
    Edges,
    Classify,
    Anneal,
    Learn,
    Replace,
}

/// A kernel's declaration.
pub(crate) struct KernelInfo {
    pub name: &'static str,
    /// What it may read, and what it may write (read-modify-writes in both).
    pub reads: &'static [Binding],
    pub writes: &'static [Binding],
    /// How its dispatch is sized (src/plan.rs `groups`).
    pub grid: Grid,
}

/// How a kernel's dispatch is sized.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Grid {
    /// One invocation per 32-pixel word of edge bits.
    Words,
    /// One invocation per quad.
    Quads,
    /// The annealing path's blocks (rows) or tiles.
    AnnealBlocks,
    /// One invocation per quad, or where learning walks the frame (a CPU
    /// device) the walk's few workgroups.
    LearnQuads,
    /// A fixed grid that walks the replacement list: a workgroup per
    /// workgroup of quads of a first frame, at most 1,024.
    ReplaceList,
}

impl Kernel {
    pub(crate) fn info(self) -> &'static KernelInfo {
        match self {
            Kernel::Edges => &EDGES,
            Kernel::Classify => &CLASSIFY,
            Kernel::Anneal => &ANNEAL,
            Kernel::Learn => &LEARN,
            Kernel::Replace => &REPLACE,
        }
    }
}

const EDGES: KernelInfo = KernelInfo {
    name: "edges",
    reads: &[b(Buf::Frame)],
    writes: &[b(Buf::Bits)],
    grid: Grid::Words,
};

// With FLAG_PENDING it also applies the previous frame's
// weight update from that frame's final state (Src) and aux.
const CLASSIFY: KernelInfo = KernelInfo {
    name: "classify",
    reads: &[
        b(Buf::Frame),
        b(Buf::Protos),
        b(Buf::Weights),
        b(Buf::Slots),
        b(Buf::Aux),
        Src,
    ],
    writes: &[b(Buf::Weights), b(Buf::Stat), b(Buf::Aux)],
    grid: Grid::Quads,
};

const ANNEAL: KernelInfo = KernelInfo {
    name: "anneal",
    reads: &[Src, b(Buf::Stat), b(Buf::Bits), b(Buf::Mask)],
    writes: &[Dst],
    grid: Grid::AnnealBlocks,
};

/// What prototype replacement reads (glsl/replace.glsl), in replace.comp
/// and, where learning walks the frame, in learn.comp itself.
const REPLACEMENT_READS: &[Binding] = &[
    Src,
    b(Buf::Frame),
    b(Buf::Aux),
    b(Buf::Mask),
    b(Buf::Protos),
    b(Buf::Weights),
    b(Buf::Slots),
    b(Buf::Replace),
    b(Buf::ReplaceCount),
];

// Learn also replaces on a CPU device (the walk); the reads and
// writes are those of both passes.
const LEARN: KernelInfo = KernelInfo {
    name: "learn",
    reads: REPLACEMENT_READS,
    writes: &[
        Dst,
        b(Buf::Aux),
        b(Buf::Replace),
        b(Buf::ReplaceCount),
        b(Buf::Protos),
        b(Buf::Weights),
        b(Buf::Slots),
    ],
    grid: Grid::LearnQuads,
};

const REPLACE: KernelInfo = KernelInfo {
    name: "replace",
    reads: REPLACEMENT_READS,
    writes: &[b(Buf::Aux), b(Buf::Protos), b(Buf::Weights), b(Buf::Slots)],
    grid: Grid::ReplaceList,
};

/// One pipeline to build: a kernel's SPIR-V and its specialization
/// constants 0, 1, … (constant 0 is always the workgroup width), `wide`
/// for the annealing tiles path specialized to widths that are a multiple
/// of 4.
pub(crate) struct PipelineSpec {
    pub kernel: Kernel,
    pub wide: bool,
    /// The model split over several buffers: specialization constant
    /// `SPLIT_MODEL` (glsl/common.glsl) set, for the kernels that read the
    /// model ([`split_pipeline_specs`]).
    pub split: bool,
    pub spirv: &'static [u32],
    pub spec: Vec<u32>,
}

/// Quads per run of learn's walk on a CPU device (glsl/learn.comp `RUN`).
pub(crate) const LEARN_RUN: u32 = 256;

/// The pipelines a device profile runs: one per kernel, the annealing
/// kernel's tiles path twice (any width, and widths that are a multiple
/// of 4), replace only where learning does not walk the frame.
pub(crate) fn pipeline_specs(profile: &Profile) -> Vec<PipelineSpec> {
    let wg = profile.workgroup;
    let one = |kernel, spirv| PipelineSpec {
        kernel,
        wide: false,
        split: false,
        spirv,
        spec: vec![wg],
    };
    let mut specs = vec![
        one(Kernel::Edges, shaders::EDGES),
        one(Kernel::Classify, shaders::CLASSIFY),
    ];
    match profile.anneal {
        AnnealShape::Tiles { workgroup } => {
            for wide in [false, true] {
                specs.push(PipelineSpec {
                    kernel: Kernel::Anneal,
                    wide,
                    split: false,
                    spirv: shaders::ANNEAL_PORTABLE,
                    // ROWS and HALO only size the rows path's shared
                    // memory, which the tiles path leaves unused.
                    spec: vec![workgroup, 1, 1, 1, u32::from(wide)],
                });
            }
        }
        AnnealShape::Rows {
            width,
            rows,
            halo,
            subgroups,
        } => specs.push(PipelineSpec {
            kernel: Kernel::Anneal,
            wide: false,
            split: false,
            spirv: if subgroups {
                shaders::ANNEAL
            } else {
                shaders::ANNEAL_PORTABLE
            },
            spec: vec![width, rows, halo, 0, 0],
        }),
    }
    let run = if profile.walk_learning { LEARN_RUN } else { 0 };
    specs.push(PipelineSpec {
        kernel: Kernel::Learn,
        wide: false,
        split: false,
        spirv: shaders::LEARN,
        spec: vec![wg, run, profile.lanes()],
    });
    if !profile.walk_learning {
        specs.push(one(Kernel::Replace, shaders::REPLACE));
    }
    specs
}

/// The pipelines of the kernels that read the model, built where a
/// stream's model is split over several buffers (src/layout.rs
/// `ModelChunks`): their slot loops then also walk the buffers past the
/// first, code that a stream whose model fits one buffer does not run (on
/// a CPU driver, code skipped at run time still costs its instructions).
pub(crate) fn split_pipeline_specs(profile: &Profile) -> Vec<PipelineSpec> {
    let model = [Kernel::Classify, Kernel::Learn, Kernel::Replace];
    pipeline_specs(profile)
        .into_iter()
        .filter(|s| model.contains(&s.kernel))
        .map(|s| PipelineSpec { split: true, ..s })
        .collect()
}

/// Specialization constant `SPLIT_MODEL` (glsl/common.glsl).
pub(crate) const SPLIT_MODEL_ID: u32 = 8;

/// Push constants of every kernel; layout of `Push` in glsl/common.glsl.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct Push {
    pub width: u32,
    pub height: u32,
    pub npix: u32,
    pub k: u32,
    pub inv_two_sigma2: f32,
    pub active_dist2: u32,
    pub novelty: f32,
    pub edge_threshold: u32,
    pub w_stat: f32,
    pub w_spat: f32,
    pub temperature: f32,
    pub beta: f32,
    pub theta_replace: f32,
    pub w_new: f32,
    pub flags: u32,
    pub inv_k: f32,
    pub k_max: u32,
    pub inv_k_max: f32,
    /// First annealing step of a dispatch.
    pub step0: u32,
    /// Annealing steps of a dispatch.
    pub steps: u32,
    /// Output calibration slope and offset (FLAG_CALIBRATE).
    pub calibration_a: f32,
    pub calibration_b: f32,
    /// Tile height of the annealing kernel's tiles path (`tile_rows`).
    pub tile_rows: u32,
    /// The model's split over buffers (src/layout.rs `ModelChunks`):
    /// slots per group, the group multiplier, the last group, its first
    /// block, and the buffers.
    pub model_per: u32,
    pub model_mul: u32,
    pub model_last: u32,
    pub model_base: u32,
    pub model_buffers: u32,
}

/// Size of the push-constant block.
pub(crate) const PUSH_SIZE: u32 = 112;
const _: () = assert!(std::mem::size_of::<Push>() == PUSH_SIZE as usize);

const FLAG_CONDITIONAL: u32 = 1;
const FLAG_PAPER_EQ3: u32 = 2;
const FLAG_POSTERIOR: u32 = 4;
const FLAG_CALIBRATE: u32 = 8;
/// classify: apply the previous frame's deferred weight update first.
pub(crate) const FLAG_PENDING: u32 = 16;
/// classify: that update alone (a flush), no classification stored.
pub(crate) const FLAG_UPDATE_ONLY: u32 = 32;
/// The frame has no mask and the mask buffer is cleared (glsl/common.glsl
/// `load_mask_if_any`).
pub(crate) const FLAG_NO_MASK: u32 = 64;

impl Push {
    pub(crate) fn new(params: &Params, width: u32, height: u32, mode: FrameLearning) -> Self {
        let mut flags = 0;
        if mode.conditional {
            flags |= FLAG_CONDITIONAL;
        }
        if mode.posterior {
            flags |= FLAG_POSTERIOR;
        }
        if params.criterion == Criterion::PaperEq3 {
            flags |= FLAG_PAPER_EQ3;
        }
        if params.calibrates() {
            flags |= FLAG_CALIBRATE;
        }
        Push {
            width,
            height,
            npix: width * height,
            k: params.k,
            inv_two_sigma2: params.inv_two_sigma2(),
            active_dist2: params.active_dist2(),
            novelty: params.novelty,
            edge_threshold: params.edge_threshold(),
            w_stat: params.w_stat,
            w_spat: params.w_spat,
            temperature: params.t0,
            beta: params.beta,
            theta_replace: params.theta_replace,
            w_new: mode.w_new,
            flags,
            inv_k: 1.0 / params.k as f32,
            k_max: params.k_max,
            inv_k_max: params.inv_k_max(),
            step0: 0,
            steps: 0,
            calibration_a: params.calibration_a,
            calibration_b: params.calibration_b,
            tile_rows: 0,
            model_per: 0,
            model_mul: 0,
            model_last: 0,
            model_base: 0,
            model_buffers: 0,
        }
    }

    pub(crate) fn bytes(&self) -> &[u8] {
        // SAFETY: repr(C) struct of 4-byte scalars, no padding.
        unsafe {
            std::slice::from_raw_parts(
                (self as *const Push).cast::<u8>(),
                std::mem::size_of::<Push>(),
            )
        }
    }
}
