//! One frame on each of several streams in one queue submission.

use std::ffi::c_void;
use std::sync::MutexGuard;

use super::buffers::{frame_input, InfoOut};
use super::handles::{self, Kind};
use super::status::{guard, riskseg_status, Fail};
use super::types::*;
use super::{riskseg_engine, riskseg_stream, StreamState};
use crate::BatchItem;

/// Processes one frame on each of `count` streams of this engine in one
/// queue submission and waits: `frames[i]` goes to `streams[i]`, its
/// p(obstacle) to `outs[i]` (tight row-major `float`, `width * height` of
/// that stream, aligned to `float`), its info to `infos[i]` (`infos` may
/// be NULL; else every `struct_size` and `version` must be set). The
/// results are bit-identical to processing each stream alone. Streams may
/// have different sizes; a stream given twice, or one of another engine,
/// is `RISKSEG_STATUS_INVALID_ARGUMENT`. On an argument error nothing is
/// submitted and every stream keeps its state. `count` 0 does nothing.
///
/// Thread-safe for the engine; each stream as in `riskseg_stream_process`
/// (the streams are locked in a fixed order, so concurrent batches over
/// shared streams do not deadlock). The engine's queue is used as in
/// `riskseg_stream_process`.
///
/// # Safety
/// `engine` is a live engine; `streams`, `frames` and `outs` are NULL or
/// arrays of `count` entries of live streams, filled `riskseg_frame`s (as
/// in `riskseg_stream_submit2`) and writable outputs; `infos` is NULL or
/// an array of `count` `riskseg_frame_info` with their first two fields
/// set.
#[no_mangle]
pub unsafe extern "C" fn riskseg_engine_process_batch(
    engine: *const riskseg_engine,
    count: usize,
    streams: *const *mut riskseg_stream,
    frames: *const *const riskseg_frame,
    outs: *const *mut f32,
    infos: *mut riskseg_frame_info,
) -> riskseg_status {
    guard(|| {
        // SAFETY: the caller's contract.
        let e = unsafe { handles::get(engine, Kind::Engine, "engine") }?;
        if count == 0 {
            return Ok(());
        }
        for (p, what) in [
            (streams as *const c_void, "streams"),
            (frames as *const c_void, "frames"),
            (outs as *const c_void, "outs"),
        ] {
            if p.is_null() {
                return Err(Fail::null(what));
            }
        }
        // SAFETY: the caller's contract: `count` entries each.
        let (streams, frames, outs) = unsafe {
            (
                std::slice::from_raw_parts(streams, count),
                std::slice::from_raw_parts(frames, count),
                std::slice::from_raw_parts(outs, count),
            )
        };
        let mut handles = Vec::with_capacity(count);
        for (i, &s) in streams.iter().enumerate() {
            // SAFETY: the caller's contract.
            handles.push(unsafe { handles::get(s, Kind::Stream, &format!("streams[{i}]")) }?);
        }
        let mut order: Vec<usize> = (0..count).collect();
        order.sort_by_key(|&i| streams[i] as usize);
        if let Some(w) = order.windows(2).find(|w| streams[w[0]] == streams[w[1]]) {
            return Err(Fail::new(
                riskseg_status::InvalidArgument,
                format!(
                    "streams[{}] and streams[{}] are the same stream; a batch takes one \
                     frame per stream",
                    w[0].min(w[1]),
                    w[0].max(w[1])
                ),
            ));
        }
        // The entries are `struct_size` of the first apart: a program built
        // against an older header has an array of the older, smaller struct.
        let mut info_outs = Vec::with_capacity(if infos.is_null() { 0 } else { count });
        if !infos.is_null() {
            // SAFETY: the caller's contract: `count` entries, the first
            // with its first two fields set.
            let first = unsafe { InfoOut::check(infos, "infos[0]") }?;
            for i in 0..count {
                let at =
                    (infos as *mut u8).wrapping_add(i * first.size()) as *mut riskseg_frame_info;
                // SAFETY: the caller's contract: `count` entries of that size.
                let info = unsafe { InfoOut::check(at, &format!("infos[{i}]")) }?;
                if info.size() != first.size() {
                    return Err(Fail::new(
                        riskseg_status::StructVersion,
                        format!(
                            "infos[{i}] has struct_size {}, infos[0] {}: an array's entries \
                             are of one type",
                            info.size(),
                            first.size()
                        ),
                    ));
                }
                info_outs.push(info);
            }
        }
        // Lock in address order; then put the guards back in call order.
        let mut slots: Vec<Option<MutexGuard<'_, StreamState>>> =
            (0..count).map(|_| None).collect();
        for &i in &order {
            slots[i] = Some(handles[i].lock());
        }
        let mut guards: Vec<MutexGuard<'_, StreamState>> = slots.into_iter().flatten().collect();
        let mut items = Vec::with_capacity(count);
        for (i, g) in guards.iter_mut().enumerate() {
            let st: &mut StreamState = g;
            // SAFETY: the caller's contract.
            let input = unsafe { frame_input(&st.stream, frames[i], &format!("frames[{i}]")) }?;
            let out = outs[i];
            if out.is_null() {
                return Err(Fail::null(&format!("outs[{i}]")));
            }
            if (out as usize) % align_of::<f32>() != 0 {
                return Err(Fail::new(
                    riskseg_status::InvalidArgument,
                    format!("outs[{i}] is not aligned to {} bytes", align_of::<f32>()),
                ));
            }
            let n = st.stream.width() as usize * st.stream.height() as usize;
            // SAFETY: the caller's contract: `n` writable floats, aligned.
            let out = unsafe { std::slice::from_raw_parts_mut(out, n) };
            items.push(BatchItem {
                stream: &mut st.stream,
                input,
                out,
            });
        }
        let results = e.engine.process_batch(&mut items)?;
        for (info, o) in info_outs.iter().zip(&results) {
            // SAFETY: checked above.
            unsafe { info.put(o) };
        }
        Ok(())
    })
}
