//! A stream's device resources: its persistent per-pixel buffers and their
//! texel views, and per frame in flight the staging buffers, descriptor
//! sets (one per [`Route`]), command buffer, fence and timestamp queries.
//! Made once when the stream is created; nothing is allocated per frame.

use ash::vk;
use gpu_allocator::MemoryLocation;

use super::{Stream, FRAMES_IN_FLIGHT};
use crate::error::{Result, VkCall};
use crate::kernels::{Buf, ALL_BUFS};
use crate::layout::MODEL_CHUNKS;
use crate::plan::{final_route, ROUTES, TIMESTAMPS};
use crate::vk::command;
use crate::vk::memory::Buffer;
use crate::vk::pipeline::{descriptor_count, descriptors, BINDINGS, TEXEL_BINDINGS};

/// What one frame in flight needs of its own: the host's input and output
/// buffers, the descriptor sets that name them, its command buffer, fence
/// and timestamps, and what to report with it.
pub(super) struct Slot {
    /// Frame then mask bits, copied to the device (staged frames; empty
    /// for direct frames).
    pub upload: Buffer,
    /// p(obstacle), read by the host.
    pub readback: Buffer,
    /// Direct frames (CPU devices), the slots after the first: their own
    /// host-written frame and mask buffers (the first slot's are
    /// `Buf::Frame` and `Buf::Mask`) and texel views of them, in
    /// `SLOT_VIEWS` order. Empty or null otherwise.
    pub frame: Buffer,
    pub mask: Buffer,
    pub views: [vk::BufferView; SLOT_VIEWS.len()],
    /// 0: src = stat, dst = A; 1: A -> B; 2: B -> A (the annealing
    /// ping-pong); 3: src = the final state, dst = this slot's readback
    /// buffer.
    pub sets: [vk::DescriptorSet; ROUTES],
    pub cmd_pool: vk::CommandPool,
    pub cmd: vk::CommandBuffer,
    pub fence: vk::Fence,
    pub queries: Option<vk::QueryPool>,
    /// (sequence number, capture timestamp) of the frame prepared here.
    pub pending: (u64, u64),
    /// Whether that frame recorded timestamps.
    pub stamped: bool,
}

impl Slot {
    /// Whether the slot has frame and mask buffers of its own (direct
    /// frames, the slots after the first).
    pub(super) fn owns_frame(&self) -> bool {
        self.frame.buffer != vk::Buffer::null()
    }

    fn empty() -> Self {
        Slot {
            upload: Buffer::empty(),
            readback: Buffer::empty(),
            frame: Buffer::empty(),
            mask: Buffer::empty(),
            views: [vk::BufferView::null(); SLOT_VIEWS.len()],
            sets: [vk::DescriptorSet::null(); ROUTES],
            cmd_pool: vk::CommandPool::null(),
            cmd: vk::CommandBuffer::null(),
            fence: vk::Fence::null(),
            queries: None,
            pending: (0, 0),
            stamped: false,
        }
    }
}

/// The views a direct-frames slot makes of its own frame and mask buffers.
pub(super) const SLOT_VIEWS: [(Buf, vk::Format); 3] =
    [(Buf::Frame, U1), (Buf::Mask, U1), (Buf::Frame, U4)];

const U1: vk::Format = vk::Format::R32_UINT;
const F1: vk::Format = vk::Format::R32_SFLOAT;
const U4: vk::Format = vk::Format::R32G32B32A32_UINT;
const F4: vk::Format = vk::Format::R32G32B32A32_SFLOAT;

/// The texel views the shaders load through: one-texel views of every
/// buffer (`Aux` four bytes to a texel), four-texel views of those the quad
/// shaders read.
pub(super) const TEXEL_VIEWS: [(Buf, vk::Format); 16] = [
    (Buf::Frame, U1),
    (Buf::Protos, U1),
    (Buf::Weights, F1),
    (Buf::Bits, U1),
    (Buf::Stat, F1),
    (Buf::StateA, F1),
    (Buf::StateB, F1),
    (Buf::Mask, U1),
    (Buf::Frame, U4),
    (Buf::Protos, U4),
    (Buf::Weights, F4),
    (Buf::Stat, F4),
    (Buf::StateA, F4),
    (Buf::StateB, F4),
    (Buf::Aux, U1),
    (Buf::Slots, U1),
];

/// The texel bindings in glsl/common.glsl order, from binding
/// `BINDINGS`; `StateA` stands for the set's `Src`, as at storage binding 5.
const TEXEL_BINDING_ORDER: [(Buf, vk::Format); TEXEL_BINDINGS as usize] = [
    (Buf::Frame, U1),
    (Buf::Protos, U1),
    (Buf::Weights, F1),
    (Buf::Bits, U1),
    (Buf::Stat, F1),
    (Buf::StateA, F1),
    (Buf::Mask, U1),
    (Buf::Frame, U4),
    (Buf::Protos, U4),
    (Buf::Weights, F4),
    (Buf::StateA, F4),
    (Buf::Stat, F4),
    (Buf::Aux, U1),
    (Buf::Slots, U1),
];

impl Stream {
    pub(super) fn create_resources(&mut self, npix: u64, k: u64) -> Result<()> {
        let ctx = self.ctx.clone();
        let d = &ctx.device;
        let storage = vk::BufferUsageFlags::STORAGE_BUFFER
            | vk::BufferUsageFlags::STORAGE_TEXEL_BUFFER
            | vk::BufferUsageFlags::TRANSFER_DST
            | vk::BufferUsageFlags::TRANSFER_SRC;
        // Each slot is pushed before its parts are made, so that on failure
        // `Drop` frees whatever was created.
        self.slots = (0..FRAMES_IN_FLIGHT).map(|_| Slot::empty()).collect();
        {
            let mut alloc = ctx.allocator();
            for b in ALL_BUFS {
                let name = b.name();
                let location = if self.direct && matches!(b, Buf::Frame | Buf::Mask) {
                    MemoryLocation::CpuToGpu
                } else {
                    MemoryLocation::GpuOnly
                };
                let bytes = match b {
                    Buf::Protos | Buf::Weights => 4 * self.chunks.words(0) as u64,
                    _ => b.bytes(npix, k, u64::from(self.replace_lists())),
                };
                let buf = Buffer::new(d, &mut alloc, name, bytes, storage, location)?;
                self.bufs.push(buf);
            }
            // The model's other buffers, where it is split.
            for j in 1..self.chunks.buffers {
                let bytes = 4 * self.chunks.words(j) as u64;
                let loc = MemoryLocation::GpuOnly;
                self.chunk_bufs.push([Buffer::empty(), Buffer::empty()]);
                for (m, b) in [Buf::Protos, Buf::Weights].into_iter().enumerate() {
                    let buf = Buffer::new(d, &mut alloc, b.name(), bytes, storage, loc)?;
                    self.chunk_bufs[j - 1][m] = buf;
                }
            }
            for i in 0..FRAMES_IN_FLIGHT {
                let slot = &mut self.slots[i];
                if !self.direct {
                    slot.upload = Buffer::new(
                        d,
                        &mut alloc,
                        "frame upload",
                        4 * npix + Buf::Mask.bytes(npix, k, 1),
                        vk::BufferUsageFlags::TRANSFER_SRC,
                        MemoryLocation::CpuToGpu,
                    )?;
                } else if i > 0 {
                    let loc = MemoryLocation::CpuToGpu;
                    let bytes = |b: Buf| b.bytes(npix, k, 1);
                    slot.frame =
                        Buffer::new(d, &mut alloc, "frame", bytes(Buf::Frame), storage, loc)?;
                    slot.mask =
                        Buffer::new(d, &mut alloc, "known mask", bytes(Buf::Mask), storage, loc)?;
                }
                // Whole quads: learning stores the output four at a time.
                slot.readback = Buffer::new(
                    d,
                    &mut alloc,
                    "p(obstacle) readback",
                    4 * npix.next_multiple_of(4),
                    vk::BufferUsageFlags::TRANSFER_DST | vk::BufferUsageFlags::STORAGE_BUFFER,
                    MemoryLocation::GpuToCpu,
                )?;
            }
        }

        let make_view = |buffer: vk::Buffer, format: vk::Format| {
            let info = vk::BufferViewCreateInfo::default()
                .buffer(buffer)
                .format(format)
                .range(vk::WHOLE_SIZE);
            // SAFETY: valid device and buffer (created with texel usage).
            unsafe { d.create_buffer_view(&info, None) }.vk("vkCreateBufferView")
        };
        for (i, (b, format)) in TEXEL_VIEWS.into_iter().enumerate() {
            self.views[i] = make_view(self.bufs[b as usize].buffer, format)?;
        }
        for j in 0..self.chunk_bufs.len() {
            self.chunk_views.push([vk::BufferView::null(); 2]);
            for (m, format) in [U4, F4].into_iter().enumerate() {
                self.chunk_views[j][m] = make_view(self.chunk_bufs[j][m].buffer, format)?;
            }
        }
        for slot in &mut self.slots {
            if slot.owns_frame() {
                for (i, (b, format)) in SLOT_VIEWS.into_iter().enumerate() {
                    let own = if b == Buf::Frame {
                        &slot.frame
                    } else {
                        &slot.mask
                    };
                    slot.views[i] = make_view(own.buffer, format)?;
                }
            }
        }

        let sets_n = (ROUTES * FRAMES_IN_FLIGHT) as u32;
        let (storage_n, texel_n) = descriptors();
        let sizes = [
            vk::DescriptorPoolSize::default()
                .ty(vk::DescriptorType::STORAGE_BUFFER)
                .descriptor_count(sets_n * storage_n),
            vk::DescriptorPoolSize::default()
                .ty(vk::DescriptorType::STORAGE_TEXEL_BUFFER)
                .descriptor_count(sets_n * texel_n),
        ];
        let info = vk::DescriptorPoolCreateInfo::default()
            .max_sets(sets_n)
            .pool_sizes(&sizes);
        // SAFETY: valid device.
        self.desc_pool =
            unsafe { d.create_descriptor_pool(&info, None) }.vk("vkCreateDescriptorPool")?;
        for i in 0..FRAMES_IN_FLIGHT {
            let layouts = [ctx.pipelines.set_layout; ROUTES];
            let info = vk::DescriptorSetAllocateInfo::default()
                .descriptor_pool(self.desc_pool)
                .set_layouts(&layouts);
            // SAFETY: pool sized for these sets.
            let sets =
                unsafe { d.allocate_descriptor_sets(&info) }.vk("vkAllocateDescriptorSets")?;
            self.slots[i].sets.copy_from_slice(&sets);
            self.write_sets(i);
        }

        for slot in &mut self.slots {
            (slot.cmd_pool, slot.cmd) = command::command_buffer(d, ctx.queue_family)?;
            // SAFETY: valid device.
            slot.fence = unsafe { d.create_fence(&vk::FenceCreateInfo::default(), None) }
                .vk("vkCreateFence")?;
            if ctx.timestamps {
                let info = vk::QueryPoolCreateInfo::default()
                    .query_type(vk::QueryType::TIMESTAMP)
                    .query_count(TIMESTAMPS);
                // SAFETY: valid device.
                slot.queries =
                    Some(unsafe { d.create_query_pool(&info, None) }.vk("vkCreateQueryPool")?);
            }
        }
        Ok(())
    }

    /// Writes slot `i`'s descriptor sets, one per [`Route`](crate::plan::Route):
    /// Stat -> A, A -> B, B -> A, and the final state -> the slot's
    /// readback buffer. A direct-frames slot after the first names its own
    /// frame and mask buffers.
    fn write_sets(&self, i: usize) {
        let d = &self.ctx.device;
        let slot = &self.slots[i];
        let own = slot.owns_frame();
        let buffer = |b: Buf| match b {
            Buf::Frame if own => slot.frame.buffer,
            Buf::Mask if own => slot.mask.buffer,
            _ => self.bufs[b as usize].buffer,
        };
        let view = |b: Buf, f: vk::Format| {
            let mine = SLOT_VIEWS.iter().position(|&v| v == (b, f)).filter(|_| own);
            if let Some(j) = mine {
                return slot.views[j];
            }
            let j = TEXEL_VIEWS.iter().position(|&v| v == (b, f));
            j.map_or(vk::BufferView::null(), |j| self.views[j])
        };
        let (_, last, _) = final_route(self.anneal_dispatches());
        let routing = [
            (Buf::Stat, buffer(Buf::StateA)),
            (Buf::StateA, buffer(Buf::StateB)),
            (Buf::StateB, buffer(Buf::StateA)),
            (last, slot.readback.buffer),
        ];
        // Element e of a model array: buffer e of the model, buffer 0 past
        // the last (glsl/common.glsl `protos_c`).
        let chunk = |e: usize| if e < self.chunks.buffers { e } else { 0 };
        let model_view = |b: Buf, f: vk::Format, e: usize| match chunk(e).checked_sub(1) {
            None => view(b, f),
            Some(j) => self.chunk_views[j][usize::from(b == Buf::Weights)],
        };
        for (set, (src, dst)) in slot.sets.iter().zip(routing) {
            let infos: Vec<Vec<vk::DescriptorBufferInfo>> = ALL_BUFS
                .iter()
                .map(|&b| {
                    let handle = |e: usize| match b {
                        Buf::StateA => buffer(src),
                        Buf::StateB => dst,
                        Buf::Protos | Buf::Weights => self.model_buffer(b, chunk(e)).buffer,
                        other => buffer(other),
                    };
                    (0..descriptor_count(b as u32) as usize)
                        .map(|e| {
                            vk::DescriptorBufferInfo::default()
                                .buffer(handle(e))
                                .range(vk::WHOLE_SIZE)
                        })
                        .collect()
                })
                .collect();
            let texel: Vec<Vec<vk::BufferView>> = TEXEL_BINDING_ORDER
                .iter()
                .enumerate()
                .map(|(i, &(b, f))| {
                    let b = if b == Buf::StateA { src } else { b };
                    let n = descriptor_count(BINDINGS + i as u32) as usize;
                    if n == MODEL_CHUNKS {
                        (0..n).map(|e| model_view(b, f, e)).collect()
                    } else {
                        vec![view(b, f)]
                    }
                })
                .collect();
            let mut writes: Vec<_> = infos
                .iter()
                .enumerate()
                .map(|(i, info)| {
                    vk::WriteDescriptorSet::default()
                        .dst_set(*set)
                        .dst_binding(i as u32)
                        .descriptor_type(vk::DescriptorType::STORAGE_BUFFER)
                        .buffer_info(info)
                })
                .collect();
            writes.extend(texel.iter().enumerate().map(|(i, view)| {
                vk::WriteDescriptorSet::default()
                    .dst_set(*set)
                    .dst_binding(BINDINGS + i as u32)
                    .descriptor_type(vk::DescriptorType::STORAGE_TEXEL_BUFFER)
                    .texel_buffer_view(view)
            }));
            // SAFETY: sets and buffers are valid; no set is in use yet.
            unsafe { d.update_descriptor_sets(&writes, &[]) };
        }
    }

    /// Waits for the frames still in flight and destroys every resource.
    pub(super) fn destroy_resources(&mut self) {
        let ctx = self.ctx.clone();
        let d = &ctx.device;
        for i in 0..self.count {
            // Frames submitted and never waited for: let them finish first.
            // On device loss the wait fails and the GPU is gone anyway.
            let fence = self.slots[(self.head + i) % FRAMES_IN_FLIGHT].fence;
            // SAFETY: valid fence.
            let _ = unsafe { d.wait_for_fences(&[fence], true, u64::MAX) };
        }
        // SAFETY: no submission of this stream is pending (waited above);
        // work recorded into a caller's command buffer must have completed
        // (record_into's contract). Null handles are ignored.
        unsafe {
            for slot in &mut self.slots {
                if let Some(q) = slot.queries.take() {
                    d.destroy_query_pool(q, None);
                }
                d.destroy_fence(slot.fence, None);
                d.destroy_command_pool(slot.cmd_pool, None);
                for v in slot.views {
                    d.destroy_buffer_view(v, None);
                }
            }
            d.destroy_descriptor_pool(self.desc_pool, None);
            for v in self
                .views
                .into_iter()
                .chain(self.chunk_views.drain(..).flatten())
            {
                d.destroy_buffer_view(v, None);
            }
        }
        let mut alloc = ctx.allocator();
        for b in self
            .bufs
            .iter_mut()
            .chain(self.chunk_bufs.iter_mut().flatten())
        {
            b.destroy(d, &mut alloc);
        }
        for slot in &mut self.slots {
            slot.upload.destroy(d, &mut alloc);
            slot.readback.destroy(d, &mut alloc);
            slot.frame.destroy(d, &mut alloc);
            slot.mask.destroy(d, &mut alloc);
        }
    }
}
