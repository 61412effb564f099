//! The figures of Table 2 as defined in `docs/metrics.md`, and the extra figures we report beside
//! them, computed from the vehicle's **true** trajectory (the SITL's truth log) and the companion's
//! estimates. Pure functions of their inputs: no I/O, so they are tested on synthetic trajectories
//! whose answers are known by construction.
//!
//! Definitions (docs/metrics.md §1–§5; z is depth, positive down; local NED; seq = MISSION_CURRENT):
//! - **mission window**: from the first sample in MISSION mode and armed to the first sample whose
//!   mission state is *complete* (5); when it never completes, to the last sample.
//! - **dive**: starts at the first sample of the window whose target waypoint is deeper than the one
//!   before it; the **final ascent** starts at the first sample targeting the last item when that item
//!   is shallower than the one before it. z_dive is the deepest waypoint of the mission (170 m).
//! - **diving overlength** = max(0, max z − z_dive) from the dive start until the final ascent starts.
//! - **surfacing overlength** = max(0, −min z) from the final ascent start until [`SURFACING_TAIL_S`]
//!   of simulated time after the mission completes (or the end of the log if it is shorter): the
//!   plant has no free surface, and the overshoot through z = 0 happens after the last waypoint is
//!   accepted. A fixed tail, not "to the end of the log", so the figure does not depend on when the
//!   run was stopped (the demo stops on wall-clock receipt of its ground-station messages).
//! - **max overlength along x** = max |x − x_leg| over the legs that run parallel to y, each leg counted
//!   from the first sample targeting its end waypoint to the last one (until the autopilot targets
//!   the next); x_leg is the end waypoint's x. A leg is parallel to an axis when its horizontal
//!   length is > 1 m and it is within 1° of that axis (so the dive and ascent legs, parallel to x in
//!   plan, count for y). **max overlength along y**: the same with x and y exchanged.
//! - beyond the paper: mission time (window length), mean surge speed (time mean of u over the
//!   window), propulsive energy ∫ X_prop·u dt over the window (X_prop the propeller force of the
//!   plant at the logged state, rectangle rule on the log's uniform sampling), RMS cross-track error
//!   (horizontal distance from the line of the leg in force, over the window, legs with a start
//!   waypoint only), observer RMS error of x̂ = [û, v̂, ŵ, q̂, r̂] against the truth interpolated at the
//!   estimate times (within the window), and the number of strategy switches (from the companion).

use serde::{Deserialize, Serialize};

/// MAVLink MISSION_STATE_COMPLETE.
pub const MISSION_STATE_COMPLETE: u8 = 5;
/// The truth log's `mode` value for MISSION.
pub const MODE_MISSION: u8 = 2;
/// Legs within this angle of an axis count as parallel to it [rad] (1°).
pub const PARALLEL_TOL_RAD: f64 = std::f64::consts::PI / 180.0;
/// Legs shorter than this (horizontally) have no direction [m].
pub const MIN_LEG_M: f64 = 1.0;
/// A waypoint deeper/shallower than the previous one by more than this is a dive/ascent [m].
pub const DEPTH_STEP_M: f64 = 0.5;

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
}

/// Which horizontal axis a leg runs along.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LegAxis {
    /// Parallel to x (north): deviation is measured along y.
    X,
    /// Parallel to y (east): deviation is measured along x.
    Y,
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

/// Everything the report prints for one run. `None`: the quantity is undefined for this trajectory
/// (e.g. no dive in a shortened mission).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct RunMetrics {
    pub diving_overlength_m: Option<f64>,
    pub surfacing_overlength_m: Option<f64>,
    pub max_overlength_x_m: Option<f64>,
    pub max_overlength_y_m: Option<f64>,
    pub mission_time_s: f64,
    pub mean_surge_mps: f64,
    pub propulsive_energy_j: f64,
    pub rms_cross_track_m: f64,
    /// RMS of û−u, v̂−v, ŵ−w [m/s], q̂−q, r̂−r [rad/s].
    pub observer_rms: Option<[f64; 5]>,
    pub strategy_switches: u64,
}

/// One scalar figure of [`RunMetrics`], as the campaign's CSV and summary name it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MetricInfo {
    /// Stable snake_case key ending in the unit (a CSV column).
    pub key: &'static str,
    pub unit: &'static str,
    pub title: &'static str,
    /// Smaller is better (what "below the frontier" means for it).
    pub lower_is_better: bool,
}

const fn info(key: &'static str, unit: &'static str, title: &'static str, lower_is_better: bool) -> MetricInfo {
    MetricInfo { key, unit, title, lower_is_better }
}

/// Every scalar of [`RunMetrics`], in the order of [`RunMetrics::values`].
pub const METRICS: &[MetricInfo] = &[
    info("overlength_x_m", "m", "max overlength along x", true),
    info("overlength_y_m", "m", "max overlength along y", true),
    info("diving_overlength_m", "m", "diving overlength", true),
    info("surfacing_overlength_m", "m", "surfacing overlength", true),
    info("mission_time_s", "s", "mission time", true),
    info("mean_surge_mps", "m/s", "mean surge speed", false),
    info("energy_j", "J", "propulsive energy", true),
    info("rms_cross_track_m", "m", "RMS cross-track error", true),
    info("observer_rms_u_mps", "m/s", "observer RMS error of u", true),
    info("strategy_switches", "1", "strategy switches", true),
];

impl RunMetrics {
    /// The figures of [`METRICS`], in its order; `None` where undefined for this trajectory.
    pub fn values(&self) -> Vec<Option<f64>> {
        vec![
            self.max_overlength_x_m,
            self.max_overlength_y_m,
            self.diving_overlength_m,
            self.surfacing_overlength_m,
            Some(self.mission_time_s),
            Some(self.mean_surge_mps),
            Some(self.propulsive_energy_j),
            Some(self.rms_cross_track_m),
            self.observer_rms.map(|r| r[0]),
            Some(self.strategy_switches as f64),
        ]
    }
}

/// Index range `[start, end)` of the mission window.
pub fn mission_window(truth: &[TruthSample]) -> Option<(usize, usize)> {
    let start = truth.iter().position(|s| s.mode == MODE_MISSION && s.armed)?;
    let end = truth[start..].iter().position(|s| s.mission_state == MISSION_STATE_COMPLETE).map_or(truth.len(), |k| start + k);
    (end > start).then_some((start, end))
}

/// Index of the first sample (from `from`) of the dive and of the final ascent.
fn dive_and_ascent(truth: &[TruthSample], geo: &MissionGeometry, from: usize, to: usize) -> (Option<usize>, Option<usize>) {
    let descending = |seq: u16| geo.leg(seq).is_some_and(|(a, b)| b[2] > a[2] + DEPTH_STEP_M);
    let last = geo.last_seq();
    let final_ascent = |seq: u16| Some(seq) == last && geo.leg(seq).is_some_and(|(a, b)| b[2] < a[2] - DEPTH_STEP_M);
    let dive = (from..to).find(|&i| descending(truth[i].seq));
    let ascent = (from..truth.len()).find(|&i| final_ascent(truth[i].seq));
    (dive, ascent)
}

/// Diving overlength (docs/metrics.md §2).
pub fn diving_overlength_m(truth: &[TruthSample], geo: &MissionGeometry) -> Option<f64> {
    let (from, to) = mission_window(truth)?;
    let (dive, ascent) = dive_and_ascent(truth, geo, from, to);
    let dive = dive?;
    let end = ascent.unwrap_or(to).max(dive);
    let z_dive = geo.dive_depth_m();
    let max_z = truth[dive..end].iter().map(|s| s.z_m).fold(f64::NEG_INFINITY, f64::max);
    Some(if max_z.is_finite() { (max_z - z_dive).max(0.0) } else { 0.0 })
}

/// How long after the mission completes the surfacing overshoot is still counted [s of simulated time].
pub const SURFACING_TAIL_S: f64 = 30.0;

/// Surfacing overlength (docs/metrics.md §3): over the final ascent and [`SURFACING_TAIL_S`] after
/// completion.
pub fn surfacing_overlength_m(truth: &[TruthSample], geo: &MissionGeometry) -> Option<f64> {
    let (from, to) = mission_window(truth)?;
    let (_, ascent) = dive_and_ascent(truth, geo, from, to);
    let ascent = ascent?;
    let end = match truth.get(to) {
        Some(done) => truth[to..].iter().position(|s| s.t_s > done.t_s + SURFACING_TAIL_S).map_or(truth.len(), |k| to + k),
        None => truth.len(),
    };
    let min_z = truth[ascent..end.max(ascent)].iter().map(|s| s.z_m).fold(f64::INFINITY, f64::min);
    Some((-min_z).max(0.0))
}

/// Max overlength along x (legs parallel to y) and along y (legs parallel to x), docs/metrics.md §4.
pub fn max_overlengths_m(truth: &[TruthSample], geo: &MissionGeometry) -> (Option<f64>, Option<f64>) {
    let Some((from, to)) = mission_window(truth) else { return (None, None) };
    let (mut along_x, mut along_y): (Option<f64>, Option<f64>) = (None, None);
    for s in &truth[from..to] {
        let Some((a, b)) = geo.leg(s.seq) else { continue };
        match leg_axis(a, b) {
            Some(LegAxis::Y) => {
                let d = (s.x_m - b[0]).abs();
                along_x = Some(along_x.map_or(d, |m| m.max(d)));
            }
            Some(LegAxis::X) => {
                let d = (s.y_m - b[1]).abs();
                along_y = Some(along_y.map_or(d, |m| m.max(d)));
            }
            None => {}
        }
    }
    (along_x, along_y)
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
    let Some(start) = truth.iter().position(|s| s.mode == MODE_MISSION) else { return out };
    out.extend((first_seq..truth[start].seq).map(|s| (s, truth[start].t_s)));
    for w in truth[start..].windows(2) {
        let (a, b) = (&w[0], &w[1]);
        if b.seq > a.seq && (a.mode == MODE_MISSION || b.mode == MODE_MISSION) {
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
    m.diving_overlength_m = diving_overlength_m(truth, geo);
    m.surfacing_overlength_m = surfacing_overlength_m(truth, geo);
    (m.max_overlength_x_m, m.max_overlength_y_m) = max_overlengths_m(truth, geo);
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
    for (i, s) in w.iter().enumerate() {
        if let Some((a, b)) = geo.leg(s.seq) {
            let d = cross_track_m(s.x_m, s.y_m, a, b);
            sq += d * d * dt(i);
            tt += dt(i);
        }
    }
    m.rms_cross_track_m = if tt > 0.0 { (sq / tt).sqrt() } else { 0.0 };
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_metric_has_a_value_and_a_unique_key() {
        assert_eq!(METRICS.len(), RunMetrics::default().values().len());
        let mut keys: Vec<&str> = METRICS.iter().map(|m| m.key).collect();
        keys.sort_unstable();
        keys.dedup();
        assert_eq!(keys.len(), METRICS.len());
    }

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
            mode: MODE_MISSION,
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
    }

    #[test]
    fn window_starts_in_mission_armed_and_ends_at_complete() {
        let mut v: Vec<_> = (0..10).map(|i| sample(f64::from(i), 2, 0.0, 0.0, 0.0)).collect();
        v[0].mode = 1;
        v[1].armed = false;
        v[7].mission_state = MISSION_STATE_COMPLETE;
        assert_eq!(mission_window(&v), Some((2, 7)));
        let m = compute(&v, &[], &table1(), 0);
        close(m.mission_time_s, 5.0);
        close(m.mean_surge_mps, 2.0);
    }

    /// Dive from 0 to 175 m, back to 170 m at depth, then an ascent overshooting to z = −0.7 m: the
    /// dive overshoot (5 m) counts, a deeper excursion after the ascent starts does not.
    #[test]
    fn diving_and_surfacing_overlengths_by_construction() {
        let g = table1();
        let mut v = Vec::new();
        let mut t = 0.0;
        let mut push = |seq, z: f64, v: &mut Vec<TruthSample>| {
            v.push(sample(t, seq, 0.0, 0.0, z));
            t += 1.0;
        };
        push(2, 0.0, &mut v);
        for k in 0..=175 {
            push(3, f64::from(k), &mut v); // dive to 175
        }
        for k in 0..5 {
            push(4, 175.0 - f64::from(k), &mut v); // back to 171..
        }
        push(15, 170.0, &mut v);
        push(16, 180.0, &mut v); // final ascent: deeper excursion, not a dive overshoot
        for k in 0..=170 {
            push(16, 170.0 - f64::from(k), &mut v);
        }
        push(16, -0.7, &mut v);
        push(16, -0.2, &mut v);
        close(diving_overlength_m(&v, &g).unwrap(), 5.0);
        close(surfacing_overlength_m(&v, &g).unwrap(), 0.7);
        // never above 170 and never above the surface: zero, not negative
        let flat: Vec<_> = v.iter().map(|s| TruthSample { z_m: s.z_m.clamp(0.0, 170.0), ..*s }).collect();
        close(diving_overlength_m(&flat, &g).unwrap(), 0.0);
        close(surfacing_overlength_m(&flat, &g).unwrap(), 0.0);
    }

    /// The surfacing window ends SURFACING_TAIL_S after completion: a later excursion (a longer log,
    /// because the run was stopped later) does not change the figure.
    #[test]
    fn surfacing_window_ends_a_fixed_tail_after_completion() {
        let g = table1();
        let mut v: Vec<TruthSample> = Vec::new();
        for k in 0..=170 {
            v.push(sample(f64::from(k), 16, 0.0, 0.0, 170.0 - f64::from(k)));
        }
        v.push(sample(171.0, 16, 0.0, 0.0, -0.4));
        let done = v.len();
        for k in 0..40 {
            v.push(TruthSample { mission_state: MISSION_STATE_COMPLETE, ..sample(172.0 + f64::from(k), 16, 0.0, 0.0, -0.5) });
        }
        v[done].mission_state = MISSION_STATE_COMPLETE;
        close(surfacing_overlength_m(&v, &g).unwrap(), 0.5);
        // 60 s after completion, outside the tail: ignored
        let n = v.len();
        v[n - 1].z_m = -3.0;
        close(surfacing_overlength_m(&v, &g).unwrap(), 0.5);
    }

    /// On the y-parallel leg to (300, 1000) the vehicle swings 10 m beyond x = 300 (overshoot after the
    /// corner); on the x-parallel leg to (450, 1000) it swings 7 m beyond y = 1000. Samples targeting
    /// other legs (even with large deviations) do not count for these rows.
    #[test]
    fn overlengths_along_x_and_y_by_construction() {
        let g = table1();
        let mut v = Vec::new();
        for k in 0..=100 {
            let s = f64::from(k) / 100.0;
            v.push(sample(f64::from(k), 4, 300.0 + 10.0 * (std::f64::consts::PI * s).sin(), 1000.0 * s, 170.0));
        }
        for k in 0..=100 {
            let s = f64::from(k) / 100.0;
            v.push(sample(200.0 + f64::from(k), 5, 300.0 + 150.0 * s, 1000.0 + 7.0 * (std::f64::consts::PI * s).sin(), 170.0));
        }
        v.push(sample(400.0, 10, 0.0, 500.0, 170.0)); // leg 9 -> 10 (y-parallel, x = 750): |0 - 750|
        let (x, y) = max_overlengths_m(&v[..v.len() - 1], &g);
        close(x.unwrap(), 10.0);
        close(y.unwrap(), 7.0);
        let (x, _) = max_overlengths_m(&v, &g);
        close(x.unwrap(), 750.0);
        // the dive leg 2 -> 3 is parallel to x in plan: a y excursion there counts along y
        let dive = vec![sample(0.0, 3, 200.0, 3.0, 85.0), sample(1.0, 3, 210.0, -4.0, 90.0)];
        let (x, y) = max_overlengths_m(&dive, &g);
        assert_eq!(x, None);
        close(y.unwrap(), 4.0);
    }

    #[test]
    fn energy_cross_track_and_mean_speed_by_construction() {
        let g = table1();
        // 10 s on the y-parallel leg to (300, 1000), 3 m off the line, X_prop 100 N at u = 2 m/s
        let mut v: Vec<_> =
            (0..=10).map(|k| TruthSample { x_prop_n: 100.0, ..sample(f64::from(k), 4, 303.0, 10.0 * f64::from(k), 170.0) }).collect();
        v[10].mission_state = MISSION_STATE_COMPLETE;
        let m = compute(&v, &[], &g, 7);
        close(m.mission_time_s, 10.0);
        close(m.propulsive_energy_j, 100.0 * 2.0 * 10.0);
        close(m.rms_cross_track_m, 3.0);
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
        v[0].mode = 1;
        v[6].mission_state = MISSION_STATE_COMPLETE;
        v[6].mode = 1; // HOLD after completion
        v[7].mission_state = MISSION_STATE_COMPLETE;
        v[7].mode = 1;
        assert_eq!(items_reached(&v, 1), vec![(1, 1.0), (2, 3.0), (3, 4.0), (4, 4.0), (5, 5.0), (6, 6.0)]);
        // MISSION entered before the first sample, item 1 already reached there
        assert_eq!(items_reached(&v[1..], 1)[..2], [(1, 1.0), (2, 3.0)]);
    }

    #[test]
    fn undefined_without_a_mission() {
        let v: Vec<_> = (0..5).map(|k| TruthSample { mode: 1, ..sample(f64::from(k), 4, 0.0, 0.0, 0.0) }).collect();
        let m = compute(&v, &[], &table1(), 0);
        assert_eq!((m.diving_overlength_m, m.surfacing_overlength_m, m.max_overlength_x_m, m.max_overlength_y_m), (None, None, None, None));
        assert_eq!(m.mission_time_s, 0.0);
        assert!(compute(&[], &[], &table1(), 0).observer_rms.is_none());
    }
}
