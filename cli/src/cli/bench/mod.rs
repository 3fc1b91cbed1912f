//! `riskseg bench`: per-stage GPU times, end-to-end frames per second and
//! device bytes per pixel, per resolution, on preloaded frames.
//!
//! Frames come from INPUT (a frame folder or CDnet-layout dataset, each
//! frame resized to each size) or are synthetic (a textured background,
//! noise and a moving box). All frames of a size are decoded, resized and
//! held in memory before the clock starts, so only the pipeline is timed:
//! the host conversion to RGBA8, the upload, the GPU stages, the readback
//! and the conversion to `f32`.

mod measure;
mod report;
mod source;

use std::io::IsTerminal;
use std::path::PathBuf;

use riskseg::Engine;

use super::frames;
use super::plot::StageBar;
use super::{stdout, CliError, CliResult};

use measure::measure;
#[allow(unused_imports)]
pub use report::{median, table, Setup, SizeResult, StageMedians};
#[allow(unused_imports)]
pub use source::{check_size, synthetic_frames};
use source::{create_streams, Source};

/// Sizes benchmarked when no `--size` is given.
pub const DEFAULT_SIZES: [(u32, u32); 4] = [(320, 240), (640, 480), (1280, 720), (1920, 1080)];

/// Pixel-frames measured per size by default: about 10 s of lavapipe work
/// at 1920x1080 on two cores.
const DEFAULT_PIXEL_FRAMES: u64 = 24_000_000;

/// Most distinct frames preloaded per size (bytes); beyond, frames repeat.
const PRELOAD_BYTES: u64 = 1 << 30;

/// What `riskseg bench` was asked to do.
#[derive(Clone, Debug, Default)]
pub struct BenchOptions {
    /// Frame folder or CDnet dataset; None: synthetic frames.
    pub input: Option<PathBuf>,
    /// Sizes; empty: [`DEFAULT_SIZES`].
    pub sizes: Vec<(u32, u32)>,
    /// Measured frames per size (per stream): empty, by size; one, every
    /// size; else one per size, in order.
    pub frames: Vec<usize>,
    /// Unmeasured frames first; None: 3.
    pub warmup: Option<usize>,
    /// Numbers of streams run together in one batch; empty: one.
    pub streams: Vec<usize>,
    /// Print one JSON array.
    pub json: bool,
    /// Stage chart to write.
    pub plot: Option<PathBuf>,
    /// Parameter file.
    pub config: Option<PathBuf>,
    /// `NAME=VALUE` overrides.
    pub sets: Vec<String>,
    /// Device and kernel choice.
    pub engine: super::run::EngineOptions,
    /// Also time the device's own copy bandwidth ([`COPY_BYTES`] ×
    /// [`COPY_ROUNDS`]), the denominator of a GPU's floors.
    pub device_bandwidth: bool,
}

/// Bytes of each timed device copy of `--device-bandwidth` (capped by
/// `Engine::copy_bandwidth` at an eighth of the device-local heap).
pub const COPY_BYTES: u64 = 256 << 20;
/// Copies timed, one after another, in one submission.
pub const COPY_ROUNDS: u32 = 10;

/// Parses `WxH` (also `WXH`), both at least 1.
pub fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let bad = || format!("`{s}`: expected WIDTHxHEIGHT, e.g. 640x480");
    let (w, h) = s.trim().split_once(['x', 'X']).ok_or_else(bad)?;
    let w: u32 = w.trim().parse().map_err(|_| bad())?;
    let h: u32 = h.trim().parse().map_err(|_| bad())?;
    if w == 0 || h == 0 {
        return Err(format!("`{s}`: width and height must be at least 1"));
    }
    Ok((w, h))
}

/// Measured frames at a size when `--frames` is not given.
pub fn default_frames(width: u32, height: u32, streams: usize) -> usize {
    let npix = u64::from(width) * u64::from(height) * streams.max(1) as u64;
    (DEFAULT_PIXEL_FRAMES / npix.max(1)).clamp(5, 200) as usize
}

/// Runs `riskseg bench`.
pub fn cmd_bench(opts: &BenchOptions) -> CliResult<()> {
    let params = super::params::load(opts.config.as_deref(), &opts.sets)?;
    let sizes: Vec<(u32, u32)> = if opts.sizes.is_empty() {
        DEFAULT_SIZES.to_vec()
    } else {
        opts.sizes.clone()
    };
    let stream_counts: Vec<usize> = if opts.streams.is_empty() {
        vec![1]
    } else {
        opts.streams.clone()
    };
    if let Some(&bad) = stream_counts.iter().find(|&&n| n == 0) {
        return Err(CliError(format!("--streams {bad}: at least 1")));
    }
    if opts.frames.contains(&0) {
        return Err(CliError("--frames 0: at least 1".into()));
    }
    if opts.frames.len() > 1 && opts.frames.len() != sizes.len() {
        return Err(CliError(format!(
            "--frames given {} times for {} sizes: give it once (every size) or once per --size",
            opts.frames.len(),
            sizes.len()
        )));
    }
    let mut source = match &opts.input {
        None => Source::Synthetic,
        Some(p) => {
            let set = frames::discover(p)?;
            Source::Files {
                label: p.display().to_string(),
                files: set.frames,
                decoded: Vec::new(),
            }
        }
    };
    opts.engine.check()?;
    for &size in &sizes {
        check_size(size)?;
    }
    if let Some(p) = &opts.plot {
        super::plot::check_png_name(p)?;
    }
    let engine = Engine::new(&opts.engine.config(false))?;
    let device = engine.device_info().name.clone();
    // Every size against the device before the first is measured: one
    // stream of each, dropped at once (allocated, not touched).
    for &size in &sizes {
        drop(create_streams(&engine, &params, size, 1)?);
    }
    // Before the sizes, while the device has no streams of ours.
    let device_copy_gbps = if opts.device_bandwidth {
        Some(engine.copy_bandwidth(COPY_BYTES, COPY_ROUNDS)?.moved_gbps())
    } else {
        None
    };
    let chatty = !opts.json && std::io::stderr().is_terminal();
    let warmup = opts.warmup.unwrap_or(3);

    let mut results = Vec::new();
    for (si, &(w, h)) in sizes.iter().enumerate() {
        for &n in &stream_counts {
            let measured = match opts.frames.as_slice() {
                [] => default_frames(w, h, n),
                [one] => *one,
                many => many[si],
            };
            let frame_bytes = 3 * u64::from(w) * u64::from(h);
            let distinct = (measured + n + warmup)
                .min((PRELOAD_BYTES / frame_bytes.max(1)).max(1) as usize)
                .max(1);
            if chatty {
                stdout::stderr_line(&format!(
                    "riskseg bench: {w}x{h}, {}, {} ...",
                    stdout::count(n as u64, "stream"),
                    stdout::count(measured as u64, "frame")
                ));
            }
            // The streams first: the device refuses a size before any
            // frame of it is made.
            let streams = create_streams(&engine, &params, (w, h), n)?;
            let frames = source.frames(w, h, distinct)?;
            results.push(measure(
                &engine,
                streams,
                (w, h),
                &frames,
                warmup,
                measured,
            )?);
        }
    }

    if let Some(path) = &opts.plot {
        let bars: Vec<StageBar> = results.iter().map(SizeResult::bar).collect();
        let bytes = super::plot::stage_bars_png(&bars).map_err(|e| CliError::file(path, e))?;
        super::output::write_path_atomic(path, &bytes)?;
    }
    let input = source.label();
    if opts.json {
        let setup = Setup {
            device: &device,
            input: &input,
            uses_subgroups: engine.uses_subgroups(),
            device_copy_gbps,
        };
        let all: Vec<serde_json::Value> = results.iter().map(|r| r.json(&setup, &params)).collect();
        stdout::println(&serde_json::Value::Array(all).to_string())?;
    } else {
        let mut text = format!(
            "riskseg bench on {device} ({}subgroups), \
             k={}, k_max={}, frames: {input}; GPU ms are per-frame medians, fps end to end (all \
             streams)\n",
            if engine.uses_subgroups() { "" } else { "no " },
            params.k,
            params.k_max
        );
        if let Some(gbps) = device_copy_gbps {
            text += &format!(
                "device copy bandwidth: {gbps:.1} GB/s moved (read + written; {COPY_ROUNDS} copies \
                 of {} MiB)\n",
                COPY_BYTES >> 20
            );
        }
        text += &table(&results);
        stdout::print(&text)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_parse() {
        assert_eq!(parse_size("640x480"), Ok((640, 480)));
        assert_eq!(parse_size("16X8"), Ok((16, 8)));
        assert!(parse_size("640").is_err());
        assert!(parse_size("0x5").is_err());
        assert!(parse_size("ax5").is_err());
    }

    #[test]
    fn medians_and_defaults() {
        assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&[4.0, 1.0, 2.0, 3.0]), 2.5);
        assert!(median(&[]).is_nan());
        assert_eq!(default_frames(320, 240, 1), 200);
        assert_eq!(default_frames(1920, 1080, 1), 11);
        assert_eq!(default_frames(640, 480, 8), 9);
    }
}
