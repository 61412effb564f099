//! The figures of Table 2 as defined in `docs/metrics.md`, and the figures we report beside them,
//! computed from the vehicle's **true** trajectory (the SITL's truth log) and the companion's
//! estimates. Pure functions of their inputs: no I/O, so they are tested on synthetic trajectories
//! whose answers are known by construction.
//!
//! The paper prints Table 2 ("diving / surging / max overlength along x / along y") without defining
//! it. Our reading: each row is an **overshoot** past the target the autopilot was steering to, not a
//! distance to a waypoint (the first definitions measured the acceptance radius, the depth loop's
//! integrator and a fixed time window). Definitions (docs/metrics.md; z is depth, positive down,
//! local NED; seq = MISSION_CURRENT; a leg of seq k runs from waypoint k − 1 to waypoint k):
//! - **mission window**: from the first sample in MISSION mode and armed to the first sample whose
//!   mission state is *complete* (5); when it never completes, to the last sample.
//! - **turn overshoot**, per corner ([`corners`]): from the sample where seq changes to k until the
//!   next change, the largest signed horizontal distance of the true position past leg k's infinite
//!   line, positive on the side away from the previous leg's start point (where the vehicle came
//!   from), 0 if it never crosses. A corner whose previous leg's start lies on the new line (the dive
//!   continuing leg 2 in plan, the ascent continuing leg 15) is no turn: undefined, not 0. "Along x"
//!   (the paper's axis of the deviation) is the largest over corners whose new leg runs along y,
//!   "along y" over corners whose new leg runs along x ([`leg_axis`]; the ascent leg would count for
//!   y, but is no turn).
//! - **dive overshoot**: max(0, max z − z_t) from the first sample on a descending leg until the
//!   autopilot targets the next waypoint whose depth differs from the dive's target z_t by more than
//!   [`DEPTH_STEP_M`]; z_t is the depth of the last of the consecutive descending legs. The paper's
//!   0 for its switching run suggests a window that ends with the dive; ours runs to the next depth
//!   change, so a later excursion at the same depth counts too.
//! - **surfacing overshoot**: max(0, max (z_f − z)), z_f the last waypoint's depth, from the start
//!   of the final ascent (the first sample targeting the last waypoint when its leg ascends) until
//!   |ż| < [`SURFACING_CALM_MPS`] has held for [`SURFACING_CALM_S`] after the peak, at most
//!   [`SURFACING_CAP_S`] after completion (simulated time only; [`WindowClose`] records which). ż is
//!   the earth-frame vertical speed derived from the logged body velocities and attitude
//!   ([`vertical_speed_mps`]): the paper's "|w|" could be the body heave, but w is not the vertical
//!   motion at ascent pitch angles, and the question is whether the vehicle still moves vertically.
//! - **heel and sway** (the paper's Figures 5–7 as numbers): max |φ| and time-weighted RMS φ over the
//!   samples on survey legs (constant depth within [`DEPTH_STEP_M`], horizontal), max |v| over the
//!   window.
//! - beyond the paper: mission time (window length), mean surge speed, propulsive energy
//!   ∫ X_prop·u dt (X_prop the plant's propeller force at the logged state, rectangle rule on the
//!   log's uniform sampling), RMS and max cross-track error (horizontal distance from the line of the
//!   leg in force, legs with a start waypoint only), observer RMS error of x̂ = [û, v̂, ŵ, q̂, r̂]
//!   against the truth interpolated at the estimate times (within the window), and the number of
//!   strategy switches (from the companion, until MISSION_CURRENT says the mission is complete).
//!
//! [`METRICS`] names every scalar of [`RunMetrics`] with a stable key, in the order of
//! [`RunMetrics::values`], for the campaign code.

use auv_sitl::sim::truth_mode;
use serde::{Deserialize, Serialize};

/// MAVLink MISSION_STATE_COMPLETE.
pub const MISSION_STATE_COMPLETE: u8 = 5;
/// Legs within this angle of an axis count as parallel to it [rad] (1°).
pub const PARALLEL_TOL_RAD: f64 = std::f64::consts::PI / 180.0;
/// Legs shorter than this (horizontally) have no direction [m].
pub const MIN_LEG_M: f64 = 1.0;
/// A waypoint deeper/shallower than the previous one by more than this is a dive/ascent; a leg whose
/// ends differ by at most this is at constant depth (a survey leg) [m].
pub const DEPTH_STEP_M: f64 = 0.5;
/// The surfacing window closes at the latest this long after the mission completes [s of simulated
/// time]; the runner simulates until completion + this + a margin, so nothing depends on wall time.
/// Measured on Table 1 (seed 1, noisy sensors, the three strategies): with the depth loop's
/// integration zone the vehicle creeps up to its peak (0.16 m above the surface) 100–107 s after
/// completion and the window closes by the calm rule 110–117 s after it (before the zone: peak 1.88 m
/// at 56–57 s, closed at 66–67 s). 180 s leaves about a minute of margin over the slowest measured
/// close, so the cap only bounds a run that never settles; simulated time is cheap (~500× real time).
pub const SURFACING_CAP_S: f64 = 180.0;
/// The surfacing window closes once |ż| stayed below this after the peak… [m/s]
pub const SURFACING_CALM_MPS: f64 = 0.02;
/// …for this long [s].
pub const SURFACING_CALM_S: f64 = 10.0;

/// One sample of the true trajectory (the columns of the truth log the report uses). SI units, rad.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TruthSample {
    pub t_s: f64,
    pub u_mps: f64,
    pub v_mps: f64,
    pub w_mps: f64,
    pub p_radps: f64,
    pub q_radps: f64,
    pub r_radps: f64,
    pub x_m: f64,
    pub y_m: f64,
    pub z_m: f64,
    pub phi_rad: f64,
    pub theta_rad: f64,
    pub psi_rad: f64,
    /// Propeller force X_prop at this state [N] (computed from the plant when the log is read).
    pub x_prop_n: f64,
    /// Thrust demand [N].
    pub thrust_cmd_n: f64,
    /// MISSION_CURRENT seq (the waypoint targeted).
    pub seq: u16,
    pub mission_state: u8,
    pub mode: u8,
    pub armed: bool,
    /// The DVL had bottom lock (as of its latest ping). The truth log's `dvl_locked`; true when a
    /// log has no such column (written before the DVL model).
    pub dvl_locked: bool,
}

/// One companion estimate (from its NAMED_VALUE_FLOAT telemetry). σ is 1/2/3 for the switched
/// strategies, 0 for the baselines; u_com is û for the thrust baseline (it has no speed command).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct EstimateSample {
    pub t_s: f64,
    /// [û, v̂, ŵ, q̂, r̂] in m/s and rad/s.
    pub x_hat: [f64; 5],
    pub sigma: f64,
    pub u_com_mps: f64,
    pub thrust_n: f64,
    /// The current the companion reports (north, east) [m/s], its surge speed through the water
    /// [m/s], and whether the DVL was used on that tick (`SPD_VEL_SRC` 1); None when not sent.
    pub current_ne_mps: Option<[f64; 2]>,
    pub u_water_mps: Option<f64>,
    pub dvl_used: Option<bool>,
}

/// The mission's waypoints in local NED [m], indexed by seq, and the first seq flown (1 when seq 0
/// is a home item).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MissionGeometry {
    pub waypoints_ned_m: Vec<[f64; 3]>,
    pub first_seq: u16,
}

impl MissionGeometry {
    fn wp(&self, seq: u16) -> Option<[f64; 3]> {
        self.waypoints_ned_m.get(usize::from(seq)).copied()
    }
    /// The leg ending at `seq` (from the previous waypoint), when it has a start.
    pub fn leg(&self, seq: u16) -> Option<([f64; 3], [f64; 3])> {
        if seq <= self.first_seq {
            return None;
        }
        Some((self.wp(seq - 1)?, self.wp(seq)?))
    }
    /// The last seq.
    pub fn last_seq(&self) -> Option<u16> {
        self.waypoints_ned_m.len().checked_sub(1).and_then(|n| u16::try_from(n).ok())
    }
    /// Deepest waypoint [m].
    pub fn dive_depth_m(&self) -> f64 {
        self.waypoints_ned_m.iter().skip(usize::from(self.first_seq)).map(|w| w[2]).fold(0.0, f64::max)
    }
    /// Whether the leg ending at `seq` descends (by more than [`DEPTH_STEP_M`]).
    fn descends(&self, seq: u16) -> bool {
        self.leg(seq).is_some_and(|(a, b)| b[2] > a[2] + DEPTH_STEP_M)
    }
    /// Whether the leg ending at `seq` is a survey leg: constant depth (ends within
    /// [`DEPTH_STEP_M`]) and longer than [`MIN_LEG_M`] horizontally.
    pub fn is_survey_leg(&self, seq: u16) -> bool {
        self.leg(seq).is_some_and(|(a, b)| (b[2] - a[2]).abs() <= DEPTH_STEP_M && (b[0] - a[0]).hypot(b[1] - a[1]) > MIN_LEG_M)
    }
}

/// Which horizontal axis a leg runs along.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum LegAxis {
    /// Parallel to x (north): deviation is measured along y.
    X,
    /// Parallel to y (east): deviation is measured along x.
    Y,
}

impl LegAxis {
    /// `x` or `y`.
    pub fn name(self) -> &'static str {
        match self {
            LegAxis::X => "x",
            LegAxis::Y => "y",
        }
    }
}

/// The axis a leg from `a` to `b` runs along, if any (horizontal length > [`MIN_LEG_M`], within
/// [`PARALLEL_TOL_RAD`] of the axis).
pub fn leg_axis(a: [f64; 3], b: [f64; 3]) -> Option<LegAxis> {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let len = dx.hypot(dy);
    if len <= MIN_LEG_M {
        return None;
    }
    let tol = PARALLEL_TOL_RAD.sin() * len;
    if dy.abs() <= tol {
        Some(LegAxis::X)
    } else if dx.abs() <= tol {
        Some(LegAxis::Y)
    } else {
        None
    }
}

/// Why the surfacing window closed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum WindowClose {
    /// |ż| < [`SURFACING_CALM_MPS`] held for [`SURFACING_CALM_S`] after the peak.
    Settled,
    /// [`SURFACING_CAP_S`] after the mission completed.
    Cap,
    /// The log ended first (a run stopped early, or a mission that never completed).
    EndOfLog,
}

/// Everything the report prints for one run. `None`: the quantity is undefined for this trajectory
/// (e.g. no dive in a shortened mission). Angles in rad, printed in degrees.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct RunMetrics {
    /// Largest turn overshoot over the corners whose new leg runs along y (measured along x).
    pub turn_overshoot_x_m: Option<f64>,
    /// Largest turn overshoot over the corners whose new leg runs along x (measured along y).
    pub turn_overshoot_y_m: Option<f64>,
    pub dive_overshoot_m: Option<f64>,
    pub surfacing_overshoot_m: Option<f64>,
    /// How the surfacing window closed.
    pub surfacing_closed_by: Option<WindowClose>,
    pub mission_time_s: f64,
    pub mean_surge_mps: f64,
    pub propulsive_energy_j: f64,
    pub rms_cross_track_m: f64,
    pub max_cross_track_m: f64,
    /// max |φ| over the survey legs.
    pub max_heel_rad: Option<f64>,
    /// RMS φ over the survey legs (time-weighted).
    pub rms_heel_rad: Option<f64>,
    /// max |v| over the mission window.
    pub max_sway_mps: Option<f64>,
    /// RMS of û−u, v̂−v, ŵ−w [m/s], q̂−q, r̂−r [rad/s].
    pub observer_rms: Option<[f64; 5]>,
    pub strategy_switches: u64,
}

/// One scalar metric of [`RunMetrics`], for tables and campaigns.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MetricInfo {
    /// Stable snake_case key ending in the unit.
    pub key: &'static str,
    pub unit: &'static str,
    pub title: &'static str,
    /// Smaller values are better (false: larger is better).
    pub lower_is_better: bool,
}

const fn info(key: &'static str, unit: &'static str, title: &'static str, lower_is_better: bool) -> MetricInfo {
    MetricInfo { key, unit, title, lower_is_better }
}

/// Every scalar metric of [`RunMetrics`], in the order of [`RunMetrics::values`]. Angles in degrees.
pub const METRICS: &[MetricInfo] = &[
    info("turn_overshoot_x_m", "m", "Max turn overshoot along x", true),
    info("turn_overshoot_y_m", "m", "Max turn overshoot along y", true),
    info("dive_overshoot_m", "m", "Dive overshoot", true),
    info("surfacing_overshoot_m", "m", "Surfacing overshoot", true),
    info("mission_time_s", "s", "Mission time", true),
    info("mean_surge_mps", "m/s", "Mean surge speed", false),
    info("energy_j", "J", "Propulsive energy", true),
    info("rms_cross_track_m", "m", "RMS cross-track error", true),
    info("max_cross_track_m", "m", "Max cross-track error", true),
    info("max_heel_deg", "deg", "Max heel on survey legs", true),
    info("rms_heel_deg", "deg", "RMS heel on survey legs", true),
    info("max_sway_mps", "m/s", "Max sway speed", true),
    info("observer_rms_u_mps", "m/s", "Observer RMS error u", true),
    info("observer_rms_v_mps", "m/s", "Observer RMS error v", true),
    info("observer_rms_w_mps", "m/s", "Observer RMS error w", true),
    info("observer_rms_q_radps", "rad/s", "Observer RMS error q", true),
    info("observer_rms_r_radps", "rad/s", "Observer RMS error r", true),
    info("strategy_switches", "1", "Strategy switches", true),
];

impl RunMetrics {
    /// The scalar metrics in [`METRICS`] order; `None` where undefined.
    pub fn values(&self) -> Vec<Option<f64>> {
        let obs = |i: usize| self.observer_rms.map(|r| r[i]);
        vec![
            self.turn_overshoot_x_m,
            self.turn_overshoot_y_m,
            self.dive_overshoot_m,
            self.surfacing_overshoot_m,
            Some(self.mission_time_s),
            Some(self.mean_surge_mps),
            Some(self.propulsive_energy_j),
            Some(self.rms_cross_track_m),
            Some(self.max_cross_track_m),
            self.max_heel_rad.map(f64::to_degrees),
            self.rms_heel_rad.map(f64::to_degrees),
            self.max_sway_mps,
            obs(0),
            obs(1),
            obs(2),
            obs(3),
            obs(4),
            Some(self.strategy_switches as f64),
        ]
    }
}

/// Index range `[start, end)` of the mission window.
pub fn mission_window(truth: &[TruthSample]) -> Option<(usize, usize)> {
    let start = truth.iter().position(|s| s.mode == truth_mode::MISSION && s.armed)?;
    let end = truth[start..].iter().position(|s| s.mission_state == MISSION_STATE_COMPLETE).map_or(truth.len(), |k| start + k);
    (end > start).then_some((start, end))
}

/// Vertical speed in the earth frame ż [m/s, positive down] from the body velocities and attitude.
/// The current is horizontal, so this is also the speed over ground.
pub fn vertical_speed_mps(s: &TruthSample) -> f64 {
    let (sphi, cphi) = s.phi_rad.sin_cos();
    let (sth, cth) = s.theta_rad.sin_cos();
    -s.u_mps * sth + s.v_mps * cth * sphi + s.w_mps * cth * cphi
}

/// Signed horizontal distance of (x, y) from the line through a and b, positive to the right of
/// a → b (looking down on NED, x north, y east) [m]; None for a leg without horizontal direction.
fn signed_offset_m(x: f64, y: f64, a: [f64; 3], b: [f64; 3]) -> Option<f64> {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let len = dx.hypot(dy);
    (len > MIN_LEG_M).then(|| ((y - a[1]) * dx - (x - a[0]) * dy) / len)
}

/// One corner: the autopilot switched to leg `seq` (MISSION_CURRENT changed to `seq`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Corner {
    pub seq: u16,
    /// Axis of the new leg ([`leg_axis`]).
    pub axis: Option<LegAxis>,
    /// Time of the switch [s].
    pub t_switch_s: f64,
    /// Largest distance past the new leg's line on the far side, 0 if it never crossed; None when
    /// the corner is no turn in plan (the previous leg's start lies on the new leg's line, e.g. a
    /// dive continuing the leg before it).
    pub overshoot_m: Option<f64>,
    /// Time of the largest signed distance (of the closest approach when it never crossed) [s].
    pub t_max_s: Option<f64>,
}

/// The turn overshoot of every corner in the mission window (docs/metrics.md §2): from each switch
/// to leg k until the next switch (or the window's end), the largest signed horizontal distance of
/// the true position past leg k's infinite line, positive on the side away from the previous leg's
/// start point (the vehicle's position at the switch when leg k has no previous leg).
pub fn corners(truth: &[TruthSample], geo: &MissionGeometry) -> Vec<Corner> {
    let Some((from, to)) = mission_window(truth) else { return Vec::new() };
    let switches: Vec<usize> = (from + 1..to).filter(|&i| truth[i].seq != truth[i - 1].seq).collect();
    let mut out = Vec::with_capacity(switches.len());
    for (n, &i) in switches.iter().enumerate() {
        let seq = truth[i].seq;
        let Some((a, b)) = geo.leg(seq) else { continue };
        let end = switches.get(n + 1).copied().unwrap_or(to);
        let reference = match geo.leg(seq.saturating_sub(1)) {
            Some((prev_start, _)) => prev_start,
            None => [truth[i].x_m, truth[i].y_m, truth[i].z_m],
        };
        // +1: the side the vehicle came from is negative
        let side = signed_offset_m(reference[0], reference[1], a, b).filter(|d| d.abs() > MIN_LEG_M).map(|d| -d.signum());
        let mut corner = Corner { seq, axis: leg_axis(a, b), t_switch_s: truth[i].t_s, overshoot_m: None, t_max_s: None };
        if let Some(side) = side {
            let mut best: Option<(f64, f64)> = None;
            for s in &truth[i..end] {
                let Some(d) = signed_offset_m(s.x_m, s.y_m, a, b) else { continue };
                let d = side * d;
                if best.is_none_or(|(m, _)| d > m) {
                    best = Some((d, s.t_s));
                }
            }
            if let Some((m, t)) = best {
                corner.overshoot_m = Some(m.max(0.0));
                corner.t_max_s = Some(t);
            }
        }
        out.push(corner);
    }
    out
}

/// Table 2's turn rows from the corners: (along x = corners whose new leg runs along y, along y =
/// corners whose new leg runs along x).
pub fn turn_overshoots_m(corners: &[Corner]) -> (Option<f64>, Option<f64>) {
    let max_over = |axis: LegAxis| {
        corners
            .iter()
            .filter(|c| c.axis == Some(axis))
            .filter_map(|c| c.overshoot_m)
            .fold(None, |m: Option<f64>, d| Some(m.map_or(d, |m| m.max(d))))
    };
    (max_over(LegAxis::Y), max_over(LegAxis::X))
}

/// Dive overshoot (docs/metrics.md §3): from the first window sample on a descending leg, through
/// the consecutive descending legs to the dive's target waypoint (its depth z_t), until the autopilot
/// targets the next waypoint whose depth differs from z_t by more than [`DEPTH_STEP_M`] (the end of
/// the window when there is none): max(0, max z − z_t).
pub fn dive_overshoot_m(truth: &[TruthSample], geo: &MissionGeometry) -> Option<f64> {
    let (from, to) = mission_window(truth)?;
    let start = (from..to).find(|&i| geo.descends(truth[i].seq))?;
    let mut target_seq = truth[start].seq;
    while geo.descends(target_seq.saturating_add(1)) {
        target_seq += 1;
    }
    let z_t = geo.wp(target_seq)?[2];
    let last = geo.last_seq()?;
    let next_change = (target_seq.saturating_add(1)..=last).find(|&s| geo.wp(s).is_some_and(|w| (w[2] - z_t).abs() > DEPTH_STEP_M));
    let end = match next_change {
        Some(nc) => (start..to).find(|&i| truth[i].seq >= nc).unwrap_or(to),
        None => to,
    };
    let max_z = truth[start..end].iter().map(|s| s.z_m).fold(f64::NEG_INFINITY, f64::max);
    Some(if max_z.is_finite() { (max_z - z_t).max(0.0) } else { 0.0 })
}

/// The surfacing overshoot and where it was measured.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Surfacing {
    /// max(0, max (z_f − z)) over the window, z_f the last waypoint's depth [m].
    pub overshoot_m: f64,
    /// Time of the peak height above z_f [s].
    pub t_peak_s: f64,
    /// Window [start, end) in sample indices, and why it closed.
    pub window: (usize, usize),
    pub closed_by: WindowClose,
}

/// Surfacing overshoot (docs/metrics.md §4). The window opens at the first sample (from the mission
/// window's start) that targets the last waypoint when the last leg ascends by more than
/// [`DEPTH_STEP_M`]. It closes at the first sample where |ż| has stayed below [`SURFACING_CALM_MPS`]
/// for [`SURFACING_CALM_S`] since the peak (the rule arms once the vehicle came within
/// [`DEPTH_STEP_M`] of z_f, so the still vehicle at the bottom of the ascent does not close it), or
/// at the first sample later than [`SURFACING_CAP_S`] after the mission completed, or at the log's
/// end. ż is the earth-frame vertical speed ([`vertical_speed_mps`]), not the body heave w: at the
/// ±25° pitch of an ascent w is not the vertical motion.
pub fn surfacing(truth: &[TruthSample], geo: &MissionGeometry) -> Option<Surfacing> {
    let (from, to) = mission_window(truth)?;
    let last = geo.last_seq()?;
    let (a, b) = geo.leg(last)?;
    if b[2] >= a[2] - DEPTH_STEP_M {
        return None;
    }
    let z_f = b[2];
    let start = (from..truth.len()).find(|&i| truth[i].seq == last)?;
    let t_cap = truth.get(to).map(|s| s.t_s + SURFACING_CAP_S);
    let mut peak: Option<(f64, f64)> = None;
    let mut armed = false;
    // start of the current calm spell after the peak
    let mut calm_since: Option<f64> = None;
    for (i, s) in truth.iter().enumerate().skip(start) {
        if t_cap.is_some_and(|c| s.t_s > c) {
            let (h, t) = peak.unwrap_or((0.0, s.t_s));
            return Some(Surfacing { overshoot_m: h.max(0.0), t_peak_s: t, window: (start, i), closed_by: WindowClose::Cap });
        }
        let h = z_f - s.z_m;
        armed |= h >= -DEPTH_STEP_M;
        if peak.is_none_or(|(p, _)| h > p) {
            peak = Some((h, s.t_s));
            calm_since = None;
        }
        if !armed || vertical_speed_mps(s).abs() >= SURFACING_CALM_MPS {
            calm_since = None;
        } else if let Some(c) = calm_since {
            if s.t_s - c >= SURFACING_CALM_S {
                let (h, t) = peak.unwrap_or((h, s.t_s));
                return Some(Surfacing { overshoot_m: h.max(0.0), t_peak_s: t, window: (start, i + 1), closed_by: WindowClose::Settled });
            }
        } else {
            calm_since = Some(s.t_s);
        }
    }
    let (h, t) = peak?;
    Some(Surfacing { overshoot_m: h.max(0.0), t_peak_s: t, window: (start, truth.len()), closed_by: WindowClose::EndOfLog })
}

/// Horizontal distance from (x, y) to the line through a and b [m].
pub fn cross_track_m(x: f64, y: f64, a: [f64; 3], b: [f64; 3]) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let len = dx.hypot(dy);
    if len <= f64::EPSILON {
        return (x - b[0]).hypot(y - b[1]);
    }
    ((x - a[0]) * dy - (y - a[1]) * dx).abs() / len
}

/// Linear interpolation of the truth at `t` (clamped to the log); None on an empty log.
fn truth_at(truth: &[TruthSample], t: f64) -> Option<[f64; 5]> {
    let k = truth.partition_point(|s| s.t_s < t);
    let pick = |s: &TruthSample| [s.u_mps, s.v_mps, s.w_mps, s.q_radps, s.r_radps];
    if k == 0 {
        return truth.first().map(pick);
    }
    if k >= truth.len() {
        return truth.last().map(pick);
    }
    let (a, b) = (&truth[k - 1], &truth[k]);
    let span = b.t_s - a.t_s;
    let f = if span > 0.0 { ((t - a.t_s) / span).clamp(0.0, 1.0) } else { 0.0 };
    let (pa, pb) = (pick(a), pick(b));
    Some(std::array::from_fn(|i| pa[i] + f * (pb[i] - pa[i])))
}

/// Observer RMS error per component over the estimates inside the mission window.
pub fn observer_rms(truth: &[TruthSample], est: &[EstimateSample]) -> Option<[f64; 5]> {
    let (from, to) = mission_window(truth)?;
    let (t0, t1) = (truth[from].t_s, truth[to - 1].t_s);
    let mut sum = [0.0; 5];
    let mut n = 0usize;
    for e in est.iter().filter(|e| e.t_s >= t0 && e.t_s <= t1) {
        let Some(x) = truth_at(truth, e.t_s) else { continue };
        if e.x_hat.iter().any(|v| !v.is_finite()) {
            continue;
        }
        for i in 0..5 {
            sum[i] += (e.x_hat[i] - x[i]).powi(2);
        }
        n += 1;
    }
    (n > 0).then(|| sum.map(|s| (s / n as f64).sqrt()))
}

/// The items reached, from the truth log alone: item s when the target seq moves on from s (items
/// before the first MISSION sample's target, from `first_seq`, were reached at that sample: the
/// demo enters MISSION before the first logged step), the last item when the mission state turns
/// complete; (seq, sample time) in order. Independent of the MISSION_ITEM_REACHED messages a ground
/// station may miss on UDP.
pub fn items_reached(truth: &[TruthSample], first_seq: u16) -> Vec<(u16, f64)> {
    let mut out = Vec::new();
    let Some(start) = truth.iter().position(|s| s.mode == truth_mode::MISSION) else { return out };
    out.extend((first_seq..truth[start].seq).map(|s| (s, truth[start].t_s)));
    for w in truth[start..].windows(2) {
        let (a, b) = (&w[0], &w[1]);
        if b.seq > a.seq && (a.mode == truth_mode::MISSION || b.mode == truth_mode::MISSION) {
            out.extend((a.seq..b.seq).map(|s| (s, b.t_s)));
        }
        if b.mission_state == MISSION_STATE_COMPLETE && a.mission_state != MISSION_STATE_COMPLETE {
            out.push((a.seq, b.t_s));
        }
    }
    out
}

/// All figures of one run.
pub fn compute(truth: &[TruthSample], est: &[EstimateSample], geo: &MissionGeometry, strategy_switches: u64) -> RunMetrics {
    let mut m = RunMetrics { strategy_switches, ..RunMetrics::default() };
    (m.turn_overshoot_x_m, m.turn_overshoot_y_m) = turn_overshoots_m(&corners(truth, geo));
    m.dive_overshoot_m = dive_overshoot_m(truth, geo);
    let surf = surfacing(truth, geo);
    m.surfacing_overshoot_m = surf.map(|s| s.overshoot_m);
    m.surfacing_closed_by = surf.map(|s| s.closed_by);
    m.observer_rms = observer_rms(truth, est);
    let Some((from, to)) = mission_window(truth) else { return m };
    let w = &truth[from..to];
    // each sample stands for the interval to the next one (the log is uniformly sampled)
    let dt = |i: usize| -> f64 {
        let next = truth.get(from + i + 1).map_or(w[i].t_s, |s| s.t_s);
        (next - w[i].t_s).max(0.0)
    };
    let total: f64 = (0..w.len()).map(dt).sum();
    m.mission_time_s = total;
    if total > 0.0 {
        m.mean_surge_mps = (0..w.len()).map(|i| w[i].u_mps * dt(i)).sum::<f64>() / total;
    }
    m.propulsive_energy_j = (0..w.len()).map(|i| w[i].x_prop_n * w[i].u_mps * dt(i)).sum();
    let (mut sq, mut tt) = (0.0, 0.0);
    let (mut heel_sq, mut heel_t, mut heel_max) = (0.0, 0.0, None::<f64>);
    for (i, s) in w.iter().enumerate() {
        if let Some((a, b)) = geo.leg(s.seq) {
            let d = cross_track_m(s.x_m, s.y_m, a, b);
            sq += d * d * dt(i);
            tt += dt(i);
            m.max_cross_track_m = m.max_cross_track_m.max(d);
        }
        if geo.is_survey_leg(s.seq) {
            heel_sq += s.phi_rad * s.phi_rad * dt(i);
            heel_t += dt(i);
            heel_max = Some(heel_max.map_or(s.phi_rad.abs(), |h| h.max(s.phi_rad.abs())));
        }
    }
    m.rms_cross_track_m = if tt > 0.0 { (sq / tt).sqrt() } else { 0.0 };
    m.max_heel_rad = heel_max;
    m.rms_heel_rad = (heel_t > 0.0).then(|| (heel_sq / heel_t).sqrt());
    m.max_sway_mps = w.iter().map(|s| s.v_mps.abs()).fold(None, |a: Option<f64>, v| Some(a.map_or(v, |a| a.max(v))));
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The Table 1 comb in NED (seq 0 = home at the origin, seq 1 = the first point, also the origin).
    fn table1() -> MissionGeometry {
        let mut w = vec![[0.0, 0.0, 0.0]];
        w.extend(auv_sitl::sim::TABLE1_NED_M.iter().copied());
        MissionGeometry { waypoints_ned_m: w, first_seq: 1 }
    }

    fn sample(t: f64, seq: u16, x: f64, y: f64, z: f64) -> TruthSample {
        TruthSample {
            t_s: t,
            x_m: x,
            y_m: y,
            z_m: z,
            seq,
            mode: truth_mode::MISSION,
            armed: true,
            mission_state: 3,
            u_mps: 2.0,
            ..Default::default()
        }
    }

    fn close(a: f64, b: f64) {
        assert!((a - b).abs() < 1e-9, "{a} vs {b}");
    }

    #[test]
    fn leg_axes_of_the_comb() {
        let g = table1();
        assert_eq!(g.leg(1), None, "the first flown item has no leg");
        assert_eq!(leg_axis(g.leg(2).unwrap().0, g.leg(2).unwrap().1), Some(LegAxis::X));
        assert_eq!(leg_axis(g.leg(3).unwrap().0, g.leg(3).unwrap().1), Some(LegAxis::X), "dive leg, parallel to x in plan");
        assert_eq!(leg_axis(g.leg(4).unwrap().0, g.leg(4).unwrap().1), Some(LegAxis::Y));
        assert_eq!(leg_axis(g.leg(5).unwrap().0, g.leg(5).unwrap().1), Some(LegAxis::X));
        assert_eq!(leg_axis([0.0; 3], [10.0, 10.0, 0.0]), None, "diagonal");
        assert_eq!(leg_axis([0.0; 3], [0.5, 0.0, 0.0]), None, "too short");
        close(g.dive_depth_m(), 170.0);
        assert!(g.is_survey_leg(2) && g.is_survey_leg(4) && g.is_survey_leg(15));
        assert!(!g.is_survey_leg(3) && !g.is_survey_leg(16) && !g.is_survey_leg(1));
    }

    #[test]
    fn window_starts_in_mission_armed_and_ends_at_complete() {
        let mut v: Vec<_> = (0..10).map(|i| sample(f64::from(i), 2, 0.0, 0.0, 0.0)).collect();
        v[0].mode = truth_mode::HOLD;
        v[1].armed = false;
        v[7].mission_state = MISSION_STATE_COMPLETE;
        assert_eq!(mission_window(&v), Some((2, 7)));
        let m = compute(&v, &[], &table1(), 0);
        close(m.mission_time_s, 5.0);
        close(m.mean_surge_mps, 2.0);
    }

    /// Corner into leg 4 (x = 300, along y): the switch comes 15 m short of the line (x = 285, the
    /// acceptance radius), the vehicle swings to x = 306 at t = 20 and comes back; corner into leg 5
    /// (y = 1000, along x) swings 4 m past y = 1000 at t = 130; corner into leg 6 (x = 450) turns
    /// early and never crosses (0); the corner into the dive leg 3 continues leg 2 in plan (None).
    #[test]
    fn turn_overshoot_per_corner_by_construction() {
        let g = table1();
        let mut v = vec![sample(0.0, 2, 90.0, 0.0, 0.0), sample(1.0, 3, 90.0, 0.5, 0.0), sample(2.0, 3, 150.0, 3.0, 50.0)];
        // under leg 3 the vehicle is 15 m short of x = 300, then the switch to leg 4
        v.push(sample(9.0, 3, 285.0, 0.0, 170.0));
        for k in 10..=40 {
            // x peaks at 306 at t = 20 (a triangle), y runs along the new leg
            let t = f64::from(k);
            let x = 306.0 - 21.0 * ((t - 20.0).abs() / 10.0).min(1.0);
            v.push(sample(t, 4, x, 10.0 * (t - 10.0), 170.0));
        }
        // the near side: 8 m short of the line is not an overshoot, nor before the switch
        v.push(sample(41.0, 4, 292.0, 950.0, 170.0));
        for k in 120..=140 {
            let t = f64::from(k);
            let y = 1004.0 - 20.0 * ((t - 130.0).abs() / 10.0).min(1.0);
            v.push(sample(t, 5, 300.0 + 5.0 * (t - 120.0), y, 170.0));
        }
        for k in 200..=210 {
            // leg 6 runs along x = 450 southwards; the vehicle stays at x = 445 … 449.9 (north-west of it)
            let t = f64::from(k);
            v.push(sample(t, 6, 445.0 + 0.49 * (t - 200.0), 990.0 - 10.0 * (t - 200.0), 170.0));
        }
        let c = corners(&v, &g);
        assert_eq!(c.iter().map(|c| c.seq).collect::<Vec<_>>(), [3, 4, 5, 6]);
        assert_eq!((c[0].overshoot_m, c[0].axis), (None, Some(LegAxis::X)), "no turn in plan");
        assert_eq!((c[1].axis, c[1].t_switch_s, c[1].t_max_s), (Some(LegAxis::Y), 10.0, Some(20.0)));
        close(c[1].overshoot_m.unwrap(), 6.0);
        assert_eq!((c[2].axis, c[2].t_max_s), (Some(LegAxis::X), Some(130.0)));
        close(c[2].overshoot_m.unwrap(), 4.0);
        assert_eq!(c[3].overshoot_m, Some(0.0), "never crossed");
        assert_eq!(c[3].t_max_s, Some(210.0), "closest approach");
        assert_eq!(turn_overshoots_m(&c), (Some(6.0), Some(4.0)));
        let m = compute(&v, &[], &g, 0);
        assert_eq!((m.turn_overshoot_x_m, m.turn_overshoot_y_m), (Some(6.0), Some(4.0)));
        // mirror the comb (y → −y): the far side follows the geometry, the figures do not change
        let gm = MissionGeometry { waypoints_ned_m: g.waypoints_ned_m.iter().map(|w| [w[0], -w[1], w[2]]).collect(), first_seq: 1 };
        let vm: Vec<_> = v.iter().map(|s| TruthSample { y_m: -s.y_m, ..*s }).collect();
        assert_eq!(turn_overshoots_m(&corners(&vm, &gm)), (Some(6.0), Some(4.0)));
        // no corner of either kind: undefined
        assert_eq!(turn_overshoots_m(&c[..1]), (None, None));
    }

    /// Dive to 170 m that overshoots to 173 m, a later 171.5 m excursion on a survey leg (still
    /// before the next depth change: counts, but is smaller), then a 180 m excursion after the
    /// switch to the ascent (the next depth change: does not count).
    #[test]
    fn dive_overshoot_by_construction() {
        let g = table1();
        let mut v = vec![sample(0.0, 2, 0.0, 0.0, 0.0)];
        for k in 0..=173 {
            v.push(sample(1.0 + f64::from(k), if k < 100 { 3 } else { 4 }, 0.0, 0.0, f64::from(k)));
        }
        v.push(sample(200.0, 4, 0.0, 0.0, 170.2));
        v.push(sample(300.0, 10, 0.0, 0.0, 171.5));
        v.push(sample(400.0, 16, 0.0, 0.0, 180.0));
        close(dive_overshoot_m(&v, &g).unwrap(), 3.0);
        for s in &mut v[..175] {
            s.z_m = s.z_m.min(170.0); // no overshoot at the end of the dive: the survey excursion is the max
        }
        close(dive_overshoot_m(&v, &g).unwrap(), 1.5);
        let shallow: Vec<_> = v.iter().map(|s| TruthSample { z_m: s.z_m.min(169.0), ..*s }).collect();
        close(dive_overshoot_m(&shallow, &g).unwrap(), 0.0);
        // no descending leg flown: undefined
        assert_eq!(dive_overshoot_m(&v[..1], &g), None);
        // a dive in two descending legs (to 100 m, then 150 m), then a climb to 120 m: the target is
        // 150 m, and the window closes when the autopilot targets the 120 m waypoint
        let g2 = MissionGeometry {
            waypoints_ned_m: vec![[0.0; 3], [0.0; 3], [100.0, 0.0, 100.0], [200.0, 0.0, 150.0], [300.0, 0.0, 150.2], [400.0, 0.0, 120.0]],
            first_seq: 1,
        };
        let w = vec![
            sample(0.0, 2, 0.0, 0.0, 0.0),
            sample(1.0, 2, 0.0, 0.0, 104.0),
            sample(2.0, 3, 0.0, 0.0, 151.0),
            sample(3.0, 4, 0.0, 0.0, 152.5),
            sample(4.0, 5, 0.0, 0.0, 160.0),
        ];
        close(dive_overshoot_m(&w, &g2).unwrap(), 2.5);
    }

    /// An ascent at 1 m/s (u = 0, level, so ż = w) from 170 m, completion at the surface, a rise to
    /// 1.5 m above it at t = 180 (10 s after completion), back to 0.3 m above by t = 190, then still:
    /// the window closes 10 s into the calm (t = 200). A later excursion does not count.
    fn ascent() -> Vec<TruthSample> {
        let mut z: Vec<f64> = (0..=170).map(|k| 170.0 - f64::from(k)).collect(); // t = 0 … 170
        z.extend((1..=10).map(|k| -1.5 * f64::from(k) / 10.0)); // … 180
        z.extend((1..=10).map(|k| -1.5 + 1.2 * f64::from(k) / 10.0)); // … 190
        z.extend(std::iter::repeat_n(-0.3, 100)); // … 290
        let mut v: Vec<_> = z.iter().enumerate().map(|(k, &z)| sample(k as f64, 16, 0.0, 0.0, z)).collect();
        for k in 0..v.len() {
            let next = v.get(k + 1).map_or(v[k].z_m, |s| s.z_m);
            v[k].w_mps = next - v[k].z_m;
            v[k].u_mps = 0.0;
            if k >= 170 {
                v[k].mission_state = MISSION_STATE_COMPLETE;
            }
        }
        v
    }

    #[test]
    fn surfacing_closes_when_settled_after_the_peak() {
        let g = table1();
        let mut v = ascent();
        let s = surfacing(&v, &g).unwrap();
        close(s.overshoot_m, 1.5);
        assert_eq!((s.t_peak_s, s.closed_by), (180.0, WindowClose::Settled));
        assert_eq!(s.window, (0, 201), "calm from t = 190 (w = 0 from the last step), closed at 200");
        v[250].z_m = -4.0; // after the window: ignored
        close(surfacing(&v, &g).unwrap().overshoot_m, 1.5);
        let m = compute(&v, &[], &g, 0);
        assert_eq!((m.surfacing_overshoot_m, m.surfacing_closed_by), (Some(1.5), Some(WindowClose::Settled)));
        // the same motion as heave at 25° pitch and u: the earth-frame ż decides, not w
        let th: f64 = 0.3;
        let tilted: Vec<_> =
            ascent().iter().map(|s| TruthSample { theta_rad: th, u_mps: -s.w_mps * th.sin(), w_mps: s.w_mps * th.cos(), ..*s }).collect();
        assert!((vertical_speed_mps(&tilted[10]) - ascent()[10].w_mps).abs() < 1e-12);
        assert_eq!(surfacing(&tilted, &g).unwrap().window, (0, 201));
        // never above the target: 0, not negative
        let flat: Vec<_> = ascent().iter().map(|s| TruthSample { z_m: s.z_m.max(0.0), ..*s }).collect();
        close(surfacing(&flat, &g).unwrap().overshoot_m, 0.0);
    }

    /// A vehicle that never settles (|ż| ≥ 0.02 m/s): the window closes SURFACING_CAP_S after
    /// completion; the last sample within the cap counts, the first beyond it does not.
    #[test]
    fn surfacing_closes_at_the_cap_when_never_settled() {
        let g = table1();
        let mut v = ascent();
        let n = 170 + SURFACING_CAP_S as usize + 20;
        v.truncate(171);
        for k in 171..=n {
            let t = k as f64;
            let mut s = TruthSample { mission_state: MISSION_STATE_COMPLETE, ..sample(t, 16, 0.0, 0.0, -0.5) };
            s.u_mps = 0.0;
            s.w_mps = if k % 2 == 0 { 0.05 } else { -0.05 };
            v.push(s);
        }
        let at = |t: f64| v.iter().position(|s| s.t_s == t).unwrap();
        let (inside, outside) = (at(170.0 + SURFACING_CAP_S), at(171.0 + SURFACING_CAP_S));
        v[inside].z_m = -2.0;
        v[outside].z_m = -3.0;
        let s = surfacing(&v, &g).unwrap();
        close(s.overshoot_m, 2.0);
        assert_eq!((s.closed_by, s.window), (WindowClose::Cap, (0, outside)));
        // a log that stops before the cap: up to its end
        let s = surfacing(&v[..inside], &g).unwrap();
        close(s.overshoot_m, 0.5);
        assert_eq!(s.closed_by, WindowClose::EndOfLog);
        // no ascending last leg flown: undefined
        assert_eq!(surfacing(&v[..0], &g), None);
    }

    /// Heel on survey legs only: ±0.1 rad on leg 4, 0.15 rad once on leg 5, 0.5 rad on the dive leg
    /// (not a survey leg); sway 0.3 m/s on the dive leg counts (whole window).
    #[test]
    fn heel_and_sway_by_construction() {
        let g = table1();
        let mut v = Vec::new();
        for k in 0..10 {
            v.push(TruthSample { phi_rad: 0.5, v_mps: -0.3, ..sample(f64::from(k), 3, 200.0, 0.0, 80.0) });
        }
        for k in 10..30 {
            v.push(TruthSample { phi_rad: if k % 2 == 0 { 0.1 } else { -0.1 }, v_mps: 0.1, ..sample(f64::from(k), 4, 300.0, 0.0, 170.0) });
        }
        v.push(TruthSample { phi_rad: -0.15, ..sample(30.0, 5, 300.0, 1000.0, 170.0) });
        v.push(TruthSample { mission_state: MISSION_STATE_COMPLETE, ..sample(31.0, 5, 300.0, 1000.0, 170.0) });
        let m = compute(&v, &[], &g, 0);
        close(m.max_heel_rad.unwrap(), 0.15);
        close(m.rms_heel_rad.unwrap(), ((20.0 * 0.01 + 0.0225) / 21.0_f64).sqrt());
        close(m.max_sway_mps.unwrap(), 0.3);
        // only the dive leg: no survey leg, heel undefined
        let m = compute(&v[..10], &[], &g, 0);
        assert_eq!((m.max_heel_rad, m.rms_heel_rad), (None, None));
    }

    #[test]
    fn energy_cross_track_and_mean_speed_by_construction() {
        let g = table1();
        // 10 s on the y-parallel leg to (300, 1000), 3 m off the line (5 m once), X_prop 100 N at u = 2 m/s
        let mut v: Vec<_> =
            (0..=10).map(|k| TruthSample { x_prop_n: 100.0, ..sample(f64::from(k), 4, 303.0, 10.0 * f64::from(k), 170.0) }).collect();
        v[4].x_m = 295.0;
        v[10].mission_state = MISSION_STATE_COMPLETE;
        let m = compute(&v, &[], &g, 7);
        close(m.mission_time_s, 10.0);
        close(m.propulsive_energy_j, 100.0 * 2.0 * 10.0);
        close(m.rms_cross_track_m, ((9.0 * 9.0 + 25.0) / 10.0_f64).sqrt());
        close(m.max_cross_track_m, 5.0);
        close(m.mean_surge_mps, 2.0);
        assert_eq!(m.strategy_switches, 7);
        assert_eq!(m.observer_rms, None);
        close(cross_track_m(1.0, 1.0, [0.0; 3], [0.0, 10.0, 0.0]), 1.0);
        close(cross_track_m(3.0, 4.0, [0.0; 3], [0.0; 3]), 5.0);
    }

    #[test]
    fn observer_rms_against_interpolated_truth() {
        // truth u ramps 2.0 -> 2.1 over 10 s; estimates at half-steps, 0.1 m/s high on u, 0.01 rad/s on r
        let v: Vec<_> =
            (0..=10).map(|k| TruthSample { u_mps: 2.0 + 0.01 * f64::from(k), ..sample(f64::from(k), 4, 300.0, 0.0, 170.0) }).collect();
        let est: Vec<_> = (0..10)
            .map(|k| {
                let t = f64::from(k) + 0.5;
                EstimateSample { t_s: t, x_hat: [2.0 + 0.01 * t + 0.1, 0.0, 0.0, 0.0, 0.01], ..Default::default() }
            })
            .chain(std::iter::once(EstimateSample { t_s: 100.0, x_hat: [9.0; 5], ..Default::default() })) // outside the window
            .collect();
        let r = observer_rms(&v, &est).unwrap();
        assert!((r[0] - 0.1).abs() < 1e-9 && r[1] == 0.0 && r[2] == 0.0 && r[3] == 0.0 && (r[4] - 0.01).abs() < 1e-12, "{r:?}");
    }

    #[test]
    fn items_reached_from_seq_transitions_and_completion() {
        let mut v: Vec<_> = (0..8).map(|k| sample(f64::from(k), [1, 2, 2, 3, 5, 6, 6, 6][k as usize], 0.0, 0.0, 0.0)).collect();
        v[0].mode = truth_mode::HOLD;
        v[6].mission_state = MISSION_STATE_COMPLETE;
        v[6].mode = truth_mode::HOLD; // after completion
        v[7].mission_state = MISSION_STATE_COMPLETE;
        v[7].mode = truth_mode::HOLD;
        assert_eq!(items_reached(&v, 1), vec![(1, 1.0), (2, 3.0), (3, 4.0), (4, 4.0), (5, 5.0), (6, 6.0)]);
        // MISSION entered before the first sample, item 1 already reached there
        assert_eq!(items_reached(&v[1..], 1)[..2], [(1, 1.0), (2, 3.0)]);
    }

    #[test]
    fn undefined_without_a_mission() {
        let v: Vec<_> = (0..5).map(|k| TruthSample { mode: truth_mode::HOLD, ..sample(f64::from(k), 4, 0.0, 0.0, 0.0) }).collect();
        let m = compute(&v, &[], &table1(), 0);
        assert_eq!((m.dive_overshoot_m, m.surfacing_overshoot_m, m.turn_overshoot_x_m, m.turn_overshoot_y_m), (None, None, None, None));
        assert_eq!((m.max_heel_rad, m.max_sway_mps, m.surfacing_closed_by), (None, None, None));
        assert_eq!(m.mission_time_s, 0.0);
        assert!(compute(&[], &[], &table1(), 0).observer_rms.is_none());
        assert!(corners(&v, &table1()).is_empty());
    }

    #[test]
    fn every_metric_has_a_value_and_a_unique_key() {
        assert_eq!(METRICS.len(), RunMetrics::default().values().len());
        let mut keys: Vec<&str> = METRICS.iter().map(|m| m.key).collect();
        keys.sort_unstable();
        keys.dedup();
        assert_eq!(keys.len(), METRICS.len());
    }

    /// METRICS and values() line up: same length, unique keys ending in their unit, and the value
    /// of each key is the field it names.
    #[test]
    fn metric_table_matches_values() {
        let m = RunMetrics {
            turn_overshoot_x_m: Some(1.0),
            turn_overshoot_y_m: Some(2.0),
            dive_overshoot_m: Some(3.0),
            surfacing_overshoot_m: None,
            mission_time_s: 5.0,
            max_heel_rad: Some(0.1),
            observer_rms: Some([0.1, 0.2, 0.3, 0.4, 0.5]),
            strategy_switches: 9,
            ..RunMetrics::default()
        };
        let vals = m.values();
        assert_eq!(vals.len(), METRICS.len());
        let mut keys: Vec<_> = METRICS.iter().map(|i| i.key).collect();
        keys.sort_unstable();
        keys.dedup();
        assert_eq!(keys.len(), METRICS.len(), "duplicate keys");
        for i in METRICS {
            let suffix = match i.unit {
                "m" => "_m",
                "s" => "_s",
                "m/s" => "_mps",
                "J" => "_j",
                "deg" => "_deg",
                "rad/s" => "_radps",
                "1" => "",
                u => panic!("unit {u} of {}", i.key),
            };
            assert!(i.key.ends_with(suffix) && i.key.chars().all(|c| c.is_ascii_lowercase() || c == '_'), "{}", i.key);
        }
        let get = |k: &str| vals[METRICS.iter().position(|i| i.key == k).unwrap()];
        assert_eq!((get("turn_overshoot_x_m"), get("turn_overshoot_y_m"), get("dive_overshoot_m")), (Some(1.0), Some(2.0), Some(3.0)));
        assert_eq!((get("surfacing_overshoot_m"), get("mission_time_s"), get("strategy_switches")), (None, Some(5.0), Some(9.0)));
        close(get("max_heel_deg").unwrap(), 0.1_f64.to_degrees());
        assert_eq!((get("observer_rms_u_mps"), get("observer_rms_r_radps"), get("rms_heel_deg")), (Some(0.1), Some(0.5), None));
        // serialisable
        let text = toml::to_string(&RunMetrics { surfacing_closed_by: Some(WindowClose::Cap), ..m }).unwrap();
        assert!(text.contains("surfacing_closed_by = \"Cap\""), "{text}");
    }
}
