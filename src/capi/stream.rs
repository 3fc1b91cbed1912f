//! Streams: creation and destruction, one frame at a time (process, or
//! submit then poll and wait), frames recorded into the caller's command
//! buffer, and per-stream settings.

use std::ffi::c_void;
use std::sync::Mutex;

use ash::vk::{self, Handle};

use super::buffers::{finish, input, put_timings, Names, Output};
use super::handles::{self, Kind};
use super::status::{guard, riskseg_status, Fail};
use super::types::*;
use super::versioned;
use super::{put, riskseg_engine, riskseg_stream, StreamState};
use crate::Params;

/// Creates a stream of `width` x `height` frames with `params` (NULL for
/// the defaults), validating every parameter and the size. On success
/// `*stream` is the new stream, on failure NULL.
///
/// Thread-safe: streams may be created from one engine on several threads
/// at once.
///
/// # Safety
/// `engine` is a live engine; `params` is NULL or a filled
/// `riskseg_params`; `stream` is NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn riskseg_stream_create(
    engine: *const riskseg_engine,
    width: u32,
    height: u32,
    params: *const riskseg_params,
    stream: *mut *mut riskseg_stream,
) -> riskseg_status {
    guard(|| {
        // SAFETY: the caller's contract.
        unsafe { put(stream, std::ptr::null_mut(), "stream")? };
        // SAFETY: the caller's contract.
        let e = unsafe { handles::get(engine, Kind::Engine, "engine") }?;
        let params = if params.is_null() {
            Params::default()
        } else {
            // SAFETY: the caller's contract.
            unsafe { versioned::read(params, "params") }?.to_params()?
        };
        let s = e.engine.create_stream(width, height, &params)?;
        // A failed host allocation must come back as a status, not abort.
        let n = width as usize * height as usize;
        let mut scratch = Vec::new();
        scratch.try_reserve_exact(n).map_err(|_| {
            Fail::new(
                riskseg_status::OutOfMemory,
                format!("no host memory for {n} output floats"),
            )
        })?;
        scratch.resize(n, 0.0);
        let handle = handles::register(
            Kind::Stream,
            riskseg_stream {
                state: Mutex::new(StreamState { stream: s, scratch }),
            },
        );
        // SAFETY: checked writable above.
        unsafe { stream.write_unaligned(handle) };
        Ok(())
    })
}

/// Destroys a stream, first waiting for its frames in flight. NULL is a
/// no-op. Work recorded with `riskseg_stream_record` must have completed.
///
/// No other call may use this stream during or after this call.
///
/// # Safety
/// `stream` is NULL or a handle from `riskseg_stream_create` (a destroyed
/// one, or any other value, is refused with `RISKSEG_STATUS_INVALID_HANDLE`).
#[no_mangle]
pub unsafe extern "C" fn riskseg_stream_destroy(stream: *mut riskseg_stream) -> riskseg_status {
    guard(|| {
        // SAFETY: the caller's contract.
        drop(unsafe { handles::take(stream, Kind::Stream) }?);
        Ok(())
    })
}

/// Processes one frame and waits for it: `height` rows of `stride_bytes`
/// bytes at `pixels` in `format`; writes p(obstacle) of every pixel into
/// `height` rows of `out_stride` bytes at `out`, as `out_type`. `timings`
/// (may be NULL) receives the per-stage GPU times. The same as
/// `riskseg_stream_submit` then `riskseg_stream_wait`. Neither buffer
/// needs any alignment.
///
/// A stream is used by one thread at a time: calls on one stream from
/// several threads are serialized (each waits for the other); calls on
/// different streams run concurrently.
///
/// # Safety
/// `stream` is a live stream; `pixels` is NULL or readable for
/// `(height - 1) * stride_bytes + width * bytes_per_pixel` bytes; `out` is
/// NULL or writable for `(height - 1) * out_stride + width * sizeof(type)`
/// bytes; `timings` is NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn riskseg_stream_process(
    stream: *mut riskseg_stream,
    pixels: *const c_void,
    stride_bytes: usize,
    format: RawPixelFormat,
    out: *mut c_void,
    out_stride: usize,
    out_type: RawOutputType,
    timings: *mut riskseg_timings,
) -> riskseg_status {
    guard(|| {
        // SAFETY: the caller's contract.
        unsafe {
            process(
                stream,
                (pixels, None, stride_bytes, format),
                (out, None, out_stride, out_type),
                timings,
            )
        }
    })
}

/// `riskseg_stream_process` with the size of each buffer: `pixels_bytes`
/// bytes at `pixels`, `out_bytes` at `out`. A buffer shorter than the
/// frame's extent (`(height - 1) * stride + width * bytes per pixel`, for
/// each) is refused with `RISKSEG_STATUS_INVALID_ARGUMENT` (the message
/// names the argument) before anything is read or written. A new function
/// rather than new arguments, so that programs built against
/// `riskseg_stream_process` keep working.
///
/// Thread-safety as `riskseg_stream_process`.
///
/// # Safety
/// `stream` is a live stream; `pixels` is NULL or readable for
/// `pixels_bytes` bytes; `out` is NULL or writable for `out_bytes` bytes;
/// `timings` is NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn riskseg_stream_process_n(
    stream: *mut riskseg_stream,
    pixels: *const c_void,
    pixels_bytes: usize,
    stride_bytes: usize,
    format: RawPixelFormat,
    out: *mut c_void,
    out_bytes: usize,
    out_stride: usize,
    out_type: RawOutputType,
    timings: *mut riskseg_timings,
) -> riskseg_status {
    guard(|| {
        // SAFETY: the caller's contract.
        unsafe {
            process(
                stream,
                (pixels, Some(pixels_bytes), stride_bytes, format),
                (out, Some(out_bytes), out_stride, out_type),
                timings,
            )
        }
    })
}

/// A caller's input image: pointer, byte count (if given), stride, format.
type In = (*const c_void, Option<usize>, usize, RawPixelFormat);
/// A caller's output image: pointer, byte count (if given), stride, type.
type Out = (*mut c_void, Option<usize>, usize, RawOutputType);

/// `riskseg_stream_process` and `_process_n`.
///
/// # Safety
/// As `riskseg_stream_process_n`, with the byte counts where given.
unsafe fn process(
    stream: *mut riskseg_stream,
    (pixels, pixels_bytes, stride_bytes, format): In,
    (out, out_bytes, out_stride, out_type): Out,
    timings: *mut riskseg_timings,
) -> Result<(), Fail> {
    // SAFETY: the caller's contract.
    let h = unsafe { handles::get(stream, Kind::Stream, "stream") }?;
    let mut st = h.lock();
    // SAFETY: the caller's contract.
    let (data, format) = unsafe {
        input(
            &st.stream,
            pixels,
            stride_bytes,
            format,
            pixels_bytes,
            &Names::pixels(),
        )
    }?;
    let output = Output::new(&st.stream, out, out_stride, out_type, out_bytes)?;
    st.stream.submit(data, stride_bytes, format)?;
    // SAFETY: the caller's contract.
    let o = unsafe { finish(&mut st, &output) }?;
    // SAFETY: the caller's contract.
    unsafe { put_timings(timings, o.timings) };
    Ok(())
}

/// Starts one frame without waiting for it (the layout is as in
/// `riskseg_stream_process`). The frame is copied before this returns, so
/// `pixels` may be reused at once. Two frames may be in flight per stream
/// (a third submit gives `RISKSEG_STATUS_BUSY`), so that the next frame is
/// converted and queued while the device runs this one; collect them, in
/// order, with `riskseg_stream_wait`. `riskseg_stream_process`,
/// `riskseg_stream_record` and model loads and saves are `BUSY` while any
/// frame is in flight.
///
/// Thread-safety as `riskseg_stream_process`.
///
/// # Safety
/// As `riskseg_stream_process` for `stream` and `pixels`.
#[no_mangle]
pub unsafe extern "C" fn riskseg_stream_submit(
    stream: *mut riskseg_stream,
    pixels: *const c_void,
    stride_bytes: usize,
    format: RawPixelFormat,
) -> riskseg_status {
    guard(|| {
        // SAFETY: the caller's contract.
        unsafe { submit(stream, (pixels, None, stride_bytes, format)) }
    })
}

/// `riskseg_stream_submit` with the size of the buffer: `pixels_bytes`
/// bytes at `pixels`. A buffer shorter than the frame's extent is refused
/// with `RISKSEG_STATUS_INVALID_ARGUMENT` before anything is read.
///
/// Thread-safety as `riskseg_stream_process`.
///
/// # Safety
/// `stream` is a live stream; `pixels` is NULL or readable for
/// `pixels_bytes` bytes.
#[no_mangle]
pub unsafe extern "C" fn riskseg_stream_submit_n(
    stream: *mut riskseg_stream,
    pixels: *const c_void,
    pixels_bytes: usize,
    stride_bytes: usize,
    format: RawPixelFormat,
) -> riskseg_status {
    guard(|| {
        // SAFETY: the caller's contract.
        unsafe { submit(stream, (pixels, Some(pixels_bytes), stride_bytes, format)) }
    })
}

/// `riskseg_stream_submit` and `_submit_n`.
///
/// # Safety
/// As `riskseg_stream_submit_n`, with the byte count where given.
unsafe fn submit(
    stream: *mut riskseg_stream,
    (pixels, pixels_bytes, stride_bytes, format): In,
) -> Result<(), Fail> {
    // SAFETY: the caller's contract.
    let h = unsafe { handles::get(stream, Kind::Stream, "stream") }?;
    let mut st = h.lock();
    // SAFETY: the caller's contract.
    let (data, format) = unsafe {
        input(
            &st.stream,
            pixels,
            stride_bytes,
            format,
            pixels_bytes,
            &Names::pixels(),
        )
    }?;
    st.stream.submit(data, stride_bytes, format)?;
    Ok(())
}

/// Sets `*done` to true when the oldest frame in flight has finished (or
/// none is in flight), false while it runs. Never blocks.
///
/// Thread-safety as `riskseg_stream_process`.
///
/// # Safety
/// `stream` is a live stream; `done` is NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn riskseg_stream_poll(
    stream: *mut riskseg_stream,
    done: *mut bool,
) -> riskseg_status {
    guard(|| {
        // SAFETY: the caller's contract.
        let h = unsafe { handles::get(stream, Kind::Stream, "stream") }?;
        if done.is_null() {
            return Err(Fail::null("done"));
        }
        let finished = h.lock().stream.poll()?;
        // SAFETY: checked above.
        unsafe { put(done, finished, "done") }
    })
}

/// Waits for the oldest frame started by `riskseg_stream_submit` and writes
/// its p(obstacle) and timings as `riskseg_stream_process` does;
/// `RISKSEG_STATUS_NOTHING_IN_FLIGHT` when no frame is in flight. A call
/// refused for its arguments leaves the frame in flight.
///
/// Thread-safety as `riskseg_stream_process`.
///
/// # Safety
/// As `riskseg_stream_process` for `stream`, `out` and `timings`.
#[no_mangle]
pub unsafe extern "C" fn riskseg_stream_wait(
    stream: *mut riskseg_stream,
    out: *mut c_void,
    out_stride: usize,
    out_type: RawOutputType,
    timings: *mut riskseg_timings,
) -> riskseg_status {
    guard(|| {
        // SAFETY: the caller's contract.
        unsafe { wait(stream, (out, None, out_stride, out_type), timings) }
    })
}

/// `riskseg_stream_wait` with the size of the buffer: `out_bytes` bytes at
/// `out`. A buffer shorter than the frame's extent is refused with
/// `RISKSEG_STATUS_INVALID_ARGUMENT` before anything is written, and the
/// frame stays in flight.
///
/// Thread-safety as `riskseg_stream_process`.
///
/// # Safety
/// `stream` is a live stream; `out` is NULL or writable for `out_bytes`
/// bytes; `timings` is NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn riskseg_stream_wait_n(
    stream: *mut riskseg_stream,
    out: *mut c_void,
    out_bytes: usize,
    out_stride: usize,
    out_type: RawOutputType,
    timings: *mut riskseg_timings,
) -> riskseg_status {
    guard(|| {
        // SAFETY: the caller's contract.
        unsafe {
            wait(
                stream,
                (out, Some(out_bytes), out_stride, out_type),
                timings,
            )
        }
    })
}

/// `riskseg_stream_wait` and `_wait_n`.
///
/// # Safety
/// As `riskseg_stream_wait_n`, with the byte count where given.
unsafe fn wait(
    stream: *mut riskseg_stream,
    (out, out_bytes, out_stride, out_type): Out,
    timings: *mut riskseg_timings,
) -> Result<(), Fail> {
    // SAFETY: the caller's contract.
    let h = unsafe { handles::get(stream, Kind::Stream, "stream") }?;
    let mut st = h.lock();
    let output = Output::new(&st.stream, out, out_stride, out_type, out_bytes)?;
    // SAFETY: the caller's contract.
    let o = unsafe { finish(&mut st, &output) }?;
    // SAFETY: the caller's contract.
    unsafe { put_timings(timings, o.timings) };
    Ok(())
}

/// Records one frame's work into the caller's command buffer `cmd`
/// (primary, recording, outside a render pass, of the engine's device);
/// nothing is submitted. Reads the frame from `input` at `input_offset`
/// as packed RGBA8 (one 32-bit word per pixel, R in the low byte, A
/// ignored), `width * height * 4` bytes; writes p(obstacle) as `float` to
/// `output` at `output_offset`, `width * height * 4` bytes, tight and
/// row-major. `input` needs VK_BUFFER_USAGE_TRANSFER_SRC_BIT, `output`
/// VK_BUFFER_USAGE_TRANSFER_DST_BIT.
///
/// Barrier contract:
/// - Before: the caller's writes to `input` must be made available to
///   stage VK_PIPELINE_STAGE_2_COPY_BIT, access
///   VK_ACCESS_2_TRANSFER_READ_BIT (e.g. a barrier from the stage and
///   access that wrote it; host writes before vkQueueSubmit are made
///   available by the submission itself), and earlier accesses to
///   `output` must be ordered before stage VK_PIPELINE_STAGE_2_COPY_BIT,
///   access VK_ACCESS_2_TRANSFER_WRITE_BIT.
/// - After: riskseg's last access to `output` is a copy
///   (VK_PIPELINE_STAGE_2_COPY_BIT, VK_ACCESS_2_TRANSFER_WRITE_BIT): place
///   a barrier from it before whatever reads `output` (e.g. to
///   VK_PIPELINE_STAGE_2_HOST_BIT / VK_ACCESS_2_HOST_READ_BIT to read a
///   host-visible buffer after the fence). riskseg's last access to
///   `input` is a copy read (VK_PIPELINE_STAGE_2_COPY_BIT,
///   VK_ACCESS_2_TRANSFER_READ_BIT): order later writes to `input` after
///   it.
/// - Between frames of one stream: riskseg begins every recorded frame
///   with its own barrier against its earlier work on the same queue, so
///   frames of one stream may follow each other in one command buffer or
///   in submissions to the same queue in recording order; otherwise the
///   earlier submission must have completed. On a CPU device, where
///   `riskseg_stream_process` and `_submit` write the frame into the
///   stream's own buffer from the host, a recorded frame must have
///   completed before the stream processes or submits one of its own.
/// - A recorded frame must have completed before the stream's model is
///   saved (`riskseg_stream_save_model` applies the frame's weight update,
///   which learning leaves to the next frame).
///
/// The stream's frame counter advances when this returns OK, so a
/// recorded frame must be submitted. `RISKSEG_STATUS_BUSY` while a frame
/// of `riskseg_stream_submit` is in flight.
///
/// Thread-safety as `riskseg_stream_process`; `cmd` is externally
/// synchronized (Vulkan's rule for command buffers).
///
/// # Safety
/// `stream` is a live stream of an engine on the device that `cmd`,
/// `input` and `output` belong to; the buffers are large enough.
#[no_mangle]
pub unsafe extern "C" fn riskseg_stream_record(
    stream: *mut riskseg_stream,
    cmd: riskseg_vk_command_buffer,
    input: riskseg_vk_buffer,
    input_offset: u64,
    output: riskseg_vk_buffer,
    output_offset: u64,
) -> riskseg_status {
    guard(|| {
        // SAFETY: the caller's contract.
        let h = unsafe { handles::get(stream, Kind::Stream, "stream") }?;
        if cmd.is_null() {
            return Err(Fail::null("cmd"));
        }
        if input == 0 {
            return Err(Fail::null("input"));
        }
        if output == 0 {
            return Err(Fail::null("output"));
        }
        let mut st = h.lock();
        // SAFETY: the caller's contract.
        unsafe {
            st.stream.record_into(
                vk::CommandBuffer::from_raw(cmd as u64),
                vk::Buffer::from_raw(input),
                input_offset,
                vk::Buffer::from_raw(output),
                output_offset,
            )
        }?;
        Ok(())
    })
}

/// Stores in `*index` how many frames the stream has started (processed,
/// submitted or recorded); the first `bootstrap_frames` learn in bootstrap
/// mode.
///
/// Thread-safety as `riskseg_stream_process`.
///
/// # Safety
/// `stream` is a live stream; `index` is NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn riskseg_stream_frame_index(
    stream: *const riskseg_stream,
    index: *mut u64,
) -> riskseg_status {
    guard(|| {
        // SAFETY: the caller's contract.
        let h = unsafe { handles::get(stream, Kind::Stream, "stream") }?;
        let i = h.lock().stream.frame_index();
        // SAFETY: the caller's contract.
        unsafe { put(index, i, "index") }
    })
}

/// Turns the stream's GPU timestamps on (`enabled` true, the default) or
/// off from the next frame. Off, frames fill `riskseg_timings` with
/// zeros and `available` 0, and save the timestamp writes (on lavapipe
/// about 0.3 ms per frame).
///
/// Thread-safety as `riskseg_stream_process`.
///
/// # Safety
/// `stream` is a live stream.
#[no_mangle]
pub unsafe extern "C" fn riskseg_stream_set_timings(
    stream: *mut riskseg_stream,
    enabled: bool,
) -> riskseg_status {
    guard(|| {
        // SAFETY: the caller's contract.
        let h = unsafe { handles::get(stream, Kind::Stream, "stream") }?;
        h.lock().stream.set_timings(enabled);
        Ok(())
    })
}
