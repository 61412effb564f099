#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test
//! auv-sitl refusing what it must not accept or leave unanswered, over real UDP on
//! loopback: mission and parameter messages with enum values the dialect does not know, a second
//! ground station's upload while one is in progress.

mod common;

use std::time::{Duration, Instant};

use common::*;
use mavlink::dialects::common::*;

const MISSION_ACK_ID: u32 = 47;

/// The raw MISSION_ACK (target_system, target_component, result, mission_type) the vehicle sends next.
async fn raw_mission_ack(c: &mut Client, within: Duration) -> Option<[u8; 4]> {
    c.wait_for(within, |f, _| {
        (f.msgid == MISSION_ACK_ID && f.compid == 1).then(|| {
            let p = f.payload_padded(4);
            [p[0], p[1], p[2], p[3]]
        })
    })
    .await
}

fn count(n: u16) -> MavMessage {
    MavMessage::MISSION_COUNT(MISSION_COUNT_DATA { count: n, target_system: 1, target_component: 1, ..Default::default() })
}

#[tokio::test]
async fn unknown_mission_and_param_types_are_answered() {
    init_tracing();
    let mut gcs = Client::bind(255, 190).await;
    let v = start(config(&[&gcs])).await;
    gcs.connect().await;

    // MISSION_COUNT with mission_type 7 (no MAV_MISSION_TYPE): it did not decode and got no answer
    let bytes = gcs.enc.encode_patched(&count(4), 9, |p| p[4] = 7);
    gcs.send_bytes(&bytes).await;
    let t0 = Instant::now();
    let ack = raw_mission_ack(&mut gcs, WAIT).await;
    assert_eq!(ack, Some([255, 190, MavMissionResult::MAV_MISSION_UNSUPPORTED as u8, 7]), "NAK with the type echoed");
    assert!(t0.elapsed() < Duration::from_secs(1), "at once, not after a timeout: {:?}", t0.elapsed());

    // the same for MISSION_REQUEST_LIST, MISSION_CLEAR_ALL, MISSION_REQUEST_INT and MISSION_REQUEST
    // (they got no answer at all before): (message, payload length, offset of mission_type)
    let list = MavMessage::MISSION_REQUEST_LIST(MISSION_REQUEST_LIST_DATA { target_system: 1, target_component: 1, ..Default::default() });
    let clear = MavMessage::MISSION_CLEAR_ALL(MISSION_CLEAR_ALL_DATA { target_system: 1, target_component: 1, ..Default::default() });
    let req_int =
        MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA { seq: 0, target_system: 1, target_component: 1, ..Default::default() });
    #[allow(deprecated)]
    let req = MavMessage::MISSION_REQUEST(MISSION_REQUEST_DATA { seq: 0, target_system: 1, target_component: 1, ..Default::default() });
    for (msg, len, at) in [(&list, 3, 2), (&clear, 3, 2), (&req_int, 5, 4), (&req, 5, 4)] {
        let bytes = gcs.enc.encode_patched(msg, len, |p| p[at] = 9);
        gcs.send_bytes(&bytes).await;
        let ack = raw_mission_ack(&mut gcs, WAIT).await;
        assert_eq!(ack, Some([255, 190, MavMissionResult::MAV_MISSION_UNSUPPORTED as u8, 9]), "{msg:?}: NAK with the type echoed");
    }

    // PARAM_SET with param_type 0: PARAM_ERROR TYPE_UNSUPPORTED and the value in force, nothing set
    let read = MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
        param_index: -1,
        target_system: 1,
        target_component: 1,
        param_id: "CRUISE_SPEED".into(),
    });
    gcs.send(&read).await;
    let value = |m: &MavMessage| match m {
        MavMessage::PARAM_VALUE(p) if p.param_id.to_str() == Ok("CRUISE_SPEED") => Some(p.param_value),
        _ => None,
    };
    let before = gcs.wait_msg(WAIT, value).await.expect("CRUISE_SPEED");
    let set = MavMessage::PARAM_SET(PARAM_SET_DATA {
        param_value: before + 0.25,
        target_system: 1,
        target_component: 1,
        param_id: "CRUISE_SPEED".into(),
        param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
    });
    let bytes = gcs.enc.encode_patched(&set, 23, |p| p[22] = 0);
    gcs.send_bytes(&bytes).await;
    let err = gcs.wait_msg(WAIT, |m| if let MavMessage::PARAM_ERROR(e) = m { Some(e.clone()) } else { None }).await.expect("PARAM_ERROR");
    assert_eq!(err.error, MavParamError::MAV_PARAM_ERROR_TYPE_UNSUPPORTED);
    assert_eq!((err.target_system, err.target_component, err.param_id.to_str()), (255, 190, Ok("CRUISE_SPEED")));
    assert_eq!(gcs.wait_msg(WAIT, value).await, Some(before), "the value in force, unchanged");
    let s = v.stats();
    assert_eq!((s.rejected_inputs, s.decode_errors), (6, 0), "{s:?}");
    v.shutdown().await.expect("stops");
}

#[tokio::test]
async fn a_second_ground_station_is_denied_until_the_first_upload_times_out() {
    init_tracing();
    let mut a = Client::bind(255, 190).await;
    let mut b = Client::bind(254, 190).await;
    let v = start(config(&[&a, &b])).await;
    a.connect().await;
    b.connect().await;
    let items = table1_items();

    // A announces 17 items, then goes silent after the first request
    a.send(&count(items.len() as u16)).await;
    let first = a.wait_msg(WAIT, |m| if let MavMessage::MISSION_REQUEST_INT(r) = m { Some(r.seq) } else { None }).await;
    assert_eq!(first, Some(0));
    let t0 = Instant::now();
    // B's upload must not take A's over silently: DENIED, B is told at once
    assert_eq!(b.upload(&items[..2]).await, Some(MavMissionResult::MAV_MISSION_DENIED as u8));
    assert!(t0.elapsed() < Duration::from_secs(1));
    // A's upload times out (5 re-requests 1 s apart) and A is told
    let cancelled = raw_mission_ack(&mut a, Duration::from_secs(10)).await;
    assert_eq!(cancelled.map(|a| a[2]), Some(MavMissionResult::MAV_MISSION_OPERATION_CANCELLED as u8));
    assert!(t0.elapsed() > Duration::from_secs(4), "A held the upload until its timeout: {:?}", t0.elapsed());
    // then B may upload
    assert_eq!(b.upload(&items).await, Some(0));
    assert_eq!(b.download().await.map(|d| d.len()), Some(items.len()));
    v.shutdown().await.expect("stops");
}

#[test]
fn the_cli_refuses_a_speedup_a_current_and_a_destination_out_of_bounds() {
    for (args, why) in [
        (&["--speedup", "1e-9"][..], "auv-sitl: configuration: --speedup `1e-9`: expected a number 0.01 … 1000"),
        (&["--current-mps", "1e9"], "auv-sitl: configuration: --current-mps 1000000000: want 0 … 5 m/s"),
        (&["--link", "udpout:127.0.0.1:0"], "port 0 is no destination"),
    ] {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_auv-sitl"))
            .args(args)
            .args(["--duration-s", "0.1", "--speedup", "max"].iter().filter(|_| args[0] != "--speedup"))
            .current_dir(repo_path(""))
            .output()
            .expect("auv-sitl runs");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?}: {stderr}");
        assert!(stderr.contains(why), "{args:?}: {stderr}");
    }
}

#[tokio::test]
async fn max_pace_without_lockstep_tells_the_companion_once() {
    init_tracing();
    let mut companion = Client::bind(1, 191).await;
    let mut cfg = config(&[&companion]);
    cfg.pace = auv_sitl::vehicle::Pace::Max;
    cfg.max_stream_wall_hz = Some(50.0);
    let v = start(cfg).await;
    companion.connect().await;
    let setpoint = MavMessage::SET_ATTITUDE_TARGET(SET_ATTITUDE_TARGET_DATA {
        type_mask: THRUST_BODY_ONLY,
        thrust_body: [0.3, 0.0, 0.0],
        target_system: 1,
        target_component: 1,
        ..Default::default()
    });
    let mut told = Vec::new();
    for _ in 0..20 {
        companion.send(&setpoint).await;
        if let Some(t) = companion
            .wait_msg(Duration::from_millis(100), |m| match m {
                MavMessage::STATUSTEXT(s) if s.text.to_str().is_ok_and(|t| t.contains("--lockstep")) => {
                    s.text.to_str().ok().map(str::to_string)
                }
                _ => None,
            })
            .await
        {
            told.push(t);
        }
    }
    assert_eq!(told, vec![auv_sitl::vehicle::UNPACED_COMPANION_TEXT.to_string()], "once, at the first setpoint");
    v.shutdown().await.expect("stops");
}

#[tokio::test]
async fn sys_status_publishes_what_the_vehicle_refused() {
    init_tracing();
    let mut gcs = Client::bind(255, 190).await;
    let mut cfg = config(&[&gcs]);
    cfg.signing = Some(auv_sitl::vehicle::SigningCfg { key: [7; 32], allow_unsigned: false, link_id: 0 });
    let v = start(cfg).await;
    gcs.connect().await; // its heartbeat is unsigned: refused
    for _ in 0..3 {
        gcs.heartbeat().await;
    }
    let counts = gcs
        .wait_msg(Duration::from_secs(5), |m| match m {
            MavMessage::SYS_STATUS(s) if s.errors_count1 >= 4 => Some((s.errors_count1, s.errors_count2, s.errors_count3, s.errors_count4)),
            _ => None,
        })
        .await;
    let s = v.stats();
    assert_eq!(s.unsigned_rejected, 4, "{s:?}");
    assert_eq!(counts, Some((4, 0, 0, 0)), "errors_count1 = unsigned frames refused");
    v.shutdown().await.expect("stops");
}

/// Over real sockets: compid 191 of system 2 is refused on every path that trusts the companion
/// (DO_CHANGE_SPEED as COMMAND_LONG and COMMAND_INT: DENIED, not ACCEPTED with the speed setpoint
/// set; SET_ATTITUDE_TARGET; MANUAL_CONTROL; the aiding ODOMETRY), each counted;
/// this vehicle's companion (1, 191) is still taken.
#[tokio::test]
async fn another_systems_companion_is_refused_on_every_path() {
    init_tracing();
    let mut foreign = Client::bind(2, 191).await;
    let mut companion = Client::bind(1, 191).await;
    let v = start(config(&[&foreign, &companion])).await;
    foreign.connect().await;
    companion.connect().await;
    let speed = [1.0, 1.5, -1.0, 0.0, 0.0, 0.0, 0.0];
    let denied = MavResult::MAV_RESULT_DENIED as u8;
    assert_eq!(foreign.command(MavCmd::MAV_CMD_DO_CHANGE_SPEED, speed).await, Some(denied), "COMMAND_LONG from 2/191");
    let int = MavMessage::COMMAND_INT(COMMAND_INT_DATA {
        command: MavCmd::MAV_CMD_DO_CHANGE_SPEED,
        param1: 1.0,
        param2: 1.5,
        param3: -1.0,
        target_system: 1,
        target_component: 1,
        ..Default::default()
    });
    foreign.send(&int).await;
    assert_eq!(foreign.wait_ack(178).await, Some(denied), "COMMAND_INT from 2/191");
    foreign
        .send(&MavMessage::SET_ATTITUDE_TARGET(SET_ATTITUDE_TARGET_DATA {
            type_mask: THRUST_BODY_ONLY,
            thrust_body: [1.0, 0.0, 0.0],
            target_system: 1,
            target_component: 1,
            ..Default::default()
        }))
        .await;
    foreign.send(&MavMessage::MANUAL_CONTROL(MANUAL_CONTROL_DATA { x: 1000, target: 1, ..Default::default() })).await;
    foreign
        .send(&MavMessage::ODOMETRY(ODOMETRY_DATA {
            vx: 2.0,
            frame_id: MavFrame::MAV_FRAME_LOCAL_FRD,
            child_frame_id: MavFrame::MAV_FRAME_BODY_FRD,
            ..Default::default()
        }))
        .await;
    let t0 = Instant::now();
    while (v.stats().setpoints_refused < 4 || v.stats().aiding_refused < 1) && t0.elapsed() < WAIT {
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    let s = v.stats();
    assert_eq!((s.setpoints_refused, s.aiding_refused), (4, 1), "{s:?}");
    // this vehicle's companion: accepted
    assert_eq!(companion.command(MavCmd::MAV_CMD_DO_CHANGE_SPEED, speed).await, Some(MavResult::MAV_RESULT_ACCEPTED as u8));
    assert_eq!(v.stats().setpoints_refused, 4, "{:?}", v.stats());
    v.shutdown().await.expect("stops");
}

/// Home at 179.9995° E, a waypoint at 179.9995° W (111 m east across the antimeridian, at the
/// equator). A Δlon taken as −359.999° would place the waypoint 40 000 km west and fly west
/// (y < 0, wp_dist stuck at 65 535).
#[test]
fn a_waypoint_east_across_the_antimeridian_is_flown_east() {
    use auv_sitl::mission::{CMD_NAV_WAYPOINT, FRAME_GLOBAL, FRAME_GLOBAL_RELATIVE_ALT, Home, MissionItem};
    let mut cfg = auv_sitl::sim::SimConfig::default_nps_auv();
    cfg.truth_sensors = true;
    cfg.home = Home { lat_deg: 0.0, lon_deg: 179.9995 };
    let mut sim = auv_sitl::sim::Sim::new(cfg).expect("sim");
    let item = |seq: u16, frame: u8, lon_e7: i32, z: f32| MissionItem {
        seq,
        frame,
        command: CMD_NAV_WAYPOINT,
        current: seq == 0,
        autocontinue: true,
        param1: 0.0,
        param2: 0.0,
        param3: 0.0,
        param4: 0.0,
        x: 0,
        y: lon_e7,
        z,
    };
    let ap = sim.autopilot_mut();
    ap.set_mission(vec![item(0, FRAME_GLOBAL, 1_799_995_000, 0.0), item(1, FRAME_GLOBAL_RELATIVE_ALT, -1_799_995_000, -5.0)]);
    ap.set_mode(auv_sitl::autopilot::Mode::Mission).expect("mission mode");
    ap.arm(true).expect("arm");
    let mut events = Vec::new();
    let mut min_y = f64::INFINITY;
    let mut reached = None;
    for period in 0..50 * 200 {
        sim.step_control_period(&mut events);
        min_y = min_y.min(sim.truth().y);
        if reached.is_none() && events.iter().any(|e| matches!(e, auv_sitl::autopilot::Event::ItemReached(1))) {
            reached = Some((f64::from(period) / 50.0, sim.truth().x, sim.truth().y));
        }
        events.clear();
    }
    println!("reached {reached:?}; least east {min_y:.1} m");
    let (t, x, y) = reached.expect("waypoint 1 reached");
    assert!(t < 120.0 && (y - 111.3).abs() < 20.0 && x.abs() < 20.0, "reached at {t} s at ({x:.1}, {y:.1})");
    assert!(min_y > -5.0, "flown west: y = {min_y:.1} m");
}
