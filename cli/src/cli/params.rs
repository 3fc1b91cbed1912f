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

/// The error, with the list of valid names where it lacks one.
fn with_names(e: riskseg::Error) -> String {
    match e {
        riskseg::Error::UnknownParam { .. } => e.to_string(),
        other => format!("{other}; valid names: {}", PARAM_NAMES.join(", ")),
    }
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
        params
            .set(name, &text)
            .map_err(|e| CliError::file(path, e))?;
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
    params
        .set(name.trim(), value.trim())
        .map_err(|e| CliError(format!("--set {spec}: {}", with_names(e))))
}

/// The defaults, then `config`, then each `--set`, validated as a whole.
pub fn load(config: Option<&Path>, sets: &[String]) -> CliResult<Params> {
    load_onto(Params::default(), config, sets)
}

/// `base` (the defaults, or a model file's parameters), then `config`, then
/// each `--set`, validated as a whole.
pub fn load_onto(base: Params, config: Option<&Path>, sets: &[String]) -> CliResult<Params> {
    let mut params = base;
    if let Some(path) = config {
        let text = std::fs::read_to_string(path)
            .map_err(|e| CliError::file(path, format!("cannot read config: {e}")))?;
        apply_config_text(&mut params, &text, path)?;
    }
    for spec in sets {
        apply_set(&mut params, spec)?;
    }
    params
        .validate()
        .map_err(|e| CliError(format!("{e}; valid names: {}", PARAM_NAMES.join(", "))))?;
    Ok(params)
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
