use super::*;
use crate::model::{ModelCoefficients, ObserverModel};
use crate::observer::baseline::LuenbergerObserver;
use crate::observer::rules::{PremiseRanges, TsModel};
use crate::rng::SplitMix64;
use nalgebra::{Vector3, Vector5};

fn model() -> ObserverModel {
    ObserverModel::from_coefficients(ModelCoefficients::nps_auv_reference()).expect("model")
}

/// The rule model, pole-shift gains for C = I (α = 0.5) and those gains with the u, v, w columns
/// dropped for C = [`Sensing::Gyros`].
fn pole_shift_with_gyros(m: &ObserverModel) -> (TsModel, RuleGains, RuleGains) {
    let ts = TsModel::build(m, &PremiseRanges::default());
    let full = RuleGains::pole_shift(&ts, 0.5);
    let c = Sensing::Gyros.c();
    let gyros = RuleGains { p: full.p, l: full.l.iter().map(|l| l * c).collect(), alpha: 0.0 };
    (ts, full, gyros)
}

fn ts_observer(m: &ObserverModel, params: ObserverParams, x0: Vector5<f64>) -> TsObserver {
    let ts = TsModel::build(m, &PremiseRanges::default());
    let gains = RuleGains::pole_shift(&ts, 0.5);
    TsObserver::new(ts, gains, params, x0).expect("observer")
}

/// A manoeuvre inside the envelope: thrust around trim, rudder and stern planes as sines.
fn input(t: f64) -> Vector3<f64> {
    let deg = std::f64::consts::PI / 180.0;
    Vector3::new(
        250.0 + 60.0 * (0.05 * t).sin(),
        15.0 * deg * (2.0 * std::f64::consts::PI * t / 25.0).sin(),
        8.0 * deg * (2.0 * std::f64::consts::PI * t / 17.0).sin(),
    )
}

/// Truth: ẋ = f(x, τ) + d, RK4 with 5 sub-steps per sample, τ held over the sample.
fn plant_step(m: &ObserverModel, x: &Vector5<f64>, tau: &Vector3<f64>, d: &Vector5<f64>, dt: f64) -> Vector5<f64> {
    let f = |x: &Vector5<f64>| m.f(x, tau) + d;
    let mut x = *x;
    for _ in 0..5 {
        x = rk4_step(&f, &x, dt / 5.0);
    }
    x
}

struct Run {
    err_end: f64,
    err_rms_last_half: f64,
    theta_max_first: f64,
    theta_max_second: f64,
    a_hat_end: Vector5<f64>,
}

fn run(obs: &mut dyn StateObserver, adaptive_norm: &dyn Fn(&dyn StateObserver) -> f64, d: Vector5<f64>, t_end: f64, noise: f64) -> Run {
    let m = model();
    let dt = 0.02;
    let mut x = Vector5::new(2.0, 0.0, 0.0, 0.0, 0.0);
    let mut rng = SplitMix64(7);
    let n = (t_end / dt) as usize;
    let mut sq = 0.0;
    let mut cnt = 0usize;
    let (mut th1, mut th2): (f64, f64) = (0.0, 0.0);
    let mut err_end = 0.0;
    for k in 0..n {
        let t = k as f64 * dt;
        let tau = input(t);
        x = plant_step(&m, &x, &tau, &d, dt);
        let y = x + Vector5::from_fn(|_, _| noise * (2.0 * rng.next_f64() - 1.0));
        let est = obs.update(&y, &tau, dt).expect("update").x_hat;
        let e = (est - x).norm();
        if k >= n / 2 {
            sq += e * e;
            cnt += 1;
        }
        let th = adaptive_norm(obs);
        if k < n / 2 {
            th1 = th1.max(th)
        } else {
            th2 = th2.max(th)
        }
        err_end = e;
    }
    Run {
        err_end,
        err_rms_last_half: (sq / cnt.max(1) as f64).sqrt(),
        theta_max_first: th1,
        theta_max_second: th2,
        a_hat_end: obs.estimate().a_hat,
    }
}

fn no_theta(_: &dyn StateObserver) -> f64 {
    0.0
}

#[test]
fn converges_on_the_model_itself_from_0_3_mps_off() {
    let m = model();
    let x0 = Vector5::new(2.3, 0.0, 0.0, 0.0, 0.0); // truth starts at 2.0 m/s
    let mut o = ts_observer(&m, ObserverParams::default(), x0);
    let r = run(&mut o, &no_theta, Vector5::zeros(), 20.0, 0.0);
    println!("T-S observer on its own model: |e| after 20 s = {:.2e}, RMS over 10-20 s = {:.2e}", r.err_end, r.err_rms_last_half);
    assert!(r.err_end < 2e-3, "{}", r.err_end);
    // convergence rate: after 10 s the initial 0.3 m/s must be down by e^{-αt}-ish (α = 0.5)
    let mut o = ts_observer(&m, ObserverParams { adaptive: false, ..Default::default() }, x0);
    let r2 = run(&mut o, &no_theta, Vector5::zeros(), 10.0, 0.0);
    println!("  without adaptation: |e| after 10 s = {:.2e}", r2.err_end);
    // what remains without adaptation is the T-S approximation error (≈1e-2 m/s² here) over α
    assert!(r2.err_end < 1.5e-2, "{}", r2.err_end);
}

#[test]
fn collapsed_and_per_rule_blends_give_the_same_estimates() {
    let m = model();
    let x0 = Vector5::new(2.3, 0.05, 0.0, 0.0, 0.0);
    let mut a = ts_observer(&m, ObserverParams::default(), x0);
    let mut b = ts_observer(&m, ObserverParams { blend: BlendMode::PerRule, ..Default::default() }, x0);
    assert!(a.gains_are_sparse());
    let mut x = Vector5::new(2.0, 0.0, 0.0, 0.0, 0.0);
    for k in 0..500 {
        let tau = input(k as f64 * 0.02);
        x = plant_step(&m, &x, &tau, &Vector5::zeros(), 0.02);
        let ea = a.update(&x, &tau, 0.02).unwrap().x_hat;
        let eb = b.update(&x, &tau, 0.02).unwrap().x_hat;
        assert!((ea - eb).amax() < 1e-11, "step {k}: {}", (ea - eb).amax());
    }
}

#[test]
fn collapsed_and_per_rule_agree_with_dense_gains_too() {
    let m = model();
    let ts = TsModel::build(&m, &PremiseRanges::default());
    let mut g = RuleGains::pole_shift(&ts, 0.5);
    let mut rng = SplitMix64(9);
    for l in g.l.iter_mut() {
        *l += Matrix5::from_fn(|_, _| 0.02 * (rng.next_f64() - 0.5));
    }
    let x0 = Vector5::new(2.3, 0.05, 0.0, 0.0, 0.0);
    let mut a = TsObserver::new(ts.clone(), g.clone(), ObserverParams::default(), x0).unwrap();
    let mut b = TsObserver::new(ts, g, ObserverParams { blend: BlendMode::PerRule, ..Default::default() }, x0).unwrap();
    assert!(!a.gains_are_sparse());
    let mut x = Vector5::new(2.0, 0.0, 0.0, 0.0, 0.0);
    for k in 0..500 {
        let tau = input(k as f64 * 0.02);
        x = plant_step(&m, &x, &tau, &Vector5::zeros(), 0.02);
        let ea = a.update(&x, &tau, 0.02).unwrap().x_hat;
        let eb = b.update(&x, &tau, 0.02).unwrap().x_hat;
        assert!((ea - eb).amax() < 1e-11, "step {k}: {}", (ea - eb).amax());
    }
}

#[test]
fn rejects_non_finite_inputs_and_bad_dt_and_counts_them() {
    let m = model();
    let x0 = Vector5::new(2.0, 0.0, 0.0, 0.0, 0.0);
    let mut o = ts_observer(&m, ObserverParams::default(), x0);
    let tau = Vector3::new(220.0, 0.0, 0.0);
    let before = *o.estimate();
    let mut y = x0;
    y[3] = f64::NAN;
    assert!(matches!(o.update(&y, &tau, 0.02), Err(ObserverError::NonFiniteInput { .. })));
    assert!(matches!(o.update(&x0, &Vector3::new(f64::INFINITY, 0.0, 0.0), 0.02), Err(ObserverError::NonFiniteInput { .. })));
    assert!(matches!(o.update(&x0, &tau, -0.02), Err(ObserverError::InvalidDt { .. })));
    assert!(matches!(o.update(&x0, &tau, 0.0), Err(ObserverError::InvalidDt { .. })));
    assert!(matches!(o.update(&x0, &tau, f64::NAN), Err(ObserverError::InvalidDt { .. })));
    assert!(matches!(o.predict(f64::NAN), Err(ObserverError::InvalidDt { .. })));
    assert_eq!(o.stats().rejected, 6);
    assert_eq!(o.stats().updates, 0);
    assert_eq!(*o.estimate(), before, "a rejected sample leaves the estimate alone");
    assert!(o.update(&x0, &tau, 0.02).is_ok());
}

#[test]
fn non_finite_estimate_resets_to_the_measurement_and_reports_it() {
    let m = model();
    let x0 = Vector5::new(2.0, 0.0, 0.0, 0.0, 0.0);
    let mut o = ts_observer(&m, ObserverParams::default(), x0);
    let tau = Vector3::new(220.0, 0.0, 0.0);
    let huge = Vector5::new(1e300, 1e300, -1e300, 1e300, 1e300); // finite, but the step overflows
    let r = o.update(&huge, &tau, 0.02);
    assert!(matches!(r, Err(ObserverError::EstimateReset { resets: 1 })), "{r:?}");
    assert_eq!(o.stats().resets, 1);
    let e = o.estimate();
    assert!(e.x_hat.iter().all(|v| v.is_finite()));
    let (ad, bd, a) = o.adaptive_estimates();
    assert!(ad.amax() == 0.0 && bd.amax() == 0.0 && a.amax() == 0.0);
    // and it carries on normally afterwards
    o.reset(&x0);
    assert!(o.update(&x0, &tau, 0.02).is_ok());
}

#[test]
fn predict_without_measurements_and_reinit_after_a_gap() {
    let m = model();
    let (x0, tau0) = m.trim(2.0);
    let mut o = ts_observer(&m, ObserverParams::default(), x0);
    for _ in 0..50 {
        o.update(&x0, &tau0, 0.02).unwrap();
    }
    for _ in 0..10 {
        o.predict(0.02).unwrap();
    }
    let e = *o.estimate();
    assert!((e.since_measurement_s - 0.2).abs() < 1e-12);
    assert!((e.x_hat - x0).amax() < 1e-3, "{}", e.x_hat);
    assert_eq!(o.stats().predictions, 10);
    // a 5 s gap: re-initialised from y
    let y = Vector5::new(2.2, 0.01, 0.0, 0.0, 0.0);
    let e = o.update(&y, &tau0, 5.0).unwrap();
    assert_eq!(e.x_hat, y);
    assert_eq!(e.since_measurement_s, 0.0);
    assert_eq!(o.stats().reinits, 1);
}

#[test]
fn leakage_keeps_adaptive_estimates_bounded_under_a_constant_disturbance() {
    let m = model();
    let d = Vector5::new(0.02, -0.01, 0.015, 0.004, -0.003); // m/s², rad/s²
    let theta = |o: &dyn StateObserver| o.estimate().disturbance.norm();
    let x0 = Vector5::new(2.0, 0.0, 0.0, 0.0, 0.0);
    let noise = 0.005;
    let mut with = ts_observer(&m, ObserverParams::default(), x0);
    let adaptive_norm = |o: &TsObserver| {
        let (ad, bd, a) = o.adaptive_estimates();
        (ad.norm_squared() + bd.norm_squared() + a.norm_squared()).sqrt()
    };
    // run manually to watch the parameter norm
    let dt = 0.02;
    let mut x = x0;
    let mut rng = SplitMix64(11);
    let n = (600.0 / dt) as usize;
    let (mut th1, mut th2): (f64, f64) = (0.0, 0.0);
    let (mut sq_with, mut sq_without, mut cnt) = (0.0, 0.0, 0);
    let mut without = ts_observer(&m, ObserverParams { adaptive: false, ..Default::default() }, x0);
    for k in 0..n {
        let tau = input(k as f64 * dt);
        x = plant_step(&m, &x, &tau, &d, dt);
        let y = x + Vector5::from_fn(|_, _| noise * (2.0 * rng.next_f64() - 1.0));
        let e1 = with.update(&y, &tau, dt).unwrap().x_hat - x;
        let e0 = without.update(&y, &tau, dt).unwrap().x_hat - x;
        let th = adaptive_norm(&with);
        if k < n / 2 {
            th1 = th1.max(th)
        } else {
            th2 = th2.max(th)
        }
        if k > n / 2 {
            sq_with += e1.norm_squared();
            sq_without += e0.norm_squared();
            cnt += 1;
        }
    }
    let rms_with = (sq_with / cnt as f64).sqrt();
    let rms_without = (sq_without / cnt as f64).sqrt();
    let dist = with.estimate().disturbance;
    println!(
        "constant disturbance {d:?}: ||theta|| max 0-300 s {th1:.3}, 300-600 s {th2:.3}; RMS error {rms_with:.2e} (adaptive) vs {rms_without:.2e} (none); estimated disturbance {:?}; theta-norm of disturbance estimate {:.3}",
        dist.as_slice(),
        theta(&with)
    );
    assert!(th2.is_finite() && th2 < 1.0, "bounded: {th2}");
    assert!(th2 <= 1.05 * th1 + 1e-3, "no drift: first half {th1}, second half {th2}");
    assert!(rms_with < rms_without, "adaptation helps: {rms_with} vs {rms_without}");
    // the estimated disturbance points the right way
    assert!((dist - d).norm() < 0.5 * d.norm(), "{dist} vs {d}");
}

#[test]
fn baseline_luenberger_converges_and_shares_the_api() {
    let m = model();
    let x0 = Vector5::new(2.3, 0.0, 0.0, 0.0, 0.0);
    let mut b = LuenbergerObserver::at_nominal(&m, 2.0, 0.5, x0).expect("baseline");
    // straight and level at the nominal point: exact model, converges like e^{-0.5 t}
    let (xt, tau0) = m.trim(2.0);
    for _ in 0..1000 {
        b.update(&xt, &tau0, 0.02).unwrap();
    }
    let e = (b.estimate().x_hat - xt).norm();
    assert!(e < 0.3 * (-0.5f64 * 20.0).exp() * 1.01 + 1e-9, "{e}");
    // eigenvalues of A0 − L0 at −λ
    let f = b.a0() - b.l0();
    assert!((f + Matrix5::identity() * 0.5).amax() < 1e-12);
    // the manoeuvre: both observers, same API (trait objects)
    let mut ts = ts_observer(&m, ObserverParams::default(), x0);
    let rt = run(&mut ts, &no_theta, Vector5::zeros(), 60.0, 0.0);
    let mut b = LuenbergerObserver::at_nominal(&m, 2.0, 0.5, x0).unwrap();
    let rb = run(&mut b, &no_theta, Vector5::zeros(), 60.0, 0.0);
    println!("manoeuvre, RMS error 30-60 s: T-S {:.2e}, nominal Luenberger {:.2e}", rt.err_rms_last_half, rb.err_rms_last_half);
    assert!(rb.err_rms_last_half < 0.1, "baseline stays reasonable: {}", rb.err_rms_last_half);
    assert!(rt.err_rms_last_half < rb.err_rms_last_half);
    // rejection behaviour is shared
    assert!(b.update(&Vector5::repeat(f64::NAN), &tau0, 0.02).is_err());
    assert_eq!(b.stats().rejected, 1);
    let _ = (rt.theta_max_first, rt.theta_max_second, rt.a_hat_end);
}

#[test]
fn gains_of_the_wrong_size_are_refused() {
    let m = model();
    let ts = TsModel::build(&m, &PremiseRanges::default());
    let mut g = RuleGains::pole_shift(&ts, 0.5);
    g.l.pop();
    let r = TsObserver::new(ts, g, ObserverParams::default(), Vector5::zeros());
    assert!(matches!(r, Err(ObserverError::GainCount { expected: 256, got: 255 })));
}

/// With the shipped LMI gains (`params/observer_gains.toml`, eq. 12), when they match the model:
/// load, hash-check and verify them as the companion does, then converge from 0.3 m/s off.
#[test]
fn converges_with_the_shipped_lmi_gains() {
    use crate::observer::gains::{GainsError, ObserverGains};
    let root = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let v = vehicle_file::VehicleFile::load(&root.join("params/vehicles/nps_auv.toml")).expect("vehicle file");
    let m = ObserverModel::from_vehicle(&v).expect("model");
    let ts = TsModel::build(&m, &PremiseRanges::default());
    let g = match ObserverGains::load_checked(root.join("params/observer_gains.toml"), &ts.a, &ts.c) {
        Ok(g) => g,
        Err(e @ (GainsError::Io { .. } | GainsError::Stale { .. })) => {
            eprintln!("skipped: shipped gains unavailable or stale ({e})");
            return;
        }
        Err(e) => panic!("shipped gains rejected: {e}"),
    };
    let x0 = Vector5::new(2.3, 0.0, 0.0, 0.0, 0.0);
    let mut o = TsObserver::new(ts, RuleGains::from(&g), ObserverParams::default(), x0).expect("observer");
    assert!(!o.gains_are_sparse(), "LMI gains have no one-premise structure");
    let r = run(&mut o, &no_theta, Vector5::zeros(), 20.0, 0.0);
    println!("LMI gains: |e| after 20 s = {:.2e}, RMS 10-20 s = {:.2e}", r.err_end, r.err_rms_last_half);
    assert!(r.err_end < 5e-3, "{}", r.err_end);
}

/// Gyros only (the DVL not locked): the adaptive estimates are held, q and r still converge to
/// the gyros, and u, v, w follow the model with the unknown input learned before. On the model
/// itself with a constant unknown input, 30 s of gyros only after 60 s of full sensing: û stays
/// within ~1 cm/s of the truth, while holding the last u is off by the speed change the
/// thrust ramp makes.
#[test]
fn gyros_only_holds_the_adaptation_and_predicts_through_the_model() {
    let m = model();
    let (ts, full, gyros) = pole_shift_with_gyros(&m);
    // the laws' Θφ(x̂) held (OBS_HOLD_TAU 0): on the noise-free model the laws are still converging
    // at the loss, which a 30 s low-pass lags (the filtered hold has its own test below)
    let params = ObserverParams { hold_filter_s: 0.0, ..ObserverParams::default() };
    let mut obs = TsObserver::new(ts, full, params, Vector5::new(2.0, 0.0, 0.0, 0.0, 0.0))
        .expect("observer")
        .with_gyro_gains(&gyros)
        .expect("gyro gains");
    assert!(obs.has_gyro_gains());
    let d = Vector5::new(-0.02, 0.01, 0.0, 0.0, 0.0);
    let dt = 0.02;
    let mut x = Vector5::new(2.0, 0.0, 0.0, 0.0, 0.0);
    let (mut u_last, mut max_err, mut max_hold_err) = (0.0, 0.0f64, 0.0f64);
    let mut theta_at_loss = None;
    for k in 0..(90.0 / dt) as usize {
        let t = k as f64 * dt;
        // thrust steps up by 40 % at t = 65 s, inside the dropout
        let mut tau = input(t);
        if t > 65.0 {
            tau[0] *= 1.4;
        }
        x = plant_step(&m, &x, &tau, &d, dt);
        if t < 60.0 {
            obs.update_sensed(&x, Sensing::Full, &tau, dt).expect("update");
            u_last = x[0];
        } else {
            let theta = *theta_at_loss.get_or_insert_with(|| obs.adaptive_estimates());
            let y = Vector5::new(f64::NAN, f64::NAN, f64::NAN, x[3], x[4]);
            let e = *obs.update_sensed(&y, Sensing::Gyros, &tau, dt).expect("gyros update");
            assert_eq!(obs.adaptive_estimates(), theta, "adaptation held");
            max_err = max_err.max((e.x_hat[0] - x[0]).abs());
            max_hold_err = max_hold_err.max((u_last - x[0]).abs());
            if t > 85.0 {
                assert!((e.x_hat[3] - x[3]).abs() < 0.02 && (e.x_hat[4] - x[4]).abs() < 0.02, "q, r follow the gyros: {e:?} truth {x:?}");
            }
        }
    }
    eprintln!("gyros only, 30 s: max |û − u| = {max_err:.4} m/s, holding the last u: {max_hold_err:.4} m/s");
    assert!(max_err < 0.05, "û error {max_err}");
    assert!(max_hold_err > 2.0 * max_err, "hold {max_hold_err} vs model {max_err}");
    // NaN in an unmeasured entry is not an error; NaN in a gyro is
    let bad = Vector5::new(0.0, 0.0, 0.0, f64::NAN, 0.0);
    assert!(obs.update_sensed(&bad, Sensing::Gyros, &input(0.0), dt).is_err());
}

/// With [`TsObserver::with_exact_model`] the open-loop prediction follows eq. (2)'s f itself; the
/// rule blend of the same coefficients differs from it inside the premise box (the chords of |q|,
/// |r|, u|u|).
#[test]
fn exact_model_predicts_with_the_nonlinear_f() {
    let m = model();
    let x0 = Vector5::new(1.7, 0.05, -0.03, 0.04, 0.11);
    let tau = Vector3::new(240.0, 0.1, -0.05);
    let dt = 1e-5;
    let slope = |exact: bool, x0: Vector5<f64>| {
        let mut o = ts_observer(&m, ObserverParams::default(), x0);
        if exact {
            o = o.with_exact_model(m.clone());
        }
        assert_eq!(o.uses_exact_model(), exact);
        let y = Vector5::new(f64::NAN, f64::NAN, f64::NAN, x0[3], x0[4]);
        o.update_sensed(&y, Sensing::Gyros, &tau, dt).expect("predict");
        (o.estimate().x_hat - x0) / dt
    };
    let f = m.f(&x0, &tau);
    let rel = |a: &Vector5<f64>| (a - f).norm() / f.norm();
    assert!(rel(&slope(true, x0)) < 1e-4, "exact: {} vs f {}", slope(true, x0), f);
    assert!(rel(&slope(false, x0)) > 1e-3, "the blend is not exact inside the box: {} vs f {}", slope(false, x0), f);
}

/// [`ObserverParams::hold_filter_s`]: the unknown input is low-passed while measured; on the
/// gyros-only steps that value drives the model, constant, and is what the estimate reports. On a
/// noisy measurement it is much closer to the disturbance than the instantaneous τ̂_d.
#[test]
fn filtered_hold_averages_the_noise_out_of_the_held_unknown_input() {
    let m = model();
    let bad = |v: f64| {
        TsObserver::new(
            TsModel::build(&m, &PremiseRanges::default()),
            RuleGains::pole_shift(&TsModel::build(&m, &PremiseRanges::default()), 0.5),
            ObserverParams { hold_filter_s: v, ..Default::default() },
            Vector5::zeros(),
        )
    };
    assert!(matches!(bad(f64::NAN), Err(ObserverError::InvalidParam(_))));
    assert!(matches!(bad(-1.0), Err(ObserverError::InvalidParam(_))));
    let (ts, full, gyros) = pole_shift_with_gyros(&m);
    let x0 = Vector5::new(2.0, 0.0, 0.0, 0.0, 0.0);
    let params = ObserverParams { hold_filter_s: 30.0, ..Default::default() };
    let mut obs = TsObserver::new(ts, full, params, x0).expect("observer").with_gyro_gains(&gyros).expect("gyro gains");
    assert_eq!(obs.filtered_unknown_input(), None);
    let d = Vector5::new(-0.02, 0.01, 0.0, 0.0, 0.0);
    let dt = 0.02;
    let mut x = x0;
    let mut rng = SplitMix64(11);
    let (mut inst, mut filt, mut n) = (0.0, 0.0, 0);
    for k in 0..(200.0 / dt) as usize {
        let t = k as f64 * dt;
        let tau = input(t);
        x = plant_step(&m, &x, &tau, &d, dt);
        let mut y = x;
        for i in 0..3 {
            y[i] += 0.017 * (2.0 * rng.next_f64() - 1.0);
        }
        obs.update_sensed(&y, Sensing::Full, &tau, dt).expect("update");
        if t > 100.0 && k % 50 == 0 {
            let f = obs.filtered_unknown_input().expect("filtered");
            inst += (obs.estimate().disturbance[0] - d[0]).powi(2);
            filt += (f[0] - d[0]).powi(2);
            n += 1;
        }
    }
    let (inst, filt) = ((inst / n as f64).sqrt(), (filt / n as f64).sqrt());
    eprintln!("surge unknown input vs d: instantaneous {inst:.5}, filtered {filt:.5} m/s²");
    assert!(filt < 0.5 * inst, "filtered {filt} vs instantaneous {inst}");
    // the gyros-only steps hold the filtered value, constant, Θ untouched
    let held = obs.filtered_unknown_input().expect("filtered");
    let theta = obs.adaptive_estimates();
    for k in 0..100 {
        let tau = input(200.0 + k as f64 * dt);
        let y = Vector5::new(f64::NAN, f64::NAN, f64::NAN, x[3], x[4]);
        let e = *obs.update_sensed(&y, Sensing::Gyros, &tau, dt).expect("gyros");
        assert_eq!(e.disturbance, held);
        assert_eq!(obs.filtered_unknown_input(), Some(held));
    }
    assert_eq!(obs.adaptive_estimates(), theta);
}

/// [`StateObserver::set_water_current`]: the model is evaluated at ν_r = x̂ − ν_c (premises too)
/// and ν̇_c added, on every kind of step: with the exact f, the slope of a measured step that
/// starts on the measurement, of a gyros-only step and of a prediction is f(x̂ − ν_c) + ν̇_c.
#[test]
fn in_a_current_the_model_is_the_still_water_one_at_nu_r() {
    let m = model();
    let x0 = Vector5::new(2.2, 0.08, -0.03, 0.02, 0.05);
    let tau = Vector3::new(300.0, 0.1, -0.05);
    let nu_c = Vector3::new(-0.4, 0.25, 0.05);
    let omega = Vector3::new(0.01, x0[3], x0[4]);
    let current = WaterCurrent { nu_c, nu_c_dot: -omega.cross(&nu_c) };
    let x_r = Vector5::new(x0[0] - nu_c[0], x0[1] - nu_c[1], x0[2] - nu_c[2], x0[3], x0[4]);
    let d = current.nu_c_dot;
    let want = m.f(&x_r, &tau) + Vector5::new(d[0], d[1], d[2], 0.0, 0.0);
    let dt = 1e-5;
    let (ts, gains, gyros) = pole_shift_with_gyros(&m);
    let params = ObserverParams { adaptive: false, ..ObserverParams::default() };
    let fresh = || {
        let mut o = TsObserver::new(ts.clone(), gains.clone(), params, x0)
            .expect("observer")
            .with_gyro_gains(&gyros)
            .expect("gyro gains")
            .with_exact_model(m.clone());
        o.set_water_current(Some(current));
        o
    };
    let rel = |x: &Vector5<f64>| ((x - x0) / dt - want).norm() / want.norm();
    let mut o = fresh();
    let full = o.update(&x0, &tau, dt).expect("update").x_hat;
    let mut o = fresh();
    let gyro = o.update_sensed(&Vector5::new(f64::NAN, f64::NAN, f64::NAN, x0[3], x0[4]), Sensing::Gyros, &tau, dt).expect("gyros").x_hat;
    let mut o = fresh();
    o.update(&x0, &tau, 1e-9).expect("input");
    let pred = o.predict(dt).expect("predict").x_hat;
    for (what, x) in [("full", full), ("gyros", gyro), ("predict", pred)] {
        assert!(rel(&x) < 1e-4, "{what}: slope {} vs f(x − ν_c) + ν̇_c {want}", (x - x0) / dt);
    }
    // and it is not the still-water slope
    let mut o = fresh();
    o.set_water_current(None);
    let still = o.update(&x0, &tau, dt).expect("update").x_hat;
    assert!(rel(&still) > 0.05, "still water: {}", (still - x0) / dt);
    // a non-finite current is refused (the still-water model stays)
    let mut o = fresh();
    o.set_water_current(Some(WaterCurrent { nu_c: Vector3::new(f64::NAN, 0.0, 0.0), nu_c_dot: Vector3::zeros() }));
    assert_eq!(o.update(&x0, &tau, dt).expect("update").x_hat, still);
}

/// Why the current belongs in the model: a vehicle in a 0.5 m/s current whose thrust changes by
/// ±25 % loses its velocity measurement for 60 s. The still-water observer holds the current's
/// effect as the additive acceleration it learned at the loss, f(x − ν_c) − f(x), which the drag's
/// current term 2X_uu u c makes wrong as soon as the speed changes; given the current, the model
/// is the truth's and only the held residual (≈ 0 here) is carried.
#[test]
fn through_a_dropout_the_model_in_the_current_keeps_surge_where_still_water_loses_it() {
    let m = model();
    let (ts, full, gyros) = pole_shift_with_gyros(&m);
    let nu_c = Vector3::new(-0.5, 0.0, 0.0); // against the vehicle, along its axis
    let current = WaterCurrent { nu_c, nu_c_dot: Vector3::zeros() };
    let shift = Vector5::new(nu_c[0], nu_c[1], nu_c[2], 0.0, 0.0);
    let dt = 0.02;
    let run = |in_model: bool| {
        let x0 = Vector5::new(2.0, 0.0, 0.0, 0.0, 0.0);
        let mut obs = TsObserver::new(ts.clone(), full.clone(), ObserverParams::default(), x0)
            .expect("observer")
            .with_gyro_gains(&gyros)
            .expect("gyro gains");
        obs.set_water_current(in_model.then_some(current));
        let mut x = x0;
        let mut sq = 0.0;
        let mut n = 0;
        for k in 0..(260.0 / dt) as usize {
            let t = k as f64 * dt;
            // cruise thrust; in the dropout (200–260 s) a step down by a quarter, as a turn's u_min
            let tau = Vector3::new(if t > 205.0 { 240.0 } else { 320.0 }, 0.0, 0.0);
            let f = |x: &Vector5<f64>| m.f(&(x - shift), &tau);
            for _ in 0..5 {
                x = rk4_step(&f, &x, dt / 5.0);
            }
            if t < 200.0 {
                obs.update_sensed(&x, Sensing::Full, &tau, dt).expect("update");
            } else {
                let y = Vector5::new(f64::NAN, f64::NAN, f64::NAN, x[3], x[4]);
                let e = obs.update_sensed(&y, Sensing::Gyros, &tau, dt).expect("gyros");
                sq += (e.x_hat[0] - x[0]).powi(2);
                n += 1;
            }
        }
        (sq / f64::from(n)).sqrt()
    };
    let (still, nu_r) = (run(false), run(true));
    eprintln!("û RMS in the dropout: still water {still:.4} m/s, ν_r {nu_r:.4} m/s");
    assert!(nu_r < 0.01, "ν_r: {nu_r}");
    assert!(still > 4.0 * nu_r && still > 0.02, "still water {still} vs ν_r {nu_r}");
}
