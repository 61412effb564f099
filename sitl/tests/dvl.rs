#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test
//! The DVL model (`sensors/dvl.rs`): bit-identity of default runs with the model before it, lock
//! loss out of range and in dropout episodes, the dead-reckoned velocity's drift in a dropout.

mod common;

use std::time::Duration;

use auv_sitl::sim::{Sim, SimConfig};
use auv_sitl::vehicle::Pace;
use common::{Client, config, start as start_vehicle};
use mavlink::dialects::common::*;

fn start(cfg: SimConfig) -> Sim {
    common::start_table1_sim(cfg)
}

struct Fnv(u64);
impl Fnv {
    fn add(&mut self, v: u64) {
        for b in v.to_le_bytes() {
            self.0 ^= u64::from(b);
            self.0 = self.0.wrapping_mul(0x0100_0000_01b3);
        }
    }
}

/// FNV-1a over the state hash, the 35 truth-log columns that predate the DVL model and the 17
/// measurement channels, every 100th step of `secs` of Table 1 (seed `seed`, `truth` sensors or
/// not), and the final state hash.
fn run_hash(seed: u64, secs: u64, truth: bool) -> (u64, u64) {
    let mut cfg = SimConfig::default_nps_auv();
    // the hashes below were taken when the published form was the default (22af5c3): pinned, so
    // the test keeps asking whether the DVL model changed a bit, not which plant is the default
    cfg.plant_form = auv_sitl::plant::PlantForm::Published;
    cfg.seed = seed;
    cfg.truth_sensors = truth;
    let mut sim = start(cfg);
    let mut ev = Vec::new();
    let mut h = Fnv(0xcbf2_9ce4_8422_2325);
    for k in 0..secs * 100 {
        if k % 100 == 0 {
            h.add(sim.state_hash());
            for v in &sim.truth_row().0[..35] {
                h.add(v.to_bits());
            }
            let m = sim.measurements();
            for v in [
                m.roll_rad,
                m.pitch_rad,
                m.yaw_rad,
                m.roll_rate_radps,
                m.pitch_rate_radps,
                m.yaw_rate_radps,
                m.vel_north_mps,
                m.vel_east_mps,
                m.vel_down_mps,
                m.north_m,
                m.east_m,
                m.depth_m,
                m.pressure_hpa,
                m.rudder_rad,
                m.stern_plane_rad,
                m.shaft_rpm,
            ] {
                h.add(v.to_bits());
            }
            h.add(m.time_us);
        }
        sim.step(&mut ev);
    }
    (h.0, sim.state_hash())
}

/// Hashes of `main` at 22af5c3 (before the DVL model, the published plant form then the default),
/// printed by this test there: a run without dropouts must not change a bit of any existing
/// measurement, trajectory or state hash.
#[test]
fn default_runs_are_bit_identical_to_main() {
    let got: Vec<(u64, u64)> = [1u64, 7].iter().map(|&s| run_hash(s, 1200, false)).collect();
    println!("{got:#018x?}");
    assert_eq!(got, vec![(0x60c3_670c_8dae_0a47, 0xf38b_41c1_ad49_e03c), (0xca2e_9e9b_d150_f2ca, 0x3df7_6818_149c_c592)]);
    // the whole mission (4500 s: complete, then holding), noisy and truth sensors, computed on main
    // at 6040f1a (22af5c3 plus this test file) by the same function
    let full: Vec<(u64, u64)> = [(1u64, false), (1, true), (7, false)].iter().map(|&(s, t)| run_hash(s, 4500, t)).collect();
    println!("{full:#018x?}");
    assert_eq!(
        full,
        vec![
            (0x370b_c4c2_cef1_7913, 0x23cc_7ab7_4905_ef5b),
            (0xb8d3_3674_5f31_0962, 0xf5aa_3fa3_aeac_6d01),
            (0x6250_e7ae_c258_003c, 0x7ca5_ffe1_0cc2_6d1c)
        ]
    );
}

/// |v̂ − v_true| of the autopilot's NED velocity [m/s].
fn vel_err(sim: &Sim) -> f64 {
    let s = sim.truth();
    let (n, e, d) = auv_sitl::sensors::body_to_ned(s.phi, s.theta, s.psi, s.u, s.v, s.w);
    let m = sim.measurements();
    ((m.vel_north_mps - n).powi(2) + (m.vel_east_mps - e).powi(2) + (m.vel_down_mps - d).powi(2)).sqrt()
}

fn dr_err(sim: &Sim) -> f64 {
    let (s, m) = (sim.truth(), sim.measurements());
    (m.north_m - s.x).hypot(m.east_m - s.y)
}

/// Steps until simulated time `t_s`.
fn run_to(sim: &mut Sim, t_s: f64) {
    let mut ev = Vec::new();
    while (sim.time_us() as f64) < t_s * 1e6 - 1.0 {
        sim.step(&mut ev);
    }
}

#[test]
fn velocity_drifts_in_a_60_s_dropout_and_snaps_back() {
    for seed in [1u64, 2, 3] {
        let mut cfg = SimConfig::default_nps_auv();
        cfg.seed = seed;
        cfg.dvl.dropouts = vec![(600.0, 60.0)];
        let mut sim = start(cfg.clone());
        let mut clean = start(SimConfig { dvl: Default::default(), ..cfg });
        run_to(&mut sim, 599.98);
        run_to(&mut clean, 599.98);
        assert_eq!(sim.state_hash(), clean.state_hash(), "identical until the episode");
        assert!(sim.sensors().dvl_locked(), "in range at 600 s (depth {:.1} m)", sim.truth().z);
        let locked_err = vel_err(&sim);
        let dr0 = dr_err(&sim);
        assert!(locked_err < 0.05, "aided velocity error {locked_err}");
        run_to(&mut sim, 600.0);
        assert!(!sim.sensors().dvl_locked() && !sim.sensors().velocity_aided());
        run_to(&mut sim, 630.0);
        let e30 = vel_err(&sim);
        run_to(&mut sim, 659.98);
        let e60 = vel_err(&sim);
        let dr60 = dr_err(&sim);
        assert!(!sim.sensors().velocity_aided());
        println!(
            "seed {seed}: velocity error aided {locked_err:.4} m/s, after 30 s {e30:.3} m/s, after 60 s {e60:.3} m/s; \
             dead-reckoning error {dr0:.2} m at the loss, {dr60:.2} m after 60 s"
        );
        assert!(e30 > 0.05 && e60 > 1.5 * e30, "the error grows: {e30} then {e60}");
        assert!(dr60 > dr0 + 1.0, "the position drifts more: {dr0} then {dr60}");
        run_to(&mut sim, 660.02);
        assert!(sim.sensors().dvl_locked() && sim.sensors().velocity_aided(), "lock back at 660 s");
        assert!(vel_err(&sim) < 0.05, "velocity reset to the DVL-aided one: {}", vel_err(&sim));
        assert_eq!(sim.sensors().dvl_ping().map(|p| p.reset_counter), Some(2), "re-acquired at the dive and after the episode");
    }
}

#[test]
fn lock_follows_altitude_and_the_truth_log_says_so() {
    let mut sim = start(SimConfig::default_nps_auv());
    // at the surface over 200 m: out of the 90 m range
    assert!(!sim.sensors().dvl_locked());
    assert!(sim.sensors().velocity_aided(), "default: out of range does not coast");
    let row = sim.truth_row();
    assert_eq!((row.get("dvl_locked"), row.get("altitude_m")), (Some(0.0), Some(200.0)));
    let p = *sim.dvl_ping_now().expect("a ping at t = 0");
    assert!(!p.locked && p.vel_body_mps.iter().all(|v| v.is_nan()));
    run_to(&mut sim, 600.0);
    assert!(sim.sensors().dvl_locked());
    let row = sim.truth_row();
    assert_eq!(row.get("dvl_locked"), Some(1.0));
    assert!((row.get("altitude_m").unwrap() - (200.0 - sim.truth().z)).abs() < 1e-9);
    // coasting out of range too: the run differs from the first tick
    let mut cfg = SimConfig::default_nps_auv();
    cfg.dvl.dead_reckon_out_of_range = true;
    let mut coast = start(cfg);
    assert!(!coast.sensors().velocity_aided());
    let mut plain = start(SimConfig::default_nps_auv());
    run_to(&mut coast, 60.0);
    run_to(&mut plain, 60.0);
    assert_ne!(coast.measurements().vel_north_mps, plain.measurements().vel_north_mps);
}

#[test]
fn bad_dvl_settings_are_refused_naming_the_field() {
    use auv_sitl::sim::SimError;
    let err = |f: &dyn Fn(&mut SimConfig)| {
        let mut cfg = SimConfig::default_nps_auv();
        f(&mut cfg);
        match Sim::new(cfg) {
            Err(SimError::Dvl(e)) => e.field,
            other => panic!("{other:?}"),
        }
    };
    assert_eq!(err(&|c| c.dvl.rate_hz = 100.0), "dvl.rate_hz");
    assert_eq!(err(&|c| c.dvl.max_range_m = 0.5), "dvl.max_range_m");
    assert_eq!(err(&|c| c.dvl.dropouts = vec![(10.0, -1.0)]), "dvl.dropouts[0]");
    assert_eq!(err(&|c| c.dvl.dropouts = vec![(10.0, 10.0), (15.0, 1.0)]), "dvl.dropouts[1]");
    assert_eq!(err(&|c| c.bottom_depth_m = f64::NAN), "bottom_depth_m");
    let mut cfg = SimConfig::default_nps_auv();
    cfg.dvl.dropouts = vec![(10.0, 10.0), (20.0, 1.0)];
    assert!(Sim::new(cfg).is_ok(), "back to back is not an overlap");
}

/// A running `auv-sitl` vehicle over real UDP, 20× real time: in a simulated minute each of two
/// links gets 300 ODOMETRY and 300 DISTANCE_SENSOR from (1, 158), one per 200 ms ping, on the
/// ATTITUDE timeline; NaN velocity and quality −1 in the dropout episode; no heartbeat from 158.
#[tokio::test]
async fn odometry_at_5_hz_from_compid_158_over_udp() {
    common::init_tracing();
    let mut a = Client::bind(255, 190).await;
    let mut b = Client::bind(255, 191).await;
    let mut cfg = config(&[&a, &b]);
    cfg.sim.truth_sensors = false;
    cfg.sim.bottom_depth_m = 50.0; // 50 m altitude at the surface: in range
    cfg.sim.dvl.dropouts = vec![(20.0, 10.0)];
    cfg.pace = Pace::RealTime(20.0);
    let v = start_vehicle(cfg).await;
    let (ra, rb) = tokio::join!(collect(&mut a), collect(&mut b));
    v.shutdown().await.expect("stops");
    for (odo, dist, att_ms, hb_158) in [ra, rb] {
        assert_eq!(odo.len(), 300, "5 Hz over 60 s of simulated time");
        assert_eq!(dist, 300);
        assert_eq!(hb_158, 0, "no heartbeat from the DVL's component");
        assert!(odo.iter().all(|o| o.time_usec % 200_000 == 0));
        assert!(odo.windows(2).all(|w| w[1].time_usec == w[0].time_usec + 200_000), "none missing, in order");
        // the same timeline as ATTITUDE (10 Hz: every other ping falls on one)
        let on_att = odo.iter().filter(|o| att_ms.contains(&((o.time_usec / 1000) as u32))).count();
        assert!(on_att >= 140, "{on_att} of 300 pings at an ATTITUDE time_boot_ms");
        let lost: Vec<&ODOMETRY_DATA> = odo.iter().filter(|o| o.quality == -1).collect();
        assert_eq!(lost.len(), 50, "10 s episode at 5 Hz");
        assert!(lost.iter().all(|o| (20_000_000..30_000_000).contains(&o.time_usec) && o.vx.is_nan()));
        let ok = odo.iter().find(|o| o.quality == 100).expect("locked pings");
        assert!(ok.vx.is_finite() && ok.vx.abs() < 3.0, "{ok:?}");
        assert_eq!((ok.frame_id, ok.child_frame_id), (MavFrame::MAV_FRAME_LOCAL_FRD, MavFrame::MAV_FRAME_BODY_FRD));
        let last = odo.last().map(|o| o.reset_counter);
        assert_eq!(last, Some(1), "one re-acquisition, after the episode");
    }
}

/// ODOMETRY (from 158, time in 10 … 70 s), DISTANCE_SENSOR count (same window), ATTITUDE times
/// [ms], heartbeats from 158: until the first ping past the window (or 30 s of wall time).
async fn collect(c: &mut Client) -> (Vec<ODOMETRY_DATA>, usize, std::collections::BTreeSet<u32>, usize) {
    let window = 10_000_000u64..70_000_000;
    let (mut odo, mut dist, mut att_ms, mut hb_158) = (Vec::new(), 0usize, std::collections::BTreeSet::new(), 0);
    let deadline = std::time::Instant::now() + Duration::from_secs(30);
    loop {
        let Ok(Some(rx)) = c.gcs.recv_until(deadline.into()).await else { break };
        let Some(m) = rx.msg else { continue };
        match (rx.frame.compid, m) {
            (158, MavMessage::ODOMETRY(o)) => {
                let t = o.time_usec;
                if window.contains(&t) {
                    odo.push(o);
                } else if t >= window.end {
                    break;
                }
            }
            (158, MavMessage::DISTANCE_SENSOR(d)) if window.contains(&(u64::from(d.time_boot_ms) * 1000)) => dist += 1,
            (158, MavMessage::HEARTBEAT(_)) => hb_158 += 1,
            (1, MavMessage::ATTITUDE(at)) => {
                att_ms.insert(at.time_boot_ms);
            }
            _ => {}
        }
    }
    (odo, dist, att_ms, hb_158)
}
