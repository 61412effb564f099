//! The vehicle core: one OS thread that owns the [`Sim`] and all MAVLink state, and its main loop:
//! pacing (real time × `--speedup N`, `--speedup max`, `--lockstep`), the heartbeat on wall time,
//! the Sim's events. The protocols are `impl Core` blocks of their own, one concern a file, the way
//! PX4's mavlink module is split (§N below is `docs/mavlink.md`; the contracts are in [`super`]):
//!
//! | file | concern |
//! |---|---|
//! | `router.rs` | inbound frames: signing check, route learning, forwarding, local dispatch (§13) |
//! | `rejects.rs` | refused inputs and frames: counted, logged, told as STATUSTEXT (§11, §12) |
//! | `send.rs` | frames out: encode, tlog, fan-out; STATUSTEXT chunks and per-link rate limit |
//! | `commands.rs` | the command microservice: COMMAND_LONG / COMMAND_INT → COMMAND_ACK |
//! | `modes.rs` | custom_mode encoding, SET_MODE / DO_SET_MODE decoding, arm and mode changes (§7) |
//! | `mission_proto.rs` | the mission microservice (§9) |
//! | `params_proto.rs` | the vehicle's use of the shared parameter microservice (§8) |
//! | `setpoints.rs` | SET_ATTITUDE_TARGET and MANUAL_CONTROL as speed setpoints (§11) |
//! | `aiding.rs` | ODOMETRY from the companion: an aiding velocity for the dead reckoning (§10.2) |
//! | `streams.rs` | telemetry streams, per-link message intervals (§10) |
//! | `lockstep.rs` | the lockstep protocol (§11) |
//! | `messages.rs` | message builders: HEARTBEAT, SYS_STATUS, ATTITUDE, ... (§6, §10) |
//! | `stats.rs` | the link counters ([`super::LinkStats`]); frames are scanned, built and signed by `auv_mavlink::frame` and `auv_mavlink::signing` |

use std::collections::VecDeque;
use std::ops::RangeInclusive;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{RecvTimeoutError, TryRecvError};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use mavlink::dialects::common::{MISSION_ITEM_REACHED_DATA, MavMessage, MavSeverity};
use num_traits::FromPrimitive;

use super::inbound::InboundRx;
use super::link::Inbound;
use super::lockstep::Lockstep;
use super::mission_proto::MissionProto;
use super::rejects::RejectLog;
use super::router::Router;
use super::send::TextOut;
use super::stats::LinkStats;
use super::streams::Streams;
use super::tlog::Tlog;
use super::{Pace, RunSummary, VehicleConfig, VehicleError};
use crate::autopilot::{Event, Mode};
use crate::mission::MissionItem;
use crate::sim::Sim;
use auv_mavlink::frame::Encoder;
use auv_mavlink::signing::{Signer, Verifier};

/// MAV_COMP_ID_AUTOPILOT1.
pub(super) const COMPID: u8 = 1;
/// Companion computers (MAV_COMP_ID_ONBOARD_COMPUTER..4).
pub(super) const COMPANION_COMPIDS: RangeInclusive<u8> = 191..=194;

/// Who is this vehicle's companion, the one rule of every path that trusts it (issue 25 §0):
/// a companion component ([`COMPANION_COMPIDS`]) **of this vehicle's own system** `sysid`. Speed
/// setpoints (SET_ATTITUDE_TARGET, MANUAL_CONTROL, DO_CHANGE_SPEED as COMMAND_LONG or COMMAND_INT),
/// the lockstep release they carry, the aiding ODOMETRY, the companion's hold on a stream rate and
/// the links that get the lockstep streams all ask this and nothing else (compid 191 of system 2
/// took the speed by DO_CHANGE_SPEED, the command path checking the compid alone).
pub(super) fn is_companion(sysid: u8, src: (u8, u8)) -> bool {
    src.0 == sysid && COMPANION_COMPIDS.contains(&src.1)
}

pub(crate) fn run_thread(
    cfg: VehicleConfig,
    rx: InboundRx,
    stats: Arc<LinkStats>,
    stop: Arc<AtomicBool>,
    ready: tokio::sync::oneshot::Sender<Result<(), VehicleError>>,
    done: tokio::sync::oneshot::Sender<RunSummary>,
) {
    let links = cfg.links.len();
    let mut core = match Core::new(cfg, links, rx, stats, stop) {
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

pub(super) struct Core {
    pub(super) sysid: u8,
    pub(super) sim: Sim,
    pub(super) enc: Encoder,
    /// Frames of the DVL's component, compid 158 (`dvl_out.rs`): its own sequence numbers.
    pub(super) dvl_enc: Encoder,
    /// `--speedup max`: the least wall time between two DVL pings on a link outside lockstep.
    pub(super) dvl_wall_cap: Option<Duration>,
    pub(super) dvl_last_wall: std::collections::BTreeMap<usize, Instant>,
    /// The DVL's wall-time cap on each ground link, at its ping rate (issue 25 §10).
    pub(super) dvl_ground: std::collections::BTreeMap<usize, super::streams::WallBucket>,
    pub(super) stats: Arc<LinkStats>,
    pub(super) rx: InboundRx,
    /// Inbound messages from the core's own thread ([`super::MemoryVehicle`]), handled before `rx`.
    pub(super) inbox: VecDeque<Inbound>,
    /// The frame being sent (encoded once per message, reused).
    pub(super) out_buf: Vec<u8>,
    /// Lockstep: a tick's frames to the companion links as one write (`send.rs`).
    pub(super) cork: super::send::Cork,
    pub(super) stop: Arc<AtomicBool>,
    pub(super) router: Router,
    /// `None`: no signing key, nothing checked.
    pub(super) verifier: Option<Verifier>,
    pub(super) rejects: RejectLog,
    /// What the aiding path (`aiding.rs`) has told already.
    pub(super) aiding: super::aiding::AidingLog,
    pub(super) texts: TextOut,
    pub(super) streams: Streams,
    pub(super) mission: MissionProto,
    pub(super) lockstep: Lockstep,
    /// The link of the command being handled (for per-link SET/GET_MESSAGE_INTERVAL).
    pub(super) cmd_link: Option<usize>,
    pub(super) tlog: Option<Tlog>,
    pub(super) events: Vec<Event>,
    pub(super) next_heartbeat: Instant,
    started: Instant,
    /// Unix time at start [µs]: SYSTEM_TIME is this plus simulated time.
    pub(super) epoch_us: u64,
    pub(super) pace: Pace,
    period_us: u64,
    pub(super) mission_complete: bool,
    exit_on_complete: bool,
    duration_us: Option<u64>,
    /// (mode, armed) as last announced.
    pub(super) last_state: (Mode, bool),
    start_mission: bool,
    initial_mission: Option<Vec<MissionItem>>,
    /// `--speedup max` without `--lockstep` on a vehicle thread: tell the first companion setpoint
    /// (then false: once a run). [`super::MemoryVehicle`] clears it, its caller being the clock.
    pub(super) warn_unpaced: bool,
}

impl Core {
    /// A vehicle with `links` links (stream intervals are per link) reading `rx`.
    pub(super) fn new(
        cfg: VehicleConfig,
        links: usize,
        rx: InboundRx,
        stats: Arc<LinkStats>,
        stop: Arc<AtomicBool>,
    ) -> Result<Self, VehicleError> {
        let sim = Sim::new(cfg.sim.clone()).map_err(|e| VehicleError::Sim(e.to_string()))?;
        Self::with_sim(cfg, sim, links, rx, stats, stop)
    }

    /// [`Core::new`] around a [`Sim`] already built from `cfg.sim`.
    pub(super) fn with_sim(
        cfg: VehicleConfig,
        sim: Sim,
        links: usize,
        rx: InboundRx,
        stats: Arc<LinkStats>,
        stop: Arc<AtomicBool>,
    ) -> Result<Self, VehicleError> {
        let mut sim = sim;
        sim.autopilot_mut().set_stream_timeout_floor_s(super::stream_timeout_floor_s(cfg.pace, cfg.lockstep.is_some()));
        let physics_hz = cfg.sim.physics_hz.max(1);
        // `--mission` that cannot be flown is a start-up error naming the item and field, not a
        // vehicle that runs without its mission and exits 0
        if let Some(items) = &cfg.mission {
            let limits = sim.autopilot().mission_limits();
            if let Some(e) = items.iter().find_map(|it| it.validate(&limits).err()) {
                return Err(VehicleError::Mission(e.to_string()));
            }
        }
        let period_us = (1e6 * f64::from(sim.steps_per_control().max(1)) / f64::from(physics_hz)).round() as u64;
        let epoch_us = SystemTime::now().duration_since(UNIX_EPOCH).map(|d| d.as_micros() as u64).unwrap_or(0);
        let tlog = match &cfg.tlog {
            Some(p) => Some(Tlog::create(p, epoch_us, cfg.tlog_max_bytes).map_err(VehicleError::Tlog)?),
            None => None,
        };
        let wall_cap = cfg.max_stream_wall_hz.filter(|h| h.is_finite() && *h > 0.0).map(|h| Duration::from_secs_f64(1.0 / h));
        let now = Instant::now();
        let duration_us = cfg.duration_s.map(|s| (s * 1e6) as u64);
        let mut enc = Encoder::new(cfg.sysid, COMPID);
        enc.set_signer(cfg.signing.as_ref().map(|s| Signer::new(s.key, s.link_id)));
        let mut dvl_enc = Encoder::new(cfg.sysid, super::dvl_out::DVL_COMPID);
        dvl_enc.set_signer(cfg.signing.as_ref().map(|s| Signer::new(s.key, s.link_id)));
        let verifier = cfg.signing.as_ref().map(|s| Verifier::new(s.key, s.allow_unsigned));
        if let Some(s) = &cfg.signing {
            tracing::info!(
                "MAVLink 2 signing on: frames sent are signed; unsigned frames {}",
                if s.allow_unsigned { "accepted" } else { "rejected" }
            );
        }
        Ok(Core {
            sysid: cfg.sysid,
            sim,
            enc,
            dvl_enc,
            dvl_wall_cap: wall_cap,
            dvl_last_wall: Default::default(),
            dvl_ground: Default::default(),
            stats,
            rx,
            inbox: VecDeque::new(),
            out_buf: Vec::new(),
            cork: Default::default(),
            stop,
            // lockstep: the companion sets the pace, a ground link is capped in wall time (issue 25 §10)
            router: Router::new(cfg.lockstep.is_some() && cfg.ground_wall_caps),
            verifier,
            rejects: RejectLog::default(),
            aiding: Default::default(),
            texts: TextOut::default(),
            streams: Streams::new(links, wall_cap),
            mission: MissionProto::default(),
            lockstep: Lockstep::new(cfg.lockstep, cfg.lockstep_start),
            cmd_link: None,
            tlog,
            events: Vec::new(),
            next_heartbeat: now,
            started: now,
            epoch_us,
            pace: cfg.pace,
            period_us: period_us.max(1),
            mission_complete: false,
            exit_on_complete: cfg.exit_on_complete,
            duration_us,
            last_state: (Mode::Manual, false),
            start_mission: cfg.start_mission,
            warn_unpaced: super::unpaced_companion(&cfg),
            initial_mission: cfg.mission,
        })
    }

    pub(super) fn now_us(&self) -> u64 {
        self.sim.time_us()
    }

    pub(super) fn now_ms(&self) -> u32 {
        (self.sim.time_us() / 1000) as u32
    }

    /// Before the first control period: `--mission`, the initial state, what is queued, the t = 0
    /// heartbeat and streams.
    pub(super) fn begin(&mut self) {
        self.startup();
        let ap = self.sim.autopilot();
        self.last_state = (ap.mode(), ap.armed());
        self.drain();
        self.heartbeat_if_due();
        self.emit_streams();
    }

    /// One control period: housekeeping, the physics steps, the Sim's events, the streams then due.
    /// False when the run is over (`--duration-s`, `--exit-on-complete`).
    pub(super) fn advance(&mut self) -> bool {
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
            return false;
        }
        if self.exit_on_complete && self.mission_complete {
            tracing::info!("mission complete: exiting (--exit-on-complete)");
            return false;
        }
        true
    }

    /// After the last control period: what is still queued, the logs flushed; the summary.
    pub(super) fn end(&mut self) -> RunSummary {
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
            lockstep_timeouts: self.lockstep.timeouts,
            lockstep_resends: self.lockstep.resends,
            lockstep_wall_after_join_s: self.lockstep.joined_at.map(|t| t.elapsed().as_secs_f64()),
            stats: self.stats.snapshot(),
            truth: self.sim.take_truth(),
        }
    }

    pub(super) fn stopped(&self) -> bool {
        self.stop.load(Ordering::SeqCst)
    }

    /// The blocking main loop of the vehicle thread: [`Core::begin`], then per control period the
    /// pacing (a lockstep wait, nothing, or real time) and [`Core::advance`], then [`Core::end`].
    /// [`super::memory`] drives the same steps without blocking ([`Core::poll`]).
    fn run(&mut self) -> RunSummary {
        self.begin();
        let mut sim_origin_us = self.now_us();
        let mut wall_origin = Instant::now();
        let mut lag_warned = false;
        loop {
            if self.stopped() {
                break;
            }
            match (self.lockstep.wait, self.pace) {
                (Some(wait), _) => self.lockstep_wait(wait),
                (None, Pace::Max) => self.drain(),
                (None, Pace::RealTime(factor)) => loop {
                    self.drain();
                    if self.stopped() {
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
            if self.stopped() || !self.advance() {
                break;
            }
        }
        self.end()
    }

    /// `--mission` and `--start-mission`: before the first step, with no network input.
    fn startup(&mut self) {
        if let Some(items) = self.initial_mission.take() {
            // validated in `new`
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

    /// What runs on wall time between control periods: heartbeat, mission upload timeout.
    pub(super) fn housekeeping(&mut self) {
        self.heartbeat_if_due();
        self.flush_texts();
        self.mission_upload_tick();
    }

    /// HEARTBEAT at 1 Hz of wall time, so MAVSDK's connection timeout holds however slow lockstep is.
    pub(super) fn heartbeat_if_due(&mut self) {
        let now = Instant::now();
        if now >= self.next_heartbeat {
            self.next_heartbeat = now + Duration::from_secs(1);
            let hb = self.heartbeat();
            self.broadcast(&hb);
        }
    }

    /// What is queued now: the own thread's inbox, then at most what the links had queued when the
    /// drain began, so that a peer sending as fast as the core handles cannot keep it here (the
    /// simulation, heartbeat and streams go on; the rest waits for the next drain).
    pub(super) fn drain(&mut self) {
        while let Some(m) = self.inbox.pop_front() {
            self.handle_inbound(m);
        }
        for _ in 0..self.rx.pending() {
            match self.rx.try_recv() {
                Ok(m) => self.handle_inbound(m),
                Err(TryRecvError::Empty) | Err(TryRecvError::Disconnected) => break,
            }
        }
    }

    /// The next queued inbound message without waiting: the own thread's first, then the links'.
    pub(super) fn next_inbound(&mut self) -> Option<Inbound> {
        if let Some(m) = self.inbox.pop_front() {
            return Some(m);
        }
        match self.rx.try_recv() {
            Ok(m) => Some(m),
            Err(TryRecvError::Empty) | Err(TryRecvError::Disconnected) => None,
        }
    }

    /// The Sim's events of the last control period: mission progress and the autopilot's texts.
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
}

#[cfg(test)]
impl Core {
    /// A vehicle with `links` links that are never bound, not running: for the protocol unit tests.
    pub(super) fn for_tests(links: usize) -> Core {
        let specs = (0..links).map(|_| super::LinkSpec::UdpOut("127.0.0.1:9".into())).collect();
        let cfg = VehicleConfig::new(specs, crate::sim::SimConfig::default_nps_auv());
        let (_tx, rx) = super::inbound::channel(super::inbound::INBOUND_EP_FRAMES, Arc::default());
        Core::new(cfg, links, rx, Arc::default(), Arc::default()).expect("the test vehicle")
    }
}
