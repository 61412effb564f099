//! One rate limit for the log lines and reports about many events (refused peers, dropped frames,
//! refused setpoints): the first event is told at once, later ones at most once per period, with
//! how many there were since the last time.

use std::time::{Duration, Instant};

#[derive(Debug, Clone, Copy, Default)]
pub(super) struct Throttle {
    last: Option<Instant>,
    since: u64,
}

impl Throttle {
    /// Counts one event at `now`; `Some(n)`: tell it now, `n` events since the last time (this one
    /// included).
    pub(super) fn note(&mut self, now: Instant, every: Duration) -> Option<u64> {
        self.since += 1;
        if self.last.is_some_and(|last| now.duration_since(last) < every) {
            return None;
        }
        self.last = Some(now);
        Some(std::mem::take(&mut self.since))
    }

    /// Nothing held back and the last time old enough: forgetting it changes nothing (a new one
    /// tells its first event at once, as this one would).
    pub(super) fn idle(&self, now: Instant, every: Duration) -> bool {
        self.since == 0 && self.last.is_none_or(|last| now.duration_since(last) >= every)
    }

    /// Events counted and not told yet.
    #[cfg(test)]
    pub(super) fn held(&self) -> u64 {
        self.since
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_first_at_once_then_one_per_period_with_the_count() {
        let t0 = Instant::now();
        let every = Duration::from_secs(2);
        let at = |ms| t0 + Duration::from_millis(ms);
        let mut t = Throttle::default();
        assert!(t.idle(t0, every));
        assert_eq!(t.note(at(0), every), Some(1));
        assert_eq!(t.note(at(10), every), None);
        assert_eq!(t.note(at(1999), every), None);
        assert!(!t.idle(at(3000), every), "two held back");
        assert_eq!(t.held(), 2);
        assert_eq!(t.note(at(2000), every), Some(3));
        assert!(t.idle(at(4000), every));
    }
}
