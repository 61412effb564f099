//! The autopilot's one declarative parameter table (ArduPilot style: one named, documented, bounded
//! value per tunable), carried on the wire as MAV_PARAM_TYPE_REAL32.
//!
//! The table is written once, in the `param_table!` invocation below (auv-mavlink's); it generates
//! both the [`TABLE`] of [`ParamDef`]s (name, unit, bounds, default, live, description — what
//! PARAM_VALUE and a ground station need) and the typed index [`P`] the autopilot reads with
//! [`ParamSet::value`], so a parameter cannot be added to one and forgotten in the other. Every row is
//! `live`: the autopilot reads its parameters where it uses them, so a PARAM_SET applies at the next
//! control step. The order is fixed: it is PARAM_VALUE.param_index.
//!
//! Defaults and why (vehicle: the 5.3 m, 5.4 t NPS AUV at ~2 m/s; see `autopilot` for the loops):
//! - `SP_TIMEOUT_S` 1 s: PX4's COM_OF_LOSS_T default for an offboard setpoint stream.
//! - `CRUISE_SPEED` 2 m/s: the middle of the paper's 1.8–2.5 m/s band.
//! - The cruise-speed loop's parameters are `CRUISE_*`, next to `CRUISE_SPEED` (ArduPilot Rover's
//!   name for the speed it holds itself), not `SPD_*`: the companion's `SPD_*` (component 191) belong
//!   to its own speed controller and differ in meaning and units.
//! - `CRUISE_FF` 55.4 N/(m/s)²: trim thrust T = 55.43·u² of the NPS AUV without current (reference
//!   figures), so the cruise-speed PID only corrects the residual (current, turns, dives).
//! - `CRUISE_KP`/`CRUISE_KI`: the surge mass incl. added mass is ≈ 6 000 kg; KP 600 N/(m/s) gives a
//!   ≈ 10 s speed time constant (no thrust saturation on a 0.2 m/s step), KI 30 N/m removes the bias
//!   from the current and drag-model error in ≈ 20 s. `CRUISE_KD` acts on the measured acceleration,
//!   so its unit is N/(m/s²) = N·s²/m.
//! - Heading: the yaw time constant (I_z + added)/|N_r| is ≈ 1.6 s at 2 m/s; KP 1 rad/rad saturates the
//!   30° rudder on a 30° error, KD 1.5 s adds damping on the measured yaw rate, a small KI trims the
//!   asymmetry from the current and the Munk moment.
//! - Depth → pitch: KP 0.04 rad/m reaches the 25° pitch bound for errors over ≈ 11 m, KD on the
//!   measured vertical speed damps the approach. `DEPTH_I_ZONE_M` 1 m: the integral (KI 0.0005,
//!   capped at 0.1 rad) only trims a bias near the target depth; without the zone it charged to its
//!   cap on the unsaturated approach to 170 m (KD cancels most of KP there) and the vehicle crept
//!   1.7 m past 170 m, and 1.9 m above the surface after the final ascent (Table 1, docs/metrics.md);
//!   with it 0.2–0.3 m and 0.16 m, the depth held on the survey legs unchanged (RMS 0.04–0.06 m), the
//!   approach to the surface slower (the mission ≈ 15 s longer). Pitch → stern plane:
//!   KP 3, KD 3 s, KI 0.3 /s trims the metacentric restoring moment (W·z_G ≈ 3.3 kN·m/rad) at ±25°
//!   pitch (the pitch overshoots the 25° command by ≈ 1° at the start of the final ascent).
//! - `LOS_LOOKAHEAD_M` 25 m (≈ 5 hull lengths) and `WP_RADIUS_M` 15 m: the Table 1 comb has 90° turns
//!   150 m apart at ~2 m/s. A radius of the order of the turning radius starts the turn early enough
//!   to meet the next leg; the "passed the end of the leg" rule means a missed radius never makes it
//!   circle. Measured on Table 1 (free-running test): the first report definition of the overlength
//!   along x/y (max distance from the new leg's line from the switch on, as
//!   `sitl/tests/free_mission.rs` still prints it) is ≈ radius + 3 m (it counts from the switch,
//!   when the vehicle is still one radius from the new leg): 13 m at 10 m, 17–18 m at 15 m, 22–23 m at 20 m, 18 m at 5 m (the turn then overshoots the
//!   new leg); the peak roll in the turns falls from 22° (10 m) to 17° (20 m). The lookahead barely
//!   changes the overshoot (15–40 m: ±0.5 m) and trades RMS cross-track (2.7 m at 15 m, 4.6 m at
//!   40 m) against roll; 25 m is the middle.
//! - `WP_DEPTH_TOL_M` 2 m: the final item must also be reached in depth (the ascent to the surface);
//!   intermediate items are accepted horizontally, because Table 1's dive (170 m over 200 m, 40°)
//!   cannot be flown at the 25° pitch bound: the vehicle keeps diving on the next leg.
//! - `PITCH_MAX_DEG` 25: the paper's pitch bound. `SEA_FLOOR_M` 200: Table 1's sea depth.

pub use auv_mavlink::{ParamDef, ParamError, ParamSet};

auv_mavlink::param_table! {
    SP_TIMEOUT_S:   "SP_TIMEOUT_S",    "s",         0.1, 60.0,    1.0,    live, "Companion speed setpoint stream is stale after this long (simulated time); then the cruise-speed PID takes over";
    CRUISE_SPEED:   "CRUISE_SPEED",    "m/s",       0.3, 5.0,     2.0,    live, "Cruise surge speed over ground for the autopilot's own speed control";
    CRUISE_FF:      "CRUISE_FF",       "N/(m/s)^2", 0.0, 500.0,   55.4,   live, "Cruise-speed feed-forward: thrust = CRUISE_FF*u^2 at the demanded speed u (NPS AUV trim)";
    CRUISE_KP:      "CRUISE_KP",       "N/(m/s)",   0.0, 10000.0, 600.0,  live, "Cruise-speed PID proportional gain";
    CRUISE_KI:      "CRUISE_KI",       "N/m",       0.0, 5000.0,  30.0,   live, "Cruise-speed PID integral gain";
    CRUISE_KD:      "CRUISE_KD",       "N.s^2/m",   0.0, 10000.0, 0.0,    live, "Cruise-speed PID derivative gain (on measured acceleration)";
    CRUISE_I_MAX:   "CRUISE_I_MAX",    "N",         0.0, 2000.0,  600.0,  live, "Cruise-speed PID integrator authority";
    HDG_KP:         "HDG_KP",          "rad/rad",   0.0, 20.0,    1.0,    live, "Heading PID proportional gain (rudder per heading error)";
    HDG_KI:         "HDG_KI",          "1/s",       0.0, 5.0,     0.02,   live, "Heading PID integral gain";
    HDG_KD:         "HDG_KD",          "s",         0.0, 50.0,    1.5,    live, "Heading PID derivative gain (on measured yaw rate)";
    HDG_I_MAX:      "HDG_I_MAX",       "rad",       0.0, 0.6,     0.1,    live, "Heading PID integrator authority (rudder)";
    DEPTH_KP:       "DEPTH_KP",        "rad/m",     0.0, 2.0,     0.04,   live, "Depth PID proportional gain (pitch command per depth error)";
    DEPTH_KI:       "DEPTH_KI",        "rad/(m.s)", 0.0, 0.5,     0.0005, live, "Depth PID integral gain";
    DEPTH_KD:       "DEPTH_KD",        "rad.s/m",   0.0, 20.0,    0.4,    live, "Depth PID derivative gain (on measured vertical speed)";
    DEPTH_I_MAX:    "DEPTH_I_MAX",     "rad",       0.0, 0.8,     0.1,    live, "Depth PID integrator authority (pitch)";
    PITCH_KP:       "PITCH_KP",        "rad/rad",   0.0, 20.0,    3.0,    live, "Pitch PID proportional gain (stern plane per pitch error)";
    PITCH_KI:       "PITCH_KI",        "1/s",       0.0, 5.0,     0.3,    live, "Pitch PID integral gain";
    PITCH_KD:       "PITCH_KD",        "s",         0.0, 50.0,    3.0,    live, "Pitch PID derivative gain (on measured pitch rate)";
    PITCH_I_MAX:    "PITCH_I_MAX",     "rad",       0.0, 0.6,     0.3,    live, "Pitch PID integrator authority (stern plane)";
    PITCH_MAX_DEG:  "PITCH_MAX_DEG",   "deg",       1.0, 45.0,    25.0,   live, "Pitch command bound of the depth loop (paper: 25 deg)";
    LOS_LOOKAHEAD:  "LOS_LOOKAHEAD_M", "m",         1.0, 1000.0,  25.0,   live, "Line-of-sight guidance lookahead distance";
    WP_RADIUS_M:    "WP_RADIUS_M",     "m",         1.0, 1000.0,  15.0,   live, "Horizontal acceptance radius (a waypoint's param2 overrides it when > 0)";
    WP_DEPTH_TOL_M: "WP_DEPTH_TOL_M",  "m",         0.1, 100.0,   2.0,    live, "Depth tolerance for accepting the last waypoint (the final ascent)";
    SEA_FLOOR_M:    "SEA_FLOOR_M",     "m",         1.0, 11000.0, 200.0,  live, "Sea floor depth: deeper waypoints are refused, depth commands clamped";
    DEPTH_I_ZONE:   "DEPTH_I_ZONE_M",  "m",         0.0, 200.0,   1.0,    live, "Depth PID integrates only while the depth error is within this (0: at any error)";
}

/// The autopilot's parameters at their defaults (the set, its checks and the parameter protocol
/// are `auv-mavlink`'s, shared with the companion).
pub fn defaults() -> ParamSet {
    ParamSet::new(TABLE)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_is_well_formed() {
        let set = defaults();
        assert_eq!(set.len(), TABLE.len());
        assert!(!set.is_empty());
        for (i, d) in TABLE.iter().enumerate() {
            assert!(d.name.len() <= 16, "{} longer than 16", d.name);
            assert!(d.name.chars().all(|c| c.is_ascii_uppercase() || c.is_ascii_digit() || c == '_'), "{}", d.name);
            assert!(d.min.is_finite() && d.max.is_finite() && d.min <= d.default && d.default <= d.max, "{d}");
            assert!(!d.unit.is_empty() && !d.description.is_empty(), "{}", d.name);
            assert_eq!(set.index_of(d.name), Some(i), "duplicate name {}", d.name);
            assert_eq!(set.get(i), Some(d.default));
        }
        assert_eq!(set.value(P::SP_TIMEOUT_S), 1.0);
        assert_eq!(set.value(P::PITCH_MAX_DEG), 25.0);
        assert_eq!(set.value(P::SEA_FLOOR_M), 200.0);
        assert_eq!(TABLE[P::LOS_LOOKAHEAD as usize].name, "LOS_LOOKAHEAD_M");
        assert_eq!(set.def(TABLE.len()), None);
        assert_eq!(set.get(TABLE.len()), None);
    }

    #[test]
    fn set_refuses_out_of_range_and_non_finite_and_keeps_the_old_value() {
        let mut set = defaults();
        assert_eq!(set.set("CRUISE_SPEED", 2.3), Ok(2.3));
        for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY, 100.0, 0.0, -1.0] {
            let e = set.set("CRUISE_SPEED", bad).unwrap_err();
            assert!(matches!(e, ParamError::OutOfRange { name: "CRUISE_SPEED", .. }), "{e}");
            assert_eq!(set.value(P::CRUISE_SPEED), f64::from(2.3f32));
        }
        assert_eq!(set.set("NO_SUCH_PARAM", 1.0), Err(ParamError::Unknown("NO_SUCH_PARAM".into())));
        // a 16-byte param_id with NUL padding, and lower case
        assert_eq!(set.set("sp_timeout_s\0\0\0\0", 2.0), Ok(2.0));
        assert_eq!(set.value(P::SP_TIMEOUT_S), 2.0);
        // bounds are inclusive
        assert_eq!(set.set("PITCH_MAX_DEG", 45.0), Ok(45.0));
        assert!(set.set("PITCH_MAX_DEG", 45.01).is_err());
    }
}
