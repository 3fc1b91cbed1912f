//! The inputs of `riskseg run`: one INPUT, or several `--camera [NAME=]DIR`,
//! their names (the output subfolders) and which model file each loads
//! and saves.

use std::path::{Path, PathBuf};

use super::{CliError, CliResult};

/// One `--camera` as given.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct CameraSpec {
    /// NAME of `NAME=DIR`, else None (the folder's own name).
    pub name: Option<String>,
    /// The frame folder or CDnet-layout dataset.
    pub dir: PathBuf,
}

/// Parses `DIR` or `NAME=DIR`: a value that is an existing folder is a
/// DIR even if it holds `=`; else text before the first `=` (without a
/// path separator) is the NAME.
pub fn parse_camera(s: &str) -> Result<CameraSpec, String> {
    if s.is_empty() {
        return Err("expected DIR or NAME=DIR".into());
    }
    if Path::new(s).is_dir() {
        return Ok(CameraSpec {
            name: None,
            dir: PathBuf::from(s),
        });
    }
    match s.split_once('=') {
        Some((name, dir)) if !name.contains(['/', '\\']) => {
            if dir.is_empty() {
                return Err(format!("`{s}`: no folder after `{name}=`"));
            }
            Ok(CameraSpec {
                name: Some(name.to_string()),
                dir: PathBuf::from(dir),
            })
        }
        _ => Ok(CameraSpec {
            name: None,
            dir: PathBuf::from(s),
        }),
    }
}

/// The name a folder gives a camera: its last component (of its absolute
/// form for `.` and the like).
pub fn folder_name(dir: &Path) -> Option<String> {
    let own = dir
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .filter(|n| n != "." && n != "..");
    own.or_else(|| {
        std::fs::canonicalize(dir)
            .ok()?
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
    })
}

/// Checks that `name` can be a folder of OUT of its own.
pub fn check_name(name: &str) -> Result<(), String> {
    if name.is_empty() {
        return Err("a camera name is empty".into());
    }
    if name == "." || name == ".." || name.starts_with('.') {
        return Err(format!("camera name `{name}` may not start with a dot"));
    }
    if name.contains(['/', '\\', '\0']) {
        return Err(format!(
            "camera name `{name}` may not hold a path separator"
        ));
    }
    if name == "summary.json" {
        return Err("camera name `summary.json` is taken by the run's summary".into());
    }
    Ok(())
}

/// The cameras' names, in order: given, else their folders' own; unique.
pub fn camera_names(specs: &[CameraSpec]) -> CliResult<Vec<String>> {
    let mut names: Vec<String> = Vec::with_capacity(specs.len());
    for (i, spec) in specs.iter().enumerate() {
        let name = match &spec.name {
            Some(n) => n.clone(),
            None => folder_name(&spec.dir).ok_or_else(|| {
                CliError::file(
                    &spec.dir,
                    "this folder has no name to give its camera; use --camera NAME=DIR",
                )
            })?,
        };
        check_name(&name).map_err(|e| CliError(format!("--camera {}: {e}", spec.dir.display())))?;
        if let Some(j) = names.iter().position(|n| *n == name) {
            return Err(CliError(format!(
                "two cameras are named `{name}` ({} and {}); their outputs would share \
                 OUT/{name}: name them with --camera NAME=DIR",
                specs[j].dir.display(),
                specs[i].dir.display()
            )));
        }
        names.push(name);
    }
    Ok(names)
}

/// Assigns `--load-model` / `--save-model` values (`flag`) to the inputs:
/// with one input, `FILE`; with cameras, `NAME=FILE` for a camera NAME
/// (a lone camera also takes a plain `FILE`). Returns one entry per name.
pub fn assign_models(
    flag: &str,
    values: &[String],
    names: &[String],
    cameras: bool,
) -> CliResult<Vec<Option<PathBuf>>> {
    let mut out: Vec<Option<PathBuf>> = vec![None; names.len()];
    for v in values {
        let named = if cameras {
            v.split_once('=')
                .and_then(|(n, f)| names.iter().position(|m| m == n).map(|i| (i, f)))
        } else {
            None
        };
        let (i, file) = match named {
            Some((i, f)) => (i, f),
            None if names.len() == 1 => (0, v.as_str()),
            None => {
                return Err(CliError(format!(
                    "{flag} {v}: with several cameras give NAME=FILE, NAME one of: {}",
                    names.join(", ")
                )))
            }
        };
        if file.is_empty() {
            return Err(CliError(format!("{flag} {v}: no file name")));
        }
        if out[i].is_some() {
            let whose = if cameras {
                format!("camera `{}`", names[i])
            } else {
                "the input".into()
            };
            return Err(CliError(format!("{flag} is given twice for {whose}")));
        }
        out[i] = Some(PathBuf::from(file));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(name: Option<&str>, dir: &str) -> CameraSpec {
        CameraSpec {
            name: name.map(str::to_string),
            dir: PathBuf::from(dir),
        }
    }

    #[test]
    fn camera_values() {
        assert_eq!(parse_camera("a/b"), Ok(spec(None, "a/b")));
        assert_eq!(parse_camera("left=a/b"), Ok(spec(Some("left"), "a/b")));
        assert_eq!(parse_camera("x/y=z"), Ok(spec(None, "x/y=z")));
        assert!(parse_camera("left=").is_err());
        assert!(parse_camera("").is_err());
    }

    #[test]
    fn names_default_to_folders_and_are_unique() {
        let names = camera_names(&[spec(None, "data/left/"), spec(Some("r"), "data/left")]);
        assert_eq!(names, Ok(vec!["left".to_string(), "r".to_string()]));
        let dup = camera_names(&[spec(None, "a/cam"), spec(None, "b/cam")]);
        assert!(dup.is_err_and(|e| e.0.contains("two cameras are named `cam`")));
        assert!(camera_names(&[spec(Some(".x"), "a")]).is_err());
        assert!(camera_names(&[spec(Some("summary.json"), "a")]).is_err());
        assert!(check_name("cam-1").is_ok());
    }

    #[test]
    fn model_files_per_camera() {
        let names = vec!["a".to_string(), "b".to_string()];
        let got = assign_models("--save-model", &["b=m/b.rsm".into()], &names, true);
        assert_eq!(got, Ok(vec![None, Some(PathBuf::from("m/b.rsm"))]));
        assert!(assign_models("--save-model", &["m.rsm".into()], &names, true).is_err());
        assert!(
            assign_models("--save-model", &["a=1".into(), "a=2".into()], &names, true).is_err()
        );
        let one = vec!["input".to_string()];
        let got = assign_models("--load-model", &["x=y.rsm".into()], &one, false);
        assert_eq!(got, Ok(vec![Some(PathBuf::from("x=y.rsm"))]));
        assert!(assign_models("--load-model", &["1".into(), "2".into()], &one, false).is_err());
    }
}
