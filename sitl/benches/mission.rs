#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test
//! Bench: the whole Table 1 mission free-running in-process (plant + sensors + autopilot, noisy
//! sensors, seed 1, no truth log), reported as a real-time factor, against a baseline measured in the
//! same run: the bare plant stepped the same number of times with a constant actuator demand (so the
//! ratio is the cost of sensors, autopilot and the sim loop on top of the RK4 physics).
//!
//! `cargo bench -p auv-sitl --bench mission` (goal: ≥ 20 000× real time).

use std::hint::black_box;
use std::time::Instant;

use auv_sitl::autopilot::{Event, Mode};
use auv_sitl::plant::ActuatorCmd;
use auv_sitl::sim::{Sim, SimConfig, table1_mission};

const BOUND_S: f64 = 6000.0;

fn mission_once() -> Result<(f64, u64, f64), String> {
    let cfg = SimConfig::default_nps_auv();
    let home = cfg.home;
    let mut sim = Sim::new(cfg).map_err(|e| e.to_string())?;
    let ap = sim.autopilot_mut();
    ap.set_mission(table1_mission(&home).ok_or("bad home")?);
    ap.set_mode(Mode::Mission).map_err(|e| e.to_string())?;
    ap.arm(true).map_err(|e| e.to_string())?;
    let mut events = Vec::with_capacity(16);
    let t0 = Instant::now();
    let mut done = false;
    while !done && (sim.time_us() as f64) * 1e-6 < BOUND_S {
        sim.step(&mut events);
        done = events.iter().any(|e| matches!(e, Event::MissionComplete));
        events.clear();
    }
    let wall = t0.elapsed().as_secs_f64();
    if !done {
        return Err(format!("mission not complete after {BOUND_S} s"));
    }
    black_box(sim.state_hash());
    Ok((sim.time_us() as f64 * 1e-6, sim.steps(), wall))
}

fn plant_only(steps: u64) -> Result<f64, String> {
    let cfg = SimConfig::default_nps_auv();
    let sim = Sim::new(cfg).map_err(|e| e.to_string())?;
    let plant = sim.plant().clone();
    let current = *sim.current();
    let dt = sim.dt_s();
    let cmd = ActuatorCmd { delta_r_rad: 0.05, delta_s_rad: 0.02, n_rpm: plant.thrust_to_rpm(221.6), ..ActuatorCmd::default() };
    let mut s = *sim.truth();
    s.u = 2.0;
    let t0 = Instant::now();
    for _ in 0..steps {
        plant.step_rk4(&mut s, black_box(&cmd), &current, dt);
    }
    let wall = t0.elapsed().as_secs_f64();
    black_box(s);
    Ok(wall)
}

fn main() {
    // `cargo bench` passes `--bench`; `cargo test --benches` passes nothing: run once, quietly, then.
    let full = std::env::args().any(|a| a == "--bench");
    let reps = if full { 5 } else { 1 };
    // mission and baseline interleaved, best of `reps` each, so a shared machine's load hits both alike
    let mut best: Option<(f64, u64, f64)> = None;
    let mut base = f64::INFINITY;
    for _ in 0..reps {
        let r = match mission_once() {
            Ok(r) => r,
            Err(e) => {
                eprintln!("mission bench failed: {e}");
                std::process::exit(1);
            }
        };
        if best.is_none_or(|b| r.2 < b.2) {
            best = Some(r);
        }
        match plant_only(r.1) {
            Ok(w) => base = base.min(w),
            Err(e) => {
                eprintln!("plant baseline failed: {e}");
                std::process::exit(1);
            }
        }
    }
    let Some((sim_s, steps, wall)) = best else { return };
    println!("Table 1 mission, free-running in-process (best of {reps}, interleaved with the baseline):");
    println!("  simulated time:        {sim_s:.1} s ({steps} RK4 steps at 100 Hz, autopilot at 50 Hz)");
    println!("  wall time:             {:.3} s", wall);
    println!("  real-time factor:      {:.0}x", sim_s / wall);
    println!("  per physics step:      {:.3} µs (plant + sensors + autopilot + loop)", wall / steps as f64 * 1e6);
    println!("  baseline, plant only:  {:.3} µs per RK4 step, {:.0}x real time", base / steps as f64 * 1e6, sim_s / base);
    println!("  full sim / plant only: {:.2}", wall / base);
}
