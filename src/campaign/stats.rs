//! Means with 95 % confidence intervals (Student's t), and the frontier at a given mission time.
//!
//! The interval of a mean of n values is mean ± t₀.₉₇₅(n−1)·s/√n, s the sample standard deviation:
//! the seeds and currents of a campaign are independent draws, the metric's distribution is not
//! known, and n is small (tens), so the t interval rather than the normal one. A paired difference
//! (strategy − frontier on the same condition) gets the same interval over its n pairs.

/// t₀.₉₇₅ for 1..=30 degrees of freedom (the usual table, 3 decimals).
const T975: [f64; 30] = [
    12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160, 2.145, 2.131, 2.120, 2.110, 2.101, 2.093,
    2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056, 2.052, 2.048, 2.045, 2.042,
];

/// The 0.975 quantile of Student's t with `df` degrees of freedom: the table to 30, above it the
/// Cornish–Fisher expansion around the normal quantile (error < 1e-3 from 31 on).
pub fn t975(df: usize) -> f64 {
    if df == 0 {
        return f64::INFINITY;
    }
    if let Some(t) = T975.get(df - 1) {
        return *t;
    }
    let z: f64 = 1.959_963_985;
    let n = df as f64;
    let g1 = (z.powi(3) + z) / 4.0;
    let g2 = (5.0 * z.powi(5) + 16.0 * z.powi(3) + 3.0 * z) / 96.0;
    let g3 = (3.0 * z.powi(7) + 19.0 * z.powi(5) + 17.0 * z.powi(3) - 15.0 * z) / 384.0;
    z + g1 / n + g2 / (n * n) + g3 / (n * n * n)
}

/// A mean and its 95 % interval.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ci {
    pub n: usize,
    pub mean: f64,
    /// Half-width; NaN when n < 2.
    pub half: f64,
}

impl Ci {
    pub fn lo(&self) -> f64 {
        self.mean - self.half
    }
    pub fn hi(&self) -> f64 {
        self.mean + self.half
    }
}

/// Mean and 95 % interval of the finite values; `None` when there are none.
pub fn ci(values: &[f64]) -> Option<Ci> {
    let v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    let n = v.len();
    if n == 0 {
        return None;
    }
    let mean = v.iter().sum::<f64>() / n as f64;
    if n < 2 {
        return Some(Ci { n, mean, half: f64::NAN });
    }
    let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
    Some(Ci { n, mean, half: t975(n - 1) * (var / n as f64).sqrt() })
}

/// y at `x` on the polyline through `points` (sorted by x here), linear between the two neighbours;
/// `None` outside [min x, max x] (no extrapolation: a strategy faster or slower than every
/// constant-speed run has no frontier value to compare with).
pub fn interpolate(points: &[(f64, f64)], x: f64) -> Option<f64> {
    let mut p: Vec<(f64, f64)> = points.iter().copied().filter(|(a, b)| a.is_finite() && b.is_finite()).collect();
    p.sort_by(|a, b| a.0.total_cmp(&b.0));
    let (first, last) = (p.first()?, p.last()?);
    if !(x >= first.0 && x <= last.0) {
        return None;
    }
    for w in p.windows(2) {
        let ((x0, y0), (x1, y1)) = (w[0], w[1]);
        if x >= x0 && x <= x1 {
            if x1 == x0 {
                return Some(0.5 * (y0 + y1));
            }
            return Some(y0 + (y1 - y0) * (x - x0) / (x1 - x0));
        }
    }
    (p.len() == 1).then_some(first.1)
}

/// The error of [`interpolate`] at `x` as estimated from the curvature of the points:
/// `interpolate(points, x)` − the curve's value, ≈ ½ f''·(x − x₀)(x₁ − x) between the bracketing
/// points x₀ ≤ x ≤ x₁, with ½ f'' the second divided difference through three neighbouring points
/// (x₋₁, x₀, x₁ and x₀, x₁, x₂, averaged where both exist: exact for a quadratic). Positive where the
/// points lie on a convex curve: a chord lies above it, so a value compared with the polyline looks
/// better (lower) than it is by this much. 0 at a point; `None` outside the points' range or with
/// fewer than three distinct x (no curvature to estimate).
pub fn interpolation_error(points: &[(f64, f64)], x: f64) -> Option<f64> {
    let mut p: Vec<(f64, f64)> = points.iter().copied().filter(|(a, b)| a.is_finite() && b.is_finite()).collect();
    p.sort_by(|a, b| a.0.total_cmp(&b.0));
    p.dedup_by(|a, b| a.0 == b.0);
    if p.len() < 3 || !(x >= p[0].0 && x <= p[p.len() - 1].0) {
        return None;
    }
    let i = p.windows(2).position(|w| x >= w[0].0 && x <= w[1].0)?;
    let (x0, x1) = (p[i].0, p[i + 1].0);
    if x == x0 || x == x1 {
        return Some(0.0);
    }
    let dd = |a: (f64, f64), b: (f64, f64), c: (f64, f64)| ((c.1 - b.1) / (c.0 - b.0) - (b.1 - a.1) / (b.0 - a.0)) / (c.0 - a.0);
    let mut k = Vec::with_capacity(2);
    if i >= 1 {
        k.push(dd(p[i - 1], p[i], p[i + 1]));
    }
    if i + 2 < p.len() {
        k.push(dd(p[i], p[i + 1], p[i + 2]));
    }
    let half_f2 = k.iter().sum::<f64>() / k.len() as f64;
    Some(half_f2 * (x - x0) * (x1 - x))
}

/// Where a paired difference's interval lies.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// Better than the frontier: the whole interval on the good side of 0.
    Below,
    /// Worse than the frontier.
    Above,
    /// The interval contains 0.
    On,
    /// Fewer than two pairs.
    Undecided,
}

impl Verdict {
    /// The verdict on a paired difference d (strategy − frontier). A side is taken when the interval
    /// excludes 0 **and** the mean difference is at least `resolution` (the smallest difference that
    /// matters for the metric): a strategy that *is* a point of the frontier (pid at SPD_CRUISE)
    /// differs from it by rounding, 1e-6 m with an interval as tight, which is no verdict.
    pub fn of(d: &Ci, lower_is_better: bool, resolution: f64) -> Verdict {
        if d.n < 2 || !d.half.is_finite() {
            return Verdict::Undecided;
        }
        let (lower, higher) = (d.hi() < 0.0 && d.mean <= -resolution, d.lo() > 0.0 && d.mean >= resolution);
        let (better, worse) = if lower_is_better { (lower, higher) } else { (higher, lower) };
        if better {
            Verdict::Below
        } else if worse {
            Verdict::Above
        } else {
            Verdict::On
        }
    }
    pub fn text(&self) -> &'static str {
        match self {
            Verdict::Below => "**below** (better)",
            Verdict::Above => "above (worse)",
            Verdict::On => "on the frontier",
            Verdict::Undecided => "too few pairs",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn t_quantiles_match_the_table_and_tend_to_the_normal() {
        assert_eq!(t975(1), 12.706);
        assert_eq!(t975(30), 2.042);
        // published values: 40 → 2.021, 60 → 2.000, 120 → 1.980
        assert!((t975(40) - 2.021).abs() < 1e-3, "{}", t975(40));
        assert!((t975(60) - 2.000).abs() < 1e-3, "{}", t975(60));
        assert!((t975(120) - 1.980).abs() < 1e-3, "{}", t975(120));
        assert!((t975(100_000) - 1.960).abs() < 1e-3);
        assert!(t975(31) < t975(30));
    }

    #[test]
    fn interval_of_a_known_sample() {
        // 1..=5: mean 3, s = √2.5, half = 2.776 · √2.5 / √5
        let c = ci(&[1.0, 2.0, 3.0, 4.0, 5.0, f64::NAN]).unwrap();
        assert_eq!(c.n, 5);
        assert_eq!(c.mean, 3.0);
        assert!((c.half - 2.776 * (0.5f64).sqrt()).abs() < 1e-12);
        assert!(ci(&[]).is_none());
        assert!(ci(&[2.0]).unwrap().half.is_nan());
    }

    #[test]
    fn interpolation_inside_and_outside() {
        let p = [(3.0, 30.0), (1.0, 10.0), (2.0, 40.0)];
        assert_eq!(interpolate(&p, 1.5), Some(25.0));
        assert_eq!(interpolate(&p, 2.5), Some(35.0));
        assert_eq!(interpolate(&p, 3.0), Some(30.0));
        assert_eq!(interpolate(&p, 0.9), None);
        assert_eq!(interpolate(&p, 3.1), None);
        assert_eq!(interpolate(&[(1.0, 5.0)], 1.0), Some(5.0));
    }

    #[test]
    fn the_interpolation_error_of_a_parabola_is_found_exactly() {
        // y = x², points at 1, 2, 4: the chord from 2 to 4 at 3 gives 10, the curve 9
        let p = [(4.0, 16.0), (1.0, 1.0), (2.0, 4.0)];
        assert_eq!(interpolate(&p, 3.0), Some(10.0));
        assert!((interpolation_error(&p, 3.0).unwrap() - 1.0).abs() < 1e-12);
        assert!((interpolation_error(&p, 1.5).unwrap() - 0.25).abs() < 1e-12);
        assert_eq!(interpolation_error(&p, 2.0), Some(0.0));
        // a line: no error; concave: negative; too few points or outside: none
        assert_eq!(interpolation_error(&[(1.0, 1.0), (2.0, 2.0), (3.0, 3.0)], 2.5), Some(0.0));
        assert!(interpolation_error(&[(1.0, -1.0), (2.0, -4.0), (4.0, -16.0)], 3.0).unwrap() < 0.0);
        assert_eq!(interpolation_error(&[(1.0, 1.0), (2.0, 4.0)], 1.5), None);
        assert_eq!(interpolation_error(&p, 4.5), None);
    }

    #[test]
    fn verdicts() {
        let d = Ci { n: 10, mean: -1.0, half: 0.5 };
        assert_eq!(Verdict::of(&d, true, 0.0), Verdict::Below);
        assert_eq!(Verdict::of(&d, false, 0.0), Verdict::Above);
        assert_eq!(Verdict::of(&d, true, 0.9), Verdict::Below);
        // significant but smaller than what matters
        assert_eq!(Verdict::of(&d, true, 1.1), Verdict::On);
        assert_eq!(Verdict::of(&Ci { n: 33, mean: 3e-6, half: 1e-6 }, true, 0.01), Verdict::On);
        assert_eq!(Verdict::of(&Ci { n: 10, mean: -1.0, half: 2.0 }, true, 0.0), Verdict::On);
        assert_eq!(Verdict::of(&Ci { n: 1, mean: -1.0, half: f64::NAN }, true, 0.0), Verdict::Undecided);
    }
}
