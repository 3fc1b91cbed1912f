//! Frames given as `riskseg_frame` (with a known-pixel mask and a capture
//! timestamp) and collected with a `riskseg_frame_info`.

use std::ffi::c_void;

use super::buffers::{finish, frame_input, InfoOut, Output};
use super::handles::{self, Kind};
use super::riskseg_stream;
use super::status::{guard, riskseg_status};
use super::types::*;
use super::versioned;

/// Fills the `struct_size` bytes at `frame` with the defaults (no data,
/// RGB8, no mask, timestamp 0), that `struct_size` and `version`.
/// `struct_size` must be a size `riskseg_frame` has been published with
/// (`RISKSEG_STATUS_STRUCT_VERSION` otherwise): pass `sizeof *frame`, as
/// `riskseg_frame_default` does.
///
/// Thread-safe.
///
/// # Safety
/// `frame` is NULL or writable for `struct_size` bytes.
#[no_mangle]
pub unsafe extern "C" fn riskseg_frame_init(
    frame: *mut riskseg_frame,
    struct_size: usize,
) -> riskseg_status {
    guard(|| {
        // SAFETY: the caller's contract.
        unsafe { versioned::init(frame, struct_size, "frame") }
    })
}

/// The library's `riskseg_frame_default` symbol, for programs built
/// against the first published header: fills the struct as first
/// published. The header declares `riskseg_frame_default` as an inline
/// function that calls `riskseg_frame_init` with the header's own size
/// instead.
///
/// # Safety
/// `frame` is NULL or writable for the struct as first published.
#[no_mangle]
pub unsafe extern "C" fn riskseg_frame_default(frame: *mut riskseg_frame) -> riskseg_status {
    use versioned::Versioned;
    // SAFETY: forwarded.
    unsafe { riskseg_frame_init(frame, riskseg_frame::SIZES[0]) }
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
    stream: *mut riskseg_stream,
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
    stream: *mut riskseg_stream,
    out: *mut c_void,
    out_stride: usize,
    out_type: RawOutputType,
    info: *mut riskseg_frame_info,
) -> riskseg_status {
    guard(|| {
        // SAFETY: the caller's contract.
        let h = unsafe { handles::get(stream, Kind::Stream, "stream") }?;
        // SAFETY: the caller's contract.
        let info = unsafe { InfoOut::check(info, "info") }?;
        let mut st = h.lock();
        let output = Output::new(&st.stream, out, out_stride, out_type, None)?;
        // SAFETY: the caller's contract.
        let o = unsafe { finish(&mut st, &output) }?;
        // SAFETY: checked above.
        unsafe { info.put(&o) };
        Ok(())
    })
}
