//! MAVLink pieces that both programs of the workspace (`auvspeed run`, the companion, and `auv-sitl`,
//! the vehicle) need, kept in one crate so that the two speak the parameter protocol and write logs
//! the same way.
//!
//! | module | what |
//! |---|---|
//! | [`frame`] | v1/v2 frame scanner (byte-level resync, counts CRC errors, unknown ids, garbage, truncation; unknown ids pass for forwarding), the received [`frame::Frame`] with its raw bytes, and the MAVLink 2 [`frame::Encoder`] (patched payloads, optional signing) |
//! | [`geo`] | longitudes wrapped into (−180°, 180°] ([`geo::wrap_lon_deg`]), as the vehicle places waypoints and the companion's preview reads them |
//! | [`gcs`] | a small async ground station on tokio UDP (learn the vehicle's address, send/receive, mission upload, COMMAND_LONG with ACK), used by `auvspeed demo`, the integration tests and the UDP bench |
//! | [`signing`] | MAVLink 2 signing on raw frames: [`signing::Signer`] (strictly increasing wall-clock timestamps) and [`signing::Verifier`] (per-stream replay check) |
//! | [`link_url`] | link URLs (`udpin:` `udpout:` `tcpin:` `tcpout:` `serial:`) with typed errors naming the bad part ([`LinkUrl`], [`UrlError`]) |
//! | [`backoff`] | reconnection back-off ([`Backoff`]: doubling from a minimum to a maximum, reset when a link is up) |
//! | [`params`] | the declarative parameter table ([`param_table!`], [`ParamDef`]: name, unit, range, default, live or at the next start) and its values ([`ParamSet`]), with the same API as `auv-sitl`'s `autopilot::params` (`len, is_empty, def, index_of, get, set`) over any `&'static [ParamDef]` |
//! | [`parm`] | ArduPilot / MAVProxy `.parm` files (`NAME VALUE`, `#` comments, Mission Planner commas); every error names the line |
//! | [`param_proto`] | `param_id` encoding (≤ 16 chars, no NUL at exactly 16), PARAM_VALUE building and a small server for PARAM_REQUEST_LIST / PARAM_REQUEST_READ / PARAM_SET |
//! | [`servo`] | SERVO_OUTPUT_RAW scaling both ways: fins `1500 + 500·δ/30°` µs, thrust `1000 + 1000·T/2000 N` µs, clamped to 1000..2000 (the vehicle encodes, the companion decodes) |
//! | [`signing_key`] | MAVLink 2 signing key files (`--signing-key`): 64 hex digits or 32 raw bytes |
//! | [`ftp`] | the immediate MAVLink FTP NAK of a component without files (no 11 s MAVProxy stall) |
//! | [`input`] | input files read with a bound on their size (16 MiB: `/dev/zero` is refused, not read until out of memory) |
//! | [`shipped`] | the files a program ships with (`params/…`) found outside the repository root ([`shipped::resolve`]), and errors printed with the hint of a missing default they name ([`shipped::report_error`]) |
//! | [`tlog`] | MAVProxy-compatible `.tlog` writer and reader (8-byte big-endian µs timestamp + raw frame; the low 2 bits carry a link number) |
//!
//! Everything is REAL32 on the wire (see `docs/mavlink.md` §8: integer
//! encodings differ between MAVSDK and pymavlink; floats do not).

pub mod backoff;
pub mod frame;
pub mod ftp;
pub mod gcs;
pub mod geo;
pub mod input;
pub mod link_url;
pub mod param_proto;
pub mod params;
pub mod parm;
pub mod servo;
pub mod shipped;
pub mod signing;
pub mod signing_key;
pub mod tlog;

pub use backoff::Backoff;
pub use link_url::{LinkUrl, Scheme, UrlError, UrlErrorKind};
pub use param_proto::{ParamIdError, ParamReply, decode_param_id, encode_param_id, param_value, serve_param_message, serve_param_set_raw};
pub use params::{ParamDef, ParamError, ParamSet, markdown_table, validate_table};
pub use parm::{ParmEntry, ParmError, ParmErrorKind, parse_parm};
pub use signing_key::{parse_signing_key, read_signing_key};
pub use tlog::{TlogRecord, TlogWriter, read_tlog};
