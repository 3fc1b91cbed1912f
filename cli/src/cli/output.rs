//! Output files: PNG encoding of the maps, the heat-map overlay, and
//! writes that appear whole or not at all.

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

use image::codecs::png::{CompressionType, FilterType, PngEncoder};
use image::{ExtendedColorType, ImageEncoder};

use super::{CliError, CliResult};

/// Bit depth of the probability maps.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum ProbFormat {
    /// 8-bit gray, p × 255 rounded.
    U8,
    /// 16-bit gray, p × 65535 rounded.
    U16,
}

impl ProbFormat {
    /// As written in summary.json.
    pub fn name(self) -> &'static str {
        match self {
            ProbFormat::U8 => "u8",
            ProbFormat::U16 => "u16",
        }
    }
}

/// The temporary name `name` is written under before its rename.
pub fn temp_name(name: &str) -> String {
    format!(".{name}.{}.tmp", std::process::id())
}

/// Writes `bytes` to `dir/name` through a temporary file in `dir` and a
/// rename, so that `dir/name` is either absent (or its old self) or whole.
pub fn write_atomic(dir: &Path, name: &str, bytes: &[u8]) -> CliResult<()> {
    let target = dir.join(name);
    let tmp = dir.join(temp_name(name));
    let written = fs::File::create(&tmp).and_then(|mut f| {
        f.write_all(bytes)?;
        f.flush()
    });
    if let Err(e) = written {
        let _ = fs::remove_file(&tmp);
        return Err(CliError::file(&target, format!("cannot write: {e}")));
    }
    if let Err(e) = fs::rename(&tmp, &target) {
        let _ = fs::remove_file(&tmp);
        return Err(CliError::file(&target, format!("cannot write: {e}")));
    }
    Ok(())
}

/// [`write_atomic`] to a path: its folder (`.` when it has none) and name.
pub fn write_path_atomic(path: &Path, bytes: &[u8]) -> CliResult<()> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let name = path
        .file_name()
        .ok_or_else(|| CliError::file(path, "not a file name"))?
        .to_string_lossy()
        .into_owned();
    write_atomic(&dir, &name, bytes)
}

/// `path` made absolute with its links resolved as far as it exists: the
/// canonical form of its longest existing ancestor, then the rest, with
/// `.` and `..` resolved by name. Two paths to the same folder resolve
/// alike, whether they exist yet or not.
pub fn resolve(path: &Path) -> PathBuf {
    use std::path::Component;
    let absolute = if path.is_absolute() {
        path.to_path_buf()
    } else {
        std::env::current_dir()
            .unwrap_or_else(|_| PathBuf::from("/"))
            .join(path)
    };
    // While it exists, `base` is canonical (no links), so its parent is
    // the real parent; below it, nothing can be a link.
    let mut base = PathBuf::new();
    for c in absolute.components() {
        match c {
            Component::Prefix(_) | Component::RootDir => base.push(c),
            Component::CurDir => {}
            Component::ParentDir => {
                base.pop();
            }
            Component::Normal(name) => {
                let next = base.join(name);
                base = fs::canonicalize(&next).unwrap_or(next);
            }
        }
    }
    base
}

/// Whether `name` is the temporary file of a write into `dir` by a
/// process that is gone: `.NAME.PID.tmp` ([`temp_name`]) for the names a
/// run writes, PID not a running process.
pub fn is_dead_temp(name: &str) -> bool {
    let Some(inner) = name.strip_prefix('.').and_then(|n| n.strip_suffix(".tmp")) else {
        return false;
    };
    let Some((target, pid)) = inner.rsplit_once('.') else {
        return false;
    };
    if pid.is_empty() || !pid.bytes().all(|b| b.is_ascii_digit()) {
        return false;
    }
    let ours = target == "summary.json"
        || target == "riskseg-write-test"
        || output_frame_number(target).is_some();
    ours && !process_alive(pid)
}

/// Whether process `pid` runs (on Linux, through /proc; elsewhere every
/// process is taken to be gone unless it is this one).
fn process_alive(pid: &str) -> bool {
    if pid == std::process::id().to_string() {
        return true;
    }
    let proc = Path::new("/proc");
    proc.join("self").exists() && proc.join(pid).exists()
}

/// The kinds of map file a run writes.
pub const OUTPUT_KINDS: [&str; 3] = ["prob", "bin", "overlay"];

/// `(kind, frame number)` of a run's map file name (`prob000401.png`).
pub fn output_frame_number(name: &str) -> Option<(&'static str, u64)> {
    let stem = name.strip_suffix(".png")?;
    OUTPUT_KINDS.iter().find_map(|&kind| {
        let digits = stem.strip_prefix(kind)?;
        (digits.len() >= 6 && digits.bytes().all(|b| b.is_ascii_digit()))
            .then(|| digits.parse().ok().map(|n| (kind, n)))
            .flatten()
    })
}

/// Removes the temporary files that killed runs left in `dir`; returns how
/// many.
pub fn remove_dead_temps(dir: &Path) -> usize {
    let Ok(rd) = fs::read_dir(dir) else {
        return 0;
    };
    let mut removed = 0;
    for entry in rd.flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        if is_dead_temp(&name) && fs::remove_file(entry.path()).is_ok() {
            removed += 1;
        }
    }
    removed
}

/// The files of a run in `dir`: its maps (`prob`, `bin`, `overlay` +
/// frame number + `.png`) and `summary.json`, by name.
pub fn run_files(dir: &Path) -> Vec<String> {
    let Ok(rd) = fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut names: Vec<String> = rd
        .flatten()
        .filter(|e| e.file_type().is_ok_and(|t| t.is_file()))
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n == "summary.json" || output_frame_number(n).is_some())
        .collect();
    names.sort();
    names
}

/// Creates DIR if needed, checks that files can be written in it and
/// removes the temporary files killed runs left there.
pub fn prepare_dir(dir: &Path) -> CliResult<()> {
    if dir.exists() && !dir.is_dir() {
        return Err(CliError::file(
            dir,
            "output path exists and is not a folder",
        ));
    }
    fs::create_dir_all(dir)
        .map_err(|e| CliError::file(dir, format!("cannot create output folder: {e}")))?;
    let probe = dir.join(temp_name("riskseg-write-test"));
    fs::write(&probe, b"")
        .map_err(|e| CliError::file(dir, format!("output folder is not writable: {e}")))?;
    let _ = fs::remove_file(&probe);
    remove_dead_temps(dir);
    Ok(())
}

/// Encodes a PNG in memory (fast deflate: these maps compress well anyway).
pub fn encode_png(
    width: u32,
    height: u32,
    color: ExtendedColorType,
    data: &[u8],
) -> CliResult<Vec<u8>> {
    let mut out = Vec::with_capacity(data.len() / 4 + 1024);
    PngEncoder::new_with_quality(&mut out, CompressionType::Fast, FilterType::Adaptive)
        .write_image(data, width, height, color)
        .map_err(|e| CliError(format!("cannot encode PNG: {e}")))?;
    Ok(out)
}

fn unit(p: f32) -> f64 {
    if p.is_nan() {
        0.0
    } else {
        f64::from(p).clamp(0.0, 1.0)
    }
}

/// p as 8 bits: round(p × 255), 255 = certain obstacle.
pub fn quantize8(p: f32) -> u8 {
    (unit(p) * 255.0).round() as u8
}

/// p as 16 bits: round(p × 65535).
pub fn quantize16(p: f32) -> u16 {
    (unit(p) * 65535.0).round() as u16
}

/// The CDnet binary result: 255 where p ≥ 0.5.
pub fn binarize(p: f32) -> u8 {
    if p >= 0.5 {
        255
    } else {
        0
    }
}

/// PNG bytes of the probability map.
pub fn prob_png(width: u32, height: u32, p: &[f32], format: ProbFormat) -> CliResult<Vec<u8>> {
    match format {
        ProbFormat::U8 => {
            let data: Vec<u8> = p.iter().map(|&v| quantize8(v)).collect();
            encode_png(width, height, ExtendedColorType::L8, &data)
        }
        ProbFormat::U16 => {
            let data: Vec<u8> = p
                .iter()
                .flat_map(|&v| quantize16(v).to_ne_bytes())
                .collect();
            encode_png(width, height, ExtendedColorType::L16, &data)
        }
    }
}

/// PNG bytes of the binary map.
pub fn bin_png(width: u32, height: u32, p: &[f32]) -> CliResult<Vec<u8>> {
    let data: Vec<u8> = p.iter().map(|&v| binarize(v)).collect();
    encode_png(width, height, ExtendedColorType::L8, &data)
}

/// Heat-map colour of p: blue, cyan, green, yellow, red.
pub fn heat(p: f64) -> [f64; 3] {
    const STOPS: [(f64, [f64; 3]); 5] = [
        (0.0, [0.0, 0.0, 255.0]),
        (0.35, [0.0, 255.0, 255.0]),
        (0.5, [0.0, 255.0, 0.0]),
        (0.65, [255.0, 255.0, 0.0]),
        (1.0, [255.0, 0.0, 0.0]),
    ];
    let p = p.clamp(0.0, 1.0);
    for w in STOPS.windows(2) {
        let ((a, ca), (b, cb)) = (w[0], w[1]);
        if p <= b {
            let t = (p - a) / (b - a);
            return [0, 1, 2].map(|i| ca[i] + (cb[i] - ca[i]) * t);
        }
    }
    STOPS[4].1
}

/// Opacity of the heat map at p: 0.8 p^1.5, so that likely background
/// leaves the frame nearly as it is and obstacles stand out.
pub fn heat_alpha(p: f64) -> f64 {
    0.8 * p.clamp(0.0, 1.0).powf(1.5)
}

/// The frame with the heat map of p blended over it, RGB8.
pub fn overlay_rgb(rgb: &[u8], p: &[f32]) -> Vec<u8> {
    // One colour and opacity per 8-bit level.
    let lut: Vec<([f64; 3], f64)> = (0..256)
        .map(|l| {
            let q = f64::from(l) / 255.0;
            (heat(q), heat_alpha(q))
        })
        .collect();
    let mut out = Vec::with_capacity(rgb.len());
    for (px, &v) in rgb.chunks_exact(3).zip(p) {
        let (c, a) = lut[usize::from(quantize8(v))];
        for i in 0..3 {
            out.push((f64::from(px[i]) * (1.0 - a) + c[i] * a).round() as u8);
        }
    }
    out
}

/// PNG bytes of the overlay.
pub fn overlay_png(width: u32, height: u32, rgb: &[u8], p: &[f32]) -> CliResult<Vec<u8>> {
    encode_png(width, height, ExtendedColorType::Rgb8, &overlay_rgb(rgb, p))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantization_agrees_with_the_threshold() {
        // prob ≥ 128 (the scorer's 8-bit foreground) exactly where p ≥ 0.5.
        let below = f32::from_bits(0.5f32.to_bits() - 1);
        assert_eq!(quantize8(0.5), 128);
        assert_eq!(quantize8(below), 127);
        assert_eq!(binarize(0.5), 255);
        assert_eq!(binarize(below), 0);
        assert_eq!(quantize16(0.5), 32768);
        assert_eq!(quantize16(below), 32767);
        assert_eq!(quantize8(1.0), 255);
        assert_eq!(quantize8(f32::NAN), 0);
        assert_eq!(quantize8(-3.0), 0);
    }

    #[test]
    fn run_file_names() {
        assert_eq!(output_frame_number("prob000401.png"), Some(("prob", 401)));
        assert_eq!(
            output_frame_number("overlay1234567.png"),
            Some(("overlay", 1234567))
        );
        assert_eq!(output_frame_number("bin00041.png"), None);
        assert_eq!(output_frame_number("prob00004x.png"), None);
        assert_eq!(output_frame_number("in000401.png"), None);
        assert!(is_dead_temp(".prob000401.png.999999999.tmp"));
        assert!(is_dead_temp(".summary.json.999999999.tmp"));
        assert!(!is_dead_temp(&temp_name("prob000401.png")));
        assert!(!is_dead_temp(".notes.999999999.tmp"));
        assert!(!is_dead_temp(".prob000401.png.tmp"));
    }

    #[test]
    fn resolved_paths_agree() {
        let here = std::env::current_dir().unwrap();
        assert_eq!(resolve(Path::new(".")), fs::canonicalize(&here).unwrap());
        let a = resolve(Path::new("no/such/../dir"));
        let b = resolve(&here.join("no/dir"));
        assert_eq!(a, b);
    }

    #[test]
    fn heat_map_ends() {
        assert_eq!(heat(0.0), [0.0, 0.0, 255.0]);
        assert_eq!(heat(1.0), [255.0, 0.0, 0.0]);
        assert_eq!(heat(0.5), [0.0, 255.0, 0.0]);
    }
}
