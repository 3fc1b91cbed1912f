//! Status codes, the thread-local last-error message, and the guard that
//! keeps every panic on the Rust side of the boundary.

use std::cell::RefCell;
use std::ffi::{c_char, c_int, CString};
use std::panic::{catch_unwind, AssertUnwindSafe};

use ash::vk;

use crate::model_file::ModelFileError;
use crate::Error;

/// What every riskseg call returns. `RISKSEG_STATUS_OK` is 0; every other
/// code is a failure, and `riskseg_last_error()` then holds the detail.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum riskseg_status {
    /// Success.
    Ok = 0,
    /// A required pointer argument (or Vulkan handle) is NULL.
    NullPointer = 1,
    /// A handle is not a live handle of the expected type: already
    /// destroyed, never created, or a handle of the other type.
    InvalidHandle = 2,
    /// A field of `riskseg_params` is NaN, infinite or out of range; the
    /// message names the field.
    InvalidParam = 3,
    /// A versioned struct (`riskseg_params`, `riskseg_engine_config`,
    /// `riskseg_external_device`, `riskseg_frame`, `riskseg_frame_info`)
    /// has a `struct_size` it was never published with, or a `version`
    /// this library does not know: fill it with its `_default` function,
    /// or set both from this header. (Every published size is accepted.)
    StructVersion = 4,
    /// A frame width or height is zero, or the frame is too large for the
    /// device.
    InvalidFrameSize = 5,
    /// An input or output row stride is smaller than one row, or so large
    /// that the frame's extent overflows.
    InvalidStride = 6,
    /// A `riskseg_pixel_format`, `riskseg_output_type`, `riskseg_criterion`,
    /// `riskseg_learning` or `riskseg_new_weight` value that does not exist.
    UnsupportedFormat = 7,
    /// Any other argument is invalid (the message says which): a device
    /// name that is not UTF-8, both a device index and a name, ...
    InvalidArgument = 8,
    /// Frames in flight prevent it: a submit while two are in flight, or
    /// anything but submit, poll and wait while one is. Wait first.
    Busy = 9,
    /// `riskseg_stream_wait` with no frame in flight.
    NothingInFlight = 10,
    /// The Vulkan loader (libvulkan.so.1) could not be loaded.
    Loader = 11,
    /// No Vulkan device matches the request, or the device lacks a feature
    /// riskseg needs (an external device: was created without it).
    NoDevice = 12,
    /// A Vulkan call failed (the message names the call and its VkResult).
    Vulkan = 13,
    /// Host or device memory ran out.
    OutOfMemory = 14,
    /// An internal error (a bug in riskseg) was caught at the boundary. The
    /// handle involved may be inconsistent: destroy it.
    Panic = 15,
    /// A file-system call failed (the message names the path, the
    /// operation and the operating system's error).
    Io = 16,
    /// A model file that cannot be read: truncated, not a model file, an
    /// unsupported format version, a checksum mismatch, or corrupt content.
    BadModelFile = 17,
    /// A valid model file for another stream: another frame size or k, or
    /// other parameters (the message lists each difference).
    ModelMismatch = 18,
}

/// A status as received from C, where any int may arrive (read as
/// `riskseg_status` in the header).
pub type RawStatus = c_int;

/// Every status, in code order.
const ALL: [riskseg_status; 19] = [
    riskseg_status::Ok,
    riskseg_status::NullPointer,
    riskseg_status::InvalidHandle,
    riskseg_status::InvalidParam,
    riskseg_status::StructVersion,
    riskseg_status::InvalidFrameSize,
    riskseg_status::InvalidStride,
    riskseg_status::UnsupportedFormat,
    riskseg_status::InvalidArgument,
    riskseg_status::Busy,
    riskseg_status::NothingInFlight,
    riskseg_status::Loader,
    riskseg_status::NoDevice,
    riskseg_status::Vulkan,
    riskseg_status::OutOfMemory,
    riskseg_status::Panic,
    riskseg_status::Io,
    riskseg_status::BadModelFile,
    riskseg_status::ModelMismatch,
];

impl riskseg_status {
    /// Every status, in code order.
    pub fn all() -> [riskseg_status; 19] {
        ALL
    }

    /// A short static description, NUL-terminated.
    pub fn description(self) -> &'static std::ffi::CStr {
        match self {
            riskseg_status::Ok => c"success",
            riskseg_status::NullPointer => c"a required pointer is NULL",
            riskseg_status::InvalidHandle => c"not a live handle of this type",
            riskseg_status::InvalidParam => c"a parameter is out of range",
            riskseg_status::StructVersion => c"unknown struct size or version",
            riskseg_status::InvalidFrameSize => c"invalid frame size",
            riskseg_status::InvalidStride => {
                c"row stride smaller than a row, or so large that the frame's extent overflows"
            }
            riskseg_status::UnsupportedFormat => c"unsupported format or enum value",
            riskseg_status::InvalidArgument => c"invalid argument",
            riskseg_status::Busy => c"frames in flight prevent it: wait first",
            riskseg_status::NothingInFlight => c"no frame is in flight",
            riskseg_status::Loader => c"the Vulkan loader could not be loaded",
            riskseg_status::NoDevice => c"no usable Vulkan device",
            riskseg_status::Vulkan => c"a Vulkan call failed",
            riskseg_status::OutOfMemory => c"out of memory",
            riskseg_status::Panic => c"internal error",
            riskseg_status::Io => c"a file-system call failed",
            riskseg_status::BadModelFile => c"not a valid model file",
            riskseg_status::ModelMismatch => c"the model file is for another stream",
        }
    }

    /// The status with this code, if any.
    pub fn from_raw(code: RawStatus) -> Option<riskseg_status> {
        usize::try_from(code).ok().and_then(|i| ALL.get(i).copied())
    }
}

/// A failed call: its status and the message for `riskseg_last_error`.
#[derive(Debug)]
pub struct Fail {
    /// The status returned.
    pub status: riskseg_status,
    /// The detail.
    pub message: String,
}

impl Fail {
    /// A failure with this status and message.
    pub fn new(status: riskseg_status, message: impl Into<String>) -> Fail {
        Fail {
            status,
            message: message.into(),
        }
    }

    /// A NULL argument.
    pub fn null(what: &str) -> Fail {
        Fail::new(riskseg_status::NullPointer, format!("`{what}` is NULL"))
    }
}

/// The status a library error maps to.
pub fn status_of(e: &Error) -> riskseg_status {
    match e {
        Error::InvalidParam { .. } | Error::UnknownParam { .. } => riskseg_status::InvalidParam,
        Error::InvalidFrameSize { .. } => riskseg_status::InvalidFrameSize,
        Error::BufferLength { .. } | Error::ForeignStream => riskseg_status::InvalidArgument,
        Error::InFlight => riskseg_status::Busy,
        Error::NothingInFlight => riskseg_status::NothingInFlight,
        Error::Loader(_) => riskseg_status::Loader,
        Error::NoDevice(_) | Error::MissingFeature { .. } => riskseg_status::NoDevice,
        Error::Vulkan { result, .. }
            if *result == vk::Result::ERROR_OUT_OF_HOST_MEMORY
                || *result == vk::Result::ERROR_OUT_OF_DEVICE_MEMORY =>
        {
            riskseg_status::OutOfMemory
        }
        Error::Vulkan { .. } => riskseg_status::Vulkan,
        Error::Allocation { .. } => riskseg_status::OutOfMemory,
        Error::Internal(_) => riskseg_status::Vulkan,
        // Variants the library adds later, until they get their own code.
        #[allow(unreachable_patterns)]
        _ => riskseg_status::InvalidArgument,
    }
}

/// The status a model-file error maps to.
pub fn model_file_status(e: &ModelFileError) -> riskseg_status {
    match e {
        ModelFileError::Io { .. } => riskseg_status::Io,
        ModelFileError::Truncated { .. }
        | ModelFileError::BadMagic { .. }
        | ModelFileError::UnsupportedVersion { .. }
        | ModelFileError::Checksum { .. }
        | ModelFileError::Corrupt(_)
        | ModelFileError::Inconsistent(_) => riskseg_status::BadModelFile,
        ModelFileError::SizeMismatch { .. } | ModelFileError::ParamsMismatch { .. } => {
            riskseg_status::ModelMismatch
        }
        ModelFileError::Engine(e) => status_of(e),
        // Variants the library adds later, until they get their own code.
        #[allow(unreachable_patterns)]
        _ => riskseg_status::InvalidArgument,
    }
}

impl From<ModelFileError> for Fail {
    fn from(e: ModelFileError) -> Fail {
        Fail::new(model_file_status(&e), e.to_string())
    }
}

impl From<Error> for Fail {
    fn from(e: Error) -> Fail {
        Fail::new(status_of(&e), e.to_string())
    }
}

thread_local! {
    static LAST_ERROR: RefCell<CString> = RefCell::new(CString::default());
}

/// Replaces this thread's last-error message.
pub fn set_last_error(message: &str) {
    let text = CString::new(message.replace('\0', " ")).unwrap_or_default();
    // During thread teardown the slot may be gone; then there is no one to
    // read the message anyway.
    let _ = LAST_ERROR.try_with(|slot| {
        if let Ok(mut s) = slot.try_borrow_mut() {
            *s = text;
        }
    });
}

/// This thread's last-error message; valid until the next call that sets it.
pub fn last_error_ptr() -> *const c_char {
    static EMPTY: &std::ffi::CStr = c"";
    LAST_ERROR
        .try_with(|slot| match slot.try_borrow() {
            Ok(s) => s.as_ptr(),
            Err(_) => EMPTY.as_ptr(),
        })
        .unwrap_or(EMPTY.as_ptr())
}

fn panic_text(payload: &(dyn std::any::Any + Send)) -> String {
    if let Some(s) = payload.downcast_ref::<&str>() {
        (*s).to_owned()
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s.clone()
    } else {
        String::from("(no message)")
    }
}

/// Runs the body of an extern function: a panic becomes
/// `RISKSEG_STATUS_PANIC`, a `Fail` its status; the last-error message is
/// set either way (to "" on success).
pub fn guard<F: FnOnce() -> Result<(), Fail>>(body: F) -> riskseg_status {
    let (status, message) = match catch_unwind(AssertUnwindSafe(body)) {
        Ok(Ok(())) => (riskseg_status::Ok, String::new()),
        Ok(Err(fail)) => (fail.status, fail.message),
        Err(payload) => {
            let text = format!("internal error (panic): {}", panic_text(&*payload));
            // Dropping a payload can itself panic; keep that inside too.
            let _ = catch_unwind(AssertUnwindSafe(move || drop(payload)));
            (riskseg_status::Panic, text)
        }
    };
    if catch_unwind(|| set_last_error(&message)).is_err() {
        return riskseg_status::Panic;
    }
    status
}
