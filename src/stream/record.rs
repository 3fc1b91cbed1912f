//! Recording a [`Plan`] into a command buffer: every operation in order,
//! with what differs per frame (learning modes, mask, timestamps, the
//! buffers of a copy) taken from [`FrameArgs`].

use ash::vk;

use super::Stream;
use crate::error::Result;
use crate::kernels::{Buf, Push, FLAG_NO_MASK, FLAG_PENDING, FLAG_UPDATE_ONLY};
use crate::params::FrameLearning;
use crate::plan::{Io, Op, Plan, PushKind, TIMESTAMPS};

/// What one recording of a plan takes besides the plan.
#[derive(Clone, Copy, Debug)]
pub(super) struct FrameArgs {
    /// The slot whose descriptor sets (direct frames) and queries it uses.
    pub slot: usize,
    /// Where the frame comes from and goes; direct frames bind the slot's
    /// own sets, everything else the first slot's.
    pub io: Io,
    /// The frame's learning mode.
    pub mode: FrameLearning,
    /// The previous frame's weight update, still to apply.
    pub deferred: Option<FrameLearning>,
    /// The frame has a known-pixel mask (copied after the frame); without
    /// one the mask is clear and learning does not load it.
    pub mask: bool,
    pub timestamps: bool,
    /// A copy's source (frame, then mask) and destination, with offsets.
    pub input: Option<(vk::Buffer, u64)>,
    pub output: Option<(vk::Buffer, u64)>,
}

impl Stream {
    /// The push constants of a frame learning in `mode`, with this
    /// stream's tile height and model split.
    pub(super) fn push(&self, mode: FrameLearning) -> Push {
        let mut push = Push::new(&self.params, self.width, self.height, mode);
        push.tile_rows = self.geometry.tile_rows;
        let c = &self.chunks;
        // Each below 2^31: at most 16 slots, 2^31 pixels (`Stream::new`).
        push.model_per = c.per as u32;
        push.model_mul = c.mul();
        push.model_last = (c.groups - 1) as u32;
        push.model_base = c.last_base() as u32;
        push.model_buffers = c.buffers as u32;
        push
    }

    fn push_of(&self, kind: PushKind, a: &FrameArgs) -> Push {
        let frame = || {
            let mut p = self.push(a.mode);
            // A frame from the host or a copy without a mask has it cleared
            // (stage tests write it themselves).
            if !a.mask && a.io != Io::None {
                p.flags |= FLAG_NO_MASK;
            }
            p
        };
        match kind {
            PushKind::Frame => frame(),
            PushKind::Anneal { step0, steps } => {
                let mut p = frame();
                p.step0 = step0;
                p.steps = steps;
                p
            }
            PushKind::Classify { update_only } => match a.deferred {
                Some(mode) => {
                    let mut p = self.push(mode);
                    p.flags |= FLAG_PENDING;
                    if update_only {
                        p.flags |= FLAG_UPDATE_ONLY;
                    }
                    p
                }
                None => self.push(a.mode),
            },
            PushKind::FlushThis => {
                let mut p = self.push(a.mode);
                p.flags |= FLAG_PENDING | FLAG_UPDATE_ONLY;
                p
            }
        }
    }

    /// Records `plan` into `cb`.
    ///
    /// # Safety
    /// `cb` must be recording on this stream's device; the buffers of
    /// `a.input` and `a.output` must be valid and large enough.
    pub(super) unsafe fn record(
        &self,
        cb: vk::CommandBuffer,
        plan: &Plan,
        a: &FrameArgs,
    ) -> Result<()> {
        let ctx = &self.ctx;
        let d = &ctx.device;
        let s2 = &ctx.sync2;
        let queries = self.slots[a.slot].queries.filter(|_| a.timestamps);
        let set_slot = if a.io == Io::Direct { a.slot } else { 0 };
        let sets = &self.slots[set_slot].sets;
        let buf = |b: Buf| self.bufs[b as usize].buffer;
        let bytes = 4 * self.npix() as u64;
        let layout = ctx.pipelines.layout;
        // SAFETY: `cb` is recording (caller's contract); every handle
        // belongs to this stream or is the caller's, valid by contract.
        unsafe {
            if let Some(pool) = queries {
                d.cmd_reset_query_pool(cb, pool, 0, TIMESTAMPS);
            }
            for op in &plan.ops {
                match *op {
                    Op::Stamp(q, stage) => {
                        if let Some(pool) = queries {
                            s2.timestamp(d, cb, stage, pool, q);
                        }
                    }
                    Op::Barrier(h) => s2.barrier(d, cb, h),
                    Op::PreviousWork | Op::HostRead(_) => {}
                    Op::Upload => {
                        let Some((src, offset)) = a.input else {
                            continue;
                        };
                        let region = [vk::BufferCopy::default().src_offset(offset).size(bytes)];
                        d.cmd_copy_buffer(cb, src, buf(Buf::Frame), &region);
                        if a.mask {
                            let region = [vk::BufferCopy::default()
                                .src_offset(offset + bytes)
                                .size(self.bufs[Buf::Mask as usize].size)];
                            d.cmd_copy_buffer(cb, src, buf(Buf::Mask), &region);
                        } else {
                            d.cmd_fill_buffer(cb, buf(Buf::Mask), 0, vk::WHOLE_SIZE, 0);
                        }
                    }
                    Op::Clear(b) => d.cmd_fill_buffer(cb, buf(b), 0, vk::WHOLE_SIZE, 0),
                    Op::Dispatch {
                        kernel,
                        wide,
                        route,
                        push,
                        groups: [x, y, z],
                    } => {
                        let split = self.chunks.buffers > 1;
                        let pipeline = ctx.pipelines.get(kernel, wide, split)?;
                        let push = self.push_of(push, a);
                        let compute = vk::PipelineBindPoint::COMPUTE;
                        d.cmd_bind_pipeline(cb, compute, pipeline);
                        d.cmd_bind_descriptor_sets(
                            cb,
                            compute,
                            layout,
                            0,
                            &[sets[route as usize]],
                            &[],
                        );
                        d.cmd_push_constants(
                            cb,
                            layout,
                            vk::ShaderStageFlags::COMPUTE,
                            0,
                            push.bytes(),
                        );
                        d.cmd_dispatch(cb, x, y, z);
                    }
                    Op::Readback(b) => {
                        if let Some((dst, offset)) = a.output {
                            let region = [vk::BufferCopy::default().dst_offset(offset).size(bytes)];
                            d.cmd_copy_buffer(cb, buf(b), dst, &region);
                        }
                    }
                }
            }
        }
        Ok(())
    }
}
