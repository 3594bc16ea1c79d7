//! The ROMS/CROCO native reader: a history (or averages) file with u on (time, s_rho, eta_u,
//! xi_u), v on (time, s_rho, eta_v, xi_v), zeta on (time, eta_rho, xi_rho), the s-coordinate
//! (s_rho, Cs_r or CROCO's Cs_rho, hc, Vtransform) and the grid (lon_rho, lat_rho, h, angle,
//! mask_rho/u/v) in the same file or in a separate grid file, read into a [`RomsModel`].
//!
//! [`read_roms`] runs the steps: the velocities ([`find_uv`]), the grid ([`read_grid`], from
//! the grid file when the history file lacks `lon_rho`), the s-coordinate
//! ([`read_s_levels`]), the time axis and its window, then zeta, u and v for the records and
//! the index box that the [`ReadWindow`] needs ([`read_fields`]): a forecast of many gigabytes
//! is read only where the scenario goes.

use super::grid::NodeBins;
use super::ncfile::{attr_str, Nc};
use super::read_cf::read_times;
use super::roms::{RomsModel, SLevels, Staggered};
use super::window::{cut, index_box, record_range};
use super::{ReadWindow, VariableNames};
use netcdf_reader::NcVariable;
use pwc_core::error::{Error, Result};
use std::ops::Range;
use std::sync::Arc;

/// True if the file looks like ROMS/CROCO native output: a `s_rho` dimension and a velocity on
/// (time, s_rho, eta_u, xi_u).
pub(super) fn is_roms(nc: &Nc) -> bool {
    nc.vars.iter().any(|v| {
        let d: Vec<&str> = v.dimensions.iter().map(|d| d.name.as_str()).collect();
        d.len() == 4 && d[1] == "s_rho" && d[2].starts_with("eta_") && d[3].starts_with("xi_")
    })
}

/// The grid of a ROMS file, cut to an index box.
struct Grid {
    /// Rows (eta) and columns (xi) of the rho grid read.
    rows: Range<usize>,
    cols: Range<usize>,
    lon: Vec<f64>,
    lat: Vec<f64>,
    h: Vec<f64>,
    angle: Vec<f64>,
    mask_rho: Vec<f64>,
    /// mask_u, mask_v as read (None: all water), on their own point sets.
    mask_u: Option<Vec<f64>>,
    mask_v: Option<Vec<f64>>,
}

fn need<'n>(nc: &'n Nc, name: &str, what: &str, key: &str) -> Result<&'n NcVariable> {
    nc.by_name(name).ok_or_else(|| {
        Error::input(
            key,
            format!(
                "{}: ROMS native file without '{name}' ({what}); its variables are: {}",
                nc.label,
                nc.var_list()
            ),
        )
    })
}

fn dim_names(v: &NcVariable) -> Vec<String> {
    v.dimensions.iter().map(|d| d.name.clone()).collect()
}

/// u and v, checked: u on (time, s_rho, eta_u, xi_u), v on (time, s_rho, eta_v, xi_v).
fn find_uv<'n>(nc: &'n Nc, names: &VariableNames) -> Result<(&'n NcVariable, &'n NcVariable)> {
    let u = match nc.explicit("u", &names.u)? {
        Some(u) => u,
        None => need(nc, "u", "the xi velocity", "model.u")?,
    };
    let v = match nc.explicit("v", &names.v)? {
        Some(v) => v,
        None => need(nc, "v", "the eta velocity", "model.v")?,
    };
    for (key, var, stag) in [("model.u", u, "u"), ("model.v", v, "v")] {
        let d = dim_names(var);
        let want = [
            d.first().cloned().unwrap_or_default(),
            "s_rho".into(),
            format!("eta_{stag}"),
            format!("xi_{stag}"),
        ];
        if d.len() != 4 || d[1..] != want[1..] {
            return Err(Error::input(
                key,
                format!(
                    "{}: variable '{}' has dimensions ({}); a ROMS velocity needs (time, s_rho, eta_{stag}, xi_{stag})",
                    nc.label,
                    var.name,
                    d.join(", ")
                ),
            ));
        }
    }
    if u.dimensions[0].name != v.dimensions[0].name {
        return Err(Error::input(
            "model.v",
            format!("{}: u and v have different time dimensions", nc.label),
        ));
    }
    Ok((u, v))
}

/// A dimension's size in the file, by name (0 if absent).
fn dim_size(var: &NcVariable, k: usize) -> usize {
    var.dimensions.get(k).map_or(0, |d| d.size as usize)
}

/// The grid from `g` (the history file or the grid file), cut to the window's box.
fn read_grid(g: &Nc, eta_rho: usize, xi_rho: usize, w: &ReadWindow) -> Result<Grid> {
    let key = "model.grid";
    let read2 = |name: &str, what: &str| -> Result<Vec<f64>> {
        let var = need(g, name, what, key)?;
        let d = dim_names(var);
        if d != ["eta_rho", "xi_rho"] || dim_size(var, 0) != eta_rho || dim_size(var, 1) != xi_rho {
            return Err(Error::input(
                key,
                format!(
                    "{}: '{name}' is on ({}) of size {} x {}, the currents' rho grid is eta_rho {eta_rho} x xi_rho {xi_rho}: the grid file does not belong to this output",
                    g.label,
                    d.join(", "),
                    dim_size(var, 0),
                    dim_size(var, 1)
                ),
            ));
        }
        g.read_f64(var)
    };
    let lon = read2("lon_rho", "longitude of rho points")?;
    let lat = read2("lat_rho", "latitude of rho points")?;
    if lon.iter().chain(&lat).any(|x| !x.is_finite()) {
        return Err(Error::input(
            key,
            format!("{}: lon_rho/lat_rho have missing values", g.label),
        ));
    }
    let [rows, cols] = index_box(&lon, &lat, eta_rho, xi_rho, w);
    let c = |a: &[f64]| cut(a, xi_rho, &rows, &cols);
    let h = read2("h", "bathymetry at rho points")?;
    let angle = read2(
        "angle",
        "angle between the xi axis and east, needed to rotate u, v",
    )?;
    let mask_rho = match g.by_name("mask_rho") {
        Some(_) => c(&read2("mask_rho", "land mask")?),
        None => vec![1.0; rows.len() * cols.len()],
    };
    let mask = |name: &str| g.by_name(name).map(|v| g.read_f64(v)).transpose();
    Ok(Grid {
        lon: c(&lon),
        lat: c(&lat),
        h: c(&h),
        angle: c(&angle),
        mask_rho,
        mask_u: mask("mask_u")?,
        mask_v: mask("mask_v")?,
        rows,
        cols,
    })
}

/// The first of `names` present in the history file or, failing that, the grid file.
fn find_in<'n>(
    nc: &'n Nc,
    grid: Option<&'n Nc>,
    names: &[&str],
) -> Option<(&'n Nc<'n>, &'n NcVariable)> {
    for f in std::iter::once(nc).chain(grid) {
        for n in names {
            if let Some(v) = f.by_name(n) {
                return Some((f, v));
            }
        }
    }
    None
}

/// The s-coordinate: s_rho, Cs_r (CROCO: Cs_rho), hc, Vtransform (or the CF standard_name of
/// s_rho, ocean_s_coordinate_g1 / _g2).
fn read_s_levels(nc: &Nc, grid: Option<&Nc>, nz: usize) -> Result<SLevels> {
    let missing = |what: &str| {
        Error::input(
            "model.currents",
            format!(
                "{}: ROMS native file without {what}: the s-level depths need s_rho, Cs_r (or Cs_rho), hc and Vtransform",
                nc.label
            ),
        )
    };
    let (fs, s_var) = find_in(nc, grid, &["s_rho"]).ok_or_else(|| missing("'s_rho'"))?;
    let s = fs.read_f64(s_var)?;
    let (fc, c_var) =
        find_in(nc, grid, &["Cs_r", "Cs_rho"]).ok_or_else(|| missing("'Cs_r' or 'Cs_rho'"))?;
    let c = fc.read_f64(c_var)?;
    let (fh, hc_var) = find_in(nc, grid, &["hc"]).ok_or_else(|| missing("'hc'"))?;
    let hc = fh.read_f64(hc_var)?.first().copied().unwrap_or(f64::NAN);
    let vt = match find_in(nc, grid, &["Vtransform"]) {
        Some((f, v)) => f.read_f64(v)?.first().copied().unwrap_or(f64::NAN),
        None => match attr_str(s_var, "standard_name").as_deref() {
            Some("ocean_s_coordinate_g1") => 1.0,
            Some("ocean_s_coordinate_g2") => 2.0,
            _ => {
                return Err(missing(
                    "'Vtransform' (or an s_rho standard_name ocean_s_coordinate_g1/g2)",
                ))
            }
        },
    };
    let bad = |m: String| Error::input("model.currents", format!("{}: {m}", nc.label));
    if s.len() != nz || c.len() != nz {
        return Err(bad(format!(
            "s_rho ({}) and Cs_r ({}) must have one value per s-level ({nz})",
            s.len(),
            c.len()
        )));
    }
    if nz < 2 {
        return Err(bad("the velocities need at least 2 s-levels".into()));
    }
    if vt != 1.0 && vt != 2.0 {
        return Err(bad(format!("Vtransform {vt} is not 1 or 2")));
    }
    if !(hc.is_finite() && hc >= 0.0) {
        return Err(bad(format!("hc = {hc} m is not a depth")));
    }
    let ok = |a: &[f64]| a.iter().all(|x| x.is_finite() && (-1.0..=0.0).contains(x));
    if !ok(&s) || !ok(&c) || !s.windows(2).all(|w| w[1] > w[0]) {
        return Err(bad(
            "s_rho must increase in (-1, 0) from the bottom up and Cs_r lie in [-1, 0] (missing values?)".into(),
        ));
    }
    Ok(SLevels {
        vtransform: vt as u8,
        s,
        c,
        hc,
    })
}

/// zeta, u, v for `recs` on the grid's box: u, v at land faces (mask <= 0.5) set to 0.
fn read_fields(
    nc: &Nc,
    (u, v): (&NcVariable, &NcVariable),
    grid: &Grid,
    recs: Range<usize>,
    nz: usize,
) -> Result<(Vec<f32>, Staggered, Staggered)> {
    let (rows, cols) = (&grid.rows, &grid.cols);
    let zeta = match nc.by_name("zeta") {
        Some(z) => nc.read_slice_f64(z, &[recs.clone(), rows.clone(), cols.clone()])?,
        None => vec![0.0; recs.len() * rows.len() * cols.len()],
    };
    let stag =
        |var: &NcVariable, mask: &Option<Vec<f64>>, dj: usize, di: usize| -> Result<Staggered> {
            let (fy, fx) = (dim_size(var, 2), dim_size(var, 3));
            let r = rows.start..(rows.end - dj).min(fy);
            let c = cols.start..(cols.end - di).min(fx);
            if r.is_empty() || c.is_empty() {
                return Err(Error::input(
                    "model.currents",
                    format!(
                        "{}: '{}' has no points in the region read",
                        nc.label, var.name
                    ),
                ));
            }
            let mut data = nc.read_slice_f64(var, &[recs.clone(), 0..nz, r.clone(), c.clone()])?;
            if let Some(m) = mask {
                let m = cut(m, fx, &r, &c);
                let plane = m.len();
                for (k, x) in data.iter_mut().enumerate() {
                    if m[k % plane] <= 0.5 {
                        *x = 0.0;
                    }
                }
            }
            Ok(Staggered {
                data: Arc::new(data.iter().map(|&x| x as f32).collect()),
                ny: r.len(),
                nx: c.len(),
                offset: [dj as f64 * 0.5, di as f64 * 0.5],
            })
        };
    let su = stag(u, &grid.mask_u, 0, 1)?;
    let sv = stag(v, &grid.mask_v, 1, 0)?;
    Ok((zeta.iter().map(|&x| x as f32).collect(), su, sv))
}

/// Reads ROMS/CROCO native currents (the steps are named in the module doc); `grid` is the
/// separate grid file, if any.
pub(super) fn read_roms(
    nc: &Nc,
    grid: Option<&Nc>,
    names: &VariableNames,
    window: &ReadWindow,
) -> Result<RomsModel> {
    let (u, v) = find_uv(nc, names)?;
    let nz = dim_size(u, 1);
    let rho = nc
        .by_name("zeta")
        .or_else(|| nc.by_name("lon_rho"))
        .or_else(|| nc.by_name("mask_rho"))
        .or_else(|| nc.by_name("h"));
    let (eta_rho, xi_rho) = match nc
        .nc
        .dimension("eta_rho")
        .ok()
        .zip(nc.nc.dimension("xi_rho").ok())
    {
        Some((a, b)) => (a.size as usize, b.size as usize),
        None => match rho {
            Some(r) if r.dimensions.len() >= 2 => (
                dim_size(r, r.dimensions.len() - 2),
                dim_size(r, r.dimensions.len() - 1),
            ),
            _ => (dim_size(u, 2), dim_size(u, 3) + 1),
        },
    };
    let gfile = if nc.by_name("lon_rho").is_some() {
        nc
    } else {
        grid.ok_or_else(|| {
            Error::input(
                "model.grid",
                format!(
                    "{}: ROMS output without its grid (no lon_rho): set model.grid = \"<grid file>.nc\"",
                    nc.label
                ),
            )
        })?
    };
    let g = read_grid(gfile, eta_rho, xi_rho, window)?;
    let levels = read_s_levels(nc, grid, nz)?;
    let tname = names
        .time
        .clone()
        .unwrap_or_else(|| u.dimensions[0].name.clone());
    let tvar = nc.explicit("time", &Some(tname.clone()))?.ok_or_else(|| {
        Error::input(
            "model.time",
            format!("{}: no time variable '{tname}'", nc.label),
        )
    })?;
    let all_times = read_times(nc, tvar)?;
    if !all_times.windows(2).all(|w| w[1] > w[0]) || all_times.iter().any(|t| !t.is_finite()) {
        return Err(Error::input(
            "model.time",
            format!("{}: times must be finite and strictly increasing", nc.label),
        ));
    }
    if all_times.is_empty() {
        return Err(Error::input(
            "model.time",
            format!("{}: no time records", nc.label),
        ));
    }
    let recs = record_range(&all_times, window);
    let times = all_times[recs.clone()].to_vec();
    let (zeta, su, sv) = read_fields(nc, (u, v), &g, recs, nz)?;
    let (ny, nx) = (g.rows.len(), g.cols.len());
    if ny < 2 || nx < 2 {
        return Err(Error::input(
            "model.currents",
            format!(
                "{}: the region read has {ny} x {nx} rho points, at least 2 x 2 are needed",
                nc.label
            ),
        ));
    }
    let source = if gfile.label == nc.label {
        nc.label.to_string()
    } else {
        format!("{} (grid {})", nc.label, gfile.label)
    };
    Ok(RomsModel {
        source,
        ny,
        nx,
        bins: NodeBins::new(&g.lon, &g.lat),
        cos_a: g.angle.iter().map(|a| a.cos()).collect(),
        sin_a: g.angle.iter().map(|a| a.sin()).collect(),
        lon: g.lon,
        lat: g.lat,
        h: g.h,
        mask: g
            .mask_rho
            .iter()
            .map(|&m| if m > 0.5 { 1.0 } else { 0.0 })
            .collect(),
        levels,
        times,
        zeta: Arc::new(zeta),
        u: su,
        v: sv,
    })
}
