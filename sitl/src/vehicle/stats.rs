//! The vehicle's link counters: what the shared frame scanner (`auv_mavlink::frame`, which counts into
//! [`LinkStats`] through [`ScanCounters`]) finds on the wire, and what the vehicle itself refuses,
//! sends and forwards. One [`LinkStats`] is shared by all links of a vehicle (atomics: link tasks
//! update, tests read a [`StatsSnapshot`]).

use std::sync::atomic::{AtomicU64, Ordering};

use auv_mavlink::frame::{ScanCounters, ScanEvent};

/// Link-level counters; shared by all links of one vehicle (atomics: link tasks update, tests read).
#[derive(Debug, Default)]
pub struct LinkStats {
    /// CRC-valid frames of known message ids.
    pub frames_ok: AtomicU64,
    /// Frames the scanner passed with an id unknown to the dialect (CRC not checkable); the router
    /// forwards them only from known peers ([`LinkStats::unknown_dropped`]).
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
    /// Telemetry frames not forwarded to a ground link: past [`super::router::FORWARD_HZ`] of wall
    /// time for their (source, message id), per destination.
    pub forwards_capped: AtomicU64,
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
    /// Speed setpoints (SET_ATTITUDE_TARGET, MANUAL_CONTROL) refused because they did not come from a
    /// companion component of this vehicle's system.
    pub setpoints_refused: AtomicU64,
    /// Aiding velocities (ODOMETRY from the companion, `aiding.rs`) fused into the dead reckoning.
    pub aiding_fused: AtomicU64,
    /// Aiding velocities from the companion that were plausible but found the velocity DVL-aided.
    pub aiding_unused: AtomicU64,
    /// Aiding velocities from the companion rejected as implausible (NaN, covariance, frame, time,
    /// speed, innovation gate).
    pub aiding_rejected: AtomicU64,
    /// ODOMETRY refused as aiding because it did not come from this vehicle's companion (sysid =
    /// the vehicle's, compid 191).
    pub aiding_refused: AtomicU64,
    /// Datagrams from a new source address refused because the `udpin` link's peer table was full
    /// ([`super::peers::UDPIN_MAX_PEERS`]).
    pub udp_peers_refused: AtomicU64,
    /// TCP connections closed at once because the `tcpin` link already served
    /// [`super::peers::TCPIN_MAX_CLIENTS`] clients.
    pub tcp_clients_refused: AtomicU64,
    /// `udpin` peers forgotten after [`super::peers::UDPIN_PEER_TIMEOUT`] without a valid frame.
    pub udp_peers_expired: AtomicU64,
    /// Frames dropped (the oldest first) from an endpoint's full queue
    /// ([`super::peers::EP_QUEUE_FRAMES`]): a peer that does not keep up.
    pub queue_dropped: AtomicU64,
    /// Frames dropped (the oldest of that endpoint first) on their way to the vehicle core because
    /// their endpoint already had [`super::inbound::INBOUND_EP_FRAMES`] waiting (a peer sending faster
    /// than the core handles), or a memory port's inbox was full
    /// ([`super::memory::MEMORY_INBOX_FRAMES`]).
    pub inbound_dropped: AtomicU64,
    /// Frames of message ids unknown to the dialect dropped by the router: their source was not seen
    /// in a CRC-valid frame on the endpoint they came from (nothing vouches for their bytes).
    pub unknown_dropped: AtomicU64,
    /// Frames from a new (sysid, compid) not remembered because the route table was full
    /// (`MAX_ROUTES` in `router.rs`).
    pub routes_refused: AtomicU64,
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
    pub forwards_capped: u64,
    pub unsigned_rejected: u64,
    pub bad_signature: u64,
    pub replay_rejected: u64,
    pub statustext_dropped: u64,
    pub setpoints_refused: u64,
    pub aiding_fused: u64,
    pub aiding_unused: u64,
    pub aiding_rejected: u64,
    pub aiding_refused: u64,
    pub udp_peers_refused: u64,
    pub tcp_clients_refused: u64,
    pub udp_peers_expired: u64,
    pub queue_dropped: u64,
    pub inbound_dropped: u64,
    pub unknown_dropped: u64,
    pub routes_refused: u64,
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
            forwards_capped: g(&self.forwards_capped),
            unsigned_rejected: g(&self.unsigned_rejected),
            bad_signature: g(&self.bad_signature),
            replay_rejected: g(&self.replay_rejected),
            statustext_dropped: g(&self.statustext_dropped),
            setpoints_refused: g(&self.setpoints_refused),
            aiding_fused: g(&self.aiding_fused),
            aiding_unused: g(&self.aiding_unused),
            aiding_rejected: g(&self.aiding_rejected),
            aiding_refused: g(&self.aiding_refused),
            udp_peers_refused: g(&self.udp_peers_refused),
            tcp_clients_refused: g(&self.tcp_clients_refused),
            udp_peers_expired: g(&self.udp_peers_expired),
            queue_dropped: g(&self.queue_dropped),
            inbound_dropped: g(&self.inbound_dropped),
            unknown_dropped: g(&self.unknown_dropped),
            routes_refused: g(&self.routes_refused),
        }
    }
}

pub(crate) fn bump(a: &AtomicU64) {
    a.fetch_add(1, Ordering::Relaxed);
}

impl ScanCounters for LinkStats {
    fn count(&self, event: ScanEvent, n: u64) {
        let a = match event {
            ScanEvent::FrameOk => &self.frames_ok,
            ScanEvent::UnknownId => &self.unknown_ids,
            ScanEvent::CrcError => &self.crc_errors,
            ScanEvent::GarbageBytes => &self.garbage_bytes,
            ScanEvent::Truncated => &self.truncated,
            ScanEvent::BadFlags => &self.bad_flags,
        };
        a.fetch_add(n, Ordering::Relaxed);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use auv_mavlink::frame::{Encoder, FrameScanner};
    use mavlink::dialects::common::{HEARTBEAT_DATA, MavMessage};

    #[test]
    fn the_scanner_counts_into_link_stats() {
        let stats = LinkStats::default();
        let good = Encoder::new(1, 1).encode(&MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()));
        let mut data = vec![7, 7];
        data.extend_from_slice(&good);
        data.extend_from_slice(&good[..4]);
        let mut out = Vec::new();
        FrameScanner::new().push_datagram(&data, &stats, &mut out);
        let s = stats.snapshot();
        // 2 leading bytes, then the cut frame: its start is counted truncated, its 3 other bytes garbage
        assert_eq!((out.len(), s.frames_ok, s.garbage_bytes, s.truncated), (1, 1, 5, 1), "{s:?}");
    }
}
