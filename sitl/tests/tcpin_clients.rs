#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test
//! A `tcpin` link serves at most `TCPIN_MAX_CLIENTS` clients, over real TCP on loopback:
//! the connections beyond the cap are closed at once and counted, the clients in use keep getting
//! the vehicle's HEARTBEAT, and a client that disconnects frees its slot.

mod common;

use std::time::{Duration, Instant};

use auv_mavlink::frame::{FrameScanner, ScanStats};
use auv_sitl::vehicle::LinkSpec;
use auv_sitl::vehicle::peers::TCPIN_MAX_CLIENTS;
use common::*;
use tokio::io::AsyncReadExt;
use tokio::net::TcpStream;

/// Extra connections beyond the cap.
const EXTRA: usize = 5;

/// Reads `c` until a HEARTBEAT of the vehicle (1/1) arrives: true, or EOF / error / `within`: false.
async fn heartbeat_from_vehicle(c: &mut TcpStream, within: Duration) -> bool {
    let deadline = tokio::time::Instant::now() + within;
    let mut scanner = FrameScanner::new();
    let mut buf = vec![0u8; 4096];
    loop {
        let n = match tokio::time::timeout_at(deadline, c.read(&mut buf)).await {
            Ok(Ok(n)) if n > 0 => n,
            _ => return false,
        };
        let mut frames = Vec::new();
        scanner.push_stream(&buf[..n], &ScanStats::default(), &mut frames);
        if frames.iter().any(|f| (f.sysid, f.compid, f.msgid) == (1, 1, 0)) {
            return true;
        }
    }
}

/// Whether the vehicle closed `c`: EOF (or a reset) within `within`, before any byte.
async fn closed_at_once(c: &mut TcpStream, within: Duration) -> bool {
    let mut buf = [0u8; 64];
    matches!(tokio::time::timeout(within, c.read(&mut buf)).await, Ok(Ok(0)) | Ok(Err(_)))
}

#[tokio::test]
async fn connections_beyond_the_cap_are_closed_counted_and_slots_are_freed() {
    init_tracing();
    let gcs = Client::bind(255, 190).await;
    let mut cfg = config(&[&gcs]);
    cfg.links.push(LinkSpec::TcpIn("127.0.0.1:0".into()));
    let v = start(cfg).await;
    let addr = v.local_addr(1).expect("tcpin bound");

    // the cap's worth of clients, each admitted (greeted with a HEARTBEAT at once)
    let mut clients = Vec::new();
    for i in 0..TCPIN_MAX_CLIENTS {
        let mut c = TcpStream::connect(addr).await.expect("connect");
        assert!(heartbeat_from_vehicle(&mut c, WAIT).await, "client {i} admitted and greeted");
        clients.push(c);
    }
    // the next ones: accepted by the kernel, closed by the vehicle before it sends anything
    for i in 0..EXTRA {
        let mut c = TcpStream::connect(addr).await.expect("connect");
        assert!(closed_at_once(&mut c, WAIT).await, "connection {i} beyond the cap closed");
    }
    assert_eq!(v.stats().tcp_clients_refused, EXTRA as u64, "{:?}", v.stats());
    // a client in use is still served: what it was sent so far discarded, the next 1 Hz HEARTBEAT
    for i in [0, TCPIN_MAX_CLIENTS - 1] {
        let mut buf = vec![0u8; 65536];
        while clients[i].try_read(&mut buf).is_ok_and(|n| n > 0) {}
        assert!(heartbeat_from_vehicle(&mut clients[i], Duration::from_secs(3)).await, "client {i} still gets HEARTBEATs");
    }

    // two clients leave: their slots are free once the vehicle has seen them go
    clients.truncate(TCPIN_MAX_CLIENTS - 2);
    let t0 = Instant::now();
    let mut admitted = Vec::new();
    while admitted.len() < 2 {
        assert!(t0.elapsed() < WAIT, "freed slots taken within {WAIT:?}: {:?}", v.stats());
        let mut c = TcpStream::connect(addr).await.expect("connect");
        if heartbeat_from_vehicle(&mut c, Duration::from_secs(2)).await {
            admitted.push(c);
        }
    }
    // full again: the next one is closed
    let refused = v.stats().tcp_clients_refused;
    let mut c = TcpStream::connect(addr).await.expect("connect");
    assert!(closed_at_once(&mut c, WAIT).await, "full again");
    assert_eq!(v.stats().tcp_clients_refused, refused + 1);
    v.shutdown().await.expect("stops");
}
