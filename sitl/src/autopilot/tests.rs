//! Autopilot unit tests on synthetic measurements (no plant dynamics: the sequencer, the speed
//! authority and the sign conventions are checked directly).

use super::*;
use crate::mission::{CMD_DO_CHANGE_SPEED, CMD_NAV_WAYPOINT, FRAME_GLOBAL, FRAME_GLOBAL_RELATIVE_ALT, FRAME_MISSION, deg_to_e7};
use vehicle_file::VehicleFile;

const HOME: Home = Home { lat_deg: 36.8, lon_deg: -121.9 };
const DT: f64 = 0.02;
const DT_US: u64 = 20_000;

fn plant() -> Plant {
    let path = std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../params/vehicles/nps_auv.toml"));
    Plant::new(&VehicleFile::load(path).expect("vehicle file")).expect("plant")
}

fn ap() -> Autopilot {
    Autopilot::new(HOME, &plant())
}

fn wp(seq: u16, n: f64, e: f64, depth: f64) -> MissionItem {
    let (lat, lon) = HOME.to_lat_lon(n, e);
    MissionItem {
        seq,
        frame: if seq == 0 { FRAME_GLOBAL } else { FRAME_GLOBAL_RELATIVE_ALT },
        command: CMD_NAV_WAYPOINT,
        current: false,
        autocontinue: true,
        param1: 0.0,
        param2: 0.0,
        param3: 0.0,
        param4: f32::NAN,
        x: deg_to_e7(lat).expect("lat"),
        y: deg_to_e7(lon).expect("lon"),
        z: -(depth as f32),
    }
}

fn speed(seq: u16, mps: f32) -> MissionItem {
    MissionItem {
        seq,
        frame: FRAME_MISSION,
        command: CMD_DO_CHANGE_SPEED,
        param1: 1.0,
        param2: mps,
        param3: -1.0,
        param4: 0.0,
        x: 0,
        y: 0,
        z: f32::NAN,
        ..wp(seq, 0.0, 0.0, 0.0)
    }
}

/// At (n, e, depth) heading `yaw`, moving at 2 m/s along the heading.
fn at(n: f64, e: f64, depth: f64, yaw: f64) -> Measurements {
    Measurements {
        north_m: n,
        east_m: e,
        depth_m: depth,
        yaw_rad: yaw,
        vel_north_mps: 2.0 * yaw.cos(),
        vel_east_mps: 2.0 * yaw.sin(),
        ..Measurements::default()
    }
}

fn armed_in_mission(items: Vec<MissionItem>) -> Autopilot {
    let mut a = ap();
    a.set_mission(items);
    a.set_mode(Mode::Mission).expect("mission mode");
    a.arm(true).expect("arm");
    a
}

#[test]
fn mission_mode_needs_a_mission_and_disarmed_means_idle() {
    let mut a = ap();
    assert_eq!(a.mission_state(), MissionState::NoMission);
    assert!(matches!(a.set_mode(Mode::Mission), Err(CommandError::Denied(_))));
    a.set_mission(vec![wp(0, 0.0, 0.0, 0.0)]);
    assert!(a.set_mode(Mode::Mission).is_err(), "home alone is no mission");
    a.set_mission(vec![wp(0, 0.0, 0.0, 0.0), wp(1, 100.0, 0.0, 10.0)]);
    assert_eq!(a.mission_state(), MissionState::NotStarted);
    a.set_mode(Mode::Mission).expect("mission");
    assert_eq!(a.current_seq(), 1);
    let mut ev = Vec::new();
    let cmd = a.update(&at(0.0, 0.0, 0.0, 0.0), 0, DT, &mut ev);
    assert_eq!(cmd, ActuatorCmd::default(), "disarmed: fins centred, zero thrust");
    assert_eq!(a.last_thrust_n(), 0.0);
    assert!(ev.contains(&Event::CurrentItem(1)));
    a.arm(true).expect("arm");
    assert_eq!(a.mission_state(), MissionState::Active);
    let cmd = a.update(&at(0.0, 0.0, 0.0, 0.0), DT_US, DT, &mut ev);
    assert!(cmd.n_rpm > 0.0 && a.last_thrust_n() > 0.0);
    // MANUAL while armed: idle too
    a.set_mode(Mode::Manual).expect("manual");
    assert_eq!(a.mission_state(), MissionState::Paused);
    assert_eq!(a.update(&at(0.0, 0.0, 0.0, 0.0), 2 * DT_US, DT, &mut ev), ActuatorCmd::default());
    assert!(a.set_current(5).is_err());
    assert!(a.set_cruise_speed(f64::NAN).is_err() && a.set_cruise_speed(50.0).is_err());
    a.set_cruise_speed(1.8).expect("speed");
    a.set_cruise_speed(-1.0).expect("no change");
    assert_eq!(a.cruise_speed_mps(), 1.8);
}

#[test]
fn sequencer_reaches_items_executes_do_items_and_completes_into_hold() {
    let items = vec![wp(0, 0.0, 0.0, 0.0), wp(1, 100.0, 0.0, 20.0), speed(2, 2.3), wp(3, 100.0, 150.0, 20.0), wp(4, 0.0, 150.0, 0.0)];
    let mut a = armed_in_mission(items);
    let mut ev = Vec::new();
    let mut t = 0;
    let mut step = |a: &mut Autopilot, m: Measurements, ev: &mut Vec<Event>| {
        t += DT_US;
        a.update(&m, t, DT, ev)
    };
    step(&mut a, at(0.0, 0.0, 0.0, 0.0), &mut ev);
    assert_eq!(ev, vec![Event::CurrentItem(1)]);
    ev.clear();
    // 30 m short of item 1: not yet (radius 20 m)
    step(&mut a, at(70.0, 0.0, 20.0, 0.0), &mut ev);
    assert!(ev.is_empty(), "{ev:?}");
    // within the radius but 15 m short in depth: intermediate items are accepted horizontally;
    // the DO item executes at once
    step(&mut a, at(85.0, 0.0, 5.0, 0.0), &mut ev);
    assert_eq!(ev, vec![Event::ItemReached(1), Event::CurrentItem(2), Event::ItemReached(2), Event::CurrentItem(3)]);
    assert_eq!(a.cruise_speed_mps(), f64::from(2.3f32));
    assert_eq!(a.current_seq(), 3);
    ev.clear();
    // overshooting the end of the leg (passed, outside the radius) also counts: no circling
    step(&mut a, at(130.0, 160.0, 20.0, std::f64::consts::FRAC_PI_2), &mut ev);
    assert_eq!(ev, vec![Event::ItemReached(3), Event::CurrentItem(4)]);
    ev.clear();
    // the last item is at the surface: horizontally there, 10 m deep → not reached, fly on
    step(&mut a, at(5.0, 150.0, 10.0, std::f64::consts::PI), &mut ev);
    assert!(ev.is_empty(), "{ev:?}");
    assert_eq!(a.mission_state(), MissionState::Active);
    let g = *a.guidance();
    assert_eq!(g.depth_cmd_m, 0.0);
    // passed the end, within the depth tolerance → complete, then HOLD on the last leg's course
    step(&mut a, at(-20.0, 150.0, 1.5, std::f64::consts::PI), &mut ev);
    assert_eq!(ev[..3], [Event::ItemReached(4), Event::MissionComplete, ev[2].clone()]);
    assert!(matches!(&ev[2], Event::Status { text, .. } if text.contains("mission complete")), "{ev:?}");
    assert_eq!(a.mission_state(), MissionState::Complete);
    assert_eq!(a.mode(), Mode::Hold);
    let g = *a.guidance();
    assert!((g.heading_cmd_rad.abs() - std::f64::consts::PI).abs() < 1e-6, "{g:?}");
    assert_eq!(g.depth_cmd_m, 0.0);
    ev.clear();
    // MISSION again restarts at 1
    a.set_mode(Mode::Mission).expect("restart");
    assert_eq!(a.current_seq(), 1);
    assert_eq!(a.mission_state(), MissionState::Active);
}

#[test]
fn item_param2_overrides_the_acceptance_radius() {
    let mut far = wp(1, 100.0, 0.0, 0.0);
    far.param2 = 50.0;
    let mut a = armed_in_mission(vec![wp(0, 0.0, 0.0, 0.0), far, wp(2, 200.0, 0.0, 0.0)]);
    let mut ev = Vec::new();
    a.update(&at(0.0, 0.0, 0.0, 0.0), DT_US, DT, &mut ev);
    a.update(&at(55.0, 0.0, 0.0, 0.0), 2 * DT_US, DT, &mut ev);
    assert!(ev.contains(&Event::ItemReached(1)), "{ev:?}");
}

#[test]
fn set_current_and_clear() {
    let mut a = armed_in_mission(vec![wp(0, 0.0, 0.0, 0.0), wp(1, 100.0, 0.0, 0.0), wp(2, 100.0, 100.0, 0.0)]);
    let mut ev = Vec::new();
    a.set_current(2).expect("set current");
    a.update(&at(0.0, 0.0, 0.0, 0.0), DT_US, DT, &mut ev);
    assert!(ev.contains(&Event::CurrentItem(2)));
    // the leg starts at item 1 (PX4): at (0, 0) the vehicle is 100 m right (south) of the eastward
    // leg 1→2 → LOS steers left of east, towards the leg
    let g = *a.guidance();
    assert!((g.cross_track_m - 100.0).abs() < 0.1, "{g:?}");
    assert!(g.heading_cmd_rad > 0.0 && g.heading_cmd_rad < std::f64::consts::FRAC_PI_2, "{g:?}");
    a.clear_mission();
    assert_eq!((a.mode(), a.mission_state(), a.current_seq()), (Mode::Hold, MissionState::NoMission, 0));
}

#[test]
fn sign_conventions_rudder_port_positive_stern_plane_dive_positive() {
    // target due east, vehicle heading north: must turn to starboard → negative rudder
    let mut a = armed_in_mission(vec![wp(0, 0.0, 0.0, 0.0), wp(1, 0.0, 500.0, 0.0)]);
    let mut ev = Vec::new();
    let cmd = a.update(&at(0.0, 0.0, 0.0, 0.0), DT_US, DT, &mut ev);
    assert!(cmd.delta_r_rad < 0.0, "{cmd:?}");
    assert!((cmd.delta_r_rad + plant().max_fin_rad()).abs() < 1e-12, "90° error saturates");
    // target west → positive rudder
    let mut a = armed_in_mission(vec![wp(0, 0.0, 0.0, 0.0), wp(1, 0.0, -500.0, 0.0)]);
    assert!(a.update(&at(0.0, 0.0, 0.0, 0.0), DT_US, DT, &mut ev).delta_r_rad > 0.0);
    // target 100 m deeper ahead: pitch command at −25° (nose down) and a positive stern plane
    let mut a = armed_in_mission(vec![wp(0, 0.0, 0.0, 0.0), wp(1, 500.0, 0.0, 100.0)]);
    let cmd = a.update(&at(0.0, 0.0, 0.0, 0.0), DT_US, DT, &mut ev);
    assert!((a.guidance().pitch_cmd_rad + 25f64.to_radians()).abs() < 1e-12, "{:?}", a.guidance());
    assert!(cmd.delta_s_rad > 0.0, "{cmd:?}");
    // too deep: nose up, negative stern plane
    let mut a = armed_in_mission(vec![wp(0, 0.0, 0.0, 0.0), wp(1, 500.0, 0.0, 10.0)]);
    let cmd = a.update(&at(0.0, 0.0, 60.0, 0.0), DT_US, DT, &mut ev);
    assert!(a.guidance().pitch_cmd_rad > 0.0 && cmd.delta_s_rad < 0.0, "{cmd:?}");
}

#[test]
fn hold_captures_heading_and_depth() {
    let mut a = ap();
    a.arm(true).expect("arm");
    a.set_mode(Mode::Hold).expect("hold");
    let mut ev = Vec::new();
    a.update(&at(10.0, 20.0, 42.0, 0.7), DT_US, DT, &mut ev);
    let g = *a.guidance();
    assert_eq!((g.heading_cmd_rad, g.depth_cmd_m, g.speed_cmd_mps), (0.7, 42.0, 2.0));
    // it stays captured
    a.update(&at(30.0, 20.0, 45.0, 0.9), 2 * DT_US, DT, &mut ev);
    assert_eq!(a.guidance().heading_cmd_rad, 0.7);
    assert_eq!(a.speed_source(), SpeedSource::Cruise);
}

#[test]
fn stale_companion_setpoints_fall_back_and_resume_on_simulated_time() {
    let mut a = armed_in_mission(vec![wp(0, 0.0, 0.0, 0.0), wp(1, 1000.0, 0.0, 0.0)]);
    let mut ev = Vec::new();
    let m = at(0.0, 0.0, 0.0, 0.0);
    // 3 s of companion thrust at 50 Hz: companion authority at once, thrust as commanded (and clamped);
    // "live" told once, when the stream has held for 2 s
    let mut t = 0;
    for k in 0..150 {
        t = k * DT_US;
        a.companion_setpoint(SpeedSetpoint::ThrustN(if k < 149 { 300.0 } else { 5000.0 }), t);
        a.update(&m, t, DT, &mut ev);
        assert_eq!(a.speed_source(), SpeedSource::Companion);
        let told = ev.iter().filter(|e| matches!(e, Event::Status { text, .. } if text.contains("live"))).count();
        assert_eq!(told, usize::from(t >= 2_000_000), "at {t} µs: {ev:?}");
    }
    let max = plant().max_thrust_n();
    assert!((max - 2000.0).abs() < 1e-6 && a.last_thrust_n() == max, "clamped to the 2000 N bound: {}", a.last_thrust_n());
    let live: Vec<_> = ev.iter().filter(|e| matches!(e, Event::Status { .. })).collect();
    assert_eq!(live.len(), 1, "{ev:?}");
    ev.clear();
    a.companion_setpoint(SpeedSetpoint::ThrustN(300.0), t);
    a.update(&m, t, DT, &mut ev);
    let last_sp = t;
    // no more setpoints: still companion until SP_TIMEOUT_S (1 s) of simulated time has passed
    while t < last_sp + 1_000_000 {
        t += DT_US;
        a.update(&m, t, DT, &mut ev);
        assert_eq!(a.speed_source(), SpeedSource::Companion, "at {t}");
    }
    assert!(ev.is_empty(), "{ev:?}");
    t += DT_US;
    a.update(&m, t, DT, &mut ev);
    assert_eq!(a.speed_source(), SpeedSource::Cruise);
    assert_eq!(ev.len(), 1);
    assert!(matches!(&ev[0], Event::Status { severity: SEVERITY_WARNING, text } if text.contains("stale")), "{ev:?}");
    // bumpless: the first own thrust is close to the companion's 300 N, not a jump
    assert!((a.last_thrust_n() - 300.0).abs() < 50.0, "{}", a.last_thrust_n());
    assert_eq!(a.guidance().speed_cmd_mps, 2.0);
    ev.clear();
    // a speed setpoint resumes the stream: tracked by the own PID at that speed (told after 2 s of it)
    t += DT_US;
    a.companion_setpoint(SpeedSetpoint::SpeedMps(1.8), t);
    a.update(&m, t, DT, &mut ev);
    assert_eq!(a.speed_source(), SpeedSource::Companion);
    assert_eq!(a.guidance().speed_cmd_mps, 1.8);
    assert!(ev.is_empty(), "{ev:?}");
    let resumed = t;
    while t < resumed + 2_000_000 {
        t += DT_US;
        a.companion_setpoint(SpeedSetpoint::SpeedMps(1.8), t);
        a.update(&m, t, DT, &mut ev);
    }
    assert!(matches!(&ev[..], [Event::Status { text, .. }] if text.contains("live")), "{ev:?}");
    // non-finite setpoints are ignored
    a.companion_setpoint(SpeedSetpoint::ThrustN(f64::NAN), t);
    assert_eq!(a.last_companion_setpoint(), Some((SpeedSetpoint::SpeedMps(1.8), t)));
    // the timeout is a parameter
    a.params_mut().set("SP_TIMEOUT_S", 3.0).expect("param");
    ev.clear();
    let t0 = t;
    while t < t0 + 2_900_000 {
        t += DT_US;
        a.update(&m, t, DT, &mut ev);
    }
    assert_eq!(a.speed_source(), SpeedSource::Companion);
    // HOLD ignores the companion
    a.set_mode(Mode::Hold).expect("hold");
    a.companion_setpoint(SpeedSetpoint::ThrustN(100.0), t);
    a.update(&m, t, DT, &mut ev);
    assert_eq!(a.speed_source(), SpeedSource::Cruise);
}

#[test]
fn mavsdk_style_mission_without_home_flies_seq_0() {
    // MAVSDK uploads to a PX4-style vehicle without a home item: seq 0 is its first waypoint (frame 6).
    let mut first = wp(0, 200.0, 0.0, 10.0);
    first.frame = crate::mission::FRAME_GLOBAL_RELATIVE_ALT_INT;
    let items = vec![first, wp(1, 400.0, 0.0, 10.0)];
    assert_eq!(first_flown_seq(&items), 0);
    let a = armed_in_mission(items);
    assert_eq!(a.current_seq(), 0, "want the first MAVSDK waypoint (seq 0) targeted, got seq {}", a.current_seq());
    assert_eq!(a.mission_state(), MissionState::Active);
    // A WPL/ArduPilot-style mission keeps seq 0 as home.
    let wpl = vec![wp(0, 0.0, 0.0, 0.0), wp(1, 200.0, 0.0, 10.0)];
    assert_eq!(first_flown_seq(&wpl), 1);
    assert_eq!(armed_in_mission(wpl).current_seq(), 1);
    // A single MAVSDK waypoint is a flyable mission.
    let mut only = wp(0, 200.0, 0.0, 10.0);
    only.frame = crate::mission::FRAME_GLOBAL_RELATIVE_ALT;
    assert!(armed_in_mission(vec![only]).mission_state() == MissionState::Active);
}

#[test]
fn the_wall_clock_floor_raises_the_setpoint_timeout_and_zero_keeps_sp_timeout_s() {
    use crate::vehicle::{Pace, stream_timeout_floor_s};
    // --speedup 20 without lockstep: 1 s simulated would be 50 ms of wall time; the floor is 5 s
    assert_eq!(stream_timeout_floor_s(Pace::RealTime(20.0), false), 5.0);
    assert_eq!(stream_timeout_floor_s(Pace::RealTime(1.0), false), 0.25);
    assert_eq!(stream_timeout_floor_s(Pace::RealTime(20.0), true), 0.0, "lockstep: simulated time only");
    assert_eq!(stream_timeout_floor_s(Pace::Max, false), 0.0);
    for (floor, live_after_2s) in [(0.0, false), (5.0, true)] {
        let mut a = armed_in_mission(vec![wp(0, 0.0, 0.0, 0.0), wp(1, 1000.0, 0.0, 0.0)]);
        a.set_stream_timeout_floor_s(floor);
        assert_eq!(a.stream_timeout_s(), f64::max(1.0, floor));
        let mut ev = Vec::new();
        let m = at(0.0, 0.0, 0.0, 0.0);
        a.companion_setpoint(SpeedSetpoint::ThrustN(300.0), 0);
        a.update(&m, 0, DT, &mut ev);
        let mut t = 0;
        while t < 2_000_000 {
            t += DT_US;
            a.update(&m, t, DT, &mut ev);
        }
        assert_eq!(a.speed_source() == SpeedSource::Companion, live_after_2s, "floor {floor}");
    }
}
