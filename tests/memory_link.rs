#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test
//! The memory transport against loopback UDP: the same spec (noisy sensors, seed 7, current) gives
//! the same truth log bit for bit and the same companion estimates, over the span both runs cover
//! (the UDP run stops on its ground station's lagging clock, the memory run at the exact simulated
//! time, so one log may be a little longer). The short mission of `tests/common`.

mod common;

use auvspeed::runner::{RunSpec, Transport, run_mission};
use auvspeed::speed::StrategyKind;

fn spec(transport: Transport) -> RunSpec {
    let mut s = RunSpec::new(StrategyKind::Switching, common::short_mission("memory_link_short.waypoints"), "short.waypoints".into());
    s.seed = 7;
    s.transport = transport;
    s.timeout_s = 900.0;
    s.tail_s = 10.0;
    s.log_hz = 50;
    s
}

#[test]
fn memory_and_udp_lockstep_give_the_same_trajectory_bit_for_bit() {
    let memory = run_mission(&spec(Transport::Memory), &|_| {}).expect("memory run");
    let udp = run_mission(&spec(Transport::Udp), &|_| {}).expect("udp run");
    for (what, o) in [("memory", &memory), ("udp", &udp)] {
        assert!(o.manifest.mission_complete, "{what}: {:?}", o.manifest);
        assert_eq!(o.manifest.lockstep_timeouts, 0, "{what}: every tick answered");
    }
    let n = memory.truth.len().min(udp.truth.len());
    let done = memory.truth.iter().position(|s| s.mission_state == 5).expect("memory run completes");
    assert!(n > done + 50 * 10, "the common span ({n} rows) covers the completion (row {done}) and the tail");
    for i in 0..n {
        assert_eq!(format!("{:?}", memory.truth[i]), format!("{:?}", udp.truth[i]), "truth row {i} differs");
    }
    let t_end = memory.truth[n - 1].t_s;
    let est = |o: &auvspeed::runner::RunOutput| o.estimates.iter().filter(|e| e.t_s <= t_end).map(|e| format!("{e:?}")).collect::<Vec<_>>();
    let (em, eu) = (est(&memory), est(&udp));
    assert!(em.len() > 100, "{} estimates", em.len());
    assert_eq!(em, eu, "the companion's estimates as the ground station heard them");
    assert_eq!(memory.manifest.strategy_switches, udp.manifest.strategy_switches);
}
