//! The summaries: each camera's summary.json, the batch's for several
//! cameras, and the report printed at the end.

use std::time::Instant;

use riskseg::{Engine, Stream, Timings};
use serde_json::json;

use super::super::devices::human_bytes;
use super::super::output;
use super::super::stdout;
use super::super::{CliError, CliResult};
use super::frame_loop::Looped;
use super::{sample_dir, Camera, RunOptions};
use crate::eval::{self, ScoreOptions};

/// Mean and percentiles (linear between closest ranks) of a sample.
pub fn stats(values: &[f64]) -> serde_json::Value {
    if values.is_empty() {
        return serde_json::Value::Null;
    }
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let pct = |q: f64| {
        let r = q / 100.0 * (v.len() - 1) as f64;
        let (lo, hi) = (r.floor() as usize, r.ceil() as usize);
        v[lo] + (v[hi] - v[lo]) * (r - lo as f64)
    };
    json!({
        "mean": v.iter().sum::<f64>() / v.len() as f64,
        "p50": pct(50.0),
        "p90": pct(90.0),
        "p99": pct(99.0),
        "max": v[v.len() - 1],
    })
}

fn timing_stats(t: &[Timings]) -> serde_json::Value {
    if t.is_empty() {
        return serde_json::Value::Null;
    }
    let col = |f: fn(&Timings) -> f64| stats(&t.iter().map(f).collect::<Vec<_>>());
    json!({
        "upload": col(|t| t.upload_ms),
        "edges": col(|t| t.edges_ms),
        "classify": col(|t| t.classify_ms),
        "anneal": col(|t| t.anneal_ms),
        "learn": col(|t| t.learn_ms),
        "readback": col(|t| t.readback_ms),
        "total": col(|t| t.total_ms),
    })
}

/// The per-input summary.json (the single-input schema, plus `camera` and
/// `model`).
#[allow(clippy::too_many_arguments)]
fn camera_summary(
    cam: &Camera,
    engine: &Engine,
    opts: &RunOptions,
    loop_s: f64,
    engine_s: f64,
    t_start: Instant,
    validation_messages: usize,
    sample_score: Option<&eval::Score>,
) -> serde_json::Value {
    let info = engine.device_info();
    let (dev_bytes, host_bytes, bpp, frame_index) =
        cam.stream.as_ref().map_or((0, 0, 0.0, 0), |s| {
            let (d, h) = s.memory_bytes();
            (d, h, s.bytes_per_pixel(), s.frame_index())
        });
    let total = cam.processed;
    json!({
        "riskseg_version": env!("CARGO_PKG_VERSION"),
        "camera": (!cam.name.is_empty()).then_some(&cam.name),
        "input": cam.set.dir.display().to_string(),
        "dataset": cam.set.dataset.as_ref().map(|d| d.display().to_string()),
        "output": cam.out.display().to_string(),
        "device": {
            "index": info.index,
            "name": info.name,
            "type": info.device_type,
            "driver": info.driver,
            "api_version": info.api_version,
            "subgroup_size": info.subgroup_size,
            "subgroup_ops": info.subgroup_ops,
            "uses_subgroups": engine.uses_subgroups(),
            "validation": engine.validation(),
        },
        "frame_size": {"width": cam.width, "height": cam.height},
        "frames": total,
        "first_frame": cam.set.frames.first().map(|f| f.number),
        "last_frame": cam.set.frames.last().map(|f| f.number),
        "params": super::super::params::to_json(&cam.params),
        "outputs": {
            "prob_format": opts.prob_format.name(),
            "overlay": opts.overlay,
        },
        "gpu_ms": timing_stats(&cam.timings),
        "gpu_timed_frames": cam.timings.len(),
        "end_to_end": {
            "seconds": loop_s,
            "fps": total as f64 / loop_s.max(1e-9),
            "engine_init_seconds": engine_s,
            "wall_seconds": t_start.elapsed().as_secs_f64(),
        },
        "model_memory": {
            "device_bytes": dev_bytes,
            "host_staging_bytes": host_bytes,
            "bytes_per_pixel": bpp,
        },
        "model": {
            "loaded": cam.load.as_ref().map(|(p, _)| p.display().to_string()),
            "loaded_frame_index": cam.load.as_ref().map(|(_, f)| f.frame_index),
            "saved": cam.save.as_ref().map(|p| p.display().to_string()),
            "save_every": opts.save_every,
            "saves": cam.saves,
            "frame_index": frame_index,
        },
        "validation_messages": validation_messages,
        "sample_score": sample_score.map(|s| json!({
            "dataset": s.dataset,
            "first": s.first,
            "last": s.last,
            "frames": s.frames,
            "metrics": s.metrics,
        })),
    })
}

/// Prints the validation messages, scores the sample, writes every
/// summary.json and prints the report.
#[allow(clippy::too_many_arguments)]
pub(super) fn write_summaries(
    engine: &Engine,
    cams: &[Camera],
    opts: &RunOptions,
    multi: bool,
    is_sample: bool,
    looped: &Looped,
    engine_s: f64,
    t_start: Instant,
) -> CliResult<()> {
    let Looped {
        processed,
        batches,
        loop_s,
    } = *looped;
    let validation_errors = if engine.validation() {
        engine.take_validation_errors()
    } else {
        Vec::new()
    };
    for m in &validation_errors {
        stdout::stderr_line(&format!("riskseg: validation: {}", m.replace('\n', " ")));
    }

    let sample_score = if is_sample {
        Some(eval::score(
            &cams[0].set.dataset.clone().unwrap_or_else(sample_dir),
            &opts.out,
            &ScoreOptions {
                prefix: Some("prob".into()),
                ..Default::default()
            },
        )?)
    } else {
        None
    };

    let info = engine.device_info();
    let mut report = String::new();
    for cam in cams {
        let summary = camera_summary(
            cam,
            engine,
            opts,
            loop_s,
            engine_s,
            t_start,
            validation_errors.len(),
            sample_score.as_ref(),
        );
        let text = serde_json::to_string_pretty(&summary).map_err(|e| CliError(e.to_string()))?;
        output::write_atomic(&cam.out, "summary.json", format!("{text}\n").as_bytes())?;
        let gpu_mean = summary["gpu_ms"]["total"]["mean"].as_f64();
        let (dev_bytes, bpp) = cam
            .stream
            .as_ref()
            .map_or((0, 0.0), |s| (s.memory_bytes().0, s.bytes_per_pixel()));
        report += &format!(
            "riskseg: {}{} of {}x{} from {} -> {} on {}\n",
            cam.prefix(),
            stdout::count(cam.processed as u64, "frame"),
            cam.width,
            cam.height,
            cam.set.dir.display(),
            cam.out.display(),
            info.name
        );
        report += &format!(
            "  {:.1} fps end to end{}; model {} on the device ({bpp:.1} B/pixel)\n",
            cam.processed as f64 / loop_s.max(1e-9),
            gpu_mean
                .map(|m| format!(", GPU {m:.2} ms/frame"))
                .unwrap_or_default(),
            human_bytes(dev_bytes),
        );
        if let Some(path) = &cam.save {
            report += &format!(
                "  model saved to {} ({}, frame counter {})\n",
                path.display(),
                stdout::count(cam.saves, "save"),
                cam.stream.as_ref().map_or(0, Stream::frame_index)
            );
        }
        report += &format!("  summary: {}\n", cam.out.join("summary.json").display());
    }
    if multi {
        let summary = json!({
            "riskseg_version": env!("CARGO_PKG_VERSION"),
            "output": opts.out.display().to_string(),
            "device": info.name,
            "cameras": cams.iter().map(|c| json!({
                "name": c.name,
                "input": c.set.dir.display().to_string(),
                "output": c.out.display().to_string(),
                "frame_size": {"width": c.width, "height": c.height},
                "frames": c.processed,
            })).collect::<Vec<_>>(),
            "frames": processed,
            "batches": batches,
            "end_to_end": {
                "seconds": loop_s,
                "fps": processed as f64 / loop_s.max(1e-9),
                "engine_init_seconds": engine_s,
                "wall_seconds": t_start.elapsed().as_secs_f64(),
            },
            "validation_messages": validation_errors.len(),
        });
        let text = serde_json::to_string_pretty(&summary).map_err(|e| CliError(e.to_string()))?;
        output::write_atomic(&opts.out, "summary.json", format!("{text}\n").as_bytes())?;
        report += &format!(
            "riskseg: {}, {} in {}, {:.1} fps in total; summary: {}\n",
            stdout::count(cams.len() as u64, "camera"),
            stdout::count(processed as u64, "frame"),
            stdout::count(batches as u64, "batch"),
            processed as f64 / loop_s.max(1e-9),
            opts.out.join("summary.json").display()
        );
    }
    if let Some(s) = &sample_score {
        let m = &s.metrics;
        report += &format!(
            "sample {} (CDnet 2014 baseline/highway, frames {}-{}): F-measure {:.4} \
             (recall {:.4}, precision {:.4}), average precision {:.4}, Brier {:.4}\n",
            s.dataset,
            s.first,
            s.last,
            m.f_measure,
            m.recall,
            m.precision,
            m.average_precision.unwrap_or(0.0),
            m.brier.unwrap_or(0.0)
        );
    }
    stdout::print(&report)
}
