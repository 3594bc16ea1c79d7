//! Built-in control systems.
//!
//! - [`Linear`]: x' = A x + B u, control-affine with f(x) = A x and g = B (tests against matrix
//!   exponentials), and [`Linear::double_integrator`].
//! - [`Pendulum`]: a damped, torque-driven pendulum, a small nonlinear control-affine system.
//! - [`odin`]: the ODIN 6-DOF AUV of the paper's Section IV.A.
//! - [`expr`]: user models written as expressions (problem-file kind = "expr").
//!
//! The profiling float of Section IV.B needs ocean data and lives in `pwc-ocean`.

pub mod expr;
pub mod odin;

use crate::error::{Error, Result};
use crate::system::{Quantity, Scalar, System};
use nalgebra::DMatrix;

/// x' = A x + B u, with a control box.
#[derive(Debug, Clone)]
pub struct Linear {
    /// n x n state matrix (1/s).
    pub a: DMatrix<f64>,
    /// n x m input matrix.
    pub b: DMatrix<f64>,
    /// Default box U.
    pub lower: Vec<f64>,
    pub upper: Vec<f64>,
}

impl Linear {
    /// Checks shapes and finiteness; `lower`/`upper` default to [-1, 1] per control.
    pub fn new(a: DMatrix<f64>, b: DMatrix<f64>) -> Result<Self> {
        let n = a.nrows();
        if n == 0 || a.ncols() != n {
            return Err(Error::input(
                "model.a",
                format!(
                    "must be a non-empty square matrix, got {}x{}",
                    a.nrows(),
                    a.ncols()
                ),
            ));
        }
        if b.nrows() != n || b.ncols() == 0 {
            return Err(Error::input(
                "model.b",
                format!(
                    "must have {n} rows (as many as a) and at least one column, got {}x{}",
                    b.nrows(),
                    b.ncols()
                ),
            ));
        }
        if a.iter().chain(b.iter()).any(|v| !v.is_finite()) {
            return Err(Error::input("model.a/b", "entries must be finite numbers"));
        }
        let m = b.ncols();
        Ok(Linear {
            a,
            b,
            lower: vec![-1.0; m],
            upper: vec![1.0; m],
        })
    }

    /// The double integrator x1' = x2, x2' = u, |u| <= 1 (position m, velocity m/s, accel. m/s^2).
    pub fn double_integrator() -> Self {
        Linear::new(
            DMatrix::from_row_slice(2, 2, &[0.0, 1.0, 0.0, 0.0]),
            DMatrix::from_row_slice(2, 1, &[0.0, 1.0]),
        )
        .expect("valid double integrator")
    }
}

impl System for Linear {
    fn name(&self) -> String {
        "linear".into()
    }
    fn states(&self) -> Vec<Quantity> {
        (0..self.a.nrows())
            .map(|i| Quantity::new(format!("x{}", i + 1), ""))
            .collect()
    }
    fn controls(&self) -> Vec<Quantity> {
        (0..self.b.ncols())
            .map(|j| Quantity::new(format!("u{}", j + 1), ""))
            .collect()
    }
    fn control_bounds(&self) -> (Vec<f64>, Vec<f64>) {
        (self.lower.clone(), self.upper.clone())
    }
    fn n_states(&self) -> usize {
        self.a.nrows()
    }
    fn n_controls(&self) -> usize {
        self.b.ncols()
    }
    fn rhs<D: Scalar>(&self, x: &[D], u: &[D], _t: f64, dx: &mut [D]) -> Result<()> {
        let (n, m) = (self.a.nrows(), self.b.ncols());
        for i in 0..n {
            let mut s = D::from(0.0);
            for j in 0..n {
                s += x[j] * self.a[(i, j)];
            }
            for j in 0..m {
                s += u[j] * self.b[(i, j)];
            }
            dx[i] = s;
        }
        Ok(())
    }
    fn is_control_affine(&self) -> bool {
        true
    }
    fn interval_exact(&self) -> bool {
        true
    }
    fn lti_matrices(&self) -> Option<(&DMatrix<f64>, &DMatrix<f64>)> {
        Some((&self.a, &self.b))
    }
    /// The states whose column of A is zero.
    fn states_absent_from_rhs(&self) -> Vec<usize> {
        (0..self.a.ncols())
            .filter(|&j| self.a.column(j).iter().all(|&v| v == 0.0))
            .collect()
    }
    fn constant_input_matrix(&self) -> Option<DMatrix<f64>> {
        Some(self.b.clone())
    }
}

/// A damped pendulum driven by a torque: theta'' = -(g/l) sin(theta) - c theta' + u.
/// States: angle theta (rad), rate omega (rad/s); control: torque per inertia u (rad/s^2).
#[derive(Debug, Clone)]
pub struct Pendulum {
    /// g / l (1/s^2).
    pub g_over_l: f64,
    /// Damping c (1/s).
    pub damping: f64,
    /// Torque limit |u| <= umax (rad/s^2).
    pub umax: f64,
}

impl Default for Pendulum {
    fn default() -> Self {
        Pendulum {
            g_over_l: 9.81,
            damping: 0.1,
            umax: 2.0,
        }
    }
}

impl System for Pendulum {
    fn name(&self) -> String {
        "pendulum".into()
    }
    fn states(&self) -> Vec<Quantity> {
        vec![
            Quantity::new("theta", "rad"),
            Quantity::new("omega", "rad/s"),
        ]
    }
    fn controls(&self) -> Vec<Quantity> {
        vec![Quantity::new("u", "rad/s^2")]
    }
    fn control_bounds(&self) -> (Vec<f64>, Vec<f64>) {
        (vec![-self.umax], vec![self.umax])
    }
    fn n_states(&self) -> usize {
        2
    }
    fn n_controls(&self) -> usize {
        1
    }
    fn rhs<D: Scalar>(&self, x: &[D], u: &[D], _t: f64, dx: &mut [D]) -> Result<()> {
        dx[0] = x[1];
        dx[1] = -x[0].sin() * self.g_over_l - x[1] * self.damping + u[0];
        Ok(())
    }
    fn is_control_affine(&self) -> bool {
        true
    }
    /// g = (0, 1).
    fn constant_input_matrix(&self) -> Option<DMatrix<f64>> {
        Some(DMatrix::from_column_slice(2, 1, &[0.0, 1.0]))
    }
    fn interval_exact(&self) -> bool {
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The counts each model gives directly are those of its named states and controls.
    #[test]
    fn counts_match_the_names() {
        fn check<S: System>(sys: &S) {
            assert_eq!(sys.n_states(), sys.states().len(), "{}", sys.name());
            assert_eq!(sys.n_controls(), sys.controls().len(), "{}", sys.name());
        }
        check(&Linear::double_integrator());
        check(&Pendulum::default());
        check(&odin::Odin::default());
    }
}
