//! CSV tables (through the `csv` crate) and the time grid of `trajectory.csv` and the plots.

/// CSV bytes of a table: a header and rows of cells (through the `csv` crate: cells with
/// commas, quotes or line breaks are quoted).
pub fn csv_table<R, C>(header: &[String], rows: R) -> Vec<u8>
where
    R: IntoIterator<Item = C>,
    C: IntoIterator,
    C::Item: AsRef<[u8]>,
{
    let mut w = csv::WriterBuilder::new()
        .flexible(false)
        .from_writer(vec![]);
    // Writing into memory cannot fail, and every row has the header's length by construction.
    w.write_record(header).expect("CSV into memory");
    for r in rows {
        w.write_record(r).expect("CSV into memory");
    }
    w.into_inner().expect("CSV into memory")
}

/// CSV bytes `t,<state names>,<control names>`, one row per time (numbers in the shortest form
/// that reads back exactly).
pub fn trajectory_csv(
    times: &[f64],
    state_names: &[String],
    states: &[Vec<f64>],
    control_names: &[String],
    controls: &[Vec<f64>],
) -> Vec<u8> {
    let header: Vec<String> = std::iter::once("t".to_string())
        .chain(state_names.iter().cloned())
        .chain(control_names.iter().cloned())
        .collect();
    csv_table(
        &header,
        times.iter().enumerate().map(|(k, t)| {
            std::iter::once(t)
                .chain(&states[k])
                .chain(&controls[k])
                .map(|v| format!("{v:?}"))
                .collect::<Vec<_>>()
        }),
    )
}

/// The most knots a trajectory grid shows sharply, and the number of its uniform steps beyond
/// that: a 2-million-piece reference gives a trajectory.csv and plots of about 10 000 rows, not
/// millions.
pub const MAX_GRID_ROWS: usize = 10_000;

/// `n + 1` equally spaced times on [0, horizon] plus every knot in `knots` (so steps show
/// sharply), sorted and without duplicates. With more than [`MAX_GRID_ROWS`] knots inside, the
/// grid is thinned: [`MAX_GRID_ROWS`] uniform steps and no knots.
pub fn time_grid(horizon: f64, n: usize, knots: &[f64]) -> Vec<f64> {
    let inside = knots.iter().filter(|&&x| x > 0.0 && x < horizon).count();
    let n = if inside > MAX_GRID_ROWS {
        MAX_GRID_ROWS
    } else {
        n.max(1)
    };
    let mut t: Vec<f64> = (0..=n).map(|k| horizon * k as f64 / n as f64).collect();
    if inside <= MAX_GRID_ROWS {
        t.extend(knots.iter().copied().filter(|&x| x > 0.0 && x < horizon));
    }
    t.sort_by(|a, b| a.total_cmp(b));
    t.dedup_by(|a, b| (*a - *b).abs() <= 1e-12 * horizon);
    t
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_quotes_and_round_trips() {
        let t = trajectory_csv(
            &[0.0, 0.1],
            &["x,1".into()],
            &[vec![1e-300], vec![2.5]],
            &["u".into()],
            &[vec![-1.0], vec![1.0 / 3.0]],
        );
        let text = String::from_utf8(t).unwrap();
        assert_eq!(
            text,
            "t,\"x,1\",u\n0.0,1e-300,-1.0\n0.1,2.5,0.3333333333333333\n"
        );
    }

    #[test]
    fn grid_has_knots_and_is_bounded() {
        let g = time_grid(1.0, 4, &[0.3, 0.5]);
        assert_eq!(g, vec![0.0, 0.25, 0.3, 0.5, 0.75, 1.0]);
        let many: Vec<f64> = (1..2_000_000).map(|k| k as f64 * 1e-6).collect();
        let g = time_grid(2.0, 500, &many);
        assert_eq!(g.len(), MAX_GRID_ROWS + 1);
        assert_eq!((g[0], *g.last().unwrap()), (0.0, 2.0));
        // A horizon below the merge tolerance still has its two ends.
        assert_eq!(time_grid(1e-13, 4, &[]).len(), 5);
    }
}
