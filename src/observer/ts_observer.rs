//! Eq. (9)–(11): the adaptive T-S fuzzy observer at run time.
//!
//! ```text
//!   x̂̇ = Σ_i w_i(z) ( A_i x̂ + D_i τ + L_i (y − ŷ) + M_i (Â_δ x̂ + B̂_δ τ̃ + â) ),   ŷ = C x̂ = x̂
//!   Â̇_δ = γ_A N e_y x̂ᵀ − σ_A Â_δ,   B̂̇_δ = γ_B N e_y τ̃ᵀ − σ_B B̂_δ,   â̇ = γ_a N e_y − σ_a â
//!   N = (Σ_i w_i M_i)ᵀ P C⁺,  e_y = y − ŷ,  τ̃ = τ ⊘ τ_ref
//! ```
//!
//! Interpretations (docs/paper-map.md §3.5 and the notes below):
//! * The left side of (11) is dx̂/dt, and the three adaptive "estimates" of (11) are **update laws**
//!   (their time derivatives), each with a **leakage** term −σθ̂ (σ-modification) that bounds the
//!   estimates when the error never vanishes (constant disturbances the model cannot explain, noise).
//! * One set of estimates Â_δ, B̂_δ, â shared by the rules (eq. 9 writes τ_d without a rule index).
//!   Its law is the sum over i of the per-rule laws of (11): Σ_i w_i M_iᵀ P C⁺ e_y (·) = N e_y (·).
//!   With M_i = I for every rule this is the usual Lyapunov-based law for V = eᵀPe + Σ tr(θ̃ᵀθ̃)/γ.
//! * B̂_δ multiplies τ̃ = τ ⊘ τ_ref (thrust over 2000 N, fins over 30°), so one adaptation gain fits the
//!   newton and radian columns alike.
//! * C = I and C⁺ = I (docs/paper-map.md §3.2); y = [u, v, w, q, r] ground-referenced, so â also
//!   absorbs the current's effect and everything the reduced model of [`crate::model`] leaves out.
//! * **Premises from measured quantities**: z = [y₁…y₅, √(y₂² + y₃²), δr, δs] with δ the measured
//!   actuator positions in τ. Then w(z) is the same in the plant and the observer, the error dynamics
//!   are ė = Σ_i w_i(z)(A_i − L_i C)e + (unknown-input terms), a single sum, and the 256 vertex LMIs of
//!   `auvspeed design` suffice (docs/lmi.md §2.2). Only [`StateObserver::predict`] (no
//!   measurement) uses premises from x̂.
//! * dt comes from the vehicle's timestamps (the caller passes it), never the wall clock.
//! * Integration: zero-order hold on y, τ and the weights over the step; a step longer than
//!   `max_substep_s` is split into equal sub-steps. Per sub-step x̂ advances by classical **RK4** with
//!   the adaptive estimates held, then the estimates by one semi-implicit Euler step of their laws
//!   (see `integrate`). The premise-dependent matrices are blended once per step (the weights are
//!   constant over it), so the four RK4 stages only do 5×5 algebra.
//! * Non-finite y, τ or dt, or dt ≤ 0 (timestamps going backwards): the sample is rejected, counted,
//!   and the state is left as it was. A gap longer than `max_dt_s` re-initialises x̂ from y (counted).
//!   A non-finite estimate after a step resets the observer to x̂ = y with zero adaptive estimates and
//!   returns [`ObserverError::EstimateReset`].
//! * **Exact f (opt-in, [`TsObserver::with_exact_model`])**: A(z) and D(z) evaluated from the
//!   nonlinear model of eq. (2) itself ([`ObserverModel::a_of_premises`], `d_of_premises`) instead
//!   of the blend Σ_i w_i(z) A_i, Σ_i w_i(z) D_i of the same coefficients; the gains L(z) stay
//!   blended. The blend is exact for the entries affine in their premise and takes the chord between
//!   the premise bounds for the others (|q|, |r|, u|u|), and it clamps premises outside their
//!   ranges; the exact form isolates what that costs (the error budget of docs/observer-dvl.md).
//!   Off by default: the LMI guarantee of eq. (12) is for the blend.
//! * **Held unknown input, filtered ([`ObserverParams::hold_filter_s`] > 0, the default: `OBS_HOLD_TAU` 30 s)**: while C = I
//!   the unknown input τ̂_d = M(Â_δ x̂ + B̂_δ τ̃ + â) is also low-passed, τ̄̇_d = (τ̂_d − τ̄_d)/T; on the
//!   gyros-only steps ([`Sensing::Gyros`]) the model is driven by that τ̄_d, held constant, instead
//!   of the held laws' Θφ(x̂). Why: the laws run on the DVL's noise (their loop with the observer has
//!   a natural frequency of about √γ_c ≈ 1.4 rad/s), so the instantaneous τ̂_d at the loss carries
//!   a noise-driven part of a few mm/s² in surge, and held for a minute against a surge damping of
//!   ~20 s it moves the true speed (the speed law holds û) by 0.1–0.2 m/s; averaged over T ≫ 1 s
//!   that part shrinks (docs/observer-dvl.md, "The error budget"). 0 holds Θφ(x̂) as the paper's
//!   laws would (the earlier default).
//! * **The model in a current (Fossen's ν_r form, [`StateObserver::set_water_current`]; `OBS_NU_R`)**:
//!   the paper's model (eq. 1–2) is the vehicle in still water, while y and x̂ are over ground. Given
//!   the current ν_c = Rᵀv̂_c^n in body axes (held constant in NED, the companion's estimate), the
//!   right-hand side is that of the plant, ν̇ = A(z_r)ν_r + D(z_r)τ + ν̇_c with ν_r = x̂ − ν_c, the
//!   premises z_r taken at ν_r and ν̇_c = −ω × ν_c; x̂, y, the gains and the laws are unchanged
//!   (the error dynamics of eq. 12 are those of the still-water observer with ν_c a known input).
//!   Why: the hydrodynamics act on the velocity through the water. Without it the unknown input
//!   carries the current's effect as an additive body-axes acceleration, f(x̂ − ν_c) − f(x̂), which
//!   holds only at the speed, heading and attitude it was learned at; through a DVL dropout the
//!   speed law changes the speed in every turn (the drag's current term 2X_uu u c scales with u),
//!   and the held value is wrong by the change (docs/observer-dvl.md §9).

use nalgebra::{Matrix5, SMatrix, SVector, Vector3, Vector5};

use super::Sensing;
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
        RuleGains { p: Matrix5::identity(), l: ts.a.iter().map(|a| a + Matrix5::identity() * alpha).collect(), alpha }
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
    /// Time constant T of the low-pass of the unknown input that the gyros-only steps hold instead
    /// of Θφ(x̂), s (module docs, "Held unknown input, filtered"); 0: off. Default 30 s
    /// (`OBS_HOLD_TAU`): the error budget of docs/observer-dvl.md §6 found the surge error of a
    /// dropout dominated by the DVL noise frozen into the laws at the loss; 10–30 s gave the least.
    pub hold_filter_s: f64,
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
            hold_filter_s: 30.0,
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
    /// One step on which only the outputs of `sensing` are measured (y's other entries are ignored,
    /// NaN included): C of eq. (4) chosen by what is valid ([`Sensing`]). The default, for an
    /// estimator with no gains for that C: `Full` is [`Self::update`], anything else predicts.
    fn update_sensed(&mut self, y: &Vector5<f64>, sensing: Sensing, tau: &Vector3<f64>, dt_s: f64) -> Result<&Estimate, ObserverError> {
        match sensing {
            Sensing::Full => self.update(y, tau, dt_s),
            Sensing::Gyros => self.predict(dt_s),
        }
    }
    /// While on [`Sensing::Gyros`]: an acceleration added to the model's right-hand side on the
    /// next steps (the change of the current's effect since the DVL was lost, which the held
    /// adaptive estimates cannot follow as the vehicle turns; the companion computes it,
    /// docs/observer-dvl.md). Cleared by a `Full` update. Default: ignored.
    fn set_gyros_input_offset(&mut self, _d: &Vector5<f64>) {}
    /// The water current the model is evaluated in, from the next step on (Fossen's ν_r form,
    /// module docs of [`TsObserver`]): `nu_c` = ν_c in body axes [m/s] and `nu_c_dot` = ν̇_c =
    /// −ω × ν_c [m/s²]; None: the still-water model of eq. (1)–(2). Default: ignored (an estimator
    /// whose model has no current).
    fn set_water_current(&mut self, _current: Option<WaterCurrent>) {}
    /// Whether [`Estimate::disturbance`] is an estimate of the unknown input (what the current is
    /// read from); false for estimators that have none (the default).
    fn estimates_unknown_input(&self) -> bool {
        false
    }
    fn estimate(&self) -> &Estimate;
    /// Start again from x̂ = x0, adaptive estimates zero.
    fn reset(&mut self, x0: &Vector5<f64>);
    fn stats(&self) -> ObserverStats;
    fn name(&self) -> &'static str;
}

/// The current the observer's model is evaluated in ([`StateObserver::set_water_current`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WaterCurrent {
    /// ν_c = Rᵀ v_c^n in body axes [m/s].
    pub nu_c: Vector3<f64>,
    /// ν̇_c = −ω × ν_c [m/s²] (the current is fixed in NED; the body axes turn under it).
    pub nu_c_dot: Vector3<f64>,
}

impl WaterCurrent {
    fn nu5(&self) -> Vector5<f64> {
        Vector5::new(self.nu_c[0], self.nu_c[1], self.nu_c[2], 0.0, 0.0)
    }

    /// What the current adds to the still-water right-hand side A(z_r)x̂ + D(z_r)τ, A and D at
    /// the premises of ν_r: −A ν_c + ν̇_c.
    fn rhs_offset(&self, a: &Matrix5<f64>) -> Vector5<f64> {
        let d = self.nu_c_dot;
        -(a * self.nu5()) + Vector5::new(d[0], d[1], d[2], 0.0, 0.0)
    }

    /// x with ν_c taken off its velocities: ν_r, where the premises are taken.
    fn relative(&self, x: &Vector5<f64>) -> Vector5<f64> {
        x - self.nu5()
    }
}

/// State integrated by RK4: x̂ and the adaptive estimates Θ = [Â_δ | B̂_δ | â] ∈ R^{5×9}, so that
/// τ̂_d = Θ φ with the regressor φ = [x̂; τ̃; 1].
#[derive(Debug, Clone, Copy, PartialEq)]
struct AdaptiveState {
    x: Vector5<f64>,
    th: SMatrix<f64, 5, 9>,
}

impl AdaptiveState {
    fn zero_with(x: Vector5<f64>) -> Self {
        AdaptiveState { x, th: SMatrix::zeros() }
    }

    /// All 50 numbers finite: their sum is finite iff none is NaN/±inf (or the sum overflows, which
    /// only happens for an estimate that deserves a reset anyway).
    #[inline]
    fn is_finite(&self) -> bool {
        let s: f64 = self.x.iter().sum::<f64>() + self.th.iter().sum::<f64>();
        s.is_finite()
    }
}

/// Matrices frozen over one step.
struct StepMatrices {
    /// A(z) − L(z) C
    f: Matrix5<f64>,
    /// D(z) τ + L(z) y
    g: Vector5<f64>,
    /// M(z), or None when it is the identity (the default model)
    m: Option<Matrix5<f64>>,
    /// N = M(z)ᵀ P C⁺
    n: Matrix5<f64>,
    y: Vector5<f64>,
    tn: Vector3<f64>,
    /// Whether the held Θ drives the step (false: `g` carries the unknown input already).
    theta: bool,
}

/// The rule gains of eq. (12) solved for C = [`Sensing::Gyros`].
#[derive(Debug, Clone)]
struct GyroGains {
    c: Matrix5<f64>,
    blend: MultilinearBlend<5, 5>,
}

/// The adaptive T-S observer of eq. (11).
#[derive(Debug, Clone)]
pub struct TsObserver {
    ts: TsModel,
    p: Matrix5<f64>,
    l: Vec<Matrix5<f64>>,
    l_blend: MultilinearBlend<5, 5>,
    /// Gains designed for C = [`Sensing::Gyros`] (the DVL not locked), if given.
    gyros: Option<GyroGains>,
    /// [`StateObserver::set_gyros_input_offset`].
    gyros_offset: Vector5<f64>,
    /// [`StateObserver::set_water_current`].
    water: Option<WaterCurrent>,
    /// [A_i − L_i | D_i | L_i] jointly collapsed, when that is sparse (structured gains).
    fdl_blend: Option<MultilinearBlend<5, 13>>,
    /// M_i = I for every rule: skip the products with M and use N = P.
    m_identity: bool,
    /// Per-column adaptation gains and leakages of Θ.
    gamma: SVector<f64, 9>,
    sigma: SVector<f64, 9>,
    params: ObserverParams,
    state: AdaptiveState,
    tau_last: Vector3<f64>,
    y_last: Option<Vector5<f64>>,
    est: Estimate,
    stats: ObserverStats,
    w: Box<[f64; N_RULES]>,
    /// Some: A(z), D(z) from this model instead of the rule blend ([`TsObserver::with_exact_model`]).
    exact: Option<ObserverModel>,
    /// The low-passed unknown input τ̄_d ([`ObserverParams::hold_filter_s`] > 0), None until the
    /// first measured step.
    td_filtered: Option<Vector5<f64>>,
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
        if !(ps.hold_filter_s.is_finite() && ps.hold_filter_s >= 0.0) {
            return Err(ObserverError::InvalidParam(format!("hold_filter_s = {} must be finite and >= 0", ps.hold_filter_s)));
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
        let fdl: Vec<SMatrix<f64, 5, 13>> = (0..N_RULES)
            .map(|i| {
                let mut g = SMatrix::<f64, 5, 13>::zeros();
                g.fixed_view_mut::<5, 5>(0, 0).copy_from(&(ts.a[i] - gains.l[i] * ts.c));
                g.fixed_view_mut::<5, 3>(0, 5).copy_from(&ts.d[i]);
                g.fixed_view_mut::<5, 5>(0, 8).copy_from(&gains.l[i]);
                g
            })
            .collect();
        let fdl_blend = Some(MultilinearBlend::from_vertices(&fdl, super::rules::MOBIUS_REL_TOL)).filter(|b| b.is_sparse());
        let m_identity = ts.m.iter().all(|m| *m == Matrix5::identity());
        let gamma = SVector::<f64, 9>::from_fn(|j, _| match j {
            0..5 => ps.gamma_a,
            5..8 => ps.gamma_b,
            _ => ps.gamma_c,
        });
        let sigma = SVector::<f64, 9>::from_fn(|j, _| match j {
            0..5 => ps.sigma_a,
            5..8 => ps.sigma_b,
            _ => ps.sigma_c,
        });
        let mut o = TsObserver {
            ts,
            p: gains.p,
            l: gains.l,
            l_blend,
            gyros: None,
            gyros_offset: Vector5::zeros(),
            water: None,
            fdl_blend,
            m_identity,
            gamma,
            sigma,
            params,
            state: AdaptiveState::zero_with(x0),
            tau_last: Vector3::zeros(),
            y_last: None,
            est: Estimate { x_hat: x0, disturbance: Vector5::zeros(), a_hat: Vector5::zeros(), time_s: 0.0, since_measurement_s: 0.0 },
            stats: ObserverStats::default(),
            w: Box::new([0.0; N_RULES]),
            exact: None,
            td_filtered: None,
        };
        o.refresh_estimate(None);
        Ok(o)
    }

    /// Adds the rule gains designed for C = [`Sensing::Gyros`] (`auvspeed design --sensing gyros`),
    /// used by [`StateObserver::update_sensed`] while the DVL is not locked. Their P is not used:
    /// the adaptive laws are held while u, v, w are unmeasured (see `update_sensed`).
    pub fn with_gyro_gains(mut self, gains: &RuleGains) -> Result<Self, ObserverError> {
        if gains.l.len() != N_RULES {
            return Err(ObserverError::GainCount { expected: N_RULES, got: gains.l.len() });
        }
        if !gains.l.iter().flat_map(|l| l.iter()).all(|v| v.is_finite()) {
            return Err(ObserverError::InvalidParam("gyro gains L_i must be finite".into()));
        }
        let c = Sensing::Gyros.c();
        // only L_i C acts: columns of unmeasured outputs are dropped (a solver leaves them ~1e-9)
        let l: Vec<Matrix5<f64>> = gains.l.iter().map(|l| l * c).collect();
        self.gyros = Some(GyroGains { c, blend: MultilinearBlend::from_vertices(&l, super::rules::MOBIUS_REL_TOL) });
        Ok(self)
    }

    /// A(z) and D(z) from `model`'s nonlinear eq. (2) instead of the blend of the 256 rule
    /// matrices (module docs, "Exact f"); the gains L(z) and M(z) stay blended. `model` must be
    /// the one the rules were built from (same coefficients): the point is to compare the two
    /// forms of one model. For error budgets; not what the LMI design certifies.
    pub fn with_exact_model(mut self, model: ObserverModel) -> Self {
        self.exact = Some(model);
        self
    }

    /// Whether [`TsObserver::with_exact_model`] is in effect.
    pub fn uses_exact_model(&self) -> bool {
        self.exact.is_some()
    }

    /// (A(z), D(z)) of the step: the rule blend at memberships `mu`, or the exact model at `z`.
    fn a_d(&self, z: &[f64; 8], mu: &[f64; 8]) -> (Matrix5<f64>, SMatrix<f64, 5, 3>) {
        match &self.exact {
            Some(model) => (model.a_of_premises(z), model.d_of_premises(z)),
            None => self.ts.blend_a_d(mu),
        }
    }

    /// Whether gains for [`Sensing::Gyros`] were given.
    pub fn has_gyro_gains(&self) -> bool {
        self.gyros.is_some()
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
        let th = &self.state.th;
        (th.fixed_view::<5, 5>(0, 0).into_owned(), th.fixed_view::<5, 3>(0, 5).into_owned(), th.column(8).into_owned())
    }

    /// Matrices of the step, from the premises: (A − LC, D, L, M or None for M = I).
    fn blend(&mut self, z: &[f64; 8]) -> (Matrix5<f64>, SMatrix<f64, 5, 3>, Matrix5<f64>, Option<Matrix5<f64>>) {
        let mu = self.ts.mu(z);
        let m = |o: &Self, w: &[f64; N_RULES]| if o.m_identity { None } else { Some(o.ts.blend_m().eval(&mu, w)) };
        if self.exact.is_some() {
            let (a, d) = self.a_d(z, &mu);
            tree_weights(&mu, &mut self.w);
            let l = self.l_blend.eval(&mu, &self.w);
            return (a - l * self.ts.c, d, l, m(self, &self.w));
        }
        match self.params.blend {
            BlendMode::Collapsed => {
                if let Some(b) = &self.fdl_blend {
                    let g = b.eval(&mu, &self.w);
                    let f = g.fixed_view::<5, 5>(0, 0).into_owned();
                    let d = g.fixed_view::<5, 3>(0, 5).into_owned();
                    let l = g.fixed_view::<5, 5>(0, 8).into_owned();
                    return (f, d, l, m(self, &self.w));
                }
                let (a, d) = self.ts.blend_a_d(&mu);
                if self.l_blend.needs_weights() {
                    tree_weights(&mu, &mut self.w);
                }
                let l = self.l_blend.eval(&mu, &self.w);
                (a - l * self.ts.c, d, l, m(self, &self.w))
            }
            BlendMode::PerRule => {
                naive_weights(&mu, &mut self.w);
                let w = &*self.w;
                let l = dense_sum(&self.l, w);
                let mm = if self.m_identity { None } else { Some(dense_sum(&self.ts.m, w)) };
                (dense_sum(&self.ts.a, w) - l * self.ts.c, dense_sum(&self.ts.d, w), l, mm)
            }
        }
    }

    /// One step of length dt_s in sub-steps h ≤ max_substep_s. Per sub-step: x̂ by classical RK4 of
    /// ẋ̂ = (F + MÂ) x̂ + g + M(B̂τ̃ + â) with Θ = [Â | B̂ | â] held over the sub-step (a linear 5-state
    /// ODE), then Θ by one semi-implicit Euler step of its update law with e_y and φ taken at the end
    /// of the sub-step. The adaptation is slow against h (coupled frequency ≈ √(γ|φ|²) ≈ 2 rad/s with
    /// the defaults, h·ω ≈ 0.04 at 50 Hz), so the split costs nothing in accuracy and keeps the step
    /// at 5×5 algebra.
    fn integrate(&mut self, k: &StepMatrices, dt_s: f64, adapt: bool) {
        let n = (dt_s / self.params.max_substep_s).ceil().clamp(1.0, 10_000.0) as usize;
        let h = dt_s / n as f64;
        let mut x = self.state.x;
        let mut th = self.state.th;
        for _ in 0..n {
            // x̂: RK4, Θ frozen
            let (ad, c) = if k.theta {
                (th.fixed_view::<5, 5>(0, 0).into_owned(), th.fixed_view::<5, 3>(0, 5) * k.tn + th.column(8))
            } else {
                (Matrix5::zeros(), Vector5::zeros())
            };
            let (fa, ga) = match &k.m {
                None => (k.f + ad, k.g + c),
                Some(m) => (k.f + m * ad, k.g + m * c),
            };
            let k1 = fa * x + ga;
            let k2 = fa * (x + k1 * (0.5 * h)) + ga;
            let k3 = fa * (x + k2 * (0.5 * h)) + ga;
            let k4 = fa * (x + k3 * h) + ga;
            x += (k1 + (k2 + k3) * 2.0 + k4) * (h / 6.0);
            // Θ: semi-implicit Euler of Θ̇ = Γ N e φᵀ − σΘ
            if adapt {
                let ne = k.n * (k.y - x);
                let phi = [x[0], x[1], x[2], x[3], x[4], k.tn[0], k.tn[1], k.tn[2], 1.0];
                for j in 0..9 {
                    let gp = h * self.gamma[j] * phi[j];
                    let keep = 1.0 - h * self.sigma[j];
                    for i in 0..5 {
                        th[(i, j)] = keep * th[(i, j)] + gp * ne[i];
                    }
                }
            }
        }
        self.state = AdaptiveState { x, th };
    }

    fn refresh_estimate(&mut self, m: Option<&Matrix5<f64>>) {
        let tn = self.tau_last.component_div(&self.params.tau_ref);
        let s = &self.state;
        let phi = SVector::<f64, 9>::from([s.x[0], s.x[1], s.x[2], s.x[3], s.x[4], tn[0], tn[1], tn[2], 1.0]);
        let td = s.th * phi;
        self.est.x_hat = s.x;
        self.est.a_hat = s.th.column(8).into_owned();
        self.est.disturbance = m.map_or(td, |m| m * td);
    }

    fn hard_reset(&mut self, x: Vector5<f64>) {
        self.state = AdaptiveState::zero_with(x);
        self.td_filtered = None;
        self.refresh_estimate(None);
    }

    /// The low-pass of the unknown input after a measured step of `dt_s` (exact discretisation of
    /// the first-order filter); off when `hold_filter_s` is 0.
    fn filter_unknown_input(&mut self, dt_s: f64) {
        let t = self.params.hold_filter_s;
        if t <= 0.0 {
            return;
        }
        let td = self.est.disturbance;
        let k = 1.0 - (-dt_s / t).exp();
        self.td_filtered = Some(self.td_filtered.map_or(td, |f| f + (td - f) * k));
    }

    /// The low-passed unknown input the gyros-only steps hold (None: off, or nothing measured yet).
    pub fn filtered_unknown_input(&self) -> Option<Vector5<f64>> {
        self.td_filtered
    }
}

/// y with the entries C does not measure set to 0 (NaN there is not an error: it is not measured).
pub(crate) fn masked(y: &Vector5<f64>, c: &Matrix5<f64>) -> Vector5<f64> {
    Vector5::from_fn(|i, _| if c[(i, i)] == 0.0 { 0.0 } else { y[i] })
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
        self.gyros_offset = Vector5::zeros();
        self.stats.updates += 1;
        self.tau_last = *tau;
        self.y_last = Some(*y);
        self.est.time_s += dt_s;
        self.est.since_measurement_s = 0.0;
        if dt_s > self.params.max_dt_s {
            self.stats.reinits += 1;
            self.state.x = *y;
            self.refresh_estimate(None);
            return Ok(&self.est);
        }
        // premises from the measurement (through the water, with a current) and the measured
        // actuator positions
        let z = ObserverModel::premises(&self.water.map_or(*y, |c| c.relative(y)), tau);
        let (f, d, l, m) = self.blend(&z);
        let water = self.water.map_or_else(Vector5::zeros, |c| c.rhs_offset(&(f + l * self.ts.c)));
        let k = StepMatrices {
            f,
            g: d * tau + l * y + water,
            n: m.as_ref().map_or(self.p, |m| m.transpose() * self.p),
            m,
            y: *y,
            tn: tau.component_div(&self.params.tau_ref),
            theta: true,
        };
        self.integrate(&k, dt_s, self.params.adaptive);
        if !self.state.is_finite() {
            self.stats.resets += 1;
            self.hard_reset(*y);
            return Err(ObserverError::EstimateReset { resets: self.stats.resets });
        }
        self.refresh_estimate(k.m.as_ref());
        self.filter_unknown_input(dt_s);
        Ok(&self.est)
    }

    /// [`Sensing::Gyros`]: y = [q, r] with the gyro gains (eq. 11 with L_i designed for that C).
    /// * Premises: u, v, w and √(v² + w²) from x̂ (they are not measured), q, r and the fins from
    ///   the measurement. The premise-error terms w(ẑ) − w(z) are then not zero: the vertex
    ///   reduction of eq. (12) is exact only for `Full`, here it is the design's approximation.
    /// * The adaptive laws are **held** (Θ̇ = 0, leakage too). While u, v, w are unmeasured the
    ///   unknown input cannot be told apart from a velocity error, and with this C the matching
    ///   condition MᵀP = FC behind the laws fails; holding keeps the estimate learned while the DVL
    ///   was locked (mostly the current, docs/observer-dvl.md) for the prediction.
    /// * Without gyro gains this predicts, as the default does.
    fn update_sensed(&mut self, y: &Vector5<f64>, sensing: Sensing, tau: &Vector3<f64>, dt_s: f64) -> Result<&Estimate, ObserverError> {
        if sensing == Sensing::Full {
            return self.update(y, tau, dt_s);
        }
        let Some(c) = self.gyros.as_ref().map(|g| g.c) else {
            self.tau_last = *tau;
            return self.predict(dt_s);
        };
        let ym = masked(y, &c);
        if let Err(e) = check_sample(&ym, tau, dt_s) {
            self.stats.rejected += 1;
            return Err(e);
        }
        self.stats.updates += 1;
        self.tau_last = *tau;
        self.est.time_s += dt_s;
        self.est.since_measurement_s = 0.0;
        let mut xz = self.state.x;
        xz[3] = ym[3];
        xz[4] = ym[4];
        if dt_s > self.params.max_dt_s {
            self.stats.reinits += 1;
            self.state.x = xz;
            self.refresh_estimate(None);
            return Ok(&self.est);
        }
        let z = ObserverModel::premises(&self.water.map_or(xz, |c| c.relative(&xz)), tau);
        let mu = self.ts.mu(&z);
        let (a, d) = self.a_d(&z, &mu);
        let water = self.water.map_or_else(Vector5::zeros, |c| c.rhs_offset(&a));
        tree_weights(&mu, &mut self.w);
        let Some(gy) = self.gyros.as_ref() else { return Ok(&self.est) };
        let l = gy.blend.eval(&mu, &self.w);
        let m = if self.m_identity { None } else { Some(self.ts.blend_m().eval(&mu, &self.w)) };
        let off = m.as_ref().map_or(self.gyros_offset, |m| m * self.gyros_offset);
        // the filtered unknown input held constant (already M-weighted), or the held laws' Θφ(x̂)
        let held = self.td_filtered.filter(|_| self.params.hold_filter_s > 0.0);
        let k = StepMatrices {
            f: a - l * c,
            g: d * tau + l * ym + off + water + held.unwrap_or_else(Vector5::zeros),
            n: Matrix5::zeros(),
            m,
            y: ym,
            tn: tau.component_div(&self.params.tau_ref),
            theta: held.is_none(),
        };
        self.integrate(&k, dt_s, false);
        if !self.state.is_finite() {
            self.stats.resets += 1;
            self.hard_reset(xz);
            return Err(ObserverError::EstimateReset { resets: self.stats.resets });
        }
        self.refresh_estimate(k.m.as_ref());
        if let Some(h) = held {
            self.est.disturbance = h;
        }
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
        let z = ObserverModel::premises(&self.water.map_or(self.state.x, |c| c.relative(&self.state.x)), &tau);
        let (f, d, l, m) = self.blend(&z);
        let a = f + l * self.ts.c; // no correction term during prediction
        let water = self.water.map_or_else(Vector5::zeros, |c| c.rhs_offset(&a));
        let m = m.unwrap_or_else(Matrix5::identity);
        let tn = tau.component_div(&self.params.tau_ref);
        let (ad, bd, ah) = self.adaptive_estimates();
        let n = (dt_s / self.params.max_substep_s).ceil().clamp(1.0, 10_000.0) as usize;
        let h = dt_s / n as f64;
        let rhs = |x: &Vector5<f64>| a * x + d * tau + water + m * (ad * x + bd * tn + ah);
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
        self.refresh_estimate(Some(&m));
        Ok(&self.est)
    }

    fn set_gyros_input_offset(&mut self, d: &Vector5<f64>) {
        if d.iter().all(|v| v.is_finite()) {
            self.gyros_offset = *d;
        }
    }

    fn set_water_current(&mut self, current: Option<WaterCurrent>) {
        self.water = current.filter(|c| c.nu_c.iter().chain(c.nu_c_dot.iter()).all(|v| v.is_finite()));
    }

    fn estimates_unknown_input(&self) -> bool {
        self.params.adaptive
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
