//! The MAVLink side of auv-sitl: links, an ArduPilot-style router, the command, mission and parameter
//! protocols, telemetry streams, and the pacing of the simulation (real time, `--speedup N|max`,
//! `--lockstep`). It follows the conformance checklist of `docs/mavlink.md` §16.
//!
//! # Identity
//! sysid `--sysid` (1), compid 1 (MAV_COMP_ID_AUTOPILOT1); the DVL speaks as compid 158
//! (MAV_COMP_ID_PERIPHERAL), ODOMETRY and DISTANCE_SENSOR per ping and no heartbeat (`dvl_out.rs`,
//! `docs/mavlink.md` §10.1). HEARTBEAT at 1 Hz of **wall** time (so
//! MAVSDK's 3 s connection timeout holds even when lockstep runs slower than real time) and at once on
//! every arm/mode change: `type` SUBMARINE (12), `autopilot` PX4 (12), `base_mode`
//! CUSTOM_MODE_ENABLED | STABILIZE (| MANUAL_INPUT in Manual, | AUTO | GUIDED in Hold/Mission)
//! | SAFETY_ARMED when armed, `system_status` STANDBY disarmed / ACTIVE armed. Everything is sent as
//! MAVLink 2 from the first byte; MAVLink 1 is accepted.
//!
//! # Mode scheme (PX4 custom_mode, chosen because MAVSDK has no ArduSub table, `docs/mavlink.md` §3, §7)
//! | mode | HEARTBEAT.custom_mode | accepted DO_SET_MODE p1 / p2 / p3 and SET_MODE.custom_mode |
//! |---|---|---|
//! | Manual | `1<<16` = 65536 (PX4 MANUAL) | p2 = 1 (PX4 MANUAL / ArduSub ACRO), 7 (PX4 STABILIZED), 0 (ArduSub STABILIZE), 19 (ArduSub MANUAL) |
//! | Hold | `0x03040000` (PX4 AUTO + LOITER "Hold") | p2 = 4, p3 = 3; p2 = 2 (ALTCTL / ArduSub ALT_HOLD); p2 = 16 (ArduSub POSHOLD) |
//! | Mission | `0x04040000` (PX4 AUTO + MISSION) | p2 = 4, p3 = 4 (MAVSDK `start_mission()`, pymavlink `set_mode('MISSION')` with the px4 map); p2 = 4, p3 = 0; p2 = 3, p3 = 0 (ArduSub AUTO, as MAVProxy `mode AUTO` sends it) |
//!
//! p1 must have CUSTOM_MODE_ENABLED (1); its SAFETY_ARMED bit is ignored (arming is command 400).
//! Without that bit, the standard base-mode flags are read: AUTO_ENABLED → Mission, GUIDED_ENABLED →
//! Hold, MANUAL_INPUT_ENABLED → Manual. A SET_MODE message (id 11) carries the same either as a PX4
//! custom_mode (main mode in bits 16..23, sub mode in 24..31) or as a small ArduSub number. The one
//! collision: PX4 POSCTL (main 3, no sub mode) is read as ArduSub AUTO → Mission. Anything else →
//! COMMAND_ACK UNSUPPORTED.
//!
//! # SERVO_OUTPUT_RAW scaling (what the companion decodes)
//! - servo1 = rudder: `1500 + 500·δr/30°` µs (1000 = −30°, 2000 = +30°; positive = the plant's δr sign);
//! - servo2 = stern plane: `1500 + 500·δs/30°` µs, same convention;
//! - servo3 = propeller thrust: `1000 + 1000·T/2000 N` µs with T = the plant's propeller law at the
//!   measured shaft speed and no current (`Plant::rpm_to_thrust`), so 1000 = 0 N, 2000 = 2000 N;
//! - servo4 = shaft speed: `1000 + n/5` µs, n in rpm (n = 5000 rpm → 2000), for diagnostics.
//!
//! All clamped to 1000..2000 (non-finite → 1500), by `auv_mavlink::servo`, which the companion decodes
//! with. `time_usec` is simulated time (µs, wraps as a u32 after 71 min).
//!
//! # Streams
//! Sent by default to every endpoint (PX4 style; MAVSDK never requests streams) on the **simulated**
//! clock: ATTITUDE 10 Hz, LOCAL_POSITION_NED 10 Hz (DVL velocity NED, dead-reckoned position, depth),
//! GLOBAL_POSITION_INT 5 Hz, SERVO_OUTPUT_RAW 10 Hz, VFR_HUD 4 Hz, GPS_RAW_INT 2 Hz (the dead-reckoned
//! position presented as a 3-D fix, so GCS maps and MAVSDK health work), SCALED_PRESSURE 2 Hz,
//! SYS_STATUS 1 Hz (gyro, accel, mag, pressure, GPS, motor, PREARM present/enabled/healthy),
//! EXTENDED_SYS_STATE 1 Hz, SYSTEM_TIME 1 Hz, MISSION_CURRENT 1 Hz (and on every change) with `total`
//! and `mission_state`, HOME_POSITION 0.2 Hz, NAV_CONTROLLER_OUTPUT 2 Hz (distance and bearing to the
//! waypoint, cross-track and depth errors, `docs/mavlink.md` §10). Intervals are **per link** (ArduPilot: per channel; every
//! peer of a `udpin`/`tcpin` link shares its link's streams): `SET_MESSAGE_INTERVAL` (511) changes a
//! stream (−1 off, 0 default, µs otherwise) on the link the command arrived on only, and
//! `GET_MESSAGE_INTERVAL` (510) answers that link's interval, so a companion's 50 Hz requests do not
//! flood the ground-station links. `REQUEST_MESSAGE` (512) sends one to the requester. Every
//! `time_boot_ms`/`time_usec` is `Sim::time_us()`. Under `--speedup max` a stream is in addition sent at
//! most 50 times per wall second ([`VehicleConfig::max_stream_wall_hz`]), so a ground station is not
//! flooded with 20 000× real-time telemetry. In `--lockstep`, where the companion sets the pace, a
//! ground link (every link but a companion's) gets each stream at most at its own rate (the default
//! or what it asked for) per wall second, and forwarded telemetry at most 50 Hz per (source, message
//! id), one-shot messages never held (issue 25 §10; `streams.rs`, `router.rs`).
//!
//! # Router
//! As ArduPilot: every (sysid, compid) seen is remembered with the endpoint it came from. Messages
//! without target or with target_system 0 go to every other endpoint; addressed ones to the endpoints
//! where the target was seen (target_component 0: any component of that system); never back to the
//! source. Frames are forwarded unchanged (no re-encode). Only CRC-checked frames teach a route, at
//! most 64 (sysid, compid) are remembered; ids the dialect does not know (no CRC to check, no target
//! to read) are broadcast only from a source already seen on that endpoint, otherwise dropped and
//! counted ([`StatsSnapshot::unknown_dropped`]; `docs/mavlink.md` §13).
//! A GCS on 14550 thus reads and sets the companion's (1, 191) parameters through the vehicle, and the
//! companion's HEARTBEAT, PARAM_VALUE, STATUSTEXT and NAMED_VALUE_FLOAT reach the GCS.
//!
//! A `udpin` link keeps at most [`peers::UDPIN_MAX_PEERS`] peers, each forgotten after
//! [`VehicleConfig::udp_peer_timeout`] of silence; a new source beyond the cap is refused and counted
//! ([`StatsSnapshot::udp_peers_refused`]); a `tcpin` link serves at most [`peers::TCPIN_MAX_CLIENTS`]
//! clients, a connection beyond that closed at once and counted
//! ([`StatsSnapshot::tcp_clients_refused`]). Every endpoint's outgoing queue holds at most
//! [`peers::EP_QUEUE_FRAMES`] frames, the oldest dropped first ([`StatsSnapshot::queue_dropped`]).
//! On the way in, each endpoint has at most [`inbound::INBOUND_EP_FRAMES`] frames waiting for the
//! core, its oldest dropped first ([`StatsSnapshot::inbound_dropped`]), and the core serves the
//! endpoints round robin, so a flood on one link does not starve another link's setpoints. The
//! limiter of the rejection reports remembers at most 64 (reason, source), the rest pooled.
//!
//! # Signing (`--signing-key FILE`, `--allow-unsigned`)
//! MAVLink 2 message signing with one shared 32-byte key (the file as `auvspeed run --signing-key`
//! reads it: 64 hex digits, whitespace ignored, or 32 raw bytes; parsed by `auv_mavlink::signing_key`).
//! Without a key nothing is signed or checked. With a key (`auv_mavlink::signing`, its `Signer` and
//! `Verifier`; frames are scanned and built by `auv_mavlink::frame`):
//! - every frame the vehicle sends is signed (incompat flag 0x01, 13-byte signature: link_id 0, a
//!   48-bit timestamp in 10 µs since 2015-01-01 from the **wall** clock, strictly increasing, and the
//!   first 6 bytes of SHA-256(key ‖ frame from magic byte to CRC ‖ link_id ‖ timestamp)). Forwarded
//!   frames stay byte for byte as their source signed them;
//! - every frame received is checked before anything else (before the router learns its source,
//!   before forwarding, before handling): unsigned frames (MAVLink 1, or v2 without the flag) are
//!   rejected unless `--allow-unsigned`; signed frames must verify under the key and pass the replay
//!   check: timestamp strictly greater than the last one of its (link_id, sysid, compid) stream, and a
//!   new stream at most 60 s older than the newest timestamp seen (own wall clock included, as
//!   mavlink-core and pymavlink do). Wrongly signed frames are rejected even with `--allow-unsigned`.
//! - rejections are counted ([`StatsSnapshot::unsigned_rejected`], [`StatsSnapshot::bad_signature`],
//!   [`StatsSnapshot::replay_rejected`]) and reported at most every 2 s of wall time per (reason, source)
//!   as a `tracing` warning (with the number of frames since the last report) and a STATUSTEXT such as
//!   `Rejected: unsigned msg 82 from 1/191` / `Rejected: bad signature ...` / `Rejected: replayed signature ...`.
//!
//! A companion streaming unsigned or wrongly signed setpoints is therefore ignored: after SP_TIMEOUT_S
//! the vehicle falls back to its own speed control ("companion speed setpoints stale" STATUSTEXT).
//!
//! # Setpoints (speed authority, see `autopilot`)
//! - SET_ATTITUDE_TARGET: with type_mask bit 32 (THRUST_BODY_SET) `thrust_body[0]`, otherwise
//!   (unless bit 64 THROTTLE_IGNORE) `thrust`; normalised −1…1, negative clamped to 0, × 2000 N →
//!   `SpeedSetpoint::ThrustN`. Attitude fields are ignored.
//! - MANUAL_CONTROL.x (ArduSub convention, −1000…1000; INT16_MAX = axis unused): `max(x,0)/1000 ×
//!   2000 N` → `ThrustN`.
//! - COMMAND_LONG/INT DO_CHANGE_SPEED (178) from a companion (compid 191..=194) → `SpeedMps`; from
//!   anyone else → `set_cruise_speed`.
//!
//! NaN, inf or out-of-range values are rejected, counted in [`StatsSnapshot::rejected_inputs`] and logged
//! with the field name; the previous setpoint stays.
//!
//! SET_ATTITUDE_TARGET and MANUAL_CONTROL are taken only from a companion component (191..=194) of
//! this vehicle's system; from anyone else they are refused, counted in
//! [`StatsSnapshot::setpoints_refused`] and told at most every 2 s per source ("Refused thrust from
//! 255/190: not a companion"). A MAVLink 1 SET_ATTITUDE_TARGET with THRUST_BODY_SET is rejected: v1 has
//! no `thrust_body` field.
//!
//! # Time and lockstep protocol
//! The simulation advances in control periods (`Sim::steps_per_control()` physics steps,
//! [`SimConfig::control_hz`], 50 Hz by default). Inputs are applied between control periods, in arrival
//! order. Real time: simulated time follows the wall clock × `--speedup N` (0.01 … 1000); `--speedup
//! max`: no waiting. `--speedup max` without `--lockstep` leaves a companion behind (its setpoints go
//! stale before they arrive): warned at start ([`UNPACED_COMPANION_WARNING`]) and, once, as a
//! STATUSTEXT when a companion's first setpoint arrives ([`UNPACED_COMPANION_TEXT`]).
//! Given the same seed and the same inputs at the same simulated times, the trajectory is bit for bit the
//! same at any pace (no wall-clock value reaches the simulation).
//!
//! `--lockstep` (the companion's side is `auvspeed run --lockstep`; this is the contract):
//! 1. After control tick *k* (simulated time t_k, and at t_0 = 0 before the first), the vehicle sends
//!    the streams due and ATTITUDE, LOCAL_POSITION_NED and SERVO_OUTPUT_RAW with
//!    `time_boot_ms` = ⌊t_k / 1 ms⌋ (whatever their interval) on every link on which a companion
//!    (compid 191..=194) has been seen — on all links until one is. Other links (ground stations) get
//!    these three at their own interval.
//! 2. It then waits for a setpoint: a valid SET_ATTITUDE_TARGET whose `time_boot_ms` ≥ ⌊t_k / 1 ms⌋, or
//!    any valid MANUAL_CONTROL, or any accepted DO_CHANGE_SPEED command from a companion compid (these
//!    carry no timestamp). Messages are handled in arrival order up to and including that setpoint;
//!    later ones wait for the next tick.
//! 3. It waits at most `--lockstep-wait-ms` of wall time (200 ms default); then it advances on the last
//!    setpoint (or its own speed control once the setpoint is stale), so a dead companion slows the vehicle
//!    down but never freezes it. Heartbeats go on meanwhile.
//! 4. Until the first setpoint of the run, the vehicle holds t_0 = 0 for up to `--lockstep-start-s` of
//!    wall time (10 s default), sending the three t_0 messages again every 100 ms: a companion that
//!    starts after the vehicle joins at t_0 however long its start-up takes (an endpoint that comes up
//!    meanwhile is sent them at once, after its greeting heartbeat), so the same seed gives the
//!    same trajectory (without this, a companion slower to start than one `--lockstep-wait-ms` joined a
//!    tick or more later, and the run differed). Without a companion the vehicle then advances as in 3.
//!
//! A companion answering each ATTITUDE at once with `SET_ATTITUDE_TARGET{time_boot_ms: ATTITUDE.time_boot_ms}`
//! therefore gets one control period per setpoint, deterministically.
//!
//! # In-process use
//! [`spawn`] runs the core on its own thread behind real links; [`MemoryVehicle`] runs the same core
//! on the caller's thread, its endpoints byte queues the caller pushes frames into and reads frames
//! from ([`memory`]), for runs where the kernel's round trips would cost more than the simulation.
//!
//! # Logs
//! `--truth-log` is written by the Sim ([`SimConfig::truth_log`]); `--tlog` by [`tlog`]. Mode and arm
//! changes, `Event::Status`, rejected inputs (naming the field) and mission transfers are logged with
//! `tracing` and, where a GCS should see them, sent as STATUSTEXT: at most a burst of 5 and 2 per wall
//! second per link, behind a queue of 8 ([`statustext`]); what overflows is dropped, least important
//! first, and counted ([`StatsSnapshot::statustext_dropped`]); the next text on that link says how many.

pub mod inbound;
// For the fuzz targets only (`fuzz/`): the core fed bytes without sockets or threads.
#[cfg(feature = "fuzzing")]
#[doc(hidden)]
pub mod fuzzing;
pub mod link;
pub mod memory;
pub mod qgc_plan;
pub mod stats;
pub mod statustext;
mod throttle;
pub mod tlog;
pub mod wpl;

// The vehicle core and its protocols, one concern a file (the table is in core.rs).
mod aiding;
mod commands;
mod core;
mod dvl_out;
mod lockstep;
mod messages;
mod mission_proto;
mod modes;
mod params_proto;
pub mod peers;
mod rejects;
mod router;
mod send;
mod setpoints;
mod streams;

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};
use std::time::Duration;

use tokio::task::JoinHandle;

pub use link::{BoundLink, LinkSpec};
pub use memory::{MemoryVehicle, Poll};
pub use stats::{LinkStats, StatsSnapshot};

use crate::mission::Home;
use crate::plant::Current;
use crate::sim::SimConfig;

/// Errors that stop the vehicle (bad configuration, a link that cannot be bound, a failed Sim).
#[derive(Debug, thiserror::Error)]
pub enum VehicleError {
    #[error("configuration: {0}")]
    Config(String),
    #[error("link: {0}")]
    Link(String),
    #[error("simulation: {0}")]
    Sim(String),
    #[error("tlog: {0}")]
    Tlog(std::io::Error),
    #[error("mission file: {0}")]
    Mission(String),
    #[error("vehicle thread ended unexpectedly")]
    Thread,
}

/// How fast simulated time runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Pace {
    /// Simulated time = wall time × factor (1.0 = real time).
    RealTime(f64),
    /// As fast as the machine allows.
    Max,
}

/// The `--speedup N` accepted: below 0.01 a control period takes more than 2 s of wall time (at
/// 1e-9 the vehicle looked frozen while its heartbeats went on), above 1000 real time is `max`
/// in all but name (and `max` then caps the streams to what a ground station can read).
pub const SPEEDUP_RANGE: std::ops::RangeInclusive<f64> = 0.01..=1000.0;

/// The `--current-mps` accepted [m/s]: up to the strongest tidal streams a survey AUV is sent into
/// (ocean currents stay below about 2.5 m/s).
pub const CURRENT_RANGE_MPS: std::ops::RangeInclusive<f64> = 0.0..=5.0;

impl std::str::FromStr for Pace {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        if s.eq_ignore_ascii_case("max") {
            return Ok(Pace::Max);
        }
        match s.parse::<f64>() {
            Ok(v) if v.is_finite() && SPEEDUP_RANGE.contains(&v) => Ok(Pace::RealTime(v)),
            _ => Err(format!(
                "--speedup `{s}`: expected a number {} … {} (simulated seconds per wall second) or `max`",
                SPEEDUP_RANGE.start(),
                SPEEDUP_RANGE.end()
            )),
        }
    }
}

/// The least wall time a companion's setpoint stream may pause before the vehicle calls it stale,
/// when the simulation is paced by the wall clock (`--speedup N` without `--lockstep`).
pub const STREAM_TIMEOUT_WALL_FLOOR_S: f64 = 0.25;

/// The floor of the setpoint-stream timeout in simulated seconds (`SP_TIMEOUT_S` is raised to it):
/// at `--speedup N` without lockstep the 1 s of simulated time would be 1/N s of wall time (50 ms
/// at 20, less than a loaded machine's scheduling hiccup: the companion was reported flapping), so
/// the timeout is at least [`STREAM_TIMEOUT_WALL_FLOOR_S`] of wall time, N × 0.25 s simulated. In
/// lockstep (and `--speedup max`, nothing to wait for) no floor: simulated time only, so lockstep
/// runs stay the same bit for bit.
pub fn stream_timeout_floor_s(pace: Pace, lockstep: bool) -> f64 {
    match (pace, lockstep) {
        (Pace::RealTime(n), false) => STREAM_TIMEOUT_WALL_FLOOR_S * n,
        _ => 0.0,
    }
}

/// What `--speedup max` without `--lockstep` does to a companion, logged once at start. Warned, not
/// refused: `--speedup max` without a companion (a mission flown by the vehicle's own speed control,
/// `--start-mission`) is a normal use, and the default links always include the companion's
/// `udpin:127.0.0.1:14580`, so refusing the pair whenever a companion link is configured would refuse
/// the default command line; ArduPilot's and PX4's SITL likewise run any speed-up without a word.
pub const UNPACED_COMPANION_WARNING: &str = "--speedup max without --lockstep: the simulation does not wait for a companion, whose \
setpoints then arrive thousands of control periods late and go stale, so the vehicle flies on its own speed control; \
add --lockstep (and `auvspeed run --lockstep`) to fly a companion as fast as possible";

/// The STATUSTEXT of [`UNPACED_COMPANION_WARNING`], sent once, when a companion's first setpoint arrives.
pub const UNPACED_COMPANION_TEXT: &str = "Companion lags: --speedup max needs --lockstep";

/// Whether `cfg` paces the simulation without waiting for a companion (see [`UNPACED_COMPANION_WARNING`]).
pub fn unpaced_companion(cfg: &VehicleConfig) -> bool {
    cfg.pace == Pace::Max && cfg.lockstep.is_none()
}

/// `auv-sitl run` options (the default command and the `run` subcommand of `sitl/src/main.rs`).
#[derive(Debug, Clone, clap::Args)]
pub struct RunArgs {
    /// MAVLink link, repeatable: udpout:HOST:PORT, udpin:HOST:PORT, tcpin:HOST:PORT, serial:PATH:BAUD.
    /// Default: udpout:127.0.0.1:14550 (ground station), udpout:127.0.0.1:14540 (MAVSDK/API),
    /// udpin:127.0.0.1:14580 (companion).
    #[arg(long = "link", value_name = "URL")]
    pub links: Vec<String>,
    /// Simulated seconds per wall second, 0.01 … 1000, or `max` (as fast as possible; a companion
    /// then needs --lockstep, or its setpoints arrive too late and the vehicle flies on its own).
    #[arg(long, default_value = "1", value_name = "N|max")]
    pub speedup: String,
    /// Advance one control period per companion setpoint (see the lockstep protocol in the docs).
    #[arg(long)]
    pub lockstep: bool,
    /// Longest wall-clock wait for a companion setpoint per control period in lockstep [ms].
    #[arg(long, default_value_t = 200, value_name = "MS")]
    pub lockstep_wait_ms: u64,
    /// In lockstep, how long the vehicle holds t = 0 for the companion's first setpoint [s of wall
    /// time], repeating the t = 0 telemetry, so a companion started after the vehicle joins at t = 0.
    #[arg(long, default_value_t = 10.0, value_name = "S")]
    pub lockstep_start_s: f64,
    /// Seed of the sensor noise.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Sensors without noise or bias.
    #[arg(long)]
    pub truth: bool,
    /// Write the true state, actuators, mission index and setpoints as CSV.
    #[arg(long, value_name = "PATH")]
    pub truth_log: Option<PathBuf>,
    /// Write a MAVProxy-compatible .tlog of every link (both directions).
    #[arg(long, value_name = "PATH")]
    pub tlog: Option<PathBuf>,
    /// Bound on the .tlog's size [MiB]: past it recording stops, with an error in the log.
    #[arg(long, value_name = "MiB", default_value_t = auv_mavlink::tlog::DEFAULT_MAX_BYTES >> 20, value_parser = clap::value_parser!(u64).range(1..=1 << 30))]
    pub tlog_max_mb: u64,
    /// Vehicle coefficient file.
    #[arg(long, default_value = "params/vehicles/nps_auv.toml", value_name = "PATH")]
    pub vehicle: PathBuf,
    /// Current speed [m/s], 0 … 5.
    #[arg(long, default_value_t = 0.25)]
    pub current_mps: f64,
    /// Direction the current flows towards [deg from north].
    #[arg(long, default_value_t = 0.0)]
    pub current_dir_deg: f64,
    /// The plant's equations where the published model and the physics differ: `physics` (the
    /// default, docs/vehicle.md §4) or `published` (the cross-flow pitch-moment quirk, the current
    /// through yaw only; for comparison with the literature).
    #[arg(long, value_enum, default_value_t = crate::plant::PlantForm::Physics)]
    pub plant_form: crate::plant::PlantForm,
    /// Home position (origin of local NED) as LAT,LON [deg].
    #[arg(long, default_value = "36.8,-121.9", value_name = "LAT,LON")]
    pub home: String,
    /// MAVLink system id of the vehicle.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u8).range(1..=255))]
    pub sysid: u8,
    /// Stop after this much simulated time [s].
    #[arg(long, value_name = "S")]
    pub duration_s: Option<f64>,
    /// Exit once the mission is complete (last MISSION_ITEM_REACHED).
    #[arg(long)]
    pub exit_on_complete: bool,
    /// Load this mission at start: QGC WPL 110, or a QGroundControl .plan of SimpleItems (a file
    /// that does not parse, a ComplexItem, or an item the vehicle
    /// cannot fly, stops the start with the file, the item and the field).
    #[arg(long, value_name = "PATH")]
    pub mission: Option<PathBuf>,
    /// Arm and enter MISSION mode at t = 0 (needs --mission): a run with no network input at all.
    #[arg(long, requires = "mission")]
    pub start_mission: bool,
    /// MAVLink 2 signing key (64 hex digits or 32 raw bytes, as `auvspeed run --signing-key`): sign
    /// every frame sent, accept only correctly signed frames.
    #[arg(long, value_name = "FILE")]
    pub signing_key: Option<PathBuf>,
    /// With --signing-key: accept unsigned frames too (wrongly signed ones are still rejected).
    #[arg(long, requires = "signing_key")]
    pub allow_unsigned: bool,
    /// DVL bottom-lock dropout episodes, replacing the vehicle file's `[dvl] dropouts`:
    /// START:DURATION,... in seconds of simulated time (300:60,900:60), `random:NxD` (N episodes of
    /// D s, not overlapping, drawn from the seed in 300 … 3300 s), `random:NxD@T0-T1`, or `none`.
    #[arg(long, value_name = "SPEC")]
    pub dvl_dropouts: Option<String>,
    /// Depth of the (flat) sea floor [m]: the DVL's altitude is this minus the depth.
    #[arg(long, default_value_t = crate::sensors::dvl::DEFAULT_BOTTOM_DEPTH_M, value_name = "M")]
    pub bottom_depth_m: f64,
    /// Out of the DVL's bottom-track range too, not only in dropout episodes, the autopilot's
    /// velocity is dead-reckoned from the IMU (changes default runs: Table 1 starts out of range).
    #[arg(long)]
    pub dvl_dead_reckon_out_of_range: bool,
    /// The DVL's water track: every ping also sends the velocity relative to the water (ODOMETRY
    /// with estimator_type NAIVE, docs/mavlink.md §10.1), what a DVL falls back to when bottom lock
    /// is lost. Also `[dvl] water_track` of the vehicle file.
    #[arg(long)]
    pub dvl_water_track: bool,
}

/// MAVLink 2 signing of a vehicle (see "Signing" in the module docs).
#[derive(Clone)]
pub struct SigningCfg {
    pub key: [u8; 32],
    /// Accept unsigned frames (signed ones must still verify).
    pub allow_unsigned: bool,
    /// link_id of the vehicle's own signatures.
    pub link_id: u8,
}

impl std::fmt::Debug for SigningCfg {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SigningCfg").field("allow_unsigned", &self.allow_unsigned).field("link_id", &self.link_id).finish_non_exhaustive()
    }
}

/// Everything [`spawn`] needs.
#[derive(Debug, Clone)]
pub struct VehicleConfig {
    pub links: Vec<LinkSpec>,
    pub sim: SimConfig,
    pub sysid: u8,
    pub pace: Pace,
    /// `Some(wait)`: lockstep with that bounded wall wait per control period.
    pub lockstep: Option<Duration>,
    /// Lockstep: the wall-time bound on holding t = 0 for the companion's first setpoint.
    pub lockstep_start: Duration,
    pub duration_s: Option<f64>,
    pub exit_on_complete: bool,
    pub tlog: Option<PathBuf>,
    /// Bound on the .tlog's size [bytes] ([`auv_mavlink::tlog::DEFAULT_MAX_BYTES`] by default).
    pub tlog_max_bytes: u64,
    /// Mission loaded before the first step.
    pub mission: Option<Vec<crate::mission::MissionItem>>,
    /// Arm and switch to Mission at t = 0.
    pub start_mission: bool,
    /// Upper bound on each stream's rate in wall time (`None`: unbounded). Defaults to 50 Hz under
    /// `Pace::Max`, none otherwise.
    pub max_stream_wall_hz: Option<f64>,
    /// MAVLink 2 signing (`None`: nothing signed, nothing checked).
    pub signing: Option<SigningCfg>,
    /// Wall time after which a silent `udpin` peer is forgotten ([`peers::UDPIN_PEER_TIMEOUT`]).
    pub udp_peer_timeout: Duration,
    /// In lockstep, cap what a ground link (every link but a companion's) gets in wall time: each
    /// stream at its own rate, forwarded telemetry at 50 Hz per (source, message id) (issue 25
    /// §10; `true` by default). `false` for a ground station that reads everything and needs it:
    /// the campaign runner's, which computes its metrics from every forwarded NAMED_VALUE_FLOAT.
    pub ground_wall_caps: bool,
}

impl VehicleConfig {
    /// The defaults of `auv-sitl run` with the given links and sim configuration.
    pub fn new(links: Vec<LinkSpec>, sim: SimConfig) -> Self {
        Self {
            links,
            sim,
            sysid: 1,
            pace: Pace::RealTime(1.0),
            lockstep: None,
            lockstep_start: Duration::from_secs(10),
            duration_s: None,
            exit_on_complete: false,
            tlog: None,
            tlog_max_bytes: auv_mavlink::tlog::DEFAULT_MAX_BYTES,
            mission: None,
            start_mission: false,
            max_stream_wall_hz: None,
            signing: None,
            udp_peer_timeout: peers::UDPIN_PEER_TIMEOUT,
            ground_wall_caps: true,
        }
    }

    /// A SimConfig with this module's defaults (100 Hz physics, 50 Hz control, the paper's limits).
    pub fn default_sim(vehicle_file: PathBuf) -> SimConfig {
        SimConfig::new(vehicle_file)
    }
}

pub const DEFAULT_LINKS: [&str; 3] = ["udpout:127.0.0.1:14550", "udpout:127.0.0.1:14540", "udpin:127.0.0.1:14580"];

fn parse_home(s: &str) -> Result<Home, VehicleError> {
    let bad = || VehicleError::Config(format!("--home `{s}`: expected LAT,LON in degrees"));
    let (a, b) = s.split_once(',').ok_or_else(bad)?;
    let lat: f64 = a.trim().parse().map_err(|_| bad())?;
    let lon: f64 = b.trim().parse().map_err(|_| bad())?;
    if !(lat.is_finite() && (-90.0..=90.0).contains(&lat)) {
        return Err(VehicleError::Config(format!("--home latitude {lat} is outside ±90°")));
    }
    if !(lon.is_finite() && (-180.0..=180.0).contains(&lon)) {
        return Err(VehicleError::Config(format!("--home longitude {lon} is outside ±180°")));
    }
    Ok(Home { lat_deg: lat, lon_deg: lon })
}

impl RunArgs {
    pub fn to_config(&self) -> Result<VehicleConfig, VehicleError> {
        let urls: Vec<String> =
            if self.links.is_empty() { DEFAULT_LINKS.iter().map(|s| s.to_string()).collect() } else { self.links.clone() };
        let links = urls
            .iter()
            .map(|u| LinkSpec::parse_supported(u, link::SCHEMES).map_err(|e| VehicleError::Config(e.to_string())))
            .collect::<Result<Vec<_>, _>>()?;
        let pace: Pace = self.speedup.parse().map_err(VehicleError::Config)?;
        if !(self.current_mps.is_finite() && CURRENT_RANGE_MPS.contains(&self.current_mps)) {
            return Err(VehicleError::Config(format!(
                "--current-mps {}: want {} … {} m/s",
                self.current_mps,
                CURRENT_RANGE_MPS.start(),
                CURRENT_RANGE_MPS.end()
            )));
        }
        if !self.current_dir_deg.is_finite() {
            return Err(VehicleError::Config(format!("--current-dir-deg {} must be finite", self.current_dir_deg)));
        }
        if let Some(d) = self.duration_s
            && !(d.is_finite() && d > 0.0)
        {
            return Err(VehicleError::Config(format!("--duration-s {d} must be finite and > 0")));
        }
        let mut sim = VehicleConfig::default_sim(self.vehicle.clone());
        sim.seed = self.seed;
        sim.truth_sensors = self.truth;
        sim.truth_log = self.truth_log.clone();
        if self.plant_form == crate::plant::PlantForm::MssCompat {
            return Err(VehicleError::Config("--plant-form mss-compat is for `auv-sitl xdot` (cross-checking), not for flying".into()));
        }
        sim.plant_form = self.plant_form;
        sim.current = Current { speed_mps: self.current_mps, direction_rad: self.current_dir_deg.to_radians(), vertical_mps: 0.0 };
        sim.home = parse_home(&self.home)?;
        // the vehicle file's [dvl] table, then the command line; a file that does not load is
        // reported by Sim::new, which reads it again
        if let Ok(vf) = vehicle_file::VehicleFile::load(&self.vehicle) {
            sim.dvl = crate::sensors::dvl::DvlConfig::from_vehicle(&vf);
        }
        if let Some(spec) = &self.dvl_dropouts {
            sim.dvl.dropouts = crate::sensors::dvl::parse_dropouts(spec, self.seed).map_err(|e| VehicleError::Config(e.to_string()))?;
        }
        sim.dvl.dead_reckon_out_of_range |= self.dvl_dead_reckon_out_of_range;
        sim.dvl.water_track |= self.dvl_water_track;
        sim.bottom_depth_m = self.bottom_depth_m;
        if !(self.bottom_depth_m.is_finite() && self.bottom_depth_m > 0.0 && self.bottom_depth_m <= 11_000.0) {
            return Err(VehicleError::Config(format!("--bottom-depth-m {}: want > 0 … 11 000 m", self.bottom_depth_m)));
        }
        sim.dvl.validate(sim.control_hz).map_err(|e| VehicleError::Config(e.to_string()))?;
        if !sim.dvl.dropouts.is_empty() {
            let list: Vec<String> = sim.dvl.dropouts.iter().map(|(s, d)| format!("{s}:{d}")).collect();
            tracing::info!("DVL dropouts (start:duration s): {}", list.join(","));
        }
        let mission = match &self.mission {
            Some(p) => Some(wpl::load_mission(p).map_err(|e| VehicleError::Mission(e.to_string()))?),
            None => None,
        };
        let mut cfg = VehicleConfig::new(links, sim);
        cfg.sysid = self.sysid;
        cfg.pace = pace;
        cfg.lockstep = self.lockstep.then(|| Duration::from_millis(self.lockstep_wait_ms));
        if !(self.lockstep_start_s.is_finite() && (0.0..=3600.0).contains(&self.lockstep_start_s)) {
            return Err(VehicleError::Config(format!("--lockstep-start-s {}: want 0 … 3600 s", self.lockstep_start_s)));
        }
        cfg.lockstep_start = Duration::from_secs_f64(self.lockstep_start_s);
        cfg.duration_s = self.duration_s;
        cfg.exit_on_complete = self.exit_on_complete;
        cfg.tlog = self.tlog.clone();
        cfg.tlog_max_bytes = self.tlog_max_mb << 20;
        cfg.mission = mission;
        cfg.start_mission = self.start_mission;
        cfg.max_stream_wall_hz = if pace == Pace::Max { Some(50.0) } else { None };
        if let Some(p) = &self.signing_key {
            let key = auv_mavlink::read_signing_key(p).map_err(|e| VehicleError::Config(format!("--signing-key {}: {e}", p.display())))?;
            cfg.signing = Some(SigningCfg { key, allow_unsigned: self.allow_unsigned, link_id: 0 });
        }
        Ok(cfg)
    }
}

/// How a run ended.
#[derive(Debug, Clone, PartialEq)]
pub struct RunSummary {
    pub sim_time_us: u64,
    pub state_hash: u64,
    pub mission_complete: bool,
    pub wall_s: f64,
    /// Control periods in lockstep that ended by the wall-clock bound instead of a setpoint.
    pub lockstep_timeouts: u64,
    /// Lockstep ticks sent again because their answer did not come within the retransmission
    /// timeout.
    pub lockstep_resends: u64,
    /// Lockstep: the wall time from the companion's first setpoint (the end of the t = 0 hold) to
    /// the end of the run; `None` if no setpoint came.
    pub lockstep_wall_after_join_s: Option<f64>,
    pub stats: StatsSnapshot,
    /// The truth-log rows kept in memory ([`SimConfig::truth_memory`]; empty without it).
    pub truth: Vec<crate::sim::TruthRow>,
}

/// A running vehicle: its bound links, counters, and the means to stop it.
pub struct VehicleHandle {
    pub links: Vec<BoundLink>,
    stats: Arc<LinkStats>,
    stop: Arc<AtomicBool>,
    wake: inbound::InboundTx,
    done: tokio::sync::oneshot::Receiver<RunSummary>,
    tasks: Vec<JoinHandle<()>>,
}

impl VehicleHandle {
    /// The local address of link `i` (in `VehicleConfig::links` order).
    pub fn local_addr(&self, i: usize) -> Option<std::net::SocketAddr> {
        self.links.get(i).and_then(|l| l.local)
    }

    pub fn stats(&self) -> StatsSnapshot {
        self.stats.snapshot()
    }

    /// Asks the vehicle to stop (returns at once; [`VehicleHandle::wait`] for the summary).
    pub fn stop(&self) {
        self.stop.store(true, Ordering::SeqCst);
        let _ = self.wake.send(link::Inbound::Wake);
    }

    /// Waits until the vehicle ends (duration, exit-on-complete, or [`VehicleHandle::stop`]).
    pub async fn wait(mut self) -> Result<RunSummary, VehicleError> {
        let r = (&mut self.done).await.map_err(|_| VehicleError::Thread);
        for t in &self.tasks {
            t.abort();
        }
        r
    }

    /// Stop and wait.
    pub async fn shutdown(self) -> Result<RunSummary, VehicleError> {
        self.stop();
        self.wait().await
    }
}

impl Drop for VehicleHandle {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        let _ = self.wake.send(link::Inbound::Wake);
        for t in &self.tasks {
            t.abort();
        }
    }
}

/// Starts the vehicle in this process: binds the links (port 0 → see [`VehicleHandle::links`]), builds
/// the Sim on its own thread and returns once both are up. Must be called inside a tokio runtime (any
/// flavour: the simulation runs on a dedicated OS thread, link I/O on tokio tasks).
pub async fn spawn(cfg: VehicleConfig) -> Result<VehicleHandle, VehicleError> {
    if cfg.links.is_empty() {
        tracing::warn!("no links: the vehicle runs deaf and mute");
    }
    if unpaced_companion(&cfg) {
        tracing::warn!("{UNPACED_COMPANION_WARNING}");
    }
    let stats = Arc::new(LinkStats::default());
    let (core_tx, core_rx) = inbound::channel(inbound::INBOUND_EP_FRAMES, stats.clone());
    let next_ep = Arc::new(AtomicU32::new(1));
    let mut tasks = Vec::new();
    let mut bound = Vec::new();
    for (i, spec) in cfg.links.iter().enumerate() {
        let ctx = link::LinkCtx {
            link: i,
            core: core_tx.clone(),
            stats: stats.clone(),
            next_ep: next_ep.clone(),
            peer_timeout: cfg.udp_peer_timeout,
        };
        match link::start(spec, ctx, &mut tasks).await {
            Ok(b) => {
                tracing::info!("link {i}: {spec} bound at {:?}", b.local);
                bound.push(b);
            }
            Err(e) => {
                for t in &tasks {
                    t.abort();
                }
                return Err(e);
            }
        }
    }
    let stop = Arc::new(AtomicBool::new(false));
    let (ready_tx, ready_rx) = tokio::sync::oneshot::channel();
    let (done_tx, done_rx) = tokio::sync::oneshot::channel();
    let thread_stats = stats.clone();
    let thread_stop = stop.clone();
    let spawned = std::thread::Builder::new().name("auv-sitl-vehicle".into()).spawn(move || {
        core::run_thread(cfg, core_rx, thread_stats, thread_stop, ready_tx, done_tx);
    });
    if let Err(e) = spawned {
        for t in &tasks {
            t.abort();
        }
        return Err(VehicleError::Sim(format!("cannot start the vehicle thread: {e}")));
    }
    match ready_rx.await {
        Ok(Ok(())) => {}
        Ok(Err(e)) => {
            for t in &tasks {
                t.abort();
            }
            return Err(e);
        }
        Err(_) => {
            for t in &tasks {
                t.abort();
            }
            return Err(VehicleError::Thread);
        }
    }
    Ok(VehicleHandle { links: bound, stats, stop, wake: core_tx, done: done_rx, tasks })
}

/// `auv-sitl run`: start on the configured links and run until Ctrl-C, `--duration-s` or
/// `--exit-on-complete`.
pub async fn run(args: RunArgs) -> Result<(), VehicleError> {
    let cfg = args.to_config()?;
    let handle = spawn(cfg).await.map_err(|e| match (e, &args.mission) {
        (VehicleError::Mission(m), Some(p)) => VehicleError::Mission(format!("{}: {m}", p.display())),
        (e, _) => e,
    })?;
    for (i, l) in handle.links.iter().enumerate() {
        match l.local {
            Some(a) => tracing::info!("link {i}: {} (local {a})", l.spec),
            None => tracing::info!("link {i}: {}", l.spec),
        }
    }
    let stop = handle.stop.clone();
    let wake = handle.wake.clone();
    let ctrl_c = tokio::spawn(async move {
        if tokio::signal::ctrl_c().await.is_ok() {
            tracing::info!("Ctrl-C: stopping");
            stop.store(true, Ordering::SeqCst);
            let _ = wake.send(link::Inbound::Wake);
        }
    });
    let summary = handle.wait().await;
    ctrl_c.abort();
    let s = summary?;
    tracing::info!(
        "stopped at t = {:.3} s simulated after {:.3} s wall (state hash {:016x}, mission complete: {})",
        s.sim_time_us as f64 * 1e-6,
        s.wall_s,
        s.state_hash,
        s.mission_complete
    );
    tracing::info!("{}", refusal_summary(&s.stats, s.lockstep_timeouts));
    Ok(())
}

/// The one-line account of what the vehicle refused in a run, logged at exit (the same counters
/// SYS_STATUS publishes while it runs: `docs/mavlink.md` §10).
pub fn refusal_summary(s: &StatsSnapshot, lockstep_timeouts: u64) -> String {
    format!(
        "refused: {} unsigned, {} bad signature, {} replayed frames; {} invalid inputs, {} setpoints not from a companion; \
         {} aiding velocities rejected, {} not from the companion ({} fused, {} unused while DVL-aided); \
         {} CRC errors, {} undecodable, {} STATUSTEXT dropped, {} lockstep timeouts; \
         {} datagrams from udpin sources beyond the peer cap, {} udpin peers expired, {} tcpin connections beyond the client cap, \
         {} frames dropped from full queues, {} on their way in; \
         {} unknown-id frames from unknown sources, {} sources beyond the route table",
        s.unsigned_rejected,
        s.bad_signature,
        s.replay_rejected,
        s.rejected_inputs,
        s.setpoints_refused,
        s.aiding_rejected,
        s.aiding_refused,
        s.aiding_fused,
        s.aiding_unused,
        s.crc_errors,
        s.decode_errors,
        s.statustext_dropped,
        lockstep_timeouts,
        s.udp_peers_refused,
        s.udp_peers_expired,
        s.tcp_clients_refused,
        s.queue_dropped,
        s.inbound_dropped,
        s.unknown_dropped,
        s.routes_refused
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Debug, clap::Parser)]
    struct Cli {
        #[command(flatten)]
        run: RunArgs,
    }

    fn config(args: &[&str]) -> Result<VehicleConfig, String> {
        let cli = Cli::try_parse_from(std::iter::once("auv-sitl").chain(args.iter().copied())).map_err(|e| e.to_string())?;
        cli.run.to_config().map_err(|e| e.to_string())
    }

    #[test]
    fn the_exit_summary_names_every_refusal_counter() {
        let s = StatsSnapshot {
            unsigned_rejected: 1,
            bad_signature: 2,
            replay_rejected: 3,
            rejected_inputs: 4,
            setpoints_refused: 5,
            ..Default::default()
        };
        let line = refusal_summary(&s, 6);
        assert!(line.starts_with("refused: 1 unsigned, 2 bad signature, 3 replayed frames; 4 invalid inputs, 5 setpoints"), "{line}");
        assert!(line.contains("6 lockstep timeouts"), "{line}");
        let s = StatsSnapshot { aiding_rejected: 1, aiding_refused: 2, aiding_fused: 3, aiding_unused: 4, ..Default::default() };
        let line = refusal_summary(&s, 0);
        assert!(line.contains("1 aiding velocities rejected, 2 not from the companion (3 fused, 4 unused while DVL-aided)"), "{line}");
        let s = StatsSnapshot {
            udp_peers_refused: 7,
            udp_peers_expired: 8,
            tcp_clients_refused: 12,
            queue_dropped: 9,
            inbound_dropped: 13,
            unknown_dropped: 10,
            routes_refused: 11,
            ..Default::default()
        };
        let line = refusal_summary(&s, 0);
        let want = "7 datagrams from udpin sources beyond the peer cap, 8 udpin peers expired, 12 tcpin connections beyond the client cap, 9 frames dropped from full queues, 13 on their way in";
        assert!(line.contains(want), "{line}");
        assert!(line.ends_with("10 unknown-id frames from unknown sources, 11 sources beyond the route table"), "{line}");
    }

    #[test]
    fn dvl_options_from_the_vehicle_file_and_the_command_line() {
        let shipped = concat!(env!("CARGO_MANIFEST_DIR"), "/../params/vehicles/nps_auv.toml");
        let c = config(&["--vehicle", shipped]).unwrap();
        assert_eq!(c.sim.dvl, crate::sensors::dvl::DvlConfig::default());
        assert_eq!(c.sim.bottom_depth_m, 200.0);
        let text = std::fs::read_to_string(shipped).unwrap() + "\n[dvl]\nrate_hz = 2\ndropouts = [[100, 10]]\n";
        let path = std::env::temp_dir().join(format!("auv-sitl-dvl-{}.toml", std::process::id()));
        std::fs::write(&path, text).unwrap();
        let p = path.to_str().unwrap();
        let c = config(&["--vehicle", p]).unwrap();
        assert_eq!((c.sim.dvl.rate_hz, c.sim.dvl.dropouts.clone()), (2.0, vec![(100.0, 10.0)]));
        // the command line replaces the file's episodes, keeps its rate
        let c = config(&["--vehicle", p, "--dvl-dropouts", "300:60,900:60", "--bottom-depth-m", "80"]).unwrap();
        assert_eq!((c.sim.dvl.rate_hz, c.sim.dvl.dropouts.clone(), c.sim.bottom_depth_m), (2.0, vec![(300.0, 60.0), (900.0, 60.0)], 80.0));
        let c = config(&["--vehicle", p, "--dvl-dropouts", "none", "--dvl-dead-reckon-out-of-range"]).unwrap();
        assert!(c.sim.dvl.dropouts.is_empty() && c.sim.dvl.dead_reckon_out_of_range);
        let _ = std::fs::remove_file(&path);
        let a = config(&["--dvl-dropouts", "random:3x60", "--seed", "5"]).unwrap().sim.dvl.dropouts;
        assert_eq!(a.len(), 3);
        assert_eq!(a, config(&["--dvl-dropouts", "random:3x60", "--seed", "5"]).unwrap().sim.dvl.dropouts);
        for (args, why) in [
            (&["--dvl-dropouts", "300:60,320:60"][..], "--dvl-dropouts[1] = [320, 60]: starts before the previous episode ends"),
            (&["--dvl-dropouts", "300"], "--dvl-dropouts = 300: episode `300` is not START:DURATION"),
            (&["--dvl-dropouts", "random:100x60"], "do not fit"),
            (&["--bottom-depth-m", "0"], "--bottom-depth-m 0"),
        ] {
            let e = config(args).unwrap_err();
            assert!(e.contains(why), "{args:?}: {e}");
        }
    }

    #[test]
    fn only_max_pace_without_lockstep_warns_about_a_companion() {
        let warns = |args: &[&str]| unpaced_companion(&config(args).unwrap());
        assert!(warns(&["--speedup", "max"]));
        assert!(!warns(&["--speedup", "max", "--lockstep"]) && !warns(&["--speedup", "1000"]) && !warns(&[]));
        assert!(UNPACED_COMPANION_WARNING.contains("--lockstep") && UNPACED_COMPANION_TEXT.contains("--lockstep"));
        assert!(UNPACED_COMPANION_TEXT.len() <= 50, "one STATUSTEXT, no chunks");
    }

    #[test]
    fn speedup_current_and_links_out_of_bounds_are_refused_by_name() {
        for (args, why) in [
            (&["--speedup", "1e-9"][..], "--speedup `1e-9`: expected a number 0.01 … 1000"),
            (&["--speedup", "1e6"], "--speedup `1e6`"),
            (&["--speedup", "0"], "--speedup `0`"),
            (&["--current-mps", "1e9"], "--current-mps 1000000000: want 0 … 5 m/s"),
            (&["--current-mps=-0.1"], "--current-mps -0.1"),
            (&["--link", "udpout:127.0.0.1:0"], "port 0 is no destination"),
        ] {
            let e = config(args).unwrap_err();
            assert!(e.contains(why), "{args:?}: {e}");
        }
        for args in [
            &["--speedup", "0.01"][..],
            &["--speedup", "1000"],
            &["--speedup", "MAX"],
            &["--current-mps", "5"],
            &["--link", "udpin:127.0.0.1:0"],
        ] {
            assert!(config(args).is_ok(), "{args:?}");
        }
    }
}
