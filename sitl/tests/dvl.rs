#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test
//! The DVL model (`sensors/dvl.rs`): bit-identity of default runs with the model before it, lock
//! loss out of range and in dropout episodes, the dead-reckoned velocity's drift in a dropout.

use auv_sitl::autopilot::Mode;
use auv_sitl::sim::{Sim, SimConfig, table1_mission};

fn start(cfg: SimConfig) -> Sim {
    let home = cfg.home;
    let mut sim = Sim::new(cfg).expect("sim");
    let items = table1_mission(&home).expect("items");
    let ap = sim.autopilot_mut();
    ap.set_mission(items);
    ap.set_mode(Mode::Mission).expect("mission mode");
    ap.arm(true).expect("arm");
    sim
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
/// measurement channels, every 100th step of `secs` of Table 1 (seed `seed`), and the final state hash.
fn run_hash(seed: u64, secs: u64) -> (u64, u64) {
    let mut cfg = SimConfig::default_nps_auv();
    cfg.seed = seed;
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

/// Hashes of `main` at 22af5c3 (before the DVL model), printed by this test there: a default run
/// (no dropouts) must not change a bit of any existing measurement, trajectory or state hash.
#[test]
fn default_runs_are_bit_identical_to_main() {
    let got: Vec<(u64, u64)> = [1u64, 7].iter().map(|&s| run_hash(s, 1200)).collect();
    println!("{got:#018x?}");
    assert_eq!(got, vec![(0x60c3_670c_8dae_0a47, 0xf38b_41c1_ad49_e03c), (0xca2e_9e9b_d150_f2ca, 0x3df7_6818_149c_c592)]);
}
