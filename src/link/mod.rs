//! The companion's MAVLink link: connection strings, MAVLink 2 framing with optional signing, a
//! receive task, the `.tlog` of both directions, and reconnection with backoff.
//!
//! What is implemented and why (see `docs/mavlink.md` §2, §14):
//! - `udpin:HOST:PORT`, `udpout:HOST:PORT`, `tcpout:HOST:PORT`, `serial:PATH:BAUD` ([`ConnectUrl`]),
//!   opened with rust-mavlink's async connections (`mavlink::connect_async`, common dialect).
//!   `udpout` sends first (our heartbeat), so a vehicle on `udpin` learns us at once; `udpin`
//!   cannot send before it has received (rust-mavlink returns `Ok(0)`), which is harmless.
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
//!   ([`Backoff`]: 250 ms doubling to 8 s), never busy-looping.
//! - Frames whose payload does not decode (e.g. an enum value the dialect does not know) are
//!   counted and logged with the message id; the link keeps running.

use std::path::Path;
use std::str::FromStr;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use auv_mavlink::TlogWriter;
use mavlink::dialects::common::MavMessage;
use mavlink::{AsyncMavConnection, MAVLinkMessageRaw, MAVLinkV2MessageRaw, MavHeader, Message, SigningConfig, SigningData};
use tokio::sync::mpsc;

/// Errors of the link layer.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    #[error("connection string `{0}`: {1}")]
    Url(String, String),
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

/// A connection string as given to `--connect`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ConnectUrl {
    UdpIn(String),
    UdpOut(String),
    TcpOut(String),
    Serial { path: String, baud: u32 },
}

impl FromStr for ConnectUrl {
    type Err = LinkError;
    fn from_str(s: &str) -> Result<Self, LinkError> {
        let s = s.trim();
        let bad = |why: &str| LinkError::Url(s.to_string(), why.to_string());
        let (scheme, rest) = s.split_once(':').ok_or_else(|| bad("expected SCHEME:ADDRESS (udpin:, udpout:, tcpout:, serial:)"))?;
        // MAVSDK spells udpin://host:port; accept it.
        let rest = rest.strip_prefix("//").unwrap_or(rest);
        let host_port = |r: &str| -> Result<String, LinkError> {
            let (host, port) = r.rsplit_once(':').ok_or_else(|| bad("expected HOST:PORT"))?;
            port.parse::<u16>().map_err(|_| bad(&format!("port `{port}` is not a number 0..65535")))?;
            let host = if host.is_empty() { "0.0.0.0" } else { host };
            Ok(format!("{host}:{port}"))
        };
        match scheme {
            "udpin" => Ok(ConnectUrl::UdpIn(host_port(rest)?)),
            "udpout" => Ok(ConnectUrl::UdpOut(host_port(rest)?)),
            "tcpout" | "tcp" => Ok(ConnectUrl::TcpOut(host_port(rest)?)),
            "serial" => {
                let (path, baud) = rest.rsplit_once(':').ok_or_else(|| bad("expected serial:PATH:BAUD"))?;
                let baud = baud.parse::<u32>().map_err(|_| bad(&format!("baud `{baud}` is not a number")))?;
                if path.is_empty() || baud == 0 {
                    return Err(bad("empty serial path or zero baud rate"));
                }
                Ok(ConnectUrl::Serial { path: path.to_string(), baud })
            }
            other => Err(bad(&format!("unknown scheme `{other}` (udpin, udpout, tcpout, serial)"))),
        }
    }
}

impl std::fmt::Display for ConnectUrl {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ConnectUrl::UdpIn(a) => write!(f, "udpin:{a}"),
            ConnectUrl::UdpOut(a) => write!(f, "udpout:{a}"),
            ConnectUrl::TcpOut(a) => write!(f, "tcpout:{a}"),
            ConnectUrl::Serial { path, baud } => write!(f, "serial:{path}:{baud}"),
        }
    }
}

impl ConnectUrl {
    /// TCP and serial links end on EOF and are reopened; UDP sockets live forever.
    pub fn is_stream(&self) -> bool {
        matches!(self, ConnectUrl::TcpOut(_) | ConnectUrl::Serial { .. })
    }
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
    /// A CRC-valid frame whose payload the dialect rejects (counted, logged with the id).
    Undecodable { msg_id: u32, sysid: u32, compid: u8, reason: String },
    /// The stream ended (EOF or I/O error): reconnect.
    Lost(String),
}

/// Exponential backoff for reconnection: 250 ms doubling to 8 s.
#[derive(Debug, Clone)]
pub struct Backoff {
    next: Duration,
    min: Duration,
    max: Duration,
}

impl Default for Backoff {
    fn default() -> Self {
        Self::new(Duration::from_millis(250), Duration::from_secs(8))
    }
}

impl Backoff {
    pub fn new(min: Duration, max: Duration) -> Self {
        Self { next: min, min, max }
    }
    /// The delay to wait now; the following one doubles.
    pub fn next_delay(&mut self) -> Duration {
        let d = self.next;
        self.next = (self.next * 2).min(self.max);
        d
    }
    pub fn reset(&mut self) {
        self.next = self.min;
    }
}

type Conn = mavlink::AsyncConnection<MavMessage>;

/// Shared `.tlog` (both directions).
pub type SharedTlog = Arc<Mutex<TlogWriter>>;

/// Opens a `.tlog` for [`Link::open`].
pub fn create_tlog(path: &Path) -> Result<SharedTlog, LinkError> {
    let w = TlogWriter::create(path).map_err(|source| LinkError::Tlog { path: path.display().to_string(), source })?;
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

/// One open connection: the sending half (here) and a receive task feeding a channel.
pub struct Link {
    conn: Arc<Conn>,
    signer: Option<SigningData>,
    seq: u8,
    sysid: u8,
    compid: u8,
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
        let addr = url.to_string();
        let open = mavlink::connect_async::<MavMessage>(&addr);
        // TCP connect to a black-holed address can take minutes; bound it.
        let mut conn = match tokio::time::timeout(Duration::from_secs(5), open).await {
            Ok(Ok(c)) => c,
            Ok(Err(source)) => return Err(LinkError::Open { url: addr, source }),
            Err(_) => {
                return Err(LinkError::Open {
                    url: addr,
                    source: std::io::Error::new(std::io::ErrorKind::TimedOut, "connect timed out after 5 s"),
                });
            }
        };
        conn.set_protocol_version(mavlink::MavlinkVersion::V2);
        conn.set_allow_recv_any_version(true);
        let signer = signing_key.map(|k| {
            conn.setup_signing(Some(SigningConfig::new(k, 0, true, false)));
            SigningData::from_config(SigningConfig::new(k, 0, true, false))
        });
        let conn = Arc::new(conn);
        let reader = tokio::spawn(receive_task(conn.clone(), inbound, tlog.clone()));
        Ok(Link { conn, signer, seq: 0, sysid, compid, tlog, reader, url: url.clone() })
    }

    /// Serialises (and signs) `msg` as MAVLink 2 from (sysid, compid), sends it and logs it.
    /// Returns the bytes sent (0 on a `udpin` link before the first datagram arrived).
    pub async fn send(&mut self, msg: &MavMessage) -> Result<usize, LinkError> {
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
        tlog_write(&self.tlog, auv_mavlink::tlog::LINK_OUTGOING, raw.raw_bytes());
        self.conn.send_raw(&MAVLinkMessageRaw::V2(raw)).await.map_err(LinkError::Send)
    }

    /// The sysid put into frames from now on (the vehicle's, once learned).
    pub fn set_sysid(&mut self, sysid: u8) {
        self.sysid = sysid;
    }

    /// Whether the receive task is still running (false after [`Inbound::Lost`]).
    pub fn is_receiving(&self) -> bool {
        !self.reader.is_finished()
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
            Err(e) => {
                Inbound::Undecodable { msg_id: raw.message_id(), sysid: raw.system_id(), compid: raw.component_id(), reason: e.to_string() }
            }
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
    fn parses_connection_strings() {
        assert_eq!("udpin:127.0.0.1:14540".parse::<ConnectUrl>().unwrap(), ConnectUrl::UdpIn("127.0.0.1:14540".into()));
        assert_eq!("udpout://127.0.0.1:14580".parse::<ConnectUrl>().unwrap(), ConnectUrl::UdpOut("127.0.0.1:14580".into()));
        assert_eq!("tcpout:localhost:5760".parse::<ConnectUrl>().unwrap(), ConnectUrl::TcpOut("localhost:5760".into()));
        assert_eq!(
            "serial:/dev/ttyUSB0:57600".parse::<ConnectUrl>().unwrap(),
            ConnectUrl::Serial { path: "/dev/ttyUSB0".into(), baud: 57600 }
        );
        assert_eq!("serial:/dev/ttyUSB0:57600".parse::<ConnectUrl>().unwrap().to_string(), "serial:/dev/ttyUSB0:57600");
        for bad in ["udpin", "udpin:host", "ftp:a:1", "udpout:1.2.3.4:70000", "serial::9600", "serial:/dev/x:fast"] {
            assert!(bad.parse::<ConnectUrl>().is_err(), "{bad}");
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

    #[test]
    fn backoff_doubles_and_caps() {
        let mut b = Backoff::new(Duration::from_millis(250), Duration::from_secs(1));
        let d: Vec<_> = (0..4).map(|_| b.next_delay().as_millis()).collect();
        assert_eq!(d, vec![250, 500, 1000, 1000]);
        b.reset();
        assert_eq!(b.next_delay().as_millis(), 250);
    }
}
