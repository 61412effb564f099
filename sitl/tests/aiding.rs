#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test
//! The aiding path end to end, in memory (`vehicle/aiding.rs`, `sensors/aiding.rs`): MAVLink bytes
//! into a [`MemoryVehicle`] in a DVL dropout. ODOMETRY from a foreign sysid or compid is refused
//! and counted, a NaN one from the companion is rejected and counted, the companion's plausible
//! samples are fused, and they pull the dead-reckoned velocity onto the truth.

use auv_mavlink::frame::Encoder;
use auv_sitl::sensors::dvl::DvlConfig;
use auv_sitl::sim::{Sim, SimConfig};
use auv_sitl::vehicle::{MemoryVehicle, Pace, Poll, VehicleConfig};
use mavlink::dialects::common::*;

/// A memory vehicle at `Pace::Max` in a DVL dropout from 1 s to 121 s (seed 3).
fn vehicle() -> (MemoryVehicle, usize) {
    let mut sim = SimConfig::default_nps_auv();
    sim.seed = 3;
    sim.dvl = DvlConfig { dropouts: vec![(1.0, 120.0)], ..DvlConfig::default() };
    let mut cfg = VehicleConfig::new(Vec::new(), sim);
    cfg.pace = Pace::Max;
    let mut v = MemoryVehicle::new(cfg, 1).unwrap();
    let port = v.add_port(0);
    (v, port)
}

fn run_to(v: &mut MemoryVehicle, t_s: f64) {
    while (v.sim_time_us() as f64) < t_s * 1e6 - 1.0 {
        assert_eq!(v.poll(), Poll::Stepped);
    }
}

/// The ODOMETRY the companion sends: body velocity `uvw` at the vehicle's time, variance `var`.
fn odometry(t_us: u64, uvw: [f64; 3], var: f32) -> MavMessage {
    let mut c = [0.0f32; 21];
    for i in [0, 6, 11] {
        c[i] = var;
    }
    for i in [15, 18, 20] {
        c[i] = f32::NAN;
    }
    MavMessage::ODOMETRY(ODOMETRY_DATA {
        time_usec: t_us,
        x: f32::NAN,
        y: f32::NAN,
        z: f32::NAN,
        q: [f32::NAN, 0.0, 0.0, 0.0],
        vx: uvw[0] as f32,
        vy: uvw[1] as f32,
        vz: uvw[2] as f32,
        rollspeed: f32::NAN,
        pitchspeed: f32::NAN,
        yawspeed: f32::NAN,
        velocity_covariance: c,
        frame_id: MavFrame::MAV_FRAME_LOCAL_FRD,
        child_frame_id: MavFrame::MAV_FRAME_BODY_FRD,
        ..Default::default()
    })
}

fn truth_uvw(sim: &Sim) -> [f64; 3] {
    let s = sim.truth();
    [s.u, s.v, s.w]
}

/// |v̂ − v_true| of the autopilot's NED velocity [m/s].
fn vel_err(sim: &Sim) -> f64 {
    let s = sim.truth();
    let (n, e, d) = auv_sitl::sensors::body_to_ned(s.phi, s.theta, s.psi, s.u, s.v, s.w);
    let m = sim.measurements();
    ((m.vel_north_mps - n).powi(2) + (m.vel_east_mps - e).powi(2) + (m.vel_down_mps - d).powi(2)).sqrt()
}

#[test]
fn only_the_companion_aids_and_a_nan_is_rejected() {
    let (mut v, port) = vehicle();
    run_to(&mut v, 2.0);
    let t = v.sim_time_us();
    let good = odometry(t, truth_uvw(v.sim()), 1e-4);
    // a GCS, a companion of another system, a second onboard computer, a spoof of the DVL
    for (sys, comp) in [(255, 190), (2, 191), (1, 192), (1, 158)] {
        v.push(port, &Encoder::new(sys, comp).encode(&good));
    }
    assert_eq!(v.poll(), Poll::Stepped);
    let s = v.stats();
    // the DVL's id is ours: its spoof is dropped by the router before any handler (not counted here)
    assert_eq!((s.aiding_refused, s.aiding_rejected, s.aiding_fused), (3, 0, 0), "{s:?}");
    let mut companion = Encoder::new(1, 191);
    let t = v.sim_time_us();
    let mut nan = odometry(t, truth_uvw(v.sim()), 1e-4);
    if let MavMessage::ODOMETRY(o) = &mut nan {
        o.vx = f32::NAN;
    }
    v.push(port, &companion.encode(&nan));
    v.push(port, &companion.encode(&odometry(t, truth_uvw(v.sim()), 1e-4)));
    assert_eq!(v.poll(), Poll::Stepped);
    let s = v.stats();
    assert_eq!((s.aiding_refused, s.aiding_rejected, s.aiding_fused, s.aiding_unused), (3, 1, 1, 0), "{s:?}");
    // after the dropout the velocity is DVL-aided: plausible samples are not used
    run_to(&mut v, 121.5);
    let t = v.sim_time_us();
    v.push(port, &companion.encode(&odometry(t, truth_uvw(v.sim()), 1e-4)));
    assert_eq!(v.poll(), Poll::Stepped);
    assert_eq!(v.stats().aiding_unused, 1);
    let summary = v.finish();
    let line = auv_sitl::vehicle::refusal_summary(&summary.stats, 0);
    assert!(line.contains("1 aiding velocities rejected, 3 not from the companion (1 fused, 1 unused while DVL-aided)"), "{line}");
}

#[test]
fn the_companions_velocity_holds_the_dead_reckoning_on_the_truth() {
    // a twin without aiding drifts with the accelerometer bias; aided at 5 Hz with the true
    // velocity plus 2 cm/s of error (variance (2 cm/s)²) it stays within a few cm/s
    let (mut plain, _) = vehicle();
    let (mut aided, port) = vehicle();
    let mut companion = Encoder::new(1, 191);
    let (mut worst_plain, mut worst_aided) = (0.0f64, 0.0f64);
    for k in 0..(100 * 50) {
        assert_eq!(plain.poll(), Poll::Stepped);
        if k % 10 == 0 && aided.sim_time_us() > 1_500_000 {
            let [u, v, w] = truth_uvw(aided.sim());
            let t = aided.sim_time_us();
            aided.push(port, &companion.encode(&odometry(t, [u + 0.02, v - 0.02, w], 4e-4)));
        }
        assert_eq!(aided.poll(), Poll::Stepped);
        if aided.sim_time_us() > 60_000_000 {
            worst_plain = worst_plain.max(vel_err(plain.sim()));
            worst_aided = worst_aided.max(vel_err(aided.sim()));
        }
    }
    eprintln!("worst velocity error after 60 s of dropout: unaided {worst_plain:.3} m/s, aided {worst_aided:.3} m/s");
    let s = aided.stats();
    assert!(s.aiding_fused > 450 && s.aiding_rejected == 0, "{s:?}");
    assert!(worst_aided < 0.06, "aided: {worst_aided} m/s");
    assert!(worst_plain > 5.0 * worst_aided, "unaided {worst_plain} m/s against aided {worst_aided} m/s");
}
