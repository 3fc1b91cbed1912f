//! The timing loop: one configuration's passes, with and without GPU
//! timestamps.

use std::time::Instant;

use riskseg::{BatchItem, Engine, FrameInput, Stream, Timings, FRAMES_IN_FLIGHT};

use super::{median, CliError, CliResult, SizeResult, StageMedians};

/// One measured configuration: streams of one size.
///
/// The measured frames run twice: first without GPU timestamps, for the
/// end-to-end fps (on lavapipe each timestamp is a synchronization point,
/// which a caller who wants no per-stage times does not pay:
/// `Stream::set_timings`), then with them, for the per-stage medians and
/// `fps_timed`. One stream runs the first pass as a camera loop would,
/// with frames in flight (`riskseg::FRAMES_IN_FLIGHT`): frame i + 1 is
/// submitted before frame i is waited for, so its conversion and upload,
/// and frame i's readback, overlap the device's work; the timed pass
/// processes one frame at a time. Batches of several streams are one
/// submission a frame.
pub(super) fn measure(
    engine: &Engine,
    mut streams: Vec<Stream>,
    (width, height): (u32, u32),
    frames: &[Vec<u8>],
    warmup: usize,
    measured: usize,
) -> CliResult<SizeResult> {
    let n_streams = streams.len();
    let npix = width as usize * height as usize;
    let mut outs = vec![vec![0.0f32; npix]; n_streams];
    let len = frames.len().max(1);
    let frame = |i: usize| frames.get(i % len).map(Vec::as_slice).unwrap_or(&[]);
    let ctx = |e: CliError| CliError(format!("{width}x{height}: {e}"));

    let mut step =
        |streams: &mut [Stream], i: usize, timings: &mut Vec<Timings>| -> CliResult<()> {
            if n_streams == 1 {
                let t = streams[0].process_into(frame(i), &mut outs[0])?;
                timings.extend(t);
            } else {
                let mut items: Vec<BatchItem<'_, '_>> = streams
                    .iter_mut()
                    .zip(outs.iter_mut())
                    .enumerate()
                    .map(|(j, (stream, out))| BatchItem {
                        stream,
                        input: FrameInput::rgb(frame(i + j), width),
                        out: out.as_mut_slice(),
                    })
                    .collect();
                let outputs = engine.process_batch(&mut items)?;
                timings.extend(outputs.iter().filter_map(|o| o.timings));
            }
            Ok(())
        };

    // The warm-up frames follow the measured ones in the input, so that
    // the model has formed on frames of its own (the prototype loops stop
    // at the slots in use: a young model is faster) and the measured frames
    // stay the input's first, as for `bgbench.py peers`.
    let mut ignored = Vec::new();
    for s in streams.iter_mut() {
        s.set_timings(false);
    }
    for i in 0..warmup {
        step(&mut streams, measured + n_streams + i, &mut ignored).map_err(ctx)?;
    }
    let mut walls = Vec::with_capacity(measured);
    let t_all = Instant::now();
    if n_streams == 1 {
        // Per frame, the wall time from one output to the next.
        let s = &mut streams[0];
        let rgb = |i: usize| FrameInput::rgb(frame(i), width);
        let fail = |e: riskseg::Error| ctx(e.into());
        let ahead = FRAMES_IN_FLIGHT.min(measured);
        for i in 0..ahead {
            s.submit_input(&rgb(i)).map_err(fail)?;
        }
        let mut out = vec![0.0f32; npix];
        let mut t0 = Instant::now();
        for i in 0..measured {
            s.wait(&mut out).map_err(fail)?;
            if i + ahead < measured {
                s.submit_input(&rgb(i + ahead)).map_err(fail)?;
            }
            walls.push(t0.elapsed().as_secs_f64() * 1e3);
            t0 = Instant::now();
        }
    } else {
        for i in 0..measured {
            let t0 = Instant::now();
            step(&mut streams, i, &mut ignored).map_err(ctx)?;
            walls.push(t0.elapsed().as_secs_f64() * 1e3);
        }
    }
    let seconds = t_all.elapsed().as_secs_f64();
    for s in streams.iter_mut() {
        s.set_timings(true);
    }
    let mut timings = Vec::with_capacity(measured * n_streams);
    let t_timed = Instant::now();
    for i in 0..measured {
        step(&mut streams, i, &mut timings).map_err(ctx)?;
    }
    let seconds_timed = t_timed.elapsed().as_secs_f64();
    let (device_bytes, host_staging_bytes) = streams[0].memory_bytes();
    Ok(SizeResult {
        width,
        height,
        streams: n_streams,
        frames: measured,
        warmup,
        fps: (measured * n_streams) as f64 / seconds.max(1e-9),
        fps_timed: (measured * n_streams) as f64 / seconds_timed.max(1e-9),
        batch_ms: median(&walls),
        gpu: StageMedians::of(&timings),
        bytes_per_pixel: streams[0].bytes_per_pixel(),
        device_bytes,
        host_staging_bytes,
    })
}
