//! Schema, loader and validation of the vehicle coefficient file (`params/vehicles/*.toml`).
//!
//! One reader for both programs: `auv-sitl`'s 6-DOF plant and `auvspeed`'s observer model read the same
//! file through [`VehicleFile::load`], so the two can never disagree on a coefficient.
//!
//! # Rules
//! * Every key is required; a missing key is [`VehicleFileError::Missing`] naming it (`hydro.x.udot`).
//! * A key the schema does not know is [`VehicleFileError::UnknownKey`] (catches typos such as `Xudot`).
//! * A value of the wrong TOML type is [`VehicleFileError::WrongType`]; integers are accepted as reals.
//! * TOML can write `nan` and `inf`: those are [`VehicleFileError::NonFinite`].
//! * Each number has a documented physical range; outside it is [`VehicleFileError::OutOfRange`] with the
//!   reason (a negative length, a dimensional figure pasted where a prime coefficient belongs, ...).
//! * Cross-key checks (inertia tensor positive definite, min < max) are
//!   [`VehicleFileError::Inconsistent`].
//! * The one exception to "every key is required": the `[dvl]` table ([`DvlTable`]) is optional, and
//!   so is each of its keys (absent: `auv-sitl`'s defaults, 5 Hz, 0.7–90 m, no dropouts). The
//!   instrument and its test scenario are not coefficients of the hull: a file without the table is
//!   the file it always was.
//!
//! # Units and naming
//! SI throughout, the unit in the key name (`length_m`, `weight_n`, `ix_kg_m2`), except fin limits,
//! which are written in degrees (`rudder_max_deg`) and exposed in radians by [`FinLimits`].
//! Hydrodynamic coefficients are nondimensional prime-system derivatives (Healey & Lienard 1993), one
//! table per axis (`[hydro.x]` … `[hydro.n]`); field `qds` of [`XCoeffs`] is X'_{qδs}, `udot` is
//! X'_{u̇}, a trailing `n` (`qdsn`) marks a term multiplied by the propeller wash correction ε, `ds` is the
//! stern plane, `dr` the rudder, `db2` the bow planes (applied to the sum of port and starboard).
//! Dimensional value: a force term is ½ρL²·X'·(product of two linear velocities), ½ρL³ with one angular
//! rate, ½ρL⁴ with two; moments take one more power of L.

use std::cell::RefCell;
use std::path::Path;

use toml::{Table, Value};

/// Why a vehicle file was rejected. Every variant but `Io`/`Syntax`/`InFile` names the dotted key.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum VehicleFileError {
    #[error("{path}: {reason}")]
    Io { path: String, reason: String },
    #[error("TOML syntax: {reason}")]
    Syntax { reason: String },
    #[error("missing key `{key}`")]
    Missing { key: String },
    #[error("key `{key}`: expected {expected}")]
    WrongType { key: String, expected: &'static str },
    #[error("key `{key}`: value {value} is not finite")]
    NonFinite { key: String, value: f64 },
    #[error("key `{key}`: value {value} out of range: {reason}")]
    OutOfRange { key: String, value: f64, reason: String },
    #[error("unknown key `{key}` (not in the vehicle-file schema)")]
    UnknownKey { key: String },
    #[error("key `{key}`: {reason}")]
    Inconsistent { key: String, reason: String },
    #[error("{path}: {source}")]
    InFile { path: String, source: Box<VehicleFileError> },
}

impl VehicleFileError {
    /// The dotted key the error is about, if any (looks through [`VehicleFileError::InFile`]).
    pub fn key(&self) -> Option<&str> {
        match self {
            Self::Missing { key }
            | Self::WrongType { key, .. }
            | Self::NonFinite { key, .. }
            | Self::OutOfRange { key, .. }
            | Self::UnknownKey { key }
            | Self::Inconsistent { key, .. } => Some(key),
            Self::InFile { source, .. } => source.key(),
            Self::Io { .. } | Self::Syntax { .. } => None,
        }
    }

    /// The error without its file wrapper.
    pub fn inner(&self) -> &VehicleFileError {
        match self {
            Self::InFile { source, .. } => source.inner(),
            other => other,
        }
    }
}

type Result<T> = std::result::Result<T, VehicleFileError>;

/// Range allowed for prime-system coefficients: the NPS AUV's largest is 0.3; beyond ±10 a dimensional
/// figure has almost certainly been pasted in place of a nondimensional one.
pub const MAX_ABS_PRIME_COEFF: f64 = 10.0;

/// Water and gravity.
#[derive(Debug, Clone, PartialEq)]
pub struct Environment {
    /// Water density ρ [kg/m³].
    pub rho_kg_m3: f64,
    /// Gravitational acceleration g [m/s²].
    pub g_m_s2: f64,
}

/// Main dimensions.
#[derive(Debug, Clone, PartialEq)]
pub struct Geometry {
    /// Overall length L [m], the prime-system reference length.
    pub length_m: f64,
}

/// Weight, buoyancy, inertia about the body origin, centres of gravity and buoyancy.
#[derive(Debug, Clone, PartialEq)]
pub struct MassProperties {
    /// Weight W [N].
    pub weight_n: f64,
    /// Buoyancy B [N].
    pub buoyancy_n: f64,
    /// Moments of inertia about the body origin [kg·m²].
    pub ix_kg_m2: f64,
    pub iy_kg_m2: f64,
    pub iz_kg_m2: f64,
    /// Products of inertia [kg·m²]; the tensor is [[Ix, −Ixy, −Ixz], [−Ixy, Iy, −Iyz], [−Ixz, −Iyz, Iz]].
    pub ixy_kg_m2: f64,
    pub iyz_kg_m2: f64,
    pub ixz_kg_m2: f64,
    /// Centre of gravity r_G in body axes [m].
    pub r_g_m: [f64; 3],
    /// Centre of buoyancy r_B in body axes [m].
    pub r_b_m: [f64; 3],
}

impl MassProperties {
    /// Mass m = W / g [kg].
    pub fn mass_kg(&self, env: &Environment) -> f64 {
        self.weight_n / env.g_m_s2
    }

    /// The 3×3 inertia tensor about the body origin [kg·m²] (Fossen's sign convention).
    pub fn inertia_tensor_kg_m2(&self) -> [[f64; 3]; 3] {
        [
            [self.ix_kg_m2, -self.ixy_kg_m2, -self.ixz_kg_m2],
            [-self.ixy_kg_m2, self.iy_kg_m2, -self.iyz_kg_m2],
            [-self.ixz_kg_m2, -self.iyz_kg_m2, self.iz_kg_m2],
        ]
    }
}

/// Strip-theory cross-flow drag.
#[derive(Debug, Clone, PartialEq)]
pub struct CrossFlow {
    /// Sway cross-flow drag coefficient (nondimensional).
    pub cdy: f64,
    /// Heave cross-flow drag coefficient (nondimensional).
    pub cdz: f64,
    /// Mean section height [m] (multiplies `cdy`).
    pub mean_height_m: f64,
    /// Mean section width [m] (multiplies `cdz`).
    pub mean_width_m: f64,
    /// Number of stations from −L/2 to +L/2, spacing L/(strips − 1).
    pub strips: usize,
}

/// Propeller law of Healey & Lienard (1993).
#[derive(Debug, Clone, PartialEq)]
pub struct Propulsion {
    /// Surge resistance coefficient C_d0 in X'_prop = C_d0(|η|η − 1) (nondimensional).
    pub cd0: f64,
    /// η = eta_gain · n / u with n in rad/s [m/s per rad/s]: the trim speed per shaft speed.
    pub eta_gain_m_per_rad: f64,
    /// Ct = ct_gain · L²·|η|η / 2 in the wash correction ε (nondimensional).
    pub ct_gain: f64,
}

/// Bounds of the propeller demand, as thrust or as shaft speed.
#[derive(Debug, Clone, PartialEq)]
pub enum ShaftLimit {
    /// Thrust demand bounds [N], mapped to shaft speed through the propeller law.
    Thrust { min_n: f64, max_n: f64 },
    /// Shaft speed bounds [rpm].
    ShaftSpeed { min_rpm: f64, max_rpm: f64 },
}

/// One set of actuator limits (fins symmetric about zero).
#[derive(Debug, Clone, PartialEq)]
pub struct FinLimits {
    /// |δr| bound [rad].
    pub rudder_max_rad: f64,
    /// |δs| bound [rad].
    pub stern_plane_max_rad: f64,
    /// |δbp|, |δbs| bound [rad] (0: bow planes held at 0).
    pub bow_plane_max_rad: f64,
    /// Propeller demand bounds.
    pub shaft: ShaftLimit,
}

/// First-order actuators and their two limit sets.
#[derive(Debug, Clone, PartialEq)]
pub struct Actuators {
    /// Time constant T of every actuator [s].
    pub time_constant_s: f64,
    /// The paper's adaptation: fins ±30°, thrust 0…2000 N, bow planes 0.
    pub paper: FinLimits,
    /// The published (MSS) limits: fins ±20°, |n| ≤ 1500 rpm.
    pub mss: FinLimits,
}

macro_rules! coeff_table {
    ($(#[$m:meta])* $name:ident { $($field:ident),* $(,)? }) => {
        $(#[$m])*
        #[derive(Debug, Clone, PartialEq)]
        pub struct $name { $(pub $field: f64,)* }
        impl $name {
            /// The key names of this table, in schema order.
            pub const KEYS: &'static [&'static str] = &[$(stringify!($field)),*];
            fn read(s: &Section<'_>) -> Result<Self> {
                Ok(Self { $($field: s.prime(stringify!($field))?,)* })
            }
            /// Every coefficient times `factor(key)`, called once per key in [`Self::KEYS`] order.
            pub fn scaled(&self, factor: &mut dyn FnMut(&'static str) -> f64) -> Self {
                Self { $($field: self.$field * factor(stringify!($field)),)* }
            }
        }
    };
}

coeff_table!(
    /// Surge-force prime coefficients X' (table `[hydro.x]`).
    XCoeffs { pp, qq, rr, pr, udot, wq, vp, vr, qds, qdb2, rdr, vv, ww, vdr, wds, wdb2, dsds, drdr, qdsn, wdsn, dsdsn }
);
coeff_table!(
    /// Sway-force prime coefficients Y' (table `[hydro.y]`).
    YCoeffs { pdot, rdot, pq, qr, vdot, p, r, vq, wp, wr, v, vw, dr }
);
coeff_table!(
    /// Heave-force prime coefficients Z' (table `[hydro.z]`).
    ZCoeffs { qdot, pp, pr, rr, wdot, q, vp, vr, w, vv, ds, db2, qn, wn, dsn }
);
coeff_table!(
    /// Roll-moment prime coefficients K' (table `[hydro.k]`).
    KCoeffs { pdot, rdot, pq, qr, vdot, p, r, vq, wp, wr, v, vw, db2, pn, prop }
);
coeff_table!(
    /// Pitch-moment prime coefficients M' (table `[hydro.m]`).
    MCoeffs { qdot, pp, pr, rr, wdot, uq, vp, vr, uw, vv, ds, db2, qn, wn, dsn }
);
coeff_table!(
    /// Yaw-moment prime coefficients N' (table `[hydro.n]`).
    NCoeffs { pdot, rdot, pq, qr, vdot, p, r, vq, wp, wr, v, vw, dr, prop }
);

/// All hydrodynamic derivatives, by axis.
#[derive(Debug, Clone, PartialEq)]
pub struct Hydro {
    pub x: XCoeffs,
    pub y: YCoeffs,
    pub z: ZCoeffs,
    pub k: KCoeffs,
    pub m: MCoeffs,
    pub n: NCoeffs,
}

impl Hydro {
    /// Every derivative times `factor(axis, key)`, axes in the order x, y, z, k, m, n and keys in
    /// schema order (a fixed order, so a seeded draw per call is reproducible).
    pub fn scaled(&self, factor: &mut dyn FnMut(&'static str, &'static str) -> f64) -> Hydro {
        Hydro {
            x: self.x.scaled(&mut |k| factor("x", k)),
            y: self.y.scaled(&mut |k| factor("y", k)),
            z: self.z.scaled(&mut |k| factor("z", k)),
            k: self.k.scaled(&mut |k| factor("k", k)),
            m: self.m.scaled(&mut |k| factor("m", k)),
            n: self.n.scaled(&mut |k| factor("n", k)),
        }
    }
}

/// The DVL (`[dvl]`, optional, every key optional; `auv-sitl`'s `sensors::dvl` says what they mean).
/// Validated here: rate in (0, 1000] Hz, ranges in [0, 655] m with min < max, dropout episodes
/// `[start_s, duration_s]` finite, start ≥ 0, duration > 0, in order and not overlapping. Whether
/// the rate is at most the control rate is checked by the simulation, which knows that rate.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct DvlTable {
    /// `rate_hz`: ping rate [Hz].
    pub rate_hz: Option<f64>,
    /// `min_range_m`, `max_range_m`: bottom-track altitude range [m].
    pub min_range_m: Option<f64>,
    pub max_range_m: Option<f64>,
    /// `dropouts = [[start_s, duration_s], ...]`: episodes of lost bottom lock [s].
    pub dropouts: Vec<(f64, f64)>,
    /// `dead_reckon_out_of_range`: out of range, the autopilot's velocity is dead-reckoned too.
    pub dead_reckon_out_of_range: Option<bool>,
    /// `water_track`: every ping also measures the velocity relative to the water.
    pub water_track: Option<bool>,
    /// `water_noise_mps`: the water track's noise, 1σ per axis [m/s], 0 … 1.
    pub water_noise_mps: Option<f64>,
}

/// A validated vehicle file.
#[derive(Debug, Clone, PartialEq)]
pub struct VehicleFile {
    pub name: String,
    pub environment: Environment,
    pub geometry: Geometry,
    pub mass: MassProperties,
    pub cross_flow: CrossFlow,
    pub propulsion: Propulsion,
    pub actuators: Actuators,
    pub hydro: Hydro,
    /// The optional `[dvl]` table.
    pub dvl: Option<DvlTable>,
}

/// The largest vehicle file read, 16 MiB (as `auv_mavlink::input::MAX_INPUT_BYTES`; the shipped one
/// is ~10 kB): `/dev/zero` or a huge file given by mistake is refused, not read until out of memory.
pub const MAX_FILE_BYTES: u64 = 16 << 20;

fn read_capped(path: &Path) -> std::io::Result<String> {
    use std::io::{Error, ErrorKind, Read};
    let mut buf = Vec::new();
    std::fs::File::open(path)?.take(MAX_FILE_BYTES + 1).read_to_end(&mut buf)?;
    if buf.len() as u64 > MAX_FILE_BYTES {
        return Err(Error::new(ErrorKind::FileTooLarge, format!("larger than {} MiB, the bound on an input file", MAX_FILE_BYTES >> 20)));
    }
    String::from_utf8(buf)
        .map_err(|e| Error::new(ErrorKind::InvalidData, format!("not UTF-8 text (byte {})", e.utf8_error().valid_up_to())))
}

impl VehicleFile {
    /// Reads and validates `path`. Errors carry the path ([`VehicleFileError::InFile`]) around the
    /// reason; [`VehicleFileError::key`] gives the key.
    pub fn load(path: &Path) -> Result<Self> {
        let text = read_capped(path).map_err(|e| VehicleFileError::Io { path: path.display().to_string(), reason: e.to_string() })?;
        Self::from_toml_str(&text).map_err(|e| VehicleFileError::InFile { path: path.display().to_string(), source: Box::new(e) })
    }

    /// Parses and validates TOML text.
    pub fn from_toml_str(text: &str) -> Result<Self> {
        let table: Table = text.parse::<Table>().map_err(|e| VehicleFileError::Syntax { reason: e.to_string().trim_end().to_string() })?;
        let root = Section::new(&table, "");
        let name = root.string("name")?;

        let env_s = root.section("environment")?;
        let environment = Environment {
            rho_kg_m3: env_s.num("rho_kg_m3", 900.0, 1100.0, "water density between 900 and 1100 kg/m³")?,
            g_m_s2: env_s.num("g_m_s2", 9.7, 9.9, "Earth gravity between 9.7 and 9.9 m/s²")?,
        };
        env_s.finish()?;

        let geo_s = root.section("geometry")?;
        let geometry = Geometry { length_m: geo_s.num_pos("length_m", 200.0)? };
        geo_s.finish()?;
        let l = geometry.length_m;

        let m_s = root.section("mass")?;
        let mass = MassProperties {
            weight_n: m_s.num_pos("weight_n", 1e9)?,
            buoyancy_n: m_s.num_pos("buoyancy_n", 1e9)?,
            ix_kg_m2: m_s.num_pos("ix_kg_m2", 1e12)?,
            iy_kg_m2: m_s.num_pos("iy_kg_m2", 1e12)?,
            iz_kg_m2: m_s.num_pos("iz_kg_m2", 1e12)?,
            ixy_kg_m2: m_s.num("ixy_kg_m2", -1e12, 1e12, "|Ixy| <= 1e12 kg·m²")?,
            iyz_kg_m2: m_s.num("iyz_kg_m2", -1e12, 1e12, "|Iyz| <= 1e12 kg·m²")?,
            ixz_kg_m2: m_s.num("ixz_kg_m2", -1e12, 1e12, "|Ixz| <= 1e12 kg·m²")?,
            r_g_m: m_s.vec3("r_g_m", l)?,
            r_b_m: m_s.vec3("r_b_m", l)?,
        };
        m_s.finish()?;
        check_positive_definite(&mass.inertia_tensor_kg_m2())?;

        let cf_s = root.section("cross_flow")?;
        let cross_flow = CrossFlow {
            cdy: cf_s.num("cdy", 0.0, 5.0, "a 2-D drag coefficient between 0 and 5")?,
            cdz: cf_s.num("cdz", 0.0, 5.0, "a 2-D drag coefficient between 0 and 5")?,
            mean_height_m: cf_s.num_pos("mean_height_m", l)?,
            mean_width_m: cf_s.num_pos("mean_width_m", l)?,
            strips: cf_s.count("strips", 2, 1000)?,
        };
        cf_s.finish()?;

        let p_s = root.section("propulsion")?;
        let propulsion = Propulsion {
            cd0: p_s.num_pos("cd0", 1.0)?,
            eta_gain_m_per_rad: p_s.num_pos("eta_gain_m_per_rad", 1.0)?,
            ct_gain: p_s.num("ct_gain", 0.0, 1.0, "a nondimensional thrust loading between 0 and 1")?,
        };
        p_s.finish()?;

        let a_s = root.section("actuators")?;
        let time_constant_s = a_s.num_pos("time_constant_s", 10.0)?;
        let paper = read_limits(&a_s.section("paper")?)?;
        let mss = read_limits(&a_s.section("mss")?)?;
        a_s.finish()?;
        let actuators = Actuators { time_constant_s, paper, mss };

        let h_s = root.section("hydro")?;
        let hydro = Hydro {
            x: read_coeffs(&h_s, "x", XCoeffs::read)?,
            y: read_coeffs(&h_s, "y", YCoeffs::read)?,
            z: read_coeffs(&h_s, "z", ZCoeffs::read)?,
            k: read_coeffs(&h_s, "k", KCoeffs::read)?,
            m: read_coeffs(&h_s, "m", MCoeffs::read)?,
            n: read_coeffs(&h_s, "n", NCoeffs::read)?,
        };
        h_s.finish()?;
        let dvl = if root.has("dvl") { Some(read_dvl(&root.section("dvl")?)?) } else { None };
        root.finish()?;

        Ok(VehicleFile { name, environment, geometry, mass, cross_flow, propulsion, actuators, hydro, dvl })
    }

    /// Mass m = W / g [kg].
    pub fn mass_kg(&self) -> f64 {
        self.mass.mass_kg(&self.environment)
    }
}

fn read_coeffs<T>(h: &Section<'_>, axis: &str, read: fn(&Section<'_>) -> Result<T>) -> Result<T> {
    let s = h.section(axis)?;
    let t = read(&s)?;
    s.finish()?;
    Ok(t)
}

fn read_limits(s: &Section<'_>) -> Result<FinLimits> {
    let deg = |k: &str| s.num(k, 0.0, 90.0, "a fin bound between 0 and 90 degrees").map(f64::to_radians);
    let rudder_max_rad = deg("rudder_max_deg")?;
    let stern_plane_max_rad = deg("stern_plane_max_deg")?;
    let bow_plane_max_rad = deg("bow_plane_max_deg")?;
    let has_thrust = s.has("thrust_min_n") || s.has("thrust_max_n");
    let has_rpm = s.has("shaft_speed_min_rpm") || s.has("shaft_speed_max_rpm");
    let shaft = match (has_thrust, has_rpm) {
        (true, false) => {
            let min_n = s.num("thrust_min_n", -1e7, 1e7, "|thrust| <= 1e7 N")?;
            let max_n = s.num("thrust_max_n", -1e7, 1e7, "|thrust| <= 1e7 N")?;
            if max_n <= min_n {
                return Err(VehicleFileError::Inconsistent {
                    key: s.key("thrust_max_n"),
                    reason: format!("thrust_max_n ({max_n}) must exceed thrust_min_n ({min_n})"),
                });
            }
            ShaftLimit::Thrust { min_n, max_n }
        }
        (false, true) => {
            let min_rpm = s.num("shaft_speed_min_rpm", -1e5, 1e5, "|shaft speed| <= 1e5 rpm")?;
            let max_rpm = s.num("shaft_speed_max_rpm", -1e5, 1e5, "|shaft speed| <= 1e5 rpm")?;
            if max_rpm <= min_rpm {
                return Err(VehicleFileError::Inconsistent {
                    key: s.key("shaft_speed_max_rpm"),
                    reason: format!("shaft_speed_max_rpm ({max_rpm}) must exceed shaft_speed_min_rpm ({min_rpm})"),
                });
            }
            ShaftLimit::ShaftSpeed { min_rpm, max_rpm }
        }
        (true, true) => {
            return Err(VehicleFileError::Inconsistent {
                key: s.key("thrust_max_n"),
                reason: "give either thrust_min_n/thrust_max_n or shaft_speed_min_rpm/shaft_speed_max_rpm, not both".into(),
            });
        }
        (false, false) => {
            return Err(VehicleFileError::Missing { key: s.key("thrust_max_n") });
        }
    };
    s.finish()?;
    Ok(FinLimits { rudder_max_rad, stern_plane_max_rad, bow_plane_max_rad, shaft })
}

fn read_dvl(s: &Section<'_>) -> Result<DvlTable> {
    let opt =
        |k: &str, lo: f64, hi: f64, why: &str| -> Result<Option<f64>> { if s.has(k) { s.num(k, lo, hi, why).map(Some) } else { Ok(None) } };
    let rate_hz = if s.has("rate_hz") { Some(s.num_pos("rate_hz", 1000.0)?) } else { None };
    let min_range_m = opt("min_range_m", 0.0, 655.0, "a DVL range between 0 and 655 m")?;
    let max_range_m = opt("max_range_m", 0.0, 655.0, "a DVL range between 0 and 655 m")?;
    let (lo, hi) = (min_range_m.unwrap_or(0.7), max_range_m.unwrap_or(90.0));
    if hi <= lo {
        return Err(VehicleFileError::Inconsistent {
            key: s.key("max_range_m"),
            reason: format!("max_range_m ({hi}) must exceed min_range_m ({lo}) (defaults 0.7 and 90 m)"),
        });
    }
    let mut dropouts = Vec::new();
    if s.has("dropouts") {
        let arr = match s.get("dropouts")? {
            Value::Array(a) => a,
            _ => return Err(VehicleFileError::WrongType { key: s.key("dropouts"), expected: "an array of [start_s, duration_s] pairs" }),
        };
        let mut end_prev = f64::NEG_INFINITY;
        for (i, ep) in arr.iter().enumerate() {
            let key = format!("{}[{i}]", s.key("dropouts"));
            let pair = match ep {
                Value::Array(p) if p.len() == 2 => p,
                _ => return Err(VehicleFileError::WrongType { key, expected: "a pair [start_s, duration_s]" }),
            };
            let start = s.value_f64(format!("{key}[0]"), &pair[0])?;
            let dur = s.value_f64(format!("{key}[1]"), &pair[1])?;
            if start < 0.0 {
                return Err(VehicleFileError::OutOfRange { key: format!("{key}[0]"), value: start, reason: "start_s must be >= 0".into() });
            }
            if dur <= 0.0 {
                return Err(VehicleFileError::OutOfRange { key: format!("{key}[1]"), value: dur, reason: "duration_s must be > 0".into() });
            }
            if start < end_prev {
                return Err(VehicleFileError::Inconsistent {
                    key,
                    reason: format!("starts at {start} s, before the previous episode ends ({end_prev} s): in order, not overlapping"),
                });
            }
            end_prev = start + dur;
            dropouts.push((start, dur));
        }
    }
    let flag = |k: &str| -> Result<Option<bool>> {
        if !s.has(k) {
            return Ok(None);
        }
        match s.get(k)? {
            Value::Boolean(b) => Ok(Some(*b)),
            _ => Err(VehicleFileError::WrongType { key: s.key(k), expected: "true or false" }),
        }
    };
    let dead_reckon_out_of_range = flag("dead_reckon_out_of_range")?;
    let water_track = flag("water_track")?;
    let water_noise_mps = opt("water_noise_mps", 0.0, 1.0, "a water-track noise between 0 and 1 m/s")?;
    s.finish()?;
    Ok(DvlTable { rate_hz, min_range_m, max_range_m, dropouts, dead_reckon_out_of_range, water_track, water_noise_mps })
}

/// Sylvester's criterion on the 3×3 inertia tensor.
fn check_positive_definite(i: &[[f64; 3]; 3]) -> Result<()> {
    let d1 = i[0][0];
    let d2 = i[0][0] * i[1][1] - i[0][1] * i[1][0];
    let d3 = i[0][0] * (i[1][1] * i[2][2] - i[1][2] * i[2][1]) - i[0][1] * (i[1][0] * i[2][2] - i[1][2] * i[2][0])
        + i[0][2] * (i[1][0] * i[2][1] - i[1][1] * i[2][0]);
    if d1 > 0.0 && d2 > 0.0 && d3 > 0.0 {
        Ok(())
    } else {
        Err(VehicleFileError::Inconsistent {
            key: "mass".into(),
            reason: "the inertia tensor (ix, iy, iz, ixy, iyz, ixz) is not positive definite".into(),
        })
    }
}

/// A table being read: remembers the keys taken so that `finish` can reject the others.
struct Section<'a> {
    table: &'a Table,
    path: String,
    taken: RefCell<Vec<String>>,
}

impl<'a> Section<'a> {
    fn new(table: &'a Table, path: &str) -> Self {
        Section { table, path: path.to_string(), taken: RefCell::new(Vec::new()) }
    }

    fn key(&self, k: &str) -> String {
        if self.path.is_empty() { k.to_string() } else { format!("{}.{}", self.path, k) }
    }

    fn has(&self, k: &str) -> bool {
        self.table.contains_key(k)
    }

    fn get(&self, k: &str) -> Result<&'a Value> {
        self.taken.borrow_mut().push(k.to_string());
        self.table.get(k).ok_or_else(|| VehicleFileError::Missing { key: self.key(k) })
    }

    fn section(&self, k: &str) -> Result<Section<'a>> {
        match self.get(k)? {
            Value::Table(t) => Ok(Section::new(t, &self.key(k))),
            _ => Err(VehicleFileError::WrongType { key: self.key(k), expected: "a table" }),
        }
    }

    fn string(&self, k: &str) -> Result<String> {
        match self.get(k)? {
            Value::String(s) => Ok(s.clone()),
            _ => Err(VehicleFileError::WrongType { key: self.key(k), expected: "a string" }),
        }
    }

    fn value_f64(&self, key: String, v: &Value) -> Result<f64> {
        let x = match v {
            Value::Float(x) => *x,
            Value::Integer(i) => *i as f64,
            _ => {
                return Err(VehicleFileError::WrongType { key, expected: "a number" });
            }
        };
        if !x.is_finite() {
            return Err(VehicleFileError::NonFinite { key, value: x });
        }
        Ok(x)
    }

    /// A finite number in [lo, hi].
    fn num(&self, k: &str, lo: f64, hi: f64, reason: &str) -> Result<f64> {
        let x = self.value_f64(self.key(k), self.get(k)?)?;
        if x < lo || x > hi {
            return Err(VehicleFileError::OutOfRange { key: self.key(k), value: x, reason: reason.to_string() });
        }
        Ok(x)
    }

    /// A finite number in (0, hi].
    fn num_pos(&self, k: &str, hi: f64) -> Result<f64> {
        let x = self.value_f64(self.key(k), self.get(k)?)?;
        if !(x > 0.0 && x <= hi) {
            return Err(VehicleFileError::OutOfRange { key: self.key(k), value: x, reason: format!("must be positive and at most {hi}") });
        }
        Ok(x)
    }

    /// A prime-system coefficient: finite, |x| ≤ [`MAX_ABS_PRIME_COEFF`].
    fn prime(&self, k: &str) -> Result<f64> {
        self.num(
            k,
            -MAX_ABS_PRIME_COEFF,
            MAX_ABS_PRIME_COEFF,
            "a nondimensional (prime-system) coefficient must be within ±10; is it dimensional?",
        )
    }

    /// An integer count in [lo, hi].
    fn count(&self, k: &str, lo: i64, hi: i64) -> Result<usize> {
        match self.get(k)? {
            Value::Integer(i) if (lo..=hi).contains(i) => Ok(*i as usize),
            Value::Integer(i) => Err(VehicleFileError::OutOfRange {
                key: self.key(k),
                value: *i as f64,
                reason: format!("an integer between {lo} and {hi}"),
            }),
            _ => Err(VehicleFileError::WrongType { key: self.key(k), expected: "an integer" }),
        }
    }

    /// Three finite numbers, each within ±`bound`.
    fn vec3(&self, k: &str, bound: f64) -> Result<[f64; 3]> {
        let arr = match self.get(k)? {
            Value::Array(a) if a.len() == 3 => a,
            _ => {
                return Err(VehicleFileError::WrongType { key: self.key(k), expected: "an array of 3 numbers" });
            }
        };
        let mut out = [0.0; 3];
        for (i, v) in arr.iter().enumerate() {
            let key = format!("{}[{i}]", self.key(k));
            let x = self.value_f64(key.clone(), v)?;
            if x.abs() > bound {
                return Err(VehicleFileError::OutOfRange {
                    key,
                    value: x,
                    reason: format!("a body-frame offset within the vehicle length ({bound} m)"),
                });
            }
            out[i] = x;
        }
        Ok(out)
    }

    /// Rejects keys that were never asked for.
    fn finish(&self) -> Result<()> {
        let taken = self.taken.borrow();
        for k in self.table.keys() {
            if !taken.iter().any(|t| t == k) {
                return Err(VehicleFileError::UnknownKey { key: self.key(k) });
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shipped_text() -> String {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../params/vehicles/nps_auv.toml");
        std::fs::read_to_string(path).expect("test fixture: params/vehicles/nps_auv.toml")
    }

    /// Replaces the first line starting with `prefix` inside table `[table]` by `replacement`.
    fn edit(text: &str, table: &str, prefix: &str, replacement: &str) -> String {
        let mut in_table = false;
        let mut done = false;
        let mut out = String::new();
        for line in text.lines() {
            let t = line.trim_start();
            if t.starts_with('[') {
                in_table = t.starts_with(&format!("[{table}]"));
            }
            if in_table && !done && t.starts_with(prefix) {
                out.push_str(replacement);
                done = true;
            } else {
                out.push_str(line);
            }
            out.push('\n');
        }
        assert!(done, "fixture edit: {table}.{prefix} not found");
        out
    }

    #[test]
    fn shipped_file_loads_with_the_published_figures() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../params/vehicles/nps_auv.toml");
        let v = VehicleFile::load(&path).unwrap();
        assert_eq!(v.geometry.length_m, 5.3);
        assert!((v.mass_kg() - 5443.4).abs() < 0.1);
        assert_eq!(v.mass.r_g_m, [0.0, 0.0, 0.061]);
        assert_eq!(v.hydro.y.dr, 2.7e-2);
        assert_eq!(v.hydro.n.dr, -1.3e-2);
        assert_eq!(v.hydro.m.ds, -4.1e-2);
        assert_eq!(v.hydro.x.udot, -7.6e-3);
        assert_eq!(v.cross_flow.strips, 11);
        assert_eq!(v.actuators.paper.shaft, ShaftLimit::Thrust { min_n: 0.0, max_n: 2000.0 });
        assert_eq!(v.actuators.mss.shaft, ShaftLimit::ShaftSpeed { min_rpm: -1500.0, max_rpm: 1500.0 });
        assert!((v.actuators.paper.rudder_max_rad - 30f64.to_radians()).abs() < 1e-15);
        assert_eq!(v.actuators.paper.bow_plane_max_rad, 0.0);
        assert!((v.actuators.mss.stern_plane_max_rad - 20f64.to_radians()).abs() < 1e-15);
    }

    #[test]
    fn missing_key_is_named() {
        let text = edit(&shipped_text(), "hydro.x", "udot", "");
        let e = VehicleFile::from_toml_str(&text).unwrap_err();
        assert_eq!(e, VehicleFileError::Missing { key: "hydro.x.udot".into() });
        assert!(e.to_string().contains("hydro.x.udot"), "{e}");

        let text = edit(&shipped_text(), "geometry", "length_m", "");
        let e = VehicleFile::from_toml_str(&text).unwrap_err();
        assert_eq!(e.key(), Some("geometry.length_m"));
    }

    #[test]
    fn nan_and_inf_are_rejected_naming_the_key() {
        let text = edit(&shipped_text(), "hydro.m", "uw ", "uw = nan");
        let e = VehicleFile::from_toml_str(&text).unwrap_err();
        assert!(matches!(&e, VehicleFileError::NonFinite { key, value } if key == "hydro.m.uw" && value.is_nan()), "{e}");

        let text = edit(&shipped_text(), "mass", "weight_n", "weight_n = inf");
        let e = VehicleFile::from_toml_str(&text).unwrap_err();
        assert!(matches!(&e, VehicleFileError::NonFinite { key, .. } if key == "mass.weight_n"), "{e}");
        assert!(e.to_string().contains("not finite"));
    }

    #[test]
    fn out_of_range_values_are_rejected_with_a_reason() {
        let cases = [
            ("geometry", "length_m", "length_m = -5.3", "geometry.length_m"),
            ("environment", "rho_kg_m3", "rho_kg_m3 = 1.025", "environment.rho_kg_m3"),
            ("hydro.z", "w ", "w = -300.0", "hydro.z.w"),
            ("actuators.paper", "rudder_max_deg", "rudder_max_deg = 120", "actuators.paper.rudder_max_deg"),
            ("actuators", "time_constant_s", "time_constant_s = 0", "actuators.time_constant_s"),
            ("cross_flow", "strips", "strips = 1", "cross_flow.strips"),
            ("mass", "r_g_m", "r_g_m = [0.0, 0.0, 61.0]", "mass.r_g_m[2]"),
        ];
        for (table, prefix, line, key) in cases {
            let text = edit(&shipped_text(), table, prefix, line);
            let e = VehicleFile::from_toml_str(&text).unwrap_err();
            assert!(matches!(&e, VehicleFileError::OutOfRange { key: k, .. } if k == key), "{line}: {e}");
            assert!(e.to_string().contains("out of range"), "{e}");
        }
    }

    #[test]
    fn unknown_wrong_type_and_inconsistent_keys() {
        let text = edit(&shipped_text(), "hydro.x", "udot", "udot = -7.6e-3\nXudot = -7.6e-3");
        let e = VehicleFile::from_toml_str(&text).unwrap_err();
        assert_eq!(e, VehicleFileError::UnknownKey { key: "hydro.x.Xudot".into() });

        let text = edit(&shipped_text(), "hydro.n", "dr ", "dr = \"-1.3e-2\"");
        let e = VehicleFile::from_toml_str(&text).unwrap_err();
        assert!(matches!(&e, VehicleFileError::WrongType { key, .. } if key == "hydro.n.dr"), "{e}");

        let text = edit(&shipped_text(), "actuators.paper", "thrust_max_n", "thrust_max_n = -1.0");
        let e = VehicleFile::from_toml_str(&text).unwrap_err();
        assert_eq!(e.key(), Some("actuators.paper.thrust_max_n"));

        let text = edit(&shipped_text(), "mass", "ixy_kg_m2", "ixy_kg_m2 = 1e6");
        let e = VehicleFile::from_toml_str(&text).unwrap_err();
        assert!(matches!(&e, VehicleFileError::Inconsistent { key, .. } if key == "mass"), "{e}");

        let e = VehicleFile::from_toml_str("name = [").unwrap_err();
        assert!(matches!(e, VehicleFileError::Syntax { .. }));
    }

    #[test]
    fn dvl_table_is_optional_and_validated() {
        assert_eq!(VehicleFile::from_toml_str(&shipped_text()).unwrap().dvl, None);
        let with = |t: &str| VehicleFile::from_toml_str(&format!("{}\n[dvl]\n{t}\n", shipped_text()));
        let v = with(
            "rate_hz = 2\ndropouts = [[300, 60], [900.5, 30]]\ndead_reckon_out_of_range = true\nwater_track = true\nwater_noise_mps = 0.03",
        )
        .unwrap();
        assert_eq!(
            v.dvl,
            Some(DvlTable {
                rate_hz: Some(2.0),
                min_range_m: None,
                max_range_m: None,
                dropouts: vec![(300.0, 60.0), (900.5, 30.0)],
                dead_reckon_out_of_range: Some(true),
                water_track: Some(true),
                water_noise_mps: Some(0.03),
            })
        );
        assert_eq!(with("").unwrap().dvl, Some(DvlTable::default()));
        let key = |t: &str| with(t).unwrap_err().key().map(str::to_string);
        assert_eq!(key("rate_hz = 0"), Some("dvl.rate_hz".into()));
        assert_eq!(key("min_range_m = 100"), Some("dvl.max_range_m".into()), "min above the default max");
        assert_eq!(key("max_range_m = -1"), Some("dvl.max_range_m".into()));
        assert_eq!(key("dropouts = [[300, 60], [320, 10]]"), Some("dvl.dropouts[1]".into()));
        assert_eq!(key("dropouts = [[-5, 60]]"), Some("dvl.dropouts[0][0]".into()));
        assert_eq!(key("dropouts = [[5, 0]]"), Some("dvl.dropouts[0][1]".into()));
        assert_eq!(key("dropouts = [[5, nan]]"), Some("dvl.dropouts[0][1]".into()));
        assert_eq!(key("dropouts = [[5]]"), Some("dvl.dropouts[0]".into()));
        assert_eq!(key("dropouts = 5"), Some("dvl.dropouts".into()));
        assert_eq!(key("dead_reckon_out_of_range = 1"), Some("dvl.dead_reckon_out_of_range".into()));
        assert_eq!(key("water_track = 1"), Some("dvl.water_track".into()));
        assert_eq!(key("water_noise_mps = 2"), Some("dvl.water_noise_mps".into()));
        assert_eq!(key("water_noise_mps = -0.01"), Some("dvl.water_noise_mps".into()));
        assert_eq!(key("rate = 5"), Some("dvl.rate".into()), "typos are unknown keys");
    }

    #[test]
    fn load_wraps_errors_with_the_path() {
        let e = VehicleFile::load(Path::new("/nonexistent/vehicle.toml")).unwrap_err();
        assert!(matches!(e, VehicleFileError::Io { .. }));
        let dir = std::env::temp_dir().join(format!("vehicle-file-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("bad.toml");
        std::fs::write(&p, edit(&shipped_text(), "hydro.k", "pn", "")).unwrap();
        let e = VehicleFile::load(&p).unwrap_err();
        assert_eq!(e.key(), Some("hydro.k.pn"));
        assert!(e.to_string().contains("bad.toml"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
