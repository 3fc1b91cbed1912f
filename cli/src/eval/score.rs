//! Scoring a results folder against a dataset, frames spread over threads.

use std::path::{Path, PathBuf};

use super::{
    err, load_dataset, read_gray, result_files, Counts, Dataset, Metrics, Result, ResultFiles,
};

/// How to score.
#[derive(Clone, Debug)]
pub struct ScoreOptions {
    /// A pixel is foreground when value / full scale >= this. Default 0.5.
    pub threshold: f64,
    /// Score files whose names start with this; None: `prob` if any file
    /// does, else `bin`.
    pub prefix: Option<String>,
    /// Worker threads; 0 picks the available parallelism.
    pub threads: usize,
}

impl Default for ScoreOptions {
    fn default() -> Self {
        ScoreOptions {
            threshold: 0.5,
            prefix: None,
            threads: 0,
        }
    }
}

/// What scoring found.
#[derive(Clone, Debug)]
pub struct Score {
    /// Dataset name (its folder's name).
    pub dataset: String,
    /// The prefix the scored files were chosen by.
    pub prefix: String,
    /// Whether any file had that prefix (else every `*.png` was scored).
    pub prefix_matched: bool,
    /// First and last frame of the temporal ROI.
    pub first: u64,
    /// See `first`.
    pub last: u64,
    /// Scored frames.
    pub frames: u64,
    /// Frames of the temporal ROI without a result file.
    pub missing: u64,
    /// The raw counts.
    pub counts: Counts,
    /// The metrics of `counts`.
    pub metrics: Metrics,
}

/// Scores the result maps in `results` against `dataset`.
pub fn score(dataset: &Path, results: &Path, opts: &ScoreOptions) -> Result<Score> {
    let ds = load_dataset(dataset)?;
    let ResultFiles {
        prefix,
        prefix_matched,
        files,
    } = result_files(results, opts.prefix.as_deref())?;
    let files: std::collections::BTreeMap<u64, PathBuf> = files.into_iter().collect();
    let mut jobs = Vec::new();
    let mut missing = 0u64;
    for n in ds.first..=ds.last {
        match files.get(&n) {
            Some(p) => jobs.push((n, p.clone())),
            None => missing += 1,
        }
    }
    let counts = score_frames(&ds, &jobs, opts)?;
    let frames = (ds.last + 1)
        .saturating_sub(ds.first)
        .saturating_sub(missing);
    Ok(Score {
        dataset: ds.name(),
        prefix,
        prefix_matched,
        first: ds.first,
        last: ds.last,
        frames,
        missing,
        metrics: counts.metrics(),
        counts,
    })
}

/// Scores one frame's result file; returns its counts.
pub fn score_frame(
    ds: &Dataset,
    n: u64,
    result: &Path,
    threshold: f64,
    counts: &mut Counts,
) -> Result<()> {
    let gt_path = ds.groundtruth(n);
    let gt = read_gray(&gt_path)?;
    let r = read_gray(result)?;
    if (r.width, r.height) != (gt.width, gt.height) {
        return Err(err(
            result,
            format!(
                "size {}x{} differs from the ground truth's {}x{} ({})",
                r.width,
                r.height,
                gt.width,
                gt.height,
                gt_path.display()
            ),
        ));
    }
    let roi = match &ds.roi {
        Some((w, h, mask)) => {
            if (*w, *h) != (r.width, r.height) {
                return Err(err(
                    result,
                    format!(
                        "size {}x{} differs from ROI.bmp's {w}x{h}",
                        r.width, r.height
                    ),
                ));
            }
            Some(mask.as_slice())
        }
        None => None,
    };
    let name = result
        .file_name()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let graded = name.starts_with("prob") || r.has_more_than_two_values();
    counts
        .add(&r, &gt, roi, threshold, graded)
        .map_err(|reason| err(result, reason))
}

fn score_frames(ds: &Dataset, jobs: &[(u64, PathBuf)], opts: &ScoreOptions) -> Result<Counts> {
    let threads = match opts.threads {
        0 => std::thread::available_parallelism()
            .map_or(1, |n| n.get())
            .min(8),
        t => t,
    }
    .clamp(1, jobs.len().max(1));
    let chunk = jobs.len().div_ceil(threads).max(1);
    let results: Vec<Result<Counts>> = std::thread::scope(|s| {
        let handles: Vec<_> = jobs
            .chunks(chunk)
            .map(|part| {
                s.spawn(move || {
                    let mut c = Counts::default();
                    for (n, p) in part {
                        score_frame(ds, *n, p, opts.threshold, &mut c)?;
                    }
                    Ok(c)
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| {
                h.join()
                    .unwrap_or_else(|_| Err(err(&ds.root, "a scoring thread panicked")))
            })
            .collect()
    });
    let mut total = Counts::default();
    // Chunks are in frame order, so the first error is the earliest frame's.
    for r in results {
        total.merge(&r?).map_err(|reason| err(&ds.root, reason))?;
    }
    Ok(total)
}
