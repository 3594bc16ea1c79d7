//! Plots as SVG and PNG (plotters, no system fonts: the DejaVu Sans font shipped in
//! `assets/fonts/` is embedded in the binary and registered as "sans-serif").
//!
//! Everything takes plain data (times in s, values, labels with units), so the demos and other
//! front-ends can reuse it:
//! - [`save_figure`]: the general form, a [`Figure`] of stacked [`Panel`]s of [`Series`];
//! - [`controls_plot`]: reference vs PWC control, one step plot per channel;
//! - [`states_plot`]: states against time under both controls;
//! - [`sweep_plot`]: final error (and bounds) against the number of switchings sigma;
//! - [`bound_plot`]: the Theorem-1 bound against the actual error over time;
//! - [`track_plot`]: an x-y track with markers and circles;
//! - [`map_plot`] (module `map`): the float's map, tracks over land, sea-floor shading and
//!   current arrows, with start, goal and the tolerance circle.
//!
//! Module `draw` draws a [`Figure`] on any plotters backend (axes, series, legend placement).
//!
//! Every function stages `<stem>.svg` and `<stem>.png` in the command's [`OutputBatch`] (see
//! [`crate::output`]). A series of more than [`MAX_PLOT_POINTS`] points is thinned (the lowest
//! and highest point of each bucket are kept, so steps and peaks stay visible): a reference of
//! millions of pieces gives plots of kilobytes, not of tens of megabytes.

use crate::error::Result;
use crate::output::OutputBatch;
use plotters::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::Once;

mod draw;
pub mod map;

use draw::{draw_figure, plot_err, size};
pub use map::{map_plot, Arrow, MapLayers, Raster};

static FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");
static REGISTER: Once = Once::new();

/// Registers the shipped font as "sans-serif" (idempotent).
pub fn register_font() {
    REGISTER.call_once(|| {
        for style in [
            FontStyle::Normal,
            FontStyle::Bold,
            FontStyle::Italic,
            FontStyle::Oblique,
        ] {
            plotters::style::register_font("sans-serif", style, FONT).unwrap_or_else(|_| {
                panic!("the shipped font assets/fonts/DejaVuSans.ttf is invalid")
            });
        }
    });
}

/// How a series is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Style {
    Line,
    Dashed,
    Points,
    LinePoints,
}

/// One curve.
#[derive(Debug, Clone)]
pub struct Series {
    pub label: String,
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    pub style: Style,
    /// Index into the palette (default: the series' position); series with an empty label get
    /// no legend entry (e.g. one entry for a group of ensemble members' tracks).
    pub color: Option<usize>,
}

impl Series {
    /// A polyline.
    pub fn line(label: impl Into<String>, x: Vec<f64>, y: Vec<f64>) -> Self {
        Series {
            label: label.into(),
            x,
            y,
            style: Style::Line,
            color: None,
        }
    }
    /// A zero-order-hold step curve: `values[k]` on `[knots[k], knots[k+1])`.
    pub fn step(label: impl Into<String>, knots: &[f64], values: &[f64]) -> Self {
        let mut x = Vec::with_capacity(2 * values.len());
        let mut y = Vec::with_capacity(2 * values.len());
        for (k, v) in values.iter().enumerate() {
            x.push(knots[k]);
            y.push(*v);
            x.push(knots[k + 1]);
            y.push(*v);
        }
        Series {
            label: label.into(),
            x,
            y,
            style: Style::Line,
            color: None,
        }
    }
    /// With a palette colour (index).
    pub fn with_color(mut self, color: usize) -> Self {
        self.color = Some(color);
        self
    }
    /// With another style.
    pub fn with_style(mut self, style: Style) -> Self {
        self.style = style;
        self
    }
}

/// One chart of a figure.
#[derive(Debug, Clone)]
pub struct Panel {
    /// y-axis label with unit, e.g. "u [m/s^2]".
    pub y_label: String,
    pub series: Vec<Series>,
    /// Logarithmic y axis (non-positive values are dropped).
    pub log_y: bool,
}

/// A labelled point (drawn as a filled circle with its label).
#[derive(Debug, Clone)]
pub struct Marker {
    pub label: String,
    pub x: f64,
    pub y: f64,
}

/// An ellipse with half-axes `rx`, `ry` in data units (a circle of radius r in metres on a
/// lon/lat map has rx = r / (111320 cos(lat)), ry = r / 110540).
#[derive(Debug, Clone)]
pub struct Ellipse {
    pub label: String,
    pub cx: f64,
    pub cy: f64,
    pub rx: f64,
    pub ry: f64,
}

/// Panels stacked vertically, sharing the x axis label.
#[derive(Debug, Clone)]
pub struct Figure {
    pub title: String,
    /// x-axis label with unit, e.g. `"t [s]"`.
    pub x_label: String,
    pub panels: Vec<Panel>,
    /// Drawn on the first panel.
    pub markers: Vec<Marker>,
    /// Drawn on the first panel.
    pub ellipses: Vec<Ellipse>,
}

impl Figure {
    /// A figure without markers.
    pub fn new(title: impl Into<String>, x_label: impl Into<String>, panels: Vec<Panel>) -> Self {
        Figure {
            title: title.into(),
            x_label: x_label.into(),
            panels,
            markers: vec![],
            ellipses: vec![],
        }
    }
}

pub(crate) const COLORS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(90, 90, 90),
];

/// The most points a series is drawn with (see the module doc).
pub const MAX_PLOT_POINTS: usize = 4000;

/// The series with at most about [`MAX_PLOT_POINTS`] points: per bucket of consecutive points
/// its first, lowest and highest ones (in their order), and the last point.
fn thinned(s: &Series) -> Series {
    let n = s.x.len().min(s.y.len());
    if n <= MAX_PLOT_POINTS {
        return s.clone();
    }
    let bucket = n.div_ceil(MAX_PLOT_POINTS / 3);
    let (mut x, mut y) = (vec![], vec![]);
    for start in (0..n).step_by(bucket) {
        let end = (start + bucket).min(n);
        let idx = |better: fn(f64, f64) -> bool| {
            (start..end).fold(start, |b, i| if better(s.y[i], s.y[b]) { i } else { b })
        };
        let mut keep = [start, idx(|a, b| a < b), idx(|a, b| a > b)];
        keep.sort_unstable();
        for (j, &i) in keep.iter().enumerate() {
            if j == 0 || i != keep[j - 1] {
                x.push(s.x[i]);
                y.push(s.y[i]);
            }
        }
    }
    x.push(s.x[n - 1]);
    y.push(s.y[n - 1]);
    Series {
        label: s.label.clone(),
        x,
        y,
        style: s.style,
        color: s.color,
    }
}

/// Stages `<stem>.svg` and `<stem>.png` in `out`. Returns the two paths.
pub fn save_figure(out: &mut OutputBatch, fig: &Figure, stem: &Path) -> Result<Vec<PathBuf>> {
    register_font();
    let mut fig = fig.clone();
    for p in &mut fig.panels {
        for s in &mut p.series {
            *s = thinned(s);
        }
    }
    let fig = &fig;
    let (w, h) = size(fig);
    let svg_path = stem.with_extension("svg");
    let mut svg = String::new();
    draw_figure(
        SVGBackend::with_string(&mut svg, (w, h)).into_drawing_area(),
        fig,
    )
    .map_err(|m| plot_err(&svg_path, m))?;
    out.write(&svg_path, svg.as_bytes())?;
    let png_path = stem.with_extension("png");
    out.write_file(&png_path, |tmp| {
        draw_figure(BitMapBackend::new(tmp, (w, h)).into_drawing_area(), fig)
    })?;
    Ok(vec![svg_path, png_path])
}

/// A figure whose x axis is time in s: shown in hours when it spans more than 3 h.
fn save_time_figure(out: &mut OutputBatch, mut fig: Figure, stem: &Path) -> Result<Vec<PathBuf>> {
    let t_max = fig
        .panels
        .iter()
        .flat_map(|p| p.series.iter().flat_map(|s| s.x.iter()))
        .fold(0.0f64, |m, t| m.max(t.abs()));
    if t_max > 3.0 * 3600.0 {
        for p in &mut fig.panels {
            for s in &mut p.series {
                s.x.iter_mut().for_each(|t| *t /= 3600.0);
            }
        }
        fig.x_label = "t [h]".into();
    }
    save_figure(out, &fig, stem)
}

/// Reference vs PWC control, one step plot per channel. `channels` are labels with units
/// ("u [m/s^2]"); a signal is (knots in s, `values[piece][channel]`).
pub fn controls_plot(
    out: &mut OutputBatch,
    stem: &Path,
    title: &str,
    channels: &[String],
    reference: (&[f64], &[Vec<f64>]),
    pwc: Option<(&[f64], &[Vec<f64>])>,
    pwc_label: &str,
) -> Result<Vec<PathBuf>> {
    let panels = channels
        .iter()
        .enumerate()
        .map(|(j, name)| {
            let mut series = vec![Series::step(
                "reference u*",
                reference.0,
                &reference.1.iter().map(|v| v[j]).collect::<Vec<_>>(),
            )];
            if let Some((k, v)) = pwc {
                series.push(Series::step(
                    pwc_label,
                    k,
                    &v.iter().map(|v| v[j]).collect::<Vec<_>>(),
                ));
            }
            Panel {
                y_label: name.clone(),
                series,
                log_y: false,
            }
        })
        .collect();
    save_time_figure(out, Figure::new(title, "t [s]", panels), stem)
}

/// States against time: one panel per state (labels with units), `runs` = (label, `states[time][state]`).
pub fn states_plot(
    out: &mut OutputBatch,
    stem: &Path,
    title: &str,
    states: &[String],
    times: &[f64],
    runs: &[(&str, &[Vec<f64>])],
) -> Result<Vec<PathBuf>> {
    let panels = states
        .iter()
        .enumerate()
        .map(|(i, name)| Panel {
            y_label: name.clone(),
            series: runs
                .iter()
                .enumerate()
                .map(|(r, (label, xs))| {
                    Series::line(*label, times.to_vec(), xs.iter().map(|x| x[i]).collect())
                        .with_style(if r == 0 { Style::Line } else { Style::Dashed })
                })
                .collect(),
            log_y: false,
        })
        .collect();
    save_time_figure(out, Figure::new(title, "t [s]", panels), stem)
}

/// Final error against sigma, with further curves (bounds) as (label, values); log y axis.
pub fn sweep_plot(
    out: &mut OutputBatch,
    stem: &Path,
    title: &str,
    y_label: &str,
    sigmas: &[usize],
    curves: &[(&str, &[f64])],
) -> Result<Vec<PathBuf>> {
    let x: Vec<f64> = sigmas.iter().map(|&s| s as f64).collect();
    let series = curves
        .iter()
        .map(|(label, y)| Series::line(*label, x.clone(), y.to_vec()).with_style(Style::LinePoints))
        .collect();
    save_figure(
        out,
        &Figure::new(
            title,
            "switchings sigma",
            vec![Panel {
                y_label: y_label.into(),
                series,
                log_y: true,
            }],
        ),
        stem,
    )
}

/// The Theorem-1 bound (eq. 3) against the actual error |x~(t) - x*(t)| over time.
pub fn bound_plot(
    out: &mut OutputBatch,
    stem: &Path,
    title: &str,
    y_label: &str,
    times: &[f64],
    bound: &[f64],
    actual: &[f64],
) -> Result<Vec<PathBuf>> {
    let series = vec![
        Series::line("bound (Theorem 1)", times.to_vec(), bound.to_vec()),
        Series::line("actual error", times.to_vec(), actual.to_vec()),
    ];
    // A logarithmic axis when the curves span more than three decades.
    let pos = bound
        .iter()
        .chain(actual)
        .copied()
        .filter(|v| v.is_finite() && *v > 0.0);
    let (lo, hi) = pos.fold((f64::INFINITY, 0.0f64), |(l, h), v| (l.min(v), h.max(v)));
    let log_y = hi > 0.0 && hi / lo > 1e3;
    save_figure(
        out,
        &Figure::new(
            title,
            "t [s]",
            vec![Panel {
                y_label: y_label.into(),
                series,
                log_y,
            }],
        ),
        stem,
    )
}

/// An x-y track plot with markers and ellipses (e.g. a lon/lat map with start, goal and the
/// tolerance circle).
#[allow(clippy::too_many_arguments)] // the batch, the stem and six parts of a map
pub fn track_plot(
    out: &mut OutputBatch,
    stem: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    tracks: Vec<Series>,
    markers: Vec<Marker>,
    ellipses: Vec<Ellipse>,
) -> Result<Vec<PathBuf>> {
    let fig = Figure {
        title: title.into(),
        x_label: x_label.into(),
        panels: vec![Panel {
            y_label: y_label.into(),
            series: tracks,
            log_y: false,
        }],
        markers,
        ellipses,
    };
    save_figure(out, &fig, stem)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn all_plots_render() {
        let dir = std::env::temp_dir().join("pwc-plot-test");
        std::fs::create_dir_all(&dir).unwrap();
        let mut out = OutputBatch::new();
        let rk = [0.0, 1.0, 2.0, 3.0, 4.0];
        let rv = vec![
            vec![1.0, 0.5],
            vec![-1.0, 0.2],
            vec![1.0, -0.3],
            vec![-1.0, 0.0],
        ];
        let pk = [0.0, 1.7, 4.0];
        let pv = vec![vec![0.8, 0.3], vec![-0.6, 0.0]];
        let f = controls_plot(
            &mut out,
            &dir.join("controls"),
            "Controls",
            &["u1 [N]".into(), "u2 [N]".into()],
            (&rk, &rv),
            Some((&pk, &pv)),
            "PWC, sigma = 1",
        )
        .unwrap();
        let t: Vec<f64> = (0..=40).map(|k| k as f64 * 0.1).collect();
        let a: Vec<Vec<f64>> = t.iter().map(|t| vec![t.sin(), t.cos()]).collect();
        let b: Vec<Vec<f64>> = t
            .iter()
            .map(|t| vec![t.sin() * 0.9, t.cos() * 1.1])
            .collect();
        states_plot(
            &mut out,
            &dir.join("states"),
            "States",
            &["x [m]".into(), "v [m/s]".into()],
            &t,
            &[("reference", &a), ("PWC", &b)],
        )
        .unwrap();
        sweep_plot(
            &mut out,
            &dir.join("sweep"),
            "Sweep",
            "final error",
            &[1, 2, 3, 4],
            &[
                ("final error", &[1.0, 0.1, 0.01, 0.003]),
                ("bound eq. (16)", &[3.0, 0.5, 0.2, 0.05]),
            ],
        )
        .unwrap();
        bound_plot(
            &mut out,
            &dir.join("bound"),
            "Bound",
            "|x~ - x*|",
            &t,
            &t.iter().map(|t| 0.2 * t).collect::<Vec<_>>(),
            &t.iter().map(|t| 0.1 * t.sin().abs()).collect::<Vec<_>>(),
        )
        .unwrap();
        track_plot(
            &mut out,
            &dir.join("track"),
            "Float track",
            "lon [deg]",
            "lat [deg]",
            vec![
                Series::line("PWC", vec![10.637, 10.6, 10.56], vec![68.746, 68.8, 68.88]),
                Series::line(
                    "reference",
                    vec![10.637, 10.59, 10.555],
                    vec![68.746, 68.82, 68.886],
                )
                .with_style(Style::Dashed),
            ],
            vec![
                Marker {
                    label: "start".into(),
                    x: 10.637,
                    y: 68.746,
                },
                Marker {
                    label: "goal".into(),
                    x: 10.555,
                    y: 68.886,
                },
            ],
            vec![Ellipse {
                label: "400 m".into(),
                cx: 10.555,
                cy: 68.886,
                rx: 400.0 / (111320.0 * 68.886f64.to_radians().cos()),
                ry: 400.0 / 110540.0,
            }],
        )
        .unwrap();
        out.commit().unwrap();
        assert!(f.iter().all(|p| std::fs::metadata(p).unwrap().len() > 1000));
        let mut out = OutputBatch::new();
        // Many channels: two columns.
        let names: Vec<String> = (1..=7).map(|j| format!("T{j} [N]")).collect();
        let rv6: Vec<Vec<f64>> = rv
            .iter()
            .map(|v| (0..7).map(|j| v[0] * (j as f64 + 1.0) / 7.0).collect())
            .collect();
        let pv6: Vec<Vec<f64>> = pv
            .iter()
            .map(|v| (0..7).map(|j| v[0] * (7.0 - j as f64) / 7.0).collect())
            .collect();
        controls_plot(
            &mut out,
            &dir.join("controls7"),
            "Seven channels",
            &names,
            (&rk, &rv6),
            Some((&pk, &pv6)),
            "PWC",
        )
        .unwrap();
        out.commit().unwrap();
        assert!(dir.join("controls7.png").exists());
    }

    #[test]
    fn long_series_are_thinned_keeping_extremes() {
        let n = 2_000_000;
        let x: Vec<f64> = (0..n).map(|k| k as f64).collect();
        let y: Vec<f64> = (0..n)
            .map(|k| if k == 1_234_567 { 9.0 } else { (k % 7) as f64 })
            .collect();
        let t = thinned(&Series::line("s", x, y));
        assert!(t.x.len() <= MAX_PLOT_POINTS + 1, "{}", t.x.len());
        assert!(t.x.windows(2).all(|w| w[0] < w[1]));
        assert_eq!(t.y.iter().cloned().fold(0.0, f64::max), 9.0);
        assert_eq!(t.y.iter().cloned().fold(9.0, f64::min), 0.0);
        assert_eq!((t.x[0], *t.x.last().unwrap()), (0.0, (n - 1) as f64));
    }
}
