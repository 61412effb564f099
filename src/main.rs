//! `auvspeed`: the companion process (`run`), the offline observer design (`design`), and with the
//! default feature `sim` the demo on the bundled SITL (`demo`) and its report (`report`).

use std::process::ExitCode;

use std::path::PathBuf;

use auv_mavlink::shipped::report_error;
use clap::parser::ValueSource;
use clap::{CommandFactory, FromArgMatches, Parser, Subcommand};

/// T-S fuzzy observer + state-driven speed switching for AUVs (Wang et al.), as a MAVLink companion.
#[derive(Debug, Parser)]
#[command(name = "auvspeed", version)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run the companion: read the vehicle's telemetry, estimate the state, send thrust setpoints.
    Run(auvspeed::companion::RunArgs),
    /// Design the observer gains by LMI (eq. 12) and write params/observer_gains.toml;
    /// `--check` re-verifies the shipped file against the current model.
    Design(auvspeed::observer::gains::DesignArgs),
    /// The paper's §5 experiment over MAVLink: the bundled SITL in lockstep, the four strategies (two baselines, the paper's law and its preview)
    /// on the ADCP/SSS mission, Table 2 and the figures in out/.
    #[cfg(feature = "sim")]
    Demo(auvspeed::demo::DemoArgs),
    /// Recompute the table and figures of a demo run folder without re-running.
    #[cfg(feature = "sim")]
    Report(auvspeed::report::ReportArgs),
    /// A Monte Carlo campaign (strategies and a constant-speed frontier × seeds × currents) from a
    /// plan, judged against the frontier with 95 % intervals; `campaign merge` joins shards.
    #[cfg(feature = "sim")]
    Campaign(auvspeed::campaign::CampaignArgs),
}

fn init_logging(default: &str) {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default));
    tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr).init();
}

/// The source tree this binary was built from: where the shipped `params/…` files are found when
/// the working directory has none (`auv_mavlink::shipped`).
const SOURCE_ROOT: &str = env!("CARGO_MANIFEST_DIR");

/// Resolves the options of `m` still at their default (not typed) that name shipped files; returns
/// the hints of those found nowhere.
fn shipped_defaults(m: Option<&clap::ArgMatches>, fields: &mut [(&str, &mut PathBuf)]) -> Vec<String> {
    let mut hints = Vec::new();
    let Some(m) = m else { return hints };
    for (id, path) in fields.iter_mut() {
        if m.value_source(id) != Some(ValueSource::DefaultValue) {
            continue;
        }
        let s = auv_mavlink::shipped::resolve(path, std::path::Path::new(SOURCE_ROOT), &format!("--{}", id.replace('_', "-")));
        **path = s.path().to_path_buf();
        hints.extend(s.hint().map(str::to_owned));
    }
    hints
}

fn main() -> ExitCode {
    let matches = Cli::command().get_matches();
    let mut cli = match Cli::from_arg_matches(&matches) {
        Ok(c) => c,
        Err(e) => e.exit(),
    };
    let sub = matches.subcommand().map(|(_, m)| m);
    let hints = match &mut cli.command {
        Command::Run(a) => shipped_defaults(sub, &mut [("vehicle", &mut a.vehicle), ("gains", &mut a.gains)]),
        Command::Design(a) => {
            let mut hints = shipped_defaults(sub, &mut [("vehicle", &mut a.vehicle)]);
            if a.check && a.out.is_none() {
                // --check reads the shipped gains file: found like the other defaults
                let s = auv_mavlink::shipped::resolve(&a.out_path(), std::path::Path::new(SOURCE_ROOT), "--out");
                a.out = Some(s.path().to_path_buf());
                hints.extend(s.hint().map(str::to_owned));
            }
            hints
        }
        #[cfg(feature = "sim")]
        Command::Demo(a) => shipped_defaults(
            sub,
            &mut [("mission", &mut a.mission), ("params", &mut a.params), ("vehicle", &mut a.vehicle), ("gains", &mut a.gains)],
        ),
        #[cfg(feature = "sim")]
        _ => Vec::new(),
    };
    // demo/report: warnings only by default (the SITL and companion log every switch at info level)
    init_logging(if matches!(cli.command, Command::Run(_) | Command::Design(_)) { "info" } else { "warn" });
    match cli.command {
        Command::Design(args) => match auvspeed::observer::gains::run_design(&args) {
            Ok(report) => {
                print!("{report}");
                ExitCode::SUCCESS
            }
            Err(e) => {
                report_error("auvspeed design", &e, &hints);
                ExitCode::FAILURE
            }
        },
        #[cfg(feature = "sim")]
        Command::Demo(args) => match auvspeed::demo::main(&args) {
            Ok(report) => {
                print!("{report}");
                ExitCode::SUCCESS
            }
            Err(e) => {
                report_error("auvspeed demo", &e, &hints);
                ExitCode::FAILURE
            }
        },
        #[cfg(feature = "sim")]
        Command::Report(args) => match auvspeed::report::run_report(&args) {
            Ok(report) => {
                print!("{report}");
                ExitCode::SUCCESS
            }
            Err(e) => {
                report_error("auvspeed report", &e, &hints);
                ExitCode::FAILURE
            }
        },
        #[cfg(feature = "sim")]
        Command::Campaign(args) => match auvspeed::campaign::main(&args) {
            Ok(report) if report.complete() => {
                print!("{report}");
                ExitCode::SUCCESS
            }
            Ok(report) => {
                // the folder is written and summarised, but the campaign is not whole
                print!("{report}");
                eprintln!("auvspeed campaign: incomplete: {} runs failed, {} missing", report.failed, report.missing);
                ExitCode::from(2)
            }
            Err(e) => {
                report_error("auvspeed campaign", &e, &hints);
                ExitCode::FAILURE
            }
        },
        Command::Run(args) => {
            let rt = match tokio::runtime::Builder::new_current_thread().enable_all().build() {
                Ok(rt) => rt,
                Err(e) => {
                    eprintln!("auvspeed: cannot start the async runtime: {e}");
                    return ExitCode::FAILURE;
                }
            };
            match rt.block_on(auvspeed::companion::run(args)) {
                Ok(()) => ExitCode::SUCCESS,
                Err(e) => {
                    report_error("auvspeed run", &e, &hints);
                    ExitCode::FAILURE
                }
            }
        }
    }
}
