//! The companion's state machine, free of I/O: frames in, frames out, on the vehicle's clock.
//!
//! [`Core::on_frame`] takes every decoded frame and [`Core::on_timer`] is called on a wall-clock
//! ticker; both append the messages to send to `out`. The async runner in [`super`] moves them to
//! and from the [`crate::link::Link`]. Keeping this synchronous makes the control path testable and
//! lets the latency bench time it without the network.
//!
//! Control path (one step per vehicle ATTITUDE, the driver of the lockstep protocol):
//! 1. ATTITUDE from the configured vehicle (sysid, compid 1), every field finite, `time_boot_ms` not
//!    going backwards (else rejected and counted). A jump of more than 1 s either way is believed
//!    only once three samples in a row continue the new timeline (a vehicle restart or a real gap:
//!    the time base and the observer are reset, and it is logged); a lone sample off the timeline
//!    is rejected.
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
use nalgebra::Vector3;

use crate::observer::ObserverError;
use crate::params::{self, P};
use crate::speed::{SpeedController, SpeedError, SpeedInput, SpeedOutput, SpeedParams, StrategyKind};

use super::estimator::BoxedObserver;
use super::telemetry;

mod aiding;
mod control;
mod dvl;
mod param_raw;
mod summary;
mod texts;
mod timegate;

pub use aiding::AidStats;
pub use dvl::{BOUND_TOP_SPEEDS, DEFAULT_BOUND_MPS, DVL_COMPID, DvlStats, physical_bound_mps, top_speed_mps};

/// Our component id: MAV_COMP_ID_ONBOARD_COMPUTER.
pub const COMPANION_COMPID: u8 = 191;
/// The autopilot's component id.
pub const AUTOPILOT_COMPID: u8 = 1;

/// Interval checks after a slow one that come at a quarter of `SPD_REQ_S` (then at `SPD_REQ_S`: a
/// vehicle that cannot send the rate is not asked again four times as often for ever).
const FAST_RECHECKS: u32 = 8;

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
    /// Lockstep: ticks the vehicle sent again while their setpoint waited for the rest of the tick
    /// (a lost LOCAL_POSITION_NED or SERVO_OUTPUT_RAW).
    pub setpoints_held: u64,
    /// Lockstep: held setpoints given up because the vehicle moved on to the next tick.
    pub setpoints_abandoned: u64,
    pub nvf_sent: u64,
    /// Our STATUSTEXTs dropped by the wall-time rate limit ([`texts`]).
    pub statustext_dropped: u64,
    pub heartbeats_sent: u64,
    pub interval_requests: u64,
    pub param_requests: u64,
    pub param_sets_refused: u64,
    pub stale_events: u64,
    pub resumes: u64,
    pub link_losses: u64,
    pub reconnects: u64,
    pub strategy_switches: u64,
    /// Of those, the switches before the vehicle's MISSION_CURRENT said the mission is complete
    /// (the Table 2 row "strategy switches a mission": what the law does after the last waypoint,
    /// on the final ascent, is not part of the mission).
    pub mission_switches: u64,
    /// The DVL's ODOMETRY (component 158): accepted, unlocked, rejected, steps per C.
    pub dvl: DvlStats,
    /// `SPD_AID` 1: the aiding ODOMETRY sent to the autopilot through dropouts.
    pub aid: AidStats,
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
    /// What the preview saw ahead on this step (empty unless `switching-preview`).
    pub ahead: crate::speed::Ahead,
    /// Which outputs the observer had on this step (None: no velocity sample, it predicted).
    pub sensing: Option<crate::observer::Sensing>,
    /// The current from the unknown input (refreshed at 5 Hz of vehicle time; held while the
    /// DVL is not locked); None without the observer model or before it converges.
    pub current: Option<crate::observer::current::CurrentEstimate>,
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
    /// The set as it was at start: what `start` rows are read from ([`Core::p`]; a PARAM_SET of
    /// one is stored in `params`, reported, and read at the next start).
    start_params: ParamSet,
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
    /// Interval checks in a row that found a stream missing or slow.
    slow_checks: u32,
    rates: [Rate; 3],
    last_ctrl_ms: Option<u32>,
    /// The time between the last two ATTITUDEs stepped on [ms] (the time gate's tolerance).
    last_att_period_ms: Option<u32>,
    /// The physical bound of a DVL velocity component [m/s] ([`Core::with_velocity_bound`]).
    dvl_bound_mps: f64,
    /// A timeline jump being confirmed: (last time on it, samples so far).
    time_jump: Option<(u32, u32)>,
    lpn: Option<(u32, [f64; 3])>,
    /// The LOCAL_POSITION_NED sample before `lpn` (lockstep: a tick's own velocity may arrive
    /// before its ATTITUDE when datagrams are reordered; the step uses the one before it).
    lpn_prev: Option<(u32, [f64; 3])>,
    tau: Option<(u32, Vector3<f64>)>,
    tau_prev: Option<(u32, Vector3<f64>)>,
    /// Lockstep: which parts of the current tick have arrived, and the setpoint waiting for them.
    tick: control::TickHold,
    last_sp_ms: Option<u32>,
    last_nvf_ms: Option<u32>,
    /// Vehicle time of the last current refresh ([`control::CURRENT_HZ`]).
    last_current_ms: Option<u32>,
    /// The vehicle's last MISSION_CURRENT said MISSION_STATE_COMPLETE.
    mission_complete: bool,
    last: Option<ControlSnapshot>,
    stats: CompanionStats,
    reject_logs: u64,
    /// `switching-preview` only: the mission ahead.
    preview: Option<crate::preview::Preview>,
    /// Our STATUSTEXT's wall-time rate limit.
    texts: texts::TextBucket,
    /// `SPD_VEL_SRC` = 1: the DVL's samples.
    dvl: dvl::DvlInput,
    /// `SPD_AID` = 1: the velocity sent to the autopilot while the DVL is out.
    aiding: aiding::Aiding,
    /// The observer model, for the current estimate ([`Core::with_current_model`]).
    current_model: Option<crate::model::ObserverModel>,
    /// The latest current estimate (NED part held while the DVL is not locked).
    current: Option<crate::observer::current::CurrentEstimate>,
    /// τ of the latest step (for the current estimate).
    step_tau: Vector3<f64>,
    /// The body-axes current when the DVL was lost (the reference of the gyros-only offset).
    loss_body_current: Option<[f64; 3]>,
    /// The current in body axes the observer's model ran in this step (`OBS_NU_R`), if any.
    model_current_body: Option<[f64; 3]>,
    /// This step's velocity is the water track plus the current estimate (`SPD_DVL_WT`).
    step_water: bool,
    /// The NED current across headings.
    current_fit: crate::observer::current::CurrentFit,
    /// Some: the current is taken as known, this NED vector [m/s], instead of the fit
    /// ([`Core::set_known_current`]; error budgets only).
    known_current_ned: Option<[f64; 3]>,
}

impl Core {
    pub fn new(cfg: CoreConfig, params: ParamSet, observer: BoxedObserver) -> Result<Self, super::CompanionError> {
        let speed = SpeedController::new(SpeedParams::from_set(&params), cfg.strategy)?;
        Ok(Self::assemble(cfg, params, observer, speed, None))
    }

    /// For the fuzz targets only (feature `fuzzing`): [`Core::new`] then
    /// [`Core::with_speed_closed_loop`]`(a0)`, with `speed` already built for `params`, `cfg.strategy`
    /// and `a0` (building it solves a Lyapunov equation: most of a fuzz input's time otherwise).
    #[cfg(feature = "fuzzing")]
    #[doc(hidden)]
    pub fn with_prebuilt_speed(
        cfg: CoreConfig,
        params: ParamSet,
        observer: BoxedObserver,
        speed: SpeedController,
        a0: crate::speed::Mat5,
    ) -> Self {
        Self::assemble(cfg, params, observer, speed, Some(a0))
    }

    fn assemble(
        cfg: CoreConfig,
        params: ParamSet,
        observer: BoxedObserver,
        speed: SpeedController,
        speed_a0: Option<crate::speed::Mat5>,
    ) -> Self {
        let rate = || Rate { count: 0, first_ms: None, last_ms: 0 };
        let preview = (cfg.strategy == StrategyKind::SwitchingPreview).then(|| {
            crate::preview::Preview::new(crate::preview::PreviewParams::from_set(&params), (cfg.sysid.unwrap_or(1), AUTOPILOT_COMPID))
        });
        Self {
            sysid: cfg.sysid.unwrap_or(1),
            sysid_known: cfg.sysid.is_some(),
            cfg,
            start_params: params.clone(),
            params,
            observer,
            speed,
            speed_a0,
            state: LinkState::Waiting,
            started: Instant::now(),
            last_vehicle_wall: None,
            last_heartbeat: None,
            last_interval_check: None,
            slow_checks: 0,
            rates: [rate(), rate(), rate()],
            last_ctrl_ms: None,
            last_att_period_ms: None,
            dvl_bound_mps: dvl::DEFAULT_BOUND_MPS,
            time_jump: None,
            lpn: None,
            lpn_prev: None,
            tau: None,
            tau_prev: None,
            tick: control::TickHold::default(),
            last_sp_ms: None,
            last_nvf_ms: None,
            last_current_ms: None,
            mission_complete: false,
            last: None,
            stats: CompanionStats::default(),
            reject_logs: 0,
            preview,
            texts: texts::TextBucket::default(),
            dvl: dvl::DvlInput::default(),
            aiding: aiding::Aiding::default(),
            current_model: None,
            current: None,
            step_tau: Vector3::zeros(),
            loss_body_current: None,
            model_current_body: None,
            step_water: false,
            current_fit: crate::observer::current::CurrentFit::new(control::CURRENT_WINDOW_S),
            known_current_ned: None,
        }
    }

    /// Error budgets (docs/observer-dvl.md, "The error budget"): the companion takes the current
    /// as known, `ned_mps` (towards north, east, down [m/s]), wherever it would use its estimate
    /// from the unknown input (the reported SPD_CUR_N/E and the gyros-only compensation of the
    /// turning current); `None` (the default) estimates it. Only for an estimator with an unknown
    /// input, as the estimate is. A non-finite vector is refused (returns false, nothing changes).
    pub fn set_known_current(&mut self, ned_mps: Option<[f64; 3]>) -> bool {
        if ned_mps.is_some_and(|v| !v.iter().all(|x| x.is_finite())) {
            return false;
        }
        self.known_current_ned = ned_mps;
        true
    }

    /// Error budgets: replaces τ of the SERVO_OUTPUT_RAW of `time_usec` already received (the
    /// newest one) by `tau` = [X_prop N, δr rad, δs rad], e.g. the values before the servo pulses'
    /// 1 µs rounding or the plant's own propeller force (`runner::ActuatorFeed`). Returns whether
    /// a sample of that time was there to replace; a non-finite `tau` is refused (false).
    pub fn replace_actuators(&mut self, time_usec: u32, tau: Vector3<f64>) -> bool {
        if !tau.iter().all(|v| v.is_finite()) {
            return false;
        }
        match self.tau.as_mut() {
            Some((us, t)) if *us == time_usec => {
                *t = tau;
                true
            }
            _ => false,
        }
    }

    /// Reports the current and the speed through the water from the observer's unknown input
    /// ([`crate::observer::current`]), with this model (the observer's).
    pub fn with_current_model(mut self, model: crate::model::ObserverModel) -> Self {
        self.current_model = Some(model);
        self
    }

    /// The physical bound of a DVL velocity component [m/s] ([`physical_bound_mps`] of the vehicle
    /// file; [`DEFAULT_BOUND_MPS`] without one): a sample beyond it is rejected naming the field.
    pub fn with_velocity_bound(mut self, bound_mps: f64) -> Self {
        if bound_mps.is_finite() && bound_mps > 0.0 {
            self.dvl_bound_mps = bound_mps;
        }
        self
    }

    /// The vehicle's clock as the time gate reads it ([`timegate`]).
    fn clock(&self) -> timegate::Clock {
        timegate::Clock {
            now_ms: self.last_ctrl_ms,
            ahead_ms: timegate::ahead_tolerance_ms(self.last_att_period_ms, self.p(P::SPD_CTRL_HZ)),
        }
    }

    /// Whether u, v, w come from the DVL (`SPD_VEL_SRC` = 1).
    fn dvl_source(&self) -> bool {
        self.p(P::SPD_VEL_SRC) >= 0.5
    }

    /// Whether the estimate aids the autopilot through dropouts (`SPD_VEL_SRC` 1 and `SPD_AID` 1).
    fn aid_enabled(&self) -> bool {
        self.dvl_source() && self.p(P::SPD_AID) >= 0.5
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
    /// The preview's counters (`switching-preview` only).
    pub fn preview_stats(&self) -> Option<crate::preview::PreviewStats> {
        self.preview.as_ref().map(|p| p.stats())
    }
    pub fn observer_name(&self) -> &'static str {
        self.observer.name()
    }

    /// A parameter as the running companion uses it: a `live` row's current value, a `start`
    /// row's value at start (a PARAM_SET of it applies at the next start: `SPD_VEL_SRC` applied at
    /// once would run without the gyros-only gains it needs).
    fn p(&self, p: P) -> f64 {
        if p.def().live { params::get(&self.params, p) } else { params::get(&self.start_params, p) }
    }

    // ------------------------------------------------------------------ timers

    /// A (re)opened link: heartbeat and interval requests at once.
    pub fn on_link_up(&mut self, now: Instant, out: &mut Vec<MavMessage>) {
        self.last_heartbeat = None;
        self.last_interval_check = None;
        self.slow_checks = 0;
        self.on_timer(now, out);
    }

    /// Wall-clock housekeeping: 1 Hz heartbeat, staleness, interval (re-)requests.
    pub fn on_timer(&mut self, now: Instant, out: &mut Vec<MavMessage>) {
        let start = out.len();
        self.timer(now, out);
        self.limit_texts(now, out, start);
    }

    /// Our STATUSTEXTs in `out[start..]` through the wall-time rate limit.
    fn limit_texts(&mut self, now: Instant, out: &mut Vec<MavMessage>, start: usize) {
        self.texts.limit(now, out, start);
        self.stats.statustext_dropped = self.texts.dropped;
    }

    fn timer(&mut self, now: Instant, out: &mut Vec<MavMessage>) {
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
        // After a check that found a stream missing or slow, the next comes after a quarter of
        // SPD_REQ_S, FAST_RECHECKS times at most: a request lost on a lossy link (30 %: the first
        // ones often are) would otherwise wait SPD_REQ_S of wall time, 20 s
        // simulated at --speedup 10.
        let mut period = Duration::from_secs_f64(self.p(P::SPD_REQ_S));
        if (1..=FAST_RECHECKS).contains(&self.slow_checks) {
            period /= 4;
        }
        if self.last_interval_check.is_none_or(|t| now.duration_since(t) >= period) {
            self.last_interval_check = Some(now);
            if self.check_intervals(out) {
                self.slow_checks = 0;
            } else {
                self.slow_checks = self.slow_checks.saturating_add(1);
            }
        }
    }

    /// Requests every stream below 0.7 × `SPD_CTRL_HZ` since the last check; true if none was.
    fn check_intervals(&mut self, out: &mut Vec<MavMessage>) -> bool {
        let mut all_ok = true;
        let hz = self.p(P::SPD_CTRL_HZ);
        for (k, id) in STREAMS.iter().enumerate() {
            let r = &mut self.rates[k];
            let span_s = r.first_ms.map_or(0.0, |f| f64::from(r.last_ms.saturating_sub(f)) * 1e-3);
            let measured = if span_s > 0.0 { f64::from(r.count.saturating_sub(1)) / span_s } else { 0.0 };
            let ok = r.count >= 2 && measured >= 0.7 * hz;
            if !ok {
                all_ok = false;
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
        all_ok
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
        let start = out.len();
        self.frame(header, msg, now, out);
        self.limit_texts(now, out, start);
    }

    fn frame(&mut self, header: &MavHeader, msg: &MavMessage, now: Instant, out: &mut Vec<MavMessage>) {
        self.stats.frames_in += 1;
        // Parameter protocol: anyone may ask (a GCS through the vehicle's router).
        // Only a PARAM_SET changes the set; the copy to revert to is taken for it alone (this runs on
        // every frame, three or more per control period).
        let before = matches!(msg, MavMessage::PARAM_SET(_)).then(|| self.params.clone());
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
                if let Some(b) = before {
                    self.params = b;
                }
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
            if let Some(text) = reply.changed.and_then(|i| self.start_row_notice(i)) {
                out.push(self.statustext(MavSeverity::MAV_SEVERITY_NOTICE, &text));
            }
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
            if let Some(p) = self.preview.as_mut() {
                p.set_target((s, AUTOPILOT_COMPID));
            }
            tracing::info!("vehicle sysid {s} learned from its heartbeat");
        }
        if header.component_id == DVL_COMPID && header.system_id == u32::from(self.sysid) {
            match msg {
                MavMessage::ODOMETRY(o) => self.on_dvl(o, out),
                // DISTANCE_SENSOR (altitude) and the rest: not used
                _ => self.stats.ignored_foreign += 1,
            }
            return;
        }
        if !(from_autopilot && header.system_id == u32::from(self.sysid)) {
            self.stats.ignored_foreign += 1;
            return;
        }
        if let Some(p) = self.preview.as_mut() {
            let to_us = |sys: u8, comp: u8| sys == self.sysid && comp == COMPANION_COMPID;
            let for_preview = match msg {
                MavMessage::MISSION_COUNT(d) => to_us(d.target_system, d.target_component),
                MavMessage::MISSION_ITEM_INT(d) => to_us(d.target_system, d.target_component),
                MavMessage::MISSION_ACK(d) => to_us(d.target_system, d.target_component),
                MavMessage::MISSION_CURRENT(_) | MavMessage::HOME_POSITION(_) | MavMessage::NAV_CONTROLLER_OUTPUT(_) => true,
                _ => false,
            };
            if for_preview {
                p.on_message(msg, self.last_ctrl_ms.unwrap_or(0), out);
                self.preview_notices(out);
            }
        }
        match msg {
            MavMessage::ATTITUDE(a) => self.on_attitude(a, now, out),
            MavMessage::LOCAL_POSITION_NED(l) => {
                self.on_local_position(l, msg, out);
                self.tick.lpn_ms = Some(l.time_boot_ms);
                self.release_held(out);
            }
            MavMessage::SERVO_OUTPUT_RAW(s) => {
                match telemetry::servo_to_tau(s.servo1_raw, s.servo2_raw, s.servo3_raw) {
                    Ok(tau) => {
                        let t_ms = s.time_usec / 1000;
                        self.note_rate(SERVO_OUTPUT_RAW_DATA::ID, t_ms);
                        match self.tau {
                            Some((us, _)) if us == s.time_usec => {}
                            _ => self.tau_prev = self.tau,
                        }
                        self.tau = Some((s.time_usec, tau));
                    }
                    Err(why) => self.reject(&why.to_string()),
                }
                self.tick.servo_us = Some(s.time_usec);
                self.release_held(out);
            }
            MavMessage::COMMAND_ACK(a) => {
                tracing::debug!("COMMAND_ACK {:?}: {:?}", a.command, a.result);
            }
            MavMessage::MISSION_CURRENT(c) => self.mission_complete = c.mission_state == MissionState::MISSION_STATE_COMPLETE,
            _ => {}
        }
    }

    /// A LOCAL_POSITION_NED from the vehicle: a finite velocity whose time does not go back.
    fn on_local_position(&mut self, l: &LOCAL_POSITION_NED_DATA, msg: &MavMessage, out: &mut Vec<MavMessage>) {
        let f = [("vx", l.vx), ("vy", l.vy), ("vz", l.vz)];
        if let Some((name, v)) = f.iter().find(|(_, v)| !v.is_finite()) {
            self.reject(&format!("LOCAL_POSITION_NED.{name} = {v}"));
            return;
        }
        // the time gate of every timestamped input (`timegate`): one sample far in the future used
        // to make every later real one look as if it went back in time, until a restart
        let v = [f64::from(l.vx), f64::from(l.vy), f64::from(l.vz)];
        let same = self.lpn.is_some_and(|(t, lv)| t == l.time_boot_ms && lv == v);
        let newest_us = self.lpn.map(|(t, _)| u64::from(t) * 1000);
        match timegate::check(u64::from(l.time_boot_ms) * 1000, self.clock(), newest_us, same) {
            Ok(timegate::Pass::New) => {}
            Ok(timegate::Pass::Repeat) => return,
            Err(why) => {
                let why = match why {
                    timegate::Refusal::Back { newest_us } => format!("went back from {}", newest_us / 1000),
                    other => other.why(),
                };
                self.reject(&format!("LOCAL_POSITION_NED.time_boot_ms = {} {why}", l.time_boot_ms));
                return;
            }
        }
        self.note_rate(LOCAL_POSITION_NED_DATA::ID, l.time_boot_ms);
        if self.lpn.is_none_or(|(t, _)| t != l.time_boot_ms) {
            self.lpn_prev = self.lpn;
        }
        self.lpn = Some((l.time_boot_ms, v));
        // the preview's position: only a sample the control path accepted
        if let Some(p) = self.preview.as_mut() {
            p.on_message(msg, self.last_ctrl_ms.unwrap_or(0), out);
        }
    }

    /// An ODOMETRY from the DVL ([`dvl`]): kept, counted, or rejected; STATUSTEXTs (when the DVL
    /// is the velocity source) on the first rejection of each kind and on lock lost / regained.
    fn on_dvl(&mut self, o: &ODOMETRY_DATA, out: &mut Vec<MavMessage>) {
        let limits = dvl::Limits { clock: self.clock(), quality_min: self.p(P::SPD_DVL_QMIN), bound_mps: self.dvl_bound_mps };
        let outcome = self.dvl.on_odometry(o, &limits);
        self.stats.dvl = self.dvl.stats;
        let says = self.dvl_source();
        match outcome {
            dvl::Outcome::Used | dvl::Outcome::Repeat => {}
            dvl::Outcome::Unlocked { lost_now: true } if says => {
                tracing::warn!("DVL bottom lock lost at {} µs: the observer runs on the gyros alone", o.time_usec);
                out.push(self.statustext(MavSeverity::MAV_SEVERITY_WARNING, "auvspeed: DVL lock lost, observer on gyros"));
            }
            dvl::Outcome::Unlocked { .. } => {}
            dvl::Outcome::Regained if says => {
                tracing::info!("DVL bottom lock regained at {} µs", o.time_usec);
                out.push(self.statustext(MavSeverity::MAV_SEVERITY_INFO, "auvspeed: DVL lock regained"));
            }
            dvl::Outcome::Regained => {}
            dvl::Outcome::Water { rejected: Some((why, detail, first_of_kind)) } => {
                self.reject(&detail);
                if first_of_kind && says {
                    out.push(self.statustext(MavSeverity::MAV_SEVERITY_WARNING, &format!("auvspeed: {}", why.water_text())));
                }
            }
            dvl::Outcome::Water { rejected: None } => {}
            dvl::Outcome::Rejected { why, detail, first_of_kind } => {
                self.reject(&detail);
                if first_of_kind && says {
                    out.push(self.statustext(MavSeverity::MAV_SEVERITY_WARNING, &format!("auvspeed: {}", why.text())));
                }
            }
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

    /// A single-chunk STATUSTEXT (id 0): our texts are at most 50 characters.
    fn statustext(&self, severity: MavSeverity, text: &str) -> MavMessage {
        let text: String = text.chars().take(50).collect();
        MavMessage::STATUSTEXT(STATUSTEXT_DATA { severity, text: CharArray::from(text.as_str()), id: 0, chunk_seq: 0 })
    }

    /// A PARAM_SET was accepted for `index`: apply it as its table row says. `live` rows take effect
    /// at once (rates and timeouts are read where they are used; a row the speed controller reads
    /// rebuilds it), `start` rows at the next start. Err: the new set is inconsistent and must be
    /// reverted.
    /// After a PARAM_SET of `index`: for a `start` row whose stored value now differs from the one
    /// the companion runs on, the STATUSTEXT that says a restart applies it (ArduPilot stores such
    /// a value and its ground stations say "reboot required"; ours have no metadata to tell them).
    fn start_row_notice(&self, index: usize) -> Option<String> {
        let def = self.params.def(index)?;
        let (now, running) = (self.params.get(index)?, self.start_params.get(index)?);
        (!def.live && now.to_bits() != running.to_bits()).then(|| format!("auvspeed: {} set, restart to apply", def.name))
    }

    fn apply_param_change(&mut self, index: usize) -> Result<(), SpeedError> {
        let Some(def) = self.params.def(index) else { return Ok(()) };
        if let Some(p) = self.preview.as_mut() {
            p.set_params(crate::preview::PreviewParams::from_set(&self.params));
        }
        if !def.live {
            tracing::info!(
                "{} = {} stored: takes effect at the next start (running on {})",
                def.name,
                self.params.value(index),
                self.start_params.value(index)
            );
        } else if SpeedParams::reads(index) {
            let sp = SpeedParams::from_set(&self.params);
            self.speed = self.build_speed(sp)?;
        }
        Ok(())
    }

    /// The preview's changes of state: the log and a STATUSTEXT each.
    fn preview_notices(&mut self, out: &mut Vec<MavMessage>) {
        let Some(notices) = self.preview.as_mut().map(|p| p.take_notices()) else { return };
        for (warn, text) in notices {
            let severity = if warn {
                tracing::warn!("{text}");
                MavSeverity::MAV_SEVERITY_WARNING
            } else {
                tracing::info!("{text}");
                MavSeverity::MAV_SEVERITY_INFO
            };
            out.push(self.statustext(severity, &format!("auvspeed: {text}")));
        }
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
#[path = "core_tests.rs"]
mod tests;

#[cfg(test)]
#[path = "core_dvl_tests.rs"]
mod dvl_tests;
