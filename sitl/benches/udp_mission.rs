#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test
//! Bench: the Table 1 mission over UDP with a ground station attached, as a real-time factor, and as a
//! ratio against the same mission free-running in-process (Sim stepped directly), measured in the
//! same run.
//!
//! UDP run: `auv_sitl::vehicle::spawn` at `--speedup max` with one `udpout:` link to a ground station
//! on loopback (`auv_mavlink::gcs`, the demo's and the tests' one); the GCS uploads `params/missions/adcp_sss.waypoints` over the mission protocol,
//! arms, sets MISSION (DO_SET_MODE 1/4/4) and reads every frame until MISSION_ITEM_REACHED of the last
//! item. The wall time is counted from the MISSION ACK to that message; the simulated time over the
//! same span from the first SYSTEM_TIME/ATTITUDE stamp after the ACK to the vehicle's end time. Streams are capped at 50 Hz of wall time
//! per message (the `--speedup max` default).
//!
//! `cargo bench -p auv-sitl --bench udp_mission` (figures only; nothing is asserted).

use std::time::{Duration, Instant};

use auv_mavlink::frame::Frame;
use auv_sitl::autopilot::{Event, Mode};
use auv_sitl::mission::MissionItem;
use auv_sitl::sim::{Sim, SimConfig};
use auv_sitl::vehicle::{LinkSpec, Pace, VehicleConfig, spawn, wpl};
use mavlink::dialects::common::*;

const RUNS: usize = 3;

fn mission_items() -> Result<Vec<MissionItem>, String> {
    let p = std::path::PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../params/missions/adcp_sss.waypoints"));
    wpl::load_wpl(&p).map_err(|e| e.to_string())
}

/// (simulated s, wall s) of the mission from MISSION mode to completion, in-process.
fn in_process(items: &[MissionItem]) -> Result<(f64, f64), String> {
    let mut sim = Sim::new(SimConfig::default_nps_auv()).map_err(|e| e.to_string())?;
    let ap = sim.autopilot_mut();
    ap.set_mission(items.to_vec());
    ap.arm(true).map_err(|e| e.to_string())?;
    ap.set_mode(Mode::Mission).map_err(|e| e.to_string())?;
    let mut ev = Vec::new();
    let t0 = Instant::now();
    loop {
        sim.step_control_period(&mut ev);
        if ev.iter().any(|e| matches!(e, Event::MissionComplete)) {
            break;
        }
        ev.clear();
        if sim.time_us() > 8_000_000_000 {
            return Err("in-process mission did not complete".into());
        }
    }
    Ok((sim.time_us() as f64 * 1e-6, t0.elapsed().as_secs_f64()))
}

/// The shared ground station, with the vehicle's clock as last seen.
struct Gcs {
    g: auv_mavlink::gcs::Gcs,
    last_ms: u32,
}

impl Gcs {
    async fn next(&mut self) -> Result<(Frame, Option<MavMessage>), String> {
        let rx = self.g.recv(Duration::from_secs(60)).await.map_err(|e| e.to_string())?.ok_or("GCS: nothing for 60 s")?;
        match &rx.msg {
            Some(MavMessage::ATTITUDE(a)) => self.last_ms = self.last_ms.max(a.time_boot_ms),
            Some(MavMessage::SYSTEM_TIME(t)) => self.last_ms = self.last_ms.max(t.time_boot_ms),
            _ => {}
        }
        Ok((rx.frame, rx.msg))
    }
}

/// (simulated s, wall s, frames read by the GCS) from MISSION mode to the last MISSION_ITEM_REACHED.
async fn over_udp(items: &[MissionItem]) -> Result<(f64, f64, u64), String> {
    let mut g = Gcs { g: auv_mavlink::gcs::Gcs::bind_loopback(255, 190).await.map_err(|e| e.to_string())?, last_ms: 0 };
    g.g.set_target((1, 0));
    g.g.set_reply_timeout(Duration::from_secs(60));
    let addr = g.g.local_addr().map_err(|e| e.to_string())?;
    let mut cfg = VehicleConfig::new(vec![LinkSpec::UdpOut(addr.to_string())], SimConfig::default_nps_auv());
    cfg.pace = Pace::Max;
    cfg.max_stream_wall_hz = Some(50.0);
    let v = spawn(cfg).await.map_err(|e| e.to_string())?;
    g.next().await?; // the vehicle's greeting heartbeat; learns its address
    let code = g.g.upload_mission(items).await.map_err(|e| e.to_string())?;
    if code != 0 {
        return Err(format!("upload refused: {code}"));
    }
    if g.g.command_long(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]).await.map_err(|e| e.to_string())? != 0 {
        return Err("arm refused".into());
    }
    if g.g.command_long(MavCmd::MAV_CMD_DO_SET_MODE, [1.0, 4.0, 4.0, 0.0, 0.0, 0.0, 0.0]).await.map_err(|e| e.to_string())? != 0 {
        return Err("MISSION refused".into());
    }
    // the vehicle's clock at the switch: its next ATTITUDE or SYSTEM_TIME
    while !matches!(g.next().await?.1, Some(MavMessage::ATTITUDE(_) | MavMessage::SYSTEM_TIME(_))) {}
    let start_ms = g.last_ms;
    let t0 = Instant::now();
    let last = (items.len() - 1) as u16;
    loop {
        let (_, m) = g.next().await?;
        if let Some(MavMessage::MISSION_ITEM_REACHED(r)) = m
            && r.seq == last
        {
            break;
        }
    }
    let wall = t0.elapsed().as_secs_f64();
    let s = v.shutdown().await.map_err(|e| e.to_string())?;
    let sim_s = (s.sim_time_us as f64 * 1e-3 - f64::from(start_ms)) * 1e-3;
    Ok((sim_s, wall, g.g.frames_read()))
}

fn main() {
    let items = match mission_items() {
        Ok(i) => i,
        Err(e) => {
            eprintln!("udp_mission: {e}");
            std::process::exit(1);
        }
    };
    let rt = match tokio::runtime::Builder::new_multi_thread().worker_threads(1).enable_all().build() {
        Ok(r) => r,
        Err(e) => {
            eprintln!("udp_mission: tokio: {e}");
            std::process::exit(1);
        }
    };
    let mut best_in = f64::MAX;
    let mut best_udp = f64::MAX;
    let (mut sim_in, mut sim_udp, mut frames) = (0.0, 0.0, 0);
    for run in 0..RUNS {
        match in_process(&items) {
            Ok((s, w)) => {
                println!("run {run}: in-process  {s:8.1} s simulated in {w:.3} s wall = {:9.0}x real time", s / w);
                sim_in = s;
                best_in = best_in.min(w / s);
            }
            Err(e) => eprintln!("run {run}: in-process failed: {e}"),
        }
        match rt.block_on(over_udp(&items)) {
            Ok((s, w, f)) => {
                println!(
                    "run {run}: over UDP    {s:8.1} s simulated in {w:.3} s wall = {:9.0}x real time ({f} frames read by the GCS)",
                    s / w
                );
                sim_udp = s;
                frames = f;
                best_udp = best_udp.min(w / s);
            }
            Err(e) => eprintln!("run {run}: over UDP failed: {e}"),
        }
    }
    if best_in < f64::MAX && best_udp < f64::MAX {
        println!(
            "best of {RUNS}: in-process {:.0}x, over UDP with a GCS {:.0}x real time; UDP/in-process = {:.2} \
             (mission {sim_in:.0} s in-process, {sim_udp:.0} s over UDP; {frames} frames to the GCS)",
            1.0 / best_in,
            1.0 / best_udp,
            best_in / best_udp
        );
    }
}
