#![allow(deprecated)] // GET_HOME_POSITION, REQUEST_AUTOPILOT_CAPABILITIES, ...: superseded, still sent
//! The command microservice: COMMAND_LONG and COMMAND_INT, each answered by one COMMAND_ACK to the
//! sender, then whatever the command asked for. Commands are read from the raw payload and matched
//! with `MavCmd::from_u16`, so an id the dialect does not know is ACKed UNSUPPORTED with its own
//! number instead of failing to decode (`docs/mavlink.md` §14). Parameters that are NaN, inf or out of
//! range are DENIED and reported naming the parameter ([`Core::reject`]).
//!
//! Supported: COMPONENT_ARM_DISARM (400), DO_SET_MODE (176, §7), MISSION_START (300),
//! DO_CHANGE_SPEED (178, §11), DO_SET_MISSION_CURRENT (224), GET_HOME_POSITION (410),
//! REQUEST_AUTOPILOT_CAPABILITIES (520), REQUEST_PROTOCOL_VERSION (519), REQUEST_MESSAGE (512), and
//! SET_MESSAGE_INTERVAL (511) / GET_MESSAGE_INTERVAL (510) on the link the command came on (§10).

use mavlink::MessageData;
use mavlink::dialects::common::*;
use num_traits::FromPrimitive;

use super::core::{COMPANION_COMPIDS, Core, is_companion};
use super::link::EndpointId;
use super::modes::{mode_from_base, mode_from_main_sub};
use super::send::clip;
use super::streams::IntervalError;
use crate::autopilot::{Mode, SpeedSetpoint};
use auv_mavlink::frame::{Frame, f32_at, i32_at, u16_at};

/// A COMMAND_LONG or COMMAND_INT as read from its payload (the id stays a number: it may be unknown).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Cmd {
    pub(super) command: u16,
    /// param1..7; COMMAND_INT's x and y as f32.
    pub(super) p: [f32; 7],
    pub(super) is_int: bool,
}

impl Cmd {
    /// The command in `frame`, if it is a COMMAND_LONG or COMMAND_INT.
    pub(super) fn read(frame: &Frame) -> Option<Cmd> {
        match frame.msgid {
            COMMAND_LONG_DATA::ID => {
                let p = frame.payload_padded(33);
                Some(Cmd { command: u16_at(&p, 28), p: std::array::from_fn(|i| f32_at(&p, 4 * i)), is_int: false })
            }
            COMMAND_INT_DATA::ID => {
                let p = frame.payload_padded(35);
                let ps = [
                    f32_at(&p, 0),
                    f32_at(&p, 4),
                    f32_at(&p, 8),
                    f32_at(&p, 12),
                    i32_at(&p, 16) as f32,
                    i32_at(&p, 20) as f32,
                    f32_at(&p, 24),
                ];
                Some(Cmd { command: u16_at(&p, 28), p: ps, is_int: true })
            }
            _ => None,
        }
    }

    fn kind(&self) -> &'static str {
        if self.is_int { "COMMAND_INT" } else { "COMMAND_LONG" }
    }
}

/// Accepted, with the messages to send after the ACK; or refused with this result (ACK only).
type Outcome = Result<Vec<MavMessage>, MavResult>;

fn accepted_if(r: MavResult) -> Outcome {
    if r == MavResult::MAV_RESULT_ACCEPTED { Ok(Vec::new()) } else { Err(r) }
}

/// An integral parameter (a message id, a mission sequence, a mode number).
pub(super) fn finite_int(v: f32) -> Option<i64> {
    (v.is_finite() && v.fract() == 0.0 && v.abs() < 1e9).then_some(v as i64)
}

impl Core {
    /// COMMAND_ACK built from raw bytes: `command` may be an id MavCmd cannot hold.
    pub(super) fn send_command_ack(&mut self, ep: EndpointId, src: (u8, u8), command: u16, result: MavResult) {
        let c = command.to_le_bytes();
        let payload = [c[0], c[1], result as u8, 0, 0, 0, 0, 0, src.0, src.1];
        let bytes = self.enc.encode_payload(COMMAND_ACK_DATA::ID, &payload);
        self.reply_bytes(ep, bytes);
    }

    pub(super) fn handle_command(&mut self, ep: EndpointId, src: (u8, u8), cmd: Cmd) {
        self.cmd_link = self.router.eps.get(&ep).map(|e| e.link);
        let outcome = self.command(src, &cmd);
        self.cmd_link = None;
        match outcome {
            Ok(msgs) => {
                self.send_command_ack(ep, src, cmd.command, MavResult::MAV_RESULT_ACCEPTED);
                for m in &msgs {
                    self.reply(ep, m);
                }
            }
            Err(r) => self.send_command_ack(ep, src, cmd.command, r),
        }
    }

    /// A required finite parameter (`idx` from 0), or DENIED naming it.
    fn need(&mut self, cmd: &Cmd, idx: usize) -> Result<f32, MavResult> {
        let v = cmd.p[idx];
        if v.is_finite() {
            Ok(v)
        } else {
            self.reject(&format!("{} {} param{} = {v}", cmd.kind(), cmd.command, idx + 1));
            Err(MavResult::MAV_RESULT_DENIED)
        }
    }

    /// Refuses `cmd` as DENIED, naming the parameter and why.
    fn deny(&mut self, cmd: &Cmd, why: std::fmt::Arguments<'_>) -> MavResult {
        self.reject(&format!("{} {} {why}", cmd.kind(), cmd.command));
        MavResult::MAV_RESULT_DENIED
    }

    fn command(&mut self, src: (u8, u8), cmd: &Cmd) -> Outcome {
        match MavCmd::from_u16(cmd.command) {
            Some(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM) => self.cmd_arm(cmd),
            Some(MavCmd::MAV_CMD_DO_SET_MODE) => self.cmd_set_mode(cmd),
            Some(MavCmd::MAV_CMD_MISSION_START) => self.cmd_mission_start(cmd),
            Some(MavCmd::MAV_CMD_DO_CHANGE_SPEED) => self.cmd_change_speed(src, cmd),
            Some(MavCmd::MAV_CMD_DO_SET_MISSION_CURRENT) => self.cmd_set_mission_current(cmd),
            Some(MavCmd::MAV_CMD_GET_HOME_POSITION) => Ok(vec![self.home_position()]),
            Some(MavCmd::MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES) => Ok(vec![self.autopilot_version()]),
            Some(MavCmd::MAV_CMD_REQUEST_PROTOCOL_VERSION) => Ok(vec![self.protocol_version()]),
            Some(MavCmd::MAV_CMD_REQUEST_MESSAGE) => self.cmd_request_message(cmd),
            Some(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL) => self.cmd_set_message_interval(src, cmd),
            Some(MavCmd::MAV_CMD_GET_MESSAGE_INTERVAL) => self.cmd_get_message_interval(cmd),
            _ => {
                tracing::info!("{} command {} from {}/{}: unsupported", cmd.kind(), cmd.command, src.0, src.1);
                Err(MavResult::MAV_RESULT_UNSUPPORTED)
            }
        }
    }

    fn cmd_arm(&mut self, cmd: &Cmd) -> Outcome {
        let p1 = self.need(cmd, 0)?;
        if p1 != 0.0 && p1 != 1.0 {
            return Err(self.deny(cmd, format_args!("param1 = {p1} (0 disarm, 1 arm)")));
        }
        let arm = p1 == 1.0;
        match self.sim.autopilot_mut().arm(arm) {
            Ok(()) => {
                self.report_state_changes();
                Ok(Vec::new())
            }
            Err(e) => {
                tracing::warn!("{} refused: {e}", if arm { "arm" } else { "disarm" });
                self.statustext(MavSeverity::MAV_SEVERITY_WARNING, &clip(&format!("{} refused: {e}", if arm { "Arm" } else { "Disarm" })));
                Err(MavResult::MAV_RESULT_DENIED)
            }
        }
    }

    /// p1 base mode; with CUSTOM_MODE_ENABLED p2/p3 are the PX4 main/sub mode or an ArduSub number (§7).
    fn cmd_set_mode(&mut self, cmd: &Cmd) -> Outcome {
        let p1 = self.need(cmd, 0)?;
        // The flags are the low byte (`as` saturates, so a negative p1 has none).
        let base = MavModeFlag::from_bits_retain(p1 as u32 as u8);
        let mode = if base.contains(MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED) {
            let p2 = self.need(cmd, 1)?;
            let Some(main) = finite_int(p2).filter(|v| *v >= 0) else {
                return Err(self.deny(cmd, format_args!("param2 = {p2} (custom main mode)")));
            };
            let sub = finite_int(cmd.p[2]).filter(|v| *v >= 0).unwrap_or(0);
            mode_from_main_sub(main as u32, sub as u32)
        } else {
            mode_from_base(base)
        };
        match mode {
            Some(m) => accepted_if(self.set_mode(m, cmd.kind())),
            None => {
                tracing::warn!("DO_SET_MODE {:?}: no such mode on this vehicle", &cmd.p[..3]);
                Err(MavResult::MAV_RESULT_UNSUPPORTED)
            }
        }
    }

    /// p1 first item (0: carry on from the current item, > 0: start at that item), p2 last item
    /// (checked, not enforced: the mission runs to its end). Both must be integers 0..=65535 and are
    /// DENIED otherwise: a sequence is a u16, and `65 537 as u16` would silently start at item 1
    /// (negative values and 1e9 are DENIED too, not taken as "no item"; NaN is "not set": 0).
    fn cmd_mission_start(&mut self, cmd: &Cmd) -> Outcome {
        // NaN is "not set" in the command protocol (MAVSDK sends it for unused params): the default 0
        let p1 = if cmd.p[0].is_nan() { 0.0 } else { self.need(cmd, 0)? };
        let p2 = if cmd.p[1].is_nan() { 0.0 } else { self.need(cmd, 1)? };
        let seq = |v: f32| finite_int(v).filter(|v| (0..=i64::from(u16::MAX)).contains(v)).map(|v| v as u16);
        let Some(first) = seq(p1) else {
            return Err(self.deny(cmd, format_args!("param1 = {p1} (first item, 0..=65535)")));
        };
        if seq(p2).is_none() {
            return Err(self.deny(cmd, format_args!("param2 = {p2} (last item, 0..=65535)")));
        }
        if first > 0
            && let Err(e) = self.sim.autopilot_mut().set_current(first)
        {
            return Err(self.deny(cmd, format_args!("param1 = {first}: {e}")));
        }
        accepted_if(self.set_mode(Mode::Mission, cmd.kind()))
    }

    /// From this vehicle's companion ([`is_companion`]) a speed setpoint (and a lockstep release);
    /// from a companion component of another system DENIED and counted as a refused setpoint (as
    /// SET_ATTITUDE_TARGET from it is: it claims the companion's role, which only ours has); from
    /// anyone else (a ground station) the cruise speed.
    fn cmd_change_speed(&mut self, src: (u8, u8), cmd: &Cmd) -> Outcome {
        let p1 = self.need(cmd, 0)?;
        let p2 = self.need(cmd, 1)?;
        if p1 != 0.0 && p1 != 1.0 {
            return Err(self.deny(cmd, format_args!("param1 = {p1} (speed type: 0 air, 1 ground)")));
        }
        if p2 == -1.0 || p2 == -2.0 {
            return Ok(Vec::new()); // no change
        }
        if p2 <= 0.0 || p2 > 10.0 {
            return Err(self.deny(cmd, format_args!("param2 = {p2} m/s (0 < speed <= 10)")));
        }
        if COMPANION_COMPIDS.contains(&src.1) && !self.has_speed_authority(src) {
            self.setpoint_refused(if cmd.is_int { "DO_CHANGE_SPEED (COMMAND_INT)" } else { "DO_CHANGE_SPEED (COMMAND_LONG)" }, src);
            return Err(MavResult::MAV_RESULT_DENIED);
        }
        if self.has_speed_authority(src) {
            let now = self.now_us();
            self.sim.autopilot_mut().companion_setpoint(SpeedSetpoint::SpeedMps(f64::from(p2)), now);
            self.companion_setpoint_arrived();
            self.lockstep.release();
            return Ok(Vec::new());
        }
        match self.sim.autopilot_mut().set_cruise_speed(f64::from(p2)) {
            Ok(()) => {
                tracing::info!("cruise speed set to {p2} m/s by {}/{}", src.0, src.1);
                Ok(Vec::new())
            }
            Err(e) => Err(self.deny(cmd, format_args!("param2 = {p2}: {e}"))),
        }
    }

    fn cmd_set_mission_current(&mut self, cmd: &Cmd) -> Outcome {
        let p1 = self.need(cmd, 0)?;
        let Some(seq) = finite_int(p1).filter(|v| (0..=i64::from(u16::MAX)).contains(v)) else {
            return Err(self.deny(cmd, format_args!("param1 = {p1} (mission sequence)")));
        };
        match self.sim.autopilot_mut().set_current(seq as u16) {
            Ok(()) => Ok(vec![self.mission_current()]),
            Err(e) => Err(self.deny(cmd, format_args!("param1 = {seq}: {e}"))),
        }
    }

    fn cmd_request_message(&mut self, cmd: &Cmd) -> Outcome {
        let p1 = self.need(cmd, 0)?;
        let Some(mid) = finite_int(p1).filter(|v| *v >= 0) else {
            return Err(self.deny(cmd, format_args!("param1 = {p1} (message id)")));
        };
        match self.build(mid as u32) {
            Some(m) => Ok(vec![m]),
            None => {
                tracing::info!("REQUEST_MESSAGE {mid}: not provided by this vehicle");
                Err(MavResult::MAV_RESULT_UNSUPPORTED)
            }
        }
    }

    fn cmd_set_message_interval(&mut self, src: (u8, u8), cmd: &Cmd) -> Outcome {
        let p1 = self.need(cmd, 0)?;
        let p2 = self.need(cmd, 1)?;
        let Some(mid) = finite_int(p1).filter(|v| *v >= 0) else {
            return Err(self.deny(cmd, format_args!("param1 = {p1} (message id)")));
        };
        let now = self.now_us();
        let link = self.cmd_link;
        let from_companion = is_companion(self.sysid, src);
        match self.streams.set_interval(link, mid, p2, now, from_companion) {
            Ok((interval, true)) => {
                tracing::info!(
                    "message {mid} interval on link {}: {interval:?} µs, not {p2} µs as {}/{} asked: held at the rate its companion asked for",
                    link.unwrap_or(0),
                    src.0,
                    src.1
                );
                Ok(Vec::new())
            }
            Ok((interval, false)) => {
                tracing::info!("message {mid} interval on link {}: {interval:?} µs (requested by {}/{})", link.unwrap_or(0), src.0, src.1);
                Ok(Vec::new())
            }
            Err(IntervalError::NotAStream) => {
                tracing::info!("SET_MESSAGE_INTERVAL {mid}: not a stream of this vehicle");
                Err(MavResult::MAV_RESULT_UNSUPPORTED)
            }
            Err(IntervalError::BadInterval) => Err(self.deny(cmd, format_args!("param2 = {p2} µs (-1, 0 or > 0)"))),
        }
    }

    fn cmd_get_message_interval(&mut self, cmd: &Cmd) -> Outcome {
        let p1 = self.need(cmd, 0)?;
        let mid = finite_int(p1).unwrap_or(-1);
        let interval_us = self.streams.interval(self.cmd_link, mid);
        Ok(vec![MavMessage::MESSAGE_INTERVAL(MESSAGE_INTERVAL_DATA { interval_us, message_id: mid.clamp(0, 65535) as u16 })])
    }
}

#[cfg(test)]
mod tests {
    use super::super::stats::LinkStats;
    use super::*;
    use auv_mavlink::frame::{Encoder, FrameScanner};

    const GCS: (u8, u8) = (255, 190);
    const COMPANION: (u8, u8) = (1, 191);

    fn long(command: u16, p: [f32; 7]) -> Cmd {
        Cmd { command, p, is_int: false }
    }

    fn on_link_0(core: &mut Core, src: (u8, u8), cmd: Cmd) -> Outcome {
        core.cmd_link = Some(0);
        let r = core.command(src, &cmd);
        core.cmd_link = None;
        r
    }

    fn frame_of(msg: &MavMessage, patch: impl FnOnce(&mut [u8]), len: usize) -> Frame {
        let raw = Encoder::new(255, 190).encode_patched(msg, len, patch);
        let mut out = Vec::new();
        FrameScanner::new().push_datagram(&raw, &LinkStats::default(), &mut out);
        out.remove(0)
    }

    #[test]
    fn read_from_the_raw_payload_even_for_unknown_ids() {
        let m = MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            param1: 1.0,
            param7: 7.5,
            target_system: 1,
            target_component: 1,
            ..Default::default()
        });
        let f = frame_of(&m, |p| p[28..30].copy_from_slice(&31_000u16.to_le_bytes()), 33);
        assert_eq!(Cmd::read(&f), Some(long(31_000, [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 7.5])));
        let m = MavMessage::COMMAND_INT(COMMAND_INT_DATA {
            command: MavCmd::MAV_CMD_DO_CHANGE_SPEED,
            param2: 1.5,
            x: -1_218_000_000,
            y: 7,
            z: 3.0,
            ..Default::default()
        });
        let c = Cmd::read(&frame_of(&m, |_| {}, 35)).expect("a command");
        assert_eq!((c.command, c.is_int), (178, true));
        assert_eq!(c.p, [0.0, 1.5, 0.0, 0.0, -1_218_000_000.0, 7.0, 3.0]);
        assert_eq!(Cmd::read(&frame_of(&MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()), |_| {}, 9)), None);
    }

    #[test]
    fn dispatch_results() {
        let mut core = Core::for_tests(1);
        let nan = f32::NAN;
        assert_eq!(on_link_0(&mut core, GCS, long(31_000, [0.0; 7])), Err(MavResult::MAV_RESULT_UNSUPPORTED));
        assert_eq!(on_link_0(&mut core, GCS, long(400, [nan, 0., 0., 0., 0., 0., 0.])), Err(MavResult::MAV_RESULT_DENIED));
        assert_eq!(on_link_0(&mut core, GCS, long(400, [2.0, 0., 0., 0., 0., 0., 0.])), Err(MavResult::MAV_RESULT_DENIED));
        assert_eq!(core.stats.snapshot().rejected_inputs, 2, "each refusal names its parameter once");
        assert_eq!(on_link_0(&mut core, GCS, long(400, [1.0, 0., 0., 0., 0., 0., 0.])), Ok(vec![]));
        assert!(core.sim.autopilot().armed());
        // Hold by PX4 custom mode; Mission refused without a mission; a mode number nobody has
        assert_eq!(on_link_0(&mut core, GCS, long(176, [1.0, 4.0, 3.0, 0., 0., 0., 0.])), Ok(vec![]));
        assert_eq!(core.sim.autopilot().mode(), Mode::Hold);
        assert_eq!(on_link_0(&mut core, GCS, long(176, [1.0, 4.0, 4.0, 0., 0., 0., 0.])), Err(MavResult::MAV_RESULT_DENIED));
        assert_eq!(on_link_0(&mut core, GCS, long(176, [1.0, 6.0, 0.0, 0., 0., 0., 0.])), Err(MavResult::MAV_RESULT_UNSUPPORTED));
        // DO_CHANGE_SPEED: -1 is "no change"; a companion's releases the lockstep tick
        assert_eq!(on_link_0(&mut core, GCS, long(178, [1.0, -1.0, -1.0, 0., 0., 0., 0.])), Ok(vec![]));
        assert_eq!(on_link_0(&mut core, GCS, long(178, [1.0, 11.0, -1.0, 0., 0., 0., 0.])), Err(MavResult::MAV_RESULT_DENIED));
        assert!(!core.lockstep.released());
        assert_eq!(on_link_0(&mut core, COMPANION, long(178, [1.0, 1.5, -1.0, 0., 0., 0., 0.])), Ok(vec![]));
        assert!(core.lockstep.released());
    }

    /// DO_CHANGE_SPEED from compid 191 of system 2 is not our companion: a check of the compid
    /// alone would accept it, set the speed setpoint and release the lockstep tick, with nothing
    /// counted. It is DENIED and counted as a refused setpoint, as COMMAND_LONG and as COMMAND_INT.
    #[test]
    fn do_change_speed_from_another_systems_companion_is_denied() {
        let mut core = Core::for_tests(1);
        let cruise0 = core.sim.autopilot().cruise_speed_mps();
        for (src, is_int) in [((2, 191), false), ((2, 191), true), ((2, 194), false), ((255, 191), true)] {
            let cmd = Cmd { command: 178, p: [1.0, 1.5, -1.0, 0., 0., 0., 0.], is_int };
            assert_eq!(on_link_0(&mut core, src, cmd), Err(MavResult::MAV_RESULT_DENIED), "{src:?} int {is_int}");
        }
        assert!(core.sim.autopilot().last_companion_setpoint().is_none(), "no speed setpoint taken");
        assert!(!core.lockstep.released(), "no tick released");
        assert_eq!(core.sim.autopilot().cruise_speed_mps(), cruise0, "nor the cruise speed changed");
        let s = core.stats.snapshot();
        assert_eq!((s.setpoints_refused, s.rejected_inputs), (4, 0), "{s:?}");
        // this vehicle's companion still sets it, by either command
        let int = Cmd { command: 178, p: [1.0, 1.5, -1.0, 0., 0., 0., 0.], is_int: true };
        assert_eq!(on_link_0(&mut core, (1, 192), int), Ok(vec![]));
        assert!(core.lockstep.released());
        assert!(core.sim.autopilot().last_companion_setpoint().is_some());
    }

    /// The one rule (`core::is_companion`) every path asks.
    #[test]
    fn the_companion_rule_needs_this_system_and_a_companion_compid() {
        assert!(is_companion(1, (1, 191)) && is_companion(1, (1, 194)));
        assert!(!is_companion(1, (2, 191)) && !is_companion(1, (1, 190)) && !is_companion(1, (1, 195)) && !is_companion(2, (1, 191)));
    }

    #[test]
    fn mission_start_denies_items_that_are_not_a_sequence() {
        let mut core = Core::for_tests(1);
        let items = crate::vehicle::wpl::load_wpl(std::path::Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../params/missions/adcp_sss.waypoints"
        )))
        .expect("the Table 1 mission");
        let n = items.len();
        core.sim.autopilot_mut().set_mission(items);
        assert_eq!(on_link_0(&mut core, GCS, long(400, [1.0, 0., 0., 0., 0., 0., 0.])), Ok(vec![]));
        let start = |p1: f32, p2: f32| long(300, [p1, p2, 0., 0., 0., 0., 0.]);
        let seq0 = core.sim.autopilot().current_seq();
        // 65 537 was `as u16` = item 1, and 1e9 / infinite / negative counted as "no item": all ACCEPTED
        for (p1, p2) in [
            (65_537.0, 0.0),
            (1e9, 0.0),
            (-1.0, 0.0),
            (f32::INFINITY, 0.0),
            (1.5, 0.0),
            (0.0, 65_537.0),
            (0.0, 1e9),
            (0.0, -1.0),
            (0.0, f32::NEG_INFINITY),
        ] {
            assert_eq!(on_link_0(&mut core, GCS, start(p1, p2)), Err(MavResult::MAV_RESULT_DENIED), "p1 {p1}, p2 {p2}");
            assert_ne!(core.sim.autopilot().mode(), Mode::Mission, "p1 {p1}, p2 {p2}");
            assert_eq!(core.sim.autopilot().current_seq(), seq0, "p1 {p1}: current item untouched");
        }
        assert_eq!(core.stats.snapshot().rejected_inputs, 9, "each refusal is counted and names its parameter");
        // beyond the mission: DENIED by the mission itself
        assert_eq!(on_link_0(&mut core, GCS, start(n as f32, 0.0)), Err(MavResult::MAV_RESULT_DENIED));
        // what clients send: 0, 0 and a real item
        assert_eq!(on_link_0(&mut core, GCS, start(2.0, 0.0)), Ok(vec![]));
        assert_eq!((core.sim.autopilot().mode(), core.sim.autopilot().current_seq()), (Mode::Mission, 2));
        assert_ne!(seq0, 2);
        assert_eq!(on_link_0(&mut core, GCS, start(0.0, 0.0)), Ok(vec![]));
        // NaN is "not set" (MAVSDK's unused params): the defaults, accepted
        assert_eq!(on_link_0(&mut core, GCS, start(f32::NAN, f32::NAN)), Ok(vec![]));
    }

    #[test]
    fn requests_answer_with_the_message_after_the_ack() {
        let mut core = Core::for_tests(1);
        let hb = on_link_0(&mut core, GCS, long(512, [HEARTBEAT_DATA::ID as f32, 0., 0., 0., 0., 0., 0.])).expect("accepted");
        assert!(matches!(hb.as_slice(), [MavMessage::HEARTBEAT(_)]));
        assert_eq!(on_link_0(&mut core, GCS, long(512, [9_999.0, 0., 0., 0., 0., 0., 0.])), Err(MavResult::MAV_RESULT_UNSUPPORTED));
        assert_eq!(on_link_0(&mut core, GCS, long(512, [0.5, 0., 0., 0., 0., 0., 0.])), Err(MavResult::MAV_RESULT_DENIED));
        assert!(matches!(on_link_0(&mut core, GCS, long(410, [0.0; 7])).as_deref(), Ok([MavMessage::HOME_POSITION(_)])));
        assert!(matches!(on_link_0(&mut core, GCS, long(520, [0.0; 7])).as_deref(), Ok([MavMessage::AUTOPILOT_VERSION(_)])));
    }

    #[test]
    fn message_intervals_are_per_link_and_answered() {
        let mut core = Core::for_tests(1);
        let att = ATTITUDE_DATA::ID as f32;
        let interval = |core: &mut Core| match on_link_0(core, GCS, long(510, [att, 0., 0., 0., 0., 0., 0.])).as_deref() {
            Ok([MavMessage::MESSAGE_INTERVAL(d)]) => d.interval_us,
            other => panic!("{other:?}"),
        };
        assert_eq!(interval(&mut core), 100_000);
        assert_eq!(on_link_0(&mut core, GCS, long(511, [att, 20_000.0, 0., 0., 0., 0., 0.])), Ok(vec![]));
        assert_eq!(interval(&mut core), 20_000);
        assert_eq!(on_link_0(&mut core, GCS, long(511, [att, -1.0, 0., 0., 0., 0., 0.])), Ok(vec![]));
        assert_eq!(interval(&mut core), -1);
        assert_eq!(on_link_0(&mut core, GCS, long(511, [att, -5.0, 0., 0., 0., 0., 0.])), Err(MavResult::MAV_RESULT_DENIED));
        assert_eq!(on_link_0(&mut core, GCS, long(511, [9_999.0, 0.0, 0., 0., 0., 0., 0.])), Err(MavResult::MAV_RESULT_UNSUPPORTED));
        // the link of the command decides; without one there is no stream to change
        assert_eq!(core.command(GCS, &long(511, [att, 0.0, 0., 0., 0., 0., 0.])), Err(MavResult::MAV_RESULT_UNSUPPORTED));
    }
}
