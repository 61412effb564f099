//! Eq. (20)–(21): speed-kept strategy, and the bound [u_min, u_max] on u_com.
//!
//! u_com(t+1) = u_0, u_0 ∈ {u_max, u_min}                                                 (20)
//! e(t) = u_0 − û(t)                                                                       (21)
//!
//! Reading: (20) says that once the command has reached u_max (or u_min) it stays there. We apply
//! the bound to every strategy's result ([`clamp_command`]), which is exactly that, and give the
//! speed-kept strategy a zero increment: between the bounds it holds the current command (our
//! extension, so that the switching law may select it anywhere), at a bound it is (20).

/// u_com(t+1) under the speed-kept strategy: u_max if the command has reached u_max, u_min if it
/// has reached u_min, otherwise the command is held.
pub fn kept_command(u_com_mps: f64, u_min_mps: f64, u_max_mps: f64) -> f64 {
    clamp_command(u_com_mps, u_min_mps, u_max_mps)
}

/// u_com kept within [u_min, u_max] (§4.3, §5: 1.8–2.5 m/s). A NaN command falls to u_min.
pub fn clamp_command(u_com_mps: f64, u_min_mps: f64, u_max_mps: f64) -> f64 {
    if u_com_mps.is_nan() {
        return u_min_mps;
    }
    u_com_mps.clamp(u_min_mps, u_max_mps)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kept_at_bounds_and_held_between() {
        assert_eq!(kept_command(2.7, 1.8, 2.5), 2.5);
        assert_eq!(kept_command(2.5, 1.8, 2.5), 2.5);
        assert_eq!(kept_command(1.2, 1.8, 2.5), 1.8);
        assert_eq!(kept_command(2.1, 1.8, 2.5), 2.1);
        assert_eq!(clamp_command(f64::NAN, 1.8, 2.5), 1.8);
        assert_eq!(clamp_command(f64::INFINITY, 1.8, 2.5), 2.5);
    }
}
