//! Which columns of the variational solution (Phi | Psi) of [`super::final_sensitivities`] are
//! integrated, and how the others follow from the structure a model declares
//! ([`System::states_absent_from_rhs`], [`System::constant_input_matrix`]).
//!
//! On piece i (constant u_i) Phi' = A Phi, Phi(t_i) = I and Psi' = A Psi + B, Psi(t_i) = 0 (the
//! variational equations behind the NLP's Jacobian, Section III.B), column by column: the
//! column of direction (dx, du) solves y' = A y + B du, y(t_i) = dx.
//! - A state F does not depend on has A e_j = 0 exactly (its tangent lane never meets the
//!   model's arithmetic): Phi e_j = e_j, bit for bit what integrating it gives.
//! - With a constant B = G, the columns of Psi are linear in the columns of G: if G e_j =
//!   sum_k c_k G e_{s_k}, then Psi e_j = sum_k c_k Psi e_{s_k} (exactly for the RK4 or DOPRI
//!   discrete map too, which is linear in the direction). So only the controls s_k of a
//!   maximal independent subset of G's columns are integrated, each by its own unit direction
//!   (those columns are bitwise what integrating all of them gives); the others are formed,
//!   accurate to rounding.
//!
//! ODIN declares its positions b1, b2, b3: 9 + 8 = 17 directions instead of 20. With its
//! constant G ([`crate::models::odin::Odin::input_matrix`]: T4 and T8 are combinations of T1..T3
//! and T5..T7) it would be 15, but it does not declare G: see the comment in its `System` impl.

use crate::error::{Error, Result};
use crate::system::System;
use nalgebra::{DMatrix, DVector};

/// A column of G is taken as a combination of earlier independent ones when the combination's
/// residual is at most this fraction of the column's norm (ODIN's are ~1e-16: the rounding of
/// its thruster matrix). Psi's formed column then differs from the integrated one by about this
/// relative amount.
const DEPENDENT_RTOL: f64 = 1e-13;

/// How one column of (Phi | Psi) is obtained.
#[derive(Debug, Clone, PartialEq)]
enum Column {
    /// The unit vector e_j (the column of a state F does not depend on).
    Unit(usize),
    /// Integrated: the k-th of [`Directions::integrated`].
    Integrated(usize),
    /// The combination sum c (integrated column k): (k, c) pairs (none: a zero column).
    Combination(Vec<(usize, f64)>),
}

/// The integrated columns of (Phi | Psi) and the rule for every column.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Directions {
    /// The integrated columns, as indices into 0..n + m (j < n: Phi e_j; else Psi e_{j - n}), in
    /// increasing order.
    pub integrated: Vec<usize>,
    /// Every column of (Phi | Psi), in order.
    columns: Vec<Column>,
}

impl Directions {
    /// Every column integrated (a model that declares no structure).
    #[cfg(test)]
    fn all(n: usize, m: usize) -> Directions {
        Directions {
            integrated: (0..n + m).collect(),
            columns: (0..n + m).map(Column::Integrated).collect(),
        }
    }

    /// The directions of `sys` from its declarations; an [`Error::Model`] where they do not fit
    /// its sizes.
    pub fn of<S: System + ?Sized>(sys: &S) -> Result<Directions> {
        let (n, m) = (sys.n_states(), sys.n_controls());
        let absent = sys.states_absent_from_rhs();
        if let Some(j) = absent.iter().find(|&&j| j >= n) {
            return Err(Error::Model(format!(
                "{} declares state {j} absent from its rhs, but has {n} states",
                sys.name()
            )));
        }
        let input = match sys.constant_input_matrix() {
            Some(g) if g.shape() != (n, m) => {
                return Err(Error::Model(format!(
                "{} declares a constant input matrix of {}x{}, but has {n} states and {m} controls",
                sys.name(),
                g.nrows(),
                g.ncols()
            )))
            }
            Some(g) => input_columns(&g),
            None => (0..m).map(InputColumn::Independent).collect(),
        };
        Ok(Directions::from_parts(n, &absent, &input))
    }

    /// The directions of n states (those in `absent` not integrated) and the controls' columns.
    fn from_parts(n: usize, absent: &[usize], input: &[InputColumn]) -> Directions {
        let mut integrated = vec![];
        let mut columns = vec![];
        // Position among the integrated columns of control j's column, where integrated.
        let mut position = vec![None; input.len()];
        for j in 0..n {
            if absent.contains(&j) {
                columns.push(Column::Unit(j));
            } else {
                columns.push(Column::Integrated(integrated.len()));
                integrated.push(j);
            }
        }
        for (j, c) in input.iter().enumerate() {
            columns.push(match c {
                InputColumn::Independent(_) => {
                    position[j] = Some(integrated.len());
                    integrated.push(n + j);
                    Column::Integrated(integrated.len() - 1)
                }
                InputColumn::Combination(terms) => Column::Combination(
                    terms
                        .iter()
                        .map(|&(s, c)| (position[s].expect("combines earlier columns"), c))
                        .collect(),
                ),
            });
        }
        Directions {
            integrated,
            columns,
        }
    }

    /// The number of columns of (Phi | Psi): n + m.
    pub fn width(&self) -> usize {
        self.columns.len()
    }

    /// The whole n x (n + m) block (Phi | Psi), column-major, into `out` (zero on entry), from
    /// the integrated columns (n x integrated.len(), column-major, in the order of
    /// [`Directions::integrated`]).
    pub fn assemble(&self, n: usize, computed: &[f64], out: &mut [f64]) {
        for (col, rule) in out.chunks_exact_mut(n).zip(&self.columns) {
            match rule {
                Column::Unit(j) => col[*j] = 1.0,
                Column::Integrated(k) => col.copy_from_slice(&computed[k * n..(k + 1) * n]),
                Column::Combination(terms) => {
                    for &(k, c) in terms {
                        for (o, v) in col.iter_mut().zip(&computed[k * n..(k + 1) * n]) {
                            *o += c * v;
                        }
                    }
                }
            }
        }
    }
}

/// A column of the constant input matrix G: independent of the earlier independent ones, or a
/// combination of them ((earlier control index, coefficient) pairs).
#[derive(Debug, Clone, PartialEq)]
enum InputColumn {
    Independent(usize),
    Combination(Vec<(usize, f64)>),
}

/// Each column of G in order, greedily: a combination of the independent columns before it when
/// one reproduces it to [`DEPENDENT_RTOL`] of its norm (least squares), else independent.
/// Modified Gram-Schmidt with one re-orthogonalisation: G_S = Q R over the independent columns
/// S, and a dependent column g has c = R^-1 Q^T g (a few hundred flops for ODIN: this runs at
/// every sensitivity integration).
fn input_columns(g: &DMatrix<f64>) -> Vec<InputColumn> {
    let mut chosen: Vec<usize> = vec![];
    // The orthonormal columns q_k of Q and the columns of R (column k has k + 1 entries).
    let mut q: Vec<DVector<f64>> = vec![];
    let mut r: Vec<Vec<f64>> = vec![];
    let mut out = vec![];
    for j in 0..g.ncols() {
        let gj: DVector<f64> = g.column(j).into();
        let mut residual = gj.clone();
        let mut coef = vec![0.0; q.len()];
        for _ in 0..2 {
            for (k, qk) in q.iter().enumerate() {
                let p = qk.dot(&residual);
                coef[k] += p;
                residual -= qk * p;
            }
        }
        let norm = residual.norm();
        if norm <= DEPENDENT_RTOL * gj.norm() {
            out.push(InputColumn::Combination(
                chosen
                    .iter()
                    .copied()
                    .zip(back_substitute(&r, coef))
                    .collect(),
            ));
        } else {
            coef.push(norm);
            r.push(coef);
            q.push(residual / norm);
            chosen.push(j);
            out.push(InputColumn::Independent(j));
        }
    }
    out
}

/// R^-1 b for the upper triangular R given by its columns (column k has k + 1 entries).
fn back_substitute(r: &[Vec<f64>], mut b: Vec<f64>) -> Vec<f64> {
    for k in (0..b.len()).rev() {
        b[k] /= r[k][k];
        for i in 0..k {
            b[i] -= r[k][i] * b[k];
        }
    }
    b
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::models::odin::Odin;

    #[test]
    fn odin_with_its_input_matrix_integrates_fifteen_directions() {
        let g = Odin::default().input_matrix();
        let d = Directions::from_parts(12, &[0, 1, 2], &input_columns(&g));
        // States phi..w3 (3..12) and thrusters T1-T3, T5-T7 (columns 12 + 0..3, 12 + 4..7).
        let want: Vec<usize> = (3..12).chain([12, 13, 14, 16, 17, 18]).collect();
        assert_eq!(d.integrated, want);
        // T4 = T1 - T2 + T3 and T8 = T5 - T6 + T7 (the thrusters' layout), to rounding: the
        // coefficients on the integrated columns 9.. (T1, T2, T3, T5, T6, T7).
        for (col, want) in [
            (15, vec![1.0, -1.0, 1.0]),
            (19, vec![0.0, 0.0, 0.0, 1.0, -1.0, 1.0]),
        ] {
            let Column::Combination(terms) = &d.columns[col] else {
                panic!("column {col} is {:?}", d.columns[col]);
            };
            assert_eq!(terms.len(), want.len());
            for ((k, c), (kk, w)) in terms.iter().zip(want.iter().enumerate()) {
                assert_eq!(*k, 9 + kk);
                assert!((c - w).abs() < 1e-12, "column {col}: {k} has {c}, not {w}");
            }
        }
    }

    #[test]
    fn odin_declares_its_positions() {
        let d = Directions::of(&Odin::default()).unwrap();
        assert_eq!(d.integrated, (3..20).collect::<Vec<_>>());
    }

    #[test]
    fn zero_and_repeated_columns_are_combinations() {
        // G = [g0, 0, 2 g0, g3] with g0, g3 independent.
        let g = DMatrix::from_row_slice(
            3,
            4,
            &[1.0, 0.0, 2.0, 0.0, 0.5, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0, 3.0],
        );
        let c = input_columns(&g);
        assert_eq!(c[0], InputColumn::Independent(0));
        assert_eq!(c[1], InputColumn::Combination(vec![(0, 0.0)]));
        let InputColumn::Combination(t) = &c[2] else {
            panic!("{:?}", c[2])
        };
        assert_eq!(t.len(), 1);
        assert!((t[0].1 - 2.0).abs() < 1e-14);
        assert_eq!(c[3], InputColumn::Independent(3));
        let d = Directions::from_parts(2, &[1], &c);
        assert_eq!(d.integrated, vec![0, 2, 5]);
        // Columns: Phi e0 = (1, 2), Psi g0-column = (3, 4), Psi g3-column = (5, 6).
        let mut block = vec![0.0; 2 * d.width()];
        d.assemble(2, &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0], &mut block);
        assert_eq!(
            block,
            vec![1.0, 2.0, 0.0, 1.0, 3.0, 4.0, 0.0, 0.0, 6.0, 8.0, 5.0, 6.0]
        );
    }

    #[test]
    fn without_declarations_every_column_is_integrated() {
        let d = Directions::of(&crate::models::Pendulum::default()).unwrap();
        assert_eq!(d, Directions::all(2, 1));
    }
}
