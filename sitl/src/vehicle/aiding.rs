//! ODOMETRY from the companion as an aiding velocity for the dead reckoning (`docs/mavlink.md`
//! §10.2): who may send it, what is checked, what is counted and said.
//!
//! Through a DVL dropout the autopilot's velocity is dead-reckoned from its IMU and drifts
//! (`sensors::dvl`); the companion's observer has a better estimate and sends it as ODOMETRY
//! (body FRD velocity with its variances). Only **this vehicle's companion** may aid the
//! navigation: sysid = the vehicle's, compid 191 (MAV_COMP_ID_ONBOARD_COMPUTER, the component
//! `auvspeed run` speaks as). An ODOMETRY from anyone else — a GCS, another system's companion,
//! a second onboard computer 192..194 — is refused and counted (`aiding_refused`). The rule is the
//! one every path uses (`core::is_companion`: a companion component of this system), narrowed to
//! compid 191 here: a navigation
//! input is more dangerous than a setpoint, as it moves where the vehicle believes it is. The
//! message is still routed on like any broadcast (§13): refusing it here does not hide it from
//! the other peers.
//!
//! From the companion, a sample is rejected and counted (`aiding_rejected`) when `child_frame_id`
//! is not BODY_FRD, `time_usec` is more than [`MAX_AGE_US`] off the simulated clock, or
//! `sensors::aiding` finds it implausible (a NaN component, an invalid variance, a speed beyond
//! 5 m/s, a jump beyond the innovation gate). A sample with `quality` −1 ("failed"), or one that
//! arrives while the velocity is DVL-aided, is not an error and not fused (`aiding_unused`). Each
//! kind of rejection and the first refused source are told once, as a log line and a STATUSTEXT
//! (as the companion tells its DVL's rejections once per kind); SYS_STATUS `errors_count4` and the
//! exit line carry the counts.

use mavlink::dialects::common::{MavFrame, MavSeverity, ODOMETRY_DATA};

use super::core::Core;
use super::send::clip;
use super::stats::bump;
use crate::sensors::aiding::{AidOutcome, AidRejection, AidSample};

/// MAV_COMP_ID_ONBOARD_COMPUTER: the companion's component, the only one that may aid.
pub(super) const AIDING_COMPID: u8 = 191;
/// Largest difference between a sample's `time_usec` and the simulated clock [µs]: in lockstep the
/// companion's sample is of the tick it answers (difference 0); over a real-time link it is a
/// few control periods old at most.
pub const MAX_AGE_US: u64 = 500_000;

/// Why an aiding sample from the companion was not fused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Why {
    Frame,
    Time,
    Sample(AidRejection),
}

impl Why {
    fn bit(self) -> u16 {
        1 << match self {
            Why::Frame => 0,
            Why::Time => 1,
            Why::Sample(AidRejection::NonFinite) => 2,
            Why::Sample(AidRejection::Covariance) => 3,
            Why::Sample(AidRejection::TooFast) => 4,
            Why::Sample(AidRejection::Gate) => 5,
        }
    }
    fn text(self) -> &'static str {
        match self {
            Why::Frame => "not BODY_FRD",
            Why::Time => "time off the clock",
            Why::Sample(r) => r.text(),
        }
    }
}

/// What has been told already: one bit per kind of rejection, and whether a refused source and
/// the first fusion were.
#[derive(Debug, Default)]
pub(super) struct AidingLog {
    told: u16,
    refused_told: bool,
    fused_told: bool,
}

impl Core {
    /// An ODOMETRY addressed to this vehicle (a broadcast): an aiding velocity if it is the
    /// companion's (module docs).
    pub(super) fn handle_odometry(&mut self, src: (u8, u8), d: &ODOMETRY_DATA) {
        // the companion rule of every path, narrowed to compid 191 (module docs)
        if !(super::core::is_companion(self.sysid, src) && src.1 == AIDING_COMPID) {
            bump(&self.stats.aiding_refused);
            if !std::mem::replace(&mut self.aiding.refused_told, true) {
                tracing::warn!(
                    "refused ODOMETRY from {}/{}: aiding velocities are taken from the companion {}/{AIDING_COMPID} only (told once; counted)",
                    src.0,
                    src.1,
                    self.sysid
                );
                let text = format!("Refused ODOMETRY from {}/{}: not the companion", src.0, src.1);
                self.statustext(MavSeverity::MAV_SEVERITY_WARNING, &clip(&text));
            }
            return;
        }
        if d.quality < 0 {
            bump(&self.stats.aiding_unused);
            return;
        }
        let result = if d.child_frame_id != MavFrame::MAV_FRAME_BODY_FRD {
            Err(Why::Frame)
        } else if d.time_usec.abs_diff(self.now_us()) > MAX_AGE_US {
            Err(Why::Time)
        } else {
            // the diagonal of the upper-right triangle, row-major: entries 0, 6, 11
            let c = &d.velocity_covariance;
            let sample = AidSample {
                vel_body_mps: [f64::from(d.vx), f64::from(d.vy), f64::from(d.vz)],
                var_body: [f64::from(c[0]), f64::from(c[6]), f64::from(c[11])],
            };
            self.sim.aid_velocity(&sample).map_err(Why::Sample)
        };
        match result {
            Ok(AidOutcome::Fused { innovation_mps }) => {
                bump(&self.stats.aiding_fused);
                if !std::mem::replace(&mut self.aiding.fused_told, true) {
                    tracing::info!(
                        "aiding: the companion's velocity is fused into the dead reckoning from t = {:.1} s (innovation {innovation_mps:.3} m/s)",
                        self.now_us() as f64 * 1e-6
                    );
                }
            }
            Ok(AidOutcome::Unused) => bump(&self.stats.aiding_unused),
            Err(why) => {
                bump(&self.stats.aiding_rejected);
                if self.aiding.told & why.bit() == 0 {
                    self.aiding.told |= why.bit();
                    tracing::warn!(
                        "rejected aiding ODOMETRY from the companion at t = {:.3} s: {} (time_usec {}, v = [{}, {}, {}]; told once per kind, counted)",
                        self.now_us() as f64 * 1e-6,
                        why.text(),
                        d.time_usec,
                        d.vx,
                        d.vy,
                        d.vz
                    );
                    self.statustext(MavSeverity::MAV_SEVERITY_WARNING, &clip(&format!("Aiding rejected: {}", why.text())));
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn odometry(t_us: u64, v: [f32; 3], var: f32) -> ODOMETRY_DATA {
        let mut c = [0.0f32; 21];
        c[0] = var;
        c[6] = var;
        c[11] = var;
        ODOMETRY_DATA {
            time_usec: t_us,
            vx: v[0],
            vy: v[1],
            vz: v[2],
            velocity_covariance: c,
            frame_id: MavFrame::MAV_FRAME_LOCAL_FRD,
            child_frame_id: MavFrame::MAV_FRAME_BODY_FRD,
            ..Default::default()
        }
    }

    #[test]
    fn only_the_companion_aids_and_bad_samples_are_counted() {
        let mut core = Core::for_tests(0);
        let good = odometry(0, [2.0, 0.0, 0.0], 1e-3);
        for src in [(255, 190), (2, 191), (1, 192), (1, 158), (1, 1)] {
            core.handle_odometry(src, &good);
        }
        let s = core.stats.snapshot();
        assert_eq!((s.aiding_refused, s.aiding_rejected, s.aiding_fused, s.aiding_unused), (5, 0, 0, 0), "{s:?}");
        // from the companion: plausible but the DVL-aided velocity needs nothing (no dropout here)
        core.handle_odometry((1, 191), &good);
        assert_eq!(core.stats.snapshot().aiding_unused, 1);
        let mut bad = good.clone();
        bad.vy = f32::NAN;
        core.handle_odometry((1, 191), &bad);
        let mut frame = good.clone();
        frame.child_frame_id = MavFrame::MAV_FRAME_LOCAL_NED;
        core.handle_odometry((1, 191), &frame);
        core.handle_odometry((1, 191), &odometry(2_000_000, [2.0, 0.0, 0.0], 1e-3));
        core.handle_odometry((1, 191), &odometry(0, [2.0, 0.0, 0.0], -1.0));
        let s = core.stats.snapshot();
        assert_eq!((s.aiding_rejected, s.aiding_unused), (4, 1), "{s:?}");
        assert_eq!(core.aiding.told.count_ones(), 4, "each kind told once");
        assert!(core.aiding.refused_told);
    }
}
