//! The one MAVLink FTP answer a component without a file system gives: a NAK, at once. MAVProxy's
//! `param fetch` tries FTP (`@PARAM/param.pck`) first and waits ~11 s for timeouts before it falls back
//! to PARAM_REQUEST_LIST; an immediate NAK makes it fall back straight away
//! (`docs/mavlink.md` §4, §8).

use mavlink::dialects::common::{FILE_TRANSFER_PROTOCOL_DATA, MavMessage};

/// FTP opcode NAK.
const OP_NAK: u8 = 129;
/// FTP error codes.
const ERR_UNKNOWN_COMMAND: u8 = 7;
const ERR_FILE_NOT_FOUND: u8 = 10;

/// The NAK payload for the FTP request payload `req`: seq + 1, same session, opcode NAK, size 1,
/// req_opcode echoed, data[0] = FileNotFound for OpenFileRO / OpenFileWO / CreateFile (4 / 6 / 11),
/// UnknownCommand otherwise.
pub fn nak_payload(req: &[u8; 251]) -> [u8; 251] {
    let opcode = req[3];
    let mut p = [0u8; 251];
    let seq = u16::from_le_bytes([req[0], req[1]]).wrapping_add(1);
    p[0..2].copy_from_slice(&seq.to_le_bytes());
    p[2] = req[2];
    p[3] = OP_NAK;
    p[4] = 1;
    p[5] = opcode;
    p[12] = if matches!(opcode, 4 | 6 | 11) { ERR_FILE_NOT_FOUND } else { ERR_UNKNOWN_COMMAND };
    p
}

/// The NAK message answering `req`, addressed to its sender `to` = (sysid, compid).
pub fn nak(req: &FILE_TRANSFER_PROTOCOL_DATA, to: (u8, u8)) -> MavMessage {
    MavMessage::FILE_TRANSFER_PROTOCOL(FILE_TRANSFER_PROTOCOL_DATA {
        target_network: 0,
        target_system: to.0,
        target_component: to.1,
        payload: nak_payload(&req.payload),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn open_is_file_not_found_and_others_unknown_command() {
        let mut req = [0u8; 251];
        req[0..2].copy_from_slice(&41u16.to_le_bytes());
        req[2] = 3; // session
        req[3] = 4; // OpenFileRO
        let p = nak_payload(&req);
        assert_eq!((u16::from_le_bytes([p[0], p[1]]), p[2], p[3], p[4], p[5], p[12]), (42, 3, 129, 1, 4, 10));
        req[3] = 1; // ResetSessions... anything else
        assert_eq!(nak_payload(&req)[12], 7);
    }
}
