//! `auvspeed`: the companion process (`run`) and the offline observer design (`design`).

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
}

fn init_logging() {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr).init();
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    init_logging();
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
