#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test
//! Pacing and determinism: the same inputs give the same state hash at any `--speedup`, and in
//! `--lockstep` with a scripted companion (the lockstep protocol of `auv_sitl::vehicle`).

mod common;

use std::time::Duration;

use auv_sitl::vehicle::{Pace, RunSummary};
use common::*;
use mavlink::dialects::common::*;

fn mission_cfg(clients: &[&Client], pace: Pace, duration_s: f64) -> auv_sitl::vehicle::VehicleConfig {
    let mut cfg = config(clients);
    cfg.sim.truth_sensors = false;
    cfg.pace = pace;
    cfg.duration_s = Some(duration_s);
    cfg.mission = Some(table1_items());
    cfg.start_mission = true;
    cfg
}

#[tokio::test]
async fn speedup_does_not_change_the_trajectory() {
    init_tracing();
    let mut hashes = Vec::new();
    for pace in [Pace::Max, Pace::RealTime(40.0), Pace::Max] {
        let gcs = Client::bind(255, 190).await;
        let v = start(mission_cfg(&[&gcs], pace, 20.0)).await;
        let s: RunSummary = v.wait().await.expect("runs to --duration-s");
        assert_eq!(s.sim_time_us, 20_000_000);
        hashes.push(s.state_hash);
    }
    assert_eq!(hashes[0], hashes[1], "max vs 40x");
    assert_eq!(hashes[0], hashes[2], "max twice");
}

/// A scripted companion: answers each ATTITUDE at once with a thrust setpoint stamped with the
/// ATTITUDE's time_boot_ms; thrust follows a fixed schedule of simulated time. A tick the vehicle
/// sent again (it was answered later than the retransmission timeout) is answered again, the same
/// way, and counted once.
async fn lockstep_run(gain: f32) -> (RunSummary, u32) {
    let mut comp = Client::bind(1, 191).await;
    let mut cfg = mission_cfg(&[&comp], Pace::RealTime(1.0), 10.0);
    cfg.lockstep = Some(Duration::from_secs(5));
    let v = start(cfg).await;
    comp.connect().await;
    let mut answered = 0u32;
    let mut last = None;
    while let Some(t) =
        comp.wait_msg(Duration::from_secs(3), |m| if let MavMessage::ATTITUDE(a) = m { Some(a.time_boot_ms) } else { None }).await
    {
        let x = gain * (0.4 + 0.2 * (t as f32 * 1e-3).sin());
        let sp = thrust_setpoint(t, x);
        comp.send(&sp).await;
        answered += u32::from(last != Some(t));
        last = Some(t);
        if t >= 10_000 {
            break;
        }
    }
    (v.wait().await.expect("runs to --duration-s"), answered)
}

#[tokio::test]
async fn lockstep_with_a_scripted_companion_is_bit_for_bit_repeatable() {
    init_tracing();
    let (a, na) = lockstep_run(1.0).await;
    let (b, nb) = lockstep_run(1.0).await;
    let (c, _) = lockstep_run(0.5).await;
    assert_eq!(a.sim_time_us, 10_000_000);
    assert_eq!((a.lockstep_timeouts, b.lockstep_timeouts), (0, 0), "every tick advanced on a setpoint");
    // 50 Hz control: ticks at 0, 20, ..., 10 000 ms.
    assert_eq!((na, nb), (501, 501));
    assert_eq!(a.state_hash, b.state_hash, "same companion script, same trajectory");
    assert_ne!(a.state_hash, c.state_hash, "the setpoints do steer the plant");
}

#[tokio::test]
async fn lockstep_without_a_companion_still_advances() {
    init_tracing();
    let gcs = Client::bind(255, 190).await;
    let mut cfg = mission_cfg(&[&gcs], Pace::RealTime(1.0), 0.2);
    cfg.lockstep = Some(Duration::from_millis(5));
    cfg.lockstep_start = Duration::from_millis(50);
    let t0 = std::time::Instant::now();
    let v = start(cfg).await;
    let s = tokio::time::timeout(Duration::from_secs(20), v.wait()).await.expect("bounded").expect("runs");
    assert_eq!(s.sim_time_us, 200_000);
    assert_eq!(s.lockstep_timeouts, 10, "one bounded wait per control period");
    assert!(t0.elapsed() >= Duration::from_millis(50 + 9 * 5), "t = 0 held for the start bound, then 5 ms per tick");
}

/// The per-tick lockstep streams go only to the companion's link once a companion (compid 191) has
/// been seen; a ground station on another link gets ATTITUDE at its normal 10 Hz of simulated time.
#[tokio::test]
async fn lockstep_streams_go_to_the_companion_link_only() {
    init_tracing();
    let mut comp = Client::bind(1, 191).await;
    let mut gcs = Client::bind(255, 190).await;
    let mut cfg = mission_cfg(&[&comp, &gcs], Pace::RealTime(1.0), 3.0);
    cfg.lockstep = Some(Duration::from_secs(5));
    let v = start(cfg).await;
    comp.connect().await;
    let mut comp_times = Vec::new();
    while let Some(t) =
        comp.wait_msg(Duration::from_secs(3), |m| if let MavMessage::ATTITUDE(a) = m { Some(a.time_boot_ms) } else { None }).await
    {
        comp_times.push(t);
        let sp = thrust_setpoint(t, 0.5);
        comp.send(&sp).await;
        if t >= 3_000 {
            break;
        }
    }
    let s = v.wait().await.expect("runs to --duration-s");
    assert_eq!(s.lockstep_timeouts, 0);
    let dt: Vec<u32> = comp_times.windows(2).map(|w| w[1] - w[0]).collect();
    // 0: the same tick again, resent because this client answered later than the retransmission
    // timeout (a loaded test machine)
    assert!(dt.iter().all(|d| *d == 20 || *d == 0), "companion: ATTITUDE every control tick: {dt:?}");
    assert!(dt.iter().filter(|d| **d == 20).count() >= 149, "a tick every 20 ms for 3 s: {dt:?}");
    let mut gcs_times = Vec::new();
    while let Some(t) =
        gcs.wait_msg(Duration::from_millis(300), |m| if let MavMessage::ATTITUDE(a) = m { Some(a.time_boot_ms) } else { None }).await
    {
        gcs_times.push(t);
    }
    let dt: Vec<u32> = gcs_times.windows(2).map(|w| w[1] - w[0]).collect();
    assert!(gcs_times.len() >= 2, "GCS still gets ATTITUDE: {gcs_times:?}");
    // on its 10 Hz schedule of simulated time, and (issue 25 §10) at most 10 Hz of wall time: in
    // lockstep the vehicle runs as fast as the companion answers, a ground link does not follow
    assert!(dt.iter().all(|d| *d > 0 && *d % 100 == 0), "GCS link: ATTITUDE at 10 Hz, not per tick: {dt:?}");
    eprintln!("companion ATTITUDE {} frames, GCS ATTITUDE {} frames over 3 s simulated", comp_times.len(), gcs_times.len());
}
