//! `kind = "linear"`: x' = A x + B u ([`crate::models::Linear`]), `a` and `b` as row lists,
//! an optional box `lower`/`upper` (default [-1, 1] per control).

use super::{names, typed, BuildContext, ModelKind};
use crate::error::{Error, Result};
use crate::models::AnyModel;
use crate::problem::check_len;
use nalgebra::DMatrix;
use serde::Deserialize;

#[derive(Debug)]
pub struct Linear;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Raw {
    #[allow(dead_code)]
    kind: String,
    a: Vec<Vec<f64>>,
    b: Vec<Vec<f64>>,
    lower: Option<Vec<f64>>,
    upper: Option<Vec<f64>>,
}

/// A matrix from rows of equal length (`field` names it in errors).
fn matrix(rows: &[Vec<f64>], field: &str) -> Result<DMatrix<f64>> {
    let nr = rows.len();
    let nc = rows.first().map(|r| r.len()).unwrap_or(0);
    if let Some(i) = rows.iter().position(|r| r.len() != nc) {
        return Err(Error::input(
            format!("{field}[{i}]"),
            format!(
                "has {} entries, row 0 has {nc}: all rows need the same length",
                rows[i].len()
            ),
        ));
    }
    Ok(DMatrix::from_fn(nr, nc, |i, j| rows[i][j]))
}

impl ModelKind for Linear {
    fn name(&self) -> &'static str {
        "linear"
    }
    fn keys(&self) -> Vec<String> {
        names(&["a", "b", "lower", "upper"])
    }
    fn build(&self, table: &toml::Table, _ctx: &BuildContext) -> Result<AnyModel> {
        let raw: Raw = typed(table)?;
        let mut lin =
            crate::models::Linear::new(matrix(&raw.a, "model.a")?, matrix(&raw.b, "model.b")?)?;
        let m = lin.b.ncols();
        if let Some(l) = raw.lower {
            check_len(&l, m, "model.lower", "one per control, the columns of b")?;
            lin.lower = l;
        }
        if let Some(u) = raw.upper {
            check_len(&u, m, "model.upper", "one per control, the columns of b")?;
            lin.upper = u;
        }
        crate::system::check_box(&lin.lower, &lin.upper, m)?;
        Ok(lin.into())
    }
}
