//! Checking and borrowing the caller's frame buffers: strided input and
//! output images, `riskseg_frame` and `riskseg_frame_info`.

use std::ffi::c_void;

use super::status::{riskseg_status, Fail};
use super::types::*;
use super::versioned;
use super::StreamState;
use crate::{FrameInput, FrameOutput, PixelFormat, Stream};

/// The names of a strided image's arguments as the caller knows them, for
/// messages: the pointer, the stride and the byte count.
pub(super) struct Names {
    pub(super) data: String,
    pub(super) stride: String,
    pub(super) bytes: String,
}

impl Names {
    /// The plain arguments: `pixels`, `stride_bytes`, `pixels_bytes`.
    pub(super) fn pixels() -> Names {
        Names {
            data: "pixels".into(),
            stride: "stride_bytes".into(),
            bytes: "pixels_bytes".into(),
        }
    }

    /// The plain output arguments: `out`, `out_stride`, `out_bytes`.
    pub(super) fn out() -> Names {
        Names {
            data: "out".into(),
            stride: "out_stride".into(),
            bytes: "out_bytes".into(),
        }
    }

    /// The fields of a `riskseg_frame` called `what`.
    fn frame(what: &str) -> Names {
        Names {
            data: format!("{what}.data"),
            stride: format!("{what}.stride_bytes"),
            bytes: format!("{what}.data_bytes"),
        }
    }
}

/// The bytes a strided image of `height` rows of `row` bytes spans, and,
/// when the caller gave its buffer's byte count `len`, that it is enough.
fn extent(
    stride: usize,
    row: usize,
    height: u32,
    len: Option<usize>,
    names: &Names,
) -> Result<usize, Fail> {
    if stride < row {
        return Err(Fail::new(
            riskseg_status::InvalidStride,
            format!(
                "`{}` is {stride}, smaller than one row of {row} bytes",
                names.stride
            ),
        ));
    }
    let n = (height as usize - 1)
        .checked_mul(stride)
        .and_then(|n| n.checked_add(row))
        .filter(|&n| n <= isize::MAX as usize)
        .ok_or_else(|| {
            Fail::new(
                riskseg_status::InvalidStride,
                format!(
                    "`{}` {stride} times {height} rows overflows the address space",
                    names.stride
                ),
            )
        })?;
    match len {
        Some(len) if len < n => Err(Fail::new(
            riskseg_status::InvalidArgument,
            format!(
                "`{}` is {len}, but the frame spans {n} bytes of `{}` ({} rows of `{}` {stride} \
                 bytes, the last {row}): the buffer is too short",
                names.bytes, names.data, height, names.stride
            ),
        )),
        _ => Ok(n),
    }
}

/// Borrows the caller's input frame after checking its layout and, when
/// given, its buffer's byte count `len`.
///
/// # Safety
/// `pixels` is NULL or readable for the frame's extent.
pub(super) unsafe fn input<'a>(
    s: &Stream,
    pixels: *const c_void,
    stride: usize,
    format: RawPixelFormat,
    len: Option<usize>,
    names: &Names,
) -> Result<(&'a [u8], PixelFormat), Fail> {
    let format = pixel_format(format)?;
    if pixels.is_null() {
        return Err(Fail::null(&names.data));
    }
    let row = s.width() as usize * format.bytes_per_pixel();
    let n = extent(stride, row, s.height(), len, names)?;
    // SAFETY: the caller's contract.
    Ok((
        unsafe { std::slice::from_raw_parts(pixels as *const u8, n) },
        format,
    ))
}

/// Where and how a frame's p(obstacle) goes.
pub(super) struct Output {
    ptr: *mut u8,
    stride: usize,
    ty: riskseg_output_type,
}

impl Output {
    /// Checks the output's layout and, when given, its buffer's byte count
    /// `len`.
    pub(super) fn new(
        s: &Stream,
        out: *mut c_void,
        stride: usize,
        ty: RawOutputType,
        len: Option<usize>,
    ) -> Result<Output, Fail> {
        let ty = output_type(ty)?;
        let names = Names::out();
        if out.is_null() {
            return Err(Fail::null(&names.data));
        }
        extent(
            stride,
            s.width() as usize * ty.bytes(),
            s.height(),
            len,
            &names,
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
pub(super) unsafe fn finish(st: &mut StreamState, out: &Output) -> Result<FrameOutput, Fail> {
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
pub(super) unsafe fn put_timings(timings: *mut riskseg_timings, t: Option<crate::Timings>) {
    if !timings.is_null() {
        // SAFETY: the caller's contract.
        unsafe { timings.write_unaligned(riskseg_timings::from_timings(t)) };
    }
}

/// A caller's `riskseg_frame_info`, checked before anything is waited for.
pub(super) struct InfoOut {
    ptr: *mut riskseg_frame_info,
    /// Its `struct_size`: how much of it to write.
    size: usize,
}

impl InfoOut {
    /// Checks `info` (NULL allowed: nothing is written).
    ///
    /// # Safety
    /// `info` is NULL or points to a `riskseg_frame_info` whose first two
    /// fields are set.
    pub(super) unsafe fn check(info: *mut riskseg_frame_info, what: &str) -> Result<InfoOut, Fail> {
        if info.is_null() {
            return Ok(InfoOut { ptr: info, size: 0 });
        }
        // SAFETY: the caller's contract.
        let size = unsafe { versioned::check_header(info as *const riskseg_frame_info, what) }?;
        Ok(InfoOut { ptr: info, size })
    }

    /// The caller's `struct_size` (0 for NULL).
    pub(super) fn size(&self) -> usize {
        self.size
    }

    /// Writes what `o` reports, as far as the caller's struct goes; its
    /// `struct_size` and `version` stay as the caller set them.
    ///
    /// # Safety
    /// The struct checked in `check` is writable for its `struct_size`.
    pub(super) unsafe fn put(&self, o: &FrameOutput) {
        if self.ptr.is_null() {
            return;
        }
        let mut info = riskseg_frame_info::from_output(o);
        // A published size, far below 4 GiB.
        info.struct_size = self.size as u32;
        // SAFETY: the caller's contract; `size` is a published size.
        unsafe { versioned::write_prefix(self.ptr, &info, self.size) };
    }
}

/// Borrows a caller's `riskseg_frame` as a [`FrameInput`] for stream `s`.
///
/// # Safety
/// `frame` is NULL or a filled `riskseg_frame` whose buffers are readable
/// for their extents and outlive `'a`.
pub(super) unsafe fn frame_input<'a>(
    s: &Stream,
    frame: *const riskseg_frame,
    what: &str,
) -> Result<FrameInput<'a>, Fail> {
    // SAFETY: the caller's contract.
    let f = unsafe { versioned::read(frame, what) }?;
    // A frame of the first layout has no byte counts: not checked.
    let lengths = f.has_lengths();
    let len = |n: usize| lengths.then_some(n);
    // SAFETY: the caller's contract.
    let (data, format) = unsafe {
        input(
            s,
            f.data,
            f.stride_bytes,
            f.format,
            len(f.data_bytes),
            &Names::frame(what),
        )
    }?;
    let known = if f.known_mask.is_null() {
        None
    } else {
        let n = s.width() as usize * s.height() as usize;
        if let Some(got) = len(f.known_mask_bytes).filter(|&got| got < n) {
            return Err(Fail::new(
                riskseg_status::InvalidArgument,
                format!(
                    "`{what}.known_mask_bytes` is {got}, but the mask has width * height = {n} \
                     bytes: the buffer at `{what}.known_mask` is too short"
                ),
            ));
        }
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
