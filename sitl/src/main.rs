//! `auv-sitl`: the NPS AUV software-in-the-loop vehicle.
//!
//! Without a subcommand it runs the vehicle on its MAVLink links; `xdot` and `maneuver` exercise the
//! bare plant.

use std::io::{BufWriter, Write};
use std::process::ExitCode;

use std::path::{Path, PathBuf};

use auv_mavlink::shipped::report_error;
use clap::parser::ValueSource;
use clap::{CommandFactory, FromArgMatches, Parser, Subcommand};

/// A software-in-the-loop AUV: the nonlinear 6-DOF NPS AUV (Healey & Lienard 1993) with IMU, DVL and
/// pressure sensors and a basic autopilot (waypoint missions, LOS heading, depth and speed control)
/// that speaks MAVLink 2 like a PX4 submarine (sysid 1, compid 1).
///
/// Beside a ground station:
///   auv-sitl                               then  mavproxy.py --master=udpin:127.0.0.1:14550
///   QGroundControl listens on UDP 14550 by default; MAVSDK on udpin://0.0.0.0:14540;
///   pymavlink: mavutil.mavlink_connection("udpin:0.0.0.0:14550").wait_heartbeat()
///   a companion (auvspeed run) connects to udpin 127.0.0.1:14580.
#[derive(Debug, Parser)]
#[command(name = "auv-sitl", version, args_conflicts_with_subcommands = true, verbatim_doc_comment)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    #[command(flatten)]
    run: auv_sitl::vehicle::RunArgs,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run the vehicle (the default when no subcommand is given).
    Run(auv_sitl::vehicle::RunArgs),
    /// Plant derivatives for CSV rows on stdin (for comparison with published implementations).
    Xdot(auv_sitl::plant::xdot::XdotArgs),
    /// IMO MSC.137(76) turning circle or 10/10 zig-zag on the bare plant, with labelled figures.
    Maneuver(auv_sitl::maneuver::ManeuverArgs),
}

fn init_logging() {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr).init();
}

fn run_vehicle(args: auv_sitl::vehicle::RunArgs, hints: &[String]) -> ExitCode {
    let rt = match tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build() {
        Ok(rt) => rt,
        Err(e) => {
            eprintln!("auv-sitl: cannot start the async runtime: {e}");
            return ExitCode::FAILURE;
        }
    };
    match rt.block_on(auv_sitl::vehicle::run(args)) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            report_error("auv-sitl", &e, hints);
            ExitCode::FAILURE
        }
    }
}

/// The repository this binary was built from (sitl/..): where the shipped `params/…` files are found
/// when the working directory has none (`auv_mavlink::shipped`).
const SOURCE_ROOT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/..");

/// Resolves `--vehicle` when it is still at its default (not typed); returns the hint when the
/// shipped file is found nowhere.
fn shipped_vehicle(m: &clap::ArgMatches, vehicle: &mut PathBuf) -> Vec<String> {
    if m.value_source("vehicle") != Some(ValueSource::DefaultValue) {
        return Vec::new();
    }
    let s = auv_mavlink::shipped::resolve(vehicle, Path::new(SOURCE_ROOT), "--vehicle");
    *vehicle = s.path().to_path_buf();
    s.hint().map(str::to_owned).into_iter().collect()
}

fn main() -> ExitCode {
    let matches = Cli::command().get_matches();
    let mut cli = match Cli::from_arg_matches(&matches) {
        Ok(c) => c,
        Err(e) => e.exit(),
    };
    let hints = match (&mut cli.command, matches.subcommand()) {
        (None, _) => shipped_vehicle(&matches, &mut cli.run.vehicle),
        (Some(Command::Run(a)), Some((_, m))) => shipped_vehicle(m, &mut a.vehicle),
        (Some(Command::Xdot(a)), Some((_, m))) => shipped_vehicle(m, &mut a.vehicle),
        (Some(Command::Maneuver(a)), Some((_, m))) => shipped_vehicle(m, &mut a.vehicle),
        _ => Vec::new(),
    };
    init_logging();
    match cli.command {
        None => run_vehicle(cli.run, &hints),
        Some(Command::Run(args)) => run_vehicle(args, &hints),
        Some(Command::Maneuver(args)) => match auv_sitl::maneuver::run_maneuver(&args) {
            Ok(report) => {
                print!("{report}");
                ExitCode::SUCCESS
            }
            Err(e) => {
                report_error("auv-sitl maneuver", &e, &hints);
                ExitCode::FAILURE
            }
        },
        Some(Command::Xdot(args)) => {
            let stdin = std::io::stdin().lock();
            let mut out = BufWriter::new(std::io::stdout().lock());
            let r = auv_sitl::plant::xdot::run_xdot(&args, stdin, &mut out).and_then(|()| out.flush().map_err(Into::into));
            match r {
                Ok(()) => ExitCode::SUCCESS,
                Err(e) => {
                    report_error("auv-sitl xdot", &e, &hints);
                    ExitCode::FAILURE
                }
            }
        }
    }
}
