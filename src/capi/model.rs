//! Saving and loading a stream's model to and from a file.

use std::ffi::{c_char, CStr};
use std::path::Path;

use super::handles::{self, Kind};
use super::riskseg_stream;
use super::status::{guard, riskseg_status, Fail};

/// The path a C string names (bytes as they are on Unix).
///
/// # Safety
/// `path` is NULL or a NUL-terminated string.
unsafe fn c_path<'a>(path: *const c_char) -> Result<&'a Path, Fail> {
    if path.is_null() {
        return Err(Fail::null("path"));
    }
    // SAFETY: the caller's contract.
    let bytes = unsafe { CStr::from_ptr(path) }.to_bytes();
    if bytes.is_empty() {
        return Err(Fail::new(
            riskseg_status::InvalidArgument,
            "`path` is empty",
        ));
    }
    #[cfg(unix)]
    {
        use std::os::unix::ffi::OsStrExt;
        Ok(Path::new(std::ffi::OsStr::from_bytes(bytes)))
    }
    #[cfg(not(unix))]
    {
        std::str::from_utf8(bytes)
            .map(Path::new)
            .map_err(|_| Fail::new(riskseg_status::InvalidArgument, "`path` is not valid UTF-8"))
    }
}

/// Saves the stream's whole state (prototypes, weights, frame counter,
/// parameters) to the file `path`, atomically: the file is either the
/// old one or the complete new one. `RISKSEG_STATUS_BUSY` while a frame is
/// in flight; `RISKSEG_STATUS_IO` when the file cannot be written.
///
/// Thread-safety as `riskseg_stream_process`.
///
/// # Safety
/// `stream` is a live stream; `path` is NULL or a NUL-terminated string.
#[no_mangle]
pub unsafe extern "C" fn riskseg_stream_save_model(
    stream: *mut riskseg_stream,
    path: *const c_char,
) -> riskseg_status {
    guard(|| {
        // SAFETY: the caller's contract.
        let h = unsafe { handles::get(stream, Kind::Stream, "stream") }?;
        // SAFETY: the caller's contract.
        let path = unsafe { c_path(path) }?;
        h.lock().stream.save_model(path)?;
        Ok(())
    })
}

/// Replaces the stream's model and frame counter with those saved in the
/// file `path` by `riskseg_stream_save_model`, so the stream continues
/// exactly as the saved one would have. The file is read and checked
/// completely first: on every file error the stream is unchanged.
/// `RISKSEG_STATUS_IO` when the file cannot be read;
/// `RISKSEG_STATUS_BAD_MODEL_FILE` when it is not a valid model file;
/// `RISKSEG_STATUS_MODEL_MISMATCH` when it is for another frame size, k
/// or other parameters; `RISKSEG_STATUS_BUSY` while a frame is in flight.
///
/// Thread-safety as `riskseg_stream_process`.
///
/// # Safety
/// `stream` is a live stream; `path` is NULL or a NUL-terminated string.
#[no_mangle]
pub unsafe extern "C" fn riskseg_stream_load_model(
    stream: *mut riskseg_stream,
    path: *const c_char,
) -> riskseg_status {
    guard(|| {
        // SAFETY: the caller's contract.
        let h = unsafe { handles::get(stream, Kind::Stream, "stream") }?;
        // SAFETY: the caller's contract.
        let path = unsafe { c_path(path) }?;
        h.lock().stream.load_model(path)?;
        Ok(())
    })
}
