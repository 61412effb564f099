//! The DVL-dropout bench (docs/observer-dvl.md): does the T-S observer earn its keep on the sensing
//! a real AUV has? Whole missions on the bundled SITL (in-memory link), seeds × currents, each with
//! three 60 s bottom-lock dropouts placed by the seed, flown with each estimator in the loop.
//!
//! **The estimators** (the default) and **aiding** (`--aiding`, docs/observer-dvl.md §7) are
//! campaigns: this bench is a thin wrapper that reads `params/campaigns/dvl.toml` (currents, the
//! `[dvl]` schedule and DVL, the estimate rate), sets its seeds (`--seeds N`: 1..=N), strategy and
//! estimators, and runs it through the campaign engine ([`auvspeed::campaign::run_plan`]) into
//! `DIR` (`--out`; default `out/dvl`, with `--aiding` `out/dvl-aiding`): `runs.csv`, `summary.md`,
//! `figures/`, resumable like any campaign. The estimators and the figures are
//! `auvspeed::campaign::dvl`'s (`src/campaign/dvl.rs`, docs/observer-dvl.md §5):
//! * default: `ts`, `luenberger`, `hold`, `autopilot`, `ts-locked` (no dropouts: the reference of
//!   the Table 2 rows), `ts-no-Ax`, `ts-hold-0`, `ts-aided`, `ts-wt`, `ts-wt-aided` (the DVL's water track, §8) — the plan's
//!   five and five more;
//! * `--aiding`: `ts`, `ts-locked`, `ts-aided`, `ts-hold-0`, `ts-hold-0-aided` (the summary pairs
//!   each `X-aided` with its `X`).
//!
//! The same runs without the bench: `auvspeed campaign params/campaigns/dvl.toml` with the plan's
//! `seeds`, `strategies` and `estimators` edited to these.
//!
//! **The error budget** (`--budget [--lines L1,L2,...]`, docs/observer-dvl.md "The
//! error budget") stays here: its lines need switches a plan does not have. The `ts` estimator is
//! flown with one error source removed at a time (the lines of [`BUDGET`]), each paired by
//! condition with `ts` itself, which is always flown. Writes `DIR/budget.md`. The switches are
//! `RunSpec`'s error-budget fields (the defaults change nothing) and two things done here: the
//! plant's current set to 0 (`no-current`) and a copy of the vehicle file with a faster actuator
//! lag (`lag-0.01`, written to `DIR`). The dropout schedule and the figures are the campaign's
//! (`dvl::schedule`, `dvl::figures`) with the bench's [`BUDGET_DVL`] (the figures of `dvl.toml`).
//!
//! `cargo bench --bench dvl_dropouts -- [--seeds N] [--strategy S] [--out DIR] [--jobs J]
//! [--aiding | --budget [--lines ...]] [--only LABEL]` (release profile; ~1–2 s of CPU per
//! mission). Under `cargo test --all-targets` (no `--bench` argument) it flies one condition of the
//! default estimators through the engine, as a smoke test, into a temporary folder. `--only LABEL`
//! flies that line alone on one condition (seed 1, 0.5 m/s towards 0°); with `DVL_DEBUG=1` it
//! traces that run instead (debugging; without `--budget` nothing is written).

use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use auv_sitl::plant::PlantForm;
use auv_sitl::sensors::SensorNoise;
use auvspeed::campaign::dvl::{self, DvlFigures, DvlPlan};
use auvspeed::campaign::plan::{Plan, Seeds};
use auvspeed::campaign::stats::{Ci, ci};
use auvspeed::campaign::{CampaignArgs, exec, rows, run_plan};
use auvspeed::companion::{ObserverKind, ObserverOptions};
use auvspeed::report::metrics::{EstimateSample, TruthSample};
use auvspeed::runner::{ActuatorFeed, CompanionCurrent, RunSpec, Transport, run_mission};
use auvspeed::speed::StrategyKind;

#[derive(Clone, Copy)]
struct Estimator {
    label: &'static str,
    observer: ObserverKind,
    dvl_source: bool,
    dropouts: bool,
    /// Parameter overrides on top of `params/speed.parm`.
    overrides: &'static [(&'static str, f64)],
    // ---- the error budget's switches (the defaults of `TS` are the plain runs) ----
    /// What the budget line removes (for its table).
    what: &'static str,
    /// Noise- and bias-free sensors (`RunSpec::truth_sensors`).
    truth_sensors: bool,
    /// The plant without a current (the condition's current set to 0).
    no_current: bool,
    companion_current: CompanionCurrent,
    actuator_feed: ActuatorFeed,
    /// The plant's actuator lag (fins and shaft) 0.01 s instead of the vehicle file's 0.1 s.
    fast_lag: bool,
    plant_form: PlantForm,
    /// The sensors' figures (None: the defaults).
    noise: Option<SensorNoise>,
    options: ObserverOptions,
    /// The DVL's water track on (`DvlConfig::water_track`; the companion's `SPD_DVL_WT` is 1 by default).
    water_track: bool,
}

/// The `ts` estimator as the companion runs it; every other line starts from it.
const TS: Estimator = Estimator {
    label: "ts",
    observer: ObserverKind::Ts,
    dvl_source: true,
    dropouts: true,
    overrides: &[],
    what: "nothing (the baseline)",
    truth_sensors: false,
    no_current: false,
    companion_current: CompanionCurrent::Estimated,
    actuator_feed: ActuatorFeed::Servo,
    fast_lag: false,
    plant_form: PlantForm::Physics,
    noise: None,
    options: ObserverOptions { exact_f: false, hold_filter_s: None },
    water_track: false,
};

/// The budget's baseline: `ts` as it was measured, before `OBS_HOLD_TAU` (the budget's fix) became
/// the default; every budget line starts from it, so the table of docs/observer-dvl.md §6 stays
/// reproducible.
const TS_BUDGET: Estimator = Estimator {
    what: "nothing (the baseline: `ts` with OBS_HOLD_TAU 0, as the budget was measured)",
    options: ObserverOptions { exact_f: false, hold_filter_s: Some(0.0) },
    ..TS
};

/// The default sensor figures with some of them zeroed (`const`: `SensorNoise::default` is not).
const fn noise(dvl: bool, gyro: bool, attitude: bool, actuators: bool) -> Option<SensorNoise> {
    let deg = std::f64::consts::PI / 180.0;
    const fn k(keep: bool, v: f64) -> f64 {
        if keep { v } else { 0.0 }
    }
    Some(SensorNoise {
        attitude_noise_rad: k(attitude, 0.03 * deg),
        attitude_bias_rad: k(attitude, 0.1 * deg),
        heading_noise_rad: k(attitude, 0.05 * deg),
        heading_bias_rad: k(attitude, 0.3 * deg),
        rate_noise_radps: k(gyro, 0.02 * deg),
        rate_bias_radps: k(gyro, 0.005 * deg),
        dvl_noise_mps: k(dvl, 0.01),
        dvl_bias_mps: k(dvl, 0.001),
        dvl_scale_bias: k(dvl, 0.002),
        depth_noise_m: 0.02,
        depth_bias_m: 0.05,
        fin_noise_rad: k(actuators, 0.1 * deg),
        fin_bias_rad: k(actuators, 0.1 * deg),
        shaft_noise_rpm: k(actuators, 1.0),
    })
}

/// Everything the budget removes at once (what is left is the reduced model against the plant).
const ALL_REMOVED: Estimator = Estimator {
    label: "all-removed",
    what: "all of the above at once: truth sensors, no current, the plant's thrust and fins, 0.01 s lag, exact f, OBS_ADAPT 0",
    options: ObserverOptions { exact_f: true, hold_filter_s: Some(0.0) },
    overrides: &[("OBS_ADAPT", 0.0)],
    truth_sensors: true,
    no_current: true,
    actuator_feed: ActuatorFeed::Plant,
    fast_lag: true,
    ..TS_BUDGET
};

/// The error budget's lines (`--budget`): `ts` first (the reference of the pairing), then one
/// source removed per line, then combinations.
const BUDGET: [Estimator; 26] = [
    TS_BUDGET,
    Estimator { label: "truth-sensors", what: "sensor noise and biases (all sensors)", truth_sensors: true, ..TS_BUDGET },
    Estimator { label: "no-dvl-noise", what: "the DVL's noise and biases only", noise: noise(false, true, true, true), ..TS_BUDGET },
    Estimator { label: "no-gyro-noise", what: "the gyros' noise and biases only", noise: noise(true, false, true, true), ..TS_BUDGET },
    Estimator {
        label: "no-attitude-noise",
        what: "the AHRS attitude's noise and biases only",
        noise: noise(true, true, false, true),
        ..TS_BUDGET
    },
    Estimator {
        label: "no-actuator-noise",
        what: "the fin and shaft feedback's noise and biases only",
        noise: noise(true, true, true, false),
        ..TS_BUDGET
    },
    Estimator { label: "no-current", what: "the current (the plant's set to 0)", no_current: true, ..TS_BUDGET },
    Estimator {
        label: "current-known",
        what: "the current's estimate (the companion told the plant's current)",
        companion_current: CompanionCurrent::Known,
        ..TS_BUDGET
    },
    Estimator {
        label: "thrust-unquantised",
        what: "SERVO_OUTPUT_RAW's 1 µs rounding (2 N of thrust, 0.06° of fin)",
        actuator_feed: ActuatorFeed::Unquantised,
        ..TS_BUDGET
    },
    Estimator {
        label: "thrust-plant",
        what: "the believed thrust: the plant's propeller force (through the water) and true fins",
        actuator_feed: ActuatorFeed::Plant,
        ..TS_BUDGET
    },
    Estimator { label: "lag-0.01", what: "the actuator lag (fins and shaft, 0.1 → 0.01 s)", fast_lag: true, ..TS_BUDGET },
    Estimator {
        label: "exact-f",
        what: "the T-S blend (the exact nonlinear f of the same coefficients)",
        options: ObserverOptions { exact_f: true, hold_filter_s: Some(0.0) },
        ..TS_BUDGET
    },
    Estimator { label: "published", what: "the plant form: published instead of physics", plant_form: PlantForm::Published, ..TS_BUDGET },
    Estimator {
        label: "no-adapt",
        what: "the adaptive laws (OBS_ADAPT 0: no unknown input)",
        overrides: &[("OBS_ADAPT", 0.0)],
        ..TS_BUDGET
    },
    Estimator { label: "no-Ax", what: "the Â_δ x̂ law alone (OBS_GAMMA_A 0)", overrides: &[("OBS_GAMMA_A", 0.0)], ..TS_BUDGET },
    ALL_REMOVED,
    Estimator { label: "all-but-current", what: "all removed but the current", no_current: false, ..ALL_REMOVED },
    Estimator { label: "all-but-adapt", what: "all removed but the adaptive laws (defaults)", overrides: &[], ..ALL_REMOVED },
    Estimator { label: "all-but-noise", what: "all removed but the sensor noise", truth_sensors: false, ..ALL_REMOVED },
    // the fix (docs/observer-dvl.md): the gyros-only steps hold the unknown input low-passed over T
    Estimator {
        label: "hold-lp-10",
        what: "(fix) hold the unknown input low-passed over 10 s",
        options: ObserverOptions { exact_f: false, hold_filter_s: Some(10.0) },
        ..TS_BUDGET
    },
    HOLD_LP_30,
    Estimator {
        label: "hold-lp-100",
        what: "(fix) hold the unknown input low-passed over 100 s",
        options: ObserverOptions { exact_f: false, hold_filter_s: Some(100.0) },
        ..TS_BUDGET
    },
    // what is left after the fix
    Estimator { label: "hold-lp-30-no-current", what: "(fix) `hold-lp-30` and no current", no_current: true, ..HOLD_LP_30 },
    Estimator {
        label: "hold-lp-30-current-known",
        what: "(fix) `hold-lp-30` and the current known",
        companion_current: CompanionCurrent::Known,
        ..HOLD_LP_30
    },
    Estimator { label: "hold-lp-30-no-Ax", what: "(fix) `hold-lp-30` and OBS_GAMMA_A 0", overrides: &[("OBS_GAMMA_A", 0.0)], ..HOLD_LP_30 },
    // for reference on the same runs: the Luenberger baseline (nothing removed)
    Estimator {
        label: "luenberger",
        what: "(reference) the Luenberger baseline, nothing removed",
        observer: ObserverKind::Luenberger,
        ..TS_BUDGET
    },
];

/// The fix with T = 30 s (the base of the lines that say what is left after it).
const HOLD_LP_30: Estimator = Estimator {
    label: "hold-lp-30",
    what: "(fix) hold the unknown input low-passed over 30 s",
    options: ObserverOptions { exact_f: false, hold_filter_s: Some(30.0) },
    ..TS_BUDGET
};
/// The DVL and dropouts of the budget's runs: `params/campaigns/dvl.toml`'s (three 60 s episodes
/// in [300, 2700] s, 120 s apart; a long-range DVL, 300 m, so that with the default 90 m the
/// mission's first ~110 m of dive from the surface over 200 m of water and its last ascent are not a
/// fourth and fifth dropout the figures would mix in).
const BUDGET_DVL: DvlPlan = DvlPlan { count: 3, length_s: 60.0, from_s: 300.0, to_s: 2700.0, min_gap_s: 120.0, max_range_m: 300.0 };

/// The estimators of the default run (`dvl.toml`'s five, then three more) and of `--aiding`.
const DEFAULT_LINES: [&str; 10] =
    ["ts", "luenberger", "hold", "autopilot", "ts-locked", "ts-no-Ax", "ts-hold-0", "ts-aided", "ts-wt", "ts-wt-aided"];
const AIDING_LINES: [&str; 5] = ["ts", "ts-locked", "ts-aided", "ts-hold-0", "ts-hold-0-aided"];

/// The budget's currents: (speed [m/s], towards [deg]).
const CURRENTS: [(f64, f64); 5] = [(0.0, 0.0), (0.25, 0.0), (0.25, 90.0), (0.5, 0.0), (0.5, 90.0)];

#[derive(Clone, Copy, Debug)]
struct Condition {
    seed: u64,
    current_mps: f64,
    direction_deg: f64,
}

struct Args {
    /// Run only this line, on one condition (seed 1, 0.5 m/s towards 0°).
    only: Option<String>,
    /// Without `--bench` (what `cargo test --all-targets` runs): one condition, a smoke check that
    /// the bench runs; into a temporary folder.
    smoke: bool,
    seeds: u64,
    strategy: String,
    out: Option<PathBuf>,
    jobs: usize,
    /// `--budget`: fly the error budget's lines ([`BUDGET`]).
    budget: bool,
    /// `--lines a,b`: only these budget lines (and `ts`, the reference).
    lines: Option<Vec<String>>,
    /// `--aiding`: the estimators of [`AIDING_LINES`].
    aiding: bool,
}

fn parse_args() -> Result<Args, String> {
    let mut a = Args {
        only: None,
        smoke: true,
        seeds: 10,
        strategy: "switching".into(),
        out: None,
        jobs: 2,
        budget: false,
        lines: None,
        aiding: false,
    };
    let mut it = std::env::args().skip(1);
    while let Some(k) = it.next() {
        let mut v = || it.next().ok_or(format!("{k} needs a value"));
        match k.as_str() {
            "--seeds" => a.seeds = v()?.parse().map_err(|e| format!("--seeds: {e}"))?,
            "--jobs" => a.jobs = v()?.parse().map_err(|e| format!("--jobs: {e}"))?,
            "--out" => a.out = Some(PathBuf::from(v()?)),
            "--strategy" => a.strategy = v()?,
            "--bench" => a.smoke = false,
            "--only" => a.only = Some(v()?),
            "--budget" => a.budget = true,
            "--aiding" => a.aiding = true,
            "--lines" => a.lines = Some(v()?.split(',').map(|l| l.trim().to_string()).filter(|l| !l.is_empty()).collect()),
            s => return Err(format!("unknown argument {s}")),
        }
    }
    if a.seeds == 0 || a.jobs == 0 {
        return Err("--seeds and --jobs must be > 0".into());
    }
    if a.aiding && a.budget {
        return Err("--aiding and --budget are two different sets of lines: one at a time".into());
    }
    if let Some(lines) = &a.lines {
        if !a.budget {
            return Err("--lines needs --budget".into());
        }
        if let Some(l) = lines.iter().find(|l| !BUDGET.iter().any(|b| b.label == l.as_str())) {
            let known: Vec<&str> = BUDGET.iter().map(|b| b.label).collect();
            return Err(format!("--lines: no budget line {l} (lines: {})", known.join(", ")));
        }
    }
    Ok(a)
}

fn fmt(c: Option<Ci>, digits: usize) -> String {
    match c {
        Some(c) if c.half.is_finite() => format!("{:.*} ± {:.*}", digits, c.mean, digits, c.half),
        Some(c) => format!("{:.*}", digits, c.mean),
        None => "—".into(),
    }
}

fn main() {
    let args = match parse_args() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("dvl_dropouts: {e}");
            std::process::exit(2);
        }
    };
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let r = if args.budget { budget(&args, &root) } else { campaign(&args, &root) };
    if let Err(e) = r {
        eprintln!("dvl_dropouts: {e}");
        std::process::exit(1);
    }
}

/// The default run and `--aiding`: `params/campaigns/dvl.toml` with the bench's seeds, strategy
/// and estimators, through the campaign engine.
fn campaign(args: &Args, root: &Path) -> Result<(), String> {
    let plan_file = root.join("params/campaigns/dvl.toml");
    let mut plan = Plan::load(&plan_file).map_err(|e| e.to_string())?;
    for p in [&mut plan.mission, &mut plan.params, &mut plan.vehicle, &mut plan.gains] {
        *p = root.join(&*p);
    }
    plan.strategies = vec![args.strategy.clone()];
    plan.seeds = Seeds::Range { first: 1, count: args.seeds };
    let lines: &[&str] = if args.aiding { &AIDING_LINES } else { &DEFAULT_LINES };
    plan.estimators = Some(lines.iter().map(|l| l.to_string()).collect());
    let mut out = args.out.clone().unwrap_or_else(|| PathBuf::from(if args.aiding { "out/dvl-aiding" } else { "out/dvl" }));
    if args.smoke {
        plan.seeds = Seeds::List(vec![1]);
        (plan.current.speeds_mps, plan.current.directions_deg) = (vec![0.25], vec![90.0]);
        out = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("dvl_dropouts-smoke");
        let _ = std::fs::remove_dir_all(&out);
    }
    if let Some(o) = &args.only {
        plan.estimators = Some(vec![o.clone()]);
        plan.seeds = Seeds::List(vec![1]);
        (plan.current.speeds_mps, plan.current.directions_deg) = (vec![0.5], vec![0.0]);
        if std::env::var_os("DVL_DEBUG").is_some() {
            // the one run of the campaign, traced, and nothing written
            let e = plan.expand().map_err(|e| e.to_string())?;
            let job = e.jobs.first().ok_or("no job")?;
            let out = run_mission(&exec::spec(&e, job, Transport::Memory), &|_| {}).map_err(|e| e.to_string())?;
            trace(&out.truth, &out.estimates, &Condition { seed: 1, current_mps: 0.5, direction_deg: 0.0 });
            return Ok(());
        }
    }
    let cargs = CampaignArgs {
        command: None,
        plan: None,
        out: None,
        jobs: Some(args.jobs),
        shard: None,
        retry_failed: false,
        link: Transport::Memory,
        quiet: args.smoke,
        no_figures: args.smoke,
    };
    let name =
        format!("benches/dvl_dropouts{} (params/campaigns/dvl.toml, the bench's estimators)", if args.aiding { " --aiding" } else { "" });
    let report = run_plan(&plan, &name, &out, &cargs).map_err(|e| e.to_string())?;
    eprint!("{report}");
    let summary = out.join("summary.md");
    println!("{}", std::fs::read_to_string(&summary).map_err(|e| format!("{}: {e}", summary.display()))?);
    if args.smoke {
        let rows = rows::read(&out.join("runs.csv"), true).map_err(|e| e.to_string())?;
        let ok = rows.len() == lines.len()
            && rows.iter().all(|r| r.ok && r.metric("locked_rms_u_mps").is_some_and(f64::is_finite))
            && rows.iter().any(|r| r.config.ends_with(":ts") && r.metric("dropout_rms_u_mps").is_some_and(f64::is_finite));
        if !ok {
            return Err("(smoke) a run failed or gave no estimate".into());
        }
    }
    Ok(())
}

/// `--budget`: the budget's lines on every condition, by the bench's own loop.
fn budget(args: &Args, root: &Path) -> Result<(), String> {
    let strategy = StrategyKind::from_name(&args.strategy)
        .ok_or_else(|| format!("--strategy {}: {}", args.strategy, StrategyKind::expected_names()))?;
    let out = args.out.clone().unwrap_or_else(|| PathBuf::from("out/dvl"));
    let mission_file = root.join("params/missions/adcp_sss.waypoints");
    let mission = auv_sitl::vehicle::wpl::load_wpl(&mission_file).map_err(|e| e.to_string())?;
    let mut conds = Vec::new();
    let seeds = if args.smoke { 1 } else { args.seeds };
    for seed in 1..=seeds {
        for (c, d) in CURRENTS {
            conds.push(Condition { seed, current_mps: c, direction_deg: d });
        }
    }
    // the lines flown: `ts` always first, the pairing's reference
    let rows: Vec<Estimator> = BUDGET
        .iter()
        .enumerate()
        .filter(|(i, b)| *i == 0 || args.lines.as_ref().is_none_or(|l| l.iter().any(|l| l == b.label)))
        .map(|(_, b)| *b)
        .collect();
    let vehicle = root.join("params/vehicles/nps_auv.toml");
    let fast_lag_vehicle = rows.iter().any(|r| r.fast_lag).then(|| fast_lag_vehicle(&vehicle, &out)).transpose()?;
    let mut jobs: Vec<(usize, usize)> = (0..conds.len()).flat_map(|c| (0..rows.len()).map(move |e| (c, e))).collect();
    if let Some(o) = &args.only {
        jobs.retain(|(c, e)| *c == 3 && rows[*e].label == o.as_str());
    }
    let results: Mutex<Vec<Vec<Option<DvlFigures>>>> = Mutex::new(vec![vec![None; rows.len()]; conds.len()]);
    let next = AtomicUsize::new(0);
    let t0 = std::time::Instant::now();
    std::thread::scope(|s| {
        for _ in 0..args.jobs {
            s.spawn(|| {
                loop {
                    let k = next.fetch_add(1, Ordering::Relaxed);
                    let Some(&(ci_, ei)) = jobs.get(k) else { break };
                    let (mut cond, est) = (conds[ci_], rows[ei]);
                    if est.no_current {
                        cond.current_mps = 0.0;
                    }
                    let mut spec = RunSpec::new(strategy, mission.clone(), mission_file.display().to_string());
                    spec.name = format!("{}-s{}-c{}-d{}", est.label, cond.seed, cond.current_mps, cond.direction_deg);
                    spec.params_file = root.join("params/speed.parm");
                    spec.vehicle = if est.fast_lag { fast_lag_vehicle.clone().unwrap_or_else(|| vehicle.clone()) } else { vehicle.clone() };
                    spec.gains = root.join("params/observer_gains.toml");
                    spec.observer = est.observer;
                    spec.seed = cond.seed;
                    spec.truth_sensors = est.truth_sensors;
                    spec.companion_current = est.companion_current;
                    spec.actuator_feed = est.actuator_feed;
                    spec.plant_form = est.plant_form;
                    spec.sensor_noise = est.noise;
                    spec.observer_options = est.options;
                    spec.current = auv_sitl::plant::Current {
                        speed_mps: cond.current_mps,
                        direction_rad: cond.direction_deg.to_radians(),
                        vertical_mps: 0.0,
                    };
                    spec.transport = Transport::Memory;
                    spec.tlog = false;
                    spec.overrides = vec![("SPD_VEL_SRC".into(), if est.dvl_source { 1.0 } else { 0.0 })];
                    spec.overrides.extend(est.overrides.iter().map(|(k, v)| (k.to_string(), *v)));
                    spec.dvl = Some(auv_sitl::sensors::dvl::DvlConfig {
                        max_range_m: BUDGET_DVL.max_range_m,
                        dropouts: if est.dropouts { dvl::schedule(&BUDGET_DVL, cond.seed).unwrap_or_default() } else { Vec::new() },
                        water_track: est.water_track,
                        ..Default::default()
                    });
                    let r = match run_mission(&spec, &|_| {}) {
                        Ok(out) => {
                            if std::env::var_os("DVL_DEBUG").is_some() {
                                trace(&out.truth, &out.estimates, &cond);
                            }
                            Some(dvl::figures(&out.truth, &out.estimates, cond.current_mps, cond.direction_deg))
                        }
                        Err(e) => {
                            eprintln!("{}: {e}", spec.name);
                            None
                        }
                    };
                    if let Ok(mut g) = results.lock() {
                        g[ci_][ei] = r;
                    }
                    eprint!("\r{} of {} runs", k + 1, jobs.len());
                }
            });
        }
    });
    let wall = t0.elapsed().as_secs_f64();
    eprintln!();
    let res = results.into_inner().unwrap_or_default();
    let md = budget_summary(args, &rows, &res, wall);
    println!("{md}");
    if args.smoke {
        return Ok(());
    }
    std::fs::create_dir_all(&out).and_then(|_| std::fs::write(out.join("budget.md"), &md)).map_err(|e| format!("{}: {e}", out.display()))
}

/// `DVL_DEBUG=1`: the estimate against the truth every 100 s, and every 5 s in the dropouts.
fn trace(truth: &[TruthSample], est: &[EstimateSample], cond: &Condition) {
    let dir = cond.direction_deg.to_radians();
    let c_true = [cond.current_mps * dir.cos(), cond.current_mps * dir.sin()];
    for e in est {
        let k = truth.partition_point(|s| s.t_s < e.t_s - 1e-6);
        let Some(s) = truth.get(k).filter(|s| (s.t_s - e.t_s).abs() < 1e-6) else { continue };
        if (e.t_s % 100.0).abs() < 0.1 || (!s.dvl_locked && (e.t_s % 5.0).abs() < 0.1) {
            eprintln!(
                "t {:7.1} locked {} u {:.3} û {:.3} uw {:?} cur {:?} true {:?} psi {:.0}",
                e.t_s,
                s.dvl_locked,
                s.u_mps,
                e.x_hat[0],
                e.u_water_mps,
                e.current_ne_mps,
                c_true,
                s.psi_rad.to_degrees()
            );
        }
    }
}

/// A copy of the vehicle file in `dir` with the actuator lag (fins and shaft, `[actuators]
/// time_constant_s`) at 0.01 s instead of 0.1 s: the budget's `lag-0.01` line. Only the plant
/// reads that key (the observer model and its gains do not depend on it).
fn fast_lag_vehicle(vehicle: &std::path::Path, dir: &std::path::Path) -> Result<PathBuf, String> {
    let text = std::fs::read_to_string(vehicle).map_err(|e| format!("{}: {e}", vehicle.display()))?;
    let key = "time_constant_s = 0.1 ";
    if text.matches(key).count() != 1 {
        return Err(format!("{}: expected one `{key}` line to change for lag-0.01", vehicle.display()));
    }
    let path = dir.join("nps_auv_lag0.01.toml");
    std::fs::create_dir_all(dir)
        .and_then(|_| std::fs::write(&path, text.replace(key, "time_constant_s = 0.01")))
        .map_err(|e| format!("{}: {e}", path.display()))?;
    Ok(path)
}

/// The error budget's table (`--budget`): each line's û error during the dropouts, and paired by
/// condition against `ts` (row 0).
fn budget_summary(args: &Args, rows: &[Estimator], res: &[Vec<Option<DvlFigures>>], wall_s: f64) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let done = res.iter().flatten().filter(|r| r.is_some()).count();
    let _ = writeln!(
        s,
        "# Error budget: û during 60 s DVL dropouts, {} seeds × 5 currents, strategy `{}`\n\n{done} of {} runs completed in {wall_s:.0} s wall ({} jobs). Means over the conditions ± 95 % intervals (t, n − 1); \"paired\" = the line minus `ts` on the same condition (seed, current).\n",
        args.seeds,
        args.strategy,
        res.len() * rows.len(),
        args.jobs
    );
    let col = |e: usize, f: &dyn Fn(&DvlFigures) -> f64| -> Vec<f64> { res.iter().filter_map(|r| r[e].as_ref().map(f)).collect() };
    let paired = |e: usize, f: &dyn Fn(&DvlFigures) -> f64| -> Vec<f64> {
        res.iter().filter_map(|r| Some(f(r[e].as_ref()?) - f(r[0].as_ref()?))).collect()
    };
    let _ = writeln!(
        s,
        "| line | removed | û RMS, dropouts [mm/s] | paired − `ts` [mm/s] | mean û − u, dropouts [mm/s] | û max, dropouts [mm/s] | û RMS, locked [mm/s] | v̂ RMS, dropouts [mm/s] | runs |\n|---|---|---:|---:|---:|---:|---:|---:|---:|"
    );
    for (e, r) in rows.iter().enumerate() {
        let rms = |f: &DvlFigures| f.rms[0][0] * 1e3;
        let d = if e == 0 { "—".to_string() } else { fmt(ci(&paired(e, &rms)), 1) };
        let _ = writeln!(
            s,
            "| `{}` | {} | {} | {d} | {} | {} | {} | {} | {} |",
            r.label,
            r.what,
            fmt(ci(&col(e, &rms)), 1),
            fmt(ci(&col(e, &|f| f.mean[0][0] * 1e3)), 1),
            fmt(ci(&col(e, &|f| f.max[0][0] * 1e3)), 0),
            fmt(ci(&col(e, &|f| f.rms[1][0] * 1e3)), 1),
            fmt(ci(&col(e, &|f| f.rms[0][1] * 1e3)), 1),
            col(e, &rms).len()
        );
    }
    let _ = writeln!(s, "\nPer current (û RMS during dropouts [mm/s], mean over the seeds):\n");
    let currents = CURRENTS;
    let _ = writeln!(
        s,
        "| line | {} |\n|---|{}",
        currents.iter().map(|(c, d)| format!("{c} m/s → {d}°")).collect::<Vec<_>>().join(" | "),
        "---:|".repeat(currents.len())
    );
    for (e, r) in rows.iter().enumerate() {
        let cells: Vec<String> = (0..currents.len())
            .map(|k| {
                let v: Vec<f64> =
                    res.iter().skip(k).step_by(currents.len()).filter_map(|c| c[e].as_ref().map(|f| f.rms[0][0] * 1e3)).collect();
                fmt(ci(&v), 0)
            })
            .collect();
        let _ = writeln!(s, "| `{}` | {} |", r.label, cells.join(" | "));
    }
    s
}
