//! Plant + sensors + autopilot stepped on the simulated clock. (API skeleton; the sim work fills it
//! in and keeps these signatures.)

use std::path::PathBuf;

use crate::autopilot::{Autopilot, Event};
use crate::mission::Home;
use crate::plant::{Current, PlantState};
use crate::sensors::Measurements;

#[derive(Debug, Clone)]
pub struct SimConfig {
    pub vehicle_file: PathBuf,
    pub seed: u64,
    /// Sensors without noise or bias.
    pub truth_sensors: bool,
    pub current: Current,
    pub home: Home,
    /// Physics rate [Hz] (RK4 step = 1/rate); default 100.
    pub physics_hz: u32,
    /// Autopilot/control rate [Hz]; the lockstep control period; default 50.
    pub control_hz: u32,
    /// Published ±20° / 1500 rpm actuator limits instead of the paper's.
    pub mss_limits: bool,
    pub truth_log: Option<PathBuf>,
}

#[derive(Debug, thiserror::Error)]
pub enum SimError {
    #[error("{0}")]
    Setup(String),
    #[error("truth log: {0}")]
    Io(#[from] std::io::Error),
}

pub struct Sim {}

impl Sim {
    pub fn new(_cfg: SimConfig) -> Result<Sim, SimError> {
        Ok(Sim {})
    }
    /// Simulated time since boot [µs] (every time_boot_ms on the wire comes from here).
    pub fn time_us(&self) -> u64 {
        0
    }
    /// Advance one physics step (and the autopilot when its period is due); events are appended.
    pub fn step(&mut self, _events: &mut Vec<Event>) {}
    /// Physics steps per control period.
    pub fn steps_per_control(&self) -> u32 {
        2
    }
    pub fn truth(&self) -> &PlantState {
        unimplemented!()
    }
    pub fn measurements(&self) -> &Measurements {
        unimplemented!()
    }
    pub fn autopilot(&self) -> &Autopilot {
        unimplemented!()
    }
    pub fn autopilot_mut(&mut self) -> &mut Autopilot {
        unimplemented!()
    }
    /// A hash of the full true state (bit-exact determinism checks).
    pub fn state_hash(&self) -> u64 {
        0
    }
}
