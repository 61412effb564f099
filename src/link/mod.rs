//! The companion's MAVLink link: connection strings, MAVLink 2 framing with optional signing, a
//! receive task, the `.tlog` of both directions, and reconnection with backoff.
//!
//! What is implemented and why (see `docs/mavlink.md` §2, §14):
//! - `udpin:HOST:PORT`, `udpout:HOST:PORT`, `tcpout:HOST:PORT`, `serial:PATH:BAUD` ([`ConnectUrl`],
//!   parsed by `auv_mavlink::link_url`, the parser the vehicle's `--link` uses too), opened with rust-mavlink's async connections (`mavlink::connect_async`, common dialect).
//!   `udpout` sends first (our heartbeat), so a vehicle on `udpin` learns us at once; its socket
//!   is `connect`ed to the vehicle's address, so the kernel delivers only that address's datagrams
//!   (a spoofed frame from another port never reaches the companion). `udpin` cannot send before it
//!   has received ([`Link::send`] returns `Ok(0)`); its socket is `connect`ed to the sender of the
//!   first MAVLink datagram, and relearnt when that peer has been silent for [`UDPIN_PEER_TIMEOUT`].
//! - MAVLink 2 out from the first byte, any version in (`set_allow_recv_any_version(true)`):
//!   pymavlink starts in v1.
//! - Signing (`--signing-key FILE`: 32 bytes, raw or 64 hex digits): the connection verifies
//!   incoming frames with the key (unsigned frames are refused); outgoing frames are signed here.
//! - Frames are serialised here, not by the connection ([`Link::send`]): the bytes that go out are
//!   then exactly the bytes written to the `.tlog` (rust-mavlink assigns its own sequence numbers in
//!   `send()`, so a copy serialised for the log would differ).
//! - Receiving: one task per connection loops on `recv_raw()` and hands decoded frames to the
//!   companion over a channel ([`Inbound`]). Async UDP `recv` retries every error forever and never
//!   returns; liveness is therefore judged by the companion on *wall time since the last vehicle
//!   frame*, not by the receive call. Serial and TCP return `UnexpectedEof` on every call once the
//!   peer is gone (a naive loop spins at 100 % CPU): the task reports [`Inbound::Lost`] once and
//!   ends; the caller drops the connection and reopens it with exponential backoff
//!   ([`Backoff`] from `auv_mavlink::backoff`: 250 ms doubling to 8 s), never busy-looping.
//! - Frames whose payload does not decode (e.g. an enum value the dialect does not know) are
//!   counted and logged with the message id; the link keeps running.

use std::path::Path;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use auv_mavlink::{Scheme, TlogWriter, UrlError};
use mavlink::dialects::common::MavMessage;
use mavlink::{AsyncMavConnection, MAVLinkMessageRaw, MAVLinkV2MessageRaw, MavHeader, Message, SigningConfig, SigningData};
use tokio::sync::mpsc;

/// Errors of the link layer.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    #[error("connection string: {0}")]
    Url(#[from] UrlError),
    #[error("signing key {path}: {reason}")]
    SigningKey { path: String, reason: String },
    #[error("cannot open {url}: {source}")]
    Open {
        url: String,
        #[source]
        source: std::io::Error,
    },
    #[error("send: {0}")]
    Send(#[source] mavlink::error::MessageWriteError),
    #[error("tlog {path}: {source}")]
    Tlog {
        path: String,
        #[source]
        source: std::io::Error,
    },
}

/// A connection string as given to `--connect`: the shared [`auv_mavlink::LinkUrl`] (one parser for
/// the companion and the vehicle). The companion opens the kinds in [`SCHEMES`] ([`Link::open`] refuses
/// `tcpin`, which the vehicle listens with).
pub use auv_mavlink::LinkUrl as ConnectUrl;
/// Exponential backoff for reconnection: 250 ms doubling to 8 s ([`Backoff::default`]).
pub use auv_mavlink::backoff::Backoff;

/// The link kinds the companion opens (with rust-mavlink's connections).
pub const SCHEMES: &[Scheme] = &[Scheme::UdpIn, Scheme::UdpOut, Scheme::TcpOut, Scheme::Serial];

/// Parses a `--connect` string and checks the companion opens that kind.
pub fn parse_connect_url(s: &str) -> Result<ConnectUrl, LinkError> {
    Ok(ConnectUrl::parse_supported(s, SCHEMES)?)
}

/// Reads a 32-byte signing key: 64 hex digits (whitespace ignored) or exactly 32 raw bytes.
pub fn load_signing_key(path: &Path) -> Result<[u8; 32], LinkError> {
    auv_mavlink::read_signing_key(path).map_err(|reason| LinkError::SigningKey { path: path.display().to_string(), reason })
}

/// What the receive task hands over. `Frame` is the common case and carries the message by value
/// (boxing it would allocate once per frame at 150 frames/s for nothing).
#[allow(clippy::large_enum_variant)]
#[derive(Debug)]
pub enum Inbound {
    /// A decoded frame.
    Frame { header: MavHeader, msg: MavMessage },
    /// A CRC-valid frame whose payload the dialect rejects (counted, logged with the id; a PARAM_SET
    /// of an unknown param_type is answered from its `payload`).
    Undecodable { msg_id: u32, sysid: u32, compid: u8, reason: String, payload: Vec<u8> },
    /// The stream ended (EOF or I/O error): reconnect.
    Lost(String),
}

type Conn = mavlink::AsyncConnection<MavMessage>;

/// Shared `.tlog` (both directions).
pub type SharedTlog = Arc<Mutex<TlogWriter>>;

/// Opens a `.tlog` of at most `max_bytes` for [`Link::open`] (past it, one warning and no more
/// records).
pub fn create_tlog(path: &Path, max_bytes: u64) -> Result<SharedTlog, LinkError> {
    let w = TlogWriter::create_capped(path, max_bytes).map_err(|source| LinkError::Tlog { path: path.display().to_string(), source })?;
    Ok(Arc::new(Mutex::new(w)))
}

fn tlog_write(tlog: &Option<SharedTlog>, link: u8, bytes: &[u8]) {
    if let Some(t) = tlog
        && let Ok(mut w) = t.lock()
        && let Err(e) = w.write(link, bytes)
    {
        tracing::warn!("tlog write: {e}");
    }
}

/// The companion's framing of what it sends: MAVLink 2 from (sysid, compid), sequence-numbered,
/// signed when a key is set. [`Link::send`] writes these bytes; an in-process transport uses the same
/// writer so its bytes are the ones a socket would carry.
pub struct FrameWriter {
    signer: Option<SigningData>,
    seq: u8,
    pub sysid: u8,
    pub compid: u8,
}

impl FrameWriter {
    pub fn new(sysid: u8, compid: u8, signing_key: Option<[u8; 32]>) -> Self {
        let signer = signing_key.map(|k| SigningData::from_config(SigningConfig::new(k, 0, true, false)));
        FrameWriter { signer, seq: 0, sysid, compid }
    }

    /// The frame of `msg` (and the next sequence number).
    pub fn frame(&mut self, msg: &MavMessage) -> MAVLinkV2MessageRaw {
        let header = MavHeader { system_id: u32::from(self.sysid), component_id: self.compid, sequence: self.seq };
        self.seq = self.seq.wrapping_add(1);
        let mut raw = MAVLinkV2MessageRaw::new();
        match &self.signer {
            Some(s) => {
                raw.serialize_message_for_signing(header, msg);
                s.sign_message(&mut raw);
            }
            None => raw.serialize_message(header, msg),
        }
        raw
    }

    /// The bytes of [`FrameWriter::frame`] into `out` (replacing its contents); unsigned frames are
    /// built in place (`auv_mavlink::frame::encode_v2_unsigned_into`, same bytes, table CRC).
    pub fn frame_into(&mut self, msg: &MavMessage, out: &mut Vec<u8>) {
        if self.signer.is_some() {
            let raw = self.frame(msg);
            out.clear();
            out.extend_from_slice(raw.raw_bytes());
            return;
        }
        auv_mavlink::frame::encode_v2_unsigned_into(msg, self.seq, self.sysid, self.compid, out);
        self.seq = self.seq.wrapping_add(1);
    }
}

/// One open connection: the sending half (here) and a receive task feeding a channel.
pub struct Link {
    /// Set once the connection exists: at once, or for `udpin` when the vehicle's first datagram
    /// has arrived (until then nothing can be sent anyway).
    conn: Arc<std::sync::OnceLock<Arc<Conn>>>,
    writer: FrameWriter,
    tlog: Option<SharedTlog>,
    reader: tokio::task::JoinHandle<()>,
    pub url: ConnectUrl,
}

impl Drop for Link {
    fn drop(&mut self) {
        self.reader.abort();
    }
}

impl Link {
    /// Opens `url` and starts the receive task. `sysid`/`compid` go into every frame sent.
    pub async fn open(
        url: &ConnectUrl,
        sysid: u8,
        compid: u8,
        signing_key: Option<[u8; 32]>,
        tlog: Option<SharedTlog>,
        inbound: mpsc::Sender<Inbound>,
    ) -> Result<Link, LinkError> {
        url.check_scheme(SCHEMES)?;
        let addr = url.to_string();
        let setup = move |mut conn: Conn| -> Arc<Conn> {
            conn.set_protocol_version(mavlink::MavlinkVersion::V2);
            conn.set_allow_recv_any_version(true);
            if let Some(k) = signing_key {
                conn.setup_signing(Some(SigningConfig::new(k, 0, true, false)));
            }
            Arc::new(conn)
        };
        let cell: Arc<std::sync::OnceLock<Arc<Conn>>> = Arc::new(std::sync::OnceLock::new());
        let reader = match url {
            ConnectUrl::UdpIn(a) => {
                // bound here, so that a port in use is an error of the open
                let socket =
                    tokio::net::UdpSocket::bind(a.as_str()).await.map_err(|source| LinkError::Open { url: addr.clone(), source })?;
                tokio::spawn(udpin_task(socket, a.clone(), setup, cell.clone(), inbound, tlog.clone()))
            }
            _ => {
                let conn = match url {
                    ConnectUrl::UdpOut(a) => open_udpout(a).await.map_err(|source| LinkError::Open { url: addr.clone(), source })?,
                    _ => {
                        let open = mavlink::connect_async::<MavMessage>(&addr);
                        // TCP connect to a black-holed address can take minutes; bound it.
                        match tokio::time::timeout(Duration::from_secs(5), open).await {
                            Ok(Ok(c)) => c,
                            Ok(Err(source)) => return Err(LinkError::Open { url: addr, source }),
                            Err(_) => {
                                return Err(LinkError::Open {
                                    url: addr,
                                    source: std::io::Error::new(std::io::ErrorKind::TimedOut, "connect timed out after 5 s"),
                                });
                            }
                        }
                    }
                };
                let conn = setup(conn);
                let _ = cell.set(conn.clone());
                tokio::spawn(receive_task(conn, inbound, tlog.clone()))
            }
        };
        let conn = cell;
        Ok(Link { conn, writer: FrameWriter::new(sysid, compid, signing_key), tlog, reader, url: url.clone() })
    }

    /// Serialises (and signs) `msg` as MAVLink 2 from (sysid, compid), sends it and logs it.
    /// Returns the bytes sent (0 on a `udpin` link before the first datagram arrived).
    pub async fn send(&mut self, msg: &MavMessage) -> Result<usize, LinkError> {
        let raw = self.writer.frame(msg);
        let Some(conn) = self.conn.get() else { return Ok(0) };
        tlog_write(&self.tlog, auv_mavlink::tlog::LINK_OUTGOING, raw.raw_bytes());
        conn.send_raw(&MAVLinkMessageRaw::V2(raw)).await.map_err(LinkError::Send)
    }

    /// The sysid put into frames from now on (the vehicle's, once learned).
    pub fn set_sysid(&mut self, sysid: u8) {
        self.writer.sysid = sysid;
    }

    /// Whether the receive task is still running (false after [`Inbound::Lost`]).
    pub fn is_receiving(&self) -> bool {
        !self.reader.is_finished()
    }
}

/// `udpout`: a socket `connect`ed to the vehicle, so the kernel delivers datagrams from that
/// address only: a spoofed LOCAL_POSITION_NED from another port never reaches the companion.
async fn open_udpout(addr: &str) -> std::io::Result<Conn> {
    let target = tokio::net::lookup_host(addr)
        .await?
        .next()
        .ok_or_else(|| std::io::Error::new(std::io::ErrorKind::AddrNotAvailable, format!("{addr} resolves to no address")))?;
    let socket = std::net::UdpSocket::bind(if target.is_ipv4() { "0.0.0.0:0" } else { "[::]:0" })?;
    socket.connect(target)?;
    mavlink::AsyncConnectable::connect_async::<MavMessage>(&mavlink::UdpConfig::from_socket(socket, mavlink::UdpMode::Udpout)?).await
}

/// `udpin`: waits for the first datagram that holds a MAVLink frame, `connect`s the socket to its
/// sender (the kernel then drops every other source; earlier datagrams are discarded), and only
/// then builds the connection and reads. The connection loop reopens the link, and learns again,
/// when that peer has been silent for [`UDPIN_PEER_TIMEOUT`]. Signing is the strong form of this.
async fn udpin_task(
    socket: tokio::net::UdpSocket,
    addr: String,
    setup: impl FnOnce(Conn) -> Arc<Conn>,
    cell: Arc<std::sync::OnceLock<Arc<Conn>>>,
    tx: mpsc::Sender<Inbound>,
    tlog: Option<SharedTlog>,
) {
    let mut buf = vec![0u8; 65_536];
    let peer = loop {
        match socket.peek_from(&mut buf).await {
            Ok((n, from)) if is_mavlink(&buf[..n]) => break from,
            Ok((_, from)) => {
                let _ = socket.recv_from(&mut buf).await;
                tracing::debug!("udpin {addr}: a datagram from {from} that is no MAVLink frame: dropped");
            }
            Err(e) => {
                // e.g. an ICMP error queued on the socket: read it off and go on
                let _ = socket.recv_from(&mut buf).await;
                tracing::debug!("udpin {addr}: {e}");
            }
        }
    };
    let conn = match socket
        .connect(peer)
        .await
        .and_then(|()| socket.into_std())
        .and_then(|s| mavlink::UdpConfig::from_socket(s, mavlink::UdpMode::Udpin))
    {
        Ok(cfg) => match mavlink::AsyncConnectable::connect_async::<MavMessage>(&cfg).await {
            Ok(c) => setup(c),
            Err(e) => {
                let _ = tx.send(Inbound::Lost(format!("udpin {addr}: {e}"))).await;
                return;
            }
        },
        Err(e) => {
            let _ = tx.send(Inbound::Lost(format!("udpin {addr}: {e}"))).await;
            return;
        }
    };
    tracing::info!("udpin {addr}: vehicle at {peer}; datagrams from other addresses are not read");
    let _ = cell.set(conn.clone());
    receive_task(conn, tx, tlog).await;
}

/// A `udpin` peer silent for this long (wall time) is forgotten: the link is reopened to learn an
/// address again (a vehicle restarted on another port, a router in between).
pub const UDPIN_PEER_TIMEOUT: Duration = Duration::from_secs(5);

/// Whether a datagram starts with a MAVLink 1 or 2 frame header.
fn is_mavlink(d: &[u8]) -> bool {
    match d.first() {
        Some(0xFD) => d.len() >= 12,
        Some(0xFE) => d.len() >= 8,
        _ => false,
    }
}

async fn receive_task(conn: Arc<Conn>, tx: mpsc::Sender<Inbound>, tlog: Option<SharedTlog>) {
    loop {
        let raw = match conn.recv_raw().await {
            Ok(r) => r,
            Err(mavlink::error::MessageReadError::Io(e)) => {
                let _ = tx.send(Inbound::Lost(e.to_string())).await;
                return;
            }
            Err(e) => {
                // Not retried by the transport (TCP): treat like a lost stream rather than spin.
                let _ = tx.send(Inbound::Lost(e.to_string())).await;
                return;
            }
        };
        let bytes = match &raw {
            MAVLinkMessageRaw::V1(m) => m.raw_bytes(),
            MAVLinkMessageRaw::V2(m) => m.raw_bytes(),
        };
        tlog_write(&tlog, auv_mavlink::tlog::LINK_INCOMING, bytes);
        let item = match MavMessage::parse(raw.version(), raw.message_id(), raw.payload()) {
            Ok(msg) => Inbound::Frame {
                header: MavHeader { system_id: raw.system_id(), component_id: raw.component_id(), sequence: raw.sequence() },
                msg,
            },
            Err(e) => Inbound::Undecodable {
                msg_id: raw.message_id(),
                sysid: raw.system_id(),
                compid: raw.component_id(),
                reason: e.to_string(),
                payload: raw.payload().to_vec(),
            },
        };
        if tx.send(item).await.is_err() {
            return;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_into_gives_the_bytes_of_frame() {
        use mavlink::dialects::common::*;
        let msgs = [
            MavMessage::NAMED_VALUE_FLOAT(NAMED_VALUE_FLOAT_DATA { time_boot_ms: 7, value: -1.25, name: "SPD_U".into() }),
            MavMessage::SET_ATTITUDE_TARGET(SET_ATTITUDE_TARGET_DATA {
                time_boot_ms: 20,
                thrust: 0.5,
                target_system: 1,
                ..Default::default()
            }),
            MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()),
        ];
        for key in [None, Some([3u8; 32])] {
            let (mut a, mut b) = (FrameWriter::new(1, 191, key), FrameWriter::new(1, 191, key));
            let mut out = Vec::new();
            for _ in 0..300 {
                for m in &msgs {
                    b.frame_into(m, &mut out);
                    let raw = a.frame(m);
                    if key.is_none() {
                        assert_eq!(out, raw.raw_bytes());
                    } else {
                        // signed: same frame up to the signature's timestamp and value
                        assert_eq!(out.len(), raw.raw_bytes().len());
                        assert_eq!(out[..out.len() - 12], raw.raw_bytes()[..out.len() - 12]);
                    }
                }
            }
        }
    }

    #[test]
    fn parses_connection_strings() {
        assert_eq!(parse_connect_url("udpin:127.0.0.1:14540").unwrap(), ConnectUrl::UdpIn("127.0.0.1:14540".into()));
        assert_eq!(parse_connect_url("udpout://127.0.0.1:14580").unwrap(), ConnectUrl::UdpOut("127.0.0.1:14580".into()));
        assert_eq!(parse_connect_url("tcpout:localhost:5760").unwrap(), ConnectUrl::TcpOut("localhost:5760".into()));
        assert_eq!(
            parse_connect_url("serial:/dev/ttyUSB0:57600").unwrap(),
            ConnectUrl::Serial { path: "/dev/ttyUSB0".into(), baud: 57600 }
        );
        assert_eq!(parse_connect_url("serial:/dev/ttyUSB0:57600").unwrap().to_string(), "serial:/dev/ttyUSB0:57600");
        for bad in ["udpin", "udpin:host", "ftp:a:1", "udpout:1.2.3.4:70000", "serial::9600", "serial:/dev/x:fast", "tcpin:0.0.0.0:5760"] {
            let e = parse_connect_url(bad).unwrap_err();
            assert!(e.to_string().starts_with(&format!("connection string: link `{bad}`: ")), "{bad}: {e}");
        }
        assert!("tcpout:a:1".parse::<ConnectUrl>().unwrap().is_stream());
        assert!(!"udpin:a:1".parse::<ConnectUrl>().unwrap().is_stream());
    }

    #[test]
    fn signing_keys_hex_or_raw() {
        let dir = std::env::temp_dir().join(format!("auvspeed-key-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let hex = dir.join("k.hex");
        std::fs::write(&hex, format!("{}\n", "0a".repeat(32))).unwrap();
        assert_eq!(load_signing_key(&hex).unwrap(), [10u8; 32]);
        let raw = dir.join("k.bin");
        std::fs::write(&raw, [7u8; 32]).unwrap();
        assert_eq!(load_signing_key(&raw).unwrap(), [7u8; 32]);
        let bad = dir.join("k.bad");
        std::fs::write(&bad, "abc").unwrap();
        assert!(load_signing_key(&bad).unwrap_err().to_string().contains("64 hex digits"));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
