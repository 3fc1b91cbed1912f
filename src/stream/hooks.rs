//! Test hooks of a stream: stages run alone on whatever the buffers hold,
//! and the buffers filled, written and read directly (tests poison outputs
//! before a dispatch and compare every buffer with the reference).

use ash::vk;
use gpu_allocator::MemoryLocation;

use super::{Stage, Stream, Timings};
use crate::error::{Error, Result};
use crate::kernels::Buf;
use crate::params::FrameLearning;
use crate::plan::{final_route, Io, Plan, PlanSpec};
use crate::vk::memory::Buffer;

use super::record::FrameArgs;

impl Stream {
    /// Runs some stages on whatever the buffers hold (for stage tests):
    /// `Stage::Learn` learns in the mode of the current frame index and
    /// applies its weight update at once; no upload or readback happens,
    /// and the frame counter does not move.
    #[doc(hidden)]
    pub fn run_stages(&mut self, stages: &[Stage]) -> Result<Option<Timings>> {
        self.idle()?;
        self.apply_deferred()?;
        let slot = self.next_slot();
        let spec = PlanSpec {
            io: Io::None,
            edges: stages.contains(&Stage::Edges),
            classify: stages.contains(&Stage::Classify),
            anneal: stages.contains(&Stage::Anneal),
            learn: stages.contains(&Stage::Learn),
            learn_now: true,
        };
        let plan = Plan::build(&self.ctx.profile, &self.geometry, spec);
        let args = FrameArgs {
            slot,
            io: Io::None,
            mode: FrameLearning::for_frame(&self.params, self.frame_index),
            deferred: None,
            mask: false,
            timestamps: true,
            input: None,
            output: None,
        };
        self.rerecord(|s, cb| {
            // SAFETY: `cb` is recording on this stream's device.
            unsafe { s.record(cb, &plan, &args) }
        })?;
        self.submit_cmd()?;
        self.wait_cmd()?;
        self.read_timestamps(slot)
    }

    /// The buffer holding the final p(b) after annealing.
    #[doc(hidden)]
    pub fn final_state(&self) -> Buf {
        final_route(self.anneal_dispatches()).1
    }

    /// The buffer learning writes p(obstacle) into (the state buffer that
    /// annealing no longer needs) when it does not write a readback buffer.
    #[doc(hidden)]
    pub fn output_buffer(&self) -> Buf {
        final_route(self.anneal_dispatches()).2
    }

    /// The device buffers behind `b`: the model's are split over
    /// `chunks.buffers` buffers (in order), every other is one.
    fn handles(&self, b: Buf) -> Vec<(vk::Buffer, u64)> {
        let n = match b {
            Buf::Protos | Buf::Weights => self.chunks.buffers,
            _ => 1,
        };
        (0..n)
            .map(|j| {
                let buf = self.model_buffer(b, j);
                (buf.buffer, buf.size)
            })
            .collect()
    }

    /// Fills a device buffer with a repeated 32-bit pattern (tests poison
    /// outputs with 0xFFFF_FFFF, a NaN, before a dispatch); all of the
    /// model's buffers for `Buf::Protos` and `Buf::Weights`.
    #[doc(hidden)]
    pub fn fill_buffer(&mut self, b: Buf, pattern: u32) -> Result<()> {
        for (dst, _) in self.handles(b) {
            self.one_off(|d, cb| {
                // SAFETY: recording command buffer, valid buffer.
                unsafe { d.cmd_fill_buffer(cb, dst, 0, vk::WHOLE_SIZE, pattern) }
            })?;
        }
        Ok(())
    }

    /// Copies `bytes` into the start of a device buffer (tests); the
    /// model's buffers one after the other.
    #[doc(hidden)]
    pub fn write_buffer(&mut self, b: Buf, mut bytes: &[u8]) -> Result<()> {
        let handles = self.handles(b);
        let total: u64 = handles.iter().map(|h| h.1).sum();
        if bytes.len() as u64 > total {
            return Err(Error::BufferLength {
                what: "buffer contents",
                expected: total as usize,
                got: bytes.len(),
            });
        }
        for (buffer, size) in handles {
            let (head, tail) = bytes.split_at(bytes.len().min(size as usize));
            self.write_raw(buffer, size, head)?;
            bytes = tail;
        }
        Ok(())
    }

    /// Reads a whole device buffer back (tests); the model's buffers one
    /// after the other.
    #[doc(hidden)]
    pub fn read_buffer(&mut self, b: Buf) -> Result<Vec<u8>> {
        let mut out = Vec::new();
        for (buffer, size) in self.handles(b) {
            out.extend(self.read_raw(buffer, size)?);
        }
        Ok(out)
    }

    /// Copies `bytes` into the start of `dst`, a buffer of `size` bytes.
    pub(super) fn write_raw(&mut self, dst: vk::Buffer, size: u64, bytes: &[u8]) -> Result<()> {
        if bytes.len() as u64 > size {
            return Err(Error::BufferLength {
                what: "buffer contents",
                expected: size as usize,
                got: bytes.len(),
            });
        }
        if bytes.is_empty() {
            return Ok(());
        }
        let ctx = self.ctx.clone();
        let mut staging = {
            let mut alloc = ctx.allocator();
            Buffer::new(
                &ctx.device,
                &mut alloc,
                "upload staging",
                bytes.len() as u64,
                vk::BufferUsageFlags::TRANSFER_SRC,
                MemoryLocation::CpuToGpu,
            )?
        };
        if let Some(m) = staging.mapped_mut() {
            m[..bytes.len()].copy_from_slice(bytes);
        }
        let (src, n) = (staging.buffer, bytes.len() as u64);
        let r = self.one_off(|d, cb| {
            let region = [vk::BufferCopy::default().size(n)];
            // SAFETY: recording command buffer, valid buffers.
            unsafe { d.cmd_copy_buffer(cb, src, dst, &region) }
        });
        staging.destroy(&ctx.device, &mut ctx.allocator());
        r
    }

    /// Reads `src`, a buffer of `size` bytes, back whole.
    pub(super) fn read_raw(&mut self, src: vk::Buffer, size: u64) -> Result<Vec<u8>> {
        let ctx = self.ctx.clone();
        let mut staging = {
            let mut alloc = ctx.allocator();
            Buffer::new(
                &ctx.device,
                &mut alloc,
                "readback staging",
                size,
                vk::BufferUsageFlags::TRANSFER_DST,
                MemoryLocation::GpuToCpu,
            )?
        };
        let dst = staging.buffer;
        let r = self.one_off(|d, cb| {
            let region = [vk::BufferCopy::default().size(size)];
            // SAFETY: recording command buffer, valid buffers.
            unsafe { d.cmd_copy_buffer(cb, src, dst, &region) }
        });
        let out = r.map(|()| staging.mapped().map(<[u8]>::to_vec).unwrap_or_default());
        staging.destroy(&ctx.device, &mut ctx.allocator());
        out
    }
}
