#![allow(clippy::excessive_precision)] // the fdlibm constants are kept digit for digit as published
//! sin and cos of one angle together, for the plant's hot path (three angles per derivative evaluation,
//! four evaluations per RK4 step: std's `sin_cos` is two separate libm calls, a large share of a step).
//!
//! Method (as in fdlibm): Cody–Waite reduction x = k·π/2 + t with π/2 split in three parts (the first
//! two with 33 significant bits, so k·part is exact for |k| < 2²⁰), |t| ≤ π/4, then the fdlibm kernel
//! polynomials of degree 13 (sin) and 14 (cos) on [−π/4, π/4]. Accuracy: within 2 ulp of `f64::sin`/
//! `f64::cos` (checked by the unit test over ±1000 rad); |x| ≥ 1e5 or non-finite falls back to std.

const FRAC_2_PI: f64 = std::f64::consts::FRAC_2_PI;
// π/2 = PIO2_1 + PIO2_2 + PIO2_3 (fdlibm's pio2_1, pio2_2, pio2_2t).
const PIO2_1: f64 = 1.570_796_326_734_125_614_17e0;
const PIO2_2: f64 = 6.077_100_506_303_965_976_60e-11;
const PIO2_3: f64 = 2.022_266_248_711_166_455_80e-21;

const S1: f64 = -1.666_666_666_666_663_243_48e-1;
const S2: f64 = 8.333_333_333_322_489_461_24e-3;
const S3: f64 = -1.984_126_982_985_794_931_34e-4;
const S4: f64 = 2.755_731_370_707_006_767_89e-6;
const S5: f64 = -2.505_076_025_340_686_341_95e-8;
const S6: f64 = 1.589_690_995_211_550_102_21e-10;

const C1: f64 = 4.166_666_666_666_660_190_37e-2;
const C2: f64 = -1.388_888_888_887_410_957_49e-3;
const C3: f64 = 2.480_158_728_947_672_941_78e-5;
const C4: f64 = -2.755_731_435_139_066_330_35e-7;
const C5: f64 = 2.087_572_321_298_174_827_90e-9;
const C6: f64 = -1.135_964_755_778_819_482_65e-11;

/// (sin x, cos x).
#[inline]
#[allow(clippy::neg_cmp_op_on_partial_ord)] // `!(|x| < 1e5)` also sends NaN to std
pub(crate) fn sin_cos(x: f64) -> (f64, f64) {
    if !(x.abs() < 1e5) {
        return x.sin_cos();
    }
    let (k, t) = if x.abs() <= std::f64::consts::FRAC_PI_4 {
        (0i64, x)
    } else {
        let k = (x * FRAC_2_PI).round();
        (k as i64, ((x - k * PIO2_1) - k * PIO2_2) - k * PIO2_3)
    };
    let z = t * t;
    let s = t + t * z * (S1 + z * (S2 + z * (S3 + z * (S4 + z * (S5 + z * S6)))));
    let hz = 0.5 * z;
    let w = 1.0 - hz;
    let c = w + (((1.0 - w) - hz) + z * z * (C1 + z * (C2 + z * (C3 + z * (C4 + z * (C5 + z * C6))))));
    match k & 3 {
        0 => (s, c),
        1 => (c, -s),
        2 => (-s, -c),
        _ => (-c, s),
    }
}

#[cfg(test)]
mod tests {
    use super::sin_cos;

    #[test]
    fn matches_std_within_two_ulp() {
        let mut worst: f64 = 0.0;
        let n = 400_000;
        for i in 0..=n {
            let x = -1000.0 + 2000.0 * (i as f64) / (n as f64);
            for x in [x, x * 1e-3, x * 1e-6] {
                let (s, c) = sin_cos(x);
                let (s0, c0) = x.sin_cos();
                // Error in units of the ulp of 1 (absolute ~2.2e-16), the scale that matters here.
                worst = worst.max((s - s0).abs().max((c - c0).abs()) / f64::EPSILON);
                if s0.abs() > 1e-300 {
                    // relative for tiny sin
                    assert!(((s - s0) / s0).abs() < 4.0 * f64::EPSILON || (s - s0).abs() < 2.0 * f64::EPSILON, "sin({x}) = {s} vs {s0}");
                }
            }
        }
        assert!(worst <= 2.0, "worst error {worst} ulp(1)");
        for x in [0.0, -0.0, 1e-300, 1e5, -3e7, f64::NAN, f64::INFINITY] {
            let (s, c) = sin_cos(x);
            let (s0, c0) = x.sin_cos();
            assert!((s == s0 || (s.is_nan() && s0.is_nan())) && (c == c0 || (c.is_nan() && c0.is_nan())), "{x}");
        }
    }
}
