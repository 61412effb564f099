//! Eq. (16): the speed PID, T_com = k_p·e + k_I·∫e dt + k_D·de/dt, e = u_com − û (15)/(19)/(21).
//!
//! Choices (the paper gives none):
//! - **Anti-windup by conditional integration (clamping)**: the integral is not advanced on a tick
//!   where the unsaturated output is beyond a thrust bound *and* the error would push it further
//!   out; the integral term itself is also kept within the thrust bounds. (Back-calculation needs a
//!   tracking time constant; clamping has no extra parameter and cannot overshoot the bound.)
//! - **Derivative on the measurement** (−k_D·dû/dt instead of k_D·de/dt, so a u_com step gives no
//!   kick), through a first-order low-pass filter with time constant `d_filter_s`.
//! - Thrust bound [thrust_min, thrust_max] = [0, 2000] N (§5).
//! - dt comes from the caller (the vehicle's timestamps).

/// Anti-windup scheme. `None` exists for the comparison test only.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AntiWindup {
    /// Conditional integration (clamping), the default.
    Conditional,
    /// Plain integration (winds up under saturation).
    None,
}

/// Speed PID with thrust saturation.
#[derive(Debug, Clone)]
pub struct Pid {
    /// k_p, N/(m/s).
    pub kp: f64,
    /// k_I, N/m.
    pub ki: f64,
    /// k_D, N/(m/s²), on the filtered measurement.
    pub kd: f64,
    /// Derivative filter time constant, s.
    pub d_filter_s: f64,
    /// Thrust bounds, N.
    pub out_min_n: f64,
    /// Thrust bounds, N.
    pub out_max_n: f64,
    /// Anti-windup scheme.
    pub anti_windup: AntiWindup,
    integral_n: f64,
    dmeas_filt_mps2: f64,
    prev_meas_mps: Option<f64>,
}

/// Result of one PID update.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PidOutput {
    /// Saturated thrust command, N.
    pub thrust_n: f64,
    /// Unsaturated thrust, N.
    pub unsaturated_n: f64,
    /// Whether the bound was active.
    pub saturated: bool,
}

impl Pid {
    /// A PID at rest (integral 0).
    pub fn new(kp: f64, ki: f64, kd: f64, d_filter_s: f64, out_min_n: f64, out_max_n: f64) -> Self {
        Self {
            kp,
            ki,
            kd,
            d_filter_s,
            out_min_n,
            out_max_n,
            anti_windup: AntiWindup::Conditional,
            integral_n: 0.0,
            dmeas_filt_mps2: 0.0,
            prev_meas_mps: None,
        }
    }

    /// Bumpless initialisation: the integral is set so that the next output, for this setpoint and
    /// measurement, is `thrust_n` (e.g. the trim thrust at the current speed).
    pub fn reset_to(&mut self, thrust_n: f64, setpoint_mps: f64, meas_mps: f64) {
        let p = self.kp * (setpoint_mps - meas_mps);
        self.integral_n = (thrust_n - p).clamp(self.out_min_n, self.out_max_n);
        self.dmeas_filt_mps2 = 0.0;
        self.prev_meas_mps = Some(meas_mps);
    }

    /// Forget the previous measurement (the next update computes no derivative).
    pub fn clear_measurement(&mut self) {
        self.prev_meas_mps = None;
        self.dmeas_filt_mps2 = 0.0;
    }

    /// Integral term, N.
    pub fn integral_n(&self) -> f64 {
        self.integral_n
    }

    /// One update with error e = setpoint − meas over `dt_s` (> 0, finite: checked by the caller).
    pub fn update(&mut self, setpoint_mps: f64, meas_mps: f64, dt_s: f64) -> PidOutput {
        let e = setpoint_mps - meas_mps;
        // derivative on measurement, first-order filtered
        if let Some(prev) = self.prev_meas_mps {
            let raw = (meas_mps - prev) / dt_s;
            let a = dt_s / (self.d_filter_s + dt_s);
            self.dmeas_filt_mps2 += a * (raw - self.dmeas_filt_mps2);
        }
        self.prev_meas_mps = Some(meas_mps);
        let p = self.kp * e;
        let d = -self.kd * self.dmeas_filt_mps2;
        let candidate = self.integral_n + self.ki * e * dt_s;
        let unsat_with = p + candidate + d;
        let integrate = match self.anti_windup {
            AntiWindup::None => true,
            AntiWindup::Conditional => !((unsat_with > self.out_max_n && e > 0.0) || (unsat_with < self.out_min_n && e < 0.0)),
        };
        if integrate {
            self.integral_n = match self.anti_windup {
                AntiWindup::None => candidate,
                AntiWindup::Conditional => candidate.clamp(self.out_min_n, self.out_max_n),
            };
        }
        let unsaturated_n = p + self.integral_n + d;
        let thrust_n = unsaturated_n.clamp(self.out_min_n, self.out_max_n);
        PidOutput { thrust_n, unsaturated_n, saturated: thrust_n != unsaturated_n }
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::speed::SpeedParams;

    /// Surge-only test plant: m_eff·u̇ = T − 55.4·u|u| (the NPS AUV's trim drag, docs/vehicle.md §2).
    pub(crate) const M_EFF_KG: f64 = 5650.0;
    pub(crate) const DRAG: f64 = 55.4;

    pub(crate) fn surge_step(u: f64, thrust: f64, dt: f64) -> f64 {
        // RK2 (midpoint); dt is small against m/d ≈ 25 s
        let f = |u: f64| (thrust - DRAG * u * u.abs()) / M_EFF_KG;
        let k1 = f(u);
        u + dt * f(u + 0.5 * dt * k1)
    }

    fn pid_from(p: &SpeedParams) -> Pid {
        Pid::new(p.kp_n_per_mps, p.ki_n_per_m, p.kd_n_per_mps2, p.d_filter_s, p.thrust_min_n, p.thrust_max_n)
    }

    /// Step metrics: (overshoot %, 10–90 % rise time s, 2 % settling time s, time saturated s).
    pub(crate) fn step_metrics(pid: &mut Pid, u0: f64, u1: f64, dt: f64, t_end: f64) -> (f64, f64, f64, f64) {
        let mut u = u0;
        pid.reset_to(DRAG * u0 * u0, u0, u0);
        let (mut t, mut umax, mut t10, mut t90, mut t_settle, mut t_sat) = (0.0, u0, None, None, 0.0, 0.0);
        while t < t_end {
            let out = pid.update(u1, u, dt);
            if out.saturated {
                t_sat += dt;
            }
            u = surge_step(u, out.thrust_n, dt);
            t += dt;
            umax = umax.max(u);
            let frac = (u - u0) / (u1 - u0);
            if t10.is_none() && frac >= 0.1 {
                t10 = Some(t);
            }
            if t90.is_none() && frac >= 0.9 {
                t90 = Some(t);
            }
            if (frac - 1.0).abs() > 0.02 {
                t_settle = t;
            }
        }
        assert!((u - u1).abs() < 1e-3, "final speed {u}");
        let overshoot = (umax - u1) / (u1 - u0) * 100.0;
        (overshoot, t90.unwrap_or(f64::NAN) - t10.unwrap_or(f64::NAN), t_settle, t_sat)
    }

    #[test]
    fn step_1p8_to_2p2_without_overshoot_beyond_5_percent() {
        let p = SpeedParams::default();
        for dt in [0.02, 0.1] {
            let mut pid = pid_from(&p);
            let (os, rise, settle, sat) = step_metrics(&mut pid, 1.8, 2.2, dt, 120.0);
            println!("dt {dt}: overshoot {os:.2} %, rise {rise:.2} s, settle(2%) {settle:.2} s, saturated {sat:.2} s");
            assert!(os < 5.0, "overshoot {os} %");
            assert!(settle < 30.0, "settling {settle} s");
        }
    }

    #[test]
    fn anti_windup_prevents_windup_under_saturation() {
        // 60 s asking for 3.5 m/s, unreachable with 300 N (steady 2.33 m/s), then back to 2.0 m/s.
        let run = |aw: AntiWindup| {
            let p = SpeedParams::default();
            let mut pid = pid_from(&p);
            pid.out_max_n = 300.0;
            pid.anti_windup = aw;
            let dt = 0.05;
            let mut u = 2.0;
            pid.reset_to(DRAG * 4.0, 2.0, 2.0);
            for _ in 0..1200 {
                let out = pid.update(3.5, u, dt);
                u = surge_step(u, out.thrust_n, dt);
            }
            let integral_at_switch = pid.integral_n();
            // recovery: time until the thrust leaves the upper bound after the setpoint drops
            let mut t_leave = None;
            let mut umax = u;
            for i in 0..2400 {
                let out = pid.update(2.0, u, dt);
                u = surge_step(u, out.thrust_n, dt);
                umax = umax.max(u);
                if t_leave.is_none() && out.thrust_n < 300.0 {
                    t_leave = Some(i as f64 * dt);
                }
            }
            (integral_at_switch, t_leave.unwrap_or(f64::INFINITY), u)
        };
        let (i_aw, t_aw, u_aw) = run(AntiWindup::Conditional);
        let (i_no, t_no, _) = run(AntiWindup::None);
        println!("anti-windup: integral {i_aw:.0} N, leaves bound after {t_aw:.2} s; none: {i_no:.0} N, {t_no:.2} s");
        assert!(i_aw <= 300.0 + 1e-9, "integral clamped to the bound");
        assert!(i_no > 10.0 * 300.0, "without anti-windup it winds up");
        assert!(t_aw < 0.1, "with anti-windup the thrust leaves the bound at once");
        assert!(t_no > 5.0 * t_aw.max(0.05));
        assert!((u_aw - 2.0).abs() < 0.01);
    }

    #[test]
    fn derivative_on_measurement_gives_no_setpoint_kick() {
        let mut pid = Pid::new(0.0, 0.0, 1000.0, 0.1, -1e6, 1e6);
        pid.update(2.0, 2.0, 0.1);
        let a = pid.update(2.5, 2.0, 0.1); // setpoint step, measurement constant
        assert_eq!(a.thrust_n, 0.0);
        let b = pid.update(2.5, 2.1, 0.1); // measurement rising ⇒ negative derivative action
        assert!(b.thrust_n < 0.0);
    }

    #[test]
    fn thrust_bounds_hold() {
        let mut pid = Pid::new(6500.0, 900.0, 0.0, 0.5, 0.0, 2000.0);
        assert_eq!(pid.update(2.5, 0.0, 0.1).thrust_n, 2000.0);
        assert_eq!(pid.update(0.0, 2.5, 0.1).thrust_n, 0.0);
    }
}
