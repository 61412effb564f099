//! `auvspeed demo`: the paper's §5 experiment end to end over MAVLink. For each strategy (`pid`, speed
//! kept at SPD_CRUISE; `thrust`, thrust kept at THR_CRUISE; `switching`, the paper's method):
//!
//! 1. the bundled `auv-sitl` is started in this process ([`auv_sitl::vehicle::spawn`]) on two UDP
//!    links on loopback (companion, ground station), **in lockstep** (one control period per
//!    companion setpoint, `Pace::Max`), with a truth log decimated to `--log-hz` and a `.tlog`;
//! 2. the ground station ([`gcs`], a real UDP client socket) uploads `--mission` with the mission
//!    protocol, arms and switches to MISSION — while the vehicle, still waiting for its first
//!    setpoint, has advanced at most a few control periods;
//! 3. the companion ([`crate::companion::spawn`]) starts with that strategy over real loopback UDP,
//!    the T-S observer with the LMI gains, and the run's parameter file (`DIR/<strategy>/speed.parm`:
//!    `--params` plus THR_CRUISE for the thrust baseline and SPD_NVF_HZ = `--estimates-hz`, so its
//!    NAMED_VALUE_FLOAT estimates reach the ground station through the vehicle's router; they are
//!    the run's `estimates.csv`);
//! 4. the run ends `--tail-s` of simulated time after the last item is reached (the surfacing
//!    overshoot happens after the last waypoint is accepted), or fails loudly when `--timeout-s` of
//!    simulated time passes first.
//!
//! Fair baselines: the same autopilot, gains, mission and observer for all three. `switching` runs
//! first; `thrust` then holds, by default (`--thrust-baseline mean-speed`), the thrust that keeps the
//! switching run's mean surge speed in straight and level flight (the plant's trim: propeller force =
//! resistance at that speed, no current); `u-max` uses the trim thrust at SPD_U_MAX, a number is a
//! thrust in N. `pid` holds SPD_CRUISE.
//!
//! Output (`--out`, `out/` by default): `DIR/<strategy>/{truth.csv, estimates.csv, vehicle.tlog,
//! speed.parm, run.toml}`, `DIR/demo.toml`, and what [`crate::report`] makes of them:
//! `DIR/report.md` and `DIR/figures/`.

pub mod gcs;

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use auv_sitl::vehicle::{LinkSpec, Pace, VehicleConfig};
use mavlink::dialects::common::*;

use crate::companion::{self, CompanionConfig, CoreConfig, ObserverKind, OutputMode, StrategyArg};
use crate::link::ConnectUrl;
use crate::report::data::{RunManifest, RunPaths, write_estimates};
use crate::report::metrics::{EstimateSample, MissionGeometry};
use crate::report::{self, DemoManifest, ReportError};

/// Errors that fail a demo run.
#[derive(Debug, thiserror::Error)]
pub enum DemoError {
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
    #[error("{strategy}: mission not complete after {sim_s:.0} s of simulated time (--timeout-s {timeout_s:.0}); last target seq {seq}")]
    Timeout { strategy: String, sim_s: f64, timeout_s: f64, seq: u16 },
    #[error("{strategy}: the vehicle went silent for {wall:?} of wall time at t = {sim_s:.1} s simulated")]
    Silent { strategy: String, wall: Duration, sim_s: f64 },
    #[error(transparent)]
    Report(#[from] ReportError),
}

/// How THR_CRUISE of the thrust baseline is chosen.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ThrustBaseline {
    /// Trim thrust at SPD_CRUISE: the pid baseline's nominal speed (the default; lets the three
    /// runs go concurrently).
    Cruise,
    /// Trim thrust at the switching run's mean surge speed (needs the switching run first).
    MeanSpeed,
    /// Trim thrust at SPD_U_MAX.
    UMax,
    /// This thrust [N].
    Newton(f64),
}

impl std::str::FromStr for ThrustBaseline {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "cruise" => Ok(ThrustBaseline::Cruise),
            "mean-speed" => Ok(ThrustBaseline::MeanSpeed),
            "u-max" => Ok(ThrustBaseline::UMax),
            n => match n.parse::<f64>() {
                Ok(v) if v.is_finite() && v >= 0.0 => Ok(ThrustBaseline::Newton(v)),
                _ => Err(format!("`{s}`: expected cruise, mean-speed, u-max or a thrust in N")),
            },
        }
    }
}

/// `auvspeed demo` options.
/// Simulated seconds the demo runs beyond the logged tail (see the stop condition in `run_one`).
const STOP_MARGIN_S: f64 = 5.0;

#[derive(Debug, Clone, clap::Args)]
pub struct DemoArgs {
    /// Mission (QGC WPL 110) uploaded over MAVLink.
    #[arg(long, default_value = "params/missions/adcp_sss.waypoints", value_name = "FILE")]
    pub mission: PathBuf,
    /// Current speed towards +x (north) [m/s] (paper: 0.25).
    #[arg(long, default_value_t = 0.25, value_name = "M/S")]
    pub current_mps: f64,
    /// Seed of the SITL's sensor noise.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Noise-free sensors.
    #[arg(long)]
    pub truth: bool,
    /// Output folder.
    #[arg(long, default_value = "out", value_name = "DIR")]
    pub out: PathBuf,
    /// No progress bars (for scripts); the table is still printed.
    #[arg(long)]
    pub quiet: bool,
    /// Strategies to run (comma-separated), reported in the order pid, thrust, switching.
    #[arg(long, value_enum, value_delimiter = ',', default_value = "switching,thrust,pid")]
    pub strategies: Vec<StrategyArg>,
    /// THR_CRUISE of the thrust baseline: cruise (trim thrust at SPD_CRUISE, the pid baseline's
    /// speed), mean-speed (trim thrust at the switching run's mean surge speed; runs switching
    /// first), u-max (trim thrust at SPD_U_MAX), or a thrust in N.
    #[arg(long, default_value = "cruise", value_name = "cruise|mean-speed|u-max|N")]
    pub thrust_baseline: ThrustBaseline,
    /// Missions run at the same time (each has its own SITL thread, companion and ground station;
    /// lockstep keeps every trajectory independent of the machine's load).
    #[arg(long, default_value_t = 3, value_name = "N")]
    pub jobs: usize,
    /// Companion parameters (.parm).
    #[arg(long, default_value = "params/speed.parm", value_name = "FILE")]
    pub params: PathBuf,
    /// Vehicle coefficient file (plant and observer).
    #[arg(long, default_value = "params/vehicles/nps_auv.toml", value_name = "FILE")]
    pub vehicle: PathBuf,
    /// LMI observer gains.
    #[arg(long, default_value = "params/observer_gains.toml", value_name = "FILE")]
    pub gains: PathBuf,
    /// State estimator of the companion.
    #[arg(long, value_enum, default_value_t = ObserverKind::Ts)]
    pub observer: ObserverKind,
    /// Rate of the truth log [Hz] (a divisor of the 100 Hz physics rate, at most 50).
    #[arg(long, default_value_t = 10, value_name = "HZ")]
    pub log_hz: u32,
    /// Rate of the companion's NAMED_VALUE_FLOAT estimates (SPD_NVF_HZ), logged to estimates.csv
    /// [Hz] (at most 50). Each tick's eight messages cross the vehicle's router to the ground
    /// station: 5 Hz instead of 10 Hz takes about a fifth off the demo's wall time.
    #[arg(long, default_value_t = 5.0, value_name = "HZ")]
    pub estimates_hz: f64,
    /// Simulated time after which an incomplete mission fails the run [s].
    #[arg(long, default_value_t = 8000.0, value_name = "S")]
    pub timeout_s: f64,
    /// Simulated time logged after the last item is reached [s] (at least the 30 s the surfacing
    /// overlength counts, plus a 5 s margin).
    #[arg(long, default_value_t = 30.0, value_name = "S")]
    pub tail_s: f64,
    /// Do not write the .tlog files.
    #[arg(long)]
    pub no_tlog: bool,
    /// Table only (no figures).
    #[arg(long)]
    pub no_figures: bool,
}

fn strategy_name(s: StrategyArg) -> &'static str {
    match s {
        StrategyArg::Pid => "pid",
        StrategyArg::Thrust => "thrust",
        StrategyArg::Switching => "switching",
    }
}

/// `git describe --always --dirty` of the checkout, else the crate version.
pub fn version() -> String {
    let out = std::process::Command::new("git")
        .args(["describe", "--always", "--dirty", "--tags"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output();
    match out {
        Ok(o) if o.status.success() => {
            let d = String::from_utf8_lossy(&o.stdout).trim().to_string();
            format!("{} (auvspeed {})", d, env!("CARGO_PKG_VERSION"))
        }
        _ => format!("auvspeed {}", env!("CARGO_PKG_VERSION")),
    }
}

/// Trim thrust [N] for straight and level flight at `u_mps` (no current): the propeller law at the
/// shaft speed whose trim speed is `u_mps`.
pub fn trim_thrust_n(plant: &auv_sitl::plant::Plant, u_mps: f64) -> f64 {
    let per_rpm = plant.trim_speed_mps(1.0);
    plant.rpm_to_thrust(u_mps / per_rpm)
}

/// The parameter set of one run: `--params` then the run's overrides; written out in full.
fn run_params(base: &Path, overrides: &[(&str, f64)], out: &Path) -> Result<auv_mavlink::ParamSet, DemoError> {
    let mut set = crate::params::defaults();
    set.load_parm_file(base)?;
    for (name, v) in overrides {
        set.set(name, *v as f32).map_err(|e| DemoError::Config(format!("{name} = {v}: {e}")))?;
    }
    let text =
        format!("# auvspeed demo: the parameters of this run ({} with the demo's overrides)\n{}", base.display(), set.to_parm_string());
    std::fs::write(out, text).map_err(|e| ReportError::io(out, e))?;
    Ok(set)
}

/// The mission's geometry in the SITL's local NED.
fn geometry(items: &[auv_sitl::mission::MissionItem], home: &auv_sitl::mission::Home) -> MissionGeometry {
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

fn path_length_m(g: &MissionGeometry) -> f64 {
    (usize::from(g.first_seq) + 1..g.waypoints_ned_m.len())
        .map(|i| {
            let (a, b) = (g.waypoints_ned_m[i - 1], g.waypoints_ned_m[i]);
            ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2) + (b[2] - a[2]).powi(2)).sqrt()
        })
        .sum()
}

/// Collects NAMED_VALUE_FLOAT estimates per control tick.
#[derive(Default)]
struct EstimateLog {
    rows: std::collections::BTreeMap<u32, [Option<f64>; 8]>,
}

impl EstimateLog {
    fn add(&mut self, nvf: &NAMED_VALUE_FLOAT_DATA) {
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
            _ => return,
        };
        self.rows.entry(nvf.time_boot_ms).or_default()[k] = Some(f64::from(nvf.value));
    }
    fn samples(&self) -> Vec<EstimateSample> {
        self.rows
            .iter()
            .filter_map(|(t, v)| {
                let v: Vec<f64> = v.iter().copied().collect::<Option<Vec<f64>>>()?;
                Some(EstimateSample {
                    t_s: f64::from(*t) * 1e-3,
                    x_hat: [v[0], v[1], v[2], v[3], v[4]],
                    sigma: v[5],
                    u_com_mps: v[6],
                    thrust_n: v[7],
                })
            })
            .collect()
    }
}

/// One mission with one strategy. Returns its manifest (also written to `run.toml`).
#[allow(clippy::too_many_arguments)]
async fn run_one(
    args: &DemoArgs,
    strategy: StrategyArg,
    items: &[auv_sitl::mission::MissionItem],
    geo: &MissionGeometry,
    thr_cruise_n: Option<f64>,
    progress: &indicatif::MultiProgress,
) -> Result<RunManifest, DemoError> {
    let name = strategy_name(strategy);
    let paths = RunPaths::new(&args.out, name);
    std::fs::create_dir_all(&paths.dir).map_err(|e| ReportError::io(&paths.dir, e))?;
    let mut overrides = vec![("SPD_NVF_HZ", args.estimates_hz)];
    if let Some(t) = thr_cruise_n {
        overrides.push(("THR_CRUISE", t));
    }
    let set = run_params(&args.params, &overrides, &paths.params())?;
    let sp = crate::speed::SpeedParams::from_set(&set);

    // 1. the vehicle, in lockstep
    let mut sim = VehicleConfig::default_sim(args.vehicle.clone());
    sim.seed = args.seed;
    sim.truth_sensors = args.truth;
    sim.current = auv_sitl::plant::Current { speed_mps: args.current_mps, direction_rad: 0.0, vertical_mps: 0.0 };
    sim.truth_log = Some(paths.truth());
    sim.truth_log_every = sim.physics_hz / args.log_hz;
    let links = vec![LinkSpec::UdpIn("127.0.0.1:0".into()), LinkSpec::UdpIn("127.0.0.1:0".into())];
    let mut cfg = VehicleConfig::new(links, sim);
    cfg.pace = Pace::Max;
    cfg.lockstep = Some(Duration::from_millis(200));
    cfg.max_stream_wall_hz = Some(50.0);
    cfg.tlog = (!args.no_tlog).then(|| paths.tlog());
    let vehicle = auv_sitl::vehicle::spawn(cfg).await?;
    let (Some(comp_addr), Some(gcs_addr)) = (vehicle.local_addr(0), vehicle.local_addr(1)) else {
        return Err(DemoError::Config("the vehicle's UDP links have no local address".into()));
    };

    // 2. ground station: mission, arm, MISSION
    let mut g = gcs::start_mission(gcs_addr, items).await?;

    // 3. the companion
    let url: ConnectUrl = crate::link::parse_connect_url(&format!("udpout:127.0.0.1:{}", comp_addr.port())).map_err(DemoError::Url)?;
    let mut ccfg = CompanionConfig::new(url);
    ccfg.core = CoreConfig { sysid: Some(1), strategy: strategy.into(), output: OutputMode::Thrust, lockstep: true };
    ccfg.params = Some(paths.params());
    ccfg.observer = args.observer;
    ccfg.vehicle = args.vehicle.clone();
    ccfg.gains = args.gains.clone();
    let comp = companion::spawn(ccfg).await?;

    // 4. listen until the last item is reached + tail, or the timeout
    let last_seq = geo.last_seq().unwrap_or(0);
    let expected_s = (path_length_m(geo) / sp.spd_cruise_mps.max(0.5)).max(10.0);
    let pb = progress.add(indicatif::ProgressBar::new(expected_s.ceil() as u64));
    pb.set_style(
        indicatif::ProgressStyle::with_template("{prefix:>10} [{bar:36}] {pos:>5}/{len} s sim  {msg}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    pb.set_prefix(name);
    let wall0 = Instant::now();
    let mut est = EstimateLog::default();
    let mut items_reached: Vec<(u16, f64)> = Vec::new();
    let mut now_ms: u32 = 0;
    let mut seq: u16 = 0;
    let mut complete_at: Option<f64> = None;
    let silent = Duration::from_secs(30);
    let result: Result<(), DemoError> = loop {
        let rx = match g.recv(silent).await {
            Ok(Some(rx)) => rx,
            Ok(None) => break Err(DemoError::Silent { strategy: name.into(), wall: silent, sim_s: f64::from(now_ms) * 1e-3 }),
            Err(e) => break Err(e.into()),
        };
        let from_vehicle = rx.frame.sysid == 1 && rx.frame.compid == 1;
        match &rx.msg {
            Some(MavMessage::ATTITUDE(a)) if from_vehicle => now_ms = now_ms.max(a.time_boot_ms),
            Some(MavMessage::MISSION_CURRENT(m)) if from_vehicle => {
                seq = m.seq;
                if m.mission_state == MissionState::MISSION_STATE_COMPLETE && complete_at.is_none() {
                    complete_at = Some(f64::from(now_ms) * 1e-3);
                }
            }
            Some(MavMessage::MISSION_ITEM_REACHED(r)) if from_vehicle => {
                let t = f64::from(now_ms) * 1e-3;
                items_reached.push((r.seq, t));
                if r.seq == last_seq && complete_at.is_none() {
                    complete_at = Some(t);
                }
            }
            Some(MavMessage::STATUSTEXT(s)) => {
                if let Ok(t) = s.text.to_str() {
                    tracing::info!("{name}: STATUSTEXT from {}/{}: {t}", rx.frame.sysid, rx.frame.compid);
                }
            }
            Some(MavMessage::NAMED_VALUE_FLOAT(n)) if rx.frame.compid == companion::COMPANION_COMPID => est.add(n),
            _ => {}
        }
        let t = f64::from(now_ms) * 1e-3;
        if pb.length().is_some_and(|l| t as u64 > l) {
            pb.set_length(t as u64 + 60);
        }
        pb.set_position(t as u64);
        if rx.frame.msgid == 42 || rx.frame.msgid == 46 {
            pb.set_message(format!("target wp {seq}/{last_seq}, {} reached", items_reached.len()));
        }
        if let Some(tc) = complete_at {
            // The ground station's clock (the last time_boot_ms it read) lags the simulation, and
            // MISSION_ITEM_REACHED carries no time: run a margin past the tail so the truth log always
            // covers the report's surfacing window (report::metrics::SURFACING_CAP_S).
            if t >= tc + args.tail_s.max(crate::report::metrics::SURFACING_CAP_S) + STOP_MARGIN_S {
                break Ok(());
            }
        } else if t > args.timeout_s {
            break Err(DemoError::Timeout { strategy: name.into(), sim_s: t, timeout_s: args.timeout_s, seq });
        }
    };
    pb.set_length(pb.position().max(1));
    pb.finish_with_message(match &result {
        Ok(()) => format!("complete, {} items reached, {:.1} s wall", items_reached.len(), wall0.elapsed().as_secs_f64()),
        Err(e) => format!("FAILED: {e}"),
    });
    let stats = comp.stats();
    let summary = vehicle.shutdown().await;
    if let Err(e) = comp.shutdown().await {
        tracing::warn!("{name}: companion shutdown: {e}");
    }
    result?;
    let summary = summary?;
    let samples = est.samples();
    write_estimates(&paths.estimates(), &samples)?;
    let manifest = RunManifest {
        strategy: name.into(),
        seed: args.seed,
        truth_sensors: args.truth,
        current_mps: args.current_mps,
        current_dir_deg: 0.0,
        mission_file: args.mission.display().to_string(),
        vehicle_file: args.vehicle.display().to_string(),
        observer: format!("{:?}", args.observer).to_lowercase(),
        spd_cruise_mps: sp.spd_cruise_mps,
        thr_cruise_n: sp.thr_cruise_n,
        geometry: geo.clone(),
        items_reached,
        mission_complete: summary.mission_complete,
        sim_time_s: summary.sim_time_us as f64 * 1e-6,
        wall_s: wall0.elapsed().as_secs_f64(),
        lockstep_timeouts: summary.lockstep_timeouts,
        strategy_switches: stats.strategy_switches,
        setpoints_sent: stats.setpoints_sent,
        estimate_ticks: samples.len() as u64,
        truth_log_hz: f64::from(args.log_hz),
        estimates_hz: args.estimates_hz,
    };
    manifest.save(&paths.manifest())?;
    Ok(manifest)
}

/// Validates the arguments, runs the strategies, writes `demo.toml` and the report; returns the
/// report's Markdown.
pub async fn run_demo(args: &DemoArgs) -> Result<String, DemoError> {
    if !(args.log_hz >= 1 && args.log_hz <= 50 && 100 % args.log_hz == 0) {
        return Err(DemoError::Config(format!("--log-hz {}: must divide the 100 Hz physics rate and be at most 50", args.log_hz)));
    }
    if !(args.estimates_hz.is_finite() && args.estimates_hz > 0.0 && args.estimates_hz <= 50.0) {
        return Err(DemoError::Config(format!("--estimates-hz {}: must be in (0, 50]", args.estimates_hz)));
    }
    if !(args.current_mps.is_finite() && args.current_mps >= 0.0) {
        return Err(DemoError::Config(format!("--current-mps {} must be finite and >= 0", args.current_mps)));
    }
    if !(args.timeout_s.is_finite() && args.timeout_s > 0.0 && args.tail_s.is_finite() && args.tail_s >= 0.0) {
        return Err(DemoError::Config("--timeout-s must be > 0 and --tail-s >= 0".into()));
    }
    if args.strategies.is_empty() {
        return Err(DemoError::Config("--strategies: none given".into()));
    }
    let items =
        auv_sitl::vehicle::wpl::load_wpl(&args.mission).map_err(|e| DemoError::Config(format!("{}: {e}", args.mission.display())))?;
    let geo = geometry(&items, &auv_sitl::sim::DEFAULT_HOME);
    let vf = vehicle_file::VehicleFile::load(&args.vehicle).map_err(|e| DemoError::Config(format!("{}: {e}", args.vehicle.display())))?;
    let plant = auv_sitl::plant::Plant::new(&vf)?;
    std::fs::create_dir_all(&args.out).map_err(|e| ReportError::io(&args.out, e))?;
    let base = {
        let mut set = crate::params::defaults();
        set.load_parm_file(&args.params)?;
        crate::speed::SpeedParams::from_set(&set)
    };
    let progress = if args.quiet {
        indicatif::MultiProgress::with_draw_target(indicatif::ProgressDrawTarget::hidden())
    } else {
        indicatif::MultiProgress::new()
    };
    let mut order: Vec<StrategyArg> = args.strategies.clone();
    order.sort_by_key(|s| match s {
        StrategyArg::Switching => 0,
        StrategyArg::Thrust => 1,
        StrategyArg::Pid => 2,
    });
    order.dedup();
    let thrust_for = |u_mean: Option<f64>| -> (f64, String) {
        match (args.thrust_baseline, u_mean) {
            (ThrustBaseline::Newton(n), _) => (n, format!("THR_CRUISE = {n:.1} N (--thrust-baseline)")),
            (ThrustBaseline::UMax, _) => {
                let t = trim_thrust_n(&plant, base.u_max_mps);
                (t, format!("THR_CRUISE = {t:.1} N, the trim thrust at u_max = {:.2} m/s", base.u_max_mps))
            }
            (ThrustBaseline::MeanSpeed, Some(u)) => {
                let t = trim_thrust_n(&plant, u);
                (
                    t,
                    format!(
                        "THR_CRUISE = {t:.1} N, the trim thrust (straight and level, no current) at the switching run's mean surge speed {u:.3} m/s"
                    ),
                )
            }
            (ThrustBaseline::Cruise, _) | (ThrustBaseline::MeanSpeed, None) => {
                let t = trim_thrust_n(&plant, base.spd_cruise_mps);
                (
                    t,
                    format!(
                        "THR_CRUISE = {t:.1} N, the trim thrust (straight and level, no current) at SPD_CRUISE = {:.2} m/s, the pid baseline's speed",
                        base.spd_cruise_mps
                    ),
                )
            }
        }
    };
    // mean-speed needs the switching run before the thrust run; everything else runs in one wave
    let second_wave = args.thrust_baseline == ThrustBaseline::MeanSpeed && order.contains(&StrategyArg::Switching);
    let (first, second): (Vec<StrategyArg>, Vec<StrategyArg>) = order.iter().partition(|s| !(second_wave && **s == StrategyArg::Thrust));
    let wall0 = Instant::now();
    let mut sim_s = 0.0;
    let mut thrust_note = String::from("not run");
    let jobs = args.jobs.max(1);
    let shared = std::sync::Arc::new((args.clone(), items.clone(), geo.clone()));
    for (wave, list) in [first, second].into_iter().enumerate() {
        let mut thr = None;
        if list.contains(&StrategyArg::Thrust) {
            let u_mean =
                if wave == 1 { Some(report::load_run(&RunPaths::new(&args.out, "switching"))?.metrics.mean_surge_mps) } else { None };
            let (t, why) = thrust_for(u_mean);
            thrust_note = why;
            thr = Some(t);
        }
        let sem = std::sync::Arc::new(tokio::sync::Semaphore::new(jobs));
        let mut set = tokio::task::JoinSet::new();
        for s in list {
            let (shared, sem, progress) = (shared.clone(), sem.clone(), progress.clone());
            let t = if s == StrategyArg::Thrust { thr } else { None };
            set.spawn(async move {
                let _permit = sem.acquire_owned().await;
                let (a, items, geo) = &*shared;
                run_one(a, s, items, geo, t, &progress).await
            });
        }
        let mut first_err = None;
        while let Some(r) = set.join_next().await {
            match r {
                Ok(Ok(m)) => sim_s += m.sim_time_s,
                Ok(Err(e)) => {
                    first_err.get_or_insert(e);
                }
                Err(e) => {
                    first_err.get_or_insert(DemoError::Config(format!("a run's task failed: {e}")));
                }
            }
        }
        if let Some(e) = first_err {
            return Err(e);
        }
    }
    let wall_s = wall0.elapsed().as_secs_f64();
    let demo = DemoManifest {
        command: std::iter::once("auvspeed".to_string()).chain(std::env::args().skip(1)).collect::<Vec<_>>().join(" "),
        version: version(),
        seed: args.seed,
        truth_sensors: args.truth,
        current_mps: args.current_mps,
        mission_file: args.mission.display().to_string(),
        wall_s,
        sim_s,
        thrust_baseline: thrust_note,
    };
    demo.save(&args.out.join("demo.toml"))?;
    Ok(report::report(&args.out, args.no_figures)?)
}

/// `auvspeed demo` on a fresh multi-threaded runtime (the SITL has its own OS thread).
pub fn main(args: &DemoArgs) -> Result<String, DemoError> {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .map_err(|e| DemoError::Config(format!("cannot start the async runtime: {e}")))?;
    rt.block_on(run_demo(args))
}
