#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test
//! Issue 25 §10: in `--lockstep` the vehicle runs as fast as its companion answers, and a ground
//! station on another link used to get every stream on simulated time (ATTITUDE ~1 400/s) and every
//! forwarded companion frame (NAMED_VALUE_FLOAT ~6 000/s): its socket buffer overflowed and the
//! one-shot messages among them were lost. A slow ground reader on a real UDP socket, reading
//! ~300 datagrams a second, must hear every MISSION_ITEM_REACHED.

mod common;

use std::collections::BTreeSet;
use std::net::UdpSocket;
use std::time::{Duration, Instant};

use auv_sitl::mission::MissionItem;
use auv_sitl::sim::DEFAULT_HOME;
use auv_sitl::vehicle::{LinkSpec, Pace, VehicleConfig};
use common::*;
use mavlink::MessageData;
use mavlink::dialects::common::*;

const WAYPOINTS: u16 = 16;

/// Home, then `WAYPOINTS` waypoints 30 m apart due north, 2 m deep.
fn line_mission() -> Vec<MissionItem> {
    let points: Vec<[f64; 3]> = (0..=WAYPOINTS).map(|i| [30.0 * f64::from(i), 0.0, if i == 0 { 0.0 } else { 2.0 }]).collect();
    auv_sitl::sim::mission_from_ned(&DEFAULT_HOME, &points).expect("a valid home")
}

/// The message ids (and MISSION_ITEM_REACHED seqs) of the MAVLink frames of one datagram.
fn frames(d: &[u8], ids: &mut Vec<u32>, reached: &mut BTreeSet<u16>) {
    let mut i = 0;
    while i + 8 <= d.len() {
        let (msgid, head, len) = match d[i] {
            0xFD if i + 10 <= d.len() => {
                let signed = if d[i + 2] & 1 != 0 { 13 } else { 0 };
                (u32::from(d[i + 7]) | u32::from(d[i + 8]) << 8 | u32::from(d[i + 9]) << 16, 10, usize::from(d[i + 1]) + 12 + signed)
            }
            0xFE => (u32::from(d[i + 5]), 6, usize::from(d[i + 1]) + 8),
            _ => return,
        };
        if msgid == 46 {
            // MAVLink 2 trims trailing zero bytes: seq 1 is one byte
            let plen = usize::from(d[i + 1]).min(2);
            let p = d.get(i + head..i + head + plen).unwrap_or(&[]);
            reached.insert(u16::from(p.first().copied().unwrap_or(0)) | u16::from(p.get(1).copied().unwrap_or(0)) << 8);
        }
        ids.push(msgid);
        i += len;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_slow_ground_reader_hears_every_mission_item_reached_in_lockstep() {
    init_tracing();
    let ground = UdpSocket::bind("127.0.0.1:0").unwrap();
    ground.set_read_timeout(Some(Duration::from_secs(3))).unwrap();
    let ground_addr = ground.local_addr().unwrap();
    let reader = std::thread::spawn(move || {
        let mut ids = Vec::new();
        let mut reached = BTreeSet::new();
        let mut buf = [0u8; 65_536];
        let t0 = Instant::now();
        let mut n = 0u64;
        while let Ok(len) = ground.recv(&mut buf) {
            frames(&buf[..len], &mut ids, &mut reached);
            n += 1;
            // ~300 datagrams a second, a plain script's pace
            let due = t0 + Duration::from_micros(n * 3_333);
            std::thread::sleep(due.saturating_duration_since(Instant::now()));
        }
        (n, t0.elapsed().as_secs_f64() - 3.0, ids, reached)
    });

    let mut comp = Client::bind(1, 191).await;
    let links = vec![LinkSpec::UdpOut(comp.addr().to_string()), LinkSpec::UdpOut(ground_addr.to_string())];
    let mut sim = auv_sitl::sim::SimConfig::default_nps_auv();
    sim.truth_sensors = true;
    let mut cfg = VehicleConfig::new(links, sim);
    cfg.pace = Pace::Max;
    cfg.lockstep = Some(Duration::from_secs(5));
    cfg.duration_s = Some(140.0);
    cfg.mission = Some(line_mission());
    cfg.start_mission = true;
    let v = start(cfg).await;
    comp.connect().await;
    let mut comp_reached = BTreeSet::new();
    let t_wall = Instant::now();
    let mut last_t = 0;
    let mut nvf = 0u64;
    loop {
        let got = comp
            .wait_msg(Duration::from_secs(3), |m| match m {
                MavMessage::ATTITUDE(a) => Some((Some(a.time_boot_ms), None)),
                MavMessage::MISSION_ITEM_REACHED(r) => Some((None, Some(r.seq))),
                _ => None,
            })
            .await;
        let Some((t, seq)) = got else { break };
        if let Some(s) = seq {
            comp_reached.insert(s);
            continue;
        }
        let Some(t) = t else { continue };
        last_t = t;
        // the companion's telemetry, as auvspeed sends it each tick (broadcast: forwarded)
        for name in ["u_hat", "sigma", "thrust"] {
            let m = MavMessage::NAMED_VALUE_FLOAT(NAMED_VALUE_FLOAT_DATA { time_boot_ms: t, value: 1.0, name: name.into() });
            comp.send(&m).await;
            nvf += 1;
        }
        let sp = thrust_setpoint(t, 0.4);
        comp.send(&sp).await;
        if t >= 140_000 {
            break;
        }
    }
    let wall = t_wall.elapsed().as_secs_f64();
    drop(comp);
    let s = v.wait().await.expect("vehicle ends");
    let (n, read_s, ids, reached) = reader.join().unwrap();
    let count = |id: u32| ids.iter().filter(|&&m| m == id).count();
    let mut hist = std::collections::BTreeMap::new();
    for id in &ids {
        *hist.entry(*id).or_insert(0u32) += 1;
    }
    println!("ground message ids: {hist:?}");
    println!(
        "{:.0} s simulated in {wall:.1} s wall ({:.0}×), {nvf} NAMED_VALUE_FLOAT sent; ground: {n} datagrams in {read_s:.1} s, \
         ATTITUDE {}, NAMED_VALUE_FLOAT {}, HEARTBEAT {}, MISSION_ITEM_REACHED {:?} (companion {:?}); forwards capped {}",
        f64::from(last_t) * 1e-3,
        f64::from(last_t) * 1e-3 / wall,
        count(ATTITUDE_DATA::ID),
        count(NAMED_VALUE_FLOAT_DATA::ID),
        count(HEARTBEAT_DATA::ID),
        reached,
        comp_reached,
        s.stats.forwards_capped,
    );
    assert_eq!(comp_reached.len(), usize::from(WAYPOINTS), "the companion link hears them all (uncapped)");
    assert!(f64::from(last_t) * 1e-3 / wall > 5.0, "lockstep ran faster than real time: {wall} s wall");
    assert_eq!(reached, comp_reached, "the slow ground reader hears every MISSION_ITEM_REACHED");
    // streams at their rate of wall time: ATTITUDE 10 Hz (+ the burst of 2)
    assert!((count(ATTITUDE_DATA::ID) as f64) < 10.0 * wall + 10.0, "ATTITUDE {} in {wall:.1} s", count(ATTITUDE_DATA::ID));
    assert!((count(NAMED_VALUE_FLOAT_DATA::ID) as f64) < 50.0 * wall + 10.0, "forwards at most 50 Hz per source and id");
}
