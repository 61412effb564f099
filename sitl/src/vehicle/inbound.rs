//! The channel from the link tasks to the vehicle core (docs/mavlink.md §13): what peers send waits
//! here until the core thread handles it, bounded **per endpoint** and served **round robin**.
//!
//! - Each endpoint has its own queue of at most [`INBOUND_EP_FRAMES`] frames. When it is full the
//!   endpoint's **oldest** frame is dropped (counted in `inbound_dropped`, logged at most once per
//!   2 s): only the endpoint that sends faster than the core handles loses frames, and what it keeps
//!   is its newest (a setpoint or a heartbeat supersedes the previous one; a request that is lost is
//!   retried by its sender, as over a lossy radio).
//! - The core takes one message from each endpoint with something queued in turn, so a flood on one
//!   endpoint delays another endpoint's setpoint by at most one message per busy endpoint, not by
//!   everything the flood queued before it (a single FIFO, as before, made a companion's setpoint
//!   wait behind the whole flood).
//! - An endpoint's `Up` comes before its frames and its `Down` after them; neither is ever dropped.
//!   `Wake` (stop) goes before everything.
//!
//! Bound: at most [`INBOUND_EP_FRAMES`] frames for every endpoint, and endpoints are bounded by the
//! links' own caps (a `udpin` link [`super::peers::UDPIN_MAX_PEERS`], a `tcpin` link
//! [`super::peers::TCPIN_MAX_CLIENTS`], one per `udpout` or serial link). Before, the channel was
//! unbounded: a peer sending frames faster than the core handles them grew the vehicle without limit.
//!
//! The receiving side has the methods of `std::sync::mpsc::Receiver` the core uses (`try_recv`,
//! `recv_timeout`, with the same error types).

use std::collections::{HashMap, VecDeque};
use std::sync::mpsc::{RecvTimeoutError, TryRecvError};
use std::sync::{Arc, Condvar, Mutex, MutexGuard, PoisonError};
use std::time::{Duration, Instant};

use super::link::{EndpointId, Inbound};
use super::stats::{LinkStats, bump};
use super::throttle::Throttle;
use auv_mavlink::frame::Frame;

/// Frames one endpoint may have waiting for the core. The core handles what is queued at least once
/// per control period (20 ms of simulated time; 1 ms of wall time at `--speedup 20`): 1 024 frames
/// in that time is ~50 000 frames per wall second at 1× from one peer, far more than a ground
/// station or companion sends, and a burst of a few hundred frames (a tool firing requests back to
/// back while the core thread is descheduled on a loaded machine) is not cut: 256 dropped 44 of 300
/// back-to-back setpoints in `mavlink_protocol`'s flood test with a fuzzer on the other core. A
/// frame is at most 280 bytes, so a flooding endpoint holds < 0.3 MB.
pub const INBOUND_EP_FRAMES: usize = 1024;

/// Shortest wall time between two "inbound queue full" log lines.
const DROP_LOG_EVERY: Duration = Duration::from_secs(2);

#[derive(Default)]
struct EpQueue {
    up: Option<Inbound>,
    frames: VecDeque<Frame>,
    down: bool,
    /// In `Inner::ready`.
    ready: bool,
}

impl EpQueue {
    fn has_more(&self) -> bool {
        self.up.is_some() || !self.frames.is_empty() || self.down
    }
}

#[derive(Default)]
struct Inner {
    eps: HashMap<EndpointId, EpQueue>,
    /// Endpoints with something queued, in the order they are served.
    ready: VecDeque<EndpointId>,
    wake: bool,
    senders: usize,
    receiver: bool,
    /// The drop log line's rate limit.
    drops: Throttle,
}

impl Inner {
    fn mark_ready(&mut self, ep: EndpointId) {
        if let Some(q) = self.eps.get_mut(&ep)
            && !q.ready
        {
            q.ready = true;
            self.ready.push_back(ep);
        }
    }

    fn pop(&mut self) -> Option<Inbound> {
        if std::mem::take(&mut self.wake) {
            return Some(Inbound::Wake);
        }
        while let Some(ep) = self.ready.pop_front() {
            let Some(q) = self.eps.get_mut(&ep) else { continue };
            let item = if let Some(up) = q.up.take() {
                up
            } else if let Some(frame) = q.frames.pop_front() {
                Inbound::Frame { ep, frame }
            } else if q.down {
                self.eps.remove(&ep);
                return Some(Inbound::Down { ep });
            } else {
                q.ready = false;
                continue;
            };
            if q.has_more() {
                self.ready.push_back(ep);
            } else {
                q.ready = false;
            }
            return Some(item);
        }
        None
    }

    /// Messages queued (frames and endpoint changes).
    fn pending(&self) -> usize {
        usize::from(self.wake)
            + self.eps.values().map(|q| usize::from(q.up.is_some()) + q.frames.len() + usize::from(q.down)).sum::<usize>()
    }
}

struct Shared {
    inner: Mutex<Inner>,
    cv: Condvar,
    cap: usize,
    stats: Arc<LinkStats>,
}

impl Shared {
    fn lock(&self) -> MutexGuard<'_, Inner> {
        // a link task that panicked holding the lock left the queues as they were: keep using them
        self.inner.lock().unwrap_or_else(PoisonError::into_inner)
    }
}

/// The core is gone: the link task ends.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Closed;

/// The link tasks' side (cloned for each).
pub(crate) struct InboundTx(Arc<Shared>);

/// The core's side.
pub(crate) struct InboundRx(Arc<Shared>);

impl std::fmt::Debug for InboundTx {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("InboundTx").field("cap", &self.0.cap).finish_non_exhaustive()
    }
}

/// A channel of at most `cap` frames per endpoint (see the module docs); drops counted in
/// `stats.inbound_dropped`.
pub(crate) fn channel(cap: usize, stats: Arc<LinkStats>) -> (InboundTx, InboundRx) {
    let inner = Inner { senders: 1, receiver: true, ..Default::default() };
    let s = Arc::new(Shared { inner: Mutex::new(inner), cv: Condvar::new(), cap: cap.max(1), stats });
    (InboundTx(s.clone()), InboundRx(s))
}

impl Clone for InboundTx {
    fn clone(&self) -> Self {
        self.0.lock().senders += 1;
        InboundTx(self.0.clone())
    }
}

impl Drop for InboundTx {
    fn drop(&mut self) {
        self.0.lock().senders -= 1;
        self.0.cv.notify_one();
    }
}

impl Drop for InboundRx {
    fn drop(&mut self) {
        let mut g = self.0.lock();
        g.receiver = false;
        // nobody will read them
        g.eps.clear();
        g.ready.clear();
    }
}

impl InboundTx {
    /// Queues `m` for the core; a frame beyond its endpoint's share drops that endpoint's oldest.
    pub(crate) fn send(&self, m: Inbound) -> Result<(), Closed> {
        let mut g = self.0.lock();
        if !g.receiver {
            return Err(Closed);
        }
        self.queue(&mut g, m);
        drop(g);
        self.0.cv.notify_one();
        Ok(())
    }

    /// Queues the frames of `ep` (a datagram's, or a read's), taking the lock once.
    pub(crate) fn send_frames(&self, ep: EndpointId, frames: &mut Vec<Frame>) -> Result<(), Closed> {
        if frames.is_empty() {
            return Ok(());
        }
        let mut g = self.0.lock();
        if !g.receiver {
            return Err(Closed);
        }
        for frame in frames.drain(..) {
            self.queue(&mut g, Inbound::Frame { ep, frame });
        }
        drop(g);
        self.0.cv.notify_one();
        Ok(())
    }

    fn queue(&self, g: &mut Inner, m: Inbound) {
        match m {
            Inbound::Wake => g.wake = true,
            Inbound::Up { ep, .. } => {
                g.eps.entry(ep).or_default().up = Some(m);
                g.mark_ready(ep);
            }
            Inbound::Down { ep } => {
                g.eps.entry(ep).or_default().down = true;
                g.mark_ready(ep);
            }
            Inbound::Frame { ep, frame } => {
                let q = g.eps.entry(ep).or_default();
                if q.down {
                    // the endpoint is going: nothing after its Down
                    return;
                }
                let full = q.frames.len() >= self.0.cap;
                if full {
                    q.frames.pop_front();
                }
                q.frames.push_back(frame);
                g.mark_ready(ep);
                if full {
                    bump(&self.0.stats.inbound_dropped);
                    if let Some(n) = g.drops.note(Instant::now(), DROP_LOG_EVERY) {
                        tracing::warn!(
                            "endpoint {ep} sends faster than the vehicle handles: dropped {n} frame(s) (the oldest of a full queue of {}) since the last report",
                            self.0.cap
                        );
                    }
                }
            }
        }
    }
}

impl InboundRx {
    /// The next message without waiting.
    pub(crate) fn try_recv(&self) -> Result<Inbound, TryRecvError> {
        let mut g = self.0.lock();
        match g.pop() {
            Some(m) => Ok(m),
            None if g.senders == 0 => Err(TryRecvError::Disconnected),
            None => Err(TryRecvError::Empty),
        }
    }

    /// The next message, waiting up to `wait`.
    pub(crate) fn recv_timeout(&self, wait: Duration) -> Result<Inbound, RecvTimeoutError> {
        let deadline = Instant::now() + wait;
        let mut g = self.0.lock();
        loop {
            if let Some(m) = g.pop() {
                return Ok(m);
            }
            if g.senders == 0 {
                return Err(RecvTimeoutError::Disconnected);
            }
            let now = Instant::now();
            if now >= deadline {
                return Err(RecvTimeoutError::Timeout);
            }
            g = self.0.cv.wait_timeout(g, deadline - now).unwrap_or_else(PoisonError::into_inner).0;
        }
    }

    /// Messages queued now: what one drain of the core handles at most, so that a peer sending as fast
    /// as the core handles cannot keep it draining forever.
    pub(crate) fn pending(&self) -> usize {
        self.0.lock().pending()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vehicle::link::{EpTx, MemQueue};
    use auv_mavlink::frame::{Encoder, FrameScanner, ScanStats};
    use mavlink::dialects::common::{HEARTBEAT_DATA, MavMessage};

    fn frame(sysid: u8) -> Frame {
        let b = Encoder::new(sysid, 1).encode(&MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()));
        let mut out = Vec::new();
        FrameScanner::new().push_datagram(&b, &ScanStats::default(), &mut out);
        out.remove(0)
    }

    fn up(ep: EndpointId) -> Inbound {
        Inbound::Up { ep, link: 0, tx: EpTx::Memory(MemQueue::new(4, Arc::default())), desc: String::new() }
    }

    /// What comes out, as (ep, sysid) for frames, (ep, 0) for Up, (ep, 255) for Down.
    fn drain(rx: &InboundRx) -> Vec<(EndpointId, u8)> {
        std::iter::from_fn(|| rx.try_recv().ok())
            .map(|m| match m {
                Inbound::Up { ep, .. } => (ep, 0),
                Inbound::Down { ep } => (ep, 255),
                Inbound::Frame { ep, frame } => (ep, frame.sysid),
                Inbound::Wake => (0, 0),
            })
            .collect()
    }

    #[test]
    fn a_flooding_endpoint_loses_its_oldest_frames_and_delays_nobody() {
        let stats = Arc::new(LinkStats::default());
        let (tx, rx) = channel(3, stats.clone());
        tx.send(up(1)).unwrap();
        tx.send(up(2)).unwrap();
        for s in 1..=10 {
            tx.send(Inbound::Frame { ep: 1, frame: frame(s) }).unwrap();
        }
        tx.send(Inbound::Frame { ep: 2, frame: frame(100) }).unwrap();
        tx.send(Inbound::Down { ep: 1 }).unwrap();
        assert_eq!(rx.pending(), 7);
        // endpoint 1 kept its newest 3; endpoint 2's frame comes second, not after the flood
        assert_eq!(drain(&rx), vec![(1, 0), (2, 0), (1, 8), (2, 100), (1, 9), (1, 10), (1, 255)]);
        assert_eq!(stats.snapshot().inbound_dropped, 7);
        // nothing after a Down; the endpoint is forgotten once its Down is taken
        tx.send(Inbound::Frame { ep: 1, frame: frame(11) }).unwrap();
        assert_eq!(drain(&rx), vec![(1, 11)], "a frame for an endpoint already down still reaches the core, as before");
        tx.send(Inbound::Wake).unwrap();
        assert!(matches!(rx.try_recv(), Ok(Inbound::Wake)));
    }

    #[test]
    fn waits_are_bounded_and_a_dropped_sender_disconnects() {
        let (tx, rx) = channel(3, Arc::default());
        let t0 = Instant::now();
        assert!(matches!(rx.recv_timeout(Duration::from_millis(50)), Err(RecvTimeoutError::Timeout)));
        assert!(t0.elapsed() >= Duration::from_millis(50));
        let tx2 = tx.clone();
        let t = std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(20));
            tx2.send(Inbound::Frame { ep: 7, frame: frame(1) }).unwrap();
        });
        assert!(matches!(rx.recv_timeout(Duration::from_secs(5)), Ok(Inbound::Frame { ep: 7, .. })), "woken by a send");
        t.join().unwrap();
        drop(tx);
        assert!(matches!(rx.try_recv(), Err(TryRecvError::Disconnected)));
        let (tx, rx) = channel(3, Arc::default());
        drop(rx);
        assert_eq!(tx.send(Inbound::Wake), Err(Closed));
    }
}
