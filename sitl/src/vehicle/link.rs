//! Transports: `udpout:`, `udpin:`, `tcpin:` and `serial:` links on tokio, each split into
//! *endpoints* (one per peer) so the router can send to one peer of a `udpin`/`tcpin` link.
//!
//! - `udpout:HOST:PORT` binds an ephemeral port (on 127.0.0.1 when HOST is loopback) and sends to
//!   HOST:PORT; whatever arrives on that socket belongs to the same endpoint. One endpoint, up at once.
//! - `udpin:HOST:PORT` binds HOST:PORT; a new source address that sends a CRC-valid frame becomes an
//!   endpoint (replies go to that peer only, unlike rust-mavlink's `udpin`, which answers the last
//!   sender), at most [`UDPIN_MAX_PEERS`] at once, each forgotten after [`UDPIN_PEER_TIMEOUT`](super::peers::UDPIN_PEER_TIMEOUT) of
//!   silence; a new source beyond the cap is refused ([`super::peers`]).
//! - `tcpin:HOST:PORT` listens; every accepted client is an endpoint until it disconnects, at most
//!   [`TCPIN_MAX_CLIENTS`] at once; a connection beyond the cap is closed at once ([`super::peers`]).
//! - `serial:PATH:BAUD` opens the port; on EOF or error it is closed and reopened with a backoff
//!   (`auv_mavlink::Backoff`, 1 s doubling to 8 s), never spinning on a dead port.
//!
//! URLs are parsed by `auv_mavlink::link_url` (shared with the companion's `--connect`); `tcpout:` parses
//! but is refused here ([`SCHEMES`]).
//!
//! Link tasks only move bytes and frames: UDP datagrams are scanned one by one, TCP/serial bytes as a
//! stream (`auv_mavlink::frame::FrameScanner`). Frames go to the vehicle core over a channel bounded
//! per endpoint and served round robin ([`super::inbound`]); what
//! the core sends waits in a bounded queue per endpoint ([`super::peers::queue`], the oldest frame
//! dropped when a peer does not keep up).

use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

use auv_mavlink::{Backoff, Scheme};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, UdpSocket};
use tokio::task::JoinHandle;

use super::VehicleError;
use super::inbound::InboundTx;
use super::peers::{
    Admit, ClientSlot, ClientSlots, EP_QUEUE_FRAMES, PeerTable, QueueRx, QueueTx, TCPIN_MAX_CLIENTS, UDPIN_MAX_PEERS, queue,
};
use super::stats::{LinkStats, bump};
use auv_mavlink::frame::{Frame, FrameScanner};

/// A link as given on the command line (`--link URL`): the shared [`auv_mavlink::LinkUrl`] (one parser
/// for the vehicle and the companion). The vehicle opens the kinds in [`SCHEMES`] (no `tcpout`).
pub use auv_mavlink::LinkUrl as LinkSpec;

/// The link kinds the vehicle opens.
pub const SCHEMES: &[Scheme] = &[Scheme::UdpOut, Scheme::UdpIn, Scheme::TcpIn, Scheme::Serial];

/// One peer of one link.
pub type EndpointId = u32;

/// Where the frames for one endpoint go.
#[derive(Debug)]
pub(crate) enum EpTx {
    /// A link task's bounded queue (the bytes of one message are shared by every endpoint it goes to).
    Task(QueueTx),
    /// A memory port's queue, read on the core's own thread ([`super::MemoryVehicle::recv_into`]).
    Memory(MemQueue),
}

impl EpTx {
    /// Sends `bytes`; `shared` is the `Arc` of these bytes, made on the first task endpoint.
    pub(crate) fn send(&mut self, bytes: &[u8], shared: &mut Option<Arc<Vec<u8>>>) {
        match self {
            EpTx::Task(tx) => {
                let b = shared.get_or_insert_with(|| Arc::new(bytes.to_vec()));
                tx.send(b.clone());
            }
            EpTx::Memory(q) => q.push(bytes),
        }
    }
}

/// The frames queued for a memory port, back to back in one buffer (no allocation per frame); at most
/// `cap` frames, the oldest dropped first when full (counted in `queue_dropped`), as a task
/// endpoint's queue ([`super::peers::queue`]).
#[derive(Debug)]
pub(crate) struct MemQueue {
    data: Vec<u8>,
    /// Offset of the first unread frame in `data`.
    head: usize,
    /// Lengths of the unread frames, oldest first.
    lens: std::collections::VecDeque<usize>,
    cap: usize,
    stats: Arc<LinkStats>,
}

impl MemQueue {
    pub(crate) fn new(cap: usize, stats: Arc<LinkStats>) -> Self {
        MemQueue { data: Vec::new(), head: 0, lens: std::collections::VecDeque::new(), cap: cap.max(1), stats }
    }

    pub(crate) fn push(&mut self, bytes: &[u8]) {
        if self.lens.len() >= self.cap
            && let Some(n) = self.lens.pop_front()
        {
            // a port not read: its oldest frame goes (`pop_into` compacts the buffer)
            self.head += n;
            bump(&self.stats.queue_dropped);
            if self.head >= 1 << 16 && self.head * 2 >= self.data.len() {
                self.data.drain(..self.head);
                self.head = 0;
            }
        }
        self.data.extend_from_slice(bytes);
        self.lens.push_back(bytes.len());
    }

    /// The oldest frame into `out` (replacing its contents); false if none is queued.
    pub(crate) fn pop_into(&mut self, out: &mut Vec<u8>) -> bool {
        let Some(n) = self.lens.pop_front() else { return false };
        out.clear();
        out.extend_from_slice(&self.data[self.head..self.head + n]);
        self.head += n;
        if self.lens.is_empty() {
            self.data.clear();
            self.head = 0;
        } else if self.head >= 1 << 16 && self.head * 2 >= self.data.len() {
            // a port read less often than written to: drop what was read
            self.data.drain(..self.head);
            self.head = 0;
        }
        true
    }
}

/// What link tasks tell the vehicle core.
#[derive(Debug)]
pub(crate) enum Inbound {
    Up {
        ep: EndpointId,
        link: usize,
        tx: EpTx,
        desc: String,
    },
    Down {
        ep: EndpointId,
    },
    Frame {
        ep: EndpointId,
        frame: Frame,
    },
    /// Wake the core (stop requested).
    Wake,
}

/// What a link bound to (for tests: port 0 → the real port).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BoundLink {
    pub spec: LinkSpec,
    /// The local socket address (UDP/TCP); `None` for serial.
    pub local: Option<SocketAddr>,
}

pub(crate) struct LinkCtx {
    pub link: usize,
    pub core: InboundTx,
    pub stats: Arc<LinkStats>,
    pub next_ep: Arc<AtomicU32>,
    /// How long a silent `udpin` peer is kept.
    pub peer_timeout: Duration,
}

impl LinkCtx {
    fn new_ep(&self) -> EndpointId {
        self.next_ep.fetch_add(1, Ordering::Relaxed)
    }

    /// A bounded queue for a new endpoint's writer.
    fn queue(&self) -> (QueueTx, QueueRx) {
        queue(EP_QUEUE_FRAMES, self.stats.clone())
    }
}

async fn resolve(addr: &str) -> Result<SocketAddr, VehicleError> {
    let mut it = tokio::net::lookup_host(addr).await.map_err(|e| VehicleError::Link(format!("{addr}: {e}")))?;
    it.next().ok_or_else(|| VehicleError::Link(format!("{addr}: no address")))
}

/// Binds/opens the link and spawns its tasks.
pub(crate) async fn start(spec: &LinkSpec, ctx: LinkCtx, tasks: &mut Vec<JoinHandle<()>>) -> Result<BoundLink, VehicleError> {
    spec.check_scheme(SCHEMES).map_err(|e| VehicleError::Config(e.to_string()))?;
    match spec {
        LinkSpec::UdpOut(addr) => {
            let peer = resolve(addr).await?;
            let bind: SocketAddr = match peer {
                SocketAddr::V4(a) if a.ip().is_loopback() => "127.0.0.1:0".parse().map_err(|_| VehicleError::Link("bind".into()))?,
                SocketAddr::V4(_) => "0.0.0.0:0".parse().map_err(|_| VehicleError::Link("bind".into()))?,
                SocketAddr::V6(_) => "[::]:0".parse().map_err(|_| VehicleError::Link("bind".into()))?,
            };
            let sock = Arc::new(UdpSocket::bind(bind).await.map_err(|e| VehicleError::Link(format!("udpout:{addr}: bind: {e}")))?);
            let local = sock.local_addr().ok();
            let ep = ctx.new_ep();
            let (tx, rx) = ctx.queue();
            let _ = ctx.core.send(Inbound::Up { ep, link: ctx.link, tx: EpTx::Task(tx), desc: format!("udpout:{peer}") });
            tasks.push(tokio::spawn(udp_writer(sock.clone(), peer, rx, ctx.stats.clone())));
            tasks.push(tokio::spawn(udp_reader(sock, ctx, Some(ep))));
            Ok(BoundLink { spec: spec.clone(), local })
        }
        LinkSpec::UdpIn(addr) => {
            let a = resolve(addr).await?;
            let sock = Arc::new(UdpSocket::bind(a).await.map_err(|e| VehicleError::Link(format!("udpin:{addr}: bind: {e}")))?);
            let local = sock.local_addr().ok();
            tasks.push(tokio::spawn(udp_reader(sock, ctx, None)));
            Ok(BoundLink { spec: spec.clone(), local })
        }
        LinkSpec::TcpIn(addr) => {
            let a = resolve(addr).await?;
            let l = TcpListener::bind(a).await.map_err(|e| VehicleError::Link(format!("tcpin:{addr}: bind: {e}")))?;
            let local = l.local_addr().ok();
            tasks.push(tokio::spawn(tcp_acceptor(l, ctx)));
            Ok(BoundLink { spec: spec.clone(), local })
        }
        LinkSpec::Serial { path, baud } => {
            tasks.push(tokio::spawn(serial_loop(path.clone(), *baud, ctx)));
            Ok(BoundLink { spec: spec.clone(), local: None })
        }
        LinkSpec::TcpOut(_) => Err(VehicleError::Config(format!("link `{spec}`: the vehicle listens (tcpin), it does not connect out"))),
    }
}

async fn udp_writer(sock: Arc<UdpSocket>, peer: SocketAddr, mut rx: QueueRx, stats: Arc<LinkStats>) {
    while let Some(bytes) = rx.recv().await {
        match sock.send_to(&bytes, peer).await {
            Ok(_) => bump(&stats.frames_sent),
            // Nobody listening (ICMP unreachable) or a full buffer: UDP is lossy, carry on.
            Err(e) => tracing::trace!("udp send to {peer}: {e}"),
        }
    }
}

/// `fixed`: the endpoint of a udpout link; `None`: a udpin link (an endpoint per source address, in a
/// bounded [`PeerTable`], its silent peers expired on a timer).
async fn udp_reader(sock: Arc<UdpSocket>, ctx: LinkCtx, fixed: Option<EndpointId>) {
    let mut buf = vec![0u8; 65536];
    let mut peers = PeerTable::new(UDPIN_MAX_PEERS, ctx.peer_timeout);
    let mut scanner = FrameScanner::new();
    let mut frames = Vec::new();
    let mut errors = 0u32;
    // a quarter of the timeout: a silent peer goes within 1.25 timeouts
    let mut sweep = tokio::time::interval((ctx.peer_timeout / 4).max(Duration::from_millis(10)));
    sweep.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    loop {
        let received = tokio::select! {
            r = sock.recv_from(&mut buf) => r,
            _ = sweep.tick(), if fixed.is_none() => {
                for (addr, ep) in peers.expire(Instant::now(), &ctx.stats) {
                    tracing::info!("link {}: peer {addr} silent for {:?}: forgotten", ctx.link, ctx.peer_timeout);
                    if ctx.core.send(Inbound::Down { ep }).is_err() {
                        return;
                    }
                }
                continue;
            }
        };
        let (n, from) = match received {
            Ok(r) => {
                errors = 0;
                r
            }
            Err(e) => {
                // ECONNREFUSED from an earlier send to a closed port, etc.: not fatal; back off if it repeats.
                errors = errors.saturating_add(1);
                tracing::trace!("udp recv on link {}: {e}", ctx.link);
                if errors > 3 {
                    tokio::time::sleep(Duration::from_millis(10)).await;
                }
                continue;
            }
        };
        frames.clear();
        scanner.push_datagram(&buf[..n], &ctx.stats, &mut frames);
        let ep = match fixed {
            Some(ep) => ep,
            None => {
                let valid = frames.iter().any(|f| f.known);
                match peers.admit(from, valid, Instant::now(), &ctx.stats, ctx.link, || ctx.new_ep()) {
                    Admit::Known(ep) => ep,
                    Admit::Refused => continue,
                    Admit::New(ep) => {
                        let (tx, rx) = ctx.queue();
                        tokio::spawn(udp_writer(sock.clone(), from, rx, ctx.stats.clone()));
                        tracing::info!("link {}: new peer {from} ({} of {UDPIN_MAX_PEERS})", ctx.link, peers.len());
                        if ctx
                            .core
                            .send(Inbound::Up { ep, link: ctx.link, tx: EpTx::Task(tx), desc: format!("udpin peer {from}") })
                            .is_err()
                        {
                            return;
                        }
                        ep
                    }
                }
            }
        };
        if ctx.core.send_frames(ep, &mut frames).is_err() {
            return;
        }
    }
}

async fn tcp_acceptor(l: TcpListener, ctx: LinkCtx) {
    let mut slots = ClientSlots::new(TCPIN_MAX_CLIENTS);
    loop {
        let (stream, from) = match l.accept().await {
            Ok(s) => s,
            Err(e) => {
                tracing::warn!("tcpin accept: {e}");
                tokio::time::sleep(Duration::from_millis(100)).await;
                continue;
            }
        };
        let Some(slot) = slots.take(from, Instant::now(), &ctx.stats, ctx.link) else {
            // closed at once: no endpoint, no task, no buffer
            drop(stream);
            continue;
        };
        let _ = stream.set_nodelay(true);
        let ep = ctx.new_ep();
        let (tx, rx) = ctx.queue();
        tracing::info!("link {}: TCP client {from} ({} of {TCPIN_MAX_CLIENTS})", ctx.link, slots.used());
        if ctx.core.send(Inbound::Up { ep, link: ctx.link, tx: EpTx::Task(tx), desc: format!("tcpin client {from}") }).is_err() {
            return;
        }
        let (r, w) = stream.into_split();
        tokio::spawn(stream_writer(w, rx, ctx.stats.clone()));
        tokio::spawn(stream_reader(r, ep, ctx.core.clone(), ctx.stats.clone(), Some(slot)));
    }
}

async fn stream_writer<W: AsyncWriteExt + Unpin>(mut w: W, mut rx: QueueRx, stats: Arc<LinkStats>) {
    while let Some(bytes) = rx.recv().await {
        if let Err(e) = w.write_all(&bytes).await {
            tracing::debug!("stream write: {e}");
            return;
        }
        bump(&stats.frames_sent);
    }
}

/// Reads until EOF or error, then reports the endpoint down (and frees its `tcpin` slot, if any).
async fn stream_reader<R: AsyncReadExt + Unpin>(
    mut r: R,
    ep: EndpointId,
    core: InboundTx,
    stats: Arc<LinkStats>,
    slot: Option<ClientSlot>,
) {
    let mut buf = vec![0u8; 4096];
    let mut scanner = FrameScanner::new();
    let mut frames = Vec::new();
    loop {
        match r.read(&mut buf).await {
            Ok(0) => break,
            Ok(n) => {
                frames.clear();
                scanner.push_stream(&buf[..n], &stats, &mut frames);
                if core.send_frames(ep, &mut frames).is_err() {
                    return;
                }
            }
            Err(e) => {
                tracing::info!("stream read: {e}");
                break;
            }
        }
    }
    let _ = core.send(Inbound::Down { ep });
    drop(slot);
}

async fn serial_loop(path: String, baud: u32, ctx: LinkCtx) {
    let mut backoff = Backoff::new(Duration::from_secs(1), Duration::from_secs(8));
    loop {
        let port = tokio_serial::SerialStream::open(&tokio_serial::new(&path, baud));
        match port {
            Ok(port) => {
                backoff.reset();
                let ep = ctx.new_ep();
                let (tx, rx) = ctx.queue();
                tracing::info!("serial {path} @ {baud} open");
                if ctx.core.send(Inbound::Up { ep, link: ctx.link, tx: EpTx::Task(tx), desc: format!("serial {path}") }).is_err() {
                    return;
                }
                let (r, w) = tokio::io::split(port);
                let writer = tokio::spawn(stream_writer(w, rx, ctx.stats.clone()));
                stream_reader(r, ep, ctx.core.clone(), ctx.stats.clone(), None).await;
                writer.abort();
                tracing::warn!("serial {path}: closed; reopening in {:?}", backoff.peek());
            }
            Err(e) => tracing::warn!("serial {path}: {e}; retrying in {:?}", backoff.peek()),
        }
        tokio::time::sleep(backoff.next_delay()).await;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_link_urls() {
        let p = |s: &str| LinkSpec::parse_supported(s, SCHEMES);
        assert_eq!(p("udpout:127.0.0.1:14550"), Ok(LinkSpec::UdpOut("127.0.0.1:14550".into())));
        assert_eq!(p("udpin://0.0.0.0:14580"), Ok(LinkSpec::UdpIn("0.0.0.0:14580".into())));
        assert_eq!(p("tcpin::5760"), Ok(LinkSpec::TcpIn("0.0.0.0:5760".into())));
        assert_eq!(p("serial:/dev/ttyUSB0:57600"), Ok(LinkSpec::Serial { path: "/dev/ttyUSB0".into(), baud: 57600 }));
        for bad in ["udpout:host", "ftp:1:2", "udpin:1.2.3.4:99999", "tcpout:127.0.0.1:5760"] {
            let e = p(bad).unwrap_err();
            assert!(e.to_string().starts_with(&format!("link `{bad}`: ")), "{e}");
        }
    }
}
