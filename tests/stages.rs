//! Each GPU stage against its CPU reference on fresh random inputs, at
//! sizes that are and are not multiples of the workgroup size. Outputs are
//! poisoned (0xFF bytes: NaN floats, impossible aux values) before each
//! dispatch, so an unwritten pixel fails.
//!
//! Tolerances: edge bits, aux bytes and prototypes are integer results and
//! must match exactly; weights are bit-exact (`precise` in the shader);
//! p(b|v) and annealed states within 2e-5 absolute (exp and division may
//! differ by a few ulp between the driver and Rust's libm).

// Pixel loops index several parallel arrays; ranges read clearer.
#![allow(clippy::needless_range_loop)]

mod common;

use common::{f32s, seed, to_bytes_f32, to_bytes_u32, Rng};
use riskseg::reference::{self, bnn, edges, learn, Model, OCCUPIED};
use riskseg::testing::{self, slots_in_use, words, Buf, GpuPaths};
use riskseg::{Criterion, EngineConfig, Learning, Params, Stage};

// (12, 5): width a multiple of 4 (the quad and WIDE paths) with a partial last
// word of edge bits. (1040, 1000): enough workgroups in every stage's
// dispatch that `vk::command::dispatch_size` interleaves chunks over the
// threads, with a partial last row of chunks (4063 of classify's
// workgroups in 2 × 508 rows of 4 on two threads).
const SIZES: [(u32, u32); 8] = [
    (1, 1),
    (4, 9),
    (17, 5),
    (12, 5),
    (64, 3),
    (33, 31),
    (320, 240),
    (1040, 1000),
];
const POISON: u32 = 0xFFFF_FFFF;
const TOL: f32 = 2e-5;

/// Random rectangles of random color plus small noise: flat regions and
/// edges of every contrast.
fn blocky_frame(rng: &mut Rng, w: u32, h: u32) -> Vec<u32> {
    let (w, h) = (w as usize, h as usize);
    let mut base = vec![[0i32; 3]; w * h];
    for _ in 0..8 {
        let (x0, y0) = (rng.below(w as u32) as usize, rng.below(h as u32) as usize);
        let (x1, y1) = (
            x0 + 1 + rng.below(w as u32) as usize,
            y0 + 1 + rng.below(h as u32) as usize,
        );
        let c = [
            rng.below(256) as i32,
            rng.below(256) as i32,
            rng.below(256) as i32,
        ];
        for y in y0..y1.min(h) {
            for x in x0..x1.min(w) {
                base[y * w + x] = c;
            }
        }
    }
    base.iter()
        .map(|c| {
            let ch = |v: i32, r: &mut Rng| (v + r.below(9) as i32 - 4).clamp(0, 255) as u32;
            ch(c[0], rng) | ch(c[1], rng) << 8 | ch(c[2], rng) << 16 | OCCUPIED
        })
        .collect()
}

/// A random model: random occupancy, prototypes near the frame's colors
/// for some slots (so nets are active sometimes), random weights.
fn random_model(rng: &mut Rng, frame: &[u32], k: usize) -> Model {
    let npix = frame.len();
    let mut m = Model::empty(npix, k);
    for (p, &v) in frame.iter().enumerate() {
        // Slots from `used` on stay empty (a young model: the quad shaders
        // stop their loops at the slots in use), and some below are holes.
        let used = if rng.below(2) == 0 {
            rng.below(k as u32 + 1) as usize
        } else {
            k
        };
        for i in 0..k {
            let j = i * npix + p;
            if i >= used || rng.below(4) == 0 {
                continue; // empty slot
            }
            let c = reference::unpack(v);
            let near = rng.below(2) == 0;
            let ch = |v: i32, r: &mut Rng| {
                if near {
                    (v + r.below(7) as i32 - 3).clamp(0, 255) as u32
                } else {
                    r.below(256)
                }
            };
            m.protos[j] = ch(c[0], rng) | ch(c[1], rng) << 8 | ch(c[2], rng) << 16 | OCCUPIED;
            m.weights[j] = match rng.below(5) {
                0 => 1.0,
                1 => 0.5,
                _ => rng.unit(),
            };
        }
    }
    m
}

fn random_params(rng: &mut Rng) -> Params {
    Params {
        k: 1 + rng.below(16),
        sigma: 4.0 + 20.0 * rng.unit(),
        theta_act: 0.5 + 0.5 * rng.unit(),
        theta_edge: 0.02 + 0.3 * rng.unit(),
        novelty: 0.01 + 0.3 * rng.unit(),
        w_stat: 0.1 + rng.unit(),
        w_spat: rng.unit(),
        k_max: rng.below(25),
        t0: 0.2 + 0.8 * rng.unit(),
        beta: rng.unit(),
        theta_replace: rng.unit(),
        w_init: rng.unit(),
        bootstrap_weight: rng.unit(),
        // The calibration map on half the time.
        calibration_a: if rng.below(2) == 0 {
            1.0
        } else {
            0.5 + 4.0 * rng.unit()
        },
        calibration_b: if rng.below(2) == 0 {
            0.0
        } else {
            2.0 * rng.unit() - 1.0
        },
        criterion: if rng.below(2) == 0 {
            Criterion::LeastBackground
        } else {
            Criterion::PaperEq3
        },
        learning: if rng.below(2) == 0 {
            Learning::Conditional
        } else {
            Learning::Traditional
        },
        ..Params::default()
    }
}

fn assert_close(what: &str, got: &[f32], want: &[f32], tol: f32) {
    assert_eq!(got.len(), want.len(), "{what}: length");
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        assert!(
            (g - w).abs() <= tol,
            "{what}[{i}]: GPU {g} vs reference {w} (tolerance {tol})"
        );
    }
}

#[test]
fn edges_match_reference() {
    let mut rng = Rng::new(seed("edges_match_reference"));
    let engine = common::engine();
    for (w, h) in SIZES {
        let params = random_params(&mut rng);
        let mut s = engine.create_stream(w, h, &params).unwrap();
        let frame = blocky_frame(&mut rng, w, h);
        s.write_buffer(Buf::Frame, &to_bytes_u32(&frame)).unwrap();
        s.fill_buffer(Buf::Bits, POISON).unwrap();
        s.run_stages(&[Stage::Edges]).unwrap();
        let got = words(&s.read_buffer(Buf::Bits).unwrap());
        let want = edges::edge_bits(&frame, w as usize, h as usize, params.edge_threshold());
        let n = (w * h) as usize;
        for p in 0..n {
            assert_eq!(
                edges::is_edge(&got, p),
                edges::is_edge(&want, p),
                "{w}x{h} pixel {p}: edge flag differs (theta_edge {})",
                params.theta_edge
            );
        }
        // Bits past the last pixel stay clear.
        if n % 32 != 0 {
            assert_eq!(
                got[n / 32] >> (n % 32),
                0,
                "{w}x{h}: stray bits past the end"
            );
        }
    }
    common::assert_no_validation_errors(&engine);
}

#[test]
fn classify_matches_reference() {
    let mut rng = Rng::new(seed("classify_matches_reference"));
    {
        let engine = common::engine();
        for (w, h) in SIZES {
            let params = random_params(&mut rng);
            let mut s = engine.create_stream(w, h, &params).unwrap();
            let frame = blocky_frame(&mut rng, w, h);
            let model = random_model(&mut rng, &frame, params.k as usize);
            s.write_buffer(Buf::Frame, &to_bytes_u32(&frame)).unwrap();
            s.set_model(&model).unwrap();
            s.fill_buffer(Buf::Stat, POISON).unwrap();
            s.fill_buffer(Buf::Aux, POISON).unwrap();
            s.run_stages(&[Stage::Classify]).unwrap();
            let n = (w * h) as usize;
            let stat = f32s(&s.read_buffer(Buf::Stat).unwrap())[..n].to_vec();
            let aux = s.read_buffer(Buf::Aux).unwrap()[..n].to_vec();
            let (want_stat, want_aux) = bnn::classify(&frame, &model, &params);
            assert_close(&format!("{w}x{h} p(b|v)"), &stat, &want_stat, TOL);
            assert_eq!(aux, want_aux, "{w}x{h}: aux bytes differ");
            // The random inputs exercise both active and inactive nets.
            if n > 10_000 {
                let active = want_aux
                    .iter()
                    .filter(|a| **a & reference::AUX_ACTIVE != 0)
                    .count();
                assert!(active > 0 && active < n, "{w}x{h}: {active} of {n} active");
            }
            // The model is read, never written.
            assert_eq!(
                s.model().unwrap(),
                model,
                "{w}x{h}: classification changed the model"
            );
        }
        common::assert_no_validation_errors(&engine);
    }
}

/// The annealing kernel's rows path (forced on a CPU device) or the
/// device's own, with or without subgroup shuffles.
fn check_anneal(rows: bool, disable_subgroups: bool, name: &str) {
    let mut rng = Rng::new(seed(name));
    let mut config = EngineConfig::validated();
    config.disable_subgroups = disable_subgroups;
    let paths = GpuPaths {
        rows_anneal: rows,
        ..GpuPaths::default()
    };
    let engine = common::engine_paths(config, paths);
    let cpu = engine.device_info().device_type == "CPU";
    // A CPU device runs the tiles path unless the rows path is forced; a
    // GPU always runs the rows path.
    let rows = testing::paths(&engine).0.rows_anneal;
    assert_eq!(rows, paths.rows_anneal || !cpu);
    assert_eq!(
        engine.uses_subgroups(),
        rows && !disable_subgroups
            && engine
                .device_info()
                .subgroup_ops
                .contains(&"shuffle_relative")
    );
    // Also a size one pixel past the rows path's 56-column, 16-row block,
    // and for the tiles path's stores (16-column tiles) a width of 4 mod 8
    // over three tiles and one of 0 mod 8 whose last tile is half outside.
    for (w, h) in SIZES.into_iter().chain([(57, 17), (44, 9), (72, 9)]) {
        for k_max in [1, 2, 7, 20] {
            let params = Params {
                k_max,
                ..random_params(&mut rng)
            };
            let mut s = engine.create_stream(w, h, &params).unwrap();
            let n = (w * h) as usize;
            let stat: Vec<f32> = (0..n).map(|_| rng.unit()).collect();
            let bits: Vec<u32> = (0..n.div_ceil(32))
                .map(|_| (rng.next_u64() & rng.next_u64()) as u32)
                .collect();
            s.write_buffer(Buf::Stat, &to_bytes_f32(&stat)).unwrap();
            s.write_buffer(Buf::Bits, &to_bytes_u32(&bits)).unwrap();
            // Known pixels (the robot mask) on a few of the runs.
            let known: Vec<u32> = (0..n.div_ceil(32))
                .map(|_| {
                    if k_max == 7 {
                        (rng.next_u64() & rng.next_u64() & rng.next_u64()) as u32
                    } else {
                        0
                    }
                })
                .collect();
            s.write_buffer(Buf::Mask, &to_bytes_u32(&known)).unwrap();
            s.fill_buffer(Buf::StateA, POISON).unwrap();
            s.fill_buffer(Buf::StateB, POISON).unwrap();
            s.run_stages(&[Stage::Anneal]).unwrap();
            let got = f32s(&s.read_buffer(s.final_state()).unwrap())[..n].to_vec();
            let want =
                reference::anneal::anneal(&stat, &bits, &known, w as usize, h as usize, &params);
            assert_close(&format!("{w}x{h} k_max {k_max} state"), &got, &want, TOL);
        }
    }
    common::assert_no_validation_errors(&engine);
}

#[test]
fn anneal_matches_reference_device_kernel() {
    check_anneal(false, false, "anneal_matches_reference_device_kernel");
}

#[test]
fn anneal_matches_reference_rows_subgroup_kernel() {
    check_anneal(true, false, "anneal_matches_reference_subgroup_path");
}

#[test]
fn anneal_matches_reference_rows_portable_kernel() {
    check_anneal(true, true, "anneal_matches_reference_portable_path");
}

#[test]
fn learn_matches_reference() {
    let mut rng = Rng::new(seed("learn_matches_reference"));
    // The device's learning, and learning as on a GPU (replace after learn).
    for engine in [common::engine(), common::gpu_learning_engine()] {
        for (w, h) in SIZES {
            for frame_index in [0u64, 50] {
                let params = Params {
                    bootstrap_frames: 20,
                    ..random_params(&mut rng)
                };
                let mut s = engine.create_stream(w, h, &params).unwrap();
                s.set_frame_index(frame_index);
                let n = (w * h) as usize;
                let frame = blocky_frame(&mut rng, w, h);
                let mut model = random_model(&mut rng, &frame, params.k as usize);
                let (_, mut aux) = bnn::classify(&frame, &model, &params);
                // Scramble some aux bytes: inactive nets with a winner, no winner.
                for a in aux.iter_mut() {
                    match rng.below(4) {
                        0 => *a &= !reference::AUX_ACTIVE,
                        1 => *a = 0,
                        _ => {}
                    }
                }
                let pb: Vec<f32> = (0..n).map(|_| rng.unit()).collect();
                s.write_buffer(Buf::Frame, &to_bytes_u32(&frame)).unwrap();
                s.set_model(&model).unwrap();
                s.write_buffer(Buf::Aux, &aux).unwrap();
                s.write_buffer(s.final_state(), &to_bytes_f32(&pb)).unwrap();
                let known: Vec<u32> = (0..n.div_ceil(32))
                    .map(|_| (rng.next_u64() & rng.next_u64()) as u32)
                    .collect();
                s.write_buffer(Buf::Mask, &to_bytes_u32(&known)).unwrap();
                s.fill_buffer(s.output_buffer(), POISON).unwrap();
                s.run_stages(&[Stage::Learn]).unwrap();
                let got = s.model().unwrap();
                let out = f32s(&s.read_buffer(s.output_buffer()).unwrap())[..n].to_vec();
                let mode = learn::FrameLearning::for_frame(&params, frame_index);
                let before = model.clone();
                let want_out = learn::learn(&frame, &pb, &aux, &known, &mut model, &params, mode);
                if params.calibrates() {
                    // log and exp of the calibration map: within TOL.
                    assert_close(&format!("{w}x{h}: calibrated output"), &out, &want_out, TOL);
                } else {
                    assert_eq!(
                        out, want_out,
                        "{w}x{h}: output p(obstacle) = 1 - p(b), KNOWN where masked"
                    );
                }
                // Known pixels keep their model exactly.
                for p in (0..n).filter(|&p| edges::is_edge(&known, p)) {
                    for i in 0..params.k as usize {
                        let j = i * n + p;
                        assert_eq!(got.protos[j], before.protos[j]);
                        assert_eq!(got.weights[j].to_bits(), before.weights[j].to_bits());
                    }
                }
                assert_eq!(
                    got.protos, model.protos,
                    "{w}x{h} frame {frame_index}: prototypes differ"
                );
                for (i, (g, r)) in got.weights.iter().zip(&model.weights).enumerate() {
                    assert_eq!(
                        g.to_bits(),
                        r.to_bits(),
                        "{w}x{h} frame {frame_index}: weight {i}: GPU {g} vs reference {r}"
                    );
                }
                if n % 4 == 0 {
                    // The quad path keeps the slots in use.
                    let slots = s.read_buffer(Buf::Slots).unwrap();
                    assert_eq!(
                        slots[..n],
                        slots_in_use(&model)[..n],
                        "{w}x{h} frame {frame_index}: slots in use"
                    );
                }
            }
        }
        common::assert_no_validation_errors(&engine);
    }
}

/// The tests whose shaders or dispatch shapes depend on the subgroup
/// size (the tiles kernel's workgroup, the rows kernel's shuffles,
/// learn's walk and its grid under llvmpipe's loop limit), rerun in child
/// processes of this test binary where llvmpipe is 4 and 16 lanes wide
/// instead of 8 ([`common::rerun_at_llvmpipe_widths`]). Otherwise CI would
/// see one subgroup size.
#[test]
fn subgroup_size_dependent_stages_at_4_and_16_lanes() {
    common::rerun_at_llvmpipe_widths(&[
        "anneal_matches_reference_device_kernel",
        "anneal_matches_reference_rows_subgroup_kernel",
        "learn_matches_reference",
        "learn_replaces_every_quad_of_a_full_model",
    ]);
}

#[test]
fn validation_canary_records_errors() {
    let engine = common::engine();
    engine.submit_test_error(c"canary: this error is expected");
    let errors = engine.take_validation_errors();
    assert_eq!(errors.len(), 1, "{errors:?}");
    assert!(errors[0].contains("canary"));
    assert!(
        engine.take_validation_errors().is_empty(),
        "drain empties the record"
    );
}

/// Learning where every quad is listed for replacement and every pixel
/// uses all k = 16 slots, at 1920×1080: the walk of the replacement lists
/// is the longest loop any shader runs (on a CPU device, over 4,000 list
/// entries per SIMD group with a 17-pass slot loop each), and llvmpipe
/// ends a shader's loops after 65,535 passes in all (its loop limiter), so
/// the grid must keep every SIMD group's share under that. The output is
/// checked too.
#[test]
fn learn_replaces_every_quad_of_a_full_model() {
    check_full_replacement(false, false);
}

/// The same through the GPU's learning (replace's fixed grid walking one
/// list), which a CPU device runs only when the test forces it.
#[test]
fn learn_replaces_every_quad_of_a_full_model_gpu_learning() {
    check_full_replacement(true, false);
}

/// Both again with the model split over six buffers (3 slots each, the
/// last 1; `testing::cap_model_chunks`) at 64 x 48: replacement stores
/// into every buffer.
#[test]
fn learn_replaces_every_quad_of_a_split_model() {
    check_full_replacement(false, true);
    check_full_replacement(true, true);
}

fn check_full_replacement(gpu_learning: bool, split: bool) {
    let (engine, name) = if gpu_learning {
        (
            common::gpu_learning_engine(),
            "full_replacement_gpu_learning",
        )
    } else {
        (
            common::engine(),
            "learn_replaces_every_quad_of_a_full_model",
        )
    };
    let mut rng = Rng::new(seed(name));
    let (w, h) = if split { (64u32, 48) } else { (1920u32, 1080) };
    let n = (w * h) as usize;
    let params = Params {
        k: 16,
        learning: Learning::Traditional,
        ..Params::default()
    };
    let k = params.k as usize;
    if split {
        testing::cap_model_chunks(&engine, Some(3 * 4 * u64::from(w * h)));
    }
    let mut s = engine.create_stream(w, h, &params).unwrap();
    let buffers = testing::model_chunks(&s).buffers;
    assert_eq!(buffers, if split { 6 } else { 1 });
    s.set_frame_index(1_000);
    let frame = blocky_frame(&mut rng, w, h);
    let mut model = Model::empty(n, k);
    for (j, (pr, wt)) in model.protos.iter_mut().zip(&mut model.weights).enumerate() {
        *pr = (j as u32).wrapping_mul(2_654_435_761) & 0x00FF_FFFF | OCCUPIED;
        *wt = rng.unit();
    }
    // A winner but no active net anywhere: every pixel replaces a prototype.
    let aux: Vec<u8> = (0..n).map(|p| reference::AUX_HAS | (p % k) as u8).collect();
    let pb: Vec<f32> = (0..n).map(|_| rng.unit()).collect();
    let known = vec![0u32; n.div_ceil(32)];
    s.write_buffer(Buf::Frame, &to_bytes_u32(&frame)).unwrap();
    s.set_model(&model).unwrap();
    s.write_buffer(Buf::Aux, &aux).unwrap();
    s.write_buffer(s.final_state(), &to_bytes_f32(&pb)).unwrap();
    s.write_buffer(Buf::Mask, &to_bytes_u32(&known)).unwrap();
    s.fill_buffer(s.output_buffer(), POISON).unwrap();
    s.run_stages(&[Stage::Learn]).unwrap();
    // One count per list: per learn workgroup on a CPU device, one on a
    // GPU and with gpu_learning.
    let counts = s.read_buffer(Buf::ReplaceCount).unwrap();
    let lists = counts.len() / 4;
    let cpu = engine.device_info().device_type == "CPU";
    assert_eq!(lists == 1, !cpu || gpu_learning, "{lists} lists");
    let count: u32 = counts
        .chunks_exact(4)
        .map(|c| u32::from_le_bytes(c.try_into().unwrap()))
        .sum();
    assert_eq!(count as usize, n / 4, "every quad listed");
    let got = s.model().unwrap();
    let out = f32s(&s.read_buffer(s.output_buffer()).unwrap())[..n].to_vec();
    let mode = learn::FrameLearning::for_frame(&params, 1_000);
    let want_out = learn::learn(&frame, &pb, &aux, &known, &mut model, &params, mode);
    // Every output pixel, which learn writes in runs on a CPU device.
    assert_close(&format!("{w}x{h}: calibrated output"), &out, &want_out, TOL);
    let wrong = (0..n * k)
        .filter(|&j| got.protos[j] != model.protos[j])
        .count();
    assert_eq!(wrong, 0, "prototypes differ in {wrong} of {} slots", n * k);
    assert!(
        got.weights
            .iter()
            .zip(&model.weights)
            .all(|(g, r)| g.to_bits() == r.to_bits()),
        "weights differ"
    );
    common::assert_no_validation_errors(&engine);
}
