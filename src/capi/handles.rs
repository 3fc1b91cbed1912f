//! The registry of live handles. A handle given to C is not an address: it
//! is a serial number, unique for as long as the library is loaded, that
//! the registry maps to the object and its type. So a destroyed handle is
//! refused with `RISKSEG_STATUS_INVALID_HANDLE` even after a new handle's
//! object has been allocated at the destroyed one's address (which glibc
//! does at once for a block of the same size), as is a handle of the other
//! type, or any pointer that never was a handle, without reading the
//! memory it points to.
//!
//! Serials start at [`FIRST`] and grow by [`STEP`]; on a 64-bit target they
//! cannot run out, on a 32-bit one they would wrap after about 2^28
//! handles, and a wrapped serial still skips every live one.

use std::collections::BTreeMap;
use std::sync::{Mutex, MutexGuard};

use super::status::{riskseg_status, Fail};

/// The two handle types.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    /// `riskseg_engine`.
    Engine,
    /// `riskseg_stream`.
    Stream,
}

impl Kind {
    fn name(self) -> &'static str {
        match self {
            Kind::Engine => "riskseg_engine",
            Kind::Stream => "riskseg_stream",
        }
    }
}

/// The first serial: far from the addresses a small program's heap or
/// stack has on 64-bit Linux, so that a stray address is not mistaken for
/// a handle in a message, and never NULL.
#[cfg(target_pointer_width = "64")]
const FIRST: usize = 0x5253_0000_0000_0010;
#[cfg(not(target_pointer_width = "64"))]
const FIRST: usize = 0x5253_0010;
/// Serials are multiples of 16 (aligned like a heap block, for callers
/// that keep flags in a pointer's low bits).
const STEP: usize = 16;

struct Entry {
    kind: Kind,
    /// The address of the boxed object.
    addr: usize,
}

struct Registry {
    live: BTreeMap<usize, Entry>,
    next: usize,
}

static REGISTRY: Mutex<Registry> = Mutex::new(Registry {
    live: BTreeMap::new(),
    next: FIRST,
});

fn registry() -> MutexGuard<'static, Registry> {
    // The registry is consistent after every operation, so a poisoned lock
    // is still usable.
    REGISTRY.lock().unwrap_or_else(|p| p.into_inner())
}

/// Moves `value` to the heap, records it under a new serial, and returns
/// the serial as the handle.
pub fn register<T>(kind: Kind, value: T) -> *mut T {
    let addr = Box::into_raw(Box::new(value)) as usize;
    let mut r = registry();
    let mut handle = r.next;
    while handle == 0 || r.live.contains_key(&handle) {
        handle = handle.wrapping_add(STEP);
    }
    r.next = handle.wrapping_add(STEP);
    r.live.insert(handle, Entry { kind, addr });
    handle as *mut T
}

fn lookup(r: &Registry, handle: usize, kind: Kind) -> Result<usize, Fail> {
    match r.live.get(&handle) {
        Some(e) if e.kind == kind => Ok(e.addr),
        Some(e) => Err(Fail::new(
            riskseg_status::InvalidHandle,
            format!("expected a {}, got a {}", kind.name(), e.kind.name()),
        )),
        None => Err(Fail::new(
            riskseg_status::InvalidHandle,
            format!(
                "{handle:#x} is not a live {} (destroyed, or never created)",
                kind.name()
            ),
        )),
    }
}

/// Checks that `handle` is a live handle of `kind` and borrows its object.
///
/// # Safety
/// `T` is the type registered for `kind`, and the handle must not be
/// destroyed while the borrow lives (the caller's contract: no destroy
/// concurrent with another call on the same handle).
pub unsafe fn get<'a, T>(handle: *const T, kind: Kind, what: &str) -> Result<&'a T, Fail> {
    if handle.is_null() {
        return Err(Fail::null(what));
    }
    let addr = lookup(&registry(), handle as usize, kind)?;
    // SAFETY: registered handles map to live boxes of the kind's type, and
    // the caller keeps it alive.
    Ok(unsafe { &*(addr as *const T) })
}

/// Unregisters a live handle and returns ownership of its object; NULL
/// gives `None`.
///
/// # Safety
/// `T` is the type registered for `kind`; no other call may be using the
/// handle.
pub unsafe fn take<T>(handle: *mut T, kind: Kind) -> Result<Option<Box<T>>, Fail> {
    if handle.is_null() {
        return Ok(None);
    }
    let mut r = registry();
    let addr = lookup(&r, handle as usize, kind)?;
    r.live.remove(&(handle as usize));
    drop(r);
    // SAFETY: it was made by `register` with the same `T` and is no longer
    // reachable from the registry, so this is the only owner.
    Ok(Some(unsafe { Box::from_raw(addr as *mut T) }))
}
