#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test
//! `auvspeed demo` end to end on a shortened mission, fast enough for CI: the in-process SITL in
//! lockstep on loopback UDP, the ground-station upload of a WPL file (home, a surface leg, a 20 m
//! dive, two legs at depth with a 90° corner, the ascent), the companion per strategy, the run
//! folder, and `auvspeed report DIR` recomputing the same table from the files alone.
//!
//! Asserts behaviour, not timings: every item reached in order, the mission complete, the report's
//! rows present with finite values, estimates logged, the .tlog written.

mod common;

use std::path::{Path, PathBuf};

use auvspeed::demo::DemoArgs;
use auvspeed::report;
use clap::Parser;

#[derive(Debug, Parser)]
struct Cli {
    #[command(flatten)]
    demo: DemoArgs,
}

/// (north, east, depth) of the short mission after the home item.
fn out_dir(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("out dir");
    d
}

fn args(out: &Path, mission: &Path, strategies: &str, timeout_s: &str, extra: &[&str]) -> DemoArgs {
    let mut v = vec![
        "demo".to_string(),
        "--quiet".into(),
        "--out".into(),
        out.display().to_string(),
        "--mission".into(),
        mission.display().to_string(),
        "--strategies".into(),
        strategies.into(),
        "--timeout-s".into(),
        timeout_s.into(),
        "--tail-s".into(),
        "10".into(),
    ];
    v.extend(extra.iter().map(|s| s.to_string()));
    Cli::try_parse_from(v).expect("demo arguments").demo
}

fn rt() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().expect("runtime")
}

#[test]
fn short_mission_switching_and_thrust_over_mavlink_then_report_recomputes_the_same_table() {
    let out = out_dir("demo_short");
    let mission = out.join("short.waypoints");
    common::write_mission(&mission);
    let a = args(&out, &mission, "switching,thrust", "900", &["--truth"]);
    let md = rt().block_on(auvspeed::demo::run_demo(&a)).expect("demo run");
    println!("{md}");

    let runs = report::load_runs(&out).expect("runs on disk");
    assert_eq!(runs.iter().map(|r| r.manifest.strategy.as_str()).collect::<Vec<_>>(), ["thrust", "switching"]);
    for r in &runs {
        let m = &r.manifest;
        assert!(m.mission_complete, "{}: mission not complete: {m:?}", m.strategy);
        // every item reached, in order (from the truth log: exact), and what the ground station
        // heard (MISSION_ITEM_REACHED) is all of it: one-shot messages are never rate-capped
        let truth_items = report::metrics::items_reached(&r.truth, m.geometry.first_seq);
        let seqs: Vec<u16> = truth_items.iter().map(|(s, _)| *s).collect();
        assert_eq!(seqs, (1..=common::POINTS.len() as u16).collect::<Vec<_>>(), "{}: items reached in order", m.strategy);
        let wire: Vec<u16> = m.items_reached.iter().map(|(s, _)| *s).collect();
        assert_eq!(wire, seqs, "{}: every MISSION_ITEM_REACHED reaches the ground station", m.strategy);
        assert!(!wire.is_empty(), "{}: no MISSION_ITEM_REACHED heard", m.strategy);
        assert!(m.estimate_ticks > 100, "{}: only {} estimate ticks", m.strategy, m.estimate_ticks);
        assert!(m.lockstep_timeouts < 20, "{}: {} lockstep timeouts", m.strategy, m.lockstep_timeouts);
        let x = &r.metrics;
        for (name, v) in [
            ("dive", x.dive_overshoot_m),
            ("surfacing", x.surfacing_overshoot_m),
            ("turn along x", x.turn_overshoot_x_m),
            ("turn along y", x.turn_overshoot_y_m),
        ] {
            let v = v.unwrap_or_else(|| panic!("{}: {name} overshoot undefined", m.strategy));
            assert!(v.is_finite() && (0.0..100.0).contains(&v), "{}: {name} = {v}", m.strategy);
        }
        assert!(x.mission_time_s > 100.0 && x.mission_time_s < 900.0, "{x:?}");
        assert!(x.mean_surge_mps > 1.0 && x.mean_surge_mps < 3.0, "{x:?}");
        assert!(x.propulsive_energy_j.is_finite() && x.propulsive_energy_j > 0.0, "{x:?}");
        assert!(x.rms_cross_track_m.is_finite(), "{x:?}");
        let rms = x.observer_rms.expect("observer RMS");
        assert!(rms.iter().all(|v| v.is_finite()), "{rms:?}");
        assert!(m.dir_files_ok(&out), "{}: run files", m.strategy);
    }
    assert!(runs[0].manifest.thr_cruise_n > 0.0, "thrust baseline THR_CRUISE");
    // the table: every row present, and a value per run
    for name in report::table::row_names() {
        let line = md.lines().find(|l| l.starts_with(&format!("| {name} |"))).unwrap_or_else(|| panic!("row {name} missing:\n{md}"));
        assert_eq!(line.matches('|').count(), 2 + 2 * runs.len(), "{line}");
        assert!(!line.contains("NaN") && !line.contains("non-finite"), "{line}");
    }
    assert!(
        out.join("report.md").exists() && out.join("figures/fig03_trajectory.png").exists() && out.join("figures/fig12_ucom.svg").exists()
    );
    // `auvspeed report DIR` recomputes the same table from the files alone
    let again = report::report(&out, true).expect("report");
    let table = |s: &str| s.lines().filter(|l| l.starts_with("| ")).map(str::to_string).collect::<Vec<_>>();
    assert_eq!(table(&again), table(&md));
}

trait FilesOk {
    fn dir_files_ok(&self, out: &Path) -> bool;
}

impl FilesOk for auvspeed::report::data::RunManifest {
    fn dir_files_ok(&self, out: &Path) -> bool {
        let p = auvspeed::report::data::RunPaths::new(out, &self.strategy);
        [p.truth(), p.estimates(), p.tlog(), p.params(), p.manifest(), p.corners()].iter().all(|f| f.metadata().is_ok_and(|m| m.len() > 0))
    }
}

#[test]
fn a_mission_that_cannot_finish_in_time_fails_loudly() {
    let out = out_dir("demo_timeout");
    let mission = out.join("short.waypoints");
    common::write_mission(&mission);
    let a = args(&out, &mission, "pid", "60", &["--no-tlog", "--no-figures"]);
    let e = rt().block_on(auvspeed::demo::run_demo(&a)).expect_err("must time out");
    let msg = e.to_string();
    assert!(msg.contains("not complete after") && msg.contains("simulated"), "{msg}");
}
