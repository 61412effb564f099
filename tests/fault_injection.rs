#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test
//! The fault-injection suite (docs/hardening.md): the companion and the in-process auv-sitl through
//! a seeded link proxy (`common::proxy`: loss, duplication, reordering, delay and jitter, one-way
//! cuts, per direction; real UDP sockets on loopback), flying Table 1 or the short mission from
//! t = 0:
//! - the proxy itself: the same seed gives the same faults, reordering and cuts do what they say;
//! - free-run with 5 % loss; with 30 % loss, 10 % duplication and 50 ms of jitter (vehicle time; 5 ms
//!   of wall time at `--speedup 10`); with 10 % duplication and reordering: the companion never goes
//!   stale, keeps estimating and commanding; the vehicle flies on;
//! - lockstep with 5 % and 30 % loss, and with duplication and reordering: a lost or late ATTITUDE
//!   or setpoint is recovered by resending the tick within the adaptive retransmission timeout, not
//!   by waiting out the 200 ms bound (the wall-time cost is printed);
//! - lockstep with the companion killed: after 25 unanswered ticks the vehicle runs on at full
//!   speed on its own speed control;
//! - the companion killed and restarted, free-run and lockstep: the vehicle's stale-setpoint
//!   failsafe fires SP_TIMEOUT_S (simulated) after the last setpoint, the vehicle flies on, the
//!   restarted companion takes the speed back and keeps it (from the vehicle's truth rows);
//! - the vehicle killed and restarted on the same addresses, over UDP and TCP: the companion goes
//!   stale after SPD_NAV_TMO_S, sends nothing meanwhile, then commands the new vehicle on its clock;
//!   a ground station sees the restarted vehicle and the companion live on it;
//! - a mission uploaded and parameters set through 30 % loss (and an upload cut off): the vehicle
//!   holds exactly the new mission or exactly the old one, a parameter is set or unchanged, and
//!   nothing else changed (checked from a second, lossless station);
//! - spoofed telemetry (as 1/1, to the companion's port, through the vehicle's router and on the
//!   path) and setpoints (from 255/190) in lockstep: refused and counted, and the run is bit for
//!   bit the clean run of the same seed;
//! - the short mission (and, `--ignored`, Table 1) through 5 % loss, free-run: it completes under
//!   the companion's speed authority.
//!
//! 1 000 foreign peers on the companion's port are in `tests/fault_foreign_peers.rs` (a binary of
//! its own, for a clean RSS). Run with `cargo test -p auvspeed --test fault_injection -- --nocapture`
//! for the figures (`figure:` lines; the table is in `docs/hardening.md`).

mod common;

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use auv_mavlink::frame::{EncodeMissionItem, Encoder};
use auv_mavlink::gcs::Gcs;
use auv_sitl::mission::MissionItem;
use auv_sitl::sim::{TruthRow, truth_mode};
use auv_sitl::vehicle::{LinkSpec, Pace, VehicleConfig, VehicleHandle};
use auvspeed::companion::{self, CompanionConfig, LinkState};
use auvspeed::link::ConnectUrl;
use common::proxy::{self, DOWN, Faults, Proxy, UP};
use mavlink::dialects::common::*;
use mavlink::types::CharArray;

fn vehicle_file() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("params/vehicles/nps_auv.toml")
}

async fn start_vehicle(pace: Pace, lockstep: Option<Duration>, duration_s: f64) -> VehicleHandle {
    let links = vec![LinkSpec::UdpIn("127.0.0.1:0".into())];
    let sim = VehicleConfig::default_sim(vehicle_file());
    let home = sim.home;
    let mut cfg = VehicleConfig::new(links, sim);
    cfg.pace = pace;
    cfg.lockstep = lockstep;
    cfg.duration_s = Some(duration_s);
    cfg.mission = Some(auv_sitl::sim::table1_mission(&home).expect("Table 1 mission"));
    cfg.start_mission = true;
    auv_sitl::vehicle::spawn(cfg).await.expect("vehicle spawn")
}

/// The companion `udpout` to the proxy in front of the vehicle's port.
async fn through(vehicle: &VehicleHandle, faults: Faults, seed: u64, lockstep: bool) -> (Proxy, companion::CompanionHandle) {
    let upstream = vehicle.local_addr(0).expect("vehicle port");
    let p = proxy::start(upstream, faults, faults, seed).await;
    let url: ConnectUrl = format!("udpout:{}", p.addr).parse().expect("url");
    let mut cfg = CompanionConfig::new(url);
    cfg.vehicle = vehicle_file();
    cfg.core.lockstep = lockstep;
    let comp = companion::spawn(cfg).await.expect("companion spawn");
    (p, comp)
}

async fn free_run(faults: Faults, min_step_share: f64) {
    let sim_s = 30.0;
    let vehicle = start_vehicle(Pace::RealTime(10.0), None, sim_s).await;
    let (p, comp) = through(&vehicle, faults, 7, false).await;
    let summary = tokio::time::timeout(Duration::from_secs(60), vehicle.wait()).await.expect("bounded").expect("summary");
    let s = comp.stats();
    let [up, down] = &*p.stats;
    println!(
        "{faults:?}: up {} seen / {} dropped / {} duplicated, down {} / {} / {}; companion {s:?}",
        up.seen.load(Ordering::Relaxed),
        up.dropped.load(Ordering::Relaxed),
        up.duplicated.load(Ordering::Relaxed),
        down.seen.load(Ordering::Relaxed),
        down.dropped.load(Ordering::Relaxed),
        down.duplicated.load(Ordering::Relaxed)
    );
    assert!(summary.sim_time_us >= 29_900_000, "{summary:?}");
    assert!(down.dropped.load(Ordering::Relaxed) > 0 || faults.loss == 0.0, "the proxy dropped nothing");
    assert_eq!(s.stale_events, 0, "the companion went stale: {s:?}");
    // 50 Hz control for 30 s: a step per ATTITUDE that arrives in order, a setpoint each, and
    // nearly every step with a fresh velocity (within SPD_MEAS_TMO_S)
    let steps = sim_s * 50.0;
    assert!(s.control_steps as f64 >= min_step_share * steps, "{s:?}");
    assert!(s.setpoints_sent == s.control_steps && s.observer_updates as f64 >= 0.95 * s.control_steps as f64, "{s:?}");
    comp.shutdown().await.expect("shutdown");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn free_run_through_5_percent_loss() {
    free_run(Faults { loss: 0.05, ..Default::default() }, 0.85).await; // measured 0.95
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn free_run_through_30_percent_loss_duplication_and_50_ms_jitter() {
    // 5 ms of wall-time jitter at --speedup 10 is 50 ms of vehicle time, 2.5 control periods: the
    // samples that arrive after a newer one are rejected as going back in time (counted)
    free_run(Faults { loss: 0.30, dup: 0.10, jitter: Duration::from_millis(5), ..Default::default() }, 0.5).await; // measured 0.60
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn lockstep_recovers_lost_frames_by_resending_the_tick() {
    let sim_s = 10.0;
    let mut walls = Vec::new();
    let mut hashes = Vec::new();
    for loss in [0.0, 0.05, 0.30] {
        let vehicle = start_vehicle(Pace::Max, Some(Duration::from_millis(200)), sim_s).await;
        let (p, comp) = through(&vehicle, Faults { loss, ..Default::default() }, 11, true).await;
        let t0 = Instant::now();
        let summary = tokio::time::timeout(Duration::from_secs(120), vehicle.wait()).await.expect("bounded").expect("summary");
        let wall_all = t0.elapsed();
        // the steady cost of loss, without the t = 0 hold (the companion's start-up, and at 30 %
        // a lost first answer: one JOIN_RESEND of 100 ms)
        let wall = Duration::from_secs_f64(summary.lockstep_wall_after_join_s.expect("the companion joined"));
        let s = comp.stats();
        println!(
            "lockstep, {:.0} % loss: {sim_s} s simulated in {wall:?} after the join ({wall_all:?} in all); {} ticks ended by the 200 ms bound; {} + {} datagrams dropped; companion answered {} repeated ATTITUDEs, {} ticks completed by a resend; {} resends",
            loss * 100.0,
            summary.lockstep_timeouts,
            p.stats[0].dropped.load(Ordering::Relaxed),
            p.stats[1].dropped.load(Ordering::Relaxed),
            s.duplicate_samples,
            s.setpoints_held,
            summary.lockstep_resends
        );
        assert!(summary.sim_time_us >= 9_900_000, "{summary:?}");
        // a lost ATTITUDE or setpoint is resent within the retransmission timeout (doubling), not
        // waited out: at most a tick or two where every resend of 200 ms was lost too
        assert!(summary.lockstep_timeouts <= 2, "{} ticks waited out the bound at {loss} loss", summary.lockstep_timeouts);
        if loss > 0.0 {
            assert!(s.duplicate_samples > 0, "the companion saw no resent tick: {s:?}");
        }
        walls.push(wall.as_secs_f64());
        hashes.push((summary.lockstep_timeouts, summary.state_hash));
        comp.shutdown().await.expect("shutdown");
    }
    println!("lockstep wall time against no loss: 5 % {:.1}×, 30 % {:.1}×", walls[1] / walls[0], walls[2] / walls[0]);
    // every lost ATTITUDE, LOCAL_POSITION_NED, SERVO_OUTPUT_RAW or setpoint recovered: the
    // trajectory is the lossless one, bit for bit (a tick that waited out its bound would change it)
    for (k, loss) in [(1, "5 %"), (2, "30 %")] {
        if hashes[k].0 == 0 {
            assert_eq!(hashes[k].1, hashes[0].1, "{loss} loss: the final state differs from the lossless run's");
        }
    }
}

/// With `SPD_VEL_SRC` 1, lockstep is bit for bit under loss only if a resent tick carries the DVL's
/// ODOMETRY beside ATTITUDE, LOCAL_POSITION_NED and SERVO_OUTPUT_RAW (else a lost tick loses its
/// sample and moves the thrust). So the whole tick is resent:
/// the companion takes every DVL sample the lossless run takes (a copy it already has is a
/// repeat), and the final state hash is the lossless run's.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn lockstep_with_the_dvl_resends_its_odometry_and_stays_bit_for_bit() {
    let parm = std::env::temp_dir().join(format!("auvspeed-dvl-loss-{}.parm", std::process::id()));
    std::fs::write(&parm, "SPD_VEL_SRC 1\n").unwrap();
    // 10.1 s: the last ping (10.0 s) is in a tick that is answered, so resent until it is
    let sim_s = 10.1;
    let mut runs = Vec::new();
    for loss in [0.0, 0.05, 0.30] {
        let links = vec![LinkSpec::UdpIn("127.0.0.1:0".into())];
        let mut sim = VehicleConfig::default_sim(vehicle_file());
        sim.dvl.max_range_m = 300.0; // bottom lock all along (Table 1's floor is deeper than the default range)
        let home = sim.home;
        let mut vcfg = VehicleConfig::new(links, sim);
        vcfg.pace = Pace::Max;
        vcfg.lockstep = Some(Duration::from_millis(200));
        vcfg.duration_s = Some(sim_s);
        vcfg.mission = Some(auv_sitl::sim::table1_mission(&home).expect("Table 1 mission"));
        vcfg.start_mission = true;
        let vehicle = auv_sitl::vehicle::spawn(vcfg).await.expect("vehicle spawn");
        let upstream = vehicle.local_addr(0).expect("vehicle port");
        let faults = Faults { loss, ..Default::default() };
        let p = proxy::start(upstream, faults, faults, 11).await;
        let mut cfg = CompanionConfig::new(format!("udpout:{}", p.addr).parse().expect("url"));
        cfg.vehicle = vehicle_file();
        cfg.params = Some(parm.clone());
        cfg.core.lockstep = true;
        let comp = companion::spawn(cfg).await.expect("companion spawn");
        let summary = tokio::time::timeout(Duration::from_secs(120), vehicle.wait()).await.expect("bounded").expect("summary");
        tokio::time::sleep(Duration::from_millis(300)).await; // the last tick's frames in flight
        let d = comp.stats().dvl;
        println!(
            "lockstep, SPD_VEL_SRC 1, {:.0} % loss: {} + {} datagrams dropped, {} ticks ended by the bound, {} resends; DVL {} samples, {} unlocked, {} repeats, {} rejected; state hash {:016x}",
            loss * 100.0,
            p.stats[0].dropped.load(Ordering::Relaxed),
            p.stats[1].dropped.load(Ordering::Relaxed),
            summary.lockstep_timeouts,
            summary.lockstep_resends,
            d.samples,
            d.unlocked,
            d.repeats,
            d.rejected,
            summary.state_hash
        );
        assert!(summary.sim_time_us >= 10_000_000, "{summary:?}");
        assert_eq!(d.rejected, 0, "{d:?}");
        runs.push((summary.lockstep_timeouts, summary.state_hash, d.samples + d.unlocked));
        comp.shutdown().await.expect("shutdown");
    }
    let _ = std::fs::remove_file(&parm);
    assert!(runs[0].2 >= 50, "10 s of a 5 Hz DVL: {} samples", runs[0].2);
    let mut compared = 0;
    for (k, loss) in [(1, "5 %"), (2, "30 %")] {
        if runs[k].0 == 0 {
            assert_eq!(runs[k].2, runs[0].2, "{loss} loss: DVL samples lost");
            assert_eq!(runs[k].1, runs[0].1, "{loss} loss: the final state differs from the lossless run's");
            compared += 1;
        }
    }
    assert!(compared > 0, "every lossy run waited out a bound: {runs:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn free_run_through_10_percent_duplication_and_reordering() {
    // a datagram held back arrives after the next one: an ATTITUDE behind a newer one is rejected
    // as going back in time (counted), a duplicate is counted and not stepped
    free_run(Faults { dup: 0.10, reorder: 0.10, ..Default::default() }, 0.8).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn lockstep_through_10_percent_duplication_and_reordering() {
    let sim_s = 10.0;
    let vehicle = start_vehicle(Pace::Max, Some(Duration::from_millis(200)), sim_s).await;
    let f = Faults { dup: 0.10, reorder: 0.10, ..Default::default() };
    let (p, comp) = through(&vehicle, f, 13, true).await;
    let summary = tokio::time::timeout(Duration::from_secs(120), vehicle.wait()).await.expect("bounded").expect("summary");
    let s = comp.stats();
    let (up, down) = (p.stats[UP].get(), p.stats[DOWN].get());
    println!(
        "lockstep, 10 % dup + 10 % reordering: {sim_s} s simulated in {:.2} s; {} ticks ended by the 200 ms bound; up {up:?}, down {down:?} (seen, dropped, cut, dup, held); companion {s:?}",
        summary.wall_s, summary.lockstep_timeouts
    );
    println!(
        "figure: lockstep, 10 % duplication and reordering | ticks waited out (200 ms bound) / wall time for 10 s | {} / {:.2} s",
        summary.lockstep_timeouts, summary.wall_s
    );
    assert!(summary.sim_time_us >= 9_900_000, "{summary:?}");
    assert!(down[4] > 0 && up[4] > 0 && down[3] > 0, "the proxy reordered and duplicated both ways");
    // a held ATTITUDE or setpoint is released with the next datagram or after 50 ms, or the tick is
    // resent: never the 200 ms bound
    assert!(summary.lockstep_timeouts <= 2, "{summary:?}");
    assert!(s.control_steps as f64 >= 0.99 * sim_s * 50.0 && s.stale_events == 0, "{s:?}");
    comp.shutdown().await.expect("shutdown");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn lockstep_runs_on_without_a_dead_companion() {
    let sim_s = 60.0;
    let vehicle = start_vehicle(Pace::Max, Some(Duration::from_millis(200)), sim_s).await;
    let (_p, comp) = through(&vehicle, Faults::default(), 3, true).await;
    // let it fly a few seconds of simulated time, then kill it
    tokio::time::sleep(Duration::from_millis(50)).await;
    comp.kill();
    let t0 = Instant::now();
    let summary = tokio::time::timeout(Duration::from_secs(60), vehicle.wait()).await.expect("bounded").expect("summary");
    println!(
        "companion killed: the rest of {sim_s} s simulated in {:?}, {} ticks waited out the bound",
        t0.elapsed(),
        summary.lockstep_timeouts
    );
    assert!(summary.sim_time_us >= 59_900_000, "{summary:?}");
    // declared absent after 25 ticks (5 s of wall time), then no more waiting
    assert!(summary.lockstep_timeouts <= 30, "{summary:?}");
}

// ---------------------------------------------------------------------------------------------
// The rest of the suite: the proxy itself, a companion and a vehicle killed and
// restarted, the mission and parameters through 30 % loss, spoofed telemetry and setpoints, and a
// whole mission through 5 % loss. Every figure is printed as a `figure:` line.

/// The vehicle's SP_TIMEOUT_S default (`sitl/src/autopilot/params.rs`): a companion setpoint stream
/// silent this long (simulated time) hands the speed back to the vehicle's own control.
const SP_TIMEOUT_S: f64 = 1.0;

/// The setpoint-stream timeout the vehicle applies: SP_TIMEOUT_S, raised to its wall-time floor when
/// paced by the wall clock without lockstep (`auv_sitl::vehicle::stream_timeout_floor_s`).
fn timeout_in_force(pace: Pace, lockstep: bool) -> f64 {
    SP_TIMEOUT_S.max(auv_sitl::vehicle::stream_timeout_floor_s(pace, lockstep))
}
/// One control period at 50 Hz [s].
const CONTROL_PERIOD_S: f64 = 0.02;

/// The companion's SPD_NAV_TMO_S default (wall time without telemetry before it stops commanding).
fn nav_timeout() -> Duration {
    Duration::from_secs_f64(auvspeed::params::get(&auvspeed::params::defaults(), auvspeed::params::P::SPD_NAV_TMO_S))
}

/// Which mission the vehicle flies from t = 0.
#[derive(Clone, Copy)]
enum Flight {
    Table1,
    /// The short mission of `tests/common` (340 m north, 120 m east, down to 20 m and up), written
    /// to a file of this name.
    Short(&'static str),
}

fn mission_items(f: Flight) -> Vec<MissionItem> {
    match f {
        Flight::Table1 => auv_sitl::sim::table1_mission(&auv_sitl::sim::DEFAULT_HOME).expect("Table 1 mission"),
        Flight::Short(name) => common::short_mission(name),
    }
}

/// A vehicle flying `flight` from t = 0, keeping one truth row per control period in memory.
fn vehicle_config(links: Vec<LinkSpec>, pace: Pace, lockstep: Option<Duration>, duration_s: Option<f64>, flight: Flight) -> VehicleConfig {
    let mut sim = VehicleConfig::default_sim(vehicle_file());
    sim.truth_memory = true;
    sim.truth_log_every = 2; // 100 Hz physics: a row per 50 Hz control period
    let mut cfg = VehicleConfig::new(links, sim);
    cfg.pace = pace;
    cfg.lockstep = lockstep;
    cfg.duration_s = duration_s;
    cfg.mission = Some(mission_items(flight));
    cfg.start_mission = true;
    if pace == Pace::Max {
        cfg.max_stream_wall_hz = Some(50.0); // as `auv-sitl --speedup max`
    }
    cfg
}

fn companion_cfg(url: &str, lockstep: bool) -> CompanionConfig {
    let mut cfg = CompanionConfig::new(url.parse::<ConnectUrl>().expect("url"));
    cfg.vehicle = vehicle_file();
    cfg.core.lockstep = lockstep;
    cfg
}

fn udpin() -> LinkSpec {
    LinkSpec::UdpIn("127.0.0.1:0".into())
}

/// Polls `f` every 10 ms until it holds; panics with `what` after `within`.
async fn wait_until(within: Duration, what: &str, mut f: impl FnMut() -> bool) -> Duration {
    let t0 = Instant::now();
    while !f() {
        assert!(t0.elapsed() < within, "not within {within:?}: {what}");
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    t0.elapsed()
}

fn figure(scenario: &str, what: &str, value: String) {
    println!("figure: {scenario} | {what} | {value}");
}

/// The vehicle's speed authority over a run, from its truth rows (one per control period).
struct Authority {
    t: Vec<f64>,
    source: Vec<f64>,
    sp_time: Vec<f64>,
    thrust: Vec<f64>,
    seq: Vec<f64>,
    state: Vec<f64>,
    mode: Vec<f64>,
    u: Vec<f64>,
}

impl Authority {
    fn of(rows: &[TruthRow]) -> Self {
        let c = |n| common::truth_col(rows, n);
        Authority {
            t: c("time_s"),
            source: c("speed_source"),
            sp_time: c("sp_time_s"),
            thrust: c("thrust_cmd_n"),
            seq: c("mission_seq"),
            state: c("mission_state"),
            mode: c("mode"),
            u: c("u"),
        }
    }
    /// Rows where the companion lost the authority in MISSION mode (the stale-setpoint failsafe).
    fn fallbacks(&self) -> Vec<usize> {
        (1..self.t.len())
            .filter(|&i| self.source[i - 1] == 1.0 && self.source[i] == 0.0 && self.mode[i] == f64::from(truth_mode::MISSION))
            .collect()
    }
    /// Rows where the companion took the authority.
    fn takeovers(&self) -> Vec<usize> {
        (1..self.t.len()).filter(|&i| self.source[i - 1] == 0.0 && self.source[i] == 1.0).collect()
    }
    /// Simulated time from the last setpoint received to the fallback at row `i`.
    fn failsafe_delay(&self, i: usize) -> f64 {
        self.t[i] - self.sp_time[i]
    }
    /// Share of rows from `from` on in which the companion holds the authority.
    fn companion_share(&self, from: usize) -> f64 {
        let n = self.t.len().saturating_sub(from).max(1);
        self.source[from..].iter().filter(|s| **s == 1.0).count() as f64 / n as f64
    }
    fn row_at(&self, t_s: f64) -> usize {
        self.t.iter().position(|t| *t >= t_s).unwrap_or(self.t.len() - 1)
    }
}

// ------------------------------------------------------------------------------ 1. the proxy

/// Datagrams numbered 0..n through a proxy with `f` on the way up, as the sink received them.
async fn through_proxy(f: Faults, seed: u64, n: u32) -> (Vec<u32>, [u64; 5]) {
    let sink = tokio::net::UdpSocket::bind("127.0.0.1:0").await.expect("sink");
    let p = proxy::start(sink.local_addr().expect("sink addr"), f, Faults::default(), seed).await;
    // read while they come: a socket buffer holds a few hundred datagrams only
    let reader = tokio::spawn(async move {
        let mut got = Vec::new();
        let mut buf = [0u8; 16];
        while let Ok(Ok(k)) = tokio::time::timeout(Duration::from_millis(500), sink.recv(&mut buf)).await {
            assert_eq!(k, 4);
            got.push(u32::from_le_bytes([buf[0], buf[1], buf[2], buf[3]]));
        }
        got
    });
    let src = tokio::net::UdpSocket::bind("127.0.0.1:0").await.expect("source");
    for i in 0..n {
        src.send_to(&i.to_le_bytes(), p.addr).await.expect("send");
        if i % 10 == 9 {
            tokio::time::sleep(Duration::from_millis(1)).await; // not faster than the sink reads
        }
    }
    (reader.await.expect("sink"), p.stats[UP].get())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_proxy_drops_duplicates_reorders_and_cuts_as_seeded() {
    let f = Faults { loss: 0.05, dup: 0.10, reorder: 0.10, ..Default::default() };
    let n = 1000;
    // a run the kernel dropped datagrams of (a loaded machine: a socket buffer full) is run again
    let clean = |(got, st): &(Vec<u32>, [u64; 5])| st[0] == u64::from(n) && got.len() as u64 == st[0] - st[1] + st[3];
    let mut runs = None;
    for attempt in 0..3 {
        let (a, b, c) = (through_proxy(f, 5, n).await, through_proxy(f, 5, n).await, through_proxy(f, 6, n).await);
        if clean(&a) && clean(&b) && clean(&c) {
            runs = Some((a, b, c));
            break;
        }
        println!("attempt {attempt}: the kernel dropped datagrams: {:?} {:?} {:?}", a.1, b.1, c.1);
    }
    let ((a, sa), b, (c, _)) = runs.expect("three clean runs in three attempts");
    let [_, dropped, _, duplicated, reordered] = sa;
    println!("proxy, {n} datagrams at 5 % loss, 10 % dup, 10 % reorder: {dropped} dropped, {duplicated} duplicated, {reordered} held back");
    assert_eq!((a.clone(), sa), b, "the same seed, the same faults");
    assert_ne!(a, c, "another seed, other faults");
    assert!((25..=80).contains(&dropped) && (60..=135).contains(&duplicated) && (50..=125).contains(&reordered), "{sa:?}");
    let swaps = a.windows(2).filter(|w| w[1] < w[0]).count();
    assert!(swaps as u64 >= reordered * 9 / 10, "held datagrams come after the next one: {swaps} inversions");
    // a one-way cut drops everything of its direction for its window, then lifts
    let sink = tokio::net::UdpSocket::bind("127.0.0.1:0").await.expect("sink");
    let p = proxy::start(sink.local_addr().expect("addr"), Faults::default(), Faults::default(), 1).await;
    let src = tokio::net::UdpSocket::bind("127.0.0.1:0").await.expect("source");
    let lift = p.cut_for(UP, Duration::from_millis(200));
    src.send_to(b"cut", p.addr).await.expect("send");
    let mut buf = [0u8; 8];
    assert!(tokio::time::timeout(Duration::from_millis(100), sink.recv(&mut buf)).await.is_err(), "nothing through the cut");
    lift.await.expect("lifted");
    src.send_to(b"ok", p.addr).await.expect("send");
    let n = tokio::time::timeout(Duration::from_secs(2), sink.recv(&mut buf)).await.expect("after the cut").expect("recv");
    assert_eq!(&buf[..n], b"ok");
    assert_eq!(p.stats[UP].get()[2], 1, "one datagram dropped by the cut");
}

// ------------------------------------------------------------ 2. companion killed and restarted

/// Checks the failsafe and the handover back in `a` around a companion killed at `killed_s`
/// (simulated); returns (failsafe delay, simulated time without the companion's authority).
fn check_handover(scenario: &str, a: &Authority, killed_s: f64, timeout_s: f64) -> (f64, f64) {
    let fb = a.fallbacks();
    let tk = a.takeovers();
    assert_eq!(fb.len(), 1, "{scenario}: one fallback, at the kill: at {:?} s", fb.iter().map(|&i| a.t[i]).collect::<Vec<_>>());
    let i = fb[0];
    let delay = a.failsafe_delay(i);
    // the stream is stale once the timeout in force passed since its last setpoint: at the next
    // control period
    assert!(
        (timeout_s..=timeout_s + 2.0 * CONTROL_PERIOD_S + 1e-6).contains(&delay),
        "{scenario}: the failsafe fired {delay:.3} s after the last setpoint (timeout {timeout_s} s)"
    );
    assert!(
        a.sp_time[i] <= killed_s + 0.1 && a.sp_time[i] >= killed_s - 1.0,
        "{scenario}: last setpoint at {} s, killed at {killed_s} s",
        a.sp_time[i]
    );
    let back = *tk.iter().find(|&&j| j > i).unwrap_or_else(|| panic!("{scenario}: the restarted companion never took the speed back"));
    // the vehicle flew on on its own speed control meanwhile
    let own = &a.u[i..back];
    let u_min = own.iter().copied().fold(f64::INFINITY, f64::min);
    // its own loop holds CRUISE_SPEED (2 m/s over ground by default) with no reverse thrust: flying faster than
    // that after the companion's 2.5 m/s it cuts the thrust to 0 until it has slowed down, and only then
    let cruise_mps = auv_sitl::autopilot::params::defaults().value(auv_sitl::autopilot::params::P::CRUISE_SPEED);
    let cut_while_slow = (i..back).filter(|&k| a.thrust[k] <= 0.0 && a.u[k] <= cruise_mps).count();
    let reverse = a.thrust[i..back].iter().filter(|t| **t < 0.0).count();
    assert!(
        u_min > 1.0 && cut_while_slow == 0 && reverse == 0,
        "{scenario}: flying on its own: u ≥ {u_min:.2} m/s; rows without thrust at ≤ {cruise_mps} m/s {cut_while_slow}, with reverse thrust {reverse}"
    );
    // and the restarted companion kept it to the end
    let share = a.companion_share(back);
    assert!(share >= 0.99, "{scenario}: companion authority after the restart {:.1} % of the control periods", share * 100.0);
    let seq_kill = a.seq[a.row_at(killed_s)];
    let seq_end = *a.seq.last().expect("rows");
    assert!(seq_end > seq_kill, "{scenario}: the mission progressed: item {seq_kill} at the kill, {seq_end} at the end");
    let without = a.t[back] - a.t[i];
    figure(scenario, &format!("failsafe after the last setpoint (timeout in force {timeout_s} s)"), format!("{delay:.2} s simulated"));
    figure(scenario, "own speed control until the restarted companion took over", format!("{without:.1} s simulated, u ≥ {u_min:.2} m/s"));
    figure(scenario, "companion authority after the restart", format!("{:.1} % of control periods", share * 100.0));
    figure(scenario, "mission item at the kill → at the end", format!("{seq_kill} → {seq_end}"));
    (delay, without)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn free_run_companion_killed_and_restarted_hands_the_speed_over_and_back() {
    let scenario = "free-run, companion killed 10 s and restarted (5 % loss)";
    let sim_s = 60.0;
    let cfg = vehicle_config(vec![udpin()], Pace::RealTime(10.0), None, Some(sim_s), Flight::Short("fi-kill-free.waypoints"));
    let vehicle = auv_sitl::vehicle::spawn(cfg).await.expect("vehicle");
    let loss = Faults { loss: 0.05, ..Default::default() };
    let p = proxy::start(vehicle.local_addr(0).expect("port"), loss, loss, 21).await;
    let url = format!("udpout:{}", p.addr);
    let first = companion::spawn(companion_cfg(&url, false)).await.expect("companion");
    wait_until(Duration::from_secs(30), "15 s simulated on the companion", || {
        first.snapshot().last.is_some_and(|l| l.time_boot_ms >= 15_000)
    })
    .await;
    let killed_s = f64::from(first.snapshot().last.expect("output").time_boot_ms) * 1e-3;
    first.kill();
    // about 10 s of simulated time (1 s of wall time at --speedup 10) without a companion
    tokio::time::sleep(Duration::from_secs(1)).await;
    let second = companion::spawn(companion_cfg(&url, false)).await.expect("companion restarted");
    let summary = tokio::time::timeout(Duration::from_secs(60), vehicle.wait()).await.expect("bounded").expect("summary");
    let s2 = second.stats();
    second.shutdown().await.expect("shutdown");
    println!("restarted companion: {s2:?}");
    let a = Authority::of(&summary.truth);
    // at --speedup 10 without lockstep the vehicle raises SP_TIMEOUT_S to 0.25 s of wall time
    check_handover(scenario, &a, killed_s, timeout_in_force(Pace::RealTime(10.0), false));
    // the restarted companion estimates and commands as the first did
    assert_eq!(s2.stale_events, 0, "{s2:?}");
    assert!(s2.setpoints_sent >= 500 && s2.observer_updates as f64 >= 0.95 * s2.control_steps as f64, "{s2:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn lockstep_companion_killed_and_restarted_hands_the_speed_over_and_back() {
    let scenario = "lockstep, companion killed and restarted";
    let wait = Duration::from_millis(100);
    let cfg = vehicle_config(vec![udpin(), udpin()], Pace::Max, Some(wait), Some(2400.0), Flight::Table1);
    let vehicle = auv_sitl::vehicle::spawn(cfg).await.expect("vehicle");
    let p = proxy::start(vehicle.local_addr(0).expect("port"), Faults::default(), Faults::default(), 22).await;
    let url = format!("udpout:{}", p.addr);
    let mut gcs = Gcs::bind_loopback(255, 190).await.expect("gcs");
    gcs.set_peer(vehicle.local_addr(1).expect("gcs port"));
    gcs.set_heartbeat_interval(Some(Duration::from_millis(500)));
    let first = companion::spawn(companion_cfg(&url, true)).await.expect("companion");
    wait_until(Duration::from_secs(30), "5 s simulated on the companion", || first.stats().setpoints_sent >= 250).await;
    let killed_ms = first.snapshot().last.expect("output").time_boot_ms;
    first.kill();
    let t_kill = Instant::now();
    // the vehicle waits out ABSENT_AFTER ticks of `wait`, then runs on its own: restart once the
    // ground station sees it past the failsafe (simulated time)
    let past = gcs
        .wait_for(Duration::from_secs(30), |rx| match &rx.msg {
            Some(MavMessage::ATTITUDE(at)) if rx.is_from((1, 1)) && at.time_boot_ms >= killed_ms + 2000 => Some(at.time_boot_ms),
            _ => None,
        })
        .await
        .expect("gcs")
        .expect("the vehicle runs on without its companion");
    let absent_wall = t_kill.elapsed();
    let second = companion::spawn(companion_cfg(&url, true)).await.expect("companion restarted");
    wait_until(Duration::from_secs(30), "5 s simulated on the restarted companion", || second.stats().setpoints_sent >= 250).await;
    let summary = vehicle.shutdown().await.expect("summary");
    let s2 = second.stats();
    second.shutdown().await.expect("shutdown");
    println!(
        "vehicle ran past t = {past} ms after {absent_wall:?}; {} lockstep timeouts; restarted companion {s2:?}",
        summary.lockstep_timeouts
    );
    let a = Authority::of(&summary.truth);
    check_handover(scenario, &a, f64::from(killed_ms) * 1e-3, timeout_in_force(Pace::Max, true));
    figure(scenario, "ticks waited out by the vehicle (bound 100 ms)", format!("{}", summary.lockstep_timeouts));
    // 25 ticks to declare the companion absent, then a few while the restarted companion works
    // through the ticks sent meanwhile: fewer than another 25 (in a row, it would be absent again)
    assert!(summary.lockstep_timeouts <= 50, "{} ticks waited out", summary.lockstep_timeouts);
    assert!(s2.observer_updates as f64 >= 0.95 * s2.control_steps as f64, "{s2:?}");
    // When the ticks the restarted companion read jump more than 1 s from the tick the vehicle then
    // waits on, the vehicle's resends of that tick confirm the new timeline (in lockstep a repeated
    // tick counts): no stale spell at the rejoin
    figure(
        scenario,
        "restarted companion: samples rejected, stale events at the rejoin",
        format!("{}, {}", s2.rejected_samples, s2.stale_events),
    );
    assert_eq!(s2.stale_events, 0, "{s2:?}");
}

// ------------------------------------------------------------- 3. vehicle killed and restarted

/// A vehicle bound to the same addresses as the one before it (whose sockets may take a moment to
/// close).
async fn respawn(cfg: VehicleConfig) -> VehicleHandle {
    let t0 = Instant::now();
    loop {
        match auv_sitl::vehicle::spawn(cfg.clone()).await {
            Ok(v) => return v,
            Err(e) if t0.elapsed() < Duration::from_secs(5) => {
                println!("respawn: {e}; again");
                tokio::time::sleep(Duration::from_millis(100)).await;
            }
            Err(e) => panic!("the vehicle cannot bind its old addresses: {e}"),
        }
    }
}

fn statustext(m: &MavMessage) -> Option<String> {
    match m {
        MavMessage::STATUSTEXT(s) => s.text.to_str().ok().map(str::to_string),
        _ => None,
    }
}

async fn vehicle_killed_and_restarted(tcp: bool, lockstep: bool) {
    let scenario = match (tcp, lockstep) {
        (true, _) => "vehicle killed and restarted, TCP",
        (false, false) => "vehicle killed and restarted, UDP (5 % loss)",
        (false, true) => "vehicle killed and restarted, lockstep, UDP (5 % loss)",
    };
    let first_link = if tcp { LinkSpec::TcpIn("127.0.0.1:0".into()) } else { udpin() };
    let (pace, bound) = if lockstep { (Pace::Max, Some(Duration::from_millis(100))) } else { (Pace::RealTime(10.0), None) };
    let cfg = vehicle_config(vec![first_link, udpin()], pace, bound, None, Flight::Table1);
    let v1 = auv_sitl::vehicle::spawn(cfg.clone()).await.expect("vehicle");
    let (cport, gport) = (v1.local_addr(0).expect("companion port"), v1.local_addr(1).expect("gcs port"));
    let mut again = cfg;
    again.links =
        vec![if tcp { LinkSpec::TcpIn(cport.to_string()) } else { LinkSpec::UdpIn(cport.to_string()) }, LinkSpec::UdpIn(gport.to_string())];
    let loss = Faults { loss: 0.05, ..Default::default() };
    let p = proxy::start(cport, loss, loss, 23).await;
    let url = if tcp { format!("tcpout:{cport}") } else { format!("udpout:{}", p.addr) };
    let comp = companion::spawn(companion_cfg(&url, lockstep)).await.expect("companion");
    let mut gcs = Gcs::bind_loopback(255, 190).await.expect("gcs");
    gcs.set_peer(gport);
    gcs.set_heartbeat_interval(Some(Duration::from_millis(500)));
    gcs.wait_vehicle(10, Duration::from_millis(500)).await.expect("the ground station sees the vehicle");
    wait_until(Duration::from_secs(30), "30 s simulated on the companion", || {
        comp.snapshot().last.is_some_and(|l| l.time_boot_ms >= 30_000)
    })
    .await;
    let before = comp.stats();
    let s1 = v1.shutdown().await.expect("summary");
    let t_kill = Instant::now();
    // what the ground station has not read yet is the old vehicle's
    while gcs.recv(Duration::from_millis(100)).await.expect("gcs").is_some() {}
    wait_until(Duration::from_secs(10), "the companion sees the vehicle gone", || comp.snapshot().state == Some(LinkState::Stale)).await;
    let stale_after = t_kill.elapsed();
    let at_stale = comp.stats();
    tokio::time::sleep(Duration::from_millis(500)).await;
    let quiet = comp.stats();
    println!("vehicle stopped at {:.1} s simulated; companion stale after {stale_after:?}: {at_stale:?}", s1.sim_time_us as f64 * 1e-6);
    assert_eq!(quiet.setpoints_sent, at_stale.setpoints_sent, "{scenario}: no setpoints to a dead vehicle");
    assert_eq!(at_stale.stale_events, before.stale_events + 1, "{at_stale:?}");
    // SPD_NAV_TMO_S of wall time, and not much more (a loaded machine: a wide margin)
    assert!(
        stale_after + Duration::from_millis(100) >= nav_timeout() && stale_after <= nav_timeout() + Duration::from_secs(2),
        "{scenario}: stale after {stale_after:?}"
    );
    // the vehicle comes back on the same addresses, its clock from 0
    let v2 = respawn(again).await;
    let t_up = Instant::now();
    // the ground station sees the restarted vehicle (its clock from 0) and the companion live on it
    gcs.wait_vehicle(10, Duration::from_millis(300)).await.expect("the ground station sees the restarted vehicle");
    let mut seen = None;
    let live = gcs
        .wait_for(Duration::from_secs(15), |rx| {
            if let Some(MavMessage::ATTITUDE(at)) = &rx.msg
                && rx.is_from((1, 1))
            {
                seen.get_or_insert(at.time_boot_ms);
            }
            rx.msg.as_ref().and_then(statustext).filter(|t| rx.is_from((1, 1)) && t.contains("companion speed setpoints live"))
        })
        .await
        .expect("gcs");
    assert!(live.is_some(), "{scenario}: the restarted vehicle does not report the companion live");
    let seen = seen.unwrap_or_else(|| panic!("{scenario}: no telemetry from the restarted vehicle at the ground station"));
    wait_until(Duration::from_secs(20), "the companion commands the restarted vehicle", || {
        let s = comp.stats();
        s.resumes > at_stale.resumes && s.setpoints_sent >= at_stale.setpoints_sent + 100
    })
    .await;
    let resumed_after = t_up.elapsed();
    let t_new = comp.snapshot().last.expect("output").time_boot_ms;
    // the companion's time base is the new vehicle's clock: behind where the old one stopped
    let old_end_ms = (s1.sim_time_us / 1000) as u32;
    assert!(
        seen < 5_000 && t_new < old_end_ms,
        "{scenario}: companion at {t_new} ms, the new vehicle first seen at {seen} ms, the old one stopped at {old_end_ms} ms"
    );
    let s2 = v2.shutdown().await.expect("summary");
    let after = comp.stats();
    comp.shutdown().await.expect("shutdown");
    println!("companion: {after:?}");
    let a = Authority::of(&s2.truth);
    let share = a.companion_share(a.takeovers().first().copied().unwrap_or(0));
    assert!(share >= 0.99, "{scenario}: companion authority on the restarted vehicle {:.1} %", share * 100.0);
    if tcp {
        assert!(after.link_losses >= 1 && after.reconnects >= 1, "{scenario}: the TCP link was lost and reopened: {after:?}");
    }
    figure(scenario, "companion stale after the vehicle stopped (SPD_NAV_TMO_S 1 s)", format!("{:.2} s wall", stale_after.as_secs_f64()));
    figure(
        scenario,
        "companion live on the restarted vehicle (100 setpoints) after it came up",
        format!("{:.2} s wall", resumed_after.as_secs_f64()),
    );
    figure(scenario, "companion authority on the restarted vehicle", format!("{:.1} % of control periods", share * 100.0));
    if tcp {
        figure(scenario, "TCP link losses / reconnection attempts", format!("{} / {}", after.link_losses, after.reconnects));
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn vehicle_killed_and_restarted_over_udp() {
    vehicle_killed_and_restarted(false, false).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn vehicle_killed_and_restarted_over_tcp() {
    vehicle_killed_and_restarted(true, false).await;
}

/// In lockstep the restarted vehicle holds t = 0 for the companion: the companion, stale, takes
/// the new timeline at once and answers; the vehicle does not run without it.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn vehicle_killed_and_restarted_in_lockstep() {
    vehicle_killed_and_restarted(false, true).await;
}

// ----------------------------------------------- 4. nothing lost: mission and parameters, 30 % loss

/// A ground station that retries as QGC does: the mission upload resends MISSION_COUNT until the
/// first request comes and answers every MISSION_REQUEST_INT (the vehicle re-requests a lost item
/// after 1 s, 5 times); the result of the final MISSION_ACK, None if none arrived. With `cut`, the
/// vehicle → station direction is cut for 8 s once item `cut.1` has been requested.
async fn upload_lossy(g: &mut Gcs, items: &[MissionItem], cut: Option<(&Proxy, u16)>) -> Option<u8> {
    enum Next {
        Request(u16),
        Ack(u8),
    }
    let count = MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
        count: items.len() as u16,
        target_system: 1,
        target_component: 1,
        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        opaque_id: 0,
    });
    let mut started = false;
    let mut silent = Duration::ZERO;
    g.send(&count).await.expect("send");
    loop {
        let step = Duration::from_millis(1500);
        let next = g
            .wait_for(step, |rx| {
                if !rx.is_from((1, 1)) {
                    return None;
                }
                match &rx.msg {
                    Some(MavMessage::MISSION_REQUEST_INT(r)) if r.target_system == 255 => Some(Next::Request(r.seq)),
                    _ if rx.frame.msgid == 47 => {
                        let p = rx.frame.payload_padded(4);
                        (p[0] == 255 && p[1] == 190).then_some(Next::Ack(p[2]))
                    }
                    _ => None,
                }
            })
            .await
            .expect("gcs");
        match next {
            Some(Next::Ack(code)) => return Some(code),
            Some(Next::Request(seq)) => {
                started = true;
                silent = Duration::ZERO;
                if let Some((p, at)) = cut
                    && seq == at
                    && !p.cut[DOWN].load(Ordering::SeqCst)
                {
                    drop(p.cut_for(DOWN, Duration::from_secs(8)));
                }
                let bytes = items[usize::from(seq)].mission_item_int(&mut g.enc, (1, 1));
                g.send_bytes(&bytes).await.expect("send");
            }
            None if !started => g.send(&count).await.expect("send"),
            None => {
                // the vehicle gives up after 5 re-requests 1 s apart
                silent += step;
                if silent >= Duration::from_secs(7) {
                    return None;
                }
            }
        }
    }
}

/// The vehicle's mission, downloaded with a retry per request (a lost request or answer costs 300 ms).
async fn download(g: &mut Gcs) -> Vec<MissionItem> {
    let req = MavMessage::MISSION_REQUEST_LIST(MISSION_REQUEST_LIST_DATA {
        target_system: 1,
        target_component: 1,
        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
    });
    let me = g.enc.sysid;
    let mut count = None;
    for _ in 0..30 {
        g.send(&req).await.expect("send");
        count = g
            .wait_for(Duration::from_millis(300), |rx| match &rx.msg {
                Some(MavMessage::MISSION_COUNT(c)) if rx.is_from((1, 1)) && c.target_system == me => Some(c.count),
                _ => None,
            })
            .await
            .expect("gcs");
        if count.is_some() {
            break;
        }
    }
    let count = count.expect("MISSION_COUNT");
    let mut out = Vec::new();
    for seq in 0..count {
        let r = MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
            seq,
            target_system: 1,
            target_component: 1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        });
        let mut item = None;
        for _ in 0..30 {
            g.send(&r).await.expect("send");
            item = g
                .wait_for(Duration::from_millis(300), |rx| {
                    let p = rx.frame.payload_padded(38);
                    (rx.frame.msgid == 73 && rx.is_from((1, 1)) && u16::from_le_bytes([p[28], p[29]]) == seq)
                        .then(|| MissionItem::from_item_int_payload(&p).expect("a padded payload"))
                })
                .await
                .expect("gcs");
            if item.is_some() {
                break;
            }
        }
        out.push(item.unwrap_or_else(|| panic!("mission item {seq}")));
    }
    let ack = MavMessage::MISSION_ACK(MISSION_ACK_DATA { target_system: 1, target_component: 1, ..Default::default() });
    g.send(&ack).await.expect("send");
    out
}

fn param_of(target: (u8, u8), name: &str) -> impl Fn(&auv_mavlink::gcs::Rx) -> Option<f32> + '_ {
    move |rx| match &rx.msg {
        Some(MavMessage::PARAM_VALUE(p)) if rx.is_from(target) && p.param_id.to_str() == Ok(name) => Some(p.param_value),
        _ => None,
    }
}

/// Reads and discards what arrives for `d`.
async fn drain(g: &mut Gcs, d: Duration) {
    let _ = g.wait_for(d, |_| None::<()>).await.expect("gcs");
}

/// PARAM_SET, resent until its PARAM_VALUE echo arrives (at most `tries`): the value echoed.
async fn param_set_lossy(g: &mut Gcs, target: (u8, u8), name: &str, v: f32, tries: u32) -> Option<f32> {
    let set = MavMessage::PARAM_SET(PARAM_SET_DATA {
        param_value: v,
        target_system: target.0,
        target_component: target.1,
        param_id: CharArray::from(name),
        param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
    });
    for _ in 0..tries {
        g.send(&set).await.expect("send");
        if let Some(echo) = g.wait_for(Duration::from_millis(400), param_of(target, name)).await.expect("gcs") {
            return Some(echo);
        }
    }
    None
}

type Table = std::collections::BTreeMap<u16, (String, f32)>;

/// Notes a PARAM_VALUE of `target` in `got` (by index); true once the table is whole.
fn note_param(rx: &auv_mavlink::gcs::Rx, target: (u8, u8), got: &mut Table, count: &mut Option<u16>) -> bool {
    if let Some(MavMessage::PARAM_VALUE(p)) = &rx.msg
        && rx.is_from(target)
        && let Ok(name) = p.param_id.to_str()
    {
        *count = Some(p.param_count);
        got.insert(p.param_index, (name.to_string(), p.param_value));
    }
    count.is_some_and(|n| got.len() >= usize::from(n))
}

/// Every parameter of `target`: PARAM_REQUEST_LIST, then PARAM_REQUEST_READ of each index missing
/// (what the station had not read is drained first: a full socket buffer drops what comes next).
async fn param_table(g: &mut Gcs, target: (u8, u8)) -> std::collections::BTreeMap<String, f32> {
    drain(g, Duration::from_millis(200)).await;
    let mut got = Table::new();
    let mut count = None;
    for _ in 0..5 {
        g.send(&MavMessage::PARAM_REQUEST_LIST(PARAM_REQUEST_LIST_DATA { target_system: target.0, target_component: target.1 }))
            .await
            .expect("send");
        let _ = g.wait_for(Duration::from_secs(2), |rx| note_param(rx, target, &mut got, &mut count).then_some(())).await.expect("gcs");
        if count.is_some() {
            break;
        }
    }
    let n = count.unwrap_or_else(|| panic!("no PARAM_VALUE from {target:?}"));
    for index in 0..n {
        for _ in 0..10 {
            if got.contains_key(&index) {
                break;
            }
            let read = MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
                param_index: index as i16,
                target_system: target.0,
                target_component: target.1,
                param_id: CharArray::from(""),
            });
            g.send(&read).await.expect("send");
            let _ = g
                .wait_for(Duration::from_millis(300), |rx| {
                    (note_param(rx, target, &mut got, &mut count) || got.contains_key(&index)).then_some(())
                })
                .await
                .expect("gcs");
        }
    }
    assert_eq!(got.len(), usize::from(n), "the whole table of {target:?}");
    got.into_values().collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn mission_and_parameters_through_30_percent_loss_are_all_or_nothing() {
    let scenario = "mission and parameters through 30 % loss";
    // link 0 the companion, 1 the station behind the lossy proxy, 2 a second station that checks
    let cfg = vehicle_config(vec![udpin(), udpin(), udpin()], Pace::RealTime(5.0), None, None, Flight::Table1);
    let vehicle = auv_sitl::vehicle::spawn(cfg).await.expect("vehicle");
    let comp =
        companion::spawn(companion_cfg(&format!("udpout:{}", vehicle.local_addr(0).expect("port")), false)).await.expect("companion");
    let lossy = Faults { loss: 0.30, ..Default::default() };
    let p = proxy::start(vehicle.local_addr(1).expect("port"), lossy, lossy, 31).await;
    let mut g = Gcs::bind_loopback(255, 190).await.expect("gcs");
    g.set_peer(p.addr);
    g.set_heartbeat_interval(Some(Duration::from_millis(500)));
    let mut check = Gcs::bind_loopback(250, 190).await.expect("gcs");
    check.set_peer(vehicle.local_addr(2).expect("port"));
    check.wait_vehicle(10, Duration::from_millis(500)).await.expect("vehicle");
    g.wait_vehicle(20, Duration::from_millis(500)).await.expect("vehicle through the proxy");

    let table1 = mission_items(Flight::Table1);
    let short = mission_items(Flight::Short("fi-lossy.waypoints"));
    let mut held_before = download(&mut check).await;
    assert_eq!(held_before, table1, "the mission at start");
    let t0 = Instant::now();
    let mut outcomes = Vec::new();
    let mut sizes = Vec::new();
    // two uploads through the loss, then one with the answers cut for 8 s at item 3; each round
    // uploads the mission the vehicle does not hold (a refused round leaves the old one, and the
    // next round must still change something for "keeps the old mission" to mean anything)
    for (round, cut) in [None, None, Some(3)].into_iter().enumerate() {
        let (new, old) = if held_before == short { (&table1, &short) } else { (&short, &table1) };
        assert_eq!(held_before, *old, "round {round}: the vehicle holds one of the two missions");
        sizes.push(new.len().to_string());
        let t = Instant::now();
        let r = upload_lossy(&mut g, new, cut.map(|at| (&p, at))).await;
        let held = download(&mut check).await;
        let which = if held == *new {
            "new"
        } else if held == *old {
            "old"
        } else {
            panic!("round {round}: the vehicle holds neither mission: {held:?}")
        };
        held_before = held;
        println!(
            "round {round}: upload of {} items: MISSION_ACK {r:?} after {:.1} s; the vehicle holds the {which} mission",
            new.len(),
            t.elapsed().as_secs_f64()
        );
        match r {
            Some(0) => assert_eq!(which, "new", "round {round}: accepted, so the new mission"),
            Some(_) => assert_eq!(which, "old", "round {round}: refused or cancelled, so the old mission intact"),
            None => {}
        }
        if cut.is_some() {
            assert_eq!(which, "old", "round {round}: an upload cut off mid-way keeps the old mission");
        }
        outcomes.push(format!("{}:{which}", r.map_or("no ACK".to_string(), |c| format!("ACK {c}"))));
        // the station reads the vehicle's answers again before the next round
        while p.cut[DOWN].load(Ordering::SeqCst) {
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    }
    assert!(outcomes.iter().take(2).any(|o| o.ends_with(":new")), "at least one upload got through 30 % loss: {outcomes:?}");
    figure(scenario, &format!("3 uploads ({} items; the 3rd cut at item 3): ACK and mission held", sizes.join(", ")), outcomes.join(", "));
    figure(scenario, "mission rounds, wall time", format!("{:.1} s", t0.elapsed().as_secs_f64()));

    // a parameter of the vehicle and one of the companion (through the vehicle's router)
    for (target, name, step) in [((1, 1), "CRUISE_SPEED", 0.25f32), ((1, 191), "SPD_CRUISE", 0.2)] {
        let before = param_table(&mut check, target).await;
        let old = before[name];
        let new = old + step;
        // the list's PARAM_VALUEs went to every endpoint (the router): not an echo of the set
        drain(&mut g, Duration::from_millis(300)).await;
        let echo = param_set_lossy(&mut g, target, name, new, 6).await;
        let after = param_table(&mut check, target).await;
        let changed: Vec<&String> = before.keys().filter(|k| before[*k] != after[*k]).collect();
        println!("{target:?} {name}: {old} → set {new}: echo {echo:?}, now {}; changed {changed:?}", after[name]);
        assert_eq!(before.len(), after.len());
        assert!(changed.iter().all(|k| k.as_str() == name), "only {name} may change: {changed:?}");
        match echo {
            Some(v) => assert_eq!((v, after[name]), (new, new), "set and read back"),
            None => assert!(after[name] == old || after[name] == new),
        }
        figure(
            scenario,
            &format!("PARAM_SET {name} ({}/{}) through the loss", target.0, target.1),
            format!("echo {echo:?}, read back {}, other parameters unchanged", after[name]),
        );
    }
    let [up, down] = &*p.stats;
    println!("proxy: up {:?}, down {:?} (seen, dropped, cut, dup, reordered)", up.get(), down.get());
    comp.shutdown().await.expect("shutdown");
    vehicle.shutdown().await.expect("summary");
}

// ------------------------------------------------------------ 6. spoofed telemetry and setpoints

/// What a rogue sends, every millisecond of wall time while the run lasts:
/// - to the companion's own port, as the vehicle (1/1): ATTITUDE pitched 0.5 rad and
///   LOCAL_POSITION_NED at 5 m/s, on a plausible clock (the companion's socket is `connect`ed to
///   its vehicle: the kernel drops them);
/// - to the vehicle's ground-station port, as the vehicle (1/1) the same telemetry (the router
///   ignores frames claiming its own id), and as a ground station (255/190) SET_ATTITUDE_TARGET
///   thrust_body = 1 and MANUAL_CONTROL x = 1000 (refused: not a companion);
/// - on the path (through the proxy's own socket, past any address filter): ATTITUDE with a NaN,
///   an ATTITUDE 35 days ahead, LOCAL_POSITION_NED with a NaN (rejected by the companion's checks).
async fn rogue(companion: std::net::SocketAddr, vehicle_gcs: std::net::SocketAddr, p: Arc<Proxy>, stop: Arc<AtomicBool>) -> u64 {
    let sock = tokio::net::UdpSocket::bind("127.0.0.1:0").await.expect("rogue");
    let mut as_vehicle = Encoder::new(1, 1);
    let mut as_gcs = Encoder::new(255, 190);
    let mut sent = 0u64;
    let mut k = 0u32;
    while !stop.load(Ordering::Relaxed) {
        k += 1;
        let t = k * 20;
        let att = |pitch: f32, t: u32| {
            MavMessage::ATTITUDE(ATTITUDE_DATA {
                time_boot_ms: t,
                roll: 0.0,
                pitch,
                yaw: 0.3,
                rollspeed: 0.0,
                pitchspeed: 0.0,
                yawspeed: 0.0,
            })
        };
        let lpn = |vx: f32, t: u32| {
            MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA { time_boot_ms: t, x: 0.0, y: 0.0, z: 5.0, vx, vy: 0.0, vz: 0.0 })
        };
        let telemetry = [as_vehicle.encode(&att(0.5, t)), as_vehicle.encode(&lpn(5.0, t))];
        for b in &telemetry {
            let _ = sock.send_to(b, companion).await;
            let _ = sock.send_to(b, vehicle_gcs).await;
        }
        let sp = MavMessage::SET_ATTITUDE_TARGET(SET_ATTITUDE_TARGET_DATA {
            time_boot_ms: t,
            type_mask: AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_THRUST_BODY_SET
                .union(AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE),
            thrust_body: [1.0, 0.0, 0.0],
            target_system: 1,
            target_component: 1,
            ..Default::default()
        });
        let mc =
            MavMessage::MANUAL_CONTROL(MANUAL_CONTROL_DATA { x: 1000, y: 0, z: 500, r: 0, buttons: 0, target: 1, ..Default::default() });
        let _ = sock.send_to(&as_gcs.encode(&sp), vehicle_gcs).await;
        let _ = sock.send_to(&as_gcs.encode(&mc), vehicle_gcs).await;
        if k.is_multiple_of(5) {
            let bad = [
                as_vehicle.encode(&att(f32::NAN, t)),
                as_vehicle.encode(&att(0.0, 3_000_000_000u32.wrapping_add(t))),
                as_vehicle.encode(&lpn(f32::NAN, t)),
            ];
            for b in &bad {
                let _ = p.inject_down(b).await;
            }
        }
        sent += 1;
        tokio::time::sleep(Duration::from_millis(1)).await;
    }
    sent
}

/// Simulated time of the spoofed runs: lockstep on loopback runs a few hundred times real time, so
/// this is a second or two of wall time for the rogue to send in.
const SPOOF_SIM_S: f64 = 400.0;

/// A lockstep run with a ground-station link, spoofed or not; the summary and the companion's
/// counters.
async fn spoof_run(spoof: bool) -> (auv_sitl::vehicle::RunSummary, companion::CompanionStats, u64) {
    let cfg = vehicle_config(vec![udpin(), udpin()], Pace::Max, Some(Duration::from_millis(200)), Some(SPOOF_SIM_S), Flight::Table1);
    let vehicle = auv_sitl::vehicle::spawn(cfg).await.expect("vehicle");
    let gcs_port = vehicle.local_addr(1).expect("gcs port");
    let p = Arc::new(proxy::start(vehicle.local_addr(0).expect("port"), Faults::default(), Faults::default(), 41).await);
    let comp = companion::spawn(companion_cfg(&format!("udpout:{}", p.addr), true)).await.expect("companion");
    let stop = Arc::new(AtomicBool::new(false));
    let attack = if spoof {
        wait_until(Duration::from_secs(10), "the companion's address", || comp.stats().frames_in > 0).await;
        let client = p.client().await.expect("companion address");
        Some(tokio::spawn(rogue(client, gcs_port, p.clone(), stop.clone())))
    } else {
        None
    };
    let summary = tokio::time::timeout(Duration::from_secs(60), vehicle.wait()).await.expect("bounded").expect("summary");
    stop.store(true, Ordering::Relaxed);
    let bursts = match attack {
        Some(t) => t.await.expect("rogue"),
        None => 0,
    };
    let s = comp.stats();
    comp.shutdown().await.expect("shutdown");
    (summary, s, bursts)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn spoofed_telemetry_and_setpoints_change_nothing_in_lockstep() {
    let scenario = "spoofed telemetry and setpoints (lockstep, 400 s)";
    let (clean, c, _) = spoof_run(false).await;
    let (spoofed, s, bursts) = spoof_run(true).await;
    println!(
        "clean: {:.2} s wall, {:?}\n  companion {c:?}\nspoofed ({bursts} bursts): {:.2} s wall, {:?}\n  companion {s:?}",
        clean.wall_s, clean.stats, spoofed.wall_s, spoofed.stats
    );
    assert!(bursts >= 100, "the rogue sent {bursts} bursts");
    // the vehicle refused every setpoint from the ground-station id, and nothing of it was flown
    assert!(spoofed.stats.setpoints_refused >= bursts, "{:?}", spoofed.stats);
    assert_eq!(clean.stats.setpoints_refused, 0);
    let thrust = |r: &auv_sitl::vehicle::RunSummary| {
        common::truth_col(&r.truth, "sp_value").iter().copied().filter(|v| v.is_finite()).fold(0.0, f64::max)
    };
    assert!(
        thrust(&spoofed) < 2000.0 && thrust(&spoofed) == thrust(&clean),
        "max thrust setpoint flown {} vs {} N",
        thrust(&spoofed),
        thrust(&clean)
    );
    // the companion counted what reached it on the path, and nothing else changed it
    assert!(s.rejected_samples > 0 && c.rejected_samples == 0, "{s:?}");
    // (a tick resent by the vehicle while the rogue loads the machine is answered again, a
    // duplicate; the last tick's telemetry, sent as the run ends, may or may not be counted yet)
    let (a, b) = (
        [s.control_steps, s.setpoints_sent - s.duplicate_samples, s.observer_updates],
        [c.control_steps, c.setpoints_sent - c.duplicate_samples, c.observer_updates],
    );
    assert!(a.iter().zip(&b).all(|(x, y)| x.abs_diff(*y) <= 1), "steps, answers, updates: spoofed {a:?}, clean {b:?}");
    // the same seed, the same trajectory, bit for bit
    assert_eq!(spoofed.state_hash, clean.state_hash, "the spoofs changed the run");
    figure(
        scenario,
        "setpoints refused by the vehicle (thrust_body = 1, MANUAL_CONTROL from 255/190)",
        format!("{}", spoofed.stats.setpoints_refused),
    );
    figure(scenario, "on-path samples rejected by the companion (NaN, 35 days ahead)", format!("{}", s.rejected_samples));
    figure(scenario, "max thrust setpoint flown, spoofed / clean", format!("{:.0} / {:.0} N", thrust(&spoofed), thrust(&clean)));
    figure(scenario, "state hash, spoofed = clean", format!("{:016x}", spoofed.state_hash));
}

// ----------------------------------------------------- 7. a whole mission through 5 % loss

/// The mission `flight` free-run at --speedup 10 through 5 % loss, the companion in charge, a ground
/// station behind its own lossy proxy: it completes.
async fn mission_completes(flight: Flight, scenario: &str, bound_s: f64) {
    let cfg = vehicle_config(vec![udpin(), udpin()], Pace::RealTime(10.0), None, Some(bound_s), flight);
    let last = (mission_items(flight).len() - 1) as u16;
    let vehicle = auv_sitl::vehicle::spawn(cfg).await.expect("vehicle");
    let loss = Faults { loss: 0.05, ..Default::default() };
    let pc = proxy::start(vehicle.local_addr(0).expect("port"), loss, loss, 51).await;
    let pg = proxy::start(vehicle.local_addr(1).expect("port"), loss, loss, 52).await;
    let comp = companion::spawn(companion_cfg(&format!("udpout:{}", pc.addr), false)).await.expect("companion");
    let mut gcs = Gcs::bind_loopback(255, 190).await.expect("gcs");
    gcs.set_peer(pg.addr);
    gcs.set_heartbeat_interval(Some(Duration::from_millis(500)));
    let t0 = Instant::now();
    let mut reached = std::collections::BTreeSet::new();
    let complete = gcs
        .wait_for(Duration::from_secs_f64(bound_s / 10.0 * 2.0 + 30.0), |rx| {
            if !rx.is_from((1, 1)) {
                return None;
            }
            match &rx.msg {
                Some(MavMessage::MISSION_ITEM_REACHED(r)) => {
                    reached.insert(r.seq);
                    None
                }
                Some(MavMessage::MISSION_CURRENT(c)) if c.mission_state == MissionState::MISSION_STATE_COMPLETE => Some(c.seq),
                _ => None,
            }
        })
        .await
        .expect("gcs");
    let wall = t0.elapsed();
    let summary = vehicle.shutdown().await.expect("summary");
    let s = comp.stats();
    comp.shutdown().await.expect("shutdown");
    let a = Authority::of(&summary.truth);
    let done = a.state.iter().position(|st| *st == 5.0).expect("mission_state complete in the truth");
    let start = a.takeovers().first().copied().expect("the companion took the speed");
    let in_mission = a.source[start..done].iter().filter(|v| **v == 1.0).count() as f64 / (done - start) as f64;
    println!(
        "{scenario}: {complete:?} after {wall:?}; items reached seen by the station {reached:?}; companion {s:?}; vehicle {:?}",
        summary.stats
    );
    assert!(complete.is_some(), "{scenario}: no MISSION_CURRENT COMPLETE within the bound");
    assert!(reached.contains(&last) || complete.is_some(), "{scenario}: last item {last}");
    assert_eq!(s.stale_events, 0, "{s:?}");
    assert!(in_mission >= 0.99, "{scenario}: companion authority {:.1} % of the mission", in_mission * 100.0);
    figure(
        scenario,
        "mission complete (MISSION_CURRENT COMPLETE through 5 % loss)",
        format!("{:.0} s simulated, {:.0} s wall", a.t[done], wall.as_secs_f64()),
    );
    figure(scenario, "MISSION_ITEM_REACHED seen by the station (5 % loss)", format!("{} of {last}", reached.len()));
    figure(scenario, "companion authority during the mission", format!("{:.2} %", in_mission * 100.0));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_short_mission_completes_through_5_percent_loss() {
    mission_completes(Flight::Short("fi-complete.waypoints"), "short mission, free-run ×10, 5 % loss", 400.0).await;
}

/// About 4 minutes of wall time: run with `--ignored`.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore = "Table 1 at --speedup 10 takes minutes; run with --ignored"]
async fn the_table1_mission_completes_through_5_percent_loss() {
    mission_completes(Flight::Table1, "Table 1, free-run ×10, 5 % loss", 4000.0).await;
}
