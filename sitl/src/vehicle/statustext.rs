//! STATUSTEXT rate limit per link, on wall time: a ground station is a person reading text, whatever
//! the simulation's speed-up. A token bucket ([`BURST`] messages, refilled at [`PER_S`] per wall
//! second) per link; what it holds back is dropped and counted (ArduPilot's `GCS_SEND_TEXT` queue
//! drops the same way), and the next text that passes on that link is preceded by one notice that
//! says how many were held back. A text of several chunks is one message.
//!
//! What is announced at all is decided before this, on simulated time (state changes once, with
//! hysteresis: `autopilot::announce`); this is the last guard, e.g. for a flood of refused inputs.

use std::time::Instant;

/// Messages a link may get at once.
pub const BURST: f64 = 5.0;
/// Sustained messages per wall second and link.
pub const PER_S: f64 = 2.0;

/// The outcome of [`TextLimiter::admit`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Admit {
    /// Send it; `held` texts were held back on this link since the last one sent.
    Send { held: u64 },
    /// Hold it back (counted).
    Hold,
}

#[derive(Debug, Clone)]
pub struct TextLimiter {
    tokens: f64,
    last: Option<Instant>,
    held: u64,
}

impl Default for TextLimiter {
    fn default() -> Self {
        TextLimiter { tokens: BURST, last: None, held: 0 }
    }
}

impl TextLimiter {
    pub fn admit(&mut self, now: Instant) -> Admit {
        if let Some(last) = self.last {
            self.tokens = (self.tokens + now.saturating_duration_since(last).as_secs_f64() * PER_S).min(BURST);
        }
        self.last = Some(now);
        if self.tokens >= 1.0 {
            self.tokens -= 1.0;
            Admit::Send { held: std::mem::take(&mut self.held) }
        } else {
            self.held += 1;
            Admit::Hold
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    #[test]
    fn burst_then_sustained_rate_then_the_held_count() {
        let t0 = Instant::now();
        let mut l = TextLimiter::default();
        // 1000 texts within one millisecond: the burst passes, the rest is held
        let sent = (0..1000).filter(|k| matches!(l.admit(t0 + Duration::from_micros(*k)), Admit::Send { .. })).count();
        assert_eq!(sent, BURST as usize);
        // half a second later one token is back, and the text that uses it carries the count
        assert_eq!(l.admit(t0 + Duration::from_millis(501)), Admit::Send { held: 1000 - BURST as u64 });
        assert_eq!(l.admit(t0 + Duration::from_millis(502)), Admit::Hold);
        // over 10 s of a steady flood (1 per ms) at most BURST + 10·PER_S get through
        let mut n = 0;
        for k in 0..10_000u64 {
            if let Admit::Send { .. } = l.admit(t0 + Duration::from_millis(1000 + k)) {
                n += 1;
            }
        }
        assert!(n as f64 <= BURST + 10.0 * PER_S + 1.0 && n >= 20, "{n} texts passed in 10 s");
    }

    #[test]
    fn a_quiet_link_gets_its_burst_back() {
        let t0 = Instant::now();
        let mut l = TextLimiter::default();
        for _ in 0..10 {
            l.admit(t0);
        }
        let later = t0 + Duration::from_secs(10);
        let sent = (0..10).filter(|_| matches!(l.admit(later), Admit::Send { .. })).count();
        assert_eq!(sent, BURST as usize);
    }
}
