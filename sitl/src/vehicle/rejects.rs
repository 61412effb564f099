//! What the vehicle refuses, and how it says so.
//! - Inputs with a NaN, inf or out-of-range field (setpoints, command parameters, mission items;
//!   `docs/mavlink.md` §11): counted in `rejected_inputs`, logged naming the field, told as
//!   STATUSTEXT; the previous value stays.
//! - Frames refused by the signing check (§12): counted per reason, and reported at most once per 2 s
//!   of wall time per (reason, source) with the number of frames since the last report, so a
//!   companion streaming at 50 Hz with a wrong key is one line every 2 s, not 100.
//! - Speed setpoints from anyone but a companion component of this system (§11): counted in
//!   `setpoints_refused` and reported the same way (a GCS streaming thrust at 50 Hz: one line per 2 s).

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use mavlink::dialects::common::MavSeverity;

use super::core::Core;
use super::link::EndpointId;
use super::send::clip;
use super::stats::bump;
use auv_mavlink::frame::Frame;
use auv_mavlink::signing::Reject;

/// Shortest wall time between two reports of one (reason, source).
const REPORT_EVERY: Duration = Duration::from_secs(2);

/// What a rate-limited report is about: a signing rejection, or a setpoint from a sender without
/// speed authority.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum Refusal {
    Signing(u8),
    NotCompanion,
}

/// Rate limit of the rejection reports: (refusal, sysid, compid) → last report and frames since.
#[derive(Default)]
pub(super) struct RejectLog {
    last: BTreeMap<(Refusal, u8, u8), (Option<Instant>, u64)>,
}

impl RejectLog {
    /// Counts one rejection; `Some(n)`: report now, `n` frames since the last report (this one included).
    fn note(&mut self, why: Refusal, src: (u8, u8), now: Instant) -> Option<u64> {
        let e = self.last.entry((why, src.0, src.1)).or_insert((None, 0));
        e.1 += 1;
        if e.0.is_some_and(|last| now.duration_since(last) < REPORT_EVERY) {
            return None;
        }
        let n = e.1;
        *e = (Some(now), 0);
        Some(n)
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
        let Some(n) = self.rejects.note(Refusal::Signing(why as u8), (frame.sysid, frame.compid), Instant::now()) else {
            return;
        };
        let desc = self.router.eps.get(&ep).map(|e| e.desc.clone()).unwrap_or_default();
        tracing::warn!(
            "signing: rejected {} frame (msg {}) from {}/{} on {desc} ({n} such frame(s) since the last report)",
            why.as_str(),
            frame.msgid,
            frame.sysid,
            frame.compid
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
        let Some(n) = self.rejects.note(Refusal::NotCompanion, src, Instant::now()) else {
            return;
        };
        tracing::warn!(
            "refused {msg} from {}/{}: speed setpoints are taken from companion components {}..={} of system {} only ({n} since the last report)",
            src.0,
            src.1,
            super::core::COMPANION_COMPIDS.start(),
            super::core::COMPANION_COMPIDS.end(),
            self.sysid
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
        assert_eq!(log.note(unsigned, (1, 191), at(0)), Some(1), "the first at once");
        for ms in (20..2000).step_by(20) {
            assert_eq!(log.note(unsigned, (1, 191), at(ms)), None);
        }
        // another reason or another source has its own budget
        assert_eq!(log.note(Refusal::Signing(Reject::BadSignature as u8), (1, 191), at(500)), Some(1));
        assert_eq!(log.note(Refusal::NotCompanion, (1, 191), at(500)), Some(1));
        assert_eq!(log.note(unsigned, (1, 192), at(500)), Some(1));
        // 2 s after the first: one report counting the 99 held plus this one
        assert_eq!(log.note(unsigned, (1, 191), at(2000)), Some(100));
        assert_eq!(log.note(unsigned, (1, 191), at(2001)), None);
    }

    #[test]
    fn a_refused_input_is_counted() {
        let mut core = Core::for_tests(0);
        core.reject(&"MANUAL_CONTROL.x = 5000 (-1000..1000) ".repeat(3));
        assert_eq!(core.stats.snapshot().rejected_inputs, 1);
    }
}
