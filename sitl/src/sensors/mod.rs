//! What the vehicle can measure: IMU attitude and rates, DVL velocity over ground, pressure depth,
//! dead-reckoned position. (API skeleton; the sensors work fills it in and keeps these names.)

/// One set of sensor outputs at `time_us` of simulated time.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Measurements {
    pub time_us: u64,
    /// IMU attitude [rad].
    pub roll_rad: f64,
    pub pitch_rad: f64,
    pub yaw_rad: f64,
    /// IMU body rates [rad/s].
    pub roll_rate_rps: f64,
    pub pitch_rate_rps: f64,
    pub yaw_rate_rps: f64,
    /// DVL velocity over ground, rotated to NED [m/s] (what LOCAL_POSITION_NED vx/vy/vz carry).
    pub vel_north_mps: f64,
    pub vel_east_mps: f64,
    pub vel_down_mps: f64,
    /// Dead-reckoned north/east [m]; depth from pressure [m].
    pub north_m: f64,
    pub east_m: f64,
    pub depth_m: f64,
    /// Absolute pressure at depth [hPa] (SCALED_PRESSURE).
    pub pressure_hpa: f64,
    /// Actuator feedback [rad] and shaft speed [rpm] (SERVO_OUTPUT_RAW).
    pub rudder_rad: f64,
    pub stern_plane_rad: f64,
    pub shaft_rpm: f64,
}
