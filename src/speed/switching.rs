//! Eq. (22)–(27): the switching law, read as Sun (2009) min-projection switching (docs/paper-map.md §3.9).
//!
//! ## OUR reading (in force): the decomposition reading
//! The companion builds the law with [`closed_loop_from_model`] + [`decomposed_matrices`]
//! ([`crate::speed::SpeedController::with_closed_loop`]); `SpeedController::new` does the same
//! around the default [`LinearPlant`]'s closed loop.
//!
//! - (22) does not type-check (A_i ∈ R^{n×n}, u_com scalar). The switching system's state is
//!   χ = [û − u_com, ŵ, q̂, r̂, θ̂]; the law only picks σ, u_com is moved by the active strategy's
//!   increment (13) / (17) / (20).
//! - (23) "w_i is the weight of subsystem A_i in the whole system": the **whole system A_0 is the
//!   vehicle's linearised closed loop** (the observer model of eq. 1–2 at trim u = SPD_CRUISE with
//!   the fin loops, restoring moment and speed loop closed: [`closed_loop_from_model`]), and the
//!   subsystem of strategy i is the part of it that acts on "the states involved" in that strategy
//!   (§4.1: speed, sway, yaw; §4.2: u, w, q and θ̂; §4.3: the speed against its bound):
//!   A_i = Ã_0·Π_i / w_i ([`PLANES`], [`decomposed_matrices`]), so that (23) holds **exactly**.
//! - χ is taken in the strategies' own error scales, χ̃ = χ ./ [`chi_scale`] (speed error /
//!   `SPD_SW_ESCALE`, ŵ / ε2, q̂ / bell width, r̂ / k, θ̂ / θ bound): (24)'s −I presupposes
//!   commensurate coordinates, and SI units would let θ in rad outweigh r in rad/s by ~10.
//! - (24)–(25) unchanged: Ã_0ᵀP + PÃ_0 = −I, Q_i = A_iᵀP + PA_i. For χ̃ inside plane i the forms are
//!   exactly χ̃ᵀQ_iχ̃ = −|χ̃|²/w_i and χ̃ᵀQ_jχ̃ = 0 for j ≠ i (up to the small inter-plane coupling
//!   of A_0): **the argmin picks the strategy whose own states are most excited relative to their
//!   design scales** — the paper's remark after (27) that the minimum form "represents the maximum
//!   weight of speed control subsystem". Σ w_i Q_i = −I still gives min_i χ̃ᵀQ_iχ̃ ≤ −|χ̃|².
//! - (26) with a **tie band** `SPD_SW_TIE` (default 3 = one design scale at w = 1/3): forms within
//!   it of the minimum are "multiple minimum indicators" and go to the lowest σ. Straight and level
//!   (nothing excited) therefore gives σ = 1, the lever strategy, whose f1(|r̂| < k) > 0 accelerates
//!   — §4.1's "if AUV is sailing direct … accelerating" — until (20) keeps u_com at u_max.
//! - (27): every Q_i of this reading is negative **semi**definite (test
//!   `observer_model_closed_loop_and_q_definiteness`: eigenvalues Q_1 {−3, 0, 0, 0, 0},
//!   Q_2 {−3.0006, −3, −3, 0, +0.0006}, Q_3 {−3.0006, 0, 0, 0, +0.0006}), so the printed instant
//!   rule "leave σ when χᵀQ_σχ > 0" essentially never fires and σ(t0) would absorb. We therefore
//!   use the **min-projection rule** of Sun (2009) — σ = argmin re-evaluated at every tick — with the
//!   dwell time (`SPD_DWELL`) bounding the rate (`SPD_SW_RULE` = 1, default; 0 restores the printed
//!   (27)). Net behaviour on hand-made χ (test `decomposition_reading_selects_by_plane`): turn →
//!   lever, dive entry / steady dive / levelling → vertical, straight → lever (tie), speed lag
//!   > ~0.1 m/s dominating → kept.
//!
//! ## Rejected readings
//! 1. **Each A_i = the plant's closed loop with strategy i's f-slope closed through the speed
//!    dependence of its plane** ([`LinearPlant`], [`strategy_matrices`], below; still reachable via
//!    `SpeedController::with_plant`). Physically the most literal, but a speed change alters yaw or
//!    pitch damping by ~1 % (b·κ ≈ 0.005 against a yaw damping of ~0.8 1/s), while it creates speed
//!    error that P charges for; all three Q_i come out nearly equal and (Q_1, Q_3) negative definite
//!    (eigenvalues Q_1 −1.98 … −0.59, Q_2 −1.77 … +0.95, Q_3 −1.99 … −0.62). Under the printed (27)
//!    they absorb σ (the previous demo: σ = 3 all mission, bit-identical to the PID baseline); under
//!    min-projection the own-plane strategy is *not* picked for its own plane (test
//!    `own_plane_coupling_raises_own_form`). Replacing [`LinearPlant`] by the observer model's
//!    Jacobian is not expected to change this (not run as a separate design): at straight-and-level
//!    trim f1's |r| and f2's θ-bounds / sign(ŵ) have no linear term, and at f1's design point the
//!    coupling b = −N_r·r0 uses the same NPS derivative N_r as [`LinearPlant`] (the observer-model
//!    closed loop's yaw pole, −0.71 1/s, is within 15 % of [`LinearPlant`]'s −0.81 1/s).
//! 2. **Min-projection alone with well-built A_i of reading 1**: selects by margins of a few per
//!    cent of the forms, i.e. by sensor noise, and in the wrong planes (see 1).
//! 3. **The printed (27) with the decomposition**: absorbing (Q_i ≤ 0, above).
//!
//! What the decomposition reading gives up: the A_i are not the closed loops "under strategy i"
//! (each is singular, not Hurwitz as (23) assumes — the min-projection theory needs only A_0
//! Hurwitz), and the vehicle physics enters the forms only through the inter-plane coupling of A_0;
//! the law is in effect "σ = the strategy whose plane is most excited", written in the paper's
//! Lyapunov form. The remaining details of the machinery:
//!
//! - (23) The paper claims A_0 is Hurwitz whenever every A_i is; that is **false in
//!   general** (see the test `hurwitz_subsystems_with_unstable_average`). We check A_0 (eigenvalues
//!   by a Schur decomposition, and independently P > 0) and refuse to build the law with a typed
//!   [`SwitchingError::AverageNotHurwitz`] when it is not: without a Hurwitz A_0, (24) has no P > 0,
//!   min_i χᵀQ_iχ < 0 is no longer guaranteed and the rule loses its meaning. The controller then
//!   fails to construct; the caller may fall back to the `pid` baseline and must say so. (Under the
//!   decomposition reading a weight w_i = 0 leaves plane i out of A_0 and is refused this way.)
//! - (24) A_0ᵀP + PA_0 = −I, solved by the Kronecker form (I⊗A_0ᵀ + A_0ᵀ⊗I)·vec P = −vec I
//!   (25×25 LU); P is symmetrised, the residual is checked (< 1e-8 relative) and P > 0 by Cholesky.
//! - (26) ties → the lowest index. "i = 1, …, 6" after (27) is read as i = 1, 2, 3. The **dwell
//!   time** — no switch until `dwell_s` has passed since the last one (time accumulated from the
//!   caller's dt) — bounds the switching rate; switches are counted.
//!
//! ## Rejected reading 1 in detail: where its A_i come from ([`LinearPlant`], [`strategy_matrices`])
//! A decoupled linear model of surge, heave/pitch and yaw near straight-and-level flight, with the
//! vehicle's own pitch-hold and yaw-rate loops closed, evaluated at each strategy's nominal speed
//! (hydrodynamic damping and the Munk moment scale with u, fin authority with u²):
//!
//! ```text
//! d(û−u_com)/dt = −ω_u·(û−u_com) − du_com/dt            (PID closed loop ≈ first order)
//! ẇ = z_w·u·w + z_q·u·q
//! q̇ = m_w·u·w + m_q·u·q − m_θ·θ − m_δs·u²·(k_θ·θ + k_q·q)
//! ṙ = n_r·u·r − n_δr·u²·k_r·r
//! θ̇ = q
//! ```
//!
//! and each strategy's u_com increment linearised at its working point (lever: ∂f1/∂r at |r̂| = k,
//! where tan is smooth; vertical: the bell's steepest slope, on a dive; kept: none) and closed
//! through the speed dependence of its plane's rate (see [`strategy_matrices`]). The defaults
//! are from the NPS AUV (docs/vehicle.md: ½ρL^k scaling, mass 5443 kg, I_y = I_z = 13 587 kg·m² plus
//! added inertia). The reading in force does not take its dynamics from [`LinearPlant`]: it
//! linearises the observer model ([`closed_loop_from_model`]) and uses [`LinearPlant`] only for the
//! fin-loop gains, the restoring pitch stiffness and the speed-loop bandwidth it closes around it.
//!
//! **Finding with these defaults** (test `own_plane_coupling_raises_own_form`): because χ_1 is the
//! speed error û − u_com, a strategy that moves u_com with its plane's rate creates speed error, and
//! the forms charge that more than they credit the ~1 % extra damping; the rule then does not pick
//! a plane's strategy for its own plane (straight and level: ties → σ = 1, lever; a scripted dive
//! stays on σ = 1). The forms differ by only a few per cent, so the choice is weakly determined:
//! the law, the Hurwitz check, P, the Q_i, the instants and the dwell time are implemented and
//! tested as specified, but σ means little with these A_i — hence the decomposition reading above.

use nalgebra::{DMatrix, DVector, SMatrix, SVector, Schur};

use super::{SpeedParams, lever, vertical};

/// 5×5 matrix of the switching system.
pub type Mat5 = SMatrix<f64, 5, 5>;
/// χ = [û − u_com, ŵ, q̂, r̂, θ̂].
pub type Vec5 = SVector<f64, 5>;

/// Number of switched strategies (lever plane, vertical plane, speed kept).
pub const N_STRATEGIES: usize = 3;

/// Errors of the switching-law construction.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SwitchingError {
    /// A_0 = Σ w_i A_i has an eigenvalue with non-negative real part.
    #[error(
        "A_0 = Σ w_i A_i is not Hurwitz (largest real part of its eigenvalues {max_real_part:.4e}); (23) does not hold for these A_i and weights"
    )]
    AverageNotHurwitz {
        /// Largest real part of the eigenvalues of A_0.
        max_real_part: f64,
    },
    /// The Schur decomposition did not converge.
    #[error("eigenvalues of A_0 did not converge")]
    EigenvaluesFailed,
    /// The Lyapunov equation (24) is singular (some λ_i + λ_j = 0).
    #[error("Lyapunov equation (24) is singular")]
    LyapunovSingular,
    /// The solution of (24) is not positive definite.
    #[error("solution P of (24) is not positive definite")]
    LyapunovNotPositive,
    /// The residual of (24) is too large.
    #[error("residual of (24) too large: {0:.3e}")]
    LyapunovResidual(f64),
    /// Weights not finite, negative, or not summing to one.
    #[error("switching weights must be finite, ≥ 0 and sum to 1")]
    BadWeights,
    /// Dwell time negative or not finite.
    #[error("dwell time must be finite and ≥ 0")]
    BadDwell,
    /// A matrix entry (or a χ scale) is not finite.
    #[error("a matrix A_i or a scale of χ has a non-finite (or non-positive scale) entry")]
    NonFinite,
    /// Tie band negative or not finite.
    #[error("tie band must be finite and ≥ 0")]
    BadTie,
}

/// Linear surge/heave/pitch/yaw model used to build the A_i (see the module docs for the
/// equations). Coefficients "per unit speed" multiply u [m/s]; "per u²" multiply u².
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct LinearPlant {
    /// ω_u: bandwidth of the closed speed loop, rad/s. Default 1.0: the dominant pole of the PID of
    /// [`SpeedParams`] on m_eff = 5650 kg, drag 55.4·u² at 2 m/s (s² + 1.19 s + 0.159: poles −1.04 and
    /// −0.15, the slow one nearly cancelled by the PI zero at −0.138).
    pub speed_bandwidth_radps: f64,
    /// z_w: ẇ per (u·w), 1/m. Default −0.182 = Z_w′·½ρL² / (m − Z_ẇ) = −0.3·14 396 / 23 755.
    pub z_w_per_m: f64,
    /// z_q: ẇ per (u·q), dimensionless. Default −0.2205 = (Z_q′·½ρL³ + m) / (m − Z_ẇ).
    pub z_q: f64,
    /// m_w: q̇ per (u·w), 1/m². Default +0.1525 = M_uw′·½ρL³ / (I_y − M_q̇) (Munk moment, destabilising).
    pub m_w_per_m2: f64,
    /// m_q: q̇ per (u·q), 1/m. Default −0.5497 = M_uq′·½ρL⁴ / (I_y − M_q̇) = −27 498 / 50 022.
    pub m_q_per_m: f64,
    /// m_θ: restoring pitch stiffness BG·W / (I_y − M_q̇), 1/s². Default 0.0651 = 0.061·53 400 / 50 022.
    pub m_theta_ps2: f64,
    /// m_δs: stern-plane pitch authority per u², 1/m² (per rad). Default 0.0625 = 0.041·½ρL³ / 50 022.
    pub m_ds_per_m2: f64,
    /// n_r: ṙ per (u·r), 1/m. Default −0.310 = N_r′·½ρL⁴ / (I_z − N_ṙ) = −6470 / 20 874.
    pub n_r_per_m: f64,
    /// n_δr: rudder yaw authority per u², 1/m². Default 0.0475 = 0.013·½ρL³ / 20 874.
    pub n_dr_per_m2: f64,
    /// k_θ: the vehicle's pitch-hold gain, rad of stern plane per rad of pitch error. Default 1.0.
    pub k_theta: f64,
    /// k_q: the vehicle's pitch-rate damping gain, rad per rad/s. Default 1.5 s.
    pub k_q_s: f64,
    /// k_r: the vehicle's yaw-rate damping gain, rad of rudder per rad/s. Default 1.0 s.
    pub k_r_s: f64,
    /// Speed at which the lever-plane A_1 is linearised, m/s. Default 2.0 (SPD_CRUISE). With
    /// different speeds per strategy the fastest one dominates every direction of χ (damping grows
    /// with u), so the defaults use one speed and let the strategies differ by their feedback only.
    pub u_lever_mps: f64,
    /// Speed at which the vertical-plane A_2 is linearised, m/s. Default 2.0.
    pub u_vertical_mps: f64,
    /// Speed at which the speed-kept A_3 is linearised, m/s. Default 2.0.
    pub u_kept_mps: f64,
    /// Horizon over which the integrating u_com increments are turned into a static gain κ, s.
    /// Default 5 s (a few speed-loop time constants; u_com moves ≤ 0.25 m/s in that time).
    pub command_horizon_s: f64,
}

impl Default for LinearPlant {
    fn default() -> Self {
        Self {
            speed_bandwidth_radps: 1.0,
            z_w_per_m: -0.182,
            z_q: -0.2205,
            m_w_per_m2: 0.1525,
            m_q_per_m: -0.5497,
            m_theta_ps2: 0.0651,
            m_ds_per_m2: 0.0625,
            n_r_per_m: -0.310,
            n_dr_per_m2: 0.0475,
            k_theta: 1.0,
            k_q_s: 1.5,
            k_r_s: 1.0,
            u_lever_mps: 2.0,
            u_vertical_mps: 2.0,
            u_kept_mps: 2.0,
            command_horizon_s: 5.0,
        }
    }
}

impl LinearPlant {
    /// Closed-loop matrix of the plant at speed `u_mps`, without any strategy coupling.
    pub fn closed_loop(&self, u_mps: f64) -> Mat5 {
        let u = u_mps;
        let u2 = u * u;
        let mut a = Mat5::zeros();
        a[(0, 0)] = -self.speed_bandwidth_radps;
        a[(1, 1)] = self.z_w_per_m * u;
        a[(1, 2)] = self.z_q * u;
        a[(2, 1)] = self.m_w_per_m2 * u;
        a[(2, 2)] = self.m_q_per_m * u - self.m_ds_per_m2 * u2 * self.k_q_s;
        a[(2, 4)] = -self.m_theta_ps2 - self.m_ds_per_m2 * u2 * self.k_theta;
        a[(3, 3)] = self.n_r_per_m * u - self.n_dr_per_m2 * u2 * self.k_r_s;
        a[(4, 2)] = 1.0;
        a
    }

    /// ∂ṙ/∂u at a steady turn at yaw rate `r0_radps` with the rudder holding it: −n_r·r0 (the steady
    /// yaw rate for a fixed rudder grows ∝ u; the u² authority terms cancel at the trim).
    pub fn yaw_rate_speed_gain(&self, r0_radps: f64) -> f64 {
        -self.n_r_per_m * r0_radps
    }

    /// ∂q̇/∂u while pitching at `q0_radps` with the stern planes holding it: −m_q·q0, the pitch-plane
    /// analogue of [`yaw_rate_speed_gain`](Self::yaw_rate_speed_gain) (restoring moment neglected).
    pub fn pitch_rate_speed_gain(&self, q0_radps: f64) -> f64 {
        -self.m_q_per_m * q0_radps
    }
}

/// A_1 (lever plane), A_2 (vertical plane), A_3 (speed kept) from the plant and the strategy gains.
///
/// Each strategy's command is linearised quasi-statically at its working point: the increment
/// k·f integrates, and over the horizon `command_horizon_s` it moves u_com by
/// δu_com ≈ −κ·x_j with κ = k·|∂f/∂x_j|·horizon (lever: x_j = r̂, slope of f1 at |r̂| = k;
/// vertical: x_j = q̂, steepest slope of the bell, sign of a dive: accelerate while pitching down,
/// decelerate while levelling off; kept: κ = 0). The physical speed deviation is then
/// δu = χ_1 + δu_com = χ_1 − κ·x_j, and it feeds the plane's rate through ∂ẋ_j/∂u
/// ([`LinearPlant::yaw_rate_speed_gain`], [`LinearPlant::pitch_rate_speed_gain`]); the speed-error
/// row becomes χ̇_1 = −ω_u·χ_1 + κ·ẋ_j.
pub fn strategy_matrices(plant: &LinearPlant, p: &SpeedParams) -> [Mat5; N_STRATEGIES] {
    let r0_radps = (0.5 * p.m_yaw_dps).to_radians();
    let q0_radps = (p.bell_width_dps / 3f64.sqrt()).to_radians();
    let kappa_r = p.k1_mps2 * lever::slope_at_neutral_per_radps(p.m_yaw_dps).abs() * plant.command_horizon_s;
    let kappa_q = p.k2_mps2 * vertical::bell_max_slope_per_radps(p.bell_width_dps) * plant.command_horizon_s;
    let a1 = couple(plant.closed_loop(plant.u_lever_mps), 3, kappa_r, plant.yaw_rate_speed_gain(r0_radps));
    let a2 = couple(plant.closed_loop(plant.u_vertical_mps), 2, kappa_q, plant.pitch_rate_speed_gain(q0_radps));
    let a3 = plant.closed_loop(plant.u_kept_mps);
    [a1, a2, a3]
}

/// Closes the loop x_j → δu_com = −κ·x_j → δu → ẋ_j (gain `b_j` = ∂ẋ_j/∂u) in the coordinates
/// χ = [û − u_com, …]: see [`strategy_matrices`].
fn couple(mut a: Mat5, j: usize, kappa: f64, b_j: f64) -> Mat5 {
    a[(j, 0)] += b_j;
    a[(j, j)] -= b_j * kappa;
    let omega_u = -a[(0, 0)];
    let row_j = a.row(j).into_owned();
    a.set_row(0, &(row_j * kappa));
    a[(0, 0)] -= omega_u;
    a
}

/// The planes of χ = [û − u_com, ŵ, q̂, r̂, θ̂] each strategy is driven by (§4.1–4.3, "the states
/// involved"): lever plane → r̂ (f1 depends on r̂ only, docs/paper-map.md §3.7; v̂ is not in χ),
/// vertical plane → ŵ, q̂, θ̂ (f2), speed kept → the speed error (21). They partition χ.
pub const PLANES: [[bool; 5]; N_STRATEGIES] =
    [[false, false, false, true, false], [false, true, true, false, true], [true, false, false, false, false]];

/// The scale of each χ component, from the strategies' own design constants (the "error
/// coordinates relative to each strategy's target" of the decomposition reading): speed error
/// `SPD_SW_ESCALE`; ŵ: ε2 (|ŵ| > ε2 is (18)'s "manoeuvring vertically"); q̂: the bell width of (18);
/// r̂: k = m/2 (where f1 changes sign, (14)); θ̂: the larger pitch bound |θ_min|, θ_max. SI units
/// (m/s, m/s, rad/s, rad/s, rad).
pub fn chi_scale(p: &SpeedParams) -> Vec5 {
    Vec5::from([
        p.sw_e_scale_mps,
        p.eps2_mps.max(1e-3),
        p.bell_width_dps.to_radians(),
        (0.5 * p.m_yaw_dps).to_radians(),
        p.theta_min_deg.abs().max(p.theta_max_deg).max(1.0).to_radians(),
    ])
}

/// The decomposition reading of (22)–(23) (module docs): A_i = Ã_0·Π_i / w_i, with Ã_0 = S⁻¹A_0S
/// the closed loop `a0_si` (SI χ coordinates) in the scaled coordinates χ̃ = S⁻¹χ, S = diag(`scale`),
/// and Π_i the projector on strategy i's plane ([`PLANES`]). Then Σ w_i A_i = Ã_0 exactly, and for χ̃
/// inside plane i, χ̃ᵀQ_iχ̃ = −|χ̃|²/w_i while the other strategies' forms are 0 (up to the
/// inter-plane coupling of A_0). A strategy with w_i = 0 gets A_i = Ã_0·Π_i: it drops out of A_0,
/// which is then singular, and [`SwitchingLaw::new`] refuses it (A_0 not Hurwitz).
pub fn decomposed_matrices(a0_si: &Mat5, scale: &Vec5, weights: [f64; N_STRATEGIES]) -> [Mat5; N_STRATEGIES] {
    let s = Mat5::from_diagonal(scale);
    let s_inv = Mat5::from_diagonal(&scale.map(|x| 1.0 / x));
    let a0 = s_inv * a0_si * s;
    std::array::from_fn(|i| {
        let pi = Mat5::from_diagonal(&Vec5::from_fn(|k, _| if PLANES[i][k] { 1.0 } else { 0.0 }));
        let w = if weights[i] > 0.0 { weights[i] } else { 1.0 };
        a0 * pi / w
    })
}

/// The closed loop near straight and level flight at `u0_mps`, in the SI coordinates of χ, from
/// the observer's model (eq. 1–2, [`crate::model::ObserverModel`]): the Jacobian of ẋ = A(x)x + D(x)τ
/// at [`ObserverModel::trim`](crate::model::ObserverModel::trim) (central differences), closed with
/// what that model does not contain and the SITL vehicle has: the fin loops δs = −s·(k_θθ + k_q q),
/// δr = −s·k_r r (gains of `plant`, the sign s of each fin's moment taken from D so that the loops
/// stabilise), the restoring pitch stiffness m_θ of `plant` (the model has no restoring forces),
/// θ̇ = q, and the speed loop χ̇_1 = −ω_u χ_1 (the PID, `plant.speed_bandwidth_radps`, replaces the
/// model's surge row on the diagonal). Sway v is not in χ; it is eliminated quasi-statically
/// (v̇ = 0, a Schur complement).
pub fn closed_loop_from_model(model: &crate::model::ObserverModel, plant: &LinearPlant, u0_mps: f64) -> Mat5 {
    use nalgebra::Matrix6;
    let (x0, tau0) = model.trim(u0_mps);
    let h = 1e-6;
    let mut jx = nalgebra::Matrix5::<f64>::zeros();
    for k in 0..5 {
        let mut xp = x0;
        let mut xm = x0;
        xp[k] += h;
        xm[k] -= h;
        jx.set_column(k, &((model.f(&xp, &tau0) - model.f(&xm, &tau0)) / (2.0 * h)));
    }
    let mut jt = SMatrix::<f64, 5, 3>::zeros();
    for k in 0..3 {
        let mut tp = tau0;
        let mut tm = tau0;
        tp[k] += h;
        tm[k] -= h;
        jt.set_column(k, &((model.f(&x0, &tp) - model.f(&x0, &tm)) / (2.0 * h)));
    }
    // fin loops: pitch moment of δs (row q = 3, column 2), yaw moment of δr (row r = 4, column 1)
    let s_s = jt[(3, 2)].signum();
    let s_r = jt[(4, 1)].signum();
    // 6-state closed loop over z = [u, v, w, q, r, θ]
    let mut m = Matrix6::<f64>::zeros();
    for i in 0..5 {
        for j in 0..5 {
            m[(i, j)] = jx[(i, j)];
        }
    }
    for i in 0..5 {
        m[(i, 3)] += jt[(i, 2)] * (-s_s * plant.k_q_s);
        m[(i, 5)] += jt[(i, 2)] * (-s_s * plant.k_theta);
        m[(i, 4)] += jt[(i, 1)] * (-s_r * plant.k_r_s);
    }
    m[(3, 5)] -= plant.m_theta_ps2;
    m[(5, 3)] = 1.0;
    m[(0, 0)] = -plant.speed_bandwidth_radps;
    // eliminate v (index 1): A = M_oo − M_ov·M_vo / M_vv
    let keep = [0usize, 2, 3, 4, 5];
    let mvv = m[(1, 1)];
    Mat5::from_fn(|i, j| {
        let (a, b) = (keep[i], keep[j]);
        if mvv.abs() > 1e-12 { m[(a, b)] - m[(a, 1)] * m[(1, b)] / mvv } else { m[(a, b)] }
    })
}

/// Largest real part of the eigenvalues of `a` (Schur decomposition with an iteration bound).
pub fn max_real_eigenvalue(a: &Mat5) -> Result<f64, SwitchingError> {
    let schur = Schur::try_new(*a, 1e-12, 10_000).ok_or(SwitchingError::EigenvaluesFailed)?;
    Ok(schur.complex_eigenvalues().iter().map(|z| z.re).fold(f64::NEG_INFINITY, f64::max))
}

/// Solves A_0ᵀP + PA_0 = −I (24). Returns P (symmetrised) and the relative residual
/// ‖A_0ᵀP + PA_0 + I‖_F / ‖I‖_F.
pub fn solve_lyapunov(a0: &Mat5) -> Result<(Mat5, f64), SwitchingError> {
    let at = a0.transpose();
    let at_d = DMatrix::from_iterator(5, 5, at.iter().copied());
    let eye = DMatrix::<f64>::identity(5, 5);
    // column-major vec: vec(AᵀP) = (I ⊗ Aᵀ) vec P, vec(P A) = (Aᵀ ⊗ I) vec P
    let k = eye.kronecker(&at_d) + at_d.kronecker(&eye);
    let rhs = DVector::from_iterator(25, Mat5::identity().iter().map(|x| -x));
    let x = k.lu().solve(&rhs).ok_or(SwitchingError::LyapunovSingular)?;
    if x.iter().any(|v| !v.is_finite()) {
        return Err(SwitchingError::LyapunovSingular);
    }
    let p_raw = Mat5::from_iterator(x.iter().copied());
    let p = (p_raw + p_raw.transpose()) * 0.5;
    let r = at * p + p * a0 + Mat5::identity();
    let residual = r.norm() / Mat5::identity().norm();
    Ok((p, residual))
}

/// Relative residual bound accepted for (24).
pub const LYAPUNOV_RESIDUAL_MAX: f64 = 1e-8;

/// The min-projection switching law with dwell time.
#[derive(Debug, Clone)]
pub struct SwitchingLaw {
    a: [Mat5; N_STRATEGIES],
    a0: Mat5,
    p: Mat5,
    q: [Mat5; N_STRATEGIES],
    residual: f64,
    a0_max_real: f64,
    subsystem_max_real: [f64; N_STRATEGIES],
    dwell_s: f64,
    rule: SwitchRule,
    tie: f64,
    scale: Vec5,
    sigma: Option<usize>,
    since_switch_s: f64,
    switches: u64,
}

/// When σ may change ((27) or the min-projection rule; see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub enum SwitchRule {
    /// (27) as printed: leave σ only when χᵀQ_σχ > 0, then take the argmin (26).
    #[default]
    FirstPositive,
    /// Sun (2009) min-projection: σ = argmin_i χᵀQ_iχ re-evaluated at every tick (subject to the
    /// dwell time).
    MinProjection,
}

impl SwitchRule {
    /// 0 → [`FirstPositive`](Self::FirstPositive), anything ≥ 0.5 → [`MinProjection`](Self::MinProjection)
    /// (the `SPD_SW_RULE` parameter).
    pub fn from_param(v: f64) -> Self {
        if v >= 0.5 { SwitchRule::MinProjection } else { SwitchRule::FirstPositive }
    }
}

impl SwitchingLaw {
    /// Builds the law from A_i and weights: checks the weights, A_0 Hurwitz, solves (24), checks
    /// the residual and P > 0, forms the Q_i of (25).
    pub fn new(a: [Mat5; N_STRATEGIES], weights: [f64; N_STRATEGIES], dwell_s: f64) -> Result<Self, SwitchingError> {
        if weights.iter().any(|w| !w.is_finite() || *w < 0.0) || (weights.iter().sum::<f64>() - 1.0).abs() > 1e-9 {
            return Err(SwitchingError::BadWeights);
        }
        if !dwell_s.is_finite() || dwell_s < 0.0 {
            return Err(SwitchingError::BadDwell);
        }
        if a.iter().any(|m| m.iter().any(|v| !v.is_finite())) {
            return Err(SwitchingError::NonFinite);
        }
        let a0 = a.iter().zip(weights).fold(Mat5::zeros(), |acc, (ai, wi)| acc + ai * wi);
        let a0_max_real = max_real_eigenvalue(&a0)?;
        if a0_max_real >= 0.0 {
            return Err(SwitchingError::AverageNotHurwitz { max_real_part: a0_max_real });
        }
        let (p, residual) = solve_lyapunov(&a0)?;
        if residual > LYAPUNOV_RESIDUAL_MAX {
            return Err(SwitchingError::LyapunovResidual(residual));
        }
        if p.cholesky().is_none() {
            return Err(SwitchingError::LyapunovNotPositive);
        }
        let q = a.map(|ai| ai.transpose() * p + p * ai);
        let mut subsystem_max_real = [0.0; N_STRATEGIES];
        for (s, ai) in subsystem_max_real.iter_mut().zip(a.iter()) {
            *s = max_real_eigenvalue(ai)?;
        }
        Ok(Self {
            a,
            a0,
            p,
            q,
            residual,
            a0_max_real,
            subsystem_max_real,
            dwell_s,
            rule: SwitchRule::FirstPositive,
            tie: 0.0,
            scale: Vec5::repeat(1.0),
            sigma: None,
            since_switch_s: 0.0,
            switches: 0,
        })
    }

    /// A law from given Q_i directly (hand-made test cases; P, A_i are left at zero).
    pub fn from_q(q: [Mat5; N_STRATEGIES], dwell_s: f64) -> Self {
        Self {
            a: [Mat5::zeros(); N_STRATEGIES],
            a0: Mat5::zeros(),
            p: Mat5::zeros(),
            q,
            residual: 0.0,
            a0_max_real: f64::NAN,
            subsystem_max_real: [f64::NAN; N_STRATEGIES],
            dwell_s,
            rule: SwitchRule::FirstPositive,
            tie: 0.0,
            scale: Vec5::repeat(1.0),
            sigma: None,
            since_switch_s: 0.0,
            switches: 0,
        }
    }

    /// The rule for the switching instants and the tie band: forms within `tie` of the minimum
    /// count as equal, and equal forms go to the lowest index ((26): "if there are multiple minimum
    /// indicators, then it is the minimum number of subsystem"). `tie` = 0 is the exact argmin.
    pub fn with_rule(mut self, rule: SwitchRule, tie: f64) -> Result<Self, SwitchingError> {
        if !tie.is_finite() || tie < 0.0 {
            return Err(SwitchingError::BadTie);
        }
        self.rule = rule;
        self.tie = tie;
        Ok(self)
    }

    /// Forms are evaluated on χ̃ = χ ./ `scale` (the A_i are then in those coordinates; see
    /// [`decomposed_matrices`]). Every entry must be finite and > 0.
    pub fn with_scale(mut self, scale: Vec5) -> Result<Self, SwitchingError> {
        if scale.iter().any(|s| !s.is_finite() || *s <= 0.0) {
            return Err(SwitchingError::NonFinite);
        }
        self.scale = scale;
        Ok(self)
    }

    /// The rule in force.
    pub fn rule(&self) -> SwitchRule {
        self.rule
    }
    /// The tie band of the argmin.
    pub fn tie(&self) -> f64 {
        self.tie
    }
    /// The scale of χ (χ̃ = χ ./ scale).
    pub fn scale(&self) -> &Vec5 {
        &self.scale
    }

    /// χ̃ᵀQ_iχ̃ for every strategy (25), χ̃ = χ ./ scale (scale = 1 unless [`with_scale`](Self::with_scale)).
    #[inline]
    pub fn forms(&self, chi: &Vec5) -> [f64; N_STRATEGIES] {
        let c = chi.component_div(&self.scale);
        self.q.map(|qi| c.dot(&(qi * c)))
    }

    /// argmin with a tie band: the lowest index whose form is within `tie` of the minimum.
    #[inline]
    pub fn argmin_tie(forms: &[f64; N_STRATEGIES], tie: f64) -> usize {
        let best = Self::argmin(forms);
        let m = forms[best];
        (0..N_STRATEGIES).find(|&i| forms[i] <= m + tie).unwrap_or(best)
    }

    /// argmin of (26); ties go to the lowest index. NaN forms never win.
    #[inline]
    pub fn argmin(forms: &[f64; N_STRATEGIES]) -> usize {
        let mut best = 0;
        for i in 1..N_STRATEGIES {
            if forms[i] < forms[best] || (forms[best].is_nan() && !forms[i].is_nan()) {
                best = i;
            }
        }
        best
    }

    /// One step of (26)/(27) with the dwell time: returns (σ, switched). The first call picks
    /// σ(t0) by (26) (not a switch). Later, σ changes only if the dwell time has elapsed, the
    /// argmin (with the tie band) differs from σ, and — under [`SwitchRule::FirstPositive`] —
    /// χᵀQ_σχ > 0.
    pub fn step(&mut self, chi: &Vec5, dt_s: f64) -> (usize, bool) {
        let forms = self.forms(chi);
        match self.sigma {
            None => {
                let s = Self::argmin_tie(&forms, self.tie);
                self.sigma = Some(s);
                self.since_switch_s = 0.0;
                (s, false)
            }
            Some(s) => {
                self.since_switch_s += dt_s;
                let instant = match self.rule {
                    SwitchRule::FirstPositive => forms[s] > 0.0,
                    SwitchRule::MinProjection => true,
                };
                if instant && self.since_switch_s >= self.dwell_s {
                    let next = Self::argmin_tie(&forms, self.tie);
                    if next != s {
                        self.sigma = Some(next);
                        self.since_switch_s = 0.0;
                        self.switches += 1;
                        return (next, true);
                    }
                }
                (s, false)
            }
        }
    }

    /// Active σ (None before the first step).
    pub fn sigma(&self) -> Option<usize> {
        self.sigma
    }
    /// Number of switches so far (the initial choice σ(t0) is not counted).
    pub fn switches(&self) -> u64 {
        self.switches
    }
    /// P of (24).
    pub fn p(&self) -> &Mat5 {
        &self.p
    }
    /// Q_i of (25).
    pub fn q(&self) -> &[Mat5; N_STRATEGIES] {
        &self.q
    }
    /// A_i.
    pub fn a(&self) -> &[Mat5; N_STRATEGIES] {
        &self.a
    }
    /// A_0 of (23).
    pub fn a0(&self) -> &Mat5 {
        &self.a0
    }
    /// Relative residual of (24).
    pub fn lyapunov_residual(&self) -> f64 {
        self.residual
    }
    /// Largest real part of the eigenvalues of A_0 (< 0).
    pub fn a0_max_real_eigenvalue(&self) -> f64 {
        self.a0_max_real
    }
    /// Largest real part of the eigenvalues of each A_i (reported; not required to be < 0 by the
    /// min-projection rule, only A_0 is).
    pub fn subsystem_max_real_eigenvalues(&self) -> [f64; N_STRATEGIES] {
        self.subsystem_max_real
    }
    /// Forget σ (next step re-initialises by (26)); keeps the switch count.
    pub fn reset(&mut self) {
        self.sigma = None;
        self.since_switch_s = 0.0;
    }
}

#[cfg(test)]
#[path = "switching_tests.rs"]
mod tests;
