//! Command recording helpers: synchronization2 barriers with named
//! stage/access pairs (core 1.3 or VK_KHR_synchronization2), timestamps and
//! dispatch sizing.

use ash::vk;

type S = vk::PipelineStageFlags2;
type A = vk::AccessFlags2;

/// A global memory dependency between two stage/access pairs.
#[derive(Clone, Copy, Debug)]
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

/// Upload copy and bit-field clear before the shaders read or atomically
/// update them.
pub const UPLOAD_TO_COMPUTE: Hazard = Hazard {
    src_stage: S::from_raw(S::COPY.as_raw() | S::CLEAR.as_raw()),
    src_access: A::TRANSFER_WRITE,
    dst_stage: S::COMPUTE_SHADER,
    dst_access: A::from_raw(A::SHADER_STORAGE_READ.as_raw() | A::SHADER_STORAGE_WRITE.as_raw()),
};

/// One compute pass's writes before the next pass reads them (its
/// overwrite of buffers the earlier pass read is covered by the execution
/// dependency).
pub const COMPUTE_TO_COMPUTE: Hazard = Hazard {
    src_stage: S::COMPUTE_SHADER,
    src_access: A::SHADER_STORAGE_WRITE,
    dst_stage: S::COMPUTE_SHADER,
    dst_access: A::from_raw(A::SHADER_STORAGE_READ.as_raw() | A::SHADER_STORAGE_WRITE.as_raw()),
};

/// Shader writes of the output straight into the mapped readback buffer
/// (a CPU device's direct frames) before the host reads it.
pub const COMPUTE_TO_HOST: Hazard = Hazard {
    src_stage: S::COMPUTE_SHADER,
    src_access: A::SHADER_STORAGE_WRITE,
    dst_stage: S::HOST,
    dst_access: A::HOST_READ,
};

/// Shader writes (the output p(obstacle)) before the readback copy.
pub const COMPUTE_TO_COPY: Hazard = Hazard {
    src_stage: S::COMPUTE_SHADER,
    src_access: A::SHADER_STORAGE_WRITE,
    dst_stage: S::COPY,
    dst_access: A::TRANSFER_READ,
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

/// Workgroup counts covering `items` invocations with `workgroup`-sized
/// groups, folded into y when x would exceed the device limit.
pub fn dispatch_size(items: u32, workgroup: u32, max_x: u32) -> [u32; 3] {
    let groups = items.div_ceil(workgroup).max(1);
    if groups <= max_x {
        [groups, 1, 1]
    } else {
        [max_x, groups.div_ceil(max_x), 1]
    }
}
