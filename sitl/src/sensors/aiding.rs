//! An external velocity fused into the autopilot's dead reckoning while the DVL is out
//! (docs/observer-dvl.md §7): what is plausible, and the blend.
//!
//! While bottom lock is lost the autopilot coasts on its IMU ([`super::dvl`]: v̂ drifts with a 1 mg
//! accelerometer bias, ≈ 0.6 m/s per axis after 60 s). The companion's observer has a better
//! velocity through such a dropout and sends it (ODOMETRY from its component 191, body FRD, with
//! variances; `docs/mavlink.md` §10.2); the vehicle rotates it to NED with its own attitude and
//! hands it here.
//!
//! **The blend** is a scalar Kalman update per NED axis, the way a DVL-aided INS fuses any
//! velocity: the INS velocity error variance P grows as an unaided INS's does,
//! Ṗ = 2 σ_b² t + σ_d² (t the time since the loss, σ_b the accelerometer bias, σ_d its noise
//! density; so that P(t) = σ_b² t² + σ_d² t without aiding), and a sample z with variance R moves
//! the velocity by K (z − v̂) with K = P / (P + R), P ← (1 − K) P. The cross-axis covariance of the
//! rotated sample is dropped (each axis is fused alone): a simplification of an EKF's full update,
//! conservative enough for variances that differ by one order of magnitude between axes.
//!
//! **Plausibility** (a sample failing any of these is rejected and not fused):
//! - every velocity component finite;
//! - every variance finite and within [[`MIN_VARIANCE`], [`MAX_VARIANCE`]] (a claimed variance of
//!   0 would make K = 1 and P = 0: the INS would never again believe its IMU);
//! - the speed at most [`MAX_SPEED_MPS`] (twice the NPS AUV's top speed);
//! - the innovation gate: on each NED axis |z − v̂| ≤ max([`GATE_SIGMA`] √(P + R),
//!   [`GATE_MIN_MPS`]), as EKF2's and EKF3's innovation consistency checks (5σ, and a floor so that
//!   two confident estimates a few cm/s apart are not refused for ever).

/// Largest plausible speed of an aiding sample [m/s]: twice the NPS AUV's 2.5 m/s top speed.
pub const MAX_SPEED_MPS: f64 = 5.0;
/// Smallest variance taken as given [(m/s)²]: (1 mm/s)².
pub const MIN_VARIANCE: f64 = 1e-6;
/// Largest variance taken as given [(m/s)²]: (5 m/s)², beyond which the sample says nothing.
pub const MAX_VARIANCE: f64 = 25.0;
/// Innovation gate in standard deviations of the innovation.
pub const GATE_SIGMA: f64 = 5.0;
/// Floor of the innovation gate [m/s].
pub const GATE_MIN_MPS: f64 = 0.3;
/// Variance of the INS velocity at the loss [(m/s)²]: the last DVL-aided velocity, (1 cm/s)² (the
/// DVL's per-axis noise, `super::SensorNoise::default`).
pub const P0: f64 = 1e-4;

/// One aiding sample: a velocity over ground in body FRD axes and its per-axis variances.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AidSample {
    pub vel_body_mps: [f64; 3],
    pub var_body: [f64; 3],
}

/// Why a sample was not fused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AidRejection {
    NonFinite,
    Covariance,
    TooFast,
    Gate,
}

impl AidRejection {
    /// A short reason (≤ 30 characters: it ends a 50-character STATUSTEXT).
    pub fn text(self) -> &'static str {
        match self {
            AidRejection::NonFinite => "NaN velocity",
            AidRejection::Covariance => "covariance invalid",
            AidRejection::TooFast => "speed beyond 5 m/s",
            AidRejection::Gate => "jump beyond the gate",
        }
    }
}

/// What a sample did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AidOutcome {
    /// Fused; the largest innovation magnitude over the axes [m/s].
    Fused { innovation_mps: f64 },
    /// Plausible, but the velocity is DVL-aided (or truth): nothing to aid.
    Unused,
}

impl AidSample {
    /// The checks that need no INS state: finite velocity, valid variances, speed bound.
    pub fn check(&self) -> Result<(), AidRejection> {
        if !self.vel_body_mps.iter().all(|v| v.is_finite()) {
            return Err(AidRejection::NonFinite);
        }
        if !self.var_body.iter().all(|r| r.is_finite() && (MIN_VARIANCE..=MAX_VARIANCE).contains(r)) {
            return Err(AidRejection::Covariance);
        }
        let [u, v, w] = self.vel_body_mps;
        if (u * u + v * v + w * w).sqrt() > MAX_SPEED_MPS {
            return Err(AidRejection::TooFast);
        }
        Ok(())
    }

    /// The sample in NED with ZYX Euler angles (the vehicle's own attitude): the velocity, and the
    /// diagonal of R diag(σ²) Rᵀ.
    pub fn to_ned(&self, roll: f64, pitch: f64, yaw: f64) -> ([f64; 3], [f64; 3]) {
        let col = |j: usize| {
            let mut e = [0.0; 3];
            e[j] = 1.0;
            let (n, ea, d) = super::body_to_ned(roll, pitch, yaw, e[0], e[1], e[2]);
            [n, ea, d]
        };
        let cols = [col(0), col(1), col(2)];
        let mut vel = [0.0; 3];
        let mut var = [0.0; 3];
        for i in 0..3 {
            for (j, c) in cols.iter().enumerate() {
                vel[i] += c[i] * self.vel_body_mps[j];
                var[i] += c[i] * c[i] * self.var_body[j];
            }
        }
        (vel, var)
    }
}

/// The innovation gate and the per-axis Kalman update of `v` (the INS velocity, NED) and `p` (its
/// variances) by `z` with variances `r` (module docs). All or nothing: a sample failing the gate
/// on one axis changes no axis.
pub fn fuse(v: &mut [f64; 3], p: &mut [f64; 3], z: [f64; 3], r: [f64; 3]) -> Result<AidOutcome, AidRejection> {
    let mut innov = [0.0; 3];
    for i in 0..3 {
        innov[i] = z[i] - v[i];
        let gate = (GATE_SIGMA * (p[i] + r[i]).sqrt()).max(GATE_MIN_MPS);
        if innov[i].is_nan() || innov[i].abs() > gate {
            return Err(AidRejection::Gate);
        }
    }
    for i in 0..3 {
        let k = p[i] / (p[i] + r[i]);
        v[i] += k * innov[i];
        p[i] *= 1.0 - k;
    }
    Ok(AidOutcome::Fused { innovation_mps: innov.iter().fold(0.0f64, |m, x| m.max(x.abs())) })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(v: [f64; 3], var: [f64; 3]) -> AidSample {
        AidSample { vel_body_mps: v, var_body: var }
    }

    #[test]
    fn the_blend_weighs_by_the_variances() {
        // equal variances: half way; a sample 9× less certain moves it a tenth of the way
        let (mut v, mut p) = ([1.0, 0.0, 0.0], [0.01; 3]);
        assert!(matches!(fuse(&mut v, &mut p, [1.2, 0.0, 0.0], [0.01; 3]), Ok(AidOutcome::Fused { .. })));
        assert!((v[0] - 1.1).abs() < 1e-12 && (p[0] - 0.005).abs() < 1e-12, "{v:?} {p:?}");
        let (mut v, mut p) = ([1.0, 0.0, 0.0], [0.01; 3]);
        fuse(&mut v, &mut p, [1.2, 0.0, 0.0], [0.09; 3]).unwrap();
        assert!((v[0] - 1.02).abs() < 1e-12, "{v:?}");
        // repeated samples of a constant truth pull a drifted INS onto it
        let (mut v, mut p) = ([1.5, -0.4, 0.3], [0.25; 3]);
        for _ in 0..50 {
            p.iter_mut().for_each(|x| *x += 1e-3);
            fuse(&mut v, &mut p, [1.0, 0.0, 0.0], [4e-4; 3]).unwrap();
        }
        assert!((v[0] - 1.0).abs() < 1e-3 && v[1].abs() < 1e-3 && v[2].abs() < 1e-3, "{v:?}");
    }

    #[test]
    fn implausible_samples_are_rejected_and_change_nothing() {
        let ok = sample([2.0, 0.1, 0.0], [1e-3; 3]);
        assert_eq!(ok.check(), Ok(()));
        assert_eq!(sample([f64::NAN, 0.0, 0.0], [1e-3; 3]).check(), Err(AidRejection::NonFinite));
        assert_eq!(sample([2.0, f64::INFINITY, 0.0], [1e-3; 3]).check(), Err(AidRejection::NonFinite));
        for bad in [f64::NAN, -1e-3, 0.0, 100.0] {
            assert_eq!(sample([2.0, 0.0, 0.0], [1e-3, bad, 1e-3]).check(), Err(AidRejection::Covariance), "{bad}");
        }
        assert_eq!(sample([4.0, 3.5, 0.0], [1e-3; 3]).check(), Err(AidRejection::TooFast));
        // a jump: 1 m/s off a confident INS with a confident sample
        let (mut v, mut p) = ([2.0, 0.0, 0.0], [1e-3; 3]);
        assert_eq!(fuse(&mut v, &mut p, [2.0, 1.0, 0.0], [1e-3; 3]), Err(AidRejection::Gate));
        assert_eq!((v, p), ([2.0, 0.0, 0.0], [1e-3; 3]), "nothing changed");
        // the same jump against a drifted INS (P = 0.36: 0.6 m/s) is inside the gate
        let mut p = [0.36; 3];
        assert!(fuse(&mut v, &mut p, [2.0, 1.0, 0.0], [1e-3; 3]).is_ok());
        // the floor: 0.25 m/s between two confident estimates passes
        let (mut v, mut p) = ([2.0, 0.0, 0.0], [1e-4; 3]);
        assert!(fuse(&mut v, &mut p, [2.25, 0.0, 0.0], [1e-4; 3]).is_ok());
    }

    #[test]
    fn the_sample_is_rotated_with_the_attitude() {
        // heading east: surge goes east, the surge variance too
        let s = sample([2.0, 0.1, 0.0], [0.04, 0.001, 0.0004]);
        let (v, r) = s.to_ned(0.0, 0.0, std::f64::consts::FRAC_PI_2);
        assert!((v[0] + 0.1).abs() < 1e-12 && (v[1] - 2.0).abs() < 1e-12 && v[2].abs() < 1e-12, "{v:?}");
        assert!((r[0] - 0.001).abs() < 1e-12 && (r[1] - 0.04).abs() < 1e-12 && (r[2] - 0.0004).abs() < 1e-12, "{r:?}");
        // 45°: the horizontal variances share the surge and sway ones
        let (_, r) = s.to_ned(0.0, 0.0, std::f64::consts::FRAC_PI_4);
        assert!((r[0] - 0.0205).abs() < 1e-12 && (r[1] - 0.0205).abs() < 1e-12, "{r:?}");
    }
}
