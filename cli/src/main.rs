//! The `riskseg` command: run the detector on frame folders, score result
//! maps against CDnet-layout ground truth, benchmark the pipeline, list
//! Vulkan devices.

mod cli;
mod eval;

use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Args, Parser, Subcommand};

use cli::output::ProbFormat;

#[derive(Parser)]
#[command(
    name = "riskseg",
    version,
    about = "Per-pixel obstacle probabilities from colour video, on Vulkan compute"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run the detector on a folder of frames; write probability and binary maps.
    ///
    /// For an input frame numbered NNNNNN (the digits in its name, else its
    /// 1-based position) writes DIR/probNNNNNN.png (p(obstacle), 255 or 65535 =
    /// certain obstacle), DIR/binNNNNNN.png (255 where p >= 0.5) and, with
    /// --overlay, DIR/overlayNNNNNN.png; then DIR/summary.json. Without INPUT,
    /// runs on the bundled sample (CDnet 2014 highway, 200 frames) and prints
    /// its F-measure. With --camera (repeated), processes several inputs as one
    /// batch per step, each camera's outputs in DIR/NAME.
    Run(RunArgs),
    /// Score result maps against a CDnet-layout dataset (CDnet 2014 rules).
    ///
    /// Scores only frames inside temporalROI.txt and pixels inside ROI.bmp whose
    /// ground truth is not 85 or 170; a pixel is foreground when its value is >=
    /// threshold x full scale. Prints Recall, Specificity, FPR, FNR, PWC,
    /// Precision and F-measure, plus average precision and Brier score for
    /// graded (prob) maps. Exit status 1 when frames have no result.
    Eval(EvalArgs),
    /// Time the pipeline per stage and end to end at several resolutions.
    ///
    /// Runs preloaded frames (INPUT resized to each size, else synthetic
    /// frames) through the pipeline after a few warm-up frames and prints,
    /// per size, the per-stage GPU milliseconds (medians of the per-frame
    /// timestamps), end-to-end frames per second (wall clock around
    /// conversion, upload, GPU work and readback) and device bytes per pixel.
    Bench(BenchArgs),
    /// List the parameters with their defaults, valid values and meaning.
    ///
    /// The names `--set NAME=VALUE` and `--config FILE.toml` take.
    Params {
        /// Print the defaults as a config file (TOML).
        #[arg(long)]
        toml: bool,
    },
    /// List the Vulkan devices and the one `run` picks.
    Devices {
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
    },
}

#[derive(Args)]
struct RunArgs {
    /// Folder of frames (jpg, png, bmp) or a CDnet-layout dataset (frames in
    /// INPUT/input/); default: the bundled sample.
    input: Option<PathBuf>,
    /// Output folder (created if needed).
    #[arg(long, short, value_name = "DIR")]
    out: PathBuf,
    /// Bit depth of the prob*.png maps.
    #[arg(long, value_enum, default_value_t = ProbFormat::U8)]
    prob_format: ProbFormat,
    /// Also write overlay*.png: the frame with p(obstacle) as a heat map over it.
    #[arg(long)]
    overlay: bool,
    /// Parameters from a TOML file: a flat table of name = value (`riskseg
    /// params --toml` prints the defaults as one).
    #[arg(long, value_name = "FILE.toml")]
    config: Option<PathBuf>,
    /// Set one parameter (after --config); repeatable. `riskseg params`
    /// lists the names with their defaults, valid values and meaning.
    #[arg(long = "set", value_name = "NAME=VALUE")]
    set: Vec<String>,
    /// No progress bar.
    #[arg(long, short)]
    quiet: bool,
    /// Enable the Vulkan validation layer (with synchronization validation).
    #[arg(long)]
    validation: bool,
    #[command(flatten)]
    engine: EngineArgs,
    /// One camera of a batch run, instead of INPUT: a frame folder or CDnet
    /// dataset; its outputs go to OUT/NAME, NAME being the folder's own name
    /// unless given. Repeatable: the cameras are processed together, one
    /// frame of each per batch.
    #[arg(long = "camera", value_name = "[NAME=]DIR", value_parser = cli::cameras::parse_camera)]
    cameras: Vec<cli::cameras::CameraSpec>,
    /// Start from a saved model (prototypes, weights, frame counter and
    /// parameters) instead of an empty one; with cameras NAME=FILE, repeatable.
    #[arg(long, value_name = "[NAME=]FILE")]
    load_model: Vec<String>,
    /// Save the model after the last frame (atomically); with cameras
    /// NAME=FILE, repeatable.
    #[arg(long, value_name = "[NAME=]FILE")]
    save_model: Vec<String>,
    /// Also save the model after every N frames of its stream.
    #[arg(long, value_name = "N")]
    save_every: Option<u64>,
    /// First remove the outputs of earlier runs from DIR (and with --camera
    /// from each DIR/NAME): prob*.png, bin*.png, overlay*.png named by a
    /// frame number, and summary.json; nothing else.
    #[arg(long)]
    clean: bool,
}

#[derive(Args)]
struct BenchArgs {
    /// Folder of frames or a CDnet-layout dataset (the first frames, resized
    /// to each size); default: synthetic frames (textured background, noise,
    /// a moving box).
    input: Option<PathBuf>,
    /// Frame size; repeatable [default: 320x240, 640x480, 1280x720, 1920x1080].
    #[arg(long = "size", value_name = "WxH", value_parser = cli::bench::parse_size)]
    sizes: Vec<(u32, u32)>,
    /// Measured frames per size (per stream): once for every size, or once
    /// per --size in order [default: 24 million pixels' worth, 5 to 200].
    #[arg(long, value_name = "N")]
    frames: Vec<usize>,
    /// Unmeasured frames before the measured ones.
    #[arg(long, value_name = "N", default_value_t = 3)]
    warmup: usize,
    /// Streams of each size processed together, one frame each per batch
    /// (Engine::process_batch); repeatable or comma-separated [default: 1].
    #[arg(long, value_name = "N", value_delimiter = ',')]
    streams: Vec<usize>,
    /// Print one JSON array, an object per size.
    #[arg(long)]
    json: bool,
    /// Write the per-stage chart (stacked bars per resolution) to this PNG.
    #[arg(long, value_name = "FILE.png")]
    plot: Option<PathBuf>,
    /// Parameters from a TOML file: a flat table of name = value (`riskseg
    /// params --toml` prints the defaults as one).
    #[arg(long, value_name = "FILE.toml")]
    config: Option<PathBuf>,
    /// Set one parameter (after --config); repeatable. `riskseg params`
    /// lists the names with their defaults, valid values and meaning.
    #[arg(long = "set", value_name = "NAME=VALUE")]
    set: Vec<String>,
    /// Also time the device's own buffer-to-buffer copy bandwidth (GPU
    /// timestamps), the denominator of a GPU's bandwidth floors.
    #[arg(long)]
    device_bandwidth: bool,
    #[command(flatten)]
    engine: EngineArgs,
}

#[derive(Args)]
struct EvalArgs {
    /// CDnet-layout dataset: input/, groundtruth/, ROI.bmp, temporalROI.txt.
    dataset: PathBuf,
    /// Folder of result maps (probNNNNNN.png and/or binNNNNNN.png).
    results: PathBuf,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
    /// Score files whose names start with this (prob or bin); default: prob
    /// if any prob*.png exists, else bin.
    #[arg(long, value_name = "prob|bin")]
    prefix: Option<String>,
    /// Foreground at value >= threshold x full scale.
    #[arg(long, default_value_t = 0.5)]
    threshold: f64,
    /// Write a reliability diagram (observed frequency against predicted
    /// p(obstacle), 10 bins, with per-bin pixel counts) to this PNG.
    #[arg(long, value_name = "FILE.png")]
    plot: Option<PathBuf>,
}

/// Parses the command line; help and version go through the stdout writer
/// (a closed or full stdout is then handled as for any other output).
fn parse() -> Result<Cli, ExitCode> {
    match Cli::try_parse() {
        Ok(cli) => Ok(cli),
        Err(e) if e.use_stderr() => {
            let _ = e.print();
            Err(ExitCode::from(u8::try_from(e.exit_code()).unwrap_or(2)))
        }
        Err(e) => {
            let styled = e.render();
            let text = if std::io::stdout().is_terminal() {
                styled.ansi().to_string()
            } else {
                styled.to_string()
            };
            match cli::stdout::print(&text) {
                Ok(()) => Err(ExitCode::SUCCESS),
                Err(_) if cli::stdout::closed() => Err(ExitCode::from(cli::stdout::CLOSED_STATUS)),
                Err(err) => {
                    cli::stdout::error(&err.to_string());
                    Err(ExitCode::FAILURE)
                }
            }
        }
    }
}

fn main() -> ExitCode {
    let cli = match parse() {
        Ok(cli) => cli,
        Err(code) => return code,
    };
    let result = match cli.command {
        Command::Run(a) => cli::run::cmd_run(&cli::run::RunOptions {
            input: a.input,
            out: a.out,
            prob_format: a.prob_format,
            overlay: a.overlay,
            config: a.config,
            sets: a.set,
            quiet: a.quiet,
            validation: a.validation,
            engine: a.engine.into(),
            cameras: a.cameras,
            load_model: a.load_model,
            save_model: a.save_model,
            save_every: a.save_every,
            clean: a.clean,
        })
        .map(|()| true),
        Command::Eval(a) => cli::eval::cmd_eval(&cli::eval::EvalOptions {
            dataset: a.dataset,
            results: a.results,
            json: a.json,
            prefix: a.prefix,
            threshold: a.threshold,
            plot: a.plot,
        }),
        Command::Bench(a) => cli::bench::cmd_bench(&cli::bench::BenchOptions {
            input: a.input,
            sizes: a.sizes,
            frames: a.frames,
            warmup: Some(a.warmup),
            streams: a.streams,
            json: a.json,
            plot: a.plot,
            config: a.config,
            sets: a.set,
            engine: a.engine.into(),
            device_bandwidth: a.device_bandwidth,
        })
        .map(|()| true),
        Command::Devices { json } => cli::devices::cmd_devices(json).map(|()| true),
        Command::Params { toml } => cli::params::cmd_params(toml).map(|()| true),
    };
    if cli::stdout::closed() {
        // Its reader is gone: nothing more to say, to anyone.
        return ExitCode::from(cli::stdout::CLOSED_STATUS);
    }
    match result {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => ExitCode::FAILURE,
        Err(e) => {
            cli::stdout::error(&e.to_string());
            ExitCode::FAILURE
        }
    }
}

/// `--device` and `--no-subgroups`, shared by `run` and `bench`.
#[derive(Args)]
struct EngineArgs {
    /// Device index or part of its name (see `riskseg devices`).
    #[arg(long, value_name = "N|NAME")]
    device: Option<String>,
    /// Never use subgroup operations (the portable annealing path).
    #[arg(long)]
    no_subgroups: bool,
}

impl From<EngineArgs> for cli::run::EngineOptions {
    fn from(a: EngineArgs) -> Self {
        cli::run::EngineOptions {
            device: a.device,
            no_subgroups: a.no_subgroups,
        }
    }
}
