//! Property tests (proptest): parameters, parameter text, frame sizes and
//! the model-file decoder take any input without panicking, and every
//! refusal is the typed error that names what is wrong.

mod common;

use proptest::prelude::*;
use proptest::test_runner::{Config, TestRunner};
use riskseg::model_file::{self, crc64, ModelFile};
use riskseg::reference::Model;
use riskseg::{Engine, Error, Params, MAX_K, PARAM_NAMES};

/// Any f32, with the edge values drawn often.
fn any_f32() -> impl Strategy<Value = f32> {
    prop_oneof![
        3 => any::<f32>(),
        1 => Just(f32::NAN),
        1 => Just(f32::INFINITY),
        1 => Just(f32::NEG_INFINITY),
        1 => Just(-0.0f32),
        1 => Just(f32::MIN_POSITIVE),
        1 => Just(f32::MAX),
        4 => -2.0f32..2.0,
        2 => 0.0f32..300.0,
    ]
}

fn any_u32() -> impl Strategy<Value = u32> {
    prop_oneof![
        2 => any::<u32>(),
        3 => 0u32..=20,
        2 => 0u32..=1100,
        1 => Just(u32::MAX),
    ]
}

/// Values for the parameters given by name, not number: each is tried on
/// every such parameter and kept where `Params::set` takes it.
const ENUM_VALUES: [&str; 8] = [
    "least_background",
    "paper_eq3",
    "conditional",
    "traditional",
    "w_init",
    "posterior",
    "",
    "bogus",
];

fn any_params() -> impl Strategy<Value = Params> {
    let ints = (any_u32(), any_u32(), any_u32());
    let a = (
        any_f32(),
        any_f32(),
        any_f32(),
        any_f32(),
        any_f32(),
        any_f32(),
    );
    let b = (any_f32(), any_f32(), any_f32(), any_f32(), any_f32());
    let enums = proptest::collection::vec(0..ENUM_VALUES.len(), PARAM_NAMES.len());
    (ints, a, b, enums).prop_map(
        |(
            (k, k_max, bootstrap_frames),
            (beta, theta_act, w_init, w_stat, w_spat, theta_edge),
            (t0, sigma, novelty, theta_replace, bootstrap_weight),
            choice,
        )| {
            let mut p = Params::default();
            // Parameters given by name: those whose text is not a number.
            let named: Vec<&str> = p
                .entries()
                .into_iter()
                .filter(|(_, v)| v.parse::<f64>().is_err())
                .map(|(n, _)| n)
                .collect();
            for (name, c) in named.into_iter().zip(choice) {
                let _ = p.set(name, ENUM_VALUES[c]);
            }
            p.k = k;
            p.beta = beta;
            p.theta_act = theta_act;
            p.w_init = w_init;
            p.k_max = k_max;
            p.w_stat = w_stat;
            p.w_spat = w_spat;
            p.theta_edge = theta_edge;
            p.t0 = t0;
            p.sigma = sigma;
            p.novelty = novelty;
            p.theta_replace = theta_replace;
            p.bootstrap_frames = bootstrap_frames;
            p.bootstrap_weight = bootstrap_weight;
            p
        },
    )
}

/// The documented range of every numeric field but the calibration pair
/// (which `any_params` keeps at its defaults), independently of
/// `Params::validate`: (name, value, lo, hi, lo excluded).
fn ranges(p: &Params) -> Vec<(&'static str, f64, f64, f64, bool)> {
    vec![
        ("k", f64::from(p.k), 1.0, f64::from(MAX_K), false),
        ("k_max", f64::from(p.k_max), 0.0, 1000.0, false),
        ("beta", f64::from(p.beta), 0.0, 1.0, false),
        ("theta_act", f64::from(p.theta_act), 0.0, 1.0, true),
        ("w_init", f64::from(p.w_init), 0.0, 1.0, false),
        ("w_stat", f64::from(p.w_stat), 0.0, 1e6, true),
        ("w_spat", f64::from(p.w_spat), 0.0, 1e6, false),
        ("theta_edge", f64::from(p.theta_edge), 0.0, 1.0, false),
        ("t0", f64::from(p.t0), 0.0, 1.0, true),
        ("sigma", f64::from(p.sigma), 0.0, 255.0, true),
        ("novelty", f64::from(p.novelty), 0.0, 1e6, true),
        ("theta_replace", f64::from(p.theta_replace), 0.0, 1.0, false),
        (
            "bootstrap_weight",
            f64::from(p.bootstrap_weight),
            0.0,
            1.0,
            false,
        ),
    ]
}

fn in_range(v: f64, lo: f64, hi: f64, open: bool) -> bool {
    v.is_finite() && (if open { v > lo } else { v >= lo }) && v <= hi
}

proptest! {
    #![proptest_config(Config { cases: 2000, ..Config::default() })]

    #[test]
    fn validate_accepts_exactly_the_documented_ranges(p in any_params()) {
        let r = ranges(&p);
        match p.validate() {
            Ok(()) => {
                for (name, v, lo, hi, open) in r {
                    prop_assert!(in_range(v, lo, hi, open), "{name} = {v} accepted");
                }
                // Derived values stay usable.
                prop_assert!(p.inv_two_sigma2().is_finite());
                let _ = (p.active_dist2(), p.edge_threshold());
                for t in 0..p.k_max.min(3) {
                    prop_assert!(p.temperature(t).is_finite());
                }
            }
            Err(Error::InvalidParam { field, reason }) => {
                prop_assert!(PARAM_NAMES.contains(&field), "unknown field {field}");
                prop_assert!(!reason.is_empty());
                let (_, v, lo, hi, open) = r
                    .into_iter()
                    .find(|e| e.0 == field)
                    .ok_or_else(|| TestCaseError::fail(format!("no range for {field}")))?;
                prop_assert!(!in_range(v, lo, hi, open), "{field} = {v} refused: {reason}");
            }
            Err(e) => prop_assert!(false, "unexpected error {e}"),
        }
    }

    #[test]
    fn entries_round_trip_through_set(p in any_params()) {
        let mut q = Params::default();
        for (name, value) in p.entries() {
            prop_assert!(q.set(name, &value).is_ok(), "{name}={value}");
        }
        // Bit-exact, NaN payloads aside.
        prop_assert_eq!(format!("{:?}", q.entries()), format!("{:?}", p.entries()));
    }

    #[test]
    fn set_takes_any_text(
        name in prop_oneof![
            3 => proptest::sample::select(PARAM_NAMES.to_vec()).prop_map(String::from),
            1 => ".{0,20}",
        ],
        value in prop_oneof![
            ".{0,30}",
            any::<f64>().prop_map(|v| v.to_string()),
            any::<i64>().prop_map(|v| v.to_string()),
            Just("NaN".to_string()),
            Just("inf".to_string()),
            Just("-inf".to_string()),
            Just(" 1e40 ".to_string()),
            Just("4294967296".to_string()),
        ],
    ) {
        let mut p = Params::default();
        match p.set(&name, &value) {
            Ok(()) => {
                prop_assert!(PARAM_NAMES.contains(&name.as_str()));
                let _ = p.validate();
            }
            Err(Error::UnknownParam { name: n, valid }) => {
                prop_assert!(!PARAM_NAMES.contains(&name.as_str()));
                prop_assert_eq!(n, name);
                prop_assert_eq!(valid, PARAM_NAMES.join(", "));
                prop_assert_eq!(p, Params::default());
            }
            Err(Error::InvalidParam { field, .. }) => {
                prop_assert_eq!(field, name.as_str());
                prop_assert_eq!(p, Params::default());
            }
            Err(e) => prop_assert!(false, "unexpected error {e}"),
        }
    }
}

/// A small valid model file for decoder properties.
fn sample_file(w: u32, h: u32, k: u32, seed: u64) -> ModelFile {
    let mut rng = common::Rng::new(seed);
    let npix = (w * h) as usize;
    let n = npix * k as usize;
    ModelFile {
        width: w,
        height: h,
        frame_index: rng.next_u64() % 100_000,
        params: Params {
            k,
            ..Params::default()
        },
        model: Model {
            npix,
            k: k as usize,
            protos: (0..n)
                .map(|_| {
                    let q = rng.next_u64() as u32 & 0x00FF_FFFF;
                    if rng.below(4) == 0 {
                        0
                    } else {
                        q | 0xFF00_0000
                    }
                })
                .collect(),
            weights: (0..n).map(|_| rng.unit()).collect(),
        },
    }
}

/// Recomputes both checksums, so mutations reach the parts behind them.
fn fix_checksums(b: &mut [u8]) {
    if b.len() >= 48 {
        let c = crc64(&b[..40]);
        b[40..48].copy_from_slice(&c.to_le_bytes());
    }
    if b.len() >= 56 {
        let end = b.len() - 8;
        let c = crc64(&b[..end]);
        b[end..].copy_from_slice(&c.to_le_bytes());
    }
}

#[derive(Clone, Debug)]
enum Mutation {
    Set(usize, u8),
    Truncate(usize),
    Insert(usize, u8),
    Remove(usize),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        4 => (any::<usize>(), any::<u8>()).prop_map(|(i, b)| Mutation::Set(i, b)),
        1 => any::<usize>().prop_map(Mutation::Truncate),
        1 => (any::<usize>(), any::<u8>()).prop_map(|(i, b)| Mutation::Insert(i, b)),
        1 => any::<usize>().prop_map(Mutation::Remove),
    ]
}

fn apply(b: &mut Vec<u8>, m: &Mutation) {
    let n = b.len().max(1);
    match *m {
        Mutation::Set(i, v) if !b.is_empty() => b[i % n] = v,
        Mutation::Truncate(i) => b.truncate(i % n),
        Mutation::Insert(i, v) => b.insert(i % (b.len() + 1), v),
        Mutation::Remove(i) if !b.is_empty() => {
            b.remove(i % n);
        }
        _ => {}
    }
}

/// A decoded file must be self-consistent and re-encode to what decodes to
/// the same value.
fn decoded_is_sound(f: &ModelFile) -> Result<(), TestCaseError> {
    prop_assert!(
        f.check().is_ok(),
        "decoded file fails check: {:?}",
        f.check()
    );
    let again = model_file::decode(&model_file::encode(f));
    prop_assert!(matches!(again, Ok(ref g) if g == f));
    Ok(())
}

proptest! {
    #![proptest_config(Config { cases: 1000, ..Config::default() })]

    #[test]
    fn decode_takes_random_bytes(bytes in proptest::collection::vec(any::<u8>(), 0..600)) {
        if let Ok(f) = model_file::decode(&bytes) {
            decoded_is_sound(&f)?;
        }
    }

    #[test]
    fn decode_takes_random_bytes_behind_a_valid_header(
        w in 1u32..6, h in 1u32..6, k in 1u32..=MAX_K,
        tail in proptest::collection::vec(any::<u8>(), 0..1200),
        fix in any::<bool>(),
    ) {
        let f = sample_file(w, h, k, 1);
        let mut bytes = model_file::encode(&f)[..48].to_vec();
        bytes.extend_from_slice(&tail);
        if fix {
            fix_checksums(&mut bytes);
        }
        if let Ok(f) = model_file::decode(&bytes) {
            decoded_is_sound(&f)?;
        }
    }

    #[test]
    fn decode_takes_mutated_files(
        w in 1u32..8, h in 1u32..8, k in 1u32..=MAX_K, seed in any::<u64>(),
        mutations in proptest::collection::vec(mutation(), 1..6),
        fix in any::<bool>(),
    ) {
        let f = sample_file(w, h, k, seed);
        let orig = model_file::encode(&f);
        prop_assert!(matches!(model_file::decode(&orig), Ok(ref g) if *g == f));
        let mut bytes = orig.clone();
        for m in &mutations {
            apply(&mut bytes, m);
        }
        if fix {
            fix_checksums(&mut bytes);
        }
        match model_file::decode(&bytes) {
            Ok(g) => {
                decoded_is_sound(&g)?;
                // Without fixed checksums only an unchanged file decodes.
                prop_assert!(fix || bytes == orig, "altered file accepted");
            }
            Err(_) => prop_assert!(bytes != orig),
        }
    }
}

/// One case of [`frame_sizes`]: zero is refused, sizes whose buffers would
/// overflow or exceed the device are refused before any allocation, and
/// small sizes work. Only small streams are actually created (lavapipe
/// allocations for big valid sizes are slow).
fn frame_size_case(engine: &Engine, w: u32, h: u32, k: u32) -> Result<(), TestCaseError> {
    let p = Params {
        k,
        ..Params::default()
    };
    let npix = u64::from(w) * u64::from(h);
    let k_ok = (1..=MAX_K).contains(&k);
    // Refused before allocation: bad k, a zero side, or more pixels than
    // any device allows (the limit the stream checks first).
    let must_fail = !k_ok || w == 0 || h == 0 || npix > u64::from(u32::MAX / 2);
    if !must_fail && npix > 4096 {
        return Ok(()); // valid or device-dependent, and slow to create
    }
    match engine.create_stream(w, h, &p) {
        Ok(mut s) => {
            prop_assert!(!must_fail, "{w}x{h} k={k} accepted");
            prop_assert_eq!((s.width(), s.height()), (w, h));
            let frame = vec![128u8; (npix * 3) as usize];
            let (out, _) = s
                .process(&frame)
                .map_err(|e| TestCaseError::fail(e.to_string()))?;
            prop_assert_eq!(out.len() as u64, npix);
            // Wrong-size frames and outputs are typed errors.
            let short_frame = s.process(&frame[..frame.len() - 1]);
            let refused = matches!(short_frame, Err(Error::BufferLength { .. }));
            prop_assert!(refused, "short frame: {:?}", short_frame.map(|_| ()));
            let mut short = vec![0.0; npix as usize - 1];
            let short_out = s.process_into(&frame, &mut short);
            let refused = matches!(short_out, Err(Error::BufferLength { .. }));
            prop_assert!(refused, "short output: {:?}", short_out.map(|_| ()));
        }
        Err(Error::InvalidFrameSize { width, height, .. }) => {
            prop_assert!(k_ok, "bad k {k} reported as a frame size");
            prop_assert_eq!((width, height), (w, h));
            prop_assert!(must_fail, "{w}x{h} refused");
        }
        Err(Error::InvalidParam { field, .. }) => {
            prop_assert!(!k_ok && field == "k", "{w}x{h} k={k}: field {field}");
        }
        Err(e) => prop_assert!(false, "{w}x{h} k={k}: unexpected {e}"),
    }
    Ok(())
}

fn run_sizes(dims: impl Strategy<Value = u32> + Clone, keep: fn(u32, u32) -> bool) {
    let engine = common::engine();
    let k = prop_oneof![Just(1u32), Just(10), Just(MAX_K), Just(0), Just(MAX_K + 1)];
    let mut runner = TestRunner::new(Config {
        cases: 96,
        failure_persistence: None,
        ..Config::default()
    });
    let cases = (dims.clone(), dims, k).prop_filter("excluded", move |(w, h, _)| keep(*w, *h));
    let result = runner.run(&cases, |(w, h, k)| frame_size_case(&engine, w, h, k));
    if let Err(e) = result {
        panic!("{e}");
    }
    common::assert_no_validation_errors(&engine);
}

/// Pixel counts below 2^58, where 4·k·npix (k ≤ 16) fits in a u64.
#[test]
fn frame_sizes() {
    let dim = prop_oneof![
        2 => 0u32..80,
        1 => Just(0u32),
        1 => Just(u32::MAX),
        1 => Just(u32::MAX / 2 + 1),
        1 => Just(1u32 << 16),
        2 => any::<u32>(),
    ];
    run_sizes(dim, |w, h| u64::from(w) * u64::from(h) < 1 << 58);
}

/// Both sides huge: the product of pixels, bytes per prototype and k
/// overflows u64 arithmetic. Found by `frame_sizes`: `Stream::new` once
/// computed 4·k·npix before the pixel-count check (an overflow panic in
/// builds with overflow checks); it now checks the pixel count first.
#[test]
fn frame_sizes_whose_byte_counts_overflow() {
    let dim = prop_oneof![Just(u32::MAX), (1u32 << 28)..=u32::MAX];
    run_sizes(dim, |w, h| u64::from(w) * u64::from(h) >= 1 << 58);
}
