//! Eq. (1)–(2): the observer's 5-state model ẋ = A(x)x + D(x)τ (+ M τ_d), y = Cx,
//! x = [u, v, w, q, r] (m/s, rad/s), τ = [X_prop (N), δr (rad), δs (rad)].
//!
//! This is deliberately a **reduced** model, written from the paper's eq. (2) and fed by the same
//! vehicle file (`params/vehicles/nps_auv.toml`) as the plant. The plant (`auv-sitl`) is an
//! independent full 6-DOF model (roll, restoring forces, water-relative velocity, exact strip
//! integrals, propeller-wash corrections, actuator lags); everything this model leaves out is the
//! "unmodelled dynamics" the observer's adaptive unknown input (eq. 9) has to absorb.
//!
//! ## Interpretations (docs/paper-map.md §3)
//! * §3.1 — eq. (1) has T ẋ on the left. `A(x)`, `D(x)` returned here have **T⁻¹ folded in**, where T is
//!   the rigid-body + added-mass inertia (Fossen M = M_RB + M_A) with the roll row and column removed.
//! * §3.3 — D(x): row 1 column 3 is `X_δsδs·δs` (the paper prints δr); row 2 is the **sum**
//!   `Y_δr + Y_|r|δr|r|`; row 4 gets the stern-plane pitch moment **M_δs** in column 3 (the paper's
//!   `K_δr` in column 2 is a roll term and is dropped with roll); D ∈ R^{5×3}.
//! * Fin and drag terms scale with u|u| (u² for forward flight); the paper's constant `Y_δr` etc. are
//!   read as `Y_δr·u|u|`. The NPS derivative set has no `Y_|r|δr`, `Z_|q|δs`, `N_|r|δr`: those entries are
//!   zero here.
//! * The paper's `(J_y − J_z)q` in row 4 column 5 is the roll-equation Euler term; with p = 0 the pitch
//!   equation has none, so it is left out (it is zero for the NPS AUV anyway, I_y = I_z).
//!   `M_q|q| q` in row 4 column 4 is read as `M_q u + M_q|q||q|` (the linear `M_q` is obviously missing).
//!   `N_v|v|(v²+w²)^½`, printed in row 5 column **3**, multiplies v and is put in column **2**.
//! * Not in eq. (2), hence not here: roll p and φ, restoring forces (W, B, z_G·W·sin θ: attitude is not a
//!   state), the current (the model speaks ground-referenced velocity, docs/paper-map.md §3.2; the
//!   difference is part of the unknown input), propeller-wash ε-terms (ε = 0 at trim), X_qδs, X_wδs,
//!   X_vδr, X_rδr, fin-rate couplings.
//! * Disturbance input matrix: eq. (1)'s M is taken as T (τ_d a generalised force per unit inertia), so
//!   with T⁻¹ folded in `M_i = I₅` and τ_d is an acceleration (m/s², rad/s²). See [`ObserverModel::m`].
//!
//! ## Cross-flow drag (strip theory) in eq. (2) form
//! The plant integrates −½ρ∫C_d c(x) U(x)(v + x r) dx over the strips exactly. The observer uses
//! U(x) ≈ s + |x|·ω with s = √(v²+w²) (the premise z₆) and ω = |r| (sway/yaw) or |q| (heave/pitch);
//! expanding gives terms s·v, s·r, |r|·v, |r|·r (and the same for w, q) with constant strip integrals
//! ∫c, ∫c x, ∫c|x|, ∫c x², ∫c x|x|, ∫c|x|³. For the symmetric NPS strips the odd integrals vanish, so
//! what remains is exactly the paper's `N_|v|r s`, `N_r|r||r|` (row 5), `M_wq s`, `M_q|q||q|` (row 4),
//! and the sway/heave `Y_v|v| s`, `Z_w|w| s` that the paper does not print. The pitch integral uses
//! (w + x q) like the published NPS equations (the plant's `published` form; its default `physics` form
//! integrates (x q − w), docs/vehicle.md §4.1); for symmetric strips this only flips the sign of terms
//! that are zero, so the observer model is the same for both forms.
//!
//! ## Table: entries of eq. (2) against the NPS coefficients
//! Notation: q_k = ½ρL^k, primes are the file's nondimensional derivatives, c = h (height, sway/yaw)
//! or b (width, heave/pitch), ∫ = Σ over strips ·Δx. "raw" = before T⁻¹.
//!
//! | eq. (2) entry | paper | here (raw, × the state in that column) | from |
//! |---|---|---|---|
//! | A₁₁ | X_uu u | X_uu\|u\| | X_uu = −q₂·Cd0 (the −1 of X′_prop = Cd0(\|η\|η − 1)) |
//! | A₁₂ | X_wv v | X_vv v | q₂X′_vv |
//! | A₁₃ | X_ww w | X_ww w | q₂X′_ww |
//! | A₁₄ | (−m + X_wq)w + X_qq q | same | q₃X′_wq, q₄X′_qq, rigid −m w q |
//! | A₁₅ | (m + X_vr)v + X_rr r | same | q₃X′_vr, q₄X′_rr, rigid m v r |
//! | A₂₂ | Y_v | Y_v u + Y_v\|v\| s + Y_\|r\|v \|r\| | q₂Y′_v; −½ρC_dy∫h; −½ρC_dy∫h\|x\| |
//! | A₂₃ | Y_vw v | same | q₂Y′_vw |
//! | A₂₄ | Y_vq v | same | q₃Y′_vq |
//! | A₂₅ | −mu + Y_r + Y_wr w + Y_qr q | (−m + Y_r)u + Y_wr w + (Y_qr − m z_G)q + Y_sr s + Y_r\|r\|\|r\| | q₃Y′_r, q₃Y′_wr, q₄Y′_qr; strips ∫h x, ∫h x\|x\| (0 here) |
//! | A₃₂ | Z_wv v | Z_vv v | q₂Z′_vv |
//! | A₃₃ | Z_w | Z_w u + Z_w\|w\| s + Z_\|q\|w \|q\| | q₂Z′_w; −½ρC_dz∫b; −½ρC_dz∫b\|x\| |
//! | A₃₄ | mu + Z_q | (m + Z_q)u + m z_G q + Z_sq s + Z_q\|q\|\|q\| | q₃Z′_q, rigid; strips ∫b x, ∫b x\|x\| (0 here) |
//! | A₃₅ | Z_vr v + Z_rr r | same | q₃Z′_vr, q₄Z′_rr |
//! | A₄₂ | M_v v | M_vv v | q₃M′_vv |
//! | A₄₃ | M_w + M_w\|w\| s | M_w u + M_w\|w\| s + M_\|q\|w \|q\| | q₃M′_uw; −½ρC_dz∫b x, ∫b x\|x\| (0 here) |
//! | A₄₄ | M_q\|q\| q + M_wq s | M_q u − m z_G w + M_wq s + M_q\|q\|\|q\| | q₄M′_uq; −½ρC_dz∫b x²; −½ρC_dz∫b\|x\|³ |
//! | A₄₅ | (J_y−J_z)q + J_xy q + J_zx r + M_rr r + M_vr v | (M_vr + m z_G)v + M_rr r + I_xy q + I_xz r | q₄M′_vr, q₅M′_rr, rigid |
//! | A₅₂ | N_v | N_v u + N_v\|v\| s + N_\|r\|v \|r\| | q₃N′_v; −½ρC_dy∫h x, ∫h x\|x\| (0 here) |
//! | A₅₃ | N_vw v + N_v\|v\| s | N_vw v | q₃N′_vw (N_v\|v\| moved to A₅₂) |
//! | A₅₄ | −J_xy q − J_zx r + N_vq v | same (I_xy, I_xz) | q₄N′_vq, rigid |
//! | A₅₅ | N_r + N_wr w + N_q q + N_r\|r\|\|r\| + N_\|v\|r s | N_r u + N_wr w + N_qr q + N_\|v\|r s + N_r\|r\|\|r\| | q₄N′_r, q₄N′_wr, q₅N′_qr; −½ρC_dy∫h x²; −½ρC_dy∫h\|x\|³ |
//! | D₁₁ | a_T | 1 | X_prop in newtons (the plant maps it to shaft speed) |
//! | D₁₂ | X_δrδr δr | X_δrδr u\|u\| δr | q₂X′_drdr |
//! | D₁₃ | X_δsδs δr (typo) | X_δsδs u\|u\| δs | q₂X′_dsds |
//! | D₂₂ | Y_δr Y_\|r\|δr\|r\| (typo) | Y_δr u\|u\| | q₂Y′_dr |
//! | D₃₃ | Z_δs + Z_\|q\|δs\|q\| | Z_δs u\|u\| | q₂Z′_ds |
//! | D₄₂ | K_δr (typo) | 0 | — |
//! | D₄₃ | 0 (typo) | M_δs u\|u\| | q₃M′_ds |
//! | D₅₂ | N_δr + N_\|r\|δr\|r\| | N_δr u\|u\| | q₃N′_dr |
//!
//! Every entry is a **sum of functions of one premise each** (no products of two premises), and every
//! such function is affine in its premise except those of |q|, |r| (and u|u| in D, X_δδ u|u|δ): the
//! T-S blend of [`crate::observer::rules`] reproduces the affine ones exactly and approximates the
//! others by the chord between the premise bounds.

pub mod coefficients;

pub use coefficients::{Dimensional, ModelCoefficients, Strip, StripIntegrals};

use nalgebra::{Matrix5, SMatrix, Vector3, Vector5};

/// Premise index in z = [u, v, w, q, r, √(v²+w²), δr, δs] (eq. 3).
pub mod premise {
    pub const U: usize = 0;
    pub const V: usize = 1;
    pub const W: usize = 2;
    pub const Q: usize = 3;
    pub const R: usize = 4;
    pub const S: usize = 5;
    pub const DR: usize = 6;
    pub const DS: usize = 7;
    pub const COUNT: usize = 8;
    pub const NAMES: [&str; COUNT] = ["u", "v", "w", "q", "r", "sqrt(v2+w2)", "delta_r", "delta_s"];
}

#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    #[error("invalid vehicle coefficients: {0}")]
    Invalid(String),
    #[error("vehicle file: {0}")]
    Vehicle(String),
    #[error("the inertia matrix T (rigid body + added mass, no roll) is singular or not positive definite")]
    SingularInertia,
}

/// The observer's model, eq. (1)–(2), with T⁻¹ folded in.
#[derive(Debug, Clone)]
pub struct ObserverModel {
    coefficients: ModelCoefficients,
    dim: Dimensional,
    t: Matrix5<f64>,
    t_inv: Matrix5<f64>,
}

impl ObserverModel {
    /// Build from the vehicle file (the same file the plant reads).
    pub fn from_vehicle(vehicle: &vehicle_file::VehicleFile) -> Result<Self, ModelError> {
        Self::from_coefficients(vehicle_map::coefficients_from_vehicle(vehicle)?)
    }

    pub fn from_coefficients(coefficients: ModelCoefficients) -> Result<Self, ModelError> {
        coefficients.validate()?;
        let dim = Dimensional::from_prime(&coefficients);
        let t = inertia_matrix(&coefficients);
        if t.cholesky().is_none() {
            return Err(ModelError::SingularInertia);
        }
        let t_inv = t.try_inverse().ok_or(ModelError::SingularInertia)?;
        Ok(ObserverModel { coefficients, dim, t, t_inv })
    }

    pub fn coefficients(&self) -> &ModelCoefficients {
        &self.coefficients
    }

    pub fn dimensional(&self) -> &Dimensional {
        &self.dim
    }

    /// T: rigid-body + added-mass inertia without the roll row and column (kg, kg·m, kg·m²).
    pub fn inertia(&self) -> &Matrix5<f64> {
        &self.t
    }

    pub fn inertia_inv(&self) -> &Matrix5<f64> {
        &self.t_inv
    }

    /// Premise vector z of eq. (3) from a state and an input.
    pub fn premises(x: &Vector5<f64>, tau: &Vector3<f64>) -> [f64; 8] {
        [x[0], x[1], x[2], x[3], x[4], (x[1] * x[1] + x[2] * x[2]).sqrt(), tau[1], tau[2]]
    }

    /// A as a function of the premises, z₆ = s taken as an independent variable (T⁻¹ folded in).
    pub fn a_of_premises(&self, z: &[f64; 8]) -> Matrix5<f64> {
        self.t_inv * self.a_raw(z)
    }

    /// D as a function of the premises (T⁻¹ folded in).
    pub fn d_of_premises(&self, z: &[f64; 8]) -> SMatrix<f64, 5, 3> {
        self.t_inv * self.d_raw(z)
    }

    /// A(x) of eq. (2) with T⁻¹ folded in. A does not depend on τ.
    pub fn a(&self, x: &Vector5<f64>) -> Matrix5<f64> {
        self.a_of_premises(&Self::premises(x, &Vector3::zeros()))
    }

    /// D(x, τ) of eq. (2) with T⁻¹ folded in. It depends on τ only through the surge fin drag
    /// X_δδ u|u| δ (row 1), so D(x, τ)τ is quadratic in the fin angles as in the NPS model.
    pub fn d(&self, x: &Vector5<f64>, tau: &Vector3<f64>) -> SMatrix<f64, 5, 3> {
        self.d_of_premises(&Self::premises(x, tau))
    }

    /// ẋ = A(x)x + D(x, τ)τ (no unknown input).
    pub fn f(&self, x: &Vector5<f64>, tau: &Vector3<f64>) -> Vector5<f64> {
        let z = Self::premises(x, tau);
        self.t_inv * (self.a_raw(&z) * x + self.d_raw(&z) * tau)
    }

    /// Disturbance input matrix M of eq. (1) after T⁻¹ is folded in: I₅ (τ_d is an acceleration).
    pub fn m(&self) -> Matrix5<f64> {
        Matrix5::identity()
    }

    /// Nominal operating point x₀ = [u₀, 0, 0, 0, 0] and the trim thrust −X_uu u₀².
    pub fn trim(&self, u0_mps: f64) -> (Vector5<f64>, Vector3<f64>) {
        let x = Vector5::new(u0_mps, 0.0, 0.0, 0.0, 0.0);
        (x, Vector3::new(-self.dim.x_uu * u0_mps * u0_mps.abs(), 0.0, 0.0))
    }

    fn a_raw(&self, z: &[f64; 8]) -> Matrix5<f64> {
        let c = &self.dim;
        let (u, v, w, q, r, s) = (z[0], z[1], z[2], z[3], z[4], z[5]);
        let (ua, qa, ra) = (u.abs(), q.abs(), r.abs());
        let m = c.m;
        let mzg = m * c.z_g;
        let mut a = Matrix5::zeros();
        // surge
        a[(0, 0)] = c.x_uu * ua;
        a[(0, 1)] = c.x_vv * v;
        a[(0, 2)] = c.x_ww * w;
        a[(0, 3)] = (-m + c.x_wq) * w + c.x_qq * q;
        a[(0, 4)] = (m + c.x_vr) * v + c.x_rr * r;
        // sway
        a[(1, 1)] = c.y_v * u + c.y_s_v * s + c.y_rabs_v * ra;
        a[(1, 2)] = c.y_vw * v;
        a[(1, 3)] = c.y_vq * v;
        a[(1, 4)] = (-m + c.y_r) * u + c.y_wr * w + (c.y_qr - mzg) * q + c.y_s_r * s + c.y_rabs_r * ra;
        // heave
        a[(2, 1)] = c.z_vv * v;
        a[(2, 2)] = c.z_w * u + c.z_s_w * s + c.z_qabs_w * qa;
        a[(2, 3)] = (m + c.z_q) * u + mzg * q + c.z_s_q * s + c.z_qabs_q * qa;
        a[(2, 4)] = c.z_vr * v + c.z_rr * r;
        // pitch
        a[(3, 1)] = c.m_vv * v;
        a[(3, 2)] = c.m_w * u + c.m_s_w * s + c.m_qabs_w * qa;
        a[(3, 3)] = c.m_q * u - mzg * w + c.m_s_q * s + c.m_qabs_q * qa;
        a[(3, 4)] = (c.m_vr + mzg) * v + c.m_rr * r + c.ixy * q + c.ixz * r;
        // yaw
        a[(4, 1)] = c.n_v * u + c.n_s_v * s + c.n_rabs_v * ra;
        a[(4, 2)] = c.n_vw * v;
        a[(4, 3)] = c.n_vq * v - c.ixy * q - c.ixz * r;
        a[(4, 4)] = c.n_r * u + c.n_wr * w + c.n_qr * q + c.n_s_r * s + c.n_rabs_r * ra;
        a
    }

    fn d_raw(&self, z: &[f64; 8]) -> SMatrix<f64, 5, 3> {
        let c = &self.dim;
        let uu = z[0] * z[0].abs();
        let (dr, ds) = (z[6], z[7]);
        let mut d = SMatrix::<f64, 5, 3>::zeros();
        d[(0, 0)] = 1.0;
        d[(0, 1)] = c.x_drdr * uu * dr;
        d[(0, 2)] = c.x_dsds * uu * ds;
        d[(1, 1)] = c.y_dr * uu;
        d[(2, 2)] = c.z_ds * uu;
        d[(3, 2)] = c.m_ds * uu;
        d[(4, 1)] = c.n_dr * uu;
        d
    }
}

/// T = M_RB + M_A over [u, v, w, q, r] (Fossen), r_G = (0, 0, z_G), inertia tensor with −I_xy… off
/// the diagonal, M_A = −[prime added-mass derivatives]·½ρL^k.
fn inertia_matrix(c: &ModelCoefficients) -> Matrix5<f64> {
    let l = c.length_m;
    let hr = 0.5 * c.rho_kg_m3;
    let (q3, q4, q5) = (hr * l.powi(3), hr * l.powi(4), hr * l.powi(5));
    let m = c.mass_kg;
    let mzg = m * c.z_g_m;
    let mut t = Matrix5::zeros();
    t[(0, 0)] = m - q3 * c.x_udot;
    t[(0, 3)] = mzg;
    t[(1, 1)] = m - q3 * c.y_vdot;
    t[(1, 4)] = -q4 * c.y_rdot;
    t[(2, 2)] = m - q3 * c.z_wdot;
    t[(2, 3)] = -q4 * c.z_qdot;
    t[(3, 0)] = mzg;
    t[(3, 2)] = -q4 * c.m_wdot;
    t[(3, 3)] = c.iy_kg_m2 - q5 * c.m_qdot;
    t[(3, 4)] = -c.iyz_kg_m2;
    t[(4, 1)] = -q4 * c.n_vdot;
    t[(4, 3)] = -c.iyz_kg_m2;
    t[(4, 4)] = c.iz_kg_m2 - q5 * c.n_rdot;
    t
}

mod vehicle_map;

#[cfg(test)]
mod tests;
