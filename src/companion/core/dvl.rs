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
//! A sample is **used** when: `quality` ≥ 0 (−1: bottom lock lost), `child_frame_id` = BODY_FRD,
//! vx, vy, vz finite, the velocity variances not negative, `time_usec` not going back and on the
//! ATTITUDE timeline (within [`super::control::TIME_JUMP_MS`]). Anything else is rejected and
//! counted, the observer runs on the gyros through it, and one STATUSTEXT per kind of rejection
//! says so. A lost lock (quality −1, what a DVL sends over soft ground or out of range) is not an
//! error: it is counted, and a STATUSTEXT says when the lock is lost and when it is back.
//!
//! **Water track.** An ODOMETRY from the same component with `estimator_type` =
//! MAV_ESTIMATOR_TYPE_NAIVE is the DVL's velocity relative to the water (auv-sitl's
//! `--dvl-water-track`, docs/mavlink.md §10.1): the same checks (its own counters and its own
//! STATUSTEXT per kind, "DVL water track rejected: …"), kept apart from the bottom track, and used
//! only when the bottom track is not (`SPD_DVL_WT`, `Core::measurement`).

use mavlink::dialects::common::{MavFrame, ODOMETRY_DATA};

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
}

/// Why a DVL sample was not used.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Rejection {
    NonFinite,
    Frame,
    NegativeVariance,
    TimeBack,
    OffTimeline,
}

impl Rejection {
    fn bit(self) -> u8 {
        1 << (self as u8)
    }
    /// ≤ 50 characters with the "auvspeed: " prefix (one STATUSTEXT chunk), water track.
    pub(super) fn water_text(self) -> &'static str {
        match self {
            Rejection::NonFinite => "DVL water track rejected: NaN",
            Rejection::Frame => "DVL water track rejected: frame",
            Rejection::NegativeVariance => "DVL water track rejected: variance",
            Rejection::TimeBack => "DVL water track rejected: time back",
            Rejection::OffTimeline => "DVL water track rejected: timeline",
        }
    }
    /// ≤ 50 characters with the "auvspeed: " prefix (one STATUSTEXT chunk).
    pub(super) fn text(self) -> &'static str {
        match self {
            Rejection::NonFinite => "DVL sample rejected: NaN velocity",
            Rejection::Frame => "DVL sample rejected: not BODY_FRD",
            Rejection::NegativeVariance => "DVL sample rejected: negative variance",
            Rejection::TimeBack => "DVL sample rejected: time went back",
            Rejection::OffTimeline => "DVL sample rejected: off the timeline",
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
    Rejected {
        why: Rejection,
        detail: String,
        first_of_kind: bool,
    },
    /// A water-track sample (accepted, invalid or rejected: see the stats); `rejected` carries
    /// the rejection when there was one.
    Water {
        rejected: Option<(Rejection, String, bool)>,
    },
}

/// Water-track samples: the newest two accepted, and the newest time seen.
#[derive(Debug, Default)]
struct WaterTrack {
    last: Option<(u64, [f64; 3])>,
    prev: Option<(u64, [f64; 3])>,
    newest_us: Option<u64>,
    /// Valid as of the newest sample (quality ≥ 0).
    valid: bool,
    announced: u8,
}

#[derive(Debug, Default)]
pub(super) struct DvlInput {
    /// Newest accepted locked sample and the one before it: (time_us, [u, v, w] m/s).
    last: Option<(u64, [f64; 3])>,
    prev: Option<(u64, [f64; 3])>,
    /// Newest sample time accepted (locked or not): "going back" is judged against it.
    newest_us: Option<u64>,
    /// Lock as of the newest sample, and since when it is lost (time_us of the first unlocked one).
    lost_since_us: Option<u64>,
    announced: u8,
    water: WaterTrack,
    pub(super) stats: DvlStats,
}

/// The checks every DVL velocity gets (frame, finite, variances), or the rejection.
fn check(o: &ODOMETRY_DATA) -> Result<[f64; 3], (Rejection, String)> {
    if o.child_frame_id != MavFrame::MAV_FRAME_BODY_FRD {
        return Err((Rejection::Frame, format!("ODOMETRY.child_frame_id = {:?}, expected MAV_FRAME_BODY_FRD", o.child_frame_id)));
    }
    if let Some((name, v)) = [("vx", o.vx), ("vy", o.vy), ("vz", o.vz)].into_iter().find(|(_, v)| !v.is_finite()) {
        return Err((Rejection::NonFinite, format!("ODOMETRY.{name} = {v} with quality {}", o.quality)));
    }
    // the diagonal of the upper-right triangle, row-major: entries 0, 6, 11
    if let Some((i, v)) = [0usize, 6, 11].into_iter().map(|i| (i, o.velocity_covariance[i])).find(|(_, v)| *v < 0.0) {
        return Err((Rejection::NegativeVariance, format!("ODOMETRY.velocity_covariance[{i}] = {v} < 0")));
    }
    Ok([f64::from(o.vx), f64::from(o.vy), f64::from(o.vz)])
}

/// The newest of `last`, `prev` a step at `t_us` may use (lockstep: strictly older than it).
fn pick(last: Option<(u64, [f64; 3])>, prev: Option<(u64, [f64; 3])>, t_us: u64, lockstep: bool) -> Option<(u64, [f64; 3])> {
    if lockstep { [last, prev].into_iter().flatten().find(|(ts, _)| *ts < t_us) } else { last }
}

impl DvlInput {
    pub(super) fn on_odometry(&mut self, o: &ODOMETRY_DATA, last_ctrl_ms: Option<u32>) -> Outcome {
        if o.estimator_type == mavlink::dialects::common::MavEstimatorType::MAV_ESTIMATOR_TYPE_NAIVE {
            return Outcome::Water { rejected: self.on_water(o, last_ctrl_ms) };
        }
        let t = o.time_usec;
        let reject = |s: &mut Self, why: Rejection, detail: String| {
            s.stats.rejected += 1;
            let first_of_kind = s.announced & why.bit() == 0;
            s.announced |= why.bit();
            Outcome::Rejected { why, detail, first_of_kind }
        };
        if let Some(c) = last_ctrl_ms
            && (t / 1000).abs_diff(u64::from(c)) > u64::from(super::control::TIME_JUMP_MS)
        {
            return reject(self, Rejection::OffTimeline, format!("ODOMETRY.time_usec = {t} is off the ATTITUDE timeline ({c} ms)"));
        }
        if let Some(n) = self.newest_us
            && t < n
        {
            return reject(self, Rejection::TimeBack, format!("ODOMETRY.time_usec = {t} went back from {n}"));
        }
        if o.quality < 0 {
            self.newest_us = Some(t);
            self.stats.unlocked += 1;
            let lost_now = self.lost_since_us.is_none();
            if lost_now {
                self.lost_since_us = Some(t);
                self.stats.lock_losses += 1;
            }
            return Outcome::Unlocked { lost_now };
        }
        let v = match check(o) {
            Ok(v) => v,
            Err((why, detail)) => return reject(self, why, detail),
        };
        self.newest_us = Some(t);
        if self.last.is_none_or(|(lt, _)| lt != t) {
            self.prev = self.last;
        }
        self.last = Some((t, v));
        self.stats.samples += 1;
        if self.lost_since_us.take().is_some() { Outcome::Regained } else { Outcome::Used }
    }

    /// A water-track sample: the bottom track's checks against its own timeline; the rejection
    /// (and whether it is the first of its kind) if there was one.
    fn on_water(&mut self, o: &ODOMETRY_DATA, last_ctrl_ms: Option<u32>) -> Option<(Rejection, String, bool)> {
        let t = o.time_usec;
        let w = &mut self.water;
        let checked = if let Some(c) = last_ctrl_ms
            && (t / 1000).abs_diff(u64::from(c)) > u64::from(super::control::TIME_JUMP_MS)
        {
            Err((Rejection::OffTimeline, format!("water-track ODOMETRY.time_usec = {t} is off the ATTITUDE timeline ({c} ms)")))
        } else if let Some(n) = w.newest_us
            && t < n
        {
            Err((Rejection::TimeBack, format!("water-track ODOMETRY.time_usec = {t} went back from {n}")))
        } else if o.quality < 0 {
            w.newest_us = Some(t);
            w.valid = false;
            self.stats.water_invalid += 1;
            return None;
        } else {
            check(o).map_err(|(why, d)| (why, format!("water-track {d}")))
        };
        match checked {
            Ok(v) => {
                w.newest_us = Some(t);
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
        if !self.water.valid && self.water.newest_us.is_some_and(|n| n > ts && (!lockstep || n < t_us)) {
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
        self.newest_us = None;
        self.water = WaterTrack { announced: self.water.announced, ..WaterTrack::default() };
    }
}
