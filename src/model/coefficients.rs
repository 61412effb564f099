//! Inputs of the observer's model: the vehicle's physical constants and the nondimensional
//! (prime-system) hydrodynamic derivatives of Healey & Lienard (1993), as read from the vehicle file,
//! and their dimensional form (scaled by ½ρL^k) used in eq. (2).
//!
//! Only the derivatives that eq. (2) uses are kept here; the plant (`auv-sitl`) reads the full set
//! from the same file and is written independently.

use super::ModelError;

/// One cross-flow strip: station `x_m` along the body, lateral height `height_m` (sway/yaw drag),
/// vertical width `width_m` (heave/pitch drag) and length `dx_m`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Strip {
    pub x_m: f64,
    pub height_m: f64,
    pub width_m: f64,
    pub dx_m: f64,
}

/// Physical constants and nondimensional derivatives the observer's model needs.
/// Field names follow the NPS AUV tables: `x_vv` is X'_vv, `m_uw` is M'_uw, and so on.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelCoefficients {
    pub rho_kg_m3: f64,
    pub length_m: f64,
    pub mass_kg: f64,
    /// z coordinate of the centre of gravity (body frame, down positive); x_G = y_G = 0 is assumed.
    pub z_g_m: f64,
    pub iy_kg_m2: f64,
    pub iz_kg_m2: f64,
    pub ixy_kg_m2: f64,
    pub iyz_kg_m2: f64,
    pub ixz_kg_m2: f64,
    /// Cross-flow drag coefficients and strips.
    pub cdy: f64,
    pub cdz: f64,
    pub strips: Vec<Strip>,
    /// Propulsion: X'_prop = Cd0(|η|η − 1); the "−1" part is the hull drag X_uu (docs/vehicle.md §2).
    pub cd0: f64,
    // added mass (prime)
    pub x_udot: f64,
    pub y_vdot: f64,
    pub y_rdot: f64,
    pub z_wdot: f64,
    pub z_qdot: f64,
    pub m_wdot: f64,
    pub m_qdot: f64,
    pub n_vdot: f64,
    pub n_rdot: f64,
    // surge
    pub x_vv: f64,
    pub x_ww: f64,
    pub x_qq: f64,
    pub x_rr: f64,
    pub x_wq: f64,
    pub x_vr: f64,
    pub x_drdr: f64,
    pub x_dsds: f64,
    // sway
    pub y_v: f64,
    pub y_r: f64,
    pub y_vq: f64,
    pub y_vw: f64,
    pub y_wr: f64,
    pub y_qr: f64,
    pub y_dr: f64,
    // heave
    pub z_w: f64,
    pub z_q: f64,
    pub z_vv: f64,
    pub z_vr: f64,
    pub z_rr: f64,
    pub z_ds: f64,
    // pitch
    pub m_uw: f64,
    pub m_uq: f64,
    pub m_vv: f64,
    pub m_vr: f64,
    pub m_rr: f64,
    pub m_ds: f64,
    // yaw
    pub n_v: f64,
    pub n_r: f64,
    pub n_vq: f64,
    pub n_vw: f64,
    pub n_wr: f64,
    pub n_qr: f64,
    pub n_dr: f64,
}

impl ModelCoefficients {
    /// The NPS AUV of Healey & Lienard (1993), values as published (docs/vehicle.md §2; the vehicle file
    /// carries them with their sources).
    /// Used by the unit tests (which do not depend on the vehicle file being present) and as a
    /// cross-check of the file.
    pub fn nps_auv_reference() -> Self {
        let length_m = 5.3;
        let dx = length_m / 10.0;
        let strips = (0..11).map(|i| Strip { x_m: -length_m / 2.0 + i as f64 * dx, height_m: 0.53, width_m: 0.53, dx_m: dx }).collect();
        ModelCoefficients {
            rho_kg_m3: 1025.0,
            length_m,
            mass_kg: 53_400.0 / 9.81,
            z_g_m: 0.061,
            iy_kg_m2: 13_587.0,
            iz_kg_m2: 13_587.0,
            ixy_kg_m2: -13.58,
            iyz_kg_m2: -13.58,
            ixz_kg_m2: -13.58,
            cdy: 0.5,
            cdz: 0.6,
            strips,
            cd0: 0.00385,
            x_udot: -7.6e-3,
            y_vdot: -5.5e-2,
            y_rdot: 1.2e-3,
            z_wdot: -2.4e-1,
            z_qdot: -6.8e-3,
            m_wdot: -6.8e-3,
            m_qdot: -1.7e-2,
            n_vdot: 1.2e-3,
            n_rdot: -3.4e-3,
            x_vv: 5.3e-2,
            x_ww: 1.7e-1,
            x_qq: -1.5e-2,
            x_rr: 4.0e-3,
            x_wq: -2.0e-1,
            x_vr: 2.0e-2,
            x_drdr: -1.0e-2,
            x_dsds: -1.0e-2,
            y_v: -1.0e-1,
            y_r: 3.0e-2,
            y_vq: 2.4e-2,
            y_vw: 6.8e-2,
            y_wr: -1.9e-2,
            y_qr: -6.5e-3,
            y_dr: 2.7e-2,
            z_w: -3.0e-1,
            z_q: -1.4e-1,
            z_vv: -6.8e-2,
            z_vr: 4.5e-2,
            z_rr: -7.4e-3,
            z_ds: -7.3e-2,
            m_uw: 1.0e-1,
            m_uq: -6.8e-2,
            m_vv: -2.6e-2,
            m_vr: 1.7e-2,
            m_rr: 2.9e-3,
            m_ds: -4.1e-2,
            n_v: -7.4e-3,
            n_r: -1.6e-2,
            n_vq: -1.0e-2,
            n_vw: -2.7e-2,
            n_wr: 7.4e-3,
            n_qr: 2.7e-3,
            n_dr: -1.3e-2,
        }
    }

    /// Every number finite, the physical ones positive.
    pub fn validate(&self) -> Result<(), ModelError> {
        let positive =
            [("rho", self.rho_kg_m3), ("length", self.length_m), ("mass", self.mass_kg), ("Iy", self.iy_kg_m2), ("Iz", self.iz_kg_m2)];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(ModelError::Invalid(format!("{name} must be finite and > 0, got {v}")));
            }
        }
        if self.strips.is_empty() {
            return Err(ModelError::Invalid("no cross-flow strips".into()));
        }
        for s in &self.strips {
            if ![s.x_m, s.height_m, s.width_m, s.dx_m].iter().all(|v| v.is_finite()) || s.dx_m <= 0.0 {
                return Err(ModelError::Invalid(format!("bad cross-flow strip {s:?}")));
            }
        }
        let rest = [
            self.z_g_m,
            self.ixy_kg_m2,
            self.iyz_kg_m2,
            self.ixz_kg_m2,
            self.cdy,
            self.cdz,
            self.cd0,
            self.x_udot,
            self.y_vdot,
            self.y_rdot,
            self.z_wdot,
            self.z_qdot,
            self.m_wdot,
            self.m_qdot,
            self.n_vdot,
            self.n_rdot,
            self.x_vv,
            self.x_ww,
            self.x_qq,
            self.x_rr,
            self.x_wq,
            self.x_vr,
            self.x_drdr,
            self.x_dsds,
            self.y_v,
            self.y_r,
            self.y_vq,
            self.y_vw,
            self.y_wr,
            self.y_qr,
            self.y_dr,
            self.z_w,
            self.z_q,
            self.z_vv,
            self.z_vr,
            self.z_rr,
            self.z_ds,
            self.m_uw,
            self.m_uq,
            self.m_vv,
            self.m_vr,
            self.m_rr,
            self.m_ds,
            self.n_v,
            self.n_r,
            self.n_vq,
            self.n_vw,
            self.n_wr,
            self.n_qr,
            self.n_dr,
        ];
        if !rest.iter().all(|v| v.is_finite()) {
            return Err(ModelError::Invalid("a hydrodynamic coefficient is not finite".into()));
        }
        Ok(())
    }
}

/// Strip integrals Σ c(x)·g(x)·Δx of one strip dimension c (height or width).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StripIntegrals {
    /// ∫ c dx
    pub i0: f64,
    /// ∫ c x dx
    pub i1: f64,
    /// ∫ c |x| dx
    pub i1_abs: f64,
    /// ∫ c x² dx
    pub i2: f64,
    /// ∫ c x|x| dx
    pub j2: f64,
    /// ∫ c |x|³ dx
    pub k3: f64,
}

impl StripIntegrals {
    pub fn of(strips: &[Strip], dim: impl Fn(&Strip) -> f64) -> Self {
        let mut s = StripIntegrals::default();
        for st in strips {
            let c = dim(st) * st.dx_m;
            let x = st.x_m;
            s.i0 += c;
            s.i1 += c * x;
            s.i1_abs += c * x.abs();
            s.i2 += c * x * x;
            s.j2 += c * x * x.abs();
            s.k3 += c * x.abs() * x * x;
        }
        s
    }
}

/// Dimensional coefficients of eq. (2) (SI: N, N·m, kg, kg·m²), before T⁻¹ is applied.
/// Naming: `y_v` multiplies u·v, `y_vabs_v` multiplies √(v²+w²)·v, `n_rabs_r` multiplies |r|·r, …
#[derive(Debug, Clone, Copy, Default, PartialEq)]
#[allow(missing_docs)]
pub struct Dimensional {
    pub m: f64,
    pub z_g: f64,
    pub ixy: f64,
    pub ixz: f64,
    pub iy: f64,
    pub iz: f64,
    // surge
    pub x_uu: f64,
    pub x_vv: f64,
    pub x_ww: f64,
    pub x_qq: f64,
    pub x_rr: f64,
    pub x_wq: f64,
    pub x_vr: f64,
    pub x_drdr: f64,
    pub x_dsds: f64,
    // sway: linear (·u), quadratic, cross-flow
    pub y_v: f64,
    pub y_r: f64,
    pub y_vq: f64,
    pub y_vw: f64,
    pub y_wr: f64,
    pub y_qr: f64,
    pub y_dr: f64,
    pub y_s_v: f64,
    pub y_s_r: f64,
    pub y_rabs_v: f64,
    pub y_rabs_r: f64,
    // heave
    pub z_w: f64,
    pub z_q: f64,
    pub z_vv: f64,
    pub z_vr: f64,
    pub z_rr: f64,
    pub z_ds: f64,
    pub z_s_w: f64,
    pub z_s_q: f64,
    pub z_qabs_w: f64,
    pub z_qabs_q: f64,
    // pitch
    pub m_w: f64,
    pub m_q: f64,
    pub m_vv: f64,
    pub m_vr: f64,
    pub m_rr: f64,
    pub m_ds: f64,
    pub m_s_w: f64,
    pub m_s_q: f64,
    pub m_qabs_w: f64,
    pub m_qabs_q: f64,
    // yaw
    pub n_v: f64,
    pub n_r: f64,
    pub n_vq: f64,
    pub n_vw: f64,
    pub n_wr: f64,
    pub n_qr: f64,
    pub n_dr: f64,
    pub n_s_v: f64,
    pub n_s_r: f64,
    pub n_rabs_v: f64,
    pub n_rabs_r: f64,
}

impl Dimensional {
    /// Scale the prime coefficients by ½ρL^k, k = 2 + (number of angular rates) for forces and one
    /// more for moments, and evaluate the strip integrals (see the table in [`crate::model`]).
    pub fn from_prime(c: &ModelCoefficients) -> Self {
        let l = c.length_m;
        let half_rho = 0.5 * c.rho_kg_m3;
        let q2 = half_rho * l.powi(2);
        let q3 = half_rho * l.powi(3);
        let q4 = half_rho * l.powi(4);
        let q5 = half_rho * l.powi(5);
        let h = StripIntegrals::of(&c.strips, |s| s.height_m);
        let b = StripIntegrals::of(&c.strips, |s| s.width_m);
        let ky = -half_rho * c.cdy;
        let kz = -half_rho * c.cdz;
        Dimensional {
            m: c.mass_kg,
            z_g: c.z_g_m,
            ixy: c.ixy_kg_m2,
            ixz: c.ixz_kg_m2,
            iy: c.iy_kg_m2,
            iz: c.iz_kg_m2,
            x_uu: -q2 * c.cd0,
            x_vv: q2 * c.x_vv,
            x_ww: q2 * c.x_ww,
            x_qq: q4 * c.x_qq,
            x_rr: q4 * c.x_rr,
            x_wq: q3 * c.x_wq,
            x_vr: q3 * c.x_vr,
            x_drdr: q2 * c.x_drdr,
            x_dsds: q2 * c.x_dsds,
            y_v: q2 * c.y_v,
            y_r: q3 * c.y_r,
            y_vq: q3 * c.y_vq,
            y_vw: q2 * c.y_vw,
            y_wr: q3 * c.y_wr,
            y_qr: q4 * c.y_qr,
            y_dr: q2 * c.y_dr,
            // dY = −½ρ Cdy h (s + |x||r|)(v + x r) dx
            y_s_v: ky * h.i0,
            y_s_r: ky * h.i1,
            y_rabs_v: ky * h.i1_abs,
            y_rabs_r: ky * h.j2,
            z_w: q2 * c.z_w,
            z_q: q3 * c.z_q,
            z_vv: q2 * c.z_vv,
            z_vr: q3 * c.z_vr,
            z_rr: q4 * c.z_rr,
            z_ds: q2 * c.z_ds,
            // dZ = −½ρ Cdz b (s + |x||q|)(w − x q) dx
            z_s_w: kz * b.i0,
            z_s_q: -kz * b.i1,
            z_qabs_w: kz * b.i1_abs,
            z_qabs_q: -kz * b.j2,
            m_w: q3 * c.m_uw,
            m_q: q4 * c.m_uq,
            m_vv: q3 * c.m_vv,
            m_vr: q4 * c.m_vr,
            m_rr: q5 * c.m_rr,
            m_ds: q3 * c.m_ds,
            // dM = −½ρ Cdz b x (s + |x||q|)(w + x q) dx  (the published NPS form, (w + xq); see docs)
            m_s_w: kz * b.i1,
            m_s_q: kz * b.i2,
            m_qabs_w: kz * b.j2,
            m_qabs_q: kz * b.k3,
            n_v: q3 * c.n_v,
            n_r: q4 * c.n_r,
            n_vq: q4 * c.n_vq,
            n_vw: q3 * c.n_vw,
            n_wr: q4 * c.n_wr,
            n_qr: q5 * c.n_qr,
            n_dr: q3 * c.n_dr,
            // dN = x dY
            n_s_v: ky * h.i1,
            n_s_r: ky * h.i2,
            n_rabs_v: ky * h.j2,
            n_rabs_r: ky * h.k3,
        }
    }
}
