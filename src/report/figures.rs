//! Figures like the paper's Figures 3–10, the three strategies overlaid, as PNG and SVG (plotters,
//! text rendered with ab_glyph from the DejaVu Sans file committed in `assets/`, so nothing depends
//! on the machine's fonts):
//!
//! | file | paper | what |
//! |---|---|---|
//! | `fig03_trajectory` | Fig. 3 | projected 3-D trajectory, with the XY (plan) and XZ projections; S start, E end |
//! | `fig04_surge` | Fig. 4 | surge speed u(t) |
//! | `fig05_sway` | Fig. 5 | sway velocity v(t) |
//! | `fig06_heel`, `fig07_heel_zoom` | Figs. 6–7 | heel (roll) φ(t), and around the first turn at depth |
//! | `fig08_yaw`, `fig09_yaw_zoom` | Figs. 8–9 | yaw ψ(t) (unwrapped), and around the first turn at depth |
//! | `fig10_pitch` | Fig. 10 | pitch (trim) θ(t) |
//! | `fig11_sigma` | — | active strategy σ(t) (1 lever plane, 2 vertical plane, 3 speed kept; 0 = baseline) |
//! | `fig12_ucom` | — | speed command u_com(t) (the thrust baseline reports û: it has no command) |
//! | `fig13_corner_speed`, `fig14_corner_heel` | — | u and φ against the path flown from the leg switch at the first corner at depth (− before it) |
//! | `fig15_dive_speed` | — | u against the depth still to go to the dive's target (the level-off) |
//!
//! Time axes are simulated seconds since the run's mission started. The zooms are aligned on each
//! run's own arrival at the first corner between two horizontal legs (Table 1: waypoint 4,
//! (300, 1000, 170)), since the three runs reach it at different times.

use std::path::{Path, PathBuf};
use std::sync::Once;

use plotters::coord::Shift;
use plotters::prelude::*;

use super::metrics::{MissionGeometry, leg_axis, mission_window};
use super::{LoadedRun, ReportError};
use crate::speed::StrategyKind;

static FONT: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");
static FONT_ONCE: Once = Once::new();

pub(crate) fn register_font() {
    FONT_ONCE.call_once(|| {
        if plotters::style::register_font("sans-serif", FontStyle::Normal, FONT).is_err() {
            tracing::warn!("the bundled DejaVu Sans could not be registered: figures will have no text");
        }
    });
}

/// Colour of a strategy's curves.
pub fn colour(strategy: &str) -> RGBColor {
    match StrategyKind::from_name(strategy) {
        Some(StrategyKind::Pid) => RGBColor(214, 39, 40),
        Some(StrategyKind::Thrust) => RGBColor(31, 119, 180),
        Some(StrategyKind::Switching) => RGBColor(44, 160, 44),
        Some(StrategyKind::SwitchingPreview) => RGBColor(148, 103, 189),
        None => RGBColor(80, 80, 80),
    }
}

/// Line width of a strategy's curves: decreasing in the draw order, so that identical curves
/// (e.g. a switching run that settles on the speed-kept strategy at SPD_CRUISE, which is the pid
/// baseline) show as a coloured core inside the other's outline instead of hiding it.
pub fn width(strategy: &str) -> u32 {
    match StrategyKind::from_name(strategy) {
        Some(StrategyKind::Pid) => 4,
        Some(StrategyKind::Thrust) => 3,
        _ => 2,
    }
}

/// A named curve.
struct Series {
    label: String,
    colour: RGBColor,
    width: u32,
    points: Vec<(f64, f64)>,
}

impl Series {
    /// `points` of run `r`, in its strategy's title, colour and width.
    fn of(r: &LoadedRun, points: Vec<(f64, f64)>) -> Self {
        let s = r.manifest.strategy.as_str();
        Series { label: super::table::title(s).to_string(), colour: colour(s), width: width(s), points }
    }
}

struct LineFig {
    title: String,
    x_desc: String,
    y_desc: String,
    series: Vec<Series>,
}

const MAX_POINTS: usize = 5000;

fn thin(points: Vec<(f64, f64)>) -> Vec<(f64, f64)> {
    if points.len() <= MAX_POINTS {
        return points;
    }
    let stride = points.len().div_ceil(MAX_POINTS);
    let last = points.last().copied();
    let mut v: Vec<_> = points.into_iter().step_by(stride).collect();
    if let Some(l) = last
        && v.last() != Some(&l)
    {
        v.push(l);
    }
    v
}

fn bounds(series: &[Series]) -> ((f64, f64), (f64, f64)) {
    let mut xb = (f64::INFINITY, f64::NEG_INFINITY);
    let mut yb = (f64::INFINITY, f64::NEG_INFINITY);
    for s in series {
        for &(x, y) in &s.points {
            if x.is_finite() && y.is_finite() {
                xb = (xb.0.min(x), xb.1.max(x));
                yb = (yb.0.min(y), yb.1.max(y));
            }
        }
    }
    let pad = |b: (f64, f64), frac: f64| {
        if !b.0.is_finite() {
            return (0.0, 1.0);
        }
        let span = (b.1 - b.0).max(1e-6);
        (b.0 - frac * span, b.1 + frac * span)
    };
    (pad(xb, 0.0), pad(yb, 0.05))
}

fn err<E: std::fmt::Debug>(e: E) -> String {
    format!("{e:?}")
}

fn draw_lines<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, fig: &LineFig) -> Result<(), String> {
    root.fill(&WHITE).map_err(err)?;
    let ((x0, x1), (y0, y1)) = bounds(&fig.series);
    let mut chart = ChartBuilder::on(root)
        .caption(&fig.title, ("sans-serif", 26))
        .margin(12)
        .x_label_area_size(48)
        .y_label_area_size(72)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc(&fig.x_desc)
        .y_desc(&fig.y_desc)
        .label_style(("sans-serif", 16))
        .axis_desc_style(("sans-serif", 18))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(err)?;
    for s in &fig.series {
        let c = s.colour;
        chart
            .draw_series(LineSeries::new(s.points.iter().copied().filter(|(x, y)| x.is_finite() && y.is_finite()), c.stroke_width(s.width)))
            .map_err(err)?
            .label(s.label.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], c.stroke_width(3)));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .label_font(("sans-serif", 16))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(err)?;
    root.present().map_err(err)?;
    Ok(())
}

/// Writes `stem.png` and `stem.svg` with `draw`.
fn both(
    dir: &Path,
    stem: &str,
    size: (u32, u32),
    draw: impl Fn(&DrawingArea<BitMapBackend, Shift>) -> Result<(), String>,
    draw_svg: impl Fn(&DrawingArea<SVGBackend, Shift>) -> Result<(), String>,
) -> Result<Vec<PathBuf>, ReportError> {
    let png = dir.join(format!("{stem}.png"));
    let svg = dir.join(format!("{stem}.svg"));
    {
        let root = BitMapBackend::new(&png, size).into_drawing_area();
        draw(&root).map_err(|reason| ReportError::Figure { path: png.clone(), reason })?;
    }
    {
        let root = SVGBackend::new(&svg, size).into_drawing_area();
        draw_svg(&root).map_err(|reason| ReportError::Figure { path: svg.clone(), reason })?;
    }
    Ok(vec![png, svg])
}

fn line_figure(dir: &Path, stem: &str, fig: &LineFig) -> Result<Vec<PathBuf>, ReportError> {
    both(dir, stem, (1200, 700), |r| draw_lines(r, fig), |r| draw_lines(r, fig))
}

/// t since the mission started, for every truth sample of the run.
fn t0(run: &LoadedRun) -> f64 {
    mission_window(&run.truth).map_or(run.truth.first().map_or(0.0, |s| s.t_s), |(a, _)| run.truth[a].t_s)
}

fn truth_series(runs: &[LoadedRun], f: impl Fn(&super::metrics::TruthSample) -> f64) -> Vec<Series> {
    runs.iter()
        .map(|r| {
            let t0 = t0(r);
            Series::of(r, thin(r.truth.iter().filter(|s| s.t_s >= t0).map(|s| (s.t_s - t0, f(s))).collect()))
        })
        .collect()
}

fn estimate_series(runs: &[LoadedRun], f: impl Fn(&super::metrics::EstimateSample) -> f64) -> Vec<Series> {
    runs.iter()
        .map(|r| {
            let t0 = t0(r);
            Series::of(r, thin(r.estimates.iter().filter(|s| s.t_s >= t0).map(|s| (s.t_s - t0, f(s))).collect()))
        })
        .collect()
}

/// The first seq whose leg and the leg before it are both horizontal and along different axes.
pub fn first_corner_seq(geo: &MissionGeometry) -> Option<u16> {
    let horizontal = |s: u16| geo.leg(s).filter(|(a, b)| (a[2] - b[2]).abs() < 0.5).and_then(|(a, b)| leg_axis(a, b));
    (geo.first_seq + 2..=geo.last_seq()?).find(|&s| match (horizontal(s - 1), horizontal(s)) {
        (Some(a), Some(b)) => a != b,
        _ => false,
    })
}

/// Series around each run's arrival at the first corner: t relative to it, within [−before, after].
fn zoom_series(runs: &[LoadedRun], before: f64, after: f64, f: impl Fn(&super::metrics::TruthSample) -> f64) -> Vec<Series> {
    runs.iter()
        .filter_map(|r| {
            let seq = first_corner_seq(&r.manifest.geometry)?;
            let tc = r.truth.iter().find(|s| s.seq == seq)?.t_s;
            Some(Series::of(
                r,
                r.truth.iter().filter(|s| s.t_s >= tc - before && s.t_s <= tc + after).map(|s| (s.t_s - tc, f(s))).collect(),
            ))
        })
        .collect()
}

/// Series against the path length flown from the leg switch at the first corner at depth
/// (negative before it), within [−`before_m`, `after_m`]: monotonic, unlike the distance to the
/// waypoint, which the turn first shortens.
fn corner_distance_series(runs: &[LoadedRun], before_m: f64, after_m: f64, f: impl Fn(&super::metrics::TruthSample) -> f64) -> Vec<Series> {
    runs.iter()
        .filter_map(|r| {
            let seq = first_corner_seq(&r.manifest.geometry)?;
            let k = r.truth.iter().position(|s| s.seq == seq)?;
            let mut path = Vec::with_capacity(r.truth.len());
            let mut acc = 0.0;
            for (i, s) in r.truth.iter().enumerate() {
                if i > 0 {
                    let p = &r.truth[i - 1];
                    acc += (s.x_m - p.x_m).hypot(s.y_m - p.y_m);
                }
                path.push(acc);
            }
            let s0 = path[k];
            let points = r.truth.iter().zip(&path).map(|(s, p)| (p - s0, f(s))).filter(|(d, _)| *d >= -before_m && *d <= after_m).collect();
            Some(Series::of(r, points))
        })
        .collect()
}

/// Series against the depth still to go to the dive's target (the first waypoint deeper than the
/// one before it by more than 1 m), from `before_m` above it until 60 s after first reaching it.
fn dive_series(runs: &[LoadedRun], before_m: f64, f: impl Fn(&super::metrics::TruthSample) -> f64) -> Vec<Series> {
    runs.iter()
        .filter_map(|r| {
            let w = &r.manifest.geometry.waypoints_ned_m;
            let target = w.windows(2).find(|p| p[1][2] > p[0][2] + 1.0)?[1][2];
            let reached = r.truth.iter().find(|s| s.z_m >= target - 0.5)?.t_s;
            let points =
                r.truth.iter().filter(|s| s.t_s <= reached + 60.0 && s.z_m >= target - before_m).map(|s| (target - s.z_m, f(s))).collect();
            Some(Series::of(r, points))
        })
        .collect()
}

/// ψ unwrapped along the run (no ±180° jumps).
fn unwrapped_yaw_deg(run: &LoadedRun) -> Vec<f64> {
    let mut out = Vec::with_capacity(run.truth.len());
    let mut prev: Option<f64> = None;
    let mut offset = 0.0;
    for s in &run.truth {
        let psi = s.psi_rad;
        if let Some(p) = prev {
            let d = psi - p;
            if d > std::f64::consts::PI {
                offset -= std::f64::consts::TAU;
            } else if d < -std::f64::consts::PI {
                offset += std::f64::consts::TAU;
            }
        }
        prev = Some(psi);
        out.push((psi + offset).to_degrees());
    }
    out
}

fn yaw_runs(runs: &[LoadedRun]) -> Vec<LoadedRun> {
    runs.iter()
        .map(|r| {
            let mut r2 = r.clone();
            for (s, y) in r2.truth.iter_mut().zip(unwrapped_yaw_deg(r)) {
                s.psi_rad = y; // degrees, unwrapped (local copy for the plot only)
            }
            r2
        })
        .collect()
}

/// A run's trajectory for the 3-D figure: label, colour, line width, (x, y, z) points.
type Track = (String, RGBColor, u32, Vec<(f64, f64, f64)>);

fn draw_trajectory<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, runs: &[LoadedRun]) -> Result<(), String> {
    root.fill(&WHITE).map_err(err)?;
    let root = root.titled("Spatial trajectory (Table 1 comb, current 0.25 m/s along +x)", ("sans-serif", 26)).map_err(err)?;
    let (left, right) = root.split_horizontally(root.dim_in_pixel().0 / 2);
    let (top, bottom) = right.split_vertically(right.dim_in_pixel().1 / 2);
    let tracks: Vec<Track> = runs
        .iter()
        .map(|r| {
            let t0 = t0(r);
            let all: Vec<(f64, f64, f64)> = r.truth.iter().filter(|s| s.t_s >= t0).map(|s| (s.x_m, s.y_m, s.z_m)).collect();
            let stride = all.len().div_ceil(MAX_POINTS / 2).max(1);
            let st = &r.manifest.strategy;
            (super::table::title(st).to_string(), colour(st), width(st), all.into_iter().step_by(stride).collect())
        })
        .collect();
    let wps: Vec<[f64; 3]> = runs
        .first()
        .map(|r| r.manifest.geometry.waypoints_ned_m.iter().skip(usize::from(r.manifest.geometry.first_seq)).copied().collect())
        .unwrap_or_default();
    let mut xb = (f64::INFINITY, f64::NEG_INFINITY);
    let mut yb = xb;
    let mut zb = xb;
    for p in tracks.iter().flat_map(|t| t.3.iter().copied()).chain(wps.iter().map(|w| (w[0], w[1], w[2]))) {
        xb = (xb.0.min(p.0), xb.1.max(p.0));
        yb = (yb.0.min(p.1), yb.1.max(p.1));
        zb = (zb.0.min(p.2), zb.1.max(p.2));
    }
    if !xb.0.is_finite() {
        return Err("no trajectory to draw".into());
    }
    let padr = |b: (f64, f64)| {
        let s = (b.1 - b.0).max(1.0);
        (b.0 - 0.05 * s)..(b.1 + 0.05 * s)
    };
    // 3-D: plotters' y axis is vertical, so (x north, −z up, y east)
    {
        let mut c = ChartBuilder::on(&left)
            .caption("3-D view (x north, y east, −z up)", ("sans-serif", 20))
            .margin(40)
            .build_cartesian_3d(padr(xb), padr((-zb.1, -zb.0)), padr(yb))
            .map_err(err)?;
        c.with_projection(|mut p| {
            p.pitch = 0.45;
            p.yaw = 0.75;
            p.scale = 0.85;
            p.into_matrix()
        });
        c.configure_axes()
            .label_style(("sans-serif", 13))
            .light_grid_style(RGBColor(230, 230, 230))
            .max_light_lines(3)
            .draw()
            .map_err(err)?;
        c.draw_series(LineSeries::new(wps.iter().map(|w| (w[0], -w[2], w[1])), BLACK.mix(0.5).stroke_width(1))).map_err(err)?;
        for (label, col, w, pts) in &tracks {
            let col = *col;
            c.draw_series(LineSeries::new(pts.iter().map(|p| (p.0, -p.2, p.1)), col.stroke_width(*w)))
                .map_err(err)?
                .label(label.clone())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], col.stroke_width(3)));
        }
        c.configure_series_labels()
            .position(SeriesLabelPosition::UpperLeft)
            .label_font(("sans-serif", 15))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()
            .map_err(err)?;
    }
    // XY plan view: y east horizontal, x north vertical (as a chart)
    {
        let mut c = ChartBuilder::on(&top)
            .caption("XY projection (plan)", ("sans-serif", 20))
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(padr(yb), padr(xb))
            .map_err(err)?;
        c.configure_mesh()
            .x_desc("y (east) [m]")
            .y_desc("x (north) [m]")
            .label_style(("sans-serif", 14))
            .light_line_style(RGBColor(240, 240, 240))
            .draw()
            .map_err(err)?;
        c.draw_series(LineSeries::new(wps.iter().map(|w| (w[1], w[0])), BLACK.mix(0.5).stroke_width(1))).map_err(err)?;
        for (_, col, w, pts) in &tracks {
            c.draw_series(LineSeries::new(pts.iter().map(|p| (p.1, p.0)), col.stroke_width(*w))).map_err(err)?;
        }
        if let (Some(s), Some(e)) = (wps.first(), wps.last()) {
            c.draw_series([
                Text::new("S", (s[1] + 15.0, s[0]), ("sans-serif", 20)),
                Text::new("E", (e[1] + 15.0, e[0]), ("sans-serif", 20)),
            ])
            .map_err(err)?;
        }
    }
    // XZ: x north horizontal, −z vertical
    {
        let mut c = ChartBuilder::on(&bottom)
            .caption("XZ projection", ("sans-serif", 20))
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(padr(xb), padr((-zb.1, -zb.0)))
            .map_err(err)?;
        c.configure_mesh()
            .x_desc("x (north) [m]")
            .y_desc("−z [m] (depth down)")
            .label_style(("sans-serif", 14))
            .light_line_style(RGBColor(240, 240, 240))
            .draw()
            .map_err(err)?;
        c.draw_series(LineSeries::new(wps.iter().map(|w| (w[0], -w[2])), BLACK.mix(0.5).stroke_width(1))).map_err(err)?;
        for (_, col, w, pts) in &tracks {
            c.draw_series(LineSeries::new(pts.iter().map(|p| (p.0, -p.2)), col.stroke_width(*w))).map_err(err)?;
        }
    }
    root.present().map_err(err)?;
    Ok(())
}

/// All figures; returns the files written.
pub fn all(runs: &[LoadedRun], dir: &Path) -> Result<Vec<PathBuf>, ReportError> {
    register_font();
    let mut files = Vec::new();
    files.extend(both(dir, "fig03_trajectory", (1600, 900), |r| draw_trajectory(r, runs), |r| draw_trajectory(r, runs))?);
    let t = "t since mission start [s]".to_string();
    let fig = |title: &str, y: &str, series| LineFig { title: title.into(), x_desc: t.clone(), y_desc: y.into(), series };
    files.extend(line_figure(dir, "fig04_surge", &fig("Surge speed (Fig. 4)", "u [m/s]", truth_series(runs, |s| s.u_mps)))?);
    files.extend(line_figure(dir, "fig05_sway", &fig("Sway velocity (Fig. 5)", "v [m/s]", truth_series(runs, |s| s.v_mps)))?);
    files.extend(line_figure(dir, "fig06_heel", &fig("Heel (Fig. 6)", "φ [deg]", truth_series(runs, |s| s.phi_rad.to_degrees())))?);
    let zt = "t since reaching the first corner at depth [s]".to_string();
    let zoom = |title: &str, y: &str, series| LineFig { title: title.into(), x_desc: zt.clone(), y_desc: y.into(), series };
    files.extend(line_figure(
        dir,
        "fig07_heel_zoom",
        &zoom("Heel, zoom on the first turn at depth (Fig. 7)", "φ [deg]", zoom_series(runs, 20.0, 80.0, |s| s.phi_rad.to_degrees())),
    )?);
    let yr = yaw_runs(runs);
    files.extend(line_figure(dir, "fig08_yaw", &fig("Yaw (Fig. 8)", "ψ [deg] (unwrapped)", truth_series(&yr, |s| s.psi_rad)))?);
    files.extend(line_figure(
        dir,
        "fig09_yaw_zoom",
        &zoom("Yaw, zoom on the first turn at depth (Fig. 9)", "ψ [deg] (unwrapped)", zoom_series(&yr, 20.0, 80.0, |s| s.psi_rad)),
    )?);
    files.extend(line_figure(dir, "fig10_pitch", &fig("Pitch (Fig. 10)", "θ [deg]", truth_series(runs, |s| s.theta_rad.to_degrees())))?);
    files.extend(line_figure(
        dir,
        "fig11_sigma",
        &fig("Active strategy σ (1 lever, 2 vertical, 3 kept; 0 baseline)", "σ", estimate_series(runs, |e| e.sigma)),
    )?);
    files.extend(line_figure(
        dir,
        "fig12_ucom",
        &fig("Speed command u_com (thrust baseline: û)", "u_com [m/s]", estimate_series(runs, |e| e.u_com_mps)),
    )?);
    let cd = "path flown from the leg switch at the first corner at depth [m] (− before it)".to_string();
    let corner = |title: &str, y: &str, series| LineFig { title: title.into(), x_desc: cd.clone(), y_desc: y.into(), series };
    files.extend(line_figure(
        dir,
        "fig13_corner_speed",
        &corner("Surge speed into and out of the first turn at depth", "u [m/s]", corner_distance_series(runs, 120.0, 80.0, |s| s.u_mps)),
    )?);
    files.extend(line_figure(
        dir,
        "fig14_corner_heel",
        &corner(
            "Heel into and out of the first turn at depth",
            "φ [deg]",
            corner_distance_series(runs, 120.0, 80.0, |s| s.phi_rad.to_degrees()),
        ),
    )?);
    files.extend(line_figure(
        dir,
        "fig15_dive_speed",
        &LineFig {
            title: "Surge speed on the dive, against the depth still to go".into(),
            x_desc: "depth to the dive's target [m] (0: reached; < 0: overshoot)".into(),
            y_desc: "u [m/s]".into(),
            series: dive_series(runs, 80.0, |s| s.u_mps),
        },
    )?);
    Ok(files)
}
