//! The lockstep protocol (`--lockstep`; the contract is in [`super`], the companion's side is
//! `auvspeed run --lockstep`, `docs/mavlink.md` §11): after each control tick the vehicle sends
//! ATTITUDE, LOCAL_POSITION_NED and SERVO_OUTPUT_RAW to the companion links, then waits, at most
//! `--lockstep-wait-ms` of wall time, for a setpoint that answers that tick. Messages are handled in
//! arrival order up to and including that setpoint; later ones wait for the next tick. Until the
//! first setpoint of the run it holds t = 0 longer (`--lockstep-start-s`), repeating the t = 0
//! telemetry (and sending it at once to every endpoint that comes up meanwhile), so that when the
//! companion starts does not change the trajectory. The wait is split into start / feed / idle steps
//! so that the blocking loop of the vehicle thread and the non-blocking [`Core::poll`] of
//! [`super::memory`] share them.

use std::collections::BTreeSet;
use std::sync::mpsc::RecvTimeoutError;
use std::time::{Duration, Instant};

use mavlink::MessageData;
use mavlink::dialects::common::{ATTITUDE_DATA, LOCAL_POSITION_NED_DATA, SERVO_OUTPUT_RAW_DATA};

use super::core::Core;

/// While holding t = 0 for the companion, the t = 0 telemetry goes out again this often.
const JOIN_RESEND: Duration = Duration::from_millis(100);

/// Where the vehicle is in the protocol.
#[derive(Debug)]
pub(super) struct Lockstep {
    /// `Some(wait)`: lockstep, with that bound on the wall-time wait per control period.
    pub(super) wait: Option<Duration>,
    /// ⌊t_k / 1 ms⌋ of the tick being waited on.
    tick_ms: u32,
    /// A setpoint for this tick has arrived.
    released: bool,
    /// Ticks that ended by the wall-time bound.
    pub(super) timeouts: u64,
    /// The bound on holding t = 0 for the first setpoint of the run.
    start: Duration,
    /// A setpoint has released a tick, or the start bound has passed: per-tick bounds from now on.
    joined: bool,
    /// The first tick's wait has begun (the t = 0 streams went out before it).
    waiting: bool,
}

impl Lockstep {
    pub(super) fn new(wait: Option<Duration>, start: Duration) -> Self {
        Lockstep { wait, tick_ms: 0, released: false, timeouts: 0, start, joined: false, waiting: false }
    }

    pub(super) fn enabled(&self) -> bool {
        self.wait.is_some()
    }

    fn begin(&mut self, tick_ms: u32) {
        self.tick_ms = tick_ms;
        self.released = false;
    }

    /// A setpoint without a timestamp (MANUAL_CONTROL, a companion's DO_CHANGE_SPEED).
    pub(super) fn release(&mut self) {
        self.released = true;
    }

    /// A SET_ATTITUDE_TARGET: it answers this tick if it is not older.
    pub(super) fn release_at(&mut self, time_boot_ms: u32) {
        if time_boot_ms >= self.tick_ms {
            self.released = true;
        }
    }

    pub(super) fn released(&self) -> bool {
        self.released
    }

    /// The wall-time bound of the next wait: the start bound until the companion has joined.
    fn bound(&self, max: Duration) -> Duration {
        if self.joined { max } else { self.start.max(max) }
    }
}

/// Whether `link` gets the lockstep streams on every tick: the links a companion was seen on, or all
/// links until one is.
pub(super) fn gets_tick_streams(link: usize, companion_links: &BTreeSet<usize>) -> bool {
    companion_links.is_empty() || companion_links.contains(&link)
}

/// One tick's wait (wall-clock bounds; nothing of it reaches the simulation).
#[derive(Debug, Clone, Copy)]
pub(super) struct TickWait {
    max: Duration,
    bound: Duration,
    deadline: Instant,
    resend: Instant,
    joining: bool,
}

impl Core {
    /// Starts waiting for the setpoint that answers the current tick.
    pub(super) fn lockstep_start(&mut self, max: Duration) -> TickWait {
        let tick_ms = self.now_ms();
        self.lockstep.begin(tick_ms);
        self.lockstep.waiting = true;
        let joining = !self.lockstep.joined;
        let bound = self.lockstep.bound(max);
        let now = Instant::now();
        TickWait { max, bound, deadline: now + bound, resend: now + JOIN_RESEND, joining }
    }

    /// Handles one inbound message of the wait; true when it released the tick.
    pub(super) fn lockstep_feed(&mut self, m: super::link::Inbound) -> bool {
        self.handle_inbound(m);
        if self.lockstep.released() {
            self.lockstep.joined = true;
            return true;
        }
        false
    }

    /// With nothing to read: `None` when the wait is over (its bound has passed: counted and
    /// logged), else the wall time to wait until (deadline, heartbeat, or the next t = 0 resend).
    pub(super) fn lockstep_idle(&mut self, w: &mut TickWait) -> Option<Instant> {
        let now = Instant::now();
        if now >= w.deadline {
            let ls = &mut self.lockstep;
            ls.timeouts += 1;
            if w.joining {
                ls.joined = true;
                tracing::info!("lockstep: no companion setpoint within {:?} of the start; advancing without one", w.bound);
            } else if ls.timeouts == 1 || ls.timeouts.is_power_of_two() {
                tracing::info!(
                    "lockstep: no setpoint for t = {} ms within {:?}; advancing ({} such ticks so far)",
                    ls.tick_ms,
                    w.max,
                    ls.timeouts
                );
            }
            return None;
        }
        if w.joining && now >= w.resend {
            self.resend_tick_telemetry();
            w.resend = now + JOIN_RESEND;
        }
        // Heartbeats go on while waiting.
        Some(w.deadline.min(self.next_heartbeat).min(if w.joining { w.resend } else { w.deadline }))
    }

    /// Handles inbound messages until one releases the tick or `max` of wall time has passed (before
    /// the first release of the run: the start bound, repeating the tick's telemetry meanwhile).
    pub(super) fn lockstep_wait(&mut self, max: Duration) {
        let mut w = self.lockstep_start(max);
        loop {
            if self.stopped() {
                return;
            }
            let Some(until) = self.lockstep_idle(&mut w) else { return };
            let wait = until.saturating_duration_since(Instant::now());
            match self.rx.recv_timeout(wait) {
                Ok(m) => {
                    if self.lockstep_feed(m) {
                        return;
                    }
                }
                Err(RecvTimeoutError::Timeout) => self.housekeeping(),
                Err(RecvTimeoutError::Disconnected) => std::thread::sleep(wait),
            }
        }
    }

    /// While the vehicle holds t = 0 for the companion: whether an endpoint that comes up gets the
    /// t = 0 telemetry at once (so a companion joins without waiting for the next resend). Not for
    /// endpoints up before the hold began: they got the t = 0 streams with everyone.
    pub(super) fn joining(&self) -> bool {
        self.lockstep.enabled() && self.lockstep.waiting && !self.lockstep.joined
    }

    /// ATTITUDE, LOCAL_POSITION_NED and SERVO_OUTPUT_RAW of the current tick to endpoint `ep`.
    pub(super) fn tick_telemetry_to(&mut self, ep: super::link::EndpointId) {
        for mid in [ATTITUDE_DATA::ID, LOCAL_POSITION_NED_DATA::ID, SERVO_OUTPUT_RAW_DATA::ID] {
            if let Some(m) = self.build(mid) {
                self.reply(ep, &m);
            }
        }
    }

    /// ATTITUDE, LOCAL_POSITION_NED and SERVO_OUTPUT_RAW of the current tick again, to the links that
    /// get the tick streams (a companion that has just started answers the ATTITUDE).
    fn resend_tick_telemetry(&mut self) {
        let links: Vec<usize> =
            self.router.eps.values().map(|e| e.link).filter(|l| gets_tick_streams(*l, &self.router.companion_links)).collect();
        for mid in [ATTITUDE_DATA::ID, LOCAL_POSITION_NED_DATA::ID, SERVO_OUTPUT_RAW_DATA::ID] {
            if let Some(m) = self.build(mid) {
                self.send_to_links(&links, &m);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_setpoint_releases_the_tick_it_answers() {
        let mut ls = Lockstep::new(Some(Duration::from_millis(200)), Duration::ZERO);
        assert!(ls.enabled());
        ls.begin(1_000);
        ls.release_at(980);
        assert!(!ls.released(), "an answer to an earlier tick does not count");
        ls.release_at(1_000);
        assert!(ls.released());
        ls.begin(1_020);
        assert!(!ls.released(), "every tick waits anew");
        ls.release();
        assert!(ls.released(), "untimed setpoints count at once");
        assert!(!Lockstep::new(None, Duration::ZERO).enabled());
    }

    #[test]
    fn tick_streams_go_to_companion_links_once_one_is_known() {
        let none = BTreeSet::new();
        assert!(gets_tick_streams(0, &none) && gets_tick_streams(3, &none));
        let comp: BTreeSet<usize> = [2].into();
        assert!(gets_tick_streams(2, &comp));
        assert!(!gets_tick_streams(0, &comp));
    }

    #[test]
    fn without_a_setpoint_the_wait_ends_at_its_bound() {
        let mut core = Core::for_tests(0);
        core.lockstep = Lockstep::new(Some(Duration::from_millis(30)), Duration::ZERO);
        let t = Instant::now();
        core.lockstep_wait(Duration::from_millis(30));
        assert!(t.elapsed() >= Duration::from_millis(30));
        assert_eq!(core.lockstep.timeouts, 1);
    }

    #[test]
    fn the_first_tick_waits_for_the_start_bound_then_per_tick_bounds_apply() {
        let mut core = Core::for_tests(0);
        let (tick, start) = (Duration::from_millis(10), Duration::from_millis(250));
        core.lockstep = Lockstep::new(Some(tick), start);
        assert_eq!(core.lockstep.bound(tick), start);
        let t = Instant::now();
        core.lockstep_wait(tick);
        assert!(t.elapsed() >= start, "held t = 0 for the start bound: {:?}", t.elapsed());
        assert!(core.lockstep.joined, "the start bound is spent once");
        assert_eq!(core.lockstep.bound(tick), tick);
        core.lockstep_wait(tick);
        assert_eq!(core.lockstep.timeouts, 2);
    }
}
