//! Eq. (13)–(27): state-driven speed strategies, the speed PID and the switching law.
//!
//! | file | paper | what |
//! |---|---|---|
//! | [`lever`] | (13)–(15) | lever-plane strategy f1(r̂), r̂ in deg/s, |r̂| clamped to [0, m] |
//! | [`vertical`] | (17)–(19) | vertical-plane strategy f2(ŵ, q̂, θ̂), bell in q̂ [deg/s], sign reading |
//! | [`kept`] | (20)–(21) | speed kept at u_max / u_min; u_com ∈ [u_min, u_max] always |
//! | [`pid`] | (16) | PID on e = u_com − û, conditional-integration anti-windup, thrust ∈ [0, 2000] N |
//! | [`switching`] | (22)–(27) | Sun (2009) min-projection switching with a Hurwitz check and dwell time |
//! | [`params`] | — | every tunable as a typed field, read from the companion's parameter table, with its reason |
//!
//! [`SpeedController::tick`] is one control tick: the switching law picks σ from
//! χ = [û − u_com, ŵ, q̂, r̂, θ̂]; the active strategy's increment moves u_com (rate form, scaled by
//! the caller's dt — the vehicle's timestamps, never the wall clock); u_com is clamped to
//! [u_min, u_max]; e(t) = u_com(t+1) − û(t) (15)/(19)/(21) goes through the PID (16).
//! `switching-preview` ([`StrategyKind::SwitchingPreview`]) is the same law fed, through
//! [`SpeedController::tick_ahead`], with what the companion knows is coming ([`Ahead`], from
//! [`crate::preview`]); with nothing ahead it is `switching` exactly.
//! The paper's two baselines are strategies too: [`StrategyKind::Pid`] (speed kept at SPD_CRUISE by
//! the same PID) and [`StrategyKind::Thrust`] (thrust kept at THR_CRUISE).

pub mod kept;
pub mod lever;
pub mod params;
pub mod pid;
pub mod switching;
pub mod vertical;

pub use params::SpeedParams;
pub use pid::{AntiWindup, Pid, PidOutput};
pub use switching::{LinearPlant, Mat5, SwitchRule, SwitchingError, SwitchingLaw, Vec5};

/// The state estimate the speed module needs (from the observer; θ from ATTITUDE). Body frame,
/// NED conventions: θ > 0 nose up, w > 0 down the body z axis.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct SpeedInput {
    /// û, surge, m/s.
    pub u_mps: f64,
    /// v̂, sway, m/s (not used by f1: docs/paper-map.md §3.7).
    pub v_mps: f64,
    /// ŵ, heave, m/s.
    pub w_mps: f64,
    /// q̂, pitch rate, rad/s.
    pub q_radps: f64,
    /// r̂, yaw rate, rad/s.
    pub r_radps: f64,
    /// θ̂, pitch, rad.
    pub theta_rad: f64,
}

impl SpeedInput {
    fn is_finite(&self) -> bool {
        [self.u_mps, self.v_mps, self.w_mps, self.q_radps, self.r_radps, self.theta_rad].iter().all(|x| x.is_finite())
    }
}

/// What is coming, for `switching-preview` ([`crate::preview`] computes it): demands that replace
/// the measured yaw rate and heave in χ and in f1 / f2 while they are larger than the measurement.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct Ahead {
    /// The yaw rate a turn ahead (or in progress) will demand, rad/s (signed as the turn).
    pub yaw_rate_radps: Option<f64>,
    /// The body heave of a level-off ahead, m/s (> 0 out of a dive, < 0 out of a climb).
    pub heave_mps: Option<f64>,
    /// The speed envelope of the route ahead, m/s: u_com ≤ this after the switching law, whatever
    /// strategy is in force (a turn ahead or in progress, [`crate::preview`]).
    pub u_cap_mps: Option<f64>,
    /// The envelope's floor, m/s: u_com ≥ this (at most u_max) after the cap, so a turn in a cross
    /// current is not flown so slowly that the crab angle adds to the turn ([`crate::preview`]).
    #[serde(default)]
    pub u_floor_mps: Option<f64>,
}

impl Ahead {
    /// The input the strategies and the switching law see: r̂ and ŵ replaced by the demands that
    /// exceed them in magnitude (a non-finite demand is ignored).
    pub fn apply(&self, x: &SpeedInput) -> SpeedInput {
        let pick = |meas: f64, demand: Option<f64>| match demand {
            Some(d) if d.is_finite() && d.abs() > meas.abs() => d,
            _ => meas,
        };
        SpeedInput { r_radps: pick(x.r_radps, self.yaw_rate_radps), w_mps: pick(x.w_mps, self.heave_mps), ..*x }
    }

    /// Nothing is ahead.
    pub fn is_empty(&self) -> bool {
        self.yaw_rate_radps.is_none() && self.heave_mps.is_none() && self.u_cap_mps.is_none() && self.u_floor_mps.is_none()
    }
}

/// The strategy that produced an output.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum Strategy {
    /// σ = 1: lever plane, (13)–(16).
    LeverPlane,
    /// σ = 2: vertical plane, (17)–(19).
    VerticalPlane,
    /// σ = 3: speed kept, (20)–(21).
    SpeedKept,
    /// Baseline: speed kept at SPD_CRUISE by the PID.
    PidCruise,
    /// Baseline: thrust kept at THR_CRUISE.
    ThrustKept,
}

impl Strategy {
    /// The switched strategy of index σ − 1 (0, 1, 2).
    pub fn from_sigma_index(i: usize) -> Self {
        match i {
            0 => Strategy::LeverPlane,
            1 => Strategy::VerticalPlane,
            _ => Strategy::SpeedKept,
        }
    }
    /// σ as in the paper (1, 2, 3) for the switched strategies, 0 for the baselines.
    pub fn sigma(self) -> u8 {
        match self {
            Strategy::LeverPlane => 1,
            Strategy::VerticalPlane => 2,
            Strategy::SpeedKept => 3,
            Strategy::PidCruise | Strategy::ThrustKept => 0,
        }
    }
}

/// Which controller runs: the one strategy enum of the crate. Its clap spellings (the kebab-case
/// of the variants: `switching`, `switching-preview`, `pid`, `thrust`) are what users type after
/// `--strategy` / `--strategies`, what a campaign plan lists and what manifests and `runs.csv`
/// carry ([`name`](Self::name)); the variant docs are the `--help` text of each value.
/// `switching-preview` is fed through [`Ahead`] from [`crate::preview`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize, clap::ValueEnum)]
pub enum StrategyKind {
    /// The paper's method: f1 / f2 / kept under the switching law.
    #[default]
    Switching,
    /// The switching law fed with the mission ahead (downloaded from the vehicle).
    SwitchingPreview,
    /// Baseline: speed kept at SPD_CRUISE by the PID.
    Pid,
    /// Baseline: thrust kept at THR_CRUISE.
    Thrust,
}

impl StrategyKind {
    /// The strategies in the order of the paper's Table 2 (the preview, which it lacks, last): the
    /// order of reports and of the names listed in error messages.
    pub const TABLE_ORDER: [StrategyKind; 4] =
        [StrategyKind::Pid, StrategyKind::Thrust, StrategyKind::Switching, StrategyKind::SwitchingPreview];

    /// The spelling users type and files carry (clap's name of the value).
    pub fn name(self) -> String {
        // never empty: no variant is skipped, so every one has a possible value
        clap::ValueEnum::to_possible_value(&self).map(|v| v.get_name().to_owned()).unwrap_or_default()
    }

    /// The strategy spelled `s` (exactly: no case folding), if any.
    pub fn from_name(s: &str) -> Option<Self> {
        <Self as clap::ValueEnum>::from_str(s, false).ok()
    }

    /// The names in [`TABLE_ORDER`](Self::TABLE_ORDER) as prose: "pid, thrust, switching or
    /// switching-preview".
    pub fn expected_names() -> String {
        let names: Vec<String> = Self::TABLE_ORDER.iter().map(|k| k.name()).collect();
        match names.split_last() {
            Some((last, rest)) if !rest.is_empty() => format!("{} or {last}", rest.join(", ")),
            _ => names.concat(),
        }
    }
}

impl std::fmt::Display for StrategyKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.name())
    }
}

impl std::str::FromStr for StrategyKind {
    type Err = SpeedError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::from_name(s).ok_or_else(|| SpeedError::UnknownStrategy(s.to_string()))
    }
}

/// Result of one control tick.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SpeedOutput {
    /// Thrust command X_prop, N, within [thrust_min, thrust_max].
    pub thrust_n: f64,
    /// Speed command u_com(t+1), m/s (the thrust baseline reports û: it has no speed command).
    pub u_com_mps: f64,
    /// Strategy in force on this tick.
    pub strategy: Strategy,
    /// Whether σ changed on this tick.
    pub switched: bool,
}

/// Errors of the speed module.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SpeedError {
    /// A parameter outside its range.
    #[error("parameter {name} = {value} outside [{min}, {max}]")]
    OutOfRange {
        /// Field name.
        name: &'static str,
        /// Offending value.
        value: f64,
        /// Lower bound.
        min: f64,
        /// Upper bound.
        max: f64,
    },
    /// Parameters inconsistent with each other.
    #[error("inconsistent parameters: {0}")]
    Inconsistent(&'static str),
    /// The switching law could not be built (e.g. A_0 not Hurwitz).
    #[error("switching law: {0}")]
    Switching(#[from] SwitchingError),
    /// Unknown `--strategy` name.
    #[error("unknown strategy {0:?} (expected {expected})", expected = StrategyKind::expected_names())]
    UnknownStrategy(String),
}

/// The speed controller: one [`tick`](Self::tick) per control period.
#[derive(Debug, Clone)]
pub struct SpeedController {
    params: SpeedParams,
    kind: StrategyKind,
    pid: Pid,
    law: Option<SwitchingLaw>,
    u_com_mps: f64,
    started: bool,
    last: SpeedOutput,
    rejected_ticks: u64,
}

impl SpeedController {
    /// A controller whose switching law follows the decomposition reading of (22)–(27)
    /// ([`switching`] module docs) around the closed loop of the default [`LinearPlant`] at
    /// SPD_CRUISE. The companion uses [`with_closed_loop`](Self::with_closed_loop) with the observer
    /// model's linearisation instead ([`switching::closed_loop_from_model`]).
    pub fn new(params: SpeedParams, kind: StrategyKind) -> Result<Self, SpeedError> {
        let a0 = LinearPlant::default().closed_loop(params.spd_cruise_mps);
        Self::with_closed_loop(params, kind, &a0)
    }

    /// The decomposition reading around a given closed loop A_0 (SI χ coordinates): A_i =
    /// [`switching::decomposed_matrices`], forms on χ̃ = χ ./ [`switching::chi_scale`], the rule
    /// `sw_rule` with the tie band `sw_tie`. Fails on invalid parameters or when A_0 is not Hurwitz.
    pub fn with_closed_loop(params: SpeedParams, kind: StrategyKind, a0: &Mat5) -> Result<Self, SpeedError> {
        params.validate()?;
        let law = match kind {
            StrategyKind::Switching | StrategyKind::SwitchingPreview => {
                let w = [params.w_lever, params.w_vertical, params.w_kept];
                let scale = switching::chi_scale(&params);
                Some(
                    SwitchingLaw::new(switching::decomposed_matrices(a0, &scale, w), w, params.dwell_s)?
                        .with_scale(scale)?
                        .with_rule(switching::SwitchRule::from_param(params.sw_rule), params.sw_tie)?,
                )
            }
            _ => None,
        };
        Self::build(params, kind, law)
    }

    /// The coupled reading, not the one in force (kept for comparison and its tests): A_i from
    /// `plant` with each strategy's f-slope closed through the speed dependence of its plane
    /// ([`switching::strategy_matrices`]), χ unscaled, (27) as printed, no tie band.
    pub fn with_plant(params: SpeedParams, kind: StrategyKind, plant: &LinearPlant) -> Result<Self, SpeedError> {
        params.validate()?;
        let law = match kind {
            StrategyKind::Switching | StrategyKind::SwitchingPreview => Some(SwitchingLaw::new(
                switching::strategy_matrices(plant, &params),
                [params.w_lever, params.w_vertical, params.w_kept],
                params.dwell_s,
            )?),
            _ => None,
        };
        Self::build(params, kind, law)
    }

    /// A switching controller from explicit A_i (unscaled χ), with the rule `sw_rule` and the tie
    /// band `sw_tie` of `params`.
    pub fn with_matrices(params: SpeedParams, a: [Mat5; switching::N_STRATEGIES]) -> Result<Self, SpeedError> {
        params.validate()?;
        let law = SwitchingLaw::new(a, [params.w_lever, params.w_vertical, params.w_kept], params.dwell_s)?
            .with_rule(switching::SwitchRule::from_param(params.sw_rule), params.sw_tie)?;
        Self::build(params, StrategyKind::Switching, Some(law))
    }

    fn build(params: SpeedParams, kind: StrategyKind, law: Option<SwitchingLaw>) -> Result<Self, SpeedError> {
        let pid = Pid::new(
            params.kp_n_per_mps,
            params.ki_n_per_m,
            params.kd_n_per_mps2,
            params.d_filter_s,
            params.thrust_min_n,
            params.thrust_max_n,
        );
        let u_com_mps = kept::clamp_command(params.spd_cruise_mps, params.u_min_mps, params.u_max_mps);
        let strategy = match kind {
            StrategyKind::Switching | StrategyKind::SwitchingPreview => Strategy::LeverPlane,
            StrategyKind::Pid => Strategy::PidCruise,
            StrategyKind::Thrust => Strategy::ThrustKept,
        };
        let last = SpeedOutput { thrust_n: 0.0, u_com_mps, strategy, switched: false };
        Ok(Self { params, kind, pid, law, u_com_mps, started: false, last, rejected_ticks: 0 })
    }

    /// One control tick. `dt_s` is the time since the previous tick from the vehicle's timestamps.
    ///
    /// A tick with a non-finite input or a dt that is not finite and > 0 changes no state, is
    /// counted in [`rejected_ticks`](Self::rejected_ticks) and returns the previous output (with
    /// `switched = false`). A dt above `max_dt_s` is integrated as `max_dt_s`.
    pub fn tick(&mut self, input: &SpeedInput, dt_s: f64) -> SpeedOutput {
        self.tick_ahead(input, &Ahead::default(), dt_s)
    }

    /// [`tick`](Self::tick) with what is ahead: under `switching-preview` the switching state χ
    /// and the strategies see [`Ahead::apply`]`(input)`; the speed error and the PID keep the
    /// measured û. Every other kind ignores `ahead`.
    pub fn tick_ahead(&mut self, input: &SpeedInput, ahead: &Ahead, dt_s: f64) -> SpeedOutput {
        if !(dt_s.is_finite() && dt_s > 0.0 && input.is_finite()) {
            self.rejected_ticks += 1;
            return SpeedOutput { switched: false, ..self.last };
        }
        let dt = dt_s.min(self.params.max_dt_s);
        let p = &self.params;
        if !self.started {
            // bumpless start: the integral holds the cruise trim thrust
            self.pid.reset_to(p.thr_cruise_n, 0.0, 0.0);
            self.pid.clear_measurement();
            self.started = true;
        }
        let out = match self.kind {
            StrategyKind::Thrust => SpeedOutput {
                thrust_n: p.thr_cruise_n.clamp(p.thrust_min_n, p.thrust_max_n),
                u_com_mps: input.u_mps,
                strategy: Strategy::ThrustKept,
                switched: false,
            },
            StrategyKind::Pid => {
                self.u_com_mps = kept::clamp_command(p.spd_cruise_mps, p.u_min_mps, p.u_max_mps);
                let o = self.pid.update(self.u_com_mps, input.u_mps, dt);
                SpeedOutput { thrust_n: o.thrust_n, u_com_mps: self.u_com_mps, strategy: Strategy::PidCruise, switched: false }
            }
            StrategyKind::Switching | StrategyKind::SwitchingPreview => {
                let seen = if self.kind == StrategyKind::SwitchingPreview { ahead.apply(input) } else { *input };
                let input = &seen;
                let chi = Vec5::from([input.u_mps - self.u_com_mps, input.w_mps, input.q_radps, input.r_radps, input.theta_rad]);
                let (sigma, switched) = match self.law.as_mut() {
                    Some(law) => law.step(&chi, dt),
                    None => (2, false), // unreachable by construction; hold the speed
                };
                let strategy = Strategy::from_sigma_index(sigma);
                // the active strategy's increment, (13) / (17) / (20)
                let u_next = match strategy {
                    Strategy::LeverPlane => self.u_com_mps + lever::increment_mps(input.r_radps, p.m_yaw_dps, p.k1_mps2, dt),
                    Strategy::VerticalPlane => self.u_com_mps + vertical::increment_mps(input.w_mps, input.q_radps, input.theta_rad, p, dt),
                    _ => kept::kept_command(self.u_com_mps, p.u_min_mps, p.u_max_mps),
                };
                self.u_com_mps = kept::clamp_command(u_next, p.u_min_mps, p.u_max_mps);
                // the preview's envelope acts after σ: no strategy flies a turn faster than the cap
                // (eq. 20's u_min still bounds it below)
                if self.kind == StrategyKind::SwitchingPreview
                    && let Some(cap) = ahead.u_cap_mps.filter(|c| c.is_finite())
                {
                    self.u_com_mps = self.u_com_mps.min(cap.max(p.u_min_mps));
                }
                if self.kind == StrategyKind::SwitchingPreview
                    && let Some(floor) = ahead.u_floor_mps.filter(|f| f.is_finite())
                {
                    self.u_com_mps = self.u_com_mps.max(floor.min(p.u_max_mps));
                }
                // (15)/(19)/(21): e(t) = u_com(t+1) − û(t), then (16)
                let o = self.pid.update(self.u_com_mps, input.u_mps, dt);
                SpeedOutput { thrust_n: o.thrust_n, u_com_mps: self.u_com_mps, strategy, switched }
            }
        };
        self.last = out;
        out
    }

    /// The parameters in force.
    pub fn params(&self) -> &SpeedParams {
        &self.params
    }
    /// Which controller runs.
    pub fn kind(&self) -> StrategyKind {
        self.kind
    }
    /// Current speed command, m/s.
    pub fn u_com_mps(&self) -> f64 {
        self.u_com_mps
    }
    /// Number of strategy switches so far (0 for the baselines).
    pub fn switches(&self) -> u64 {
        self.law.as_ref().map_or(0, |l| l.switches())
    }
    /// The switching law (None for the baselines).
    pub fn law(&self) -> Option<&SwitchingLaw> {
        self.law.as_ref()
    }
    /// Ticks rejected for a non-finite input or a bad dt.
    pub fn rejected_ticks(&self) -> u64 {
        self.rejected_ticks
    }
    /// The last output.
    pub fn last_output(&self) -> SpeedOutput {
        self.last
    }
}

#[cfg(test)]
mod tests;
