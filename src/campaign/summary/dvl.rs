//! The DVL section of `summary.md` (a plan with `[dvl]`, [`crate::campaign::dvl`]): per estimator
//! (with several strategies, per strategy) the estimation errors during the dropouts and while
//! locked, the current estimate, the first estimator with dropouts minus each other one, the Table 2
//! rows of each estimator with dropouts minus the first without (`ts-locked`), and each `X-aided`
//! minus its `X`. Pooled over the conditions, then in each current group. Every cell is a mean over
//! the conditions ± the half-width of its 95 % interval (Student's t); differences are paired by
//! condition (seed, current).

use std::collections::BTreeMap;
use std::fmt::Write;

use super::{Group, groups};
use crate::campaign::plan::Expanded;
use crate::campaign::rows::Row;
use crate::campaign::stats::{Ci, ci};

/// One line of the tables: a configuration, the name it is shown by, whether it has dropouts.
#[derive(Debug, Clone)]
struct Line {
    label: String,
    name: String,
    dropouts: bool,
}

const MM: f64 = 1e3;
const DEG: f64 = 180.0 / std::f64::consts::PI;

/// The five states: (title, column suffix, scale to the shown unit, digits).
const STATES: [(&str, &str, f64, usize); 5] = [
    ("û [mm/s]", "u_mps", MM, 1),
    ("v̂ [mm/s]", "v_mps", MM, 1),
    ("ŵ [mm/s]", "w_mps", MM, 1),
    ("q̂ [°/s]", "q_radps", DEG, 3),
    ("r̂ [°/s]", "r_radps", DEG, 3),
];

/// The Table 2 rows compared with and without dropouts: (title, metric, scale, digits).
const TABLE2: [(&str, &str, f64, usize); 8] = [
    ("Turn overshoot along x [m]", "turn_overshoot_x_m", 1.0, 2),
    ("Turn overshoot along y [m]", "turn_overshoot_y_m", 1.0, 2),
    ("Dive overshoot [m]", "dive_overshoot_m", 1.0, 3),
    ("Surfacing overshoot [m]", "surfacing_overshoot_m", 1.0, 3),
    ("Max heel on survey legs [deg]", "max_heel_deg", 1.0, 2),
    ("Mission time [s]", "mission_time_s", 1.0, 1),
    ("Propulsive energy [kJ]", "energy_j", 1e-3, 1),
    ("RMS cross-track error [m]", "rms_cross_track_m", 1.0, 3),
];

fn fmt(c: Option<Ci>, digits: usize, signed: bool) -> String {
    let m = |x: f64| if signed { format!("{x:+.digits$}") } else { format!("{x:.digits$}") };
    match c {
        None => "—".into(),
        Some(c) if c.half.is_finite() => format!("{} ± {:.digits$}", m(c.mean), c.half),
        Some(c) => format!("{} (n = 1)", m(c.mean)),
    }
}

/// The ok rows of one current group (None: all), by configuration label and condition key.
struct Index<'a> {
    by: BTreeMap<(&'a str, &'a str), &'a Row>,
}

impl<'a> Index<'a> {
    fn new(rows: &'a [Row], group: Option<Group>) -> Self {
        let by = rows
            .iter()
            .filter(|r| r.ok && group.is_none_or(|g| Group::of(r) == g))
            .map(|r| ((r.config.as_str(), r.key.split_once('/').map_or(r.key.as_str(), |(_, c)| c)), r))
            .collect();
        Index { by }
    }

    fn values(&self, label: &str, key: &str, scale: f64) -> Vec<f64> {
        self.by.iter().filter(|((l, _), _)| *l == label).filter_map(|(_, r)| r.metric(key).map(|v| v * scale)).collect()
    }

    /// (a, b) on the conditions where both have the metric.
    fn pairs(&self, a: &str, b: &str, key: &str, scale: f64) -> Vec<(f64, f64)> {
        self.by
            .iter()
            .filter(|((l, _), _)| *l == a)
            .filter_map(|((_, c), r)| {
                let x = r.metric(key)?;
                let y = self.by.get(&(b, *c))?.metric(key)?;
                Some((x * scale, y * scale))
            })
            .collect()
    }

    fn diff(&self, a: &str, b: &str, key: &str, scale: f64) -> Option<Ci> {
        ci(&self.pairs(a, b, key, scale).iter().map(|(x, y)| x - y).collect::<Vec<_>>())
    }

    /// Mean of a over mean of b on the same pairs.
    fn ratio(&self, a: &str, b: &str, key: &str) -> Option<f64> {
        let p = self.pairs(a, b, key, 1.0);
        let (sa, sb): (f64, f64) =
            p.iter().filter(|(x, y)| x.is_finite() && y.is_finite()).fold((0.0, 0.0), |s, (x, y)| (s.0 + x, s.1 + y));
        (!p.is_empty() && sb != 0.0).then(|| sa / sb)
    }
}

/// The lines of each block: per strategy with an `estimators` axis, else one block of the
/// strategies.
fn blocks(e: &Expanded) -> Vec<(Option<String>, Vec<Line>)> {
    let with_estimators = e.configs.iter().any(|c| c.estimator.is_some());
    if !with_estimators {
        let lines = e
            .configs
            .iter()
            .filter(|c| !c.frontier)
            .map(|c| Line { label: c.label.clone(), name: c.label.clone(), dropouts: c.dropouts })
            .collect();
        return vec![(None, lines)];
    }
    e.strategies
        .iter()
        .map(|st| {
            let lines = e
                .configs
                .iter()
                .filter(|c| c.strategy == *st)
                .filter_map(|c| Some(Line { label: c.label.clone(), name: c.estimator?.name.to_string(), dropouts: c.dropouts }))
                .collect();
            ((e.strategies.len() > 1).then(|| format!("`{st}`")), lines)
        })
        .collect()
}

/// The section (nothing for a plan without `[dvl]`).
pub fn section(s: &mut String, e: &Expanded, rows: &[Row]) {
    let Some(d) = &e.plan.dvl else { return };
    let _ = writeln!(s, "\n## DVL dropouts\n");
    let _ = writeln!(
        s,
        "A long-range DVL (bottom track to {} m); {} dropouts of {} s per mission, placed by the seed in [{}, {}] s at least {} s apart, the same for every configuration of a condition; estimates at {} Hz. \"During\" the dropouts = the truth log's `dvl_locked` = 0; errors over the mission window, the current's after 600 s. Means over the conditions ± 95 % intervals (t, n − 1); differences paired by condition (seed, current).\n",
        d.max_range_m, d.count, d.length_s, d.from_s, d.to_s, d.min_gap_s, e.estimates_hz
    );
    let gs = groups(rows);
    for (title, lines) in blocks(e) {
        if let Some(t) = &title {
            let _ = writeln!(s, "### {t}\n");
        }
        let _ = writeln!(s, "| estimator | configuration | dropouts | runs |\n|---|---|---|---:|");
        for l in &lines {
            let runs = rows.iter().filter(|r| r.ok && r.config == l.label).count();
            let what = e.configs.iter().find(|c| c.label == l.label).and_then(|c| c.estimator).map_or("", |x| x.what);
            let _ = writeln!(s, "| `{}` {what} | `{}` | {} | {runs} |", l.name, l.label, if l.dropouts { "yes" } else { "no" });
        }
        let _ = writeln!(s);
        let hd = if title.is_some() { "####" } else { "###" };
        let _ = writeln!(s, "{hd} All conditions\n");
        tables(s, &Index::new(rows, None), &lines, true);
        if gs.len() > 1 {
            for g in &gs {
                let _ = writeln!(s, "{hd} Current group: {}\n", g.label());
                tables(s, &Index::new(rows, Some(*g)), &lines, false);
            }
        }
    }
}

fn tables(s: &mut String, ix: &Index, lines: &[Line], pooled: bool) {
    let drop: Vec<&Line> = lines.iter().filter(|l| l.dropouts).collect();
    let heads: Vec<&str> = STATES.iter().map(|x| x.0).collect();
    if !drop.is_empty() {
        let _ = writeln!(
            s,
            "RMS error during the dropouts:\n\n| estimator | {} | current [m/s] | dropout time [s] |\n|---|{}---:|---:|",
            heads.join(" | "),
            "---:|".repeat(5)
        );
        for l in &drop {
            let mut cells: Vec<String> =
                STATES.iter().map(|(_, k, sc, dg)| fmt(ci(&ix.values(&l.label, &format!("dropout_rms_{k}"), *sc)), *dg, false)).collect();
            cells.push(fmt(ci(&ix.values(&l.label, "current_dropout_rms_mps", 1.0)), 3, false));
            cells.push(fmt(ci(&ix.values(&l.label, "dvl_dropout_s", 1.0)), 0, false));
            let _ = writeln!(s, "| `{}` | {} |", l.name, cells.join(" | "));
        }
        let _ = writeln!(s);
        if pooled {
            let _ = writeln!(s, "Max error during the dropouts:\n\n| estimator | {} |\n|---|{}", heads.join(" | "), "---:|".repeat(5));
            for l in &drop {
                let cells: Vec<String> = STATES
                    .iter()
                    .map(|(_, k, sc, dg)| fmt(ci(&ix.values(&l.label, &format!("dropout_max_{k}"), *sc)), *dg, false))
                    .collect();
                let _ = writeln!(s, "| `{}` | {} |", l.name, cells.join(" | "));
            }
            let _ = writeln!(s);
        }
    }
    let _ = writeln!(
        s,
        "RMS error while locked, and the current (SPD_CUR_N/E against the plant's) after 600 s:\n\n| estimator | {} | current [m/s] | current speed [m/s] | current direction [°] |\n|---|{}---:|---:|---:|",
        heads.join(" | "),
        "---:|".repeat(5)
    );
    for l in lines {
        let mut cells: Vec<String> =
            STATES.iter().map(|(_, k, sc, dg)| fmt(ci(&ix.values(&l.label, &format!("locked_rms_{k}"), *sc)), *dg, false)).collect();
        cells.push(fmt(ci(&ix.values(&l.label, "current_locked_rms_mps", 1.0)), 3, false));
        cells.push(fmt(ci(&ix.values(&l.label, "current_speed_rms_mps", 1.0)), 3, false));
        cells.push(fmt(ci(&ix.values(&l.label, "current_dir_rms_deg", 1.0)), 1, false));
        let _ = writeln!(s, "| `{}` | {} |", l.name, cells.join(" | "));
    }
    let _ = writeln!(s);
    if let Some((r, others)) = drop.split_first()
        && !others.is_empty()
    {
        let _ = writeln!(
            s,
            "RMS error during the dropouts, `{}` minus each (ratio of the means in brackets):\n\n| estimator | {} |\n|---|{}",
            r.name,
            heads.join(" | "),
            "---:|".repeat(5)
        );
        for l in others {
            let cells: Vec<String> = STATES
                .iter()
                .map(|(_, k, sc, dg)| {
                    let key = format!("dropout_rms_{k}");
                    let ratio = ix.ratio(&r.label, &l.label, &key).map_or(String::new(), |q| format!(" ({q:.2})"));
                    format!("{}{ratio}", fmt(ix.diff(&r.label, &l.label, &key, *sc), *dg, true))
                })
                .collect();
            let _ = writeln!(s, "| `{}` − `{}` | {} |", r.name, l.name, cells.join(" | "));
        }
        let _ = writeln!(s);
    }
    if let Some(locked) = lines.iter().find(|l| !l.dropouts)
        && !drop.is_empty()
    {
        let _ = writeln!(
            s,
            "Table 2 rows with dropouts minus without (each estimator minus `{}`):\n\n| row | `{}` | {} |\n|---|---:|{}",
            locked.name,
            locked.name,
            drop.iter().map(|l| format!("`{}` − locked", l.name)).collect::<Vec<_>>().join(" | "),
            "---:|".repeat(drop.len())
        );
        for (title, key, sc, dg) in TABLE2 {
            let mut cells = vec![fmt(ci(&ix.values(&locked.label, key, sc)), dg, false)];
            cells.extend(drop.iter().map(|l| fmt(ix.diff(&l.label, &locked.label, key, sc), dg, true)));
            let _ = writeln!(s, "| {title} | {} |", cells.join(" | "));
        }
        let _ = writeln!(s);
    }
    let twins: Vec<(&Line, &Line)> = lines
        .iter()
        .filter_map(|a| {
            let base = a.name.strip_suffix("-aided")?;
            Some((a, lines.iter().find(|b| b.name == base)?))
        })
        .collect();
    if !twins.is_empty() {
        let _ = writeln!(
            s,
            "What aiding changes (each aided estimator minus its unaided twin):\n\n| row | {} |\n|---|{}",
            twins.iter().map(|(a, b)| format!("`{}` − `{}`", a.name, b.name)).collect::<Vec<_>>().join(" | "),
            "---:|".repeat(twins.len())
        );
        let rows = TABLE2.iter().copied().chain(std::iter::once(("û RMS during the dropouts [mm/s]", "dropout_rms_u_mps", MM, 1)));
        for (title, key, sc, dg) in rows {
            let cells: Vec<String> = twins.iter().map(|(a, b)| fmt(ix.diff(&a.label, &b.label, key, sc), dg, true)).collect();
            let _ = writeln!(s, "| {title} | {} |", cells.join(" | "));
        }
        let _ = writeln!(s);
    }
}
