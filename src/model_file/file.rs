//! Model files on disk: reading with bounded allocation, atomic writes.

use std::fs::{self, File, OpenOptions};
use std::io::{self, Read, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use super::format::{decode, decode_header, encode};
use super::{ModelFile, ModelFileError, Result, HEADER_LEN};
use crate::engine::Engine;
use crate::stream::Stream;

fn io_err<'a>(path: &'a Path, op: &'static str) -> impl FnOnce(io::Error) -> ModelFileError + 'a {
    move |source| ModelFileError::Io {
        path: path.to_path_buf(),
        op,
        source,
    }
}

/// Reads and decodes a model file. Reads no more than the header says the
/// file holds (plus one byte, to notice trailing garbage), so a hostile
/// header cannot make it allocate more than the file's real size.
pub fn read_model_file(path: &Path) -> Result<ModelFile> {
    let mut f = File::open(path).map_err(io_err(path, "open"))?;
    let mut head = Vec::with_capacity(HEADER_LEN);
    (&mut f)
        .take(HEADER_LEN as u64)
        .read_to_end(&mut head)
        .map_err(io_err(path, "read"))?;
    let limit = match decode_header(&head) {
        // The header alone is complete and sane; its total bounds the read.
        Err(ModelFileError::Truncated { expected, got }) if got == HEADER_LEN as u64 => {
            expected + 1
        }
        Err(e) => return Err(e),
        Ok(_) => 1,
    };
    let mut bytes = head;
    f.take(limit.saturating_sub(HEADER_LEN as u64))
        .read_to_end(&mut bytes)
        .map_err(io_err(path, "read"))?;
    decode(&bytes)
}

static TEMP_COUNTER: AtomicU64 = AtomicU64::new(0);

/// Writes `bytes` to `path` atomically: a new temporary file beside it,
/// written and fsynced, renamed over `path`, then the directory fsynced.
/// On failure the temporary file is removed and `path` is as it was.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let name = path.file_name().ok_or_else(|| ModelFileError::Io {
        path: path.to_path_buf(),
        op: "write",
        source: io::Error::new(io::ErrorKind::InvalidInput, "path has no file name"),
    })?;
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let n = TEMP_COUNTER.fetch_add(1, Ordering::Relaxed);
    let mut tmp_name = std::ffi::OsString::from(".");
    tmp_name.push(name);
    tmp_name.push(format!(".tmp.{}.{n}", std::process::id()));
    let tmp = dir.join(tmp_name);

    let mut f = OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&tmp)
        .map_err(io_err(&tmp, "create"))?;
    let written = f
        .write_all(bytes)
        .map_err(io_err(&tmp, "write"))
        .and_then(|()| f.sync_all().map_err(io_err(&tmp, "fsync")));
    drop(f);
    let renamed = written.and_then(|()| fs::rename(&tmp, path).map_err(io_err(path, "rename")));
    if let Err(e) = renamed {
        // Best effort: the error that matters is the one above.
        let _ = fs::remove_file(&tmp);
        return Err(e);
    }
    sync_dir(&dir)
}

#[cfg(unix)]
fn sync_dir(dir: &Path) -> Result<()> {
    File::open(dir)
        .and_then(|d| d.sync_all())
        .map_err(io_err(dir, "fsync directory"))
}

#[cfg(not(unix))]
fn sync_dir(_dir: &Path) -> Result<()> {
    // Directories cannot be opened for fsync here; the rename is as
    // durable as the platform makes it.
    Ok(())
}

/// Checks `file` ([`ModelFile::check`]), encodes it and writes it
/// atomically ([`write_atomic`]).
pub fn write_model_file(path: &Path, file: &ModelFile) -> Result<()> {
    file.check()?;
    write_atomic(path, &encode(file))
}

/// Creates a stream on `engine` with the frame size and parameters of the
/// model file at `path`, holding its model and frame counter: a stream
/// restarted exactly where the saved one stopped.
pub fn open_stream(engine: &Engine, path: &Path) -> Result<Stream> {
    let file = read_model_file(path)?;
    let mut stream = engine.create_stream(file.width, file.height, &file.params)?;
    stream.set_model(&file.model)?;
    stream.set_frame_index(file.frame_index);
    Ok(stream)
}
