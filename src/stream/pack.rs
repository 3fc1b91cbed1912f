//! Host-side frame input: the pixel formats a frame may arrive in, their
//! checks, and packing into the device's RGBA8 frame layout and mask bits.

use crate::error::{Error, Result};

/// One frame handed to [`Stream::submit_input`](crate::Stream::submit_input).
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
    /// their neighbors, and report [`KNOWN`](crate::KNOWN).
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
/// constant, so the compiler specializes each (on a CPU device this host
/// work takes a core from the driver's threads).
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

/// Checks `input` against a `w` × `h` stream: stride, length and mask.
pub(crate) fn check_input(input: &FrameInput<'_>, w: usize, h: usize) -> Result<()> {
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
    Ok(())
}

/// Packs a checked `input` of width `w` into `frame` (RGBA8, `4·w·h`
/// bytes) and its mask into `mask` (one bit per pixel); without a mask,
/// clears `mask` if `clear_mask` (else the device clears it).
pub(crate) fn pack_frame(
    input: &FrameInput<'_>,
    w: usize,
    frame: &mut [u8],
    mask: &mut [u8],
    clear_mask: bool,
) {
    let (bpp, stride) = (input.format.bytes_per_pixel(), input.stride);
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
    } else if clear_mask {
        mask.fill(0);
    }
}
