use super::*;

fn diag(d: [f64; 5]) -> Mat5 {
    Mat5::from_diagonal(&Vec5::from(d))
}

#[test]
fn argmin_hand_made_and_ties() {
    let q = [diag([-1.0, 0.0, 0.0, 0.0, 0.0]), diag([0.0, -1.0, 0.0, 0.0, 0.0]), diag([0.0, 0.0, -1.0, 0.0, 0.0])];
    let law = SwitchingLaw::from_q(q, 0.0);
    let chi = Vec5::from([2.0, 1.0, 0.0, 0.0, 0.0]);
    assert_eq!(law.forms(&chi), [-4.0, -1.0, 0.0]);
    assert_eq!(SwitchingLaw::argmin(&law.forms(&chi)), 0);
    assert_eq!(SwitchingLaw::argmin(&law.forms(&Vec5::from([0.0, 1.0, 3.0, 0.0, 0.0]))), 2);
    assert_eq!(SwitchingLaw::argmin(&law.forms(&Vec5::from([0.0, 1.0, 0.5, 0.0, 0.0]))), 1);
    // ties → lowest index
    assert_eq!(SwitchingLaw::argmin(&[-1.0, -1.0, -1.0]), 0);
    assert_eq!(SwitchingLaw::argmin(&[0.0, -2.0, -2.0]), 1);
    assert_eq!(SwitchingLaw::argmin(&law.forms(&Vec5::zeros())), 0);
    // NaN never wins
    assert_eq!(SwitchingLaw::argmin(&[f64::NAN, 1.0, 0.5]), 2);
}

#[test]
fn switching_instants_follow_27() {
    // Q_1 negative on χ_1, positive on χ_2; Q_2 the other way round; Q_3 neutral-ish.
    let q = [diag([-1.0, 1.0, 0.0, 0.0, 0.0]), diag([1.0, -1.0, 0.0, 0.0, 0.0]), diag([0.1, 0.1, 0.0, 0.0, 0.0])];
    let mut law = SwitchingLaw::from_q(q, 0.0);
    let e = |a: f64, b: f64| Vec5::from([a, b, 0.0, 0.0, 0.0]);
    assert_eq!(law.step(&e(1.0, 0.2), 0.1), (0, false)); // σ(t0) = 1 (index 0)
    assert_eq!(law.step(&e(1.0, 0.9), 0.1), (0, false)); // χᵀQ_1χ = −0.19 < 0: stay
    assert_eq!(law.step(&e(1.0, 1.0), 0.1), (0, false)); // = 0: not > 0, stay
    assert_eq!(law.step(&e(1.0, 1.1), 0.1), (1, true)); // > 0: switch to argmin = 2
    assert_eq!(law.step(&e(0.5, 1.0), 0.1), (1, false)); // χᵀQ_2χ = −0.75: stay
    assert_eq!(law.step(&e(1.0, 0.5), 0.1), (0, true)); // χᵀQ_2χ = 0.75 > 0: back to argmin = 1
    assert_eq!(law.switches(), 2);
}

#[test]
fn dwell_time_bounds_switching_rate() {
    let q = [diag([-1.0, 1.0, 0.0, 0.0, 0.0]), diag([1.0, -1.0, 0.0, 0.0, 0.0]), diag([0.5, 0.5, 0.0, 0.0, 0.0])];
    let mut fast = SwitchingLaw::from_q(q, 0.0);
    let mut slow = SwitchingLaw::from_q(q, 1.0);
    let dt = 0.05;
    let mut t = 0.0;
    let mut last_switch_t: Option<f64> = None;
    let mut min_gap = f64::INFINITY;
    for k in 0..400 {
        // χ alternates between the two cones every tick (worst case chattering)
        let chi = if k % 2 == 0 { Vec5::from([1.0, 0.2, 0.0, 0.0, 0.0]) } else { Vec5::from([0.2, 1.0, 0.0, 0.0, 0.0]) };
        fast.step(&chi, dt);
        let (_, sw) = slow.step(&chi, dt);
        t += dt;
        if sw {
            if let Some(t0) = last_switch_t {
                min_gap = min_gap.min(t - t0);
            }
            last_switch_t = Some(t);
        }
    }
    assert_eq!(fast.switches(), 399);
    assert!(slow.switches() <= 20 && slow.switches() >= 10, "{}", slow.switches());
    assert!(min_gap >= 1.0 - 1e-9, "min gap {min_gap}");
}

#[test]
fn lyapunov_residual_and_positive_p() {
    let p = SpeedParams::default();
    let a = strategy_matrices(&LinearPlant::default(), &p);
    let law = SwitchingLaw::new(a, [1.0 / 3.0; 3], 2.0).expect("default design is valid");
    println!(
        "A0 max Re λ {:.4}, subsystems {:?}, residual {:.2e}",
        law.a0_max_real_eigenvalue(),
        law.subsystem_max_real_eigenvalues(),
        law.lyapunov_residual()
    );
    assert!(law.lyapunov_residual() < 1e-12);
    let r = law.a0().transpose() * law.p() + law.p() * law.a0() + Mat5::identity();
    assert!(r.norm() < 1e-10);
    assert!((law.p() - law.p().transpose()).norm() == 0.0);
    assert!(law.p().symmetric_eigenvalues().iter().all(|l| *l > 0.0));
    // Σ w_i Q_i = −I, so the argmin form is negative for every χ ≠ 0
    let s = law.q().iter().fold(Mat5::zeros(), |acc, q| acc + q / 3.0);
    assert!((s + Mat5::identity()).norm() < 1e-10);
    let mut seed = 12345u64;
    for _ in 0..1000 {
        let chi = Vec5::from_fn(|_, _| {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((seed >> 11) as f64 / (1u64 << 53) as f64) - 0.5
        });
        let f = law.forms(&chi);
        assert!(f[SwitchingLaw::argmin(&f)] <= -chi.norm_squared() + 1e-12);
    }
}

#[test]
fn lyapunov_known_solution() {
    // A = diag(−1, −2, −0.5, −4, −1) ⇒ P = diag(1/(2·1), 1/(2·2), …)
    let a = diag([-1.0, -2.0, -0.5, -4.0, -1.0]);
    let (p, r) = solve_lyapunov(&a).expect("regular");
    let want = diag([0.5, 0.25, 1.0, 0.125, 0.5]);
    assert!((p - want).norm() < 1e-12 && r < 1e-14);
}

#[test]
fn hurwitz_subsystems_with_unstable_average() {
    // A_1 = [[−1, 4], [0, −1]], A_2 = [[−1, 0], [4, −1]] (2×2 blocks, −I elsewhere), A_3 = −I:
    // every A_i has all eigenvalues at −1, but A_0 has the block [[−1, 4/3], [4/3, −1]] with
    // eigenvalue +1/3. (23)'s claim is false.
    let mut a1 = -Mat5::identity();
    a1[(0, 1)] = 4.0;
    let mut a2 = -Mat5::identity();
    a2[(1, 0)] = 4.0;
    let a3 = -Mat5::identity();
    for ai in [a1, a2, a3] {
        assert!((max_real_eigenvalue(&ai).unwrap() + 1.0).abs() < 1e-9);
    }
    match SwitchingLaw::new([a1, a2, a3], [1.0 / 3.0; 3], 1.0) {
        Err(SwitchingError::AverageNotHurwitz { max_real_part }) => assert!((max_real_part - 1.0 / 3.0).abs() < 1e-9),
        other => panic!("expected AverageNotHurwitz, got {other:?}"),
    }
    // other weights make the same subsystems fine
    assert!(SwitchingLaw::new([a1, a2, a3], [0.1, 0.1, 0.8], 1.0).is_ok());
}

#[test]
fn bad_inputs_are_typed_errors() {
    let a = strategy_matrices(&LinearPlant::default(), &SpeedParams::default());
    assert_eq!(SwitchingLaw::new(a, [0.5, 0.5, 0.5], 1.0).unwrap_err(), SwitchingError::BadWeights);
    assert_eq!(SwitchingLaw::new(a, [1.0, 0.0, 0.0], -1.0).unwrap_err(), SwitchingError::BadDwell);
    let mut bad = a;
    bad[1][(2, 2)] = f64::NAN;
    assert_eq!(SwitchingLaw::new(bad, [1.0 / 3.0; 3], 1.0).unwrap_err(), SwitchingError::NonFinite);
}

/// Finding, kept as a test so that a new [`LinearPlant`] shows whether it changes: in the
/// coordinates χ_1 = û − u_com, a strategy that moves u_com in response to its plane's rate
/// also creates speed error (χ̇_1 gains κ·ẋ_j), and the Lyapunov form charges that more than it
/// credits the small extra damping (b·κ ≈ 1 % of the yaw damping). So on a pure turn the lever
/// form is *above* the kept form, and on a pure pitch-rate state the vertical form is above it:
/// the min-projection rule does not pick a plane's strategy for its own plane.
#[test]
fn own_plane_coupling_raises_own_form() {
    let law = SwitchingLaw::new(strategy_matrices(&LinearPlant::default(), &SpeedParams::default()), [1.0 / 3.0; 3], 2.0).unwrap();
    let turn = law.forms(&Vec5::from([0.0, 0.0, 0.0, 5f64.to_radians(), 0.0]));
    assert!(turn[0] > turn[2], "{turn:?}");
    let pitch = law.forms(&Vec5::from([0.0, 0.0, -3f64.to_radians(), 0.0, 0.0]));
    assert!(pitch[1] > pitch[2], "{pitch:?}");
}
