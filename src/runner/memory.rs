//! [`super::Transport::Memory`]: one run with the vehicle, the companion and the ground station in
//! this thread, joined by in-process byte queues that carry the same MAVLink 2 bytes as UDP would.
//!
//! - the vehicle is an `auv_sitl::vehicle::MemoryVehicle` (its core, router and protocols, stepped by
//!   [`auv_sitl::vehicle::MemoryVehicle::poll`]) with a companion link and a ground-station link;
//! - the companion is its sans-I/O [`crate::companion::Core`], fed the frames scanned from the bytes the
//!   vehicle sent to its port (decoded as its link decodes them), its messages framed by the link's own
//!   [`crate::link::FrameWriter`] and pushed back as bytes; its wall-clock timer runs every
//!   `CompanionConfig::timer` as in the async runner;
//! - the ground station is the shared `auv_mavlink::gcs::Gcs` on an in-process [`GcsLink`] whose
//!   receive steps the world until a frame for it appears: the same mission upload, arming and MISSION
//!   as over UDP, then the run reads its port (MISSION_CURRENT, MISSION_ITEM_REACHED, STATUSTEXT, the
//!   companion's NAMED_VALUE_FLOAT routed by the vehicle).
//!
//! The error-budget switch [`super::ActuatorFeed`] is applied here: after each SERVO_OUTPUT_RAW
//! the companion handled, its τ is replaced by values read from the Sim at that tick (which the
//! vehicle has not left yet: it waits for the tick's setpoint). A run whose feed could not be
//! applied to every sample fails rather than pass for what it is not.
//!
//! One thread, no runtime: a control period costs the computation plus the framing, not two thread
//! wake-ups and four system calls. The ground station's clock is the vehicle's simulated time
//! (read directly, as the process owns it), so the stop time is exact.

use std::future::Future;
use std::task::{Context, Poll as TaskPoll, Waker};
use std::time::{Duration, Instant};

use auv_mavlink::frame::{FrameScanner, ScanStats};
use auv_mavlink::gcs::{Gcs, GcsError, GcsLink};
use auv_sitl::vehicle::{MemoryVehicle, Poll};
use mavlink::dialects::common::*;
use mavlink::{MavHeader, MessageData};
use nalgebra::Vector3;

use super::udp::{companion_config, start_on, vehicle_config};
use super::{ActuatorFeed, EstimateLog, Prepared, RawRun, RunError, RunSpec};
use crate::companion::{self, COMPANION_COMPID};
use crate::link::FrameWriter;

/// The vehicle's links: the companion's, the ground station's (stream intervals are per link).
const COMPANION_LINK: usize = 0;
const GCS_LINK: usize = 1;

/// The companion's state machine on a memory port.
struct Companion {
    core: companion::Core,
    writer: FrameWriter,
    port: usize,
    scan: ScanStats,
    /// The frame being read from the port, and the one being sent to it.
    bytes: Vec<u8>,
    sent: Vec<u8>,
    out: Vec<MavMessage>,
    timer: Duration,
    next_timer: Instant,
    /// The error-budget actuator feed, and SERVO_OUTPUT_RAW samples it replaced / could not.
    feed: ActuatorFeed,
    fed: u64,
    feed_missed: u64,
}

/// τ = [X_prop N, δr rad, δs rad] of `feed` at the Sim's present tick (None for the servo feed).
fn fed_tau(feed: ActuatorFeed, sim: &auv_sitl::sim::Sim) -> Option<Vector3<f64>> {
    use auv_mavlink::servo::{FIN_FULL_SCALE_RAD, THRUST_FULL_SCALE_N};
    match feed {
        ActuatorFeed::Servo => None,
        ActuatorFeed::Unquantised => {
            // the vehicle's encoding (sitl/src/vehicle/messages.rs) without the rounding; its clamp kept
            let m = sim.measurements();
            let fin = |d: f64| d.clamp(-FIN_FULL_SCALE_RAD, FIN_FULL_SCALE_RAD);
            Some(Vector3::new(
                sim.plant().rpm_to_thrust(m.shaft_rpm).clamp(0.0, THRUST_FULL_SCALE_N),
                fin(m.rudder_rad),
                fin(m.stern_plane_rad),
            ))
        }
        ActuatorFeed::Plant => {
            let s = sim.truth();
            Some(Vector3::new(sim.plant().propeller_force_n(s, sim.current()), s.delta_r, s.delta_s))
        }
    }
}

impl Companion {
    fn attach(core: companion::Core, timer: Duration, feed: ActuatorFeed, v: &mut MemoryVehicle) -> Self {
        let port = v.add_port(COMPANION_LINK);
        let writer = FrameWriter::new(core.sysid(), COMPANION_COMPID, None);
        let now = Instant::now();
        let mut c = Companion {
            core,
            writer,
            port,
            scan: ScanStats::default(),
            bytes: Vec::new(),
            sent: Vec::new(),
            out: Vec::new(),
            timer,
            next_timer: now + timer,
            feed,
            fed: 0,
            feed_missed: 0,
        };
        c.core.on_link_up(now, &mut c.out);
        c.flush(v);
        c
    }

    /// What the companion said, framed as its link frames it, to the vehicle.
    fn flush(&mut self, v: &mut MemoryVehicle) {
        send_out(&self.core, &mut self.writer, &mut self.out, &mut self.sent, self.port, v);
    }

    /// The frames the vehicle sent to the companion, one at a time, each answer sent back at once
    /// (as the async runner does); then the wall-clock timer if due. Returns the frames delivered.
    fn exchange(&mut self, v: &mut MemoryVehicle) -> usize {
        let now = Instant::now();
        let mut n = 0;
        let Companion { core, writer, port, scan, bytes, sent, out, feed, fed, feed_missed, .. } = self;
        while v.recv_into(*port, bytes) {
            // scanned in place (CRC checked), as its link scans them
            FrameScanner::scan_datagram_with(bytes, scan, |f| {
                // rust-mavlink, the companion's link, drops ids the dialect does not know
                if !f.known {
                    return;
                }
                n += 1;
                match f.decode() {
                    Ok(msg) => {
                        let header = MavHeader { system_id: u32::from(f.sysid), component_id: f.compid, sequence: f.seq };
                        core.on_frame(&header, &msg, now, out);
                        if let MavMessage::SERVO_OUTPUT_RAW(sv) = &msg
                            && let Some(tau) = fed_tau(*feed, v.sim())
                        {
                            // the sample is this tick's: the vehicle waits for its setpoint
                            let here = v.sim().time_us() as u32 == sv.time_usec;
                            if here && core.replace_actuators(sv.time_usec, tau) {
                                *fed += 1;
                            } else {
                                *feed_missed += 1;
                            }
                        }
                    }
                    Err(_) => {
                        core.stats_mut().undecodable += 1;
                        core.on_undecodable(f.msgid, (f.sysid, f.compid), f.payload(), out);
                    }
                }
                if !out.is_empty() {
                    send_out(core, writer, out, sent, *port, v);
                }
            });
        }
        if now >= self.next_timer {
            self.next_timer = now + self.timer;
            self.core.on_timer(now, &mut self.out);
            self.flush(v);
        }
        n
    }
}

/// `out`, framed by `writer` one message at a time into `sent`, pushed to `port`.
fn send_out(
    core: &companion::Core,
    writer: &mut FrameWriter,
    out: &mut Vec<MavMessage>,
    sent: &mut Vec<u8>,
    port: usize,
    v: &mut MemoryVehicle,
) {
    writer.sysid = core.sysid();
    for m in out.drain(..) {
        writer.frame_into(&m, sent);
        v.push(port, sent);
    }
}

/// The vehicle and, once attached, the companion.
struct World {
    vehicle: MemoryVehicle,
    companion: Option<Companion>,
}

impl World {
    /// One vehicle poll and one companion exchange; false when nothing moved.
    fn pump(&mut self) -> bool {
        let p = self.vehicle.poll();
        let moved = self.companion.as_mut().map_or(0, |c| c.exchange(&mut self.vehicle));
        match p {
            Poll::Stepped => true,
            Poll::Waiting { handled } => handled > 0 || moved > 0,
            Poll::Done => false,
        }
    }
}

/// The ground station's in-process link: its receive steps the world until a frame for it appears.
struct MemoryGcsLink<'w> {
    world: &'w mut World,
    port: usize,
}

impl GcsLink for MemoryGcsLink<'_> {
    async fn send(&mut self, bytes: &[u8]) -> Result<(), GcsError> {
        self.world.vehicle.push(self.port, bytes);
        Ok(())
    }

    /// In lockstep nothing happens by itself: a world that does not move has nothing more to say.
    async fn recv(&mut self, buf: &mut [u8], _until: tokio::time::Instant) -> Result<Option<usize>, GcsError> {
        let mut b = Vec::new();
        loop {
            if self.world.vehicle.recv_into(self.port, &mut b) {
                let n = b.len().min(buf.len());
                buf[..n].copy_from_slice(&b[..n]);
                return Ok(Some(n));
            }
            if !self.world.pump() {
                return Err(GcsError::Idle);
            }
        }
    }

    fn can_send(&self) -> bool {
        true
    }
}

/// Runs a future that never waits on real I/O (the ground station on [`MemoryGcsLink`]) to its end.
fn block_on_ready<F: Future>(f: F) -> Result<F::Output, RunError> {
    let mut f = std::pin::pin!(f);
    let mut cx = Context::from_waker(Waker::noop());
    match f.as_mut().poll(&mut cx) {
        TaskPoll::Ready(v) => Ok(v),
        TaskPoll::Pending => Err(RunError::Config("memory transport: the ground station waited on real I/O".into())),
    }
}

/// What the ground station heard during the run.
#[derive(Default)]
struct Listener {
    est: EstimateLog,
    items_reached: Vec<(u16, f64)>,
    seq: u16,
    complete_at: Option<f64>,
    scan: ScanStats,
    /// The frame being read from the port.
    bytes: Vec<u8>,
}

impl Listener {
    /// Reads the ground station's port; `t_s` is the vehicle's simulated time.
    fn read(&mut self, v: &mut MemoryVehicle, port: usize, last_seq: u16, name: &str) {
        let t = v.sim_time_us() as f64 * 1e-6;
        while v.recv_into(port, &mut self.bytes) {
            let Listener { est, items_reached, seq, complete_at, scan, bytes } = self;
            // every frame is scanned in place (CRC checked); only what the run uses is decoded
            FrameScanner::scan_datagram_with(bytes, scan, |f| {
                let wanted = matches!(
                    f.msgid,
                    MISSION_CURRENT_DATA::ID | MISSION_ITEM_REACHED_DATA::ID | STATUSTEXT_DATA::ID | NAMED_VALUE_FLOAT_DATA::ID
                );
                if !wanted || !f.known {
                    return;
                }
                let from_vehicle = f.sysid == 1 && f.compid == 1;
                match f.decode() {
                    Ok(MavMessage::MISSION_CURRENT(m)) if from_vehicle => {
                        *seq = m.seq;
                        if m.mission_state == MissionState::MISSION_STATE_COMPLETE && complete_at.is_none() {
                            *complete_at = Some(t);
                        }
                    }
                    Ok(MavMessage::MISSION_ITEM_REACHED(r)) if from_vehicle => {
                        items_reached.push((r.seq, t));
                        if r.seq == last_seq && complete_at.is_none() {
                            *complete_at = Some(t);
                        }
                    }
                    Ok(MavMessage::STATUSTEXT(s)) => {
                        if let Ok(text) = s.text.to_str() {
                            tracing::info!("{name}: STATUSTEXT from {}/{}: {text}", f.sysid, f.compid);
                        }
                    }
                    Ok(MavMessage::NAMED_VALUE_FLOAT(n)) if f.compid == COMPANION_COMPID => est.add(&n),
                    _ => {}
                }
            });
        }
    }
}

pub(super) fn run(spec: &RunSpec, prep: &Prepared, progress: &dyn Fn(f64)) -> Result<RawRun, RunError> {
    let name = spec.name.as_str();
    let vehicle = MemoryVehicle::new(vehicle_config(spec, prep, Vec::new()), 2)?;
    let mut world = World { vehicle, companion: None };

    // the ground station: mission, arm, MISSION, while the vehicle holds t = 0
    let gcs_port = world.vehicle.add_port(GCS_LINK);
    {
        let mut g = Gcs::on(MemoryGcsLink { world: &mut world, port: gcs_port }, 255, 190);
        block_on_ready(start_on(&mut g, &spec.mission))??;
    }

    // the companion
    // (the URL is never opened: the companion's core is driven here)
    let ccfg = companion_config(spec, crate::link::ConnectUrl::UdpOut("in-process".into()));
    let core = super::build_companion(spec, &ccfg, prep)?;
    let World { mut vehicle, .. } = world;
    let mut comp = Companion::attach(core, ccfg.timer, spec.actuator_feed, &mut vehicle);

    let last_seq = prep.geo.last_seq().unwrap_or(0);
    let wall0 = Instant::now();
    let mut gcs = Listener::default();
    let mut reported_s = 0.0;
    let result: Result<(), RunError> = loop {
        let p = vehicle.poll();
        if p == Poll::Done {
            break Ok(());
        }
        let moved = comp.exchange(&mut vehicle);
        gcs.read(&mut vehicle, gcs_port, last_seq, name);
        let t = vehicle.sim_time_us() as f64 * 1e-6;
        if t >= reported_s + 1.0 {
            reported_s = t;
            progress(t);
        }
        if let Some(tc) = gcs.complete_at {
            if t >= prep.stop_after_s(spec, tc) {
                break Ok(());
            }
        } else if t > spec.timeout_s {
            break Err(RunError::Timeout { run: name.into(), sim_s: t, timeout_s: spec.timeout_s, seq: gcs.seq });
        }
        if p == (Poll::Waiting { handled: 0 }) && moved == 0 {
            // nobody answered this tick (a companion that stopped commanding): the vehicle advances
            // at its wall-clock bound, as it would over UDP
            std::thread::yield_now();
        }
    };
    let stats = comp.core.stats();
    let summary = vehicle.finish();
    // the memory ports' queues are bounded (oldest dropped); a run that reads its ports never fills
    // them, so a drop means this run is not the lockstep run it claims to be
    let dropped = summary.stats.queue_dropped + summary.stats.inbound_dropped;
    if dropped > 0 {
        tracing::warn!("{name}: {dropped} frame(s) dropped from full memory port queues: this run is not comparable bit for bit");
    }
    result?;
    if comp.feed != ActuatorFeed::Servo && (comp.feed_missed > 0 || comp.fed == 0) {
        return Err(RunError::Config(format!(
            "{name}: actuator feed {:?} replaced {} SERVO_OUTPUT_RAW samples and missed {}: not the run it claims to be",
            comp.feed, comp.fed, comp.feed_missed
        )));
    }
    progress(summary.sim_time_us as f64 * 1e-6);
    Ok(RawRun {
        truth: summary.truth,
        estimates: gcs.est.samples(),
        items_reached: gcs.items_reached,
        mission_complete: summary.mission_complete,
        sim_time_s: summary.sim_time_us as f64 * 1e-6,
        wall_s: wall0.elapsed().as_secs_f64(),
        lockstep_timeouts: summary.lockstep_timeouts,
        strategy_switches: stats.mission_switches,
        setpoints_sent: stats.setpoints_sent,
    })
}
