#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test
//! One speed-control tick (eq. 13–27: switching law, strategy increment, PID), against the
//! PID-only baseline strategy in the same bench. Goal: the whole control tick ≤ 2 µs.
//!
//! `cargo bench -p auvspeed --bench speed_tick`

use std::hint::black_box;

use auvspeed::speed::{SpeedController, SpeedInput, SpeedParams, StrategyKind};
use criterion::{Criterion, criterion_group, criterion_main};

/// A short cycle of states that exercises every branch (straight, turn, dive entry, levelling).
fn inputs() -> Vec<SpeedInput> {
    (0..64)
        .map(|i| {
            let t = i as f64 * 0.1;
            SpeedInput {
                u_mps: 2.0 + 0.2 * (0.3 * t).sin(),
                v_mps: 0.05 * t.cos(),
                w_mps: 0.12 * (0.5 * t).sin(),
                q_radps: 0.05 * (0.4 * t).cos(),
                r_radps: 0.1 * (0.2 * t).sin(),
                theta_rad: -0.4 * (0.1 * t).sin(),
            }
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let ins = inputs();
    let mut g = c.benchmark_group("speed_tick");
    for (name, kind) in [("switching", StrategyKind::Switching), ("pid_baseline", StrategyKind::Pid)] {
        let mut ctrl = match SpeedController::new(SpeedParams::default(), kind) {
            Ok(c) => c,
            Err(e) => panic!("default parameters must build: {e}"),
        };
        let mut i = 0usize;
        g.bench_function(name, |b| {
            b.iter(|| {
                i = (i + 1) & 63;
                black_box(ctrl.tick(black_box(&ins[i]), black_box(0.02)))
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
