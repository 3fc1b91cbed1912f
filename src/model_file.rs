//! Model files: a stream's whole learned state (prototypes, weights, frame
//! counter, parameters) on disk, so a detector survives restarts.
//!
//! The format (version 1, every integer little-endian; docs/robustness.md
//! has the same table):
//!
//! | offset      | bytes   | field                                            |
//! |-------------|---------|--------------------------------------------------|
//! | 0           | 8       | magic `RISKSEGM`                                 |
//! | 8           | 4       | format version, `1`                              |
//! | 12          | 4       | frame width W (≥ 1)                              |
//! | 16          | 4       | frame height H (≥ 1)                             |
//! | 20          | 4       | prototypes per pixel k (1..=[`MAX_K`])           |
//! | 24          | 8       | frame counter                                    |
//! | 32          | 4       | length P of the parameter text (≤ 64 KiB)        |
//! | 36          | 4       | flags, `0` (reserved)                            |
//! | 40          | 8       | CRC-64/XZ of bytes 0..40 (the fixed header)      |
//! | 48          | P       | parameters, UTF-8 `name=value` lines             |
//! | 48+P        | 4·k·W·H | prototypes, `u32`, prototype-major               |
//! | 48+P+4kWH   | 4·k·W·H | weights, `f32` bits, prototype-major             |
//! | 48+P+8kWH   | 8       | CRC-64/XZ of every byte before it                |
//!
//! The payload is [`Model`]'s `protos` then `weights`, in their order:
//! slot `i` of pixel `p` is element `i·W·H + p`.
//!
//! [`decode`] checks, in this order: magic, version, the header checksum,
//! the header's sizes (against fixed bounds, then against the byte count,
//! before anything is allocated), the file checksum, and the parameter
//! text; only a file that passes everything becomes a [`ModelFile`].
//! Writing ([`write_model_file`], [`Stream::save_model`]) is atomic: a
//! temporary file in the target's directory is written, fsynced and renamed
//! over the target, then the directory is fsynced, so a crash leaves either
//! the old file or the new one, never a mix.

use std::fs::{self, File, OpenOptions};
use std::io::{self, Read, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use crate::engine::Engine;
use crate::params::{Params, MAX_K, PARAM_NAMES};
use crate::reference::Model;
use crate::stream::Stream;

/// The first eight bytes of every model file.
pub const MAGIC: [u8; 8] = *b"RISKSEGM";
/// The format version this build writes and reads.
pub const VERSION: u32 = 1;
/// Bytes before the parameter text (fixed header and its checksum).
pub const HEADER_LEN: usize = 48;
/// Bytes of the trailing file checksum.
pub const TRAILER_LEN: usize = 8;
/// Longest parameter text a file may carry.
pub const MAX_PARAMS_TEXT: u32 = 64 * 1024;
/// Most pixels a file may describe (the limit [`Engine::create_stream`]
/// applies on every device).
pub const MAX_PIXELS: u64 = (u32::MAX / 2) as u64;

/// Everything that can go wrong reading, writing, saving or loading a
/// model file. Whatever the error, a stream that was being loaded into is
/// unchanged.
#[derive(Debug, thiserror::Error)]
pub enum ModelFileError {
    /// A file-system call failed.
    #[error("{op} `{}`: {source}", path.display())]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// What was being done to it.
        op: &'static str,
        /// The operating system's error.
        #[source]
        source: io::Error,
    },
    /// The file ends before the header says it should.
    #[error("model file truncated: {got} bytes, needs {expected}")]
    Truncated {
        /// Bytes needed (at least this many while the header is incomplete).
        expected: u64,
        /// Bytes present.
        got: u64,
    },
    /// The file does not start with [`MAGIC`]: not a model file.
    #[error("not a riskseg model file (magic bytes {found:02x?})")]
    BadMagic {
        /// The first bytes found.
        found: [u8; 8],
    },
    /// A format version this build cannot read.
    #[error("model file format version {found} is not supported (this build reads {supported})")]
    UnsupportedVersion {
        /// The file's version.
        found: u32,
        /// The version this build reads.
        supported: u32,
    },
    /// A checksum does not match: the bytes were altered.
    #[error(
        "model file {region} checksum mismatch: stored {stored:#018x}, computed {computed:#018x}"
    )]
    Checksum {
        /// `"header"` or `"file"`.
        region: &'static str,
        /// The checksum in the file.
        stored: u64,
        /// The checksum of the bytes read.
        computed: u64,
    },
    /// The file's frame size or k differs from the stream's.
    #[error(
        "model file is for {file_width}x{file_height} frames with k={file_k}, \
         the stream is {width}x{height} with k={k}"
    )]
    SizeMismatch {
        /// Width in the file.
        file_width: u32,
        /// Height in the file.
        file_height: u32,
        /// k in the file.
        file_k: u32,
        /// The stream's width.
        width: u32,
        /// The stream's height.
        height: u32,
        /// The stream's k.
        k: u32,
    },
    /// The file's parameters differ from the stream's (beyond k).
    #[error("model file parameters differ from the stream's: {}", differences.join(", "))]
    ParamsMismatch {
        /// One `name: file VALUE, stream VALUE` per differing parameter.
        differences: Vec<String>,
    },
    /// The checksums pass but the content is invalid (a header value out of
    /// range, bad parameter text, bytes after the end).
    #[error("corrupt model file: {0}")]
    Corrupt(String),
    /// A [`ModelFile`] handed to [`write_model_file`] contradicts itself.
    #[error("inconsistent model to write: {0}")]
    Inconsistent(String),
    /// The engine failed reading or writing the stream's model.
    #[error(transparent)]
    Engine(#[from] crate::Error),
}

/// `Result` with [`ModelFileError`].
pub type Result<T, E = ModelFileError> = std::result::Result<T, E>;

/// A stream's whole state, as stored in a model file.
#[derive(Clone, Debug, PartialEq)]
pub struct ModelFile {
    /// Frame width in pixels.
    pub width: u32,
    /// Frame height in pixels.
    pub height: u32,
    /// Frames processed (decides the bootstrap phase).
    pub frame_index: u64,
    /// The stream's parameters (`params.k == model.k`).
    pub params: Params,
    /// Prototypes and weights, `model.npix == width·height`.
    pub model: Model,
}

impl ModelFile {
    /// The state of `stream`, read back from the GPU. Fails while a frame
    /// is in flight.
    pub fn from_stream(stream: &mut Stream) -> Result<ModelFile> {
        Ok(ModelFile {
            width: stream.width(),
            height: stream.height(),
            frame_index: stream.frame_index(),
            params: stream.params().clone(),
            model: stream.model()?,
        })
    }

    /// Checks that sizes, k and lengths agree and the parameters are valid:
    /// what [`encode`] needs to produce a file [`decode`] accepts.
    pub fn check(&self) -> Result<()> {
        let bad = |s: String| Err(ModelFileError::Inconsistent(s));
        if self.width == 0 || self.height == 0 {
            return bad(format!("frame size {}x{}", self.width, self.height));
        }
        let npix = u64::from(self.width) * u64::from(self.height);
        if npix > MAX_PIXELS {
            return bad(format!("{npix} pixels, over {MAX_PIXELS}"));
        }
        if let Err(e) = self.params.validate() {
            return bad(e.to_string());
        }
        let k = self.params.k as usize;
        let m = &self.model;
        if m.k != k {
            return bad(format!("model k {} but params k {k}", m.k));
        }
        if m.npix as u64 != npix {
            return bad(format!("model has {} pixels, frame has {npix}", m.npix));
        }
        let n = m.npix * k;
        if m.protos.len() != n || m.weights.len() != n {
            return bad(format!(
                "{} prototypes and {} weights, expected {n} each",
                m.protos.len(),
                m.weights.len()
            ));
        }
        check_content(m).map_err(ModelFileError::Inconsistent)
    }
}

/// What learning can produce: every weight in [0, 1] (so finite), every
/// prototype's alpha byte 0 (empty) or 255 (occupied).
fn check_content(m: &Model) -> std::result::Result<(), String> {
    if let Some(i) = m.weights.iter().position(|w| !(0.0..=1.0).contains(w)) {
        return Err(format!("weight {i} is {}, outside [0, 1]", m.weights[i]));
    }
    if let Some(i) = m.protos.iter().position(|q| !matches!(q >> 24, 0 | 0xFF)) {
        return Err(format!(
            "prototype {i} is {:#010x}: alpha neither 0 nor 255",
            m.protos[i]
        ));
    }
    Ok(())
}

// ---------------------------------------------------------------- checksum

/// CRC-64/XZ (ECMA-182 polynomial, reflected, init and final xor all ones).
const CRC64_POLY: u64 = 0xC96C_5795_D787_0F42;

const CRC64_TABLE: [u64; 256] = {
    let mut t = [0u64; 256];
    let mut i = 0;
    while i < 256 {
        let mut c = i as u64;
        let mut b = 0;
        while b < 8 {
            c = if c & 1 == 1 {
                (c >> 1) ^ CRC64_POLY
            } else {
                c >> 1
            };
            b += 1;
        }
        t[i] = c;
        i += 1;
    }
    t
};

/// CRC-64/XZ of `bytes` (check value of `b"123456789"`:
/// `0x995d_c9bb_df19_39fa`).
pub fn crc64(bytes: &[u8]) -> u64 {
    !bytes.iter().fold(!0u64, |c, &b| {
        CRC64_TABLE[((c ^ u64::from(b)) & 0xFF) as usize] ^ (c >> 8)
    })
}

// ---------------------------------------------------------------- encode

fn params_text(params: &Params) -> String {
    params
        .entries()
        .iter()
        .map(|(n, v)| format!("{n}={v}\n"))
        .collect()
}

/// The bytes of a model file. Writes whatever `file` holds; a file that
/// fails [`ModelFile::check`] does not decode.
pub fn encode(file: &ModelFile) -> Vec<u8> {
    let text = params_text(&file.params);
    let m = &file.model;
    let cap = HEADER_LEN + text.len() + 4 * (m.protos.len() + m.weights.len()) + TRAILER_LEN;
    let mut out = Vec::with_capacity(cap);
    out.extend_from_slice(&MAGIC);
    out.extend_from_slice(&VERSION.to_le_bytes());
    out.extend_from_slice(&file.width.to_le_bytes());
    out.extend_from_slice(&file.height.to_le_bytes());
    out.extend_from_slice(&(m.k as u32).to_le_bytes());
    out.extend_from_slice(&file.frame_index.to_le_bytes());
    out.extend_from_slice(&(text.len() as u32).to_le_bytes());
    out.extend_from_slice(&0u32.to_le_bytes());
    let header_crc = crc64(&out);
    out.extend_from_slice(&header_crc.to_le_bytes());
    out.extend_from_slice(text.as_bytes());
    for p in &m.protos {
        out.extend_from_slice(&p.to_le_bytes());
    }
    for w in &m.weights {
        out.extend_from_slice(&w.to_bits().to_le_bytes());
    }
    let file_crc = crc64(&out);
    out.extend_from_slice(&file_crc.to_le_bytes());
    out
}

// ---------------------------------------------------------------- decode

fn u32_at(b: &[u8], at: usize) -> u32 {
    let mut w = [0u8; 4];
    w.copy_from_slice(&b[at..at + 4]);
    u32::from_le_bytes(w)
}

fn u64_at(b: &[u8], at: usize) -> u64 {
    let mut w = [0u8; 8];
    w.copy_from_slice(&b[at..at + 8]);
    u64::from_le_bytes(w)
}

/// What the fixed header says, once magic, version and header checksum
/// have passed and the sizes are within bounds.
struct Header {
    width: u32,
    height: u32,
    k: u32,
    frame_index: u64,
    params_len: usize,
    npix: usize,
}

fn truncated(expected: usize, got: usize) -> ModelFileError {
    ModelFileError::Truncated {
        expected: expected as u64,
        got: got as u64,
    }
}

fn decode_header(bytes: &[u8]) -> Result<Header> {
    let got = bytes.len();
    if got < MAGIC.len() {
        return Err(truncated(HEADER_LEN + TRAILER_LEN, got));
    }
    if bytes[..8] != MAGIC {
        let mut found = [0u8; 8];
        found.copy_from_slice(&bytes[..8]);
        return Err(ModelFileError::BadMagic { found });
    }
    if got < 12 {
        return Err(truncated(HEADER_LEN + TRAILER_LEN, got));
    }
    let version = u32_at(bytes, 8);
    if version != VERSION {
        return Err(ModelFileError::UnsupportedVersion {
            found: version,
            supported: VERSION,
        });
    }
    if got < HEADER_LEN {
        return Err(truncated(HEADER_LEN + TRAILER_LEN, got));
    }
    let stored = u64_at(bytes, 40);
    let computed = crc64(&bytes[..40]);
    if stored != computed {
        return Err(ModelFileError::Checksum {
            region: "header",
            stored,
            computed,
        });
    }
    let (width, height, k) = (u32_at(bytes, 12), u32_at(bytes, 16), u32_at(bytes, 20));
    let frame_index = u64_at(bytes, 24);
    let params_len = u32_at(bytes, 32);
    let flags = u32_at(bytes, 36);
    let corrupt = |s: String| Err(ModelFileError::Corrupt(s));
    if flags != 0 {
        return corrupt(format!("reserved flags {flags:#x} are not 0"));
    }
    if width == 0 || height == 0 {
        return corrupt(format!("frame size {width}x{height}"));
    }
    let npix = u64::from(width) * u64::from(height);
    if npix > MAX_PIXELS {
        return corrupt(format!("{width}x{height} is over {MAX_PIXELS} pixels"));
    }
    if k == 0 || k > MAX_K {
        return corrupt(format!("k = {k} is outside 1..={MAX_K}"));
    }
    if params_len > MAX_PARAMS_TEXT {
        return corrupt(format!(
            "parameter text of {params_len} bytes, over {MAX_PARAMS_TEXT}"
        ));
    }
    // Bounded above by 48 + 64 Ki + 8·16·2^31 + 8 < 2^39: no overflow in u64.
    let total =
        HEADER_LEN as u64 + u64::from(params_len) + 8 * u64::from(k) * npix + TRAILER_LEN as u64;
    if (got as u64) < total {
        return Err(ModelFileError::Truncated {
            expected: total,
            got: got as u64,
        });
    }
    if got as u64 > total {
        return corrupt(format!(
            "{} bytes after the end of the model",
            got as u64 - total
        ));
    }
    // `total` fits in memory (it is `bytes.len()`), so these do too.
    Ok(Header {
        width,
        height,
        k,
        frame_index,
        params_len: params_len as usize,
        npix: npix as usize,
    })
}

fn decode_params(text: &[u8]) -> Result<Params> {
    let corrupt = |s: String| ModelFileError::Corrupt(s);
    let text = std::str::from_utf8(text)
        .map_err(|e| corrupt(format!("parameter text is not UTF-8: {e}")))?;
    let mut params = Params::default();
    let mut seen = [false; PARAM_NAMES.len()];
    for line in text.lines() {
        let (name, value) = line
            .split_once('=')
            .ok_or_else(|| corrupt(format!("parameter line `{line}` has no `=`")))?;
        let i = PARAM_NAMES
            .iter()
            .position(|n| *n == name)
            .ok_or_else(|| corrupt(format!("unknown parameter `{name}`")))?;
        if seen[i] {
            return Err(corrupt(format!("parameter `{name}` appears twice")));
        }
        seen[i] = true;
        params
            .set(name, value)
            .map_err(|e| corrupt(e.to_string()))?;
    }
    // Files written before the output calibration existed lack its two
    // names: their streams reported the raw p, so the map stays off.
    for (name, off) in [("calibration_a", "1"), ("calibration_b", "0")] {
        if let Some(i) = PARAM_NAMES.iter().position(|n| *n == name) {
            if !seen[i] {
                seen[i] = true;
                params.set(name, off).map_err(|e| corrupt(e.to_string()))?;
            }
        }
    }
    if let Some(i) = seen.iter().position(|s| !s) {
        return Err(corrupt(format!(
            "parameter `{}` is missing",
            PARAM_NAMES[i]
        )));
    }
    params.validate().map_err(|e| corrupt(e.to_string()))?;
    Ok(params)
}

/// Parses and checks a model file's bytes. Never panics and never
/// allocates more than the input's size, whatever the bytes.
pub fn decode(bytes: &[u8]) -> Result<ModelFile> {
    let h = decode_header(bytes)?;
    let body = bytes.len() - TRAILER_LEN;
    let stored = u64_at(bytes, body);
    let computed = crc64(&bytes[..body]);
    if stored != computed {
        return Err(ModelFileError::Checksum {
            region: "file",
            stored,
            computed,
        });
    }
    let text_end = HEADER_LEN + h.params_len;
    let params = decode_params(&bytes[HEADER_LEN..text_end])?;
    if params.k != h.k {
        return Err(ModelFileError::Corrupt(format!(
            "header k = {} but parameter k = {}",
            h.k, params.k
        )));
    }
    let n = h.npix * h.k as usize;
    let payload = &bytes[text_end..body];
    let (pb, wb) = payload
        .split_at_checked(4 * n)
        .ok_or_else(|| ModelFileError::Corrupt("payload shorter than its header says".into()))?;
    let protos = pb
        .chunks_exact(4)
        .map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect();
    let weights = wb
        .chunks_exact(4)
        .map(|c| f32::from_bits(u32::from_le_bytes([c[0], c[1], c[2], c[3]])))
        .collect();
    let model = Model {
        npix: h.npix,
        k: h.k as usize,
        protos,
        weights,
    };
    check_content(&model).map_err(ModelFileError::Corrupt)?;
    Ok(ModelFile {
        width: h.width,
        height: h.height,
        frame_index: h.frame_index,
        params,
        model,
    })
}

// ---------------------------------------------------------------- files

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

fn params_differences(file: &Params, stream: &Params) -> Vec<String> {
    file.entries()
        .into_iter()
        .zip(stream.entries())
        .filter(|((_, a), (_, b))| a != b)
        .map(|((name, a), (_, b))| format!("{name}: file {a}, stream {b}"))
        .collect()
}

impl Stream {
    /// Saves this stream's whole state (prototypes, weights, frame counter,
    /// parameters) to `path`, atomically: the file at `path` is either the
    /// old one or the complete new one, whatever happens. Fails while a
    /// frame is in flight.
    pub fn save_model(&mut self, path: &Path) -> Result<()> {
        let file = ModelFile::from_stream(self)?;
        write_model_file(path, &file)
    }

    /// Replaces this stream's model and frame counter with the file's.
    ///
    /// The file must be for this stream's frame size and k
    /// ([`ModelFileError::SizeMismatch`]) and carry exactly this stream's
    /// parameters ([`ModelFileError::ParamsMismatch`], listing each
    /// difference): a model learned under other parameters would not
    /// continue the run it came from. To restart a stream with the file's
    /// own parameters, use [`open_stream`] (or [`read_model_file`] and
    /// create the stream from its `params`).
    ///
    /// The file is read and checked completely before the stream is
    /// touched, so every file error leaves the stream's model and frame
    /// counter as they were. If the GPU upload itself fails, the previous
    /// model is put back (best effort) and the engine's error returned.
    pub fn load_model(&mut self, path: &Path) -> Result<()> {
        let file = read_model_file(path)?;
        self.load_model_file(&file)
    }

    /// As [`Stream::load_model`], from an already decoded file.
    pub fn load_model_file(&mut self, file: &ModelFile) -> Result<()> {
        file.check().map_err(|e| match e {
            ModelFileError::Inconsistent(s) => ModelFileError::Corrupt(s),
            e => e,
        })?;
        let (w, h, k) = (self.width(), self.height(), self.params().k);
        if (file.width, file.height, file.params.k) != (w, h, k) {
            return Err(ModelFileError::SizeMismatch {
                file_width: file.width,
                file_height: file.height,
                file_k: file.params.k,
                width: w,
                height: h,
                k,
            });
        }
        let differences = params_differences(&file.params, self.params());
        if !differences.is_empty() {
            return Err(ModelFileError::ParamsMismatch { differences });
        }
        let before = self.model()?;
        if let Err(e) = self.set_model(&file.model) {
            let _ = self.set_model(&before);
            return Err(e.into());
        }
        self.set_frame_index(file.frame_index);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn small() -> ModelFile {
        let params = Params {
            k: 3,
            ..Params::default()
        };
        let npix = 4 * 2;
        let n = npix * 3;
        ModelFile {
            width: 4,
            height: 2,
            frame_index: 77,
            params,
            model: Model {
                npix,
                k: 3,
                protos: (0..n as u32)
                    .map(|i| {
                        if i % 3 == 0 {
                            0
                        } else {
                            0xFF00_0000 | (i * 0x0103)
                        }
                    })
                    .collect(),
                weights: (0..n).map(|i| i as f32 / n as f32).collect(),
            },
        }
    }

    #[test]
    fn crc64_check_value() {
        assert_eq!(crc64(b"123456789"), 0x995D_C9BB_DF19_39FA);
        assert_eq!(crc64(b""), 0);
    }

    #[test]
    fn round_trip() {
        let f = small();
        assert!(f.check().is_ok());
        let bytes = encode(&f);
        let g = decode(&bytes);
        assert!(matches!(g, Ok(ref g) if *g == f), "{g:?}");
    }

    #[test]
    fn every_truncation_fails() {
        let bytes = encode(&small());
        for n in 0..bytes.len() {
            let r = decode(&bytes[..n]);
            assert!(
                matches!(r, Err(ModelFileError::Truncated { .. })),
                "length {n}: {r:?}"
            );
        }
    }

    #[test]
    fn every_flipped_bit_fails() {
        let bytes = encode(&small());
        for i in 0..bytes.len() {
            for bit in 0..8 {
                let mut b = bytes.clone();
                b[i] ^= 1 << bit;
                assert!(decode(&b).is_err(), "byte {i} bit {bit}");
            }
        }
    }

    #[test]
    fn hostile_sizes_are_refused_before_allocation() {
        let mut bytes = encode(&small());
        bytes[12..16].copy_from_slice(&u32::MAX.to_le_bytes());
        bytes[16..20].copy_from_slice(&2u32.to_le_bytes());
        bytes[20..24].copy_from_slice(&16u32.to_le_bytes());
        let crc = crc64(&bytes[..40]);
        bytes[40..48].copy_from_slice(&crc.to_le_bytes());
        // u32::MAX·2 pixels exceed MAX_PIXELS.
        assert!(matches!(decode(&bytes), Err(ModelFileError::Corrupt(_))));
        bytes[12..16].copy_from_slice(&40_000u32.to_le_bytes());
        bytes[16..20].copy_from_slice(&40_000u32.to_le_bytes());
        let crc = crc64(&bytes[..40]);
        bytes[40..48].copy_from_slice(&crc.to_le_bytes());
        assert!(matches!(
            decode(&bytes),
            Err(ModelFileError::Truncated { expected, .. }) if expected > 1 << 34
        ));
    }
}
