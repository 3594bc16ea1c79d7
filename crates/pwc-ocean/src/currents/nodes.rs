//! The horizontal nodes of a current field's grid: where they are, whether they are land, how
//! deep the sea floor is there. For the float's map (land, sea-floor shading) and its closest
//! approach to land (`min_distance_to_land_m`).
//!
//! Land: a CF z-level node with no current data at the surface at some time (the file's mask,
//! written as fill values), a ROMS rho point with mask_rho = 0. Sea floor at a node: the
//! deepest depth level with data at all times (CF z-level files carry no bathymetry, so the
//! floor lies between that level and the next), or the bathymetry h (ROMS).

use super::{CurrentField, OceanModel, Source};

/// One horizontal grid node.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GridNode {
    /// Grid position (X, Y in m on projected grids, lon/lat in deg otherwise).
    pub grid: [f64; 2],
    /// Longitude and latitude (deg).
    pub lonlat: [f64; 2],
    /// True on land.
    pub land: bool,
    /// Sea-floor depth (m, positive down); NaN on land.
    pub floor_m: f64,
}

impl OceanModel {
    /// Every horizontal node of the grid, row by row.
    pub fn nodes(&self) -> Vec<GridNode> {
        match &self.0 {
            Source::ZLevel(z) => {
                let nx = z.x.len();
                let mut out = Vec::with_capacity(nx * z.y.len());
                for (j, &y) in z.y.iter().enumerate() {
                    for (i, &x) in z.x.iter().enumerate() {
                        let k = z.kmax[j * nx + i];
                        let grid = [x, y];
                        out.push(GridNode {
                            grid,
                            lonlat: z.grid_to_lonlat(grid).unwrap_or([f64::NAN; 2]),
                            land: k < 0,
                            floor_m: if k < 0 {
                                f64::NAN
                            } else {
                                z.depths[k as usize]
                            },
                        });
                    }
                }
                out
            }
            Source::Roms(r) => (0..r.lon.len())
                .map(|n| {
                    let land = r.mask[n] < 0.5;
                    let lonlat = [r.lon[n], r.lat[n]];
                    GridNode {
                        grid: lonlat,
                        lonlat,
                        land,
                        floor_m: if land { f64::NAN } else { r.h[n] },
                    }
                })
                .collect(),
        }
    }

    /// The grid spacing (m, [`CurrentField::distance_m`]): the shorter side of the grid cell at
    /// the middle of the grid; NaN for a grid of one node.
    pub fn grid_spacing_m(&self) -> f64 {
        let (nx, ny, at) = match &self.0 {
            Source::ZLevel(z) => (z.x.len(), z.y.len(), None),
            Source::Roms(r) => (r.nx, r.ny, Some(r)),
        };
        if nx < 2 || ny < 2 {
            return f64::NAN;
        }
        let (i, j) = ((nx - 1) / 2, (ny - 1) / 2);
        let node = |i: usize, j: usize| match (&self.0, at) {
            (Source::ZLevel(z), _) => [z.x[i], z.y[j]],
            (_, Some(r)) => [r.lon[j * nx + i], r.lat[j * nx + i]],
            _ => unreachable!(),
        };
        let (c, e, n) = (node(i, j), node(i + 1, j), node(i, j + 1));
        self.distance_m(c, e).min(self.distance_m(c, n))
    }

    /// The least distance (m, [`CurrentField::distance_m`]) from any point of `track` (grid
    /// positions) to the centre of a land node ([`OceanModel::nodes`]); None if the grid has no
    /// land.
    pub fn min_distance_to_land_m(&self, track: &[[f64; 2]]) -> Option<f64> {
        let land: Vec<[f64; 2]> = self
            .nodes()
            .into_iter()
            .filter(|n| n.land)
            .map(|n| n.grid)
            .collect();
        if land.is_empty() {
            return None;
        }
        let d = track
            .iter()
            .flat_map(|&p| land.iter().map(move |&q| (p, q)))
            .map(|(p, q)| self.distance_m(p, q))
            .fold(f64::INFINITY, f64::min);
        Some(d)
    }
}
