//! The frame plan: what one submission of a stream runs, as a list of
//! operations built once per stream from the device's profile, with the
//! barriers derived from what each operation reads and writes
//! (src/kernels.rs declares the kernels'). How a plan is recorded into a
//! command buffer is src/stream/record.rs; what differs from frame to frame
//! (the learning mode, the mask, timestamps on or off) is an argument of
//! the recording, not a branch of the plan.

use ash::vk;

use crate::kernels::{Binding, Buf, Grid, Kernel};
use crate::profile::{learn_groups, AnnealShape, Profile};
use crate::vk::command::{dispatch_size, Hazard};

/// Which descriptor set of a slot a dispatch binds, that is where its
/// `Src` and `Dst` bindings point: the annealing ping-pong from p(b|v)
/// through the two state buffers, and the final state into the slot's
/// readback buffer (direct frames).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Route {
    StatToA = 0,
    AToB = 1,
    BToA = 2,
    FinalToReadback = 3,
}

/// The descriptor sets each slot has, one per [`Route`].
pub(crate) const ROUTES: usize = 4;

/// Where a frame's p(b) ends up after `dispatches` annealing dispatches,
/// and the set whose `Src` is it and whose `Dst` is the other state buffer
/// (learning's, where the output goes to that buffer).
pub(crate) fn final_route(dispatches: u32) -> (Route, Buf, Buf) {
    match dispatches {
        0 => (Route::StatToA, Buf::Stat, Buf::StateA),
        n if n % 2 == 1 => (Route::AToB, Buf::StateA, Buf::StateB),
        _ => (Route::BToA, Buf::StateB, Buf::StateA),
    }
}

/// A resource an operation touches: a stream buffer, the slot's readback
/// buffer, or the input and output buffers of a copy (staging, or the
/// caller's).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Res {
    Buf(Buf),
    Readback,
    Input,
    Output,
}

/// The push constants a dispatch takes (src/stream/record.rs makes them).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum PushKind {
    /// The frame's own.
    Frame,
    /// Classification, first applying the previous frame's deferred weight
    /// update where there is one (FLAG_PENDING, that frame's learning
    /// mode); with `update_only` that update alone.
    Classify { update_only: bool },
    /// This frame's weight update alone, now (stage tests).
    FlushThis,
    /// Annealing steps `step0 .. step0 + steps`.
    Anneal { step0: u32, steps: u32 },
}

/// One operation of a plan.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Op {
    /// The dependency on everything submitted before (the previous frame's
    /// accesses, or a caller's earlier work in the same queue).
    PreviousWork,
    /// Copies the frame from `Input` into `Frame`, then the mask from
    /// after it or, for a frame without one, clears it.
    Upload,
    /// Fills a buffer with zeros.
    Clear(Buf),
    /// A kernel.
    Dispatch {
        kernel: Kernel,
        /// The variant for widths that are a multiple of 4.
        wide: bool,
        route: Route,
        push: PushKind,
        groups: [u32; 3],
    },
    /// Copies p(obstacle) from a buffer to `Output`.
    Readback(Buf),
    /// The host reads a resource after the submission.
    HostRead(Res),
    /// Timestamp query `index` once earlier work has passed `stage`.
    Stamp(u32, vk::PipelineStageFlags2),
    /// A global memory barrier.
    Barrier(Hazard),
}

/// Timestamps a frame writes: its start, after the upload, after each of
/// the four stages, after the readback.
pub(crate) const TIMESTAMPS: u32 = 7;

/// Where a plan's frame comes from and its output goes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Io {
    /// The host wrote frame and mask into the device's buffers; learning
    /// writes the output into the slot's mapped readback buffer (a CPU
    /// device).
    Direct,
    /// Copies from a staging buffer, and into one for the host.
    Staged,
    /// Copies from and to a caller's buffers, which the caller reads
    /// (`Stream::record_into`).
    External,
    /// None: stages on whatever the buffers hold (stage tests).
    None,
}

/// What a plan runs.
#[derive(Clone, Copy, Debug)]
pub(crate) struct PlanSpec {
    pub io: Io,
    pub edges: bool,
    pub classify: bool,
    pub anneal: bool,
    pub learn: bool,
    /// Apply this frame's weight update in the same submission instead of
    /// leaving it to the next frame (stage tests).
    pub learn_now: bool,
}

impl PlanSpec {
    /// A whole frame.
    pub(crate) fn frame(io: Io) -> Self {
        PlanSpec {
            io,
            edges: true,
            classify: true,
            anneal: true,
            learn: true,
            learn_now: false,
        }
    }
}

/// A stream's geometry, as the plan needs it.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Geometry {
    pub width: u32,
    pub height: u32,
    pub k: u32,
    pub k_max: u32,
    pub tile_rows: u32,
    pub max_groups: [u32; 3],
}

impl Geometry {
    fn npix(&self) -> u32 {
        self.width * self.height
    }

    fn quads(&self) -> u32 {
        self.npix().div_ceil(4)
    }
}

/// learn's grid where it walks the frame in runs (a CPU device); None: one
/// invocation per quad.
pub(crate) fn learn_walk_groups(profile: &Profile, g: &Geometry) -> Option<u32> {
    profile.walk_learning.then(|| {
        learn_groups(
            g.quads(),
            crate::kernels::LEARN_RUN,
            profile.lanes(),
            profile.workgroup,
            profile.dispatch_threads(),
            g.k,
        )
    })
}

/// Replacement lists, each with its count: one per learn workgroup where it
/// walks the frame, else one.
pub(crate) fn replace_lists(profile: &Profile, g: &Geometry) -> u32 {
    learn_walk_groups(profile, g).unwrap_or(1)
}

/// The workgroups of `kernel`'s dispatch for a stream of geometry `g`, as
/// its registry entry's [`Grid`] says.
pub(crate) fn groups(kernel: Kernel, profile: &Profile, g: &Geometry) -> [u32; 3] {
    let grid = |items: u32| {
        dispatch_size(
            items,
            profile.workgroup,
            profile.dispatch_threads(),
            g.max_groups,
        )
    };
    match kernel.info().grid {
        Grid::Words => grid(g.npix().div_ceil(32)),
        Grid::Quads => grid(g.quads()),
        Grid::AnnealBlocks => profile
            .anneal
            .groups(g.width, g.height, g.tile_rows, g.max_groups),
        Grid::LearnQuads => match learn_walk_groups(profile, g) {
            Some(groups) => [groups, 1, 1],
            None => grid(g.quads()),
        },
        Grid::ReplaceList => [g.quads().div_ceil(profile.workgroup).clamp(1, 1024), 1, 1],
    }
}

/// A recorded submission's operations.
#[derive(Clone, Debug, Default)]
pub(crate) struct Plan {
    pub ops: Vec<Op>,
}

impl Plan {
    /// The plan of `spec` for a stream of geometry `g` on `profile`.
    pub(crate) fn build(profile: &Profile, g: &Geometry, spec: PlanSpec) -> Plan {
        type St = vk::PipelineStageFlags2;
        let dispatches = profile.anneal.dispatches(g.k_max);
        let (learn_route, _, out_buf) = final_route(dispatches);
        let dispatch = |kernel, route, push| Op::Dispatch {
            kernel,
            wide: false,
            route,
            push,
            groups: groups(kernel, profile, g),
        };
        let mut ops = vec![Op::Stamp(0, St::TOP_OF_PIPE), Op::PreviousWork];
        if matches!(spec.io, Io::Staged | Io::External) {
            ops.push(Op::Upload);
        }
        if spec.learn {
            // learn appends to the replacement lists from zero.
            ops.push(Op::Clear(Buf::ReplaceCount));
        }
        ops.push(Op::Stamp(1, St::ALL_TRANSFER));
        // Edges and classification are independent: no barrier between.
        if spec.edges {
            ops.push(dispatch(Kernel::Edges, Route::StatToA, PushKind::Frame));
        }
        ops.push(Op::Stamp(2, St::COMPUTE_SHADER));
        // Classification's Src is the previous frame's final state, for the
        // deferred update.
        let classify = PushKind::Classify { update_only: false };
        if spec.classify {
            ops.push(dispatch(Kernel::Classify, learn_route, classify));
        }
        ops.push(Op::Stamp(3, St::COMPUTE_SHADER));
        if spec.anneal {
            let shape = profile.anneal;
            // The tiles path's four-pixel loads and stores.
            let wide = matches!(shape, AnnealShape::Tiles { .. }) && g.width % 4 == 0;
            for n in 0..dispatches {
                let step0 = n * shape.steps();
                let route = match n {
                    0 => Route::StatToA,
                    n if n % 2 == 1 => Route::AToB,
                    _ => Route::BToA,
                };
                let steps = shape.steps().min(g.k_max - step0);
                ops.push(Op::Dispatch {
                    kernel: Kernel::Anneal,
                    wide,
                    route,
                    push: PushKind::Anneal { step0, steps },
                    groups: groups(Kernel::Anneal, profile, g),
                });
            }
        }
        ops.push(Op::Stamp(4, St::COMPUTE_SHADER));
        if spec.learn {
            // Direct frames: learning writes the output into the readback
            // buffer.
            let route = if spec.io == Io::Direct {
                Route::FinalToReadback
            } else {
                learn_route
            };
            ops.push(dispatch(Kernel::Learn, route, PushKind::Frame));
            if !profile.walk_learning {
                ops.push(dispatch(Kernel::Replace, route, PushKind::Frame));
            }
            if spec.learn_now {
                ops.push(dispatch(Kernel::Classify, learn_route, PushKind::FlushThis));
            }
        }
        ops.push(Op::Stamp(5, St::COMPUTE_SHADER));
        match spec.io {
            Io::Direct => ops.push(Op::HostRead(Res::Readback)),
            Io::Staged => {
                ops.push(Op::Readback(out_buf));
                ops.push(Op::HostRead(Res::Output));
            }
            Io::External => ops.push(Op::Readback(out_buf)),
            Io::None => {}
        }
        ops.push(Op::Stamp(6, St::ALL_COMMANDS));
        Plan {
            ops: with_barriers(&ops, dispatches),
        }
    }

    /// The previous frame's deferred weight update alone (before the model
    /// is read, or stages run alone).
    pub(crate) fn flush(profile: &Profile, g: &Geometry) -> Plan {
        let dispatches = profile.anneal.dispatches(g.k_max);
        let ops = [
            Op::PreviousWork,
            Op::Dispatch {
                kernel: Kernel::Classify,
                wide: false,
                route: final_route(dispatches).0,
                push: PushKind::Classify { update_only: true },
                groups: groups(Kernel::Classify, profile, g),
            },
        ];
        Plan {
            ops: with_barriers(&ops, dispatches),
        }
    }
}

/// The pipeline stage class of an operation, for barriers.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Class {
    Copy,
    Clear,
    Compute,
    Host,
}

impl Class {
    fn stage(self) -> vk::PipelineStageFlags2 {
        type S = vk::PipelineStageFlags2;
        match self {
            Class::Copy => S::COPY,
            // Khronos validation of Vulkan 1.3.239 tracks fills in the copy
            // stage; the spec puts them in CLEAR: name both.
            Class::Clear => S::from_raw(S::CLEAR.as_raw() | S::COPY.as_raw()),
            Class::Compute => S::COMPUTE_SHADER,
            Class::Host => S::HOST,
        }
    }

    fn write_access(self) -> vk::AccessFlags2 {
        type A = vk::AccessFlags2;
        match self {
            Class::Copy | Class::Clear => A::TRANSFER_WRITE,
            Class::Compute => A::SHADER_STORAGE_WRITE,
            Class::Host => A::HOST_WRITE,
        }
    }

    fn access(self, reads: bool, writes: bool) -> vk::AccessFlags2 {
        type A = vk::AccessFlags2;
        let read = match self {
            Class::Copy => A::TRANSFER_READ,
            Class::Clear => A::NONE,
            Class::Compute => A::SHADER_STORAGE_READ,
            Class::Host => A::HOST_READ,
        };
        let mut a = A::NONE;
        if reads {
            a |= read;
        }
        if writes {
            a |= self.write_access();
        }
        a
    }
}

/// What an operation reads and writes.
struct Access {
    class: Class,
    reads: Vec<Res>,
    writes: Vec<Res>,
}

/// The physical resources of a binding through `route`, after
/// `dispatches` annealing dispatches.
fn resolve(binding: Binding, route: Route, dispatches: u32) -> Res {
    let (src, dst) = match route {
        Route::StatToA => (Buf::Stat, Res::Buf(Buf::StateA)),
        Route::AToB => (Buf::StateA, Res::Buf(Buf::StateB)),
        Route::BToA => (Buf::StateB, Res::Buf(Buf::StateA)),
        Route::FinalToReadback => (final_route(dispatches).1, Res::Readback),
    };
    match binding {
        Binding::Buf(b) => Res::Buf(b),
        Binding::Src => Res::Buf(src),
        Binding::Dst => dst,
    }
}

fn access(op: &Op, dispatches: u32) -> Option<Access> {
    let bufs = |v: &[Buf]| v.iter().map(|&b| Res::Buf(b)).collect::<Vec<_>>();
    Some(match *op {
        Op::Upload => Access {
            class: Class::Copy,
            reads: vec![Res::Input],
            writes: bufs(&[Buf::Frame, Buf::Mask]),
        },
        Op::Clear(b) => Access {
            class: Class::Clear,
            reads: vec![],
            writes: vec![Res::Buf(b)],
        },
        Op::Dispatch { kernel, route, .. } => {
            let info = kernel.info();
            let map = |v: &[Binding]| v.iter().map(|&b| resolve(b, route, dispatches)).collect();
            Access {
                class: Class::Compute,
                reads: map(info.reads),
                writes: map(info.writes),
            }
        }
        Op::Readback(b) => Access {
            class: Class::Copy,
            reads: vec![Res::Buf(b)],
            writes: vec![Res::Output],
        },
        Op::HostRead(r) => Access {
            class: Class::Host,
            reads: vec![r],
            writes: vec![],
        },
        Op::PreviousWork | Op::Stamp(..) | Op::Barrier(_) => return None,
    })
}

/// The dependency on all earlier submitted work: every stage and write a
/// plan makes before every stage and access of this one.
pub(crate) fn previous_work() -> Hazard {
    crate::vk::command::PREVIOUS_FRAME
}

/// `ops` with a barrier before each operation that reads what an earlier
/// operation wrote, or writes what one read or wrote, unless a barrier
/// since then already made that access visible to the operation's stage.
/// A barrier's source scope is every earlier operation not yet visible to
/// that stage, its destination the operation's own stage and accesses.
fn with_barriers(ops: &[Op], dispatches: u32) -> Vec<Op> {
    let mut out = Vec::with_capacity(ops.len() + 8);
    // Every access so far, with the stage classes a barrier has made it
    // visible to.
    let mut done: Vec<(Access, Vec<Class>)> = Vec::new();
    for op in ops {
        if *op == Op::PreviousWork {
            done.clear();
            out.push(Op::Barrier(previous_work()));
            continue;
        }
        let Some(a) = access(op, dispatches) else {
            out.push(*op);
            continue;
        };
        let conflicts = |s: &Access| {
            a.reads.iter().any(|r| s.writes.contains(r))
                || a.writes
                    .iter()
                    .any(|w| s.writes.contains(w) || s.reads.contains(w))
        };
        let hazard = done
            .iter()
            .any(|(s, visible)| !visible.contains(&a.class) && conflicts(s));
        if hazard {
            let mut h = Hazard {
                src_stage: vk::PipelineStageFlags2::NONE,
                src_access: vk::AccessFlags2::NONE,
                dst_stage: a.class.stage(),
                dst_access: a.class.access(!a.reads.is_empty(), !a.writes.is_empty()),
            };
            for (s, visible) in &mut done {
                if !visible.contains(&a.class) {
                    h.src_stage |= s.class.stage();
                    if !s.writes.is_empty() {
                        h.src_access |= s.class.write_access();
                    }
                    visible.push(a.class);
                }
            }
            out.push(Op::Barrier(h));
        }
        done.push((a, Vec::new()));
        out.push(*op);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn profile(cpu: bool) -> Profile {
        Profile {
            workgroup: 64,
            subgroup: if cpu { 8 } else { 32 },
            cpu_threads: if cpu { 2 } else { 0 },
            anneal: if cpu {
                AnnealShape::Tiles { workgroup: 8 }
            } else {
                AnnealShape::Rows {
                    width: 64,
                    rows: 16,
                    halo: 4,
                    subgroups: true,
                }
            },
            walk_learning: cpu,
            direct_frames: cpu,
        }
    }

    fn geometry(width: u32, height: u32) -> Geometry {
        Geometry {
            width,
            height,
            k: 10,
            k_max: 20,
            tile_rows: 60,
            max_groups: [65_535; 3],
        }
    }

    fn kernels(plan: &Plan) -> Vec<Kernel> {
        plan.ops
            .iter()
            .filter_map(|op| match op {
                Op::Dispatch { kernel, .. } => Some(*kernel),
                _ => None,
            })
            .collect()
    }

    fn barriers_before(plan: &Plan) -> Vec<Kernel> {
        plan.ops
            .windows(2)
            .filter_map(|w| match (w[0], w[1]) {
                (Op::Barrier(_), Op::Dispatch { kernel, .. }) => Some(kernel),
                _ => None,
            })
            .collect()
    }

    /// A GPU frame: upload, edges and classification without a barrier
    /// between them, five annealing dispatches each after a barrier,
    /// learn then replace, readback.
    #[test]
    fn a_gpu_frame_orders_its_passes_by_their_buffers() {
        let plan = Plan::build(
            &profile(false),
            &geometry(320, 240),
            PlanSpec::frame(Io::Staged),
        );
        use Kernel::*;
        assert_eq!(
            kernels(&plan),
            [Edges, Classify, Anneal, Anneal, Anneal, Anneal, Anneal, Learn, Replace]
        );
        // Edges after the upload; not classification after edges.
        assert_eq!(
            barriers_before(&plan),
            [Edges, Anneal, Anneal, Anneal, Anneal, Anneal, Learn, Replace]
        );
        let n = plan.ops.len();
        assert!(
            matches!(plan.ops[n - 3], Op::Barrier(h) if h.dst_stage == vk::PipelineStageFlags2::HOST)
        );
        assert!(plan.ops.contains(&Op::Readback(Buf::StateB)));
    }

    /// A CPU device's direct frame: no upload, learn's walk with no
    /// replace pass, the output straight into the readback buffer and one
    /// barrier to the host.
    #[test]
    fn a_cpu_frame_learns_in_one_pass_into_the_readback_buffer() {
        let plan = Plan::build(
            &profile(true),
            &geometry(320, 240),
            PlanSpec::frame(Io::Direct),
        );
        use Kernel::*;
        assert_eq!(
            kernels(&plan),
            [Edges, Classify, Anneal, Anneal, Anneal, Anneal, Anneal, Learn]
        );
        assert!(!plan.ops.contains(&Op::Upload));
        assert!(plan.ops.iter().any(|op| matches!(
            op,
            Op::Dispatch {
                kernel: Learn,
                route: Route::FinalToReadback,
                ..
            }
        )));
        assert!(plan.ops.iter().all(|op| !matches!(
            op,
            Op::Dispatch {
                kernel: Anneal,
                wide: false,
                ..
            }
        )));
        // An odd width takes the tiles path for any width.
        let plan = Plan::build(
            &profile(true),
            &geometry(321, 241),
            PlanSpec::frame(Io::Direct),
        );
        assert!(plan.ops.iter().any(|op| matches!(
            op,
            Op::Dispatch {
                kernel: Anneal,
                wide: false,
                ..
            }
        )));
    }

    /// Every write is separated from each later access of the same resource
    /// by a barrier whose source scope holds the write and whose
    /// destination holds the access, in every plan.
    #[test]
    fn every_hazard_has_a_barrier() {
        for cpu in [false, true] {
            for io in [Io::Direct, Io::Staged, Io::External, Io::None] {
                for (w, h) in [(320, 240), (7, 3)] {
                    let g = geometry(w, h);
                    let mut spec = PlanSpec::frame(io);
                    spec.learn_now = io == Io::None;
                    let plans = [
                        Plan::build(&profile(cpu), &g, spec),
                        Plan::flush(&profile(cpu), &g),
                    ];
                    for plan in plans {
                        check_barriers(&plan);
                    }
                }
            }
        }
    }

    fn check_barriers(plan: &Plan) {
        let ops = &plan.ops;
        for (i, op) in ops.iter().enumerate() {
            let Some(w) = access(op, 5) else { continue };
            for (j, later) in ops.iter().enumerate().skip(i + 1) {
                let Some(x) = access(later, 5) else { continue };
                let raw_waw = x
                    .reads
                    .iter()
                    .chain(&x.writes)
                    .any(|r| w.writes.contains(r));
                let war = x.writes.iter().any(|r| w.reads.contains(r));
                if !raw_waw && !war {
                    continue;
                }
                let covered = ops[i + 1..j].iter().any(|b| match b {
                    Op::Barrier(h) => {
                        h.src_stage.contains(w.class.stage())
                            && h.dst_stage.contains(x.class.stage())
                            && (!raw_waw || h.src_access.contains(w.class.write_access()))
                    }
                    _ => false,
                });
                assert!(covered, "{later:?} after {op:?}: no barrier between");
            }
        }
    }
}
