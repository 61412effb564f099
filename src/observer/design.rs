//! Eq. (12): offline LMI design of the observer gains L_i of eq. (11), with the SDP solver clarabel
//! (cargo feature `design`; docs/lmi.md §1: PSD cones, system OpenBLAS).
//!
//! # Formulation (docs/lmi.md §2)
//! Variables P = Pᵀ ∈ R^{5×5}, K_i = P·L_i ∈ R^{5×5} (one per rule), μ ∈ R:
//!
//! ```text
//!   minimise   μ + w·tr P                                   (w = trace_weight, default 0.01)
//!   subject to P ⪰ p_min·I                                  (p_min = 1: fixes the scale of P)
//!              He(P A_i − K_i C) + 2αP ⪯ −εI   for every rule i   (α = 0.5 s⁻¹, ε = 1e-3 default)
//!              ‖vec K_i‖₂ ≤ μ                  for every rule i   (second-order cone)
//! ```
//!
//! then L_i = P⁻¹K_i, and ‖L_i‖₂ ≤ ‖P⁻¹‖₂‖K_i‖₂ ≤ ‖K_i‖_F/p_min ≤ μ/p_min. With K_i = P L_i the
//! rule block is He(P(A_i − L_iC)) + 2αP ≺ 0, i.e. V = eᵀPe decays at least like e^(−2αt) for the
//! frozen vertex, and, being linear in (A_i, L_i) for one common P, for every convex blend of them.
//! The small tr P term keeps P well conditioned and makes the interior-point method terminate
//! cleanly (`Solved` instead of `AlmostSolved`, docs/lmi.md §2.1).
//!
//! # How eq. (12) is read
//! * **Pairwise → vertex conditions.** (12) is stated for rule pairs j ≥ i with overlapping
//!   supports, with blocks A_i − L_iC_j + A_j − L_jC_i. Here every rule has the same output matrix
//!   (C_i = C = I, docs/paper-map.md §3.2) and the premises are measured (the premises of the T-S
//!   weights are computed from y and the actuator positions, so w(ẑ) = w(z)). Then the error dynamics are
//!   ė = Σ_i w_i(z)(A_i − L_iC)e, a single sum, and Υ_ij = He(P(A_i − L_iC_j)) = Υ_ii does not depend
//!   on j: the pair condition Υ_ij + Υ_ji ≺ 0 is the sum of the two vertex conditions Υ_ii ≺ 0 and
//!   Υ_jj ≺ 0. So the 256 vertex LMIs (one common P) imply all 32 896 pair conditions of (12) and are
//!   also necessary for them (take i = j); docs/paper-map.md §3.6, docs/lmi.md §2.2. If a premise
//!   were unmeasured the reduction would not hold (w(ẑ) ≠ w(z)); this design relies on measured
//!   premises.
//! * **The Λ^k / polynomial-input blocks are dropped.** The augmented matrix of (12) — columns
//!   [A − LC; −Λ¹C; …; −Λ^pC], M_i + M_j, and the chain of 2I blocks — is the proportional-
//!   multiple-integral (polynomial unknown-input) observer of the paper's reference [19], which
//!   estimates an unknown input d(t) modelled by a polynomial whose p-th derivative vanishes, through
//!   p integrator states driven by Λ^k e_y. The observer the paper actually runs, eq. (11), has no
//!   such states: it estimates the unknown input by the adaptive laws Â_δ, B̂_δ, â driven by
//!   M_iᵀPC'e_y. In the Lyapunov function V = eᵀPe + Σ tr(θ̃ᵀΓ⁻¹θ̃) of that observer the cross term
//!   2eᵀPM_iθ̃ is cancelled by the adaptive law exactly when M_iᵀP = F_iC for some F_i (the matching
//!   condition behind C' = C⁺); with C = I it holds with F_i = M_iᵀP, so no LMI is needed for it. What
//!   remains of (12) is its (1,1) block, He(P(A_i − L_iC)) ≺ 0, to which we add the decay rate 2αP
//!   and the margin ε. (Had the Λ^k states been kept, their gains would enter as extra variables
//!   K_i^k = P_k Λ_i^k in the same builder; nothing in eq. (11) would use them.)
//! * **With C = I the LMI mainly bounds the gain.** Any decay is reachable trivially (L_i = A_i + kI
//!   gives A_i − L_i = −kI): feasibility is never the question. The content of the design is the
//!   objective: the smallest common gain bound μ that still guarantees decay rate α for all 256
//!   rules with one P (the P that the adaptive laws of (11) also use), which keeps measurement noise
//!   amplification low.
//!
//! # Acceptance
//! A `Solved` or `AlmostSolved` solver status is accepted only if [`verify`] — an independent check
//! with nalgebra of P, of every rule block, of the spectra of A_i − L_iC and of random blends — passes;
//! anything else is a [`DesignError`].

#[path = "design_lmi.rs"]
pub mod lmi;

use std::fmt;
use std::time::Instant;

use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus};
use nalgebra::Matrix5;

pub use super::gains::DesignOptions;
use super::gains::{GainsError, ObserverGains, VerifyReport, input_hash, verify};
use lmi::{AffExpr, AffMat, LmiError, LmiProblem, ProblemSize};

/// Solver settings that do not change the problem (not hashed, not stored).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolverConfig {
    pub verbose: bool,
    pub max_iter: u32,
    /// Seconds.
    pub time_limit: f64,
}

impl Default for SolverConfig {
    fn default() -> Self {
        SolverConfig { verbose: false, max_iter: 200, time_limit: 600.0 }
    }
}

/// Errors of the LMI design.
#[derive(Debug, thiserror::Error)]
pub enum DesignError {
    #[error("invalid design input: {0}")]
    Input(String),
    #[error("LMI builder: {0}")]
    Lmi(#[from] LmiError),
    #[error("clarabel refused the problem: {0}")]
    /// Boxed: clarabel's error is large and this is the rare path.
    Solver(#[source] Box<clarabel::solver::SolverError>),
    #[error(
        "the LMIs of eq. (12) were not solved: clarabel status {status} after {iterations} iterations \
         ({rules} rules, alpha = {alpha}); lower --alpha or check the model"
    )]
    Status { status: String, iterations: u32, rules: usize, alpha: f64 },
    #[error("the solver's P is not positive definite (Cholesky failed); status {status}")]
    SingularP { status: String },
    #[error("solver status {status}, but the independent verification failed: {source}")]
    Verification {
        status: String,
        #[source]
        source: Box<GainsError>,
    },
}

/// Figures of one design run.
#[derive(Debug, Clone)]
pub struct DesignReport {
    pub rules: usize,
    pub size: ProblemSize,
    pub alpha: f64,
    /// Seconds: building the LMIs, clarabel setup (`DefaultSolver::new`), clarabel `solve`.
    pub build_time: f64,
    pub setup_time: f64,
    pub solve_time: f64,
    pub iterations: u32,
    pub status: String,
    /// μ* (bound on ‖vec K_i‖₂) and the objective μ + w·tr P.
    pub mu: f64,
    pub objective: f64,
    pub trace_p: f64,
    pub verify: VerifyReport,
}

impl fmt::Display for DesignReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "LMI design, eq. (12) in vertex form, {} rules, alpha = {} 1/s", self.rules, self.alpha)?;
        writeln!(f, "  problem: {}", self.size)?;
        writeln!(
            f,
            "  clarabel: status {}, {} iterations; build {:.3} s, setup {:.3} s, solve {:.3} s (total {:.3} s)",
            self.status,
            self.iterations,
            self.build_time,
            self.setup_time,
            self.solve_time,
            self.build_time + self.setup_time + self.solve_time
        )?;
        writeln!(f, "  mu* = {:.6} (max ||vec K_i||_2), objective = {:.6}, tr P = {:.6}", self.mu, self.objective, self.trace_p)?;
        write!(f, "{}", self.verify)
    }
}

/// Designs P and the L_i for the vertex set `a` and output matrix `c` (default solver settings).
pub fn design(a: &[Matrix5<f64>], c: &Matrix5<f64>, opts: &DesignOptions) -> Result<(ObserverGains, DesignReport), DesignError> {
    design_with(a, c, opts, &SolverConfig::default())
}

fn check_inputs(a: &[Matrix5<f64>], c: &Matrix5<f64>, o: &DesignOptions) -> Result<(), DesignError> {
    if a.is_empty() {
        return Err(DesignError::Input("no vertex matrices".into()));
    }
    if let Some(i) = a.iter().position(|m| m.iter().any(|v| !v.is_finite())) {
        return Err(DesignError::Input(format!("A_{i} has a non-finite entry")));
    }
    if c.iter().any(|v| !v.is_finite()) {
        return Err(DesignError::Input("C has a non-finite entry".into()));
    }
    let ok = o.alpha.is_finite()
        && o.alpha >= 0.0
        && o.epsilon.is_finite()
        && o.epsilon > 0.0
        && o.p_min.is_finite()
        && o.p_min > 0.0
        && o.trace_weight.is_finite()
        && o.trace_weight >= 0.0;
    if !ok {
        return Err(DesignError::Input(format!("options out of range: {o:?}")));
    }
    Ok(())
}

/// Builds the LMI problem; returns it with the expressions of P, K_i and μ.
pub fn build_problem(
    a: &[Matrix5<f64>],
    c: &Matrix5<f64>,
    o: &DesignOptions,
) -> Result<(LmiProblem, AffMat, Vec<AffMat>, AffExpr), DesignError> {
    let mut pr = LmiProblem::new();
    let p = pr.symmetric(5);
    let mu = pr.scalar();
    let k: Vec<AffMat> = a.iter().map(|_| pr.matrix(5, 5)).collect();
    let eye = AffMat::identity(5);

    pr.psd("P - p_min I", &p.sub(&eye.scale(o.p_min))?)?;
    for (i, (ai, ki)) in a.iter().zip(&k).enumerate() {
        // −(He(P A_i − K_i C) + 2αP) − εI ⪰ 0
        let pa = p.mul_r(5, 5, |r, s| ai[(r, s)])?;
        let kc = ki.mul_r(5, 5, |r, s| c[(r, s)])?;
        let blk = pa.sub(&kc)?.he()?.add(&p.scale(2.0 * o.alpha))?;
        let f = blk.scale(-1.0).sub(&eye.scale(o.epsilon))?;
        pr.psd(&format!("rule {i}"), &f)?;
        pr.soc(&mu, ki.entries());
    }
    pr.minimize(&mu.add(&p.trace().scale(o.trace_weight)));
    Ok((pr, p, k, mu))
}

fn eval5(m: &AffMat, x: &[f64]) -> Matrix5<f64> {
    Matrix5::from_fn(|i, j| m.get(i, j).eval(x))
}

/// [`design`] with explicit solver settings.
pub fn design_with(
    a: &[Matrix5<f64>],
    c: &Matrix5<f64>,
    opts: &DesignOptions,
    cfg: &SolverConfig,
) -> Result<(ObserverGains, DesignReport), DesignError> {
    check_inputs(a, c, opts)?;
    let t0 = Instant::now();
    let (pr, pm, km, mue) = build_problem(a, c, opts)?;
    let (p0, q, am, b, cones) = pr.assemble();
    let build_time = t0.elapsed().as_secs_f64();

    let settings =
        DefaultSettings::<f64> { verbose: cfg.verbose, max_iter: cfg.max_iter, time_limit: cfg.time_limit, ..DefaultSettings::default() };
    let t1 = Instant::now();
    let mut solver = DefaultSolver::new(&p0, &q, &am, &b, &cones, settings).map_err(|e| DesignError::Solver(Box::new(e)))?;
    let setup_time = t1.elapsed().as_secs_f64();
    let t2 = Instant::now();
    solver.solve();
    let solve_time = t2.elapsed().as_secs_f64();

    let sol = &solver.solution;
    let status = format!("{:?}", sol.status);
    if !matches!(sol.status, SolverStatus::Solved | SolverStatus::AlmostSolved) {
        return Err(DesignError::Status { status, iterations: sol.iterations, rules: a.len(), alpha: opts.alpha });
    }
    let x = &sol.x;
    let p = eval5(&pm, x);
    let p = (p + p.transpose()) * 0.5;
    let chol = p.cholesky().ok_or_else(|| DesignError::SingularP { status: status.clone() })?;
    let l: Vec<Matrix5<f64>> = km.iter().map(|k| chol.solve(&eval5(k, x))).collect();
    let mu = mue.eval(x);
    // the bound actually realised by the stored gains (μ up to the solver tolerance)
    let k_realised = l.iter().map(|li| (p * li).norm()).fold(0.0, f64::max);
    let gains = ObserverGains {
        p,
        l,
        alpha: opts.alpha,
        epsilon: opts.epsilon,
        p_min: opts.p_min,
        trace_weight: opts.trace_weight,
        gain_bound: mu.max(k_realised),
        input_hash: input_hash(a, c, opts),
        solver_status: status.clone(),
        iterations: sol.iterations,
        source: None,
    };
    let report = verify(a, c, &gains).map_err(|source| DesignError::Verification { status: status.clone(), source: Box::new(source) })?;
    let rep = DesignReport {
        rules: a.len(),
        size: pr.size(),
        alpha: opts.alpha,
        build_time,
        setup_time,
        solve_time,
        iterations: sol.iterations,
        status,
        mu,
        objective: sol.obj_val,
        trace_p: p.trace(),
        verify: report,
    };
    Ok((gains, rep))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::observer::gains::tests::synthetic_vertices;

    #[test]
    fn sixteen_rules_solve_and_verify() {
        let a = synthetic_vertices(4, 11);
        let c = Matrix5::identity();
        let opts = DesignOptions::default();
        let (g, r) = design(&a, &c, &opts).expect("16-rule design");
        eprintln!("{r}");
        assert!(matches!(r.status.as_str(), "Solved" | "AlmostSolved"));
        assert!(r.verify.passed());
        assert!(r.verify.open_unstable > 0, "the synthetic set has unstable vertices");
        assert!(r.verify.lmi_max <= -0.9 * opts.epsilon, "{}", r.verify.lmi_max);
        assert!(r.verify.lmi_max >= -10.0 * opts.epsilon, "minimum-gain design sits at the margin: {}", r.verify.lmi_max);
        assert!(r.verify.closed_max_re < -opts.alpha);
        assert!(r.verify.p_eig_min >= opts.p_min * (1.0 - 1e-6));
        assert!(r.verify.max_l_norm <= g.gain_bound * (1.0 + 1e-6));
        assert_eq!(g.l.len(), 16);
        assert_eq!(r.size.variables, 15 + 1 + 16 * 25);
        assert_eq!(r.size.rows, 15 + 16 * (15 + 26));
        assert_eq!(g.input_hash, input_hash(&a, &c, &opts));
        // the minimum gain must be far below the trivial L_i = A_i + (α + 1)I
        let trivial = a.iter().map(|ai| (ai + Matrix5::identity() * (opts.alpha + 1.0)).norm()).fold(0.0, f64::max);
        assert!(g.gain_bound < trivial, "mu* {} vs trivial {trivial}", g.gain_bound);
        // a larger decay rate needs more gain
        let (g2, _) = design(&a, &c, &DesignOptions { alpha: 1.0, ..opts }).expect("alpha = 1");
        assert!(g2.gain_bound > g.gain_bound);
    }

    #[test]
    fn partial_measurement_solves_and_verifies() {
        // C3 = measure u, q, r only (rows 1, 2 zero): the (v, w) block must be stabilised through coupling
        let a = synthetic_vertices(4, 5);
        let c = Matrix5::from_diagonal(&nalgebra::Vector5::new(1.0, 0.0, 0.0, 1.0, 1.0));
        let opts = DesignOptions { alpha: 0.3, ..DesignOptions::default() };
        let (g, r) = design(&a, &c, &opts).expect("C3 design");
        eprintln!("{r}");
        assert!(r.verify.passed());
        // the columns of L_i that multiply unmeasured outputs carry no gain
        for li in &g.l {
            assert!(li.column(1).norm() < 1e-3 && li.column(2).norm() < 1e-3, "{li}");
        }
    }

    #[test]
    fn infeasible_design_fails_loudly() {
        // nothing measured (C = 0) and unstable vertices: no L_i can help
        let a = synthetic_vertices(3, 11);
        let e = design(&a, &Matrix5::zeros(), &DesignOptions::default()).expect_err("must fail");
        assert!(matches!(e, DesignError::Status { .. } | DesignError::Verification { .. }), "{e}");
        let msg = e.to_string();
        assert!(!msg.is_empty());
    }

    #[test]
    fn invalid_options_are_refused() {
        let a = synthetic_vertices(2, 1);
        let c = Matrix5::identity();
        for o in [
            DesignOptions { alpha: -1.0, ..Default::default() },
            DesignOptions { epsilon: 0.0, ..Default::default() },
            DesignOptions { p_min: f64::NAN, ..Default::default() },
        ] {
            assert!(matches!(design(&a, &c, &o), Err(DesignError::Input(_))));
        }
        assert!(matches!(design(&[], &c, &DesignOptions::default()), Err(DesignError::Input(_))));
    }
}
