//! What the vehicle refuses, and how it says so.
//! - Inputs with a NaN, inf or out-of-range field (setpoints, command parameters, mission items;
//!   `docs/mavlink.md` §11): counted in `rejected_inputs`, logged naming the field, told as
//!   STATUSTEXT; the previous value stays.
//! - Frames refused by the signing check (§12): counted per reason, and reported at most once per 2 s
//!   of wall time per (reason, source) with the number of frames since the last report, so a
//!   companion streaming at 50 Hz with a wrong key is one line every 2 s, not 100.
//! - Speed setpoints from anyone but a companion component of this system (§11): counted in
//!   `setpoints_refused` and reported the same way (a GCS streaming thrust at 50 Hz: one line per 2 s).
//!
//! The limiter remembers at most [`MAX_ENTRIES`] (reason, source); beyond that (a flood from random
//! sources) idle entries are forgotten and, if none is idle, new sources share one "others" entry
//! reported at most once per 2 s: the counters stay exact, only the log lines are pooled.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use mavlink::dialects::common::MavSeverity;

use super::core::Core;
use super::link::EndpointId;
use super::send::clip;
use super::stats::bump;
use super::throttle::Throttle;
use auv_mavlink::frame::Frame;
use auv_mavlink::signing::Reject;

/// Shortest wall time between two reports of one (reason, source).
const REPORT_EVERY: Duration = Duration::from_secs(2);

/// Appended to a report counted under "others" ([`RejectLog`] full).
const OTHERS: &str = ", counting all sources beyond the 64 tracked";

/// What a rate-limited report is about: a signing rejection, or a setpoint from a sender without
/// speed authority.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum Refusal {
    Signing(u8),
    NotCompanion,
}

/// Most (refusal, sysid, compid) the report limiter remembers. A wrongly signed or unsigned frame
/// is refused before its source is learned (§12), so a flood of such frames from random (sysid,
/// compid) would otherwise add an entry per source, never freed (up to 4 × 65 536). 64, as the
/// router's route table: a session has a few ground stations, a companion and tools.
pub(super) const MAX_ENTRIES: usize = 64;

/// What [`RejectLog::note`] decided.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct Report {
    /// Refusals since the last report (this one included).
    pub(super) n: u64,
    /// Counted under "others": the table was full (then `n` counts frames of every source not in it).
    pub(super) others: bool,
}

/// Rate limit of the rejection reports: (refusal, sysid, compid) → last report and frames since; at
/// most [`MAX_ENTRIES`] keys. When the table is full, idle entries are forgotten; if none is, a new
/// source is counted in one shared "others" entry with its own 2 s budget.
#[derive(Default)]
pub(super) struct RejectLog {
    last: BTreeMap<(Refusal, u8, u8), Throttle>,
    others: Throttle,
}

impl RejectLog {
    /// Counts one rejection; `Some(report)`: report now.
    fn note(&mut self, why: Refusal, src: (u8, u8), now: Instant) -> Option<Report> {
        let key = (why, src.0, src.1);
        if self.last.len() >= MAX_ENTRIES && !self.last.contains_key(&key) {
            self.last.retain(|_, e| !e.idle(now, REPORT_EVERY));
        }
        if self.last.len() >= MAX_ENTRIES && !self.last.contains_key(&key) {
            return self.others.note(now, REPORT_EVERY).map(|n| Report { n, others: true });
        }
        self.last.entry(key).or_default().note(now, REPORT_EVERY).map(|n| Report { n, others: false })
    }
}

impl Core {
    /// Log a refused input (naming the field), count it, and tell the GCS.
    pub(super) fn reject(&mut self, what: &str) {
        bump(&self.stats.rejected_inputs);
        tracing::warn!("rejected: {what}");
        self.statustext(MavSeverity::MAV_SEVERITY_WARNING, &clip(&format!("Rejected: {what}")));
    }

    /// A frame refused by the signing check: counted, and reported as in the module docs.
    pub(super) fn signature_rejected(&mut self, why: Reject, frame: &Frame, ep: EndpointId) {
        bump(match why {
            Reject::Unsigned => &self.stats.unsigned_rejected,
            Reject::BadSignature => &self.stats.bad_signature,
            Reject::Replay => &self.stats.replay_rejected,
        });
        let Some(Report { n, others }) = self.rejects.note(Refusal::Signing(why as u8), (frame.sysid, frame.compid), Instant::now()) else {
            return;
        };
        let desc = self.router.eps.get(&ep).map(|e| e.desc.clone()).unwrap_or_default();
        tracing::warn!(
            "signing: rejected {} frame (msg {}) from {}/{} on {desc} ({n} such frame(s) since the last report{})",
            why.as_str(),
            frame.msgid,
            frame.sysid,
            frame.compid,
            if others { OTHERS } else { "" }
        );
        let text = format!("Rejected: {} msg {} from {}/{}", why.as_str(), frame.msgid, frame.sysid, frame.compid);
        self.statustext(MavSeverity::MAV_SEVERITY_WARNING, &clip(&text));
    }
}

impl Core {
    /// A speed setpoint from `src`, which has no speed authority: counted, logged and told at most
    /// once per 2 s of wall time per source.
    pub(super) fn setpoint_refused(&mut self, msg: &str, src: (u8, u8)) {
        bump(&self.stats.setpoints_refused);
        let Some(Report { n, others }) = self.rejects.note(Refusal::NotCompanion, src, Instant::now()) else {
            return;
        };
        tracing::warn!(
            "refused {msg} from {}/{}: speed setpoints are taken from companion components {}..={} of system {} only ({n} since the last report{})",
            src.0,
            src.1,
            super::core::COMPANION_COMPIDS.start(),
            super::core::COMPANION_COMPIDS.end(),
            self.sysid,
            if others { OTHERS } else { "" }
        );
        // at most 44 characters, so the sender's ids survive the 50-character STATUSTEXT
        let text = format!("Refused thrust from {}/{}: not a companion", src.0, src.1);
        self.statustext(MavSeverity::MAV_SEVERITY_WARNING, &clip(&text));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_report_per_two_seconds_per_reason_and_source() {
        let t0 = Instant::now();
        let mut log = RejectLog::default();
        let at = |ms: u64| t0 + Duration::from_millis(ms);
        let unsigned = Refusal::Signing(Reject::Unsigned as u8);
        let n = |n| Some(Report { n, others: false });
        assert_eq!(log.note(unsigned, (1, 191), at(0)), n(1), "the first at once");
        for ms in (20..2000).step_by(20) {
            assert_eq!(log.note(unsigned, (1, 191), at(ms)), None);
        }
        // another reason or another source has its own budget
        assert_eq!(log.note(Refusal::Signing(Reject::BadSignature as u8), (1, 191), at(500)), n(1));
        assert_eq!(log.note(Refusal::NotCompanion, (1, 191), at(500)), n(1));
        assert_eq!(log.note(unsigned, (1, 192), at(500)), n(1));
        // 2 s after the first: one report counting the 99 held plus this one
        assert_eq!(log.note(unsigned, (1, 191), at(2000)), n(100));
        assert_eq!(log.note(unsigned, (1, 191), at(2001)), None);
    }

    #[test]
    fn the_table_is_capped_and_the_sources_beyond_share_one_budget() {
        let t0 = Instant::now();
        let mut log = RejectLog::default();
        let at = |ms: u64| t0 + Duration::from_millis(ms);
        let why = Refusal::Signing(Reject::BadSignature as u8);
        let src = |i: u32| ((i >> 8) as u8, i as u8);
        // a flood from 65 536 sources within one second: each source reported once while there is room
        let (mut own, mut pooled, mut pooled_frames) = (0, 0, 0);
        for i in 0..65_536u32 {
            let ms = u64::from(i) / 100;
            match log.note(why, src(i), at(ms)) {
                Some(Report { others: false, n }) => {
                    assert_eq!(n, 1);
                    own += 1;
                }
                Some(Report { others: true, n }) => {
                    pooled += 1;
                    pooled_frames += n;
                }
                None => {}
            }
            assert!(log.last.len() <= MAX_ENTRIES);
        }
        assert_eq!(own, MAX_ENTRIES, "the first 64 sources reported on their own");
        // 655 ms of flood: the pool reported once, at its first frame
        assert_eq!((pooled, pooled_frames), (1, 1));
        assert_eq!(log.others.held(), 65_536 - 64 - 1, "every pooled frame counted");
        // 2 s later the 64 are idle: forgotten for a newcomer, which gets its own entry again
        assert_eq!(log.note(why, (250, 250), at(3000)), Some(Report { n: 1, others: false }));
        assert_eq!(log.last.len(), 1);
    }

    #[test]
    fn a_refused_input_is_counted() {
        let mut core = Core::for_tests(0);
        core.reject(&"MANUAL_CONTROL.x = 5000 (-1000..1000) ".repeat(3));
        assert_eq!(core.stats.snapshot().rejected_inputs, 1);
    }
}
