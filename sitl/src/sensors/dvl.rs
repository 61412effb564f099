//! The DVL as an instrument of its own: body-frame velocity over ground at its own ping rate, bottom
//! lock within its altitude range and outside scheduled dropout episodes, and what the autopilot's
//! velocity becomes while the lock is lost (IMU dead reckoning).
//!
//! # Pings
//! One ping on the first control tick at or after each multiple of the period `1/rate_hz` of
//! simulated time: ping index k(t) = ⌊t_µs · rate_hz / 10⁶⌋, a ping whenever k changes, so t = 0
//! always pings and at the default 5 Hz over 50 Hz control every 10th tick pings, exactly at the
//! multiples of 200 ms. A ping's velocity is the body-frame measurement of the tick it falls on,
//! `u·(1 + k_s) + b + N(0, σ²)` per axis ([`super::Sensors::measure`]: the scale bias k_s, offset
//! b and noise σ of [`super::SensorNoise`], drawn from the main stream as before), the very numbers
//! the 50 Hz NED velocity of that tick is rotated from: the pings and the autopilot's velocity are one
//! instrument. The lock state is the ping's and is held until the next ping (an INS learns of a lost
//! lock from the pings that fail).
//!
//! # Bottom lock
//! Locked when the altitude above the bottom, `bottom_depth_m − z`, is within
//! `[min_range_m, max_range_m]` and no dropout episode covers the ping's time. Defaults 0.7–90 m:
//! a 600 kHz Teledyne RDI Workhorse Navigator's bottom-track range (the same instrument as the noise
//! figures, `super` module docs); bottom depth 200 m, what Table 1 flies over (`docs/vehicle.md` §6).
//! Dropout episodes `(start_s, duration_s)` are lost bottom lock whatever the altitude (soft mud,
//! fish, aerated water under the hull): the schedule is given ([`DvlConfig::dropouts`]) or drawn
//! ([`random_dropouts`], `--dvl-dropouts random:3x60`).
//!
//! # Water track
//! With [`DvlConfig::water_track`] (default off, so runs without it are bit-identical to the
//! model before it), every ping also measures the velocity relative to a water layer below the
//! transducer, as ADCP-class DVLs (Teledyne RDI Workhorse, Nortek) do and fall back to when bottom
//! lock is lost: body-frame `(ν − Rᵀ v_c) + N(0, σ_wt²)` per axis, with v_c the layer's velocity.
//! The current here is uniform, so the layer moves with the vehicle's water (no shear). Valid
//! while the altitude is at least `min_range_m` (there is water below to profile), in dropout
//! episodes too: soft mud or fish that break bottom lock leave the water column readable. σ_wt
//! default 0.02 m/s: a single-ping water-track velocity is noisier than bottom track (ADCP
//! single-ping standard deviations are cm/s; our choice of figure, not a datasheet's). No bias:
//! the instrument's bias is the bottom track's ([`super::SensorBiases::dvl_mps`]), which the
//! figures of the water track do not include. Draws from their own stream ([`WATER_STREAM`]).
//!
//! # The autopilot's velocity without the DVL
//! While navigation is unaided (in an episode; out of range too when
//! [`DvlConfig::dead_reckon_out_of_range`]), the 50 Hz NED velocity is dead-reckoned from the IMU, as
//! a DVL-aided INS coasts: `v̂(t) = v̂(t_loss) + ∫ (a_true + b_acc + n_a) dt` with v̂(t_loss) the last
//! aided velocity, a_true the plant's true NED acceleration (the difference of its true NED velocity
//! between control ticks), b_acc a per-axis accelerometer bias drawn at each loss from N(0, σ_b²) and
//! n_a white noise. Figures, a tactical MEMS IMU of the Xsens MTi-G-710 class: **σ_b = 1 mg**
//! (9.81 mm/s²) per axis, the upper end of the 0.5–1 mg residual bias after alignment — the upper end
//! because this model has no separate tilt-error term, and 1 mg is also the gravity leakage of a
//! 0.057° level error; accelerometer noise density 60 µg/√Hz (the MTi-G-710 class figure, quoted from
//! memory of the datasheet, not re-checked here; ≈ 5 mm/s after 60 s, negligible next to the bias),
//! drawn per tick as `σ_d/√dt`. So 60 s without the DVL leaves ≈ 0.6 m/s of velocity error per
//! axis (1σ) and ≈ 18 m of extra dead-reckoning error; free-inertial MEMS drift is of that order.
//! The dead-reckoned position integrates this velocity as it integrates the aided one. When lock
//! returns the velocity snaps back to the DVL-aided one (an INS velocity reset); the position keeps
//! its drift. With `truth` sensors the velocity stays the plant's.
//!
//! While coasting, an external velocity (the companion's estimate, `docs/mavlink.md` §10.2) can be
//! fused into v̂ ([`super::aiding`]): the dead reckoning keeps the variance an unaided INS would
//! have, P(t) = σ_b² t² + σ_d² t per axis from P₀ at the loss, and a sample pulls v̂ by the Kalman
//! gain P/(P + R). The variance is bookkeeping only: without a sample no velocity changes.
//!
//! # Determinism
//! Every draw of this module comes from ChaCha8 streams of their own, seeded with the run's seed:
//! [`DVL_STREAM`] (the per-episode biases and the noise while coasting) and [`SCHEDULE_STREAM`]
//! (random schedules). The main sensor stream (stream 0) makes exactly the draws it made before, so a
//! run with no dropouts — and, by default, no range-driven dead reckoning — is bit-identical to the
//! model before the DVL had a lock.
//!
//! Default [`DvlConfig::dead_reckon_out_of_range`] = false: Table 1 starts at the surface over the
//! 200 m floor, out of the 90 m range for its first 182 s (the dive reaches 110 m), and flying that dead-reckoned would
//! change every default run; out of range the DVL then reports no lock (messages, truth log) while the
//! autopilot keeps the velocity over ground it always had (as if aided by a surface GPS fix or water
//! track). Set it for the physical behaviour.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal, StandardUniform};

/// ChaCha8 stream of the DVL model's draws while running (stream 0 is the main sensor stream).
pub const DVL_STREAM: u64 = 1;
/// ChaCha8 stream of [`random_dropouts`].
pub const SCHEDULE_STREAM: u64 = 2;
/// ChaCha8 stream of the water-track noise.
pub const WATER_STREAM: u64 = 3;
/// Default single-ping water-track noise, 1σ per axis [m/s] (module docs).
pub const WATER_NOISE_MPS: f64 = 0.02;
/// Default bottom depth [m]: the floor under Table 1 (`docs/vehicle.md` §6).
pub const DEFAULT_BOTTOM_DEPTH_M: f64 = 200.0;
/// Accelerometer residual bias, 1σ per axis [m/s²]: 1 mg (module docs).
pub const ACCEL_BIAS_MPS2: f64 = 1e-3 * super::G_MPS2;
/// Accelerometer noise density [m/s²/√Hz]: 60 µg/√Hz (module docs).
pub const ACCEL_NOISE_DENSITY: f64 = 60e-6 * super::G_MPS2;
/// Default window of `--dvl-dropouts random:NxD` [s]: Table 1's legs at 170 m (in range).
pub const RANDOM_WINDOW_S: (f64, f64) = (300.0, 3300.0);

/// The DVL's configuration (`[dvl]` of the vehicle file, `--dvl-dropouts`, or set directly).
#[derive(Debug, Clone, PartialEq)]
pub struct DvlConfig {
    /// Ping rate [Hz]; > 0 and at most the control rate. Default 5.
    pub rate_hz: f64,
    /// Bottom-track range [m]: lock needs min ≤ altitude ≤ max. Defaults 0.7, 90.
    pub min_range_m: f64,
    pub max_range_m: f64,
    /// Episodes of lost bottom lock, (start [s], duration [s]) of simulated time, in order and not
    /// overlapping. Default none.
    pub dropouts: Vec<(f64, f64)>,
    /// Out of range, the autopilot dead-reckons too (default false: module docs).
    pub dead_reckon_out_of_range: bool,
    /// Water track on every ping (module docs). Default false.
    pub water_track: bool,
    /// Water-track noise, 1σ per axis [m/s]; 0 … 1. Default [`WATER_NOISE_MPS`].
    pub water_noise_mps: f64,
}

impl Default for DvlConfig {
    fn default() -> Self {
        Self {
            rate_hz: 5.0,
            min_range_m: 0.7,
            max_range_m: 90.0,
            dropouts: Vec::new(),
            dead_reckon_out_of_range: false,
            water_track: false,
            water_noise_mps: WATER_NOISE_MPS,
        }
    }
}

/// A DVL setting that cannot be flown: the field, its value and why.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{field} = {value}: {reason}")]
pub struct DvlConfigError {
    pub field: String,
    pub value: String,
    pub reason: String,
}

fn bad(field: impl Into<String>, value: impl std::fmt::Display, reason: impl Into<String>) -> DvlConfigError {
    DvlConfigError { field: field.into(), value: value.to_string(), reason: reason.into() }
}

impl DvlConfig {
    /// The vehicle file's `[dvl]` table over the defaults (no table: the defaults).
    pub fn from_vehicle(v: &vehicle_file::VehicleFile) -> Self {
        let d = Self::default();
        match &v.dvl {
            None => d,
            Some(t) => Self {
                rate_hz: t.rate_hz.unwrap_or(d.rate_hz),
                min_range_m: t.min_range_m.unwrap_or(d.min_range_m),
                max_range_m: t.max_range_m.unwrap_or(d.max_range_m),
                dropouts: t.dropouts.clone(),
                dead_reckon_out_of_range: t.dead_reckon_out_of_range.unwrap_or(d.dead_reckon_out_of_range),
                water_track: t.water_track.unwrap_or(d.water_track),
                water_noise_mps: t.water_noise_mps.unwrap_or(d.water_noise_mps),
            },
        }
    }

    /// Checks every field (`control_hz`: the rate the pings are taken from).
    pub fn validate(&self, control_hz: u32) -> Result<(), DvlConfigError> {
        let r = self.rate_hz;
        if !(r.is_finite() && r > 0.0 && r <= f64::from(control_hz)) {
            return Err(bad("dvl.rate_hz", r, format!("must be > 0 and at most the control rate, {control_hz} Hz")));
        }
        if !(self.min_range_m.is_finite() && self.min_range_m >= 0.0) {
            return Err(bad("dvl.min_range_m", self.min_range_m, "must be finite and >= 0"));
        }
        if !(self.max_range_m.is_finite() && self.max_range_m > self.min_range_m && self.max_range_m <= 655.0) {
            return Err(bad(
                "dvl.max_range_m",
                self.max_range_m,
                format!("must exceed min_range_m ({}) and be at most 655 m (DISTANCE_SENSOR's u16 cm)", self.min_range_m),
            ));
        }
        if !(self.water_noise_mps.is_finite() && (0.0..=1.0).contains(&self.water_noise_mps)) {
            return Err(bad("dvl.water_noise_mps", self.water_noise_mps, "must be within 0 … 1 m/s"));
        }
        check_dropouts("dvl.dropouts", &self.dropouts)
    }

    /// Whether simulated time `t_s` is inside a dropout episode.
    pub fn in_dropout(&self, t_s: f64) -> bool {
        self.dropouts.iter().any(|&(s, d)| t_s >= s && t_s < s + d)
    }
}

/// Each episode finite, start ≥ 0, duration > 0, in order, not overlapping the one before.
pub fn check_dropouts(field: &str, eps: &[(f64, f64)]) -> Result<(), DvlConfigError> {
    let mut end_prev = f64::NEG_INFINITY;
    for (i, &(s, d)) in eps.iter().enumerate() {
        let f = format!("{field}[{i}]");
        let v = format!("[{s}, {d}]");
        if !(s.is_finite() && s >= 0.0) {
            return Err(bad(f, v, "start_s must be finite and >= 0"));
        }
        if !(d.is_finite() && d > 0.0 && (s + d).is_finite()) {
            return Err(bad(f, v, "duration_s must be finite and > 0"));
        }
        if s < end_prev {
            return Err(bad(
                f,
                v,
                format!("starts before the previous episode ends ({end_prev} s): episodes must be in order and not overlap"),
            ));
        }
        end_prev = s + d;
    }
    Ok(())
}

/// `n` non-overlapping episodes of `duration_s` each, uniformly placed in `window_s`, from the
/// [`SCHEDULE_STREAM`] of `seed`: n uniform offsets in the window's slack (its length less n·duration),
/// sorted, episode i starting at window start + offset_i + i·duration; starts rounded to the
/// millisecond.
pub fn random_dropouts(n: usize, duration_s: f64, window_s: (f64, f64), seed: u64) -> Result<Vec<(f64, f64)>, DvlConfigError> {
    let field = "--dvl-dropouts";
    if !(duration_s.is_finite() && duration_s > 0.0) {
        return Err(bad(field, duration_s, "the episode duration must be finite and > 0"));
    }
    let (w0, w1) = window_s;
    if !(w0.is_finite() && w1.is_finite() && w0 >= 0.0 && w1 > w0) {
        return Err(bad(field, format!("window {w0}-{w1}"), "the window must be finite, start >= 0 and end after it starts"));
    }
    let slack = (w1 - w0) - n as f64 * duration_s;
    if slack < 0.0 {
        return Err(bad(field, format!("{n}x{duration_s} in {w0}-{w1}"), "the episodes do not fit in the window"));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(SCHEDULE_STREAM);
    let mut offs: Vec<f64> = (0..n)
        .map(|_| {
            let u: f64 = StandardUniform.sample(&mut rng);
            u * slack
        })
        .collect();
    offs.sort_by(f64::total_cmp);
    // rounding down keeps each start at or after the previous end (the offsets are sorted)
    Ok(offs.iter().enumerate().map(|(i, o)| (((w0 + o + i as f64 * duration_s) * 1000.0).floor() / 1000.0, duration_s)).collect())
}

/// `--dvl-dropouts`: `none`, `START:DURATION,...` (seconds), `random:NxD` (n episodes of D s in
/// [`RANDOM_WINDOW_S`]) or `random:NxD@T0-T1`, drawn with `seed`. The result is validated.
pub fn parse_dropouts(text: &str, seed: u64) -> Result<Vec<(f64, f64)>, DvlConfigError> {
    let field = "--dvl-dropouts";
    let t = text.trim();
    if t.is_empty() || t == "none" {
        return Ok(Vec::new());
    }
    let num = |s: &str, what: &str| -> Result<f64, DvlConfigError> {
        s.trim().parse::<f64>().map_err(|_| bad(field, text, format!("{what} `{s}` is not a number")))
    };
    let eps = if let Some(spec) = t.strip_prefix("random:") {
        let (count, window) = match spec.split_once('@') {
            Some((c, w)) => {
                let (a, b) = w.split_once('-').ok_or_else(|| bad(field, text, "the window is T0-T1 (seconds)"))?;
                (c, (num(a, "window start")?, num(b, "window end")?))
            }
            None => (spec, RANDOM_WINDOW_S),
        };
        let (n, d) = count.split_once('x').ok_or_else(|| bad(field, text, "the random form is random:NxDURATION[@T0-T1]"))?;
        let n: usize = n.trim().parse().map_err(|_| bad(field, text, format!("episode count `{n}` is not a whole number")))?;
        if n > 1000 {
            return Err(bad(field, text, "at most 1000 episodes"));
        }
        random_dropouts(n, num(d, "duration")?, window, seed)?
    } else {
        t.split(',')
            .map(|ep| {
                let (s, d) = ep.split_once(':').ok_or_else(|| bad(field, text, format!("episode `{ep}` is not START:DURATION")))?;
                Ok((num(s, "start")?, num(d, "duration")?))
            })
            .collect::<Result<Vec<_>, DvlConfigError>>()?
    };
    check_dropouts(field, &eps)?;
    Ok(eps)
}

/// One ping.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DvlPing {
    /// Simulated time of the ping [µs].
    pub time_us: u64,
    /// Bottom lock.
    pub locked: bool,
    /// Measured velocity over ground in body FRD axes [m/s]; NaN when not locked.
    pub vel_body_mps: [f64; 3],
    /// Water track on: the measured velocity relative to the water layer in body FRD axes [m/s],
    /// None when off or with no water below to profile.
    pub water_vel_body_mps: Option<[f64; 3]>,
    /// True altitude above the bottom [m].
    pub altitude_m: f64,
    /// Lock re-acquisitions so far (wrapping).
    pub reset_counter: u8,
}

/// The DVL's state in a run: lock, pings, and the dead-reckoned velocity while unaided.
#[derive(Debug, Clone)]
pub(super) struct Dvl {
    cfg: DvlConfig,
    bottom_depth_m: f64,
    /// Truth sensors: no draws, the velocity stays the plant's.
    truth: bool,
    rng: ChaCha8Rng,
    /// The water-track noise ([`WATER_STREAM`]).
    water_rng: ChaCha8Rng,
    last_k: Option<i64>,
    locked: bool,
    aided: bool,
    reset_counter: u8,
    ping: Option<DvlPing>,
    /// Coasting: the dead-reckoned NED velocity and this episode's accelerometer bias.
    ins_vel: [f64; 3],
    ins_bias: [f64; 3],
    prev_true_ned: Option<[f64; 3]>,
    /// The velocity the last tick reported (v̂(t_loss) at a loss).
    last_out: Option<[f64; 3]>,
    /// Coasting: the variance of the dead-reckoned velocity per NED axis [(m/s)²] and the time since
    /// the loss [s], for the fusion of an aiding velocity ([`super::aiding`]). Bookkeeping only:
    /// without an aiding sample they change no velocity.
    ins_var: [f64; 3],
    coast_s: f64,
}

impl Dvl {
    pub(super) fn new(cfg: DvlConfig, bottom_depth_m: f64, seed: u64, truth: bool) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(DVL_STREAM);
        let mut water_rng = ChaCha8Rng::seed_from_u64(seed);
        water_rng.set_stream(WATER_STREAM);
        Dvl {
            cfg,
            bottom_depth_m,
            truth,
            rng,
            water_rng,
            last_k: None,
            locked: true,
            aided: true,
            reset_counter: 0,
            ping: None,
            ins_vel: [0.0; 3],
            ins_bias: [0.0; 3],
            prev_true_ned: None,
            last_out: None,
            ins_var: [super::aiding::P0; 3],
            coast_s: 0.0,
        }
    }

    pub(super) fn config(&self) -> &DvlConfig {
        &self.cfg
    }
    pub(super) fn bottom_depth_m(&self) -> f64 {
        self.bottom_depth_m
    }
    pub(super) fn locked(&self) -> bool {
        self.locked
    }
    pub(super) fn aided(&self) -> bool {
        self.aided
    }
    pub(super) fn last_ping(&self) -> Option<&DvlPing> {
        self.ping.as_ref()
    }

    /// One control tick: a ping if one is due (lock from the true depth `z_m`, velocity `body`; with
    /// water track, `water_body` the true body velocity relative to the water), then
    /// the NED velocity the autopilot gets — `aided` (the DVL rotated to NED) while aided, else the
    /// dead-reckoned one (`true_ned`: the plant's true NED velocity now). Truth sensors: no draws,
    /// the velocity stays `aided` (which is then the plant's).
    #[allow(clippy::too_many_arguments)]
    pub(super) fn tick(
        &mut self,
        time_us: u64,
        dt_s: f64,
        z_m: f64,
        body: [f64; 3],
        water_body: [f64; 3],
        aided: [f64; 3],
        true_ned: [f64; 3],
    ) -> [f64; 3] {
        let truth = self.truth;
        let k = ((time_us as f64) * self.cfg.rate_hz / 1e6).floor() as i64;
        if self.last_k != Some(k) {
            self.last_k = Some(k);
            let altitude_m = self.bottom_depth_m - z_m;
            let in_range = altitude_m >= self.cfg.min_range_m && altitude_m <= self.cfg.max_range_m;
            let in_episode = self.cfg.in_dropout(time_us as f64 * 1e-6);
            let locked = in_range && !in_episode;
            if locked && !self.locked {
                self.reset_counter = self.reset_counter.wrapping_add(1);
            }
            self.locked = locked;
            let aided_now = !(in_episode || (self.cfg.dead_reckon_out_of_range && !in_range));
            if self.aided && !aided_now && !truth {
                // the INS starts coasting from the last aided velocity, with this episode's bias
                self.ins_vel = self.last_out.unwrap_or(aided);
                let n = &mut || ACCEL_BIAS_MPS2 * gauss(&mut self.rng);
                self.ins_bias = [n(), n(), n()];
                self.ins_var = [super::aiding::P0; 3];
                self.coast_s = 0.0;
            }
            self.aided = aided_now;
            let water_vel_body_mps = (self.cfg.water_track && altitude_m >= self.cfg.min_range_m).then(|| {
                let sd = if truth { 0.0 } else { self.cfg.water_noise_mps };
                water_body.map(|v| v + sd * gauss(&mut self.water_rng))
            });
            self.ping = Some(DvlPing {
                time_us,
                locked,
                vel_body_mps: if locked { body } else { [f64::NAN; 3] },
                water_vel_body_mps,
                altitude_m,
                reset_counter: self.reset_counter,
            });
        }
        let out = if self.aided || truth {
            aided
        } else {
            if let Some(prev) = self.prev_true_ned
                && dt_s.is_finite()
                && dt_s > 0.0
            {
                let sd = ACCEL_NOISE_DENSITY / dt_s.sqrt();
                for i in 0..3 {
                    let a = (true_ned[i] - prev[i]) / dt_s + self.ins_bias[i] + sd * gauss(&mut self.rng);
                    self.ins_vel[i] += a * dt_s;
                }
                // P(t) = σ_b² t² + σ_d² t of an unaided INS, advanced by one tick (`super::aiding`)
                let t0 = self.coast_s;
                self.coast_s += dt_s;
                let dp = ACCEL_BIAS_MPS2 * ACCEL_BIAS_MPS2 * (self.coast_s * self.coast_s - t0 * t0)
                    + ACCEL_NOISE_DENSITY * ACCEL_NOISE_DENSITY * dt_s;
                self.ins_var.iter_mut().for_each(|p| *p += dp);
            }
            self.ins_vel
        };
        self.prev_true_ned = Some(true_ned);
        self.last_out = Some(out);
        out
    }
}

impl Dvl {
    /// An aiding velocity `z` (NED, variances `r`) for the dead reckoning: fused while coasting
    /// ([`super::aiding::fuse`]), unused while the velocity is DVL-aided or the sensors are truth.
    pub(super) fn aid(&mut self, z: [f64; 3], r: [f64; 3]) -> Result<super::aiding::AidOutcome, super::aiding::AidRejection> {
        if self.aided || self.truth {
            return Ok(super::aiding::AidOutcome::Unused);
        }
        super::aiding::fuse(&mut self.ins_vel, &mut self.ins_var, z, r)
    }

    /// Coasting: the dead-reckoned velocity's variances [(m/s)²] (None while aided).
    pub(super) fn ins_variance(&self) -> Option<[f64; 3]> {
        (!self.aided && !self.truth).then_some(self.ins_var)
    }
}

fn gauss(rng: &mut ChaCha8Rng) -> f64 {
    StandardNormal.sample(rng)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn schedules_parse_and_bad_ones_name_the_episode() {
        assert_eq!(parse_dropouts("300:60,900:60,1500:60", 1), Ok(vec![(300.0, 60.0), (900.0, 60.0), (1500.0, 60.0)]));
        assert_eq!(parse_dropouts("none", 1), Ok(vec![]));
        assert_eq!(parse_dropouts(" 10.5:2 ", 1), Ok(vec![(10.5, 2.0)]));
        let e = parse_dropouts("300:60,320:60", 1).unwrap_err();
        assert_eq!((e.field.as_str(), e.value.as_str()), ("--dvl-dropouts[1]", "[320, 60]"), "{e}");
        assert!(e.reason.contains("overlap"), "{e}");
        let e = parse_dropouts("-1:60", 1).unwrap_err();
        assert_eq!(e.field, "--dvl-dropouts[0]");
        let e = parse_dropouts("5:0", 1).unwrap_err();
        assert!(e.reason.contains("duration_s"), "{e}");
        assert!(parse_dropouts("NaN:5", 1).unwrap_err().reason.contains("start_s"));
        assert!(parse_dropouts("5:inf", 1).is_err());
        assert!(parse_dropouts("300-60", 1).unwrap_err().reason.contains("START:DURATION"));
        assert!(parse_dropouts("a:60", 1).unwrap_err().reason.contains("not a number"));
        assert!(parse_dropouts("random:3", 1).is_err());
        assert!(parse_dropouts("random:50x100", 1).unwrap_err().reason.contains("do not fit"));
        assert!(parse_dropouts("random:2x60@100", 1).is_err());
    }

    #[test]
    fn random_schedules_are_seeded_in_the_window_and_disjoint() {
        let a = parse_dropouts("random:3x60", 7).unwrap();
        assert_eq!(a, parse_dropouts("random:3x60", 7).unwrap(), "same seed, same schedule");
        assert_ne!(a, parse_dropouts("random:3x60", 8).unwrap());
        assert_eq!(a.len(), 3);
        for seed in 0..200 {
            let eps = parse_dropouts("random:5x60@100-1000", seed).unwrap();
            check_dropouts("x", &eps).unwrap();
            assert!(eps.iter().all(|&(s, d)| s >= 100.0 && s + d <= 1000.0 + 1e-9 && d == 60.0), "{eps:?}");
        }
        // exactly full: back to back
        let eps = random_dropouts(2, 50.0, (0.0, 100.0), 3).unwrap();
        assert_eq!(eps, vec![(0.0, 50.0), (50.0, 50.0)]);
    }

    #[test]
    fn config_validation_names_the_field() {
        let ok = DvlConfig::default();
        assert_eq!(ok.validate(50), Ok(()));
        let field = |c: DvlConfig| c.validate(50).unwrap_err().field;
        assert_eq!(field(DvlConfig { rate_hz: 0.0, ..ok.clone() }), "dvl.rate_hz");
        assert_eq!(field(DvlConfig { rate_hz: 51.0, ..ok.clone() }), "dvl.rate_hz");
        assert_eq!(field(DvlConfig { rate_hz: f64::NAN, ..ok.clone() }), "dvl.rate_hz");
        assert_eq!(field(DvlConfig { min_range_m: -0.1, ..ok.clone() }), "dvl.min_range_m");
        assert_eq!(field(DvlConfig { min_range_m: 90.0, ..ok.clone() }), "dvl.max_range_m");
        assert_eq!(field(DvlConfig { dropouts: vec![(10.0, 5.0), (14.0, 1.0)], ..ok.clone() }), "dvl.dropouts[1]");
        assert_eq!(field(DvlConfig { dropouts: vec![(f64::NAN, 5.0)], ..ok.clone() }), "dvl.dropouts[0]");
        assert_eq!(field(DvlConfig { water_noise_mps: -0.01, ..ok.clone() }), "dvl.water_noise_mps");
        assert_eq!(field(DvlConfig { water_noise_mps: f64::INFINITY, ..ok.clone() }), "dvl.water_noise_mps");
        assert!(DvlConfig { rate_hz: 50.0, ..ok }.validate(50).is_ok());
    }

    #[test]
    fn water_track_is_relative_to_the_water_in_episodes_too_and_off_by_default() {
        let ping_at = |d: &mut Dvl, k: u64, z: f64| {
            tick_at(d, k, z);
            *d.last_ping().unwrap()
        };
        let mut off = Dvl::new(DvlConfig::default(), 200.0, 1, false);
        assert_eq!(ping_at(&mut off, 0, 150.0).water_vel_body_mps, None, "off by default");
        let cfg = DvlConfig { water_track: true, dropouts: vec![(1.0, 1.0)], ..DvlConfig::default() };
        let mut d = Dvl::new(cfg.clone(), 200.0, 1, false);
        let mut e = Vec::new();
        for k in (0..5000u64).step_by(10) {
            let p = ping_at(&mut d, k, 150.0);
            let w = p.water_vel_body_mps.expect("valid at 50 m altitude, locked or not");
            if (50..100).contains(&k) {
                assert!(!p.locked, "in the episode the bottom track is lost, the water track is not");
            }
            e.push(w[0] - 0.75);
        }
        let n = e.len() as f64;
        let mean = e.iter().sum::<f64>() / n;
        let sd = (e.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt();
        assert!(mean.abs() < 0.004 && (sd / WATER_NOISE_MPS - 1.0).abs() < 0.1, "mean {mean}, σ {sd}");
        // no water below the transducer to profile: none; truth sensors: exact
        assert_eq!(ping_at(&mut Dvl::new(cfg.clone(), 200.0, 1, false), 0, 199.5).water_vel_body_mps, None);
        assert_eq!(ping_at(&mut Dvl::new(cfg, 200.0, 1, true), 0, 150.0).water_vel_body_mps, Some([0.75, 0.0, 0.0]));
    }

    fn tick_at(d: &mut Dvl, k: u64, z: f64) -> [f64; 3] {
        d.tick(k * 20_000, 0.02, z, [1.0, 0.0, 0.0], [0.75, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 0.0, 0.0])
    }

    #[test]
    fn pings_at_the_rate_lock_follows_range_and_episodes() {
        let cfg = DvlConfig { dropouts: vec![(2.0, 1.0)], ..DvlConfig::default() };
        let mut d = Dvl::new(cfg, 200.0, 1, false);
        let mut pings = Vec::new();
        for k in 0..250u64 {
            // 5 s at 50 Hz, at 150 m (50 m altitude)
            tick_at(&mut d, k, 150.0);
            if let Some(p) = d.last_ping()
                && p.time_us == k * 20_000
            {
                pings.push(*p);
            }
        }
        assert_eq!(pings.len(), 25, "5 Hz over 5 s");
        assert!(pings.iter().all(|p| p.time_us % 200_000 == 0));
        let locked: Vec<bool> = pings.iter().map(|p| p.locked).collect();
        // pings at 2.0, 2.2 … 2.8 s are in the episode [2, 3)
        assert_eq!(locked.iter().filter(|l| !**l).count(), 5);
        assert!(!locked[10] && !locked[14] && locked[9] && locked[15]);
        assert!(pings[12].vel_body_mps[0].is_nan());
        assert_eq!((pings[9].reset_counter, pings[15].reset_counter), (0, 1), "one re-acquisition");
        // out of range: too high (200 m altitude) and too low (0.5 m)
        let mut d = Dvl::new(DvlConfig::default(), 200.0, 1, false);
        tick_at(&mut d, 0, 0.0);
        assert!(!d.locked() && d.aided(), "out of range: no lock, but the default keeps the aided velocity");
        tick_at(&mut d, 10, 199.5);
        assert!(!d.locked());
        tick_at(&mut d, 20, 199.0);
        assert!(d.locked());
        assert!((d.last_ping().unwrap().altitude_m - 1.0).abs() < 1e-12);
        let mut d = Dvl::new(DvlConfig { dead_reckon_out_of_range: true, ..DvlConfig::default() }, 200.0, 1, false);
        tick_at(&mut d, 0, 0.0);
        assert!(!d.aided());
    }

    #[test]
    fn coasting_drifts_with_the_drawn_bias_and_snaps_back() {
        // constant true velocity: the coasted velocity is the start plus b·t plus the noise's walk
        let cfg = DvlConfig { dropouts: vec![(1.0, 60.0)], ..DvlConfig::default() };
        let mut d = Dvl::new(cfg, 200.0, 11, false);
        for k in 0..50 {
            assert_eq!(tick_at(&mut d, k, 150.0), [1.0, 0.0, 0.0]);
        }
        let mut v = [0.0; 3];
        for k in 50..3050 {
            v = tick_at(&mut d, k, 150.0);
        }
        // 3000 ticks, 60 s, of coasting
        let b = d.ins_bias;
        assert!(b.iter().all(|x| x.abs() > 0.0 && x.abs() < 5.0 * ACCEL_BIAS_MPS2), "{b:?}");
        for i in 0..3 {
            let want = [1.0, 0.0, 0.0][i] + b[i] * 60.0;
            assert!((v[i] - want).abs() < 0.02, "axis {i}: {} want {want}", v[i]);
        }
        assert!(!d.aided());
        assert_eq!(tick_at(&mut d, 3050, 150.0), [1.0, 0.0, 0.0], "61 s: lock back, velocity reset");
        assert!(d.aided() && d.locked());
    }
}
