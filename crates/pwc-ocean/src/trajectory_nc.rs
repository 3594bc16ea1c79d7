//! Trajectories as a NetCDF-3 file (`trajectory.nc` beside `trajectory.csv`): a CF
//! discrete-sampling-geometry file (CF conventions chapter 9, `featureType = "trajectory"`,
//! the incomplete multidimensional array representation): dimensions `trajectory` x `obs`,
//! a `trajectory(trajectory, name_strlen)` name with `cf_role = "trajectory_id"`, `time(trajectory,
//! obs)` and one variable (trajectory, obs) per quantity, padded with the `_FillValue` -9999.
//!
//! For a float the quantities are `lon`, `lat` (deg) and `depth` (m, positive down) and time is
//! CF time "seconds since 1970-01-01 00:00:00" (UTC); for other models the states and controls
//! in their own units, time in seconds from the problem's t = 0. Written with the pure-Rust
//! `netcdf3` crate into memory, so the caller writes the bytes atomically.

use netcdf3::{DataSet, FileWriter, Version};
use pwc_core::error::{Error, Result};
use std::cell::RefCell;
use std::io::{Cursor, Seek, SeekFrom, Write};
use std::rc::Rc;

/// Value written where a shorter trajectory has no observation.
pub const FILL: f64 = -9999.0;

/// One quantity of the file: name, units and, if any, its CF standard name.
#[derive(Debug, Clone, PartialEq)]
pub struct Quantity {
    pub name: String,
    pub units: String,
    pub standard_name: Option<String>,
}

/// One trajectory: its name, its times (s) and one series per quantity.
#[derive(Debug, Clone, PartialEq)]
pub struct Track {
    pub name: String,
    pub times_s: Vec<f64>,
    /// `values[q][k]`: quantity q at `times_s[k]`.
    pub values: Vec<Vec<f64>>,
}

/// The content of a trajectory file.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectories {
    /// UTC of t = 0 (s since 1970) for CF time, or None for seconds from t = 0.
    pub epoch_unix_s: Option<f64>,
    pub quantities: Vec<Quantity>,
    pub tracks: Vec<Track>,
    /// The global `title` / `source` attributes.
    pub title: String,
}

/// A `Write + Seek` buffer the writer can own while the caller keeps a handle on the bytes.
#[derive(Clone, Default)]
struct Shared(Rc<RefCell<Cursor<Vec<u8>>>>);

impl Write for Shared {
    fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
        self.0.borrow_mut().write(b)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

impl Seek for Shared {
    fn seek(&mut self, p: SeekFrom) -> std::io::Result<u64> {
        self.0.borrow_mut().seek(p)
    }
}

fn err(e: impl std::fmt::Debug) -> Error {
    Error::Io {
        path: "trajectory.nc".into(),
        message: format!("cannot write the NetCDF trajectory file: {e:?}"),
    }
}

impl Trajectories {
    /// Checks the shapes: one series per quantity, one value per time.
    fn check(&self) -> Result<()> {
        for t in &self.tracks {
            if t.values.len() != self.quantities.len()
                || t.values.iter().any(|v| v.len() != t.times_s.len())
            {
                return Err(err(format!(
                    "trajectory '{}' needs {} series of {} values",
                    t.name,
                    self.quantities.len(),
                    t.times_s.len()
                )));
            }
        }
        if self.tracks.is_empty() {
            return Err(err("no trajectory"));
        }
        Ok(())
    }

    /// The NetCDF-3 (classic) file's bytes.
    pub fn to_bytes(&self) -> Result<Vec<u8>> {
        self.check()?;
        let n_obs = self
            .tracks
            .iter()
            .map(|t| t.times_s.len())
            .max()
            .unwrap_or(0)
            .max(1);
        let strlen = self
            .tracks
            .iter()
            .map(|t| t.name.len())
            .max()
            .unwrap_or(1)
            .max(1);
        let n_tr = self.tracks.len();
        let mut ds = DataSet::new();
        ds.add_fixed_dim("trajectory", n_tr).map_err(err)?;
        ds.add_fixed_dim("obs", n_obs).map_err(err)?;
        ds.add_fixed_dim("name_strlen", strlen).map_err(err)?;
        ds.add_global_attr_string("Conventions", "CF-1.8")
            .map_err(err)?;
        ds.add_global_attr_string("featureType", "trajectory")
            .map_err(err)?;
        ds.add_global_attr_string("title", &self.title)
            .map_err(err)?;
        ds.add_var_u8("trajectory", &["trajectory", "name_strlen"])
            .map_err(err)?;
        ds.add_var_attr_string("trajectory", "cf_role", "trajectory_id")
            .map_err(err)?;
        ds.add_var_attr_string("trajectory", "long_name", "trajectory name")
            .map_err(err)?;
        let dims = ["trajectory", "obs"];
        ds.add_var_f64("time", &dims).map_err(err)?;
        match self.epoch_unix_s {
            Some(_) => {
                ds.add_var_attr_string("time", "units", "seconds since 1970-01-01 00:00:00")
                    .map_err(err)?;
                ds.add_var_attr_string("time", "calendar", "standard")
                    .map_err(err)?;
                ds.add_var_attr_string("time", "standard_name", "time")
                    .map_err(err)?;
            }
            None => {
                ds.add_var_attr_string("time", "units", "s").map_err(err)?;
                ds.add_var_attr_string("time", "long_name", "time from the problem's t = 0")
                    .map_err(err)?;
            }
        }
        ds.add_var_attr_string("time", "axis", "T").map_err(err)?;
        ds.add_var_attr_f64("time", "_FillValue", vec![FILL])
            .map_err(err)?;
        let coords = self
            .quantities
            .iter()
            .filter(|q| q.standard_name.is_some())
            .map(|q| q.name.clone())
            .chain(["time".to_string()])
            .collect::<Vec<_>>()
            .join(" ");
        for q in &self.quantities {
            ds.add_var_f64(&q.name, &dims).map_err(err)?;
            ds.add_var_attr_string(&q.name, "units", &q.units)
                .map_err(err)?;
            ds.add_var_attr_f64(&q.name, "_FillValue", vec![FILL])
                .map_err(err)?;
            match &q.standard_name {
                Some(s) => {
                    ds.add_var_attr_string(&q.name, "standard_name", s)
                        .map_err(err)?;
                    if s == "depth" {
                        ds.add_var_attr_string(&q.name, "positive", "down")
                            .map_err(err)?;
                        ds.add_var_attr_string(&q.name, "axis", "Z").map_err(err)?;
                    }
                }
                None => {
                    ds.add_var_attr_string(&q.name, "coordinates", &coords)
                        .map_err(err)?;
                }
            }
        }
        let pad = |v: &[f64]| {
            let mut a = v.to_vec();
            a.resize(n_obs, FILL);
            a
        };
        let names: Vec<u8> = self
            .tracks
            .iter()
            .flat_map(|t| {
                let mut b = t.name.as_bytes().to_vec();
                b.resize(strlen, 0);
                b
            })
            .collect();
        let epoch = self.epoch_unix_s.unwrap_or(0.0);
        let time: Vec<f64> = self
            .tracks
            .iter()
            .flat_map(|t| pad(&t.times_s.iter().map(|s| s + epoch).collect::<Vec<_>>()))
            .collect();
        let buf = Shared::default();
        {
            let mut w =
                FileWriter::open_seek_write("trajectory.nc", Box::new(buf.clone())).map_err(err)?;
            w.set_def(&ds, Version::Classic, 0).map_err(err)?;
            w.write_var_u8("trajectory", &names).map_err(err)?;
            w.write_var_f64("time", &time).map_err(err)?;
            for (k, q) in self.quantities.iter().enumerate() {
                let data: Vec<f64> = self.tracks.iter().flat_map(|t| pad(&t.values[k])).collect();
                w.write_var_f64(&q.name, &data).map_err(err)?;
            }
            w.close().map_err(err)?;
        }
        let bytes = buf.0.borrow().get_ref().clone();
        Ok(bytes)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn trajectory_nc_reads_back() {
        let q = |n: &str, u: &str, s: Option<&str>| Quantity {
            name: n.into(),
            units: u.into(),
            standard_name: s.map(String::from),
        };
        let f = Trajectories {
            epoch_unix_s: Some(1_454_414_400.0),
            quantities: vec![
                q("lon", "degrees_east", Some("longitude")),
                q("lat", "degrees_north", Some("latitude")),
                q("depth", "m", Some("depth")),
            ],
            tracks: vec![
                Track {
                    name: "pwc".into(),
                    times_s: vec![0.0, 3600.0, 7200.0],
                    values: vec![
                        vec![10.0, 10.1, 10.2],
                        vec![68.0, 68.1, 68.2],
                        vec![0.0, 50.0, 50.0],
                    ],
                },
                Track {
                    name: "reference".into(),
                    times_s: vec![0.0, 3600.0],
                    values: vec![vec![10.0, 10.05], vec![68.0, 68.05], vec![0.0, 10.0]],
                },
            ],
            title: "test".into(),
        };
        let bytes = f.to_bytes().unwrap();
        let nc = netcdf_reader::NcFile::from_bytes(&bytes).unwrap();
        let attr = |v: &str, a: &str| {
            nc.variable(v)
                .unwrap()
                .attribute(a)
                .unwrap()
                .value
                .as_string()
                .unwrap()
        };
        assert_eq!(
            nc.global_attribute("featureType")
                .unwrap()
                .value
                .as_string()
                .unwrap(),
            "trajectory"
        );
        assert_eq!(attr("trajectory", "cf_role"), "trajectory_id");
        assert_eq!(attr("time", "units"), "seconds since 1970-01-01 00:00:00");
        assert_eq!(attr("depth", "positive"), "down");
        let lat: Vec<f64> = nc
            .read_variable_as_f64("lat")
            .unwrap()
            .iter()
            .copied()
            .collect();
        assert_eq!(lat, vec![68.0, 68.1, 68.2, 68.0, 68.05, FILL]);
        let t: Vec<f64> = nc
            .read_variable_as_f64("time")
            .unwrap()
            .iter()
            .copied()
            .collect();
        assert_eq!(t[1], 1_454_418_000.0);
        assert_eq!(t[5], FILL);
        let names = nc.read_variable_as_strings("trajectory").unwrap();
        assert_eq!(names, vec!["pwc".to_string(), "reference".to_string()]);
    }
}
