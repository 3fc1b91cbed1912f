//! One camera stream: its persistent per-pixel buffers on the device
//! (src/stream/resources.rs), the frame ring (ring.rs), its plans
//! (src/plan.rs) and their recording (record.rs), and host pixel packing
//! (pack.rs).
//!
//! Per frame nothing is allocated, no descriptor is written and no pipeline
//! is made: the next slot's command buffer is re-recorded from the stream's
//! frame plan (its push constants change with the frame index) and
//! submitted.

mod hooks;
mod model;
mod pack;
mod record;
mod resources;
mod ring;

use std::sync::Arc;

use ash::vk;

pub use pack::{pack_rgba_row, FrameInput, PixelFormat};

use crate::context::Context;
use crate::error::{Error, Result};
use crate::kernels::{split_pipeline_specs, Buf, ALL_BUFS};
use crate::layout::{self, ModelChunks};
use std::sync::atomic::Ordering;

use crate::params::{FrameLearning, Params};
use crate::plan::{replace_lists, Geometry, Io, Plan, PlanSpec};
use crate::profile::tile_rows;
use crate::vk::memory::Buffer;
use record::FrameArgs;
use resources::{Slot, TEXEL_VIEWS};

/// The four stages, for [`Stream::run_stages`] (tests).
#[doc(hidden)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stage {
    /// Scharr-weighted Sobel and edge flags (glsl/edges.comp).
    Edges,
    /// BNN classification (glsl/classify.comp).
    Classify,
    /// k_max annealing steps (glsl/anneal.comp).
    Anneal,
    /// Conditional or traditional learning (glsl/learn.comp, with
    /// glsl/replace.comp on a GPU).
    Learn,
}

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

/// One camera: frame size, parameters, and the per-pixel model on the
/// device.
pub struct Stream {
    ctx: Arc<Context>,
    width: u32,
    height: u32,
    params: Params,
    geometry: Geometry,
    bufs: Vec<Buffer>,
    /// Read-only texel views of the buffers, in `TEXEL_VIEWS` order.
    views: [vk::BufferView; TEXEL_VIEWS.len()],
    /// How the model is split over buffers: `bufs` holds buffer 0 of the
    /// prototypes and weights, `chunk_bufs` the others (prototypes,
    /// weights), `chunk_views` their four-texel views.
    chunks: ModelChunks,
    chunk_bufs: Vec<[Buffer; 2]>,
    chunk_views: Vec<[vk::BufferView; 2]>,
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
    /// Frames go straight into host-visible device buffers and the output
    /// straight into the mapped readback buffer (the profile's
    /// `direct_frames`, a CPU device); otherwise through staging copies.
    direct: bool,
    /// The plans, built once: a frame of this stream's own (direct or
    /// staged), a frame recorded into a caller's command buffer, and the
    /// flush of a deferred weight update.
    frame_plan: Plan,
    external_plan: Plan,
    flush_plan: Plan,
    /// The weight update of the last frame, not yet applied: learning
    /// leaves it to the next frame's classification, which reads the model
    /// anyway (glsl/classify.comp `FLAG_PENDING`), so the model is read
    /// once per frame instead of twice. Its p(b) stays in the final state
    /// buffer and its winners and skip marks in `aux` until then;
    /// [`Stream::model`] and `run_stages` apply it first, `set_model` and
    /// `clear_model` drop it.
    deferred: Option<FrameLearning>,
    /// `deferred` before the last prepared frame ([`Stream::unprepare`]).
    deferred_before: Option<FrameLearning>,
}

/// Frames a stream may have in flight ([`Stream::submit`]): the host
/// converts and writes frame t + 1 and reads frame t − 1 while the device
/// runs frame t, and the queue goes from one frame to the next without
/// waiting for the host.
pub const FRAMES_IN_FLIGHT: usize = 2;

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
        // The frame-sized buffers (4 B/px) and their one-texel views.
        let frame = Buf::Frame.bytes(npix, k, 1);
        if frame > range {
            return Err(bad(format!(
                "a {frame}-byte frame buffer is over the device's maxStorageBufferRange \
                 of {range}"
            )));
        }
        let texels = u64::from(ctx.limits.max_texel_buffer_elements);
        if frame / 4 > texels {
            return Err(bad(format!(
                "{} texels per frame buffer are over the device's \
                 maxTexelBufferElements of {texels}",
                frame / 4
            )));
        }
        // The model, split over as many buffers as the limits need.
        let cap = ctx.model_chunk_cap.load(Ordering::Relaxed).min(range);
        let chunks = ModelChunks::new(params.k as usize, npix as usize, cap, texels)
            .map_err(|why| bad(format!("at k = {k}, {why}")))?;
        let need = device_bytes(npix, k);
        if let Some(why) = layout::memory_refusal(width, height, k, need, &ctx.info.heaps) {
            return Err(bad(why));
        }
        if chunks.buffers > 1 {
            let specs = split_pipeline_specs(&ctx.profile);
            ctx.pipelines.ensure_split(&ctx.device, &specs)?;
        }
        let profile = ctx.profile;
        let wg = u64::from(profile.workgroup);
        let max_groups = u64::from(ctx.limits.max_compute_work_group_count[0])
            * u64::from(ctx.limits.max_compute_work_group_count[1]);
        if npix.div_ceil(wg) > max_groups {
            return Err(bad("more pixels than one dispatch can cover".into()));
        }
        let limits = ctx.limits.max_compute_work_group_count;
        let geometry = Geometry {
            width,
            height,
            k: params.k,
            k_max: params.k_max,
            tile_rows: tile_rows(
                width,
                height,
                profile.anneal.workgroup(),
                profile.cpu_threads,
            ),
            max_groups: limits,
        };
        let groups = profile
            .anneal
            .groups(width, height, geometry.tile_rows, limits);
        if groups.iter().zip(&limits).any(|(g, max)| g > max) {
            return Err(bad(format!(
                "the annealing dispatch needs {groups:?} workgroups, over the device's \
                 maxComputeWorkGroupCount of {limits:?}"
            )));
        }
        let direct = profile.direct_frames;
        let own_io = if direct { Io::Direct } else { Io::Staged };
        let mut s = Stream {
            ctx: ctx.clone(),
            width,
            height,
            params,
            geometry,
            bufs: Vec::new(),
            views: [vk::BufferView::null(); TEXEL_VIEWS.len()],
            desc_pool: vk::DescriptorPool::null(),
            slots: Vec::new(),
            head: 0,
            count: 0,
            frame_index: 0,
            timings: true,
            direct,
            chunks,
            chunk_bufs: Vec::new(),
            chunk_views: Vec::new(),
            frame_plan: Plan::build(&profile, &geometry, PlanSpec::frame(own_io)),
            external_plan: Plan::build(&profile, &geometry, PlanSpec::frame(Io::External)),
            flush_plan: Plan::flush(&profile, &geometry),
            deferred: None,
            deferred_before: None,
        };
        // On failure `s` drops and frees whatever was created.
        s.create_resources(npix, k)?;
        s.clear_model()?;
        // No pixel is known until a frame says so (also for `run_stages`).
        s.fill_buffer(Buf::Mask, 0)?;
        Ok(s)
    }

    pub(crate) fn ctx_ref(&self) -> Arc<Context> {
        self.ctx.clone()
    }

    /// Annealing dispatches per frame.
    fn anneal_dispatches(&self) -> u32 {
        self.ctx.profile.anneal.dispatches(self.params.k_max)
    }

    /// Replacement lists, one per learn workgroup where learning walks the
    /// frame (a CPU device), else one.
    fn replace_lists(&self) -> u32 {
        replace_lists(&self.ctx.profile, &self.geometry)
    }

    /// Frames submitted and not yet waited for (at most
    /// [`FRAMES_IN_FLIGHT`]).
    pub fn frames_in_flight(&self) -> usize {
        self.count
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

    /// How the model is split over buffers.
    pub(crate) fn model_chunks(&self) -> crate::layout::ModelChunks {
        self.chunks
    }

    /// Buffer `j` of the model's prototypes or weights (`b`), `j <
    /// chunks.buffers`.
    pub(crate) fn model_buffer(&self, b: Buf, j: usize) -> &Buffer {
        match j.checked_sub(1) {
            None => &self.bufs[b as usize],
            Some(i) => &self.chunk_bufs[i][usize::from(b == Buf::Weights)],
        }
    }

    fn npix(&self) -> usize {
        self.width as usize * self.height as usize
    }

    /// Memory of this stream in bytes: (device buffers, host staging
    /// buffers). The staging buffers are each frame in flight's: its
    /// upload and readback buffers, and on a CPU device the frame and mask
    /// buffers of the slots after the first (docs/algorithm.md §1).
    pub fn memory_bytes(&self) -> (u64, u64) {
        let chunks = self.chunk_bufs.iter().flatten();
        let dev = self.bufs.iter().chain(chunks).map(|b| b.size).sum();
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
        pack::check_input(input, w, h)?;
        let slot = self.next_slot();
        self.stage_frame(slot, input)?;
        let direct = self.direct;
        let args = FrameArgs {
            slot,
            io: if direct { Io::Direct } else { Io::Staged },
            mode: FrameLearning::for_frame(&self.params, self.frame_index),
            deferred: self.deferred,
            mask: input.known.is_some(),
            timestamps: self.timings,
            input: (!direct).then_some((self.slots[slot].upload.buffer, 0)),
            output: (!direct).then_some((self.slots[slot].readback.buffer, 0)),
        };
        self.rerecord(|s, cb| {
            // SAFETY: `cb` is recording on this stream's device; the copies'
            // buffers are the slot's own.
            unsafe { s.record(cb, &s.frame_plan, &args) }
        })?;
        self.deferred_before = self.deferred;
        self.deferred = Some(args.mode);
        self.slots[slot].pending = (self.frame_index, input.timestamp_ns);
        self.slots[slot].stamped = self.timings;
        self.frame_index = self.frame_index.saturating_add(1);
        Ok(())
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
    /// Writes `input` into the slot's host-visible buffers: for direct
    /// frames into the frame and mask buffers themselves (the slot's own,
    /// or for the first slot `Buf::Frame` and `Buf::Mask`), else into the
    /// slot's upload buffer, frame then mask bits.
    fn stage_frame(&mut self, slot: usize, input: &FrameInput<'_>) -> Result<()> {
        let (w, n) = (self.width as usize, self.npix());
        let direct = self.direct;
        let (frame, mask) = if self.slots[slot].owns_frame() {
            let s = &mut self.slots[slot];
            let frame = s.frame.mapped_mut().ok_or_else(unmapped)?;
            let mask = s.mask.mapped_mut().ok_or_else(unmapped)?;
            (&mut frame[..4 * n], mask)
        } else if direct {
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
        // The copy path clears the mask with a fill on the device.
        pack::pack_frame(input, w, frame, mask, direct);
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
        let args = FrameArgs {
            slot: self.next_slot(),
            io: Io::External,
            mode: FrameLearning::for_frame(&self.params, self.frame_index),
            deferred: self.deferred,
            mask: false,
            timestamps: false,
            input: Some((input, input_offset)),
            output: Some((output, output_offset)),
        };
        // SAFETY: forwarded from the caller.
        unsafe { self.record(cb, &self.external_plan, &args) }?;
        self.deferred = Some(args.mode);
        self.frame_index = self.frame_index.saturating_add(1);
        Ok(())
    }

    /// Applies the last frame's deferred weight update now, in a submission
    /// of its own (before the model is read or stages run alone).
    fn apply_deferred(&mut self) -> Result<()> {
        let Some(mode) = self.deferred else {
            return Ok(());
        };
        self.idle()?;
        let args = FrameArgs {
            slot: self.next_slot(),
            io: Io::None,
            mode,
            deferred: Some(mode),
            mask: false,
            timestamps: false,
            input: None,
            output: None,
        };
        self.rerecord(|s, cb| {
            // SAFETY: `cb` is recording on this stream's device.
            unsafe { s.record(cb, &s.flush_plan, &args) }
        })?;
        self.submit_cmd()?;
        self.wait_cmd()?;
        self.deferred = None;
        Ok(())
    }
}

/// Device bytes of a stream's persistent buffers (the model whole: its
/// split adds no padding; the replacement counts' few words left out).
fn device_bytes(npix: u64, k: u64) -> u64 {
    ALL_BUFS.iter().map(|b| b.bytes(npix, k, 1)).sum()
}

/// A host-visible buffer of the stream without a mapping.
fn unmapped() -> Error {
    Error::Vulkan {
        call: "vkMapMemory",
        result: vk::Result::ERROR_MEMORY_MAP_FAILED,
    }
}

impl Drop for Stream {
    fn drop(&mut self) {
        self.destroy_resources();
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
