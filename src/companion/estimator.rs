//! Which state estimator the companion runs (`--observer`), and the pass-through fallback.
//!
//! - `ts` (default): the T-S observer of eq. (9)–(11) with the LMI gains of eq. (12) from
//!   `params/observer_gains.toml`, loaded with the hash and verification checks of
//!   [`crate::observer::gains::ObserverGains::load_checked`]; a missing or stale file is refused at
//!   start-up with the message saying how to regenerate it.
//! - `ts-pole-shift`: the same observer with the by-construction gains L_i = A_i + αI
//!   ([`crate::observer::RuleGains::pole_shift`], α = `OBS_ALPHA`): no file needed (tests, and a
//!   vehicle whose gains have not been designed yet).
//! - `luenberger`: the single-model baseline at `OBS_U0` with poles at −`OBS_ALPHA`.
//! - `passthrough`: x̂ = y (no model): isolates the speed controller from the observer. With the
//!   DVL not locked it holds the last u, v, w ("hold the last DVL sample").
//!
//! With `SPD_VEL_SRC` = 1 (the DVL) the T-S observer also gets the gains for C = gyros only, read
//! from [`gyro_gains_path`] (`ts`) or built like the pole-shift gains (`ts-pole-shift`).
//!
//! [`ObserverOptions`] (not parameters: no MAVLink parameter, not in `params/speed.parm`; the
//! defaults are the observer as it runs) are the T-S observer's switches for the error budget of
//! docs/observer-dvl.md and for trying a change before it earns a parameter:
//! - `exact_f`: A(z), D(z) from the nonlinear eq. (2) of the same coefficients instead of the blend
//!   of the 256 rule matrices ([`TsObserver::with_exact_model`]); what the T-S blend costs. The LMI
//!   guarantee of eq. (12) is for the blend, not for this.
//! - `hold_filter_s`: replaces `OBS_HOLD_TAU`, the time constant of the low-passed unknown input the
//!   gyros-only steps hold ([`crate::observer::ObserverParams::hold_filter_s`]), for the budget's
//!   lines that measure other time constants or the unfiltered hold.

use std::path::Path;

use nalgebra::{Vector3, Vector5};

use crate::model::{ModelError, ObserverModel};
use crate::observer::gains::{GainsError, ObserverGains};
use crate::observer::rules::RangesError;
use crate::observer::{Estimate, LuenbergerObserver, ObserverError, ObserverStats, RuleGains, Sensing, StateObserver, TsModel, TsObserver};
use crate::params::{self, P};

/// Why the estimator could not be built (the companion does not start).
#[derive(Debug, thiserror::Error)]
pub enum EstimatorError {
    /// The vehicle file's errors already name the file ([`vehicle_file::VehicleFile::load`]).
    #[error(transparent)]
    VehicleFile(#[from] vehicle_file::VehicleFileError),
    #[error("observer model: {0}")]
    Model(#[from] ModelError),
    #[error("premise ranges: {0}")]
    Ranges(#[from] RangesError),
    #[error("{0}")]
    Gains(#[from] GainsError),
    #[error("{0}")]
    Observer(#[from] ObserverError),
}

/// `--observer` choice.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum ObserverKind {
    #[default]
    Ts,
    TsPoleShift,
    Luenberger,
    Passthrough,
}

/// Switches of the T-S observer outside the parameter table (module docs); the defaults change
/// nothing. Ignored by the other estimators.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ObserverOptions {
    /// A(z), D(z) from the exact nonlinear f instead of the rule blend.
    pub exact_f: bool,
    /// Some: `OBS_HOLD_TAU` replaced (the gyros-only steps hold the unknown input low-passed over
    /// this many seconds; 0 holds the laws' value at the loss).
    pub hold_filter_s: Option<f64>,
}

/// A boxed estimator the companion can own and move to its task.
pub type BoxedObserver = Box<dyn StateObserver + Send>;

/// The observer model of eq. (1)–(2) from the vehicle file.
pub fn load_model(vehicle: &Path) -> Result<ObserverModel, EstimatorError> {
    let vf = vehicle_file::VehicleFile::load(vehicle)?;
    Ok(ObserverModel::from_vehicle(&vf)?)
}

/// Builds the estimator from the parameter set, the vehicle file and (for `ts`) the gains file.
pub fn build_observer(
    kind: ObserverKind,
    set: &auv_mavlink::ParamSet,
    vehicle: &Path,
    gains: &Path,
) -> Result<BoxedObserver, EstimatorError> {
    build_observer_with(kind, set, vehicle, gains, &ObserverOptions::default())
}

/// [`build_observer`] with the T-S observer's [`ObserverOptions`].
pub fn build_observer_with(
    kind: ObserverKind,
    set: &auv_mavlink::ParamSet,
    vehicle: &Path,
    gains: &Path,
    options: &ObserverOptions,
) -> Result<BoxedObserver, EstimatorError> {
    if kind == ObserverKind::Passthrough {
        return Ok(Box::new(PassThrough::default()));
    }
    let model = load_model(vehicle)?;
    let u0 = params::get(set, P::OBS_U0);
    let x0 = model.trim(u0).0;
    let alpha = params::get(set, P::OBS_ALPHA);
    match kind {
        ObserverKind::Luenberger => {
            let o = LuenbergerObserver::at_nominal(&model, u0, alpha, x0)?;
            Ok(Box::new(o))
        }
        _ => {
            let ranges = params::premise_ranges(set);
            let ts = TsModel::try_build(&model, &ranges)?;
            let dvl = params::get(set, P::SPD_VEL_SRC) >= 0.5;
            let (full, gyros) = if kind == ObserverKind::TsPoleShift {
                // by construction for C_g too: A_i − (A_i + αI)C_g has A_i's u, v, w block and −α
                let g = RuleGains::pole_shift(&ts, alpha);
                let c = Sensing::Gyros.c();
                let gy = RuleGains { p: g.p, l: g.l.iter().map(|l| l * c).collect(), alpha: 0.0 };
                (g, gy)
            } else {
                let g = RuleGains::from(&ObserverGains::load_checked(gains, &ts.a, &ts.c)?);
                let gy = if dvl {
                    let path = gyro_gains_path(gains);
                    RuleGains::from(&ObserverGains::load_checked(&path, &ts.a, &Sensing::Gyros.c())?)
                } else {
                    RuleGains { p: g.p, l: Vec::new(), alpha: 0.0 }
                };
                (g, gy)
            };
            let mut op = params::observer_params(set);
            if let Some(t) = options.hold_filter_s {
                op.hold_filter_s = t;
            }
            let mut o = TsObserver::new(ts, full, op, x0)?;
            if dvl {
                o = o.with_gyro_gains(&gyros)?;
            }
            if options.exact_f {
                o = o.with_exact_model(model);
            }
            Ok(Box::new(o))
        }
    }
}

/// The gains for C = [`Sensing::Gyros`] beside the `--gains` file: `<stem>_gyros.toml`
/// (`params/observer_gains_gyros.toml` for the default), from `auvspeed design --sensing gyros`.
pub fn gyro_gains_path(gains: &Path) -> std::path::PathBuf {
    let stem = gains.file_stem().map_or_else(|| "observer_gains".into(), |s| s.to_string_lossy().into_owned());
    gains.with_file_name(format!("{stem}_gyros.toml"))
}

/// x̂ = y: the measurement passed through (rejects non-finite samples and bad dt like the others).
#[derive(Debug, Clone)]
pub struct PassThrough {
    est: Estimate,
    stats: ObserverStats,
}

impl Default for PassThrough {
    fn default() -> Self {
        Self {
            est: Estimate {
                x_hat: Vector5::zeros(),
                disturbance: Vector5::zeros(),
                a_hat: Vector5::zeros(),
                time_s: 0.0,
                since_measurement_s: 0.0,
            },
            stats: ObserverStats::default(),
        }
    }
}

impl StateObserver for PassThrough {
    fn update(&mut self, y: &Vector5<f64>, tau: &Vector3<f64>, dt_s: f64) -> Result<&Estimate, ObserverError> {
        if let Some(i) = y.iter().position(|v| !v.is_finite()) {
            self.stats.rejected += 1;
            return Err(ObserverError::NonFiniteInput { field: ["u", "v", "w", "q", "r"][i] });
        }
        if !tau.iter().all(|v| v.is_finite()) {
            self.stats.rejected += 1;
            return Err(ObserverError::NonFiniteInput { field: "tau" });
        }
        if !(dt_s.is_finite() && dt_s > 0.0) {
            self.stats.rejected += 1;
            return Err(ObserverError::InvalidDt { dt_s });
        }
        self.est.x_hat = *y;
        self.est.time_s += dt_s;
        self.est.since_measurement_s = 0.0;
        self.stats.updates += 1;
        Ok(&self.est)
    }
    /// Gyros only: q, r from y, u, v, w held at their last measured values ("hold the last DVL
    /// sample", the simplest thing a vehicle does when the DVL drops out).
    fn update_sensed(&mut self, y: &Vector5<f64>, sensing: Sensing, tau: &Vector3<f64>, dt_s: f64) -> Result<&Estimate, ObserverError> {
        if sensing == Sensing::Full {
            return self.update(y, tau, dt_s);
        }
        let held = self.est.x_hat;
        let mut y = *y;
        for i in 0..3 {
            y[i] = held[i];
        }
        self.update(&y, tau, dt_s)
    }
    fn predict(&mut self, dt_s: f64) -> Result<&Estimate, ObserverError> {
        if !(dt_s.is_finite() && dt_s > 0.0) {
            self.stats.rejected += 1;
            return Err(ObserverError::InvalidDt { dt_s });
        }
        self.est.time_s += dt_s;
        self.est.since_measurement_s += dt_s;
        self.stats.predictions += 1;
        Ok(&self.est)
    }
    fn estimate(&self) -> &Estimate {
        &self.est
    }
    fn reset(&mut self, x0: &Vector5<f64>) {
        self.est.x_hat = *x0;
        self.est.since_measurement_s = 0.0;
    }
    fn stats(&self) -> ObserverStats {
        self.stats
    }
    fn name(&self) -> &'static str {
        "passthrough"
    }
}
