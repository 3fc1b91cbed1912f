//! The `repr(C)` structs and enums of the C API and their conversions.

use std::ffi::{c_char, c_int, c_void, CStr};

use ash::vk;

use super::status::{riskseg_status, Fail};
use super::versioned::Versioned;
use crate::{
    Criterion, DeviceSelector, EngineConfig, FrameOutput, Learning, NewWeight, Params, PixelFormat,
    Timings,
};

/// The current version of `riskseg_params`.
pub const RISKSEG_PARAMS_VERSION: u32 = 1;
/// The current version of `riskseg_engine_config`.
pub const RISKSEG_ENGINE_CONFIG_VERSION: u32 = 1;
/// The current version of `riskseg_external_device`.
pub const RISKSEG_EXTERNAL_DEVICE_VERSION: u32 = 1;
/// The current version of `riskseg_frame`.
pub const RISKSEG_FRAME_VERSION: u32 = 1;
/// The current version of `riskseg_frame_info`.
pub const RISKSEG_FRAME_INFO_VERSION: u32 = 1;
/// p(obstacle) reported in `float` output for a pixel marked known in
/// `riskseg_frame.known_mask`: outside [0, 1], so "known" (e.g. the
/// robot itself) is told apart from "free" and "obstacle". `uint8_t`
/// output has no spare value and writes 0 there: the mask tells them apart.
/// (The header declares it by hand, as `(-1.0f)`: see cbindgen.toml.)
pub const RISKSEG_KNOWN: f32 = -1.0;
const _: () = assert!(RISKSEG_KNOWN == crate::KNOWN);

/// Layouts an input frame can have (8 bits per channel; alpha is ignored).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum riskseg_pixel_format {
    /// R, G, B: 3 bytes per pixel.
    Rgb8 = 0,
    /// B, G, R (OpenCV's order): 3 bytes per pixel.
    Bgr8 = 1,
    /// R, G, B, A: 4 bytes per pixel.
    Rgba8 = 2,
    /// B, G, R, A: 4 bytes per pixel.
    Bgra8 = 3,
}

/// How p(obstacle) is written.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum riskseg_output_type {
    /// `float` in [0, 1], 4 bytes per pixel.
    F32 = 0,
    /// `uint8_t`, round(p * 255), 1 byte per pixel.
    U8 = 1,
}

/// Which prototype a full net evicts (see docs/algorithm.md).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum riskseg_criterion {
    /// The prototype least likely background (smallest weight).
    LeastBackground = 0,
    /// Paper eq. 3 as printed: the half-learned prototype.
    PaperEq3 = 1,
}

/// How learning is gated.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum riskseg_learning {
    /// Paper eq. 9: learning rate beta * p(background).
    Conditional = 0,
    /// Paper eq. 2: fixed learning rate, unconditional replacement.
    Traditional = 1,
}

/// The weight of a prototype created after the bootstrap.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum riskseg_new_weight {
    /// `w_init`, as the paper gives it.
    Init = 0,
    /// Under conditional learning, max(w_init, p(background)).
    Posterior = 1,
}

/// Enum values as they arrive from C, where any int may be passed; each is
/// declared with its enum type in the header.
pub type RawPixelFormat = c_int;
/// See [`RawPixelFormat`].
pub type RawOutputType = c_int;
/// See [`RawPixelFormat`].
pub type RawCriterion = c_int;
/// See [`RawPixelFormat`].
pub type RawLearning = c_int;
/// See [`RawPixelFormat`].
pub type RawNewWeight = c_int;

/// Detector parameters: the fields of the Rust `riskseg::Params` (their
/// meaning and defaults in docs/algorithm.md). Fill with
/// `riskseg_params_default`, then change fields; `riskseg_stream_create`
/// checks every range. `struct_size` and `version` let the struct grow.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct riskseg_params {
    /// `sizeof(riskseg_params)`.
    pub struct_size: u32,
    /// `RISKSEG_PARAMS_VERSION`.
    pub version: u32,
    /// Prototypes per pixel, 1..=16.
    pub k: u32,
    /// Learning rate in [0, 1].
    pub beta: f32,
    /// Activation threshold in (0, 1].
    pub theta_act: f32,
    /// Weight of a new prototype in [0, 1].
    pub w_init: f32,
    /// Annealing steps, 0..=1000 (0: no spatial coherence).
    pub k_max: u32,
    /// Weight of the statistical term in (0, 1e6].
    pub w_stat: f32,
    /// Weight of the spatial term in [0, 1e6].
    pub w_spat: f32,
    /// Edge threshold in [0, 1].
    pub theta_edge: f32,
    /// Start temperature in (0, 1].
    pub t0: f32,
    /// Parzen window width in color levels in (0, 255].
    pub sigma: f32,
    /// Novelty mass of a never-seen color in (0, 1e6].
    pub novelty: f32,
    /// Replacement threshold on p(background) in [0, 1].
    pub theta_replace: f32,
    /// Frames learned traditionally at the start of a stream,
    /// 0..=4294967295 (any).
    pub bootstrap_frames: u32,
    /// Weight of prototypes created during bootstrap in [0, 1].
    pub bootstrap_weight: f32,
    /// Eviction rule.
    pub criterion: RawCriterion,
    /// Learning rule.
    pub learning: RawLearning,
    /// Weight of prototypes created after the bootstrap.
    pub new_weight: RawNewWeight,
    /// Output calibration slope a in (0, 100] (1 with b = 0: off).
    pub calibration_a: f32,
    /// Output calibration offset b in [-20, 20].
    pub calibration_b: f32,
}

impl riskseg_params {
    /// The C struct holding `p`.
    pub fn from_params(p: &Params) -> riskseg_params {
        riskseg_params {
            struct_size: size_of::<riskseg_params>() as u32,
            version: RISKSEG_PARAMS_VERSION,
            k: p.k,
            beta: p.beta,
            theta_act: p.theta_act,
            w_init: p.w_init,
            k_max: p.k_max,
            w_stat: p.w_stat,
            w_spat: p.w_spat,
            theta_edge: p.theta_edge,
            t0: p.t0,
            sigma: p.sigma,
            novelty: p.novelty,
            theta_replace: p.theta_replace,
            bootstrap_frames: p.bootstrap_frames,
            bootstrap_weight: p.bootstrap_weight,
            criterion: match p.criterion {
                Criterion::LeastBackground => riskseg_criterion::LeastBackground as c_int,
                Criterion::PaperEq3 => riskseg_criterion::PaperEq3 as c_int,
            },
            learning: match p.learning {
                Learning::Conditional => riskseg_learning::Conditional as c_int,
                Learning::Traditional => riskseg_learning::Traditional as c_int,
            },
            new_weight: match p.new_weight {
                NewWeight::Init => riskseg_new_weight::Init as c_int,
                NewWeight::Posterior => riskseg_new_weight::Posterior as c_int,
            },
            calibration_a: p.calibration_a,
            calibration_b: p.calibration_b,
        }
    }

    /// The Rust parameters, with the enum fields checked (ranges are
    /// checked by `Params::validate` at stream creation). Fields the
    /// library has and this struct lacks keep their defaults.
    #[allow(clippy::field_reassign_with_default)]
    pub fn to_params(&self) -> Result<Params, Fail> {
        let mut p = Params::default();
        p.criterion = match self.criterion {
            0 => Criterion::LeastBackground,
            1 => Criterion::PaperEq3,
            v => return Err(bad_enum("riskseg_params.criterion", v)),
        };
        p.learning = match self.learning {
            0 => Learning::Conditional,
            1 => Learning::Traditional,
            v => return Err(bad_enum("riskseg_params.learning", v)),
        };
        p.new_weight = match self.new_weight {
            0 => NewWeight::Init,
            1 => NewWeight::Posterior,
            v => return Err(bad_enum("riskseg_params.new_weight", v)),
        };
        p.k = self.k;
        p.beta = self.beta;
        p.theta_act = self.theta_act;
        p.w_init = self.w_init;
        p.k_max = self.k_max;
        p.w_stat = self.w_stat;
        p.w_spat = self.w_spat;
        p.theta_edge = self.theta_edge;
        p.t0 = self.t0;
        p.sigma = self.sigma;
        p.novelty = self.novelty;
        p.theta_replace = self.theta_replace;
        p.bootstrap_frames = self.bootstrap_frames;
        p.bootstrap_weight = self.bootstrap_weight;
        p.calibration_a = self.calibration_a;
        p.calibration_b = self.calibration_b;
        Ok(p)
    }
}

/// How `riskseg_engine_create` picks and sets up a device. Fill with
/// `riskseg_engine_config_default`.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct riskseg_engine_config {
    /// `sizeof(riskseg_engine_config)`.
    pub struct_size: u32,
    /// `RISKSEG_ENGINE_CONFIG_VERSION`.
    pub version: u32,
    /// Index in `vkEnumeratePhysicalDevices` order, or -1 (default) to pick
    /// by `device_name` or automatically (discrete GPU first).
    pub device_index: i32,
    /// NULL (default), or the first device whose name contains this
    /// (case-insensitive, UTF-8). Only with `device_index` -1.
    pub device_name: *const c_char,
    /// Nonzero: enable the Khronos validation layer and record its errors
    /// (`riskseg_engine_take_validation_errors`).
    pub validation: u32,
    /// Nonzero, with validation: also synchronization validation.
    pub sync_validation: u32,
    /// Nonzero: never use subgroup operations.
    pub disable_subgroups: u32,
}

impl riskseg_engine_config {
    /// The defaults: automatic device, no validation.
    pub fn default_config() -> riskseg_engine_config {
        riskseg_engine_config {
            struct_size: size_of::<riskseg_engine_config>() as u32,
            version: RISKSEG_ENGINE_CONFIG_VERSION,
            device_index: -1,
            device_name: std::ptr::null(),
            validation: 0,
            sync_validation: 0,
            disable_subgroups: 0,
        }
    }

    /// The Rust configuration.
    ///
    /// # Safety
    /// `device_name` is NULL or a NUL-terminated string.
    pub unsafe fn to_config(&self) -> Result<EngineConfig, Fail> {
        let device = match (self.device_index, self.device_name.is_null()) {
            (-1, true) => DeviceSelector::Auto,
            (-1, false) => {
                // SAFETY: the caller's contract.
                let name = unsafe { CStr::from_ptr(self.device_name) };
                let name = name.to_str().map_err(|_| {
                    Fail::new(
                        riskseg_status::InvalidArgument,
                        "riskseg_engine_config.device_name is not valid UTF-8",
                    )
                })?;
                DeviceSelector::Name(name.to_owned())
            }
            (i, true) if i >= 0 => DeviceSelector::Index(i as usize),
            (i, true) => {
                return Err(Fail::new(
                    riskseg_status::InvalidArgument,
                    format!("riskseg_engine_config.device_index is {i}; use -1 or an index"),
                ))
            }
            (i, false) => {
                return Err(Fail::new(
                    riskseg_status::InvalidArgument,
                    format!(
                        "riskseg_engine_config has both device_index {i} and a device_name; \
                         set one (device_index -1 to select by name)"
                    ),
                ))
            }
        };
        Ok(EngineConfig {
            device,
            validation: self.validation != 0,
            sync_validation: self.sync_validation != 0,
            disable_subgroups: self.disable_subgroups != 0,
        })
    }
}

/// `VkInstance` (the header declares it compatibly with vulkan.h).
pub type riskseg_vk_instance = *mut c_void;
/// `VkPhysicalDevice`.
pub type riskseg_vk_physical_device = *mut c_void;
/// `VkDevice`.
pub type riskseg_vk_device = *mut c_void;
/// `VkQueue`.
pub type riskseg_vk_queue = *mut c_void;
/// `VkCommandBuffer`.
pub type riskseg_vk_command_buffer = *mut c_void;
/// `VkBuffer`: a non-dispatchable handle, 64 bits everywhere.
pub type riskseg_vk_buffer = u64;
/// `PFN_vkVoidFunction`.
pub type riskseg_vk_void_function = Option<unsafe extern "system" fn()>;
/// `PFN_vkGetInstanceProcAddr`.
pub type riskseg_pfn_get_instance_proc_addr = Option<GetInstanceProcAddr>;
type GetInstanceProcAddr =
    unsafe extern "system" fn(riskseg_vk_instance, *const c_char) -> riskseg_vk_void_function;

/// The caller's Vulkan objects for `riskseg_engine_create_external`;
/// riskseg owns none of them.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct riskseg_external_device {
    /// `sizeof(riskseg_external_device)`.
    pub struct_size: u32,
    /// `RISKSEG_EXTERNAL_DEVICE_VERSION`.
    pub version: u32,
    /// The loader's `vkGetInstanceProcAddr`.
    pub get_instance_proc_addr: riskseg_pfn_get_instance_proc_addr,
    /// The caller's `VkInstance`.
    pub instance: riskseg_vk_instance,
    /// The `VkPhysicalDevice` that `device` was created from.
    pub physical_device: riskseg_vk_physical_device,
    /// The caller's `VkDevice`.
    pub device: riskseg_vk_device,
    /// A queue family of `device` that supports compute.
    pub queue_family: u32,
    /// A `VkQueue` of that family.
    pub queue: riskseg_vk_queue,
    /// The features `device` was created with: the `pNext` chain given to
    /// `vkCreateDevice` (`VkDeviceCreateInfo.pNext`), or any chain of
    /// Vulkan structs that holds them. riskseg reads
    /// `VkPhysicalDeviceVulkan12Features` or
    /// `VkPhysicalDevice8BitStorageFeatures` (`storageBuffer8BitAccess`) and
    /// `VkPhysicalDeviceVulkan13Features` or
    /// `VkPhysicalDeviceSynchronization2Features` (`synchronization2`), and
    /// skips every other struct; NULL is a chain that enables nothing.
    /// Either feature missing is `RISKSEG_STATUS_NO_DEVICE`, before any
    /// Vulkan call. Added after the first published header: with the first
    /// struct size the library cannot know the features, and checks none
    /// (a device without them then fails at the first frame, as invalid
    /// usage).
    pub enabled_features: *const c_void,
}

/// `riskseg_external_device` as first published (commit 0ddfc0d), for its size:
/// the fields up to `queue`.
#[repr(C)]
#[derive(Clone, Copy)]
#[allow(dead_code)]
struct riskseg_external_device_v1 {
    struct_size: u32,
    version: u32,
    get_instance_proc_addr: riskseg_pfn_get_instance_proc_addr,
    instance: riskseg_vk_instance,
    physical_device: riskseg_vk_physical_device,
    device: riskseg_vk_device,
    queue_family: u32,
    queue: riskseg_vk_queue,
}

// The first layout is a prefix of today's.
const _: () = {
    use std::mem::offset_of;
    type V1 = riskseg_external_device_v1;
    type Now = riskseg_external_device;
    assert!(offset_of!(V1, get_instance_proc_addr) == offset_of!(Now, get_instance_proc_addr));
    assert!(offset_of!(V1, instance) == offset_of!(Now, instance));
    assert!(offset_of!(V1, physical_device) == offset_of!(Now, physical_device));
    assert!(offset_of!(V1, device) == offset_of!(Now, device));
    assert!(offset_of!(V1, queue_family) == offset_of!(Now, queue_family));
    assert!(offset_of!(V1, queue) == offset_of!(Now, queue));
    assert!(size_of::<V1>() <= offset_of!(Now, enabled_features));
};

/// How many structs of a `pNext` chain are read at most: a longer one is
/// taken for a cycle.
const MAX_CHAIN: usize = 256;

impl riskseg_external_device {
    /// Whether the caller's struct has `enabled_features` (its
    /// `struct_size` is not the first published one).
    pub fn has_features(&self) -> bool {
        self.struct_size as usize >= size_of::<riskseg_external_device>()
    }

    /// Checks that `enabled_features` enables what riskseg needs.
    ///
    /// # Safety
    /// `enabled_features` is NULL or a valid Vulkan `pNext` chain.
    pub unsafe fn check_features(&self) -> Result<(), Fail> {
        let (mut storage8, mut sync2) = (false, false);
        let mut next = self.enabled_features as *const vk::BaseInStructure<'_>;
        let mut n = 0;
        while !next.is_null() {
            n += 1;
            if n > MAX_CHAIN {
                return Err(Fail::new(
                    riskseg_status::InvalidArgument,
                    format!(
                        "riskseg_external_device.enabled_features: the chain has more than \
                         {MAX_CHAIN} structs (a cycle?)"
                    ),
                ));
            }
            // SAFETY: the caller's contract: every struct of the chain
            // begins with sType and pNext, and is the struct its sType
            // names; unaligned reads tolerate any pointer.
            let base = unsafe { next.read_unaligned() };
            match base.s_type {
                vk::StructureType::PHYSICAL_DEVICE_VULKAN_1_2_FEATURES => {
                    // SAFETY: as above.
                    let f = unsafe {
                        (next as *const vk::PhysicalDeviceVulkan12Features<'_>).read_unaligned()
                    };
                    storage8 |= f.storage_buffer8_bit_access == vk::TRUE;
                }
                vk::StructureType::PHYSICAL_DEVICE_8BIT_STORAGE_FEATURES => {
                    // SAFETY: as above.
                    let f = unsafe {
                        (next as *const vk::PhysicalDevice8BitStorageFeatures<'_>).read_unaligned()
                    };
                    storage8 |= f.storage_buffer8_bit_access == vk::TRUE;
                }
                vk::StructureType::PHYSICAL_DEVICE_VULKAN_1_3_FEATURES => {
                    // SAFETY: as above.
                    let f = unsafe {
                        (next as *const vk::PhysicalDeviceVulkan13Features<'_>).read_unaligned()
                    };
                    sync2 |= f.synchronization2 == vk::TRUE;
                }
                vk::StructureType::PHYSICAL_DEVICE_SYNCHRONIZATION_2_FEATURES => {
                    // SAFETY: as above.
                    let f = unsafe {
                        (next as *const vk::PhysicalDeviceSynchronization2Features<'_>)
                            .read_unaligned()
                    };
                    sync2 |= f.synchronization2 == vk::TRUE;
                }
                _ => {}
            }
            next = base.p_next;
        }
        let missing = match (storage8, sync2) {
            (true, true) => return Ok(()),
            (false, _) => {
                "storageBuffer8BitAccess (in VkPhysicalDeviceVulkan12Features or \
                 VkPhysicalDevice8BitStorageFeatures)"
            }
            (true, false) => {
                "synchronization2 (in VkPhysicalDeviceVulkan13Features, or \
                 VkPhysicalDeviceSynchronization2Features with VK_KHR_synchronization2)"
            }
        };
        let chain = if self.enabled_features.is_null() {
            " (riskseg_external_device.enabled_features is NULL: pass the pNext chain given \
             to vkCreateDevice)"
        } else {
            ""
        };
        Err(Fail::new(
            riskseg_status::NoDevice,
            format!(
                "the external device was created without {missing}, which riskseg needs; \
                 enable it in vkCreateDevice{chain}"
            ),
        ))
    }

    /// The Rust description, with every handle checked for NULL.
    pub fn to_external(&self) -> Result<crate::ExternalDevice, Fail> {
        use vk::Handle;
        let gipa = self
            .get_instance_proc_addr
            .ok_or_else(|| Fail::null("riskseg_external_device.get_instance_proc_addr"))?;
        let nonnull = |p: *mut c_void, what: &str| {
            if p.is_null() {
                Err(Fail::null(what))
            } else {
                Ok(p as u64)
            }
        };
        let instance = nonnull(self.instance, "riskseg_external_device.instance")?;
        let physical_device = nonnull(
            self.physical_device,
            "riskseg_external_device.physical_device",
        )?;
        let device = nonnull(self.device, "riskseg_external_device.device")?;
        let queue = nonnull(self.queue, "riskseg_external_device.queue")?;
        // SAFETY: both are `extern "system"` functions of the same shape:
        // ash's handles are pointer-sized transparent wrappers like ours,
        // and the result is an `Option` of a bare `extern "system" fn()`
        // on both sides.
        let get_instance_proc_addr = unsafe {
            std::mem::transmute::<GetInstanceProcAddr, vk::PFN_vkGetInstanceProcAddr>(gipa)
        };
        Ok(crate::ExternalDevice {
            get_instance_proc_addr,
            instance: vk::Instance::from_raw(instance),
            physical_device: vk::PhysicalDevice::from_raw(physical_device),
            device: vk::Device::from_raw(device),
            queue_family: self.queue_family,
            queue: vk::Queue::from_raw(queue),
        })
    }
}

/// Per-stage GPU time of one frame, in milliseconds, from timestamp queries.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default)]
pub struct riskseg_timings {
    /// Nonzero when the times below were measured; 0 (and all times 0)
    /// when the device has no timestamps.
    pub available: u32,
    /// Frame upload copy.
    pub upload_ms: f64,
    /// Edges.
    pub edges_ms: f64,
    /// Classification.
    pub classify_ms: f64,
    /// All annealing steps.
    pub anneal_ms: f64,
    /// Learning.
    pub learn_ms: f64,
    /// Readback copy.
    pub readback_ms: f64,
    /// First to last timestamp.
    pub total_ms: f64,
}

impl riskseg_timings {
    /// The C struct for `t` (zeros with `available` 0 for `None`).
    pub fn from_timings(t: Option<Timings>) -> riskseg_timings {
        match t {
            None => riskseg_timings::default(),
            Some(t) => riskseg_timings {
                available: 1,
                upload_ms: t.upload_ms,
                edges_ms: t.edges_ms,
                classify_ms: t.classify_ms,
                anneal_ms: t.anneal_ms,
                learn_ms: t.learn_ms,
                readback_ms: t.readback_ms,
                total_ms: t.total_ms,
            },
        }
    }
}

/// One input frame with every option, for `riskseg_stream_submit2` and
/// `riskseg_engine_process_batch`. Fill with `riskseg_frame_default`, then
/// set the fields: `data`, `stride_bytes`, `format` and `data_bytes` at
/// least.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct riskseg_frame {
    /// `sizeof(riskseg_frame)`.
    pub struct_size: u32,
    /// `RISKSEG_FRAME_VERSION`.
    pub version: u32,
    /// `height` rows of `stride_bytes` bytes in `format`, as the `pixels`
    /// of `riskseg_stream_process`.
    pub data: *const c_void,
    /// Bytes from one row to the next.
    pub stride_bytes: usize,
    /// Pixel layout of `data`.
    pub format: RawPixelFormat,
    /// NULL (default: no pixel known), or `width * height` bytes, tight and
    /// row-major, one per pixel: non-zero marks a known pixel (e.g. the
    /// robot's own silhouette). Known pixels neither learn nor couple to
    /// their neighbors and report `RISKSEG_KNOWN`.
    pub known_mask: *const u8,
    /// The caller's capture time in nanoseconds (any clock), returned in
    /// `riskseg_frame_info.timestamp_ns`.
    pub timestamp_ns: u64,
    /// The size in bytes of the buffer at `data`: at least the frame's
    /// extent, `(height - 1) * stride_bytes + width * bytes_per_pixel`,
    /// else the frame is refused with `RISKSEG_STATUS_INVALID_ARGUMENT`
    /// (0, the default, is always refused). Added after the first
    /// published header: a `riskseg_frame` of the first layout has neither
    /// byte count, and its buffers are not checked.
    pub data_bytes: usize,
    /// The size in bytes of the buffer at `known_mask` when it is not
    /// NULL: at least `width * height`, else the frame is refused with
    /// `RISKSEG_STATUS_INVALID_ARGUMENT`. Ignored when `known_mask` is NULL.
    pub known_mask_bytes: usize,
}

/// `riskseg_frame` as first published (commit 0ddfc0d), for its size: the
/// fields up to `timestamp_ns`.
#[repr(C)]
#[derive(Clone, Copy)]
#[allow(dead_code)]
struct riskseg_frame_v1 {
    struct_size: u32,
    version: u32,
    data: *const c_void,
    stride_bytes: usize,
    format: RawPixelFormat,
    known_mask: *const u8,
    timestamp_ns: u64,
}

// The first layout is a prefix of today's.
const _: () = {
    use std::mem::offset_of;
    assert!(offset_of!(riskseg_frame_v1, data) == offset_of!(riskseg_frame, data));
    assert!(offset_of!(riskseg_frame_v1, stride_bytes) == offset_of!(riskseg_frame, stride_bytes));
    assert!(offset_of!(riskseg_frame_v1, format) == offset_of!(riskseg_frame, format));
    assert!(offset_of!(riskseg_frame_v1, known_mask) == offset_of!(riskseg_frame, known_mask));
    assert!(offset_of!(riskseg_frame_v1, timestamp_ns) == offset_of!(riskseg_frame, timestamp_ns));
    assert!(size_of::<riskseg_frame_v1>() <= offset_of!(riskseg_frame, data_bytes));
};

impl riskseg_frame {
    /// The defaults: no data, RGB8, no mask, timestamp 0, byte counts 0.
    pub fn default_frame() -> riskseg_frame {
        riskseg_frame {
            struct_size: size_of::<riskseg_frame>() as u32,
            version: RISKSEG_FRAME_VERSION,
            data: std::ptr::null(),
            stride_bytes: 0,
            format: riskseg_pixel_format::Rgb8 as c_int,
            known_mask: std::ptr::null(),
            timestamp_ns: 0,
            data_bytes: 0,
            known_mask_bytes: 0,
        }
    }

    /// Whether the caller's struct has `data_bytes` and
    /// `known_mask_bytes` (its `struct_size` is not the first published one).
    pub fn has_lengths(&self) -> bool {
        self.struct_size as usize >= size_of::<riskseg_frame>()
    }
}

/// What `riskseg_stream_wait2` and `riskseg_engine_process_batch` report
/// about a frame besides its map. The caller sets `struct_size` and
/// `version` (from this header) before the call; the library fills the
/// rest.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct riskseg_frame_info {
    /// `sizeof(riskseg_frame_info)`, set by the caller.
    pub struct_size: u32,
    /// `RISKSEG_FRAME_INFO_VERSION`, set by the caller.
    pub version: u32,
    /// 0-based frame number in the stream (its frame index when submitted).
    pub sequence: u64,
    /// The `timestamp_ns` given with the frame.
    pub timestamp_ns: u64,
    /// Per-stage GPU times, as `riskseg_stream_wait` reports them.
    pub timings: riskseg_timings,
}

impl riskseg_frame_info {
    /// The C struct for `o`.
    pub fn from_output(o: &FrameOutput) -> riskseg_frame_info {
        riskseg_frame_info {
            struct_size: size_of::<riskseg_frame_info>() as u32,
            version: RISKSEG_FRAME_INFO_VERSION,
            sequence: o.sequence,
            timestamp_ns: o.timestamp_ns,
            timings: riskseg_timings::from_timings(o.timings),
        }
    }
}

fn bad_enum(what: &str, v: c_int) -> Fail {
    Fail::new(
        riskseg_status::UnsupportedFormat,
        format!("{what} is {v}, not one of its enum values"),
    )
}

/// The pixel format with this value.
pub fn pixel_format(v: RawPixelFormat) -> Result<PixelFormat, Fail> {
    Ok(match v {
        0 => PixelFormat::Rgb8,
        1 => PixelFormat::Bgr8,
        2 => PixelFormat::Rgba8,
        3 => PixelFormat::Bgra8,
        v => return Err(bad_enum("pixel format", v)),
    })
}

/// The output type with this value.
pub fn output_type(v: RawOutputType) -> Result<riskseg_output_type, Fail> {
    Ok(match v {
        0 => riskseg_output_type::F32,
        1 => riskseg_output_type::U8,
        v => return Err(bad_enum("output type", v)),
    })
}

impl riskseg_output_type {
    /// Bytes per output pixel.
    pub fn bytes(self) -> usize {
        match self {
            riskseg_output_type::F32 => 4,
            riskseg_output_type::U8 => 1,
        }
    }
}

/// The last published size of a versioned struct is its size now.
const fn last_is_current<T: Versioned>() -> bool {
    !T::SIZES.is_empty() && T::SIZES[T::SIZES.len() - 1] == size_of::<T>()
}

// The published sizes of each versioned struct, oldest first: a struct
// that grows appends its new size (and keeps accepting the old ones).
impl Versioned for riskseg_params {
    const NAME: &'static str = "riskseg_params";
    const VERSION: u32 = RISKSEG_PARAMS_VERSION;
    /// The first published header (commit 0ddfc0d).
    const SIZES: &'static [usize] = &[size_of::<riskseg_params>()];
    const HOW: &'static str = "fill it with riskseg_params_default";
    fn defaults() -> Self {
        riskseg_params::from_params(&Params::default())
    }
}
const _: () = assert!(last_is_current::<riskseg_params>());

impl Versioned for riskseg_engine_config {
    const NAME: &'static str = "riskseg_engine_config";
    const VERSION: u32 = RISKSEG_ENGINE_CONFIG_VERSION;
    /// The first published header (commit 0ddfc0d).
    const SIZES: &'static [usize] = &[size_of::<riskseg_engine_config>()];
    const HOW: &'static str = "fill it with riskseg_engine_config_default";
    fn defaults() -> Self {
        riskseg_engine_config::default_config()
    }
}
const _: () = assert!(last_is_current::<riskseg_engine_config>());

impl Versioned for riskseg_external_device {
    const NAME: &'static str = "riskseg_external_device";
    const VERSION: u32 = RISKSEG_EXTERNAL_DEVICE_VERSION;
    /// The first published header (commit 0ddfc0d); then `enabled_features`.
    const SIZES: &'static [usize] = &[
        size_of::<riskseg_external_device_v1>(),
        size_of::<riskseg_external_device>(),
    ];
    const HOW: &'static str = "set struct_size to sizeof(riskseg_external_device) and version to \
                               RISKSEG_EXTERNAL_DEVICE_VERSION";
    fn defaults() -> Self {
        riskseg_external_device {
            struct_size: size_of::<riskseg_external_device>() as u32,
            version: RISKSEG_EXTERNAL_DEVICE_VERSION,
            get_instance_proc_addr: None,
            instance: std::ptr::null_mut(),
            physical_device: std::ptr::null_mut(),
            device: std::ptr::null_mut(),
            queue_family: 0,
            queue: std::ptr::null_mut(),
            enabled_features: std::ptr::null(),
        }
    }
}
const _: () = assert!(last_is_current::<riskseg_external_device>());

impl Versioned for riskseg_frame {
    const NAME: &'static str = "riskseg_frame";
    const VERSION: u32 = RISKSEG_FRAME_VERSION;
    /// The first published header (commit 0ddfc0d); then `data_bytes` and
    /// `known_mask_bytes`.
    const SIZES: &'static [usize] = &[size_of::<riskseg_frame_v1>(), size_of::<riskseg_frame>()];
    const HOW: &'static str = "fill it with riskseg_frame_default";
    fn defaults() -> Self {
        riskseg_frame::default_frame()
    }
}
const _: () = assert!(last_is_current::<riskseg_frame>());

impl Versioned for riskseg_frame_info {
    const NAME: &'static str = "riskseg_frame_info";
    const VERSION: u32 = RISKSEG_FRAME_INFO_VERSION;
    /// The first published header (commit 0ddfc0d).
    const SIZES: &'static [usize] = &[size_of::<riskseg_frame_info>()];
    const HOW: &'static str = "set struct_size to sizeof(riskseg_frame_info) and version to \
                               RISKSEG_FRAME_INFO_VERSION";
    fn defaults() -> Self {
        riskseg_frame_info {
            struct_size: size_of::<riskseg_frame_info>() as u32,
            version: RISKSEG_FRAME_INFO_VERSION,
            sequence: 0,
            timestamp_ns: 0,
            timings: riskseg_timings::default(),
        }
    }
}
const _: () = assert!(last_is_current::<riskseg_frame_info>());
