//! MAVLink 2 message signing (<https://mavlink.io/en/guide/message_signing.html>) on raw frames: a
//! [`Signer`] for what a program sends (the vehicle's frames, and every frame of an
//! [`Encoder`](crate::frame::Encoder) with a signer set, e.g. a test ground station) and a [`Verifier`]
//! for what it receives (the vehicle's router; `auvspeed` verifies through rust-mavlink's connection).
//!
//! signature = link_id (1 byte) ‖ timestamp (48 bit LE, 10 µs units since 2015-01-01 00:00 UTC) ‖
//! first 6 bytes of SHA-256(key ‖ frame from magic byte to CRC ‖ link_id ‖ timestamp), the same
//! computation as `mavlink-core` 0.21 `signing.rs` (and pymavlink, ArduPilot). The timestamps are wall
//! time (never simulated time: peers compare them with their own clocks).
//!
//! This works on bytes and knows no frame type: the encoder signs through a [`Signer`], a receiver
//! hands [`Verifier::check`] the parts of a received [`Frame`](crate::frame::Frame)
//! ([`Frame::signed_part`](crate::frame::Frame::signed_part), [`Frame::signature`](crate::frame::Frame::signature)).
//! Key files: [`crate::signing_key`].

use std::collections::HashMap;
use std::time::{SystemTime, UNIX_EPOCH};

use sha2::{Digest, Sha256};

/// 2015-01-01 00:00:00 UTC in Unix seconds.
const EPOCH_2015_S: u64 = 1_420_070_400;
/// A new stream may be at most this much older than the newest timestamp seen (60 s in 10 µs units).
pub const NEW_STREAM_WINDOW: u64 = 60 * 100_000;

/// Now in signing units (10 µs since 2015-01-01); 0 if the clock is before that.
pub fn now_timestamp() -> u64 {
    let us = SystemTime::now().duration_since(UNIX_EPOCH).map(|d| d.as_micros() as u64).unwrap_or(0);
    us.saturating_sub(EPOCH_2015_S * 1_000_000) / 10
}

/// The 6-byte signature value of `signed_part` (magic byte to CRC) with this link id and timestamp.
pub fn signature_value(key: &[u8; 32], signed_part: &[u8], link_id: u8, timestamp: u64) -> [u8; 6] {
    let mut h = Sha256::new();
    h.update(key);
    h.update(signed_part);
    h.update([link_id]);
    h.update(&timestamp.to_le_bytes()[..6]);
    let d = h.finalize();
    let mut out = [0u8; 6];
    out.copy_from_slice(&d[..6]);
    out
}

/// Signs outgoing frames: timestamp = max(wall clock, last + 1), so strictly increasing.
#[derive(Clone)]
pub struct Signer {
    key: [u8; 32],
    link_id: u8,
    last: u64,
}

impl std::fmt::Debug for Signer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Signer").field("link_id", &self.link_id).field("last", &self.last).finish_non_exhaustive()
    }
}

impl Signer {
    pub fn new(key: [u8; 32], link_id: u8) -> Self {
        Self { key, link_id, last: 0 }
    }

    /// `frame`: a complete v2 frame (magic to CRC) whose incompat flags already have bit 0x01 set (it is
    /// covered by the CRC); appends the 13-byte signature.
    pub fn sign(&mut self, frame: &mut Vec<u8>) {
        let ts = now_timestamp().max(self.last + 1);
        self.last = ts;
        let value = signature_value(&self.key, frame, self.link_id, ts);
        frame.push(self.link_id);
        frame.extend_from_slice(&ts.to_le_bytes()[..6]);
        frame.extend_from_slice(&value);
    }
}

/// Why a received frame was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Reject {
    /// MAVLink 1, or MAVLink 2 without the signed flag (and `--allow-unsigned` not given).
    Unsigned,
    /// The signature value does not match the key.
    BadSignature,
    /// Timestamp not after the last one of its (link_id, sysid, compid) stream, or a new stream more than
    /// 60 s older than the newest timestamp seen.
    Replay,
}

impl Reject {
    pub fn as_str(self) -> &'static str {
        match self {
            Reject::Unsigned => "unsigned",
            Reject::BadSignature => "bad signature",
            Reject::Replay => "replayed signature",
        }
    }
}

/// Checks received frames against one key.
pub struct Verifier {
    key: [u8; 32],
    allow_unsigned: bool,
    streams: HashMap<(u8, u8, u8), u64>,
    newest: u64,
}

impl Verifier {
    pub fn new(key: [u8; 32], allow_unsigned: bool) -> Self {
        Self { key, allow_unsigned, streams: HashMap::new(), newest: 0 }
    }

    /// Accepts a frame from `src` = (sysid, compid) (updating the replay state) or says why not.
    /// `signed_part`: magic byte to CRC; `signature`: the 13 bytes after it, `None` if unsigned.
    /// `newest` also follows the own wall clock, as in mavlink-core and pymavlink.
    pub fn check(&mut self, src: (u8, u8), signed_part: &[u8], signature: Option<&[u8]>) -> Result<(), Reject> {
        let Some(sig) = signature else {
            return if self.allow_unsigned { Ok(()) } else { Err(Reject::Unsigned) };
        };
        let link_id = sig[0];
        let mut t = [0u8; 8];
        t[..6].copy_from_slice(&sig[1..7]);
        let ts = u64::from_le_bytes(t);
        // Signature first: a forged frame must not be able to poison the replay state.
        if signature_value(&self.key, signed_part, link_id, ts)[..] != sig[7..13] {
            return Err(Reject::BadSignature);
        }
        self.newest = self.newest.max(now_timestamp());
        let stream = (link_id, src.0, src.1);
        match self.streams.get(&stream) {
            Some(&last) if ts <= last => return Err(Reject::Replay),
            None if ts + NEW_STREAM_WINDOW < self.newest => return Err(Reject::Replay),
            _ => {}
        }
        self.streams.insert(stream, ts);
        self.newest = self.newest.max(ts);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A v2 frame header with the signed flag, a payload and a (dummy) CRC: what the signature covers.
    fn unsigned_v2(seq: u8) -> Vec<u8> {
        vec![0xFD, 2, 0x01, 0, seq, 1, 191, 0, 0, 0, 7, 8, 0x12, 0x34]
    }

    fn split(frame: &[u8]) -> (&[u8], Option<&[u8]>) {
        let (covered, sig) = frame.split_at(14);
        (covered, Some(sig))
    }

    #[test]
    fn sign_verify_replay() {
        let key = [3u8; 32];
        let mut signer = Signer::new(key, 0);
        let (mut a, mut b) = (unsigned_v2(0), unsigned_v2(1));
        signer.sign(&mut a);
        signer.sign(&mut b);
        assert_eq!(a.len(), 14 + 13);
        let src = (1, 191);
        let mut v = Verifier::new(key, false);
        let (ca, sa) = split(&a);
        assert_eq!(v.check(src, ca, sa), Ok(()));
        assert_eq!(v.check(src, ca, sa), Err(Reject::Replay));
        let (cb, sb) = split(&b);
        assert_eq!(v.check(src, cb, sb), Ok(()));
        assert_eq!(Verifier::new([4u8; 32], false).check(src, ca, sa), Err(Reject::BadSignature));
        // the replay state is per (link id, sysid, compid)
        assert_eq!(v.check((1, 192), ca, sa), Ok(()));
        let plain = unsigned_v2(2);
        assert_eq!(v.check(src, &plain, None), Err(Reject::Unsigned));
        assert_eq!(Verifier::new(key, true).check(src, &plain, None), Ok(()));
    }

    #[test]
    fn timestamps_strictly_increase() {
        let mut signer = Signer::new([1u8; 32], 5);
        let ts = |f: &[u8]| {
            let mut t = [0u8; 8];
            t[..6].copy_from_slice(&f[15..21]);
            u64::from_le_bytes(t)
        };
        let frames: Vec<Vec<u8>> = (0..3)
            .map(|i| {
                let mut f = unsigned_v2(i);
                signer.sign(&mut f);
                f
            })
            .collect();
        assert!(frames.iter().all(|f| f[14] == 5), "link id");
        assert!(ts(&frames[0]) < ts(&frames[1]) && ts(&frames[1]) < ts(&frames[2]));
    }
}
