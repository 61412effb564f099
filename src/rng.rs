//! The one seeded pseudo-random generator of `auvspeed`: SplitMix64 (Steele, Lea, Flood 2014; the
//! seeding generator of xoshiro), no dependency, so the flight binary stays free of `rand`.
//!
//! Used where a reproducible sample is wanted: the random convex blends of the observer-gain
//! verification (`observer::gains`), the T-S approximation-error sampling (`observer::rules`), and the
//! tests' and benches' synthetic data. Every seed, 0 included, gives a full-period stream; the same
//! seed gives the same stream on every platform.
//!
//! Why not shared with `auv-sitl`: the vehicle's sensor noise is a `rand_chacha::ChaCha8Rng` seeded
//! with `SimConfig.seed` and drawn through `rand_distr::StandardNormal` (`sitl/src/sensors/mod.rs`);
//! that stream *is* the simulated trajectory (the lockstep state hashes), so it cannot be swapped for
//! this one, and moving a one-line `ChaCha8Rng::seed_from_u64` into a shared crate would only pull
//! `rand` into the companion. Neither MAVLink crate is a home for a PRNG; in this crate it is
//! the one generator (the gain verification and the campaigns draw from it too).

/// SplitMix64 with its 64-bit state (the seed).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SplitMix64(pub u64);

impl SplitMix64 {
    pub fn new(seed: u64) -> Self {
        SplitMix64(seed)
    }

    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1), 53 bits.
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in 0..n (modulo reduction: the bias is below n / 2⁶⁴); 0 for n = 0.
    pub fn below(&mut self, n: u64) -> u64 {
        if n == 0 { 0 } else { self.next_u64() % n }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reference_vectors() {
        let mut r = SplitMix64::new(0);
        assert_eq!([r.next_u64(), r.next_u64(), r.next_u64()], [0xe220_a839_7b1d_cdaf, 0x6e78_9e6a_a1b9_65f4, 0x06c4_5d18_8009_454f]);
        let mut r = SplitMix64(1_234_567);
        assert_eq!([r.next_u64(), r.next_u64()], [6_457_827_717_110_365_317, 3_203_168_211_198_807_973]);
    }

    #[test]
    fn uniform_and_bounded() {
        let mut r = SplitMix64::new(42);
        let xs: Vec<f64> = (0..10_000).map(|_| r.next_f64()).collect();
        assert!(xs.iter().all(|x| (0.0..1.0).contains(x)));
        let mean = xs.iter().sum::<f64>() / xs.len() as f64;
        assert!((mean - 0.5).abs() < 0.02, "{mean}");
        assert!((0..1000).all(|_| r.below(5) < 5));
        assert_eq!(r.below(0), 0);
        let (mut a, mut b) = (SplitMix64::new(7), SplitMix64::new(7));
        assert!((0..100).all(|_| a.next_u64() == b.next_u64()), "same seed, same stream");
    }
}
