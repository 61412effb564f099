//! Observer gains of eq. (11)–(12): the common Lyapunov matrix P and the 256 rule gains L_i, the file
//! that ships them (`params/observer_gains.toml`), the hash that ties that file to the model it was
//! designed for, and a verification of the LMIs that is independent of the solver.
//!
//! This module is always compiled (the runtime observer loads the file); the solver that produces the
//! gains lives behind the cargo feature `design` in [`crate::observer::design`].
//!
//! # What is verified
//! Eq. (12), read for one common output matrix C and measured premises (see the theory note in
//! [`crate::observer::design`]), reduces to one condition per rule i with a decay rate α:
//!
//! ```text
//!   P = Pᵀ ≻ 0,    He(P (A_i − L_i C)) + 2αP ≺ 0      (He(X) = X + Xᵀ)
//! ```
//!
//! [`verify`] checks these from P and L_i alone, with nalgebra eigenvalue routines (not from the
//! solver's slacks): the spectrum of P, the largest eigenvalue of every rule block, the spectra of
//! A_i − L_i C (which must lie left of −α, a consequence of the block condition), the gain norms
//! against the claimed bound, and a few hundred random convex blends Σ w_i (A_i − L_i C) of the rules
//! (product-form T-S weights and sparse blends), which must satisfy the same inequality.
//!
//! # Input hash
//! [`input_hash`] is FNV-1a 64 over, in this order: the ASCII tag `auvspeed observer gains v1`, the
//! formulation tag [`FORMULATION`], the rule count (u64, little endian), every A_i (row-major), C
//! (row-major), then α, ε, p_min and the trace weight of [`DesignOptions`]; every f64 enters as the
//! little-endian bytes of its IEEE-754 bits, with −0.0 folded to +0.0. It is printed as 16 lowercase
//! hex digits. Any change of one bit in a vertex matrix or an option marks the file stale, which is
//! intended: the file must be regenerated whenever the model or the premise ranges change.

use std::fmt;
use std::path::{Path, PathBuf};

use nalgebra::{Matrix5, SymmetricEigen};
use serde::{Deserialize, Serialize};

use crate::rng::SplitMix64;

#[path = "design_cli.rs"]
pub mod cli;
pub use cli::{DesignArgs, DesignCmdError, current_design_inputs, run_design};

/// Version of the gains file layout.
pub const FORMAT_VERSION: u32 = 1;
/// The LMI formulation the gains come from (enters the hash).
pub const FORMULATION: &str = "vertex-common-P; P>=p_min*I; He(P A_i - K_i C)+2aP<=-eps*I; \
                               ||vec K_i||_2<=mu (SOC); min mu + w*tr(P)";
/// How to regenerate the gains file (printed with every stale or invalid file).
pub const REGENERATE: &str = "cargo run --release --features design -- design";
/// Default location of the generated gains file.
pub const DEFAULT_GAINS_PATH: &str = "params/observer_gains.toml";
/// The gains for C = [`crate::observer::Sensing::Gyros`] (the DVL not locked).
pub const DEFAULT_GYRO_GAINS_PATH: &str = "params/observer_gains_gyros.toml";

/// Options of the LMI design; all of them enter the input hash.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DesignOptions {
    /// Decay rate α in s⁻¹: V̇ ≤ −2αV for V = eᵀPe, so ‖e‖ decays at least like e^(−αt).
    pub alpha: f64,
    /// Strictness margin ε: He(P(A_i − L_iC)) + 2αP ⪯ −εI.
    pub epsilon: f64,
    /// Normalisation of P: P ⪰ p_min·I (so ‖L_i‖ ≤ ‖K_i‖ / p_min).
    pub p_min: f64,
    /// Weight w of tr P in the objective min μ + w·tr P (keeps P well conditioned).
    pub trace_weight: f64,
}

impl Default for DesignOptions {
    fn default() -> Self {
        DesignOptions { alpha: 0.5, epsilon: 1e-3, p_min: 1.0, trace_weight: 0.01 }
    }
}

/// Errors of the gains file and its verification.
#[derive(Debug, thiserror::Error)]
pub enum GainsError {
    #[error("{path}: cannot read/write the observer gains file: {source}; regenerate it with `{REGENERATE}`")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: not a valid observer gains file: {reason}; regenerate it with `{REGENERATE}`")]
    Format { path: String, reason: String },
    #[error("{path}: not a valid observer gains file: {source}; regenerate it with `{REGENERATE}`")]
    Toml {
        path: String,
        #[source]
        source: toml::de::Error,
    },
    #[error(
        "{path}: the observer gains are stale: the file was designed for inputs with hash {file_hash}, \
         the current observer model and options hash to {expected_hash}; regenerate it with `{REGENERATE}`"
    )]
    Stale { path: String, file_hash: String, expected_hash: String },
    #[error("observer gains do not fit the model: {0}")]
    Dimension(String),
    #[error("observer gains fail verification: {}", .report.failures.join("; "))]
    Verification { report: Box<VerifyReport> },
}

/// P and the rule gains L_i, with the options and the input hash they were designed for.
#[derive(Debug, Clone, PartialEq)]
pub struct ObserverGains {
    /// Common Lyapunov matrix P = Pᵀ ≻ 0 (also the P of the adaptive laws of eq. (11)).
    pub p: Matrix5<f64>,
    /// Rule gains L_i = P⁻¹K_i, one per T-S rule, in the rule order of the vertex set.
    pub l: Vec<Matrix5<f64>>,
    /// Decay rate α the LMIs were solved for (s⁻¹).
    pub alpha: f64,
    /// ε of the design.
    pub epsilon: f64,
    /// p_min of the design.
    pub p_min: f64,
    /// Trace weight of the design objective.
    pub trace_weight: f64,
    /// μ*: the solver's bound on ‖vec K_i‖₂; with P ⪰ p_min I, ‖L_i‖₂ ≤ μ*/p_min.
    pub gain_bound: f64,
    /// [`input_hash`] of the vertex set, C and the options.
    pub input_hash: String,
    /// Solver status string (`Solved` / `AlmostSolved`), informational.
    pub solver_status: String,
    /// Interior-point iterations, informational.
    pub iterations: u32,
    /// Where the gains were loaded from (not written).
    pub source: Option<PathBuf>,
}

// ---------------------------------------------------------------------------------------------
// hash

struct Fnv1a64(u64);

impl Fnv1a64 {
    const OFFSET: u64 = 0xcbf2_9ce4_8422_2325;
    const PRIME: u64 = 0x0000_0100_0000_01b3;
    fn new() -> Self {
        Fnv1a64(Self::OFFSET)
    }
    fn bytes(&mut self, b: &[u8]) {
        for &x in b {
            self.0 ^= u64::from(x);
            self.0 = self.0.wrapping_mul(Self::PRIME);
        }
    }
    fn f64(&mut self, v: f64) {
        let v = if v == 0.0 { 0.0 } else { v };
        self.bytes(&v.to_bits().to_le_bytes());
    }
    fn mat(&mut self, m: &Matrix5<f64>) {
        for i in 0..5 {
            for j in 0..5 {
                self.f64(m[(i, j)]);
            }
        }
    }
}

/// FNV-1a 64 of the design inputs (vertex matrices A_i, output matrix C, design options), as 16 hex
/// digits. See the module docs for the exact byte sequence. Deterministic across runs and platforms
/// for bit-identical inputs.
pub fn input_hash(a: &[Matrix5<f64>], c: &Matrix5<f64>, opts: &DesignOptions) -> String {
    let mut h = Fnv1a64::new();
    h.bytes(b"auvspeed observer gains v1");
    h.bytes(FORMULATION.as_bytes());
    h.bytes(&(a.len() as u64).to_le_bytes());
    for ai in a {
        h.mat(ai);
    }
    h.mat(c);
    h.f64(opts.alpha);
    h.f64(opts.epsilon);
    h.f64(opts.p_min);
    h.f64(opts.trace_weight);
    format!("{:016x}", h.0)
}

// ---------------------------------------------------------------------------------------------
// file format

type Rows = [[f64; 5]; 5];

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct GainsFile {
    format: u32,
    input_hash: String,
    rules: usize,
    options: DesignOptions,
    solution: SolutionSection,
    p: Rows,
    gain: Vec<GainEntry>,
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct SolutionSection {
    status: String,
    iterations: u32,
    gain_bound: f64,
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct GainEntry {
    rule: usize,
    l: Rows,
}

fn from_rows(r: &Rows) -> Matrix5<f64> {
    Matrix5::from_fn(|i, j| r[i][j])
}

/// Shortest round-trip representation of a finite f64, valid as a TOML float.
fn fmt_f64(v: f64) -> String {
    let s = format!("{v:?}");
    if s.contains(['.', 'e', 'E']) || s.contains("inf") || s.contains("NaN") { s } else { format!("{s}.0") }
}

fn write_rows(out: &mut String, indent: &str, m: &Matrix5<f64>) {
    out.push_str("[\n");
    for i in 0..5 {
        let row: Vec<String> = (0..5).map(|j| fmt_f64(m[(i, j)])).collect();
        out.push_str(indent);
        out.push_str("    [");
        out.push_str(&row.join(", "));
        out.push_str("],\n");
    }
    out.push_str(indent);
    out.push(']');
}

fn all_finite(m: &Matrix5<f64>) -> bool {
    m.iter().all(|v| v.is_finite())
}

impl ObserverGains {
    /// The design options stored with the gains (those that enter the hash).
    pub fn options(&self) -> DesignOptions {
        DesignOptions { alpha: self.alpha, epsilon: self.epsilon, p_min: self.p_min, trace_weight: self.trace_weight }
    }

    fn path_str(&self) -> String {
        self.source.as_ref().map_or_else(|| "<observer gains>".to_string(), |p| p.display().to_string())
    }

    /// Refuses gains whose stored input hash differs from `expected_hash` (computed by
    /// [`input_hash`] from the current vertex set, C and [`ObserverGains::options`]).
    pub fn check_inputs(&self, expected_hash: &str) -> Result<(), GainsError> {
        if self.input_hash == expected_hash {
            Ok(())
        } else {
            Err(GainsError::Stale { path: self.path_str(), file_hash: self.input_hash.clone(), expected_hash: expected_hash.to_string() })
        }
    }

    /// [`ObserverGains::check_inputs`] against the hash of `a`, `c` and the stored options; also checks
    /// the rule count.
    pub fn check_against(&self, a: &[Matrix5<f64>], c: &Matrix5<f64>) -> Result<(), GainsError> {
        self.check_inputs(&input_hash(a, c, &self.options()))?;
        if self.l.len() != a.len() {
            return Err(GainsError::Dimension(format!("{} gains for {} rules", self.l.len(), a.len())));
        }
        Ok(())
    }

    /// What the runtime does at start-up: [`ObserverGains::load`], refuse a stale file
    /// ([`ObserverGains::check_against`] the current vertex set `a` and output matrix `c`), then
    /// [`verify`] (a few ms for 256 rules).
    pub fn load_checked(path: impl AsRef<Path>, a: &[Matrix5<f64>], c: &Matrix5<f64>) -> Result<Self, GainsError> {
        let g = Self::load(path)?;
        g.check_against(a, c)?;
        verify(a, c, &g)?;
        Ok(g)
    }

    /// Loads and validates (format, shapes, finiteness) a gains file. Does not check the hash; call
    /// [`ObserverGains::check_inputs`] / [`ObserverGains::check_against`] and [`verify`] next.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, GainsError> {
        let path = path.as_ref();
        let ps = path.display().to_string();
        let text = auv_mavlink::input::read_capped_string(path).map_err(|source| GainsError::Io { path: ps.clone(), source })?;
        Self::parse(&text, path)
    }

    fn parse(text: &str, path: &Path) -> Result<Self, GainsError> {
        let ps = path.display().to_string();
        let fmt_err = |reason: String| GainsError::Format { path: ps.clone(), reason };
        let f: GainsFile = toml::from_str(text).map_err(|source| GainsError::Toml { path: ps.clone(), source })?;
        if f.format != FORMAT_VERSION {
            return Err(fmt_err(format!("format {} (this program reads format {FORMAT_VERSION})", f.format)));
        }
        if f.gain.len() != f.rules {
            return Err(fmt_err(format!("rules = {} but {} [[gain]] entries", f.rules, f.gain.len())));
        }
        let mut l = Vec::with_capacity(f.gain.len());
        for (k, g) in f.gain.iter().enumerate() {
            if g.rule != k {
                return Err(fmt_err(format!("[[gain]] entry {k} has rule = {} (expected {k})", g.rule)));
            }
            let m = from_rows(&g.l);
            if !all_finite(&m) {
                return Err(fmt_err(format!("L_{k} has a non-finite entry")));
            }
            l.push(m);
        }
        let p = from_rows(&f.p);
        if !all_finite(&p) {
            return Err(fmt_err("P has a non-finite entry".into()));
        }
        let o = f.options;
        let scalars = [o.alpha, o.epsilon, o.p_min, o.trace_weight, f.solution.gain_bound];
        if scalars.iter().any(|v| !v.is_finite()) {
            return Err(fmt_err("a non-finite option or gain bound".into()));
        }
        let hex_ok = f.input_hash.len() == 16 && f.input_hash.bytes().all(|b| b.is_ascii_hexdigit());
        if !hex_ok {
            return Err(fmt_err(format!("input_hash {:?} is not 16 hex digits", f.input_hash)));
        }
        Ok(ObserverGains {
            p,
            l,
            alpha: o.alpha,
            epsilon: o.epsilon,
            p_min: o.p_min,
            trace_weight: o.trace_weight,
            gain_bound: f.solution.gain_bound,
            input_hash: f.input_hash,
            solver_status: f.solution.status,
            iterations: f.solution.iterations,
            source: Some(path.to_path_buf()),
        })
    }

    /// The TOML text of the file (header comments, options, P, the L_i).
    pub fn to_toml(&self) -> Result<String, GainsError> {
        let bad = |reason: String| GainsError::Format { path: self.path_str(), reason };
        if !all_finite(&self.p) || self.l.iter().any(|m| !all_finite(m)) {
            return Err(bad("refusing to write non-finite gains".into()));
        }
        let mut s = String::new();
        s.push_str("# Observer gains of the T-S fuzzy observer, eq. (11)-(12): common P and rule gains L_i.\n");
        s.push_str("# GENERATED FILE - do not edit. Regenerate with:\n");
        s.push_str(&format!("#     {REGENERATE}\n"));
        s.push_str("# Re-verify against the current model with:\n");
        s.push_str("#     cargo run --release -- design --check\n");
        s.push_str(&format!("# Formulation: {FORMULATION}\n"));
        s.push_str(&format!(
            "# input_hash = FNV-1a 64 of the {} vertex matrices A_i, C and [options] (see src/observer/gains.rs);\n",
            self.l.len()
        ));
        s.push_str("# a file whose hash does not match the current model is refused at start-up.\n");
        s.push_str("# Matrices are written row by row; L_i = P^-1 K_i.\n\n");
        s.push_str(&format!("format = {FORMAT_VERSION}\n"));
        s.push_str(&format!("input_hash = \"{}\"\n", self.input_hash));
        s.push_str(&format!("rules = {}\n", self.l.len()));
        s.push_str("p = ");
        write_rows(&mut s, "", &self.p);
        s.push_str("\n\n[options]\n");
        s.push_str(&format!("alpha = {}\n", fmt_f64(self.alpha)));
        s.push_str(&format!("epsilon = {}\n", fmt_f64(self.epsilon)));
        s.push_str(&format!("p_min = {}\n", fmt_f64(self.p_min)));
        s.push_str(&format!("trace_weight = {}\n", fmt_f64(self.trace_weight)));
        s.push_str("\n[solution]\n");
        s.push_str(&format!("status = {:?}\n", self.solver_status));
        s.push_str(&format!("iterations = {}\n", self.iterations));
        s.push_str(&format!("gain_bound = {}\n", fmt_f64(self.gain_bound)));
        for (k, m) in self.l.iter().enumerate() {
            s.push_str(&format!("\n[[gain]]\nrule = {k}\nl = "));
            write_rows(&mut s, "", m);
            s.push('\n');
        }
        Ok(s)
    }

    /// Writes the file (via a temporary file and a rename, so a reader never sees half a file).
    pub fn write(&self, path: impl AsRef<Path>) -> Result<(), GainsError> {
        let path = path.as_ref();
        let ps = path.display().to_string();
        let text = self.to_toml()?;
        let tmp = path.with_extension("toml.tmp");
        std::fs::write(&tmp, text).map_err(|source| GainsError::Io { path: tmp.display().to_string(), source })?;
        std::fs::rename(&tmp, path).map_err(|source| GainsError::Io { path: ps, source })
    }
}

// ---------------------------------------------------------------------------------------------
// verification

/// Figures of [`verify`]; `failures` lists every check that did not pass (empty on success).
#[derive(Debug, Clone, PartialEq)]
pub struct VerifyReport {
    pub rules: usize,
    /// λ_min(P), λ_max(P).
    pub p_eig_min: f64,
    pub p_eig_max: f64,
    /// max over rules of λ_max(He(P(A_i − L_iC)) + 2αP) (must be < 0; the design targets −ε).
    pub lmi_max: f64,
    /// The rule where `lmi_max` occurs.
    pub lmi_argmax: usize,
    /// max over rules of Re λ(A_i − L_iC) (must be < −α).
    pub closed_max_re: f64,
    /// max over rules of Re λ(A_i) (open loop, for information) and the number of unstable vertices.
    pub open_max_re: f64,
    pub open_unstable: usize,
    /// max over rules of ‖L_i‖₂ and ‖L_i‖_F, and of ‖K_i‖_F = ‖P L_i‖_F.
    pub max_l_norm: f64,
    pub max_l_frob: f64,
    pub max_k_frob: f64,
    /// Random convex blends checked, and their worst block eigenvalue and Re λ.
    pub blends: usize,
    pub blend_lmi_max: f64,
    pub blend_max_re: f64,
    pub failures: Vec<String>,
}

impl VerifyReport {
    pub fn passed(&self) -> bool {
        self.failures.is_empty()
    }
}

impl fmt::Display for VerifyReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "verification ({} rules, independent of the solver, nalgebra):", self.rules)?;
        writeln!(f, "  eig(P) in [{:.6}, {:.6}] (cond {:.3})", self.p_eig_min, self.p_eig_max, self.p_eig_max / self.p_eig_min)?;
        writeln!(f, "  max_i lambda_max(He(P(A_i - L_i C)) + 2 alpha P) = {:.6e} (rule {})", self.lmi_max, self.lmi_argmax)?;
        writeln!(
            f,
            "  max_i Re lambda(A_i - L_i C) = {:.6} (open loop: max Re lambda(A_i) = {:.6}, {} unstable vertices)",
            self.closed_max_re, self.open_max_re, self.open_unstable
        )?;
        writeln!(f, "  max_i ||L_i||_2 = {:.6}, ||L_i||_F = {:.6}, ||K_i||_F = {:.6}", self.max_l_norm, self.max_l_frob, self.max_k_frob)?;
        write!(
            f,
            "  {} random convex blends: max lambda_max = {:.6e}, max Re lambda = {:.6}",
            self.blends, self.blend_lmi_max, self.blend_max_re
        )?;
        if self.passed() { write!(f, "\n  PASSED") } else { write!(f, "\n  FAILED: {}", self.failures.join("; ")) }
    }
}

const EIG_EPS: f64 = 1e-14;
const EIG_MAX_ITER: usize = 10_000;

fn sym_eig_range(m: &Matrix5<f64>) -> Option<(f64, f64)> {
    let sym = (m + m.transpose()) * 0.5;
    let e = SymmetricEigen::try_new(sym, EIG_EPS, EIG_MAX_ITER)?;
    Some((e.eigenvalues.min(), e.eigenvalues.max()))
}

fn max_re(m: &Matrix5<f64>) -> Option<f64> {
    let s = nalgebra::Schur::try_new(*m, EIG_EPS, EIG_MAX_ITER)?;
    Some(s.complex_eigenvalues().iter().map(|z| z.re).fold(f64::NEG_INFINITY, f64::max))
}

fn spectral_norm(m: &Matrix5<f64>) -> Option<f64> {
    sym_eig_range(&(m.transpose() * m)).map(|(_, hi)| hi.max(0.0).sqrt())
}

fn block(p: &Matrix5<f64>, acl: &Matrix5<f64>, alpha: f64) -> Matrix5<f64> {
    let pa = p * acl;
    pa + pa.transpose() + p * (2.0 * alpha)
}

/// Number of random blends [`verify`] checks.
pub const VERIFY_BLENDS: usize = 400;

/// Computes all figures of [`VerifyReport`] without failing early (`failures` says what failed).
// `!(x < 0.0)` on purpose: a NaN figure must count as a failure.
#[allow(clippy::neg_cmp_op_on_partial_ord)]
pub fn verify_report(a: &[Matrix5<f64>], c: &Matrix5<f64>, gains: &ObserverGains) -> Result<VerifyReport, GainsError> {
    if a.is_empty() {
        return Err(GainsError::Dimension("no vertex matrices".into()));
    }
    if gains.l.len() != a.len() {
        return Err(GainsError::Dimension(format!("{} gains for {} rules", gains.l.len(), a.len())));
    }
    let mut failures = Vec::new();
    let alpha = gains.alpha;
    let p = gains.p;
    if !all_finite(&p) || gains.l.iter().any(|m| !all_finite(m)) || a.iter().any(|m| !all_finite(m)) || !all_finite(c) {
        failures.push("non-finite entries in P, L_i, A_i or C".to_string());
    }
    let asym = (p - p.transpose()).amax();
    if asym > 1e-9 * p.amax().max(1.0) {
        failures.push(format!("P is not symmetric (max |P - P^T| = {asym:.3e})"));
    }
    let fail_eig = |what: &str| format!("eigenvalue iteration did not converge for {what}");
    let (p_eig_min, p_eig_max) = sym_eig_range(&p).unwrap_or((f64::NAN, f64::NAN));
    if !(p_eig_min > 0.0) {
        failures.push(format!("P is not positive definite (lambda_min(P) = {p_eig_min:.6e})"));
    }

    let mut r = VerifyReport {
        rules: a.len(),
        p_eig_min,
        p_eig_max,
        lmi_max: f64::NEG_INFINITY,
        lmi_argmax: 0,
        closed_max_re: f64::NEG_INFINITY,
        open_max_re: f64::NEG_INFINITY,
        open_unstable: 0,
        max_l_norm: 0.0,
        max_l_frob: 0.0,
        max_k_frob: 0.0,
        blends: 0,
        blend_lmi_max: f64::NEG_INFINITY,
        blend_max_re: f64::NEG_INFINITY,
        failures: Vec::new(),
    };
    let acl: Vec<Matrix5<f64>> = a.iter().zip(&gains.l).map(|(ai, li)| ai - li * c).collect();
    for (i, (ai, li)) in a.iter().zip(&gains.l).enumerate() {
        let q = block(&p, &acl[i], alpha);
        match sym_eig_range(&q) {
            Some((_, hi)) if hi > r.lmi_max || hi.is_nan() => {
                r.lmi_max = hi;
                r.lmi_argmax = i;
            }
            Some(_) => {}
            None => failures.push(fail_eig(&format!("the block of rule {i}"))),
        }
        match max_re(&acl[i]) {
            Some(v) => r.closed_max_re = r.closed_max_re.max(v),
            None => failures.push(fail_eig(&format!("A_{i} - L_{i} C"))),
        }
        match max_re(ai) {
            Some(v) => {
                r.open_max_re = r.open_max_re.max(v);
                if v >= 0.0 {
                    r.open_unstable += 1;
                }
            }
            None => failures.push(fail_eig(&format!("A_{i}"))),
        }
        r.max_l_norm = r.max_l_norm.max(spectral_norm(li).unwrap_or(f64::NAN));
        r.max_l_frob = r.max_l_frob.max(li.norm());
        r.max_k_frob = r.max_k_frob.max((p * li).norm());
    }

    // random convex blends: half product-form T-S weights (when the rule count is 2^k), half sparse
    let n = a.len();
    let bits = if n.is_power_of_two() { n.trailing_zeros() as usize } else { 0 };
    let mut rng = SplitMix64::new(0x5eed_0b5e_77e5_0001);
    let mut w = vec![0.0; n];
    for b in 0..VERIFY_BLENDS {
        w.iter_mut().for_each(|x| *x = 0.0);
        if bits > 0 && b % 2 == 0 {
            let theta: Vec<f64> = (0..bits).map(|_| rng.next_f64()).collect();
            for (i, wi) in w.iter_mut().enumerate() {
                *wi = (0..bits).map(|k| if (i >> k) & 1 == 1 { theta[k] } else { 1.0 - theta[k] }).product();
            }
        } else {
            let picks = 2 + (rng.next_u64() % 3) as usize;
            for _ in 0..picks {
                let i = (rng.next_u64() % n as u64) as usize;
                w[i] += rng.next_f64() + 1e-3;
            }
        }
        let total: f64 = w.iter().sum();
        let mut ab = Matrix5::zeros();
        for (wi, m) in w.iter().zip(&acl) {
            if *wi != 0.0 {
                ab += m * (*wi / total);
            }
        }
        if let Some((_, hi)) = sym_eig_range(&block(&p, &ab, alpha)) {
            r.blend_lmi_max = r.blend_lmi_max.max(hi);
        } else {
            failures.push(fail_eig(&format!("blend {b}")));
        }
        if let Some(v) = max_re(&ab) {
            r.blend_max_re = r.blend_max_re.max(v);
        }
        r.blends += 1;
    }

    if !(r.lmi_max < 0.0) {
        failures
            .push(format!("LMI violated: lambda_max(He(P(A_i - L_i C)) + 2 alpha P) = {:.6e} >= 0 at rule {}", r.lmi_max, r.lmi_argmax));
    }
    if !(r.closed_max_re < -alpha + 1e-6) {
        failures.push(format!("max Re lambda(A_i - L_i C) = {:.6} is not below -alpha = {:.6}", r.closed_max_re, -alpha));
    }
    if !(r.blend_lmi_max < 0.0) {
        failures.push(format!("a convex blend violates the LMI (lambda_max = {:.6e})", r.blend_lmi_max));
    }
    let l_bound = gains.gain_bound / gains.p_min.min(p_eig_min).max(f64::MIN_POSITIVE);
    if !(r.max_l_norm <= l_bound * (1.0 + 1e-6) + 1e-9) {
        failures.push(format!("max ||L_i||_2 = {:.6} exceeds the claimed bound {:.6}", r.max_l_norm, l_bound));
    }
    failures.sort();
    failures.dedup();
    r.failures = failures;
    Ok(r)
}

/// Verifies the gains independently of the solver; `Err(GainsError::Verification)` (carrying the
/// full report) if any check fails. See the module docs for the checks.
pub fn verify(a: &[Matrix5<f64>], c: &Matrix5<f64>, gains: &ObserverGains) -> Result<VerifyReport, GainsError> {
    let r = verify_report(a, c, gains)?;
    if r.passed() { Ok(r) } else { Err(GainsError::Verification { report: Box::new(r) }) }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A seeded synthetic AUV-like vertex set (docs/lmi.md §4): 2^bits rules, a few of
    /// them open-loop unstable (destabilising Munk moment), ±0.03 noise.
    pub(crate) fn synthetic_vertices(bits: usize, seed: u64) -> Vec<Matrix5<f64>> {
        let mut rng = SplitMix64::new(seed);
        let n = 1usize << bits;
        let lo_hi = [(0.5, 2.0), (-0.5, 0.5), (-0.3, 0.3), (0.0, 0.5), (0.0, 0.5), (0.0, 0.3), (0.0, 0.5), (0.0, 1.0)];
        let mut delta = Matrix5::zeros();
        for k in 0..6 {
            let (i, j) = ((rng.next_u64() % 5) as usize, (rng.next_u64() % 5) as usize);
            delta[(i, j)] = 0.4 * (rng.next_f64() - 0.5);
            let _ = k;
        }
        (0..n)
            .map(|i| {
                let mut z = [0.0; 8];
                for (k, zk) in z.iter_mut().enumerate() {
                    let (lo, hi) = lo_hi[k];
                    *zk = if k < bits { if (i >> k) & 1 == 1 { hi } else { lo } } else { 0.5 * (lo + hi) };
                }
                let [u, r, q, av, aw, aq, ar, rho] = z;
                #[rustfmt::skip]
                let mut m = Matrix5::new(
                    -0.2 - 0.1 * u, 0.0,              0.0,              0.0,              0.0,
                    0.0,            -0.8 - 0.6 * av,  0.0,              0.0,              -1.1 * u + 1.1 * r,
                    0.0,            0.0,              -0.9 - 0.6 * aw,  1.1 * u - 1.2 * q, 0.0,
                    0.0,            0.0,              0.5 * u,          -0.6 - 0.8 * aq,  0.0, // Munk moment, destabilising
                    0.0,            -0.4 * u,         0.0,              0.0,              -0.7 - 0.8 * ar,
                );
                m += delta * rho;
                for v in m.iter_mut() {
                    *v += 0.06 * (rng.next_f64() - 0.5);
                }
                m
            })
            .collect()
    }

    fn sample_gains(a: &[Matrix5<f64>]) -> ObserverGains {
        // C = I: L_i = A_i + k I gives A_i - L_i = -k I, the trivially stable choice with P = I.
        let k = 1.0;
        ObserverGains {
            p: Matrix5::identity(),
            l: a.iter().map(|ai| ai + Matrix5::identity() * k).collect(),
            alpha: 0.5,
            epsilon: 1e-3,
            p_min: 1.0,
            trace_weight: 0.01,
            gain_bound: a.iter().map(|ai| (ai + Matrix5::identity() * k).norm()).fold(0.0, f64::max),
            input_hash: input_hash(a, &Matrix5::identity(), &DesignOptions::default()),
            solver_status: "Solved".into(),
            iterations: 0,
            source: None,
        }
    }

    fn tmp_path(name: &str) -> PathBuf {
        std::env::temp_dir().join(format!("auvspeed-gains-test-{}-{name}.toml", std::process::id()))
    }

    #[test]
    fn hash_is_deterministic_and_sensitive() {
        let a = synthetic_vertices(3, 7);
        let c = Matrix5::identity();
        let o = DesignOptions::default();
        let h = input_hash(&a, &c, &o);
        assert_eq!(h.len(), 16);
        assert_eq!(h, input_hash(&a, &c, &o));
        let mut a2 = a.clone();
        a2[5][(1, 2)] = f64::from_bits(a2[5][(1, 2)].to_bits() ^ 1);
        assert_ne!(h, input_hash(&a2, &c, &o));
        assert_ne!(h, input_hash(&a, &c, &DesignOptions { alpha: 0.6, ..o }));
        assert_ne!(h, input_hash(&a[..7], &c, &o));
        // −0.0 and +0.0 hash alike
        let mut z = a.clone();
        z[0][(0, 1)] = -0.0;
        let mut zp = a.clone();
        zp[0][(0, 1)] = 0.0;
        assert_eq!(input_hash(&z, &c, &o), input_hash(&zp, &c, &o));
    }

    #[test]
    fn fnv1a_reference_vector() {
        // FNV-1a 64 of "a" is 0xaf63dc4c8601ec8c (reference test vector).
        let mut h = Fnv1a64::new();
        h.bytes(b"a");
        assert_eq!(h.0, 0xaf63_dc4c_8601_ec8c);
    }

    #[test]
    fn write_load_round_trip_is_exact() {
        let a = synthetic_vertices(4, 11);
        let mut g = sample_gains(&a);
        g.p[(0, 1)] = 1.0 / 3.0;
        g.p[(1, 0)] = 1.0 / 3.0;
        g.l[3][(2, 4)] = -1.234_567_890_123_456_7e-17;
        g.l[4][(0, 0)] = 6.02e23;
        g.l[5][(1, 1)] = -0.0;
        let path = tmp_path("roundtrip");
        g.write(&path).expect("write");
        let back = ObserverGains::load(&path).expect("load");
        assert_eq!(back.source.as_deref(), Some(path.as_path()));
        let mut cmp = back.clone();
        cmp.source = None;
        assert_eq!(cmp, g);
        for (x, y) in back.l.iter().zip(&g.l).chain(std::iter::once((&back.p, &g.p))) {
            for (u, v) in x.iter().zip(y.iter()) {
                assert_eq!(u.to_bits(), v.to_bits());
            }
        }
        let text = std::fs::read_to_string(&path).expect("read");
        assert!(text.starts_with("# Observer gains"));
        assert!(text.contains(REGENERATE));
        let _ = std::fs::remove_file(&path);
    }

    #[test]
    fn stale_file_is_refused_with_the_regenerate_command() {
        let a = synthetic_vertices(4, 11);
        let g = sample_gains(&a);
        let path = tmp_path("stale");
        g.write(&path).expect("write");
        let back = ObserverGains::load(&path).expect("load");
        let c = Matrix5::identity();
        back.check_against(&a, &c).expect("fresh file accepted");
        let mut changed = a.clone();
        changed[0][(0, 0)] -= 1e-9;
        let err = back.check_against(&changed, &c).expect_err("stale file must be refused");
        let msg = err.to_string();
        assert!(matches!(err, GainsError::Stale { .. }), "{msg}");
        assert!(msg.contains("cargo run --release --features design -- design"), "{msg}");
        assert!(msg.contains(&path.display().to_string()), "{msg}");
        let _ = std::fs::remove_file(&path);
    }

    #[test]
    fn malformed_files_are_refused() {
        let a = synthetic_vertices(2, 3);
        let g = sample_gains(&a);
        let text = g.to_toml().expect("toml");
        let p = Path::new("x.toml");
        assert!(ObserverGains::parse(&text, p).is_ok());
        let bad = [
            text.replace("rules = 4", "rules = 5"),
            text.replace("format = 1", "format = 2"),
            text.replace("rule = 2", "rule = 3"),
            text.replacen("[options]", "bogus = 1\n[options]", 1),
            text.replacen("    [", "    [nan, ", 1),
            "not toml at all [".to_string(),
        ];
        for t in &bad {
            let e = ObserverGains::parse(t, p).expect_err("must be refused");
            assert!(e.to_string().contains(REGENERATE), "{e}");
        }
    }

    #[test]
    fn verify_accepts_a_stable_design_and_rejects_a_tampered_one() {
        let a = synthetic_vertices(4, 11);
        let c = Matrix5::identity();
        let g = sample_gains(&a);
        let r = verify(&a, &c, &g).expect("A_i - L_i = -I is stable with P = I");
        assert!((r.lmi_max - (-1.0)).abs() < 1e-9, "{r}");
        assert!(r.open_unstable > 0, "the synthetic set must have unstable vertices: {r}");
        // tamper: L_i = 0 on an open-loop unstable vertex
        let bad = a.iter().position(|ai| max_re(ai).is_some_and(|v| v > 0.0)).expect("an unstable vertex");
        let mut t = g.clone();
        t.l[bad] = Matrix5::zeros();
        let e = verify(&a, &c, &t).expect_err("tampered gains must fail");
        match &e {
            GainsError::Verification { report } => {
                assert!(report.lmi_max > 0.0);
                assert_eq!(report.lmi_argmax, bad);
                assert!(report.closed_max_re > 0.0);
            }
            other => panic!("unexpected {other}"),
        }
        // an indefinite P is caught
        let mut t2 = g.clone();
        t2.p[(2, 2)] = -1.0;
        assert!(verify(&a, &c, &t2).is_err());
        // a claimed gain bound that is too small is caught
        let mut t3 = g.clone();
        t3.gain_bound = 0.9 * r.max_l_norm;
        assert!(verify(&a, &c, &t3).is_err());
        // wrong rule count
        assert!(matches!(verify(&a[..8], &c, &g), Err(GainsError::Dimension(_))));
    }
}
