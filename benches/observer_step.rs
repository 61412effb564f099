#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test
//! One step of the T-S fuzzy observer (eq. 6–11, 256 rules, RK4 at dt = 0.02 s), against the plain
//! per-rule sum kept as the baseline in the same bench. Goal: ≤ 1 µs with the affine collapse and the
//! membership tree.
//!
//! `cargo bench -p auvspeed --bench observer_step`
//!
//! Cases:
//! * `collapsed_sparse_gains` — tree weights, A/D/M from the 11-term Möbius collapse, gains with
//!   one-premise structure (L_i = A_i + αI) collapsed too: the fast path.
//! * `collapsed_dense_gains` — same, but gains without structure (as an LMI design gives them):
//!   tree weights (510 multiplies) and a dense 256 × 25 blend of L_i.
//! * `per_rule_dense_gains` — the baseline: naive per-rule weights (256 products of 8) and the plain
//!   per-rule sums of A_i, D_i, L_i, M_i.
//! * `luenberger_nominal` — the single-model baseline observer, for scale.
//! * `collapsed_lmi_gains`, `per_rule_lmi_gains` — the shipped gains of `params/observer_gains.toml`
//!   (when they match the model), fast path and plain per-rule sum.
//!
//! After criterion, a plain timing loop prints ns/step for each case and the ratios.
//!
//! Measured 2026-12-13 on the shared 2-core box under load average 3.5–5 (so ±30 %), criterion
//! medians: collapsed_sparse_gains 0.57–0.69 µs, collapsed_dense_gains 1.8–2.0 µs,
//! collapsed_lmi_gains 2.0 µs, per_rule_* 4.4–5.2 µs, luenberger_nominal 0.09–0.12 µs; ratio
//! per-rule / collapsed 7–8× with structured gains, 2.1–2.4× with dense (LMI) gains. With dense gains the
//! 256 × 25 blend of L_i (6 400 multiply-adds) dominates; gains parameterised affinely in the memberships
//! (K(μ) = K₀ + Σ μ_j K_j, docs/lmi.md §5) would be collapsed automatically (the observer detects it).

use std::hint::black_box;
use std::time::Instant;

use auvspeed::model::{ModelCoefficients, ObserverModel};
use auvspeed::observer::gains::ObserverGains;
use auvspeed::observer::ts_observer::BlendMode;
use auvspeed::observer::{LuenbergerObserver, ObserverParams, PremiseRanges, RuleGains, StateObserver, TsModel, TsObserver};
use auvspeed::rng::SplitMix64;
use criterion::{Criterion, criterion_group};
use nalgebra::{Matrix5, Vector3, Vector5};

fn model() -> ObserverModel {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("params/vehicles/nps_auv.toml");
    match vehicle_file::VehicleFile::load(&path)
        .map_err(|e| e.to_string())
        .and_then(|v| ObserverModel::from_vehicle(&v).map_err(|e| e.to_string()))
    {
        Ok(m) => m,
        Err(e) => {
            eprintln!("vehicle file unavailable ({e}); using the reference coefficients");
            match ObserverModel::from_coefficients(ModelCoefficients::nps_auv_reference()) {
                Ok(m) => m,
                Err(e) => panic!("reference model: {e}"),
            }
        }
    }
}

/// Samples (y, τ) of a manoeuvre inside the envelope.
fn samples() -> Vec<(Vector5<f64>, Vector3<f64>)> {
    (0..64)
        .map(|i| {
            let t = i as f64 * 0.37;
            (
                Vector5::new(
                    2.0 + 0.3 * (0.3 * t).sin(),
                    0.1 * t.cos(),
                    0.08 * (0.5 * t).sin(),
                    0.05 * (0.4 * t).cos(),
                    0.1 * (0.2 * t).sin(),
                ),
                Vector3::new(250.0 + 50.0 * t.sin(), 0.2 * (0.7 * t).sin(), 0.1 * (0.9 * t).cos()),
            )
        })
        .collect()
}

fn observers() -> Vec<(&'static str, Box<dyn StateObserver>)> {
    let m = model();
    let ts = TsModel::build(&m, &PremiseRanges::default());
    let sparse = RuleGains::pole_shift(&ts, 0.5);
    let mut rng = SplitMix64(3);
    let mut dense = sparse.clone();
    for l in dense.l.iter_mut() {
        *l += Matrix5::from_fn(|_, _| 0.01 * (rng.next_f64() - 0.5));
    }
    let x0 = Vector5::new(2.0, 0.0, 0.0, 0.0, 0.0);
    let mk = |g: &RuleGains, blend| -> Box<dyn StateObserver> {
        match TsObserver::new(ts.clone(), g.clone(), ObserverParams { blend, ..Default::default() }, x0) {
            Ok(o) => Box::new(o),
            Err(e) => panic!("observer: {e}"),
        }
    };
    let lb = match LuenbergerObserver::at_nominal(&m, 2.0, 0.5, x0) {
        Ok(o) => o,
        Err(e) => panic!("baseline: {e}"),
    };
    let mut v = vec![
        ("collapsed_sparse_gains", mk(&sparse, BlendMode::Collapsed)),
        ("collapsed_dense_gains", mk(&dense, BlendMode::Collapsed)),
        ("per_rule_dense_gains", mk(&dense, BlendMode::PerRule)),
        ("luenberger_nominal", Box::new(lb) as Box<dyn StateObserver>),
    ];
    // the shipped LMI gains, when they match the model (dense: no one-premise structure)
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("params/observer_gains.toml");
    match ObserverGains::load_checked(&path, &ts.a, &ts.c) {
        Ok(g) => {
            let g = RuleGains::from(&g);
            v.push(("collapsed_lmi_gains", mk(&g, BlendMode::Collapsed)));
            v.push(("per_rule_lmi_gains", mk(&g, BlendMode::PerRule)));
        }
        Err(e) => eprintln!("shipped LMI gains not benchmarked: {e}"),
    }
    v
}

fn bench(c: &mut Criterion) {
    let s = samples();
    let mut g = c.benchmark_group("observer_step");
    for (name, mut obs) in observers() {
        let mut i = 0usize;
        g.bench_function(name, |b| {
            b.iter(|| {
                i = (i + 1) & 63;
                let (y, tau) = &s[i];
                black_box(obs.update(black_box(y), black_box(tau), black_box(0.02)).map(|e| e.x_hat[0]).ok())
            })
        });
    }
    g.finish();
}

/// Plain timing loop, best of 5 runs of 200 000 steps: ns/step and ratios.
fn summary() {
    let s = samples();
    let mut ns = Vec::new();
    for (name, mut obs) in observers() {
        let mut best = f64::INFINITY;
        for _ in 0..5 {
            let n = 200_000;
            let t0 = Instant::now();
            for k in 0..n {
                let (y, tau) = &s[k & 63];
                black_box(obs.update(black_box(y), black_box(tau), 0.02).map(|e| e.x_hat[0]).ok());
            }
            best = best.min(t0.elapsed().as_nanos() as f64 / n as f64);
        }
        ns.push((name, best));
    }
    println!("\nobserver_step summary (best of 5 × 200k steps, RK4 one sub-step at dt = 0.02 s):");
    for (name, v) in &ns {
        println!("  {name:>24}: {v:8.1} ns/step");
    }
    let get = |n: &str| ns.iter().find(|(k, _)| *k == n).map(|(_, v)| *v).unwrap_or(f64::NAN);
    println!(
        "  ratio per-rule / collapsed: {:.1}x (sparse gains), {:.1}x (dense gains), {:.1}x (shipped LMI gains)",
        get("per_rule_dense_gains") / get("collapsed_sparse_gains"),
        get("per_rule_dense_gains") / get("collapsed_dense_gains"),
        get("per_rule_lmi_gains") / get("collapsed_lmi_gains")
    );
}

criterion_group!(benches, bench);

fn main() {
    benches();
    Criterion::default().configure_from_args().final_summary();
    // OBSERVER_BENCH_NO_SUMMARY=1 skips the timing loop (e.g. when profiling one case)
    if std::env::var_os("OBSERVER_BENCH_NO_SUMMARY").is_none() {
        summary();
    }
}
