//! Control signals: sampled references u*(t) and piecewise-constant (PWC) controls.
//!
//! Both are zero-order-hold signals ([`Signal`]): knots t_0 < t_1 < ... < t_K (s) and one constant
//! value per interval [t_k, t_{k+1}). A time-optimal or planner control is produced exactly this way.
//! A PWC control with sigma switchings ([`Pwc`], the paper's u~ of Section III) is such a signal on
//! [0, T] with sigma interior knots t_1..t_sigma (the switching times) and sigma + 1 values in the box U.
//!
//! CSV format (both): header `t,<control names>`; a row's values hold from its `t` until the next
//! row's `t`; the last row's `t` is where the signal ends (its values repeat the row before).

use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// A zero-order-hold signal on `[knots[0], knots[K]]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Signal {
    /// Control names, one per component.
    pub names: Vec<String>,
    /// Knot times (s), strictly increasing; `knots.len() == values.len() + 1`.
    pub knots: Vec<f64>,
    /// `values[k]` holds on `[knots[k], knots[k+1])`.
    pub values: Vec<Vec<f64>>,
}

fn check_times(knots: &[f64], field: &str) -> Result<()> {
    for (k, t) in knots.iter().enumerate() {
        if !t.is_finite() {
            return Err(Error::input(
                format!("{field}[{k}]"),
                format!("time {t} is not a finite number"),
            ));
        }
        if k > 0 && *t <= knots[k - 1] {
            return Err(Error::input(
                format!("{field}[{k}]"),
                format!(
                    "times must be strictly increasing, but {t} s follows {} s",
                    knots[k - 1]
                ),
            ));
        }
    }
    Ok(())
}

impl Signal {
    /// Builds and validates a signal.
    pub fn new(names: Vec<String>, knots: Vec<f64>, values: Vec<Vec<f64>>) -> Result<Self> {
        if values.is_empty() || knots.len() != values.len() + 1 {
            return Err(Error::input(
                "signal",
                format!(
                    "needs at least two knots and one value per interval (got {} knots, {} values)",
                    knots.len(),
                    values.len()
                ),
            ));
        }
        check_times(&knots, "signal.t")?;
        let m = names.len();
        for (k, v) in values.iter().enumerate() {
            if v.len() != m {
                return Err(Error::input(
                    format!("signal.values[{k}]"),
                    format!("has {} components, expected {m}", v.len()),
                ));
            }
            if let Some(j) = v.iter().position(|x| !x.is_finite()) {
                return Err(Error::input(
                    format!("signal.values[{k}][{j}]"),
                    "is not a finite number",
                ));
            }
        }
        Ok(Signal {
            names,
            knots,
            values,
        })
    }

    /// Number of control components m.
    pub fn dim(&self) -> usize {
        self.names.len()
    }
    /// First knot (s).
    pub fn start(&self) -> f64 {
        self.knots[0]
    }
    /// Last knot (s): where the signal ends.
    pub fn end(&self) -> f64 {
        *self.knots.last().unwrap()
    }
    /// Index of the interval holding time `t` (clamped to the first/last interval).
    pub fn piece_at(&self, t: f64) -> usize {
        let k = self.knots.partition_point(|&s| s <= t);
        k.saturating_sub(1).min(self.values.len() - 1)
    }
    /// u(t), zero-order hold.
    pub fn value_at(&self, t: f64) -> &[f64] {
        &self.values[self.piece_at(t)]
    }

    /// Error unless the signal covers [0, horizon].
    pub fn check_covers(&self, horizon: f64, what: &str) -> Result<()> {
        if self.start() != 0.0 {
            return Err(Error::input(
                what,
                format!("starts at t = {} s, it must start at t = 0", self.start()),
            ));
        }
        if self.end() < horizon * (1.0 - 1e-12) {
            return Err(Error::input(
                what,
                format!(
                    "ends at t = {} s, before the horizon {} s: extend the signal (a last row at t = {}) or shorten problem.horizon",
                    self.end(),
                    horizon,
                    horizon
                ),
            ));
        }
        Ok(())
    }

    /// Error unless every value lies in the box [lower, upper] (with a relative slack of 1e-9).
    pub fn check_in_box(&self, lower: &[f64], upper: &[f64], what: &str) -> Result<()> {
        for (k, v) in self.values.iter().enumerate() {
            for j in 0..v.len() {
                let slack = 1e-9 * (upper[j] - lower[j]).abs().max(1.0);
                if v[j] < lower[j] - slack || v[j] > upper[j] + slack {
                    return Err(Error::input(
                        format!("{what}: control '{}'", self.names[j]),
                        format!(
                            "{} (piece {k}, from t = {} s: a CSV's row {}) is outside the box [{}, {}] (control.lower / control.upper)",
                            v[j],
                            self.knots[k],
                            k + 2,
                            lower[j],
                            upper[j]
                        ),
                    ));
                }
            }
        }
        Ok(())
    }

    /// The switching instants as the interface defines them: the knots where some component
    /// jumps by more than 1% of its range (upper - lower). Where the box is unbounded (or
    /// its range overflows), the range is the span of the signal's own values in that component.
    pub fn switchings(&self, lower: &[f64], upper: &[f64]) -> Vec<f64> {
        let range: Vec<f64> = (0..self.dim())
            .map(|j| {
                let r = (upper[j] - lower[j]).abs();
                if r.is_finite() {
                    r
                } else {
                    let (lo, hi) = self
                        .values
                        .iter()
                        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
                            (lo.min(v[j]), hi.max(v[j]))
                        });
                    hi - lo
                }
            })
            .collect();
        (1..self.values.len())
            .filter(|&k| {
                (0..self.dim())
                    .any(|j| (self.values[k][j] - self.values[k - 1][j]).abs() > 0.01 * range[j])
            })
            .map(|k| self.knots[k])
            .collect()
    }

    /// The signal restricted to [0, horizon] (the last interval is cut at the horizon).
    pub fn truncate(&self, horizon: f64) -> Signal {
        let mut knots = vec![];
        let mut values = vec![];
        for k in 0..self.values.len() {
            if self.knots[k] >= horizon {
                break;
            }
            knots.push(self.knots[k]);
            values.push(self.values[k].clone());
        }
        knots.push(horizon);
        Signal {
            names: self.names.clone(),
            knots,
            values,
        }
    }

    /// CSV text: header `t,<names>`, one row per knot, the last row repeating the last values
    /// (through the `csv` crate: a name with a comma or a quote stays one cell; numbers in the
    /// shortest form that reads back exactly).
    pub fn to_csv(&self) -> String {
        let mut w = csv::Writer::from_writer(vec![]);
        let header = std::iter::once("t").chain(self.names.iter().map(|n| n.as_str()));
        // Writing into memory cannot fail; every row has the header's length.
        w.write_record(header).expect("CSV into memory");
        let mut row: Vec<String> = Vec::with_capacity(self.names.len() + 1);
        for (k, t) in self.knots.iter().enumerate() {
            let v = &self.values[k.min(self.values.len() - 1)];
            row.clear();
            row.push(format!("{t:?}"));
            row.extend(v.iter().map(|x| format!("{x:?}")));
            w.write_record(&row).expect("CSV into memory");
        }
        String::from_utf8(w.into_inner().expect("CSV into memory")).expect("UTF-8 names")
    }

    /// Parses CSV text (see the module doc); `file` names the source in errors.
    pub fn from_csv(text: &str, file: &str) -> Result<Self> {
        let csv_err = |row: usize, column: &str, message: String| Error::Csv {
            file: file.to_string(),
            row,
            column: column.to_string(),
            message,
        };
        let mut rdr = csv::ReaderBuilder::new()
            .flexible(true)
            .trim(csv::Trim::All)
            .has_headers(true)
            .from_reader(text.as_bytes());
        let header: Vec<String> = match rdr.headers() {
            Ok(h) => h.iter().map(|s| s.to_string()).collect(),
            Err(e) => return Err(csv_err(1, "header", format!("cannot read the header: {e}"))),
        };
        if header.len() < 2 || header[0] != "t" {
            return Err(csv_err(
                1,
                "header",
                format!(
                    "must be 't,<control names>', got '{}'",
                    crate::error::excerpt(&header.join(","))
                ),
            ));
        }
        let names: Vec<String> = header[1..].to_vec();
        let mut knots = vec![];
        let mut rows: Vec<Vec<f64>> = vec![];
        for (i, rec) in rdr.records().enumerate() {
            let row = i + 2;
            let rec = rec.map_err(|e| csv_err(row, "t", format!("cannot read the row: {e}")))?;
            if rec.len() == 1 && rec.get(0) == Some("") {
                continue;
            }
            if rec.len() < header.len() {
                return Err(csv_err(
                    row,
                    &crate::error::excerpt(&header[rec.len()]),
                    format!(
                        "has {} cells, the header has {} (truncated row?)",
                        rec.len(),
                        header.len()
                    ),
                ));
            }
            if rec.len() > header.len() {
                return Err(csv_err(
                    row,
                    &format!("{} (past the last)", header.len() + 1),
                    format!(
                        "has {} cells, the header has {}: remove the extra cells or name their columns in the header",
                        rec.len(),
                        header.len()
                    ),
                ));
            }
            let mut vals = Vec::with_capacity(header.len());
            for (j, cell) in rec.iter().enumerate() {
                let v: f64 = cell.parse().map_err(|_| {
                    let cell = crate::error::excerpt(cell);
                    csv_err(row, &header[j], format!("'{cell}' is not a number"))
                })?;
                if !v.is_finite() {
                    return Err(csv_err(
                        row,
                        &header[j],
                        format!("'{}' is not a finite number", crate::error::excerpt(cell)),
                    ));
                }
                vals.push(v);
            }
            if let Some(&prev) = knots.last() {
                if vals[0] <= prev {
                    return Err(csv_err(
                        row,
                        "t",
                        format!(
                            "times must be strictly increasing, but {} follows {}",
                            vals[0], prev
                        ),
                    ));
                }
            }
            knots.push(vals[0]);
            rows.push(vals[1..].to_vec());
        }
        if knots.len() < 2 {
            return Err(csv_err(
                knots.len() + 1,
                "t",
                "needs at least two rows: the signal's start and its end (last row at t = end)"
                    .into(),
            ));
        }
        rows.pop();
        Signal::new(names, knots, rows).map_err(|e| csv_err(0, "t", e.to_string()))
    }

    /// Reads a CSV file.
    pub fn read_csv(path: &Path) -> Result<Self> {
        let text =
            crate::limits::read_text_capped(path, crate::limits::MAX_CSV_FILE_BYTES, "CSV file")?;
        if text.trim().is_empty() {
            return Err(Error::Csv {
                file: path.display().to_string(),
                row: 1,
                column: "header".into(),
                message: "the file is empty".into(),
            });
        }
        Signal::from_csv(&text, &path.display().to_string())
    }
}

/// A piecewise-constant control with sigma switchings on [0, horizon] (paper, Section III).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Pwc {
    /// Switching times t_1 < ... < t_sigma (s), strictly inside (0, horizon).
    pub switching_times: Vec<f64>,
    /// sigma + 1 constant values, `values[i]` on [t_i, t_{i+1}) with t_0 = 0, t_{sigma+1} = horizon.
    pub values: Vec<Vec<f64>>,
    /// Final time T (s).
    pub horizon: f64,
}

impl Pwc {
    /// Builds and validates a PWC control (times inside (0, T) and increasing, sigma + 1 values).
    pub fn new(switching_times: Vec<f64>, values: Vec<Vec<f64>>, horizon: f64) -> Result<Self> {
        if !(horizon.is_finite() && horizon > 0.0) {
            return Err(Error::input(
                "horizon",
                format!("must be a positive number of seconds, got {horizon}"),
            ));
        }
        if values.len() != switching_times.len() + 1 {
            return Err(Error::input(
                "values",
                format!(
                    "a PWC control with {} switchings needs {} values, got {}",
                    switching_times.len(),
                    switching_times.len() + 1,
                    values.len()
                ),
            ));
        }
        check_times(&switching_times, "switching_times")?;
        for (i, t) in switching_times.iter().enumerate() {
            if *t <= 0.0 || *t >= horizon {
                return Err(Error::input(
                    format!("switching_times[{i}]"),
                    format!("{t} s is outside (0, {horizon}) s"),
                ));
            }
        }
        let m = values[0].len();
        for (i, v) in values.iter().enumerate() {
            if v.len() != m {
                return Err(Error::input(
                    format!("values[{i}]"),
                    format!("has {} components, values[0] has {m}", v.len()),
                ));
            }
            if let Some(j) = v.iter().position(|x| !x.is_finite()) {
                return Err(Error::input(
                    format!("values[{i}][{j}]"),
                    "is not a finite number",
                ));
            }
        }
        Ok(Pwc {
            switching_times,
            values,
            horizon,
        })
    }

    /// Number of switchings sigma.
    pub fn sigma(&self) -> usize {
        self.switching_times.len()
    }
    /// [0, t_1, ..., t_sigma, T].
    pub fn knots(&self) -> Vec<f64> {
        let mut k = Vec::with_capacity(self.sigma() + 2);
        k.push(0.0);
        k.extend_from_slice(&self.switching_times);
        k.push(self.horizon);
        k
    }
    /// As a zero-order-hold signal with the given control names.
    pub fn to_signal(&self, names: &[String]) -> Signal {
        Signal {
            names: names.to_vec(),
            knots: self.knots(),
            values: self.values.clone(),
        }
    }
    /// From a signal starting at 0 (its end is the horizon, its interior knots the switchings).
    pub fn from_signal(s: &Signal) -> Result<Self> {
        if s.start() != 0.0 {
            return Err(Error::input(
                "control.t",
                format!(
                    "a PWC control must start at t = 0, this one starts at {} s",
                    s.start()
                ),
            ));
        }
        Pwc::new(
            s.knots[1..s.knots.len() - 1].to_vec(),
            s.values.clone(),
            s.end(),
        )
    }
    /// Error unless every value is in the box.
    pub fn check_in_box(&self, lower: &[f64], upper: &[f64]) -> Result<()> {
        self.to_signal(
            &(0..lower.len())
                .map(|j| format!("u{}", j + 1))
                .collect::<Vec<_>>(),
        )
        .check_in_box(lower, upper, "values")
    }
}
