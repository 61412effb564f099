//! `auv-sitl`: the NPS AUV software-in-the-loop vehicle.
//!
//! Without a subcommand it runs the vehicle on its MAVLink links; `xdot` and `maneuver` exercise the
//! bare plant.

use std::io::{BufWriter, Write};
use std::process::ExitCode;

use clap::{Parser, Subcommand};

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

fn run_vehicle(args: auv_sitl::vehicle::RunArgs) -> ExitCode {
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
            eprintln!("auv-sitl: {e}");
            ExitCode::FAILURE
        }
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    init_logging();
    match cli.command {
        None => run_vehicle(cli.run),
        Some(Command::Run(args)) => run_vehicle(args),
        Some(Command::Maneuver(args)) => match auv_sitl::maneuver::run_maneuver(&args) {
            Ok(report) => {
                print!("{report}");
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("auv-sitl maneuver: {e}");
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
                    eprintln!("auv-sitl xdot: {e}");
                    ExitCode::FAILURE
                }
            }
        }
    }
}
