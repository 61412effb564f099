//! DVL dropouts in a campaign (docs/observer-dvl.md): the plan's `[dvl]` table (the long-range DVL
//! and the dropout schedule), the `estimators` axis, and the estimation errors each run adds to
//! `runs.csv` ([`DVL_METRICS`]).
//!
//! **Estimators** ([`ESTIMATORS`], the labels of the dropout bench): each is an observer, a
//! velocity source (`SPD_VEL_SRC`), parameter overrides, the T-S observer's switches outside the
//! parameter table, and whether the DVL drops out:
//!
//! | name | observer | `SPD_VEL_SRC` | overrides / switches | dropouts |
//! |---|---|---|---|---|
//! | `ts` | ts | 1 (DVL + gyros) | | yes |
//! | `luenberger` | luenberger | 1 | | yes |
//! | `hold` | passthrough (the last DVL sample held) | 1 | | yes |
//! | `autopilot` | passthrough (the autopilot's dead reckoning) | 0 | | yes |
//! | `ts-locked` | ts | 1 | | no (the reference of the Table 2 rows) |
//! | `ts-no-Ax` | ts | 1 | `OBS_GAMMA_A` 0 | yes |
//! | `ts-hold-0` | ts | 1 | hold the laws' unknown input at the loss (`OBS_HOLD_TAU` 0) | yes |
//! | `ts-aided` | ts | 1 | `SPD_AID` 1 | yes |
//! | `ts-hold-0-aided` | ts | 1 | `ts-hold-0` and `SPD_AID` 1 | yes |
//! | `ts-wt` | ts | 1 | the SITL's DVL has its water track (`SPD_DVL_WT` 1, the default, uses it) | yes |
//! | `ts-wt-aided` | ts | 1 | `ts-wt` and `SPD_AID` 1 | yes |
//! | `ts-still` | ts | 1 | the still-water model, the unknown input carrying the current (`OBS_NU_R` 0) | yes |
//!
//! **Schedule** ([`DvlPlan`], [`schedule`]): `count` episodes of `length_s` each, their starts drawn
//! from the condition's seed uniformly in [`from_s`, `to_s` − `length_s`] and redrawn until
//! consecutive starts are at least `length_s` + `min_gap_s` apart, so every estimator of a
//! condition loses the DVL at the same times. With the bench's figures (3 × 60 s in [300, 2700] s,
//! 120 s apart) the schedule is the bench's, draw for draw.
//!
//! **Figures** ([`figures`]): over the estimates inside the mission window (the companion's
//! NAMED_VALUE_FLOAT, at the plan's `estimates_hz`), each matched with the truth sample at the same
//! time: RMS and max error of û, v̂, ŵ, q̂, r̂ during the dropouts (the truth log's `dvl_locked` = 0)
//! and while locked; the current estimate (SPD_CUR_N/E) against the plant's after 600 s: the RMS
//! vector error locked and in dropouts, the RMS error of its speed and (with a current) of its
//! direction, locked; and the time without bottom lock in the mission window.

use serde::{Deserialize, Serialize};

use crate::companion::{ObserverKind, ObserverOptions};
use crate::report::metrics::{EstimateSample, MetricInfo, TruthSample, mission_window};
use crate::rng::SplitMix64;

/// One estimator of the `estimators` axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimator {
    pub name: &'static str,
    pub observer: ObserverKind,
    /// `SPD_VEL_SRC` 1 (the DVL and the gyros) or 0 (the autopilot's LOCAL_POSITION_NED).
    pub dvl_source: bool,
    /// The DVL drops out on the plan's schedule (false: locked throughout).
    pub dropouts: bool,
    /// Parameter overrides after `SPD_VEL_SRC`.
    pub overrides: &'static [(&'static str, f64)],
    pub options: ObserverOptions,
    /// The SITL's DVL measures its water track too (`DvlConfig::water_track`).
    pub water_track: bool,
    /// What it is, for the summary.
    pub what: &'static str,
}

const TS: Estimator = Estimator {
    name: "ts",
    observer: ObserverKind::Ts,
    dvl_source: true,
    dropouts: true,
    overrides: &[],
    options: ObserverOptions { exact_f: false, hold_filter_s: None },
    water_track: false,
    what: "T-S on the gyros, the model in the held current and the held unknown input in dropouts",
};

const HOLD_0: ObserverOptions = ObserverOptions { exact_f: false, hold_filter_s: Some(0.0) };

/// The estimators a plan can name (module docs).
pub const ESTIMATORS: &[Estimator] = &[
    TS,
    Estimator { name: "luenberger", observer: ObserverKind::Luenberger, what: "the nominal linear model, L₀C", ..TS },
    Estimator { name: "hold", observer: ObserverKind::Passthrough, what: "the last DVL sample held", ..TS },
    Estimator {
        name: "autopilot",
        observer: ObserverKind::Passthrough,
        dvl_source: false,
        what: "the autopilot's dead-reckoned velocity (SPD_VEL_SRC 0)",
        ..TS
    },
    Estimator { name: "ts-locked", dropouts: false, what: "ts without dropouts (the reference of the Table 2 rows)", ..TS },
    Estimator { name: "ts-no-Ax", overrides: &[("OBS_GAMMA_A", 0.0)], what: "ts with OBS_GAMMA_A 0 (no Â_δ x̂)", ..TS },
    Estimator { name: "ts-hold-0", options: HOLD_0, what: "ts holding the laws' unknown input at the loss (OBS_HOLD_TAU 0)", ..TS },
    Estimator { name: "ts-aided", overrides: &[("SPD_AID", 1.0)], what: "ts, SPD_AID 1 (aids the autopilot's dead reckoning)", ..TS },
    Estimator { name: "ts-hold-0-aided", overrides: &[("SPD_AID", 1.0)], options: HOLD_0, what: "ts-hold-0, SPD_AID 1", ..TS },
    Estimator { name: "ts-wt", water_track: true, what: "ts, the DVL's water track plus the held current in dropouts", ..TS },
    Estimator { name: "ts-wt-aided", water_track: true, overrides: &[("SPD_AID", 1.0)], what: "ts-wt, SPD_AID 1", ..TS },
    Estimator { name: "ts-still", overrides: &[("OBS_NU_R", 0.0)], what: "ts in the still-water model (OBS_NU_R 0)", ..TS },
];

/// The estimator called `name`.
pub fn estimator(name: &str) -> Option<&'static Estimator> {
    ESTIMATORS.iter().find(|e| e.name == name)
}

/// The names of [`ESTIMATORS`], for error messages.
pub fn names() -> String {
    ESTIMATORS.iter().map(|e| e.name).collect::<Vec<_>>().join(", ")
}

/// The plan's `[dvl]` table: the SITL's DVL and its dropouts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DvlPlan {
    /// Dropouts per mission (0: none).
    pub count: u32,
    /// Length of each [s].
    pub length_s: f64,
    /// The episodes lie in [from_s, to_s] of simulated time [s].
    pub from_s: f64,
    pub to_s: f64,
    /// At least this long between the end of one episode and the start of the next [s].
    pub min_gap_s: f64,
    /// Bottom-track range [m] (the SITL's default is 90 m; a long-range DVL, 300 m, keeps lock in
    /// the dive from the surface so that the scheduled episodes are the only ones).
    pub max_range_m: f64,
}

/// Redraws of a schedule before the plan is refused (the bench's needs a few).
pub const MAX_DRAWS: u32 = 100_000;

/// The seed's dropout episodes, (start, length) [s] in order; `None` when [`MAX_DRAWS`] draws did
/// not place them (module docs).
pub fn schedule(d: &DvlPlan, seed: u64) -> Option<Vec<(f64, f64)>> {
    if d.count == 0 {
        return Some(Vec::new());
    }
    let mut rng = SplitMix64(seed ^ 0xD71_D50_u64);
    let span = d.to_s - d.length_s - d.from_s;
    let apart = d.length_s + d.min_gap_s;
    for _ in 0..MAX_DRAWS {
        let mut s: Vec<f64> = (0..d.count).map(|_| d.from_s + rng.next_f64() * span).collect();
        s.sort_by(f64::total_cmp);
        if s.windows(2).all(|w| w[1] - w[0] >= apart) {
            return Some(s.into_iter().map(|t| (t, d.length_s)).collect());
        }
    }
    None
}

const fn info(key: &'static str, unit: &'static str, title: &'static str) -> MetricInfo {
    MetricInfo { key, unit, title, lower_is_better: true }
}

/// The columns a plan with `[dvl]` adds to `runs.csv`, after [`crate::report::metrics::METRICS`],
/// in the order of [`DvlFigures::values`]. SI units (m/s, rad/s) as the observer's RMS columns.
pub const DVL_METRICS: &[MetricInfo] = &[
    info("dvl_dropout_s", "s", "Time without bottom lock in the mission window"),
    info("dropout_rms_u_mps", "m/s", "RMS error u, dropouts"),
    info("dropout_rms_v_mps", "m/s", "RMS error v, dropouts"),
    info("dropout_rms_w_mps", "m/s", "RMS error w, dropouts"),
    info("dropout_rms_q_radps", "rad/s", "RMS error q, dropouts"),
    info("dropout_rms_r_radps", "rad/s", "RMS error r, dropouts"),
    info("dropout_max_u_mps", "m/s", "Max error u, dropouts"),
    info("dropout_max_v_mps", "m/s", "Max error v, dropouts"),
    info("dropout_max_w_mps", "m/s", "Max error w, dropouts"),
    info("dropout_max_q_radps", "rad/s", "Max error q, dropouts"),
    info("dropout_max_r_radps", "rad/s", "Max error r, dropouts"),
    info("locked_rms_u_mps", "m/s", "RMS error u, locked"),
    info("locked_rms_v_mps", "m/s", "RMS error v, locked"),
    info("locked_rms_w_mps", "m/s", "RMS error w, locked"),
    info("locked_rms_q_radps", "rad/s", "RMS error q, locked"),
    info("locked_rms_r_radps", "rad/s", "RMS error r, locked"),
    info("locked_max_u_mps", "m/s", "Max error u, locked"),
    info("locked_max_v_mps", "m/s", "Max error v, locked"),
    info("locked_max_w_mps", "m/s", "Max error w, locked"),
    info("locked_max_q_radps", "rad/s", "Max error q, locked"),
    info("locked_max_r_radps", "rad/s", "Max error r, locked"),
    info("current_locked_rms_mps", "m/s", "Current vector error after 600 s, locked"),
    info("current_dropout_rms_mps", "m/s", "Current vector error after 600 s, dropouts"),
    info("current_speed_rms_mps", "m/s", "Current speed error after 600 s, locked"),
    info("current_dir_rms_deg", "deg", "Current direction error after 600 s, locked"),
];

/// One run's estimation errors (module docs). Index 0 of the pairs: during dropouts, 1: locked;
/// NaN where there is no sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DvlFigures {
    /// [during, locked] × [u, v, w, q, r]: RMS, max |error| and mean signed error (estimate −
    /// truth), m/s and rad/s.
    pub rms: [[f64; 5]; 2],
    pub max: [[f64; 5]; 2],
    pub mean: [[f64; 5]; 2],
    /// Samples of each.
    pub n: [usize; 2],
    /// The current (SPD_CUR_N/E) after 600 s: RMS vector error locked and in dropouts [m/s], RMS
    /// error of its speed [m/s] and, with a current, of its direction [deg], locked.
    pub current_locked_rms_mps: f64,
    pub current_dropout_rms_mps: f64,
    pub current_speed_rms_mps: f64,
    pub current_dir_rms_deg: f64,
    /// Time without bottom lock in the mission window (truth samples) [s].
    pub dropout_s: f64,
}

impl Default for DvlFigures {
    fn default() -> Self {
        let nan = [[f64::NAN; 5]; 2];
        DvlFigures {
            rms: nan,
            max: nan,
            mean: nan,
            n: [0; 2],
            current_locked_rms_mps: f64::NAN,
            current_dropout_rms_mps: f64::NAN,
            current_speed_rms_mps: f64::NAN,
            current_dir_rms_deg: f64::NAN,
            dropout_s: f64::NAN,
        }
    }
}

impl DvlFigures {
    /// In [`DVL_METRICS`] order; `None` where undefined.
    pub fn values(&self) -> Vec<Option<f64>> {
        let mut v = vec![self.dropout_s];
        for k in 0..2 {
            v.extend(self.rms[k]);
            v.extend(self.max[k]);
        }
        v.extend([self.current_locked_rms_mps, self.current_dropout_rms_mps, self.current_speed_rms_mps, self.current_dir_rms_deg]);
        v.into_iter().map(|x| x.is_finite().then_some(x)).collect()
    }
}

/// The truth sample at time `t` exactly (to 1 µs), if any.
fn truth_at(truth: &[TruthSample], t: f64) -> Option<&TruthSample> {
    let k = truth.partition_point(|s| s.t_s < t - 1e-6);
    truth.get(k).filter(|s| (s.t_s - t).abs() < 1e-6)
}

/// One run's figures (module docs); `current` the plant's: speed [m/s], towards [deg].
pub fn figures(truth: &[TruthSample], est: &[EstimateSample], current_mps: f64, current_dir_deg: f64) -> DvlFigures {
    let mut f = DvlFigures::default();
    let Some((from, to)) = mission_window(truth) else { return f };
    let (t0, t1) = (truth[from].t_s, truth[to - 1].t_s);
    f.dropout_s = (from..to)
        .filter(|&i| !truth[i].dvl_locked)
        .map(|i| truth.get(i + 1).map_or(0.0, |n| n.t_s - truth[i].t_s).max(0.0))
        .fold(0.0, |a, dt| a + dt); // (an empty f64 sum is −0)
    let dir = current_dir_deg.to_radians();
    let c_true = [current_mps * dir.cos(), current_mps * dir.sin()];
    let (mut sq, mut sum, mut max, mut n) = ([[0.0; 5]; 2], [[0.0; 5]; 2], [[0.0f64; 5]; 2], [0usize; 2]);
    let (mut csq, mut cn, mut dsq, mut dn) = (0.0, 0usize, 0.0, 0usize);
    let (mut ssq, mut asq, mut an) = (0.0, 0.0, 0usize);
    for e in est.iter().filter(|e| e.t_s >= t0 && e.t_s <= t1) {
        let Some(s) = truth_at(truth, e.t_s) else { continue };
        let k = usize::from(s.dvl_locked);
        let x = [s.u_mps, s.v_mps, s.w_mps, s.q_radps, s.r_radps];
        for i in 0..5 {
            let err = e.x_hat[i] - x[i];
            sq[k][i] += err * err;
            sum[k][i] += err;
            max[k][i] = max[k][i].max(err.abs());
        }
        n[k] += 1;
        if let Some([c_n, c_e]) = e.current_ne_mps
            && e.t_s > 600.0
        {
            let d2 = (c_n - c_true[0]).powi(2) + (c_e - c_true[1]).powi(2);
            if k == 1 {
                csq += d2;
                cn += 1;
                ssq += (c_n.hypot(c_e) - current_mps).powi(2);
                if current_mps > 0.0 {
                    let da = (c_e.atan2(c_n) - dir).to_degrees();
                    let da = (da + 180.0).rem_euclid(360.0) - 180.0;
                    asq += da * da;
                    an += 1;
                }
            } else {
                dsq += d2;
                dn += 1;
            }
        }
    }
    let root = |s: f64, n: usize| if n > 0 { (s / n as f64).sqrt() } else { f64::NAN };
    for k in 0..2 {
        if n[k] > 0 {
            f.rms[k] = sq[k].map(|s| (s / n[k] as f64).sqrt());
            f.mean[k] = sum[k].map(|s| s / n[k] as f64);
            f.max[k] = max[k];
        }
    }
    f.n = n;
    f.current_locked_rms_mps = root(csq, cn);
    f.current_dropout_rms_mps = root(dsq, dn);
    f.current_speed_rms_mps = root(ssq, cn);
    f.current_dir_rms_deg = root(asq, an);
    f
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bench() -> DvlPlan {
        DvlPlan { count: 3, length_s: 60.0, from_s: 300.0, to_s: 2700.0, min_gap_s: 120.0, max_range_m: 300.0 }
    }

    /// The bench's schedule before it moved here (`benches/dvl_dropouts.rs`, `dropouts`).
    fn bench_dropouts(seed: u64) -> Vec<(f64, f64)> {
        let mut rng = SplitMix64(seed ^ 0xD71_D50_u64);
        loop {
            let mut s: Vec<f64> = (0..3).map(|_| 300.0 + rng.next_f64() * 2340.0).collect();
            s.sort_by(f64::total_cmp);
            if s.windows(2).all(|w| w[1] - w[0] >= 180.0) {
                return s.into_iter().map(|t| (t, 60.0)).collect();
            }
        }
    }

    #[test]
    fn the_bench_figures_give_the_bench_schedule() {
        for seed in 1..=50 {
            assert_eq!(schedule(&bench(), seed), Some(bench_dropouts(seed)), "seed {seed}");
        }
        let s = schedule(&bench(), 7).unwrap();
        assert!(s.iter().all(|(t, l)| *t >= 300.0 && t + l <= 2700.0));
        assert_eq!(schedule(&DvlPlan { count: 0, ..bench() }, 1), Some(vec![]));
        // two 60 s episodes 120 s apart cannot fit in 200 s
        assert_eq!(schedule(&DvlPlan { count: 2, from_s: 0.0, to_s: 200.0, ..bench() }, 1), None);
    }

    #[test]
    fn errors_are_split_by_bottom_lock() {
        // a mission window of 10 samples at 1 Hz, locked but for t = 3, 4; û off by 0.1 locked and
        // 0.5 unlocked, the current estimate exact
        let truth: Vec<TruthSample> = (0..11)
            .map(|i| TruthSample {
                t_s: 700.0 + i as f64,
                u_mps: 2.0,
                mode: auv_sitl::sim::truth_mode::MISSION,
                armed: true,
                mission_state: if i == 10 { crate::report::metrics::MISSION_STATE_COMPLETE } else { 3 },
                dvl_locked: !(3..5).contains(&i),
                ..Default::default()
            })
            .collect();
        let est: Vec<EstimateSample> = truth
            .iter()
            .map(|s| EstimateSample {
                t_s: s.t_s,
                x_hat: [if s.dvl_locked { 2.1 } else { 2.5 }, 0.0, 0.0, 0.0, 0.0],
                current_ne_mps: Some([0.0, 0.25]),
                ..Default::default()
            })
            .collect();
        let f = figures(&truth, &est, 0.25, 90.0);
        assert_eq!(f.n, [2, 8]);
        assert!((f.rms[0][0] - 0.5).abs() < 1e-12 && (f.rms[1][0] - 0.1).abs() < 1e-12, "{f:?}");
        assert!((f.mean[0][0] - 0.5).abs() < 1e-12 && (f.max[1][0] - 0.1).abs() < 1e-12);
        assert_eq!(f.dropout_s, 2.0);
        assert!(f.current_locked_rms_mps < 1e-12 && f.current_dir_rms_deg < 1e-9);
        let v = f.values();
        assert_eq!(v.len(), DVL_METRICS.len());
        assert_eq!(v[0], Some(2.0));
    }
}
