//! Eq. (3)–(8): the premise vector z, two linear memberships per premise, the 2⁸ = 256 T-S rules with
//! their vertex matrices A_i, D_i, M_i, and the normalised weights w_i(z).
//!
//! * z = [u, v, w, q, r, √(v²+w²), δr, δs] (eq. 3), bounds in [`PremiseRanges`].
//! * Eq. (8) with the fix of docs/paper-map.md §3.4: h₁(z_j) = (z_max − z_j)/(z_max − z_min),
//!   h₂ = (z_j − z_min)/(z_max − z_min); both clamped to [0, 1] (μ_j := h₂ clamped, h₁ = 1 − μ_j), so
//!   outside the box the weights are those of the nearest face and stay a convex combination.
//! * Eq. (7) with m₁…m₈ ∈ {1, 2} (eight premises, docs/paper-map.md §3.4). Rule index i has bit j
//!   set when premise j takes its h₂ ("max") membership; the vertex of rule i is z_j = max_j if bit j
//!   is set, min_j otherwise, and A_i = A(vertex_i), D_i = D(vertex_i) from the nonlinear model
//!   (C = I, docs/paper-map.md §3.2).
//! * Eq. (6): w_i = h_i / Σh. Since h₁ + h₂ = 1 for every premise, Σ_i h_i = Π_j (h₁ + h₂) = 1: the
//!   division is by one up to rounding. [`TsModel::weights`] still divides (contract of eq. 6);
//!   [`TsModel::weights_tree`] skips it for the hot path.
//! * Weights by a tree of memberships: level j doubles the list, 2 + 4 + … + 256 = **510 multiplies**
//!   (a naive per-rule product takes 256 × 7).
//!
//! ## The affine collapse (docs/lmi.md §5)
//! The blend Σ_i w_i G_i of any vertex data G_i is the multilinear interpolant of G over the box,
//! which can be rewritten exactly as Σ_S (Π_{j∈S} μ_j)·C_S over subsets S of premises, with C_S the
//! Möbius transform of the vertex data. When every entry of G(z) is a sum of one-premise functions
//! (true for A(z), see the table in [`crate::model`]), only C_∅ and the 8 singletons are non-zero:
//! **9 matrices** instead of 256. D has two pair terms (the surge fin drag X_δδ u|u| δ). The transform
//! is computed at build time and terms below 1e-13 of the data's scale are dropped ([`MultilinearBlend`]);
//! the result equals the per-rule sum to rounding (tested, ≲1e-12).
//! Where an entry is affine in its premise, the vertex blend equals A(z) exactly inside the box; the
//! entries with |q| or |r| (not premises) and u|u| are replaced by the chord between the bounds: |r|
//! becomes max|r| over a symmetric range, so the cross-flow terms N_r|r||r|, M_q|q||q| are over-estimated
//! near r = 0, q = 0 — an approximation measured in the tests (see `ts_error_bound`).

use nalgebra::{Matrix5, SMatrix, Vector3, Vector5};
use serde::{Deserialize, Serialize};

use crate::model::{ObserverModel, premise};
use crate::rng::SplitMix64;

/// Number of premises (eq. 3).
pub const N_PREMISES: usize = premise::COUNT;
/// Number of rules, 2⁸ (eq. 7).
pub const N_RULES: usize = 1 << N_PREMISES;

/// Closed interval [min, max] of one premise.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Range {
    pub min: f64,
    pub max: f64,
}

impl Range {
    pub const fn new(min: f64, max: f64) -> Self {
        Range { min, max }
    }
}

/// Operating envelope of the premises z (eq. 3): the box whose 256 corners are the rules.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PremiseRanges {
    pub u_mps: Range,
    pub v_mps: Range,
    pub w_mps: Range,
    pub q_radps: Range,
    pub r_radps: Range,
    /// √(v² + w²), m/s.
    pub vw_mps: Range,
    pub delta_r_rad: Range,
    pub delta_s_rad: Range,
}

#[derive(Debug, thiserror::Error)]
pub enum RangesError {
    #[error("premise `{name}`: range [{min}, {max}] must be finite with min < max")]
    Empty { name: &'static str, min: f64, max: f64 },
    #[error("premise `u`: min {0} must be >= 0 (forward flight: u|u| = u², the model's entries are affine in u)")]
    NegativeSurge(f64),
    #[error("premise `sqrt(v2+w2)`: min {0} must be >= 0")]
    NegativeCrossFlow(f64),
}

impl Default for PremiseRanges {
    /// The documented envelope of the paper's scenario (§5: 1.8–2.5 m/s commanded, fins ±30°) with
    /// margin: u ∈ [1.0, 2.8] m/s, v, w ∈ ±0.4 m/s, q ∈ ±0.2 rad/s (±11.5°/s), r ∈ ±0.3 rad/s
    /// (±17°/s), √(v²+w²) ∈ [0, 0.4√2] m/s (the corner of the v–w box), δr, δs ∈ ±30° (the
    /// vehicle's fin bound).
    fn default() -> Self {
        let fin = 30f64.to_radians();
        PremiseRanges {
            u_mps: Range::new(1.0, 2.8),
            v_mps: Range::new(-0.4, 0.4),
            w_mps: Range::new(-0.4, 0.4),
            q_radps: Range::new(-0.2, 0.2),
            r_radps: Range::new(-0.3, 0.3),
            vw_mps: Range::new(0.0, 0.4 * std::f64::consts::SQRT_2),
            delta_r_rad: Range::new(-fin, fin),
            delta_s_rad: Range::new(-fin, fin),
        }
    }
}

impl PremiseRanges {
    /// The ranges in premise order.
    pub fn as_array(&self) -> [Range; N_PREMISES] {
        [self.u_mps, self.v_mps, self.w_mps, self.q_radps, self.r_radps, self.vw_mps, self.delta_r_rad, self.delta_s_rad]
    }

    pub fn validate(&self) -> Result<(), RangesError> {
        for (r, name) in self.as_array().iter().zip(premise::NAMES) {
            if !(r.min.is_finite() && r.max.is_finite() && r.min < r.max) {
                return Err(RangesError::Empty { name, min: r.min, max: r.max });
            }
        }
        if self.u_mps.min < 0.0 {
            return Err(RangesError::NegativeSurge(self.u_mps.min));
        }
        if self.vw_mps.min < 0.0 {
            return Err(RangesError::NegativeCrossFlow(self.vw_mps.min));
        }
        Ok(())
    }

    /// Premise vector of the vertex of rule `i` (bit j set: z_j = max_j).
    pub fn vertex(&self, i: usize) -> [f64; N_PREMISES] {
        let r = self.as_array();
        std::array::from_fn(|j| if (i >> j) & 1 == 1 { r[j].max } else { r[j].min })
    }
}

/// Eq. (8), clamped: μ_j = h₂(z_j) ∈ [0, 1], and h₁ = 1 − μ_j. Precomputed offsets and reciprocals.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Memberships {
    min: [f64; N_PREMISES],
    inv_width: [f64; N_PREMISES],
}

impl Memberships {
    pub fn new(ranges: &PremiseRanges) -> Self {
        let r = ranges.as_array();
        Memberships { min: std::array::from_fn(|j| r[j].min), inv_width: std::array::from_fn(|j| 1.0 / (r[j].max - r[j].min)) }
    }

    /// μ_j = clamp((z_j − min_j)/(max_j − min_j), 0, 1). A NaN premise gives 0 (callers reject
    /// non-finite measurements before this point).
    #[inline]
    pub fn mu(&self, z: &[f64; N_PREMISES]) -> [f64; N_PREMISES] {
        std::array::from_fn(|j| {
            let t = (z[j] - self.min[j]) * self.inv_width[j];
            if t >= 1.0 {
                1.0
            } else if t > 0.0 {
                t
            } else {
                0.0
            }
        })
    }

    /// (h₁, h₂) of premise j: eq. (8).
    pub fn pair(&self, z: &[f64; N_PREMISES], j: usize) -> (f64, f64) {
        let mu = self.mu(z)[j];
        (1.0 - mu, mu)
    }
}

/// Eq. (7) by a tree: out[i] = Π_j (bit j of i ? μ_j : 1 − μ_j), 510 multiplies.
#[inline]
pub fn tree_weights(mu: &[f64; N_PREMISES], out: &mut [f64; N_RULES]) {
    out[0] = 1.0;
    let mut n = 1;
    for &m in mu.iter() {
        let h1 = 1.0 - m;
        let (lo, hi) = out.split_at_mut(n);
        for (a, b) in lo.iter_mut().zip(hi[..n].iter_mut()) {
            let v = *a;
            *a = v * h1;
            *b = v * m;
        }
        n *= 2;
    }
}

/// Eq. (7) the plain way: one product of eight memberships per rule (the baseline of the bench).
pub fn naive_weights(mu: &[f64; N_PREMISES], out: &mut [f64; N_RULES]) {
    for (i, o) in out.iter_mut().enumerate() {
        let mut h = 1.0;
        for (j, &m) in mu.iter().enumerate() {
            h *= if (i >> j) & 1 == 1 { m } else { 1.0 - m };
        }
        *o = h;
    }
}

/// Σ_i w_i G_i for vertex data G_i, either through the sparse multilinear (Möbius) expansion
/// Σ_S (Π_{j∈S} μ_j) C_S — the affine collapse when only |S| ≤ 1 survive — or, when the data has
/// no such structure (e.g. LMI gains), the dense per-rule sum with precomputed weights.
#[derive(Debug, Clone)]
pub struct MultilinearBlend<const R: usize, const C: usize> {
    /// (subset mask, C_S), sorted by mask; empty when `dense` is used.
    terms: Vec<(u8, SMatrix<f64, R, C>)>,
    /// The non-zero columns of the C_S, flattened: (term index, column, entries). Most C_S touch one
    /// or two columns (the columns of the state a premise multiplies), so this is what `eval` walks.
    cols: Vec<(u8, u8, [f64; R])>,
    /// The vertex data, when the expansion is not sparse.
    dense: Option<Vec<SMatrix<f64, R, C>>>,
}

/// A blend is evaluated sparsely when it has at most this many Möbius terms.
pub const MAX_SPARSE_TERMS: usize = 48;

impl<const R: usize, const C: usize> MultilinearBlend<R, C> {
    /// Möbius transform of 256 vertex values; terms with max |entry| ≤ `rel_tol`·scale are dropped
    /// (scale = the largest |entry| over all vertices).
    pub fn from_vertices(v: &[SMatrix<f64, R, C>], rel_tol: f64) -> Self {
        assert_eq!(v.len(), N_RULES, "vertex data for all 256 rules");
        let scale = v.iter().map(|g| g.amax()).fold(0.0, f64::max);
        let mut c: Vec<SMatrix<f64, R, C>> = v.to_vec();
        for j in 0..N_PREMISES {
            let bit = 1 << j;
            for i in 0..N_RULES {
                if i & bit != 0 {
                    let lower = c[i ^ bit];
                    c[i] -= lower;
                }
            }
        }
        let tol = rel_tol * scale;
        let terms: Vec<(u8, SMatrix<f64, R, C>)> =
            c.into_iter().enumerate().filter(|(i, g)| *i == 0 || g.amax() > tol).map(|(i, g)| (i as u8, g)).collect();
        if terms.len() <= MAX_SPARSE_TERMS {
            let mut cols = Vec::new();
            for (t, (_, g)) in terms.iter().enumerate() {
                for c in 0..C {
                    let col: [f64; R] = std::array::from_fn(|r| g[(r, c)]);
                    if col.iter().any(|v| v.abs() > tol || (t == 0 && *v != 0.0)) {
                        cols.push((t as u8, c as u8, col));
                    }
                }
            }
            MultilinearBlend { terms, cols, dense: None }
        } else {
            MultilinearBlend { terms: Vec::new(), cols: Vec::new(), dense: Some(v.to_vec()) }
        }
    }

    pub fn is_sparse(&self) -> bool {
        self.dense.is_none()
    }

    /// Number of matrices summed per evaluation (9 for the affine collapse of A, 256 when dense).
    pub fn term_count(&self) -> usize {
        self.dense.as_ref().map_or(self.terms.len(), |d| d.len())
    }

    /// Subset masks of the retained Möbius terms (empty when dense).
    pub fn masks(&self) -> Vec<u8> {
        self.terms.iter().map(|t| t.0).collect()
    }

    /// Σ_i w_i G_i with μ the clamped memberships and w the matching weights (only one of them is
    /// read, depending on the representation).
    #[inline]
    pub fn eval(&self, mu: &[f64; N_PREMISES], w: &[f64; N_RULES]) -> SMatrix<f64, R, C> {
        match &self.dense {
            None => self.eval_sparse(mu),
            Some(d) => dense_sum(d, w),
        }
    }

    /// Whether [`eval`](Self::eval) needs the 256 weights (dense representation).
    pub fn needs_weights(&self) -> bool {
        self.dense.is_some()
    }

    #[inline]
    fn eval_sparse(&self, mu: &[f64; N_PREMISES]) -> SMatrix<f64, R, C> {
        let mut coef = [0.0; MAX_SPARSE_TERMS];
        for (k, (mask, _)) in coef.iter_mut().zip(&self.terms) {
            let mut p = 1.0;
            let mut m = *mask;
            while m != 0 {
                p *= mu[m.trailing_zeros() as usize];
                m &= m - 1;
            }
            *k = p;
        }
        let mut acc = SMatrix::<f64, R, C>::zeros();
        let a = acc.as_mut_slice();
        for (t, c, col) in &self.cols {
            let k = coef[*t as usize];
            let dst = &mut a[*c as usize * R..(*c as usize + 1) * R];
            for (d, v) in dst.iter_mut().zip(col) {
                *d += k * v;
            }
        }
        acc
    }

    /// Number of non-zero (term, column) pairs walked by the sparse evaluation.
    pub fn sparse_columns(&self) -> usize {
        self.cols.len()
    }
}

#[inline(always)]
fn axpy<const R: usize, const C: usize>(acc: &mut SMatrix<f64, R, C>, k: f64, g: &SMatrix<f64, R, C>) {
    for (a, b) in acc.as_mut_slice().iter_mut().zip(g.as_slice()) {
        *a += k * b;
    }
}

/// Σ_i w_i G_i, per rule (the plain sum).
#[inline]
pub fn dense_sum<const R: usize, const C: usize>(g: &[SMatrix<f64, R, C>], w: &[f64]) -> SMatrix<f64, R, C> {
    let mut acc = SMatrix::<f64, R, C>::zeros();
    for (gi, &wi) in g.iter().zip(w) {
        axpy(&mut acc, wi, gi);
    }
    acc
}

/// The T-S model of eq. (4)–(5): 256 vertex matrices and their weights.
#[derive(Debug, Clone)]
pub struct TsModel {
    pub ranges: PremiseRanges,
    /// A_i = A(vertex_i), T⁻¹ folded in.
    pub a: Vec<Matrix5<f64>>,
    /// D_i = D(vertex_i) ∈ R^{5×3}, T⁻¹ folded in.
    pub d: Vec<SMatrix<f64, 5, 3>>,
    /// M_i: the unknown-input matrix, I₅ for every rule (see [`ObserverModel::m`]).
    pub m: Vec<Matrix5<f64>>,
    /// C = I (docs/paper-map.md §3.2: y = [u, v, w, q, r] ground-referenced).
    pub c: Matrix5<f64>,
    memberships: Memberships,
    blend_ad: MultilinearBlend<5, 8>,
    blend_m: MultilinearBlend<5, 5>,
}

/// Relative tolerance below which Möbius terms are dropped.
pub const MOBIUS_REL_TOL: f64 = 1e-13;

impl TsModel {
    /// Vertex matrices of the 256 rules from the nonlinear model. Panics only if `ranges` is invalid;
    /// use [`TsModel::try_build`] for ranges from outside.
    pub fn build(model: &ObserverModel, ranges: &PremiseRanges) -> TsModel {
        match Self::try_build(model, ranges) {
            Ok(t) => t,
            Err(e) => panic!("TsModel::build: {e}"),
        }
    }

    pub fn try_build(model: &ObserverModel, ranges: &PremiseRanges) -> Result<TsModel, RangesError> {
        ranges.validate()?;
        let mut a = Vec::with_capacity(N_RULES);
        let mut d = Vec::with_capacity(N_RULES);
        let mut ad = Vec::with_capacity(N_RULES);
        for i in 0..N_RULES {
            let z = ranges.vertex(i);
            let ai = model.a_of_premises(&z);
            let di = model.d_of_premises(&z);
            let mut g = SMatrix::<f64, 5, 8>::zeros();
            g.fixed_view_mut::<5, 5>(0, 0).copy_from(&ai);
            g.fixed_view_mut::<5, 3>(0, 5).copy_from(&di);
            a.push(ai);
            d.push(di);
            ad.push(g);
        }
        let m = vec![model.m(); N_RULES];
        Ok(TsModel {
            ranges: *ranges,
            blend_ad: MultilinearBlend::from_vertices(&ad, MOBIUS_REL_TOL),
            blend_m: MultilinearBlend::from_vertices(&m, MOBIUS_REL_TOL),
            a,
            d,
            m,
            c: Matrix5::identity(),
            memberships: Memberships::new(ranges),
        })
    }

    pub fn memberships(&self) -> &Memberships {
        &self.memberships
    }

    /// Clamped memberships μ_j of z.
    #[inline]
    pub fn mu(&self, z: &[f64; N_PREMISES]) -> [f64; N_PREMISES] {
        self.memberships.mu(z)
    }

    /// Eq. (6)–(7): normalised weights by the membership tree (510 multiplies) and one division.
    pub fn weights(&self, z: &[f64; 8], out: &mut [f64; 256]) {
        self.weights_tree(z, out);
        let s: f64 = out.iter().sum();
        if s != 1.0 && s > 0.0 {
            let inv = 1.0 / s;
            out.iter_mut().for_each(|w| *w *= inv);
        }
    }

    /// Eq. (7) by the tree, without eq. (6)'s division (Σ = 1 to rounding, see the module docs).
    #[inline]
    pub fn weights_tree(&self, z: &[f64; 8], out: &mut [f64; 256]) {
        tree_weights(&self.memberships.mu(z), out);
    }

    /// The collapsed blend of [A | D] (9 + 2 matrices), equal to Σ_i w_i [A_i | D_i].
    pub fn blend_ad(&self) -> &MultilinearBlend<5, 8> {
        &self.blend_ad
    }

    pub fn blend_m(&self) -> &MultilinearBlend<5, 5> {
        &self.blend_m
    }

    /// (Σ w_i A_i, Σ w_i D_i) through the affine collapse, from the memberships.
    #[inline]
    pub fn blend_a_d(&self, mu: &[f64; N_PREMISES]) -> (Matrix5<f64>, SMatrix<f64, 5, 3>) {
        let g = self.blend_ad.eval_sparse_or_panic(mu);
        (g.fixed_view::<5, 5>(0, 0).into_owned(), g.fixed_view::<5, 3>(0, 5).into_owned())
    }

    /// (Σ w_i A_i, Σ w_i D_i) the plain way, per rule.
    pub fn blend_a_d_per_rule(&self, w: &[f64; N_RULES]) -> (Matrix5<f64>, SMatrix<f64, 5, 3>) {
        (dense_sum(&self.a, w), dense_sum(&self.d, w))
    }

    /// Eq. (5) without the unknown input: Σ w_i(z) (A_i x + D_i τ), premises z from (x, τ).
    pub fn f(&self, x: &Vector5<f64>, tau: &Vector3<f64>) -> Vector5<f64> {
        let z = ObserverModel::premises(x, tau);
        let (a, d) = self.blend_a_d(&self.mu(&z));
        a * x + d * tau
    }
}

impl<const R: usize, const C: usize> MultilinearBlend<R, C> {
    /// Sparse evaluation; the dense fallback would need weights, so it computes them (slow path,
    /// only reached if the model data lost its one-premise structure).
    #[inline]
    fn eval_sparse_or_panic(&self, mu: &[f64; N_PREMISES]) -> SMatrix<f64, R, C> {
        match &self.dense {
            None => self.eval_sparse(mu),
            Some(d) => {
                let mut w = [0.0; N_RULES];
                tree_weights(mu, &mut w);
                dense_sum(d, &w)
            }
        }
    }
}

/// Error of the T-S blend against the nonlinear model over a random sample of the envelope.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ApproximationReport {
    pub samples: usize,
    /// Per state derivative component [u̇, v̇, ẇ, q̇, ṙ] in m/s² and rad/s².
    pub max_abs: [f64; 5],
    pub rms: [f64; 5],
    /// RMS of the nonlinear f itself, per component (for scale).
    pub rms_f: [f64; 5],
}

/// Sample x, τ uniformly in the box of `ranges` (s = √(v²+w²) follows from v, w; X_prop uniform in
/// [0, thrust_max_n]) and compare Σ w_i(z)(A_i x + D_i τ) with A(x)x + D(x)τ. Deterministic (seeded).
pub fn approximation_error(model: &ObserverModel, ts: &TsModel, samples: usize, thrust_max_n: f64, seed: u64) -> ApproximationReport {
    let r = ts.ranges.as_array();
    let mut rng = SplitMix64(seed);
    let mut max_abs = [0.0; 5];
    let mut sq = [0.0; 5];
    let mut sqf = [0.0; 5];
    for _ in 0..samples {
        let u: [f64; 9] = std::array::from_fn(|_| rng.next_f64());
        let pick = |j: usize| r[j].min + (r[j].max - r[j].min) * u[j];
        let x = Vector5::new(pick(0), pick(1), pick(2), pick(3), pick(4));
        let tau = Vector3::new(thrust_max_n * u[8], pick(6), pick(7));
        let f = model.f(&x, &tau);
        let e = ts.f(&x, &tau) - f;
        for k in 0..5 {
            max_abs[k] = f64::max(max_abs[k], e[k].abs());
            sq[k] += e[k] * e[k];
            sqf[k] += f[k] * f[k];
        }
    }
    let n = samples.max(1) as f64;
    ApproximationReport {
        samples,
        max_abs,
        rms: std::array::from_fn(|k| (sq[k] / n).sqrt()),
        rms_f: std::array::from_fn(|k| (sqf[k] / n).sqrt()),
    }
}

#[cfg(test)]
#[path = "rules_tests.rs"]
mod tests;
