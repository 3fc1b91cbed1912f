//! Command recording helpers: synchronization2 barriers with named
//! stage/access pairs (core 1.3 or VK_KHR_synchronization2), timestamps and
//! dispatch sizing.

use ash::vk;

use crate::error::{Result, VkCall};

type S = vk::PipelineStageFlags2;
type A = vk::AccessFlags2;

/// A global memory dependency between two stage/access pairs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Hazard {
    pub src_stage: S,
    pub src_access: A,
    pub dst_stage: S,
    pub dst_access: A,
}

/// The previous submission's shader and copy accesses before this one's
/// upload copy, fill and shaders (WAR/WAW across frames).
pub const PREVIOUS_FRAME: Hazard = Hazard {
    src_stage: S::from_raw(S::COMPUTE_SHADER.as_raw() | S::COPY.as_raw() | S::CLEAR.as_raw()),
    src_access: A::from_raw(A::SHADER_STORAGE_WRITE.as_raw() | A::TRANSFER_WRITE.as_raw()),
    dst_stage: S::from_raw(S::COMPUTE_SHADER.as_raw() | S::COPY.as_raw() | S::CLEAR.as_raw()),
    dst_access: A::from_raw(
        A::SHADER_STORAGE_READ.as_raw()
            | A::SHADER_STORAGE_WRITE.as_raw()
            | A::TRANSFER_READ.as_raw()
            | A::TRANSFER_WRITE.as_raw(),
    ),
};

/// Earlier shader and transfer writes before a one-off copy or fill (model
/// upload and readback, test poisoning). Host writes to the staging buffer
/// need no barrier: the submission makes them visible.
pub const EARLIER_WORK_TO_COPY: Hazard = Hazard {
    src_stage: S::from_raw(S::COPY.as_raw() | S::CLEAR.as_raw() | S::COMPUTE_SHADER.as_raw()),
    src_access: A::from_raw(A::TRANSFER_WRITE.as_raw() | A::SHADER_STORAGE_WRITE.as_raw()),
    dst_stage: S::from_raw(S::COPY.as_raw() | S::CLEAR.as_raw()),
    dst_access: A::from_raw(A::TRANSFER_READ.as_raw() | A::TRANSFER_WRITE.as_raw()),
};

/// The readback copy before the host reads the staging buffer.
pub const COPY_TO_HOST: Hazard = Hazard {
    src_stage: S::COPY,
    src_access: A::TRANSFER_WRITE,
    dst_stage: S::HOST,
    dst_access: A::HOST_READ,
};

/// Synchronization2 entry points: core (1.3) or the KHR extension (1.2).
pub struct Sync2 {
    ext: Option<ash::khr::synchronization2::Device>,
}

impl Sync2 {
    pub fn new(instance: &ash::Instance, device: &ash::Device, core: bool) -> Self {
        Sync2 {
            ext: (!core).then(|| ash::khr::synchronization2::Device::new(instance, device)),
        }
    }

    /// Records a global memory barrier for `h`.
    ///
    /// # Safety
    /// `cb` must be in the recording state on `device`.
    pub unsafe fn barrier(&self, device: &ash::Device, cb: vk::CommandBuffer, h: Hazard) {
        let mb = [vk::MemoryBarrier2::default()
            .src_stage_mask(h.src_stage)
            .src_access_mask(h.src_access)
            .dst_stage_mask(h.dst_stage)
            .dst_access_mask(h.dst_access)];
        let dep = vk::DependencyInfo::default().memory_barriers(&mb);
        // SAFETY: forwarded from the caller.
        unsafe {
            match &self.ext {
                None => device.cmd_pipeline_barrier2(cb, &dep),
                Some(ext) => ext.cmd_pipeline_barrier2(cb, &dep),
            }
        }
    }

    /// Writes a timestamp once all earlier commands have passed `stage`.
    ///
    /// # Safety
    /// `cb` must be recording; `query` must be reset and within the pool.
    pub unsafe fn timestamp(
        &self,
        device: &ash::Device,
        cb: vk::CommandBuffer,
        stage: S,
        pool: vk::QueryPool,
        query: u32,
    ) {
        // SAFETY: forwarded from the caller.
        unsafe {
            match &self.ext {
                None => device.cmd_write_timestamp2(cb, stage, pool, query),
                Some(ext) => ext.cmd_write_timestamp2(cb, stage, pool, query),
            }
        }
    }
}

/// A transient command pool on `queue_family` and one primary command
/// buffer from it, freed with the pool (which the caller destroys).
pub fn command_buffer(
    device: &ash::Device,
    queue_family: u32,
) -> Result<(vk::CommandPool, vk::CommandBuffer)> {
    let info = vk::CommandPoolCreateInfo::default()
        .queue_family_index(queue_family)
        .flags(vk::CommandPoolCreateFlags::TRANSIENT);
    // SAFETY: valid device.
    let pool = unsafe { device.create_command_pool(&info, None) }.vk("vkCreateCommandPool")?;
    let info = vk::CommandBufferAllocateInfo::default()
        .command_pool(pool)
        .level(vk::CommandBufferLevel::PRIMARY)
        .command_buffer_count(1);
    // SAFETY: valid pool.
    match unsafe { device.allocate_command_buffers(&info) }.vk("vkAllocateCommandBuffers") {
        Ok(cbs) => Ok((pool, cbs[0])),
        Err(e) => {
            // SAFETY: nothing was allocated from the pool.
            unsafe { device.destroy_command_pool(pool, None) };
            Err(e)
        }
    }
}

/// Workgroups a CPU thread takes in a row of a dispatch (`dispatch_size`):
/// enough for long memory runs, few enough that the threads end together.
pub const WG_CHUNK: u32 = 4;

/// Workgroup counts covering `items` invocations with `workgroup`-sized
/// groups, as X × Y × T for a device that runs a dispatch on `threads` CPU
/// threads (1 for a GPU), within the device's `max` counts; the shaders
/// number the groups `(y·T + z)·X + x` (glsl/common.glsl
/// `workgroup_index`) and return past the work.
///
/// llvmpipe gives thread z the slab of groups with that z; its rows of X
/// groups (`WG_CHUNK`, fewer for a small dispatch, more where Y would pass
/// the device's limit) are chunks z, z + T, … of the frame. A GPU gets T = 1 and X as large as the limit allows (the
/// identity order, folded into y). The caller keeps the total within
/// `max[0]·max[1]` (`Stream::new`).
pub fn dispatch_size(items: u32, workgroup: u32, threads: u32, max: [u32; 3]) -> [u32; 3] {
    let groups = u64::from(items.div_ceil(workgroup.max(1)).max(1));
    let t = u64::from(threads.clamp(1, max[2].max(1)));
    let (max_x, max_y) = (u64::from(max[0].max(1)), u64::from(max[1].max(1)));
    let mut x = if t == 1 {
        groups.min(max_x)
    } else {
        u64::from(WG_CHUNK).min(groups.div_ceil(t))
    };
    if groups.div_ceil(x * t) > max_y {
        x = groups.div_ceil(t * max_y).min(max_x);
    }
    let y = groups.div_ceil(x * t).min(max_y);
    // All three fit in u32: x <= max_x, y <= max_y, t <= max[2].
    [x as u32, y as u32, t as u32]
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The groups' numbering `(y·T + z)·X + x` covers every group of the
    /// work once, each thread's slab (llvmpipe's run for that thread)
    /// spreads over the whole frame, and the slabs differ by at most one
    /// chunk of real work.
    #[test]
    fn dispatch_size_interleaves_chunks_over_threads() {
        let max = [65_535, 65_535, 65_535];
        for threads in [1, 2, 3, 16] {
            for items in [1u32, 63, 64, 65, 256, 1_000, 19_200, 518_400, 8_294_400] {
                let groups = items.div_ceil(64);
                let [x, y, z] = dispatch_size(items, 64, threads, max);
                assert_eq!(z, threads, "{items} items, {threads} threads");
                assert!(u64::from(x) * u64::from(y) * u64::from(z) >= u64::from(groups));
                if threads == 1 {
                    assert_eq!(x, groups.min(max[0]));
                    continue;
                }
                assert!((1..=WG_CHUNK).contains(&x));
                let real: Vec<u32> = (0..z)
                    .map(|zz| {
                        (0..y)
                            .flat_map(|yy| (0..x).map(move |xx| (yy * z + zz) * x + xx))
                            .filter(|&g| g < groups)
                            .count() as u32
                    })
                    .collect();
                assert_eq!(real.iter().sum::<u32>(), groups);
                let lo = real.iter().copied().min().unwrap_or(0);
                let hi = real.iter().copied().max().unwrap_or(0);
                assert!(hi - lo <= x, "{items} items, {threads} threads: {real:?}");
                // Too many rows for the limit widen the chunks instead.
                let [x2, y2, _] = dispatch_size(items, 1, threads, [65_535, 100, 65_535]);
                assert!(
                    y2 <= 100
                        && u64::from(x2) * u64::from(y2) * u64::from(threads) >= u64::from(items)
                );
            }
        }
    }
}
