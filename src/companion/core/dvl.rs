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
    Unlocked { lost_now: bool },
    Regained,
    Rejected { why: Rejection, detail: String, first_of_kind: bool },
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
    pub(super) stats: DvlStats,
}

impl DvlInput {
    pub(super) fn on_odometry(&mut self, o: &ODOMETRY_DATA, last_ctrl_ms: Option<u32>) -> Outcome {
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
        if o.child_frame_id != MavFrame::MAV_FRAME_BODY_FRD {
            return reject(
                self,
                Rejection::Frame,
                format!("ODOMETRY.child_frame_id = {:?}, expected MAV_FRAME_BODY_FRD", o.child_frame_id),
            );
        }
        if let Some((name, v)) = [("vx", o.vx), ("vy", o.vy), ("vz", o.vz)].into_iter().find(|(_, v)| !v.is_finite()) {
            return reject(self, Rejection::NonFinite, format!("ODOMETRY.{name} = {v} with quality {}", o.quality));
        }
        // the diagonal of the upper-right triangle, row-major: entries 0, 6, 11
        if let Some((i, v)) = [0usize, 6, 11].into_iter().map(|i| (i, o.velocity_covariance[i])).find(|(_, v)| *v < 0.0) {
            return reject(self, Rejection::NegativeVariance, format!("ODOMETRY.velocity_covariance[{i}] = {v} < 0"));
        }
        self.newest_us = Some(t);
        if self.last.is_none_or(|(lt, _)| lt != t) {
            self.prev = self.last;
        }
        self.last = Some((t, [f64::from(o.vx), f64::from(o.vy), f64::from(o.vz)]));
        self.stats.samples += 1;
        if self.lost_since_us.take().is_some() { Outcome::Regained } else { Outcome::Used }
    }

    /// The DVL velocity a step at `t_ms` uses, or None (gyros only): the newest locked sample at
    /// most `tmo_ms` old — in lockstep the newest strictly older than the step, like the other
    /// samples — unless a newer sample said the lock is lost.
    pub(super) fn velocity(&self, t_ms: u32, lockstep: bool, tmo_ms: f64) -> Option<[f64; 3]> {
        let t_us = u64::from(t_ms) * 1000;
        let sample = if lockstep { [self.last, self.prev].into_iter().flatten().find(|(ts, _)| *ts < t_us) } else { self.last };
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
    }
}
