//! The device's own copy bandwidth, timed with GPU timestamps: the
//! denominator of the bandwidth floors (docs/performance.md).

use ash::vk;
use gpu_allocator::MemoryLocation;

use crate::context::Context;
use crate::engine::Engine;
use crate::error::{Error, Result, VkCall};
use crate::vk::command::{command_buffer, Hazard, EARLIER_WORK_TO_COPY};
use crate::vk::memory::Buffer;

type S = vk::PipelineStageFlags2;
type A = vk::AccessFlags2;

/// One copy's writes before the next copy overwrites the same buffer
/// (write after write).
const COPY_TO_COPY: Hazard = Hazard {
    src_stage: S::COPY,
    src_access: A::TRANSFER_WRITE,
    dst_stage: S::COPY,
    dst_access: A::TRANSFER_WRITE,
};

/// The largest copy timed: lavapipe of Mesa 25.0 takes a copy's size as a
/// signed 32-bit count, and one of 2 GiB or more crashes inside it (its
/// heap is the host's RAM, so an eighth of it can pass 2 GiB).
pub const MAX_COPY_BYTES: u64 = 1 << 30;

/// A measured device-to-device copy.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CopyBandwidth {
    /// Bytes of each copy.
    pub bytes: u64,
    /// Copies timed, one after another.
    pub copies: u32,
    /// GPU seconds for all of them.
    pub seconds: f64,
}

impl CopyBandwidth {
    /// Bytes read plus bytes written per second, in GB/s (10⁹ bytes).
    pub fn moved_gbps(&self) -> f64 {
        2.0 * self.bytes as f64 * f64::from(self.copies) / self.seconds / 1e9
    }
}

impl Engine {
    /// Times `copies` copies (at least one) of `bytes` bytes (rounded up
    /// to 4) from one device-local buffer to another, in one submission
    /// between two timestamps, after a fill of the source. `bytes` is
    /// capped at an eighth of the largest device-local heap, so the two
    /// buffers fit beside a caller's streams, and at [`MAX_COPY_BYTES`].
    /// Needs timestamps on the compute queue (`MissingFeature` otherwise).
    pub fn copy_bandwidth(&self, bytes: u64, copies: u32) -> Result<CopyBandwidth> {
        let ctx = &self.ctx;
        if !ctx.timestamps {
            return Err(Error::MissingFeature {
                device: ctx.info.name.clone(),
                feature: "timestamps on its compute queue".into(),
            });
        }
        let copies = copies.max(1);
        let heap = ctx
            .info
            .heaps
            .iter()
            .filter(|h| h.1)
            .map(|h| h.0)
            .max()
            .unwrap_or(0);
        let cap = std::cmp::max(4, (heap / 8).min(MAX_COPY_BYTES));
        let bytes = bytes.clamp(4, cap).div_ceil(4) * 4;
        let mut run = CopyRun {
            ctx,
            bufs: [Buffer::empty(), Buffer::empty()],
            pool: vk::CommandPool::null(),
            queries: vk::QueryPool::null(),
            fence: vk::Fence::null(),
            submitted: false,
        };
        // `run` frees whatever was made, on success or error.
        let seconds = run.time(bytes, copies)?;
        Ok(CopyBandwidth {
            bytes,
            copies,
            seconds,
        })
    }
}

/// The objects of one measurement, destroyed on drop.
struct CopyRun<'a> {
    ctx: &'a Context,
    bufs: [Buffer; 2],
    pool: vk::CommandPool,
    queries: vk::QueryPool,
    fence: vk::Fence,
    /// The fence was submitted: drop waits for it.
    submitted: bool,
}

impl CopyRun<'_> {
    fn time(&mut self, bytes: u64, copies: u32) -> Result<f64> {
        let ctx = self.ctx;
        let d = &ctx.device;
        let usage = vk::BufferUsageFlags::TRANSFER_SRC | vk::BufferUsageFlags::TRANSFER_DST;
        {
            let mut alloc = ctx.allocator();
            for (i, name) in ["copy bandwidth source", "copy bandwidth destination"]
                .into_iter()
                .enumerate()
            {
                self.bufs[i] =
                    Buffer::new(d, &mut alloc, name, bytes, usage, MemoryLocation::GpuOnly)?;
            }
        }
        let cb;
        (self.pool, cb) = command_buffer(d, ctx.queue_family)?;
        let info = vk::QueryPoolCreateInfo::default()
            .query_type(vk::QueryType::TIMESTAMP)
            .query_count(2);
        // SAFETY: valid device.
        self.queries = unsafe { d.create_query_pool(&info, None) }.vk("vkCreateQueryPool")?;
        // SAFETY: valid device.
        self.fence =
            unsafe { d.create_fence(&vk::FenceCreateInfo::default(), None) }.vk("vkCreateFence")?;

        let (src, dst) = (self.bufs[0].buffer, self.bufs[1].buffer);
        let region = [vk::BufferCopy::default().size(bytes)];
        let begin = vk::CommandBufferBeginInfo::default()
            .flags(vk::CommandBufferUsageFlags::ONE_TIME_SUBMIT);
        // SAFETY: a fresh command buffer of this device, recorded once;
        // every buffer and the query pool outlive the submission (waited
        // for below or, on error, by the drop's device wait).
        unsafe {
            d.begin_command_buffer(cb, &begin)
                .vk("vkBeginCommandBuffer")?;
            d.cmd_reset_query_pool(cb, self.queries, 0, 2);
            // A defined source, so that the copies read written memory.
            d.cmd_fill_buffer(cb, src, 0, vk::WHOLE_SIZE, 0x5A5A_5A5A);
            ctx.sync2.barrier(d, cb, EARLIER_WORK_TO_COPY);
            ctx.sync2.timestamp(d, cb, S::ALL_COMMANDS, self.queries, 0);
            for i in 0..copies {
                if i > 0 {
                    ctx.sync2.barrier(d, cb, COPY_TO_COPY);
                }
                d.cmd_copy_buffer(cb, src, dst, &region);
            }
            ctx.sync2.timestamp(d, cb, S::COPY, self.queries, 1);
            d.end_command_buffer(cb).vk("vkEndCommandBuffer")?;
        }
        let cbs = [cb];
        let submit = [vk::SubmitInfo::default().command_buffers(&cbs)];
        {
            let queue = ctx.queue();
            // SAFETY: a recorded command buffer; the queue is guarded.
            unsafe { d.queue_submit(*queue, &submit, self.fence) }.vk("vkQueueSubmit")?;
        }
        self.submitted = true;
        // SAFETY: the fence was just submitted.
        unsafe { d.wait_for_fences(&[self.fence], true, u64::MAX) }.vk("vkWaitForFences")?;
        let mut ts = [0u64; 2];
        // SAFETY: both queries were written by the finished submission.
        unsafe {
            d.get_query_pool_results(
                self.queries,
                0,
                &mut ts,
                vk::QueryResultFlags::TYPE_64 | vk::QueryResultFlags::WAIT,
            )
        }
        .vk("vkGetQueryPoolResults")?;
        let ns = ctx.timestamp_ns(ts[0], ts[1]);
        if ns > 0.0 && ns.is_finite() {
            Ok(ns * 1e-9)
        } else {
            Err(Error::MissingFeature {
                device: ctx.info.name.clone(),
                feature: format!("timestamps that advance over a copy ({ns} ns)"),
            })
        }
    }
}

impl Drop for CopyRun<'_> {
    fn drop(&mut self) {
        let d = &self.ctx.device;
        // After an error the submission may still run: wait for it before
        // freeing what it uses (only its fence: other streams may hold the
        // queue). Nothing to report on this path.
        if self.submitted {
            // SAFETY: a submitted fence of this device.
            let _ = unsafe { d.wait_for_fences(&[self.fence], true, u64::MAX) };
        }
        // SAFETY: nothing submitted uses these any more; null handles are
        // ignored.
        unsafe {
            d.destroy_fence(self.fence, None);
            d.destroy_query_pool(self.queries, None);
            d.destroy_command_pool(self.pool, None);
        }
        let mut alloc = self.ctx.allocator();
        for b in &mut self.bufs {
            b.destroy(d, &mut alloc);
        }
    }
}
