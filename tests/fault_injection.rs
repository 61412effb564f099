#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test
//! The companion and the in-process auv-sitl through a lossy link (`common::proxy`: seeded loss,
//! duplication, jitter, per direction; real UDP sockets on loopback), Table 1 from t = 0:
//! - free-run with 5 % loss, and with 30 % loss, 10 % duplication and 50 ms of jitter (vehicle
//!   time; 5 ms of wall time at `--speedup 10`): the
//!   companion never goes stale, keeps estimating and commanding; the vehicle flies on;
//! - lockstep with 5 % and 30 % loss: a lost ATTITUDE or setpoint is recovered by resending the
//!   tick within the adaptive retransmission timeout, not by waiting out the 200 ms bound (the
//!   wall-time cost is printed);
//! - lockstep with the companion killed: after 25 unanswered ticks the vehicle runs on at full
//!   speed on its own speed control.
//!
//! Run with `cargo test -p auvspeed --test fault_injection -- --nocapture` for the figures.

mod common;

use std::path::PathBuf;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use auv_sitl::vehicle::{LinkSpec, Pace, VehicleConfig, VehicleHandle};
use auvspeed::companion::{self, CompanionConfig};
use auvspeed::link::ConnectUrl;
use common::proxy::{self, Faults, Proxy};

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
    free_run(Faults { loss: 0.30, dup: 0.10, delay: Duration::ZERO, jitter: Duration::from_millis(5) }, 0.5).await; // measured 0.60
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
