//! Output files: PNG encoding of the maps, the heat-map overlay, and
//! writes that appear whole or not at all.

use std::fs;
use std::io::Write;
use std::path::Path;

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
        _ => std::path::PathBuf::from("."),
    };
    let name = path
        .file_name()
        .ok_or_else(|| CliError::file(path, "not a file name"))?
        .to_string_lossy()
        .into_owned();
    write_atomic(&dir, &name, bytes)
}

/// Creates DIR if needed and checks that files can be written in it.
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
    fn heat_map_ends() {
        assert_eq!(heat(0.0), [0.0, 0.0, 255.0]);
        assert_eq!(heat(1.0), [255.0, 0.0, 0.0]);
        assert_eq!(heat(0.5), [0.0, 255.0, 0.0]);
    }
}
