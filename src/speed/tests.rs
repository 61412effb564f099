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
    let p = SpeedParams { w_lever: w[0], w_vertical: w[1], w_kept: w[2], dwell_s: 0.0, sw_tie: 0.0, ..Default::default() };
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
    let (u, outs) = run(&mut c, 2.0, 60.0, 0.05, |_, u| SpeedInput { u_mps: u, r_radps: r, ..Default::default() });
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
        SpeedInput { u_mps: u, w_mps: w, q_radps: q_dps.to_radians(), theta_rad: th_deg.to_radians(), ..Default::default() }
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
    let (u, outs) =
        run(&mut c, 1.8, 120.0, 0.05, |t, u| SpeedInput { u_mps: u, r_radps: if t > 10.0 { 0.1 } else { 0.0 }, ..Default::default() });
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
        (SpeedInput { q_radps: f64::INFINITY, ..level(2.0) }, 0.05),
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
fn strategy_names_are_the_cli_spellings() {
    // users type these, plans list them and runs.csv carries them: they must not move
    let names: Vec<String> = StrategyKind::TABLE_ORDER.iter().map(|k| k.name()).collect();
    assert_eq!(names, ["pid", "thrust", "switching", "switching-preview"]);
    for k in <StrategyKind as clap::ValueEnum>::value_variants() {
        assert_eq!(StrategyKind::from_name(&k.name()), Some(*k));
        assert_eq!(k.to_string(), k.name());
        assert!(StrategyKind::TABLE_ORDER.contains(k));
    }
    assert_eq!(StrategyKind::from_name("PID"), None);
    assert_eq!(StrategyKind::expected_names(), "pid, thrust, switching or switching-preview");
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
        SpeedInput { u_mps: u, w_mps: w, q_radps: q_dps.to_radians(), theta_rad: th_deg.to_radians(), ..Default::default() }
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

// ---- the decomposition reading of (22)–(27) with the observer model's A_0 ----

fn observer_a0() -> Mat5 {
    let vf = vehicle_file::VehicleFile::load(&std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("params/vehicles/nps_auv.toml"))
        .expect("vehicle file");
    let model = crate::model::ObserverModel::from_vehicle(&vf).expect("observer model");
    switching::closed_loop_from_model(&model, &LinearPlant::default(), 2.0)
}

fn sym_eigs(q: &Mat5) -> Vec<f64> {
    let mut e: Vec<f64> = q.symmetric_eigenvalues().iter().copied().collect();
    e.sort_by(|a, b| a.partial_cmp(b).unwrap());
    e
}

/// The observer-model A_0 is Hurwitz; with the decomposition A_i = Ã_0Π_i/w_i every Q_i is
/// negative semidefinite (negative on its own plane, ≈ 0 elsewhere): the printed (27) would never
/// fire. Printed numbers are quoted in the README results.
#[test]
fn observer_model_closed_loop_and_q_definiteness() {
    let a0 = observer_a0();
    let re = switching::max_real_eigenvalue(&a0).unwrap();
    println!("A_0 (observer model at 2 m/s, SI chi):\n{a0:.4}max Re lambda(A_0) = {re:.4}");
    assert!(re < 0.0);
    let p = SpeedParams::default();
    let c = SpeedController::with_closed_loop(p, StrategyKind::Switching, &a0).unwrap();
    let law = c.law().unwrap();
    for (i, q) in law.q().iter().enumerate() {
        let e = sym_eigs(q);
        println!("Q_{} eigenvalues {:?}", i + 1, e.iter().map(|v| (v * 1e4).round() / 1e4).collect::<Vec<_>>());
        assert!(e[4] < 0.05, "Q_{} has a clearly positive eigenvalue: {e:?}", i + 1);
        assert!(e[0] < -1.0);
    }
    // the coupled reading (`SpeedController::with_plant`), for comparison (all negative definite
    // or nearly)
    let old = SwitchingLaw::new(switching::strategy_matrices(&LinearPlant::default(), &p), [1.0 / 3.0; 3], 2.0).unwrap();
    for (i, q) in old.q().iter().enumerate() {
        println!("coupled reading Q_{} eigenvalues {:?}", i + 1, sym_eigs(q).iter().map(|v| (v * 1e4).round() / 1e4).collect::<Vec<_>>());
    }
}

/// Hand-made χ = [û − u_com, ŵ, q̂, r̂, θ̂] (values seen in the demo's truth log): turn → lever,
/// dive entry / steady dive / levelling → vertical, straight and level → lever (every form within
/// the tie band: lowest σ, f1 > 0 accelerates to u_max where (20) keeps it), a large speed lag →
/// kept. Under the printed (27) the same law stays on σ(t0).
#[test]
fn decomposition_reading_selects_by_plane() {
    let d = |x: f64| x.to_radians();
    let cases: [(&str, [f64; 5], usize); 8] = [
        ("straight and level", [0.004, 0.002, d(0.03), d(0.02), d(0.1)], 0),
        ("turn 8 deg/s at depth", [-0.02, -0.03, d(-0.9), d(8.0), d(-0.3)], 0),
        ("turn 5 deg/s", [0.01, -0.01, d(-0.3), d(5.0), d(0.3)], 0),
        ("dive entry", [-0.08, -0.067, d(-5.9), 0.0, d(-8.0)], 1),
        ("steady dive at the bound", [0.0, -0.038, 0.0, 0.0, d(-24.9)], 1),
        ("levelling off at depth", [0.01, 0.05, d(2.0), 0.0, d(-12.0)], 1),
        ("speed lag 0.3 m/s", [-0.3, 0.0, 0.0, d(0.1), 0.0], 2),
        ("speed lag 0.3 m/s in a gentle turn", [-0.3, 0.0, 0.0, d(2.0), 0.0], 2),
    ];
    let c = SpeedController::with_closed_loop(SpeedParams::default(), StrategyKind::Switching, &observer_a0()).unwrap();
    let law = c.law().unwrap();
    for (name, chi, want) in cases {
        let f = law.forms(&Vec5::from(chi));
        let got = SwitchingLaw::argmin_tie(&f, law.tie());
        println!("{name:36} forms {:?} -> sigma = {}", f.map(|v| (v * 100.0).round() / 100.0), got + 1);
        assert_eq!(got, want, "{name}: forms {f:?}");
    }
    // pure states: the own form is exactly −|χ̃|²/w_i, the others ≈ 0 (inter-plane coupling only)
    let s = switching::chi_scale(&SpeedParams::default());
    let f = law.forms(&Vec5::from([0.0, 0.0, 0.0, s[3], 0.0]));
    assert!((f[0] + 3.0).abs() < 1e-9 && f[1].abs() < 0.1 && f[2].abs() < 0.1, "{f:?}");
    // the same law under the printed (27): σ(t0) = 1 on a straight start, never left
    let p27 = SpeedParams { sw_rule: 0.0, ..Default::default() };
    let mut c27 = SpeedController::with_closed_loop(p27, StrategyKind::Switching, &observer_a0()).unwrap();
    let mut cm = SpeedController::with_closed_loop(SpeedParams::default(), StrategyKind::Switching, &observer_a0()).unwrap();
    for (_, chi, _) in cases.iter().cycle().take(8 * 60) {
        let inp = SpeedInput { u_mps: 2.0 + chi[0], w_mps: chi[1], q_radps: chi[2], r_radps: chi[3], theta_rad: chi[4], v_mps: 0.0 };
        c27.tick(&inp, 0.5);
        cm.tick(&inp, 0.5);
    }
    println!("printed (27): {} switches; min-projection: {} switches", c27.switches(), cm.switches());
    assert!(c27.switches() <= 1, "{}", c27.switches());
    assert!(cm.switches() > 20);
}

#[test]
fn scripted_turn_slows_and_straight_recovers_under_the_law() {
    // straight 30 s, turn at 7 °/s for 20 s, straight 40 s: the law (not forced) picks the lever
    // plane throughout (turn: its own plane; straight: tie → σ = 1), u_com 2.0 → 2.5 → 1.8 → 2.5.
    let mut c = SpeedController::with_closed_loop(SpeedParams::default(), StrategyKind::Switching, &observer_a0()).unwrap();
    let (_, outs) = run(&mut c, 2.0, 90.0, 0.05, |t, u| SpeedInput {
        u_mps: u,
        r_radps: if (30.0..50.0).contains(&t) { 7f64.to_radians() } else { 0.0 },
        ..Default::default()
    });
    let at = |t: f64| outs[(t / 0.05) as usize].u_com_mps;
    assert_eq!(at(29.0), 2.5);
    assert!(at(49.0) <= 1.8 + 1e-9, "{}", at(49.0));
    assert_eq!(at(89.0), 2.5);
    let kept = outs.iter().filter(|o| o.strategy == Strategy::SpeedKept).count();
    println!("scripted turn: {} switches, {kept} ticks kept", c.switches());
}

#[test]
fn the_preview_envelope_caps_u_com_whatever_the_strategy() {
    // a dive at the pitch bound: the vertical plane is in force and f2 holds or raises the speed;
    // a cap of 1.9 m/s must hold u_com under switching-preview and be ignored by switching
    let diving = |u: f64| SpeedInput { u_mps: u, w_mps: -0.13, q_radps: 0.0, theta_rad: -25f64.to_radians(), ..Default::default() };
    let ahead = Ahead { u_cap_mps: Some(1.9), ..Default::default() };
    for (kind, capped) in [(StrategyKind::SwitchingPreview, true), (StrategyKind::Switching, false)] {
        let mut c = SpeedController::new(SpeedParams::default(), kind).unwrap();
        let mut u = 2.5;
        let mut last = None;
        for _ in 0..1200 {
            let o = c.tick_ahead(&diving(u), &ahead, 0.05);
            u = surge_step(u, o.thrust_n, 0.05);
            last = Some(o);
        }
        let o = last.unwrap();
        if capped {
            assert!(o.u_com_mps <= 1.9 + 1e-12 && (u - 1.9).abs() < 0.03, "{kind:?}: {o:?} u = {u}");
        } else {
            assert!(o.u_com_mps > 1.95, "{kind:?}: the cap is the preview's only: {o:?}");
        }
    }
    // a cap below u_min is held at u_min (eq. 20)
    let mut c = SpeedController::new(SpeedParams::default(), StrategyKind::SwitchingPreview).unwrap();
    let low = Ahead { u_cap_mps: Some(0.2), ..Default::default() };
    let o = c.tick_ahead(&level(2.0), &low, 0.05);
    assert_eq!(o.u_com_mps, SpeedParams::default().u_min_mps);
}

#[test]
fn the_preview_floor_holds_u_com_up_in_a_turn_and_wins_over_the_cap() {
    // a hard turn: the lever plane brings u_com down towards u_min; a floor of 1.93 m/s (0.5 m/s
    // across the legs, SPD_PV_CRAB 15°) holds it there under switching-preview only
    let turning = |u: f64| SpeedInput { u_mps: u, r_radps: 8f64.to_radians(), ..Default::default() };
    let ahead = Ahead { u_floor_mps: Some(1.93), u_cap_mps: Some(1.82), ..Default::default() };
    for (kind, floored) in [(StrategyKind::SwitchingPreview, true), (StrategyKind::Switching, false)] {
        let mut c = SpeedController::new(SpeedParams::default(), kind).unwrap();
        let (mut u, mut last) = (2.3, None);
        for _ in 0..1200 {
            let o = c.tick_ahead(&turning(u), &ahead, 0.05);
            u = surge_step(u, o.thrust_n, 0.05);
            last = Some(o);
        }
        let o = last.unwrap();
        if floored {
            assert_eq!(o.u_com_mps, 1.93, "{kind:?}: {o:?}");
        } else {
            assert!(o.u_com_mps < 1.9, "{kind:?}: the floor is the preview's only: {o:?}");
        }
    }
    // a floor above u_max is held at u_max
    let mut c = SpeedController::new(SpeedParams::default(), StrategyKind::SwitchingPreview).unwrap();
    let high = Ahead { u_floor_mps: Some(9.0), ..Default::default() };
    let o = c.tick_ahead(&level(2.0), &high, 0.05);
    assert_eq!(o.u_com_mps, SpeedParams::default().u_max_mps);
}
