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

mod metrics;
mod read;
mod reliability;
mod score;

use std::fmt;
use std::path::{Path, PathBuf};

// The module's items at their old paths (`eval::NAME`), used or not.
#[allow(unused_imports)]
pub use metrics::{average_precision, brier, Counts, Histogram, Metrics};
#[allow(unused_imports)]
pub use read::{
    load_dataset, read_gray, result_files, result_frame_number, Dataset, GrayMap, ResultFiles,
};
pub use reliability::ReliabilityBin;
#[allow(unused_imports)]
pub use score::{score, score_frame, Score, ScoreOptions};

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
