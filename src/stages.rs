//! The four compute stages: push constants and dispatch recording. The
//! math of each is in its shader (glsl/) and its CPU twin (src/reference/).

use ash::vk;

use crate::params::{Criterion, Params};
use crate::reference::learn::FrameLearning;
use crate::vk::command::dispatch_size;

/// The four stages, in pipeline order.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stage {
    /// Scharr-weighted Sobel and edge flags (`glsl/edges4.comp` where the
    /// width is a multiple of 4, else `glsl/edges.comp`).
    Edges,
    /// BNN classification (`glsl/classify4.comp` where the pixel count is
    /// a multiple of 4, else `glsl/classify.comp`).
    Classify,
    /// k_max annealing steps (on CPU devices `glsl/anneal_tiles.comp`; on
    /// GPUs `glsl/anneal.comp` with subgroup shuffles, or
    /// `glsl/anneal_portable.comp`; both include `glsl/anneal.glsl`).
    Anneal,
    /// Conditional or traditional learning (`glsl/learn4.comp`, with
    /// `glsl/replace4.comp` on a GPU, where the pixel count is a multiple
    /// of 4, else `glsl/learn.comp`).
    Learn,
}

/// Push constants of every stage; layout of `Push` in glsl/common.glsl.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default)]
pub struct Push {
    pub width: u32,
    pub height: u32,
    pub npix: u32,
    pub k: u32,
    pub inv_two_sigma2: f32,
    pub active_dist2: u32,
    pub novelty: f32,
    pub edge_threshold: u32,
    pub w_stat: f32,
    pub w_spat: f32,
    pub temperature: f32,
    pub beta: f32,
    pub theta_replace: f32,
    pub w_new: f32,
    pub flags: u32,
    pub inv_k: f32,
    pub k_max: u32,
    pub inv_k_max: f32,
    /// First annealing step of a dispatch.
    pub step0: u32,
    /// Annealing steps of a dispatch.
    pub steps: u32,
    /// Output calibration slope and offset (FLAG_CALIBRATE).
    pub calibration_a: f32,
    pub calibration_b: f32,
    /// Tile height of the tiles annealing kernel (`vk::pipeline::tile_rows`).
    pub tile_rows: u32,
}

const FLAG_CONDITIONAL: u32 = 1;
const FLAG_PAPER_EQ3: u32 = 2;
const FLAG_POSTERIOR: u32 = 4;
const FLAG_CALIBRATE: u32 = 8;
/// classify4: apply the previous frame's deferred weight update first.
pub(crate) const FLAG_PENDING: u32 = 16;
/// classify4: that update alone (a flush), no classification stored.
pub(crate) const FLAG_UPDATE_ONLY: u32 = 32;
/// The frame has no mask and the mask buffer is cleared (glsl/common.glsl
/// `load_mask_if_any`): learn4 and replace4 do not load it.
pub(crate) const FLAG_NO_MASK: u32 = 64;

impl Push {
    pub fn new(params: &Params, width: u32, height: u32, mode: FrameLearning) -> Self {
        let mut flags = 0;
        if mode.conditional {
            flags |= FLAG_CONDITIONAL;
        }
        if mode.posterior {
            flags |= FLAG_POSTERIOR;
        }
        if params.criterion == Criterion::PaperEq3 {
            flags |= FLAG_PAPER_EQ3;
        }
        if params.calibrates() {
            flags |= FLAG_CALIBRATE;
        }
        Push {
            width,
            height,
            npix: width * height,
            k: params.k,
            inv_two_sigma2: params.inv_two_sigma2(),
            active_dist2: params.active_dist2(),
            novelty: params.novelty,
            edge_threshold: params.edge_threshold(),
            w_stat: params.w_stat,
            w_spat: params.w_spat,
            temperature: params.t0,
            beta: params.beta,
            theta_replace: params.theta_replace,
            w_new: mode.w_new,
            flags,
            inv_k: 1.0 / params.k as f32,
            k_max: params.k_max,
            inv_k_max: params.inv_k_max(),
            step0: 0,
            steps: 0,
            calibration_a: params.calibration_a,
            calibration_b: params.calibration_b,
            tile_rows: 0,
        }
    }

    fn bytes(&self) -> &[u8] {
        // SAFETY: repr(C) struct of 4-byte scalars, no padding.
        unsafe {
            std::slice::from_raw_parts(
                (self as *const Push).cast::<u8>(),
                std::mem::size_of::<Push>(),
            )
        }
    }
}

/// Everything needed to record one dispatch.
pub(crate) struct Dispatch<'a> {
    pub device: &'a ash::Device,
    pub cb: vk::CommandBuffer,
    pub layout: vk::PipelineLayout,
    pub workgroup: u32,
    /// The CPU threads a dispatch runs on, 1 on a GPU (`dispatch_size`).
    pub threads: u32,
    pub max_groups: [u32; 3],
}

impl Dispatch<'_> {
    /// Binds `pipeline` and `set`, pushes `push`, dispatches one invocation
    /// per `per_invocation` pixels (1; 4 for the quad shaders, whose
    /// `push.npix` is a multiple of 4; 32 for edges4, one per bit word).
    ///
    /// # Safety
    /// `cb` must be recording; handles must be valid and compatible.
    pub unsafe fn run(
        &self,
        pipeline: vk::Pipeline,
        set: vk::DescriptorSet,
        push: &Push,
        per_invocation: u32,
    ) {
        let items = push.npix.div_ceil(per_invocation);
        let groups = dispatch_size(items, self.workgroup, self.threads, self.max_groups);
        // SAFETY: forwarded from the caller.
        unsafe { self.run_groups(pipeline, set, push, groups) }
    }

    /// As `run`, with an explicit workgroup count.
    ///
    /// # Safety
    /// As `run`.
    pub unsafe fn run_groups(
        &self,
        pipeline: vk::Pipeline,
        set: vk::DescriptorSet,
        push: &Push,
        [x, y, z]: [u32; 3],
    ) {
        // SAFETY: forwarded from the caller.
        unsafe {
            self.bind(pipeline, set, push);
            self.device.cmd_dispatch(self.cb, x, y, z);
        }
    }

    /// # Safety
    /// As `run`.
    unsafe fn bind(&self, pipeline: vk::Pipeline, set: vk::DescriptorSet, push: &Push) {
        // SAFETY: forwarded from the caller.
        unsafe {
            let d = self.device;
            d.cmd_bind_pipeline(self.cb, vk::PipelineBindPoint::COMPUTE, pipeline);
            d.cmd_bind_descriptor_sets(
                self.cb,
                vk::PipelineBindPoint::COMPUTE,
                self.layout,
                0,
                &[set],
                &[],
            );
            d.cmd_push_constants(
                self.cb,
                self.layout,
                vk::ShaderStageFlags::COMPUTE,
                0,
                push.bytes(),
            );
        }
    }
}
