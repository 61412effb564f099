//! Frames out of the vehicle: each message is encoded once (signed when a key is set), logged once in
//! the tlog, and the same bytes go to every endpoint it is for. STATUSTEXT is cut into 50-byte chunks
//! (MAVLink 2 `id` / `chunk_seq`) and passes each link's wall-time rate limit and queue ([`TextLimiter`]).
//!
//! **Corking** (lockstep): while a tick's telemetry is emitted, the frames for the task endpoints of
//! the companion links are gathered per endpoint and handed to the link as one write, so over UDP
//! a tick is one datagram of a few frames (as ArduPilot packs its UDP output), lost or delivered
//! whole. Each frame is still a complete MAVLink frame: any parser reads them back to back. Without
//! it, a tick at 30 % loss reached the companion whole (ATTITUDE, LOCAL_POSITION_NED,
//! SERVO_OUTPUT_RAW) only 0.7³ of the time.

use std::collections::{BTreeMap, BTreeSet};
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Instant;

use mavlink::dialects::common::{MavMessage, MavSeverity, STATUSTEXT_DATA};
use mavlink::types::CharArray;

use super::core::Core;
use super::link::{EndpointId, EpTx};
use super::router::Ep;
use super::statustext::{Out, TextLimiter};

/// STATUSTEXT.text capacity [bytes].
const TEXT_LEN: usize = 50;

/// The largest write a cork gathers (bytes): below any loopback or Ethernet MTU.
const CORK_MAX: usize = 1200;

/// Frames gathered per endpoint while corked (module docs).
#[derive(Default)]
pub(super) struct Cork {
    /// The links whose task endpoints are corked; empty: not corked.
    links: Vec<usize>,
    bufs: BTreeMap<EndpointId, Vec<u8>>,
}

/// STATUSTEXT state: the rate limit of each link and the id of the last chunked text.
#[derive(Default)]
pub(super) struct TextOut {
    /// Per link (index of `VehicleConfig::links`).
    limits: BTreeMap<usize, TextLimiter>,
    chunked_id: u16,
}

/// The first 50 characters: what a text of ours may be when it names untrusted input.
pub(super) fn clip(text: &str) -> String {
    text.chars().take(TEXT_LEN).collect()
}

/// STATUSTEXT of `text`: one message if it fits (id 0), else chunks of 50 bytes sharing `id`.
fn statustext_chunks(sev: MavSeverity, text: &str, id: impl FnOnce() -> u16) -> Vec<STATUSTEXT_DATA> {
    let bytes = text.as_bytes();
    if bytes.len() <= TEXT_LEN {
        return vec![STATUSTEXT_DATA { severity: sev, text: CharArray::from(text), id: 0, chunk_seq: 0 }];
    }
    let id = id();
    bytes
        .chunks(TEXT_LEN)
        .enumerate()
        .map(|(i, chunk)| {
            let mut data = [0u8; TEXT_LEN];
            data[..chunk.len()].copy_from_slice(chunk);
            STATUSTEXT_DATA { severity: sev, text: CharArray::new(data), id, chunk_seq: i as u8 }
        })
        .collect()
}

impl Core {
    /// `bytes` to the endpoints `to` selects (in endpoint order).
    fn deliver(&mut self, bytes: &[u8], to: impl Fn(EndpointId, &Ep) -> bool) {
        let mut shared = None;
        for (id, e) in self.router.eps.iter_mut() {
            if to(*id, e) {
                if matches!(e.tx, EpTx::Task(_)) && self.cork.links.contains(&e.link) {
                    let buf = self.cork.bufs.entry(*id).or_default();
                    if buf.len() + bytes.len() > CORK_MAX {
                        e.tx.send(buf, &mut None);
                        buf.clear();
                    }
                    buf.extend_from_slice(bytes);
                } else {
                    e.tx.send(bytes, &mut shared);
                }
            }
        }
    }

    /// From now until [`Self::uncork`], frames to the task endpoints of `links` are gathered.
    pub(super) fn cork(&mut self, links: Vec<usize>) {
        self.cork.links = links;
    }

    /// Each corked endpoint's gathered frames as one write.
    pub(super) fn uncork(&mut self) {
        self.cork.links.clear();
        for (id, buf) in std::mem::take(&mut self.cork.bufs) {
            if let Some(e) = self.router.eps.get_mut(&id)
                && !buf.is_empty()
            {
                e.tx.send(&buf, &mut None);
            }
        }
    }

    /// Outgoing frames go to the tlog without a link number.
    pub(super) fn log_out(&mut self, bytes: &[u8]) {
        let t = self.now_us();
        if let Some(tl) = self.tlog.as_mut() {
            tl.record(t, None, bytes);
        }
    }

    /// `msg` encoded into the core's reusable frame buffer, logged, then to the endpoints `to` selects.
    fn encode_and_deliver(&mut self, msg: &MavMessage, to: impl Fn(EndpointId, &Ep) -> bool) {
        let mut buf = std::mem::take(&mut self.out_buf);
        self.enc.encode_into(msg, &mut buf);
        self.log_out(&buf);
        self.deliver(&buf, to);
        self.out_buf = buf;
    }

    pub(super) fn broadcast(&mut self, msg: &MavMessage) {
        self.encode_and_deliver(msg, |_, _| true);
    }

    pub(super) fn reply(&mut self, ep: EndpointId, msg: &MavMessage) {
        self.encode_and_deliver(msg, |id, _| id == ep);
    }

    pub(super) fn reply_bytes(&mut self, ep: EndpointId, bytes: Vec<u8>) {
        self.log_out(&bytes);
        self.deliver(&bytes, |id, _| id == ep);
    }

    /// From the DVL's component (compid 158, `dvl_out.rs`) to every endpoint of `links`, logged once.
    pub(super) fn send_dvl_to_links(&mut self, links: &[usize], msg: &MavMessage) {
        let mut buf = std::mem::take(&mut self.out_buf);
        self.dvl_enc.encode_into(msg, &mut buf);
        self.log_out(&buf);
        self.deliver(&buf, |_, e| links.contains(&e.link));
        self.out_buf = buf;
    }

    /// To every endpoint of the links in `links`, logged once.
    pub(super) fn send_to_links(&mut self, links: &[usize], msg: &MavMessage) {
        self.encode_and_deliver(msg, |_, e| links.contains(&e.link));
    }

    /// A STATUSTEXT to every link, through each link's wall-time rate limit ([`TextLimiter`]): sent
    /// now, or queued for [`Self::flush_texts`].
    pub(super) fn statustext(&mut self, sev: MavSeverity, text: &str) {
        let frames = self.statustext_frames(sev, text);
        // logged once, when said (the same bytes go to every link, each when its bucket allows)
        for f in &frames {
            self.log_out(f);
        }
        let links: BTreeSet<usize> = self.router.eps.values().map(|e| e.link).collect();
        for link in links {
            let dropped = self.texts.limits.entry(link).or_default().push(sev as u8, frames.clone());
            self.stats.statustext_dropped.fetch_add(dropped, Ordering::Relaxed);
        }
        self.flush_texts();
    }

    /// Sends what each link's STATUSTEXT bucket lets out now (also on every housekeeping pass).
    pub(super) fn flush_texts(&mut self) {
        // every control period: no clock read, no allocation while nothing is queued
        if self.texts.limits.values().all(TextLimiter::is_idle) {
            return;
        }
        let now = Instant::now();
        let links: Vec<usize> = self.texts.limits.iter().filter(|(_, l)| !l.is_idle()).map(|(k, _)| *k).collect();
        for link in links {
            while let Some(Out::Send { dropped, text }) = self.texts.limits.get_mut(&link).and_then(|l| l.pop(now)) {
                if dropped > 0 {
                    let note =
                        self.statustext_frames(MavSeverity::MAV_SEVERITY_INFO, &format!("{dropped} STATUSTEXT dropped (rate limit)"));
                    for f in &note {
                        self.log_out(f);
                    }
                    self.send_frames_to_link(link, &note);
                }
                self.send_frames_to_link(link, &text);
            }
        }
    }

    fn statustext_frames(&mut self, sev: MavSeverity, text: &str) -> Vec<Arc<Vec<u8>>> {
        let texts = &mut self.texts;
        let chunks = statustext_chunks(sev, text, || {
            texts.chunked_id = texts.chunked_id.wrapping_add(1).max(1);
            texts.chunked_id
        });
        chunks.into_iter().map(|d| Arc::new(self.enc.encode(&MavMessage::STATUSTEXT(d)))).collect()
    }

    fn send_frames_to_link(&mut self, link: usize, frames: &[Arc<Vec<u8>>]) {
        for e in self.router.eps.values_mut().filter(|e| e.link == link) {
            for f in frames {
                let mut shared = Some(f.clone());
                e.tx.send(f, &mut shared);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn short_text_is_one_message_long_text_shares_one_chunk_id() {
        let sev = MavSeverity::MAV_SEVERITY_WARNING;
        let one = statustext_chunks(sev, "Mission complete", || panic!("no id for a short text"));
        assert_eq!(one.len(), 1);
        assert_eq!((one[0].id, one[0].chunk_seq, one[0].text.to_str().ok()), (0, 0, Some("Mission complete")));
        let text: String = (0..120).map(|i| char::from(b'a' + (i % 26) as u8)).collect();
        let chunks = statustext_chunks(sev, &text, || 7);
        assert_eq!(chunks.len(), 3);
        assert!(chunks.iter().enumerate().all(|(i, c)| c.id == 7 && usize::from(c.chunk_seq) == i && c.severity == sev));
        let joined: String = chunks.iter().map(|c| c.text.to_str().unwrap_or_default()).collect();
        assert_eq!(joined, text);
    }

    #[test]
    fn clip_counts_characters_not_bytes() {
        let s = "µ".repeat(60);
        assert_eq!(clip(&s).chars().count(), 50);
        assert_eq!(clip("short"), "short");
    }

    #[test]
    fn chunk_ids_are_never_zero() {
        let mut core = Core::for_tests(0);
        core.texts.chunked_id = u16::MAX;
        let frames = core.statustext_frames(MavSeverity::MAV_SEVERITY_INFO, &"x".repeat(60));
        assert_eq!(frames.len(), 2);
        assert_eq!(core.texts.chunked_id, 1, "wraps past 0: id 0 means not chunked");
    }
}
