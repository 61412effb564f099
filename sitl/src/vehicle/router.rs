#![allow(deprecated)] // PING, SET_MODE, MISSION_ITEM/REQUEST: legacy messages clients still send
//! The inbound path, as in ArduPilot's MAVLink routing (`docs/mavlink.md` §13): every frame is
//! logged, checked against the signing key before anything else (§12), its source (sysid, compid) is
//! remembered with the endpoint it came from, and it is forwarded unchanged: broadcasts (no target, or
//! target_system 0) to every other endpoint, addressed frames to the endpoints where the target was
//! seen (target_component 0: any component of that system), never back to the source. What is for
//! this vehicle goes on to the protocol handlers.
//!
//! Two bounds (issue 10, defect 2):
//! - Only CRC-checked frames (ids the dialect knows) teach a route, and the table of learned
//!   (sysid, compid) is capped at [`MAX_ROUTES`] (ArduPilot's is 20): a new source beyond it is not
//!   remembered (`routes_refused`). Before, random bytes framing as unknown ids from 64 000 random
//!   sources grew the table by 7.3 MB, never freed.
//! - A frame of an id the dialect does not know has no CRC we can check and no target we can read.
//!   mavlink-router forwards such frames unchecked to every endpoint (its `read_msg`: "better forward
//!   than silent drop it"; target −1 = broadcast), which amplifies random bytes to every peer. Here
//!   it is forwarded, as that broadcast, only when its source (sysid, compid) is a known peer on
//!   the endpoint it came from, i.e. was seen there in a CRC-valid frame; otherwise it is dropped
//!   and counted (`unknown_dropped`). A ground station or companion speaking a dialect extension
//!   sends HEARTBEAT first, so its custom messages still pass.

use std::collections::{BTreeMap, BTreeSet};
use std::time::{Duration, Instant};

use mavlink::MessageData;
use mavlink::dialects::common::*;

use super::commands::Cmd;
use super::core::{COMPID, Core, is_companion};
use super::link::{EndpointId, EpTx, Inbound};
use super::stats::bump;
use super::throttle::Throttle;
use auv_mavlink::frame::Frame;

/// One peer: a serial port, a TCP client, a UDP address.
pub(super) struct Ep {
    pub(super) link: usize,
    pub(super) tx: EpTx,
    pub(super) desc: String,
}

/// Most forwards per wall second of one (source, message id) to one ground link (every link but a
/// learned companion's). A companion's NAMED_VALUE_FLOAT went out ~6 000 times a second in lockstep
/// and a ground station's socket buffer overflowed, losing the one-shot messages among them.
pub const FORWARD_HZ: f64 = 50.0;
/// (destination, source, message id) whose last forward is remembered; past this the memory is
/// cleared (a flood of made-up ids cannot grow it).
const FORWARD_KEYS: usize = 4096;

/// Never held back on a ground link: the messages a station acts on once (HEARTBEAT, the parameter
/// and mission protocols, commands and their ACKs, FTP) and STATUSTEXT up to WARNING.
pub(super) fn one_shot(frame: &Frame) -> bool {
    match frame.msgid {
        0 | 20..=23 | 37..=51 | 73 | 75..=77 | 110 => true,
        // STATUSTEXT: severity is its first byte (0 emergency … 4 warning … 7 debug)
        253 => frame.payload_padded(1)[0] <= 4,
        _ => false,
    }
}

/// Most (sysid, compid) the router remembers. ArduPilot keeps 20 routes; a SITL session has a few
/// ground stations, a companion's components and tools, on up to 32 peers per `udpin` link: 64.
pub(super) const MAX_ROUTES: usize = 64;

/// Shortest wall time between two log lines of one kind of router refusal.
const LOG_EVERY: Duration = Duration::from_secs(2);

#[derive(Default)]
pub(super) struct Router {
    pub(super) eps: BTreeMap<EndpointId, Ep>,
    /// (sysid, compid) → the endpoints it was seen on; at most [`MAX_ROUTES`] keys.
    routes: BTreeMap<(u8, u8), BTreeSet<EndpointId>>,
    /// Links on which this vehicle's companion ([`is_companion`]) has been seen: they get the
    /// lockstep streams.
    pub(super) companion_links: BTreeSet<usize>,
    full_log: Throttle,
    unknown_log: Throttle,
    /// Ground links get streams and forwards capped in wall time ([`FORWARD_HZ`], the streams'
    /// buckets): in lockstep over real links only, where the companion, not the user, sets the
    /// pace, unless [`super::VehicleConfig::ground_wall_caps`] is off. Outside lockstep the user chose it (`--speedup N`: N times the rates; `--speedup max`:
    /// [`super::VehicleConfig::max_stream_wall_hz`]), and an in-process vehicle (`memory.rs`) has
    /// its ports read whole at every poll, with no socket buffer to overflow (the runner's station
    /// computes its metrics from every forwarded NAMED_VALUE_FLOAT).
    pub(super) ground_capped: bool,
    /// (destination, source, message id) → wall time of its last forward to a ground link.
    forwarded_at: std::collections::HashMap<(EndpointId, (u8, u8), u32), Instant>,
}

impl Router {
    pub(super) fn new(ground_capped: bool) -> Self {
        Router { ground_capped, ..Router::default() }
    }

    /// Whether `frame` may be forwarded to endpoint `to` at `now`: always to a companion link, for
    /// [`one_shot`] messages and when ground links are not capped ([`Router::ground_capped`]), else
    /// at most [`FORWARD_HZ`] per (source, message id).
    fn may_forward(&mut self, to: EndpointId, frame: &Frame, now: Instant) -> bool {
        let ground = self.ground_capped && self.eps.get(&to).is_some_and(|e| !self.companion_links.contains(&e.link));
        if !ground || one_shot(frame) {
            return true;
        }
        let key = (to, (frame.sysid, frame.compid), frame.msgid);
        if let Some(last) = self.forwarded_at.get(&key)
            && now.saturating_duration_since(*last).as_secs_f64() < 1.0 / FORWARD_HZ
        {
            return false;
        }
        if self.forwarded_at.len() >= FORWARD_KEYS && !self.forwarded_at.contains_key(&key) {
            self.forwarded_at.clear();
        }
        self.forwarded_at.insert(key, now);
        true
    }
}

/// What [`Router::learn`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Learned {
    /// Remembered; true if that made its link a companion link.
    Yes(bool),
    /// A new source while the table is full: not remembered.
    TableFull,
}

/// Where one frame goes.
#[derive(Debug, Default, PartialEq, Eq)]
struct Route {
    forward: BTreeSet<EndpointId>,
    /// For this vehicle (also when it is forwarded).
    local: bool,
}

impl Router {
    fn down(&mut self, ep: EndpointId) -> Option<Ep> {
        for set in self.routes.values_mut() {
            set.remove(&ep);
        }
        self.routes.retain(|_, s| !s.is_empty());
        self.forwarded_at.retain(|k, _| k.0 != ep);
        self.eps.remove(&ep)
    }

    /// Remembers that `src` speaks through `ep` (on `link`), unless it is new and the table is full;
    /// `own_sysid` is the vehicle's (whose companion makes a companion link).
    fn learn(&mut self, src: (u8, u8), ep: EndpointId, link: Option<usize>, own_sysid: u8) -> Learned {
        if self.routes.len() >= MAX_ROUTES && !self.routes.contains_key(&src) {
            return Learned::TableFull;
        }
        self.routes.entry(src).or_default().insert(ep);
        Learned::Yes(is_companion(own_sysid, src) && link.is_some_and(|l| self.companion_links.insert(l)))
    }

    /// Learned (sysid, compid) (for the fuzz targets' bound check).
    #[cfg(feature = "fuzzing")]
    pub(super) fn route_count(&self) -> usize {
        self.routes.len()
    }

    /// Whether `src` was seen on `ep` in a CRC-valid frame.
    fn knows(&self, src: (u8, u8), ep: EndpointId) -> bool {
        self.routes.get(&src).is_some_and(|eps| eps.contains(&ep))
    }

    /// The route of a frame from `from` to `target` (`None`: no target field), `own` = this vehicle.
    fn route(&self, target: Option<(u8, u8)>, own: (u8, u8), from: EndpointId) -> Route {
        let mut r = Route::default();
        match target {
            None | Some((0, _)) => {
                r.forward.extend(self.eps.keys().copied());
                r.local = true;
            }
            Some((ts, tc)) => {
                r.local = ts == own.0 && (tc == 0 || tc == own.1);
                if (ts, tc) != own {
                    for ((s, c), eps) in &self.routes {
                        if *s == ts && (tc == 0 || *c == tc) {
                            r.forward.extend(eps.iter().copied());
                        }
                    }
                }
            }
        }
        r.forward.remove(&from);
        r
    }
}

/// Target (system, component) of a frame, from its decoded message or, for the messages read raw
/// (they may not decode), from the payload. `None`: no target (broadcast).
fn frame_target(f: &Frame, msg: Option<&MavMessage>) -> Option<(u8, u8)> {
    use mavlink::Message;
    if let Some(m) = msg {
        return m.target_system_id().map(|s| (s, m.target_component_id().unwrap_or(0)));
    }
    match f.msgid {
        COMMAND_LONG_DATA::ID | COMMAND_INT_DATA::ID => {
            let p = f.payload_padded(32);
            Some((p[30], p[31]))
        }
        MISSION_ITEM_INT_DATA::ID | MISSION_ITEM_DATA::ID => {
            let p = f.payload_padded(34);
            Some((p[32], p[33]))
        }
        MISSION_COUNT_DATA::ID | MISSION_REQUEST_INT_DATA::ID | MISSION_REQUEST_DATA::ID => {
            let p = f.payload_padded(4);
            Some((p[2], p[3]))
        }
        MISSION_REQUEST_LIST_DATA::ID | MISSION_CLEAR_ALL_DATA::ID => {
            let p = f.payload_padded(2);
            Some((p[0], p[1]))
        }
        PARAM_SET_DATA::ID => {
            let p = f.payload_padded(6);
            Some((p[4], p[5]))
        }
        _ => None,
    }
}

/// Read from the raw payload: an unknown command id or item frame must not fail the whole message.
/// The mission messages with a mission_type (MISSION_COUNT, MISSION_REQUEST_LIST, MISSION_REQUEST_INT,
/// MISSION_REQUEST, MISSION_CLEAR_ALL) and PARAM_SET are read raw when they do not decode (an unknown
/// mission_type or param_type), to be refused with an answer instead of the sender waiting for one
/// that never comes.
fn read_raw(msgid: u32) -> bool {
    matches!(
        msgid,
        COMMAND_LONG_DATA::ID
            | COMMAND_INT_DATA::ID
            | MISSION_ITEM_DATA::ID
            | MISSION_ITEM_INT_DATA::ID
            | MISSION_COUNT_DATA::ID
            | MISSION_REQUEST_LIST_DATA::ID
            | MISSION_REQUEST_INT_DATA::ID
            | MISSION_REQUEST_DATA::ID
            | MISSION_CLEAR_ALL_DATA::ID
            | PARAM_SET_DATA::ID
    )
}

impl Core {
    pub(super) fn handle_inbound(&mut self, m: Inbound) {
        match m {
            Inbound::Up { ep, link, tx, desc } => {
                tracing::debug!("endpoint {ep} up on link {link}: {desc}");
                self.router.eps.insert(ep, Ep { link, tx, desc });
                // Greet it at once so udpout peers learn about us without waiting a second.
                let hb = self.heartbeat();
                self.reply(ep, &hb);
                // Holding t = 0 for a companion: a newcomer gets the t = 0 telemetry now, not at the
                // next resend (up to 100 ms of wall time later); what it is sent does not change.
                if self.joining() {
                    self.tick_telemetry_to(ep);
                }
            }
            Inbound::Down { ep } => {
                if let Some(e) = self.router.down(ep) {
                    tracing::info!("endpoint {ep} down: {}", e.desc);
                }
            }
            Inbound::Frame { ep, frame } => self.handle_frame(ep, frame),
            Inbound::Wake => {}
        }
    }

    fn handle_frame(&mut self, ep: EndpointId, frame: Frame) {
        let link = self.router.eps.get(&ep).map(|e| e.link);
        let t = self.now_us();
        if let Some(tl) = self.tlog.as_mut() {
            tl.record(t, link, &frame.raw);
        }
        let src = (frame.sysid, frame.compid);
        if let Some(v) = self.verifier.as_mut()
            && let Err(why) = v.check(src, frame.signed_part(), frame.signature())
        {
            self.signature_rejected(why, &frame, ep);
            return;
        }
        // compid 158 is the vehicle's DVL (`dvl_out.rs`): a frame claiming it is no more ours than 1
        if src.0 == self.sysid && (src.1 == COMPID || src.1 == super::dvl_out::DVL_COMPID) {
            tracing::debug!("frame claiming our own id {}/{} on endpoint {ep}: ignored", src.0, src.1);
            return;
        }
        if !frame.known {
            // no CRC to check, no target to read: forwarded (as a broadcast) from a known peer only
            if !self.router.knows(src, ep) {
                bump(&self.stats.unknown_dropped);
                if let Some(n) = self.router.unknown_log.note(Instant::now(), LOG_EVERY) {
                    tracing::info!(
                        "dropped {n} frame(s) of unknown message ids from sources not seen in a CRC-valid frame on their endpoint (latest: id {} from {}/{})",
                        frame.msgid,
                        src.0,
                        src.1
                    );
                }
                return;
            }
        } else {
            match self.router.learn(src, ep, link, self.sysid) {
                Learned::Yes(true) => tracing::info!(
                    "companion {}/{} seen on link {}: lockstep streams go to companion links only",
                    src.0,
                    src.1,
                    link.unwrap_or(0)
                ),
                Learned::Yes(false) => {}
                Learned::TableFull => {
                    bump(&self.stats.routes_refused);
                    if let Some(n) = self.router.full_log.note(Instant::now(), LOG_EVERY) {
                        tracing::warn!(
                            "route table full ({MAX_ROUTES} components): {n} frame(s) from new sources not remembered since the last report (latest {}/{})",
                            src.0,
                            src.1
                        );
                    }
                }
            }
        }

        let msg = if frame.known {
            match frame.decode() {
                Ok(m) => Some(m),
                Err(e) => {
                    if !read_raw(frame.msgid) {
                        bump(&self.stats.decode_errors);
                        tracing::info!("message id {} from {}/{}: cannot decode ({e}); routed only", frame.msgid, src.0, src.1);
                    }
                    None
                }
            }
        } else {
            None
        };
        let route = self.router.route(frame_target(&frame, msg.as_ref()), (self.sysid, COMPID), ep);
        let mut shared = None;
        let now = (!route.forward.is_empty()).then(Instant::now);
        for d in route.forward {
            if let Some(now) = now
                && !self.router.may_forward(d, &frame, now)
            {
                bump(&self.stats.forwards_capped);
                continue;
            }
            bump(&self.stats.frames_forwarded);
            if let Some(e) = self.router.eps.get_mut(&d) {
                e.tx.send(&frame.raw, &mut shared);
            }
        }
        if route.local {
            self.handle_local(ep, &frame, msg);
        }
    }

    /// A frame for this vehicle, to the protocol it belongs to.
    fn handle_local(&mut self, ep: EndpointId, frame: &Frame, msg: Option<MavMessage>) {
        let src = (frame.sysid, frame.compid);
        if let Some(cmd) = Cmd::read(frame) {
            return self.handle_command(ep, src, cmd);
        }
        if matches!(frame.msgid, MISSION_ITEM_INT_DATA::ID | MISSION_ITEM_DATA::ID) {
            return self.handle_mission_item(ep, src, frame);
        }
        let Some(msg) = msg else {
            // known ids that did not decode (`read_raw`)
            match frame.msgid {
                MISSION_COUNT_DATA::ID
                | MISSION_REQUEST_LIST_DATA::ID
                | MISSION_REQUEST_INT_DATA::ID
                | MISSION_REQUEST_DATA::ID
                | MISSION_CLEAR_ALL_DATA::ID => self.nak_mission_type(ep, src, frame),
                PARAM_SET_DATA::ID => self.handle_param_set_raw(ep, src, frame),
                _ => {}
            }
            return;
        };
        match msg {
            MavMessage::SET_MODE(d) => self.handle_set_mode(ep, src, &d),
            MavMessage::MISSION_COUNT(_)
            | MavMessage::MISSION_REQUEST_LIST(_)
            | MavMessage::MISSION_REQUEST_INT(_)
            | MavMessage::MISSION_REQUEST(_)
            | MavMessage::MISSION_ACK(_)
            | MavMessage::MISSION_CLEAR_ALL(_)
            | MavMessage::MISSION_SET_CURRENT(_) => self.handle_mission(ep, src, &msg),
            MavMessage::PARAM_REQUEST_LIST(_) | MavMessage::PARAM_REQUEST_READ(_) | MavMessage::PARAM_SET(_) => {
                self.handle_param(ep, src, &msg)
            }
            MavMessage::SET_ATTITUDE_TARGET(d) => self.handle_attitude_target(src, frame.version, &d),
            MavMessage::MANUAL_CONTROL(d) => self.handle_manual_control(src, &d),
            MavMessage::ODOMETRY(d) => self.handle_odometry(src, &d),
            MavMessage::TIMESYNC(d) if d.tc1 == 0 => {
                let m = MavMessage::TIMESYNC(TIMESYNC_DATA {
                    tc1: (self.now_us() as i64).saturating_mul(1000),
                    ts1: d.ts1,
                    target_system: src.0,
                    target_component: src.1,
                });
                self.reply(ep, &m);
            }
            MavMessage::PING(d) if d.target_system == 0 && d.target_component == 0 => {
                let m = MavMessage::PING(PING_DATA { time_usec: d.time_usec, seq: d.seq, target_system: src.0, target_component: src.1 });
                self.reply(ep, &m);
            }
            MavMessage::FILE_TRANSFER_PROTOCOL(d) => {
                // No MAVLink FTP: NAK at once so MAVProxy's `param fetch` falls back to PARAM_REQUEST_LIST.
                let m = auv_mavlink::ftp::nak(&d, src);
                self.reply(ep, &m);
            }
            _ => {}
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::peers::{QueueRx, queue};
    use super::super::stats::LinkStats;
    use super::*;
    use auv_mavlink::frame::{Encoder, FrameScanner};

    const OWN: (u8, u8) = (1, COMPID);

    fn router(eps: &[(EndpointId, usize)]) -> Router {
        let mut r = Router::default();
        for &(ep, link) in eps {
            let (tx, _rx) = queue(16, std::sync::Arc::default());
            r.eps.insert(ep, Ep { link, tx: EpTx::Task(tx), desc: format!("ep {ep}") });
        }
        r
    }

    fn set(eps: &[EndpointId]) -> BTreeSet<EndpointId> {
        eps.iter().copied().collect()
    }

    #[test]
    fn broadcasts_go_everywhere_but_back_and_to_us() {
        let r = router(&[(1, 0), (2, 1), (3, 2)]);
        assert_eq!(r.route(None, OWN, 2), Route { forward: set(&[1, 3]), local: true });
        assert_eq!(r.route(Some((0, 0)), OWN, 1), Route { forward: set(&[2, 3]), local: true });
    }

    #[test]
    fn addressed_frames_follow_the_learned_routes() {
        let mut r = router(&[(1, 0), (2, 1), (3, 2)]);
        r.learn((255, 190), 1, Some(0), OWN.0);
        r.learn((1, 191), 3, Some(2), OWN.0);
        // the GCS talks to the companion's parameters through us: only the companion's endpoint
        assert_eq!(r.route(Some((1, 191)), OWN, 1), Route { forward: set(&[3]), local: false });
        // to us alone: nothing forwarded
        assert_eq!(r.route(Some(OWN), OWN, 1), Route { forward: set(&[]), local: true });
        // component 0 of our system: us and every component of system 1 that was seen
        assert_eq!(r.route(Some((1, 0)), OWN, 1), Route { forward: set(&[3]), local: true });
        // never back to the source, and nowhere for a target never seen
        assert_eq!(r.route(Some((1, 191)), OWN, 3), Route::default());
        assert_eq!(r.route(Some((42, 1)), OWN, 1), Route::default());
    }

    #[test]
    fn a_closed_endpoint_is_forgotten_and_companion_links_are_learned_once() {
        let mut r = router(&[(1, 0), (2, 1)]);
        assert_eq!(r.learn((255, 190), 1, Some(0), OWN.0), Learned::Yes(false), "a GCS does not make a companion link");
        assert_eq!(r.learn((1, 191), 2, Some(1), OWN.0), Learned::Yes(true));
        assert_eq!(r.learn((1, 191), 2, Some(1), OWN.0), Learned::Yes(false));
        assert!(r.down(2).is_some());
        assert_eq!(r.route(Some((1, 191)), OWN, 1), Route::default());
        assert_eq!(r.route(None, OWN, 1).forward, set(&[]));
    }

    fn frames_of(bytes: &[u8]) -> Vec<Frame> {
        let mut out = Vec::new();
        FrameScanner::new().push_datagram(bytes, &LinkStats::default(), &mut out);
        out
    }

    fn connect(core: &mut Core, ep: EndpointId, link: usize) -> QueueRx {
        let (tx, mut rx) = queue(1024, core.stats.clone());
        core.handle_inbound(Inbound::Up { ep, link, tx: EpTx::Task(tx), desc: format!("ep {ep}") });
        assert!(rx.try_recv().is_some(), "greeted with a heartbeat");
        rx
    }

    #[test]
    fn frames_are_forwarded_byte_for_byte_and_our_own_id_is_ignored() {
        let mut core = Core::for_tests(2);
        let _gcs = connect(&mut core, 1, 0);
        let mut comp = connect(&mut core, 2, 1);
        let mut gcs_enc = Encoder::new(255, 190);
        // A message id the dialect does not know, from a source not seen yet: dropped, counted.
        let raw = gcs_enc.encode_payload(60_000, &[1, 2, 3]);
        let frame = frames_of(&raw).remove(0);
        assert!(!frame.known);
        core.handle_inbound(Inbound::Frame { ep: 1, frame: frame.clone() });
        assert!(comp.try_recv().is_none());
        assert_eq!(core.stats.snapshot().unknown_dropped, 1);
        assert!(!core.router.routes.contains_key(&(255, 190)), "an unchecked frame teaches no route");
        // Once the GCS is known on that endpoint (a CRC-valid HEARTBEAT): forwarded unchanged.
        let hb = gcs_enc.encode(&MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()));
        core.handle_inbound(Inbound::Frame { ep: 1, frame: frames_of(&hb).remove(0) });
        assert_eq!(comp.try_recv().as_deref(), Some(&hb));
        core.handle_inbound(Inbound::Frame { ep: 1, frame });
        assert_eq!(comp.try_recv().as_deref(), Some(&raw));
        assert_eq!(core.stats.snapshot().frames_forwarded, 2);
        // The same source on another endpoint is not vouched for there.
        let frame = frames_of(&raw).remove(0);
        core.handle_inbound(Inbound::Frame { ep: 2, frame });
        assert_eq!(core.stats.snapshot().unknown_dropped, 2);
        // A frame that claims to be us is dropped before routing.
        let spoof = Encoder::new(1, COMPID).encode(&MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()));
        core.handle_inbound(Inbound::Frame { ep: 1, frame: frames_of(&spoof).remove(0) });
        assert!(comp.try_recv().is_none());
        assert!(!core.router.routes.contains_key(&(1, COMPID)));
    }

    /// A cheap generator for the flood tests (xorshift64).
    fn xorshift(x: &mut u64) -> u64 {
        *x ^= *x << 13;
        *x ^= *x >> 7;
        *x ^= *x << 17;
        *x
    }

    #[test]
    fn the_route_table_stays_bounded_after_600k_distinct_ids() {
        let mut core = Core::for_tests(2);
        let mut gcs = connect(&mut core, 1, 0);
        let mut comp = connect(&mut core, 2, 1);
        let mut x = 0x2545_f491_4f6c_dd1d_u64;
        let stats = LinkStats::default();
        let mut out = Vec::new();
        let mut buf = Vec::new();
        let mut unknown_at_comp = 0;
        for i in 0..600_000u32 {
            let r = xorshift(&mut x);
            let src = ((r >> 8) as u8 | 2, (r >> 16) as u8);
            let mut enc = Encoder::new(src.0, src.1);
            // every other frame a CRC-valid HEARTBEAT from a new source, the rest unknown ids
            let raw = if i % 2 == 0 {
                enc.encode(&MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()))
            } else {
                enc.encode_payload(0x10_0000 | (r >> 40) as u32 & 0xF_FFFF, &r.to_le_bytes())
            };
            buf.clear();
            buf.extend_from_slice(&raw);
            out.clear();
            FrameScanner::new().push_datagram(&buf, &stats, &mut out);
            for frame in out.drain(..) {
                core.handle_inbound(Inbound::Frame { ep: 1, frame });
            }
            // what reaches the companion (the valid HEARTBEATs, broadcasts) is read as it goes
            while let Some(b) = comp.try_recv() {
                unknown_at_comp += frames_of(&b).iter().filter(|f| !f.known).count();
            }
            while gcs.try_recv().is_some() {}
        }
        let s = core.stats.snapshot();
        assert!(core.router.routes.len() <= MAX_ROUTES, "{} routes", core.router.routes.len());
        assert!(s.routes_refused > 200_000, "{s:?}");
        // the unknown ids came from random sources: those not among the 64 remembered are dropped
        // (before: all 300 000 forwarded to the companion)
        assert!(s.unknown_dropped > 299_000, "{s:?}");
        assert!(unknown_at_comp < 1_000, "{unknown_at_comp} unknown-id frames reached the companion");
    }

    /// The messages the vehicle sent to an endpoint so far, decoded (raw bytes for what does not decode).
    fn sent(rx: &mut QueueRx) -> Vec<Result<MavMessage, Vec<u8>>> {
        std::iter::from_fn(|| rx.try_recv()).flat_map(|b| frames_of(&b)).map(|f| f.decode().map_err(|_| f.raw.clone())).collect()
    }

    fn mission_acks(rx: &mut QueueRx) -> Vec<(MavMissionResult, MavMissionType)> {
        sent(rx)
            .into_iter()
            .filter_map(|m| if let Ok(MavMessage::MISSION_ACK(a)) = m { Some((a.mavtype, a.mission_type)) } else { None })
            .collect()
    }

    /// A frame from `src` of `msg` with payload byte `at` replaced by `byte` (a value the crate cannot encode).
    fn patched(src: (u8, u8), msg: &MavMessage, len: usize, at: usize, byte: u8) -> Frame {
        frames_of(&Encoder::new(src.0, src.1).encode_patched(msg, len, |p| p[at] = byte)).remove(0)
    }

    #[test]
    fn a_mission_count_of_unknown_type_is_naked_unsupported() {
        let mut core = Core::for_tests(1);
        let mut gcs = connect(&mut core, 1, 0);
        let count = MavMessage::MISSION_COUNT(MISSION_COUNT_DATA { count: 3, target_system: 1, target_component: 1, ..Default::default() });
        for mt in [3u8, 200] {
            core.handle_inbound(Inbound::Frame { ep: 1, frame: patched((255, 190), &count, 9, 4, mt) });
            let acks: Vec<_> = sent(&mut gcs)
                .into_iter()
                .filter_map(|m| m.err().filter(|raw| raw[7] == MISSION_ACK_DATA::ID as u8).map(|raw| raw[10..14].to_vec()))
                .collect();
            // target 255/190, MAV_MISSION_UNSUPPORTED, the type echoed as sent
            assert_eq!(acks, vec![vec![255, 190, MavMissionResult::MAV_MISSION_UNSUPPORTED as u8, mt]], "type {mt}");
        }
        let s = core.stats.snapshot();
        assert_eq!((s.rejected_inputs, s.decode_errors), (2, 0), "refused as an input, not a decode error: {s:?}");
        assert!(core.sim.autopilot().mission().is_empty());
    }

    #[test]
    fn mission_requests_and_clear_of_unknown_type_are_naked_unsupported() {
        let mut core = Core::for_tests(1);
        let mut gcs = connect(&mut core, 1, 0);
        let t = (1, 1);
        let list =
            MavMessage::MISSION_REQUEST_LIST(MISSION_REQUEST_LIST_DATA { target_system: t.0, target_component: t.1, ..Default::default() });
        let clear =
            MavMessage::MISSION_CLEAR_ALL(MISSION_CLEAR_ALL_DATA { target_system: t.0, target_component: t.1, ..Default::default() });
        let req_int = MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
            seq: 2,
            target_system: t.0,
            target_component: t.1,
            ..Default::default()
        });
        let req =
            MavMessage::MISSION_REQUEST(MISSION_REQUEST_DATA { seq: 2, target_system: t.0, target_component: t.1, ..Default::default() });
        // (message, payload length, offset of mission_type)
        let cases = [(&list, 3, 2), (&clear, 3, 2), (&req_int, 5, 4), (&req, 5, 4)];
        let mut naks = 0;
        for (msg, len, at) in cases {
            for mt in [3u8, 200] {
                core.handle_inbound(Inbound::Frame { ep: 1, frame: patched((255, 190), msg, len, at, mt) });
                let out = sent(&mut gcs);
                let acks: Vec<_> = out
                    .iter()
                    .filter_map(|m| m.as_ref().err().filter(|raw| raw[7] == MISSION_ACK_DATA::ID as u8).map(|raw| raw[10..14].to_vec()))
                    .collect();
                assert_eq!(acks, vec![vec![255, 190, MavMissionResult::MAV_MISSION_UNSUPPORTED as u8, mt]], "{msg:?} type {mt}: {out:?}");
                naks += 1;
            }
        }
        let s = core.stats.snapshot();
        assert_eq!((s.rejected_inputs, s.decode_errors), (naks, 0), "refused as inputs, not decode errors: {s:?}");
        // the known types keep their answers: fence and rally lists are empty, a fence item does not exist
        let fence = MavMissionType::MAV_MISSION_TYPE_FENCE;
        let list =
            MavMessage::MISSION_REQUEST_LIST(MISSION_REQUEST_LIST_DATA { target_system: 1, target_component: 1, mission_type: fence });
        core.handle_inbound(Inbound::Frame { ep: 1, frame: frames_of(&Encoder::new(255, 190).encode(&list)).remove(0) });
        let counts: Vec<_> = sent(&mut gcs)
            .into_iter()
            .filter_map(|m| if let Ok(MavMessage::MISSION_COUNT(c)) = m { Some((c.count, c.mission_type)) } else { None })
            .collect();
        assert_eq!(counts, vec![(0, fence)]);
        let req = MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
            seq: 0,
            target_system: 1,
            target_component: 1,
            mission_type: fence,
        });
        core.handle_inbound(Inbound::Frame { ep: 1, frame: frames_of(&Encoder::new(255, 190).encode(&req)).remove(0) });
        assert_eq!(mission_acks(&mut gcs), vec![(MavMissionResult::MAV_MISSION_ERROR, fence)]);
        let clear = MavMessage::MISSION_CLEAR_ALL(MISSION_CLEAR_ALL_DATA { target_system: 1, target_component: 1, mission_type: fence });
        core.handle_inbound(Inbound::Frame { ep: 1, frame: frames_of(&Encoder::new(255, 190).encode(&clear)).remove(0) });
        assert_eq!(mission_acks(&mut gcs), vec![(MavMissionResult::MAV_MISSION_ACCEPTED, fence)]);
    }

    #[test]
    fn a_param_set_of_unknown_type_gets_param_error_and_the_value_in_force() {
        let mut core = Core::for_tests(1);
        let mut gcs = connect(&mut core, 1, 0);
        let before = core.sim.autopilot().params().get(0).expect("a parameter");
        let name = core.sim.autopilot().params().def(0).expect("a parameter").name;
        let set = MavMessage::PARAM_SET(PARAM_SET_DATA {
            param_value: before + 0.5,
            target_system: 1,
            target_component: 1,
            param_id: name.into(),
            param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
        });
        core.handle_inbound(Inbound::Frame { ep: 1, frame: patched((255, 190), &set, 23, 22, 0) });
        let out: Vec<MavMessage> = sent(&mut gcs).into_iter().filter_map(Result::ok).collect();
        let errors: Vec<_> = out.iter().filter_map(|m| if let MavMessage::PARAM_ERROR(e) = m { Some(e.clone()) } else { None }).collect();
        assert_eq!(errors.len(), 1, "{out:?}");
        assert_eq!(
            (errors[0].error, errors[0].param_index, errors[0].target_system),
            (MavParamError::MAV_PARAM_ERROR_TYPE_UNSUPPORTED, 0, 255)
        );
        let values: Vec<f32> =
            out.iter().filter_map(|m| if let MavMessage::PARAM_VALUE(v) = m { Some(v.param_value) } else { None }).collect();
        assert_eq!(values, vec![before], "the value in force");
        assert_eq!(core.sim.autopilot().params().get(0), Some(before), "nothing set");
        assert_eq!(core.stats.snapshot().rejected_inputs, 1);
    }

    #[test]
    fn a_second_ground_station_cannot_take_over_an_upload() {
        let mut core = Core::for_tests(2);
        let (a, b) = ((255, 190), (254, 190));
        let mut gcs_a = connect(&mut core, 1, 0);
        let mut gcs_b = connect(&mut core, 2, 1);
        let count =
            |n| MavMessage::MISSION_COUNT(MISSION_COUNT_DATA { count: n, target_system: 1, target_component: 1, ..Default::default() });
        let from = |src: (u8, u8), m: &MavMessage| frames_of(&Encoder::new(src.0, src.1).encode(m)).remove(0);
        core.handle_inbound(Inbound::Frame { ep: 1, frame: from(a, &count(2)) });
        let req = |rx: &mut QueueRx| {
            sent(rx)
                .into_iter()
                .filter_map(|m| if let Ok(MavMessage::MISSION_REQUEST_INT(r)) = m { Some(r.seq) } else { None })
                .collect::<Vec<_>>()
        };
        assert_eq!(req(&mut gcs_a), vec![0]);
        // B's MISSION_COUNT (an empty one would clear the mission) is DENIED; A's upload goes on
        for n in [5, 0] {
            core.handle_inbound(Inbound::Frame { ep: 2, frame: from(b, &count(n)) });
            assert_eq!(mission_acks(&mut gcs_b), vec![(MavMissionResult::MAV_MISSION_DENIED, MavMissionType::MAV_MISSION_TYPE_MISSION)]);
        }
        let item = |seq: u16| {
            let it = crate::mission::MissionItem {
                seq,
                frame: crate::mission::FRAME_GLOBAL_RELATIVE_ALT_INT,
                command: 16,
                current: false,
                autocontinue: true,
                param1: 0.0,
                param2: 0.0,
                param3: 0.0,
                param4: 0.0,
                x: 368_000_000 + i32::from(seq) * 1000,
                y: -1_219_000_000,
                z: -5.0,
            };
            frames_of(&auv_mavlink::frame::EncodeMissionItem::mission_item_int(&it, &mut Encoder::new(a.0, a.1), (1, 1))).remove(0)
        };
        core.handle_inbound(Inbound::Frame { ep: 1, frame: item(0) });
        assert_eq!(req(&mut gcs_a), vec![1]);
        core.handle_inbound(Inbound::Frame { ep: 1, frame: item(1) });
        assert_eq!(mission_acks(&mut gcs_a), vec![(MavMissionResult::MAV_MISSION_ACCEPTED, MavMissionType::MAV_MISSION_TYPE_MISSION)]);
        assert_eq!(core.sim.autopilot().mission().len(), 2);
        // once A is done, B may upload; A may restart its own upload at any time
        core.handle_inbound(Inbound::Frame { ep: 2, frame: from(b, &count(3)) });
        assert_eq!(req(&mut gcs_b), vec![0]);
        core.handle_inbound(Inbound::Frame { ep: 2, frame: from(b, &count(3)) });
        assert_eq!(req(&mut gcs_b), vec![0], "the uploader restarts");
    }
}
