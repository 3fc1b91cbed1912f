//! `riskseg bench`: per-stage GPU times, end-to-end frames per second and
//! device bytes per pixel, per resolution, on preloaded frames.
//!
//! Frames come from INPUT (a frame folder or CDnet-layout dataset, each
//! frame resized to each size) or are synthetic (a textured background,
//! noise and a moving box). All frames of a size are decoded, resized and
//! held in memory before the clock starts, so only the pipeline is timed:
//! the host conversion to RGBA8, the upload, the GPU stages, the readback
//! and the conversion to `f32`.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::time::Instant;

use image::imageops::{self, FilterType};
use image::RgbImage;
use riskseg::{BatchItem, Engine, FrameInput, Params, Stream, Timings, FRAMES_IN_FLIGHT};
use serde_json::json;

use super::frames::{self, Frame};
use super::plot::StageBar;
use super::{stdout, CliError, CliResult};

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

/// Median of a sample (mean of the middle two for an even count).
pub fn median(values: &[f64]) -> f64 {
    if values.is_empty() {
        return f64::NAN;
    }
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let m = v.len() / 2;
    if v.len() % 2 == 1 {
        v[m]
    } else {
        0.5 * (v[m - 1] + v[m])
    }
}

/// Per-stage medians of the per-frame GPU times.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StageMedians {
    /// Median of each field of [`Timings`] separately.
    pub t: Timings,
}

impl StageMedians {
    /// Medians of `t`; None when empty (a device without timestamps).
    pub fn of(t: &[Timings]) -> Option<StageMedians> {
        if t.is_empty() {
            return None;
        }
        let col = |f: fn(&Timings) -> f64| median(&t.iter().map(f).collect::<Vec<_>>());
        Some(StageMedians {
            t: Timings {
                upload_ms: col(|t| t.upload_ms),
                edges_ms: col(|t| t.edges_ms),
                classify_ms: col(|t| t.classify_ms),
                anneal_ms: col(|t| t.anneal_ms),
                learn_ms: col(|t| t.learn_ms),
                readback_ms: col(|t| t.readback_ms),
                total_ms: col(|t| t.total_ms),
            },
        })
    }

    fn json(&self) -> serde_json::Value {
        let t = &self.t;
        json!({
            "upload": t.upload_ms,
            "edges": t.edges_ms,
            "classify": t.classify_ms,
            "anneal": t.anneal_ms,
            "learn": t.learn_ms,
            "readback": t.readback_ms,
            "total": t.total_ms,
        })
    }
}

/// The figures of one size (and number of streams).
#[derive(Clone, Debug)]
pub struct SizeResult {
    /// Frame width.
    pub width: u32,
    /// Frame height.
    pub height: u32,
    /// Streams processed together per batch.
    pub streams: usize,
    /// Measured batches (frames per stream).
    pub frames: usize,
    /// Unmeasured batches before.
    pub warmup: usize,
    /// Frames per second in total (all streams), end to end, without GPU
    /// timestamps.
    pub fps: f64,
    /// The same with timestamps (the pass the per-stage medians come from).
    pub fps_timed: f64,
    /// Median wall-clock milliseconds of one batch.
    pub batch_ms: f64,
    /// Per-stage GPU medians over every measured stream-frame.
    pub gpu: Option<StageMedians>,
    /// `Stream::bytes_per_pixel` (device buffers).
    pub bytes_per_pixel: f64,
    /// Device bytes of one stream.
    pub device_bytes: u64,
    /// Host staging bytes of one stream.
    pub host_staging_bytes: u64,
}

/// What every size's JSON object says of the engine and the machine.
pub struct Setup<'a> {
    pub device: &'a str,
    pub input: &'a str,
    /// `Engine::uses_subgroups`: whether the annealing uses subgroup
    /// operations.
    pub uses_subgroups: bool,
    /// With `--device-bandwidth`: the device's copy bandwidth, GB/s moved
    /// (`Engine::copy_bandwidth`).
    pub device_copy_gbps: Option<f64>,
}

impl SizeResult {
    /// Wall-clock milliseconds per frame (of one stream), from the fps.
    pub fn frame_ms(&self) -> f64 {
        1000.0 / self.fps
    }

    /// Upload, readback and the wall-clock time outside the GPU work, in
    /// the timed pass (whose GPU times these are).
    pub fn overhead_ms(&self) -> Option<f64> {
        self.gpu.map(|g| {
            let t = g.t;
            let frame_ms = 1000.0 / self.fps_timed;
            t.upload_ms + t.readback_ms + (frame_ms - t.total_ms).max(0.0)
        })
    }

    /// "WxH".
    pub fn size(&self) -> String {
        format!("{}x{}", self.width, self.height)
    }

    /// The JSON object of this size.
    pub fn json(&self, setup: &Setup<'_>, params: &Params) -> serde_json::Value {
        json!({
            "size": self.size(),
            "width": self.width,
            "height": self.height,
            "streams": self.streams,
            "frames": self.frames,
            "warmup": self.warmup,
            "fps": self.fps,
            "fps_per_stream": self.fps / self.streams as f64,
            "fps_timed": self.fps_timed,
            "frame_ms": self.frame_ms(),
            "batch_ms_median": self.batch_ms,
            "gpu_ms": self.gpu.map(|g| g.json()),
            "overhead_ms": self.overhead_ms(),
            "bytes_per_pixel": self.bytes_per_pixel,
            "device_bytes": self.device_bytes,
            "host_staging_bytes": self.host_staging_bytes,
            "k": params.k,
            "k_max": params.k_max,
            "device": setup.device,
            "uses_subgroups": setup.uses_subgroups,
            "device_copy_gbps": setup.device_copy_gbps,
            "input": setup.input,
        })
    }

    /// Its bar of the stage chart.
    pub fn bar(&self) -> StageBar {
        let t = self.gpu.map(|g| g.t).unwrap_or_default();
        let label = if self.streams > 1 {
            format!("{} X{}", self.size(), self.streams)
        } else {
            self.size()
        };
        StageBar {
            label,
            bnn_ms: t.classify_ms + t.learn_ms,
            anneal_ms: t.anneal_ms,
            sobel_ms: t.edges_ms,
            overhead_ms: self.overhead_ms().unwrap_or_else(|| self.frame_ms()),
            fps: self.fps,
        }
    }
}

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
enum Source {
    Synthetic,
    Files {
        label: String,
        files: Vec<frames::FrameFile>,
        /// Decoded so far, at their own size.
        decoded: Vec<Frame>,
    },
}

impl Source {
    fn label(&self) -> String {
        match self {
            Source::Synthetic => "synthetic".into(),
            Source::Files { label, .. } => label.clone(),
        }
    }

    /// `count` frames at `width × height` (fewer if INPUT has fewer; they
    /// are then repeated).
    fn frames(&mut self, width: u32, height: u32, count: usize) -> CliResult<Vec<Vec<u8>>> {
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
fn create_streams(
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
                super::messages::frame_too_large(
                    w,
                    h,
                    params.k,
                    &engine.device_info().name,
                    reason
                )
            )),
            _ => CliError(format!(
                "--size {w}x{h}: {}",
                super::messages::engine_error(&e)
            )),
        })
}

/// One measured configuration: streams of one size.
///
/// The measured frames run twice: first without GPU timestamps, for the
/// end-to-end fps (on lavapipe each timestamp is a synchronization point,
/// which a caller who wants no per-stage times does not pay:
/// `Stream::set_timings`), then with them, for the per-stage medians and
/// `fps_timed`. One stream runs the first pass as a camera loop would,
/// with frames in flight (`riskseg::FRAMES_IN_FLIGHT`): frame i + 1 is
/// submitted before frame i is waited for, so its conversion and upload,
/// and frame i's readback, overlap the device's work; the timed pass
/// processes one frame at a time. Batches of several streams are one
/// submission a frame.
fn measure(
    engine: &Engine,
    mut streams: Vec<Stream>,
    (width, height): (u32, u32),
    frames: &[Vec<u8>],
    warmup: usize,
    measured: usize,
) -> CliResult<SizeResult> {
    let n_streams = streams.len();
    let npix = width as usize * height as usize;
    let mut outs = vec![vec![0.0f32; npix]; n_streams];
    let len = frames.len().max(1);
    let frame = |i: usize| frames.get(i % len).map(Vec::as_slice).unwrap_or(&[]);
    let ctx = |e: CliError| CliError(format!("{width}x{height}: {e}"));

    let mut step =
        |streams: &mut [Stream], i: usize, timings: &mut Vec<Timings>| -> CliResult<()> {
            if n_streams == 1 {
                let t = streams[0].process_into(frame(i), &mut outs[0])?;
                timings.extend(t);
            } else {
                let mut items: Vec<BatchItem<'_, '_>> = streams
                    .iter_mut()
                    .zip(outs.iter_mut())
                    .enumerate()
                    .map(|(j, (stream, out))| BatchItem {
                        stream,
                        input: FrameInput::rgb(frame(i + j), width),
                        out: out.as_mut_slice(),
                    })
                    .collect();
                let outputs = engine.process_batch(&mut items)?;
                timings.extend(outputs.iter().filter_map(|o| o.timings));
            }
            Ok(())
        };

    // The warm-up frames follow the measured ones in the input, so that
    // the model has formed on frames of its own (the prototype loops stop
    // at the slots in use: a young model is faster) and the measured frames
    // stay the input's first, as for `bgbench.py peers`.
    let mut ignored = Vec::new();
    for s in streams.iter_mut() {
        s.set_timings(false);
    }
    for i in 0..warmup {
        step(&mut streams, measured + n_streams + i, &mut ignored).map_err(ctx)?;
    }
    let mut walls = Vec::with_capacity(measured);
    let t_all = Instant::now();
    if n_streams == 1 {
        // Per frame, the wall time from one output to the next.
        let s = &mut streams[0];
        let rgb = |i: usize| FrameInput::rgb(frame(i), width);
        let fail = |e: riskseg::Error| ctx(e.into());
        let ahead = FRAMES_IN_FLIGHT.min(measured);
        for i in 0..ahead {
            s.submit_input(&rgb(i)).map_err(fail)?;
        }
        let mut out = vec![0.0f32; npix];
        let mut t0 = Instant::now();
        for i in 0..measured {
            s.wait(&mut out).map_err(fail)?;
            if i + ahead < measured {
                s.submit_input(&rgb(i + ahead)).map_err(fail)?;
            }
            walls.push(t0.elapsed().as_secs_f64() * 1e3);
            t0 = Instant::now();
        }
    } else {
        for i in 0..measured {
            let t0 = Instant::now();
            step(&mut streams, i, &mut ignored).map_err(ctx)?;
            walls.push(t0.elapsed().as_secs_f64() * 1e3);
        }
    }
    let seconds = t_all.elapsed().as_secs_f64();
    for s in streams.iter_mut() {
        s.set_timings(true);
    }
    let mut timings = Vec::with_capacity(measured * n_streams);
    let t_timed = Instant::now();
    for i in 0..measured {
        step(&mut streams, i, &mut timings).map_err(ctx)?;
    }
    let seconds_timed = t_timed.elapsed().as_secs_f64();
    let (device_bytes, host_staging_bytes) = streams[0].memory_bytes();
    Ok(SizeResult {
        width,
        height,
        streams: n_streams,
        frames: measured,
        warmup,
        fps: (measured * n_streams) as f64 / seconds.max(1e-9),
        fps_timed: (measured * n_streams) as f64 / seconds_timed.max(1e-9),
        batch_ms: median(&walls),
        gpu: StageMedians::of(&timings),
        bytes_per_pixel: streams[0].bytes_per_pixel(),
        device_bytes,
        host_staging_bytes,
    })
}

/// The text table.
pub fn table(results: &[SizeResult]) -> String {
    let mut s = format!(
        "{:<10} {:>3} {:>6} {:>8} {:>8} | {:>7} {:>7} {:>8} {:>8} {:>7} {:>8} {:>8} | {:>6}\n",
        "size",
        "str",
        "frames",
        "fps",
        "ms/frame",
        "upload",
        "edges",
        "classify",
        "anneal",
        "learn",
        "readback",
        "gpu",
        "B/px"
    );
    for r in results {
        let g = |f: fn(&Timings) -> f64| {
            r.gpu
                .map(|g| format!("{:.3}", f(&g.t)))
                .unwrap_or_else(|| "-".into())
        };
        s.push_str(&format!(
            "{:<10} {:>3} {:>6} {:>8.2} {:>8.2} | {:>7} {:>7} {:>8} {:>8} {:>7} {:>8} {:>8} | {:>6.1}\n",
            r.size(),
            r.streams,
            r.frames,
            r.fps,
            r.frame_ms(),
            g(|t| t.upload_ms),
            g(|t| t.edges_ms),
            g(|t| t.classify_ms),
            g(|t| t.anneal_ms),
            g(|t| t.learn_ms),
            g(|t| t.readback_ms),
            g(|t| t.total_ms),
            r.bytes_per_pixel
        ));
    }
    s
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
