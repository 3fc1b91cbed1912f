//! Stage 4: learning (shaders `glsl/learn.comp`, `glsl/replace.glsl` and
//! the deferred update in `glsl/classify.comp`).
//!
//! β̃ = β·p(b) (conditional, p(b) the final annealed probability) or β
//! (traditional and bootstrap). Every occupied slot:
//!   w_i ← clamp((1 − β̃/k)·w_i + δ(i, i_max)·β̃, 0, 1)      (eq. 9 / eq. 2)
//! where i_max is the classification winner. Then, if the net was inactive
//! and (traditional, or p(b) > θ_replace), one slot takes the frame color
//! with weight w_new (or max(w_new, p(b)) with `NewWeight::Posterior`): the first empty slot, else the slot the criterion
//! picks from the updated weights (smallest w_i, or smallest |w_i − 0.5| for
//! `Criterion::PaperEq3`; ties: lowest index).

use super::{unpack, Model, AUX_ACTIVE, AUX_HAS, AUX_INDEX, OCCUPIED};
pub use crate::layout::KNOWN;
pub use crate::params::FrameLearning;
use crate::params::{Criterion, Params};

/// Eviction key: the occupied slot with the smallest key is evicted.
pub fn evict_key(criterion: Criterion, w: f32) -> f32 {
    match criterion {
        Criterion::LeastBackground => w,
        Criterion::PaperEq3 => (w - 0.5).abs(),
    }
}

/// Learns one pixel in place.
pub fn learn_pixel(
    v: u32,
    pb: f32,
    aux: u8,
    model: &mut Model,
    p: usize,
    params: &Params,
    mode: FrameLearning,
) {
    let k = model.k;
    let bt = if mode.conditional {
        params.beta * pb
    } else {
        params.beta
    };
    // Multiply by 1/k (as the shader does) rather than divide by k.
    let decay = 1.0 - bt * (1.0 / k as f32);
    let winner = (aux & AUX_HAS != 0).then_some((aux & AUX_INDEX) as usize);
    let (mut empty, mut victim, mut victim_key) = (None, None, f32::INFINITY);
    for i in 0..k {
        let j = i * model.npix + p;
        if model.protos[j] & OCCUPIED == 0 {
            empty = empty.or(Some(i));
            continue;
        }
        let bonus = if winner == Some(i) { bt } else { 0.0 };
        let w = (decay * model.weights[j] + bonus).clamp(0.0, 1.0);
        model.weights[j] = w;
        let key = evict_key(params.criterion, w);
        if key < victim_key {
            victim_key = key;
            victim = Some(i);
        }
    }
    let active = aux & AUX_ACTIVE != 0;
    let allowed = !mode.conditional || pb > params.theta_replace;
    if !active && allowed {
        if let Some(i) = empty.or(victim) {
            let c = unpack(v);
            let j = i * model.npix + p;
            model.protos[j] = c[0] as u32 | (c[1] as u32) << 8 | (c[2] as u32) << 16 | OCCUPIED;
            model.weights[j] = if mode.posterior {
                mode.w_new.max(pb)
            } else {
                mode.w_new
            };
        }
    }
}

/// Clip of the calibration map's logit, off 0 and 1.
pub const CALIB_CLIP: f32 = 1e-4;

/// The output p(obstacle) from the final p(b): p = 1 − p(b), then, when
/// `params.calibrates()`, sigmoid(a·logit(clip(p)) + b) (docs/quality.md).
pub fn output(pb: f32, params: &Params) -> f32 {
    let p = 1.0 - pb;
    if !params.calibrates() {
        return p;
    }
    let q = p.clamp(CALIB_CLIP, 1.0 - CALIB_CLIP);
    let z = params.calibration_a * (q / (1.0 - q)).ln() + params.calibration_b;
    1.0 / (1.0 + (-z).exp())
}

/// Learns every pixel not marked in `known` (mask bits) and returns the
/// output map: [`output`] of p(b), or [`KNOWN`] for known pixels, whose
/// model is left untouched.
pub fn learn(
    frame: &[u32],
    pb: &[f32],
    aux: &[u8],
    known: &[u32],
    model: &mut Model,
    params: &Params,
    mode: FrameLearning,
) -> Vec<f32> {
    (0..model.npix)
        .map(|p| {
            if super::edges::is_edge(known, p) {
                KNOWN
            } else {
                learn_pixel(frame[p], pb[p], aux[p], model, p, params, mode);
                output(pb[p], params)
            }
        })
        .collect()
}
