//! Speed setpoints from a companion (`docs/mavlink.md` §11, speed authority in `autopilot`):
//! SET_ATTITUDE_TARGET's `thrust_body[0]` (type_mask THRUST_BODY_SET) or `thrust` (unless
//! THROTTLE_IGNORE), and MANUAL_CONTROL.x in the ArduSub convention, both normalised −1…1, negative
//! clamped to 0, × the plant's full thrust. Attitude fields are ignored. DO_CHANGE_SPEED, the third
//! form, is a command (`commands.rs`). Invalid values are rejected; the previous setpoint stays.
//!
//! Authority: only a companion component (compid 191..=194) of this vehicle's own system sets the
//! speed ([`is_companion`], the rule DO_CHANGE_SPEED and every other path use too). A setpoint from anyone else (a GCS at
//! 255/190 streaming `thrust_body[0] = 1` took the vehicle to full thrust) is refused, counted in
//! `setpoints_refused` and reported at most every 2 s per source (`rejects.rs`). A MAVLink 1
//! SET_ATTITUDE_TARGET with THRUST_BODY_SET is refused too: v1 frames carry no extension fields, so
//! `thrust_body` is absent, not 0 N (pymavlink 2.4.50's v1 dialect sends such frames).

use mavlink::MavlinkVersion;
use mavlink::dialects::common::{AttitudeTargetTypemask, MANUAL_CONTROL_DATA, SET_ATTITUDE_TARGET_DATA};

use super::core::{Core, is_companion};
use crate::autopilot::SpeedSetpoint;

/// The normalised thrust a SET_ATTITUDE_TARGET carries and the name of its field, if any.
fn attitude_target_thrust(d: &SET_ATTITUDE_TARGET_DATA) -> Option<(f32, &'static str)> {
    if d.type_mask.contains(AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_THRUST_BODY_SET) {
        Some((d.thrust_body[0], "SET_ATTITUDE_TARGET.thrust_body[0]"))
    } else if !d.type_mask.contains(AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE) {
        Some((d.thrust, "SET_ATTITUDE_TARGET.thrust"))
    } else {
        None
    }
}

impl Core {
    /// A normalised thrust as the companion's setpoint; false (and rejected) unless finite in −1…1.
    fn apply_thrust(&mut self, normalised: f32, field: &str) -> bool {
        if !normalised.is_finite() || !(-1.0..=1.0).contains(&normalised) {
            self.reject(&format!("{field} = {normalised} (finite, -1..1)"));
            return false;
        }
        let n = f64::from(normalised.max(0.0)) * self.sim.plant().max_thrust_n();
        let now = self.now_us();
        self.sim.autopilot_mut().companion_setpoint(SpeedSetpoint::ThrustN(n), now);
        self.companion_setpoint_arrived();
        true
    }

    /// Under `--speedup max` without `--lockstep` the first companion setpoint is told, once, that
    /// it will lag: the start-up log line is easy to miss, and the symptom (the vehicle ignores its
    /// companion) is silent otherwise.
    pub(super) fn companion_setpoint_arrived(&mut self) {
        if std::mem::take(&mut self.warn_unpaced) {
            tracing::warn!("companion setpoints arrive: {}", super::UNPACED_COMPANION_WARNING);
            self.statustext(mavlink::dialects::common::MavSeverity::MAV_SEVERITY_WARNING, super::UNPACED_COMPANION_TEXT);
        }
    }

    /// Whether `src` may set the speed: this vehicle's companion ([`is_companion`]).
    pub(super) fn has_speed_authority(&self, src: (u8, u8)) -> bool {
        is_companion(self.sysid, src)
    }

    pub(super) fn handle_attitude_target(&mut self, src: (u8, u8), version: MavlinkVersion, d: &SET_ATTITUDE_TARGET_DATA) {
        if !self.has_speed_authority(src) {
            return self.setpoint_refused("SET_ATTITUDE_TARGET", src);
        }
        if version == MavlinkVersion::V1 && d.type_mask.contains(AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_THRUST_BODY_SET) {
            return self.reject("SET_ATTITUDE_TARGET.thrust_body in a MAVLink 1 frame (absent in v1: send MAVLink 2)");
        }
        let ok = match attitude_target_thrust(d) {
            Some((thrust, field)) => self.apply_thrust(thrust, field),
            None => {
                tracing::debug!("SET_ATTITUDE_TARGET ignores thrust (type_mask {}): nothing to apply", d.type_mask.bits());
                false
            }
        };
        if ok {
            self.lockstep.release_at(d.time_boot_ms);
        }
    }

    pub(super) fn handle_manual_control(&mut self, src: (u8, u8), d: &MANUAL_CONTROL_DATA) {
        if !self.has_speed_authority(src) {
            return self.setpoint_refused("MANUAL_CONTROL", src);
        }
        if d.x == i16::MAX {
            return; // axis unused
        }
        if !(-1000..=1000).contains(&d.x) {
            self.reject(&format!("MANUAL_CONTROL.x = {} (-1000..1000)", d.x));
            return;
        }
        if self.apply_thrust(f32::from(d.x) / 1000.0, "MANUAL_CONTROL.x") {
            self.lockstep.release();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn target(mask: AttitudeTargetTypemask, thrust: f32, body: f32) -> SET_ATTITUDE_TARGET_DATA {
        SET_ATTITUDE_TARGET_DATA { type_mask: mask, thrust, thrust_body: [body, 0.0, 0.0], ..Default::default() }
    }

    #[test]
    fn which_thrust_field_counts() {
        let body = AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_THRUST_BODY_SET
            | AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE;
        let ignore = AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE;
        assert_eq!(attitude_target_thrust(&target(body, 0.1, 0.6)), Some((0.6, "SET_ATTITUDE_TARGET.thrust_body[0]")));
        assert_eq!(attitude_target_thrust(&target(AttitudeTargetTypemask::empty(), 0.1, 0.6)), Some((0.1, "SET_ATTITUDE_TARGET.thrust")));
        assert_eq!(attitude_target_thrust(&target(ignore, 0.1, 0.6)), None);
        assert_eq!(attitude_target_thrust(&target(body | ignore, 0.1, 0.6)).map(|t| t.0), Some(0.6), "THRUST_BODY_SET wins");
    }

    const COMPANION: (u8, u8) = (1, 191);
    const V2: MavlinkVersion = MavlinkVersion::V2;

    #[test]
    fn thrust_setpoints_are_checked_clamped_and_release_the_tick() {
        let mut core = Core::for_tests(0);
        let full = core.sim.plant().max_thrust_n();
        core.handle_manual_control(COMPANION, &MANUAL_CONTROL_DATA { x: i16::MAX, ..Default::default() });
        core.handle_manual_control(COMPANION, &MANUAL_CONTROL_DATA { x: 1001, ..Default::default() });
        assert!(core.sim.autopilot().last_companion_setpoint().is_none() && !core.lockstep.released());
        assert_eq!(core.stats.snapshot().rejected_inputs, 1, "only the out-of-range x");
        core.handle_manual_control(COMPANION, &MANUAL_CONTROL_DATA { x: -300, ..Default::default() });
        assert_eq!(core.sim.autopilot().last_companion_setpoint().map(|s| s.0), Some(SpeedSetpoint::ThrustN(0.0)), "reverse clamped to 0");
        assert!(core.lockstep.released());
        let body = AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_THRUST_BODY_SET;
        core.handle_attitude_target(COMPANION, V2, &target(body, 0.0, f32::NAN));
        assert_eq!(core.stats.snapshot().rejected_inputs, 2);
        core.handle_attitude_target(COMPANION, V2, &target(body, 0.0, 0.5));
        assert_eq!(core.sim.autopilot().last_companion_setpoint().map(|s| s.0), Some(SpeedSetpoint::ThrustN(0.5 * full)));
    }

    #[test]
    fn only_a_companion_of_this_system_sets_the_speed() {
        let mut core = Core::for_tests(0);
        let body = AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_THRUST_BODY_SET;
        // a GCS, a companion id of another system, the autopilot's neighbour compid 2: refused
        for src in [(255, 190), (2, 191), (1, 2), (1, 195)] {
            core.handle_attitude_target(src, V2, &target(body, 0.0, 1.0));
            core.handle_manual_control(src, &MANUAL_CONTROL_DATA { x: 1000, ..Default::default() });
        }
        assert!(core.sim.autopilot().last_companion_setpoint().is_none() && !core.lockstep.released());
        let s = core.stats.snapshot();
        assert_eq!((s.setpoints_refused, s.rejected_inputs), (8, 0), "{s:?}");
        // v1 with THRUST_BODY_SET: thrust_body is absent, not 0 N
        core.handle_attitude_target(COMPANION, MavlinkVersion::V1, &target(body, 0.0, 0.0));
        assert!(core.sim.autopilot().last_companion_setpoint().is_none());
        assert_eq!(core.stats.snapshot().rejected_inputs, 1);
        // v1 with the plain thrust field is fine; every companion compid of this system is
        core.handle_attitude_target((1, 194), MavlinkVersion::V1, &target(AttitudeTargetTypemask::empty(), 0.25, 0.0));
        let full = core.sim.plant().max_thrust_n();
        assert_eq!(core.sim.autopilot().last_companion_setpoint().map(|s| s.0), Some(SpeedSetpoint::ThrustN(0.25 * full)));
    }
}
