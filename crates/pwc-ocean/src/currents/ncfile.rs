//! One NetCDF file as the readers see it: opened from bytes (NetCDF-3 or NetCDF-4, through the
//! pure-Rust `netcdf-reader`), checked for truncation, its variables looked up by name, by an
//! explicit problem-file key or by attribute, and read as f64.

use pwc_core::error::{Error, Result};

use super::packing::Packing;
use netcdf_reader::{NcFile, NcSliceInfo, NcSliceInfoElem, NcVariable};

/// An open NetCDF file with its variable list and the label that names it in messages.
pub(super) struct Nc<'a> {
    pub nc: NcFile,
    pub vars: Vec<NcVariable>,
    pub label: &'a str,
}

/// A string attribute, trimmed (and without the trailing NULs some writers leave).
pub(super) fn attr_str(var: &NcVariable, name: &str) -> Option<String> {
    var.attribute(name)
        .and_then(|a| a.value.as_string())
        .map(|s| s.trim().trim_end_matches('\0').to_string())
}

impl<'a> Nc<'a> {
    /// Opens the bytes of a NetCDF file; a classic file shorter than its header declares is
    /// refused as truncated, even if the variables read here happen to be intact (the last
    /// variable's padding, < 4 bytes, may be absent).
    pub fn from_bytes(bytes: &[u8], label: &'a str) -> Result<Self> {
        let nc = NcFile::from_bytes(bytes).map_err(|e| Error::Io {
            path: label.to_string(),
            message: format!("not a readable NetCDF file: {e}"),
        })?;
        Self::checked(nc, bytes.len() as u64, label)
    }

    /// Opens a NetCDF file on disk without reading it into memory (classic files are mapped,
    /// NetCDF-4 files read by range): only the variables, records and chunks asked for are
    /// read. Checked as [`Nc::from_bytes`].
    pub fn from_path(path: &std::path::Path, label: &'a str) -> Result<Self> {
        let io = |m: String| Error::Io {
            path: label.to_string(),
            message: m,
        };
        let len = std::fs::metadata(path)
            .map_err(|e| io(format!("cannot read the currents file: {e}")))?
            .len();
        let nc = NcFile::open(path).map_err(|e| io(format!("not a readable NetCDF file: {e}")))?;
        Self::checked(nc, len, label)
    }

    fn checked(nc: NcFile, file_len: u64, label: &'a str) -> Result<Self> {
        let io = |m: String| Error::Io {
            path: label.to_string(),
            message: m,
        };
        let vars: Vec<NcVariable> = nc
            .variables()
            .map_err(|e| io(format!("cannot list the variables: {e}")))?
            .to_vec();
        if nc.as_classic().is_some() {
            let need = vars
                .iter()
                .filter(|v| !v.is_record_var)
                .map(|v| v.data_offset.saturating_add(v._data_size))
                .max()
                .unwrap_or(0);
            // Record variables: interleaved, one slab each per record.
            let recs: Vec<&NcVariable> = vars.iter().filter(|v| v.is_record_var).collect();
            let stride: u64 = recs.iter().map(|v| v.record_size).sum();
            let need_rec = recs
                .iter()
                .map(|v| {
                    let n = v.dimensions.first().map_or(0, |d| d.size);
                    v.data_offset
                        .saturating_add(n.saturating_sub(1).saturating_mul(stride))
                        .saturating_add(v.record_size)
                })
                .max()
                .unwrap_or(0);
            let need = need.max(need_rec);
            if need > file_len + 3 {
                return Err(io(format!(
                    "truncated NetCDF file: its header declares {need} bytes of data, the file has {file_len} bytes"
                )));
            }
        }
        Ok(Nc { nc, vars, label })
    }

    /// An I/O error naming the file.
    pub fn io(&self, message: String) -> Error {
        Error::Io {
            path: self.label.to_string(),
            message,
        }
    }

    /// The variable names, comma separated (for messages).
    pub fn var_list(&self) -> String {
        self.vars
            .iter()
            .map(|v| v.name.clone())
            .collect::<Vec<_>>()
            .join(", ")
    }

    /// The variable called `n`.
    pub fn by_name(&self, n: &str) -> Option<&NcVariable> {
        self.vars.iter().find(|v| v.name == n)
    }

    /// The variable named by problem-file key `model.<key>` (None if the key is not set); an
    /// error naming the key if the file has no such variable.
    pub fn explicit(&self, key: &str, n: &Option<String>) -> Result<Option<&NcVariable>> {
        match n {
            None => Ok(None),
            Some(n) => self.by_name(n).map(Some).ok_or_else(|| {
                Error::input(
                    format!("model.{key}"),
                    format!(
                        "variable '{n}' is not in {}; its variables are: {}",
                        self.label,
                        self.var_list()
                    ),
                )
            }),
        }
    }

    /// All values of `var` as f64, unpacked and masked by the CF rules of [`Packing`] (NaN
    /// where missing), row-major.
    pub fn read_f64(&self, var: &NcVariable) -> Result<Vec<f64>> {
        let a = self
            .nc
            .read_variable_as_f64(&var.name)
            .map_err(|e| self.io(format!("cannot read variable '{}': {e}", var.name)))?;
        let p = Packing::of(var);
        Ok(a.iter().map(|&r| p.value(r)).collect())
    }

    /// The hyperslab `ranges` (start..end per dimension) of `var`, unpacked and masked as
    /// [`Nc::read_f64`], row-major. Only the chunks (NetCDF-4) or records (NetCDF-3) it touches
    /// are read.
    pub fn read_slice_f64(
        &self,
        var: &NcVariable,
        ranges: &[std::ops::Range<usize>],
    ) -> Result<Vec<f64>> {
        let sel = NcSliceInfo {
            selections: ranges
                .iter()
                .map(|r| NcSliceInfoElem::Slice {
                    start: r.start as u64,
                    end: r.end as u64,
                    step: 1,
                })
                .collect(),
        };
        let a = self
            .nc
            .read_variable_slice_as_f64(&var.name, &sel)
            .map_err(|e| self.io(format!("cannot read variable '{}': {e}", var.name)))?;
        let p = Packing::of(var);
        Ok(a.iter().map(|&r| p.value(r)).collect())
    }
}
