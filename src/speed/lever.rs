//! Eq. (13)–(15): lever-plane (horizontal) variable-speed strategy.
//!
//! f1 = tan[(−|r̂| + k)·n] / 14.26, k = m/2, n = 3/m                                       (14)
//! u_com(t+1) = u_com(t) + k1·f1                                                          (13)
//!
//! Readings (docs/paper-map.md §3.7):
//! - Only r̂ enters, although the paper writes f1(v̂, r̂).
//! - r̂ is taken in **deg/s** (the caller's rad/s are converted here): m is then a plain yaw-rate
//!   bound of a few °/s (default 6 °/s; the vehicle turns at 3–6 °/s), k = m/2 the neutral rate.
//! - n = 3/m maps |r̂| ∈ [0, m] onto a tan argument in [+1.5, −1.5] rad; tan(1.5) ≈ 14.101, so the
//!   division by 14.26 keeps f1 within ±0.989. **|r̂| is clamped to [0, m]**: beyond m the argument
//!   passes −π/2 at |r̂| ≈ 1.024·m, where tan diverges and then changes sign — an unclamped turn
//!   slightly faster than m would command an unbounded (and then wrongly signed) speed change.
//! - (13) is a step of unstated period; we apply it as a rate, Δu_com = k1·f1·dt (k1 in m/s²).

/// The paper's divisor in (14).
pub const F1_DIVISOR: f64 = 14.26;

/// f1 of eq. (14) for a yaw rate `r_radps` (rad/s) and the bound `m_dps` (deg/s). Returns a value in
/// about [−0.989, +0.989]: positive (accelerate) for |r̂| < m/2, negative (decelerate) above.
pub fn f1(r_radps: f64, m_dps: f64) -> f64 {
    let r_abs_dps = (r_radps.abs().to_degrees()).clamp(0.0, m_dps);
    let k = 0.5 * m_dps;
    let n = 3.0 / m_dps;
    ((k - r_abs_dps) * n).tan() / F1_DIVISOR
}

/// Increment of u_com over one tick by (13), in m/s: k1·f1·dt.
pub fn increment_mps(r_radps: f64, m_dps: f64, k1_mps2: f64, dt_s: f64) -> f64 {
    k1_mps2 * f1(r_radps, m_dps) * dt_s
}

/// ∂f1/∂r at the neutral point r = +k, per rad/s (used to linearise the lever strategy for the
/// switching law): −n/14.26 per deg/s, times 180/π.
pub fn slope_at_neutral_per_radps(m_dps: f64) -> f64 {
    -(3.0 / m_dps) / F1_DIVISOR * 180.0 / std::f64::consts::PI
}

#[cfg(test)]
mod tests {
    use super::*;

    const M: f64 = 6.0;

    #[test]
    fn f1_limits() {
        assert!((f1(0.0, M) - 1.5f64.tan() / 14.26).abs() < 1e-12);
        assert!((f1(0.0, M) - 0.98888).abs() < 1e-4, "f1(0) = {}", f1(0.0, M));
        assert!(f1(3f64.to_radians(), M).abs() < 1e-12, "f1(k) = 0");
        assert!((f1(6f64.to_radians(), M) + 0.98888).abs() < 1e-4);
        // symmetric in the sign of r
        assert_eq!(f1(-2f64.to_radians(), M), f1(2f64.to_radians(), M));
    }

    #[test]
    fn f1_clamped_beyond_m() {
        let at_m = f1(6f64.to_radians(), M);
        for r_dps in [6.1f64, 6.2, 7.0, 20.0, 1000.0] {
            assert_eq!(f1(r_dps.to_radians(), M), at_m, "r = {r_dps} deg/s");
        }
        // without the clamp, tan would cross its pole near 1.024·m and flip sign
        let unclamped = |r_dps: f64| ((3.0 - r_dps) * 0.5f64).tan() / 14.26;
        assert!(unclamped(6.5) > 0.0);
    }

    #[test]
    fn f1_monotone_decreasing_in_abs_r() {
        let mut prev = f64::INFINITY;
        for i in 0..=60 {
            let v = f1((i as f64 * 0.1).to_radians(), M);
            assert!(v < prev);
            assert!(v.abs() < 0.99);
            prev = v;
        }
    }

    #[test]
    fn slope_matches_finite_difference() {
        let r = 3f64.to_radians();
        let h = 1e-7;
        let fd = (f1(r + h, M) - f1(r - h, M)) / (2.0 * h);
        assert!((fd - slope_at_neutral_per_radps(M)).abs() < 1e-5 * fd.abs());
    }
}
