//! Reading images, datasets (frame range, ROI) and result folders.

use std::path::{Path, PathBuf};

use super::{err, Result};

/// One channel of an image, 8 or 16 bits per sample.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct GrayMap {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// 256 for 8-bit images, 65536 for 16-bit ones.
    pub levels: u32,
    /// Row-major samples, each below `levels`.
    pub data: Vec<u16>,
}

impl GrayMap {
    /// The full-scale value, `levels - 1`.
    pub fn full_scale(&self) -> f64 {
        f64::from(self.levels - 1)
    }

    /// Whether the map has more than two distinct values.
    pub fn has_more_than_two_values(&self) -> bool {
        let mut seen: [Option<u16>; 2] = [None, None];
        for &v in &self.data {
            match seen {
                [None, _] => seen[0] = Some(v),
                [Some(a), None] if v != a => seen[1] = Some(v),
                [Some(a), Some(b)] if v != a && v != b => return true,
                _ => {}
            }
        }
        false
    }
}

/// Reads the first channel (BGR order, as OpenCV has it) of an image at its
/// own bit depth: gray stays gray, colour gives its blue channel.
pub fn read_gray(path: &Path) -> Result<GrayMap> {
    let reader = image::ImageReader::open(path)
        .map_err(|e| err(path, format!("cannot read image: {e}")))?
        .with_guessed_format()
        .map_err(|e| err(path, format!("cannot read image: {e}")))?;
    let img = reader
        .decode()
        .map_err(|e| err(path, format!("cannot decode image: {e}")))?;
    let (width, height) = (img.width(), img.height());
    let pick8 = |raw: &[u8], channels: usize, c: usize| -> Vec<u16> {
        raw.chunks_exact(channels)
            .map(|p| u16::from(p[c]))
            .collect()
    };
    let pick16 = |raw: &[u16], channels: usize, c: usize| -> Vec<u16> {
        raw.chunks_exact(channels).map(|p| p[c]).collect()
    };
    use image::DynamicImage as D;
    let (levels, data) = match &img {
        D::ImageLuma8(b) => (256, pick8(b.as_raw(), 1, 0)),
        D::ImageLumaA8(b) => (256, pick8(b.as_raw(), 2, 0)),
        D::ImageRgb8(b) => (256, pick8(b.as_raw(), 3, 2)),
        D::ImageRgba8(b) => (256, pick8(b.as_raw(), 4, 2)),
        D::ImageLuma16(b) => (65536, pick16(b.as_raw(), 1, 0)),
        D::ImageLumaA16(b) => (65536, pick16(b.as_raw(), 2, 0)),
        D::ImageRgb16(b) => (65536, pick16(b.as_raw(), 3, 2)),
        D::ImageRgba16(b) => (65536, pick16(b.as_raw(), 4, 2)),
        _ => {
            return Err(err(
                path,
                format!(
                    "unsupported pixel format {:?} (need 8 or 16 bits)",
                    img.color()
                ),
            ))
        }
    };
    Ok(GrayMap {
        width,
        height,
        levels,
        data,
    })
}

/// A CDnet-layout dataset: its scored frame range and region of interest.
#[derive(Clone, Debug)]
pub struct Dataset {
    /// The dataset folder.
    pub root: PathBuf,
    /// First scored frame number (1-based, inclusive).
    pub first: u64,
    /// Last scored frame number (inclusive).
    pub last: u64,
    /// `ROI.bmp`: which pixels count, with its size; None when absent.
    pub roi: Option<(u32, u32, Vec<bool>)>,
    /// Whether `first..=last` came from `temporalROI.txt` (else it is
    /// every input frame, `1..=` their count).
    pub temporal_roi: bool,
}

impl Dataset {
    /// The dataset's name (its folder's last component).
    pub fn name(&self) -> String {
        self.root
            .components()
            .next_back()
            .map(|c| c.as_os_str().to_string_lossy().into_owned())
            .unwrap_or_default()
    }

    /// Path of the ground truth of frame `n`.
    pub fn groundtruth(&self, n: u64) -> PathBuf {
        self.root.join("groundtruth").join(format!("gt{n:06}.png"))
    }
}

/// Names in a folder, sorted; hidden entries (leading `.`) left out, as a
/// shell glob does.
fn list_names(dir: &Path) -> Result<Vec<String>> {
    let rd = std::fs::read_dir(dir).map_err(|e| err(dir, format!("cannot read folder: {e}")))?;
    let mut names = Vec::new();
    for entry in rd {
        let entry = entry.map_err(|e| err(dir, format!("cannot read folder: {e}")))?;
        let name = entry.file_name().to_string_lossy().into_owned();
        if !name.starts_with('.') {
            names.push(name);
        }
    }
    names.sort();
    Ok(names)
}

/// Loads a dataset's frame range and ROI.
pub fn load_dataset(root: &Path) -> Result<Dataset> {
    let input = root.join("input");
    let inputs = match list_names(&input) {
        Ok(names) => names.iter().filter(|n| n.starts_with("in")).count(),
        Err(_) => 0,
    };
    if inputs == 0 {
        return Err(err(
            root,
            "no input/in*.jpg|png frames (not a CDnet-layout dataset)",
        ));
    }
    let roi_file = root.join("temporalROI.txt");
    let (first, last) = if roi_file.exists() {
        let text = std::fs::read_to_string(&roi_file)
            .map_err(|e| err(&roi_file, format!("cannot read: {e}")))?;
        let nums: Vec<&str> = text.split_whitespace().take(2).collect();
        let parse = |s: &str| {
            s.parse::<u64>()
                .map_err(|_| err(&roi_file, format!("`{s}` is not a frame number")))
        };
        match nums.as_slice() {
            [a, b] => {
                let (first, last) = (parse(a)?, parse(b)?);
                if first > last {
                    return Err(err(
                        &roi_file,
                        format!(
                            "first frame {first} comes after last frame {last}; expected \
                             \"first last\" with first <= last"
                        ),
                    ));
                }
                (first, last)
            }
            _ => return Err(err(&roi_file, "expected two frame numbers, \"first last\"")),
        }
    } else {
        (1, inputs as u64)
    };
    let roi_path = root.join("ROI.bmp");
    let roi = if roi_path.exists() {
        let m = read_gray(&roi_path)?;
        Some((m.width, m.height, m.data.iter().map(|&v| v > 0).collect()))
    } else {
        None
    };
    Ok(Dataset {
        root: root.to_path_buf(),
        first,
        last,
        roi,
        temporal_roi: roi_file.exists(),
    })
}

/// The frame number of a result file: the last six digits of the last
/// digit run of its name, when that run has at least six digits.
pub fn result_frame_number(name: &str) -> Option<u64> {
    let b = name.as_bytes();
    let end = b.iter().rposition(u8::is_ascii_digit)? + 1;
    let start = b[..end]
        .iter()
        .rposition(|c| !c.is_ascii_digit())
        .map_or(0, |i| i + 1);
    if end - start < 6 {
        return None;
    }
    name[end - 6..end].parse().ok()
}

/// The result files chosen for scoring.
#[derive(Clone, Debug)]
pub struct ResultFiles {
    /// The prefix used.
    pub prefix: String,
    /// Whether any file had it (else every `*.png` was taken).
    pub prefix_matched: bool,
    /// (frame number, file), by number.
    pub files: Vec<(u64, PathBuf)>,
}

/// The result files of a folder by frame number, chosen by prefix as
/// bgbench does.
pub fn result_files(results: &Path, prefix: Option<&str>) -> Result<ResultFiles> {
    if !results.is_dir() {
        return Err(err(results, "no such results folder"));
    }
    let pngs: Vec<String> = list_names(results)?
        .into_iter()
        .filter(|n| n.ends_with(".png"))
        .collect();
    let prefix = match prefix {
        Some(p) => p.to_string(),
        None if pngs.iter().any(|n| n.starts_with("prob")) => "prob".to_string(),
        None => "bin".to_string(),
    };
    let with_prefix: Vec<&String> = pngs
        .iter()
        .filter(|n| n.starts_with(prefix.as_str()))
        .collect();
    let matched = !with_prefix.is_empty();
    let chosen: Vec<&String> = if matched {
        with_prefix
    } else {
        pngs.iter().collect()
    };
    let mut by_number = std::collections::BTreeMap::new();
    for name in chosen {
        if let Some(n) = result_frame_number(name) {
            by_number.insert(n, results.join(name));
        }
    }
    Ok(ResultFiles {
        prefix,
        prefix_matched: matched,
        files: by_number.into_iter().collect(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_numbers_follow_the_regex() {
        assert_eq!(result_frame_number("bin000123.png"), Some(123));
        assert_eq!(result_frame_number("prob1234567.png"), Some(234567));
        assert_eq!(result_frame_number("bin12345.png"), None);
        assert_eq!(result_frame_number("a123456b7890123.png"), Some(890123));
        assert_eq!(result_frame_number("x000001y.png"), Some(1));
        assert_eq!(result_frame_number("nodigits.png"), None);
    }

    #[test]
    fn two_values_are_not_graded() {
        let m = |data: Vec<u16>| GrayMap {
            width: data.len() as u32,
            height: 1,
            levels: 256,
            data,
        };
        assert!(!m(vec![0, 255, 0, 255]).has_more_than_two_values());
        assert!(!m(vec![7, 7]).has_more_than_two_values());
        assert!(m(vec![0, 255, 3]).has_more_than_two_values());
    }
}
