#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test
//! The channel from the links to the vehicle core under a flood, over real UDP on
//! loopback: one peer on a `udpin` link sends datagrams packed with PARAM_REQUEST_LIST frames for the
//! vehicle, each of which costs the core a PARAM_VALUE per parameter, far more frames than the core
//! can handle. Unbounded, the channel would queue the flood without limit, and a ground station's
//! request would wait behind all of it; so each endpoint has a bounded share served round robin.
//! The vehicle runs in this process, so its RSS is ours (`/proc/self/status`). One test in this
//! binary, so no other test's memory is counted.

mod common;

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use auv_mavlink::frame::Encoder;
use auv_sitl::vehicle::LinkSpec;
use common::*;
use mavlink::dialects::common::*;

/// How long the flood lasts (wall time).
const FLOOD: Duration = Duration::from_secs(4);

/// One datagram of PARAM_REQUEST_LIST frames to the vehicle (1, 1), as many as fit.
fn flood_datagram() -> Vec<u8> {
    let mut enc = Encoder::new(200, 190);
    let req = MavMessage::PARAM_REQUEST_LIST(PARAM_REQUEST_LIST_DATA { target_system: 1, target_component: 1 });
    let mut d = Vec::new();
    loop {
        let f = enc.encode(&req);
        if d.len() + f.len() > 65_000 {
            return d;
        }
        d.extend_from_slice(&f);
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_flood_on_one_link_neither_grows_the_core_nor_starves_another_link() {
    init_tracing();
    let mut gcs = Client::bind(255, 190).await;
    let mut cfg = config(&[&gcs]);
    cfg.links.push(LinkSpec::UdpIn("127.0.0.1:0".into()));
    let v = start(cfg).await;
    gcs.connect().await;
    let udpin = v.local_addr(1).expect("udpin bound");
    let attitude_ms = |m: &MavMessage| if let MavMessage::ATTITUDE(a) = m { Some(a.time_boot_ms) } else { None };
    for _ in 0..10 {
        gcs.wait_msg(WAIT, attitude_ms).await.expect("ATTITUDE");
    }
    let rss0 = vm_rss_kb();

    let stop = Arc::new(AtomicBool::new(false));
    let flooding = stop.clone();
    let flood = tokio::task::spawn_blocking(move || {
        let d = flood_datagram();
        let s = std::net::UdpSocket::bind("127.0.0.1:0").expect("bind");
        let mut sent = 0u64;
        while !flooding.load(Ordering::Relaxed) {
            if s.send_to(&d, udpin).is_ok() {
                sent += 1;
            }
        }
        sent
    });

    // the ground station on the other link, during the flood: its requests are answered and its
    // telemetry goes on
    let t0 = Instant::now();
    let mut answered = 0;
    let mut times = Vec::new();
    while t0.elapsed() < FLOOD {
        let read = MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
            param_index: 0,
            target_system: 1,
            target_component: 1,
            param_id: [0u8; 16].into(),
        });
        gcs.send(&read).await;
        let got = gcs.wait_msg(WAIT, |m| matches!(m, MavMessage::PARAM_VALUE(p) if p.param_index == 0).then_some(())).await;
        assert!(got.is_some(), "PARAM_REQUEST_READ {answered} answered during the flood: {:?}", v.stats());
        answered += 1;
        times.push(gcs.wait_msg(WAIT, attitude_ms).await.expect("ATTITUDE during the flood"));
    }
    let rss1 = vm_rss_kb();
    stop.store(true, Ordering::Relaxed);
    let datagrams = flood.await.expect("flood");
    let s = v.stats();
    eprintln!(
        "flood of {datagrams} datagrams ({} frames scanned): RSS {rss0} kB -> {rss1} kB; {answered} requests of the ground station answered; ATTITUDE {:?} ms; {s:?}",
        s.frames_ok,
        (times.first(), times.last())
    );
    assert!(s.inbound_dropped > 10_000, "the flood outran the core and lost its own frames: {s:?}");
    assert!(answered >= 4, "the ground station was served all along ({answered} requests)");
    assert!(times.windows(2).all(|w| w[0] < w[1]) && times.len() >= 4, "the simulation went on: {times:?}");
    // before: every frame of the flood queued for the core, hundreds of MB within seconds
    assert!(rss1.saturating_sub(rss0) < 16 * 1024, "RSS {rss0} kB -> {rss1} kB");
    v.shutdown().await.expect("stops");
}
