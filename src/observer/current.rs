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
//! What it cannot separate: τ̂_d also absorbs everything the reduced model leaves out (the plant's
//! roll, restoring forces, propeller-wash terms). That part reads as a "current" too; with no current
//! in the plant the estimate shows its size (docs/observer-dvl.md, the figures).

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

    #[test]
    fn non_finite_input_gives_none() {
        let m = model();
        let (x, tau) = m.trim(2.0);
        assert!(from_unknown_input(&m, &x, &tau, &Vector5::repeat(f64::NAN), [0.0; 3]).is_none());
    }
}
