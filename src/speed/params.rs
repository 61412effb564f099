//! Tunables of the speed module (eq. 13–27), one plain `f64` field each.
//!
//! The lead will move these into the declarative parameter table (`params/speed.parm`); every field
//! documents its unit, a sensible range, its default and why. Ranges are checked by
//! [`SpeedParams::validate`], which [`crate::speed::SpeedController::new`] calls.

use super::SpeedError;

/// All tunables of the speed strategies, the PID and the switching law.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct SpeedParams {
    /// k1 of eq. (13), lever-plane gain, in (m/s)/s. Range [0, 1], default 0.05.
    /// OUR reading: (13) is a discrete step of unstated period; we apply it as a rate,
    /// u_com += k1·f1·dt, so the behaviour does not depend on the tick rate. 0.05 m/s² moves u_com
    /// across the whole band [1.8, 2.5] m/s in 14 s at |f1| ≈ 1 — about the duration of a 90° turn
    /// at 6 °/s, and slower than the ~0.06 m/s² the vehicle can decelerate on drag alone at 2.5 m/s.
    pub k1_mps2: f64,
    /// k2 of eq. (17), vertical-plane gain, in (m/s)/s, applied as a rate like `k1_mps2`.
    /// Range [0, 1], default 0.05 (same reasoning as k1).
    pub k2_mps2: f64,
    /// m of eq. (14): the yaw-rate bound |r̂| ≤ m, in deg/s. Range [0.5, 60], default 6.
    /// OUR reading: r̂ in deg/s (a 5 t AUV at 2 m/s turns at 3–6 °/s; m = 6 °/s puts the neutral
    /// point k = m/2 = 3 °/s in the middle of that range; in rad/s, m would be ≈ 0.1).
    pub m_yaw_dps: f64,
    /// c of eq. (18): centre of the generalised bell in q̂, in deg/s. Range [−20, 20], default 0
    /// (largest speed change when the pitch rate is small, fading while the vehicle pitches hard).
    pub c_pitch_dps: f64,
    /// Width of the bell in eq. (18), in deg/s. Range [0.1, 50], default 4 (the paper's constant 4,
    /// read as deg/s: half amplitude at |q̂ − c| = 4 °/s, a typical pitch rate of this vehicle).
    pub bell_width_dps: f64,
    /// ε1 of eq. (18): |Δθ| dead band around the pitch bound, in degrees. Range [0, 10], default 2.
    pub eps1_deg: f64,
    /// ε2 of eq. (18): |ŵ| dead band that says "not manoeuvring vertically", in m/s.
    /// Range [0, 0.5], default 0.03 (body heave in a pitch transient of this vehicle is ~0.05–0.2 m/s).
    pub eps2_mps: f64,
    /// θ_min of eq. (18), lower pitch bound (nose down, NED/MAVLink sign), in degrees.
    /// Range [−45, 0], default −25 (§4.2, §5).
    pub theta_min_deg: f64,
    /// θ_max of eq. (18), upper pitch bound (nose up), in degrees. Range [0, 45], default 25.
    pub theta_max_deg: f64,
    /// u_min of eq. (20), in m/s. Range [0.5, 3], default 1.8 (§5).
    pub u_min_mps: f64,
    /// u_max of eq. (20), in m/s. Range [0.5, 4], default 2.5 (§5).
    pub u_max_mps: f64,
    /// Proportional gain of eq. (16), in N/(m/s). Range [0, 50 000], default 6500.
    /// Designed on m_eff·u̇ = T − 55.4·u|u| linearised at 2 m/s (m_eff = 5650 kg, d = 221.6 N/(m/s)):
    /// PI poles with ω_n = 0.4 rad/s, ζ = 1.5 ⇒ Kp = 2ζω_n·m_eff − d ≈ 6558, Ki = ω_n²·m_eff ≈ 904;
    /// rounded. The PI zero (Ki/Kp ≈ 0.14) nearly cancels the slow pole, so a setpoint step settles
    /// with a few per cent overshoot (see the unit test).
    pub kp_n_per_mps: f64,
    /// Integral gain of eq. (16), in N/m (N per (m/s)·s). Range [0, 10 000], default 900.
    pub ki_n_per_m: f64,
    /// Derivative gain of eq. (16), in N/(m/s²), acting on the filtered measurement −dû/dt (not on
    /// the error, so u_com steps do not kick). Range [0, 20 000], default 0: the surge plant is first
    /// order, the derivative only adds apparent mass and noise.
    pub kd_n_per_mps2: f64,
    /// Time constant of the first-order filter on the derivative term, in s. Range [0.01, 10],
    /// default 0.5.
    pub d_filter_s: f64,
    /// Lower thrust bound of eq. (16), in N. Range [−2000, 2000], default 0 (no reverse thrust).
    pub thrust_min_n: f64,
    /// Upper thrust bound of eq. (16), in N. Range [0, 5000], default 2000 (§5).
    pub thrust_max_n: f64,
    /// Minimum time between two strategy switches (dwell time), in s. Range [0, 60], default 2.
    /// Bounds the switching rate at 1/dwell; 0 reproduces the paper's (27) without a dwell.
    pub dwell_s: f64,
    /// SPD_CRUISE: the speed held by the `pid` baseline, and the initial u_com, in m/s.
    /// Range [0.5, 4], default 2.0 (the middle of the band; steady thrust 55.4·2² ≈ 222 N).
    pub spd_cruise_mps: f64,
    /// THR_CRUISE: the thrust held by the `thrust` baseline, in N. Range [0, 5000], default 222
    /// (the steady thrust at SPD_CRUISE without current, so both baselines cruise alike).
    pub thr_cruise_n: f64,
    /// Weight w_1 (lever plane) of eq. (23). Range [0, 1], default 1/3. The weights must sum to 1.
    pub w_lever: f64,
    /// Weight w_2 (vertical plane) of eq. (23). Range [0, 1], default 1/3.
    pub w_vertical: f64,
    /// Weight w_3 (speed kept) of eq. (23). Range [0, 1], default 1/3.
    pub w_kept: f64,
    /// Largest dt accepted by one tick, in s; a larger gap is integrated as this value (after a
    /// dropout we do not integrate seconds of stale error at once). Range [0.001, 5], default 0.5.
    pub max_dt_s: f64,
    /// Switching rule (`SPD_SW_RULE`): 0 = (27) as printed (leave σ only when χᵀQ_σχ > 0),
    /// 1 = min-projection (argmin at every tick, subject to the dwell time). Range [0, 1], default 1:
    /// under the decomposition reading ([`crate::speed::switching`]) each Q_i is ≤ 0, so the printed
    /// (27) never fires and would keep σ(t0) all mission.
    pub sw_rule: f64,
    /// Tie band of the argmin (26) (`SPD_SW_TIE`), in units of the forms χ̃ᵀQ_iχ̃: forms within this
    /// of the minimum count as equal and go to the lowest σ. Range [0, 100], default 3 = the form
    /// −|χ̃_i|²/w_i of a plane at one design scale (|χ̃_i| = 1) with w_i = 1/3: a plane must be excited
    /// beyond its design scale before it takes σ from a lower-numbered strategy.
    pub sw_tie: f64,
    /// Scale of the speed error û − u_com in χ̃ (`SPD_SW_ESCALE`), m/s. Range [0.01, 2], default 0.1:
    /// the kept strategy takes over when the vehicle lags its command by more than ~0.1 m/s (the
    /// thruster bound of §4.3) and that lag dominates the other planes.
    pub sw_e_scale_mps: f64,
}

impl Default for SpeedParams {
    fn default() -> Self {
        Self {
            k1_mps2: 0.05,
            k2_mps2: 0.05,
            m_yaw_dps: 6.0,
            c_pitch_dps: 0.0,
            bell_width_dps: 4.0,
            eps1_deg: 2.0,
            eps2_mps: 0.03,
            theta_min_deg: -25.0,
            theta_max_deg: 25.0,
            u_min_mps: 1.8,
            u_max_mps: 2.5,
            kp_n_per_mps: 6500.0,
            ki_n_per_m: 900.0,
            kd_n_per_mps2: 0.0,
            d_filter_s: 0.5,
            thrust_min_n: 0.0,
            thrust_max_n: 2000.0,
            dwell_s: 2.0,
            spd_cruise_mps: 2.0,
            thr_cruise_n: 222.0,
            w_lever: 1.0 / 3.0,
            w_vertical: 1.0 / 3.0,
            w_kept: 1.0 / 3.0,
            max_dt_s: 0.5,
            sw_rule: 1.0,
            sw_tie: 3.0,
            sw_e_scale_mps: 0.1,
        }
    }
}

impl SpeedParams {
    /// (name, value, min, max) of every field, for range checks and the later parameter table.
    pub fn ranges(&self) -> [(&'static str, f64, f64, f64); 27] {
        [
            ("k1_mps2", self.k1_mps2, 0.0, 1.0),
            ("k2_mps2", self.k2_mps2, 0.0, 1.0),
            ("m_yaw_dps", self.m_yaw_dps, 0.5, 60.0),
            ("c_pitch_dps", self.c_pitch_dps, -20.0, 20.0),
            ("bell_width_dps", self.bell_width_dps, 0.1, 50.0),
            ("eps1_deg", self.eps1_deg, 0.0, 10.0),
            ("eps2_mps", self.eps2_mps, 0.0, 0.5),
            ("theta_min_deg", self.theta_min_deg, -45.0, 0.0),
            ("theta_max_deg", self.theta_max_deg, 0.0, 45.0),
            ("u_min_mps", self.u_min_mps, 0.5, 3.0),
            ("u_max_mps", self.u_max_mps, 0.5, 4.0),
            ("kp_n_per_mps", self.kp_n_per_mps, 0.0, 50_000.0),
            ("ki_n_per_m", self.ki_n_per_m, 0.0, 10_000.0),
            ("kd_n_per_mps2", self.kd_n_per_mps2, 0.0, 20_000.0),
            ("d_filter_s", self.d_filter_s, 0.01, 10.0),
            ("thrust_min_n", self.thrust_min_n, -2000.0, 2000.0),
            ("thrust_max_n", self.thrust_max_n, 0.0, 5000.0),
            ("dwell_s", self.dwell_s, 0.0, 60.0),
            ("spd_cruise_mps", self.spd_cruise_mps, 0.5, 4.0),
            ("thr_cruise_n", self.thr_cruise_n, 0.0, 5000.0),
            ("w_lever", self.w_lever, 0.0, 1.0),
            ("w_vertical", self.w_vertical, 0.0, 1.0),
            ("w_kept", self.w_kept, 0.0, 1.0),
            ("max_dt_s", self.max_dt_s, 0.001, 5.0),
            ("sw_rule", self.sw_rule, 0.0, 1.0),
            ("sw_tie", self.sw_tie, 0.0, 100.0),
            ("sw_e_scale_mps", self.sw_e_scale_mps, 0.01, 2.0),
        ]
    }

    /// Range checks plus the cross-field conditions (u_min < u_max, thrust_min < thrust_max,
    /// weights summing to 1).
    pub fn validate(&self) -> Result<(), SpeedError> {
        for (name, value, min, max) in self.ranges() {
            if !value.is_finite() || value < min || value > max {
                return Err(SpeedError::OutOfRange { name, value, min, max });
            }
        }
        if self.u_min_mps >= self.u_max_mps {
            return Err(SpeedError::Inconsistent("u_min_mps must be below u_max_mps"));
        }
        if self.thrust_min_n >= self.thrust_max_n {
            return Err(SpeedError::Inconsistent("thrust_min_n must be below thrust_max_n"));
        }
        if self.spd_cruise_mps < self.u_min_mps || self.spd_cruise_mps > self.u_max_mps {
            return Err(SpeedError::Inconsistent("spd_cruise_mps must lie within [u_min_mps, u_max_mps]"));
        }
        let w = self.w_lever + self.w_vertical + self.w_kept;
        if (w - 1.0).abs() > 1e-9 {
            return Err(SpeedError::Inconsistent("w_lever + w_vertical + w_kept must be 1"));
        }
        Ok(())
    }
}
