#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test
//! Frames of unknown message ids from unknown sources, over real UDP on
//! loopback: 600 000 frames with random ids the dialect does not know, from random (sysid, compid),
//! sent into a ground-station link. The router used to forward every one of them to every other
//! endpoint (no CRC can be checked for an unknown id) and to remember each source for good (+7.3 MB
//! for 64 000 sources). The vehicle runs in this process, so its RSS is ours (`/proc/self/status`);
//! one test in this binary, so no other test's memory is counted.

mod common;

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use auv_mavlink::frame::Encoder;
use common::*;

const FRAMES: u32 = 600_000;
const PER_DATAGRAM: u32 = 30;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn random_unknown_ids_are_not_amplified_and_teach_no_routes() {
    init_tracing();
    let mut gcs = Client::bind(255, 190).await;
    let mut comp = Client::bind(1, 191).await;
    let v = start(config(&[&gcs, &comp])).await;
    gcs.connect().await;
    comp.connect().await;
    let vehicle_gcs_port = v.local_addr(0).expect("link 0 bound");
    // warm up, then the baseline
    for _ in 0..5 {
        gcs.wait_msg(WAIT, |m| matches!(m, mavlink::dialects::common::MavMessage::ATTITUDE(_)).then_some(())).await;
    }
    let rss0 = vm_rss_kb();

    // the companion counts the unknown-id frames that reach it, while the flood runs
    let reached = Arc::new(AtomicU64::new(0));
    let counter = reached.clone();
    let listen = tokio::spawn(async move {
        comp.wait_for(Duration::from_secs(30), |f, _| {
            // (not counting 255/190: the GCS's own, and ~1 in 32 768 random frames claiming it)
            if !f.known && f.sysid != 255 {
                counter.fetch_add(1, Ordering::Relaxed);
            }
            // stop once the flood's end marker arrives (an unknown id from the known GCS)
            (f.sysid == 255 && f.msgid == 0xEE_EEEE).then_some(())
        })
        .await
    });
    let flood = tokio::task::spawn_blocking(move || {
        let s = std::net::UdpSocket::bind("127.0.0.1:0").expect("bind");
        let mut x = 0x9E37_79B9_7F4A_7C15_u64;
        let mut datagram = Vec::new();
        for i in 0..FRAMES / PER_DATAGRAM {
            datagram.clear();
            for _ in 0..PER_DATAGRAM {
                x ^= x << 13;
                x ^= x >> 7;
                x ^= x << 17;
                // ids above 2^20: none is in the common dialect
                let id = 0x10_0000 | (x >> 40) as u32 & 0xF_FFFF;
                let mut enc = Encoder::new((x >> 8) as u8 | 2, (x >> 16) as u8);
                datagram.extend_from_slice(&enc.encode_payload(id, &x.to_le_bytes()));
            }
            let _ = s.send_to(&datagram, vehicle_gcs_port);
            if i % 20 == 19 {
                std::thread::sleep(Duration::from_millis(1));
            }
        }
    });
    flood.await.expect("flood");
    let t0 = Instant::now();
    // the end marker: an unknown id from the GCS itself (known on its endpoint) is still forwarded
    let marker = gcs.enc.encode_payload(0xEE_EEEE, &[1, 2, 3]);
    let mut marked = None;
    while marked.is_none() && t0.elapsed() < Duration::from_secs(10) {
        gcs.send_bytes(&marker).await;
        tokio::time::sleep(Duration::from_millis(200)).await;
        if listen.is_finished() {
            marked = Some(());
        }
    }
    let got_marker = listen.await.expect("listener");
    let rss1 = vm_rss_kb();
    let s = v.stats();
    let reached = reached.load(Ordering::Relaxed);
    eprintln!("{FRAMES} random unknown-id frames: {reached} reached the companion; RSS {rss0} kB -> {rss1} kB; {s:?}");
    assert_eq!(got_marker, Some(()), "an unknown id from a known peer is forwarded");
    assert!(s.unknown_ids >= u64::from(FRAMES) / 2, "most of the flood reached the vehicle: {s:?}");
    // all dropped but the markers and the ~1 in 32 768 that happen to claim the GCS's own 255/190
    // (a source known on that endpoint: forwarded, as a spoofed known source always would be): by
    // the router, or before it when the flood outruns the core (the endpoint's bounded share of the
    // inbound channel keeps its newest frames)
    assert!(s.unknown_dropped + s.inbound_dropped + 100 >= s.unknown_ids, "dropped: {s:?}");
    assert!(reached < 100, "{reached} random frames amplified to the companion");
    // before: every source remembered (64 000 of them, +7.3 MB) and every frame forwarded
    assert!(rss1.saturating_sub(rss0) < 2 * 1024, "RSS {rss0} kB -> {rss1} kB");
    v.shutdown().await.expect("stops");
}
