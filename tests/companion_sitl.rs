#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test
//! The companion against the in-process auv-sitl over real UDP on loopback (ephemeral ports):
//! - it holds its setpoint stream and the vehicle reports it live (STATUSTEXT "companion speed
//!   setpoints live", the vehicle's speed authority switching to the companion);
//! - a ground station (`auv_mavlink::gcs`, the one the demo uses: a plain tokio UDP socket) reads,
//!   sets and lists companion parameters THROUGH the vehicle's router; an out-of-range PARAM_SET
//!   is refused and the current value echoed;
//! - a companion killed mid-mission makes the vehicle fall back (STATUSTEXT "... stale");
//! - in lockstep the vehicle advances on the companion's setpoints (no wall-clock timeouts).
//!
//! Every wait is bounded; run with `cargo test -p auvspeed --test companion_sitl -- --nocapture`.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use auv_sitl::vehicle::{LinkSpec, Pace, VehicleConfig, VehicleHandle};
use auvspeed::companion::{self, CompanionConfig, LinkState};
use auvspeed::link::ConnectUrl;
use mavlink::MavHeader;
use mavlink::dialects::common::*;
use mavlink::types::CharArray;

fn vehicle_file() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("params/vehicles/nps_auv.toml")
}

/// Vehicle with link 0 = companion (udpin), link 1 = GCS (udpin), flying Table 1 from t = 0.
async fn start_vehicle(pace: Pace, lockstep: Option<Duration>, duration_s: Option<f64>) -> VehicleHandle {
    let links = vec![LinkSpec::UdpIn("127.0.0.1:0".into()), LinkSpec::UdpIn("127.0.0.1:0".into())];
    let sim = VehicleConfig::default_sim(vehicle_file());
    let home = sim.home;
    let mut cfg = VehicleConfig::new(links, sim);
    cfg.pace = pace;
    cfg.lockstep = lockstep;
    cfg.duration_s = duration_s;
    cfg.mission = Some(auv_sitl::sim::table1_mission(&home).expect("Table 1 mission"));
    cfg.start_mission = true;
    auv_sitl::vehicle::spawn(cfg).await.expect("vehicle spawn")
}

fn companion_cfg(vehicle: &VehicleHandle) -> CompanionConfig {
    let port = vehicle.local_addr(0).expect("companion link address").port();
    let url: ConnectUrl = format!("udpout:127.0.0.1:{port}").parse().expect("url");
    let mut c = CompanionConfig::new(url);
    c.vehicle = vehicle_file();
    c
}

/// A minimal ground station: sysid 255, compid 190; the shared `auv_mavlink::gcs::Gcs`, heartbeating
/// every 0.5 s while it waits.
struct Gcs(auv_mavlink::gcs::Gcs);

impl Gcs {
    async fn new(peer: SocketAddr) -> Gcs {
        let mut g = auv_mavlink::gcs::Gcs::bind_loopback(255, 190).await.expect("bind");
        g.set_peer(peer);
        g.set_heartbeat_interval(Some(Duration::from_millis(500)));
        Gcs(g)
    }
    async fn send(&mut self, msg: &MavMessage) {
        self.0.send(msg).await.expect("send");
    }
    async fn heartbeat(&mut self) {
        self.0.heartbeat().await.expect("heartbeat");
    }
    /// Receives until `f` returns Some, or `within` passes (then None). Heartbeats every 0.5 s.
    async fn until<T>(&mut self, within: Duration, mut f: impl FnMut(&MavHeader, &MavMessage) -> Option<T>) -> Option<T> {
        self.0.wait_for(within, |rx| rx.msg.as_ref().and_then(|m| f(&rx.header(), m))).await.expect("receive")
    }
}

fn statustext(m: &MavMessage) -> Option<String> {
    match m {
        MavMessage::STATUSTEXT(s) => s.text.to_str().ok().map(str::to_string),
        _ => None,
    }
}

fn param_from_191(h: &MavHeader, m: &MavMessage) -> Option<PARAM_VALUE_DATA> {
    match m {
        MavMessage::PARAM_VALUE(p) if h.system_id == 1 && h.component_id == 191 => Some(p.clone()),
        _ => None,
    }
}

fn param_set(name: &str, v: f32) -> MavMessage {
    MavMessage::PARAM_SET(PARAM_SET_DATA {
        param_value: v,
        target_system: 1,
        target_component: 191,
        param_id: CharArray::from(name),
        param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
    })
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn companion_is_live_serves_params_through_the_vehicle_and_its_death_triggers_the_fallback() {
    let vehicle = start_vehicle(Pace::RealTime(2.0), None, None).await;
    let mut gcs = Gcs::new(vehicle.local_addr(1).expect("gcs link")).await;
    gcs.heartbeat().await;
    let comp = companion::spawn(companion_cfg(&vehicle)).await.expect("companion spawn");

    // 1. the vehicle reports the companion live
    let live = gcs.until(Duration::from_secs(10), |_, m| statustext(m).filter(|t| t.contains("companion speed setpoints live"))).await;
    assert!(live.is_some(), "no 'companion speed setpoints live' STATUSTEXT; companion stats {:?}", comp.stats());
    let s0 = comp.stats();
    let snap0 = comp.snapshot();
    assert_eq!(snap0.state, Some(LinkState::Commanding));
    let t0_ms = snap0.last.expect("control output").time_boot_ms;
    // 2. the stream is held: SPD_SP_HZ (50 Hz) setpoints per *simulated* second, whatever the load
    tokio::time::sleep(Duration::from_secs(1)).await;
    let s1 = comp.stats();
    let sim_s = f64::from(comp.snapshot().last.expect("control output").time_boot_ms - t0_ms) * 1e-3;
    let per_s = (s1.setpoints_sent - s0.setpoints_sent) as f64 / sim_s;
    assert!(sim_s > 0.2 && per_s >= 45.0, "{per_s:.1} setpoints per simulated second over {sim_s:.2} s: {s1:?}");
    assert!(s1.observer_updates > 0 && s1.control_steps > 0, "{s1:?}");
    let snap = comp.snapshot().last.expect("control output");
    assert!(snap.out.thrust_n.is_finite() && snap.out.thrust_n >= 0.0 && snap.out.thrust_n <= 2000.0, "{snap:?}");
    assert!((1.8..=2.5).contains(&snap.out.u_com_mps), "{snap:?}");
    println!("companion after the live check: {s1:?}\nlast output: {snap:?}");

    // the GCS can plot x̂, σ and u_com: NAMED_VALUE_FLOAT from 1/191 reach it through the router
    let mut names = std::collections::BTreeMap::new();
    let _ = gcs
        .until(Duration::from_secs(3), |h, m| {
            if let MavMessage::NAMED_VALUE_FLOAT(n) = m
                && (h.system_id, h.component_id) == (1, 191)
                && let Ok(name) = n.name.to_str()
            {
                names.insert(name.to_string(), n.value);
            }
            (names.len() >= 8).then_some(())
        })
        .await;
    for k in ["SPD_U", "SPD_V", "SPD_W", "SPD_Q", "SPD_R", "SPD_SIGMA", "SPD_UCOM", "SPD_THR"] {
        assert!(names.contains_key(k), "NAMED_VALUE_FLOAT {k} not seen by the GCS: {names:?}");
    }
    assert!((1.8..=2.5).contains(&names["SPD_UCOM"]), "{names:?}");

    // 3. a GCS reads a companion parameter through the vehicle
    gcs.send(&MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
        param_index: -1,
        target_system: 1,
        target_component: 191,
        param_id: CharArray::from("SPD_CRUISE"),
    }))
    .await;
    let p = gcs.until(Duration::from_secs(3), param_from_191).await.expect("PARAM_VALUE from 1/191");
    assert_eq!(p.param_id.to_str().ok(), Some("SPD_CRUISE"));
    assert_eq!(p.param_value, 2.0);
    assert_eq!(p.param_type, MavParamType::MAV_PARAM_TYPE_REAL32);
    let count = usize::from(p.param_count);
    assert_eq!(count, auvspeed::params::TABLE.len());

    // 4. ... and sets it
    gcs.send(&param_set("SPD_CRUISE", 2.2)).await;
    let p = gcs
        .until(Duration::from_secs(3), |h, m| param_from_191(h, m).filter(|p| p.param_id.to_str() == Ok("SPD_CRUISE")))
        .await
        .expect("PARAM_VALUE echo");
    assert_eq!(p.param_value, 2.2);

    // 5. out of range: refused, the current value echoed
    gcs.send(&param_set("SPD_CRUISE", 40.0)).await;
    let p = gcs
        .until(Duration::from_secs(3), |h, m| param_from_191(h, m).filter(|p| p.param_id.to_str() == Ok("SPD_CRUISE")))
        .await
        .expect("PARAM_VALUE echo of the refused set");
    assert_eq!(p.param_value, 2.2, "refused set must echo the value in force");
    assert!(comp.stats().param_sets_refused >= 1);
    // a param_type that is no MAV_PARAM_TYPE (0): it does not decode; the companion answers as the
    // vehicle does, PARAM_ERROR TYPE_UNSUPPORTED and the value in force (before: no answer at all)
    let raw = gcs.0.enc.encode_patched(&param_set("SPD_CRUISE", 2.4), 23, |p| p[22] = 0);
    gcs.0.send_bytes(&raw).await.expect("send");
    let e = gcs
        .until(Duration::from_secs(3), |h, m| match m {
            MavMessage::PARAM_ERROR(e) if (h.system_id, h.component_id) == (1, 191) => Some(e.clone()),
            _ => None,
        })
        .await
        .expect("PARAM_ERROR from 1/191");
    assert_eq!((e.error, e.target_system, e.target_component), (MavParamError::MAV_PARAM_ERROR_TYPE_UNSUPPORTED, 255, 190));
    assert_eq!(e.param_id.to_str(), Ok("SPD_CRUISE"));
    let p = gcs
        .until(Duration::from_secs(3), |h, m| param_from_191(h, m).filter(|p| p.param_id.to_str() == Ok("SPD_CRUISE")))
        .await
        .expect("PARAM_VALUE with the value in force");
    assert_eq!(p.param_value, 2.2, "nothing set");
    // an inconsistent one (u_min above u_max) too
    gcs.send(&param_set("SPD_U_MIN", 2.9)).await;
    let p = gcs
        .until(Duration::from_secs(3), |h, m| param_from_191(h, m).filter(|p| p.param_id.to_str() == Ok("SPD_U_MIN")))
        .await
        .expect("PARAM_VALUE echo of SPD_U_MIN");
    assert!((p.param_value - 1.8).abs() < 1e-6, "SPD_U_MIN >= SPD_U_MAX must be refused, got {}", p.param_value);

    // 6. the whole list, addressed to component 0 (as QGC and pymavlink do): both components answer
    gcs.send(&MavMessage::PARAM_REQUEST_LIST(PARAM_REQUEST_LIST_DATA { target_system: 1, target_component: 0 })).await;
    let mut seen = std::collections::BTreeSet::new();
    let _ = gcs
        .until(Duration::from_secs(5), |h, m| {
            if let Some(p) = param_from_191(h, m) {
                seen.insert(p.param_index);
            }
            (seen.len() == count).then_some(())
        })
        .await;
    assert_eq!(seen.len(), count, "PARAM_REQUEST_LIST(1, 0): companion indices seen {seen:?}");

    // 7. kill the companion mid-mission: the vehicle falls back on its own speed control
    comp.kill();
    let stale = gcs.until(Duration::from_secs(8), |_, m| statustext(m).filter(|t| t.contains("companion speed setpoints stale"))).await;
    assert!(stale.is_some(), "no fallback STATUSTEXT from the vehicle after the companion died");
    let summary = vehicle.shutdown().await.expect("vehicle summary");
    println!("vehicle: {summary:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn lockstep_vehicle_advances_on_the_companion_setpoints() {
    let sim_s = 20.0;
    let vehicle = start_vehicle(Pace::Max, Some(Duration::from_millis(200)), Some(sim_s)).await;
    let mut cfg = companion_cfg(&vehicle);
    cfg.core.lockstep = true;
    let tlog = std::env::temp_dir().join(format!("auvspeed-companion-{}.tlog", std::process::id()));
    cfg.tlog = Some(tlog.clone());
    let comp = companion::spawn(cfg).await.expect("companion spawn");
    let t0 = Instant::now();
    let summary = tokio::time::timeout(Duration::from_secs(60), vehicle.wait()).await.expect("bounded").expect("summary");
    let wall = t0.elapsed();
    let s = comp.stats();
    println!("lockstep: {sim_s} s simulated in {wall:?}; vehicle {summary:?}\ncompanion {s:?}");
    assert!(summary.sim_time_us >= 19_900_000, "{summary:?}");
    // the vehicle holds t = 0 until the companion's first setpoint: no period ends by the wall-clock bound
    assert_eq!(summary.lockstep_timeouts, 0, "{} periods ended by the wall-clock bound", summary.lockstep_timeouts);
    assert!(s.setpoints_sent as f64 >= 0.95 * sim_s * 50.0, "{s:?}");
    assert_eq!(s.rejected_samples, 0, "{s:?}");
    // the vehicle has stopped: after SPD_NAV_TMO_S (1 s wall) the companion stops commanding, once.
    // The answer to the vehicle's last ATTITUDE may still be in flight when `wait()` returns, so the
    // count is taken again after a settle well inside the 1 s timeout.
    tokio::time::sleep(Duration::from_millis(300)).await;
    let settled = comp.stats();
    assert!(settled.setpoints_sent <= s.setpoints_sent + 1, "more than the last answer after the vehicle stopped: {settled:?}");
    let deadline = Instant::now() + Duration::from_secs(4);
    while comp.snapshot().state != Some(LinkState::Stale) && Instant::now() < deadline {
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let st = comp.stats();
    assert_eq!(comp.snapshot().state, Some(LinkState::Stale), "{st:?}");
    assert_eq!(st.stale_events, 1, "{st:?}");
    assert_eq!(st.setpoints_sent, settled.setpoints_sent, "no setpoints after the vehicle went silent");
    comp.shutdown().await.expect("shutdown");
    // --tlog: both directions, MAVProxy layout (link 3 = ours, 0 = received)
    let bytes = std::fs::read(&tlog).expect("tlog written");
    let recs = auv_mavlink::read_tlog(&bytes);
    let sent = recs.iter().filter(|r| r.link == 3).count();
    let recv = recs.iter().filter(|r| r.link == 0).count();
    println!("tlog: {} records, {sent} sent, {recv} received, {} bytes", recs.len(), bytes.len());
    assert!(sent as u64 >= s.setpoints_sent && recv as u64 >= s.frames_in, "{sent} sent / {recv} received vs {s:?}");
    assert_eq!(recs.iter().map(|r| 8 + r.frame.len()).sum::<usize>(), bytes.len(), "every byte accounted for");
    let _ = std::fs::remove_file(&tlog);

    // determinism: the same run again gives the same trajectory, bit for bit, also when the companion
    // starts well after the vehicle (longer than one --lockstep-wait-ms: the vehicle holds t = 0)
    let vehicle = start_vehicle(Pace::Max, Some(Duration::from_millis(200)), Some(sim_s)).await;
    let mut cfg = companion_cfg(&vehicle);
    cfg.core.lockstep = true;
    tokio::time::sleep(Duration::from_millis(700)).await;
    let comp = companion::spawn(cfg).await.expect("companion spawn");
    let again = tokio::time::timeout(Duration::from_secs(60), vehicle.wait()).await.expect("bounded").expect("summary");
    comp.shutdown().await.expect("shutdown");
    assert_eq!(again.state_hash, summary.state_hash, "lockstep runs differ: {again:?} vs {summary:?}");
    assert_eq!(again.lockstep_timeouts, 0, "{again:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn manual_control_and_change_speed_outputs_drive_the_lockstep_vehicle() {
    for output in [companion::OutputMode::ManualControl, companion::OutputMode::Speed] {
        let sim_s = 5.0;
        let vehicle = start_vehicle(Pace::Max, Some(Duration::from_millis(200)), Some(sim_s)).await;
        let mut cfg = companion_cfg(&vehicle);
        cfg.core.lockstep = true;
        cfg.core.output = output;
        let comp = companion::spawn(cfg).await.expect("companion spawn");
        let summary = tokio::time::timeout(Duration::from_secs(30), vehicle.wait()).await.expect("bounded").expect("summary");
        let s = comp.stats();
        comp.shutdown().await.expect("shutdown");
        println!("{output:?}: {summary:?}\n  companion {s:?}");
        assert_eq!(summary.lockstep_timeouts, 0, "{output:?}: {} lockstep timeouts", summary.lockstep_timeouts);
        assert_eq!(summary.stats.rejected_inputs, 0, "{output:?}: the vehicle rejected setpoints");
        assert!(s.setpoints_sent as f64 >= 0.95 * sim_s * 50.0, "{output:?}: {s:?}");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_lmi_observer_from_the_shipped_gains_runs_the_lockstep_mission_start() {
    let sim_s = 10.0;
    let vehicle = start_vehicle(Pace::Max, Some(Duration::from_millis(200)), Some(sim_s)).await;
    let mut cfg = companion_cfg(&vehicle);
    cfg.core.lockstep = true;
    // The speed held at SPD_CRUISE = 2 m/s (the switching law accelerates to u_max on a straight leg),
    // so the estimate can be checked against a known speed.
    cfg.core.strategy = auvspeed::speed::StrategyKind::Pid;
    cfg.observer = companion::ObserverKind::Ts;
    cfg.gains = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("params/observer_gains.toml");
    let comp = companion::spawn(cfg).await.expect("companion with params/observer_gains.toml (stale or missing gains are refused)");
    let summary = tokio::time::timeout(Duration::from_secs(60), vehicle.wait()).await.expect("bounded").expect("summary");
    let s = comp.stats();
    let snap = comp.snapshot().last.expect("output");
    comp.shutdown().await.expect("shutdown");
    println!("ts observer (LMI gains): {summary:?}\n  companion {s:?}\n  last {snap:?}");
    assert_eq!(summary.lockstep_timeouts, 0);
    assert_eq!(s.observer_errors, 0, "{s:?}");
    assert!((snap.x_hat[0] - 2.0).abs() < 0.3, "û near the 2 m/s start speed: {snap:?}");
}
