#![allow(clippy::field_reassign_with_default, clippy::needless_range_loop)]

use super::*;
use crate::model::{ModelCoefficients, ObserverModel};
use nalgebra::{Vector3, Vector5};

fn model() -> ObserverModel {
    ObserverModel::from_coefficients(ModelCoefficients::nps_auv_reference()).expect("model")
}

fn ts() -> (ObserverModel, TsModel) {
    let m = model();
    let t = TsModel::build(&m, &PremiseRanges::default());
    (m, t)
}

fn random_z(rng: &mut SplitMix64, ranges: &PremiseRanges, widen: f64) -> [f64; 8] {
    let r = ranges.as_array();
    std::array::from_fn(|j| {
        let w = r[j].max - r[j].min;
        r[j].min - widen * w + (1.0 + 2.0 * widen) * w * rng.next_f64()
    })
}

#[test]
fn memberships_sum_to_one_and_stay_in_unit_interval_also_outside_the_box() {
    let ranges = PremiseRanges::default();
    let mem = Memberships::new(&ranges);
    let mut rng = SplitMix64(1);
    for _ in 0..2000 {
        let z = random_z(&mut rng, &ranges, 1.0); // up to one box width outside on each side
        for j in 0..8 {
            let (h1, h2) = mem.pair(&z, j);
            assert!((0.0..=1.0).contains(&h1) && (0.0..=1.0).contains(&h2), "{h1} {h2}");
            assert!((h1 + h2 - 1.0).abs() < 1e-15);
        }
    }
    // eq. (8) with the x_max − x_min denominator, inside the box
    let mut z = [0.0; 8];
    z[0] = 1.45; // u in [1.0, 2.8]: μ = 0.25
    assert!((mem.mu(&z)[0] - 0.25).abs() < 1e-15);
    // a NaN premise gives μ = 0, never NaN
    z[1] = f64::NAN;
    assert_eq!(mem.mu(&z)[1], 0.0);
}

#[test]
fn weights_are_normalised_and_the_tree_equals_the_naive_product() {
    let (_, t) = ts();
    let mut rng = SplitMix64(2);
    let mut w = [0.0; N_RULES];
    let mut wn = [0.0; N_RULES];
    for _ in 0..500 {
        let z = random_z(&mut rng, &t.ranges, 0.3);
        t.weights(&z, &mut w);
        let s: f64 = w.iter().sum();
        assert!((s - 1.0).abs() < 1e-14, "sum {s}");
        assert!(w.iter().all(|&x| (0.0..=1.0).contains(&x)));
        naive_weights(&t.mu(&z), &mut wn);
        for i in 0..N_RULES {
            assert!((w[i] - wn[i]).abs() < 1e-15);
        }
        t.weights_tree(&z, &mut wn);
        assert!(((wn.iter().sum::<f64>()) - 1.0).abs() < 1e-14);
    }
    // at a vertex exactly one rule is active
    let v = t.ranges.vertex(0b1010_0110);
    t.weights(&v, &mut w);
    assert_eq!(w[0b1010_0110], 1.0);
    assert_eq!(w.iter().filter(|&&x| x != 0.0).count(), 1);
}

#[test]
fn vertex_blend_equals_a_on_the_grid_vertices() {
    let (m, t) = ts();
    let mut w = [0.0; N_RULES];
    for i in 0..N_RULES {
        let z = t.ranges.vertex(i);
        t.weights(&z, &mut w);
        let (a, d) = t.blend_a_d_per_rule(&w);
        let scale = m.a_of_premises(&z).amax();
        assert!((a - m.a_of_premises(&z)).amax() <= 1e-14 * scale);
        assert!((d - m.d_of_premises(&z)).amax() <= 1e-14 * m.d_of_premises(&z).amax());
        let (ac, dc) = t.blend_a_d(&t.mu(&z));
        assert!((ac - t.a[i]).amax() <= 1e-12 * scale && (dc - t.d[i]).amax() <= 1e-12);
    }
}

#[test]
fn vertex_blend_equals_a_inside_where_affine() {
    // Every entry of A is affine in its premise except |q| and |r|; those equal their chord at
    // q, r = ±bound. Sample u, v, w, s, δ inside the box and q, r at the bounds: the blend must be A(z).
    let (m, t) = ts();
    let mut rng = SplitMix64(3);
    let mut w = [0.0; N_RULES];
    let mut worst: f64 = 0.0;
    for k in 0..1000 {
        let mut z = random_z(&mut rng, &t.ranges, 0.0);
        z[3] = if k % 2 == 0 { t.ranges.q_radps.max } else { t.ranges.q_radps.min };
        z[4] = if k % 3 == 0 { t.ranges.r_radps.max } else { t.ranges.r_radps.min };
        t.weights(&z, &mut w);
        let (a, _) = t.blend_a_d_per_rule(&w);
        let exact = m.a_of_premises(&z);
        worst = worst.max((a - exact).amax() / exact.amax());
    }
    assert!(worst < 1e-13, "relative error {worst}");
    // and with |r| inside, the difference is exactly the chord error of the |r| cross-flow terms
    let mut z = t.ranges.vertex(0);
    z[4] = 0.0; // r = 0: the chord gives |r| = 0.3
    t.weights(&z, &mut w);
    let (a, _) = t.blend_a_d_per_rule(&w);
    let dm = m.dimensional();
    let rb = t.ranges.r_radps.max;
    let mut delta = Matrix5::zeros();
    delta[(1, 1)] = dm.y_rabs_v * rb;
    delta[(1, 4)] = dm.y_rabs_r * rb;
    delta[(4, 1)] = dm.n_rabs_v * rb;
    delta[(4, 4)] = dm.n_rabs_r * rb;
    let expect = m.a_of_premises(&z) + m.inertia_inv() * delta;
    assert!((a - expect).amax() <= 1e-13 * expect.amax(), "{}", (a - expect).amax());
    // the approximation is not small in relative terms for the yaw damping near r = 0
    assert!((a - m.a_of_premises(&z))[(4, 4)] < 0.0);
}

#[test]
fn affine_collapse_uses_nine_matrices_for_a_and_equals_the_per_rule_sum() {
    let (_, t) = ts();
    let masks = t.blend_ad().masks();
    // ∅, the 8 singletons, and the two pair terms (u, δr), (u, δs) of the surge fin drag in D
    let singletons = masks.iter().filter(|m| m.count_ones() == 1).count();
    let pairs: Vec<u8> = masks.iter().copied().filter(|m| m.count_ones() >= 2).collect();
    assert!(masks.contains(&0));
    assert!(singletons <= 8);
    assert_eq!(pairs, vec![0b0100_0001, 0b1000_0001], "masks {masks:?}");
    // A alone collapses to ∅ + singletons (≤ 9 matrices)
    let ablend = MultilinearBlend::<5, 5>::from_vertices(&t.a, MOBIUS_REL_TOL);
    assert!(ablend.term_count() <= 9 && ablend.masks().iter().all(|m| m.count_ones() <= 1));
    let mut rng = SplitMix64(4);
    let mut w = [0.0; N_RULES];
    let mut worst_a: f64 = 0.0;
    let mut worst_d: f64 = 0.0;
    for _ in 0..2000 {
        let z = random_z(&mut rng, &t.ranges, 0.2);
        t.weights(&z, &mut w);
        let (a, d) = t.blend_a_d_per_rule(&w);
        let (ac, dc) = t.blend_a_d(&t.mu(&z));
        worst_a = worst_a.max((a - ac).amax() / a.amax());
        worst_d = worst_d.max((d - dc).amax() / d.amax());
    }
    assert!(worst_a < 1e-12 && worst_d < 1e-12, "A {worst_a:e}, D {worst_d:e}");
    // dense data (no structure) falls back to the per-rule sum
    let mut rng = SplitMix64(5);
    let noisy: Vec<Matrix5<f64>> = (0..N_RULES).map(|_| Matrix5::from_fn(|_, _| rng.next_f64())).collect();
    let nb = MultilinearBlend::<5, 5>::from_vertices(&noisy, MOBIUS_REL_TOL);
    assert!(!nb.is_sparse());
    let z = random_z(&mut rng, &t.ranges, 0.0);
    t.weights(&z, &mut w);
    assert!((nb.eval(&t.mu(&z), &w) - dense_sum(&noisy, &w)).amax() < 1e-15);
}

/// The T-S blend against the nonlinear model over the envelope: 4000 random points (x, τ uniform in
/// the box, X_prop ∈ [0, 2000] N). Measured with the NPS AUV and the default ranges (2026-12-13):
///
/// | component | max | RMS | RMS of f |
/// |---|---|---|---|
/// | u̇ m/s² | 1.15e-2 | 3.1e-3 | 0.199 |
/// | v̇ m/s² | 2.79e-2 | 8.2e-3 | 0.149 |
/// | ẇ m/s² | 1.90e-2 | 6.9e-3 | 0.113 |
/// | q̇ rad/s² | 2.66e-2 | 1.09e-2 | 0.163 |
/// | ṙ rad/s² | 2.47e-2 | 9.1e-3 | 0.137 |
///
/// Most of it is the chord of u|u| in the fin effectiveness (22 % at u = 1.9 m/s over [1.0, 2.8]);
/// with the fins held near zero what remains is the |q|, |r| chord of the cross-flow terms (second
/// report). Asserted: about 1.4× the measured maxima, and RMS error < 10 % of RMS f per component.
#[test]
fn ts_error_bound() {
    let (m, t) = ts();
    let names = ["u_dot m/s2", "v_dot m/s2", "w_dot m/s2", "q_dot rad/s2", "r_dot rad/s2"];
    let show = |title: &str, rep: &ApproximationReport| {
        println!("{title} ({} samples):", rep.samples);
        for k in 0..5 {
            println!("  {:>13}: max {:.3e}  rms {:.3e}  (rms of f {:.3e})", names[k], rep.max_abs[k], rep.rms[k], rep.rms_f[k]);
        }
    };
    let rep = approximation_error(&m, &t, 4000, 2000.0, 42);
    show("T-S vs nonlinear f, default envelope", &rep);
    let bound_max = [1.6e-2, 4.0e-2, 2.7e-2, 3.8e-2, 3.5e-2];
    let bound_rms = [4.5e-3, 1.2e-2, 1.0e-2, 1.5e-2, 1.3e-2];
    for k in 0..5 {
        assert!(rep.max_abs[k] < bound_max[k], "{}: max {:e} >= {:e}", names[k], rep.max_abs[k], bound_max[k]);
        assert!(rep.rms[k] < bound_rms[k], "{}: rms {:e} >= {:e}", names[k], rep.rms[k], bound_rms[k]);
        assert!(rep.rms[k] < 0.1 * rep.rms_f[k], "{}: rms {:e} vs f {:e}", names[k], rep.rms[k], rep.rms_f[k]);
    }
    // fins within ±0.06° (negligible): the |q|, |r| chords alone
    let mut r = PremiseRanges::default();
    r.delta_r_rad = Range::new(-1e-3, 1e-3);
    r.delta_s_rad = Range::new(-1e-3, 1e-3);
    let t0 = TsModel::build(&m, &r);
    let rep0 = approximation_error(&m, &t0, 4000, 2000.0, 42);
    show("same, fins held near 0", &rep0);
    for k in 0..5 {
        assert!(rep0.max_abs[k] < bound_max[k]);
    }
}

#[test]
fn invalid_ranges_are_rejected() {
    let m = model();
    let mut r = PremiseRanges::default();
    r.u_mps = Range::new(2.0, 1.0);
    assert!(TsModel::try_build(&m, &r).is_err());
    let mut r = PremiseRanges::default();
    r.u_mps = Range::new(-1.0, 2.0);
    assert!(matches!(TsModel::try_build(&m, &r), Err(RangesError::NegativeSurge(_))));
    let mut r = PremiseRanges::default();
    r.q_radps.max = f64::NAN;
    assert!(TsModel::try_build(&m, &r).is_err());
}

#[test]
fn ts_f_equals_model_f_at_vertices_with_consistent_s() {
    // a point where s = √(v²+w²) sits on its own bound and everything else on vertices
    let (m, t) = ts();
    let x = Vector5::new(2.8, 0.4, 0.4, 0.2, -0.3);
    let tau = Vector3::new(500.0, 30f64.to_radians(), -30f64.to_radians());
    let e = (t.f(&x, &tau) - m.f(&x, &tau)).amax();
    assert!(e < 1e-12, "{e}");
}
