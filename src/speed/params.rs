//! Tunables of the speed module (eq. 13–27), one plain `f64` field each, read from the companion's
//! parameter table.
//!
//! Name, unit, range, default and whether a PARAM_SET applies at once are written once, in the
//! table row of [`crate::params`] (`SPD_*`, `THR_CRUISE`). The `speed_params!` list below only maps
//! each field to its row (`field: ROW`) and says what the field means and why its default is what it
//! is; from it come the struct, [`SpeedParams::from_set`] (the values of a [`ParamSet`], by the
//! generated index [`P`]), [`SpeedParams::default`] (the table's defaults), the ranges that
//! [`SpeedParams::validate`] checks (the table's, for a struct built by hand in tests and benches)
//! and [`SpeedParams::reads`] (which rows a live change must rebuild the controller for).
//! [`crate::speed::SpeedController::new`] calls `validate`.

use auv_mavlink::ParamSet;

use super::SpeedError;
use crate::params::{self, P};

/// Declares [`SpeedParams`]: each field with its docs and the table row it is read from.
macro_rules! speed_params {
    ($( $(#[$doc:meta])* $field:ident: $row:ident, )*) => {
        /// All tunables of the speed strategies, the PID and the switching law (SI units as the
        /// field names say; the table's units).
        #[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
        #[serde(default)]
        pub struct SpeedParams {
            $( $(#[$doc])* pub $field: f64, )*
        }

        impl SpeedParams {
            /// (field, table row) of every field, in declaration order.
            pub const FIELDS: &'static [(&'static str, P)] = &[$( (stringify!($field), P::$row), )*];

            /// Every field as read from `set` (the value as written: [`params::get_decimal`]).
            fn read(set: &ParamSet) -> Self {
                Self { $( $field: params::get_decimal(set, P::$row), )* }
            }

            /// (field, value, table row) of every field.
            fn values(&self) -> [(&'static str, f64, P); [$(stringify!($field)),*].len()] {
                [$( (stringify!($field), self.$field, P::$row), )*]
            }
        }
    };
}

speed_params! {
    /// k1 of eq. (13), lever-plane gain, in (m/s)/s.
    /// OUR reading: (13) is a discrete step of unstated period; we apply it as a rate,
    /// u_com += k1·f1·dt, so the behaviour does not depend on the tick rate. 0.05 m/s² moves u_com
    /// across the whole band [1.8, 2.5] m/s in 14 s at |f1| ≈ 1 — about the duration of a 90° turn
    /// at 6 °/s, and slower than the ~0.06 m/s² the vehicle can decelerate on drag alone at 2.5 m/s.
    k1_mps2: SPD_K1,
    /// k2 of eq. (17), vertical-plane gain, in (m/s)/s, applied as a rate like `k1_mps2` (same
    /// reasoning for its default).
    k2_mps2: SPD_K2,
    /// m of eq. (14): the yaw-rate bound |r̂| ≤ m, in deg/s.
    /// OUR reading: r̂ in deg/s (a 5 t AUV at 2 m/s turns at 3–6 °/s; m = 6 °/s puts the neutral
    /// point k = m/2 = 3 °/s in the middle of that range; in rad/s, m would be ≈ 0.1).
    m_yaw_dps: SPD_M_YAW,
    /// c of eq. (18): centre of the generalised bell in q̂, in deg/s. Default 0: the largest speed
    /// change when the pitch rate is small, fading while the vehicle pitches hard.
    c_pitch_dps: SPD_C_PITCH,
    /// Width of the bell in eq. (18), in deg/s. Default 4: the paper's constant 4, read as deg/s
    /// (half amplitude at |q̂ − c| = 4 °/s, a typical pitch rate of this vehicle).
    bell_width_dps: SPD_BELL_W,
    /// ε1 of eq. (18): |Δθ| dead band around the pitch bound, in degrees.
    eps1_deg: SPD_EPS1,
    /// ε2 of eq. (18): |ŵ| dead band that says "not manoeuvring vertically", in m/s. Default 0.03:
    /// body heave in a pitch transient of this vehicle is ~0.05–0.2 m/s.
    eps2_mps: SPD_EPS2,
    /// θ_min of eq. (18), lower pitch bound (nose down, NED/MAVLink sign), in degrees (§4.2, §5).
    theta_min_deg: SPD_THETA_MIN,
    /// θ_max of eq. (18), upper pitch bound (nose up), in degrees.
    theta_max_deg: SPD_THETA_MAX,
    /// u_min of eq. (20), in m/s (§5).
    u_min_mps: SPD_U_MIN,
    /// u_max of eq. (20), in m/s (§5).
    u_max_mps: SPD_U_MAX,
    /// Proportional gain of eq. (16), in N/(m/s).
    /// Designed on m_eff·u̇ = T − 55.4·u|u| linearised at 2 m/s (m_eff = 5650 kg, d = 221.6 N/(m/s)):
    /// PI poles with ω_n = 0.4 rad/s, ζ = 1.5 ⇒ Kp = 2ζω_n·m_eff − d ≈ 6558, Ki = ω_n²·m_eff ≈ 904;
    /// rounded to 6500 and 900. The PI zero (Ki/Kp ≈ 0.14) nearly cancels the slow pole, so a
    /// setpoint step settles with a few per cent overshoot (see the unit test).
    kp_n_per_mps: SPD_KP,
    /// Integral gain of eq. (16), in N/m (N per (m/s)·s); see `kp_n_per_mps`.
    ki_n_per_m: SPD_KI,
    /// Derivative gain of eq. (16), in N/(m/s²), acting on the filtered measurement −dû/dt (not on
    /// the error, so u_com steps do not kick). Default 0: the surge plant is first order, the
    /// derivative only adds apparent mass and noise.
    kd_n_per_mps2: SPD_KD,
    /// Time constant of the first-order filter on the derivative term, in s.
    d_filter_s: SPD_D_FILT,
    /// Lower thrust bound of eq. (16), in N (default: no reverse thrust).
    thrust_min_n: SPD_THR_MIN,
    /// Upper thrust bound of eq. (16), in N (§5).
    thrust_max_n: SPD_THR_MAX,
    /// Minimum time between two strategy switches (dwell time), in s. Bounds the switching rate at
    /// 1/dwell; 0 reproduces the paper's (27) without a dwell.
    dwell_s: SPD_DWELL,
    /// SPD_CRUISE: the speed held by the `pid` baseline, and the initial u_com, in m/s. Default: the
    /// middle of the band (steady thrust 55.4·2² ≈ 222 N).
    spd_cruise_mps: SPD_CRUISE,
    /// THR_CRUISE: the thrust held by the `thrust` baseline, in N. Default: the steady thrust at
    /// SPD_CRUISE without current, so both baselines cruise alike.
    thr_cruise_n: THR_CRUISE,
    /// Weight w_1 (lever plane) of eq. (23). The three weights must sum to 1
    /// ([`SpeedParams::from_set`] normalises the table's, whose 1/3 is not exact in REAL32).
    w_lever: SPD_W_LEVER,
    /// Weight w_2 (vertical plane) of eq. (23).
    w_vertical: SPD_W_VERT,
    /// Weight w_3 (speed kept) of eq. (23).
    w_kept: SPD_W_KEPT,
    /// Largest dt accepted by one tick, in s; a larger gap is integrated as this value (after a
    /// dropout we do not integrate seconds of stale error at once).
    max_dt_s: SPD_MAX_DT,
    /// Switching rule (`SPD_SW_RULE`): 0 = (27) as printed (leave σ only when χᵀQ_σχ > 0),
    /// 1 = min-projection (argmin at every tick, subject to the dwell time). Default 1: under the
    /// decomposition reading ([`crate::speed::switching`]) each Q_i is ≤ 0, so the printed (27)
    /// never fires and would keep σ(t0) all mission.
    sw_rule: SPD_SW_RULE,
    /// Tie band of the argmin (26) (`SPD_SW_TIE`), in units of the forms χ̃ᵀQ_iχ̃: forms within this
    /// of the minimum count as equal and go to the lowest σ. Default 3 = the form −|χ̃_i|²/w_i of a
    /// plane at one design scale (|χ̃_i| = 1) with w_i = 1/3: a plane must be excited beyond its
    /// design scale before it takes σ from a lower-numbered strategy.
    sw_tie: SPD_SW_TIE,
    /// Scale of the speed error û − u_com in χ̃ (`SPD_SW_ESCALE`), m/s. Default 0.1: the kept
    /// strategy takes over when the vehicle lags its command by more than ~0.1 m/s (the thruster
    /// bound of §4.3) and that lag dominates the other planes.
    sw_e_scale_mps: SPD_SW_ESCALE,
}

impl Default for SpeedParams {
    /// The table's defaults.
    fn default() -> Self {
        Self::from_set(&params::defaults())
    }
}

impl SpeedParams {
    /// The speed controller's parameters in `set`, weights normalised to sum to 1 (equal weights
    /// if all three are 0).
    pub fn from_set(set: &ParamSet) -> Self {
        let mut p = Self::read(set);
        let sum = p.w_lever + p.w_vertical + p.w_kept;
        (p.w_lever, p.w_vertical, p.w_kept) = if sum > 0.0 {
            (p.w_lever / sum, p.w_vertical / sum, 1.0 - p.w_lever / sum - p.w_vertical / sum)
        } else {
            (1.0 / 3.0, 1.0 / 3.0, 1.0 / 3.0)
        };
        p
    }

    /// Whether the field values depend on table row `index` (a live change of it must rebuild the
    /// speed controller).
    pub fn reads(index: usize) -> bool {
        Self::FIELDS.iter().any(|(_, p)| *p as usize == index)
    }

    /// (field, value, min, max) of every field, the bounds from its table row.
    pub fn ranges(&self) -> impl Iterator<Item = (&'static str, f64, f64, f64)> {
        self.values().into_iter().map(|(name, v, p)| (name, v, params::decimal(p.def().min), params::decimal(p.def().max)))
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
