//! Running the jobs: one worker thread per core, each taking the next job and running its mission
//! to the end on its own thread ([`crate::runner::run_mission`]; over the in-memory link a mission
//! is single-threaded, so N workers use N cores). Finished rows go to the caller's thread, which
//! appends them to `runs.csv` at once. A failed run — an error, a simulated-time timeout, even a
//! panic — becomes a failed row with its reason; the campaign goes on.

use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use super::CampaignError;
use super::plan::{Expanded, Job};
use super::rows::Row;
use crate::runner::{Perturbation, RunSpec, Transport, run_mission};

/// Simulated seconds a run is expected to take (for the progress bar only).
fn expected_s(e: &Expanded, job: &Job, path_m: f64) -> f64 {
    path_m / e.configs[job.config].spd_cruise_mps.max(0.5) + crate::report::metrics::SURFACING_CAP_S
}

/// The mission of one job.
pub fn spec(e: &Expanded, job: &Job, transport: Transport) -> RunSpec {
    let p = &e.plan;
    let c = &e.configs[job.config];
    let mut s = RunSpec::new(c.strategy, e.mission_items.clone(), p.mission.display().to_string());
    s.name = job.key.clone();
    s.params_file = p.params.clone();
    s.overrides = c.overrides.clone();
    s.vehicle = p.vehicle.clone();
    s.gains = p.gains.clone();
    s.observer = c.observer;
    s.observer_options = c.observer_options;
    s.seed = job.cond.seed;
    s.truth_sensors = p.truth_sensors;
    s.current = auv_sitl::plant::Current {
        speed_mps: job.cond.current_mps,
        direction_rad: job.cond.current_dir_deg.to_radians(),
        vertical_mps: 0.0,
    };
    s.perturbation = p.perturbation.as_ref().map(|q| Perturbation { seed: job.cond.seed, rel: q.rel });
    s.transport = transport;
    s.timeout_s = p.timeout_s;
    s.log_hz = p.log_hz;
    // the observer's RMS error needs the estimates; 1 Hz (the default) is plenty for an RMS over
    // ~50 min; a DVL plan may ask for more (its dropouts are a minute long)
    s.estimates_hz = e.estimates_hz;
    s.plant_form = e.plant_form;
    if let Some(d) = &p.dvl {
        s.dvl = Some(auv_sitl::sensors::dvl::DvlConfig {
            max_range_m: d.max_range_m,
            dropouts: if c.dropouts { e.schedules.get(&job.cond.seed).cloned().unwrap_or_default() } else { Vec::new() },
            water_track: c.estimator.is_some_and(|est| est.water_track),
            ..Default::default()
        });
    }
    s.out_dir = None;
    s.tlog = false;
    s
}

/// The row of `job` before it has run: the fields its key determines, `failed` with no metrics (what
/// a row read back from `runs.csv` is checked against).
pub fn expected_row(e: &Expanded, job: &Job) -> Row {
    let c = &e.configs[job.config];
    Row {
        key: job.key.clone(),
        config: c.label.clone(),
        strategy: c.strategy.name(),
        seed: job.cond.seed,
        current_mps: job.cond.current_mps,
        current_dir_deg: job.cond.current_dir_deg,
        spd_cruise_mps: c.spd_cruise_mps,
        thr_cruise_n: c.thr_cruise_n,
        perturbation_rel: e.plan.perturbation.as_ref().map_or(0.0, |p| p.rel),
        ok: false,
        reason: String::new(),
        values: vec![None; super::rows::metrics(e.has_dvl()).len()],
    }
}

fn row(e: &Expanded, job: &Job, result: Result<crate::runner::RunOutput, String>) -> Row {
    let mut r = expected_row(e, job);
    match result {
        Ok(out) => {
            r.ok = true;
            // an undefined metric is an empty field, never inf or NaN (which `runs.csv` refuses)
            r.values = out.metrics.values().into_iter().map(|v| v.filter(|x| x.is_finite())).collect();
            if e.has_dvl() {
                let f = super::dvl::figures(&out.truth, &out.estimates, job.cond.current_mps, job.cond.current_dir_deg);
                r.values.extend(f.values());
            }
        }
        Err(reason) => r.reason = reason,
    }
    r
}

/// What a run cost: not part of its row (it depends on the machine and, for the stop time, on the
/// ground station's receipt of telemetry), written to `timing.csv`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Timing {
    pub wall_s: f64,
    /// Simulated time at which the runner stopped the run.
    pub sim_s: f64,
}

/// Runs `todo` on `workers` threads; `sink` gets each finished row and its timing, in the order
/// they finish.
pub fn run_jobs(
    e: &Expanded,
    todo: &[&Job],
    workers: usize,
    transport: Transport,
    quiet: bool,
    sink: &mut dyn FnMut(Row, Timing) -> Result<(), CampaignError>,
) -> Result<(), CampaignError> {
    if todo.is_empty() {
        return Ok(());
    }
    let workers = workers.clamp(1, todo.len());
    let path_m = super::path_length_m(e);
    let total_s: f64 = todo.iter().map(|j| expected_s(e, j, path_m)).sum();
    let bar = if quiet { indicatif::ProgressBar::hidden() } else { indicatif::ProgressBar::new(total_s.ceil() as u64) };
    bar.set_style(
        indicatif::ProgressStyle::with_template("{elapsed_precise} [{bar:40}] {pos}/{len} s simulated ({per_sec}, eta {eta})  {msg}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    let next = AtomicUsize::new(0);
    // simulated ms done by the finished runs, and by each worker's run in progress
    let done_ms = AtomicU64::new(0);
    let current_ms: Vec<AtomicU64> = (0..workers).map(|_| AtomicU64::new(0)).collect();
    let (tx, rx) = mpsc::channel::<(Row, Timing)>();
    let mut first_err = None;
    let mut finished = 0usize;
    let mut failed = 0usize;
    std::thread::scope(|scope| {
        for w in 0..workers {
            let (tx, next, done_ms, current_ms) = (tx.clone(), &next, &done_ms, &current_ms);
            scope.spawn(move || {
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    let Some(job) = todo.get(i) else { break };
                    let s = spec(e, job, transport);
                    let t0 = Instant::now();
                    let progress = |sim_s: f64| current_ms[w].store((sim_s * 1e3) as u64, Ordering::Relaxed);
                    let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| run_mission(&s, &progress)));
                    let result = match result {
                        Ok(Ok(out)) => Ok(out),
                        Ok(Err(err)) => Err(err.to_string()),
                        Err(p) => Err(format!(
                            "panicked: {}",
                            p.downcast_ref::<String>().map(String::as_str).or_else(|| p.downcast_ref::<&str>().copied()).unwrap_or("?")
                        )),
                    };
                    let sim_s = result.as_ref().map_or(0.0, |o| o.manifest.sim_time_s);
                    let r = row(e, job, result);
                    done_ms.fetch_add((sim_s * 1e3) as u64, Ordering::Relaxed);
                    current_ms[w].store(0, Ordering::Relaxed);
                    if tx.send((r, Timing { wall_s: t0.elapsed().as_secs_f64(), sim_s })).is_err() {
                        break;
                    }
                }
            });
        }
        drop(tx);
        loop {
            match rx.recv_timeout(Duration::from_millis(200)) {
                Ok((r, timing)) => {
                    finished += 1;
                    if !r.ok {
                        failed += 1;
                        bar.println(format!("{}: FAILED: {}", r.key, r.reason));
                    }
                    if let Err(err) = sink(r, timing) {
                        // stop handing out jobs; the ones running finish and are dropped
                        next.store(todo.len(), Ordering::Relaxed);
                        first_err.get_or_insert(err);
                    }
                    bar.set_message(format!("{finished}/{} runs, {failed} failed", todo.len()));
                }
                Err(mpsc::RecvTimeoutError::Timeout) => {}
                Err(mpsc::RecvTimeoutError::Disconnected) => break,
            }
            let ms = done_ms.load(Ordering::Relaxed) + current_ms.iter().map(|c| c.load(Ordering::Relaxed)).sum::<u64>();
            bar.set_position(ms / 1000);
        }
    });
    bar.finish();
    first_err.map_or(Ok(()), Err)
}
