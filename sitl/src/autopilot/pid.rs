//! A PID with derivative on the measurement, integrator clamping, conditional integration and an
//! optional integration zone.
//!
//! Why this form: the derivative is taken from a measured rate (yaw rate, pitch rate, vertical speed,
//! acceleration) handed in by the caller rather than by differencing the error, so waypoint switches
//! (steps in the setpoint) do not kick the fins. Anti-windup is three-fold:
//! - the integral term is kept in output units and clamped to ±`i_max`;
//! - it stops integrating while the output is saturated in the direction the error pushes
//!   (conditional integration, the clamping rule of PX4's and ArduPilot's PIDs), so a long saturated
//!   turn or dive does not leave a windup that overshoots afterwards;
//! - optionally (`i_zone`, "integral separation") it integrates only while |err| ≤ `i_zone` and holds
//!   its value outside. Conditional integration alone does not help where the output is *not*
//!   saturated during a large transient: the depth loop's derivative term (on the vertical speed)
//!   cancels most of the proportional one on the approach to a deep target, so the pitch command
//!   leaves its bound some 20 m above the target and the integral charged to its cap over those 20 m
//!   (Table 1: the vehicle then crept 1.7 m past 170 m and took minutes to come back). The integral
//!   is there to trim a steady bias, which is small and near the setpoint.
//!
//! Keeping the integral in output units also makes a change of `ki` bumpless.

/// Gains and limits, in the units of the loop (see the parameter table).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PidGains {
    pub kp: f64,
    pub ki: f64,
    pub kd: f64,
    /// Bound of the integral term, in output units.
    pub i_max: f64,
    pub out_min: f64,
    pub out_max: f64,
    /// Integrate only while |err| ≤ this (err units); `f64::INFINITY` integrates at any error.
    pub i_zone: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Pid {
    /// Integral term, in output units.
    integral: f64,
}

impl Pid {
    /// One update: `err` = setpoint − measurement, `err_rate` its time derivative (usually
    /// −measured rate), `dt_s` the period. Returns the saturated output; a non-finite input gives 0 and
    /// resets the integrator rather than poisoning it.
    pub fn update(&mut self, g: &PidGains, err: f64, err_rate: f64, dt_s: f64) -> f64 {
        if !(err.is_finite() && err_rate.is_finite() && dt_s.is_finite()) {
            self.integral = 0.0;
            return 0.0_f64.clamp(g.out_min, g.out_max);
        }
        let pd = g.kp * err + g.kd * err_rate;
        if err.abs() > g.i_zone {
            // outside the zone: hold the integral (a NaN zone compares false and integrates)
            return (pd + self.integral).clamp(g.out_min, g.out_max);
        }
        let candidate = (self.integral + g.ki * err * dt_s).clamp(-g.i_max, g.i_max);
        let unsat = pd + candidate;
        let winding_up = (unsat > g.out_max && candidate > self.integral) || (unsat < g.out_min && candidate < self.integral);
        if !winding_up {
            self.integral = candidate;
        }
        (pd + self.integral).clamp(g.out_min, g.out_max)
    }

    pub fn reset(&mut self) {
        self.integral = 0.0;
    }

    /// Bumpless transfer: set the integral term (clamped to `i_max`) so the output continues from a
    /// value another controller produced.
    pub fn preload(&mut self, g: &PidGains, integral: f64) {
        self.integral = if integral.is_finite() { integral.clamp(-g.i_max, g.i_max) } else { 0.0 };
    }

    pub fn integral(&self) -> f64 {
        self.integral
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const G: PidGains = PidGains { kp: 1.0, ki: 0.5, kd: 0.0, i_max: 10.0, out_min: -1.0, out_max: 1.0, i_zone: f64::INFINITY };

    #[test]
    fn pi_integrates_when_not_saturated() {
        let mut pid = Pid::default();
        let out = pid.update(&G, 0.1, 0.0, 1.0);
        assert!((out - (0.1 + 0.05)).abs() < 1e-12);
        assert!((pid.integral() - 0.05).abs() < 1e-12);
    }

    #[test]
    fn no_windup_while_saturated() {
        let mut pid = Pid::default();
        // 100 s of a large error with the output saturated: the integral must not grow
        for _ in 0..100 {
            assert_eq!(pid.update(&G, 5.0, 0.0, 1.0), 1.0);
        }
        assert_eq!(pid.integral(), 0.0);
        // the error reverses: the output leaves saturation at once (no windup to unwind)
        let out = pid.update(&G, -0.5, 0.0, 1.0);
        assert!(out < 0.0, "out {out}");
    }

    #[test]
    fn integrator_is_clamped_and_unwinds_from_saturation() {
        let g = PidGains { kp: 0.0, ki: 1.0, kd: 0.0, i_max: 0.3, out_min: -1.0, out_max: 1.0, i_zone: f64::INFINITY };
        let mut pid = Pid::default();
        for _ in 0..100 {
            pid.update(&g, 1.0, 0.0, 0.1);
        }
        assert!((pid.integral() - 0.3).abs() < 1e-12);
        // saturated high by the P term: the integral may not grow, but it unwinds as soon as the
        // error reverses
        let g2 = PidGains { kp: 10.0, ..g };
        let mut pid2 = Pid::default();
        pid2.preload(&g2, 0.2);
        assert_eq!(pid2.update(&g2, 0.2, 0.0, 0.1), 1.0);
        assert_eq!(pid2.integral(), 0.2);
        let out = pid2.update(&g2, -0.05, 0.0, 0.1);
        assert!(pid2.integral() < 0.2 && out < 0.0, "{out}");
    }

    /// The depth loop's gains (rad/m, rad·s/m, ±25°) on the approach to a deep target, by
    /// construction: 0.8 m/s down at the pitch bound while more than 20 m above it, then an
    /// exponential approach (error 20 m·e^(−t/22 s), the PD loop's own time constant). The pitch
    /// command is saturated during the dive, so conditional integration keeps the integral at 0
    /// there; on the approach it is not, and without a zone the integral charges to its cap.
    #[test]
    fn depth_approach_charges_the_integral_unless_zoned() {
        let g = PidGains { kp: 0.04, ki: 0.0005, kd: 0.4, i_max: 0.1, out_min: -0.436, out_max: 0.436, i_zone: f64::INFINITY };
        let run = |g: &PidGains| {
            let mut pid = Pid::default();
            let dt = 0.05;
            for k in 0..2000 {
                // 100 s of dive, 60 m to 20 m above the target, output at the bound
                let err = 60.0 - 0.4 * f64::from(k) * dt;
                assert_eq!(pid.update(g, err, -0.8, dt), g.out_max, "dive at the bound");
            }
            assert_eq!(pid.integral(), 0.0, "no integration while saturated");
            for k in 0..4000 {
                let t = f64::from(k) * dt;
                let err = 20.0 * (-t / 22.0).exp();
                let out = pid.update(g, err, -err / 22.0, dt);
                assert!(out < g.out_max || t < 1.0, "the approach is not saturated (t {t}, out {out})");
            }
            pid.integral()
        };
        let unzoned = run(&g);
        assert!((unzoned - 0.1).abs() < 1e-12, "charged to the cap: {unzoned}");
        // zone 1 m: it integrates only over the last metre, ∫ err dt = 1 m · 22 s (1 − e^(−200/22 + ln 20))
        let zoned = run(&PidGains { i_zone: 1.0, ..g });
        let expect = 0.0005 * 22.0 * (1.0 - 20.0 * (-200.0_f64 / 22.0).exp());
        assert!((zoned - expect).abs() < 2e-4, "zoned {zoned} vs {expect}");
    }

    /// Outside the zone the integral is held (not reset), inside it integrates as usual.
    #[test]
    fn zone_holds_the_integral_outside() {
        let g = PidGains { i_zone: 0.5, ..G };
        let mut pid = Pid::default();
        pid.preload(&g, 0.2);
        let out = pid.update(&g, 0.6, 0.0, 1.0);
        assert_eq!((pid.integral(), out), (0.2, 0.8));
        pid.update(&g, -0.4, 0.0, 1.0);
        assert!((pid.integral() - 0.0).abs() < 1e-12, "{}", pid.integral());
    }

    #[test]
    fn derivative_uses_the_rate_given_and_nan_is_harmless() {
        let g = PidGains { kp: 0.0, ki: 0.0, kd: 2.0, i_max: 1.0, out_min: -10.0, out_max: 10.0, i_zone: f64::INFINITY };
        let mut pid = Pid::default();
        assert_eq!(pid.update(&g, 0.0, -1.5, 0.02), -3.0);
        pid.preload(&G, 0.5);
        assert_eq!(pid.update(&G, f64::NAN, 0.0, 0.02), 0.0);
        assert_eq!(pid.integral(), 0.0);
    }
}
