//! The reliability diagram's bins.

use serde::Serialize;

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
