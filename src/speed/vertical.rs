//! Eq. (17)–(19): vertical-plane variable-speed strategy.
//!
//! f2 = bell(q̂)·s  if |Δθ| > ε1,  0 otherwise,   bell(q̂) = 1 / (1 + |(q̂ − c)/4|²)          (18)
//! Δθ = θ̂ − θ_min if ŵ < −ε2;  θ_max − θ̂ if ŵ > ε2;  0 otherwise                        (18)
//! u_com(t+1) = u_com(t) + k2·f2                                                          (17)
//!
//! Units: q̂ and c in **deg/s** (the constant 4 is then a pitch-rate width of 4 °/s, typical of this
//! vehicle; in rad/s the bell would be flat over every reachable pitch rate), θ in degrees, ŵ in
//! m/s. Angles arrive in rad / rad/s and are converted here. Signs are NED/MAVLink: θ > 0 nose up,
//! so a dive drives θ toward θ_min = −25°, an ascent toward θ_max = +25°; w is the body heave
//! velocity (positive down the body z axis).
//!
//! ## Which sign, and why (docs/paper-map.md §3.8)
//! The text (§4.2) wants: **full speed at the start of a dive** (reach the pitch bound fast) and
//! **low speed once the target pitch/depth is reached** (cut the overshoot) — and, by symmetry, the
//! same on an ascent.
//!
//! The Δθ cases are consistent with NED. With flight-path angle γ, the body heave is
//! w = V·sin(θ − γ): while the nose pitches toward a bound the velocity vector lags it, so entering
//! a dive gives w < 0 (case θ_min) and entering an ascent w > 0 (case θ_max); when the vehicle
//! levels off again the nose leads the other way and w changes sign. In a steady dive w ≈ 0 and f2
//! sits in the ε2 dead band; at the bound (|Δθ| ≤ ε1) it is 0 too — "speed kept".
//!
//! The printed sign, sign(ŵ − ε2), is +1 in the θ_max case and −1 in the θ_min case. On an ascent
//! that is the intent (enter: +, level off near the surface: −), on a dive it is the opposite
//! (enter: decelerate, level off at depth: accelerate). The other typographic reading, an exponent
//! 2·sign(ŵ − ε2) as in a generalised bell 1/(1+|x|^{2b}), is ≥ 0 everywhere and can never slow the
//! vehicle. **OUR reading**: the magnitude is the bell; the sign is +1 (accelerate) while the pitch
//! is on the same side of level as the bound that the Δθ case points at and has not passed it
//! (reaching for the bound), and −1 when the pitch is on the other side (levelling off: target
//! pitch or depth reached) or beyond the bound (Δθ < −ε1: less speed, less pitch authority).
//! Equivalently s = sign(Δθ)·side with side = +1 iff θ̂·θ_bound ≥ 0. It coincides with the printed
//! sign on an ascent and flips it on a dive. [`f2_as_printed`] keeps the printed form for
//! comparison; the tests show where the two differ.

use super::SpeedParams;

/// The pitch bound that the Δθ case of (18) points at, and Δθ itself (degrees).
/// `None` when |ŵ| ≤ ε2 (not manoeuvring vertically: Δθ = 0).
pub fn delta_theta_deg(w_mps: f64, theta_rad: f64, p: &SpeedParams) -> Option<(f64, f64)> {
    let theta_deg = theta_rad.to_degrees();
    if w_mps < -p.eps2_mps {
        Some((p.theta_min_deg, theta_deg - p.theta_min_deg))
    } else if w_mps > p.eps2_mps {
        Some((p.theta_max_deg, p.theta_max_deg - theta_deg))
    } else {
        None
    }
}

/// The bell of (18), 1 / (1 + ((q − c)/width)²), with q and c in deg/s. In (0, 1].
pub fn bell(q_dps: f64, c_dps: f64, width_dps: f64) -> f64 {
    let x = (q_dps - c_dps) / width_dps;
    1.0 / (1.0 + x * x)
}

/// f2 of eq. (18), OUR sign reading (see the module docs). In [−1, 1].
pub fn f2(w_mps: f64, q_radps: f64, theta_rad: f64, p: &SpeedParams) -> f64 {
    let Some((bound_deg, dtheta_deg)) = delta_theta_deg(w_mps, theta_rad, p) else {
        return 0.0;
    };
    if dtheta_deg.abs() <= p.eps1_deg {
        return 0.0;
    }
    let same_side = theta_rad.to_degrees() * bound_deg >= 0.0;
    let s = if same_side { dtheta_deg.signum() } else { -1.0 };
    s * bell(q_radps.to_degrees(), p.c_pitch_dps, p.bell_width_dps)
}

/// f2 exactly as printed, sign(ŵ − ε2)·bell(q̂) (multiplicative reading of the sign), for
/// comparison only: it contradicts the text on a dive.
pub fn f2_as_printed(w_mps: f64, q_radps: f64, theta_rad: f64, p: &SpeedParams) -> f64 {
    let Some((_, dtheta_deg)) = delta_theta_deg(w_mps, theta_rad, p) else {
        return 0.0;
    };
    if dtheta_deg.abs() <= p.eps1_deg {
        return 0.0;
    }
    let s = (w_mps - p.eps2_mps).signum();
    s * bell(q_radps.to_degrees(), p.c_pitch_dps, p.bell_width_dps)
}

/// Increment of u_com over one tick by (17), in m/s: k2·f2·dt.
pub fn increment_mps(w_mps: f64, q_radps: f64, theta_rad: f64, p: &SpeedParams, dt_s: f64) -> f64 {
    p.k2_mps2 * f2(w_mps, q_radps, theta_rad, p) * dt_s
}

/// Largest |∂bell/∂q| per rad/s (at |q − c| = width/√3): 3√3/8 / width per deg/s, times 180/π.
/// Used to linearise the vertical strategy for the switching law.
pub fn bell_max_slope_per_radps(width_dps: f64) -> f64 {
    3.0 * 3f64.sqrt() / 8.0 / width_dps * 180.0 / std::f64::consts::PI
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p() -> SpeedParams {
        SpeedParams::default()
    }
    fn d(x: f64) -> f64 {
        x.to_radians()
    }

    #[test]
    fn zero_in_level_flight_and_at_the_bound() {
        // |ŵ| ≤ ε2: Δθ = 0 ⇒ f2 = 0 whatever q and θ
        assert_eq!(f2(0.0, d(5.0), d(-10.0), &p()), 0.0);
        assert_eq!(f2(0.029, d(5.0), d(10.0), &p()), 0.0);
        // at the dive bound, within ε1 = 2°
        assert_eq!(f2(-0.1, 0.0, d(-24.0), &p()), 0.0);
        assert_eq!(f2(-0.1, 0.0, d(-26.5), &p()), 0.0);
        // at the ascent bound
        assert_eq!(f2(0.1, 0.0, d(23.5), &p()), 0.0);
    }

    #[test]
    fn dive_accelerates_on_entry_and_decelerates_when_levelling() {
        // entry: nose going down, body w < 0, θ between 0 and −25°
        for th in [0.0, -3.0, -10.0, -20.0] {
            assert!(f2(-0.1, d(-2.0), d(th), &p()) > 0.0, "entry θ = {th}");
        }
        // levelling off at depth: nose coming up, w > 0, θ still negative
        for th in [-20.0, -10.0, -3.0] {
            assert!(f2(0.1, d(2.0), d(th), &p()) < 0.0, "levelling θ = {th}");
        }
        // pitch beyond the bound: slow down
        assert!(f2(-0.1, 0.0, d(-30.0), &p()) < 0.0);
    }

    #[test]
    fn ascent_accelerates_on_entry_and_decelerates_when_levelling() {
        for th in [0.0, 3.0, 10.0, 20.0] {
            assert!(f2(0.1, d(2.0), d(th), &p()) > 0.0, "entry θ = {th}");
        }
        for th in [20.0, 10.0, 3.0] {
            assert!(f2(-0.1, d(-2.0), d(th), &p()) < 0.0, "levelling θ = {th}");
        }
        assert!(f2(0.1, 0.0, d(30.0), &p()) < 0.0);
    }

    #[test]
    fn printed_sign_agrees_on_ascent_and_contradicts_on_dive() {
        let pp = p();
        // ascent entry and levelling: same as ours
        assert_eq!(f2_as_printed(0.1, d(2.0), d(10.0), &pp), f2(0.1, d(2.0), d(10.0), &pp));
        assert_eq!(f2_as_printed(-0.1, d(-2.0), d(10.0), &pp), f2(-0.1, d(-2.0), d(10.0), &pp));
        // dive entry: printed decelerates, the text (and ours) accelerates
        assert!(f2_as_printed(-0.1, d(-2.0), d(-10.0), &pp) < 0.0);
        assert!(f2(-0.1, d(-2.0), d(-10.0), &pp) > 0.0);
        // dive levelling: printed accelerates
        assert!(f2_as_printed(0.1, d(2.0), d(-10.0), &pp) > 0.0);
    }

    #[test]
    fn bell_shape() {
        assert_eq!(bell(0.0, 0.0, 4.0), 1.0);
        assert!((bell(4.0, 0.0, 4.0) - 0.5).abs() < 1e-15);
        assert!((bell(-4.0, 0.0, 4.0) - 0.5).abs() < 1e-15);
        assert!((bell(8.0, 0.0, 4.0) - 0.2).abs() < 1e-15);
        // magnitude of f2 is the bell of q̂ in deg/s
        let v = f2(-0.1, d(4.0), d(-10.0), &p());
        assert!((v - 0.5).abs() < 1e-12);
        // finite-difference check of the slope bound
        let x = 4.0 / 3f64.sqrt();
        let h = 1e-6;
        let fd = (bell(x + h, 0.0, 4.0) - bell(x - h, 0.0, 4.0)) / (2.0 * h) * 180.0 / std::f64::consts::PI;
        assert!((fd.abs() - bell_max_slope_per_radps(4.0)).abs() < 1e-6);
    }
}
