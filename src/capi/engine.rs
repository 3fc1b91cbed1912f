//! Engines: defaults, creation on riskseg's own device or the caller's,
//! destruction and queries.

use std::ffi::{c_char, CString};

use super::handles::{self, Kind};
use super::status::{self, guard, riskseg_status, Fail};
use super::types::*;
use super::versioned;
use super::{put, riskseg_engine};
use crate::Engine;

/// Fills the `struct_size` bytes at `config` with the defaults (automatic
/// device choice, no validation), that `struct_size` and `version`.
/// `struct_size` must be a size `riskseg_engine_config` has been published
/// with (`RISKSEG_STATUS_STRUCT_VERSION` otherwise): pass `sizeof *config`,
/// as `riskseg_engine_config_default` does.
///
/// Thread-safe.
///
/// # Safety
/// `config` is NULL or writable for `struct_size` bytes.
#[no_mangle]
pub unsafe extern "C" fn riskseg_engine_config_init(
    config: *mut riskseg_engine_config,
    struct_size: usize,
) -> riskseg_status {
    guard(|| {
        // SAFETY: the caller's contract.
        unsafe { versioned::init(config, struct_size, "config") }
    })
}

/// The library's `riskseg_engine_config_default` symbol, for programs
/// built against the first published header: fills the struct as first
/// published. The header declares `riskseg_engine_config_default` as an
/// inline function that calls `riskseg_engine_config_init` with the
/// header's own size instead.
///
/// # Safety
/// `config` is NULL or writable for the struct as first published.
#[no_mangle]
pub unsafe extern "C" fn riskseg_engine_config_default(
    config: *mut riskseg_engine_config,
) -> riskseg_status {
    use versioned::Versioned;
    // SAFETY: forwarded.
    unsafe { riskseg_engine_config_init(config, riskseg_engine_config::SIZES[0]) }
}

fn new_engine(engine: Engine) -> *mut riskseg_engine {
    let name = CString::new(engine.device_info().name.replace('\0', " ")).unwrap_or_default();
    handles::register(Kind::Engine, riskseg_engine { engine, name })
}

/// Creates an engine on a device riskseg creates and owns. `config` may be
/// NULL for the defaults. On success `*engine` is the new engine, on
/// failure NULL.
///
/// Thread-safe.
///
/// # Safety
/// `config` is NULL or a filled `riskseg_engine_config` (its `device_name`
/// NULL or a NUL-terminated string); `engine` is NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn riskseg_engine_create(
    config: *const riskseg_engine_config,
    engine: *mut *mut riskseg_engine,
) -> riskseg_status {
    guard(|| {
        // SAFETY: the caller's contract.
        unsafe { put(engine, std::ptr::null_mut(), "engine")? };
        let config = if config.is_null() {
            riskseg_engine_config::default_config()
        } else {
            // SAFETY: the caller's contract.
            unsafe { versioned::read(config, "config") }?
        };
        // SAFETY: the caller's contract on device_name.
        let config = unsafe { config.to_config() }?;
        let handle = new_engine(Engine::new(&config)?);
        // SAFETY: checked writable above.
        unsafe { engine.write_unaligned(handle) };
        Ok(())
    })
}

/// Creates an engine on the caller's Vulkan device. riskseg owns none of
/// the objects in `device`: they must outlive the engine and every stream
/// created from it, and riskseg never destroys them.
///
/// Requirements on the caller's device: Vulkan 1.2 or newer;
/// `storageBuffer8BitAccess` enabled (VkPhysicalDeviceVulkan12Features);
/// `synchronization2` enabled (VkPhysicalDeviceVulkan13Features, or
/// VK_KHR_synchronization2 and its feature struct); `queue_family`
/// supports compute. `device->enabled_features` says which features the
/// device was created with (pass `VkDeviceCreateInfo.pNext`); without
/// either feature the call gives `RISKSEG_STATUS_NO_DEVICE` (a
/// `riskseg_external_device` of the first published size has no
/// `enabled_features`, and then nothing is checked). riskseg submits to
/// `queue` only in `riskseg_stream_create`, `riskseg_stream_process` (and
/// `_n`), `riskseg_stream_submit` (and `_n`), `riskseg_stream_submit2`,
/// `riskseg_engine_process_batch`, `riskseg_stream_save_model` and
/// `riskseg_stream_load_model`: the caller must not use the queue from
/// another thread during those calls (Vulkan's external synchronization
/// of queues). `riskseg_stream_record` never submits.
///
/// Thread-safe.
///
/// # Safety
/// `device` is NULL or a filled `riskseg_external_device` whose handles are
/// valid and belong together, and whose `enabled_features` is NULL or a
/// valid `pNext` chain; `engine` is NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn riskseg_engine_create_external(
    device: *const riskseg_external_device,
    engine: *mut *mut riskseg_engine,
) -> riskseg_status {
    guard(|| {
        // SAFETY: the caller's contract.
        unsafe { put(engine, std::ptr::null_mut(), "engine")? };
        // SAFETY: the caller's contract.
        let x = unsafe { versioned::read(device, "device") }?;
        let ext = x.to_external()?;
        if x.has_features() {
            // SAFETY: the caller's contract on the chain.
            unsafe { x.check_features() }?;
        }
        // SAFETY: the caller's contract on the handles.
        let handle = new_engine(unsafe { Engine::from_external(&ext) }?);
        // SAFETY: checked writable above.
        unsafe { engine.write_unaligned(handle) };
        Ok(())
    })
}

/// Destroys an engine. NULL is a no-op. Streams created from it stay
/// valid: each keeps what it needs of the engine alive, and an owned
/// device is released with the last of them.
///
/// No other call may use this engine during or after this call.
///
/// # Safety
/// `engine` is NULL or a handle from `riskseg_engine_create*` (a destroyed
/// one, or any other value, is refused with `RISKSEG_STATUS_INVALID_HANDLE`).
#[no_mangle]
pub unsafe extern "C" fn riskseg_engine_destroy(engine: *mut riskseg_engine) -> riskseg_status {
    guard(|| {
        // SAFETY: the caller's contract.
        drop(unsafe { handles::take(engine, Kind::Engine) }?);
        Ok(())
    })
}

/// Stores the engine's device name in `*name`; the string lives as long as
/// the engine.
///
/// Thread-safe: an engine may be used from several threads at once.
///
/// # Safety
/// `engine` is a live engine; `name` is NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn riskseg_engine_device_name(
    engine: *const riskseg_engine,
    name: *mut *const c_char,
) -> riskseg_status {
    guard(|| {
        // SAFETY: the caller's contract.
        let e = unsafe { handles::get(engine, Kind::Engine, "engine") }?;
        // SAFETY: the caller's contract.
        unsafe { put(name, e.name.as_ptr(), "name") }
    })
}

/// Takes the validation-layer errors recorded so far (engines created with
/// `validation`) and stores how many in `*count`. When there are some, the
/// thread's `riskseg_last_error()` holds them, one per line: the one call
/// that leaves a message on success.
///
/// Thread-safe.
///
/// # Safety
/// `engine` is a live engine; `count` is NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn riskseg_engine_take_validation_errors(
    engine: *const riskseg_engine,
    count: *mut usize,
) -> riskseg_status {
    let mut messages = String::new();
    let status = guard(|| {
        // SAFETY: the caller's contract.
        let e = unsafe { handles::get(engine, Kind::Engine, "engine") }?;
        if count.is_null() {
            return Err(Fail::null("count"));
        }
        let errors = e.engine.take_validation_errors();
        messages = errors.join("\n");
        // SAFETY: checked above.
        unsafe { put(count, errors.len(), "count") }
    });
    if status == riskseg_status::Ok && !messages.is_empty() {
        status::set_last_error(&messages);
    }
    status
}
