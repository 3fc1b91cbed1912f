//! Detector parameters: the paper's defaults plus the choices the paper
//! leaves open (see docs/algorithm.md for each reading).

use crate::error::{invalid, Result};

/// The largest Sobel gradient sum S = Σ_c gx_c² + gy_c² with Scharr
/// weights: 3·(16·255)², so G = min(1, sqrt(S / G_NORM2)) is 1 for a
/// full-contrast step in all three channels (src/reference/edges.rs).
pub const G_NORM2: f64 = 3.0 * (16.0 * 255.0) * (16.0 * 255.0);

/// Largest number of prototypes per pixel the shaders support.
pub const MAX_K: u32 = 16;

/// How the weight update and prototype replacement are gated.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Learning {
    /// Paper eq. 9: learning rate β·p(b) with the final annealed p(b);
    /// replacement only where the pixel is confidently background.
    Conditional,
    /// Paper eq. 2: fixed learning rate β, unconditional replacement
    /// (the classic BNN; reproduces the paper's Fig. 4 comparison).
    Traditional,
}

/// Which prototype an inactive net evicts when all k slots are occupied.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Criterion {
    /// Evict the prototype least likely background (smallest w_i), as
    /// Culibrk's released code does.
    LeastBackground,
    /// Paper eq. 3 as printed: the criterion is smallest at w = 0.5, so the
    /// half-learned prototype (smallest |w_i − 0.5|) is evicted. Default.
    PaperEq3,
}

/// The weight of a prototype created after the bootstrap.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum NewWeight {
    /// w_init, as the paper gives it.
    Init,
    /// Under conditional learning, max(w_init, p(b)): replacement happens
    /// only where the pixel is confidently background, so the new prototype
    /// starts at that belief instead of diluting p(b) with w_init.
    Posterior,
}

/// All parameters of one stream. `Params::default()` gives the paper's
/// values for w_init, k, k_max, w_stat, T0, the eviction criterion and
/// θ_replace's role, and
/// values set by measurement on the shared CDnet-layout datasets for the
/// rest (docs/quality.md): β, θ_act, w_spat, θ_edge, θ_replace, σ, c,
/// `bootstrap_frames`, `new_weight` and the output calibration.
#[derive(Clone, Debug, PartialEq)]
pub struct Params {
    /// Prototypes per pixel, k (1..=16). Paper: 10.
    pub k: u32,
    /// Learning rate β in [0, 1]. Paper: 0.1; default 0.2.
    pub beta: f32,
    /// Activation threshold θ_act in (0, 1]: the net is active when its best
    /// activation reaches it. Paper: 0.9; default 0.05 (with σ = 6 the paper's
    /// 0.9 means within 2.8 levels, which camera noise always fails).
    pub theta_act: f32,
    /// Weight of a newly created prototype, w_init in [0, 1]. Paper: 0.1.
    pub w_init: f32,
    /// Annealing steps k_max (0..=1000; 0 disables spatial coherence). Paper: 20.
    pub k_max: u32,
    /// Weight of the statistical term, w_stat > 0. Paper: 0.8.
    pub w_stat: f32,
    /// Weight of the spatial term, w_spat ≥ 0. Paper: 0.4; default 25.6.
    pub w_spat: f32,
    /// Edge threshold θ_edge in [0, 1] on the normalized gradient G. Paper: 0.1; default 0.3.
    pub theta_edge: f32,
    /// Start temperature T0 in (0, 1]. Paper: 1.0.
    pub t0: f32,
    /// Parzen window width σ in color levels (0, 255]. Default 6.
    pub sigma: f32,
    /// Novelty mass c > 0 of a never-seen color in p(b) = Σ w·act / (Σ act + c).
    /// Default 0.001: p(b) = 0.5 at 3.7σ from a confident prototype.
    pub novelty: f32,
    /// Replacement needs p(b) > θ_replace under conditional learning ([0, 1]).
    /// Default 0.75.
    pub theta_replace: f32,
    /// Frames learned traditionally at the start of a stream. Default 25
    /// (docs/quality.md: 20 left a ghost on highway, 27 learned a passer-by
    /// on HallAndMonitor).
    pub bootstrap_frames: u32,
    /// Weight of prototypes created during bootstrap, in [0, 1].
    pub bootstrap_weight: f32,
    /// Eviction rule for a full net.
    pub criterion: Criterion,
    /// Conditional (default) or traditional learning.
    pub learning: Learning,
    /// Weight of prototypes created after the bootstrap.
    pub new_weight: NewWeight,
    /// Calibration of the output (not in the paper; docs/quality.md):
    /// p(obstacle) = sigmoid(a·logit(p) + b) of the annealed p = 1 − p(b),
    /// with p clipped to [1e-4, 1 − 1e-4]. Slope a in (0, 100]; a = 1 with
    /// b = 0 turns the map off (the raw p, unclipped). Fitted on the shared
    /// datasets: 3.4049.
    pub calibration_a: f32,
    /// Offset b of the calibration map, in [−20, 20]. Fitted: 0.0959.
    pub calibration_b: f32,
}

impl Default for Params {
    fn default() -> Self {
        Params {
            k: 10,
            beta: 0.2,
            theta_act: 0.05,
            w_init: 0.1,
            k_max: 20,
            w_stat: 0.8,
            w_spat: 25.6,
            theta_edge: 0.3,
            t0: 1.0,
            sigma: 6.0,
            novelty: 0.001,
            theta_replace: 0.75,
            bootstrap_frames: 25,
            bootstrap_weight: 1.0,
            criterion: Criterion::PaperEq3,
            learning: Learning::Conditional,
            new_weight: NewWeight::Posterior,
            calibration_a: 3.4049,
            calibration_b: 0.0959,
        }
    }
}

fn in_range(field: &'static str, v: f32, lo: f32, hi: f32, lo_open: bool) -> Result<()> {
    if !v.is_finite() {
        return Err(invalid(field, format!("{v} is not a finite number")));
    }
    let below = if lo_open { v <= lo } else { v < lo };
    if below || v > hi {
        let l = if lo_open { "(" } else { "[" };
        return Err(invalid(field, format!("{v} is outside {l}{lo}, {hi}]")));
    }
    Ok(())
}

impl Params {
    /// Checks every field; the error names the first field at fault.
    pub fn validate(&self) -> Result<()> {
        if self.k == 0 || self.k > MAX_K {
            return Err(invalid("k", format!("{} is outside 1..={MAX_K}", self.k)));
        }
        if self.k_max > 1000 {
            return Err(invalid(
                "k_max",
                format!("{} is outside 0..=1000", self.k_max),
            ));
        }
        in_range("beta", self.beta, 0.0, 1.0, false)?;
        in_range("theta_act", self.theta_act, 0.0, 1.0, true)?;
        in_range("w_init", self.w_init, 0.0, 1.0, false)?;
        in_range("w_stat", self.w_stat, 0.0, 1e6, true)?;
        in_range("w_spat", self.w_spat, 0.0, 1e6, false)?;
        in_range("theta_edge", self.theta_edge, 0.0, 1.0, false)?;
        in_range("t0", self.t0, 0.0, 1.0, true)?;
        in_range("sigma", self.sigma, 0.0, 255.0, true)?;
        in_range("novelty", self.novelty, 0.0, 1e6, true)?;
        in_range("theta_replace", self.theta_replace, 0.0, 1.0, false)?;
        in_range("bootstrap_weight", self.bootstrap_weight, 0.0, 1.0, false)?;
        in_range("calibration_a", self.calibration_a, 0.0, 100.0, true)?;
        in_range("calibration_b", self.calibration_b, -20.0, 20.0, false)?;
        Ok(())
    }

    /// Temperature of annealing step `t` (0-based): linear from T0 down to
    /// T0 / k_max, so every step moves and the last moves least.
    pub fn temperature(&self, t: u32) -> f32 {
        // Multiplying by a host-computed 1/k_max (not dividing) lets the
        // annealing shader compute the same f32 exactly.
        self.t0 * ((self.k_max - t) as f32 * self.inv_k_max())
    }

    /// 1 / k_max in f32 (0 when k_max is 0), as the annealing shader gets it.
    pub fn inv_k_max(&self) -> f32 {
        if self.k_max == 0 {
            0.0
        } else {
            1.0 / self.k_max as f32
        }
    }

    /// 1 / (2σ²), the Parzen exponent's scale.
    pub fn inv_two_sigma2(&self) -> f32 {
        (1.0 / (2.0 * f64::from(self.sigma).powi(2))) as f32
    }

    /// The net is active iff the best prototype's squared RGB distance d²
    /// (an integer) is at most this: exp(−d²/2σ²) ≥ θ_act ⇔ d² ≤ −2σ² ln θ_act.
    pub fn active_dist2(&self) -> u32 {
        let t = -2.0 * f64::from(self.sigma).powi(2) * f64::from(self.theta_act).ln();
        t.max(0.0).floor().min(f64::from(u32::MAX)) as u32
    }

    /// A pixel is an edge pixel (G ≥ θ_edge) iff its integer squared
    /// gradient sum S reaches this (see [`crate::reference::edges`]).
    pub fn edge_threshold(&self) -> u32 {
        let t = f64::from(self.theta_edge).powi(2) * G_NORM2;
        // Largest representable S is 6·4080²·... far below u32::MAX; θ=1 stays reachable.
        t.ceil().min(f64::from(u32::MAX)) as u32
    }
}

/// The names [`Params::set`] accepts, in declaration order.
pub const PARAM_NAMES: [&str; 19] = [
    "k",
    "beta",
    "theta_act",
    "w_init",
    "k_max",
    "w_stat",
    "w_spat",
    "theta_edge",
    "t0",
    "sigma",
    "novelty",
    "theta_replace",
    "bootstrap_frames",
    "bootstrap_weight",
    "criterion",
    "learning",
    "new_weight",
    "calibration_a",
    "calibration_b",
];

fn parse_f32(field: &'static str, v: &str) -> Result<f32> {
    v.trim()
        .parse::<f32>()
        .map_err(|_| invalid(field, format!("`{v}` is not a number")))
}

fn parse_u32(field: &'static str, v: &str) -> Result<u32> {
    let t = v.trim();
    t.parse::<u32>().map_err(|_| {
        let digits = !t.is_empty() && t.bytes().all(|b| b.is_ascii_digit());
        let reason = if digits {
            format!("`{v}` is too large: at most {}", u32::MAX)
        } else {
            format!("`{v}` is not a non-negative integer")
        };
        invalid(field, reason)
    })
}

impl Params {
    /// Sets one parameter by name from text (`--set name=value`, config
    /// files). The value is checked by [`Params::validate`] as a whole
    /// afterwards, not here. Unknown names give an error listing the valid
    /// ones.
    pub fn set(&mut self, name: &str, value: &str) -> Result<()> {
        match name {
            "k" => self.k = parse_u32("k", value)?,
            "beta" => self.beta = parse_f32("beta", value)?,
            "theta_act" => self.theta_act = parse_f32("theta_act", value)?,
            "w_init" => self.w_init = parse_f32("w_init", value)?,
            "k_max" => self.k_max = parse_u32("k_max", value)?,
            "w_stat" => self.w_stat = parse_f32("w_stat", value)?,
            "w_spat" => self.w_spat = parse_f32("w_spat", value)?,
            "theta_edge" => self.theta_edge = parse_f32("theta_edge", value)?,
            "t0" => self.t0 = parse_f32("t0", value)?,
            "sigma" => self.sigma = parse_f32("sigma", value)?,
            "novelty" => self.novelty = parse_f32("novelty", value)?,
            "theta_replace" => self.theta_replace = parse_f32("theta_replace", value)?,
            "bootstrap_frames" => self.bootstrap_frames = parse_u32("bootstrap_frames", value)?,
            "bootstrap_weight" => self.bootstrap_weight = parse_f32("bootstrap_weight", value)?,
            "calibration_a" => self.calibration_a = parse_f32("calibration_a", value)?,
            "calibration_b" => self.calibration_b = parse_f32("calibration_b", value)?,
            "criterion" => {
                self.criterion = match value.trim() {
                    "least_background" => Criterion::LeastBackground,
                    "paper_eq3" => Criterion::PaperEq3,
                    _ => {
                        return Err(invalid(
                            "criterion",
                            format!("`{value}` is not one of least_background, paper_eq3"),
                        ))
                    }
                }
            }
            "learning" => {
                self.learning = match value.trim() {
                    "conditional" => Learning::Conditional,
                    "traditional" => Learning::Traditional,
                    _ => {
                        return Err(invalid(
                            "learning",
                            format!("`{value}` is not one of conditional, traditional"),
                        ))
                    }
                }
            }
            "new_weight" => {
                self.new_weight = match value.trim() {
                    "w_init" => NewWeight::Init,
                    "posterior" => NewWeight::Posterior,
                    _ => {
                        return Err(invalid(
                            "new_weight",
                            format!("`{value}` is not one of w_init, posterior"),
                        ))
                    }
                }
            }
            _ => {
                return Err(crate::error::Error::UnknownParam {
                    name: name.to_string(),
                    valid: PARAM_NAMES.join(", "),
                })
            }
        }
        Ok(())
    }

    /// Every parameter as (name, value text), in [`PARAM_NAMES`] order; the
    /// text parses back with [`Params::set`].
    pub fn entries(&self) -> Vec<(&'static str, String)> {
        let criterion = match self.criterion {
            Criterion::LeastBackground => "least_background",
            Criterion::PaperEq3 => "paper_eq3",
        };
        let learning = match self.learning {
            Learning::Conditional => "conditional",
            Learning::Traditional => "traditional",
        };
        vec![
            ("k", self.k.to_string()),
            ("beta", self.beta.to_string()),
            ("theta_act", self.theta_act.to_string()),
            ("w_init", self.w_init.to_string()),
            ("k_max", self.k_max.to_string()),
            ("w_stat", self.w_stat.to_string()),
            ("w_spat", self.w_spat.to_string()),
            ("theta_edge", self.theta_edge.to_string()),
            ("t0", self.t0.to_string()),
            ("sigma", self.sigma.to_string()),
            ("novelty", self.novelty.to_string()),
            ("theta_replace", self.theta_replace.to_string()),
            ("bootstrap_frames", self.bootstrap_frames.to_string()),
            ("bootstrap_weight", self.bootstrap_weight.to_string()),
            ("criterion", criterion.to_string()),
            ("learning", learning.to_string()),
            (
                "new_weight",
                match self.new_weight {
                    NewWeight::Init => "w_init",
                    NewWeight::Posterior => "posterior",
                }
                .to_string(),
            ),
            ("calibration_a", self.calibration_a.to_string()),
            ("calibration_b", self.calibration_b.to_string()),
        ]
    }

    /// Whether the output calibration map is on (not a = 1 with b = 0).
    pub fn calibrates(&self) -> bool {
        !(self.calibration_a == 1.0 && self.calibration_b == 0.0)
    }
}

/// How one frame learns: decided on the host from the frame index.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrameLearning {
    /// β̃ = β·p(b) and gated replacement, else β and unconditional.
    pub conditional: bool,
    /// Weight of a prototype created this frame.
    pub w_new: f32,
    /// Created prototypes take max(w_new, p(b)) (conditional frames with
    /// `NewWeight::Posterior`).
    pub posterior: bool,
}

impl FrameLearning {
    /// The first `bootstrap_frames` frames learn traditionally and create
    /// confident prototypes (`bootstrap_weight`); then `params.learning`
    /// with `w_init`.
    pub fn for_frame(params: &Params, frame_index: u64) -> Self {
        if frame_index < u64::from(params.bootstrap_frames) {
            FrameLearning {
                conditional: false,
                w_new: params.bootstrap_weight,
                posterior: false,
            }
        } else {
            let conditional = params.learning == Learning::Conditional;
            FrameLearning {
                conditional,
                w_new: params.w_init,
                posterior: conditional && params.new_weight == NewWeight::Posterior,
            }
        }
    }
}
