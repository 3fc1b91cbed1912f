//! The frame ring: a stream's slots used in turn, each frame recorded into
//! the next slot's command buffer, submitted, and waited for in order.

use ash::vk;

use super::{Stream, Timings, FRAMES_IN_FLIGHT};
use crate::error::{Error, Result, VkCall};
use crate::plan::TIMESTAMPS;
use crate::vk::command;

impl Stream {
    /// The command buffer of the slot the next frame goes to (the one
    /// [`Stream::prepare`] records).
    pub(crate) fn command_buffer(&self) -> vk::CommandBuffer {
        self.slots[self.next_slot()].cmd
    }

    /// The slot the next prepared frame or one-off submission uses.
    pub(super) fn next_slot(&self) -> usize {
        (self.head + self.count) % FRAMES_IN_FLIGHT
    }

    /// `Error::InFlight` unless no frame is in flight: for everything but
    /// submitting a frame.
    pub(super) fn idle(&self) -> Result<()> {
        if self.count > 0 {
            return Err(Error::InFlight);
        }
        Ok(())
    }

    /// Resets the next slot's pool and records its command buffer with `f`.
    pub(super) fn rerecord(
        &mut self,
        f: impl FnOnce(&Self, vk::CommandBuffer) -> Result<()>,
    ) -> Result<()> {
        if self.count == FRAMES_IN_FLIGHT {
            return Err(Error::InFlight);
        }
        let ctx = self.ctx.clone();
        let d = &ctx.device;
        let slot = &self.slots[self.next_slot()];
        let (pool, cmd) = (slot.cmd_pool, slot.cmd);
        // SAFETY: the next slot is not in flight (its last submission was
        // waited for), so its pool may be reset and its buffer re-recorded.
        unsafe {
            d.reset_command_pool(pool, vk::CommandPoolResetFlags::empty())
                .vk("vkResetCommandPool")?;
            let begin = vk::CommandBufferBeginInfo::default()
                .flags(vk::CommandBufferUsageFlags::ONE_TIME_SUBMIT);
            d.begin_command_buffer(cmd, &begin)
                .vk("vkBeginCommandBuffer")?;
            let recorded = f(self, cmd);
            let ended = d.end_command_buffer(cmd).vk("vkEndCommandBuffer");
            recorded.and(ended)
        }
    }

    /// Submits the next slot's recorded command buffer; it is then in
    /// flight.
    pub(crate) fn submit_cmd(&mut self) -> Result<()> {
        let slot = &self.slots[self.next_slot()];
        let cbs = [slot.cmd];
        let submit = [vk::SubmitInfo::default().command_buffers(&cbs)];
        let queue = self.ctx.queue();
        // SAFETY: recorded command buffer, unsignaled fence, queue
        // externally synchronized by the mutex.
        unsafe { self.ctx.device.queue_submit(*queue, &submit, slot.fence) }.vk("vkQueueSubmit")?;
        drop(queue);
        self.count += 1;
        Ok(())
    }

    /// Waits for the oldest submission in flight; returns its slot.
    pub(super) fn wait_cmd(&mut self) -> Result<usize> {
        let d = &self.ctx.device;
        let slot = self.head;
        let fence = self.slots[slot].fence;
        // SAFETY: valid fence.
        unsafe {
            d.wait_for_fences(&[fence], true, u64::MAX)
                .vk("vkWaitForFences")?;
            d.reset_fences(&[fence]).vk("vkResetFences")?;
        }
        self.head = (self.head + 1) % FRAMES_IN_FLIGHT;
        self.count -= 1;
        Ok(slot)
    }

    /// Whether the oldest frame in flight has finished (true also when none
    /// is).
    pub fn poll(&mut self) -> Result<bool> {
        if self.count == 0 {
            return Ok(true);
        }
        let fence = self.slots[self.head].fence;
        // SAFETY: valid fence.
        unsafe { self.ctx.device.get_fence_status(fence) }.vk("vkGetFenceStatus")
    }

    /// Runs `f` in a one-off submission ordered after all earlier work.
    pub(super) fn one_off(
        &mut self,
        f: impl FnOnce(&ash::Device, vk::CommandBuffer),
    ) -> Result<()> {
        self.idle()?;
        self.rerecord(|s, cb| {
            let (d, sync2) = (&s.ctx.device, &s.ctx.sync2);
            // SAFETY: `cb` is recording on this stream's device.
            unsafe { sync2.barrier(d, cb, command::EARLIER_WORK_TO_COPY) };
            f(d, cb);
            // SAFETY: as above.
            unsafe { sync2.barrier(d, cb, command::COPY_TO_HOST) };
            Ok(())
        })?;
        self.submit_cmd()?;
        self.wait_cmd().map(|_| ())
    }

    pub(super) fn read_timestamps(&self, slot: usize) -> Result<Option<Timings>> {
        let Some(pool) = self.slots[slot].queries else {
            return Ok(None);
        };
        let mut ts = [0u64; TIMESTAMPS as usize];
        // SAFETY: all queries were written by the finished submission.
        unsafe {
            self.ctx
                .device
                .get_query_pool_results(
                    pool,
                    0,
                    &mut ts,
                    vk::QueryResultFlags::TYPE_64 | vk::QueryResultFlags::WAIT,
                )
                .vk("vkGetQueryPoolResults")?;
        }
        let ms = |a: usize, b: usize| self.ctx.timestamp_ns(ts[a], ts[b]) * 1e-6;
        Ok(Some(Timings {
            upload_ms: ms(0, 1),
            edges_ms: ms(1, 2),
            classify_ms: ms(2, 3),
            anneal_ms: ms(3, 4),
            learn_ms: ms(4, 5),
            readback_ms: ms(5, 6),
            total_ms: ms(0, 6),
        }))
    }
}
