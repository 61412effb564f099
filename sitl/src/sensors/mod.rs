//! What the vehicle can measure: IMU attitude and rates (an AHRS), DVL velocity over ground rotated
//! to NED, pressure depth, dead-reckoned position, and actuator feedback — each with seeded Gaussian
//! white noise and a constant turn-on bias.
//!
//! Noise model: every channel is `truth + bias + N(0, σ²)`; the bias is drawn once, when the sensors
//! are built, from N(0, σ_bias²) (a turn-on bias: the residual after calibration, constant over a
//! mission of an hour or two). All draws come from one `ChaCha8Rng` seeded with `SimConfig.seed`, in a
//! fixed order and a fixed number per call, so the same seed gives bit-identical measurements (ChaCha
//! is portable and specified, unlike `StdRng`). With `truth` set, no draw is made and every channel is
//! the plant's value (dead reckoning then reports the true position).
//!
//! Default figures ([`SensorNoise::default`]), 1σ, and where they come from:
//! - **AHRS attitude** (a tactical MEMS/FOG-aided AHRS of the Xsens MTi-G / iXblue Octans class):
//!   roll/pitch noise 0.03°, bias 0.1° (static accuracy 0.1–0.2° for MEMS, 0.01° for FOG);
//!   heading noise 0.05°, bias 0.3° (a gyro-compassing FOG gets 0.1° sec(lat), a magnetic MEMS 0.5–1°).
//! - **Gyro rates**: noise 0.02 °/s per sample (an angle random walk of ≈ 0.2 °/√h sampled at 50 Hz:
//!   0.2/60·√50 ≈ 0.024 °/s), bias 0.005 °/s (≈ 18 °/h, tactical MEMS in-run bias).
//! - **DVL** (600 kHz, Teledyne RDI Workhorse Navigator class, bottom lock 0.7–90 m: Table 1 flies
//!   30 m above a 200 m floor): per-axis single-ping noise 0.01 m/s at ~2 m/s, scale-factor bias 0.2 %
//!   (the long-term accuracy figure ±0.2 % ±1 mm/s) and offset bias 1 mm/s. The body-frame measurement
//!   is rotated to NED with the *measured* attitude, as a DVL-aided INS does, so heading bias shows as
//!   dead-reckoning drift (≈ 0.5 % of distance for 0.3°).
//! - **Pressure depth** (piezo-resistive 0.01 %-FS class, e.g. Keller 33X / Paroscientific on a 300 m
//!   range): noise 0.02 m, bias 0.05 m. Pressure is derived from the measured depth:
//!   p = 1013.25 hPa + ρ g z / 100 with ρ = 1025 kg/m³ and g = 9.80665 m/s².
//! - **Dead reckoning**: trapezoidal integration of the measured NED velocity from the true start
//!   position (a surface GPS fix); no bias of its own (its error is the integral of the DVL's and the
//!   heading's).
//! - **Actuator feedback** (fin potentiometers/encoders, shaft tachometer): fins noise 0.1°, bias 0.1°;
//!   shaft noise 1 rpm, no bias.
//!
//! The DVL as an instrument (its ping rate, bottom lock by altitude and in dropout episodes, the
//! pings' body-frame velocity, and the IMU dead reckoning of the velocity while the lock is lost) is
//! [`dvl`]; its draws come from ChaCha8 streams of their own, so the draws above are unchanged by it.
//!
//! While it coasts, the dead reckoning can be aided by an external velocity (the companion's, issue
//! 21 part 4): [`Sensors::aid_velocity`], checked and fused as [`aiding`] says.
//!
//! Not modelled: outliers, sensor latency and sound-speed errors of the DVL; water-track mode.

pub mod aiding;
pub mod dvl;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::plant::PlantState;

/// One set of sensor outputs at `time_us` of simulated time.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Measurements {
    pub time_us: u64,
    /// IMU attitude [rad].
    pub roll_rad: f64,
    pub pitch_rad: f64,
    pub yaw_rad: f64,
    /// IMU body rates [rad/s].
    pub roll_rate_radps: f64,
    pub pitch_rate_radps: f64,
    pub yaw_rate_radps: f64,
    /// DVL velocity over ground, rotated to NED [m/s] (what LOCAL_POSITION_NED vx/vy/vz carry).
    pub vel_north_mps: f64,
    pub vel_east_mps: f64,
    pub vel_down_mps: f64,
    /// Dead-reckoned north/east [m]; depth from pressure [m].
    pub north_m: f64,
    pub east_m: f64,
    pub depth_m: f64,
    /// Absolute pressure at depth [hPa] (SCALED_PRESSURE).
    pub pressure_hpa: f64,
    /// Actuator feedback [rad] and shaft speed [rpm] (SERVO_OUTPUT_RAW).
    pub rudder_rad: f64,
    pub stern_plane_rad: f64,
    pub shaft_rpm: f64,
}

/// Sea-level atmospheric pressure [hPa].
pub const ATMOSPHERE_HPA: f64 = 1013.25;
/// Sea water density [kg/m³] used for the pressure ↔ depth conversion.
pub const RHO_SEAWATER_KG_M3: f64 = 1025.0;
/// Standard gravity [m/s²].
pub const G_MPS2: f64 = 9.80665;

/// Absolute pressure [hPa] at `depth_m` below the surface.
pub fn depth_to_pressure_hpa(depth_m: f64) -> f64 {
    ATMOSPHERE_HPA + RHO_SEAWATER_KG_M3 * G_MPS2 * depth_m / 100.0
}

/// Depth [m] from absolute pressure [hPa] (inverse of [`depth_to_pressure_hpa`]).
pub fn pressure_to_depth_m(pressure_hpa: f64) -> f64 {
    (pressure_hpa - ATMOSPHERE_HPA) * 100.0 / (RHO_SEAWATER_KG_M3 * G_MPS2)
}

/// 1σ noise and bias figures (see the module documentation for their justification).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorNoise {
    pub attitude_noise_rad: f64,
    pub attitude_bias_rad: f64,
    pub heading_noise_rad: f64,
    pub heading_bias_rad: f64,
    pub rate_noise_radps: f64,
    pub rate_bias_radps: f64,
    pub dvl_noise_mps: f64,
    pub dvl_bias_mps: f64,
    /// Scale-factor bias (fraction).
    pub dvl_scale_bias: f64,
    pub depth_noise_m: f64,
    pub depth_bias_m: f64,
    pub fin_noise_rad: f64,
    pub fin_bias_rad: f64,
    pub shaft_noise_rpm: f64,
}

impl Default for SensorNoise {
    fn default() -> Self {
        let deg = std::f64::consts::PI / 180.0;
        Self {
            attitude_noise_rad: 0.03 * deg,
            attitude_bias_rad: 0.1 * deg,
            heading_noise_rad: 0.05 * deg,
            heading_bias_rad: 0.3 * deg,
            rate_noise_radps: 0.02 * deg,
            rate_bias_radps: 0.005 * deg,
            dvl_noise_mps: 0.01,
            dvl_bias_mps: 0.001,
            dvl_scale_bias: 0.002,
            depth_noise_m: 0.02,
            depth_bias_m: 0.05,
            fin_noise_rad: 0.1 * deg,
            fin_bias_rad: 0.1 * deg,
            shaft_noise_rpm: 1.0,
        }
    }
}

impl SensorNoise {
    /// The first figure that is not finite and ≥ 0, by name (None: all valid).
    pub fn invalid_field(&self) -> Option<&'static str> {
        [
            ("attitude_noise_rad", self.attitude_noise_rad),
            ("attitude_bias_rad", self.attitude_bias_rad),
            ("heading_noise_rad", self.heading_noise_rad),
            ("heading_bias_rad", self.heading_bias_rad),
            ("rate_noise_radps", self.rate_noise_radps),
            ("rate_bias_radps", self.rate_bias_radps),
            ("dvl_noise_mps", self.dvl_noise_mps),
            ("dvl_bias_mps", self.dvl_bias_mps),
            ("dvl_scale_bias", self.dvl_scale_bias),
            ("depth_noise_m", self.depth_noise_m),
            ("depth_bias_m", self.depth_bias_m),
            ("fin_noise_rad", self.fin_noise_rad),
            ("fin_bias_rad", self.fin_bias_rad),
            ("shaft_noise_rpm", self.shaft_noise_rpm),
        ]
        .into_iter()
        .find(|(_, v)| !(v.is_finite() && *v >= 0.0))
        .map(|(n, _)| n)
    }
}

/// The turn-on biases drawn for one run.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SensorBiases {
    /// roll, pitch, yaw [rad].
    pub attitude_rad: [f64; 3],
    /// p, q, r [rad/s].
    pub rate_radps: [f64; 3],
    /// Body-frame DVL offset [m/s].
    pub dvl_mps: [f64; 3],
    pub dvl_scale: f64,
    pub depth_m: f64,
    /// rudder, stern plane [rad].
    pub fin_rad: [f64; 2],
}

/// The sensor suite: noise figures, the biases of this run, the RNG and the dead-reckoning state.
#[derive(Debug, Clone)]
pub struct Sensors {
    noise: SensorNoise,
    truth: bool,
    rng: ChaCha8Rng,
    bias: SensorBiases,
    dr_north_m: f64,
    dr_east_m: f64,
    last_vel_ne: Option<(f64, f64)>,
    dvl: dvl::Dvl,
    /// The water layer's velocity in NED [m/s] (the current: uniform), for the DVL's water track.
    layer_ned_mps: [f64; 3],
}

impl Sensors {
    /// Sensors seeded with `seed`, dead reckoning starting at the position of `initial`. With `truth`,
    /// noise and bias are off.
    pub fn new(noise: SensorNoise, seed: u64, truth: bool, initial: &PlantState) -> Self {
        Self::with_dvl(noise, seed, truth, initial, dvl::DvlConfig::default(), dvl::DEFAULT_BOTTOM_DEPTH_M)
    }

    /// [`Sensors::new`] with the DVL configured (`dvl` validated by the caller) over a floor at
    /// `bottom_depth_m`.
    pub fn with_dvl(noise: SensorNoise, seed: u64, truth: bool, initial: &PlantState, dvl: dvl::DvlConfig, bottom_depth_m: f64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let bias = if truth {
            SensorBiases::default()
        } else {
            let mut n = |s: f64| s * gauss(&mut rng);
            SensorBiases {
                attitude_rad: [n(noise.attitude_bias_rad), n(noise.attitude_bias_rad), n(noise.heading_bias_rad)],
                rate_radps: [n(noise.rate_bias_radps), n(noise.rate_bias_radps), n(noise.rate_bias_radps)],
                dvl_mps: [n(noise.dvl_bias_mps), n(noise.dvl_bias_mps), n(noise.dvl_bias_mps)],
                dvl_scale: n(noise.dvl_scale_bias),
                depth_m: n(noise.depth_bias_m),
                fin_rad: [n(noise.fin_bias_rad), n(noise.fin_bias_rad)],
            }
        };
        let dvl = dvl::Dvl::new(dvl, bottom_depth_m, seed, truth);
        Self { noise, truth, rng, bias, dr_north_m: initial.x, dr_east_m: initial.y, last_vel_ne: None, dvl, layer_ned_mps: [0.0; 3] }
    }

    /// The water layer the DVL's water track measures against (NED, m/s): the run's current.
    pub fn with_water_layer(mut self, ned_mps: [f64; 3]) -> Self {
        self.layer_ned_mps = ned_mps;
        self
    }

    /// The true body velocity relative to the water layer: ν − Rᵀ v_c (true attitude).
    fn water_body(&self, s: &PlantState) -> [f64; 3] {
        let [cn, ce, cd] = self.layer_ned_mps;
        // Rᵀ is body_to_ned's transpose: rotate by the inverse attitude
        let (sf, cf) = s.phi.sin_cos();
        let (st, ct) = s.theta.sin_cos();
        let (sp, cp) = s.psi.sin_cos();
        let cu = cp * ct * cn + sp * ct * ce - st * cd;
        let cv = (-sp * cf + cp * st * sf) * cn + (cp * cf + sf * st * sp) * ce + ct * sf * cd;
        let cw = (sp * sf + cp * cf * st) * cn + (-cp * sf + st * sp * cf) * ce + ct * cf * cd;
        [s.u - cu, s.v - cv, s.w - cw]
    }

    /// The DVL's latest ping (the one of the current tick when its time is the tick's).
    pub fn dvl_ping(&self) -> Option<&dvl::DvlPing> {
        self.dvl.last_ping()
    }

    /// Bottom lock as of the latest ping.
    pub fn dvl_locked(&self) -> bool {
        self.dvl.locked()
    }

    /// Whether the autopilot's velocity is DVL-aided (false: dead-reckoned from the IMU).
    pub fn velocity_aided(&self) -> bool {
        self.dvl.aided()
    }

    /// An external velocity for the dead reckoning ([`aiding`]): checked, rotated to NED with the
    /// attitude `roll`, `pitch`, `yaw` [rad] (the vehicle's measured one), and fused while the
    /// velocity is dead-reckoned (unused while DVL-aided).
    pub fn aid_velocity(
        &mut self,
        sample: &aiding::AidSample,
        roll: f64,
        pitch: f64,
        yaw: f64,
    ) -> Result<aiding::AidOutcome, aiding::AidRejection> {
        sample.check()?;
        let (z, r) = sample.to_ned(roll, pitch, yaw);
        self.dvl.aid(z, r)
    }

    /// While the velocity is dead-reckoned: its variances per NED axis [(m/s)²] ([`aiding`]).
    pub fn dead_reckoning_variance(&self) -> Option<[f64; 3]> {
        self.dvl.ins_variance()
    }

    pub fn dvl_config(&self) -> &dvl::DvlConfig {
        self.dvl.config()
    }

    /// Depth of the sea floor [m].
    pub fn bottom_depth_m(&self) -> f64 {
        self.dvl.bottom_depth_m()
    }

    pub fn biases(&self) -> &SensorBiases {
        &self.bias
    }

    pub fn noise(&self) -> &SensorNoise {
        &self.noise
    }

    pub fn is_truth(&self) -> bool {
        self.truth
    }

    /// Measures the plant state `s` at `time_us`; `dt_s` is the time since the previous measurement
    /// (for dead reckoning; 0 for the first).
    pub fn measure(&mut self, s: &PlantState, time_us: u64, dt_s: f64) -> Measurements {
        if self.truth {
            let (vn, ve, vd) = body_to_ned(s.phi, s.theta, s.psi, s.u, s.v, s.w);
            let water = self.water_body(s);
            self.dvl.tick(time_us, dt_s, s.z, [s.u, s.v, s.w], water, [vn, ve, vd], [vn, ve, vd]);
            return Measurements {
                time_us,
                roll_rad: s.phi,
                pitch_rad: s.theta,
                yaw_rad: crate::autopilot::guidance::wrap_pi(s.psi),
                roll_rate_radps: s.p,
                pitch_rate_radps: s.q,
                yaw_rate_radps: s.r,
                vel_north_mps: vn,
                vel_east_mps: ve,
                vel_down_mps: vd,
                north_m: s.x,
                east_m: s.y,
                depth_m: s.z,
                pressure_hpa: depth_to_pressure_hpa(s.z),
                rudder_rad: s.delta_r,
                stern_plane_rad: s.delta_s,
                shaft_rpm: s.n_rpm,
            };
        }
        let nz = &self.noise;
        let b = self.bias;
        let rng = &mut self.rng;
        let mut n = |sigma: f64| sigma * gauss(rng);
        // fixed draw order: attitude (3), rates (3), DVL (3), depth, fins (2), shaft
        let roll = s.phi + b.attitude_rad[0] + n(nz.attitude_noise_rad);
        let pitch = s.theta + b.attitude_rad[1] + n(nz.attitude_noise_rad);
        let yaw = crate::autopilot::guidance::wrap_pi(s.psi + b.attitude_rad[2] + n(nz.heading_noise_rad));
        let p = s.p + b.rate_radps[0] + n(nz.rate_noise_radps);
        let q = s.q + b.rate_radps[1] + n(nz.rate_noise_radps);
        let r = s.r + b.rate_radps[2] + n(nz.rate_noise_radps);
        let k = 1.0 + b.dvl_scale;
        let du = s.u * k + b.dvl_mps[0] + n(nz.dvl_noise_mps);
        let dv = s.v * k + b.dvl_mps[1] + n(nz.dvl_noise_mps);
        let dw = s.w * k + b.dvl_mps[2] + n(nz.dvl_noise_mps);
        let depth = s.z + b.depth_m + n(nz.depth_noise_m);
        let rudder = s.delta_r + b.fin_rad[0] + n(nz.fin_noise_rad);
        let stern = s.delta_s + b.fin_rad[1] + n(nz.fin_noise_rad);
        let shaft = s.n_rpm + n(nz.shaft_noise_rpm);
        let (vn, ve, vd) = body_to_ned(roll, pitch, yaw, du, dv, dw);
        // the DVL's ping and lock; the velocity dead-reckoned from the IMU while unaided
        let (tn, te, td) = body_to_ned(s.phi, s.theta, s.psi, s.u, s.v, s.w);
        let water = self.water_body(s);
        let [vn, ve, vd] = self.dvl.tick(time_us, dt_s, s.z, [du, dv, dw], water, [vn, ve, vd], [tn, te, td]);
        if dt_s.is_finite() && dt_s > 0.0 {
            let (pn, pe) = self.last_vel_ne.unwrap_or((vn, ve));
            self.dr_north_m += 0.5 * (pn + vn) * dt_s;
            self.dr_east_m += 0.5 * (pe + ve) * dt_s;
        }
        self.last_vel_ne = Some((vn, ve));
        Measurements {
            time_us,
            roll_rad: roll,
            pitch_rad: pitch,
            yaw_rad: yaw,
            roll_rate_radps: p,
            pitch_rate_radps: q,
            yaw_rate_radps: r,
            vel_north_mps: vn,
            vel_east_mps: ve,
            vel_down_mps: vd,
            north_m: self.dr_north_m,
            east_m: self.dr_east_m,
            depth_m: depth,
            pressure_hpa: depth_to_pressure_hpa(depth),
            rudder_rad: rudder,
            stern_plane_rad: stern,
            shaft_rpm: shaft,
        }
    }
}

fn gauss(rng: &mut ChaCha8Rng) -> f64 {
    StandardNormal.sample(rng)
}

/// Rotates a body-frame vector to NED with ZYX Euler angles (Fossen's R(Θ)).
pub fn body_to_ned(phi: f64, theta: f64, psi: f64, u: f64, v: f64, w: f64) -> (f64, f64, f64) {
    let (sf, cf) = phi.sin_cos();
    let (st, ct) = theta.sin_cos();
    let (sp, cp) = psi.sin_cos();
    let n = cp * ct * u + (-sp * cf + cp * st * sf) * v + (sp * sf + cp * cf * st) * w;
    let e = sp * ct * u + (cp * cf + sf * st * sp) * v + (-cp * sf + st * sp * cf) * w;
    let d = -st * u + ct * sf * v + ct * cf * w;
    (n, e, d)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state() -> PlantState {
        PlantState {
            u: 2.0,
            v: 0.1,
            w: -0.05,
            p: 0.01,
            q: -0.02,
            r: 0.03,
            x: 10.0,
            y: -5.0,
            z: 50.0,
            phi: 0.05,
            theta: -0.2,
            psi: 1.0,
            delta_r: 0.1,
            delta_s: -0.1,
            delta_bp: 0.0,
            delta_bs: 0.0,
            n_rpm: 1200.0,
        }
    }

    #[test]
    fn truth_mode_equals_the_plant() {
        let s = state();
        let mut sen = Sensors::new(SensorNoise::default(), 7, true, &s);
        let m = sen.measure(&s, 1234, 0.02);
        assert_eq!((m.roll_rad, m.pitch_rad, m.yaw_rad), (s.phi, s.theta, s.psi));
        assert_eq!((m.roll_rate_radps, m.pitch_rate_radps, m.yaw_rate_radps), (s.p, s.q, s.r));
        assert_eq!((m.north_m, m.east_m, m.depth_m), (s.x, s.y, s.z));
        assert_eq!((m.rudder_rad, m.stern_plane_rad, m.shaft_rpm), (s.delta_r, s.delta_s, s.n_rpm));
        assert_eq!(m.time_us, 1234);
        let (vn, ve, vd) = body_to_ned(s.phi, s.theta, s.psi, s.u, s.v, s.w);
        assert_eq!((m.vel_north_mps, m.vel_east_mps, m.vel_down_mps), (vn, ve, vd));
        // the rotation preserves the speed
        let speed = (vn * vn + ve * ve + vd * vd).sqrt();
        assert!((speed - (s.u * s.u + s.v * s.v + s.w * s.w).sqrt()).abs() < 1e-12);
        assert!((pressure_to_depth_m(m.pressure_hpa) - 50.0).abs() < 1e-9);
        // 10 m of sea water ≈ 1 bar
        assert!((depth_to_pressure_hpa(10.0) - ATMOSPHERE_HPA - 1005.2).abs() < 0.1);
    }

    #[test]
    fn same_seed_same_measurements_different_seed_differs() {
        let s = state();
        let mut a = Sensors::new(SensorNoise::default(), 42, false, &s);
        let mut b = Sensors::new(SensorNoise::default(), 42, false, &s);
        let mut c = Sensors::new(SensorNoise::default(), 43, false, &s);
        for k in 0..100 {
            let (ma, mb, mc) = (a.measure(&s, k * 20_000, 0.02), b.measure(&s, k * 20_000, 0.02), c.measure(&s, k * 20_000, 0.02));
            assert_eq!(ma, mb);
            assert_ne!(ma, mc);
        }
    }

    #[test]
    fn noise_statistics_are_as_configured() {
        // zero biases so the sample mean is the truth; check each channel's σ within 5 % (N = 20 000)
        let noise = SensorNoise {
            attitude_bias_rad: 0.0,
            heading_bias_rad: 0.0,
            rate_bias_radps: 0.0,
            dvl_bias_mps: 0.0,
            dvl_scale_bias: 0.0,
            depth_bias_m: 0.0,
            fin_bias_rad: 0.0,
            ..SensorNoise::default()
        };
        let s = PlantState { phi: 0.0, theta: 0.0, psi: 0.0, ..state() };
        let mut sen = Sensors::new(noise, 3, false, &s);
        let n = 20_000;
        let mut acc = [[0.0f64; 2]; 5];
        for k in 0..n {
            let m = sen.measure(&s, k, 0.0);
            let e = [m.pitch_rad - s.theta, m.yaw_rad - s.psi, m.yaw_rate_radps - s.r, m.depth_m - s.z, m.shaft_rpm - s.n_rpm];
            for (a, x) in acc.iter_mut().zip(e) {
                a[0] += x;
                a[1] += x * x;
            }
        }
        let want = [noise.attitude_noise_rad, noise.heading_noise_rad, noise.rate_noise_radps, noise.depth_noise_m, noise.shaft_noise_rpm];
        for (i, (a, w)) in acc.iter().zip(want).enumerate() {
            let mean = a[0] / n as f64;
            let sd = (a[1] / n as f64 - mean * mean).sqrt();
            assert!(mean.abs() < 4.0 * w / (n as f64).sqrt(), "channel {i}: mean {mean} for σ {w}");
            assert!((sd / w - 1.0).abs() < 0.05, "channel {i}: σ {sd}, want {w}");
        }
        // DVL at zero attitude: north ≈ u, per-axis σ
        let mut sen = Sensors::new(noise, 4, false, &s);
        let (mut s1, mut s2) = (0.0, 0.0);
        for k in 0..n {
            let e = sen.measure(&s, k, 0.0).vel_north_mps - s.u;
            s1 += e;
            s2 += e * e;
        }
        let sd = (s2 / n as f64 - (s1 / n as f64).powi(2)).sqrt();
        // north combines u with the attitude noise acting on v and w (negligible at these sizes)
        assert!((sd / noise.dvl_noise_mps - 1.0).abs() < 0.05, "DVL σ {sd}");
    }

    #[test]
    fn biases_are_drawn_once_with_the_configured_spread() {
        // over many seeds, the heading bias spread is the configured σ
        let s = state();
        let k = 4000;
        let mut s2 = 0.0;
        for seed in 0..k {
            let b = Sensors::new(SensorNoise::default(), seed, false, &s).biases().attitude_rad[2];
            s2 += b * b;
        }
        let sd = (s2 / k as f64).sqrt();
        let want = SensorNoise::default().heading_bias_rad;
        assert!((sd / want - 1.0).abs() < 0.06, "heading bias σ {sd} want {want}");
    }

    #[test]
    fn dead_reckoning_integrates_the_dvl() {
        // straight north at 2 m/s for 10 s: DR moves 20 m (up to the small biases)
        let s = PlantState { u: 2.0, v: 0.0, w: 0.0, phi: 0.0, theta: 0.0, psi: 0.0, x: 0.0, y: 0.0, ..state() };
        let mut sen = Sensors::new(SensorNoise::default(), 9, false, &s);
        let mut m = sen.measure(&s, 0, 0.0);
        for k in 1..=500u64 {
            m = sen.measure(&s, k * 20_000, 0.02);
        }
        assert!((m.north_m - 20.0).abs() < 0.2, "{}", m.north_m);
        assert!(m.east_m.abs() < 0.3, "{}", m.east_m);
    }

    /// One sensor's figures at 0 change that sensor only: the draws are made all the same, so the
    /// other channels are the same numbers (what the error budget relies on).
    #[test]
    fn a_zero_figure_leaves_the_other_channels_draw_for_draw() {
        let s = PlantState { u: 2.0, v: 0.1, q: 0.01, r: 0.02, n_rpm: 800.0, ..PlantState::default() };
        let quiet = SensorNoise { dvl_noise_mps: 0.0, dvl_bias_mps: 0.0, dvl_scale_bias: 0.0, ..SensorNoise::default() };
        assert_eq!(quiet.invalid_field(), None);
        assert_eq!(SensorNoise { fin_noise_rad: f64::NAN, ..quiet }.invalid_field(), Some("fin_noise_rad"));
        let mut a = Sensors::new(SensorNoise::default(), 5, false, &s);
        let mut b = Sensors::new(quiet, 5, false, &s);
        for k in 1..20u64 {
            let (ma, mb) = (a.measure(&s, k * 20_000, 0.02), b.measure(&s, k * 20_000, 0.02));
            assert_eq!((ma.pitch_rate_radps, ma.yaw_rate_radps, ma.shaft_rpm), (mb.pitch_rate_radps, mb.yaw_rate_radps, mb.shaft_rpm));
        }
    }
}
