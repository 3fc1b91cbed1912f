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
//!
//! [`MAX_K`]: crate::MAX_K

mod crc;
mod file;
mod format;
mod stream;

pub use crc::crc64;
pub use file::{open_stream, read_model_file, write_atomic, write_model_file};
pub use format::{decode, encode};

use std::io;
use std::path::PathBuf;

use crate::layout::Model;
use crate::params::Params;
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
/// Most pixels a file may describe (the limit
/// [`Engine::create_stream`](crate::Engine::create_stream) applies on every
/// device).
pub const MAX_PIXELS: u64 = (u32::MAX / 2) as u64;
/// The largest frame counter a file may hold: 2⁶³ − 1, beyond any stream's
/// life (a larger one can only be damage, and would wrap).
pub const MAX_FRAME_INDEX: u64 = i64::MAX as u64;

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
        "model file checksum mismatch ({region}): stored {stored:#018x}, computed {computed:#018x}"
    )]
    Checksum {
        /// `"header"` or `"file"` (the whole file's).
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
