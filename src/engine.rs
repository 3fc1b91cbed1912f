//! The engine: one Vulkan device, its queue, allocator and pipelines
//! (src/context.rs), shared by every stream created from it.

use std::mem::ManuallyDrop;
use std::sync::atomic::AtomicU64;
use std::sync::{Arc, Mutex};

use ash::vk;
use gpu_allocator::vulkan::{Allocator, AllocatorCreateDesc};

use crate::context::Context;
use crate::error::{Error, Result, VkCall};
use crate::kernels::pipeline_specs;
use crate::params::Params;
use crate::profile::{GpuPaths, Profile};
use crate::stream::{FrameInput, FrameOutput, Stream};
use crate::vk::command::Sync2;
use crate::vk::device::{self, DeviceInfo, DeviceSelector};
use crate::vk::instance::{Instance, InstanceConfig};
use crate::vk::pipeline::Pipelines;

/// Environment variable that turns validation (with synchronization
/// validation) on for every engine: `RISKSEG_VALIDATION=1`.
pub const VALIDATION_ENV: &str = "RISKSEG_VALIDATION";

/// One stream's frame in [`Engine::process_batch`].
pub struct BatchItem<'s, 'a> {
    /// The stream (of the same engine).
    pub stream: &'s mut Stream,
    /// Its frame.
    pub input: FrameInput<'a>,
    /// Where its p(obstacle) goes (`width·height`).
    pub out: &'a mut [f32],
}

/// A caller's Vulkan objects for [`Engine::from_external`].
#[derive(Clone, Copy, Debug)]
pub struct ExternalDevice {
    /// The loader's `vkGetInstanceProcAddr`.
    pub get_instance_proc_addr: vk::PFN_vkGetInstanceProcAddr,
    /// The caller's instance.
    pub instance: vk::Instance,
    /// The physical device `device` was made from.
    pub physical_device: vk::PhysicalDevice,
    /// The caller's device.
    pub device: vk::Device,
    /// A queue family of `device` with compute.
    pub queue_family: u32,
    /// A queue of that family.
    pub queue: vk::Queue,
}

/// How an engine is created. New fields may be added: start from
/// `EngineConfig::default()` or [`EngineConfig::validated`] and set fields.
#[derive(Clone, Debug, Default)]
#[non_exhaustive]
pub struct EngineConfig {
    /// Which Vulkan device.
    pub device: DeviceSelector,
    /// Enable the Khronos validation layer and record its error messages
    /// (see [`Engine::take_validation_errors`]). Also on when
    /// `RISKSEG_VALIDATION=1`.
    pub validation: bool,
    /// With validation, also enable synchronization validation.
    pub sync_validation: bool,
    /// Never use subgroup operations, even where the device has them
    /// (the annealing kernel's portable build).
    pub disable_subgroups: bool,
}

impl EngineConfig {
    /// Validation and synchronization validation on: what tests use.
    pub fn validated() -> Self {
        EngineConfig {
            validation: true,
            sync_validation: true,
            ..Default::default()
        }
    }
}

/// A Vulkan device ready to run riskseg streams.
pub struct Engine {
    pub(crate) ctx: Arc<Context>,
}

fn env_validation() -> bool {
    std::env::var(VALIDATION_ENV).is_ok_and(|v| v == "1" || v.eq_ignore_ascii_case("true"))
}

impl Engine {
    /// Creates an engine on the device `config` selects.
    pub fn new(config: &EngineConfig) -> Result<Engine> {
        Self::with_paths(config, GpuPaths::default())
    }

    /// [`Engine::new`], forcing the GPU paths `force` on any device.
    pub(crate) fn with_paths(config: &EngineConfig, force: GpuPaths) -> Result<Engine> {
        let env = env_validation();
        let instance = Instance::new(InstanceConfig {
            validation: config.validation || env,
            sync_validation: config.sync_validation || env,
        })?;
        let devices = device::enumerate(&instance.instance)?;
        let (pd, caps) = device::select(devices, &config.device)?;
        let device = device::create(&instance.instance, pd, &caps)?;
        // SAFETY: the queue family and index were requested at device creation.
        let queue = unsafe { device.get_device_queue(caps.queue_family, 0) };
        let profile = Profile::new(&caps, config.disable_subgroups, force);
        Self::build(instance, pd, caps, device, queue, true, profile)
    }

    /// Creates an engine on the caller's Vulkan objects, owning none of
    /// them: riskseg makes its buffers, pipelines and command pools on
    /// `device` and submits to `queue` whenever it runs work of its own
    /// (stream creation, frames, batches, model reads and writes), or
    /// records into the caller's command buffers
    /// ([`crate::Stream::record_into`], which never submits).
    ///
    /// # Safety
    /// The handles must be valid, belong together, and outlive the engine
    /// and its streams. The device must have been created with Vulkan 1.2
    /// or newer, `storageBuffer8BitAccess`, and `synchronization2` (core 1.3
    /// feature, or VK_KHR_synchronization2 enabled). `queue` must be of
    /// `queue_family`, which must support compute; the caller must not use
    /// `queue` from another thread while riskseg submits to it.
    pub unsafe fn from_external(ext: &ExternalDevice) -> Result<Engine> {
        // SAFETY: forwarded from the caller.
        let instance = unsafe { Instance::external(ext.get_instance_proc_addr, ext.instance) }?;
        let mut caps = device::caps(&instance.instance, ext.physical_device, 0);
        if let Err(feature) = &caps.info.usable {
            return Err(Error::MissingFeature {
                device: caps.info.name.clone(),
                feature: feature.clone(),
            });
        }
        caps.queue_family = ext.queue_family;
        // SAFETY: as above.
        let device = unsafe { ash::Device::load(instance.instance.fp_v1_0(), ext.device) };
        let profile = Profile::new(&caps, false, GpuPaths::default());
        Self::build(
            instance,
            ext.physical_device,
            caps,
            device,
            ext.queue,
            false,
            profile,
        )
    }

    fn build(
        instance: Instance,
        pd: vk::PhysicalDevice,
        caps: device::Caps,
        device: ash::Device,
        queue: vk::Queue,
        owns_device: bool,
        profile: Profile,
    ) -> Result<Engine> {
        // On failure, destroy the device (if ours) before the instance drops.
        let cleanup = |device: &ash::Device| {
            if owns_device {
                // SAFETY: nothing made from the device is alive.
                unsafe { device.destroy_device(None) }
            }
        };
        if let Err(e) = crate::vk::pipeline::check_limits(&caps.info.name, &caps.props.limits) {
            cleanup(&device);
            return Err(e);
        }
        let allocator = match Allocator::new(&AllocatorCreateDesc {
            instance: instance.instance.clone(),
            device: device.clone(),
            physical_device: pd,
            debug_settings: Default::default(),
            buffer_device_address: false,
            allocation_sizes: Default::default(),
        }) {
            Ok(a) => a,
            Err(source) => {
                cleanup(&device);
                return Err(Error::Allocation {
                    what: "allocator",
                    source,
                });
            }
        };
        let pipelines = match Pipelines::new(&device, &pipeline_specs(&profile)) {
            Ok(p) => p,
            Err(e) => {
                drop(allocator);
                cleanup(&device);
                return Err(e);
            }
        };
        let sync2 = Sync2::new(&instance.instance, &device, caps.core_sync2);
        // SAFETY: valid device.
        let batch_fence =
            match unsafe { device.create_fence(&vk::FenceCreateInfo::default(), None) } {
                Ok(f) => f,
                Err(result) => {
                    let mut pipelines = pipelines;
                    pipelines.destroy(&device);
                    drop(allocator);
                    cleanup(&device);
                    return Err(Error::Vulkan {
                        call: "vkCreateFence",
                        result,
                    });
                }
            };
        let bits = caps.timestamp_bits;
        let ctx = Context {
            device,
            queue: Mutex::new(queue),
            queue_family: caps.queue_family,
            sync2,
            allocator: Mutex::new(ManuallyDrop::new(allocator)),
            pipelines,
            profile,
            info: caps.info,
            limits: caps.props.limits,
            model_chunk_cap: AtomicU64::new(u64::MAX),
            timestamps: bits > 0,
            timestamp_mask: if bits >= 64 {
                u64::MAX
            } else {
                (1u64 << bits) - 1
            },
            owns_device,
            batch_fence: Mutex::new(batch_fence),
            instance,
        };
        Ok(Engine { ctx: Arc::new(ctx) })
    }

    /// Lists every Vulkan device and the index `DeviceSelector::Auto` would
    /// pick (None if no device is usable).
    pub fn devices() -> Result<(Vec<DeviceInfo>, Option<usize>)> {
        let instance = Instance::new(InstanceConfig::default())?;
        let devices = device::enumerate(&instance.instance)?;
        let infos: Vec<DeviceInfo> = devices.iter().map(|(_, c)| c.info.clone()).collect();
        let pick = device::select(devices, &DeviceSelector::Auto)
            .ok()
            .map(|(_, c)| c.info.index);
        Ok((infos, pick))
    }

    /// The device this engine runs on.
    pub fn device_info(&self) -> &DeviceInfo {
        &self.ctx.info
    }

    /// Whether the annealing stage uses subgroup shuffles.
    pub fn uses_subgroups(&self) -> bool {
        self.ctx.profile.uses_subgroups()
    }

    /// Whether validation is on for this engine.
    pub fn validation(&self) -> bool {
        self.ctx.instance.validation()
    }

    /// Takes every validation error message recorded so far.
    pub fn take_validation_errors(&self) -> Vec<String> {
        self.ctx.instance.messages.drain()
    }

    /// Pushes an error message through the validation messenger, exactly as
    /// the layer reports one: proves to a test harness that recorded errors
    /// reach [`Engine::take_validation_errors`].
    #[doc(hidden)]
    pub fn submit_test_error(&self, text: &std::ffi::CStr) {
        self.ctx.instance.submit_error_message(text);
    }

    /// Processes one frame on each of several streams of this engine in one
    /// queue submission (one command buffer per stream), waits, and writes
    /// each output. The results are bit-identical to processing each stream
    /// alone. On an error before submission nothing was submitted; a stream
    /// whose frame failed validation keeps its state. A stream with a
    /// submitted frame in flight gives `Error::InFlight`.
    pub fn process_batch(&self, items: &mut [BatchItem<'_, '_>]) -> Result<Vec<FrameOutput>> {
        for it in items.iter() {
            if !Arc::ptr_eq(&it.stream.ctx_ref(), &self.ctx) {
                return Err(Error::ForeignStream);
            }
            it.stream.check_output(it.out)?;
            if it.stream.frames_in_flight() > 0 {
                return Err(Error::InFlight);
            }
        }
        // Validate and record every stream before submitting any.
        for i in 0..items.len() {
            let it = &mut items[i];
            if let Err(e) = it.stream.prepare(&it.input) {
                for done in items[..i].iter_mut() {
                    done.stream.unprepare();
                }
                return Err(e);
            }
        }
        let cbs: Vec<vk::CommandBuffer> =
            items.iter().map(|it| it.stream.command_buffer()).collect();
        let d = &self.ctx.device;
        let fence_guard = self
            .ctx
            .batch_fence
            .lock()
            .unwrap_or_else(|p| p.into_inner());
        let fence = *fence_guard;
        let submit = [vk::SubmitInfo::default().command_buffers(&cbs)];
        let result = {
            let queue = self.ctx.queue();
            // SAFETY: recorded command buffers; queue guarded by the mutex.
            unsafe { d.queue_submit(*queue, &submit, fence) }.vk("vkQueueSubmit")
        }
        .and_then(|()| {
            // SAFETY: valid fence.
            unsafe { d.wait_for_fences(&[fence], true, u64::MAX) }.vk("vkWaitForFences")
        });
        // SAFETY: the fence is signaled or was never submitted.
        let result = result.and_then(|()| unsafe { d.reset_fences(&[fence]) }.vk("vkResetFences"));
        drop(fence_guard);
        if let Err(e) = result {
            for it in items.iter_mut() {
                it.stream.unprepare();
            }
            return Err(e);
        }
        items
            .iter_mut()
            .map(|it| it.stream.finish(it.out))
            .collect()
    }

    /// Creates a stream for one camera of `width × height` frames.
    pub fn create_stream(&self, width: u32, height: u32, params: &Params) -> Result<Stream> {
        Stream::new(self.ctx.clone(), width, height, params.clone())
    }
}

impl std::fmt::Debug for Engine {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Engine")
            .field("device", &self.ctx.info.name)
            .field("subgroups", &self.uses_subgroups())
            .field("validation", &self.validation())
            .finish_non_exhaustive()
    }
}
