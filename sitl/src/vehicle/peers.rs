//! Bounds on what peers can make the vehicle hold (docs/mavlink.md §13): the peer table of a
//! `udpin` link and the frame queue of every endpoint.
//!
//! - [`PeerTable`]: a `udpin` link keeps at most [`UDPIN_MAX_PEERS`] source addresses. A peer is
//!   admitted only by a datagram holding a CRC-valid frame (random bytes make no peer), and is
//!   forgotten after [`UDPIN_PEER_TIMEOUT`] of wall time without one. A new source beyond the cap is
//!   **refused** (its datagrams ignored, counted in `udp_peers_refused`, logged at most once per 2 s),
//!   never admitted by evicting a peer: a live GCS sends a HEARTBEAT every second, so under a flood of
//!   new source ports the longest-silent peer would be that GCS (every flood port is newer) and
//!   eviction would hand the flood the live peers' slots. Refusing keeps the sessions in use; a
//!   genuine newcomer gets a slot as soon as a silent peer times out.
//! - [`ClientSlots`]: a `tcpin` link serves at most [`TCPIN_MAX_CLIENTS`] clients; a connection beyond
//!   that is closed at once (counted in `tcp_clients_refused`, logged at most once per 2 s). Refused,
//!   not evicting a client, for the same reason as the peer table: the clients in use keep their
//!   sessions, and a slot is free again as soon as a client disconnects.
//! - [`queue`]: the frames waiting for one endpoint's writer task, at most [`EP_QUEUE_FRAMES`];
//!   when full the **oldest** is dropped (counted in `queue_dropped`): telemetry is superseded by the
//!   next sample, and a peer that cannot keep up is better served by the newest frames.

use std::collections::{HashMap, VecDeque};
use std::net::SocketAddr;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use tokio::sync::Notify;

use super::link::EndpointId;
use super::stats::{LinkStats, bump};
use super::throttle::Throttle;

/// Most peers (source addresses) one `udpin` link keeps. A SITL session has a few ground stations,
/// a companion and a tool or two on a link; 32 leaves room for all and bounds the cost of a flood:
/// every stream frame is copied to every peer (1 000 dead peers: 11 % of a core for good at 1×,
/// 137 % and a growing RSS at `--speedup 20`, measured on the release binary before this bound).
pub const UDPIN_MAX_PEERS: usize = 32;

/// Most clients one `tcpin` link serves at once. Each holds two tasks, a read buffer and an endpoint
/// queue of up to [`EP_QUEUE_FRAMES`] frames, and gets a copy of every stream frame: as for
/// [`UDPIN_MAX_PEERS`], room for every ground station, companion and tool of a session. A connection
/// beyond it is closed at once (counted in `tcp_clients_refused`, logged at most once per 2 s); a
/// client that disconnects frees its slot.
pub const TCPIN_MAX_CLIENTS: usize = 32;

/// Wall time after which a silent `udpin` peer is forgotten. Every MAVLink component sends a
/// HEARTBEAT at 1 Hz; ground stations call a link lost after 3–5 s without one (MAVSDK 3 s, QGC
/// 3.5 s), so 10 s (ten missed heartbeats) outlives any pause of a live peer while freeing a dead
/// one's slot quickly. Wall time, not simulated time: at `--speedup 20` a simulated timeout would
/// drop a live GCS after half a second.
pub const UDPIN_PEER_TIMEOUT: Duration = Duration::from_secs(10);

/// Frames queued for one endpoint before the oldest is dropped. The default streams are ~49 frames
/// per simulated second, ~1 000 per wall second at `--speedup 20`: 1 024 frames is a wall second
/// of them there (20 s at 1×), enough for a writer that was not scheduled for a while or a TCP
/// client that stalls briefly. A stalled peer holds at most 1 024 frames (~100 kB; frames are
/// shared between endpoints, so a peer that keeps up costs only its slots).
pub const EP_QUEUE_FRAMES: usize = 1024;

/// Shortest wall time between two "peer table full" log lines of one link.
const REFUSAL_LOG_EVERY: Duration = Duration::from_secs(2);

/// What [`PeerTable::admit`] decided for a datagram's source.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Admit {
    /// A peer already in the table.
    Known(EndpointId),
    /// A new peer: the caller makes its endpoint with this id.
    New(EndpointId),
    /// Not admitted (table full, or no valid frame from a new source).
    Refused,
}

struct Peer {
    ep: EndpointId,
    last_heard: Instant,
}

/// The peers of one `udpin` link, bounded (see the module docs).
pub(crate) struct PeerTable {
    peers: HashMap<SocketAddr, Peer>,
    cap: usize,
    timeout: Duration,
    /// Refusals since the last log line, and when that was.
    /// The refusal log line's rate limit.
    refusals: Throttle,
}

impl PeerTable {
    pub(crate) fn new(cap: usize, timeout: Duration) -> Self {
        PeerTable { peers: HashMap::with_capacity(cap), cap, timeout, refusals: Throttle::default() }
    }

    pub(crate) fn len(&self) -> usize {
        self.peers.len()
    }

    /// A datagram from `from` at `now`; `valid`: it held a CRC-valid frame (only that admits a new
    /// peer or keeps a peer alive). `new_ep` makes the id of a new peer's endpoint.
    pub(crate) fn admit(
        &mut self,
        from: SocketAddr,
        valid: bool,
        now: Instant,
        stats: &LinkStats,
        link: usize,
        new_ep: impl FnOnce() -> EndpointId,
    ) -> Admit {
        if let Some(p) = self.peers.get_mut(&from) {
            if valid {
                p.last_heard = now;
            }
            return Admit::Known(p.ep);
        }
        if !valid {
            return Admit::Refused;
        }
        if self.peers.len() >= self.cap {
            bump(&stats.udp_peers_refused);
            if let Some(n) = self.refusals.note(now, REFUSAL_LOG_EVERY) {
                tracing::warn!(
                    "link {link}: peer table full ({} peers): refused {n} datagram(s) from new sources since the last report, latest {from}",
                    self.cap
                );
            }
            return Admit::Refused;
        }
        let ep = new_ep();
        self.peers.insert(from, Peer { ep, last_heard: now });
        Admit::New(ep)
    }

    /// Forgets the peers silent for the timeout at `now`; their endpoints, for the core to close.
    pub(crate) fn expire(&mut self, now: Instant, stats: &LinkStats) -> Vec<(SocketAddr, EndpointId)> {
        let timeout = self.timeout;
        let gone: Vec<(SocketAddr, EndpointId)> =
            self.peers.iter().filter(|(_, p)| now.duration_since(p.last_heard) >= timeout).map(|(a, p)| (*a, p.ep)).collect();
        for (a, _) in &gone {
            self.peers.remove(a);
            bump(&stats.udp_peers_expired);
        }
        gone
    }
}

/// The live clients of one `tcpin` link, bounded (see the module docs).
pub(crate) struct ClientSlots {
    used: Arc<std::sync::atomic::AtomicUsize>,
    cap: usize,
    /// The refusal log line's rate limit.
    refusals: Throttle,
}

/// One client's slot: freed when dropped (its reader ends).
#[derive(Debug)]
pub(crate) struct ClientSlot(Arc<std::sync::atomic::AtomicUsize>);

impl Drop for ClientSlot {
    fn drop(&mut self) {
        self.0.fetch_sub(1, std::sync::atomic::Ordering::AcqRel);
    }
}

impl ClientSlots {
    pub(crate) fn new(cap: usize) -> Self {
        ClientSlots { used: Arc::default(), cap, refusals: Throttle::default() }
    }

    /// Clients holding a slot now.
    pub(crate) fn used(&self) -> usize {
        self.used.load(std::sync::atomic::Ordering::Acquire)
    }

    /// A slot for the client `from` accepted at `now`, or `None` (full: counted and logged, the caller
    /// closes the connection).
    pub(crate) fn take(&mut self, from: SocketAddr, now: Instant, stats: &LinkStats, link: usize) -> Option<ClientSlot> {
        use std::sync::atomic::Ordering;
        // only the acceptor takes slots, readers only free them: no race past the cap
        if self.used.load(Ordering::Acquire) < self.cap {
            self.used.fetch_add(1, Ordering::AcqRel);
            return Some(ClientSlot(self.used.clone()));
        }
        bump(&stats.tcp_clients_refused);
        if let Some(n) = self.refusals.note(now, REFUSAL_LOG_EVERY) {
            tracing::warn!(
                "link {link}: {} TCP clients connected (the most served): closed {n} connection(s) since the last report, latest from {from}",
                self.cap
            );
        }
        None
    }
}

struct Shared {
    inner: Mutex<Inner>,
    notify: Notify,
    cap: usize,
    stats: Arc<LinkStats>,
}

#[derive(Default)]
struct Inner {
    frames: VecDeque<Arc<Vec<u8>>>,
    /// The sending side is gone: the writer ends once the queue is empty.
    closed: bool,
}

/// The core's side of an endpoint's queue ([`super::link::EpTx::Task`]); dropping it ends the writer.
#[derive(Debug)]
pub(crate) struct QueueTx(Arc<Shared>);

/// The writer task's side.
pub(crate) struct QueueRx(Arc<Shared>);

impl std::fmt::Debug for Shared {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Shared").field("cap", &self.cap).finish_non_exhaustive()
    }
}

/// A queue of at most `cap` frames for one endpoint, dropping the oldest (counted in
/// `stats.queue_dropped`).
pub(crate) fn queue(cap: usize, stats: Arc<LinkStats>) -> (QueueTx, QueueRx) {
    let s = Arc::new(Shared { inner: Mutex::new(Inner::default()), notify: Notify::new(), cap: cap.max(1), stats });
    (QueueTx(s.clone()), QueueRx(s))
}

impl Shared {
    fn lock(&self) -> std::sync::MutexGuard<'_, Inner> {
        // a writer that panicked holding the lock left the queue as it was: keep using it
        self.inner.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
    }
}

impl QueueTx {
    /// Queues `frame`, dropping the oldest when full.
    pub(crate) fn send(&self, frame: Arc<Vec<u8>>) {
        {
            let mut q = self.0.lock();
            if q.frames.len() >= self.0.cap {
                q.frames.pop_front();
                bump(&self.0.stats.queue_dropped);
            }
            q.frames.push_back(frame);
        }
        self.0.notify.notify_one();
    }
}

impl Drop for QueueTx {
    fn drop(&mut self) {
        self.0.lock().closed = true;
        self.0.notify.notify_one();
    }
}

impl QueueRx {
    /// The oldest frame, waiting for one; `None` once the sender is gone and the queue is empty.
    pub(crate) async fn recv(&mut self) -> Option<Arc<Vec<u8>>> {
        loop {
            {
                let mut q = self.0.lock();
                if let Some(f) = q.frames.pop_front() {
                    return Some(f);
                }
                if q.closed {
                    return None;
                }
            }
            // a permit is stored when nobody waits: a frame queued between the check and here wakes us
            self.0.notify.notified().await;
        }
    }

    /// The oldest frame without waiting (tests).
    #[cfg(test)]
    pub(crate) fn try_recv(&mut self) -> Option<Arc<Vec<u8>>> {
        self.0.lock().frames.pop_front()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn addr(port: u16) -> SocketAddr {
        SocketAddr::from(([127, 0, 0, 1], port))
    }

    #[test]
    fn the_table_is_capped_refuses_newcomers_and_expires_the_silent() {
        let stats = LinkStats::default();
        let t0 = Instant::now();
        let mut t = PeerTable::new(2, Duration::from_secs(10));
        let mut next = 0;
        let mut admit = |t: &mut PeerTable, port, valid, at: Duration| {
            t.admit(addr(port), valid, t0 + at, &stats, 0, || {
                next += 1;
                next
            })
        };
        assert_eq!(admit(&mut t, 1, false, Duration::ZERO), Admit::Refused, "garbage makes no peer");
        assert_eq!(admit(&mut t, 1, true, Duration::ZERO), Admit::New(1));
        assert_eq!(admit(&mut t, 2, true, Duration::ZERO), Admit::New(2));
        assert_eq!(admit(&mut t, 3, true, Duration::from_secs(1)), Admit::Refused, "full: refused, nobody evicted");
        assert_eq!(admit(&mut t, 1, true, Duration::from_secs(5)), Admit::Known(1));
        assert_eq!(t.expire(t0 + Duration::from_secs(9), &stats), vec![]);
        // peer 2 silent for 10 s: gone; peer 1 was heard at 5 s
        assert_eq!(t.expire(t0 + Duration::from_secs(10), &stats), vec![(addr(2), 2)]);
        assert_eq!(admit(&mut t, 3, true, Duration::from_secs(10)), Admit::New(3));
        assert_eq!(t.len(), 2);
        let s = stats.snapshot();
        assert_eq!((s.udp_peers_refused, s.udp_peers_expired), (1, 1), "{s:?}");
    }

    #[test]
    fn client_slots_are_capped_and_freed_when_dropped() {
        let stats = LinkStats::default();
        let mut slots = ClientSlots::new(2);
        let now = Instant::now();
        let a = slots.take(addr(1), now, &stats, 0).expect("a slot");
        let _b = slots.take(addr(2), now, &stats, 0).expect("a slot");
        assert!(slots.take(addr(3), now, &stats, 0).is_none(), "full");
        assert!(slots.take(addr(4), now, &stats, 0).is_none(), "full");
        drop(a);
        assert_eq!(slots.used(), 1);
        assert!(slots.take(addr(5), now, &stats, 0).is_some(), "a freed slot is taken");
        assert_eq!(stats.snapshot().tcp_clients_refused, 2);
    }

    #[tokio::test]
    async fn a_full_queue_drops_the_oldest_and_a_dropped_sender_ends_the_reader() {
        let stats = Arc::new(LinkStats::default());
        let (tx, mut rx) = queue(3, stats.clone());
        for i in 0..5u8 {
            tx.send(Arc::new(vec![i]));
        }
        drop(tx);
        let mut got = Vec::new();
        while let Some(f) = rx.recv().await {
            got.push(f[0]);
        }
        assert_eq!(got, vec![2, 3, 4], "the newest kept");
        assert_eq!(stats.snapshot().queue_dropped, 2);
    }

    #[tokio::test]
    async fn the_reader_wakes_for_a_frame_sent_while_it_waits() {
        let (tx, mut rx) = queue(4, Arc::default());
        let reader = tokio::spawn(async move { rx.recv().await });
        tokio::task::yield_now().await;
        tx.send(Arc::new(vec![9]));
        let got = tokio::time::timeout(Duration::from_secs(5), reader).await.expect("woken").expect("joined");
        assert_eq!(got.as_deref(), Some(&vec![9]));
    }
}
