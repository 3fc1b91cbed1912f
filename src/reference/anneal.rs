//! Stage 3: spatial coherence by deterministic annealing
//! (shader `glsl/anneal.comp`: its rows path and its tiles path).
//!
//! E(s) = w_stat·Σ_n (s(n) − stat(n))² + w_spat·Σ_{coupled {n,m}} (s(n) − s(m))²
//! over the 4-neighborhood, each unordered pair once. With the others fixed,
//! neuron n's local minimizer is
//!   s*(n) = (w_stat·stat(n) + w_spat·Σ_{m∈C(n)} s(m)) / (w_stat + w_spat·|C(n)|).
//! Step t moves every neuron at once toward it by the temperature:
//!   s ← clamp(s + T_t·(s* − s), 0, 1),  T_t = T0·(k_max − t)/k_max.
//! This is damped Jacobi on the quadratic E; for 0 < T ≤ 1 it never raises E
//! (docs/algorithm.md has the proof), and s* is a convex combination of
//! values in [0, 1], so the clamp only guards rounding.
//!
//! The shaders compute s* as a(n) + Σ_{m∈C(n)} b(n)·s(m) with
//! a = w_stat·stat/D and b = w_spat/D, D = w_stat + w_spat·|C(n)|, made once
//! per pixel and dispatch (no division per step); so does this twin. The
//! tiles kernel looks b and w_stat/D up by |C(n)| and forms a as
//! stat·(w_stat/D), one rounding away from this (within the tests' 2e-5).

use super::edges::{coupled, is_edge};
use crate::params::Params;

/// One annealing step from `src` at temperature `temp`. `known` holds the
/// caller's mask bits (same layout as edge bits): a known neighbor is not
/// coupled.
#[allow(clippy::too_many_arguments)]
pub fn step(
    stat: &[f32],
    src: &[f32],
    bits: &[u32],
    known: &[u32],
    w: usize,
    h: usize,
    params: &Params,
    temp: f32,
) -> Vec<f32> {
    (0..w * h)
        .map(|p| {
            let (x, y) = (p % w, p / w);
            let nbrs = [
                (x > 0).then(|| p - 1),
                (x + 1 < w).then(|| p + 1),
                (y > 0).then(|| p - w),
                (y + 1 < h).then(|| p + w),
            ];
            let c = nbrs.map(|m| m.filter(|&m| coupled(bits, p, m) && !is_edge(known, m)));
            let cnt = c.iter().flatten().count();
            let den = params.w_stat + params.w_spat * cnt as f32;
            let b = params.w_spat / den;
            // Fixed order (left, right, up, down): the shaders sum the same way.
            let star = c
                .into_iter()
                .flatten()
                .fold(params.w_stat * stat[p] / den, |acc, m| acc + b * src[m]);
            let s = src[p];
            (s + temp * (star - s)).clamp(0.0, 1.0)
        })
        .collect()
}

/// All k_max steps from s = stat; returns the final p(b).
pub fn anneal(
    stat: &[f32],
    bits: &[u32],
    known: &[u32],
    w: usize,
    h: usize,
    params: &Params,
) -> Vec<f32> {
    let mut s = stat.to_vec();
    for t in 0..params.k_max {
        s = step(stat, &s, bits, known, w, h, params, params.temperature(t));
    }
    s
}

/// No known pixels: an all-clear mask for `npix` pixels.
pub fn no_mask(npix: usize) -> Vec<u32> {
    vec![0; npix.div_ceil(32)]
}

/// The energy E(s), in f64.
pub fn energy(s: &[f32], stat: &[f32], bits: &[u32], w: usize, h: usize, params: &Params) -> f64 {
    let mut e_stat = 0.0f64;
    let mut e_spat = 0.0f64;
    for p in 0..w * h {
        let d = f64::from(s[p]) - f64::from(stat[p]);
        e_stat += d * d;
        let (x, y) = (p % w, p / w);
        for m in [(x + 1 < w).then(|| p + 1), (y + 1 < h).then(|| p + w)]
            .into_iter()
            .flatten()
        {
            if coupled(bits, p, m) {
                let d = f64::from(s[p]) - f64::from(s[m]);
                e_spat += d * d;
            }
        }
    }
    f64::from(params.w_stat) * e_stat + f64::from(params.w_spat) * e_spat
}
