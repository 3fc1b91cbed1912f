//! What `riskseg run` checks before anything is written: its options, the
//! inputs, the model files and the output folders.

use std::path::{Path, PathBuf};
use std::sync::mpsc::sync_channel;

use riskseg::model_file;
use riskseg::Params;

use super::super::cameras;
use super::super::frames::{self, Frame, FrameSet};
use super::super::messages;
use super::super::output;
use super::super::stdout;
use super::super::{CliError, CliResult};
use super::{camera_prefix, sample_dir, Camera, InputSpec, RunOptions, MAX_FRAME_COUNTER};

/// The inputs of the run, and whether it is the bundled sample.
fn inputs(opts: &RunOptions) -> CliResult<(Vec<InputSpec>, bool)> {
    if !opts.cameras.is_empty() {
        if let Some(i) = &opts.input {
            return Err(CliError(format!(
                "{}: give the inputs either as INPUT or as --camera, not both (use --camera {} \
                 for one more camera)",
                i.display(),
                i.display()
            )));
        }
        let names = cameras::camera_names(&opts.cameras)?;
        let list = names
            .into_iter()
            .zip(&opts.cameras)
            .map(|(n, c)| {
                let out = opts.out.join(&n);
                (n, c.dir.clone(), out)
            })
            .collect();
        return Ok((list, false));
    }
    match &opts.input {
        Some(p) => Ok((vec![(String::new(), p.clone(), opts.out.clone())], false)),
        None => {
            let s = sample_dir();
            if !s.join("input").is_dir() {
                return Err(CliError::file(
                    &s,
                    "the bundled sample is missing (it ships in the riskseg repository under \
                     data/sample/); give an INPUT folder",
                ));
            }
            Ok((vec![(String::new(), s, opts.out.clone())], true))
        }
    }
}

/// Refuses an output folder that is an input folder or lies inside one:
/// its outputs would overwrite frames (a frame named prob000001.png) or
/// be read as frames by the next run.
fn check_outputs_outside_inputs(
    opts: &RunOptions,
    list: &[InputSpec],
    sets: &[FrameSet],
    multi: bool,
) -> CliResult<()> {
    let mut outs: Vec<(&Path, String)> = vec![(opts.out.as_path(), String::new())];
    if multi {
        outs.extend(
            list.iter()
                .map(|(name, _, out)| (out.as_path(), format!(" of camera {name}"))),
        );
    }
    let inputs: Vec<PathBuf> = sets.iter().map(|s| output::resolve(&s.dir)).collect();
    for (out, whose) in outs {
        let resolved = output::resolve(out);
        for ((set, input), (name, _, _)) in sets.iter().zip(&inputs).zip(list) {
            if !resolved.starts_with(input) {
                continue;
            }
            let how = if resolved == *input {
                "is"
            } else {
                "lies inside"
            };
            let of = if multi {
                format!(" (camera {name})")
            } else {
                String::new()
            };
            return Err(CliError::file(
                out,
                format!(
                    "the output folder{whose} {how} the input folder {}{of}: its outputs \
                     would overwrite or mix with the frames; choose an --out outside it",
                    set.dir.display()
                ),
            ));
        }
    }
    Ok(())
}

/// Checks that a model can be saved at `path`: not a folder, its folder
/// exists and takes new files. Removes the temporary files killed runs
/// left beside it.
fn check_save_path(path: &Path) -> Result<(), String> {
    if path.is_dir() {
        return Err("is a folder; give the model file's name".into());
    }
    let name = path
        .file_name()
        .ok_or("has no file name")?
        .to_string_lossy()
        .into_owned();
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    if !dir.exists() {
        return Err(format!(
            "its folder {} does not exist; create it first",
            dir.display()
        ));
    }
    if !dir.is_dir() {
        return Err(format!("{} is not a folder", dir.display()));
    }
    let probe = dir.join(output::temp_name("riskseg-write-test"));
    std::fs::write(&probe, b"")
        .map_err(|e| format!("cannot write in its folder {}: {e}", dir.display()))?;
    let _ = std::fs::remove_file(&probe);
    // `.NAME.tmp.PID.N`: riskseg::model_file::write_atomic's temporary.
    if let Ok(rd) = std::fs::read_dir(&dir) {
        let prefix = format!(".{name}.tmp.");
        for entry in rd.flatten() {
            let n = entry.file_name().to_string_lossy().into_owned();
            let dead = n
                .strip_prefix(&prefix)
                .and_then(|r| r.split_once('.'))
                .is_some_and(|(pid, seq)| {
                    output::is_dead_temp(&format!(".summary.json.{pid}.tmp"))
                        && !seq.is_empty()
                        && seq.bytes().all(|b| b.is_ascii_digit())
                });
            if dead {
                let _ = std::fs::remove_file(entry.path());
            }
        }
    }
    Ok(())
}

/// `--clean`: removes the files of a run (maps and summary.json) from
/// `dir`, nothing else.
fn clean_run_files(dir: &Path) -> CliResult<()> {
    for name in output::run_files(dir) {
        let p = dir.join(&name);
        std::fs::remove_file(&p)
            .map_err(|e| CliError::file(&p, format!("--clean: cannot remove: {e}")))?;
    }
    Ok(())
}

/// Warns when `dir` holds maps this run will not overwrite: another
/// run's, which `riskseg eval` would score with this one's.
fn warn_other_runs(dir: &Path, set: &FrameSet, overlay: bool, who: &str) {
    let numbers: std::collections::HashSet<u64> = set.frames.iter().map(|f| f.number).collect();
    let others: Vec<String> = output::run_files(dir)
        .into_iter()
        .filter(|n| match output::output_frame_number(n) {
            Some(("overlay", _)) if !overlay => true,
            Some((_, number)) => !numbers.contains(&number),
            None => false,
        })
        .collect();
    if let Some(first) = others.first() {
        stdout::warn(&format!(
            "{who}{}: holds {} of another run that this run does not replace (e.g. {first}); \
             `riskseg eval` would score them with this run's: remove them, or run with --clean",
            dir.display(),
            stdout::count(others.len() as u64, "map"),
        ));
    }
}

/// Checks the options, finds every input's frames, reads the model files
/// and prepares the output folders: the cameras of the run, whether there
/// are several (`--camera`), and whether the input is the bundled sample.
pub(super) fn prepare(opts: &RunOptions) -> CliResult<(Vec<Camera>, bool, bool)> {
    if opts.save_every.is_some() && opts.save_model.is_empty() {
        return Err(CliError("--save-every needs --save-model".into()));
    }
    if opts.save_every == Some(0) {
        return Err(CliError("--save-every 0: at least 1".into()));
    }
    opts.engine.check()?;
    let multi = !opts.cameras.is_empty();
    let (list, is_sample) = inputs(opts)?;
    let names: Vec<String> = list.iter().map(|(n, _, _)| n.clone()).collect();
    let loads = cameras::assign_models("--load-model", &opts.load_model, &names, multi)?;
    let saves = cameras::assign_models("--save-model", &opts.save_model, &names, multi)?;
    for (i, a) in saves.iter().enumerate() {
        if let Some(a) = a {
            if let Some(j) = saves[..i].iter().position(|b| b.as_ref() == Some(a)) {
                return Err(CliError(format!(
                    "--save-model {}: cameras `{}` and `{}` would save into the same file",
                    a.display(),
                    names[j],
                    names[i]
                )));
            }
        }
    }
    let mut sets = Vec::with_capacity(list.len());
    for (_, dir, _) in &list {
        sets.push(frames::discover(dir)?);
    }
    // Every output path before anything is read or written.
    check_outputs_outside_inputs(opts, &list, &sets, multi)?;
    for (save, name) in saves.iter().zip(&names) {
        if let Some(path) = save {
            check_save_path(path).map_err(|e| {
                CliError(format!(
                    "{}--save-model {}: {e}",
                    camera_prefix(name),
                    path.display()
                ))
            })?;
        }
    }
    // Model files are read and checked before anything is written.
    let mut loaded = Vec::with_capacity(list.len());
    for ((load, name), set) in loads.into_iter().zip(&names).zip(&sets) {
        loaded.push(match load {
            None => None,
            Some(path) => {
                let file = model_file::read_model_file(&path).map_err(|e| {
                    let who = if name.is_empty() {
                        String::new()
                    } else {
                        format!("camera {name}: ")
                    };
                    CliError(format!(
                        "{who}--load-model {}: {}",
                        path.display(),
                        messages::model_file_error(&e)
                    ))
                })?;
                let frames = set.frames.len() as u64;
                if file.frame_index > MAX_FRAME_COUNTER.saturating_sub(frames) {
                    return Err(CliError(format!(
                        "{}--load-model {}: its frame counter {} is out of range (a model \
                         continued by {} may count at most {}); the file is corrupt: use \
                         another copy, or start without --load-model",
                        camera_prefix(name),
                        path.display(),
                        file.frame_index,
                        stdout::count(frames, "frame"),
                        MAX_FRAME_COUNTER.saturating_sub(frames)
                    )));
                }
                Some((path, file))
            }
        });
    }
    let mut params_of = Vec::with_capacity(list.len());
    for l in &loaded {
        let base = l
            .as_ref()
            .map_or_else(Params::default, |(_, f)| f.params.clone());
        params_of.push(super::super::params::load_onto(
            base,
            opts.config.as_deref(),
            &opts.sets,
        )?);
    }
    output::prepare_dir(&opts.out)?;
    for (_, _, out) in &list {
        output::prepare_dir(out)?;
    }
    for ((name, _, out), set) in list.iter().zip(&sets) {
        if opts.clean {
            clean_run_files(out)?;
        } else {
            warn_other_runs(out, set, opts.overlay, &camera_prefix(name));
        }
    }
    if multi && opts.clean {
        let summary = opts.out.join("summary.json");
        if summary.is_file() {
            std::fs::remove_file(&summary)
                .map_err(|e| CliError::file(&summary, format!("--clean: cannot remove: {e}")))?;
        }
    }

    let mut cams: Vec<Camera> = Vec::with_capacity(list.len());
    let items = list
        .into_iter()
        .zip(sets)
        .zip(loaded)
        .zip(saves)
        .zip(params_of);
    for (((((name, _, out), set), load), save), params) in items {
        // The size from the first frame's header: the streams are created,
        // and so the size checked against the device, before any frame is
        // decoded.
        let first = set
            .frames
            .first()
            .ok_or_else(|| CliError::file(&set.dir, "no frames"))?;
        let (width, height) = frames::dimensions(first)?;
        let (_, no_frames) = sync_channel::<CliResult<Frame>>(0);
        cams.push(Camera {
            name,
            set,
            out,
            load,
            save,
            params,
            frames_rx: no_frames,
            reader: None,
            width,
            height,
            stream: None,
            next: None,
            timings: Vec::new(),
            processed: 0,
            saves: 0,
            saved_at: None,
        });
    }
    Ok((cams, multi, is_sample))
}
