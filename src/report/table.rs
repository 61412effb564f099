//! Table 2 (definitions in `docs/metrics.md`) for our three runs beside the paper's values, and `report.md`.
//! The paper's rows (diving, surfacing, along x, along y) read our overshoot metrics: the paper does
//! not define its "overlength", and our readings of it are in [`super::metrics`].

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use super::metrics::{RunMetrics, WindowClose};
use super::{DemoManifest, LoadedRun};
use crate::speed::StrategyKind;

/// The paper's Table 2 [m], per strategy in [`StrategyKind::TABLE_ORDER`] order: diving, surfacing
/// ("surging"), max along x, max along y (its "overlength" rows, beside our overshoots).
pub const PAPER_TABLE2_M: [[f64; 4]; 3] = [[12.33, 1.50, 34.96, 20.02], [10.73, 1.50, 20.31, 12.86], [0.0, 0.72, 10.28, 7.71]];

/// Column titles of the strategies.
pub fn title(strategy: &str) -> &'static str {
    match StrategyKind::from_name(strategy) {
        Some(StrategyKind::Pid) => "speed kept by PID",
        Some(StrategyKind::Thrust) => "thrust kept",
        Some(StrategyKind::Switching) => "switching (paper's method)",
        Some(StrategyKind::SwitchingPreview) => "switching fed the mission ahead",
        None => "?",
    }
}

fn paper_index(strategy: &str) -> Option<usize> {
    // the paper has no preview column
    let kind = StrategyKind::from_name(strategy)?;
    StrategyKind::TABLE_ORDER.iter().position(|s| *s == kind).filter(|&i| i < PAPER_TABLE2_M.len())
}

fn opt(v: Option<f64>, digits: usize) -> String {
    match v {
        Some(x) if x.is_finite() => format!("{x:.digits$}"),
        Some(_) => "non-finite".into(),
        None => "n/a".into(),
    }
}

/// One table row: name and the cell of each run (ours) with the paper's value beside it when it has
/// one.
type Row = (&'static str, fn(&RunMetrics) -> String, Option<usize>);

fn rows() -> Vec<Row> {
    vec![
        ("Dive overshoot [m]", |m| opt(m.dive_overshoot_m, 2), Some(0)),
        ("Surfacing overshoot [m]", |m| opt(m.surfacing_overshoot_m, 2), Some(1)),
        ("Max turn overshoot along x [m]", |m| opt(m.turn_overshoot_x_m, 2), Some(2)),
        ("Max turn overshoot along y [m]", |m| opt(m.turn_overshoot_y_m, 2), Some(3)),
        ("Surfacing window closed by", |m| closed_by(m.surfacing_closed_by), None),
        ("Max heel on survey legs [deg]", |m| opt(m.max_heel_rad.map(f64::to_degrees), 2), None),
        ("RMS heel on survey legs [deg]", |m| opt(m.rms_heel_rad.map(f64::to_degrees), 2), None),
        ("Max sway speed [m/s]", |m| opt(m.max_sway_mps, 3), None),
        ("Mission time [s]", |m| format!("{:.1}", m.mission_time_s), None),
        ("Mean surge speed [m/s]", |m| format!("{:.3}", m.mean_surge_mps), None),
        ("Propulsive energy ∫X_prop·u dt [kJ]", |m| format!("{:.1}", m.propulsive_energy_j * 1e-3), None),
        ("RMS cross-track error [m]", |m| format!("{:.2}", m.rms_cross_track_m), None),
        ("Max cross-track error [m]", |m| format!("{:.2}", m.max_cross_track_m), None),
        (
            "Observer RMS error û, v̂, ŵ [m/s]",
            |m| m.observer_rms.map_or("n/a".into(), |r| format!("{:.3}, {:.3}, {:.3}", r[0], r[1], r[2])),
            None,
        ),
        (
            "Observer RMS error q̂, r̂ [deg/s]",
            |m| m.observer_rms.map_or("n/a".into(), |r| format!("{:.3}, {:.3}", r[3].to_degrees(), r[4].to_degrees())),
            None,
        ),
        ("Strategy switches", |m| m.strategy_switches.to_string(), None),
    ]
}

fn closed_by(c: Option<WindowClose>) -> String {
    match c {
        Some(WindowClose::Settled) => "settled".into(),
        Some(WindowClose::Cap) => "cap".into(),
        Some(WindowClose::EndOfLog) => "end of log".into(),
        None => "n/a".into(),
    }
}

/// The names of the table's rows (for tests).
pub fn row_names() -> Vec<&'static str> {
    rows().into_iter().map(|r| r.0).collect()
}

/// The Markdown table: one column per run ("ours"), each followed by the paper's value for the
/// Table 2 rows.
pub fn markdown_table(runs: &[LoadedRun]) -> String {
    let mut s = String::from("| figure |");
    for r in runs {
        let _ = write!(s, " {} — ours | paper |", title(&r.manifest.strategy));
    }
    s.push_str("\n|---|");
    for _ in runs {
        s.push_str("---:|---:|");
    }
    s.push('\n');
    for (name, cell, paper) in rows() {
        let _ = write!(s, "| {name} |");
        for r in runs {
            let p = match (paper, paper_index(&r.manifest.strategy)) {
                (Some(k), Some(i)) => format!("{:.2}", PAPER_TABLE2_M[i][k]),
                _ => "—".into(),
            };
            let _ = write!(s, " {} | {p} |", cell(&r.metrics));
        }
        s.push('\n');
    }
    s
}

/// The whole `report.md`.
pub fn report_markdown(runs: &[LoadedRun], demo: Option<&DemoManifest>, figures: &[PathBuf], dir: &Path) -> String {
    let mut s = String::from("# auvspeed demo: the paper's §5 ADCP/SSS mission\n\n");
    match demo {
        Some(d) => {
            let _ = writeln!(s, "- command: `{}`", d.command);
            let _ = writeln!(s, "- version: `{}`", d.version);
            let _ = writeln!(
                s,
                "- seed {}, sensors {}, current {:.2} m/s towards +x, mission `{}`",
                d.seed,
                if d.truth_sensors { "noise-free (--truth)" } else { "noisy" },
                d.current_mps,
                d.mission_file
            );
            let rt = if d.wall_s > 0.0 { d.sim_s / d.wall_s } else { 0.0 };
            let _ = writeln!(
                s,
                "- wall time of the runs {:.1} s for {:.0} s simulated ({rt:.0}× real time), lockstep, {}",
                d.wall_s,
                d.sim_s,
                match d.link.as_str() {
                    "memory" => "MAVLink 2 bytes over the in-memory link (one thread per run)",
                    "udp" => "MAVLink 2 over UDP on loopback",
                    _ => "link not recorded",
                }
            );
            let _ = writeln!(s, "- thrust baseline: {}", d.thrust_baseline);
        }
        None => {
            let _ = writeln!(s, "- (no demo.toml: command and version unknown)");
        }
    }
    for r in runs {
        let m = &r.manifest;
        let _ = writeln!(
            s,
            "- `{}`: {} items reached (truth log; {} MISSION_ITEM_REACHED received by the ground station), mission {}, {:.0} s simulated in {:.1} s wall, SPD_CRUISE {:.2} m/s, THR_CRUISE {:.1} N, observer `{}`, {} lockstep timeouts, {} estimate ticks logged",
            m.strategy,
            super::metrics::items_reached(&r.truth, m.geometry.first_seq).len(),
            m.items_reached.len(),
            if m.mission_complete { "complete" } else { "NOT complete" },
            m.sim_time_s,
            m.wall_s,
            m.spd_cruise_mps,
            m.thr_cruise_n,
            m.observer,
            m.lockstep_timeouts,
            m.estimate_ticks
        );
    }
    s.push_str("\n## Table 2 (definitions: docs/metrics.md) and beyond\n\n");
    s.push_str(&markdown_table(runs));
    s.push_str(
        "\nPaper: MATLAB, its own nonlinear model and autopilot. Ours: the NPS AUV plant and autopilot of \
         `auv-sitl`, the companion over MAVLink; same mission (Table 1), current and definitions.\n",
    );
    if !figures.is_empty() {
        s.push_str("\n## Figures\n\n");
        for f in figures.iter().filter(|f| f.extension().is_some_and(|e| e == "png")) {
            let rel = f.strip_prefix(dir).unwrap_or(f);
            let _ = writeln!(s, "![{}]({})", rel.display(), rel.display());
        }
    }
    s
}
