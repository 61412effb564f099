//! `PLAN.toml`: what a campaign runs, checked in full before anything runs, and its expansion into
//! jobs (one mission each).
//!
//! A plan crosses *configurations* (the strategies under test, and the constant-speed family that
//! draws the frontier) with *conditions* (seed × current speed × current direction). Every
//! configuration meets every condition, so the difference between a strategy and the frontier is
//! taken on the same seed (same sensor noise, same perturbed plant) and the same current: a paired
//! difference. A current of 0 m/s is run once, at the first direction (its direction means
//! nothing).
//!
//! Perturbation: with `[perturbation] rel = ε`, each of the plant's hydrodynamic derivatives is
//! scaled by (1 + e), e uniform in ±ε, drawn from the condition's seed, while the companion keeps
//! the nominal model: the mismatch the observer's adaptation is meant to absorb.
//!
//! DVL dropouts ([`super::dvl`]): with a `[dvl]` table every run flies the long-range DVL with the
//! seed's dropout schedule and adds its estimation errors to `runs.csv`; with `estimators = [...]`
//! as well, each strategy is flown with each estimator (a configuration `strategy:estimator`), the
//! estimator setting the observer, `SPD_VEL_SRC`, its overrides and whether the DVL drops out. The
//! keys a plan without them did not have are written back only when set, so such a plan's
//! `plan.toml`, jobs and `runs.csv` are what they were before.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use clap::ValueEnum;
use serde::{Deserialize, Serialize};

use super::dvl::{self, DvlPlan};
use crate::companion::{ObserverKind, ObserverOptions};
use crate::speed::StrategyKind;

/// The most runs a plan may have: 10⁶, ~25 core-days of the ADCP/SSS mission, expanded in ~2 s and
/// ~120 MB (docs/campaign.md, "How big a plan"). A plan past it is refused before it is expanded.
pub const MAX_RUNS: usize = 1_000_000;

/// Errors of a plan: each names the key and the reason.
#[derive(Debug, thiserror::Error)]
pub enum PlanError {
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{path}: {reason}")]
    Toml { path: PathBuf, reason: String },
    #[error("plan key `{key}`: {reason}")]
    Invalid { key: String, reason: String },
}

fn invalid(key: &str, reason: impl Into<String>) -> PlanError {
    PlanError::Invalid { key: key.to_string(), reason: reason.into() }
}

/// The seeds: a list, or `{ first = 1, count = 20 }`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Seeds {
    List(Vec<u64>),
    Range { first: u64, count: u64 },
}

/// Speeds: a list, or `{ from = 1.8, to = 2.5, step = 0.1 }` (both ends included).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Speeds {
    List(Vec<f64>),
    Range { from: f64, to: f64, step: f64 },
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CurrentSet {
    /// Current speeds [m/s].
    pub speeds_mps: Vec<f64>,
    /// Directions the current flows towards, clockwise from north (+x) [deg].
    #[serde(default = "zero_dir")]
    pub directions_deg: Vec<f64>,
}

fn zero_dir() -> Vec<f64> {
    vec![0.0]
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Frontier {
    /// SPD_CRUISE of each constant-speed run of `pid` (THR_CRUISE at the trim thrust of each).
    pub speeds_mps: Speeds,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PerturbationPlan {
    /// ε: each hydrodynamic derivative of the plant × (1 + e), e uniform in ±ε (0 < ε < 1).
    pub rel: f64,
}

/// A shipped default of the plan: relative to the working directory, else in the source tree the
/// binary was built from (`auv_mavlink::shipped`); a path the plan names is taken as written.
fn shipped(default: &str, key: &str) -> PathBuf {
    auv_mavlink::shipped::resolve(Path::new(default), Path::new(env!("CARGO_MANIFEST_DIR")), &format!("the plan key `{key}`"))
        .path()
        .to_path_buf()
}
fn default_params() -> PathBuf {
    shipped("params/speed.parm", "params")
}
fn default_vehicle() -> PathBuf {
    shipped("params/vehicles/nps_auv.toml", "vehicle")
}
fn default_gains() -> PathBuf {
    shipped("params/observer_gains.toml", "gains")
}
fn default_observer() -> String {
    "ts".into()
}
fn default_timeout() -> f64 {
    8000.0
}
fn default_log_hz() -> u32 {
    10
}

/// A campaign plan as written (paths relative to the working directory, as the demo's flags).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Plan {
    /// Mission (QGC WPL 110).
    pub mission: PathBuf,
    #[serde(default = "default_params")]
    pub params: PathBuf,
    #[serde(default = "default_vehicle")]
    pub vehicle: PathBuf,
    #[serde(default = "default_gains")]
    pub gains: PathBuf,
    #[serde(default = "default_observer")]
    pub observer: String,
    /// Strategies under test: `pid` (SPD_CRUISE), `thrust` (THR_CRUISE = trim thrust at
    /// SPD_CRUISE), `switching`.
    pub strategies: Vec<String>,
    /// DVL estimators ([`dvl::ESTIMATORS`]), crossed with the strategies; needs `[dvl]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub estimators: Option<Vec<String>>,
    pub seeds: Seeds,
    pub current: CurrentSet,
    pub frontier: Option<Frontier>,
    pub perturbation: Option<PerturbationPlan>,
    /// The DVL and its dropout schedule.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dvl: Option<DvlPlan>,
    /// Noise-free sensors.
    #[serde(default)]
    pub truth_sensors: bool,
    /// Simulated time after which an incomplete mission is recorded as failed [s].
    #[serde(default = "default_timeout")]
    pub timeout_s: f64,
    /// Truth sampling rate of the metrics [Hz] (a divisor of 100, at most 50).
    #[serde(default = "default_log_hz")]
    pub log_hz: u32,
    /// SPD_NVF_HZ, the rate of the companion's estimates the observer's errors are taken from
    /// [Hz] (default 1; with `[dvl]` a whole number dividing `log_hz`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub estimates_hz: Option<f64>,
    /// Parameters set for every run, after `params` (name = value).
    #[serde(default)]
    pub overrides: BTreeMap<String, f64>,
    /// The plant's equations: `physics` (the default) or `published` (docs/vehicle.md §4).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub plant_form: Option<String>,
}

/// One configuration of the plan: a strategy under test (with an estimator when the plan has an
/// `estimators` axis) or one constant-speed run of the frontier.
#[derive(Debug, Clone, PartialEq)]
pub struct Config {
    /// `pid`, `thrust`, `switching`, `const-2.10` for the frontier, `switching:ts` with estimators.
    pub label: String,
    pub strategy: StrategyKind,
    pub frontier: bool,
    pub spd_cruise_mps: f64,
    pub thr_cruise_n: f64,
    /// The plan's overrides plus SPD_CRUISE / THR_CRUISE of this configuration (with an
    /// estimator: plus SPD_VEL_SRC and the estimator's).
    pub overrides: Vec<(String, f64)>,
    /// The estimator of the `estimators` axis (None: the plan's `observer`).
    pub estimator: Option<&'static dvl::Estimator>,
    pub observer: ObserverKind,
    pub observer_options: ObserverOptions,
    /// With `[dvl]`: the DVL drops out on the seed's schedule.
    pub dropouts: bool,
}

/// One condition: the same for every configuration that meets it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Condition {
    pub seed: u64,
    pub current_mps: f64,
    pub current_dir_deg: f64,
}

impl Condition {
    /// `seed001/c0.25-090`.
    pub fn key(&self) -> String {
        format!("seed{:03}/c{:.2}-{:03.0}", self.seed, self.current_mps, self.current_dir_deg)
    }
}

/// One mission of the campaign.
#[derive(Debug, Clone, PartialEq)]
pub struct Job {
    /// `switching/seed001/c0.25-090`: unique in the plan, the row's key in `runs.csv`.
    pub key: String,
    /// Index into [`Expanded::configs`].
    pub config: usize,
    pub cond: Condition,
}

/// A checked plan, expanded.
#[derive(Debug, Clone)]
pub struct Expanded {
    pub plan: Plan,
    pub strategies: Vec<StrategyKind>,
    pub observer: ObserverKind,
    pub configs: Vec<Config>,
    pub conditions: Vec<Condition>,
    /// Conditions outer, configurations inner: the order of `runs.csv` and of the shards.
    pub jobs: Vec<Job>,
    pub mission_items: Vec<auv_sitl::mission::MissionItem>,
    /// SPD_NVF_HZ of every run.
    pub estimates_hz: f64,
    /// The plant's equations of every run (`plant_form`).
    pub plant_form: auv_sitl::plant::PlantForm,
    /// With `[dvl]`: each seed's dropout episodes, (start, length) [s].
    pub schedules: BTreeMap<u64, Vec<(f64, f64)>>,
}

impl Expanded {
    /// The plan has `[dvl]`: its rows carry [`dvl::DVL_METRICS`].
    pub fn has_dvl(&self) -> bool {
        self.plan.dvl.is_some()
    }
}

fn finite_in(key: &str, v: f64, lo: f64, hi: f64) -> Result<f64, PlanError> {
    if v.is_finite() && v >= lo && v <= hi { Ok(v) } else { Err(invalid(key, format!("{v} is not in [{lo}, {hi}]"))) }
}

/// Expands a speed set; a range includes both ends (to 1e-9 of a step).
pub fn expand_speeds(key: &str, s: &Speeds) -> Result<Vec<f64>, PlanError> {
    let v = match s {
        Speeds::List(v) => v.clone(),
        Speeds::Range { from, to, step } => {
            if !(from.is_finite() && to.is_finite() && step.is_finite()) {
                return Err(invalid(key, "from, to and step must be finite"));
            }
            if *step <= 0.0 {
                return Err(invalid(key, format!("step {step} must be > 0")));
            }
            if from > to {
                return Err(invalid(key, format!("from {from} > to {to}")));
            }
            let n = ((to - from) / step + 1e-9).floor() as usize + 1;
            if n > 1000 {
                return Err(invalid(key, format!("{n} values: at most 1000")));
            }
            // round to 1e-9 so 1.8 + 3 × 0.1 prints and compares as 2.1
            (0..n).map(|i| ((from + i as f64 * step) * 1e9).round() / 1e9).collect()
        }
    };
    if v.is_empty() {
        return Err(invalid(key, "empty"));
    }
    let mut seen = v.clone();
    seen.sort_by(f64::total_cmp);
    if seen.windows(2).any(|w| w[0] == w[1]) {
        return Err(invalid(key, "a value is repeated"));
    }
    Ok(v)
}

impl Plan {
    pub fn load(path: &Path) -> Result<Plan, PlanError> {
        let text = auv_mavlink::input::read_capped_string(path).map_err(|e| PlanError::Io { path: path.to_path_buf(), source: e })?;
        Plan::parse(&text).map_err(|e| match e {
            PlanError::Toml { reason, .. } => PlanError::Toml { path: path.to_path_buf(), reason },
            e => e,
        })
    }

    /// Parses (unknown keys are refused, with their name and line).
    pub fn parse(text: &str) -> Result<Plan, PlanError> {
        toml::from_str(text).map_err(|e| PlanError::Toml { path: PathBuf::from("<plan>"), reason: e.to_string() })
    }

    /// The plan as written back (what `plan.toml` in the output folder holds; a resumed or merged
    /// campaign must have the same).
    pub fn canonical(&self) -> String {
        toml::to_string(self).unwrap_or_default()
    }

    /// Checks every key and expands configurations, conditions and jobs. Reads the mission, the
    /// parameter file and the vehicle file (for the trim thrusts), but runs nothing.
    pub fn expand(&self) -> Result<Expanded, PlanError> {
        let mut strategies = Vec::new();
        if self.strategies.is_empty() {
            return Err(invalid("strategies", "empty"));
        }
        for s in &self.strategies {
            let a = StrategyKind::from_name(s)
                .ok_or_else(|| invalid("strategies", format!("`{s}`: expected {}", StrategyKind::expected_names())))?;
            if strategies.contains(&a) {
                return Err(invalid("strategies", format!("`{s}` is repeated")));
            }
            strategies.push(a);
        }
        let observer = ObserverKind::from_str(&self.observer, false)
            .map_err(|_| invalid("observer", format!("`{}`: expected ts, ts-pole-shift, luenberger or passthrough", self.observer)))?;
        self.check_size()?;
        let seeds: Vec<u64> = match &self.seeds {
            Seeds::List(v) => v.clone(),
            Seeds::Range { first, count } => (0..*count).map(|i| first.saturating_add(i)).collect(),
        };
        if seeds.is_empty() {
            return Err(invalid("seeds", "empty"));
        }
        let mut s = seeds.clone();
        s.sort_unstable();
        if s.windows(2).any(|w| w[0] == w[1]) {
            return Err(invalid("seeds", "a seed is repeated"));
        }
        if self.current.speeds_mps.is_empty() {
            return Err(invalid("current.speeds_mps", "empty"));
        }
        if self.current.directions_deg.is_empty() {
            return Err(invalid("current.directions_deg", "empty"));
        }
        for v in &self.current.speeds_mps {
            finite_in("current.speeds_mps", *v, 0.0, 3.0)?;
        }
        for v in &self.current.directions_deg {
            finite_in("current.directions_deg", *v, 0.0, 359.999)?;
        }
        expand_speeds("current.speeds_mps", &Speeds::List(self.current.speeds_mps.clone()))?;
        expand_speeds("current.directions_deg", &Speeds::List(self.current.directions_deg.clone()))?;
        if !(self.timeout_s.is_finite() && self.timeout_s > 0.0) {
            return Err(invalid("timeout_s", format!("{} must be > 0", self.timeout_s)));
        }
        if !(self.log_hz >= 1 && self.log_hz <= 50 && 100 % self.log_hz == 0) {
            return Err(invalid("log_hz", format!("{}: must divide the 100 Hz physics rate and be at most 50", self.log_hz)));
        }
        if let Some(p) = &self.perturbation
            && !(p.rel.is_finite() && p.rel > 0.0 && p.rel < 1.0)
        {
            return Err(invalid("perturbation.rel", format!("{} must be in (0, 1)", p.rel)));
        }
        let estimators = self.check_estimators()?;
        let estimates_hz = self.check_estimates_hz()?;
        let schedules = self.check_dvl(&seeds)?;
        let plant_form = match self.plant_form.as_deref() {
            None => auv_sitl::plant::PlantForm::Physics,
            Some(name) => match auv_sitl::plant::PlantForm::from_name(name) {
                Some(f @ (auv_sitl::plant::PlantForm::Physics | auv_sitl::plant::PlantForm::Published)) => f,
                _ => return Err(invalid("plant_form", format!("`{name}`: expected physics or published"))),
            },
        };

        // parameters: the file, then the plan's overrides, each checked against the table
        let mut base = crate::params::defaults();
        base.load_parm_file(&self.params).map_err(|e| invalid("params", e.to_string()))?;
        for (name, v) in &self.overrides {
            base.set(name, *v as f32).map_err(|e| invalid(&format!("overrides.{name}"), e.to_string()))?;
        }
        let sp = crate::speed::SpeedParams::from_set(&base);
        let vf = vehicle_file::VehicleFile::load(&self.vehicle).map_err(|e| invalid("vehicle", e.to_string()))?;
        let plant = auv_sitl::plant::Plant::new(&vf).map_err(|e| invalid("vehicle", e.to_string()))?;
        // read whole (bounded, auv_mavlink::input): a missing, unreadable or endless file is named
        // with the reason the system gives, here rather than in every run
        auv_mavlink::input::read_capped(&self.gains).map_err(|e| invalid("gains", format!("{}: {e}", self.gains.display())))?;
        let mission_items = auv_sitl::vehicle::wpl::load_mission(&self.mission).map_err(|e| invalid("mission", e.to_string()))?;
        let plan_overrides: Vec<(String, f64)> = self.overrides.iter().map(|(k, v)| (k.clone(), *v)).collect();
        // each configuration's parameters as its companion will check them at start (e.g. SPD_CRUISE
        // within [SPD_U_MIN, SPD_U_MAX]): a configuration it would refuse is refused here, before
        // every run of it fails
        let with = |key: &str, extra: &[(&str, f64)]| -> Result<Vec<(String, f64)>, PlanError> {
            let mut o = plan_overrides.clone();
            let mut check = base.clone();
            for (k, v) in extra {
                check.set(k, *v as f32).map_err(|e| invalid(key, format!("{k} = {v}: {e}")))?;
                o.push(((*k).to_string(), *v));
            }
            let sp = crate::speed::SpeedParams::from_set(&check);
            sp.validate().map_err(|e| {
                let set: Vec<String> = extra.iter().map(|(k, v)| format!("{k} = {v}")).collect();
                let with = if set.is_empty() { String::new() } else { format!(" with {}", set.join(", ")) };
                invalid(
                    key,
                    format!(
                        "the speed law's parameters{with} are refused: {e} (SPD_U_MIN = {}, SPD_U_MAX = {} m/s)",
                        sp.u_min_mps, sp.u_max_mps
                    ),
                )
            })?;
            Ok(o)
        };
        let mut configs = Vec::new();
        let dropouts = self.dvl.is_some();
        for &s in &strategies {
            let (thr, extra) = match s {
                StrategyKind::Thrust => {
                    let t = crate::demo::trim_thrust_n(&plant, sp.spd_cruise_mps);
                    (t, vec![("THR_CRUISE", t)])
                }
                _ => (sp.thr_cruise_n, vec![]),
            };
            let plain = Config {
                label: s.name(),
                strategy: s,
                frontier: false,
                spd_cruise_mps: sp.spd_cruise_mps,
                thr_cruise_n: thr,
                overrides: with(if extra.is_empty() { "overrides" } else { "strategies" }, &extra)?,
                estimator: None,
                observer,
                observer_options: ObserverOptions::default(),
                dropouts,
            };
            for est in &estimators {
                let mut extra = extra.clone();
                extra.push(("SPD_VEL_SRC", if est.dvl_source { 1.0 } else { 0.0 }));
                extra.extend(est.overrides.iter().copied());
                configs.push(Config {
                    label: format!("{}:{}", s.name(), est.name),
                    overrides: with("estimators", &extra)?,
                    estimator: Some(est),
                    observer: est.observer,
                    observer_options: est.options,
                    dropouts: dropouts && est.dropouts,
                    ..plain.clone()
                });
            }
            if estimators.is_empty() {
                configs.push(plain);
            }
        }
        if let Some(f) = &self.frontier {
            for u in expand_speeds("frontier.speeds_mps", &f.speeds_mps)? {
                let t = crate::demo::trim_thrust_n(&plant, u);
                configs.push(Config {
                    label: format!("const-{u:.2}"),
                    strategy: StrategyKind::Pid,
                    frontier: true,
                    spd_cruise_mps: u,
                    thr_cruise_n: t,
                    overrides: with("frontier.speeds_mps", &[("SPD_CRUISE", u), ("THR_CRUISE", t)])?,
                    estimator: None,
                    observer,
                    observer_options: ObserverOptions::default(),
                    dropouts,
                });
            }
        }
        let mut labels: Vec<&str> = configs.iter().map(|c| c.label.as_str()).collect();
        labels.sort_unstable();
        if labels.windows(2).any(|w| w[0] == w[1]) {
            return Err(invalid("frontier.speeds_mps", "two speeds round to the same label (0.01 m/s resolution)"));
        }
        let mut conditions = Vec::new();
        for &seed in &seeds {
            for &c in &self.current.speeds_mps {
                for (k, &d) in self.current.directions_deg.iter().enumerate() {
                    if c == 0.0 && k > 0 {
                        continue;
                    }
                    conditions.push(Condition { seed, current_mps: c, current_dir_deg: if c == 0.0 { 0.0 } else { d } });
                }
            }
        }
        let jobs = conditions
            .iter()
            .flat_map(|cond| {
                configs.iter().enumerate().map(move |(i, c)| Job { key: format!("{}/{}", c.label, cond.key()), config: i, cond: *cond })
            })
            .collect();
        Ok(Expanded {
            plan: self.clone(),
            strategies,
            observer,
            configs,
            conditions,
            jobs,
            mission_items,
            estimates_hz,
            plant_form,
            schedules,
        })
    }

    /// The number of runs, counted from the plan's sets before any is expanded: at most
    /// [`MAX_RUNS`] (the count of a `seeds` range is only a number; `{ first = 1, count = 1e8 }`
    /// would otherwise be expanded into jobs until out of memory).
    fn check_size(&self) -> Result<(), PlanError> {
        let seeds = match &self.seeds {
            Seeds::List(v) => v.len() as u128,
            Seeds::Range { count, .. } => u128::from(*count),
        };
        let dirs = self.current.directions_deg.len() as u128;
        let per_seed: u128 = self.current.speeds_mps.iter().map(|c| if *c == 0.0 { 1 } else { dirs }).sum();
        let frontier = match &self.frontier {
            Some(f) => expand_speeds("frontier.speeds_mps", &f.speeds_mps)?.len() as u128,
            None => 0,
        };
        let estimators = self.estimators.as_ref().map_or(1, |v| v.len().max(1)) as u128;
        let configs = self.strategies.len() as u128 * estimators + frontier;
        let runs = seeds * per_seed * configs;
        if runs > MAX_RUNS as u128 {
            return Err(invalid(
                "seeds",
                format!(
                    "{seeds} seeds × {per_seed} currents × {configs} configurations = {runs} runs: at most {MAX_RUNS} (see docs/campaign.md, \"How big a plan\"); split it into plans, or use fewer seeds"
                ),
            ));
        }
        Ok(())
    }

    /// The `estimators` axis: known names, none repeated, with `[dvl]`, without a frontier.
    fn check_estimators(&self) -> Result<Vec<&'static dvl::Estimator>, PlanError> {
        let Some(names) = &self.estimators else { return Ok(Vec::new()) };
        if names.is_empty() {
            return Err(invalid("estimators", "empty (leave the key out for the plan's `observer`)"));
        }
        let mut out: Vec<&'static dvl::Estimator> = Vec::new();
        for n in names {
            let e = dvl::estimator(n).ok_or_else(|| invalid("estimators", format!("`{n}`: expected one of {}", dvl::names())))?;
            if out.iter().any(|o| o.name == e.name) {
                return Err(invalid("estimators", format!("`{n}` is repeated")));
            }
            out.push(e);
        }
        if self.dvl.is_none() {
            return Err(invalid("estimators", "needs a [dvl] table (the DVL and its dropout schedule)"));
        }
        if self.frontier.is_some() {
            return Err(invalid(
                "estimators",
                "a plan with an estimator axis has no [frontier] (its constant-speed runs would need an estimator each); run the frontier in a plan of its own",
            ));
        }
        if self.observer != default_observer() {
            return Err(invalid(
                "observer",
                format!("`{}`: with `estimators` each estimator sets the observer; leave `observer` out", self.observer),
            ));
        }
        Ok(out)
    }

    /// `estimates_hz`: in (0, 50]; with `[dvl]` a whole number dividing `log_hz`, so that every
    /// estimate has a truth sample at its time.
    fn check_estimates_hz(&self) -> Result<f64, PlanError> {
        let Some(hz) = self.estimates_hz else { return Ok(1.0) };
        if !(hz.is_finite() && hz > 0.0 && hz <= 50.0) {
            return Err(invalid("estimates_hz", format!("{hz} must be in (0, 50]")));
        }
        if self.dvl.is_some() && !(hz.fract() == 0.0 && self.log_hz.is_multiple_of(hz as u32)) {
            return Err(invalid(
                "estimates_hz",
                format!("{hz}: with [dvl], a whole number dividing log_hz ({}), so that each estimate meets a truth sample", self.log_hz),
            ));
        }
        Ok(hz)
    }

    /// `[dvl]`: every value, and each seed's schedule drawn (so a schedule that cannot be placed
    /// is refused before anything runs).
    fn check_dvl(&self, seeds: &[u64]) -> Result<BTreeMap<u64, Vec<(f64, f64)>>, PlanError> {
        let Some(d) = &self.dvl else { return Ok(BTreeMap::new()) };
        if d.count > 100 {
            return Err(invalid("dvl.count", format!("{} dropouts per mission: at most 100", d.count)));
        }
        if !(d.length_s.is_finite() && d.length_s > 0.0) {
            return Err(invalid("dvl.length_s", format!("{} must be > 0", d.length_s)));
        }
        if !(d.from_s.is_finite() && d.from_s >= 0.0) {
            return Err(invalid("dvl.from_s", format!("{} must be >= 0", d.from_s)));
        }
        if !(d.to_s.is_finite() && d.to_s > d.from_s) {
            return Err(invalid("dvl.to_s", format!("{} must be > from_s ({})", d.to_s, d.from_s)));
        }
        if d.to_s > self.timeout_s {
            return Err(invalid("dvl.to_s", format!("{} is beyond the mission timeout, timeout_s = {}", d.to_s, self.timeout_s)));
        }
        if !(d.min_gap_s.is_finite() && d.min_gap_s >= 0.0) {
            return Err(invalid("dvl.min_gap_s", format!("{} must be >= 0", d.min_gap_s)));
        }
        let min_range = auv_sitl::sensors::dvl::DvlConfig::default().min_range_m;
        if !(d.max_range_m.is_finite() && d.max_range_m > min_range && d.max_range_m <= 655.0) {
            return Err(invalid(
                "dvl.max_range_m",
                format!("{} must exceed the DVL's minimum range ({min_range} m) and be at most 655 m", d.max_range_m),
            ));
        }
        let n = f64::from(d.count);
        let need = n * d.length_s + (n - 1.0).max(0.0) * d.min_gap_s;
        if need > d.to_s - d.from_s {
            return Err(invalid(
                "dvl.count",
                format!(
                    "{} × length_s + {} × min_gap_s = {need} s do not fit in [from_s, to_s] = [{}, {}]",
                    d.count,
                    d.count.saturating_sub(1),
                    d.from_s,
                    d.to_s
                ),
            ));
        }
        let mut out = BTreeMap::new();
        for &seed in seeds {
            let s = dvl::schedule(d, seed).ok_or_else(|| {
                invalid(
                    "dvl",
                    format!(
                        "seed {seed}: {} dropouts not placed in {} draws; widen [from_s, to_s] or shorten min_gap_s",
                        d.count,
                        dvl::MAX_DRAWS
                    ),
                )
            })?;
            out.insert(seed, s);
        }
        Ok(out)
    }
}

/// `--shard K/N`: job i belongs to shard (i mod N) + 1, so shards get the same mix of
/// configurations and conditions.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    pub k: usize,
    pub n: usize,
}

impl std::str::FromStr for Shard {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let (k, n) = s.split_once('/').ok_or_else(|| format!("`{s}`: expected K/N, e.g. 2/8"))?;
        let k: usize = k.trim().parse().map_err(|_| format!("`{s}`: K is not a number"))?;
        let n: usize = n.trim().parse().map_err(|_| format!("`{s}`: N is not a number"))?;
        if n == 0 || k == 0 || k > n {
            return Err(format!("`{s}`: need 1 <= K <= N"));
        }
        Ok(Shard { k, n })
    }
}

impl Shard {
    pub fn owns(&self, job_index: usize) -> bool {
        job_index % self.n + 1 == self.k
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const ROOT: &str = env!("CARGO_MANIFEST_DIR");

    fn plan(extra: &str) -> String {
        format!(
            "mission = \"{ROOT}/params/missions/adcp_sss.waypoints\"\nparams = \"{ROOT}/params/speed.parm\"\n\
             vehicle = \"{ROOT}/params/vehicles/nps_auv.toml\"\ngains = \"{ROOT}/params/observer_gains.toml\"\n{extra}"
        )
    }

    const GOOD: &str = "strategies = [\"pid\", \"switching\"]\nseeds = { first = 1, count = 3 }\n\
                        [current]\nspeeds_mps = [0.0, 0.25]\ndirections_deg = [0, 90]\n\
                        [frontier]\nspeeds_mps = { from = 1.8, to = 2.5, step = 0.1 }\n";

    #[test]
    fn a_plan_takes_the_qgc_plan_of_the_mission_and_names_the_item_it_refuses() {
        let wpl = Plan::parse(&plan(GOOD)).unwrap().expand().unwrap();
        let text = plan(GOOD).replace("adcp_sss.waypoints", "adcp_sss.plan");
        let qgc = Plan::parse(&text).unwrap().expand().unwrap();
        assert_eq!(qgc.mission_items, wpl.mission_items);
        let d = std::env::temp_dir().join(format!("auvspeed-plan-complex-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        let bad = d.join("survey.plan");
        let json = std::fs::read_to_string(format!("{ROOT}/params/missions/adcp_sss.plan")).unwrap();
        std::fs::write(&bad, json.replacen("\"SimpleItem\"", "\"ComplexItem\", \"complexItemType\": \"survey\"", 3)).unwrap();
        let text = plan(GOOD).replace(&format!("{ROOT}/params/missions/adcp_sss.waypoints"), &bad.display().to_string());
        let e = Plan::parse(&text).unwrap().expand().unwrap_err().to_string();
        assert!(e.contains("mission") && e.contains("survey.plan: mission.items[0]: a ComplexItem (`survey`)"), "{e}");
        std::fs::remove_dir_all(&d).ok();
    }

    #[test]
    fn a_plan_expands_to_configurations_times_conditions() {
        let e = Plan::parse(&plan(GOOD)).unwrap().expand().unwrap();
        let labels: Vec<&str> = e.configs.iter().map(|c| c.label.as_str()).collect();
        assert_eq!(labels[..3], ["pid", "switching", "const-1.80"]);
        assert_eq!(labels.last(), Some(&"const-2.50"));
        assert_eq!(e.configs.len(), 2 + 8);
        // current 0 once, 0.25 at both directions: 3 conditions per seed
        assert_eq!(e.conditions.len(), 3 * 3);
        assert_eq!(e.jobs.len(), 9 * 10);
        assert_eq!(e.jobs[1].key, "switching/seed001/c0.00-000");
        assert_eq!(e.jobs[10 + 2].key, "const-1.80/seed001/c0.25-000");
        let c = &e.configs[2 + 3];
        assert_eq!(c.spd_cruise_mps, 2.1);
        assert!(c.overrides.iter().any(|(k, v)| k == "SPD_CRUISE" && *v == 2.1));
        // the trim thrust grows with the speed
        assert!(e.configs[3].thr_cruise_n > e.configs[2].thr_cruise_n);
        let mut keys: Vec<&str> = e.jobs.iter().map(|j| j.key.as_str()).collect();
        keys.sort_unstable();
        keys.dedup();
        assert_eq!(keys.len(), e.jobs.len());
    }

    /// `plant_form`: physics by default, published on request, anything else refused by name.
    #[test]
    fn a_plan_chooses_the_plant_form() {
        assert_eq!(Plan::parse(&plan(GOOD)).unwrap().expand().unwrap().plant_form, auv_sitl::plant::PlantForm::Physics);
        let e = Plan::parse(&plan(&format!("plant_form = \"published\"\n{GOOD}"))).unwrap().expand().unwrap();
        assert_eq!(e.plant_form, auv_sitl::plant::PlantForm::Published);
        for bad in ["mss-compat", "Physics", ""] {
            let e = refused(&format!("plant_form = \"{bad}\"\n{GOOD}"));
            assert!(e.contains("plant_form") && e.contains(&format!("`{bad}`")), "{e}");
        }
    }

    fn refused(extra: &str) -> String {
        match Plan::parse(&plan(extra)).and_then(|p| p.expand()) {
            Ok(_) => panic!("accepted: {extra}"),
            Err(e) => e.to_string(),
        }
    }

    #[test]
    fn bad_plans_are_refused_with_the_key_and_the_reason() {
        let e = refused(&format!("{GOOD}colour = \"red\"\n"));
        assert!(e.contains("unknown field `colour`"), "{e}");
        let e = refused(&GOOD.replace("\"pid\", ", "\"pid\", \"fast\", "));
        assert!(e.contains("strategies") && e.contains("`fast`"), "{e}");
        let e = refused(&GOOD.replace("[\"pid\", \"switching\"]", "[]"));
        assert!(e.contains("`strategies`: empty"), "{e}");
        let e = refused(&GOOD.replace("count = 3", "count = 0"));
        assert!(e.contains("`seeds`: empty"), "{e}");
        let e = refused(&GOOD.replace("from = 1.8, to = 2.5", "from = 2.5, to = 1.8"));
        assert!(e.contains("frontier.speeds_mps") && e.contains("from 2.5 > to 1.8"), "{e}");
        let e = refused(&GOOD.replace("step = 0.1", "step = 0"));
        assert!(e.contains("step 0 must be > 0"), "{e}");
        let e = refused(&GOOD.replace("from = 1.8", "from = 0.1"));
        assert!(e.contains("SPD_CRUISE = 0.1"), "{e}");
        let e = refused(&GOOD.replace("[0.0, 0.25]", "[-1.0]"));
        assert!(e.contains("current.speeds_mps") && e.contains("-1"), "{e}");
        let e = refused(&format!("{GOOD}[perturbation]\nrel = 1.5\n"));
        assert!(e.contains("perturbation.rel"), "{e}");
        let e = refused(&format!("{GOOD}[overrides]\nSPD_NOPE = 1.0\n"));
        assert!(e.contains("overrides.SPD_NOPE"), "{e}");
        // in SPD_CRUISE's range, but outside [SPD_U_MIN, SPD_U_MAX]: every run of it would fail
        let e = refused(&GOOD.replace("to = 2.5", "to = 2.6"));
        assert!(e.contains("`frontier.speeds_mps`") && e.contains("SPD_CRUISE = 2.6") && e.contains("u_max"), "{e}");
        // past MAX_RUNS, counted before anything is expanded (1e8 seeds ran out of memory)
        let e = refused(&GOOD.replace("count = 3", "count = 100000000"));
        assert!(e.contains("`seeds`") && e.contains("3000000000 runs: at most 1000000"), "{e}");
        let e = refused(&GOOD.replace("count = 3", "count = 18446744073709551615"));
        assert!(e.contains("at most 1000000"), "{e}");
        for key in ["params", "vehicle", "gains", "mission"] {
            let text: Vec<String> = plan(GOOD)
                .lines()
                .map(|l| if l.starts_with(&format!("{key} =")) { format!("{key} = \"/dev/zero\"") } else { l.to_string() })
                .collect();
            let e = Plan::parse(&text.join("\n")).unwrap().expand().unwrap_err().to_string();
            assert!(e.contains(&format!("`{key}`")) && e.contains("/dev/zero") && e.contains("16 MiB"), "{key}: {e}");
        }
    }

    const DVL: &str = "strategies = [\"switching\"]\nestimators = [\"ts\", \"autopilot\", \"ts-locked\"]\nseeds = { first = 1, count = 2 }\n\
                       estimates_hz = 5\n[current]\nspeeds_mps = [0.0, 0.25]\ndirections_deg = [0, 90]\n\
                       [dvl]\ncount = 3\nlength_s = 60.0\nfrom_s = 300.0\nto_s = 2700.0\nmin_gap_s = 120.0\nmax_range_m = 300.0\n";

    #[test]
    fn a_dvl_plan_crosses_strategies_with_estimators_and_draws_each_seeds_dropouts() {
        let e = Plan::parse(&plan(DVL)).unwrap().expand().unwrap();
        assert!(e.has_dvl());
        let labels: Vec<&str> = e.configs.iter().map(|c| c.label.as_str()).collect();
        assert_eq!(labels, ["switching:ts", "switching:autopilot", "switching:ts-locked"]);
        assert_eq!(e.jobs.len(), 3 * 2 * 3);
        assert_eq!(e.jobs[1].key, "switching:autopilot/seed001/c0.00-000");
        let ap = &e.configs[1];
        assert_eq!(ap.observer, ObserverKind::Passthrough);
        assert!(ap.overrides.iter().any(|(k, v)| k == "SPD_VEL_SRC" && *v == 0.0));
        assert!(e.configs[0].overrides.iter().any(|(k, v)| k == "SPD_VEL_SRC" && *v == 1.0));
        assert_eq!(e.configs.iter().map(|c| c.dropouts).collect::<Vec<_>>(), [true, true, false]);
        assert_eq!(e.estimates_hz, 5.0);
        assert_eq!(e.schedules.len(), 2);
        assert_eq!(e.schedules[&1], dvl::schedule(e.plan.dvl.as_ref().unwrap(), 1).unwrap());
        assert_ne!(e.schedules[&1], e.schedules[&2]);
        // the keys of a plan without them are not written back, so its plan.toml is what it was
        let old = Plan::parse(&plan(GOOD)).unwrap();
        let c = old.canonical();
        assert!(!c.contains("estimators") && !c.contains("[dvl]") && !c.contains("estimates_hz"), "{c}");
        let e = old.expand().unwrap();
        assert!(!e.has_dvl() && e.estimates_hz == 1.0 && e.configs.iter().all(|c| c.estimator.is_none()));
        // and a DVL plan reads back as written
        let p = Plan::parse(&plan(DVL)).unwrap();
        assert_eq!(Plan::parse(&p.canonical()).unwrap(), p);
    }

    #[test]
    fn bad_dvl_plans_are_refused_with_the_key_and_the_reason() {
        let e = refused(&DVL.replace("length_s = 60.0", "length_s = -60.0"));
        assert!(e.contains("`dvl.length_s`") && e.contains("-60 must be > 0"), "{e}");
        let e = refused(&DVL.replace("\"autopilot\"", "\"kalman\""));
        assert!(e.contains("`estimators`") && e.contains("`kalman`") && e.contains("ts-locked"), "{e}");
        let e = refused(&format!("timeout_s = 2000\n{DVL}"));
        assert!(e.contains("`dvl.to_s`") && e.contains("timeout_s = 2000"), "{e}");
        let e = refused(&DVL.replace("from_s = 300.0", "from_s = 2800.0"));
        assert!(e.contains("`dvl.to_s`") && e.contains("must be > from_s"), "{e}");
        let e = refused(&DVL.replace("count = 3", "count = 20"));
        assert!(e.contains("`dvl.count`") && e.contains("do not fit"), "{e}");
        let e = refused(&DVL.replace("max_range_m = 300.0", "max_range_m = 1000.0"));
        assert!(e.contains("`dvl.max_range_m`"), "{e}");
        let e = refused(&DVL.replace("min_gap_s = 120.0", "min_gap_s = 120.0\nrate_hz = 5"));
        assert!(e.contains("unknown field `rate_hz`"), "{e}");
        let e = refused(&DVL.replace("min_gap_s = 120.0\n", ""));
        assert!(e.contains("missing field `min_gap_s`"), "{e}");
        let e = refused(&DVL.replace("estimates_hz = 5", "estimates_hz = 3"));
        assert!(e.contains("`estimates_hz`") && e.contains("dividing log_hz"), "{e}");
        let e = refused(&DVL.replace("\"ts-locked\"]", "\"ts\"]"));
        assert!(e.contains("`estimators`") && e.contains("`ts` is repeated"), "{e}");
        let e = refused(&format!("{DVL}[frontier]\nspeeds_mps = [2.0]\n"));
        assert!(e.contains("`estimators`") && e.contains("[frontier]"), "{e}");
        let e = refused(DVL.split("[dvl]").next().unwrap());
        assert!(e.contains("`estimators`") && e.contains("needs a [dvl] table"), "{e}");
        let e = refused(&format!("observer = \"luenberger\"\n{DVL}"));
        assert!(e.contains("`observer`"), "{e}");
    }

    #[test]
    fn shards_partition_the_jobs() {
        let s: Shard = "2/3".parse().unwrap();
        let owned: Vec<usize> = (0..9).filter(|i| s.owns(*i)).collect();
        assert_eq!(owned, [1, 4, 7]);
        assert!("0/3".parse::<Shard>().is_err());
        assert!("4/3".parse::<Shard>().is_err());
        assert!("x".parse::<Shard>().is_err());
    }
}
