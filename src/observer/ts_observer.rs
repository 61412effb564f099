//! Eq. (9)–(11): the adaptive T-S fuzzy observer at run time.
//!
//! ```text
//!   x̂̇ = Σ_i w_i(z) ( A_i x̂ + D_i τ + L_i (y − ŷ) + M_i (Â_δ x̂ + B̂_δ τ̃ + â) ),   ŷ = C x̂ = x̂
//!   Â̇_δ = γ_A N e_y x̂ᵀ − σ_A Â_δ,   B̂̇_δ = γ_B N e_y τ̃ᵀ − σ_B B̂_δ,   â̇ = γ_a N e_y − σ_a â
//!   N = (Σ_i w_i M_i)ᵀ P C⁺,  e_y = y − ŷ,  τ̃ = τ ⊘ τ_ref
//! ```
//!
//! Interpretations (DESIGN §3.5 and the notes below):
//! * The left side of (11) is dx̂/dt, and the three adaptive "estimates" of (11) are **update laws**
//!   (their time derivatives), each with a **leakage** term −σθ̂ (σ-modification) that bounds the
//!   estimates when the error never vanishes (constant disturbances the model cannot explain, noise).
//! * One set of estimates Â_δ, B̂_δ, â shared by the rules (eq. 9 writes τ_d without a rule index).
//!   Its law is the sum over i of the per-rule laws of (11): Σ_i w_i M_iᵀ P C⁺ e_y (·) = N e_y (·).
//!   With M_i = I for every rule this is the usual Lyapunov-based law for V = eᵀPe + Σ tr(θ̃ᵀθ̃)/γ.
//! * B̂_δ multiplies τ̃ = τ ⊘ τ_ref (thrust over 2000 N, fins over 30°), so one adaptation gain fits the
//!   newton and radian columns alike.
//! * C = I and C⁺ = I (DESIGN §3.2); y = [u, v, w, q, r] ground-referenced, so â also absorbs the
//!   current's effect and everything the reduced model of [`crate::model`] leaves out.
//! * **Premises from measured quantities**: z = [y₁…y₅, √(y₂² + y₃²), δr, δs] with δ the measured
//!   actuator positions in τ. Then w(z) is the same in the plant and the observer, the error dynamics
//!   are ė = Σ_i w_i(z)(A_i − L_i C)e + (unknown-input terms), a single sum, and the 256 vertex LMIs of
//!   `auvspeed design` suffice (lmi-solver.md §4 caveat). Only [`StateObserver::predict`] (no
//!   measurement) uses premises from x̂.
//! * dt comes from the vehicle's timestamps (the caller passes it), never the wall clock.
//! * Integration: classical **RK4** with a zero-order hold on y, τ and the weights over the step; a step
//!   longer than `max_substep_s` is split into equal sub-steps. The premise-dependent matrices are
//!   blended once per step (weights are constant over it), so the four stages only do 5×5 algebra.
//! * Non-finite y, τ or dt, or dt ≤ 0 (timestamps going backwards): the sample is rejected, counted,
//!   and the state is left as it was. A gap longer than `max_dt_s` re-initialises x̂ from y (counted).
//!   A non-finite estimate after a step resets the observer to x̂ = y with zero adaptive estimates and
//!   returns [`ObserverError::EstimateReset`].

use nalgebra::{Matrix5, SMatrix, Vector3, Vector5};

use super::rules::{MultilinearBlend, N_RULES, TsModel, dense_sum, naive_weights, tree_weights};
use crate::model::ObserverModel;

/// P and the 256 rule gains L_i of eq. (11)–(12), as the runtime needs them.
#[derive(Debug, Clone, PartialEq)]
pub struct RuleGains {
    pub p: Matrix5<f64>,
    pub l: Vec<Matrix5<f64>>,
    /// Decay rate the gains were designed for (s⁻¹), informational.
    pub alpha: f64,
}

impl RuleGains {
    /// Gains by construction for C = I: L_i = A_i + αI, P = I. Then Σ w_i (A_i − L_i) = −αI for every
    /// blend, i.e. the error decays like e^(−αt) whatever the weights (the LMI of eq. 12 holds with
    /// P = I: He(−αI) + 2αI = 0, so it is met with margin ε for any α' < α). Used by the tests and as a
    /// fallback; the shipped gains come from `auvspeed design`.
    pub fn pole_shift(ts: &TsModel, alpha: f64) -> Self {
        RuleGains {
            p: Matrix5::identity(),
            l: ts.a.iter().map(|a| a + Matrix5::identity() * alpha).collect(),
            alpha,
        }
    }
}

impl From<&super::gains::ObserverGains> for RuleGains {
    fn from(g: &super::gains::ObserverGains) -> Self {
        RuleGains { p: g.p, l: g.l.clone(), alpha: g.alpha }
    }
}

/// How the 256 rules are summed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BlendMode {
    /// Tree weights, affine collapse of A, D, M (and of L when its Möbius expansion is sparse),
    /// dense sum of L otherwise.
    Collapsed,
    /// Naive per-rule weights (256 products of 8) and the plain per-rule sum of every matrix:
    /// the reference and the bench baseline.
    PerRule,
}

/// Tunables of the observer. Units: γ in 1/s per unit of the regressor, σ in 1/s.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObserverParams {
    /// Adaptation gain of Â_δ (regressor x̂ in m/s, rad/s). Default 0.2.
    pub gamma_a: f64,
    /// Adaptation gain of B̂_δ (regressor τ̃, dimensionless). Default 0.5.
    pub gamma_b: f64,
    /// Adaptation gain of â (m/s² per (m/s·s)). Default 2.0.
    pub gamma_c: f64,
    /// Leakage (σ-modification) of Â_δ, B̂_δ, â, 1/s. Default 0.05 (time constant 20 s).
    pub sigma_a: f64,
    pub sigma_b: f64,
    pub sigma_c: f64,
    /// Scale of τ in the B̂_δ law: [2000 N, 30°, 30°] (the paper's thrust and fin bounds).
    pub tau_ref: Vector3<f64>,
    /// Longest RK4 sub-step, s. Default 0.02 (one sub-step at 50 Hz).
    pub max_substep_s: f64,
    /// A measurement gap longer than this re-initialises x̂ from y, s. Default 1.0.
    pub max_dt_s: f64,
    /// Adaptive unknown input on/off. Default on.
    pub adaptive: bool,
    pub blend: BlendMode,
}

impl Default for ObserverParams {
    fn default() -> Self {
        ObserverParams {
            gamma_a: 0.2,
            gamma_b: 0.5,
            gamma_c: 2.0,
            sigma_a: 0.05,
            sigma_b: 0.05,
            sigma_c: 0.05,
            tau_ref: Vector3::new(2000.0, 30f64.to_radians(), 30f64.to_radians()),
            max_substep_s: 0.02,
            max_dt_s: 1.0,
            adaptive: true,
            blend: BlendMode::Collapsed,
        }
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ObserverError {
    #[error("sample rejected: non-finite {field}")]
    NonFiniteInput { field: &'static str },
    #[error("sample rejected: dt = {dt_s} s (must be finite and > 0; vehicle timestamps going backwards?)")]
    InvalidDt { dt_s: f64 },
    #[error("observer estimate became non-finite; reset to the measurement (reset #{resets})")]
    EstimateReset { resets: u64 },
    #[error("estimate non-finite during prediction; reset to the last measurement (reset #{resets})")]
    PredictionReset { resets: u64 },
    #[error("gains: expected {expected} rule gains, got {got}")]
    GainCount { expected: usize, got: usize },
    #[error("invalid observer parameter: {0}")]
    InvalidParam(String),
}

/// What the observer reports after every update or prediction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// x̂ = [û, v̂, ŵ, q̂, r̂] (m/s, rad/s).
    pub x_hat: Vector5<f64>,
    /// Estimated unknown input as an acceleration, M(z)(Â_δ x̂ + B̂_δ τ̃ + â) (m/s², rad/s²).
    pub disturbance: Vector5<f64>,
    /// â alone (m/s², rad/s²): for a constant current this is where it shows up.
    pub a_hat: Vector5<f64>,
    /// Integrated (vehicle) time since construction, s.
    pub time_s: f64,
    /// Time since the last accepted measurement, s (grows during `predict`).
    pub since_measurement_s: f64,
}

/// Counters (never reset).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ObserverStats {
    pub updates: u64,
    pub predictions: u64,
    /// Samples rejected for non-finite values or dt ≤ 0.
    pub rejected: u64,
    /// Resets after a non-finite estimate.
    pub resets: u64,
    /// Re-initialisations after a gap longer than `max_dt_s`.
    pub reinits: u64,
}

/// Common interface of the T-S observer and the baseline.
pub trait StateObserver {
    /// One measurement y = [u, v, w, q, r] with the applied input τ = [X_prop, δr, δs], dt_s after
    /// the previous one (vehicle time).
    fn update(&mut self, y: &Vector5<f64>, tau: &Vector3<f64>, dt_s: f64) -> Result<&Estimate, ObserverError>;
    /// No measurement for dt_s: integrate the model with the last input (open loop).
    fn predict(&mut self, dt_s: f64) -> Result<&Estimate, ObserverError>;
    fn estimate(&self) -> &Estimate;
    /// Start again from x̂ = x0, adaptive estimates zero.
    fn reset(&mut self, x0: &Vector5<f64>);
    fn stats(&self) -> ObserverStats;
    fn name(&self) -> &'static str;
}

/// State integrated by RK4: x̂ and the adaptive estimates.
#[derive(Debug, Clone, Copy, PartialEq)]
struct AdaptiveState {
    x: Vector5<f64>,
    ad: Matrix5<f64>,
    bd: SMatrix<f64, 5, 3>,
    a: Vector5<f64>,
}

impl AdaptiveState {
    fn zero_with(x: Vector5<f64>) -> Self {
        AdaptiveState { x, ad: Matrix5::zeros(), bd: SMatrix::zeros(), a: Vector5::zeros() }
    }

    #[inline(always)]
    fn plus(&self, h: f64, d: &AdaptiveState) -> AdaptiveState {
        AdaptiveState { x: self.x + d.x * h, ad: self.ad + d.ad * h, bd: self.bd + d.bd * h, a: self.a + d.a * h }
    }

    fn is_finite(&self) -> bool {
        self.x.iter().chain(self.ad.iter()).chain(self.bd.iter()).chain(self.a.iter()).all(|v| v.is_finite())
    }
}

/// Matrices frozen over one step.
struct StepMatrices {
    /// A(z) − L(z) C
    f: Matrix5<f64>,
    /// D(z) τ + L(z) y
    g: Vector5<f64>,
    m: Matrix5<f64>,
    /// N = M(z)ᵀ P C⁺
    n: Matrix5<f64>,
    y: Vector5<f64>,
    tn: Vector3<f64>,
}

/// The adaptive T-S observer of eq. (11).
#[derive(Debug, Clone)]
pub struct TsObserver {
    ts: TsModel,
    p: Matrix5<f64>,
    l: Vec<Matrix5<f64>>,
    l_blend: MultilinearBlend<5, 5>,
    params: ObserverParams,
    state: AdaptiveState,
    tau_last: Vector3<f64>,
    y_last: Option<Vector5<f64>>,
    est: Estimate,
    stats: ObserverStats,
    w: Box<[f64; N_RULES]>,
}

impl TsObserver {
    pub fn new(ts: TsModel, gains: RuleGains, params: ObserverParams, x0: Vector5<f64>) -> Result<Self, ObserverError> {
        if gains.l.len() != N_RULES {
            return Err(ObserverError::GainCount { expected: N_RULES, got: gains.l.len() });
        }
        let ps = &params;
        for (name, v) in [
            ("gamma_a", ps.gamma_a),
            ("gamma_b", ps.gamma_b),
            ("gamma_c", ps.gamma_c),
            ("sigma_a", ps.sigma_a),
            ("sigma_b", ps.sigma_b),
            ("sigma_c", ps.sigma_c),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(ObserverError::InvalidParam(format!("{name} = {v} must be finite and >= 0")));
            }
        }
        if !(ps.max_substep_s.is_finite() && ps.max_substep_s > 0.0 && ps.max_dt_s.is_finite() && ps.max_dt_s > 0.0) {
            return Err(ObserverError::InvalidParam("max_substep_s and max_dt_s must be finite and > 0".into()));
        }
        if !ps.tau_ref.iter().all(|v| v.is_finite() && *v > 0.0) {
            return Err(ObserverError::InvalidParam("tau_ref must be finite and > 0".into()));
        }
        if !x0.iter().all(|v| v.is_finite()) || !gains.p.iter().chain(gains.l.iter().flat_map(|l| l.iter())).all(|v| v.is_finite()) {
            return Err(ObserverError::InvalidParam("x0, P and L_i must be finite".into()));
        }
        let l_blend = MultilinearBlend::from_vertices(&gains.l, super::rules::MOBIUS_REL_TOL);
        let mut o = TsObserver {
            ts,
            p: gains.p,
            l: gains.l,
            l_blend,
            params,
            state: AdaptiveState::zero_with(x0),
            tau_last: Vector3::zeros(),
            y_last: None,
            est: Estimate {
                x_hat: x0,
                disturbance: Vector5::zeros(),
                a_hat: Vector5::zeros(),
                time_s: 0.0,
                since_measurement_s: 0.0,
            },
            stats: ObserverStats::default(),
            w: Box::new([0.0; N_RULES]),
        };
        o.refresh_estimate(&Matrix5::identity());
        Ok(o)
    }

    pub fn params(&self) -> &ObserverParams {
        &self.params
    }

    pub fn ts_model(&self) -> &TsModel {
        &self.ts
    }

    /// Whether the gains collapsed to a sparse expansion (true for [`RuleGains::pole_shift`]).
    pub fn gains_are_sparse(&self) -> bool {
        self.l_blend.is_sparse()
    }

    /// Current adaptive estimates (Â_δ, B̂_δ, â).
    pub fn adaptive_estimates(&self) -> (Matrix5<f64>, SMatrix<f64, 5, 3>, Vector5<f64>) {
        (self.state.ad, self.state.bd, self.state.a)
    }

    fn blend(&mut self, z: &[f64; 8]) -> (Matrix5<f64>, SMatrix<f64, 5, 3>, Matrix5<f64>, Matrix5<f64>) {
        let mu = self.ts.mu(z);
        match self.params.blend {
            BlendMode::Collapsed => {
                let (a, d) = self.ts.blend_a_d(&mu);
                let m = self.ts.blend_m().eval(&mu, &self.w);
                let l = if self.l_blend.needs_weights() {
                    tree_weights(&mu, &mut self.w);
                    self.l_blend.eval(&mu, &self.w)
                } else {
                    self.l_blend.eval(&mu, &self.w)
                };
                (a, d, l, m)
            }
            BlendMode::PerRule => {
                naive_weights(&mu, &mut self.w);
                let w = &*self.w;
                (dense_sum(&self.ts.a, w), dense_sum(&self.ts.d, w), dense_sum(&self.l, w), dense_sum(&self.ts.m, w))
            }
        }
    }

    #[inline]
    fn rhs(&self, k: &StepMatrices, s: &AdaptiveState) -> AdaptiveState {
        let td = s.ad * s.x + s.bd * k.tn + s.a;
        let dx = k.f * s.x + k.g + k.m * td;
        if !self.params.adaptive {
            return AdaptiveState { x: dx, ad: Matrix5::zeros(), bd: SMatrix::zeros(), a: Vector5::zeros() };
        }
        let ne = k.n * (k.y - s.x);
        let p = &self.params;
        AdaptiveState {
            x: dx,
            ad: ne * s.x.transpose() * p.gamma_a - s.ad * p.sigma_a,
            bd: ne * k.tn.transpose() * p.gamma_b - s.bd * p.sigma_b,
            a: ne * p.gamma_c - s.a * p.sigma_c,
        }
    }

    fn integrate(&mut self, k: &StepMatrices, dt_s: f64) {
        let n = (dt_s / self.params.max_substep_s).ceil().clamp(1.0, 10_000.0) as usize;
        let h = dt_s / n as f64;
        let mut s = self.state;
        for _ in 0..n {
            let k1 = self.rhs(k, &s);
            let k2 = self.rhs(k, &s.plus(0.5 * h, &k1));
            let k3 = self.rhs(k, &s.plus(0.5 * h, &k2));
            let k4 = self.rhs(k, &s.plus(h, &k3));
            s = AdaptiveState {
                x: s.x + (k1.x + (k2.x + k3.x) * 2.0 + k4.x) * (h / 6.0),
                ad: s.ad + (k1.ad + (k2.ad + k3.ad) * 2.0 + k4.ad) * (h / 6.0),
                bd: s.bd + (k1.bd + (k2.bd + k3.bd) * 2.0 + k4.bd) * (h / 6.0),
                a: s.a + (k1.a + (k2.a + k3.a) * 2.0 + k4.a) * (h / 6.0),
            };
        }
        self.state = s;
    }

    fn refresh_estimate(&mut self, m: &Matrix5<f64>) {
        let tn = self.tau_last.component_div(&self.params.tau_ref);
        let s = &self.state;
        self.est.x_hat = s.x;
        self.est.a_hat = s.a;
        self.est.disturbance = m * (s.ad * s.x + s.bd * tn + s.a);
    }

    fn hard_reset(&mut self, x: Vector5<f64>) {
        self.state = AdaptiveState::zero_with(x);
        self.refresh_estimate(&Matrix5::identity());
    }
}

fn check_finite3(v: &Vector3<f64>, field: &'static str) -> Result<(), ObserverError> {
    if v.iter().all(|x| x.is_finite()) { Ok(()) } else { Err(ObserverError::NonFiniteInput { field }) }
}

fn check_finite5(v: &Vector5<f64>, field: &'static str) -> Result<(), ObserverError> {
    if v.iter().all(|x| x.is_finite()) { Ok(()) } else { Err(ObserverError::NonFiniteInput { field }) }
}

pub(crate) fn check_sample(y: &Vector5<f64>, tau: &Vector3<f64>, dt_s: f64) -> Result<(), ObserverError> {
    check_finite5(y, "measurement y")?;
    check_finite3(tau, "input tau")?;
    if !(dt_s.is_finite() && dt_s > 0.0) {
        return Err(ObserverError::InvalidDt { dt_s });
    }
    Ok(())
}

impl StateObserver for TsObserver {
    fn update(&mut self, y: &Vector5<f64>, tau: &Vector3<f64>, dt_s: f64) -> Result<&Estimate, ObserverError> {
        if let Err(e) = check_sample(y, tau, dt_s) {
            self.stats.rejected += 1;
            return Err(e);
        }
        self.stats.updates += 1;
        self.tau_last = *tau;
        self.y_last = Some(*y);
        self.est.time_s += dt_s;
        self.est.since_measurement_s = 0.0;
        if dt_s > self.params.max_dt_s {
            self.stats.reinits += 1;
            self.state.x = *y;
            self.refresh_estimate(&Matrix5::identity());
            return Ok(&self.est);
        }
        // premises from the measurement and the measured actuator positions
        let z = ObserverModel::premises(y, tau);
        let (a, d, l, m) = self.blend(&z);
        let k = StepMatrices {
            f: a - l,
            g: d * tau + l * y,
            m,
            n: m.transpose() * self.p,
            y: *y,
            tn: tau.component_div(&self.params.tau_ref),
        };
        self.integrate(&k, dt_s);
        if !self.state.is_finite() {
            self.stats.resets += 1;
            self.hard_reset(*y);
            return Err(ObserverError::EstimateReset { resets: self.stats.resets });
        }
        self.refresh_estimate(&m);
        Ok(&self.est)
    }

    fn predict(&mut self, dt_s: f64) -> Result<&Estimate, ObserverError> {
        if !(dt_s.is_finite() && dt_s > 0.0) {
            self.stats.rejected += 1;
            return Err(ObserverError::InvalidDt { dt_s });
        }
        self.stats.predictions += 1;
        self.est.time_s += dt_s;
        self.est.since_measurement_s += dt_s;
        // premises from the estimate (no measurement); no correction, adaptive estimates frozen
        let tau = self.tau_last;
        let z = ObserverModel::premises(&self.state.x, &tau);
        let (a, d, _l, m) = self.blend(&z);
        let tn = tau.component_div(&self.params.tau_ref);
        let (ad, bd, ah) = (self.state.ad, self.state.bd, self.state.a);
        let n = (dt_s / self.params.max_substep_s).ceil().clamp(1.0, 10_000.0) as usize;
        let h = dt_s / n as f64;
        let rhs = |x: &Vector5<f64>| a * x + d * tau + m * (ad * x + bd * tn + ah);
        let mut x = self.state.x;
        for _ in 0..n {
            x = rk4_step(&rhs, &x, h);
        }
        if !x.iter().all(|v| v.is_finite()) {
            self.stats.resets += 1;
            let back = self.y_last.unwrap_or_else(Vector5::zeros);
            self.hard_reset(back);
            return Err(ObserverError::PredictionReset { resets: self.stats.resets });
        }
        self.state.x = x;
        self.refresh_estimate(&m);
        Ok(&self.est)
    }

    fn estimate(&self) -> &Estimate {
        &self.est
    }

    fn reset(&mut self, x0: &Vector5<f64>) {
        self.hard_reset(*x0);
    }

    fn stats(&self) -> ObserverStats {
        self.stats
    }

    fn name(&self) -> &'static str {
        "ts-fuzzy"
    }
}

/// One classical RK4 step of ẋ = f(x).
#[inline]
pub(crate) fn rk4_step(f: &impl Fn(&Vector5<f64>) -> Vector5<f64>, x: &Vector5<f64>, h: f64) -> Vector5<f64> {
    let k1 = f(x);
    let k2 = f(&(x + k1 * (0.5 * h)));
    let k3 = f(&(x + k2 * (0.5 * h)));
    let k4 = f(&(x + k3 * h));
    x + (k1 + (k2 + k3) * 2.0 + k4) * (h / 6.0)
}

#[cfg(test)]
#[path = "ts_observer_tests.rs"]
mod tests;
