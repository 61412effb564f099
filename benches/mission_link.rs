#![allow(clippy::unwrap_used, clippy::expect_used)] // bench code: a failed unwrap is a failed bench
//! Bench: one Table 1 mission (`params/missions/adcp_sss.waypoints`, ~3100 s simulated) with the
//! companion (switching strategy, T-S observer, LMI gains) in lockstep, over both transports in the
//! same process, as speed-ups over real time (simulated s / wall s) and their ratio, beside where the
//! time goes:
//!
//! - `sim only`: the same mission free-running in-process (Sim stepped directly, the autopilot's own
//!   speed control, no MAVLink, no companion): the plant, sensors and autopilot alone;
//! - `companion compute`: the companion's state machine fed the vehicle's three lockstep messages
//!   per control period, already decoded (observer + speed controller + setpoint, no framing);
//! - `memory`: `run_mission` over the memory transport (everything: framing, routing, the GCS);
//! - `udp`: `run_mission` over loopback UDP (a runtime, the vehicle's thread, sockets).
//!
//! Nothing is written (`out_dir: None`). `cargo bench -p auvspeed --bench mission_link`
//! (figures only; nothing is asserted). Instruction counts per function (needs valgrind):
//! `valgrind --tool=callgrind --callgrind-out-file=cg.out target/release/deps/mission_link-* memory`
//! then `callgrind_annotate cg.out | head -40`.

use std::time::Instant;

use auv_sitl::autopilot::{Event, Mode};
use auv_sitl::sim::{Sim, SimConfig};
use auvspeed::runner::{RunSpec, Transport, run_mission};
use auvspeed::speed::StrategyKind;

fn root(p: &str) -> std::path::PathBuf {
    std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(p)
}

fn spec(transport: Transport) -> RunSpec {
    let file = root("params/missions/adcp_sss.waypoints");
    let items = auv_sitl::vehicle::wpl::load_wpl(&file).expect("mission");
    let mut s = RunSpec::new(StrategyKind::Switching, items, file.display().to_string());
    s.params_file = root("params/speed.parm");
    s.vehicle = root("params/vehicles/nps_auv.toml");
    s.gains = root("params/observer_gains.toml");
    s.transport = transport;
    s
}

/// (simulated s, wall s) of the mission free-running in-process.
fn sim_only() -> (f64, f64) {
    let s = spec(Transport::Memory);
    let mut sim = Sim::new(SimConfig::new(s.vehicle.clone())).expect("sim");
    let ap = sim.autopilot_mut();
    ap.set_mission(s.mission.clone());
    ap.arm(true).expect("arm");
    ap.set_mode(Mode::Mission).expect("mission mode");
    let mut ev = Vec::new();
    let t0 = Instant::now();
    while !ev.iter().any(|e| matches!(e, Event::MissionComplete)) && sim.time_us() < 8_000_000_000 {
        ev.clear();
        sim.step_control_period(&mut ev);
    }
    (sim.time_us() as f64 * 1e-6, t0.elapsed().as_secs_f64())
}

/// Wall time per control step of the companion's state machine alone [s], over `n` steps.
fn companion_compute(n: u32) -> f64 {
    use auvspeed::companion::{CompanionConfig, CoreConfig, OutputMode};
    use mavlink::MavHeader;
    use mavlink::dialects::common::*;
    let s = spec(Transport::Memory);
    let mut cfg = CompanionConfig::new("udpout:127.0.0.1:9".parse().expect("url"));
    cfg.core = CoreConfig { sysid: Some(1), strategy: s.strategy, output: OutputMode::Thrust, lockstep: true };
    cfg.observer = s.observer;
    cfg.vehicle = s.vehicle.clone();
    cfg.gains = s.gains.clone();
    let mut set = auvspeed::params::defaults();
    set.load_parm_file(&s.params_file).expect("params");
    let mut core = auvspeed::companion::build_core(&cfg, set).expect("core");
    let h = MavHeader { system_id: 1, component_id: 1, sequence: 0 };
    let mut out = Vec::new();
    let now = Instant::now();
    let t0 = Instant::now();
    for k in 0..n {
        let t_ms = 20 * k;
        let (u, yaw) = (1.5 + 0.1 * (f64::from(k) * 0.01).sin(), 0.3 * (f64::from(k) * 0.003).sin());
        for m in [
            MavMessage::ATTITUDE(ATTITUDE_DATA { time_boot_ms: t_ms, pitch: 0.01, yaw: yaw as f32, ..Default::default() }),
            MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA { time_boot_ms: t_ms, vx: u as f32, z: 10.0, ..Default::default() }),
            MavMessage::SERVO_OUTPUT_RAW(SERVO_OUTPUT_RAW_DATA {
                time_usec: t_ms * 1000,
                servo1_raw: 1500,
                servo2_raw: 1500,
                servo3_raw: 1150,
                ..Default::default()
            }),
        ] {
            core.on_frame(&h, &m, now, &mut out);
        }
        out.clear();
    }
    t0.elapsed().as_secs_f64() / f64::from(n)
}

fn run(t: Transport) -> (f64, f64, u64) {
    let s = spec(t);
    let o = run_mission(&s, &|_| {}).expect("run");
    assert!(o.manifest.mission_complete);
    (o.manifest.sim_time_s, o.manifest.wall_s, o.manifest.setpoints_sent)
}

fn main() {
    let only: Option<String> = std::env::args().skip(1).find(|a| !a.starts_with('-'));
    let want = |name: &str| only.as_deref().is_none_or(|o| o == name);
    let runs = 3;
    let mut best = std::collections::BTreeMap::<&str, (f64, f64)>::new();
    let mut keep = |name: &'static str, sim_s: f64, wall_s: f64| {
        let e = best.entry(name).or_insert((sim_s, wall_s));
        if wall_s / sim_s < e.1 / e.0 {
            *e = (sim_s, wall_s);
        }
    };
    for r in 0..runs {
        if want("sim") {
            let (s, w) = sim_only();
            println!("run {r}: sim only           {s:7.1} s simulated in {w:7.3} s wall = {:8.0}x real time", s / w);
            keep("sim only", s, w);
        }
        if want("memory") {
            let (s, w, sp) = run(Transport::Memory);
            println!("run {r}: memory transport   {s:7.1} s simulated in {w:7.3} s wall = {:8.0}x real time ({sp} setpoints)", s / w);
            keep("memory", s, w);
        }
        if want("udp") {
            let (s, w, sp) = run(Transport::Udp);
            println!("run {r}: udp transport      {s:7.1} s simulated in {w:7.3} s wall = {:8.0}x real time ({sp} setpoints)", s / w);
            keep("udp", s, w);
        }
    }
    if want("memory") {
        let per_step = companion_compute(100_000);
        println!("companion compute: {:.2} µs per control step (observer + speed + setpoint, no framing)", per_step * 1e6);
        if let Some((s, w)) = best.get("memory") {
            let steps = s * 50.0;
            let us = w / steps * 1e6;
            let sim_us = best.get("sim only").map(|(s2, w2)| w2 / (s2 * 50.0) * 1e6);
            println!(
                "memory: {us:.2} µs per 20 ms control period = sim {} + companion {:.2} + MAVLink framing, routing and GCS {}",
                sim_us.map_or("?".into(), |v| format!("{v:.2}")),
                per_step * 1e6,
                sim_us.map_or("?".into(), |v| format!("{:.2}", us - v - per_step * 1e6)),
            );
        }
    }
    let x = |k: &str| best.get(k).map(|(s, w)| s / w);
    for (k, v) in best.iter() {
        println!("best of {runs}: {k:9} {:8.0}x real time", v.0 / v.1);
    }
    if let (Some(m), Some(u)) = (x("memory"), x("udp")) {
        println!("memory / udp = {:.1}", m / u);
    }
}
