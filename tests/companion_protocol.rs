#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test
//! Link-level and start-up checks that need no vehicle:
//! - MAVLink 2 signing between two [`auvspeed::link::Link`]s on loopback UDP: the same key passes
//!   both ways (frames carry the signed flag), a wrong key is refused;
//! - a bad `.parm` stops the start with an error naming the file and line;
//! - `--observer ts` without a designed gains file is refused with the regeneration hint.

use std::path::PathBuf;
use std::time::Duration;

use auvspeed::companion::{self, CompanionConfig, CompanionError, EstimatorError, ObserverKind};
use auvspeed::link::{ConnectUrl, Inbound, Link};
use auvspeed::observer::gains::GainsError;
use mavlink::dialects::common::MavMessage;
use tokio::sync::mpsc;

fn free_udp_port() -> u16 {
    std::net::UdpSocket::bind("127.0.0.1:0").and_then(|s| s.local_addr()).map(|a| a.port()).expect("free port")
}

async fn next_frame(rx: &mut mpsc::Receiver<Inbound>, within: Duration) -> Option<(u32, u8, MavMessage)> {
    let end = tokio::time::Instant::now() + within;
    loop {
        match tokio::time::timeout_at(end, rx.recv()).await {
            Ok(Some(Inbound::Frame { header, msg })) => return Some((header.system_id, header.component_id, msg)),
            Ok(Some(_)) => continue,
            _ => return None,
        }
    }
}

#[tokio::test]
async fn signed_links_accept_the_right_key_and_refuse_a_wrong_one() {
    let key = [0x5au8; 32];
    let port = free_udp_port();
    let (vtx, mut vrx) = mpsc::channel(64);
    let url_in: ConnectUrl = format!("udpin:127.0.0.1:{port}").parse().expect("url");
    let mut vehicle = Link::open(&url_in, 1, 1, Some(key), None, vtx).await.expect("vehicle link");
    let dir = std::env::temp_dir().join(format!("auvspeed-sign-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let tlog_path = dir.join("c.tlog");
    let tlog = auvspeed::link::create_tlog(&tlog_path, auv_mavlink::tlog::DEFAULT_MAX_BYTES).expect("tlog");
    let (ctx, mut crx) = mpsc::channel(64);
    let url_out: ConnectUrl = format!("udpout:127.0.0.1:{port}").parse().expect("url");
    let mut comp = Link::open(&url_out, 1, 191, Some(key), Some(tlog.clone()), ctx).await.expect("companion link");

    comp.send(&companion::core::heartbeat()).await.expect("send");
    let (s, c, m) = next_frame(&mut vrx, Duration::from_secs(2)).await.expect("signed heartbeat accepted");
    assert_eq!((s, c), (1, 191));
    assert!(matches!(m, MavMessage::HEARTBEAT(_)));
    vehicle.send(&companion::core::heartbeat()).await.expect("send back");
    let (s, c, _) = next_frame(&mut crx, Duration::from_secs(2)).await.expect("signed reply accepted");
    assert_eq!((s, c), (1, 1));
    if let Ok(mut w) = tlog.lock() {
        w.flush().expect("flush");
    }
    let recs = auv_mavlink::read_tlog(&std::fs::read(&tlog_path).expect("tlog"));
    assert!(!recs.is_empty() && recs.iter().all(|r| r.frame[0] == 0xFD && r.frame[2] & 1 == 1), "MAVLink 2, signed flag set");

    // a companion with another key is not heard
    let (xtx, _xrx) = mpsc::channel(64);
    let mut wrong = Link::open(&url_out, 1, 192, Some([0x33u8; 32]), None, xtx).await.expect("wrong-key link");
    wrong.send(&companion::core::heartbeat()).await.expect("send");
    assert!(next_frame(&mut vrx, Duration::from_millis(500)).await.is_none(), "a frame signed with another key must be refused");
    let _ = std::fs::remove_dir_all(&dir);
}

fn cfg() -> CompanionConfig {
    let mut c = CompanionConfig::new("udpout:127.0.0.1:9".parse().expect("url"));
    c.vehicle = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("params/vehicles/nps_auv.toml");
    c
}

#[tokio::test]
async fn bad_parm_files_stop_the_start_naming_the_line() {
    let dir = std::env::temp_dir().join(format!("auvspeed-parm-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    for (text, line, what) in [
        ("# ok\nSPD_CRUISE 2.1\nSPD_NOPE 1\n", 3, "unknown parameter SPD_NOPE"),
        ("SPD_CRUISE 2.1\n\nSPD_U_MAX 9.5 # too fast\n", 3, "SPD_U_MAX = 9.5 is outside"),
        ("SPD_KP\n", 1, "expected NAME VALUE"),
    ] {
        let p = dir.join("bad.parm");
        std::fs::write(&p, text).expect("write");
        let mut c = cfg();
        c.params = Some(p.clone());
        let e = companion::spawn(c).await.err().expect("refused");
        let msg = e.to_string();
        assert!(matches!(e, CompanionError::Params(_)), "{msg}");
        assert!(msg.contains(&format!("bad.parm:{line}:")) && msg.contains(what), "{msg}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[tokio::test]
async fn ts_observer_without_designed_gains_is_refused_with_the_regeneration_hint() {
    let mut c = cfg();
    c.observer = ObserverKind::Ts;
    c.gains = PathBuf::from("/nonexistent/observer_gains.toml");
    let e = companion::spawn(c).await.err().expect("refused");
    let msg = e.to_string();
    assert!(matches!(e, CompanionError::Observer(EstimatorError::Gains(GainsError::Io { .. }))), "{msg}");
    assert!(msg.contains("regenerate"), "{msg}");
    // the typed chain down to the I/O error
    let io = std::error::Error::source(&e).and_then(std::error::Error::source).and_then(std::error::Error::source);
    assert!(io.is_some_and(|s| s.is::<std::io::Error>()), "{msg}");
}

#[tokio::test]
async fn udpout_hears_only_the_address_it_connected_to() {
    use auvspeed::link::FrameWriter;
    // the vehicle's end and a rogue on the same host, both real sockets
    let vehicle = tokio::net::UdpSocket::bind("127.0.0.1:0").await.expect("vehicle socket");
    let rogue = tokio::net::UdpSocket::bind("127.0.0.1:0").await.expect("rogue socket");
    let url: ConnectUrl = format!("udpout:{}", vehicle.local_addr().unwrap()).parse().expect("url");
    let (tx, mut rx) = mpsc::channel(64);
    let mut comp = Link::open(&url, 1, 191, None, None, tx).await.expect("companion link");
    comp.send(&companion::core::heartbeat()).await.expect("send");
    let mut buf = [0u8; 512];
    let (_, companion_addr) = tokio::time::timeout(Duration::from_secs(2), vehicle.recv_from(&mut buf)).await.expect("heartbeat").unwrap();
    // both claim to be the autopilot 1/1; the rogue's frame carries a different message
    let mut as_vehicle = FrameWriter::new(1, 1, None);
    let mut as_rogue = FrameWriter::new(1, 1, None);
    let spoof = MavMessage::ATTITUDE(mavlink::dialects::common::ATTITUDE_DATA { time_boot_ms: 4_000_000_000, ..Default::default() });
    for _ in 0..3 {
        rogue.send_to(as_rogue.frame(&spoof).raw_bytes(), companion_addr).await.expect("rogue send");
    }
    vehicle.send_to(as_vehicle.frame(&companion::core::heartbeat()).raw_bytes(), companion_addr).await.expect("vehicle send");
    let (s, c, m) = next_frame(&mut rx, Duration::from_secs(2)).await.expect("the vehicle's frame");
    assert_eq!((s, c), (1, 1));
    assert!(matches!(m, MavMessage::HEARTBEAT(_)), "the rogue's ATTITUDE got through: {m:?}");
    assert!(next_frame(&mut rx, Duration::from_millis(300)).await.is_none(), "nothing else arrives");
}

#[tokio::test]
async fn udpin_hears_only_the_first_sender() {
    use auvspeed::link::FrameWriter;
    let port = free_udp_port();
    let url: ConnectUrl = format!("udpin:127.0.0.1:{port}").parse().expect("url");
    let (tx, mut rx) = mpsc::channel(64);
    let mut comp = Link::open(&url, 1, 191, None, None, tx).await.expect("companion link");
    assert_eq!(comp.send(&companion::core::heartbeat()).await.expect("send"), 0, "nobody to send to yet");
    let vehicle = tokio::net::UdpSocket::bind("127.0.0.1:0").await.expect("vehicle socket");
    let rogue = tokio::net::UdpSocket::bind("127.0.0.1:0").await.expect("rogue socket");
    let to = format!("127.0.0.1:{port}");
    let (mut as_vehicle, mut as_rogue) = (FrameWriter::new(1, 1, None), FrameWriter::new(1, 1, None));
    vehicle.send_to(as_vehicle.frame(&companion::core::heartbeat()).raw_bytes(), &to).await.expect("vehicle send");
    let (s, c, _) = next_frame(&mut rx, Duration::from_secs(2)).await.expect("the vehicle's first frame");
    assert_eq!((s, c), (1, 1));
    let spoof = MavMessage::ATTITUDE(mavlink::dialects::common::ATTITUDE_DATA { time_boot_ms: 4_000_000_000, ..Default::default() });
    for _ in 0..3 {
        rogue.send_to(as_rogue.frame(&spoof).raw_bytes(), &to).await.expect("rogue send");
    }
    vehicle.send_to(as_vehicle.frame(&companion::core::heartbeat()).raw_bytes(), &to).await.expect("vehicle send");
    let (_, _, m) = next_frame(&mut rx, Duration::from_secs(2)).await.expect("the vehicle's second frame");
    assert!(matches!(m, MavMessage::HEARTBEAT(_)), "the rogue's ATTITUDE got through: {m:?}");
    assert!(next_frame(&mut rx, Duration::from_millis(300)).await.is_none(), "nothing else arrives");
    // and the companion's frames go to the vehicle
    assert!(comp.send(&companion::core::heartbeat()).await.expect("send") > 0);
    let mut buf = [0u8; 512];
    tokio::time::timeout(Duration::from_secs(2), vehicle.recv_from(&mut buf)).await.expect("reply reaches the vehicle").unwrap();
}
