//! Eq. (22)–(27): the switching law, read as Sun (2009) min-projection switching (DESIGN §3.9).
//!
//! - (22) u_com(t+1) = A_σ χ(t) does not type-check (A_i ∈ R^{n×n}). OUR reading: each strategy i
//!   has a linearised closed-loop matrix A_i for χ = [û − u_com, ŵ, q̂, r̂, θ̂] (error coordinates:
//!   speed error, and the deviations of heave, pitch rate, yaw rate and pitch from straight-and-level
//!   flight; SI units: m/s, m/s, rad/s, rad/s, rad). The switching law only picks σ; u_com itself is
//!   moved by the active strategy's increment (13) / (17) / (20).
//! - (23) A_0 = Σ w_i A_i. The paper claims A_0 is Hurwitz whenever every A_i is; that is **false in
//!   general** (see the test `hurwitz_subsystems_with_unstable_average`). We check A_0 (eigenvalues
//!   by a Schur decomposition, and independently P > 0) and refuse to build the law with a typed
//!   [`SwitchingError::AverageNotHurwitz`] when it is not: without a Hurwitz A_0, (24) has no P > 0,
//!   min_i χᵀQ_iχ < 0 is no longer guaranteed and the rule loses its meaning. The controller then
//!   fails to construct; the caller may fall back to the `pid` baseline and must say so.
//! - (24) A_0ᵀP + PA_0 = −I, solved by the Kronecker form (I⊗A_0ᵀ + A_0ᵀ⊗I)·vec P = −vec I
//!   (25×25 LU); P is symmetrised, the residual is checked (< 1e-8 relative) and P > 0 by Cholesky.
//! - (25) Q_i = A_iᵀP + PA_i. Because Σ w_i Q_i = −I, min_i χᵀQ_iχ ≤ −|χ|² < 0 for χ ≠ 0.
//! - (26) σ(t0) = argmin_i χᵀQ_iχ, ties → the lowest index.
//! - (27) stay on σ until χᵀQ_σχ > 0, then switch to the argmin. "i = 1, …, 6" after (27) is read
//!   as i = 1, 2, 3. Added: a **dwell time** — no switch until `dwell_s` has passed since the last
//!   one (time accumulated from the caller's dt) — bounds the switching rate; switches are counted.
//!
//! ## Where the A_i come from ([`LinearPlant`], [`strategy_matrices`])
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
//! are from the NPS AUV (`../shared/reference/nps-auv.md`: ½ρL^k scaling, mass 5443 kg, I_y = I_z =
//! 13 587 kg·m² plus added inertia); the lead will replace [`LinearPlant`] by the linearisation of
//! the observer model, which is why the construction is a function of that struct only.
//!
//! **Finding with these defaults** (test `own_plane_coupling_raises_own_form`): because χ_1 is the
//! speed error û − u_com, a strategy that moves u_com with its plane's rate creates speed error, and
//! the forms charge that more than they credit the ~1 % extra damping; the rule then does not pick
//! a plane's strategy for its own plane (straight and level: ties → σ = 1, lever; a scripted dive
//! stays on σ = 1). The forms differ by only a few per cent, so the choice is weakly determined:
//! the law, the Hurwitz check, P, the Q_i, the instants and the dwell time are implemented and
//! tested as specified, but the A_i need the real linearisation before σ means much.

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
    #[error("A_0 = Σ w_i A_i is not Hurwitz (largest real part of its eigenvalues {max_real_part:.4e}); (23) does not hold for these A_i and weights")]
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
    /// A matrix entry is not finite.
    #[error("a matrix A_i has a non-finite entry")]
    NonFinite,
}

/// Linear surge/heave/pitch/yaw model used to build the A_i (see the module docs for the
/// equations). Coefficients "per unit speed" multiply u [m/s]; "per u²" multiply u².
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct LinearPlant {
    /// ω_u: bandwidth of the closed speed loop, rad/s. Default 1.0: the dominant pole of the PID of
    /// [`SpeedParams`] on m_eff = 5650 kg, drag 55.4·u² at 2 m/s (s² + 1.19 s + 0.159: poles −1.04 and
    /// −0.15, the slow one nearly cancelled by the PI zero at −0.138).
    pub speed_bandwidth_rps: f64,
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
            speed_bandwidth_rps: 1.0,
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
        a[(0, 0)] = -self.speed_bandwidth_rps;
        a[(1, 1)] = self.z_w_per_m * u;
        a[(1, 2)] = self.z_q * u;
        a[(2, 1)] = self.m_w_per_m2 * u;
        a[(2, 2)] = self.m_q_per_m * u - self.m_ds_per_m2 * u2 * self.k_q_s;
        a[(2, 4)] = -self.m_theta_ps2 - self.m_ds_per_m2 * u2 * self.k_theta;
        a[(3, 3)] = self.n_r_per_m * u - self.n_dr_per_m2 * u2 * self.k_r_s;
        a[(4, 2)] = 1.0;
        a
    }

    /// ∂ṙ/∂u at a steady turn at yaw rate `r0_rps` with the rudder holding it: −n_r·r0 (the steady
    /// yaw rate for a fixed rudder grows ∝ u; the u² authority terms cancel at the trim).
    pub fn yaw_rate_speed_gain(&self, r0_rps: f64) -> f64 {
        -self.n_r_per_m * r0_rps
    }

    /// ∂q̇/∂u while pitching at `q0_rps` with the stern planes holding it: −m_q·q0, the pitch-plane
    /// analogue of [`yaw_rate_speed_gain`](Self::yaw_rate_speed_gain) (restoring moment neglected).
    pub fn pitch_rate_speed_gain(&self, q0_rps: f64) -> f64 {
        -self.m_q_per_m * q0_rps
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
    let r0_rps = (0.5 * p.m_yaw_dps).to_radians();
    let q0_rps = (p.bell_width_dps / 3f64.sqrt()).to_radians();
    let kappa_r = p.k1_mps2 * lever::slope_at_neutral_per_rps(p.m_yaw_dps).abs() * plant.command_horizon_s;
    let kappa_q = p.k2_mps2 * vertical::bell_max_slope_per_rps(p.bell_width_dps) * plant.command_horizon_s;
    let a1 = couple(plant.closed_loop(plant.u_lever_mps), 3, kappa_r, plant.yaw_rate_speed_gain(r0_rps));
    let a2 = couple(plant.closed_loop(plant.u_vertical_mps), 2, kappa_q, plant.pitch_rate_speed_gain(q0_rps));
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
    sigma: Option<usize>,
    since_switch_s: f64,
    switches: u64,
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
            sigma: None,
            since_switch_s: 0.0,
            switches: 0,
        }
    }

    /// χᵀQ_iχ for every strategy (25).
    #[inline]
    pub fn forms(&self, chi: &Vec5) -> [f64; N_STRATEGIES] {
        self.q.map(|qi| chi.dot(&(qi * chi)))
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
    /// σ(t0) by (26) (not a switch). Later, σ changes only if χᵀQ_σχ > 0, the dwell time has
    /// elapsed, and the argmin differs from σ.
    pub fn step(&mut self, chi: &Vec5, dt_s: f64) -> (usize, bool) {
        let forms = self.forms(chi);
        match self.sigma {
            None => {
                let s = Self::argmin(&forms);
                self.sigma = Some(s);
                self.since_switch_s = 0.0;
                (s, false)
            }
            Some(s) => {
                self.since_switch_s += dt_s;
                if forms[s] > 0.0 && self.since_switch_s >= self.dwell_s {
                    let next = Self::argmin(&forms);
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
mod tests {
    use super::*;

    fn diag(d: [f64; 5]) -> Mat5 {
        Mat5::from_diagonal(&Vec5::from(d))
    }

    #[test]
    fn argmin_hand_made_and_ties() {
        let q = [diag([-1.0, 0.0, 0.0, 0.0, 0.0]), diag([0.0, -1.0, 0.0, 0.0, 0.0]), diag([0.0, 0.0, -1.0, 0.0, 0.0])];
        let law = SwitchingLaw::from_q(q, 0.0);
        let chi = Vec5::from([2.0, 1.0, 0.0, 0.0, 0.0]);
        assert_eq!(law.forms(&chi), [-4.0, -1.0, 0.0]);
        assert_eq!(SwitchingLaw::argmin(&law.forms(&chi)), 0);
        assert_eq!(SwitchingLaw::argmin(&law.forms(&Vec5::from([0.0, 1.0, 3.0, 0.0, 0.0]))), 2);
        assert_eq!(SwitchingLaw::argmin(&law.forms(&Vec5::from([0.0, 1.0, 0.5, 0.0, 0.0]))), 1);
        // ties → lowest index
        assert_eq!(SwitchingLaw::argmin(&[-1.0, -1.0, -1.0]), 0);
        assert_eq!(SwitchingLaw::argmin(&[0.0, -2.0, -2.0]), 1);
        assert_eq!(SwitchingLaw::argmin(&law.forms(&Vec5::zeros())), 0);
        // NaN never wins
        assert_eq!(SwitchingLaw::argmin(&[f64::NAN, 1.0, 0.5]), 2);
    }

    #[test]
    fn switching_instants_follow_27() {
        // Q_1 negative on χ_1, positive on χ_2; Q_2 the other way round; Q_3 neutral-ish.
        let q = [diag([-1.0, 1.0, 0.0, 0.0, 0.0]), diag([1.0, -1.0, 0.0, 0.0, 0.0]), diag([0.1, 0.1, 0.0, 0.0, 0.0])];
        let mut law = SwitchingLaw::from_q(q, 0.0);
        let e = |a: f64, b: f64| Vec5::from([a, b, 0.0, 0.0, 0.0]);
        assert_eq!(law.step(&e(1.0, 0.2), 0.1), (0, false)); // σ(t0) = 1 (index 0)
        assert_eq!(law.step(&e(1.0, 0.9), 0.1), (0, false)); // χᵀQ_1χ = −0.19 < 0: stay
        assert_eq!(law.step(&e(1.0, 1.0), 0.1), (0, false)); // = 0: not > 0, stay
        assert_eq!(law.step(&e(1.0, 1.1), 0.1), (1, true)); // > 0: switch to argmin = 2
        assert_eq!(law.step(&e(0.5, 1.0), 0.1), (1, false)); // χᵀQ_2χ = −0.75: stay
        assert_eq!(law.step(&e(1.0, 0.5), 0.1), (0, true)); // χᵀQ_2χ = 0.75 > 0: back to argmin = 1
        assert_eq!(law.switches(), 2);
    }

    #[test]
    fn dwell_time_bounds_switching_rate() {
        let q = [diag([-1.0, 1.0, 0.0, 0.0, 0.0]), diag([1.0, -1.0, 0.0, 0.0, 0.0]), diag([0.5, 0.5, 0.0, 0.0, 0.0])];
        let mut fast = SwitchingLaw::from_q(q, 0.0);
        let mut slow = SwitchingLaw::from_q(q, 1.0);
        let dt = 0.05;
        let mut t = 0.0;
        let mut last_switch_t: Option<f64> = None;
        let mut min_gap = f64::INFINITY;
        for k in 0..400 {
            // χ alternates between the two cones every tick (worst case chattering)
            let chi = if k % 2 == 0 { Vec5::from([1.0, 0.2, 0.0, 0.0, 0.0]) } else { Vec5::from([0.2, 1.0, 0.0, 0.0, 0.0]) };
            fast.step(&chi, dt);
            let (_, sw) = slow.step(&chi, dt);
            t += dt;
            if sw {
                if let Some(t0) = last_switch_t {
                    min_gap = min_gap.min(t - t0);
                }
                last_switch_t = Some(t);
            }
        }
        assert_eq!(fast.switches(), 399);
        assert!(slow.switches() <= 20 && slow.switches() >= 10, "{}", slow.switches());
        assert!(min_gap >= 1.0 - 1e-9, "min gap {min_gap}");
    }

    #[test]
    fn lyapunov_residual_and_positive_p() {
        let p = SpeedParams::default();
        let a = strategy_matrices(&LinearPlant::default(), &p);
        let law = SwitchingLaw::new(a, [1.0 / 3.0; 3], 2.0).expect("default design is valid");
        println!("A0 max Re λ {:.4}, subsystems {:?}, residual {:.2e}", law.a0_max_real_eigenvalue(), law.subsystem_max_real_eigenvalues(), law.lyapunov_residual());
        assert!(law.lyapunov_residual() < 1e-12);
        let r = law.a0().transpose() * law.p() + law.p() * law.a0() + Mat5::identity();
        assert!(r.norm() < 1e-10);
        assert!((law.p() - law.p().transpose()).norm() == 0.0);
        assert!(law.p().symmetric_eigenvalues().iter().all(|l| *l > 0.0));
        // Σ w_i Q_i = −I, so the argmin form is negative for every χ ≠ 0
        let s = law.q().iter().fold(Mat5::zeros(), |acc, q| acc + q / 3.0);
        assert!((s + Mat5::identity()).norm() < 1e-10);
        let mut seed = 12345u64;
        for _ in 0..1000 {
            let chi = Vec5::from_fn(|_, _| {
                seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                ((seed >> 11) as f64 / (1u64 << 53) as f64) - 0.5
            });
            let f = law.forms(&chi);
            assert!(f[SwitchingLaw::argmin(&f)] <= -chi.norm_squared() + 1e-12);
        }
    }

    #[test]
    fn lyapunov_known_solution() {
        // A = diag(−1, −2, −0.5, −4, −1) ⇒ P = diag(1/(2·1), 1/(2·2), …)
        let a = diag([-1.0, -2.0, -0.5, -4.0, -1.0]);
        let (p, r) = solve_lyapunov(&a).expect("regular");
        let want = diag([0.5, 0.25, 1.0, 0.125, 0.5]);
        assert!((p - want).norm() < 1e-12 && r < 1e-14);
    }

    #[test]
    fn hurwitz_subsystems_with_unstable_average() {
        // A_1 = [[−1, 4], [0, −1]], A_2 = [[−1, 0], [4, −1]] (2×2 blocks, −I elsewhere), A_3 = −I:
        // every A_i has all eigenvalues at −1, but A_0 has the block [[−1, 4/3], [4/3, −1]] with
        // eigenvalue +1/3. (23)'s claim is false.
        let mut a1 = -Mat5::identity();
        a1[(0, 1)] = 4.0;
        let mut a2 = -Mat5::identity();
        a2[(1, 0)] = 4.0;
        let a3 = -Mat5::identity();
        for ai in [a1, a2, a3] {
            assert!((max_real_eigenvalue(&ai).unwrap() + 1.0).abs() < 1e-9);
        }
        match SwitchingLaw::new([a1, a2, a3], [1.0 / 3.0; 3], 1.0) {
            Err(SwitchingError::AverageNotHurwitz { max_real_part }) => assert!((max_real_part - 1.0 / 3.0).abs() < 1e-9),
            other => panic!("expected AverageNotHurwitz, got {other:?}"),
        }
        // other weights make the same subsystems fine
        assert!(SwitchingLaw::new([a1, a2, a3], [0.1, 0.1, 0.8], 1.0).is_ok());
    }

    #[test]
    fn bad_inputs_are_typed_errors() {
        let a = strategy_matrices(&LinearPlant::default(), &SpeedParams::default());
        assert_eq!(SwitchingLaw::new(a, [0.5, 0.5, 0.5], 1.0).unwrap_err(), SwitchingError::BadWeights);
        assert_eq!(SwitchingLaw::new(a, [1.0, 0.0, 0.0], -1.0).unwrap_err(), SwitchingError::BadDwell);
        let mut bad = a;
        bad[1][(2, 2)] = f64::NAN;
        assert_eq!(SwitchingLaw::new(bad, [1.0 / 3.0; 3], 1.0).unwrap_err(), SwitchingError::NonFinite);
    }

    /// Finding, kept as a test so that a new [`LinearPlant`] shows whether it changes: in the
    /// coordinates χ_1 = û − u_com, a strategy that moves u_com in response to its plane's rate
    /// also creates speed error (χ̇_1 gains κ·ẋ_j), and the Lyapunov form charges that more than it
    /// credits the small extra damping (b·κ ≈ 1 % of the yaw damping). So on a pure turn the lever
    /// form is *above* the kept form, and on a pure pitch-rate state the vertical form is above it:
    /// the min-projection rule does not pick a plane's strategy for its own plane.
    #[test]
    fn own_plane_coupling_raises_own_form() {
        let law = SwitchingLaw::new(strategy_matrices(&LinearPlant::default(), &SpeedParams::default()), [1.0 / 3.0; 3], 2.0).unwrap();
        let turn = law.forms(&Vec5::from([0.0, 0.0, 0.0, 5f64.to_radians(), 0.0]));
        assert!(turn[0] > turn[2], "{turn:?}");
        let pitch = law.forms(&Vec5::from([0.0, 0.0, -3f64.to_radians(), 0.0, 0.0]));
        assert!(pitch[1] > pitch[2], "{pitch:?}");
    }

    #[test]
    fn default_design_choices_on_typical_states() {
        let law = SwitchingLaw::new(strategy_matrices(&LinearPlant::default(), &SpeedParams::default()), [1.0 / 3.0; 3], 2.0).unwrap();
        let cases = [
            ("speed error only", [0.2, 0.0, 0.0, 0.0, 0.0]),
            ("turning 5 deg/s", [0.0, 0.0, 0.0, 5f64.to_radians(), 0.0]),
            ("turn + slow", [-0.2, 0.0, 0.0, 5f64.to_radians(), 0.0]),
            ("dive entry", [0.0, -0.1, -3f64.to_radians(), 0.0, -10f64.to_radians()]),
            ("steady dive", [0.0, 0.0, 0.0, 0.0, -25f64.to_radians()]),
            ("levelling", [0.0, 0.1, 3f64.to_radians(), 0.0, -15f64.to_radians()]),
        ];
        for (name, c) in cases {
            let f = law.forms(&Vec5::from(c));
            println!("{name:18} forms {:?} → σ = {}", f.map(|v| (v * 1e4).round() / 1e4), SwitchingLaw::argmin(&f) + 1);
        }
    }
}
