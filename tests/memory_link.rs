#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test
//! The memory transport against loopback UDP: the same spec (noisy sensors, seed 7, current) gives
//! the same truth log bit for bit and the same companion estimates, over the span both runs cover
//! (the UDP run stops on its ground station's lagging clock, the memory run at the exact simulated
//! time, so one log may be a little longer). The short mission of `tests/demo_short.rs`.

use auv_sitl::mission::MissionItem;
use auv_sitl::sim::DEFAULT_HOME;
use auvspeed::companion::StrategyArg;
use auvspeed::runner::{RunSpec, Transport, run_mission};

const POINTS: [[f64; 3]; 6] =
    [[0.0, 0.0, 0.0], [60.0, 0.0, 0.0], [160.0, 0.0, 20.0], [160.0, 120.0, 20.0], [240.0, 120.0, 20.0], [340.0, 120.0, 0.0]];

fn short_mission() -> Vec<MissionItem> {
    let mut s = String::from("QGC WPL 110\n");
    s.push_str(&format!("0\t1\t0\t16\t0\t0\t0\t0\t{:.8}\t{:.8}\t0.000000\t1\n", DEFAULT_HOME.lat_deg, DEFAULT_HOME.lon_deg));
    for (i, p) in POINTS.iter().enumerate() {
        let (lat, lon) = DEFAULT_HOME.to_lat_lon(p[0], p[1]);
        s.push_str(&format!("{}\t0\t3\t16\t0\t0\t0\t0\t{lat:.8}\t{lon:.8}\t{:.6}\t1\n", i + 1, -p[2]));
    }
    let path = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("memory_link_short.waypoints");
    std::fs::write(&path, s).unwrap();
    auv_sitl::vehicle::wpl::load_wpl(&path).unwrap()
}

fn spec(transport: Transport) -> RunSpec {
    let mut s = RunSpec::new(StrategyArg::Switching, short_mission(), "short.waypoints".into());
    s.seed = 7;
    s.transport = transport;
    s.timeout_s = 900.0;
    s.tail_s = 10.0;
    s.log_hz = 50;
    s
}

#[test]
fn memory_and_udp_lockstep_give_the_same_trajectory_bit_for_bit() {
    let memory = run_mission(&spec(Transport::Memory), &|_| {}).expect("memory run");
    let udp = run_mission(&spec(Transport::Udp), &|_| {}).expect("udp run");
    for (what, o) in [("memory", &memory), ("udp", &udp)] {
        assert!(o.manifest.mission_complete, "{what}: {:?}", o.manifest);
        assert_eq!(o.manifest.lockstep_timeouts, 0, "{what}: every tick answered");
    }
    let n = memory.truth.len().min(udp.truth.len());
    let done = memory.truth.iter().position(|s| s.mission_state == 5).expect("memory run completes");
    assert!(n > done + 50 * 10, "the common span ({n} rows) covers the completion (row {done}) and the tail");
    for i in 0..n {
        assert_eq!(format!("{:?}", memory.truth[i]), format!("{:?}", udp.truth[i]), "truth row {i} differs");
    }
    let t_end = memory.truth[n - 1].t_s;
    let est = |o: &auvspeed::runner::RunOutput| o.estimates.iter().filter(|e| e.t_s <= t_end).map(|e| format!("{e:?}")).collect::<Vec<_>>();
    let (em, eu) = (est(&memory), est(&udp));
    assert!(em.len() > 100, "{} estimates", em.len());
    assert_eq!(em, eu, "the companion's estimates as the ground station heard them");
    assert_eq!(memory.manifest.strategy_switches, udp.manifest.strategy_switches);
}
