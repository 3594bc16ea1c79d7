//! The float's map (SVG and PNG): the sea floor as shading (light shallow, dark deep, in depth
//! classes spaced evenly in log depth), land, the current as arrows on a lattice, the tracks
//! (reference, PWC, ensemble members) and the start, the goal and its tolerance circle, on
//! longitude/latitude axes drawn at true shape (1 degree of longitude = cos(lat) degrees of
//! latitude). It draws plain data: [`crate::kinds::float_map`] samples the currents for it.

use super::draw::{fmt_tick, legend_corner, plot_err};
use super::{register_font, Ellipse, Marker, Panel, Series, Style, COLORS};
use crate::error::Result;
use crate::output::OutputBatch;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// What one raster cell shows.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Cell {
    /// Sea with its floor depth (m, positive down).
    Sea(f64),
    Land,
    /// Outside the currents' grid.
    Outside,
}

/// A regular lon/lat raster of cells over the map.
#[derive(Debug, Clone)]
pub struct Raster {
    /// Centre of the first cell (deg) and the cell size (deg).
    pub lon0: f64,
    pub lat0: f64,
    pub dlon: f64,
    pub dlat: f64,
    pub nx: usize,
    /// Row-major from (lon0, lat0), rows of `nx` cells northwards.
    pub cells: Vec<Cell>,
}

/// A current vector (m/s, east and north) at a point (deg).
#[derive(Debug, Clone, Copy)]
pub struct Arrow {
    pub lon: f64,
    pub lat: f64,
    pub east_m_s: f64,
    pub north_m_s: f64,
}

/// The background of the map.
#[derive(Debug, Clone)]
pub struct MapLayers {
    pub raster: Raster,
    pub arrows: Vec<Arrow>,
    /// Legend text of the arrows (depth, time, fastest speed).
    pub arrows_label: String,
}

const LAND: RGBColor = RGBColor(205, 190, 160);
const SHALLOW: [f64; 3] = [222.0, 235.0, 247.0];
const DEEP: [f64; 3] = [33.0, 102.0, 172.0];
const CLASSES: usize = 5;

/// Depth class bounds (m): `CLASSES` classes evenly spaced in log depth over the sea cells.
fn depth_classes(r: &Raster) -> Vec<f64> {
    let depths = r.cells.iter().filter_map(|c| match c {
        Cell::Sea(d) if d.is_finite() => Some(d.max(1.0)),
        _ => None,
    });
    let (lo, hi) = depths.fold((f64::INFINITY, 0.0f64), |(a, b), d| (a.min(d), b.max(d)));
    if !lo.is_finite() || hi <= lo * 1.001 {
        return vec![lo, hi];
    }
    (0..=CLASSES)
        .map(|k| (lo.ln() + (hi.ln() - lo.ln()) * k as f64 / CLASSES as f64).exp())
        .collect()
}

/// The shade of class k of n.
fn class_color(k: usize, n: usize) -> RGBColor {
    let f = if n <= 1 {
        0.5
    } else {
        k as f64 / (n - 1) as f64
    };
    let c = |i: usize| (SHALLOW[i] + f * (DEEP[i] - SHALLOW[i])).round() as u8;
    RGBColor(c(0), c(1), c(2))
}

/// The class of a depth (m) among the bounds.
fn class_of(bounds: &[f64], d: f64) -> usize {
    let n = bounds.len().saturating_sub(1).max(1);
    bounds[1..]
        .iter()
        .position(|&b| d <= b)
        .unwrap_or(n - 1)
        .min(n - 1)
}

/// The view [lon_lo, lon_hi, lat_lo, lat_hi] (deg) widened to the map's aspect at true shape:
/// what [`map_plot`] shows, so the layers should cover it.
pub fn true_shape(view: [f64; 4]) -> [f64; 4] {
    let (w, h) = PLOT_AREA;
    let coslat = (0.5 * (view[2] + view[3])).to_radians().cos().max(0.05);
    let (cx, cy) = (0.5 * (view[0] + view[1]), 0.5 * (view[2] + view[3]));
    let (mut sx, mut sy) = ((view[1] - view[0]) * coslat, view[3] - view[2]);
    let aspect = w as f64 / h as f64;
    if sx / sy < aspect {
        sx = sy * aspect;
    } else {
        sy = sx / aspect;
    }
    let half_lon = 0.5 * sx / coslat;
    [cx - half_lon, cx + half_lon, cy - 0.5 * sy, cy + 0.5 * sy]
}

/// The plot area of the map image (pixels), for [`true_shape`].
const PLOT_AREA: (u32, u32) = (780, 700);
const IMAGE: (u32, u32) = (1000, 850);

/// Stages `<stem>.svg` and `<stem>.png`: the map of `view` ([lon_lo, lon_hi, lat_lo, lat_hi],
/// deg; widened by [`true_shape`]) with `layers` under the `tracks`, `markers` and `ellipses`.
pub fn map_plot(
    out: &mut OutputBatch,
    stem: &Path,
    title: &str,
    view: [f64; 4],
    tracks: &[Series],
    (markers, ellipses): (&[Marker], &[Ellipse]),
    layers: &MapLayers,
) -> Result<Vec<PathBuf>> {
    register_font();
    let view = true_shape(view);
    let map = Map {
        title,
        view,
        tracks,
        markers,
        ellipses,
        layers,
    };
    let svg_path = stem.with_extension("svg");
    let mut svg = String::new();
    draw_map(
        SVGBackend::with_string(&mut svg, IMAGE).into_drawing_area(),
        &map,
    )
    .map_err(|m| plot_err(&svg_path, m))?;
    out.write(&svg_path, svg.as_bytes())?;
    let png_path = stem.with_extension("png");
    out.write_file(&png_path, |tmp| {
        draw_map(BitMapBackend::new(tmp, IMAGE).into_drawing_area(), &map)
    })?;
    Ok(vec![svg_path, png_path])
}

struct Map<'a> {
    title: &'a str,
    view: [f64; 4],
    tracks: &'a [Series],
    markers: &'a [Marker],
    ellipses: &'a [Ellipse],
    layers: &'a MapLayers,
}

fn draw_map<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    m: &Map,
) -> std::result::Result<(), String>
where
    DB::ErrorType: 'static,
{
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    root.fill(&WHITE).map_err(e)?;
    let root = root.titled(m.title, ("sans-serif", 22)).map_err(e)?;
    let [x0, x1, y0, y1] = m.view;
    let mut chart = ChartBuilder::on(&root)
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(80)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(e)?;
    let (xs, ys) = (x1 - x0, y1 - y0);
    let xfmt = move |v: &f64| fmt_tick(*v, xs);
    let yfmt = move |v: &f64| fmt_tick(*v, ys);
    // The background first, the mesh's lines over it.
    let r = &m.layers.raster;
    let bounds = depth_classes(r);
    let n_classes = bounds.len().saturating_sub(1).max(1);
    let rects = r.cells.iter().enumerate().filter_map(|(k, c)| {
        let (i, j) = ((k % r.nx) as f64, (k / r.nx) as f64);
        let (cx, cy) = (r.lon0 + i * r.dlon, r.lat0 + j * r.dlat);
        let color = match c {
            Cell::Sea(d) => class_color(class_of(&bounds, *d), n_classes),
            Cell::Land => LAND,
            Cell::Outside => return None,
        };
        let (hx, hy) = (0.5 * r.dlon, 0.5 * r.dlat);
        Some(Rectangle::new(
            [(cx - hx, cy - hy), (cx + hx, cy + hy)],
            color.filled(),
        ))
    });
    chart.draw_series(rects).map_err(e)?;
    chart
        .configure_mesh()
        .x_desc("lon [deg E]")
        .y_desc("lat [deg N]")
        .x_label_formatter(&xfmt)
        .y_label_formatter(&yfmt)
        .label_style(("sans-serif", 14))
        .axis_desc_style(("sans-serif", 16))
        .x_labels(8)
        .y_labels(8)
        .disable_mesh()
        .draw()
        .map_err(e)?;
    legend_swatches(&mut chart, r, &bounds).map_err(e)?;
    draw_arrows(&mut chart, m).map_err(e)?;
    for (si, s) in m.tracks.iter().enumerate() {
        let color = COLORS[s.color.unwrap_or(si) % COLORS.len()];
        let pts: Vec<(f64, f64)> = s.x.iter().copied().zip(s.y.iter().copied()).collect();
        let width = if s.label.is_empty() { 1 } else { 2 };
        let a = match s.style {
            Style::Dashed => chart
                .draw_series(DashedLineSeries::new(pts, 8, 5, color.stroke_width(width)))
                .map_err(e)?,
            _ => chart
                .draw_series(LineSeries::new(pts, color.stroke_width(width)))
                .map_err(e)?,
        };
        if !s.label.is_empty() {
            a.label(s.label.as_str()).legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 24, y)], color.stroke_width(3))
            });
        }
    }
    for (ci, c) in m.ellipses.iter().enumerate() {
        let color = COLORS[(ci + 3) % COLORS.len()];
        let pts: Vec<(f64, f64)> = (0..=120)
            .map(|k| k as f64 / 120.0 * std::f64::consts::TAU)
            .map(|a| (c.cx + c.rx * a.cos(), c.cy + c.ry * a.sin()))
            .collect();
        chart
            .draw_series(LineSeries::new(pts, color.stroke_width(2)))
            .map_err(e)?
            .label(c.label.as_str())
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 24, y)], color.stroke_width(2))
            });
    }
    for mk in m.markers {
        let style = TextStyle::from(("sans-serif", 15).into_font()).color(&BLACK);
        chart
            .draw_series(std::iter::once(
                EmptyElement::at((mk.x, mk.y))
                    + Circle::new((0, 0), 6, BLACK.filled())
                    + Text::new(mk.label.clone(), (9, -18), style),
            ))
            .map_err(e)?;
    }
    chart
        .configure_series_labels()
        .label_font(("sans-serif", 13))
        .background_style(WHITE.mix(0.85))
        .border_style(RGBColor(150, 150, 150))
        .position(legend_corner(
            &Panel {
                y_label: String::new(),
                // The markers weigh like long tracks: the legend must not hide the goal.
                series: m
                    .tracks
                    .iter()
                    .cloned()
                    .chain(m.markers.iter().map(|mk| {
                        Series::line("", vec![mk.x; 50], vec![mk.y; 50]).with_style(Style::Points)
                    }))
                    .collect(),
                log_y: false,
            },
            &|v| v,
            (x0, x1),
            (y0, y1),
        ))
        .draw()
        .map_err(e)?;
    root.present().map_err(e)?;
    Ok(())
}

type MapChart<'a, DB> = ChartContext<
    'a,
    DB,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

/// Legend entries (no data) for land and the depth classes present.
fn legend_swatches<DB: DrawingBackend>(
    chart: &mut MapChart<DB>,
    r: &Raster,
    bounds: &[f64],
) -> std::result::Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let n = bounds.len().saturating_sub(1).max(1);
    let mut present = vec![false; n];
    let mut land = false;
    for c in &r.cells {
        match c {
            Cell::Sea(d) => present[class_of(bounds, *d)] = true,
            Cell::Land => land = true,
            Cell::Outside => {}
        }
    }
    let swatch = |color: RGBColor| {
        move |(x, y): (i32, i32)| Rectangle::new([(x, y - 6), (x + 24, y + 6)], color.filled())
    };
    if land {
        chart
            .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())?
            .label("land")
            .legend(swatch(LAND));
    }
    for k in (0..n).filter(|&k| present[k]) {
        let label = match bounds.len() {
            2 if bounds[0] >= bounds[1] * 0.999 => format!("sea floor {:.0} m", bounds[0]),
            _ => format!("sea floor {:.0}-{:.0} m", bounds[k], bounds[k + 1]),
        };
        chart
            .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())?
            .label(label)
            .legend(swatch(class_color(k, n)));
    }
    Ok(())
}

/// The current arrows, the fastest as long as 0.9 of the lattice spacing.
fn draw_arrows<DB: DrawingBackend>(
    chart: &mut MapChart<DB>,
    m: &Map,
) -> std::result::Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let arrows = &m.layers.arrows;
    let vmax = arrows
        .iter()
        .map(|a| a.east_m_s.hypot(a.north_m_s))
        .fold(0.0, f64::max);
    if arrows.is_empty() || vmax <= 0.0 {
        return Ok(());
    }
    let coslat = (0.5 * (m.view[2] + m.view[3])).to_radians().cos().max(0.05);
    let per_side = (arrows.len() as f64).sqrt().max(1.0);
    let spacing =
        ((m.view[3] - m.view[2]) / per_side).min((m.view[1] - m.view[0]) * coslat / per_side);
    let k = 0.9 * spacing / vmax; // deg of latitude per m/s
    let color = RGBColor(60, 60, 60);
    let shapes = arrows.iter().map(|a| {
        let (dx, dy) = (k * a.east_m_s / coslat, k * a.north_m_s);
        let tip = (a.lon + dx, a.lat + dy);
        // The head: two strokes at +-25 degrees, a quarter of the arrow long (true shape).
        let (ex, ey) = (dx * coslat, dy);
        let head = |sign: f64| {
            let (c, s) = (25f64.to_radians().cos(), sign * 25f64.to_radians().sin());
            let (hx, hy) = (-(ex * c - ey * s) * 0.25, -(ex * s + ey * c) * 0.25);
            (tip.0 + hx / coslat, tip.1 + hy)
        };
        PathElement::new(
            vec![(a.lon, a.lat), tip, head(1.0), tip, head(-1.0)],
            color.stroke_width(1),
        )
    });
    chart
        .draw_series(shapes)?
        .label(m.layers.arrows_label.as_str())
        .legend(move |(x, y)| {
            PathElement::new(
                vec![
                    (x, y),
                    (x + 24, y),
                    (x + 18, y - 4),
                    (x + 24, y),
                    (x + 18, y + 4),
                ],
                color.stroke_width(1),
            )
        });
    Ok(())
}
