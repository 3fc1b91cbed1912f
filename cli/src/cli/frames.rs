//! Finding, numbering and decoding the input frames.

use std::path::{Path, PathBuf};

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
        if is_frame_name(&name) && !path.is_dir() {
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

/// Reads and decodes one frame to RGB8 (gray frames are replicated, 16-bit
/// ones reduced, alpha dropped).
pub fn decode(file: &FrameFile) -> CliResult<Frame> {
    let path = &file.path;
    let reader = image::ImageReader::open(path)
        .map_err(|e| CliError::file(path, format!("cannot read frame: {e}")))?
        .with_guessed_format()
        .map_err(|e| CliError::file(path, format!("cannot read frame: {e}")))?;
    let img = reader
        .decode()
        .map_err(|e| CliError::file(path, format!("corrupt or unsupported frame: {e}")))?;
    let rgb = img.into_rgb8();
    let (width, height) = rgb.dimensions();
    if width == 0 || height == 0 {
        return Err(CliError::file(path, "frame has no pixels"));
    }
    Ok(Frame {
        number: file.number,
        width,
        height,
        rgb: rgb.into_raw(),
    })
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
