//! Telemetry streams (`docs/mavlink.md` §10): PX4's way, a default set sent to every link without
//! being asked (MAVSDK never asks), on the **simulated** clock. Intervals are per link, as ArduPilot
//! keeps them per channel: SET_MESSAGE_INTERVAL and GET_MESSAGE_INTERVAL (`commands.rs`) act on the
//! link the command came on, so a companion's 50 Hz requests do not flood the ground-station links.
//! Under `--speedup max` each stream is also capped per wall second; in lockstep the companion links
//! get ATTITUDE, LOCAL_POSITION_NED and SERVO_OUTPUT_RAW on every control tick (`lockstep.rs`).
//!
//! **In lockstep, ground links** (every link but a learned companion's) also get each stream at most
//! at its rate in **wall** time: a token bucket per stream and link ([`GROUND_BURST`] sends, refilled
//! at the stream's rate per wall second; an interval the ground station set with
//! SET_MESSAGE_INTERVAL is that rate). In lockstep the companion, not the user, sets the pace: the
//! vehicle runs as fast as its companion answers (ATTITUDE went to a ground link ~1 400 times a
//! second, issue 25 §10), and a slow reader's socket buffer overflowed and lost the one-shot messages
//! (MISSION_ITEM_REACHED, COMMAND_ACK, …) among the streams. When lockstep runs at or below real time
//! the bucket never binds. Outside lockstep the user chose the pace, and the streams stay on
//! simulated time as ArduPilot's and PX4's schedulers run on the SITL clock: `--speedup N` gives N
//! times the rates, `--speedup max` caps each stream at
//! [`super::VehicleConfig::max_stream_wall_hz`] (50 Hz) of wall time, so a station sees the mission
//! go by (NAV_CONTROLLER_OUTPUT at up to 50 Hz, `sitl/tests/mavlink_table1.rs`). Companion links,
//! the in-process vehicle (`memory.rs`) and a vehicle with `ground_wall_caps` off (the campaign
//! runner's over UDP) are never capped: what the companion hears stays on
//! simulated time (lockstep stays bit for bit).

use std::time::{Duration, Instant};

use mavlink::MessageData;
use mavlink::dialects::common::*;

use super::core::Core;
use super::lockstep::gets_tick_streams;

/// Default streams: (message id, rate [Hz] of simulated time), in the order they go out in a tick.
const DEFAULT_STREAMS: [(u32, f64); 13] = [
    (ATTITUDE_DATA::ID, 10.0),
    (LOCAL_POSITION_NED_DATA::ID, 10.0),
    (GLOBAL_POSITION_INT_DATA::ID, 5.0),
    (SERVO_OUTPUT_RAW_DATA::ID, 10.0),
    (VFR_HUD_DATA::ID, 4.0),
    (GPS_RAW_INT_DATA::ID, 2.0),
    (SCALED_PRESSURE_DATA::ID, 2.0),
    (SYS_STATUS_DATA::ID, 1.0),
    (EXTENDED_SYS_STATE_DATA::ID, 1.0),
    (SYSTEM_TIME_DATA::ID, 1.0),
    (MISSION_CURRENT_DATA::ID, 1.0),
    (HOME_POSITION_DATA::ID, 0.2),
    // what a GCS shows as the navigation target (QGC's "Distance to WP"), and what a companion
    // can preview the next turn from
    (NAV_CONTROLLER_OUTPUT_DATA::ID, 2.0),
];

/// Sent on every control tick in lockstep (the companion's clock).
const LOCKSTEP_STREAMS: [u32; 3] = [ATTITUDE_DATA::ID, LOCAL_POSITION_NED_DATA::ID, SERVO_OUTPUT_RAW_DATA::ID];

/// SET_MESSAGE_INTERVAL's shortest interval [µs] (1 kHz).
const MIN_INTERVAL_US: f32 = 1000.0;

/// Sends of one stream a ground link may get at once (the bucket's depth): jitter of the 1× pacing
/// never skips a send.
pub(super) const GROUND_BURST: f64 = 2.0;

/// The wall-time bucket of one stream on a ground link.
#[derive(Debug, Clone, Copy)]
pub(super) struct WallBucket {
    tokens: f64,
    last: Option<Instant>,
}

impl WallBucket {
    pub(super) const FULL: WallBucket = WallBucket { tokens: GROUND_BURST, last: None };

    /// Whether a send at `now` fits a rate of one per `interval_us` of wall time; takes its token.
    pub(super) fn take(&mut self, now: Instant, interval_us: u64) -> bool {
        if let Some(last) = self.last {
            let refill = now.saturating_duration_since(last).as_secs_f64() * 1e6 / interval_us.max(1) as f64;
            self.tokens = (self.tokens + refill).min(GROUND_BURST);
        }
        self.last = Some(now);
        if self.tokens < 1.0 {
            return false;
        }
        self.tokens -= 1.0;
        true
    }
}

struct Stream {
    msgid: u32,
    default_us: u64,
    /// `None`: disabled.
    interval_us: Option<u64>,
    /// Simulated time it is due next [µs].
    next_us: u64,
    last_wall: Option<Instant>,
    /// The interval a companion of this vehicle asked for on this link: nobody else may make the
    /// stream slower (or turn it off) while it stands.
    companion_us: Option<u64>,
    /// The wall-time cap on a ground link.
    wall: WallBucket,
}

pub(super) struct Streams {
    /// Per link (index of `VehicleConfig::links`); each in [`DEFAULT_STREAMS`] order.
    links: Vec<Vec<Stream>>,
    /// What [`Streams::due`] found, per [`DEFAULT_STREAMS`] entry: the links it is due on (kept
    /// between ticks so that a tick allocates nothing).
    due: Vec<(u32, Vec<usize>)>,
    /// Least wall time between two sends of one stream (`--speedup max`).
    wall_cap: Option<Duration>,
}

/// Why SET_MESSAGE_INTERVAL was refused.
#[derive(Debug, PartialEq, Eq)]
pub(super) enum IntervalError {
    /// UNSUPPORTED: not a stream of this vehicle (or no link to set it on).
    NotAStream,
    /// DENIED: param2 is not −1, 0 or a positive interval.
    BadInterval,
}

impl Streams {
    pub(super) fn new(links: usize, wall_cap: Option<Duration>) -> Self {
        let defaults = || -> Vec<Stream> {
            DEFAULT_STREAMS
                .iter()
                .map(|&(msgid, hz)| {
                    let us = (1e6 / hz) as u64;
                    Stream {
                        msgid,
                        default_us: us,
                        interval_us: Some(us),
                        next_us: 0,
                        last_wall: None,
                        companion_us: None,
                        wall: WallBucket::FULL,
                    }
                })
                .collect()
        };
        let due = DEFAULT_STREAMS.iter().map(|&(m, _)| (m, Vec::with_capacity(links))).collect();
        Streams { links: (0..links).map(|_| defaults()).collect(), due, wall_cap }
    }

    fn find(&self, link: Option<usize>, msgid: i64) -> Option<&Stream> {
        self.links.get(link?)?.iter().find(|s| i64::from(s.msgid) == msgid)
    }

    /// The streams due at simulated `now_us` (and `wall`), each with the links it is due on (in link
    /// order), in [`DEFAULT_STREAMS`] order, as (message id, links) with the links empty when it is
    /// not due; advances their due times. `forced(link)`: that link gets the lockstep streams on this
    /// tick whatever their interval (a forced send restarts the interval). The answer lives in
    /// `self` (no allocation per tick): [`Core::emit_streams`] takes it and puts it back.
    /// `ground(link)`: that link is capped in wall time at each stream's rate (a ground link).
    fn due(
        &mut self,
        now_us: u64,
        wall: Instant,
        forced: impl Fn(usize) -> bool,
        ground: impl Fn(usize) -> bool,
    ) -> &mut Vec<(u32, Vec<usize>)> {
        for (_, l) in self.due.iter_mut() {
            l.clear();
        }
        for (link, streams) in self.links.iter_mut().enumerate() {
            let forced_here = forced(link);
            let ground_here = !forced_here && ground(link);
            for (i, s) in streams.iter_mut().enumerate() {
                if forced_here && LOCKSTEP_STREAMS.contains(&s.msgid) {
                    self.due[i].1.push(link);
                    s.next_us = now_us + s.interval_us.unwrap_or(s.default_us);
                    continue;
                }
                let Some(iv) = s.interval_us else { continue };
                if now_us < s.next_us {
                    continue;
                }
                // Late by more than an interval (after a pause): no burst to catch up.
                s.next_us = if s.next_us + iv <= now_us { now_us + iv } else { s.next_us + iv };
                // The wall-clock cap spares ground stations at high speed-ups; a link in the
                // lockstep loop (`forced`) gets every stream on simulated time, or what the
                // companion hears (NAV_CONTROLLER_OUTPUT, MISSION_CURRENT) would depend on the
                // machine's speed and the same seed would not give the same trajectory.
                if !forced_here
                    && let (Some(cap), Some(last)) = (self.wall_cap, s.last_wall)
                    && wall.duration_since(last) < cap
                {
                    continue;
                }
                if ground_here && !s.wall.take(wall, iv) {
                    continue;
                }
                s.last_wall = Some(wall);
                self.due[i].1.push(link);
            }
        }
        &mut self.due
    }

    /// SET_MESSAGE_INTERVAL param2 on `link`: −1 off, 0 the default, otherwise µs (at least 1 ms).
    /// The stream is due at once. A request `from_companion` (a companion component of this
    /// vehicle) sets the floor of the stream on that link; anyone else's request is held at that
    /// rate or faster (a rogue SET_MESSAGE_INTERVAL(−1) on the companion's link used to starve it of
    /// ATTITUDE). Returns the interval now in force (`None`: off) and whether the companion's floor
    /// held it faster than asked.
    pub(super) fn set_interval(
        &mut self,
        link: Option<usize>,
        msgid: i64,
        param2: f32,
        now_us: u64,
        from_companion: bool,
    ) -> Result<(Option<u64>, bool), IntervalError> {
        let s = link
            .and_then(|l| self.links.get_mut(l))
            .and_then(|ss| ss.iter_mut().find(|s| i64::from(s.msgid) == msgid))
            .ok_or(IntervalError::NotAStream)?;
        let asked = if param2 == -1.0 {
            None
        } else if param2 == 0.0 {
            Some(s.default_us)
        } else if param2 > 0.0 && param2 < 1e10 {
            Some(param2.max(MIN_INTERVAL_US) as u64)
        } else {
            return Err(IntervalError::BadInterval);
        };
        if from_companion {
            s.companion_us = asked;
            s.interval_us = asked;
        } else {
            s.interval_us = match (asked, s.companion_us) {
                (_, None) => asked,
                (None, Some(c)) => Some(c),
                (Some(a), Some(c)) => Some(a.min(c)),
            };
        }
        s.next_us = now_us;
        Ok((s.interval_us, s.interval_us != asked))
    }

    /// MESSAGE_INTERVAL.interval_us of `msgid` on `link`: −1 disabled, 0 not a stream of this vehicle.
    pub(super) fn interval(&self, link: Option<usize>, msgid: i64) -> i32 {
        match self.find(link, msgid) {
            Some(s) => s.interval_us.map(|u| u.min(i32::MAX as u64) as i32).unwrap_or(-1),
            None => 0,
        }
    }
}

impl Core {
    /// After each control period: MISSION_CURRENT if it changed, then every stream that is due.
    pub(super) fn emit_streams(&mut self) {
        let lockstep = self.lockstep.enabled();
        if lockstep {
            // the tick as one datagram per companion endpoint (`send.rs`)
            let links = self.router.eps.values().map(|e| e.link).filter(|l| gets_tick_streams(*l, &self.router.companion_links)).collect();
            self.cork(links);
        }
        self.mission_current_on_change();
        let companion_links = &self.router.companion_links;
        let capped = self.router.ground_capped;
        let due = self.streams.due(
            self.sim.time_us(),
            Instant::now(),
            |link| lockstep && gets_tick_streams(link, companion_links),
            |link| capped && !companion_links.contains(&link),
        );
        let due = std::mem::take(due);
        for (mid, links) in &due {
            if links.is_empty() {
                continue;
            }
            if let Some(m) = self.build(*mid) {
                self.send_to_links(links, &m);
            }
        }
        self.streams.due = due;
        self.emit_dvl(lockstep);
        self.uncork();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const ATT: u32 = ATTITUDE_DATA::ID;
    const HOME: u32 = HOME_POSITION_DATA::ID;

    /// What is due, without the streams that are not.
    type Due = Vec<(u32, Vec<usize>)>;

    impl Streams {
        fn due_now(&mut self, now_us: u64, wall: Instant, forced: impl Fn(usize) -> bool) -> Due {
            self.due(now_us, wall, forced, |_| false).iter().filter(|(_, l)| !l.is_empty()).cloned().collect()
        }
    }

    fn ids(due: &[(u32, Vec<usize>)]) -> Vec<u32> {
        due.iter().map(|(m, _)| *m).collect()
    }

    fn links_of(due: &[(u32, Vec<usize>)], mid: u32) -> Vec<usize> {
        due.iter().find(|(m, _)| *m == mid).map(|(_, l)| l.clone()).unwrap_or_default()
    }

    #[test]
    fn everything_at_start_then_each_at_its_rate() {
        let mut s = Streams::new(2, None);
        let w = Instant::now();
        let all = s.due_now(0, w, |_| false);
        assert_eq!(ids(&all), DEFAULT_STREAMS.map(|(m, _)| m).to_vec(), "all of them, in the documented order");
        assert_eq!(links_of(&all, HOME), vec![0, 1]);
        assert!(s.due_now(0, w, |_| false).is_empty());
        assert!(links_of(&s.due_now(99_999, w, |_| false), ATT).is_empty());
        let at_100ms = s.due_now(100_000, w, |_| false);
        assert_eq!(ids(&at_100ms), vec![ATT, LOCAL_POSITION_NED_DATA::ID, SERVO_OUTPUT_RAW_DATA::ID]);
        // 10 s late (the Sim stood still): sent once, then on the new phase, no catch-up burst
        assert_eq!(links_of(&s.due_now(10_000_000, w, |_| false), ATT), vec![0, 1]);
        assert!(links_of(&s.due_now(10_050_000, w, |_| false), ATT).is_empty());
        assert_eq!(links_of(&s.due_now(10_100_000, w, |_| false), ATT), vec![0, 1]);
    }

    #[test]
    fn nobody_but_the_companion_slows_what_the_companion_asked_for() {
        let mut s = Streams::new(1, None);
        // the companion asks ATTITUDE at 50 Hz
        assert_eq!(s.set_interval(Some(0), i64::from(ATT), 20_000.0, 0, true), Ok((Some(20_000), false)));
        // a rogue on the same link turns it off, slows it, resets it: held at 50 Hz
        assert_eq!(s.set_interval(Some(0), i64::from(ATT), -1.0, 0, false), Ok((Some(20_000), true)));
        assert_eq!(s.set_interval(Some(0), i64::from(ATT), 1e6, 0, false), Ok((Some(20_000), true)));
        assert_eq!(s.set_interval(Some(0), i64::from(ATT), 0.0, 0, false), Ok((Some(20_000), true)));
        // faster is granted
        assert_eq!(s.set_interval(Some(0), i64::from(ATT), 10_000.0, 0, false), Ok((Some(10_000), false)));
        // the companion itself may change or stop it, and then anyone may
        assert_eq!(s.set_interval(Some(0), i64::from(ATT), -1.0, 0, true), Ok((None, false)));
        assert_eq!(s.set_interval(Some(0), i64::from(ATT), 1e6, 0, false), Ok((Some(1_000_000), false)));
    }

    #[test]
    fn intervals_are_per_link() {
        let mut s = Streams::new(2, None);
        let w = Instant::now();
        s.due_now(0, w, |_| false);
        assert_eq!(s.set_interval(Some(1), i64::from(ATT), 20_000.0, 0, false), Ok((Some(20_000), false)));
        assert_eq!(links_of(&s.due_now(0, w, |_| false), ATT), vec![1], "due at once, on that link only");
        assert_eq!(links_of(&s.due_now(20_000, w, |_| false), ATT), vec![1]);
        assert_eq!((s.interval(Some(0), i64::from(ATT)), s.interval(Some(1), i64::from(ATT))), (100_000, 20_000));
        assert_eq!(s.set_interval(Some(1), i64::from(ATT), -1.0, 20_000, false), Ok((None, false)));
        assert!(links_of(&s.due_now(1_000_000, w, |_| false), ATT) == vec![0]);
        assert_eq!(s.interval(Some(1), i64::from(ATT)), -1);
        assert_eq!(s.set_interval(Some(1), i64::from(ATT), 0.0, 0, false), Ok((Some(100_000), false)), "0: back to the default");
        assert_eq!(s.set_interval(Some(0), i64::from(ATT), 10.0, 0, false), Ok((Some(1000), false)), "at most 1 kHz");
        assert_eq!(s.set_interval(Some(0), i64::from(ATT), -3.0, 0, false), Err(IntervalError::BadInterval));
        assert_eq!(s.set_interval(Some(0), 9_999, 0.0, 0, false), Err(IntervalError::NotAStream));
        assert_eq!(s.set_interval(None, i64::from(ATT), 0.0, 0, false), Err(IntervalError::NotAStream));
        assert_eq!(s.interval(Some(0), 9_999), 0);
    }

    #[test]
    fn lockstep_forces_its_three_streams_on_the_forced_links() {
        let mut s = Streams::new(2, None);
        let w = Instant::now();
        s.due_now(0, w, |_| false);
        let tick = s.due_now(20_000, w, |link| link == 1);
        assert_eq!(ids(&tick), LOCKSTEP_STREAMS.to_vec());
        assert!(tick.iter().all(|(_, l)| l.iter().eq([1].iter())));
        // a forced send restarts the interval of that link only
        assert_eq!(links_of(&s.due_now(100_000, w, |_| false), ATT), vec![0]);
    }

    #[test]
    fn a_ground_link_gets_each_stream_at_most_at_its_rate_in_wall_time() {
        // issue 25 §10: in lockstep 1 s of simulated time can pass in 7 ms of wall time
        let mut s = Streams::new(2, None);
        let w = Instant::now();
        let mut sent = [0u32; 2];
        for tick in 0..50_000u64 {
            // 1 000 s simulated at 50 Hz within 10 s of wall time (100×)
            let wall = w + Duration::from_micros(tick * 200);
            let due = s.due(tick * 20_000, wall, |_| false, |link| link == 1).clone();
            for (i, link) in [0, 1].iter().enumerate() {
                sent[i] += u32::from(links_of(&due, ATT).contains(link));
            }
        }
        assert_eq!(sent[0], 10_000, "the companion link: 10 Hz of simulated time");
        assert!((100..=103).contains(&sent[1]), "the ground link: 10 Hz of wall time: {}", sent[1]);
        // at 1×, with the pacing's jitter, nothing is skipped
        let mut s = Streams::new(1, None);
        let mut n = 0;
        for tick in 0..5_000u64 {
            let jitter = if tick % 3 == 0 { 7_000 } else { 0 };
            let due = s.due(tick * 20_000, w + Duration::from_micros(tick * 20_000 + jitter), |_| false, |_| true).clone();
            n += u32::from(!links_of(&due, ATT).is_empty());
        }
        assert_eq!(n, 1_000);
    }

    #[test]
    fn a_rate_a_ground_station_asked_for_is_its_rate_in_wall_time() {
        // lockstep at 100×: the ground station asked ATTITUDE at 50 Hz on its link (1)
        let mut s = Streams::new(2, None);
        assert_eq!(s.set_interval(Some(1), i64::from(ATT), 20_000.0, 0, false), Ok((Some(20_000), false)));
        let w = Instant::now();
        let mut sent = 0u32;
        for tick in 0..50_000u64 {
            let due = s.due(tick * 20_000, w + Duration::from_micros(tick * 200), |_| false, |link| link == 1).clone();
            sent += u32::from(links_of(&due, ATT).contains(&1));
        }
        assert!((500..=503).contains(&sent), "50 Hz over 10 s of wall time: {sent}");
    }

    #[test]
    fn wall_cap_skips_sends_that_come_too_fast() {
        let mut s = Streams::new(1, Some(Duration::from_millis(20)));
        let w = Instant::now();
        assert_eq!(links_of(&s.due_now(0, w, |_| false), ATT), vec![0]);
        // 1 s of simulated time within 1 ms of wall time: skipped, and not owed later
        assert!(links_of(&s.due_now(1_000_000, w + Duration::from_millis(1), |_| false), ATT).is_empty());
        assert_eq!(links_of(&s.due_now(1_100_000, w + Duration::from_millis(25), |_| false), ATT), vec![0]);
    }
}
