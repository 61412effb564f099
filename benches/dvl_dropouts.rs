//! The DVL-dropout bench (issue 12 §3): does the T-S observer earn its keep on the sensing a real
//! AUV has? Whole missions on the bundled SITL (in-memory link), seeds × currents, each with three
//! 60 s bottom-lock dropouts placed by the seed, flown with each estimator in the loop:
//!
//! | label | `--observer` | `SPD_VEL_SRC` | during a dropout |
//! |---|---|---|---|
//! | `ts` | ts | 1 (DVL + gyros) | gyros only, the model, the held unknown input |
//! | `luenberger` | luenberger | 1 | gyros only, the nominal linear model |
//! | `hold` | passthrough | 1 | the last DVL sample held |
//! | `autopilot` | passthrough | 0 | the autopilot's dead-reckoned velocity |
//! | `ts-locked` | ts | 1 | (no dropouts: the reference for Table 2) |
//! | `ts-no-Ax` | ts, `OBS_GAMMA_A` 0 | 1 | as `ts`, without the Â_δ x̂ part of the unknown input |
//! | `ts-aided` | ts, `SPD_AID` 1 | 1 | as `ts`, and its estimate aids the autopilot's dead reckoning |
//! | `ts-wt` | ts | 1 | the DVL's water track plus the held current estimate (C = I) |
//! | `ts-wt-aided` | ts, `SPD_AID` 1 | 1 | as `ts-wt`, and the estimate aids the dead reckoning |
//!
//! Figures, each a mean over the conditions ± its 95 % interval (t, n − 1):
//! * RMS and max error of û, v̂, ŵ (mm/s) and q̂, r̂ (deg/s) against the plant, during dropouts
//!   (the truth log's `dvl_locked` = 0) and outside them (locked, mission window);
//! * the current estimate (SPD_CUR_N/E) against the plant's current, RMS vector error after 600 s;
//! * Table 2 rows with dropouts minus without (`ts` − `ts-locked`, paired by condition).
//!
//! The DVL is a long-range one ([`DVL_MAX_RANGE_M`]), so that bottom lock is lost in the three
//! scheduled episodes only.
//!
//! `cargo bench --bench dvl_dropouts -- [--seeds N] [--strategy S] [--out DIR] [--jobs J]`
//! (release profile; ~1 s of CPU per mission). Writes `DIR/summary.md` (default `out/dvl`).
//! Under `cargo test --all-targets` (no `--bench` argument) it flies one condition only, as a
//! smoke test. `--only LABEL` with `DVL_DEBUG=1` traces one run (debugging).
//!
//! **The error budget** (`--budget [--lines L1,L2,...]`, issue 21 §1, docs/observer-dvl.md "The
//! error budget"): instead of the estimators above, the `ts` estimator flown with one error source
//! removed at a time (the lines of [`BUDGET`]), each paired by condition with `ts` itself, which
//! is always flown. Writes `DIR/budget.md`. The switches are `RunSpec`'s error-budget fields (the
//! defaults change nothing) and two things done here: the plant's current set to 0 (`no-current`)
//! and a copy of the vehicle file with a faster actuator lag (`lag-0.01`, written to `DIR`).
//!
//! **Aiding** (`--aiding`, issue 21 §4, docs/observer-dvl.md "Aiding the vehicle"): only the lines
//! of [`AIDING`] — `ts`, `ts-locked`, `ts` with `SPD_AID` 1, and the same two with the filtered
//! hold of the error budget's fix — and the Table 2 rows with dropouts minus without, each line
//! paired by condition with `ts-locked`, and the aided lines with their unaided twins. Writes
//! `DIR/aiding.md`.

use std::path::PathBuf;
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use auv_sitl::plant::PlantForm;
use auv_sitl::sensors::SensorNoise;
use auvspeed::campaign::stats::{Ci, ci};
use auvspeed::companion::{ObserverKind, ObserverOptions, StrategyArg};
use auvspeed::report::metrics::{EstimateSample, RunMetrics, TruthSample, mission_window};
use auvspeed::rng::SplitMix64;
use auvspeed::runner::{ActuatorFeed, CompanionCurrent, RunSpec, Transport, run_mission};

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

const ESTIMATORS: [Estimator; 10] = [
    TS,
    Estimator { label: "luenberger", observer: ObserverKind::Luenberger, ..TS },
    Estimator { label: "hold", observer: ObserverKind::Passthrough, ..TS },
    Estimator { label: "autopilot", observer: ObserverKind::Passthrough, dvl_source: false, ..TS },
    Estimator { label: "ts-locked", dropouts: false, ..TS },
    // the T-S observer without the state-multiplying unknown input Â_δ x̂ (γ_A = 0): â and B̂_δ τ̃ only
    Estimator { label: "ts-no-Ax", overrides: &[("OBS_GAMMA_A", 0.0)], ..TS },
    // the T-S observer holding the laws' unknown input at the loss (OBS_HOLD_TAU 0, the earlier default)
    TS_HOLD_0,
    TS_AIDED,
    // the DVL falls back to its water track; the companion adds the held current estimate
    Estimator { label: "ts-wt", what: "ts, DVL water track", water_track: true, ..TS },
    Estimator { label: "ts-wt-aided", what: "ts, water track, SPD_AID 1", water_track: true, overrides: &[("SPD_AID", 1.0)], ..TS },
];

/// `ts` with OBS_HOLD_TAU 0: the laws' unknown input held at the loss, as before the budget's fix.
const TS_HOLD_0: Estimator = Estimator {
    label: "ts-hold-0",
    what: "ts, OBS_HOLD_TAU 0",
    options: ObserverOptions { exact_f: false, hold_filter_s: Some(0.0) },
    ..TS
};

/// `ts` with its estimate aiding the autopilot's dead reckoning through the dropouts (`SPD_AID` 1).
const TS_AIDED: Estimator = Estimator { label: "ts-aided", what: "ts, SPD_AID 1", overrides: &[("SPD_AID", 1.0)], ..TS };

/// The lines of `--aiding`: the reference pair, the aided `ts`, and the same with the unfiltered
/// hold (OBS_HOLD_TAU 0), aided and not.
const AIDING: [Estimator; 5] = [
    TS,
    Estimator { label: "ts-locked", what: "ts without dropouts (the reference)", dropouts: false, ..TS },
    TS_AIDED,
    TS_HOLD_0,
    Estimator { label: "ts-hold-0-aided", what: "ts-hold-0, SPD_AID 1", overrides: &[("SPD_AID", 1.0)], ..TS_HOLD_0 },
];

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
/// Index of `ts-locked`, the reference of the Table 2 differences.
const LOCKED: usize = 4;

/// The estimators compared with `ts-locked`.
fn others() -> impl Iterator<Item = usize> {
    (0..ESTIMATORS.len()).filter(|e| *e != LOCKED)
}

/// A long-range DVL (150 kHz class, bottom track to ~300 m): with the default 90 m the mission's
/// first ~110 m of dive from the surface (200 m of water) and its last ascent are out of range,
/// and the figures would mix that with the dropout episodes under study.
const DVL_MAX_RANGE_M: f64 = 300.0;

#[derive(Clone, Copy, Debug)]
struct Condition {
    seed: u64,
    current_mps: f64,
    direction_deg: f64,
}

/// Three 60 s episodes in [300, 2700] s, at least 120 s apart, from the seed (SplitMix64, so the
/// schedule is the same for every estimator of a condition).
fn dropouts(seed: u64) -> Vec<(f64, f64)> {
    let mut rng = SplitMix64(seed ^ 0xD71_D50_u64);
    loop {
        let mut s: Vec<f64> = (0..3).map(|_| 300.0 + rng.next_f64() * 2340.0).collect();
        s.sort_by(f64::total_cmp);
        if s.windows(2).all(|w| w[1] - w[0] >= 180.0) {
            return s.into_iter().map(|t| (t, 60.0)).collect();
        }
    }
}

/// One run's figures.
#[derive(Clone, Debug, Default)]
struct Figures {
    /// [during, outside] × [u, v, w, q, r]: RMS and max |error|.
    rms: [[f64; 5]; 2],
    max: [[f64; 5]; 2],
    /// [during, outside] × [u, v, w, q, r]: mean signed error (estimate − truth).
    mean: [[f64; 5]; 2],
    current_rms_mps: f64,
    current_rms_dropout_mps: f64,
    /// Locked, after 600 s: RMS error of the current's speed [m/s] and, with a current, of its
    /// direction [deg].
    current_speed_rms_mps: f64,
    current_dir_rms_deg: f64,
    metrics: Option<RunMetrics>,
    dropout_s: f64,
}

fn truth_at(truth: &[TruthSample], t: f64) -> Option<&TruthSample> {
    let k = truth.partition_point(|s| s.t_s < t - 1e-6);
    truth.get(k).filter(|s| (s.t_s - t).abs() < 1e-6)
}

fn figures(truth: &[TruthSample], est: &[EstimateSample], cond: &Condition, metrics: RunMetrics) -> Figures {
    let mut f = Figures::default();
    let (mut sq, mut sum, mut n) = ([[0.0; 5]; 2], [[0.0; 5]; 2], [0usize; 2]);
    let (mut csq, mut cn, mut dsq, mut dn) = (0.0, 0usize, 0.0, 0usize);
    let (mut ssq, mut asq, mut an) = (0.0, 0.0, 0usize);
    let dir = cond.direction_deg.to_radians();
    let c_true = [cond.current_mps * dir.cos(), cond.current_mps * dir.sin()];
    let Some((from, to)) = mission_window(truth) else { return f };
    let (t0, t1) = (truth[from].t_s, truth[to - 1].t_s);
    for e in est.iter().filter(|e| e.t_s >= t0 && e.t_s <= t1) {
        let Some(s) = truth_at(truth, e.t_s) else { continue };
        let k = if s.dvl_locked { 1 } else { 0 };
        if k == 0 {
            f.dropout_s += 0.2;
        }
        let x = [s.u_mps, s.v_mps, s.w_mps, s.q_radps, s.r_radps];
        for i in 0..5 {
            let scale = if i < 3 { 1e3 } else { 180.0 / std::f64::consts::PI };
            let err = (e.x_hat[i] - x[i]) * scale;
            sq[k][i] += err * err;
            sum[k][i] += err;
            f.max[k][i] = f.max[k][i].max(err.abs());
        }
        n[k] += 1;
        if std::env::var_os("DVL_DEBUG").is_some() && ((e.t_s % 100.0).abs() < 0.1 || (!s.dvl_locked && (e.t_s % 5.0).abs() < 0.1)) {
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
        if let Some([cn_, ce]) = e.current_ne_mps
            && e.t_s > 600.0
        {
            let d2 = (cn_ - c_true[0]).powi(2) + (ce - c_true[1]).powi(2);
            if k == 1 {
                csq += d2;
                cn += 1;
                ssq += (cn_.hypot(ce) - cond.current_mps).powi(2);
                if cond.current_mps > 0.0 {
                    let da = (ce.atan2(cn_) - dir).to_degrees();
                    let da = (da + 180.0).rem_euclid(360.0) - 180.0;
                    asq += da * da;
                    an += 1;
                }
            } else {
                dsq += d2;
                dn += 1;
            }
        }
    }
    for k in 0..2 {
        f.rms[k] = sq[k].map(|s| if n[k] > 0 { (s / n[k] as f64).sqrt() } else { f64::NAN });
        f.mean[k] = sum[k].map(|s| if n[k] > 0 { s / n[k] as f64 } else { f64::NAN });
        if n[k] == 0 {
            f.max[k] = [f64::NAN; 5];
        }
    }
    f.current_rms_mps = if cn > 0 { (csq / cn as f64).sqrt() } else { f64::NAN };
    f.current_rms_dropout_mps = if dn > 0 { (dsq / dn as f64).sqrt() } else { f64::NAN };
    f.current_speed_rms_mps = if cn > 0 { (ssq / cn as f64).sqrt() } else { f64::NAN };
    f.current_dir_rms_deg = if an > 0 { (asq / an as f64).sqrt() } else { f64::NAN };
    f.metrics = Some(metrics);
    f
}

struct Args {
    /// Debugging: run only this estimator label on the first condition with a current.
    only: Option<String>,
    /// Without `--bench` (what `cargo test --all-targets` runs): one condition, five missions, a
    /// smoke check that the bench runs; nothing written.
    smoke: bool,
    seeds: u64,
    strategy: StrategyArg,
    out: PathBuf,
    jobs: usize,
    /// `--budget`: fly the error budget's lines ([`BUDGET`]) instead of [`ESTIMATORS`].
    budget: bool,
    /// `--lines a,b`: only these budget lines (and `ts`, the reference).
    lines: Option<Vec<String>>,
    /// `--aiding`: fly the lines of [`AIDING`] instead of [`ESTIMATORS`].
    aiding: bool,
}

fn parse_args() -> Result<Args, String> {
    let mut a = Args {
        only: None,
        smoke: true,
        seeds: 10,
        strategy: StrategyArg::Switching,
        out: PathBuf::from("out/dvl"),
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
            "--out" => a.out = PathBuf::from(v()?),
            "--strategy" => {
                a.strategy = match v()?.as_str() {
                    "switching" => StrategyArg::Switching,
                    "switching-preview" => StrategyArg::SwitchingPreview,
                    "pid" => StrategyArg::Pid,
                    "thrust" => StrategyArg::Thrust,
                    s => return Err(format!("--strategy {s}: switching, switching-preview, pid or thrust")),
                }
            }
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
    let mission_file = root.join("params/missions/adcp_sss.waypoints");
    let mission = match auv_sitl::vehicle::wpl::load_wpl(&mission_file) {
        Ok(m) => m,
        Err(e) => {
            eprintln!("dvl_dropouts: {}: {e}", mission_file.display());
            std::process::exit(1);
        }
    };
    let mut conds = Vec::new();
    for seed in 1..=args.seeds {
        for (c, d) in [(0.0, 0.0), (0.25, 0.0), (0.25, 90.0), (0.5, 0.0), (0.5, 90.0)] {
            conds.push(Condition { seed, current_mps: c, direction_deg: d });
        }
    }
    if args.smoke {
        conds = vec![Condition { seed: 1, current_mps: 0.25, direction_deg: 90.0 }];
    }
    // the lines flown: the estimators, or the budget's (`ts` always first, the pairing's reference)
    let rows: Vec<Estimator> = if args.budget {
        BUDGET
            .iter()
            .enumerate()
            .filter(|(i, b)| *i == 0 || args.lines.as_ref().is_none_or(|l| l.iter().any(|l| l == b.label)))
            .map(|(_, b)| *b)
            .collect()
    } else if args.aiding {
        AIDING.to_vec()
    } else {
        ESTIMATORS.to_vec()
    };
    let vehicle = root.join("params/vehicles/nps_auv.toml");
    let fast_lag_vehicle = match rows.iter().any(|r| r.fast_lag).then(|| fast_lag_vehicle(&vehicle, &args.out)).transpose() {
        Ok(v) => v,
        Err(e) => {
            eprintln!("dvl_dropouts: {e}");
            std::process::exit(1);
        }
    };
    let mut jobs: Vec<(usize, usize)> = (0..conds.len()).flat_map(|c| (0..rows.len()).map(move |e| (c, e))).collect();
    if let Some(o) = &args.only {
        jobs.retain(|(c, e)| *c == 3 && rows[*e].label == o.as_str());
    }
    let results: Mutex<Vec<Vec<Option<Figures>>>> = Mutex::new(vec![vec![None; rows.len()]; conds.len()]);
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
                    let mut spec = RunSpec::new(args.strategy, mission.clone(), mission_file.display().to_string());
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
                        max_range_m: DVL_MAX_RANGE_M,
                        dropouts: if est.dropouts { dropouts(cond.seed) } else { Vec::new() },
                        water_track: est.water_track,
                        ..Default::default()
                    });
                    let r = match run_mission(&spec, &|_| {}) {
                        Ok(out) => Some(figures(&out.truth, &out.estimates, &cond, out.metrics)),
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
    let md = if args.budget {
        budget_summary(&args, &rows, &res, wall)
    } else if args.aiding {
        aiding_summary(&args, &rows, &res, wall)
    } else {
        summary(&args, &conds, &res, wall)
    };
    println!("{md}");
    if args.smoke {
        let all = res.iter().flatten().all(|r| r.as_ref().is_some_and(|f| f.rms[1][0].is_finite()));
        if !all {
            eprintln!("dvl_dropouts (smoke): a run failed or gave no estimate");
            std::process::exit(1);
        }
        return;
    }
    let file = if args.budget {
        "budget.md"
    } else if args.aiding {
        "aiding.md"
    } else {
        "summary.md"
    };
    if let Err(e) = std::fs::create_dir_all(&args.out).and_then(|_| std::fs::write(args.out.join(file), &md)) {
        eprintln!("dvl_dropouts: {}: {e}", args.out.display());
        std::process::exit(1);
    }
}

/// A Table 2 row: name, metric, scale, digits.
type Table2Row = (&'static str, fn(&RunMetrics) -> Option<f64>, f64, usize);

/// The Table 2 rows the dropout figures compare.
const TABLE2: [Table2Row; 7] = [
    ("Turn overshoot along x [m]", |m| m.turn_overshoot_x_m, 1.0, 2),
    ("Turn overshoot along y [m]", |m| m.turn_overshoot_y_m, 1.0, 2),
    ("Dive overshoot [m]", |m| m.dive_overshoot_m, 1.0, 3),
    ("Max heel on survey legs [deg]", |m| m.max_heel_rad, 180.0 / std::f64::consts::PI, 2),
    ("Mission time [s]", |m| Some(m.mission_time_s), 1.0, 1),
    ("Propulsive energy [kJ]", |m| Some(m.propulsive_energy_j), 1e-3, 1),
    ("RMS cross-track error [m]", |m| Some(m.rms_cross_track_m), 1.0, 3),
];

/// `--aiding`: the Table 2 rows of each line (row 1 is `ts-locked`, the reference), each line minus
/// `ts-locked` paired by condition, and each aided line (`X-aided`) minus its unaided twin (`X`).
fn aiding_summary(args: &Args, rows: &[Estimator], res: &[Vec<Option<Figures>>], wall_s: f64) -> String {
    use std::fmt::Write;
    const LOCKED_ROW: usize = 1;
    let mut s = String::new();
    let done = res.iter().flatten().filter(|r| r.is_some()).count();
    let _ = writeln!(
        s,
        "# Aiding the vehicle through DVL dropouts: {} seeds × 5 currents, strategy `{}`, 3 × 60 s dropouts per mission\n\n{done} of {} runs completed in {wall_s:.0} s wall ({} jobs). Means over the conditions ± 95 % intervals (t, n − 1); differences paired by condition (seed, current).\n",
        args.seeds,
        args.strategy.name(),
        res.len() * rows.len(),
        args.jobs
    );
    let metric = |e: usize, get: fn(&RunMetrics) -> Option<f64>, scale: f64| -> Vec<f64> {
        res.iter().filter_map(|r| r[e].as_ref()?.metrics.as_ref().and_then(get).map(|v| v * scale)).collect()
    };
    let paired = |a: usize, b: usize, get: fn(&RunMetrics) -> Option<f64>, scale: f64| -> Vec<f64> {
        res.iter()
            .filter_map(|r| {
                let x = r[a].as_ref()?.metrics.as_ref().and_then(get)?;
                let y = r[b].as_ref()?.metrics.as_ref().and_then(get)?;
                Some((x - y) * scale)
            })
            .collect()
    };
    let _ = writeln!(s, "## The lines\n\n| line | what | runs |\n|---|---|---:|");
    for (e, r) in rows.iter().enumerate() {
        let _ = writeln!(s, "| `{}` | {} | {} |", r.label, r.what, res.iter().filter(|c| c[e].is_some()).count());
    }
    let _ = writeln!(
        s,
        "\n## Table 2 rows\n\n| metric | {} |\n|---|{}",
        rows.iter().map(|r| format!("`{}`", r.label)).collect::<Vec<_>>().join(" | "),
        "---:|".repeat(rows.len())
    );
    for (name, get, scale, dg) in TABLE2 {
        let cells: Vec<String> = (0..rows.len()).map(|e| fmt(ci(&metric(e, get, scale)), dg)).collect();
        let _ = writeln!(s, "| {name} | {} |", cells.join(" | "));
    }
    let with_drops: Vec<usize> = (0..rows.len()).filter(|e| *e != LOCKED_ROW).collect();
    let _ = writeln!(
        s,
        "\n## With dropouts minus without (each line minus `ts-locked`)\n\n| metric | {} |\n|---|{}",
        with_drops.iter().map(|e| format!("`{}` − locked", rows[*e].label)).collect::<Vec<_>>().join(" | "),
        "---:|".repeat(with_drops.len())
    );
    for (name, get, scale, dg) in TABLE2 {
        let cells: Vec<String> = with_drops.iter().map(|e| fmt(ci(&paired(*e, LOCKED_ROW, get, scale)), dg)).collect();
        let _ = writeln!(s, "| {name} | {} |", cells.join(" | "));
    }
    // each aided line (`X-aided`) against its unaided twin (`X`)
    let twins: Vec<(usize, usize)> = rows
        .iter()
        .enumerate()
        .filter_map(|(a, r)| {
            let base = r.label.strip_suffix("-aided")?;
            Some((a, rows.iter().position(|t| t.label == base)?))
        })
        .collect();
    let _ = writeln!(
        s,
        "\n## What aiding changes (each aided line minus its unaided twin)\n\n| metric | {} |\n|---|{}",
        twins.iter().map(|(a, b)| format!("`{}` − `{}`", rows[*a].label, rows[*b].label)).collect::<Vec<_>>().join(" | "),
        "---:|".repeat(twins.len())
    );
    for (name, get, scale, dg) in TABLE2 {
        let cells: Vec<String> = twins.iter().map(|(a, b)| fmt(ci(&paired(*a, *b, get, scale)), dg)).collect();
        let _ = writeln!(s, "| {name} | {} |", cells.join(" | "));
    }
    let _ = writeln!(
        s,
        "\nû RMS during the dropouts [mm/s]: {}.",
        rows.iter()
            .enumerate()
            .filter(|(e, _)| *e != LOCKED_ROW)
            .map(|(e, r)| format!(
                "`{}` {}",
                r.label,
                fmt(ci(&res.iter().filter_map(|c| c[e].as_ref().map(|f| f.rms[0][0])).collect::<Vec<_>>()), 1)
            ))
            .collect::<Vec<_>>()
            .join(", ")
    );
    s
}

fn summary(args: &Args, conds: &[Condition], res: &[Vec<Option<Figures>>], wall_s: f64) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let done = res.iter().flatten().filter(|r| r.is_some()).count();
    let _ = writeln!(
        s,
        "# DVL dropouts: {} seeds × 5 currents, strategy `{}`, 3 × 60 s dropouts per mission\n\n{done} of {} runs completed in {wall_s:.0} s wall ({} jobs).\n",
        args.seeds,
        args.strategy.name(),
        res.len() * ESTIMATORS.len(),
        args.jobs
    );
    let col = |e: usize, f: &dyn Fn(&Figures) -> f64| -> Vec<f64> { res.iter().filter_map(|r| r[e].as_ref().map(f)).collect() };
    let names = ["û [mm/s]", "v̂ [mm/s]", "ŵ [mm/s]", "q̂ [deg/s]", "r̂ [deg/s]"];
    for (k, when) in [(0usize, "during dropouts"), (1, "outside dropouts (DVL locked)")] {
        for (stat, label) in [(0usize, "RMS"), (1, "max")] {
            let _ = writeln!(s, "## {label} error {when}\n\n| estimator | {} |\n|---|{}", names.join(" | "), "---:|".repeat(5));
            for (e, est) in ESTIMATORS.iter().enumerate() {
                if k == 0 && !est.dropouts {
                    continue;
                }
                let cells: Vec<String> = (0..5)
                    .map(|i| {
                        let v = col(e, &|f| if stat == 0 { f.rms[k][i] } else { f.max[k][i] });
                        fmt(ci(&v), if i < 3 { 1 } else { 3 })
                    })
                    .collect();
                let _ = writeln!(s, "| `{}` | {} |", est.label, cells.join(" | "));
            }
            let _ = writeln!(s);
        }
    }
    // paired ratios during dropouts: ts / luenberger, ts / hold, ts / autopilot (û RMS)
    let _ = writeln!(
        s,
        "## Paired: û RMS during dropouts, `ts` minus each baseline [mm/s]\n\n| baseline | difference | ratio of means |\n|---|---:|---:|"
    );
    for (e, est) in ESTIMATORS.iter().enumerate().filter(|(e, _)| *e != 0 && *e != LOCKED) {
        let d: Vec<f64> = res.iter().filter_map(|r| Some(r[0].as_ref()?.rms[0][0] - r[e].as_ref()?.rms[0][0])).collect();
        let a = ci(&col(0, &|f| f.rms[0][0])).map_or(f64::NAN, |c| c.mean);
        let b = ci(&col(e, &|f| f.rms[0][0])).map_or(f64::NAN, |c| c.mean);
        let _ = writeln!(s, "| `{}` | {} | {:.2} |", est.label, fmt(ci(&d), 1), a / b);
    }
    let _ = writeln!(
        s,
        "\n## Current estimate (SPD_CUR_N/E) against the plant, after 600 s (RMS)\n\n| estimator | vector error, locked [m/s] | vector error, dropouts [m/s] | speed error, locked [m/s] | direction error, locked [deg] (current > 0) |\n|---|---:|---:|---:|---:|"
    );
    for (e, est) in ESTIMATORS.iter().enumerate() {
        let _ = writeln!(
            s,
            "| `{}` | {} | {} | {} | {} |",
            est.label,
            fmt(ci(&col(e, &|f| f.current_rms_mps)), 3),
            fmt(ci(&col(e, &|f| f.current_rms_dropout_mps)), 3),
            fmt(ci(&col(e, &|f| f.current_speed_rms_mps)), 3),
            fmt(ci(&col(e, &|f| f.current_dir_rms_deg)), 1)
        );
    }
    let _ = writeln!(s, "\n## Table 2 with dropouts: each estimator minus `ts-locked` (no dropouts), paired by condition\n");
    let rows = TABLE2;
    let _ = writeln!(
        s,
        "| metric | `ts-locked` | {} |\n|---|---:|{}",
        others().map(|e| format!("`{}` − locked", ESTIMATORS[e].label)).collect::<Vec<_>>().join(" | "),
        "---:|".repeat(ESTIMATORS.len() - 1)
    );
    for (name, get, scale, dg) in rows {
        let base = col(LOCKED, &|f| f.metrics.as_ref().and_then(get).map_or(f64::NAN, |v| v * scale));
        let mut cells = vec![fmt(ci(&base), dg)];
        for e in others() {
            let d: Vec<f64> = res
                .iter()
                .filter_map(|r| {
                    let a = r[e].as_ref()?.metrics.as_ref().and_then(get)?;
                    let b = r[LOCKED].as_ref()?.metrics.as_ref().and_then(get)?;
                    Some((a - b) * scale)
                })
                .collect();
            cells.push(fmt(ci(&d), dg));
        }
        let _ = writeln!(s, "| {name} | {} |", cells.join(" | "));
    }
    let mean_drop = ci(&col(0, &|f| f.dropout_s)).map_or(f64::NAN, |c| c.mean);
    let _ = writeln!(s, "\nDropout time in the mission window per run: {mean_drop:.0} s (3 × 60 s scheduled; {} conditions).", conds.len());
    s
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
fn budget_summary(args: &Args, rows: &[Estimator], res: &[Vec<Option<Figures>>], wall_s: f64) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let done = res.iter().flatten().filter(|r| r.is_some()).count();
    let _ = writeln!(
        s,
        "# Error budget: û during 60 s DVL dropouts, {} seeds × 5 currents, strategy `{}`\n\n{done} of {} runs completed in {wall_s:.0} s wall ({} jobs). Means over the conditions ± 95 % intervals (t, n − 1); \"paired\" = the line minus `ts` on the same condition (seed, current).\n",
        args.seeds,
        args.strategy.name(),
        res.len() * rows.len(),
        args.jobs
    );
    let col = |e: usize, f: &dyn Fn(&Figures) -> f64| -> Vec<f64> { res.iter().filter_map(|r| r[e].as_ref().map(f)).collect() };
    let paired = |e: usize, f: &dyn Fn(&Figures) -> f64| -> Vec<f64> {
        res.iter().filter_map(|r| Some(f(r[e].as_ref()?) - f(r[0].as_ref()?))).collect()
    };
    let _ = writeln!(
        s,
        "| line | removed | û RMS, dropouts [mm/s] | paired − `ts` [mm/s] | mean û − u, dropouts [mm/s] | û max, dropouts [mm/s] | û RMS, locked [mm/s] | v̂ RMS, dropouts [mm/s] | runs |\n|---|---|---:|---:|---:|---:|---:|---:|---:|"
    );
    for (e, r) in rows.iter().enumerate() {
        let rms = |f: &Figures| f.rms[0][0];
        let d = if e == 0 { "—".to_string() } else { fmt(ci(&paired(e, &rms)), 1) };
        let _ = writeln!(
            s,
            "| `{}` | {} | {} | {d} | {} | {} | {} | {} | {} |",
            r.label,
            r.what,
            fmt(ci(&col(e, &rms)), 1),
            fmt(ci(&col(e, &|f| f.mean[0][0])), 1),
            fmt(ci(&col(e, &|f| f.max[0][0])), 0),
            fmt(ci(&col(e, &|f| f.rms[1][0])), 1),
            fmt(ci(&col(e, &|f| f.rms[0][1])), 1),
            col(e, &rms).len()
        );
    }
    let _ = writeln!(s, "\nPer current (û RMS during dropouts [mm/s], mean over the seeds):\n");
    let currents = [(0.0, 0.0), (0.25, 0.0), (0.25, 90.0), (0.5, 0.0), (0.5, 90.0)];
    let _ = writeln!(
        s,
        "| line | {} |\n|---|{}",
        currents.iter().map(|(c, d)| format!("{c} m/s → {d}°")).collect::<Vec<_>>().join(" | "),
        "---:|".repeat(currents.len())
    );
    for (e, r) in rows.iter().enumerate() {
        let cells: Vec<String> = (0..currents.len())
            .map(|k| {
                let v: Vec<f64> = res.iter().skip(k).step_by(currents.len()).filter_map(|c| c[e].as_ref().map(|f| f.rms[0][0])).collect();
                fmt(ci(&v), 0)
            })
            .collect();
        let _ = writeln!(s, "| `{}` | {} |", r.label, cells.join(" | "));
    }
    s
}
