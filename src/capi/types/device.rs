//! How an engine gets its device: `riskseg_engine_config` (riskseg picks
//! and creates one) and `riskseg_external_device` (the caller's), with the
//! Vulkan handle types the latter holds.

use std::ffi::{c_char, c_void, CStr};

use ash::vk;

use super::RISKSEG_ENGINE_CONFIG_VERSION;
use crate::capi::status::{riskseg_status, Fail};
use crate::{DeviceSelector, EngineConfig};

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
pub(super) struct riskseg_external_device_v1 {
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
