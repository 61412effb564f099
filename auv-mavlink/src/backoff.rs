//! Reconnection back-off for links that end (TCP, serial): the delay before the next attempt starts at
//! a minimum, doubles after every failed attempt up to a maximum, and goes back to the minimum once a
//! link is up ([`Backoff::reset`]). The companion waits 250 ms doubling to 8 s ([`Backoff::default`]);
//! the vehicle's serial port 1 s doubling to 8 s. Never zero, so a dead port is never busy-looped.

use std::time::Duration;

/// Exponential back-off: `min`, `2·min`, `4·min` … capped at `max`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Backoff {
    next: Duration,
    min: Duration,
    max: Duration,
}

impl Default for Backoff {
    /// 250 ms doubling to 8 s.
    fn default() -> Self {
        Self::new(Duration::from_millis(250), Duration::from_secs(8))
    }
}

impl Backoff {
    pub fn new(min: Duration, max: Duration) -> Self {
        Self { next: min, min, max: max.max(min) }
    }

    /// The delay to wait now; the following one doubles (up to the maximum).
    pub fn next_delay(&mut self) -> Duration {
        let d = self.next;
        self.next = (self.next * 2).min(self.max);
        d
    }

    /// The delay [`Backoff::next_delay`] will return, without advancing.
    pub fn peek(&self) -> Duration {
        self.next
    }

    /// Back to the minimum (a link came up).
    pub fn reset(&mut self) {
        self.next = self.min;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn doubles_caps_and_resets() {
        let mut b = Backoff::new(Duration::from_millis(250), Duration::from_secs(1));
        let d: Vec<_> = (0..4).map(|_| b.next_delay().as_millis()).collect();
        assert_eq!(d, vec![250, 500, 1000, 1000]);
        b.reset();
        assert_eq!(b.peek(), Duration::from_millis(250));
        assert_eq!(b.next_delay().as_millis(), 250);
    }

    #[test]
    fn the_two_programs_schedules() {
        let mut companion = Backoff::default();
        let d: Vec<_> = (0..7).map(|_| companion.next_delay().as_millis()).collect();
        assert_eq!(d, vec![250, 500, 1000, 2000, 4000, 8000, 8000]);
        let mut serial = Backoff::new(Duration::from_secs(1), Duration::from_secs(8));
        let d: Vec<_> = (0..5).map(|_| serial.next_delay().as_secs()).collect();
        assert_eq!(d, vec![1, 2, 4, 8, 8]);
        assert_eq!(Backoff::new(Duration::from_secs(2), Duration::from_secs(1)).next_delay(), Duration::from_secs(2), "max below min");
    }
}
