//! Drawing a [`Figure`] on a plotters backend: the panel grid, shared x range, axes and tick
//! labels, every series style, markers and ellipses on the first panel, and the legend in the
//! emptiest corner.

use super::{Figure, Panel, Style, COLORS};
use crate::error::Error;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

pub(super) fn plot_err(path: &Path, e: impl std::fmt::Display) -> Error {
    Error::Io {
        path: path.display().to_string(),
        message: format!("cannot draw the plot: {e}"),
    }
}

pub(super) fn range(vals: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in vals.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    if hi - lo <= 1e-12 * hi.abs().max(1.0) {
        let d = if lo.abs() > 0.0 { 0.1 * lo.abs() } else { 1.0 };
        return (lo - d, hi + d);
    }
    let pad = 0.06 * (hi - lo);
    (lo - pad, hi + pad)
}

pub(super) fn draw_figure<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    fig: &Figure,
) -> std::result::Result<(), String>
where
    DB::ErrorType: 'static,
{
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    root.fill(&WHITE).map_err(e)?;
    let root = root.titled(&fig.title, ("sans-serif", 22)).map_err(e)?;
    let (rows, cols) = grid_of(fig.panels.len());
    let areas = root.split_evenly((rows, cols));
    let (x_lo, x_hi) = {
        let mut it = fig
            .panels
            .iter()
            .flat_map(|p| p.series.iter().flat_map(|s| s.x.iter().copied()))
            .peekable();
        let mut r = if it.peek().is_some() {
            range(it)
        } else {
            (0.0, 1.0)
        };
        for m in &fig.markers {
            r = (r.0.min(m.x), r.1.max(m.x));
        }
        for c in &fig.ellipses {
            r = (r.0.min(c.cx - 1.1 * c.rx), r.1.max(c.cx + 1.1 * c.rx));
        }
        r
    };
    let has_data_x = fig
        .panels
        .iter()
        .any(|p| p.series.iter().any(|s| !s.x.is_empty()));
    // For time axes, start exactly at the data (no padding on the left of t = 0).
    let (x_lo, x_hi) = if has_data_x && fig.markers.is_empty() && fig.ellipses.is_empty() {
        let lo = fig
            .panels
            .iter()
            .flat_map(|p| p.series.iter().flat_map(|s| s.x.iter().copied()))
            .filter(|v| v.is_finite())
            .fold(f64::INFINITY, f64::min);
        let hi = fig
            .panels
            .iter()
            .flat_map(|p| p.series.iter().flat_map(|s| s.x.iter().copied()))
            .filter(|v| v.is_finite())
            .fold(f64::NEG_INFINITY, f64::max);
        if hi > lo {
            (lo, hi)
        } else {
            (x_lo, x_hi)
        }
    } else {
        (x_lo, x_hi)
    };
    let npanels = fig.panels.len();
    for (pi, (panel, area)) in fig.panels.iter().zip(areas.iter()).enumerate() {
        let tr = |v: f64| if panel.log_y { v.log10() } else { v };
        let ok = |v: f64| v.is_finite() && (!panel.log_y || v > 0.0);
        let mut yvals: Vec<f64> = panel
            .series
            .iter()
            .flat_map(|s| s.y.iter().copied())
            .filter(|v| ok(*v))
            .map(tr)
            .collect();
        if pi == 0 {
            yvals.extend(fig.markers.iter().map(|m| m.y));
            for c in &fig.ellipses {
                yvals.push(c.cy - 1.1 * c.ry);
                yvals.push(c.cy + 1.1 * c.ry);
            }
        }
        let (y_lo, y_hi) = range(yvals.into_iter());
        // Panels fill the grid row by row; the x label goes on the bottom panel of each column.
        let last = pi + cols >= npanels;
        let mut chart = ChartBuilder::on(area)
            .margin(12)
            .x_label_area_size(if last { 45 } else { 30 })
            .y_label_area_size(80)
            .build_cartesian_2d(x_lo..x_hi, y_lo..y_hi)
            .map_err(e)?;
        let log = panel.log_y;
        let (ys, xs) = (y_hi - y_lo, x_hi - x_lo);
        let yfmt = move |v: &f64| {
            if log {
                format!("{:.0e}", 10f64.powf(*v))
            } else {
                fmt_tick(*v, ys)
            }
        };
        let xfmt = move |v: &f64| fmt_tick(*v, xs);
        let mut mesh = chart.configure_mesh();
        mesh.y_desc(panel.y_label.as_str())
            .y_label_formatter(&yfmt)
            .x_label_formatter(&xfmt)
            .label_style(("sans-serif", 14))
            .axis_desc_style(("sans-serif", 16))
            .x_labels(10)
            .y_labels(8)
            .max_light_lines(1)
            .light_line_style(RGBColor(240, 240, 240));
        if last {
            mesh.x_desc(fig.x_label.as_str());
        }
        mesh.draw().map_err(e)?;
        for (si, s) in panel.series.iter().enumerate() {
            let color = COLORS[s.color.unwrap_or(si) % COLORS.len()];
            let pts: Vec<(f64, f64)> =
                s.x.iter()
                    .zip(&s.y)
                    .filter(|(x, y)| x.is_finite() && ok(**y))
                    .map(|(x, y)| (*x, tr(*y)))
                    .collect();
            let width = 2;
            let line = color.stroke_width(width);
            match s.style {
                Style::Line | Style::LinePoints => {
                    let a = chart
                        .draw_series(LineSeries::new(pts.clone(), line))
                        .map_err(e)?;
                    if !s.label.is_empty() {
                        a.label(s.label.as_str()).legend(move |(x, y)| {
                            PathElement::new(vec![(x, y), (x + 24, y)], color.stroke_width(3))
                        });
                    }
                }
                Style::Dashed => {
                    let a = chart
                        .draw_series(DashedLineSeries::new(pts.clone(), 8, 5, line))
                        .map_err(e)?;
                    if !s.label.is_empty() {
                        a.label(s.label.as_str()).legend(move |(x, y)| {
                            PathElement::new(vec![(x, y), (x + 24, y)], color.stroke_width(3))
                        });
                    }
                }
                Style::Points => {
                    let a = chart
                        .draw_series(pts.iter().map(|p| Circle::new(*p, 4, color.filled())))
                        .map_err(e)?;
                    if !s.label.is_empty() {
                        a.label(s.label.as_str())
                            .legend(move |(x, y)| Circle::new((x + 12, y), 4, color.filled()));
                    }
                }
            }
            if s.style == Style::LinePoints {
                chart
                    .draw_series(pts.iter().map(|p| Circle::new(*p, 4, color.filled())))
                    .map_err(e)?;
            }
        }
        if pi == 0 {
            for (ci, c) in fig.ellipses.iter().enumerate() {
                let color = COLORS[(ci + 3) % COLORS.len()];
                let pts: Vec<(f64, f64)> = (0..=120)
                    .map(|k| k as f64 / 120.0 * std::f64::consts::TAU)
                    .map(|a| (c.cx + c.rx * a.cos(), c.cy + c.ry * a.sin()))
                    .collect();
                chart
                    .draw_series(DashedLineSeries::new(pts, 6, 4, color.stroke_width(2)))
                    .map_err(e)?
                    .label(c.label.as_str())
                    .legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 24, y)], color.stroke_width(2))
                    });
            }
            for m in &fig.markers {
                let style = TextStyle::from(("sans-serif", 15).into_font()).color(&BLACK);
                chart
                    .draw_series(std::iter::once(
                        EmptyElement::at((m.x, m.y))
                            + Circle::new((0, 0), 6, BLACK.filled())
                            + Text::new(m.label.clone(), (9, -18), style),
                    ))
                    .map_err(e)?;
            }
        }
        chart
            .configure_series_labels()
            .label_font(("sans-serif", 14))
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(150, 150, 150))
            .position(legend_corner(panel, &tr, (x_lo, x_hi), (y_lo, y_hi)))
            .draw()
            .map_err(e)?;
    }
    root.present().map_err(e)?;
    Ok(())
}

/// The corner of the chart with the fewest data points, for the legend.
pub(super) fn legend_corner(
    panel: &Panel,
    tr: &dyn Fn(f64) -> f64,
    (x_lo, x_hi): (f64, f64),
    (y_lo, y_hi): (f64, f64),
) -> SeriesLabelPosition {
    let (w, h) = (x_hi - x_lo, y_hi - y_lo);
    let mut counts = [0usize; 4]; // UR, UL, LR, LL
    for s in &panel.series {
        // Densify polylines so long segments count too.
        for k in 0..s.x.len() {
            let (x1, y1) = (s.x[k], tr(s.y[k]));
            let (x0, y0) = if k > 0 && s.style != Style::Points {
                (s.x[k - 1], tr(s.y[k - 1]))
            } else {
                (x1, y1)
            };
            for j in 0..=8 {
                let f = j as f64 / 8.0;
                let (x, y) = (
                    (x0 + f * (x1 - x0) - x_lo) / w,
                    (y0 + f * (y1 - y0) - y_lo) / h,
                );
                if !(x.is_finite() && y.is_finite()) {
                    continue;
                }
                let (right, left, top, bottom) = (x > 0.6, x < 0.4, y > 0.65, y < 0.35);
                counts[0] += usize::from(right && top);
                counts[1] += usize::from(left && top);
                counts[2] += usize::from(right && bottom);
                counts[3] += usize::from(left && bottom);
            }
        }
    }
    match (0..4).min_by_key(|&i| counts[i]).unwrap_or(0) {
        0 => SeriesLabelPosition::UpperRight,
        1 => SeriesLabelPosition::UpperLeft,
        2 => SeriesLabelPosition::LowerRight,
        _ => SeriesLabelPosition::LowerLeft,
    }
}

pub(super) fn fmt_tick(v: f64, span: f64) -> String {
    let a = v.abs();
    if a <= 1e-9 * span {
        return "0".into();
    }
    let mag = a.max(span);
    if !(1e-3..1e7).contains(&mag) {
        // Enough mantissa digits to tell ticks apart (about span / 10 apart).
        let p = ((a / span).log10().ceil() + 1.0).clamp(1.0, 8.0) as usize;
        return format!("{v:.p$e}");
    }
    let decimals = (1.0 - span.log10()).ceil().clamp(0.0, 8.0) as usize;
    let s = format!("{v:.decimals$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

/// Rows and columns of the panel grid: one column up to 4 panels, two beyond.
fn grid_of(panels: usize) -> (usize, usize) {
    let cols = if panels > 4 { 2 } else { 1 };
    (panels.max(1).div_ceil(cols), cols)
}

pub(super) fn size(fig: &Figure) -> (u32, u32) {
    if !fig.markers.is_empty() || !fig.ellipses.is_empty() {
        return (900, 800);
    }
    let (rows, cols) = grid_of(fig.panels.len());
    (
        if cols == 1 { 1000 } else { 1500 },
        (70 + 260 * rows as u32).max(480),
    )
}
