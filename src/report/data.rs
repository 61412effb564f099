//! A run folder on disk: the SITL's truth log (`truth.csv`, columns of `auv_sitl::sim::LOG_HEADER`),
//! the companion's estimates (`estimates.csv`, [`ESTIMATES_HEADER`]) and the run manifest
//! (`run.toml`, [`RunManifest`]). Columns are found by name, so a truth log with extra or reordered
//! columns still reads; a missing column or a field that does not parse is an error naming the file
//! and line.

use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::ReportError;
use super::metrics::{Corner, EstimateSample, MissionGeometry, TruthSample};

/// Header of `estimates.csv`: vehicle time of the control tick, x̂ (m/s, rad/s), σ, u_com, thrust.
pub const ESTIMATES_HEADER: &str = "time_s,u_hat,v_hat,w_hat,q_hat,r_hat,sigma,u_com_mps,thrust_n";
/// Optional columns written after [`ESTIMATES_HEADER`] (empty when the companion did not send them):
/// the current towards north and east and the surge speed through the water [m/s] (SPD_CUR_N,
/// SPD_CUR_E, SPD_UW), and 1/0 whether the DVL was used on that tick (SPD_DVL).
pub const ESTIMATES_EXTRA: &str = "current_n_mps,current_e_mps,u_water_mps,dvl_used";

/// What the demo records about one run, beside its CSV files (`run.toml`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunManifest {
    /// `pid`, `thrust` or `switching`.
    pub strategy: String,
    pub seed: u64,
    /// Sensors without noise.
    pub truth_sensors: bool,
    pub current_mps: f64,
    pub current_dir_deg: f64,
    pub mission_file: String,
    pub vehicle_file: String,
    pub observer: String,
    /// SPD_CRUISE (the pid baseline's speed and everyone's initial u_com) [m/s].
    pub spd_cruise_mps: f64,
    /// THR_CRUISE (the thrust baseline's thrust) [N].
    pub thr_cruise_n: f64,
    pub geometry: MissionGeometry,
    /// Simulated time at which each item was reported reached (MISSION_ITEM_REACHED), [seq, t_s].
    pub items_reached: Vec<(u16, f64)>,
    pub mission_complete: bool,
    pub sim_time_s: f64,
    pub wall_s: f64,
    pub lockstep_timeouts: u64,
    /// Strategy switches counted by the companion.
    pub strategy_switches: u64,
    pub setpoints_sent: u64,
    /// Control ticks whose eight NAMED_VALUE_FLOAT estimates all reached the ground station.
    pub estimate_ticks: u64,
    pub truth_log_hz: f64,
    /// SPD_NVF_HZ of the run.
    #[serde(default)]
    pub estimates_hz: f64,
    /// The plant's equations (`auv_sitl::plant::PlantForm::name`: `physics`, `published`). Run
    /// folders written before the field existed ran the plant's then default, `published`.
    #[serde(default = "published_form")]
    pub plant_form: String,
}

fn published_form() -> String {
    auv_sitl::plant::PlantForm::Published.name().to_string()
}

impl RunManifest {
    pub fn load(path: &Path) -> Result<Self, ReportError> {
        let text = std::fs::read_to_string(path).map_err(|e| ReportError::io(path, e))?;
        toml::from_str(&text).map_err(|e| ReportError::Parse { path: path.to_path_buf(), line: 0, reason: e.to_string() })
    }
    pub fn save(&self, path: &Path) -> Result<(), ReportError> {
        let text =
            toml::to_string_pretty(self).map_err(|e| ReportError::Parse { path: path.to_path_buf(), line: 0, reason: e.to_string() })?;
        std::fs::write(path, text).map_err(|e| ReportError::io(path, e))
    }
}

fn open(path: &Path) -> Result<(BufReader<std::fs::File>, Vec<String>), ReportError> {
    let f = std::fs::File::open(path).map_err(|e| ReportError::io(path, e))?;
    let mut r = BufReader::new(f);
    let mut header = String::new();
    r.read_line(&mut header).map_err(|e| ReportError::io(path, e))?;
    let cols: Vec<String> = header.trim().split(',').map(|s| s.trim().to_string()).collect();
    if cols.len() < 2 {
        return Err(ReportError::Parse { path: path.to_path_buf(), line: 1, reason: "no CSV header".into() });
    }
    Ok((r, cols))
}

fn index(cols: &[String], name: &str, path: &Path) -> Result<usize, ReportError> {
    cols.iter().position(|c| c == name).ok_or_else(|| ReportError::Parse {
        path: path.to_path_buf(),
        line: 1,
        reason: format!("no column `{name}`"),
    })
}

/// Reads every row as f64 fields, calling `f` with the fields of the wanted columns.
fn rows(path: &Path, wanted: &[&str], mut f: impl FnMut(&[f64])) -> Result<(), ReportError> {
    let (r, cols) = open(path)?;
    let idx: Vec<usize> = wanted.iter().map(|w| index(&cols, w, path)).collect::<Result<_, _>>()?;
    let mut vals = vec![0.0; idx.len()];
    for (n, line) in r.lines().enumerate() {
        let line = line.map_err(|e| ReportError::io(path, e))?;
        if line.trim().is_empty() {
            continue;
        }
        let fields: Vec<&str> = line.split(',').collect();
        for (k, &i) in idx.iter().enumerate() {
            let s = fields.get(i).ok_or_else(|| ReportError::Parse {
                path: path.to_path_buf(),
                line: n + 2,
                reason: format!("no field {}", i + 1),
            })?;
            vals[k] = s.trim().parse::<f64>().map_err(|_| ReportError::Parse {
                path: path.to_path_buf(),
                line: n + 2,
                reason: format!("`{s}` in column `{}` is not a number", wanted[k]),
            })?;
        }
        f(&vals);
    }
    Ok(())
}

/// The truth-log columns a [`TruthSample`] is made of, in the order [`truth_sample`] takes them.
pub const TRUTH_COLUMNS: [&str; 19] = [
    "time_s",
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
    "n_rpm",
    "mission_seq",
    "mission_state",
    "mode",
    "armed",
    "thrust_cmd_n",
];

/// One sample from the values of [`TRUTH_COLUMNS`], in that order: the one reading of a truth-log row,
/// for `truth.csv` ([`read_truth`]) and for the rows a run keeps in memory (`runner`). X_prop is the
/// plant's propeller force at the logged u, v, w, ψ and shaft speed.
pub fn truth_sample(v: &[f64; 19], plant: &auv_sitl::plant::Plant, current: &auv_sitl::plant::Current) -> TruthSample {
    let st = auv_sitl::plant::PlantState { u: v[1], v: v[2], w: v[3], psi: v[12], n_rpm: v[13], ..Default::default() };
    TruthSample {
        t_s: v[0],
        u_mps: v[1],
        v_mps: v[2],
        w_mps: v[3],
        p_radps: v[4],
        q_radps: v[5],
        r_radps: v[6],
        x_m: v[7],
        y_m: v[8],
        z_m: v[9],
        phi_rad: v[10],
        theta_rad: v[11],
        psi_rad: v[12],
        x_prop_n: plant.propeller_force_n(&st, current),
        thrust_cmd_n: v[18],
        seq: v[14] as u16,
        mission_state: v[15] as u8,
        mode: v[16] as u8,
        armed: v[17] != 0.0,
        dvl_locked: true,
    }
}

/// Reads a truth log (the columns of [`TRUTH_COLUMNS`], found by name).
pub fn read_truth(
    path: &Path,
    plant: &auv_sitl::plant::Plant,
    current: &auv_sitl::plant::Current,
) -> Result<Vec<TruthSample>, ReportError> {
    let mut out = Vec::new();
    rows(path, &TRUTH_COLUMNS, |v| {
        let mut a = [0.0; 19];
        a.copy_from_slice(&v[..19]);
        out.push(truth_sample(&a, plant, current));
    })?;
    Ok(out)
}

/// Reads `estimates.csv`.
pub fn read_estimates(path: &Path) -> Result<Vec<EstimateSample>, ReportError> {
    let cols: Vec<&str> = ESTIMATES_HEADER.split(',').collect();
    let mut out = Vec::new();
    rows(path, &cols, |v| {
        out.push(EstimateSample {
            t_s: v[0],
            x_hat: [v[1], v[2], v[3], v[4], v[5]],
            sigma: v[6],
            u_com_mps: v[7],
            thrust_n: v[8],
            ..Default::default()
        });
    })?;
    Ok(out)
}

/// Writes `estimates.csv`.
pub fn write_estimates(path: &Path, est: &[EstimateSample]) -> Result<(), ReportError> {
    let f = std::fs::File::create(path).map_err(|e| ReportError::io(path, e))?;
    let mut w = std::io::BufWriter::new(f);
    let mut go = || -> std::io::Result<()> {
        writeln!(w, "{ESTIMATES_HEADER},{ESTIMATES_EXTRA}")?;
        let opt = |v: Option<f64>| v.map_or(String::new(), |v| v.to_string());
        for e in est {
            let x = e.x_hat;
            let [cn, ce] = e.current_ne_mps.map_or([None, None], |[n, e]| [Some(n), Some(e)]);
            writeln!(
                w,
                "{},{},{},{},{},{},{},{},{},{},{},{},{}",
                e.t_s,
                x[0],
                x[1],
                x[2],
                x[3],
                x[4],
                e.sigma,
                e.u_com_mps,
                e.thrust_n,
                opt(cn),
                opt(ce),
                opt(e.u_water_mps),
                opt(e.dvl_used.map(|d| f64::from(u8::from(d))))
            )?;
        }
        w.flush()
    };
    go().map_err(|e| ReportError::io(path, e))
}

/// Header of `corners.csv` ([`Corner`]); an empty field is undefined (no axis, or no turn in plan).
pub const CORNERS_HEADER: &str = "seq,axis,t_switch_s,overshoot_m,t_max_s";

/// Writes `corners.csv`: one row per corner of [`super::metrics::corners`].
pub fn write_corners_csv(path: &Path, corners: &[Corner]) -> Result<(), ReportError> {
    let f = std::fs::File::create(path).map_err(|e| ReportError::io(path, e))?;
    let mut w = std::io::BufWriter::new(f);
    let opt = |v: Option<f64>| v.map_or(String::new(), |v| v.to_string());
    let mut go = || -> std::io::Result<()> {
        writeln!(w, "{CORNERS_HEADER}")?;
        for c in corners {
            let axis = c.axis.map_or("", |a| a.name());
            writeln!(w, "{},{axis},{},{},{}", c.seq, c.t_switch_s, opt(c.overshoot_m), opt(c.t_max_s))?;
        }
        w.flush()
    };
    go().map_err(|e| ReportError::io(path, e))
}

/// The files of one run inside the output folder.
#[derive(Debug, Clone)]
pub struct RunPaths {
    pub dir: PathBuf,
}

impl RunPaths {
    pub fn new(out: &Path, strategy: &str) -> Self {
        Self { dir: out.join(strategy) }
    }
    pub fn truth(&self) -> PathBuf {
        self.dir.join("truth.csv")
    }
    pub fn estimates(&self) -> PathBuf {
        self.dir.join("estimates.csv")
    }
    pub fn manifest(&self) -> PathBuf {
        self.dir.join("run.toml")
    }
    pub fn tlog(&self) -> PathBuf {
        self.dir.join("vehicle.tlog")
    }
    pub fn params(&self) -> PathBuf {
        self.dir.join("speed.parm")
    }
    pub fn corners(&self) -> PathBuf {
        self.dir.join("corners.csv")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::metrics::LegAxis;

    #[test]
    fn corners_csv_rows_and_empty_fields() {
        let path = std::env::temp_dir().join(format!("auvspeed-corners-{}.csv", std::process::id()));
        let corners = [
            Corner { seq: 3, axis: Some(LegAxis::X), t_switch_s: 50.0, overshoot_m: None, t_max_s: None },
            Corner { seq: 4, axis: Some(LegAxis::Y), t_switch_s: 150.5, overshoot_m: Some(2.25), t_max_s: Some(170.0) },
            Corner { seq: 9, axis: None, t_switch_s: 900.0, overshoot_m: Some(0.0), t_max_s: Some(901.0) },
        ];
        write_corners_csv(&path, &corners).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        std::fs::remove_file(&path).unwrap();
        assert_eq!(text, format!("{CORNERS_HEADER}\n3,x,50,,\n4,y,150.5,2.25,170\n9,,900,0,901\n"));
        assert!(write_corners_csv(Path::new("/nonexistent-dir/corners.csv"), &corners).is_err());
    }
}
