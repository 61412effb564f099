//! MAVLink framing on raw bytes: a resynchronising v1/v2 frame scanner that counts what it skips, and a
//! v2 frame encoder.
//!
//! Why our own scanner instead of `mavlink::read_v2_raw_message`: rust-mavlink never reports CRC errors
//! (rust-mavlink#209) and drops frames whose message id it does not know, while a router must forward
//! them (ArduPilot does). So the scanner here
//! - finds frames by magic byte (0xFE v1, 0xFD v2) and length, including the 13-byte v2 signature;
//! - checks the CRC with the dialect's CRC-extra for known ids; a bad CRC advances one byte and
//!   rescans (byte-level resync), counted in [`LinkStats::crc_errors`];
//! - passes frames with ids unknown to the common dialect through unchecked (their CRC-extra is
//!   unknown), counted in [`LinkStats::unknown_ids`], so the router can forward them;
//! - counts bytes skipped before a frame start ([`LinkStats::garbage_bytes`]) and frames cut short at the
//!   end of a datagram ([`LinkStats::truncated`]); on byte streams (TCP, serial) a partial frame waits for
//!   more bytes.

use std::collections::HashMap;
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};

use mavlink::dialects::common::MavMessage;
use mavlink::{MavlinkVersion, Message};

pub const STX_V1: u8 = 0xFE;
pub const STX_V2: u8 = 0xFD;
const V2_SIGNED: u8 = 0x01;
const MAX_PAYLOAD: usize = 255;

/// Link-level counters; shared by all links of one vehicle (atomics: link tasks update, tests read).
#[derive(Debug, Default)]
pub struct LinkStats {
    /// CRC-valid frames of known message ids.
    pub frames_ok: AtomicU64,
    /// Frames that passed through with an id unknown to the dialect (CRC not checkable).
    pub unknown_ids: AtomicU64,
    /// Candidate frames rejected by their CRC.
    pub crc_errors: AtomicU64,
    /// Bytes skipped while looking for a frame start.
    pub garbage_bytes: AtomicU64,
    /// Frames cut short at the end of a datagram.
    pub truncated: AtomicU64,
    /// v2 frames with incompatibility flags we cannot handle.
    pub bad_flags: AtomicU64,
    /// CRC-valid frames whose payload the dialect refused (e.g. an enum value it does not know).
    pub decode_errors: AtomicU64,
    /// Messages with a NaN/inf or out-of-range field refused by the vehicle (setpoints, commands, items).
    pub rejected_inputs: AtomicU64,
    /// Frames sent (own and forwarded), per destination.
    pub frames_sent: AtomicU64,
    /// Frames forwarded by the router, per destination.
    pub frames_forwarded: AtomicU64,
    /// With a signing key: unsigned frames (v1, or v2 without the signed flag) rejected before handling
    /// or routing (not counted under `--allow-unsigned`).
    pub unsigned_rejected: AtomicU64,
    /// With a signing key: signed frames whose signature does not match the key.
    pub bad_signature: AtomicU64,
    /// With a signing key: correctly signed frames refused by the replay check (timestamp not increasing
    /// per (link_id, sysid, compid), or a new stream more than 60 s old).
    pub replay_rejected: AtomicU64,
    /// STATUSTEXT dropped by the per-link wall-time rate limit (counted once per link).
    pub statustext_dropped: AtomicU64,
}

/// A copy of [`LinkStats`] at one instant.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct StatsSnapshot {
    pub frames_ok: u64,
    pub unknown_ids: u64,
    pub crc_errors: u64,
    pub garbage_bytes: u64,
    pub truncated: u64,
    pub bad_flags: u64,
    pub decode_errors: u64,
    pub rejected_inputs: u64,
    pub frames_sent: u64,
    pub frames_forwarded: u64,
    pub unsigned_rejected: u64,
    pub bad_signature: u64,
    pub replay_rejected: u64,
    pub statustext_dropped: u64,
}

impl LinkStats {
    pub fn snapshot(&self) -> StatsSnapshot {
        let g = |a: &AtomicU64| a.load(Ordering::Relaxed);
        StatsSnapshot {
            frames_ok: g(&self.frames_ok),
            unknown_ids: g(&self.unknown_ids),
            crc_errors: g(&self.crc_errors),
            garbage_bytes: g(&self.garbage_bytes),
            truncated: g(&self.truncated),
            bad_flags: g(&self.bad_flags),
            decode_errors: g(&self.decode_errors),
            rejected_inputs: g(&self.rejected_inputs),
            frames_sent: g(&self.frames_sent),
            frames_forwarded: g(&self.frames_forwarded),
            unsigned_rejected: g(&self.unsigned_rejected),
            bad_signature: g(&self.bad_signature),
            replay_rejected: g(&self.replay_rejected),
            statustext_dropped: g(&self.statustext_dropped),
        }
    }
}

pub(crate) fn bump(a: &AtomicU64) {
    a.fetch_add(1, Ordering::Relaxed);
}

/// Little-endian fields of a (zero-padded) payload, for the messages read raw.
pub(crate) fn f32_at(p: &[u8], o: usize) -> f32 {
    f32::from_le_bytes([p[o], p[o + 1], p[o + 2], p[o + 3]])
}
pub(crate) fn i32_at(p: &[u8], o: usize) -> i32 {
    i32::from_le_bytes([p[o], p[o + 1], p[o + 2], p[o + 3]])
}
pub(crate) fn u16_at(p: &[u8], o: usize) -> u16 {
    u16::from_le_bytes([p[o], p[o + 1]])
}

/// One complete frame as received, bytes unchanged (for forwarding and the tlog).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Frame {
    pub version: MavlinkVersion,
    pub seq: u8,
    pub sysid: u8,
    pub compid: u8,
    pub msgid: u32,
    /// The id is in the common dialect and the CRC was checked.
    pub known: bool,
    /// The whole frame (magic byte to CRC, plus signature if any).
    pub raw: Vec<u8>,
    payload_start: usize,
    payload_len: usize,
}

impl Frame {
    /// The payload as sent (v2: trailing zeros may be truncated).
    pub fn payload(&self) -> &[u8] {
        &self.raw[self.payload_start..self.payload_start + self.payload_len]
    }

    /// The payload zero-padded to `len` bytes (undoes v2 truncation; also fills absent v1 extensions).
    pub fn payload_padded(&self, len: usize) -> Vec<u8> {
        let mut p = self.payload().to_vec();
        if p.len() < len {
            p.resize(len, 0);
        }
        p
    }

    /// The 13-byte v2 signature (link id, 48-bit timestamp, 6-byte value), if the frame is signed.
    pub fn signature(&self) -> Option<&[u8]> {
        let end = self.payload_start + self.payload_len + 2;
        (self.version == MavlinkVersion::V2 && self.raw.len() == end + 13).then(|| &self.raw[end..])
    }

    /// What the signature covers besides key, link id and timestamp: magic byte to CRC.
    pub fn signed_part(&self) -> &[u8] {
        &self.raw[..self.payload_start + self.payload_len + 2]
    }

    /// Decode with the common dialect.
    pub fn decode(&self) -> Result<MavMessage, mavlink::error::ParserError> {
        MavMessage::parse(self.version, self.msgid, self.payload())
    }
}

/// Whether the common dialect knows `msgid` (cached: `default_message_from_id` builds a message).
pub fn is_known(msgid: u32) -> bool {
    static CACHE: Mutex<Option<HashMap<u32, bool>>> = Mutex::new(None);
    let Ok(mut guard) = CACHE.lock() else {
        return MavMessage::default_message_from_id(msgid).is_some();
    };
    let map = guard.get_or_insert_with(HashMap::new);
    *map.entry(msgid).or_insert_with(|| MavMessage::default_message_from_id(msgid).is_some())
}

/// X.25 / MCRF4XX CRC as MAVLink uses it.
pub fn crc_accumulate(mut crc: u16, data: &[u8]) -> u16 {
    for &b in data {
        let mut tmp = b ^ (crc & 0xff) as u8;
        tmp ^= tmp << 4;
        crc = (crc >> 8) ^ (u16::from(tmp) << 8) ^ (u16::from(tmp) << 3) ^ (u16::from(tmp) >> 4);
    }
    crc
}

enum Scan {
    Frame(Frame, usize),
    /// Not a frame at offset 0 (bad CRC or flags): skip one byte.
    Reject,
    /// Need more bytes.
    Incomplete,
}

fn scan_at(buf: &[u8]) -> Scan {
    let stx = buf[0];
    let (hdr, version) = match stx {
        STX_V1 => (6usize, MavlinkVersion::V1),
        STX_V2 => (10usize, MavlinkVersion::V2),
        _ => return Scan::Reject,
    };
    if buf.len() < hdr {
        return Scan::Incomplete;
    }
    let len = usize::from(buf[1]);
    let (seq, sysid, compid, msgid, sig) = if version == MavlinkVersion::V1 {
        (buf[2], buf[3], buf[4], u32::from(buf[5]), 0usize)
    } else {
        let incompat = buf[2];
        if incompat & !V2_SIGNED != 0 {
            return Scan::Reject;
        }
        let sig = if incompat & V2_SIGNED != 0 { 13 } else { 0 };
        (buf[4], buf[5], buf[6], u32::from(buf[7]) | u32::from(buf[8]) << 8 | u32::from(buf[9]) << 16, sig)
    };
    let total = hdr + len + 2 + sig;
    if buf.len() < total {
        return Scan::Incomplete;
    }
    let known = is_known(msgid);
    if known {
        let mut crc = crc_accumulate(0xffff, &buf[1..hdr + len]);
        crc = crc_accumulate(crc, &[MavMessage::extra_crc(msgid)]);
        let got = u16::from(buf[hdr + len]) | u16::from(buf[hdr + len + 1]) << 8;
        if crc != got {
            return Scan::Reject;
        }
    }
    Scan::Frame(
        Frame { version, seq, sysid, compid, msgid, known, raw: buf[..total].to_vec(), payload_start: hdr, payload_len: len },
        total,
    )
}

/// Scans a byte buffer for frames. For datagrams call [`FrameScanner::push_datagram`] (a partial frame
/// at the end is dropped and counted); for streams [`FrameScanner::push_stream`] (kept for later).
#[derive(Debug, Default)]
pub struct FrameScanner {
    pending: Vec<u8>,
}

impl FrameScanner {
    pub fn new() -> Self {
        Self::default()
    }

    pub fn push_datagram(&mut self, data: &[u8], stats: &LinkStats, out: &mut Vec<Frame>) {
        scan(data, true, stats, out);
    }

    pub fn push_stream(&mut self, data: &[u8], stats: &LinkStats, out: &mut Vec<Frame>) {
        self.pending.extend_from_slice(data);
        let used = scan(&self.pending, false, stats, out);
        self.pending.drain(..used);
        // A stream never needs more than one maximal frame of look-ahead.
        let max = 10 + MAX_PAYLOAD + 2 + 13;
        if self.pending.len() > max {
            let cut = self.pending.len() - max;
            stats.garbage_bytes.fetch_add(cut as u64, Ordering::Relaxed);
            self.pending.drain(..cut);
        }
    }
}

/// Returns how many bytes were consumed (everything before an incomplete tail). A datagram has no
/// continuation: a frame start without enough bytes behind it is counted as truncated and skipped.
fn scan(data: &[u8], datagram: bool, stats: &LinkStats, out: &mut Vec<Frame>) -> usize {
    let mut i = 0;
    while i < data.len() {
        let b = data[i];
        if b != STX_V1 && b != STX_V2 {
            bump(&stats.garbage_bytes);
            i += 1;
            continue;
        }
        match scan_at(&data[i..]) {
            Scan::Frame(f, n) => {
                if f.known {
                    bump(&stats.frames_ok);
                } else {
                    bump(&stats.unknown_ids);
                }
                out.push(f);
                i += n;
            }
            Scan::Reject => {
                if data[i] == STX_V2 && data.get(i + 2).is_some_and(|f| f & !V2_SIGNED != 0) {
                    bump(&stats.bad_flags);
                } else {
                    bump(&stats.crc_errors);
                }
                i += 1;
            }
            Scan::Incomplete if datagram => {
                bump(&stats.truncated);
                i += 1;
            }
            Scan::Incomplete => return i,
        }
    }
    i
}

/// Builds MAVLink 2 frames from this vehicle (sysid/compid fixed, sequence counting), signed when a
/// [`super::signing::Signer`] is set.
#[derive(Debug)]
pub struct Encoder {
    pub sysid: u8,
    pub compid: u8,
    seq: u8,
    signer: Option<super::signing::Signer>,
}

impl Encoder {
    pub fn new(sysid: u8, compid: u8) -> Self {
        Self { sysid, compid, seq: 0, signer: None }
    }

    /// Every frame from now on is signed (incompat flag 0x01 + 13-byte signature).
    pub fn set_signer(&mut self, signer: Option<super::signing::Signer>) {
        self.signer = signer;
    }

    /// A v2 frame of `msg`.
    pub fn encode(&mut self, msg: &MavMessage) -> Vec<u8> {
        let mut payload = [0u8; MAX_PAYLOAD];
        let n = msg.ser(MavlinkVersion::V2, &mut payload);
        self.encode_payload(msg.message_id(), &payload[..n])
    }

    /// A v2 frame of `msg` whose payload bytes are patched by `patch` before framing (used to put values
    /// into enum fields the crate cannot represent, e.g. COMMAND_ACK.command of an unknown command).
    pub fn encode_patched(&mut self, msg: &MavMessage, full_len: usize, patch: impl FnOnce(&mut [u8])) -> Vec<u8> {
        let mut payload = [0u8; MAX_PAYLOAD];
        msg.ser(MavlinkVersion::V2, &mut payload);
        patch(&mut payload[..full_len]);
        let mut n = full_len;
        while n > 1 && payload[n - 1] == 0 {
            n -= 1;
        }
        self.encode_payload(msg.message_id(), &payload[..n])
    }

    /// A MISSION_ITEM_INT frame of `it`, addressed to `target` = (sysid, compid). The crate's
    /// MISSION_ITEM_INT has enum-typed `frame` and `command` fields, so the item's raw values are patched
    /// into the payload (command at bytes 30..32, frame at 34 of 38): whatever was stored goes out as is.
    pub fn mission_item_int(&mut self, it: &crate::mission::MissionItem, target: (u8, u8)) -> Vec<u8> {
        use mavlink::dialects::common::MISSION_ITEM_INT_DATA;
        let m = MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
            param1: it.param1,
            param2: it.param2,
            param3: it.param3,
            param4: it.param4,
            x: it.x,
            y: it.y,
            z: it.z,
            seq: it.seq,
            target_system: target.0,
            target_component: target.1,
            current: u8::from(it.current),
            autocontinue: u8::from(it.autocontinue),
            ..Default::default()
        });
        self.encode_patched(&m, 38, |p| {
            p[30..32].copy_from_slice(&it.command.to_le_bytes());
            p[34] = it.frame;
        })
    }

    pub fn encode_payload(&mut self, msgid: u32, payload: &[u8]) -> Vec<u8> {
        let len = payload.len().min(MAX_PAYLOAD);
        let mut f = Vec::with_capacity(12 + len);
        let incompat = if self.signer.is_some() { V2_SIGNED } else { 0 };
        f.extend_from_slice(&[
            STX_V2,
            len as u8,
            incompat,
            0,
            self.seq,
            self.sysid,
            self.compid,
            (msgid & 0xff) as u8,
            (msgid >> 8 & 0xff) as u8,
            (msgid >> 16 & 0xff) as u8,
        ]);
        f.extend_from_slice(&payload[..len]);
        let mut crc = crc_accumulate(0xffff, &f[1..]);
        crc = crc_accumulate(crc, &[MavMessage::extra_crc(msgid)]);
        f.extend_from_slice(&crc.to_le_bytes());
        if let Some(s) = self.signer.as_mut() {
            s.sign(&mut f);
        }
        self.seq = self.seq.wrapping_add(1);
        f
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::common::*;

    fn hb() -> MavMessage {
        MavMessage::HEARTBEAT(HEARTBEAT_DATA { custom_mode: 5, mavlink_version: 3, ..Default::default() })
    }

    #[test]
    fn round_trip_and_resync() {
        let stats = LinkStats::default();
        let mut enc = Encoder::new(1, 1);
        let good = enc.encode(&hb());
        let mut bad = good.clone();
        let last = bad.len() - 1;
        bad[last] ^= 0x55;
        let mut data = vec![1, 2, 3];
        data.extend_from_slice(&bad);
        data.extend_from_slice(&good);
        data.extend_from_slice(&good[..5]);
        let mut out = Vec::new();
        FrameScanner::new().push_datagram(&data, &stats, &mut out);
        assert_eq!(out.len(), 1);
        assert_eq!(out[0].decode().ok(), Some(hb()));
        let s = stats.snapshot();
        assert_eq!(s.frames_ok, 1);
        assert!(s.crc_errors >= 1 && s.truncated >= 1, "{s:?}");
        assert!(s.garbage_bytes >= 3);
    }

    #[test]
    fn signed_frames_verify_through_the_scanner() {
        use super::super::signing::{Reject, Signer, Verifier};
        let key = [3u8; 32];
        let mut enc = Encoder::new(1, 191);
        enc.set_signer(Some(Signer::new(key, 0)));
        let mut out = Vec::new();
        FrameScanner::new().push_datagram(&enc.encode(&hb()), &LinkStats::default(), &mut out);
        let f = out.remove(0);
        assert_eq!(f.signature().map(<[u8]>::len), Some(13));
        let check = |v: &mut Verifier| v.check((f.sysid, f.compid), f.signed_part(), f.signature());
        assert_eq!(check(&mut Verifier::new(key, false)), Ok(()));
        assert_eq!(check(&mut Verifier::new([4u8; 32], false)), Err(Reject::BadSignature));
        assert_eq!(f.decode().ok(), Some(hb()), "the signature does not disturb the payload");
    }

    #[test]
    fn stream_keeps_partial_frames() {
        let stats = LinkStats::default();
        let mut enc = Encoder::new(1, 1);
        let good = enc.encode(&hb());
        let mut sc = FrameScanner::new();
        let mut out = Vec::new();
        sc.push_stream(&good[..4], &stats, &mut out);
        assert!(out.is_empty());
        sc.push_stream(&good[4..], &stats, &mut out);
        assert_eq!(out.len(), 1);
    }
}
