//! The data shipped inside the binary: MET Norway's Arctic-20km currents and a crop of its
//! Nordic-4km ROMS output (credit: Norwegian Meteorological Institute, CC BY 4.0 / NLOD; see
//! `assets/ocean/README.md`), so the demos and a float problem without `model.currents` need no
//! file at run time.

use crate::ocean::{OceanModel, VariableNames};
use crate::planner::{build, FloatReference, FloatScenario};
use crate::Result;
use pwc_ocean::float::Float;

/// The shipped MET Norway Arctic-20km file, 1-5 February 2016.
pub static ARCTIC20_BYTES: &[u8] = include_bytes!("../assets/ocean/Arctic20_1to5Feb_2016.nc");
/// Name of the shipped file, as error messages and reports show it.
pub const ARCTIC20_NAME: &str = "assets/ocean/Arctic20_1to5Feb_2016.nc";

/// The shipped crop of MET Norway's Nordic-4km ROMS native output, 2-4 February 2016.
pub static NORDIC4KM_BYTES: &[u8] =
    include_bytes!("../assets/ocean/Nordic4km_crop_2to4Feb_2016.nc");
/// Name of the shipped Nordic-4km file, as error messages and reports show it.
pub const NORDIC4KM_NAME: &str = "assets/ocean/Nordic4km_crop_2to4Feb_2016.nc";

/// The shipped files by the names a problem file may give them (`currents = "builtin:arctic20"`),
/// with their file names and bytes: they need no file on disk.
pub const BUILTIN: [(&str, &str, &[u8]); 2] = [
    ("builtin:arctic20", ARCTIC20_NAME, ARCTIC20_BYTES),
    ("builtin:nordic4km", NORDIC4KM_NAME, NORDIC4KM_BYTES),
];

/// The shipped file a `builtin:` currents name stands for (its name and bytes); None for other
/// names, an error naming the builtin names for an unknown `builtin:` one.
pub fn builtin(spec: &str) -> Option<Result<(&'static str, &'static [u8])>> {
    spec.strip_prefix("builtin:")?;
    Some(
        BUILTIN
            .iter()
            .find(|b| b.0 == spec)
            .map(|b| (b.1, b.2))
            .ok_or_else(|| {
                crate::Error::input(
                    "model.currents",
                    format!(
                        "'{spec}' is not a shipped file: the builtin currents are {}",
                        BUILTIN.map(|b| b.0).join(", ")
                    ),
                )
            }),
    )
}

/// The shipped Nordic-4km currents (ROMS C-grid, s-levels).
pub fn nordic4km() -> Result<OceanModel> {
    OceanModel::from_bytes(NORDIC4KM_BYTES, NORDIC4KM_NAME, &VariableNames::default())
}

/// The shipped Arctic-20km currents.
pub fn arctic20() -> Result<OceanModel> {
    arctic20_named(&VariableNames::default())
}

/// The shipped file with explicit variable names (a problem file's `model.u`, ... without
/// `model.currents`).
pub fn arctic20_named(names: &VariableNames) -> Result<OceanModel> {
    OceanModel::from_bytes(ARCTIC20_BYTES, ARCTIC20_NAME, names)
}

/// The default float scenario (see [`FloatScenario::default`]) on the shipped currents.
pub fn build_default(progress: &dyn Fn(&str)) -> Result<(Float<OceanModel>, FloatReference)> {
    build(&FloatScenario::default(), arctic20()?, progress)
}
