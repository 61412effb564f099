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
//! - `passthrough`: x̂ = y (no model): isolates the speed controller from the observer.

use std::path::Path;

use nalgebra::{Vector3, Vector5};

use crate::model::{ModelError, ObserverModel};
use crate::observer::gains::{GainsError, ObserverGains};
use crate::observer::rules::RangesError;
use crate::observer::{Estimate, LuenbergerObserver, ObserverError, ObserverStats, RuleGains, StateObserver, TsModel, TsObserver};
use crate::params::{self, P};

/// Why the estimator could not be built (the companion does not start).
#[derive(Debug, thiserror::Error)]
pub enum EstimatorError {
    #[error("{path}: {source}")]
    VehicleFile {
        path: String,
        #[source]
        source: vehicle_file::VehicleFileError,
    },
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

/// A boxed estimator the companion can own and move to its task.
pub type BoxedObserver = Box<dyn StateObserver + Send>;

/// The observer model of eq. (1)–(2) from the vehicle file.
pub fn load_model(vehicle: &Path) -> Result<ObserverModel, EstimatorError> {
    let vf = vehicle_file::VehicleFile::load(vehicle)
        .map_err(|source| EstimatorError::VehicleFile { path: vehicle.display().to_string(), source })?;
    Ok(ObserverModel::from_vehicle(&vf)?)
}

/// Builds the estimator from the parameter set, the vehicle file and (for `ts`) the gains file.
pub fn build_observer(
    kind: ObserverKind,
    set: &auv_mavlink::ParamSet,
    vehicle: &Path,
    gains: &Path,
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
            let gains = if kind == ObserverKind::TsPoleShift {
                RuleGains::pole_shift(&ts, alpha)
            } else {
                let g = ObserverGains::load_checked(gains, &ts.a, &ts.c)?;
                RuleGains::from(&g)
            };
            let o = TsObserver::new(ts, gains, params::observer_params(set), x0)?;
            Ok(Box::new(o))
        }
    }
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
