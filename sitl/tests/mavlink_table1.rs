#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test
//! The headline integration test: over real UDP on loopback, a ground-station client
//! uploads the Table 1 mission from `params/missions/adcp_sss.waypoints`, arms, switches to MISSION
//! the way MAVSDK's `start_mission()` does, and the mission completes (MISSION_ITEM_REACHED for the
//! last item, MISSION_CURRENT COMPLETE) under the vehicle's own speed control, at `--speedup max`.

mod common;

use std::time::{Duration, Instant};

use common::*;
use mavlink::dialects::common::*;

#[tokio::test]
async fn table1_mission_completes_over_udp_at_max_speed() {
    init_tracing();
    let mut gcs = Client::bind(255, 190).await;
    let mut cfg = config(&[&gcs]);
    cfg.pace = auv_sitl::vehicle::Pace::Max;
    cfg.max_stream_wall_hz = Some(50.0);
    cfg.sim.truth_sensors = false; // the real, noisy sensors
    let v = start(cfg).await;
    gcs.connect().await;
    let items = table1_items();
    let last = (items.len() - 1) as u16;
    assert_eq!(gcs.upload(&items).await, Some(0), "mission accepted");
    assert_eq!(gcs.command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, [1.0, 0., 0., 0., 0., 0., 0.]).await, Some(0));
    assert_eq!(gcs.command(MavCmd::MAV_CMD_DO_SET_MODE, [1.0, 4.0, 4.0, f32::NAN, f32::NAN, f32::NAN, f32::NAN]).await, Some(0));
    let t0 = Instant::now();
    let mut reached = Vec::new();
    let mut complete = false;
    let mut t_last_ms = 0;
    let mut nav: Vec<NAV_CONTROLLER_OUTPUT_DATA> = Vec::new();
    while !(complete && reached.last() == Some(&last)) {
        let got = gcs
            .wait_msg(Duration::from_secs(300), |m| match m {
                MavMessage::MISSION_ITEM_REACHED(r) => Some((Some(r.seq), false, 0, None)),
                MavMessage::MISSION_CURRENT(c) => Some((None, c.mission_state == MissionState::MISSION_STATE_COMPLETE, 0, None)),
                MavMessage::SYSTEM_TIME(t) => Some((None, false, t.time_boot_ms, None)),
                MavMessage::NAV_CONTROLLER_OUTPUT(n) if !complete => Some((None, false, 0, Some(n.clone()))),
                _ => None,
            })
            .await
            .expect("mission progress within 300 s of wall time");
        if let Some(seq) = got.0 {
            reached.push(seq);
        }
        complete |= got.1;
        t_last_ms = t_last_ms.max(got.2);
        nav.extend(got.3);
    }
    // NAV_CONTROLLER_OUTPUT while the mission flies: the waypoint ahead (the longest Table 1 leg is
    // 1 000 m), the LOS cross-track, the depth error, finite bearings in degrees
    assert!(nav.len() >= 10, "{} NAV_CONTROLLER_OUTPUT", nav.len());
    assert!(nav.iter().all(|n| n.wp_dist <= 1100), "{nav:?}");
    assert!(nav.iter().any(|n| n.wp_dist > 300), "a long leg's distance is reported");
    assert!(nav.iter().all(|n| n.xtrack_error.is_finite() && n.xtrack_error.abs() < 60.0 && n.alt_error.is_finite()));
    assert!(nav.iter().all(|n| (-180..=180).contains(&n.nav_bearing) && (-180..=180).contains(&n.target_bearing)));
    let wall = t0.elapsed().as_secs_f64();
    let expected: Vec<u16> = (1..=last).collect();
    assert_eq!(reached, expected, "every item reached once, in order");
    let s = v.shutdown().await.expect("stops");
    let sim_s = s.sim_time_us as f64 * 1e-6;
    println!(
        "Table 1 over UDP at --speedup max: complete; {sim_s:.0} s simulated (incl. pre-arm) in {wall:.2} s wall after MISSION \
         (≈ {:.0}× real time); frames sent {}, received ok {}; {} NAV_CONTROLLER_OUTPUT while it flew",
        sim_s / s.wall_s,
        s.stats.frames_sent,
        s.stats.frames_ok,
        nav.len()
    );
}
