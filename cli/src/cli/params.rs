//! Parameters from the defaults, a TOML config file and `--set` options.

use std::path::Path;

use riskseg::{Params, PARAM_NAMES};

use super::{CliError, CliResult};

/// The line (1-based) of a byte offset in `text`.
fn line_of(text: &str, offset: usize) -> usize {
    text.as_bytes()[..offset.min(text.len())]
        .iter()
        .filter(|&&b| b == b'\n')
        .count()
        + 1
}

/// The parameters that take whole numbers (`u32`).
pub const INTEGER_PARAMS: [&str; 3] = ["k", "k_max", "bootstrap_frames"];

/// The text `Params::set` gets for `name`: for an integer parameter, an
/// integral number written as a float (`5.0`, `5e0`) becomes `5`, as in a
/// TOML file, and a number that is negative, too large or not whole is an
/// error that says so. Anything else is passed on as it is.
pub fn value_text(name: &str, value: &str) -> Result<String, String> {
    let v = value.trim();
    if !INTEGER_PARAMS.contains(&name) || v.parse::<u32>().is_ok() {
        return Ok(v.to_string());
    }
    let max = u32::MAX;
    let bad = |why: String| Err(format!("invalid parameter `{name}`: `{v}` {why}"));
    if let Ok(i) = v.parse::<i128>() {
        return if i < 0 {
            bad("is negative; it counts, so it is at least 0".into())
        } else {
            bad(format!("is too large; at most {max}"))
        };
    }
    match v.parse::<f64>() {
        Ok(f) if f.is_finite() && f.fract() == 0.0 => {
            if f < 0.0 {
                bad("is negative; it counts, so it is at least 0".into())
            } else if f > f64::from(max) {
                bad(format!("is too large; at most {max}"))
            } else {
                Ok(format!("{}", f as u64))
            }
        }
        Ok(f) if f.is_finite() => bad("is not an integer; it takes whole numbers".into()),
        // Not a number: the library's own message.
        _ => Ok(v.to_string()),
    }
}

/// Sets one parameter; the error as text (valid names listed only for an
/// unknown name).
fn set_one(params: &mut Params, name: &str, value: &str) -> Result<(), String> {
    let text = value_text(name, value)?;
    params.set(name, &text).map_err(|e| e.to_string())
}

/// Applies a flat TOML table of `name = value` to `params`.
pub fn apply_config_text(params: &mut Params, text: &str, path: &Path) -> CliResult<()> {
    let table: toml::Table = toml::from_str(text).map_err(|e| {
        let at = e
            .span()
            .map(|s| format!(" (line {})", line_of(text, s.start)))
            .unwrap_or_default();
        CliError::file(path, format!("not valid TOML{at}: {}", e.message()))
    })?;
    for (name, value) in &table {
        let text = match value {
            toml::Value::Integer(i) => i.to_string(),
            toml::Value::Float(f) => f.to_string(),
            toml::Value::String(s) => s.clone(),
            other => {
                return Err(CliError::file(
                    path,
                    format!(
                        "`{name}`: a value of type {} is not accepted; the config is a flat \
                         table of name = number or string; valid names: {}",
                        other.type_str(),
                        PARAM_NAMES.join(", ")
                    ),
                ))
            }
        };
        set_one(params, name, &text).map_err(|e| CliError::file(path, e))?;
    }
    Ok(())
}

/// Applies one `--set NAME=VALUE`.
pub fn apply_set(params: &mut Params, spec: &str) -> CliResult<()> {
    let Some((name, value)) = spec.split_once('=') else {
        return Err(CliError(format!(
            "--set `{spec}`: expected NAME=VALUE; valid names: {}",
            PARAM_NAMES.join(", ")
        )));
    };
    set_one(params, name.trim(), value).map_err(|e| CliError(format!("--set {spec}: {e}")))
}

/// The defaults, then `config`, then each `--set`, validated as a whole.
pub fn load(config: Option<&Path>, sets: &[String]) -> CliResult<Params> {
    load_onto(Params::default(), config, sets)
}

/// `base` (the defaults, or a model file's parameters), then `config`, then
/// each `--set`, validated as a whole.
pub fn load_onto(base: Params, config: Option<&Path>, sets: &[String]) -> CliResult<Params> {
    let mut params = base;
    // Which source set each parameter last, to name it in a range error.
    let mut source: std::collections::HashMap<String, String> = Default::default();
    if let Some(path) = config {
        let text = std::fs::read_to_string(path)
            .map_err(|e| CliError::file(path, format!("cannot read config: {e}")))?;
        apply_config_text(&mut params, &text, path)?;
        if let Ok(table) = toml::from_str::<toml::Table>(&text) {
            for name in table.keys() {
                source.insert(name.clone(), path.display().to_string());
            }
        }
    }
    for spec in sets {
        apply_set(&mut params, spec)?;
        if let Some((name, _)) = spec.split_once('=') {
            source.insert(name.trim().to_string(), format!("--set {spec}"));
        }
    }
    params.validate().map_err(|e| {
        let field = match &e {
            riskseg::Error::InvalidParam { field, .. } => Some(*field),
            _ => None,
        };
        match field.and_then(|f| source.get(f)) {
            Some(src) => CliError(format!("{src}: {e}")),
            None => CliError(e.to_string()),
        }
    })?;
    Ok(params)
}

/// Each parameter's valid values and meaning (docs/algorithm.md §6), in
/// [`PARAM_NAMES`] order.
pub const PARAM_HELP: [(&str, &str, &str); 19] = [
    ("k", "1..=16", "prototypes per pixel"),
    ("beta", "[0, 1]", "learning rate"),
    (
        "theta_act",
        "(0, 1]",
        "a pixel's net is active when its best activation reaches this (gates replacement)",
    ),
    (
        "w_init",
        "[0, 1]",
        "weight of a prototype created after the bootstrap",
    ),
    (
        "k_max",
        "0..=1000",
        "annealing steps (spatial coherence); 0 turns it off",
    ),
    (
        "w_stat",
        "(0, 1e6]",
        "weight of the statistical energy term",
    ),
    ("w_spat", "[0, 1e6]", "weight of the spatial energy term"),
    (
        "theta_edge",
        "[0, 1]",
        "edge threshold on the normalized gradient (edges break coherence)",
    ),
    ("t0", "(0, 1]", "start temperature of the annealing"),
    ("sigma", "(0, 255]", "Parzen window width, in color levels"),
    (
        "novelty",
        "(0, 1e6]",
        "novelty mass c in p(b) = sum(w act) / (sum(act) + c)",
    ),
    (
        "theta_replace",
        "[0, 1]",
        "conditional replacement needs p(background) above this",
    ),
    (
        "bootstrap_frames",
        "0..=4294967295",
        "frames learned traditionally at the start",
    ),
    (
        "bootstrap_weight",
        "[0, 1]",
        "weight of prototypes created during the bootstrap",
    ),
    (
        "criterion",
        "paper_eq3, least_background",
        "which prototype a full net evicts",
    ),
    (
        "learning",
        "conditional, traditional",
        "conditional (paper eq. 9) or traditional (eq. 2) learning",
    ),
    (
        "new_weight",
        "posterior, w_init",
        "weight of a prototype created after the bootstrap: max(w_init, p(b)) or w_init",
    ),
    (
        "calibration_a",
        "(0, 100]",
        "slope of the output calibration sigmoid(a logit(p) + b); a = 1, b = 0 is off",
    ),
    (
        "calibration_b",
        "[-20, 20]",
        "offset of the output calibration",
    ),
];

/// `riskseg params`: every parameter with its default, valid values and
/// meaning; with `toml`, the defaults as a config file.
pub fn cmd_params(toml: bool) -> CliResult<()> {
    let defaults = Params::default().entries();
    let mut text = String::new();
    if toml {
        text += "# riskseg parameters, the defaults (riskseg params --toml); use with --config\n";
        for ((name, value), (_, range, meaning)) in defaults.iter().zip(PARAM_HELP) {
            let v = if value.parse::<f64>().is_ok() {
                value.clone()
            } else {
                format!("\"{value}\"")
            };
            text += &format!("{name} = {v}  # {range}: {meaning}\n");
        }
    } else {
        text += &format!(
            "{:<17} {:<17} {:<29} meaning\n",
            "name", "default", "valid values"
        );
        for ((name, value), (_, range, meaning)) in defaults.iter().zip(PARAM_HELP) {
            text += &format!("{name:<17} {value:<17} {range:<29} {meaning}\n");
        }
        text += "\nSet them with --set NAME=VALUE (repeatable) or a --config FILE.toml of \
                 `name = value` lines (`riskseg params --toml` prints the defaults as one); \
                 docs/algorithm.md section 6 gives each one's source.\n";
    }
    super::stdout::print(&text)
}

/// The parameters as a JSON object: numbers as numbers, the rest as text.
pub fn to_json(params: &Params) -> serde_json::Value {
    let map: serde_json::Map<String, serde_json::Value> = params
        .entries()
        .into_iter()
        .map(|(name, text)| {
            let v = if let Ok(i) = text.parse::<i64>() {
                serde_json::Value::from(i)
            } else if let Some(n) = text
                .parse::<f64>()
                .ok()
                .filter(|f| f.is_finite())
                .and_then(serde_json::Number::from_f64)
            {
                serde_json::Value::Number(n)
            } else {
                serde_json::Value::String(text)
            };
            (name.to_string(), v)
        })
        .collect();
    serde_json::Value::Object(map)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn config_then_set() {
        let mut p = Params::default();
        apply_config_text(
            &mut p,
            "sigma = 10\nbeta = 0.05\nlearning = \"traditional\"\n",
            Path::new("c.toml"),
        )
        .unwrap();
        assert_eq!(p.sigma, 10.0);
        assert_eq!(p.beta, 0.05);
        assert_eq!(p.learning, riskseg::Learning::Traditional);
        apply_set(&mut p, "sigma=20").unwrap();
        assert_eq!(p.sigma, 20.0);
    }

    #[test]
    fn errors_name_the_source() {
        let mut p = Params::default();
        let e = apply_config_text(&mut p, "nope = 1\n", Path::new("c.toml")).unwrap_err();
        assert!(e.0.starts_with("c.toml: unknown parameter `nope`"), "{e}");
        assert!(e.0.contains("sigma"), "{e}");
        let e = apply_config_text(&mut p, "sigma = [1]\n", Path::new("c.toml")).unwrap_err();
        assert!(e.0.contains("`sigma`: a value of type array"), "{e}");
        let e = apply_config_text(&mut p, "sigma = = 1\n", Path::new("c.toml")).unwrap_err();
        assert!(e.0.contains("line 1"), "{e}");
        let e = apply_set(&mut p, "sigma").unwrap_err();
        assert!(e.0.contains("NAME=VALUE"), "{e}");
        assert!(load(None, &["sigma=300".into()])
            .unwrap_err()
            .0
            .contains("sigma"));
    }

    #[test]
    fn help_covers_every_parameter_and_its_range() {
        for (name, (help, range, _)) in PARAM_NAMES.iter().zip(PARAM_HELP) {
            assert_eq!(*name, help);
            // The ends of a numeric range: inside valid, just outside not.
            let ends = range
                .trim_matches(|c| "[()]".contains(c))
                .split([',', '='])
                .map(|s| s.trim().trim_end_matches('.').trim_end_matches('.'))
                .filter_map(|s| s.parse::<f64>().ok())
                .collect::<Vec<_>>();
            if let [lo, hi] = ends[..] {
                let ok = |v: f64| {
                    let mut p = Params::default();
                    p.set(name, &format!("{v}")).is_ok() && p.validate().is_ok()
                };
                assert!(ok(hi), "{name} at {hi}");
                assert!(!ok(hi * 1.5 + 1.0), "{name} above {hi}");
                let lo_in = !range.starts_with('(');
                assert_eq!(ok(lo), lo_in, "{name} at {lo}");
            }
        }
    }

    #[test]
    fn integer_values() {
        assert_eq!(value_text("k", "5.0"), Ok("5".into()));
        assert_eq!(value_text("k", " 7 "), Ok("7".into()));
        assert_eq!(value_text("sigma", "5.0"), Ok("5.0".into()));
        assert!(value_text("k", "5.5").is_err_and(|e| e.contains("not an integer")));
        assert!(value_text("bootstrap_frames", "4294967296")
            .is_err_and(|e| e.contains("too large; at most 4294967295")));
        assert!(value_text("k_max", "-1").is_err_and(|e| e.contains("negative")));
        assert_eq!(value_text("k", "abc"), Ok("abc".into()));
    }

    #[test]
    fn params_json_round_trips_through_config() {
        let p = Params::default();
        let json = to_json(&p);
        let obj = json.as_object().unwrap();
        assert_eq!(obj.len(), PARAM_NAMES.len());
        let mut text = String::new();
        for (k, v) in obj {
            text += &format!("{k} = {v}\n");
        }
        let mut q = Params {
            k: 3,
            ..Params::default()
        };
        apply_config_text(&mut q, &text, Path::new("x.toml")).unwrap();
        assert_eq!(p, q);
    }
}
