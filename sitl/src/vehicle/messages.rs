#![allow(deprecated)] // PROTOCOL_VERSION: superseded, still requested
//! Message builders: what the vehicle says about itself (`docs/mavlink.md` §6, §10). HEARTBEAT
//! (type SUBMARINE, autopilot PX4, the mode as `modes.rs` encodes it), AUTOPILOT_VERSION and
//! PROTOCOL_VERSION, HOME_POSITION, and every stream's message from the Sim's measurements, with
//! `time_boot_ms` / `time_usec` on simulated time. The dead-reckoned position is presented as a 3-D
//! GPS fix so GCS maps and MAVSDK's health checks work.
//!
//! SERVO_OUTPUT_RAW (what the companion decodes, see [`super`]): servo1 rudder and servo2 stern plane
//! `1500 + 500·δ/30°` µs, servo3 thrust `1000 + 1000·T/2000 N`, servo4 shaft speed `1000 + n/5` µs
//! (n in rpm), all clamped to 1000..2000: [`auv_mavlink::servo`], the module the companion decodes with.

use auv_mavlink::servo;
use mavlink::MessageData;
use mavlink::dialects::common::*;

use super::core::Core;
use super::modes::{base_mode, custom_mode};
use crate::mission::deg_to_e7;

/// A counter in a u16 field: it stops at 65 535 rather than wrapping back to small numbers.
fn sat16(n: u64) -> u16 {
    u16::try_from(n).unwrap_or(u16::MAX)
}

impl Core {
    pub(super) fn heartbeat(&self) -> MavMessage {
        let ap = self.sim.autopilot();
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: custom_mode(ap.mode()),
            mavtype: MavType::MAV_TYPE_SUBMARINE,
            autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
            base_mode: base_mode(ap.mode(), ap.armed()),
            system_status: if ap.armed() { MavState::MAV_STATE_ACTIVE } else { MavState::MAV_STATE_STANDBY },
            mavlink_version: 3,
        })
    }

    pub(super) fn autopilot_version(&self) -> MavMessage {
        let caps = MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
            | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MISSION_INT
            | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_COMMAND_INT
            | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MAVLINK2
            | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
            | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST;
        let mut custom = [0u8; 8];
        custom[..7].copy_from_slice(b"auvsitl");
        MavMessage::AUTOPILOT_VERSION(AUTOPILOT_VERSION_DATA {
            capabilities: caps,
            uid: 0x4155_5653_0000_0000 | u64::from(self.sysid),
            flight_sw_version: 0x0001_0000, // 0.1.0, type DEV
            middleware_sw_version: 0,
            os_sw_version: 0,
            board_version: 0,
            vendor_id: 0,
            product_id: 0,
            flight_custom_version: custom,
            middleware_custom_version: [0; 8],
            os_custom_version: [0; 8],
            uid2: [0; 18],
        })
    }

    pub(super) fn protocol_version(&self) -> MavMessage {
        MavMessage::PROTOCOL_VERSION(PROTOCOL_VERSION_DATA { version: 200, min_version: 100, max_version: 200, ..Default::default() })
    }

    pub(super) fn home_position(&self) -> MavMessage {
        let h = self.sim.autopilot().home();
        MavMessage::HOME_POSITION(HOME_POSITION_DATA {
            latitude: deg_to_e7(h.lat_deg).unwrap_or(0),
            longitude: deg_to_e7(h.lon_deg).unwrap_or(0),
            altitude: 0,
            x: 0.0,
            y: 0.0,
            z: 0.0,
            q: [1.0, 0.0, 0.0, 0.0],
            approach_x: 0.0,
            approach_y: 0.0,
            approach_z: 0.0,
            time_usec: self.now_us(),
        })
    }

    /// Propeller thrust at the measured shaft speed and no current (what servo3 and VFR_HUD show).
    fn thrust_n(&self) -> f64 {
        self.sim.plant().rpm_to_thrust(self.sim.measurements().shaft_rpm)
    }

    /// The current value of message `mid`, if this vehicle provides it (streams, REQUEST_MESSAGE).
    pub(super) fn build(&self, mid: u32) -> Option<MavMessage> {
        let m = self.sim.measurements();
        let ms = self.now_ms();
        let home = self.sim.autopilot().home();
        let sensors = MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_GYRO
            | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_ACCEL
            | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_MAG
            | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
            | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_GPS
            | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
            | MavSysStatusSensor::MAV_SYS_STATUS_PREARM_CHECK;
        let stats = if mid == SYS_STATUS_DATA::ID { self.stats.snapshot() } else { Default::default() };
        Some(match mid {
            HEARTBEAT_DATA::ID => self.heartbeat(),
            SYS_STATUS_DATA::ID => MavMessage::SYS_STATUS(SYS_STATUS_DATA {
                onboard_control_sensors_present: sensors,
                onboard_control_sensors_enabled: sensors,
                onboard_control_sensors_health: sensors,
                load: 0,
                voltage_battery: 48_000,
                current_battery: -1,
                drop_rate_comm: 0,
                // MAVLink: "dropped packets on all links": bad CRCs, datagrams from sources beyond a
                // udpin link's peer cap, frames dropped from a full endpoint queue (out or in),
                // unknown ids from unknown sources
                errors_comm: sat16(
                    stats
                        .crc_errors
                        .saturating_add(stats.udp_peers_refused)
                        .saturating_add(stats.queue_dropped)
                        .saturating_add(stats.inbound_dropped)
                        .saturating_add(stats.unknown_dropped),
                ),
                // what the vehicle refused, as ArduPilot publishes its internal error counters here
                // (docs/mavlink.md §10): signing by reason, then every refused input
                errors_count1: sat16(stats.unsigned_rejected),
                errors_count2: sat16(stats.bad_signature),
                errors_count3: sat16(stats.replay_rejected),
                errors_count4: sat16(
                    stats
                        .rejected_inputs
                        .saturating_add(stats.setpoints_refused)
                        .saturating_add(stats.aiding_rejected)
                        .saturating_add(stats.aiding_refused),
                ),
                battery_remaining: 100,
                ..Default::default()
            }),
            SYSTEM_TIME_DATA::ID => {
                MavMessage::SYSTEM_TIME(SYSTEM_TIME_DATA { time_unix_usec: self.epoch_us + self.now_us(), time_boot_ms: ms })
            }
            ATTITUDE_DATA::ID => MavMessage::ATTITUDE(ATTITUDE_DATA {
                time_boot_ms: ms,
                roll: m.roll_rad as f32,
                pitch: m.pitch_rad as f32,
                yaw: m.yaw_rad as f32,
                rollspeed: m.roll_rate_radps as f32,
                pitchspeed: m.pitch_rate_radps as f32,
                yawspeed: m.yaw_rate_radps as f32,
            }),
            LOCAL_POSITION_NED_DATA::ID => MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
                time_boot_ms: ms,
                x: m.north_m as f32,
                y: m.east_m as f32,
                z: m.depth_m as f32,
                vx: m.vel_north_mps as f32,
                vy: m.vel_east_mps as f32,
                vz: m.vel_down_mps as f32,
            }),
            GLOBAL_POSITION_INT_DATA::ID => {
                let (lat, lon) = home.to_lat_lon(m.north_m, m.east_m);
                let alt_mm = (-m.depth_m * 1000.0).round().clamp(-2e9, 2e9) as i32;
                let cms = |v: f64| (v * 100.0).round().clamp(-32767.0, 32767.0) as i16;
                MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
                    time_boot_ms: ms,
                    lat: deg_to_e7(lat).unwrap_or(0),
                    lon: deg_to_e7(lon).unwrap_or(0),
                    alt: alt_mm,
                    relative_alt: alt_mm,
                    vx: cms(m.vel_north_mps),
                    vy: cms(m.vel_east_mps),
                    vz: cms(m.vel_down_mps),
                    hdg: (m.yaw_rad.to_degrees().rem_euclid(360.0) * 100.0).round().min(35999.0) as u16,
                })
            }
            GPS_RAW_INT_DATA::ID => {
                let (lat, lon) = home.to_lat_lon(m.north_m, m.east_m);
                let gs = m.vel_north_mps.hypot(m.vel_east_mps);
                let cog = m.vel_east_mps.atan2(m.vel_north_mps).to_degrees().rem_euclid(360.0);
                MavMessage::GPS_RAW_INT(GPS_RAW_INT_DATA {
                    time_usec: self.now_us(),
                    lat: deg_to_e7(lat).unwrap_or(0),
                    lon: deg_to_e7(lon).unwrap_or(0),
                    alt: (-m.depth_m * 1000.0).round().clamp(-2e9, 2e9) as i32,
                    eph: 100,
                    epv: 100,
                    vel: (gs * 100.0).round().min(65534.0) as u16,
                    cog: (cog * 100.0).round().min(35999.0) as u16,
                    fix_type: GpsFixType::GPS_FIX_TYPE_3D_FIX,
                    satellites_visible: 10,
                    ..Default::default()
                })
            }
            VFR_HUD_DATA::ID => {
                let gs = m.vel_north_mps.hypot(m.vel_east_mps);
                MavMessage::VFR_HUD(VFR_HUD_DATA {
                    airspeed: gs as f32,
                    groundspeed: gs as f32,
                    alt: (-m.depth_m) as f32,
                    climb: (-m.vel_down_mps) as f32,
                    heading: m.yaw_rad.to_degrees().rem_euclid(360.0).round().min(359.0) as i16,
                    throttle: (self.thrust_n() / servo::THRUST_FULL_SCALE_N * 100.0).round().clamp(0.0, 100.0) as u16,
                })
            }
            SERVO_OUTPUT_RAW_DATA::ID => MavMessage::SERVO_OUTPUT_RAW(SERVO_OUTPUT_RAW_DATA {
                time_usec: self.now_us() as u32,
                servo1_raw: servo::fin_to_pulse(m.rudder_rad),
                servo2_raw: servo::fin_to_pulse(m.stern_plane_rad),
                servo3_raw: servo::thrust_to_pulse(self.thrust_n()),
                servo4_raw: servo::shaft_to_pulse(m.shaft_rpm),
                ..Default::default()
            }),
            SCALED_PRESSURE_DATA::ID => MavMessage::SCALED_PRESSURE(SCALED_PRESSURE_DATA {
                time_boot_ms: ms,
                press_abs: m.pressure_hpa as f32,
                press_diff: 0.0,
                temperature: 1000,
                temperature_press_diff: 0,
            }),
            EXTENDED_SYS_STATE_DATA::ID => MavMessage::EXTENDED_SYS_STATE(EXTENDED_SYS_STATE_DATA {
                vtol_state: MavVtolState::MAV_VTOL_STATE_UNDEFINED,
                landed_state: if self.sim.autopilot().armed() {
                    MavLandedState::MAV_LANDED_STATE_IN_AIR
                } else {
                    MavLandedState::MAV_LANDED_STATE_ON_GROUND
                },
            }),
            NAV_CONTROLLER_OUTPUT_DATA::ID => {
                // as ArduPilot fills it: degrees as integers, 0 where the autopilot does not
                // control (disarmed, MANUAL, no leg); alt_error = target altitude − altitude
                let g = self.sim.autopilot().guidance();
                let or0 = |v: f64| if v.is_finite() { v } else { 0.0 };
                let deg = |rad: f64| or0(rad).to_degrees().round().clamp(-180.0, 180.0) as i16;
                MavMessage::NAV_CONTROLLER_OUTPUT(NAV_CONTROLLER_OUTPUT_DATA {
                    nav_roll: 0.0,
                    nav_pitch: or0(g.pitch_cmd_rad).to_degrees() as f32,
                    nav_bearing: deg(crate::autopilot::guidance::wrap_pi(or0(g.heading_cmd_rad))),
                    target_bearing: deg(or0(g.target_bearing_rad)),
                    wp_dist: or0(g.wp_dist_m).round().clamp(0.0, 65535.0) as u16,
                    alt_error: or0(g.depth_error_m) as f32,
                    aspd_error: or0(g.speed_cmd_mps - m.vel_north_mps.hypot(m.vel_east_mps)) as f32,
                    xtrack_error: or0(g.cross_track_m) as f32,
                })
            }
            MISSION_CURRENT_DATA::ID => self.mission_current(),
            HOME_POSITION_DATA::ID => self.home_position(),
            AUTOPILOT_VERSION_DATA::ID => self.autopilot_version(),
            PROTOCOL_VERSION_DATA::ID => self.protocol_version(),
            _ => return None,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_default_stream_and_requestable_message_has_a_builder() {
        let core = Core::for_tests(0);
        for id in [
            HEARTBEAT_DATA::ID,
            SYS_STATUS_DATA::ID,
            SYSTEM_TIME_DATA::ID,
            ATTITUDE_DATA::ID,
            LOCAL_POSITION_NED_DATA::ID,
            GLOBAL_POSITION_INT_DATA::ID,
            GPS_RAW_INT_DATA::ID,
            VFR_HUD_DATA::ID,
            SERVO_OUTPUT_RAW_DATA::ID,
            SCALED_PRESSURE_DATA::ID,
            EXTENDED_SYS_STATE_DATA::ID,
            MISSION_CURRENT_DATA::ID,
            HOME_POSITION_DATA::ID,
            AUTOPILOT_VERSION_DATA::ID,
            PROTOCOL_VERSION_DATA::ID,
        ] {
            let m = core.build(id).unwrap_or_else(|| panic!("message {id}"));
            assert_eq!(mavlink::Message::message_id(&m), id);
        }
        assert!(core.build(PARAM_VALUE_DATA::ID).is_none());
    }

    #[test]
    fn sys_status_publishes_the_refusal_counters() {
        use std::sync::atomic::Ordering::Relaxed;
        let core = Core::for_tests(0);
        core.stats.unsigned_rejected.store(3, Relaxed);
        core.stats.bad_signature.store(70_000, Relaxed);
        core.stats.replay_rejected.store(2, Relaxed);
        core.stats.rejected_inputs.store(4, Relaxed);
        core.stats.setpoints_refused.store(5, Relaxed);
        core.stats.aiding_rejected.store(20, Relaxed);
        core.stats.aiding_refused.store(300, Relaxed);
        core.stats.crc_errors.store(1, Relaxed);
        core.stats.udp_peers_refused.store(10, Relaxed);
        core.stats.queue_dropped.store(100, Relaxed);
        core.stats.unknown_dropped.store(1000, Relaxed);
        core.stats.inbound_dropped.store(10_000, Relaxed);
        let Some(MavMessage::SYS_STATUS(s)) = core.build(SYS_STATUS_DATA::ID) else { panic!() };
        assert_eq!((s.errors_comm, s.errors_count1, s.errors_count2, s.errors_count3, s.errors_count4), (11_111, 3, 65_535, 2, 329));
    }

    #[test]
    fn heartbeat_identity() {
        let core = Core::for_tests(0);
        let MavMessage::HEARTBEAT(hb) = core.heartbeat() else { panic!() };
        assert_eq!(
            (hb.mavtype, hb.autopilot, hb.system_status),
            (MavType::MAV_TYPE_SUBMARINE, MavAutopilot::MAV_AUTOPILOT_PX4, MavState::MAV_STATE_STANDBY)
        );
        assert_eq!((hb.custom_mode, hb.base_mode.bits()), (65_536, 1 | 16 | 64), "disarmed in Manual");
    }
}
