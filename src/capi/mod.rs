//! The C API: `include/riskseg.h` is generated from this module by
//! cbindgen (see cbindgen.toml; `tests/c_api.rs` fails when the committed
//! header is out of date). docs/c-api.md is the guide.
//!
//! Every extern function runs its body inside [`status::guard`]: no panic
//! crosses the boundary, every call returns a `riskseg_status`, and the
//! thread-local last-error message holds the detail.

#![allow(non_camel_case_types)]

pub mod handles;
pub mod status;
pub mod types;

use std::ffi::{c_char, c_void, CStr, CString};
use std::path::Path;
use std::sync::{Mutex, MutexGuard};

use ash::vk::{self, Handle};

pub use status::{riskseg_status, RawStatus};
pub use types::*;

use handles::Kind;
use status::{guard, Fail};

use crate::{BatchItem, Engine, FrameInput, FrameOutput, Params, PixelFormat, Stream};

/// An engine: one Vulkan device (riskseg's own, or the caller's) with its
/// pipelines, shared by the streams created from it. Opaque.
pub struct riskseg_engine {
    engine: Engine,
    name: CString,
}

/// One camera stream: its frame size, parameters and per-pixel background
/// model on the GPU. Opaque.
pub struct riskseg_stream {
    state: Mutex<StreamState>,
}

struct StreamState {
    stream: Stream,
    /// p(obstacle) of the last frame, tight f32, for strided or u8 output.
    scratch: Vec<f32>,
}

// The thread-safety the header promises rests on these.
const _: fn() = || {
    fn send_sync<T: Send + Sync>() {}
    send_sync::<riskseg_engine>();
    send_sync::<riskseg_stream>();
};

impl riskseg_stream {
    fn lock(&self) -> MutexGuard<'_, StreamState> {
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }
}

/// Writes `value` through an out-pointer that must not be NULL.
///
/// # Safety
/// `ptr` is NULL or valid for a write of `T`.
unsafe fn put<T>(ptr: *mut T, value: T, what: &str) -> Result<(), Fail> {
    if ptr.is_null() {
        return Err(Fail::null(what));
    }
    // SAFETY: the caller's contract; unaligned writes tolerate any pointer.
    unsafe { ptr.write_unaligned(value) };
    Ok(())
}

/// The bytes a strided image of `height` rows of `row` bytes spans.
fn extent(stride: usize, row: usize, height: u32, what: &str) -> Result<usize, Fail> {
    if stride < row {
        return Err(Fail::new(
            riskseg_status::InvalidStride,
            format!("{what} stride {stride} is smaller than one row of {row} bytes"),
        ));
    }
    (height as usize - 1)
        .checked_mul(stride)
        .and_then(|n| n.checked_add(row))
        .filter(|&n| n <= isize::MAX as usize)
        .ok_or_else(|| {
            Fail::new(
                riskseg_status::InvalidStride,
                format!("{what} stride {stride} times {height} rows overflows the address space"),
            )
        })
}

/// Borrows the caller's input frame after checking its layout.
///
/// # Safety
/// `pixels` is NULL or readable for the frame's extent.
unsafe fn input<'a>(
    s: &Stream,
    pixels: *const c_void,
    stride: usize,
    format: RawPixelFormat,
) -> Result<(&'a [u8], PixelFormat), Fail> {
    let format = pixel_format(format)?;
    if pixels.is_null() {
        return Err(Fail::null("pixels"));
    }
    let row = s.width() as usize * format.bytes_per_pixel();
    let len = extent(stride, row, s.height(), "input")?;
    // SAFETY: the caller's contract.
    Ok((
        unsafe { std::slice::from_raw_parts(pixels as *const u8, len) },
        format,
    ))
}

/// Where and how a frame's p(obstacle) goes.
struct Output {
    ptr: *mut u8,
    stride: usize,
    ty: riskseg_output_type,
}

impl Output {
    fn new(s: &Stream, out: *mut c_void, stride: usize, ty: RawOutputType) -> Result<Output, Fail> {
        let ty = output_type(ty)?;
        if out.is_null() {
            return Err(Fail::null("out"));
        }
        extent(
            stride,
            s.width() as usize * ty.bytes(),
            s.height(),
            "output",
        )?;
        Ok(Output {
            ptr: out as *mut u8,
            stride,
            ty,
        })
    }

    /// A tight, aligned f32 output that the stream can write directly.
    ///
    /// # Safety
    /// The output is writable for its extent.
    unsafe fn direct<'a>(&self, s: &Stream) -> Option<&'a mut [f32]> {
        let n = s.width() as usize * s.height() as usize;
        let tight = self.stride == 4 * s.width() as usize;
        let aligned = (self.ptr as usize) % align_of::<f32>() == 0;
        (self.ty == riskseg_output_type::F32 && tight && aligned)
            // SAFETY: the caller's contract; aligned and `n` floats long.
            .then(|| unsafe { std::slice::from_raw_parts_mut(self.ptr as *mut f32, n) })
    }

    /// Writes `p` (tight, row-major) in the output's type and layout.
    ///
    /// # Safety
    /// The output is writable for its extent.
    unsafe fn write(&self, p: &[f32], width: usize) {
        for (y, row) in p.chunks_exact(width).enumerate() {
            // SAFETY: inside the extent checked in `new`.
            let dst = unsafe { self.ptr.add(y * self.stride) };
            match self.ty {
                riskseg_output_type::F32 => {
                    // SAFETY: `width` floats fit in the row; a byte copy,
                    // so any alignment is fine.
                    unsafe {
                        std::ptr::copy_nonoverlapping(row.as_ptr() as *const u8, dst, 4 * width)
                    }
                }
                riskseg_output_type::U8 => {
                    for (x, &v) in row.iter().enumerate() {
                        // NaN maps to 0; the cast saturates.
                        let b = (v.clamp(0.0, 1.0) * 255.0).round() as u8;
                        // SAFETY: `x < width` bytes fit in the row.
                        unsafe { dst.add(x).write(b) };
                    }
                }
            }
        }
    }
}

/// Waits for the oldest frame in flight and delivers it.
///
/// # Safety
/// The output is writable for its extent.
unsafe fn finish(st: &mut StreamState, out: &Output) -> Result<FrameOutput, Fail> {
    // SAFETY: forwarded.
    Ok(match unsafe { out.direct(&st.stream) } {
        Some(dst) => st.stream.wait_output(dst)?,
        None => {
            let o = st.stream.wait_output(&mut st.scratch)?;
            // SAFETY: forwarded.
            unsafe { out.write(&st.scratch, st.stream.width() as usize) };
            o
        }
    })
}

/// Writes `t` through `timings` unless it is NULL.
///
/// # Safety
/// `timings` is NULL or writable.
unsafe fn put_timings(timings: *mut riskseg_timings, t: Option<crate::Timings>) {
    if !timings.is_null() {
        // SAFETY: the caller's contract.
        unsafe { timings.write_unaligned(riskseg_timings::from_timings(t)) };
    }
}

/// Checks a caller's `riskseg_frame_info` (NULL allowed) before anything
/// is waited for.
///
/// # Safety
/// `info` is NULL or points to a `riskseg_frame_info` whose first two
/// fields are set.
unsafe fn check_info(info: *mut riskseg_frame_info, what: &str) -> Result<(), Fail> {
    if info.is_null() {
        return Ok(());
    }
    // SAFETY: the caller's contract.
    unsafe {
        check_version(
            info as *const riskseg_frame_info,
            what,
            RISKSEG_FRAME_INFO_VERSION,
            "set struct_size to sizeof(riskseg_frame_info) and version to \
             RISKSEG_FRAME_INFO_VERSION",
        )
    }?;
    Ok(())
}

/// Borrows a caller's `riskseg_frame` as a [`FrameInput`] for stream `s`.
///
/// # Safety
/// `frame` is NULL or a filled `riskseg_frame` whose buffers are readable
/// for their extents and outlive `'a`.
unsafe fn frame_input<'a>(
    s: &Stream,
    frame: *const riskseg_frame,
    what: &str,
) -> Result<FrameInput<'a>, Fail> {
    // SAFETY: the caller's contract.
    let f = unsafe {
        check_version(
            frame,
            what,
            RISKSEG_FRAME_VERSION,
            "fill it with riskseg_frame_default",
        )
    }?;
    // SAFETY: the caller's contract.
    let (data, format) = unsafe { input(s, f.data, f.stride_bytes, f.format) }?;
    let known = if f.known_mask.is_null() {
        None
    } else {
        let n = s.width() as usize * s.height() as usize;
        // SAFETY: the caller's contract: `width * height` bytes.
        Some(unsafe { std::slice::from_raw_parts(f.known_mask, n) })
    };
    Ok(FrameInput {
        data,
        stride: f.stride_bytes,
        format,
        known,
        timestamp_ns: f.timestamp_ns,
    })
}

/// The path a C string names (bytes as they are on Unix).
///
/// # Safety
/// `path` is NULL or a NUL-terminated string.
unsafe fn c_path<'a>(path: *const c_char) -> Result<&'a Path, Fail> {
    if path.is_null() {
        return Err(Fail::null("path"));
    }
    // SAFETY: the caller's contract.
    let bytes = unsafe { CStr::from_ptr(path) }.to_bytes();
    if bytes.is_empty() {
        return Err(Fail::new(
            riskseg_status::InvalidArgument,
            "`path` is empty",
        ));
    }
    #[cfg(unix)]
    {
        use std::os::unix::ffi::OsStrExt;
        Ok(Path::new(std::ffi::OsStr::from_bytes(bytes)))
    }
    #[cfg(not(unix))]
    {
        std::str::from_utf8(bytes)
            .map(Path::new)
            .map_err(|_| Fail::new(riskseg_status::InvalidArgument, "`path` is not valid UTF-8"))
    }
}

/// The library version, e.g. "0.1.0". Static; never NULL.
///
/// Thread-safe.
#[no_mangle]
pub extern "C" fn riskseg_version() -> *const c_char {
    concat!(env!("CARGO_PKG_VERSION"), "\0").as_ptr() as *const c_char
}

/// A static description of a status ("unknown status" for a value that is
/// not a `riskseg_status`). Never NULL; does not change the last error.
///
/// Thread-safe.
#[no_mangle]
pub extern "C" fn riskseg_status_str(status: RawStatus) -> *const c_char {
    match riskseg_status::from_raw(status) {
        Some(s) => s.description().as_ptr(),
        None => c"unknown status".as_ptr(),
    }
}

/// The detail of the last failed call on this thread ("" after a call that
/// succeeded). Never NULL. The string stays valid until the next riskseg
/// call on this thread other than `riskseg_last_error`,
/// `riskseg_status_str` and `riskseg_version`; copy it to keep it.
///
/// Thread-safe (each thread has its own message).
#[no_mangle]
pub extern "C" fn riskseg_last_error() -> *const c_char {
    status::last_error_ptr()
}

/// Fills `params` with the defaults, `struct_size` and `version`.
///
/// Thread-safe.
///
/// # Safety
/// `params` is NULL or points to a writable `riskseg_params`.
#[no_mangle]
pub unsafe extern "C" fn riskseg_params_default(params: *mut riskseg_params) -> riskseg_status {
    guard(|| {
        let p = riskseg_params::from_params(&Params::default());
        // SAFETY: the caller's contract.
        unsafe { put(params, p, "params") }
    })
}

/// Fills `config` with the defaults (automatic device choice, no
/// validation), `struct_size` and `version`.
///
/// Thread-safe.
///
/// # Safety
/// `config` is NULL or points to a writable `riskseg_engine_config`.
#[no_mangle]
pub unsafe extern "C" fn riskseg_engine_config_default(
    config: *mut riskseg_engine_config,
) -> riskseg_status {
    guard(|| {
        // SAFETY: the caller's contract.
        unsafe { put(config, riskseg_engine_config::default_config(), "config") }
    })
}

fn new_engine(engine: Engine) -> *mut riskseg_engine {
    let name = CString::new(engine.device_info().name.replace('\0', " ")).unwrap_or_default();
    handles::register(Kind::Engine, riskseg_engine { engine, name })
}

/// Creates an engine on a device riskseg creates and owns. `config` may be
/// NULL for the defaults. On success `*engine` is the new engine, on
/// failure NULL.
///
/// Thread-safe.
///
/// # Safety
/// `config` is NULL or a filled `riskseg_engine_config` (its `device_name`
/// NULL or a NUL-terminated string); `engine` is NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn riskseg_engine_create(
    config: *const riskseg_engine_config,
    engine: *mut *mut riskseg_engine,
) -> riskseg_status {
    guard(|| {
        // SAFETY: the caller's contract.
        unsafe { put(engine, std::ptr::null_mut(), "engine")? };
        let config = if config.is_null() {
            riskseg_engine_config::default_config()
        } else {
            // SAFETY: the caller's contract.
            *unsafe {
                check_version(
                    config,
                    "config",
                    RISKSEG_ENGINE_CONFIG_VERSION,
                    "fill it with riskseg_engine_config_default",
                )
            }?
        };
        // SAFETY: the caller's contract on device_name.
        let config = unsafe { config.to_config() }?;
        let handle = new_engine(Engine::new(&config)?);
        // SAFETY: checked writable above.
        unsafe { engine.write_unaligned(handle) };
        Ok(())
    })
}

/// Creates an engine on the caller's Vulkan device. riskseg owns none of
/// the objects in `device`: they must outlive the engine and every stream
/// created from it, and riskseg never destroys them.
///
/// Requirements on the caller's device: Vulkan 1.2 or newer;
/// `storageBuffer8BitAccess` enabled (VkPhysicalDeviceVulkan12Features);
/// `synchronization2` enabled (VkPhysicalDeviceVulkan13Features, or
/// VK_KHR_synchronization2 and its feature struct); `queue_family`
/// supports compute. riskseg submits to `queue` only in
/// `riskseg_stream_create`, `riskseg_stream_process`,
/// `riskseg_stream_submit`, `riskseg_stream_submit2`,
/// `riskseg_engine_process_batch`, `riskseg_stream_save_model` and
/// `riskseg_stream_load_model`: the caller must not use the queue from
/// another thread during those calls (Vulkan's external synchronization
/// of queues). `riskseg_stream_record` never submits.
///
/// Thread-safe.
///
/// # Safety
/// `device` is NULL or a filled `riskseg_external_device` whose handles are
/// valid and belong together; `engine` is NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn riskseg_engine_create_external(
    device: *const riskseg_external_device,
    engine: *mut *mut riskseg_engine,
) -> riskseg_status {
    guard(|| {
        // SAFETY: the caller's contract.
        unsafe { put(engine, std::ptr::null_mut(), "engine")? };
        // SAFETY: the caller's contract.
        let ext = unsafe {
            check_version(
                device,
                "device",
                RISKSEG_EXTERNAL_DEVICE_VERSION,
                "set struct_size to sizeof(riskseg_external_device) and version to \
                 RISKSEG_EXTERNAL_DEVICE_VERSION",
            )
        }?
        .to_external()?;
        // SAFETY: the caller's contract on the handles.
        let handle = new_engine(unsafe { Engine::from_external(&ext) }?);
        // SAFETY: checked writable above.
        unsafe { engine.write_unaligned(handle) };
        Ok(())
    })
}

/// Destroys an engine. NULL is a no-op. Streams created from it stay
/// valid: each keeps what it needs of the engine alive, and an owned
/// device is released with the last of them.
///
/// No other call may use this engine during or after this call.
///
/// # Safety
/// `engine` is NULL or a handle from `riskseg_engine_create*` (a destroyed
/// one is detected as long as its address was not reused).
#[no_mangle]
pub unsafe extern "C" fn riskseg_engine_destroy(engine: *mut riskseg_engine) -> riskseg_status {
    guard(|| {
        // SAFETY: the caller's contract.
        drop(unsafe { handles::take(engine, Kind::Engine) }?);
        Ok(())
    })
}

/// Stores the engine's device name in `*name`; the string lives as long as
/// the engine.
///
/// Thread-safe: an engine may be used from several threads at once.
///
/// # Safety
/// `engine` is a live engine; `name` is NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn riskseg_engine_device_name(
    engine: *const riskseg_engine,
    name: *mut *const c_char,
) -> riskseg_status {
    guard(|| {
        // SAFETY: the caller's contract.
        let e = unsafe { handles::get(engine, Kind::Engine, "engine") }?;
        // SAFETY: the caller's contract.
        unsafe { put(name, e.name.as_ptr(), "name") }
    })
}

/// Takes the validation-layer errors recorded so far (engines created with
/// `validation`) and stores how many in `*count`. When there are some, the
/// thread's `riskseg_last_error()` holds them, one per line: the one call
/// that leaves a message on success.
///
/// Thread-safe.
///
/// # Safety
/// `engine` is a live engine; `count` is NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn riskseg_engine_take_validation_errors(
    engine: *const riskseg_engine,
    count: *mut usize,
) -> riskseg_status {
    let mut messages = String::new();
    let status = guard(|| {
        // SAFETY: the caller's contract.
        let e = unsafe { handles::get(engine, Kind::Engine, "engine") }?;
        if count.is_null() {
            return Err(Fail::null("count"));
        }
        let errors = e.engine.take_validation_errors();
        messages = errors.join("\n");
        // SAFETY: checked above.
        unsafe { put(count, errors.len(), "count") }
    });
    if status == riskseg_status::Ok && !messages.is_empty() {
        status::set_last_error(&messages);
    }
    status
}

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
            unsafe {
                check_version(
                    params,
                    "params",
                    RISKSEG_PARAMS_VERSION,
                    "fill it with riskseg_params_default",
                )
            }?
            .to_params()?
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
/// one is detected as long as its address was not reused).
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
    stream: *const riskseg_stream,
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
        let h = unsafe { handles::get(stream, Kind::Stream, "stream") }?;
        let mut st = h.lock();
        // SAFETY: the caller's contract.
        let (data, format) = unsafe { input(&st.stream, pixels, stride_bytes, format) }?;
        let output = Output::new(&st.stream, out, out_stride, out_type)?;
        st.stream.submit(data, stride_bytes, format)?;
        // SAFETY: the caller's contract.
        let o = unsafe { finish(&mut st, &output) }?;
        // SAFETY: the caller's contract.
        unsafe { put_timings(timings, o.timings) };
        Ok(())
    })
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
    stream: *const riskseg_stream,
    pixels: *const c_void,
    stride_bytes: usize,
    format: RawPixelFormat,
) -> riskseg_status {
    guard(|| {
        // SAFETY: the caller's contract.
        let h = unsafe { handles::get(stream, Kind::Stream, "stream") }?;
        let mut st = h.lock();
        // SAFETY: the caller's contract.
        let (data, format) = unsafe { input(&st.stream, pixels, stride_bytes, format) }?;
        st.stream.submit(data, stride_bytes, format)?;
        Ok(())
    })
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
    stream: *const riskseg_stream,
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
    stream: *const riskseg_stream,
    out: *mut c_void,
    out_stride: usize,
    out_type: RawOutputType,
    timings: *mut riskseg_timings,
) -> riskseg_status {
    guard(|| {
        // SAFETY: the caller's contract.
        let h = unsafe { handles::get(stream, Kind::Stream, "stream") }?;
        let mut st = h.lock();
        let output = Output::new(&st.stream, out, out_stride, out_type)?;
        // SAFETY: the caller's contract.
        let o = unsafe { finish(&mut st, &output) }?;
        // SAFETY: the caller's contract.
        unsafe { put_timings(timings, o.timings) };
        Ok(())
    })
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
    stream: *const riskseg_stream,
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

/// Fills `frame` with the defaults (no data, RGB8, no mask, timestamp 0),
/// `struct_size` and `version`.
///
/// Thread-safe.
///
/// # Safety
/// `frame` is NULL or points to a writable `riskseg_frame`.
#[no_mangle]
pub unsafe extern "C" fn riskseg_frame_default(frame: *mut riskseg_frame) -> riskseg_status {
    guard(|| {
        // SAFETY: the caller's contract.
        unsafe { put(frame, riskseg_frame::default_frame(), "frame") }
    })
}

/// `riskseg_stream_submit` with every option of `riskseg_frame`: a
/// known-pixel mask (copied before this returns, like the pixels) and a
/// capture timestamp. Collect the frame with `riskseg_stream_wait2` (or
/// `riskseg_stream_wait`). `RISKSEG_STATUS_STRUCT_VERSION` for a frame
/// not filled from this header.
///
/// Thread-safety as `riskseg_stream_process`.
///
/// # Safety
/// `stream` is a live stream; `frame` is NULL or a filled `riskseg_frame`
/// whose `data` is readable as `riskseg_stream_process`'s `pixels` and
/// whose `known_mask` is NULL or readable for `width * height` bytes.
#[no_mangle]
pub unsafe extern "C" fn riskseg_stream_submit2(
    stream: *const riskseg_stream,
    frame: *const riskseg_frame,
) -> riskseg_status {
    guard(|| {
        // SAFETY: the caller's contract.
        let h = unsafe { handles::get(stream, Kind::Stream, "stream") }?;
        let mut st = h.lock();
        // SAFETY: the caller's contract.
        let input = unsafe { frame_input(&st.stream, frame, "frame") }?;
        st.stream.submit_input(&input)?;
        Ok(())
    })
}

/// `riskseg_stream_wait` reporting the frame's sequence number, capture
/// timestamp and timings in `*info` (may be NULL; else its `struct_size`
/// and `version` must be set). Known pixels are `RISKSEG_KNOWN` in `float`
/// output and 0 in `uint8_t` output. A call refused for its arguments
/// leaves the frame in flight.
///
/// Thread-safety as `riskseg_stream_process`.
///
/// # Safety
/// As `riskseg_stream_wait` for `stream` and `out`; `info` is NULL or a
/// writable `riskseg_frame_info` with its first two fields set.
#[no_mangle]
pub unsafe extern "C" fn riskseg_stream_wait2(
    stream: *const riskseg_stream,
    out: *mut c_void,
    out_stride: usize,
    out_type: RawOutputType,
    info: *mut riskseg_frame_info,
) -> riskseg_status {
    guard(|| {
        // SAFETY: the caller's contract.
        let h = unsafe { handles::get(stream, Kind::Stream, "stream") }?;
        // SAFETY: the caller's contract.
        unsafe { check_info(info, "info") }?;
        let mut st = h.lock();
        let output = Output::new(&st.stream, out, out_stride, out_type)?;
        // SAFETY: the caller's contract.
        let o = unsafe { finish(&mut st, &output) }?;
        if !info.is_null() {
            // SAFETY: checked above.
            unsafe { info.write_unaligned(riskseg_frame_info::from_output(&o)) };
        }
        Ok(())
    })
}

/// Processes one frame on each of `count` streams of this engine in one
/// queue submission and waits: `frames[i]` goes to `streams[i]`, its
/// p(obstacle) to `outs[i]` (tight row-major `float`, `width * height` of
/// that stream, aligned to `float`), its info to `infos[i]` (`infos` may
/// be NULL; else every `struct_size` and `version` must be set). The
/// results are bit-identical to processing each stream alone. Streams may
/// have different sizes; a stream given twice, or one of another engine,
/// is `RISKSEG_STATUS_INVALID_ARGUMENT`. On an argument error nothing is
/// submitted and every stream keeps its state. `count` 0 does nothing.
///
/// Thread-safe for the engine; each stream as in `riskseg_stream_process`
/// (the streams are locked in a fixed order, so concurrent batches over
/// shared streams do not deadlock). The engine's queue is used as in
/// `riskseg_stream_process`.
///
/// # Safety
/// `engine` is a live engine; `streams`, `frames` and `outs` are NULL or
/// arrays of `count` entries of live streams, filled `riskseg_frame`s (as
/// in `riskseg_stream_submit2`) and writable outputs; `infos` is NULL or
/// an array of `count` `riskseg_frame_info` with their first two fields
/// set.
#[no_mangle]
pub unsafe extern "C" fn riskseg_engine_process_batch(
    engine: *const riskseg_engine,
    count: usize,
    streams: *const *mut riskseg_stream,
    frames: *const *const riskseg_frame,
    outs: *const *mut f32,
    infos: *mut riskseg_frame_info,
) -> riskseg_status {
    guard(|| {
        // SAFETY: the caller's contract.
        let e = unsafe { handles::get(engine, Kind::Engine, "engine") }?;
        if count == 0 {
            return Ok(());
        }
        for (p, what) in [
            (streams as *const c_void, "streams"),
            (frames as *const c_void, "frames"),
            (outs as *const c_void, "outs"),
        ] {
            if p.is_null() {
                return Err(Fail::null(what));
            }
        }
        // SAFETY: the caller's contract: `count` entries each.
        let (streams, frames, outs) = unsafe {
            (
                std::slice::from_raw_parts(streams, count),
                std::slice::from_raw_parts(frames, count),
                std::slice::from_raw_parts(outs, count),
            )
        };
        let mut handles = Vec::with_capacity(count);
        for (i, &s) in streams.iter().enumerate() {
            // SAFETY: the caller's contract.
            handles.push(unsafe { handles::get(s, Kind::Stream, &format!("streams[{i}]")) }?);
        }
        let mut order: Vec<usize> = (0..count).collect();
        order.sort_by_key(|&i| streams[i] as usize);
        if let Some(w) = order.windows(2).find(|w| streams[w[0]] == streams[w[1]]) {
            return Err(Fail::new(
                riskseg_status::InvalidArgument,
                format!(
                    "streams[{}] and streams[{}] are the same stream; a batch takes one \
                     frame per stream",
                    w[0].min(w[1]),
                    w[0].max(w[1])
                ),
            ));
        }
        if !infos.is_null() {
            for i in 0..count {
                // SAFETY: the caller's contract: `count` entries.
                unsafe { check_info(infos.add(i), &format!("infos[{i}]")) }?;
            }
        }
        // Lock in address order; then put the guards back in call order.
        let mut slots: Vec<Option<MutexGuard<'_, StreamState>>> =
            (0..count).map(|_| None).collect();
        for &i in &order {
            slots[i] = Some(handles[i].lock());
        }
        let mut guards: Vec<MutexGuard<'_, StreamState>> = slots.into_iter().flatten().collect();
        let mut items = Vec::with_capacity(count);
        for (i, g) in guards.iter_mut().enumerate() {
            let st: &mut StreamState = g;
            // SAFETY: the caller's contract.
            let input = unsafe { frame_input(&st.stream, frames[i], &format!("frames[{i}]")) }?;
            let out = outs[i];
            if out.is_null() {
                return Err(Fail::null(&format!("outs[{i}]")));
            }
            if (out as usize) % align_of::<f32>() != 0 {
                return Err(Fail::new(
                    riskseg_status::InvalidArgument,
                    format!("outs[{i}] is not aligned to {} bytes", align_of::<f32>()),
                ));
            }
            let n = st.stream.width() as usize * st.stream.height() as usize;
            // SAFETY: the caller's contract: `n` writable floats, aligned.
            let out = unsafe { std::slice::from_raw_parts_mut(out, n) };
            items.push(BatchItem {
                stream: &mut st.stream,
                input,
                out,
            });
        }
        let results = e.engine.process_batch(&mut items)?;
        if !infos.is_null() {
            for (i, o) in results.iter().enumerate().take(count) {
                // SAFETY: checked above; `count` entries.
                unsafe {
                    infos
                        .add(i)
                        .write_unaligned(riskseg_frame_info::from_output(o))
                };
            }
        }
        Ok(())
    })
}

/// Saves the stream's whole state (prototypes, weights, frame counter,
/// parameters) to the file `path`, atomically: the file is either the
/// old one or the complete new one. `RISKSEG_STATUS_BUSY` while a frame is
/// in flight; `RISKSEG_STATUS_IO` when the file cannot be written.
///
/// Thread-safety as `riskseg_stream_process`.
///
/// # Safety
/// `stream` is a live stream; `path` is NULL or a NUL-terminated string.
#[no_mangle]
pub unsafe extern "C" fn riskseg_stream_save_model(
    stream: *const riskseg_stream,
    path: *const c_char,
) -> riskseg_status {
    guard(|| {
        // SAFETY: the caller's contract.
        let h = unsafe { handles::get(stream, Kind::Stream, "stream") }?;
        // SAFETY: the caller's contract.
        let path = unsafe { c_path(path) }?;
        h.lock().stream.save_model(path)?;
        Ok(())
    })
}

/// Replaces the stream's model and frame counter with those saved in the
/// file `path` by `riskseg_stream_save_model`, so the stream continues
/// exactly as the saved one would have. The file is read and checked
/// completely first: on every file error the stream is unchanged.
/// `RISKSEG_STATUS_IO` when the file cannot be read;
/// `RISKSEG_STATUS_BAD_MODEL_FILE` when it is not a valid model file;
/// `RISKSEG_STATUS_MODEL_MISMATCH` when it is for another frame size, k
/// or other parameters; `RISKSEG_STATUS_BUSY` while a frame is in flight.
///
/// Thread-safety as `riskseg_stream_process`.
///
/// # Safety
/// `stream` is a live stream; `path` is NULL or a NUL-terminated string.
#[no_mangle]
pub unsafe extern "C" fn riskseg_stream_load_model(
    stream: *const riskseg_stream,
    path: *const c_char,
) -> riskseg_status {
    guard(|| {
        // SAFETY: the caller's contract.
        let h = unsafe { handles::get(stream, Kind::Stream, "stream") }?;
        // SAFETY: the caller's contract.
        let path = unsafe { c_path(path) }?;
        h.lock().stream.load_model(path)?;
        Ok(())
    })
}
