//! Test support: a small-scale CF z-level currents file modelled on a NorKyst-800m case (a
//! regular lon/lat grid of about 800 m, hourly records, ten depth levels), written with the
//! pure-Rust `netcdf3` writer. The current turns with depth (east at the surface, north at
//! 50 m, west at 100 m), varies slowly in space and turns with a semidiurnal tide, at about
//! 0.08 m/s: a 2-hour drift of about 600 m. The north-east corner is land (fill values at every
//! depth); the sea floor rises towards it (fill values below it), from 200 m in the south-west.
#![allow(dead_code)]

use std::path::Path;

/// 2016-02-01T12:00:00Z (UTC s since 1970): the first record.
pub const EPOCH: f64 = 1_454_328_000.0;
/// Grid: longitudes and latitudes (deg) of the nodes.
pub const LON0: f64 = 5.0;
pub const LAT0: f64 = 60.0;
pub const DLON: f64 = 0.0144; // about 800 m at 60 N
pub const DLAT: f64 = 0.0072; // about 800 m
pub const NX: usize = 12;
pub const NY: usize = 12;
pub const DEPTHS: [f64; 10] = [0.0, 5.0, 10.0, 20.0, 30.0, 50.0, 75.0, 100.0, 150.0, 200.0];
/// Records, hourly from EPOCH.
pub const HOURS: usize = 5;
const FILL: f64 = -999.0;

/// Longitude (deg) of node column i, latitude of row j.
pub fn lon(i: usize) -> f64 {
    LON0 + i as f64 * DLON
}
pub fn lat(j: usize) -> f64 {
    LAT0 + j as f64 * DLAT
}

/// True on the land block (the 3 x 3 nodes of the north-east corner).
pub fn is_land(i: usize, j: usize) -> bool {
    i >= NX - 3 && j >= NY - 3
}

/// Sea-floor depth (m) at node (i, j): the deepest level with data; it rises towards the land.
pub fn floor_m(i: usize, j: usize) -> f64 {
    let k = (DEPTHS.len() - 1).saturating_sub((i + j) / 3);
    DEPTHS[k.max(4)] // at least 30 m of water
}

/// The current (east, north) in m/s at (lon, lat), depth z (m), t (s since EPOCH).
pub fn current(lon: f64, lat: f64, z: f64, t: f64) -> [f64; 2] {
    let tide = 0.35 * (2.0 * std::f64::consts::PI * t / (12.42 * 3600.0)).sin();
    let theta = std::f64::consts::PI * z / 100.0 + tide;
    let s = 0.08
        * (1.0 + 0.15 * ((lon - LON0) / (4.0 * DLON)).sin())
        * (1.0 + 0.1 * ((lat - LAT0) / (5.0 * DLAT)).cos());
    [s * theta.cos(), s * theta.sin()]
}

/// A variable: its name, dimensions and text attributes.
type Variable<'a> = (&'a str, &'a [&'a str], &'a [(&'a str, &'a str)]);

/// Writes the file to `path`.
pub fn write(path: &Path) {
    use netcdf3::{DataSet, FileWriter, Version};
    let nz = DEPTHS.len();
    let mut ds = DataSet::new();
    ds.add_fixed_dim("lon", NX).unwrap();
    ds.add_fixed_dim("lat", NY).unwrap();
    ds.add_fixed_dim("depth", nz).unwrap();
    ds.set_unlimited_dim("time", HOURS).unwrap();
    let attrs: [Variable; 6] = [
        (
            "lon",
            &["lon"],
            &[("standard_name", "longitude"), ("units", "degrees_east")],
        ),
        (
            "lat",
            &["lat"],
            &[("standard_name", "latitude"), ("units", "degrees_north")],
        ),
        (
            "depth",
            &["depth"],
            &[("units", "m"), ("positive", "down"), ("axis", "Z")],
        ),
        (
            "time",
            &["time"],
            &[("units", "hours since 2016-02-01 12:00:00"), ("axis", "T")],
        ),
        (
            "u",
            &["time", "depth", "lat", "lon"],
            &[
                ("standard_name", "eastward_sea_water_velocity"),
                ("units", "m s-1"),
            ],
        ),
        (
            "v",
            &["time", "depth", "lat", "lon"],
            &[
                ("standard_name", "northward_sea_water_velocity"),
                ("units", "m s-1"),
            ],
        ),
    ];
    for (name, dims, atts) in attrs {
        ds.add_var_f64(name, dims).unwrap();
        for (k, v) in atts {
            ds.add_var_attr_string(name, k, v).unwrap();
        }
        if name == "u" || name == "v" {
            ds.add_var_attr_f64(name, "_FillValue", vec![FILL]).unwrap();
        }
    }
    let (mut u, mut v) = (vec![], vec![]);
    for h in 0..HOURS {
        for &z in &DEPTHS {
            for j in 0..NY {
                for i in 0..NX {
                    let wet = !is_land(i, j) && z <= floor_m(i, j);
                    let w = current(lon(i), lat(j), z, h as f64 * 3600.0);
                    u.push(if wet { w[0] } else { FILL });
                    v.push(if wet { w[1] } else { FILL });
                }
            }
        }
    }
    // Through a buffer: netcdf3's create_new writes each value with its own system call.
    let file = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    let mut w = FileWriter::open_seek_write(&path.to_string_lossy(), Box::new(file)).unwrap();
    w.set_def(&ds, Version::Classic, 0).unwrap();
    w.write_var_f64("lon", &(0..NX).map(lon).collect::<Vec<_>>())
        .unwrap();
    w.write_var_f64("lat", &(0..NY).map(lat).collect::<Vec<_>>())
        .unwrap();
    w.write_var_f64("depth", &DEPTHS).unwrap();
    w.write_var_f64("time", &(0..HOURS).map(|h| h as f64).collect::<Vec<_>>())
        .unwrap();
    w.write_var_f64("u", &u).unwrap();
    w.write_var_f64("v", &v).unwrap();
    w.close().unwrap();
}
