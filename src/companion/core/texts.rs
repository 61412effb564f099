//! The companion's own STATUSTEXT, rate-limited on wall time as the vehicle's
//! (`sitl/src/vehicle/statustext.rs`): a token bucket ([`BURST`] texts, refilled at [`PER_S`] per
//! wall second) in front of a short queue ([`QUEUE`] texts). When the queue is full the least
//! important text (highest MAV_SEVERITY value, oldest first) is dropped and counted, and the next
//! text sent is preceded by one that says how many were dropped. A forged MISSION_CURRENT made the
//! preview say ~378 texts a second (issue 25 §10); a person reads a few.
//!
//! Only STATUSTEXT passes through here; nothing the vehicle acts on (lockstep stays bit for bit).

use std::collections::VecDeque;
use std::time::Instant;

use mavlink::dialects::common::*;
use mavlink::types::CharArray;

/// Texts that may go at once.
pub const BURST: f64 = 5.0;
/// Sustained texts per wall second.
pub const PER_S: f64 = 2.0;
/// Texts waiting for the bucket.
pub const QUEUE: usize = 8;

#[derive(Debug, Clone)]
pub(super) struct TextBucket {
    tokens: f64,
    last: Option<Instant>,
    queue: VecDeque<STATUSTEXT_DATA>,
    /// Dropped since the last notice.
    pending_dropped: u64,
    /// Dropped in all.
    pub(super) dropped: u64,
}

impl Default for TextBucket {
    fn default() -> Self {
        Self { tokens: BURST, last: None, queue: VecDeque::new(), pending_dropped: 0, dropped: 0 }
    }
}

impl TextBucket {
    /// The STATUSTEXTs pushed to `out` from index `start` on go through the bucket at `now`: sent
    /// if it has a token and nothing is queued before them, else queued; queued texts the bucket
    /// lets out now are appended to `out`.
    pub(super) fn limit(&mut self, now: Instant, out: &mut Vec<MavMessage>, start: usize) {
        if let Some(last) = self.last {
            self.tokens = (self.tokens + now.saturating_duration_since(last).as_secs_f64() * PER_S).min(BURST);
        }
        self.last = Some(now);
        let start = start.min(out.len());
        if out[start..].iter().any(|m| matches!(m, MavMessage::STATUSTEXT(_))) {
            let mut kept = Vec::with_capacity(out.len() - start);
            for m in out.drain(start..) {
                match m {
                    // in order: at once while the bucket has a token and nothing waits
                    MavMessage::STATUSTEXT(t) if self.queue.is_empty() && self.pending_dropped == 0 && self.tokens >= 1.0 => {
                        self.tokens -= 1.0;
                        kept.push(MavMessage::STATUSTEXT(t));
                    }
                    MavMessage::STATUSTEXT(t) => self.push(t),
                    other => kept.push(other),
                }
            }
            out.extend(kept);
        }
        while self.tokens >= 1.0 {
            let Some(t) = self.queue.pop_front() else { break };
            self.tokens -= 1.0;
            if self.pending_dropped > 0 {
                let n = std::mem::take(&mut self.pending_dropped);
                let text = format!("auvspeed: {n} texts dropped (rate limit)");
                out.push(MavMessage::STATUSTEXT(STATUSTEXT_DATA {
                    severity: MavSeverity::MAV_SEVERITY_WARNING,
                    text: CharArray::from(text.as_str()),
                    id: 0,
                    chunk_seq: 0,
                }));
            }
            out.push(MavMessage::STATUSTEXT(t));
        }
    }

    fn push(&mut self, t: STATUSTEXT_DATA) {
        if self.queue.len() < QUEUE {
            self.queue.push_back(t);
            return;
        }
        self.dropped += 1;
        self.pending_dropped += 1;
        // the least important queued text, oldest first; the new one if it is less important still
        let worst = self
            .queue
            .iter()
            .enumerate()
            .max_by_key(|(i, q)| (q.severity as u8, std::cmp::Reverse(*i)))
            .map(|(i, q)| (i, q.severity as u8));
        if let Some((i, s)) = worst
            && s >= t.severity as u8
        {
            self.queue.remove(i);
            self.queue.push_back(t);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    fn text(sev: MavSeverity, s: &str) -> MavMessage {
        MavMessage::STATUSTEXT(STATUSTEXT_DATA { severity: sev, text: CharArray::from(s), id: 0, chunk_seq: 0 })
    }

    #[test]
    fn a_flood_is_held_to_the_bucket_and_the_drops_are_told() {
        let mut b = TextBucket::default();
        let t0 = Instant::now();
        let mut sent = 0;
        let mut notices = 0;
        // 378 texts a second for 10 s (issue 25 §10), each among other messages
        for i in 0..3780u32 {
            let now = t0 + Duration::from_micros(u64::from(i) * 2645);
            let mut out = vec![MavMessage::HEARTBEAT(HEARTBEAT_DATA::default())];
            out.push(text(MavSeverity::MAV_SEVERITY_WARNING, "auvspeed: preview off: mission changed"));
            b.limit(now, &mut out, 1);
            assert!(matches!(out[0], MavMessage::HEARTBEAT(_)), "other messages untouched");
            for m in &out[1..] {
                let MavMessage::STATUSTEXT(t) = m else { panic!("{m:?}") };
                if t.text.to_str().is_ok_and(|s| s.contains("dropped")) {
                    notices += 1;
                } else {
                    sent += 1;
                }
            }
        }
        assert!((20..=27).contains(&sent), "{sent} texts in 10 s (5 at once, then 2/s)");
        assert!(notices >= 1 && notices <= sent);
        assert_eq!(b.dropped, 3780 - sent - b.queue.len() as u64);
        // a quiet companion: every text at once
        let mut b = TextBucket::default();
        let mut out = vec![text(MavSeverity::MAV_SEVERITY_INFO, "auvspeed: preview on: 4 waypoints")];
        b.limit(t0, &mut out, 0);
        assert_eq!(out.len(), 1);
    }

    #[test]
    fn a_warning_displaces_a_queued_info() {
        let mut b = TextBucket::default();
        let t0 = Instant::now();
        let mut out: Vec<MavMessage> = (0..5 + QUEUE).map(|_| text(MavSeverity::MAV_SEVERITY_INFO, "info")).collect();
        out.push(text(MavSeverity::MAV_SEVERITY_WARNING, "warn"));
        b.limit(t0, &mut out, 0);
        assert_eq!(out.len(), 5, "the burst");
        assert!(b.queue.iter().any(|t| t.severity == MavSeverity::MAV_SEVERITY_WARNING));
        assert_eq!(b.dropped, 1);
    }
}
