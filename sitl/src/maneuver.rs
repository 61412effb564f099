//! `auv-sitl maneuver turning-circle|zigzag`: the standard manoeuvres on the bare plant, with the
//! definitions of IMO MSC.137(76) (Standards for ship manoeuvrability, 2002) and its explanatory notes
//! MSC/Circ.1053:
//!
//! * **Turning circle** — from a straight approach at the chosen shaft speed, the rudder is put over
//!   (default: the limit set's maximum, IMO's "maximum rudder angle") and held.
//!   *Advance*: distance travelled along the original course from the rudder execute to the point where
//!   the heading has changed by 90°. *Transfer*: lateral distance at that point. *Tactical diameter*:
//!   lateral distance (perpendicular to the original course) when the heading has changed by 180°.
//!   *Steady diameter*, *steady speed*, *steady yaw rate*: over the second full turn (heading change
//!   360°…720°), when the turn has settled; the diameter from the extent of that circle, with 2U/|ψ̇| as
//!   a cross-check.
//! * **Zig-zag 10°/10°** — rudder to +δ (default 10°); when the heading has changed by ψ_s (default = δ)
//!   to that side, rudder to −δ; when it has changed by ψ_s to the other side, rudder to +δ again.
//!   *First overshoot*: the largest heading change beyond ψ_s after the first reversal; *second
//!   overshoot*: the same after the second reversal.
//!
//! Conventions: positive rudder turns the NPS AUV to **port** (heading decreases), so a zig-zag with
//! `--rudder-deg 10` starts to port; the reported figures are magnitudes, the report says which side.
//! Heading starts at 0° (north). With a current (`--current-mps`, towards `--current-dir-deg`), the
//! track figures are computed in the water-fixed frame (position minus current × time), as trials
//! correct for current; speeds are water-relative.
//!
//! Depth: the plant has no free surface and the turn couples into the vertical plane (the vehicle heels
//! and pitches), so by default the manoeuvre runner holds the approach depth with a simple stern-plane
//! law, `δs = k_θ (θ − θ_d) + k_q q`, `θ_d = k_z (z − z₀)` limited to ±20° (deeper → nose up), with
//! k_θ = 1, k_q = 1 s, k_z = 0.05 rad/m ([`DepthHold`]); `--no-depth-hold` keeps the stern planes at 0
//! instead (bare plant from neutral trim; the depth then drifts and the report shows by how much).
//! Bow planes are held at 0 throughout; the shaft speed command is constant.

use std::f64::consts::PI;
use std::fmt::Write as _;
use std::path::PathBuf;

use vehicle_file::{VehicleFile, VehicleFileError};

use crate::plant::{ActuatorCmd, Current, LimitSet, Plant, PlantError, PlantForm, PlantState};

/// Which manoeuvre.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ManeuverKind {
    /// IMO turning circle: advance, transfer, tactical and steady diameter, steady speed and yaw rate.
    TurningCircle,
    /// IMO 10°/10° zig-zag: first and second overshoot angles.
    Zigzag,
}

/// Standard manoeuvres (IMO MSC.137(76)) on the bare plant; prints labelled figures.
///
/// Positive rudder turns the NPS AUV to port. Depth is held by a stern-plane law unless
/// --no-depth-hold. With a current, track figures are in the water-fixed frame.
#[derive(Debug, Clone, clap::Args)]
pub struct ManeuverArgs {
    /// turning-circle or zigzag.
    #[arg(value_enum)]
    pub kind: ManeuverKind,
    /// Rudder angle [deg], positive = to port. Default: the limit set's maximum (turning circle),
    /// 10 (zig-zag).
    #[arg(long, allow_negative_numbers = true)]
    pub rudder_deg: Option<f64>,
    /// Approach shaft speed [rpm] (default 1500).
    #[arg(long, conflicts_with = "thrust_n")]
    pub rpm: Option<f64>,
    /// Approach thrust demand [N], mapped to shaft speed by the propeller law (instead of --rpm).
    #[arg(long)]
    pub thrust_n: Option<f64>,
    /// Zig-zag heading change that triggers each rudder reversal [deg] (default: = rudder angle).
    #[arg(long)]
    pub heading_deg: Option<f64>,
    /// Current speed [m/s] (constant in NED).
    #[arg(long, default_value_t = 0.0)]
    pub current_mps: f64,
    /// Direction the current flows towards [deg from north].
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub current_dir_deg: f64,
    /// Vehicle coefficient file.
    #[arg(long, value_name = "PATH", default_value = "params/vehicles/nps_auv.toml")]
    pub vehicle: PathBuf,
    /// Published MSS limits (fins ±20°, |n| <= 1500 rpm) instead of the paper's (±30°, 0…2000 N).
    #[arg(long)]
    pub mss_limits: bool,
    /// The plant's equations: `physics` (the default) or `published` (`auv-sitl --plant-form`).
    #[arg(long, value_enum, default_value_t = PlantForm::Physics)]
    pub plant_form: PlantForm,
    /// Keep the stern planes at 0 (bare plant) instead of the depth-keeping law.
    #[arg(long)]
    pub no_depth_hold: bool,
    /// Integration step [s] (RK4).
    #[arg(long, default_value_t = 0.01)]
    pub dt_s: f64,
}

#[derive(Debug, thiserror::Error)]
pub enum ManeuverError {
    #[error(transparent)]
    Vehicle(#[from] VehicleFileError),
    #[error(transparent)]
    Plant(#[from] PlantError),
    #[error("--{name}: {reason}")]
    InvalidArg { name: &'static str, reason: String },
    #[error("manoeuvre did not complete: {0}")]
    Incomplete(String),
}

/// The manoeuvre runner's depth-keeping stern-plane law (module doc).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DepthHold {
    /// Depth to hold z₀ [m].
    pub z_ref_m: f64,
    /// Pitch-error gain k_θ [rad/rad].
    pub k_theta: f64,
    /// Pitch-rate gain k_q [s].
    pub k_q_s: f64,
    /// Depth-error to pitch-demand gain k_z [rad/m].
    pub k_z_rad_per_m: f64,
    /// Pitch demand bound [rad].
    pub theta_max_rad: f64,
}

impl DepthHold {
    pub fn new(z_ref_m: f64) -> Self {
        DepthHold { z_ref_m, k_theta: 1.0, k_q_s: 1.0, k_z_rad_per_m: 0.05, theta_max_rad: 20f64.to_radians() }
    }

    /// Stern-plane demand [rad] (positive = nose down).
    pub fn stern_plane_rad(&self, s: &PlantState) -> f64 {
        let theta_d = (self.k_z_rad_per_m * (s.z - self.z_ref_m)).clamp(-self.theta_max_rad, self.theta_max_rad);
        self.k_theta * (s.theta - theta_d) + self.k_q_s * s.q
    }
}

/// Set-up shared by both manoeuvres.
#[derive(Debug, Clone, Copy)]
pub struct ManeuverSetup {
    pub rudder_rad: f64,
    pub n_rpm: f64,
    pub current: Current,
    pub depth_hold: Option<DepthHold>,
    pub dt_s: f64,
}

/// Approach depth [m] (any value: the plant has no free surface or bottom).
pub const APPROACH_DEPTH_M: f64 = 50.0;

/// Turning-circle figures (magnitudes; `to_port` says the side).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TurningCircleResult {
    pub approach_speed_mps: f64,
    pub advance_m: f64,
    pub transfer_m: f64,
    pub tactical_diameter_m: f64,
    pub steady_diameter_m: f64,
    /// 2·U_h/|ψ̇| over the second turn.
    pub steady_diameter_from_rate_m: f64,
    pub steady_speed_mps: f64,
    /// Mean ψ̇ over the second turn [rad/s] (negative: to port).
    pub steady_yaw_rate_radps: f64,
    pub steady_drift_angle_rad: f64,
    pub steady_heel_rad: f64,
    pub time_to_90_s: f64,
    pub time_to_180_s: f64,
    pub max_depth_excursion_m: f64,
    pub to_port: bool,
}

/// Zig-zag figures.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ZigzagResult {
    pub approach_speed_mps: f64,
    pub first_overshoot_rad: f64,
    pub second_overshoot_rad: f64,
    /// Time from the first execute to the first reversal [s].
    pub initial_turning_time_s: f64,
    /// Time from the first execute to the third reversal (one full period) [s].
    pub period_s: f64,
    pub max_depth_excursion_m: f64,
    pub first_to_port: bool,
}

/// Longest simulated time of a manoeuvre [s].
const T_MAX_S: f64 = 3000.0;

fn unwrap_to(prev: f64, psi: f64) -> f64 {
    let mut d = psi - prev;
    while d > PI {
        d -= 2.0 * PI;
    }
    while d < -PI {
        d += 2.0 * PI;
    }
    prev + d
}

struct Runner<'a> {
    plant: &'a Plant,
    setup: ManeuverSetup,
    s: PlantState,
    t: f64,
    x0: f64,
    y0: f64,
    psi0: f64,
    max_dz: f64,
}

impl<'a> Runner<'a> {
    /// Trim at the approach shaft speed, heading 0, at the approach depth; with a current, 120 s of
    /// straight running to settle before the execute.
    fn new(plant: &'a Plant, setup: ManeuverSetup) -> Self {
        let mut s = plant.trim_state(setup.n_rpm);
        s.z = APPROACH_DEPTH_M;
        let mut r = Runner { plant, setup, s, t: 0.0, x0: 0.0, y0: 0.0, psi0: 0.0, max_dz: 0.0 };
        if setup.current.speed_mps != 0.0 || setup.current.vertical_mps != 0.0 {
            let steps = (120.0 / setup.dt_s).round() as usize;
            for _ in 0..steps {
                r.step(0.0);
            }
        }
        r.t = 0.0;
        r.x0 = r.s.x;
        r.y0 = r.s.y;
        r.psi0 = r.s.psi;
        r.max_dz = 0.0;
        r
    }

    fn step(&mut self, rudder_rad: f64) {
        let ds = self.setup.depth_hold.map_or(0.0, |h| h.stern_plane_rad(&self.s));
        let cmd = ActuatorCmd { delta_r_rad: rudder_rad, delta_s_rad: ds, delta_bp_rad: 0.0, delta_bs_rad: 0.0, n_rpm: self.setup.n_rpm };
        self.plant.step_rk4(&mut self.s, &cmd, &self.setup.current, self.setup.dt_s);
        self.t += self.setup.dt_s;
        self.max_dz = self.max_dz.max((self.s.z - APPROACH_DEPTH_M).abs());
    }

    /// Position relative to the execute point in the water-fixed frame, in original-course axes
    /// (x' along the original course, y' to starboard of it).
    fn track(&self) -> (f64, f64) {
        let c = self.setup.current.ned_mps();
        let dx = self.s.x - self.x0 - c[0] * self.t;
        let dy = self.s.y - self.y0 - c[1] * self.t;
        let (sp, cp) = self.psi0.sin_cos();
        (cp * dx + sp * dy, -sp * dx + cp * dy)
    }

    fn water_speed(&self) -> (f64, f64, f64) {
        let (uc, vc, wc) = self.setup.current.body_components(self.s.psi);
        (self.s.u - uc, self.s.v - vc, self.s.w - wc)
    }

    fn check(&self) -> Result<(), ManeuverError> {
        if !self.s.to_array().iter().all(|x| x.is_finite()) {
            return Err(ManeuverError::Incomplete(format!("the state became non-finite at t = {:.2} s", self.t)));
        }
        if self.s.theta.abs() > 80f64.to_radians() {
            return Err(ManeuverError::Incomplete(format!("pitch exceeded 80° at t = {:.2} s", self.t)));
        }
        if self.t > T_MAX_S {
            return Err(ManeuverError::Incomplete(format!("not finished after {T_MAX_S} s of simulated time")));
        }
        Ok(())
    }
}

/// Runs the IMO turning circle (module doc).
pub fn turning_circle(plant: &Plant, setup: ManeuverSetup) -> Result<TurningCircleResult, ManeuverError> {
    let mut run = Runner::new(plant, setup);
    let approach_speed_mps = {
        let (ur, vr, wr) = run.water_speed();
        (ur * ur + vr * vr + wr * wr).sqrt()
    };
    let mut psi_u = run.s.psi;
    let mut prev = (0.0f64, 0.0f64, 0.0f64, 0.0f64); // (|Δψ|, t, x', y')
    let mut at90: Option<(f64, f64, f64)> = None;
    let mut at180: Option<(f64, f64)> = None;
    let (mut xmin, mut xmax, mut ymin, mut ymax) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    let (mut sum_u, mut sum_uh, mut sum_beta, mut sum_phi, mut n_steady) = (0.0, 0.0, 0.0, 0.0, 0usize);
    let mut t360: Option<f64> = None;
    let mut psi360 = 0.0;
    loop {
        run.step(setup.rudder_rad);
        run.check()?;
        psi_u = unwrap_to(psi_u, run.s.psi);
        let turned = (psi_u - run.psi0).abs();
        let (xp, yp) = run.track();
        let lerp = |target: f64, a: f64, b: f64| {
            let f = if turned > prev.0 { (target - prev.0) / (turned - prev.0) } else { 1.0 };
            a + f * (b - a)
        };
        let deg90 = PI / 2.0;
        if at90.is_none() && turned >= deg90 {
            at90 = Some((lerp(deg90, prev.1, run.t), lerp(deg90, prev.2, xp), lerp(deg90, prev.3, yp)));
        }
        if at180.is_none() && turned >= PI {
            at180 = Some((lerp(PI, prev.1, run.t), lerp(PI, prev.3, yp)));
        }
        if turned >= 2.0 * PI {
            if t360.is_none() {
                t360 = Some(run.t);
                psi360 = psi_u;
            }
            xmin = xmin.min(xp);
            xmax = xmax.max(xp);
            ymin = ymin.min(yp);
            ymax = ymax.max(yp);
            let (ur, vr, wr) = run.water_speed();
            sum_u += (ur * ur + vr * vr + wr * wr).sqrt();
            sum_uh += (ur * ur + vr * vr).sqrt();
            sum_beta += vr.atan2(ur);
            sum_phi += run.s.phi;
            n_steady += 1;
        }
        if turned >= 4.0 * PI {
            break;
        }
        prev = (turned, run.t, xp, yp);
    }
    let (t90, adv, tr) = at90.ok_or_else(|| ManeuverError::Incomplete("no 90° heading change".into()))?;
    let (t180, tac) = at180.ok_or_else(|| ManeuverError::Incomplete("no 180° heading change".into()))?;
    let t360 = t360.ok_or_else(|| ManeuverError::Incomplete("no 360° heading change".into()))?;
    let n = n_steady.max(1) as f64;
    let yaw_rate = (psi_u - psi360) / (run.t - t360);
    let uh = sum_uh / n;
    Ok(TurningCircleResult {
        approach_speed_mps,
        advance_m: adv,
        transfer_m: tr.abs(),
        tactical_diameter_m: tac.abs(),
        steady_diameter_m: 0.5 * ((xmax - xmin) + (ymax - ymin)),
        steady_diameter_from_rate_m: 2.0 * uh / yaw_rate.abs(),
        steady_speed_mps: sum_u / n,
        steady_yaw_rate_radps: yaw_rate,
        steady_drift_angle_rad: sum_beta / n,
        steady_heel_rad: sum_phi / n,
        time_to_90_s: t90,
        time_to_180_s: t180,
        max_depth_excursion_m: run.max_dz,
        to_port: psi_u < run.psi0,
    })
}

/// Runs the zig-zag with reversal trigger `heading_rad` (module doc).
pub fn zigzag(plant: &Plant, setup: ManeuverSetup, heading_rad: f64) -> Result<ZigzagResult, ManeuverError> {
    let mut run = Runner::new(plant, setup);
    let approach_speed_mps = {
        let (ur, vr, wr) = run.water_speed();
        (ur * ur + vr * vr + wr * wr).sqrt()
    };
    let mut psi_u = run.s.psi;
    // side: +1 if the first rudder (+δ) turns to starboard (heading increasing), −1 to port. Found from
    // the first measurable heading change.
    let mut side = 0.0f64;
    let mut rudder = setup.rudder_rad;
    let mut reversals = 0usize;
    let mut t_rev = [0.0f64; 3];
    let mut peak = [0.0f64; 2];
    loop {
        run.step(rudder);
        run.check()?;
        psi_u = unwrap_to(psi_u, run.s.psi);
        let dpsi = psi_u - run.psi0;
        if side == 0.0 {
            if dpsi.abs() > 1e-3 {
                side = dpsi.signum();
            } else {
                continue;
            }
        }
        let h = side * dpsi; // heading change towards the first turn's side
        match reversals {
            0 if h >= heading_rad => {
                rudder = -setup.rudder_rad;
                t_rev[0] = run.t;
                reversals = 1;
            }
            1 => {
                peak[0] = peak[0].max(h - heading_rad);
                if h <= -heading_rad {
                    rudder = setup.rudder_rad;
                    t_rev[1] = run.t;
                    reversals = 2;
                }
            }
            2 => {
                peak[1] = peak[1].max(-h - heading_rad);
                if h >= heading_rad {
                    t_rev[2] = run.t;
                    break;
                }
            }
            _ => {}
        }
    }
    Ok(ZigzagResult {
        approach_speed_mps,
        first_overshoot_rad: peak[0],
        second_overshoot_rad: peak[1],
        initial_turning_time_s: t_rev[0],
        period_s: t_rev[2],
        max_depth_excursion_m: run.max_dz,
        first_to_port: side < 0.0,
    })
}

fn invalid(name: &'static str, reason: impl Into<String>) -> ManeuverError {
    ManeuverError::InvalidArg { name, reason: reason.into() }
}

fn finite(name: &'static str, x: f64) -> Result<f64, ManeuverError> {
    if x.is_finite() { Ok(x) } else { Err(invalid(name, format!("{x} is not finite"))) }
}

/// Runs `auv-sitl maneuver …` and returns the labelled report.
pub fn run_maneuver(args: &ManeuverArgs) -> Result<String, ManeuverError> {
    let vehicle = VehicleFile::load(&args.vehicle)?;
    let set = if args.mss_limits { LimitSet::Mss } else { LimitSet::Paper };
    let plant = Plant::with_limits(&vehicle, set)?.with_form(args.plant_form);
    let lim = *plant.limits();

    let max_deg = lim.rudder_max_rad.to_degrees();
    let rudder_deg = match (args.rudder_deg, args.kind) {
        (Some(d), _) => finite("rudder-deg", d)?,
        (None, ManeuverKind::TurningCircle) => max_deg,
        (None, ManeuverKind::Zigzag) => 10.0,
    };
    if rudder_deg == 0.0 || rudder_deg.abs() > max_deg + 1e-9 {
        return Err(invalid("rudder-deg", format!("{rudder_deg}° must be non-zero and within ±{max_deg:.1}° (limit set)")));
    }
    let n_rpm = match (args.rpm, args.thrust_n) {
        (Some(_), Some(_)) => return Err(invalid("rpm", "give --rpm or --thrust-n, not both")),
        (Some(n), None) => finite("rpm", n)?,
        (None, Some(t)) => {
            let t = finite("thrust-n", t)?;
            if !(t > 0.0 && t <= lim.thrust_max_n + 1e-9) {
                return Err(invalid("thrust-n", format!("{t} N must be in (0, {:.1}] N", lim.thrust_max_n)));
            }
            plant.thrust_to_rpm(t).min(lim.n_max_rpm)
        }
        (None, None) => 1500.0,
    };
    if !(n_rpm > 0.0 && n_rpm <= lim.n_max_rpm + 1e-9) {
        return Err(invalid("rpm", format!("{n_rpm} rpm must be in (0, {:.1}] rpm", lim.n_max_rpm)));
    }
    let current_mps = finite("current-mps", args.current_mps)?;
    if current_mps < 0.0 {
        return Err(invalid("current-mps", "must not be negative (use --current-dir-deg)"));
    }
    let current_dir_deg = finite("current-dir-deg", args.current_dir_deg)?;
    let dt_s = finite("dt-s", args.dt_s)?;
    if !(dt_s > 0.0 && dt_s <= 0.1) {
        return Err(invalid("dt-s", format!("{dt_s} s must be in (0, 0.1]")));
    }
    let depth_hold = (!args.no_depth_hold).then(|| DepthHold::new(APPROACH_DEPTH_M));
    let setup = ManeuverSetup {
        rudder_rad: rudder_deg.to_radians(),
        n_rpm,
        current: Current { speed_mps: current_mps, direction_rad: current_dir_deg.to_radians(), vertical_mps: 0.0 },
        depth_hold,
        dt_s,
    };

    let mut o = String::new();
    let title = match args.kind {
        ManeuverKind::TurningCircle => "turning circle",
        ManeuverKind::Zigzag => "zig-zag",
    };
    let _ = writeln!(o, "{} {title} (IMO MSC.137(76) definitions)", vehicle.name);
    let _ = writeln!(o, "vehicle file: {}", args.vehicle.display());
    let _ = writeln!(
        o,
        "limits: {} (rudder/stern ±{:.1}°, bow planes ±{:.1}°, shaft {:.0}…{:.0} rpm = {:.1}…{:.1} N)",
        match set {
            LimitSet::Paper => "paper",
            LimitSet::Mss => "MSS",
        },
        max_deg,
        lim.bow_plane_max_rad.to_degrees(),
        lim.n_min_rpm,
        lim.n_max_rpm,
        lim.thrust_min_n,
        lim.thrust_max_n
    );
    let _ = writeln!(
        o,
        "approach: {n_rpm:.1} rpm ({:.1} N), trim speed {:.3} m/s, heading 0°, depth {APPROACH_DEPTH_M} m",
        plant.rpm_to_thrust(n_rpm),
        plant.trim_speed_mps(n_rpm)
    );
    let _ = writeln!(
        o,
        "current: {current_mps:.2} m/s towards {current_dir_deg:.1}°{}",
        if current_mps > 0.0 { " (track figures in the water-fixed frame)" } else { "" }
    );
    match depth_hold {
        Some(h) => {
            let _ = writeln!(
                o,
                "depth keeping: stern planes δs = {}(θ − θd) + {} s·q, θd = {} rad/m·(z − {} m), |θd| ≤ {:.0}°",
                h.k_theta,
                h.k_q_s,
                h.k_z_rad_per_m,
                h.z_ref_m,
                h.theta_max_rad.to_degrees()
            );
        }
        None => {
            let _ = writeln!(o, "depth keeping: none (stern planes at 0, neutral trim)");
        }
    }
    match args.kind {
        ManeuverKind::TurningCircle => {
            let r = turning_circle(&plant, setup)?;
            let side = if r.to_port { "port" } else { "starboard" };
            let _ = writeln!(o, "rudder: {rudder_deg:+.1}° (turns to {side})");
            let _ = writeln!(o, "approach speed: {:.3} m/s", r.approach_speed_mps);
            let _ = writeln!(o, "advance: {:.1} m", r.advance_m);
            let _ = writeln!(o, "transfer: {:.1} m", r.transfer_m);
            let _ = writeln!(o, "tactical diameter: {:.1} m", r.tactical_diameter_m);
            let _ = writeln!(o, "steady diameter: {:.1} m", r.steady_diameter_m);
            let _ = writeln!(o, "steady diameter (2U/|r|): {:.1} m", r.steady_diameter_from_rate_m);
            let _ = writeln!(o, "steady speed: {:.3} m/s", r.steady_speed_mps);
            let _ = writeln!(o, "steady yaw rate: {:.3} deg/s", r.steady_yaw_rate_radps.to_degrees());
            let _ = writeln!(o, "steady drift angle: {:.1} deg", r.steady_drift_angle_rad.to_degrees());
            let _ = writeln!(o, "steady heel: {:.1} deg", r.steady_heel_rad.to_degrees());
            let _ = writeln!(o, "time to 90 deg: {:.1} s", r.time_to_90_s);
            let _ = writeln!(o, "time to 180 deg: {:.1} s", r.time_to_180_s);
            let _ = writeln!(o, "advance/L: {:.2}", r.advance_m / vehicle.geometry.length_m);
            let _ = writeln!(o, "tactical diameter/L: {:.2}", r.tactical_diameter_m / vehicle.geometry.length_m);
            let _ = writeln!(o, "max depth excursion: {:.2} m", r.max_depth_excursion_m);
        }
        ManeuverKind::Zigzag => {
            let heading_deg = match args.heading_deg {
                Some(h) => finite("heading-deg", h)?,
                None => rudder_deg.abs(),
            };
            if !(heading_deg > 0.0 && heading_deg <= 90.0) {
                return Err(invalid("heading-deg", format!("{heading_deg}° must be in (0, 90]")));
            }
            let r = zigzag(&plant, setup, heading_deg.to_radians())?;
            let side = if r.first_to_port { "port" } else { "starboard" };
            let _ = writeln!(o, "zig-zag: {:.0}°/{:.0}°, first execute {rudder_deg:+.1}° (to {side})", rudder_deg.abs(), heading_deg);
            let _ = writeln!(o, "approach speed: {:.3} m/s", r.approach_speed_mps);
            let _ = writeln!(o, "first overshoot: {:.2} deg", r.first_overshoot_rad.to_degrees());
            let _ = writeln!(o, "second overshoot: {:.2} deg", r.second_overshoot_rad.to_degrees());
            let _ = writeln!(o, "initial turning time: {:.1} s", r.initial_turning_time_s);
            let _ = writeln!(o, "period (execute to third reversal): {:.1} s", r.period_s);
            let _ = writeln!(o, "max depth excursion: {:.2} m", r.max_depth_excursion_m);
        }
    }
    Ok(o)
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(clap::Parser)]
    struct Cli {
        #[command(flatten)]
        m: ManeuverArgs,
    }

    fn parse(args: &[&str]) -> ManeuverArgs {
        let vehicle = concat!(env!("CARGO_MANIFEST_DIR"), "/../params/vehicles/nps_auv.toml");
        let mut v = vec!["maneuver"];
        v.extend_from_slice(args);
        v.extend_from_slice(&["--vehicle", vehicle]);
        Cli::try_parse_from(v).unwrap().m
    }

    fn figure(report: &str, label: &str) -> f64 {
        let line = report.lines().find(|l| l.starts_with(label)).unwrap_or_else(|| panic!("{label} in\n{report}"));
        line[label.len()..].trim_start_matches(':').split_whitespace().next().unwrap().parse().unwrap()
    }

    #[test]
    fn turning_circle_reports_the_imo_figures() {
        let rep = run_maneuver(&parse(&["turning-circle", "--rpm", "1500", "--rudder-deg", "20", "--mss-limits"])).unwrap();
        eprintln!("{rep}");
        assert!(rep.contains("turns to port"), "{rep}");
        let d = figure(&rep, "steady diameter");
        let d2 = figure(&rep, "steady diameter (2U/|r|)");
        let tac = figure(&rep, "tactical diameter");
        let adv = figure(&rep, "advance");
        let u = figure(&rep, "steady speed");
        let r = figure(&rep, "steady yaw rate");
        assert!(d > 5.0 && d < 200.0, "{d}");
        assert!((d - d2).abs() < 0.05 * d, "{d} vs {d2}");
        assert!(tac > 0.8 * d && adv > 0.0, "{tac} {adv}");
        assert!(u > 0.5 && u < 1.885, "speed drops in the turn: {u}");
        assert!(r < 0.0, "to port: {r}");
        assert!(figure(&rep, "max depth excursion") < 2.0, "{rep}");
    }

    #[test]
    fn zigzag_reports_overshoots() {
        let rep = run_maneuver(&parse(&["zigzag"])).unwrap();
        eprintln!("{rep}");
        let o1 = figure(&rep, "first overshoot");
        let o2 = figure(&rep, "second overshoot");
        assert!(o1 > 0.0 && o1 < 20.0 && o2 > 0.0 && o2 < 25.0, "{o1} {o2}");
        assert!(rep.contains("(to port)"), "{rep}");
    }

    #[test]
    fn current_and_thrust_options_run() {
        let rep = run_maneuver(&parse(&["turning-circle", "--thrust-n", "250", "--current-mps", "0.25"])).unwrap();
        assert!(rep.contains("water-fixed frame"));
        assert!(figure(&rep, "steady diameter") > 0.0);
    }

    #[test]
    fn bad_arguments_are_typed_errors() {
        let e = run_maneuver(&parse(&["turning-circle", "--rudder-deg", "35"])).unwrap_err();
        assert!(matches!(e, ManeuverError::InvalidArg { name: "rudder-deg", .. }), "{e}");
        let e = run_maneuver(&parse(&["zigzag", "--rpm", "1e6"])).unwrap_err();
        assert!(matches!(e, ManeuverError::InvalidArg { name: "rpm", .. }), "{e}");
        let mut a = parse(&["zigzag"]);
        a.vehicle = PathBuf::from("/nonexistent.toml");
        assert!(matches!(run_maneuver(&a).unwrap_err(), ManeuverError::Vehicle(_)));
        let vehicle = concat!(env!("CARGO_MANIFEST_DIR"), "/../params/vehicles/nps_auv.toml");
        assert!(Cli::try_parse_from(["m", "zigzag", "--rpm", "1", "--thrust-n", "2", "--vehicle", vehicle]).is_err());
    }
}
