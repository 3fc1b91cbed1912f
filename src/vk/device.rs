//! Physical-device selection and reporting, and the logical device with its
//! one compute queue.

use std::ffi::CStr;

use ash::vk;

use crate::error::{Error, Result, VkCall};

/// Which device to use.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub enum DeviceSelector {
    /// Prefer a discrete GPU, then integrated, virtual, CPU; first in order.
    #[default]
    Auto,
    /// The device at this index of `vkEnumeratePhysicalDevices`.
    Index(usize),
    /// The first device whose name contains this (case-insensitive).
    Name(String),
}

/// What a device is, as reported to users.
#[derive(Clone, Debug)]
pub struct DeviceInfo {
    /// Index in enumeration order.
    pub index: usize,
    /// Device name.
    pub name: String,
    /// Discrete, integrated, virtual, CPU or other.
    pub device_type: String,
    /// Driver name and info (VkPhysicalDeviceDriverProperties).
    pub driver: String,
    /// Vulkan version the device offers, "major.minor.patch".
    pub api_version: String,
    /// Default subgroup size.
    pub subgroup_size: u32,
    /// Subgroup operations supported in compute shaders.
    pub subgroup_ops: Vec<&'static str>,
    /// Memory heaps: (size in bytes, device-local).
    pub heaps: Vec<(u64, bool)>,
    /// Whether this device meets riskseg's requirements; else why not.
    pub usable: std::result::Result<(), String>,
}

pub(crate) struct Caps {
    pub info: DeviceInfo,
    pub props: vk::PhysicalDeviceProperties,
    pub queue_family: u32,
    pub timestamp_bits: u32,
    pub subgroup_shuffle: bool,
    /// Synchronization2 from core 1.3 (true) or VK_KHR_synchronization2.
    pub core_sync2: bool,
}

fn type_rank(t: vk::PhysicalDeviceType) -> u32 {
    match t {
        vk::PhysicalDeviceType::DISCRETE_GPU => 0,
        vk::PhysicalDeviceType::INTEGRATED_GPU => 1,
        vk::PhysicalDeviceType::VIRTUAL_GPU => 2,
        vk::PhysicalDeviceType::CPU => 3,
        _ => 4,
    }
}

fn type_name(t: vk::PhysicalDeviceType) -> &'static str {
    match t {
        vk::PhysicalDeviceType::DISCRETE_GPU => "discrete GPU",
        vk::PhysicalDeviceType::INTEGRATED_GPU => "integrated GPU",
        vk::PhysicalDeviceType::VIRTUAL_GPU => "virtual GPU",
        vk::PhysicalDeviceType::CPU => "CPU",
        _ => "other",
    }
}

fn cstr(bytes: &[std::ffi::c_char]) -> String {
    // SAFETY-free: Vulkan fixed arrays are NUL-terminated; fall back to lossy.
    let b: Vec<u8> = bytes
        .iter()
        .take_while(|&&c| c != 0)
        .map(|&c| c as u8)
        .collect();
    String::from_utf8_lossy(&b).into_owned()
}

fn has_extension(instance: &ash::Instance, pd: vk::PhysicalDevice, name: &CStr) -> bool {
    // SAFETY: valid physical device.
    unsafe { instance.enumerate_device_extension_properties(pd) }
        .map(|exts| exts.iter().any(|e| e.extension_name_as_c_str() == Ok(name)))
        .unwrap_or(false)
}

/// Reads what riskseg needs to know of one physical device.
pub(crate) fn caps(instance: &ash::Instance, pd: vk::PhysicalDevice, index: usize) -> Caps {
    let mut subgroup = vk::PhysicalDeviceSubgroupProperties::default();
    let mut driver = vk::PhysicalDeviceDriverProperties::default();
    let mut props2 = vk::PhysicalDeviceProperties2::default()
        .push_next(&mut subgroup)
        .push_next(&mut driver);
    // SAFETY: valid physical device; the chain lives on this frame.
    unsafe { instance.get_physical_device_properties2(pd, &mut props2) };
    let props = props2.properties;
    let mut f12 = vk::PhysicalDeviceVulkan12Features::default();
    let mut f13 = vk::PhysicalDeviceVulkan13Features::default();
    let core13 = props.api_version >= vk::API_VERSION_1_3;
    let mut feats2 = vk::PhysicalDeviceFeatures2::default().push_next(&mut f12);
    if core13 {
        feats2 = feats2.push_next(&mut f13);
    }
    // SAFETY: as above.
    unsafe { instance.get_physical_device_features2(pd, &mut feats2) };
    // SAFETY: valid physical device.
    let families = unsafe { instance.get_physical_device_queue_family_properties(pd) };
    // SAFETY: valid physical device.
    let mem = unsafe { instance.get_physical_device_memory_properties(pd) };

    let ops_table = [
        (vk::SubgroupFeatureFlags::BASIC, "basic"),
        (vk::SubgroupFeatureFlags::VOTE, "vote"),
        (vk::SubgroupFeatureFlags::ARITHMETIC, "arithmetic"),
        (vk::SubgroupFeatureFlags::BALLOT, "ballot"),
        (vk::SubgroupFeatureFlags::SHUFFLE, "shuffle"),
        (
            vk::SubgroupFeatureFlags::SHUFFLE_RELATIVE,
            "shuffle_relative",
        ),
        (vk::SubgroupFeatureFlags::CLUSTERED, "clustered"),
        (vk::SubgroupFeatureFlags::QUAD, "quad"),
    ];
    let subgroup_ops = ops_table
        .iter()
        .filter(|(f, _)| subgroup.supported_operations.contains(*f))
        .map(|&(_, n)| n)
        .collect();
    let compute_subgroups = subgroup
        .supported_stages
        .contains(vk::ShaderStageFlags::COMPUTE);
    let subgroup_shuffle = compute_subgroups
        && subgroup
            .supported_operations
            .contains(vk::SubgroupFeatureFlags::SHUFFLE_RELATIVE | vk::SubgroupFeatureFlags::BASIC);

    // A queue with compute; prefer one without graphics (async compute).
    let queue = families
        .iter()
        .enumerate()
        .filter(|(_, f)| f.queue_flags.contains(vk::QueueFlags::COMPUTE))
        .min_by_key(|(_, f)| f.queue_flags.contains(vk::QueueFlags::GRAPHICS));
    let core_sync2 = core13 && f13.synchronization2 == vk::TRUE;
    let ext_sync2 = !core_sync2 && has_extension(instance, pd, ash::khr::synchronization2::NAME);

    let usable = if props.api_version < vk::API_VERSION_1_2 {
        Err("Vulkan 1.2 or newer".to_string())
    } else if queue.is_none() {
        Err("a compute queue".to_string())
    } else if f12.storage_buffer8_bit_access != vk::TRUE {
        Err("storageBuffer8BitAccess (8-bit storage buffers)".to_string())
    } else if !(core_sync2 || ext_sync2) {
        Err("synchronization2".to_string())
    } else {
        Ok(())
    };
    let (queue_family, timestamp_bits) = queue
        .map(|(i, f)| (i as u32, f.timestamp_valid_bits))
        .unwrap_or((0, 0));
    let info = DeviceInfo {
        index,
        name: cstr(&props.device_name),
        device_type: type_name(props.device_type).to_string(),
        driver: format!(
            "{} {}",
            cstr(&driver.driver_name),
            cstr(&driver.driver_info)
        )
        .trim()
        .to_string(),
        api_version: format!(
            "{}.{}.{}",
            vk::api_version_major(props.api_version),
            vk::api_version_minor(props.api_version),
            vk::api_version_patch(props.api_version)
        ),
        subgroup_size: subgroup.subgroup_size,
        subgroup_ops,
        heaps: mem.memory_heaps[..mem.memory_heap_count as usize]
            .iter()
            .map(|h| (h.size, h.flags.contains(vk::MemoryHeapFlags::DEVICE_LOCAL)))
            .collect(),
        usable,
    };
    Caps {
        info,
        props,
        queue_family,
        timestamp_bits,
        subgroup_shuffle,
        core_sync2,
    }
}

/// Every physical device with its report.
pub(crate) fn enumerate(instance: &ash::Instance) -> Result<Vec<(vk::PhysicalDevice, Caps)>> {
    // SAFETY: valid instance.
    let pds = unsafe { instance.enumerate_physical_devices() }.vk("vkEnumeratePhysicalDevices")?;
    Ok(pds
        .into_iter()
        .enumerate()
        .map(|(i, pd)| (pd, caps(instance, pd, i)))
        .collect())
}

/// Picks the device the selector names; an unusable named device is an error
/// that says what it lacks.
pub(crate) fn select(
    devices: Vec<(vk::PhysicalDevice, Caps)>,
    selector: &DeviceSelector,
) -> Result<(vk::PhysicalDevice, Caps)> {
    if devices.is_empty() {
        return Err(Error::NoDevice(
            "the Vulkan loader found no device (is a driver such as mesa-vulkan-drivers installed?)"
                .into(),
        ));
    }
    let names: Vec<String> = devices.iter().map(|(_, c)| c.info.name.clone()).collect();
    let chosen = match selector {
        DeviceSelector::Auto => devices
            .into_iter()
            .filter(|(_, c)| c.info.usable.is_ok())
            .min_by_key(|(_, c)| (type_rank(c.props.device_type), c.info.index)),
        DeviceSelector::Index(i) => devices.into_iter().nth(*i),
        DeviceSelector::Name(n) => {
            let n = n.to_lowercase();
            devices
                .into_iter()
                .find(|(_, c)| c.info.name.to_lowercase().contains(&n))
        }
    };
    let (pd, caps) = chosen.ok_or_else(|| {
        Error::NoDevice(format!(
            "{selector:?} matches none of [{}]",
            names.join(", ")
        ))
    })?;
    if let Err(feature) = &caps.info.usable {
        return Err(Error::MissingFeature {
            device: caps.info.name.clone(),
            feature: feature.clone(),
        });
    }
    Ok((pd, caps))
}

/// Creates the logical device with one compute queue and the features the
/// shaders use.
pub(crate) fn create(
    instance: &ash::Instance,
    pd: vk::PhysicalDevice,
    caps: &Caps,
) -> Result<ash::Device> {
    let prio = [1.0f32];
    let queues = [vk::DeviceQueueCreateInfo::default()
        .queue_family_index(caps.queue_family)
        .queue_priorities(&prio)];
    let mut f12 = vk::PhysicalDeviceVulkan12Features::default().storage_buffer8_bit_access(true);
    let mut f13 = vk::PhysicalDeviceVulkan13Features::default().synchronization2(true);
    let mut fsync2 = vk::PhysicalDeviceSynchronization2Features::default().synchronization2(true);
    let mut exts = Vec::new();
    let mut info = vk::DeviceCreateInfo::default()
        .queue_create_infos(&queues)
        .push_next(&mut f12);
    if caps.core_sync2 {
        info = info.push_next(&mut f13);
    } else {
        exts.push(ash::khr::synchronization2::NAME.as_ptr());
        info = info.push_next(&mut fsync2);
    }
    info = info.enabled_extension_names(&exts);
    // SAFETY: valid physical device; every pointer in `info` outlives the call.
    unsafe { instance.create_device(pd, &info, None) }.vk("vkCreateDevice")
}
