//! What a measurement found: medians, per-size results, their JSON
//! objects, chart bars and the text table.

use riskseg::{Params, Timings};
use serde_json::json;

use super::super::plot::StageBar;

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
