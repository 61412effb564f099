//! `auvspeed demo`: the paper's §5 experiment end to end over MAVLink. For each strategy (`pid`, speed
//! kept at SPD_CRUISE; `thrust`, thrust kept at THR_CRUISE; `switching`, the paper's method) one
//! mission run ([`crate::runner::run_mission`]): the bundled `auv-sitl` in lockstep, a ground station
//! that uploads `--mission`, arms and switches to MISSION, and the companion with that strategy, the
//! T-S observer with the LMI gains and the run's parameter file (`DIR/<strategy>/speed.parm`:
//! `--params` plus THR_CRUISE for the thrust baseline and SPD_NVF_HZ = `--estimates-hz`, so its
//! NAMED_VALUE_FLOAT estimates reach the ground station through the vehicle's router; they are the
//! run's `estimates.csv`). `--link memory` (the default) joins the three by in-process byte queues on
//! one thread per run, `--link udp` by loopback UDP sockets; the trajectory is the same bit for bit.
//! A run ends `max(--tail-s, SURFACING_CAP_S)` + 5 s of simulated time after the last item is reached
//! (the surfacing overshoot happens after the last waypoint is accepted), or fails loudly when `--timeout-s` of simulated
//! time passes first.
//!
//! Fair baselines: the same autopilot, gains, mission and observer for all three. `thrust` holds, by
//! default (`--thrust-baseline cruise`), the trim thrust at SPD_CRUISE (straight and level flight, no
//! current: propeller force = resistance); `mean-speed` runs `switching` first and uses the trim
//! thrust at its mean surge speed; `u-max` the trim thrust at SPD_U_MAX; a number is a thrust in N.
//! `pid` holds SPD_CRUISE.
//!
//! Output (`--out`, `out/` by default): `DIR/<strategy>/{truth.csv, estimates.csv, vehicle.tlog,
//! speed.parm, run.toml}`, `DIR/demo.toml`, and what [`crate::report`] makes of them:
//! `DIR/report.md` and `DIR/figures/`.

use std::path::PathBuf;
use std::time::Instant;

use crate::companion::ObserverKind;
use crate::report::data::RunPaths;
use crate::report::{self, DemoManifest, ReportError};
use crate::runner::{self, RunError, RunSpec, Transport};
use crate::speed::StrategyKind;

/// Errors that fail the demo.
#[derive(Debug, thiserror::Error)]
pub enum DemoError {
    #[error("configuration: {0}")]
    Config(String),
    #[error("configuration: {0}")]
    Params(#[from] auv_mavlink::ParmError),
    #[error("configuration: {0}")]
    Plant(#[from] auv_sitl::plant::PlantError),
    #[error(transparent)]
    Run(#[from] RunError),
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
#[derive(Debug, Clone, clap::Args)]
pub struct DemoArgs {
    /// Mission (QGC WPL 110, or a QGroundControl .plan of SimpleItems) uploaded over MAVLink.
    #[arg(long, default_value = "params/missions/adcp_sss.waypoints", value_name = "FILE")]
    pub mission: PathBuf,
    /// Current speed towards +x (north) [m/s], 0 … 5 as auv-sitl's --current-mps (paper: 0.25).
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
    /// Strategies to run (comma-separated), reported in the order pid, thrust, switching, switching-preview.
    #[arg(long, value_enum, value_delimiter = ',', default_value = "switching,switching-preview,thrust,pid")]
    pub strategies: Vec<StrategyKind>,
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
    /// The plant's equations: physics (the default) or published (Healey & Lienard as printed,
    /// docs/vehicle.md §4).
    #[arg(long, value_enum, default_value_t = auv_sitl::plant::PlantForm::Physics, value_name = "physics|published")]
    pub plant_form: auv_sitl::plant::PlantForm,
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
    /// Simulated time logged after the last item is reached [s]; the run always goes on for at least
    /// the surfacing window's cap (`SURFACING_CAP_S`, 180 s) plus a 5 s margin, so this only matters
    /// when larger.
    #[arg(long, default_value_t = 30.0, value_name = "S")]
    pub tail_s: f64,
    /// Do not write the .tlog files.
    #[arg(long)]
    pub no_tlog: bool,
    /// Table only (no figures).
    #[arg(long)]
    pub no_figures: bool,
    /// How the vehicle, companion and ground station are joined: in-process byte queues (memory)
    /// or loopback UDP sockets; the same MAVLink bytes and the same trajectory either way.
    #[arg(long = "link", value_enum, default_value_t = Transport::Memory, value_name = "memory|udp")]
    pub link: Transport,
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

/// The run spec of `strategy` in the demo (`thr_cruise_n`: the thrust baseline's THR_CRUISE).
fn run_spec(args: &DemoArgs, strategy: StrategyKind, items: &[auv_sitl::mission::MissionItem], thr_cruise_n: Option<f64>) -> RunSpec {
    let mut spec = RunSpec::new(strategy, items.to_vec(), args.mission.display().to_string());
    let name = strategy.name();
    spec.params_file = args.params.clone();
    spec.overrides = thr_cruise_n.map(|t| ("THR_CRUISE".to_string(), t)).into_iter().collect();
    spec.vehicle = args.vehicle.clone();
    spec.gains = args.gains.clone();
    spec.observer = args.observer;
    spec.plant_form = args.plant_form;
    spec.seed = args.seed;
    spec.truth_sensors = args.truth;
    spec.current = auv_sitl::plant::Current { speed_mps: args.current_mps, direction_rad: 0.0, vertical_mps: 0.0 };
    spec.transport = args.link;
    spec.timeout_s = args.timeout_s;
    spec.tail_s = args.tail_s;
    spec.log_hz = args.log_hz;
    spec.estimates_hz = args.estimates_hz;
    spec.out_dir = Some(RunPaths::new(&args.out, &name).dir);
    spec.tlog = !args.no_tlog;
    spec
}

/// One run with a progress bar in simulated time.
fn run_with_bar(spec: &RunSpec, expected_s: f64, progress: &indicatif::MultiProgress) -> Result<report::data::RunManifest, RunError> {
    let pb = progress.add(indicatif::ProgressBar::new(expected_s.ceil() as u64));
    pb.set_style(
        indicatif::ProgressStyle::with_template("{prefix:>10} [{bar:36}] {pos:>5}/{len} s sim  {msg}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    pb.set_prefix(spec.name.clone());
    let wall0 = Instant::now();
    let r = runner::run_mission(spec, &|t: f64| {
        if pb.length().is_some_and(|l| t as u64 > l) {
            pb.set_length(t as u64 + 60);
        }
        pb.set_position(t as u64);
    });
    pb.set_length(pb.position().max(1));
    match &r {
        Ok(o) => pb.finish_with_message(format!(
            "complete, {} items reached, {:.1} s wall",
            o.manifest.items_reached.len(),
            wall0.elapsed().as_secs_f64()
        )),
        Err(e) => pb.finish_with_message(format!("FAILED: {e}")),
    }
    r.map(|o| o.manifest)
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
    let currents = auv_sitl::vehicle::CURRENT_RANGE_MPS;
    if args.plant_form == auv_sitl::plant::PlantForm::MssCompat {
        return Err(DemoError::Config(
            "--plant-form mss-compat: for `auv-sitl xdot` only (it has no u -> 0 guard); fly physics or published".into(),
        ));
    }
    if !(args.current_mps.is_finite() && currents.contains(&args.current_mps)) {
        return Err(DemoError::Config(format!("--current-mps {}: want {} … {} m/s", args.current_mps, currents.start(), currents.end())));
    }
    if !(args.timeout_s.is_finite() && args.timeout_s > 0.0 && args.tail_s.is_finite() && args.tail_s >= 0.0) {
        return Err(DemoError::Config("--timeout-s must be > 0 and --tail-s >= 0".into()));
    }
    if args.strategies.is_empty() {
        return Err(DemoError::Config("--strategies: none given".into()));
    }
    let items = auv_sitl::vehicle::wpl::load_mission(&args.mission).map_err(|e| DemoError::Config(e.to_string()))?;
    let geo = runner::geometry(&items, &auv_sitl::sim::DEFAULT_HOME);
    let vf = vehicle_file::VehicleFile::load(&args.vehicle).map_err(|e| DemoError::Config(e.to_string()))?;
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
    let mut order: Vec<StrategyKind> = args.strategies.clone();
    order.sort_by_key(|s| match s {
        StrategyKind::Switching => 0,
        StrategyKind::SwitchingPreview => 1,
        StrategyKind::Thrust => 2,
        StrategyKind::Pid => 3,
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
    let second_wave = args.thrust_baseline == ThrustBaseline::MeanSpeed && order.contains(&StrategyKind::Switching);
    let (first, second): (Vec<StrategyKind>, Vec<StrategyKind>) = order.iter().partition(|s| !(second_wave && **s == StrategyKind::Thrust));
    let wall0 = Instant::now();
    let mut sim_s = 0.0;
    let mut thrust_note = String::from("not run");
    let jobs = args.jobs.max(1);
    for (wave, list) in [first, second].into_iter().enumerate() {
        let mut thr = None;
        if list.contains(&StrategyKind::Thrust) {
            let u_mean = if wave == 1 {
                Some(report::load_run(&RunPaths::new(&args.out, &StrategyKind::Switching.name()))?.metrics.mean_surge_mps)
            } else {
                None
            };
            let (t, why) = thrust_for(u_mean);
            thrust_note = why;
            thr = Some(t);
        }
        let sem = std::sync::Arc::new(tokio::sync::Semaphore::new(jobs));
        let mut set = tokio::task::JoinSet::new();
        for s in list {
            let (sem, progress) = (sem.clone(), progress.clone());
            let t = if s == StrategyKind::Thrust { thr } else { None };
            let spec = run_spec(args, s, &items, t);
            let expected_s = (runner::path_length_m(&geo) / base.spd_cruise_mps.max(0.5)).max(10.0);
            set.spawn(async move {
                let _permit = sem.acquire_owned().await;
                // run_mission blocks (and builds its own runtime for UDP): off the async workers
                tokio::task::spawn_blocking(move || run_with_bar(&spec, expected_s, &progress)).await
            });
        }
        let mut first_err = None;
        while let Some(r) = set.join_next().await {
            match r {
                Ok(Ok(Ok(m))) => sim_s += m.sim_time_s,
                Ok(Ok(Err(e))) => {
                    first_err.get_or_insert(e.into());
                }
                Ok(Err(e)) | Err(e) => {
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
        link: match args.link {
            Transport::Memory => "memory".into(),
            Transport::Udp => "udp".into(),
        },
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
