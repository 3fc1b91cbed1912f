//! The engine: one Vulkan device, its queue, allocator and pipelines, shared
//! by every stream created from it.

use std::mem::ManuallyDrop;
use std::sync::{Arc, Mutex, MutexGuard};

use ash::vk;
use gpu_allocator::vulkan::{Allocator, AllocatorCreateDesc};

use crate::error::{Error, Result, VkCall};
use crate::params::Params;
use crate::stream::{FrameInput, FrameOutput, Stream};
use crate::vk::command::Sync2;
use crate::vk::device::{self, DeviceInfo, DeviceSelector};
use crate::vk::instance::{Instance, InstanceConfig};
use crate::vk::pipeline::{AnnealKernel, Pipelines};
use crate::vk::spin::{self, Spinners};
use crate::vk::workers;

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

/// How an engine is created.
#[derive(Clone, Debug, Default)]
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
    /// (the portable annealing path).
    pub disable_subgroups: bool,
    /// Which annealing kernel; `Auto` picks by device type (or by
    /// `RISKSEG_ANNEAL=tiles|rows`).
    pub anneal: AnnealChoice,
    /// Never use the 64-bit-store shader variants, even where the device
    /// has `shaderInt64` (same results; for comparison and tests).
    pub disable_int64: bool,
    /// On a CPU device, still copy frames in and outputs out through
    /// staging buffers, as on a GPU, instead of writing and reading the
    /// device's buffers directly (same results; tests the GPU's path).
    pub copy_frames: bool,
    /// On a CPU device, still learn as on a GPU: `learn4` one invocation
    /// per quad, then `replace4`'s grid over the frame's one replacement
    /// list, instead of `learn4`'s workgroups walking the frame in runs and
    /// learning their own lists (same results; tests the GPU's path, whose
    /// `replace4` would otherwise never run on lavapipe).
    pub gpu_learning: bool,
    /// On a CPU device (lavapipe), leave its worker threads where the OS
    /// schedules them instead of pinning one to each CPU
    /// ([`Engine::pinned_workers`]). Also set by `RISKSEG_PIN_WORKERS=0`.
    /// Pinning pays on an otherwise idle machine (docs/performance.md); a
    /// pinned worker cannot leave a CPU that other busy threads share.
    pub disable_worker_pinning: bool,
    /// On a CPU device (lavapipe) with two or more CPUs, keep the CPUs
    /// from halting between dispatches while frames are in flight: one
    /// spinner thread per CPU at `SCHED_IDLE` ([`Engine::spinners`]). Also
    /// set by `RISKSEG_SPIN=1`. Off by default: on a 2-vCPU VM it was
    /// faster while the VM was slow and slower while it was fast
    /// (docs/performance.md, "CPUs kept awake"); and a CPU idle between
    /// dispatches spins instead of sleeping. On a KVM guest, the guest's
    /// halt polling, a machine setting, does better where it may be set
    /// (`vk::workers::guest_halt_poll_ns`).
    pub spin: bool,
}

/// The annealing kernel an engine uses (both compute the same function;
/// docs/performance.md has their speeds).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum AnnealChoice {
    /// Per-invocation tiles on CPU devices, shared-memory rows on GPUs.
    #[default]
    Auto,
    /// glsl/anneal_tiles.comp: each invocation alone on a tile 16 pixels
    /// wide, as tall as the frame size makes best (`vk::pipeline::tile_rows`).
    Tiles,
    /// glsl/anneal.comp (or anneal_portable.comp without subgroups):
    /// workgroup rows exchanging neighbors through shuffles and shared memory.
    Rows,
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

/// Shared Vulkan state. Field order is not drop order: `Drop` tears down
/// explicitly, then `instance` drops last.
pub(crate) struct Context {
    pub device: ash::Device,
    pub queue: Mutex<vk::Queue>,
    pub queue_family: u32,
    pub sync2: Sync2,
    pub allocator: Mutex<ManuallyDrop<Allocator>>,
    pub pipelines: Pipelines,
    pub info: DeviceInfo,
    pub limits: vk::PhysicalDeviceLimits,
    pub timestamps: bool,
    pub timestamp_mask: u64,
    pub use_subgroup: bool,
    /// The INT64 shader variants are in use (`EngineConfig::disable_int64`).
    pub int64: bool,
    /// Streams write frames into and read outputs from their device
    /// buffers directly, without copies (src/stream.rs `Stream::direct`):
    /// on a CPU device (lavapipe: device memory is host memory) unless
    /// `EngineConfig::copy_frames`.
    pub direct_frames: bool,
    /// The CPU threads a CPU device runs a dispatch on, taken as the host's
    /// available parallelism (llvmpipe starts one thread per CPU); 0 for a
    /// GPU. The dispatches' shapes and the tiles kernel's tile height
    /// depend on it (`vk::command::dispatch_size`, `vk::pipeline::tile_rows`,
    /// `vk::pipeline::learn_groups`), never a result.
    pub cpu_threads: u32,
    /// A CPU device's worker threads pinned one to a CPU at its creation
    /// (src/vk/workers.rs); 0 for a GPU, a caller's device, or with
    /// `EngineConfig::disable_worker_pinning`.
    pub pinned_workers: usize,
    /// A CPU device's spinners (src/vk/spin.rs), told of every submission
    /// this engine waits for; none for a GPU, a caller's device, or without
    /// `EngineConfig::spin`.
    pub spinners: Option<Spinners>,
    /// False for a caller's device: riskseg destroys only what it made.
    pub owns_device: bool,
    /// Signaled by [`Engine::process_batch`]'s submission; made once.
    pub batch_fence: Mutex<vk::Fence>,
    pub instance: Instance,
}

impl Context {
    /// Nanoseconds from timestamp `a` to a later timestamp `b` of the
    /// compute queue (the difference wrapped to its valid bits).
    pub fn timestamp_ns(&self, a: u64, b: u64) -> f64 {
        (b.wrapping_sub(a) & self.timestamp_mask) as f64 * f64::from(self.limits.timestamp_period)
    }

    /// The allocator, even if another thread panicked while holding it.
    pub fn allocator(&self) -> MutexGuard<'_, ManuallyDrop<Allocator>> {
        self.allocator.lock().unwrap_or_else(|p| p.into_inner())
    }

    pub fn queue(&self) -> MutexGuard<'_, vk::Queue> {
        self.queue.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// A submission is in flight: the spinners, if any, spin.
    pub fn spin_begin(&self) {
        if let Some(s) = &self.spinners {
            s.begin();
        }
    }

    /// A submission counted by [`Context::spin_begin`] is done.
    pub fn spin_end(&self) {
        if let Some(s) = &self.spinners {
            s.end();
        }
    }
}

impl Drop for Context {
    fn drop(&mut self) {
        // Teardown order: wait idle, pipelines, allocator, device; the
        // instance (messenger, then instance) drops after this body.
        // SAFETY: every stream holds an Arc<Context>, so none is alive here.
        unsafe {
            if self.owns_device {
                let _ = self.device.device_wait_idle();
            }
            self.pipelines.destroy(&self.device);
            self.device.destroy_fence(
                *self
                    .batch_fence
                    .get_mut()
                    .unwrap_or_else(|p| p.into_inner()),
                None,
            );
            ManuallyDrop::drop(self.allocator.get_mut().unwrap_or_else(|p| p.into_inner()));
            if self.owns_device {
                self.device.destroy_device(None);
            }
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

/// The annealing kernel for a device (measured in docs/performance.md):
/// per-invocation tiles on CPU devices, shared-memory rows on GPUs; with
/// `AnnealChoice::Auto`, `RISKSEG_ANNEAL=tiles|rows` overrides. The
/// rows' width is a multiple of the subgroup size and the block fits the
/// device's shared memory and workgroup limits.
fn anneal_kernel(caps: &device::Caps, sg: u32, choice: AnnealChoice) -> AnnealKernel {
    let limits = &caps.props.limits;
    let fits = |k: &AnnealKernel| match *k {
        AnnealKernel::Tiles => true,
        AnnealKernel::Rows { width, rows, halo } => {
            halo >= 1
                && rows >= 1
                && width > 2 * halo
                && width <= limits.max_compute_work_group_invocations
                && width <= limits.max_compute_work_group_size[0]
                && k.shared_bytes() <= limits.max_compute_shared_memory_size
        }
    };
    let choice = match (choice, std::env::var("RISKSEG_ANNEAL").as_deref()) {
        (AnnealChoice::Auto, Ok("tiles")) => AnnealChoice::Tiles,
        (AnnealChoice::Auto, Ok("rows")) => AnnealChoice::Rows,
        (c, _) => c,
    };
    let cpu = caps.props.device_type == vk::PhysicalDeviceType::CPU;
    if choice == AnnealChoice::Tiles || (choice == AnnealChoice::Auto && cpu) {
        return AnnealKernel::Tiles;
    }
    let width = 64u32.div_ceil(sg) * sg;
    let (mut rows, mut halo) = (16, 4);
    while !fits(&AnnealKernel::Rows { width, rows, halo }) && rows > 1 {
        rows /= 2;
    }
    while !fits(&AnnealKernel::Rows { width, rows, halo }) && halo > 1 {
        halo -= 1;
    }
    AnnealKernel::Rows { width, rows, halo }
}

impl Engine {
    /// Creates an engine on the device `config` selects.
    pub fn new(config: &EngineConfig) -> Result<Engine> {
        let env = env_validation();
        let instance = Instance::new(InstanceConfig {
            validation: config.validation || env,
            sync_validation: config.sync_validation || env,
        })?;
        let devices = device::enumerate(&instance.instance)?;
        let (pd, caps) = device::select(devices, &config.device)?;
        let cpu = caps.props.device_type == vk::PhysicalDeviceType::CPU;
        let cpus = workers::worker_cpus(cpu, &caps.info.name);
        let pin: &[usize] = if workers::pin_wanted(config.disable_worker_pinning) {
            &cpus
        } else {
            &[]
        };
        let (device, pinned) =
            workers::pin_created(pin, || device::create(&instance.instance, pd, &caps))?;
        let spinners =
            (!cpus.is_empty() && spin::wanted(config.spin)).then(|| Spinners::start(&cpus));
        // SAFETY: the queue family and index were requested at device creation.
        let queue = unsafe { device.get_device_queue(caps.queue_family, 0) };
        Self::build(
            instance, pd, caps, device, queue, true, config, pinned, spinners,
        )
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
        Self::build(
            instance,
            ext.physical_device,
            caps,
            device,
            ext.queue,
            false,
            &EngineConfig::default(),
            0,
            None,
        )
    }

    #[allow(clippy::too_many_arguments)]
    fn build(
        instance: Instance,
        pd: vk::PhysicalDevice,
        caps: device::Caps,
        device: ash::Device,
        queue: vk::Queue,
        owns_device: bool,
        config: &EngineConfig,
        pinned_workers: usize,
        spinners: Option<Spinners>,
    ) -> Result<Engine> {
        let (disable_subgroups, anneal) = (config.disable_subgroups, config.anneal);
        // On failure, destroy the device (if ours) before the instance drops.
        let cleanup = |device: &ash::Device| {
            if owns_device {
                // SAFETY: nothing made from the device is alive.
                unsafe { device.destroy_device(None) }
            }
        };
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
        // Workgroups a multiple of the subgroup size, so that no subgroup
        // is partial.
        let sg = caps.info.subgroup_size.clamp(1, 128);
        let workgroup = 64u32.div_ceil(sg) * sg;
        let kernel = anneal_kernel(&caps, sg, anneal);
        // Only the rows kernel has a subgroup variant.
        let use_subgroup = caps.subgroup_shuffle
            && !disable_subgroups
            && matches!(kernel, AnnealKernel::Rows { .. });
        // A caller's device may not have shaderInt64 enabled: only ours.
        let int64 = caps.shader_int64 && owns_device && !config.disable_int64;
        let host_memory = caps.props.device_type == vk::PhysicalDeviceType::CPU;
        let pipelines = match Pipelines::new(
            &device,
            workgroup,
            sg,
            kernel,
            use_subgroup,
            int64,
            host_memory && !config.gpu_learning,
        ) {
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
        let cpu_threads = if host_memory {
            std::thread::available_parallelism().map_or(1, |n| n.get().min(1024) as u32)
        } else {
            0
        };
        let ctx = Context {
            device,
            queue: Mutex::new(queue),
            queue_family: caps.queue_family,
            sync2,
            allocator: Mutex::new(ManuallyDrop::new(allocator)),
            pipelines,
            info: caps.info,
            limits: caps.props.limits,
            timestamps: bits > 0,
            timestamp_mask: if bits >= 64 {
                u64::MAX
            } else {
                (1u64 << bits) - 1
            },
            use_subgroup,
            int64,
            direct_frames: host_memory && !config.copy_frames,
            cpu_threads,
            pinned_workers,
            spinners,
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

    /// How many of a CPU device's worker threads were pinned one to a CPU
    /// when the engine created the device (src/vk/workers.rs): llvmpipe's
    /// compute threads, found by how Mesa 22.3 starts them; 0 on a GPU, on
    /// a caller's device, where they were not found, or with
    /// `EngineConfig::disable_worker_pinning` or `RISKSEG_PIN_WORKERS=0`.
    pub fn pinned_workers(&self) -> usize {
        self.ctx.pinned_workers
    }

    /// How many spinner threads keep a CPU device's CPUs awake while this
    /// engine's frames are in flight (src/vk/spin.rs): one per CPU on
    /// llvmpipe with two or more CPUs, with `EngineConfig::spin` or
    /// `RISKSEG_SPIN=1`; 0 otherwise, on a GPU and on a caller's device.
    pub fn spinners(&self) -> usize {
        self.ctx.spinners.as_ref().map_or(0, Spinners::count)
    }

    /// Whether the quad shaders and the tiles kernel use their INT64
    /// variants (64-bit stores; the device has `shaderInt64`, riskseg
    /// created the device, and `EngineConfig::disable_int64` is off).
    pub fn uses_int64(&self) -> bool {
        self.ctx.int64
    }

    /// Whether streams write frames into and read outputs from the
    /// device's buffers directly (a CPU device without
    /// `EngineConfig::copy_frames`), rather than through staging copies.
    pub fn direct_frames(&self) -> bool {
        self.ctx.direct_frames
    }

    /// Whether the annealing stage uses subgroup shuffles.
    pub fn uses_subgroups(&self) -> bool {
        self.ctx.use_subgroup
    }

    /// The annealing kernel this engine runs.
    pub fn anneal_kernel(&self) -> AnnealKernel {
        self.ctx.pipelines.anneal_kernel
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
            self.ctx.spin_begin();
            // SAFETY: valid fence.
            let waited =
                unsafe { d.wait_for_fences(&[fence], true, u64::MAX) }.vk("vkWaitForFences");
            self.ctx.spin_end();
            waited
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
            .field("subgroups", &self.ctx.use_subgroup)
            .field("int64", &self.ctx.int64)
            .field("validation", &self.validation())
            .finish_non_exhaustive()
    }
}
