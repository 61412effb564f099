//! The downloaded mission as a route in the vehicle's local NED frame, and what lies ahead on it.
//!
//! Waypoints are the NAV_WAYPOINT items (MAV_CMD 16) in a global frame (0, 3, 5, 6: x, y are
//! latitude and longitude ×1e7, z is the altitude, negative below the surface), placed in the
//! local frame of HOME_POSITION (LOCAL_POSITION_NED's origin) with the WGS-84 meridian and prime
//! vertical radii at the home latitude, as auv-sitl's own sequencer does. A seq 0 in frame 0 is the
//! home item in ArduPilot's convention and is not flown (auv-sitl, MAVProxy and QGC WPL files); other
//! items (DO_CHANGE_SPEED) are not positions and are skipped. A waypoint in a local or unknown
//! frame makes the route unusable (the preview then stays off): it would be guesswork.

use auv_mavlink::geo::wrap_lon_deg;

use super::download::{Item, Mission};

const WGS84_A_M: f64 = 6_378_137.0;
const WGS84_E2: f64 = 6.694_379_990_14e-3;
const CMD_NAV_WAYPOINT: u16 = 16;
const GLOBAL_FRAMES: [u8; 4] = [0, 3, 5, 6];

/// One waypoint of the route.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Waypoint {
    pub seq: u16,
    pub north_m: f64,
    pub east_m: f64,
    pub depth_m: f64,
    /// The item's acceptance radius (param2 > 0), else None: the autopilot's default.
    pub radius_m: Option<f64>,
}

/// The flown waypoints in local NED.
#[derive(Debug, Clone, PartialEq)]
pub struct Route {
    pub points: Vec<Waypoint>,
}

/// The next turn on the route: at waypoint `at`, the course changes by `angle_rad` (signed, + to
/// starboard), `dist_m` ahead horizontally.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Turn {
    pub at: Waypoint,
    pub angle_rad: f64,
}

impl Route {
    /// The route of `mission` around `home` (latitude, longitude in degrees).
    pub fn new(mission: &Mission, home_deg: (f64, f64)) -> Result<Self, String> {
        let (lat0, lon0) = home_deg;
        if !(lat0.is_finite() && lon0.is_finite() && lat0.abs() < 89.0 && lon0.abs() <= 180.0) {
            return Err(format!("home position {lat0}, {lon0} is not usable"));
        }
        let s = lat0.to_radians().sin();
        let d = 1.0 - WGS84_E2 * s * s;
        let r_n = WGS84_A_M / d.sqrt();
        let r_m = WGS84_A_M * (1.0 - WGS84_E2) / (d * d.sqrt());
        let is_home = |it: &Item| it.seq == 0 && it.frame == 0 && it.command == CMD_NAV_WAYPOINT;
        let mut points = Vec::new();
        for it in mission.items.iter().filter(|it| it.command == CMD_NAV_WAYPOINT && !is_home(it)) {
            if !GLOBAL_FRAMES.contains(&it.frame) {
                return Err(format!("waypoint {} in frame {}: only global frames are previewed", it.seq, it.frame));
            }
            let (lat, lon) = (f64::from(it.x) * 1e-7, f64::from(it.y) * 1e-7);
            points.push(Waypoint {
                seq: it.seq,
                north_m: (lat - lat0).to_radians() * r_m,
                east_m: wrap_lon_deg(lon - lon0).to_radians() * r_n * lat0.to_radians().cos(),
                depth_m: -f64::from(it.z),
                radius_m: (it.param2 > 0.0).then_some(f64::from(it.param2)),
            });
        }
        if points.is_empty() {
            return Err("the mission has no waypoint".to_string());
        }
        Ok(Self { points })
    }

    /// Index of the waypoint the vehicle flies to when MISSION_CURRENT is `seq`: the first waypoint
    /// at or after it (a DO item is passed at once).
    pub fn target_index(&self, seq: u16) -> Option<usize> {
        self.points.iter().position(|p| p.seq >= seq)
    }

    /// Course of the leg into point `i` (from point i−1, or from `from` for the first leg), rad
    /// (0 north, + east); None for a leg shorter than 1 m.
    pub fn leg_course_rad(&self, i: usize, from: (f64, f64)) -> Option<f64> {
        let b = self.points.get(i)?;
        let (n0, e0) = if i > 0 { (self.points[i - 1].north_m, self.points[i - 1].east_m) } else { from };
        let (dn, de) = (b.north_m - n0, b.east_m - e0);
        (dn.hypot(de) >= 1.0).then(|| de.atan2(dn))
    }

    /// The turn at point `i`: the course change between the leg into it and the leg out of it.
    /// None at the last waypoint (the vehicle holds its course there) or for legs under 1 m.
    pub fn turn_at(&self, i: usize, from: (f64, f64)) -> Option<Turn> {
        let course_in = self.leg_course_rad(i, from)?;
        let course_out = self.leg_course_rad(i + 1, from)?;
        Some(Turn { at: self.points[i], angle_rad: wrap_pi(course_out - course_in) })
    }
}

/// An angle wrapped into (−π, π].
pub fn wrap_pi(a: f64) -> f64 {
    let t = a.rem_euclid(std::f64::consts::TAU);
    if t > std::f64::consts::PI { t - std::f64::consts::TAU } else { t }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wp(seq: u16, frame: u8, north_m: f64, east_m: f64, depth_m: f32) -> Item {
        // 1e-7 deg of latitude ≈ 1.1 cm: place points by metres at the home latitude 36.6°
        let lat = 36.6 + north_m / 111_000.0;
        let lon = -121.9 + east_m / (111_000.0 * 36.6f64.to_radians().cos());
        Item { seq, frame, command: 16, param2: 0.0, x: (lat * 1e7).round() as i32, y: (lon * 1e7).round() as i32, z: -depth_m }
    }

    #[test]
    fn comb_turns_and_skips_home_and_do_items() {
        let mut items = vec![wp(0, 0, 0.0, 0.0, 0.0), wp(1, 3, 0.0, 0.0, 5.0)];
        items.push(Item { seq: 2, frame: 2, command: 178, param2: 2.2, x: 0, y: 0, z: 0.0 });
        items.extend([wp(3, 3, 200.0, 0.0, 5.0), wp(4, 3, 200.0, 50.0, 5.0), wp(5, 3, 0.0, 50.0, 5.0)]);
        let r = Route::new(&Mission { items, opaque_id: 0 }, (36.6, -121.9)).unwrap();
        assert_eq!(r.points.iter().map(|p| p.seq).collect::<Vec<_>>(), [1, 3, 4, 5]);
        assert!((r.points[1].north_m - 200.0).abs() < 1.0, "{:?}", r.points[1]);
        // MISSION_CURRENT 2 (the DO item) flies to seq 3
        assert_eq!(r.target_index(2), Some(1));
        // north then east: +90° (starboard); east then south: +90°
        let t = r.turn_at(1, (0.0, 0.0)).unwrap();
        assert!((t.angle_rad.to_degrees() - 90.0).abs() < 1.0, "{}", t.angle_rad.to_degrees());
        assert!((r.turn_at(2, (0.0, 0.0)).unwrap().angle_rad.to_degrees() - 90.0).abs() < 1.0);
        assert_eq!(r.turn_at(3, (0.0, 0.0)), None, "no turn at the last waypoint");
    }

    #[test]
    fn local_frame_and_empty_missions_are_refused() {
        let e = Route::new(&Mission { items: vec![wp(0, 1, 0.0, 0.0, 1.0)], opaque_id: 0 }, (36.6, -121.9)).unwrap_err();
        assert!(e.contains("frame 1"), "{e}");
        let e = Route::new(&Mission { items: vec![wp(0, 0, 0.0, 0.0, 1.0)], opaque_id: 0 }, (36.6, -121.9)).unwrap_err();
        assert!(e.contains("no waypoint"), "{e}");
        assert!(Route::new(&Mission { items: vec![wp(1, 3, 0.0, 0.0, 1.0)], opaque_id: 0 }, (f64::NAN, 0.0)).is_err());
    }

    #[test]
    fn east_across_the_antimeridian_is_east() {
        // home 179.9995°, a waypoint at −179.9995°: a Δlon of −359.999° would place it
        // 40 000 km west
        let it = Item { seq: 1, frame: 3, command: 16, param2: 0.0, x: 0, y: -1_799_995_000, z: -5.0 };
        let r = Route::new(&Mission { items: vec![it], opaque_id: 0 }, (0.0, 179.9995)).unwrap();
        assert!((r.points[0].east_m - 111.3).abs() < 0.1, "{:?}", r.points[0]);
    }

    #[test]
    fn wrap() {
        assert!((wrap_pi(3.0 * std::f64::consts::PI / 2.0) + std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        assert!((wrap_pi(-0.1) + 0.1).abs() < 1e-12);
    }
}
