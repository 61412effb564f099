#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test
//! `switching-preview` on the real SITL (in-memory link, lockstep): the companion downloads the
//! mission over the mission protocol, is at low speed when the 90° turn of the short mission
//! begins and heels less in it than `switching`; and the download keeps the run deterministic:
//! loopback UDP gives the same trajectory bit for bit.

mod common;

use auvspeed::report::metrics::TruthSample;
use auvspeed::runner::{RunOutput, RunSpec, Transport, run_mission};
use auvspeed::speed::StrategyKind;

fn run(strategy: StrategyKind, transport: Transport) -> RunOutput {
    let mut s = RunSpec::new(strategy, common::short_mission("preview_short.waypoints"), "short.waypoints".into());
    s.seed = 7;
    s.transport = transport;
    s.timeout_s = 900.0;
    s.tail_s = 10.0;
    s.log_hz = 50;
    let o = run_mission(&s, &|_| {}).expect("run");
    assert!(o.manifest.mission_complete, "{strategy:?}: {:?}", o.manifest);
    o
}

/// Surge at the leg switch into seq 4 (the turn at seq 3 begins), and the largest heel from there
/// to the next leg switch.
fn turn(o: &RunOutput) -> (f64, f64) {
    let start = o.truth.iter().position(|s| s.seq == 4).expect("reaches seq 4");
    let end = o.truth.iter().position(|s| s.seq == 5).expect("reaches seq 5");
    let heel = o.truth[start..end].iter().map(|s: &TruthSample| s.phi_rad.abs()).fold(0.0, f64::max);
    (o.truth[start].u_mps, heel.to_degrees())
}

#[test]
fn preview_slows_before_the_turn_and_heels_less_in_it() {
    let plain = run(StrategyKind::Switching, Transport::Memory);
    let preview = run(StrategyKind::SwitchingPreview, Transport::Memory);
    let (u_plain, heel_plain) = turn(&plain);
    let (u_preview, heel_preview) = turn(&preview);
    println!("at the turn: switching {u_plain:.3} m/s, {heel_plain:.1}°; switching-preview {u_preview:.3} m/s, {heel_preview:.1}°");
    assert!(u_plain > 2.3, "switching enters the turn fast: {u_plain}");
    assert!(u_preview < 2.0, "switching-preview has coasted down before the turn: {u_preview}");
    // measured: 6.3° against 10.8° (seed 7)
    assert!(heel_preview < 0.75 * heel_plain, "heel {heel_preview:.1}° vs {heel_plain:.1}°");

    let udp = run(StrategyKind::SwitchingPreview, Transport::Udp);
    let n = preview.truth.len().min(udp.truth.len());
    assert!(n > 1000);
    for i in 0..n {
        assert_eq!(format!("{:?}", preview.truth[i]), format!("{:?}", udp.truth[i]), "truth row {i} differs");
    }
}
