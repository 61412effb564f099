//! A small affine-matrix-expression builder for LMIs, and its mapping onto clarabel's conic form.
//!
//! An [`AffExpr`] is c₀ + Σ_k c_k x_k in the decision variables x; an [`AffMat`] is a dense matrix
//! of them, so LMIs read as block matrices: `(p.mul_r(&a) - k.mul_r(&c)).he() + p.scale(2α)`.
//!
//! Clarabel solves  min ½xᵀPx + qᵀx  s.t.  s = b − Ax ∈ K. For a PSD constraint F(x) = F₀ + Σ F_k x_k
//! ⪰ 0 of size n, the slack is s = svec(F(x)) ∈ `PSDTriangleConeT(n)`: the upper triangle, column by
//! column ((0,0), (0,1), (1,1), (0,2), …), off-diagonal entries multiplied by √2 (so that
//! ⟨svec X, svec Y⟩ = tr XY). Hence the rows are b = svec(F₀) and A[:, k] = −svec(F_k). An SOC
//! constraint ‖(e₁, …, e_m)‖₂ ≤ t is s = (t, e₁, …, e_m) ∈ `SecondOrderConeT(m + 1)`.

use std::collections::BTreeMap;
use std::fmt;

use clarabel::algebra::CscMatrix;
use clarabel::solver::SupportedConeT;

/// c₀ + Σ c_k x_k.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct AffExpr {
    pub constant: f64,
    /// (variable index, coefficient); may contain repeats until [`AffExpr::compact`].
    pub terms: Vec<(usize, f64)>,
}

impl AffExpr {
    pub fn constant(c: f64) -> Self {
        AffExpr { constant: c, terms: Vec::new() }
    }
    pub fn var(k: usize) -> Self {
        AffExpr { constant: 0.0, terms: vec![(k, 1.0)] }
    }
    pub fn scale(&self, s: f64) -> Self {
        AffExpr { constant: self.constant * s, terms: self.terms.iter().map(|&(k, c)| (k, c * s)).collect() }
    }
    pub fn add(&self, o: &AffExpr) -> Self {
        let mut terms = self.terms.clone();
        terms.extend_from_slice(&o.terms);
        AffExpr { constant: self.constant + o.constant, terms }
    }
    pub fn sub(&self, o: &AffExpr) -> Self {
        self.add(&o.scale(-1.0))
    }
    /// self + s·o (no intermediate allocation of s·o).
    fn add_scaled(&mut self, o: &AffExpr, s: f64) {
        if s == 0.0 {
            return;
        }
        self.constant += s * o.constant;
        self.terms.extend(o.terms.iter().map(|&(k, c)| (k, c * s)));
    }
    /// Merges repeated variables, drops zero coefficients, sorts by variable.
    pub fn compact(&self) -> Self {
        let mut m: BTreeMap<usize, f64> = BTreeMap::new();
        for &(k, c) in &self.terms {
            *m.entry(k).or_insert(0.0) += c;
        }
        AffExpr { constant: self.constant, terms: m.into_iter().filter(|&(_, c)| c != 0.0).collect() }
    }
    /// Value at x.
    pub fn eval(&self, x: &[f64]) -> f64 {
        self.constant + self.terms.iter().map(|&(k, c)| c * x[k]).sum::<f64>()
    }
    fn max_abs(&self) -> f64 {
        self.terms.iter().map(|t| t.1.abs()).fold(self.constant.abs(), f64::max)
    }
}

/// A dense rows × cols matrix of affine expressions (row-major).
#[derive(Debug, Clone, PartialEq)]
pub struct AffMat {
    pub rows: usize,
    pub cols: usize,
    data: Vec<AffExpr>,
}

/// Errors of the builder (always programming errors of the formulation, reported, not panicking).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LmiError {
    #[error("dimension mismatch: {0}")]
    Dimension(String),
    #[error("PSD constraint {name:?} is not symmetric (entry ({i}, {j}) differs from ({j}, {i}))")]
    NotSymmetric { name: String, i: usize, j: usize },
}

impl AffMat {
    pub fn zeros(rows: usize, cols: usize) -> Self {
        AffMat { rows, cols, data: vec![AffExpr::default(); rows * cols] }
    }
    pub fn identity(n: usize) -> Self {
        Self::from_fn(n, n, |i, j| AffExpr::constant(if i == j { 1.0 } else { 0.0 }))
    }
    pub fn from_fn(rows: usize, cols: usize, mut f: impl FnMut(usize, usize) -> AffExpr) -> Self {
        let mut data = Vec::with_capacity(rows * cols);
        for i in 0..rows {
            for j in 0..cols {
                data.push(f(i, j));
            }
        }
        AffMat { rows, cols, data }
    }
    /// A constant matrix given by a closure.
    pub fn constant(rows: usize, cols: usize, f: impl Fn(usize, usize) -> f64) -> Self {
        Self::from_fn(rows, cols, |i, j| AffExpr::constant(f(i, j)))
    }
    pub fn get(&self, i: usize, j: usize) -> &AffExpr {
        &self.data[i * self.cols + j]
    }
    pub fn transpose(&self) -> Self {
        Self::from_fn(self.cols, self.rows, |i, j| self.get(j, i).clone())
    }
    pub fn scale(&self, s: f64) -> Self {
        Self::from_fn(self.rows, self.cols, |i, j| self.get(i, j).scale(s))
    }
    fn check_same(&self, o: &AffMat, op: &str) -> Result<(), LmiError> {
        if self.rows == o.rows && self.cols == o.cols {
            Ok(())
        } else {
            Err(LmiError::Dimension(format!("{op}: {}x{} and {}x{}", self.rows, self.cols, o.rows, o.cols)))
        }
    }
    pub fn add(&self, o: &AffMat) -> Result<Self, LmiError> {
        self.check_same(o, "add")?;
        Ok(Self::from_fn(self.rows, self.cols, |i, j| self.get(i, j).add(o.get(i, j))))
    }
    pub fn sub(&self, o: &AffMat) -> Result<Self, LmiError> {
        self.check_same(o, "sub")?;
        Ok(Self::from_fn(self.rows, self.cols, |i, j| self.get(i, j).sub(o.get(i, j))))
    }
    /// self · M for a constant M (m_rows × m_cols, entries m(i, j)).
    pub fn mul_r(&self, m_rows: usize, m_cols: usize, m: impl Fn(usize, usize) -> f64) -> Result<Self, LmiError> {
        if self.cols != m_rows {
            return Err(LmiError::Dimension(format!("mul_r: {}x{} * {m_rows}x{m_cols}", self.rows, self.cols)));
        }
        Ok(Self::from_fn(self.rows, m_cols, |i, j| {
            let mut e = AffExpr::default();
            for k in 0..self.cols {
                e.add_scaled(self.get(i, k), m(k, j));
            }
            e
        }))
    }
    /// M · self for a constant M.
    pub fn mul_l(&self, m_rows: usize, m_cols: usize, m: impl Fn(usize, usize) -> f64) -> Result<Self, LmiError> {
        if m_cols != self.rows {
            return Err(LmiError::Dimension(format!("mul_l: {m_rows}x{m_cols} * {}x{}", self.rows, self.cols)));
        }
        Ok(Self::from_fn(m_rows, self.cols, |i, j| {
            let mut e = AffExpr::default();
            for k in 0..self.rows {
                e.add_scaled(self.get(k, j), m(i, k));
            }
            e
        }))
    }
    /// He(X) = X + Xᵀ.
    pub fn he(&self) -> Result<Self, LmiError> {
        self.add(&self.transpose())
    }
    /// Trace.
    pub fn trace(&self) -> AffExpr {
        let mut e = AffExpr::default();
        for i in 0..self.rows.min(self.cols) {
            e.add_scaled(self.get(i, i), 1.0);
        }
        e
    }
    /// All entries, row-major (e.g. vec K for an SOC).
    pub fn entries(&self) -> &[AffExpr] {
        &self.data
    }
    /// Block matrix from rows of blocks; every block row must have a common height and every block
    /// column a common width.
    pub fn block(blocks: &[Vec<&AffMat>]) -> Result<Self, LmiError> {
        let br = blocks.len();
        if br == 0 || blocks[0].is_empty() || blocks.iter().any(|r| r.len() != blocks[0].len()) {
            return Err(LmiError::Dimension("block: ragged or empty block layout".into()));
        }
        let heights: Vec<usize> = blocks.iter().map(|r| r[0].rows).collect();
        let widths: Vec<usize> = blocks[0].iter().map(|b| b.cols).collect();
        for (bi, r) in blocks.iter().enumerate() {
            for (bj, b) in r.iter().enumerate() {
                if b.rows != heights[bi] || b.cols != widths[bj] {
                    return Err(LmiError::Dimension(format!("block ({bi}, {bj}) is {}x{}", b.rows, b.cols)));
                }
            }
        }
        let rows: usize = heights.iter().sum();
        let cols: usize = widths.iter().sum();
        let mut out = AffMat::zeros(rows, cols);
        let mut r0 = 0;
        for (bi, r) in blocks.iter().enumerate() {
            let mut c0 = 0;
            for (bj, b) in r.iter().enumerate() {
                for i in 0..b.rows {
                    for j in 0..b.cols {
                        out.data[(r0 + i) * cols + c0 + j] = b.get(i, j).clone();
                    }
                }
                c0 += widths[bj];
            }
            r0 += heights[bi];
        }
        Ok(out)
    }
    /// Values at x.
    pub fn eval(&self, x: &[f64]) -> Vec<Vec<f64>> {
        (0..self.rows).map(|i| (0..self.cols).map(|j| self.get(i, j).eval(x)).collect()).collect()
    }
}

/// A conic problem under construction: variables, a linear objective, and cone rows s = b − Ax.
#[derive(Debug, Clone, Default)]
pub struct LmiProblem {
    nvars: usize,
    q: Vec<f64>,
    // triplets of A
    ai: Vec<usize>,
    aj: Vec<usize>,
    av: Vec<f64>,
    b: Vec<f64>,
    cones: Vec<SupportedConeT<f64>>,
}

/// clarabel's problem data: (P, q, A, b, cones).
pub type ConicData = (CscMatrix<f64>, Vec<f64>, CscMatrix<f64>, Vec<f64>, Vec<SupportedConeT<f64>>);

/// Sizes of the assembled problem.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ProblemSize {
    pub variables: usize,
    pub rows: usize,
    pub nonzeros: usize,
    pub cones: usize,
}

impl fmt::Display for ProblemSize {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} variables, {} cone rows, {} nonzeros in A, {} cones", self.variables, self.rows, self.nonzeros, self.cones)
    }
}

impl LmiProblem {
    pub fn new() -> Self {
        Self::default()
    }
    /// A new scalar variable.
    pub fn scalar(&mut self) -> AffExpr {
        let k = self.nvars;
        self.nvars += 1;
        self.q.push(0.0);
        AffExpr::var(k)
    }
    /// A new full rows × cols matrix of variables.
    pub fn matrix(&mut self, rows: usize, cols: usize) -> AffMat {
        AffMat::from_fn(rows, cols, |_, _| self.scalar())
    }
    /// A new symmetric n × n matrix of variables (n(n+1)/2 of them, numbered in svec order).
    #[allow(clippy::needless_range_loop)] // (i, j) index pairs read clearer than iterators here
    pub fn symmetric(&mut self, n: usize) -> AffMat {
        let mut idx = vec![vec![0usize; n]; n];
        for j in 0..n {
            for i in 0..=j {
                let k = self.nvars;
                self.nvars += 1;
                self.q.push(0.0);
                idx[i][j] = k;
                idx[j][i] = k;
            }
        }
        AffMat::from_fn(n, n, |i, j| AffExpr::var(idx[i][j]))
    }
    pub fn nvars(&self) -> usize {
        self.nvars
    }
    /// Objective: minimise the linear part of e (its constant is irrelevant).
    pub fn minimize(&mut self, e: &AffExpr) {
        self.q.iter_mut().for_each(|v| *v = 0.0);
        for &(k, c) in &e.compact().terms {
            self.q[k] += c;
        }
    }
    fn push_row(&mut self, e: &AffExpr) {
        let row = self.b.len();
        let e = e.compact();
        self.b.push(e.constant);
        for (k, c) in e.terms {
            self.ai.push(row);
            self.aj.push(k);
            self.av.push(-c);
        }
    }
    /// The rows svec(F) of a PSD constraint, as affine expressions (exposed for tests).
    pub fn svec(name: &str, f: &AffMat) -> Result<Vec<AffExpr>, LmiError> {
        if f.rows != f.cols {
            return Err(LmiError::Dimension(format!("PSD constraint {name:?} is {}x{}", f.rows, f.cols)));
        }
        let n = f.rows;
        let mut out = Vec::with_capacity(n * (n + 1) / 2);
        for j in 0..n {
            for i in 0..=j {
                if i == j {
                    out.push(f.get(i, i).compact());
                } else {
                    let up = f.get(i, j).compact();
                    let lo = f.get(j, i).compact();
                    let d = up.sub(&lo).compact();
                    let tol = 1e-9 * up.max_abs().max(lo.max_abs()).max(1.0);
                    if d.max_abs() > tol {
                        return Err(LmiError::NotSymmetric { name: name.to_string(), i, j });
                    }
                    out.push(up.add(&lo).scale(std::f64::consts::FRAC_1_SQRT_2).compact());
                }
            }
        }
        Ok(out)
    }
    /// F(x) ⪰ 0 (F must be symmetric as an affine expression).
    pub fn psd(&mut self, name: &str, f: &AffMat) -> Result<(), LmiError> {
        let rows = Self::svec(name, f)?;
        for e in &rows {
            self.push_row(e);
        }
        self.cones.push(SupportedConeT::PSDTriangleConeT(f.rows));
        Ok(())
    }
    /// ‖(e₁, …, e_m)‖₂ ≤ t.
    pub fn soc(&mut self, t: &AffExpr, xs: &[AffExpr]) {
        self.push_row(t);
        for e in xs {
            self.push_row(e);
        }
        self.cones.push(SupportedConeT::SecondOrderConeT(xs.len() + 1));
    }
    /// e ≥ 0.
    pub fn nonneg(&mut self, e: &AffExpr) {
        self.push_row(e);
        self.cones.push(SupportedConeT::NonnegativeConeT(1));
    }
    pub fn size(&self) -> ProblemSize {
        ProblemSize { variables: self.nvars, rows: self.b.len(), nonzeros: self.av.len(), cones: self.cones.len() }
    }
    /// (P = 0, q, A, b, cones) for `clarabel::solver::DefaultSolver::new`.
    pub fn assemble(&self) -> ConicData {
        let n = self.nvars;
        let m = self.b.len();
        let p = CscMatrix::zeros((n, n));
        let a = CscMatrix::new_from_triplets(m, n, self.ai.clone(), self.aj.clone(), self.av.clone());
        (p, self.q.clone(), a, self.b.clone(), self.cones.clone())
    }
    /// Dense A (tests only; small problems).
    pub fn dense_a(&self) -> Vec<Vec<f64>> {
        let mut d = vec![vec![0.0; self.nvars]; self.b.len()];
        for ((&i, &j), &v) in self.ai.iter().zip(&self.aj).zip(&self.av) {
            d[i][j] += v;
        }
        d
    }
    pub fn b(&self) -> &[f64] {
        &self.b
    }
    pub fn cones(&self) -> &[SupportedConeT<f64>] {
        &self.cones
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus};

    const S2: f64 = std::f64::consts::SQRT_2;

    #[test]
    fn svec_of_a_symmetric_3x3_is_upper_triangle_column_major_with_sqrt2() {
        let mut pr = LmiProblem::new();
        let x = pr.symmetric(3); // variables in svec order: (0,0)=0, (0,1)=1, (1,1)=2, (0,2)=3, (1,2)=4, (2,2)=5
        assert_eq!(x.get(1, 0), &AffExpr::var(1));
        assert_eq!(x.get(2, 1), &AffExpr::var(4));
        // F = X + diag(1, 2, 3) + E_02 + E_20 (constant 7 off-diagonal)
        let c = AffMat::constant(3, 3, |i, j| match (i, j) {
            (0, 0) => 1.0,
            (1, 1) => 2.0,
            (2, 2) => 3.0,
            (0, 2) | (2, 0) => 7.0,
            _ => 0.0,
        });
        let f = x.add(&c).unwrap();
        pr.psd("F", &f).unwrap();
        assert_eq!(pr.b(), &[1.0, 0.0, 2.0, 7.0 * S2, 0.0, 3.0][..]);
        let a = pr.dense_a();
        let expect_diag = [-1.0, -S2, -1.0, -S2, -S2, -1.0];
        for (r, row) in a.iter().enumerate() {
            for (k, v) in row.iter().enumerate() {
                let want = if r == k { expect_diag[r] } else { 0.0 };
                assert!((v - want).abs() < 1e-15, "A[{r}][{k}] = {v} != {want}");
            }
        }
        assert_eq!(pr.cones().len(), 1);
        assert!(matches!(pr.cones()[0], SupportedConeT::PSDTriangleConeT(3)));
    }

    #[test]
    fn tiny_lmi_by_hand() {
        // variables x (0), y (1); F = He([[x/2, y/2], [y/2, (1 - x)/2]]) = [[x, y], [y, 1 - x]].
        let mut pr = LmiProblem::new();
        let x = pr.scalar();
        let y = pr.scalar();
        let half = AffMat::from_fn(2, 2, |i, j| match (i, j) {
            (0, 0) => x.scale(0.5),
            (1, 1) => AffExpr::constant(0.5).sub(&x.scale(0.5)),
            _ => y.scale(0.5),
        });
        let f = half.he().unwrap(); // [[x, y], [y, 1 - x]]
        let rows = LmiProblem::svec("F", &f).unwrap();
        assert_eq!(rows[0].compact(), AffExpr { constant: 0.0, terms: vec![(0, 1.0)] });
        assert_eq!(rows[1].compact(), AffExpr { constant: 0.0, terms: vec![(1, S2)] });
        assert_eq!(rows[2].compact(), AffExpr { constant: 1.0, terms: vec![(0, -1.0)] });
        // maximise y subject to F ⪰ 0: y² ≤ x(1 − x) → y* = 1/2 at x = 1/2
        pr.psd("F", &f).unwrap();
        pr.minimize(&y.scale(-1.0));
        let (p, q, a, b, cones) = pr.assemble();
        let set = DefaultSettings { verbose: false, ..DefaultSettings::default() };
        let mut s = DefaultSolver::new(&p, &q, &a, &b, &cones, set).unwrap();
        s.solve();
        assert_eq!(s.solution.status, SolverStatus::Solved);
        assert!((s.solution.x[0] - 0.5).abs() < 1e-6, "{:?}", s.solution.x);
        assert!((s.solution.x[1] - 0.5).abs() < 1e-6, "{:?}", s.solution.x);
    }

    #[test]
    fn blocks_products_and_soc() {
        let mut pr = LmiProblem::new();
        let k = pr.matrix(2, 1);
        let t = pr.scalar();
        // [[t, kᵀ], [k, t I]] layout check
        let tm = AffMat::from_fn(1, 1, |_, _| t.clone());
        let ti =
            AffMat::identity(2).scale(0.0).add(&AffMat::from_fn(2, 2, |i, j| if i == j { t.clone() } else { AffExpr::default() })).unwrap();
        let kt = k.transpose();
        let blk = AffMat::block(&[vec![&tm, &kt], vec![&k, &ti]]).unwrap();
        assert_eq!((blk.rows, blk.cols), (3, 3));
        assert_eq!(blk.get(0, 2), &AffExpr::var(1));
        assert_eq!(blk.get(2, 0), &AffExpr::var(1));
        assert_eq!(blk.get(1, 1), &AffExpr::var(2));
        assert!(AffMat::block(&[vec![&tm, &k]]).is_err());
        // mul_r / mul_l against hand values: [x0; x1] · [3, 4] and [[1, 2]] · [x0; x1]
        let outer = k.mul_r(1, 2, |_, j| [3.0, 4.0][j]).unwrap();
        assert_eq!(outer.eval(&[1.0, 2.0, 0.0]), vec![vec![3.0, 4.0], vec![6.0, 8.0]]);
        let inner = k.mul_l(1, 2, |_, j| [1.0, 2.0][j]).unwrap();
        assert_eq!(inner.eval(&[1.0, 2.0, 0.0]), vec![vec![5.0]]);
        // a non-symmetric PSD argument is refused
        assert!(matches!(pr.clone().psd("bad", &k), Err(LmiError::Dimension(_))));
        assert!(matches!(pr.clone().psd("rank1", &k.mul_r(1, 2, |_, _| 1.0).unwrap()), Err(LmiError::NotSymmetric { .. })));
        let ns = AffMat::from_fn(2, 2, |i, j| if (i, j) == (0, 1) { t.clone() } else { AffExpr::default() });
        assert!(matches!(pr.clone().psd("ns", &ns), Err(LmiError::NotSymmetric { .. })));
        // min t s.t. ‖k‖ ≤ t, k = (3, 4) via two nonneg pairs → t* = 5
        pr.soc(&t, k.entries());
        for (e, v) in k.entries().iter().zip([3.0, 4.0]) {
            pr.nonneg(&e.sub(&AffExpr::constant(v)));
            pr.nonneg(&AffExpr::constant(v).sub(e));
        }
        pr.minimize(&t);
        let (p, q, a, b, cones) = pr.assemble();
        let set = DefaultSettings { verbose: false, ..DefaultSettings::default() };
        let mut s = DefaultSolver::new(&p, &q, &a, &b, &cones, set).unwrap();
        s.solve();
        assert_eq!(s.solution.status, SolverStatus::Solved);
        assert!((s.solution.x[2] - 5.0).abs() < 1e-6, "{:?}", s.solution.x);
    }
}
