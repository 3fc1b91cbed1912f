//! Finding, numbering and decoding the input frames.

use std::path::{Path, PathBuf};

use super::decode::{self, DecodeError};
use super::{CliError, CliResult};

/// File extensions read as frames (case-insensitive).
pub const FRAME_EXTENSIONS: [&str; 4] = ["jpg", "jpeg", "png", "bmp"];

/// One input frame file and its number.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct FrameFile {
    /// The file.
    pub path: PathBuf,
    /// The digits of its name, else its 1-based position.
    pub number: u64,
}

/// The frames of an input folder, in order.
#[derive(Clone, Debug)]
pub struct FrameSet {
    /// The folder the frames are in (INPUT or INPUT/input).
    pub dir: PathBuf,
    /// The dataset folder when INPUT has the CDnet layout.
    pub dataset: Option<PathBuf>,
    /// The frames, sorted by number.
    pub frames: Vec<FrameFile>,
}

/// The last run of ASCII digits in a file stem, as a number.
pub fn name_number(stem: &str) -> Option<u64> {
    let b = stem.as_bytes();
    let end = b.iter().rposition(u8::is_ascii_digit)? + 1;
    let start = b[..end]
        .iter()
        .rposition(|c| !c.is_ascii_digit())
        .map_or(0, |i| i + 1);
    stem[start..end].parse().ok()
}

fn is_frame_name(name: &str) -> bool {
    !name.starts_with('.')
        && Path::new(name)
            .extension()
            .and_then(|e| e.to_str())
            .is_some_and(|e| FRAME_EXTENSIONS.iter().any(|x| e.eq_ignore_ascii_case(x)))
}

/// Finds the frames of INPUT: a folder of frames, or a CDnet-layout
/// dataset whose frames are in INPUT/input/.
pub fn discover(input: &Path) -> CliResult<FrameSet> {
    if !input.exists() {
        return Err(CliError::file(input, "no such folder"));
    }
    if !input.is_dir() {
        return Err(CliError::file(input, "not a folder"));
    }
    let sub = input.join("input");
    let (dir, dataset) = if sub.is_dir() {
        (sub, Some(input.to_path_buf()))
    } else {
        (input.to_path_buf(), None)
    };
    let rd = std::fs::read_dir(&dir)
        .map_err(|e| CliError::file(&dir, format!("cannot read folder: {e}")))?;
    let mut named = Vec::new();
    for entry in rd {
        let entry = entry.map_err(|e| CliError::file(&dir, format!("cannot read folder: {e}")))?;
        let name = entry.file_name().to_string_lossy().into_owned();
        let path = entry.path();
        if !is_frame_name(&name) {
            continue;
        }
        match std::fs::metadata(&path) {
            Ok(m) if m.is_dir() => continue,
            Ok(m) if !m.is_file() => return Err(not_regular(&path, &m)),
            // A file that cannot be examined (a dangling link) stays: its
            // reader reports it in order, after the frames before it.
            _ => {}
        }
        {
            let stem = Path::new(&name)
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default();
            named.push((name_number(&stem), name, path));
        }
    }
    if named.is_empty() {
        return Err(CliError::file(
            &dir,
            format!("no frames ({}) in this folder", FRAME_EXTENSIONS.join(", ")),
        ));
    }
    // By number, then name; frames without digits go last, by name.
    named.sort_by(|a, b| (a.0.unwrap_or(u64::MAX), &a.1).cmp(&(b.0.unwrap_or(u64::MAX), &b.1)));
    let frames: Vec<FrameFile> = named
        .into_iter()
        .enumerate()
        .map(|(i, (n, _, path))| FrameFile {
            path,
            number: n.unwrap_or(i as u64 + 1),
        })
        .collect();
    let mut by_number: Vec<&FrameFile> = frames.iter().collect();
    by_number.sort_by_key(|f| f.number);
    for pair in by_number.windows(2) {
        if pair[0].number == pair[1].number {
            return Err(CliError::file(
                &pair[1].path,
                format!(
                    "has the same frame number {} as {}; its outputs would overwrite each other",
                    pair[1].number,
                    pair[0].path.display()
                ),
            ));
        }
    }
    Ok(FrameSet {
        dir,
        dataset,
        frames,
    })
}

/// A decoded frame: tightly packed RGB8.
#[derive(Clone, Debug)]
pub struct Frame {
    /// Its number (output names).
    pub number: u64,
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `width * height * 3` bytes.
    pub rgb: Vec<u8>,
}

/// Largest frame file read (bytes): far above any frame a device takes.
pub const MAX_FILE_BYTES: u64 = 2 << 30;

/// Most pixels a frame of unknown size may have when decoded (`bench`
/// INPUT frames): 2^28, 768 MiB of RGB.
pub const MAX_DECODE_PIXELS: u64 = 1 << 28;

/// What a non-regular file is, for messages.
fn kind_of(meta: &std::fs::Metadata) -> &'static str {
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        let t = meta.file_type();
        if t.is_fifo() {
            return "a named pipe (FIFO)";
        }
        if t.is_socket() {
            return "a socket";
        }
        if t.is_block_device() || t.is_char_device() {
            return "a device";
        }
    }
    if meta.is_dir() {
        "a folder"
    } else {
        "not a plain file"
    }
}

/// The error for a frame that is not a regular file.
fn not_regular(path: &Path, meta: &std::fs::Metadata) -> CliError {
    CliError::file(
        path,
        format!(
            "not a regular file but {}; frames are read from regular files only (remove it or \
             move it out of the folder)",
            kind_of(meta)
        ),
    )
}

/// Reads a frame file whole: a regular file (a named pipe would block
/// the run forever), at most [`MAX_FILE_BYTES`].
pub fn read_frame_file(path: &Path) -> CliResult<Vec<u8>> {
    use std::io::Read;
    let cannot = |e: std::io::Error| CliError::file(path, format!("cannot read frame: {e}"));
    let meta = std::fs::metadata(path).map_err(cannot)?;
    if !meta.is_file() {
        return Err(not_regular(path, &meta));
    }
    let file = std::fs::File::open(path).map_err(cannot)?;
    // What was opened, in case the name changed since.
    let meta = file.metadata().map_err(cannot)?;
    if !meta.is_file() {
        return Err(not_regular(path, &meta));
    }
    if meta.len() > MAX_FILE_BYTES {
        return Err(CliError::file(
            path,
            format!(
                "frame file of {} bytes, over the {MAX_FILE_BYTES} riskseg reads",
                meta.len()
            ),
        ));
    }
    let mut bytes = Vec::with_capacity(meta.len() as usize);
    file.take(MAX_FILE_BYTES + 1)
        .read_to_end(&mut bytes)
        .map_err(cannot)?;
    Ok(bytes)
}

fn extension(path: &Path) -> Option<String> {
    path.extension()
        .and_then(|e| e.to_str())
        .map(str::to_lowercase)
}

/// The size a frame file's header gives (the file is read, its pixels
/// are not decoded).
pub fn dimensions(file: &FrameFile) -> CliResult<(u32, u32)> {
    let path = &file.path;
    let bytes = read_frame_file(path)?;
    let fail = |e: DecodeError| CliError::file(path, e);
    let format = decode::format_of(&bytes, extension(path).as_deref()).map_err(fail)?;
    let (w, h) = decode::dimensions(&bytes, format).map_err(fail)?;
    if w == 0 || h == 0 {
        return Err(CliError::file(path, "frame has no pixels"));
    }
    Ok((w, h))
}

/// Reads and decodes one frame to RGB8 (gray frames are replicated, 16-bit
/// ones reduced, alpha dropped). With `expect`, a frame of another size is
/// an error before its pixels are decoded; without, at most
/// [`MAX_DECODE_PIXELS`] are. A truncated or corrupt file is an error:
/// nothing of it is returned.
pub fn decode(file: &FrameFile, expect: Option<(u32, u32)>) -> CliResult<Frame> {
    let path = &file.path;
    let bytes = read_frame_file(path)?;
    let fail = |e: DecodeError| CliError::file(path, e);
    let format = decode::format_of(&bytes, extension(path).as_deref()).map_err(fail)?;
    let (w, h) = decode::dimensions(&bytes, format).map_err(fail)?;
    if w == 0 || h == 0 {
        return Err(CliError::file(path, "frame has no pixels"));
    }
    let npix = u64::from(w) * u64::from(h);
    match expect {
        Some((ew, eh)) if (w, h) != (ew, eh) => {
            return Err(CliError::file(path, SizeMismatch { w, h, ew, eh }));
        }
        None if npix > MAX_DECODE_PIXELS => {
            return Err(CliError::file(
                path,
                format!("frame of {w}x{h} pixels, over the {MAX_DECODE_PIXELS} decoded here"),
            ));
        }
        _ => {}
    }
    // The decoders' own allocations: at most 8 bytes a pixel (16-bit RGBA).
    let (width, height, rgb) =
        decode::decode_rgb(&bytes, format, npix * 8 + (64 << 20)).map_err(fail)?;
    if (width, height) != (w, h) {
        return Err(CliError::file(
            path,
            format!("corrupt frame: its header says {w}x{h}, its pixels are {width}x{height}"),
        ));
    }
    Ok(Frame {
        number: file.number,
        width,
        height,
        rgb,
    })
}

/// A frame whose size differs from the one expected.
pub struct SizeMismatch {
    /// The frame's size.
    pub w: u32,
    /// See `w`.
    pub h: u32,
    /// The size expected.
    pub ew: u32,
    /// See `ew`.
    pub eh: u32,
}

impl std::fmt::Display for SizeMismatch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "frame size {}x{} differs from the first frame's {}x{}",
            self.w, self.h, self.ew, self.eh
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_are_the_last_digit_run() {
        assert_eq!(name_number("in000401"), Some(401));
        assert_eq!(name_number("cam2_frame0007"), Some(7));
        assert_eq!(name_number("frame"), None);
        assert_eq!(name_number("12"), Some(12));
    }

    #[test]
    fn frame_extensions() {
        assert!(is_frame_name("a.JPG"));
        assert!(is_frame_name("in000001.png"));
        assert!(is_frame_name("x.bmp"));
        assert!(!is_frame_name("notes.txt"));
        assert!(!is_frame_name(".hidden.png"));
    }
}
