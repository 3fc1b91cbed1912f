//! One camera stream: its persistent per-pixel buffers, descriptor sets,
//! command buffer and timestamp queries, and the per-frame recording.
//!
//! Per frame nothing is allocated, no descriptor is written and no pipeline
//! is made: the one command buffer is re-recorded (its push constants
//! change with the frame index) and submitted.

use std::sync::Arc;

use ash::vk;
use gpu_allocator::MemoryLocation;

use crate::engine::Context;
use crate::error::{Error, Result, VkCall};
use crate::params::Params;
use crate::reference::learn::FrameLearning;
use crate::reference::Model;
use crate::stages::{Dispatch, Push, Stage, FLAG_NO_MASK, FLAG_PENDING, FLAG_UPDATE_ONLY};
use crate::vk::command::{self, Hazard};
use crate::vk::memory::Buffer;
use crate::vk::pipeline::{learn_groups, tile_rows, BINDINGS, TEXEL_BINDINGS};

/// The device buffers of a stream (the bindings of glsl/common.glsl).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Buf {
    /// Frame, packed RGBA8, 4 B/px.
    Frame = 0,
    /// Prototypes, packed RGBA8, the slots in two halves, each
    /// prototype-major within 32-pixel blocks ([`model_index`]), 4k B/px.
    Protos = 1,
    /// Weights, f32, laid out as the prototypes, 4k B/px.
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
    /// each (glsl/learn4.comp; learned by replace4.comp on a GPU, by
    /// learn4's own workgroups on a CPU device), 1 B/px.
    Replace = 9,
    /// The lengths of `Replace`'s lists, one `u32` each: one list on a GPU,
    /// one per learn4 workgroup on a CPU device (`Stream::replace_lists`;
    /// zeroed by a fill at the start of every frame that learns).
    ReplaceCount = 10,
    /// Slots in use per pixel, 1 B/px: 1 + the highest occupied slot, 0
    /// for none (every slot from it on is empty; the quad shaders' loops
    /// stop there). Kept by glsl/replace.glsl, derived by
    /// [`Stream::set_model`]; streams whose pixel count is not a multiple
    /// of 4 neither read nor keep it.
    Slots = 11,
}

const ALL_BUFS: [Buf; 12] = [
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

/// Per-stage GPU time of one frame, in milliseconds, from timestamps.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Timings {
    /// The upload copies and the fills before the shaders (mask, edge bits
    /// where the width is not a multiple of 4, replacement count).
    pub upload_ms: f64,
    /// Edges.
    pub edges_ms: f64,
    /// BNN classification.
    pub classify_ms: f64,
    /// All annealing steps.
    pub anneal_ms: f64,
    /// Learning.
    pub learn_ms: f64,
    /// Readback copy of p(obstacle).
    pub readback_ms: f64,
    /// From the first to the last timestamp.
    pub total_ms: f64,
}

const N_TIMESTAMPS: u32 = 7;

/// Where a recorded frame takes its input and puts its output.
#[derive(Clone, Copy, Debug)]
struct Io {
    /// Copy the frame (packed RGBA8) from this buffer and offset.
    input: Option<(vk::Buffer, u64)>,
    /// Copy p(obstacle) (f32) to this buffer and offset, then make it
    /// host-readable if `host_read`.
    output: Option<(vk::Buffer, u64)>,
    host_read: bool,
    timestamps: bool,
    /// Copy mask bits from `input` right after the frame; else clear them.
    mask: bool,
    /// The host wrote the frame and the mask into their buffers, and
    /// learning writes p(obstacle) straight into the readback buffer
    /// (descriptor set 3), made host-readable after it ([`Stream`]'s
    /// `direct`); `input` and `output` are None.
    direct: bool,
}

/// What one recorded submission does.
#[derive(Clone, Copy, Debug)]
struct Plan {
    /// The slot whose descriptor sets and timestamps it uses.
    slot: usize,
    io: Io,
    edges: bool,
    classify: bool,
    anneal: bool,
    learn: bool,
    mode: FrameLearning,
    /// The previous frame's deferred weight update, applied by this
    /// frame's classification (quad path).
    deferred: Option<FrameLearning>,
    /// Apply this frame's weight update in the same submission instead of
    /// deferring it (stage tests).
    learn_now: bool,
}

/// p(obstacle) reported for a known (masked) pixel: outside [0, 1], so a
/// planner can tell "robot" from "free" and from "unknown obstacle".
pub const KNOWN: f32 = crate::reference::learn::KNOWN;

/// One frame handed to [`Stream::submit_input`].
#[derive(Clone, Copy, Debug)]
pub struct FrameInput<'a> {
    /// `height` rows of `stride` bytes (the last row may be just its pixels).
    pub data: &'a [u8],
    /// Bytes from one row to the next, at least `width` times the pixel size.
    pub stride: usize,
    /// Pixel layout of `data`.
    pub format: PixelFormat,
    /// Optional known-pixel mask, one byte per pixel (non-zero = known, e.g.
    /// the robot's silhouette): those pixels neither learn nor couple to
    /// their neighbors, and report [`KNOWN`].
    pub known: Option<&'a [u8]>,
    /// The caller's capture time, returned with the output.
    pub timestamp_ns: u64,
}

impl<'a> FrameInput<'a> {
    /// Tightly packed RGB8 of a `width`-pixel-wide frame.
    pub fn rgb(data: &'a [u8], width: u32) -> Self {
        FrameInput {
            data,
            stride: 3 * width as usize,
            format: PixelFormat::Rgb8,
            known: None,
            timestamp_ns: 0,
        }
    }
}

/// What [`Stream::wait_output`] returns besides the map.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrameOutput {
    /// 0-based frame number in the stream (the frame counter when submitted).
    pub sequence: u64,
    /// The capture timestamp given in [`FrameInput::timestamp_ns`].
    pub timestamp_ns: u64,
    /// Per-stage GPU times, where the device has timestamps.
    pub timings: Option<Timings>,
}

/// Pixel layouts a frame can arrive in (8 bits per channel).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PixelFormat {
    /// R, G, B.
    Rgb8,
    /// B, G, R (OpenCV's order).
    Bgr8,
    /// R, G, B, A (A ignored).
    Rgba8,
    /// B, G, R, A (A ignored).
    Bgra8,
}

/// Packs one row of `format` pixels (`src`, at least `dst.len() / 4`
/// pixels) as RGBA8 with A = 255 (R in the low byte), the frame buffer's
/// layout. One loop per format, its pixel size and channel order
/// constant: on a CPU device this host work takes a core from the
/// driver's threads (`cargo run --release --example pack_probe`: about
/// half the time of one loop over the pixel size and order as variables).
pub fn pack_rgba_row(format: PixelFormat, dst: &mut [u8], src: &[u8]) {
    match format {
        PixelFormat::Rgb8 => pack_row::<3, false>(dst, src),
        PixelFormat::Bgr8 => pack_row::<3, true>(dst, src),
        PixelFormat::Rgba8 => pack_row::<4, false>(dst, src),
        PixelFormat::Bgra8 => pack_row::<4, true>(dst, src),
    }
}

/// One row of `BPP`-byte pixels (R, G, B first; B, G, R if `SWAP`) as
/// packed RGBA8, A = 255. Each pixel is one 4-byte load (of RGB pixels,
/// all but the row's last, whose load would pass the row's end, read the
/// next pixel's first byte and drop it), masks and one 4-byte store.
fn pack_row<const BPP: usize, const SWAP: bool>(dst: &mut [u8], src: &[u8]) {
    let rgba = |v: u32| {
        let v = if SWAP {
            (v & 0x00FF00) | ((v & 0xFF) << 16) | ((v >> 16) & 0xFF)
        } else {
            v & 0xFF_FFFF
        };
        (v | 0xFF00_0000).to_le_bytes()
    };
    let n = dst.len() / 4;
    let body = if BPP == 4 { n } else { n.saturating_sub(1) };
    for i in 0..body {
        let s = &src[i * BPP..i * BPP + 4];
        dst[4 * i..4 * i + 4].copy_from_slice(&rgba(u32::from_le_bytes([s[0], s[1], s[2], s[3]])));
    }
    for i in body..n {
        let s = &src[i * BPP..i * BPP + 3];
        dst[4 * i..4 * i + 4].copy_from_slice(&rgba(u32::from_le_bytes([s[0], s[1], s[2], 0])));
    }
}

impl PixelFormat {
    /// Bytes per pixel.
    pub fn bytes_per_pixel(self) -> usize {
        match self {
            PixelFormat::Rgb8 | PixelFormat::Bgr8 => 3,
            PixelFormat::Rgba8 | PixelFormat::Bgra8 => 4,
        }
    }
}

/// One camera: frame size, parameters, and the per-pixel model on the GPU.
pub struct Stream {
    ctx: Arc<Context>,
    width: u32,
    height: u32,
    params: Params,
    bufs: Vec<Buffer>,
    /// Read-only texel views of the buffers, in `TEXEL_VIEWS` order.
    views: [vk::BufferView; TEXEL_VIEWS.len()],
    desc_pool: vk::DescriptorPool,
    /// The frames in flight, used in turn: submitted frames are
    /// `slots[head]`, `slots[head + 1]`, … (`count` of them, mod
    /// `FRAMES_IN_FLIGHT`), the next one goes to [`Stream::next_slot`].
    slots: Vec<Slot>,
    head: usize,
    count: usize,
    frame_index: u64,
    /// Whether frames record GPU timestamps ([`Stream::set_timings`]).
    timings: bool,
    /// With `Context::direct_frames` (a CPU device such as lavapipe, unless
    /// `EngineConfig::copy_frames`) the frame and mask buffers are
    /// host-visible and the host writes them directly, and learning writes
    /// the output into the mapped readback buffer: no upload or readback
    /// copy, no transfer barrier. Otherwise (a GPU) the shaders keep
    /// device-local buffers and the copies.
    direct: bool,
    /// The weight update of the last frame, not yet applied (quad path):
    /// learning leaves it to the next frame's classification, which reads
    /// the model anyway (glsl/classify4.comp `FLAG_PENDING`), so the model
    /// is read once per frame instead of twice. Its p(b) stays in the final
    /// state buffer and its winners and skip marks in `aux` until then;
    /// [`Stream::model`] and `run_stages` apply it first, `set_model` and
    /// `clear_model` drop it.
    deferred: Option<FrameLearning>,
    /// `deferred` before the last prepared frame ([`Stream::unprepare`]).
    deferred_before: Option<FrameLearning>,
    /// The tiles annealing kernel's tile height for this frame size
    /// (`vk::pipeline::tile_rows`).
    tile_rows: u32,
}

/// Frames a stream may have in flight ([`Stream::submit`]): the host
/// converts and writes frame t + 1 and reads frame t − 1 while the device
/// runs frame t, and the queue goes from one frame to the next without
/// waiting for the host. On lavapipe that hides the host's part of a frame
/// and the wake-ups between the fence, the host and the queue
/// (docs/performance.md).
pub const FRAMES_IN_FLIGHT: usize = 2;

/// What one frame in flight needs of its own: the host's input and output
/// buffers, the descriptor sets that name them, its command buffer, fence
/// and timestamps, and what to report with it.
struct Slot {
    /// Frame then mask bits, copied to the device (GPUs; empty on CPU
    /// devices).
    upload: Buffer,
    /// p(obstacle), read by the host.
    readback: Buffer,
    /// Direct frames (CPU devices), the slots after the first: their own
    /// host-written frame and mask buffers (the first slot's are
    /// `Buf::Frame` and `Buf::Mask`) and texel views of them, in
    /// `SLOT_VIEWS` order. Empty or null otherwise.
    frame: Buffer,
    mask: Buffer,
    views: [vk::BufferView; SLOT_VIEWS.len()],
    /// 0: src = stat, dst = A; 1: A -> B; 2: B -> A (the annealing
    /// ping-pong); 3: src = the final state, dst = this slot's readback
    /// buffer.
    sets: [vk::DescriptorSet; 4],
    cmd_pool: vk::CommandPool,
    cmd: vk::CommandBuffer,
    fence: vk::Fence,
    queries: Option<vk::QueryPool>,
    /// (sequence number, capture timestamp) of the frame prepared here.
    pending: (u64, u64),
    /// Whether that frame recorded timestamps.
    stamped: bool,
}

impl Slot {
    /// Whether the slot has frame and mask buffers of its own (direct
    /// frames, the slots after the first).
    fn owns_frame(&self) -> bool {
        self.frame.buffer != vk::Buffer::null()
    }

    fn empty() -> Self {
        Slot {
            upload: Buffer::empty(),
            readback: Buffer::empty(),
            frame: Buffer::empty(),
            mask: Buffer::empty(),
            views: [vk::BufferView::null(); SLOT_VIEWS.len()],
            sets: [vk::DescriptorSet::null(); 4],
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
const SLOT_VIEWS: [(Buf, vk::Format); 3] = [(Buf::Frame, U1), (Buf::Mask, U1), (Buf::Frame, U4)];

const U1: vk::Format = vk::Format::R32_UINT;
const F1: vk::Format = vk::Format::R32_SFLOAT;
const U4: vk::Format = vk::Format::R32G32B32A32_UINT;
const F4: vk::Format = vk::Format::R32G32B32A32_SFLOAT;

/// The texel views the shaders load through: one-texel views of every
/// buffer (`Aux` four bytes to a texel), four-texel views of those the quad
/// shaders read.
const TEXEL_VIEWS: [(Buf, vk::Format); 16] = [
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
/// `BINDINGS`; `StateA` stands for the set's `src`, as at storage binding 5.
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

fn buf_bytes(buf: Buf, npix: u64, k: u64) -> u64 {
    match buf {
        // Rounded to whole quads: the annealing kernel's scalar stores go
        // through a vec4 array (glsl/anneal_tiles.comp).
        Buf::Frame | Buf::Stat | Buf::StateA | Buf::StateB => 4 * npix.next_multiple_of(4),
        // Whole 32-pixel blocks (`model_index`).
        Buf::Protos | Buf::Weights => 4 * k * npix.next_multiple_of(32),
        Buf::Bits | Buf::Mask => 4 * npix.div_ceil(32),
        Buf::Aux => npix,
        Buf::Replace | Buf::Slots => 4 * npix.div_ceil(4),
        // One list; a CPU device has one per learn4 workgroup
        // (`Stream::replace_lists`).
        Buf::ReplaceCount => 4,
    }
}

impl Stream {
    pub(crate) fn new(
        ctx: Arc<Context>,
        width: u32,
        height: u32,
        params: Params,
    ) -> Result<Stream> {
        params.validate()?;
        let bad = |reason: String| Error::InvalidFrameSize {
            width,
            height,
            reason,
        };
        if width == 0 || height == 0 {
            return Err(bad("width and height must be at least 1".into()));
        }
        let npix = u64::from(width) * u64::from(height);
        let k = u64::from(params.k);
        let range = u64::from(ctx.limits.max_storage_buffer_range);
        // Pixel count first: below 2^31 pixels no byte count can overflow.
        if npix > u64::from(u32::MAX / 2) {
            return Err(bad(format!(
                "{npix} pixels exceed the 2^31 the shaders index"
            )));
        }
        let largest = buf_bytes(Buf::Weights, npix, k);
        if largest > range {
            return Err(bad(format!(
                "the {k} prototype weights take {largest} bytes, over the device's \
                 maxStorageBufferRange of {range}"
            )));
        }
        let texels = u64::from(ctx.limits.max_texel_buffer_elements);
        let model_texels = k * npix.next_multiple_of(32);
        if model_texels > texels {
            return Err(bad(format!(
                "the {k} prototypes per pixel take {model_texels} texels, over the \
                 device's maxTexelBufferElements of {texels}"
            )));
        }
        let wg = u64::from(ctx.pipelines.workgroup);
        let max_groups = u64::from(ctx.limits.max_compute_work_group_count[0])
            * u64::from(ctx.limits.max_compute_work_group_count[1]);
        if npix.div_ceil(wg) > max_groups {
            return Err(bad("more pixels than one dispatch can cover".into()));
        }
        let limits = &ctx.limits.max_compute_work_group_count;
        let tile_rows = tile_rows(
            width,
            height,
            ctx.pipelines.anneal_workgroup,
            ctx.cpu_threads,
        );
        let groups = ctx.pipelines.anneal_kernel.groups(
            width,
            height,
            tile_rows,
            ctx.pipelines.anneal_workgroup,
            *limits,
        );
        if groups.iter().zip(limits).any(|(g, max)| g > max) {
            return Err(bad(format!(
                "the annealing dispatch needs {groups:?} workgroups, over the device's \
                 maxComputeWorkGroupCount of {limits:?}"
            )));
        }

        let mut s = Stream {
            ctx: ctx.clone(),
            width,
            height,
            params,
            bufs: Vec::new(),
            views: [vk::BufferView::null(); TEXEL_VIEWS.len()],
            desc_pool: vk::DescriptorPool::null(),
            slots: Vec::new(),
            head: 0,
            count: 0,
            frame_index: 0,
            timings: true,
            direct: ctx.direct_frames,
            deferred: None,
            deferred_before: None,
            tile_rows,
        };
        // On failure `s` drops and frees whatever was created.
        s.create_resources(npix, k)?;
        s.clear_model()?;
        // No pixel is known until a frame says so (also for `run_stages`).
        s.fill_buffer(Buf::Mask, 0)?;
        Ok(s)
    }

    fn create_resources(&mut self, npix: u64, k: u64) -> Result<()> {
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
                let name = match b {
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
                };
                let location = if self.direct && matches!(b, Buf::Frame | Buf::Mask) {
                    MemoryLocation::CpuToGpu
                } else {
                    MemoryLocation::GpuOnly
                };
                // One replacement count per list (glsl/common.glsl
                // `replace_counts`): per learn4 workgroup on a CPU device.
                let bytes = match b {
                    Buf::ReplaceCount => 4 * u64::from(self.replace_lists()),
                    _ => buf_bytes(b, npix, k),
                };
                let buf = Buffer::new(d, &mut alloc, name, bytes, storage, location)?;
                self.bufs.push(buf);
            }
            for i in 0..FRAMES_IN_FLIGHT {
                let slot = &mut self.slots[i];
                if !self.direct {
                    slot.upload = Buffer::new(
                        d,
                        &mut alloc,
                        "frame upload",
                        4 * npix + buf_bytes(Buf::Mask, npix, k),
                        vk::BufferUsageFlags::TRANSFER_SRC,
                        MemoryLocation::CpuToGpu,
                    )?;
                } else if i > 0 {
                    let loc = MemoryLocation::CpuToGpu;
                    let bytes = |b| buf_bytes(b, npix, k);
                    slot.frame =
                        Buffer::new(d, &mut alloc, "frame", bytes(Buf::Frame), storage, loc)?;
                    slot.mask =
                        Buffer::new(d, &mut alloc, "known mask", bytes(Buf::Mask), storage, loc)?;
                }
                // Whole quads: the quad shaders store the output four at a time.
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

        let sets_n = 4 * FRAMES_IN_FLIGHT as u32;
        let sizes = [
            vk::DescriptorPoolSize::default()
                .ty(vk::DescriptorType::STORAGE_BUFFER)
                .descriptor_count(sets_n * BINDINGS),
            vk::DescriptorPoolSize::default()
                .ty(vk::DescriptorType::STORAGE_TEXEL_BUFFER)
                .descriptor_count(sets_n * TEXEL_BINDINGS),
        ];
        let info = vk::DescriptorPoolCreateInfo::default()
            .max_sets(sets_n)
            .pool_sizes(&sizes);
        // SAFETY: valid device.
        self.desc_pool =
            unsafe { d.create_descriptor_pool(&info, None) }.vk("vkCreateDescriptorPool")?;
        for i in 0..FRAMES_IN_FLIGHT {
            let layouts = [ctx.pipelines.set_layout; 4];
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
                    .query_count(N_TIMESTAMPS);
                // SAFETY: valid device.
                slot.queries =
                    Some(unsafe { d.create_query_pool(&info, None) }.vk("vkCreateQueryPool")?);
            }
        }
        Ok(())
    }

    /// Writes slot `i`'s four descriptor sets. Set 0: src = stat, dst = A;
    /// set 1: A -> B; set 2: B -> A; set 3: the final state -> the slot's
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
        let (_, last, _) = self.route();
        let routing = [
            (Buf::Stat, buffer(Buf::StateA)),
            (Buf::StateA, buffer(Buf::StateB)),
            (Buf::StateB, buffer(Buf::StateA)),
            (last, slot.readback.buffer),
        ];
        for (set, (src, dst)) in slot.sets.iter().zip(routing) {
            let infos: Vec<[vk::DescriptorBufferInfo; 1]> = ALL_BUFS
                .iter()
                .map(|&b| {
                    let handle = match b {
                        Buf::StateA => buffer(src),
                        Buf::StateB => dst,
                        other => buffer(other),
                    };
                    [vk::DescriptorBufferInfo::default()
                        .buffer(handle)
                        .range(vk::WHOLE_SIZE)]
                })
                .collect();
            let texel: Vec<[vk::BufferView; 1]> = TEXEL_BINDING_ORDER
                .iter()
                .map(|&(b, f)| [view(if b == Buf::StateA { src } else { b }, f)])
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

    pub(crate) fn ctx_ref(&self) -> Arc<Context> {
        self.ctx.clone()
    }

    /// The command buffer of the slot the next frame goes to (the one
    /// [`Stream::prepare`] records).
    pub(crate) fn command_buffer(&self) -> vk::CommandBuffer {
        self.slots[self.next_slot()].cmd
    }

    /// The slot the next prepared frame or one-off submission uses.
    fn next_slot(&self) -> usize {
        (self.head + self.count) % FRAMES_IN_FLIGHT
    }

    /// Frames submitted and not yet waited for (at most
    /// [`FRAMES_IN_FLIGHT`]).
    pub fn frames_in_flight(&self) -> usize {
        self.count
    }

    /// `Error::InFlight` unless no frame is in flight: for everything but
    /// submitting a frame.
    fn idle(&self) -> Result<()> {
        if self.count > 0 {
            return Err(Error::InFlight);
        }
        Ok(())
    }

    /// Undoes [`Stream::prepare`] when its submission never happened.
    pub(crate) fn unprepare(&mut self) {
        self.frame_index = self.slots[self.next_slot()].pending.0;
        self.deferred = self.deferred_before;
    }

    /// Whether [`Stream::process`], [`Stream::submit`] and batches record
    /// GPU timestamps and return per-stage [`Timings`] (on by default, where
    /// the device has timestamps). Off, a frame returns no timings and
    /// saves the timestamp writes: on lavapipe each is a synchronization
    /// point, about 0.3 ms per frame for the seven (docs/performance.md).
    /// Takes effect from the next frame submitted.
    pub fn set_timings(&mut self, enabled: bool) {
        self.timings = enabled;
    }

    /// See [`Stream::set_timings`].
    pub fn timings_enabled(&self) -> bool {
        self.timings
    }

    /// Frame width in pixels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Frame height in pixels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// The stream's parameters.
    pub fn params(&self) -> &Params {
        &self.params
    }

    /// Frames processed since the model was created or last reset.
    pub fn frame_index(&self) -> u64 {
        self.frame_index
    }

    /// Sets the frame counter (it decides the bootstrap phase).
    pub fn set_frame_index(&mut self, index: u64) {
        self.frame_index = index;
    }

    fn npix(&self) -> usize {
        self.width as usize * self.height as usize
    }

    /// Memory of this stream in bytes: (device buffers, host staging
    /// buffers). The staging buffers are each frame in flight's: its
    /// upload and readback buffers, and on a CPU device the frame and mask
    /// buffers of the slots after the first (docs/algorithm.md §1).
    pub fn memory_bytes(&self) -> (u64, u64) {
        let dev = self.bufs.iter().map(|b| b.size).sum();
        let host = self.slots.iter();
        let host = host.map(|s| s.upload.size + s.readback.size + s.frame.size + s.mask.size);
        (dev, host.sum())
    }

    /// Device bytes per pixel of the persistent and working buffers.
    pub fn bytes_per_pixel(&self) -> f64 {
        self.memory_bytes().0 as f64 / self.npix() as f64
    }

    /// Processes one frame of tightly packed RGB8 (`width·height·3` bytes)
    /// and returns p(obstacle) per pixel, row-major.
    pub fn process(&mut self, rgb: &[u8]) -> Result<(Vec<f32>, Option<Timings>)> {
        let mut out = vec![0.0; self.npix()];
        let t = self.process_into(rgb, &mut out)?;
        Ok((out, t))
    }

    /// Like [`Stream::process`], writing p(obstacle) into `out`.
    /// Refused with `Error::InFlight` while a submitted frame is in flight.
    pub fn process_into(&mut self, rgb: &[u8], out: &mut [f32]) -> Result<Option<Timings>> {
        self.check_output(out)?;
        self.idle()?;
        self.submit(rgb, 3 * self.width as usize, PixelFormat::Rgb8)?;
        self.wait(out)
    }

    pub(crate) fn check_output(&self, out: &[f32]) -> Result<()> {
        if out.len() != self.npix() {
            return Err(Error::BufferLength {
                what: "output",
                expected: self.npix(),
                got: out.len(),
            });
        }
        Ok(())
    }

    /// Starts a frame without waiting for it: converts and uploads `data`
    /// (`height` rows of `stride_bytes`, pixels in `format`) and submits the
    /// whole pipeline. Collect the result with [`Stream::wait`]; up to
    /// [`FRAMES_IN_FLIGHT`] frames may be in flight per stream, and waits
    /// return them in submission order.
    pub fn submit(&mut self, data: &[u8], stride_bytes: usize, format: PixelFormat) -> Result<()> {
        self.submit_input(&FrameInput {
            data,
            stride: stride_bytes,
            format,
            known: None,
            timestamp_ns: 0,
        })
    }

    /// [`Stream::submit`] with every option of [`FrameInput`].
    pub fn submit_input(&mut self, input: &FrameInput<'_>) -> Result<()> {
        self.prepare(input)?;
        self.submit_cmd().inspect_err(|_| self.unprepare())
    }

    /// Validates and uploads `input` and records the frame, ready to submit.
    pub(crate) fn prepare(&mut self, input: &FrameInput<'_>) -> Result<()> {
        if self.count == FRAMES_IN_FLIGHT {
            return Err(Error::InFlight);
        }
        let (w, h) = (self.width as usize, self.height as usize);
        let row = w * input.format.bytes_per_pixel();
        if input.stride < row {
            return Err(Error::BufferLength {
                what: "row stride in bytes",
                expected: row,
                got: input.stride,
            });
        }
        let need = input.stride * (h - 1) + row;
        if input.data.len() < need {
            return Err(Error::BufferLength {
                what: "frame bytes",
                expected: need,
                got: input.data.len(),
            });
        }
        if let Some(known) = input.known {
            if known.len() != w * h {
                return Err(Error::BufferLength {
                    what: "known-pixel mask",
                    expected: w * h,
                    got: known.len(),
                });
            }
        }
        let slot = self.next_slot();
        self.stage_frame(slot, input)?;
        let direct = self.direct;
        let plan = Plan {
            slot,
            io: Io {
                input: (!direct).then_some((self.slots[slot].upload.buffer, 0)),
                output: (!direct).then_some((self.slots[slot].readback.buffer, 0)),
                host_read: true,
                timestamps: self.timings,
                mask: input.known.is_some(),
                direct,
            },
            edges: true,
            classify: true,
            anneal: true,
            learn: true,
            mode: FrameLearning::for_frame(&self.params, self.frame_index),
            deferred: self.deferred,
            learn_now: false,
        };
        self.record_own(&plan)?;
        self.deferred_before = self.deferred;
        self.deferred = self.defers().then_some(plan.mode);
        self.slots[slot].pending = (self.frame_index, input.timestamp_ns);
        self.slots[slot].stamped = self.timings;
        self.frame_index += 1;
        Ok(())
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

    /// Waits for the oldest frame in flight and writes its p(obstacle) into `out`
    /// (row-major, `width·height`; [`KNOWN`] at known pixels); returns its
    /// per-stage GPU times.
    pub fn wait(&mut self, out: &mut [f32]) -> Result<Option<Timings>> {
        Ok(self.wait_output(out)?.timings)
    }

    /// [`Stream::wait`], also returning the frame's sequence number and the
    /// capture timestamp given with it.
    pub fn wait_output(&mut self, out: &mut [f32]) -> Result<FrameOutput> {
        self.check_output(out)?;
        if self.count == 0 {
            return Err(Error::NothingInFlight);
        }
        let slot = self.wait_cmd()?;
        self.finish_slot(slot, out)
    }

    /// Reads the output and timestamps of the frame [`Stream::prepare`]
    /// recorded last, finished ([`crate::Engine::process_batch`]).
    pub(crate) fn finish(&mut self, out: &mut [f32]) -> Result<FrameOutput> {
        self.finish_slot(self.next_slot(), out)
    }

    /// Reads slot `slot`'s finished frame: output and timestamps.
    fn finish_slot(&mut self, slot: usize, out: &mut [f32]) -> Result<FrameOutput> {
        let s = &self.slots[slot];
        let bytes = s.readback.mapped().ok_or_else(unmapped)?;
        for (o, b) in out.iter_mut().zip(bytes.chunks_exact(4)) {
            *o = f32::from_le_bytes([b[0], b[1], b[2], b[3]]);
        }
        Ok(FrameOutput {
            sequence: s.pending.0,
            timestamp_ns: s.pending.1,
            timings: if s.stamped {
                self.read_timestamps(slot)?
            } else {
                None
            },
        })
    }

    fn stage_frame(&mut self, slot: usize, input: &FrameInput<'_>) -> Result<()> {
        let (w, bpp, stride) = (
            self.width as usize,
            input.format.bytes_per_pixel(),
            input.stride,
        );
        let n = self.npix();
        // Direct: into the host-visible frame and mask buffers themselves
        // (the slot's own, or for the first slot `Buf::Frame` and
        // `Buf::Mask`); else into the slot's upload buffer, frame then mask
        // bits.
        let (frame, mask) = if self.slots[slot].owns_frame() {
            let s = &mut self.slots[slot];
            let frame = s.frame.mapped_mut().ok_or_else(unmapped)?;
            let mask = s.mask.mapped_mut().ok_or_else(unmapped)?;
            (&mut frame[..4 * n], mask)
        } else if self.direct {
            let (head, tail) = self.bufs.split_at_mut(Buf::Mask as usize);
            let frame = head[Buf::Frame as usize]
                .mapped_mut()
                .ok_or_else(unmapped)?;
            let mask = tail[0].mapped_mut().ok_or_else(unmapped)?;
            (&mut frame[..4 * n], mask)
        } else {
            self.slots[slot]
                .upload
                .mapped_mut()
                .ok_or_else(unmapped)?
                .split_at_mut(4 * n)
        };
        for (y, drow) in frame.chunks_exact_mut(4 * w).enumerate() {
            pack_rgba_row(
                input.format,
                drow,
                &input.data[y * stride..y * stride + w * bpp],
            );
        }
        if let Some(known) = input.known {
            for (word, px) in mask.chunks_exact_mut(4).zip(known.chunks(32)) {
                let bits = px
                    .iter()
                    .enumerate()
                    .fold(0u32, |acc, (i, &v)| acc | u32::from(v != 0) << i);
                word.copy_from_slice(&bits.to_le_bytes());
            }
        } else if self.direct {
            // (The copy path clears the mask with a fill on the device.)
            mask.fill(0);
        }
        Ok(())
    }

    /// Records one frame into the caller's command buffer, on an engine
    /// made with [`crate::Engine::from_external`] (or any engine).
    ///
    /// Reads the frame as packed RGBA8 (one `u32` per pixel, R in the low
    /// byte), `width·height·4` bytes at `input_offset` of `input`; writes
    /// p(obstacle) as `f32`, `width·height·4` bytes at `output_offset` of
    /// `output`. Both buffers need TRANSFER usage (SRC for input, DST for
    /// output).
    ///
    /// Barrier contract: before this frame, the caller's writes to `input`
    /// must be available to `COPY` / `TRANSFER_READ` (a barrier from the
    /// writing stage to `VK_PIPELINE_STAGE_2_COPY_BIT`,
    /// `VK_ACCESS_2_TRANSFER_READ_BIT`). The last access to `output` is a
    /// copy (`COPY` / `TRANSFER_WRITE`): the caller places a barrier from it
    /// before reading `output`. riskseg's first command is a barrier that
    /// orders it after its own earlier frames in the same queue. The frame
    /// counter advances when this returns.
    ///
    /// # Safety
    /// `cb` must be a primary command buffer in the recording state on this
    /// engine's device and outside a render pass; the buffers must be valid
    /// and large enough; the stream's buffers must not be in use by another
    /// submission that is not ordered before this one. On a CPU device,
    /// where [`Stream::submit`] writes the frame into the stream's own
    /// buffer from the host (direct frames), the work recorded here must
    /// have completed before this stream submits a frame of its own. The
    /// recorded frame leaves its weight update to the next frame (the quad
    /// path, [`Stream`]'s `deferred`), so it must also have completed before
    /// the model is read ([`Stream::model`], a model file's save), which
    /// applies that update.
    pub unsafe fn record_into(
        &mut self,
        cb: vk::CommandBuffer,
        input: vk::Buffer,
        input_offset: u64,
        output: vk::Buffer,
        output_offset: u64,
    ) -> Result<()> {
        self.idle()?;
        let plan = Plan {
            slot: self.next_slot(),
            io: Io {
                input: Some((input, input_offset)),
                output: Some((output, output_offset)),
                host_read: false,
                timestamps: false,
                mask: false,
                direct: false,
            },
            edges: true,
            classify: true,
            anneal: true,
            learn: true,
            mode: FrameLearning::for_frame(&self.params, self.frame_index),
            deferred: self.deferred,
            learn_now: false,
        };
        // SAFETY: forwarded from the caller.
        unsafe { self.record(cb, &plan) };
        self.deferred = self.defers().then_some(plan.mode);
        self.frame_index += 1;
        Ok(())
    }

    /// Runs some stages on whatever the buffers hold (for stage tests):
    /// `Stage::Learn` learns in the mode of the current frame index; no
    /// upload or readback happens, and the frame counter does not move.
    pub fn run_stages(&mut self, stages: &[Stage]) -> Result<Option<Timings>> {
        self.idle()?;
        self.apply_deferred()?;
        let slot = self.next_slot();
        let plan = Plan {
            slot,
            io: Io {
                input: None,
                output: None,
                host_read: false,
                timestamps: true,
                mask: false,
                direct: false,
            },
            edges: stages.contains(&Stage::Edges),
            classify: stages.contains(&Stage::Classify),
            anneal: stages.contains(&Stage::Anneal),
            learn: stages.contains(&Stage::Learn),
            mode: FrameLearning::for_frame(&self.params, self.frame_index),
            deferred: None,
            learn_now: true,
        };
        self.record_own(&plan)?;
        self.submit_cmd()?;
        self.wait_cmd()?;
        self.read_timestamps(slot)
    }

    /// The buffer holding the final p(b) after annealing.
    pub fn final_state(&self) -> Buf {
        self.route().1
    }

    /// The buffer learning writes p(obstacle) into (the state buffer that
    /// annealing no longer needs).
    pub fn output_buffer(&self) -> Buf {
        self.route().2
    }

    /// (descriptor set whose `src` is the final state, final state, output).
    fn route(&self) -> (usize, Buf, Buf) {
        // One set per annealing dispatch: Stat -> A, then A -> B, B -> A.
        match self
            .ctx
            .pipelines
            .anneal_kernel
            .dispatches(self.params.k_max)
        {
            0 => (0, Buf::Stat, Buf::StateA),
            k if k % 2 == 1 => (1, Buf::StateA, Buf::StateB),
            _ => (2, Buf::StateB, Buf::StateA),
        }
    }

    fn record_own(&mut self, plan: &Plan) -> Result<()> {
        self.rerecord(|s, cb| {
            // SAFETY: `cb` is recording on this stream's device.
            unsafe { s.record(cb, plan) }
        })
    }

    /// Resets the next slot's pool and records its command buffer with `f`.
    fn rerecord(&mut self, f: impl FnOnce(&Self, vk::CommandBuffer)) -> Result<()> {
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
            f(self, cmd);
            d.end_command_buffer(cmd).vk("vkEndCommandBuffer")?;
        }
        Ok(())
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
        self.ctx.spin_begin();
        self.count += 1;
        Ok(())
    }

    /// Waits for the oldest submission in flight; returns its slot.
    fn wait_cmd(&mut self) -> Result<usize> {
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
        self.ctx.spin_end();
        Ok(slot)
    }

    fn read_timestamps(&self, slot: usize) -> Result<Option<Timings>> {
        let Some(pool) = self.slots[slot].queries else {
            return Ok(None);
        };
        let mut ts = [0u64; N_TIMESTAMPS as usize];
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

    /// Records `plan` into `cb`.
    ///
    /// # Safety
    /// `cb` must be recording on this stream's device.
    unsafe fn record(&self, cb: vk::CommandBuffer, plan: &Plan) {
        let ctx = &self.ctx;
        let d = &ctx.device;
        let s2 = &ctx.sync2;
        let barrier = |h: Hazard| {
            // SAFETY: `cb` is recording (caller's contract).
            unsafe { s2.barrier(d, cb, h) }
        };
        let queries = self.slots[plan.slot].queries.filter(|_| plan.io.timestamps);
        // A direct frame uses its slot's sets, which name the slot's frame,
        // mask and readback buffers; everything else reads `Buf::Frame` and
        // `Buf::Mask`, which the first slot's sets name.
        let set_slot = if plan.io.direct { plan.slot } else { 0 };
        let sets = &self.slots[set_slot].sets;
        let stamp = |stage: vk::PipelineStageFlags2, q: u32| {
            if let Some(pool) = queries {
                // SAFETY: as above; the pool was reset at the start.
                unsafe { s2.timestamp(d, cb, stage, pool, q) }
            }
        };
        let run = self.dispatch(cb);
        let mut push = self.push(plan.mode);
        // Cleared for a frame without a mask: by a fill on the copy path,
        // by the host for direct frames (stage tests write it themselves).
        if !plan.io.mask && (plan.io.input.is_some() || plan.io.direct) {
            push.flags |= FLAG_NO_MASK;
        }
        let buf = |b: Buf| self.bufs[b as usize].buffer;
        let bytes = 4 * self.npix() as u64;
        let (learn_set, _, out_buf) = self.route();
        // Direct frames: learning writes the output into the readback buffer.
        let learn_set = if plan.io.direct { 3 } else { learn_set };
        // Four pixels per invocation where the pixel count allows.
        let quads = push.npix % 4 == 0;
        type St = vk::PipelineStageFlags2;

        // SAFETY: `cb` is recording; every handle belongs to this stream or
        // is the caller's, valid by contract.
        unsafe {
            if let Some(pool) = queries {
                d.cmd_reset_query_pool(cb, pool, 0, N_TIMESTAMPS);
            }
            stamp(St::TOP_OF_PIPE, 0);
            barrier(command::PREVIOUS_FRAME);
            if let Some((src, offset)) = plan.io.input {
                let region = [vk::BufferCopy::default().src_offset(offset).size(bytes)];
                d.cmd_copy_buffer(cb, src, buf(Buf::Frame), &region);
                if plan.io.mask {
                    let region = [vk::BufferCopy::default()
                        .src_offset(offset + bytes)
                        .size(self.bufs[Buf::Mask as usize].size)];
                    d.cmd_copy_buffer(cb, src, buf(Buf::Mask), &region);
                } else {
                    d.cmd_fill_buffer(cb, buf(Buf::Mask), 0, vk::WHOLE_SIZE, 0);
                }
            }
            // edges4 stores every word of the edge bits whole; edges.comp
            // ORs bits into cleared words.
            let clear_bits = plan.edges && self.width % 4 != 0;
            if clear_bits {
                d.cmd_fill_buffer(cb, buf(Buf::Bits), 0, vk::WHOLE_SIZE, 0);
            }
            // learn4 appends to the replacement list from zero.
            let clear_count = plan.learn && quads;
            if clear_count {
                d.cmd_fill_buffer(cb, buf(Buf::ReplaceCount), 0, vk::WHOLE_SIZE, 0);
            }
            if plan.io.input.is_some() || clear_bits || clear_count {
                barrier(command::UPLOAD_TO_COMPUTE);
            }
            stamp(St::ALL_TRANSFER, 1);
            // Edges and classification are independent: no barrier between.
            if plan.edges {
                if self.width % 4 == 0 {
                    run.run(ctx.pipelines.edges4, sets[0], &push, 32);
                } else {
                    run.run(ctx.pipelines.edges, sets[0], &push, 1);
                }
            }
            stamp(St::COMPUTE_SHADER, 2);
            if plan.classify {
                if quads {
                    match plan.deferred {
                        // The previous frame's weight update first.
                        Some(mode) => self.run_deferred(&run, mode, 0, set_slot),
                        None => run.run(ctx.pipelines.classify4, sets[0], &push, 4),
                    }
                } else {
                    run.run(ctx.pipelines.classify, sets[0], &push, 1);
                }
            }
            stamp(St::COMPUTE_SHADER, 3);
            if plan.edges || plan.classify {
                barrier(command::COMPUTE_TO_COMPUTE);
            }
            if plan.anneal && self.params.k_max > 0 {
                let kernel = ctx.pipelines.anneal_kernel;
                let (wide, pairs) = (ctx.pipelines.anneal_wide, ctx.pipelines.anneal_pairs);
                let anneal = if self.width % 8 == 0 && pairs != vk::Pipeline::null() {
                    pairs
                } else if self.width % 4 == 0 && wide != vk::Pipeline::null() {
                    wide
                } else {
                    ctx.pipelines.anneal
                };
                let groups = kernel.groups(
                    self.width,
                    self.height,
                    self.tile_rows,
                    ctx.pipelines.anneal_workgroup,
                    run.max_groups,
                );
                for n in 0..kernel.dispatches(self.params.k_max) {
                    if n > 0 {
                        barrier(command::COMPUTE_TO_COMPUTE);
                    }
                    push.step0 = n * kernel.steps();
                    push.steps = kernel.steps().min(self.params.k_max - push.step0);
                    let set = match n {
                        0 => 0,
                        n if n % 2 == 1 => 1,
                        _ => 2,
                    };
                    run.run_groups(anneal, sets[set], &push, groups);
                }
                barrier(command::COMPUTE_TO_COMPUTE);
            }
            stamp(St::COMPUTE_SHADER, 4);
            if plan.learn {
                if quads {
                    // Output and skip marks, then the replacements learn4
                    // listed (on a GPU a fixed grid walks them: replace4).
                    let set = sets[learn_set];
                    match self.learn_grid() {
                        // A CPU device: learn4's workgroups learn their own
                        // lists (glsl/learn4.comp), no second dispatch.
                        Some(groups) => run.run_groups(ctx.pipelines.learn4, set, &push, groups),
                        None => {
                            run.run(ctx.pipelines.learn4, set, &push, 4);
                            barrier(command::COMPUTE_TO_COMPUTE);
                            let groups = self.replace_groups();
                            run.run_groups(ctx.pipelines.replace4, set, &push, [groups, 1, 1]);
                        }
                    }
                    if plan.learn_now {
                        barrier(command::COMPUTE_TO_COMPUTE);
                        self.run_deferred(&run, plan.mode, FLAG_UPDATE_ONLY, set_slot);
                    }
                } else {
                    run.run(ctx.pipelines.learn, sets[learn_set], &push, 1);
                }
            }
            stamp(St::COMPUTE_SHADER, 5);
            if plan.io.direct {
                barrier(command::COMPUTE_TO_HOST);
            }
            if let Some((dst, offset)) = plan.io.output {
                barrier(command::COMPUTE_TO_COPY);
                let region = [vk::BufferCopy::default().dst_offset(offset).size(bytes)];
                d.cmd_copy_buffer(cb, buf(out_buf), dst, &region);
                if plan.io.host_read {
                    barrier(command::COPY_TO_HOST);
                }
            }
            stamp(St::ALL_COMMANDS, 6);
        }
    }

    /// Workgroups of replace4.comp's fixed grid on a GPU: enough for every
    /// quad of a first frame, capped. (A CPU device has no replace4
    /// dispatch: learn4's workgroups learn their own lists.)
    fn replace_groups(&self) -> u32 {
        let quads = (self.npix() / 4) as u32;
        quads.div_ceil(self.ctx.pipelines.workgroup).clamp(1, 1024)
    }

    /// learn4's grid where it walks the frame in runs (a CPU device,
    /// glsl/learn4.comp `RUN`, [`learn_groups`]); None: one invocation per
    /// quad.
    fn learn_grid(&self) -> Option<[u32; 3]> {
        let p = &self.ctx.pipelines;
        (p.learn_run > 0).then(|| {
            let quads = (self.npix() / 4) as u32;
            let t = self.ctx.cpu_threads.max(1);
            let groups = learn_groups(quads, p.learn_run, p.lanes, p.workgroup, t, self.params.k);
            [groups, 1, 1]
        })
    }

    /// Replacement lists, each with its count: one per learn4 workgroup
    /// where it walks the frame (a CPU device), else one.
    fn replace_lists(&self) -> u32 {
        self.learn_grid().map_or(1, |g| g[0])
    }

    /// Whether learning defers its weight update to the next frame's
    /// classification: the quad path (glsl/classify4.comp).
    fn defers(&self) -> bool {
        self.npix() % 4 == 0
    }

    /// Applies the last frame's deferred weight update now, in a submission
    /// of its own (before the model is read or stages run alone).
    fn apply_deferred(&mut self) -> Result<()> {
        let Some(mode) = self.deferred else {
            return Ok(());
        };
        self.idle()?;
        self.rerecord(|s, cb| {
            let ctx = &s.ctx;
            let (d, sync2) = (&ctx.device, &ctx.sync2);
            // SAFETY: `cb` is recording on this stream's device.
            unsafe {
                sync2.barrier(d, cb, command::PREVIOUS_FRAME);
                s.run_deferred(&s.dispatch(cb), mode, FLAG_UPDATE_ONLY, 0);
            }
        })?;
        self.submit_cmd()?;
        self.wait_cmd()?;
        self.deferred = None;
        Ok(())
    }

    /// Records classify4 applying the weight update of `mode`'s frame
    /// (`FLAG_PENDING`, plus `flags`: `FLAG_UPDATE_ONLY` for the update
    /// alone), over slot `slot`'s set whose src is that frame's final p(b)
    /// (any slot's: the update does not depend on the frame).
    ///
    /// # Safety
    /// `run.cb` must be recording on this stream's device.
    unsafe fn run_deferred(
        &self,
        run: &Dispatch<'_>,
        mode: FrameLearning,
        flags: u32,
        slot: usize,
    ) {
        let mut push = self.push(mode);
        push.flags |= FLAG_PENDING | flags;
        let set = self.slots[slot].sets[self.route().0];
        // SAFETY: forwarded from the caller.
        unsafe { run.run(self.ctx.pipelines.classify4, set, &push, 4) };
    }

    /// The push constants of a frame learning in `mode`, with this
    /// stream's tile height (the thread count reaches the shaders as
    /// `gl_NumWorkGroups.z`, `vk::command::dispatch_size`).
    fn push(&self, mode: FrameLearning) -> Push {
        let mut push = Push::new(&self.params, self.width, self.height, mode);
        push.tile_rows = self.tile_rows;
        push
    }

    /// The dispatch recorder for `cb`.
    fn dispatch(&self, cb: vk::CommandBuffer) -> Dispatch<'_> {
        let ctx = &self.ctx;
        Dispatch {
            device: &ctx.device,
            cb,
            layout: ctx.pipelines.layout,
            workgroup: ctx.pipelines.workgroup,
            threads: ctx.cpu_threads.max(1),
            max_groups: ctx.limits.max_compute_work_group_count,
        }
    }

    /// Runs `f` in a one-off submission ordered after all earlier work.
    fn one_off(&mut self, f: impl FnOnce(&ash::Device, vk::CommandBuffer)) -> Result<()> {
        self.idle()?;
        self.rerecord(|s, cb| {
            let (d, sync2) = (&s.ctx.device, &s.ctx.sync2);
            // SAFETY: `cb` is recording on this stream's device.
            unsafe { sync2.barrier(d, cb, command::EARLIER_WORK_TO_COPY) };
            f(d, cb);
            // SAFETY: as above.
            unsafe { sync2.barrier(d, cb, command::COPY_TO_HOST) };
        })?;
        self.submit_cmd()?;
        self.wait_cmd().map(|_| ())
    }

    /// Fills a device buffer with a repeated 32-bit pattern (tests poison
    /// outputs with 0xFFFF_FFFF, a NaN, before a dispatch).
    pub fn fill_buffer(&mut self, b: Buf, pattern: u32) -> Result<()> {
        let dst = self.bufs[b as usize].buffer;
        self.one_off(|d, cb| {
            // SAFETY: recording command buffer, valid buffer.
            unsafe { d.cmd_fill_buffer(cb, dst, 0, vk::WHOLE_SIZE, pattern) }
        })
    }

    /// Copies `bytes` into the start of a device buffer.
    pub fn write_buffer(&mut self, b: Buf, bytes: &[u8]) -> Result<()> {
        let size = self.bufs[b as usize].size;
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
        let (src, dst, n) = (
            staging.buffer,
            self.bufs[b as usize].buffer,
            bytes.len() as u64,
        );
        let r = self.one_off(|d, cb| {
            let region = [vk::BufferCopy::default().size(n)];
            // SAFETY: recording command buffer, valid buffers.
            unsafe { d.cmd_copy_buffer(cb, src, dst, &region) }
        });
        staging.destroy(&ctx.device, &mut ctx.allocator());
        r
    }

    /// Reads a whole device buffer back.
    pub fn read_buffer(&mut self, b: Buf) -> Result<Vec<u8>> {
        let size = self.bufs[b as usize].size;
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
        let (src, dst) = (self.bufs[b as usize].buffer, staging.buffer);
        let r = self.one_off(|d, cb| {
            let region = [vk::BufferCopy::default().size(size)];
            // SAFETY: recording command buffer, valid buffers.
            unsafe { d.cmd_copy_buffer(cb, src, dst, &region) }
        });
        let out = r.map(|()| staging.mapped().map(<[u8]>::to_vec).unwrap_or_default());
        staging.destroy(&ctx.device, &mut ctx.allocator());
        out
    }

    /// Empties the model: every prototype slot free, every weight 0, frame
    /// counter 0.
    pub fn clear_model(&mut self) -> Result<()> {
        self.fill_buffer(Buf::Protos, 0)?;
        self.fill_buffer(Buf::Weights, 0)?;
        self.fill_buffer(Buf::Slots, 0)?;
        self.deferred = None;
        self.frame_index = 0;
        Ok(())
    }

    /// Reads the model (prototypes and weights) back from the GPU, in the
    /// reference's layout (prototype-major over all pixels). The last
    /// frame's weight update, which learning leaves to the next frame's
    /// classification, is applied first (one submission), so the model is
    /// the reference's after that frame.
    pub fn model(&mut self) -> Result<Model> {
        self.apply_deferred()?;
        let (n, k) = (self.npix(), self.params.k as usize);
        let from_device = |dev: &[u32]| -> Vec<u32> {
            (0..k)
                .flat_map(|i| (0..n).map(move |p| dev[model_index(i, p, k, n)]))
                .collect()
        };
        let protos = from_device(&words(&self.read_buffer(Buf::Protos)?));
        let weights = from_device(&words(&self.read_buffer(Buf::Weights)?))
            .into_iter()
            .map(f32::from_bits)
            .collect();
        Ok(Model {
            npix: n,
            k,
            protos,
            weights,
        })
    }

    /// Replaces the model on the GPU.
    pub fn set_model(&mut self, model: &Model) -> Result<()> {
        let (n, k) = (self.npix(), self.params.k as usize);
        if model.npix != n
            || model.k != k
            || model.protos.len() != n * k
            || model.weights.len() != n * k
        {
            return Err(Error::BufferLength {
                what: "model",
                expected: n * k,
                got: model.protos.len().min(model.weights.len()),
            });
        }
        let to_device = |words: &mut dyn Iterator<Item = u32>| -> Vec<u8> {
            let mut dev = vec![0u32; k * n.next_multiple_of(32)];
            for (j, word) in words.enumerate() {
                dev[model_index(j / n, j % n, k, n)] = word;
            }
            dev.iter().flat_map(|w| w.to_le_bytes()).collect()
        };
        let p = to_device(&mut model.protos.iter().copied());
        let w = to_device(&mut model.weights.iter().map(|w| w.to_bits()));
        self.write_buffer(Buf::Protos, &p)?;
        self.write_buffer(Buf::Weights, &w)?;
        self.write_buffer(Buf::Slots, &slots_in_use(model))?;
        // The model is replaced whole: the last frame's update is moot.
        self.deferred = None;
        Ok(())
    }
}

/// Where prototype (or weight) `i` of pixel `p` lies in the device's model
/// buffers, `k` prototypes for each of `n` pixels: the first `ceil(k/2)`
/// slots of every pixel, then the rest, each half prototype-major within
/// blocks of 32 pixels (glsl/common.glsl `model_index`). A bijection onto
/// `0..k·ceil(n/32)·32`.
pub fn model_index(i: usize, p: usize, k: usize, n: usize) -> usize {
    let (h, b, blocks) = (k.div_ceil(2), p >> 5, n.div_ceil(32));
    let block = if i < h {
        b * h + i
    } else {
        blocks * h + b * (k - h) + (i - h)
    };
    block * 32 + (p & 31)
}

/// `Buf::Slots` of a model: per pixel, 1 + its highest occupied slot (0 for
/// none), one byte each, padded to whole words.
pub fn slots_in_use(model: &Model) -> Vec<u8> {
    let n = model.npix;
    let mut out = vec![0u8; n.next_multiple_of(4)];
    for (p, o) in out.iter_mut().enumerate().take(n) {
        let used = (0..model.k)
            .rev()
            .find(|&i| model.protos[i * n + p] & crate::reference::OCCUPIED != 0);
        // k is at most MAX_K = 16 (Params::validate): the count fits a byte.
        *o = used.map_or(0, |i| i as u8 + 1);
    }
    out
}

/// A host-visible buffer of the stream without a mapping.
fn unmapped() -> Error {
    Error::Vulkan {
        call: "vkMapMemory",
        result: vk::Result::ERROR_MEMORY_MAP_FAILED,
    }
}

/// Little-endian bytes as `u32` words.
pub fn words(bytes: &[u8]) -> Vec<u32> {
    bytes
        .chunks_exact(4)
        .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect()
}

impl Drop for Stream {
    fn drop(&mut self) {
        let ctx = self.ctx.clone();
        let d = &ctx.device;
        for i in 0..self.count {
            // Frames submitted and never waited for: let them finish first.
            // On device loss the wait fails and the GPU is gone anyway.
            let fence = self.slots[(self.head + i) % FRAMES_IN_FLIGHT].fence;
            // SAFETY: valid fence.
            let _ = unsafe { d.wait_for_fences(&[fence], true, u64::MAX) };
            ctx.spin_end();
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
            for v in self.views {
                d.destroy_buffer_view(v, None);
            }
        }
        let mut alloc = ctx.allocator();
        for b in &mut self.bufs {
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

impl std::fmt::Debug for Stream {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Stream")
            .field("width", &self.width)
            .field("height", &self.height)
            .field("frame_index", &self.frame_index)
            .field("params", &self.params)
            .finish_non_exhaustive()
    }
}

#[cfg(test)]
mod model_index_tests {
    use super::model_index;

    #[test]
    fn model_index_is_a_bijection_onto_the_buffer() {
        for k in [1usize, 2, 3, 10, 16] {
            for n in [1usize, 31, 32, 33, 100, 1000] {
                let len = k * n.next_multiple_of(32);
                let mut seen = vec![false; len];
                for i in 0..k {
                    for p in 0..n {
                        let j = model_index(i, p, k, n);
                        assert!(
                            j < len && !seen[j],
                            "k {k}, n {n}: slot {i} of pixel {p} at {j}"
                        );
                        seen[j] = true;
                    }
                }
                // The first half of a block's slots is contiguous.
                let h = k.div_ceil(2);
                assert_eq!(model_index(h - 1, 0, k, n), (h - 1) * 32);
            }
        }
    }
}
