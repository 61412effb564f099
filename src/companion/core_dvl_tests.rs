//! The DVL path of the companion (`SPD_VEL_SRC` = 1): which C a step runs with, what is rejected
//! and counted, and what is said (the bad input of docs/observer-dvl.md §4).

use super::*;
use crate::companion::estimator::PassThrough;
use crate::observer::Sensing;

fn dvl_core(lockstep: bool) -> Core {
    let mut set = params::defaults();
    set.set("SPD_VEL_SRC", 1.0).unwrap();
    let cfg = CoreConfig { sysid: Some(1), strategy: StrategyKind::Pid, output: OutputMode::Thrust, lockstep };
    Core::new(cfg, set, Box::new(PassThrough::default())).unwrap()
}
fn hdr(comp: u8) -> MavHeader {
    MavHeader { system_id: 1, component_id: comp, sequence: 0 }
}
fn att(t: u32, q: f32, r: f32) -> MavMessage {
    MavMessage::ATTITUDE(ATTITUDE_DATA { time_boot_ms: t, roll: 0.0, pitch: 0.0, yaw: 0.0, rollspeed: 0.0, pitchspeed: q, yawspeed: r })
}
fn odo(t_ms: u64, v: [f32; 3], quality: i8) -> ODOMETRY_DATA {
    let mut cov = [0.0f32; 21];
    for i in [0, 6, 11] {
        cov[i] = 1e-4;
    }
    ODOMETRY_DATA {
        time_usec: t_ms * 1000,
        x: f32::NAN,
        y: f32::NAN,
        z: f32::NAN,
        q: [f32::NAN, 0.0, 0.0, 0.0],
        vx: v[0],
        vy: v[1],
        vz: v[2],
        rollspeed: f32::NAN,
        pitchspeed: f32::NAN,
        yawspeed: f32::NAN,
        pose_covariance: [f32::NAN; 21],
        velocity_covariance: cov,
        frame_id: MavFrame::MAV_FRAME_LOCAL_FRD,
        child_frame_id: MavFrame::MAV_FRAME_BODY_FRD,
        reset_counter: 0,
        estimator_type: MavEstimatorType::MAV_ESTIMATOR_TYPE_UNKNOWN,
        quality,
    }
}
fn texts(out: &[MavMessage]) -> Vec<String> {
    out.iter()
        .filter_map(|m| if let MavMessage::STATUSTEXT(s) = m { Some(s.text.to_str().unwrap_or("").to_string()) } else { None })
        .collect()
}

/// Locked: C = I with the DVL's body velocity; lock lost: gyros only, u, v, w held by the
/// pass-through (the "hold the last sample" baseline) while q, r follow the gyros; a STATUSTEXT
/// when the lock goes and when it comes back; a stale sample counts as no sample.
#[test]
fn sensing_follows_the_bottom_lock_and_the_sample_age() {
    let mut c = dvl_core(false);
    let now = Instant::now();
    let mut out = Vec::new();
    // each sample after its tick's ATTITUDE (the vehicle's order; the time gate wants a clock)
    let dvl = |c: &mut Core, o: ODOMETRY_DATA, out: &mut Vec<MavMessage>| c.on_frame(&hdr(DVL_COMPID), &MavMessage::ODOMETRY(o), now, out);
    c.on_frame(&hdr(1), &att(0, 0.0, 0.0), now, &mut out);
    dvl(&mut c, odo(0, [2.0, 0.1, 0.0], 100), &mut out);
    c.on_frame(&hdr(1), &att(20, 0.01, 0.02), now, &mut out);
    let s = c.last_control().unwrap();
    assert_eq!(s.sensing, Some(Sensing::Full));
    assert!((s.x_hat[0] - 2.0).abs() < 1e-6 && (s.x_hat[1] - 0.1).abs() < 1e-6);
    // lock lost: a warning once, steps on the gyros
    c.on_frame(&hdr(1), &att(200, 0.0, 0.0), now, &mut out);
    dvl(&mut c, odo(200, [f32::NAN; 3], -1), &mut out);
    c.on_frame(&hdr(1), &att(400, 0.0, 0.0), now, &mut out);
    dvl(&mut c, odo(400, [f32::NAN; 3], -1), &mut out);
    c.on_frame(&hdr(1), &att(420, 0.03, -0.04), now, &mut out);
    let s = c.last_control().unwrap();
    assert_eq!(s.sensing, Some(Sensing::Gyros));
    assert!((s.x_hat[0] - 2.0).abs() < 1e-6, "u held: {:?}", s.x_hat);
    assert!((s.x_hat[3] - 0.03).abs() < 1e-6 && (s.x_hat[4] + 0.04).abs() < 1e-6);
    assert_eq!(texts(&out), vec!["auvspeed: DVL lock lost, observer on gyros".to_string()]);
    assert_eq!(c.stats().dvl.unlocked, 2);
    assert_eq!(c.stats().dvl.lock_losses, 1);
    assert_eq!(c.stats().rejected_samples, 0, "a lost lock is not a malformed sample");
    // regained
    out.clear();
    c.on_frame(&hdr(1), &att(600, 0.0, 0.0), now, &mut out);
    dvl(&mut c, odo(600, [1.5, 0.0, 0.0], 100), &mut out);
    c.on_frame(&hdr(1), &att(620, 0.0, 0.0), now, &mut out);
    assert_eq!(c.last_control().unwrap().sensing, Some(Sensing::Full));
    assert_eq!(texts(&out), vec!["auvspeed: DVL lock regained".to_string()]);
    // the sample ages past SPD_DVL_TMO_S (0.5 s): gyros only, without a lock message
    out.clear();
    c.on_frame(&hdr(1), &att(1120, 0.0, 0.0), now, &mut out);
    assert_eq!(c.last_control().unwrap().sensing, Some(Sensing::Gyros));
    assert!(texts(&out).is_empty());
    let d = c.stats().dvl;
    // full: 20, 200, 620; gyros: 0 (no sample yet), 400, 420, 600, 1120
    assert_eq!((d.samples, d.steps_full, d.steps_gyros), (2, 3, 5));
}

/// NaN with the lock flag set, a wrong frame, a negative variance, time going back, a sample off
/// the timeline: each rejected and counted, one STATUSTEXT per kind, the observer runs on the
/// gyros through them (the last good sample still ages out), and the process goes on.
#[test]
fn bad_dvl_samples_are_rejected_counted_and_announced_once() {
    let mut c = dvl_core(false);
    let now = Instant::now();
    let mut out = Vec::new();
    c.on_frame(&hdr(1), &att(0, 0.0, 0.0), now, &mut out);
    c.on_frame(&hdr(1), &att(100, 0.0, 0.0), now, &mut out);
    c.on_frame(&hdr(DVL_COMPID), &MavMessage::ODOMETRY(odo(100, [2.0, 0.0, 0.0], 100)), now, &mut out);
    c.on_frame(&hdr(1), &att(300, 0.0, 0.0), now, &mut out);
    out.clear();
    let mut frame = odo(300, [2.0, 0.0, 0.0], 100);
    frame.child_frame_id = MavFrame::MAV_FRAME_LOCAL_NED;
    let mut neg = odo(300, [2.0, 0.0, 0.0], 100);
    neg.velocity_covariance[6] = -1.0;
    let bad = [
        odo(300, [f32::NAN, 0.0, 0.0], 100),
        odo(300, [f32::NAN, 0.0, 0.0], 100),
        frame,
        neg,
        odo(50, [2.0, 0.0, 0.0], 100),
        odo(9_000_000, [2.0, 0.0, 0.0], 100),
    ];
    for b in bad {
        c.on_frame(&hdr(DVL_COMPID), &MavMessage::ODOMETRY(b), now, &mut out);
    }
    assert_eq!(c.stats().dvl.rejected, 6);
    assert_eq!(c.stats().rejected_samples, 6);
    let t = texts(&out);
    assert_eq!(t.len(), 5, "one per kind: {t:?}");
    assert!(t.iter().all(|s| s.starts_with("auvspeed: DVL sample rejected") && s.len() <= 50), "{t:?}");
    // the good sample of t = 100 ms is still used at 320 ms; at 700 ms it is too old
    c.on_frame(&hdr(1), &att(320, 0.0, 0.0), now, &mut out);
    assert_eq!(c.last_control().unwrap().sensing, Some(Sensing::Full));
    c.on_frame(&hdr(1), &att(700, 0.0, 0.0), now, &mut out);
    assert_eq!(c.last_control().unwrap().sensing, Some(Sensing::Gyros));
    assert_eq!(c.stats().control_steps, 5);
}

/// With the default SPD_VEL_SRC = 0 the DVL's messages are counted but change nothing, and say
/// nothing; ODOMETRY from another component is not the DVL.
#[test]
fn the_dvl_is_ignored_unless_it_is_the_velocity_source() {
    let cfg = CoreConfig { sysid: Some(1), strategy: StrategyKind::Pid, output: OutputMode::Thrust, lockstep: false };
    let mut c = Core::new(cfg, params::defaults(), Box::new(PassThrough::default())).unwrap();
    let now = Instant::now();
    let mut out = Vec::new();
    c.on_frame(&hdr(DVL_COMPID), &MavMessage::ODOMETRY(odo(0, [f32::NAN, 0.0, 0.0], 100)), now, &mut out);
    c.on_frame(&hdr(DVL_COMPID), &MavMessage::ODOMETRY(odo(10, [1.0, 0.0, 0.0], -1)), now, &mut out);
    assert!(texts(&out).is_empty());
    c.on_frame(&hdr(1), &att(0, 0.0, 0.0), now, &mut out);
    c.on_frame(
        &hdr(1),
        &MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA { time_boot_ms: 0, vx: 2.0, ..Default::default() }),
        now,
        &mut out,
    );
    c.on_frame(&hdr(1), &att(20, 0.0, 0.0), now, &mut out);
    assert_eq!(c.last_control().unwrap().sensing, Some(Sensing::Full));
    assert!((c.last_control().unwrap().x_hat[0] - 2.0).abs() < 1e-6);
    let before = c.stats().ignored_foreign;
    c.on_frame(&hdr(191), &MavMessage::ODOMETRY(odo(30, [1.0, 0.0, 0.0], 100)), now, &mut out);
    assert_eq!(c.stats().ignored_foreign, before + 1);
    assert_eq!(c.stats().dvl.samples, 0);
}

fn water(t_ms: u64, v: [f32; 3], quality: i8) -> MavMessage {
    let mut o = odo(t_ms, v, quality);
    o.estimator_type = MavEstimatorType::MAV_ESTIMATOR_TYPE_NAIVE;
    MavMessage::ODOMETRY(o)
}

/// Bottom lock lost, a water-track sample and a current estimate: the step runs with C = I on the
/// water track plus the current (0.3 m/s north at heading 0: +0.3 in surge); without the current,
/// with `SPD_DVL_WT` 0, or once the water track says invalid, on the gyros. While locked the
/// water track is not used.
#[test]
fn the_water_track_plus_the_current_stands_in_for_a_lost_bottom_track() {
    let mut c = dvl_core(false);
    let now = Instant::now();
    let mut out = Vec::new();
    let known = crate::observer::current::CurrentEstimate::from_ned([0.3, 0.0, 0.0], [0.0; 3], 0.0);
    c.on_frame(&hdr(1), &att(0, 0.0, 0.0), now, &mut out);
    c.on_frame(&hdr(DVL_COMPID), &MavMessage::ODOMETRY(odo(0, [2.0, 0.1, 0.0], 100)), now, &mut out);
    c.on_frame(&hdr(DVL_COMPID), &water(0, [1.0, 0.0, 0.0], 100), now, &mut out);
    c.current = Some(known);
    c.on_frame(&hdr(1), &att(20, 0.0, 0.0), now, &mut out);
    assert!((c.last_control().unwrap().x_hat[0] - 2.0).abs() < 1e-6, "locked: the bottom track");
    c.on_frame(&hdr(1), &att(200, 0.0, 0.0), now, &mut out);
    c.on_frame(&hdr(DVL_COMPID), &MavMessage::ODOMETRY(odo(200, [f32::NAN; 3], -1)), now, &mut out);
    c.on_frame(&hdr(DVL_COMPID), &water(200, [1.7, 0.1, 0.0], 100), now, &mut out);
    c.current = Some(known);
    c.on_frame(&hdr(1), &att(220, 0.0, 0.0), now, &mut out);
    let s = c.last_control().unwrap();
    assert_eq!(s.sensing, Some(Sensing::Full));
    assert!((s.x_hat[0] - 2.0).abs() < 1e-6 && (s.x_hat[1] - 0.1).abs() < 1e-6, "{:?}", s.x_hat);
    assert_eq!(c.stats().dvl.steps_water, 1);
    // no current estimate: the water track alone would read the current as a velocity error
    c.current = None;
    c.on_frame(&hdr(1), &att(240, 0.0, 0.0), now, &mut out);
    assert_eq!(c.last_control().unwrap().sensing, Some(Sensing::Gyros));
    c.params.set("SPD_DVL_WT", 0.0).unwrap();
    c.current = Some(known);
    c.on_frame(&hdr(1), &att(260, 0.0, 0.0), now, &mut out);
    assert_eq!(c.last_control().unwrap().sensing, Some(Sensing::Gyros));
    c.params.set("SPD_DVL_WT", 1.0).unwrap();
    c.on_frame(&hdr(1), &att(400, 0.0, 0.0), now, &mut out);
    c.on_frame(&hdr(DVL_COMPID), &water(400, [f32::NAN; 3], -1), now, &mut out);
    c.current = Some(known);
    c.on_frame(&hdr(1), &att(420, 0.0, 0.0), now, &mut out);
    assert_eq!(c.last_control().unwrap().sensing, Some(Sensing::Gyros), "the water track said invalid");
    let d = c.stats().dvl;
    assert_eq!((d.water_samples, d.water_invalid, d.water_rejected, d.samples), (2, 1, 0, 1));
}

/// A water-track sample with NaN, a wrong frame, a negative variance, or its time going back is
/// rejected and counted apart from the bottom track, one STATUSTEXT per kind.
#[test]
fn bad_water_track_samples_are_rejected_counted_and_announced_once() {
    let mut c = dvl_core(false);
    let now = Instant::now();
    let mut out = Vec::new();
    c.on_frame(&hdr(1), &att(0, 0.0, 0.0), now, &mut out);
    c.on_frame(&hdr(1), &att(100, 0.0, 0.0), now, &mut out);
    c.on_frame(&hdr(DVL_COMPID), &water(100, [1.0, 0.0, 0.0], 100), now, &mut out);
    c.on_frame(&hdr(1), &att(300, 0.0, 0.0), now, &mut out);
    out.clear();
    let with = |f: &dyn Fn(&mut ODOMETRY_DATA)| {
        let MavMessage::ODOMETRY(mut o) = water(300, [1.0, 0.0, 0.0], 100) else { unreachable!() };
        f(&mut o);
        MavMessage::ODOMETRY(o)
    };
    let bad = [
        water(300, [f32::NAN, 0.0, 0.0], 100),
        water(300, [0.0, f32::INFINITY, 0.0], 100),
        with(&|o| o.child_frame_id = MavFrame::MAV_FRAME_LOCAL_NED),
        with(&|o| o.velocity_covariance[11] = -1.0),
        water(50, [1.0, 0.0, 0.0], 100),
    ];
    for b in &bad {
        c.on_frame(&hdr(DVL_COMPID), b, now, &mut out);
    }
    let d = c.stats().dvl;
    assert_eq!((d.water_rejected, d.water_samples, d.rejected, d.samples), (5, 1, 0, 0));
    assert_eq!(c.stats().rejected_samples, 5);
    let t = texts(&out);
    assert_eq!(t.len(), 4, "one per kind: {t:?}");
    assert!(t.iter().all(|s| s.starts_with("auvspeed: DVL water track rejected") && s.len() <= 50), "{t:?}");
}

fn odo_us(t_us: u64, v: [f32; 3], quality: i8) -> MavMessage {
    let mut o = odo(0, v, quality);
    o.time_usec = t_us;
    MavMessage::ODOMETRY(o)
}

/// One ODOMETRY with `time_usec` = 2⁶⁴−1 before the first ATTITUDE, or one at +0.99 s (inside a
/// 1 s timeline tolerance), taken as the reference would have every later genuine sample rejected
/// as going back, for the whole run. The time gate rejects both (no clock yet; dated ahead of the
/// clock) and neither becomes the reference:
/// every genuine sample after them is used. Bottom and water track alike, lockstep or not.
#[test]
fn a_forward_dated_odometry_does_not_lock_the_dvl_out() {
    for lockstep in [false, true] {
        let mut c = dvl_core(lockstep);
        let now = Instant::now();
        let mut out = Vec::new();
        let mut forged_water = odo_us(u64::MAX, [2.0, 0.0, 0.0], 100);
        if let MavMessage::ODOMETRY(o) = &mut forged_water {
            o.estimator_type = MavEstimatorType::MAV_ESTIMATOR_TYPE_NAIVE;
        }
        c.on_frame(&hdr(DVL_COMPID), &odo_us(u64::MAX, [2.0, 0.0, 0.0], 100), now, &mut out);
        c.on_frame(&hdr(DVL_COMPID), &forged_water, now, &mut out);
        c.on_frame(&hdr(1), &att(0, 0.0, 0.0), now, &mut out);
        c.on_frame(&hdr(DVL_COMPID), &MavMessage::ODOMETRY(odo(990, [2.0, 0.0, 0.0], 100)), now, &mut out);
        c.on_frame(&hdr(DVL_COMPID), &water(990, [2.0, 0.0, 0.0], 100), now, &mut out);
        let d = c.stats().dvl;
        assert_eq!((d.rejected, d.water_rejected, d.samples, d.water_samples), (2, 2, 0, 0), "lockstep {lockstep}: {d:?}");
        // 2 s of genuine 50 Hz ticks with a 5 Hz DVL: every sample used
        for k in 1..=100u32 {
            let t = 20 * k;
            c.on_frame(&hdr(1), &att(t, 0.0, 0.0), now, &mut out);
            if t % 200 == 0 {
                c.on_frame(&hdr(DVL_COMPID), &MavMessage::ODOMETRY(odo(u64::from(t), [1.5, 0.0, 0.0], 100)), now, &mut out);
                c.on_frame(&hdr(DVL_COMPID), &water(u64::from(t), [1.4, 0.0, 0.0], 100), now, &mut out);
            }
        }
        let d = c.stats().dvl;
        assert_eq!((d.rejected, d.water_rejected, d.samples, d.water_samples), (2, 2, 10, 10), "lockstep {lockstep}: {d:?}");
        assert_eq!(c.last_control().unwrap().sensing, Some(Sensing::Full));
        let t = texts(&out);
        for want in [
            "auvspeed: DVL sample rejected: no vehicle clock",
            "auvspeed: DVL sample rejected: dated ahead",
            "auvspeed: DVL water track rejected: no clock",
            "auvspeed: DVL water track rejected: ahead",
        ] {
            assert!(t.iter().any(|s| s == want), "lockstep {lockstep}: {want} not in {t:?}");
        }
    }
}

/// A sample with the time of one already taken: the same in every field (a lockstep resend of a
/// tick whose answer was lost) it is ignored and counted as a repeat; with other values it is a
/// duplicate, rejected, so that it cannot replace the sample silently.
#[test]
fn a_repeated_sample_is_ignored_and_a_duplicate_time_rejected() {
    let mut c = dvl_core(false);
    let now = Instant::now();
    let mut out = Vec::new();
    c.on_frame(&hdr(1), &att(200, 0.0, 0.0), now, &mut out);
    c.on_frame(&hdr(DVL_COMPID), &MavMessage::ODOMETRY(odo(200, [2.0, 0.0, 0.0], 100)), now, &mut out);
    c.on_frame(&hdr(DVL_COMPID), &MavMessage::ODOMETRY(odo(200, [2.0, 0.0, 0.0], 100)), now, &mut out);
    c.on_frame(&hdr(DVL_COMPID), &MavMessage::ODOMETRY(odo(200, [9.0, 0.0, 0.0], 100)), now, &mut out);
    c.on_frame(&hdr(DVL_COMPID), &water(200, [1.0, 0.0, 0.0], 100), now, &mut out);
    c.on_frame(&hdr(DVL_COMPID), &water(200, [1.0, 0.0, 0.0], 100), now, &mut out);
    c.on_frame(&hdr(DVL_COMPID), &water(200, [5.0, 0.0, 0.0], 100), now, &mut out);
    let d = c.stats().dvl;
    assert_eq!((d.samples, d.repeats, d.rejected), (1, 1, 1), "{d:?}");
    assert_eq!((d.water_samples, d.water_repeats, d.water_rejected), (1, 1, 1), "{d:?}");
    c.on_frame(&hdr(1), &att(220, 0.0, 0.0), now, &mut out);
    assert!((c.last_control().unwrap().x_hat[0] - 2.0).abs() < 1e-6, "the first sample kept: {:?}", c.last_control());
    let t = texts(&out);
    assert!(t.contains(&"auvspeed: DVL sample rejected: duplicate time".to_string()), "{t:?}");
    assert!(t.contains(&"auvspeed: DVL water track rejected: duplicate".to_string()), "{t:?}");
}

/// MAVLink's quality: −1 failed, 0 unknown, 1..100 worst..best. `quality` 1 weighed like 100;
/// as ArduPilot (VISO_QUAL_MIN) and PX4 (EKF2_EV_QMIN) do, a minimum quality decides instead:
/// `SPD_DVL_QMIN` 0 (default, theirs too) takes every quality, 50 rejects 0..49.
#[test]
fn samples_below_the_minimum_quality_are_rejected() {
    let mut c = dvl_core(false);
    let now = Instant::now();
    let mut out = Vec::new();
    c.on_frame(&hdr(1), &att(0, 0.0, 0.0), now, &mut out);
    c.on_frame(&hdr(DVL_COMPID), &MavMessage::ODOMETRY(odo(0, [2.0, 0.0, 0.0], 1)), now, &mut out);
    assert_eq!(c.stats().dvl.samples, 1, "default: quality 1 taken");
    c.params.set("SPD_DVL_QMIN", 50.0).unwrap();
    for (k, q) in [0i8, 1, 49].into_iter().enumerate() {
        let t = 20 * (k as u32 + 1);
        c.on_frame(&hdr(1), &att(t, 0.0, 0.0), now, &mut out);
        c.on_frame(&hdr(DVL_COMPID), &MavMessage::ODOMETRY(odo(u64::from(t), [2.0, 0.0, 0.0], q)), now, &mut out);
        c.on_frame(&hdr(DVL_COMPID), &water(u64::from(t), [2.0, 0.0, 0.0], q), now, &mut out);
    }
    c.on_frame(&hdr(1), &att(100, 0.0, 0.0), now, &mut out);
    c.on_frame(&hdr(DVL_COMPID), &MavMessage::ODOMETRY(odo(100, [2.0, 0.0, 0.0], 50)), now, &mut out);
    c.on_frame(&hdr(DVL_COMPID), &MavMessage::ODOMETRY(odo(120, [f32::NAN; 3], -1)), now, &mut out);
    let d = c.stats().dvl;
    assert_eq!((d.samples, d.rejected, d.water_rejected, d.unlocked), (2, 3, 3, 1), "{d:?}");
    assert!(texts(&out).contains(&"auvspeed: DVL sample rejected: low quality".to_string()));
}

/// Finite absurd velocities (1 000 m/s, 1e30, f32::MAX) are refused as NaN is: taken, they would
/// reset the observer and throw the thrust off for seconds. Beyond the physical bound from
/// the vehicle file (3 × the top speed: 18 m/s for the NPS AUV) a sample is rejected, counted, and
/// a STATUSTEXT names the field.
#[test]
fn absurd_finite_velocities_are_rejected_naming_the_field() {
    let vf = vehicle_file::VehicleFile::load(std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/params/vehicles/nps_auv.toml")))
        .unwrap();
    let model = crate::model::ObserverModel::from_vehicle(&vf).unwrap();
    let top = top_speed_mps(&vf, model.dimensional().x_uu).unwrap();
    assert!((top - 6.0).abs() < 0.05, "the NPS AUV at 2000 N: {top} m/s");
    let bound = physical_bound_mps(&vf, model.dimensional().x_uu);
    assert!((bound - 3.0 * top).abs() < 1e-9);
    let mut c = dvl_core(false).with_velocity_bound(bound);
    let now = Instant::now();
    let mut out = Vec::new();
    c.on_frame(&hdr(1), &att(0, 0.0, 0.0), now, &mut out);
    c.on_frame(&hdr(DVL_COMPID), &MavMessage::ODOMETRY(odo(0, [2.0, 0.0, 0.0], 100)), now, &mut out);
    let absurd = [[1000.0, 0.0, 0.0], [1e30, 0.0, 0.0], [f32::MAX, 0.0, 0.0], [2.0, -1000.0, 0.0], [2.0, 0.0, f32::MIN], [19.0, 0.0, 0.0]];
    for (k, v) in absurd.into_iter().enumerate() {
        let t = 20 * (k as u32 + 1);
        c.on_frame(&hdr(1), &att(t, 0.0, 0.0), now, &mut out);
        c.on_frame(&hdr(DVL_COMPID), &MavMessage::ODOMETRY(odo(u64::from(t), v, 100)), now, &mut out);
        c.on_frame(&hdr(DVL_COMPID), &water(u64::from(t), v, 100), now, &mut out);
        assert!((c.last_control().unwrap().x_hat[0] - 2.0).abs() < 1e-6, "{v:?}: the estimate kept");
    }
    let d = c.stats().dvl;
    assert_eq!((d.samples, d.rejected, d.water_rejected), (1, 6, 6), "{d:?}");
    // a top speed of its own is still taken
    c.on_frame(&hdr(1), &att(140, 0.0, 0.0), now, &mut out);
    c.on_frame(&hdr(DVL_COMPID), &MavMessage::ODOMETRY(odo(140, [6.0, 0.5, -0.5], 100)), now, &mut out);
    assert_eq!(c.stats().dvl.samples, 2);
    let t = texts(&out);
    assert_eq!(
        t,
        vec!["auvspeed: DVL sample rejected: vx beyond bound".to_string(), "auvspeed: DVL water track rejected: vx bound".to_string()],
        "one per kind, naming the first field"
    );
    assert!(t.iter().all(|s| s.len() <= 50));
}

/// The DVL seeds of the `companion_frames` fuzz target (`fuzz/seeds_dvl.py`) are frames this path
/// takes: every ODOMETRY decodes and is accepted (locked, then lock lost, then the water track),
/// none is rejected, so the fuzzer starts from inputs that reach the DVL code.
#[test]
fn the_fuzz_seeds_of_the_dvl_path_are_accepted_frames() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/corpus/companion_frames");
    let mut seen = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let data = std::fs::read(entry.unwrap().path()).unwrap();
        if data.len() < 2 || data[0] >> 2 & 3 != 3 {
            continue;
        }
        seen += 1;
        let mut c = dvl_core(data[0] & 0x10 != 0);
        c.params.set("SPD_DVL_WT", 1.0).unwrap();
        let (now, mut out) = (Instant::now(), Vec::new());
        let mut rest = &data[1..];
        while let [_tag, len, r @ ..] = rest {
            let (bytes, r) = r.split_at(usize::from(*len).min(r.len()));
            rest = r;
            let mut reader = mavlink::MavlinkReader::new(bytes);
            let (h, m) = reader.read_any_message::<MavMessage>().expect("a whole, CRC-valid frame per record");
            c.on_frame(&h, &m, now, &mut out);
        }
        let d = c.stats().dvl;
        assert!(d.samples >= 10 && d.unlocked >= 4 && d.rejected == 0, "{d:?}");
        assert_eq!(d.water_rejected, 0, "{d:?}");
    }
    assert!(seen >= 3, "the seeds of fuzz/seeds_dvl.py are in {}", dir.display());
}
