//! The CF z-level reader: a NetCDF file with velocities u, v on (time, depth, y, x), 1-D time
//! and depth coordinates and either a regular lon/lat grid or a projected grid with 2-D
//! longitude/latitude arrays (see the `currents` module doc), read into an [`ZLevelModel`].
//!
//! [`read_netcdf`] runs the steps in order: find the velocities ([`find_velocities`]), the time
//! axis ([`read_times`]), the depth axis ([`read_depths`]), the horizontal grid
//! ([`read_horizontal`]), then builds the model and rotates east/north velocities on a
//! projected grid to the grid axes.

use super::grid::Horizontal;
use super::ncfile::{attr_str, Nc};
use super::time::parse_cf_time_units;
use super::window::{axis_range, cut, index_box, record_range, two_records};
use super::{GridKind, ReadWindow, VariableNames, ZLevelModel};
use netcdf_reader::NcVariable;
use pwc_core::error::{Error, Result};
use std::ops::Range;

const U_STANDARD_NAMES: [&str; 5] = [
    "x_sea_water_velocity",
    "sea_water_x_velocity",
    "eastward_sea_water_velocity",
    "baroclinic_eastward_sea_water_velocity",
    "surface_eastward_sea_water_velocity",
];
const V_STANDARD_NAMES: [&str; 5] = [
    "y_sea_water_velocity",
    "sea_water_y_velocity",
    "northward_sea_water_velocity",
    "baroclinic_northward_sea_water_velocity",
    "surface_northward_sea_water_velocity",
];

/// Spellings of m/s accepted on a velocity variable (lower case, '.' and '*' as spaces).
const M_PER_S: [&str; 11] = [
    "m/s",
    "m s-1",
    "m s^-1",
    "meter second-1",
    "meters/second",
    "meter/second",
    "metre/second",
    "metres/second",
    "m/sec",
    "meters per second",
    "m s**-1",
];

/// Reads a CF z-level file into a model (the steps are named in the module doc): only the
/// window's records, the index box around its lon/lat box and, in an ensemble file, its member.
pub(super) fn read_netcdf(
    nc: &Nc,
    names: &VariableNames,
    window: &ReadWindow,
) -> Result<ZLevelModel> {
    let (u, v) = find_velocities(nc, names)?;
    let ens = ensemble_dim(nc, u, window.ensemble_dimension.as_deref())?;
    let dims: Vec<String> = u
        .dimensions
        .iter()
        .enumerate()
        .filter(|(k, _)| ens.as_ref().is_none_or(|e| e.0 != *k))
        .map(|(_, d)| d.name.clone())
        .collect();
    if dims.len() != 4 {
        return Err(Error::input(
            "model.u",
            format!(
                "{}: variable '{}' has dimensions ({}): it needs (time, depth, y, x), and a CF ensemble dimension (realization, ensemble_member, ...; set ensemble_dimension = \"<name>\") if it has a fifth",
                nc.label,
                u.name,
                dim_names(u)
            ),
        ));
    }
    let mut label = nc.label.to_string();
    let member = match &ens {
        // Member 0 of a file without members is the file itself; any other is a mistake.
        None if window.member > 0 => {
            return Err(Error::input(
                "model.realization",
                format!(
                    "is {}, but {} has no CF ensemble dimension (variable '{}' has dimensions ({})): leave realization out, or give the ensemble file",
                    window.member,
                    nc.label,
                    u.name,
                    dim_names(u)
                ),
            ))
        }
        None => None,
        Some((k, name, size)) => {
            if window.member >= *size {
                return Err(Error::input(
                    "model.realization",
                    format!(
                        "is {}, {} has {size} members along '{name}' (0 .. {})",
                        window.member,
                        nc.label,
                        size - 1
                    ),
                ));
            }
            label = format!(
                "{label} (member {} of {size} along '{name}')",
                window.member
            );
            Some((*k, window.member))
        }
    };
    let eastward = attr_str(u, "standard_name").is_some_and(|s| s.contains("eastward"));
    let tvar = coordinate(nc, u, "time", &names.time, &dims[0], "T", &["time"])?;
    let all_times = read_times(nc, tvar)?;
    let zvar = coordinate(
        nc,
        u,
        "depth",
        &names.depth,
        &dims[1],
        "Z",
        &["depth", "depth_below_geoid"],
    )?;
    let depths = read_depths(nc, zvar)?;
    let whole = read_horizontal(nc, u, names, &dims)?;
    let recs = two_records(record_range(&all_times, window), all_times.len());
    let (horizontal, rows, cols) = crop_horizontal(whole, window);
    let times = all_times[recs.clone()].to_vec();
    let mut ranges = vec![recs, 0..depths.len(), rows, cols];
    if let Some((k, m)) = member {
        ranges.insert(k, m..m + 1);
    }
    let uu = nc.read_slice_f64(u, &ranges)?;
    let vv = nc.read_slice_f64(v, &ranges)?;
    let mut model = ZLevelModel::new(horizontal, depths, times, uu, vv, &label)?;
    if eastward && model.kind == GridKind::Projected {
        model.rotate_east_north_to_grid();
    }
    Ok(model)
}

/// A variable's dimension names, comma separated (for messages).
fn dim_names(v: &NcVariable) -> String {
    v.dimensions
        .iter()
        .map(|d| format!("{} = {}", d.name, d.size))
        .collect::<Vec<_>>()
        .join(", ")
}

/// Dimension names taken for a CF ensemble dimension without `ensemble_dimension` (as are
/// dimensions whose coordinate variable has `standard_name = "realization"`).
const ENSEMBLE_DIM_NAMES: [&str; 6] = [
    "realization",
    "ensemble_member",
    "member",
    "ensemble",
    "number",
    "ens",
];

/// The CF ensemble dimension of `u`: (its position among u's dimensions, name, size). The one
/// named `wanted` (an error naming it and u's dimensions if u lacks it), else one called like
/// [`ENSEMBLE_DIM_NAMES`] or whose coordinate has `standard_name = "realization"`; None if u
/// has none.
pub(super) fn ensemble_dim(
    nc: &Nc,
    u: &NcVariable,
    wanted: Option<&str>,
) -> Result<Option<(usize, String, usize)>> {
    let at = |k: usize| {
        let d = &u.dimensions[k];
        Some((k, d.name.clone(), d.size as usize))
    };
    if let Some(w) = wanted {
        return match u.dimensions.iter().position(|d| d.name == w) {
            // With 4 dimensions the velocity has none to spare: each is time, depth, y or x.
            Some(_) if u.dimensions.len() <= 4 => Err(Error::input(
                "ensemble_dimension",
                format!(
                    "'{w}' is one of the {} dimensions ({}) that the velocity '{}' in {} needs as time, depth, y and x: the file has no ensemble dimension; leave ensemble_dimension out",
                    u.dimensions.len(),
                    dim_names(u),
                    u.name,
                    nc.label
                ),
            )),
            Some(k) => Ok(at(k)),
            None => Err(Error::input(
                "ensemble_dimension",
                format!(
                    "'{w}' is not a dimension of the velocity '{}' in {}: its dimensions are ({}); name one of them, or leave ensemble_dimension out for a file without members",
                    u.name,
                    nc.label,
                    dim_names(u)
                ),
            )),
        };
    }
    let realization = |d: &str| {
        nc.vars.iter().any(|v| {
            v.dimensions.len() == 1
                && v.dimensions[0].name == d
                && attr_str(v, "standard_name").as_deref() == Some("realization")
        })
    };
    Ok(u.dimensions
        .iter()
        .position(|d| ENSEMBLE_DIM_NAMES.contains(&d.name.as_str()) || realization(&d.name))
        .and_then(at))
}

/// The ensemble dimension (name, size) of a CF z-level file's velocity, if it has one (see
/// [`ensemble_dim`]).
pub(super) fn ensemble_size(
    nc: &Nc,
    names: &VariableNames,
    wanted: Option<&str>,
) -> Result<Option<(String, usize)>> {
    let (u, _) = find_velocities(nc, names)?;
    Ok(ensemble_dim(nc, u, wanted)?.map(|(_, n, s)| (n, s)))
}

/// The part of a horizontal grid the window's lon/lat box needs (with its margin), and the
/// rows (y) and columns (x) it is in the file.
fn crop_horizontal(h: Horizontal, w: &ReadWindow) -> (Horizontal, Range<usize>, Range<usize>) {
    let m = w.margin_cells;
    match h {
        Horizontal::LonLat { lon, lat } => {
            let b = w.lonlat_box;
            let cols = axis_range(&lon, b.map(|b| [b[0], b[1]]), true, m);
            let rows = axis_range(&lat, b.map(|b| [b[2], b[3]]), false, m);
            let h = Horizontal::LonLat {
                lon: lon[cols.clone()].to_vec(),
                lat: lat[rows.clone()].to_vec(),
            };
            (h, rows, cols)
        }
        Horizontal::Projected { x_m, y_m, lon, lat } => {
            let (ny, nx) = (y_m.len(), x_m.len());
            let [rows, cols] = index_box(&lon, &lat, ny, nx, w);
            let h = Horizontal::Projected {
                x_m: x_m[cols.clone()].to_vec(),
                y_m: y_m[rows.clone()].to_vec(),
                lon: cut(&lon, nx, &rows, &cols),
                lat: cut(&lat, nx, &rows, &cols),
            };
            (h, rows, cols)
        }
    }
}

/// The time axis (UTC s) of a CF z-level file, found as [`read_netcdf`] finds it.
pub(super) fn time_axis(nc: &Nc, names: &VariableNames) -> Result<Vec<f64>> {
    let (u, _) = find_velocities(nc, names)?;
    let ens = ensemble_dim(nc, u, None)?.map(|e| e.0);
    let dim = u.dimensions[if ens == Some(0) { 1 } else { 0 }]
        .name
        .clone();
    let tvar = coordinate(nc, u, "time", &names.time, &dim, "T", &["time"])?;
    read_times(nc, tvar)
}

/// One velocity variable: named by `model.<key>`, else the first 4-D variable with one of the
/// standard names `stds`, else one named like `fallback`.
fn find_velocity<'n>(
    nc: &'n Nc,
    key: &str,
    n: &Option<String>,
    stds: &[&str],
    fallback: &[&str],
    what: &str,
) -> Result<&'n NcVariable> {
    if let Some(v) = nc.explicit(key, n)? {
        return Ok(v);
    }
    for s in stds {
        if let Some(v) = nc.vars.iter().find(|v| {
            attr_str(v, "standard_name").as_deref() == Some(*s)
                && (4..=5).contains(&v.dimensions.len())
        }) {
            return Ok(v);
        }
    }
    for f in fallback {
        if let Some(v) = nc
            .by_name(f)
            .filter(|v| (4..=5).contains(&v.dimensions.len()))
        {
            return Ok(v);
        }
    }
    Err(Error::input(
        format!("model.{key}"),
        format!(
            "{} has no {what} velocity variable (a 4-D variable with standard_name {} or named {}): set model.{key} = \"<variable name>\"; its variables are: {}",
            nc.label,
            stds[0],
            fallback.join("/"),
            nc.var_list()
        ),
    ))
}

/// The u and v variables, checked: units m/s (a variable in other units, temperature or cm/s,
/// would give plausible-looking but wrong drift), 4 dimensions, the same for both.
fn find_velocities<'n>(
    nc: &'n Nc,
    names: &VariableNames,
) -> Result<(&'n NcVariable, &'n NcVariable)> {
    let u = find_velocity(
        nc,
        "u",
        &names.u,
        &U_STANDARD_NAMES,
        &["u", "uo", "water_u", "U"],
        "x/eastward",
    )?;
    let v = find_velocity(
        nc,
        "v",
        &names.v,
        &V_STANDARD_NAMES,
        &["v", "vo", "water_v", "V"],
        "y/northward",
    )?;
    for (key, var) in [("u", u), ("v", v)] {
        if let Some(units) = attr_str(var, "units") {
            let k = units.trim().to_ascii_lowercase().replace(['.', '*'], " ");
            if !M_PER_S.contains(&k.as_str()) {
                return Err(Error::input(
                    format!("model.{key}"),
                    format!("variable '{}' of {} has units '{units}', not m/s: name the velocity variable (in m/s) with model.{key}", var.name, nc.label),
                ));
            }
        }
    }
    if !(4..=5).contains(&u.dimensions.len()) {
        return Err(Error::input(
            "model.u",
            format!(
                "variable '{}' must have 4 dimensions (time, depth, y, x), or 5 with a CF ensemble dimension; it has {}",
                u.name,
                u.dimensions.len()
            ),
        ));
    }
    if v.dimensions != u.dimensions {
        return Err(Error::input(
            "model.v",
            format!(
                "variable '{}' must have the same dimensions as '{}' (time, depth, y, x)",
                v.name, u.name
            ),
        ));
    }
    Ok((u, v))
}

/// The coordinate variable of dimension `dim` of `u`: named by `model.<key>`, a 1-D variable
/// named like the dimension, or a 1-D variable along it with the expected `axis` or one of the
/// standard names `stds`.
fn coordinate<'n>(
    nc: &'n Nc,
    u: &NcVariable,
    key: &str,
    n: &Option<String>,
    dim: &str,
    axis: &str,
    stds: &[&str],
) -> Result<&'n NcVariable> {
    if let Some(v) = nc.explicit(key, n)? {
        // A named 1-D coordinate must run along the dimension it stands for (a name such as
        // "X" for the depth would otherwise surface later as a count of values of u).
        let want = u.dimensions.iter().find(|d| d.name == dim).map(|d| d.size);
        if let (1, Some(want)) = (v.dimensions.len(), want) {
            if v.dimensions[0].size != want {
                return Err(Error::input(
                    format!("model.{key}"),
                    format!(
                        "{}: '{}' has {} values (along '{}'), but dimension '{dim}' of '{}' has {want}: name the coordinate of that dimension (the dimensions of '{}': {})",
                        nc.label,
                        v.name,
                        v.dimensions[0].size,
                        v.dimensions[0].name,
                        u.name,
                        u.name,
                        dim_names(u)
                    ),
                ));
            }
        }
        return Ok(v);
    }
    if let Some(v) = nc.vars.iter().find(|v| v.is_coordinate_variable_for(dim)) {
        return Ok(v);
    }
    if let Some(v) = nc.vars.iter().find(|v| {
        v.dimensions.len() == 1
            && v.dimensions[0].name == dim
            && (attr_str(v, "axis").as_deref() == Some(axis)
                || attr_str(v, "standard_name").is_some_and(|s| stds.contains(&s.as_str())))
    }) {
        return Ok(v);
    }
    Err(Error::input(
        format!("model.{key}"),
        format!("{}: no coordinate variable for dimension '{dim}' of '{}' (axis {axis}): set model.{key} = \"<variable name>\"; its variables are: {}", nc.label, u.name, nc.var_list()),
    ))
}

/// A CF time coordinate as UTC seconds since 1970 (s): its `units` parsed, only the Gregorian
/// calendars accepted.
pub(super) fn read_times(nc: &Nc, tvar: &NcVariable) -> Result<Vec<f64>> {
    let label = nc.label;
    let units = attr_str(tvar, "units").ok_or_else(|| {
        Error::input(
            "model.time",
            format!(
                "{label}: time variable '{}' has no 'units' attribute",
                tvar.name
            ),
        )
    })?;
    let (scale, epoch) = parse_cf_time_units(&units).map_err(|e| {
        Error::input(
            "model.time",
            format!("{label}: variable '{}': {e}", tvar.name),
        )
    })?;
    if let Some(cal) = attr_str(tvar, "calendar") {
        let c = cal.to_ascii_lowercase();
        if !["gregorian", "standard", "proleptic_gregorian", ""].contains(&c.as_str()) {
            return Err(Error::input(
                "model.time",
                format!("{label}: calendar '{cal}' is not supported (only the Gregorian calendar)"),
            ));
        }
    }
    Ok(nc
        .read_f64(tvar)?
        .iter()
        .map(|t| epoch + t * scale)
        .collect())
}

/// The depth coordinate in metres, positive down (km and cm converted; `positive = "up"`, or
/// all values <= 0 without a `positive` attribute, negated).
fn read_depths(nc: &Nc, zvar: &NcVariable) -> Result<Vec<f64>> {
    let mut depths = nc.read_f64(zvar)?;
    let zunits = attr_str(zvar, "units")
        .unwrap_or_default()
        .to_ascii_lowercase();
    let zscale = match zunits.as_str() {
        "km" | "kilometer" | "kilometers" | "kilometre" | "kilometres" => 1000.0,
        "cm" => 0.01,
        _ => 1.0,
    };
    let up = attr_str(zvar, "positive").is_some_and(|s| s.eq_ignore_ascii_case("up"))
        || (attr_str(zvar, "positive").is_none()
            && depths.iter().all(|&d| d <= 0.0)
            && depths.iter().any(|&d| d < 0.0));
    for d in depths.iter_mut() {
        *d *= if up { -zscale } else { zscale };
    }
    Ok(depths)
}

/// Metres per unit of a projected coordinate's `units`.
fn metres_per_unit(var: &NcVariable) -> f64 {
    match attr_str(var, "units")
        .unwrap_or_default()
        .to_ascii_lowercase()
        .as_str()
    {
        "km" | "kilometer" | "kilometers" | "kilometre" | "kilometres" => 1000.0,
        "100 km" | "100km" => 100_000.0,
        _ => 1.0,
    }
}

/// The horizontal grid of `u` (dimensions `dims` = (time, depth, y, x)): a regular lon/lat grid
/// if its x coordinate is a 1-D longitude, else a projected grid with 2-D lon/lat arrays.
fn read_horizontal(
    nc: &Nc,
    u: &NcVariable,
    names: &VariableNames,
    dims: &[String],
) -> Result<Horizontal> {
    let label = nc.label;
    let one_d = |n: &Option<String>| {
        n.clone()
            .filter(|n| nc.by_name(n).is_some_and(|v| v.dimensions.len() == 1))
    };
    let xname = names.x.clone().or_else(|| one_d(&names.lon));
    let yname = names.y.clone().or_else(|| one_d(&names.lat));
    let xvar = coordinate(
        nc,
        u,
        "x",
        &xname,
        &dims[3],
        "X",
        &["projection_x_coordinate", "longitude", "grid_longitude"],
    )?;
    let yvar = coordinate(
        nc,
        u,
        "y",
        &yname,
        &dims[2],
        "Y",
        &["projection_y_coordinate", "latitude", "grid_latitude"],
    )?;
    let is_lon = |v: &NcVariable| {
        attr_str(v, "standard_name").as_deref() == Some("longitude")
            || attr_str(v, "units").is_some_and(|u| u.to_ascii_lowercase().starts_with("degree"))
    };
    let xs = nc.read_f64(xvar)?;
    let ys = nc.read_f64(yvar)?;
    let size = |n: &str| {
        u.dimensions
            .iter()
            .find(|d| d.name == n)
            .map_or(0, |d| d.size as usize)
    };
    let (nx, ny) = (size(&dims[3]), size(&dims[2]));
    if xs.len() != nx || ys.len() != ny {
        return Err(Error::input("model.x", format!("{label}: coordinates '{}' ({}) and '{}' ({}) do not match the grid of '{}' ({nx} x {ny})", xvar.name, xs.len(), yvar.name, ys.len(), u.name)));
    }
    if is_lon(xvar) && xvar.dimensions.len() == 1 {
        return Ok(Horizontal::LonLat { lon: xs, lat: ys });
    }
    let (sx, sy) = (metres_per_unit(xvar), metres_per_unit(yvar));
    let lonv = find_2d_lonlat(nc, u, "lon", &names.lon, "longitude")?;
    let latv = find_2d_lonlat(nc, u, "lat", &names.lat, "latitude")?;
    Ok(Horizontal::Projected {
        x_m: xs.iter().map(|x| x * sx).collect(),
        y_m: ys.iter().map(|y| y * sy).collect(),
        lon: read_2d_yx(nc, lonv, dims, ny, nx)?,
        lat: read_2d_yx(nc, latv, dims, ny, nx)?,
    })
}

/// The 2-D longitude or latitude (`std`) of a projected grid: named by `model.<key>`, listed in
/// the `coordinates` attribute of `u`, or any 2-D variable with that standard name or units.
fn find_2d_lonlat<'n>(
    nc: &'n Nc,
    u: &NcVariable,
    key: &str,
    n: &Option<String>,
    std: &str,
) -> Result<&'n NcVariable> {
    if let Some(v) = nc.explicit(key, n)? {
        return Ok(v);
    }
    let coords_attr = attr_str(u, "coordinates").unwrap_or_default();
    let units = format!(
        "degrees_{}",
        if std == "longitude" { "east" } else { "north" }
    );
    let fits = |v: &&NcVariable| {
        v.dimensions.len() == 2
            && (attr_str(v, "standard_name").as_deref() == Some(std)
                || attr_str(v, "units").is_some_and(|u| u.to_ascii_lowercase() == units))
    };
    coords_attr
        .split_whitespace()
        .filter_map(|n| nc.by_name(n))
        .find(fits)
        .or_else(|| nc.vars.iter().find(fits))
        .ok_or_else(|| {
            Error::input(
                format!("model.{key}"),
                format!("{}: projected grid without a 2-D {std}(y, x) variable: set model.{key} = \"<variable name>\"", nc.label),
            )
        })
}

/// A 2-D variable on (y, x) row-major, transposed if the file stores it as (x, y).
fn read_2d_yx(
    nc: &Nc,
    var: &NcVariable,
    dims: &[String],
    ny: usize,
    nx: usize,
) -> Result<Vec<f64>> {
    let d: Vec<&str> = var.dimensions.iter().map(|d| d.name.as_str()).collect();
    let a = nc.read_f64(var)?;
    if d == [dims[2].as_str(), dims[3].as_str()] {
        Ok(a)
    } else if d == [dims[3].as_str(), dims[2].as_str()] {
        Ok((0..ny * nx).map(|k| a[(k % nx) * ny + k / nx]).collect())
    } else {
        Err(Error::input(
            "model.lon",
            format!(
                "{}: '{}' must have dimensions ({}, {})",
                nc.label, var.name, dims[2], dims[3]
            ),
        ))
    }
}

#[cfg(test)]
mod tests {
    use crate::currents::{CurrentField, GridKind, VariableNames};

    #[test]
    fn ocean_arctic20_reads() {
        let bytes = include_bytes!(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../assets/ocean/Arctic20_1to5Feb_2016.nc"
        ));
        let m =
            crate::currents::OceanModel::from_bytes(bytes, "Arctic20", &VariableNames::default())
                .unwrap();
        assert_eq!(m.grid_kind(), GridKind::Projected);
        assert_eq!(m.depth_levels().len(), 17);
        assert_eq!(m.time_span().0, 1_454_328_000.0);
        let p = m.lonlat_to_grid([10.637, 68.746]).unwrap();
        let f = m.deepest_valid_depth(p).unwrap();
        assert!(f >= 2000.0, "{f}");
        let w = m.velocity(p, 0.0, m.time_span().0).unwrap();
        assert!(w[0].abs() < 2.0 && w[1].abs() < 2.0);
    }
}
