//! The float kind's map (`track.svg/png`, and `ensemble_tracks.svg/png` with an ensemble): the
//! currents sampled for [`crate::plot::map_plot`] over the region of the tracks. A raster of 80
//! x 70 cells shows land (no current data at the surface there: land cells and, on CF z-level
//! files, the band of grid cells next to land) and the sea floor
//! ([`CurrentField::sea_floor_depth_m`]: the bathymetry of ROMS files, the deepest level with
//! data on CF z-level files); arrows on a 12 x 12 lattice show the current at the depth the PWC
//! schedule holds longest (its legend says which depth), at the start time; then the tracks, the
//! start, the goal and the tolerance circle.

use crate::error::Result;
use crate::ocean::{format_utc, CurrentField, OceanModel};
use crate::output::OutputBatch;
use crate::plot::{self, Arrow, MapLayers, Raster};
use pwc_ocean::float::Float as FloatModel;
use std::path::Path;

/// Raster cells across and up the map; arrows per side.
const RASTER: (usize, usize) = (80, 70);
const ARROWS: usize = 12;

/// A circle of `radius_m` (m) around (lon, lat) as an ellipse in degrees.
pub fn tolerance_ellipse(label: String, at: [f64; 2], radius_m: f64) -> plot::Ellipse {
    plot::Ellipse {
        label,
        cx: at[0],
        cy: at[1],
        rx: radius_m / (111_320.0 * at[1].to_radians().cos()),
        ry: radius_m / 110_540.0,
    }
}

/// The region [lon_lo, lon_hi, lat_lo, lat_hi] (deg) of the tracks, markers and circles, with a
/// margin of 15 % on every side.
fn region(
    tracks: &[plot::Series],
    markers: &[plot::Marker],
    ellipses: &[plot::Ellipse],
) -> [f64; 4] {
    let mut b = [
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    ];
    let mut add = |x: f64, y: f64| {
        if x.is_finite() && y.is_finite() {
            b = [b[0].min(x), b[1].max(x), b[2].min(y), b[3].max(y)];
        }
    };
    for s in tracks {
        s.x.iter().zip(&s.y).for_each(|(x, y)| add(*x, *y));
    }
    markers.iter().for_each(|m| add(m.x, m.y));
    for e in ellipses {
        add(e.cx - e.rx, e.cy - e.ry);
        add(e.cx + e.rx, e.cy + e.ry);
    }
    if !b[0].is_finite() {
        return [0.0, 1.0, 0.0, 1.0];
    }
    let (mx, my) = (
        0.15 * (b[1] - b[0]).max(1e-4),
        0.15 * (b[3] - b[2]).max(1e-4),
    );
    [b[0] - mx, b[1] + mx, b[2] - my, b[3] + my]
}

/// Land, sea floor and arrows over `view` (deg), the arrows at `depth_m` (m) at the float's t = 0.
fn layers(f: &FloatModel<OceanModel>, view: [f64; 4], depth_m: f64) -> MapLayers {
    let cur = &f.currents;
    let (nx, ny) = RASTER;
    let (dlon, dlat) = (
        (view[1] - view[0]) / nx as f64,
        (view[3] - view[2]) / ny as f64,
    );
    let cell = |ll: [f64; 2]| match cur.lonlat_to_grid(ll) {
        Err(_) => plot::map::Cell::Outside,
        Ok(p) => match (cur.is_land(p), cur.sea_floor_depth_m(p)) {
            (Ok(true), _) => plot::map::Cell::Land,
            (Ok(false), Ok(d)) => plot::map::Cell::Sea(d),
            _ => plot::map::Cell::Outside,
        },
    };
    let (lon0, lat0) = (view[0] + 0.5 * dlon, view[2] + 0.5 * dlat);
    let cells = (0..nx * ny)
        .map(|k| cell([lon0 + (k % nx) as f64 * dlon, lat0 + (k / nx) as f64 * dlat]))
        .collect();
    let mut arrows = vec![];
    for j in 0..ARROWS {
        for i in 0..ARROWS {
            let ll = [
                view[0] + (i as f64 + 0.5) / ARROWS as f64 * (view[1] - view[0]),
                view[2] + (j as f64 + 0.5) / ARROWS as f64 * (view[3] - view[2]),
            ];
            let Ok(p) = cur.lonlat_to_grid(ll) else {
                continue;
            };
            let Ok(w) = cur.velocity(p, depth_m, f.epoch_unix_s) else {
                continue;
            };
            let en = cur.grid_to_east_north(p, w);
            arrows.push(Arrow {
                lon: ll[0],
                lat: ll[1],
                east_m_s: en[0],
                north_m_s: en[1],
            });
        }
    }
    let fastest = arrows
        .iter()
        .map(|a| a.east_m_s.hypot(a.north_m_s))
        .fold(0.0, f64::max);
    MapLayers {
        raster: Raster {
            lon0,
            lat0,
            dlon,
            dlat,
            nx,
            cells,
        },
        arrows,
        arrows_label: format!(
            "current at {depth_m:.0} m, {} (fastest {fastest:.2} m/s)",
            format_utc(f.epoch_unix_s)
        ),
    }
}

/// The depth (m) held longest by a PWC schedule (knots s, values m).
pub fn longest_held_depth_m(knots: &[f64], values: &[Vec<f64>]) -> f64 {
    (0..values.len())
        .max_by(|&a, &b| (knots[a + 1] - knots[a]).total_cmp(&(knots[b + 1] - knots[b])))
        .map_or(0.0, |k| values[k][0])
}

/// Stages `<stem>.svg/png`: the map of `tracks` (lon/lat series) over `f`'s currents with the
/// start, the goal and a tolerance circle of `tolerance_m` (m) around it, arrows at `depth_m` (m).
#[allow(clippy::too_many_arguments)] // the batch, the stem, the title and five parts of a map
pub fn map_file(
    files: &mut OutputBatch,
    stem: &Path,
    title: &str,
    f: &FloatModel<OceanModel>,
    tracks: &[plot::Series],
    (start, goal): (Option<[f64; 2]>, Option<[f64; 2]>),
    tolerance_m: f64,
    depth_m: f64,
) -> Result<()> {
    let mut markers = vec![];
    let mut ellipses = vec![];
    for (label, at) in [("start", start), ("goal", goal)] {
        if let Some(at) = at {
            markers.push(plot::Marker {
                label: label.into(),
                x: at[0],
                y: at[1],
            });
        }
    }
    if let Some(g) = goal {
        ellipses.push(tolerance_ellipse(
            format!("tolerance {tolerance_m:.0} m"),
            g,
            tolerance_m,
        ));
    }
    let view = plot::map::true_shape(region(tracks, &markers, &ellipses));
    let layers = layers(f, view, depth_m);
    plot::map_plot(
        files,
        stem,
        title,
        view,
        tracks,
        (&markers, &ellipses),
        &layers,
    )?;
    Ok(())
}
