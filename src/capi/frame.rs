//! Frames given as `riskseg_frame` (with a known-pixel mask and a capture
//! timestamp) and collected with a `riskseg_frame_info`.

use std::ffi::c_void;

use super::buffers::{check_info, finish, frame_input, Output};
use super::handles::{self, Kind};
use super::status::{guard, riskseg_status};
use super::types::*;
use super::{put, riskseg_stream};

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
