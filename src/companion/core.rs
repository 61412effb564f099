//! The companion's state machine, free of I/O: frames in, frames out, on the vehicle's clock.
//!
//! [`Core::on_frame`] takes every decoded frame and [`Core::on_timer`] is called on a wall-clock
//! ticker; both append the messages to send to `out`. The async runner in [`super`] moves them to
//! and from the [`crate::link::Link`]. Keeping this synchronous makes the control path testable and
//! lets the latency bench time it without the network.
//!
//! Control path (one step per vehicle ATTITUDE, the driver of the lockstep protocol):
//! 1. ATTITUDE from the configured vehicle (sysid, compid 1), every field finite, `time_boot_ms` not
//!    going backwards (else rejected and counted; five jumps back in a row of more than 1 s are read
//!    as a vehicle restart: the time base and the observer are reset, and it is logged).
//! 2. y = [u, v, w, q, r]: the latest LOCAL_POSITION_NED velocity rotated into the body frame with
//!    this ATTITUDE ([`super::telemetry`]), if it is at most `SPD_MEAS_TMO_S` old on vehicle time;
//!    τ from the latest SERVO_OUTPUT_RAW. The vehicle sends ATTITUDE first in a tick, so the velocity
//!    used is the one of the previous tick (one control period, 20 ms at 50 Hz, of measurement lag;
//!    the alternative — waiting for the velocity — would tie the step to the message order).
//! 3. dt = Δ`time_boot_ms` (vehicle time, never the wall clock); the first step after (re)start
//!    uses 1/`SPD_CTRL_HZ`. Observer: update(y, τ, dt) with a fresh velocity, predict(dt) otherwise.
//! 4. Speed controller tick with x̂ and θ from ATTITUDE → thrust, u_com, σ.
//! 5. Setpoint (unless stale): every ATTITUDE in `--lockstep`, else when `1/SPD_SP_HZ` of vehicle
//!    time has passed since the last one, with `time_boot_ms` = this ATTITUDE's (the lockstep
//!    protocol of `sitl/src/vehicle/mod.rs`). NAMED_VALUE_FLOAT at `SPD_NVF_HZ` on vehicle time.
//!
//! Staleness is judged on **wall** time: a vehicle that stops sending also stops its clock, so
//! "no telemetry for `SPD_NAV_TMO_S` of wall time" is the only observable. Then the companion stops
//! commanding (the vehicle's own fallback takes over after its SP_TIMEOUT_S), logs and sends one
//! STATUSTEXT, and says so again when telemetry resumes.

use std::time::{Duration, Instant};

use auv_mavlink::{ParamSet, param_value, serve_param_message};
use mavlink::dialects::common::*;
use mavlink::types::CharArray;
use mavlink::{MavHeader, MessageData};
use nalgebra::{Vector3, Vector5};

use crate::observer::ObserverError;
use crate::params::{self, P};
use crate::speed::{SpeedController, SpeedError, SpeedInput, SpeedOutput, SpeedParams, StrategyKind};

use super::estimator::BoxedObserver;
use super::telemetry;

/// Our component id: MAV_COMP_ID_ONBOARD_COMPUTER.
pub const COMPANION_COMPID: u8 = 191;
/// The autopilot's component id.
pub const AUTOPILOT_COMPID: u8 = 1;

/// The telemetry the control path needs, requested with SET_MESSAGE_INTERVAL at `SPD_CTRL_HZ`.
const STREAMS: [u32; 3] = [ATTITUDE_DATA::ID, LOCAL_POSITION_NED_DATA::ID, SERVO_OUTPUT_RAW_DATA::ID];

/// SET_ATTITUDE_TARGET.type_mask of [`OutputMode::Thrust`]: only thrust_body is meant.
const THRUST_ONLY: AttitudeTargetTypemask = AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
    .union(AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE)
    .union(AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE)
    .union(AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_THRUST_BODY_SET)
    .union(AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE);

/// `--output`: how the thrust reaches the vehicle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum OutputMode {
    /// SET_ATTITUDE_TARGET, type_mask THRUST_BODY_SET | ATTITUDE_IGNORE | the three BODY_*_RATE_IGNORE,
    /// thrust_body[0] = T / SPD_THR_FULL (auv-sitl, close to PX4 UUV offboard).
    #[default]
    Thrust,
    /// MANUAL_CONTROL.x = T / SPD_THR_FULL · 1000 (ArduSub convention; z = 500 neutral).
    ManualControl,
    /// COMMAND_LONG MAV_CMD_DO_CHANGE_SPEED (p1 = 1 ground speed, p2 = u_com, p3 = −1): for
    /// autopilots that close the speed loop themselves.
    Speed,
}

/// Link/telemetry state as seen by the companion.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LinkState {
    /// No vehicle telemetry yet.
    Waiting,
    /// Telemetry fresh: setpoints are sent.
    Commanding,
    /// No telemetry for SPD_NAV_TMO_S of wall time: setpoints stopped.
    Stale,
}

/// Counters (never reset).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct CompanionStats {
    pub frames_in: u64,
    /// Frames from anyone but the configured vehicle autopilot that we did not otherwise serve.
    pub ignored_foreign: u64,
    /// CRC-valid frames whose payload the dialect rejects.
    pub undecodable: u64,
    /// Telemetry samples rejected: non-finite field, time going backwards, bad servo value.
    pub rejected_samples: u64,
    /// ATTITUDE with the same time_boot_ms as the previous one.
    pub duplicate_samples: u64,
    pub control_steps: u64,
    pub observer_updates: u64,
    pub observer_predictions: u64,
    pub observer_errors: u64,
    pub setpoints_sent: u64,
    pub nvf_sent: u64,
    pub heartbeats_sent: u64,
    pub interval_requests: u64,
    pub param_requests: u64,
    pub param_sets_refused: u64,
    pub stale_events: u64,
    pub resumes: u64,
    pub link_losses: u64,
    pub reconnects: u64,
    pub strategy_switches: u64,
}

/// What [`Core`] needs besides the parameters.
#[derive(Debug, Clone)]
pub struct CoreConfig {
    /// The vehicle's sysid; `None`: learned from the first autopilot heartbeat (1 until then).
    pub sysid: Option<u8>,
    pub strategy: StrategyKind,
    pub output: OutputMode,
    pub lockstep: bool,
}

/// The latest output, for tests and the GCS.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlSnapshot {
    pub time_boot_ms: u32,
    pub x_hat: [f64; 5],
    pub out: SpeedOutput,
}

struct Rate {
    count: u32,
    first_ms: Option<u32>,
    last_ms: u32,
}

/// The companion state machine.
pub struct Core {
    cfg: CoreConfig,
    params: ParamSet,
    observer: BoxedObserver,
    speed: SpeedController,
    /// A_0 of the switching law (SI χ coordinates); None: the default LinearPlant's.
    speed_a0: Option<crate::speed::Mat5>,
    sysid: u8,
    sysid_known: bool,
    state: LinkState,
    started: Instant,
    last_vehicle_wall: Option<Instant>,
    last_heartbeat: Option<Instant>,
    last_interval_check: Option<Instant>,
    rates: [Rate; 3],
    last_ctrl_ms: Option<u32>,
    backwards_run: u32,
    lpn: Option<(u32, [f64; 3])>,
    tau: Option<(u32, Vector3<f64>)>,
    last_sp_ms: Option<u32>,
    last_nvf_ms: Option<u32>,
    last: Option<ControlSnapshot>,
    stats: CompanionStats,
    reject_logs: u64,
}

impl Core {
    pub fn new(cfg: CoreConfig, params: ParamSet, observer: BoxedObserver) -> Result<Self, super::CompanionError> {
        let speed = SpeedController::new(SpeedParams::from_set(&params), cfg.strategy)?;
        let rate = || Rate { count: 0, first_ms: None, last_ms: 0 };
        Ok(Self {
            sysid: cfg.sysid.unwrap_or(1),
            sysid_known: cfg.sysid.is_some(),
            cfg,
            params,
            observer,
            speed,
            speed_a0: None,
            state: LinkState::Waiting,
            started: Instant::now(),
            last_vehicle_wall: None,
            last_heartbeat: None,
            last_interval_check: None,
            rates: [rate(), rate(), rate()],
            last_ctrl_ms: None,
            backwards_run: 0,
            lpn: None,
            tau: None,
            last_sp_ms: None,
            last_nvf_ms: None,
            last: None,
            stats: CompanionStats::default(),
            reject_logs: 0,
        })
    }

    /// Rebuilds the speed controller around the closed loop `a0` (the observer model's
    /// linearisation, [`crate::speed::switching::closed_loop_from_model`]); kept for live parameter
    /// changes.
    pub fn with_speed_closed_loop(mut self, a0: crate::speed::Mat5) -> Result<Self, super::CompanionError> {
        self.speed = SpeedController::with_closed_loop(SpeedParams::from_set(&self.params), self.cfg.strategy, &a0)?;
        self.speed_a0 = Some(a0);
        Ok(self)
    }

    fn build_speed(&self, sp: SpeedParams) -> Result<SpeedController, SpeedError> {
        match &self.speed_a0 {
            Some(a0) => SpeedController::with_closed_loop(sp, self.cfg.strategy, a0),
            None => SpeedController::new(sp, self.cfg.strategy),
        }
    }

    /// Our sysid (= the vehicle's).
    pub fn sysid(&self) -> u8 {
        self.sysid
    }
    pub fn stats(&self) -> CompanionStats {
        self.stats
    }
    pub fn stats_mut(&mut self) -> &mut CompanionStats {
        &mut self.stats
    }
    pub fn state(&self) -> LinkState {
        self.state
    }
    pub fn params(&self) -> &ParamSet {
        &self.params
    }
    pub fn last_control(&self) -> Option<ControlSnapshot> {
        self.last
    }
    pub fn observer_name(&self) -> &'static str {
        self.observer.name()
    }

    fn p(&self, p: P) -> f64 {
        params::get(&self.params, p)
    }

    // ------------------------------------------------------------------ timers

    /// A (re)opened link: heartbeat and interval requests at once.
    pub fn on_link_up(&mut self, now: Instant, out: &mut Vec<MavMessage>) {
        self.last_heartbeat = None;
        self.last_interval_check = None;
        self.on_timer(now, out);
    }

    /// Wall-clock housekeeping: 1 Hz heartbeat, staleness, interval (re-)requests.
    pub fn on_timer(&mut self, now: Instant, out: &mut Vec<MavMessage>) {
        if self.last_heartbeat.is_none_or(|t| now.duration_since(t) >= Duration::from_secs(1)) {
            self.last_heartbeat = Some(now);
            self.stats.heartbeats_sent += 1;
            out.push(heartbeat());
        }
        let tmo = Duration::from_secs_f64(self.p(P::SPD_NAV_TMO_S));
        if self.state == LinkState::Commanding && self.last_vehicle_wall.is_some_and(|t| now.duration_since(t) > tmo) {
            self.state = LinkState::Stale;
            self.stats.stale_events += 1;
            let text = format!("auvspeed: no telemetry {:.1} s, setpoints stopped", tmo.as_secs_f64());
            tracing::warn!("vehicle telemetry stale for {:.1} s (wall time): setpoints stopped until it resumes", tmo.as_secs_f64());
            out.push(self.statustext(MavSeverity::MAV_SEVERITY_WARNING, &text));
        }
        let period = Duration::from_secs_f64(self.p(P::SPD_REQ_S));
        if self.last_interval_check.is_none_or(|t| now.duration_since(t) >= period) {
            self.last_interval_check = Some(now);
            self.check_intervals(out);
        }
    }

    fn check_intervals(&mut self, out: &mut Vec<MavMessage>) {
        let hz = self.p(P::SPD_CTRL_HZ);
        for (k, id) in STREAMS.iter().enumerate() {
            let r = &mut self.rates[k];
            let span_s = r.first_ms.map_or(0.0, |f| f64::from(r.last_ms.saturating_sub(f)) * 1e-3);
            let measured = if span_s > 0.0 { f64::from(r.count.saturating_sub(1)) / span_s } else { 0.0 };
            let ok = r.count >= 2 && measured >= 0.7 * hz;
            if !ok {
                self.stats.interval_requests += 1;
                tracing::debug!("requesting message {id} at {hz} Hz (measured {measured:.1} Hz over {span_s:.2} s)");
                out.push(MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
                    param1: *id as f32,
                    param2: (1e6 / hz) as f32,
                    param3: 0.0,
                    param4: 0.0,
                    param5: 0.0,
                    param6: 0.0,
                    param7: 0.0,
                    command: MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
                    target_system: self.sysid,
                    target_component: AUTOPILOT_COMPID,
                    confirmation: 0,
                }));
            }
            *r = Rate { count: 0, first_ms: None, last_ms: 0 };
        }
    }

    fn note_rate(&mut self, id: u32, t_ms: u32) {
        if let Some(k) = STREAMS.iter().position(|s| *s == id) {
            let r = &mut self.rates[k];
            r.count += 1;
            r.first_ms.get_or_insert(t_ms);
            r.last_ms = t_ms;
        }
    }

    // ------------------------------------------------------------------ frames

    /// One decoded frame.
    pub fn on_frame(&mut self, header: &MavHeader, msg: &MavMessage, now: Instant, out: &mut Vec<MavMessage>) {
        self.stats.frames_in += 1;
        // Parameter protocol: anyone may ask (a GCS through the vehicle's router).
        let before = self.params.clone();
        if let Some(reply) = serve_param_message(&mut self.params, (self.sysid, COMPANION_COMPID), msg) {
            self.stats.param_requests += 1;
            let mut values = reply.values;
            if let Some(why) = &reply.refused {
                self.stats.param_sets_refused += u64::from(matches!(msg, MavMessage::PARAM_SET(_)));
                tracing::warn!("from {}/{}: {why}", header.system_id, header.component_id);
            }
            if let Some(i) = reply.changed
                && let Err(why) = self.apply_param_change(i)
            {
                self.params = before;
                self.stats.param_sets_refused += 1;
                tracing::warn!("PARAM_SET {} refused: {why}", self.params.def(i).map_or("?", |d| d.name));
                values = param_value(&self.params, i).into_iter().collect();
            } else if let Some(i) = reply.changed {
                tracing::info!(
                    "parameter {} = {} (set by {}/{})",
                    self.params.def(i).map_or("?", |d| d.name),
                    self.params.value(i),
                    header.system_id,
                    header.component_id
                );
            }
            out.extend(values.into_iter().map(MavMessage::PARAM_VALUE));
            return;
        }
        // MAVLink FTP addressed to us (MAVProxy's `param fetch` with target_component 191 tries
        // `@PARAM/param.pck` first): NAK at once, as auv-sitl does, so it falls back to
        // PARAM_REQUEST_LIST without ~11 s of FTP timeouts.
        if let MavMessage::FILE_TRANSFER_PROTOCOL(d) = msg
            && d.target_system == self.sysid
            && d.target_component == COMPANION_COMPID
        {
            out.push(auv_mavlink::ftp::nak(d, (u8::try_from(header.system_id).unwrap_or(0), header.component_id)));
            return;
        }
        let from_autopilot = header.component_id == AUTOPILOT_COMPID;
        if !self.sysid_known
            && from_autopilot
            && let MavMessage::HEARTBEAT(h) = msg
            && h.autopilot != MavAutopilot::MAV_AUTOPILOT_INVALID
            && let Ok(s) = u8::try_from(header.system_id)
            && s != 0
        {
            self.sysid = s;
            self.sysid_known = true;
            tracing::info!("vehicle sysid {s} learned from its heartbeat");
        }
        if !(from_autopilot && header.system_id == u32::from(self.sysid)) {
            self.stats.ignored_foreign += 1;
            return;
        }
        match msg {
            MavMessage::ATTITUDE(a) => self.on_attitude(a, now, out),
            MavMessage::LOCAL_POSITION_NED(l) => {
                let f = [("vx", l.vx), ("vy", l.vy), ("vz", l.vz)];
                if let Some((name, v)) = f.iter().find(|(_, v)| !v.is_finite()) {
                    self.reject(&format!("LOCAL_POSITION_NED.{name} = {v}"));
                    return;
                }
                if let Some((t, _)) = self.lpn
                    && l.time_boot_ms < t
                {
                    self.reject(&format!("LOCAL_POSITION_NED.time_boot_ms = {} went back from {t}", l.time_boot_ms));
                    return;
                }
                self.note_rate(LOCAL_POSITION_NED_DATA::ID, l.time_boot_ms);
                self.lpn = Some((l.time_boot_ms, [f64::from(l.vx), f64::from(l.vy), f64::from(l.vz)]));
            }
            MavMessage::SERVO_OUTPUT_RAW(s) => match telemetry::servo_to_tau(s.servo1_raw, s.servo2_raw, s.servo3_raw) {
                Ok(tau) => {
                    let t_ms = s.time_usec / 1000;
                    self.note_rate(SERVO_OUTPUT_RAW_DATA::ID, t_ms);
                    self.tau = Some((s.time_usec, tau));
                }
                Err(why) => self.reject(&why.to_string()),
            },
            MavMessage::COMMAND_ACK(a) => {
                tracing::debug!("COMMAND_ACK {:?}: {:?}", a.command, a.result);
            }
            _ => {}
        }
    }

    fn reject(&mut self, why: &str) {
        self.stats.rejected_samples += 1;
        // a clear line naming the field; at 50 Hz only the first few and then every 100th
        if self.reject_logs < 5 || self.stats.rejected_samples.is_multiple_of(100) {
            tracing::warn!("telemetry sample rejected: {why} (rejected so far: {})", self.stats.rejected_samples);
        }
        self.reject_logs += 1;
    }

    /// One control step per vehicle ATTITUDE (module docs, steps 1–5).
    fn on_attitude(&mut self, a: &ATTITUDE_DATA, now: Instant, out: &mut Vec<MavMessage>) {
        let Some(t) = self.accept_attitude(a, out) else { return };
        self.vehicle_heard(now, out);
        let (dt, first) = self.advance_time(t);
        let (y, tau) = self.measurement(a, t);
        let x = self.estimate(y, tau, dt, first);
        let snap = self.control(&x, a, dt);
        self.emit(&snap, out);
    }

    /// Step 1: a finite ATTITUDE whose `time_boot_ms` moved forward, or None. Time going back is
    /// rejected (five jumps of more than 1 s in a row: a vehicle restart, the time base is reset);
    /// a repeated time is counted, and in lockstep answered with the last setpoint again.
    fn accept_attitude(&mut self, a: &ATTITUDE_DATA, out: &mut Vec<MavMessage>) -> Option<u32> {
        let fields = [
            ("roll", a.roll),
            ("pitch", a.pitch),
            ("yaw", a.yaw),
            ("rollspeed", a.rollspeed),
            ("pitchspeed", a.pitchspeed),
            ("yawspeed", a.yawspeed),
        ];
        if let Some((name, v)) = fields.iter().find(|(_, v)| !v.is_finite()) {
            self.reject(&format!("ATTITUDE.{name} = {v}"));
            return None;
        }
        let t = a.time_boot_ms;
        if let Some(prev) = self.last_ctrl_ms {
            if t < prev {
                self.reject(&format!("ATTITUDE.time_boot_ms = {t} went back from {prev}"));
                if prev - t > 1000 {
                    self.backwards_run += 1;
                    if self.backwards_run >= 5 {
                        tracing::warn!("vehicle time restarted ({prev} ms → {t} ms): observer and time base reset");
                        self.restart_time_base();
                    }
                }
                return None;
            }
            if t == prev {
                self.stats.duplicate_samples += 1;
                if self.cfg.lockstep
                    && self.state == LinkState::Commanding
                    && let Some(s) = self.last
                {
                    out.push(self.setpoint(t, &s.out));
                    self.stats.setpoints_sent += 1;
                }
                return None;
            }
        }
        self.backwards_run = 0;
        self.note_rate(ATTITUDE_DATA::ID, t);
        Some(t)
    }

    /// The vehicle is talking (wall time, for staleness): start or resume commanding.
    fn vehicle_heard(&mut self, now: Instant, out: &mut Vec<MavMessage>) {
        self.last_vehicle_wall = Some(now);
        match self.state {
            LinkState::Waiting => {
                tracing::info!(
                    "telemetry from vehicle {}: commanding ({:?} output, {} observer)",
                    self.sysid,
                    self.cfg.output,
                    self.observer.name()
                );
                self.state = LinkState::Commanding;
            }
            LinkState::Stale => {
                self.state = LinkState::Commanding;
                self.stats.resumes += 1;
                tracing::info!("vehicle telemetry resumed: commanding again");
                out.push(self.statustext(MavSeverity::MAV_SEVERITY_NOTICE, "auvspeed: telemetry resumed, commanding"));
                self.restart_time_base();
            }
            LinkState::Commanding => {}
        }
    }

    /// Step 3's dt = Δ`time_boot_ms` (vehicle time; 1/`SPD_CTRL_HZ` on the first step after a
    /// (re)start, which is also returned).
    fn advance_time(&mut self, t: u32) -> (f64, bool) {
        let first = self.last_ctrl_ms.is_none();
        let dt = match self.last_ctrl_ms {
            Some(prev) => f64::from(t - prev) * 1e-3,
            None => 1.0 / self.p(P::SPD_CTRL_HZ),
        };
        self.last_ctrl_ms = Some(t);
        self.stats.control_steps += 1;
        (dt, first)
    }

    /// Step 2: y = [u, v, w, q, r] from the latest velocity rotated with this attitude, and τ from
    /// the latest SERVO_OUTPUT_RAW, each only if at most `SPD_MEAS_TMO_S` old on vehicle time.
    fn measurement(&self, a: &ATTITUDE_DATA, t: u32) -> (Option<Vector5<f64>>, Option<Vector3<f64>>) {
        let meas_tmo_ms = self.p(P::SPD_MEAS_TMO_S) * 1e3;
        let y = self.lpn.filter(|(tl, _)| f64::from(t.abs_diff(*tl)) <= meas_tmo_ms).map(|(_, v)| {
            telemetry::measurement(
                v,
                f64::from(a.roll),
                f64::from(a.pitch),
                f64::from(a.yaw),
                f64::from(a.pitchspeed),
                f64::from(a.yawspeed),
            )
        });
        let tau = self
            .tau
            .filter(|(us, _)| f64::from((t.wrapping_mul(1000)).wrapping_sub(*us) as i32).abs() <= meas_tmo_ms * 1e3)
            .map(|(_, tau)| tau);
        (y, tau)
    }

    /// Step 3: the observer updates with a fresh y (τ, or the last commanded thrust with the fins
    /// neutral if no actuator feedback arrived yet), predicts without one; returns x̂.
    fn estimate(&mut self, y: Option<Vector5<f64>>, tau: Option<Vector3<f64>>, dt: f64, first: bool) -> Vector5<f64> {
        if first && let Some(y) = y {
            self.observer.reset(&y);
        }
        let result = match (y, tau) {
            (Some(y), Some(tau)) => {
                self.stats.observer_updates += 1;
                self.observer.update(&y, &tau, dt).map(|_| ())
            }
            (Some(y), None) => {
                // no actuator feedback yet: use the last thrust we commanded, fins neutral
                let thrust = self.last.map_or(0.0, |s| s.out.thrust_n);
                self.stats.observer_updates += 1;
                self.observer.update(&y, &Vector3::new(thrust, 0.0, 0.0), dt).map(|_| ())
            }
            (None, _) => {
                self.stats.observer_predictions += 1;
                self.observer.predict(dt).map(|_| ())
            }
        };
        if let Err(e) = result {
            self.stats.observer_errors += 1;
            match e {
                ObserverError::EstimateReset { .. } | ObserverError::PredictionReset { .. } => tracing::warn!("observer: {e}"),
                _ => tracing::debug!("observer: {e}"),
            }
        }
        self.observer.estimate().x_hat
    }

    /// Step 4: the speed controller's tick on x̂ and θ from this ATTITUDE; kept as the latest
    /// [`ControlSnapshot`].
    fn control(&mut self, x: &Vector5<f64>, a: &ATTITUDE_DATA, dt: f64) -> ControlSnapshot {
        let t = a.time_boot_ms;
        let input = SpeedInput { u_mps: x[0], v_mps: x[1], w_mps: x[2], q_radps: x[3], r_radps: x[4], theta_rad: f64::from(a.pitch) };
        let o = self.speed.tick(&input, dt);
        if o.switched {
            self.stats.strategy_switches += 1;
            tracing::info!("strategy switch → σ = {} ({:?}) at t = {:.2} s", o.strategy.sigma(), o.strategy, f64::from(t) * 1e-3);
        }
        let snap = ControlSnapshot { time_boot_ms: t, x_hat: [x[0], x[1], x[2], x[3], x[4]], out: o };
        self.last = Some(snap);
        snap
    }

    /// Step 5: the setpoint (while commanding: every ATTITUDE in lockstep, else at `SPD_SP_HZ` on
    /// vehicle time) and the NAMED_VALUE_FLOAT telemetry at `SPD_NVF_HZ`.
    fn emit(&mut self, snap: &ControlSnapshot, out: &mut Vec<MavMessage>) {
        let (t, x, o) = (snap.time_boot_ms, snap.x_hat, &snap.out);
        if self.state == LinkState::Commanding {
            let sp_ms = 1000.0 / self.p(P::SPD_SP_HZ);
            let due = self.cfg.lockstep || self.last_sp_ms.is_none_or(|l| f64::from(t - l) >= sp_ms - 0.5);
            if due {
                self.last_sp_ms = Some(t);
                self.stats.setpoints_sent += 1;
                out.push(self.setpoint(t, o));
            }
        }
        let nvf_hz = self.p(P::SPD_NVF_HZ);
        if nvf_hz > 0.0 && self.last_nvf_ms.is_none_or(|l| f64::from(t - l) >= 1000.0 / nvf_hz - 0.5) {
            self.last_nvf_ms = Some(t);
            self.stats.nvf_sent += 1;
            let named = [
                ("SPD_U", x[0]),
                ("SPD_V", x[1]),
                ("SPD_W", x[2]),
                ("SPD_Q", x[3]),
                ("SPD_R", x[4]),
                ("SPD_SIGMA", f64::from(o.strategy.sigma())),
                ("SPD_UCOM", o.u_com_mps),
                ("SPD_THR", o.thrust_n),
            ];
            for (name, v) in named {
                out.push(MavMessage::NAMED_VALUE_FLOAT(NAMED_VALUE_FLOAT_DATA {
                    time_boot_ms: t,
                    value: v as f32,
                    name: CharArray::from(name),
                }));
            }
        }
    }

    fn restart_time_base(&mut self) {
        self.last_ctrl_ms = None;
        self.last_sp_ms = None;
        self.last_nvf_ms = None;
        self.lpn = None;
        self.tau = None;
        self.backwards_run = 0;
    }

    /// The setpoint message for output `o` answering vehicle time `t`.
    pub fn setpoint(&self, t_ms: u32, o: &SpeedOutput) -> MavMessage {
        let full = self.p(P::SPD_THR_FULL);
        let norm = (o.thrust_n / full).clamp(0.0, 1.0) as f32;
        match self.cfg.output {
            OutputMode::Thrust => MavMessage::SET_ATTITUDE_TARGET(SET_ATTITUDE_TARGET_DATA {
                time_boot_ms: t_ms,
                q: [1.0, 0.0, 0.0, 0.0],
                body_roll_rate: 0.0,
                body_pitch_rate: 0.0,
                body_yaw_rate: 0.0,
                thrust: norm,
                target_system: self.sysid,
                target_component: AUTOPILOT_COMPID,
                type_mask: THRUST_ONLY,
                thrust_body: [norm, 0.0, 0.0],
            }),
            OutputMode::ManualControl => MavMessage::MANUAL_CONTROL(MANUAL_CONTROL_DATA {
                x: (f64::from(norm) * 1000.0).round() as i16,
                y: 0,
                z: 500,
                r: 0,
                target: self.sysid,
                ..Default::default()
            }),
            OutputMode::Speed => MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
                param1: 1.0,
                param2: o.u_com_mps as f32,
                param3: -1.0,
                param4: 0.0,
                param5: 0.0,
                param6: 0.0,
                param7: 0.0,
                command: MavCmd::MAV_CMD_DO_CHANGE_SPEED,
                target_system: self.sysid,
                target_component: AUTOPILOT_COMPID,
                confirmation: 0,
            }),
        }
    }

    /// A single-chunk STATUSTEXT (id 0): our texts are at most 50 characters.
    fn statustext(&self, severity: MavSeverity, text: &str) -> MavMessage {
        let text: String = text.chars().take(50).collect();
        MavMessage::STATUSTEXT(STATUSTEXT_DATA { severity, text: CharArray::from(text.as_str()), id: 0, chunk_seq: 0 })
    }

    /// A PARAM_SET was accepted for `index`: apply it as its table row says. `live` rows take effect
    /// at once (rates and timeouts are read where they are used; a row the speed controller reads
    /// rebuilds it), `start` rows at the next start. Err: the new set is inconsistent and must be
    /// reverted.
    fn apply_param_change(&mut self, index: usize) -> Result<(), SpeedError> {
        let Some(def) = self.params.def(index) else { return Ok(()) };
        if !def.live {
            tracing::info!("{} takes effect at the next start", def.name);
        } else if SpeedParams::reads(index) {
            let sp = SpeedParams::from_set(&self.params);
            self.speed = self.build_speed(sp)?;
        }
        Ok(())
    }

    /// Time since construction, for the runner's logs.
    pub fn uptime(&self, now: Instant) -> Duration {
        now.duration_since(self.started)
    }
}

/// Our HEARTBEAT (docs/mavlink.md §6): ONBOARD_CONTROLLER, autopilot INVALID, base_mode 0.
pub fn heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_ONBOARD_CONTROLLER,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::companion::estimator::PassThrough;

    fn core(output: OutputMode, lockstep: bool) -> Core {
        let cfg = CoreConfig { sysid: Some(1), strategy: StrategyKind::Pid, output, lockstep };
        Core::new(cfg, params::defaults(), Box::new(PassThrough::default())).unwrap()
    }
    fn hdr(sys: u32, comp: u8) -> MavHeader {
        MavHeader { system_id: sys, component_id: comp, sequence: 0 }
    }
    fn att(t: u32, pitch: f32) -> MavMessage {
        MavMessage::ATTITUDE(ATTITUDE_DATA { time_boot_ms: t, roll: 0.0, pitch, yaw: 0.0, rollspeed: 0.0, pitchspeed: 0.0, yawspeed: 0.0 })
    }
    fn lpn(t: u32, vx: f32) -> MavMessage {
        MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA { time_boot_ms: t, x: 0.0, y: 0.0, z: 0.0, vx, vy: 0.0, vz: 0.0 })
    }
    fn setpoints(out: &[MavMessage]) -> Vec<&MavMessage> {
        out.iter()
            .filter(|m| {
                matches!(
                    m,
                    MavMessage::SET_ATTITUDE_TARGET(_)
                        | MavMessage::MANUAL_CONTROL(_)
                        | MavMessage::COMMAND_LONG(COMMAND_LONG_DATA { command: MavCmd::MAV_CMD_DO_CHANGE_SPEED, .. })
                )
            })
            .collect()
    }

    #[test]
    fn heartbeat_identity_and_interval_requests_at_link_up() {
        let mut c = core(OutputMode::Thrust, false);
        let mut out = Vec::new();
        c.on_link_up(Instant::now(), &mut out);
        let hb = out.iter().find_map(|m| if let MavMessage::HEARTBEAT(h) = m { Some(h) } else { None }).unwrap();
        assert_eq!(hb.mavtype, MavType::MAV_TYPE_ONBOARD_CONTROLLER);
        assert_eq!(hb.autopilot, MavAutopilot::MAV_AUTOPILOT_INVALID);
        assert_eq!(hb.base_mode.bits(), 0);
        assert_eq!(hb.custom_mode, 0);
        assert_eq!(hb.system_status, MavState::MAV_STATE_ACTIVE);
        let req: Vec<_> = out
            .iter()
            .filter_map(|m| match m {
                MavMessage::COMMAND_LONG(d) if d.command == MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL => {
                    Some((d.param1 as u32, d.param2, d.target_system, d.target_component))
                }
                _ => None,
            })
            .collect();
        assert_eq!(
            req,
            vec![
                (ATTITUDE_DATA::ID, 20000.0, 1, 1),
                (LOCAL_POSITION_NED_DATA::ID, 20000.0, 1, 1),
                (SERVO_OUTPUT_RAW_DATA::ID, 20000.0, 1, 1)
            ]
        );
        assert_eq!(STREAMS, [30, 32, 36]);
    }

    #[test]
    fn only_the_configured_vehicle_is_used_and_bad_samples_are_rejected() {
        let mut c = core(OutputMode::Thrust, true);
        let now = Instant::now();
        let mut out = Vec::new();
        c.on_frame(&hdr(2, 1), &att(20, 0.0), now, &mut out); // other vehicle
        c.on_frame(&hdr(1, 190), &att(20, 0.0), now, &mut out); // a GCS on our sysid
        assert_eq!(c.stats().ignored_foreign, 2);
        assert!(out.is_empty());
        c.on_frame(&hdr(1, 1), &lpn(20, 2.0), now, &mut out);
        c.on_frame(&hdr(1, 1), &att(20, 0.0), now, &mut out);
        assert_eq!(setpoints(&out).len(), 1);
        c.on_frame(&hdr(1, 1), &att(40, f32::NAN), now, &mut out);
        c.on_frame(&hdr(1, 1), &lpn(40, f32::INFINITY), now, &mut out);
        c.on_frame(&hdr(1, 1), &att(10, 0.0), now, &mut out); // backwards
        assert_eq!(c.stats().rejected_samples, 3);
        assert_eq!(c.stats().control_steps, 1);
        // dt from vehicle time: x̂ = y (pass-through) with u = 2 m/s
        c.on_frame(&hdr(1, 1), &att(60, 0.0), now, &mut out);
        let s = c.last_control().unwrap();
        assert_eq!(s.time_boot_ms, 60);
        assert!((s.x_hat[0] - 2.0).abs() < 1e-6);
    }

    #[test]
    fn setpoint_encodings_and_lockstep_echo_of_time_boot_ms() {
        let now = Instant::now();
        for mode in [OutputMode::Thrust, OutputMode::ManualControl, OutputMode::Speed] {
            let mut c = core(mode, true);
            let mut out = Vec::new();
            c.on_frame(&hdr(1, 1), &lpn(1000, 1.9), now, &mut out);
            c.on_frame(&hdr(1, 1), &att(1000, 0.0), now, &mut out);
            c.on_frame(&hdr(1, 1), &att(1020, 0.0), now, &mut out);
            let thrust = c.last_control().unwrap().out.thrust_n;
            let u_com = c.last_control().unwrap().out.u_com_mps;
            assert!(thrust > 0.0);
            let sp = setpoints(&out);
            assert_eq!(sp.len(), 2, "{mode:?}: one setpoint per ATTITUDE in lockstep");
            match sp[1] {
                MavMessage::SET_ATTITUDE_TARGET(d) => {
                    assert_eq!(d.time_boot_ms, 1020);
                    assert!(d.type_mask.contains(
                        AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_THRUST_BODY_SET
                            | AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE
                    ));
                    assert_eq!(d.type_mask.bits(), 1 | 2 | 4 | 32 | 128, "body rates, attitude ignored; thrust_body set");
                    assert!((f64::from(d.thrust_body[0]) - thrust / 2000.0).abs() < 1e-6);
                    assert_eq!((d.target_system, d.target_component), (1, 1));
                }
                MavMessage::MANUAL_CONTROL(d) => {
                    assert_eq!(d.x, (thrust / 2000.0 * 1000.0).round() as i16);
                    assert_eq!(d.target, 1);
                }
                MavMessage::COMMAND_LONG(d) => {
                    assert_eq!((d.param1, d.param3), (1.0, -1.0));
                    assert!((f64::from(d.param2) - u_com).abs() < 1e-6);
                    assert_eq!((d.target_system, d.target_component), (1, 1));
                }
                other => panic!("{other:?}"),
            }
        }
    }

    #[test]
    fn missing_or_slow_streams_are_requested_again() {
        let mut c = core(OutputMode::Thrust, false);
        let t0 = Instant::now();
        let mut out = Vec::new();
        c.on_link_up(t0, &mut out);
        out.clear();
        for k in 1..=100u32 {
            c.on_frame(&hdr(1, 1), &att(20 * k, 0.0), t0, &mut out); // ATTITUDE at 50 Hz
            if k % 10 == 0 {
                c.on_frame(&hdr(1, 1), &lpn(20 * k, 2.0), t0, &mut out); // LPN at 5 Hz only
            }
        }
        out.clear();
        c.on_timer(t0 + Duration::from_secs(2), &mut out);
        let mut ids: Vec<u32> = out
            .iter()
            .filter_map(|m| match m {
                MavMessage::COMMAND_LONG(d) if d.command == MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL => Some(d.param1 as u32),
                _ => None,
            })
            .collect();
        ids.sort();
        assert_eq!(
            ids,
            vec![LOCAL_POSITION_NED_DATA::ID, SERVO_OUTPUT_RAW_DATA::ID],
            "LOCAL_POSITION_NED too slow, SERVO_OUTPUT_RAW missing, ATTITUDE fine"
        );
    }

    #[test]
    fn setpoint_rate_follows_spd_sp_hz_on_vehicle_time() {
        let mut c = core(OutputMode::Thrust, false);
        c.params.set("SPD_SP_HZ", 10.0).unwrap();
        let now = Instant::now();
        let mut out = Vec::new();
        for k in 1..=50u32 {
            c.on_frame(&hdr(1, 1), &att(20 * k, 0.0), now, &mut out);
        }
        assert_eq!(setpoints(&out).len(), 10, "1 s of vehicle time at 10 Hz");
    }

    #[test]
    fn stale_telemetry_stops_commanding_once_and_resumes() {
        let mut c = core(OutputMode::Thrust, false);
        let t0 = Instant::now();
        let mut out = Vec::new();
        c.on_frame(&hdr(1, 1), &att(20, 0.0), t0, &mut out);
        assert_eq!(c.state(), LinkState::Commanding);
        out.clear();
        for k in 1..=40 {
            c.on_timer(t0 + Duration::from_millis(50 * k), &mut out);
        }
        let texts: Vec<_> = out
            .iter()
            .filter_map(|m| if let MavMessage::STATUSTEXT(s) = m { s.text.to_str().ok().map(String::from) } else { None })
            .collect();
        assert_eq!(texts.len(), 1, "{texts:?}");
        assert!(texts[0].contains("setpoints stopped"));
        assert_eq!(c.state(), LinkState::Stale);
        out.clear();
        c.on_frame(&hdr(1, 1), &att(5000, 0.0), t0 + Duration::from_secs(3), &mut out);
        assert_eq!(c.state(), LinkState::Commanding);
        assert!(out.iter().any(|m| matches!(m, MavMessage::STATUSTEXT(s) if s.text.to_str().is_ok_and(|t| t.contains("resumed")))));
        assert_eq!((c.stats().stale_events, c.stats().resumes), (1, 1));
    }

    #[test]
    fn params_served_as_component_191_and_refused_sets_echo_the_current_value() {
        let mut c = core(OutputMode::Thrust, false);
        let mut out = Vec::new();
        let set = |v: f32| {
            MavMessage::PARAM_SET(PARAM_SET_DATA {
                param_value: v,
                target_system: 1,
                target_component: 0,
                param_id: CharArray::from("SPD_U_MAX"),
                param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
            })
        };
        c.on_frame(&hdr(255, 190), &set(1.0), Instant::now(), &mut out); // below u_min 1.8: inconsistent
        let MavMessage::PARAM_VALUE(p) = &out[0] else { panic!("{out:?}") };
        assert_eq!(p.param_value, 2.5);
        c.on_frame(&hdr(255, 190), &set(2.4), Instant::now(), &mut out);
        let MavMessage::PARAM_VALUE(p) = &out[1] else { panic!("{out:?}") };
        assert!((p.param_value - 2.4).abs() < 1e-6);
        assert_eq!(c.stats().param_sets_refused, 1);
        assert_eq!(c.stats().ignored_foreign, 0, "served, not ignored");
    }

    #[test]
    fn param_sets_apply_as_the_table_row_says() {
        let mut c = core(OutputMode::Thrust, false);
        let mut out = Vec::new();
        let set = |name: &str, v: f32| {
            MavMessage::PARAM_SET(PARAM_SET_DATA {
                param_value: v,
                target_system: 1,
                target_component: COMPANION_COMPID,
                param_id: CharArray::from(name),
                param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
            })
        };
        // a `start` row: stored and echoed, the running observer keeps what it read
        c.on_frame(&hdr(255, 190), &set("OBS_GAMMA_A", 0.4), Instant::now(), &mut out);
        assert!(matches!(&out[..], [MavMessage::PARAM_VALUE(p)] if (p.param_value - 0.4).abs() < 1e-6), "{out:?}");
        assert!(!P::OBS_GAMMA_A.def().live);
        // a live speed row rebuilds the controller with the new value
        out.clear();
        c.on_frame(&hdr(255, 190), &set("SPD_CRUISE", 2.2), Instant::now(), &mut out);
        assert!((c.speed.params().spd_cruise_mps - 2.2).abs() < 1e-6);
        // a live rate row is read where it is used
        c.on_frame(&hdr(255, 190), &set("SPD_SP_HZ", 10.0), Instant::now(), &mut out);
        assert_eq!(c.p(P::SPD_SP_HZ), 10.0);
        assert_eq!(c.stats().param_sets_refused, 0);
    }

    #[test]
    fn mavftp_to_191_is_naked_at_once_and_other_targets_ignored() {
        let mut c = core(OutputMode::Thrust, false);
        let mut out = Vec::new();
        let ftp = |tc: u8| {
            let mut payload = [0u8; 251];
            payload[0..2].copy_from_slice(&41u16.to_le_bytes());
            payload[2] = 3; // session
            payload[3] = 4; // OpenFileRO "@PARAM/param.pck"
            payload[12..28].copy_from_slice(b"@PARAM/param.pck");
            MavMessage::FILE_TRANSFER_PROTOCOL(FILE_TRANSFER_PROTOCOL_DATA {
                target_network: 0,
                target_system: 1,
                target_component: tc,
                payload,
            })
        };
        c.on_frame(&hdr(255, 230), &ftp(COMPANION_COMPID), Instant::now(), &mut out);
        let [MavMessage::FILE_TRANSFER_PROTOCOL(r)] = out.as_slice() else { panic!("want one FTP NAK, got {out:?}") };
        assert_eq!((r.target_system, r.target_component), (255, 230));
        assert_eq!(u16::from_le_bytes([r.payload[0], r.payload[1]]), 42, "seq + 1");
        assert_eq!(&r.payload[2..6], &[3, 129, 1, 4], "session, NAK, size 1, req_opcode");
        assert_eq!(r.payload[12], 10, "FileNotFound");
        out.clear();
        c.on_frame(&hdr(255, 230), &ftp(AUTOPILOT_COMPID), Instant::now(), &mut out);
        assert!(out.is_empty(), "FTP for the autopilot is not ours to answer: {out:?}");
    }
}
