#![allow(deprecated)] // MISSION_ITEM, MISSION_REQUEST, MISSION_SET_CURRENT: superseded, still what mavwp sends
//! The mission microservice, vehicle side (`docs/mavlink.md` §9):
//! - upload: MISSION_COUNT, then MISSION_REQUEST_INT for each item in turn (re-requested after 1 s of
//!   wall time, 5 times, then cancelled with the previous mission kept), MISSION_ITEM_INT or
//!   MISSION_ITEM accepted, every item validated before the mission is replaced;
//! - download: MISSION_REQUEST_LIST → MISSION_COUNT, MISSION_REQUEST → MISSION_ITEM and
//!   MISSION_REQUEST_INT → MISSION_ITEM_INT;
//! - MISSION_CLEAR_ALL, MISSION_SET_CURRENT; fence and rally are answered (count 0), never kept;
//! - a MISSION_COUNT, MISSION_REQUEST_LIST, MISSION_REQUEST_INT, MISSION_REQUEST or MISSION_CLEAR_ALL
//!   whose mission_type is no MAV_MISSION_TYPE (it does not decode) is NAKed MAV_MISSION_UNSUPPORTED
//!   with the type echoed ([`Core::nak_mission_type`]);
//! - progress: MISSION_CURRENT (with `total` and `mission_state`) as a 1 Hz stream and on every change.
//!   MISSION_ITEM_REACHED comes from the Sim's events (`core.rs`).
//!
//! Items are read from the raw payload: a `frame` or `command` the dialect has no enum value for then
//! reaches the validation, which answers with the precise MAV_MISSION_RESULT, instead of failing the
//! decode. They go out the same way (the [`EncodeMissionItem`] impl of [`MissionItem`] below, which the
//! ground stations of the demo and the tests upload with too).

use std::time::{Duration, Instant};

use mavlink::MessageData;
use mavlink::dialects::common::*;
use num_traits::FromPrimitive;

use super::core::Core;
use super::link::EndpointId;
use super::send::clip;
use super::stats::bump;
use crate::autopilot::{MissionState as ApMissionState, Mode};
use crate::mission::{FRAME_GLOBAL, FRAME_GLOBAL_INT, FRAME_GLOBAL_RELATIVE_ALT, FRAME_GLOBAL_RELATIVE_ALT_INT, MissionItem, deg_to_e7};
use auv_mavlink::frame::{EncodeMissionItem, Encoder, Frame, f32_at, u16_at};

/// Wall time before an item is requested again.
const UPLOAD_TIMEOUT: Duration = Duration::from_millis(1000);
const UPLOAD_RETRIES: u32 = 5;
const MISSION: MavMissionType = MavMissionType::MAV_MISSION_TYPE_MISSION;

/// An upload in progress.
struct MissionUpload {
    ep: EndpointId,
    peer: (u8, u8),
    count: u16,
    items: Vec<MissionItem>,
    last_request: Instant,
    retries: u32,
}

pub(super) struct MissionProto {
    upload: Option<MissionUpload>,
    /// (seq, state, item count) of the last MISSION_CURRENT sent for a change.
    last_current: (u16, ApMissionState, usize),
}

impl Default for MissionProto {
    fn default() -> Self {
        MissionProto { upload: None, last_current: (u16::MAX, ApMissionState::Unknown, usize::MAX) }
    }
}

fn is_global_frame(frame: u8) -> bool {
    matches!(frame, FRAME_GLOBAL | FRAME_GLOBAL_RELATIVE_ALT | FRAME_GLOBAL_INT | FRAME_GLOBAL_RELATIVE_ALT_INT)
}

/// A MISSION_ITEM_INT or MISSION_ITEM payload (zero-padded to 38 bytes) as a [`MissionItem`]; the
/// float item's latitude and longitude in a global frame become 1e-7 degrees. Not yet validated.
fn parse_item(p: &[u8], is_int: bool) -> Result<MissionItem, (MavMissionResult, String)> {
    let Some(mut item) = MissionItem::from_item_int_payload(p) else {
        return Err((MavMissionResult::MAV_MISSION_ERROR, format!("mission item payload of {} bytes, not 38", p.len())));
    };
    if !is_int {
        // MISSION_ITEM: the same layout with float x, y
        let (seq, fx, fy) = (item.seq, f32_at(p, 16), f32_at(p, 20));
        (item.x, item.y) = if is_global_frame(item.frame) {
            let Some(x) = deg_to_e7(f64::from(fx)) else {
                return Err((
                    MavMissionResult::MAV_MISSION_INVALID_PARAM5_X,
                    format!("mission item {seq}: x (latitude) = {fx} rejected: not a finite latitude"),
                ));
            };
            let Some(y) = deg_to_e7(f64::from(fy)) else {
                return Err((
                    MavMissionResult::MAV_MISSION_INVALID_PARAM6_Y,
                    format!("mission item {seq}: y (longitude) = {fy} rejected: not a finite longitude"),
                ));
            };
            (x, y)
        } else {
            (if fx.is_finite() { fx as i32 } else { 0 }, if fy.is_finite() { fy as i32 } else { 0 })
        };
    }
    Ok(item)
}

fn mission_state(s: ApMissionState) -> MissionState {
    match s {
        ApMissionState::Unknown => MissionState::MISSION_STATE_UNKNOWN,
        ApMissionState::NoMission => MissionState::MISSION_STATE_NO_MISSION,
        ApMissionState::NotStarted => MissionState::MISSION_STATE_NOT_STARTED,
        ApMissionState::Active => MissionState::MISSION_STATE_ACTIVE,
        ApMissionState::Paused => MissionState::MISSION_STATE_PAUSED,
        ApMissionState::Complete => MissionState::MISSION_STATE_COMPLETE,
    }
}

impl Core {
    /// The mission messages other than items (those are read raw: [`Core::handle_mission_item`]).
    pub(super) fn handle_mission(&mut self, ep: EndpointId, src: (u8, u8), msg: &MavMessage) {
        match msg {
            MavMessage::MISSION_COUNT(d) => self.handle_mission_count(ep, src, d.count, d.mission_type),
            MavMessage::MISSION_REQUEST_LIST(d) => {
                let mt = d.mission_type;
                let count = if mt == MISSION { self.sim.autopilot().mission().len() as u16 } else { 0 };
                tracing::debug!("mission download (type {}) by {}/{}: {count} items", mt as u8, src.0, src.1);
                let m = MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
                    count,
                    target_system: src.0,
                    target_component: src.1,
                    mission_type: mt,
                    opaque_id: if mt == MISSION { crate::mission::mission_id(self.sim.autopilot().mission()) } else { 0 },
                });
                self.reply(ep, &m);
            }
            MavMessage::MISSION_REQUEST_INT(d) => self.send_item(ep, src, d.seq, d.mission_type, true),
            MavMessage::MISSION_REQUEST(d) => self.send_item(ep, src, d.seq, d.mission_type, false),
            MavMessage::MISSION_ACK(d) => tracing::debug!("MISSION_ACK {:?} from {}/{}", d.mavtype, src.0, src.1),
            MavMessage::MISSION_CLEAR_ALL(d) => {
                let mt = d.mission_type;
                if matches!(mt, MISSION | MavMissionType::MAV_MISSION_TYPE_ALL) {
                    self.sim.autopilot_mut().clear_mission();
                    tracing::info!("mission cleared by {}/{}", src.0, src.1);
                    self.statustext(MavSeverity::MAV_SEVERITY_INFO, "Mission cleared");
                }
                self.send_mission_ack(ep, src, MavMissionResult::MAV_MISSION_ACCEPTED, mt);
            }
            MavMessage::MISSION_SET_CURRENT(d) => {
                if let Err(e) = self.sim.autopilot_mut().set_current(d.seq) {
                    self.reject(&format!("MISSION_SET_CURRENT.seq = {}: {e}", d.seq));
                } else {
                    tracing::info!("mission current item set to {} by {}/{}", d.seq, src.0, src.1);
                }
                let mc = self.mission_current();
                self.broadcast(&mc);
            }
            _ => {}
        }
    }

    /// MISSION_ACK from raw bytes, as the other ACKs.
    fn send_mission_ack(&mut self, ep: EndpointId, peer: (u8, u8), result: MavMissionResult, mission_type: MavMissionType) {
        let bytes = self.enc.encode_payload(MISSION_ACK_DATA::ID, &[peer.0, peer.1, result as u8, mission_type as u8]);
        self.reply_bytes(ep, bytes);
    }

    fn request_item(&mut self, ep: EndpointId, peer: (u8, u8), seq: u16) {
        let m = MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
            seq,
            target_system: peer.0,
            target_component: peer.1,
            mission_type: MISSION,
        });
        self.reply(ep, &m);
    }

    /// Re-request the awaited item after [`UPLOAD_TIMEOUT`], cancel after [`UPLOAD_RETRIES`].
    pub(super) fn mission_upload_tick(&mut self) {
        let Some(up) = &mut self.mission.upload else { return };
        if up.last_request.elapsed() < UPLOAD_TIMEOUT {
            return;
        }
        if up.retries >= UPLOAD_RETRIES {
            let (ep, peer, n, count) = (up.ep, up.peer, up.items.len(), up.count);
            self.mission.upload = None;
            tracing::warn!("mission upload from {}/{} timed out at item {n} of {count}; previous mission kept", peer.0, peer.1);
            self.send_mission_ack(ep, peer, MavMissionResult::MAV_MISSION_OPERATION_CANCELLED, MISSION);
            self.statustext(MavSeverity::MAV_SEVERITY_WARNING, "Mission upload timed out; previous mission kept");
        } else {
            up.retries += 1;
            up.last_request = Instant::now();
            let (ep, peer, seq) = (up.ep, up.peer, up.items.len() as u16);
            self.request_item(ep, peer, seq);
        }
    }

    fn handle_mission_count(&mut self, ep: EndpointId, src: (u8, u8), count: u16, mt: MavMissionType) {
        if mt != MISSION {
            // Fence and rally: we keep none.
            let code = if count == 0 { MavMissionResult::MAV_MISSION_ACCEPTED } else { MavMissionResult::MAV_MISSION_UNSUPPORTED };
            if count > 0 {
                tracing::info!("mission_type {} upload of {count} items from {}/{}: not supported", mt as u8, src.0, src.1);
            }
            self.send_mission_ack(ep, src, code, mt);
            return;
        }
        // As ArduPilot: while one peer uploads, another one is DENIED until that upload ends or times
        // out (UPLOAD_RETRIES re-requests, about 6 s); the same peer may start again.
        if let Some(old) = &self.mission.upload {
            if old.peer != src {
                let (who, n, of) = (old.peer, old.items.len(), old.count);
                tracing::warn!(
                    "MISSION_COUNT from {}/{} refused (MAV_MISSION_DENIED): upload from {}/{} in progress at item {n} of {of}",
                    src.0,
                    src.1,
                    who.0,
                    who.1
                );
                self.statustext(
                    MavSeverity::MAV_SEVERITY_WARNING,
                    &clip(&format!("Mission upload busy: {}/{} is uploading", who.0, who.1)),
                );
                self.send_mission_ack(ep, src, MavMissionResult::MAV_MISSION_DENIED, MISSION);
                return;
            }
            tracing::info!("new MISSION_COUNT from {}/{}: its upload in progress restarted", src.0, src.1);
        }
        if count == 0 {
            self.mission.upload = None;
            self.sim.autopilot_mut().clear_mission();
            tracing::info!("empty mission uploaded by {}/{}: mission cleared", src.0, src.1);
            self.send_mission_ack(ep, src, MavMissionResult::MAV_MISSION_ACCEPTED, MISSION);
            return;
        }
        tracing::info!("mission upload of {count} items from {}/{}", src.0, src.1);
        let items = Vec::with_capacity(usize::from(count));
        self.mission.upload = Some(MissionUpload { ep, peer: src, count, items, last_request: Instant::now(), retries: 0 });
        self.request_item(ep, src, 0);
    }

    /// A mission message that does not decode because its mission_type is no MAV_MISSION_TYPE
    /// (MISSION_COUNT, MISSION_REQUEST_LIST, MISSION_REQUEST_INT, MISSION_REQUEST, MISSION_CLEAR_ALL):
    /// NAKed MAV_MISSION_UNSUPPORTED with that type echoed, as ArduPilot answers a type it has no
    /// protocol for, so the sender stops at once instead of waiting for an answer that never comes.
    /// Nothing changes (an upload in progress goes on, the mission stays).
    pub(super) fn nak_mission_type(&mut self, ep: EndpointId, src: (u8, u8), frame: &Frame) {
        let (name, at) = match frame.msgid {
            MISSION_COUNT_DATA::ID => ("MISSION_COUNT", 4),
            MISSION_REQUEST_INT_DATA::ID => ("MISSION_REQUEST_INT", 4),
            MISSION_REQUEST_DATA::ID => ("MISSION_REQUEST", 4),
            MISSION_REQUEST_LIST_DATA::ID => ("MISSION_REQUEST_LIST", 2),
            MISSION_CLEAR_ALL_DATA::ID => ("MISSION_CLEAR_ALL", 2),
            _ => return,
        };
        let p = frame.payload_padded(at + 1);
        let mt = p[at];
        if MavMissionType::from_u8(mt).is_some() {
            // a known type after all: the payload failed to decode for another reason
            bump(&self.stats.decode_errors);
            tracing::info!("{name} from {}/{}: cannot decode; ignored", src.0, src.1);
            return;
        }
        let what = match frame.msgid {
            MISSION_COUNT_DATA::ID => format!(" (count {})", u16_at(&p, 0)),
            MISSION_REQUEST_INT_DATA::ID | MISSION_REQUEST_DATA::ID => format!(" (seq {})", u16_at(&p, 0)),
            _ => String::new(),
        };
        self.reject(&format!("{name}.mission_type = {mt}{what}: no such mission type"));
        let result = MavMissionResult::MAV_MISSION_UNSUPPORTED as u8;
        let bytes = self.enc.encode_payload(MISSION_ACK_DATA::ID, &[src.0, src.1, result, mt]);
        self.reply_bytes(ep, bytes);
    }

    /// MISSION_ITEM_INT or MISSION_ITEM, from the raw frame.
    pub(super) fn handle_mission_item(&mut self, ep: EndpointId, src: (u8, u8), frame: &Frame) {
        let is_int = frame.msgid == MISSION_ITEM_INT_DATA::ID;
        let p = frame.payload_padded(38);
        let mt = p[37];
        let seq = u16_at(&p, 28);
        let Some(up) = &self.mission.upload else {
            tracing::info!("mission item {seq} from {}/{} without an upload in progress: ignored", src.0, src.1);
            return;
        };
        if up.peer != src || mt != MISSION as u8 {
            tracing::info!("mission item {seq} (type {mt}) from {}/{} not part of the upload: ignored", src.0, src.1);
            return;
        }
        let expected = up.items.len() as u16;
        if seq != expected {
            tracing::debug!("mission item {seq} out of order (expected {expected}): re-requesting");
            self.request_item(ep, src, expected);
            return;
        }
        let item = match parse_item(&p, is_int) {
            Ok(item) => item,
            Err((code, why)) => return self.fail_upload(ep, src, code, &why),
        };
        if let Err(e) = item.validate(&self.sim.autopilot().mission_limits()) {
            let code = MavMissionResult::from_u8(e.field.mission_result()).unwrap_or(MavMissionResult::MAV_MISSION_ERROR);
            self.fail_upload(ep, src, code, &e.to_string());
            return;
        }
        let Some(up) = self.mission.upload.as_mut() else { return };
        up.items.push(item);
        up.retries = 0;
        up.last_request = Instant::now();
        if up.items.len() == usize::from(up.count) {
            let items = std::mem::take(&mut up.items);
            self.mission.upload = None;
            let n = items.len();
            self.sim.autopilot_mut().set_mission(items);
            tracing::info!("mission of {n} items accepted from {}/{}", src.0, src.1);
            self.send_mission_ack(ep, src, MavMissionResult::MAV_MISSION_ACCEPTED, MISSION);
            self.statustext(MavSeverity::MAV_SEVERITY_INFO, &format!("Mission accepted: {n} items"));
        } else {
            let next = up.items.len() as u16;
            self.request_item(ep, src, next);
        }
    }

    /// Ends the upload with `code`; the previous mission stays. The STATUSTEXT saying why goes
    /// before the NAK, so a ground station that stops reading at the NAK has the reason already.
    fn fail_upload(&mut self, ep: EndpointId, src: (u8, u8), code: MavMissionResult, why: &str) {
        self.mission.upload = None;
        bump(&self.stats.rejected_inputs);
        tracing::warn!("{why}; upload refused (MAV_MISSION_RESULT {}), previous mission kept", code as u8);
        self.statustext(MavSeverity::MAV_SEVERITY_WARNING, &clip(why));
        self.send_mission_ack(ep, src, code, MISSION);
    }

    fn send_item(&mut self, ep: EndpointId, src: (u8, u8), seq: u16, mt: MavMissionType, int: bool) {
        let item = if mt == MISSION { self.sim.autopilot().mission().get(usize::from(seq)).copied() } else { None };
        let Some(it) = item else {
            tracing::info!("mission request for item {seq} (type {}) from {}/{}: no such item", mt as u8, src.0, src.1);
            let code = if mt == MISSION { MavMissionResult::MAV_MISSION_INVALID_SEQUENCE } else { MavMissionResult::MAV_MISSION_ERROR };
            self.send_mission_ack(ep, src, code, mt);
            return;
        };
        // Enum fields (frame, command) are patched into the payload so any stored value goes out as is.
        let bytes = if int {
            it.mission_item_int(&mut self.enc, src)
        } else {
            let (x, y) = if is_global_frame(it.frame) { (it.lat_deg() as f32, it.lon_deg() as f32) } else { (it.x as f32, it.y as f32) };
            let m = MavMessage::MISSION_ITEM(MISSION_ITEM_DATA {
                param1: it.param1,
                param2: it.param2,
                param3: it.param3,
                param4: it.param4,
                x,
                y,
                z: it.z,
                seq: it.seq,
                target_system: src.0,
                target_component: src.1,
                current: u8::from(it.current),
                autocontinue: u8::from(it.autocontinue),
                ..Default::default()
            });
            self.enc.encode_patched(&m, 38, |p| {
                p[30..32].copy_from_slice(&it.command.to_le_bytes());
                p[34] = it.frame;
            })
        };
        self.reply_bytes(ep, bytes);
    }

    pub(super) fn mission_current(&self) -> MavMessage {
        let ap = self.sim.autopilot();
        let n = ap.mission().len();
        MavMessage::MISSION_CURRENT(MISSION_CURRENT_DATA {
            seq: ap.current_seq(),
            // Home (seq 0) is not counted: on the last item seq == total.
            total: if n == 0 { u16::MAX } else { (n - 1) as u16 },
            mission_state: mission_state(ap.mission_state()),
            mission_mode: if ap.mode() == Mode::Mission { 1 } else { 2 },
            mission_id: crate::mission::mission_id(ap.mission()),
            fence_id: 0,
            rally_points_id: 0,
        })
    }

    /// MISSION_CURRENT to everyone when the item, the state or the mission changed.
    pub(super) fn mission_current_on_change(&mut self) {
        let ap = self.sim.autopilot();
        let key = (ap.current_seq(), ap.mission_state(), ap.mission().len());
        if key != self.mission.last_current {
            self.mission.last_current = key;
            let mc = self.mission_current();
            self.broadcast(&mc);
        }
    }
}

/// MISSION_ITEM_INT of a stored item. The crate's MISSION_ITEM_INT has enum-typed `frame` and `command`
/// fields, so the item's raw values are patched into the payload (command at bytes 30..32, frame at 34
/// of 38): whatever was stored goes out as is.
impl EncodeMissionItem for MissionItem {
    fn mission_item_int(&self, enc: &mut Encoder, target: (u8, u8)) -> Vec<u8> {
        let m = MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
            param1: self.param1,
            param2: self.param2,
            param3: self.param3,
            param4: self.param4,
            x: self.x,
            y: self.y,
            z: self.z,
            seq: self.seq,
            target_system: target.0,
            target_component: target.1,
            current: u8::from(self.current),
            autocontinue: u8::from(self.autocontinue),
            ..Default::default()
        });
        enc.encode_patched(&m, 38, |p| {
            p[30..32].copy_from_slice(&self.command.to_le_bytes());
            p[34] = self.frame;
        })
    }
}

#[cfg(test)]
mod tests {
    use super::super::stats::LinkStats;
    use super::*;
    use auv_mavlink::frame::FrameScanner;

    const GCS: (u8, u8) = (255, 190);

    /// A MISSION_ITEM(_INT) payload, zero-padded, with `frame` and `command` patched in raw.
    fn payload(msg: &MavMessage, frame: u8, command: u16) -> Vec<u8> {
        let raw = Encoder::new(GCS.0, GCS.1).encode_patched(msg, 38, |p| {
            p[30..32].copy_from_slice(&command.to_le_bytes());
            p[34] = frame;
        });
        let mut out = Vec::new();
        FrameScanner::new().push_datagram(&raw, &LinkStats::default(), &mut out);
        out.remove(0).payload_padded(38)
    }

    fn float_item(seq: u16, frame: u8, x: f32, y: f32) -> Vec<u8> {
        payload(&MavMessage::MISSION_ITEM(MISSION_ITEM_DATA { seq, x, y, z: -5.0, autocontinue: 1, ..Default::default() }), frame, 16)
    }

    #[test]
    fn items_from_raw_payloads() {
        let p = payload(
            &MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
                seq: 3,
                x: 368_000_000,
                y: -1_219_000_000,
                z: -5.0,
                param2: 4.0,
                ..Default::default()
            }),
            FRAME_GLOBAL_RELATIVE_ALT_INT,
            // a command id the dialect may not know still arrives as a number
            31_000,
        );
        let it = parse_item(&p, true).expect("parsed");
        assert_eq!(
            (it.seq, it.frame, it.command, it.x, it.y, it.z, it.param2),
            (3, FRAME_GLOBAL_RELATIVE_ALT_INT, 31_000, 368_000_000, -1_219_000_000, -5.0, 4.0)
        );
        let it = parse_item(&float_item(1, FRAME_GLOBAL_RELATIVE_ALT, 36.8, -121.9), false).expect("parsed");
        assert_eq!((it.x, it.y, it.autocontinue), (deg_to_e7(f64::from(36.8f32)).unwrap(), deg_to_e7(f64::from(-121.9f32)).unwrap(), true));
        // local frames keep the float's integral part
        let it = parse_item(&float_item(1, crate::mission::FRAME_MISSION, 12.7, f32::NAN), false).expect("parsed");
        assert_eq!((it.x, it.y), (12, 0));
    }

    #[test]
    fn a_float_item_without_a_finite_position_is_refused_naming_the_axis() {
        let e = parse_item(&float_item(2, FRAME_GLOBAL, f32::NAN, 0.0), false).unwrap_err();
        assert_eq!(e.0, MavMissionResult::MAV_MISSION_INVALID_PARAM5_X);
        assert!(e.1.contains("item 2") && e.1.contains("latitude"), "{}", e.1);
        let e = parse_item(&float_item(2, FRAME_GLOBAL, 36.8, f32::INFINITY), false).unwrap_err();
        assert_eq!(e.0, MavMissionResult::MAV_MISSION_INVALID_PARAM6_Y);
    }

    fn item_frame(seq: u16) -> Frame {
        let m = MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
            seq,
            x: 368_000_000 + i32::from(seq) * 1000,
            y: -1_219_000_000,
            z: -5.0,
            autocontinue: 1,
            target_system: 1,
            target_component: 1,
            ..Default::default()
        });
        let raw = Encoder::new(GCS.0, GCS.1).encode_patched(&m, 38, |p| {
            p[30..32].copy_from_slice(&16u16.to_le_bytes());
            p[34] = FRAME_GLOBAL_RELATIVE_ALT_INT;
        });
        let mut out = Vec::new();
        FrameScanner::new().push_datagram(&raw, &LinkStats::default(), &mut out);
        out.remove(0)
    }

    #[test]
    fn upload_in_order_replaces_the_mission_only_when_complete() {
        let mut core = Core::for_tests(0);
        let count =
            |n| MavMessage::MISSION_COUNT(MISSION_COUNT_DATA { count: n, target_system: 1, target_component: 1, ..Default::default() });
        core.handle_mission(1, GCS, &count(3));
        core.handle_mission_item(1, GCS, &item_frame(0));
        core.handle_mission_item(1, GCS, &item_frame(2)); // out of order: re-requested, not taken
        core.handle_mission_item(1, (255, 1), &item_frame(1)); // another peer: ignored
        core.handle_mission_item(1, GCS, &item_frame(1));
        assert!(core.sim.autopilot().mission().is_empty(), "nothing replaced before the last item");
        core.handle_mission_item(1, GCS, &item_frame(2));
        assert_eq!(core.sim.autopilot().mission().len(), 3);
        assert!(core.mission.upload.is_none());
        // an item without an upload is ignored
        core.handle_mission_item(1, GCS, &item_frame(0));
        assert_eq!(core.sim.autopilot().mission().len(), 3);
        // an empty upload clears
        core.handle_mission(1, GCS, &count(0));
        assert!(core.sim.autopilot().mission().is_empty());
    }

    #[test]
    fn mission_current_counts_items_after_home() {
        let core = Core::for_tests(0);
        let MavMessage::MISSION_CURRENT(d) = core.mission_current() else { panic!() };
        assert_eq!((d.total, d.mission_mode), (u16::MAX, 2), "no mission; not in Mission mode");
    }
}
