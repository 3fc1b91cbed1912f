//! The published sizes of each versioned struct (see `capi::versioned`).

use super::device::riskseg_external_device_v1;
use super::frames::riskseg_frame_v1;
use super::{
    riskseg_engine_config, riskseg_external_device, riskseg_frame, riskseg_frame_info,
    riskseg_params, riskseg_timings, RISKSEG_ENGINE_CONFIG_VERSION,
    RISKSEG_EXTERNAL_DEVICE_VERSION, RISKSEG_FRAME_INFO_VERSION, RISKSEG_FRAME_VERSION,
    RISKSEG_PARAMS_VERSION,
};
use crate::capi::versioned::Versioned;
use crate::Params;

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
