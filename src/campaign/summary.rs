//! `summary.md`: per configuration and metric the mean and its 95 % interval, and per strategy the
//! verdict against the constant-speed frontier **at equal mission time**.
//!
//! The frontier of one condition (seed, current) is the polyline through its constant-speed runs in
//! the (mission time, metric) plane. A strategy's run on that condition is compared with the
//! frontier's value at the run's own mission time (linear between the two constant-speed runs that
//! bracket it): d = metric − frontier(T). A run faster or slower than every constant-speed run has no
//! frontier value and is counted as out of range, not guessed. The mean of d over the conditions,
//! with its t interval, gives the verdict: **below** (better than going at a constant speed that
//! takes as long) when the whole interval is on the good side of 0, above when on the bad side, on
//! the frontier when it contains 0. The same polyline through (mission time, speed) gives each run's
//! *equivalent constant speed*.
//!
//! A polyline through a convex curve lies above it between its points: with a coarse frontier
//! (1.8 / 2.1 / 2.5 m/s) `pid` at 2.0 m/s, itself a frontier point, comes out 26 kJ "below" it.
//! So each pair also gets the interpolation's error as estimated from the curvature
//! through three neighbouring frontier runs ([`super::stats::interpolation_error`]); where its mean
//! reaches the metric's resolution with an interval that excludes 0, the verdict is marked and a
//! warning under the table gives the curvature-corrected difference and its verdict. The verdicts
//! stay those of the polyline (the correction is itself an estimate): the warning says that this
//! frontier cannot give them, and that frontier speeds around the strategy's equivalent speed can.
//!
//! A plan with `[dvl]` gets a section of its own after these ([`dvl`]): the estimation errors in and
//! out of the dropouts per estimator, and the Table 2 rows with dropouts minus without.

mod dvl;

use std::collections::BTreeMap;
use std::fmt::Write;

use super::plan::Expanded;
use super::rows::Row;
use super::stats::{Ci, Verdict, ci, interpolate, interpolation_error};
use crate::report::metrics::{METRICS, MetricInfo};

/// The abscissa of the frontier.
pub const TIME_KEY: &str = "mission_time_s";

/// Metrics without a verdict against the frontier: the abscissa itself, the mean speed (at equal
/// mission time it is equal by construction, up to the time spent off the path) and the switch
/// count (the constant-speed runs have none).
pub const NOT_JUDGED: [&str; 3] = [TIME_KEY, "mean_surge_mps", "strategy_switches"];

/// One strategy's comparison with the frontier for one metric.
#[derive(Debug, Clone, PartialEq)]
pub struct Paired {
    pub metric: &'static MetricInfo,
    /// d = strategy − frontier at equal mission time, over the conditions in range.
    pub diff: Option<Ci>,
    /// Conditions where the run's mission time lies outside the frontier's.
    pub out_of_range: usize,
    pub verdict: Verdict,
    /// The error of the frontier's linear interpolation at the strategy's mission time, estimated
    /// per pair from the curvature through three neighbouring frontier runs (frontier value −
    /// curve; positive on a convex frontier). `None` with fewer than three frontier speeds.
    pub interp_error: Option<Ci>,
    /// d + that error: the difference against the curvature-corrected frontier, over the same pairs.
    pub corrected: Option<Ci>,
}

impl Paired {
    /// Whether the interpolation's estimated error reaches the metric's resolution with an interval
    /// that excludes 0: then the frontier is too coarse for this verdict.
    pub fn too_coarse(&self) -> bool {
        self.interp_error.is_some_and(|b| matches!(Verdict::of(&b, true, resolution(self.metric.unit)), Verdict::Below | Verdict::Above))
    }
}

/// The smallest difference that matters, by unit: 1 cm, 0.1°, 1 mm/s, 1e-4 rad/s (0.006 °/s),
/// 1 kJ (0.05 % of a Table 1 mission), 1 s. A verdict needs the mean difference to reach it (see
/// [`Verdict::of`]); it is printed in the summary.
pub fn resolution(unit: &str) -> f64 {
    match unit {
        "m" => 0.01,
        "deg" => 0.1,
        "m/s" => 0.001,
        "rad/s" => 1e-4,
        "J" => 1000.0,
        "s" => 1.0,
        _ => 0.5,
    }
}

/// The unit a metric is shown in by `summary.md` and the factor from its SI column in `runs.csv`
/// (which stays SI): energy in kJ, the observer's velocity errors in mm/s and rate errors in °/s,
/// as the README and the DVL section print them; everything else as stored.
pub fn shown(m: &MetricInfo) -> (&'static str, f64) {
    match (m.unit, m.key.starts_with("observer_")) {
        ("J", _) => ("kJ", 1e-3),
        ("m/s", true) => ("mm/s", 1e3),
        ("rad/s", true) => ("°/s", 180.0 / std::f64::consts::PI),
        (u, _) => (u, 1.0),
    }
}

/// `c` scaled by `k` (mean and half-width).
fn scaled(c: Option<Ci>, k: f64) -> Option<Ci> {
    c.map(|c| Ci { n: c.n, mean: c.mean * k, half: c.half * k })
}

/// The frontier of one condition for metric `key`: (mission time, metric) of its constant-speed runs.
fn frontier_points(rows: &[&Row], key: &str) -> Vec<(f64, f64)> {
    rows.iter().filter_map(|r| Some((r.metric(TIME_KEY)?, r.metric(key)?))).collect()
}

/// Rows by condition key (the part of the run key after the configuration label).
fn by_condition(rows: &[Row], pick: impl Fn(&Row) -> bool) -> BTreeMap<String, Vec<&Row>> {
    let mut m: BTreeMap<String, Vec<&Row>> = BTreeMap::new();
    for r in rows.iter().filter(|r| r.ok && pick(r)) {
        let cond = r.key.split_once('/').map_or(r.key.as_str(), |(_, c)| c).to_string();
        m.entry(cond).or_default().push(r);
    }
    m
}

/// A current group: the conditions of one current (speed, direction towards); every direction of a
/// 0 m/s current is the one group "none". A speed law is judged in each group as well as pooled:
/// an average over currents can hide a group where it does worse.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Group {
    pub current_mps: f64,
    /// Towards, degrees clockwise from north; 0 for the still-water group.
    pub towards_deg: f64,
}

impl Group {
    pub fn of(r: &Row) -> Self {
        if r.current_mps == 0.0 {
            Group { current_mps: 0.0, towards_deg: 0.0 }
        } else {
            Group { current_mps: r.current_mps, towards_deg: r.current_dir_deg }
        }
    }
    pub fn label(&self) -> String {
        if self.current_mps == 0.0 { "no current".into() } else { format!("{} m/s → {}°", self.current_mps, self.towards_deg) }
    }
}

/// The current groups of the ok runs, by speed then direction.
pub fn groups(rows: &[Row]) -> Vec<Group> {
    let mut g: Vec<Group> = Vec::new();
    for r in rows.iter().filter(|r| r.ok) {
        let x = Group::of(r);
        if !g.contains(&x) {
            g.push(x);
        }
    }
    g.sort_by(|a, b| a.current_mps.total_cmp(&b.current_mps).then(a.towards_deg.total_cmp(&b.towards_deg)));
    g
}

/// One metric judged in every current group: the group verdicts, and the verdict over the groups
/// (**below** only if below in every group, above if above in any, else on), with the worst group.
#[derive(Debug, Clone, PartialEq)]
pub struct GroupVerdicts {
    pub metric: &'static MetricInfo,
    /// Per group (in [`groups`] order): the paired difference and its verdict.
    pub per_group: Vec<(Group, Option<Ci>, Verdict)>,
    pub every: Verdict,
    /// The group whose mean difference is worst for the metric.
    pub worst: Option<Group>,
}

/// [`against_frontier`] in each current group, per metric.
pub fn against_frontier_by_group(rows: &[Row], label: &str) -> Vec<GroupVerdicts> {
    let gs = groups(rows);
    let per: Vec<(Group, Vec<Paired>)> = gs.iter().map(|g| (*g, against_frontier_where(rows, label, |r| Group::of(r) == *g).0)).collect();
    let Some((_, first)) = per.first() else { return Vec::new() };
    (0..first.len())
        .map(|k| {
            let metric = first[k].metric;
            let per_group: Vec<(Group, Option<Ci>, Verdict)> = per.iter().map(|(g, p)| (*g, p[k].diff, p[k].verdict)).collect();
            let vs: Vec<Verdict> = per_group.iter().map(|x| x.2).collect();
            let every = if vs.contains(&Verdict::Above) {
                Verdict::Above
            } else if vs.iter().all(|v| *v == Verdict::Below) {
                Verdict::Below
            } else if vs.contains(&Verdict::Undecided) {
                Verdict::Undecided
            } else {
                Verdict::On
            };
            let bad = |c: &Ci| if metric.lower_is_better { c.mean } else { -c.mean };
            let worst =
                per_group.iter().filter_map(|(g, d, _)| Some((*g, bad(d.as_ref()?)))).max_by(|a, b| a.1.total_cmp(&b.1)).map(|(g, _)| g);
            GroupVerdicts { metric, per_group, every, worst }
        })
        .collect()
}

/// Paired differences of configuration `label` against the frontier, per metric (all but the
/// mission time), and its equivalent constant speed.
pub fn against_frontier(rows: &[Row], label: &str) -> (Vec<Paired>, Option<Ci>) {
    against_frontier_where(rows, label, |_| true)
}

/// [`against_frontier`] over the conditions whose rows `keep` accepts.
pub fn against_frontier_where(rows: &[Row], label: &str, keep: impl Fn(&Row) -> bool) -> (Vec<Paired>, Option<Ci>) {
    let frontier = by_condition(rows, |r| r.config.starts_with("const-") && keep(r));
    let runs = by_condition(rows, |r| r.config == label && keep(r));
    let mut speeds = Vec::new();
    for (cond, rs) in &runs {
        let (Some(run), Some(f)) = (rs.first(), frontier.get(cond)) else { continue };
        let pts: Vec<(f64, f64)> = f.iter().filter_map(|r| Some((r.metric(TIME_KEY)?, r.spd_cruise_mps))).collect();
        if let Some(u) = run.metric(TIME_KEY).and_then(|t| interpolate(&pts, t)) {
            speeds.push(u);
        }
    }
    let paired = METRICS
        .iter()
        .filter(|m| !NOT_JUDGED.contains(&m.key))
        .map(|m| {
            let (mut d, mut err, mut corrected) = (Vec::new(), Vec::new(), Vec::new());
            let mut out = 0;
            for (cond, rs) in &runs {
                let (Some(run), Some(f)) = (rs.first(), frontier.get(cond)) else { continue };
                let (Some(t), Some(v)) = (run.metric(TIME_KEY), run.metric(m.key)) else { continue };
                let pts = frontier_points(f, m.key);
                match interpolate(&pts, t) {
                    Some(fv) => {
                        d.push(v - fv);
                        if let Some(b) = interpolation_error(&pts, t) {
                            err.push(b);
                            corrected.push(v - fv + b);
                        }
                    }
                    None => out += 1,
                }
            }
            let diff = ci(&d);
            let verdict = diff.as_ref().map_or(Verdict::Undecided, |c| Verdict::of(c, m.lower_is_better, resolution(m.unit)));
            Paired { metric: m, diff, out_of_range: out, verdict, interp_error: ci(&err), corrected: ci(&corrected) }
        })
        .collect();
    (paired, ci(&speeds))
}

/// Least-squares slope of y on x; `None` with fewer than two distinct x.
pub fn slope(points: &[(f64, f64)]) -> Option<f64> {
    let n = points.len() as f64;
    if points.len() < 2 {
        return None;
    }
    let (mx, my) = (points.iter().map(|p| p.0).sum::<f64>() / n, points.iter().map(|p| p.1).sum::<f64>() / n);
    let sxx: f64 = points.iter().map(|p| (p.0 - mx).powi(2)).sum();
    let sxy: f64 = points.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    (sxx > 0.0).then(|| sxy / sxx)
}

/// How metric `key` depends on speed along the frontier: the least-squares slope against SPD_CRUISE
/// within each condition (so the seed's and the current's own level cancels), then the mean and
/// interval of those slopes over the conditions [metric unit per m/s].
pub fn frontier_slope(rows: &[Row], key: &str) -> Option<Ci> {
    let frontier = by_condition(rows, |r| r.config.starts_with("const-"));
    let slopes: Vec<f64> = frontier
        .values()
        .filter_map(|rs| slope(&rs.iter().filter_map(|r| Some((r.spd_cruise_mps, r.metric(key)?))).collect::<Vec<_>>()))
        .collect();
    ci(&slopes)
}

/// Mean and interval of metric `key` over the ok runs of configuration `label`.
pub fn config_ci(rows: &[Row], label: &str, key: &str) -> Option<Ci> {
    let v: Vec<f64> = rows.iter().filter(|r| r.ok && r.config == label).filter_map(|r| r.metric(key)).collect();
    ci(&v)
}

fn fmt_ci(c: Option<Ci>) -> String {
    match c {
        None => "—".into(),
        Some(c) if !c.half.is_finite() => format!("{} (n = 1)", sig(c.mean)),
        Some(c) => format!("{} ± {}", sig(c.mean), sig(c.half)),
    }
}

/// Four significant digits, plain notation.
fn sig(x: f64) -> String {
    if x == 0.0 || !x.is_finite() {
        return format!("{x}");
    }
    let digits = (3 - x.abs().log10().floor() as i32).clamp(0, 6) as usize;
    format!("{x:.digits$}")
}

/// The Markdown summary.
pub fn markdown(e: &Expanded, rows: &[Row], title: &str) -> String {
    let mut s = String::new();
    let ok = rows.iter().filter(|r| r.ok).count();
    let failed: Vec<&Row> = rows.iter().filter(|r| !r.ok).collect();
    let _ = writeln!(s, "# Campaign: {title}\n");
    let currents: Vec<String> = e.plan.current.speeds_mps.iter().map(|c| format!("{c}")).collect();
    let dirs: Vec<String> = e.plan.current.directions_deg.iter().map(|d| format!("{d}°")).collect();
    let _ = writeln!(
        s,
        "{} runs of {} planned ({ok} ok, {} failed): {} configurations × {} conditions ({} seeds × currents {{{}}} m/s × directions {{{}}}; a 0 m/s current once). Mission `{}`, {} sensors, plant {}.\n",
        rows.len(),
        e.jobs.len(),
        failed.len(),
        e.configs.len(),
        e.conditions.len(),
        e.conditions.iter().map(|c| c.seed).collect::<std::collections::BTreeSet<_>>().len(),
        currents.join(", "),
        dirs.join(", "),
        e.plan.mission.display(),
        if e.plan.truth_sensors { "noise-free" } else { "noisy" },
        match &e.plan.perturbation {
            Some(p) => format!(
                "perturbed (each hydrodynamic derivative × (1 + e), e uniform in ±{}; the companion keeps the nominal model)",
                p.rel
            ),
            None => "nominal".into(),
        } + if e.plant_form == auv_sitl::plant::PlantForm::Published { ", in its published form" } else { "" }
    );
    let _ = writeln!(s, "Every cell is the mean over the conditions ± the half-width of its 95 % confidence interval (Student's t).\n");

    let strategies: Vec<&str> = e.configs.iter().filter(|c| !c.frontier).map(|c| c.label.as_str()).collect();
    let frontier: Vec<&super::plan::Config> = e.configs.iter().filter(|c| c.frontier).collect();
    let _ = writeln!(s, "## Strategies\n");
    let _ = writeln!(s, "| metric | {} |", strategies.join(" | "));
    let _ = writeln!(s, "|---|{}", "---|".repeat(strategies.len()));
    for m in METRICS {
        let (unit, k) = shown(m);
        let cells: Vec<String> = strategies.iter().map(|l| fmt_ci(scaled(config_ci(rows, l, m.key), k))).collect();
        let _ = writeln!(s, "| {} [{unit}] | {} |", m.title, cells.join(" | "));
    }

    if !frontier.is_empty() {
        let _ = writeln!(s, "\n## The constant-speed frontier (`pid` at SPD_CRUISE, THR_CRUISE at its trim thrust)\n");
        let _ =
            writeln!(s, "| metric | {} |", frontier.iter().map(|c| format!("{:.2} m/s", c.spd_cruise_mps)).collect::<Vec<_>>().join(" | "));
        let _ = writeln!(s, "|---|{}", "---|".repeat(frontier.len()));
        for m in METRICS {
            let (unit, k) = shown(m);
            let cells: Vec<String> = frontier.iter().map(|c| fmt_ci(scaled(config_ci(rows, &c.label, m.key), k))).collect();
            let _ = writeln!(s, "| {} [{unit}] | {} |", m.title, cells.join(" | "));
        }
        let _ = writeln!(s, "\n## How each metric depends on speed\n");
        let _ = writeln!(
            s,
            "The least-squares slope of the metric against the constant speed, within each condition, then mean ± 95 % interval over the conditions. An interval that contains 0 means no dependence on speed was found at this resolution: a speed law cannot move that row in this plant.\n"
        );
        let _ = writeln!(
            s,
            "| metric | slope [unit per m/s] | conditions | over {:.2}…{:.2} m/s |",
            frontier.first().map_or(0.0, |c| c.spd_cruise_mps),
            frontier.last().map_or(0.0, |c| c.spd_cruise_mps)
        );
        let _ = writeln!(s, "|---|---|---|---|");
        for m in METRICS.iter().filter(|m| m.key != "strategy_switches") {
            let (unit, k) = shown(m);
            let c = scaled(frontier_slope(rows, m.key), k);
            let span = frontier.last().map_or(0.0, |l| l.spd_cruise_mps) - frontier.first().map_or(0.0, |f| f.spd_cruise_mps);
            let whole = c.map_or("—".to_string(), |c| format!("{} {unit}", sig(c.mean * span)));
            let _ = writeln!(s, "| {} [{unit}] | {} | {} | {whole} |", m.title, fmt_ci(c), c.map_or(0, |c| c.n));
        }
        let _ = writeln!(s, "\n## Against the frontier at equal mission time\n");
        let _ = writeln!(
            s,
            "d = strategy − frontier at the strategy's own mission time, paired on the condition (same seed, same current); mean ± 95 % interval over the pairs. *Below* means better than a constant speed that takes as long: the interval excludes 0 and the mean difference reaches the metric's resolution (the smallest difference that matters).\n"
        );
        for l in &strategies {
            let (paired, u_eq) = against_frontier(rows, l);
            let _ = writeln!(s, "### {l}\n");
            let _ = writeln!(s, "Equivalent constant speed (the frontier's speed at the same mission time): {} m/s.\n", fmt_ci(u_eq));
            let _ = writeln!(s, "| metric | d = {l} − frontier | pairs | out of range | resolution | verdict |");
            let _ = writeln!(s, "|---|---|---|---|---|---|");
            for p in &paired {
                let (unit, k) = shown(p.metric);
                let _ = writeln!(
                    s,
                    "| {} [{unit}] | {} | {} | {} | {} | {}{} |",
                    p.metric.title,
                    fmt_ci(scaled(p.diff, k)),
                    p.diff.map_or(0, |d| d.n),
                    p.out_of_range,
                    if k == 1.0 { resolution(p.metric.unit).to_string() } else { sig(resolution(p.metric.unit) * k) },
                    p.verdict.text(),
                    if p.too_coarse() { " ⚠" } else { "" }
                );
            }
            let _ = writeln!(s);
            coarse_warning(&mut s, &paired, frontier.len());
            group_table(&mut s, rows, l);
        }
    }
    dvl::section(&mut s, e, rows);
    if !failed.is_empty() {
        let _ = writeln!(s, "## Failed runs\n");
        for r in failed {
            let _ = writeln!(s, "- `{}`: {}", r.key, r.reason);
        }
    }
    s
}

/// Under a strategy's table: the metrics whose verdict the frontier is too coarse to give
/// ([`Paired::too_coarse`]), with the interpolation's estimated error and the corrected difference;
/// or, with fewer than three frontier speeds, that the error cannot be estimated.
fn coarse_warning(s: &mut String, paired: &[Paired], frontier_speeds: usize) {
    if frontier_speeds < 3 {
        if paired.iter().any(|p| p.diff.is_some()) {
            let _ = writeln!(
                s,
                "With {frontier_speeds} frontier speeds the error of the linear interpolation between them cannot be estimated (it needs three): on a curved frontier the differences above are biased by it.\n"
            );
        }
        return;
    }
    let coarse: Vec<&Paired> = paired.iter().filter(|p| p.too_coarse()).collect();
    if coarse.is_empty() {
        return;
    }
    let _ = writeln!(
        s,
        "⚠ **The frontier is too coarse for {} of these verdicts.** The frontier is linear between its constant-speed runs; the curvature through three neighbouring runs says that line is off, at the strategy's mission time, by more than the metric's resolution (positive where the frontier is convex: the line lies above it, and every difference d reads low by that much, a strategy looking better than it is on a metric where lower is better). The verdicts above are the line's; these are against the curvature-corrected frontier, itself an estimate (a parabola through three runs): where the two verdicts differ neither holds. Add frontier speeds around the equivalent constant speed to decide.\n",
        coarse.len()
    );
    let _ = writeln!(s, "| metric | interpolation error (line − curve) | d, corrected | verdict, corrected |");
    let _ = writeln!(s, "|---|---|---|---|");
    for p in coarse {
        let (unit, k) = shown(p.metric);
        let v = p.corrected.as_ref().map_or(Verdict::Undecided, |c| Verdict::of(c, p.metric.lower_is_better, resolution(p.metric.unit)));
        let _ = writeln!(
            s,
            "| {} [{unit}] | {} | {} | {} |",
            p.metric.title,
            fmt_ci(scaled(p.interp_error, k)),
            fmt_ci(scaled(p.corrected, k)),
            v.text()
        );
    }
    let _ = writeln!(s);
}

/// The per-group table of strategy `l`: d ± interval and verdict in each current group, the
/// verdict over every group and the worst one.
fn group_table(s: &mut String, rows: &[Row], l: &str) {
    let by_group = against_frontier_by_group(rows, l);
    let gs = groups(rows);
    if gs.len() < 2 {
        return;
    }
    let _ = writeln!(
        s,
        "#### {l}, in each current group
"
    );
    let _ = writeln!(
        s,
        "The same paired difference within each current group (n = the seeds of the group). Below the frontier *in every group* only if below in each; above if above in any.\n"
    );
    let heads: Vec<String> = gs.iter().map(Group::label).collect();
    let _ = writeln!(s, "| metric | {} | in every group | worst group |", heads.join(" | "));
    let _ = writeln!(s, "|---|{}---|---|", "---|".repeat(gs.len()));
    for v in &by_group {
        let (unit, k) = shown(v.metric);
        let cells: Vec<String> = v
            .per_group
            .iter()
            .map(|(_, d, verdict)| {
                let mark = match verdict {
                    Verdict::Below => " ✓",
                    Verdict::Above => " ✗",
                    _ => "",
                };
                format!("{}{mark}", fmt_ci(scaled(*d, k)))
            })
            .collect();
        let worst = v.worst.map_or("—".into(), |g| g.label());
        let _ = writeln!(s, "| {} [{unit}] | {} | {} | {worst} |", v.metric.title, cells.join(" | "), v.every.text());
    }
    let switches: Vec<String> = gs
        .iter()
        .map(|g| {
            let v: Vec<f64> =
                rows.iter().filter(|r| r.ok && r.config == l && Group::of(r) == *g).filter_map(|r| r.metric("strategy_switches")).collect();
            fmt_ci(ci(&v))
        })
        .collect();
    if switches.iter().any(|c| c != "—") {
        let _ = writeln!(s, "| Strategy switches a mission (the value, not a difference) | {} | | |", switches.join(" | "));
    }
    let _ = writeln!(s, "\n✓ below the frontier in that group, ✗ above it.\n");
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_summary_shows_kj_mm_per_s_and_deg_per_s_as_the_readme() {
        let by = |k: &str| METRICS.iter().find(|m| m.key == k).unwrap();
        assert_eq!(shown(by("energy_j")), ("kJ", 1e-3));
        assert_eq!(shown(by("observer_rms_u_mps")), ("mm/s", 1e3));
        assert_eq!(shown(by("observer_rms_r_radps")).0, "°/s");
        assert_eq!(shown(by("mean_surge_mps")), ("m/s", 1.0));
        assert_eq!(shown(by("mission_time_s")), ("s", 1.0));
        let c = scaled(Some(Ci { n: 3, mean: 2500.0, half: 100.0 }), 1e-3).unwrap();
        assert_eq!(fmt_ci(Some(c)), "2.500 ± 0.1000");
    }

    fn row(config: &str, cond: &str, u: f64, time_s: f64, x_m: f64) -> Row {
        let mut values = vec![None; METRICS.len()];
        for (i, m) in METRICS.iter().enumerate() {
            if m.key == TIME_KEY {
                values[i] = Some(time_s);
            } else if i == 0 {
                values[i] = Some(x_m);
            }
        }
        Row {
            key: format!("{config}/{cond}"),
            config: config.into(),
            strategy: "pid".into(),
            seed: 1,
            current_mps: 0.0,
            current_dir_deg: 0.0,
            spd_cruise_mps: u,
            thr_cruise_n: 0.0,
            perturbation_rel: 0.0,
            ok: true,
            reason: String::new(),
            values,
        }
    }

    #[test]
    fn a_strategy_below_on_average_but_above_in_one_group_is_not_below_in_every_group() {
        // frontier per condition: time 100 → 10, time 200 → 5; the strategy at time 150 is 3 below
        // it in still water and in a current towards 90°, 0.5 above it in one towards 0° (3 seeds each)
        let mut rows = Vec::new();
        for (k, noise) in [0.0, 0.3, -0.2].iter().enumerate() {
            for (cur, dir, delta) in [(0.0, 0.0, -3.0), (0.5, 0.0, 0.5), (0.5, 90.0, -3.0)] {
                let c = format!("seed{k:03}/c{cur:.2}-{dir:03}");
                let mut push = |config: &str, u: f64, t: f64, x: f64| {
                    let mut r = row(config, &c, u, t, x);
                    (r.current_mps, r.current_dir_deg) = (cur, dir);
                    rows.push(r);
                };
                push("const-2.00", 2.0, 100.0, 10.0 + noise);
                push("const-1.00", 1.0, 200.0, 5.0 + noise);
                push("law", 0.0, 150.0, 7.5 + noise + delta + 0.01 * k as f64);
            }
        }
        let first = METRICS[0].key;
        let (p, _) = against_frontier(&rows, "law");
        assert_eq!(p.iter().find(|p| p.metric.key == first).unwrap().verdict, Verdict::Below, "pooled, it looks better");
        let g = against_frontier_by_group(&rows, "law");
        let v = g.iter().find(|v| v.metric.key == first).unwrap();
        assert_eq!(v.per_group.iter().map(|x| x.2).collect::<Vec<_>>(), [Verdict::Below, Verdict::Above, Verdict::Below]);
        assert_eq!(v.every, Verdict::Above);
        assert_eq!(v.worst, Some(Group { current_mps: 0.5, towards_deg: 0.0 }));
        assert!((v.per_group[1].1.unwrap().mean - 0.51).abs() < 1e-12);
    }

    #[test]
    fn a_frontier_point_between_coarse_frontier_runs_is_flagged_not_silently_below() {
        // on a convex frontier (metric 0.01·(T − 50)² per condition, a seed's own level on top) the
        // chord from T = 100 to 150 lies above the curve; a strategy *on* the curve at T = 125
        // comes out 6.25 below it, "better", with an interval as tight as the noise allows
        let mut rows = Vec::new();
        for (k, level) in [0.0, 0.4, -0.3, 0.2].iter().enumerate() {
            let c = format!("seed{k:03}/c0.00-000");
            let y = |t: f64| 0.01 * (t - 50.0) * (t - 50.0) + level;
            rows.push(row("const-2.50", &c, 2.5, 100.0, y(100.0)));
            rows.push(row("const-1.67", &c, 1.67, 150.0, y(150.0)));
            rows.push(row("const-1.00", &c, 1.0, 250.0, y(250.0)));
            rows.push(row("on-curve", &c, 0.0, 125.0, y(125.0) + [0.02, -0.02, 0.01, -0.01][k]));
        }
        let first = METRICS[0].key;
        let (p, _) = against_frontier(&rows, "on-curve");
        let x = p.iter().find(|p| p.metric.key == first).unwrap();
        // the line's verdict stands, but it is flagged: the estimated error is the whole difference
        assert_eq!(x.verdict, Verdict::Below);
        assert!((x.diff.unwrap().mean + 6.25).abs() < 1e-9, "{x:?}");
        assert!(x.too_coarse(), "{x:?}");
        assert!((x.interp_error.unwrap().mean - 6.25).abs() < 1e-9, "{x:?}");
        let c = x.corrected.unwrap();
        assert!(c.mean.abs() < 1e-9 && Verdict::of(&c, true, resolution(x.metric.unit)) == Verdict::On, "{c:?}");
        let mut s = String::new();
        coarse_warning(&mut s, &p, 3);
        assert!(s.contains("too coarse for 1 of these verdicts") && s.contains("| 6.250 ± "), "{s}");
        assert!(s.contains("| on the frontier |"), "{s}");
        // a strategy at a frontier run's own time: no error, no warning
        let at_run: Vec<Row> = rows
            .iter()
            .filter(|r| r.config != "on-curve")
            .cloned()
            .chain(rows.iter().filter(|r| r.config == "const-1.67").map(|r| Row {
                config: "at-run".into(),
                key: r.key.replace("const-1.67", "at-run"),
                ..r.clone()
            }))
            .collect();
        let (p, _) = against_frontier(&at_run, "at-run");
        assert!(p.iter().all(|p| !p.too_coarse()), "{p:?}");
        let mut s = String::new();
        coarse_warning(&mut s, &p, 3);
        assert!(s.is_empty(), "{s}");
        // two frontier speeds: no curvature, said so
        let mut s = String::new();
        coarse_warning(&mut s, &p, 2);
        assert!(s.contains("cannot be estimated"), "{s}");
    }

    #[test]
    fn the_slope_of_a_line_is_found_per_condition() {
        assert_eq!(slope(&[(1.0, 3.0), (2.0, 5.0), (3.0, 7.0)]), Some(2.0));
        assert_eq!(slope(&[(1.0, 3.0), (1.0, 5.0)]), None);
        let mut rows = Vec::new();
        // metric = 10 + 4 u + a per-condition offset: the slope is 4 whatever the offsets
        for (k, off) in [0.0, 5.0, -3.0].iter().enumerate() {
            let c = format!("seed{k:03}/c0.00-000");
            for u in [1.8, 2.0, 2.4] {
                rows.push(row(&format!("const-{u:.2}"), &c, u, 100.0 / u, 10.0 + 4.0 * u + off));
            }
        }
        let s = frontier_slope(&rows, METRICS[0].key).unwrap();
        assert_eq!(s.n, 3);
        assert!((s.mean - 4.0).abs() < 1e-9 && s.half < 1e-9, "{s:?}");
    }

    #[test]
    fn a_strategy_below_the_frontier_is_found_below_and_one_on_it_on() {
        // frontier per condition: time 100 → metric 10, time 200 → metric 5 (faster = worse)
        let mut rows = Vec::new();
        for (k, noise) in [0.0, 0.3, -0.2, 0.1].iter().enumerate() {
            let c = format!("seed{k:03}/c0.00-000");
            rows.push(row("const-2.00", &c, 2.0, 100.0, 10.0 + noise));
            rows.push(row("const-1.00", &c, 1.0, 200.0, 5.0 + noise));
            // at time 150 the frontier gives 7.5 (+ noise): "better" is 1 m below it, "same" on it
            rows.push(row("better", &c, 0.0, 150.0, 6.5 + noise + 0.01 * k as f64));
            rows.push(row("same", &c, 0.0, 150.0, 7.5 + noise + [0.05, -0.05, 0.02, -0.02][k]));
            // outside the frontier's time range: not compared
            rows.push(row("fast", &c, 0.0, 90.0, 1.0));
        }
        let first = METRICS[0].key;
        let (p, u) = against_frontier(&rows, "better");
        let x = p.iter().find(|p| p.metric.key == first).unwrap();
        assert_eq!(x.verdict, Verdict::Below);
        let d = x.diff.unwrap();
        assert_eq!(d.n, 4);
        assert!((d.mean - (-1.0 + 0.015)).abs() < 1e-12, "{d:?}");
        assert!((u.unwrap().mean - 1.5).abs() < 1e-12);
        let (p, _) = against_frontier(&rows, "same");
        assert_eq!(p.iter().find(|p| p.metric.key == first).unwrap().verdict, Verdict::On);
        let (p, u) = against_frontier(&rows, "fast");
        let x = p.iter().find(|p| p.metric.key == first).unwrap();
        assert_eq!((x.out_of_range, x.verdict), (4, Verdict::Undecided));
        assert!(u.is_none());
    }
}
