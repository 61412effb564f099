//! A small MAVLink test client over real UDP on loopback, and helpers to start the vehicle in-process.
//!
//! Each client binds 127.0.0.1:0; the vehicle gets one `udpout:` link per client (the usual SITL layout:
//! the vehicle sends first, so there is no "who speaks first" problem). Every wait is bounded; nothing
//! sleeps to synchronise.
#![allow(dead_code)]

use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Duration;

use auv_mavlink::frame::{EncodeMissionItem, Encoder, Frame, FrameScanner, ScanStats, crc_accumulate};
use auv_sitl::sim::SimConfig;
use auv_sitl::vehicle::{LinkSpec, Pace, VehicleConfig, VehicleHandle, spawn};
use mavlink::Message;
use mavlink::dialects::common::*;
use tokio::net::UdpSocket;
use tokio::time::{Instant, timeout_at};

pub const WAIT: Duration = Duration::from_secs(10);

/// SET_ATTITUDE_TARGET as the companion's `--output thrust` sends it: thrust_body only, attitude and
/// body rates ignored (docs/mavlink.md §11).
pub const THRUST_BODY_ONLY: AttitudeTargetTypemask = AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_THRUST_BODY_SET
    .union(AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE)
    .union(AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE)
    .union(AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE)
    .union(AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE);

pub fn repo_path(rel: &str) -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/..")).join(rel)
}

pub fn init_tracing() {
    let _ = tracing_subscriber::fmt().with_env_filter(tracing_subscriber::EnvFilter::from_default_env()).with_test_writer().try_init();
}

pub struct Client {
    pub sock: UdpSocket,
    pub vehicle: Option<SocketAddr>,
    pub enc: Encoder,
    scanner: FrameScanner,
    stats: ScanStats,
    queue: std::collections::VecDeque<Frame>,
    buf: Vec<u8>,
    /// When set, every frame sent is signed with the mavlink crate's own signing (not the vehicle's code).
    pub signing: Option<mavlink::SigningData>,
}

/// Signing data as a MAVLink client would set it up (`MavConnection::setup_signing`).
pub fn signing_data(key: [u8; 32], link_id: u8) -> mavlink::SigningData {
    mavlink::SigningData::from_config(mavlink::SigningConfig::new(key, link_id, true, false))
}

/// Signs an unsigned v2 frame (as our `Encoder` builds it) with the mavlink crate: set the signed
/// flag, redo the CRC, let `SigningData::sign_message` fill the 13-byte signature.
pub fn mavlink_sign(sd: &mavlink::SigningData, frame: &[u8]) -> Vec<u8> {
    assert_eq!(frame[0], 0xFD, "v2 frame");
    let mut f = frame[..frame.len() - 2].to_vec();
    f[2] |= 0x01;
    let msgid = u32::from(f[7]) | u32::from(f[8]) << 8 | u32::from(f[9]) << 16;
    let mut crc = crc_accumulate(0xffff, &f[1..]);
    crc = crc_accumulate(crc, &[MavMessage::extra_crc(msgid)]);
    f.extend_from_slice(&crc.to_le_bytes());
    f.extend_from_slice(&[0u8; 13]);
    let mut rd = mavlink::MavlinkReader::new(&f[..]);
    let Ok(mavlink::MAVLinkMessageRaw::V2(mut raw)) = rd.read_raw_message::<MavMessage>(mavlink::MavlinkVersion::V2) else {
        panic!("mavlink reads back our frame");
    };
    sd.sign_message(&mut raw);
    raw.raw_bytes().to_vec()
}

/// Verifies a received frame with the mavlink crate's own signing (replay state in `sd`).
pub fn mavlink_verify(sd: &mavlink::SigningData, raw_frame: &[u8]) -> bool {
    let mut rd = mavlink::MavlinkReader::new(raw_frame);
    match rd.read_raw_message::<MavMessage>(mavlink::MavlinkVersion::V2) {
        Ok(mavlink::MAVLinkMessageRaw::V2(raw)) => sd.verify_signature(&raw),
        _ => false,
    }
}

impl Client {
    pub async fn bind(sysid: u8, compid: u8) -> Client {
        let sock = UdpSocket::bind("127.0.0.1:0").await.expect("bind client");
        Client {
            sock,
            vehicle: None,
            enc: Encoder::new(sysid, compid),
            scanner: FrameScanner::new(),
            stats: ScanStats::default(),
            queue: Default::default(),
            buf: vec![0; 65536],
            signing: None,
        }
    }

    pub fn addr(&self) -> SocketAddr {
        self.sock.local_addr().expect("local addr")
    }

    /// Next frame from the vehicle before `deadline`.
    pub async fn next_frame(&mut self, deadline: Instant) -> Option<Frame> {
        loop {
            if let Some(f) = self.queue.pop_front() {
                return Some(f);
            }
            let (n, from) = timeout_at(deadline, self.sock.recv_from(&mut self.buf)).await.ok()?.ok()?;
            self.vehicle.get_or_insert(from);
            let mut out = Vec::new();
            self.scanner.push_datagram(&self.buf[..n], &self.stats, &mut out);
            self.queue.extend(out);
        }
    }

    /// Waits (bounded) for the first frame `f` maps to `Some`.
    pub async fn wait_for<T>(&mut self, within: Duration, mut f: impl FnMut(&Frame, Option<&MavMessage>) -> Option<T>) -> Option<T> {
        let deadline = Instant::now() + within;
        loop {
            let fr = self.next_frame(deadline).await?;
            let msg = if fr.known { fr.decode().ok() } else { None };
            if let Some(t) = f(&fr, msg.as_ref()) {
                return Some(t);
            }
        }
    }

    pub async fn wait_msg<T>(&mut self, within: Duration, mut f: impl FnMut(&MavMessage) -> Option<T>) -> Option<T> {
        self.wait_for(within, |fr, m| if fr.sysid == 1 && fr.compid == 1 { m.and_then(&mut f) } else { None }).await
    }

    pub async fn send_bytes(&self, bytes: &[u8]) {
        let to = self.vehicle.expect("vehicle address known (wait for a heartbeat first)");
        match &self.signing {
            Some(sd) if bytes.first() == Some(&0xFD) => {
                let signed = mavlink_sign(sd, bytes);
                self.sock.send_to(&signed, to).await.expect("send");
            }
            _ => {
                self.sock.send_to(bytes, to).await.expect("send");
            }
        }
    }

    pub async fn send(&mut self, msg: &MavMessage) {
        let b = self.enc.encode(msg);
        self.send_bytes(&b).await;
    }

    /// A MAVLink 1 frame of `msg`.
    pub fn encode_v1(&mut self, msg: &MavMessage, seq: u8) -> Vec<u8> {
        let mut payload = [0u8; 255];
        let n = msg.ser(mavlink::MavlinkVersion::V1, &mut payload);
        let mut f = vec![0xFE, n as u8, seq, self.enc.sysid, self.enc.compid, msg.message_id() as u8];
        f.extend_from_slice(&payload[..n]);
        let mut crc = crc_accumulate(0xffff, &f[1..]);
        crc = crc_accumulate(crc, &[MavMessage::extra_crc(msg.message_id())]);
        f.extend_from_slice(&crc.to_le_bytes());
        f
    }

    pub async fn heartbeat(&mut self) {
        let hb = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: 0,
            mavtype: MavType::MAV_TYPE_GCS,
            autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
            base_mode: MavModeFlag::empty(),
            system_status: MavState::MAV_STATE_ACTIVE,
            mavlink_version: 3,
        });
        self.send(&hb).await;
    }

    /// Waits for the vehicle's heartbeat (learns its address) and answers with ours.
    pub async fn connect(&mut self) -> HEARTBEAT_DATA {
        let hb = self
            .wait_msg(WAIT, |m| if let MavMessage::HEARTBEAT(h) = m { Some(h.clone()) } else { None })
            .await
            .expect("vehicle heartbeat");
        self.heartbeat().await;
        hb
    }

    pub fn command_long_msg(cmd: MavCmd, p: [f32; 7]) -> MavMessage {
        MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            param1: p[0],
            param2: p[1],
            param3: p[2],
            param4: p[3],
            param5: p[4],
            param6: p[5],
            param7: p[6],
            command: cmd,
            target_system: 1,
            target_component: 0,
            confirmation: 0,
        })
    }

    /// Sends a COMMAND_LONG with any command id (patched into the payload) and returns the ACK result.
    pub async fn command_raw(&mut self, cmd: u16, p: [f32; 7]) -> Option<u8> {
        let m = Self::command_long_msg(MavCmd::MAV_CMD_NAV_WAYPOINT, p);
        let bytes = self.enc.encode_patched(&m, 33, |pl| pl[28..30].copy_from_slice(&cmd.to_le_bytes()));
        self.send_bytes(&bytes).await;
        self.wait_ack(cmd).await
    }

    /// Reads a COMMAND_ACK for `cmd` from raw bytes (the command may be unknown to the crate).
    pub async fn wait_ack(&mut self, cmd: u16) -> Option<u8> {
        self.wait_for(WAIT, |fr, _| {
            if fr.msgid == 77 && fr.compid == 1 {
                let p = fr.payload_padded(10);
                (u16::from_le_bytes([p[0], p[1]]) == cmd).then_some(p[2])
            } else {
                None
            }
        })
        .await
    }

    pub async fn command(&mut self, cmd: MavCmd, p: [f32; 7]) -> Option<u8> {
        let m = Self::command_long_msg(cmd, p);
        self.send(&m).await;
        self.wait_ack(cmd as u16).await
    }

    /// MISSION_ACK result code (raw byte) from the vehicle.
    pub async fn wait_mission_ack(&mut self) -> Option<u8> {
        self.wait_for(WAIT, |fr, _| (fr.msgid == 47 && fr.compid == 1).then(|| fr.payload_padded(4)[2])).await
    }

    /// Uploads items (as MISSION_ITEM_INT, answering MISSION_REQUEST_INT); returns the final MISSION_ACK code.
    pub async fn upload(&mut self, items: &[auv_sitl::mission::MissionItem]) -> Option<u8> {
        let count = MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
            count: items.len() as u16,
            target_system: 1,
            target_component: 0,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
            opaque_id: 0,
        });
        self.send(&count).await;
        loop {
            enum Next {
                Req(u16),
                Ack(u8),
            }
            let next = self
                .wait_for(WAIT, |fr, m| match (fr.msgid, m) {
                    (51, Some(MavMessage::MISSION_REQUEST_INT(r))) => Some(Next::Req(r.seq)),
                    (47, _) if fr.compid == 1 => Some(Next::Ack(fr.payload_padded(4)[2])),
                    _ => None,
                })
                .await?;
            match next {
                Next::Ack(code) => return Some(code),
                Next::Req(seq) => {
                    let it = items.get(usize::from(seq))?;
                    let bytes = self.item_int_bytes(it);
                    self.send_bytes(&bytes).await;
                }
            }
        }
    }

    pub fn item_int_bytes(&mut self, it: &auv_sitl::mission::MissionItem) -> Vec<u8> {
        it.mission_item_int(&mut self.enc, (1, 0))
    }

    /// Downloads the mission (MISSION_REQUEST_LIST / REQUEST_INT) as raw MISSION_ITEM_INT payloads.
    pub async fn download(&mut self) -> Option<Vec<auv_sitl::mission::MissionItem>> {
        let req = MavMessage::MISSION_REQUEST_LIST(MISSION_REQUEST_LIST_DATA {
            target_system: 1,
            target_component: 0,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        });
        self.send(&req).await;
        let count = self.wait_msg(WAIT, |m| if let MavMessage::MISSION_COUNT(c) = m { Some(c.count) } else { None }).await?;
        let mut out = Vec::new();
        for seq in 0..count {
            let r = MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
                seq,
                target_system: 1,
                target_component: 0,
                mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
            });
            self.send(&r).await;
            let p = self.wait_for(WAIT, |fr, _| (fr.msgid == 73 && fr.compid == 1).then(|| fr.payload_padded(38))).await?;
            let f = |o: usize| f32::from_le_bytes([p[o], p[o + 1], p[o + 2], p[o + 3]]);
            let i = |o: usize| i32::from_le_bytes([p[o], p[o + 1], p[o + 2], p[o + 3]]);
            out.push(auv_sitl::mission::MissionItem {
                seq: u16::from_le_bytes([p[28], p[29]]),
                frame: p[34],
                command: u16::from_le_bytes([p[30], p[31]]),
                current: p[35] != 0,
                autocontinue: p[36] != 0,
                param1: f(0),
                param2: f(4),
                param3: f(8),
                param4: f(12),
                x: i(16),
                y: i(20),
                z: f(24),
            });
        }
        let ack = MavMessage::MISSION_ACK(MISSION_ACK_DATA { target_system: 1, target_component: 1, ..Default::default() });
        self.send(&ack).await;
        Some(out)
    }
}

/// Test defaults: truth sensors, real time (protocol tests need no speed), one udpout link per client.
pub fn config(clients: &[&Client]) -> VehicleConfig {
    let links = clients.iter().map(|c| LinkSpec::UdpOut(c.addr().to_string())).collect();
    let mut sim = SimConfig::default_nps_auv();
    sim.truth_sensors = true;
    let mut cfg = VehicleConfig::new(links, sim);
    cfg.pace = Pace::RealTime(1.0);
    cfg
}

pub async fn start(cfg: VehicleConfig) -> VehicleHandle {
    spawn(cfg).await.expect("vehicle starts")
}

/// The Table 1 mission as shipped.
pub fn table1_items() -> Vec<auv_sitl::mission::MissionItem> {
    auv_sitl::vehicle::wpl::load_wpl(&repo_path("params/missions/adcp_sss.waypoints")).expect("params/missions/adcp_sss.waypoints")
}
