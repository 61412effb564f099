//! A UDP link proxy for fault injection, seeded: loss, duplication, reordering, delay and jitter,
//! and a one-way cut (for a window, or until lifted), per direction. The client (the companion or a
//! ground station, `udpout` to the proxy) talks to `addr`; the proxy relays to `upstream` (the
//! vehicle's port) from one socket of its own and sends the replies back to the client's last
//! address. Real sockets on loopback throughout.
//!
//! Every decision (drop, duplicate, hold back, extra delay) is drawn from a SplitMix64 stream of
//! its own per direction, in arrival order: the same seed and the same arrivals give the same faults.
//! Reordering holds a datagram back and sends it right after the next one of its direction (or
//! after [`HOLD_MAX`] if none comes: a request/answer protocol must not wait forever on it).

use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Duration;

use auvspeed::rng::SplitMix64;
use tokio::net::UdpSocket;
use tokio::sync::Mutex;

/// The longest a held-back datagram waits for the next one of its direction.
pub const HOLD_MAX: Duration = Duration::from_millis(50);

/// Index of the client → upstream direction in [`Proxy::stats`] and [`Proxy::cut`].
pub const UP: usize = 0;
/// Index of the upstream → client direction.
pub const DOWN: usize = 1;

/// What happens to the datagrams of one direction.
#[derive(Debug, Clone, Copy, Default)]
pub struct Faults {
    /// Probability a datagram is dropped.
    pub loss: f64,
    /// Probability a datagram is sent twice.
    pub dup: f64,
    /// Probability a datagram is held back and sent after the next one (swapping the two).
    pub reorder: f64,
    /// Fixed delay.
    pub delay: Duration,
    /// Extra delay, uniform in [0, jitter): datagrams overtake each other.
    pub jitter: Duration,
}

/// Counters of one direction.
#[derive(Debug, Default)]
pub struct DirStats {
    pub seen: AtomicU64,
    pub dropped: AtomicU64,
    /// Of `dropped`, those dropped by a cut.
    pub cut_dropped: AtomicU64,
    pub duplicated: AtomicU64,
    pub reordered: AtomicU64,
    /// Of `dropped`, the MAVLink frames per message id (every frame of a dropped datagram).
    pub dropped_ids: std::sync::Mutex<std::collections::BTreeMap<u32, u64>>,
}

impl DirStats {
    pub fn get(&self) -> [u64; 5] {
        let g = |a: &AtomicU64| a.load(Ordering::Relaxed);
        [g(&self.seen), g(&self.dropped), g(&self.cut_dropped), g(&self.duplicated), g(&self.reordered)]
    }

    /// MAVLink frames of message id `msgid` in the datagrams dropped so far.
    pub fn dropped_of(&self, msgid: u32) -> u64 {
        self.dropped_ids.lock().map(|m| m.get(&msgid).copied().unwrap_or(0)).unwrap_or(0)
    }

    fn count_dropped(&self, buf: &[u8]) {
        self.dropped.fetch_add(1, Ordering::Relaxed);
        if let Ok(mut m) = self.dropped_ids.lock() {
            for id in frame_ids(buf) {
                *m.entry(id).or_insert(0) += 1;
            }
        }
    }
}

/// The message ids of the MAVLink frames of a datagram, as far as it frames (v2 with or without a
/// signature, v1).
fn frame_ids(d: &[u8]) -> Vec<u32> {
    let mut ids = Vec::new();
    let mut i = 0;
    while i + 8 <= d.len() {
        let (id, len) = match d[i] {
            0xFD if i + 10 <= d.len() => {
                let signed = if d[i + 2] & 1 != 0 { 13 } else { 0 };
                (u32::from(d[i + 7]) | u32::from(d[i + 8]) << 8 | u32::from(d[i + 9]) << 16, usize::from(d[i + 1]) + 12 + signed)
            }
            0xFE => (u32::from(d[i + 5]), usize::from(d[i + 1]) + 8),
            _ => break,
        };
        ids.push(id);
        i += len;
    }
    ids
}

pub struct Proxy {
    pub addr: SocketAddr,
    /// The proxy's own socket towards the upstream (the vehicle sees the client at this address).
    pub back_addr: SocketAddr,
    /// client → upstream ([`UP`]), upstream → client ([`DOWN`]).
    pub stats: Arc<[DirStats; 2]>,
    /// Set to drop everything of that direction (a one-way cut).
    pub cut: Arc<[AtomicBool; 2]>,
    client: Arc<Mutex<Option<SocketAddr>>>,
    front: Arc<UdpSocket>,
    tasks: Vec<tokio::task::JoinHandle<()>>,
}

impl Drop for Proxy {
    fn drop(&mut self) {
        for t in &self.tasks {
            t.abort();
        }
    }
}

impl Proxy {
    /// The client's address as last seen (the proxy answers there).
    pub async fn client(&self) -> Option<SocketAddr> {
        *self.client.lock().await
    }

    /// Cuts direction `dir` for `window` of wall time from now, then lifts the cut.
    pub fn cut_for(&self, dir: usize, window: Duration) -> tokio::task::JoinHandle<()> {
        self.cut[dir].store(true, Ordering::SeqCst);
        let cut = self.cut.clone();
        tokio::spawn(async move {
            tokio::time::sleep(window).await;
            cut[dir].store(false, Ordering::SeqCst);
        })
    }

    /// Sends `bytes` to the client from the proxy's own front socket: what an attacker on the path
    /// (or one spoofing the vehicle's source address) can inject, past any address filter.
    pub async fn inject_down(&self, bytes: &[u8]) -> bool {
        match self.client().await {
            Some(to) => self.front.send_to(bytes, to).await.is_ok(),
            None => false,
        }
    }
}

/// The faults and state of one direction.
struct Dir {
    f: Faults,
    rng: SplitMix64,
    /// A datagram held back, its address and copies.
    held: Option<(Vec<u8>, SocketAddr, u32)>,
}

impl Dir {
    /// Sends `buf` to `to` on `sock` as the faults say (called per datagram, in arrival order).
    fn relay(&mut self, sock: &Arc<UdpSocket>, buf: Vec<u8>, to: SocketAddr, st: &DirStats, cut: &AtomicBool) {
        st.seen.fetch_add(1, Ordering::Relaxed);
        if cut.load(Ordering::Relaxed) {
            st.count_dropped(&buf);
            st.cut_dropped.fetch_add(1, Ordering::Relaxed);
            return;
        }
        // the draws in the order of the proxy before reordering existed (loss, duplication, a delay
        // per copy), so that a seed gives the faults it gave then; the hold-back draw only with it
        if self.rng.next_f64() < self.f.loss {
            st.count_dropped(&buf);
            return;
        }
        let copies = if self.rng.next_f64() < self.f.dup {
            st.duplicated.fetch_add(1, Ordering::Relaxed);
            2
        } else {
            1
        };
        if self.f.reorder > 0.0 && self.rng.next_f64() < self.f.reorder && self.held.is_none() {
            st.reordered.fetch_add(1, Ordering::Relaxed);
            self.held = Some((buf, to, copies));
            return;
        }
        for _ in 0..copies {
            self.send(sock, buf.clone(), to);
        }
        self.release(sock);
    }

    fn send(&mut self, sock: &Arc<UdpSocket>, buf: Vec<u8>, to: SocketAddr) {
        let wait = self.f.delay + self.f.jitter.mul_f64(self.rng.next_f64());
        if wait.is_zero() {
            let _ = sock.try_send_to(&buf, to);
        } else {
            let sock = sock.clone();
            tokio::spawn(async move {
                tokio::time::sleep(wait).await;
                let _ = sock.send_to(&buf, to).await;
            });
        }
    }

    /// The held datagram, once [`HOLD_MAX`] passed without a next one.
    fn release(&mut self, sock: &Arc<UdpSocket>) {
        if let Some((b, t, copies)) = self.held.take() {
            for _ in 0..copies {
                self.send(sock, b.clone(), t);
            }
        }
    }
}

/// Receives on `sock` (the held datagram released after [`HOLD_MAX`] of quiet); None: socket error.
async fn recv(sock: &UdpSocket, buf: &mut [u8], holding: bool) -> Option<Option<(usize, SocketAddr)>> {
    if holding {
        match tokio::time::timeout(HOLD_MAX, sock.recv_from(buf)).await {
            Err(_) => Some(None),
            Ok(r) => r.ok().map(Some),
        }
    } else {
        sock.recv_from(buf).await.ok().map(Some)
    }
}

/// A proxy in front of `upstream`, faults `up` (client → upstream) and `down`, seeded.
pub async fn start(upstream: SocketAddr, up: Faults, down: Faults, seed: u64) -> Proxy {
    let front = Arc::new(UdpSocket::bind("127.0.0.1:0").await.expect("proxy front"));
    let back = Arc::new(UdpSocket::bind("127.0.0.1:0").await.expect("proxy back"));
    let addr = front.local_addr().expect("proxy addr");
    let back_addr = back.local_addr().expect("proxy back addr");
    let stats: Arc<[DirStats; 2]> = Arc::new(Default::default());
    let cut: Arc<[AtomicBool; 2]> = Arc::new(Default::default());
    let client: Arc<Mutex<Option<SocketAddr>>> = Arc::new(Mutex::new(None));
    let t_up = {
        let (front, back, stats, cut, client) = (front.clone(), back.clone(), stats.clone(), cut.clone(), client.clone());
        tokio::spawn(async move {
            let mut d = Dir { f: up, rng: SplitMix64::new(seed), held: None };
            let mut buf = vec![0u8; 65_536];
            while let Some(got) = recv(&front, &mut buf, d.held.is_some()).await {
                let Some((n, from)) = got else {
                    d.release(&back);
                    continue;
                };
                *client.lock().await = Some(from);
                d.relay(&back, buf[..n].to_vec(), upstream, &stats[UP], &cut[UP]);
            }
        })
    };
    let t_down = {
        let (front, back, stats, cut, client) = (front.clone(), back.clone(), stats.clone(), cut.clone(), client.clone());
        tokio::spawn(async move {
            let mut d = Dir { f: down, rng: SplitMix64::new(seed ^ 0x9e37_79b9_7f4a_7c15), held: None };
            let mut buf = vec![0u8; 65_536];
            while let Some(got) = recv(&back, &mut buf, d.held.is_some()).await {
                let Some((n, _)) = got else {
                    d.release(&front);
                    continue;
                };
                let to = *client.lock().await;
                if let Some(to) = to {
                    d.relay(&front, buf[..n].to_vec(), to, &stats[DOWN], &cut[DOWN]);
                }
            }
        })
    };
    Proxy { addr, back_addr, stats, cut, client, front, tasks: vec![t_up, t_down] }
}
