//! One mission run as a library function ([`run_mission`]): the bundled `auv-sitl` vehicle in
//! lockstep, a ground station that uploads the mission, arms and sets MISSION, and the companion with
//! one strategy, all speaking MAVLink 2; the run's truth (from the Sim, in memory), the companion's
//! NAMED_VALUE_FLOAT estimates (as the ground station heard them), its Table 2 metrics and manifest.
//! `auvspeed demo` runs it once per strategy; a campaign runs it thousands of times, so nothing is
//! written unless [`RunSpec::out_dir`] asks for it.
//!
//! Two transports carry the same MAVLink bytes ([`Transport`]):
//! - [`Transport::Udp`] ([`udp`]): the vehicle thread on two loopback `udpin` links, the shared
//!   `auv_mavlink::gcs::Gcs` on a UDP socket and the companion task on `udpout`, on a tokio runtime of
//!   the run's own: what a real deployment does, kernel included.
//! - [`Transport::Memory`] (the `memory` submodule): the same vehicle core, companion state machine and ground
//!   station joined by in-process byte queues, stepped on the calling thread (`docs/mavlink.md`,
//!   "Memory transport").
//!
//! Given the same spec, both give the same trajectory bit for bit (lockstep; no wall-clock value
//! reaches the simulation): `tests/memory_link.rs` checks it.
//!
//! **Error-budget switches** (docs/observer-dvl.md, "The error budget"; all off by default, and off
//! they change nothing): [`RunSpec::plant_form`] selects the plant's equations; with
//! [`CompanionCurrent::Known`] the companion is told the plant's current instead of estimating it;
//! [`ActuatorFeed`] replaces the τ the companion decodes from SERVO_OUTPUT_RAW by the values before
//! the pulses' rounding, or by the plant's own propeller force and fin positions, taken from the Sim
//! at the sample's tick (memory transport only: it reads the Sim in-process);
//! [`RunSpec::sensor_noise`] sets the sensors' figures one by one; [`RunSpec::observer_options`]
//! switches the T-S observer's exact f and filtered hold ([`companion::ObserverOptions`]).

mod memory;
pub mod udp;

use std::path::PathBuf;
use std::time::Duration;

use auv_sitl::mission::MissionItem;
use auv_sitl::sim::TruthRow;
use mavlink::dialects::common::NAMED_VALUE_FLOAT_DATA;

use crate::companion::{self, ObserverKind};
use crate::report::ReportError;
use crate::report::data::{RunManifest, RunPaths, write_estimates};
use crate::report::metrics::{self, EstimateSample, MissionGeometry, RunMetrics, TruthSample};
use crate::speed::StrategyKind;

/// How the vehicle, the companion and the ground station are joined (`--link memory|udp`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, Default)]
pub enum Transport {
    /// In-process byte queues, single-threaded: the same MAVLink 2 frames without the kernel.
    #[default]
    Memory,
    /// Loopback UDP sockets (the vehicle's own thread, the companion and ground station on tokio).
    Udp,
}

/// A perturbed plant: hydrodynamic derivatives ×(1+ε), ε ~ U(−rel, rel) drawn from `seed`; the
/// companion keeps the nominal model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Perturbation {
    pub seed: u64,
    pub rel: f64,
}

/// How the companion knows the current (an error-budget switch; [`RunSpec::companion_current`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum CompanionCurrent {
    /// From the observer's unknown input (the companion as it runs).
    #[default]
    Estimated,
    /// The plant's current, exactly ([`companion::Core::set_known_current`]).
    Known,
}

/// What the companion takes as τ = [X_prop, δr, δs] (an error-budget switch;
/// [`RunSpec::actuator_feed`]). The vehicle's SERVO_OUTPUT_RAW is sent and checked as always; the
/// other feeds replace the decoded values ([`companion::Core::replace_actuators`]) with numbers read
/// from the Sim at the same tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ActuatorFeed {
    /// SERVO_OUTPUT_RAW decoded: thrust at the measured shaft speed with no current, in 2 N steps
    /// (1 µs of servo3), fins in 0.06° steps.
    #[default]
    Servo,
    /// What the vehicle encodes, before the 1 µs rounding: the same measured shaft speed and fin
    /// positions (noise included), not quantised.
    Unquantised,
    /// The plant's own: the propeller thrust X_prop acting on the true state, through the water
    /// ([`auv_sitl::plant::Plant::propeller_force_n`], the current's effect on the propeller
    /// included), and the true fin positions; no noise, no rounding.
    Plant,
}

/// Everything one run needs (see [`RunSpec::new`] for the defaults).
#[derive(Debug, Clone)]
pub struct RunSpec {
    /// Label for progress and errors ("switching", or a campaign key).
    pub name: String,
    pub strategy: StrategyKind,
    /// Companion parameters (.parm).
    pub params_file: PathBuf,
    /// Applied after `params_file` and `estimates_hz` (SPD_CRUISE, THR_CRUISE, SPD_NVF_HZ ...), each
    /// validated by the parameter table.
    pub overrides: Vec<(String, f64)>,
    /// Vehicle coefficient file (plant and observer model).
    pub vehicle: PathBuf,
    /// LMI observer gains.
    pub gains: PathBuf,
    pub observer: ObserverKind,
    pub mission: Vec<MissionItem>,
    /// Where the mission came from (for the manifest).
    pub mission_file: String,
    /// Seed of the sensor noise.
    pub seed: u64,
    /// Noise-free sensors.
    pub truth_sensors: bool,
    pub current: auv_sitl::plant::Current,
    pub perturbation: Option<Perturbation>,
    pub transport: Transport,
    /// Simulated time after which an incomplete mission fails [s].
    pub timeout_s: f64,
    /// Simulated time run after mission completion [s].
    pub tail_s: f64,
    /// Truth sampling rate [Hz] (a divisor of the 100 Hz physics rate, at most 50).
    pub log_hz: u32,
    /// SPD_NVF_HZ: the companion's estimate rate [Hz].
    pub estimates_hz: f64,
    /// Some: write truth.csv, estimates.csv, speed.parm, run.toml (+ vehicle.tlog if `tlog`) there.
    pub out_dir: Option<PathBuf>,
    pub tlog: bool,
    /// The SITL's DVL (rate, range, dropout episodes); None: `SimConfig`'s default (5 Hz,
    /// 0.7–90 m, no dropouts).
    pub dvl: Option<auv_sitl::sensors::dvl::DvlConfig>,
    /// Which equations the plant evaluates (`auv-sitl --plant-form`); default the physics form.
    pub plant_form: auv_sitl::plant::PlantForm,
    /// Error budget: how the companion knows the current (default: estimated).
    pub companion_current: CompanionCurrent,
    /// Error budget: what the companion takes as τ (default: SERVO_OUTPUT_RAW decoded).
    pub actuator_feed: ActuatorFeed,
    /// Error budget: the sensors' noise and bias figures (None: the SITL's defaults; ignored with
    /// `truth_sensors`).
    pub sensor_noise: Option<auv_sitl::sensors::SensorNoise>,
    /// The T-S observer's switches outside the parameter table (default: none).
    pub observer_options: companion::ObserverOptions,
}

impl RunSpec {
    /// The demo's defaults: `params/speed.parm`, the NPS AUV, the LMI gains and the T-S observer,
    /// seed 1, noisy sensors, 0.25 m/s current towards north, no perturbation, the memory transport,
    /// 8000 s timeout, 30 s tail, 10 Hz truth, 5 Hz estimates, nothing written.
    pub fn new(strategy: StrategyKind, mission: Vec<MissionItem>, mission_file: String) -> Self {
        RunSpec {
            name: strategy.name(),
            strategy,
            params_file: PathBuf::from("params/speed.parm"),
            overrides: Vec::new(),
            vehicle: PathBuf::from("params/vehicles/nps_auv.toml"),
            gains: PathBuf::from("params/observer_gains.toml"),
            observer: ObserverKind::Ts,
            mission,
            mission_file,
            seed: 1,
            truth_sensors: false,
            current: auv_sitl::plant::Current { speed_mps: 0.25, direction_rad: 0.0, vertical_mps: 0.0 },
            perturbation: None,
            transport: Transport::default(),
            timeout_s: 8000.0,
            tail_s: 30.0,
            log_hz: 10,
            estimates_hz: 5.0,
            out_dir: None,
            tlog: true,
            dvl: None,
            plant_form: auv_sitl::plant::PlantForm::Physics,
            companion_current: CompanionCurrent::Estimated,
            actuator_feed: ActuatorFeed::Servo,
            sensor_noise: None,
            observer_options: companion::ObserverOptions::default(),
        }
    }
}

/// What one run gives.
#[derive(Debug, Clone)]
pub struct RunOutput {
    pub manifest: RunManifest,
    pub truth: Vec<TruthSample>,
    pub estimates: Vec<EstimateSample>,
    pub metrics: RunMetrics,
}

/// Errors that fail one run.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error("configuration: {0}")]
    Config(String),
    #[error("configuration: {0}")]
    Params(#[from] auv_mavlink::ParmError),
    #[error("configuration: {0}")]
    Url(#[source] crate::link::LinkError),
    #[error("configuration: {0}")]
    Plant(#[from] auv_sitl::plant::PlantError),
    #[error("vehicle: {0}")]
    Vehicle(#[from] auv_sitl::vehicle::VehicleError),
    #[error("companion: {0}")]
    Companion(#[from] companion::CompanionError),
    #[error("ground station: {0}")]
    Gcs(#[from] auv_mavlink::gcs::GcsError),
    #[error("ground station: {0}")]
    GcsRefused(String),
    #[error("{run}: mission not complete after {sim_s:.0} s of simulated time (--timeout-s {timeout_s:.0}); last target seq {seq}")]
    Timeout { run: String, sim_s: f64, timeout_s: f64, seq: u16 },
    #[error("{run}: the vehicle went silent for {wall:?} of wall time at t = {sim_s:.1} s simulated")]
    Silent { run: String, wall: Duration, sim_s: f64 },
    #[error(transparent)]
    Report(#[from] ReportError),
}

/// Simulated seconds run beyond the logged tail (see the stop condition of the transports).
pub(crate) const STOP_MARGIN_S: f64 = 5.0;

/// The mission's geometry in the SITL's local NED.
pub fn geometry(items: &[MissionItem], home: &auv_sitl::mission::Home) -> MissionGeometry {
    MissionGeometry {
        waypoints_ned_m: items
            .iter()
            .map(|it| {
                let n = home.item_ned(it);
                [n.north_m, n.east_m, n.down_m]
            })
            .collect(),
        first_seq: auv_sitl::autopilot::first_flown_seq(items),
    }
}

/// Length of the flown legs [m].
pub fn path_length_m(g: &MissionGeometry) -> f64 {
    (usize::from(g.first_seq) + 1..g.waypoints_ned_m.len())
        .map(|i| {
            let (a, b) = (g.waypoints_ned_m[i - 1], g.waypoints_ned_m[i]);
            ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2) + (b[2] - a[2]).powi(2)).sqrt()
        })
        .sum()
}

/// Collects NAMED_VALUE_FLOAT estimates per control tick (keyed by the tick's `time_boot_ms`).
#[derive(Default)]
pub(crate) struct EstimateLog {
    rows: std::collections::BTreeMap<u32, [Option<f64>; 12]>,
}

impl EstimateLog {
    pub(crate) fn add(&mut self, nvf: &NAMED_VALUE_FLOAT_DATA) {
        let name = nvf.name.to_str().unwrap_or("");
        let k = match name {
            "SPD_U" => 0,
            "SPD_V" => 1,
            "SPD_W" => 2,
            "SPD_Q" => 3,
            "SPD_R" => 4,
            "SPD_SIGMA" => 5,
            "SPD_UCOM" => 6,
            "SPD_THR" => 7,
            "SPD_CUR_N" => 8,
            "SPD_CUR_E" => 9,
            "SPD_UW" => 10,
            "SPD_DVL" => 11,
            _ => return,
        };
        self.rows.entry(nvf.time_boot_ms).or_default()[k] = Some(f64::from(nvf.value));
    }

    /// The ticks whose eight required values all arrived (the current, the speed through the
    /// water and the DVL flag are optional).
    pub(crate) fn samples(&self) -> Vec<EstimateSample> {
        self.rows
            .iter()
            .filter_map(|(t, r)| {
                let v: Vec<f64> = r[..8].iter().copied().collect::<Option<Vec<f64>>>()?;
                Some(EstimateSample {
                    t_s: f64::from(*t) * 1e-3,
                    x_hat: [v[0], v[1], v[2], v[3], v[4]],
                    sigma: v[5],
                    u_com_mps: v[6],
                    thrust_n: v[7],
                    current_ne_mps: r[8].zip(r[9]).map(|(n, e)| [n, e]),
                    u_water_mps: r[10],
                    dvl_used: r[11].map(|v| v > 0.5),
                })
            })
            .collect()
    }
}

/// What the spec resolves to before a transport starts.
pub(crate) struct Prepared {
    /// The companion's parameters (file, SPD_NVF_HZ, overrides).
    pub set: auv_mavlink::ParamSet,
    pub speed: crate::speed::SpeedParams,
    pub geo: MissionGeometry,
    pub plant: auv_sitl::plant::Plant,
    /// The Sim's configuration (truth kept in memory; the CSV too when writing).
    pub sim: auv_sitl::sim::SimConfig,
    pub paths: Option<RunPaths>,
}

impl Prepared {
    /// When the run may stop: `tail_s` (at least the report's surfacing window) plus a margin after
    /// completion at `complete_s`.
    pub fn stop_after_s(&self, spec: &RunSpec, complete_s: f64) -> f64 {
        complete_s + spec.tail_s.max(metrics::SURFACING_CAP_S) + STOP_MARGIN_S
    }
}

/// What a transport hands back.
pub(crate) struct RawRun {
    pub truth: Vec<TruthRow>,
    pub estimates: Vec<EstimateSample>,
    pub items_reached: Vec<(u16, f64)>,
    pub mission_complete: bool,
    pub sim_time_s: f64,
    pub wall_s: f64,
    pub lockstep_timeouts: u64,
    /// Strategy switches until the mission was complete (`CompanionStats::mission_switches`).
    pub strategy_switches: u64,
    pub setpoints_sent: u64,
}

fn validate(spec: &RunSpec) -> Result<(), RunError> {
    let bad = |s: String| Err(RunError::Config(format!("{}: {s}", spec.name)));
    if let Some(p) = &spec.perturbation
        && !(p.rel.is_finite() && p.rel > 0.0 && p.rel < 1.0)
    {
        return bad(format!("perturbation rel {}: must be in (0, 1)", p.rel));
    }
    if !(spec.log_hz >= 1 && spec.log_hz <= 50 && 100 % spec.log_hz == 0) {
        return bad(format!("log_hz {}: must divide the 100 Hz physics rate and be at most 50", spec.log_hz));
    }
    if !(spec.estimates_hz.is_finite() && spec.estimates_hz > 0.0 && spec.estimates_hz <= 50.0) {
        return bad(format!("estimates_hz {}: must be in (0, 50]", spec.estimates_hz));
    }
    let c = &spec.current;
    if !(c.speed_mps.is_finite() && c.speed_mps >= 0.0 && c.direction_rad.is_finite() && c.vertical_mps.is_finite()) {
        return bad(format!("current {c:?}: must be finite with speed_mps >= 0"));
    }
    if !(spec.timeout_s.is_finite() && spec.timeout_s > 0.0) {
        return bad(format!("timeout_s {}: must be > 0", spec.timeout_s));
    }
    if !(spec.tail_s.is_finite() && spec.tail_s >= 0.0) {
        return bad(format!("tail_s {}: must be >= 0", spec.tail_s));
    }
    if spec.mission.is_empty() {
        return bad("mission: no items".into());
    }
    if spec.actuator_feed != ActuatorFeed::Servo && spec.transport != Transport::Memory {
        return bad(format!("actuator feed {:?}: needs the memory transport (it reads the Sim in-process)", spec.actuator_feed));
    }
    Ok(())
}

fn prepare(spec: &RunSpec) -> Result<Prepared, RunError> {
    validate(spec)?;
    let mut set = crate::params::defaults();
    set.load_parm_file(&spec.params_file)?;
    let nvf = [("SPD_NVF_HZ".to_string(), spec.estimates_hz)];
    for (name, v) in nvf.iter().chain(spec.overrides.iter()) {
        set.set(name, *v as f32).map_err(|e| RunError::Config(format!("{}: {name} = {v}: {e}", spec.name)))?;
    }
    let speed = crate::speed::SpeedParams::from_set(&set);
    let vf = vehicle_file::VehicleFile::load(&spec.vehicle).map_err(|e| RunError::Config(format!("{}: {e}", spec.name)))?;
    let plant = auv_sitl::plant::Plant::new(&vf)?;
    let geo = geometry(&spec.mission, &auv_sitl::sim::DEFAULT_HOME);
    let paths = spec.out_dir.as_ref().map(|d| RunPaths { dir: d.clone() });
    if let Some(p) = &paths {
        std::fs::create_dir_all(&p.dir).map_err(|e| ReportError::io(&p.dir, e))?;
        let text = format!(
            "# auvspeed: the parameters of run {} ({} with its overrides)\n{}",
            spec.name,
            spec.params_file.display(),
            set.to_parm_string()
        );
        std::fs::write(p.params(), text).map_err(|e| ReportError::io(&p.params(), e))?;
    }
    let mut sim = auv_sitl::sim::SimConfig::new(spec.vehicle.clone());
    sim.seed = spec.seed;
    sim.truth_sensors = spec.truth_sensors;
    sim.current = spec.current;
    sim.plant_form = spec.plant_form;
    if let Some(n) = spec.sensor_noise {
        sim.noise = n;
    }
    if let Some(d) = &spec.dvl {
        sim.dvl = d.clone();
    }
    sim.truth_log = paths.as_ref().map(RunPaths::truth);
    sim.truth_log_every = sim.physics_hz / spec.log_hz;
    sim.truth_memory = true;
    // the plant only: the companion loads the nominal vehicle file (spec.vehicle)
    sim.hydro_perturbation = spec.perturbation.map(|p| auv_sitl::plant::HydroPerturbation { seed: p.seed, rel: p.rel });
    // the metrics' plant (X_prop sees the current in body axes) evaluates the Sim's equations
    let plant = plant.with_form(sim.plant_form);
    Ok(Prepared { set, speed, geo, plant, sim, paths })
}

/// The companion's core for `spec` ([`companion::build_core`]) with the error-budget switch
/// [`RunSpec::companion_current`] applied.
pub(crate) fn build_companion(spec: &RunSpec, ccfg: &companion::CompanionConfig, prep: &Prepared) -> Result<companion::Core, RunError> {
    let mut core = companion::build_core(ccfg, prep.set.clone())?;
    let known = match spec.companion_current {
        CompanionCurrent::Estimated => None,
        CompanionCurrent::Known => Some(spec.current.ned_mps()),
    };
    if !core.set_known_current(known) {
        return Err(RunError::Config(format!("{}: known current {known:?}: must be finite", spec.name)));
    }
    Ok(core)
}

/// The truth rows as the report reads them from `truth.csv` ([`crate::report::data::read_truth`]):
/// the same columns, found by name in `auv_sitl::sim::LOG_HEADER`, through the same
/// [`crate::report::data::truth_sample`], so the metrics in memory are the ones `auvspeed report`
/// recomputes from the files.
pub fn truth_samples(
    rows: &[TruthRow],
    plant: &auv_sitl::plant::Plant,
    current: &auv_sitl::plant::Current,
) -> Result<Vec<TruthSample>, RunError> {
    use crate::report::data::{TRUTH_COLUMNS, truth_sample};
    let header: Vec<&str> = auv_sitl::sim::LOG_HEADER.split(',').collect();
    let mut idx = [0usize; 19];
    for (i, c) in TRUTH_COLUMNS.iter().enumerate() {
        idx[i] = header.iter().position(|h| h == c).ok_or_else(|| RunError::Config(format!("the truth log has no column `{c}`")))?;
    }
    let dvl = header.iter().position(|h| *h == "dvl_locked");
    Ok(rows
        .iter()
        .map(|r| {
            let v = idx.map(|k| r.0.get(k).copied().unwrap_or(f64::NAN));
            let mut s = truth_sample(&v, plant, current);
            s.dvl_locked = dvl.and_then(|k| r.0.get(k)).is_none_or(|v| *v != 0.0);
            s
        })
        .collect())
}

/// Runs one mission (see the module docs). Blocking: [`Transport::Memory`] runs on the calling
/// thread, [`Transport::Udp`] builds a tokio runtime of its own (so do not call it from inside one;
/// use `spawn_blocking`). `progress` is called with the simulated time [s] as the run goes.
pub fn run_mission(spec: &RunSpec, progress: &dyn Fn(f64)) -> Result<RunOutput, RunError> {
    let prep = prepare(spec)?;
    let raw = match spec.transport {
        Transport::Memory => memory::run(spec, &prep, progress)?,
        Transport::Udp => udp::run(spec, &prep, progress)?,
    };
    let truth = truth_samples(&raw.truth, &prep.plant, &spec.current)?;
    let metrics = metrics::compute(&truth, &raw.estimates, &prep.geo, raw.strategy_switches);
    let manifest = RunManifest {
        strategy: spec.strategy.name(),
        seed: spec.seed,
        truth_sensors: spec.truth_sensors,
        current_mps: spec.current.speed_mps,
        current_dir_deg: spec.current.direction_rad.to_degrees(),
        mission_file: spec.mission_file.clone(),
        vehicle_file: spec.vehicle.display().to_string(),
        observer: format!("{:?}", spec.observer).to_lowercase(),
        spd_cruise_mps: prep.speed.spd_cruise_mps,
        thr_cruise_n: prep.speed.thr_cruise_n,
        geometry: prep.geo.clone(),
        items_reached: raw.items_reached,
        mission_complete: raw.mission_complete,
        sim_time_s: raw.sim_time_s,
        wall_s: raw.wall_s,
        lockstep_timeouts: raw.lockstep_timeouts,
        strategy_switches: raw.strategy_switches,
        setpoints_sent: raw.setpoints_sent,
        estimate_ticks: raw.estimates.len() as u64,
        truth_log_hz: f64::from(spec.log_hz),
        estimates_hz: crate::params::get(&prep.set, crate::params::P::SPD_NVF_HZ),
        plant_form: prep.sim.plant_form.name().to_string(),
    };
    if let Some(p) = &prep.paths {
        write_estimates(&p.estimates(), &raw.estimates)?;
        // the per-corner turn overshoots behind Table 2's x and y rows
        crate::report::data::write_corners_csv(&p.corners(), &crate::report::metrics::corners(&truth, &prep.geo))?;
        manifest.save(&p.manifest())?;
    }
    Ok(RunOutput { manifest, truth, estimates: raw.estimates, metrics })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The error-budget switches default to the plain run, and the actuator feed that reads the
    /// Sim in-process is refused over UDP.
    #[test]
    fn budget_switches_default_off_and_the_feed_needs_the_memory_transport() {
        let items = auv_sitl::sim::table1_mission(&auv_sitl::sim::DEFAULT_HOME).expect("mission");
        let mut spec = RunSpec::new(StrategyKind::Switching, items, "table1".into());
        assert_eq!(spec.plant_form, auv_sitl::plant::PlantForm::Physics);
        assert_eq!(spec.companion_current, CompanionCurrent::Estimated);
        assert_eq!(spec.actuator_feed, ActuatorFeed::Servo);
        assert!(validate(&spec).is_ok());
        spec.actuator_feed = ActuatorFeed::Plant;
        assert!(validate(&spec).is_ok(), "memory transport");
        spec.transport = Transport::Udp;
        let e = validate(&spec).expect_err("udp").to_string();
        assert!(e.contains("memory transport"), "{e}");
    }
}
