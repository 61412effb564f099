//! The DVL's velocity (`SPD_VEL_SRC` = 1): ODOMETRY from the DVL's own component, what is accepted,
//! which sample a step uses, and what the companion says about it.
//!
//! Why ODOMETRY from component 158: on a BlueOS-style vehicle the DVL driver runs on the companion
//! and owns the DVL (Water Linked's extension sends VISION_POSITION_DELTA, an ardupilotmega
//! message, to ArduSub); in MAVLink's common dialect ODOMETRY is the message that carries a
//! body-frame velocity with a validity (`quality` −1 = failed) and PX4 and ArduPilot both read it
//! for external velocity. auv-sitl sends it as MAV_COMP_ID_PERIPHERAL (158) of the vehicle's system
//! at the DVL's rate (docs/mavlink.md).
//!
//! A sample is **used** when: its `time_usec` passes the time gate every timestamped input passes
//! ([`super::timegate`]: a vehicle clock to judge it by, not ahead of it by more than about one
//! ATTITUDE period, on its timeline, not going back, not a duplicate), `quality` ≥ 0 (−1: bottom
//! lock lost) and ≥ `SPD_DVL_QMIN`, `child_frame_id` = BODY_FRD, vx, vy, vz finite and within the
//! physical bound ([`physical_bound_mps`]: 3 × the vehicle's top speed from its vehicle file, 18 m/s
//! for the NPS AUV), the velocity variances not negative. Anything else is rejected and counted,
//! the observer runs on the gyros through it, and one STATUSTEXT per kind of rejection says so.
//! The newest sample again, the same in every field (a lockstep resend), is ignored (`repeats`).
//!
//! **Quality.** MAVLink's ODOMETRY.quality is −1 failed, 0 unknown, 1..100 worst..best. As
//! ArduPilot (`VISO_QUAL_MIN`) and PX4 (`EKF2_EV_QMIN`) do, a sample below a minimum quality is
//! not fused at all rather than weighed: `SPD_DVL_QMIN`, default 0 as theirs (unknown and every
//! quality taken). The observer has fixed gains per C; it has no measurement variance to scale. A lost lock (quality −1, what a DVL sends over soft ground or out of range) is not an
//! error: it is counted, and a STATUSTEXT says when the lock is lost and when it is back.
//!
//! **Water track.** An ODOMETRY from the same component with `estimator_type` =
//! MAV_ESTIMATOR_TYPE_NAIVE is the DVL's velocity relative to the water (auv-sitl's
//! `--dvl-water-track`, docs/mavlink.md §10.1): the same checks (its own counters and its own
//! STATUSTEXT per kind, "DVL water track rejected: …"), kept apart from the bottom track, and used
//! only when the bottom track is not (`SPD_DVL_WT`, `Core::measurement`).

use mavlink::dialects::common::{MavFrame, ODOMETRY_DATA};

use super::timegate;

/// MAV_COMP_ID_PERIPHERAL: the DVL's component (auv-sitl's, and ours to listen to).
pub const DVL_COMPID: u8 = 158;

/// Counters of the DVL input (never reset).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct DvlStats {
    /// Locked samples accepted.
    pub samples: u64,
    /// Samples with quality −1 (no bottom lock).
    pub unlocked: u64,
    /// Malformed samples rejected (NaN, frame, negative variance, time).
    pub rejected: u64,
    /// Locked → not locked transitions.
    pub lock_losses: u64,
    /// Control steps with C = I (DVL used) and with C = gyros only.
    pub steps_full: u64,
    pub steps_gyros: u64,
    /// Water-track samples accepted, marked invalid (quality −1), and rejected (malformed).
    pub water_samples: u64,
    pub water_invalid: u64,
    pub water_rejected: u64,
    /// Control steps on the water track plus the current estimate (C = I, bottom lock lost).
    pub steps_water: u64,
    /// Copies of the newest sample, the same in every field (a lockstep resend of a tick whose
    /// answer was lost), bottom and water track: ignored.
    pub repeats: u64,
    pub water_repeats: u64,
}

/// Why a DVL sample was not used.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Rejection {
    NonFinite,
    Frame,
    NegativeVariance,
    TimeBack,
    OffTimeline,
    /// Before the first ATTITUDE: no clock to judge its time by ([`super::timegate`]).
    NoClock,
    /// Dated ahead of the vehicle's clock by more than the tolerance.
    Ahead,
    /// The time of a sample already taken, with other values.
    Duplicate,
    /// `quality` 0..`SPD_DVL_QMIN` (exclusive).
    LowQuality,
    /// A velocity component beyond the physical bound (the field named).
    OutOfBounds(&'static str),
}

impl Rejection {
    fn bit(self) -> u16 {
        let k = match self {
            Rejection::NonFinite => 0,
            Rejection::Frame => 1,
            Rejection::NegativeVariance => 2,
            Rejection::TimeBack => 3,
            Rejection::OffTimeline => 4,
            Rejection::NoClock => 5,
            Rejection::Ahead => 6,
            Rejection::Duplicate => 7,
            Rejection::LowQuality => 8,
            Rejection::OutOfBounds(_) => 9,
        };
        1 << k
    }
    fn of_time(r: timegate::Refusal) -> Rejection {
        match r {
            timegate::Refusal::NoClock => Rejection::NoClock,
            timegate::Refusal::Ahead { .. } => Rejection::Ahead,
            timegate::Refusal::OffTimeline { .. } => Rejection::OffTimeline,
            timegate::Refusal::Back { .. } => Rejection::TimeBack,
            timegate::Refusal::Duplicate => Rejection::Duplicate,
        }
    }
    /// ≤ 50 characters with the "auvspeed: " prefix (one STATUSTEXT chunk), water track.
    pub(super) fn water_text(self) -> String {
        match self {
            Rejection::NonFinite => "DVL water track rejected: NaN".into(),
            Rejection::Frame => "DVL water track rejected: frame".into(),
            Rejection::NegativeVariance => "DVL water track rejected: variance".into(),
            Rejection::TimeBack => "DVL water track rejected: time back".into(),
            Rejection::OffTimeline => "DVL water track rejected: timeline".into(),
            Rejection::NoClock => "DVL water track rejected: no clock".into(),
            Rejection::Ahead => "DVL water track rejected: ahead".into(),
            Rejection::Duplicate => "DVL water track rejected: duplicate".into(),
            Rejection::LowQuality => "DVL water track rejected: quality".into(),
            Rejection::OutOfBounds(f) => format!("DVL water track rejected: {f} bound"),
        }
    }
    /// ≤ 50 characters with the "auvspeed: " prefix (one STATUSTEXT chunk).
    pub(super) fn text(self) -> String {
        match self {
            Rejection::NonFinite => "DVL sample rejected: NaN velocity".into(),
            Rejection::Frame => "DVL sample rejected: not BODY_FRD".into(),
            Rejection::NegativeVariance => "DVL sample rejected: negative variance".into(),
            Rejection::TimeBack => "DVL sample rejected: time went back".into(),
            Rejection::OffTimeline => "DVL sample rejected: off the timeline".into(),
            Rejection::NoClock => "DVL sample rejected: no vehicle clock".into(),
            Rejection::Ahead => "DVL sample rejected: dated ahead".into(),
            Rejection::Duplicate => "DVL sample rejected: duplicate time".into(),
            Rejection::LowQuality => "DVL sample rejected: low quality".into(),
            Rejection::OutOfBounds(f) => format!("DVL sample rejected: {f} beyond bound"),
        }
    }
}

/// What happened to a sample, for the caller's log and STATUSTEXT.
#[derive(Debug, Clone, PartialEq)]
pub(super) enum Outcome {
    Used,
    Unlocked {
        lost_now: bool,
    },
    Regained,
    /// The newest sample again, the same in every field (a lockstep resend): nothing to do.
    Repeat,
    Rejected {
        why: Rejection,
        detail: String,
        first_of_kind: bool,
    },
    /// A water-track sample (accepted, invalid, repeated or rejected: see the stats); `rejected`
    /// carries the rejection when there was one.
    Water {
        rejected: Option<(Rejection, String, bool)>,
    },
}

/// What a sample is compared on to tell a repeat from a duplicate: its time, velocity bits and
/// quality.
type Fingerprint = (u64, [u32; 3], i8);

fn fingerprint(o: &ODOMETRY_DATA) -> Fingerprint {
    (o.time_usec, [o.vx.to_bits(), o.vy.to_bits(), o.vz.to_bits()], o.quality)
}

/// Water-track samples: the newest two accepted, and the newest time seen.
#[derive(Debug, Default)]
struct WaterTrack {
    last: Option<(u64, [f64; 3])>,
    prev: Option<(u64, [f64; 3])>,
    newest: Option<Fingerprint>,
    /// Valid as of the newest sample (quality ≥ 0).
    valid: bool,
    announced: u16,
}

/// What the checks of a sample need besides the sample: the vehicle's clock (the time gate), the
/// lowest quality taken (`SPD_DVL_QMIN`) and the physical bound of a velocity component.
#[derive(Debug, Clone, Copy)]
pub(super) struct Limits {
    pub(super) clock: timegate::Clock,
    pub(super) quality_min: f64,
    pub(super) bound_mps: f64,
}

/// The physical bound of a DVL velocity component when no vehicle file gave one [m/s]: beyond
/// any AUV's (the NPS AUV's is 18 m/s, [`physical_bound_mps`]).
pub const DEFAULT_BOUND_MPS: f64 = 20.0;

/// A velocity component is physically possible up to this many times the vehicle's top speed.
pub const BOUND_TOP_SPEEDS: f64 = 3.0;

/// The vehicle's top speed [m/s] from its vehicle file: straight-line trim at full propeller
/// demand, for each limit set (the paper's thrust bound: u = √(T_max / −X_uu); a shaft-speed
/// bound: u = eta_gain · n_max), the larger; `x_uu` the dimensional surge drag (negative).
pub fn top_speed_mps(vf: &vehicle_file::VehicleFile, x_uu: f64) -> Option<f64> {
    use vehicle_file::ShaftLimit;
    let of = |l: &ShaftLimit| match *l {
        ShaftLimit::Thrust { max_n, .. } => (x_uu < 0.0 && max_n > 0.0).then(|| (max_n / -x_uu).sqrt()),
        ShaftLimit::ShaftSpeed { min_rpm, max_rpm } => {
            Some(vf.propulsion.eta_gain_m_per_rad * min_rpm.abs().max(max_rpm.abs()) * std::f64::consts::TAU / 60.0)
        }
    };
    let speeds = [of(&vf.actuators.paper.shaft), of(&vf.actuators.mss.shaft)];
    speeds.into_iter().flatten().filter(|u| u.is_finite() && *u > 0.0).reduce(f64::max)
}

/// The bound a DVL velocity component must be within: [`BOUND_TOP_SPEEDS`] × the top speed.
pub fn physical_bound_mps(vf: &vehicle_file::VehicleFile, x_uu: f64) -> f64 {
    top_speed_mps(vf, x_uu).map_or(DEFAULT_BOUND_MPS, |u| BOUND_TOP_SPEEDS * u)
}

#[derive(Debug, Default)]
pub(super) struct DvlInput {
    /// Newest accepted locked sample and the one before it: (time_us, [u, v, w] m/s).
    last: Option<(u64, [f64; 3])>,
    prev: Option<(u64, [f64; 3])>,
    /// Newest sample accepted (locked or not): "going back" is judged against its time, a repeat
    /// against all of it.
    newest: Option<Fingerprint>,
    /// Lock as of the newest sample, and since when it is lost (time_us of the first unlocked one).
    lost_since_us: Option<u64>,
    announced: u16,
    water: WaterTrack,
    pub(super) stats: DvlStats,
}

/// The checks every DVL velocity gets (frame, finite, physical bound, variances), or the rejection.
fn check(o: &ODOMETRY_DATA, bound_mps: f64) -> Result<[f64; 3], (Rejection, String)> {
    if o.child_frame_id != MavFrame::MAV_FRAME_BODY_FRD {
        return Err((Rejection::Frame, format!("ODOMETRY.child_frame_id = {:?}, expected MAV_FRAME_BODY_FRD", o.child_frame_id)));
    }
    let v = [("vx", o.vx), ("vy", o.vy), ("vz", o.vz)];
    if let Some((name, v)) = v.into_iter().find(|(_, v)| !v.is_finite()) {
        return Err((Rejection::NonFinite, format!("ODOMETRY.{name} = {v} with quality {}", o.quality)));
    }
    if let Some((name, v)) = v.into_iter().find(|(_, v)| f64::from(v.abs()) > bound_mps) {
        return Err((
            Rejection::OutOfBounds(name),
            format!(
                "ODOMETRY.{name} = {v} m/s is beyond the physical bound of ±{bound_mps:.1} m/s ({BOUND_TOP_SPEEDS} × the vehicle's top speed)"
            ),
        ));
    }
    // the diagonal of the upper-right triangle, row-major: entries 0, 6, 11
    if let Some((i, v)) = [0usize, 6, 11].into_iter().map(|i| (i, o.velocity_covariance[i])).find(|(_, v)| *v < 0.0) {
        return Err((Rejection::NegativeVariance, format!("ODOMETRY.velocity_covariance[{i}] = {v} < 0")));
    }
    Ok([f64::from(o.vx), f64::from(o.vy), f64::from(o.vz)])
}

/// The time gate for sample `o` against `newest`, as a rejection naming the field.
fn gate(o: &ODOMETRY_DATA, newest: Option<Fingerprint>, clock: timegate::Clock, what: &str) -> Result<timegate::Pass, (Rejection, String)> {
    let same = newest == Some(fingerprint(o));
    timegate::check(o.time_usec, clock, newest.map(|n| n.0), same)
        .map_err(|r| (Rejection::of_time(r), format!("{what}ODOMETRY.time_usec = {} {}", o.time_usec, r.why())))
}

/// The newest of `last`, `prev` a step at `t_us` may use (lockstep: strictly older than it).
fn pick(last: Option<(u64, [f64; 3])>, prev: Option<(u64, [f64; 3])>, t_us: u64, lockstep: bool) -> Option<(u64, [f64; 3])> {
    if lockstep { [last, prev].into_iter().flatten().find(|(ts, _)| *ts < t_us) } else { last }
}

impl DvlInput {
    pub(super) fn on_odometry(&mut self, o: &ODOMETRY_DATA, lim: &Limits) -> Outcome {
        if o.estimator_type == mavlink::dialects::common::MavEstimatorType::MAV_ESTIMATOR_TYPE_NAIVE {
            return Outcome::Water { rejected: self.on_water(o, lim) };
        }
        let t = o.time_usec;
        let reject = |s: &mut Self, (why, detail): (Rejection, String)| {
            s.stats.rejected += 1;
            let first_of_kind = s.announced & why.bit() == 0;
            s.announced |= why.bit();
            Outcome::Rejected { why, detail, first_of_kind }
        };
        match gate(o, self.newest, lim.clock, "") {
            Ok(timegate::Pass::New) => {}
            Ok(timegate::Pass::Repeat) => {
                self.stats.repeats += 1;
                return Outcome::Repeat;
            }
            Err(r) => return reject(self, r),
        }
        if o.quality < 0 {
            self.newest = Some(fingerprint(o));
            self.stats.unlocked += 1;
            let lost_now = self.lost_since_us.is_none();
            if lost_now {
                self.lost_since_us = Some(t);
                self.stats.lock_losses += 1;
            }
            return Outcome::Unlocked { lost_now };
        }
        if f64::from(o.quality) < lim.quality_min {
            return reject(
                self,
                (Rejection::LowQuality, format!("ODOMETRY.quality = {} is below SPD_DVL_QMIN = {}", o.quality, lim.quality_min)),
            );
        }
        let v = match check(o, lim.bound_mps) {
            Ok(v) => v,
            Err(r) => return reject(self, r),
        };
        self.newest = Some(fingerprint(o));
        if self.last.is_none_or(|(lt, _)| lt != t) {
            self.prev = self.last;
        }
        self.last = Some((t, v));
        self.stats.samples += 1;
        if self.lost_since_us.take().is_some() { Outcome::Regained } else { Outcome::Used }
    }

    /// A water-track sample: the bottom track's checks against its own timeline; the rejection
    /// (and whether it is the first of its kind) if there was one.
    fn on_water(&mut self, o: &ODOMETRY_DATA, lim: &Limits) -> Option<(Rejection, String, bool)> {
        let t = o.time_usec;
        let w = &mut self.water;
        let checked = match gate(o, w.newest, lim.clock, "water-track ") {
            Ok(timegate::Pass::Repeat) => {
                self.stats.water_repeats += 1;
                return None;
            }
            Err(r) => Err(r),
            Ok(timegate::Pass::New) if o.quality < 0 => {
                w.newest = Some(fingerprint(o));
                w.valid = false;
                self.stats.water_invalid += 1;
                return None;
            }
            Ok(timegate::Pass::New) if f64::from(o.quality) < lim.quality_min => Err((
                Rejection::LowQuality,
                format!("water-track ODOMETRY.quality = {} is below SPD_DVL_QMIN = {}", o.quality, lim.quality_min),
            )),
            Ok(timegate::Pass::New) => check(o, lim.bound_mps).map_err(|(why, d)| (why, format!("water-track {d}"))),
        };
        match checked {
            Ok(v) => {
                w.newest = Some(fingerprint(o));
                w.valid = true;
                if w.last.is_none_or(|(lt, _)| lt != t) {
                    w.prev = w.last;
                }
                w.last = Some((t, v));
                self.stats.water_samples += 1;
                None
            }
            Err((why, detail)) => {
                self.stats.water_rejected += 1;
                let first = w.announced & why.bit() == 0;
                w.announced |= why.bit();
                Some((why, detail, first))
            }
        }
    }

    /// The water-track velocity (relative to the water, body axes) a step at `t_ms` may use: the
    /// newest accepted sample at most `tmo_ms` old (lockstep: strictly older than the step), unless
    /// a newer one said it is invalid.
    pub(super) fn water_velocity(&self, t_ms: u32, lockstep: bool, tmo_ms: f64) -> Option<[f64; 3]> {
        let t_us = u64::from(t_ms) * 1000;
        let (ts, v) = pick(self.water.last, self.water.prev, t_us, lockstep)?;
        if !self.water.valid && self.water.newest.is_some_and(|(n, ..)| n > ts && (!lockstep || n < t_us)) {
            return None;
        }
        ((t_us.abs_diff(ts) as f64) * 1e-3 <= tmo_ms).then_some(v)
    }

    /// The DVL velocity a step at `t_ms` uses, or None (gyros only): the newest locked sample at
    /// most `tmo_ms` old — in lockstep the newest strictly older than the step, like the other
    /// samples — unless a newer sample said the lock is lost.
    pub(super) fn velocity(&self, t_ms: u32, lockstep: bool, tmo_ms: f64) -> Option<[f64; 3]> {
        let t_us = u64::from(t_ms) * 1000;
        let sample = pick(self.last, self.prev, t_us, lockstep);
        let (ts, v) = sample?;
        if self.lost_since_us.is_some_and(|l| l > ts && (!lockstep || l < t_us)) {
            return None;
        }
        ((t_us.abs_diff(ts) as f64) * 1e-3 <= tmo_ms).then_some(v)
    }

    /// A restart of the vehicle's time base: old samples are on the old timeline.
    pub(super) fn restart(&mut self) {
        self.last = None;
        self.prev = None;
        self.newest = None;
        self.water = WaterTrack { announced: self.water.announced, ..WaterTrack::default() };
    }
}
