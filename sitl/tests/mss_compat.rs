#![allow(clippy::unwrap_used, clippy::expect_used, clippy::needless_range_loop)] // test code: a failed unwrap is a failed test; index loops mirror the equations
//! `PlantForm::MssCompat` (`auv-sitl xdot --mss-compat`) against an oracle written here from the
//! published equations of the NPS AUV model as Fossen's Marine Systems Simulator states them
//! (`npsauv.m`, rev. 2025-06-05): Healey & Lienard's coefficients typed in again (not read from the
//! vehicle file, so the file is checked too), the published rigid-body terms with their two sign
//! errors, the cross-flow integrals with the 1e-6 in U_i and the (w_r + x q) pitch integrand, the
//! propeller law with its 1e-10, the current through yaw only with ν̇_c = [r v_c, −r u_c, 0],
//! actuators (u_cmd − sat(x))/T, and ν̇ = ν̇_c + M⁻¹ τ with M = M_RB + M_A solved by elimination.
//!
//! Then the physics form against the published one: the differences are exactly the corrected
//! terms (the cross-flow pitch moment and the current), and they vanish where they should.

use std::path::PathBuf;

use auv_sitl::plant::{ActuatorCmd, Current, Plant, PlantForm};
use vehicle_file::VehicleFile;

fn vehicle() -> VehicleFile {
    VehicleFile::load(&PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../params/vehicles/nps_auv.toml")).unwrap()
}

/// The published model's derivatives: x = [u v w p q r x y z φ θ ψ δr δs δbp δbs n_rpm],
/// `ui` the five commands, current (V_c, β_c, w_c).
fn published(x: &[f64; 17], ui: &[f64; 5], vc_mps: f64, beta: f64, w_c: f64) -> [f64; 17] {
    let (u, v, w, p, q, r) = (x[0], x[1], x[2], x[3], x[4], x[5]);
    let (phi, theta, psi) = (x[9], x[10], x[11]);
    let l: f64 = 5.3;
    let (weight, buoy, rho) = (53_400.0, 53_400.0, 1025.0);
    let mass = weight / 9.81;
    let (xg, yg, zg) = (0.0, 0.0, 0.061);
    let (xb, yb, zb) = (0.0, 0.0, 0.0);
    let (ix, iy, iz, ixy, iyz, ixz) = (2038.0, 13_587.0, 13_587.0, -13.58, -13.58, -13.58);
    let (cdy, cdz, hx, bx) = (0.5, 0.6, 0.53, 0.53);
    let k = |n: i32| 0.5 * rho * l.powi(n);
    let (r2, r3, r4, r5) = (k(2), k(3), k(4), k(5));
    let m = mass / r3;

    // current in body axes through yaw, relative velocities
    let uc = vc_mps * (beta - psi).cos();
    let vcur = vc_mps * (beta - psi).sin();
    let (ur, vr, wr) = (u - uc, v - vcur, w - w_c);

    // actuators
    let lim = [20f64.to_radians(), 20f64.to_radians(), 20f64.to_radians(), 20f64.to_radians(), 1500.0];
    let act: Vec<f64> = (0..5).map(|i| x[12 + i].clamp(-lim[i], lim[i])).collect();
    let (dr, ds, dbp, dbs) = (act[0], act[1], act[2], act[3]);
    let n = act[4] / 60.0 * 2.0 * std::f64::consts::PI;

    // propeller and wash correction
    let sign = |a: f64| {
        if a > 0.0 {
            1.0
        } else if a < 0.0 {
            -1.0
        } else {
            0.0
        }
    };
    let cd0 = 0.00385;
    let prop = 0.012 * n / (u + 1e-10);
    let xprop = cd0 * (prop.abs() * prop - 1.0);
    let ct = 0.008 * l * l * prop.abs() * prop / 2.0;
    let ct1 = 0.008 * l * l / 2.0;
    let eps = -1.0 + sign(n) / sign(u + 1e-10) * ((ct + 1.0).sqrt() - 1.0) / ((ct1 + 1.0).sqrt() - 1.0 + 1e-10);

    // control forces
    let tau_c = [
        r3 * (-1.0e-3 * ur * r * dr + (2.5e-2 * ds - 1.3e-3 * (dbp + dbs)) * ur * q)
            + r2 * (1.7e-3 * ur * vr * dr
                + (4.6e-2 * ds + 5.0e-3 * (dbs + dbp)) * ur * wr
                + (-1.0e-2 * ds * ds - 1.0e-2 * dr * dr) * ur * ur)
            + r3 * 2.0e-3 * ur * q * ds * eps
            + r2 * (3.5e-3 * ur * wr * ds - 1.6e-3 * ur * ur * ds * ds) * eps
            + r2 * ur * ur * xprop,
        r2 * 2.7e-2 * ur * ur * dr,
        r2 * ur * ur * (-7.3e-2 * ds - 1.3e-2 * (dbs + dbp))
            + r3 * -2.9e-3 * ur * q * eps
            + r2 * (-5.1e-3 * ur * wr - 1.0e-2 * ur * ur * ds) * eps,
        r4 * -5.7e-4 * ur * p * eps,
        r4 * -1.6e-3 * ur * q * eps
            + r3 * (-2.9e-3 * wr * ur - 5.2e-3 * ur * ur * ds) * eps
            + r3 * ur * ur * (-4.1e-2 * ds + 3.5e-3 * (dbp + dbs)),
        r3 * ur * ur * -1.3e-2 * dr,
    ];

    // cross-flow drag, strip theory, 11 stations
    let dx = l / 10.0;
    let (mut cy, mut cz, mut cm, mut cn) = (0.0, 0.0, 0.0, 0.0);
    for i in 0..11 {
        let xl = -l / 2.0 + f64::from(i) * dx;
        let (a, b) = (vr + xl * r, wr - xl * q);
        let ucf = (a * a + b * b).sqrt() + 1e-6;
        let drag = cdy * hx * a * a + cdz * bx * b * b;
        cy += dx * drag * a / ucf;
        cz += dx * drag * b / ucf;
        cm += dx * drag * (wr + xl * q) / ucf * xl;
        cn += dx * drag * a / ucf * xl;
    }
    let tau_cf = [0.0, -rho / 2.0 * cy, -rho / 2.0 * cz, 0.0, -rho / 2.0 * cm, -rho / 2.0 * cn];

    // restoring forces, τ = −g(η)
    let (sp, cp, st, ctt) = (phi.sin(), phi.cos(), theta.sin(), theta.cos());
    let (wb, mx, my, mz) = (weight - buoy, xg * weight - xb * buoy, yg * weight - yb * buoy, zg * weight - zb * buoy);
    let g = [wb * st, -wb * ctt * sp, -wb * ctt * cp, -my * ctt * cp + mz * ctt * sp, mz * st + mx * ctt * cp, -mx * ctt * sp - my * st];

    // hydrodynamic and rigid-body terms, with the published signs
    let tau_h = [
        r2 * (5.3e-2 * vr * vr + 1.7e-1 * wr * wr)
            + r3 * ((m + 2.0e-2) * vr * r + (-2.0e-1 - m) * wr * q - 3.0e-3 * vr * p)
            + r4 * ((m * xg / l - 1.5e-2) * q * q + (m * xg / l + 4.0e-3) * r * r - m * yg / l * p * q
                + (7.5e-4 - m * zg / l) * p * r
                + 7.0e-3 * p * p),
        r2 * (-1.0e-1 * ur * vr + 6.8e-2 * vr * wr)
            + r3 * (3.0e-3 * ur * p + 3.0e-2 * ur * r + 2.4e-2 * vr * q + 2.3e-1 * wr * p - 1.9e-2 * wr * r)
            + r4 * (4.0e-3 * p * q - 6.5e-3 * q * r)
            - mass * (ur * r - wr * p + xg * p * q - yg * (p * p + r * r) + zg * q * r),
        r2 * (-3.0e-1 * wr * ur - 6.8e-2 * vr * vr)
            + r3 * (-1.4e-1 * ur * q - 4.8e-2 * vr * p + 4.5e-2 * vr * r)
            + r4 * (1.3e-4 * p * p + 6.7e-3 * p * r - 7.4e-3 * r * r)
            + mass * (vr * p - ur * q + xg * p * r + yg * q * r - zg * (p * p + q * q)),
        r3 * (3.1e-3 * ur * vr - 1.9e-1 * vr * wr)
            + r4 * (-1.1e-2 * ur * p - 8.4e-4 * ur * r - 5.1e-3 * vr * q - 1.3e-4 * wr * p + 1.4e-2 * wr * r)
            + r5 * (-6.9e-5 * p * q + 1.7e-2 * q * r)
            + (iy - iz) * q * r
            - ixy * p * r
            - (r * r - q * q) * iyz
            + ixz * p * q
            - mass * (yg * (vr * p - ur * q) - zg * (ur * r - wr * p)),
        r3 * (1.0e-1 * ur * wr - 2.6e-2 * vr * vr)
            + r4 * (-6.8e-2 * ur * q + 1.2e-3 * vr * p + 1.7e-2 * vr * r)
            + r5 * (5.3e-5 * p * p + 5.0e-3 * p * r + 2.9e-3 * r * r)
            - (iz - ix) * p * r
            + ixy * q * r
            - iyz * p * q
            - (p * p - r * r) * ixz
            + mass * (xg * (vr * p - ur * q) - zg * (wr * q - vr * r)),
        r3 * (-7.4e-3 * ur * vr - 2.7e-2 * vr * wr)
            + r4 * (-8.4e-4 * ur * p - 1.6e-2 * ur * r - 1.0e-2 * vr * q - 1.7e-2 * wr * p + 7.4e-3 * wr * r)
            + r5 * (-2.1e-2 * p * q + 2.7e-3 * q * r)
            + (ix - iy) * p * q
            + (p * p - q * q) * ixy
            + iyz * p * r
            - ixz * q * r
            - mass * (xg * (ur * r - wr * p) - yg * (wr * q - vr * r)),
    ];

    // M = M_RB + M_A
    let mut mm = [[0.0; 6]; 6];
    let rg = [xg, yg, zg];
    let s_rg = [[0.0, -rg[2], rg[1]], [rg[2], 0.0, -rg[0]], [-rg[1], rg[0], 0.0]];
    let ig = [[ix, -ixy, -ixz], [-ixy, iy, -iyz], [-ixz, -iyz, iz]];
    for i in 0..3 {
        mm[i][i] = mass;
        for j in 0..3 {
            mm[i][3 + j] = -mass * s_rg[i][j];
            mm[3 + i][j] = mass * s_rg[i][j];
            mm[3 + i][3 + j] = ig[i][j];
        }
    }
    // added mass: −(prime derivative) · r3 · T⁻¹ A T⁻¹, T⁻¹ = diag(1, 1, 1, L, L, L)
    let a: [(usize, usize, f64); 14] = [
        (0, 0, -7.6e-3),
        (1, 1, -5.5e-2),
        (1, 3, 1.2e-4),
        (1, 5, 1.2e-3),
        (2, 2, -2.4e-1),
        (2, 4, -6.8e-3),
        (3, 1, 1.2e-4),
        (3, 3, -1.0e-3),
        (3, 5, -3.4e-5),
        (4, 2, -6.8e-3),
        (4, 4, -1.7e-2),
        (5, 1, 1.2e-3),
        (5, 3, -3.4e-5),
        (5, 5, -3.4e-3),
    ];
    let t = |i: usize| if i < 3 { 1.0 } else { l };
    for (i, j, c) in a {
        mm[i][j] += -r3 * t(i) * c * t(j);
    }
    let tau: Vec<f64> = (0..6).map(|i| tau_c[i] + tau_h[i] + tau_cf[i] - g[i]).collect();
    let acc = solve6(mm, tau);

    let mut out = [0.0; 17];
    out[..6].copy_from_slice(&acc);
    out[0] += vcur * r;
    out[1] -= uc * r;
    let (ss, cs) = (psi.sin(), psi.cos());
    out[6] = cs * ctt * u + (cs * st * sp - ss * cp) * v + (ss * sp + cs * cp * st) * w;
    out[7] = ss * ctt * u + (cp * cs + sp * st * ss) * v + (cp * st * ss - cs * sp) * w;
    out[8] = -st * u + ctt * sp * v + cp * ctt * w;
    out[9] = p + sp * st / ctt * q + cp * st / ctt * r;
    out[10] = cp * q - sp * r;
    out[11] = sp / ctt * q + cp / ctt * r;
    for i in 0..5 {
        out[12 + i] = (ui[i] - act[i]) / 0.1;
    }
    out
}

/// Gaussian elimination with partial pivoting.
fn solve6(mut a: [[f64; 6]; 6], mut b: Vec<f64>) -> [f64; 6] {
    for c in 0..6 {
        let piv = (c..6).max_by(|&i, &j| a[i][c].abs().total_cmp(&a[j][c].abs())).unwrap();
        a.swap(c, piv);
        b.swap(c, piv);
        for i in c + 1..6 {
            let f = a[i][c] / a[c][c];
            for j in c..6 {
                a[i][j] -= f * a[c][j];
            }
            b[i] -= f * b[c];
        }
    }
    let mut x = [0.0; 6];
    for i in (0..6).rev() {
        let s: f64 = (i + 1..6).map(|j| a[i][j] * x[j]).sum();
        x[i] = (b[i] - s) / a[i][i];
    }
    x
}

/// A seeded uniform in [lo, hi).
struct Rng(u64);
impl Rng {
    fn next(&mut self, lo: f64, hi: f64) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        lo + (hi - lo) * ((self.0 >> 11) as f64 / (1u64 << 53) as f64)
    }
}

/// A random state, command and current inside the model's range (u > 0, n ≥ 0; fins sometimes
/// past their ±20° limit, to check the saturation).
fn sample(rng: &mut Rng) -> ([f64; 17], ActuatorCmd, [f64; 5], Current) {
    let mut x = [0.0; 17];
    let ranges = [
        (0.3, 3.0),
        (-0.5, 0.5),
        (-0.5, 0.5),
        (-0.3, 0.3),
        (-0.3, 0.3),
        (-0.3, 0.3),
        (-500.0, 500.0),
        (-500.0, 500.0),
        (0.0, 100.0),
        (-0.5, 0.5),
        (-0.5, 0.5),
        (-3.2, 3.2),
        (-0.45, 0.45),
        (-0.45, 0.45),
        (-0.45, 0.45),
        (-0.45, 0.45),
        (0.0, 1700.0),
    ];
    for (xi, (lo, hi)) in x.iter_mut().zip(ranges) {
        *xi = rng.next(lo, hi);
    }
    let ui = [rng.next(-0.5, 0.5), rng.next(-0.5, 0.5), rng.next(-0.5, 0.5), rng.next(-0.5, 0.5), rng.next(0.0, 1700.0)];
    let cmd = ActuatorCmd { delta_r_rad: ui[0], delta_s_rad: ui[1], delta_bp_rad: ui[2], delta_bs_rad: ui[3], n_rpm: ui[4] };
    let current = Current { speed_mps: rng.next(0.0, 0.5), direction_rad: rng.next(-3.2, 3.2), vertical_mps: rng.next(-0.05, 0.05) };
    (x, cmd, ui, current)
}

#[test]
fn mss_compat_reproduces_the_published_equations_term_for_term() {
    let plant = Plant::with_mss_limits(&vehicle()).unwrap().with_form(PlantForm::MssCompat);
    let mut rng = Rng(0x9E37_79B9_7F4A_7C15);
    let mut worst = 0.0f64;
    for _ in 0..200 {
        let (x, cmd, ui, c) = sample(&mut rng);
        let got = plant.xdot(&x, &cmd, &c);
        let want = published(&x, &ui, c.speed_mps, c.direction_rad, c.vertical_mps);
        for i in 0..17 {
            let rel = (got[i] - want[i]).abs() / want[i].abs().max(1e-6);
            worst = worst.max(rel);
            assert!(rel < 1e-10, "derivative {i}: plant {} vs published {} (x = {x:?}, current = {c:?})", got[i], want[i]);
        }
    }
    println!("mss-compat against the published equations, 200 random states: worst relative difference {worst:.2e}");
}

#[test]
fn the_physics_form_differs_only_in_the_corrected_terms() {
    let v = vehicle();
    let published = Plant::new(&v).unwrap().with_form(PlantForm::Published);
    let physics = Plant::new(&v).unwrap().with_form(PlantForm::Physics);
    assert_eq!(Plant::new(&v).unwrap().form(), PlantForm::Physics, "the physics form is the default");
    let mut rng = Rng(7);
    let still = Current { speed_mps: 0.0, direction_rad: 0.0, vertical_mps: 0.0 };
    let mut max_qdot_diff = 0.0f64;
    for _ in 0..200 {
        let (x, cmd, _, _) = sample(&mut rng);
        // no current: only the cross-flow pitch moment differs, and only in q̇ (through M⁻¹ also in
        // the coupled accelerations, never in the kinematics or actuators)
        let (a, b) = (published.xdot(&x, &cmd, &still), physics.xdot(&x, &cmd, &still));
        assert_eq!(a[6..], b[6..], "kinematics and actuators do not depend on the form");
        max_qdot_diff = max_qdot_diff.max((a[4] - b[4]).abs());
        // level, no heave: the w_r part of the pitch integral vanishes, the forms agree
        let mut level = x;
        level[1] = 0.0;
        level[2] = 0.0;
        let (a0, b0) = (published.xdot(&level, &cmd, &still), physics.xdot(&level, &cmd, &still));
        for i in 0..6 {
            assert!((a0[i] - b0[i]).abs() <= 1e-12 * a0[i].abs().max(1.0), "v = w = 0: derivative {i} {} vs {}", a0[i], b0[i]);
        }
    }
    assert!(max_qdot_diff > 1e-4, "the corrected pitch moment shows in q̇ ({max_qdot_diff:e} rad/s²)");
    println!("physics vs published, no current: largest |Δq̇| {max_qdot_diff:.2e} rad/s² on 200 random states");

    // pitched 25° in a 0.25 m/s current along the heading: the heave component of the current the
    // yaw-only projection drops, V sin θ ≈ 0.106 m/s, shows as a change of the water-relative heave
    let mut x = [0.0; 17];
    x[0] = 2.0;
    x[10] = 25f64.to_radians();
    x[16] = 1500.0;
    let cmd = ActuatorCmd { n_rpm: 1500.0, ..ActuatorCmd::default() };
    let along = Current { speed_mps: 0.25, direction_rad: 0.0, vertical_mps: 0.0 };
    let (a, b) = (published.xdot(&x, &cmd, &along), physics.xdot(&x, &cmd, &along));
    let dw = b[2] - a[2];
    assert!(dw.abs() > 1e-3, "pitched in a current, ẇ changes ({dw:e} m/s²)");
}
