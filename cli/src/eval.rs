//! Scoring result maps against CDnet-layout ground truth, with the CDnet
//! 2014 comparator's rules as `../shared/tools/bgbench.py score` applies
//! them (pure Rust, no GPU).
//!
//! A CDnet-layout folder holds `input/in*` frames, `groundtruth/gtNNNNNN.png`,
//! an optional `ROI.bmp` and an optional `temporalROI.txt` ("first last",
//! 1-based, inclusive). Ground-truth codes: 0 static, 50 shadow, 85 outside
//! the ROI, 170 unknown, 255 motion.
//!
//! The rules, each as bgbench has it:
//! - Frames: `first..=last` from `temporalROI.txt`, else `1..=` the number of
//!   `input/in*` entries (at least one must exist). A reversed range
//!   (first > last) is an error.
//! - Result files: the `*.png` (not hidden) in the results folder whose
//!   names start with the prefix, or every `*.png` if none does; a file's
//!   frame number is the last six digits of the last digit run of its name
//!   when that run has at least six digits (files without one are ignored;
//!   of two files with the same number the later in name order wins).
//! - Images read as bgbench's OpenCV does: the first channel in BGR order
//!   (the blue of colour images, the gray of gray ones), at 8 or 16 bits.
//! - A pixel is scored when its ground truth is not 170 or 85 and it lies
//!   where `ROI.bmp` (first channel) is non-zero. It is positive when its
//!   ground truth is 255 (shadow, 50, counts as negative); the result says
//!   foreground when `value / full_scale >= threshold` (0.5: 128 and up in
//!   8-bit maps, so 255 in bin files).
//! - Graded maps (names starting with `prob`, or more than two distinct
//!   values) also go into per-level histograms, from which come the average
//!   precision (the sum over distinct levels, high to low, of the recall
//!   step times the precision at that level) and the Brier score.
//! - Metrics use ε = 1e-5 as the official comparator does.
//!
//! Two deliberate differences, both where bgbench would crash or misread:
//! a map whose size differs from the ROI's is an error, and graded maps of
//! mixed bit depths are an error.

use std::fmt;
use std::path::{Path, PathBuf};

use serde::Serialize;

/// The comparator's ε, added to every denominator.
pub const EPS: f64 = 1e-5;
/// Ground truth: shadow.
pub const GT_SHADOW: u16 = 50;
/// Ground truth: outside the region of interest.
pub const GT_OUTSIDE: u16 = 85;
/// Ground truth: unknown (motion boundary).
pub const GT_UNKNOWN: u16 = 170;
/// Ground truth: motion (an obstacle).
pub const GT_MOTION: u16 = 255;
/// Number of bins of the reliability diagram.
pub const RELIABILITY_BINS: usize = 10;

/// A scoring failure: the file at fault and why.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct EvalError {
    /// The file or folder at fault.
    pub path: PathBuf,
    /// What is wrong with it.
    pub reason: String,
}

impl fmt::Display for EvalError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.path.display(), self.reason)
    }
}

impl std::error::Error for EvalError {}

fn err(path: &Path, reason: impl Into<String>) -> EvalError {
    EvalError {
        path: path.to_path_buf(),
        reason: reason.into(),
    }
}

/// `Result` with [`EvalError`].
pub type Result<T, E = EvalError> = std::result::Result<T, E>;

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

/// Per-level counts of scored pixels of graded maps.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Histogram {
    /// 256 or 65536.
    pub levels: u32,
    /// Positive (ground truth 255) pixels per level.
    pub pos: Vec<u64>,
    /// Negative pixels per level.
    pub neg: Vec<u64>,
}

impl Histogram {
    fn new(levels: u32) -> Self {
        Histogram {
            levels,
            pos: vec![0; levels as usize],
            neg: vec![0; levels as usize],
        }
    }
}

/// One bin of a reliability diagram.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct ReliabilityBin {
    /// Scored pixels whose predicted p falls in the bin.
    pub count: u64,
    /// How many of them are positive.
    pub positives: u64,
    /// Sum of their predicted p.
    pub sum_p: f64,
}

impl ReliabilityBin {
    /// Mean predicted p, None for an empty bin.
    pub fn mean_predicted(&self) -> Option<f64> {
        (self.count > 0).then(|| self.sum_p / self.count as f64)
    }

    /// Observed frequency of positives, None for an empty bin.
    pub fn observed(&self) -> Option<f64> {
        (self.count > 0).then(|| self.positives as f64 / self.count as f64)
    }
}

/// Confusion counts, graded-map histograms and reliability bins.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Counts {
    /// True positives.
    pub tp: u64,
    /// False positives.
    pub fp: u64,
    /// False negatives.
    pub fn_: u64,
    /// True negatives.
    pub tn: u64,
    /// Foreground results on shadow ground truth.
    pub shadow_errors: u64,
    /// Histograms of graded maps, once one was added.
    pub graded: Option<Histogram>,
    /// Reliability bins over every scored pixel: predicted p =
    /// value / full scale, in [`RELIABILITY_BINS`] equal bins.
    pub reliability: [ReliabilityBin; RELIABILITY_BINS],
}

/// The CDnet metrics, plus AP and Brier score for graded maps.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Metrics {
    /// TP / (TP + FN + ε).
    pub recall: f64,
    /// TN / (TN + FP + ε).
    pub specificity: f64,
    /// FP / (FP + TN + ε).
    pub fpr: f64,
    /// FN / (TP + FN + ε).
    pub fnr: f64,
    /// Percentage of wrong classifications, 100 (FN + FP) / (all + ε).
    pub pwc: f64,
    /// TP / (TP + FP + ε).
    pub precision: f64,
    /// 2 P R / (P + R + ε).
    pub f_measure: f64,
    /// Average precision over the distinct levels (graded maps only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub average_precision: Option<f64>,
    /// Mean squared error of p against the 0/1 truth (graded maps only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub brier: Option<f64>,
}

impl Counts {
    /// Adds one frame. `roi` (row-major, the map's size) restricts the
    /// scored pixels; `graded` adds the map to the histograms.
    pub fn add(
        &mut self,
        result: &GrayMap,
        gt: &GrayMap,
        roi: Option<&[bool]>,
        threshold: f64,
        graded: bool,
    ) -> std::result::Result<(), String> {
        if (result.width, result.height) != (gt.width, gt.height) {
            return Err(format!(
                "size {}x{} differs from the ground truth's {}x{}",
                result.width, result.height, gt.width, gt.height
            ));
        }
        let n = result.data.len();
        if gt.data.len() != n || roi.is_some_and(|r| r.len() != n) {
            return Err("size differs from ROI.bmp's".to_string());
        }
        if graded {
            match &self.graded {
                None => self.graded = Some(Histogram::new(result.levels)),
                Some(h) if h.levels != result.levels => {
                    return Err(format!(
                        "a {}-bit graded map among {}-bit ones",
                        bits(result.levels),
                        bits(h.levels)
                    ))
                }
                Some(_) => {}
            }
        }
        let scale = result.full_scale();
        let mut hist = if graded { self.graded.as_mut() } else { None };
        for i in 0..n {
            let g = gt.data[i];
            if g == GT_UNKNOWN || g == GT_OUTSIDE || roi.is_some_and(|r| !r[i]) {
                continue;
            }
            let v = result.data[i];
            let p = f64::from(v) / scale;
            let fg = p >= threshold;
            let pos = g == GT_MOTION;
            match (fg, pos) {
                (true, true) => self.tp += 1,
                (true, false) => self.fp += 1,
                (false, true) => self.fn_ += 1,
                (false, false) => self.tn += 1,
            }
            if fg && g == GT_SHADOW {
                self.shadow_errors += 1;
            }
            if let Some(h) = hist.as_deref_mut() {
                if pos {
                    h.pos[usize::from(v)] += 1;
                } else {
                    h.neg[usize::from(v)] += 1;
                }
            }
            let bin = &mut self.reliability
                [((p * RELIABILITY_BINS as f64) as usize).min(RELIABILITY_BINS - 1)];
            bin.count += 1;
            bin.positives += u64::from(pos);
            bin.sum_p += p;
        }
        Ok(())
    }

    /// Adds another set of counts (from another thread's frames).
    pub fn merge(&mut self, other: &Counts) -> std::result::Result<(), String> {
        self.tp += other.tp;
        self.fp += other.fp;
        self.fn_ += other.fn_;
        self.tn += other.tn;
        self.shadow_errors += other.shadow_errors;
        for (a, b) in self.reliability.iter_mut().zip(&other.reliability) {
            a.count += b.count;
            a.positives += b.positives;
            a.sum_p += b.sum_p;
        }
        match (&mut self.graded, &other.graded) {
            (_, None) => {}
            (None, Some(h)) => self.graded = Some(h.clone()),
            (Some(a), Some(b)) if a.levels == b.levels => {
                for (x, y) in a.pos.iter_mut().zip(&b.pos) {
                    *x += y;
                }
                for (x, y) in a.neg.iter_mut().zip(&b.neg) {
                    *x += y;
                }
            }
            (Some(a), Some(b)) => {
                return Err(format!(
                    "{}-bit and {}-bit graded maps mixed",
                    bits(a.levels),
                    bits(b.levels)
                ))
            }
        }
        Ok(())
    }

    /// The metrics, computed exactly as bgbench does.
    pub fn metrics(&self) -> Metrics {
        let (tp, fp, fn_, tn) = (
            self.tp as f64,
            self.fp as f64,
            self.fn_ as f64,
            self.tn as f64,
        );
        let recall = tp / ((self.tp + self.fn_) as f64 + EPS);
        let precision = tp / ((self.tp + self.fp) as f64 + EPS);
        let (average_precision, brier) = match &self.graded {
            Some(h) => (Some(average_precision(&h.pos, &h.neg)), Some(brier(h))),
            None => (None, None),
        };
        Metrics {
            recall,
            specificity: tn / ((self.tn + self.fp) as f64 + EPS),
            fpr: fp / ((self.fp + self.tn) as f64 + EPS),
            fnr: fn_ / ((self.tp + self.fn_) as f64 + EPS),
            pwc: 100.0 * ((self.fn_ + self.fp) as f64)
                / ((self.tp + self.fn_ + self.fp + self.tn) as f64 + EPS),
            precision,
            f_measure: 2.0 * precision * recall / (precision + recall + EPS),
            average_precision,
            brier,
        }
    }
}

fn bits(levels: u32) -> u32 {
    if levels > 256 {
        16
    } else {
        8
    }
}

/// Average precision from per-level positive and negative counts (index =
/// level, low to high): the sum over levels from high to low of the recall
/// step at that level times the precision of thresholding there.
pub fn average_precision(pos: &[u64], neg: &[u64]) -> f64 {
    let total: u64 = pos.iter().sum();
    if total == 0 {
        return 0.0;
    }
    let (mut tp, mut fp, mut ap) = (0u64, 0u64, 0.0f64);
    for (&p, &n) in pos.iter().zip(neg).rev() {
        tp += p;
        fp += n;
        let precision = tp as f64 / (tp + fp).max(1) as f64;
        ap += precision * (p as f64 / total as f64);
    }
    ap
}

/// Brier score: mean over histogrammed pixels of (p − truth)², p = level /
/// (levels − 1).
pub fn brier(h: &Histogram) -> f64 {
    let full = f64::from(h.levels - 1);
    let (mut s_pos, mut s_neg, mut n) = (0.0f64, 0.0f64, 0u64);
    for (l, (&p, &q)) in h.pos.iter().zip(&h.neg).enumerate() {
        let v = l as f64 / full;
        s_pos += p as f64 * (v - 1.0) * (v - 1.0);
        s_neg += q as f64 * v * v;
        n += p + q;
    }
    (s_pos + s_neg) / n.max(1) as f64
}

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
    fn average_precision_of_a_perfect_ranking_is_one() {
        let mut pos = vec![0u64; 256];
        let mut neg = vec![0u64; 256];
        pos[255] = 10;
        neg[0] = 5;
        assert!((average_precision(&pos, &neg) - 1.0).abs() < 1e-12);
        neg[255] = 10;
        assert!((average_precision(&pos, &neg) - 0.5).abs() < 1e-12);
        assert_eq!(average_precision(&[0; 4], &[1; 4]), 0.0);
    }

    #[test]
    fn counts_follow_the_cdnet_rules() {
        let gt = GrayMap {
            width: 6,
            height: 1,
            levels: 256,
            data: vec![255, 255, 0, 50, 170, 85],
        };
        let r = GrayMap {
            width: 6,
            height: 1,
            levels: 256,
            data: vec![255, 0, 128, 200, 255, 255],
        };
        let mut c = Counts::default();
        c.add(&r, &gt, None, 0.5, true).unwrap();
        assert_eq!((c.tp, c.fp, c.fn_, c.tn, c.shadow_errors), (1, 2, 1, 0, 1));
        let h = c.graded.as_ref().unwrap();
        assert_eq!(h.pos[255] + h.pos[0], 2);
        assert_eq!(h.neg[128] + h.neg[200], 2);
        let roi = [true, true, false, false, true, true];
        let mut c2 = Counts::default();
        c2.add(&r, &gt, Some(&roi), 0.5, false).unwrap();
        assert_eq!((c2.tp, c2.fp, c2.fn_, c2.tn), (1, 0, 1, 0));
        assert!(c2.graded.is_none());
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
