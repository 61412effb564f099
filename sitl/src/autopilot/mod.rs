//! A basic AUV autopilot: mission sequencer, LOS heading guidance → rudder PID, depth guidance →
//! pitch command (±25°) → stern-plane PID, and the speed authority (companion setpoint stream, else
//! the autopilot's own cruise-speed PID, with a stale-stream fallback). (API skeleton; the autopilot
//! work fills it in and keeps these signatures.)

use crate::mission::{Home, MissionItem};
use crate::plant::ActuatorCmd;
use crate::sensors::Measurements;

pub mod params;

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

#[derive(Debug, Clone)]
pub struct Autopilot {}

impl Autopilot {
    pub fn armed(&self) -> bool {
        false
    }
    pub fn arm(&mut self, _arm: bool) -> Result<(), CommandError> {
        Ok(())
    }
    pub fn mode(&self) -> Mode {
        Mode::Manual
    }
    pub fn set_mode(&mut self, _mode: Mode) -> Result<(), CommandError> {
        Ok(())
    }
    /// Replace the mission (already validated; seq 0 is home and is not flown).
    pub fn set_mission(&mut self, _items: Vec<MissionItem>) {}
    pub fn mission(&self) -> &[MissionItem] {
        &[]
    }
    pub fn clear_mission(&mut self) {}
    pub fn set_current(&mut self, _seq: u16) -> Result<(), CommandError> {
        Ok(())
    }
    pub fn current_seq(&self) -> u16 {
        0
    }
    pub fn mission_state(&self) -> MissionState {
        MissionState::NoMission
    }
    pub fn home(&self) -> Home {
        Home { lat_deg: 0.0, lon_deg: 0.0 }
    }
    /// A companion setpoint received at `now_us` of simulated time.
    pub fn companion_setpoint(&mut self, _sp: SpeedSetpoint, _now_us: u64) {}
    /// A ground-station DO_CHANGE_SPEED (persists, like ArduPilot): the cruise speed [m/s].
    pub fn set_cruise_speed(&mut self, _speed_mps: f64) -> Result<(), CommandError> {
        Ok(())
    }
    pub fn speed_source(&self) -> SpeedSource {
        SpeedSource::Cruise
    }
    /// The autopilot's parameter table (SP_TIMEOUT_S, cruise speed, gains, ...).
    pub fn params(&self) -> &params::ParamSet {
        unimplemented!()
    }
    pub fn params_mut(&mut self) -> &mut params::ParamSet {
        unimplemented!()
    }
    /// One control update at `now_us` with period `dt_s`; returns the actuator demands and pushes events.
    pub fn update(&mut self, _m: &Measurements, _now_us: u64, _dt_s: f64, _events: &mut Vec<Event>) -> ActuatorCmd {
        ActuatorCmd::default()
    }
}
