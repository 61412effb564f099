//! STATUSTEXT rate limit per link, on wall time: a ground station is a person reading text, whatever
//! the simulation's speed-up. Each link has a token bucket ([`BURST`] messages, refilled at [`PER_S`]
//! per wall second) in front of a short queue ([`QUEUE`] messages), as ArduPilot queues its
//! `GCS_SEND_TEXT` messages and sends them as the link allows: a text waits at most a few seconds.
//! When the queue is full the least important text (highest MAV_SEVERITY value, oldest first) is
//! dropped and counted, and the next text sent on that link is preceded by one notice that says how
//! many were dropped. A text of several chunks is one message.
//!
//! What is announced at all is decided before this, on simulated time (state changes once, with
//! hysteresis: `autopilot::announce`); this is the last guard, e.g. for a flood of refused inputs.

use std::collections::VecDeque;
use std::sync::Arc;
use std::time::Instant;

/// Messages a link may get at once.
pub const BURST: f64 = 5.0;
/// Sustained messages per wall second and link.
pub const PER_S: f64 = 2.0;
/// Texts waiting per link for the bucket.
pub const QUEUE: usize = 8;

/// The encoded frames of one STATUSTEXT (one, or its chunks).
pub type Text = Vec<Arc<Vec<u8>>>;

/// What [`TextLimiter::pop`] lets out now.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Out {
    /// `dropped` texts were dropped on this link since the last notice: tell it before `text`.
    Send { dropped: u64, text: Text },
}

#[derive(Debug, Clone)]
pub struct TextLimiter {
    tokens: f64,
    last: Option<Instant>,
    queue: VecDeque<(u8, Text)>,
    dropped: u64,
}

impl Default for TextLimiter {
    fn default() -> Self {
        TextLimiter { tokens: BURST, last: None, queue: VecDeque::new(), dropped: 0 }
    }
}

impl TextLimiter {
    /// Queues a text of MAV_SEVERITY `severity`; returns how many texts were dropped for room (0 or 1).
    pub fn push(&mut self, severity: u8, text: Text) -> u64 {
        if self.queue.len() < QUEUE {
            self.queue.push_back((severity, text));
            return 0;
        }
        // the least important queued text, oldest first; the new one if it is less important still
        let worst = self.queue.iter().enumerate().max_by_key(|(i, (s, _))| (*s, std::cmp::Reverse(*i))).map(|(i, (s, _))| (i, *s));
        self.dropped += 1;
        match worst {
            Some((i, s)) if s >= severity => {
                self.queue.remove(i);
                self.queue.push_back((severity, text));
            }
            _ => {}
        }
        1
    }

    /// The next text the bucket lets out at `now`, if any.
    pub fn pop(&mut self, now: Instant) -> Option<Out> {
        if let Some(last) = self.last {
            self.tokens = (self.tokens + now.saturating_duration_since(last).as_secs_f64() * PER_S).min(BURST);
        }
        self.last = Some(now);
        if self.tokens < 1.0 || self.queue.is_empty() {
            return None;
        }
        self.tokens -= 1.0;
        let (_, text) = self.queue.pop_front()?;
        Some(Out::Send { dropped: std::mem::take(&mut self.dropped), text })
    }

    pub fn is_idle(&self) -> bool {
        self.queue.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    fn text(tag: u8) -> Text {
        vec![Arc::new(vec![tag])]
    }

    fn drain(l: &mut TextLimiter, at: Instant) -> Vec<(u64, u8)> {
        std::iter::from_fn(|| l.pop(at)).map(|Out::Send { dropped, text }| (dropped, text[0][0])).collect()
    }

    #[test]
    fn burst_then_sustained_rate_then_the_dropped_count() {
        let t0 = Instant::now();
        let mut l = TextLimiter::default();
        // 1000 texts within one instant: the burst passes, QUEUE wait, the rest is dropped
        let mut dropped = 0;
        let mut sent = 0;
        for k in 0..1000u32 {
            dropped += l.push(6, text((k % 251) as u8));
            sent += drain(&mut l, t0).len();
        }
        assert_eq!((sent, dropped), (BURST as usize, 1000 - BURST as u64 - QUEUE as u64));
        // half a second later one token is back; the first text out carries the count
        let out = drain(&mut l, t0 + Duration::from_millis(501));
        assert_eq!(out.len(), 1);
        assert_eq!(out[0].0, dropped);
        // the queue drains at PER_S: QUEUE - 1 more within (QUEUE - 1) / PER_S s, nothing is lost
        let mut n = 0;
        for ms in 502..10_000u64 {
            n += drain(&mut l, t0 + Duration::from_millis(ms)).len();
        }
        assert_eq!(n, QUEUE - 1);
        assert!(l.is_idle());
    }

    #[test]
    fn a_full_queue_drops_the_least_important_text_first() {
        let t0 = Instant::now();
        let mut l = TextLimiter { tokens: 0.0, last: Some(t0), ..Default::default() };
        for k in 0..QUEUE as u8 {
            l.push(if k == 3 { 6 } else { 4 }, text(k)); // one INFO among WARNINGs
        }
        assert_eq!(l.push(4, text(100)), 1, "a WARNING displaces the INFO");
        assert_eq!(l.push(7, text(101)), 1, "a DEBUG into a queue of WARNINGs is itself dropped");
        let out: Vec<_> = (1..=60).flat_map(|k| drain(&mut l, t0 + Duration::from_secs(k))).collect();
        assert_eq!(out.len(), QUEUE);
        let tags: Vec<u8> = out.iter().map(|(_, t)| *t).collect();
        assert!(!tags.contains(&3) && !tags.contains(&101) && tags.contains(&100), "{tags:?}");
        assert_eq!(out[0].0, 2, "the first text out tells the two drops");
    }

    #[test]
    fn a_quiet_link_gets_its_burst_back() {
        let t0 = Instant::now();
        let mut l = TextLimiter::default();
        for k in 0..5 {
            l.push(6, text(k));
        }
        assert_eq!(drain(&mut l, t0).len(), 5);
        let later = t0 + Duration::from_secs(10);
        for k in 0..5 {
            l.push(6, text(k));
        }
        assert_eq!(drain(&mut l, later).len(), 5);
    }
}
