//! The vehicle without sockets or threads: [`MemoryVehicle`] owns the vehicle core and joins its
//! endpoints ("memory ports") to the caller by byte queues, stepped by the caller on its own thread.
//!
//! Why: a campaign runs thousands of missions, and in lockstep the kernel round trips and thread
//! wake-ups of loopback UDP cost far more than the whole control period's computation. Only the
//! kernel is gone: what goes in is MAVLink bytes ([`MemoryVehicle::push`], scanned by the same
//! `auv_mavlink::frame::FrameScanner` as a UDP datagram), what comes out is the frames the vehicle
//! would have sent to that endpoint ([`MemoryVehicle::recv`]); framing, routing, signing, the
//! command, mission, parameter and lockstep protocols all run as they do over UDP.
//!
//! [`MemoryVehicle::poll`] is one non-blocking pass of the vehicle thread's main loop: it handles
//! what is queued up to the setpoint that releases the lockstep tick, then advances one control
//! period. The wall-clock behaviours stay (1 Hz heartbeat, the lockstep wait bounds, the STATUSTEXT
//! limiter); no wall-clock value reaches the simulation, so a run gives the same trajectory bit for
//! bit as over UDP in lockstep.

use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use super::core::Core;
use super::link::{EndpointId, EpTx, Inbound, MemQueue};
use super::lockstep::TickWait;
use super::peers::EP_QUEUE_FRAMES;
use super::stats::{LinkStats, bump};
use super::{Pace, RunSummary, StatsSnapshot, VehicleConfig, VehicleError};
use auv_mavlink::frame::{Frame, FrameScanner};

/// Frames waiting in a memory vehicle's inbox (what the peers pushed and the core has not handled
/// yet) before the oldest is dropped. The runner pushes a few frames per control period and polls
/// between pushes; 4 096 is far beyond that, and bounds a caller that pushes without polling. A
/// memory port's outgoing queue is bounded as a task endpoint's ([`EP_QUEUE_FRAMES`], oldest dropped,
/// `queue_dropped`). Neither fills in a run that reads its ports, so neither changes a trajectory.
pub const MEMORY_INBOX_FRAMES: usize = 4096;

/// What one [`MemoryVehicle::poll`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Poll {
    /// One control period advanced (the tick was released, or its wall-time bound passed).
    Stepped,
    /// Waiting for the setpoint of this tick; `handled` messages were handled meanwhile.
    Waiting { handled: usize },
    /// The run is over (`duration_s`, `exit_on_complete`, or [`MemoryVehicle::finish`] is due).
    Done,
}

/// A vehicle whose endpoints are in-process byte queues (see the module docs). What the peers push
/// goes to the core's own inbox and what the core sends to a port waits in that endpoint's
/// [`MemQueue`]: no channel, no allocation per frame on the way out.
pub struct MemoryVehicle {
    core: Core,
    /// The endpoint of each port.
    ports: Vec<EndpointId>,
    stats: Arc<LinkStats>,
    frames: Vec<Frame>,
    /// The lockstep wait in progress.
    wait: Option<TickWait>,
    done: bool,
}

impl std::fmt::Debug for MemoryVehicle {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MemoryVehicle").field("ports", &self.ports.len()).field("done", &self.done).finish_non_exhaustive()
    }
}

impl MemoryVehicle {
    /// A vehicle with `links` links (stream intervals are per link; ports are added to them with
    /// [`MemoryVehicle::add_port`]). `cfg.links` must be empty and the pace `Max` (or lockstep): the
    /// caller is the clock.
    pub fn new(cfg: VehicleConfig, links: usize) -> Result<Self, VehicleError> {
        if !cfg.links.is_empty() {
            return Err(VehicleError::Config("a memory vehicle has memory ports only: VehicleConfig::links must be empty".into()));
        }
        if cfg.lockstep.is_none() && cfg.pace != Pace::Max {
            return Err(VehicleError::Config("a memory vehicle runs in lockstep or at Pace::Max, not in real time".into()));
        }
        let stats = Arc::new(LinkStats::default());
        // nothing sends on the channel: everything comes through the core's inbox
        let (_, rx) = super::inbound::channel(1, stats.clone());
        let mut core = Core::new(cfg, links, rx, stats.clone(), Arc::new(AtomicBool::new(false)))?;
        // ports read whole at every poll: no wall-time caps on ground links (issue 25 §10 is a
        // socket's buffer overflowing)
        core.router.ground_capped = false;
        let mut v = MemoryVehicle { core, ports: Vec::new(), stats, frames: Vec::new(), wait: None, done: false };
        // the caller steps the vehicle and its companion in turn: setpoints cannot lag at Pace::Max
        v.core.warn_unpaced = false;
        // nothing is lost on a memory port, and a wall-clock resend must not reach the simulation
        v.core.lockstep.resend = false;
        v.core.begin();
        Ok(v)
    }

    /// A new endpoint on link `link` (a peer connecting); returns its port number. It is greeted
    /// with a heartbeat (and, while lockstep holds t = 0, the t = 0 telemetry) on the next poll.
    pub fn add_port(&mut self, link: usize) -> usize {
        let ep = 1 + self.ports.len() as EndpointId;
        let desc = format!("memory port {} on link {link}", self.ports.len());
        let q = MemQueue::new(EP_QUEUE_FRAMES, self.stats.clone());
        self.core.inbox.push_back(Inbound::Up { ep, link, tx: EpTx::Memory(q), desc });
        self.ports.push(ep);
        self.ports.len() - 1
    }

    /// Bytes from the peer of `port`: one or more whole frames (scanned as a datagram). The inbox
    /// holds at most [`MEMORY_INBOX_FRAMES`]; beyond, the oldest frame is dropped (`inbound_dropped`).
    pub fn push(&mut self, port: usize, bytes: &[u8]) {
        let Some(&ep) = self.ports.get(port) else { return };
        FrameScanner::new().push_datagram(bytes, &*self.stats, &mut self.frames);
        for frame in self.frames.drain(..) {
            let inbox = &mut self.core.inbox;
            if inbox.len() >= MEMORY_INBOX_FRAMES
                && let Some(i) = inbox.iter().position(|m| matches!(m, Inbound::Frame { .. }))
            {
                // the oldest frame (a port's Up, queued before its frames, is never dropped)
                inbox.remove(i);
                bump(&self.stats.inbound_dropped);
            }
            inbox.push_back(Inbound::Frame { ep, frame });
        }
    }

    /// The next frame the vehicle sent to `port` into `out` (its bytes as they would go on the wire,
    /// replacing what `out` held); false if there is none.
    pub fn recv_into(&mut self, port: usize, out: &mut Vec<u8>) -> bool {
        let Some(ep) = self.ports.get(port) else { return false };
        let Some(e) = self.core.router.eps.get_mut(ep) else { return false };
        let EpTx::Memory(q) = &mut e.tx else { return false };
        if !q.pop_into(out) {
            return false;
        }
        bump(&self.stats.frames_sent);
        true
    }

    /// One non-blocking pass (see [`Poll`]).
    pub fn poll(&mut self) -> Poll {
        if self.done || self.core.stopped() {
            self.done = true;
            return Poll::Done;
        }
        let mut handled = 0;
        if let Some(max) = self.core.lockstep.wait {
            let mut w = match self.wait.take() {
                Some(w) => w,
                None => self.core.lockstep_start(max),
            };
            loop {
                match self.core.next_inbound() {
                    Some(m) => {
                        handled += 1;
                        if self.core.lockstep_feed(m, &w) {
                            break;
                        }
                    }
                    None => match self.core.lockstep_idle(&mut w) {
                        None => break,
                        Some(until) => {
                            if std::time::Instant::now() >= until {
                                self.core.housekeeping();
                            }
                            self.wait = Some(w);
                            return Poll::Waiting { handled };
                        }
                    },
                }
            }
        } else {
            self.core.drain();
        }
        if !self.core.advance() {
            self.done = true;
            return Poll::Done;
        }
        Poll::Stepped
    }

    /// Simulated time [µs].
    pub fn sim_time_us(&self) -> u64 {
        self.core.now_us()
    }

    /// The last mission item has been reached.
    pub fn mission_complete(&self) -> bool {
        self.core.mission_complete
    }

    /// The Sim, read-only: its truth, measurements and plant at the current tick (an in-process
    /// caller's instrumentation, e.g. the error budget's exact actuator values; nothing read here
    /// changes the run).
    pub fn sim(&self) -> &crate::sim::Sim {
        &self.core.sim
    }

    /// The Sim's [`crate::sim::Sim::state_hash`].
    pub fn state_hash(&self) -> u64 {
        self.core.sim.state_hash()
    }

    pub fn stats(&self) -> StatsSnapshot {
        self.stats.snapshot()
    }

    /// Ends the run: what is still queued is handled, the logs are flushed; the summary (with the
    /// truth rows kept in memory).
    pub fn finish(mut self) -> RunSummary {
        self.core.end()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use auv_mavlink::frame::{Encoder, ScanStats};
    use mavlink::dialects::common::{HEARTBEAT_DATA, MavMessage};

    fn vehicle() -> MemoryVehicle {
        let mut cfg = VehicleConfig::new(Vec::new(), crate::sim::SimConfig::default_nps_auv());
        cfg.pace = Pace::Max;
        MemoryVehicle::new(cfg, 1).expect("a memory vehicle")
    }

    #[test]
    fn a_port_never_read_keeps_its_newest_frames_only() {
        let mut v = vehicle();
        let port = v.add_port(0);
        // ~50 frames per simulated second to every port: 60 s is ~3 000, far beyond the cap
        while v.sim_time_us() < 60_000_000 {
            assert_eq!(v.poll(), Poll::Stepped);
        }
        let dropped = v.stats().queue_dropped;
        assert!(dropped > 1000, "{:?}", v.stats());
        let mut out = Vec::new();
        let mut n = 0;
        let mut last_ms = 0;
        while v.recv_into(port, &mut out) {
            n += 1;
            let mut frames = Vec::new();
            FrameScanner::new().push_datagram(&out, &ScanStats::default(), &mut frames);
            if let Ok(MavMessage::ATTITUDE(a)) = frames[0].decode() {
                last_ms = a.time_boot_ms;
            }
        }
        assert_eq!(n, EP_QUEUE_FRAMES, "the queue held its cap");
        assert!(last_ms >= 59_000, "the newest kept: last ATTITUDE at {last_ms} ms");
    }

    #[test]
    fn an_inbox_never_polled_keeps_its_newest_frames_only() {
        let mut v = vehicle();
        let port = v.add_port(0);
        let hb = Encoder::new(255, 190).encode(&MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()));
        for _ in 0..MEMORY_INBOX_FRAMES + 100 {
            v.push(port, &hb);
        }
        assert_eq!(v.core.inbox.len(), MEMORY_INBOX_FRAMES);
        // the port's Up (queued first) was kept: 101 frames made room
        assert!(matches!(v.core.inbox.front(), Some(Inbound::Up { .. })));
        assert_eq!(v.stats().inbound_dropped, 101);
        assert_eq!(v.poll(), Poll::Stepped, "and the vehicle goes on");
    }
}
