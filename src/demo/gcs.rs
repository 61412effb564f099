//! The demo's ground station: a plain UDP client socket on loopback speaking MAVLink 2 as sysid 255,
//! compid 190 (what MAVProxy and QGC use): heartbeat, the mission upload protocol
//! (MISSION_COUNT → MISSION_REQUEST_INT/MISSION_REQUEST → MISSION_ITEM_INT … → MISSION_ACK), arming
//! (COMMAND_LONG 400) and MISSION mode (DO_SET_MODE 1/4/4, PX4 AUTO.MISSION), then it listens:
//! MISSION_CURRENT, MISSION_ITEM_REACHED, STATUSTEXT, the vehicle's clock (ATTITUDE.time_boot_ms) and
//! the companion's NAMED_VALUE_FLOAT estimates routed by the vehicle. Every wait is bounded.

use std::collections::VecDeque;
use std::net::SocketAddr;
use std::time::{Duration, Instant};

use auv_mavlink::frame::{EncodeMissionItem, Encoder, Frame, FrameScanner, ScanStats};
use auv_sitl::mission::MissionItem;
use mavlink::MessageData;
use mavlink::dialects::common::*;
use tokio::net::UdpSocket;

use super::DemoError;

/// A received frame with its decoded message (None: not in the dialect, or not decodable).
pub struct Rx {
    pub frame: Frame,
    pub msg: Option<MavMessage>,
}

pub struct Gcs {
    sock: UdpSocket,
    peer: SocketAddr,
    enc: Encoder,
    scan: FrameScanner,
    stats: ScanStats,
    q: VecDeque<Frame>,
    buf: Vec<u8>,
    /// Frames read so far.
    pub frames: u64,
}

impl Gcs {
    pub async fn connect(peer: SocketAddr) -> Result<Gcs, DemoError> {
        let sock = UdpSocket::bind("127.0.0.1:0").await.map_err(|e| DemoError::Gcs(format!("bind: {e}")))?;
        Ok(Gcs {
            sock,
            peer,
            enc: Encoder::new(255, 190),
            scan: FrameScanner::new(),
            stats: ScanStats::default(),
            q: VecDeque::new(),
            buf: vec![0; 65536],
            frames: 0,
        })
    }

    pub async fn send(&mut self, m: &MavMessage) -> Result<(), DemoError> {
        let b = self.enc.encode(m);
        self.send_bytes(&b).await
    }

    async fn send_bytes(&mut self, b: &[u8]) -> Result<(), DemoError> {
        self.sock.send_to(b, self.peer).await.map(|_| ()).map_err(|e| DemoError::Gcs(format!("send: {e}")))
    }

    pub async fn heartbeat(&mut self) -> Result<(), DemoError> {
        self.send(&MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: 0,
            mavtype: MavType::MAV_TYPE_GCS,
            autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
            base_mode: MavModeFlag::empty(),
            system_status: MavState::MAV_STATE_ACTIVE,
            mavlink_version: 3,
        }))
        .await
    }

    /// The next frame, waiting at most `within` of wall time (None on timeout).
    pub async fn next(&mut self, within: Duration) -> Result<Option<Rx>, DemoError> {
        loop {
            if let Some(f) = self.q.pop_front() {
                self.frames += 1;
                let msg = if f.known { f.decode().ok() } else { None };
                return Ok(Some(Rx { frame: f, msg }));
            }
            let r = tokio::time::timeout(within, self.sock.recv_from(&mut self.buf)).await;
            let (n, _) = match r {
                Err(_) => return Ok(None),
                Ok(Err(e)) => {
                    // ICMP port unreachable surfaces here on some systems: not fatal on UDP
                    tracing::debug!("GCS receive: {e}");
                    continue;
                }
                Ok(Ok(v)) => v,
            };
            let mut out = Vec::new();
            self.scan.push_datagram(&self.buf[..n], &self.stats, &mut out);
            self.q.extend(out);
        }
    }

    /// Reads until `f` returns Some or `within` (wall) passes.
    async fn until<T>(&mut self, within: Duration, what: &str, mut f: impl FnMut(&Rx) -> Option<T>) -> Result<T, DemoError> {
        let end = Instant::now() + within;
        loop {
            let left = end.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Err(DemoError::Gcs(format!("no {what} within {within:?}")));
            }
            if let Some(rx) = self.next(left).await?
                && let Some(t) = f(&rx)
            {
                return Ok(t);
            }
        }
    }

    /// Heartbeats until the vehicle (sysid 1, compid 1) is heard.
    pub async fn wait_vehicle(&mut self) -> Result<(), DemoError> {
        for _ in 0..20 {
            self.heartbeat().await?;
            let got = self
                .until(Duration::from_millis(500), "vehicle frame", |rx| (rx.frame.sysid == 1 && rx.frame.compid == 1).then_some(()))
                .await;
            if got.is_ok() {
                return Ok(());
            }
        }
        Err(DemoError::Gcs("no frame from the vehicle (1/1) within 10 s".into()))
    }

    /// Uploads `items` with the mission protocol (MISSION_ITEM_INT; frame and command are written
    /// into the payload as the file has them).
    pub async fn upload_mission(&mut self, items: &[MissionItem]) -> Result<(), DemoError> {
        let count = u16::try_from(items.len()).map_err(|_| DemoError::Gcs("mission longer than 65535 items".into()))?;
        self.send(&MavMessage::MISSION_COUNT(MISSION_COUNT_DATA { count, target_system: 1, target_component: 1, ..Default::default() }))
            .await?;
        let deadline = Instant::now() + Duration::from_secs(10);
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Err(DemoError::Gcs("mission upload: no MISSION_ACK within 10 s".into()));
            }
            let Some(rx) = self.next(left).await? else { continue };
            if rx.frame.sysid != 1 || rx.frame.compid != 1 {
                continue;
            }
            #[allow(deprecated)] // MISSION_REQUEST: old ground-station protocol, still answered
            let seq = match &rx.msg {
                Some(MavMessage::MISSION_REQUEST_INT(r)) => Some(r.seq),
                Some(MavMessage::MISSION_REQUEST(r)) => Some(r.seq),
                _ => None,
            };
            if let Some(seq) = seq {
                let it = items.get(usize::from(seq)).ok_or_else(|| DemoError::Gcs(format!("vehicle requested item {seq} of {count}")))?;
                let b = it.mission_item_int(&mut self.enc, (1, 1));
                self.send_bytes(&b).await?;
            } else if rx.frame.msgid == MISSION_ACK_DATA::ID {
                let code = rx.frame.payload_padded(3)[2];
                if code != 0 {
                    return Err(DemoError::Gcs(format!("mission upload refused: MAV_MISSION_RESULT {code}")));
                }
                return Ok(());
            }
        }
    }

    async fn command(&mut self, cmd: MavCmd, id: u16, p: [f32; 3], what: &str) -> Result<(), DemoError> {
        self.send(&MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            param1: p[0],
            param2: p[1],
            param3: p[2],
            command: cmd,
            target_system: 1,
            target_component: 1,
            ..Default::default()
        }))
        .await?;
        let result = self
            .until(Duration::from_secs(5), &format!("COMMAND_ACK for {what}"), |rx| {
                if rx.frame.msgid != COMMAND_ACK_DATA::ID || rx.frame.sysid != 1 {
                    return None;
                }
                let p = rx.frame.payload_padded(3);
                (u16::from_le_bytes([p[0], p[1]]) == id).then_some(p[2])
            })
            .await?;
        if result != 0 {
            return Err(DemoError::Gcs(format!("{what} refused: MAV_RESULT {result}")));
        }
        Ok(())
    }

    pub async fn arm(&mut self) -> Result<(), DemoError> {
        self.command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 400, [1.0, 0.0, 0.0], "arm").await
    }

    /// DO_SET_MODE custom, PX4 main mode AUTO (4), sub mode MISSION (4).
    pub async fn mission_mode(&mut self) -> Result<(), DemoError> {
        self.command(MavCmd::MAV_CMD_DO_SET_MODE, 176, [1.0, 4.0, 4.0], "MISSION mode").await
    }
}
