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

/// Bits per sample of a map, from its header (None when unreadable:
/// scoring reports that, if the map is scored).
fn map_bits(path: &Path) -> Option<u32> {
    use image::ColorType as C;
    let decoder = image::ImageReader::open(path)
        .ok()?
        .with_guessed_format()
        .ok()?
        .into_decoder()
        .ok()?;
    Some(match image::ImageDecoder::color_type(&decoder) {
        C::L16 | C::La16 | C::Rgb16 | C::Rgba16 => 16,
        _ => 8,
    })
}

fn file_name(p: &Path) -> String {
    p.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default()
}

/// The checks before scoring: the options, the dataset's frame range, and
/// that RESULTS holds one run's maps of the chosen kind.
fn check_inputs(o: &EvalOptions) -> CliResult<()> {
    if !(o.threshold.is_finite() && o.threshold > 0.0 && o.threshold <= 1.0) {
        return Err(CliError(format!(
            "--threshold {}: must be in (0, 1] (a pixel is foreground where its value is at \
             least threshold x full scale)",
            o.threshold
        )));
    }
    if let Some(p) = &o.prefix {
        if p != "prob" && p != "bin" {
            return Err(CliError(format!(
                "--prefix `{p}`: must be prob or bin (the maps `riskseg run` writes, \
                 probNNNNNN.png and binNNNNNN.png)"
            )));
        }
    }
    if let Some(p) = &o.plot {
        super::plot::check_png_name(p)?;
    }
    let ds = eval::load_dataset(&o.dataset)?;
    if !ds.temporal_roi {
        stdout::warn(&format!(
            "{}: missing; scoring every frame of the dataset, frames {}-{} (one per \
             input/in* file)",
            o.dataset.join("temporalROI.txt").display(),
            ds.first,
            ds.last
        ));
    }
    let found = eval::result_files(&o.results, o.prefix.as_deref())?;
    if !found.prefix_matched {
        match &o.prefix {
            Some(p) => {
                let other = if p == "prob" { "bin" } else { "prob" };
                let has_other = eval::result_files(&o.results, Some(other))?.prefix_matched;
                let hint = if has_other {
                    format!("it holds {other} maps: use --prefix {other}")
                } else {
                    "is it the folder `riskseg run --out` wrote?".to_string()
                };
                return Err(CliError::file(
                    &o.results,
                    format!("no {p} maps ({p}NNNNNN.png) in this folder; {hint}"),
                ));
            }
            None => stdout::warn(&format!(
                "{}: no prob or bin maps; scoring every *.png in it, as bgbench does",
                o.results.display()
            )),
        }
    }
    // One run's maps: one bit depth.
    let mut first_of: [Option<&Path>; 2] = [None, None];
    for (_, p) in &found.files {
        if let Some(bits) = map_bits(p) {
            let slot = usize::from(bits == 16);
            first_of[slot].get_or_insert(p.as_path());
        }
    }
    if let [Some(a), Some(b)] = first_of {
        return Err(CliError::file(
            &o.results,
            format!(
                "holds 8-bit and 16-bit {} maps ({} is 8-bit, {} 16-bit): the maps of two runs \
                 (--prob-format u8 and u16); score one run's: rerun into an empty folder or \
                 with --clean",
                found.prefix,
                file_name(a),
                file_name(b)
            ),
        ));
    }
    // Maps of frames the dataset has no ground truth for.
    let foreign: Vec<String> = found
        .files
        .iter()
        .filter(|(n, _)| !ds.groundtruth(*n).exists())
        .map(|(_, p)| file_name(p))
        .collect();
    if !foreign.is_empty() {
        let shown: Vec<&str> = foreign.iter().take(3).map(String::as_str).collect();
        stdout::warn(&format!(
            "{}: {} of frames that {} has no ground truth for ({}{}); they are not scored: \
             are they from another run or another dataset?",
            o.results.display(),
            stdout::count(foreign.len() as u64, "map"),
            o.dataset.display(),
            shown.join(", "),
            if foreign.len() > shown.len() {
                ", ..."
            } else {
                ""
            }
        ));
    }
    Ok(())
}

/// Runs `riskseg eval`; Ok(false) when frames of the temporal ROI had no
/// result (the scores are still printed, as bgbench does, and the exit
/// status is 1).
pub fn cmd_eval(o: &EvalOptions) -> CliResult<bool> {
    check_inputs(o)?;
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
