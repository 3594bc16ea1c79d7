//! The models a problem file can name: the core's built-ins (re-exported: [`Linear`],
//! [`Pendulum`], [`odin`], [`expr`]), the float of `pwc-ocean` ([`float`]), and
//! [`AnyModel`]: every model a problem file can name, behind one type that implements
//! [`System`] by delegation (static dispatch through a `match`, so `rhs` stays generic over the
//! scalar and dual-number Jacobians work unchanged).
//!
//! Adding a variant is a three-line change: one line in the `any_model!` list below, one `use`,
//! and one arm in `crate::problem::build_model`.

pub use pwc_core::models::*;
pub use pwc_ocean::float;

use crate::error::Result;
use crate::system::{Quantity, Scalar, System};
use expr::ExprModel;

macro_rules! any_model {
    ($($variant:ident($ty:ty)),* $(,)?) => {
        /// One of the models a problem file can name.
        #[derive(Debug, Clone)]
        #[allow(clippy::large_enum_variant)] // built once per run; boxing buys nothing
        pub enum AnyModel {
            $($variant($ty),)*
        }

        $(impl From<$ty> for AnyModel {
            fn from(m: $ty) -> Self {
                AnyModel::$variant(m)
            }
        })*

        impl System for AnyModel {
            fn name(&self) -> String {
                match self { $(AnyModel::$variant(m) => m.name(),)* }
            }
            fn states(&self) -> Vec<Quantity> {
                match self { $(AnyModel::$variant(m) => m.states(),)* }
            }
            fn controls(&self) -> Vec<Quantity> {
                match self { $(AnyModel::$variant(m) => m.controls(),)* }
            }
            fn control_bounds(&self) -> (Vec<f64>, Vec<f64>) {
                match self { $(AnyModel::$variant(m) => m.control_bounds(),)* }
            }
            #[inline]
            fn rhs<D: Scalar>(&self, x: &[D], u: &[D], t: f64, dx: &mut [D]) -> Result<()> {
                match self { $(AnyModel::$variant(m) => m.rhs(x, u, t, dx),)* }
            }
            fn rhs_controls(
                &self,
                x: &[f64],
                controls: &[f64],
                t: f64,
                out: &mut [f64],
                has_value: &mut [bool],
            ) {
                match self { $(AnyModel::$variant(m) => m.rhs_controls(x, controls, t, out, has_value),)* }
            }
            fn is_control_affine(&self) -> bool {
                match self { $(AnyModel::$variant(m) => m.is_control_affine(),)* }
            }
            fn interval_exact(&self) -> bool {
                match self { $(AnyModel::$variant(m) => m.interval_exact(),)* }
            }
            fn rate_limits(&self) -> Option<crate::system::RateLimits> {
                match self { $(AnyModel::$variant(m) => m.rate_limits(),)* }
            }
            fn control_ceiling(&self, x: &[f64], t: f64) -> Option<Result<Vec<f64>>> {
                match self { $(AnyModel::$variant(m) => m.control_ceiling(x, t),)* }
            }
            fn lti_matrices(&self) -> Option<(&nalgebra::DMatrix<f64>, &nalgebra::DMatrix<f64>)> {
                match self { $(AnyModel::$variant(m) => m.lti_matrices(),)* }
            }
            fn states_absent_from_rhs(&self) -> Vec<usize> {
                match self { $(AnyModel::$variant(m) => m.states_absent_from_rhs(),)* }
            }
            fn constant_input_matrix(&self) -> Option<nalgebra::DMatrix<f64>> {
                match self { $(AnyModel::$variant(m) => m.constant_input_matrix(),)* }
            }
            fn n_states(&self) -> usize {
                match self { $(AnyModel::$variant(m) => m.n_states(),)* }
            }
            fn n_controls(&self) -> usize {
                match self { $(AnyModel::$variant(m) => m.n_controls(),)* }
            }
        }
    };
}

any_model!(
    Linear(Linear),
    Pendulum(Pendulum),
    Expr(ExprModel),
    Odin(odin::Odin),
    Float(float::Float),
    FloatPerturbed(float::Float<pwc_ocean::perturb::Perturbed<pwc_ocean::currents::OceanModel>>),
);

/// The float's geography, for either float variant (plain or with generated forecast errors).
macro_rules! with_float {
    ($self:ident, $f:ident => $e:expr) => {
        match $self {
            AnyModel::Float($f) => Some($e),
            AnyModel::FloatPerturbed($f) => Some($e),
            _ => None,
        }
    };
}

impl AnyModel {
    /// Float only: (lon, lat) in degrees of a state; None for other models.
    pub fn lonlat_of_state(&self, x: &[f64]) -> Option<Result<[f64; 2]>> {
        with_float!(self, f => f.lonlat_of_state(x))
    }
    /// Float only: the state of a (lon, lat) position (deg).
    pub fn state_of_lonlat(&self, lonlat: [f64; 2]) -> Option<Result<Vec<f64>>> {
        with_float!(self, f => f.state_of_lonlat(lonlat))
    }
    /// Float only: distance (m) from a state to a (lon, lat) goal.
    pub fn miss_m(&self, x: &[f64], goal_lonlat: [f64; 2]) -> Option<Result<f64>> {
        with_float!(self, f => f.miss_m(x, goal_lonlat))
    }
    /// Float only: the least clearance (m) above the sea floor along `tr` flown under the
    /// commanded depths `u` ([`float::Float::min_clearance_m`]).
    pub fn min_clearance_m(
        &self,
        u: &pwc_core::signal::Signal,
        tr: &pwc_core::integrate::Trajectory,
    ) -> Option<Result<f64>> {
        with_float!(self, f => f.min_clearance_m(u, tr))
    }
    /// Float only: metres per state unit along each state axis near (lon, lat) (1 on projected
    /// grids; the local metres per degree on lon/lat grids), so that errors of members on
    /// different grids are comparable.
    pub fn metres_per_state_unit(&self, lonlat: [f64; 2]) -> Option<[f64; 2]> {
        use pwc_ocean::currents::{CurrentField, GridKind};
        let kind = with_float!(self, f => f.currents.grid_kind())?;
        Some(match kind {
            GridKind::Projected => [1.0, 1.0],
            GridKind::LonLat => {
                let k = pwc_ocean::currents::EARTH_RADIUS_M * std::f64::consts::PI / 180.0;
                [k * lonlat[1].to_radians().cos(), k]
            }
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// [`AnyModel`] passes on the structure its models declare (a model run through the CLI or
    /// Python integrates the same sensitivity directions as the library's: ODIN 17, not 20).
    #[test]
    fn any_model_passes_on_the_structure_declarations() {
        fn same<S: System + Clone + Into<AnyModel>>(m: S) {
            let any: AnyModel = m.clone().into();
            assert_eq!(any.states_absent_from_rhs(), m.states_absent_from_rhs());
            assert_eq!(any.constant_input_matrix(), m.constant_input_matrix());
            assert_eq!(
                (any.n_states(), any.n_controls()),
                (m.n_states(), m.n_controls())
            );
        }
        same(odin::Odin::default());
        same(Pendulum::default());
        same(Linear::double_integrator());
        assert_eq!(
            AnyModel::from(odin::Odin::default()).states_absent_from_rhs(),
            vec![0, 1, 2]
        );
    }
}
