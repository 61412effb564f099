//! [`super::Transport::Udp`]: one run over loopback UDP, as a deployment runs it.
//!
//! 1. the bundled `auv-sitl` is started in this process ([`auv_sitl::vehicle::spawn`]) on two UDP
//!    links on loopback (companion, ground station), **in lockstep** (one control period per
//!    companion setpoint, `Pace::Max`);
//! 2. the ground station ([`start_mission`], the shared `auv_mavlink::gcs::Gcs` on a real UDP client
//!    socket, sysid 255 / compid 190 as MAVProxy and QGC use) finds the vehicle, uploads the mission
//!    (MISSION_COUNT → MISSION_REQUEST_INT → MISSION_ITEM_INT … → MISSION_ACK), arms (COMMAND_LONG 400)
//!    and switches to MISSION (DO_SET_MODE 1/4/4, PX4 AUTO.MISSION) while the vehicle still holds
//!    t = 0 for its first setpoint;
//! 3. the companion ([`crate::companion::spawn_core`]) starts over `udpout` with the run's parameters;
//!    its NAMED_VALUE_FLOAT estimates reach the ground station through the vehicle's router;
//! 4. the ground station listens (MISSION_CURRENT, MISSION_ITEM_REACHED, STATUSTEXT, its clock from
//!    ATTITUDE.time_boot_ms) until the tail after the last item, or the timeout, in simulated time.
//!
//! Everything runs on a current-thread tokio runtime built here, beside the vehicle's own thread.

use std::net::SocketAddr;
use std::time::{Duration, Instant};

use auv_mavlink::gcs::{Gcs, GcsLink};
use auv_sitl::mission::MissionItem;
use auv_sitl::vehicle::{LinkSpec, Pace, VehicleConfig};
use mavlink::dialects::common::*;

use super::{EstimateLog, Prepared, RawRun, RunError, RunSpec};
use crate::companion::{self, CompanionConfig, CoreConfig, OutputMode};
use crate::link::ConnectUrl;

/// Longest wall-clock silence of the vehicle before the run fails.
const SILENT: Duration = Duration::from_secs(30);

/// Binds the ground station and finds the vehicle on `peer` (its `udpin` link), then [`start_on`].
pub async fn start_mission(peer: SocketAddr, items: &[MissionItem]) -> Result<Gcs, RunError> {
    let mut g = Gcs::bind_loopback(255, 190).await?;
    g.set_peer(peer);
    start_on(&mut g, items).await?;
    // 1 Hz, as a ground station does: the vehicle forgets a udpin peer silent for 10 s
    g.set_heartbeat_interval(Some(Duration::from_secs(1)));
    Ok(g)
}

/// On any link: heartbeats until the vehicle answers, the mission upload, arming and MISSION mode;
/// any refusal is a [`RunError::GcsRefused`] naming the step and the code; a refused upload also
/// carries the vehicle's STATUSTEXT saying why (auv-sitl names the item and the field).
pub async fn start_on<L: GcsLink>(g: &mut Gcs<L>, items: &[MissionItem]) -> Result<(), RunError> {
    g.wait_vehicle(20, Duration::from_millis(500)).await?;
    let code = g.upload_mission(items).await?;
    if code != 0 {
        return Err(RunError::GcsRefused(upload_refused(g, code).await));
    }
    for (cmd, p, what) in [
        (MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, [1.0, 0.0, 0.0], "arm"),
        // DO_SET_MODE custom, PX4 main mode AUTO (4), sub mode MISSION (4).
        (MavCmd::MAV_CMD_DO_SET_MODE, [1.0, 4.0, 4.0], "MISSION mode"),
    ] {
        let result = g.command_long(cmd, [p[0], p[1], p[2], 0.0, 0.0, 0.0, 0.0]).await?;
        if result != 0 {
            return Err(RunError::GcsRefused(format!("{what} refused: MAV_RESULT {result}")));
        }
    }
    Ok(())
}

/// "mission upload refused: MAV_MISSION_INVALID_PARAM7 (12): mission item 3: z (altitude) = ...":
/// the code by name and number, and the vehicle's reason. auv-sitl sends its STATUSTEXT before the
/// NAK; a vehicle whose text comes after (or is held by a rate limit) gets a moment to send it.
async fn upload_refused<L: GcsLink>(g: &mut Gcs<L>, code: u8) -> String {
    if g.last_statustext().is_none() {
        let v = g.vehicle();
        // Ok(None) when the time is up, Err on an idle in-process link: either way, no reason
        let text = |rx: &auv_mavlink::gcs::Rx| (rx.is_from(v) && matches!(rx.msg, Some(MavMessage::STATUSTEXT(_)))).then_some(());
        let _ = g.wait_for(Duration::from_millis(500), text).await;
    }
    let name = auv_mavlink::gcs::mission_result_name(code);
    match g.last_statustext() {
        Some(why) => format!("mission upload refused: {name} ({code}): {why}"),
        None => format!("mission upload refused: {name} ({code})"),
    }
}

/// The vehicle's configuration of a lockstep run on `links` (both transports use it).
pub(crate) fn vehicle_config(spec: &RunSpec, prep: &Prepared, links: Vec<LinkSpec>) -> VehicleConfig {
    let mut cfg = VehicleConfig::new(links, prep.sim.clone());
    cfg.pace = Pace::Max;
    cfg.lockstep = Some(Duration::from_millis(200));
    cfg.max_stream_wall_hz = Some(50.0);
    // the station computes the observer columns from every forwarded NAMED_VALUE_FLOAT and reads
    // its socket as fast as it fills: no wall-time caps on its link (issue 25 §10)
    cfg.ground_wall_caps = false;
    cfg.tlog = if spec.tlog { prep.paths.as_ref().map(|p| p.tlog()) } else { None };
    cfg
}

/// The companion's configuration (its link URL is only used by the UDP transport).
pub(crate) fn companion_config(spec: &RunSpec, url: ConnectUrl) -> CompanionConfig {
    let mut c = CompanionConfig::new(url);
    c.core = CoreConfig { sysid: Some(1), strategy: spec.strategy, output: OutputMode::Thrust, lockstep: true };
    c.observer = spec.observer;
    c.observer_options = spec.observer_options;
    c.vehicle = spec.vehicle.clone();
    c.gains = spec.gains.clone();
    c
}

pub(super) fn run(spec: &RunSpec, prep: &Prepared, progress: &dyn Fn(f64)) -> Result<RawRun, RunError> {
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(|e| RunError::Config(format!("cannot start the async runtime: {e}")))?;
    rt.block_on(run_async(spec, prep, progress))
}

async fn run_async(spec: &RunSpec, prep: &Prepared, progress: &dyn Fn(f64)) -> Result<RawRun, RunError> {
    let name = spec.name.as_str();
    // 1. the vehicle, in lockstep
    let links = vec![LinkSpec::UdpIn("127.0.0.1:0".into()), LinkSpec::UdpIn("127.0.0.1:0".into())];
    let vehicle = auv_sitl::vehicle::spawn(vehicle_config(spec, prep, links)).await?;
    let (Some(comp_addr), Some(gcs_addr)) = (vehicle.local_addr(0), vehicle.local_addr(1)) else {
        return Err(RunError::Config("the vehicle's UDP links have no local address".into()));
    };

    // 2. ground station: mission, arm, MISSION
    let mut g = start_mission(gcs_addr, &spec.mission).await?;

    // 3. the companion
    let url: ConnectUrl = crate::link::parse_connect_url(&format!("udpout:127.0.0.1:{}", comp_addr.port())).map_err(RunError::Url)?;
    let ccfg = companion_config(spec, url);
    let core = super::build_companion(spec, &ccfg, prep)?;
    let comp = companion::spawn_core(ccfg, core)?;

    // 4. listen until the last item is reached + tail, or the timeout
    let last_seq = prep.geo.last_seq().unwrap_or(0);
    let wall0 = Instant::now();
    let mut est = EstimateLog::default();
    let mut items_reached: Vec<(u16, f64)> = Vec::new();
    let mut now_ms: u32 = 0;
    let mut seq: u16 = 0;
    let mut complete_at: Option<f64> = None;
    let mut reported_s = 0.0;
    let result: Result<(), RunError> = loop {
        let rx = match g.recv(SILENT).await {
            Ok(Some(rx)) => rx,
            Ok(None) => break Err(RunError::Silent { run: name.into(), wall: SILENT, sim_s: f64::from(now_ms) * 1e-3 }),
            Err(e) => break Err(e.into()),
        };
        let from_vehicle = rx.frame.sysid == 1 && rx.frame.compid == 1;
        match &rx.msg {
            Some(MavMessage::ATTITUDE(a)) if from_vehicle => now_ms = now_ms.max(a.time_boot_ms),
            Some(MavMessage::MISSION_CURRENT(m)) if from_vehicle => {
                seq = m.seq;
                if m.mission_state == MissionState::MISSION_STATE_COMPLETE && complete_at.is_none() {
                    complete_at = Some(f64::from(now_ms) * 1e-3);
                }
            }
            Some(MavMessage::MISSION_ITEM_REACHED(r)) if from_vehicle => {
                let t = f64::from(now_ms) * 1e-3;
                items_reached.push((r.seq, t));
                if r.seq == last_seq && complete_at.is_none() {
                    complete_at = Some(t);
                }
            }
            Some(MavMessage::STATUSTEXT(s)) => {
                if let Ok(t) = s.text.to_str() {
                    tracing::info!("{name}: STATUSTEXT from {}/{}: {t}", rx.frame.sysid, rx.frame.compid);
                }
            }
            Some(MavMessage::NAMED_VALUE_FLOAT(n)) if rx.frame.compid == companion::COMPANION_COMPID => est.add(n),
            _ => {}
        }
        let t = f64::from(now_ms) * 1e-3;
        if t >= reported_s + 1.0 {
            reported_s = t;
            progress(t);
        }
        if let Some(tc) = complete_at {
            // The ground station's clock (the last time_boot_ms it read) lags the simulation, and
            // MISSION_ITEM_REACHED carries no time: run a margin past the tail so the truth log always
            // covers the report's surfacing window (report::metrics::SURFACING_CAP_S).
            if t >= prep.stop_after_s(spec, tc) {
                break Ok(());
            }
        } else if t > spec.timeout_s {
            break Err(RunError::Timeout { run: name.into(), sim_s: t, timeout_s: spec.timeout_s, seq });
        }
    };
    let stats = comp.stats();
    let summary = vehicle.shutdown().await;
    if let Err(e) = comp.shutdown().await {
        tracing::warn!("{name}: companion shutdown: {e}");
    }
    result?;
    let summary = summary?;
    progress(summary.sim_time_us as f64 * 1e-6);
    Ok(RawRun {
        truth: summary.truth,
        estimates: est.samples(),
        items_reached,
        mission_complete: summary.mission_complete,
        sim_time_s: summary.sim_time_us as f64 * 1e-6,
        wall_s: wall0.elapsed().as_secs_f64(),
        lockstep_timeouts: summary.lockstep_timeouts,
        strategy_switches: stats.mission_switches,
        setpoints_sent: stats.setpoints_sent,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Over real UDP to an in-process auv-sitl: a mission whose item 3 is below the sea floor is
    /// refused, and the error says which item and field, not only the MAV_MISSION_RESULT number.
    #[tokio::test]
    async fn a_refused_upload_names_the_item_and_the_field() {
        let sim = auv_sitl::sim::SimConfig::default_nps_auv();
        let vehicle = auv_sitl::vehicle::spawn(VehicleConfig::new(vec![LinkSpec::UdpIn("127.0.0.1:0".into())], sim)).await.unwrap();
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("params/missions/adcp_sss.waypoints");
        let mut items = auv_sitl::vehicle::wpl::load_wpl(&path).unwrap();
        items[3].z = -500.0;
        let e = start_mission(vehicle.local_addr(0).unwrap(), &items).await.map(|_| ()).unwrap_err();
        let RunError::GcsRefused(msg) = &e else { panic!("{e}") };
        assert!(msg.starts_with("mission upload refused: MAV_MISSION_INVALID_PARAM7 (12): "), "{msg}");
        assert!(msg.contains("mission item 3: z (altitude) = -500"), "names the item and the field: {msg}");
        vehicle.shutdown().await.unwrap();
    }
}
