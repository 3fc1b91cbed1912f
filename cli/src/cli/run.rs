//! `riskseg run`: frames in, probability maps out, for one input or for
//! several cameras processed as one batch per step.
//!
//! Threads: one per input decodes its frames ahead, the main one runs the
//! GPU streams, one encodes and writes the outputs. An error anywhere stops
//! the run after every frame before it has been written whole.

use std::path::{Path, PathBuf};
use std::sync::mpsc::{sync_channel, Receiver};
use std::thread;
use std::time::Instant;

use crate::eval::{self, ScoreOptions};
use riskseg::model_file::{self, ModelFile};
use riskseg::{
    BatchItem, DeviceSelector, Engine, EngineConfig, FrameInput, Params, Stream, Timings,
};
use serde_json::json;

use super::cameras::{self, CameraSpec};
use super::devices::human_bytes;
use super::frames::{self, Frame, FrameSet};
use super::messages;
use super::output::{self, ProbFormat};
use super::progress::Progress;
use super::stdout;
use super::{CliError, CliResult};

/// The sample that ships in the repository (CDnet 2014 baseline/highway,
/// frames 401-600), found from the source tree this was built from: cli/ is
/// the command's crate, data/ lies at the repository root above it.
pub fn sample_dir() -> PathBuf {
    let cli = Path::new(env!("CARGO_MANIFEST_DIR"));
    cli.parent()
        .unwrap_or(cli)
        .join("data")
        .join("sample")
        .join("highway")
}

/// What `riskseg run` was asked to do.
#[derive(Clone, Debug)]
pub struct RunOptions {
    /// Frames folder or CDnet dataset; None: the sample (or the cameras).
    pub input: Option<PathBuf>,
    /// Several inputs processed as one batch, outputs in `out/NAME`.
    pub cameras: Vec<CameraSpec>,
    /// Output folder.
    pub out: PathBuf,
    /// 8- or 16-bit probability maps.
    pub prob_format: ProbFormat,
    /// Also write heat-map overlays.
    pub overlay: bool,
    /// Parameter file.
    pub config: Option<PathBuf>,
    /// `NAME=VALUE` overrides.
    pub sets: Vec<String>,
    /// No progress bar.
    pub quiet: bool,
    /// Vulkan validation layer.
    pub validation: bool,
    /// Device and kernel choice.
    pub engine: EngineOptions,
    /// `--load-model` values: `FILE`, or `NAME=FILE` per camera.
    pub load_model: Vec<String>,
    /// `--save-model` values: `FILE`, or `NAME=FILE` per camera.
    pub save_model: Vec<String>,
    /// Also save every this many frames of a stream.
    pub save_every: Option<u64>,
    /// Remove the outputs of earlier runs (maps, summary.json) first.
    pub clean: bool,
}

/// The engine choices `run` and `bench` share (`--device`,
/// `--no-subgroups`).
#[derive(Clone, Debug, Default)]
pub struct EngineOptions {
    /// `N` or part of a device name.
    pub device: Option<String>,
    /// Never use subgroup operations.
    pub no_subgroups: bool,
}

impl EngineOptions {
    /// The engine configuration, with validation (and synchronization
    /// validation) on or off. By assignment on the default: no struct
    /// literal, `EngineConfig` being (to become) `#[non_exhaustive]`.
    #[allow(clippy::field_reassign_with_default)]
    pub fn config(&self, validation: bool) -> EngineConfig {
        let mut c = EngineConfig::default();
        c.device = parse_device(self.device.as_deref());
        c.validation = validation;
        c.sync_validation = validation;
        c.disable_subgroups = self.no_subgroups;
        c
    }
}

impl EngineOptions {
    /// Checks `--device` before any work: not empty, and naming a device
    /// that exists (by index or part of its name) and can run riskseg.
    pub fn check(&self) -> CliResult<()> {
        let Some(given) = self.device.as_deref() else {
            return Ok(());
        };
        let list = |devices: &[riskseg::DeviceInfo]| {
            devices
                .iter()
                .map(|d| format!("{}: {}", d.index, d.name))
                .collect::<Vec<_>>()
                .join(", ")
        };
        if given.trim().is_empty() {
            return Err(CliError(format!(
                "--device `{given}`: empty; give a device index or part of its name \
                 (`riskseg devices` lists them)"
            )));
        }
        // Without a Vulkan loader Engine::new says so itself.
        let Ok((devices, _)) = Engine::devices() else {
            return Ok(());
        };
        let found = match parse_device(Some(given)) {
            DeviceSelector::Index(i) => devices.get(i).ok_or_else(|| {
                format!(
                    "no device {i}; `riskseg devices` lists {} ({})",
                    stdout::count(devices.len() as u64, "device"),
                    list(&devices)
                )
            }),
            _ => {
                let n = given.trim().to_lowercase();
                devices
                    .iter()
                    .find(|d| d.name.to_lowercase().contains(&n))
                    .ok_or_else(|| {
                        format!(
                            "no device's name contains `{}`; `riskseg devices` lists {} ({})",
                            given.trim(),
                            stdout::count(devices.len() as u64, "device"),
                            list(&devices)
                        )
                    })
            }
        };
        let device = found.map_err(|why| CliError(format!("--device {given}: {why}")))?;
        if let Err(why) = &device.usable {
            return Err(CliError(format!(
                "--device {given}: device {} ({}) cannot run riskseg: {why}",
                device.index, device.name
            )));
        }
        Ok(())
    }
}

/// `--device N|NAME`.
pub fn parse_device(s: Option<&str>) -> DeviceSelector {
    match s {
        None => DeviceSelector::Auto,
        Some(t) => match t.trim().parse::<usize>() {
            Ok(i) => DeviceSelector::Index(i),
            Err(_) => DeviceSelector::Name(t.trim().to_string()),
        },
    }
}

/// Output file names of frame `n`.
pub fn output_name(kind: &str, n: u64) -> String {
    format!("{kind}{n:06}.png")
}

struct Job {
    /// Index of the output folder.
    dir: usize,
    number: u64,
    width: u32,
    height: u32,
    p: Vec<f32>,
    rgb: Option<Vec<u8>>,
}

fn write_job(dir: &Path, job: &Job, format: ProbFormat) -> CliResult<()> {
    let (w, h) = (job.width, job.height);
    let with_name =
        |name: &str, r: CliResult<Vec<u8>>| r.map_err(|e| CliError::file(&dir.join(name), e));
    let prob_name = output_name("prob", job.number);
    let bytes = with_name(&prob_name, output::prob_png(w, h, &job.p, format))?;
    output::write_atomic(dir, &prob_name, &bytes)?;
    let bin_name = output_name("bin", job.number);
    let bytes = with_name(&bin_name, output::bin_png(w, h, &job.p))?;
    output::write_atomic(dir, &bin_name, &bytes)?;
    if let Some(rgb) = &job.rgb {
        let name = output_name("overlay", job.number);
        let bytes = with_name(&name, output::overlay_png(w, h, rgb, &job.p))?;
        output::write_atomic(dir, &name, &bytes)?;
    }
    Ok(())
}

/// Mean and percentiles (linear between closest ranks) of a sample.
pub fn stats(values: &[f64]) -> serde_json::Value {
    if values.is_empty() {
        return serde_json::Value::Null;
    }
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let pct = |q: f64| {
        let r = q / 100.0 * (v.len() - 1) as f64;
        let (lo, hi) = (r.floor() as usize, r.ceil() as usize);
        v[lo] + (v[hi] - v[lo]) * (r - lo as f64)
    };
    json!({
        "mean": v.iter().sum::<f64>() / v.len() as f64,
        "p50": pct(50.0),
        "p90": pct(90.0),
        "p99": pct(99.0),
        "max": v[v.len() - 1],
    })
}

fn timing_stats(t: &[Timings]) -> serde_json::Value {
    if t.is_empty() {
        return serde_json::Value::Null;
    }
    let col = |f: fn(&Timings) -> f64| stats(&t.iter().map(f).collect::<Vec<_>>());
    json!({
        "upload": col(|t| t.upload_ms),
        "edges": col(|t| t.edges_ms),
        "classify": col(|t| t.classify_ms),
        "anneal": col(|t| t.anneal_ms),
        "learn": col(|t| t.learn_ms),
        "readback": col(|t| t.readback_ms),
        "total": col(|t| t.total_ms),
    })
}

/// Decodes the frames in order on a thread, each whole (a truncated or
/// corrupt file is an error, nothing of it is sent) and of the size
/// `size`, the first frame's; stops after the first error.
fn spawn_reader(
    set: &FrameSet,
    size: (u32, u32),
) -> (Receiver<CliResult<Frame>>, thread::JoinHandle<()>) {
    let (tx, rx) = sync_channel::<CliResult<Frame>>(4);
    let files = set.frames.clone();
    let handle = thread::spawn(move || {
        let first = files.first().map(|f| f.path.clone()).unwrap_or_default();
        for f in &files {
            let r = frames::decode(f, Some(size)).map_err(|e| {
                if e.0.contains("differs from the first frame's") {
                    CliError(format!("{e} ({})", first.display()))
                } else {
                    e
                }
            });
            let failed = r.is_err();
            if tx.send(r).is_err() || failed {
                break;
            }
        }
    });
    (rx, handle)
}

/// One input of the run and its state.
struct Camera {
    /// `NAME` (empty for a single INPUT).
    name: String,
    set: FrameSet,
    /// Its output folder.
    out: PathBuf,
    load: Option<(PathBuf, ModelFile)>,
    save: Option<PathBuf>,
    params: Params,
    frames_rx: Receiver<CliResult<Frame>>,
    reader: Option<thread::JoinHandle<()>>,
    width: u32,
    height: u32,
    stream: Option<Stream>,
    /// The frame to process next; None once the input has run out.
    next: Option<Frame>,
    timings: Vec<Timings>,
    processed: usize,
    saves: u64,
    /// Frames processed when the model was last saved.
    saved_at: Option<usize>,
}

impl Camera {
    /// `camera NAME: ` in messages, nothing for a single input.
    fn prefix(&self) -> String {
        if self.name.is_empty() {
            String::new()
        } else {
            format!("camera {}: ", self.name)
        }
    }

    fn save_model(&mut self) -> CliResult<()> {
        let (Some(path), Some(stream)) = (&self.save, self.stream.as_mut()) else {
            return Ok(());
        };
        stream.save_model(path).map_err(|e| {
            CliError(format!(
                "{}--save-model {}: {}",
                self.prefix(),
                path.display(),
                super::messages::model_file_error(&e)
            ))
        })?;
        self.saves += 1;
        self.saved_at = Some(self.processed);
        Ok(())
    }
}

/// Receives an input's next frame: Ok(None) once it has none left.
fn receive(rx: &Receiver<CliResult<Frame>>) -> CliResult<Option<Frame>> {
    match rx.recv() {
        Ok(r) => r.map(Some),
        Err(_) => Ok(None),
    }
}

/// One input as named on the command line: (name, folder, output folder).
type InputSpec = (String, PathBuf, PathBuf);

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

/// The per-input summary.json (the single-input schema, plus `camera` and
/// `model`).
#[allow(clippy::too_many_arguments)]
fn camera_summary(
    cam: &Camera,
    engine: &Engine,
    opts: &RunOptions,
    loop_s: f64,
    engine_s: f64,
    t_start: Instant,
    validation_messages: usize,
    sample_score: Option<&eval::Score>,
) -> serde_json::Value {
    let info = engine.device_info();
    let (dev_bytes, host_bytes, bpp, frame_index) =
        cam.stream.as_ref().map_or((0, 0, 0.0, 0), |s| {
            let (d, h) = s.memory_bytes();
            (d, h, s.bytes_per_pixel(), s.frame_index())
        });
    let total = cam.processed;
    json!({
        "riskseg_version": env!("CARGO_PKG_VERSION"),
        "camera": (!cam.name.is_empty()).then_some(&cam.name),
        "input": cam.set.dir.display().to_string(),
        "dataset": cam.set.dataset.as_ref().map(|d| d.display().to_string()),
        "output": cam.out.display().to_string(),
        "device": {
            "index": info.index,
            "name": info.name,
            "type": info.device_type,
            "driver": info.driver,
            "api_version": info.api_version,
            "subgroup_size": info.subgroup_size,
            "subgroup_ops": info.subgroup_ops,
            "uses_subgroups": engine.uses_subgroups(),
            "validation": engine.validation(),
        },
        "frame_size": {"width": cam.width, "height": cam.height},
        "frames": total,
        "first_frame": cam.set.frames.first().map(|f| f.number),
        "last_frame": cam.set.frames.last().map(|f| f.number),
        "params": super::params::to_json(&cam.params),
        "outputs": {
            "prob_format": opts.prob_format.name(),
            "overlay": opts.overlay,
        },
        "gpu_ms": timing_stats(&cam.timings),
        "gpu_timed_frames": cam.timings.len(),
        "end_to_end": {
            "seconds": loop_s,
            "fps": total as f64 / loop_s.max(1e-9),
            "engine_init_seconds": engine_s,
            "wall_seconds": t_start.elapsed().as_secs_f64(),
        },
        "model_memory": {
            "device_bytes": dev_bytes,
            "host_staging_bytes": host_bytes,
            "bytes_per_pixel": bpp,
        },
        "model": {
            "loaded": cam.load.as_ref().map(|(p, _)| p.display().to_string()),
            "loaded_frame_index": cam.load.as_ref().map(|(_, f)| f.frame_index),
            "saved": cam.save.as_ref().map(|p| p.display().to_string()),
            "save_every": opts.save_every,
            "saves": cam.saves,
            "frame_index": frame_index,
        },
        "validation_messages": validation_messages,
        "sample_score": sample_score.map(|s| json!({
            "dataset": s.dataset,
            "first": s.first,
            "last": s.last,
            "frames": s.frames,
            "metrics": s.metrics,
        })),
    })
}

/// The largest frame counter a model may reach: 2^63 - 1 (no stream
/// processes that many frames; a larger counter in a file is damage).
pub const MAX_FRAME_COUNTER: u64 = i64::MAX as u64;

/// `camera NAME: ` in messages, nothing for a single input.
fn camera_prefix(name: &str) -> String {
    if name.is_empty() {
        String::new()
    } else {
        format!("camera {name}: ")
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

/// Runs `riskseg run`.
pub fn cmd_run(opts: &RunOptions) -> CliResult<()> {
    let t_start = Instant::now();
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
        params_of.push(super::params::load_onto(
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
    let total: usize = cams.iter().map(|c| c.set.frames.len()).sum();

    let t_engine = Instant::now();
    let engine = Engine::new(&opts.engine.config(opts.validation))?;
    for cam in &mut cams {
        let mut stream = engine
            .create_stream(cam.width, cam.height, &cam.params)
            .map_err(|e| {
                let first = cam.set.frames.first().map(|f| f.path.clone());
                let path = first.unwrap_or_else(|| cam.set.dir.clone());
                match &e {
                    riskseg::Error::InvalidFrameSize { reason, .. } => CliError::file(
                        &path,
                        format!(
                            "{}{}",
                            cam.prefix(),
                            messages::frame_too_large(
                                cam.width,
                                cam.height,
                                cam.params.k,
                                &engine.device_info().name,
                                reason
                            )
                        ),
                    ),
                    _ => CliError(format!("{}{}", cam.prefix(), messages::engine_error(&e))),
                }
            })?;
        if let Some((path, file)) = &cam.load {
            stream.load_model_file(file).map_err(|e| {
                CliError(format!(
                    "{}--load-model {}: {}",
                    cam.prefix(),
                    path.display(),
                    messages::model_file_error(&e)
                ))
            })?;
        }
        cam.stream = Some(stream);
    }
    for cam in &mut cams {
        let (frames_rx, reader) = spawn_reader(&cam.set, (cam.width, cam.height));
        cam.frames_rx = frames_rx;
        cam.reader = Some(reader);
        let first = receive(&cam.frames_rx)?
            .ok_or_else(|| CliError::file(&cam.set.dir, "frame reader stopped"))?;
        cam.next = Some(first);
    }
    let engine_s = t_engine.elapsed().as_secs_f64();

    let (jobs_tx, jobs_rx) = sync_channel::<Job>(4 * cams.len().max(1));
    let out_dirs: Vec<PathBuf> = cams.iter().map(|c| c.out.clone()).collect();
    let format = opts.prob_format;
    let writer = thread::spawn(move || -> CliResult<u64> {
        let mut written = 0;
        for job in jobs_rx {
            write_job(&out_dirs[job.dir], &job, format)?;
            written += 1;
        }
        Ok(written)
    });

    let mut progress = Progress::new(total, opts.quiet);
    progress.restart();
    let t_loop = Instant::now();
    let mut processed = 0usize;
    let mut batches = 0usize;
    let mut failure: Option<CliError> = None;
    'frames: loop {
        let active: Vec<usize> = (0..cams.len())
            .filter(|&i| cams[i].next.is_some())
            .collect();
        if active.is_empty() {
            break;
        }
        let mut outs: Vec<Vec<f32>> = active
            .iter()
            .map(|&i| vec![0.0f32; cams[i].width as usize * cams[i].height as usize])
            .collect();
        let result: CliResult<Vec<Option<Timings>>> = if multi {
            let mut items = Vec::with_capacity(active.len());
            for (cam, out) in cams
                .iter_mut()
                .filter(|c| c.next.is_some())
                .zip(outs.iter_mut())
            {
                let Camera {
                    stream: Some(stream),
                    next: Some(frame),
                    width,
                    ..
                } = cam
                else {
                    continue;
                };
                items.push(BatchItem {
                    stream,
                    input: FrameInput::rgb(&frame.rgb, *width),
                    out: out.as_mut_slice(),
                });
            }
            engine
                .process_batch(&mut items)
                .map(|o| o.into_iter().map(|o| o.timings).collect())
                .map_err(|e| {
                    let which: Vec<String> = active
                        .iter()
                        .filter_map(|&i| {
                            let c = &cams[i];
                            c.next
                                .as_ref()
                                .map(|f| format!("{} frame {}", c.name, f.number))
                        })
                        .collect();
                    CliError(format!("batch of {}: {e}", which.join(", ")))
                })
        } else {
            let cam = &mut cams[0];
            match (cam.stream.as_mut(), cam.next.as_ref()) {
                (Some(stream), Some(frame)) => stream
                    .process_into(&frame.rgb, &mut outs[0])
                    .map(|t| vec![t])
                    .map_err(|e| CliError(format!("frame {}: {e}", frame.number))),
                _ => Ok(vec![None]),
            }
        };
        let timings = match result {
            Ok(t) => t,
            Err(e) => {
                failure = Some(e);
                break;
            }
        };
        batches += 1;
        for ((&i, p), t) in active.iter().zip(outs).zip(timings) {
            let cam = &mut cams[i];
            let Some(frame) = cam.next.take() else {
                continue;
            };
            cam.timings.extend(t);
            let job = Job {
                dir: i,
                number: frame.number,
                width: cam.width,
                height: cam.height,
                p,
                rgb: opts.overlay.then_some(frame.rgb),
            };
            if jobs_tx.send(job).is_err() {
                break 'frames; // the writer failed; its error is reported below
            }
            cam.processed += 1;
            processed += 1;
            if let Some(n) = opts.save_every {
                if cam.processed as u64 % n == 0 {
                    if let Err(e) = cam.save_model() {
                        failure = Some(e);
                        break 'frames;
                    }
                }
            }
            match receive(&cam.frames_rx) {
                Ok(f) => cam.next = f,
                Err(e) => {
                    failure = Some(e);
                    break 'frames;
                }
            }
        }
        progress.update(processed);
    }
    drop(jobs_tx);
    let written = writer
        .join()
        .unwrap_or_else(|_| Err(CliError("the output writer panicked".into())));
    for cam in &mut cams {
        // Dropping the receiver first lets a reader blocked on a full
        // channel finish.
        let (_, dead) = sync_channel::<CliResult<Frame>>(0);
        drop(std::mem::replace(&mut cam.frames_rx, dead));
        if let Some(r) = cam.reader.take() {
            let _ = r.join();
        }
    }
    let loop_s = t_loop.elapsed().as_secs_f64();
    progress.finish();
    // A write error comes first: it concerns an earlier frame.
    let written = written?;
    if let Some(e) = failure {
        return Err(e);
    }
    if written as usize != total {
        return Err(CliError::file(
            &opts.out,
            format!(
                "only {written} of {} were processed",
                stdout::count(total as u64, "frame")
            ),
        ));
    }
    for cam in &mut cams {
        if cam.saved_at != Some(cam.processed) {
            cam.save_model()?;
        }
    }

    let validation_errors = if engine.validation() {
        engine.take_validation_errors()
    } else {
        Vec::new()
    };
    for m in &validation_errors {
        stdout::stderr_line(&format!("riskseg: validation: {}", m.replace('\n', " ")));
    }

    let sample_score = if is_sample {
        Some(eval::score(
            &cams[0].set.dataset.clone().unwrap_or_else(sample_dir),
            &opts.out,
            &ScoreOptions {
                prefix: Some("prob".into()),
                ..Default::default()
            },
        )?)
    } else {
        None
    };

    let info = engine.device_info();
    let mut report = String::new();
    for cam in &cams {
        let summary = camera_summary(
            cam,
            &engine,
            opts,
            loop_s,
            engine_s,
            t_start,
            validation_errors.len(),
            sample_score.as_ref(),
        );
        let text = serde_json::to_string_pretty(&summary).map_err(|e| CliError(e.to_string()))?;
        output::write_atomic(&cam.out, "summary.json", format!("{text}\n").as_bytes())?;
        let gpu_mean = summary["gpu_ms"]["total"]["mean"].as_f64();
        let (dev_bytes, bpp) = cam
            .stream
            .as_ref()
            .map_or((0, 0.0), |s| (s.memory_bytes().0, s.bytes_per_pixel()));
        report += &format!(
            "riskseg: {}{} of {}x{} from {} -> {} on {}\n",
            cam.prefix(),
            stdout::count(cam.processed as u64, "frame"),
            cam.width,
            cam.height,
            cam.set.dir.display(),
            cam.out.display(),
            info.name
        );
        report += &format!(
            "  {:.1} fps end to end{}; model {} on the device ({bpp:.1} B/pixel)\n",
            cam.processed as f64 / loop_s.max(1e-9),
            gpu_mean
                .map(|m| format!(", GPU {m:.2} ms/frame"))
                .unwrap_or_default(),
            human_bytes(dev_bytes),
        );
        if let Some(path) = &cam.save {
            report += &format!(
                "  model saved to {} ({}, frame counter {})\n",
                path.display(),
                stdout::count(cam.saves, "save"),
                cam.stream.as_ref().map_or(0, Stream::frame_index)
            );
        }
        report += &format!("  summary: {}\n", cam.out.join("summary.json").display());
    }
    if multi {
        let summary = json!({
            "riskseg_version": env!("CARGO_PKG_VERSION"),
            "output": opts.out.display().to_string(),
            "device": info.name,
            "cameras": cams.iter().map(|c| json!({
                "name": c.name,
                "input": c.set.dir.display().to_string(),
                "output": c.out.display().to_string(),
                "frame_size": {"width": c.width, "height": c.height},
                "frames": c.processed,
            })).collect::<Vec<_>>(),
            "frames": processed,
            "batches": batches,
            "end_to_end": {
                "seconds": loop_s,
                "fps": processed as f64 / loop_s.max(1e-9),
                "engine_init_seconds": engine_s,
                "wall_seconds": t_start.elapsed().as_secs_f64(),
            },
            "validation_messages": validation_errors.len(),
        });
        let text = serde_json::to_string_pretty(&summary).map_err(|e| CliError(e.to_string()))?;
        output::write_atomic(&opts.out, "summary.json", format!("{text}\n").as_bytes())?;
        report += &format!(
            "riskseg: {}, {} in {}, {:.1} fps in total; summary: {}\n",
            stdout::count(cams.len() as u64, "camera"),
            stdout::count(processed as u64, "frame"),
            stdout::count(batches as u64, "batch"),
            processed as f64 / loop_s.max(1e-9),
            opts.out.join("summary.json").display()
        );
    }
    if let Some(s) = &sample_score {
        let m = &s.metrics;
        report += &format!(
            "sample {} (CDnet 2014 baseline/highway, frames {}-{}): F-measure {:.4} \
             (recall {:.4}, precision {:.4}), average precision {:.4}, Brier {:.4}\n",
            s.dataset,
            s.first,
            s.last,
            m.f_measure,
            m.recall,
            m.precision,
            m.average_precision.unwrap_or(0.0),
            m.brier.unwrap_or(0.0)
        );
    }
    stdout::print(&report)
}
