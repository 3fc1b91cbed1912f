//! `riskseg_params` and its conversions from and to the Rust `Params`.

use std::ffi::c_int;

use super::{
    bad_enum, riskseg_criterion, riskseg_learning, riskseg_new_weight, RawCriterion, RawLearning,
    RawNewWeight, RISKSEG_PARAMS_VERSION,
};
use crate::capi::status::Fail;
use crate::{Criterion, Learning, NewWeight, Params};

/// Detector parameters: the fields of the Rust `riskseg::Params` (their
/// meaning and defaults in docs/algorithm.md). Fill with
/// `riskseg_params_default`, then change fields; `riskseg_stream_create`
/// checks every range. `struct_size` and `version` let the struct grow.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct riskseg_params {
    /// `sizeof(riskseg_params)`.
    pub struct_size: u32,
    /// `RISKSEG_PARAMS_VERSION`.
    pub version: u32,
    /// Prototypes per pixel, 1..=16.
    pub k: u32,
    /// Learning rate in [0, 1].
    pub beta: f32,
    /// Activation threshold in (0, 1].
    pub theta_act: f32,
    /// Weight of a new prototype in [0, 1].
    pub w_init: f32,
    /// Annealing steps, 0..=1000 (0: no spatial coherence).
    pub k_max: u32,
    /// Weight of the statistical term in (0, 1e6].
    pub w_stat: f32,
    /// Weight of the spatial term in [0, 1e6].
    pub w_spat: f32,
    /// Edge threshold in [0, 1].
    pub theta_edge: f32,
    /// Start temperature in (0, 1].
    pub t0: f32,
    /// Parzen window width in color levels in (0, 255].
    pub sigma: f32,
    /// Novelty mass of a never-seen color in (0, 1e6].
    pub novelty: f32,
    /// Replacement threshold on p(background) in [0, 1].
    pub theta_replace: f32,
    /// Frames learned traditionally at the start of a stream,
    /// 0..=4294967295 (any).
    pub bootstrap_frames: u32,
    /// Weight of prototypes created during bootstrap in [0, 1].
    pub bootstrap_weight: f32,
    /// Eviction rule.
    pub criterion: RawCriterion,
    /// Learning rule.
    pub learning: RawLearning,
    /// Weight of prototypes created after the bootstrap.
    pub new_weight: RawNewWeight,
    /// Output calibration slope a in (0, 100] (1 with b = 0: off).
    pub calibration_a: f32,
    /// Output calibration offset b in [-20, 20].
    pub calibration_b: f32,
}

impl riskseg_params {
    /// The C struct holding `p`.
    pub fn from_params(p: &Params) -> riskseg_params {
        riskseg_params {
            struct_size: size_of::<riskseg_params>() as u32,
            version: RISKSEG_PARAMS_VERSION,
            k: p.k,
            beta: p.beta,
            theta_act: p.theta_act,
            w_init: p.w_init,
            k_max: p.k_max,
            w_stat: p.w_stat,
            w_spat: p.w_spat,
            theta_edge: p.theta_edge,
            t0: p.t0,
            sigma: p.sigma,
            novelty: p.novelty,
            theta_replace: p.theta_replace,
            bootstrap_frames: p.bootstrap_frames,
            bootstrap_weight: p.bootstrap_weight,
            criterion: match p.criterion {
                Criterion::LeastBackground => riskseg_criterion::LeastBackground as c_int,
                Criterion::PaperEq3 => riskseg_criterion::PaperEq3 as c_int,
            },
            learning: match p.learning {
                Learning::Conditional => riskseg_learning::Conditional as c_int,
                Learning::Traditional => riskseg_learning::Traditional as c_int,
            },
            new_weight: match p.new_weight {
                NewWeight::Init => riskseg_new_weight::Init as c_int,
                NewWeight::Posterior => riskseg_new_weight::Posterior as c_int,
            },
            calibration_a: p.calibration_a,
            calibration_b: p.calibration_b,
        }
    }

    /// The Rust parameters, with the enum fields checked (ranges are
    /// checked by `Params::validate` at stream creation). Fields the
    /// library has and this struct lacks keep their defaults.
    #[allow(clippy::field_reassign_with_default)]
    pub fn to_params(&self) -> Result<Params, Fail> {
        let mut p = Params::default();
        p.criterion = match self.criterion {
            0 => Criterion::LeastBackground,
            1 => Criterion::PaperEq3,
            v => return Err(bad_enum("riskseg_params.criterion", v)),
        };
        p.learning = match self.learning {
            0 => Learning::Conditional,
            1 => Learning::Traditional,
            v => return Err(bad_enum("riskseg_params.learning", v)),
        };
        p.new_weight = match self.new_weight {
            0 => NewWeight::Init,
            1 => NewWeight::Posterior,
            v => return Err(bad_enum("riskseg_params.new_weight", v)),
        };
        p.k = self.k;
        p.beta = self.beta;
        p.theta_act = self.theta_act;
        p.w_init = self.w_init;
        p.k_max = self.k_max;
        p.w_stat = self.w_stat;
        p.w_spat = self.w_spat;
        p.theta_edge = self.theta_edge;
        p.t0 = self.t0;
        p.sigma = self.sigma;
        p.novelty = self.novelty;
        p.theta_replace = self.theta_replace;
        p.bootstrap_frames = self.bootstrap_frames;
        p.bootstrap_weight = self.bootstrap_weight;
        p.calibration_a = self.calibration_a;
        p.calibration_b = self.calibration_b;
        Ok(p)
    }
}
