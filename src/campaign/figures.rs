//! Each metric against mission time (`figures/<metric>.svg` and `.png`): the constant-speed frontier
//! as a line through its mean per speed with the 95 % band of the metric, each strategy a point at
//! its mean mission time and mean metric with 95 % bars on both axes. The frontier is drawn across
//! all conditions (the verdicts in `summary.md` pair each run with its own condition's frontier).

use std::path::{Path, PathBuf};

use plotters::coord::Shift;
use plotters::prelude::*;

use super::CampaignError;
use super::plan::Expanded;
use super::rows::Row;
use super::stats::Ci;
use super::summary::{TIME_KEY, config_ci};
use crate::report::ReportError;
use crate::report::figures::{colour, register_font};
use crate::report::metrics::{METRICS, MetricInfo};

/// One point with its intervals.
struct Pt {
    t: Ci,
    m: Ci,
}

fn point(rows: &[Row], label: &str, key: &str) -> Option<Pt> {
    Some(Pt { t: config_ci(rows, label, TIME_KEY)?, m: config_ci(rows, label, key)? })
}

fn half(c: &Ci) -> f64 {
    if c.half.is_finite() { c.half } else { 0.0 }
}

fn err<E: std::fmt::Debug>(e: E) -> String {
    format!("{e:?}")
}

fn draw<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, e: &Expanded, rows: &[Row], m: &MetricInfo) -> Result<(), String> {
    root.fill(&WHITE).map_err(err)?;
    let frontier: Vec<(f64, Pt)> =
        e.configs.iter().filter(|c| c.frontier).filter_map(|c| Some((c.spd_cruise_mps, point(rows, &c.label, m.key)?))).collect();
    let strategies: Vec<(String, Pt)> =
        e.configs.iter().filter(|c| !c.frontier).filter_map(|c| Some((c.label.clone(), point(rows, &c.label, m.key)?))).collect();
    let all: Vec<&Pt> = frontier.iter().map(|(_, p)| p).chain(strategies.iter().map(|(_, p)| p)).collect();
    if all.is_empty() {
        return Ok(());
    }
    let (mut x0, mut x1, mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    for p in &all {
        x0 = x0.min(p.t.mean - half(&p.t));
        x1 = x1.max(p.t.mean + half(&p.t));
        y0 = y0.min(p.m.mean - half(&p.m));
        y1 = y1.max(p.m.mean + half(&p.m));
    }
    let pad = |a: f64, b: f64| {
        let s = (b - a).abs().max(1e-6 * a.abs().max(1.0));
        (a - 0.08 * s, b + 0.08 * s)
    };
    let ((x0, x1), (y0, y1)) = (pad(x0, x1), pad(y0, y1));
    let mut chart = ChartBuilder::on(root)
        .caption(format!("{} against mission time", m.title), ("sans-serif", 24))
        .margin(12)
        .x_label_area_size(48)
        .y_label_area_size(80)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("mission time [s]")
        .y_desc(format!("{} [{}]", m.title, m.unit))
        .label_style(("sans-serif", 15))
        .axis_desc_style(("sans-serif", 17))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(err)?;
    let grey = RGBColor(90, 90, 90);
    if !frontier.is_empty() {
        let mut band: Vec<(f64, f64)> = frontier.iter().map(|(_, p)| (p.t.mean, p.m.mean + half(&p.m))).collect();
        band.extend(frontier.iter().rev().map(|(_, p)| (p.t.mean, p.m.mean - half(&p.m))));
        chart.draw_series(std::iter::once(Polygon::new(band, grey.mix(0.18).filled()))).map_err(err)?;
        chart
            .draw_series(LineSeries::new(frontier.iter().map(|(_, p)| (p.t.mean, p.m.mean)), grey.stroke_width(2)))
            .map_err(err)?
            .label("constant speed (frontier, 95 % band)")
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], grey.stroke_width(2)));
        chart.draw_series(frontier.iter().map(|(_, p)| Circle::new((p.t.mean, p.m.mean), 3, grey.filled()))).map_err(err)?;
        chart
            .draw_series(
                frontier.iter().map(|(u, p)| {
                    Text::new(format!("{u:.2}"), (p.t.mean, p.m.mean + half(&p.m)), ("sans-serif", 13).into_font().color(&grey))
                }),
            )
            .map_err(err)?;
    }
    for (label, p) in &strategies {
        let c = colour(label);
        let (t, y) = (p.t.mean, p.m.mean);
        chart
            .draw_series(std::iter::once(Circle::new((t, y), 6, c.filled())))
            .map_err(err)?
            .label(label.clone())
            .legend(move |(x, y)| Circle::new((x + 12, y), 5, c.filled()));
        chart
            .draw_series([
                PathElement::new(vec![(t - half(&p.t), y), (t + half(&p.t), y)], c.stroke_width(2)),
                PathElement::new(vec![(t, y - half(&p.m)), (t, y + half(&p.m))], c.stroke_width(2)),
            ])
            .map_err(err)?;
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .label_font(("sans-serif", 15))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(err)?;
    root.present().map_err(err)?;
    Ok(())
}

/// Every metric but the mission time; returns the files written.
pub fn all(e: &Expanded, rows: &[Row], dir: &Path) -> Result<Vec<PathBuf>, CampaignError> {
    register_font();
    std::fs::create_dir_all(dir).map_err(|err| CampaignError::io(dir, err))?;
    let mut files = Vec::new();
    for m in METRICS.iter().filter(|m| m.key != TIME_KEY) {
        let png = dir.join(format!("{}.png", m.key));
        let svg = dir.join(format!("{}.svg", m.key));
        {
            let root = BitMapBackend::new(&png, (1000, 650)).into_drawing_area();
            draw(&root, e, rows, m).map_err(|reason| ReportError::Figure { path: png.clone(), reason })?;
        }
        {
            let root = SVGBackend::new(&svg, (1000, 650)).into_drawing_area();
            draw(&root, e, rows, m).map_err(|reason| ReportError::Figure { path: svg.clone(), reason })?;
        }
        files.push(png);
        files.push(svg);
    }
    Ok(files)
}
