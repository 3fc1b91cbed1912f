//! Out-of-memory on any allocation surfaces as a typed error, leaks
//! nothing the validation layer can see, and the engine still drops cleanly.
//! Alone in its own test binary: failure injection is process-wide.

mod common;

use riskseg::testing::inject_allocation_failure;
use riskseg::{Error, Params};

#[test]
fn allocation_failures_are_errors_at_every_point() {
    let engine = common::engine();
    let params = Params::default();
    let mut failures = 0;
    for n in 0..20 {
        inject_allocation_failure(Some(n));
        match engine.create_stream(33, 17, &params) {
            Err(Error::Allocation { .. }) => failures += 1,
            Err(other) => panic!("allocation {n}: unexpected {other:?}"),
            Ok(mut s) => {
                // Past the stream's own buffers: a model readback allocates too.
                match s.model() {
                    Ok(_) | Err(Error::Allocation { .. }) => {}
                    Err(other) => panic!("readback after {n}: {other:?}"),
                }
                inject_allocation_failure(None);
                s.process(&vec![9u8; 33 * 17 * 3]).unwrap();
            }
        }
    }
    inject_allocation_failure(None);
    assert!(
        failures >= 10,
        "every stream buffer allocation can fail ({failures})"
    );
    // The engine is intact.
    let mut s = engine.create_stream(33, 17, &params).unwrap();
    s.process(&vec![9u8; 33 * 17 * 3]).unwrap();
    drop(s);
    common::assert_no_validation_errors(&engine);
    drop(engine);
}
