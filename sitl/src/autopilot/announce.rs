//! Announcing a two-state condition (the companion's setpoint stream: live or stale) once per change,
//! with hysteresis, on simulated time.
//!
//! The condition itself changes as often as the physics says (the autopilot's speed authority follows
//! it at once); only what is *told* to the operator is filtered, so a stream that comes and goes does
//! not become a wall of STATUSTEXT:
//! - **bad** (stale) is told at once: it changes what the vehicle does, and an operator wants it first;
//! - **good** (live) is told only once it has held for `confirm_us`; a shorter good spell is a blip;
//! - **flapping**: `flap_count` blips since the last report, or `flap_count` turns to bad within
//!   `flap_window_us`, are told once as flapping; then nothing until the condition has been good for
//!   `flap_window_us`, which is told as settled (with the changes seen meanwhile). A bad spell while
//!   flapping is part of the flapping (that report says the vehicle falls back whenever it is bad).
//!
//! Simulated time keeps the reports, like the trajectory, the same in lockstep, real time and
//! `--speedup N`. The wall-time limit per link ([`crate::vehicle`]'s STATUSTEXT limiter) sits after this.

use std::collections::VecDeque;

/// What to tell, if anything, after an update.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Report {
    /// The condition turned good and held for the confirmation time.
    Good,
    /// The condition turned bad.
    Bad,
    /// The condition is flapping: `changes` changes since the last report (at least the turns to bad
    /// within the window).
    Flapping { changes: u32 },
    /// After flapping, the condition held good for the flap window (`changes` while flapping).
    Settled { changes: u32 },
}

#[derive(Debug, Clone)]
pub struct Announcer {
    confirm_us: u64,
    flap_window_us: u64,
    flap_count: u32,
    /// The raw condition and since when it holds.
    state: bool,
    since_us: u64,
    /// The state last told (the initial state counts as told: nothing to announce at start-up).
    told: bool,
    flapping: bool,
    /// Raw changes since the last report, good spells shorter than `confirm_us` since the last
    /// report, and the times of the recent turns to bad (within the flap window).
    changes: u32,
    blips: u32,
    recent: VecDeque<u64>,
}

impl Announcer {
    pub fn new(initial: bool, confirm_us: u64, flap_window_us: u64, flap_count: u32) -> Self {
        Announcer {
            confirm_us,
            flap_window_us,
            flap_count: flap_count.max(2),
            state: initial,
            since_us: 0,
            told: initial,
            flapping: false,
            changes: 0,
            blips: 0,
            recent: VecDeque::new(),
        }
    }

    /// The condition at `now_us` (simulated); call it on every control tick.
    pub fn update(&mut self, now_us: u64, state: bool) -> Option<Report> {
        if state != self.state {
            if !state && now_us.saturating_sub(self.since_us) < self.confirm_us {
                self.blips += 1;
            }
            self.state = state;
            self.since_us = now_us;
            self.changes += 1;
            if !state {
                self.recent.push_back(now_us);
            }
        }
        while self.recent.front().is_some_and(|&t| now_us.saturating_sub(t) > self.flap_window_us) {
            self.recent.pop_front();
        }
        let held_us = now_us.saturating_sub(self.since_us);
        if self.flapping {
            if !self.state || held_us < self.flap_window_us {
                return None;
            }
            self.flapping = false;
            self.told = true;
            return Some(Report::Settled { changes: self.take() });
        }
        if self.blips >= self.flap_count || self.recent.len() as u32 >= self.flap_count {
            self.flapping = true;
            let changes = self.take().max(2 * self.recent.len() as u32 - 1);
            return Some(Report::Flapping { changes });
        }
        if self.state == self.told {
            return None;
        }
        if !self.state {
            self.told = false;
            self.take();
            return Some(Report::Bad);
        }
        if held_us >= self.confirm_us {
            self.told = true;
            self.take();
            return Some(Report::Good);
        }
        None
    }

    /// Starts the counts of the next report (the window of recent changes runs on regardless).
    fn take(&mut self) -> u32 {
        self.blips = 0;
        std::mem::take(&mut self.changes)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const S: u64 = 1_000_000;

    /// Feeds a condition as a function of time at 50 Hz and collects the reports with their times.
    fn run(a: &mut Announcer, until_s: u64, f: impl Fn(u64) -> bool) -> Vec<(u64, Report)> {
        (0..until_s * 50)
            .filter_map(|k| {
                let t = k * 20_000;
                a.update(t, f(t)).map(|r| (t, r))
            })
            .collect()
    }

    #[test]
    fn one_report_per_change_and_good_only_after_confirmation() {
        let mut a = Announcer::new(false, 3 * S, 60 * S, 3);
        // good from 10 s, bad from 40 s, good again from 100 s
        let r = run(&mut a, 200, |t| (10 * S..40 * S).contains(&t) || t >= 100 * S);
        assert_eq!(r, vec![(13 * S, Report::Good), (40 * S, Report::Bad), (103 * S, Report::Good)]);
    }

    #[test]
    fn brief_good_spells_are_blips_and_end_in_one_flapping_report() {
        // what --speedup max without lockstep did: a setpoint every ~380 s, live for 1 s after each
        let mut a = Announcer::new(false, 3 * S, 60 * S, 3);
        let r = run(&mut a, 4000, |t| t >= 10 * S && (t - 10 * S) % (380 * S) < S);
        // the third 1 s spell ends at 10 + 2·380 + 1 s
        assert_eq!(r, vec![(771 * S, Report::Flapping { changes: 6 })]);
    }

    #[test]
    fn fast_flapping_is_told_once_then_settled_once() {
        let mut a = Announcer::new(true, 2 * S, 30 * S, 3);
        // 5 s on / 5 s off from 0 to 100 s, then steady good
        let r = run(&mut a, 200, |t| t >= 100 * S || (t / (5 * S)).is_multiple_of(2));
        // the third dropout within 30 s (at 25 s) is flapping; nothing more until good held 30 s
        let want = vec![
            (5 * S, Report::Bad),
            (12 * S, Report::Good),
            (15 * S, Report::Bad),
            (22 * S, Report::Good),
            (25 * S, Report::Flapping { changes: 5 }),
            (130 * S, Report::Settled { changes: 15 }),
        ];
        assert_eq!(r, want);
    }

    #[test]
    fn one_dropout_and_recovery_is_not_flapping() {
        let mut a = Announcer::new(false, 2 * S, 30 * S, 3);
        let r = run(&mut a, 20, |t| !(4 * S..4 * S + 40_000).contains(&t));
        assert_eq!(r, vec![(2 * S, Report::Good), (4 * S, Report::Bad), (6 * S + 40_000, Report::Good)]);
    }

    #[test]
    fn steady_condition_is_never_told() {
        let mut a = Announcer::new(false, S, 10 * S, 3);
        assert!(run(&mut a, 100, |_| false).is_empty());
    }
}
