//! The C API: `include/riskseg.h` is generated from this module by
//! cbindgen (see cbindgen.toml; `tests/c_api.rs` fails when the committed
//! header is out of date). docs/c-api.md is the guide.
//!
//! Every extern function runs its body inside [`status::guard`]: no panic
//! crosses the boundary, every call returns a `riskseg_status`, and the
//! thread-local last-error message holds the detail.
//!
//! The functions are grouped by what they act on: `engine` creates and
//! queries engines, `stream` creates streams and runs frames through
//! them, `frame` takes frames as `riskseg_frame`, `batch` runs one
//! frame on each of several streams, `model` saves and loads a stream's
//! model; `buffers` checks and borrows the caller's frame buffers.
//! cbindgen writes the functions in the order it reads them (this file,
//! then the submodules in the order declared here), so that order is the
//! header's.

#![allow(non_camel_case_types)]

pub mod handles;
pub mod status;
pub mod types;
mod versioned;

// The header lists the functions in this order; blank lines keep rustfmt
// from sorting these.
mod engine;

mod stream;

mod frame;

mod batch;

mod model;

mod buffers;

use std::ffi::{c_char, CString};
use std::sync::{Mutex, MutexGuard};

pub use status::{riskseg_status, RawStatus};
pub use types::*;

pub use batch::riskseg_engine_process_batch;
pub use engine::{
    riskseg_engine_config_default, riskseg_engine_config_init, riskseg_engine_create,
    riskseg_engine_create_external, riskseg_engine_destroy, riskseg_engine_device_name,
    riskseg_engine_take_validation_errors,
};
pub use frame::{
    riskseg_frame_default, riskseg_frame_init, riskseg_stream_submit2, riskseg_stream_wait2,
};
pub use model::{riskseg_stream_load_model, riskseg_stream_save_model};
pub use stream::{
    riskseg_stream_create, riskseg_stream_destroy, riskseg_stream_frame_index, riskseg_stream_poll,
    riskseg_stream_process, riskseg_stream_process_n, riskseg_stream_record,
    riskseg_stream_set_timings, riskseg_stream_submit, riskseg_stream_submit_n,
    riskseg_stream_wait, riskseg_stream_wait_n,
};

use status::{guard, Fail};

use crate::{Engine, Stream};

/// An engine: one Vulkan device (riskseg's own, or the caller's) with its
/// pipelines, shared by the streams created from it. Opaque.
pub struct riskseg_engine {
    engine: Engine,
    name: CString,
}

/// One camera stream: its frame size, parameters and per-pixel background
/// model on the GPU. Opaque.
pub struct riskseg_stream {
    state: Mutex<StreamState>,
}

struct StreamState {
    stream: Stream,
    /// p(obstacle) of the last frame, tight f32, for strided or u8 output.
    scratch: Vec<f32>,
}

// The thread-safety the header promises rests on these.
const _: fn() = || {
    fn send_sync<T: Send + Sync>() {}
    send_sync::<riskseg_engine>();
    send_sync::<riskseg_stream>();
};

impl riskseg_stream {
    fn lock(&self) -> MutexGuard<'_, StreamState> {
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }
}

/// Writes `value` through an out-pointer that must not be NULL.
///
/// # Safety
/// `ptr` is NULL or valid for a write of `T`.
unsafe fn put<T>(ptr: *mut T, value: T, what: &str) -> Result<(), Fail> {
    if ptr.is_null() {
        return Err(Fail::null(what));
    }
    // SAFETY: the caller's contract; unaligned writes tolerate any pointer.
    unsafe { ptr.write_unaligned(value) };
    Ok(())
}

/// The major number of the version this header belongs to (`riskseg_version()`
/// gives the library's at run time).
pub const RISKSEG_VERSION_MAJOR: u32 = 0;
/// The minor number of the header's version.
pub const RISKSEG_VERSION_MINOR: u32 = 2;
/// The patch number of the header's version.
pub const RISKSEG_VERSION_PATCH: u32 = 0;

/// A decimal number as cargo gives it in `CARGO_PKG_VERSION_*`.
const fn decimal(s: &str) -> u32 {
    let b = s.as_bytes();
    let mut i = 0;
    let mut n = 0u32;
    while i < b.len() {
        n = n * 10 + (b[i] - b'0') as u32;
        i += 1;
    }
    n
}

// The header's macros are literals (cbindgen cannot evaluate env!), so the
// build fails when Cargo.toml's version moves without them.
const _: () = {
    assert!(RISKSEG_VERSION_MAJOR == decimal(env!("CARGO_PKG_VERSION_MAJOR")));
    assert!(RISKSEG_VERSION_MINOR == decimal(env!("CARGO_PKG_VERSION_MINOR")));
    assert!(RISKSEG_VERSION_PATCH == decimal(env!("CARGO_PKG_VERSION_PATCH")));
};

/// The library version, e.g. "0.2.0". Static; never NULL.
///
/// Thread-safe.
#[no_mangle]
pub extern "C" fn riskseg_version() -> *const c_char {
    concat!(env!("CARGO_PKG_VERSION"), "\0").as_ptr() as *const c_char
}

/// A static description of a status ("unknown status" for a value that is
/// not a `riskseg_status`). Never NULL; does not change the last error.
///
/// Thread-safe.
#[no_mangle]
pub extern "C" fn riskseg_status_str(status: RawStatus) -> *const c_char {
    match riskseg_status::from_raw(status) {
        Some(s) => s.description().as_ptr(),
        None => c"unknown status".as_ptr(),
    }
}

/// The detail of the last failed call on this thread ("" after a call that
/// succeeded). Never NULL. The string stays valid until the next riskseg
/// call on this thread other than `riskseg_last_error`,
/// `riskseg_status_str` and `riskseg_version`; copy it to keep it.
///
/// Thread-safe (each thread has its own message).
#[no_mangle]
pub extern "C" fn riskseg_last_error() -> *const c_char {
    status::last_error_ptr()
}

/// Fills the `struct_size` bytes at `params` with the defaults, that
/// `struct_size` and `version`. `struct_size` must be a size
/// `riskseg_params` has been published with (`RISKSEG_STATUS_STRUCT_VERSION`
/// otherwise): pass `sizeof *params`, as `riskseg_params_default` does.
///
/// Thread-safe.
///
/// # Safety
/// `params` is NULL or writable for `struct_size` bytes.
#[no_mangle]
pub unsafe extern "C" fn riskseg_params_init(
    params: *mut riskseg_params,
    struct_size: usize,
) -> riskseg_status {
    guard(|| {
        // SAFETY: the caller's contract.
        unsafe { versioned::init(params, struct_size, "params") }
    })
}

/// The library's `riskseg_params_default` symbol, for programs built
/// against the first published header, which declared it as a function:
/// fills the struct as first published. The header declares
/// `riskseg_params_default` as an inline function that calls
/// `riskseg_params_init` with the header's own size instead.
///
/// # Safety
/// `params` is NULL or writable for the struct as first published.
#[no_mangle]
pub unsafe extern "C" fn riskseg_params_default(params: *mut riskseg_params) -> riskseg_status {
    use versioned::Versioned;
    // SAFETY: forwarded.
    unsafe { riskseg_params_init(params, riskseg_params::SIZES[0]) }
}
