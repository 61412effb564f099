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
use std::sync::mpsc::{Sender, TryRecvError};

use tokio::sync::mpsc::{UnboundedReceiver, unbounded_channel};

use super::core::Core;
use super::link::{EndpointId, Inbound};
use super::lockstep::TickWait;
use super::stats::{LinkStats, bump};
use super::{Pace, RunSummary, StatsSnapshot, VehicleConfig, VehicleError};
use auv_mavlink::frame::{Frame, FrameScanner};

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

/// One memory endpoint.
struct Port {
    ep: EndpointId,
    rx: UnboundedReceiver<Arc<Vec<u8>>>,
}

/// A vehicle whose endpoints are in-process byte queues (see the module docs).
pub struct MemoryVehicle {
    core: Core,
    tx: Sender<Inbound>,
    ports: Vec<Port>,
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
        let (tx, rx) = std::sync::mpsc::channel();
        let core = Core::new(cfg, links, rx, stats.clone(), Arc::new(AtomicBool::new(false)))?;
        let mut v = MemoryVehicle { core, tx, ports: Vec::new(), stats, frames: Vec::new(), wait: None, done: false };
        v.core.begin();
        Ok(v)
    }

    /// A new endpoint on link `link` (a peer connecting); returns its port number. It is greeted
    /// with a heartbeat (and, while lockstep holds t = 0, the t = 0 telemetry) on the next poll.
    pub fn add_port(&mut self, link: usize) -> usize {
        let ep = 1 + self.ports.len() as EndpointId;
        let (tx, rx) = unbounded_channel();
        // The receiver lives in self.core: the send cannot fail while we exist.
        let _ = self.tx.send(Inbound::Up { ep, link, tx, desc: format!("memory port {} on link {link}", self.ports.len()) });
        self.ports.push(Port { ep, rx });
        self.ports.len() - 1
    }

    /// Bytes from the peer of `port`: one or more whole frames (scanned as a datagram).
    pub fn push(&mut self, port: usize, bytes: &[u8]) {
        let Some(p) = self.ports.get(port) else { return };
        let mut frames = std::mem::take(&mut self.frames);
        FrameScanner::new().push_datagram(bytes, &self.stats, &mut frames);
        for frame in frames.drain(..) {
            let _ = self.tx.send(Inbound::Frame { ep: p.ep, frame });
        }
        self.frames = frames;
    }

    /// The next frame the vehicle sent to `port`, bytes as they would go on the wire.
    pub fn recv(&mut self, port: usize) -> Option<Arc<Vec<u8>>> {
        let b = self.ports.get_mut(port)?.rx.try_recv().ok()?;
        bump(&self.stats.frames_sent);
        Some(b)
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
                match self.core.rx.try_recv() {
                    Ok(m) => {
                        handled += 1;
                        if self.core.lockstep_feed(m) {
                            break;
                        }
                    }
                    Err(TryRecvError::Empty) | Err(TryRecvError::Disconnected) => match self.core.lockstep_idle(&mut w) {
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
