#![allow(deprecated)] // SET_MODE: legacy, still what MAVProxy and older scripts send
//! Flight modes on the wire (`docs/mavlink.md` §7, the table in [`super`]): the PX4 custom_mode of
//! each mode in HEARTBEAT (PX4 because MAVSDK has no ArduSub table, §3) with its base_mode flags (§6),
//! the mode requested by SET_MODE or DO_SET_MODE as a PX4 main/sub mode, a small ArduSub number or
//! the standard base-mode flags, and the announcements of arm and mode changes.

use mavlink::MessageData;
use mavlink::dialects::common::{MavModeFlag, MavResult, MavSeverity, SET_MODE_DATA};

use super::core::Core;
use super::link::EndpointId;
use super::send::clip;
use crate::autopilot::{CommandError, Mode};

/// PX4 custom main modes (bits 16..23 of custom_mode) and AUTO sub modes (bits 24..31).
const PX4_MAIN_MANUAL: u32 = 1;
const PX4_MAIN_AUTO: u32 = 4;
const PX4_AUTO_LOITER: u32 = 3;
const PX4_AUTO_MISSION: u32 = 4;

fn px4(main: u32, sub: u32) -> u32 {
    main << 16 | sub << 24
}

/// HEARTBEAT.custom_mode.
pub(super) fn custom_mode(mode: Mode) -> u32 {
    match mode {
        Mode::Manual => px4(PX4_MAIN_MANUAL, 0),
        Mode::Hold => px4(PX4_MAIN_AUTO, PX4_AUTO_LOITER),
        Mode::Mission => px4(PX4_MAIN_AUTO, PX4_AUTO_MISSION),
    }
}

/// HEARTBEAT.base_mode: CUSTOM_MODE_ENABLED | STABILIZE, the mode's flags, SAFETY_ARMED when armed.
pub(super) fn base_mode(mode: Mode, armed: bool) -> MavModeFlag {
    let mut base = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | MavModeFlag::MAV_MODE_FLAG_STABILIZE_ENABLED;
    base |= match mode {
        Mode::Manual => MavModeFlag::MAV_MODE_FLAG_MANUAL_INPUT_ENABLED,
        Mode::Hold | Mode::Mission => MavModeFlag::MAV_MODE_FLAG_AUTO_ENABLED | MavModeFlag::MAV_MODE_FLAG_GUIDED_ENABLED,
    };
    if armed {
        base |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
    }
    base
}

pub(super) fn mode_name(mode: Mode) -> &'static str {
    match mode {
        Mode::Manual => "MANUAL",
        Mode::Hold => "HOLD",
        Mode::Mission => "MISSION",
    }
}

/// PX4 (main, sub) or ArduSub (number, 0) → our mode. One collision: PX4 POSCTL (3, 0) reads as
/// ArduSub AUTO → Mission.
pub(super) fn mode_from_main_sub(main: u32, sub: u32) -> Option<Mode> {
    match (main, sub) {
        (1, _) | (7, _) | (0, 0) | (19, 0) => Some(Mode::Manual),
        (2, _) | (16, 0) | (4, 3) => Some(Mode::Hold),
        (4, 4) | (4, 0) | (3, 0) => Some(Mode::Mission),
        _ => None,
    }
}

/// The standard flags, read when CUSTOM_MODE_ENABLED is not set (MAVProxy's `mode 4`).
pub(super) fn mode_from_base(base: MavModeFlag) -> Option<Mode> {
    if base.contains(MavModeFlag::MAV_MODE_FLAG_AUTO_ENABLED) {
        Some(Mode::Mission)
    } else if base.contains(MavModeFlag::MAV_MODE_FLAG_GUIDED_ENABLED) {
        Some(Mode::Hold)
    } else if base.contains(MavModeFlag::MAV_MODE_FLAG_MANUAL_INPUT_ENABLED) {
        Some(Mode::Manual)
    } else {
        None
    }
}

/// SET_MODE: custom_mode as PX4 packs it (≥ 1 << 16) or a small ArduSub number.
fn mode_from_set_mode(base: MavModeFlag, custom_mode: u32) -> Option<Mode> {
    if !base.contains(MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED) {
        return mode_from_base(base);
    }
    if custom_mode >= 1 << 16 {
        mode_from_main_sub((custom_mode >> 16) & 0xff, custom_mode >> 24)
    } else {
        mode_from_main_sub(custom_mode, 0)
    }
}

impl Core {
    /// The autopilot's answer as a MAV_RESULT; a refusal is told as STATUSTEXT.
    pub(super) fn set_mode(&mut self, m: Mode, by: &str) -> MavResult {
        match self.sim.autopilot_mut().set_mode(m) {
            Ok(()) => {
                self.report_state_changes();
                MavResult::MAV_RESULT_ACCEPTED
            }
            Err(e) => {
                tracing::warn!("{by}: mode {} refused: {e}", mode_name(m));
                self.statustext(MavSeverity::MAV_SEVERITY_WARNING, &clip(&format!("Mode {} refused: {e}", mode_name(m))));
                match e {
                    CommandError::Denied(_) => MavResult::MAV_RESULT_DENIED,
                    CommandError::Invalid(_) => MavResult::MAV_RESULT_FAILED,
                }
            }
        }
    }

    pub(super) fn handle_set_mode(&mut self, ep: EndpointId, src: (u8, u8), d: &SET_MODE_DATA) {
        // SET_MODE has no ACK of its own; ArduPilot answers with a COMMAND_ACK for "command" 11.
        let ack_as = SET_MODE_DATA::ID as u16;
        match mode_from_set_mode(d.base_mode, d.custom_mode) {
            Some(m) => {
                let r = self.set_mode(m, "SET_MODE");
                self.send_command_ack(ep, src, ack_as, r);
            }
            None => {
                tracing::warn!("SET_MODE base_mode {} custom_mode {:#x}: unsupported mode", d.base_mode.bits(), d.custom_mode);
                self.send_command_ack(ep, src, ack_as, MavResult::MAV_RESULT_UNSUPPORTED);
            }
        }
    }

    /// Arm and mode changes, whoever made them: told once, and a HEARTBEAT at once.
    pub(super) fn report_state_changes(&mut self) {
        let ap = self.sim.autopilot();
        let now = (ap.mode(), ap.armed());
        if now == self.last_state {
            return;
        }
        let (old_mode, old_armed) = self.last_state;
        self.last_state = now;
        if now.1 != old_armed {
            let t = if now.1 { "Armed" } else { "Disarmed" };
            tracing::info!("{t}");
            self.statustext(MavSeverity::MAV_SEVERITY_NOTICE, t);
        }
        if now.0 != old_mode {
            tracing::info!("mode {} -> {}", mode_name(old_mode), mode_name(now.0));
            self.statustext(MavSeverity::MAV_SEVERITY_NOTICE, &format!("Mode {}", mode_name(now.0)));
        }
        let hb = self.heartbeat();
        self.broadcast(&hb);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MODES: [Mode; 3] = [Mode::Manual, Mode::Hold, Mode::Mission];

    #[test]
    fn custom_mode_round_trip() {
        assert_eq!(custom_mode(Mode::Manual), 65_536);
        assert_eq!(custom_mode(Mode::Hold), 0x0304_0000);
        assert_eq!(custom_mode(Mode::Mission), 0x0404_0000);
        for m in MODES {
            // what we report is what we accept back, by SET_MODE and by DO_SET_MODE p2/p3
            assert_eq!(mode_from_set_mode(MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, custom_mode(m)), Some(m));
            let cm = custom_mode(m);
            assert_eq!(mode_from_main_sub((cm >> 16) & 0xff, cm >> 24), Some(m));
        }
    }

    #[test]
    fn px4_and_ardusub_numbers() {
        assert_eq!(mode_from_main_sub(4, 4), Some(Mode::Mission));
        assert_eq!(mode_from_main_sub(4, 0), Some(Mode::Mission));
        assert_eq!(mode_from_main_sub(3, 0), Some(Mode::Mission), "ArduSub AUTO (and PX4 POSCTL)");
        assert_eq!(mode_from_main_sub(4, 3), Some(Mode::Hold));
        assert_eq!(mode_from_main_sub(2, 0), Some(Mode::Hold));
        assert_eq!(mode_from_main_sub(16, 0), Some(Mode::Hold), "ArduSub POSHOLD");
        assert_eq!(mode_from_main_sub(1, 0), Some(Mode::Manual));
        assert_eq!(mode_from_main_sub(7, 0), Some(Mode::Manual), "PX4 STABILIZED");
        assert_eq!(mode_from_main_sub(0, 0), Some(Mode::Manual), "ArduSub STABILIZE");
        assert_eq!(mode_from_main_sub(19, 0), Some(Mode::Manual), "ArduSub MANUAL");
        assert_eq!(mode_from_main_sub(6, 0), None);
        assert_eq!(mode_from_main_sub(16, 1), None);
        // SET_MODE with a small number is ArduSub's
        assert_eq!(mode_from_set_mode(MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 19), Some(Mode::Manual));
    }

    #[test]
    fn base_mode_flags() {
        assert_eq!(base_mode(Mode::Manual, false).bits(), 1 | 16 | 64);
        assert_eq!(base_mode(Mode::Mission, true).bits(), 1 | 16 | 4 | 8 | 128);
        // without CUSTOM_MODE_ENABLED: AUTO beats GUIDED beats MANUAL_INPUT; SAFETY_ARMED is ignored
        assert_eq!(mode_from_base(MavModeFlag::from_bits_retain(29)), Some(Mode::Mission));
        assert_eq!(mode_from_set_mode(MavModeFlag::from_bits_retain(8 | 64), 0), Some(Mode::Hold));
        assert_eq!(mode_from_set_mode(MavModeFlag::from_bits_retain(128), 0), None);
    }
}
