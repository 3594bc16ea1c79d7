//! One NetCDF file as the readers see it: opened from bytes (NetCDF-3 or NetCDF-4, through the
//! pure-Rust `netcdf-reader`), checked for truncation, its variables looked up by name, by an
//! explicit problem-file key or by attribute, and read as f64.

use pwc_core::error::{Error, Result};

use netcdf_reader::{NcFile, NcVariable};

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
    pub fn open(bytes: &[u8], label: &'a str) -> Result<Self> {
        let io = |m: String| Error::Io {
            path: label.to_string(),
            message: m,
        };
        let nc = NcFile::from_bytes(bytes)
            .map_err(|e| io(format!("not a readable NetCDF file: {e}")))?;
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
            if need > bytes.len() as u64 + 3 {
                return Err(io(format!(
                    "truncated NetCDF file: its header declares {need} bytes of data, the file has {} bytes",
                    bytes.len()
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

    /// All values of `var` as f64, unpacked and masked (NaN where missing).
    pub fn read_f64(&self, var: &NcVariable) -> Result<Vec<f64>> {
        let a = self
            .nc
            .read_variable_unpacked_masked(&var.name)
            .map_err(|e| self.io(format!("cannot read variable '{}': {e}", var.name)))?;
        Ok(a.iter().copied().collect())
    }
}
