//! Bad parameters and bad frame sizes give typed errors that name the
//! field; nothing panics.

mod common;

use riskseg::{Error, Params};

fn field_of(e: Error) -> String {
    match e {
        Error::InvalidParam { field, .. } => field.to_string(),
        other => panic!("expected InvalidParam, got {other:?}"),
    }
}

#[test]
fn bad_parameters_name_their_field() {
    let cases: Vec<(&str, Params)> = vec![
        (
            "k",
            Params {
                k: 0,
                ..Params::default()
            },
        ),
        (
            "k",
            Params {
                k: 17,
                ..Params::default()
            },
        ),
        (
            "sigma",
            Params {
                sigma: f32::NAN,
                ..Params::default()
            },
        ),
        (
            "sigma",
            Params {
                sigma: 0.0,
                ..Params::default()
            },
        ),
        (
            "beta",
            Params {
                beta: -0.1,
                ..Params::default()
            },
        ),
        (
            "beta",
            Params {
                beta: f32::INFINITY,
                ..Params::default()
            },
        ),
        (
            "theta_act",
            Params {
                theta_act: 0.0,
                ..Params::default()
            },
        ),
        (
            "theta_act",
            Params {
                theta_act: 1.5,
                ..Params::default()
            },
        ),
        (
            "w_init",
            Params {
                w_init: 2.0,
                ..Params::default()
            },
        ),
        (
            "w_stat",
            Params {
                w_stat: 0.0,
                ..Params::default()
            },
        ),
        (
            "w_spat",
            Params {
                w_spat: -1.0,
                ..Params::default()
            },
        ),
        (
            "theta_edge",
            Params {
                theta_edge: f32::NAN,
                ..Params::default()
            },
        ),
        (
            "t0",
            Params {
                t0: 0.0,
                ..Params::default()
            },
        ),
        (
            "t0",
            Params {
                t0: 1.5,
                ..Params::default()
            },
        ),
        (
            "novelty",
            Params {
                novelty: 0.0,
                ..Params::default()
            },
        ),
        (
            "theta_replace",
            Params {
                theta_replace: 1.1,
                ..Params::default()
            },
        ),
        (
            "bootstrap_weight",
            Params {
                bootstrap_weight: -0.5,
                ..Params::default()
            },
        ),
        (
            "k_max",
            Params {
                k_max: 1001,
                ..Params::default()
            },
        ),
    ];
    for (field, p) in &cases {
        assert_eq!(field_of(p.validate().unwrap_err()), *field, "{p:?}");
    }
    assert!(Params::default().validate().is_ok());
    for k in 1..=riskseg::MAX_K {
        assert!(
            Params {
                k,
                ..Params::default()
            }
            .validate()
            .is_ok(),
            "k = {k}"
        );
    }

    // The engine refuses them too, before touching the device.
    let engine = common::engine();
    for (field, p) in cases {
        assert_eq!(field_of(engine.create_stream(8, 8, &p).unwrap_err()), field);
    }
    common::assert_no_validation_errors(&engine);
}

#[test]
fn set_by_name_rejects_unknown_names_and_bad_values() {
    let mut p = Params::default();
    p.set("sigma", "9.5").unwrap();
    p.set("learning", "traditional").unwrap();
    p.set("criterion", "paper_eq3").unwrap();
    assert_eq!(p.sigma, 9.5);
    match p.set("sigmaa", "1").unwrap_err() {
        Error::UnknownParam { name, valid } => {
            assert_eq!(name, "sigmaa");
            for n in riskseg::PARAM_NAMES {
                assert!(valid.contains(n), "{n} missing from {valid}");
            }
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(field_of(p.set("k", "ten").unwrap_err()), "k");
    assert_eq!(field_of(p.set("k", "-1").unwrap_err()), "k");
    assert_eq!(
        field_of(p.set("learning", "sometimes").unwrap_err()),
        "learning"
    );
    // Every entry parses back to the same parameters.
    let mut q = Params {
        k: 3,
        ..Params::default()
    };
    for (name, value) in p.entries() {
        q.set(name, &value).unwrap();
    }
    assert_eq!(p, q);
}

#[test]
fn bad_frame_sizes_are_refused() {
    let engine = common::engine();
    let p = Params::default();
    for (w, h) in [(0, 10), (10, 0), (0, 0), (100_000, 100_000), (u32::MAX, 2)] {
        match engine.create_stream(w, h, &p) {
            Err(Error::InvalidFrameSize { width, height, .. }) => {
                assert_eq!((width, height), (w, h))
            }
            Err(other) => panic!("{w}x{h}: {other:?}"),
            Ok(_) => panic!("{w}x{h} accepted"),
        }
    }
    let mut s = engine.create_stream(4, 3, &p).unwrap();
    match s.process(&[0u8; 35]).unwrap_err() {
        Error::BufferLength { expected, got, .. } => assert_eq!((expected, got), (36, 35)),
        other => panic!("{other:?}"),
    }
    let mut out = vec![0.0; 11];
    assert!(matches!(
        s.process_into(&[0u8; 36], &mut out),
        Err(Error::BufferLength {
            expected: 12,
            got: 11,
            ..
        })
    ));
    // A refused frame changed nothing: the stream still works from frame 0.
    assert_eq!(s.frame_index(), 0);
    s.process(&[7u8; 36]).unwrap();
    assert_eq!(s.frame_index(), 1);
    common::assert_no_validation_errors(&engine);
}

/// An integer parameter too large for its type says so, with the bound.
#[test]
fn too_large_integers_say_so() {
    let mut p = Params::default();
    let e = p
        .set("bootstrap_frames", "4294967296")
        .unwrap_err()
        .to_string();
    assert!(e.contains("too large") && e.contains("4294967295"), "{e}");
    let e = p.set("bootstrap_frames", "-1").unwrap_err().to_string();
    assert!(e.contains("not a non-negative integer"), "{e}");
}
