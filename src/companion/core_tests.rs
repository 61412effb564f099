use super::*;
use crate::companion::estimator::PassThrough;

fn core(output: OutputMode, lockstep: bool) -> Core {
    let cfg = CoreConfig { sysid: Some(1), strategy: StrategyKind::Pid, output, lockstep };
    Core::new(cfg, params::defaults(), Box::new(PassThrough::default())).unwrap()
}
fn hdr(sys: u32, comp: u8) -> MavHeader {
    MavHeader { system_id: sys, component_id: comp, sequence: 0 }
}
fn att(t: u32, pitch: f32) -> MavMessage {
    MavMessage::ATTITUDE(ATTITUDE_DATA { time_boot_ms: t, roll: 0.0, pitch, yaw: 0.0, rollspeed: 0.0, pitchspeed: 0.0, yawspeed: 0.0 })
}
fn lpn(t: u32, vx: f32) -> MavMessage {
    MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA { time_boot_ms: t, x: 0.0, y: 0.0, z: 0.0, vx, vy: 0.0, vz: 0.0 })
}
fn setpoints(out: &[MavMessage]) -> Vec<&MavMessage> {
    out.iter()
        .filter(|m| {
            matches!(
                m,
                MavMessage::SET_ATTITUDE_TARGET(_)
                    | MavMessage::MANUAL_CONTROL(_)
                    | MavMessage::COMMAND_LONG(COMMAND_LONG_DATA { command: MavCmd::MAV_CMD_DO_CHANGE_SPEED, .. })
            )
        })
        .collect()
}

#[test]
fn heartbeat_identity_and_interval_requests_at_link_up() {
    let mut c = core(OutputMode::Thrust, false);
    let mut out = Vec::new();
    c.on_link_up(Instant::now(), &mut out);
    let hb = out.iter().find_map(|m| if let MavMessage::HEARTBEAT(h) = m { Some(h) } else { None }).unwrap();
    assert_eq!(hb.mavtype, MavType::MAV_TYPE_ONBOARD_CONTROLLER);
    assert_eq!(hb.autopilot, MavAutopilot::MAV_AUTOPILOT_INVALID);
    assert_eq!(hb.base_mode.bits(), 0);
    assert_eq!(hb.custom_mode, 0);
    assert_eq!(hb.system_status, MavState::MAV_STATE_ACTIVE);
    let req: Vec<_> = out
        .iter()
        .filter_map(|m| match m {
            MavMessage::COMMAND_LONG(d) if d.command == MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL => {
                Some((d.param1 as u32, d.param2, d.target_system, d.target_component))
            }
            _ => None,
        })
        .collect();
    assert_eq!(
        req,
        vec![(ATTITUDE_DATA::ID, 20000.0, 1, 1), (LOCAL_POSITION_NED_DATA::ID, 20000.0, 1, 1), (SERVO_OUTPUT_RAW_DATA::ID, 20000.0, 1, 1)]
    );
    assert_eq!(STREAMS, [30, 32, 36]);
}

#[test]
fn only_the_configured_vehicle_is_used_and_bad_samples_are_rejected() {
    let mut c = core(OutputMode::Thrust, true);
    let now = Instant::now();
    let mut out = Vec::new();
    c.on_frame(&hdr(2, 1), &att(20, 0.0), now, &mut out); // other vehicle
    c.on_frame(&hdr(1, 190), &att(20, 0.0), now, &mut out); // a GCS on our sysid
    assert_eq!(c.stats().ignored_foreign, 2);
    assert!(out.is_empty());
    // the tick's ATTITUDE first (the vehicle's order): a velocity before any ATTITUDE has no clock
    // to be judged by (`timegate`)
    c.on_frame(&hdr(1, 1), &att(20, 0.0), now, &mut out);
    c.on_frame(&hdr(1, 1), &lpn(20, 2.0), now, &mut out);
    assert_eq!(setpoints(&out).len(), 1);
    c.on_frame(&hdr(1, 1), &att(40, f32::NAN), now, &mut out);
    c.on_frame(&hdr(1, 1), &lpn(40, f32::INFINITY), now, &mut out);
    c.on_frame(&hdr(1, 1), &att(10, 0.0), now, &mut out); // backwards
    assert_eq!(c.stats().rejected_samples, 3);
    assert_eq!(c.stats().control_steps, 1);
    // dt from vehicle time: x̂ = y (pass-through) with u = 2 m/s
    c.on_frame(&hdr(1, 1), &att(60, 0.0), now, &mut out);
    let s = c.last_control().unwrap();
    assert_eq!(s.time_boot_ms, 60);
    assert!((s.x_hat[0] - 2.0).abs() < 1e-6);
}

#[test]
fn setpoint_encodings_and_lockstep_echo_of_time_boot_ms() {
    let now = Instant::now();
    for mode in [OutputMode::Thrust, OutputMode::ManualControl, OutputMode::Speed] {
        let mut c = core(mode, true);
        let mut out = Vec::new();
        c.on_frame(&hdr(1, 1), &lpn(1000, 1.9), now, &mut out);
        c.on_frame(&hdr(1, 1), &att(1000, 0.0), now, &mut out);
        c.on_frame(&hdr(1, 1), &att(1020, 0.0), now, &mut out);
        let thrust = c.last_control().unwrap().out.thrust_n;
        let u_com = c.last_control().unwrap().out.u_com_mps;
        assert!(thrust > 0.0);
        let sp = setpoints(&out);
        assert_eq!(sp.len(), 2, "{mode:?}: one setpoint per ATTITUDE in lockstep");
        match sp[1] {
            MavMessage::SET_ATTITUDE_TARGET(d) => {
                assert_eq!(d.time_boot_ms, 1020);
                assert!(d.type_mask.contains(
                    AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_THRUST_BODY_SET
                        | AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE
                ));
                assert_eq!(d.type_mask.bits(), 1 | 2 | 4 | 32 | 128, "body rates, attitude ignored; thrust_body set");
                assert!((f64::from(d.thrust_body[0]) - thrust / 2000.0).abs() < 1e-6);
                assert_eq!((d.target_system, d.target_component), (1, 1));
            }
            MavMessage::MANUAL_CONTROL(d) => {
                assert_eq!(d.x, (thrust / 2000.0 * 1000.0).round() as i16);
                assert_eq!(d.target, 1);
            }
            MavMessage::COMMAND_LONG(d) => {
                assert_eq!((d.param1, d.param3), (1.0, -1.0));
                assert!((f64::from(d.param2) - u_com).abs() < 1e-6);
                assert_eq!((d.target_system, d.target_component), (1, 1));
            }
            other => panic!("{other:?}"),
        }
    }
}

#[test]
fn missing_or_slow_streams_are_requested_again() {
    let mut c = core(OutputMode::Thrust, false);
    let t0 = Instant::now();
    let mut out = Vec::new();
    c.on_link_up(t0, &mut out);
    out.clear();
    for k in 1..=100u32 {
        c.on_frame(&hdr(1, 1), &att(20 * k, 0.0), t0, &mut out); // ATTITUDE at 50 Hz
        if k % 10 == 0 {
            c.on_frame(&hdr(1, 1), &lpn(20 * k, 2.0), t0, &mut out); // LPN at 5 Hz only
        }
    }
    out.clear();
    c.on_timer(t0 + Duration::from_secs(2), &mut out);
    let mut ids: Vec<u32> = out
        .iter()
        .filter_map(|m| match m {
            MavMessage::COMMAND_LONG(d) if d.command == MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL => Some(d.param1 as u32),
            _ => None,
        })
        .collect();
    ids.sort();
    assert_eq!(
        ids,
        vec![LOCAL_POSITION_NED_DATA::ID, SERVO_OUTPUT_RAW_DATA::ID],
        "LOCAL_POSITION_NED too slow, SERVO_OUTPUT_RAW missing, ATTITUDE fine"
    );
}

#[test]
fn setpoint_rate_follows_spd_sp_hz_on_vehicle_time() {
    let mut c = core(OutputMode::Thrust, false);
    c.params.set("SPD_SP_HZ", 10.0).unwrap();
    let now = Instant::now();
    let mut out = Vec::new();
    for k in 1..=50u32 {
        c.on_frame(&hdr(1, 1), &att(20 * k, 0.0), now, &mut out);
    }
    assert_eq!(setpoints(&out).len(), 10, "1 s of vehicle time at 10 Hz");
}

#[test]
fn stale_telemetry_stops_commanding_once_and_resumes() {
    let mut c = core(OutputMode::Thrust, false);
    let t0 = Instant::now();
    let mut out = Vec::new();
    c.on_frame(&hdr(1, 1), &att(20, 0.0), t0, &mut out);
    assert_eq!(c.state(), LinkState::Commanding);
    out.clear();
    for k in 1..=40 {
        c.on_timer(t0 + Duration::from_millis(50 * k), &mut out);
    }
    let texts: Vec<_> =
        out.iter().filter_map(|m| if let MavMessage::STATUSTEXT(s) = m { s.text.to_str().ok().map(String::from) } else { None }).collect();
    assert_eq!(texts.len(), 1, "{texts:?}");
    assert!(texts[0].contains("setpoints stopped"));
    assert_eq!(c.state(), LinkState::Stale);
    out.clear();
    c.on_frame(&hdr(1, 1), &att(5000, 0.0), t0 + Duration::from_secs(3), &mut out);
    assert_eq!(c.state(), LinkState::Commanding);
    assert!(out.iter().any(|m| matches!(m, MavMessage::STATUSTEXT(s) if s.text.to_str().is_ok_and(|t| t.contains("resumed")))));
    assert_eq!((c.stats().stale_events, c.stats().resumes), (1, 1));
}

#[test]
fn params_served_as_component_191_and_refused_sets_echo_the_current_value() {
    let mut c = core(OutputMode::Thrust, false);
    let mut out = Vec::new();
    let set = |v: f32| {
        MavMessage::PARAM_SET(PARAM_SET_DATA {
            param_value: v,
            target_system: 1,
            target_component: 0,
            param_id: CharArray::from("SPD_U_MAX"),
            param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
        })
    };
    c.on_frame(&hdr(255, 190), &set(1.0), Instant::now(), &mut out); // below u_min 1.8: inconsistent
    let MavMessage::PARAM_VALUE(p) = &out[0] else { panic!("{out:?}") };
    assert_eq!(p.param_value, 2.5);
    c.on_frame(&hdr(255, 190), &set(2.4), Instant::now(), &mut out);
    let MavMessage::PARAM_VALUE(p) = &out[1] else { panic!("{out:?}") };
    assert!((p.param_value - 2.4).abs() < 1e-6);
    assert_eq!(c.stats().param_sets_refused, 1);
    assert_eq!(c.stats().ignored_foreign, 0, "served, not ignored");
}

#[test]
fn param_sets_apply_as_the_table_row_says() {
    let mut c = core(OutputMode::Thrust, false);
    let mut out = Vec::new();
    let set = |name: &str, v: f32| {
        MavMessage::PARAM_SET(PARAM_SET_DATA {
            param_value: v,
            target_system: 1,
            target_component: COMPANION_COMPID,
            param_id: CharArray::from(name),
            param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
        })
    };
    // a `start` row: stored and echoed, the running observer keeps what it read
    c.on_frame(&hdr(255, 190), &set("OBS_GAMMA_A", 0.4), Instant::now(), &mut out);
    assert!(
        matches!(&out[..], [MavMessage::PARAM_VALUE(p), MavMessage::STATUSTEXT(t)]
            if (p.param_value - 0.4).abs() < 1e-6 && t.text.to_str() == Ok("auvspeed: OBS_GAMMA_A set, restart to apply")),
        "{out:?}"
    );
    assert!(!P::OBS_GAMMA_A.def().live);
    // a live speed row rebuilds the controller with the new value
    out.clear();
    c.on_frame(&hdr(255, 190), &set("SPD_CRUISE", 2.2), Instant::now(), &mut out);
    assert!((c.speed.params().spd_cruise_mps - 2.2).abs() < 1e-6);
    // a live rate row is read where it is used
    c.on_frame(&hdr(255, 190), &set("SPD_SP_HZ", 10.0), Instant::now(), &mut out);
    assert_eq!(c.p(P::SPD_SP_HZ), 10.0);
    assert_eq!(c.stats().param_sets_refused, 0);
}

#[test]
fn mavftp_to_191_is_naked_at_once_and_other_targets_ignored() {
    let mut c = core(OutputMode::Thrust, false);
    let mut out = Vec::new();
    let ftp = |tc: u8| {
        let mut payload = [0u8; 251];
        payload[0..2].copy_from_slice(&41u16.to_le_bytes());
        payload[2] = 3; // session
        payload[3] = 4; // OpenFileRO "@PARAM/param.pck"
        payload[12..28].copy_from_slice(b"@PARAM/param.pck");
        MavMessage::FILE_TRANSFER_PROTOCOL(FILE_TRANSFER_PROTOCOL_DATA {
            target_network: 0,
            target_system: 1,
            target_component: tc,
            payload,
        })
    };
    c.on_frame(&hdr(255, 230), &ftp(COMPANION_COMPID), Instant::now(), &mut out);
    let [MavMessage::FILE_TRANSFER_PROTOCOL(r)] = out.as_slice() else { panic!("want one FTP NAK, got {out:?}") };
    assert_eq!((r.target_system, r.target_component), (255, 230));
    assert_eq!(u16::from_le_bytes([r.payload[0], r.payload[1]]), 42, "seq + 1");
    assert_eq!(&r.payload[2..6], &[3, 129, 1, 4], "session, NAK, size 1, req_opcode");
    assert_eq!(r.payload[12], 10, "FileNotFound");
    out.clear();
    c.on_frame(&hdr(255, 230), &ftp(AUTOPILOT_COMPID), Instant::now(), &mut out);
    assert!(out.is_empty(), "FTP for the autopilot is not ours to answer: {out:?}");
}

#[test]
fn one_spoofed_time_jump_is_rejected_and_a_restart_needs_three_samples() {
    let mut c = core(OutputMode::Thrust, false);
    let now = Instant::now();
    let mut out = Vec::new();
    for t in [5000, 5020, 5040] {
        c.on_frame(&hdr(1, 1), &att(t, 0.0), now, &mut out);
        c.on_frame(&hdr(1, 1), &lpn(t, 2.0), now, &mut out);
    }
    assert_eq!(c.stats().control_steps, 3);
    // one ATTITUDE far ahead (the red-team probe's 4e9): rejected, the timeline goes on
    c.on_frame(&hdr(1, 1), &att(4_000_000_000, 0.0), now, &mut out);
    c.on_frame(&hdr(1, 1), &att(5060, 0.0), now, &mut out);
    c.on_frame(&hdr(1, 1), &att(5080, 0.0), now, &mut out);
    assert_eq!(c.stats().rejected_samples, 1);
    assert_eq!(c.stats().control_steps, 5);
    assert_eq!(c.last_control().unwrap().time_boot_ms, 5080);
    // a vehicle restart: held for two samples, believed on the third
    for (t, steps) in [(20, 5), (40, 5), (60, 6), (80, 7)] {
        c.on_frame(&hdr(1, 1), &att(t, 0.0), now, &mut out);
        assert_eq!(c.stats().control_steps, steps, "at t = {t}");
    }
    assert_eq!(c.stats().rejected_samples, 3);
    assert_eq!(c.last_control().unwrap().time_boot_ms, 80);
}

#[test]
fn the_resume_text_says_how_long_telemetry_was_gone() {
    let mut c = core(OutputMode::Thrust, false);
    let t0 = Instant::now();
    let mut out = Vec::new();
    c.on_frame(&hdr(1, 1), &att(20, 0.0), t0, &mut out);
    assert_eq!(c.state(), LinkState::Commanding);
    c.on_timer(t0 + Duration::from_millis(1500), &mut out);
    assert_eq!(c.state(), LinkState::Stale);
    out.clear();
    c.on_frame(&hdr(1, 1), &att(40, 0.0), t0 + Duration::from_millis(16_200), &mut out);
    let texts: Vec<String> = out
        .iter()
        .filter_map(|m| if let MavMessage::STATUSTEXT(s) = m { Some(s.text.to_str().unwrap_or("").to_string()) } else { None })
        .collect();
    assert_eq!(texts, ["auvspeed: telemetry resumed after 16.2 s gap"]);
}

fn servo(t_ms: u32) -> MavMessage {
    MavMessage::SERVO_OUTPUT_RAW(SERVO_OUTPUT_RAW_DATA {
        time_usec: t_ms.wrapping_mul(1000),
        servo1_raw: 1500,
        servo2_raw: 1500,
        servo3_raw: 1400,
        ..Default::default()
    })
}

/// Lockstep under loss (control.rs module docs): once the vehicle has sent a whole tick, a setpoint
/// waits for its tick's LOCAL_POSITION_NED and SERVO_OUTPUT_RAW; a lost one is recovered from the
/// vehicle's resend of the whole tick, and the steps see what they would have seen without loss.
#[test]
fn lockstep_setpoints_wait_for_the_whole_tick_and_a_resent_tick_completes_it() {
    let now = Instant::now();
    let v = hdr(1, 1);
    // lossless: ATT, LPN, SRV per tick
    let run = |lose_lpn_of: Option<u32>| {
        let mut c = core(OutputMode::Thrust, true);
        let mut sent = Vec::new();
        for k in 0..6u32 {
            let t = 1000 + 20 * k;
            let mut out = Vec::new();
            c.on_frame(&v, &att(t, 0.0), now, &mut out);
            if lose_lpn_of != Some(t) {
                c.on_frame(&v, &lpn(t, 1.0 + 0.1 * k as f32), now, &mut out);
            }
            c.on_frame(&v, &servo(t), now, &mut out);
            if lose_lpn_of == Some(t) {
                assert!(setpoints(&out).is_empty() || k == 0, "tick {t}: the setpoint waits for the lost LOCAL_POSITION_NED");
                // the vehicle's resend of the tick: ATT (a repeat), LPN, SRV
                c.on_frame(&v, &att(t, 0.0), now, &mut out);
                c.on_frame(&v, &lpn(t, 1.0 + 0.1 * k as f32), now, &mut out);
                c.on_frame(&v, &servo(t), now, &mut out);
            }
            let sp = setpoints(&out);
            assert_eq!(sp.len(), 1, "tick {t}: one answer ({out:?})");
            sent.push((sp[0].clone(), c.last_control().unwrap().x_hat));
        }
        (sent, c.stats())
    };
    let (clean, s0) = run(None);
    assert_eq!((s0.setpoints_held, s0.setpoints_abandoned), (0, 0));
    let (lossy, s1) = run(Some(1060));
    assert_eq!(clean, lossy, "the recovered tick leaves every step and setpoint as without loss");
    assert_eq!((s1.setpoints_held, s1.setpoints_abandoned, s1.duplicate_samples), (1, 0, 1));
}

#[test]
fn lockstep_steps_use_samples_older_than_their_attitude_even_when_reordered() {
    let now = Instant::now();
    let v = hdr(1, 1);
    let mut c = core(OutputMode::Thrust, true);
    let mut out = Vec::new();
    for (t, u) in [(1000, 1.0), (1020, 2.0)] {
        c.on_frame(&v, &att(t, 0.0), now, &mut out);
        c.on_frame(&v, &lpn(t, u), now, &mut out);
        c.on_frame(&v, &servo(t), now, &mut out);
    }
    // tick 1040's velocity overtakes its ATTITUDE: the step still uses tick 1020's (2 m/s)
    c.on_frame(&v, &lpn(1040, 3.0), now, &mut out);
    c.on_frame(&v, &att(1040, 0.0), now, &mut out);
    assert!((c.last_control().unwrap().x_hat[0] - 2.0).abs() < 1e-6);
    c.on_frame(&v, &servo(1040), now, &mut out);
    assert_eq!(setpoints(&out).len(), 3, "the tick is whole: answered");
}

#[test]
fn a_vehicle_that_stops_sending_whole_ticks_is_not_waited_for_forever() {
    let now = Instant::now();
    let v = hdr(1, 1);
    let mut c = core(OutputMode::Thrust, true);
    let mut out = Vec::new();
    c.on_frame(&v, &att(1000, 0.0), now, &mut out);
    c.on_frame(&v, &lpn(1000, 1.0), now, &mut out);
    c.on_frame(&v, &servo(1000), now, &mut out); // whole: holding armed
    let mut n = 0;
    for k in 1..=(control::HOLD_GIVE_UP + 2) {
        c.on_frame(&v, &att(1000 + 20 * k, 0.0), now, &mut out); // ATTITUDE only
        n += 1;
    }
    let s = c.stats();
    assert_eq!(s.setpoints_abandoned, u64::from(control::HOLD_GIVE_UP));
    // tick 1000 (before holding), then, after giving up, every ATTITUDE at once again
    assert_eq!(setpoints(&out).len(), 1 + n - control::HOLD_GIVE_UP as usize);
}

#[test]
fn a_local_position_far_off_the_attitude_timeline_is_rejected_and_later_ones_still_count() {
    let now = Instant::now();
    let v = hdr(1, 1);
    let mut c = core(OutputMode::Thrust, false);
    let mut out = Vec::new();
    c.on_frame(&v, &att(1000, 0.0), now, &mut out);
    c.on_frame(&v, &lpn(4_000_000_000, 9.0), now, &mut out); // a spoof far in the future
    assert_eq!(c.stats().rejected_samples, 1);
    c.on_frame(&v, &lpn(1000, 2.0), now, &mut out);
    c.on_frame(&v, &att(1020, 0.0), now, &mut out);
    assert!((c.last_control().unwrap().x_hat[0] - 2.0).abs() < 1e-6, "the real velocity is used");
    assert_eq!(c.stats().rejected_samples, 1);
}

#[test]
fn in_lockstep_a_repeated_jumped_tick_confirms_the_new_timeline() {
    let now = Instant::now();
    let v = hdr(1, 1);
    let mut c = core(OutputMode::Thrust, true);
    let mut out = Vec::new();
    for t in [1000, 1020, 1040] {
        c.on_frame(&v, &att(t, 0.0), now, &mut out);
    }
    let before = setpoints(&out).len();
    // the vehicle ran ahead while we were away and now waits on t = 9000, resending it
    for _ in 0..control::TIME_JUMP_CONFIRM {
        c.on_frame(&v, &att(9000, 0.0), now, &mut out);
    }
    assert_eq!(c.last_control().unwrap().time_boot_ms, 9000, "accepted after {} copies", control::TIME_JUMP_CONFIRM);
    assert_eq!(setpoints(&out).len(), before + 1, "and answered");
    // free-run: copies of one sample do not confirm a jump
    let mut f = core(OutputMode::Thrust, false);
    f.on_frame(&v, &att(1000, 0.0), now, &mut out);
    for _ in 0..5 {
        f.on_frame(&v, &att(9000, 0.0), now, &mut out);
    }
    assert_eq!(f.last_control().unwrap().time_boot_ms, 1000);
}

#[test]
fn a_missing_stream_is_asked_for_again_soon_then_at_the_normal_period() {
    let requests = |out: &[MavMessage]| {
        out.iter().filter(|m| matches!(m, MavMessage::COMMAND_LONG(d) if d.command == MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL)).count()
    };
    let mut c = core(OutputMode::Thrust, false);
    let t0 = Instant::now();
    let mut out = Vec::new();
    c.on_link_up(t0, &mut out);
    assert_eq!(requests(&out), 3);
    // no telemetry (the requests were lost): again after SPD_REQ_S / 4 = 0.5 s, not 2 s
    let mut at = |s: f64| {
        let mut o = Vec::new();
        c.on_timer(t0 + Duration::from_secs_f64(s), &mut o);
        requests(&o)
    };
    assert_eq!(at(0.4), 0);
    assert_eq!(at(0.55), 3, "a quarter of SPD_REQ_S after a slow check");
    // after FAST_RECHECKS fast ones, the normal period
    let mut t = 0.55;
    for _ in 1..FAST_RECHECKS {
        t += 0.55;
        assert_eq!(at(t), 3);
    }
    assert_eq!(at(t + 0.55), 0, "back to SPD_REQ_S");
    assert_eq!(at(t + 2.05), 3);
}

/// Error-budget hooks: τ of the newest SERVO_OUTPUT_RAW is replaced only for that sample's time
/// and only by finite values; a known current must be finite.
#[test]
fn budget_hooks_replace_only_what_they_name() {
    let now = Instant::now();
    let mut c = core(OutputMode::Thrust, true);
    let mut out = Vec::new();
    assert!(!c.replace_actuators(1_000_000, Vector3::new(1.0, 0.0, 0.0)), "nothing received yet");
    c.on_frame(&hdr(1, 1), &servo(1000), now, &mut out);
    let decoded = c.tau.map(|(_, t)| t).unwrap();
    assert_eq!(decoded[0], 800.0, "servo3 1400 µs");
    assert!(!c.replace_actuators(1_020_000, Vector3::new(801.5, 0.0, 0.0)), "another tick's time");
    assert!(!c.replace_actuators(1_000_000, Vector3::new(f64::NAN, 0.0, 0.0)), "non-finite");
    assert_eq!(c.tau.map(|(_, t)| t), Some(decoded));
    assert!(c.replace_actuators(1_000_000, Vector3::new(801.5, 0.01, -0.02)));
    assert_eq!(c.tau, Some((1_000_000, Vector3::new(801.5, 0.01, -0.02))));

    assert!(!c.set_known_current(Some([f64::NAN, 0.0, 0.0])));
    assert_eq!(c.known_current_ned, None);
    assert!(c.set_known_current(Some([0.5, 0.0, 0.0])));
    assert_eq!(c.known_current_ned, Some([0.5, 0.0, 0.0]));
    assert!(c.set_known_current(None));
    assert_eq!(c.known_current_ned, None);
}

/// The LOCAL_POSITION_NED path passes the same time gate as the DVL's (`timegate`): a sample
/// before the first ATTITUDE (u32::MAX ms) or dated ahead of the clock is rejected and does not
/// become the reference; the same time with other values is a duplicate, rejected.
#[test]
fn local_position_passes_the_time_gate() {
    let mut c = core(OutputMode::Thrust, false);
    let now = Instant::now();
    let mut out = Vec::new();
    c.on_frame(&hdr(1, 1), &lpn(u32::MAX, 9.0), now, &mut out);
    c.on_frame(&hdr(1, 1), &att(1000, 0.0), now, &mut out);
    c.on_frame(&hdr(1, 1), &lpn(1990, 9.0), now, &mut out);
    assert_eq!(c.stats().rejected_samples, 2);
    c.on_frame(&hdr(1, 1), &lpn(1000, 2.0), now, &mut out);
    c.on_frame(&hdr(1, 1), &lpn(1000, 2.0), now, &mut out); // a repeat: nothing
    c.on_frame(&hdr(1, 1), &lpn(1000, 3.0), now, &mut out); // a duplicate: rejected
    assert_eq!(c.stats().rejected_samples, 3);
    c.on_frame(&hdr(1, 1), &att(1020, 0.0), now, &mut out);
    assert!((c.last_control().unwrap().x_hat[0] - 2.0).abs() < 1e-6, "{:?}", c.last_control());
}

/// `SPD_VEL_SRC` is a `start` row: applied at once, a PARAM_SET would make the thrust jump with
/// the gyros-only gains never loaded, and 0.5 is no value of an enum. So: stored and reported, a
/// STATUSTEXT says a restart applies it, the running companion keeps its source; 0.5
/// is refused and the stored value echoed. A live row still applies at once.
#[test]
fn a_start_row_set_over_mavlink_applies_at_the_next_start() {
    let mut c = core(OutputMode::Thrust, false);
    let now = Instant::now();
    let mut out = Vec::new();
    let set = |name: &str, v: f32| {
        MavMessage::PARAM_SET(PARAM_SET_DATA {
            param_value: v,
            target_system: 1,
            target_component: COMPANION_COMPID,
            param_id: CharArray::from(name),
            param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
        })
    };
    c.on_frame(&hdr(255, 190), &set("SPD_VEL_SRC", 1.0), now, &mut out);
    assert!(
        matches!(&out[..], [MavMessage::PARAM_VALUE(p), MavMessage::STATUSTEXT(t)]
            if p.param_value == 1.0 && t.text.to_str() == Ok("auvspeed: SPD_VEL_SRC set, restart to apply")),
        "{out:?}"
    );
    assert_eq!(c.params().get(P::SPD_VEL_SRC as usize), Some(1.0), "stored");
    assert!(!c.dvl_source(), "the running companion keeps the autopilot's velocity");
    // it still flies on LOCAL_POSITION_NED, and the DVL is not fused
    c.on_frame(&hdr(1, 1), &att(1000, 0.0), now, &mut out);
    c.on_frame(&hdr(1, 1), &lpn(1000, 2.0), now, &mut out);
    c.on_frame(&hdr(1, 1), &att(1020, 0.0), now, &mut out);
    assert!((c.last_control().unwrap().x_hat[0] - 2.0).abs() < 1e-6);
    // an enum takes whole numbers: 0.5 refused, the stored value echoed
    out.clear();
    c.on_frame(&hdr(255, 190), &set("SPD_VEL_SRC", 0.5), now, &mut out);
    assert!(matches!(&out[..], [MavMessage::PARAM_VALUE(p)] if p.param_value == 1.0), "{out:?}");
    assert_eq!(c.stats().param_sets_refused, 1);
    // set back to the running value: nothing to restart for
    out.clear();
    c.on_frame(&hdr(255, 190), &set("SPD_VEL_SRC", 0.0), now, &mut out);
    assert!(matches!(&out[..], [MavMessage::PARAM_VALUE(p)] if p.param_value == 0.0), "{out:?}");
    // a live row: at once
    c.on_frame(&hdr(255, 190), &set("SPD_DVL_QMIN", 30.0), now, &mut out);
    assert_eq!(c.p(P::SPD_DVL_QMIN), 30.0);
}
