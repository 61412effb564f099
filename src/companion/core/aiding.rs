//! Aiding the vehicle through a DVL dropout (`SPD_AID` 1, docs/observer-dvl.md §7): while the
//! observer runs on the gyros alone, the companion sends its velocity estimate to the autopilot as
//! ODOMETRY, so that the autopilot's dead reckoning is not left to its IMU (≈ 0.6 m/s of drift per
//! axis after 60 s, 19–37 m off the track per mission).
//!
//! **When**: `SPD_VEL_SRC` 1, `SPD_AID` 1, the step ran on the gyros (`Sensing::Gyros`), and the DVL
//! was locked at least once before (an observer never corrected by a DVL knows nothing the
//! autopilot does not). At 5 Hz of vehicle time ([`AID_HZ`], the DVL's rate), the first on the
//! first gyros-only step. Nothing is sent while the DVL is locked or with `SPD_VEL_SRC` 0, so
//! such runs are unchanged bit for bit.
//!
//! **What** (docs/mavlink.md §10.2 has the table and why ODOMETRY): ODOMETRY from our component
//! 191, `time_usec` the step's ATTITUDE time, `frame_id` MAV_FRAME_LOCAL_FRD and `child_frame_id`
//! MAV_FRAME_BODY_FRD (what ArduPilot's `handle_odometry` requires and PX4's receiver reads as a
//! body-frame velocity), x̂'s u, v, w over ground in vx, vy, vz, no pose (NaN), the rates NaN,
//! `velocity_covariance` diag(σ_u², σ_v², σ_w², NaN, NaN, NaN), `estimator_type` UNKNOWN (PX4
//! routes it to external vision), `quality` 100 σ_min/σ_u (1 … 100), `reset_counter` the number of
//! lock losses (a new dropout starts a new estimate).
//!
//! **The covariance** grows with the time t since the lock was lost: σ_i(t) = σ0 + g_i t per body
//! axis, capped at [`SIGMA_MAX_MPS`]. The figures are what the observer measured in the 60 s
//! dropouts of docs/observer-dvl.md §5–6 (switching, 5–10 seeds × 5 currents): RMS errors over
//! the episodes û 173–223, v̂ 34, ŵ 20 mm/s, and locked û ≈ 12 mm/s. An error that grows linearly
//! from σ0 has an RMS over 60 s of about σ0 + g·60/√3, so g_u = 6, g_v = 1, g_w = 0.5 mm/s per s
//! and σ0 = 15 mm/s: the variance says, on average, how good the estimate is, and that the surge
//! is the axis the observer cannot see.

use mavlink::dialects::common::{MavEstimatorType, MavFrame, MavMessage, ODOMETRY_DATA};
use nalgebra::Vector5;

use crate::observer::Sensing;

/// Rate of the aiding samples on vehicle time [Hz]: the DVL's.
pub const AID_HZ: f64 = 5.0;
/// σ at the loss [m/s] (the observer's locked surge error).
pub const SIGMA0_MPS: f64 = 0.015;
/// Growth of σ per second without the DVL, body u, v, w [m/s per s] (module docs).
pub const SIGMA_RATE_MPS_PER_S: [f64; 3] = [0.006, 0.001, 0.0005];
/// Largest σ sent [m/s].
pub const SIGMA_MAX_MPS: f64 = 2.0;

/// Counters of the aiding path (never reset).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct AidStats {
    /// ODOMETRY samples sent.
    pub sent: u64,
    /// Dropouts during which samples were sent.
    pub episodes: u64,
}

/// The state of the aiding path.
#[derive(Debug, Default)]
pub(super) struct Aiding {
    /// The DVL was used (C = I) on some step since the time base (re)started.
    locked_once: bool,
    /// Vehicle time of the first gyros-only step of this dropout [ms].
    lost_ms: Option<u32>,
    last_sent_ms: Option<u32>,
    pub(super) stats: AidStats,
}

/// σ_u, σ_v, σ_w [m/s] `dt_s` after the loss.
pub fn sigma_mps(dt_s: f64) -> [f64; 3] {
    SIGMA_RATE_MPS_PER_S.map(|g| (SIGMA0_MPS + g * dt_s.max(0.0)).min(SIGMA_MAX_MPS))
}

/// The ODOMETRY of an aiding sample at vehicle time `t_ms`: velocity `uvw` [m/s, body FRD] with
/// standard deviations `sigma` (module docs).
pub fn odometry(t_ms: u32, uvw: [f64; 3], sigma: [f64; 3], reset_counter: u8) -> MavMessage {
    let mut cov = [0.0f32; 21];
    // the upper-right triangle, row-major: diagonal entries 0, 6, 11 (velocities), 15, 18, 20 (rates)
    for (i, s) in [0usize, 6, 11].into_iter().zip(sigma) {
        cov[i] = (s * s) as f32;
    }
    for i in [15, 18, 20] {
        cov[i] = f32::NAN;
    }
    let mut pose = [0.0f32; 21];
    pose[0] = f32::NAN;
    let quality = (100.0 * SIGMA0_MPS / sigma[0]).round().clamp(1.0, 100.0) as i8;
    MavMessage::ODOMETRY(ODOMETRY_DATA {
        time_usec: u64::from(t_ms) * 1000,
        x: f32::NAN,
        y: f32::NAN,
        z: f32::NAN,
        q: [f32::NAN, 0.0, 0.0, 0.0],
        vx: uvw[0] as f32,
        vy: uvw[1] as f32,
        vz: uvw[2] as f32,
        rollspeed: f32::NAN,
        pitchspeed: f32::NAN,
        yawspeed: f32::NAN,
        pose_covariance: pose,
        velocity_covariance: cov,
        frame_id: MavFrame::MAV_FRAME_LOCAL_FRD,
        child_frame_id: MavFrame::MAV_FRAME_BODY_FRD,
        reset_counter,
        estimator_type: MavEstimatorType::MAV_ESTIMATOR_TYPE_UNKNOWN,
        quality,
    })
}

impl Aiding {
    /// One control step at vehicle time `t_ms` with the outputs it had and the estimate x̂; the
    /// sample to send, if one is due (`enabled`: `SPD_VEL_SRC` 1 and `SPD_AID` 1).
    pub(super) fn step(&mut self, enabled: bool, t_ms: u32, sensing: Option<Sensing>, x: &Vector5<f64>) -> Option<MavMessage> {
        match sensing {
            Some(Sensing::Full) => {
                self.locked_once = true;
                self.lost_ms = None;
                return None;
            }
            Some(Sensing::Gyros) => {}
            None => return None,
        }
        if !enabled || !self.locked_once {
            return None;
        }
        let lost = match self.lost_ms {
            Some(l) => l,
            None => {
                self.lost_ms = Some(t_ms);
                self.last_sent_ms = None;
                self.stats.episodes += 1;
                t_ms
            }
        };
        let period_ms = 1000.0 / AID_HZ;
        if self.last_sent_ms.is_some_and(|l| f64::from(t_ms.wrapping_sub(l)) < period_ms - 0.5) {
            return None;
        }
        let uvw = [x[0], x[1], x[2]];
        if !uvw.iter().all(|v| v.is_finite()) {
            return None;
        }
        self.last_sent_ms = Some(t_ms);
        self.stats.sent += 1;
        let dt_s = f64::from(t_ms.wrapping_sub(lost)) * 1e-3;
        Some(odometry(t_ms, uvw, sigma_mps(dt_s), self.stats.episodes as u8))
    }

    /// A restart of the vehicle's time base: the loss time is on the old timeline, and the
    /// observer starts again from a DVL sample.
    pub(super) fn restart(&mut self) {
        self.locked_once = false;
        self.lost_ms = None;
        self.last_sent_ms = None;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn samples_go_out_at_5_hz_in_a_dropout_only_with_a_growing_variance() {
        let mut a = Aiding::default();
        let x = Vector5::new(2.0, 0.05, -0.01, 0.0, 0.0);
        // gyros-only before any lock: nothing (the observer never saw the DVL)
        assert!(a.step(true, 0, Some(Sensing::Gyros), &x).is_none());
        let mut sent = Vec::new();
        for k in 1..=1000u32 {
            let t = k * 20;
            // locked for 4 s, then 10 s of dropout, then locked again
            let s = if (4000..14_000).contains(&t) { Sensing::Gyros } else { Sensing::Full };
            if let Some(MavMessage::ODOMETRY(o)) = a.step(true, t, Some(s), &x) {
                sent.push(o);
            }
        }
        assert_eq!(sent.len(), 50, "5 Hz over 10 s");
        assert_eq!((sent[0].time_usec, sent[1].time_usec), (4_000_000, 4_200_000));
        assert_eq!((sent[0].frame_id, sent[0].child_frame_id), (MavFrame::MAV_FRAME_LOCAL_FRD, MavFrame::MAV_FRAME_BODY_FRD));
        assert_eq!((sent[0].vx, sent[0].vy, sent[0].vz), (2.0, 0.05, -0.01));
        assert!(sent[0].x.is_nan() && sent[0].q[0].is_nan() && sent[0].pose_covariance[0].is_nan());
        let var_u = |o: &ODOMETRY_DATA| f64::from(o.velocity_covariance[0]);
        assert!((var_u(&sent[0]) - 0.015f64.powi(2)).abs() < 1e-9);
        assert!((var_u(&sent[49]) - (0.015 + 0.006 * 9.8f64).powi(2)).abs() < 1e-7, "{}", var_u(&sent[49]));
        assert!(sent.windows(2).all(|w| var_u(&w[1]) > var_u(&w[0])), "grows with the time since the loss");
        assert!(sent.iter().skip(1).all(|o| o.velocity_covariance[6] < o.velocity_covariance[0] && o.velocity_covariance[15].is_nan()));
        assert_eq!((sent[0].quality, sent[0].reset_counter), (100, 1));
        assert!(sent[49].quality < 30, "{}", sent[49].quality);
        assert_eq!(a.stats, AidStats { sent: 50, episodes: 1 });
        // SPD_AID 0: nothing
        let mut off = Aiding::default();
        off.step(false, 0, Some(Sensing::Full), &x);
        assert!((1..500u32).all(|k| off.step(false, k * 20, Some(Sensing::Gyros), &x).is_none()));
    }
}
