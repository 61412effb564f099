#![allow(deprecated)] // GET_HOME_POSITION, SET_MODE: legacy forms clients still send
#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test
//! auv-sitl on the wire, over real UDP on loopback: identity, v1/v2, bad input, commands, parameters,
//! streams, missions, routing and companion setpoints.

mod common;

use std::time::Duration;

use auv_sitl::mission::{MissionItem, deg_to_e7};
use common::*;
use mavlink::dialects::common::*;

const MISSION_MODE: u32 = 0x0404_0000;

#[tokio::test]
async fn heartbeat_identity_and_v1_commands() {
    init_tracing();
    let mut gcs = Client::bind(255, 190).await;
    let v = start(config(&[&gcs])).await;
    let hb = gcs.connect().await;
    assert_eq!(hb.mavtype, MavType::MAV_TYPE_SUBMARINE);
    assert_eq!(hb.autopilot, MavAutopilot::MAV_AUTOPILOT_PX4);
    assert_eq!(hb.custom_mode, 1 << 16, "MANUAL at boot");
    assert!(hb.base_mode.bits() & 1 != 0, "CUSTOM_MODE_ENABLED");
    assert!(hb.base_mode.bits() & 128 == 0, "disarmed at boot");
    assert_eq!(hb.mavlink_version, 3);

    // A MAVLink 1 COMMAND_LONG (what default pymavlink sends) is understood and answered (in v2).
    let m = Client::command_long_msg(MavCmd::MAV_CMD_REQUEST_MESSAGE, [148.0, 0., 0., 0., 0., 0., 0.]);
    let v1 = gcs.encode_v1(&m, 7);
    gcs.send_bytes(&v1).await;
    assert_eq!(gcs.wait_ack(512).await, Some(0));
    let caps = gcs
        .wait_msg(WAIT, |m| if let MavMessage::AUTOPILOT_VERSION(a) = m { Some(a.capabilities.bits()) } else { None })
        .await
        .expect("AUTOPILOT_VERSION");
    assert!(caps & 4 != 0 && caps & 8 != 0 && caps & 8192 != 0, "MISSION_INT | COMMAND_INT | MAVLINK2: {caps:#x}");
    assert!(caps & (16 | 131072) != 0, "a PARAM_ENCODE bit");

    // Arm: the heartbeat flips.
    assert_eq!(gcs.command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, [1.0, 0., 0., 0., 0., 0., 0.]).await, Some(0));
    let armed =
        gcs.wait_msg(WAIT, |m| if let MavMessage::HEARTBEAT(h) = m { (h.base_mode.bits() & 128 != 0).then_some(()) } else { None }).await;
    assert!(armed.is_some(), "armed flag in the heartbeat");
    // Every frame from the vehicle is MAVLink 2.
    let f = gcs.wait_for(WAIT, |f, _| Some(f.version)).await;
    assert_eq!(f, Some(mavlink::MavlinkVersion::V2));
    v.shutdown().await.expect("stops");
}

#[tokio::test]
async fn bad_input_is_counted_and_survived() {
    init_tracing();
    let mut gcs = Client::bind(255, 190).await;
    let v = start(config(&[&gcs])).await;
    gcs.connect().await;
    let before = v.stats();

    // garbage
    gcs.send_bytes(&[0x00, 0x13, 0x37, 0xAA, 0x55, 0xFF, 0x10]).await;
    // bad CRC
    let m = Client::command_long_msg(MavCmd::MAV_CMD_REQUEST_MESSAGE, [242.0, 0., 0., 0., 0., 0., 0.]);
    let mut bad = gcs.enc.encode(&m);
    let n = bad.len();
    bad[n - 1] ^= 0xA5;
    gcs.send_bytes(&bad).await;
    // truncated frame
    let good = gcs.enc.encode(&m);
    gcs.send_bytes(&good[..good.len() - 5]).await;
    // unknown message id (v2 id 0x00ABCD, CRC not checkable)
    let unk = gcs.enc.encode_payload(0x0000_ABCD, &[1, 2, 3, 4]);
    gcs.send_bytes(&unk).await;
    // garbage then a good frame in one datagram: resync finds it.
    let mut mixed = vec![0xFD, 0x03, 0x99, 0x42];
    mixed.extend_from_slice(&gcs.enc.encode(&m));
    gcs.send_bytes(&mixed).await;
    assert_eq!(gcs.wait_ack(512).await, Some(0), "the good frame after garbage is answered");
    let s = v.stats();
    assert!(s.garbage_bytes > before.garbage_bytes, "{s:?}");
    assert!(s.crc_errors > before.crc_errors, "{s:?}");
    assert!(s.truncated > before.truncated, "{s:?}");
    assert!(s.unknown_ids > before.unknown_ids, "{s:?}");

    // COMMAND_INT is answered like COMMAND_LONG.
    let ci = MavMessage::COMMAND_INT(COMMAND_INT_DATA {
        param1: 242.0,
        command: MavCmd::MAV_CMD_REQUEST_MESSAGE,
        target_system: 1,
        target_component: 1,
        ..Default::default()
    });
    gcs.send(&ci).await;
    assert_eq!(gcs.wait_ack(512).await, Some(0));
    // Unknown command id (not in the crate's MavCmd): COMMAND_ACK UNSUPPORTED with that id.
    assert_eq!(gcs.command_raw(60000, [0.0; 7]).await, Some(3));
    // NaN / out-of-range parameters: DENIED, counted.
    let r0 = v.stats().rejected_inputs;
    assert_eq!(gcs.command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, [f32::NAN, 0., 0., 0., 0., 0., 0.]).await, Some(2));
    assert_eq!(gcs.command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, [7.0, 0., 0., 0., 0., 0., 0.]).await, Some(2));
    assert_eq!(gcs.command(MavCmd::MAV_CMD_DO_CHANGE_SPEED, [1.0, f32::INFINITY, -1., 0., 0., 0., 0.]).await, Some(2));
    assert_eq!(gcs.command(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, [30.0, f32::NAN, 0., 0., 0., 0., 0.]).await, Some(2));
    assert!(v.stats().rejected_inputs >= r0 + 4);
    // A STATUSTEXT names the field.
    gcs.send(&Client::command_long_msg(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, [f32::NAN, 0., 0., 0., 0., 0., 0.])).await;
    let named = gcs
        .wait_msg(WAIT, |m| match m {
            MavMessage::STATUSTEXT(t) => t.text.to_str().ok().filter(|s| s.contains("param1")).map(str::to_string),
            _ => None,
        })
        .await;
    assert!(named.is_some(), "STATUSTEXT naming param1");
    // Still alive and commands still work (ACK from compid 1 for the known ones).
    assert_eq!(gcs.command(MavCmd::MAV_CMD_GET_HOME_POSITION, [0.0; 7]).await, Some(0));
    let home = gcs.wait_msg(WAIT, |m| if let MavMessage::HOME_POSITION(h) = m { Some((h.latitude, h.longitude)) } else { None }).await;
    assert_eq!(home, Some((368_000_000, -1_219_000_000)));
    v.shutdown().await.expect("stops");
}

#[tokio::test]
async fn modes_pymavlink_mavsdk_and_ardusub_numbers() {
    init_tracing();
    let mut gcs = Client::bind(255, 190).await;
    let v = start(config(&[&gcs])).await;
    gcs.connect().await;
    // MISSION without a mission: denied.
    assert_eq!(gcs.command(MavCmd::MAV_CMD_DO_SET_MODE, [1.0, 4.0, 4.0, 0., 0., 0., 0.]).await, Some(2));
    assert_eq!(gcs.upload(&table1_items()).await, Some(0));
    // MAVSDK start_mission(): p1 = 1, main 4, sub 4.
    assert_eq!(gcs.command(MavCmd::MAV_CMD_DO_SET_MODE, [1.0, 4.0, 4.0, 0., 0., 0., 0.]).await, Some(0));
    let hb =
        gcs.wait_msg(WAIT, |m| if let MavMessage::HEARTBEAT(h) = m { (h.custom_mode == MISSION_MODE).then_some(()) } else { None }).await;
    assert!(hb.is_some());
    // pymavlink set_mode('LOITER') with the px4 map: base 29, main 4, sub 3 → HOLD.
    assert_eq!(gcs.command(MavCmd::MAV_CMD_DO_SET_MODE, [29.0, 4.0, 3.0, 0., 0., 0., 0.]).await, Some(0));
    let hb =
        gcs.wait_msg(WAIT, |m| if let MavMessage::HEARTBEAT(h) = m { (h.custom_mode == 0x0304_0000).then_some(()) } else { None }).await;
    assert!(hb.is_some());
    // MAVProxy "mode AUTO" with the ArduSub table: p2 = 3.
    assert_eq!(gcs.command(MavCmd::MAV_CMD_DO_SET_MODE, [1.0, 3.0, 0., 0., 0., 0., 0.]).await, Some(0));
    // SET_MODE message with a PX4 custom mode: MANUAL; answered with COMMAND_ACK for command 11.
    let sm = MavMessage::SET_MODE(SET_MODE_DATA {
        custom_mode: 1 << 16,
        target_system: 1,
        base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    });
    gcs.send(&sm).await;
    assert_eq!(gcs.wait_ack(11).await, Some(0));
    let hb = gcs.wait_msg(WAIT, |m| if let MavMessage::HEARTBEAT(h) = m { (h.custom_mode == 1 << 16).then_some(()) } else { None }).await;
    assert!(hb.is_some());
    // OFFBOARD is not a mode of this vehicle.
    assert_eq!(gcs.command(MavCmd::MAV_CMD_DO_SET_MODE, [1.0, 6.0, 0., 0., 0., 0., 0.]).await, Some(3));
    v.shutdown().await.expect("stops");
}

#[tokio::test]
async fn parameters_read_set_and_refuse() {
    init_tracing();
    let mut gcs = Client::bind(255, 190).await;
    let v = start(config(&[&gcs])).await;
    gcs.connect().await;
    let list = MavMessage::PARAM_REQUEST_LIST(PARAM_REQUEST_LIST_DATA { target_system: 1, target_component: 0 });
    gcs.send(&list).await;
    let mut seen = std::collections::BTreeMap::new();
    let mut count = u16::MAX;
    while seen.len() < usize::from(count) {
        let Some(p) = gcs.wait_msg(WAIT, |m| if let MavMessage::PARAM_VALUE(p) = m { Some(p.clone()) } else { None }).await else {
            break;
        };
        assert_eq!(p.param_type, MavParamType::MAV_PARAM_TYPE_REAL32);
        count = p.param_count;
        seen.insert(p.param_index, p.param_id.to_str().unwrap_or("").to_string());
    }
    assert!(count > 5 && seen.len() == usize::from(count), "{count} {seen:?}");
    assert!(seen.values().any(|n| n == "SP_TIMEOUT_S"));

    // read by name
    let read = |name: &str, index: i16| {
        MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
            param_index: index,
            target_system: 1,
            target_component: 1,
            param_id: name.into(),
        })
    };
    gcs.send(&read("CRUISE_SPEED", -1)).await;
    let (idx, val) = gcs
        .wait_msg(WAIT, |m| match m {
            MavMessage::PARAM_VALUE(p) if p.param_id.to_str() == Ok("CRUISE_SPEED") => Some((p.param_index, p.param_value)),
            _ => None,
        })
        .await
        .expect("CRUISE_SPEED");
    // read by index
    gcs.send(&read("", idx as i16)).await;
    let again = gcs
        .wait_msg(WAIT, |m| match m {
            MavMessage::PARAM_VALUE(p) if p.param_index == idx => Some(p.param_value),
            _ => None,
        })
        .await;
    assert_eq!(again, Some(val));
    // set in range
    let set = |v: f32| {
        MavMessage::PARAM_SET(PARAM_SET_DATA {
            param_value: v,
            target_system: 1,
            target_component: 1,
            param_id: "CRUISE_SPEED".into(),
            param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
        })
    };
    gcs.send(&set(2.25)).await;
    let got = gcs
        .wait_msg(WAIT, |m| if let MavMessage::PARAM_VALUE(p) = m { (p.param_index == idx).then_some(p.param_value) } else { None })
        .await;
    assert_eq!(got, Some(2.25));
    // out of range / NaN: refused, the current value is echoed
    for bad in [1000.0, f32::NAN] {
        gcs.send(&set(bad)).await;
        let got = gcs
            .wait_msg(WAIT, |m| if let MavMessage::PARAM_VALUE(p) = m { (p.param_index == idx).then_some(p.param_value) } else { None })
            .await;
        assert_eq!(got, Some(2.25), "refused {bad}");
    }
    v.shutdown().await.expect("stops");
}

#[tokio::test]
async fn message_interval_and_request_message() {
    init_tracing();
    let mut gcs = Client::bind(255, 190).await;
    let mut other = Client::bind(254, 190).await;
    let v = start(config(&[&gcs, &other])).await;
    gcs.connect().await;
    other.connect().await;
    // ATTITUDE at 50 Hz: count over 1 s of (real-time) simulated time via time_boot_ms.
    assert_eq!(gcs.command(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, [30.0, 20_000.0, 0., 0., 0., 0., 0.]).await, Some(0));
    let mut times = Vec::new();
    while times.len() < 40 {
        let t = gcs.wait_msg(WAIT, |m| if let MavMessage::ATTITUDE(a) = m { Some(a.time_boot_ms) } else { None }).await.expect("ATTITUDE");
        times.push(t);
    }
    let dt: Vec<u32> = times.windows(2).map(|w| w[1] - w[0]).collect();
    let late = &dt[5..];
    assert!(late.iter().all(|d| *d == 20), "ATTITUDE every 20 ms of simulated time: {dt:?}");
    // Per link: the other link keeps the default 10 Hz, and GET_MESSAGE_INTERVAL answers per link.
    let mut times = Vec::new();
    while times.len() < 8 {
        let t =
            other.wait_msg(WAIT, |m| if let MavMessage::ATTITUDE(a) = m { Some(a.time_boot_ms) } else { None }).await.expect("ATTITUDE");
        times.push(t);
    }
    let dt: Vec<u32> = times.windows(2).map(|w| w[1] - w[0]).collect();
    assert!(dt.iter().all(|d| *d == 100), "the other link's ATTITUDE stays at 10 Hz: {dt:?}");
    let ask =
        |c: &mut Client| c.enc.encode(&Client::command_long_msg(MavCmd::MAV_CMD_GET_MESSAGE_INTERVAL, [30.0, 0., 0., 0., 0., 0., 0.]));
    let b = ask(&mut other);
    other.send_bytes(&b).await;
    let iv = other.wait_msg(WAIT, |m| if let MavMessage::MESSAGE_INTERVAL(i) = m { Some(i.interval_us) } else { None }).await;
    assert_eq!(iv, Some(100_000));
    let b = ask(&mut gcs);
    gcs.send_bytes(&b).await;
    let iv = gcs.wait_msg(WAIT, |m| if let MavMessage::MESSAGE_INTERVAL(i) = m { Some(i.interval_us) } else { None }).await;
    assert_eq!(iv, Some(20_000));
    // disable it
    assert_eq!(gcs.command(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, [30.0, -1.0, 0., 0., 0., 0., 0.]).await, Some(0));
    // drain what is in flight, then none for 1.5 s
    let _ = gcs.wait_msg(Duration::from_millis(200), |m| matches!(m, MavMessage::SCALED_PRESSURE(_)).then_some(())).await;
    let att = gcs.wait_msg(Duration::from_millis(1500), |m| matches!(m, MavMessage::ATTITUDE(_)).then_some(())).await;
    assert!(att.is_none(), "ATTITUDE disabled");
    // one-shot
    assert_eq!(gcs.command(MavCmd::MAV_CMD_REQUEST_MESSAGE, [30.0, 0., 0., 0., 0., 0., 0.]).await, Some(0));
    assert!(gcs.wait_msg(WAIT, |m| matches!(m, MavMessage::ATTITUDE(_)).then_some(())).await.is_some());
    // back to default (10 Hz)
    assert_eq!(gcs.command(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, [30.0, 0.0, 0., 0., 0., 0., 0.]).await, Some(0));
    assert!(gcs.wait_msg(WAIT, |m| matches!(m, MavMessage::ATTITUDE(_)).then_some(())).await.is_some());
    // not a stream here
    assert_eq!(gcs.command(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, [9999.0, 1e6, 0., 0., 0., 0., 0.]).await, Some(3));
    // TIMESYNC answered with simulated time
    let ts = MavMessage::TIMESYNC(TIMESYNC_DATA { tc1: 0, ts1: 12345, target_system: 1, target_component: 1 });
    gcs.send(&ts).await;
    let r = gcs.wait_msg(WAIT, |m| if let MavMessage::TIMESYNC(t) = m { (t.ts1 == 12345).then_some(t.tc1) } else { None }).await;
    assert!(r.is_some_and(|tc1| tc1 > 0));
    // SYS_STATUS health bits MAVSDK waits for; MISSION_CURRENT with total
    let bits =
        gcs.wait_msg(WAIT, |m| if let MavMessage::SYS_STATUS(s) = m { Some(s.onboard_control_sensors_health.bits()) } else { None }).await;
    assert!(bits.is_some_and(|b| b & 0x20 != 0 && b & 0x1000_0000 != 0 && b & 0x7 == 0x7), "{bits:?}");
    v.shutdown().await.expect("stops");
}

fn wp(seq: u16, lat: f64, lon: f64, z: f32) -> MissionItem {
    MissionItem {
        seq,
        frame: 3,
        command: 16,
        current: seq == 0,
        autocontinue: true,
        param1: 0.0,
        param2: 0.0,
        param3: 0.0,
        param4: f32::NAN,
        x: deg_to_e7(lat).unwrap_or(0),
        y: deg_to_e7(lon).unwrap_or(0),
        z,
    }
}

#[tokio::test]
async fn mission_round_trip_naks_and_empty_fence_rally() {
    init_tracing();
    let mut gcs = Client::bind(255, 190).await;
    let v = start(config(&[&gcs])).await;
    gcs.connect().await;
    let items = table1_items();
    assert_eq!(items.len(), 17);
    assert_eq!(gcs.upload(&items).await, Some(0));
    let back = gcs.download().await.expect("download");
    assert_eq!(back.len(), items.len());
    for (a, b) in items.iter().zip(&back) {
        assert_eq!((a.seq, a.frame, a.command, a.x, a.y, a.z), (b.seq, b.frame, b.command, b.x, b.y, b.z));
    }
    // MISSION_CURRENT total = items after home.
    let total = gcs.wait_msg(WAIT, |m| if let MavMessage::MISSION_CURRENT(c) = m { Some(c.total) } else { None }).await;
    assert_eq!(total, Some(16));

    // Below the 200 m sea floor: NAK INVALID_PARAM7 (12), previous mission kept.
    let bad_depth = vec![wp(0, 36.8, -121.9, 0.0), wp(1, 36.801, -121.9, -250.0)];
    assert_eq!(gcs.upload(&bad_depth).await, Some(12));
    // Latitude beyond 90°: NAK INVALID_PARAM5_X (10).
    let mut bad_lat = vec![wp(0, 36.8, -121.9, 0.0), wp(1, 36.801, -121.9, -10.0)];
    bad_lat[1].x = 950_000_000;
    assert_eq!(gcs.upload(&bad_lat).await, Some(10));
    // NaN depth: NAK.
    let nan_z = vec![wp(0, 36.8, -121.9, 0.0), wp(1, 36.801, -121.9, f32::NAN)];
    assert_eq!(gcs.upload(&nan_z).await, Some(12));
    let kept = gcs.download().await.expect("download");
    assert_eq!(kept.len(), 17, "the accepted mission survives refused uploads");
    assert_eq!(kept[3].z, -170.0);

    // Fence and rally: answered empty.
    for mt in [MavMissionType::MAV_MISSION_TYPE_FENCE, MavMissionType::MAV_MISSION_TYPE_RALLY] {
        let req = MavMessage::MISSION_REQUEST_LIST(MISSION_REQUEST_LIST_DATA { target_system: 1, target_component: 0, mission_type: mt });
        gcs.send(&req).await;
        let c = gcs
            .wait_msg(WAIT, |m| if let MavMessage::MISSION_COUNT(c) = m { (c.mission_type == mt).then_some(c.count) } else { None })
            .await;
        assert_eq!(c, Some(0));
    }
    // Set current (command 224 and message), then clear.
    assert_eq!(gcs.command(MavCmd::MAV_CMD_DO_SET_MISSION_CURRENT, [5.0, 0., 0., 0., 0., 0., 0.]).await, Some(0));
    let seq = gcs.wait_msg(WAIT, |m| if let MavMessage::MISSION_CURRENT(c) = m { (c.seq == 5).then_some(c.seq) } else { None }).await;
    assert_eq!(seq, Some(5));
    let clear = MavMessage::MISSION_CLEAR_ALL(MISSION_CLEAR_ALL_DATA {
        target_system: 1,
        target_component: 0,
        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
    });
    gcs.send(&clear).await;
    assert_eq!(gcs.wait_mission_ack().await, Some(0));
    assert_eq!(gcs.download().await.map(|d| d.len()), Some(0));
    v.shutdown().await.expect("stops");
}

#[tokio::test]
async fn router_companion_params_reach_the_gcs() {
    init_tracing();
    let mut gcs = Client::bind(255, 190).await;
    let mut comp = Client::bind(1, 191).await;
    let v = start(config(&[&gcs, &comp])).await;
    gcs.connect().await;
    comp.connect().await; // the companion's heartbeat teaches the router where 1/191 lives
    // Make sure the router saw the companion before the GCS asks.
    let hb = gcs.wait_for(WAIT, |f, _| (f.msgid == 0 && f.sysid == 1 && f.compid == 191).then_some(())).await;
    assert!(hb.is_some(), "companion HEARTBEAT forwarded to the GCS");

    // GCS asks the companion for a parameter through the vehicle.
    let read = MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
        param_index: -1,
        target_system: 1,
        target_component: 191,
        param_id: "SPD_STRATEGY".into(),
    });
    gcs.send(&read).await;
    let got = comp
        .wait_for(WAIT, |f, m| match m {
            Some(MavMessage::PARAM_REQUEST_READ(r)) if f.sysid == 255 => r.param_id.to_str().ok().map(str::to_string),
            _ => None,
        })
        .await;
    assert_eq!(got.as_deref(), Some("SPD_STRATEGY"), "addressed message routed to the companion");
    // The companion answers; the GCS gets it unchanged from 1/191.
    let pv = MavMessage::PARAM_VALUE(PARAM_VALUE_DATA {
        param_value: 2.0,
        param_count: 1,
        param_index: 0,
        param_id: "SPD_STRATEGY".into(),
        param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
    });
    comp.send(&pv).await;
    let got = gcs
        .wait_for(WAIT, |f, m| match m {
            Some(MavMessage::PARAM_VALUE(p)) if f.compid == 191 => Some(p.param_value),
            _ => None,
        })
        .await;
    assert_eq!(got, Some(2.0));
    // Addressed to 1/1 (the vehicle itself): not forwarded to the companion; to 1/0 (all components of
    // system 1): forwarded, as ArduPilot does.
    let mut m = Client::command_long_msg(MavCmd::MAV_CMD_GET_HOME_POSITION, [0.0; 7]);
    if let MavMessage::COMMAND_LONG(c) = &mut m {
        c.target_component = 1;
    }
    gcs.send(&m).await;
    assert_eq!(gcs.wait_ack(410).await, Some(0));
    let leaked = comp.wait_for(Duration::from_millis(500), |f, _| (f.msgid == 76 && f.sysid == 255).then_some(())).await;
    assert!(leaked.is_none(), "COMMAND_LONG to 1/1 reached the companion");
    assert_eq!(gcs.command(MavCmd::MAV_CMD_GET_HOME_POSITION, [0.0; 7]).await, Some(0));
    let fwd = comp.wait_for(WAIT, |f, _| (f.msgid == 76 && f.sysid == 255).then_some(())).await;
    assert!(fwd.is_some(), "COMMAND_LONG to 1/0 forwarded to the companion");
    // A message id the dialect does not know is still routed (unchanged bytes).
    let unk = gcs.enc.encode_payload(0x0000_ABCD, &[9, 8, 7]);
    gcs.send_bytes(&unk).await;
    let fwd = comp.wait_for(WAIT, |f, _| (f.msgid == 0x0000_ABCD).then(|| f.raw.clone())).await;
    assert_eq!(fwd, Some(unk), "unknown id forwarded byte for byte");
    assert!(v.stats().frames_forwarded >= 2);
    v.shutdown().await.expect("stops");
}

#[tokio::test]
async fn companion_setpoints_take_authority_and_go_stale() {
    init_tracing();
    let mut gcs = Client::bind(255, 190).await;
    let mut comp = Client::bind(1, 191).await;
    let mut cfg = config(&[&gcs, &comp]);
    cfg.pace = auv_sitl::vehicle::Pace::RealTime(4.0);
    let v = start(cfg).await;
    gcs.connect().await;
    comp.connect().await;
    assert_eq!(gcs.upload(&table1_items()).await, Some(0));
    assert_eq!(gcs.command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, [1.0, 0., 0., 0., 0., 0., 0.]).await, Some(0));
    assert_eq!(gcs.command(MavCmd::MAV_CMD_DO_SET_MODE, [1.0, 4.0, 4.0, 0., 0., 0., 0.]).await, Some(0));

    // NaN thrust: rejected and counted, with the field named.
    let r0 = v.stats().rejected_inputs;
    comp.send(&thrust_setpoint(0, f32::NAN)).await;
    let named = gcs
        .wait_msg(WAIT, |m| match m {
            MavMessage::STATUSTEXT(t) => t.text.to_str().ok().filter(|s| s.contains("thrust_body[0]")).map(str::to_string),
            _ => None,
        })
        .await;
    assert!(named.is_some());
    assert!(v.stats().rejected_inputs > r0);

    // A live stream of 0.6 (1200 N): the companion has authority; servo3 shows the thrust.
    let mut live = false;
    let mut servo3 = 0u16;
    for _ in 0..60 {
        comp.send(&thrust_setpoint(0, 0.6)).await;
        let _ = gcs
            .wait_msg(Duration::from_millis(100), |m| match m {
                MavMessage::STATUSTEXT(t) if t.text.to_str().is_ok_and(|s| s.contains("live")) => {
                    live = true;
                    None
                }
                MavMessage::SERVO_OUTPUT_RAW(s) => {
                    servo3 = s.servo3_raw;
                    None::<()>
                }
                _ => None,
            })
            .await;
        if live && servo3 > 1550 {
            break;
        }
    }
    assert!(live, "STATUSTEXT says the companion stream is live");
    assert!(servo3 > 1550, "servo3 {servo3} reflects ~1200 N");
    // A GCS streaming full thrust meanwhile has no speed authority: refused, counted, told once per
    // 2 s (not per frame), and the companion's 1200 N stays.
    let refused0 = v.stats().setpoints_refused;
    let (mut told, mut servo3_max) = (0, 0u16);
    for _ in 0..15 {
        gcs.send(&thrust_setpoint(0, 1.0)).await;
        comp.send(&thrust_setpoint(0, 0.6)).await;
        let _ = gcs
            .wait_msg(Duration::from_millis(60), |m| match m {
                MavMessage::STATUSTEXT(t) if t.text.to_str().is_ok_and(|s| s.contains("Refused thrust from 255/190: not a companion")) => {
                    told += 1;
                    None::<()>
                }
                MavMessage::SERVO_OUTPUT_RAW(s) => {
                    servo3_max = servo3_max.max(s.servo3_raw);
                    None
                }
                _ => None,
            })
            .await;
    }
    assert_eq!(v.stats().setpoints_refused - refused0, 15);
    assert_eq!(told, 1, "one STATUSTEXT for 15 refused setpoints within 2 s");
    assert!(servo3_max < 1700, "servo3 {servo3_max}: the GCS's full thrust was not applied");
    // Stop the stream: after SP_TIMEOUT_S of simulated time the vehicle falls back and says so.
    let stale = gcs
        .wait_msg(WAIT, |m| match m {
            MavMessage::STATUSTEXT(t) => t.text.to_str().ok().filter(|s| s.contains("stale")).map(str::to_string),
            _ => None,
        })
        .await;
    assert!(stale.is_some(), "stale fallback announced");
    // MANUAL_CONTROL.x also counts as a setpoint (a stream of it resumes; "live" is told once it has
    // held 2 s of simulated time), out-of-range is refused.
    let mc =
        |x: i16| MavMessage::MANUAL_CONTROL(MANUAL_CONTROL_DATA { x, y: 0, z: 500, r: 0, buttons: 0, target: 1, ..Default::default() });
    let r1 = v.stats().rejected_inputs;
    comp.send(&mc(5000)).await;
    let mut resumed = None;
    for _ in 0..60 {
        comp.send(&mc(800)).await;
        resumed = gcs
            .wait_msg(Duration::from_millis(100), |m| match m {
                MavMessage::STATUSTEXT(t) => t.text.to_str().ok().filter(|s| s.contains("live")).map(str::to_string),
                _ => None,
            })
            .await;
        if resumed.is_some() {
            break;
        }
    }
    assert!(resumed.is_some(), "a MANUAL_CONTROL stream is told live");
    assert!(v.stats().rejected_inputs > r1);
    v.shutdown().await.expect("stops");
}

#[tokio::test]
async fn tlog_records_both_directions_with_link_numbers() {
    init_tracing();
    let mut gcs = Client::bind(255, 190).await;
    let path = std::env::temp_dir().join(format!("auv-sitl-test-{}.tlog", std::process::id()));
    let mut cfg = config(&[&gcs]);
    cfg.tlog = Some(path.clone());
    let v = start(cfg).await;
    gcs.connect().await;
    assert_eq!(gcs.command(MavCmd::MAV_CMD_REQUEST_MESSAGE, [148.0, 0., 0., 0., 0., 0., 0.]).await, Some(0));
    v.shutdown().await.expect("stops");
    let bytes = std::fs::read(&path).expect("tlog written");
    let _ = std::fs::remove_file(&path);
    let (mut i, mut sent, mut received, mut last_ts) = (0usize, 0, 0, 0u64);
    while i + 8 < bytes.len() {
        let ts = u64::from_be_bytes(bytes[i..i + 8].try_into().expect("8 bytes"));
        let f = &bytes[i + 8..];
        let len = match f[0] {
            0xFD => 12 + usize::from(f[1]) + if f[2] & 1 != 0 { 13 } else { 0 },
            0xFE => 8 + usize::from(f[1]),
            other => panic!("record at {i}: magic {other:#x}"),
        };
        match ts & 3 {
            3 => sent += 1,
            0 => received += 1,
            l => panic!("link number {l} on a one-link vehicle"),
        }
        assert!(ts >= last_ts & !3, "monotonic");
        last_ts = ts;
        i += 8 + len;
    }
    assert_eq!(i, bytes.len(), "records tile the file");
    assert!(sent > 0 && received >= 2, "sent {sent} received {received}");
}

#[tokio::test]
async fn tcpin_serves_several_clients() {
    use auv_mavlink::frame::{Encoder, FrameScanner, ScanStats};
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    init_tracing();
    let mut cfg = config(&[]);
    cfg.links = vec![auv_sitl::vehicle::LinkSpec::TcpIn("127.0.0.1:0".into())];
    let v = start(cfg).await;
    let addr = v.local_addr(0).expect("bound");
    for n in 0..2u8 {
        let mut s = tokio::net::TcpStream::connect(addr).await.expect("connect");
        let mut enc = Encoder::new(255, 190 + n);
        let m = Client::command_long_msg(MavCmd::MAV_CMD_REQUEST_MESSAGE, [148.0, 0., 0., 0., 0., 0., 0.]);
        s.write_all(&enc.encode(&m)).await.expect("write");
        let (stats, mut sc, mut buf) = (ScanStats::default(), FrameScanner::new(), vec![0u8; 4096]);
        let deadline = tokio::time::Instant::now() + WAIT;
        let mut got = false;
        while !got {
            let k = tokio::time::timeout_at(deadline, s.read(&mut buf)).await.expect("in time").expect("read");
            assert!(k > 0, "connection open");
            let mut out = Vec::new();
            sc.push_stream(&buf[..k], &stats, &mut out);
            got = out.iter().any(|f| f.msgid == 148);
        }
    }
    v.shutdown().await.expect("stops");
}

#[tokio::test]
async fn statustext_flood_is_rate_limited_per_link_and_counted() {
    use auv_sitl::vehicle::statustext::{BURST, PER_S, QUEUE};
    init_tracing();
    let mut gcs = Client::bind(255, 190).await;
    let mut comp = Client::bind(1, 191).await;
    let v = start(config(&[&gcs, &comp])).await;
    gcs.connect().await;
    comp.connect().await;
    // 300 refused setpoints as fast as the socket takes them: each one is a "Rejected: ..." text.
    let t0 = std::time::Instant::now();
    for _ in 0..300 {
        comp.send(&thrust_setpoint(0, f32::NAN)).await;
    }
    // Collect until the queue has drained (it lets one out every 1/PER_S s).
    let mut texts = Vec::new();
    while let Some(t) = gcs
        .wait_msg(Duration::from_millis(1500), |m| match m {
            MavMessage::STATUSTEXT(t) => Some(t.text.to_str().unwrap_or("").to_string()),
            _ => None,
        })
        .await
    {
        texts.push(t);
    }
    let elapsed_s = t0.elapsed().as_secs_f64();
    let rejected = texts.iter().filter(|t| t.starts_with("Rejected")).count();
    let cap = BURST + PER_S * elapsed_s + 1.0;
    assert!(rejected as f64 <= cap, "{rejected} 'Rejected' texts in {elapsed_s:.2} s (cap {cap:.1}): {texts:?}");
    assert!(rejected >= BURST as usize, "the burst and the queue get through: {texts:?}");
    // Nothing unaccounted for: every refusal was shown, or counted in the one "dropped" notice.
    let dropped: usize =
        texts.iter().filter_map(|t| t.strip_suffix(" STATUSTEXT dropped (rate limit)")).map(|n| n.parse::<usize>().unwrap_or(0)).sum();
    assert_eq!(rejected + dropped, 300, "{rejected} shown + {dropped} dropped: {texts:?}");
    assert!(rejected <= BURST as usize + QUEUE + 1, "{texts:?}");
    let s = v.stats();
    assert_eq!(s.rejected_inputs, 300, "every refused setpoint is counted: {s:?}");
    // both links (gcs, companion) drop alike
    assert_eq!(s.statustext_dropped as usize, 2 * dropped, "{s:?}");
    v.shutdown().await.expect("stops");
}

#[tokio::test]
async fn a_mission_that_cannot_be_flown_stops_the_start() {
    init_tracing();
    let mut cfg = config(&[]);
    let mut items = table1_items();
    items[3].z = -250.0; // below the 200 m sea floor
    cfg.mission = Some(items);
    let Err(auv_sitl::vehicle::VehicleError::Mission(m)) = auv_sitl::vehicle::spawn(cfg).await else {
        panic!("the vehicle started with a mission it cannot fly")
    };
    assert!(m.contains("mission item 3") && m.contains("z (altitude) = -250") && m.contains("sea floor"), "{m}");
}
