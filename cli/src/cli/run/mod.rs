//! `riskseg run`: frames in, probability maps out, for one input or for
//! several cameras processed as one batch per step.
//!
//! Threads: one per input decodes its frames ahead, the main one runs the
//! GPU streams, one encodes and writes the outputs. An error anywhere stops
//! the run after every frame before it has been written whole.

mod checks;
mod frame_loop;
mod streams;
mod summary;

use std::path::{Path, PathBuf};
use std::sync::mpsc::Receiver;
use std::thread;
use std::time::Instant;

use riskseg::model_file::ModelFile;
use riskseg::{DeviceSelector, Engine, EngineConfig, Params, Stream, Timings};

use super::cameras::CameraSpec;
use super::frames::{Frame, FrameSet};
use super::output::ProbFormat;
use super::stdout;
use super::{CliError, CliResult};

#[allow(unused_imports)]
pub use summary::stats;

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

/// Runs `riskseg run`.
pub fn cmd_run(opts: &RunOptions) -> CliResult<()> {
    let t_start = Instant::now();
    let (mut cams, multi, is_sample) = checks::prepare(opts)?;
    let total: usize = cams.iter().map(|c| c.set.frames.len()).sum();

    let t_engine = Instant::now();
    let engine = Engine::new(&opts.engine.config(opts.validation))?;
    streams::start_streams(&engine, &mut cams)?;
    let engine_s = t_engine.elapsed().as_secs_f64();

    let looped = frame_loop::run_frames(&engine, &mut cams, opts, multi, total)?;
    for cam in &mut cams {
        if cam.saved_at != Some(cam.processed) {
            cam.save_model()?;
        }
    }

    summary::write_summaries(
        &engine, &cams, opts, multi, is_sample, &looped, engine_s, t_start,
    )
}
