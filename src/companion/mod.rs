//! `auvspeed run`: the companion process. Telemetry from the vehicle → observer (eq. 9–11) →
//! speed controller (eq. 13–27) → thrust setpoint back to the vehicle, over MAVLink.
//!
//! | file | what |
//! |---|---|
//! | [`core`] | the I/O-free state machine: filtering by (sysid, compid 1), y and τ from ATTITUDE / LOCAL_POSITION_NED / SERVO_OUTPUT_RAW, dt from the vehicle's clock, observer and speed steps, setpoints, NAMED_VALUE_FLOAT, parameter protocol, heartbeat, interval requests, staleness |
//! | [`telemetry`] | NED → body rotation, SERVO_OUTPUT_RAW scaling |
//! | [`estimator`] | `--observer ts \| ts-pole-shift \| luenberger \| passthrough` |
//! | this file | [`RunArgs`], [`spawn`] / [`CompanionHandle`] (in-process, for tests and the demo), [`run`] (the CLI), the connection loop with reconnection |
//!
//! Identity (docs/mavlink.md §6): the vehicle's sysid (`--sysid`, or learned from the first
//! autopilot heartbeat; 1 until then), compid 191 (MAV_COMP_ID_ONBOARD_COMPUTER), HEARTBEAT at 1 Hz
//! with type ONBOARD_CONTROLLER, autopilot INVALID, base_mode 0, custom_mode 0, state ACTIVE, so
//! pymavlink and MAVSDK keep the vehicle (compid 1) as their target and mode source.
//!
//! Connection loop: open the link ([`crate::link::Link`]); on TCP/serial EOF or I/O error, or a
//! failed open, wait with exponential backoff (250 ms → 8 s, reset after a link that delivered
//! frames) and reopen; meanwhile the core's wall-clock housekeeping goes on (staleness after
//! `SPD_NAV_TMO_S`, with or without a link), what it would send dropped. UDP links are opened once (their receive never fails), and a UDP link that
//! cannot be opened stops the companion with the error naming the address: a port in use or an
//! address not on this machine does not come right by retrying, where a serial device plugged in
//! late or a vehicle's TCP port that comes up later does.

pub mod core;
pub mod estimator;
pub mod telemetry;

use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use mavlink::dialects::common::MavMessage;
use tokio::sync::{mpsc, oneshot};

use crate::link::{Backoff, ConnectUrl, Inbound, Link, LinkError, SharedTlog, create_tlog, load_signing_key};
use crate::speed::StrategyKind;

pub use self::core::{COMPANION_COMPID, CompanionStats, ControlSnapshot, Core, CoreConfig, LinkState, OutputMode};
pub use estimator::{EstimatorError, ObserverKind, ObserverOptions, build_observer, build_observer_with};

/// Errors that stop the companion (at start-up; a running companion survives link loss).
#[derive(Debug, thiserror::Error)]
pub enum CompanionError {
    #[error(transparent)]
    Link(#[from] LinkError),
    #[error("parameters: {0}")]
    Params(#[from] auv_mavlink::ParmError),
    #[error("observer: {0}")]
    Observer(#[from] estimator::EstimatorError),
    #[error("speed controller: {0}")]
    Speed(#[from] crate::speed::SpeedError),
    #[error("companion task ended unexpectedly: {0}")]
    Task(#[from] tokio::task::JoinError),
}

/// `auvspeed run` options (the `run` subcommand of `src/main.rs`).
#[derive(Debug, Clone, clap::Args)]
pub struct RunArgs {
    /// MAVLink connection: udpin:HOST:PORT, udpout:HOST:PORT, tcpout:HOST:PORT, serial:PATH:BAUD.
    /// With auv-sitl's defaults: udpout:127.0.0.1:14580. udpout/tcpout need a port other than 0; a
    /// udpin/udpout socket that cannot be opened (port in use) stops the start, while tcpout and
    /// serial are retried with backoff (a vehicle or a device that comes up later).
    #[arg(long, value_name = "URL")]
    pub connect: String,
    /// Speed strategy: the paper's switching law, or one of its two baselines.
    #[arg(long, value_enum, default_value_t = StrategyKind::Switching)]
    pub strategy: StrategyKind,
    /// How the thrust reaches the vehicle.
    #[arg(long, value_enum, default_value_t = OutputMode::Thrust)]
    pub output: OutputMode,
    /// Parameter file (ArduPilot .parm: NAME VALUE). Without it the table defaults apply.
    #[arg(long, value_name = "FILE")]
    pub params: Option<PathBuf>,
    /// The vehicle's MAVLink system id (default: learned from its first heartbeat, 1 until then).
    #[arg(long, value_parser = clap::value_parser!(u8).range(1..=255))]
    pub sysid: Option<u8>,
    /// MAVLink 2 signing key file: 32 raw bytes or 64 hex digits.
    #[arg(long, value_name = "FILE")]
    pub signing_key: Option<PathBuf>,
    /// Record both directions as a MAVProxy-compatible .tlog.
    #[arg(long, value_name = "PATH")]
    pub tlog: Option<PathBuf>,
    /// Bound on the .tlog's size [MiB]: past it recording stops, with a warning in the log.
    #[arg(long, value_name = "MiB", default_value_t = auv_mavlink::tlog::DEFAULT_MAX_BYTES >> 20, value_parser = clap::value_parser!(u64).range(1..=1 << 30))]
    pub tlog_max_mb: u64,
    /// Answer every ATTITUDE at once (auv-sitl --lockstep).
    #[arg(long)]
    pub lockstep: bool,
    /// State estimator.
    #[arg(long, value_enum, default_value_t = ObserverKind::Ts)]
    pub observer: ObserverKind,
    /// Vehicle coefficient file (the observer's model).
    #[arg(long, default_value = "params/vehicles/nps_auv.toml", value_name = "PATH")]
    pub vehicle: PathBuf,
    /// LMI observer gains (from `auvspeed design`).
    #[arg(long, default_value = "params/observer_gains.toml", value_name = "PATH")]
    pub gains: PathBuf,
}

/// Everything [`spawn`] needs, already parsed.
#[derive(Debug, Clone)]
pub struct CompanionConfig {
    pub url: ConnectUrl,
    pub core: CoreConfig,
    pub params: Option<PathBuf>,
    pub signing_key: Option<[u8; 32]>,
    pub tlog: Option<PathBuf>,
    /// Bound on the .tlog's size [bytes].
    pub tlog_max_bytes: u64,
    pub observer: ObserverKind,
    /// The T-S observer's switches outside the parameter table (default: none).
    pub observer_options: ObserverOptions,
    pub vehicle: PathBuf,
    pub gains: PathBuf,
    /// Wall-clock housekeeping period (heartbeat, staleness, interval checks).
    pub timer: Duration,
}

impl CompanionConfig {
    /// Defaults for an in-process companion on `url`: switching strategy, thrust output, table
    /// defaults, the `ts-pole-shift` observer (no gains file needed), not lockstep.
    pub fn new(url: ConnectUrl) -> Self {
        Self {
            url,
            core: CoreConfig { sysid: None, strategy: StrategyKind::Switching, output: OutputMode::Thrust, lockstep: false },
            params: None,
            signing_key: None,
            tlog: None,
            tlog_max_bytes: auv_mavlink::tlog::DEFAULT_MAX_BYTES,
            observer: ObserverKind::TsPoleShift,
            observer_options: ObserverOptions::default(),
            vehicle: PathBuf::from("params/vehicles/nps_auv.toml"),
            gains: PathBuf::from("params/observer_gains.toml"),
            timer: Duration::from_millis(50),
        }
    }
}

impl RunArgs {
    pub fn to_config(&self) -> Result<CompanionConfig, CompanionError> {
        let url: ConnectUrl = crate::link::parse_connect_url(&self.connect)?;
        let signing_key = match &self.signing_key {
            Some(p) => Some(load_signing_key(p)?),
            None => None,
        };
        let mut c = CompanionConfig::new(url);
        c.core = CoreConfig { sysid: self.sysid, strategy: self.strategy, output: self.output, lockstep: self.lockstep };
        c.params = self.params.clone();
        c.signing_key = signing_key;
        c.tlog = self.tlog.clone();
        c.tlog_max_bytes = self.tlog_max_mb << 20;
        c.observer = self.observer;
        c.vehicle = self.vehicle.clone();
        c.gains = self.gains.clone();
        Ok(c)
    }
}

/// A running in-process companion.
pub struct CompanionHandle {
    stop: Option<oneshot::Sender<()>>,
    task: tokio::task::JoinHandle<Result<(), CompanionError>>,
    shared: Arc<Mutex<Shared>>,
}

/// What the task publishes for the handle.
#[derive(Debug, Clone, Copy, Default)]
pub struct Shared {
    pub stats: CompanionStats,
    pub last: Option<ControlSnapshot>,
    pub state: Option<LinkState>,
}

impl CompanionHandle {
    pub fn stats(&self) -> CompanionStats {
        self.shared.lock().map(|s| s.stats).unwrap_or_default()
    }
    pub fn snapshot(&self) -> Shared {
        self.shared.lock().map(|s| *s).unwrap_or_default()
    }
    /// Stop cleanly and wait.
    pub async fn shutdown(mut self) -> Result<(), CompanionError> {
        if let Some(s) = self.stop.take() {
            let _ = s.send(());
        }
        match (&mut self.task).await {
            Ok(r) => r,
            Err(e) => Err(CompanionError::Task(e)),
        }
    }
    /// Kill at once (a companion crash, for the fallback test): nothing more is sent.
    pub fn kill(self) {
        self.task.abort();
    }
}

/// Builds the parameter set, observer and controller (errors here stop the start) and starts the
/// companion on the current tokio runtime.
pub async fn spawn(cfg: CompanionConfig) -> Result<CompanionHandle, CompanionError> {
    let mut set = crate::params::defaults();
    if let Some(p) = &cfg.params {
        let n = set.load_parm_file(p)?;
        tracing::info!("{}: {n} parameters loaded", p.display());
    }
    let core = build_core(&cfg, set)?;
    spawn_core(cfg, core)
}

/// The companion's state machine for `cfg` with the parameters `set` (`cfg.params` is not read):
/// the observer, and the switching law's A_0 from the observer model's linearisation at SPD_CRUISE
/// (eq. 1–2). What [`spawn`] runs, and what an in-process driver steps directly.
pub fn build_core(cfg: &CompanionConfig, set: auv_mavlink::ParamSet) -> Result<Core, CompanionError> {
    let observer = build_observer_with(cfg.observer, &set, &cfg.vehicle, &cfg.gains, &cfg.observer_options)?;
    let mut core = Core::new(cfg.core.clone(), set, observer)?;
    match estimator::load_model(&cfg.vehicle) {
        Ok(model) => {
            let u0 = crate::params::get_decimal(core.params(), crate::params::P::SPD_CRUISE);
            let a0 = crate::speed::switching::closed_loop_from_model(&model, &crate::speed::LinearPlant::default(), u0);
            let bound = match vehicle_file::VehicleFile::load(&cfg.vehicle) {
                Ok(vf) => self::core::physical_bound_mps(&vf, model.dimensional().x_uu),
                Err(_) => self::core::DEFAULT_BOUND_MPS,
            };
            core = core.with_speed_closed_loop(a0)?.with_current_model(model).with_velocity_bound(bound);
        }
        Err(e) => tracing::warn!("switching law: observer model unavailable ({e}); A_0 of the default LinearPlant"),
    }
    Ok(core)
}

/// Starts `core` on `cfg`'s link on the current tokio runtime.
pub fn spawn_core(cfg: CompanionConfig, core: Core) -> Result<CompanionHandle, CompanionError> {
    let tlog = match &cfg.tlog {
        Some(p) => Some(create_tlog(p, cfg.tlog_max_bytes)?),
        None => None,
    };
    let shared = Arc::new(Mutex::new(Shared::default()));
    let (stop_tx, stop_rx) = oneshot::channel();
    let task = tokio::spawn(connection_loop(cfg, core, tlog, stop_rx, shared.clone()));
    Ok(CompanionHandle { stop: Some(stop_tx), task, shared })
}

/// Each line of `text` indented by two spaces.
fn indent(text: &str) -> String {
    text.lines().map(|l| format!("  {l}")).collect::<Vec<_>>().join("\n")
}

/// `auvspeed run`: until Ctrl-C; prints the counters ([`CompanionStats`]'s `Display`) when it stops.
pub async fn run(args: RunArgs) -> Result<(), CompanionError> {
    let cfg = args.to_config()?;
    tracing::info!(
        "auvspeed run: {} ({:?} strategy, {:?} output, {:?} observer)",
        cfg.url,
        cfg.core.strategy,
        cfg.core.output,
        cfg.observer
    );
    let mut handle = spawn(cfg).await?;
    // the companion's task may end on its own (a UDP link that cannot be opened): exit with its error
    tokio::select! {
        _ = tokio::signal::ctrl_c() => tracing::info!("Ctrl-C: stopping"),
        ended = &mut handle.task => {
            return match ended {
                Ok(r) => r,
                Err(e) => Err(CompanionError::Task(e)),
            };
        }
    }
    let stats = handle.stats();
    let r = handle.shutdown().await;
    tracing::debug!("stopped: {stats:?}");
    eprintln!("auvspeed run: stopped\n{}", indent(&stats.to_string()));
    r
}

fn publish(shared: &Arc<Mutex<Shared>>, core: &Core) {
    if let Ok(mut s) = shared.lock() {
        s.stats = core.stats();
        s.last = core.last_control();
        s.state = Some(core.state());
    }
}

async fn connection_loop(
    cfg: CompanionConfig,
    core: Core,
    tlog: Option<SharedTlog>,
    stop: oneshot::Receiver<()>,
    shared: Arc<Mutex<Shared>>,
) -> Result<(), CompanionError> {
    let r = connection_loop_inner(cfg, core, tlog.clone(), stop, shared).await;
    if let Some(t) = &tlog
        && let Ok(mut w) = t.lock()
        && let Err(e) = w.flush()
    {
        tracing::warn!("tlog flush: {e}");
    }
    r
}

async fn connection_loop_inner(
    cfg: CompanionConfig,
    mut core: Core,
    tlog: Option<SharedTlog>,
    mut stop: oneshot::Receiver<()>,
    shared: Arc<Mutex<Shared>>,
) -> Result<(), CompanionError> {
    let mut backoff = Backoff::default();
    let mut out = Vec::with_capacity(32);
    let mut last_open_error: Option<String> = None;
    loop {
        let (tx, mut rx) = mpsc::channel(1024);
        let opened = Link::open(&cfg.url, core.sysid(), COMPANION_COMPID, cfg.signing_key, tlog.clone(), tx).await;
        let mut link = match opened {
            Ok(l) => {
                tracing::info!("link {} open", cfg.url);
                last_open_error = None;
                l
            }
            Err(e) if !cfg.url.is_stream() => {
                tracing::error!("{e}: not retried (a UDP link is opened once)");
                return Err(e.into());
            }
            Err(e) => {
                let msg = e.to_string();
                if last_open_error.as_deref() != Some(msg.as_str()) {
                    tracing::warn!("{msg}; retrying with backoff");
                    last_open_error = Some(msg);
                }
                core.stats_mut().reconnects += 1;
                publish(&shared, &core);
                let d = backoff.next_delay();
                if idle(&mut core, &shared, d, cfg.timer, &mut stop).await {
                    return Ok(());
                }
                continue;
            }
        };
        let mut ticker = tokio::time::interval(cfg.timer);
        ticker.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        core.on_link_up(Instant::now(), &mut out);
        let mut got_frames = false;
        // the udpin peer's liveness: its socket reads that peer's datagrams only
        let mut last_rx = Instant::now();
        let lost = loop {
            if !out.is_empty() {
                link.set_sysid(core.sysid());
                let mut send_failed = None;
                for m in out.drain(..) {
                    if let Err(e) = link.send(&m).await {
                        if cfg.url.is_stream() {
                            send_failed = Some(e.to_string());
                            break;
                        }
                        // UDP: ICMP unreachable and full buffers are not fatal
                        tracing::trace!("send: {e}");
                    }
                }
                if let Some(e) = send_failed {
                    break Some(e);
                }
            }
            tokio::select! {
                biased;
                _ = &mut stop => return Ok(()),
                item = rx.recv() => match item {
                    Some(Inbound::Frame { header, msg }) => {
                        got_frames = true;
                        last_rx = Instant::now();
                        core.on_frame(&header, &msg, Instant::now(), &mut out);
                        publish(&shared, &core);
                    }
                    Some(Inbound::Undecodable { msg_id, sysid, compid, reason, payload }) => {
                        undecodable(&mut core, msg_id, sysid, compid, &reason);
                        let from = (u8::try_from(sysid).unwrap_or(0), compid);
                        if core.on_undecodable(msg_id, from, &payload, &mut out) {
                            publish(&shared, &core);
                        }
                    }
                    Some(Inbound::Lost(e)) => break Some(e),
                    None => break Some("receive task ended".to_string()),
                },
                _ = ticker.tick() => {
                    let now = Instant::now();
                    core.on_timer(now, &mut out);
                    publish(&shared, &core);
                    if got_frames && matches!(cfg.url, ConnectUrl::UdpIn(_)) && now.duration_since(last_rx) > crate::link::UDPIN_PEER_TIMEOUT {
                        break Some(format!("udpin peer silent for {:?}: learning the vehicle's address again", crate::link::UDPIN_PEER_TIMEOUT));
                    }
                    if !link.is_receiving() && rx.is_empty() {
                        break Some("receive task ended".to_string());
                    }
                }
            }
        };
        // flush what is queued for a dead link: nothing to do, drop it
        out.clear();
        if let Some(e) = lost {
            tracing::warn!("link {} lost: {e}; reconnecting with backoff", cfg.url);
        }
        core.stats_mut().link_losses += 1;
        publish(&shared, &core);
        drop(link);
        if got_frames {
            backoff.reset();
        }
        let d = backoff.next_delay();
        if idle(&mut core, &shared, d, cfg.timer, &mut stop).await {
            return Ok(());
        }
        core.stats_mut().reconnects += 1;
    }
}

/// Waits out a reconnection backoff of `d` with no link (true: stopped meanwhile). The core's
/// wall-clock housekeeping goes on every `every`, so the vehicle goes stale after `SPD_NAV_TMO_S`
/// whether or not a link is open (else a TCP vehicle that died would stay `Commanding` until a
/// reconnection succeeded); what it would send has nowhere to go, is dropped and not counted as sent.
async fn idle(core: &mut Core, shared: &Arc<Mutex<Shared>>, d: Duration, every: Duration, stop: &mut oneshot::Receiver<()>) -> bool {
    let end = tokio::time::Instant::now() + d;
    let mut out = Vec::new();
    loop {
        core.on_timer(Instant::now(), &mut out);
        for m in out.drain(..) {
            let s = core.stats_mut();
            match m {
                MavMessage::HEARTBEAT(_) => s.heartbeats_sent = s.heartbeats_sent.saturating_sub(1),
                MavMessage::COMMAND_LONG(_) => s.interval_requests = s.interval_requests.saturating_sub(1),
                _ => {}
            }
        }
        publish(shared, core);
        let now = tokio::time::Instant::now();
        if now >= end {
            return false;
        }
        tokio::select! {
            _ = &mut *stop => return true,
            _ = tokio::time::sleep((end - now).min(every.max(Duration::from_millis(1)))) => {}
        }
    }
}

fn undecodable(core: &mut Core, msg_id: u32, sysid: u32, compid: u8, reason: &str) {
    let s = core.stats_mut();
    s.undecodable += 1;
    if s.undecodable <= 5 || s.undecodable.is_multiple_of(100) {
        tracing::warn!("frame id {msg_id} from {sysid}/{compid} does not decode: {reason} (undecodable so far: {})", s.undecodable);
    }
}
