//! `auvspeed campaign PLAN.toml`: Monte Carlo campaigns — strategies and a constant-speed frontier
//! crossed with seeds × currents (× optional plant perturbations) — judged against that frontier
//! with confidence intervals, the way the speed laws must be judged (one run per strategy cannot
//! separate them: across seeds the figures move more than any effect of speed or strategy).
//!
//! | file | concern |
//! |---|---|
//! | [`plan`] | `PLAN.toml`: checked in full before anything runs; configurations × conditions → jobs; `--shard K/N` |
//! | [`dvl`] | `[dvl]` and `estimators`: the DVL's dropout schedule, the estimators, their errors in `runs.csv` |
//! | `exec` | worker threads, one mission each ([`crate::runner`]), progress in simulated time; a failed run is a row |
//! | [`rows`] | `runs.csv`: a row per run, appended as it ends (resumable; deterministic, so shards merge exactly) |
//! | [`stats`] | means, Student-t intervals, interpolation on the frontier, verdicts |
//! | [`summary`] | `summary.md`: means ± CI, paired differences against the frontier at equal mission time |
//! | [`figures`] | each metric against mission time: the frontier as a band, each strategy a point with CI bars |
//!
//! Output folder (`--out`, default `out/campaign/<plan name>`): `plan.toml` (the plan as read; a
//! resumed or merged campaign must have the same), `runs.csv`, `timing.csv` (header `key,wall_s,sim_s`: key, wall seconds,
//! simulated seconds at stop, per run: what depends on the machine, kept apart), `summary.md`, `figures/`. Running the same command
//! again skips the runs already in `runs.csv` (`--retry-failed` runs the failed ones again).
//! `auvspeed campaign merge DIR… --out DIR` joins the folders of `--shard` runs.

pub mod dvl;
pub mod exec;
pub mod figures;
pub mod plan;
pub mod rows;
pub mod stats;
pub mod summary;

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::time::Instant;

use plan::{Expanded, Plan, PlanError, Shard};
use rows::Row;

use crate::runner::Transport;

#[derive(Debug, thiserror::Error)]
pub enum CampaignError {
    #[error(transparent)]
    Plan(#[from] PlanError),
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{0}")]
    Data(String),
    #[error(transparent)]
    Report(#[from] crate::report::ReportError),
    /// The output folder is being written by another campaign (or merge).
    #[error(
        "{dir}: in use by another campaign or merge (pid {pid}, lock {lock}); wait for it to end or use another --out",
        dir = dir.display(),
        lock = dir.join(LOCK_FILE).display()
    )]
    Busy { dir: PathBuf, pid: String },
    /// `--jobs` past [`max_jobs`].
    #[error(
        "--jobs {jobs}: at most {max} ({MAX_JOBS_PER_CORE} per core of the {cores} here); a worker is a mission on a core, more only share them"
    )]
    TooManyJobs { jobs: usize, max: usize, cores: usize },
}

/// The lock file of an output folder: held (an OS advisory lock, [`std::fs::File::try_lock`]) by the
/// campaign or merge writing the folder, released when it exits, however it exits; it holds the
/// writer's pid. A second writer is refused with [`CampaignError::Busy`].
pub const LOCK_FILE: &str = "campaign.lock";

/// Workers per core `--jobs` may ask for (a mission over the in-memory link is one thread).
pub const MAX_JOBS_PER_CORE: usize = 4;

/// The cores of this machine (2 when unknown).
fn cores() -> usize {
    std::thread::available_parallelism().map_or(2, |n| n.get())
}

/// The largest `--jobs`: [`MAX_JOBS_PER_CORE`] × the cores.
pub fn max_jobs() -> usize {
    MAX_JOBS_PER_CORE * cores()
}

/// An output folder locked by this process ([`LOCK_FILE`]) until dropped.
#[derive(Debug)]
pub struct FolderLock {
    _file: std::fs::File,
}

/// The pid written in a lock file ("unknown" when it cannot be read, or is not written yet).
fn lock_holder(f: &mut std::fs::File) -> String {
    use std::io::{Read, Seek};
    let mut s = String::new();
    let _ = f.rewind().and_then(|_| f.take(64).read_to_string(&mut s));
    let pid = s.trim();
    if pid.is_empty() || !pid.chars().all(|c| c.is_ascii_digit()) { "unknown".into() } else { pid.to_string() }
}

/// Takes `dir`'s lock for writing, or refuses: [`CampaignError::Busy`] with the holder's pid.
pub fn lock_folder(dir: &Path) -> Result<FolderLock, CampaignError> {
    use std::io::Write;
    let p = dir.join(LOCK_FILE);
    let mut f = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .open(&p)
        .map_err(|err| CampaignError::io(&p, err))?;
    match f.try_lock() {
        Ok(()) => {
            f.set_len(0).and_then(|_| writeln!(f, "{}", std::process::id())).map_err(|err| CampaignError::io(&p, err))?;
            Ok(FolderLock { _file: f })
        }
        Err(std::fs::TryLockError::WouldBlock) => Err(CampaignError::Busy { dir: dir.to_path_buf(), pid: lock_holder(&mut f) }),
        Err(std::fs::TryLockError::Error(err)) => Err(CampaignError::io(&p, err)),
    }
}

/// Refuses to read a shard folder another process is still writing (a shared lock on its
/// [`LOCK_FILE`], held only while reading; a folder without one was never locked).
fn check_not_busy(dir: &Path) -> Result<Option<std::fs::File>, CampaignError> {
    let p = dir.join(LOCK_FILE);
    let mut f = match std::fs::File::open(&p) {
        Ok(f) => f,
        Err(err) if err.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(err) => return Err(CampaignError::io(&p, err)),
    };
    match f.try_lock_shared() {
        Ok(()) => Ok(Some(f)),
        Err(std::fs::TryLockError::WouldBlock) => Err(CampaignError::Busy { dir: dir.to_path_buf(), pid: lock_holder(&mut f) }),
        Err(std::fs::TryLockError::Error(err)) => Err(CampaignError::io(&p, err)),
    }
}

/// What a campaign or merge did: the report printed, and what it lacks. `auvspeed campaign` exits
/// non-zero when a run failed or is missing ([`Report::complete`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Report {
    pub text: String,
    /// Failed rows in the folder (this shard's, for a shard).
    pub failed: usize,
    /// Runs of the plan (of this shard) without a row.
    pub missing: usize,
}

impl Report {
    pub fn complete(&self) -> bool {
        self.failed == 0 && self.missing == 0
    }
}

impl std::fmt::Display for Report {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.text)
    }
}

impl CampaignError {
    pub fn io(path: &Path, source: std::io::Error) -> Self {
        CampaignError::Io { path: path.to_path_buf(), source }
    }
}

/// `auvspeed campaign` options.
#[derive(Debug, Clone, clap::Args)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub struct CampaignArgs {
    #[command(subcommand)]
    pub command: Option<CampaignCommand>,
    /// The plan (e.g. params/campaigns/table2.toml).
    #[arg(required = true, value_name = "PLAN.toml")]
    pub plan: Option<PathBuf>,
    /// Output folder (default out/campaign/<plan name>, with -shard-K-of-N for a shard).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Missions run at the same time (default: the number of cores).
    #[arg(long, value_name = "N")]
    pub jobs: Option<usize>,
    /// Run only share K of N (1-based) of the jobs, for a batch engine; merge the folders afterwards.
    #[arg(long, value_name = "K/N")]
    pub shard: Option<Shard>,
    /// Run the failed runs of an earlier invocation again.
    #[arg(long)]
    pub retry_failed: bool,
    /// MAVLink transport between the vehicle, the companion and the ground station.
    #[arg(long, value_enum, default_value_t = Transport::Memory)]
    pub link: Transport,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
    /// Summary only (no figures).
    #[arg(long)]
    pub no_figures: bool,
}

#[derive(Debug, Clone, clap::Subcommand)]
pub enum CampaignCommand {
    /// Join the output folders of `--shard` runs of one plan into one folder, with its summary.
    Merge(MergeArgs),
}

#[derive(Debug, Clone, clap::Args)]
pub struct MergeArgs {
    /// The shards' output folders.
    #[arg(required = true, num_args = 1.., value_name = "DIR")]
    pub dirs: Vec<PathBuf>,
    /// The merged folder.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Summary only (no figures).
    #[arg(long)]
    pub no_figures: bool,
}

/// Length of the flown path [m] (progress estimates).
pub(crate) fn path_length_m(e: &Expanded) -> f64 {
    let home = auv_sitl::sim::DEFAULT_HOME;
    let first = usize::from(auv_sitl::autopilot::first_flown_seq(&e.mission_items));
    let pts: Vec<[f64; 3]> = e
        .mission_items
        .iter()
        .map(|it| {
            let n = home.item_ned(it);
            [n.north_m, n.east_m, n.down_m]
        })
        .collect();
    (first + 1..pts.len())
        .map(|i| ((pts[i][0] - pts[i - 1][0]).powi(2) + (pts[i][1] - pts[i - 1][1]).powi(2) + (pts[i][2] - pts[i - 1][2]).powi(2)).sqrt())
        .sum()
}

/// `plan.toml` of an output folder: written when new, compared when resuming or merging.
fn check_plan_file(dir: &Path, e: &Expanded) -> Result<(), CampaignError> {
    let p = dir.join("plan.toml");
    let canonical = e.plan.canonical();
    match auv_mavlink::input::read_capped_string(&p) {
        Ok(old) if old == canonical => Ok(()),
        Ok(_) => Err(CampaignError::Data(format!(
            "{}: the folder holds the runs of another plan (plan.toml differs); use another --out",
            dir.display()
        ))),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => std::fs::write(&p, canonical).map_err(|e| CampaignError::io(&p, e)),
        Err(e) => Err(CampaignError::io(&p, e)),
    }
}

/// The rows of `origin` (with their line numbers) checked against the plan and put in its order. A
/// row is refused, naming the file, line and field, when its key is not the plan's, when its key is
/// on an earlier line too, when a field the key determines (configuration, strategy, seed, current,
/// SPD_CRUISE, THR_CRUISE, perturbation) is not the plan's for that run, or when its status and
/// metrics disagree (an `ok` row with a reason, a `failed` row with metrics). Non-finite numbers
/// are refused when the row is read ([`rows::read_numbered`]).
fn checked_rows(e: &Expanded, rows: Vec<(usize, Row)>, origin: &Path) -> Result<Vec<Row>, CampaignError> {
    let order: BTreeMap<&str, usize> = e.jobs.iter().enumerate().map(|(i, j)| (j.key.as_str(), i)).collect();
    let mut first_line: BTreeMap<usize, usize> = BTreeMap::new();
    let mut keyed = Vec::with_capacity(rows.len());
    for (line, r) in rows {
        let at = |what: String| CampaignError::Data(format!("{}:{line}: {what}", origin.display()));
        let Some(&i) = order.get(r.key.as_str()) else {
            return Err(at(format!("run `{}` is not in the plan", r.key)));
        };
        if let Some(first) = first_line.insert(i, line) {
            return Err(at(format!(
                "run `{}` is on line {first} too: a run has one row (remove one, or the folder's runs.csv was edited)",
                r.key
            )));
        }
        let want = exec::expected_row(e, &e.jobs[i]);
        let fields: [(&str, String, String); 8] = [
            ("config", r.config.clone(), want.config.clone()),
            ("strategy", r.strategy.clone(), want.strategy.clone()),
            ("seed", r.seed.to_string(), want.seed.to_string()),
            ("current_mps", r.current_mps.to_string(), want.current_mps.to_string()),
            ("current_dir_deg", r.current_dir_deg.to_string(), want.current_dir_deg.to_string()),
            ("spd_cruise_mps", r.spd_cruise_mps.to_string(), want.spd_cruise_mps.to_string()),
            ("thr_cruise_n", r.thr_cruise_n.to_string(), want.thr_cruise_n.to_string()),
            ("perturbation_rel", r.perturbation_rel.to_string(), want.perturbation_rel.to_string()),
        ];
        if let Some((name, got, want)) = fields.iter().find(|(_, got, want)| got != want) {
            return Err(at(format!("field {name} of run `{}` is {got}, the plan's run has {want} (edited by hand?)", r.key)));
        }
        if r.ok && !r.reason.is_empty() {
            return Err(at(format!("field reason of run `{}`: an ok run has none", r.key)));
        }
        if !r.ok && r.values.iter().any(Option::is_some) {
            return Err(at(format!("run `{}` failed but has metrics", r.key)));
        }
        keyed.push((i, r));
    }
    keyed.sort_by_key(|(i, _)| *i);
    Ok(keyed.into_iter().map(|(_, r)| r).collect())
}

/// The header of `timing.csv` (nothing reads the file back: it is for people and scripts).
pub const TIMING_HEADER: &str = "key,wall_s,sim_s";

/// Opens `timing.csv` for appending, with [`TIMING_HEADER`] on its first line: a new file gets it,
/// a file of an older version (rows only) gets it put in front of its rows.
fn open_timing(path: &Path) -> Result<std::fs::File, CampaignError> {
    use std::io::Write;
    let old = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(err) if err.kind() == std::io::ErrorKind::NotFound => String::new(),
        Err(err) => return Err(CampaignError::io(path, err)),
    };
    if old.lines().next() != Some(TIMING_HEADER) {
        let sep = if old.is_empty() || old.ends_with('\n') { "" } else { "\n" };
        std::fs::write(path, format!("{TIMING_HEADER}\n{old}{sep}")).map_err(|err| CampaignError::io(path, err))?;
    }
    let mut f = std::fs::OpenOptions::new().append(true).open(path).map_err(|err| CampaignError::io(path, err))?;
    f.flush().map_err(|err| CampaignError::io(path, err))?;
    Ok(f)
}

/// summary.md and the figures of a folder's rows.
fn write_summary(dir: &Path, e: &Expanded, rows: &[Row], title: &str, no_figures: bool) -> Result<PathBuf, CampaignError> {
    let md = summary::markdown(e, rows, title);
    let p = dir.join("summary.md");
    std::fs::write(&p, &md).map_err(|err| CampaignError::io(&p, err))?;
    if !no_figures {
        figures::all(e, rows, &dir.join("figures"))?;
    }
    Ok(p)
}

/// Runs (or resumes) a campaign; returns a short report.
pub fn run_campaign(args: &CampaignArgs) -> Result<Report, CampaignError> {
    let Some(plan_path) = &args.plan else { return Err(CampaignError::Data("no plan given".into())) };
    let plan = Plan::load(plan_path)?;
    let stem = plan_path.file_stem().map_or_else(|| "campaign".to_string(), |s| s.to_string_lossy().into_owned());
    let out = args.out.clone().unwrap_or_else(|| {
        let name = match args.shard {
            Some(s) => format!("{stem}-shard-{}-of-{}", s.k, s.n),
            None => stem.clone(),
        };
        PathBuf::from("out/campaign").join(name)
    });
    run_plan(&plan, &plan_path.display().to_string(), &out, args)
}

/// Runs (or resumes) the campaign of `plan` into `out` (what `auvspeed campaign` does once it has
/// read the plan; `name` titles the summary). `args.plan` and `args.out` are not read.
pub fn run_plan(plan: &Plan, name: &str, out: &Path, args: &CampaignArgs) -> Result<Report, CampaignError> {
    let e = plan.expand()?;
    let workers = match args.jobs {
        Some(j) if j > max_jobs() => return Err(CampaignError::TooManyJobs { jobs: j, max: max_jobs(), cores: cores() }),
        Some(j) => j.max(1),
        None => cores(),
    };
    let out = out.to_path_buf();
    std::fs::create_dir_all(&out).map_err(|err| CampaignError::io(&out, err))?;
    let _lock = lock_folder(&out)?;
    check_plan_file(&out, &e)?;
    let runs_csv = out.join("runs.csv");
    let mut existing = checked_rows(&e, rows::read_numbered(&runs_csv, e.has_dvl())?, &runs_csv)?;
    if args.retry_failed {
        existing.retain(|r| r.ok);
    }
    let done: BTreeSet<String> = existing.iter().map(|r| r.key.clone()).collect();
    let todo: Vec<&plan::Job> = e
        .jobs
        .iter()
        .enumerate()
        .filter(|(i, j)| args.shard.is_none_or(|s| s.owns(*i)) && !done.contains(&j.key))
        .map(|(_, j)| j)
        .collect();
    let skipped = done.len();
    let mut appender = rows::Appender::open(&runs_csv, &existing, e.has_dvl())?;
    let timing_csv = out.join("timing.csv");
    let mut timing = open_timing(&timing_csv)?;
    let wall0 = Instant::now();
    let mut ran = 0usize;
    let mut sink = |r: Row, t: exec::Timing| -> Result<(), CampaignError> {
        use std::io::Write;
        appender.push(&r)?;
        writeln!(timing, "{},{:.3},{}", r.key, t.wall_s, t.sim_s).map_err(|err| CampaignError::io(&timing_csv, err))?;
        ran += 1;
        Ok(())
    };
    let result = exec::run_jobs(&e, &todo, workers, args.link, args.quiet, &mut sink);
    let wall_s = wall0.elapsed().as_secs_f64();
    // whatever happened, the finished rows are on disk; put them in plan order
    let all = checked_rows(&e, rows::read_numbered(&runs_csv, e.has_dvl())?, &runs_csv)?;
    rows::write_all(&runs_csv, &all, e.has_dvl())?;
    result?;
    let title = match args.shard {
        Some(s) => format!("{name} (shard {} of {})", s.k, s.n),
        None => name.to_string(),
    };
    let summary = write_summary(&out, &e, &all, &title, args.no_figures)?;
    let failed = all.iter().filter(|r| !r.ok).count();
    let keys: BTreeSet<&str> = all.iter().map(|r| r.key.as_str()).collect();
    let missing =
        e.jobs.iter().enumerate().filter(|(i, j)| args.shard.is_none_or(|s| s.owns(*i)) && !keys.contains(j.key.as_str())).count();
    let text = format!(
        "{ran} runs in {wall_s:.1} s wall on {workers} workers ({skipped} already done); {} of {} runs in {}, {failed} failed\nsummary: {}\n",
        all.len(),
        e.jobs.len(),
        runs_csv.display(),
        summary.display()
    );
    Ok(Report { text, failed, missing })
}

/// Joins shard folders of one plan.
pub fn merge(args: &MergeArgs) -> Result<Report, CampaignError> {
    std::fs::create_dir_all(&args.out).map_err(|err| CampaignError::io(&args.out, err))?;
    let _lock = lock_folder(&args.out)?;
    // the shards are read under a shared lock each: one still being written is refused
    let out_id = std::fs::canonicalize(&args.out).ok();
    let mut _shard_locks = Vec::new();
    for d in &args.dirs {
        if out_id.is_some() && std::fs::canonicalize(d).ok() == out_id {
            continue;
        }
        _shard_locks.push(check_not_busy(d)?);
    }
    let mut plan_text: Option<(String, &Path)> = None;
    for d in &args.dirs {
        let p = d.join("plan.toml");
        let text = auv_mavlink::input::read_capped_string(&p).map_err(|err| CampaignError::io(&p, err))?;
        match &plan_text {
            None => plan_text = Some((text, d)),
            Some((t, first)) if *t != text => {
                return Err(CampaignError::Data(format!(
                    "{} and {}: plan.toml differs (shards of different plans)",
                    first.display(),
                    d.display()
                )));
            }
            Some(_) => {}
        }
    }
    let Some((text, _)) = plan_text else { return Err(CampaignError::Data("no folders given".into())) };
    let plan = Plan::parse(&text)?;
    let e = plan.expand()?;
    let mut rows_by_key: BTreeMap<String, (Row, PathBuf)> = BTreeMap::new();
    for d in &args.dirs {
        let csv = d.join("runs.csv");
        for r in checked_rows(&e, rows::read_numbered(&csv, e.has_dvl())?, &csv)? {
            match rows_by_key.get(&r.key) {
                Some((old, from)) if *old != r => {
                    return Err(CampaignError::Data(format!("run `{}` differs between {} and {}", r.key, from.display(), d.display())));
                }
                Some(_) => {}
                None => {
                    rows_by_key.insert(r.key.clone(), (r, d.clone()));
                }
            }
        }
    }
    check_plan_file(&args.out, &e)?;
    let order: BTreeMap<&str, usize> = e.jobs.iter().enumerate().map(|(i, j)| (j.key.as_str(), i)).collect();
    let mut all: Vec<Row> = rows_by_key.into_values().map(|(r, _)| r).collect();
    all.sort_by_key(|r| order.get(r.key.as_str()).copied().unwrap_or(usize::MAX));
    let runs_csv = args.out.join("runs.csv");
    rows::write_all(&runs_csv, &all, e.has_dvl())?;
    let dirs: Vec<String> = args.dirs.iter().map(|d| d.display().to_string()).collect();
    let title = format!("{} merged ({})", args.out.display(), dirs.join(", "));
    let summary = write_summary(&args.out, &e, &all, &title, args.no_figures)?;
    let missing = e.jobs.len() - all.len();
    let failed = all.iter().filter(|r| !r.ok).count();
    let text = format!(
        "{} of {} runs merged into {} ({missing} missing, {failed} failed)\nsummary: {}\n",
        all.len(),
        e.jobs.len(),
        runs_csv.display(),
        summary.display()
    );
    Ok(Report { text, failed, missing })
}

/// `auvspeed campaign …`.
pub fn main(args: &CampaignArgs) -> Result<Report, CampaignError> {
    match &args.command {
        Some(CampaignCommand::Merge(m)) => merge(m),
        None => run_campaign(args),
    }
}
