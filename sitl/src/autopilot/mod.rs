//! A basic AUV autopilot: mission sequencer, LOS heading guidance → rudder PID, depth guidance →
//! pitch command (±`PITCH_MAX_DEG`) → stern-plane PID, and the speed authority (companion setpoint
//! stream, else the autopilot's own cruise-speed PID, with a stale-stream fallback).
//!
//! Structure, as in PX4/ArduPilot: an outer sequencer picks the target from the mission, guidance
//! turns it into heading and depth commands, and three inner loops ([`pid::Pid`]) turn those into
//! fin angles and thrust. The autopilot sees the vehicle only through [`Measurements`] (never the
//! plant's truth), and the only thing it takes from the plant is the propeller's thrust → shaft-speed
//! map and the actuator limits, as a real autopilot's ESC/servo calibration would.
//!
//! Rules and choices (documented here because the vehicle module reports them on the wire):
//! - **Sign conventions** (NPS AUV): positive rudder turns to PORT, positive stern plane pitches the nose
//!   DOWN. The loops compute a "starboard-turn" and a "nose-up" demand and negate them.
//! - **Sequencer**: a seq 0 in frame 0 (MAV_FRAME_GLOBAL, a NAV_WAYPOINT) is the home position in
//!   ArduPilot's convention (QGC WPL files, pymavlink `mavwp`, MAVProxy) and is never flown; the first
//!   target is then seq 1. Any other seq 0 is flown: MAVSDK, talking to a PX4-style vehicle like this
//!   one, uploads its first waypoint as seq 0 in frame 6 (3.x) or 3 (4.x) and inserts no home. See
//!   [`first_flown_seq`]. NAV_WAYPOINT items are
//!   converted to local NED with [`Home::item_ned`]. A waypoint is reached when the horizontal distance
//!   is within the acceptance radius (`WP_RADIUS_M`, or the item's param2 when > 0) **or** the vehicle
//!   has passed the end of the leg (along-track ≥ leg length, so a missed radius never makes it circle).
//!   Intermediate waypoints are accepted horizontally: the depth command already is the target depth,
//!   and a dive steeper than the pitch bound (Table 1: 170 m over 200 m) continues on the next leg.
//!   The **last** waypoint must also be within `WP_DEPTH_TOL_M` in depth (the final ascent reaches the
//!   surface); until then the vehicle flies on along the extended last leg. DO_CHANGE_SPEED items set
//!   the cruise speed (param2 > 0; −1 is "no change") and are reported reached as they execute.
//!   The NAV hold time (param1) is ignored: a torpedo AUV cannot hover.
//! - **End of mission**: `ItemReached(last)`, `MissionComplete`, a STATUSTEXT, then mode HOLD (as PX4
//!   does) holding the last leg's course and the last item's depth at cruise speed;
//!   [`MissionState::Complete`] until the mission is replaced or restarted.
//! - **Speed authority**: in MISSION mode (armed, mission not complete) the companion's setpoint stream
//!   when it is live; otherwise the cruise-speed PID (feed-forward `CRUISE_FF`·u² + PID on the DVL surge
//!   speed). The stream is stale when no setpoint arrived for `SP_TIMEOUT_S` of *simulated* time (at
//!   `--speedup N` without lockstep raised to N × 0.25 s, so that it is never less than 250 ms of
//!   wall time: `crate::vehicle::stream_timeout_floor_s`); the
//!   authority follows it at once, and what is told (STATUSTEXT + log line) has hysteresis
//!   ([`announce`]): stale at once, live after 2 s, a flapping stream once as flapping. On the switch to
//!   the own PID the integrator is preloaded with the last companion thrust (bumpless transfer).
//! - **Arming**: arming is always allowed; disarmed (and MANUAL) means fins centred and zero thrust.
//!   MISSION mode needs a mission with at least one item to fly; entering MISSION after the
//!   mission completed restarts it at seq 1. HOLD entered by command holds the heading and depth
//!   measured at the next update. Clearing the mission while in MISSION switches to HOLD.

use crate::mission::{Home, MissionItem, MissionLimits, Ned};
use crate::plant::{ActuatorCmd, Plant};
use crate::sensors::Measurements;

pub mod announce;
pub mod guidance;
pub mod params;
pub mod pid;
mod sequencer;
mod speed;

pub use sequencer::first_flown_seq;

use announce::Announcer;
use params::{P, ParamSet};
use pid::{Pid, PidGains};

/// Flight modes, encoded PX4-style in HEARTBEAT.custom_mode by the vehicle module.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Mode {
    /// Fins centred, no thrust (the AUV's "manual" with no pilot input).
    #[default]
    Manual,
    /// Hold heading and depth, cruise speed.
    Hold,
    /// Fly the mission.
    Mission,
}

/// MISSION_CURRENT.mission_state values (MISSION_STATE enum).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum MissionState {
    #[default]
    Unknown = 0,
    NoMission = 1,
    NotStarted = 2,
    Active = 3,
    Paused = 4,
    Complete = 5,
}

/// A speed setpoint from the companion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SpeedSetpoint {
    /// Forward thrust demand [N] (SET_ATTITUDE_TARGET thrust_body[0] × 2000 N, MANUAL_CONTROL.x).
    ThrustN(f64),
    /// A surge speed [m/s] to track with the autopilot's own PID (DO_CHANGE_SPEED from the companion).
    SpeedMps(f64),
}

/// Who has speed authority right now.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SpeedSource {
    Companion,
    Cruise,
}

/// Something the vehicle module should tell the world (MAVLink message and/or log line).
#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    /// The sequencer targets item `seq` (MISSION_CURRENT).
    CurrentItem(u16),
    /// Item `seq` was reached (MISSION_ITEM_REACHED).
    ItemReached(u16),
    /// The last item was reached.
    MissionComplete,
    /// A STATUSTEXT; MAV_SEVERITY value (0 emergency … 7 debug).
    Status { severity: u8, text: String },
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CommandError {
    #[error("{0}")]
    Denied(String),
    #[error("{0}")]
    Invalid(String),
}

/// MAV_SEVERITY_WARNING.
pub const SEVERITY_WARNING: u8 = 4;
/// MAV_SEVERITY_NOTICE.
pub const SEVERITY_NOTICE: u8 = 5;
/// MAV_SEVERITY_INFO.
pub const SEVERITY_INFO: u8 = 6;

/// What the loops demanded at the last update (for the truth log and telemetry). Angles in rad.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GuidanceOutput {
    /// Desired heading [rad] (NaN when no heading is controlled: disarmed, MANUAL).
    pub heading_cmd_rad: f64,
    /// Desired depth [m] (NaN when not controlled).
    pub depth_cmd_m: f64,
    /// Pitch command of the depth loop [rad] (NaN when not controlled).
    pub pitch_cmd_rad: f64,
    /// Speed the own speed PID tracks [m/s] (NaN when the companion commands thrust directly or off).
    pub speed_cmd_mps: f64,
    /// Thrust demand [N] (0 … max thrust).
    pub thrust_n: f64,
    /// LOS cross-track error of the current leg [m] (NaN outside a mission leg).
    pub cross_track_m: f64,
    /// Horizontal distance to the target waypoint [m], from the autopilot's own position estimate
    /// (NaN outside a mission leg): NAV_CONTROLLER_OUTPUT.wp_dist.
    pub wp_dist_m: f64,
    /// Bearing to the target waypoint [rad] (NaN outside a mission leg): NAV_CONTROLLER_OUTPUT.target_bearing.
    pub target_bearing_rad: f64,
    /// Depth error, measured − commanded [m] (positive: too deep; NaN when not controlled):
    /// NAV_CONTROLLER_OUTPUT.alt_error (target altitude − altitude, altitude = −depth).
    pub depth_error_m: f64,
}

impl GuidanceOutput {
    const IDLE: GuidanceOutput = GuidanceOutput {
        heading_cmd_rad: f64::NAN,
        depth_cmd_m: f64::NAN,
        pitch_cmd_rad: f64::NAN,
        speed_cmd_mps: f64::NAN,
        thrust_n: 0.0,
        cross_track_m: f64::NAN,
        wp_dist_m: f64::NAN,
        target_bearing_rad: f64::NAN,
        depth_error_m: f64::NAN,
    };
}

/// Heading and depth held in HOLD.
#[derive(Debug, Clone, Copy, PartialEq)]
struct HoldTarget {
    heading_rad: f64,
    depth_m: f64,
}

#[derive(Debug, Clone)]
pub struct Autopilot {
    params: ParamSet,
    home: Home,
    /// Only for the thrust → shaft-speed map and the actuator limits.
    propulsion: Plant,
    armed: bool,
    mode: Mode,
    items: Vec<MissionItem>,
    /// The first seq flown: [`first_flown_seq`] of `items`.
    first_seq: u16,
    /// Current target seq (0 when there is no mission).
    seq: u16,
    started: bool,
    complete: bool,
    /// Start of the current leg; None: the vehicle position at the next update.
    leg_start: Option<Ned>,
    /// Path angle of the last leg flown (the HOLD heading at mission end).
    last_path_rad: Option<f64>,
    /// Events raised by commands, emitted at the next update.
    pending: Vec<Event>,
    /// None in HOLD: capture heading and depth at the next update.
    hold: Option<HoldTarget>,
    cruise_override_mps: Option<f64>,
    companion: Option<(SpeedSetpoint, u64)>,
    /// `SP_TIMEOUT_S` is raised to this [s of simulated time] (the wall-clock floor of an unpaced
    /// companion, `crate::vehicle::stream_timeout_floor_s`; 0 in lockstep and for the bare `Sim`).
    stream_timeout_floor_s: f64,
    stream_live: bool,
    /// What is told of the stream's changes (STATUSTEXT + log), with hysteresis.
    stream_announcer: Announcer,
    source: SpeedSource,
    pid_speed: Pid,
    pid_heading: Pid,
    pid_depth: Pid,
    pid_pitch: Pid,
    last_u_mps: Option<f64>,
    out: GuidanceOutput,
    /// (distance [m], bearing [rad]) to the waypoint of the leg flown this control period.
    nav_wp: Option<(f64, f64)>,
    active: bool,
}

impl Autopilot {
    /// A disarmed autopilot in MANUAL with no mission, default parameters, home `home`, and the
    /// propeller map and actuator limits of `plant`.
    pub fn new(home: Home, plant: &Plant) -> Self {
        Self {
            params: params::defaults(),
            home,
            propulsion: plant.clone(),
            armed: false,
            mode: Mode::Manual,
            items: Vec::new(),
            first_seq: 0,
            seq: 0,
            started: false,
            complete: false,
            leg_start: None,
            last_path_rad: None,
            pending: Vec::new(),
            hold: None,
            cruise_override_mps: None,
            companion: None,
            stream_timeout_floor_s: 0.0,
            stream_live: false,
            stream_announcer: speed::new_stream_announcer(),
            source: SpeedSource::Cruise,
            pid_speed: Pid::default(),
            pid_heading: Pid::default(),
            pid_depth: Pid::default(),
            pid_pitch: Pid::default(),
            last_u_mps: None,
            out: GuidanceOutput::IDLE,
            nav_wp: None,
            active: false,
        }
    }

    pub fn armed(&self) -> bool {
        self.armed
    }
    /// Arm or disarm; always allowed (disarmed: fins centred, zero thrust).
    pub fn arm(&mut self, arm: bool) -> Result<(), CommandError> {
        if arm != self.armed {
            tracing::info!(armed = arm, "autopilot {}", if arm { "armed" } else { "disarmed" });
        }
        self.armed = arm;
        Ok(())
    }
    pub fn mode(&self) -> Mode {
        self.mode
    }
    /// Change mode. MISSION is denied without a flyable mission; after a completed mission it restarts
    /// at seq 1. HOLD captures heading and depth at the next update.
    pub fn set_mode(&mut self, mode: Mode) -> Result<(), CommandError> {
        match mode {
            Mode::Mission => {
                if self.items.len() <= usize::from(self.first_seq) {
                    return Err(CommandError::Denied("MISSION mode needs a mission (no items after home)".into()));
                }
                if self.complete {
                    self.complete = false;
                    self.started = false;
                    self.restart_at(self.first_seq);
                }
            }
            Mode::Hold => {
                if self.mode != Mode::Hold {
                    self.hold = None;
                }
            }
            Mode::Manual => {}
        }
        if mode != self.mode {
            tracing::info!(?mode, "mode change");
        }
        self.mode = mode;
        Ok(())
    }
    /// Replace the mission (already validated). The sequencer starts at [`first_flown_seq`]: seq 1
    /// when seq 0 is an ArduPilot-style home item, else seq 0.
    pub fn set_mission(&mut self, items: Vec<MissionItem>) {
        self.first_seq = first_flown_seq(&items);
        self.items = items;
        self.complete = false;
        self.started = false;
        if self.items.len() > usize::from(self.first_seq) {
            self.restart_at(self.first_seq);
        } else {
            self.seq = 0;
            self.leg_start = None;
            if self.mode == Mode::Mission {
                self.enter_hold_from_mission("mission has no items after home: holding");
            }
        }
    }
    pub fn mission(&self) -> &[MissionItem] {
        &self.items
    }
    pub fn clear_mission(&mut self) {
        self.items.clear();
        self.seq = 0;
        self.complete = false;
        self.started = false;
        self.leg_start = None;
        if self.mode == Mode::Mission {
            self.enter_hold_from_mission("mission cleared: holding heading and depth");
        }
    }
    /// MISSION_SET_CURRENT / DO_SET_MISSION_CURRENT: a home seq 0 means seq 1; the leg starts at the
    /// previous waypoint (PX4), or at the vehicle when there is none.
    pub fn set_current(&mut self, seq: u16) -> Result<(), CommandError> {
        if self.items.len() <= usize::from(self.first_seq) {
            return Err(CommandError::Denied("no mission".into()));
        }
        if usize::from(seq) >= self.items.len() {
            return Err(CommandError::Invalid(format!("seq {seq} beyond the last item {}", self.items.len() - 1)));
        }
        self.complete = false;
        self.restart_at(seq.max(self.first_seq));
        Ok(())
    }
    pub fn current_seq(&self) -> u16 {
        self.seq
    }
    pub fn mission_state(&self) -> MissionState {
        if self.items.len() <= usize::from(self.first_seq) {
            MissionState::NoMission
        } else if self.complete {
            MissionState::Complete
        } else if self.mode == Mode::Mission && self.armed {
            MissionState::Active
        } else if self.started {
            MissionState::Paused
        } else {
            MissionState::NotStarted
        }
    }
    pub fn home(&self) -> Home {
        self.home
    }
    /// A companion setpoint received at `now_us` of simulated time. Non-finite values are ignored
    /// (logged); thrust is clamped to 0 … max thrust when used.
    pub fn companion_setpoint(&mut self, sp: SpeedSetpoint, now_us: u64) {
        let v = match sp {
            SpeedSetpoint::ThrustN(v) | SpeedSetpoint::SpeedMps(v) => v,
        };
        if !v.is_finite() {
            tracing::warn!(?sp, "companion setpoint ignored: not finite");
            return;
        }
        self.companion = Some((sp, now_us));
    }
    /// A ground-station DO_CHANGE_SPEED (persists, like ArduPilot): the cruise speed [m/s]. −1 means
    /// "no change"; otherwise it must lie within CRUISE_SPEED's bounds.
    pub fn set_cruise_speed(&mut self, speed_mps: f64) -> Result<(), CommandError> {
        if speed_mps == -1.0 {
            return Ok(());
        }
        let d = &params::TABLE[P::CRUISE_SPEED as usize];
        if !(speed_mps >= f64::from(d.min) && speed_mps <= f64::from(d.max)) {
            return Err(CommandError::Invalid(format!("speed {speed_mps} m/s outside [{}, {}]", d.min, d.max)));
        }
        self.cruise_override_mps = Some(speed_mps);
        Ok(())
    }
    pub fn speed_source(&self) -> SpeedSource {
        self.source
    }
    /// The autopilot's parameter table (SP_TIMEOUT_S, cruise speed, gains, ...).
    pub fn params(&self) -> &params::ParamSet {
        &self.params
    }
    pub fn params_mut(&mut self) -> &mut params::ParamSet {
        &mut self.params
    }

    // ---- additions to the skeleton API ----

    /// The cruise speed in force [m/s]: the last DO_CHANGE_SPEED, else CRUISE_SPEED.
    pub fn cruise_speed_mps(&self) -> f64 {
        self.cruise_override_mps.unwrap_or_else(|| self.params.value(P::CRUISE_SPEED))
    }
    /// Thrust demanded at the last update [N].
    pub fn last_thrust_n(&self) -> f64 {
        self.out.thrust_n
    }
    /// Everything the loops demanded at the last update.
    pub fn guidance(&self) -> &GuidanceOutput {
        &self.out
    }
    /// The last companion setpoint accepted and the simulated time [µs] it arrived.
    pub fn last_companion_setpoint(&self) -> Option<(SpeedSetpoint, u64)> {
        self.companion
    }
    /// Whether the companion's setpoint stream was live at the last update.
    pub fn companion_stream_live(&self) -> bool {
        self.stream_live
    }
    /// Validation limits for uploaded items (SEA_FLOOR_M).
    pub fn mission_limits(&self) -> MissionLimits {
        MissionLimits { sea_floor_depth_m: self.params.value(P::SEA_FLOOR_M) }
    }

    /// One control update at `now_us` with period `dt_s`; returns the actuator demands and pushes events.
    pub fn update(&mut self, m: &Measurements, now_us: u64, dt_s: f64, events: &mut Vec<Event>) -> ActuatorCmd {
        let dt = if dt_s.is_finite() && dt_s > 0.0 { dt_s } else { 0.0 };
        events.append(&mut self.pending);
        self.update_stream(now_us, events);

        if !self.armed || self.mode == Mode::Manual {
            self.deactivate();
            return ActuatorCmd::default();
        }
        if !self.active {
            self.active = true;
            self.last_u_mps = None;
        }

        // Target: heading and depth (and the cross-track for the log; the distance and bearing to
        // the waypoint for NAV_CONTROLLER_OUTPUT, set by `sequence`).
        let mut cross_track = f64::NAN;
        self.nav_wp = None;
        let (heading_cmd, depth_cmd) = loop {
            match self.mode {
                Mode::Mission => match self.sequence(m, events) {
                    Some((h, d, xt)) => {
                        cross_track = xt;
                        break (h, d);
                    }
                    None => continue, // mission ended: now in HOLD
                },
                _ => {
                    let hold = *self.hold.get_or_insert(HoldTarget { heading_rad: m.yaw_rad, depth_m: m.depth_m });
                    break (hold.heading_rad, hold.depth_m);
                }
            }
        };
        let depth_cmd = depth_cmd.clamp(0.0, self.params.value(P::SEA_FLOOR_M));

        // Speed authority.
        let source = if self.mode == Mode::Mission && self.stream_live { SpeedSource::Companion } else { SpeedSource::Cruise };
        let u = surge_mps(m);
        let accel = match self.last_u_mps {
            Some(prev) if dt > 0.0 => (u - prev) / dt,
            _ => 0.0,
        };
        self.last_u_mps = Some(u);
        let max_thrust = self.propulsion.max_thrust_n();
        let sp = if source == SpeedSource::Companion { self.companion.map(|c| c.0) } else { None };
        let (thrust, speed_cmd) = match sp {
            Some(SpeedSetpoint::ThrustN(t)) => (t.clamp(0.0, max_thrust), f64::NAN),
            Some(SpeedSetpoint::SpeedMps(v)) => {
                let v = v.max(0.0);
                (self.speed_pid(v, u, accel, dt, max_thrust), v)
            }
            None => {
                let v = self.cruise_speed_mps();
                if self.source == SpeedSource::Companion {
                    // bumpless: continue from the thrust the companion last produced
                    let g = self.speed_gains(max_thrust);
                    self.pid_speed.preload(&g, self.out.thrust_n - self.params.value(P::CRUISE_FF) * v * v);
                }
                (self.speed_pid(v, u, accel, dt, max_thrust), v)
            }
        };
        self.source = source;

        // Heading → rudder (positive rudder turns to port: negate the starboard-turn demand).
        let max_fin = self.propulsion.max_fin_rad();
        let (sphi, cphi) = m.roll_rad.sin_cos();
        let cth = m.pitch_rad.cos().max(0.1);
        let psi_dot = (m.pitch_rate_radps * sphi + m.yaw_rate_radps * cphi) / cth;
        let theta_dot = m.pitch_rate_radps * cphi - m.yaw_rate_radps * sphi;
        let e_psi = guidance::wrap_pi(heading_cmd - m.yaw_rad);
        let g = PidGains {
            kp: self.params.value(P::HDG_KP),
            ki: self.params.value(P::HDG_KI),
            kd: self.params.value(P::HDG_KD),
            i_max: self.params.value(P::HDG_I_MAX),
            out_min: -max_fin,
            out_max: max_fin,
            i_zone: f64::INFINITY,
        };
        let delta_r = -self.pid_heading.update(&g, e_psi, -psi_dot, dt);

        // Depth → pitch command (dive demand is nose-down, negative pitch).
        let pitch_max = self.params.value(P::PITCH_MAX_DEG).to_radians();
        let g = PidGains {
            kp: self.params.value(P::DEPTH_KP),
            ki: self.params.value(P::DEPTH_KI),
            kd: self.params.value(P::DEPTH_KD),
            i_max: self.params.value(P::DEPTH_I_MAX),
            out_min: -pitch_max,
            out_max: pitch_max,
            // integrate near the target depth only: the approach to a deep waypoint is not saturated
            // (the KD term cancels most of KP) and would charge the integral (see `pid`)
            i_zone: match self.params.value(P::DEPTH_I_ZONE) {
                z if z > 0.0 => z,
                _ => f64::INFINITY,
            },
        };
        let pitch_cmd = -self.pid_depth.update(&g, depth_cmd - m.depth_m, -m.vel_down_mps, dt);

        // Pitch → stern plane (positive stern plane pitches nose down: negate the nose-up demand).
        let g = PidGains {
            kp: self.params.value(P::PITCH_KP),
            ki: self.params.value(P::PITCH_KI),
            kd: self.params.value(P::PITCH_KD),
            i_max: self.params.value(P::PITCH_I_MAX),
            out_min: -max_fin,
            out_max: max_fin,
            i_zone: f64::INFINITY,
        };
        let delta_s = -self.pid_pitch.update(&g, pitch_cmd - m.pitch_rad, -theta_dot, dt);

        self.out = GuidanceOutput {
            heading_cmd_rad: heading_cmd,
            depth_cmd_m: depth_cmd,
            pitch_cmd_rad: pitch_cmd,
            speed_cmd_mps: speed_cmd,
            thrust_n: thrust,
            cross_track_m: cross_track,
            wp_dist_m: self.nav_wp.map_or(f64::NAN, |w| w.0),
            target_bearing_rad: self.nav_wp.map_or(f64::NAN, |w| w.1),
            depth_error_m: m.depth_m - depth_cmd,
        };
        ActuatorCmd {
            delta_r_rad: delta_r,
            delta_s_rad: delta_s,
            delta_bp_rad: 0.0,
            delta_bs_rad: 0.0,
            n_rpm: self.propulsion.thrust_to_rpm(thrust),
        }
    }

    // ---- internals ----

    fn deactivate(&mut self) {
        self.active = false;
        self.source = SpeedSource::Cruise;
        self.pid_speed.reset();
        self.pid_heading.reset();
        self.pid_depth.reset();
        self.pid_pitch.reset();
        self.out = GuidanceOutput::IDLE;
    }
}

/// Surge speed over ground [m/s]: the DVL's NED velocity rotated back into the body x axis with the
/// measured attitude.
fn surge_mps(m: &Measurements) -> f64 {
    let (sth, cth) = m.pitch_rad.sin_cos();
    let (sps, cps) = m.yaw_rad.sin_cos();
    cth * cps * m.vel_north_mps + cth * sps * m.vel_east_mps - sth * m.vel_down_mps
}

#[cfg(test)]
mod tests;
