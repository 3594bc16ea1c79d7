//! The float's reference planner (the paper's Section IV.B and its ref. \[22\]; spec `float.md`).
//!
//! Two levels, like the waypoint planner + low-level actuator-decision algorithm the paper
//! compares against:
//!
//! 1. **Waypoints by a graph search over the time-varying currents.** The graph is
//!    time-expanded: a node is a position reached at a decision time (every
//!    `decision_interval_s`), an edge is one candidate depth held for one interval
//!    (the position it leads to is simulated exactly, RK4 with `step_s`), so every edge costs one
//!    interval and the search runs layer by layer (Dijkstra on this DAG). Positions are merged
//!    per `cell_m` square cell (halved once if the goal is missed; the node closest
//!    to the cell centre is kept, its
//!    position stays exact, so the path found is an exact trajectory) and nodes that could not
//!    come back to the goal at the fastest current seen are pruned. The goal node is the
//!    position at the horizon closest to the goal; the waypoints are the path's positions at
//!    the decision times.
//!
//!    Why not the fastest-arrival A* of ref. \[22\]: on the shipped MET Norway currents a
//!    fastest-arrival route reaches the default goal after about 46 h, and from then on every
//!    depth carries the float away (at 170 m/h or more, no depth can hold it), so it misses by
//!    about 4 km at 72 h. With a fixed horizon the search must aim at the goal *at the
//!    horizon*, which the time-expanded search does.
//! 2. **Depth choice every decision interval**: among the candidate depths (the model's depth
//!    levels in the box and their midpoints, limited to depths above the local seafloor) the one
//!    whose predicted drift over the interval ends closest to the next waypoint; in the last
//!    interval, closest to the goal (the distance at the horizon is minimised).
//!
//! Both levels keep `floor_clearance_m` above the sea floor ([`depth_ceiling_m`], checked at every
//! RK4 step of a predicted drift) and never drift onto land (no current data there). Without
//! `cell_m` and `decision_interval_s` a problem gets them from [`derived_settings`] (tolerance,
//! horizon, grid spacing, current speed); [`FloatScenario::default`] keeps 1 km and 1 h.
//!
//! The output is a zero-order-hold [`Signal`] of depths ("depth", m) with knots every decision
//! interval on [0, horizon] (s), the track predicted by [`simulate`] and the final miss (m; grid
//! metres on projected grids). Like the paper's reference (45 switchings in 62 h) it switches
//! often: on the default scenario 47 switchings in 72 h, 174 m from the goal.

use crate::currents::{format_utc, parse_utc, CurrentField, GridKind, EARTH_RADIUS_M};
use crate::float::Float;
use pwc_core::error::{Error, Result};
use pwc_core::integrate::{simulate, Method};
use pwc_core::signal::Signal;

/// A float scenario: where and when it starts, where it must be at the horizon.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FloatScenario {
    /// Start position (lon, lat) in degrees.
    pub start_lonlat: [f64; 2],
    /// Goal position (lon, lat) in degrees.
    pub goal_lonlat: [f64; 2],
    /// Start time, ISO-8601 UTC ("2016-02-01T12:00:00Z"): t = 0 of the model.
    pub start_time: String,
    /// Horizon T (s).
    pub horizon_s: f64,
    /// Goal tolerance (m).
    pub tolerance_m: f64,
    /// Depth box (m, positive down).
    pub depth_min_m: f64,
    pub depth_max_m: f64,
    /// Planner decision interval (s).
    pub decision_interval_s: f64,
    /// Cell size (m) of the time-expanded search: one exact position is kept per cell and decision time.
    pub cell_m: f64,
    /// RK4 step (s) for the planner's predictions and the simulated track.
    pub step_s: f64,
    /// Least distance (m) kept above the sea floor: no candidate depth deeper than the local
    /// sea floor minus this, anywhere along a drift.
    pub floor_clearance_m: f64,
}

impl Default for FloatScenario {
    /// The spec's default: 2016-02-01 12:00 UTC at (10.637 E, 68.746 N), 72 h, goal
    /// (10.555 E, 68.886 N), tolerance 400 m, depths [0, 2000] m; decisions every hour, A* nodes
    /// 1 km apart, 10-minute RK4 steps.
    fn default() -> Self {
        FloatScenario {
            start_lonlat: [10.637, 68.746],
            goal_lonlat: [10.555, 68.886],
            start_time: "2016-02-01T12:00:00Z".into(),
            horizon_s: 72.0 * 3600.0,
            tolerance_m: 400.0,
            depth_min_m: 0.0,
            depth_max_m: 2000.0,
            decision_interval_s: 3600.0,
            cell_m: 1000.0,
            step_s: 600.0,
            floor_clearance_m: 0.0,
        }
    }
}

impl FloatScenario {
    /// Checks the numbers.
    pub fn check(&self) -> Result<()> {
        let pos = |v: f64, key: &str| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(Error::input(
                    key,
                    format!("must be a positive number, got {v}"),
                ))
            }
        };
        pos(self.horizon_s, "problem.horizon")?;
        pos(self.tolerance_m, "problem.tolerance_m")?;
        pos(self.decision_interval_s, "reference.decision_interval_s")?;
        pos(self.cell_m, "reference.cell_m")?;
        pos(self.step_s, "integrator.step_s")?;
        // Cells of less than a millimetre: their indices (position / cell) overflow and
        // every node falls into one cell (1e-20 m planned a route 13 km off, silently).
        if self.cell_m < MIN_CELL_M {
            return Err(Error::input(
                "reference.cell_m",
                format!("{:e} m: cells must be at least {MIN_CELL_M} m (the default is 2.5 problem.tolerance_m, at most 1 km)", self.cell_m),
            ));
        }
        let decisions = self.horizon_s / self.decision_interval_s;
        if decisions > MAX_DECISIONS as f64 {
            return Err(Error::input(
                "reference.decision_interval_s",
                format!(
                    "{:e} s makes {decisions:.3e} decisions over the horizon, more than {MAX_DECISIONS}: give a longer interval (the default: 10 min to 1 h)",
                    self.decision_interval_s
                ),
            ));
        }
        if !(self.floor_clearance_m.is_finite()
            && (0.0..=11_000.0).contains(&self.floor_clearance_m))
        {
            return Err(Error::input(
                "model.floor_clearance_m",
                format!(
                    "must be a distance of 0 .. 11000 m above the sea floor (the deepest ocean is 11 km), got {:?}",
                    self.floor_clearance_m
                ),
            ));
        }
        parse_utc(&self.start_time)?;
        Ok(())
    }

    /// Start time (UTC s since 1970).
    pub fn start_unix_s(&self) -> Result<f64> {
        parse_utc(&self.start_time)
    }
}

/// The cell size (m) and decision interval (s) a problem without `[reference] cell_m` and
/// `decision_interval_s` gets, derived from its goal tolerance (m), horizon (s), the currents'
/// grid spacing (m; NaN if unknown) and the fastest current at the start (m/s, all depths):
///
/// - cell size: 2.5 tolerances (the search keeps one exact position per cell and halves the
///   cells once if it misses the tolerance), at most a quarter of the grid spacing (inside a
///   grid cell the current is linear, so positions merged in a quarter cell see nearly the same
///   current) and at most 1 km;
/// - decision interval: the time the fastest current takes to carry the float 4 tolerances (one
///   decision then moves it a few tolerances, fine enough for the depth choice to aim inside the
///   goal circle), within [10 min, 1 h] and at most a sixth of the horizon, shortened so that the
///   intervals divide the horizon.
///
/// The default scenario (400 m, 72 h, 20 km grid) gets 1 km and 1 h, as before; a NorKyst-800m
/// case with a 30 m tolerance over 2 h, 75 m and 20 min.
pub fn derived_settings(
    tolerance_m: f64,
    horizon_s: f64,
    grid_spacing_m: f64,
    fastest_m_s: f64,
) -> (f64, f64) {
    let mut cell_m = (2.5 * tolerance_m).min(1000.0);
    if grid_spacing_m.is_finite() && grid_spacing_m > 0.0 {
        cell_m = cell_m.min(0.25 * grid_spacing_m);
    }
    let crossing_s = match fastest_m_s > 0.0 && fastest_m_s.is_finite() {
        true => 4.0 * tolerance_m / fastest_m_s,
        false => 3600.0,
    };
    let dt = crossing_s.clamp(600.0, 3600.0).min(horizon_s / 6.0);
    let n = (horizon_s / dt - 1e-9).ceil().max(1.0);
    (horizon_s / n, cell_m)
}

/// The fastest current (m/s) at grid position `p` at the float's t = 0 over `depths` (m) that
/// have data there; 0 if none.
pub fn fastest_current_m_s<C: CurrentField>(float: &Float<C>, p: [f64; 2], depths: &[f64]) -> f64 {
    depths
        .iter()
        .filter_map(|&z| float.currents.velocity(p, z, float.epoch_unix_s).ok())
        .map(|w| w[0].hypot(w[1]))
        .fold(0.0, f64::max)
}

/// The planner's result.
#[derive(Debug, Clone)]
pub struct FloatReference {
    /// The reference depth control u* (name "depth", m), knots every decision interval on [0, T] (s).
    pub depths: Signal,
    /// A* waypoints (state coordinates), the goal last.
    pub waypoints: Vec<[f64; 2]>,
    /// The same as (lon, lat) in degrees.
    pub waypoints_lonlat: Vec<[f64; 2]>,
    /// Nodes of the time-expanded search graph that were expanded.
    pub search_nodes: usize,
    /// Predicted track: times (s) and states, from RK4 with the scenario's step.
    pub track_t: Vec<f64>,
    pub track_x: Vec<[f64; 2]>,
    /// The track as (lon, lat) in degrees.
    pub track_lonlat: Vec<[f64; 2]>,
    /// Final state and position (lon, lat in deg).
    pub final_state: [f64; 2],
    pub final_lonlat: [f64; 2],
    /// Distance (m) from the final position to the goal (grid metres on projected grids).
    pub miss_m: f64,
    /// Number of depth switchings of `depths` (jumps by more than 1% of the depth range).
    pub switchings: usize,
    /// The scenario's goal tolerance (m) and whether `miss_m` is within it.
    pub tolerance_m: f64,
    pub reached: bool,
}

pub use crate::float::depth_ceiling_m;

/// RK4 drift from `p` at depth `z` (m) over [t, t + dt] (s from the epoch), steps <= `step` (s);
/// an error if a step ends where `z` is below the ceiling of [`depth_ceiling_m`] with
/// `clearance_m` (m) or on land.
fn drift<C: CurrentField>(
    float: &Float<C>,
    p: [f64; 2],
    z: f64,
    (t, dt): (f64, f64),
    step: f64,
    clearance_m: f64,
) -> Result<[f64; 2]> {
    let n = ((dt / step) - 1e-9).ceil().max(1.0) as usize;
    let h = dt / n as f64;
    let mut y = p;
    for s in 0..n {
        let ts = t + s as f64 * h;
        let k1 = float.drift(&y, z, ts)?;
        let k2 = float.drift(
            &[y[0] + 0.5 * h * k1[0], y[1] + 0.5 * h * k1[1]],
            z,
            ts + 0.5 * h,
        )?;
        let k3 = float.drift(
            &[y[0] + 0.5 * h * k2[0], y[1] + 0.5 * h * k2[1]],
            z,
            ts + 0.5 * h,
        )?;
        let k4 = float.drift(&[y[0] + h * k3[0], y[1] + h * k3[1]], z, ts + h)?;
        for i in 0..2 {
            y[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
        if z > depth_ceiling_m(&float.currents, y, clearance_m)? {
            return Err(Error::Model(format!(
                "planner: {z} m would be below the sea floor minus {clearance_m} m"
            )));
        }
    }
    Ok(y)
}

/// Candidate depths (m): the model's levels in the box, their midpoints and the box ends.
pub fn candidate_depths(levels: &[f64], lo: f64, hi: f64) -> Vec<f64> {
    let mut c: Vec<f64> = vec![lo, hi];
    for (k, &z) in levels.iter().enumerate() {
        c.push(z);
        if k + 1 < levels.len() {
            c.push(0.5 * (z + levels[k + 1]));
        }
    }
    c.retain(|&z| z >= lo - 1e-9 && z <= hi + 1e-9);
    c.sort_by(|a, b| a.partial_cmp(b).unwrap());
    c.dedup_by(|a, b| (*a - *b).abs() < 1e-6);
    c
}

/// Local east/north metres of a state relative to `origin` (projected: grid metres).
struct Frame {
    kind: GridKind,
    origin: [f64; 2],
    coslat: f64,
}

impl Frame {
    fn to_m(&self, p: [f64; 2]) -> [f64; 2] {
        match self.kind {
            GridKind::Projected => [p[0] - self.origin[0], p[1] - self.origin[1]],
            GridKind::LonLat => {
                let k = EARTH_RADIUS_M * std::f64::consts::PI / 180.0;
                [
                    (p[0] - self.origin[0]) * k * self.coslat,
                    (p[1] - self.origin[1]) * k,
                ]
            }
        }
    }
}

/// One node of the time-expanded search graph: an exact position reached at a decision time.
#[derive(Debug, Clone, Copy)]
struct Node {
    /// State (grid coordinates).
    p: [f64; 2],
    /// Index of the parent node in the previous layer (u32::MAX for the start).
    parent: u32,
}

/// What a planner error adds when the float is kept above the sea floor: that clearance may be
/// what leaves no depth.
fn clearance_hint(floor_clearance_m: f64) -> String {
    if floor_clearance_m > 0.0 {
        format!(
            " (model.floor_clearance_m = {floor_clearance_m} m keeps every depth that far above the sea floor: a smaller one leaves more depths)"
        )
    } else {
        String::new()
    }
}

/// The most graph nodes one search keeps (all layers): its memory (~50 bytes a node with the
/// cell maps) and its time (one drift per depth and node, ~65 us a node on the shipped
/// currents: ~2 min) stay bounded. Cells smaller than the drift's spread multiply the nodes by
/// the number of depths at every layer: on the default scenario 1 km cells keep 6.6e3 nodes
/// (0.4 s), 500 m 5.8e4 (3.6 s), 250 m 2.9e5 (19 s), 1 m would need ~8^72.
pub const MAX_SEARCH_NODES: usize = 2_000_000;

/// The smallest cell a search accepts (m).
pub const MIN_CELL_M: f64 = 1e-3;

/// The most decisions (graph layers) over a horizon: 10 000 (the default scenario has 72).
pub const MAX_DECISIONS: usize = 10_000;

/// The search's error when it passes [`MAX_SEARCH_NODES`] after `t_s` of the horizon.
fn too_many_nodes(sc: &FloatScenario, cell_m: f64, t_s: f64, layer: usize) -> Error {
    Error::input(
        "reference.cell_m",
        format!(
            "the planner's search passed {MAX_SEARCH_NODES} graph nodes after {:.1} h of the {:.1} h horizon ({layer} in the layer it was building) with cells of {cell_m} m: give a larger [reference] cell_m (without it, the cells are 2.5 problem.tolerance_m, at most 1 km), a longer reference.decision_interval_s or a shorter horizon",
            t_s / 3600.0,
            sc.horizon_s / 3600.0
        ),
    )
}

/// Time-expanded graph search (see the module doc): returns the waypoints, one per decision
/// time after the start (the last one the position at the horizon closest to the goal), and the
/// number of graph nodes expanded. Fails as bad input beyond [`MAX_SEARCH_NODES`].
fn search<C: CurrentField>(
    float: &Float<C>,
    start: [f64; 2],
    goal: [f64; 2],
    sc: &FloatScenario,
    depths: &[f64],
    cell_m: f64,
    progress: &dyn Fn(&str),
) -> Result<(Vec<[f64; 2]>, usize)> {
    let cur = &float.currents;
    let coslat = cur
        .grid_to_lonlat(start)
        .map(|ll| ll[1].to_radians().cos())
        .unwrap_or(1.0)
        .max(1e-3);
    let fr = Frame {
        kind: cur.grid_kind(),
        origin: start,
        coslat,
    };
    let n_dec = ((sc.horizon_s / sc.decision_interval_s) - 1e-9)
        .ceil()
        .max(1.0) as usize;
    let mut layers: Vec<Vec<Node>> = vec![vec![Node {
        p: start,
        parent: u32::MAX,
    }]];
    let mut vmax: f64 = 0.0;
    let mut expanded = 0usize;
    // Nodes in the layers so far.
    let mut kept = 1usize;
    let mut best_final: Option<(f64, u32, f64, [f64; 2])> = None;
    for k in 0..n_dec {
        let t = k as f64 * sc.decision_interval_s;
        let dt = (sc.horizon_s - t).min(sc.decision_interval_s);
        let t_next = t + dt;
        let last = k + 1 == n_dec;
        let mut cells: std::collections::HashMap<(i64, i64), usize> =
            std::collections::HashMap::new();
        let mut next: Vec<Node> = vec![];
        for (idx, node) in layers[k].iter().enumerate() {
            let Ok(floor) = depth_ceiling_m(cur, node.p, sc.floor_clearance_m) else {
                continue;
            };
            expanded += 1;
            for &z in depths.iter().filter(|&&z| z <= floor) {
                let Ok(q) = drift(float, node.p, z, (t, dt), sc.step_s, sc.floor_clearance_m)
                else {
                    continue;
                };
                let step = cur.distance_m(node.p, q);
                vmax = vmax.max(step / dt);
                let dg = cur.distance_m(q, goal);
                if last {
                    if best_final.is_none_or(|b| dg < b.0) {
                        best_final = Some((dg, idx as u32, z, q));
                    }
                    continue;
                }
                let m = fr.to_m(q);
                let key = (
                    (m[0] / cell_m).floor() as i64,
                    (m[1] / cell_m).floor() as i64,
                );
                let centre = [(key.0 as f64 + 0.5) * cell_m, (key.1 as f64 + 0.5) * cell_m];
                let off = (m[0] - centre[0]).powi(2) + (m[1] - centre[1]).powi(2);
                let cand = Node {
                    p: q,
                    parent: idx as u32,
                };
                match cells.get(&key) {
                    Some(&j) => {
                        let mj = fr.to_m(next[j].p);
                        if off < (mj[0] - centre[0]).powi(2) + (mj[1] - centre[1]).powi(2) {
                            next[j] = cand;
                        }
                    }
                    None => {
                        if kept + next.len() >= MAX_SEARCH_NODES {
                            return Err(too_many_nodes(sc, cell_m, t_next, next.len()));
                        }
                        cells.insert(key, next.len());
                        next.push(cand);
                    }
                }
            }
        }
        if !last {
            // Prune what cannot come back to the goal by the horizon at the fastest drift seen
            // (with a margin), but never everything: then keep the nodes closest to the goal.
            let bound = 1.5 * vmax * (sc.horizon_s - t_next) + 2.0 * cell_m;
            let dgs: Vec<f64> = next.iter().map(|n| cur.distance_m(n.p, goal)).collect();
            if dgs.iter().any(|&d| d <= bound) {
                next = next
                    .into_iter()
                    .zip(&dgs)
                    .filter(|(_, &d)| d <= bound)
                    .map(|(n, _)| n)
                    .collect();
            } else if next.len() > 64 {
                let mut order: Vec<usize> = (0..next.len()).collect();
                order.sort_by(|&a, &b| dgs[a].total_cmp(&dgs[b]));
                next = order[..64].iter().map(|&i| next[i]).collect();
            }
            if next.is_empty() {
                return Err(Error::Model(format!(
                    "planner: no depth schedule keeps the float in the ocean data after {:.0} h ({}){}",
                    t_next / 3600.0,
                    format_utc(float.epoch_unix_s + t_next),
                    clearance_hint(sc.floor_clearance_m)
                )));
            }
            if k % 12 == 11 {
                progress(&format!(
                    "planner: search at {:.0} h of {:.0} h, {} reachable cells",
                    t_next / 3600.0,
                    sc.horizon_s / 3600.0,
                    next.len()
                ));
            }
            kept += next.len();
            layers.push(next);
        }
    }
    let Some((_, mut idx, _, qf)) = best_final else {
        return Err(Error::Model(format!(
            "planner: no depth schedule stays in the ocean data until the horizon{}",
            clearance_hint(sc.floor_clearance_m)
        )));
    };
    let mut wps = vec![qf];
    for k in (1..n_dec).rev() {
        let node = layers[k][idx as usize];
        wps.push(node.p);
        idx = node.parent;
    }
    wps.reverse();
    Ok((wps, expanded))
}

/// Plans a reference depth control for `float` from state `start` to state `goal` over the
/// scenario's horizon (see the module doc). `progress` receives one-line status messages.
pub fn plan<C: CurrentField>(
    float: &Float<C>,
    start: [f64; 2],
    goal: [f64; 2],
    sc: &FloatScenario,
    progress: &dyn Fn(&str),
) -> Result<FloatReference> {
    sc.check()?;
    let cur = &float.currents;
    // The start and the goal must be in the ocean data (not on land, not outside the grid).
    for (field, p) in [("problem.start", start), ("problem.goal", goal)] {
        cur.deepest_valid_depth(p).map_err(|e| {
            Error::input(
                field,
                format!("{e}: choose a position at sea inside the current file"),
            )
        })?;
    }
    let depths = candidate_depths(
        &cur.depth_levels(),
        float.depth_min_m.max(sc.depth_min_m),
        float.depth_max_m.min(sc.depth_max_m),
    );
    if depths.is_empty() {
        return Err(Error::input(
            "control.lower/upper",
            "no model depth level inside the depth box",
        ));
    }
    let dist = |a: [f64; 2], b: [f64; 2]| cur.distance_m(a, b);
    // The search, refined once with cells half as large if it misses the tolerance.
    let mut found: Option<(Vec<[f64; 2]>, usize)> = None;
    for cell_m in [sc.cell_m, 0.5 * sc.cell_m] {
        progress(&format!(
            "planner: graph search over {} depths, cells {:.2} km",
            depths.len(),
            cell_m / 1e3
        ));
        let (w, n) = match search(float, start, goal, sc, &depths, cell_m, progress) {
            Ok(searched) => searched,
            // The refinement only improves on a route found already: where it fails (beyond
            // MAX_SEARCH_NODES, with cells the user never gave), the first route stands.
            Err(e) if found.is_some() => {
                progress(&format!(
                    "planner: the search with half the cells stopped ({e}); the first route stands"
                ));
                break;
            }
            Err(e) => return Err(e),
        };
        let miss = dist(*w.last().unwrap(), goal);
        progress(&format!(
            "planner: {} waypoints from {n} graph nodes, predicted miss {miss:.0} m",
            w.len()
        ));
        let better = found
            .as_ref()
            .is_none_or(|(fw, _)| miss < dist(*fw.last().unwrap(), goal));
        if better {
            found = Some((w, n));
        }
        if miss <= sc.tolerance_m {
            break;
        }
    }
    let (wps, expanded) = found.expect("at least one search ran");
    // Low level: every interval the depth whose drift ends closest to the next waypoint (the
    // goal in the last interval).
    let n_dec = wps.len();
    let mut knots = Vec::with_capacity(n_dec + 1);
    let mut values = Vec::with_capacity(n_dec);
    let mut p = start;
    for (d, &w) in wps.iter().enumerate() {
        let t = d as f64 * sc.decision_interval_s;
        let dt = (sc.horizon_s - t).min(sc.decision_interval_s);
        let target = if d + 1 == n_dec { goal } else { w };
        let floor_here = depth_ceiling_m(cur, p, sc.floor_clearance_m)?;
        let mut best: Option<(f64, f64, [f64; 2])> = None;
        for &z in depths.iter().filter(|&&z| z <= floor_here) {
            if let Ok(q) = drift(float, p, z, (t, dt), sc.step_s, sc.floor_clearance_m) {
                let s = dist(q, target);
                if best.is_none_or(|b| s < b.1) {
                    best = Some((z, s, q));
                }
            }
        }
        let Some((z, _, q)) = best else {
            let ll = cur.grid_to_lonlat(p).unwrap_or([f64::NAN; 2]);
            return Err(Error::Model(format!(
                "planner: no depth has ocean data for the next {:.0} s at lon {:.4} E, lat {:.4} N, {}",
                dt,
                ll[0],
                ll[1],
                format_utc(float.epoch_unix_s + t)
            )));
        };
        p = q;
        knots.push(t);
        values.push(vec![z]);
    }
    knots.push(sc.horizon_s);
    let signal = Signal::new(vec!["depth".into()], knots, values)?;
    let tr = simulate(
        float,
        &start,
        &signal,
        sc.horizon_s,
        Method::Rk4 { step_s: sc.step_s },
    )?;
    let xf = tr.final_state();
    let final_state = [xf[0], xf[1]];
    let (lo, hi) = (float.depth_min_m, float.depth_max_m);
    let switchings = signal.switchings(&[lo], &[hi]).len();
    let miss_m = dist(final_state, goal);
    progress(&format!(
        "planner: {switchings} switchings, final miss {miss_m:.0} m ({})",
        cur.distance_kind()
    ));
    Ok(FloatReference {
        waypoints_lonlat: wps
            .iter()
            .map(|&w| cur.grid_to_lonlat(w).unwrap_or([f64::NAN; 2]))
            .collect(),
        waypoints: wps,
        search_nodes: expanded,
        track_t: tr.t.clone(),
        track_x: tr.x.iter().map(|x| [x[0], x[1]]).collect(),
        track_lonlat: tr
            .x
            .iter()
            .map(|x| cur.grid_to_lonlat([x[0], x[1]]))
            .collect::<Result<Vec<_>>>()?,
        final_state,
        final_lonlat: cur.grid_to_lonlat(final_state)?,
        miss_m,
        switchings,
        depths: signal,
        tolerance_m: sc.tolerance_m,
        reached: miss_m <= sc.tolerance_m,
    })
}

/// Builds the float model over `currents` and its planner reference for the scenario.
pub fn build<C: CurrentField>(
    sc: &FloatScenario,
    currents: C,
    progress: &dyn Fn(&str),
) -> Result<(Float<C>, FloatReference)> {
    sc.check()?;
    let float = Float::with_depths(currents, sc.start_unix_s()?, sc.depth_min_m, sc.depth_max_m)?;
    let (t0, t1) = float.currents.time_span();
    let end = float.epoch_unix_s + sc.horizon_s;
    if end > t1 || float.epoch_unix_s < t0 {
        return Err(Error::input(
            "problem.horizon",
            format!(
                "the scenario runs {} .. {}, the currents cover {} .. {}",
                sc.start_time,
                format_utc(end),
                format_utc(t0),
                format_utc(t1)
            ),
        ));
    }
    let start = float
        .currents
        .lonlat_to_grid(sc.start_lonlat)
        .map_err(|e| Error::input("problem.start", e.to_string()))?;
    let goal = float
        .currents
        .lonlat_to_grid(sc.goal_lonlat)
        .map_err(|e| Error::input("problem.goal", e.to_string()))?;
    let reference = plan(&float, start, goal, sc, progress)?;
    Ok((float, reference))
}
