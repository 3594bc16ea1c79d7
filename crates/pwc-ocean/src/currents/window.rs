//! Applying a [`ReadWindow`] to a file's index space: the time records a window needs, the
//! index box (rows, columns) of a 2-D lon/lat grid or of 1-D axes that covers its lon/lat box
//! plus the margin, and cutting 2-D arrays to such a box. Shared by the ROMS and the CF z-level
//! readers, so that both read only where the scenario goes.

use super::ReadWindow;
use std::ops::Range;

/// Records whose times (UTC s) the window [t0, t1] needs: those inside it and one on each side.
pub(super) fn record_range(times: &[f64], w: &ReadWindow) -> Range<usize> {
    let Some([t0, t1]) = w.time_s else {
        return 0..times.len();
    };
    let a = times.partition_point(|&t| t <= t0).saturating_sub(1);
    let b = (times.partition_point(|&t| t < t1) + 1).min(times.len());
    a..b.max(a + 1)
}

/// The rho-grid index box that covers `window.lonlat_box` (deg) plus `window.margin_cells`,
/// all of it without a box.
pub(super) fn index_box(
    lon: &[f64],
    lat: &[f64],
    ny: usize,
    nx: usize,
    w: &ReadWindow,
) -> [Range<usize>; 2] {
    let Some([lo0, lo1, la0, la1]) = w.lonlat_box else {
        return [0..ny, 0..nx];
    };
    let (mut j0, mut j1, mut i0, mut i1) = (usize::MAX, 0, usize::MAX, 0);
    for j in 0..ny {
        for i in 0..nx {
            let k = j * nx + i;
            if lon[k] >= lo0 && lon[k] <= lo1 && lat[k] >= la0 && lat[k] <= la1 {
                (j0, j1, i0, i1) = (j0.min(j), j1.max(j + 1), i0.min(i), i1.max(i + 1));
            }
        }
    }
    if j0 == usize::MAX {
        return [0..ny, 0..nx];
    }
    let m = w.margin_cells;
    [
        j0.saturating_sub(m)..(j1 + m).min(ny),
        i0.saturating_sub(m)..(i1 + m).min(nx),
    ]
}

/// Rows `r` and columns `c` of a (ny, nx) row-major array.
pub(super) fn cut(a: &[f64], nx: usize, r: &Range<usize>, c: &Range<usize>) -> Vec<f64> {
    r.clone()
        .flat_map(|j| a[j * nx + c.start..j * nx + c.end].iter().copied())
        .collect()
}

/// The index range of a 1-D longitude (`wrap` = true) or latitude axis (deg, monotonic either
/// way) inside [lo, hi] (deg) plus `margin` nodes; all of it without a box, when no node is
/// inside, or when the nodes inside are not contiguous (a longitude axis that wraps).
pub(super) fn axis_range(
    axis: &[f64],
    bounds: Option<[f64; 2]>,
    wrap: bool,
    margin: usize,
) -> Range<usize> {
    let n = axis.len();
    let Some([lo, hi]) = bounds else {
        return 0..n;
    };
    let inside = |x: f64| {
        let shifts: &[f64] = if wrap { &[0.0, -360.0, 360.0] } else { &[0.0] };
        shifts.iter().any(|s| (lo..=hi).contains(&(x + s)))
    };
    let hits: Vec<usize> = (0..n).filter(|&i| inside(axis[i])).collect();
    match (hits.first(), hits.last()) {
        (Some(&a), Some(&b)) if b - a + 1 == hits.len() => {
            a.saturating_sub(margin)..(b + 1 + margin).min(n)
        }
        _ => 0..n,
    }
}

/// At least two records (interpolation in time needs two) where the file has them.
pub(super) fn two_records(r: Range<usize>, n: usize) -> Range<usize> {
    if r.len() >= 2 || n < 2 {
        r
    } else if r.end < n {
        r.start..r.end + 1
    } else {
        r.start.saturating_sub(1)..r.end
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn axis_ranges() {
        let lon: Vec<f64> = (0..36).map(|i| i as f64 * 10.0).collect();
        assert_eq!(axis_range(&lon, Some([15.0, 45.0]), true, 1), 1..6);
        // -25..-5 is 335..355 on this axis.
        assert_eq!(axis_range(&lon, Some([-25.0, -5.0]), true, 0), 34..36);
        // Across 0: not contiguous, all of it.
        assert_eq!(axis_range(&lon, Some([-15.0, 15.0]), true, 0), 0..36);
        let lat = [80.0, 70.0, 60.0, 50.0];
        assert_eq!(axis_range(&lat, Some([55.0, 65.0]), false, 1), 1..4);
        assert_eq!(axis_range(&lat, None, false, 1), 0..4);
        assert_eq!(two_records(3..4, 4), 2..4);
        assert_eq!(two_records(0..1, 4), 0..2);
    }
}
