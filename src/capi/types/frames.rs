//! The structs a frame travels in: `riskseg_frame` (in), and
//! `riskseg_frame_info` with its `riskseg_timings` (out).

use std::ffi::{c_int, c_void};

use super::{
    riskseg_pixel_format, RawPixelFormat, RISKSEG_FRAME_INFO_VERSION, RISKSEG_FRAME_VERSION,
};
use crate::{FrameOutput, Timings};

/// Per-stage GPU time of one frame, in milliseconds, from timestamp queries.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default)]
pub struct riskseg_timings {
    /// Nonzero when the times below were measured; 0 (and all times 0)
    /// when the device has no timestamps.
    pub available: u32,
    /// Frame upload copy.
    pub upload_ms: f64,
    /// Edges.
    pub edges_ms: f64,
    /// Classification.
    pub classify_ms: f64,
    /// All annealing steps.
    pub anneal_ms: f64,
    /// Learning.
    pub learn_ms: f64,
    /// Readback copy.
    pub readback_ms: f64,
    /// First to last timestamp.
    pub total_ms: f64,
}

impl riskseg_timings {
    /// The C struct for `t` (zeros with `available` 0 for `None`).
    pub fn from_timings(t: Option<Timings>) -> riskseg_timings {
        match t {
            None => riskseg_timings::default(),
            Some(t) => riskseg_timings {
                available: 1,
                upload_ms: t.upload_ms,
                edges_ms: t.edges_ms,
                classify_ms: t.classify_ms,
                anneal_ms: t.anneal_ms,
                learn_ms: t.learn_ms,
                readback_ms: t.readback_ms,
                total_ms: t.total_ms,
            },
        }
    }
}

/// One input frame with every option, for `riskseg_stream_submit2` and
/// `riskseg_engine_process_batch`. Fill with `riskseg_frame_default`, then
/// set the fields: `data`, `stride_bytes`, `format` and `data_bytes` at
/// least.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct riskseg_frame {
    /// `sizeof(riskseg_frame)`.
    pub struct_size: u32,
    /// `RISKSEG_FRAME_VERSION`.
    pub version: u32,
    /// `height` rows of `stride_bytes` bytes in `format`, as the `pixels`
    /// of `riskseg_stream_process`.
    pub data: *const c_void,
    /// Bytes from one row to the next.
    pub stride_bytes: usize,
    /// Pixel layout of `data`.
    pub format: RawPixelFormat,
    /// NULL (default: no pixel known), or `width * height` bytes, tight and
    /// row-major, one per pixel: non-zero marks a known pixel (e.g. the
    /// robot's own silhouette). Known pixels neither learn nor couple to
    /// their neighbors and report `RISKSEG_KNOWN`.
    pub known_mask: *const u8,
    /// The caller's capture time in nanoseconds (any clock), returned in
    /// `riskseg_frame_info.timestamp_ns`.
    pub timestamp_ns: u64,
    /// The size in bytes of the buffer at `data`: at least the frame's
    /// extent, `(height - 1) * stride_bytes + width * bytes_per_pixel`,
    /// else the frame is refused with `RISKSEG_STATUS_INVALID_ARGUMENT`
    /// (0, the default, is always refused). Added after the first
    /// published header: a `riskseg_frame` of the first layout has neither
    /// byte count, and its buffers are not checked.
    pub data_bytes: usize,
    /// The size in bytes of the buffer at `known_mask` when it is not
    /// NULL: at least `width * height`, else the frame is refused with
    /// `RISKSEG_STATUS_INVALID_ARGUMENT`. Ignored when `known_mask` is NULL.
    pub known_mask_bytes: usize,
}

/// `riskseg_frame` as first published (commit 0ddfc0d), for its size: the
/// fields up to `timestamp_ns`.
#[repr(C)]
#[derive(Clone, Copy)]
#[allow(dead_code)]
pub(super) struct riskseg_frame_v1 {
    struct_size: u32,
    version: u32,
    data: *const c_void,
    stride_bytes: usize,
    format: RawPixelFormat,
    known_mask: *const u8,
    timestamp_ns: u64,
}

// The first layout is a prefix of today's.
const _: () = {
    use std::mem::offset_of;
    assert!(offset_of!(riskseg_frame_v1, data) == offset_of!(riskseg_frame, data));
    assert!(offset_of!(riskseg_frame_v1, stride_bytes) == offset_of!(riskseg_frame, stride_bytes));
    assert!(offset_of!(riskseg_frame_v1, format) == offset_of!(riskseg_frame, format));
    assert!(offset_of!(riskseg_frame_v1, known_mask) == offset_of!(riskseg_frame, known_mask));
    assert!(offset_of!(riskseg_frame_v1, timestamp_ns) == offset_of!(riskseg_frame, timestamp_ns));
    assert!(size_of::<riskseg_frame_v1>() <= offset_of!(riskseg_frame, data_bytes));
};

impl riskseg_frame {
    /// The defaults: no data, RGB8, no mask, timestamp 0, byte counts 0.
    pub fn default_frame() -> riskseg_frame {
        riskseg_frame {
            struct_size: size_of::<riskseg_frame>() as u32,
            version: RISKSEG_FRAME_VERSION,
            data: std::ptr::null(),
            stride_bytes: 0,
            format: riskseg_pixel_format::Rgb8 as c_int,
            known_mask: std::ptr::null(),
            timestamp_ns: 0,
            data_bytes: 0,
            known_mask_bytes: 0,
        }
    }

    /// Whether the caller's struct has `data_bytes` and
    /// `known_mask_bytes` (its `struct_size` is not the first published one).
    pub fn has_lengths(&self) -> bool {
        self.struct_size as usize >= size_of::<riskseg_frame>()
    }
}

/// What `riskseg_stream_wait2` and `riskseg_engine_process_batch` report
/// about a frame besides its map. The caller sets `struct_size` and
/// `version` (from this header) before the call; the library fills the
/// rest.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct riskseg_frame_info {
    /// `sizeof(riskseg_frame_info)`, set by the caller.
    pub struct_size: u32,
    /// `RISKSEG_FRAME_INFO_VERSION`, set by the caller.
    pub version: u32,
    /// 0-based frame number in the stream (its frame index when submitted).
    pub sequence: u64,
    /// The `timestamp_ns` given with the frame.
    pub timestamp_ns: u64,
    /// Per-stage GPU times, as `riskseg_stream_wait` reports them.
    pub timings: riskseg_timings,
}

impl riskseg_frame_info {
    /// The C struct for `o`.
    pub fn from_output(o: &FrameOutput) -> riskseg_frame_info {
        riskseg_frame_info {
            struct_size: size_of::<riskseg_frame_info>() as u32,
            version: RISKSEG_FRAME_INFO_VERSION,
            sequence: o.sequence,
            timestamp_ns: o.timestamp_ns,
            timings: riskseg_timings::from_timings(o.timings),
        }
    }
}
