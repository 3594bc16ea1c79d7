//! Test support: ROMS files in NetCDF-3, written from the shipped NetCDF-4 crop with the pure-Rust
//! `netcdf3` writer (record dimension ocean_time, raw packed values, attributes with their types),
//! with records chosen, times shifted, variables left out or edited: per-day files, gaps,
//! overlaps, other grids, files without angle or s-level terms.
#![allow(dead_code)]

#[path = "buffered.rs"]
mod buffered;

use std::path::Path;

/// What to change while copying.
#[derive(Default)]
pub struct Edit<'a> {
    /// Variables left out.
    pub drop: &'a [&'a str],
    /// Only these variables (and the dimensions they use), if not empty.
    pub keep_only: &'a [&'a str],
    /// Added to every value of a variable (raw, packed units): (name, offset).
    pub shift: &'a [(&'a str, f64)],
}

/// Writes the records `recs` of every variable of the NetCDF-4 crop into a NetCDF-3 file
/// (ocean_time the record dimension), raw values and attributes with their types.
pub fn write_nc3(src: &Path, recs: std::ops::Range<usize>, dst: &Path, time_shift_s: f64) {
    write_nc3_with(src, recs, dst, time_shift_s, &Edit::default())
}

/// As [`write_nc3`], with the changes of `edit`.
pub fn write_nc3_with(
    src: &Path,
    recs: std::ops::Range<usize>,
    dst: &Path,
    time_shift_s: f64,
    edit: &Edit,
) {
    use netcdf3::{DataSet, Version};
    use netcdf_reader::types::{NcAttrValue, NcType};
    let nc = netcdf_reader::NcFile::open(src).unwrap();
    let vars: Vec<_> = nc
        .variables()
        .unwrap()
        .iter()
        .filter(|v| !edit.drop.contains(&v.name.as_str()))
        .filter(|v| edit.keep_only.is_empty() || edit.keep_only.contains(&v.name.as_str()))
        .cloned()
        .collect();
    let used: Vec<String> = vars
        .iter()
        .flat_map(|v| v.dimensions.iter().map(|d| d.name.clone()))
        .collect();
    let mut ds = DataSet::new();
    for d in nc.dimensions().unwrap() {
        if !used.contains(&d.name) {
            continue;
        }
        if d.name == "ocean_time" {
            ds.set_unlimited_dim(&d.name, recs.len()).unwrap();
        } else {
            ds.add_fixed_dim(&d.name, d.size as usize).unwrap();
        }
    }
    let mut data = Vec::new();
    for v in &vars {
        let dims: Vec<String> = v.dimensions.iter().map(|d| d.name.clone()).collect();
        let t = match v.dtype {
            NcType::Short => netcdf3::DataType::I16,
            NcType::Int => netcdf3::DataType::I32,
            NcType::Float => netcdf3::DataType::F32,
            NcType::Double => netcdf3::DataType::F64,
            ref o => panic!("type {o:?} of {}", v.name),
        };
        ds.add_var(&v.name, &dims, t.clone()).unwrap();
        for a in &v.attributes {
            let n = a.name.as_str();
            match &a.value {
                NcAttrValue::Chars(s) => ds.add_var_attr_string(&v.name, n, s).unwrap(),
                NcAttrValue::Shorts(x) => ds.add_var_attr_i16(&v.name, n, x.clone()).unwrap(),
                NcAttrValue::Ints(x) => ds.add_var_attr_i32(&v.name, n, x.clone()).unwrap(),
                NcAttrValue::Floats(x) => ds.add_var_attr_f32(&v.name, n, x.clone()).unwrap(),
                NcAttrValue::Doubles(x) => ds.add_var_attr_f64(&v.name, n, x.clone()).unwrap(),
                o => panic!("attribute {n} {o:?}"),
            }
        }
        let mut all: Vec<f64> = nc
            .read_variable_as_f64(&v.name)
            .unwrap()
            .iter()
            .copied()
            .collect();
        if dims.first().map(String::as_str) == Some("ocean_time") {
            let per = all.len() / v.dimensions[0].size as usize;
            all = all[recs.start * per..recs.end * per].to_vec();
            if v.name == "ocean_time" {
                all.iter_mut().for_each(|t| *t += time_shift_s);
            }
        }
        for (n, off) in edit.shift {
            if *n == v.name {
                all.iter_mut().for_each(|x| *x += off);
            }
        }
        data.push((v.name.clone(), t, all));
    }
    let mut w = buffered::buffered_nc_writer(dst);
    w.set_def(&ds, Version::Offset64Bit, 0).unwrap();
    for (n, t, a) in &data {
        match t {
            netcdf3::DataType::I16 => {
                w.write_var_i16(n, &a.iter().map(|&x| x as i16).collect::<Vec<_>>())
            }
            netcdf3::DataType::I32 => {
                w.write_var_i32(n, &a.iter().map(|&x| x as i32).collect::<Vec<_>>())
            }
            netcdf3::DataType::F32 => {
                w.write_var_f32(n, &a.iter().map(|&x| x as f32).collect::<Vec<_>>())
            }
            _ => w.write_var_f64(n, a),
        }
        .unwrap();
    }
    w.close().unwrap();
}
