//! Confusion counts, graded-map histograms and the metrics from them.

use serde::Serialize;

use super::{
    GrayMap, ReliabilityBin, EPS, GT_MOTION, GT_OUTSIDE, GT_SHADOW, GT_UNKNOWN, RELIABILITY_BINS,
};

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

#[cfg(test)]
mod tests {
    use super::*;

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
}
