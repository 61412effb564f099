//! Unit tests of the plant (run: `cargo test -p auv-sitl --lib plant`).

use super::*;
use std::path::Path;

fn vehicle() -> VehicleFile {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../params/vehicles/nps_auv.toml");
    VehicleFile::load(&p).unwrap()
}

fn paper() -> Plant {
    Plant::new(&vehicle()).unwrap()
}

fn mss() -> Plant {
    Plant::with_mss_limits(&vehicle()).unwrap()
}

const NO_CURRENT: Current = Current { speed_mps: 0.0, direction_rad: 0.0, vertical_mps: 0.0 };

fn hold(s: &PlantState) -> ActuatorCmd {
    ActuatorCmd { delta_r_rad: s.delta_r, delta_s_rad: s.delta_s, delta_bp_rad: s.delta_bp, delta_bs_rad: s.delta_bs, n_rpm: s.n_rpm }
}

fn run(plant: &Plant, s: &mut PlantState, cmd: &ActuatorCmd, cur: &Current, dt: f64, t_end: f64) {
    let steps = (t_end / dt).round() as usize;
    for _ in 0..steps {
        plant.step_rk4(s, cmd, cur, dt);
    }
}

/// "Exact" trim: at u = 0.012·n (computed by `trim_speed_mps`, the same expression the plant uses),
/// η_p = 1 in floating point, thrust and resistance cancel term by term, every other force is zero,
/// so the six accelerations are exactly 0.0 (bit for bit), for every shaft speed above the u → 0 guard.
#[test]
fn straight_and_level_trim_is_exact() {
    for plant in [paper(), mss()] {
        let n_max = plant.limits().n_max_rpm;
        for n in [80.0, 200.0, 1000.0, 1500.0, n_max] {
            let n = n.min(n_max);
            let s = plant.trim_state(n);
            let d = plant.derivatives(&s, &hold(&s), &NO_CURRENT);
            let acc = [d.u, d.v, d.w, d.p, d.q, d.r];
            assert_eq!(acc, [0.0; 6], "n = {n} rpm, u = {}", s.u);
            assert_eq!([d.delta_r, d.delta_s, d.delta_bp, d.delta_bs, d.n_rpm], [0.0; 5]);
            assert_eq!(d.x, s.u);
            assert_eq!([d.y, d.z, d.phi, d.theta, d.psi], [0.0; 5]);
        }
    }
    // The published figures: 1500 rpm -> 1.885 m/s, 197 N.
    let p = mss();
    assert!((p.trim_speed_mps(1500.0) - 1.885).abs() < 5e-4);
    assert!((p.rpm_to_thrust(1500.0) - 197.0).abs() < 0.5, "{}", p.rpm_to_thrust(1500.0));
    // And it stays trimmed under RK4 for a minute (drift below 1e-12 m/s).
    let mut s = p.trim_state(1500.0);
    let u0 = s.u;
    let c = hold(&s);
    run(&p, &mut s, &c, &NO_CURRENT, 0.01, 60.0);
    assert!((s.u - u0).abs() < 1e-12 && s.w.abs() < 1e-12 && s.q.abs() < 1e-12, "{s:?}");
}

#[test]
fn positive_rudder_turns_to_port() {
    let p = paper();
    let mut s = p.trim_state(1500.0);
    s.delta_r = 10f64.to_radians();
    let d = p.derivatives(&s, &hold(&s), &NO_CURRENT);
    assert!(d.r < 0.0, "yaw acceleration {}", d.r);
    let c = hold(&s);
    run(&p, &mut s, &c, &NO_CURRENT, 0.01, 20.0);
    assert!(s.r < 0.0 && s.psi < -0.2, "r = {}, psi = {}", s.r, s.psi);
}

#[test]
fn positive_stern_plane_pitches_nose_down_and_dives() {
    let p = paper();
    let mut s = p.trim_state(1500.0);
    s.delta_s = 5f64.to_radians();
    let d = p.derivatives(&s, &hold(&s), &NO_CURRENT);
    assert!(d.q < 0.0, "pitch acceleration {}", d.q);
    let c = hold(&s);
    run(&p, &mut s, &c, &NO_CURRENT, 0.01, 10.0);
    assert!(s.theta < 0.0 && s.z > 0.5, "theta = {}, z = {}", s.theta, s.z);
}

#[test]
fn actuators_saturate_at_the_limits() {
    for (plant, fin, bow, n_lo, n_hi) in [
        (paper(), 30f64.to_radians(), 0.0, 0.0, paper().thrust_to_rpm(2000.0)),
        (mss(), 20f64.to_radians(), 20f64.to_radians(), -1500.0, 1500.0),
    ] {
        assert!((plant.max_fin_rad() - fin).abs() < 1e-15);
        let lim = *plant.limits();
        assert!((lim.n_max_rpm - n_hi).abs() < 1e-9 && (lim.n_min_rpm - n_lo).abs() < 1e-9);
        for sign in [1.0, -1.0] {
            let mut s = plant.trim_state(1000.0);
            let cmd = ActuatorCmd {
                delta_r_rad: sign * 1.0,
                delta_s_rad: sign * 1.0,
                delta_bp_rad: sign * 1.0,
                delta_bs_rad: -sign * 1.0,
                n_rpm: sign * 1e5,
            };
            let mut max_dr: f64 = 0.0;
            for _ in 0..300 {
                plant.step_rk4(&mut s, &cmd, &NO_CURRENT, 0.01);
                max_dr = max_dr.max(s.delta_r.abs());
            }
            assert!(max_dr <= fin + 1e-12, "rudder state overshot: {max_dr}");
            assert!((s.delta_r - sign * fin).abs() < 1e-9, "{}", s.delta_r);
            assert!((s.delta_s - sign * fin).abs() < 1e-9);
            assert!((s.delta_bp - sign * bow).abs() < 1e-9 && (s.delta_bs + sign * bow).abs() < 1e-9);
            let n_target = if sign > 0.0 { n_hi } else { n_lo };
            assert!((s.n_rpm - n_target).abs() < 1e-6 * n_hi, "n = {} vs {n_target}", s.n_rpm);
            // A state outside the limits acts as the limit.
            let mut wild = s;
            wild.delta_r = sign * 2.0;
            let a = plant.derivatives(&wild, &cmd, &NO_CURRENT);
            let b = plant.derivatives(&s, &cmd, &NO_CURRENT);
            assert!((a.r - b.r).abs() <= 1e-6 * b.r.abs().max(1e-9), "{} vs {}", a.r, b.r);
        }
    }
    // First-order lag, T = 0.1 s: after one time constant 63.2 % of a small step.
    let p = paper();
    let mut s = p.trim_state(1000.0);
    let cmd = ActuatorCmd { delta_r_rad: 0.1, ..hold(&s) };
    run(&p, &mut s, &cmd, &NO_CURRENT, 0.001, 0.1);
    assert!((s.delta_r / 0.1 - (1.0 - (-1.0f64).exp())).abs() < 1e-9, "{}", s.delta_r);
    // A NaN command is neutral, never NaN in the state.
    let mut s = p.trim_state(1000.0);
    let cmd = ActuatorCmd { delta_r_rad: f64::NAN, n_rpm: f64::NAN, ..hold(&s) };
    p.step_rk4(&mut s, &cmd, &NO_CURRENT, 0.01);
    assert!(s.to_array().iter().all(|x| x.is_finite()));
}

/// Zero thrust, no current, fins neutral: mechanical energy ½νᵀMν + restoring potential decays.
#[test]
fn energy_decays_with_zero_thrust() {
    let p = paper();
    let mut s = PlantState { u: 2.0, v: 0.2, w: 0.1, p: 0.1, q: 0.05, r: 0.1, phi: 0.2, theta: 0.1, ..Default::default() };
    let cmd = ActuatorCmd::default();
    let energy = |s: &PlantState| p.kinetic_energy_j(s) + p.restoring_energy_j(s);
    let e0 = energy(&s);
    let mut prev = e0;
    for _ in 0..120 {
        run(&p, &mut s, &cmd, &NO_CURRENT, 0.01, 0.5);
        let e = energy(&s);
        assert!(e <= prev * (1.0 + 1e-9), "energy grew: {prev} -> {e}");
        prev = e;
    }
    assert!(prev < 0.3 * e0, "after 60 s: {prev} of {e0}");
    assert!(s.u > 0.0 && s.u < 1.0, "coasting u = {}", s.u);
}

/// RK4 global error ∝ dt⁴: halving dt divides the error at t = 4 s by ≈ 16 (smooth case: turning,
/// diving, rolling; actuators away from their limits; dt = 0.04, 0.02, 0.01 s against dt = 1.25 ms;
/// larger steps approach the stability edge of the 0.1 s actuator lag and show ratios above 16).
#[test]
fn rk4_is_fourth_order() {
    let p = paper();
    let s0 = PlantState {
        u: 1.8,
        v: 0.15,
        w: 0.1,
        p: 0.05,
        q: 0.02,
        r: 0.08,
        phi: 0.1,
        theta: 0.05,
        delta_r: 0.05,
        delta_s: -0.02,
        n_rpm: 1200.0,
        ..Default::default()
    };
    let cmd = ActuatorCmd { delta_r_rad: 0.15, delta_s_rad: 0.05, n_rpm: 1500.0, ..Default::default() };
    let cur = Current { speed_mps: 0.25, direction_rad: 0.3, vertical_mps: 0.0 };
    let t_end = 4.0;
    let integrate = |dt: f64| {
        let mut s = s0;
        run(&p, &mut s, &cmd, &cur, dt, t_end);
        s.to_array()
    };
    let reference = integrate(0.01 / 8.0);
    let err = |dt: f64| {
        let x = integrate(dt);
        // Weighted: velocities, positions, angles, actuators; rpm scaled to rad/s-like size.
        x.iter()
            .zip(reference.iter())
            .enumerate()
            .map(|(i, (a, b))| if i == 16 { (a - b) / 1000.0 } else { a - b })
            .fold(0.0f64, |m, e| m.max(e.abs()))
    };
    let (e1, e2, e3) = (err(0.04), err(0.02), err(0.01));
    let (r1, r2) = (e1 / e2, e2 / e3);
    eprintln!("RK4 errors {e1:.3e} {e2:.3e} {e3:.3e}, ratios {r1:.2} {r2:.2}");
    assert!((12.0..20.0).contains(&r1) && (12.0..20.0).contains(&r2), "ratios {r1} {r2}");
}

#[test]
fn thrust_map_is_the_propeller_law_and_invertible() {
    let p = paper();
    let n_max = p.thrust_to_rpm(2000.0);
    assert!((n_max - 4780.0).abs() < 1.0, "{n_max}");
    assert_eq!(p.limits().n_max_rpm, n_max);
    assert!((p.max_thrust_n() - 2000.0).abs() < 1e-9, "{}", p.max_thrust_n());
    assert!((p.rpm_to_thrust(n_max) - 2000.0).abs() < 1e-9);
    assert_eq!(p.thrust_to_rpm(0.0), 0.0);
    for t in [0.5, 1.0, 55.43, 180.0, 346.0, 1000.0, 1999.0, 2000.0, -300.0] {
        let back = p.rpm_to_thrust(p.thrust_to_rpm(t));
        assert!((back - t).abs() <= 1e-12 * t.abs().max(1.0), "{t} -> {back}");
    }
    for n in [0.0, 1.0, 500.0, 1500.0, 4000.0, -800.0] {
        let back = p.thrust_to_rpm(p.rpm_to_thrust(n));
        assert!((back - n).abs() <= 1e-12 * n.abs().max(1.0), "{n} -> {back}");
    }
    // T = 55.43 u² at trim (reference: 1.8–2.5 m/s need 180–346 N).
    let k = p.rpm_to_thrust(1000.0) / p.trim_speed_mps(1000.0).powi(2);
    assert!((k - 55.43).abs() < 0.01, "{k}");
    // Without current the propeller force is independent of speed, down to rest (the u -> 0 guard).
    let n = p.thrust_to_rpm(300.0);
    for u in [-0.05, 0.0, 0.01, 0.099, 0.1, 0.5, 2.3, 5.0] {
        let s = PlantState { u, n_rpm: n, ..Default::default() };
        let f = p.propeller_force_n(&s, &NO_CURRENT);
        assert!((f - 300.0).abs() < 1e-9, "u = {u}: {f}");
    }
}

/// The propeller's advance ratio is through the water in the physics form: a current along the
/// hull changes neither the thrust of a shaft speed nor the speed through the water it settles at;
/// as published (η_p with the speed over ground) the thrust scales by (u_r/u)² and the vehicle
/// settles at u = 0.012 n **over ground** whatever the current.
#[test]
fn the_propeller_sees_the_water_in_the_physics_form() {
    let physics = paper();
    let published = paper().with_form(PlantForm::Published);
    let n = physics.thrust_to_rpm(300.0);
    // heading north (ψ = 0) into a current towards south, and with it towards north
    for (towards, u_r) in [(std::f64::consts::PI, 2.5), (0.0, 1.5)] {
        let cur = Current { speed_mps: 0.5, direction_rad: towards, vertical_mps: 0.0 };
        let (uc, _, _) = cur.body_components(0.0);
        let s = PlantState { u: u_r + uc, n_rpm: n, ..Default::default() };
        let f = physics.propeller_force_n(&s, &cur);
        assert!((f - 300.0).abs() < 1e-9, "physics, u_r {u_r}: {f}");
        let f = published.propeller_force_n(&s, &cur);
        let ratio = (u_r / s.u).powi(2);
        assert!((f - 300.0 * ratio).abs() < 1e-9, "published, u_r {u_r}: {f} vs {}", 300.0 * ratio);
    }
    let cur = Current { speed_mps: 0.5, direction_rad: std::f64::consts::PI, vertical_mps: 0.0 };
    let trim = physics.trim_speed_mps(n);
    for (plant, over_ground) in [(&physics, trim - 0.5), (&published, trim)] {
        let mut s = PlantState { u: trim, n_rpm: n, ..Default::default() };
        let cmd = hold(&s);
        run(plant, &mut s, &cmd, &cur, 0.01, 400.0);
        assert!((s.u - over_ground).abs() < 2e-3, "{:?}: u = {} vs {over_ground}", plant.form(), s.u);
    }
}

#[test]
fn starts_from_rest_and_reaches_the_trim_speed() {
    let p = paper();
    let n = p.thrust_to_rpm(250.0);
    let mut s = PlantState::default();
    let cmd = ActuatorCmd { n_rpm: n, ..Default::default() };
    let d = p.derivatives(&PlantState { n_rpm: n, ..Default::default() }, &cmd, &NO_CURRENT);
    assert!(d.u > 0.0);
    run(&p, &mut s, &cmd, &NO_CURRENT, 0.01, 300.0);
    assert!((s.u - p.trim_speed_mps(n)).abs() < 1e-3, "u = {} vs {}", s.u, p.trim_speed_mps(n));
    // Accelerating with the centre of gravity below the origin pitches the nose up a little (surge-pitch
    // coupling m z_G in M_RB); once at speed the vehicle is level again.
    eprintln!("from rest: u = {}, w = {}, q = {}, theta = {}, z = {}", s.u, s.w, s.q, s.theta, s.z);
    assert!(s.w.abs() < 1e-4 && s.q.abs() < 1e-5 && s.theta.abs() < 1e-3 && s.z.abs() < 2.0);
}

#[test]
fn drifting_with_the_current_is_an_equilibrium() {
    let p = paper();
    let cur = Current { speed_mps: 0.25, direction_rad: 0.4, vertical_mps: 0.0 };
    let psi = 1.1;
    let (uc, vc, _) = cur.body_components(psi);
    let s = PlantState { u: uc, v: vc, psi, ..Default::default() };
    let d = p.derivatives(&s, &ActuatorCmd::default(), &cur);
    for a in [d.u, d.v, d.w, d.p, d.q, d.r] {
        assert!(a.abs() < 1e-15, "{d:?}");
    }
    let ned = cur.ned_mps();
    assert!((d.x - ned[0]).abs() < 1e-15 && (d.y - ned[1]).abs() < 1e-15);
}

#[test]
fn mass_matrix_is_inverted_once_and_correctly() {
    let p = paper();
    let (m, mi) = (p.mass_matrix(), p.mass_matrix_inverse());
    for i in 0..6 {
        for j in 0..6 {
            let e: f64 = (0..6).map(|k| m[i][k] * mi[k][j]).sum();
            let want = if i == j { 1.0 } else { 0.0 };
            assert!((e - want).abs() < 1e-12, "({i},{j}) {e}");
            assert!((m[i][j] - m[j][i]).abs() < 1e-9 * m[i][i].max(m[j][j]), "M not symmetric at ({i},{j})");
        }
    }
    assert!((m[0][0] - (p.mass_kg() + 0.5 * 1025.0 * 5.3f64.powi(3) * 7.6e-3)).abs() < 1e-9);
}

#[test]
fn heave_and_pitch_rigid_body_signs_follow_newton_euler() {
    // Pure pitch rate at speed, no hydrodynamics would give ẇ = u q (the body turns under the velocity):
    // check the rigid-body contribution alone by differencing two states that differ only in q.
    let p = paper();
    let base = p.trim_state(1500.0);
    let dq = 1e-4;
    let s = PlantState { q: dq, ..base };
    let tau_z = {
        // Reconstruct Z from M ν̇ (M from the plant).
        let d = p.derivatives(&s, &hold(&s), &NO_CURRENT);
        let nud = [d.u, d.v, d.w, d.p, d.q, d.r];
        (0..6).map(|k| p.mass_matrix()[2][k] * nud[k]).sum::<f64>()
    };
    let v = vehicle();
    let l = v.geometry.length_m;
    let r3 = 0.5 * v.environment.rho_kg_m3 * l.powi(3);
    // Linear in q: Z = (Z'q ½ρL³ + m) u q minus the cross-flow drag of the rotating strips (O(q²)).
    let expected = (r3 * v.hydro.z.q + p.mass_kg()) * base.u * dq;
    assert!((tau_z - expected).abs() < 1e-3 * expected.abs(), "{tau_z} vs {expected}");
}
