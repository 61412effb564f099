//! The water: the NPS AUV of Healey & Lienard (1993), full nonlinear 6-DOF, written from the equations.
//!
//! # Symbols
//! * η = [x, y, z, φ, θ, ψ]: NED position [m] and ZYX Euler angles [rad] (roll, pitch, yaw).
//! * ν = [u, v, w, p, q, r]: earth-relative velocities in body axes (x forward, y starboard, z down)
//!   [m/s, rad/s]. ν_c = [u_c, v_c, w_c, 0, 0, 0] is the current in body axes, ν_r = ν − ν_c the
//!   water-relative velocity that every hydrodynamic term sees.
//! * τ = [X, Y, Z, K, M, N]: forces [N] and moments [N·m] in body axes.
//! * δr rudder, δs stern planes, δbp/δbs port/starboard bow planes [rad]; n shaft speed [rpm in the
//!   state, rad/s in the propeller law]. All coefficients come from the vehicle file
//!   (`params/vehicles/nps_auv.toml`, crate `vehicle-file`), prime-system coefficients scaled by ½ρL^k.
//!
//! # Equations implemented ([`Plant::derivatives`])
//! References by chapter (equation numbers of Healey & Lienard 1993 were not available to check here;
//! their paper's six equations of motion, surge to yaw, are what items 1–3 below spell out):
//! Fossen, *Handbook of Marine Craft Hydrodynamics and Motion Control* (Wiley, 2nd ed. 2021): rigid-body
//! kinetics ch. 3, restoring forces ch. 4, Euler-angle kinematics ch. 2, currents and relative velocity
//! ch. 10.
//!
//! 1. Kinetics: `M ν̇_r + C_RB(ν_r) ν_r = τ_hyd(ν_r) + τ_ctrl + τ_cf(ν_r) − g(η)`,
//!    with the constant M = M_RB + M_A, inverted once in [`Plant::new`]. The current is constant in NED
//!    and irrotational, so (Fossen's property of C_RB parametrised independently of the linear velocity)
//!    the rigid-body terms may be written in ν_r, and ν̇ = ν̇_c + ν̇_r.
//!    * M_RB = [[m I₃, −m S(r_G)], [m S(r_G), I_o]], I_o the inertia tensor about the origin
//!      [[Ix, −Ixy, −Ixz], [−Ixy, Iy, −Iyz], [−Ixz, −Iyz, Iz]] as given by Healey & Lienard.
//!    * M_A = −diag(½ρL³·[1,1,1,L,L,L]) ·(X'u̇, Y'v̇, Y'ṗ, Y'ṙ, Z'ẇ, Z'q̇, K'v̇, K'ṗ, K'ṙ, M'ẇ, M'q̇,
//!      N'v̇, N'ṗ, N'ṙ)·diag(1,1,1,L,L,L).
//!    * C_RB(ν_r) ν_r: the Newton–Euler terms of Healey & Lienard's six equations of motion (the
//!      component form of Gertler & Hagen 1967; Fossen ch. 3), e.g. heave
//!      `m[ẇ − u q + v p − z_G(p² + q²) + x_G(r p − q̇) + y_G(r q + ṗ)] = Z`.
//!      **Note**: MSS `npsauv.m` (rev. 2024–2025) has the opposite sign on the heave group
//!      `m(v p − u q + …)` and on the pitch term `(I_z − I_x) p r`; its 1994 version and Newton–Euler
//!      agree with what is written here, so `auv-sitl xdot` differs from that MSS revision in ẇ and q̇
//!      whenever p, q or r ≠ 0 (`xdot --mss-compat` reproduces it).
//!    * τ_hyd: the Gertler–Hagen hydrodynamic derivatives of Healey & Lienard (sway/heave forces
//!      `½ρL²(Y'v u v + …) + ½ρL³(Y'r u r + …) + ½ρL⁴(Y'pq p q + …)`, moments one power of L more).
//!    * τ_ctrl: fin lift and drag terms (`½ρL² Y'δr u_r² δr`, `½ρL³ M'δs u_r² δs`, …), the terms marked
//!      `…n` multiplied by the propeller wash correction ε, and the propulsion X_prop (below).
//!    * τ_cf: strip-theory cross-flow drag over `strips` stations x_i from −L/2 to L/2, each of width
//!      Δx = L/(strips − 1) (11 stations, Δx = L/10, as published; so the sum spans 1.1 L):
//!      `U_i = |(v_r + x_i r, w_r − x_i q)|`, `D_i = C_dy H (v_r + x_i r)² + C_dz B (w_r − x_i q)²`,
//!      `Y = −ρ/2 Σ Δx D_i (v_r + x_i r)/U_i`, `Z = −ρ/2 Σ Δx D_i (w_r − x_i q)/U_i`,
//!      `N = −ρ/2 Σ Δx D_i (v_r + x_i r) x_i/U_i`, and **the published pitch-moment quirk**
//!      `M = −ρ/2 Σ Δx D_i (w_r + x_i q) x_i / U_i` with `+ x_i q` where the other integrals (and the
//!      physics, M = −Σ x_i dZ_i) have `− x_i q`. The q-part is the same either way (pitch damping); only
//!      the w–x cross-coupling differs. Kept as Healey & Lienard / MSS publish it in
//!      [`PlantForm::Published`]; [`PlantForm::Physics`] (the default) integrates `(x_i q − w_r)`,
//!      the r × F moment (`docs/vehicle.md` §4.1). A station with
//!      U_i = 0 contributes 0 (its drag is O(U_i²)); MSS adds 1e-6 to U_i instead.
//!    * g(η): restoring forces of a submerged body (Fossen ch. 4), W and B at r_G and r_B.
//!    * ν̇_c = [r v_c, −r u_c, 0, 0, 0, 0] with ν_c = [V_c cos(β_c − ψ), V_c sin(β_c − ψ), w_c]: the
//!      current is taken in the horizontal body axes (roll and pitch neglected in its projection), as in
//!      MSS ([`PlantForm::Published`], `docs/vehicle.md` §4). [`PlantForm::Physics`] (the default):
//!      ν_c = Rᵀ(φ, θ, ψ) v_c^n and ν̇_c = −ω × ν_c (§4.2).
//!
//! # Forms
//! [`PlantForm`] selects where the published model and the physics differ: `Physics` (the default),
//! `Published` (for comparison with the literature), and `MssCompat`, the published file term for term (its two rigid-body sign errors,
//! 1e-6 / 1e-10 epsilons, no u guard, state saturation), checked against the published equations in
//! `sitl/tests/mss_compat.rs`.
//! 2. Kinematics: `η̇ = J(η) ν` with ZYX Euler angles (Fossen ch. 2), earth-relative ν;
//!    singular at θ = ±90° (the autopilot keeps |θ| ≤ 25°). ψ is integrated unwrapped.
//! 3. Actuators: `δ̇ = (sat(δ_cmd) − δ)/T`, T = 0.1 s, no rate limit; the forces use sat(δ). MSS
//!    saturates only the state (its state winds up past the limit while the command exceeds it, the force
//!    is the same); here the command is saturated, so a state that starts inside the limits stays there.
//!    A NaN command is taken as 0 (neutral) — callers validate commands; the plant must not be poisoned.
//!
//! # Propeller law and the u → 0 guard
//! η_p = 0.012·n/u_a (n in rad/s), X'_prop = C_d0(|η_p|η_p − 1), force ½ρL² u_r² X'_prop: thrust
//! ½ρL² C_d0 u_r²|η_p|η_p minus the hull's resistance ½ρL² C_d0 u_r². The advance speed u_a
//! ([`Plant::advance_u`]) is **earth-relative u as published** (Healey & Lienard, MSS:
//! [`PlantForm::Published`], [`PlantForm::MssCompat`]) and **u_r in the physics form**: a propeller's
//! advance ratio is taken against the water it turns in. As published, the thrust of a shaft speed
//! scales by (u_r/u)² in a current and the vehicle settles at u = 0.012·n *over ground* whatever the
//! current (a 0.5 m/s current ahead adds 44 % thrust at 2.5 m/s), which no propeller does; with u_r the
//! thrust is ½ρL² C_d0 (0.012 n)|0.012 n| in any current and the trim is u_r = 0.012·n through the
//! water (test `the_propeller_sees_the_water_in_the_physics_form`, docs/vehicle.md §4.3).
//! With no current u_r = u and both forms give ½ρL² C_d0 (0.012 n)|0.012 n|, independent of speed, so
//! a thrust demand in newtons maps exactly to a shaft speed ([`Plant::thrust_to_rpm`]); at u = 0.012·n
//! thrust and resistance cancel exactly (straight-and-level trim, η_p = 1, ε = 0).
//!
//! Guard ([`U_GUARD_MPS`] = 0.1 m/s): in η_p, in the sign of u in ε and in the thrust, u is replaced by
//! u_g = u if |u| ≥ 0.1 m/s, else u_g = +0.1 m/s, and u_r by u_r + (u_g − u) (the same current offset).
//! Above the guard the published model is evaluated unchanged, so the trim is exact for every shaft speed
//! with u = 0.012·n ≥ 0.1 m/s (n ≥ 80 rpm, thrust ≥ 0.55 N). Inside the band the propeller sees the
//! flow of u = 0.1 m/s: with no current the thrust stays ½ρL² C_d0 (0.012 n)|0.012 n| (unlike the
//! published form, whose u_r² factor would leave a vehicle at rest unable to start), the resistance
//! term uses the true u_r and vanishes at rest. The law is continuous at u = +0.1 m/s; it jumps at
//! u = −0.1 m/s (going astern, outside the model's range). For η_p < 0 (reversing shaft or going astern)
//! the square root in ε is clamped at 0 instead of turning NaN.

pub mod perturb;
mod trig;
pub mod xdot;

pub use perturb::HydroPerturbation;

#[cfg(test)]
mod tests;

use vehicle_file::{KCoeffs, MCoeffs, NCoeffs, ShaftLimit, VehicleFile, XCoeffs, YCoeffs, ZCoeffs};

/// The u → 0 guard of the propeller law [m/s]: below it η_p is evaluated at u = +0.1 m/s (module doc).
pub const U_GUARD_MPS: f64 = 0.1;

const RPM_TO_RAD_S: f64 = 2.0 * std::f64::consts::PI / 60.0;

/// The 17 plant states, SI units, radians, shaft speed in rpm. Order matches `auv-sitl xdot`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PlantState {
    /// Body-frame earth-relative linear velocities [m/s]: surge, sway, heave.
    pub u: f64,
    pub v: f64,
    pub w: f64,
    /// Body-frame angular rates [rad/s]: roll, pitch, yaw.
    pub p: f64,
    pub q: f64,
    pub r: f64,
    /// NED position [m].
    pub x: f64,
    pub y: f64,
    pub z: f64,
    /// ZYX Euler angles [rad].
    pub phi: f64,
    pub theta: f64,
    pub psi: f64,
    /// Actuator positions [rad]: rudder, stern plane, bow planes (port/starboard, held at 0).
    pub delta_r: f64,
    pub delta_s: f64,
    pub delta_bp: f64,
    pub delta_bs: f64,
    /// Shaft speed [rpm].
    pub n_rpm: f64,
}

impl PlantState {
    /// Names of the 17 states in `xdot` column order.
    pub const NAMES: [&'static str; 17] =
        ["u", "v", "w", "p", "q", "r", "x", "y", "z", "phi", "theta", "psi", "delta_r", "delta_s", "delta_bp", "delta_bs", "n_rpm"];

    /// The state as an array in [`PlantState::NAMES`] order.
    #[inline]
    pub fn to_array(&self) -> [f64; 17] {
        [
            self.u,
            self.v,
            self.w,
            self.p,
            self.q,
            self.r,
            self.x,
            self.y,
            self.z,
            self.phi,
            self.theta,
            self.psi,
            self.delta_r,
            self.delta_s,
            self.delta_bp,
            self.delta_bs,
            self.n_rpm,
        ]
    }

    /// Inverse of [`PlantState::to_array`].
    #[inline]
    pub fn from_array(a: &[f64; 17]) -> Self {
        PlantState {
            u: a[0],
            v: a[1],
            w: a[2],
            p: a[3],
            q: a[4],
            r: a[5],
            x: a[6],
            y: a[7],
            z: a[8],
            phi: a[9],
            theta: a[10],
            psi: a[11],
            delta_r: a[12],
            delta_s: a[13],
            delta_bp: a[14],
            delta_bs: a[15],
            n_rpm: a[16],
        }
    }

    /// Speed over ground sqrt(u² + v² + w²) [m/s].
    pub fn speed_mps(&self) -> f64 {
        (self.u * self.u + self.v * self.v + self.w * self.w).sqrt()
    }
}

/// Actuator demands; the plant's first-order actuators saturate them.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ActuatorCmd {
    pub delta_r_rad: f64,
    pub delta_s_rad: f64,
    pub delta_bp_rad: f64,
    pub delta_bs_rad: f64,
    pub n_rpm: f64,
}

/// A constant current in NED: horizontal speed, direction it flows towards, vertical speed.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Current {
    pub speed_mps: f64,
    pub direction_rad: f64,
    pub vertical_mps: f64,
}

impl Current {
    /// The current in body axes at heading ψ: (u_c, v_c, w_c) = (V cos(β − ψ), V sin(β − ψ), w_c)
    /// (horizontal projection, roll and pitch neglected, as published).
    #[inline]
    pub fn body_components(&self, psi: f64) -> (f64, f64, f64) {
        if self.speed_mps == 0.0 {
            return (0.0, 0.0, self.vertical_mps);
        }
        let (s, c) = (self.direction_rad - psi).sin_cos();
        (self.speed_mps * c, self.speed_mps * s, self.vertical_mps)
    }

    /// The current in NED (north, east, down) [m/s].
    pub fn ned_mps(&self) -> [f64; 3] {
        let (s, c) = self.direction_rad.sin_cos();
        [self.speed_mps * c, self.speed_mps * s, self.vertical_mps]
    }
}

#[derive(Debug, thiserror::Error)]
pub enum PlantError {
    #[error("vehicle file: {0}")]
    Vehicle(String),
    #[error("mass matrix M = M_RB + M_A is singular or not finite (check the mass and the added-mass coefficients)")]
    SingularMassMatrix,
    #[error("actuator limits: {0}")]
    Limits(String),
}

impl From<vehicle_file::VehicleFileError> for PlantError {
    fn from(e: vehicle_file::VehicleFileError) -> Self {
        PlantError::Vehicle(e.to_string())
    }
}

/// Which actuator limits the plant applies.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LimitSet {
    /// The paper's adaptation: rudder and stern planes ±30°, thrust 0…2000 N, bow planes held at 0.
    #[default]
    Paper,
    /// The published MSS limits: four fins ±20°, |n| ≤ 1500 rpm.
    Mss,
}

/// Which equations the plant evaluates where the published model and the physics differ
/// (module doc, "Forms").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum PlantForm {
    /// The published model as this plant ran it by default until the physics form replaced it: the
    /// cross-flow pitch-moment quirk `(w_r + x q)` and the current projected through yaw only, with
    /// ν̇_c = [r v_c, −r u_c, 0], the propeller's advance ratio on the speed over ground; Newton–Euler
    /// rigid-body signs, no regularisation epsilons, the u → 0 guard. Kept for comparison with the
    /// literature (`--plant-form published`).
    Published,
    /// The physics (the default): the cross-flow pitch moment of r × F, `(x q − w_r)`, and the
    /// current in body axes through the whole rotation, ν_c = Rᵀ(φ, θ, ψ) v_c^n, ν̇_c = −ω × ν_c, and
    /// the propeller's advance ratio through the water (η_p = 0.012 n / u_r).
    #[default]
    Physics,
    /// The published file term for term (`auv-sitl xdot --mss-compat`): [`PlantForm::Published`]
    /// plus its two rigid-body sign errors (heave group, pitch (I_z − I_x) p r), its 1e-6 in the
    /// cross-flow U_i and 1e-10 in the propeller law (no u → 0 guard), and actuators that chase
    /// the unsaturated command. For cross-checking against Fossen's code, not for flying.
    MssCompat,
}

impl PlantForm {
    /// The name `--plant-form` takes and `run.toml` records: `physics`, `published`, `mss-compat`.
    pub fn name(self) -> &'static str {
        match self {
            PlantForm::Published => "published",
            PlantForm::Physics => "physics",
            PlantForm::MssCompat => "mss-compat",
        }
    }

    /// The form called `name` ([`PlantForm::name`]).
    pub fn from_name(name: &str) -> Option<Self> {
        [PlantForm::Published, PlantForm::Physics, PlantForm::MssCompat].into_iter().find(|f| f.name() == name)
    }
}

/// Actuator limits in the units the plant uses (rad, rpm), with the thrust equivalents.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActuatorLimits {
    pub set: LimitSet,
    pub rudder_max_rad: f64,
    pub stern_plane_max_rad: f64,
    pub bow_plane_max_rad: f64,
    pub n_min_rpm: f64,
    pub n_max_rpm: f64,
    /// Propeller force at `n_min_rpm` / `n_max_rpm` with no current [N].
    pub thrust_min_n: f64,
    pub thrust_max_n: f64,
}

/// Prime coefficients times their ½ρL^k (dimensional), one struct per axis, same field names.
#[derive(Debug, Clone)]
struct Dimensional {
    x: XCoeffs,
    y: YCoeffs,
    z: ZCoeffs,
    k: KCoeffs,
    m: MCoeffs,
    n: NCoeffs,
}

impl Dimensional {
    /// Forces scale with ½ρL^(2 + number of angular rates), moments with one more power of L
    /// (acceleration derivatives u̇/v̇/ẇ count 0 rates, ṗ/q̇/ṙ count 1; fin angles and ε count none).
    fn new(v: &VehicleFile) -> Self {
        let h = &v.hydro;
        let l = v.geometry.length_m;
        let r2 = 0.5 * v.environment.rho_kg_m3 * l * l;
        let (r3, r4, r5) = (r2 * l, r2 * l * l, r2 * l * l * l);
        let x = &h.x;
        let y = &h.y;
        let z = &h.z;
        let k = &h.k;
        let m = &h.m;
        let n = &h.n;
        Dimensional {
            x: XCoeffs {
                pp: r4 * x.pp,
                qq: r4 * x.qq,
                rr: r4 * x.rr,
                pr: r4 * x.pr,
                udot: r3 * x.udot,
                wq: r3 * x.wq,
                vp: r3 * x.vp,
                vr: r3 * x.vr,
                qds: r3 * x.qds,
                qdb2: r3 * x.qdb2,
                rdr: r3 * x.rdr,
                vv: r2 * x.vv,
                ww: r2 * x.ww,
                vdr: r2 * x.vdr,
                wds: r2 * x.wds,
                wdb2: r2 * x.wdb2,
                dsds: r2 * x.dsds,
                drdr: r2 * x.drdr,
                qdsn: r3 * x.qdsn,
                wdsn: r2 * x.wdsn,
                dsdsn: r2 * x.dsdsn,
            },
            y: YCoeffs {
                pdot: r4 * y.pdot,
                rdot: r4 * y.rdot,
                pq: r4 * y.pq,
                qr: r4 * y.qr,
                vdot: r3 * y.vdot,
                p: r3 * y.p,
                r: r3 * y.r,
                vq: r3 * y.vq,
                wp: r3 * y.wp,
                wr: r3 * y.wr,
                v: r2 * y.v,
                vw: r2 * y.vw,
                dr: r2 * y.dr,
            },
            z: ZCoeffs {
                qdot: r4 * z.qdot,
                pp: r4 * z.pp,
                pr: r4 * z.pr,
                rr: r4 * z.rr,
                wdot: r3 * z.wdot,
                q: r3 * z.q,
                vp: r3 * z.vp,
                vr: r3 * z.vr,
                w: r2 * z.w,
                vv: r2 * z.vv,
                ds: r2 * z.ds,
                db2: r2 * z.db2,
                qn: r3 * z.qn,
                wn: r2 * z.wn,
                dsn: r2 * z.dsn,
            },
            k: KCoeffs {
                pdot: r5 * k.pdot,
                rdot: r5 * k.rdot,
                pq: r5 * k.pq,
                qr: r5 * k.qr,
                vdot: r4 * k.vdot,
                p: r4 * k.p,
                r: r4 * k.r,
                vq: r4 * k.vq,
                wp: r4 * k.wp,
                wr: r4 * k.wr,
                v: r3 * k.v,
                vw: r3 * k.vw,
                db2: r3 * k.db2,
                pn: r4 * k.pn,
                prop: r3 * k.prop,
            },
            m: MCoeffs {
                qdot: r5 * m.qdot,
                pp: r5 * m.pp,
                pr: r5 * m.pr,
                rr: r5 * m.rr,
                wdot: r4 * m.wdot,
                uq: r4 * m.uq,
                vp: r4 * m.vp,
                vr: r4 * m.vr,
                uw: r3 * m.uw,
                vv: r3 * m.vv,
                ds: r3 * m.ds,
                db2: r3 * m.db2,
                qn: r4 * m.qn,
                wn: r3 * m.wn,
                dsn: r3 * m.dsn,
            },
            n: NCoeffs {
                pdot: r5 * n.pdot,
                rdot: r5 * n.rdot,
                pq: r5 * n.pq,
                qr: r5 * n.qr,
                vdot: r4 * n.vdot,
                p: r4 * n.p,
                r: r4 * n.r,
                vq: r4 * n.vq,
                wp: r4 * n.wp,
                wr: r4 * n.wr,
                v: r3 * n.v,
                vw: r3 * n.vw,
                dr: r3 * n.dr,
                prop: r3 * n.prop,
            },
        }
    }
}

/// The plant: coefficients and actuator limits taken from the vehicle file.
#[derive(Debug, Clone)]
pub struct Plant {
    d: Dimensional,
    /// M = M_RB + M_A and its inverse (computed once).
    m_mat: [[f64; 6]; 6],
    m_inv: [[f64; 6]; 6],
    mass_kg: f64,
    r_g: [f64; 3],
    r_b: [f64; 3],
    weight_n: f64,
    buoyancy_n: f64,
    /// Ix, Iy, Iz, Ixy, Iyz, Ixz [kg·m²].
    inertia: [f64; 6],
    /// Cross-flow stations x_i [m] and per-station factors Δx·C_dy·H, Δx·C_dz·B [m²].
    strip_x_m: Vec<f64>,
    strip_cy: f64,
    strip_cz: f64,
    half_rho: f64,
    /// Propeller law: ½ρL²C_d0 [kg/m], 0.012 [m/rad], Ct = ct_k |η|η, 1/(sqrt(Ct1 + 1) − 1).
    cd0_r2: f64,
    eta_gain: f64,
    ct_k: f64,
    inv_ct1_den: f64,
    time_constant_s: f64,
    limits: ActuatorLimits,
    form: PlantForm,
}

impl Plant {
    /// The plant with the paper's actuator limits ([`LimitSet::Paper`]), evaluating the default
    /// form ([`PlantForm::Physics`]; [`Plant::with_form`] selects another).
    pub fn new(vehicle: &VehicleFile) -> Result<Self, PlantError> {
        Self::with_limits(vehicle, LimitSet::Paper)
    }

    /// The plant with the published MSS limits (±20°, |n| ≤ 1500 rpm).
    pub fn with_mss_limits(vehicle: &VehicleFile) -> Result<Self, PlantError> {
        Self::with_limits(vehicle, LimitSet::Mss)
    }

    /// The plant with the chosen limit set.
    #[allow(clippy::neg_cmp_op_on_partial_ord)] // the negated comparisons also reject NaN
    pub fn with_limits(vehicle: &VehicleFile, set: LimitSet) -> Result<Self, PlantError> {
        let d = Dimensional::new(vehicle);
        let mass_kg = vehicle.mass_kg();
        let mp = &vehicle.mass;
        let inertia = [mp.ix_kg_m2, mp.iy_kg_m2, mp.iz_kg_m2, mp.ixy_kg_m2, mp.iyz_kg_m2, mp.ixz_kg_m2];
        let m_mat = mass_matrix(mass_kg, mp.r_g_m, &mp.inertia_tensor_kg_m2(), &d);
        let m_inv = invert6(&m_mat).ok_or(PlantError::SingularMassMatrix)?;

        let l = vehicle.geometry.length_m;
        let cf = &vehicle.cross_flow;
        let ns = cf.strips;
        let dx = l / (ns - 1) as f64;
        let strip_x_m = (0..ns).map(|i| -0.5 * l + i as f64 * dx).collect();
        let rho = vehicle.environment.rho_kg_m3;
        let pr = &vehicle.propulsion;
        let ct_k = pr.ct_gain * l * l / 2.0;
        let ct1_den = (ct_k + 1.0).sqrt() - 1.0;
        if !(ct1_den > 0.0) {
            return Err(PlantError::Vehicle("propulsion.ct_gain must be positive for the wash correction".into()));
        }

        let mut plant = Plant {
            d,
            m_mat,
            m_inv,
            mass_kg,
            r_g: mp.r_g_m,
            r_b: mp.r_b_m,
            weight_n: mp.weight_n,
            buoyancy_n: mp.buoyancy_n,
            inertia,
            strip_x_m,
            strip_cy: dx * cf.cdy * cf.mean_height_m,
            strip_cz: dx * cf.cdz * cf.mean_width_m,
            half_rho: 0.5 * rho,
            cd0_r2: 0.5 * rho * l * l * pr.cd0,
            eta_gain: pr.eta_gain_m_per_rad,
            ct_k,
            inv_ct1_den: 1.0 / ct1_den,
            time_constant_s: vehicle.actuators.time_constant_s,
            limits: ActuatorLimits {
                set,
                rudder_max_rad: 0.0,
                stern_plane_max_rad: 0.0,
                bow_plane_max_rad: 0.0,
                n_min_rpm: 0.0,
                n_max_rpm: 0.0,
                thrust_min_n: 0.0,
                thrust_max_n: 0.0,
            },
            form: PlantForm::default(),
        };
        let fl = match set {
            LimitSet::Paper => &vehicle.actuators.paper,
            LimitSet::Mss => &vehicle.actuators.mss,
        };
        let (n_min_rpm, n_max_rpm) = match fl.shaft {
            ShaftLimit::Thrust { min_n, max_n } => (plant.thrust_to_rpm(min_n), plant.thrust_to_rpm(max_n)),
            ShaftLimit::ShaftSpeed { min_rpm, max_rpm } => (min_rpm, max_rpm),
        };
        if !(n_min_rpm.is_finite() && n_max_rpm.is_finite() && n_min_rpm <= n_max_rpm) {
            return Err(PlantError::Limits(format!("shaft speed bounds {n_min_rpm}..{n_max_rpm} rpm")));
        }
        plant.limits = ActuatorLimits {
            set,
            rudder_max_rad: fl.rudder_max_rad,
            stern_plane_max_rad: fl.stern_plane_max_rad,
            bow_plane_max_rad: fl.bow_plane_max_rad,
            n_min_rpm,
            n_max_rpm,
            thrust_min_n: plant.rpm_to_thrust(n_min_rpm),
            thrust_max_n: plant.rpm_to_thrust(n_max_rpm),
        };
        Ok(plant)
    }

    /// The same plant evaluating `form`'s equations.
    pub fn with_form(mut self, form: PlantForm) -> Self {
        self.form = form;
        self
    }

    /// The equations the plant evaluates.
    pub fn form(&self) -> PlantForm {
        self.form
    }

    /// The actuator limits in force.
    pub fn limits(&self) -> &ActuatorLimits {
        &self.limits
    }

    /// The constant 6×6 mass matrix M = M_RB + M_A (row-major, ν order).
    pub fn mass_matrix(&self) -> &[[f64; 6]; 6] {
        &self.m_mat
    }

    /// Its inverse, computed once at construction.
    pub fn mass_matrix_inverse(&self) -> &[[f64; 6]; 6] {
        &self.m_inv
    }

    /// Recomputes M⁻¹ from M (what the plant avoids per step: kept for tests and for the benchmark's
    /// baseline; the plant itself uses the inverse cached at construction).
    pub fn mass_matrix_inverse_recomputed(&self) -> Result<[[f64; 6]; 6], PlantError> {
        invert6(&self.m_mat).ok_or(PlantError::SingularMassMatrix)
    }

    /// Mass m = W/g [kg].
    pub fn mass_kg(&self) -> f64 {
        self.mass_kg
    }

    /// Actuator time constant T [s].
    pub fn actuator_time_constant_s(&self) -> f64 {
        self.time_constant_s
    }

    /// dx/dt at `s` under `cmd` and `current`.
    pub fn derivatives(&self, s: &PlantState, cmd: &ActuatorCmd, current: &Current) -> PlantState {
        PlantState::from_array(&self.xdot(&s.to_array(), cmd, current))
    }

    /// One fixed RK4 step of `dt_s` (commands and current held over the step).
    pub fn step_rk4(&self, s: &mut PlantState, cmd: &ActuatorCmd, current: &Current, dt_s: f64) {
        let x0 = s.to_array();
        let h = dt_s;
        let current = &CurrentDir::new(current);
        let k1 = self.xdot_with(&x0, cmd, current);
        let mut xt = [0.0; 17];
        for i in 0..17 {
            xt[i] = x0[i] + 0.5 * h * k1[i];
        }
        let k2 = self.xdot_with(&xt, cmd, current);
        for i in 0..17 {
            xt[i] = x0[i] + 0.5 * h * k2[i];
        }
        let k3 = self.xdot_with(&xt, cmd, current);
        for i in 0..17 {
            xt[i] = x0[i] + h * k3[i];
        }
        let k4 = self.xdot_with(&xt, cmd, current);
        let h6 = h / 6.0;
        for i in 0..17 {
            xt[i] = x0[i] + h6 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]);
        }
        *s = PlantState::from_array(&xt);
    }

    /// Shaft speed [rpm] that produces `thrust_n` through the propeller law (exact with no current):
    /// T = ½ρL²C_d0 (0.012 n)|0.012 n|, n in rad/s. Not saturated (the actuator saturates); negative
    /// thrust gives negative rpm. Non-finite input gives a non-finite output.
    pub fn thrust_to_rpm(&self, thrust_n: f64) -> f64 {
        let speed = (thrust_n.abs() / self.cd0_r2).sqrt() * thrust_n.signum();
        let speed = if thrust_n == 0.0 { 0.0 } else { speed };
        speed / self.eta_gain / RPM_TO_RAD_S
    }

    /// Inverse of [`Plant::thrust_to_rpm`].
    pub fn rpm_to_thrust(&self, n_rpm: f64) -> f64 {
        let a = self.eta_gain * n_rpm * RPM_TO_RAD_S;
        self.cd0_r2 * a * a.abs()
    }

    /// Straight-and-level trim speed u = 0.012·n [m/s] (no current), computed exactly as the plant
    /// evaluates η_p, so that η_p = 1 bit for bit at this speed.
    pub fn trim_speed_mps(&self, n_rpm: f64) -> f64 {
        self.eta_gain * (n_rpm * RPM_TO_RAD_S)
    }

    /// The straight-and-level trim state at `n_rpm`: u = 0.012·n, everything else zero but n.
    pub fn trim_state(&self, n_rpm: f64) -> PlantState {
        PlantState { u: self.trim_speed_mps(n_rpm), n_rpm, ..PlantState::default() }
    }

    /// The propeller force X_prop [N] acting at `s` (for propulsive energy ∫ X_prop·u dt): the thrust
    /// part ½ρL²C_d0 u_r²|η_p|η_p of the published law (the −1 part is the hull's resistance), with the
    /// u → 0 guard of the module doc. Equals [`Plant::rpm_to_thrust`] of the (saturated) shaft speed
    /// when there is no current.
    pub fn propeller_force_n(&self, s: &PlantState, current: &Current) -> f64 {
        let (uc, _, _) = if self.form == PlantForm::Physics {
            CurrentDir::new(current).body(true, s.phi.sin_cos(), s.theta.sin_cos(), s.psi.sin_cos())
        } else {
            current.body_components(s.psi)
        };
        let n = sat(s.n_rpm, self.limits.n_min_rpm, self.limits.n_max_rpm) * RPM_TO_RAD_S;
        let (thrust, _) = self.propeller(self.advance_u(s.u, s.u - uc), s.u - uc, n);
        thrust
    }

    /// Largest thrust demand [N] (2000 N in the paper's adaptation; the force at 1500 rpm, 197 N, with
    /// the MSS limits).
    pub fn max_thrust_n(&self) -> f64 {
        self.limits.thrust_max_n
    }

    /// Largest fin (rudder, stern plane) angle [rad] (the smaller of the two bounds; they are equal in
    /// both shipped limit sets).
    pub fn max_fin_rad(&self) -> f64 {
        self.limits.rudder_max_rad.min(self.limits.stern_plane_max_rad)
    }

    /// Kinetic energy ½ νᵀ M ν [J] of the earth-relative velocities (rigid body + added mass).
    pub fn kinetic_energy_j(&self, s: &PlantState) -> f64 {
        let nu = [s.u, s.v, s.w, s.p, s.q, s.r];
        let mut e = 0.0;
        for i in 0..6 {
            for j in 0..6 {
                e += nu[i] * self.m_mat[i][j] * nu[j];
            }
        }
        0.5 * e
    }

    /// Potential energy of the restoring forces relative to upright [J]:
    /// (z_G W − z_B B)(1 − cos φ cos θ) for W = B and centres on the z axis.
    pub fn restoring_energy_j(&self, s: &PlantState) -> f64 {
        (self.r_g[2] * self.weight_n - self.r_b[2] * self.buoyancy_n) * (1.0 - s.phi.cos() * s.theta.cos())
    }

    /// The surge speed in the propeller's advance ratio η_p = 0.012 n / u: through the water in the
    /// physics form (a propeller sees the water, not the ground), over ground as published (module
    /// doc, "Propeller law").
    #[inline]
    fn advance_u(&self, u: f64, ur: f64) -> f64 {
        if self.form == PlantForm::Physics { ur } else { u }
    }

    /// Thrust and wash correction ε for advance speed `u` ([`Plant::advance_u`]), relative surge `ur`, shaft speed
    /// `n_radps` (already saturated). Returns (thrust [N], ε).
    #[inline]
    fn propeller(&self, u: f64, ur: f64, n_radps: f64) -> (f64, f64) {
        if self.form == PlantForm::MssCompat {
            // the file's 1e-10 instead of the guard: u + 1e-10 in η and sgn(u), and in the divisor
            const EPS_PROP: f64 = 1e-10;
            let ue = u + EPS_PROP;
            let eta = self.eta_gain * n_radps / ue;
            let eta2 = eta.abs() * eta;
            let ct = self.ct_k * eta2;
            let den = 1.0 / self.inv_ct1_den + EPS_PROP;
            let eps = -1.0 + sgn0(n_radps) * sgn0(ue) * ((ct + 1.0).max(0.0).sqrt() - 1.0) / den;
            return (self.cd0_r2 * ur * ur * eta2, eps);
        }
        // The u → 0 guard (module doc): exact published law for |u| >= U_GUARD_MPS.
        let ug = if u.abs() >= U_GUARD_MPS { u } else { U_GUARD_MPS };
        let urg = ur + (ug - u);
        let eta = self.eta_gain * n_radps / ug;
        let eta2 = eta.abs() * eta;
        let thrust = self.cd0_r2 * urg * urg * eta2;
        let ct = self.ct_k * eta2;
        let sgn = sgn0(n_radps) * ug.signum();
        let eps = -1.0 + sgn * ((ct + 1.0).max(0.0).sqrt() - 1.0) * self.inv_ct1_den;
        (thrust, eps)
    }

    /// Strip sums (C_y, C_z, C_m, C_n) of the cross-flow drag (module doc, τ_cf = −ρ/2 · sums).
    /// Written as separate passes over small stack arrays so that the square roots and divisions
    /// vectorise; a station with U_i = 0 contributes exactly 0 (its numerator is 0; the divisor is
    /// bounded below by the smallest normal number, which no U_i > 0 reaches).
    #[inline]
    fn cross_flow_sums(&self, vr: f64, wr: f64, q: f64, r: f64) -> (f64, f64, f64, f64) {
        const STACK: usize = 12; // 11 stations in one chunk, an even lane count for 2-wide SIMD
        let xs = &self.strip_x_m[..];
        let (ky, kz) = (self.strip_cy, self.strip_cz);
        let (mut cy, mut cz, mut cm, mut cn) = (0.0, 0.0, 0.0, 0.0);
        for chunk in xs.chunks(STACK) {
            let n = chunk.len();
            let mut vl = [0.0; STACK];
            let mut wl = [0.0; STACK];
            let mut f = [0.0; STACK];
            for i in 0..n {
                vl[i] = vr + chunk[i] * r;
                wl[i] = wr - chunk[i] * q;
            }
            // the file adds 1e-6 to U_i (MssCompat); the plant bounds it below instead
            let u_eps = if self.form == PlantForm::MssCompat { 1e-6 } else { 0.0 };
            for i in 0..STACK {
                let (a, b) = (vl[i], wl[i]);
                f[i] = (ky * a * a + kz * b * b) / ((a * a + b * b).sqrt() + u_eps).max(f64::MIN_POSITIVE);
            }
            // pitch moment: −x_i dZ_i (r × F) has the local heave (w_r − x q) with a minus; the
            // published integral has (w_r + x q) (module doc)
            let physics = self.form == PlantForm::Physics;
            for i in 0..n {
                let x = chunk[i];
                cy += f[i] * vl[i];
                cz += f[i] * wl[i];
                cm += if physics { -f[i] * wl[i] * x } else { f[i] * (wr + x * q) * x };
                cn += f[i] * vl[i] * x;
            }
        }
        (cy, cz, cm, cn)
    }

    /// The 17 state derivatives (array form of [`Plant::derivatives`]).
    #[inline]
    pub fn xdot(&self, x: &[f64; 17], cmd: &ActuatorCmd, current: &Current) -> [f64; 17] {
        self.xdot_with(x, cmd, &CurrentDir::new(current))
    }

    #[inline]
    fn xdot_with(&self, x: &[f64; 17], cmd: &ActuatorCmd, current: &CurrentDir) -> [f64; 17] {
        let (u, v, w, p, q, r) = (x[0], x[1], x[2], x[3], x[4], x[5]);
        let (phi, theta, psi) = (x[9], x[10], x[11]);
        let lim = &self.limits;

        // Actuators: positions used by the forces are saturated; the lag chases the saturated command.
        let dr = sat(x[12], -lim.rudder_max_rad, lim.rudder_max_rad);
        let ds = sat(x[13], -lim.stern_plane_max_rad, lim.stern_plane_max_rad);
        let dbp = sat(x[14], -lim.bow_plane_max_rad, lim.bow_plane_max_rad);
        let dbs = sat(x[15], -lim.bow_plane_max_rad, lim.bow_plane_max_rad);
        let n_rpm = sat(x[16], lim.n_min_rpm, lim.n_max_rpm);
        let n = n_rpm * RPM_TO_RAD_S;
        let db = dbp + dbs;
        let inv_t = 1.0 / self.time_constant_s;
        let mss = self.form == PlantForm::MssCompat;
        let physics = self.form == PlantForm::Physics;
        // MssCompat: the lag runs from the saturated state to the unsaturated command (the file
        // saturates only the state); otherwise from the state to the saturated command
        let cmd_sat = |c: f64, lo: f64, hi: f64| if mss { if c.is_nan() { 0.0 } else { c } } else { sat(c, lo, hi) };
        let pos = |i: usize, saturated: f64| if mss { saturated } else { x[i] };
        let act = [
            (cmd_sat(cmd.delta_r_rad, -lim.rudder_max_rad, lim.rudder_max_rad) - pos(12, dr)) * inv_t,
            (cmd_sat(cmd.delta_s_rad, -lim.stern_plane_max_rad, lim.stern_plane_max_rad) - pos(13, ds)) * inv_t,
            (cmd_sat(cmd.delta_bp_rad, -lim.bow_plane_max_rad, lim.bow_plane_max_rad) - pos(14, dbp)) * inv_t,
            (cmd_sat(cmd.delta_bs_rad, -lim.bow_plane_max_rad, lim.bow_plane_max_rad) - pos(15, dbs)) * inv_t,
            (cmd_sat(cmd.n_rpm, lim.n_min_rpm, lim.n_max_rpm) - pos(16, n_rpm)) * inv_t,
        ];

        // Water-relative velocity (current constant in NED).
        let (sphi, cphi) = trig::sin_cos(phi);
        let (sth, cth) = trig::sin_cos(theta);
        let (spsi, cpsi) = trig::sin_cos(psi);
        let (uc, vc, wc) = current.body(physics, (sphi, cphi), (sth, cth), (spsi, cpsi));
        let (ur, vr, wr) = (u - uc, v - vc, w - wc);

        let d = &self.d;
        let m = self.mass_kg;
        let [xg, yg, zg] = self.r_g;
        let [ix, iy, iz, ixy, iyz, ixz] = self.inertia;
        let (pp, qq, rr) = (p * p, q * q, r * r);

        let (thrust, eps) = self.propeller(self.advance_u(u, ur), ur, n);
        let x_prop = thrust - self.cd0_r2 * ur * ur;

        // --- Cross-flow drag, strip theory (pitch-moment quirk (w_r + x q) kept, see module doc).
        let (cy, cz, cm, cn) = self.cross_flow_sums(vr, wr, q, r);
        let hr = self.half_rho;

        // --- Restoring forces −g(η) (Fossen ch. 4).
        let (w_, b_) = (self.weight_n, self.buoyancy_n);
        let [xb, yb, zb] = self.r_b;
        let wb = w_ - b_;
        let (mx, my, mz) = (xg * w_ - xb * b_, yg * w_ - yb * b_, zg * w_ - zb * b_);
        let g_x = -wb * sth;
        let g_y = wb * cth * sphi;
        let g_z = wb * cth * cphi;
        let g_k = my * cth * cphi - mz * cth * sphi;
        let g_m = -mz * sth - mx * cth * cphi;
        let g_n = mx * cth * sphi + my * sth;

        // --- Surge.
        let c = &d.x;
        let fx = c.vv * vr * vr
            + c.ww * wr * wr
            + c.vr * vr * r
            + c.wq * wr * q
            + c.vp * vr * p
            + c.qq * qq
            + c.rr * rr
            + c.pr * p * r
            + c.pp * pp
            + m * (vr * r - wr * q + xg * (qq + rr) - yg * p * q - zg * p * r)
            + ur * (c.rdr * r * dr + (c.qds * ds + c.qdb2 * db) * q)
            + c.vdr * ur * vr * dr
            + (c.wds * ds + c.wdb2 * db) * ur * wr
            + (c.dsds * ds * ds + c.drdr * dr * dr) * ur * ur
            + eps * (c.qdsn * ur * q * ds + c.wdsn * ur * wr * ds + c.dsdsn * ur * ur * ds * ds)
            + x_prop
            + g_x;

        // --- Sway.
        let c = &d.y;
        let fy = c.v * ur * vr
            + c.vw * vr * wr
            + c.p * ur * p
            + c.r * ur * r
            + c.vq * vr * q
            + c.wp * wr * p
            + c.wr * wr * r
            + c.pq * p * q
            + c.qr * q * r
            - m * (ur * r - wr * p + xg * p * q - yg * (pp + rr) + zg * q * r)
            + c.dr * ur * ur * dr
            - hr * cy
            + g_y;

        // --- Heave (Newton–Euler sign of the rigid-body group; see module doc on MSS 2024, whose
        // sign MssCompat reproduces).
        let m_heave = if mss { -m } else { m };
        let c = &d.z;
        let fz = c.w * ur * wr + c.vv * vr * vr + c.q * ur * q + c.vp * vr * p + c.vr * vr * r + c.pp * pp + c.pr * p * r + c.rr * rr
            - m_heave * (vr * p - ur * q + xg * p * r + yg * q * r - zg * (pp + qq))
            + ur * ur * (c.ds * ds + c.db2 * db)
            + eps * (c.qn * ur * q + c.wn * ur * wr + c.dsn * ur * ur * ds)
            - hr * cz
            + g_z;

        // --- Roll.
        let c = &d.k;
        let mk = c.v * ur * vr
            + c.vw * vr * wr
            + c.p * ur * p
            + c.r * ur * r
            + c.vq * vr * q
            + c.wp * wr * p
            + c.wr * wr * r
            + c.pq * p * q
            + c.qr * q * r
            + (iy - iz) * q * r
            + ixz * p * q
            - ixy * p * r
            - iyz * (rr - qq)
            - m * (yg * (vr * p - ur * q) - zg * (ur * r - wr * p))
            + eps * c.pn * ur * p
            + c.prop * ur * ur
            + c.db2 * ur * ur * db
            + g_k;

        // --- Pitch ((I_z − I_x) p r of Newton–Euler; MssCompat: the file's opposite sign).
        let izx = if mss { ix - iz } else { iz - ix };
        let c = &d.m;
        let mm = c.uw * ur * wr
            + c.vv * vr * vr
            + c.uq * ur * q
            + c.vp * vr * p
            + c.vr * vr * r
            + c.pp * pp
            + c.pr * p * r
            + c.rr * rr
            + izx * p * r
            + ixy * q * r
            - iyz * p * q
            - ixz * (pp - rr)
            + m * (xg * (vr * p - ur * q) - zg * (wr * q - vr * r))
            + eps * (c.qn * ur * q + c.wn * ur * wr + c.dsn * ur * ur * ds)
            + ur * ur * (c.ds * ds + c.db2 * db)
            - hr * cm
            + g_m;

        // --- Yaw.
        let c = &d.n;
        let mn = c.v * ur * vr
            + c.vw * vr * wr
            + c.p * ur * p
            + c.r * ur * r
            + c.vq * vr * q
            + c.wp * wr * p
            + c.wr * wr * r
            + c.pq * p * q
            + c.qr * q * r
            + (ix - iy) * p * q
            + ixy * (pp - qq)
            + iyz * p * r
            - ixz * q * r
            - m * (xg * (ur * r - wr * p) - yg * (wr * q - vr * r))
            + c.prop * ur * ur
            + c.dr * ur * ur * dr
            - hr * cn
            + g_n;

        let tau = [fx, fy, fz, mk, mm, mn];
        let mi = &self.m_inv;
        let mut nudot = [0.0; 6];
        for (i, row) in mi.iter().enumerate() {
            nudot[i] = row[0] * tau[0] + row[1] * tau[1] + row[2] * tau[2] + row[3] * tau[3] + row[4] * tau[4] + row[5] * tau[5];
        }
        // Current rotation: ν̇ = ν̇_c + ν̇_r. Physics: ν̇_c = −ω × ν_c (v_c^n constant); the
        // published form keeps the yaw part [r v_c, −r u_c, 0].
        nudot[0] += r * vc;
        nudot[1] -= r * uc;
        if physics {
            nudot[0] -= q * wc;
            nudot[1] += p * wc;
            nudot[2] += q * uc - p * vc;
        }

        // --- Kinematics η̇ = J(η) ν (ZYX Euler angles).
        let xdot = cpsi * cth * u + (cpsi * sth * sphi - spsi * cphi) * v + (spsi * sphi + cpsi * cphi * sth) * w;
        let ydot = spsi * cth * u + (cpsi * cphi + sphi * sth * spsi) * v + (sth * spsi * cphi - cpsi * sphi) * w;
        let zdot = -sth * u + cth * sphi * v + cth * cphi * w;
        let inv_cth = 1.0 / cth;
        let tth = sth * inv_cth;
        let phidot = p + sphi * tth * q + cphi * tth * r;
        let thetadot = cphi * q - sphi * r;
        let psidot = (sphi * q + cphi * r) * inv_cth;

        [
            nudot[0], nudot[1], nudot[2], nudot[3], nudot[4], nudot[5], xdot, ydot, zdot, phidot, thetadot, psidot, act[0], act[1], act[2],
            act[3], act[4],
        ]
    }
}

/// The current as NED components (V cos β, V sin β, w_c), so that the body components at heading ψ
/// are a rotation by ψ: u_c = V cos(β − ψ) = v_n cos ψ + v_e sin ψ, v_c = V sin(β − ψ).
struct CurrentDir {
    vn: f64,
    ve: f64,
    wc: f64,
}

impl CurrentDir {
    /// The current in body axes from the sin/cos of φ, θ, ψ: `full`, Rᵀ(φ, θ, ψ)·[v_n, v_e, w_c]
    /// (w_c down); else through yaw only, (V cos(β − ψ), V sin(β − ψ), w_c) (the published form).
    #[inline]
    fn body(&self, full: bool, (sphi, cphi): (f64, f64), (sth, cth): (f64, f64), (spsi, cpsi): (f64, f64)) -> (f64, f64, f64) {
        let (n, e, d) = (self.vn, self.ve, self.wc);
        if !full {
            return (n * cpsi + e * spsi, e * cpsi - n * spsi, d);
        }
        (
            cpsi * cth * n + spsi * cth * e - sth * d,
            (cpsi * sth * sphi - spsi * cphi) * n + (spsi * sth * sphi + cpsi * cphi) * e + cth * sphi * d,
            (cpsi * sth * cphi + spsi * sphi) * n + (spsi * sth * cphi - cpsi * sphi) * e + cth * cphi * d,
        )
    }

    #[inline]
    fn new(c: &Current) -> Self {
        if c.speed_mps == 0.0 {
            return CurrentDir { vn: 0.0, ve: 0.0, wc: c.vertical_mps };
        }
        let (sb, cb) = c.direction_rad.sin_cos();
        CurrentDir { vn: c.speed_mps * cb, ve: c.speed_mps * sb, wc: c.vertical_mps }
    }
}

/// Saturation; NaN maps to 0 clamped into [lo, hi] (neutral). Requires lo <= hi.
#[inline]
fn sat(x: f64, lo: f64, hi: f64) -> f64 {
    if x.is_nan() { 0.0f64.max(lo).min(hi) } else { x.max(lo).min(hi) }
}

/// Sign with sgn(0) = 0 (MATLAB's `sign`; Rust's `signum` gives ±1 at ±0).
#[inline]
fn sgn0(x: f64) -> f64 {
    if x > 0.0 {
        1.0
    } else if x < 0.0 {
        -1.0
    } else {
        0.0
    }
}

/// M = M_RB + M_A (Fossen's 6×6 form) from the mass, r_G, the inertia tensor about the origin and the
/// dimensional acceleration derivatives.
#[allow(clippy::needless_range_loop)] // index form mirrors the block matrix
fn mass_matrix(m: f64, rg: [f64; 3], i_o: &[[f64; 3]; 3], d: &Dimensional) -> [[f64; 6]; 6] {
    let [xg, yg, zg] = rg;
    let mut mm = [[0.0; 6]; 6];
    // M_RB
    for i in 0..3 {
        mm[i][i] = m;
    }
    // −m S(r_G) (top right) and m S(r_G) (bottom left), S(a) b = a × b.
    let s = [[0.0, -zg, yg], [zg, 0.0, -xg], [-yg, xg, 0.0]];
    for i in 0..3 {
        for j in 0..3 {
            mm[i][3 + j] = -m * s[i][j];
            mm[3 + i][j] = m * s[i][j];
            mm[3 + i][3 + j] = i_o[i][j];
        }
    }
    // M_A = −(dimensional acceleration derivatives).
    mm[0][0] -= d.x.udot;
    mm[1][1] -= d.y.vdot;
    mm[1][3] -= d.y.pdot;
    mm[1][5] -= d.y.rdot;
    mm[2][2] -= d.z.wdot;
    mm[2][4] -= d.z.qdot;
    mm[3][1] -= d.k.vdot;
    mm[3][3] -= d.k.pdot;
    mm[3][5] -= d.k.rdot;
    mm[4][2] -= d.m.wdot;
    mm[4][4] -= d.m.qdot;
    mm[5][1] -= d.n.vdot;
    mm[5][3] -= d.n.pdot;
    mm[5][5] -= d.n.rdot;
    mm
}

/// Gauss–Jordan inversion with partial pivoting; `None` if singular (relative pivot < 1e-12) or not
/// finite.
#[allow(clippy::neg_cmp_op_on_partial_ord)] // `!(pivot > tol)` also rejects NaN
fn invert6(a: &[[f64; 6]; 6]) -> Option<[[f64; 6]; 6]> {
    let mut m = *a;
    let mut inv = [[0.0; 6]; 6];
    for (i, row) in inv.iter_mut().enumerate() {
        row[i] = 1.0;
    }
    let scale = a.iter().flatten().fold(0.0f64, |s, x| s.max(x.abs()));
    if !(scale.is_finite() && scale > 0.0) {
        return None;
    }
    for col in 0..6 {
        let piv = (col..6).max_by(|&i, &j| m[i][col].abs().total_cmp(&m[j][col].abs()))?;
        if !(m[piv][col].abs() > 1e-12 * scale) {
            return None;
        }
        m.swap(col, piv);
        inv.swap(col, piv);
        let p = m[col][col];
        for j in 0..6 {
            m[col][j] /= p;
            inv[col][j] /= p;
        }
        for i in 0..6 {
            if i != col {
                let f = m[i][col];
                if f != 0.0 {
                    for j in 0..6 {
                        m[i][j] -= f * m[col][j];
                        inv[i][j] -= f * inv[col][j];
                    }
                }
            }
        }
    }
    inv.iter().flatten().all(|x| x.is_finite()).then_some(inv)
}
