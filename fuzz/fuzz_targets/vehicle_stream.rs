//! The vehicle (auv-sitl's core) fed byte streams as from its links: per endpoint the frame scanner
//! (stream mode), then the router (signing check, route learning, forwarding) and the command,
//! mode, mission, parameter, setpoint, stream and lockstep handlers, with control periods between.
//!
//! Input: byte 0 configures the vehicle (bits 0-1: 1..=4 endpoints on two links; bit 2 signing with
//! a fixed key, bit 3 unsigned frames allowed; bit 4 lockstep). Then records `[tag][len][len bytes]`:
//! tag bits 0-1 pick the endpoint, bit 6 reconnects it first (its peer goes, a new one comes), the
//! bytes are pushed to it, and bit 7 runs one control period after (at most [`MAX_PERIODS`] an
//! input). Invariants ([`VehicleHarness::check`]): every frame sent to an endpoint is one whole
//! frame, the vehicle's own frames are CRC-valid and decode (the ACKs echoing a request's raw ids
//! aside), the route table stays bounded.
#![no_main]

use auv_sitl::vehicle::fuzzing::{HarnessOptions, VehicleHarness};
use libfuzzer_sys::fuzz_target;

/// Control periods per input: each is two RK4 steps, the autopilot and the streams (~20 µs).
const MAX_PERIODS: usize = 32;

fuzz_target!(|data: &[u8]| {
    let Some((&c, mut rest)) = data.split_first() else { return };
    let opts = HarnessOptions { ports: 1 + usize::from(c & 3), signing: c & 4 != 0, allow_unsigned: c & 8 != 0, lockstep: c & 0x10 != 0 };
    let mut v = VehicleHarness::new(opts).expect("the vehicle");
    let mut periods = 0;
    while let Some((&tag, r)) = rest.split_first() {
        let Some((&len, r)) = r.split_first() else { break };
        let (bytes, r) = r.split_at(usize::from(len).min(r.len()));
        rest = r;
        let port = usize::from(tag & 3);
        if tag & 0x40 != 0 {
            v.reconnect(port);
        }
        v.push(port, bytes);
        if tag & 0x80 != 0 && periods < MAX_PERIODS {
            periods += 1;
            if !v.advance() {
                break;
            }
        }
        if let Err(e) = v.check() {
            panic!("{e}");
        }
    }
});
