//! `auvspeed`: the companion process (`run`), the offline observer design (`design`), and with the
//! default feature `sim` the demo on the bundled SITL (`demo`) and its report (`report`).

use std::process::ExitCode;

use clap::{Parser, Subcommand};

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
    /// The paper's §5 experiment over MAVLink: the bundled SITL in lockstep, the three strategies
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

fn main() -> ExitCode {
    let cli = Cli::parse();
    // demo/report: warnings only by default (the SITL and companion log every switch at info level)
    init_logging(if matches!(cli.command, Command::Run(_) | Command::Design(_)) { "info" } else { "warn" });
    match cli.command {
        Command::Design(args) => match auvspeed::observer::gains::run_design(&args) {
            Ok(report) => {
                print!("{report}");
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("auvspeed design: {e}");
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
                eprintln!("auvspeed demo: {e}");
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
                eprintln!("auvspeed report: {e}");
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
                eprintln!("auvspeed campaign: {e}");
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
                    eprintln!("auvspeed run: {e}");
                    ExitCode::FAILURE
                }
            }
        }
    }
}
