//! The MAVLink test client (the shared `auv_mavlink::gcs::Gcs` over real UDP on loopback, with the
//! tests' conventions), and helpers to start the vehicle in-process.
//!
//! Each client binds 127.0.0.1:0; the vehicle gets one `udpout:` link per client (the usual SITL layout:
//! the vehicle sends first, so there is no "who speaks first" problem). Every wait is bounded; nothing
//! sleeps to synchronise.
#![allow(dead_code)]

use std::net::SocketAddr;
use std::ops::{Deref, DerefMut};
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use auv_mavlink::frame::{EncodeMissionItem, Frame, crc_accumulate};
use auv_mavlink::gcs::{Gcs, GcsError, OutgoingFilter};
use auv_sitl::sim::SimConfig;
use auv_sitl::vehicle::{LinkSpec, Pace, VehicleConfig, VehicleHandle, spawn};
use mavlink::Message;
use mavlink::dialects::common::*;

pub const WAIT: Duration = Duration::from_secs(10);

/// SET_ATTITUDE_TARGET as the companion's `--output thrust` sends it: thrust_body only, attitude and
/// body rates ignored (docs/mavlink.md §11).
pub const THRUST_BODY_ONLY: AttitudeTargetTypemask = AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_THRUST_BODY_SET
    .union(AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE)
    .union(AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE)
    .union(AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE)
    .union(AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE);

/// The companion's thrust setpoint to vehicle 1/1: SET_ATTITUDE_TARGET with [`THRUST_BODY_ONLY`],
/// the identity quaternion and `thrust_body` = [x, 0, 0].
pub fn thrust_setpoint(time_boot_ms: u32, x: f32) -> MavMessage {
    MavMessage::SET_ATTITUDE_TARGET(SET_ATTITUDE_TARGET_DATA {
        time_boot_ms,
        q: [1.0, 0.0, 0.0, 0.0],
        target_system: 1,
        target_component: 1,
        type_mask: THRUST_BODY_ONLY,
        thrust_body: [x, 0.0, 0.0],
        ..Default::default()
    })
}

pub fn repo_path(rel: &str) -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/..")).join(rel)
}

pub fn init_tracing() {
    let _ = tracing_subscriber::fmt().with_env_filter(tracing_subscriber::EnvFilter::from_default_env()).with_test_writer().try_init();
}

/// The shared ground station (`auv_mavlink::gcs::Gcs`) with the tests' conventions: commands and items
/// addressed to (1, 0), every wait [`WAIT`] at most, `None` for "nothing (suitable) came", a panic for a
/// socket error. Derefs to the `Gcs` (`client.enc` is its encoder).
pub struct Client {
    pub gcs: Gcs,
    /// When set, every v2 frame sent is signed with the mavlink crate's own signing (not the vehicle's code).
    signing: Option<Arc<mavlink::SigningData>>,
}

impl Deref for Client {
    type Target = Gcs;
    fn deref(&self) -> &Gcs {
        &self.gcs
    }
}

impl DerefMut for Client {
    fn deref_mut(&mut self) -> &mut Gcs {
        &mut self.gcs
    }
}

/// Signing data as a MAVLink client would set it up (`MavConnection::setup_signing`).
pub fn signing_data(key: [u8; 32], link_id: u8) -> Arc<mavlink::SigningData> {
    Arc::new(mavlink::SigningData::from_config(mavlink::SigningConfig::new(key, link_id, true, false)))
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
        let mut gcs = Gcs::bind_loopback(sysid, compid).await.expect("bind client");
        gcs.set_target((1, 0));
        gcs.set_reply_timeout(WAIT);
        Client { gcs, signing: None }
    }

    pub fn addr(&self) -> SocketAddr {
        self.gcs.local_addr().expect("local addr")
    }

    /// Signs every v2 frame sent from now on with `sd` (the mavlink crate's signing), or stops signing.
    pub fn set_signing(&mut self, sd: Option<Arc<mavlink::SigningData>>) {
        let filter = sd.clone().map(|sd| -> OutgoingFilter {
            Box::new(move |bytes: &[u8]| if bytes.first() == Some(&0xFD) { mavlink_sign(&sd, bytes) } else { bytes.to_vec() })
        });
        self.gcs.set_outgoing_filter(filter);
        self.signing = sd;
    }

    /// Stops signing; returns the signing data (with its timestamp state) for [`Client::set_signing`].
    pub fn take_signing(&mut self) -> Option<Arc<mavlink::SigningData>> {
        let sd = self.signing.take();
        self.gcs.set_outgoing_filter(None);
        sd
    }

    /// Waits (bounded) for the first frame `f` maps to `Some`.
    pub async fn wait_for<T>(&mut self, within: Duration, mut f: impl FnMut(&Frame, Option<&MavMessage>) -> Option<T>) -> Option<T> {
        self.gcs.wait_for(within, |rx| f(&rx.frame, rx.msg.as_ref())).await.ok().flatten()
    }

    pub async fn wait_msg<T>(&mut self, within: Duration, mut f: impl FnMut(&MavMessage) -> Option<T>) -> Option<T> {
        self.wait_for(within, |fr, m| if fr.sysid == 1 && fr.compid == 1 { m.and_then(&mut f) } else { None }).await
    }

    pub async fn send_bytes(&mut self, bytes: &[u8]) {
        self.gcs.send_bytes(bytes).await.expect("send (vehicle address known? wait for a heartbeat first)");
    }

    pub async fn send(&mut self, msg: &MavMessage) {
        self.gcs.send(msg).await.expect("send (vehicle address known? wait for a heartbeat first)");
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
        self.gcs.heartbeat().await.expect("heartbeat (vehicle address known?)");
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

    /// COMMAND_LONG to (1, 0).
    pub fn command_long_msg(cmd: MavCmd, p: [f32; 7]) -> MavMessage {
        Gcs::command_long_to((1, 0), cmd, p)
    }

    /// `None` on a timeout, a panic on a socket error.
    fn reply<T>(r: Result<T, GcsError>) -> Option<T> {
        match r {
            Ok(v) => Some(v),
            Err(GcsError::Timeout { .. } | GcsError::BadItemRequest { .. }) => None,
            Err(e) => panic!("{e}"),
        }
    }

    /// Sends a COMMAND_LONG with any command id (patched into the payload) and returns the ACK result.
    pub async fn command_raw(&mut self, cmd: u16, p: [f32; 7]) -> Option<u8> {
        Self::reply(self.gcs.command_long_raw(cmd, p).await)
    }

    /// Reads a COMMAND_ACK for `cmd` from raw bytes (the command may be unknown to the crate).
    pub async fn wait_ack(&mut self, cmd: u16) -> Option<u8> {
        Self::reply(self.gcs.wait_ack(cmd).await)
    }

    pub async fn command(&mut self, cmd: MavCmd, p: [f32; 7]) -> Option<u8> {
        Self::reply(self.gcs.command_long(cmd, p).await)
    }

    /// MISSION_ACK result code (raw byte) from the vehicle.
    pub async fn wait_mission_ack(&mut self) -> Option<u8> {
        Self::reply(self.gcs.wait_mission_ack().await)
    }

    /// Uploads items (as MISSION_ITEM_INT, answering MISSION_REQUEST_INT); returns the final MISSION_ACK code.
    pub async fn upload(&mut self, items: &[auv_sitl::mission::MissionItem]) -> Option<u8> {
        Self::reply(self.gcs.upload_mission(items).await)
    }

    pub fn item_int_bytes(&mut self, it: &auv_sitl::mission::MissionItem) -> Vec<u8> {
        it.mission_item_int(&mut self.gcs.enc, (1, 0))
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
            out.push(auv_sitl::mission::MissionItem::from_item_int_payload(&p).expect("a padded payload"));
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

/// This process's resident set size, kB (`/proc/self/status`; the vehicle runs in-process).
pub fn vm_rss_kb() -> u64 {
    let status = std::fs::read_to_string("/proc/self/status").expect("/proc/self/status");
    let line = status.lines().find(|l| l.starts_with("VmRSS:")).expect("VmRSS line");
    line.split_whitespace().nth(1).and_then(|v| v.parse().ok()).expect("VmRSS in kB")
}

/// An in-process Sim (no MAVLink) with the Table 1 mission loaded, in MISSION mode and armed.
pub fn start_table1_sim(cfg: SimConfig) -> auv_sitl::sim::Sim {
    let home = cfg.home;
    let mut sim = auv_sitl::sim::Sim::new(cfg).expect("sim");
    let items = auv_sitl::sim::table1_mission(&home).expect("items");
    let ap = sim.autopilot_mut();
    ap.set_mission(items);
    ap.set_mode(auv_sitl::autopilot::Mode::Mission).expect("mission mode");
    ap.arm(true).expect("arm");
    sim
}
