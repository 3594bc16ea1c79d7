//! Test support: CF z-level files in NetCDF-3 written with the pure-Rust `netcdf3` writer, from
//! the shipped Arctic-20km file (its coordinates with their attributes, f32 velocities unpacked
//! by the reader) with an optional CF ensemble dimension, and a synthetic regular lon/lat file of
//! any size (for the read window).
#![allow(dead_code)]

#[path = "buffered.rs"]
mod buffered;

use netcdf3::{DataSet, Version};
use std::path::Path;

/// The shipped Arctic-20km file.
pub fn arctic_path() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../assets/ocean/Arctic20_1to5Feb_2016.nc")
        .canonicalize()
        .unwrap_or_else(|_| {
            Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/ocean/Arctic20_1to5Feb_2016.nc")
        })
}

/// Fill value of the written velocities.
pub const FILL: f32 = -9999.0;

/// Copies the string and floating-point attributes of `v` in `nc` onto `name` in `ds`.
fn copy_attrs(nc: &netcdf_reader::NcFile, v: &str, ds: &mut DataSet, name: &str) {
    use netcdf_reader::types::NcAttrValue;
    for a in &nc.variable(v).unwrap().attributes {
        match &a.value {
            NcAttrValue::Chars(s) => ds.add_var_attr_string(name, &a.name, s).unwrap(),
            NcAttrValue::Doubles(x) if a.name != "_FillValue" => {
                ds.add_var_attr_f64(name, &a.name, x.clone()).unwrap()
            }
            _ => {}
        }
    }
}

/// A packed variable's values (raw x scale_factor + add_offset; NaN at the _FillValue).
fn unpacked(nc: &netcdf_reader::NcFile, n: &str) -> Vec<f64> {
    let var = nc.variable(n).unwrap();
    let num = |a: &str| var.attribute(a).and_then(|a| a.value.as_f64());
    let (scale, offset, fill) = (
        num("scale_factor").unwrap_or(1.0),
        num("add_offset").unwrap_or(0.0),
        num("_FillValue"),
    );
    nc.read_variable_as_f64(n)
        .unwrap()
        .iter()
        .map(|&r| {
            if Some(r) == fill {
                f64::NAN
            } else {
                r * scale + offset
            }
        })
        .collect()
}

/// Writes Arctic-20km as a CF z-level NetCDF-3 file whose velocities are the file's times
/// `factors[r]`: with `dim = Some((name, leading))` one member r per factor along an ensemble
/// dimension `name` (before time if `leading`, else between time and depth) with a coordinate
/// variable of `standard_name = "realization"`; with `dim = None` a plain 4-D file (one factor).
pub fn write_arctic_members(dst: &Path, dim: Option<(&str, bool)>, factors: &[f64]) {
    let nc = netcdf_reader::NcFile::open(arctic_path()).unwrap();
    let read = |n: &str| -> Vec<f64> {
        nc.read_variable_as_f64(n)
            .unwrap()
            .iter()
            .copied()
            .collect()
    };
    let size = |n: &str| nc.dimension(n).unwrap().size as usize;
    let (nt, nz, ny, nx) = (size("time"), size("depth"), size("Y"), size("X"));
    let mut ds = DataSet::new();
    ds.add_fixed_dim("time", nt).unwrap();
    ds.add_fixed_dim("depth", nz).unwrap();
    ds.add_fixed_dim("Y", ny).unwrap();
    ds.add_fixed_dim("X", nx).unwrap();
    let coords: [(&str, &[&str]); 6] = [
        ("time", &["time"]),
        ("depth", &["depth"]),
        ("Y", &["Y"]),
        ("X", &["X"]),
        ("longitude", &["Y", "X"]),
        ("latitude", &["Y", "X"]),
    ];
    for (n, d) in coords {
        ds.add_var_f64(n, d).unwrap();
        copy_attrs(&nc, n, &mut ds, n);
    }
    let vdims: Vec<&str> = match dim {
        None => vec!["time", "depth", "Y", "X"],
        Some((d, true)) => vec![d, "time", "depth", "Y", "X"],
        Some((d, false)) => vec!["time", d, "depth", "Y", "X"],
    };
    if let Some((d, _)) = dim {
        ds.add_fixed_dim(d, factors.len()).unwrap();
        ds.add_var_i32(d, &[d]).unwrap();
        ds.add_var_attr_string(d, "standard_name", "realization")
            .unwrap();
    } else {
        assert_eq!(factors.len(), 1);
    }
    for (n, std) in [("u", "x_sea_water_velocity"), ("v", "y_sea_water_velocity")] {
        ds.add_var_f32(n, &vdims).unwrap();
        ds.add_var_attr_string(n, "standard_name", std).unwrap();
        ds.add_var_attr_string(n, "units", "m/s").unwrap();
        ds.add_var_attr_f32(n, "_FillValue", vec![FILL]).unwrap();
    }
    let mut w = buffered::buffered_nc_writer(dst);
    w.set_def(&ds, Version::Offset64Bit, 0).unwrap();
    for (n, _) in coords {
        w.write_var_f64(n, &read(n)).unwrap();
    }
    if let Some((d, _)) = dim {
        w.write_var_i32(d, &(0..factors.len() as i32).collect::<Vec<_>>())
            .unwrap();
    }
    let plane = nz * ny * nx;
    for n in ["u", "v"] {
        let a = unpacked(&nc, n);
        let scaled = |f: f64, chunk: &[f64]| -> Vec<f32> {
            chunk
                .iter()
                .map(|&x| if x.is_finite() { (x * f) as f32 } else { FILL })
                .collect()
        };
        let data: Vec<f32> = match dim {
            None | Some((_, true)) => factors.iter().flat_map(|&f| scaled(f, &a)).collect(),
            Some((_, false)) => (0..nt)
                .flat_map(|t| {
                    let rec = &a[t * plane..(t + 1) * plane];
                    factors.iter().flat_map(move |&f| scaled(f, rec))
                })
                .collect(),
        };
        w.write_var_f32(n, &data).unwrap();
    }
    w.close().unwrap();
}

/// A regular lon/lat CF file of `nx` x `ny` nodes over [lon0, lon1] x [lat0, lat1] (deg),
/// depths 0, 100, ..., hourly times from 2016-02-02T00:00Z, and the velocity
/// u = 0.1 + 0.001 lon + 0.002 lat - 1e-4 depth + 1e-7 s, v = -0.05 + 0.003 lon - 0.001 lat
/// (m/s; s since the first time): linear, so any window interpolates it exactly.
pub fn write_lonlat_linear(
    dst: &Path,
    (nx, ny, nz, nt): (usize, usize, usize, usize),
    [lon0, lon1, lat0, lat1]: [f64; 4],
) {
    let mut ds = DataSet::new();
    for (d, n) in [("time", nt), ("depth", nz), ("lat", ny), ("lon", nx)] {
        ds.add_fixed_dim(d, n).unwrap();
        ds.add_var_f64(d, &[d]).unwrap();
    }
    let attrs = [
        ("time", "units", "seconds since 2016-02-02 00:00:00"),
        ("time", "standard_name", "time"),
        ("depth", "units", "m"),
        ("depth", "positive", "down"),
        ("lat", "units", "degrees_north"),
        ("lat", "standard_name", "latitude"),
        ("lon", "units", "degrees_east"),
        ("lon", "standard_name", "longitude"),
    ];
    for (v, a, s) in attrs {
        ds.add_var_attr_string(v, a, s).unwrap();
    }
    let dims = ["time", "depth", "lat", "lon"];
    for (n, std) in [
        ("u", "eastward_sea_water_velocity"),
        ("v", "northward_sea_water_velocity"),
    ] {
        ds.add_var_f32(n, &dims).unwrap();
        ds.add_var_attr_string(n, "standard_name", std).unwrap();
        ds.add_var_attr_string(n, "units", "m s-1").unwrap();
    }
    let axis = |a: f64, b: f64, n: usize| -> Vec<f64> {
        (0..n)
            .map(|i| a + (b - a) * i as f64 / (n - 1) as f64)
            .collect()
    };
    let (lon, lat) = (axis(lon0, lon1, nx), axis(lat0, lat1, ny));
    let depth: Vec<f64> = (0..nz).map(|k| 100.0 * k as f64).collect();
    let time: Vec<f64> = (0..nt).map(|k| 3600.0 * k as f64).collect();
    let mut w = buffered::buffered_nc_writer(dst);
    w.set_def(&ds, Version::Offset64Bit, 0).unwrap();
    w.write_var_f64("time", &time).unwrap();
    w.write_var_f64("depth", &depth).unwrap();
    w.write_var_f64("lat", &lat).unwrap();
    w.write_var_f64("lon", &lon).unwrap();
    for n in ["u", "v"] {
        let mut data = Vec::with_capacity(nt * nz * ny * nx);
        for t in &time {
            for z in &depth {
                for la in &lat {
                    for lo in &lon {
                        data.push(linear_uv(*lo, *la, *z, *t)[(n == "v") as usize] as f32);
                    }
                }
            }
        }
        w.write_var_f32(n, &data).unwrap();
    }
    w.close().unwrap();
}

/// The velocity of [`write_lonlat_linear`] (m/s east, north) at lon, lat (deg), depth (m) and
/// `t` s after its first time.
pub fn linear_uv(lon: f64, lat: f64, depth: f64, t: f64) -> [f64; 2] {
    [
        0.1 + 0.001 * lon + 0.002 * lat - 1e-4 * depth + 1e-7 * t,
        -0.05 + 0.003 * lon - 0.001 * lat,
    ]
}
