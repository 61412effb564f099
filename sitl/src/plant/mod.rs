//! The water: the NPS AUV of Healey & Lienard (1993), full nonlinear 6-DOF. (API skeleton; the plant
//! work fills in the equations and keeps these signatures.)

use vehicle_file::VehicleFile;

/// The 17 plant states, SI units, radians, shaft speed in rpm. Order matches `auv-sitl xdot`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PlantState {
    /// Body-frame earth-relative linear velocities [m/s]: surge, sway, heave.
    pub u: f64,
    pub v: f64,
    pub w: f64,
    /// Body-frame angular rates [rad/s]: roll, pitch, yaw.
    pub p: f64,
    pub q: f64,
    pub r: f64,
    /// NED position [m].
    pub x: f64,
    pub y: f64,
    pub z: f64,
    /// ZYX Euler angles [rad].
    pub phi: f64,
    pub theta: f64,
    pub psi: f64,
    /// Actuator positions [rad]: rudder, stern plane, bow planes (port/starboard, held at 0).
    pub delta_r: f64,
    pub delta_s: f64,
    pub delta_bp: f64,
    pub delta_bs: f64,
    /// Shaft speed [rpm].
    pub n_rpm: f64,
}

/// Actuator demands; the plant's first-order actuators saturate them.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ActuatorCmd {
    pub delta_r_rad: f64,
    pub delta_s_rad: f64,
    pub delta_bp_rad: f64,
    pub delta_bs_rad: f64,
    pub n_rpm: f64,
}

/// A constant current in NED: horizontal speed, direction it flows towards, vertical speed.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Current {
    pub speed_mps: f64,
    pub direction_rad: f64,
    pub vertical_mps: f64,
}

#[derive(Debug, thiserror::Error)]
pub enum PlantError {
    #[error("vehicle file: {0}")]
    Vehicle(String),
}

/// The plant: coefficients and actuator limits taken from the vehicle file.
#[derive(Debug, Clone)]
pub struct Plant {}

impl Plant {
    pub fn new(_vehicle: &VehicleFile) -> Result<Self, PlantError> {
        Ok(Plant {})
    }

    /// dx/dt at `s` under `cmd` and `current`.
    pub fn derivatives(&self, _s: &PlantState, _cmd: &ActuatorCmd, _current: &Current) -> PlantState {
        PlantState::default()
    }

    /// One fixed RK4 step of `dt_s`.
    pub fn step_rk4(&self, _s: &mut PlantState, _cmd: &ActuatorCmd, _current: &Current, _dt_s: f64) {}

    /// Shaft speed [rpm] that produces `thrust_n` through the propeller law (exact with no current).
    pub fn thrust_to_rpm(&self, thrust_n: f64) -> f64 {
        thrust_n
    }

    /// Inverse of [`Plant::thrust_to_rpm`].
    pub fn rpm_to_thrust(&self, n_rpm: f64) -> f64 {
        n_rpm
    }

    /// The propeller force X_prop [N] acting at `s` (for propulsive energy ∫ X_prop·u dt).
    pub fn propeller_force_n(&self, _s: &PlantState, _current: &Current) -> f64 {
        0.0
    }

    /// Largest thrust demand [N] (2000 N in the paper's adaptation).
    pub fn max_thrust_n(&self) -> f64 {
        2000.0
    }

    /// Largest fin (rudder, stern plane) angle [rad].
    pub fn max_fin_rad(&self) -> f64 {
        30f64.to_radians()
    }
}
