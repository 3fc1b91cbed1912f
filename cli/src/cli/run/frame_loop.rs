//! The frame loop: every camera's next frame, one batch (or, for one
//! input, one frame) a step; the outputs encoded and written on a thread.

use std::path::{Path, PathBuf};
use std::sync::mpsc::sync_channel;
use std::thread;
use std::time::Instant;

use riskseg::{BatchItem, Engine, FrameInput, Timings};

use super::super::frames::Frame;
use super::super::output::{self, ProbFormat};
use super::super::progress::Progress;
use super::super::stdout;
use super::super::{CliError, CliResult};
use super::{output_name, receive, Camera, Job, RunOptions};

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

/// What the frame loop did.
#[derive(Clone, Copy, Debug)]
pub(super) struct Looped {
    /// Frames processed, all cameras together.
    pub(super) processed: usize,
    /// Steps (batches) run.
    pub(super) batches: usize,
    /// Seconds the loop took.
    pub(super) loop_s: f64,
}

/// Processes every frame of every camera and writes the outputs; stops at
/// the first error after every frame before it has been written whole.
pub(super) fn run_frames(
    engine: &Engine,
    cams: &mut [Camera],
    opts: &RunOptions,
    multi: bool,
    total: usize,
) -> CliResult<Looped> {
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
        let result = if multi {
            step_multi(engine, cams, &active, &mut outs)
        } else {
            step_single(cams, &mut outs)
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
    for cam in cams.iter_mut() {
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
    Ok(Looped {
        processed,
        batches,
        loop_s,
    })
}

/// One batch of every active camera's next frame, in one submission.
fn step_multi(
    engine: &Engine,
    cams: &mut [Camera],
    active: &[usize],
    outs: &mut [Vec<f32>],
) -> CliResult<Vec<Option<Timings>>> {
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
}

/// The single input's next frame.
fn step_single(cams: &mut [Camera], outs: &mut [Vec<f32>]) -> CliResult<Vec<Option<Timings>>> {
    let cam = &mut cams[0];
    match (cam.stream.as_mut(), cam.next.as_ref()) {
        (Some(stream), Some(frame)) => stream
            .process_into(&frame.rgb, &mut outs[0])
            .map(|t| vec![t])
            .map_err(|e| CliError(format!("frame {}: {e}", frame.number))),
        _ => Ok(vec![None]),
    }
}
