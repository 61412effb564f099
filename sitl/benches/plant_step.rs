#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test
//! Bench: one RK4 plant step (goal ≤ 1 µs), against two baselines measured in the same run:
//! * one `derivatives` evaluation (an RK4 step costs four of them plus the state updates, so the ratio
//!   should be close to 4);
//! * an RK4 step that re-inverts the constant mass matrix at every derivative evaluation (what caching
//!   M⁻¹ at construction saves).
//!
//! `cargo bench -p auv-sitl --bench plant_step`. After criterion's figures, a summary line prints the
//! ratios from a plain timing loop of the same closures.

use std::hint::black_box;
use std::path::Path;
use std::time::Instant;

use auv_sitl::plant::{ActuatorCmd, Current, Plant, PlantState};
use criterion::Criterion;
use vehicle_file::VehicleFile;

struct Case {
    plant: Plant,
    state: PlantState,
    cmd: ActuatorCmd,
    current: Current,
}

fn case() -> Result<Case, String> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../params/vehicles/nps_auv.toml");
    let vehicle = VehicleFile::load(&path).map_err(|e| e.to_string())?;
    let plant = Plant::new(&vehicle).map_err(|e| e.to_string())?;
    // A turning, diving, rolling state in a current: every term of the model is live.
    let state = PlantState {
        u: 2.0,
        v: 0.12,
        w: 0.08,
        p: 0.03,
        q: 0.02,
        r: 0.06,
        z: 100.0,
        phi: 0.05,
        theta: -0.1,
        psi: 0.7,
        delta_r: 0.2,
        delta_s: -0.1,
        n_rpm: 1800.0,
        ..Default::default()
    };
    let cmd = ActuatorCmd { delta_r_rad: 0.25, delta_s_rad: -0.05, n_rpm: 2000.0, ..Default::default() };
    let current = Current { speed_mps: 0.25, direction_rad: 0.0, vertical_mps: 0.0 };
    Ok(Case { plant, state, cmd, current })
}

const DT_S: f64 = 0.01;

fn step(c: &Case, s: &mut PlantState) {
    c.plant.step_rk4(s, &c.cmd, &c.current, DT_S);
}

fn derivatives(c: &Case, s: &PlantState) -> PlantState {
    c.plant.derivatives(s, &c.cmd, &c.current)
}

/// Baseline: the same step with M⁻¹ recomputed at each of the four evaluations.
fn step_reinverting(c: &Case, s: &mut PlantState) {
    for _ in 0..4 {
        black_box(c.plant.mass_matrix_inverse_recomputed().ok());
    }
    c.plant.step_rk4(s, &c.cmd, &c.current, DT_S);
}

fn time_ns(iters: u32, mut f: impl FnMut()) -> f64 {
    let t0 = Instant::now();
    for _ in 0..iters {
        f();
    }
    t0.elapsed().as_secs_f64() * 1e9 / f64::from(iters)
}

/// CPU time of this thread [s] from /proc/thread-self/stat (utime + stime, clock ticks of 10 ms):
/// on a shared, oversubscribed machine wall time includes the time other processes hold the core.
fn thread_cpu_s() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/thread-self/stat").ok()?;
    let after = stat.rsplit_once(')')?.1;
    let f: Vec<&str> = after.split_whitespace().collect();
    let utime: f64 = f.get(11)?.parse().ok()?;
    let stime: f64 = f.get(12)?.parse().ok()?;
    Some((utime + stime) / 100.0)
}

fn main() {
    let c = match case() {
        Ok(c) => c,
        Err(e) => {
            eprintln!("plant_step bench: {e}");
            std::process::exit(1);
        }
    };
    let mut crit = Criterion::default().configure_from_args();
    {
        let mut g = crit.benchmark_group("plant");
        g.bench_function("rk4_step", |b| b.iter_batched_ref(|| c.state, |s| step(&c, black_box(s)), criterion::BatchSize::SmallInput));
        g.bench_function("derivatives", |b| b.iter(|| derivatives(&c, black_box(&c.state))));
        g.bench_function("rk4_step_reinverting_M", |b| {
            b.iter_batched_ref(|| c.state, |s| step_reinverting(&c, black_box(s)), criterion::BatchSize::SmallInput)
        });
        g.finish();
    }
    crit.final_summary();

    // Same-run ratios from a plain loop (state reset every 1000 steps to stay near the bench state).
    let iters = 200_000;
    let mut s = c.state;
    let mut k = 0u32;
    let t_step = time_ns(iters, || {
        k += 1;
        if k.is_multiple_of(1000) {
            s = c.state;
        }
        step(&c, black_box(&mut s));
    });
    let t_der = time_ns(iters, || {
        black_box(derivatives(&c, black_box(&c.state)));
    });
    let mut s2 = c.state;
    let mut k2 = 0u32;
    let t_reinv = time_ns(iters, || {
        k2 += 1;
        if k2.is_multiple_of(1000) {
            s2 = c.state;
        }
        step_reinverting(&c, black_box(&mut s2));
    });
    // CPU-time figure of the RK4 step over ~3 s (load-independent to the 10 ms tick).
    let cpu_ns = (|| {
        let n = 2_000_000u32;
        let c0 = thread_cpu_s()?;
        let mut s3 = c.state;
        for i in 0..n {
            if i % 1000 == 0 {
                s3 = c.state;
            }
            step(&c, black_box(&mut s3));
        }
        let c1 = thread_cpu_s()?;
        let mut s4 = c.state;
        let d0 = thread_cpu_s()?;
        for _ in 0..n {
            black_box(derivatives(&c, black_box(&s4)));
            s4.u += 0.0;
        }
        let d1 = thread_cpu_s()?;
        Some(((c1 - c0) * 1e9 / f64::from(n), (d1 - d0) * 1e9 / f64::from(n)))
    })();
    if let Some((step_cpu, der_cpu)) = cpu_ns {
        println!("summary (thread CPU time): rk4 step {step_cpu:.0} ns, derivatives {der_cpu:.0} ns, ratio {:.2}", step_cpu / der_cpu);
    }
    println!(
        "summary (wall): rk4 step {t_step:.0} ns (goal <= 1000 ns); derivatives {t_der:.0} ns, step/derivatives = {:.2}; \
         step re-inverting M {t_reinv:.0} ns, re-inverting/cached = {:.2}",
        t_step / t_der,
        t_reinv / t_step
    );
}
