//! Controller-level tests: u_com bounds, speed kept, baselines, rejected inputs, closed loop.

use super::pid::tests::{DRAG, surge_step};
use super::*;

fn level(u: f64) -> SpeedInput {
    SpeedInput { u_mps: u, ..Default::default() }
}

fn run(ctrl: &mut SpeedController, u0: f64, secs: f64, dt: f64, mut state: impl FnMut(f64, f64) -> SpeedInput) -> (f64, Vec<SpeedOutput>) {
    let mut u = u0;
    let mut outs = Vec::new();
    let mut t = 0.0;
    while t < secs {
        let o = ctrl.tick(&state(t, u), dt);
        u = surge_step(u, o.thrust_n, dt);
        outs.push(o);
        t += dt;
    }
    (u, outs)
}

#[test]
fn straight_level_goes_to_u_max_and_stays() {
    let mut c = SpeedController::new(SpeedParams::default(), StrategyKind::Switching).unwrap();
    let (u, outs) = run(&mut c, 2.0, 120.0, 0.05, |_, u| level(u));
    for o in &outs {
        assert!((1.8..=2.5).contains(&o.u_com_mps));
        assert!((0.0..=2000.0).contains(&o.thrust_n));
    }
    assert_eq!(c.u_com_mps(), 2.5, "f1(0) > 0 drives u_com to u_max, where (20) keeps it");
    assert!((u - 2.5).abs() < 0.02, "vehicle speed {u}");
    println!("straight: strategies {:?}, switches {}", outs.last().map(|o| o.strategy), c.switches());
}

/// A controller whose law always selects strategy `i` once χ ≠ 0: weight 1 on `i`, the other A_i
/// shifted by +5·I, so that their forms exceed Q_i's by 10·χᵀPχ > 0.
fn forced(i: usize) -> SpeedController {
    let mut w = [0.0; 3];
    w[i] = 1.0;
    let p = SpeedParams { w_lever: w[0], w_vertical: w[1], w_kept: w[2], dwell_s: 0.0, ..Default::default() };
    let good = LinearPlant::default().closed_loop(2.0);
    let bad = good + Mat5::identity() * 5.0;
    let mut a = [bad; 3];
    a[i] = good;
    SpeedController::with_matrices(p, a).unwrap()
}

#[test]
fn hard_turn_slows_to_u_min_under_the_lever_strategy() {
    let mut c = forced(0);
    let r = 6f64.to_radians();
    let (u, outs) = run(&mut c, 2.0, 60.0, 0.05, |_, u| SpeedInput { u_mps: u, r_rps: r, ..Default::default() });
    assert!(outs.iter().skip(1).all(|o| o.strategy == Strategy::LeverPlane));
    // f1(6 °/s) ≈ −0.99: 0.05·0.99 m/s² takes u_com from 2.0 to 1.8 in ≈ 4 s, then (20) keeps it
    assert_eq!(c.u_com_mps(), 1.8);
    assert!((u - 1.8).abs() < 0.02, "{u}");
    for o in &outs {
        assert!((1.8..=2.5).contains(&o.u_com_mps));
    }
}

#[test]
fn vertical_strategy_on_a_dive_speeds_up_then_slows_down() {
    let mut c = forced(1);
    let mut u_com = Vec::new();
    let (_, outs) = run(&mut c, 2.0, 40.0, 0.05, |t, u| {
        let (w, q_dps, th_deg): (f64, f64, f64) = if t < 8.0 {
            (-0.1, -2.5, -2.5 * t) // entry: nose down toward −25°
        } else if t < 20.0 {
            (0.0, 0.0, -20.0) // steady dive: ŵ in the dead band
        } else if t < 30.0 {
            (0.1, 2.0, -20.0 + 2.0 * (t - 20.0)) // levelling off at depth
        } else {
            (0.0, 0.0, 0.0)
        };
        SpeedInput { u_mps: u, w_mps: w, q_rps: q_dps.to_radians(), theta_rad: th_deg.to_radians(), ..Default::default() }
    });
    for (k, o) in outs.iter().enumerate() {
        u_com.push((k as f64 * 0.05, o.u_com_mps));
    }
    let at = |t: f64| u_com.iter().find(|(tt, _)| *tt >= t).map(|x| x.1).unwrap();
    assert!(at(7.9) > 2.0 + 0.2, "entry accelerates: {}", at(7.9));
    assert!((at(19.9) - at(8.1)).abs() < 1e-9, "steady dive holds");
    assert!(at(29.9) < at(19.9) - 0.2, "levelling decelerates: {} → {}", at(19.9), at(29.9));
}

#[test]
fn speed_kept_holds_at_bounds() {
    // the law always picks σ = 3: between the bounds the command is held (our reading of (20))
    let mut c = forced(2);
    let (_, outs) = run(&mut c, 2.3, 20.0, 0.05, |_, u| level(u));
    assert!(outs.iter().skip(1).all(|o| o.strategy == Strategy::SpeedKept));
    assert!(outs.iter().all(|o| o.u_com_mps == 2.0), "kept holds the command");
}

#[test]
fn pid_baseline_holds_spd_cruise() {
    let mut c = SpeedController::new(SpeedParams::default(), StrategyKind::Pid).unwrap();
    let (u, outs) = run(&mut c, 1.8, 120.0, 0.05, |t, u| SpeedInput {
        u_mps: u,
        r_rps: if t > 10.0 { 0.1 } else { 0.0 },
        ..Default::default()
    });
    assert!((u - 2.0).abs() < 0.005);
    assert!(outs.iter().all(|o| o.strategy == Strategy::PidCruise && o.u_com_mps == 2.0 && !o.switched));
    assert_eq!(c.switches(), 0);
}

#[test]
fn thrust_baseline_holds_thr_cruise() {
    let mut c = SpeedController::new(SpeedParams::default(), StrategyKind::Thrust).unwrap();
    let (u, outs) = run(&mut c, 1.8, 200.0, 0.05, |_, u| level(u));
    assert!(outs.iter().all(|o| o.thrust_n == 222.0 && o.strategy == Strategy::ThrustKept));
    assert!((u - (222.0f64 / DRAG).sqrt()).abs() < 0.01, "{u}");
}

#[test]
fn bad_inputs_are_rejected_and_counted() {
    let mut c = SpeedController::new(SpeedParams::default(), StrategyKind::Switching).unwrap();
    let good = c.tick(&level(2.0), 0.05);
    for (inp, dt) in [
        (level(f64::NAN), 0.05),
        (SpeedInput { q_rps: f64::INFINITY, ..level(2.0) }, 0.05),
        (level(2.0), 0.0),
        (level(2.0), -0.1),
        (level(2.0), f64::NAN),
    ] {
        assert_eq!(c.tick(&inp, dt), good);
    }
    assert_eq!(c.rejected_ticks(), 5);
}

#[test]
fn parameters_are_validated() {
    let bad = SpeedParams { u_min_mps: 2.6, ..Default::default() };
    assert!(matches!(SpeedController::new(bad, StrategyKind::Pid), Err(SpeedError::Inconsistent(_))));
    let bad = SpeedParams { k1_mps2: f64::NAN, ..Default::default() };
    assert!(matches!(SpeedController::new(bad, StrategyKind::Pid), Err(SpeedError::OutOfRange { name: "k1_mps2", .. })));
    let bad = SpeedParams { w_kept: 0.5, ..Default::default() };
    assert!(SpeedController::new(bad, StrategyKind::Switching).is_err());
    assert_eq!("pid".parse::<StrategyKind>().unwrap(), StrategyKind::Pid);
    assert!("fast".parse::<StrategyKind>().is_err());
}

#[test]
fn unstable_average_is_reported_by_the_controller() {
    let mut a1 = -Mat5::identity();
    a1[(0, 1)] = 4.0;
    let mut a2 = -Mat5::identity();
    a2[(1, 0)] = 4.0;
    let e = SpeedController::with_matrices(SpeedParams::default(), [a1, a2, -Mat5::identity()]).unwrap_err();
    assert!(matches!(e, SpeedError::Switching(SwitchingError::AverageNotHurwitz { .. })), "{e}");
    println!("{e}");
}

#[test]
fn dive_profile_uses_the_switching_law() {
    // scripted dive: entry (θ → −25°, w < 0), steady, levelling (w > 0); count strategies
    let mut c = SpeedController::new(SpeedParams::default(), StrategyKind::Switching).unwrap();
    let (_, outs) = run(&mut c, 2.0, 90.0, 0.05, |t, u| {
        let (w, q_dps, th_deg): (f64, f64, f64) = if t < 10.0 {
            (-0.1, -2.5, -2.5 * t)
        } else if t < 60.0 {
            (0.0, 0.0, -25.0)
        } else if t < 72.5 {
            (0.1, 2.0, -25.0 + 2.0 * (t - 60.0))
        } else {
            (0.0, 0.0, 0.0)
        };
        SpeedInput { u_mps: u, w_mps: w, q_rps: q_dps.to_radians(), theta_rad: th_deg.to_radians(), ..Default::default() }
    });
    let count = |s| outs.iter().filter(|o| o.strategy == s).count();
    println!(
        "dive: lever {} vertical {} kept {} ticks, {} switches",
        count(Strategy::LeverPlane),
        count(Strategy::VerticalPlane),
        count(Strategy::SpeedKept),
        c.switches()
    );
    // dwell bounds the rate: at most one switch per dwell time
    assert!(c.switches() as f64 <= 90.0 / c.params().dwell_s + 1.0);
    assert!(outs.iter().all(|o| (1.8..=2.5).contains(&o.u_com_mps)));
}
