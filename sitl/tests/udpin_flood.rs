#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test
//! A `udpin` link under a flood of source ports, over real UDP on loopback: one HEARTBEAT from each
//! of 10 000 short-lived sockets. Were every source a permanent endpoint with an unbounded queue,
//! the vehicle's memory would grow with the ports and the simulation slow down; so its peer table
//! is capped, silent peers expire, queues are bounded; the vehicle runs in this process, so its RSS
//! is ours (`/proc/self/status`). One test in this binary, so no other test's memory is counted.
//!
//! The speed is judged against itself: the real-time factor during the flood must be at least half
//! the one measured in the same run just before it (on a loaded machine both are lower; before the
//! bounds the flood took it from 20× to 6.7×, a third).

mod common;

use std::time::{Duration, Instant};

use auv_mavlink::frame::{Encoder, FrameScanner, ScanStats};
use auv_sitl::vehicle::peers::UDPIN_MAX_PEERS;
use auv_sitl::vehicle::{LinkSpec, Pace};
use common::*;
use mavlink::dialects::common::*;

const SPEEDUP: f64 = 20.0;
const SOURCES: usize = 10_000;

/// The real-time factor over `samples` (wall instant, ATTITUDE.time_boot_ms) and the wall seconds
/// they span.
fn real_time_factor(samples: &[(Instant, u32)]) -> (f64, f64) {
    let (first, last) = (samples.first().copied().expect("telemetry"), samples.last().copied().expect("telemetry"));
    let wall = last.0.duration_since(first.0).as_secs_f64();
    (f64::from(last.1 - first.1) * 1e-3 / wall, wall)
}

fn heartbeat(sysid: u8) -> Vec<u8> {
    Encoder::new(sysid, 190).encode(&MavMessage::HEARTBEAT(HEARTBEAT_DATA { mavlink_version: 3, ..Default::default() }))
}

/// Whether a fresh socket that sends a HEARTBEAT to `udpin` is greeted with the vehicle's (i.e. admitted).
fn admitted(udpin: std::net::SocketAddr) -> bool {
    let s = std::net::UdpSocket::bind("127.0.0.1:0").expect("bind");
    s.set_read_timeout(Some(Duration::from_millis(300))).expect("timeout");
    s.send_to(&heartbeat(201), udpin).expect("send");
    let mut buf = [0u8; 2048];
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_millis(600) {
        let Ok(n) = s.recv(&mut buf) else { return false };
        let mut frames = Vec::new();
        FrameScanner::new().push_datagram(&buf[..n], &ScanStats::default(), &mut frames);
        if frames.iter().any(|f| f.sysid == 1 && f.msgid == 0) {
            return true;
        }
    }
    false
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ten_thousand_source_ports_neither_grow_the_vehicle_nor_slow_it() {
    init_tracing();
    let mut gcs = Client::bind(255, 190).await;
    let mut cfg = config(&[&gcs]);
    cfg.links.push(LinkSpec::UdpIn("127.0.0.1:0".into()));
    cfg.pace = Pace::RealTime(SPEEDUP);
    cfg.udp_peer_timeout = Duration::from_secs(2);
    let v = start(cfg).await;
    gcs.connect().await;
    let udpin = v.local_addr(1).expect("udpin bound");
    let attitude_ms = |m: &MavMessage| if let MavMessage::ATTITUDE(a) = m { Some(a.time_boot_ms) } else { None };
    // warm up (allocator, runtime threads) before the baseline
    for _ in 0..20 {
        gcs.wait_msg(WAIT, attitude_ms).await.expect("ATTITUDE");
    }
    // the baseline: the real-time factor over 2 s of wall time without the flood
    let mut before: Vec<(Instant, u32)> = Vec::new();
    let t = Instant::now();
    while t.elapsed() < Duration::from_secs(2) {
        let ms = gcs.wait_msg(WAIT, attitude_ms).await.expect("ATTITUDE");
        before.push((Instant::now(), ms));
    }
    let (baseline, _) = real_time_factor(&before);
    let rss0 = vm_rss_kb();

    let flood = tokio::task::spawn_blocking(move || {
        let hb = heartbeat(200);
        for i in 0..SOURCES {
            // a new socket (a new source port) per heartbeat, closed at once
            let s = std::net::UdpSocket::bind("127.0.0.1:0").expect("bind");
            let _ = s.send_to(&hb, udpin);
            if i % 20 == 19 {
                // not faster than the vehicle's socket buffer takes them: the test is about the
                // vehicle's tables, not about the kernel dropping datagrams
                std::thread::sleep(Duration::from_millis(1));
            }
        }
    });
    // simulated time (ATTITUDE.time_boot_ms) against wall time while the flood runs and 2 s after
    let mut samples: Vec<(Instant, u32)> = Vec::new();
    let t0 = Instant::now();
    let mut flood_done: Option<Instant> = None;
    while flood_done.is_none_or(|d| d.elapsed() < Duration::from_secs(2)) {
        if let Some(ms) = gcs.wait_msg(Duration::from_secs(1), attitude_ms).await {
            samples.push((Instant::now(), ms));
        }
        if flood_done.is_none() && flood.is_finished() {
            flood_done = Some(Instant::now());
        }
        assert!(t0.elapsed() < Duration::from_secs(120), "the flood did not end");
    }
    flood.await.expect("flood");
    let rss1 = vm_rss_kb();
    let s = v.stats();

    let (factor, wall) = real_time_factor(&samples);
    eprintln!(
        "flood of {SOURCES} source ports: {:.1} s; RSS {rss0} kB -> {rss1} kB; real-time factor {factor:.1}, {baseline:.1} just before (asked {SPEEDUP}); {s:?}",
        flood_done.map_or(0.0, |d| d.duration_since(t0).as_secs_f64())
    );
    assert!(wall > 1.0, "telemetry over more than a wall second: {samples:?}");
    assert!(baseline > 1.0, "the baseline is a speed-up at all: {baseline:.1}");
    assert!(
        factor >= 0.5 * baseline,
        "the simulation kept (half) its speed: {factor:.1} during the flood, {baseline:.1} just before (asked {SPEEDUP})"
    );
    // before: a permanent endpoint per source, growing ~18 MB/s per 1 000 peers at this speed-up
    assert!(rss1.saturating_sub(rss0) < 16 * 1024, "RSS {rss0} kB -> {rss1} kB");
    assert!(s.udp_peers_refused >= 1000, "new sources beyond {UDPIN_MAX_PEERS} refused: {s:?}");
    assert!(s.udp_peers_expired >= 1, "silent peers expire: {s:?}");

    // once the flood's peers have timed out (2 s here), a newcomer is admitted and greeted
    let t1 = Instant::now();
    let mut ok = false;
    while !ok && t1.elapsed() < Duration::from_secs(10) {
        ok = admitted(udpin);
    }
    assert!(ok, "a new peer admitted after the flood's peers expired: {:?}", v.stats());
    v.shutdown().await.expect("stops");
}
