//! The one descriptor-set layout and pipeline layout every kernel shares,
//! and one compute pipeline per [`PipelineSpec`] of the device's profile.

use ash::vk;

use crate::error::{Error, Result, VkCall};
use std::sync::Mutex;

use crate::kernels::{Kernel, PipelineSpec, PUSH_SIZE, SPLIT_MODEL_ID};
use crate::layout::MODEL_CHUNKS;

/// Storage-buffer bindings of the shared set layout (glsl/common.glsl),
/// 0 to `BINDINGS - 1`.
pub(crate) const BINDINGS: u32 = 12;
/// Read-only storage-texel-buffer bindings that follow them, `BINDINGS` to
/// `BINDINGS + TEXEL_BINDINGS - 1`: the views the kernels load through
/// (glsl/common.glsl `*_t`).
pub(crate) const TEXEL_BINDINGS: u32 = 14;

/// The bindings that are arrays of [`MODEL_CHUNKS`] descriptors, one per
/// model buffer (glsl/common.glsl `protos_c`, `weights_c`, `protos4_t`,
/// `weights4_t`).
pub(crate) const MODEL_ARRAYS: [u32; 4] = [1, 2, BINDINGS + 8, BINDINGS + 9];

/// Descriptors of binding `b` in the shared layout.
pub(crate) fn descriptor_count(b: u32) -> u32 {
    if MODEL_ARRAYS.contains(&b) {
        MODEL_CHUNKS as u32
    } else {
        1
    }
}

/// (storage buffers, storage texel buffers) of the shared layout.
pub(crate) fn descriptors() -> (u32, u32) {
    let n = |range: std::ops::Range<u32>| range.map(descriptor_count).sum();
    (n(0..BINDINGS), n(BINDINGS..BINDINGS + TEXEL_BINDINGS))
}

/// The device limits the shared layout needs, or the first it exceeds.
pub(crate) fn check_limits(device: &str, limits: &vk::PhysicalDeviceLimits) -> Result<()> {
    let (storage, texel) = descriptors();
    let needs = [
        (
            "maxPerStageDescriptorStorageBuffers",
            storage,
            limits.max_per_stage_descriptor_storage_buffers,
        ),
        (
            "maxDescriptorSetStorageBuffers",
            storage,
            limits.max_descriptor_set_storage_buffers,
        ),
        (
            "maxPerStageDescriptorStorageImages",
            texel,
            limits.max_per_stage_descriptor_storage_images,
        ),
        (
            "maxDescriptorSetStorageImages",
            texel,
            limits.max_descriptor_set_storage_images,
        ),
        (
            "maxPerStageResources",
            storage + texel,
            limits.max_per_stage_resources,
        ),
    ];
    match needs.iter().find(|(_, need, has)| need > has) {
        Some((name, need, has)) => Err(Error::MissingFeature {
            device: device.to_string(),
            feature: format!("{name} of {need} (it has {has})"),
        }),
        None => Ok(()),
    }
}

/// The pipelines of an engine.
pub(crate) struct Pipelines {
    pub set_layout: vk::DescriptorSetLayout,
    pub layout: vk::PipelineLayout,
    /// (kernel, wide, pipeline), one per spec.
    pipelines: Vec<(Kernel, bool, vk::Pipeline)>,
    /// The model kernels' pipelines for split models
    /// ([`split_pipeline_specs`](crate::kernels::split_pipeline_specs)), built with the first stream that needs
    /// them.
    split: Mutex<Vec<(Kernel, vk::Pipeline)>>,
}

impl Pipelines {
    /// Builds the layouts and a pipeline for every spec.
    pub(crate) fn new(device: &ash::Device, specs: &[PipelineSpec]) -> Result<Self> {
        let mut p = Pipelines {
            set_layout: vk::DescriptorSetLayout::null(),
            layout: vk::PipelineLayout::null(),
            pipelines: Vec::with_capacity(specs.len()),
            split: Mutex::new(Vec::new()),
        };
        // On error, destroy what was made (null handles are ignored).
        match p.build(device, specs) {
            Ok(()) => Ok(p),
            Err(e) => {
                p.destroy(device);
                Err(e)
            }
        }
    }

    /// Builds the split-model pipelines of `specs` unless they exist.
    pub(crate) fn ensure_split(&self, device: &ash::Device, specs: &[PipelineSpec]) -> Result<()> {
        let mut split = self.split.lock().unwrap_or_else(|p| p.into_inner());
        if !split.is_empty() {
            return Ok(());
        }
        for s in specs {
            let pipeline = self.pipeline(device, s.spirv, &s.spec, s.split)?;
            split.push((s.kernel, pipeline));
        }
        Ok(())
    }

    /// The pipeline of `kernel`; with `wide`, its variant for widths that
    /// are a multiple of 4 where it has one; with `split`, its pipeline for
    /// split models where it reads the model.
    pub(crate) fn get(&self, kernel: Kernel, wide: bool, split: bool) -> Result<vk::Pipeline> {
        if split {
            let built = self.split.lock().unwrap_or_else(|p| p.into_inner());
            if let Some(&(_, p)) = built.iter().find(|(k, _)| *k == kernel) {
                return Ok(p);
            }
        }
        let find = |w: bool| {
            self.pipelines
                .iter()
                .find(|(k, kw, _)| *k == kernel && *kw == w)
                .map(|p| p.2)
        };
        (if wide { find(true) } else { None })
            .or_else(|| find(false))
            .ok_or(Error::Internal(kernel.info().name))
    }

    fn build(&mut self, device: &ash::Device, specs: &[PipelineSpec]) -> Result<()> {
        let bindings: Vec<_> = (0..BINDINGS + TEXEL_BINDINGS)
            .map(|b| {
                let ty = if b < BINDINGS {
                    vk::DescriptorType::STORAGE_BUFFER
                } else {
                    vk::DescriptorType::STORAGE_TEXEL_BUFFER
                };
                vk::DescriptorSetLayoutBinding::default()
                    .binding(b)
                    .descriptor_type(ty)
                    .descriptor_count(descriptor_count(b))
                    .stage_flags(vk::ShaderStageFlags::COMPUTE)
            })
            .collect();
        let info = vk::DescriptorSetLayoutCreateInfo::default().bindings(&bindings);
        // SAFETY: valid device and create info.
        self.set_layout = unsafe { device.create_descriptor_set_layout(&info, None) }
            .vk("vkCreateDescriptorSetLayout")?;
        let ranges = [vk::PushConstantRange::default()
            .stage_flags(vk::ShaderStageFlags::COMPUTE)
            .size(PUSH_SIZE)];
        let layouts = [self.set_layout];
        let info = vk::PipelineLayoutCreateInfo::default()
            .set_layouts(&layouts)
            .push_constant_ranges(&ranges);
        // SAFETY: as above.
        self.layout =
            unsafe { device.create_pipeline_layout(&info, None) }.vk("vkCreatePipelineLayout")?;
        for s in specs {
            let pipeline = self.pipeline(device, s.spirv, &s.spec, s.split)?;
            self.pipelines.push((s.kernel, s.wide, pipeline));
        }
        Ok(())
    }

    /// A pipeline of `code` with u32 specialization constants 0, 1, … set
    /// to `spec` (constant 0 is always the workgroup width), and with
    /// `split` `SPLIT_MODEL` set.
    fn pipeline(
        &self,
        device: &ash::Device,
        code: &[u32],
        spec: &[u32],
        split: bool,
    ) -> Result<vk::Pipeline> {
        let info = vk::ShaderModuleCreateInfo::default().code(code);
        // SAFETY: `code` is SPIR-V from build.rs.
        let module =
            unsafe { device.create_shader_module(&info, None) }.vk("vkCreateShaderModule")?;
        let entries: Vec<_> = (0..spec.len() as u32)
            .map(|i| {
                vk::SpecializationMapEntry::default()
                    .constant_id(i)
                    .offset(4 * i)
                    .size(4)
            })
            .collect();
        let mut entries = entries;
        let mut spec = spec.to_vec();
        if split {
            entries.push(
                vk::SpecializationMapEntry::default()
                    .constant_id(SPLIT_MODEL_ID)
                    .offset(4 * spec.len() as u32)
                    .size(4),
            );
            // A bool specialization constant is 4 bytes, VK_TRUE.
            spec.push(vk::TRUE);
        }
        let data: Vec<u8> = spec.iter().flat_map(|v| v.to_ne_bytes()).collect();
        let spec_info = vk::SpecializationInfo::default()
            .map_entries(&entries)
            .data(&data);
        let stage = vk::PipelineShaderStageCreateInfo::default()
            .stage(vk::ShaderStageFlags::COMPUTE)
            .module(module)
            .name(c"main")
            .specialization_info(&spec_info);
        let info = [vk::ComputePipelineCreateInfo::default()
            .stage(stage)
            .layout(self.layout)];
        // SAFETY: valid module and layout.
        let result =
            unsafe { device.create_compute_pipelines(vk::PipelineCache::null(), &info, None) };
        // SAFETY: the module is no longer needed once the pipeline exists.
        unsafe { device.destroy_shader_module(module, None) };
        let pipes = result.map_err(|(_, e)| e).vk("vkCreateComputePipelines")?;
        Ok(pipes[0])
    }

    /// Destroys everything. The device must be idle.
    pub(crate) fn destroy(&mut self, device: &ash::Device) {
        // SAFETY: the caller waited for the device; null handles are no-ops.
        unsafe {
            for (_, _, p) in self.pipelines.drain(..) {
                device.destroy_pipeline(p, None);
            }
            let split = self.split.get_mut().unwrap_or_else(|p| p.into_inner());
            for (_, p) in split.drain(..) {
                device.destroy_pipeline(p, None);
            }
            device.destroy_pipeline_layout(self.layout, None);
            device.destroy_descriptor_set_layout(self.set_layout, None);
        }
        self.layout = vk::PipelineLayout::null();
        self.set_layout = vk::DescriptorSetLayout::null();
    }
}
