//! `auvspeed design`: solve eq. (12) for the observer gains (feature `design`) or, with `--check`,
//! re-verify the shipped `params/observer_gains.toml` against the current observer model (no solver,
//! always compiled).
//!
//! The vertex set is the one the runtime observer uses: the vehicle file → [`ObserverModel`]
//! (eq. 1–2) → [`TsModel`] with the default premise ranges (eq. 3–8) → the 256 matrices A_i; C = I
//! (docs/paper-map.md §3.2: y = [u, v, w, q, r]).

use std::path::PathBuf;

use nalgebra::Matrix5;

use crate::observer::Sensing;

use super::{DEFAULT_GAINS_PATH, DEFAULT_GYRO_GAINS_PATH, DesignOptions, GainsError, ObserverGains, input_hash, verify};

/// Default vehicle coefficient file.
pub const DEFAULT_VEHICLE_PATH: &str = "params/vehicles/nps_auv.toml";

/// Arguments of `auvspeed design`.
#[derive(Debug, Clone, clap::Args)]
pub struct DesignArgs {
    /// Re-verify the shipped gains file and its input hash against the current model (no solver).
    #[arg(long)]
    pub check: bool,
    /// Decay rate α of the observer error (s⁻¹); default 0.5 for `--sensing full`, 0 for
    /// `--sensing gyros` (u is not observable from q and r: its error decays only as fast as the
    /// surge drag makes it, ~0.01 s⁻¹ at the slow vertex, and no gain changes that; 0.02 already
    /// needs gains of ~500).
    #[arg(long)]
    pub alpha: Option<f64>,
    /// Gains file to write (or, with --check, to read); default `params/observer_gains.toml`
    /// (`--sensing full`) or `params/observer_gains_gyros.toml` (`--sensing gyros`).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Vehicle coefficient file the observer model is derived from.
    #[arg(long, default_value = DEFAULT_VEHICLE_PATH)]
    pub vehicle: PathBuf,
    /// What is measured (the output matrix C): `full` (DVL and gyros, C = I) or `gyros` (the DVL
    /// not locked, C = diag(0,0,0,1,1)). `--out` then defaults to that sensing's gains file.
    #[arg(long, value_enum, default_value_t = Sensing::Full)]
    pub sensing: Sensing,
}

impl Default for DesignArgs {
    fn default() -> Self {
        DesignArgs { check: false, alpha: None, out: None, vehicle: PathBuf::from(DEFAULT_VEHICLE_PATH), sensing: Sensing::Full }
    }
}

impl DesignArgs {
    /// The gains file: `--out`, or the default of the sensing.
    pub fn alpha(&self) -> f64 {
        self.alpha.unwrap_or(match self.sensing {
            Sensing::Full => DesignOptions::default().alpha,
            Sensing::Gyros => 0.0,
        })
    }

    pub fn out_path(&self) -> PathBuf {
        self.out.clone().unwrap_or_else(|| PathBuf::from(default_gains_path(self.sensing)))
    }
}

/// The shipped gains file of each sensing.
pub fn default_gains_path(sensing: Sensing) -> &'static str {
    match sensing {
        Sensing::Full => DEFAULT_GAINS_PATH,
        Sensing::Gyros => DEFAULT_GYRO_GAINS_PATH,
    }
}

/// Errors of `auvspeed design`.
#[derive(Debug, thiserror::Error)]
pub enum DesignCmdError {
    #[error(transparent)]
    Vehicle(#[from] vehicle_file::VehicleFileError),
    #[error("observer model: {0}")]
    Model(#[from] crate::model::ModelError),
    #[error("premise ranges: {0}")]
    Ranges(#[from] crate::observer::rules::RangesError),
    #[error(transparent)]
    Gains(#[from] GainsError),
    #[cfg(feature = "design")]
    #[error(transparent)]
    Design(#[from] crate::observer::design::DesignError),
    #[error("invalid option: {0}")]
    Option(String),
    #[error(
        "this binary was built without the LMI solver; rebuild with --features design: \
         `cargo run --release --features design -- design` (or use `design --check`)"
    )]
    FeatureOff,
}

/// The design inputs of the current model: the 256 vertex matrices A_i (T⁻¹ folded in) of the
/// observer's T-S model with the default premise ranges, and its output matrix C (= I).
pub fn current_design_inputs(vehicle: &std::path::Path) -> Result<(Vec<Matrix5<f64>>, Matrix5<f64>), DesignCmdError> {
    let vf = vehicle_file::VehicleFile::load(vehicle)?;
    let model = crate::model::ObserverModel::from_vehicle(&vf)?;
    let ts = crate::observer::rules::TsModel::try_build(&model, &crate::observer::rules::PremiseRanges::default())?;
    Ok((ts.a, ts.c))
}

/// Runs `auvspeed design` and returns the report to print.
pub fn run_design(args: &DesignArgs) -> Result<String, DesignCmdError> {
    if !(args.alpha().is_finite() && args.alpha() >= 0.0) {
        return Err(DesignCmdError::Option(format!("--alpha {} must be finite and >= 0", args.alpha())));
    }
    let t0 = std::time::Instant::now();
    let (a, _) = current_design_inputs(&args.vehicle)?;
    let c = args.sensing.c();
    let model_time = t0.elapsed().as_secs_f64();
    if args.check { check(&a, &c, args, model_time) } else { solve(&a, &c, args, model_time) }
}

fn check(a: &[Matrix5<f64>], c: &Matrix5<f64>, args: &DesignArgs, model_time: f64) -> Result<String, DesignCmdError> {
    let out = args.out_path();
    let g = ObserverGains::load(&out)?;
    let expected = input_hash(a, c, &g.options());
    g.check_inputs(&expected)?;
    let r = verify(a, c, &g)?;
    Ok(format!(
        "design --check: {} is current (input hash {}, {} rules, model built in {:.3} s)\n\
         design: alpha = {} 1/s, eps = {}, P >= {} I, gain bound mu* = {:.6}, solver {} in {} iterations\n{r}\n",
        out.display(),
        g.input_hash,
        a.len(),
        model_time,
        g.alpha,
        g.epsilon,
        g.p_min,
        g.gain_bound,
        g.solver_status,
        g.iterations,
    ))
}

#[cfg(not(feature = "design"))]
fn solve(_a: &[Matrix5<f64>], _c: &Matrix5<f64>, _args: &DesignArgs, _model_time: f64) -> Result<String, DesignCmdError> {
    Err(DesignCmdError::FeatureOff)
}

#[cfg(feature = "design")]
fn solve(a: &[Matrix5<f64>], c: &Matrix5<f64>, args: &DesignArgs, model_time: f64) -> Result<String, DesignCmdError> {
    use crate::observer::design::design;
    let opts = DesignOptions { alpha: args.alpha(), ..DesignOptions::default() };
    let (g, rep) = design(a, c, &opts)?;
    let out = args.out_path();
    g.write(&out)?;
    // read back what was written and check it the way the runtime will
    let back = ObserverGains::load(&out)?;
    back.check_inputs(&input_hash(a, c, &opts))?;
    verify(a, c, &back)?;
    Ok(format!("{rep}\nmodel built in {model_time:.3} s\nwrote {} (input hash {})\n", out.display(), g.input_hash))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    fn repo(p: &str) -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join(p)
    }

    fn repo_args() -> DesignArgs {
        DesignArgs { out: Some(repo(DEFAULT_GAINS_PATH)), vehicle: repo(DEFAULT_VEHICLE_PATH), ..DesignArgs::default() }
    }

    /// The shipped `params/observer_gains.toml` is current (hash) and verifies against the current
    /// T-S model. No solver needed. If this fails after a model change, regenerate the file.
    #[test]
    fn shipped_gains_verify_against_the_current_model() {
        let args = DesignArgs { check: true, ..repo_args() };
        match run_design(&args) {
            Ok(report) => eprintln!("{report}"),
            Err(e) => panic!("{e}"),
        }
        let (a, c) = current_design_inputs(&args.vehicle).expect("model");
        let g = ObserverGains::load_checked(args.out_path(), &a, &c).expect("runtime start-up check");
        assert_eq!(g.l.len(), 256);
    }

    /// docs/paper-map.md §3.6 numerically: with C_i = C for every rule, the pair conditions of eq. (12),
    /// He(P(A_i − L_iC + A_j − L_jC)) + 4αP ≺ 0 for all j ≥ i, hold for the shipped gains — they are
    /// sums of two vertex blocks, so the 256 vertex conditions imply all 32 896 of them.
    #[test]
    fn shipped_gains_satisfy_all_pairwise_conditions_of_eq_12() {
        let args = repo_args();
        let (a, c) = current_design_inputs(&args.vehicle).expect("model");
        let g = ObserverGains::load_checked(args.out_path(), &a, &c).expect("shipped gains");
        let q: Vec<Matrix5<f64>> = a
            .iter()
            .zip(&g.l)
            .map(|(ai, li)| {
                let pa = g.p * (ai - li * c);
                pa + pa.transpose() + g.p * (2.0 * g.alpha)
            })
            .collect();
        let mut worst = f64::NEG_INFINITY;
        let mut pairs = 0usize;
        for i in 0..q.len() {
            for j in i..q.len() {
                let e = nalgebra::SymmetricEigen::new(q[i] + q[j]);
                worst = worst.max(e.eigenvalues.max());
                pairs += 1;
            }
        }
        assert_eq!(pairs, 256 * 257 / 2);
        assert!(worst <= -2.0 * g.epsilon * (1.0 - 1e-4), "worst pair eigenvalue {worst}");
    }

    /// The same for the gyros-only gains (`params/observer_gains_gyros.toml`, C = diag(0,0,0,1,1)).
    #[test]
    fn shipped_gyro_gains_verify_against_the_current_model() {
        let args =
            DesignArgs { check: true, sensing: Sensing::Gyros, out: None, vehicle: repo(DEFAULT_VEHICLE_PATH), ..DesignArgs::default() };
        let args = DesignArgs { out: Some(repo(&args.out_path().to_string_lossy())), ..args };
        match run_design(&args) {
            Ok(report) => eprintln!("{report}"),
            Err(e) => panic!("{e}"),
        }
        let (a, _) = current_design_inputs(&args.vehicle).expect("model");
        let g = ObserverGains::load_checked(args.out_path(), &a, &Sensing::Gyros.c()).expect("runtime start-up check");
        assert_eq!(g.l.len(), 256);
        assert_eq!(g.alpha, 0.0);
    }

    #[test]
    fn bad_alpha_is_refused() {
        let args = DesignArgs { alpha: Some(f64::NAN), ..repo_args() };
        assert!(matches!(run_design(&args), Err(DesignCmdError::Option(_))));
    }

    #[cfg(not(feature = "design"))]
    #[test]
    fn solve_without_the_feature_says_how_to_rebuild() {
        let out = std::env::temp_dir().join(format!("auvspeed-nofeature-{}.toml", std::process::id()));
        let e = run_design(&DesignArgs { out: Some(out.clone()), ..repo_args() }).expect_err("no solver");
        assert!(e.to_string().contains("rebuild with --features design"), "{e}");
        assert!(!out.exists());
    }

    /// Regenerates the shipped file (run in release):
    /// `cargo test --release --features design --lib regenerate_shipped_gains -- --ignored --nocapture`
    /// (`cargo run --release --features design -- design` does the same once main.rs is wired).
    #[cfg(feature = "design")]
    #[test]
    #[ignore]
    fn regenerate_shipped_gains() {
        match run_design(&repo_args()) {
            Ok(report) => eprintln!("{report}"),
            Err(e) => panic!("{e}"),
        }
    }

    /// Designs for each α with output matrix `c`, one line of figures each.
    #[cfg(feature = "design")]
    fn sweep(label: &str, c: &Matrix5<f64>, alphas: &[f64]) {
        let (a, _) = current_design_inputs(&repo(DEFAULT_VEHICLE_PATH)).expect("model");
        for &alpha in alphas {
            let opts = DesignOptions { alpha, ..DesignOptions::default() };
            match crate::observer::design::design(&a, c, &opts) {
                Ok((g, r)) => eprintln!(
                    "{label} alpha {alpha:4}: {} {:2} it, solve {:.3} s, mu* {:.4}, max||L||_2 {:.4}, cond P {:.3}, \
                     max Re(A-LC) {:.4}, lmi_max {:.3e}",
                    r.status,
                    r.iterations,
                    r.solve_time,
                    g.gain_bound,
                    r.verify.max_l_norm,
                    r.verify.p_eig_max / r.verify.p_eig_min,
                    r.verify.closed_max_re,
                    r.verify.lmi_max
                ),
                Err(e) => eprintln!("{label} alpha {alpha}: {e}"),
            }
        }
    }

    /// The μ*–α trade-off on the current model (figures for the report):
    /// `cargo test --release --features design --lib alpha_sweep -- --ignored --nocapture`
    #[cfg(feature = "design")]
    #[test]
    #[ignore]
    fn alpha_sweep() {
        sweep("full", &Sensing::Full.c(), &[0.0, 0.25, 0.5, 1.0, 2.0, 4.0]);
    }

    /// The same for the gyros-only C (docs/observer-dvl.md §2: feasible at 0, gains ~500 at 0.02,
    /// infeasible from 0.1).
    #[cfg(feature = "design")]
    #[test]
    #[ignore]
    fn gyro_alpha_sweep() {
        sweep("gyros", &Sensing::Gyros.c(), &[0.0, 0.02, 0.05, 0.1, 0.2, 0.3, 0.5]);
    }

    /// The 256-rule design of the current model into a temporary file (not the shipped one), then
    /// `--check` of that file; ~0.6 s at the test profile's opt-level 1.
    #[cfg(feature = "design")]
    #[test]
    fn design_256_rules_into_a_temporary_file() {
        let out = std::env::temp_dir().join(format!("auvspeed-design-{}.toml", std::process::id()));
        let report = run_design(&DesignArgs { out: Some(out.clone()), ..repo_args() }).unwrap_or_else(|e| panic!("{e}"));
        eprintln!("{report}");
        let check = run_design(&DesignArgs { out: Some(out.clone()), check: true, ..repo_args() }).unwrap_or_else(|e| panic!("{e}"));
        eprintln!("{check}");
        let _ = std::fs::remove_file(&out);
    }
}
