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
//!
//! **Loss** (without a resend, a lost ATTITUDE or setpoint would cost the whole
//! `--lockstep-wait-ms`, 200 ms, per frame): once the companion has joined, a tick not answered
//! within the retransmission timeout is sent again (its ATTITUDE, LOCAL_POSITION_NED,
//! SERVO_OUTPUT_RAW, and the DVL's frames when it pinged at that tick; a tick's frames to a
//! companion link go out as one write, one UDP datagram: `send.rs`), up to the wait's bound. The
//! timeout adapts to the answer time as TCP's does (RFC 6298's smoothed mean and mean deviation,
//! over ticks answered without a resend: Karn's rule), but tighter ([`Lockstep::rto`]), within
//! [`RTO_MIN`] and a quarter of the bound. The first [`RESENDS_BEFORE_BACKOFF`] resends of a tick
//! keep that timeout (a lost frame is the likely cause on a lossy link), later ones double it up to
//! [`BACKOFF_MAX`] times (a slow companion, not a lossy link, should not get a copy every timeout;
//! but a lossy link must not leave a tick unsent for most of its bound). The companion answers a
//! repeated ATTITUDE (same `time_boot_ms`) with its last setpoint again, a lost ATTITUDE's copy as
//! the original, and holds its setpoint until the tick's LOCAL_POSITION_NED and SERVO_OUTPUT_RAW
//! have arrived too (`src/companion/core/control.rs` of auvspeed): whatever of a tick is lost and
//! recovered, the trajectory is the one without loss. After [`ABSENT_AFTER`] ticks in a row end by
//! the bound, the companion is declared absent: the vehicle stops waiting and runs at full speed on
//! its own speed control (its stale-setpoint fallback) until any setpoint arrives, then waits
//! again. The in-memory vehicle does not resend: nothing is lost there, and its wall-clock timers
//! must not reach the simulation.

use std::collections::BTreeSet;
use std::sync::mpsc::RecvTimeoutError;
use std::time::{Duration, Instant};

use mavlink::MessageData;
use mavlink::dialects::common::{ATTITUDE_DATA, LOCAL_POSITION_NED_DATA, SERVO_OUTPUT_RAW_DATA};

use super::core::Core;

/// While holding t = 0 for the companion, the t = 0 telemetry goes out again this often (until
/// a companion link is known: then every retransmission timeout).
const JOIN_RESEND: Duration = Duration::from_millis(100);
/// The shortest retransmission timeout of a joined tick (a few times the scheduler's wake-up
/// granularity; an answer on loopback takes ~0.1 ms).
pub(super) const RTO_MIN: Duration = Duration::from_micros(200);
/// Resends of one tick at the base retransmission timeout before it doubles per resend.
pub(super) const RESENDS_BEFORE_BACKOFF: u32 = 4;
/// The longest interval between resends of one tick, in base retransmission timeouts: a tick is
/// sent again at least every 8 RTOs until its bound (with 30 % loss each way, about half of all
/// rounds fail: unbounded doubling let a few ticks in a thousand wait out the whole bound).
pub(super) const BACKOFF_MAX: u32 = 8;
/// Ticks in a row ended by the wall-clock bound after which the companion is declared absent.
pub(super) const ABSENT_AFTER: u32 = 25;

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
    /// Whether a tick not answered within the retransmission timeout is sent again.
    pub(super) resend: bool,
    /// Smoothed time from a tick's telemetry to its setpoint (wall), and its mean deviation.
    srtt: Option<Duration>,
    rttvar: Duration,
    /// Ticks in a row that ended by the bound.
    missed_in_row: u32,
    /// No setpoint for [`ABSENT_AFTER`] ticks: not waiting until one arrives.
    pub(super) absent: bool,
    /// A setpoint of any tick arrived (it brings an absent companion back).
    heard: bool,
    /// Ticks sent again.
    pub(super) resends: u64,
    /// When the first setpoint released the held t = 0 (wall).
    pub(super) joined_at: Option<Instant>,
}

impl Lockstep {
    pub(super) fn new(wait: Option<Duration>, start: Duration) -> Self {
        Lockstep {
            wait,
            tick_ms: 0,
            released: false,
            timeouts: 0,
            start,
            joined: false,
            waiting: false,
            resend: true,
            srtt: None,
            rttvar: Duration::ZERO,
            missed_in_row: 0,
            absent: false,
            heard: false,
            resends: 0,
            joined_at: None,
        }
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
        self.heard = true;
    }

    /// A SET_ATTITUDE_TARGET: it answers this tick if it is not older.
    pub(super) fn release_at(&mut self, time_boot_ms: u32) {
        self.heard = true;
        if time_boot_ms >= self.tick_ms {
            self.released = true;
        }
    }

    /// The retransmission timeout: srtt + max(srtt, rttvar), within [`RTO_MIN`, max / 4];
    /// 4 · [`RTO_MIN`] before any answer. Not RFC 6298's srtt + 4 · rttvar: there a spurious
    /// resend costs a congested network, here three datagrams on loopback, while a late one costs
    /// the whole wait; and the answer times of a shared machine have a long tail (a descheduled
    /// companion answers in milliseconds) that kept 4 · rttvar near 2 ms when answers took 0.1 ms.
    fn rto(&self, max: Duration) -> Duration {
        let r = self.srtt.map_or(RTO_MIN * 4, |s| s + s.max(self.rttvar));
        r.clamp(RTO_MIN, (max / 4).max(RTO_MIN))
    }

    /// A tick answered after `took`: RFC 6298 §2.2–2.3 (gains 1/8 and 1/4).
    fn answered(&mut self, took: Duration) {
        match self.srtt {
            Some(s) => {
                let dev = took.abs_diff(s);
                self.rttvar = (self.rttvar * 3 + dev) / 4;
                self.srtt = Some((s * 7 + took) / 8);
            }
            None => {
                self.srtt = Some(took);
                self.rttvar = took / 2;
            }
        }
        self.missed_in_row = 0;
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
    started: Instant,
    deadline: Instant,
    resend: Instant,
    rto: Duration,
    joining: bool,
    /// The companion is absent: do not wait (only what has arrived is handled).
    absent: bool,
    /// The tick was sent again: its answer time says nothing of the link (Karn's rule).
    resent: bool,
    /// Times this tick was sent again.
    resends: u32,
    /// The retransmission timeout the tick began with.
    base_rto: Duration,
}

impl Core {
    /// Starts waiting for the setpoint that answers the current tick.
    pub(super) fn lockstep_start(&mut self, max: Duration) -> TickWait {
        let tick_ms = self.now_ms();
        self.lockstep.begin(tick_ms);
        self.lockstep.waiting = true;
        let joining = !self.lockstep.joined;
        let absent = self.lockstep.absent;
        let bound = if absent { Duration::ZERO } else { self.lockstep.bound(max) };
        let now = Instant::now();
        let rto = self.lockstep.rto(max);
        let resend = now + if joining { JOIN_RESEND } else { rto };
        TickWait { max, bound, started: now, deadline: now + bound, resend, rto, joining, absent, resent: false, resends: 0, base_rto: rto }
    }

    /// Handles one inbound message of the wait; true when it released the tick.
    pub(super) fn lockstep_feed(&mut self, m: super::link::Inbound, w: &TickWait) -> bool {
        self.handle_inbound(m);
        let ls = &mut self.lockstep;
        if ls.absent && std::mem::take(&mut ls.heard) {
            ls.absent = false;
            ls.missed_in_row = 0;
            tracing::info!("lockstep: the companion answers again at t = {} ms: waiting for its setpoints again", ls.tick_ms);
        }
        if ls.released() {
            if w.joining {
                ls.joined_at = Some(Instant::now());
            }
            if !w.joining && !w.absent && !w.resent {
                ls.answered(w.started.elapsed());
            } else {
                ls.missed_in_row = 0;
            }
            ls.joined = true;
            return true;
        }
        false
    }

    /// With nothing to read: `None` when the wait is over (its bound has passed: counted and
    /// logged), else the wall time to wait until (deadline, heartbeat, or the next t = 0 resend).
    pub(super) fn lockstep_idle(&mut self, w: &mut TickWait) -> Option<Instant> {
        let now = Instant::now();
        if w.absent {
            return None;
        }
        if now >= w.deadline {
            let ls = &mut self.lockstep;
            ls.timeouts += 1;
            ls.missed_in_row += 1;
            if !w.joining && ls.missed_in_row >= ABSENT_AFTER {
                ls.absent = true;
                ls.heard = false;
                tracing::warn!(
                    "lockstep: no setpoint for {ABSENT_AFTER} ticks in a row (t = {} ms): companion absent, running on the vehicle's own speed control until it answers",
                    ls.tick_ms
                );
            }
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
            self.resend_tick_telemetry(false);
            // a companion link known (its heartbeat came): it is starting; resend at the
            // retransmission timeout, not every 100 ms (at 30 % loss the join took ~0.4 s)
            w.resend = now + if self.router.companion_links.is_empty() { JOIN_RESEND } else { w.rto };
        } else if !w.joining && self.lockstep.resend && !self.router.companion_links.is_empty() && now >= w.resend {
            // not answered within the retransmission timeout: the frame or its answer was lost
            self.resend_tick_telemetry(true);
            // Doubling after the first resends, to 8 RTOs: a companion that is slow rather than
            // lossy (a loaded machine) gets a copy every 8 RTOs, not one every 0.2 ms (its slow
            // answers teach the smoothed answer time nothing: they come after a resend, Karn's rule).
            self.lockstep.resends += 1;
            w.resent = true;
            w.resends += 1;
            if w.resends > RESENDS_BEFORE_BACKOFF {
                w.rto = (w.rto * 2).min(w.base_rto * BACKOFF_MAX);
            }
            w.resend = now + w.rto;
        }
        let resends = w.joining || self.lockstep.resend;
        // Heartbeats go on while waiting.
        Some(w.deadline.min(self.next_heartbeat).min(if resends { w.resend } else { w.deadline }))
    }

    /// Handles inbound messages until one releases the tick or `max` of wall time has passed (before
    /// the first release of the run: the start bound, repeating the tick's telemetry meanwhile).
    pub(super) fn lockstep_wait(&mut self, max: Duration) {
        let mut w = self.lockstep_start(max);
        if w.absent {
            // no wait: what had arrived when the tick began is handled (a setpoint brings the
            // companion back); not what keeps arriving, or a flood would stall the simulation
            for _ in 0..self.rx.pending() {
                let Ok(m) = self.rx.try_recv() else { break };
                if self.lockstep_feed(m, &w) {
                    return;
                }
            }
            return;
        }
        loop {
            if self.stopped() {
                return;
            }
            let Some(until) = self.lockstep_idle(&mut w) else { return };
            let wait = until.saturating_duration_since(Instant::now());
            match self.rx.recv_timeout(wait) {
                Ok(m) => {
                    if self.lockstep_feed(m, &w) {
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

    /// ATTITUDE, LOCAL_POSITION_NED and SERVO_OUTPUT_RAW of the current tick to endpoint `ep` (a
    /// newcomer while t = 0 is held; not the DVL's t = 0 ping: [`Self::resend_tick_telemetry`]).
    pub(super) fn tick_telemetry_to(&mut self, ep: super::link::EndpointId) {
        for mid in [ATTITUDE_DATA::ID, LOCAL_POSITION_NED_DATA::ID, SERVO_OUTPUT_RAW_DATA::ID] {
            if let Some(m) = self.build(mid) {
                self.reply(ep, &m);
            }
        }
    }

    /// The tick again, to the links that get the tick streams (a companion that has just started
    /// answers the ATTITUDE): ATTITUDE, LOCAL_POSITION_NED, SERVO_OUTPUT_RAW and, once the companion
    /// has joined (`with_dvl`) and if the DVL pinged at this tick, its ODOMETRY (bottom and water
    /// track) and DISTANCE_SENSOR. Without the DVL's frames a lost tick would lose its sample for
    /// good, and with `SPD_VEL_SRC` 1 that moves the thrust; a copy the companion already has is
    /// the same sample again and changes nothing (`src/companion/core/dvl.rs`). The t = 0 hold
    /// repeats the three streams only, as it always has and as a newcomer gets them
    /// ([`Self::tick_telemetry_to`]): a companion that joins meets the vehicle after that tick's
    /// emit, so whether it has the t = 0 ping must not depend on how many join resends it took (a
    /// lossless and a lossy run differed by that one sample).
    fn resend_tick_telemetry(&mut self, with_dvl: bool) {
        let links: Vec<usize> =
            self.router.eps.values().map(|e| e.link).filter(|l| gets_tick_streams(*l, &self.router.companion_links)).collect();
        self.cork(links.clone());
        for mid in [ATTITUDE_DATA::ID, LOCAL_POSITION_NED_DATA::ID, SERVO_OUTPUT_RAW_DATA::ID] {
            if let Some(m) = self.build(mid) {
                self.send_to_links(&links, &m);
            }
        }
        if with_dvl {
            for m in self.dvl_frames_now().unwrap_or_default() {
                self.send_dvl_to_links(&links, &m);
            }
        }
        self.uncork();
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
    fn the_retransmission_timeout_follows_the_answer_time() {
        let max = Duration::from_millis(200);
        let mut ls = Lockstep::new(Some(max), Duration::ZERO);
        assert_eq!(ls.rto(max), RTO_MIN * 4, "before any answer");
        ls.answered(Duration::from_micros(400));
        assert_eq!(ls.rto(max), Duration::from_micros(800), "first answer: 2 · srtt");
        for _ in 0..80 {
            ls.answered(Duration::from_micros(400));
        }
        assert_eq!(ls.rto(max), Duration::from_micros(800), "steady answers: 2 · srtt");
        for _ in 0..80 {
            ls.answered(Duration::from_micros(100));
            ls.answered(Duration::from_micros(1300));
        }
        let r = ls.rto(max);
        // srtt ≈ 0.7 ms, mean deviation ≈ 0.6 ms
        assert!(r > Duration::from_micros(1200) && r < Duration::from_micros(1500), "jittery answers: srtt + max(srtt, rttvar) ({r:?})");
        for _ in 0..50 {
            ls.answered(Duration::from_micros(10));
        }
        assert_eq!(ls.rto(max), RTO_MIN, "at least RTO_MIN (0.2 ms)");
        for _ in 0..50 {
            ls.answered(Duration::from_millis(500));
        }
        assert_eq!(ls.rto(max), max / 4, "never more than a quarter of the bound");
    }

    #[test]
    fn a_silent_companion_is_declared_absent_and_a_setpoint_brings_it_back() {
        let mut core = Core::for_tests(0);
        let tick = Duration::from_millis(2);
        core.lockstep = Lockstep::new(Some(tick), Duration::ZERO);
        core.lockstep.joined = true;
        for _ in 0..ABSENT_AFTER {
            assert!(!core.lockstep.absent);
            core.lockstep_wait(tick);
        }
        assert!(core.lockstep.absent, "after {ABSENT_AFTER} ticks without a setpoint");
        assert_eq!(core.lockstep.timeouts, u64::from(ABSENT_AFTER));
        let t = Instant::now();
        for _ in 0..100 {
            core.lockstep_wait(tick);
        }
        assert!(t.elapsed() < Duration::from_millis(100), "absent: no waiting ({:?} for 100 ticks)", t.elapsed());
        assert_eq!(core.lockstep.timeouts, u64::from(ABSENT_AFTER), "absent ticks are not timeouts");
        core.lockstep.release_at(0); // a setpoint of any (old) tick
        let w = core.lockstep_start(tick);
        assert!(w.absent);
        core.lockstep.heard = true;
        let _ = core.lockstep_feed(super::super::link::Inbound::Down { ep: 999 }, &w); // any message
        assert!(!core.lockstep.absent, "back");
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
