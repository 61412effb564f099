//! `auvspeed report DIR`: Table 2 of the paper (its overlength rows read as overshoots, defined in
//! `docs/metrics.md`, see [`metrics`]) and the extra figures (mission time, mean surge speed,
//! propulsive energy ∫X_prop·u dt, RMS cross-track error, observer RMS error, strategy switches) for
//! the three strategies of a `auvspeed demo` run folder, printed beside the paper's values, and the
//! figures like the paper's Figures 3–10 plus σ(t) and u_com(t) ([`figures`]). Recomputed from the
//! files alone (truth log, estimates, manifests), without re-running anything.
//!
//! | file | what |
//! |---|---|
//! | [`metrics`] | `docs/metrics.md` on sampled trajectories (unit-tested by construction) |
//! | [`data`] | run folder layout, CSV readers/writers, `run.toml` manifest |
//! | [`table`] | the Markdown table with the paper's Table 2 beside ours; `report.md` |
//! | [`figures`] | PNG + SVG figures with plotters (text from the committed DejaVu Sans) |

pub mod data;
pub mod figures;
pub mod metrics;
pub mod table;

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::speed::StrategyKind;
use data::{RunManifest, RunPaths};
use metrics::{EstimateSample, RunMetrics, TruthSample};

/// Errors of the report (and of the demo's file handling).
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{path}:{line}: {reason}")]
    Parse { path: PathBuf, line: usize, reason: String },
    #[error("vehicle file {path}: {reason}")]
    Vehicle { path: PathBuf, reason: String },
    #[error("figure {path}: {reason}")]
    Figure { path: PathBuf, reason: String },
    #[error("{0}: no run of any strategy (expected pid/, thrust/ or switching/ with run.toml)")]
    NoRuns(PathBuf),
}

impl ReportError {
    pub fn io(path: &Path, source: std::io::Error) -> Self {
        ReportError::Io { path: path.to_path_buf(), source }
    }
}

/// `auvspeed report` options.
#[derive(Debug, Clone, clap::Args)]
pub struct ReportArgs {
    /// A run folder written by `auvspeed demo` (default `out/`).
    #[arg(default_value = "out")]
    pub dir: PathBuf,
    /// Skip the figures (table only).
    #[arg(long)]
    pub no_figures: bool,
}

/// What the demo records about the whole invocation (`demo.toml`), for the report's header.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct DemoManifest {
    /// The exact command line.
    pub command: String,
    /// `git describe --always --dirty`, else the crate version.
    pub version: String,
    pub seed: u64,
    pub truth_sensors: bool,
    pub current_mps: f64,
    pub mission_file: String,
    /// Wall time of the three runs [s].
    pub wall_s: f64,
    /// Simulated time of the three runs [s].
    pub sim_s: f64,
    /// Why THR_CRUISE has the value it has.
    pub thrust_baseline: String,
    /// How vehicle, companion and ground station were joined (`memory` or `udp`).
    #[serde(default)]
    pub link: String,
}

impl DemoManifest {
    pub fn load(path: &Path) -> Result<Self, ReportError> {
        let text = std::fs::read_to_string(path).map_err(|e| ReportError::io(path, e))?;
        toml::from_str(&text).map_err(|e| ReportError::Parse { path: path.to_path_buf(), line: 0, reason: e.to_string() })
    }
    pub fn save(&self, path: &Path) -> Result<(), ReportError> {
        let text =
            toml::to_string_pretty(self).map_err(|e| ReportError::Parse { path: path.to_path_buf(), line: 0, reason: e.to_string() })?;
        std::fs::write(path, text).map_err(|e| ReportError::io(path, e))
    }
}

/// One run read back from disk.
#[derive(Debug, Clone)]
pub struct LoadedRun {
    pub manifest: RunManifest,
    pub truth: Vec<TruthSample>,
    pub estimates: Vec<EstimateSample>,
    pub metrics: RunMetrics,
}

/// Reads one run folder and computes its metrics. X_prop comes from the plant built from the
/// manifest's vehicle file (relative paths are tried as given, then from the crate root), evaluating
/// the manifest's plant form.
pub fn load_run(paths: &RunPaths) -> Result<LoadedRun, ReportError> {
    let manifest = RunManifest::load(&paths.manifest())?;
    let vf_path = resolve(&manifest.vehicle_file);
    let vehicle =
        vehicle_file::VehicleFile::load(&vf_path).map_err(|e| ReportError::Vehicle { path: vf_path.clone(), reason: e.to_string() })?;
    let form = auv_sitl::plant::PlantForm::from_name(&manifest.plant_form).ok_or_else(|| ReportError::Parse {
        path: paths.manifest(),
        line: 0,
        reason: format!("plant_form {:?}: expected physics or published", manifest.plant_form),
    })?;
    let plant = auv_sitl::plant::Plant::new(&vehicle)
        .map_err(|e| ReportError::Vehicle { path: vf_path.clone(), reason: e.to_string() })?
        .with_form(form);
    let current = auv_sitl::plant::Current {
        speed_mps: manifest.current_mps,
        direction_rad: manifest.current_dir_deg.to_radians(),
        vertical_mps: 0.0,
    };
    let truth = data::read_truth(&paths.truth(), &plant, &current)?;
    let estimates = data::read_estimates(&paths.estimates())?;
    let metrics = metrics::compute(&truth, &estimates, &manifest.geometry, manifest.strategy_switches);
    Ok(LoadedRun { manifest, truth, estimates, metrics })
}

/// A path as given if it exists, else relative to the crate root (so `report` works from anywhere
/// in a checkout).
pub fn resolve(p: &str) -> PathBuf {
    let path = PathBuf::from(p);
    if path.exists() || path.is_absolute() {
        return path;
    }
    let alt = Path::new(env!("CARGO_MANIFEST_DIR")).join(p);
    if alt.exists() { alt } else { path }
}

/// Loads every strategy present in `dir` (in [`StrategyKind::TABLE_ORDER`], the order of the
/// paper's Table 2).
pub fn load_runs(dir: &Path) -> Result<Vec<LoadedRun>, ReportError> {
    let mut runs = Vec::new();
    for s in StrategyKind::TABLE_ORDER {
        let p = RunPaths::new(dir, &s.name());
        if p.manifest().exists() {
            runs.push(load_run(&p)?);
        }
    }
    if runs.is_empty() {
        return Err(ReportError::NoRuns(dir.to_path_buf()));
    }
    Ok(runs)
}

/// The report of a run folder: the table (returned, and written to `DIR/report.md`) and, unless
/// `no_figures`, the figures in `DIR/figures/`.
pub fn report(dir: &Path, no_figures: bool) -> Result<String, ReportError> {
    let runs = load_runs(dir)?;
    let demo = DemoManifest::load(&dir.join("demo.toml")).ok();
    let figs = if no_figures {
        Vec::new()
    } else {
        let fdir = dir.join("figures");
        std::fs::create_dir_all(&fdir).map_err(|e| ReportError::io(&fdir, e))?;
        figures::all(&runs, &fdir)?
    };
    let md = table::report_markdown(&runs, demo.as_ref(), &figs, dir);
    let path = dir.join("report.md");
    std::fs::write(&path, &md).map_err(|e| ReportError::io(&path, e))?;
    Ok(md)
}

/// `auvspeed report DIR`.
pub fn run_report(args: &ReportArgs) -> Result<String, ReportError> {
    report(&args.dir, args.no_figures)
}
