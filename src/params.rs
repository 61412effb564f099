//! Every tunable of `auvspeed run` in one declarative table (name ≤ 16 chars, unit, range, default,
//! when a PARAM_SET applies, description), built on [`auv_mavlink::ParamSet`]: loaded from
//! `params/speed.parm` (ArduPilot `NAME VALUE`; an unknown name, an out-of-range value or a name set
//! twice is an error naming the line(s); a parameter the file does not name keeps its table default) and served over the
//! MAVLink parameter protocol as component 191 (REAL32).
//!
//! The `param_table!` invocation below (auv-mavlink's) is the only place a parameter is declared: it
//! generates the [`TABLE`] (what PARAM_VALUE, the `.parm` loader, the defaults, the range checks and
//! docs/parameters.md use) and the typed index [`P`] the companion reads. The order is
//! PARAM_VALUE.param_index and must only grow at the end.
//!
//! Groups:
//! - `SPD_*` (but the rates below), `THR_CRUISE`: the speed strategies, PID and switching law of
//!   eq. (13)–(27), read into [`crate::speed::SpeedParams`] (whose field docs say why the defaults
//!   are what they are) by [`SpeedParams::from_set`](crate::speed::SpeedParams::from_set). The three
//!   switching weights are normalised to sum to 1 there because 1/3 is not exact in REAL32.
//! - Rates and timeouts of the companion: `SPD_CTRL_HZ` (telemetry interval requested with
//!   SET_MESSAGE_INTERVAL for ATTITUDE, LOCAL_POSITION_NED, SERVO_OUTPUT_RAW; 50 Hz = the SITL's control
//!   rate), `SPD_SP_HZ` (setpoint rate on vehicle time; in lockstep one per ATTITUDE), `SPD_NVF_HZ`
//!   (NAMED_VALUE_FLOAT telemetry for a GCS, 0 = off), `SPD_NAV_TMO_S` (wall time without vehicle
//!   telemetry after which the companion stops commanding: 1 s, PX4's COM_OF_LOSS_T),
//!   `SPD_MEAS_TMO_S` (a velocity or actuator sample older than this, on vehicle time, is not used:
//!   the observer predicts only).
//! - `SPD_VEL_SRC`, `SPD_DVL_TMO_S`: where u, v, w come from. 0 (default): the autopilot's
//!   LOCAL_POSITION_NED velocity, y = [u, v, w, q, r] every step. 1: the DVL's ODOMETRY from
//!   component 158 (5 Hz in auv-sitl) with the gyros of ATTITUDE; while the DVL is locked and its
//!   last sample is at most `SPD_DVL_TMO_S` old the observer runs with C = I, else on the gyros
//!   alone with the gains of `observer_gains_gyros.toml` (docs/observer-dvl.md).
//! - `SPD_AID`: with `SPD_VEL_SRC` 1, whether the companion aids the autopilot's dead reckoning
//!   through a dropout with its estimate (ODOMETRY from component 191, docs/mavlink.md §10.2).
//!   Off by default: it changes the vehicle's navigation, which its operator decides (and the
//!   dropout figures of docs/observer-dvl.md §5–6 were flown without it).
//! - `SPD_DVL_WT`: with `SPD_VEL_SRC` 1, whether a water-track velocity (relative to the water)
//!   plus the held current estimate stands in for the bottom track while bottom lock is lost.
//! - `SPD_DVL_QMIN`: with `SPD_VEL_SRC` 1, the lowest ODOMETRY `quality` (1..100, worst..best)
//!   taken; a sample below it is rejected, as ArduPilot and PX4 do, not weighed.
//! - `OBS_NU_R`: whether the observer's model is evaluated in the current estimate (Fossen's
//!   ν_r = ν − ν_c, [`crate::observer::WaterCurrent`]): 1 (default) with the DVL (`SPD_VEL_SRC` 1),
//!   2 always, 0 never (the still-water model, the unknown input carrying the current).
//! - `SPD_RATE_SRC`: the q, r the speed law reads: the gyros (default) or the observer's estimate
//!   (the paper's x̂), [`crate::companion`]'s `rates_for_law` says why.
//! - `OBS_*`: the observer's adaptation gains and leakage (eq. 11) and its premise ranges (eq. 3,
//!   8); defaults are [`crate::observer::ObserverParams::default`] and
//!   [`crate::observer::PremiseRanges::default`] (checked by a unit test). They are read at start-up
//!   only (the T-S vertex matrices and the LMI gains depend on the premise ranges; a changed range
//!   makes the shipped gains file stale, which start-up refuses).
//!
//! Live changes over PARAM_SET (the `live` / `start` column): rows marked `live` take effect at once
//! — rates and timeouts are read where they are used; a row that [`crate::speed::SpeedParams`] reads
//! rebuilds the speed controller, so its PID restarts bumplessly from `THR_CRUISE` and u_com from
//! `SPD_CRUISE`, and a set that makes the speed parameters inconsistent (e.g. `SPD_U_MIN` ≥
//! `SPD_U_MAX`) is refused and the old value echoed. Rows marked `start` are stored and echoed but
//! read at the next start, as ArduPilot does with its "reboot required" parameters: the running
//! companion reads them from the set it started with (`Core::p`), and a STATUSTEXT says a restart
//! applies the new value. An `enum` or `bool` row takes whole numbers only (PARAM_SET and `.parm`).

use auv_mavlink::ParamSet;

use crate::observer::{ObserverParams, PremiseRanges};

auv_mavlink::param_table! {
    // ---- speed strategies, eq. (13)-(21)
    SPD_K1:         "SPD_K1",         "m/s^2",   0.0,     1.0,     0.05,     live,  "k1 of eq. (13): lever-plane gain, applied as a rate u_com += k1*f1*dt";
    SPD_K2:         "SPD_K2",         "m/s^2",   0.0,     1.0,     0.05,     live,  "k2 of eq. (17): vertical-plane gain, applied as a rate";
    SPD_M_YAW:      "SPD_M_YAW",      "deg/s",   0.5,     60.0,    6.0,      live,  "m of eq. (14): yaw-rate bound |r| <= m";
    SPD_C_PITCH:    "SPD_C_PITCH",    "deg/s",   -20.0,   20.0,    0.0,      live,  "c of eq. (18): centre of the bell in pitch rate q";
    SPD_BELL_W:     "SPD_BELL_W",     "deg/s",   0.1,     50.0,    4.0,      live,  "Width of the bell of eq. (18) in q (the paper's constant 4)";
    SPD_EPS1:       "SPD_EPS1",       "deg",     0.0,     10.0,    2.0,      live,  "eps1 of eq. (18): pitch dead band around the pitch bound";
    SPD_EPS2:       "SPD_EPS2",       "m/s",     0.0,     0.5,     0.03,     live,  "eps2 of eq. (18): heave dead band (not manoeuvring vertically)";
    SPD_THETA_MIN:  "SPD_THETA_MIN",  "deg",     -45.0,   0.0,     -25.0,    live,  "theta_min of eq. (18): lower (nose-down) pitch bound";
    SPD_THETA_MAX:  "SPD_THETA_MAX",  "deg",     0.0,     45.0,    25.0,     live,  "theta_max of eq. (18): upper (nose-up) pitch bound";
    SPD_U_MIN:      "SPD_U_MIN",      "m/s",     0.5,     3.0,     1.8,      live,  "u_min of eq. (20): lower bound of u_com";
    SPD_U_MAX:      "SPD_U_MAX",      "m/s",     0.5,     4.0,     2.5,      live,  "u_max of eq. (20): upper bound of u_com";
    // ---- PID, eq. (16)
    SPD_KP:         "SPD_KP",         "N/(m/s)", 0.0,     50000.0, 6500.0,   live,  "Speed PID proportional gain";
    SPD_KI:         "SPD_KI",         "N/m",     0.0,     10000.0, 900.0,    live,  "Speed PID integral gain";
    SPD_KD:         "SPD_KD",         "N.s^2/m", 0.0,     20000.0, 0.0,      live,  "Speed PID derivative gain (on the filtered measured acceleration)";
    SPD_D_FILT:     "SPD_D_FILT",     "s",       0.01,    10.0,    0.5,      live,  "Time constant of the derivative filter";
    SPD_THR_MIN:    "SPD_THR_MIN",    "N",       -2000.0, 2000.0,  0.0,      live,  "Lower thrust bound (0: no reverse thrust)";
    SPD_THR_MAX:    "SPD_THR_MAX",    "N",       0.0,     5000.0,  2000.0,   live,  "Upper thrust bound (paper: 2000 N)";
    // ---- switching law, eq. (22)-(27), and the baselines
    SPD_DWELL:      "SPD_DWELL",      "s",       0.0,     60.0,    2.0,      live,  "Dwell time: minimum time between two strategy switches";
    SPD_CRUISE:     "SPD_CRUISE",     "m/s",     0.5,     4.0,     2.0,      live,  "Speed held by --strategy pid, and the initial u_com";
    THR_CRUISE:     "THR_CRUISE",     "N",       0.0,     5000.0,  222.0,    live,  "Thrust held by --strategy thrust (and the PID's bumpless start)";
    SPD_W_LEVER:    "SPD_W_LEVER",    "1",       0.0,     1.0,     0.333333, live,  "Weight w1 (lever plane) of eq. (23); the three weights are normalised";
    SPD_W_VERT:     "SPD_W_VERT",     "1",       0.0,     1.0,     0.333333, live,  "Weight w2 (vertical plane) of eq. (23)";
    SPD_W_KEPT:     "SPD_W_KEPT",     "1",       0.0,     1.0,     0.333333, live,  "Weight w3 (speed kept) of eq. (23)";
    SPD_MAX_DT:     "SPD_MAX_DT",     "s",       0.001,   5.0,     0.5,      live,  "Largest dt one speed tick integrates (longer gaps are clipped)";
    // ---- companion rates and timeouts
    SPD_CTRL_HZ:    "SPD_CTRL_HZ",    "Hz",      1.0,     200.0,   50.0,     live,  "Rate requested for ATTITUDE, LOCAL_POSITION_NED, SERVO_OUTPUT_RAW";
    SPD_SP_HZ:      "SPD_SP_HZ",      "Hz",      1.0,     200.0,   50.0,     live,  "Setpoint rate on vehicle time (lockstep: one per ATTITUDE)";
    SPD_NVF_HZ:     "SPD_NVF_HZ",     "Hz",      0.0,     50.0,    5.0,      live,  "NAMED_VALUE_FLOAT rate of x-hat, sigma and u_com for a GCS (0: off)";
    SPD_NAV_TMO_S:  "SPD_NAV_TMO_S",  "s",       0.1,     60.0,    1.0,      live,  "Wall time without vehicle telemetry before the companion stops commanding";
    SPD_MEAS_TMO_S: "SPD_MEAS_TMO_S", "s",       0.01,    5.0,     0.3,      live,  "Velocity/actuator samples older than this (vehicle time) are not used: predict only";
    SPD_REQ_S:      "SPD_REQ_S",      "s",       0.5,     60.0,    2.0,      live,  "Period of the check that re-requests missing or slow telemetry";
    SPD_THR_FULL:   "SPD_THR_FULL",   "N",       1.0,     10000.0, 2000.0,   live,  "Thrust that maps to thrust_body[0] = 1 and MANUAL_CONTROL.x = 1000";
    // ---- observer, eq. (9)-(11) (read at start-up)
    OBS_GAMMA_A:    "OBS_GAMMA_A",    "1/s",     0.0,     100.0,   0.2,      start, "Adaptation gain of A-delta (eq. 11)";
    OBS_GAMMA_B:    "OBS_GAMMA_B",    "1/s",     0.0,     100.0,   0.5,      start, "Adaptation gain of B-delta (eq. 11)";
    OBS_GAMMA_C:    "OBS_GAMMA_C",    "1/s",     0.0,     100.0,   2.0,      start, "Adaptation gain of the unknown input a (eq. 11)";
    OBS_SIGMA_A:    "OBS_SIGMA_A",    "1/s",     0.0,     10.0,    0.05,     start, "Leakage (sigma-modification) of A-delta";
    OBS_SIGMA_B:    "OBS_SIGMA_B",    "1/s",     0.0,     10.0,    0.05,     start, "Leakage of B-delta";
    OBS_SIGMA_C:    "OBS_SIGMA_C",    "1/s",     0.0,     10.0,    0.05,     start, "Leakage of a";
    OBS_ADAPT:      "OBS_ADAPT",      "bool",    0.0,     1.0,     1.0,      start, "Adaptive unknown-input estimation on (1) or off (0)";
    OBS_MAX_DT:     "OBS_MAX_DT",     "s",       0.01,    10.0,    1.0,      start, "A measurement gap longer than this re-initialises x-hat from y";
    OBS_ALPHA:      "OBS_ALPHA",      "1/s",     0.01,    50.0,    1.0,      start, "Error decay rate of the pole-shift T-S gains and of the Luenberger baseline";
    OBS_U0:         "OBS_U0",         "m/s",     0.5,     4.0,     2.0,      start, "Nominal surge speed of the Luenberger baseline";
    OBS_U_MIN:      "OBS_U_MIN",      "m/s",     0.0,     4.0,     1.0,      start, "Premise range of u: lower end (eq. 8)";
    OBS_U_MAX:      "OBS_U_MAX",      "m/s",     0.1,     6.0,     2.8,      start, "Premise range of u: upper end";
    OBS_VW_MAX:     "OBS_VW_MAX",     "m/s",     0.01,    3.0,     0.4,      start, "Premise ranges of v and w: +-this; sqrt(v2+w2) in [0, this*sqrt 2]";
    OBS_Q_MAX:      "OBS_Q_MAX",      "rad/s",   0.01,    3.0,     0.2,      start, "Premise range of q: +-this";
    OBS_R_MAX:      "OBS_R_MAX",      "rad/s",   0.01,    3.0,     0.3,      start, "Premise range of r: +-this";
    OBS_FIN_MAX:    "OBS_FIN_MAX",    "deg",     1.0,     60.0,    30.0,     start, "Premise ranges of the rudder and stern plane: +-this";
    // ---- switching law, eq. (22)-(27); from here on the groups are in the order they were
    // appended: the order is PARAM_VALUE.param_index and only grows at the end (module docs)
    SPD_SW_RULE:    "SPD_SW_RULE",    "bool",    0.0,     1.0,     1.0,      live,  "Switching instants: 0 = (27) as printed (leave sigma when x'Q_sigma x > 0), 1 = min-projection (argmin every tick, dwell time)";
    SPD_SW_TIE:     "SPD_SW_TIE",     "1",       0.0,     100.0,   3.0,      live,  "Tie band of the argmin (26): forms within this of the minimum go to the lowest sigma";
    SPD_SW_ESCALE:  "SPD_SW_ESCALE",  "m/s",     0.01,    2.0,     0.1,      live,  "Scale of the speed error u - u_com in the switching state chi";
    // ---- switching-preview (src/preview)
    SPD_PV_COAST:   "SPD_PV_COAST",   "m",       1.0,     2000.0,  102.0,    live,  "Coast length L = m_eff/c_d: with zero thrust u falls as exp(-s/L) (102 m: 5650 kg / 55.4 kg/m)";
    SPD_PV_MARGIN:  "SPD_PV_MARGIN",  "m",       0.0,     500.0,   10.0,     live,  "Added to the coast-down distance L*ln(u/u_min) when previewing a turn or level-off";
    SPD_PV_WP_RAD:  "SPD_PV_WP_RAD",  "m",       1.0,     1000.0,  15.0,     live,  "The autopilot's acceptance radius, where a turn begins (auv-sitl WP_RADIUS_M; an item's param2 > 0 wins)";
    SPD_PV_R_TURN:  "SPD_PV_R_TURN",  "m",       1.0,     1000.0,  12.9,     live,  "Full-rudder turn radius: a turn ahead demands r = u / this";
    SPD_PV_TURN:    "SPD_PV_TURN",    "deg",     0.0,     180.0,   30.0,     live,  "Smallest course change at a waypoint previewed as a turn";
    SPD_PV_HDG:     "SPD_PV_HDG",     "deg",     1.0,     180.0,   45.0,     live,  "Heading error to the nav bearing above which a turn is still in progress";
    SPD_PV_LVL:     "SPD_PV_LVL",     "m",       0.0,     200.0,   20.0,     live,  "Depth error at which the autopilot's depth loop leaves its pitch bound (auv-sitl: about 18-21 m)";
    SPD_PV_TMO:     "SPD_PV_TMO",     "s",       0.1,     30.0,    1.0,      live,  "Mission download: vehicle time to wait for each answer (3 tries)";
    SPD_PV_RETRY:   "SPD_PV_RETRY",   "s",       1.0,     600.0,   10.0,     live,  "Vehicle time before a failed mission download (or HOME_POSITION request) is tried again";
    // ---- velocity source: the DVL (docs/observer-dvl.md)
    SPD_VEL_SRC:    "SPD_VEL_SRC",    "enum",    0.0,     1.0,     0.0,      start, "Velocity measurement: 0 = LOCAL_POSITION_NED (the autopilot's estimate), 1 = the DVL's ODOMETRY (compid 158) and the gyros, C chosen by bottom lock";
    SPD_DVL_TMO_S:  "SPD_DVL_TMO_S",  "s",       0.05,    5.0,     0.5,      live,  "SPD_VEL_SRC 1: a DVL sample older than this (vehicle time) is not used, the observer runs on the gyros alone";
    // ---- the water, not the ground (docs/observer-dvl.md §3)
    SPD_SW_REL:     "SPD_SW_REL",     "enum",    0.0,     2.0,     1.0,      live,  "Velocity eq. (13)-(27) see, once the current is estimated: 0 over ground, 1 v,w through the water and the speed loop over ground, 2 all through the water";
    SPD_PV_ALAT:    "SPD_PV_ALAT",    "m/s^2",   0.0,     5.0,     0.22,     live,  "switching-preview: lateral acceleration allowed in a turn, caps u_com at sqrt(a*R) before and in it (0: no cap)";
    // ---- DVL dropouts (docs/observer-dvl.md 6)
    OBS_HOLD_TAU:   "OBS_HOLD_TAU",   "s",       0.0,     600.0,   30.0,     start, "DVL lost: hold the unknown input low-passed over this time while locked (0: the laws' value at the loss)";
    // ---- aiding the vehicle through a DVL dropout (docs/observer-dvl.md §7)
    SPD_AID:        "SPD_AID",        "bool",    0.0,     1.0,     0.0,      live,  "SPD_VEL_SRC 1: while the DVL is not locked, send the velocity estimate to the autopilot as ODOMETRY (5 Hz, covariance growing with the time since the loss)";
    // ---- the gyros where the observer is worse than them
    SPD_RATE_SRC:   "SPD_RATE_SRC",   "enum",    0.0,     1.0,     1.0,      live,  "q, r the speed law reads (and SPD_Q/SPD_R report): 0 the observer's q, r estimate, 1 the gyros of this ATTITUDE";
    // ---- the DVL's water track (docs/observer-dvl.md §8)
    SPD_DVL_WT:     "SPD_DVL_WT",     "bool",    0.0,     1.0,     1.0,      live,  "SPD_VEL_SRC 1, bottom lock lost: use the DVL's water track (ODOMETRY, estimator_type NAIVE) plus the current estimate as the velocity (C = I)";
    // ---- the preview's floor in a cross current
    SPD_PV_CRAB:    "SPD_PV_CRAB",    "deg",     0.0,     60.0,    15.0,     live,  "switching-preview: near and in a turn, u_com is at least |c_cross| / sin(this), the speed that holds the crab angle in the current across its legs to this (0: off)";
    // ---- hardening the DVL input
    SPD_DVL_QMIN:   "SPD_DVL_QMIN",   "%",       0.0,     100.0,   0.0,      live,  "SPD_VEL_SRC 1: a DVL ODOMETRY with quality 0..this (exclusive) is rejected, not fused (ArduPilot VISO_QUAL_MIN, PX4 EKF2_EV_QMIN; 0: every quality, unknown too)";
    // ---- the current in the observer's model
    OBS_NU_R:       "OBS_NU_R",       "enum",    0.0,     2.0,     1.0,      start, "Observer model in the current estimate (Fossen's nu_r = nu - nu_c, the current held in NED): 0 never (still water), 1 with SPD_VEL_SRC 1 (the DVL), 2 always";
}

/// All parameters at their defaults.
pub fn defaults() -> ParamSet {
    ParamSet::new(TABLE)
}

/// Typed read (the REAL32 value widened: 0.4 reads as 0.4000000059604645).
pub fn get(set: &ParamSet, p: P) -> f64 {
    set.value(p as usize)
}

/// Typed read of the value as written: the shortest decimal that round-trips the REAL32, parsed as
/// f64 (0.4 reads as 0.4). Used where the value feeds a hash or a design — the premise ranges
/// enter the input hash of `params/observer_gains.toml`, which must match the design's f64 ranges.
pub fn get_decimal(set: &ParamSet, p: P) -> f64 {
    decimal(set.get(p as usize).unwrap_or(f32::NAN))
}

/// A REAL32 widened as written (see [`get_decimal`]): also for a table's bounds, so that a value
/// read with [`get_decimal`] at a bound (0.001) is not outside it (0.0010000000474974513).
pub fn decimal(v: f32) -> f64 {
    format!("{v}").parse::<f64>().unwrap_or(f64::from(v))
}

/// The observer's adaptation parameters.
pub fn observer_params(set: &ParamSet) -> ObserverParams {
    let g = |p| get_decimal(set, p);
    ObserverParams {
        gamma_a: g(P::OBS_GAMMA_A),
        gamma_b: g(P::OBS_GAMMA_B),
        gamma_c: g(P::OBS_GAMMA_C),
        sigma_a: g(P::OBS_SIGMA_A),
        sigma_b: g(P::OBS_SIGMA_B),
        sigma_c: g(P::OBS_SIGMA_C),
        max_dt_s: g(P::OBS_MAX_DT),
        adaptive: g(P::OBS_ADAPT) >= 0.5,
        hold_filter_s: g(P::OBS_HOLD_TAU),
        ..ObserverParams::default()
    }
}

/// The observer's premise ranges (eq. 8).
pub fn premise_ranges(set: &ParamSet) -> PremiseRanges {
    use crate::observer::rules::Range;
    let g = |p| get_decimal(set, p);
    let vw = g(P::OBS_VW_MAX);
    let fin = g(P::OBS_FIN_MAX).to_radians();
    PremiseRanges {
        u_mps: Range::new(g(P::OBS_U_MIN), g(P::OBS_U_MAX)),
        v_mps: Range::new(-vw, vw),
        w_mps: Range::new(-vw, vw),
        q_radps: Range::new(-g(P::OBS_Q_MAX), g(P::OBS_Q_MAX)),
        r_radps: Range::new(-g(P::OBS_R_MAX), g(P::OBS_R_MAX)),
        vw_mps: Range::new(0.0, vw * std::f64::consts::SQRT_2),
        delta_r_rad: Range::new(-fin, fin),
        delta_s_rad: Range::new(-fin, fin),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::speed::SpeedParams;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() <= 1e-6 * (1.0 + b.abs())
    }

    #[test]
    fn table_is_well_formed_and_matches_the_module_defaults() {
        auv_mavlink::validate_table(TABLE).unwrap();
        let set = defaults();
        let sp = SpeedParams::from_set(&set);
        sp.validate().unwrap();
        assert_eq!(sp, SpeedParams::default());
        // each speed field reads its own row, and the values are the rows' defaults
        for (k, (field, p)) in SpeedParams::FIELDS.iter().enumerate() {
            assert!(SpeedParams::FIELDS[..k].iter().all(|(_, q)| q != p), "{field}: row {} read twice", p.def().name);
            assert!(SpeedParams::reads(*p as usize));
        }
        for (field, v, _, _) in sp.ranges().filter(|(f, ..)| !f.starts_with("w_")) {
            let (_, p) = SpeedParams::FIELDS.iter().find(|(f, _)| *f == field).unwrap();
            assert_eq!(v, decimal(p.def().default), "{field}");
        }
        assert!(close(sp.w_lever, 1.0 / 3.0) && close(sp.w_vertical, 1.0 / 3.0) && close(sp.w_kept, 1.0 / 3.0));
        assert!(!SpeedParams::reads(P::SPD_SP_HZ as usize) && !SpeedParams::reads(P::OBS_U0 as usize));
        // what start-up reads is marked so
        assert!(TABLE.iter().filter(|d| d.name.starts_with("OBS_")).all(|d| !d.live));
        let op = observer_params(&set);
        let od = ObserverParams::default();
        assert!(close(op.gamma_a, od.gamma_a) && close(op.gamma_c, od.gamma_c) && close(op.sigma_b, od.sigma_b));
        assert_eq!(op.adaptive, od.adaptive);
        assert!(close(op.hold_filter_s, od.hold_filter_s));
        let pr = premise_ranges(&set).as_array();
        let pd = PremiseRanges::default().as_array();
        for (a, b) in pr.iter().zip(pd.iter()) {
            // exactly: the ranges enter the input hash of the shipped LMI gains
            assert!(a.min == b.min && a.max == b.max, "{a:?} vs {b:?}");
        }
        assert_eq!(TABLE[P::OBS_FIN_MAX as usize].name, "OBS_FIN_MAX");
    }

    #[test]
    fn a_value_at_a_bound_is_in_range() {
        let mut set = defaults();
        set.set("SPD_MAX_DT", 0.001).unwrap();
        set.set("SPD_EPS2", 0.5).unwrap();
        SpeedParams::from_set(&set).validate().unwrap();
    }

    #[test]
    fn a_parm_file_that_sets_a_name_twice_is_refused_naming_both_lines() {
        let path = std::env::temp_dir().join(format!("auvspeed-dup-{}.parm", std::process::id()));
        std::fs::write(&path, "SPD_MAX_DT 0.02\n# tuned later\nspd_max_dt 0.03\n").unwrap();
        let mut set = defaults();
        let e = set.load_parm_file(&path).unwrap_err().to_string();
        let _ = std::fs::remove_file(&path);
        assert!(e.contains(&format!("{}:3: SPD_MAX_DT is set again (first set on line 1)", path.display())), "{e}");
        assert_eq!(set, defaults(), "nothing applied");
    }

    /// `params/speed.parm` is the user's file of tuned values: it need not name every parameter
    /// (the rest keep the table defaults), so adding a parameter does not touch it. What it does say
    /// must hold: every name known and set once, every value in range, the speed parameters
    /// consistent, and where a comment restates a unit (`[m/s]`) or range (`(range a .. b)`), it is
    /// the table's.
    #[test]
    fn shipped_parm_file_loads_and_its_comments_match_the_table() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("params/speed.parm");
        let text = std::fs::read_to_string(&path).unwrap();
        let entries = auv_mavlink::parse_parm(&text, "params/speed.parm").unwrap();
        for (k, e) in entries.iter().enumerate() {
            assert!(entries[..k].iter().all(|o| o.name != e.name), "line {}: {} set again", e.line, e.name);
        }
        let mut set = defaults();
        assert_eq!(set.load_parm_file(&path).unwrap(), entries.len());
        SpeedParams::from_set(&set).validate().unwrap();
        for e in &entries {
            let d = &TABLE[set.index_of(&e.name).unwrap()];
            let raw = text.lines().nth(e.line - 1).unwrap();
            let Some((_, comment)) = raw.split_once('#') else { continue };
            let comment = comment.trim();
            if let Some((unit, _)) = comment.strip_prefix('[').and_then(|c| c.split_once(']')) {
                assert_eq!(unit, d.unit, "line {}: {}'s unit", e.line, d.name);
            }
            if let Some((_, r)) = comment.split_once("(range ") {
                let (lo, hi) = r.split_once(')').and_then(|(r, _)| r.split_once(" .. ")).unwrap();
                let (lo, hi): (f32, f32) = (lo.trim().parse().unwrap(), hi.trim().parse().unwrap());
                assert_eq!((lo, hi), (d.min, d.max), "line {}: {}'s range", e.line, d.name);
            }
        }
    }
}
