#![allow(deprecated)] // SET_MODE, MISSION_ITEM/REQUEST, PING, PROTOCOL_VERSION: legacy messages clients still send
//! The vehicle core: one OS thread that owns the [`Sim`], paces it, routes frames between endpoints
//! and answers the protocols. See the module docs of [`super`] for the contracts (modes, streams,
//! lockstep, router).

use std::collections::{BTreeMap, BTreeSet};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, TryRecvError};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use mavlink::dialects::common::*;
use mavlink::MessageData;
use mavlink::types::CharArray;
use num_traits::FromPrimitive;
use tokio::sync::mpsc::UnboundedSender;

use super::frame::{Encoder, Frame, LinkStats, bump};
use super::link::{EndpointId, Inbound};
use super::signing::{Reject, Signer, Verifier};
use super::statustext::{Admit, TextLimiter};
use super::tlog::Tlog;
use super::{Pace, RunSummary, VehicleConfig, VehicleError};
use crate::autopilot::{Event, MissionState as ApMissionState, Mode, SpeedSetpoint};
use crate::mission::{FRAME_GLOBAL, FRAME_GLOBAL_INT, FRAME_GLOBAL_RELATIVE_ALT, FRAME_GLOBAL_RELATIVE_ALT_INT, MissionItem, deg_to_e7};
use crate::sim::Sim;

const COMPID: u8 = 1;
/// Companion computers (MAV_COMP_ID_ONBOARD_COMPUTER..4).
const COMPANION_COMPIDS: std::ops::RangeInclusive<u8> = 191..=194;
/// Servo scaling reference: ±30° ↔ ±500 µs (documented in the module docs).
const SERVO_FIN_FULL_RAD: f64 = std::f64::consts::PI / 6.0;
/// Thrust at servo3 = 2000 µs [N].
const SERVO_THRUST_FULL_N: f64 = 2000.0;
const UPLOAD_TIMEOUT: Duration = Duration::from_millis(1000);
const UPLOAD_RETRIES: u32 = 5;

/// Default streams: (message id, rate [Hz] of simulated time).
const DEFAULT_STREAMS: [(u32, f64); 12] = [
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
];

/// Sent on every control tick in lockstep (the companion's clock).
const LOCKSTEP_STREAMS: [u32; 3] = [ATTITUDE_DATA::ID, LOCAL_POSITION_NED_DATA::ID, SERVO_OUTPUT_RAW_DATA::ID];

struct Stream {
    msgid: u32,
    default_us: u64,
    /// `None`: disabled.
    interval_us: Option<u64>,
    next_us: u64,
    last_wall: Option<Instant>,
}

struct Ep {
    link: usize,
    tx: UnboundedSender<Arc<Vec<u8>>>,
    desc: String,
}

struct Upload {
    ep: EndpointId,
    peer: (u8, u8),
    count: u16,
    items: Vec<MissionItem>,
    last_request: Instant,
    retries: u32,
}

/// A COMMAND_LONG or COMMAND_INT read from raw bytes (so command ids unknown to the crate are seen).
#[derive(Debug, Clone, Copy)]
struct Cmd {
    command: u16,
    p: [f32; 7],
    is_int: bool,
}

fn f32_at(p: &[u8], o: usize) -> f32 {
    f32::from_le_bytes([p[o], p[o + 1], p[o + 2], p[o + 3]])
}
fn i32_at(p: &[u8], o: usize) -> i32 {
    i32::from_le_bytes([p[o], p[o + 1], p[o + 2], p[o + 3]])
}
fn u16_at(p: &[u8], o: usize) -> u16 {
    u16::from_le_bytes([p[o], p[o + 1]])
}

/// Target (system, component) of a frame, from its decoded message or, for the messages we read raw,
/// from the payload. `None`: no target (broadcast).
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
        _ => None,
    }
}

fn custom_mode(mode: Mode) -> u32 {
    match mode {
        Mode::Manual => 1 << 16,
        Mode::Hold => 0x0304_0000,
        Mode::Mission => 0x0404_0000,
    }
}

fn mode_name(mode: Mode) -> &'static str {
    match mode {
        Mode::Manual => "MANUAL",
        Mode::Hold => "HOLD",
        Mode::Mission => "MISSION",
    }
}

/// PX4 (main, sub) or ArduSub (number, 0) → our mode; see the table in the module docs.
fn mode_from_main_sub(main: u32, sub: u32) -> Option<Mode> {
    match (main, sub) {
        (1, _) | (7, _) | (0, 0) | (19, 0) => Some(Mode::Manual),
        (2, _) | (16, 0) | (4, 3) => Some(Mode::Hold),
        (4, 4) | (4, 0) | (3, 0) => Some(Mode::Mission),
        _ => None,
    }
}

/// Base-mode flags without CUSTOM_MODE_ENABLED.
fn mode_from_base(base: MavModeFlag) -> Option<Mode> {
    if base.contains(MavModeFlag::MAV_MODE_FLAG_AUTO_ENABLED) {
        Some(Mode::Mission)
    } else if base.contains(MavModeFlag::MAV_MODE_FLAG_GUIDED_ENABLED) {
        Some(Mode::Hold)
    } else if base.contains(MavModeFlag::MAV_MODE_FLAG_MANUAL_INPUT_ENABLED) {
        Some(Mode::Manual)
    } else {
        None
    }
}

fn is_global_frame(frame: u8) -> bool {
    matches!(frame, FRAME_GLOBAL | FRAME_GLOBAL_RELATIVE_ALT | FRAME_GLOBAL_INT | FRAME_GLOBAL_RELATIVE_ALT_INT)
}

fn finite_int(v: f32) -> Option<i64> {
    (v.is_finite() && v.fract() == 0.0 && v.abs() < 1e9).then_some(v as i64)
}

fn clamp_servo(v: f64) -> u16 {
    if v.is_finite() { v.round().clamp(1000.0, 2000.0) as u16 } else { 1500 }
}

enum CmdOutcome {
    Result(MavResult),
    /// ACK, then send these messages to the requester.
    ThenSend(MavResult, Vec<MavMessage>),
}

pub(crate) fn run_thread(
    cfg: VehicleConfig,
    rx: Receiver<Inbound>,
    stats: Arc<LinkStats>,
    stop: Arc<AtomicBool>,
    ready: tokio::sync::oneshot::Sender<Result<(), VehicleError>>,
    done: tokio::sync::oneshot::Sender<RunSummary>,
) {
    let mut core = match Core::new(cfg, rx, stats, stop) {
        Ok(c) => c,
        Err(e) => {
            let _ = ready.send(Err(e));
            return;
        }
    };
    let _ = ready.send(Ok(()));
    let summary = core.run();
    let _ = done.send(summary);
}

struct Core {
    sysid: u8,
    sim: Sim,
    enc: Encoder,
    stats: Arc<LinkStats>,
    rx: Receiver<Inbound>,
    stop: Arc<AtomicBool>,
    eps: BTreeMap<EndpointId, Ep>,
    routes: BTreeMap<(u8, u8), BTreeSet<EndpointId>>,
    /// Stream state per link (index = `VehicleConfig::links` order): SET_MESSAGE_INTERVAL is per link.
    streams: Vec<Vec<Stream>>,
    /// Links on which a companion (compid 191..=194) has been seen: they get the lockstep streams.
    companion_links: BTreeSet<usize>,
    /// The link of the command being handled (for per-link SET/GET_MESSAGE_INTERVAL).
    cmd_link: Option<usize>,
    wall_cap: Option<Duration>,
    upload: Option<Upload>,
    tlog: Option<Tlog>,
    events: Vec<Event>,
    next_heartbeat: Instant,
    started: Instant,
    epoch_us: u64,
    pace: Pace,
    lockstep: Option<Duration>,
    period_us: u64,
    lockstep_tick_ms: u32,
    lockstep_ok: bool,
    lockstep_timeouts: u64,
    mission_complete: bool,
    exit_on_complete: bool,
    duration_us: Option<u64>,
    statustext_id: u16,
    last_state: (Mode, bool),
    last_mission_current: (u16, ApMissionState, usize),
    start_mission: bool,
    initial_mission: Option<Vec<MissionItem>>,
    verifier: Option<Verifier>,
    /// Rate limit of the rejection log: (reason, sysid, compid) → last report and frames since.
    reject_log: BTreeMap<(u8, u8, u8), (Instant, u64)>,
    /// STATUSTEXT rate limit per link (index of `VehicleConfig::links`).
    text_limits: BTreeMap<usize, TextLimiter>,
}

impl Core {
    fn new(cfg: VehicleConfig, rx: Receiver<Inbound>, stats: Arc<LinkStats>, stop: Arc<AtomicBool>) -> Result<Self, VehicleError> {
        let physics_hz = cfg.sim.physics_hz.max(1);
        let sim = Sim::new(cfg.sim.clone()).map_err(|e| VehicleError::Sim(e.to_string()))?;
        let period_us = (1e6 * f64::from(sim.steps_per_control().max(1)) / f64::from(physics_hz)).round() as u64;
        let epoch_us = SystemTime::now().duration_since(UNIX_EPOCH).map(|d| d.as_micros() as u64).unwrap_or(0);
        let tlog = match &cfg.tlog {
            Some(p) => Some(Tlog::create(p, epoch_us).map_err(VehicleError::Tlog)?),
            None => None,
        };
        let link_streams = || -> Vec<Stream> {
            DEFAULT_STREAMS
                .iter()
                .map(|&(msgid, hz)| {
                    let us = (1e6 / hz) as u64;
                    Stream { msgid, default_us: us, interval_us: Some(us), next_us: 0, last_wall: None }
                })
                .collect()
        };
        let streams = (0..cfg.links.len()).map(|_| link_streams()).collect();
        let wall_cap = cfg.max_stream_wall_hz.filter(|h| h.is_finite() && *h > 0.0).map(|h| Duration::from_secs_f64(1.0 / h));
        let now = Instant::now();
        let duration_us = cfg.duration_s.map(|s| (s * 1e6) as u64);
        let mut enc = Encoder::new(cfg.sysid, COMPID);
        enc.set_signer(cfg.signing.as_ref().map(|s| Signer::new(s.key, s.link_id)));
        let verifier = cfg.signing.as_ref().map(|s| Verifier::new(s.key, s.allow_unsigned));
        if let Some(s) = &cfg.signing {
            tracing::info!("MAVLink 2 signing on: frames sent are signed; unsigned frames {}", if s.allow_unsigned { "accepted" } else { "rejected" });
        }
        Ok(Core {
            sysid: cfg.sysid,
            sim,
            enc,
            stats,
            rx,
            stop,
            eps: BTreeMap::new(),
            routes: BTreeMap::new(),
            streams,
            companion_links: BTreeSet::new(),
            cmd_link: None,
            wall_cap,
            upload: None,
            tlog,
            events: Vec::new(),
            next_heartbeat: now,
            started: now,
            epoch_us,
            pace: cfg.pace,
            lockstep: cfg.lockstep,
            period_us: period_us.max(1),
            lockstep_tick_ms: 0,
            lockstep_ok: false,
            lockstep_timeouts: 0,
            mission_complete: false,
            exit_on_complete: cfg.exit_on_complete,
            duration_us,
            statustext_id: 0,
            last_state: (Mode::Manual, false),
            last_mission_current: (u16::MAX, ApMissionState::Unknown, usize::MAX),
            start_mission: cfg.start_mission,
            initial_mission: cfg.mission,
            verifier,
            reject_log: BTreeMap::new(),
            text_limits: BTreeMap::new(),
        })
    }

    fn now_us(&self) -> u64 {
        self.sim.time_us()
    }

    fn now_ms(&self) -> u32 {
        (self.sim.time_us() / 1000) as u32
    }

    // ------------------------------------------------------------------ main loop

    fn run(&mut self) -> RunSummary {
        self.startup();
        let ap = self.sim.autopilot();
        self.last_state = (ap.mode(), ap.armed());
        self.drain();
        self.heartbeat_if_due();
        self.emit_streams();
        let mut sim_origin_us = self.now_us();
        let mut wall_origin = Instant::now();
        let mut lag_warned = false;
        loop {
            if self.stop.load(Ordering::SeqCst) {
                break;
            }
            match (self.lockstep, self.pace) {
                (Some(wait), _) => self.lockstep_wait(wait),
                (None, Pace::Max) => self.drain(),
                (None, Pace::RealTime(factor)) => loop {
                    self.drain();
                    if self.stop.load(Ordering::SeqCst) {
                        break;
                    }
                    let next_sim = self.now_us() + self.period_us;
                    let target = sim_origin_us as f64 + wall_origin.elapsed().as_secs_f64() * 1e6 * factor;
                    if next_sim as f64 <= target {
                        if target - next_sim as f64 > 1e6 * factor {
                            // More than a wall second behind: rebase rather than burst to catch up.
                            if !lag_warned {
                                tracing::warn!("the simulation cannot keep up with --speedup {factor}; running slower");
                                lag_warned = true;
                            }
                            sim_origin_us = self.now_us();
                            wall_origin = Instant::now();
                        }
                        break;
                    }
                    let due = wall_origin + Duration::from_secs_f64((next_sim - sim_origin_us) as f64 * 1e-6 / factor);
                    let until = due.min(self.next_heartbeat);
                    let wait = until.saturating_duration_since(Instant::now());
                    match self.rx.recv_timeout(wait) {
                        Ok(m) => self.handle_inbound(m),
                        Err(RecvTimeoutError::Timeout) => self.heartbeat_if_due(),
                        Err(RecvTimeoutError::Disconnected) => std::thread::sleep(wait),
                    }
                },
            }
            if self.stop.load(Ordering::SeqCst) {
                break;
            }
            self.housekeeping();
            let n = self.sim.steps_per_control().max(1);
            for _ in 0..n {
                self.sim.step(&mut self.events);
            }
            self.handle_events();
            self.report_state_changes();
            self.emit_streams();
            if self.duration_us.is_some_and(|d| self.now_us() >= d) {
                tracing::info!("--duration-s reached at t = {:.3} s", self.now_us() as f64 * 1e-6);
                break;
            }
            if self.exit_on_complete && self.mission_complete {
                tracing::info!("mission complete: exiting (--exit-on-complete)");
                break;
            }
        }
        self.drain();
        if let Some(t) = self.tlog.as_mut() {
            t.flush();
        }
        if let Err(e) = self.sim.finish() {
            tracing::error!("truth log: {e}");
        }
        RunSummary {
            sim_time_us: self.now_us(),
            state_hash: self.sim.state_hash(),
            mission_complete: self.mission_complete,
            wall_s: self.started.elapsed().as_secs_f64(),
            lockstep_timeouts: self.lockstep_timeouts,
            stats: self.stats.snapshot(),
        }
    }

    fn startup(&mut self) {
        if let Some(items) = self.initial_mission.take() {
            for it in &items {
                if let Err(e) = it.validate(&self.sim.autopilot().mission_limits()) {
                    tracing::error!("--mission: {e}; mission not loaded");
                    return;
                }
            }
            tracing::info!("--mission: {} items loaded", items.len());
            self.sim.autopilot_mut().set_mission(items);
            if self.start_mission {
                let ap = self.sim.autopilot_mut();
                if let Err(e) = ap.arm(true) {
                    tracing::error!("--start-mission: arm refused: {e}");
                } else if let Err(e) = ap.set_mode(Mode::Mission) {
                    tracing::error!("--start-mission: MISSION mode refused: {e}");
                }
            }
        }
    }

    fn housekeeping(&mut self) {
        self.heartbeat_if_due();
        if let Some(up) = &mut self.upload
            && up.last_request.elapsed() >= UPLOAD_TIMEOUT
        {
            if up.retries >= UPLOAD_RETRIES {
                let (ep, peer, n, count) = (up.ep, up.peer, up.items.len(), up.count);
                self.upload = None;
                tracing::warn!("mission upload from {}/{} timed out at item {n} of {count}; previous mission kept", peer.0, peer.1);
                self.send_mission_ack(ep, peer, MavMissionResult::MAV_MISSION_OPERATION_CANCELLED, MavMissionType::MAV_MISSION_TYPE_MISSION);
                self.statustext(MavSeverity::MAV_SEVERITY_WARNING, "Mission upload timed out; previous mission kept");
            } else {
                up.retries += 1;
                up.last_request = Instant::now();
                let (ep, peer, seq) = (up.ep, up.peer, up.items.len() as u16);
                self.request_item(ep, peer, seq);
            }
        }
    }

    fn heartbeat_if_due(&mut self) {
        let now = Instant::now();
        if now >= self.next_heartbeat {
            self.next_heartbeat = now + Duration::from_secs(1);
            let hb = self.heartbeat();
            self.broadcast(&hb);
        }
    }

    fn drain(&mut self) {
        loop {
            match self.rx.try_recv() {
                Ok(m) => self.handle_inbound(m),
                Err(TryRecvError::Empty) | Err(TryRecvError::Disconnected) => return,
            }
        }
    }

    fn lockstep_wait(&mut self, max: Duration) {
        self.lockstep_ok = false;
        self.lockstep_tick_ms = self.now_ms();
        let deadline = Instant::now() + max;
        loop {
            if self.stop.load(Ordering::SeqCst) {
                return;
            }
            let now = Instant::now();
            if now >= deadline {
                self.lockstep_timeouts += 1;
                if self.lockstep_timeouts == 1 || self.lockstep_timeouts.is_power_of_two() {
                    tracing::info!(
                        "lockstep: no setpoint for t = {} ms within {max:?}; advancing ({} such ticks so far)",
                        self.lockstep_tick_ms,
                        self.lockstep_timeouts
                    );
                }
                return;
            }
            let until = deadline.min(self.next_heartbeat);
            match self.rx.recv_timeout(until.saturating_duration_since(now)) {
                Ok(m) => {
                    self.handle_inbound(m);
                    if self.lockstep_ok {
                        return;
                    }
                }
                Err(RecvTimeoutError::Timeout) => self.housekeeping(),
                Err(RecvTimeoutError::Disconnected) => std::thread::sleep(until.saturating_duration_since(now)),
            }
        }
    }

    // ------------------------------------------------------------------ sending

    fn send_raw_to(&mut self, ep: EndpointId, bytes: &Arc<Vec<u8>>) {
        if let Some(e) = self.eps.get(&ep) {
            let _ = e.tx.send(bytes.clone());
        }
    }

    fn log_out(&mut self, bytes: &[u8]) {
        let t = self.now_us();
        if let Some(tl) = self.tlog.as_mut() {
            tl.record(t, None, bytes);
        }
    }

    fn broadcast(&mut self, msg: &MavMessage) {
        let bytes = self.enc.encode(msg);
        self.broadcast_bytes(bytes);
    }

    fn broadcast_bytes(&mut self, bytes: Vec<u8>) {
        self.log_out(&bytes);
        let b = Arc::new(bytes);
        for e in self.eps.values() {
            let _ = e.tx.send(b.clone());
        }
    }

    fn reply(&mut self, ep: EndpointId, msg: &MavMessage) {
        let bytes = self.enc.encode(msg);
        self.reply_bytes(ep, bytes);
    }

    fn reply_bytes(&mut self, ep: EndpointId, bytes: Vec<u8>) {
        self.log_out(&bytes);
        self.send_raw_to(ep, &Arc::new(bytes));
    }

    /// A STATUSTEXT to every link, through each link's wall-time rate limit ([`TextLimiter`]).
    fn statustext(&mut self, sev: MavSeverity, text: &str) {
        let frames = self.statustext_frames(sev, text);
        let now = Instant::now();
        let links: BTreeSet<usize> = self.eps.values().map(|e| e.link).collect();
        let mut logged = false;
        for link in links {
            match self.text_limits.entry(link).or_default().admit(now) {
                Admit::Hold => bump(&self.stats.statustext_held),
                Admit::Send { held } => {
                    if held > 0 {
                        let note = self.statustext_frames(MavSeverity::MAV_SEVERITY_INFO, &format!("{held} STATUSTEXT held back (rate limit)"));
                        self.send_to_link(link, &note, true);
                    }
                    self.send_to_link(link, &frames, !logged);
                    logged = true;
                }
            }
        }
    }

    /// The frames of one STATUSTEXT: one, or chunks of 50 bytes with a common id (MAVLink 2).
    fn statustext_frames(&mut self, sev: MavSeverity, text: &str) -> Vec<Arc<Vec<u8>>> {
        let bytes = text.as_bytes();
        if bytes.len() <= 50 {
            let msg = MavMessage::STATUSTEXT(STATUSTEXT_DATA { severity: sev, text: CharArray::from(text), id: 0, chunk_seq: 0 });
            return vec![Arc::new(self.enc.encode(&msg))];
        }
        self.statustext_id = self.statustext_id.wrapping_add(1).max(1);
        let id = self.statustext_id;
        bytes
            .chunks(50)
            .enumerate()
            .map(|(i, chunk)| {
                let mut data = [0u8; 50];
                data[..chunk.len()].copy_from_slice(chunk);
                let msg = MavMessage::STATUSTEXT(STATUSTEXT_DATA { severity: sev, text: CharArray::new(data), id, chunk_seq: i as u8 });
                Arc::new(self.enc.encode(&msg))
            })
            .collect()
    }

    fn send_to_link(&mut self, link: usize, frames: &[Arc<Vec<u8>>], log: bool) {
        if log {
            for f in frames {
                self.log_out(f);
            }
        }
        for e in self.eps.values().filter(|e| e.link == link) {
            for f in frames {
                let _ = e.tx.send(f.clone());
            }
        }
    }

    /// Log a refused input (naming the field), count it, and tell the GCS.
    fn reject(&mut self, what: &str) {
        bump(&self.stats.rejected_inputs);
        tracing::warn!("rejected: {what}");
        let text = format!("Rejected: {what}");
        let t: String = text.chars().take(50).collect();
        self.statustext(MavSeverity::MAV_SEVERITY_WARNING, &t);
    }

    // ------------------------------------------------------------------ inbound / router

    fn handle_inbound(&mut self, m: Inbound) {
        match m {
            Inbound::Up { ep, link, tx, desc } => {
                tracing::debug!("endpoint {ep} up on link {link}: {desc}");
                self.eps.insert(ep, Ep { link, tx, desc });
                // Greet it at once so udpout peers learn about us without waiting a second.
                let hb = self.heartbeat();
                let bytes = self.enc.encode(&hb);
                self.reply_bytes(ep, bytes);
            }
            Inbound::Down { ep } => {
                if let Some(e) = self.eps.remove(&ep) {
                    tracing::info!("endpoint {ep} down: {}", e.desc);
                }
                for set in self.routes.values_mut() {
                    set.remove(&ep);
                }
                self.routes.retain(|_, s| !s.is_empty());
            }
            Inbound::Frame { ep, frame } => self.handle_frame(ep, frame),
            Inbound::Wake => {}
        }
    }

    fn handle_frame(&mut self, ep: EndpointId, frame: Frame) {
        let link = self.eps.get(&ep).map(|e| e.link);
        let t = self.now_us();
        if let Some(tl) = self.tlog.as_mut() {
            tl.record(t, link, &frame.raw);
        }
        let src = (frame.sysid, frame.compid);
        if let Some(v) = self.verifier.as_mut()
            && let Err(why) = v.check(&frame)
        {
            self.signature_rejected(why, &frame, ep);
            return;
        }
        if src == (self.sysid, COMPID) {
            tracing::debug!("frame claiming our own id {}/{} on endpoint {ep}: ignored", src.0, src.1);
            return;
        }
        self.routes.entry(src).or_default().insert(ep);
        if COMPANION_COMPIDS.contains(&frame.compid)
            && let Some(l) = link
            && self.companion_links.insert(l)
        {
            tracing::info!("companion {}/{} seen on link {l}: lockstep streams go to companion links only", src.0, src.1);
        }

        let msg = if frame.known {
            match frame.decode() {
                Ok(m) => Some(m),
                Err(e) => {
                    if !matches!(frame.msgid, COMMAND_LONG_DATA::ID | COMMAND_INT_DATA::ID | MISSION_ITEM_DATA::ID | MISSION_ITEM_INT_DATA::ID) {
                        bump(&self.stats.decode_errors);
                        tracing::info!("message id {} from {}/{}: cannot decode ({e}); routed only", frame.msgid, src.0, src.1);
                    }
                    None
                }
            }
        } else {
            None
        };
        let target = frame_target(&frame, msg.as_ref());

        // Forward.
        let mut dest: BTreeSet<EndpointId> = BTreeSet::new();
        let mut local = false;
        match target {
            None | Some((0, _)) => {
                dest.extend(self.eps.keys().copied());
                local = true;
            }
            Some((ts, tc)) => {
                if ts == self.sysid && (tc == 0 || tc == COMPID) {
                    local = true;
                }
                if !(ts == self.sysid && tc == COMPID) {
                    for ((s, c), eps) in &self.routes {
                        if *s == ts && (tc == 0 || *c == tc) {
                            dest.extend(eps.iter().copied());
                        }
                    }
                }
            }
        }
        dest.remove(&ep);
        if !dest.is_empty() {
            let b = Arc::new(frame.raw.clone());
            for d in dest {
                bump(&self.stats.frames_forwarded);
                self.send_raw_to(d, &b);
            }
        }
        if local {
            self.handle_local(ep, &frame, msg);
        }
    }

    /// A frame refused by the signing check: counted, logged and sent as STATUSTEXT at most once per 2 s
    /// of wall time per (reason, source).
    fn signature_rejected(&mut self, why: Reject, frame: &Frame, ep: EndpointId) {
        bump(match why {
            Reject::Unsigned => &self.stats.unsigned_rejected,
            Reject::BadSignature => &self.stats.bad_signature,
            Reject::Replay => &self.stats.replay_rejected,
        });
        let key = (why as u8, frame.sysid, frame.compid);
        let now = Instant::now();
        let e = self.reject_log.entry(key).or_insert((now - Duration::from_secs(3600), 0));
        e.1 += 1;
        if now.duration_since(e.0) < Duration::from_secs(2) {
            return;
        }
        let n = e.1;
        *e = (now, 0);
        let desc = self.eps.get(&ep).map(|e| e.desc.clone()).unwrap_or_default();
        tracing::warn!(
            "signing: rejected {} frame (msg {}) from {}/{} on {desc} ({n} such frame(s) since the last report)",
            why.as_str(),
            frame.msgid,
            frame.sysid,
            frame.compid
        );
        let text = format!("Rejected: {} msg {} from {}/{}", why.as_str(), frame.msgid, frame.sysid, frame.compid);
        let t: String = text.chars().take(50).collect();
        self.statustext(MavSeverity::MAV_SEVERITY_WARNING, &t);
    }

    fn handle_local(&mut self, ep: EndpointId, frame: &Frame, msg: Option<MavMessage>) {
        let src = (frame.sysid, frame.compid);
        match frame.msgid {
            COMMAND_LONG_DATA::ID => {
                let p = frame.payload_padded(33);
                let mut ps = [0f32; 7];
                for (i, v) in ps.iter_mut().enumerate() {
                    *v = f32_at(&p, 4 * i);
                }
                self.handle_command(ep, src, Cmd { command: u16_at(&p, 28), p: ps, is_int: false });
                return;
            }
            COMMAND_INT_DATA::ID => {
                let p = frame.payload_padded(35);
                let ps = [
                    f32_at(&p, 0),
                    f32_at(&p, 4),
                    f32_at(&p, 8),
                    f32_at(&p, 12),
                    i32_at(&p, 16) as f32,
                    i32_at(&p, 20) as f32,
                    f32_at(&p, 24),
                ];
                self.handle_command(ep, src, Cmd { command: u16_at(&p, 28), p: ps, is_int: true });
                return;
            }
            MISSION_ITEM_INT_DATA::ID | MISSION_ITEM_DATA::ID => {
                self.handle_mission_item(ep, src, frame);
                return;
            }
            _ => {}
        }
        let Some(msg) = msg else { return };
        match msg {
            MavMessage::SET_MODE(d) => {
                let base = d.base_mode;
                let mode = if base.contains(MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED) {
                    let cm = d.custom_mode;
                    if cm >= 1 << 16 { mode_from_main_sub((cm >> 16) & 0xff, cm >> 24) } else { mode_from_main_sub(cm, 0) }
                } else {
                    mode_from_base(base)
                };
                match mode {
                    Some(m) => {
                        let r = self.set_mode(m, "SET_MODE");
                        // SET_MODE has no ACK of its own; ArduPilot answers with COMMAND_ACK for command 11.
                        self.send_command_ack(ep, src, SET_MODE_DATA::ID as u16, r);
                    }
                    None => {
                        tracing::warn!("SET_MODE base_mode {} custom_mode {:#x}: unsupported mode", base.bits(), d.custom_mode);
                        self.send_command_ack(ep, src, SET_MODE_DATA::ID as u16, MavResult::MAV_RESULT_UNSUPPORTED);
                    }
                }
            }
            MavMessage::MISSION_COUNT(d) => self.handle_mission_count(ep, src, d.count, d.mission_type),
            MavMessage::MISSION_REQUEST_LIST(d) => {
                let mt = d.mission_type;
                let count = if mt == MavMissionType::MAV_MISSION_TYPE_MISSION { self.sim.autopilot().mission().len() as u16 } else { 0 };
                tracing::debug!("mission download (type {}) by {}/{}: {count} items", mt as u8, src.0, src.1);
                let m = MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
                    count,
                    target_system: src.0,
                    target_component: src.1,
                    mission_type: mt,
                    opaque_id: 0,
                });
                self.reply(ep, &m);
            }
            MavMessage::MISSION_REQUEST_INT(d) => self.send_item(ep, src, d.seq, d.mission_type, true),
            MavMessage::MISSION_REQUEST(d) => self.send_item(ep, src, d.seq, d.mission_type, false),
            MavMessage::MISSION_ACK(d) => {
                tracing::debug!("MISSION_ACK {:?} from {}/{}", d.mavtype, src.0, src.1);
            }
            MavMessage::MISSION_CLEAR_ALL(d) => {
                let mt = d.mission_type;
                if matches!(mt, MavMissionType::MAV_MISSION_TYPE_MISSION | MavMissionType::MAV_MISSION_TYPE_ALL) {
                    self.sim.autopilot_mut().clear_mission();
                    tracing::info!("mission cleared by {}/{}", src.0, src.1);
                    self.statustext(MavSeverity::MAV_SEVERITY_INFO, "Mission cleared");
                }
                self.send_mission_ack(ep, src, MavMissionResult::MAV_MISSION_ACCEPTED, mt);
            }
            MavMessage::MISSION_SET_CURRENT(d) => {
                if let Err(e) = self.sim.autopilot_mut().set_current(d.seq) {
                    self.reject(&format!("MISSION_SET_CURRENT.seq = {}: {e}", d.seq));
                } else {
                    tracing::info!("mission current item set to {} by {}/{}", d.seq, src.0, src.1);
                }
                let mc = self.mission_current();
                self.broadcast(&mc);
            }
            MavMessage::PARAM_REQUEST_LIST(_) | MavMessage::PARAM_REQUEST_READ(_) | MavMessage::PARAM_SET(_) => {
                self.handle_param(ep, src, &msg)
            }
            MavMessage::SET_ATTITUDE_TARGET(d) => self.handle_attitude_target(&d),
            MavMessage::MANUAL_CONTROL(d) => self.handle_manual_control(&d),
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

    // ------------------------------------------------------------------ commands

    fn send_command_ack(&mut self, ep: EndpointId, src: (u8, u8), command: u16, result: MavResult) {
        let c = command.to_le_bytes();
        let payload = [c[0], c[1], result as u8, 0, 0, 0, 0, 0, src.0, src.1];
        let bytes = self.enc.encode_payload(COMMAND_ACK_DATA::ID, &payload);
        self.reply_bytes(ep, bytes);
    }

    fn handle_command(&mut self, ep: EndpointId, src: (u8, u8), cmd: Cmd) {
        let kind = if cmd.is_int { "COMMAND_INT" } else { "COMMAND_LONG" };
        self.cmd_link = self.eps.get(&ep).map(|e| e.link);
        let outcome = self.command(src, &cmd, kind);
        self.cmd_link = None;
        match outcome {
            CmdOutcome::Result(r) => self.send_command_ack(ep, src, cmd.command, r),
            CmdOutcome::ThenSend(r, msgs) => {
                self.send_command_ack(ep, src, cmd.command, r);
                for m in &msgs {
                    self.reply(ep, m);
                }
            }
        }
    }

    /// A required finite parameter, or a DENIED naming it.
    fn need(&mut self, kind: &str, cmd: &Cmd, idx: usize) -> Result<f32, MavResult> {
        let v = cmd.p[idx];
        if v.is_finite() {
            Ok(v)
        } else {
            self.reject(&format!("{kind} {} param{} = {v}", cmd.command, idx + 1));
            Err(MavResult::MAV_RESULT_DENIED)
        }
    }

    fn command(&mut self, src: (u8, u8), cmd: &Cmd, kind: &str) -> CmdOutcome {
        use CmdOutcome::*;
        macro_rules! need {
            ($i:expr) => {
                match self.need(kind, cmd, $i) {
                    Ok(v) => v,
                    Err(r) => return Result(r),
                }
            };
        }
        let c = cmd.command;
        match MavCmd::from_u16(c) {
            Some(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM) => {
                let p1 = need!(0);
                if p1 != 0.0 && p1 != 1.0 {
                    self.reject(&format!("{kind} {c} param1 = {p1} (0 disarm, 1 arm)"));
                    return Result(MavResult::MAV_RESULT_DENIED);
                }
                let arm = p1 == 1.0;
                match self.sim.autopilot_mut().arm(arm) {
                    Ok(()) => {
                        self.report_state_changes();
                        Result(MavResult::MAV_RESULT_ACCEPTED)
                    }
                    Err(e) => {
                        tracing::warn!("{} refused: {e}", if arm { "arm" } else { "disarm" });
                        self.statustext(MavSeverity::MAV_SEVERITY_WARNING, &format!("{} refused: {e}", if arm { "Arm" } else { "Disarm" }).chars().take(50).collect::<String>());
                        Result(MavResult::MAV_RESULT_DENIED)
                    }
                }
            }
            Some(MavCmd::MAV_CMD_DO_SET_MODE) => {
                let p1 = need!(0);
                // Only the low byte holds flags (`as` saturates negatives to 0, as before).
                let base = MavModeFlag::from_bits_retain(p1 as u32 as u8);
                let mode = if base.contains(MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED) {
                    let p2 = need!(1);
                    let Some(main) = finite_int(p2).filter(|v| *v >= 0) else {
                        self.reject(&format!("{kind} {c} param2 = {p2} (custom main mode)"));
                        return Result(MavResult::MAV_RESULT_DENIED);
                    };
                    let sub = finite_int(cmd.p[2]).filter(|v| *v >= 0).unwrap_or(0);
                    mode_from_main_sub(main as u32, sub as u32)
                } else {
                    mode_from_base(base)
                };
                match mode {
                    Some(m) => Result(self.set_mode(m, kind)),
                    None => {
                        tracing::warn!("DO_SET_MODE {:?}: no such mode on this vehicle", &cmd.p[..3]);
                        Result(MavResult::MAV_RESULT_UNSUPPORTED)
                    }
                }
            }
            Some(MavCmd::MAV_CMD_MISSION_START) => {
                let first = finite_int(cmd.p[0]).filter(|v| *v > 0);
                if let Some(f) = first
                    && let Err(e) = self.sim.autopilot_mut().set_current(f as u16)
                {
                    self.reject(&format!("{kind} {c} param1 = {f}: {e}"));
                    return Result(MavResult::MAV_RESULT_DENIED);
                }
                Result(self.set_mode(Mode::Mission, kind))
            }
            Some(MavCmd::MAV_CMD_DO_CHANGE_SPEED) => {
                let p1 = need!(0);
                let p2 = need!(1);
                if p1 != 0.0 && p1 != 1.0 {
                    self.reject(&format!("{kind} {c} param1 = {p1} (speed type: 0 air, 1 ground)"));
                    return Result(MavResult::MAV_RESULT_DENIED);
                }
                if p2 == -1.0 || p2 == -2.0 {
                    return Result(MavResult::MAV_RESULT_ACCEPTED); // no change
                }
                if p2 <= 0.0 || p2 > 10.0 {
                    self.reject(&format!("{kind} {c} param2 = {p2} m/s (0 < speed <= 10)"));
                    return Result(MavResult::MAV_RESULT_DENIED);
                }
                if COMPANION_COMPIDS.contains(&src.1) {
                    let now = self.now_us();
                    self.sim.autopilot_mut().companion_setpoint(SpeedSetpoint::SpeedMps(f64::from(p2)), now);
                    self.lockstep_ok = true;
                    Result(MavResult::MAV_RESULT_ACCEPTED)
                } else {
                    match self.sim.autopilot_mut().set_cruise_speed(f64::from(p2)) {
                        Ok(()) => {
                            tracing::info!("cruise speed set to {p2} m/s by {}/{}", src.0, src.1);
                            Result(MavResult::MAV_RESULT_ACCEPTED)
                        }
                        Err(e) => {
                            self.reject(&format!("{kind} {c} param2 = {p2}: {e}"));
                            Result(MavResult::MAV_RESULT_DENIED)
                        }
                    }
                }
            }
            Some(MavCmd::MAV_CMD_DO_SET_MISSION_CURRENT) => {
                let p1 = need!(0);
                let Some(seq) = finite_int(p1).filter(|v| (0..=i64::from(u16::MAX)).contains(v)) else {
                    self.reject(&format!("{kind} {c} param1 = {p1} (mission sequence)"));
                    return Result(MavResult::MAV_RESULT_DENIED);
                };
                match self.sim.autopilot_mut().set_current(seq as u16) {
                    Ok(()) => {
                        let mc = self.mission_current();
                        ThenSend(MavResult::MAV_RESULT_ACCEPTED, vec![mc])
                    }
                    Err(e) => {
                        self.reject(&format!("{kind} {c} param1 = {seq}: {e}"));
                        Result(MavResult::MAV_RESULT_DENIED)
                    }
                }
            }
            Some(MavCmd::MAV_CMD_GET_HOME_POSITION) => ThenSend(MavResult::MAV_RESULT_ACCEPTED, vec![self.home_position()]),
            Some(MavCmd::MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES) => ThenSend(MavResult::MAV_RESULT_ACCEPTED, vec![self.autopilot_version()]),
            Some(MavCmd::MAV_CMD_REQUEST_PROTOCOL_VERSION) => ThenSend(MavResult::MAV_RESULT_ACCEPTED, vec![self.protocol_version()]),
            Some(MavCmd::MAV_CMD_REQUEST_MESSAGE) => {
                let p1 = need!(0);
                let Some(mid) = finite_int(p1).filter(|v| *v >= 0) else {
                    self.reject(&format!("{kind} {c} param1 = {p1} (message id)"));
                    return Result(MavResult::MAV_RESULT_DENIED);
                };
                match self.build(mid as u32) {
                    Some(m) => ThenSend(MavResult::MAV_RESULT_ACCEPTED, vec![m]),
                    None => {
                        tracing::info!("REQUEST_MESSAGE {mid}: not provided by this vehicle");
                        Result(MavResult::MAV_RESULT_UNSUPPORTED)
                    }
                }
            }
            Some(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL) => {
                let p1 = need!(0);
                let p2 = need!(1);
                let Some(mid) = finite_int(p1).filter(|v| *v >= 0) else {
                    self.reject(&format!("{kind} {c} param1 = {p1} (message id)"));
                    return Result(MavResult::MAV_RESULT_DENIED);
                };
                let now = self.sim.time_us();
                let link = self.cmd_link;
                let Some(s) = link
                    .and_then(|l| self.streams.get_mut(l))
                    .and_then(|ss| ss.iter_mut().find(|s| i64::from(s.msgid) == mid))
                else {
                    tracing::info!("SET_MESSAGE_INTERVAL {mid}: not a stream of this vehicle");
                    return Result(MavResult::MAV_RESULT_UNSUPPORTED);
                };
                if p2 == -1.0 {
                    s.interval_us = None;
                } else if p2 == 0.0 {
                    s.interval_us = Some(s.default_us);
                } else if p2 > 0.0 && p2 < 1e10 {
                    s.interval_us = Some(p2.max(1000.0) as u64);
                } else {
                    self.reject(&format!("{kind} {c} param2 = {p2} µs (-1, 0 or > 0)"));
                    return Result(MavResult::MAV_RESULT_DENIED);
                }
                s.next_us = now;
                tracing::info!("message {mid} interval on link {}: {:?} µs (requested by {}/{})", link.unwrap_or(0), s.interval_us, src.0, src.1);
                Result(MavResult::MAV_RESULT_ACCEPTED)
            }
            Some(MavCmd::MAV_CMD_GET_MESSAGE_INTERVAL) => {
                let p1 = need!(0);
                let mid = finite_int(p1).unwrap_or(-1);
                let streams = self.cmd_link.and_then(|l| self.streams.get(l));
                let interval = match streams.and_then(|ss| ss.iter().find(|s| i64::from(s.msgid) == mid)) {
                    Some(s) => s.interval_us.map(|u| u.min(i32::MAX as u64) as i32).unwrap_or(-1),
                    None => 0,
                };
                let m = MavMessage::MESSAGE_INTERVAL(MESSAGE_INTERVAL_DATA { interval_us: interval, message_id: mid.clamp(0, 65535) as u16 });
                ThenSend(MavResult::MAV_RESULT_ACCEPTED, vec![m])
            }
            _ => {
                tracing::info!("{kind} command {c} from {}/{}: unsupported", src.0, src.1);
                Result(MavResult::MAV_RESULT_UNSUPPORTED)
            }
        }
    }

    fn set_mode(&mut self, m: Mode, by: &str) -> MavResult {
        match self.sim.autopilot_mut().set_mode(m) {
            Ok(()) => {
                self.report_state_changes();
                MavResult::MAV_RESULT_ACCEPTED
            }
            Err(e) => {
                tracing::warn!("{by}: mode {} refused: {e}", mode_name(m));
                let t: String = format!("Mode {} refused: {e}", mode_name(m)).chars().take(50).collect();
                self.statustext(MavSeverity::MAV_SEVERITY_WARNING, &t);
                match e {
                    crate::autopilot::CommandError::Denied(_) => MavResult::MAV_RESULT_DENIED,
                    crate::autopilot::CommandError::Invalid(_) => MavResult::MAV_RESULT_FAILED,
                }
            }
        }
    }

    fn report_state_changes(&mut self) {
        let ap = self.sim.autopilot();
        let now = (ap.mode(), ap.armed());
        if now != self.last_state {
            let (old_mode, old_armed) = self.last_state;
            self.last_state = now;
            if now.1 != old_armed {
                let t = if now.1 { "Armed" } else { "Disarmed" };
                tracing::info!("{t}");
                self.statustext(MavSeverity::MAV_SEVERITY_NOTICE, t);
            }
            if now.0 != old_mode {
                tracing::info!("mode {} -> {}", mode_name(old_mode), mode_name(now.0));
                let t = format!("Mode {}", mode_name(now.0));
                self.statustext(MavSeverity::MAV_SEVERITY_NOTICE, &t);
            }
            let hb = self.heartbeat();
            self.broadcast(&hb);
        }
    }

    // ------------------------------------------------------------------ setpoints

    fn apply_thrust(&mut self, normalised: f32, field: &str) -> bool {
        if !normalised.is_finite() || !(-1.0..=1.0).contains(&normalised) {
            self.reject(&format!("{field} = {normalised} (finite, -1..1)"));
            return false;
        }
        let n = f64::from(normalised.max(0.0)) * self.sim.plant().max_thrust_n();
        let now = self.now_us();
        self.sim.autopilot_mut().companion_setpoint(SpeedSetpoint::ThrustN(n), now);
        true
    }

    fn handle_attitude_target(&mut self, d: &SET_ATTITUDE_TARGET_DATA) {
        let mask = d.type_mask;
        let ok = if mask.contains(AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_THRUST_BODY_SET) {
            self.apply_thrust(d.thrust_body[0], "SET_ATTITUDE_TARGET.thrust_body[0]")
        } else if !mask.contains(AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE) {
            self.apply_thrust(d.thrust, "SET_ATTITUDE_TARGET.thrust")
        } else {
            tracing::debug!("SET_ATTITUDE_TARGET ignores thrust (type_mask {}): nothing to apply", mask.bits());
            false
        };
        if ok && d.time_boot_ms >= self.lockstep_tick_ms {
            self.lockstep_ok = true;
        }
    }

    fn handle_manual_control(&mut self, d: &MANUAL_CONTROL_DATA) {
        if d.x == i16::MAX {
            return; // axis unused
        }
        if !(-1000..=1000).contains(&d.x) {
            self.reject(&format!("MANUAL_CONTROL.x = {} (-1000..1000)", d.x));
            return;
        }
        if self.apply_thrust(f32::from(d.x) / 1000.0, "MANUAL_CONTROL.x") {
            self.lockstep_ok = true;
        }
    }

    // ------------------------------------------------------------------ parameters

    /// The parameter protocol is `auv-mavlink`'s (shared with the companion): REQUEST_LIST,
    /// REQUEST_READ by name or index, SET with the value in force echoed. An accepted set is broadcast
    /// (every ground station sees the change), everything else goes back to the requester.
    fn handle_param(&mut self, ep: EndpointId, src: (u8, u8), msg: &MavMessage) {
        let own = (self.sysid, COMPID);
        let Some(reply) = auv_mavlink::serve_param_message(self.sim.autopilot_mut().params_mut(), own, msg) else {
            return;
        };
        if let Some(why) = &reply.refused {
            self.reject(why);
        }
        if let Some(i) = reply.changed {
            let params = self.sim.autopilot().params();
            tracing::info!("parameter {} = {} (set by {}/{})", params.def(i).map_or("?", |d| d.name), params.value(i), src.0, src.1);
        }
        for v in reply.values {
            let m = MavMessage::PARAM_VALUE(v);
            if reply.changed.is_some() { self.broadcast(&m) } else { self.reply(ep, &m) }
        }
    }

    // ------------------------------------------------------------------ missions

    fn send_mission_ack(&mut self, ep: EndpointId, peer: (u8, u8), result: MavMissionResult, mission_type: MavMissionType) {
        let bytes = self.enc.encode_payload(MISSION_ACK_DATA::ID, &[peer.0, peer.1, result as u8, mission_type as u8]);
        self.reply_bytes(ep, bytes);
    }

    fn request_item(&mut self, ep: EndpointId, peer: (u8, u8), seq: u16) {
        let m = MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
            seq,
            target_system: peer.0,
            target_component: peer.1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        });
        self.reply(ep, &m);
    }

    fn handle_mission_count(&mut self, ep: EndpointId, src: (u8, u8), count: u16, mt: MavMissionType) {
        if mt != MavMissionType::MAV_MISSION_TYPE_MISSION {
            // Fence and rally: we keep none.
            let code = if count == 0 { MavMissionResult::MAV_MISSION_ACCEPTED } else { MavMissionResult::MAV_MISSION_UNSUPPORTED };
            if count > 0 {
                tracing::info!("mission_type {} upload of {count} items from {}/{}: not supported", mt as u8, src.0, src.1);
            }
            self.send_mission_ack(ep, src, code, mt);
            return;
        }
        if let Some(old) = &self.upload {
            tracing::info!("new MISSION_COUNT from {}/{}: upload from {}/{} abandoned", src.0, src.1, old.peer.0, old.peer.1);
        }
        if count == 0 {
            self.upload = None;
            self.sim.autopilot_mut().clear_mission();
            tracing::info!("empty mission uploaded by {}/{}: mission cleared", src.0, src.1);
            self.send_mission_ack(ep, src, MavMissionResult::MAV_MISSION_ACCEPTED, MavMissionType::MAV_MISSION_TYPE_MISSION);
            return;
        }
        tracing::info!("mission upload of {count} items from {}/{}", src.0, src.1);
        self.upload = Some(Upload { ep, peer: src, count, items: Vec::with_capacity(usize::from(count)), last_request: Instant::now(), retries: 0 });
        self.request_item(ep, src, 0);
    }

    fn handle_mission_item(&mut self, ep: EndpointId, src: (u8, u8), frame: &Frame) {
        let is_int = frame.msgid == MISSION_ITEM_INT_DATA::ID;
        let p = frame.payload_padded(38);
        let mt = p[37];
        let seq = u16_at(&p, 28);
        let Some(up) = &self.upload else {
            tracing::info!("mission item {seq} from {}/{} without an upload in progress: ignored", src.0, src.1);
            return;
        };
        if up.peer != src || mt != MavMissionType::MAV_MISSION_TYPE_MISSION as u8 {
            tracing::info!("mission item {seq} (type {mt}) from {}/{} not part of the upload: ignored", src.0, src.1);
            return;
        }
        let expected = up.items.len() as u16;
        if seq != expected {
            tracing::debug!("mission item {seq} out of order (expected {expected}): re-requesting");
            self.request_item(ep, src, expected);
            return;
        }
        let frame_v = p[34];
        let command = u16_at(&p, 30);
        let (x, y) = if is_int {
            (i32_at(&p, 16), i32_at(&p, 20))
        } else {
            let (fx, fy) = (f32_at(&p, 16), f32_at(&p, 20));
            if is_global_frame(frame_v) {
                let Some(x) = deg_to_e7(f64::from(fx)) else {
                    self.fail_upload(ep, src, MavMissionResult::MAV_MISSION_INVALID_PARAM5_X, &format!("mission item {seq}: x (latitude) = {fx} rejected: not a finite latitude"));
                    return;
                };
                let Some(y) = deg_to_e7(f64::from(fy)) else {
                    self.fail_upload(ep, src, MavMissionResult::MAV_MISSION_INVALID_PARAM6_Y, &format!("mission item {seq}: y (longitude) = {fy} rejected: not a finite longitude"));
                    return;
                };
                (x, y)
            } else {
                (if fx.is_finite() { fx as i32 } else { 0 }, if fy.is_finite() { fy as i32 } else { 0 })
            }
        };
        let item = MissionItem {
            seq,
            frame: frame_v,
            command,
            current: p[35] != 0,
            autocontinue: p[36] != 0,
            param1: f32_at(&p, 0),
            param2: f32_at(&p, 4),
            param3: f32_at(&p, 8),
            param4: f32_at(&p, 12),
            x,
            y,
            z: f32_at(&p, 24),
        };
        if let Err(e) = item.validate(&self.sim.autopilot().mission_limits()) {
            let code = MavMissionResult::from_u8(e.field.mission_result()).unwrap_or(MavMissionResult::MAV_MISSION_ERROR);
            self.fail_upload(ep, src, code, &e.to_string());
            return;
        }
        let Some(up) = self.upload.as_mut() else { return };
        up.items.push(item);
        up.retries = 0;
        up.last_request = Instant::now();
        if up.items.len() == usize::from(up.count) {
            let items = std::mem::take(&mut up.items);
            self.upload = None;
            let n = items.len();
            self.sim.autopilot_mut().set_mission(items);
            tracing::info!("mission of {n} items accepted from {}/{}", src.0, src.1);
            self.send_mission_ack(ep, src, MavMissionResult::MAV_MISSION_ACCEPTED, MavMissionType::MAV_MISSION_TYPE_MISSION);
            self.statustext(MavSeverity::MAV_SEVERITY_INFO, &format!("Mission accepted: {n} items"));
        } else {
            let next = up.items.len() as u16;
            self.request_item(ep, src, next);
        }
    }

    fn fail_upload(&mut self, ep: EndpointId, src: (u8, u8), code: MavMissionResult, why: &str) {
        self.upload = None;
        bump(&self.stats.rejected_inputs);
        tracing::warn!("{why}; upload refused (MAV_MISSION_RESULT {}), previous mission kept", code as u8);
        self.send_mission_ack(ep, src, code, MavMissionType::MAV_MISSION_TYPE_MISSION);
        let t: String = why.chars().take(50).collect();
        self.statustext(MavSeverity::MAV_SEVERITY_WARNING, &t);
    }

    fn send_item(&mut self, ep: EndpointId, src: (u8, u8), seq: u16, mt: MavMissionType, int: bool) {
        let mission = mt == MavMissionType::MAV_MISSION_TYPE_MISSION;
        let item = if mission { self.sim.autopilot().mission().get(usize::from(seq)).copied() } else { None };
        let Some(it) = item else {
            tracing::info!("mission request for item {seq} (type {}) from {}/{}: no such item", mt as u8, src.0, src.1);
            let code = if mission { MavMissionResult::MAV_MISSION_INVALID_SEQUENCE } else { MavMissionResult::MAV_MISSION_ERROR };
            self.send_mission_ack(ep, src, code, mt);
            return;
        };
        // Enum fields (frame, command) are patched into the payload so any stored value goes out as is.
        let bytes = if int {
            self.enc.mission_item_int(&it, src)
        } else {
            let (x, y) = if is_global_frame(it.frame) { (it.lat_deg() as f32, it.lon_deg() as f32) } else { (it.x as f32, it.y as f32) };
            let m = MavMessage::MISSION_ITEM(MISSION_ITEM_DATA {
                param1: it.param1,
                param2: it.param2,
                param3: it.param3,
                param4: it.param4,
                x,
                y,
                z: it.z,
                seq: it.seq,
                target_system: src.0,
                target_component: src.1,
                current: u8::from(it.current),
                autocontinue: u8::from(it.autocontinue),
                ..Default::default()
            });
            self.enc.encode_patched(&m, 38, |p| {
                p[30..32].copy_from_slice(&it.command.to_le_bytes());
                p[34] = it.frame;
            })
        };
        self.reply_bytes(ep, bytes);
    }

    fn mission_current(&self) -> MavMessage {
        let ap = self.sim.autopilot();
        let n = ap.mission().len();
        let state = match ap.mission_state() {
            ApMissionState::Unknown => MissionState::MISSION_STATE_UNKNOWN,
            ApMissionState::NoMission => MissionState::MISSION_STATE_NO_MISSION,
            ApMissionState::NotStarted => MissionState::MISSION_STATE_NOT_STARTED,
            ApMissionState::Active => MissionState::MISSION_STATE_ACTIVE,
            ApMissionState::Paused => MissionState::MISSION_STATE_PAUSED,
            ApMissionState::Complete => MissionState::MISSION_STATE_COMPLETE,
        };
        MavMessage::MISSION_CURRENT(MISSION_CURRENT_DATA {
            seq: ap.current_seq(),
            // Home (seq 0) is not counted: on the last item seq == total.
            total: if n == 0 { u16::MAX } else { (n - 1) as u16 },
            mission_state: state,
            mission_mode: if ap.mode() == Mode::Mission { 1 } else { 2 },
            mission_id: 0,
            fence_id: 0,
            rally_points_id: 0,
        })
    }

    // ------------------------------------------------------------------ events and streams

    fn handle_events(&mut self) {
        if self.events.is_empty() {
            return;
        }
        let events = std::mem::take(&mut self.events);
        for e in events {
            match e {
                Event::CurrentItem(seq) => {
                    tracing::debug!("mission: targeting item {seq}");
                    let mc = self.mission_current();
                    self.broadcast(&mc);
                }
                Event::ItemReached(seq) => {
                    tracing::info!("mission item {seq} reached at t = {:.2} s", self.now_us() as f64 * 1e-6);
                    self.broadcast(&MavMessage::MISSION_ITEM_REACHED(MISSION_ITEM_REACHED_DATA { seq }));
                }
                Event::MissionComplete => {
                    self.mission_complete = true;
                    tracing::info!("mission complete at t = {:.2} s", self.now_us() as f64 * 1e-6);
                    self.statustext(MavSeverity::MAV_SEVERITY_INFO, "Mission complete");
                    let mc = self.mission_current();
                    self.broadcast(&mc);
                }
                Event::Status { severity: s, text } => {
                    match s {
                        0..=3 => tracing::error!("{text}"),
                        4 => tracing::warn!("{text}"),
                        5 | 6 => tracing::info!("{text}"),
                        _ => tracing::debug!("{text}"),
                    }
                    // The autopilot speaks MAV_SEVERITY numbers without depending on the dialect.
                    self.statustext(MavSeverity::from_u8(s).unwrap_or(MavSeverity::MAV_SEVERITY_DEBUG), &text);
                }
            }
        }
    }

    fn emit_streams(&mut self) {
        let now = self.now_us();
        let wall = Instant::now();
        // MISSION_CURRENT also on every change.
        let ap = self.sim.autopilot();
        let key = (ap.current_seq(), ap.mission_state(), ap.mission().len());
        if key != self.last_mission_current {
            self.last_mission_current = key;
            let mc = self.mission_current();
            self.broadcast(&mc);
        }
        // Lockstep streams: every tick, to the links a companion was seen on (all links until one is).
        let lockstep = self.lockstep.is_some();
        let companion_links = self.companion_links.clone();
        let wall_cap = self.wall_cap;
        // (msgid, links) in DEFAULT_STREAMS order (the order messages go out in within a tick).
        let mut due: Vec<(u32, BTreeSet<usize>)> = DEFAULT_STREAMS.iter().map(|&(m, _)| (m, BTreeSet::new())).collect();
        let mut mark = |mid: u32, link: usize| {
            if let Some((_, l)) = due.iter_mut().find(|(m, _)| *m == mid) {
                l.insert(link);
            }
        };
        for (link, streams) in self.streams.iter_mut().enumerate() {
            let forced_here = lockstep && (companion_links.is_empty() || companion_links.contains(&link));
            for s in streams.iter_mut() {
                if forced_here && LOCKSTEP_STREAMS.contains(&s.msgid) {
                    mark(s.msgid, link);
                    s.next_us = now + s.interval_us.unwrap_or(s.default_us);
                    continue;
                }
                let Some(iv) = s.interval_us else { continue };
                if now < s.next_us {
                    continue;
                }
                s.next_us = if s.next_us + iv <= now { now + iv } else { s.next_us + iv };
                if let (Some(cap), Some(last)) = (wall_cap, s.last_wall)
                    && wall.duration_since(last) < cap
                {
                    continue;
                }
                s.last_wall = Some(wall);
                mark(s.msgid, link);
            }
        }
        for (mid, links) in due {
            if links.is_empty() {
                continue;
            }
            if let Some(m) = self.build(mid) {
                let bytes = self.enc.encode(&m);
                self.log_out(&bytes);
                let b = Arc::new(bytes);
                for e in self.eps.values().filter(|e| links.contains(&e.link)) {
                    let _ = e.tx.send(b.clone());
                }
            }
        }
    }

    // ------------------------------------------------------------------ message builders

    fn heartbeat(&self) -> MavMessage {
        let ap = self.sim.autopilot();
        let mode = ap.mode();
        let mut base = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | MavModeFlag::MAV_MODE_FLAG_STABILIZE_ENABLED;
        base |= match mode {
            Mode::Manual => MavModeFlag::MAV_MODE_FLAG_MANUAL_INPUT_ENABLED,
            Mode::Hold | Mode::Mission => MavModeFlag::MAV_MODE_FLAG_AUTO_ENABLED | MavModeFlag::MAV_MODE_FLAG_GUIDED_ENABLED,
        };
        if ap.armed() {
            base |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
        }
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: custom_mode(mode),
            mavtype: MavType::MAV_TYPE_SUBMARINE,
            autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
            base_mode: base,
            system_status: if ap.armed() { MavState::MAV_STATE_ACTIVE } else { MavState::MAV_STATE_STANDBY },
            mavlink_version: 3,
        })
    }

    fn autopilot_version(&self) -> MavMessage {
        let caps = MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
            | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MISSION_INT
            | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_COMMAND_INT
            | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MAVLINK2
            | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
            | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST;
        let mut custom = [0u8; 8];
        custom[..7].copy_from_slice(b"auvsitl");
        MavMessage::AUTOPILOT_VERSION(AUTOPILOT_VERSION_DATA {
            capabilities: caps,
            uid: 0x4155_5653_0000_0000 | u64::from(self.sysid),
            flight_sw_version: 0x0001_0000, // 0.1.0, type DEV
            middleware_sw_version: 0,
            os_sw_version: 0,
            board_version: 0,
            vendor_id: 0,
            product_id: 0,
            flight_custom_version: custom,
            middleware_custom_version: [0; 8],
            os_custom_version: [0; 8],
            uid2: [0; 18],
        })
    }

    fn protocol_version(&self) -> MavMessage {
        MavMessage::PROTOCOL_VERSION(PROTOCOL_VERSION_DATA { version: 200, min_version: 100, max_version: 200, ..Default::default() })
    }

    fn home_position(&self) -> MavMessage {
        let h = self.sim.autopilot().home();
        MavMessage::HOME_POSITION(HOME_POSITION_DATA {
            latitude: deg_to_e7(h.lat_deg).unwrap_or(0),
            longitude: deg_to_e7(h.lon_deg).unwrap_or(0),
            altitude: 0,
            x: 0.0,
            y: 0.0,
            z: 0.0,
            q: [1.0, 0.0, 0.0, 0.0],
            approach_x: 0.0,
            approach_y: 0.0,
            approach_z: 0.0,
            time_usec: self.now_us(),
        })
    }

    fn thrust_n(&self) -> f64 {
        self.sim.plant().rpm_to_thrust(self.sim.measurements().shaft_rpm)
    }

    /// The current value of message `mid`, if this vehicle provides it.
    fn build(&self, mid: u32) -> Option<MavMessage> {
        let m = self.sim.measurements();
        let ms = self.now_ms();
        let home = self.sim.autopilot().home();
        let sensors = MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_GYRO
            | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_ACCEL
            | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_MAG
            | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
            | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_GPS
            | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
            | MavSysStatusSensor::MAV_SYS_STATUS_PREARM_CHECK;
        Some(match mid {
            HEARTBEAT_DATA::ID => self.heartbeat(),
            SYS_STATUS_DATA::ID => MavMessage::SYS_STATUS(SYS_STATUS_DATA {
                onboard_control_sensors_present: sensors,
                onboard_control_sensors_enabled: sensors,
                onboard_control_sensors_health: sensors,
                load: 0,
                voltage_battery: 48_000,
                current_battery: -1,
                drop_rate_comm: 0,
                errors_comm: (self.stats.snapshot().crc_errors.min(u64::from(u16::MAX))) as u16,
                errors_count1: 0,
                errors_count2: 0,
                errors_count3: 0,
                errors_count4: 0,
                battery_remaining: 100,
                ..Default::default()
            }),
            SYSTEM_TIME_DATA::ID => MavMessage::SYSTEM_TIME(SYSTEM_TIME_DATA { time_unix_usec: self.epoch_us + self.now_us(), time_boot_ms: ms }),
            ATTITUDE_DATA::ID => MavMessage::ATTITUDE(ATTITUDE_DATA {
                time_boot_ms: ms,
                roll: m.roll_rad as f32,
                pitch: m.pitch_rad as f32,
                yaw: m.yaw_rad as f32,
                rollspeed: m.roll_rate_rps as f32,
                pitchspeed: m.pitch_rate_rps as f32,
                yawspeed: m.yaw_rate_rps as f32,
            }),
            LOCAL_POSITION_NED_DATA::ID => MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
                time_boot_ms: ms,
                x: m.north_m as f32,
                y: m.east_m as f32,
                z: m.depth_m as f32,
                vx: m.vel_north_mps as f32,
                vy: m.vel_east_mps as f32,
                vz: m.vel_down_mps as f32,
            }),
            GLOBAL_POSITION_INT_DATA::ID => {
                let (lat, lon) = home.to_lat_lon(m.north_m, m.east_m);
                let alt_mm = (-m.depth_m * 1000.0).round().clamp(-2e9, 2e9) as i32;
                let cms = |v: f64| (v * 100.0).round().clamp(-32767.0, 32767.0) as i16;
                MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
                    time_boot_ms: ms,
                    lat: deg_to_e7(lat).unwrap_or(0),
                    lon: deg_to_e7(lon).unwrap_or(0),
                    alt: alt_mm,
                    relative_alt: alt_mm,
                    vx: cms(m.vel_north_mps),
                    vy: cms(m.vel_east_mps),
                    vz: cms(m.vel_down_mps),
                    hdg: (m.yaw_rad.to_degrees().rem_euclid(360.0) * 100.0).round().min(35999.0) as u16,
                })
            }
            GPS_RAW_INT_DATA::ID => {
                let (lat, lon) = home.to_lat_lon(m.north_m, m.east_m);
                let gs = m.vel_north_mps.hypot(m.vel_east_mps);
                let cog = m.vel_east_mps.atan2(m.vel_north_mps).to_degrees().rem_euclid(360.0);
                MavMessage::GPS_RAW_INT(GPS_RAW_INT_DATA {
                    time_usec: self.now_us(),
                    lat: deg_to_e7(lat).unwrap_or(0),
                    lon: deg_to_e7(lon).unwrap_or(0),
                    alt: (-m.depth_m * 1000.0).round().clamp(-2e9, 2e9) as i32,
                    eph: 100,
                    epv: 100,
                    vel: (gs * 100.0).round().min(65534.0) as u16,
                    cog: (cog * 100.0).round().min(35999.0) as u16,
                    fix_type: GpsFixType::GPS_FIX_TYPE_3D_FIX,
                    satellites_visible: 10,
                    ..Default::default()
                })
            }
            VFR_HUD_DATA::ID => {
                let gs = m.vel_north_mps.hypot(m.vel_east_mps);
                MavMessage::VFR_HUD(VFR_HUD_DATA {
                    airspeed: gs as f32,
                    groundspeed: gs as f32,
                    alt: (-m.depth_m) as f32,
                    climb: (-m.vel_down_mps) as f32,
                    heading: m.yaw_rad.to_degrees().rem_euclid(360.0).round().min(359.0) as i16,
                    throttle: (self.thrust_n() / SERVO_THRUST_FULL_N * 100.0).round().clamp(0.0, 100.0) as u16,
                })
            }
            SERVO_OUTPUT_RAW_DATA::ID => MavMessage::SERVO_OUTPUT_RAW(SERVO_OUTPUT_RAW_DATA {
                time_usec: self.now_us() as u32,
                servo1_raw: clamp_servo(1500.0 + 500.0 * m.rudder_rad / SERVO_FIN_FULL_RAD),
                servo2_raw: clamp_servo(1500.0 + 500.0 * m.stern_plane_rad / SERVO_FIN_FULL_RAD),
                servo3_raw: clamp_servo(1000.0 + 1000.0 * self.thrust_n() / SERVO_THRUST_FULL_N),
                servo4_raw: clamp_servo(1000.0 + m.shaft_rpm / 5.0),
                ..Default::default()
            }),
            SCALED_PRESSURE_DATA::ID => MavMessage::SCALED_PRESSURE(SCALED_PRESSURE_DATA {
                time_boot_ms: ms,
                press_abs: m.pressure_hpa as f32,
                press_diff: 0.0,
                temperature: 1000,
                temperature_press_diff: 0,
            }),
            EXTENDED_SYS_STATE_DATA::ID => MavMessage::EXTENDED_SYS_STATE(EXTENDED_SYS_STATE_DATA {
                vtol_state: MavVtolState::MAV_VTOL_STATE_UNDEFINED,
                landed_state: if self.sim.autopilot().armed() { MavLandedState::MAV_LANDED_STATE_IN_AIR } else { MavLandedState::MAV_LANDED_STATE_ON_GROUND },
            }),
            MISSION_CURRENT_DATA::ID => self.mission_current(),
            HOME_POSITION_DATA::ID => self.home_position(),
            AUTOPILOT_VERSION_DATA::ID => self.autopilot_version(),
            PROTOCOL_VERSION_DATA::ID => self.protocol_version(),
            _ => return None,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mode_tables() {
        assert_eq!(mode_from_main_sub(4, 4), Some(Mode::Mission));
        assert_eq!(mode_from_main_sub(3, 0), Some(Mode::Mission));
        assert_eq!(mode_from_main_sub(4, 3), Some(Mode::Hold));
        assert_eq!(mode_from_main_sub(1, 0), Some(Mode::Manual));
        assert_eq!(mode_from_main_sub(19, 0), Some(Mode::Manual));
        assert_eq!(mode_from_main_sub(6, 0), None);
        assert_eq!(custom_mode(Mode::Mission), 67_371_008);
        assert_eq!(custom_mode(Mode::Hold), 50_593_792);
        assert_eq!(mode_from_base(MavModeFlag::from_bits_retain(29)), Some(Mode::Mission));
    }
}
