//! `Engine::copy_bandwidth`, the device copy that sets a GPU's floors
//! (docs/performance.md): it runs under synchronization validation without
//! an error and gives a finite, positive bandwidth; a failed allocation is
//! an error that leaves the engine working.

mod common;

use riskseg::testing::inject_allocation_failure;
use riskseg::MAX_COPY_BYTES;

#[test]
fn copy_bandwidth_is_measured_cleanly() {
    let engine = common::engine();
    let heap = engine
        .device_info()
        .heaps
        .iter()
        .filter(|h| h.1)
        .map(|h| h.0)
        .max()
        .unwrap();
    let mib = 1 << 20;
    let b = engine.copy_bandwidth(16 * mib, 4).unwrap();
    assert_eq!(b.bytes, (16 * mib).min(heap / 8).min(MAX_COPY_BYTES));
    assert_eq!(b.copies, 4);
    let gbps = b.moved_gbps();
    assert!(gbps.is_finite() && gbps > 0.0, "{b:?}: {gbps} GB/s");
    // Sizes round up to 4 bytes; zero copies are one.
    let small = engine.copy_bandwidth(5, 0).unwrap();
    assert_eq!((small.bytes, small.copies), (8, 1));
    assert!(small.seconds > 0.0);
    // Beyond an eighth of the device-local heap, or 1 GiB, the copy is
    // capped.
    let capped = engine.copy_bandwidth(u64::MAX, 1).unwrap();
    let cap = std::cmp::max(4, (heap / 8).min(MAX_COPY_BYTES)).div_ceil(4) * 4;
    assert_eq!(capped.bytes, cap);
    // Either buffer's allocation failing is an allocation error that
    // frees what was made; the engine goes on (this binary's only test:
    // the injection is process-wide).
    for n in 0..2 {
        inject_allocation_failure(Some(n));
        let e = engine.copy_bandwidth(mib, 1).unwrap_err();
        inject_allocation_failure(None);
        assert!(matches!(e, riskseg::Error::Allocation { .. }), "{e}");
        assert!(engine.copy_bandwidth(mib, 1).is_ok());
    }
    common::assert_no_validation_errors(&engine);
}
