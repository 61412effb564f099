//! The DVL on the wire (`docs/mavlink.md` §10.1): ODOMETRY (#331) and DISTANCE_SENSOR (#132) from the
//! vehicle's sysid and compid 158 (MAV_COMP_ID_PERIPHERAL), one of each per ping (`sensors::dvl`,
//! default 5 Hz of simulated time), to every link, as a MAVLink router forwards what a DVL driver
//! component says (on a BlueOS vehicle the Water Linked driver, not the autopilot, owns the DVL). In
//! lockstep they go in the tick's corked write (`send.rs`), after the tick's streams; under
//! `--speedup max` a link outside the lockstep loop gets them at most as often as any stream
//! (`max_stream_wall_hz`). No HEARTBEAT from compid 158: pymavlink's `wait_heartbeat` takes the
//! first heartbeat of any component as its target, and a peripheral's would steal it from compid 1.
//!
//! With water track on (`--dvl-water-track`, `sensors::dvl`), each ping sends a second ODOMETRY:
//! the velocity relative to the water, marked `estimator_type` = MAV_ESTIMATOR_TYPE_NAIVE (the
//! bottom track's is UNKNOWN). No MAVLink field says "relative to the water" (MAV_FRAME has no
//! water frame, MAV_ESTIMATOR_TYPE no DVL): NAIVE, "an estimator without covariance feedback",
//! is the nearest honest label for one instrument's raw ping, and a companion that does not know
//! the convention must not read it as over ground — `auvspeed` does (docs/mavlink.md §10.1).
//!
//! Common dialect only: VISION_POSITION_DELTA (what BlueOS's DVL extension sends ArduSub) is in
//! ardupilotmega. ODOMETRY carries a body-frame velocity with its covariance, a validity (`quality`)
//! and a reset counter; VISION_SPEED_ESTIMATE is a velocity in the local (NED) frame, which is not
//! what a DVL measures.

use std::time::Instant;

use mavlink::dialects::common::*;

use super::core::Core;
use super::lockstep::gets_tick_streams;
use crate::sensors::dvl::DvlPing;

/// MAV_COMP_ID_PERIPHERAL.
pub(super) const DVL_COMPID: u8 = 158;

/// ODOMETRY of `ping`: body-frame velocity over ground, NaN when not locked; σ = `sigma_mps` per axis.
pub(super) fn odometry(ping: &DvlPing, sigma_mps: f64) -> MavMessage {
    let v = ping.vel_body_mps.map(|v| if ping.locked { v as f32 } else { f32::NAN });
    body_velocity(ping, v, sigma_mps, MavEstimatorType::MAV_ESTIMATOR_TYPE_UNKNOWN, if ping.locked { 100 } else { -1 })
}

/// The water-track ODOMETRY of `ping` (water track on and valid), σ = `sigma_mps` per axis.
pub(super) fn water_odometry(ping: &DvlPing, sigma_mps: f64) -> Option<MavMessage> {
    let w = ping.water_vel_body_mps?;
    Some(body_velocity(ping, w.map(|v| v as f32), sigma_mps, MavEstimatorType::MAV_ESTIMATOR_TYPE_NAIVE, 100))
}

fn body_velocity(ping: &DvlPing, [vx, vy, vz]: [f32; 3], sigma_mps: f64, estimator_type: MavEstimatorType, quality: i8) -> MavMessage {
    let nan = f32::NAN;
    let var = (sigma_mps * sigma_mps) as f32;
    // upper-right triangle of the 6×6 diag(σ², σ², σ², NaN…) row-major: diagonal entries at 0, 6, 11
    let mut cov = [0.0f32; 21];
    cov[0] = var;
    cov[6] = var;
    cov[11] = var;
    // the angular-rate part is not measured
    cov[15] = nan;
    cov[18] = nan;
    cov[20] = nan;
    let mut pose_covariance = [0.0f32; 21];
    pose_covariance[0] = nan;
    MavMessage::ODOMETRY(ODOMETRY_DATA {
        time_usec: ping.time_us,
        x: nan,
        y: nan,
        z: nan,
        q: [nan, 0.0, 0.0, 0.0],
        vx,
        vy,
        vz,
        rollspeed: nan,
        pitchspeed: nan,
        yawspeed: nan,
        pose_covariance,
        velocity_covariance: cov,
        frame_id: MavFrame::MAV_FRAME_LOCAL_FRD,
        child_frame_id: MavFrame::MAV_FRAME_BODY_FRD,
        reset_counter: ping.reset_counter,
        estimator_type,
        quality,
    })
}

/// DISTANCE_SENSOR of `ping`: the altitude in cm, `max + 1` ("no target", as ArduPilot) when not
/// locked; the range `min_m`…`max_m`.
pub(super) fn distance_sensor(ping: &DvlPing, min_m: f64, max_m: f64) -> MavMessage {
    let cm = |m: f64| (m * 100.0).round().clamp(0.0, f64::from(u16::MAX - 1)) as u16;
    let max_distance = cm(max_m);
    MavMessage::DISTANCE_SENSOR(DISTANCE_SENSOR_DATA {
        time_boot_ms: (ping.time_us / 1000) as u32,
        min_distance: cm(min_m),
        max_distance,
        current_distance: if ping.locked { cm(ping.altitude_m) } else { max_distance + 1 },
        mavtype: MavDistanceSensor::MAV_DISTANCE_SENSOR_ULTRASOUND,
        id: 0,
        orientation: MavSensorOrientation::MAV_SENSOR_ROTATION_PITCH_270,
        covariance: u8::MAX,
        horizontal_fov: 0.0,
        vertical_fov: 0.0,
        quaternion: [0.0; 4],
        signal_quality: if ping.locked { 100 } else { 1 },
    })
}

impl Core {
    /// After a tick's streams: the DVL's ping of this tick, if it pinged, to every link.
    pub(super) fn emit_dvl(&mut self, lockstep: bool) {
        let Some(frames) = self.dvl_frames_now() else { return };
        let wall = Instant::now();
        let mut links: Vec<usize> = self.router.eps.values().map(|e| e.link).collect();
        links.sort_unstable();
        links.dedup();
        let cap = self.dvl_wall_cap;
        let companion_links = &self.router.companion_links;
        let last = &mut self.dvl_last_wall;
        let ground = &mut self.dvl_ground;
        let capped = self.router.ground_capped;
        // in lockstep a ground link gets the pings at most at the DVL's rate of wall time (as the streams)
        let period_us = (1e6 / self.sim.sensors().dvl_config().rate_hz.max(1e-3)) as u64;
        links.retain(|&l| {
            if lockstep && gets_tick_streams(l, companion_links) {
                return true;
            }
            if let (Some(cap), Some(t)) = (cap, last.get(&l))
                && wall.duration_since(*t) < cap
            {
                return false;
            }
            if capped && !companion_links.contains(&l) && !ground.entry(l).or_insert(super::streams::WallBucket::FULL).take(wall, period_us)
            {
                return false;
            }
            last.insert(l, wall);
            true
        });
        if links.is_empty() {
            return;
        }
        for m in &frames {
            self.send_dvl_to_links(&links, m);
        }
    }

    /// The DVL's messages of the current tick, if it pinged at this tick: the bottom-track
    /// ODOMETRY, the water-track one (water track on and valid), DISTANCE_SENSOR. Built from the
    /// ping, so a lockstep resend of the tick (`lockstep.rs`) sends the very same frames.
    pub(super) fn dvl_frames_now(&self) -> Option<Vec<MavMessage>> {
        let ping = self.sim.dvl_ping_now().copied()?;
        let sensors = self.sim.sensors();
        let sigma = if sensors.is_truth() { 0.0 } else { sensors.noise().dvl_noise_mps };
        let water_sigma = if sensors.is_truth() { 0.0 } else { sensors.dvl_config().water_noise_mps };
        let (min_m, max_m) = (sensors.dvl_config().min_range_m, sensors.dvl_config().max_range_m);
        let mut out = vec![odometry(&ping, sigma)];
        out.extend(water_odometry(&ping, water_sigma));
        out.push(distance_sensor(&ping, min_m, max_m));
        Some(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ping(locked: bool) -> DvlPing {
        DvlPing {
            time_us: 1_234_567,
            locked,
            vel_body_mps: if locked { [1.5, -0.1, 0.02] } else { [f64::NAN; 3] },
            water_vel_body_mps: None,
            altitude_m: 30.004,
            reset_counter: 3,
        }
    }

    #[test]
    fn odometry_fields() {
        let MavMessage::ODOMETRY(o) = odometry(&ping(true), 0.01) else { panic!() };
        assert_eq!(o.time_usec, 1_234_567);
        assert_eq!((o.frame_id, o.child_frame_id), (MavFrame::MAV_FRAME_LOCAL_FRD, MavFrame::MAV_FRAME_BODY_FRD));
        assert!(o.x.is_nan() && o.y.is_nan() && o.z.is_nan() && o.q[0].is_nan() && o.q[1..] == [0.0; 3]);
        assert_eq!((o.vx, o.vy, o.vz), (1.5, -0.1, 0.02));
        assert!(o.rollspeed.is_nan() && o.pitchspeed.is_nan() && o.yawspeed.is_nan() && o.pose_covariance[0].is_nan());
        let var = (0.01f64 * 0.01) as f32;
        assert_eq!((o.velocity_covariance[0], o.velocity_covariance[6], o.velocity_covariance[11]), (var, var, var));
        assert_eq!(o.velocity_covariance[1..6], [0.0; 5], "no cross-covariance");
        assert_eq!((o.reset_counter, o.estimator_type, o.quality), (3, MavEstimatorType::MAV_ESTIMATOR_TYPE_UNKNOWN, 100));
        let MavMessage::ODOMETRY(o) = odometry(&ping(false), 0.01) else { panic!() };
        assert!(o.vx.is_nan() && o.vy.is_nan() && o.vz.is_nan());
        assert_eq!(o.quality, -1);
    }

    #[test]
    fn water_track_is_a_second_odometry_marked_naive() {
        assert!(water_odometry(&ping(true), 0.02).is_none(), "water track off");
        let p = DvlPing { water_vel_body_mps: Some([1.25, 0.5, -0.25]), ..ping(false) };
        let Some(MavMessage::ODOMETRY(o)) = water_odometry(&p, 0.02) else { panic!() };
        assert_eq!((o.vx, o.vy, o.vz), (1.25, 0.5, -0.25));
        assert_eq!(
            (o.estimator_type, o.quality, o.child_frame_id),
            (MavEstimatorType::MAV_ESTIMATOR_TYPE_NAIVE, 100, MavFrame::MAV_FRAME_BODY_FRD)
        );
        assert_eq!(o.velocity_covariance[0], (0.02f64 * 0.02) as f32);
        let MavMessage::ODOMETRY(b) = odometry(&p, 0.01) else { panic!() };
        assert_eq!((b.estimator_type, b.quality), (MavEstimatorType::MAV_ESTIMATOR_TYPE_UNKNOWN, -1), "the bottom track still says lost");
    }

    #[test]
    fn distance_sensor_fields() {
        let MavMessage::DISTANCE_SENSOR(d) = distance_sensor(&ping(true), 0.7, 90.0) else { panic!() };
        assert_eq!((d.time_boot_ms, d.min_distance, d.max_distance, d.current_distance, d.signal_quality), (1234, 70, 9000, 3000, 100));
        assert_eq!(d.orientation, MavSensorOrientation::MAV_SENSOR_ROTATION_PITCH_270);
        let MavMessage::DISTANCE_SENSOR(d) = distance_sensor(&ping(false), 0.7, 90.0) else { panic!() };
        assert_eq!((d.current_distance, d.signal_quality), (9001, 1));
    }
}
