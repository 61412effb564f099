//! The mission download of a ground station, as the companion's client: MISSION_REQUEST_LIST →
//! MISSION_COUNT → MISSION_REQUEST_INT 0 … n−1 → MISSION_ITEM_INT → MISSION_ACK (ACCEPTED), the
//! MAVLink mission protocol (mission type 0 only).
//!
//! Timeouts run on **vehicle time** (the `time_boot_ms` of the ATTITUDE stream, passed in as
//! `now_ms`), as the control path does: in lockstep the download then completes at the same
//! simulated instant on every run, so the trajectory stays reproducible bit for bit. Each request is
//! sent again after `timeout_ms` without progress, at most [`TRIES`] times; then the download fails.
//! A MISSION_ACK other than ACCEPTED during a download (the vehicle's NAK) and a MISSION_COUNT of 0
//! fail it at once.
//!
//! **Pipelined**: up to [`WINDOW`] MISSION_REQUEST_INT are outstanding, and each item that comes in
//! is answered at once with the request [`WINDOW`] items further on. A vehicle that answers every
//! request it reads in one poll (auv-sitl does, once per tick in lockstep) then moves [`WINDOW`]
//! items per tick instead of one. An item ahead of the first missing one is kept; one not requested,
//! or already in, is ignored; on a timeout the missing items of the window are asked again.
//!
//! What is checked is what the preview reads: x, y (latitude, longitude within ±90°, ±180°) and z of
//! NAV_WAYPOINT items must be finite; an item that fails fails the download (the preview must not
//! fly on it). param1..param4 are not checked: MAVSDK sends NaN for the unused ones and the spec
//! reads NaN as "unused"; a NaN acceptance radius (param2) is the autopilot's default
//! ([`super::route`]).

use mavlink::dialects::common::*;

/// Sends of one request before the download fails.
pub const TRIES: u32 = 3;
/// MISSION_REQUEST_INT outstanding at once.
pub const WINDOW: u16 = 32;
/// MAV_CMD_NAV_WAYPOINT: the items whose position the preview reads.
const CMD_NAV_WAYPOINT: u32 = 16;

/// One downloaded item: what the preview needs of MISSION_ITEM_INT.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Item {
    pub seq: u16,
    /// MAV_FRAME as sent.
    pub frame: u8,
    /// MAV_CMD as sent.
    pub command: u16,
    /// NAV_WAYPOINT: acceptance radius, m (0 or NaN: the autopilot's default).
    pub param2: f32,
    /// Latitude ×1e7 (global frames).
    pub x: i32,
    /// Longitude ×1e7 (global frames).
    pub y: i32,
    /// Altitude, m (negative below the surface).
    pub z: f32,
}

/// A complete download.
#[derive(Debug, Clone, PartialEq)]
pub struct Mission {
    pub items: Vec<Item>,
    /// MISSION_COUNT.opaque_id (0: the vehicle sends none).
    pub opaque_id: u32,
}

/// How a download ended.
#[derive(Debug, Clone, PartialEq)]
pub enum Outcome {
    Loaded(Mission),
    Failed(String),
}

#[derive(Debug, Clone, PartialEq)]
enum State {
    Idle,
    Count {
        sent_ms: u32,
        tries: u32,
    },
    Items {
        count: u16,
        opaque_id: u32,
        /// Items 0..len, in sequence.
        items: Vec<Item>,
        /// Items received ahead of the first missing one.
        ahead: std::collections::BTreeMap<u16, Item>,
        /// Items below this one have been requested.
        next_req: u16,
        sent_ms: u32,
        tries: u32,
    },
}

/// The download state machine (no I/O: messages out through `out`).
#[derive(Debug, Clone)]
pub struct Download {
    target: (u8, u8),
    timeout_ms: u32,
    state: State,
}

impl Download {
    /// A client of the autopilot `target` (sysid, compid).
    pub fn new(target: (u8, u8), timeout_s: f64) -> Self {
        Self { target, timeout_ms: (timeout_s * 1e3).clamp(1.0, 600e3) as u32, state: State::Idle }
    }

    /// Whether a download is in progress.
    pub fn busy(&self) -> bool {
        self.state != State::Idle
    }

    /// The autopilot (sysid, compid) asked.
    pub fn target(&self) -> (u8, u8) {
        self.target
    }

    pub fn set_target(&mut self, target: (u8, u8)) {
        self.target = target;
    }

    pub fn set_timeout(&mut self, timeout_s: f64) {
        self.timeout_ms = (timeout_s * 1e3).clamp(1.0, 600e3) as u32;
    }

    /// Starts (or restarts) a download.
    pub fn start(&mut self, now_ms: u32, out: &mut Vec<MavMessage>) {
        self.state = State::Count { sent_ms: now_ms, tries: 1 };
        out.push(self.request_list());
    }

    fn request_list(&self) -> MavMessage {
        MavMessage::MISSION_REQUEST_LIST(MISSION_REQUEST_LIST_DATA {
            target_system: self.target.0,
            target_component: self.target.1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        })
    }

    fn request_item(&self, seq: u16) -> MavMessage {
        MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
            seq,
            target_system: self.target.0,
            target_component: self.target.1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        })
    }

    fn ack(&self, result: MavMissionResult) -> MavMessage {
        MavMessage::MISSION_ACK(MISSION_ACK_DATA {
            target_system: self.target.0,
            target_component: self.target.1,
            mavtype: result,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
            opaque_id: 0,
        })
    }

    fn fail(&mut self, why: String) -> Option<Outcome> {
        self.state = State::Idle;
        Some(Outcome::Failed(why))
    }

    /// Retries on timeout; the failure after the last try.
    pub fn tick(&mut self, now_ms: u32, out: &mut Vec<MavMessage>) -> Option<Outcome> {
        let timeout = self.timeout_ms;
        let (sent_ms, tries) = match &mut self.state {
            State::Idle => return None,
            State::Count { sent_ms, tries } | State::Items { sent_ms, tries, .. } => (sent_ms, tries),
        };
        if now_ms < *sent_ms {
            *sent_ms = now_ms; // vehicle time restarted: count the wait from here
        }
        if now_ms - *sent_ms < timeout {
            return None;
        }
        if *tries >= TRIES {
            let what = match &self.state {
                State::Items { items, count, .. } => format!("item {}/{count}", items.len()),
                _ => "MISSION_COUNT".to_string(),
            };
            return self.fail(format!("timeout on {what}"));
        }
        *tries += 1;
        *sent_ms = now_ms;
        match &self.state {
            State::Items { items, ahead, next_req, .. } => {
                for seq in items.len() as u16..*next_req {
                    if !ahead.contains_key(&seq) {
                        out.push(self.request_item(seq));
                    }
                }
            }
            _ => out.push(self.request_list()),
        }
        None
    }

    /// A mission-protocol message from the target autopilot.
    pub fn on_message(&mut self, msg: &MavMessage, now_ms: u32, out: &mut Vec<MavMessage>) -> Option<Outcome> {
        match (msg, &mut self.state) {
            (MavMessage::MISSION_COUNT(c), State::Count { .. }) if c.mission_type == MavMissionType::MAV_MISSION_TYPE_MISSION => {
                if c.count == 0 {
                    return self.fail("MISSION_COUNT 0".to_string());
                }
                let first = c.count.min(WINDOW);
                self.state = State::Items {
                    count: c.count,
                    opaque_id: c.opaque_id,
                    items: Vec::with_capacity(usize::from(c.count)),
                    ahead: std::collections::BTreeMap::new(),
                    next_req: first,
                    sent_ms: now_ms,
                    tries: 1,
                };
                for seq in 0..first {
                    out.push(self.request_item(seq));
                }
                None
            }
            (MavMessage::MISSION_ITEM_INT(it), State::Items { count, opaque_id, items, ahead, next_req, sent_ms, tries })
                if it.mission_type == MavMissionType::MAV_MISSION_TYPE_MISSION =>
            {
                if usize::from(it.seq) < items.len() || it.seq >= *next_req || ahead.contains_key(&it.seq) {
                    return None; // a repeat, or not asked for
                }
                if let Err(why) = check_item(it) {
                    out.push(self.ack(MavMissionResult::MAV_MISSION_ERROR));
                    return self.fail(why);
                }
                let item =
                    Item { seq: it.seq, frame: it.frame as u8, command: it.command as u16, param2: it.param2, x: it.x, y: it.y, z: it.z };
                ahead.insert(it.seq, item);
                let before = items.len();
                while let Some(next) = ahead.remove(&(items.len() as u16)) {
                    items.push(next);
                }
                if items.len() > before {
                    *sent_ms = now_ms;
                    *tries = 1;
                }
                if items.len() == usize::from(*count) {
                    let mission = Mission { items: std::mem::take(items), opaque_id: *opaque_id };
                    self.state = State::Idle;
                    out.push(self.ack(MavMissionResult::MAV_MISSION_ACCEPTED));
                    return Some(Outcome::Loaded(mission));
                }
                // keep WINDOW requests outstanding past the first missing item
                let limit = (items.len() + usize::from(WINDOW)).min(usize::from(*count)) as u16;
                let from = *next_req;
                *next_req = limit.max(from);
                for seq in from..limit {
                    out.push(self.request_item(seq));
                }
                None
            }
            (MavMessage::MISSION_ACK(a), State::Count { .. } | State::Items { .. })
                if a.mission_type == MavMissionType::MAV_MISSION_TYPE_MISSION && a.mavtype != MavMissionResult::MAV_MISSION_ACCEPTED =>
            {
                self.fail(format!("NAK {:?}", a.mavtype))
            }
            _ => None,
        }
    }
}

/// The fields of an item the preview reads: x, y and z of a NAV_WAYPOINT.
fn check_item(it: &MISSION_ITEM_INT_DATA) -> Result<(), String> {
    if it.command as u32 != CMD_NAV_WAYPOINT {
        return Ok(());
    }
    if !it.z.is_finite() {
        return Err(format!("item {} z = {}", it.seq, it.z));
    }
    if !matches!(it.frame as u8, 0 | 3 | 5 | 6) {
        return Ok(()); // not a global position: the route refuses the frame itself
    }
    if it.x.unsigned_abs() > 900_000_000 {
        return Err(format!("item {} x = {} beyond ±90° of latitude", it.seq, it.x));
    }
    if it.y.unsigned_abs() > 1_800_000_000 {
        return Err(format!("item {} y = {} beyond ±180° of longitude", it.seq, it.y));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn item(seq: u16) -> MavMessage {
        MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
            seq,
            command: MavCmd::MAV_CMD_NAV_WAYPOINT,
            frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
            x: 365_000_000 + i32::from(seq),
            y: -1_220_000_000,
            z: -10.0,
            ..Default::default()
        })
    }

    fn count(n: u16) -> MavMessage {
        MavMessage::MISSION_COUNT(MISSION_COUNT_DATA { count: n, opaque_id: 77, ..Default::default() })
    }

    fn requests(out: &mut Vec<MavMessage>) -> Vec<u16> {
        out.drain(..).filter_map(|m| if let MavMessage::MISSION_REQUEST_INT(r) = m { Some(r.seq) } else { None }).collect()
    }

    #[test]
    fn downloads_in_sequence_and_acks() {
        let mut d = Download::new((1, 1), 1.0);
        let mut out = Vec::new();
        d.start(0, &mut out);
        assert!(matches!(out.pop(), Some(MavMessage::MISSION_REQUEST_LIST(r)) if r.target_system == 1 && r.target_component == 1));
        assert_eq!(d.on_message(&count(2), 10, &mut out), None);
        assert_eq!(requests(&mut out), [0, 1], "both items asked at once");
        // ahead of the first missing one: kept
        assert_eq!(d.on_message(&item(1), 20, &mut out), None);
        assert!(out.is_empty());
        assert_eq!(d.on_message(&item(1), 20, &mut out), None, "a repeat is ignored");
        let Some(Outcome::Loaded(m)) = d.on_message(&item(0), 40, &mut out) else { panic!("not loaded") };
        assert_eq!(m.items.len(), 2);
        assert_eq!(m.opaque_id, 77);
        assert_eq!(m.items[1].x, 365_000_001);
        assert!(matches!(out.pop(), Some(MavMessage::MISSION_ACK(a)) if a.mavtype == MavMissionResult::MAV_MISSION_ACCEPTED));
        assert!(!d.busy());
    }

    /// A vehicle as auv-sitl in lockstep: the requests read at one 20 ms tick are answered at once,
    /// the companion's next requests are read at the next tick. Vehicle time to download `n` items.
    fn download_time_ms(n: u16, lose: impl Fn(u16) -> bool) -> u32 {
        let mut d = Download::new((1, 1), 1.0);
        let mut out = Vec::new();
        d.start(0, &mut out);
        let mut lost = std::collections::HashSet::new();
        for tick in 1..100_000u32 {
            let now = tick * 20;
            let inbox: Vec<MavMessage> = std::mem::take(&mut out);
            for m in inbox {
                let answer = match m {
                    MavMessage::MISSION_REQUEST_LIST(_) => count(n),
                    MavMessage::MISSION_REQUEST_INT(r) if lose(r.seq) && lost.insert(r.seq) => continue,
                    MavMessage::MISSION_REQUEST_INT(r) => item(r.seq),
                    _ => continue,
                };
                if let Some(o) = d.on_message(&answer, now, &mut out) {
                    let Outcome::Loaded(m) = o else { panic!("{o:?}") };
                    assert_eq!(m.items.len(), usize::from(n));
                    assert!(m.items.iter().enumerate().all(|(i, it)| usize::from(it.seq) == i));
                    return now;
                }
            }
            assert_eq!(d.tick(now, &mut out), None);
        }
        panic!("not loaded");
    }

    #[test]
    fn the_download_is_pipelined() {
        // one item per tick would take 400 s of vehicle time for 20 000 items
        let t = download_time_ms(20_000, |_| false);
        println!("20 000 items: {:.1} s of vehicle time, {:.0} items/s", f64::from(t) * 1e-3, 20_000.0 / (f64::from(t) * 1e-3));
        assert!(t <= 20_000 / u32::from(WINDOW) * 20 + 100, "{t} ms");
        // every 7th item lost once: asked again on the timeout, the rest kept meanwhile
        let t = download_time_ms(500, |seq| seq % 7 == 3);
        assert!(t < 30_000, "{t} ms");
    }

    #[test]
    fn nan_in_the_params_the_preview_does_not_read_is_accepted() {
        // MAVSDK's DO_CHANGE_SPEED: NaN in param3, param4 and z; a waypoint with a NaN radius
        let mut d = Download::new((1, 1), 1.0);
        let mut out = Vec::new();
        d.start(0, &mut out);
        d.on_message(&count(3), 1, &mut out);
        let MavMessage::MISSION_ITEM_INT(mut speed) = item(1) else { unreachable!() };
        speed.command = MavCmd::MAV_CMD_DO_CHANGE_SPEED;
        speed.frame = MavFrame::MAV_FRAME_MISSION;
        (speed.param1, speed.param2, speed.param3, speed.param4, speed.z) = (1.0, 2.0, f32::NAN, f32::NAN, f32::NAN);
        let MavMessage::MISSION_ITEM_INT(mut wp) = item(2) else { unreachable!() };
        (wp.param1, wp.param2, wp.param3, wp.param4) = (f32::NAN, f32::NAN, f32::NAN, f32::NAN);
        d.on_message(&item(0), 2, &mut out);
        d.on_message(&MavMessage::MISSION_ITEM_INT(speed), 3, &mut out);
        let Some(Outcome::Loaded(m)) = d.on_message(&MavMessage::MISSION_ITEM_INT(wp), 4, &mut out) else { panic!("not loaded") };
        assert_eq!(m.items.len(), 3);
        // a waypoint beyond the poles is refused, naming the field
        d.start(0, &mut out);
        d.on_message(&count(1), 1, &mut out);
        let MavMessage::MISSION_ITEM_INT(mut bad) = item(0) else { unreachable!() };
        bad.x = 910_000_000;
        let r = d.on_message(&MavMessage::MISSION_ITEM_INT(bad), 2, &mut out);
        assert!(matches!(&r, Some(Outcome::Failed(w)) if w == "item 0 x = 910000000 beyond ±90° of latitude"), "{r:?}");
    }

    #[test]
    fn retries_then_fails_on_timeout() {
        let mut d = Download::new((1, 1), 1.0);
        let mut out = Vec::new();
        d.start(0, &mut out);
        out.clear();
        assert_eq!(d.tick(999, &mut out), None);
        assert!(out.is_empty());
        assert_eq!(d.tick(1000, &mut out), None);
        assert!(matches!(out.pop(), Some(MavMessage::MISSION_REQUEST_LIST(_))));
        assert_eq!(d.tick(2000, &mut out), None);
        let Some(Outcome::Failed(why)) = d.tick(3000, &mut out) else { panic!("no failure") };
        assert!(why == "timeout on MISSION_COUNT", "{why}");
        assert!(!d.busy());
    }

    #[test]
    fn nak_count_zero_and_nan_fail() {
        let mut out = Vec::new();
        let mut d = Download::new((1, 1), 1.0);
        d.start(0, &mut out);
        assert!(matches!(d.on_message(&count(0), 1, &mut out), Some(Outcome::Failed(w)) if w == "MISSION_COUNT 0"));
        d.start(0, &mut out);
        d.on_message(&count(3), 1, &mut out);
        let nak = MavMessage::MISSION_ACK(MISSION_ACK_DATA { mavtype: MavMissionResult::MAV_MISSION_DENIED, ..Default::default() });
        assert!(matches!(d.on_message(&nak, 2, &mut out), Some(Outcome::Failed(w)) if w.contains("DENIED")));
        d.start(0, &mut out);
        d.on_message(&count(1), 1, &mut out);
        let MavMessage::MISSION_ITEM_INT(mut bad) = item(0) else { unreachable!() };
        bad.z = f32::NAN;
        out.clear();
        let r = d.on_message(&MavMessage::MISSION_ITEM_INT(bad), 2, &mut out);
        assert!(matches!(r, Some(Outcome::Failed(w)) if w == "item 0 z = NaN"));
        assert!(matches!(out.pop(), Some(MavMessage::MISSION_ACK(a)) if a.mavtype == MavMissionResult::MAV_MISSION_ERROR));
    }
}
