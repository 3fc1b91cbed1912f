//! Saving and loading a [`Stream`]'s model.

use std::path::Path;

use super::file::{read_model_file, write_model_file};
use super::{ModelFile, ModelFileError, Result};
use crate::params::Params;
use crate::stream::Stream;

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
    /// own parameters, use [`open_stream`](super::open_stream) (or [`read_model_file`] and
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
