//! Decoding frame files strictly: a frame is decoded whole, or it is an
//! error. Nothing of a truncated or corrupt file reaches the model.
//!
//! - JPEG: the marker structure is walked from the start-of-image marker
//!   through every segment and the entropy-coded data of every scan to the
//!   end-of-image marker (FF D9); a file that ends before it is truncated.
//!   The pixels are then decoded by zune-jpeg (the decoder of the image
//!   crate) in strict mode, where bad Huffman data or a misplaced marker is
//!   an error; the image crate runs it leniently, filling what it cannot
//!   decode with gray.
//! - PNG: the chunk structure is walked to the IEND chunk, then the image
//!   crate decodes it (checking the CRC of every critical chunk).
//! - BMP: the image crate, which reads every row and fails at the end of
//!   the data.
//!
//! After a JPEG's end-of-image marker only padding or another image (a
//! multi-picture file) may follow: anything else is most likely image data
//! cut short by a stray end-of-image marker, which zune-jpeg decodes as
//! gray even in strict mode. Bytes after a PNG's IEND chunk are ignored,
//! as every decoder does.

use std::io::{Cursor, ErrorKind};

use image::{ImageError, ImageFormat};
use zune_core::bytestream::ZCursor;
use zune_core::colorspace::ColorSpace;
use zune_core::options::DecoderOptions;
use zune_jpeg::errors::DecodeErrors;

/// Why a frame file cannot be used, in the user's terms.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum DecodeError {
    /// The file ends before its image does.
    Truncated(String),
    /// The bytes are not a valid image of their format.
    Corrupt(String),
    /// A valid file riskseg cannot decode (a format or coding it lacks).
    Unsupported(String),
    /// The decoded frame would be too large.
    TooLarge(String),
}

impl std::fmt::Display for DecodeError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            DecodeError::Truncated(why) => write!(f, "corrupt frame: truncated {why}"),
            DecodeError::Corrupt(why) => write!(f, "corrupt frame: {why}"),
            DecodeError::Unsupported(why) => write!(f, "unsupported frame: {why}"),
            DecodeError::TooLarge(why) => write!(f, "frame too large: {why}"),
        }
    }
}

type Result<T> = std::result::Result<T, DecodeError>;

/// The formats frames are read in.
pub fn format_of(bytes: &[u8], extension: Option<&str>) -> Result<ImageFormat> {
    let format = image::guess_format(bytes).ok().or_else(|| {
        // A file whose first bytes say nothing: its name decides (a
        // damaged JPEG then gets a JPEG's message).
        extension.and_then(ImageFormat::from_extension)
    });
    match format {
        Some(f @ (ImageFormat::Jpeg | ImageFormat::Png | ImageFormat::Bmp)) => Ok(f),
        Some(other) => Err(DecodeError::Unsupported(format!(
            "a {} file; frames must be JPEG, PNG or BMP",
            other
                .extensions_str()
                .first()
                .unwrap_or(&"?")
                .to_uppercase()
        ))),
        None => Err(DecodeError::Corrupt(
            "not a JPEG, PNG or BMP file".to_string(),
        )),
    }
}

fn be16(b: &[u8], at: usize) -> usize {
    usize::from(b[at]) << 8 | usize::from(b[at + 1])
}

/// Walks a JPEG from its start-of-image marker to its end-of-image marker.
pub fn check_jpeg_structure(b: &[u8]) -> Result<()> {
    let ends = || {
        DecodeError::Truncated(format!(
            "JPEG: the file ends at byte {}, before the image's end-of-image marker (FF D9); \
             the frame is incomplete",
            b.len()
        ))
    };
    if b.len() < 2 || b[0] != 0xFF || b[1] != 0xD8 {
        return Err(DecodeError::Corrupt(
            "not a JPEG file (it does not start with the start-of-image marker FF D8)".into(),
        ));
    }
    let mut i = 2;
    let mut scans = 0usize;
    let mut frame_header = false;
    loop {
        if i >= b.len() {
            return Err(ends());
        }
        if b[i] != 0xFF {
            return Err(DecodeError::Corrupt(format!(
                "JPEG: byte {i} should start a marker (FF) but is {:02X}",
                b[i]
            )));
        }
        while i < b.len() && b[i] == 0xFF {
            i += 1; // fill bytes
        }
        if i >= b.len() {
            return Err(ends());
        }
        let marker = b[i];
        i += 1;
        match marker {
            0xD9 => {
                if !frame_header || scans == 0 {
                    return Err(DecodeError::Corrupt(
                        "JPEG: an end-of-image marker before any image data".into(),
                    ));
                }
                return check_jpeg_trailer(b, i);
            }
            0x01 | 0xD0..=0xD7 => {} // no length
            0xD8 => {
                return Err(DecodeError::Corrupt(format!(
                    "JPEG: a second start-of-image marker at byte {}",
                    i - 2
                )))
            }
            0x00 => {
                return Err(DecodeError::Corrupt(format!(
                    "JPEG: stray bytes FF 00 at byte {} outside the image data",
                    i - 2
                )))
            }
            _ => {
                if i + 2 > b.len() {
                    return Err(ends());
                }
                let len = be16(b, i);
                if len < 2 {
                    return Err(DecodeError::Corrupt(format!(
                        "JPEG: segment {marker:02X} at byte {} has length {len}",
                        i - 2
                    )));
                }
                if i + len > b.len() {
                    return Err(ends());
                }
                // Start of frame: C0-CF but C4 (DHT), C8 (JPG) and CC (DAC).
                if (0xC0..=0xCF).contains(&marker) && ![0xC4, 0xC8, 0xCC].contains(&marker) {
                    frame_header = true;
                }
                i += len;
                if marker == 0xDA {
                    scans += 1;
                    // Entropy-coded data: up to the next marker that is not
                    // a stuffed FF 00 or a restart marker.
                    loop {
                        match b[i..].iter().position(|&x| x == 0xFF) {
                            None => return Err(ends()),
                            Some(off) => i += off,
                        }
                        let mut j = i + 1;
                        while j < b.len() && b[j] == 0xFF {
                            j += 1;
                        }
                        if j >= b.len() {
                            return Err(ends());
                        }
                        if b[j] == 0x00 || (0xD0..=0xD7).contains(&b[j]) {
                            i = j + 1;
                        } else {
                            i = j - 1; // at the marker's FF
                            break;
                        }
                    }
                }
            }
        }
    }
}

/// What may follow a JPEG's end-of-image marker (at `end`, the byte after
/// it): nothing, padding (00 or FF bytes), or another image (FF D8, as in
/// multi-picture files). Anything else is most likely the rest of the
/// image data, cut by an end-of-image marker inside it: zune-jpeg would
/// decode the missing part as gray without an error.
fn check_jpeg_trailer(b: &[u8], end: usize) -> Result<()> {
    let rest = &b[end..];
    let padding = rest.iter().all(|&x| x == 0x00 || x == 0xFF);
    let another = rest.len() >= 2 && rest[0] == 0xFF && rest[1] == 0xD8;
    if padding || another {
        return Ok(());
    }
    Err(DecodeError::Corrupt(format!(
        "JPEG: {} bytes follow its end-of-image marker at byte {} (an end-of-image marker \
         inside the image data, or data appended to the file)",
        rest.len(),
        end - 2
    )))
}

/// Walks a PNG's chunks from its signature to its IEND chunk.
pub fn check_png_structure(b: &[u8]) -> Result<()> {
    const SIGNATURE: [u8; 8] = [0x89, b'P', b'N', b'G', 0x0D, 0x0A, 0x1A, 0x0A];
    if b.len() < 8 || b[..8] != SIGNATURE {
        return Err(DecodeError::Corrupt(
            "not a PNG file (no PNG signature)".into(),
        ));
    }
    let mut i = 8;
    let mut last = String::from("signature");
    loop {
        if i + 8 > b.len() {
            return Err(DecodeError::Truncated(format!(
                "PNG: the file ends at byte {} after its {last}, before its IEND chunk; the \
                 frame is incomplete",
                b.len()
            )));
        }
        let len = u32::from_be_bytes([b[i], b[i + 1], b[i + 2], b[i + 3]]) as usize;
        let kind = String::from_utf8_lossy(&b[i + 4..i + 8]).into_owned();
        if len > (1 << 31) - 1 {
            return Err(DecodeError::Corrupt(format!(
                "PNG: chunk `{kind}` at byte {i} claims {len} bytes"
            )));
        }
        if i + 12 + len > b.len() {
            return Err(DecodeError::Truncated(format!(
                "PNG: the file ends at byte {} inside its {kind} chunk, before its IEND chunk; \
                 the frame is incomplete",
                b.len()
            )));
        }
        if kind == "IEND" {
            return Ok(());
        }
        i += 12 + len;
        last = format!("{kind} chunk");
    }
}

/// The size a file's header gives, without decoding its pixels.
pub fn dimensions(bytes: &[u8], format: ImageFormat) -> Result<(u32, u32)> {
    match format {
        ImageFormat::Jpeg => {
            let mut d = JpegDecoderFor::new(bytes);
            d.0.decode_headers().map_err(|e| jpeg_error(&e))?;
            let (w, h) = d.0.dimensions().ok_or_else(|| {
                DecodeError::Corrupt("JPEG: no frame header (SOF segment)".into())
            })?;
            Ok((w as u32, h as u32))
        }
        _ => image::ImageReader::with_format(Cursor::new(bytes), format)
            .into_dimensions()
            .map_err(|e| image_error(&e, format)),
    }
}

struct JpegDecoderFor<'a>(zune_jpeg::JpegDecoder<ZCursor<&'a [u8]>>);

impl<'a> JpegDecoderFor<'a> {
    fn new(bytes: &'a [u8]) -> Self {
        let options = DecoderOptions::default()
            .set_strict_mode(true)
            .set_max_width(usize::from(u16::MAX))
            .set_max_height(usize::from(u16::MAX))
            .jpeg_set_out_colorspace(ColorSpace::RGB);
        JpegDecoderFor(zune_jpeg::JpegDecoder::new_with_options(
            ZCursor::new(bytes),
            options,
        ))
    }
}

/// A zune-jpeg error in words (its own Display is its Debug form).
fn jpeg_error(e: &DecodeErrors) -> DecodeError {
    let corrupt = |s: &str| DecodeError::Corrupt(format!("JPEG: {s}"));
    match e {
        DecodeErrors::Format(s) | DecodeErrors::HuffmanDecode(s) | DecodeErrors::MCUError(s) => {
            corrupt(s)
        }
        DecodeErrors::DqtError(s) => corrupt(&format!("bad quantization table: {s}")),
        DecodeErrors::SosError(s) => corrupt(&format!("bad scan header: {s}")),
        DecodeErrors::SofError(s) => corrupt(&format!("bad frame header: {s}")),
        DecodeErrors::FormatStatic(s) if s.contains("Premature end") => {
            DecodeError::Truncated("JPEG: its image data ends early".into())
        }
        DecodeErrors::FormatStatic(s) => corrupt(s),
        DecodeErrors::IllegalMagicBytes(m) => corrupt(&format!("not a JPEG (starts with {m:04X})")),
        DecodeErrors::ZeroError => corrupt("width or height 0"),
        DecodeErrors::ExhaustedData => DecodeError::Truncated("JPEG: its data ends early".into()),
        DecodeErrors::Unsupported(u) => DecodeError::Unsupported(format!("JPEG: {u:?}")),
        DecodeErrors::LargeDimensions(n) => DecodeError::TooLarge(format!(
            "JPEG of {n} pixels a side, over the 65535 JPEG allows"
        )),
        other => corrupt(&format!("{other:?}")),
    }
}

/// The image crate's error for a PNG or BMP, in words: without the Rust
/// type names its messages hold (`ChunkType { type: IDAT, .. }`).
fn image_error(e: &ImageError, format: ImageFormat) -> DecodeError {
    let name = match format {
        ImageFormat::Png => "PNG",
        ImageFormat::Bmp => "BMP",
        _ => "image",
    };
    let ends_early = |s: &str| {
        s.contains("unexpected end of file")
            || s.contains("failed to fill whole buffer")
            || s.contains("UnexpectedEof")
    };
    match e {
        ImageError::IoError(io) if io.kind() == ErrorKind::UnexpectedEof => DecodeError::Truncated(
            format!("{name}: the file ends before its image data does; the frame is incomplete"),
        ),
        ImageError::Unsupported(u) => DecodeError::Unsupported(format!("{name}: {u}")),
        ImageError::Limits(l) => DecodeError::TooLarge(format!("{name}: {l}")),
        other => {
            let text = clean_image_message(&other.to_string());
            if ends_early(&text) {
                DecodeError::Truncated(format!(
                    "{name}: the file ends before its image data does; the frame is incomplete"
                ))
            } else {
                DecodeError::Corrupt(format!("corrupt or truncated {name}: {text}"))
            }
        }
    }
}

/// `Format error decoding Png: CRC error: ... while decoding ChunkType {
/// type: IDAT, critical: true, .. } chunk.` becomes `CRC error: ... in its
/// IDAT chunk`.
pub fn clean_image_message(s: &str) -> String {
    let mut t = s.to_string();
    for prefix in [
        "Format error decoding Png: ",
        "Format error decoding Bmp: ",
        "Format error decoding ",
    ] {
        if let Some(rest) = t.strip_prefix(prefix) {
            t = rest.to_string();
            break;
        }
    }
    while let Some(start) = t.find("ChunkType {") {
        let end = t[start..].find('}').map_or(t.len(), |e| start + e + 1);
        let inner = &t[start..end];
        let kind = inner
            .split("type: ")
            .nth(1)
            .and_then(|r| r.split(',').next())
            .unwrap_or("a")
            .trim()
            .to_string();
        t.replace_range(start..end, &kind);
    }
    let t = t.replace("while decoding ", "in its ");
    t.trim_end_matches('.').trim().to_string()
}

/// Decodes a whole frame to RGB8 after its structure checks; `max_bytes`
/// bounds the decoder's allocations.
pub fn decode_rgb(
    bytes: &[u8],
    format: ImageFormat,
    max_bytes: u64,
) -> Result<(u32, u32, Vec<u8>)> {
    match format {
        ImageFormat::Jpeg => {
            check_jpeg_structure(bytes)?;
            let mut d = JpegDecoderFor::new(bytes);
            let rgb = d.0.decode().map_err(|e| jpeg_error(&e))?;
            let (w, h) = d.0.dimensions().ok_or_else(|| {
                DecodeError::Corrupt("JPEG: no frame header (SOF segment)".into())
            })?;
            if rgb.len() != w * h * 3 {
                return Err(DecodeError::Corrupt(format!(
                    "JPEG: decoded {} bytes for {w}x{h} pixels",
                    rgb.len()
                )));
            }
            Ok((w as u32, h as u32, rgb))
        }
        _ => {
            if format == ImageFormat::Png {
                check_png_structure(bytes)?;
            }
            let mut reader = image::ImageReader::with_format(Cursor::new(bytes), format);
            let mut limits = image::Limits::default();
            limits.max_alloc = Some(max_bytes.max(512 << 20));
            reader.limits(limits);
            let img = reader.decode().map_err(|e| image_error(&e, format))?;
            let rgb = img.into_rgb8();
            let (w, h) = rgb.dimensions();
            Ok((w, h, rgb.into_raw()))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample_jpeg() -> Vec<u8> {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
        std::fs::read(dir.join("../data/sample/highway/input/in000401.jpg")).unwrap_or_default()
    }

    #[test]
    fn jpeg_structure_needs_the_end_marker() {
        let b = sample_jpeg();
        assert!(b.len() > 1000);
        assert_eq!(check_jpeg_structure(&b), Ok(()));
        // Padding or another image may follow the end, nothing else.
        let mut more = b.clone();
        more.extend_from_slice(&[0, 0, 0xFF]);
        assert_eq!(check_jpeg_structure(&more), Ok(()));
        let mut two = b.clone();
        two.extend_from_slice(&b);
        assert_eq!(check_jpeg_structure(&two), Ok(()));
        more.extend_from_slice(b"trailer");
        assert!(matches!(
            check_jpeg_structure(&more),
            Err(DecodeError::Corrupt(_))
        ));
        for cut in [3, 100, b.len() / 2, b.len() - 2, b.len() - 1] {
            assert!(
                matches!(
                    check_jpeg_structure(&b[..cut]),
                    Err(DecodeError::Truncated(_))
                ),
                "cut at {cut}"
            );
        }
        assert!(matches!(
            check_jpeg_structure(b"GIF89a"),
            Err(DecodeError::Corrupt(_))
        ));
    }

    #[test]
    fn png_messages_lose_their_type_names() {
        assert_eq!(
            clean_image_message(
                "Format error decoding Png: CRC error: expected 0x1 have 0x2 while decoding \
                 ChunkType { type: IDAT, critical: true, private: false, reserved: false, \
                 safecopy: false } chunk."
            ),
            "CRC error: expected 0x1 have 0x2 in its IDAT chunk"
        );
    }
}
