//! `riskseg eval DATASET RESULTS`: CDnet 2014 scores of result maps.

use std::path::{Path, PathBuf};

use crate::eval::{self, Score, ScoreOptions};
use serde_json::json;

use super::{stdout, CliError, CliResult};

/// What `riskseg eval` was asked to do.
#[derive(Clone, Debug)]
pub struct EvalOptions {
    /// CDnet-layout dataset.
    pub dataset: PathBuf,
    /// Folder of result maps.
    pub results: PathBuf,
    /// One JSON object instead of the table.
    pub json: bool,
    /// `prob`, `bin` or another file-name prefix; None: prob if present.
    pub prefix: Option<String>,
    /// Foreground at value ≥ threshold × full scale.
    pub threshold: f64,
    /// Reliability diagram to write.
    pub plot: Option<PathBuf>,
}

/// The JSON object of a score.
pub fn score_json(s: &Score) -> serde_json::Value {
    let c = &s.counts;
    let mut v = json!({
        "dataset": s.dataset,
        "prefix": s.prefix,
        "graded": c.graded.is_some(),
        "first": s.first,
        "last": s.last,
        "frames": s.frames,
        "missing": s.missing,
        "tp": c.tp,
        "fp": c.fp,
        "fn": c.fn_,
        "tn": c.tn,
        "shadow_errors": c.shadow_errors,
    });
    if let (Some(obj), Ok(serde_json::Value::Object(m))) =
        (v.as_object_mut(), serde_json::to_value(s.metrics))
    {
        obj.extend(m);
    }
    v
}

/// The human table of a score.
pub fn score_table(s: &Score) -> String {
    let c = &s.counts;
    let m = &s.metrics;
    let kind = if c.graded.is_some() {
        "graded"
    } else {
        "binary"
    };
    let chosen = if s.prefix_matched {
        format!("{}* maps, {kind}", s.prefix)
    } else {
        format!("all *.png maps (none named {}*), {kind}", s.prefix)
    };
    let mut t = format!(
        "dataset {}: {} scored of {}-{} ({chosen})\n",
        s.dataset,
        stdout::count(s.frames, "frame"),
        s.first,
        s.last
    );
    t += &format!(
        "TP {}  FP {}  FN {}  TN {}  shadow errors {}\n",
        c.tp, c.fp, c.fn_, c.tn, c.shadow_errors
    );
    let mut row = |name: &str, v: f64| t += &format!("  {name:<18}{v:.4}\n");
    row("Recall", m.recall);
    row("Specificity", m.specificity);
    row("FPR", m.fpr);
    row("FNR", m.fnr);
    row("PWC", m.pwc);
    row("Precision", m.precision);
    row("F-measure", m.f_measure);
    if let Some(ap) = m.average_precision {
        row("Average precision", ap);
    }
    if let Some(b) = m.brier {
        row("Brier score", b);
    }
    t
}

fn write_plot(path: &Path, s: &Score) -> CliResult<()> {
    let bytes =
        super::plot::reliability_png(&s.counts.reliability).map_err(|e| CliError::file(path, e))?;
    super::output::write_path_atomic(path, &bytes)
}

/// Runs `riskseg eval`; Ok(false) when frames of the temporal ROI had no
/// result (the scores are still printed, as bgbench does, and the exit
/// status is 1).
pub fn cmd_eval(o: &EvalOptions) -> CliResult<bool> {
    if !(o.threshold.is_finite()) {
        return Err(CliError(format!(
            "--threshold {} is not a number",
            o.threshold
        )));
    }
    let s = eval::score(
        &o.dataset,
        &o.results,
        &ScoreOptions {
            threshold: o.threshold,
            prefix: o.prefix.clone(),
            threads: 0,
        },
    )?;
    if s.frames == 0 {
        return Err(CliError::file(
            &o.results,
            format!(
                "no result maps ({}NNNNNN.png) for frames {}-{} of the temporal ROI",
                s.prefix, s.first, s.last
            ),
        ));
    }
    if let Some(p) = &o.plot {
        write_plot(p, &s)?;
    }
    if o.json {
        stdout::println(&score_json(&s).to_string())?;
    } else {
        stdout::print(&score_table(&s))?;
    }
    if s.missing > 0 {
        let verb = if s.missing == 1 { "has" } else { "have" };
        stdout::warn(&format!(
            "{} of the temporal ROI {verb} no result",
            stdout::count(s.missing, "frame")
        ));
    }
    Ok(s.missing == 0)
}
