//! Large frames: a model over the device's maxStorageBufferRange is split
//! over several buffers (1440p at k = 10 on lavapipe, whose range is
//! 128 MiB), and a frame whose model cannot be split within the device's
//! limits is refused before anything is allocated, in the user's terms.

mod common;

use common::Rng;
use riskseg::reference::{self, Model};
use riskseg::testing::{self, Buf};
use riskseg::{Error, Params};

/// 2560 x 1440 at k = 10 (147 MB of weights, over lavapipe's 128 MiB
/// range): two frames run, the model is split, and the prototypes the
/// frames learned are read back from every buffer.
#[test]
fn a_1440p_stream_at_k_10_runs() {
    let engine = common::engine();
    let (w, h) = (2560u32, 1440u32);
    let params = Params::default();
    assert_eq!(params.k, 10);
    let mut s = engine.create_stream(w, h, &params).unwrap();
    let chunks = testing::model_chunks(&s);
    if engine.device_info().device_type == "CPU" {
        assert_eq!(chunks.buffers, 2, "{chunks:?}");
    }
    let n = (w * h) as usize;
    let mut rng = Rng::new(common::seed("a_1440p_stream_at_k_10_runs"));
    let rgb = rng.bytes(3 * n);
    for _ in 0..2 {
        let (out, _) = s.process(&rgb).unwrap();
        assert!(out.iter().all(|p| (0.0..=1.0).contains(p)));
    }
    // Frame 0 (bootstrap) learned every pixel's color into slot 0; frame 1,
    // the same, matched it.
    let model = s.model().unwrap();
    let packed = reference::pack_rgb(&rgb);
    assert!(model.protos[..n] == packed[..], "slot 0");
    assert!(model.protos[n..].iter().all(|&q| q == 0), "slots 1 to 9");
    // A model in every slot reads back as written, through every buffer.
    let mut full = Model::empty(n, 10);
    for (j, (pr, wt)) in full.protos.iter_mut().zip(&mut full.weights).enumerate() {
        *pr = (j as u32).wrapping_mul(2_654_435_761) | reference::OCCUPIED;
        *wt = rng.unit();
    }
    s.set_model(&full).unwrap();
    assert!(s.model().unwrap() == full, "model round trip");
    s.process(&rgb).unwrap();
    common::assert_no_validation_errors(&engine);
}

/// A model that more than `MODEL_CHUNKS` buffers within the device's range
/// would hold is refused when the stream is created, saying so in MiB.
#[test]
fn a_model_past_the_device_limits_is_refused() {
    let engine = common::engine();
    let params = Params {
        k: 16,
        ..Params::default()
    };
    // 2 slots per buffer at most: the 16 slots need 8 buffers of 2.
    let slot = 4 * 64 * 48;
    testing::cap_model_chunks(&engine, Some(2 * slot - 4));
    let err = engine.create_stream(64, 48, &params).unwrap_err();
    let Error::InvalidFrameSize { reason, .. } = &err else {
        panic!("{err}");
    };
    assert!(
        reason.contains("k = 16") && reason.contains("MiB"),
        "{reason}"
    );
    testing::cap_model_chunks(&engine, Some(2 * slot));
    let mut s = engine.create_stream(64, 48, &params).unwrap();
    assert_eq!(testing::model_chunks(&s).buffers, testing::MODEL_CHUNKS);
    // Every buffer is bound: the model reads back empty, and the hooks see
    // the buffers one after the other.
    assert!(s.model().unwrap().protos.iter().all(|&p| p == 0));
    assert_eq!(s.read_buffer(Buf::Weights).unwrap().len() as u64, 16 * slot);
    common::assert_no_validation_errors(&engine);
}
