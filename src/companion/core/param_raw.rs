//! PARAM_SET frames the dialect cannot decode, answered as the vehicle answers them: the shared
//! `auv_mavlink::serve_param_set_raw` (`docs/mavlink.md` §8).

use mavlink::MessageData;
use mavlink::dialects::common::{MavMessage, PARAM_SET_DATA};

use super::{COMPANION_COMPID, Core};

impl Core {
    /// A CRC-valid frame whose payload the dialect rejects, from `from` = (sysid, compid). A PARAM_SET
    /// addressed to us whose param_type is no MAV_PARAM_TYPE sets nothing (its value bytes cannot be
    /// read without a type); the sender gets PARAM_ERROR MAV_PARAM_ERROR_TYPE_UNSUPPORTED and the
    /// value in force, instead of no answer and a GCS retrying until it gives up. True if answered.
    pub fn on_undecodable(&mut self, msg_id: u32, from: (u8, u8), payload: &[u8], out: &mut Vec<MavMessage>) -> bool {
        if msg_id != PARAM_SET_DATA::ID {
            return false;
        }
        let Some(reply) = auv_mavlink::serve_param_set_raw(&self.params, (self.sysid, COMPANION_COMPID), from, payload) else {
            return false;
        };
        self.stats.param_requests += 1;
        self.stats.param_sets_refused += 1;
        if let Some(why) = &reply.refused {
            tracing::warn!("from {}/{}: {why}", from.0, from.1);
        }
        out.extend(reply.error.map(MavMessage::PARAM_ERROR));
        out.extend(reply.values.into_iter().map(MavMessage::PARAM_VALUE));
        true
    }
}

#[cfg(test)]
mod tests {
    use mavlink::dialects::common::{MavParamError, MavParamType, PARAM_SET_DATA};
    use mavlink::types::CharArray;

    use super::*;
    use crate::companion::core::CoreConfig;
    use crate::companion::estimator::PassThrough;
    use crate::params;
    use crate::speed::StrategyKind;

    /// The payload of a PARAM_SET of `name` = `v` with param_type byte `ptype`.
    fn param_set(name: &str, v: f32, target: (u8, u8), ptype: u8) -> Vec<u8> {
        let m = MavMessage::PARAM_SET(PARAM_SET_DATA {
            param_value: v,
            target_system: target.0,
            target_component: target.1,
            param_id: CharArray::from(name),
            param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
        });
        let mut p = [0u8; 255];
        let n = mavlink::Message::ser(&m, mavlink::MavlinkVersion::V2, &mut p);
        let mut p = p[..n.max(23)].to_vec();
        p[22] = ptype;
        p
    }

    #[test]
    fn a_param_set_of_unknown_type_gets_param_error_and_the_value_in_force() {
        let cfg = CoreConfig { sysid: Some(1), strategy: StrategyKind::Pid, output: super::super::OutputMode::Thrust, lockstep: false };
        let mut c = Core::new(cfg, params::defaults(), Box::new(PassThrough::default())).unwrap();
        let before = c.params.clone();
        let mut out = Vec::new();
        assert!(c.on_undecodable(PARAM_SET_DATA::ID, (255, 190), &param_set("SPD_CRUISE", 3.0, (1, 191), 0), &mut out));
        let [MavMessage::PARAM_ERROR(e), MavMessage::PARAM_VALUE(v)] = &out[..] else { panic!("{out:?}") };
        assert_eq!((e.error, e.target_system, e.target_component), (MavParamError::MAV_PARAM_ERROR_TYPE_UNSUPPORTED, 255, 190));
        assert_eq!(e.param_id.to_str(), Ok("SPD_CRUISE"));
        assert_eq!((v.param_id.to_str(), v.param_value), (Ok("SPD_CRUISE"), 2.0), "the value in force");
        assert_eq!(c.params, before, "nothing set");
        assert_eq!((c.stats().param_requests, c.stats().param_sets_refused), (1, 1));
        // not ours (the autopilot's, or another system's), or not a PARAM_SET: not answered
        out.clear();
        assert!(!c.on_undecodable(PARAM_SET_DATA::ID, (255, 190), &param_set("SPD_CRUISE", 3.0, (1, 1), 0), &mut out));
        assert!(!c.on_undecodable(PARAM_SET_DATA::ID, (255, 190), &param_set("SPD_CRUISE", 3.0, (2, 191), 0), &mut out));
        assert!(!c.on_undecodable(44, (255, 190), &[0; 9], &mut out));
        assert!(out.is_empty());
    }
}
