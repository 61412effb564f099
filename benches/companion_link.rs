#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test
//! Companion figures (reported, not asserted), each against a baseline measured in the same run:
//!
//! 1. Resident memory at 50 Hz: VmRSS of this process with the tokio runtime and a fake vehicle
//!    streaming ATTITUDE + LOCAL_POSITION_NED + SERVO_OUTPUT_RAW at 50 Hz (baseline), then with the
//!    companion (T-S observer, 256 rules, pole-shift gains) answering it for 5 s.
//! 2. Receive-to-send latency on loopback UDP: the fake vehicle sends ATTITUDE(t) and times the
//!    SET_ATTITUDE_TARGET(time_boot_ms = t) the companion sends back (lockstep mode: one setpoint
//!    per ATTITUDE), against a bare UDP echo of the same datagram (the baseline: two loopback
//!    hops and two wake-ups, everything but the companion's own work).
//!
//! `cargo bench -p auvspeed --bench companion_link`

use std::path::PathBuf;
use std::time::{Duration, Instant};

use auvspeed::companion::{self, CompanionConfig, ObserverKind};
use auvspeed::link::ConnectUrl;
use mavlink::dialects::common::*;
use mavlink::{MavHeader, MavlinkReader};
use tokio::net::UdpSocket;

fn vm_rss_kb() -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| s.lines().find(|l| l.starts_with("VmRSS:")).and_then(|l| l.split_whitespace().nth(1)).and_then(|v| v.parse().ok()))
        .unwrap_or(0)
}

fn enc(seq: &mut u8, msg: &MavMessage) -> Vec<u8> {
    let mut v = Vec::new();
    let _ = mavlink::write_v2_msg(&mut v, MavHeader { system_id: 1, component_id: 1, sequence: *seq }, msg);
    *seq = seq.wrapping_add(1);
    v
}

fn tick_msgs(t_ms: u32) -> [MavMessage; 3] {
    [
        MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
            time_boot_ms: t_ms,
            x: 0.0,
            y: 0.0,
            z: 10.0,
            vx: 2.0,
            vy: 0.01,
            vz: 0.02,
        }),
        MavMessage::SERVO_OUTPUT_RAW(SERVO_OUTPUT_RAW_DATA {
            time_usec: t_ms.wrapping_mul(1000),
            servo1_raw: 1510,
            servo2_raw: 1490,
            servo3_raw: 1111,
            servo4_raw: 1900,
            ..Default::default()
        }),
        MavMessage::ATTITUDE(ATTITUDE_DATA {
            time_boot_ms: t_ms,
            roll: 0.0,
            pitch: 0.01,
            yaw: 0.3,
            rollspeed: 0.0,
            pitchspeed: 0.001,
            yawspeed: 0.002,
        }),
    ]
}

fn pct(v: &mut [f64], p: f64) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[((v.len() as f64 - 1.0) * p).round() as usize]
}

async fn companion_on(sock: &UdpSocket, lockstep: bool) -> (companion::CompanionHandle, std::net::SocketAddr) {
    let port = sock.local_addr().expect("addr").port();
    let mut c = CompanionConfig::new(format!("udpout:127.0.0.1:{port}").parse::<ConnectUrl>().expect("url"));
    c.observer = ObserverKind::TsPoleShift;
    c.vehicle = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("params/vehicles/nps_auv.toml");
    c.core.sysid = Some(1);
    c.core.lockstep = lockstep;
    let h = companion::spawn(c).await.expect("companion");
    let mut buf = vec![0u8; 2048];
    let (_, from) =
        tokio::time::timeout(Duration::from_secs(5), sock.recv_from(&mut buf)).await.expect("companion heartbeat").expect("recv");
    (h, from)
}

#[tokio::main(flavor = "multi_thread", worker_threads = 2)]
async fn main() {
    // ------------------------------------------------------------ 1. memory at 50 Hz
    let vehicle = UdpSocket::bind("127.0.0.1:0").await.expect("bind");
    let rss_runtime = vm_rss_kb();
    let mut seq = 0u8;
    let (comp, peer) = companion_on(&vehicle, false).await;
    let rss_spawned = vm_rss_kb();
    let mut t_ms = 0u32;
    let mut iv = tokio::time::interval(Duration::from_millis(20));
    let mut buf = vec![0u8; 4096];
    let end = Instant::now() + Duration::from_secs(5);
    while Instant::now() < end {
        iv.tick().await;
        t_ms += 20;
        for m in tick_msgs(t_ms) {
            let _ = vehicle.send_to(&enc(&mut seq, &m), peer).await;
        }
        while let Ok(Ok(_)) = tokio::time::timeout(Duration::from_micros(1), vehicle.recv_from(&mut buf)).await {}
    }
    let rss_50hz = vm_rss_kb();
    let s = comp.stats();
    comp.shutdown().await.expect("shutdown");
    println!(
        "memory: VmRSS runtime + fake vehicle (baseline) {rss_runtime} kB; after companion start {rss_spawned} kB; after 5 s at 50 Hz {rss_50hz} kB"
    );
    println!(
        "memory: companion adds {} kB; total {:.2} MB; ratio total/baseline {:.2}; {} control steps, {} setpoints",
        rss_50hz.saturating_sub(rss_runtime),
        rss_50hz as f64 / 1024.0,
        rss_50hz as f64 / rss_runtime.max(1) as f64,
        s.control_steps,
        s.setpoints_sent
    );

    // ------------------------------------------------------------ 2a. baseline: bare UDP echo
    let n = 5000;
    let echo = UdpSocket::bind("127.0.0.1:0").await.expect("bind");
    let echo_addr = echo.local_addr().expect("addr");
    let echo_task = tokio::spawn(async move {
        let mut b = vec![0u8; 2048];
        while let Ok((k, from)) = echo.recv_from(&mut b).await {
            let _ = echo.send_to(&b[..k], from).await;
        }
    });
    let client = UdpSocket::bind("127.0.0.1:0").await.expect("bind");
    let probe = enc(&mut seq, &tick_msgs(1)[2]);
    let mut base = Vec::with_capacity(n);
    for i in 0..n + 200 {
        let t0 = Instant::now();
        client.send_to(&probe, echo_addr).await.expect("send");
        let _ = tokio::time::timeout(Duration::from_secs(1), client.recv_from(&mut buf)).await;
        if i >= 200 {
            base.push(t0.elapsed().as_secs_f64() * 1e6);
        }
    }
    echo_task.abort();

    // ------------------------------------------------------------ 2b. companion, lockstep
    let vehicle = UdpSocket::bind("127.0.0.1:0").await.expect("bind");
    let (comp, peer) = companion_on(&vehicle, true).await;
    let mut lat = Vec::with_capacity(n);
    let mut t_ms = 0u32;
    let mut lost = 0;
    for i in 0..n + 200 {
        t_ms += 20;
        let [lpn, servo, att] = tick_msgs(t_ms);
        let _ = vehicle.send_to(&enc(&mut seq, &lpn), peer).await;
        let _ = vehicle.send_to(&enc(&mut seq, &servo), peer).await;
        let att = enc(&mut seq, &att);
        let t0 = Instant::now();
        let _ = vehicle.send_to(&att, peer).await;
        let mut got = false;
        while let Ok(Ok((k, _))) = tokio::time::timeout(Duration::from_millis(500), vehicle.recv_from(&mut buf)).await {
            let mut r = MavlinkReader::new(&buf[..k]);
            if let Ok((_, MavMessage::SET_ATTITUDE_TARGET(sp))) = r.read_any_message::<MavMessage>()
                && sp.time_boot_ms == t_ms
            {
                got = true;
                break;
            }
        }
        if !got {
            lost += 1;
        } else if i >= 200 {
            lat.push(t0.elapsed().as_secs_f64() * 1e6);
        }
    }
    let s = comp.stats();
    comp.shutdown().await.expect("shutdown");
    let (b50, b99, bmax) = (pct(&mut base, 0.5), pct(&mut base, 0.99), pct(&mut base, 1.0));
    let (c50, c99, cmax) = (pct(&mut lat, 0.5), pct(&mut lat, 0.99), pct(&mut lat, 1.0));
    println!("latency: bare UDP echo RTT (baseline)         p50 {b50:7.1} µs  p99 {b99:7.1} µs  max {bmax:8.1} µs  (n = {})", base.len());
    println!(
        "latency: ATTITUDE -> SET_ATTITUDE_TARGET RTT  p50 {c50:7.1} µs  p99 {c99:7.1} µs  max {cmax:8.1} µs  (n = {}, lost {lost})",
        lat.len()
    );
    println!(
        "latency: ratio companion/echo p50 {:.2}, p99 {:.2}; companion's own share ≈ p50 {:.1} µs, p99 {:.1} µs",
        c50 / b50,
        c99 / b99,
        c50 - b50,
        c99 - b99
    );
    println!("companion stats: {s:?}");
}
