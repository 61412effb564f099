//! A small ground station, the one used by `auvspeed demo`, by the companion's and the vehicle's
//! integration tests and by the vehicle's UDP bench: learn the vehicle's address, send and receive
//! MAVLink 2 ([`crate::frame`]), upload a mission, command with COMMAND_ACK.
//!
//! - **Transport**: any [`GcsLink`] (datagrams in, datagrams out). [`UdpLink`], a tokio UDP socket,
//!   is the default ([`Gcs::bind`]); an in-process link (the demo's memory transport) implements the
//!   trait on byte queues, so the protocol code here is the same for both.
//! - **Identity**: the `sysid`/`compid` given to [`Gcs::bind`] (255/190 as MAVProxy and QGC use).
//! - **Peer** (UDP): set with [`Gcs::set_peer`] (the vehicle listens: a `udpin` link), or learned from the
//!   first datagram received (the vehicle sends first: a `udpout` link to us); the first one sticks.
//! - **The vehicle**: [`Gcs::target`] is what commands, MISSION_COUNT and the items are addressed to
//!   (default (1, 1); tests address component 0, "any"); replies count only from [`Gcs::vehicle`] =
//!   (target system, compid 1, the autopilot).
//! - **Receiving**: each datagram is scanned whole (several frames per datagram are fine); frames are
//!   handed out one at a time as an [`Rx`] (the frame as received, bytes unchanged, and its decoded
//!   message when the dialect knows and accepts it).
//! - **Waiting**: every wait is bounded ([`Gcs::wait_for`] returns `Ok(None)` when the time is up; the
//!   protocol helpers turn that into [`GcsError::Timeout`] naming what was awaited). With
//!   [`Gcs::set_heartbeat_interval`] a GCS heartbeat goes out while waiting, as a real ground station
//!   keeps sending one (a vehicle on `udpin` then keeps the route).
//! - **Sending**: through an optional outgoing filter ([`Gcs::set_outgoing_filter`]), e.g. to sign
//!   with another implementation than [`crate::signing`] (the vehicle's signing tests use rust-mavlink's).
//!
//! The mission upload answers MISSION_REQUEST_INT (and the old MISSION_REQUEST) with MISSION_ITEM_INT
//! frames built by the items themselves ([`EncodeMissionItem`]: frame and command go out raw, whatever
//! the dialect's enums know) and returns the MAV_MISSION_RESULT of the final MISSION_ACK. A vehicle
//! that refuses an item says why in a STATUSTEXT (auv-sitl: "mission item 3: z (altitude) = ..."):
//! the last warning-or-worse text of the vehicle since the upload began is kept
//! ([`Gcs::last_statustext`]) for the caller's error.

use std::collections::VecDeque;
use std::net::SocketAddr;
use std::time::Duration;

use mavlink::MavHeader;
use mavlink::dialects::common::*;
use tokio::net::UdpSocket;
use tokio::time::Instant;

use crate::frame::{EncodeMissionItem, Encoder, Frame, FrameScanner, ScanStats};

/// COMMAND_ACK, MISSION_ACK, MISSION_REQUEST(_INT) message ids (read raw: the command may be unknown).
const COMMAND_ACK_ID: u32 = 77;
const MISSION_ACK_ID: u32 = 47;

/// A MAV_MISSION_RESULT by name ("MAV_MISSION_INVALID_PARAM7"), or "unknown result" for a value the
/// dialect does not know.
pub fn mission_result_name(code: u8) -> String {
    <MavMissionResult as num_traits::FromPrimitive>::from_u8(code).map_or_else(|| "unknown result".to_string(), |r| format!("{r:?}"))
}

/// What went wrong talking to the vehicle.
#[derive(Debug, thiserror::Error)]
pub enum GcsError {
    #[error("{what}: {source}")]
    Io {
        what: &'static str,
        #[source]
        source: std::io::Error,
    },
    #[error("no vehicle address yet (nothing received and no peer set)")]
    NoPeer,
    #[error("no {what} within {within:?}")]
    Timeout { what: String, within: Duration },
    #[error("mission of {0} items: longer than 65535")]
    MissionTooLong(usize),
    #[error("vehicle requested item {seq} of {count}")]
    BadItemRequest { seq: u16, count: u16 },
    #[error("in-process link idle while waiting: nothing more can arrive")]
    Idle,
}

/// What a ground station sends and receives datagrams through (one or more whole frames each).
#[allow(async_fn_in_trait)] // driven by one task at a time: no Send bound wanted on the futures
pub trait GcsLink {
    /// Sends one datagram to the vehicle.
    async fn send(&mut self, bytes: &[u8]) -> Result<(), GcsError>;
    /// The next datagram into `buf` (its length), waiting until `until` at most (`Ok(None)` then).
    async fn recv(&mut self, buf: &mut [u8], until: Instant) -> Result<Option<usize>, GcsError>;
    /// Whether [`GcsLink::send`] has somewhere to send to (the waiting heartbeat is skipped if not).
    fn can_send(&self) -> bool;
}

/// A tokio UDP socket and the vehicle's address (set, or learned from the first datagram).
#[derive(Debug)]
pub struct UdpLink {
    sock: UdpSocket,
    peer: Option<SocketAddr>,
}

impl GcsLink for UdpLink {
    async fn send(&mut self, bytes: &[u8]) -> Result<(), GcsError> {
        let to = self.peer.ok_or(GcsError::NoPeer)?;
        self.sock.send_to(bytes, to).await.map(|_| ()).map_err(|source| GcsError::Io { what: "send", source })
    }

    /// Receive errors (ICMP port unreachable after a send to a closed port, on some systems) are not
    /// fatal on UDP: skipped.
    async fn recv(&mut self, buf: &mut [u8], until: Instant) -> Result<Option<usize>, GcsError> {
        loop {
            match tokio::time::timeout_at(until, self.sock.recv_from(buf)).await {
                Err(_) => return Ok(None),
                Ok(Err(e)) => tracing::debug!("GCS receive: {e}"),
                Ok(Ok((n, from))) => {
                    self.peer.get_or_insert(from);
                    return Ok(Some(n));
                }
            }
        }
    }

    fn can_send(&self) -> bool {
        self.peer.is_some()
    }
}

/// A received frame with its decoded message (None: not in the dialect, or not decodable).
#[derive(Debug, Clone)]
pub struct Rx {
    pub frame: Frame,
    pub msg: Option<MavMessage>,
}

impl Rx {
    /// The frame's header as rust-mavlink spells it.
    pub fn header(&self) -> MavHeader {
        MavHeader { system_id: u32::from(self.frame.sysid), component_id: self.frame.compid, sequence: self.frame.seq }
    }

    /// Whether the frame is from `src` = (sysid, compid).
    pub fn is_from(&self, src: (u8, u8)) -> bool {
        (self.frame.sysid, self.frame.compid) == src
    }
}

/// Rewrites every outgoing frame (see [`Gcs::set_outgoing_filter`]).
pub type OutgoingFilter = Box<dyn FnMut(&[u8]) -> Vec<u8> + Send>;

/// The ground station (see the module docs), on the link `L`.
pub struct Gcs<L = UdpLink> {
    link: L,
    /// Frames sent through [`Gcs::send`] are encoded here (sysid, compid, sequence, optional signer);
    /// public so that a caller can build raw or patched frames for [`Gcs::send_bytes`].
    pub enc: Encoder,
    scanner: FrameScanner,
    stats: ScanStats,
    queue: VecDeque<Frame>,
    buf: Vec<u8>,
    frames: u64,
    target: (u8, u8),
    reply_timeout: Duration,
    heartbeat_every: Option<Duration>,
    /// When the next heartbeat of [`Gcs::set_heartbeat_interval`] is due (None: at once).
    heartbeat_due: Option<Instant>,
    outgoing: Option<OutgoingFilter>,
    /// The last STATUSTEXT of MAV_SEVERITY_WARNING or worse from [`Gcs::vehicle`].
    last_text: Option<String>,
}

impl<L> std::fmt::Debug for Gcs<L> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Gcs").field("enc", &self.enc).field("target", &self.target).finish_non_exhaustive()
    }
}

impl Gcs<UdpLink> {
    /// Binds `local` (port 0: an ephemeral port) as component (`sysid`, `compid`).
    pub async fn bind(local: SocketAddr, sysid: u8, compid: u8) -> Result<Gcs, GcsError> {
        let sock = UdpSocket::bind(local).await.map_err(|source| GcsError::Io { what: "bind", source })?;
        Ok(Gcs::on(UdpLink { sock, peer: None }, sysid, compid))
    }

    /// Binds an ephemeral port on 127.0.0.1.
    pub async fn bind_loopback(sysid: u8, compid: u8) -> Result<Gcs, GcsError> {
        Self::bind(SocketAddr::from(([127, 0, 0, 1], 0)), sysid, compid).await
    }

    pub fn local_addr(&self) -> Result<SocketAddr, GcsError> {
        self.link.sock.local_addr().map_err(|source| GcsError::Io { what: "local address", source })
    }

    /// Sends to `peer` from now on (and no longer learns it from what arrives).
    pub fn set_peer(&mut self, peer: SocketAddr) {
        self.link.peer = Some(peer);
    }

    /// The vehicle's address, once set or learned.
    pub fn peer(&self) -> Option<SocketAddr> {
        self.link.peer
    }

    // Message builders, here (not in the generic impl) so that `Gcs::heartbeat_msg()` needs no link type.

    /// The GCS heartbeat (type GCS, autopilot INVALID, ACTIVE).
    pub fn heartbeat_msg() -> MavMessage {
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: 0,
            mavtype: MavType::MAV_TYPE_GCS,
            autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
            base_mode: MavModeFlag::empty(),
            system_status: MavState::MAV_STATE_ACTIVE,
            mavlink_version: 3,
        })
    }

    /// COMMAND_LONG of `cmd` with params 1..7 to `target` = (sysid, compid), confirmation 0.
    pub fn command_long_to(target: (u8, u8), cmd: MavCmd, p: [f32; 7]) -> MavMessage {
        MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            param1: p[0],
            param2: p[1],
            param3: p[2],
            param4: p[3],
            param5: p[4],
            param6: p[5],
            param7: p[6],
            command: cmd,
            target_system: target.0,
            target_component: target.1,
            confirmation: 0,
        })
    }
}

impl<L: GcsLink> Gcs<L> {
    /// A ground station on `link` as component (`sysid`, `compid`).
    pub fn on(link: L, sysid: u8, compid: u8) -> Gcs<L> {
        Gcs {
            link,
            enc: Encoder::new(sysid, compid),
            scanner: FrameScanner::new(),
            stats: ScanStats::default(),
            queue: VecDeque::new(),
            buf: vec![0; 65536],
            frames: 0,
            target: (1, 1),
            reply_timeout: Duration::from_secs(10),
            heartbeat_every: None,
            heartbeat_due: None,
            outgoing: None,
            last_text: None,
        }
    }

    /// The last STATUSTEXT of severity WARNING or worse (EMERGENCY..=WARNING) the vehicle sent, since
    /// the last [`Gcs::upload_mission`] began (or since the start): why it refused, when it says so.
    pub fn last_statustext(&self) -> Option<&str> {
        self.last_text.as_deref()
    }

    /// The link (e.g. to hand an in-process link back after the mission start).
    pub fn link_mut(&mut self) -> &mut L {
        &mut self.link
    }

    /// Ends the ground station, returning its link.
    pub fn into_link(self) -> L {
        self.link
    }

    /// Addresses commands, MISSION_COUNT and items to `target` = (sysid, compid); default (1, 1).
    pub fn set_target(&mut self, target: (u8, u8)) {
        self.target = target;
    }

    pub fn target(&self) -> (u8, u8) {
        self.target
    }

    /// The component replies are taken from: the target system's autopilot (compid 1).
    pub fn vehicle(&self) -> (u8, u8) {
        (self.target.0, 1)
    }

    /// How long [`Gcs::command_long`], [`Gcs::upload_mission`] wait for each reply; default 10 s.
    pub fn set_reply_timeout(&mut self, within: Duration) {
        self.reply_timeout = within;
    }

    /// While waiting, send a GCS heartbeat at the start of each [`Gcs::wait_for`] and then every `every`.
    pub fn set_heartbeat_interval(&mut self, every: Option<Duration>) {
        self.heartbeat_every = every;
    }

    /// Every frame sent goes through `filter` first (None: sent as encoded).
    pub fn set_outgoing_filter(&mut self, filter: Option<OutgoingFilter>) {
        self.outgoing = filter;
    }

    /// Frames handed out so far.
    pub fn frames_read(&self) -> u64 {
        self.frames
    }

    /// What the scanner counted on this socket.
    pub fn scan_stats(&self) -> &ScanStats {
        &self.stats
    }

    /// Sends `bytes` (one or more frames) to the vehicle, through the outgoing filter.
    pub async fn send_bytes(&mut self, bytes: &[u8]) -> Result<(), GcsError> {
        let filtered = self.outgoing.as_mut().map(|f| f(bytes));
        let out = filtered.as_deref().unwrap_or(bytes);
        self.link.send(out).await
    }

    /// Encodes `msg` as MAVLink 2 and sends it.
    pub async fn send(&mut self, msg: &MavMessage) -> Result<(), GcsError> {
        let b = self.enc.encode(msg);
        self.send_bytes(&b).await
    }

    pub async fn heartbeat(&mut self) -> Result<(), GcsError> {
        self.send(&Gcs::heartbeat_msg()).await
    }

    /// The next frame, waiting until `deadline` at most (`Ok(None)` then).
    pub async fn recv_until(&mut self, deadline: Instant) -> Result<Option<Rx>, GcsError> {
        loop {
            if let Some(f) = self.queue.pop_front() {
                self.frames += 1;
                let msg = if f.known { f.decode().ok() } else { None };
                if let Some(MavMessage::STATUSTEXT(t)) = &msg
                    && (f.sysid, f.compid) == self.vehicle()
                    && t.severity as u8 <= MavSeverity::MAV_SEVERITY_WARNING as u8
                {
                    let raw: [u8; 50] = t.text.into();
                    let n = raw.iter().position(|c| *c == 0).unwrap_or(raw.len());
                    self.last_text = Some(String::from_utf8_lossy(&raw[..n]).into_owned());
                }
                return Ok(Some(Rx { frame: f, msg }));
            }
            let now = Instant::now();
            if now >= deadline {
                return Ok(None);
            }
            if let Some(every) = self.heartbeat_every
                && self.heartbeat_due.is_none_or(|at| now >= at)
            {
                if self.link.can_send() {
                    self.heartbeat().await?;
                }
                self.heartbeat_due = Some(now + every);
            }
            let until = match (self.heartbeat_every, self.heartbeat_due) {
                (Some(_), Some(at)) => at.min(deadline),
                _ => deadline,
            };
            let Some(n) = self.link.recv(&mut self.buf, until).await? else { continue };
            let mut out = Vec::new();
            self.scanner.push_datagram(&self.buf[..n], &self.stats, &mut out);
            self.queue.extend(out);
        }
    }

    /// The next frame, waiting at most `within`.
    pub async fn recv(&mut self, within: Duration) -> Result<Option<Rx>, GcsError> {
        self.recv_until(Instant::now() + within).await
    }

    /// Reads until `f` maps a frame to `Some` (returned) or `within` passes (`Ok(None)`). With a
    /// heartbeat interval set, the first heartbeat goes out at once.
    pub async fn wait_for<T>(&mut self, within: Duration, mut f: impl FnMut(&Rx) -> Option<T>) -> Result<Option<T>, GcsError> {
        let deadline = Instant::now() + within;
        self.heartbeat_due = None;
        while let Some(rx) = self.recv_until(deadline).await? {
            if let Some(t) = f(&rx) {
                return Ok(Some(t));
            }
        }
        Ok(None)
    }

    /// As [`Gcs::wait_for`], `Err(Timeout)` naming `what` when the time is up.
    pub async fn expect<T>(&mut self, within: Duration, what: &str, f: impl FnMut(&Rx) -> Option<T>) -> Result<T, GcsError> {
        self.wait_for(within, f).await?.ok_or_else(|| GcsError::Timeout { what: what.to_string(), within })
    }

    /// Heartbeats every `every` until any frame from the vehicle arrives, at most `tries` times.
    pub async fn wait_vehicle(&mut self, tries: u32, every: Duration) -> Result<(), GcsError> {
        let v = self.vehicle();
        for _ in 0..tries {
            self.heartbeat().await?;
            if self.wait_for(every, |rx| rx.is_from(v).then_some(())).await?.is_some() {
                return Ok(());
            }
        }
        Err(GcsError::Timeout { what: format!("frame from the vehicle ({}/{})", v.0, v.1), within: every * tries })
    }

    /// COMMAND_LONG of `cmd` with params 1..7 to [`Gcs::target`].
    pub fn command_long_msg(&self, cmd: MavCmd, p: [f32; 7]) -> MavMessage {
        Gcs::command_long_to(self.target, cmd, p)
    }

    /// The MAV_RESULT of the vehicle's COMMAND_ACK for command id `cmd`, read raw (the command may be
    /// unknown to the dialect).
    pub async fn wait_ack(&mut self, cmd: u16) -> Result<u8, GcsError> {
        let v = self.vehicle();
        let within = self.reply_timeout;
        self.expect(within, &format!("COMMAND_ACK for command {cmd}"), |rx| {
            if rx.frame.msgid != COMMAND_ACK_ID || !rx.is_from(v) {
                return None;
            }
            let p = rx.frame.payload_padded(3);
            (u16::from_le_bytes([p[0], p[1]]) == cmd).then_some(p[2])
        })
        .await
    }

    /// Sends COMMAND_LONG `cmd` and returns the MAV_RESULT of its ACK.
    pub async fn command_long(&mut self, cmd: MavCmd, p: [f32; 7]) -> Result<u8, GcsError> {
        let m = self.command_long_msg(cmd, p);
        self.send(&m).await?;
        self.wait_ack(cmd as u16).await
    }

    /// Sends a COMMAND_LONG with any command id (patched into the payload) and returns the ACK result.
    pub async fn command_long_raw(&mut self, cmd: u16, p: [f32; 7]) -> Result<u8, GcsError> {
        let m = self.command_long_msg(MavCmd::MAV_CMD_NAV_WAYPOINT, p);
        let bytes = self.enc.encode_patched(&m, 33, |pl| pl[28..30].copy_from_slice(&cmd.to_le_bytes()));
        self.send_bytes(&bytes).await?;
        self.wait_ack(cmd).await
    }

    /// The MAV_MISSION_RESULT of the vehicle's next MISSION_ACK.
    pub async fn wait_mission_ack(&mut self) -> Result<u8, GcsError> {
        let v = self.vehicle();
        let within = self.reply_timeout;
        self.expect(within, "MISSION_ACK", |rx| (rx.frame.msgid == MISSION_ACK_ID && rx.is_from(v)).then(|| rx.frame.payload_padded(4)[2]))
            .await
    }

    /// Uploads `items` with the mission protocol (MISSION_COUNT → MISSION_REQUEST_INT / MISSION_REQUEST
    /// → MISSION_ITEM_INT … → MISSION_ACK) and returns the ACK's MAV_MISSION_RESULT (0 = accepted).
    pub async fn upload_mission<T: EncodeMissionItem>(&mut self, items: &[T]) -> Result<u8, GcsError> {
        let count = u16::try_from(items.len()).map_err(|_| GcsError::MissionTooLong(items.len()))?;
        self.last_text = None;
        self.send(&MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
            count,
            target_system: self.target.0,
            target_component: self.target.1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
            opaque_id: 0,
        }))
        .await?;
        enum Next {
            Request(u16),
            Ack(u8),
        }
        let v = self.vehicle();
        let within = self.reply_timeout;
        loop {
            let next = self
                .expect(within, "MISSION_REQUEST_INT or MISSION_ACK", |rx| {
                    if !rx.is_from(v) {
                        return None;
                    }
                    #[allow(deprecated)] // MISSION_REQUEST: the old protocol, still answered
                    match &rx.msg {
                        Some(MavMessage::MISSION_REQUEST_INT(r)) => Some(Next::Request(r.seq)),
                        Some(MavMessage::MISSION_REQUEST(r)) => Some(Next::Request(r.seq)),
                        _ if rx.frame.msgid == MISSION_ACK_ID => Some(Next::Ack(rx.frame.payload_padded(4)[2])),
                        _ => None,
                    }
                })
                .await?;
            match next {
                Next::Ack(code) => return Ok(code),
                Next::Request(seq) => {
                    let it = items.get(usize::from(seq)).ok_or(GcsError::BadItemRequest { seq, count })?;
                    let bytes = it.mission_item_int(&mut self.enc, self.target);
                    self.send_bytes(&bytes).await?;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A stand-in vehicle (1, 1) on a plain socket: answers what the GCS sends, with our encoder.
    struct FakeVehicle {
        sock: UdpSocket,
        enc: Encoder,
        scanner: FrameScanner,
    }

    impl FakeVehicle {
        async fn new() -> FakeVehicle {
            let sock = UdpSocket::bind("127.0.0.1:0").await.unwrap();
            FakeVehicle { sock, enc: Encoder::new(1, 1), scanner: FrameScanner::new() }
        }
        async fn recv(&mut self) -> (Frame, SocketAddr) {
            let mut buf = vec![0u8; 2048];
            let (n, from) = tokio::time::timeout(Duration::from_secs(5), self.sock.recv_from(&mut buf)).await.unwrap().unwrap();
            let mut out = Vec::new();
            self.scanner.push_datagram(&buf[..n], &ScanStats::default(), &mut out);
            (out.remove(0), from)
        }
        async fn send(&mut self, to: SocketAddr, m: &MavMessage) {
            let b = self.enc.encode(m);
            self.sock.send_to(&b, to).await.unwrap();
        }
    }

    #[derive(Clone, Copy)]
    struct Item(u16);

    impl EncodeMissionItem for Item {
        fn mission_item_int(&self, enc: &mut Encoder, target: (u8, u8)) -> Vec<u8> {
            let m = MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
                seq: self.0,
                target_system: target.0,
                target_component: target.1,
                ..Default::default()
            });
            enc.encode_patched(&m, 38, |p| p[30..32].copy_from_slice(&60_000u16.to_le_bytes()))
        }
    }

    fn ack(command: MavCmd, result: MavResult) -> MavMessage {
        MavMessage::COMMAND_ACK(COMMAND_ACK_DATA { command, result, ..Default::default() })
    }

    #[tokio::test]
    async fn learns_the_peer_commands_and_uploads() {
        let mut v = FakeVehicle::new().await;
        let mut g = Gcs::bind_loopback(255, 190).await.unwrap();
        assert!(matches!(g.heartbeat().await, Err(GcsError::NoPeer)));
        let gcs_addr = g.local_addr().unwrap();
        // the vehicle speaks first; an ACK from another component does not count
        v.send(gcs_addr, &MavMessage::HEARTBEAT(HEARTBEAT_DATA::default())).await;
        let hb = g.recv(Duration::from_secs(5)).await.unwrap().unwrap();
        assert_eq!((hb.frame.sysid, hb.frame.compid, hb.header().sequence), (1, 1, 0));
        assert_eq!(g.peer(), Some(v.sock.local_addr().unwrap()));

        let task = tokio::spawn(async move {
            let (cmd, from) = v.recv().await;
            let Ok(MavMessage::COMMAND_LONG(c)) = cmd.decode() else { panic!("{cmd:?}") };
            assert_eq!((c.command, c.param1, c.target_system, c.target_component), (MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 1, 1));
            assert_eq!((cmd.sysid, cmd.compid), (255, 190));
            let mut other = Encoder::new(1, 191);
            let b = other.encode(&ack(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, MavResult::MAV_RESULT_DENIED));
            v.sock.send_to(&b, from).await.unwrap();
            v.send(from, &ack(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, MavResult::MAV_RESULT_ACCEPTED)).await;
            // mission: COUNT, then request both items, then ACK
            let (count, _) = v.recv().await;
            let Ok(MavMessage::MISSION_COUNT(c)) = count.decode() else { panic!("{count:?}") };
            assert_eq!(c.count, 2);
            let mut seqs = Vec::new();
            for seq in 0..2 {
                let req = MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
                    seq,
                    target_system: 255,
                    target_component: 190,
                    ..Default::default()
                });
                v.send(from, &req).await;
                let (item, _) = v.recv().await;
                let p = item.payload_padded(38);
                seqs.push((u16::from_le_bytes([p[28], p[29]]), u16::from_le_bytes([p[30], p[31]])));
            }
            v.send(
                from,
                &MavMessage::MISSION_ACK(MISSION_ACK_DATA { mavtype: MavMissionResult::MAV_MISSION_NO_SPACE, ..Default::default() }),
            )
            .await;
            seqs
        });
        assert_eq!(g.command_long(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]).await.unwrap(), 0);
        assert_eq!(g.upload_mission(&[Item(0), Item(1)]).await.unwrap(), MavMissionResult::MAV_MISSION_NO_SPACE as u8);
        assert_eq!(task.await.unwrap(), vec![(0, 60_000), (1, 60_000)], "items framed by the items, raw command kept");
        assert!(g.frames_read() >= 5 && g.scan_stats().snapshot().crc_errors == 0);
    }

    #[tokio::test]
    async fn waits_are_bounded_and_heartbeat_while_waiting() {
        let mut v = FakeVehicle::new().await;
        let mut g = Gcs::bind_loopback(255, 190).await.unwrap();
        g.set_peer(v.sock.local_addr().unwrap());
        g.set_reply_timeout(Duration::from_millis(300));
        g.set_heartbeat_interval(Some(Duration::from_millis(100)));
        let t0 = Instant::now();
        let e = g.wait_ack(400).await.unwrap_err();
        assert!(matches!(&e, GcsError::Timeout { .. }) && e.to_string().contains("COMMAND_ACK for command 400"), "{e}");
        assert!(t0.elapsed() >= Duration::from_millis(300) && t0.elapsed() < Duration::from_secs(3));
        // heartbeats went out at the start and every 100 ms
        let mut n = 0;
        while n < 3 {
            let (f, _) = v.recv().await;
            assert_eq!(f.msgid, 0);
            n += 1;
        }
        // an outgoing filter sees (and may rewrite) every frame
        g.set_heartbeat_interval(None);
        g.set_outgoing_filter(Some(Box::new(|b: &[u8]| {
            let mut v = b.to_vec();
            v.push(0xAA);
            v
        })));
        g.heartbeat().await.unwrap();
        let mut buf = [0u8; 64];
        loop {
            let (n, _) = tokio::time::timeout(Duration::from_secs(5), v.sock.recv_from(&mut buf)).await.unwrap().unwrap();
            if buf[n - 1] == 0xAA {
                break;
            }
        }
    }
}
