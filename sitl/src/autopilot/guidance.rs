//! Horizontal line-of-sight (LOS) guidance along a leg, and angle helpers.
//!
//! Lookahead-based LOS (Fossen, *Handbook of Marine Craft Hydrodynamics and Motion Control*, §12.4):
//! with the leg from A to B at path angle α and the cross-track error e (positive to the right of the
//! leg, looking from A to B), the desired heading is ψ_d = α + atan(−e / Δ). A constant lookahead Δ
//! gives a first-order-like convergence of e with time constant ≈ Δ/U; no integral term is used, so a
//! cross current leaves a small steady offset e ≈ Δ·tan(crab angle) (≈ 3 m for 0.25 m/s across a leg
//! at 2 m/s with Δ = 25 m).

use crate::mission::Ned;

/// Wraps an angle to (−π, π].
pub fn wrap_pi(a_rad: f64) -> f64 {
    if !a_rad.is_finite() {
        return a_rad;
    }
    let two_pi = std::f64::consts::TAU;
    let mut x = a_rad % two_pi;
    if x > std::f64::consts::PI {
        x -= two_pi;
    } else if x <= -std::f64::consts::PI {
        x += two_pi;
    }
    x
}

/// Where the vehicle stands with respect to a leg.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LegGeometry {
    /// Path angle of the leg A→B [rad] (NED, from north towards east).
    pub path_rad: f64,
    /// Cross-track error [m], positive to the right (starboard side) of the leg.
    pub cross_track_m: f64,
    /// Distance travelled along the leg from A [m].
    pub along_track_m: f64,
    pub leg_length_m: f64,
    /// Horizontal distance to B [m].
    pub dist_to_end_m: f64,
    /// LOS desired heading [rad], wrapped.
    pub heading_cmd_rad: f64,
}

/// LOS geometry for the vehicle at (`north_m`, `east_m`) on the leg `a` → `b` with lookahead
/// `lookahead_m`. A leg shorter than 1 m (A = B, e.g. the first leg when the vehicle starts on its
/// target) degenerates to pointing straight at B.
pub fn los(a: &Ned, b: &Ned, north_m: f64, east_m: f64, lookahead_m: f64) -> LegGeometry {
    let (dn, de) = (b.north_m - a.north_m, b.east_m - a.east_m);
    let leg = dn.hypot(de);
    let to_end = (b.north_m - north_m).hypot(b.east_m - east_m);
    if leg < 1.0 {
        let h = (b.east_m - east_m).atan2(b.north_m - north_m);
        return LegGeometry {
            path_rad: h,
            cross_track_m: 0.0,
            along_track_m: 0.0,
            leg_length_m: leg,
            dist_to_end_m: to_end,
            heading_cmd_rad: wrap_pi(h),
        };
    }
    let alpha = de.atan2(dn);
    let (s, c) = alpha.sin_cos();
    let (pn, pe) = (north_m - a.north_m, east_m - a.east_m);
    let along = pn * c + pe * s;
    let cross = -pn * s + pe * c;
    let cmd = alpha + (-cross / lookahead_m.max(1e-3)).atan();
    LegGeometry {
        path_rad: alpha,
        cross_track_m: cross,
        along_track_m: along,
        leg_length_m: leg,
        dist_to_end_m: to_end,
        heading_cmd_rad: wrap_pi(cmd),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};

    fn ned(n: f64, e: f64) -> Ned {
        Ned { north_m: n, east_m: e, down_m: 0.0 }
    }

    #[test]
    fn wrap() {
        assert!((wrap_pi(3.0 * PI) - PI).abs() < 1e-12);
        assert!((wrap_pi(-PI) - PI).abs() < 1e-12);
        assert!((wrap_pi(0.1 - 4.0 * PI) - 0.1).abs() < 1e-12);
        assert!((wrap_pi(-FRAC_PI_2 - 2.0 * PI) + FRAC_PI_2).abs() < 1e-12);
    }

    #[test]
    fn los_steers_back_onto_the_leg() {
        // leg northwards; vehicle 25 m east (right) of it, lookahead 25 m: command 45° to the left
        let g = los(&ned(0.0, 0.0), &ned(100.0, 0.0), 50.0, 25.0, 25.0);
        assert!((g.cross_track_m - 25.0).abs() < 1e-12 && (g.along_track_m - 50.0).abs() < 1e-12);
        assert!((g.heading_cmd_rad + FRAC_PI_4).abs() < 1e-12, "{g:?}");
        // leg eastwards, vehicle north (left) of it → steer right (south of east)
        let g = los(&ned(300.0, 0.0), &ned(300.0, 1000.0), 310.0, 500.0, 10.0);
        assert!((g.path_rad - FRAC_PI_2).abs() < 1e-12);
        assert!(g.cross_track_m < 0.0 && g.heading_cmd_rad > FRAC_PI_2, "{g:?}");
        // on the leg: the path angle; westward legs wrap to ±π
        let g = los(&ned(0.0, 1000.0), &ned(0.0, 0.0), 0.0, 500.0, 25.0);
        assert!((g.heading_cmd_rad.abs() - FRAC_PI_2).abs() < 1e-12 && g.heading_cmd_rad < 0.0);
        let g = los(&ned(100.0, 0.0), &ned(0.0, 0.0), 50.0, 0.0, 25.0);
        assert!((g.heading_cmd_rad.abs() - PI).abs() < 1e-12);
    }

    #[test]
    fn degenerate_leg_points_at_the_end() {
        let g = los(&ned(5.0, 5.0), &ned(5.0, 5.0), 0.0, 0.0, 25.0);
        assert!((g.heading_cmd_rad - FRAC_PI_4).abs() < 1e-12);
        assert!((g.dist_to_end_m - 50f64.sqrt()).abs() < 1e-12);
    }
}
