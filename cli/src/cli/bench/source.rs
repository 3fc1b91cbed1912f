//! Frames to measure (synthetic or from INPUT, resized), size checks and
//! stream creation.

use image::imageops::{self, FilterType};
use image::RgbImage;
use riskseg::{Engine, Params, Stream};

use super::super::frames::{self, Frame};
use super::super::{CliError, CliResult};

/// A deterministic pseudo-random sequence (SplitMix64).
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
}

/// `count` synthetic RGB8 frames: a smooth textured background with
/// per-pixel noise (±6 levels) and a box a fifth of the width wide moving
/// right and back across the middle.
pub fn synthetic_frames(width: u32, height: u32, count: usize) -> Vec<Vec<u8>> {
    let (w, h) = (width as usize, height as usize);
    let mut background = vec![0u8; w * h * 3];
    for y in 0..h {
        for x in 0..w {
            let (fx, fy) = (x as f32, y as f32);
            let wave = (fx / 9.0).sin() * (fy / 13.0).cos();
            let checker = if (x / 16 + y / 16) % 2 == 0 {
                14.0
            } else {
                -14.0
            };
            let ramp = 60.0 * fy / h.max(1) as f32;
            let base = 100.0 + 40.0 * wave + checker + ramp;
            let px = &mut background[3 * (y * w + x)..3 * (y * w + x) + 3];
            px[0] = base.clamp(0.0, 255.0) as u8;
            px[1] = (base * 0.9 + 12.0).clamp(0.0, 255.0) as u8;
            px[2] = (base * 0.8 + 30.0).clamp(0.0, 255.0) as u8;
        }
    }
    let side = (w / 5).max(1).min(h.max(1));
    let travel = w.saturating_sub(side);
    let mut rng = Rng(0x5EED ^ (u64::from(width) << 32) ^ u64::from(height));
    (0..count)
        .map(|i| {
            let mut f = background.clone();
            for chunk in f.chunks_mut(8) {
                let mut r = rng.next();
                for v in chunk {
                    let noise = (r & 15) as i16 - 7;
                    r >>= 4;
                    *v = (i16::from(*v) + noise).clamp(0, 255) as u8;
                }
            }
            // Position along a back-and-forth path, 8 pixels per frame.
            let period = 2 * travel.max(1);
            let phase = (i * 8) % period;
            let x0 = if phase <= travel {
                phase
            } else {
                period - phase
            }
            .min(travel);
            let y0 = (h - side.min(h)) / 2;
            for y in y0..(y0 + side).min(h) {
                for x in x0..(x0 + side).min(w) {
                    let shade = if (x + y) % 7 == 0 { 40 } else { 0 };
                    f[3 * (y * w + x)..3 * (y * w + x) + 3].copy_from_slice(&[
                        200 - shade,
                        40,
                        30 + shade,
                    ]);
                }
            }
            f
        })
        .collect()
}

/// Where the frames come from.
pub(super) enum Source {
    Synthetic,
    Files {
        label: String,
        files: Vec<frames::FrameFile>,
        /// Decoded so far, at their own size.
        decoded: Vec<Frame>,
    },
}

impl Source {
    pub(super) fn label(&self) -> String {
        match self {
            Source::Synthetic => "synthetic".into(),
            Source::Files { label, .. } => label.clone(),
        }
    }

    /// `count` frames at `width × height` (fewer if INPUT has fewer; they
    /// are then repeated).
    pub(super) fn frames(
        &mut self,
        width: u32,
        height: u32,
        count: usize,
    ) -> CliResult<Vec<Vec<u8>>> {
        match self {
            Source::Synthetic => Ok(synthetic_frames(width, height, count)),
            Source::Files { files, decoded, .. } => {
                let want = count.min(files.len());
                while decoded.len() < want {
                    let f = &files[decoded.len()];
                    decoded.push(frames::decode(f, None)?);
                }
                Ok(decoded[..want]
                    .iter()
                    .map(|f| resize(f, width, height))
                    .collect())
            }
        }
    }
}

/// A frame resized (bilinear, as `cv2.INTER_LINEAR` in bgbench) to
/// `width × height`, RGB8.
fn resize(f: &Frame, width: u32, height: u32) -> Vec<u8> {
    if (f.width, f.height) == (width, height) {
        return f.rgb.clone();
    }
    match RgbImage::from_raw(f.width, f.height, f.rgb.clone()) {
        Some(img) => imageops::resize(&img, width, height, FilterType::Triangle).into_raw(),
        None => vec![0; 3 * width as usize * height as usize],
    }
}

/// Refuses a size no stream can have, before anything is allocated:
/// more pixels than riskseg handles, or host frames that would not fit.
pub fn check_size((w, h): (u32, u32)) -> CliResult<()> {
    let npix = u64::from(w) * u64::from(h);
    let max = riskseg::model_file::MAX_PIXELS;
    if npix > max {
        return Err(CliError(format!(
            "--size {w}x{h}: frame size too large: {npix} pixels, over the {max} riskseg \
             handles in a frame"
        )));
    }
    Ok(())
}

/// `n` streams of one size, or the device's refusal in words.
pub(super) fn create_streams(
    engine: &Engine,
    params: &Params,
    (w, h): (u32, u32),
    n: usize,
) -> CliResult<Vec<Stream>> {
    (0..n)
        .map(|_| engine.create_stream(w, h, params))
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| match &e {
            riskseg::Error::InvalidFrameSize { reason, .. } => CliError(format!(
                "--size {w}x{h}: {}",
                super::super::messages::frame_too_large(
                    w,
                    h,
                    params.k,
                    &engine.device_info().name,
                    reason
                )
            )),
            _ => CliError(format!(
                "--size {w}x{h}: {}",
                super::super::messages::engine_error(&e)
            )),
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn synthetic_frames_move_and_vary() {
        let f = synthetic_frames(40, 30, 3);
        assert_eq!(f.len(), 3);
        assert!(f.iter().all(|f| f.len() == 40 * 30 * 3));
        assert_ne!(f[0], f[1]);
        // Deterministic.
        assert_eq!(synthetic_frames(40, 30, 3), f);
        // A 1x1 frame works too.
        assert_eq!(synthetic_frames(1, 1, 2)[1].len(), 3);
    }
}
