//! Geodesy shared by the vehicle (auv-sitl's `mission::Home`, which places waypoints in local NED
//! and back) and the companion (its preview's `route`, which places the downloaded mission the same
//! way): both must wrap longitudes alike, or the two disagree on where a waypoint is.

/// A longitude or a difference of longitudes wrapped into (−180°, 180°]: east across the
/// antimeridian is east (home 179.9995°, waypoint −179.9995° is 0.001° east, not 359.999° west).
/// A value already in the range is returned unchanged, bit for bit.
pub fn wrap_lon_deg(d: f64) -> f64 {
    if d > 180.0 {
        d - 360.0
    } else if d <= -180.0 {
        d + 360.0
    } else {
        d
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wraps_into_the_half_open_range_and_keeps_values_in_it() {
        assert_eq!(wrap_lon_deg(180.0), 180.0);
        assert_eq!(wrap_lon_deg(-180.0), 180.0);
        assert!((wrap_lon_deg(-359.999) - 0.001).abs() < 1e-9);
        assert!((wrap_lon_deg(359.999) + 0.001).abs() < 1e-9);
        assert_eq!(wrap_lon_deg(-121.9_f64).to_bits(), (-121.9_f64).to_bits());
        assert_eq!(wrap_lon_deg(0.0).to_bits(), 0.0_f64.to_bits());
    }
}
