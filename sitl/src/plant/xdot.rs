//! `auv-sitl xdot`: the plant's 17 state derivatives for CSV rows on stdin, so the plant can be compared
//! with published implementations of the NPS AUV (MSS `npsauv.m`, Python ports) row by row.
//!
//! Input format ([`XDOT_COLUMNS_HELP`], also shown by `--help`): 25 columns per row, comma-separated
//! (or, if a line has no comma, whitespace-separated); blank lines and lines starting with `#` are
//! skipped and produce no output. The first data line is skipped as a header if every field is a name
//! (starts with a letter or `_`, does not parse as a number); then the output starts with a header too.
//! Output: one row of 17 comma-separated derivatives per input row, in shortest round-trip `{:e}`
//! notation.
//!
//! Bad rows (wrong column count, a field that is not a finite number): by default processing stops at
//! the first one with [`XdotError::BadField`] / [`XdotError::ColumnCount`] naming the line (1-based) and
//! the column (1-based, with its name); rows before it have been written. With `--keep-going` a bad row
//! is written as 17 `NaN` (so output row k still answers input row k), a warning is logged, and at the
//! end [`XdotError::BadRows`] reports how many rows were bad and the first reason (non-zero exit).

use std::io::{BufRead, Write};
use std::path::PathBuf;

use vehicle_file::{VehicleFile, VehicleFileError};

use super::{ActuatorCmd, Current, LimitSet, Plant, PlantError, PlantForm, PlantState};

/// Column documentation of `auv-sitl xdot` (shown by `--help`).
pub const XDOT_COLUMNS_HELP: &str = "\
INPUT (stdin): CSV, 25 columns per row, SI units, radians, rpm:
   1-6    u v w p q r           body-frame earth-relative velocities [m/s] and rates [rad/s]
   7-9    x y z                 NED position [m] (z down)
  10-12   phi theta psi         ZYX Euler angles [rad]
  13-16   delta_r delta_s delta_bp delta_bs
                                actuator positions: rudder, stern plane, port/starboard bow plane [rad]
  17      n_rpm                 shaft speed [rpm]
  18-21   delta_r_cmd delta_s_cmd delta_bp_cmd delta_bs_cmd
                                fin commands [rad]
  22      n_cmd_rpm             shaft speed command [rpm]
  23-25   Vc_mps betaVc_rad wc_mps
                                current: horizontal speed [m/s], direction it flows towards [rad from
                                north], vertical speed [m/s, down positive]
Separator: comma (or whitespace when a line has no comma). Blank lines and lines starting with '#' are
skipped. An optional header line (first line, all fields names) is skipped and echoed as an output header.

OUTPUT (stdout): 17 columns per row, the time derivatives of the 17 states in the same order
(u_dot ... n_rpm_dot; n_rpm_dot in rpm/s), shortest round-trip exponent notation.

Bad rows: stop at the first (error names the line and column; exit non-zero), or with --keep-going write
a row of NaN, log a warning, continue, and exit non-zero at the end.

Limits: the paper's adaptation by default (rudder/stern planes +-30 deg, thrust 0..2000 N through the
propeller law, i.e. 0..4780 rpm, bow planes held at 0); --mss-limits selects the published +-20 deg and
|n| <= 1500 rpm. Differences from MSS npsauv.m (rev. 2024-2025) to expect: heave and pitch rigid-body
Coriolis signs (MSS's differ from Newton-Euler), the u -> 0 guard (|u| < 0.1 m/s), saturation of the
command rather than the actuator state, no 1e-6/1e-10 regularisation epsilons, and by default the
physics form: the cross-flow pitch moment with (x q - w_r) and the current through the whole rotation
(--published: the published (w_r + x q) and yaw-only current; --mss-compat: the file term for term).";

/// The names of the 25 input columns.
pub const XDOT_INPUT_COLUMNS: [&str; 25] = [
    "u",
    "v",
    "w",
    "p",
    "q",
    "r",
    "x",
    "y",
    "z",
    "phi",
    "theta",
    "psi",
    "delta_r",
    "delta_s",
    "delta_bp",
    "delta_bs",
    "n_rpm",
    "delta_r_cmd",
    "delta_s_cmd",
    "delta_bp_cmd",
    "delta_bs_cmd",
    "n_cmd_rpm",
    "Vc_mps",
    "betaVc_rad",
    "wc_mps",
];

/// Evaluate the NPS AUV plant's 17 state derivatives for CSV rows read on stdin.
///
/// Each row holds the 17 states, the 5 actuator commands and the current (25 columns, see below);
/// each output row holds the 17 derivatives.
#[derive(Debug, Clone, clap::Args)]
#[command(after_long_help = XDOT_COLUMNS_HELP, after_help = "Run with --help for the column list.")]
pub struct XdotArgs {
    /// Vehicle coefficient file.
    #[arg(long, value_name = "PATH", default_value = "params/vehicles/nps_auv.toml")]
    pub vehicle: PathBuf,
    /// Use the published MSS actuator limits (fins +-20 deg, |n| <= 1500 rpm) instead of the paper's
    /// (+-30 deg, 0..2000 N thrust, bow planes at 0).
    #[arg(long)]
    pub mss_limits: bool,
    /// The published file term for term (implies --mss-limits): its two rigid-body sign errors,
    /// the yaw-only current, its 1e-6 / 1e-10 epsilons, no u -> 0 guard, actuators chasing the
    /// unsaturated command; for cross-checking against Fossen's npsauv.m.
    #[arg(long, conflicts_with_all = ["physics", "published"])]
    pub mss_compat: bool,
    /// The physics form (the default; the flag is kept for scripts that name it): the cross-flow
    /// pitch moment of r x F and the current through the whole rotation with its -omega x nu_c
    /// (docs/vehicle.md).
    #[arg(long, conflicts_with = "published")]
    pub physics: bool,
    /// The published model's form: the cross-flow pitch moment with (w_r + x q) and the current
    /// projected through yaw only (the default before the physics form).
    #[arg(long)]
    pub published: bool,
    /// On a bad row write a row of NaN, warn and continue (exit status still non-zero at the end);
    /// without it, stop at the first bad row.
    #[arg(long)]
    pub keep_going: bool,
}

#[derive(Debug, thiserror::Error)]
pub enum XdotError {
    #[error(transparent)]
    Vehicle(#[from] VehicleFileError),
    #[error(transparent)]
    Plant(#[from] PlantError),
    #[error("i/o: {0}")]
    Io(#[from] std::io::Error),
    #[error("line {line}: expected 25 columns, found {found}")]
    ColumnCount { line: usize, found: usize },
    #[error("line {line}, column {column} ({name}): {reason}")]
    BadField { line: usize, column: usize, name: &'static str, reason: String },
    #[error("{count} bad row(s); first: {first}")]
    BadRows { count: usize, first: Box<XdotError> },
}

/// Runs `auv-sitl xdot`: loads the vehicle file, then converts `input` rows to derivative rows on
/// `output` (module doc for the format and the error policy).
pub fn run_xdot(args: &XdotArgs, input: impl BufRead, output: impl Write) -> Result<(), XdotError> {
    let vehicle = VehicleFile::load(&args.vehicle)?;
    let set = if args.mss_limits || args.mss_compat { LimitSet::Mss } else { LimitSet::Paper };
    let form = if args.mss_compat {
        PlantForm::MssCompat
    } else if args.published {
        PlantForm::Published
    } else {
        PlantForm::Physics
    };
    let plant = Plant::with_limits(&vehicle, set)?.with_form(form);
    xdot_rows(&plant, args.keep_going, input, output)
}

/// The rows of `input` through `plant` to `output` ([`run_xdot`] after loading the vehicle; also what
/// the `xdot_rows` fuzz target runs, without a file read per input).
pub fn xdot_rows(plant: &Plant, keep_going: bool, input: impl BufRead, mut output: impl Write) -> Result<(), XdotError> {
    let mut first_data = true;
    let mut bad: Option<(usize, XdotError)> = None;
    for (idx, line) in input.lines().enumerate() {
        let line = line?;
        let lineno = idx + 1;
        let t = line.trim();
        if t.is_empty() || t.starts_with('#') {
            continue;
        }
        let fields = split_fields(t);
        if first_data {
            first_data = false;
            if looks_like_header(&fields) {
                if fields.len() != 25 {
                    return Err(XdotError::ColumnCount { line: lineno, found: fields.len() });
                }
                let names: Vec<String> = PlantState::NAMES.iter().map(|n| format!("{n}_dot")).collect();
                writeln!(output, "{}", names.join(","))?;
                continue;
            }
        }
        match parse_row(&fields, lineno) {
            Ok(row) => {
                let (s, cmd, cur) = row_to_inputs(&row);
                let d = plant.xdot(&s.to_array(), &cmd, &cur);
                write_row(&mut output, &d)?;
            }
            Err(e) => {
                if !keep_going {
                    return Err(e);
                }
                tracing::warn!("xdot: {e}; writing a row of NaN");
                write_row(&mut output, &[f64::NAN; 17])?;
                bad = Some(match bad {
                    None => (1, e),
                    Some((n, first)) => (n + 1, first),
                });
            }
        }
    }
    output.flush()?;
    match bad {
        None => Ok(()),
        Some((count, first)) => Err(XdotError::BadRows { count, first: Box::new(first) }),
    }
}

fn split_fields(line: &str) -> Vec<&str> {
    if line.contains(',') { line.split(',').map(str::trim).collect() } else { line.split_whitespace().collect() }
}

fn looks_like_header(fields: &[&str]) -> bool {
    fields.iter().all(|f| {
        f.parse::<f64>().is_err()
            && f.chars().next().is_some_and(|c| c.is_ascii_alphabetic() || c == '_')
            && f.chars().all(|c| c.is_ascii_alphanumeric() || "_-.()[]/ ".contains(c))
    })
}

fn parse_row(fields: &[&str], line: usize) -> Result<[f64; 25], XdotError> {
    if fields.len() != 25 {
        return Err(XdotError::ColumnCount { line, found: fields.len() });
    }
    let mut row = [0.0; 25];
    for (i, f) in fields.iter().enumerate() {
        let bad = |reason: String| XdotError::BadField { line, column: i + 1, name: XDOT_INPUT_COLUMNS[i], reason };
        let x: f64 = f.parse().map_err(|_| bad(format!("`{f}` is not a number")))?;
        if !x.is_finite() {
            return Err(bad(format!("`{f}` is not finite")));
        }
        row[i] = x;
    }
    Ok(row)
}

fn row_to_inputs(row: &[f64; 25]) -> (PlantState, ActuatorCmd, Current) {
    let mut st = [0.0; 17];
    st.copy_from_slice(&row[..17]);
    let cmd = ActuatorCmd { delta_r_rad: row[17], delta_s_rad: row[18], delta_bp_rad: row[19], delta_bs_rad: row[20], n_rpm: row[21] };
    let cur = Current { speed_mps: row[22], direction_rad: row[23], vertical_mps: row[24] };
    (PlantState::from_array(&st), cmd, cur)
}

fn write_row(out: &mut impl Write, d: &[f64; 17]) -> std::io::Result<()> {
    let mut line = String::with_capacity(17 * 24);
    for (i, x) in d.iter().enumerate() {
        if i > 0 {
            line.push(',');
        }
        if x.is_nan() {
            line.push_str("NaN");
        } else {
            line.push_str(&format!("{x:e}"));
        }
    }
    writeln!(out, "{line}")
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::{Args, Command};

    fn args(mss: bool, keep_going: bool) -> XdotArgs {
        XdotArgs {
            vehicle: PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../params/vehicles/nps_auv.toml")),
            mss_limits: mss,
            mss_compat: false,
            physics: false,
            published: false,
            keep_going,
        }
    }

    fn run(a: &XdotArgs, input: &str) -> (Result<(), XdotError>, String) {
        let mut out = Vec::new();
        let r = run_xdot(a, input.as_bytes(), &mut out);
        (r, String::from_utf8(out).unwrap())
    }

    const TRIM_1500: &str = "1.8849555921538759,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,1500,0,0,0,0,1500,0,0,0";

    #[test]
    fn trim_row_gives_zero_derivatives_and_header_is_echoed() {
        let header = XDOT_INPUT_COLUMNS.join(",");
        let (r, out) = run(&args(true, false), &format!("{header}\n{TRIM_1500}\n\n# comment\n{TRIM_1500}\n"));
        r.unwrap();
        let lines: Vec<&str> = out.lines().collect();
        assert_eq!(lines.len(), 3, "{out}");
        assert!(lines[0].starts_with("u_dot,v_dot,"), "{out}");
        for l in &lines[1..] {
            let v: Vec<f64> = l.split(',').map(|f| f.parse().unwrap()).collect();
            assert_eq!(v.len(), 17);
            for (i, x) in v.iter().enumerate() {
                if i != 6 {
                    assert!(x.abs() < 1e-9, "column {i}: {x} in {l}");
                }
            }
            assert!((v[6] - 1.8849555921538759).abs() < 1e-12);
        }
    }

    #[test]
    fn whitespace_separated_rows_are_accepted() {
        let row = TRIM_1500.replace(',', "  ");
        let (r, out) = run(&args(false, false), &format!("{row}\n"));
        r.unwrap();
        assert_eq!(out.lines().count(), 1);
    }

    #[test]
    fn bad_field_names_line_and_column_and_stops() {
        let bad = TRIM_1500.replacen("1500,0,0,0,0,1500", "1500,0,abc,0,0,1500", 1);
        let (r, out) = run(&args(false, false), &format!("{TRIM_1500}\n{bad}\n{TRIM_1500}\n"));
        let e = r.unwrap_err();
        match &e {
            XdotError::BadField { line, column, name, .. } => {
                assert_eq!((*line, *column, *name), (2, 19, "delta_s_cmd"), "{e}");
            }
            other => panic!("{other}"),
        }
        assert_eq!(out.lines().count(), 1, "rows before the bad one are written");
        assert!(e.to_string().contains("line 2, column 19 (delta_s_cmd)"), "{e}");
    }

    #[test]
    fn keep_going_writes_nan_rows_and_reports_at_the_end() {
        let nan = TRIM_1500.replacen("0,0,0,0,0,0,0", "0,0,nan,0,0,0,0", 1);
        let short = "1,2,3";
        let (r, out) = run(&args(false, true), &format!("{TRIM_1500}\n{nan}\n{short}\n{TRIM_1500}\n"));
        match r.unwrap_err() {
            XdotError::BadRows { count, first } => {
                assert_eq!(count, 2);
                assert!(matches!(*first, XdotError::BadField { line: 2, .. }), "{first}");
            }
            other => panic!("{other}"),
        }
        let lines: Vec<&str> = out.lines().collect();
        assert_eq!(lines.len(), 4);
        assert!(lines[1].starts_with("NaN,") && lines[2].starts_with("NaN,"));
        let (r, _) = run(&args(false, false), &format!("{short}\n"));
        assert!(matches!(r.unwrap_err(), XdotError::ColumnCount { line: 1, found: 3 }));
    }

    #[test]
    fn missing_vehicle_file_is_an_error_not_a_panic() {
        let mut a = args(false, false);
        a.vehicle = PathBuf::from("/nonexistent.toml");
        let (r, _) = run(&a, TRIM_1500);
        assert!(matches!(r.unwrap_err(), XdotError::Vehicle(_)));
    }

    #[test]
    fn help_documents_the_columns() {
        let mut cmd = XdotArgs::augment_args(Command::new("xdot"));
        let help = cmd.render_long_help().to_string();
        for name in ["delta_bp_cmd", "n_cmd_rpm", "Vc_mps", "betaVc_rad", "wc_mps", "theta", "--mss-limits", "--vehicle"] {
            assert!(help.contains(name), "{name} missing from --help:\n{help}");
        }
    }
}
