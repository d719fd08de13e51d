//! Guidance trajectories (paper 3.1.4): Dijkstra from the agent to frontier points with the
//! paper's cost `C(n) = C(n - 1) + dL + Omega(n)`, `Omega(n) = w exp(2 (d_s - d(n)))` when
//! `d(n) < d_s` (else 0), `d(n)` = distance from cell `n` to the nearest obstacle cell (the exact
//! EDT, in cells), `{dL, d_s, w} = {4, 10, 5}` in map cells.
//!
//! Reading: the search moves between 8-connected cells; `dL` is charged per unit of step length,
//! so a diagonal step costs `sqrt(2) dL` (with a flat `dL` per step diagonal zig-zags would be as
//! cheap as straight lines and the path would follow the Chebyshev metric). `Omega` is charged
//! for the cell entered. Ties pop in order of (cost, cell index), so results are deterministic.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use thiserror::Error;

use crate::edt::distance_transform_cells;
use crate::frontiers::Cell;
use crate::grid::{Grid, GridError};

/// The paper's guidance trajectory parameters, in map cells.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrajectoryConfig {
    /// dL: cost per cell of step length (paper: 4).
    pub step_cost: f64,
    /// d_s: the penalty acts closer than this to an obstacle (paper: 10 cells).
    pub safety_distance_cells: f64,
    /// w: the penalty's weight (paper: 5).
    pub penalty_weight: f64,
}

impl Default for TrajectoryConfig {
    fn default() -> Self {
        Self { step_cost: 4.0, safety_distance_cells: 10.0, penalty_weight: 5.0 }
    }
}

#[derive(Debug, Error)]
pub enum TrajectoryError {
    #[error("trajectory config field {field} is invalid: {why}")]
    Config { field: &'static str, why: String },
    #[error("{what} cell ({row}, {col}) is outside the map or not passable")]
    NotPassable { what: &'static str, row: usize, col: usize },
    #[error("no passable path from ({}, {}) to ({}, {})", from.0, from.1, to.0, to.1)]
    Unreachable { from: Cell, to: Cell },
    #[error("clearance is negative or NaN at cell ({row}, {col})")]
    BadClearance { row: usize, col: usize },
    #[error(transparent)]
    Grid(#[from] GridError),
}

impl TrajectoryConfig {
    pub fn validate(&self) -> Result<(), TrajectoryError> {
        for (field, v) in [("step_cost", self.step_cost), ("safety_distance_cells", self.safety_distance_cells), ("penalty_weight", self.penalty_weight)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(TrajectoryError::Config { field, why: format!("{v} must be finite and >= 0") });
            }
        }
        if self.safety_distance_cells > 300.0 {
            return Err(TrajectoryError::Config { field: "safety_distance_cells", why: format!("{} overflows exp(2 d_s)", self.safety_distance_cells) });
        }
        Ok(())
    }

    /// Omega for a cell at `clearance_cells` from the nearest obstacle.
    #[must_use]
    pub fn penalty(&self, clearance_cells: f64) -> f64 {
        if clearance_cells < self.safety_distance_cells { self.penalty_weight * (2.0 * (self.safety_distance_cells - clearance_cells)).exp() } else { 0.0 }
    }
}

/// `d(n)`: distance in cells from each cell to the nearest obstacle cell (0 on obstacles).
#[must_use]
pub fn clearance_cells(obstacles: &Grid<bool>) -> Grid<f64> {
    distance_transform_cells(&obstacles.map(|&o| !o))
}

/// A guidance trajectory.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    /// Cells from the start to the goal, both included.
    pub cells: Vec<Cell>,
    /// Accumulated cost `C` at the goal.
    pub cost: f64,
    /// Euclidean length of the cell path, in cells.
    pub length_cells: f64,
    /// The smallest clearance `d(n)` along the path, in cells.
    pub min_clearance_cells: f64,
}

impl Trajectory {
    /// How far (radians, 0 to pi) an agent heading `heading_rad` (the grid angle
    /// `atan2(d_row, d_col)`) must turn to set off along the trajectory: the angle between its
    /// heading and the direction from the first cell to the first cell at least `lead_cells`
    /// from it (the last cell on a shorter trajectory). 0 for a trajectory of one cell.
    #[must_use]
    pub fn initial_turn_rad(&self, heading_rad: f64, lead_cells: f64) -> f64 {
        let (Some(&start), Some(&last)) = (self.cells.first(), self.cells.last()) else { return 0.0 };
        let dist = |c: Cell| (c.0 as f64 - start.0 as f64).hypot(c.1 as f64 - start.1 as f64);
        let to = self.cells.iter().copied().find(|&c| dist(c) >= lead_cells).unwrap_or(last);
        if to == start || !heading_rad.is_finite() {
            return 0.0;
        }
        let angle = (to.0 as f64 - start.0 as f64).atan2(to.1 as f64 - start.1 as f64);
        crate::local_planner::wrap_pi(angle - heading_rad).abs()
    }
}

#[derive(Clone, Copy, PartialEq)]
struct Node(f64, usize);
impl Eq for Node {}
impl PartialOrd for Node {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Node {
    fn cmp(&self, o: &Self) -> Ordering {
        o.0.total_cmp(&self.0).then(o.1.cmp(&self.1))
    }
}

/// Guidance trajectories from `start` to each of `goals` over `passable` cells, with `clearance`
/// from [`clearance_cells`]: one Dijkstra for all goals. `None` for a goal no path reaches;
/// an error when the start or a goal is not passable.
pub fn guidance_trajectories(
    passable: &Grid<bool>,
    clearance: &Grid<f64>,
    start: Cell,
    goals: &[Cell],
    config: &TrajectoryConfig,
) -> Result<Vec<Option<Trajectory>>, TrajectoryError> {
    search(passable, clearance, start, goals, config, false)
}

/// Dijkstra (`guided = false`) or, for a single goal, A* with the admissible and consistent
/// heuristic `dL` x octile distance to the goal (`Omega >= 0`), which finds a path of the same
/// (least) cost while expanding far fewer cells.
fn search(
    passable: &Grid<bool>,
    clearance: &Grid<f64>,
    start: Cell,
    goals: &[Cell],
    config: &TrajectoryConfig,
    guided: bool,
) -> Result<Vec<Option<Trajectory>>, TrajectoryError> {
    config.validate()?;
    passable.check_same_shape(clearance, "clearance")?;
    let (w, h) = (passable.width(), passable.height());
    let is_passable = |what: &'static str, c: Cell| {
        if passable.get(c.0, c.1).copied().unwrap_or(false) { Ok(c.0 * w + c.1) } else { Err(TrajectoryError::NotPassable { what, row: c.0, col: c.1 }) }
    };
    let s = is_passable("start", start)?;
    let goal_index: Vec<usize> = goals.iter().map(|&g| is_passable("goal", g)).collect::<Result<_, _>>()?;
    if let Some(i) = clearance.as_slice().iter().position(|d| !(*d >= 0.0)) {
        return Err(TrajectoryError::BadClearance { row: i / w, col: i % w });
    }
    let pass = passable.as_slice();
    let d = clearance.as_slice();
    let target = if guided && goal_index.len() == 1 { Some((goal_index[0] / w, goal_index[0] % w)) } else { None };
    let heuristic = |k: usize| {
        target.map_or(0.0, |(gr, gc)| {
            let (dr, dc) = ((k / w).abs_diff(gr) as f64, (k % w).abs_diff(gc) as f64);
            config.step_cost * (dr.max(dc) + (std::f64::consts::SQRT_2 - 1.0) * dr.min(dc))
        })
    };
    let mut cost = vec![f64::INFINITY; w * h];
    let mut parent = vec![usize::MAX; w * h];
    let mut done = vec![false; w * h];
    let mut is_goal = vec![false; w * h];
    for &g in &goal_index {
        is_goal[g] = true;
    }
    let mut goals_left = goal_index.iter().filter(|&&g| g != s).collect::<std::collections::BTreeSet<_>>().len();
    let mut heap = BinaryHeap::new();
    cost[s] = 0.0;
    if goals_left == 0 {
        done[s] = true;
    } else {
        heap.push(Node(heuristic(s), s));
    }
    let diagonal = std::f64::consts::SQRT_2;
    while let Some(Node(_, k)) = heap.pop() {
        if done[k] {
            continue;
        }
        done[k] = true;
        let c = cost[k];
        if is_goal[k] && k != s {
            goals_left -= 1;
            if goals_left == 0 {
                break;
            }
        }
        let (row, col) = (k / w, k % w);
        for (dr, dc) in [(-1_isize, -1_isize), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)] {
            let (r, cc) = (row as isize + dr, col as isize + dc);
            if r < 0 || cc < 0 || r as usize >= h || cc as usize >= w {
                continue;
            }
            let n = r as usize * w + cc as usize;
            if !pass[n] || done[n] {
                continue;
            }
            let step = if dr != 0 && dc != 0 { diagonal } else { 1.0 };
            let next = c + config.step_cost * step + config.penalty(d[n]);
            if next < cost[n] {
                cost[n] = next;
                parent[n] = k;
                heap.push(Node(next + heuristic(n), n));
            }
        }
    }
    Ok(goal_index
        .iter()
        .map(|&g| {
            if !done[g] {
                return None;
            }
            let mut path = vec![g];
            let mut k = g;
            while k != s {
                k = parent[k];
                path.push(k);
            }
            path.reverse();
            let length_cells = path
                .windows(2)
                .map(|p| {
                    let (a, b) = ((p[0] / w, p[0] % w), (p[1] / w, p[1] % w));
                    if a.0 != b.0 && a.1 != b.1 { diagonal } else { 1.0 }
                })
                .sum();
            let min_clearance_cells = path.iter().map(|&k| d[k]).fold(f64::INFINITY, f64::min);
            Some(Trajectory { cells: path.iter().map(|&k| (k / w, k % w)).collect(), cost: cost[g], length_cells, min_clearance_cells })
        })
        .collect())
}

/// One guidance trajectory (A*, same least cost as Dijkstra); [`TrajectoryError::Unreachable`]
/// when no path exists.
pub fn guidance_trajectory(
    passable: &Grid<bool>,
    clearance: &Grid<f64>,
    start: Cell,
    goal: Cell,
    config: &TrajectoryConfig,
) -> Result<Trajectory, TrajectoryError> {
    search(passable, clearance, start, &[goal], config, true)?.pop().flatten().ok_or(TrajectoryError::Unreachable { from: start, to: goal })
}
