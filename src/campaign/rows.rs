//! `runs.csv`: one row per finished run (plan key, configuration, condition, status, every metric of
//! [`METRICS`]), appended and flushed as each run ends, so an interrupted campaign loses no finished
//! run. The rows are a pure function of the plan (the metrics depend on simulated time only; the
//! wall time of a run, and the simulated time at which the runner stopped it — decided on its ground
//! station's receipt of telemetry — go to `timing.csv`), so a sharded campaign merges into the same file, byte for byte, as an unsharded
//! one. Numbers are written in Rust's shortest round-trip form, so a row reads back bit-exact.
//!
//! A plan with `[dvl]` adds the estimation errors of [`DVL_METRICS`] after the metrics; a plan
//! without it has the columns it always had, so its folders written before resume as they were. A
//! file whose header is not the plan's (other columns: an older or newer auvspeed, or the other
//! kind of plan) is refused with a message naming it, never appended to.

use std::io::Write;
use std::path::Path;

use super::CampaignError;
use super::dvl::DVL_METRICS;
use crate::report::metrics::{METRICS, MetricInfo};

/// The columns before the metrics.
const FIXED: [&str; 11] = [
    "key",
    "config",
    "strategy",
    "seed",
    "current_mps",
    "current_dir_deg",
    "spd_cruise_mps",
    "thr_cruise_n",
    "perturbation_rel",
    "status",
    "reason",
];

/// The metric columns of a plan: [`METRICS`], then with `[dvl]` ([`super::plan::Expanded::has_dvl`])
/// [`DVL_METRICS`].
pub fn metrics(dvl: bool) -> Vec<&'static MetricInfo> {
    let extra: &'static [MetricInfo] = if dvl { DVL_METRICS } else { &[] };
    METRICS.iter().chain(extra.iter()).collect()
}

/// The header line of `runs.csv`.
pub fn header(dvl: bool) -> String {
    FIXED.iter().copied().chain(metrics(dvl).iter().map(|m| m.key)).collect::<Vec<_>>().join(",")
}

#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    pub key: String,
    /// Configuration label (`switching`, `const-2.10`, ...).
    pub config: String,
    pub strategy: String,
    pub seed: u64,
    pub current_mps: f64,
    pub current_dir_deg: f64,
    pub spd_cruise_mps: f64,
    pub thr_cruise_n: f64,
    /// 0 when the plant is nominal.
    pub perturbation_rel: f64,
    pub ok: bool,
    /// Why a run failed (empty when it did not).
    pub reason: String,
    /// In [`metrics`] order; `None` where undefined or failed.
    pub values: Vec<Option<f64>>,
}

impl Row {
    /// The value of metric `key` (of [`METRICS`] or [`DVL_METRICS`]).
    pub fn metric(&self, key: &str) -> Option<f64> {
        let i = METRICS.iter().chain(DVL_METRICS.iter()).position(|m| m.key == key)?;
        self.values.get(i).copied().flatten()
    }

    pub fn to_line(&self) -> String {
        // the reason is the only free text: quoted, with quotes and line breaks replaced
        let reason = self.reason.replace('"', "'").replace(['\n', '\r'], " ");
        let mut f: Vec<String> = vec![
            self.key.clone(),
            self.config.clone(),
            self.strategy.clone(),
            self.seed.to_string(),
            self.current_mps.to_string(),
            self.current_dir_deg.to_string(),
            self.spd_cruise_mps.to_string(),
            self.thr_cruise_n.to_string(),
            self.perturbation_rel.to_string(),
            if self.ok { "ok".into() } else { "failed".into() },
            format!("\"{reason}\""),
        ];
        f.extend(self.values.iter().map(|v| v.map_or(String::new(), |x| x.to_string())));
        f.join(",")
    }

    /// A line of a file with `dvl`'s columns ([`metrics`]).
    pub fn parse(line: &str, dvl: bool) -> Result<Row, String> {
        let f = split(line)?;
        let columns = metrics(dvl);
        let want = FIXED.len() + columns.len();
        if f.len() != want {
            return Err(format!("{} fields, expected {want}", f.len()));
        }
        let num = |i: usize| -> Result<f64, String> { finite(FIXED[i], &f[i]) };
        let ok = match f[9].as_str() {
            "ok" => true,
            "failed" => false,
            s => return Err(format!("status `{s}`: expected ok or failed")),
        };
        let mut values = Vec::with_capacity(columns.len());
        for (k, m) in columns.iter().enumerate() {
            let s = &f[FIXED.len() + k];
            values.push(if s.is_empty() { None } else { Some(finite(m.key, s)?) });
        }
        Ok(Row {
            key: f[0].clone(),
            config: f[1].clone(),
            strategy: f[2].clone(),
            seed: f[3].parse().map_err(|_| format!("field seed `{}` is not a whole number", f[3]))?,
            current_mps: num(4)?,
            current_dir_deg: num(5)?,
            spd_cruise_mps: num(6)?,
            thr_cruise_n: num(7)?,
            perturbation_rel: num(8)?,
            ok,
            reason: f[10].clone(),
            values,
        })
    }
}

/// A number of field `name`: finite (the engine writes an undefined metric as an empty field, never
/// inf or NaN, so one of those was written by hand and would drop out of every mean unseen).
fn finite(name: &str, s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(x) if x.is_finite() => Ok(x),
        Ok(_) => Err(format!("field {name} `{s}` is not finite (an undefined value is an empty field)")),
        Err(_) => Err(format!("field {name} `{s}` is not a number")),
    }
}

/// Splits a line at the commas outside double quotes (the only quoting `to_line` writes).
fn split(line: &str) -> Result<Vec<String>, String> {
    let mut out = Vec::new();
    let mut cur = String::new();
    let mut quoted = false;
    for c in line.chars() {
        match c {
            '"' => quoted = !quoted,
            ',' if !quoted => out.push(std::mem::take(&mut cur)),
            c => cur.push(c),
        }
    }
    if quoted {
        return Err("unterminated quote".into());
    }
    out.push(cur);
    Ok(out)
}

/// The rows of `runs.csv`. A last line that does not parse (a run cut off while being written) is
/// dropped with a warning, so an interrupted campaign resumes; a bad line elsewhere, or a header of
/// other columns than `dvl`'s ([`header`]), is an error naming the file and line. No file: no rows.
pub fn read(path: &Path, dvl: bool) -> Result<Vec<Row>, CampaignError> {
    Ok(read_numbered(path, dvl)?.into_iter().map(|(_, r)| r).collect())
}

/// [`read`], each row with its line number (1-based; the header is line 1).
pub fn read_numbered(path: &Path, dvl: bool) -> Result<Vec<(usize, Row)>, CampaignError> {
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(CampaignError::io(path, e)),
    };
    let lines: Vec<&str> = text.lines().collect();
    let Some(first) = lines.first() else { return Ok(Vec::new()) };
    if *first != header(dvl) {
        let other = if first.split(',').any(|c| c == DVL_METRICS[0].key) == dvl {
            ""
        } else if dvl {
            " (a plan without [dvl])"
        } else {
            " (a plan with [dvl])"
        };
        return Err(CampaignError::Data(format!(
            "{}: written with other columns{other} than this plan's (an older or newer auvspeed?); use a new --out",
            path.display()
        )));
    }
    // rows are written whole with their line end: a last line without one was cut off while being
    // written, even when what remains happens to parse (a number cut short still is one)
    let complete = text.ends_with('\n');
    let mut rows = Vec::new();
    for (i, l) in lines.iter().enumerate().skip(1) {
        if i + 1 == lines.len() && !complete {
            tracing::warn!("{}:{}: an unfinished last row is dropped and its run done again", path.display(), i + 1);
            break;
        }
        rows.push((i + 1, Row::parse(l, dvl).map_err(|e| CampaignError::Data(format!("{}:{}: {e}", path.display(), i + 1)))?));
    }
    Ok(rows)
}

/// Writes `rows` as a whole file (header first), through a temporary file renamed into place.
pub fn write_all(path: &Path, rows: &[Row], dvl: bool) -> Result<(), CampaignError> {
    let tmp = path.with_extension("csv.tmp");
    let mut text = header(dvl);
    text.push('\n');
    for r in rows {
        text.push_str(&r.to_line());
        text.push('\n');
    }
    std::fs::write(&tmp, text).map_err(|e| CampaignError::io(&tmp, e))?;
    std::fs::rename(&tmp, path).map_err(|e| CampaignError::io(path, e))
}

/// Appends rows one at a time, flushed each, to a file that starts with the header.
pub struct Appender {
    file: std::fs::File,
    path: std::path::PathBuf,
}

impl Appender {
    /// Opens `path` for appending (rewriting it first from `existing`, which drops an unfinished
    /// last row).
    pub fn open(path: &Path, existing: &[Row], dvl: bool) -> Result<Appender, CampaignError> {
        write_all(path, existing, dvl)?;
        let file = std::fs::OpenOptions::new().append(true).open(path).map_err(|e| CampaignError::io(path, e))?;
        Ok(Appender { file, path: path.to_path_buf() })
    }

    pub fn push(&mut self, row: &Row) -> Result<(), CampaignError> {
        let line = format!("{}\n", row.to_line());
        self.file.write_all(line.as_bytes()).and_then(|_| self.file.flush()).map_err(|e| CampaignError::io(&self.path, e))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(key: &str) -> Row {
        Row {
            key: key.into(),
            config: "switching".into(),
            strategy: "switching".into(),
            seed: 7,
            current_mps: 0.25,
            current_dir_deg: 90.0,
            spd_cruise_mps: 2.0,
            thr_cruise_n: 221.93456789012345,
            perturbation_rel: 0.0,
            ok: true,
            reason: String::new(),
            values: (0..METRICS.len()).map(|i| if i == 1 { None } else { Some(0.1 + i as f64 / 3.0) }).collect(),
        }
    }

    #[test]
    fn rows_read_back_bit_exact() {
        let r = row("switching/seed007/c0.25-090");
        assert_eq!(Row::parse(&r.to_line(), false).unwrap(), r);
        let mut f = row("x");
        f.ok = false;
        f.reason = "timeout, \"seq\" 4\nafter 8000 s".into();
        f.values = vec![None; METRICS.len()];
        let back = Row::parse(&f.to_line(), false).unwrap();
        assert!(!back.ok);
        assert_eq!(back.reason, "timeout, 'seq' 4 after 8000 s");
        // the engine never writes inf or NaN (an undefined metric is empty): a row with one is refused
        for bad in ["inf", "-inf", "NaN", "1e999"] {
            let line = r.to_line().replace(",0.1,", &format!(",{bad},"));
            let e = Row::parse(&line, false).unwrap_err();
            assert!(e.contains("field turn_overshoot_x_m") && e.contains("not finite"), "{bad}: {e}");
        }
        let e = Row::parse(&r.to_line().replace(",0.25,", ",inf,"), false).unwrap_err();
        assert!(e.contains("field current_mps `inf` is not finite"), "{e}");
    }

    /// What a fuzz target would check (the fuzz crate builds auvspeed without `sim`, where the
    /// campaign lives): every line one edit away from a real row (a byte replaced by one of a few
    /// characters that matter to the format, or the line cut) parses or is refused without a panic;
    /// one that parses has finite numbers and writes back to a line that parses to the same row.
    #[test]
    fn lines_one_edit_from_a_row_parse_or_are_refused_without_panic() {
        let mut f = row("switching/seed001/c0.25-090");
        let lines = [row("switching/seed001/c0.25-090").to_line(), {
            f.ok = false;
            f.reason = "timeout, 'seq' 4".into();
            f.values = vec![None; METRICS.len()];
            f.to_line()
        }];
        let (mut parsed, mut refused) = (0, 0);
        for line in &lines {
            let chars: Vec<char> = line.chars().collect();
            let mut variants: Vec<String> = (0..=chars.len()).map(|n| chars[..n].iter().collect()).collect();
            for i in 0..chars.len() {
                for c in [',', '"', 'x', 'e', '-', '.', '\0', 'é', ' '] {
                    let mut v = chars.clone();
                    v[i] = c;
                    variants.push(v.into_iter().collect());
                }
            }
            for v in variants {
                match Row::parse(&v, false) {
                    Ok(r) => {
                        parsed += 1;
                        let nums = [r.current_mps, r.current_dir_deg, r.spd_cruise_mps, r.thr_cruise_n, r.perturbation_rel];
                        assert!(nums.iter().chain(r.values.iter().flatten()).all(|x| x.is_finite()), "{v}");
                        let back = Row::parse(&r.to_line(), false).unwrap_or_else(|e| panic!("{v}: written back, refused: {e}"));
                        assert_eq!(back.to_line(), r.to_line(), "{v}");
                    }
                    Err(e) => {
                        refused += 1;
                        assert!(!e.is_empty());
                    }
                }
            }
        }
        assert!(parsed > 100 && refused > 100, "{parsed} parsed, {refused} refused");
    }

    #[test]
    fn an_unfinished_last_row_is_dropped_and_a_bad_middle_row_is_an_error() {
        let dir = std::env::temp_dir().join(format!("auvspeed-rows-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("runs.csv");
        let (a, b) = (row("a"), row("b"));
        let full = format!("{}\n{}\n{}\n", header(false), a.to_line(), b.to_line());
        std::fs::write(&p, &full[..full.len() - 10]).unwrap();
        assert_eq!(read(&p, false).unwrap(), vec![a.clone()]);
        std::fs::write(&p, format!("{}\nnot,a,row\n{}\n", header(false), b.to_line())).unwrap();
        let e = read(&p, false).unwrap_err().to_string();
        assert!(e.contains("runs.csv:2"), "{e}");
        let mut app = Appender::open(&p, std::slice::from_ref(&a), false).unwrap();
        app.push(&b).unwrap();
        assert_eq!(read(&p, false).unwrap(), vec![a.clone(), b]);
        // a DVL plan does not resume into a folder of the other kind, nor the other way round
        let e = read(&p, true).unwrap_err().to_string();
        assert!(e.contains("other columns (a plan without [dvl])"), "{e}");
        let mut d = a.clone();
        d.values.extend((0..DVL_METRICS.len()).map(|i| Some(i as f64 * 0.7)));
        write_all(&p, std::slice::from_ref(&d), true).unwrap();
        assert_eq!(read(&p, true).unwrap(), vec![d.clone()]);
        assert_eq!(d.metric("current_dir_rms_deg"), Some((DVL_METRICS.len() - 1) as f64 * 0.7));
        assert_eq!(a.metric("current_dir_rms_deg"), None);
        let e = read(&p, false).unwrap_err().to_string();
        assert!(e.contains("(a plan with [dvl])"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
