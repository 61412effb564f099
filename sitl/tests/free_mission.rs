#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test
//! In-process, free-running runs of the whole vehicle (plant + sensors + autopilot, no MAVLink):
//! the Table 1 mission under the autopilot's own speed control, the stale-setpoint fallback on
//! simulated time, determinism of the state hash, and the truth log.
//!
//! Run with `cargo test -p auv-sitl --test free_mission -- --nocapture` to see the mission figures
//! (computed inline from the plant's true trajectory, close to but not the same code as the
//! definitions of docs/metrics.md).

mod common;

use auv_sitl::autopilot::{Event, MissionState, Mode, SpeedSetpoint, SpeedSource};
use auv_sitl::sim::{LOG_HEADER, Sim, SimConfig, TABLE1_NED_M};

/// Simulated-time bound for Table 1 at ~2 m/s: ≈ 7.5 km of path is ≈ 3 750 s; 20 % margin for the
/// turns, the dive and the current.
const TABLE1_BOUND_S: f64 = 4500.0;

#[derive(Debug, Default)]
struct Report {
    complete_s: Option<f64>,
    items_reached: Vec<u16>,
    diving_overlength_m: f64,
    surfacing_overlength_m: f64,
    max_over_x_m: f64,
    max_over_y_m: f64,
    max_abs_roll_deg: f64,
    max_abs_pitch_deg: f64,
    mean_speed_mps: f64,
    energy_kj: f64,
    rms_cross_track_m: f64,
}

fn start(cfg: SimConfig) -> Sim {
    common::start_table1_sim(cfg)
}

/// Flies Table 1 to completion (or `bound_s`), then `after_s` more (the surfacing overshoot
/// happens in HOLD after the last item).
fn fly_table1(sim: &mut Sim, bound_s: f64, after_s: f64) -> Report {
    let mut r = Report::default();
    let mut events = Vec::new();
    let mut dist_m = 0.0;
    let (mut xt2, mut xt_n) = (0.0, 0u64);
    let dt = sim.dt_s();
    loop {
        let t = sim.time_us() as f64 * 1e-6;
        if r.complete_s.is_some_and(|c| t > c + after_s) || t > bound_s + after_s {
            break;
        }
        let s = *sim.truth();
        let seq = usize::from(sim.autopilot().current_seq());
        let final_leg = seq == TABLE1_NED_M.len() - 1 || r.complete_s.is_some();
        if seq >= 2 && !final_leg {
            r.diving_overlength_m = r.diving_overlength_m.max(s.z - 170.0);
        }
        if final_leg {
            r.surfacing_overlength_m = r.surfacing_overlength_m.max(-s.z);
        }
        if r.complete_s.is_none() && seq >= 1 {
            let (a, b) = (TABLE1_NED_M[seq - 1], TABLE1_NED_M[seq]);
            if a[0] == b[0] {
                r.max_over_x_m = r.max_over_x_m.max((s.x - b[0]).abs());
            } else if a[1] == b[1] {
                r.max_over_y_m = r.max_over_y_m.max((s.y - b[1]).abs());
            }
            let g = sim.autopilot().guidance();
            if g.cross_track_m.is_finite() {
                xt2 += g.cross_track_m * g.cross_track_m;
                xt_n += 1;
            }
            dist_m += s.u.abs() * dt;
            r.energy_kj += sim.plant().propeller_force_n(&s, sim.current()) * s.u * dt * 1e-3;
            r.max_abs_roll_deg = r.max_abs_roll_deg.max(s.phi.to_degrees().abs());
            r.max_abs_pitch_deg = r.max_abs_pitch_deg.max(s.theta.to_degrees().abs());
        }
        sim.step(&mut events);
        for e in events.drain(..) {
            match e {
                Event::ItemReached(k) => r.items_reached.push(k),
                Event::MissionComplete => {
                    let t = sim.time_us() as f64 * 1e-6;
                    r.complete_s = Some(t);
                    r.mean_speed_mps = dist_m / t;
                }
                _ => {}
            }
        }
    }
    r.rms_cross_track_m = if xt_n > 0 { (xt2 / xt_n as f64).sqrt() } else { f64::NAN };
    r.diving_overlength_m = r.diving_overlength_m.max(0.0);
    r
}

#[test]
fn table1_completes_under_own_speed_control() {
    let mut cfg = SimConfig::default_nps_auv();
    // AUV_TRUTH_LOG=path writes the run's truth log (for plots and tuning)
    cfg.truth_log = std::env::var_os("AUV_TRUTH_LOG").map(Into::into);
    let mut sim = start(cfg);
    let r = fly_table1(&mut sim, TABLE1_BOUND_S, 120.0);
    sim.finish().expect("truth log");
    println!("Table 1, own speed control, noisy sensors, seed 1, current 0.25 m/s along +x:");
    println!("  mission time:           {:.1} s (bound {TABLE1_BOUND_S} s)", r.complete_s.unwrap_or(f64::NAN));
    println!("  items reached:          {:?}", r.items_reached);
    println!("  diving overlength:      {:.2} m", r.diving_overlength_m);
    println!("  surfacing overlength:   {:.2} m", r.surfacing_overlength_m);
    println!("  max overlength along x: {:.2} m", r.max_over_x_m);
    println!("  max overlength along y: {:.2} m", r.max_over_y_m);
    println!("  RMS cross-track:        {:.2} m", r.rms_cross_track_m);
    println!("  mean speed:             {:.3} m/s", r.mean_speed_mps);
    println!("  propulsive energy:      {:.0} kJ", r.energy_kj);
    println!("  max |roll|, |pitch|:    {:.1}°, {:.1}°", r.max_abs_roll_deg, r.max_abs_pitch_deg);
    let t = r.complete_s.expect("Table 1 mission did not complete within the bound");
    assert!(t < TABLE1_BOUND_S, "mission took {t} s");
    assert_eq!(r.items_reached, (1..=15).collect::<Vec<u16>>(), "every item reached once, in order (no circling)");
    assert_eq!(sim.autopilot().mission_state(), MissionState::Complete);
    assert_eq!(sim.autopilot().mode(), Mode::Hold);
    assert!(r.max_abs_pitch_deg < 35.0, "pitch {}", r.max_abs_pitch_deg);
    assert!(sim.truth().z.abs() < 5.0, "holding at the surface after the mission, z = {}", sim.truth().z);
}

#[test]
fn stale_companion_stream_falls_back_and_resumes_on_simulated_time() {
    let mut sim = start(SimConfig::default_nps_auv());
    let mut events = Vec::new();
    let mut status = Vec::new();
    let spc = u64::from(sim.steps_per_control());
    let control_us = 1_000_000 / 50;
    // 20 s with companion thrust setpoints every control period
    while sim.time_us() < 20_000_000 {
        if sim.steps().is_multiple_of(spc) {
            let t = sim.time_us();
            sim.autopilot_mut().companion_setpoint(SpeedSetpoint::ThrustN(250.0), t);
        }
        sim.step(&mut events);
        status.extend(events.drain(..).filter_map(|e| if let Event::Status { text, .. } = e { Some(text) } else { None }));
    }
    assert_eq!(sim.autopilot().speed_source(), SpeedSource::Companion);
    assert_eq!(status.len(), 1, "{status:?}");
    assert!(status[0].contains("live"));
    let last_sp_us = sim.autopilot().last_companion_setpoint().expect("setpoint").1;
    // silence: fallback after SP_TIMEOUT_S = 1 s of simulated time, within one control period
    status.clear();
    let mut fallback_us = None;
    while sim.time_us() < 25_000_000 {
        sim.step(&mut events);
        for e in events.drain(..) {
            if let Event::Status { text, .. } = e {
                status.push(text);
                fallback_us.get_or_insert(sim.time_us());
            }
        }
    }
    assert_eq!(status.len(), 1, "{status:?}");
    assert!(status[0].contains("stale"), "{status:?}");
    let dt = fallback_us.expect("fallback") - last_sp_us;
    assert!((1_000_000..=1_000_000 + 2 * control_us).contains(&dt), "fell back after {dt} µs");
    assert_eq!(sim.autopilot().speed_source(), SpeedSource::Cruise);
    // resume: the authority is back at the first setpoint; "live" is told once the stream held 2 s
    status.clear();
    let resumed_us = sim.time_us();
    let mut told_us = None;
    while sim.time_us() < resumed_us + 3_000_000 {
        if sim.steps().is_multiple_of(spc) {
            let t = sim.time_us();
            sim.autopilot_mut().companion_setpoint(SpeedSetpoint::SpeedMps(1.9), t);
        }
        sim.step(&mut events);
        assert_eq!(sim.autopilot().speed_source(), SpeedSource::Companion);
        for e in events.drain(..) {
            if let Event::Status { text, .. } = e {
                status.push(text);
                told_us.get_or_insert(sim.time_us());
            }
        }
    }
    assert!(status.len() == 1 && status[0].contains("live"), "{status:?}");
    let dt = told_us.expect("told") - resumed_us;
    assert!((2_000_000..=2_000_000 + 2 * control_us).contains(&dt), "told live after {dt} µs");
}

#[test]
fn same_seed_same_hash_different_seed_differs() {
    let run = |seed: u64, truth: bool| {
        let mut cfg = SimConfig::default_nps_auv();
        cfg.seed = seed;
        cfg.truth_sensors = truth;
        let mut sim = start(cfg);
        let mut events = Vec::new();
        let mut hashes = Vec::new();
        for k in 0..30_000 {
            sim.step(&mut events);
            if k % 10_000 == 0 {
                hashes.push(sim.state_hash());
            }
        }
        hashes.push(sim.state_hash());
        (hashes, *sim.truth())
    };
    let (a, sa) = run(7, false);
    let (b, sb) = run(7, false);
    assert_eq!(a, b);
    assert_eq!(format!("{sa:?}"), format!("{sb:?}"));
    let (c, _) = run(8, false);
    assert_ne!(a.last(), c.last(), "different seeds, different noise, different trajectory");
    // truth sensors: no randomness at all, the seed does not matter
    assert_eq!(run(1, true).0, run(2, true).0);
}

#[test]
fn truth_log_has_the_documented_columns() {
    let path = std::env::temp_dir().join(format!("auv-sitl-truth-{}.csv", std::process::id()));
    let mut cfg = SimConfig::default_nps_auv();
    cfg.truth_log = Some(path.clone());
    let mut sim = start(cfg);
    let mut events = Vec::new();
    for _ in 0..500 {
        sim.step(&mut events);
    }
    sim.finish().expect("flush");
    drop(sim);
    let text = std::fs::read_to_string(&path).expect("read log");
    let _ = std::fs::remove_file(&path);
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some(LOG_HEADER));
    let ncol = LOG_HEADER.split(',').count();
    let rows: Vec<&str> = lines.collect();
    assert_eq!(rows.len(), 500);
    for row in &rows {
        assert_eq!(row.split(',').count(), ncol, "{row}");
    }
    let last: Vec<&str> = rows[499].split(',').collect();
    assert_eq!(last[0], "4.99");
    assert_eq!(last[18], "1", "mission seq");
    assert_eq!(last[21], "1", "armed");
}
