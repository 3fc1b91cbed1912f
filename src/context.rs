//! The shared device context: one Vulkan device, its queue, allocator,
//! pipelines and profile, owned by an engine and shared by its streams.

use std::mem::ManuallyDrop;
use std::sync::atomic::AtomicU64;
use std::sync::{Mutex, MutexGuard};

use ash::vk;
use gpu_allocator::vulkan::Allocator;

use crate::profile::Profile;
use crate::vk::command::Sync2;
use crate::vk::device::DeviceInfo;
use crate::vk::instance::Instance;
use crate::vk::pipeline::Pipelines;

/// Shared Vulkan state. Field order is not drop order: `Drop` tears down
/// explicitly, then `instance` drops last.
pub(crate) struct Context {
    pub device: ash::Device,
    pub queue: Mutex<vk::Queue>,
    pub queue_family: u32,
    pub sync2: Sync2,
    pub allocator: Mutex<ManuallyDrop<Allocator>>,
    pub pipelines: Pipelines,
    pub profile: Profile,
    pub info: DeviceInfo,
    pub limits: vk::PhysicalDeviceLimits,
    /// The most bytes of one model buffer of a stream created from now
    /// on, besides the device's limits (tests: `testing::cap_model_chunks`).
    pub model_chunk_cap: AtomicU64,
    pub timestamps: bool,
    pub timestamp_mask: u64,
    /// False for a caller's device: riskseg destroys only what it made.
    pub owns_device: bool,
    /// Signaled by `Engine::process_batch`'s submission; made once.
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
}

impl Drop for Context {
    fn drop(&mut self) {
        // Teardown order: wait idle, pipelines, fence, allocator, device;
        // the instance (messenger, then instance) drops after this body.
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
