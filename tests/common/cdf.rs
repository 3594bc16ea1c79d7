//! A minimal NetCDF-3 classic (CDF-1) writer for test files, and the linear lon/lat test field
//! written with it (tests/float.rs and tests/planner.rs).

// ---------------------------------------------------------------------------------------------
// A minimal NetCDF-3 classic (CDF-1) writer for test files.

pub enum Att {
    Text(&'static str),
    F64(f64),
}
pub enum Data {
    F64(Vec<f64>),
    I16(Vec<i16>),
}
pub struct Var {
    pub name: &'static str,
    pub dims: Vec<usize>,
    pub atts: Vec<(&'static str, Att)>,
    pub data: Data,
}

pub fn put_u32(b: &mut Vec<u8>, v: u32) {
    b.extend_from_slice(&v.to_be_bytes());
}
pub fn put_name(b: &mut Vec<u8>, s: &str) {
    put_u32(b, s.len() as u32);
    b.extend_from_slice(s.as_bytes());
    while !b.len().is_multiple_of(4) {
        b.push(0);
    }
}
pub fn pad(b: &mut Vec<u8>) {
    while !b.len().is_multiple_of(4) {
        b.push(0);
    }
}

pub fn write_cdf(dims: &[(&str, usize)], vars: &[Var]) -> Vec<u8> {
    let header = |offsets: &[u32]| {
        let mut b = b"CDF\x01".to_vec();
        put_u32(&mut b, 0);
        put_u32(&mut b, 0x0A);
        put_u32(&mut b, dims.len() as u32);
        for (n, l) in dims {
            put_name(&mut b, n);
            put_u32(&mut b, *l as u32);
        }
        put_u32(&mut b, 0);
        put_u32(&mut b, 0);
        put_u32(&mut b, 0x0B);
        put_u32(&mut b, vars.len() as u32);
        for (k, v) in vars.iter().enumerate() {
            put_name(&mut b, v.name);
            put_u32(&mut b, v.dims.len() as u32);
            for d in &v.dims {
                put_u32(&mut b, *d as u32);
            }
            if v.atts.is_empty() {
                put_u32(&mut b, 0);
                put_u32(&mut b, 0);
            } else {
                put_u32(&mut b, 0x0C);
                put_u32(&mut b, v.atts.len() as u32);
                for (n, a) in &v.atts {
                    put_name(&mut b, n);
                    match a {
                        Att::Text(s) => {
                            put_u32(&mut b, 2);
                            put_u32(&mut b, s.len() as u32);
                            b.extend_from_slice(s.as_bytes());
                            pad(&mut b);
                        }
                        Att::F64(x) => {
                            // Written with the variable's type where it matters (_FillValue).
                            if matches!(v.data, Data::I16(_)) && *n == "_FillValue" {
                                put_u32(&mut b, 3);
                                put_u32(&mut b, 1);
                                b.extend_from_slice(&(*x as i16).to_be_bytes());
                                pad(&mut b);
                            } else {
                                put_u32(&mut b, 6);
                                put_u32(&mut b, 1);
                                b.extend_from_slice(&x.to_be_bytes());
                            }
                        }
                    }
                }
            }
            let (ty, size) = match &v.data {
                Data::F64(d) => (6, d.len() * 8),
                Data::I16(d) => (3, (d.len() * 2).div_ceil(4) * 4),
            };
            put_u32(&mut b, ty);
            put_u32(&mut b, size as u32);
            put_u32(&mut b, offsets[k]);
        }
        b
    };
    let hlen = header(&vec![0; vars.len()]).len();
    let mut offsets = vec![];
    let mut off = hlen;
    for v in vars {
        offsets.push(off as u32);
        off += match &v.data {
            Data::F64(d) => d.len() * 8,
            Data::I16(d) => (d.len() * 2).div_ceil(4) * 4,
        };
    }
    let mut b = header(&offsets);
    for v in vars {
        match &v.data {
            Data::F64(d) => d.iter().for_each(|x| b.extend_from_slice(&x.to_be_bytes())),
            Data::I16(d) => {
                d.iter().for_each(|x| b.extend_from_slice(&x.to_be_bytes()));
                pad(&mut b);
            }
        }
    }
    b
}

// Linear test field on a regular lon/lat grid (latitudes written decreasing, as many files do).
pub const LONS: [f64; 3] = [10.0, 10.5, 11.0];
pub const LATS: [f64; 4] = [69.5, 69.0, 68.5, 68.0];
pub const DEPTHS: [f64; 3] = [0.0, 10.0, 100.0];
pub const HOURS: [f64; 3] = [0.0, 6.0, 24.0];
pub const EPOCH: f64 = 1_454_328_000.0; // 2016-02-01T12:00:00Z

pub fn lin_u(lon: f64, lat: f64, z: f64, t: f64) -> f64 {
    0.1 + 0.02 * (lon - 10.0) - 0.03 * (lat - 68.0) + 0.001 * z + 2e-6 * (t - EPOCH)
}
pub fn lin_v(lon: f64, lat: f64, z: f64, t: f64) -> f64 {
    -0.05 + 0.01 * (lon - 10.0) + 0.04 * (lat - 68.0) - 0.0005 * z - 1e-6 * (t - EPOCH)
}

/// A lon/lat file with linear u (double) and v (int16, scale 1e-4); `fill` puts _FillValue at
/// lon 11, lat 69.5, depth 100 m, every time; `with_u` false drops u.
pub fn linear_file(fill: bool, with_u: bool) -> Vec<u8> {
    linear_file_named(fill, with_u, true)
}

/// As [`linear_file`]; with `cf` false the velocities are named `cur_east`, `cur_north` and carry no
/// standard names, so a problem file must name them.
pub fn linear_file_named(fill: bool, with_u: bool, cf: bool) -> Vec<u8> {
    let (nt, nz, ny, nx) = (3, 3, 4, 3);
    let mut u = vec![];
    let mut v = vec![];
    for h in HOURS {
        for z in DEPTHS {
            for lat in LATS {
                for lon in LONS {
                    let t = EPOCH + h * 3600.0;
                    let hole = fill && lon == 11.0 && lat == 69.5 && z == 100.0;
                    u.push(if hole { -999.0 } else { lin_u(lon, lat, z, t) });
                    v.push(if hole {
                        -32767
                    } else {
                        (lin_v(lon, lat, z, t) / 1e-4).round() as i16
                    });
                }
            }
        }
    }
    assert_eq!(u.len(), nt * nz * ny * nx);
    let mut vars = vec![
        Var {
            name: "lon",
            dims: vec![0],
            atts: vec![
                ("standard_name", Att::Text("longitude")),
                ("units", Att::Text("degrees_east")),
            ],
            data: Data::F64(LONS.to_vec()),
        },
        Var {
            name: "lat",
            dims: vec![1],
            atts: vec![
                ("standard_name", Att::Text("latitude")),
                ("units", Att::Text("degrees_north")),
            ],
            data: Data::F64(LATS.to_vec()),
        },
        Var {
            name: "depth",
            dims: vec![2],
            atts: vec![
                ("units", Att::Text("m")),
                ("positive", Att::Text("down")),
                ("axis", Att::Text("Z")),
            ],
            data: Data::F64(DEPTHS.to_vec()),
        },
        Var {
            name: "time",
            dims: vec![3],
            atts: vec![
                ("units", Att::Text("hours since 2016-02-01 12:00:00")),
                ("axis", Att::Text("T")),
            ],
            data: Data::F64(HOURS.to_vec()),
        },
    ];
    if with_u {
        vars.push(Var {
            name: if cf { "uo" } else { "cur_east" },
            dims: vec![3, 2, 1, 0],
            atts: if cf {
                vec![
                    ("standard_name", Att::Text("eastward_sea_water_velocity")),
                    ("_FillValue", Att::F64(-999.0)),
                ]
            } else {
                vec![("_FillValue", Att::F64(-999.0))]
            },
            data: Data::F64(u),
        });
    }
    vars.push(Var {
        name: if cf { "vo" } else { "cur_north" },
        dims: vec![3, 2, 1, 0],
        atts: if cf {
            vec![
                ("standard_name", Att::Text("northward_sea_water_velocity")),
                ("_FillValue", Att::F64(-32767.0)),
                ("scale_factor", Att::F64(1e-4)),
            ]
        } else {
            vec![
                ("_FillValue", Att::F64(-32767.0)),
                ("scale_factor", Att::F64(1e-4)),
            ]
        },
        data: Data::I16(v),
    });
    write_cdf(
        &[("lon", nx), ("lat", ny), ("depth", nz), ("time", nt)],
        &vars,
    )
}
