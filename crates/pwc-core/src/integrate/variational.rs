//! The variational equations of [`super::final_sensitivities`] for a general model, integrated
//! in lane chunks that run in parallel: on piece i (constant u_i) Phi' = A Phi, Psi' = A Psi + B,
//! whose columns (Phi | Psi) the dual numbers of [`crate::system::tangents_lanes`] evaluate up
//! to [`crate::system::MAX_LANES`] at a time. Only the columns [`Directions`] names are
//! integrated (n + m, fewer where the model declares structure: ODIN 17 of 20); the others are
//! formed from them.
//!
//! The integrated columns are split as [`lane_chunks`] plans (the fewest dual evaluations:
//! ODIN's 17 as 9 + 8, two per stage; a chunk of one direction is a scalar dual), and chunk c
//! integrates the state x together with its directions only. The lanes of a dual number never
//! mix and the primal part of every chunk's evaluation is the same F(x, u, t), so each chunk
//! gives bitwise the x and the columns that integrating the whole augmented state (x, vec Phi,
//! vec Psi) gives: the chunks are independent integrations, and the result depends neither on
//! the plan nor on how many threads run them.
//!
//! Chunk 0 runs on the calling thread piece after piece (it records the steps and the state at
//! every knot); the other chunks of a group of consecutive pieces are spawned (rayon) as soon as
//! chunk 0 reaches the group's first knot, each from that state on through the group. With every
//! core busy elsewhere the calling thread runs them itself at the end; a core left idle (the tail
//! of a phase of a multi-start solve with fewer starts than cores) takes them.

use super::directions::Directions;
use super::{check_finite, integrate_segment, Method, SegmentWork};
use crate::error::Result;
use crate::system::{lane_chunks, tangents_lanes, System, TangentWork};
use nalgebra::DVector;
use std::cell::RefCell;
use std::ops::Range;
use std::sync::Mutex;

/// Groups of consecutive pieces of the spawned chunks: at most about this many per horizon
/// (fewer tasks for many short pieces, each task still a fair share of one simulation).
const GROUPS_PER_HORIZON: f64 = 8.0;

/// The variational solution of every piece: (Phi_i, Psi_i) column by column as one n x (n + m)
/// column-major block per piece, the blocks one after another (piece i at i n (n + m)), the
/// state at every knot, and (t, x(t)) at every step.
pub(super) struct PieceSensitivities {
    pub blocks: Vec<f64>,
    pub x_knots: Vec<DVector<f64>>,
    pub steps: Vec<(f64, Vec<f64>)>,
}

/// What one chunk gives over a run of pieces, piece after piece: its k columns (n x k,
/// column-major) and the state at the piece's end (n).
struct ChunkRun {
    columns: Vec<f64>,
    x_ends: Vec<f64>,
}

/// The pieces (indices into the knots' intervals) in groups of consecutive pieces, each spanning
/// at least horizon / [`GROUPS_PER_HORIZON`] (the last whatever is left).
fn piece_groups(knots: &[f64]) -> Vec<Range<usize>> {
    let pieces = knots.len() - 1;
    let span = (knots[pieces] - knots[0]) / GROUPS_PER_HORIZON;
    let mut groups = vec![];
    let mut start = 0;
    for i in 0..pieces {
        if knots[i + 1] - knots[start] >= span || i + 1 == pieces {
            groups.push(start..i + 1);
            start = i + 1;
        }
    }
    groups
}

/// The buffers of [`run_chunk`]: the dual numbers, the integrator's stages, the chunk's
/// directions in u and its augmented state. Every one is overwritten before it is read, so a
/// kept one gives the same bits as a fresh one.
#[derive(Default)]
struct ChunkWork {
    tangents: TangentWork,
    segment: SegmentWork,
    du: Vec<f64>,
    y: Vec<f64>,
}

thread_local! {
    /// This thread's [`ChunkWork`], kept across chunks, sensitivity integrations, starts and
    /// counts (OpEn's cache pattern): the buffers are allocated once per thread.
    static CHUNK_WORK: RefCell<ChunkWork> = RefCell::default();
}

/// Integrates the columns `cols` of (Phi | Psi) (indices into 0..n + m) from the state `x` at
/// knot `run.start` through the pieces of `run` (each piece from Phi = I, Psi = 0 in its
/// directions), calling `record(t, x)` after every step, in this thread's [`ChunkWork`] (fresh
/// buffers if it is in use: a model whose rhs integrates sensitivities itself).
#[allow(clippy::too_many_arguments)]
fn run_chunk<S: System + ?Sized>(
    sys: &S,
    knots: &[f64],
    values: &[Vec<f64>],
    method: Method,
    cols: &[usize],
    run: Range<usize>,
    x: &[f64],
    record: &mut dyn FnMut(f64, &[f64]),
) -> Result<ChunkRun> {
    let go = |w: &mut ChunkWork| run_chunk_in(w, sys, knots, values, method, cols, run, x, record);
    CHUNK_WORK.with(|kept| match kept.try_borrow_mut() {
        Ok(mut w) => go(&mut w),
        Err(_) => go(&mut ChunkWork::default()),
    })
}

/// [`run_chunk`] in the buffers `w`.
#[allow(clippy::too_many_arguments)]
fn run_chunk_in<S: System + ?Sized>(
    w: &mut ChunkWork,
    sys: &S,
    knots: &[f64],
    values: &[Vec<f64>],
    method: Method,
    cols: &[usize],
    run: Range<usize>,
    x: &[f64],
    record: &mut dyn FnMut(f64, &[f64]),
) -> Result<ChunkRun> {
    let (n, m) = (sys.n_states(), sys.n_controls());
    let k = cols.len();
    let d = n + n * k;
    // The augmented state is (x, T) with the chunk's columns lane-major: T[i k + l] is component
    // i of column cols[l] (each component's lanes contiguous, as the dual numbers hold them).
    // Names as the components of the whole augmented state (x, vec Phi, vec Psi), made only
    // for an error.
    let name = |i: usize| {
        let whole = match i.checked_sub(n) {
            None => Some(i),
            Some(c) => cols.get(c % k).map(|&j| n + j * n + c / k),
        };
        super::state_namer(sys)(whole.unwrap_or(d + i))
    };
    let ChunkWork {
        tangents: work,
        segment,
        du,
        y,
    } = w;
    // The chunk's directions in u, lane-major: column j of (0 | I) is e_{j - n} for j >= n.
    du.clear();
    du.resize(m * k, 0.0);
    for (l, &j) in cols.iter().enumerate() {
        if j >= n {
            du[(j - n) * k + l] = 1.0;
        }
    }
    // The augmented state, restarted at each piece; its x part carries over.
    y.clear();
    y.resize(d, 0.0);
    y[..n].copy_from_slice(x);
    let mut out = ChunkRun {
        columns: Vec::with_capacity(run.len() * n * k),
        x_ends: Vec::with_capacity(run.len() * n),
    };
    for i in run {
        let (a, b, ui) = (knots[i], knots[i + 1], &values[i]);
        work.set_controls(ui, du, k);
        y[n..].fill(0.0);
        for (l, &j) in cols.iter().enumerate() {
            if j < n {
                y[n + j * k + l] = 1.0;
            }
        }
        let mut rhs = |t: f64, y: &[f64], dy: &mut [f64]| -> Result<()> {
            let (head, tail) = dy.split_at_mut(n);
            tangents_lanes(work, sys, &y[..n], t, &y[n..], head, tail)
        };
        integrate_segment(&mut rhs, a, b, y, method, segment, |t, y, _, previous| {
            check_finite(y, d, t, &name, previous)?;
            record(t, &y[..n]);
            Ok(())
        })?;
        // The columns column-major (n x k), as the blocks hold them.
        let start = out.columns.len();
        out.columns.resize(start + n * k, 0.0);
        let columns = &mut out.columns[start..];
        for (r, lanes) in y[n..].chunks_exact(k.max(1)).enumerate() {
            for (l, &v) in lanes.iter().enumerate() {
                columns[l * n + r] = v;
            }
        }
        out.x_ends.extend_from_slice(&y[..n]);
    }
    Ok(out)
}

/// Phi_i and Psi_i of every piece of the PWC control (`knots`, `values`) from x0, the chunks in
/// parallel (see the module doc), the steps recorded only if `track` (else empty). An error is
/// the first in the order of the pieces (chunk 0 before the others of a group): the same
/// whatever thread ran what.
pub(super) fn piece_sensitivities<S: System + ?Sized>(
    sys: &S,
    x0: &[f64],
    knots: &[f64],
    values: &[Vec<f64>],
    method: Method,
    track: bool,
) -> Result<PieceSensitivities> {
    let n = sys.n_states();
    let dirs = Directions::of(sys)?;
    #[cfg(debug_assertions)]
    crate::system::check_structure(sys, x0, &values[0], knots[0])?;
    let count = dirs.integrated.len();
    let plan: Vec<Range<usize>> = lane_chunks(count).collect();
    let cols = |c: usize| &dirs.integrated[plan[c].clone()];
    let chunks = plan.len();
    let groups = piece_groups(knots);
    // slots[g][c - 1]: chunk c >= 1 over group g.
    let slots: Vec<Vec<Mutex<Option<Result<ChunkRun>>>>> = groups
        .iter()
        .map(|_| (1..chunks).map(|_| Mutex::new(None)).collect())
        .collect();
    let mut steps = if track {
        vec![(0.0, x0.to_vec())]
    } else {
        vec![]
    };
    let mut x_knots = vec![DVector::from_column_slice(x0)];
    let mut first: Vec<Result<ChunkRun>> = Vec::with_capacity(groups.len());
    rayon::scope(|scope| {
        for (g, run) in groups.iter().enumerate() {
            let x = x_knots.last().unwrap().as_slice().to_vec();
            for (c, slot) in (1..chunks).zip(&slots[g]) {
                let (run, x, cols) = (run.clone(), x.clone(), cols(c));
                scope.spawn(move |_| {
                    let r = run_chunk(sys, knots, values, method, cols, run, &x, &mut |_, _| {});
                    *slot.lock().unwrap() = Some(r);
                });
            }
            let r = run_chunk(
                sys,
                knots,
                values,
                method,
                cols(0),
                run.clone(),
                &x,
                &mut |t, x| {
                    if track {
                        steps.push((t, x.to_vec()))
                    }
                },
            );
            if let Ok(r) = &r {
                x_knots.extend(r.x_ends.chunks_exact(n).map(DVector::from_column_slice));
            }
            let failed = r.is_err();
            first.push(r);
            if failed {
                break;
            }
        }
    });
    // Per piece: the integrated columns in order (each chunk's, chunk after chunk), then the block.
    let block = n * dirs.width();
    let mut blocks = Vec::with_capacity((knots.len() - 1) * block);
    let mut computed = Vec::with_capacity(n * count);
    for (g, r0) in first.into_iter().enumerate() {
        let mut parts = vec![r0?];
        for slot in &slots[g] {
            parts.push(
                slot.lock()
                    .unwrap()
                    .take()
                    .expect("every spawned chunk ran")?,
            );
        }
        for p in 0..groups[g].len() {
            computed.clear();
            for (part, c) in parts.iter().zip(&plan) {
                let w = n * c.len();
                computed.extend_from_slice(&part.columns[p * w..(p + 1) * w]);
            }
            let start = blocks.len();
            blocks.resize(start + block, 0.0);
            dirs.assemble(n, &computed, &mut blocks[start..]);
        }
    }
    Ok(PieceSensitivities {
        blocks,
        x_knots,
        steps,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn groups_cover_every_piece_in_order() {
        let knots = [0.0, 0.1, 0.2, 3.0, 3.05, 7.0, 8.0];
        let g = piece_groups(&knots);
        let flat: Vec<usize> = g.iter().flat_map(|r| r.clone()).collect();
        assert_eq!(flat, (0..6).collect::<Vec<_>>());
        // Each but the last spans at least 1/8 of the horizon.
        for r in &g[..g.len() - 1] {
            assert!(knots[r.end] - knots[r.start] >= 1.0);
        }
        assert_eq!(piece_groups(&[0.0, 5.0]), vec![0..1]);
    }
}
