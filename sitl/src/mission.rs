//! Mission items as the MAVLink mission protocol carries them, their validation, and the local-NED
//! geodesy that turns latitude/longitude/relative altitude into the plant's x north, y east, z down.
//!
//! Conventions (ArduPilot's, which pymavlink `mavwp`, MAVProxy and QGC WPL files follow):
//! - seq 0 is the home position (frame 0 GLOBAL, NAV_WAYPOINT); the sequencer starts at seq 1.
//! - Altitude is relative to the sea surface (home altitude 0), so a depth of 170 m is z = −170 in
//!   frames 3/6 (relative) and in frames 0/5 (AMSL, with the sea surface at 0 m AMSL).
//! - Non-NAV items (DO_CHANGE_SPEED) carry x = y = 0 and z = NaN (MAVSDK): that is accepted.

use std::fmt;

use auv_mavlink::geo::wrap_lon_deg;

/// MAV_CMD_NAV_WAYPOINT.
pub const CMD_NAV_WAYPOINT: u16 = 16;
/// MAV_CMD_DO_CHANGE_SPEED.
pub const CMD_DO_CHANGE_SPEED: u16 = 178;

/// MAV_FRAME values accepted for NAV items.
pub const FRAME_GLOBAL: u8 = 0;
pub const FRAME_MISSION: u8 = 2;
pub const FRAME_GLOBAL_RELATIVE_ALT: u8 = 3;
pub const FRAME_GLOBAL_INT: u8 = 5;
pub const FRAME_GLOBAL_RELATIVE_ALT_INT: u8 = 6;

/// One mission item, in the integer form of MISSION_ITEM_INT (MISSION_ITEM's float lat/lon are
/// converted with [`deg_to_e7`] on receipt).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MissionItem {
    pub seq: u16,
    /// MAV_FRAME.
    pub frame: u8,
    /// MAV_CMD.
    pub command: u16,
    pub current: bool,
    pub autocontinue: bool,
    pub param1: f32,
    pub param2: f32,
    pub param3: f32,
    pub param4: f32,
    /// Latitude ×1e7 for global frames.
    pub x: i32,
    /// Longitude ×1e7 for global frames.
    pub y: i32,
    /// Altitude [m] relative to the sea surface (negative = below).
    pub z: f32,
}

/// The mission's opaque id (MISSION_CURRENT.mission_id, MISSION_COUNT.opaque_id): a 32-bit
/// FNV-1a hash of every item's fields, never 0 for a non-empty mission (0 means "no id" on the wire),
/// 0 for an empty one. ArduPilot and PX4 send such an id so that a client that downloaded the
/// mission can tell, from the 1 Hz MISSION_CURRENT alone, that it has changed.
pub fn mission_id(items: &[MissionItem]) -> u32 {
    if items.is_empty() {
        return 0;
    }
    let mut h: u32 = 0x811c_9dc5;
    let mut eat = |bytes: &[u8]| {
        for b in bytes {
            h ^= u32::from(*b);
            h = h.wrapping_mul(0x0100_0193);
        }
    };
    for it in items {
        eat(&it.seq.to_le_bytes());
        eat(&[it.frame, u8::from(it.autocontinue)]);
        eat(&it.command.to_le_bytes());
        for p in [it.param1, it.param2, it.param3, it.param4, it.z] {
            eat(&p.to_bits().to_le_bytes());
        }
        eat(&it.x.to_le_bytes());
        eat(&it.y.to_le_bytes());
    }
    h.max(1)
}

/// Which field of an item was rejected; maps onto MAV_MISSION_RESULT.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ItemField {
    Frame,
    Command,
    Param1,
    Param2,
    Param3,
    Param4,
    X,
    Y,
    Z,
}

impl ItemField {
    /// The MAV_MISSION_RESULT code a MISSION_ACK carries for this field.
    pub fn mission_result(self) -> u8 {
        match self {
            ItemField::Frame => 2,   // MAV_MISSION_UNSUPPORTED_FRAME
            ItemField::Command => 3, // MAV_MISSION_UNSUPPORTED
            ItemField::Param1 => 6,  // MAV_MISSION_INVALID_PARAM1
            ItemField::Param2 => 7,
            ItemField::Param3 => 8,
            ItemField::Param4 => 9,
            ItemField::X => 10, // MAV_MISSION_INVALID_PARAM5_X
            ItemField::Y => 11, // MAV_MISSION_INVALID_PARAM6_Y
            ItemField::Z => 12, // MAV_MISSION_INVALID_PARAM7
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            ItemField::Frame => "frame",
            ItemField::Command => "command",
            ItemField::Param1 => "param1",
            ItemField::Param2 => "param2",
            ItemField::Param3 => "param3",
            ItemField::Param4 => "param4",
            ItemField::X => "x (latitude)",
            ItemField::Y => "y (longitude)",
            ItemField::Z => "z (altitude)",
        }
    }
}

/// A rejected mission item: the field, the value that came in and why it cannot be flown.
#[derive(Debug, Clone, PartialEq)]
pub struct ItemError {
    pub seq: u16,
    pub field: ItemField,
    pub value: f64,
    pub reason: String,
}

impl fmt::Display for ItemError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "mission item {}: {} = {} rejected: {}", self.seq, self.field.name(), self.value, self.reason)
    }
}

impl std::error::Error for ItemError {}

/// Bounds an item must respect to be accepted.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MissionLimits {
    /// Depth of the sea floor below the surface [m]; a waypoint deeper than this is refused.
    pub sea_floor_depth_m: f64,
}

impl Default for MissionLimits {
    fn default() -> Self {
        // Table 1's sea area is 200 m deep (paper §5).
        Self { sea_floor_depth_m: 200.0 }
    }
}

/// Degrees to the ×1e7 integer of MISSION_ITEM_INT, truncating like pymavlink and MAVProxy do.
pub fn deg_to_e7(deg: f64) -> Option<i32> {
    let v = (deg * 1e7).trunc();
    if v.is_finite() && v >= f64::from(i32::MIN) && v <= f64::from(i32::MAX) { Some(v as i32) } else { None }
}

impl MissionItem {
    /// The fields of a MISSION_ITEM_INT payload (zero-padded to its 38 bytes: MAVLink 2 trims
    /// trailing zeros), raw: `frame` and `command` as sent, nothing validated. `None` if `p` is
    /// shorter than 38 bytes. (MISSION_ITEM, id 39, has the same layout with float x, y.)
    pub fn from_item_int_payload(p: &[u8]) -> Option<MissionItem> {
        use auv_mavlink::frame::{f32_at, i32_at, u16_at};
        if p.len() < 38 {
            return None;
        }
        Some(MissionItem {
            seq: u16_at(p, 28),
            frame: p[34],
            command: u16_at(p, 30),
            current: p[35] != 0,
            autocontinue: p[36] != 0,
            param1: f32_at(p, 0),
            param2: f32_at(p, 4),
            param3: f32_at(p, 8),
            param4: f32_at(p, 12),
            x: i32_at(p, 16),
            y: i32_at(p, 20),
            z: f32_at(p, 24),
        })
    }

    pub fn is_nav(&self) -> bool {
        self.command == CMD_NAV_WAYPOINT
    }

    pub fn lat_deg(&self) -> f64 {
        f64::from(self.x) * 1e-7
    }

    pub fn lon_deg(&self) -> f64 {
        f64::from(self.y) * 1e-7
    }

    /// Depth below the surface [m] of a NAV item.
    pub fn depth_m(&self) -> f64 {
        -f64::from(self.z)
    }

    fn err(&self, field: ItemField, value: f64, reason: impl Into<String>) -> ItemError {
        ItemError { seq: self.seq, field, value, reason: reason.into() }
    }

    /// Checks that the item can be flown; the error names the first offending field.
    pub fn validate(&self, limits: &MissionLimits) -> Result<(), ItemError> {
        match self.command {
            CMD_NAV_WAYPOINT => self.validate_waypoint(limits),
            CMD_DO_CHANGE_SPEED => self.validate_change_speed(),
            other => {
                Err(self.err(ItemField::Command, f64::from(other), "command not supported (NAV_WAYPOINT 16 and DO_CHANGE_SPEED 178 are)"))
            }
        }
    }

    fn validate_waypoint(&self, limits: &MissionLimits) -> Result<(), ItemError> {
        if !matches!(self.frame, FRAME_GLOBAL | FRAME_GLOBAL_RELATIVE_ALT | FRAME_GLOBAL_INT | FRAME_GLOBAL_RELATIVE_ALT_INT) {
            return Err(self.err(ItemField::Frame, f64::from(self.frame), "waypoints need a global frame (0, 3, 5 or 6)"));
        }
        // p1 hold time [s] and p2 acceptance radius [m]: NaN means "default", negative or infinite is wrong.
        for (field, v, what) in [(ItemField::Param1, self.param1, "hold time"), (ItemField::Param2, self.param2, "acceptance radius")] {
            if v.is_infinite() || v < 0.0 {
                return Err(self.err(field, f64::from(v), format!("{what} must be finite and >= 0")));
            }
        }
        // p3 pass radius and p4 yaw are not used by the sequencer; NaN (MAVSDK's default yaw) is fine.
        for (field, v) in [(ItemField::Param3, self.param3), (ItemField::Param4, self.param4)] {
            if v.is_infinite() {
                return Err(self.err(field, f64::from(v), "must be finite or NaN"));
            }
        }
        let lat = self.lat_deg();
        if !(-90.0..=90.0).contains(&lat) {
            return Err(self.err(ItemField::X, lat, "latitude beyond ±90°"));
        }
        let lon = self.lon_deg();
        if !(-180.0..=180.0).contains(&lon) {
            return Err(self.err(ItemField::Y, lon, "longitude beyond ±180°"));
        }
        let z = f64::from(self.z);
        if !z.is_finite() {
            return Err(self.err(ItemField::Z, z, "altitude must be finite"));
        }
        if z > 0.0 {
            return Err(self.err(ItemField::Z, z, "above the sea surface (an AUV waypoint has z <= 0)"));
        }
        if -z > limits.sea_floor_depth_m {
            return Err(self.err(ItemField::Z, z, format!("depth {:.1} m is below the {:.0} m sea floor", -z, limits.sea_floor_depth_m)));
        }
        Ok(())
    }

    fn validate_change_speed(&self) -> Result<(), ItemError> {
        // p1 speed type (0 air = ground for us, 1 ground; 2/3 climb/descent are refused like ArduSub),
        // p2 speed [m/s] (> 0, or -1 for "no change"), p3 throttle (-1 no change; ignored).
        if !(self.param1 == 0.0 || self.param1 == 1.0) {
            return Err(self.err(ItemField::Param1, f64::from(self.param1), "speed type must be 0 (air) or 1 (ground)"));
        }
        let s = self.param2;
        if !(s.is_finite() && (s > 0.0 || s == -1.0)) {
            return Err(self.err(ItemField::Param2, f64::from(s), "speed must be finite and > 0 m/s (or -1 for no change)"));
        }
        Ok(())
    }
}

/// A point in the local NED frame [m] of the home position.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Ned {
    pub north_m: f64,
    pub east_m: f64,
    pub down_m: f64,
}

/// The home position: the origin of local NED. Flat-earth (local tangent plane) conversion with the
/// WGS-84 meridional and prime-vertical radii at the home latitude: over Table 1's 1.35 km × 1 km the
/// error against a geodesic is below a millimetre, far under the 1e-7° (1 cm) resolution of the items.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Home {
    pub lat_deg: f64,
    pub lon_deg: f64,
}

const WGS84_A_M: f64 = 6_378_137.0;
const WGS84_E2: f64 = 6.694_379_990_14e-3;

impl Home {
    /// Meridional (north) and prime-vertical (east) radii of curvature [m] at the home latitude.
    fn radii_m(&self) -> (f64, f64) {
        let s = self.lat_deg.to_radians().sin();
        let d = 1.0 - WGS84_E2 * s * s;
        let r_n = WGS84_A_M / d.sqrt();
        let r_m = WGS84_A_M * (1.0 - WGS84_E2) / (d * d.sqrt());
        (r_m, r_n)
    }

    pub fn to_ned(&self, lat_deg: f64, lon_deg: f64, depth_m: f64) -> Ned {
        let (r_m, r_n) = self.radii_m();
        Ned {
            north_m: (lat_deg - self.lat_deg).to_radians() * r_m,
            east_m: wrap_lon_deg(lon_deg - self.lon_deg).to_radians() * r_n * self.lat_deg.to_radians().cos(),
            down_m: depth_m,
        }
    }

    /// Latitude and longitude [deg] of a local north/east offset; the longitude in (−180°, 180°].
    pub fn to_lat_lon(&self, north_m: f64, east_m: f64) -> (f64, f64) {
        let (r_m, r_n) = self.radii_m();
        let lon = self.lon_deg + (east_m / (r_n * self.lat_deg.to_radians().cos())).to_degrees();
        (self.lat_deg + (north_m / r_m).to_degrees(), wrap_lon_deg(lon))
    }

    /// The NED target of a NAV item.
    pub fn item_ned(&self, item: &MissionItem) -> Ned {
        self.to_ned(item.lat_deg(), item.lon_deg(), item.depth_m())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_item_int_payload_reads_back_raw_and_a_short_one_is_none() {
        let item = MissionItem {
            seq: 3,
            frame: 6,
            command: 16,
            current: false,
            autocontinue: true,
            param1: 1.5,
            param2: 0.0,
            param3: 0.0,
            param4: f32::NAN,
            x: 368_000_000,
            y: -1_219_000_000,
            z: -20.0,
        };
        let mut enc = auv_mavlink::frame::Encoder::new(1, 1);
        let frame = auv_mavlink::frame::EncodeMissionItem::mission_item_int(&item, &mut enc, (255, 190));
        // MAVLink 2: header 10 bytes, payload trimmed of trailing zeros, CRC 2
        let mut p = frame[10..frame.len() - 2].to_vec();
        p.resize(38, 0);
        let back = MissionItem::from_item_int_payload(&p).expect("38 bytes");
        assert_eq!((back.seq, back.frame, back.command, back.x, back.y, back.z), (3, 6, 16, 368_000_000, -1_219_000_000, -20.0));
        assert!(back.autocontinue && !back.current && back.param4.is_nan());
        assert_eq!(MissionItem::from_item_int_payload(&p[..37]), None);
    }

    fn wp(lat: f64, lon: f64, z: f32) -> MissionItem {
        MissionItem {
            seq: 3,
            frame: FRAME_GLOBAL_RELATIVE_ALT,
            command: CMD_NAV_WAYPOINT,
            current: false,
            autocontinue: true,
            param1: 0.0,
            param2: 5.0,
            param3: 0.0,
            param4: f32::NAN,
            x: deg_to_e7(lat).unwrap(),
            y: deg_to_e7(lon).unwrap(),
            z,
        }
    }

    #[test]
    fn ned_round_trip_is_centimetre_exact() {
        let home = Home { lat_deg: 36.8, lon_deg: -121.9 };
        let (lat, lon) = home.to_lat_lon(1350.0, 1000.0);
        let ned = home.to_ned(lat, lon, 170.0);
        assert!((ned.north_m - 1350.0).abs() < 1e-9 && (ned.east_m - 1000.0).abs() < 1e-9, "{ned:?}");
        // through the 1e-7° truncation of the wire format
        let item = wp(lat, lon, -170.0);
        let n = home.item_ned(&item);
        assert!((n.north_m - 1350.0).abs() < 0.02 && (n.east_m - 1000.0).abs() < 0.02, "{n:?}");
        assert_eq!(n.down_m, 170.0);
    }

    #[test]
    fn east_across_the_antimeridian_is_east() {
        // Δlon taken as −359.999° would place the waypoint 100 m east 40 000 km west
        let home = Home { lat_deg: 0.0, lon_deg: 179.9995 };
        let n = home.to_ned(0.0, -179.9995, 0.0);
        assert!((n.east_m - 111.3).abs() < 0.1, "{n:?}");
        let n = Home { lat_deg: 0.0, lon_deg: -179.9995 }.to_ned(0.0, 179.9995, 0.0);
        assert!((n.east_m + 111.3).abs() < 0.1, "{n:?}");
        let (_, lon) = home.to_lat_lon(0.0, 111.32);
        assert!(lon < -179.999 && lon > -180.0, "{lon}");
        assert!(deg_to_e7(lon).is_some());
    }

    #[test]
    fn one_degree_of_latitude_is_about_111_km() {
        let home = Home { lat_deg: 0.0, lon_deg: 0.0 };
        let n = home.to_ned(1.0, 0.0, 0.0).north_m;
        assert!((n - 110_574.0).abs() < 2.0, "want 110574 m (± 2), got {n}");
    }

    #[test]
    fn validation_names_the_field() {
        let lim = MissionLimits::default();
        assert!(wp(36.8, -121.9, -170.0).validate(&lim).is_ok());
        let e = wp(36.8, -121.9, -250.0).validate(&lim).unwrap_err();
        assert_eq!((e.field, e.field.mission_result()), (ItemField::Z, 12));
        assert!(e.to_string().contains("sea floor"), "{e}");
        let mut bad_lat = wp(36.8, -121.9, -10.0);
        bad_lat.x = 950_000_000;
        assert_eq!(bad_lat.validate(&lim).unwrap_err().field, ItemField::X);
        let mut nan_z = wp(36.8, -121.9, -10.0);
        nan_z.z = f32::NAN;
        assert_eq!(nan_z.validate(&lim).unwrap_err().field, ItemField::Z);
        let mut frame = wp(36.8, -121.9, -10.0);
        frame.frame = 1;
        assert_eq!(frame.validate(&lim).unwrap_err().field.mission_result(), 2);
        let mut cmd = wp(36.8, -121.9, -10.0);
        cmd.command = 21;
        assert_eq!(cmd.validate(&lim).unwrap_err().field.mission_result(), 3);
    }

    #[test]
    fn mavsdk_change_speed_item_is_accepted() {
        let item = MissionItem {
            seq: 2,
            frame: FRAME_MISSION,
            command: CMD_DO_CHANGE_SPEED,
            current: false,
            autocontinue: true,
            param1: 1.0,
            param2: 2.0,
            param3: -1.0,
            param4: 0.0,
            x: 0,
            y: 0,
            z: f32::NAN,
        };
        assert!(item.validate(&MissionLimits::default()).is_ok());
        let bad = MissionItem { param2: f32::NAN, ..item };
        assert_eq!(bad.validate(&MissionLimits::default()).unwrap_err().field, ItemField::Param2);
    }
}
