//! Baseline for comparison: a single-model Luenberger observer at the nominal operating
//! point x₀ = [u₀, 0, 0, 0, 0] (u₀ = 2 m/s by default, trim thrust, fins at 0):
//!
//! ```text
//!   x̂̇ = A(x₀) x̂ + D(x₀) τ + L₀ (y − x̂)
//! ```
//!
//! Gain by pole placement: with C = I, L₀ = A(x₀) + λI puts every eigenvalue of A(x₀) − L₀C at −λ
//! (default λ = 0.5 s⁻¹, the decay rate of the LMI design). No adaptation.
//!
//! With the DVL not locked ([`Sensing::Gyros`], C = diag(0,0,0,1,1)) the gain is L₀C: the same
//! gain with the u, v, w columns dropped. A(x₀) − L₀C is then block lower-triangular with blocks
//! A(x₀)'s u, v, w block (stable: drag) and −λI, so it stays stable, but it uses nothing the gyros
//! say about v and w (the LMI design of the T-S gyro gains does). Same update API, dt rules,
//! rejection and reset behaviour as [`crate::observer::TsObserver`], RK4 likewise.

use nalgebra::{Matrix5, SMatrix, Vector3, Vector5};

use super::Sensing;
use super::ts_observer::{Estimate, ObserverError, ObserverStats, StateObserver, check_sample, masked, rk4_step};
use crate::model::ObserverModel;

#[derive(Debug, Clone)]
pub struct LuenbergerObserver {
    a0: Matrix5<f64>,
    d0: SMatrix<f64, 5, 3>,
    l0: Matrix5<f64>,
    x: Vector5<f64>,
    tau_last: Vector3<f64>,
    y_last: Option<Vector5<f64>>,
    est: Estimate,
    stats: ObserverStats,
    /// Longest RK4 sub-step, s (default 0.02).
    pub max_substep_s: f64,
    /// Gap beyond which x̂ is re-initialised from y, s (default 1.0).
    pub max_dt_s: f64,
}

impl LuenbergerObserver {
    /// Linearisation at u₀ (m/s), poles of the error dynamics at −λ (s⁻¹).
    pub fn at_nominal(model: &ObserverModel, u0_mps: f64, lambda_per_s: f64, x0: Vector5<f64>) -> Result<Self, ObserverError> {
        if !(u0_mps.is_finite() && lambda_per_s.is_finite() && lambda_per_s > 0.0) {
            return Err(ObserverError::InvalidParam(format!("u0 = {u0_mps}, lambda = {lambda_per_s}")));
        }
        let (xn, taun) = model.trim(u0_mps);
        let a0 = model.a(&xn);
        let d0 = model.d(&xn, &taun);
        let l0 = a0 + Matrix5::identity() * lambda_per_s;
        Self::with_gain(a0, d0, l0, x0)
    }

    pub fn with_gain(a0: Matrix5<f64>, d0: SMatrix<f64, 5, 3>, l0: Matrix5<f64>, x0: Vector5<f64>) -> Result<Self, ObserverError> {
        if !a0.iter().chain(d0.iter()).chain(l0.iter()).chain(x0.iter()).all(|v| v.is_finite()) {
            return Err(ObserverError::InvalidParam("A0, D0, L0 and x0 must be finite".into()));
        }
        Ok(LuenbergerObserver {
            a0,
            d0,
            l0,
            x: x0,
            tau_last: Vector3::zeros(),
            y_last: None,
            est: Estimate { x_hat: x0, disturbance: Vector5::zeros(), a_hat: Vector5::zeros(), time_s: 0.0, since_measurement_s: 0.0 },
            stats: ObserverStats::default(),
            max_substep_s: 0.02,
            max_dt_s: 1.0,
        })
    }

    pub fn a0(&self) -> &Matrix5<f64> {
        &self.a0
    }

    pub fn l0(&self) -> &Matrix5<f64> {
        &self.l0
    }

    fn steps(&self, dt_s: f64) -> (usize, f64) {
        let n = (dt_s / self.max_substep_s).ceil().clamp(1.0, 10_000.0) as usize;
        (n, dt_s / n as f64)
    }
}

impl StateObserver for LuenbergerObserver {
    fn update(&mut self, y: &Vector5<f64>, tau: &Vector3<f64>, dt_s: f64) -> Result<&Estimate, ObserverError> {
        self.update_sensed(y, Sensing::Full, tau, dt_s)
    }

    fn update_sensed(&mut self, y: &Vector5<f64>, sensing: Sensing, tau: &Vector3<f64>, dt_s: f64) -> Result<&Estimate, ObserverError> {
        let c = sensing.c();
        let y = &masked(y, &c);
        if let Err(e) = check_sample(y, tau, dt_s) {
            self.stats.rejected += 1;
            return Err(e);
        }
        self.stats.updates += 1;
        self.tau_last = *tau;
        if sensing == Sensing::Full {
            self.y_last = Some(*y);
        }
        self.est.time_s += dt_s;
        self.est.since_measurement_s = 0.0;
        if dt_s > self.max_dt_s {
            self.stats.reinits += 1;
            self.x = y + (Matrix5::identity() - c) * self.x;
            self.est.x_hat = self.x;
            return Ok(&self.est);
        }
        let lc = self.l0 * c;
        let f = self.a0 - lc;
        let g = self.d0 * tau + lc * y;
        let rhs = |x: &Vector5<f64>| f * x + g;
        let (n, h) = self.steps(dt_s);
        let mut x = self.x;
        for _ in 0..n {
            x = rk4_step(&rhs, &x, h);
        }
        if !x.iter().all(|v| v.is_finite()) {
            self.stats.resets += 1;
            self.x = *y;
            self.est.x_hat = self.x;
            return Err(ObserverError::EstimateReset { resets: self.stats.resets });
        }
        self.x = x;
        self.est.x_hat = x;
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
        let (a, g) = (self.a0, self.d0 * self.tau_last);
        let rhs = |x: &Vector5<f64>| a * x + g;
        let (n, h) = self.steps(dt_s);
        let mut x = self.x;
        for _ in 0..n {
            x = rk4_step(&rhs, &x, h);
        }
        if !x.iter().all(|v| v.is_finite()) {
            self.stats.resets += 1;
            self.x = self.y_last.unwrap_or_else(Vector5::zeros);
            self.est.x_hat = self.x;
            return Err(ObserverError::PredictionReset { resets: self.stats.resets });
        }
        self.x = x;
        self.est.x_hat = x;
        Ok(&self.est)
    }

    fn estimate(&self) -> &Estimate {
        &self.est
    }

    fn reset(&mut self, x0: &Vector5<f64>) {
        self.x = *x0;
        self.est.x_hat = *x0;
    }

    fn stats(&self) -> ObserverStats {
        self.stats
    }

    fn name(&self) -> &'static str {
        "luenberger-nominal"
    }
}
