#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test
//! The DVL's water track end to end (docs/observer-dvl.md §8): auv-sitl's DVL sends its velocity
//! relative to the water as a second ODOMETRY, the companion adds its held current estimate and
//! runs the observer with C = I through a bottom-lock dropout, instead of on the gyros alone. A
//! real mission (the first five waypoints of Table 1's) on the in-memory MAVLink link, the physics
//! plant, a 0.5 m/s current across the comb leg, one 60 s dropout on it.

use auv_sitl::sensors::dvl::DvlConfig;
use auvspeed::runner::{RunSpec, Transport, run_mission};
use auvspeed::speed::StrategyKind;

/// û RMS error [m/s] over the dropout and the share of its estimates that used the DVL.
fn fly(water_track: bool) -> (f64, f64) {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let file = root.join("params/missions/adcp_sss.waypoints");
    let mission = auv_sitl::vehicle::wpl::load_wpl(&file).unwrap();
    // home, the dive, the first comb leg and the first crossing leg: ~700 s
    let mut spec = RunSpec::new(StrategyKind::Switching, mission[..6].to_vec(), file.display().to_string());
    spec.params_file = root.join("params/speed.parm");
    spec.vehicle = root.join("params/vehicles/nps_auv.toml");
    spec.gains = root.join("params/observer_gains.toml");
    spec.transport = Transport::Memory;
    spec.tlog = false;
    spec.timeout_s = 1500.0;
    spec.current = auv_sitl::plant::Current { speed_mps: 0.5, direction_rad: 0.0, vertical_mps: 0.0 };
    spec.overrides = vec![("SPD_VEL_SRC".into(), 1.0)];
    spec.dvl = Some(DvlConfig { max_range_m: 300.0, dropouts: vec![(400.0, 60.0)], water_track, ..DvlConfig::default() });
    let out = run_mission(&spec, &|_| {}).unwrap();
    let (mut sq, mut used, mut n) = (0.0, 0usize, 0usize);
    for e in out.estimates.iter().filter(|e| e.t_s > 401.0 && e.t_s < 459.0) {
        let s = out.truth.iter().min_by(|a, b| (a.t_s - e.t_s).abs().total_cmp(&(b.t_s - e.t_s).abs())).unwrap();
        assert!(!s.dvl_locked, "t = {} s is in the dropout", e.t_s);
        sq += (e.x_hat[0] - s.u_mps).powi(2);
        used += usize::from(e.dvl_used == Some(true));
        n += 1;
    }
    assert!(n > 250, "{n} estimates in the dropout");
    ((sq / n as f64).sqrt(), used as f64 / n as f64)
}

#[test]
fn the_water_track_carries_surge_through_a_bottom_lock_dropout() {
    let (rms_wt, used_wt) = fly(true);
    let (rms_gyros, used_gyros) = fly(false);
    eprintln!("û RMS in the dropout: water track {rms_wt:.4} m/s, gyros alone {rms_gyros:.4} m/s");
    assert_eq!(used_gyros, 0.0, "without water track the dropout runs on the gyros");
    assert!(used_wt > 0.95, "with it the DVL (water track) is used: {used_wt}");
    // 0.02 m/s of water-track noise through C = I gains, plus the current's error (~0.02 m/s)
    // (on this straight leg the gyros-only observer with its filtered hold is as good, 0.012 m/s
    // on seed 1: the water track is for what the held model gets wrong, turns and speed changes;
    // docs/observer-dvl.md §8 has the figures over whole missions)
    assert!(rms_wt < 0.04, "û RMS {rms_wt} m/s");
}
