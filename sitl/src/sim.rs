//! Plant + sensors + autopilot stepped on the simulated clock, and the truth log.
//!
//! One [`Sim::step`] is one fixed RK4 step of the plant (`physics_hz`, default 100 Hz). Every
//! `physics_hz / control_hz` steps (default 2: control at 50 Hz) the sensors measure the plant and the
//! autopilot computes new actuator demands, which are held for the whole control period (zero-order
//! hold, like a real autopilot's output). Simulated time is an integer number of microseconds,
//! `steps × 1e6 / physics_hz`, computed from the step count rather than accumulated, so it is exact
//! and never drifts; the control period in seconds handed to the autopilot is derived from it.
//! `physics_hz` must be a multiple of `control_hz` (otherwise [`SimError::Setup`]).
//!
//! Determinism: nothing here reads the wall clock or iterates a hash map; the only randomness is the
//! sensors' ChaCha8 streams seeded from `SimConfig.seed` (stream 0 the sensor noise and biases,
//! streams 1 and 2 the DVL model's, `sensors::dvl`). The same configuration and the same inputs
//! (commands, companion setpoints at the same simulated times) therefore give bit-identical states,
//! which [`Sim::state_hash`] (FNV-1a over the bits of the 17 plant states, the held actuator demand,
//! the mission seq and the time) lets tests and the vehicle module compare.
//!
//! Truth log (`SimConfig.truth_log`): a CSV, one row per physics step (the state at the start of the
//! step and the demands applied during it), with a header row. Columns, SI units and radians:
//!
//! | column | meaning |
//! |---|---|
//! | `time_s` | simulated time [s] |
//! | `u v w p q r x y z phi theta psi delta_r delta_s delta_bp delta_bs n_rpm` | the 17 plant states (as `auv-sitl xdot`) |
//! | `mission_seq` | MISSION_CURRENT seq |
//! | `mission_state` | MISSION_STATE value (1 none … 3 active, 4 paused, 5 complete) |
//! | `mode` | 0 MANUAL, 1 HOLD, 2 MISSION ([`truth_mode`]) |
//! | `armed` | 0/1 |
//! | `speed_source` | 0 own cruise-speed control, 1 companion |
//! | `sp_kind` | last companion setpoint received: 0 none, 1 thrust [N], 2 speed [m/s] |
//! | `sp_value` | its value (NaN when none) |
//! | `sp_time_s` | simulated time it arrived [s] (NaN when none) |
//! | `thrust_cmd_n` | thrust demand [N] |
//! | `delta_r_cmd delta_s_cmd n_cmd_rpm` | actuator demands [rad, rad, rpm] |
//! | `psi_cmd depth_cmd_m theta_cmd speed_cmd_mps` | guidance commands (NaN when not controlled) |
//! | `cross_track_m` | LOS cross-track error of the current leg [m] |
//! | `dvl_locked` | 1 while the DVL has bottom lock (as of its latest ping), else 0 (`sensors::dvl`) |
//! | `altitude_m` | true altitude above the bottom, `bottom_depth_m − z` [m] |
//!
//! `u v w` are velocities over ground (earth-relative, in body axes: the plant's ν, `plant` module
//! docs), what a DVL in bottom track measures; the water-relative ν_r is not logged. The DVL columns
//! come last so that readers finding columns by name (`auvspeed report`) read older logs and these.
//!
//! With [`SimConfig::truth_log_every`] = N only every N-th physics step is written (a decimated log).
//!
//! The same rows can be kept in memory instead of (or beside) the file ([`SimConfig::truth_memory`],
//! [`Sim::take_truth`], one [`TruthRow`] per logged step): a campaign of thousands of missions then
//! never writes or parses a CSV. The file is these rows printed with `{}` (shortest round-trip), so
//! both carry the same bits.
//!
//! The writer is buffered; it is flushed by [`Sim::finish`] (which reports any I/O error) or on drop.
//! A write error stops the log (logged once) rather than the simulation; `finish` returns it.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::PathBuf;

use vehicle_file::VehicleFile;

use crate::autopilot::{Autopilot, Event, SpeedSetpoint, SpeedSource};
use crate::mission::{self, CMD_NAV_WAYPOINT, FRAME_GLOBAL, FRAME_GLOBAL_RELATIVE_ALT, Home, MissionItem};
use crate::plant::{ActuatorCmd, Current, Plant, PlantState};
use crate::sensors::dvl::{DvlConfig, DvlConfigError, DvlPing};
use crate::sensors::{Measurements, SensorNoise, Sensors};

#[derive(Debug, Clone)]
pub struct SimConfig {
    pub vehicle_file: PathBuf,
    pub seed: u64,
    /// Sensors without noise or bias.
    pub truth_sensors: bool,
    /// The sensors' 1σ noise and bias figures (default [`SensorNoise::default`]; ignored with
    /// `truth_sensors`). A figure set to 0 still draws its numbers, so the other channels' noise is
    /// the same draw for draw (error budgets remove one sensor's noise this way).
    pub noise: SensorNoise,
    pub current: Current,
    pub home: Home,
    /// Physics rate [Hz] (RK4 step = 1/rate); default 100.
    pub physics_hz: u32,
    /// Autopilot/control rate [Hz]; the lockstep control period; default 50.
    pub control_hz: u32,
    /// Published ±20° / 1500 rpm actuator limits instead of the paper's.
    pub mss_limits: bool,
    /// Which equations the plant evaluates (`auv-sitl --plant-form`).
    pub plant_form: crate::plant::PlantForm,
    pub truth_log: Option<PathBuf>,
    /// Write one truth-log row every this many physics steps (1: every step, the default; 10 at
    /// 100 Hz: a 10 Hz log). Rows are the steps whose index is a multiple of it, so t = 0 is always
    /// logged. Added for `auvspeed demo`, whose three full missions would otherwise log ~150 MB each.
    pub truth_log_every: u32,
    /// Seeded scaling of the plant's hydrodynamic derivatives (campaigns: model error the
    /// companion does not know about); `None`: the vehicle file as it is.
    pub hydro_perturbation: Option<crate::plant::HydroPerturbation>,
    /// Keep the truth-log rows in memory ([`Sim::take_truth`]), at the same `truth_log_every`.
    pub truth_memory: bool,
    /// The DVL: ping rate, bottom-track range, dropout episodes (`sensors::dvl`). What the Sim
    /// flies, exactly: `auv-sitl` fills it from the vehicle file's `[dvl]` table and
    /// `--dvl-dropouts` ([`DvlConfig::from_vehicle`] for the table); a caller building a
    /// `SimConfig` itself sets it (the default: 5 Hz, 0.7–90 m, no dropouts).
    pub dvl: DvlConfig,
    /// Depth of the sea floor under the whole run [m] (flat bottom); default 200 m
    /// ([`crate::sensors::dvl::DEFAULT_BOTTOM_DEPTH_M`], Table 1's floor).
    pub bottom_depth_m: f64,
}

/// Monterey Bay, NPS's home waters; `params/missions/adcp_sss.waypoints` uses the same home.
pub const DEFAULT_HOME: Home = Home { lat_deg: 36.8, lon_deg: -121.9 };

impl SimConfig {
    /// Defaults: seed 1, noisy sensors, current 0.25 m/s towards +x (north), home 36.8 N 121.9 W,
    /// physics 100 Hz, control 50 Hz, the paper's actuator limits, the physics form of the plant
    /// ([`crate::plant::PlantForm::Physics`]), no truth log.
    pub fn new(vehicle_file: PathBuf) -> Self {
        Self {
            vehicle_file,
            seed: 1,
            truth_sensors: false,
            noise: SensorNoise::default(),
            current: Current { speed_mps: 0.25, direction_rad: 0.0, vertical_mps: 0.0 },
            home: DEFAULT_HOME,
            physics_hz: 100,
            control_hz: 50,
            mss_limits: false,
            plant_form: crate::plant::PlantForm::Physics,
            truth_log: None,
            truth_log_every: 1,
            hydro_perturbation: None,
            truth_memory: false,
            dvl: DvlConfig::default(),
            bottom_depth_m: crate::sensors::dvl::DEFAULT_BOTTOM_DEPTH_M,
        }
    }

    /// [`SimConfig::new`] with the workspace's `params/vehicles/nps_auv.toml` (located from this
    /// crate's manifest directory, for tests and benches).
    pub fn default_nps_auv() -> Self {
        Self::new(PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../params/vehicles/nps_auv.toml")))
    }
}

#[derive(Debug, thiserror::Error)]
pub enum SimError {
    #[error("{0}")]
    Setup(String),
    #[error("truth log: {0}")]
    Io(#[from] std::io::Error),
    /// A DVL setting (or `bottom_depth_m`) that cannot be flown; names the field.
    #[error("DVL: {0}")]
    Dvl(#[from] DvlConfigError),
}

pub struct Sim {
    cfg: SimConfig,
    plant: Plant,
    state: PlantState,
    sensors: Sensors,
    autopilot: Autopilot,
    cmd: ActuatorCmd,
    meas: Measurements,
    steps: u64,
    time_us: u64,
    dt_s: f64,
    control_dt_s: f64,
    steps_per_control: u32,
    log: Option<BufWriter<File>>,
    log_error: Option<std::io::Error>,
    /// `Some`: the rows of [`SimConfig::truth_memory`].
    rows: Option<Vec<TruthRow>>,
}

/// The truth log's `mode` codes (the `mode` column of the module docs): [`Sim::truth_row`] writes
/// them and the log's readers (auvspeed's report and campaign) compare with them, so they are
/// written here only.
pub mod truth_mode {
    use crate::autopilot::Mode;

    /// [`Mode::Manual`].
    pub const MANUAL: u8 = 0;
    /// [`Mode::Hold`].
    pub const HOLD: u8 = 1;
    /// [`Mode::Mission`].
    pub const MISSION: u8 = 2;

    /// The code of `mode`.
    pub const fn code(mode: Mode) -> u8 {
        match mode {
            Mode::Manual => MANUAL,
            Mode::Hold => HOLD,
            Mode::Mission => MISSION,
        }
    }
}

/// Number of truth-log columns ([`LOG_HEADER`]).
pub const TRUTH_COLUMNS: usize = 37;

/// One truth-log row: the columns of [`LOG_HEADER`], in order, as numbers (integers and flags as
/// their value: `mission_seq`, `mission_state`, `mode`, `armed`, `speed_source`, `sp_kind`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruthRow(pub [f64; TRUTH_COLUMNS]);

impl TruthRow {
    /// The value of column `name` of [`LOG_HEADER`].
    pub fn get(&self, name: &str) -> Option<f64> {
        LOG_HEADER.split(',').position(|c| c == name).map(|i| self.0[i])
    }
    /// The bits of every column: rows compare bit for bit (NaN included) through this.
    pub fn bits(&self) -> [u64; TRUTH_COLUMNS] {
        self.0.map(f64::to_bits)
    }
}

impl std::fmt::Debug for Sim {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Sim").field("time_us", &self.time_us).field("state", &self.state).finish_non_exhaustive()
    }
}

impl Sim {
    pub fn new(cfg: SimConfig) -> Result<Sim, SimError> {
        Self::check_config(&cfg)?;
        let vehicle = VehicleFile::load(&cfg.vehicle_file).map_err(|e| SimError::Setup(e.to_string()))?;
        Self::with_vehicle(cfg, &vehicle)
    }

    fn check_config(cfg: &SimConfig) -> Result<(), SimError> {
        if cfg.physics_hz == 0 || cfg.control_hz == 0 {
            return Err(SimError::Setup(format!("physics_hz {} and control_hz {} must be > 0", cfg.physics_hz, cfg.control_hz)));
        }
        if !cfg.physics_hz.is_multiple_of(cfg.control_hz) {
            return Err(SimError::Setup(format!("physics_hz {} must be a multiple of control_hz {}", cfg.physics_hz, cfg.control_hz)));
        }
        if cfg.truth_log_every == 0 {
            return Err(SimError::Setup("truth_log_every must be >= 1".into()));
        }
        let c = cfg.current;
        if !(c.speed_mps.is_finite() && c.direction_rad.is_finite() && c.vertical_mps.is_finite()) {
            return Err(SimError::Setup(format!("current {c:?} must be finite")));
        }
        if !(cfg.home.lat_deg.is_finite()
            && cfg.home.lat_deg.abs() < 90.0
            && cfg.home.lon_deg.is_finite()
            && cfg.home.lon_deg.abs() <= 180.0)
        {
            return Err(SimError::Setup(format!("home {:?} is not a valid position", cfg.home)));
        }
        if let Some(name) = cfg.noise.invalid_field() {
            return Err(SimError::Setup(format!("sensor noise {name}: must be finite and >= 0")));
        }
        cfg.dvl.validate(cfg.control_hz)?;
        if !(cfg.bottom_depth_m.is_finite() && cfg.bottom_depth_m > 0.0 && cfg.bottom_depth_m <= 11_000.0) {
            return Err(SimError::Dvl(DvlConfigError {
                field: "bottom_depth_m".into(),
                value: cfg.bottom_depth_m.to_string(),
                reason: "must be > 0 and at most 11 000 m".into(),
            }));
        }
        Ok(())
    }

    /// [`Sim::new`] with the vehicle file already read (`cfg.vehicle_file` is not read): the fuzz
    /// targets build a vehicle per input, and parsing the TOML would be most of its time.
    pub fn with_vehicle(cfg: SimConfig, vehicle: &VehicleFile) -> Result<Sim, SimError> {
        Self::check_config(&cfg)?;
        let perturbed;
        let vehicle = match &cfg.hydro_perturbation {
            Some(p) => {
                perturbed =
                    p.apply(vehicle).ok_or_else(|| SimError::Setup(format!("hydro perturbation rel {}: must be in (0, 1)", p.rel)))?;
                &perturbed
            }
            None => vehicle,
        };
        let plant = if cfg.mss_limits { Plant::with_mss_limits(vehicle) } else { Plant::new(vehicle) };
        let plant = plant.map_err(|e| SimError::Setup(e.to_string()))?.with_form(cfg.plant_form);
        let state =
            initial_state(&plant, f64::from(crate::autopilot::params::TABLE[crate::autopilot::params::P::CRUISE_SPEED as usize].default));
        let mut sensors = Sensors::with_dvl(cfg.noise, cfg.seed, cfg.truth_sensors, &state, cfg.dvl.clone(), cfg.bottom_depth_m)
            .with_water_layer(cfg.current.ned_mps());
        let meas = sensors.measure(&state, 0, 0.0);
        let autopilot = Autopilot::new(cfg.home, &plant);
        let log = match &cfg.truth_log {
            Some(path) => {
                let mut w = BufWriter::new(File::create(path)?);
                writeln!(w, "{}", LOG_HEADER)?;
                Some(w)
            }
            None => None,
        };
        let steps_per_control = cfg.physics_hz / cfg.control_hz;
        let cfg_truth_memory = cfg.truth_memory;
        Ok(Sim {
            dt_s: 1.0 / f64::from(cfg.physics_hz),
            control_dt_s: f64::from(steps_per_control) / f64::from(cfg.physics_hz),
            steps_per_control,
            cfg,
            plant,
            state,
            sensors,
            autopilot,
            cmd: ActuatorCmd::default(),
            meas,
            steps: 0,
            time_us: 0,
            log,
            log_error: None,
            rows: cfg_truth_memory.then(Vec::new),
        })
    }
    /// Simulated time since boot [µs] (every time_boot_ms on the wire comes from here).
    pub fn time_us(&self) -> u64 {
        self.time_us
    }
    /// Advance one physics step (and the autopilot when its period is due); events are appended.
    pub fn step(&mut self, events: &mut Vec<Event>) {
        if self.steps.is_multiple_of(u64::from(self.steps_per_control)) {
            self.cmd = self.autopilot.update(&self.meas, self.time_us, self.control_dt_s, events);
        }
        if (self.log.is_some() || self.rows.is_some()) && self.steps.is_multiple_of(u64::from(self.cfg.truth_log_every)) {
            self.log_row();
        }
        self.plant.step_rk4(&mut self.state, &self.cmd, &self.cfg.current, self.dt_s);
        self.steps += 1;
        self.time_us = step_time_us(self.steps, self.cfg.physics_hz);
        if self.steps.is_multiple_of(u64::from(self.steps_per_control)) {
            self.meas = self.sensors.measure(&self.state, self.time_us, self.control_dt_s);
        }
    }
    /// Physics steps per control period.
    pub fn steps_per_control(&self) -> u32 {
        self.steps_per_control
    }
    pub fn truth(&self) -> &PlantState {
        &self.state
    }
    pub fn measurements(&self) -> &Measurements {
        &self.meas
    }
    pub fn autopilot(&self) -> &Autopilot {
        &self.autopilot
    }
    pub fn autopilot_mut(&mut self) -> &mut Autopilot {
        &mut self.autopilot
    }
    /// A hash of the full true state (bit-exact determinism checks): FNV-1a over the bits of the 17
    /// plant states, the held actuator demand, the mission seq and the time.
    pub fn state_hash(&self) -> u64 {
        let s = &self.state;
        let mut h = Fnv1a::new();
        let cmd = &self.cmd;
        for v in s.to_array().into_iter().chain([cmd.delta_r_rad, cmd.delta_s_rad, cmd.delta_bp_rad, cmd.delta_bs_rad, cmd.n_rpm]) {
            h.write_u64(v.to_bits());
        }
        h.write_u64(u64::from(self.autopilot.current_seq()));
        h.write_u64(self.time_us);
        h.finish()
    }

    // ---- additions to the skeleton API ----

    /// The configuration the sim was built with.
    pub fn config(&self) -> &SimConfig {
        &self.cfg
    }
    /// The plant (coefficients, propeller map, limits).
    pub fn plant(&self) -> &Plant {
        &self.plant
    }
    /// The current.
    pub fn current(&self) -> &Current {
        &self.cfg.current
    }
    /// The actuator demand held during the current control period.
    pub fn actuator_cmd(&self) -> &ActuatorCmd {
        &self.cmd
    }
    /// The physics step [s].
    pub fn dt_s(&self) -> f64 {
        self.dt_s
    }
    /// Physics steps taken.
    pub fn steps(&self) -> u64 {
        self.steps
    }
    /// The sensor suite (biases drawn for this run).
    pub fn sensors(&self) -> &Sensors {
        &self.sensors
    }
    /// An external velocity for the autopilot's dead reckoning (the companion's through a DVL
    /// dropout, `sensors::aiding`), rotated to NED with the attitude measured at this tick; it
    /// changes the velocity from the next control tick on.
    pub fn aid_velocity(
        &mut self,
        sample: &crate::sensors::aiding::AidSample,
    ) -> Result<crate::sensors::aiding::AidOutcome, crate::sensors::aiding::AidRejection> {
        let m = &self.meas;
        self.sensors.aid_velocity(sample, m.roll_rad, m.pitch_rad, m.yaw_rad)
    }
    /// The DVL ping of the current control tick, if it pinged at this tick (`sensors::dvl`).
    pub fn dvl_ping_now(&self) -> Option<&DvlPing> {
        self.sensors.dvl_ping().filter(|p| p.time_us == self.meas.time_us && self.meas.time_us == self.time_us)
    }
    /// Replaces the true state (an initial condition other than rest at the origin); dead reckoning
    /// keeps integrating from where it was, so call it before the first step.
    pub fn set_truth(&mut self, s: PlantState) {
        self.state = s;
        self.sensors =
            Sensors::with_dvl(self.cfg.noise, self.cfg.seed, self.cfg.truth_sensors, &s, self.cfg.dvl.clone(), self.cfg.bottom_depth_m)
                .with_water_layer(self.cfg.current.ned_mps());
        self.meas = self.sensors.measure(&s, self.time_us, 0.0);
    }
    /// Runs one control period (`steps_per_control` physics steps): the lockstep unit, one companion
    /// setpoint per period.
    pub fn step_control_period(&mut self, events: &mut Vec<Event>) {
        for _ in 0..self.steps_per_control {
            self.step(events);
        }
    }
    /// Flushes the truth log and reports the first I/O error it met, if any.
    pub fn finish(&mut self) -> Result<(), SimError> {
        if let Some(e) = self.log_error.take() {
            self.log = None;
            return Err(SimError::Io(e));
        }
        if let Some(w) = self.log.as_mut() {
            w.flush()?;
        }
        Ok(())
    }

    /// The truth-log row of the current step (state at its start, demands applied during it).
    pub fn truth_row(&self) -> TruthRow {
        let s = &self.state;
        let ap = &self.autopilot;
        let g = ap.guidance();
        let (sp_kind, sp_value, sp_time_s) = match ap.last_companion_setpoint() {
            None => (0.0, f64::NAN, f64::NAN),
            Some((SpeedSetpoint::ThrustN(v), t)) => (1.0, v, t as f64 * 1e-6),
            Some((SpeedSetpoint::SpeedMps(v), t)) => (2.0, v, t as f64 * 1e-6),
        };
        let mode = f64::from(truth_mode::code(ap.mode()));
        let source = match ap.speed_source() {
            SpeedSource::Cruise => 0.0,
            SpeedSource::Companion => 1.0,
        };
        let mut r = [0.0; TRUTH_COLUMNS];
        r[0] = self.time_us as f64 * 1e-6;
        // the 17 plant states in `PlantState::NAMES` order, then the autopilot's view
        r[1..18].copy_from_slice(&s.to_array());
        let tail = [
            f64::from(ap.current_seq()),
            f64::from(ap.mission_state() as u8),
            mode,
            f64::from(u8::from(ap.armed())),
            source,
            sp_kind,
            sp_value,
            sp_time_s,
            g.thrust_n,
            self.cmd.delta_r_rad,
            self.cmd.delta_s_rad,
            self.cmd.n_rpm,
            g.heading_cmd_rad,
            g.depth_cmd_m,
            g.pitch_cmd_rad,
            g.speed_cmd_mps,
            g.cross_track_m,
            f64::from(u8::from(self.sensors.dvl_locked())),
            self.sensors.bottom_depth_m() - s.z,
        ];
        r[18..].copy_from_slice(&tail);
        TruthRow(r)
    }

    /// The rows kept so far by [`SimConfig::truth_memory`] (empty without it); later rows start anew.
    pub fn take_truth(&mut self) -> Vec<TruthRow> {
        self.rows.as_mut().map(std::mem::take).unwrap_or_default()
    }

    fn log_row(&mut self) {
        let row = self.truth_row();
        if let Some(rows) = self.rows.as_mut() {
            rows.push(row);
        }
        let Some(w) = self.log.as_mut() else { return };
        // `{}` of an f64 is its shortest round-trip form, and integers print without a fraction
        let r = (|| {
            write!(w, "{}", row.0[0])?;
            for v in &row.0[1..] {
                write!(w, ",{v}")?;
            }
            writeln!(w)
        })();
        if let Err(e) = r {
            tracing::error!(error = %e, "truth log write failed; truth logging stopped");
            self.log = None;
            self.log_error = Some(e);
        }
    }
}

impl Drop for Sim {
    fn drop(&mut self) {
        if let Some(w) = self.log.as_mut()
            && let Err(e) = w.flush()
        {
            tracing::error!(error = %e, "truth log flush failed");
        }
    }
}

/// The truth log's header row (see the module documentation).
pub const LOG_HEADER: &str = "time_s,u,v,w,p,q,r,x,y,z,phi,theta,psi,delta_r,delta_s,delta_bp,delta_bs,n_rpm,\
mission_seq,mission_state,mode,armed,speed_source,sp_kind,sp_value,sp_time_s,thrust_cmd_n,\
delta_r_cmd,delta_s_cmd,n_cmd_rpm,psi_cmd,depth_cmd_m,theta_cmd,speed_cmd_mps,cross_track_m,dvl_locked,altitude_m";

/// The initial state: at the origin, at the surface, heading north, straight and level at `speed_mps`
/// with the shaft at the speed the autopilot's feed-forward would demand (CRUISE_FF·u²). Starting
/// underway, as the paper's runs do, rather than at rest: the published propeller law
/// (η = 0.012·n/u, force ∝ u_r²) gives no thrust at u = u_current, so a vehicle at rest in a current
/// never gets going in this model. [`Sim::set_truth`] sets any other initial condition.
pub fn initial_state(plant: &Plant, speed_mps: f64) -> PlantState {
    let ff = f64::from(crate::autopilot::params::TABLE[crate::autopilot::params::P::CRUISE_FF as usize].default);
    PlantState { u: speed_mps, n_rpm: plant.thrust_to_rpm(ff * speed_mps * speed_mps), ..PlantState::default() }
}

fn step_time_us(steps: u64, physics_hz: u32) -> u64 {
    // exact for any rate dividing 1e6; otherwise truncated, but never accumulating an error
    ((u128::from(steps) * 1_000_000) / u128::from(physics_hz)) as u64
}

struct Fnv1a(u64);

impl Fnv1a {
    fn new() -> Self {
        Fnv1a(0xcbf2_9ce4_8422_2325)
    }
    fn write_u64(&mut self, v: u64) {
        for b in v.to_le_bytes() {
            self.0 ^= u64::from(b);
            self.0 = self.0.wrapping_mul(0x0100_0000_01b3);
        }
    }
    fn finish(&self) -> u64 {
        self.0
    }
}

/// The Table 1 comb (docs/paper-map.md §4; m, local NED; the first column is the start = home).
pub const TABLE1_NED_M: [[f64; 3]; 16] = [
    [0.0, 0.0, 0.0],
    [100.0, 0.0, 0.0],
    [300.0, 0.0, 170.0],
    [300.0, 1000.0, 170.0],
    [450.0, 1000.0, 170.0],
    [450.0, 0.0, 170.0],
    [600.0, 0.0, 170.0],
    [600.0, 1000.0, 170.0],
    [750.0, 1000.0, 170.0],
    [750.0, 0.0, 170.0],
    [900.0, 0.0, 170.0],
    [900.0, 1000.0, 170.0],
    [1050.0, 1000.0, 170.0],
    [1050.0, 0.0, 170.0],
    [1150.0, 0.0, 170.0],
    [1350.0, 0.0, 0.0],
];

/// The Table 1 mission as mission items: item 0 the home position (frame 0), items 1–15 the
/// waypoints (frame 3, z = −depth, lat/lon from [`Home::to_lat_lon`] truncated to 1e-7°), acceptance
/// radius 0 (the autopilot's WP_RADIUS_M). Returns None only if `home` is not a valid position.
pub fn table1_mission(home: &Home) -> Option<Vec<MissionItem>> {
    mission_from_ned(home, &TABLE1_NED_M)
}

/// Points [north, east, depth] [m] from `home` as a mission: item 0 (the first point, frame 0) the
/// home position, the others NAV_WAYPOINTs in frame 3 at z = −depth, lat/lon from
/// [`Home::to_lat_lon`] truncated to 1e-7°, acceptance radius 0 (the autopilot's WP_RADIUS_M). None
/// only if a point is not a valid position.
pub fn mission_from_ned(home: &Home, points_ned_m: &[[f64; 3]]) -> Option<Vec<MissionItem>> {
    points_ned_m
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let (lat, lon) = home.to_lat_lon(p[0], p[1]);
            Some(MissionItem {
                seq: u16::try_from(i).ok()?,
                frame: if i == 0 { FRAME_GLOBAL } else { FRAME_GLOBAL_RELATIVE_ALT },
                command: CMD_NAV_WAYPOINT,
                current: i == 0,
                autocontinue: true,
                param1: 0.0,
                param2: 0.0,
                param3: 0.0,
                param4: 0.0,
                x: mission::deg_to_e7(lat)?,
                y: mission::deg_to_e7(lon)?,
                z: -(p[2] as f32),
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn time_is_exact_integer_microseconds() {
        assert_eq!(step_time_us(1, 100), 10_000);
        assert_eq!(step_time_us(360_000, 100), 3_600_000_000);
        assert_eq!(step_time_us(3, 300), 10_000);
    }

    #[test]
    fn table1_items_round_trip_through_the_geodesy() {
        let items = table1_mission(&DEFAULT_HOME).expect("valid home");
        assert_eq!(items.len(), 16);
        let lim = mission::MissionLimits::default();
        for (it, p) in items.iter().zip(TABLE1_NED_M.iter()).skip(1) {
            it.validate(&lim).expect("valid item");
            let n = DEFAULT_HOME.item_ned(it);
            assert!((n.north_m - p[0]).abs() < 0.02 && (n.east_m - p[1]).abs() < 0.02 && n.down_m == p[2], "{n:?} vs {p:?}");
        }
    }

    #[test]
    fn decimated_truth_log_writes_every_nth_step() {
        let path = std::env::temp_dir().join(format!("auv-sitl-truth-every-{}.csv", std::process::id()));
        let mut cfg = SimConfig::default_nps_auv();
        cfg.truth_log = Some(path.clone());
        cfg.truth_log_every = 5;
        let mut sim = Sim::new(cfg).expect("sim");
        let mut ev = Vec::new();
        for _ in 0..20 {
            sim.step(&mut ev);
        }
        sim.finish().expect("flush");
        drop(sim);
        let text = std::fs::read_to_string(&path).expect("log");
        let _ = std::fs::remove_file(&path);
        let times: Vec<f64> = text.lines().skip(1).map(|l| l.split(',').next().and_then(|t| t.parse().ok()).unwrap_or(f64::NAN)).collect();
        assert_eq!(times.len(), 4, "{times:?}");
        for (t, want) in times.iter().zip([0.0, 0.05, 0.1, 0.15]) {
            assert!((t - want).abs() < 1e-9, "steps 0, 5, 10, 15 at 100 Hz: {times:?}");
        }
        let mut cfg = SimConfig::default_nps_auv();
        cfg.truth_log_every = 0;
        assert!(matches!(Sim::new(cfg), Err(SimError::Setup(_))));
    }

    #[test]
    fn bad_rates_are_refused() {
        let mut cfg = SimConfig::default_nps_auv();
        cfg.control_hz = 30;
        assert!(matches!(Sim::new(cfg), Err(SimError::Setup(_))));
        let mut cfg = SimConfig::default_nps_auv();
        cfg.physics_hz = 0;
        assert!(matches!(Sim::new(cfg), Err(SimError::Setup(_))));
    }
}
