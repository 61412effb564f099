use super::*;

const HOME: (f64, f64) = (36.6, -121.9);

fn params() -> PreviewParams {
    PreviewParams::from_set(&crate::params::defaults())
}

/// An item at `north_m`, `east_m` of HOME, `depth_m` deep.
fn item(seq: u16, north_m: f64, east_m: f64, depth_m: f32) -> MavMessage {
    let lat = HOME.0 + (north_m / 111_000.0);
    let lon = HOME.1 + east_m / (111_000.0 * HOME.0.to_radians().cos());
    MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
        seq,
        command: MavCmd::MAV_CMD_NAV_WAYPOINT,
        frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
        x: (lat * 1e7).round() as i32,
        y: (lon * 1e7).round() as i32,
        z: -depth_m,
        target_system: 1,
        target_component: 191,
        ..Default::default()
    })
}

fn home() -> MavMessage {
    MavMessage::HOME_POSITION(HOME_POSITION_DATA {
        latitude: (HOME.0 * 1e7) as i32,
        longitude: (HOME.1 * 1e7) as i32,
        ..Default::default()
    })
}

fn current(seq: u16, total: u16, mission_id: u32) -> MavMessage {
    MavMessage::MISSION_CURRENT(MISSION_CURRENT_DATA { seq, total, mission_id, ..Default::default() })
}

fn lpn(t_ms: u32, n: f32, e: f32, d: f32, v: [f32; 3]) -> MavMessage {
    MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA { time_boot_ms: t_ms, x: n, y: e, z: d, vx: v[0], vy: v[1], vz: v[2] })
}

/// The route north 200 m, then east 50 m, then south, at 170 m; downloaded at t = 0.
fn loaded() -> Preview {
    let mut p = Preview::new(params(), (1, 1));
    let mut out = Vec::new();
    let nav = Nav { u_mps: 2.5, yaw_rad: 0.0, current_ne_mps: None };
    assert!(p.tick(0, &nav, &mut out).is_empty());
    assert!(out.iter().any(|m| matches!(m, MavMessage::MISSION_REQUEST_LIST(_))));
    assert!(out.iter().any(|m| matches!(m, MavMessage::COMMAND_LONG(c) if c.command == MavCmd::MAV_CMD_REQUEST_MESSAGE)));
    p.on_message(&home(), 0, &mut out);
    let count = MavMessage::MISSION_COUNT(MISSION_COUNT_DATA { count: 4, opaque_id: 42, ..Default::default() });
    p.on_message(&count, 0, &mut out);
    for (seq, n, e) in [(0, 0.0, 0.0), (1, 200.0, 0.0), (2, 200.0, 50.0), (3, 0.0, 50.0)] {
        p.on_message(&item(seq, n, e, 170.0), 0, &mut out);
    }
    assert!(out.iter().any(|m| matches!(m, MavMessage::MISSION_ACK(a) if a.mavtype == MavMissionResult::MAV_MISSION_ACCEPTED)));
    assert_eq!(p.take_notices(), [(false, "preview on: 4 waypoints".to_string())]);
    p.on_message(&current(1, 3, 42), 0, &mut out);
    p
}

#[test]
fn a_turn_is_previewed_from_the_coast_down_distance() {
    let mut p = loaded();
    let mut out = Vec::new();
    let nav = Nav { u_mps: 2.5, yaw_rad: 0.0, current_ne_mps: None };
    // coast from 2.5 to 1.8 m/s: 102·ln(2.5/1.8) = 33.5 m, + 10 m margin, + 15 m radius = 58.5 m
    let reach = 15.0 + params().coast_distance_m(2.5);
    assert!((reach - 58.5).abs() < 0.1, "{reach}");
    for (t, north, want) in [(20, 100.0, false), (40, 140.0, false), (60, 142.0, true), (80, 180.0, true)] {
        p.on_message(&lpn(t, north, 0.0, 170.0, [2.5, 0.0, 0.0]), t, &mut out);
        let a = p.tick(t, &nav, &mut out);
        assert_eq!(a.yaw_rate_radps.is_some(), want, "at {north} m north: {a:?}");
        if let Some(r) = a.yaw_rate_radps {
            // a starboard turn (north → east): r > 0, u / R
            assert!((r - 2.5 / 12.9).abs() < 1e-3, "{r}");
        }
        assert_eq!(a.heave_mps, None);
    }
    // past the leg switch, pointing 80° off the new leg: the turn is still in progress
    p.on_message(&current(2, 3, 42), 100, &mut out);
    p.on_message(&lpn(100, 190.0, 2.0, 170.0, [2.0, 0.5, 0.0]), 100, &mut out);
    let a = p.tick(100, &Nav { u_mps: 2.0, yaw_rad: 0.2, current_ne_mps: None }, &mut out);
    assert!(a.yaw_rate_radps.is_some_and(|r| r > 0.0), "{a:?}");
    // pointing down the new leg (east), 40 m before its end and its 90° turn south: coast from
    // 1.8 m/s is 0 + 10 m margin, so nothing is ahead until 25 m from the waypoint
    p.on_message(&lpn(120, 200.0, 10.0, 170.0, [0.0, 1.8, 0.0]), 120, &mut out);
    let a = p.tick(120, &Nav { u_mps: 1.8, yaw_rad: std::f64::consts::FRAC_PI_2, current_ne_mps: None }, &mut out);
    assert_eq!((a.yaw_rate_radps, a.heave_mps), (None, None), "{a:?}");
    assert!(p.stats().ticks_turn >= 3);
}

#[test]
fn a_level_off_is_previewed_on_the_way_down() {
    let mut p = loaded();
    let mut out = Vec::new();
    let nav = Nav { u_mps: 2.5, yaw_rad: 0.0, current_ne_mps: None };
    // diving at 1 m/s (2.5 m/s total): depth covered while coasting 43.5 · 1/2.5 = 17.4 m, + 20 m
    for (t, depth, want) in [(20, 120.0, false), (40, 132.0, false), (60, 133.0, true), (80, 160.0, true)] {
        p.on_message(&lpn(t, 10.0, 0.0, depth, [2.29, 0.0, 1.0]), t, &mut out);
        let a = p.tick(t, &nav, &mut out);
        assert_eq!(a.heave_mps, if want { Some(LEVEL_OFF_HEAVE_MPS) } else { None }, "at {depth} m");
    }
    // once begun it holds while the level-off slows the descent, until within 1 m of the target
    p.on_message(&lpn(90, 10.0, 0.0, 166.0, [1.8, 0.0, 0.05]), 90, &mut out);
    assert_eq!(p.tick(90, &Nav { u_mps: 1.8, yaw_rad: 0.0, current_ne_mps: None }, &mut out).heave_mps, Some(LEVEL_OFF_HEAVE_MPS));
    p.on_message(&lpn(95, 10.0, 0.0, 169.5, [1.8, 0.0, 0.02]), 95, &mut out);
    assert_eq!(p.tick(95, &nav, &mut out).heave_mps, None, "levelled off");
    // climbing toward 170 m from below is a level-off too (heave < 0), level flight is not
    p.on_message(&lpn(100, 10.0, 0.0, 180.0, [2.29, 0.0, -1.0]), 100, &mut out);
    assert_eq!(p.tick(100, &nav, &mut out).heave_mps, Some(-LEVEL_OFF_HEAVE_MPS));
    p.on_message(&lpn(110, 10.0, 0.0, 169.5, [2.5, 0.0, 0.0]), 110, &mut out);
    assert_eq!(p.tick(110, &nav, &mut out).heave_mps, None);
    p.on_message(&lpn(120, 10.0, 0.0, 165.0, [2.5, 0.0, 0.05]), 120, &mut out);
    assert_eq!(p.tick(120, &nav, &mut out).heave_mps, None);
}

#[test]
fn nav_controller_output_is_used_and_a_nan_one_is_rejected_once() {
    let mut p = loaded();
    let mut out = Vec::new();
    let nav = Nav { u_mps: 2.5, yaw_rad: 0.0, current_ne_mps: None };
    p.on_message(&lpn(20, 100.0, 0.0, 170.0, [2.5, 0.0, 0.0]), 20, &mut out);
    // the autopilot says 50 m to go: the turn is within reach although LOCAL_POSITION_NED says 100
    let nco =
        |wp_dist, alt_error| MavMessage::NAV_CONTROLLER_OUTPUT(NAV_CONTROLLER_OUTPUT_DATA { wp_dist, alt_error, ..Default::default() });
    p.on_message(&nco(50, 0.0), 20, &mut out);
    assert!(p.tick(20, &nav, &mut out).yaw_rate_radps.is_some());
    for _ in 0..3 {
        p.on_message(&nco(50, f32::NAN), 40, &mut out);
    }
    assert_eq!(p.stats().nco_rejected, 3);
    assert_eq!(p.take_notices(), [(true, "NAV_CONTROLLER_OUTPUT.alt_error = NaN".to_string())]);
    // rejected: back to the route's own geometry (100 m: no turn demand yet)
    assert_eq!(p.tick(40, &nav, &mut out).yaw_rate_radps, None);
    p.on_message(&nco(50, 0.0), 60, &mut out);
    assert_eq!(p.take_notices(), [(false, "NAV_CONTROLLER_OUTPUT valid".to_string())]);
    assert!(p.tick(60, &nav, &mut out).yaw_rate_radps.is_some());
}

#[test]
fn a_download_that_times_out_is_said_once_and_retried() {
    let mut p = Preview::new(params(), (1, 1));
    let mut out = Vec::new();
    let nav = Nav { u_mps: 2.5, yaw_rad: 0.0, current_ne_mps: None };
    p.tick(0, &nav, &mut out);
    let lists = |out: &Vec<MavMessage>| out.iter().filter(|m| matches!(m, MavMessage::MISSION_REQUEST_LIST(_))).count();
    for t in (20..=3000).step_by(20) {
        assert!(p.tick(t, &nav, &mut out).is_empty());
    }
    assert_eq!(lists(&out), 3, "three tries of 1 s");
    assert_eq!(p.take_notices(), [(true, "preview off: timeout on MISSION_COUNT".to_string())]);
    out.clear();
    for t in (3020..12_980).step_by(20) {
        p.tick(t, &nav, &mut out);
    }
    assert_eq!(lists(&out), 0, "no retry before SPD_PV_RETRY");
    p.tick(13_000, &nav, &mut out);
    assert_eq!(lists(&out), 1);
    assert!(p.take_notices().is_empty(), "the same failure is not said again");
    assert_eq!(p.stats().download_failures, 1);
}

#[test]
fn a_mission_changed_in_flight_turns_the_preview_off_and_downloads_again() {
    let mut p = loaded();
    let mut out = Vec::new();
    let nav = Nav { u_mps: 2.5, yaw_rad: 0.0, current_ne_mps: None };
    p.on_message(&lpn(20, 180.0, 0.0, 170.0, [2.5, 0.0, 0.0]), 20, &mut out);
    assert!(!p.tick(20, &nav, &mut out).is_empty());
    out.clear();
    p.on_message(&current(1, 3, 43), 40, &mut out);
    assert!(matches!(out.as_slice(), [MavMessage::MISSION_REQUEST_LIST(_)]), "{out:?}");
    assert_eq!(p.take_notices(), [(true, "preview off: mission changed (new id)".to_string())]);
    assert!(p.tick(40, &nav, &mut out).is_empty(), "plain switching until the new mission is in");
    // a vehicle that answers with a count of 0 leaves the preview off
    let zero = MavMessage::MISSION_COUNT(MISSION_COUNT_DATA { count: 0, ..Default::default() });
    p.on_message(&zero, 60, &mut out);
    assert_eq!(p.take_notices(), [(true, "preview off: MISSION_COUNT 0".to_string())]);
    assert!(!p.active());
    // SPD_PV_RETRY later a valid mission is back: the preview resumes and says so
    out.clear();
    p.tick(10_060, &nav, &mut out);
    assert!(matches!(out.as_slice(), [MavMessage::MISSION_REQUEST_LIST(_)]), "{out:?}");
    let count = MavMessage::MISSION_COUNT(MISSION_COUNT_DATA { count: 3, opaque_id: 43, ..Default::default() });
    p.on_message(&count, 10_080, &mut out);
    for (seq, n, e) in [(0, 0.0, 0.0), (1, 200.0, 0.0), (2, 200.0, 80.0)] {
        p.on_message(&item(seq, n, e, 170.0), 10_100, &mut out);
    }
    assert_eq!(p.take_notices(), [(false, "preview on: 3 waypoints".to_string())]);
    p.on_message(&current(1, 2, 43), 10_120, &mut out);
    p.on_message(&lpn(10_120, 180.0, 0.0, 170.0, [2.5, 0.0, 0.0]), 10_120, &mut out);
    assert!(p.tick(10_120, &nav, &mut out).yaw_rate_radps.is_some(), "previewing the new mission's turn");
}

#[test]
fn the_turn_speed_comes_from_the_lateral_acceleration_and_the_legs_angle() {
    let p = params();
    let deg = |d: f64| d.to_radians();
    // 90° inside a 15 m acceptance circle: R = 15 m, u = sqrt(0.22 · 15) = 1.817 m/s
    let u90 = p.turn_speed_mps(deg(90.0), 15.0).unwrap();
    assert!((u90 - (0.22f64 * 15.0).sqrt()).abs() < 1e-9, "{u90}");
    // a gentle turn is flown faster than a sharp one; a reversal is held to the full-rudder radius
    // and to u_min
    let u30 = p.turn_speed_mps(deg(30.0), 15.0).unwrap();
    assert!(u30 > 3.0, "{u30}");
    assert_eq!(p.turn_speed_mps(deg(180.0), 15.0), Some(p.u_min_mps));
    assert!(p.turn_speed_mps(-deg(90.0), 15.0) == Some(u90), "the sign of the turn does not matter");
    let off = PreviewParams { turn_accel_mps2: 0.0, ..p };
    assert_eq!(off.turn_speed_mps(deg(90.0), 15.0), None);
}

#[test]
fn the_cap_is_the_coast_curve_and_a_following_current_lowers_it() {
    let p = params();
    // still water: u0 = u_end · e^((d − margin)/L)
    let u = p.coast_from_mps(1.8, 40.0, 0.0);
    assert!((u - 1.8 * ((40.0 - p.margin_m) / p.coast_m).exp()).abs() < 1e-6, "{u}");
    assert_eq!(p.coast_from_mps(1.8, 5.0, 0.0), 1.8, "within the margin: the turn's speed");
    // a current along the course carries the vehicle further while it slows: start slower
    let follow = p.coast_from_mps(1.8, 40.0, 0.5);
    let head = p.coast_from_mps(1.8, 40.0, -0.5);
    assert!(follow < u && u < head, "{follow} {u} {head}");
    // the distance covered from `follow` is the 30 m of the test
    let l = p.coast_m;
    let s = l * (follow / 1.8).ln() + 0.5 * l * (1.0 / 1.8 - 1.0 / follow);
    assert!((s - 30.0).abs() < 1e-6, "{s}");
    assert!(p.coast_from_mps(1.8, 1000.0, 0.0).is_infinite(), "far away: no cap");
}

#[test]
fn the_envelope_caps_before_and_in_the_turn_and_lets_go_after_it() {
    let mut p = loaded();
    let mut out = Vec::new();
    let nav = Nav { u_mps: 2.5, yaw_rad: 0.0, current_ne_mps: None };
    let u_turn = params().turn_speed_mps(std::f64::consts::FRAC_PI_2, 15.0).unwrap();
    // 60 m before the turn (75 from the waypoint): above u_max, no effect; at the turn: the turn's speed
    let mut caps = Vec::new();
    for (t, north) in [(20, 125.0), (40, 160.0), (60, 185.0)] {
        p.on_message(&lpn(t, north, 0.0, 170.0, [2.5, 0.0, 0.0]), t, &mut out);
        caps.push(p.tick(t, &nav, &mut out).u_cap_mps.unwrap());
    }
    assert!(caps[0] > 2.5 && caps[1] < caps[0] && (caps[2] - u_turn).abs() < 1e-9, "{caps:?}");
    // past the leg switch, 80° off the new leg: the turn's speed
    p.on_message(&current(2, 3, 42), 100, &mut out);
    p.on_message(&lpn(100, 190.0, 2.0, 170.0, [2.0, 0.5, 0.0]), 100, &mut out);
    let a = p.tick(100, &Nav { u_mps: 2.0, yaw_rad: 0.2, current_ne_mps: None }, &mut out);
    assert_eq!(a.u_cap_mps, Some(u_turn));
    // down the new leg: the next turn (south, 40 m on) is what caps now, from the coast curve
    p.on_message(&lpn(120, 200.0, 10.0, 170.0, [0.0, 1.8, 0.0]), 120, &mut out);
    let a = p.tick(120, &Nav { u_mps: 1.8, yaw_rad: std::f64::consts::FRAC_PI_2, current_ne_mps: None }, &mut out);
    let want = params().coast_from_mps(u_turn, 40.0 - 15.0, 0.0);
    assert!((a.u_cap_mps.unwrap() - want).abs() < 0.05, "{a:?} {want}");
}

#[test]
fn nothing_is_ahead_once_the_mission_is_complete_or_paused() {
    let mut p = loaded();
    let mut out = Vec::new();
    let nav = Nav { u_mps: 2.0, yaw_rad: std::f64::consts::PI, current_ne_mps: None };
    // past the last waypoint, pointing away from it: a "turn in progress" while the mission runs
    p.on_message(&current(3, 3, 42), 100, &mut out);
    p.on_message(&lpn(100, -10.0, 50.0, 0.0, [-2.0, 0.0, 0.0]), 100, &mut out);
    assert!(p.tick(100, &nav, &mut out).yaw_rate_radps.is_some());
    for state in [MissionState::MISSION_STATE_COMPLETE, MissionState::MISSION_STATE_PAUSED] {
        let done = MavMessage::MISSION_CURRENT(MISSION_CURRENT_DATA {
            seq: 3,
            total: 3,
            mission_id: 42,
            mission_state: state,
            ..Default::default()
        });
        p.on_message(&done, 110, &mut out);
        assert!(p.tick(110, &nav, &mut out).is_empty(), "{state:?}");
    }
    // active again (or an autopilot that does not fill the field): previewed
    p.on_message(&current(3, 3, 42), 120, &mut out);
    assert!(!p.tick(120, &nav, &mut out).is_empty());
}

#[test]
fn the_crab_floor_holds_the_crab_angle_in_a_cross_current() {
    let p = PreviewParams { crab_max_rad: 15f64.to_radians(), ..params() };
    // 0.5 m/s across: u ≥ 0.5 / sin 15° = 1.932 m/s, above the 90° turn's 1.817
    let u = p.crab_floor_mps(0.5).unwrap();
    assert!((u - 0.5 / 15f64.to_radians().sin()).abs() < 1e-9, "{u}");
    assert_eq!(p.crab_floor_mps(-0.5), Some(u), "either side of the leg");
    assert_eq!(p.crab_floor_mps(0.0), None, "no current across: no floor");
    assert_eq!(p.crab_floor_mps(f64::NAN), None, "no usable estimate: no floor");
    let off = PreviewParams { crab_max_rad: 0.0, ..p };
    assert_eq!(off.crab_floor_mps(0.5), None, "SPD_PV_CRAB 0: off");
    // the cross component is to the right of the course
    assert!((super::cross(Some([0.0, 0.5]), 0.0) - 0.5).abs() < 1e-12, "east current, northbound leg");
    assert!((super::cross(Some([0.5, 0.0]), std::f64::consts::FRAC_PI_2) + 0.5).abs() < 1e-12);
    assert_eq!(super::cross(None, 0.3), 0.0);
}

#[test]
fn the_floor_comes_near_and_in_a_turn_off_a_leg_with_a_current_across_it() {
    let mut p = loaded();
    let mut out = Vec::new();
    // 0.5 m/s towards the west: across the northbound leg, along the eastbound one
    let west = Some([0.0, -0.5]);
    let nav = Nav { u_mps: 2.5, yaw_rad: 0.0, current_ne_mps: west };
    let floor = 0.5 / params().crab_max_rad.sin();
    let mut floors = Vec::new();
    for (t, north) in [(20, 125.0), (60, 185.0)] {
        p.on_message(&lpn(t, north, 0.0, 170.0, [2.5, 0.0, 0.0]), t, &mut out);
        let a = p.tick(t, &nav, &mut out);
        assert!(a.u_cap_mps.is_some_and(|c| c >= floor - 1e-12), "the cap never below the floor: {a:?}");
        floors.push(a.u_floor_mps);
    }
    assert_eq!(floors[0], None, "60 m before the turn, beyond the coast-down distance");
    assert!(floors[1].is_some_and(|f| (f - floor).abs() < 1e-9), "{floors:?}");
    // the turn in progress, 66° off the new leg: the leg it came off has the current across it
    p.on_message(&current(2, 3, 42), 100, &mut out);
    p.on_message(&lpn(100, 190.0, 2.0, 170.0, [2.0, 0.5, 0.0]), 100, &mut out);
    let a = p.tick(100, &Nav { u_mps: 2.0, yaw_rad: 0.2, current_ne_mps: west }, &mut out);
    assert!(a.u_floor_mps.is_some_and(|f| (f - floor).abs() < 1e-9), "{a:?}");
    assert_eq!(a.u_cap_mps, a.u_floor_mps, "the floor wins over the turn's speed");
    // without a current estimate there is no floor
    let a = p.tick(100, &Nav { u_mps: 2.0, yaw_rad: 0.2, current_ne_mps: None }, &mut out);
    assert_eq!(a.u_floor_mps, None);
}

#[test]
fn a_mission_current_total_of_0_is_no_count_not_a_changed_mission() {
    // total 0 ("not supported") read as a 1-item mission would start a download per MISSION_CURRENT
    let mut p = loaded();
    let mut out = Vec::new();
    let nav = Nav { u_mps: 2.5, yaw_rad: 0.0, current_ne_mps: None };
    for t in (20..200_000).step_by(20) {
        if t % 1000 == 0 {
            p.on_message(&current(1, 0, 0), t, &mut out);
            p.on_message(&current(1, 0, 42), t, &mut out);
        }
        p.tick(t, &nav, &mut out);
    }
    assert!(!out.iter().any(|m| matches!(m, MavMessage::MISSION_REQUEST_LIST(_))), "no download again");
    assert!(p.take_notices().is_empty());
    assert!(p.active());
    assert_eq!(p.stats().downloads, 1);
    // the id still tells a change; UINT16_MAX still says no mission
    p.on_message(&current(1, 0, 43), 200_000, &mut out);
    assert_eq!(p.take_notices(), [(true, "preview off: mission changed (new id)".to_string())]);
}

#[test]
fn a_mavsdk_mission_with_nan_params_is_previewed() {
    // DO_CHANGE_SPEED with NaN param3/param4 (MAVSDK) must not turn the preview off
    let mut p = Preview::new(params(), (1, 1));
    let mut out = Vec::new();
    let nav = Nav { u_mps: 2.5, yaw_rad: 0.0, current_ne_mps: None };
    p.tick(0, &nav, &mut out);
    p.on_message(&home(), 0, &mut out);
    let count = MavMessage::MISSION_COUNT(MISSION_COUNT_DATA { count: 4, opaque_id: 42, ..Default::default() });
    p.on_message(&count, 0, &mut out);
    let speed = MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
        seq: 2,
        command: MavCmd::MAV_CMD_DO_CHANGE_SPEED,
        frame: MavFrame::MAV_FRAME_MISSION,
        param1: 1.0,
        param2: 2.0,
        param3: f32::NAN,
        param4: f32::NAN,
        z: f32::NAN,
        target_system: 1,
        target_component: 191,
        ..Default::default()
    });
    let MavMessage::MISSION_ITEM_INT(mut wp) = item(3, 200.0, 50.0, 170.0) else { unreachable!() };
    (wp.param1, wp.param2, wp.param3, wp.param4) = (0.0, f32::NAN, 0.0, f32::NAN);
    for m in [item(0, 0.0, 0.0, 0.0), item(1, 200.0, 0.0, 170.0), speed, MavMessage::MISSION_ITEM_INT(wp)] {
        p.on_message(&m, 0, &mut out);
    }
    assert_eq!(p.take_notices(), [(false, "preview on: 3 waypoints".to_string())]);
    let route = p.route.as_ref().unwrap();
    assert_eq!(route.points[2].radius_m, None, "a NaN acceptance radius is the default");
}
