#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test
//! Part of the fault-injection suite (docs/hardening.md), in a test binary of its own so that the
//! resident set measured (`/proc/self/status`) is this run's and no other test's: the companion
//! flies Table 1 through the seeded proxy (5 % loss) while 1 000 foreign peers (one socket each,
//! ground-station ids 2…251 / 190) send a HEARTBEAT every second to the same `udpin` port of the
//! vehicle. The vehicle keeps [`UDPIN_MAX_PEERS`] peers and refuses the rest; the companion keeps
//! the speed authority throughout (no fallback), the mission progresses, the process does not grow.

mod common;

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use auv_mavlink::frame::Encoder;
use auv_sitl::vehicle::peers::UDPIN_MAX_PEERS;
use auv_sitl::vehicle::{LinkSpec, Pace, VehicleConfig};
use auvspeed::companion::{self, CompanionConfig};
use common::proxy::{self, DOWN, Faults};
use mavlink::MessageData;
use mavlink::dialects::common::*;

const PEERS: usize = 1000;
/// The vehicle's SP_TIMEOUT_S (default): the companion's setpoint stream is live while its last
/// setpoint is at most this old [s simulated].
const SP_TIMEOUT_S: f64 = 1.0;

fn vehicle_file() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("params/vehicles/nps_auv.toml")
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_thousand_foreign_peers_neither_take_the_speed_nor_grow_the_process() {
    let sim_s = 50.0;
    let mut sim = VehicleConfig::default_sim(vehicle_file());
    sim.truth_memory = true;
    sim.truth_log_every = 2;
    let home = sim.home;
    let mut cfg = VehicleConfig::new(vec![LinkSpec::UdpIn("127.0.0.1:0".into())], sim);
    cfg.pace = Pace::RealTime(10.0);
    cfg.duration_s = Some(sim_s);
    cfg.mission = Some(auv_sitl::sim::table1_mission(&home).expect("Table 1"));
    cfg.start_mission = true;
    let vehicle = auv_sitl::vehicle::spawn(cfg).await.expect("vehicle");
    let port = vehicle.local_addr(0).expect("port");
    let loss = Faults { loss: 0.05, ..Default::default() };
    let p = proxy::start(port, loss, loss, 61).await;
    let mut ccfg = CompanionConfig::new(format!("udpout:{}", p.addr).parse().expect("url"));
    ccfg.vehicle = vehicle_file();
    let comp = companion::spawn(ccfg).await.expect("companion");
    // warm up (allocator, runtime threads, the companion in command) before the baseline
    let t0 = Instant::now();
    while comp.stats().setpoints_sent < 250 {
        assert!(t0.elapsed() < Duration::from_secs(30), "the companion commands: {:?}", comp.stats());
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let rss0 = common::vm_rss_kb();
    let kernel_drops0 = udp_rcvbuf_errors();
    // one snapshot: the steps so far and the vehicle time of the last (the ATTITUDE it stepped on)
    let base = comp.snapshot();
    let before = base.stats;
    let t_base_ms = base.last.expect("output").time_boot_ms;
    let t_base_s = f64::from(t_base_ms) * 1e-3;
    // where an ATTITUDE on its way to the companion can be lost, each counted: the proxy's loss
    // (by message id), the proxy's socket from the vehicle and the companion's (their kernel drops)
    let comp_port = p.client().await.expect("the companion talks through the proxy").port();
    let att_lost = || p.stats[DOWN].dropped_of(ATTITUDE_DATA::ID) + udp_socket_drops(comp_port) + udp_socket_drops(p.back_addr.port());
    let att_lost0 = att_lost();
    let stop = Arc::new(AtomicBool::new(false));
    let flood = {
        let stop = stop.clone();
        tokio::task::spawn_blocking(move || {
            let socks: Vec<std::net::UdpSocket> = (0..PEERS).map(|_| std::net::UdpSocket::bind("127.0.0.1:0").expect("bind")).collect();
            let beats: Vec<Vec<u8>> = (0..PEERS)
                .map(|i| {
                    Encoder::new(2 + (i % 250) as u8, 190)
                        .encode(&MavMessage::HEARTBEAT(HEARTBEAT_DATA { mavlink_version: 3, ..Default::default() }))
                })
                .collect();
            let mut sent = 0u64;
            while !stop.load(Ordering::Relaxed) {
                let t = Instant::now();
                for (i, (s, b)) in socks.iter().zip(&beats).enumerate() {
                    if s.send_to(b, port).is_ok() {
                        sent += 1;
                    }
                    if i % 20 == 19 {
                        // spread over the second: the test is about the vehicle's tables, not about
                        // the kernel dropping datagrams from a full socket buffer
                        std::thread::sleep(Duration::from_millis(1));
                    }
                }
                std::thread::sleep(Duration::from_secs(1).saturating_sub(t.elapsed()));
            }
            sent
        })
    };
    let summary = tokio::time::timeout(Duration::from_secs(60), vehicle.wait()).await.expect("bounded").expect("summary");
    stop.store(true, Ordering::Relaxed);
    let rss1 = common::vm_rss_kb();
    // datagrams the kernel dropped for a full receive buffer (machine-wide: on a loaded machine the
    // vehicle's reader falls behind the flood now and then; those never reach its tables)
    let kernel_drops = udp_rcvbuf_errors().saturating_sub(kernel_drops0);
    let sent = flood.await.expect("flood");
    let s = comp.stats();
    // the companion reads what is still queued for it before its steps are counted (it goes stale
    // meanwhile, the vehicle having stopped: `s` is taken before)
    let mut end_steps = s.control_steps;
    for _ in 0..50 {
        tokio::time::sleep(Duration::from_millis(100)).await;
        let n = comp.stats().control_steps;
        if n == end_steps {
            break;
        }
        end_steps = n;
    }
    let att_lost = att_lost() - att_lost0;
    comp.shutdown().await.expect("shutdown");
    let v = summary.stats;
    let truth = &summary.truth;
    let source = common::truth_col(truth, "speed_source");
    let seq = common::truth_col(truth, "mission_seq");
    let x = common::truth_col(truth, "x");
    let t = common::truth_col(truth, "time_s");
    let sp_t = common::truth_col(truth, "sp_time_s");
    let first = source.iter().position(|v| *v == 1.0).expect("the companion took the speed");
    let held = source[first..].iter().filter(|v| **v == 1.0).count() as f64 / (source.len() - first) as f64;
    // The authority follows the companion's setpoint stream at once (live while its last setpoint is
    // at most SP_TIMEOUT_S old, in simulated time). A row without it is explained when the stream had
    // a gap: on a loaded machine a wall-time stall of the companion (100 ms at ×10) is such a gap, so
    // the share of rows held is a figure, not a test (it was asserted ≥ 99.9 % and failed once at 98.6 %). What
    // the flood must never do is take the speed while the companion's setpoints arrive: in every row
    // whose last setpoint is fresh the companion has it, and every row without it had a gap.
    // the timeout in force: at ×10 without lockstep the vehicle raises SP_TIMEOUT_S to 0.25 s of
    // wall time (`stream_timeout_floor_s`)
    let timeout_s = SP_TIMEOUT_S.max(auv_sitl::vehicle::stream_timeout_floor_s(Pace::RealTime(10.0), false));
    let band_s = 0.05; // a control period either side of the timeout: rows stamped between ticks
    let (mut fresh, mut fresh_lost, mut gap_rows, mut unexplained) = (0usize, 0usize, 0usize, 0usize);
    for k in first..source.len() {
        let age = t[k] - sp_t[k]; // NaN: no setpoint yet, a gap
        if age <= timeout_s - band_s {
            fresh += 1;
            fresh_lost += usize::from(source[k] != 1.0);
        } else if age.is_nan() || age > timeout_s + band_s {
            gap_rows += 1;
            unexplained += usize::from(source[k] == 1.0);
        }
    }
    let steps = end_steps - before.control_steps;
    let sim_flooded = t.last().expect("rows") - t_base_s;
    // The vehicle's control ticks after the baseline, on its own clock: each sends the companion an
    // ATTITUDE (asked at SPD_CTRL_HZ 50, the vehicle's 50 Hz) stamped with the tick's time, and the
    // companion takes one control step per ATTITUDE it receives (`time_boot_ms` new).
    let ticks = ((t.last().expect("rows") * 1e3).round() as u64).saturating_sub(u64::from(t_base_ms)) / 20;
    let missed = ticks.saturating_sub(steps);
    println!(
        "{PEERS} foreign peers, {sent} heartbeats: RSS {rss0} kB -> {rss1} kB; {} datagrams refused beyond {UDPIN_MAX_PEERS} peers, {} routes refused; companion {s:?}; authority {:.2} %; {:.0} m north, item {}",
        v.udp_peers_refused,
        v.routes_refused,
        held * 100.0,
        x.last().expect("rows"),
        seq.last().expect("rows")
    );
    println!(
        "figure: 1 000 foreign peers on the companion's port | rows without the authority, all after a setpoint gap > SP_TIMEOUT_S | {} of {} ({gap_rows} rows in gaps)",
        source.len() - first - source[first..].iter().filter(|v| **v == 1.0).count(),
        source.len() - first
    );
    println!("figure: 1 000 foreign peers on the companion's port | datagrams refused beyond the peer cap | {}", v.udp_peers_refused);
    println!("figure: 1 000 foreign peers on the companion's port | RSS growth during the flood | {} kB", rss1.saturating_sub(rss0));
    println!(
        "figure: 1 000 foreign peers on the companion's port | companion authority | {:.2} % of control periods, the rest after setpoint gaps",
        held * 100.0
    );
    println!(
        "figure: 1 000 foreign peers on the companion's port | companion control steps during the flood | {steps} of {ticks} vehicle ticks ({:.1} %, {sim_flooded:.1} s simulated); {missed} missed, {att_lost} ATTITUDE lost on the way (proxy {}, sockets {}), {} frames dropped from the vehicle's queues",
        100.0 * steps as f64 / ticks.max(1) as f64,
        p.stats[DOWN].dropped_of(ATTITUDE_DATA::ID),
        udp_socket_drops(comp_port) + udp_socket_drops(p.back_addr.port()),
        v.queue_dropped
    );
    assert!(sent >= 2 * PEERS as u64, "the flood ran: {sent} heartbeats");
    assert!(summary.sim_time_us >= (sim_s * 1e6) as u64 - 100_000, "{summary:?}");
    // every heartbeat is accounted for: from the peers admitted (at most the cap, each once a
    // second), refused and counted, or dropped by the kernel before the vehicle read it
    let rounds = sent.div_ceil(PEERS as u64);
    assert!(
        v.udp_peers_refused + rounds * UDPIN_MAX_PEERS as u64 + kernel_drops >= sent * 95 / 100,
        "{sent} sent, {kernel_drops} dropped by the kernel, refused {v:?}"
    );
    assert_eq!(s.stale_events, 0, "{s:?}");
    assert!(fresh > 0, "no row with a fresh setpoint");
    assert_eq!(fresh_lost, 0, "rows with a fresh setpoint but without the authority, of {fresh}");
    assert_eq!(unexplained, 0, "rows with the authority after a setpoint gap, of {gap_rows}");
    // no floor on `held` itself: it measures the machine (89.9 % with a build on the other core, every
    // lost row after a gap), not the flood
    // The companion stepped on every vehicle tick of the flood that reached it: each tick without a
    // step is an ATTITUDE counted lost on the way (the seeded 5 % loss, a full socket buffer when a
    // loaded machine stalls a reader), dropped from the vehicle's queue or a sample the companion
    // rejected (counted). Counted on the vehicle's
    // clock and from counted drops, not from how fast the machine ran (it was ≥ 85 % of 50 Hz: a
    // machine property). Two ticks of slack at the end: the vehicle may stop before its last
    // tick's ATTITUDE goes out.
    assert!(steps <= ticks + 1, "{steps} steps on {ticks} vehicle ticks: a step per ATTITUDE at most");
    let refused = s.rejected_samples - before.rejected_samples;
    assert!(
        missed <= att_lost + v.queue_dropped + refused + 2,
        "{missed} of {ticks} vehicle ticks without a companion step, {att_lost} ATTITUDE counted lost, {} queue drops, {refused} samples the companion rejected",
        v.queue_dropped
    );
    assert!(x.last().expect("rows") - x[first] > 50.0, "the mission progressed");
    assert!(rss1.saturating_sub(rss0) < 16 * 1024, "RSS {rss0} kB -> {rss1} kB");
}

/// `RcvbufErrors` of the kernel's UDP counters (`/proc/net/snmp`): datagrams dropped because a
/// socket's receive buffer was full; 0 where the file cannot be read.
fn udp_rcvbuf_errors() -> u64 {
    let text = std::fs::read_to_string("/proc/net/snmp").unwrap_or_default();
    let mut udp = text.lines().filter(|l| l.starts_with("Udp:"));
    let (Some(names), Some(values)) = (udp.next(), udp.next()) else { return 0 };
    names
        .split_whitespace()
        .zip(values.split_whitespace())
        .find(|(n, _)| *n == "RcvbufErrors")
        .and_then(|(_, v)| v.parse().ok())
        .unwrap_or(0)
}

/// Datagrams the kernel dropped at the IPv4 UDP socket bound to local `port` (`/proc/net/udp`'s
/// `drops`, a full receive buffer); 0 where the file cannot be read or no such socket is open.
fn udp_socket_drops(port: u16) -> u64 {
    let text = std::fs::read_to_string("/proc/net/udp").unwrap_or_default();
    text.lines()
        .skip(1)
        .filter_map(|l| {
            let f: Vec<&str> = l.split_whitespace().collect();
            let local_port = u16::from_str_radix(f.get(1)?.rsplit(':').next()?, 16).ok()?;
            (local_port == port).then(|| f.last()?.parse::<u64>().ok())?
        })
        .sum()
}
