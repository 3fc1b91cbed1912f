//! Versioned structs: every one begins with `uint32_t struct_size;
//! uint32_t version;`, and grows only by new fields at its end. Each has a
//! table of the sizes it has been published with ([`Versioned::SIZES`]):
//! a struct of any of them is accepted, read as far as it goes, and the
//! fields it lacks take their defaults (as Vulkan and zstd do); a size that
//! was never published is refused with `RISKSEG_STATUS_STRUCT_VERSION`
//! before anything past the first eight bytes is read. Out-structs are
//! written as far as their `struct_size` goes and no further.
//!
//! `version` names the meaning of the fields, not the layout: it stays 1
//! while a struct only grows, and `struct_size` tells which fields a
//! caller has.
//!
//! When a struct grows: add the field at the end, keep the old layout as a
//! private `#[repr(C)]` copy (`riskseg_frame_v1`), append the new size to
//! the table, and read the new field only where `struct_size` covers it.

use std::mem::size_of;

use super::status::{riskseg_status, Fail};

/// A `repr(C)` struct that begins with `struct_size` and `version`.
pub(crate) trait Versioned: Copy + 'static {
    /// The C name, for messages.
    const NAME: &'static str;
    /// The current `version`.
    const VERSION: u32;
    /// Every `struct_size` this struct has been published with, oldest
    /// first; the last is its size now.
    const SIZES: &'static [usize];
    /// How a caller fills the first two fields, for messages.
    const HOW: &'static str;
    /// The defaults, with the current `struct_size` and `version`.
    fn defaults() -> Self;
}

/// The published sizes as text ("48 or 56").
fn sizes_text<T: Versioned>() -> String {
    let sizes: Vec<String> = T::SIZES.iter().map(usize::to_string).collect();
    match sizes.split_last() {
        Some((last, [])) => last.clone(),
        Some((last, rest)) => format!("{} or {last}", rest.join(", ")),
        None => String::new(),
    }
}

/// Reads `struct_size` and `version` and checks them against the table;
/// returns the size.
///
/// # Safety
/// `ptr` is NULL or points to at least eight readable bytes.
pub(crate) unsafe fn check_header<T: Versioned>(ptr: *const T, what: &str) -> Result<usize, Fail> {
    if ptr.is_null() {
        return Err(Fail::null(what));
    }
    let head = ptr as *const u32;
    // SAFETY: the caller's contract; unaligned reads tolerate any pointer.
    let (size, version) = unsafe { (head.read_unaligned(), head.add(1).read_unaligned()) };
    let size = size as usize;
    if !T::SIZES.contains(&size) || version != T::VERSION {
        return Err(Fail::new(
            riskseg_status::StructVersion,
            format!(
                "{what} has struct_size {size} and version {version}; this library knows {} \
                 of struct_size {} and version {} ({})",
                T::NAME,
                sizes_text::<T>(),
                T::VERSION,
                T::HOW
            ),
        ));
    }
    Ok(size)
}

/// A copy of the caller's struct: as many bytes as its `struct_size`
/// says, the rest (fields of later layouts) from the defaults. The copy's
/// `struct_size` is the caller's. Any alignment is accepted.
///
/// # Safety
/// `ptr` is NULL or points to eight readable bytes, and to `struct_size`
/// readable bytes when that is a published size.
pub(crate) unsafe fn read<T: Versioned>(ptr: *const T, what: &str) -> Result<T, Fail> {
    // SAFETY: the caller's contract.
    let size = unsafe { check_header(ptr, what) }?;
    let mut value = T::defaults();
    // SAFETY: `size` is a published size, at most `size_of::<T>()`; the
    // caller's struct has `size` readable bytes; every field of these
    // structs is an integer, a float, a raw pointer or an optional
    // function pointer, so any bytes make a valid value.
    unsafe {
        std::ptr::copy_nonoverlapping(
            ptr as *const u8,
            &mut value as *mut T as *mut u8,
            size.min(size_of::<T>()),
        )
    };
    Ok(value)
}

/// Writes the first `size` bytes of `value` to `ptr`: a caller's
/// out-struct, or a struct being filled, of that published size.
///
/// # Safety
/// `ptr` is writable for `size` bytes; `size` is one of `T::SIZES`.
pub(crate) unsafe fn write_prefix<T: Versioned>(ptr: *mut T, value: &T, size: usize) {
    // SAFETY: the caller's contract; a byte copy, so any alignment works.
    unsafe {
        std::ptr::copy_nonoverlapping(
            value as *const T as *const u8,
            ptr as *mut u8,
            size.min(size_of::<T>()),
        )
    };
}

/// Fills the caller's struct of `size` bytes with the defaults and that
/// `struct_size`: the `_init` functions.
///
/// # Safety
/// `ptr` is NULL or writable for `size` bytes.
pub(crate) unsafe fn init<T: Versioned>(ptr: *mut T, size: usize, what: &str) -> Result<(), Fail> {
    if ptr.is_null() {
        return Err(Fail::null(what));
    }
    if !T::SIZES.contains(&size) {
        return Err(Fail::new(
            riskseg_status::StructVersion,
            format!(
                "{what}: struct_size {size} is not a size {} has been published with ({}); \
                 pass sizeof(*{what}) from riskseg.h",
                T::NAME,
                sizes_text::<T>()
            ),
        ));
    }
    // SAFETY: the caller's contract; `size` is published, and at least
    // the eight bytes of the first two fields.
    unsafe {
        write_prefix(ptr, &T::defaults(), size);
        // The table's entries are struct sizes, far below 4 GiB.
        (ptr as *mut u32).write_unaligned(size as u32);
    }
    Ok(())
}
