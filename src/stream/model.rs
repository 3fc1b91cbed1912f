//! A stream's model on the device: cleared, read back in the reference's
//! layout and replaced (src/layout.rs converts).

use super::Stream;
use crate::error::{Error, Result};
use crate::kernels::Buf;
use crate::layout::{self, Model};

impl Stream {
    /// Empties the model: every prototype slot free, every weight 0, frame
    /// counter 0.
    pub fn clear_model(&mut self) -> Result<()> {
        // Every buffer of the model (`fill_buffer` fills them all).
        self.fill_buffer(Buf::Protos, 0)?;
        self.fill_buffer(Buf::Weights, 0)?;
        self.fill_buffer(Buf::Slots, 0)?;
        self.deferred = None;
        self.frame_index = 0;
        Ok(())
    }

    /// Reads the model (prototypes and weights) back from the GPU, in the
    /// reference's layout (prototype-major over all pixels). The last
    /// frame's weight update, which learning leaves to the next frame's
    /// classification, is applied first (one submission), so the model is
    /// the reference's after that frame.
    pub fn model(&mut self) -> Result<Model> {
        self.apply_deferred()?;
        let (n, k) = (self.npix(), self.params.k as usize);
        let chunks = self.chunks;
        let protos = layout::from_device(&self.read_model(Buf::Protos)?, &chunks);
        let weights = layout::from_device(&self.read_model(Buf::Weights)?, &chunks)
            .into_iter()
            .map(f32::from_bits)
            .collect();
        Ok(Model {
            npix: n,
            k,
            protos,
            weights,
        })
    }

    /// The words of every buffer of the model's prototypes or weights.
    fn read_model(&mut self, b: Buf) -> Result<Vec<Vec<u32>>> {
        (0..self.chunks.buffers)
            .map(|j| {
                let buffer = self.model_buffer(b, j);
                let (handle, size) = (buffer.buffer, buffer.size);
                Ok(layout::words(&self.read_raw(handle, size)?))
            })
            .collect()
    }

    /// Replaces the model on the GPU.
    pub fn set_model(&mut self, model: &Model) -> Result<()> {
        let (n, k) = (self.npix(), self.params.k as usize);
        if model.npix != n
            || model.k != k
            || model.protos.len() != n * k
            || model.weights.len() != n * k
        {
            return Err(Error::BufferLength {
                what: "model",
                expected: n * k,
                got: model.protos.len().min(model.weights.len()),
            });
        }
        let weights: Vec<u32> = model.weights.iter().map(|w| w.to_bits()).collect();
        let chunks = self.chunks;
        for (b, words) in [(Buf::Protos, &model.protos), (Buf::Weights, &weights)] {
            for (j, dev) in layout::to_device(words, &chunks).iter().enumerate() {
                let buffer = self.model_buffer(b, j);
                let (handle, size) = (buffer.buffer, buffer.size);
                self.write_raw(handle, size, &layout::bytes(dev))?;
            }
        }
        self.write_buffer(Buf::Slots, &layout::slots_in_use(model))?;
        // The model is replaced whole: the last frame's update is moot.
        self.deferred = None;
        Ok(())
    }
}
