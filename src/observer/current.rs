//! The current and the speed through the water from the observer's unknown-input estimate (eq. 9).
//!
//! The observer's y is velocity over ground (DVL or the autopilot's estimate) and its model (eq.
//! 1–2) describes the vehicle in still water, so the unknown input τ̂_d = M(Â_δ x̂ + B̂_δ τ̃ + â) of
//! eq. (9)–(11) carries what a current does. For a current ν_c (body axes, slowly varying) the
//! vehicle moves through the water at ν_r = ν − ν_c, and
//!
//! ```text
//!   ν̇ ≈ f(ν − ν_c, τ)   ⇒   τ̂_d ≈ f(x̂ − ν_c, τ) − f(x̂, τ)
//! ```
//!
//! with f(x, τ) = A(x)x + D(x)τ the model of [`crate::model::ObserverModel::f`]. This module solves
//! that for ν_c = [c_u, c_v, c_w] (the current has no angular part) in the u, v, w rows by Newton's
//! method with a central-difference Jacobian, then rotates it to NED with the measured attitude.
//!
//! Why solve through f and not ν_c = −A⁻¹τ̂_d: A(x) is the secant form of the model (f = A(x)x),
//! and the drag is quadratic: f(u − c) − f(u) ≈ −2X_uu|u|c = 2·A₁₁·(−c), so the secant A would
//! read the surge current twice too large.
//!
//! What it cannot separate: τ̂_d also absorbs everything the reduced model leaves out. In **surge**
//! that is hopeless: the drag is small, so a current of 0.1 m/s at 2.5 m/s makes only
//! 2·c_d·u·c/m ≈ 0.005 m/s² (c_d = 55 kg/m, m = 5650 kg), what a 28 N error of the ~350 N propeller
//! force makes, and the observer's τ₁ is the thrust *demand* while the plant's propeller force
//! depends on the speed through the water. Measured: the surge component wanders by 0.3–0.5 m/s on
//! straight legs. The **sway** component is well determined (the sway drag is large). So
//! [`CurrentFit`] takes the NED current from the sway component alone, across headings, by
//! exponentially forgetting least squares: c_v = r_v(φ, θ, ψ) · [c_N, c_E] with r_v the second row
//! of Rᵀ; one heading gives one direction of it, the lawnmower's legs give both.
//!
//! With the observer's model in the current (`OBS_NU_R`, [`crate::observer::WaterCurrent`]) the
//! unknown input carries only what the model's current ν̂_c misses: the companion solves it at
//! ν_r = x̂ − ν̂_c and gives the fit ν̂_c plus that residual (`Core::current_estimate`).

use nalgebra::{Matrix3, Vector3, Vector5};

use crate::model::ObserverModel;

/// The current as the observer sees it.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CurrentEstimate {
    /// ν_c in body axes [m/s].
    pub body_mps: [f64; 3],
    /// The current in NED [m/s] (north, east, down), "towards".
    pub ned_mps: [f64; 3],
    /// Horizontal speed [m/s] and the direction it flows towards [rad from north, 0..2π).
    pub speed_mps: f64,
    pub towards_rad: f64,
    /// Surge speed through the water û − c_u [m/s] (what thrust and drag act on).
    pub u_water_mps: f64,
}

impl CurrentEstimate {
    /// The estimate for a NED current `ned_mps` seen at `attitude_rad` by a vehicle at surge û.
    pub fn from_ned(ned_mps: [f64; 3], attitude_rad: [f64; 3], u_hat_mps: f64) -> Self {
        let b = ned_to_body(ned_mps, attitude_rad);
        CurrentEstimate {
            body_mps: b,
            ned_mps,
            speed_mps: ned_mps[0].hypot(ned_mps[1]),
            towards_rad: ned_mps[1].atan2(ned_mps[0]).rem_euclid(std::f64::consts::TAU),
            u_water_mps: u_hat_mps - b[0],
        }
    }
}

/// Newton iterations at most, and the residual (m/s²) that counts as solved.
const MAX_ITER: usize = 8;
const TOL: f64 = 1e-9;
/// Largest current believed [m/s]: a step beyond it is an estimate that has not converged.
const MAX_CURRENT_MPS: f64 = 5.0;

/// ν_c from the unknown input `d_hat` at the estimate `x_hat` and input `tau`, rotated to NED with
/// roll, pitch, yaw [rad]; None when Newton does not converge within a few m/s.
pub fn from_unknown_input(
    model: &ObserverModel,
    x_hat: &Vector5<f64>,
    tau: &Vector3<f64>,
    d_hat: &Vector5<f64>,
    attitude_rad: [f64; 3],
) -> Option<CurrentEstimate> {
    if !(x_hat.iter().chain(tau.iter()).chain(d_hat.iter()).chain(attitude_rad.iter()).all(|v| v.is_finite())) {
        return None;
    }
    let f0 = model.f(x_hat, tau);
    let g = |c: &Vector3<f64>| -> Vector3<f64> {
        let x = Vector5::new(x_hat[0] - c[0], x_hat[1] - c[1], x_hat[2] - c[2], x_hat[3], x_hat[4]);
        let f = model.f(&x, tau) - f0 - d_hat;
        Vector3::new(f[0], f[1], f[2])
    };
    let mut c = Vector3::zeros();
    let mut r = g(&c);
    for _ in 0..MAX_ITER {
        if r.norm() < TOL {
            break;
        }
        let h = 1e-5;
        let mut j = Matrix3::zeros();
        for k in 0..3 {
            let mut e = Vector3::zeros();
            e[k] = h;
            j.set_column(k, &((g(&(c + e)) - g(&(c - e))) / (2.0 * h)));
        }
        let step = j.lu().solve(&(-r))?;
        c += step;
        if !(c.iter().all(|v| v.is_finite()) && c.norm() < MAX_CURRENT_MPS) {
            return None;
        }
        r = g(&c);
    }
    if r.norm() > 1e-6 {
        return None;
    }
    let n = body_to_ned([c[0], c[1], c[2]], attitude_rad);
    let towards = n[1].atan2(n[0]).rem_euclid(std::f64::consts::TAU);
    Some(CurrentEstimate {
        body_mps: [c[0], c[1], c[2]],
        ned_mps: n,
        speed_mps: n[0].hypot(n[1]),
        towards_rad: towards,
        u_water_mps: x_hat[0] - c[0],
    })
}

/// The NED current from the sway component of [`from_unknown_input`] across headings: a
/// recursive least-squares fit of c_v = r_v · [c_N, c_E] (vertical current taken as zero), each
/// sample weighted down by e^(−Δt/`window_s`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CurrentFit {
    window_s: f64,
    /// Σ w r rᵀ (2×2, symmetric: [a, b; b, d]) and Σ w r c_v.
    a: f64,
    b: f64,
    d: f64,
    rhs: [f64; 2],
    last_t_s: Option<f64>,
}

/// Smallest eigenvalue ratio of the normal matrix for a fit: below it the headings seen so far do
/// not span the plane (one leg only).
const MIN_SPREAD: f64 = 0.02;

impl CurrentFit {
    pub fn new(window_s: f64) -> Self {
        CurrentFit { window_s, a: 0.0, b: 0.0, d: 0.0, rhs: [0.0; 2], last_t_s: None }
    }

    /// One sample at vehicle time `t_s`: the body sway current `c_v` [m/s] at attitude [rad].
    pub fn add(&mut self, t_s: f64, c_v: f64, [roll, pitch, yaw]: [f64; 3]) {
        if !(t_s.is_finite() && c_v.is_finite() && roll.is_finite() && pitch.is_finite() && yaw.is_finite()) {
            return;
        }
        let keep = self.last_t_s.map_or(1.0, |t0| (-(t_s - t0).max(0.0) / self.window_s).exp());
        self.last_t_s = Some(t_s);
        let (sf, cf) = roll.sin_cos();
        let (st, _) = pitch.sin_cos();
        let (sp, cp) = yaw.sin_cos();
        let r = [sf * st * cp - cf * sp, sf * st * sp + cf * cp];
        self.a = keep * self.a + r[0] * r[0];
        self.b = keep * self.b + r[0] * r[1];
        self.d = keep * self.d + r[1] * r[1];
        self.rhs = [keep * self.rhs[0] + r[0] * c_v, keep * self.rhs[1] + r[1] * c_v];
    }

    /// [c_N, c_E] [m/s], once the headings seen span the plane.
    pub fn current_ne(&self) -> Option<[f64; 2]> {
        let tr = self.a + self.d;
        let det = self.a * self.d - self.b * self.b;
        if tr.is_nan() || tr <= 0.0 {
            return None;
        }
        let disc = ((self.a - self.d).powi(2) + 4.0 * self.b * self.b).sqrt();
        let (lmin, lmax) = ((tr - disc) / 2.0, (tr + disc) / 2.0);
        if lmin < MIN_SPREAD * lmax {
            return None;
        }
        Some([(self.d * self.rhs[0] - self.b * self.rhs[1]) / det, (self.a * self.rhs[1] - self.b * self.rhs[0]) / det])
    }
}

/// NED → body, Rᵀ.
pub fn ned_to_body(v: [f64; 3], [roll, pitch, yaw]: [f64; 3]) -> [f64; 3] {
    let (sf, cf) = roll.sin_cos();
    let (st, ct) = pitch.sin_cos();
    let (sp, cp) = yaw.sin_cos();
    let [n, e, d] = v;
    [
        ct * cp * n + ct * sp * e - st * d,
        (sf * st * cp - cf * sp) * n + (sf * st * sp + cf * cp) * e + sf * ct * d,
        (cf * st * cp + sf * sp) * n + (cf * st * sp - sf * cp) * e + cf * ct * d,
    ]
}

/// Body → NED with R = Rz(ψ) Ry(θ) Rx(φ).
pub fn body_to_ned(v: [f64; 3], [roll, pitch, yaw]: [f64; 3]) -> [f64; 3] {
    let (sf, cf) = roll.sin_cos();
    let (st, ct) = pitch.sin_cos();
    let (sp, cp) = yaw.sin_cos();
    let [x, y, z] = v;
    [
        ct * cp * x + (sf * st * cp - cf * sp) * y + (cf * st * cp + sf * sp) * z,
        ct * sp * x + (sf * st * sp + cf * cp) * y + (cf * st * sp - sf * cp) * z,
        -st * x + sf * ct * y + cf * ct * z,
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model() -> ObserverModel {
        let vf = vehicle_file::VehicleFile::load(&std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("params/vehicles/nps_auv.toml"))
            .expect("vehicle");
        ObserverModel::from_vehicle(&vf).expect("model")
    }

    /// The unknown input a known current makes, f(x − ν_c) − f(x), gives that current back, in
    /// body axes and rotated to NED; and the secant reading −A⁻¹τ_d would be off by about 2 in surge.
    #[test]
    fn a_known_current_is_recovered_through_the_model() {
        let m = model();
        let (x0, tau) = m.trim(2.0);
        let x = x0 + Vector5::new(0.0, 0.05, -0.02, 0.01, 0.02);
        let nu_c = Vector5::new(0.2, -0.15, 0.03, 0.0, 0.0);
        let d = m.f(&(x - nu_c), &tau) - m.f(&x, &tau);
        let att = [0.05, -0.1, 2.0];
        let c = from_unknown_input(&m, &x, &tau, &d, att).expect("converges");
        for k in 0..3 {
            assert!((c.body_mps[k] - nu_c[k]).abs() < 1e-7, "{:?}", c.body_mps);
        }
        let n = body_to_ned([0.2, -0.15, 0.03], att);
        assert!((c.speed_mps - n[0].hypot(n[1])).abs() < 1e-7);
        assert!((c.u_water_mps - (x[0] - 0.2)).abs() < 1e-7);
        // the secant reading
        let a = m.a(&x);
        let secant = -(a.fixed_view::<3, 3>(0, 0).try_inverse().expect("invertible")) * Vector3::new(d[0], d[1], d[2]);
        assert!(secant[0] / nu_c[0] > 1.5, "secant surge current {} for 0.2", secant[0]);
    }

    #[test]
    fn rotation_is_orthonormal_and_heading_east_maps_surge_to_east() {
        let e = body_to_ned([1.0, 0.0, 0.0], [0.0, 0.0, std::f64::consts::FRAC_PI_2]);
        assert!((e[1] - 1.0).abs() < 1e-12 && e[0].abs() < 1e-12);
        let v = body_to_ned([0.3, -1.0, 2.0], [0.4, -0.3, 1.0]);
        assert!((v.iter().map(|x| x * x).sum::<f64>() - 5.09).abs() < 1e-12);
    }

    /// Sway components seen on three headings give the NED current back; one heading gives none.
    #[test]
    fn the_fit_needs_two_headings_and_then_recovers_the_current() {
        let c = [0.3, -0.2];
        let sway = |yaw: f64| -yaw.sin() * c[0] + yaw.cos() * c[1];
        let mut f = CurrentFit::new(600.0);
        for k in 0..100 {
            f.add(f64::from(k), sway(1.76), [0.0, 0.0, 1.76]);
        }
        assert!(f.current_ne().is_none(), "one leg only");
        for k in 100..200 {
            f.add(f64::from(k), sway(0.0), [0.0, 0.0, 0.0]);
        }
        let e = f.current_ne().expect("two headings");
        assert!((e[0] - c[0]).abs() < 1e-9 && (e[1] - c[1]).abs() < 1e-9, "{e:?}");
    }

    #[test]
    fn non_finite_input_gives_none() {
        let m = model();
        let (x, tau) = m.trim(2.0);
        assert!(from_unknown_input(&m, &x, &tau, &Vector5::repeat(f64::NAN), [0.0; 3]).is_none());
    }
}
