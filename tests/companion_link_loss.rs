#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test
//! Link loss without busy loops, in one test binary of its own so the process CPU time measured
//! (utime + stime from /proc/self/stat) is the companion's and nothing else's:
//! 1. serial over a pseudo-terminal pair (`openpty`, nix): the companion opens the slave as
//!    `serial:/dev/pts/N:57600`, exchanges heartbeats with a fake vehicle on the master; then the
//!    pty is closed (a dead UART / unplugged USB adapter) and the CPU time over the next 3 s must
//!    stay under 10 % of wall time while the companion retries with backoff;
//! 2. TCP: a refused `tcpout:` (nothing listening) costs no CPU either; a server that accepts and
//!    hangs up is reconnected to.

use std::io::{Read, Write};
use std::os::fd::AsRawFd;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, mpsc};
use std::time::{Duration, Instant};

use auvspeed::companion::{self, CompanionConfig, ObserverKind};
use auvspeed::link::ConnectUrl;
use mavlink::dialects::common::*;
use mavlink::{MavHeader, MavlinkReader};

/// Process CPU time (user + system), from /proc/self/stat in clock ticks (USER_HZ = 100 on Linux).
fn cpu_time() -> Duration {
    let s = std::fs::read_to_string("/proc/self/stat").expect("/proc/self/stat");
    // fields after the ")" of the command name: state is field 3; utime 14, stime 15
    let rest = &s[s.rfind(')').expect("stat format") + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: u64 = f[11].parse::<u64>().expect("utime") + f[12].parse::<u64>().expect("stime");
    Duration::from_millis(ticks * 10)
}

fn cpu_share_over(wall: Duration) -> f64 {
    let c0 = cpu_time();
    let t0 = Instant::now();
    std::thread::sleep(wall);
    (cpu_time() - c0).as_secs_f64() / t0.elapsed().as_secs_f64()
}

fn cfg(url: &str) -> CompanionConfig {
    let mut c = CompanionConfig::new(url.parse::<ConnectUrl>().expect("url"));
    c.observer = ObserverKind::Passthrough;
    c.vehicle = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("params/vehicles/nps_auv.toml");
    c.core.sysid = Some(1);
    c
}

fn vehicle_heartbeat(seq: u8) -> Vec<u8> {
    let mut v = Vec::new();
    let msg = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_SUBMARINE,
        autopilot: MavAutopilot::MAV_AUTOPILOT_GENERIC,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    });
    let _ = mavlink::write_v2_msg(&mut v, MavHeader { system_id: 1, component_id: 1, sequence: seq }, &msg);
    v
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn serial_pty_and_tcp_links_reconnect_without_busy_looping() {
    // ---------------------------------------------------------------- 1. serial over a pty
    let pty = nix::pty::openpty(None, None).expect("openpty");
    let mut t = nix::sys::termios::tcgetattr(&pty.slave).expect("tcgetattr");
    nix::sys::termios::cfmakeraw(&mut t);
    nix::sys::termios::tcsetattr(&pty.slave, nix::sys::termios::SetArg::TCSANOW, &t).expect("tcsetattr");
    let slave_path = std::fs::read_link(format!("/proc/self/fd/{}", pty.slave.as_raw_fd())).expect("pty path");
    let master = std::fs::File::from(pty.master);
    let url = format!("serial:{}:57600", slave_path.display());
    let comp = companion::spawn(cfg(&url)).await.expect("companion on the pty");

    // fake vehicle: heartbeats in, the companion's frames out
    let stop = Arc::new(AtomicBool::new(false));
    let mut w = master.try_clone().expect("clone");
    let stop_w = stop.clone();
    let writer = std::thread::spawn(move || {
        let mut seq = 0u8;
        while !stop_w.load(Ordering::Relaxed) {
            if w.write_all(&vehicle_heartbeat(seq)).is_err() {
                break;
            }
            seq = seq.wrapping_add(1);
            std::thread::sleep(Duration::from_millis(100));
        }
    });
    let (tx, rx) = mpsc::channel();
    let r = master.try_clone().expect("clone");
    let reader = std::thread::spawn(move || {
        let mut rd = MavlinkReader::new(r);
        let end = Instant::now() + Duration::from_secs(8);
        while Instant::now() < end {
            match rd.read_any_message::<MavMessage>() {
                Ok((h, MavMessage::HEARTBEAT(hb))) => {
                    let _ = tx.send((h, hb));
                    return; // drop our handle on the master
                }
                Ok(_) => {}
                Err(mavlink::error::MessageReadError::Io(_)) => return,
                Err(_) => {}
            }
        }
    });
    let (h, hb) = rx.recv_timeout(Duration::from_secs(8)).expect("companion heartbeat over the pty");
    assert_eq!((h.system_id, h.component_id), (1, 191));
    assert_eq!(hb.mavtype, MavType::MAV_TYPE_ONBOARD_CONTROLLER);
    assert_eq!(hb.autopilot, MavAutopilot::MAV_AUTOPILOT_INVALID);
    assert_eq!(hb.base_mode, MavModeFlag::empty());
    let deadline = Instant::now() + Duration::from_secs(3);
    while comp.stats().frames_in == 0 && Instant::now() < deadline {
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    assert!(comp.stats().frames_in > 0, "the vehicle's heartbeats reached the companion: {:?}", comp.stats());
    // kill the "UART": close every handle on both ends
    stop.store(true, Ordering::Relaxed);
    let _ = writer.join();
    let _ = reader.join();
    drop(master);
    drop(pty.slave);
    let deadline = Instant::now() + Duration::from_secs(5);
    while comp.stats().link_losses == 0 && Instant::now() < deadline {
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let s0 = comp.stats();
    assert!(s0.link_losses >= 1, "pty closed but no link loss seen: {s0:?}");
    let share = tokio::task::spawn_blocking(|| cpu_share_over(Duration::from_secs(3))).await.expect("measure");
    let s1 = comp.stats();
    println!("dead pty: CPU {:.1} % of wall over 3 s; reconnect attempts {} -> {}", share * 100.0, s0.reconnects, s1.reconnects);
    assert!(share < 0.10, "CPU {:.1} % of wall on a dead serial link", share * 100.0);
    assert!(s1.reconnects - s0.reconnects <= 8, "backoff: {} attempts in 3 s", s1.reconnects - s0.reconnects);
    comp.shutdown().await.expect("shutdown");

    // ---------------------------------------------------------------- 2a. TCP refused
    let port = {
        let l = std::net::TcpListener::bind("127.0.0.1:0").expect("bind");
        l.local_addr().expect("addr").port()
    }; // closed again: connections are refused
    let comp = companion::spawn(cfg(&format!("tcpout:127.0.0.1:{port}"))).await.expect("companion tcp");
    tokio::time::sleep(Duration::from_millis(300)).await;
    let share = tokio::task::spawn_blocking(|| cpu_share_over(Duration::from_secs(3))).await.expect("measure");
    let s = comp.stats();
    println!("refused TCP: CPU {:.1} % of wall over 3 s; {} attempts", share * 100.0, s.reconnects);
    assert!(share < 0.10, "CPU {:.1} % of wall on a refused TCP link", share * 100.0);
    assert!(s.reconnects >= 2 && s.reconnects <= 10, "{s:?}");
    comp.shutdown().await.expect("shutdown");

    // ---------------------------------------------------------------- 2b. TCP server hangs up
    let listener = std::net::TcpListener::bind("127.0.0.1:0").expect("bind");
    let port = listener.local_addr().expect("addr").port();
    let comp = companion::spawn(cfg(&format!("tcpout:127.0.0.1:{port}"))).await.expect("companion tcp");
    let accepted = tokio::task::spawn_blocking(move || {
        let mut n = 0;
        listener.set_nonblocking(false).expect("blocking");
        for _ in 0..2 {
            let Ok((mut s, _)) = listener.accept() else { break };
            n += 1;
            let _ = s.set_read_timeout(Some(Duration::from_secs(2)));
            let mut buf = [0u8; 64];
            let _ = s.read(&mut buf); // its heartbeat
            drop(s); // hang up
        }
        n
    });
    let n = tokio::time::timeout(Duration::from_secs(10), accepted).await.expect("bounded").expect("join");
    assert_eq!(n, 2, "the companion reconnected after the server hung up");
    assert!(comp.stats().link_losses >= 1);
    comp.shutdown().await.expect("shutdown");
}
