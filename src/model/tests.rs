use super::*;
use nalgebra::{Vector3, Vector5};
use std::path::PathBuf;

pub(crate) fn reference_model() -> ObserverModel {
    ObserverModel::from_coefficients(ModelCoefficients::nps_auv_reference()).expect("reference model")
}

fn vehicle_path() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("params/vehicles/nps_auv.toml")
}

#[test]
fn from_vehicle_file_matches_the_reference_table() {
    let v = vehicle_file::VehicleFile::load(&vehicle_path()).expect("params/vehicles/nps_auv.toml loads");
    let from_file = ObserverModel::from_vehicle(&v).expect("model from the file");
    let reference = ModelCoefficients::nps_auv_reference();
    let got = from_file.coefficients();
    // strips: same stations and lengths (to rounding of i·dx)
    assert_eq!(got.strips.len(), reference.strips.len());
    for (a, b) in got.strips.iter().zip(&reference.strips) {
        assert!((a.x_m - b.x_m).abs() < 1e-12 && (a.dx_m - b.dx_m).abs() < 1e-12);
        assert_eq!((a.height_m, a.width_m), (b.height_m, b.width_m));
    }
    let mut g = got.clone();
    g.strips = reference.strips.clone();
    assert_eq!(g, reference, "vehicle file and the published values (docs/vehicle.md) disagree");
}

#[test]
fn inertia_is_symmetric_positive_definite_and_inverted() {
    let m = reference_model();
    let t = m.inertia();
    assert!((t - t.transpose()).amax() < 1e-9);
    assert!(t.symmetric_eigenvalues().min() > 0.0);
    assert!((t * m.inertia_inv() - Matrix5::identity()).amax() < 1e-12);
    // surge: m + added mass 580 kg; heave: the large Z_wdot
    assert!((t[(0, 0)] - (5443.4 + 0.5 * 1025.0 * 5.3f64.powi(3) * 7.6e-3)).abs() < 1.0);
}

#[test]
fn f_is_a_x_plus_d_tau() {
    let m = reference_model();
    let x = Vector5::new(2.1, 0.13, -0.07, 0.05, -0.11);
    let tau = Vector3::new(300.0, 0.2, -0.15);
    let f = m.f(&x, &tau);
    let f2 = m.a(&x) * x + m.d(&x, &tau) * tau;
    assert!((f - f2).amax() < 1e-12);
}

#[test]
fn trim_is_an_equilibrium_and_thrust_matches_55_43_u2() {
    let m = reference_model();
    let (x0, tau0) = m.trim(2.0);
    assert!((tau0[0] - 55.43 * 4.0).abs() < 0.1, "trim thrust {}", tau0[0]);
    assert!(m.f(&x0, &tau0).amax() < 1e-12);
}

#[test]
fn signs_follow_the_vehicle_conventions() {
    let m = reference_model();
    let (x0, tau0) = m.trim(2.0);
    // positive rudder: port turn (r' < 0); positive stern plane: nose down (q' < 0) and dive (w' > 0)
    let f_dr = m.f(&x0, &(tau0 + Vector3::new(0.0, 0.2, 0.0)));
    assert!(f_dr[4] < 0.0, "{f_dr}");
    let f_ds = m.f(&x0, &(tau0 + Vector3::new(0.0, 0.0, 0.2)));
    assert!(f_ds[3] < 0.0, "{f_ds}");
    // more thrust accelerates
    assert!(m.f(&x0, &(tau0 + Vector3::new(100.0, 0.0, 0.0)))[0] > 0.0);
    // sway and yaw rates are damped on their own at 2 m/s
    let fv = m.f(&Vector5::new(2.0, 0.2, 0.0, 0.0, 0.0), &tau0);
    assert!(fv[1] < 0.0);
    let fr = m.f(&Vector5::new(2.0, 0.0, 0.0, 0.0, 0.2), &tau0);
    assert!(fr[4] < 0.0);
}

#[test]
fn cross_flow_coefficients_from_the_strips() {
    let m = reference_model();
    let d = m.dimensional();
    let dx = 0.53;
    let xs: Vec<f64> = (0..11).map(|i| -2.65 + i as f64 * dx).collect();
    let k3: f64 = xs.iter().map(|x| 0.53 * x.abs().powi(3) * dx).sum();
    let i0: f64 = 11.0 * 0.53 * dx;
    assert!((d.n_rabs_r - (-0.5 * 1025.0 * 0.5 * k3)).abs() < 1e-9);
    assert!((d.m_qabs_q - (-0.5 * 1025.0 * 0.6 * k3)).abs() < 1e-9);
    assert!((d.y_s_v - (-0.5 * 1025.0 * 0.5 * i0)).abs() < 1e-9);
    // symmetric strips: the odd integrals vanish
    for odd in [d.y_s_r, d.n_s_v, d.y_rabs_r, d.n_rabs_v, d.z_s_q, d.m_s_w, d.z_qabs_q, d.m_qabs_w] {
        assert!(odd.abs() < 1e-9, "{odd}");
    }
    // pure sway: the reduced cross-flow is exactly −½ρ Cdy Σh Δx |v| v
    let x = Vector5::new(0.0, 0.3, 0.0, 0.0, 0.0);
    let raw = m.inertia() * m.f(&x, &Vector3::zeros());
    let expect_y = -0.5 * 1025.0 * 0.5 * i0 * 0.3 * 0.3;
    assert!((raw[1] - expect_y).abs() < 1e-9, "{} vs {expect_y}", raw[1]);
}

#[test]
fn invalid_coefficients_are_rejected() {
    let mut c = ModelCoefficients::nps_auv_reference();
    c.mass_kg = f64::NAN;
    assert!(matches!(ObserverModel::from_coefficients(c), Err(ModelError::Invalid(_))));
    let mut c = ModelCoefficients::nps_auv_reference();
    c.y_v = f64::INFINITY;
    assert!(ObserverModel::from_coefficients(c).is_err());
}
