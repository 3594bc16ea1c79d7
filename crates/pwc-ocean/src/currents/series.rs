//! Many files as one time series (a forecast split into one file a day): the files of a list
//! or glob ([`expand_paths`]) are sorted by their first time and must be on one grid, with no
//! overlap and no gap between them (a step between two files longer than 1.5 times the
//! series' shortest step is a gap); then only those the [`ReadWindow`]'s time needs are read,
//! and concatenated along time.

use super::ncfile::Nc;
use super::read_cf::read_times;
use super::time::format_utc;
use super::{guarded, OceanModel, OpenOptions, ReadWindow, Source, VariableNames};
use pwc_core::error::{Error, Result};
use std::path::{Path, PathBuf};
use std::sync::Arc;

const KEY: &str = "model.currents";

/// The files named by `specs` (paths or glob patterns such as `"nordic_*.nc"`), relative ones
/// resolved against `dir`, in order, without repeats; a pattern matching nothing is an error.
pub fn expand_paths(specs: &[String], dir: &Path) -> Result<Vec<PathBuf>> {
    let mut out: Vec<PathBuf> = Vec::new();
    for s in specs {
        let p = Path::new(s);
        let full = if p.is_absolute() {
            p.to_path_buf()
        } else {
            dir.join(p)
        };
        if !s.contains(['*', '?', '[']) {
            out.push(full);
            continue;
        }
        let pattern = full.to_string_lossy().to_string();
        let mut hits: Vec<PathBuf> = glob::glob(&pattern)
            .map_err(|e| Error::input(KEY, format!("'{s}' is not a valid file pattern: {e}")))?
            .filter_map(|r| r.ok())
            .collect();
        if hits.is_empty() {
            return Err(Error::input(
                KEY,
                format!(
                    "the pattern '{s}' matches no file (looked in {})",
                    dir.display()
                ),
            ));
        }
        hits.sort();
        out.extend(hits);
    }
    out.dedup();
    if out.is_empty() {
        return Err(Error::input(KEY, "no currents file given"));
    }
    Ok(out)
}

/// The time axis (UTC s) of an opened file, by the same rules its reader uses.
fn file_times(nc: &Nc, names: &VariableNames) -> Result<Vec<f64>> {
    let tname = if super::read_roms::is_roms(nc) {
        let u = nc
            .explicit("u", &names.u)?
            .or_else(|| nc.by_name("u"))
            .ok_or_else(|| Error::input("model.u", format!("{}: no variable 'u'", nc.label)))?;
        names
            .time
            .clone()
            .unwrap_or_else(|| u.dimensions[0].name.clone())
    } else {
        return super::read_cf::time_axis(nc, names);
    };
    let tvar = nc.by_name(&tname).ok_or_else(|| {
        Error::input(
            "model.time",
            format!("{}: no time variable '{tname}'", nc.label),
        )
    })?;
    read_times(nc, tvar)
}

/// One file of the series: its path, label and times.
struct Part {
    path: PathBuf,
    label: String,
    times: Vec<f64>,
}

/// Sorts the parts by first time and refuses overlaps and gaps.
fn order_and_check(parts: &mut [Part]) -> Result<()> {
    parts.sort_by(|a, b| a.times[0].total_cmp(&b.times[0]));
    let mut steps: Vec<f64> = parts
        .iter()
        .flat_map(|p| p.times.windows(2).map(|w| w[1] - w[0]))
        .collect();
    steps.extend(
        parts
            .windows(2)
            .map(|w| w[1].times[0] - w[0].times.last().unwrap()),
    );
    let min_step = steps
        .iter()
        .copied()
        .filter(|s| *s > 0.0)
        .fold(f64::INFINITY, f64::min);
    for w in parts.windows(2) {
        let (a, b) = (&w[0], &w[1]);
        let (end, start) = (*a.times.last().unwrap(), b.times[0]);
        if start <= end {
            return Err(Error::input(
                KEY,
                format!(
                    "{} ({} .. {}) and {} ({} .. {}) overlap in time: give each time once",
                    a.label,
                    format_utc(a.times[0]),
                    format_utc(end),
                    b.label,
                    format_utc(start),
                    format_utc(*b.times.last().unwrap())
                ),
            ));
        }
        if start - end > 1.5 * min_step {
            return Err(Error::input(
                KEY,
                format!(
                    "time gap between {} (ends {}) and {} (starts {}): {:.1} h where the series steps by {:.1} h; add the missing file",
                    a.label,
                    format_utc(end),
                    b.label,
                    format_utc(start),
                    (start - end) / 3600.0,
                    min_step / 3600.0
                ),
            ));
        }
    }
    Ok(())
}

/// True if the part's times touch the window (with one record of slack on each side).
fn needed(p: &Part, next: Option<&Part>, prev: Option<&Part>, w: &ReadWindow) -> bool {
    let Some([t0, t1]) = w.time_s else {
        return true;
    };
    let first = prev.map_or(p.times[0], |q| *q.times.last().unwrap());
    let last = next.map_or(*p.times.last().unwrap(), |q| q.times[0]);
    last >= t0 && first <= t1
}

/// Appends model `b` (later in time) to `a`, refusing a different grid.
fn append(a: &mut OceanModel, b: OceanModel, label: &str) -> Result<()> {
    let differ = |what: &str| {
        Error::input(
            KEY,
            format!(
                "{label} is on a different grid than the files before it ({what} differ): one series must come from one model grid (files of different models are ensemble members, not one series)"
            ),
        )
    };
    match (&mut a.0, b.0) {
        (Source::Roms(x), Source::Roms(y)) => {
            if (x.ny, x.nx, x.u.ny, x.u.nx, x.v.ny, x.v.nx)
                != (y.ny, y.nx, y.u.ny, y.u.nx, y.v.ny, y.v.nx)
            {
                return Err(differ("the grid sizes"));
            }
            if x.lon != y.lon || x.lat != y.lat {
                return Err(differ("lon_rho/lat_rho"));
            }
            if x.h != y.h || x.mask != y.mask || x.cos_a != y.cos_a {
                return Err(differ("h, mask_rho or angle"));
            }
            if x.levels != y.levels {
                return Err(differ("the s-levels"));
            }
            x.times.extend(y.times);
            Arc::make_mut(&mut x.zeta).extend(y.zeta.iter());
            Arc::make_mut(&mut x.u.data).extend(y.u.data.iter());
            Arc::make_mut(&mut x.v.data).extend(y.v.data.iter());
            Ok(())
        }
        (Source::ZLevel(x), Source::ZLevel(y)) => {
            if x.kind != y.kind
                || x.x != y.x
                || x.y != y.y
                || x.lon2d != y.lon2d
                || x.lat2d != y.lat2d
            {
                return Err(differ("the horizontal coordinates"));
            }
            if x.depths != y.depths {
                return Err(differ("the depth levels"));
            }
            x.times.extend(y.times);
            Arc::make_mut(&mut x.uv).extend(y.uv.iter());
            for (k, m) in x.kmax.iter_mut().zip(y.kmax) {
                *k = (*k).min(m);
            }
            Ok(())
        }
        _ => Err(differ("the file layouts, ROMS native and CF z-level,")),
    }
}

/// Reads `paths` as one time series (see the module doc).
pub(super) fn open_series(paths: &[PathBuf], o: &OpenOptions) -> Result<OceanModel> {
    if paths.is_empty() {
        return Err(Error::input(KEY, "no currents file given"));
    }
    let labels: Vec<String> = paths.iter().map(|p| p.display().to_string()).collect();
    let grid_label = o.grid.as_ref().map(|g| g.display().to_string());
    let grid = match (&o.grid, &grid_label) {
        (Some(g), Some(l)) => Some(guarded(l, || Nc::from_path(g, l))?),
        _ => None,
    };
    if paths.len() == 1 {
        let nc = guarded(&labels[0], || Nc::from_path(&paths[0], &labels[0]))?;
        return guarded(&labels[0], || {
            OceanModel::read(&nc, grid.as_ref(), &o.names, &o.window)
        });
    }
    let mut parts = Vec::with_capacity(paths.len());
    for (p, l) in paths.iter().zip(&labels) {
        let times = guarded(l, || file_times(&Nc::from_path(p, l)?, &o.names))?;
        if times.is_empty() {
            return Err(Error::input(KEY, format!("{l} has no time records")));
        }
        parts.push(Part {
            path: p.clone(),
            label: l.clone(),
            times,
        });
    }
    order_and_check(&mut parts)?;
    let mut model: Option<OceanModel> = None;
    for k in 0..parts.len() {
        let p = &parts[k];
        if !needed(
            p,
            parts.get(k + 1),
            k.checked_sub(1).map(|i| &parts[i]),
            &o.window,
        ) {
            continue;
        }
        let m = guarded(&p.label, || {
            let nc = Nc::from_path(&p.path, &p.label)?;
            let whole = ReadWindow {
                time_s: None,
                ..o.window.clone()
            };
            OceanModel::read(&nc, grid.as_ref(), &o.names, &whole)
        })?;
        match &mut model {
            None => model = Some(m),
            Some(a) => append(a, m, &p.label)?,
        }
    }
    let mut m = model.ok_or_else(|| {
        Error::input(
            KEY,
            "no file of the series covers the scenario's time window",
        )
    })?;
    let n = parts.len();
    let name = format!("{} files {} .. {}", n, parts[0].label, parts[n - 1].label);
    match &mut m.0 {
        Source::Roms(r) => r.source = name,
        Source::ZLevel(z) => z.source = name,
    }
    Ok(m)
}
