//! Creating the streams (loading the models) and starting the frame
//! readers.

use std::sync::mpsc::{sync_channel, Receiver};
use std::thread;

use riskseg::Engine;

use super::super::frames::{self, Frame, FrameSet};
use super::super::messages;
use super::super::{CliError, CliResult};
use super::{receive, Camera};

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

/// Creates each camera's stream (loading its model), then starts its
/// frame reader and receives its first frame.
pub(super) fn start_streams(engine: &Engine, cams: &mut [Camera]) -> CliResult<()> {
    for cam in cams.iter_mut() {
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
    for cam in cams.iter_mut() {
        let (frames_rx, reader) = spawn_reader(&cam.set, (cam.width, cam.height));
        cam.frames_rx = frames_rx;
        cam.reader = Some(reader);
        let first = receive(&cam.frames_rx)?
            .ok_or_else(|| CliError::file(&cam.set.dir, "frame reader stopped"))?;
        cam.next = Some(first);
    }
    Ok(())
}
