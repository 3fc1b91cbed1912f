//! Spatial-coherence properties: the modified Sobel separates a step edge,
//! annealing never raises the energy, keeps an edge between two flat
//! regions sharp and smooths noise inside a region.

// Pixel loops index several parallel arrays; ranges read clearer.
#![allow(clippy::needless_range_loop)]

mod common;

use common::{f32s, seed, to_bytes_f32, to_bytes_u32, Rng};
use riskseg::reference::{anneal, edges, pack_rgb};
use riskseg::testing::{words, Buf};
use riskseg::{Params, Stage};

/// A vertical step of `delta` gray levels between columns x0 − 1 and x0.
fn step_frame(w: usize, h: usize, x0: usize, delta: u8) -> Vec<u32> {
    let rgb: Vec<u8> = (0..w * h)
        .flat_map(|p| {
            let v = if p % w < x0 { 100 } else { 100 + delta };
            [v, v, v]
        })
        .collect();
    pack_rgb(&rgb)
}

#[test]
fn modified_sobel_separates_a_step_edge() {
    let (w, h, x0) = (16usize, 9usize, 8usize);
    // The paper's θ_edge = 0.1: an edge is a step of 25.5 levels or more.
    let params = Params {
        theta_edge: 0.1,
        ..Params::default()
    };
    for (delta, is_edge) in [(40u8, true), (26, true), (25, false), (10, false)] {
        let frame = step_frame(w, h, x0, delta);
        let g = edges::gradient(&frame, w, h);
        // G of a gray step of Δ levels is Δ/255 on both sides, 0 elsewhere.
        for y in 0..h {
            for x in 0..w {
                let want = if x + 1 == x0 || x == x0 {
                    f32::from(delta) / 255.0
                } else {
                    0.0
                };
                assert!(
                    (g[y * w + x] - want).abs() < 1e-6,
                    "Δ {delta} ({x},{y}): G {}",
                    g[y * w + x]
                );
            }
        }
        let bits = edges::edge_bits(&frame, w, h, params.edge_threshold());
        for y in 0..h {
            let p = y * w + x0;
            assert_eq!(
                !edges::coupled(&bits, p - 1, p),
                is_edge,
                "Δ {delta}: cut across the step"
            );
            assert!(
                edges::coupled(&bits, p - 2, p - 1),
                "left region stays coupled"
            );
            assert!(
                edges::coupled(&bits, p, p + 1),
                "right region stays coupled"
            );
        }
    }
    // A diagonal (staircase) step of the same contrast is cut as well, and
    // its G is of the same order: within [Δ/255, √2·Δ/255].
    let (w, h) = (24usize, 24usize);
    let rgb: Vec<u8> = (0..w * h)
        .flat_map(|p| {
            let v = if p % w + p / w < w { 100 } else { 130 };
            [v, v, v]
        })
        .collect();
    let frame = pack_rgb(&rgb);
    let g = edges::gradient(&frame, w, h);
    let bits = edges::edge_bits(&frame, w, h, params.edge_threshold());
    let axis = 30.0 / 255.0;
    for y in 2..h - 2 {
        let x = w - 1 - y; // last dark pixel of the row
        let (a, b) = (y * w + x, y * w + x + 1);
        assert!(
            !edges::coupled(&bits, a, b),
            "row {y}: diagonal step not cut"
        );
        assert!(
            g[a] >= axis * 0.99 && g[a] <= axis * 1.42,
            "row {y}: diagonal G {}",
            g[a]
        );
    }
}

#[test]
fn annealing_never_increases_energy() {
    let mut rng = Rng::new(seed("annealing_never_increases_energy"));
    for trial in 0..20 {
        let (w, h) = (1 + rng.below(40) as usize, 1 + rng.below(40) as usize);
        let n = w * h;
        let params = Params {
            // The paper's weights, and heavier spatial weights too.
            w_stat: [0.8, 0.1, 1.0][trial % 3],
            w_spat: [0.4, 2.0, 0.8][trial % 3],
            t0: 1.0,
            ..Params::default()
        };
        let stat: Vec<f32> = (0..n).map(|_| rng.unit()).collect();
        let bits: Vec<u32> = (0..n.div_ceil(32))
            .map(|_| rng.next_u64() as u32 & rng.next_u64() as u32)
            .collect();
        let mut s = stat.clone();
        let mut e = anneal::energy(&s, &stat, &bits, w, h, &params);
        for t in 0..params.k_max {
            s = anneal::step(
                &stat,
                &s,
                &bits,
                &anneal::no_mask(n),
                w,
                h,
                &params,
                params.temperature(t),
            );
            let e2 = anneal::energy(&s, &stat, &bits, w, h, &params);
            assert!(
                e2 <= e * (1.0 + 1e-6) + 1e-9,
                "trial {trial} step {t}: E rose {e} -> {e2}"
            );
            assert!(s.iter().all(|v| (0.0..=1.0).contains(v)));
            e = e2;
        }
    }
}

#[test]
fn annealing_keeps_edges_sharp_and_smooths_noise() {
    let mut rng = Rng::new(seed("annealing_keeps_edges_sharp_and_smooths_noise"));
    let (w, h, x0) = (40usize, 30usize, 20usize);
    let frame = step_frame(w, h, x0, 120);
    let params = Params::default();
    let bits = edges::edge_bits(&frame, w, h, params.edge_threshold());
    // Background-like on the left, obstacle-like on the right, with noise.
    let stat: Vec<f32> = (0..w * h)
        .map(|p| {
            let base = if p % w < x0 { 0.8 } else { 0.2 };
            (base + 0.3 * (rng.unit() - 0.5)).clamp(0.0, 1.0)
        })
        .collect();
    let engine = common::engine();
    let mut s = engine.create_stream(w as u32, h as u32, &params).unwrap();
    s.write_buffer(Buf::Frame, &to_bytes_u32(&frame)).unwrap();
    s.write_buffer(Buf::Stat, &to_bytes_f32(&stat)).unwrap();
    s.run_stages(&[Stage::Edges]).unwrap();
    assert_eq!(words(&s.read_buffer(Buf::Bits).unwrap()), bits);
    s.run_stages(&[Stage::Anneal]).unwrap();
    let out = f32s(&s.read_buffer(s.final_state()).unwrap());
    common::assert_no_validation_errors(&engine);

    let var = |v: &[f32]| {
        let m = v.iter().sum::<f32>() / v.len() as f32;
        v.iter().map(|x| (x - m) * (x - m)).sum::<f32>() / v.len() as f32
    };
    let region = |v: &[f32], left: bool| -> Vec<f32> {
        (0..w * h)
            .filter(|p| (p % w < x0) == left)
            .map(|p| v[p])
            .collect()
    };
    for left in [true, false] {
        let (before, after) = (region(&stat, left), region(&out, left));
        let m0 = before.iter().sum::<f32>() / before.len() as f32;
        let m1 = after.iter().sum::<f32>() / after.len() as f32;
        assert!((m0 - m1).abs() < 0.01, "region mean moved {m0} -> {m1}");
        assert!(
            var(&after) < var(&before) / 4.0,
            "noise not smoothed: {} -> {}",
            var(&before),
            var(&after)
        );
    }
    // The two columns at the edge keep their own region's level.
    for y in 0..h {
        let (l, r) = (out[y * w + x0 - 1], out[y * w + x0]);
        assert!(l > 0.65 && r < 0.35, "row {y}: edge blurred ({l}, {r})");
    }
}
