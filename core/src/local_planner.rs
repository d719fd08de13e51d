//! The L3MVN / SemExp-style FMM local planner (REFERENCE section 3): from an obstacle map, a
//! goal map and the agent pose to one discrete action.
//!
//! Per call:
//! 1. collision marking: when the previous action was [`Action::Forward`] and the agent moved
//!    less than `collision_threshold_m`, cells ahead of the previous pose are marked blocked
//!    (SemExp's rule: `collision_length_cells` rows starting `collision_buffer_cells` ahead, a
//!    band `width` cells wide across the heading; `width` starts at 1 and grows by 2 per
//!    consecutive collision without any motion, up to `collision_max_width_cells`);
//! 2. traversable = not (obstacles or blocked cells dilated by a disk of
//!    `obstacle_dilation_cells`), with the agent's 3 x 3 cells forced traversable (SemExp);
//!    when that cuts the agent off from a goal in open space, thinner dilations down to none
//!    (`relax_dilation_when_enclosed`, gsnav's);
//!    goal = goal dilated by a disk of `goal_dilation_cells`; distance = second-order FMM in
//!    cells from the goal through traversable cells, unreached cells = max + 1 (as
//!    [`crate::fmm::planner_distance_cells`]); by default the march stops once it reaches the
//!    agent's cell (`march_until_agent`), which changes no action;
//! 3. stop when the distance at the agent's cell is below `stop_distance_cells` (SemExp:
//!    25 cm = 5 cells); SemExp's max + 1 rule reads 1 at an unreached agent when nothing but
//!    the goal was reached, a stop metres from the goal, so for object targets
//!    [`LocalPlanner::plan_toward`] widens the goal until the agent reaches it (or reports
//!    [`PlannerError::Unreachable`]);
//! 4. short-term goal = the cell of smallest distance among the agent's cell and the ring of
//!    cells whose centres lie at `(ring - 1, ring]` cells from the agent (SemExp's `get_mask`;
//!    cells off the map count as the maximum; ties keep the agent's cell, then the first ring
//!    cell in row-major order; when the agent's cell wins, the agent turns left);
//! 5. heading error = angle to the short-term goal minus the heading; turn when its size
//!    exceeds half of `turn_angle_deg`, else forward.
//!
//! Frame: positions are grid-world metres (`Grid::cell_at_m`: `x` along columns, `y` along
//! rows); headings are the grid angle `atan2(d_row, d_col)`. For a grid drawn with row 0 at the
//! top that is a top-down view seen from above and not mirrored (the exploration map is one),
//! turning left (counterclockwise seen from above) decreases the grid angle, so a positive heading
//! error (goal at a larger grid angle) means [`Action::TurnRight`].

use thiserror::Error;

use crate::fmm::{FmmError, distance_from_sources, distance_from_sources_until};
use crate::frontiers::{Cell, MAX_RADIUS_CELLS};
use crate::grid::{CellWindow, Grid, GridError};
use crate::morphology::dilate_disk;

/// The longest straight walk `lookahead_steps` may plan (each plan is costed per step).
pub const MAX_LOOKAHEAD_STEPS: u32 = 64;

/// Growth step of the goal disk in [`LocalPlanner::plan_toward`] (cells).
pub const WIDEN_STEP_CELLS: usize = 2;

pub use crate::action::Action;

/// Local planner parameters (L3MVN / SemExp defaults at 5 cm cells).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LocalPlannerConfig {
    /// Obstacles grow by a disk of this radius (L3MVN: 3 cells).
    pub obstacle_dilation_cells: usize,
    /// The goal grows by a disk of this radius (L3MVN: 10 cells).
    pub goal_dilation_cells: usize,
    /// Radius of the short-term goal ring (L3MVN: 5 cells = 25 cm).
    pub step_ring_cells: f64,
    /// The agent's turn angle (paper and Habitat: 30 deg).
    pub turn_angle_deg: f64,
    /// A forward step that moves less than this is a collision (10 cm).
    pub collision_threshold_m: f64,
    /// Blocked cells start this many cells ahead of the agent (SemExp: 4).
    pub collision_buffer_cells: usize,
    /// Rows of blocked cells marked per collision (SemExp: 2).
    pub collision_length_cells: usize,
    /// Largest width of the blocked band (SemExp: 5).
    pub collision_max_width_cells: usize,
    /// Stop when the distance to the dilated goal is below this (SemExp: 5 cells = 25 cm).
    pub stop_distance_cells: f64,
    /// March only inside the bounding box of the obstacles, the goal and the agent grown by this
    /// many cells (`None`: the whole map). Paths that leave everything seen by more than this
    /// are not considered; the field outside the box reads as unreachable. gsnav's choice: on a
    /// 30 m map the whole-map march is most of a step's time while the observed house is small.
    pub fmm_margin_cells: Option<usize>,
    /// Stop the march once it reaches the agent's cell (`false`: march the whole box). The
    /// action is the same either way: only cells nearer the goal than the agent can be the
    /// short-term goal, and the march reaches all of them first (a test checks the actions on
    /// random maps). The field beyond the agent's distance then reads as unreachable, so a
    /// viewer that wants the whole field sets this to `false`. gsnav's choice: the agent is
    /// usually far nearer the goal than the box's far side, and the march is most of the step.
    pub march_until_agent: bool,
    /// How far the navigator lets [`LocalPlanner::plan_toward`] grow an object target's goal
    /// disk when the agent cannot reach the configured one (cells; 18 = 0.9 m: the stop point
    /// stays inside the 1 m around the object where Habitat's view points lie). gsnav's value.
    pub target_widen_cells: usize,
    /// When the dilated obstacles cut the agent off from a goal in open space (the march from
    /// the goal gets at least `step_ring_cells` beyond its disk; an enclosed goal keeps SemExp's
    /// rule), plan with thinner dilations, down to none, the first that connects them winning
    /// (gsnav's choice). SemExp forces only
    /// the agent's 3 x 3 cells open: an agent behind a gap the splat blur and the dilation close
    /// (about 40 cm on the map, which the undilated guidance trajectory passes) turned in place
    /// for the rest of the episode.
    pub relax_dilation_when_enclosed: bool,
    /// Keep going forward while the heading error is at most this (deg) and a step of
    /// `step_ring_cells` straight ahead lands on a reachable cell at least 0.9 `cos(error)` of
    /// a step nearer the goal. 0, the default (anything up to half of `turn_angle_deg`), is
    /// SemExp's rule: forward only within half a turn. With 30 deg turns the path's direction often
    /// falls between two headings, and SemExp's rule then alternates left and right turns. An
    /// option, not the default: it helps the random planner, not the prior (docs/configuration.md).
    pub forward_tolerance_deg: f64,
    /// Plan the next action a few steps ahead (gsnav's option; 0, the default, is SemExp's
    /// greedy rule above). With `n` > 0 each short plan "turn k times one way (k up to half
    /// a revolution), then walk m steps straight (1 <= m <= n)" over reached cells of the
    /// field is costed as its k + m actions, plus the steps the field says remain from where it
    /// ends (distance / `step_ring_cells`), plus the turns its last heading is off the field's
    /// descent there; the cheapest plan's first action is taken. A turn costs a step as a
    /// forward move does, so a path between two headings is walked along one of them until
    /// the other is cheaper, not by alternating turns. Where no plan walks (the agent hugs an
    /// obstacle), the greedy rule decides. An option, not the default: it cuts the turns but not
    /// the prior's SR or SPL (its straight walks are longer than the path; docs/configuration.md).
    pub lookahead_steps: u32,
}

impl Default for LocalPlannerConfig {
    fn default() -> Self {
        Self {
            obstacle_dilation_cells: 3,
            goal_dilation_cells: 10,
            step_ring_cells: 5.0,
            turn_angle_deg: 30.0,
            collision_threshold_m: 0.10,
            collision_buffer_cells: 4,
            collision_length_cells: 2,
            collision_max_width_cells: 5,
            stop_distance_cells: 5.0,
            fmm_margin_cells: Some(40),
            march_until_agent: true,
            target_widen_cells: 18,
            relax_dilation_when_enclosed: true,
            forward_tolerance_deg: 0.0,
            lookahead_steps: 0,
        }
    }
}

#[derive(Debug, Error)]
pub enum PlannerError {
    #[error("local planner config field {field} is invalid: {why}")]
    Config { field: &'static str, why: String },
    #[error("agent position ({x}, {y}) m is outside the map or not finite")]
    AgentOutside { x: f64, y: f64 },
    #[error("heading {0} rad is not finite")]
    BadHeading(f64),
    #[error("the goal map has no goal cell")]
    NoGoal,
    #[error("map geometry changed between calls (call reset() for a new map)")]
    MapChanged,
    /// [`LocalPlanner::plan_toward`] with widening: the agent's cell is not connected to the
    /// goal grown by this many cells (SemExp's rule would read 1 there when nothing but the goal
    /// was reached, a stop as if at the goal).
    #[error("the goal (grown by {goal_dilation_cells} cells) cannot be reached from the agent's cell")]
    Unreachable { goal_dilation_cells: usize },
    #[error(transparent)]
    Grid(#[from] GridError),
    #[error(transparent)]
    Fmm(#[from] FmmError),
}

impl LocalPlannerConfig {
    pub fn validate(&self) -> Result<(), PlannerError> {
        let bad = |field: &'static str, why: String| Err(PlannerError::Config { field, why });
        for (field, v) in [
            ("step_ring_cells", self.step_ring_cells),
            ("turn_angle_deg", self.turn_angle_deg),
            ("collision_threshold_m", self.collision_threshold_m),
            ("stop_distance_cells", self.stop_distance_cells),
            ("forward_tolerance_deg", self.forward_tolerance_deg),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(field, format!("{v} must be finite and >= 0"));
            }
        }
        for (field, v) in [
            ("obstacle_dilation_cells", self.obstacle_dilation_cells),
            ("goal_dilation_cells", self.goal_dilation_cells),
            ("collision_buffer_cells", self.collision_buffer_cells),
            ("collision_length_cells", self.collision_length_cells),
            ("collision_max_width_cells", self.collision_max_width_cells),
            ("target_widen_cells", self.target_widen_cells),
        ] {
            if v > MAX_RADIUS_CELLS {
                return bad(field, format!("{v} exceeds {MAX_RADIUS_CELLS}"));
            }
        }
        if self.step_ring_cells > MAX_RADIUS_CELLS as f64 {
            return bad("step_ring_cells", format!("{} exceeds {MAX_RADIUS_CELLS}", self.step_ring_cells));
        }
        if self.step_ring_cells < 1.0 {
            return bad("step_ring_cells", format!("{} must be at least 1", self.step_ring_cells));
        }
        if !(self.turn_angle_deg > 0.0 && self.turn_angle_deg <= 180.0) {
            return bad("turn_angle_deg", format!("{} must lie in (0, 180]", self.turn_angle_deg));
        }
        if self.collision_max_width_cells == 0 {
            return bad("collision_max_width_cells", "must be at least 1".into());
        }
        if let Some(m) = self.fmm_margin_cells
            && m > MAX_RADIUS_CELLS
        {
            return bad("fmm_margin_cells", format!("{m} exceeds {MAX_RADIUS_CELLS}"));
        }
        if self.lookahead_steps > MAX_LOOKAHEAD_STEPS {
            return bad("lookahead_steps", format!("{} exceeds {MAX_LOOKAHEAD_STEPS}", self.lookahead_steps));
        }
        Ok(())
    }
}

/// One planning step's decision and what led to it.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanStep {
    pub action: Action,
    pub short_term_goal: Cell,
    /// Heading error toward the short-term goal (rad, in (-pi, pi]); 0 when stopping.
    pub heading_error_rad: f64,
    /// The FMM distance field (cells).
    pub distance_cells: Grid<f64>,
    /// Whether this call marked a collision.
    pub collision_marked: bool,
}

/// The local planner with its memory: blocked cells and the previous pose and action.
#[derive(Debug, Clone)]
pub struct LocalPlanner {
    config: LocalPlannerConfig,
    blocked: Option<Grid<bool>>,
    last: Option<([f64; 2], f64, Action)>,
    collision_width_cells: usize,
}

/// `a` wrapped to (-pi, pi].
pub(crate) fn wrap_pi(a: f64) -> f64 {
    let t = std::f64::consts::TAU;
    let r = a.rem_euclid(t);
    if r > std::f64::consts::PI { r - t } else { r }
}

impl LocalPlanner {
    pub fn new(config: LocalPlannerConfig) -> Result<Self, PlannerError> {
        config.validate()?;
        Ok(Self { config, blocked: None, last: None, collision_width_cells: 1 })
    }

    #[must_use]
    pub fn config(&self) -> &LocalPlannerConfig {
        &self.config
    }

    /// Cells marked blocked by collisions so far (`None` before the first call).
    #[must_use]
    pub fn blocked(&self) -> Option<&Grid<bool>> {
        self.blocked.as_ref()
    }

    /// Forgets blocked cells and the previous step (a new episode or map).
    pub fn reset(&mut self) {
        self.blocked = None;
        self.last = None;
        self.collision_width_cells = 1;
    }

    /// The FMM field (cells) from `goal_cells` through `traversable` inside the marching box,
    /// `f64::INFINITY` where not reached, and the largest distance reached.
    fn field_from(&self, all_obstacles: &Grid<bool>, traversable: &Grid<bool>, goal_cells: &Grid<bool>, agent: Cell) -> Result<(Grid<f64>, f64), PlannerError> {
        let cfg = self.config;
        let (w, h) = (all_obstacles.width(), all_obstacles.height());
        // The marching box: everything seen (obstacles, blocked cells), the goal and the agent,
        // grown by the margin.
        let window = match cfg.fmm_margin_cells {
            None => CellWindow { row0: 0, col0: 0, width: w, height: h },
            Some(margin) => {
                let (mut r0, mut r1, mut c0, mut c1) = (agent.0, agent.0, agent.1, agent.1);
                for (i, (&o, &g)) in all_obstacles.as_slice().iter().zip(goal_cells.as_slice()).enumerate() {
                    if o || g {
                        let (r, c) = (i / w, i % w);
                        r0 = r0.min(r);
                        r1 = r1.max(r);
                        c0 = c0.min(c);
                        c1 = c1.max(c);
                    }
                }
                let (r0, c0) = (r0.saturating_sub(margin), c0.saturating_sub(margin));
                CellWindow { row0: r0, col0: c0, width: (c1 + margin + 1).min(w) - c0, height: (r1 + margin + 1).min(h) - r0 }
            }
        };
        // The march counts in cells (L3MVN marches with dx = 1).
        let in_cells = |g: &Grid<bool>| Grid::from_vec(window.width, window.height, 1.0, g.crop(&window).into_vec());
        let (box_traversable, box_goal) = (in_cells(traversable)?, in_cells(goal_cells)?);
        let box_agent = (agent.0 - window.row0, agent.1 - window.col0);
        let boxed = if cfg.march_until_agent {
            distance_from_sources_until(&box_traversable, &box_goal, box_agent)?
        } else {
            distance_from_sources(&box_traversable, &box_goal)?
        };
        let field = boxed.uncrop(all_obstacles, &window, f64::INFINITY);
        let max_reached = field.as_slice().iter().copied().filter(|d| d.is_finite()).fold(0.0, f64::max);
        Ok((field, max_reached))
    }

    fn mark_collision(&mut self, blocked: &mut Grid<bool>, from_m: [f64; 2], heading_rad: f64, moved_m: f64) {
        let cell = blocked.cell_size_m();
        if moved_m < 0.05 {
            self.collision_width_cells = (self.collision_width_cells + 2).min(self.config.collision_max_width_cells);
        } else {
            self.collision_width_cells = 1;
        }
        let width = self.collision_width_cells;
        let (c, s) = (heading_rad.cos(), heading_rad.sin());
        for i in 0..self.config.collision_length_cells {
            for j in 0..width {
                let along = (i + self.config.collision_buffer_cells) as f64;
                let across = j as f64 - (width / 2) as f64;
                // Along the heading (c, s) and across it (-s, c), in grid (x, y).
                let p = [from_m[0] + cell * (along * c - across * s), from_m[1] + cell * (along * s + across * c)];
                if let Some(rc) = blocked.cell_at_m(p) {
                    blocked[rc] = true;
                }
            }
        }
    }

    /// One step toward `goal` (set cells) on `obstacles`, the agent at grid-world `agent_m`
    /// heading `heading_rad` (grid angle). See the module docs.
    pub fn plan(&mut self, obstacles: &Grid<bool>, goal: &Grid<bool>, agent_m: [f64; 2], heading_rad: f64) -> Result<PlanStep, PlannerError> {
        self.plan_toward(obstacles, goal, agent_m, heading_rad, 0)
    }

    /// [`LocalPlanner::plan`], and when the agent cannot reach the goal disk, the goal grown
    /// further in steps of [`WIDEN_STEP_CELLS`] up to `widen_to_cells` (the first disk the agent
    /// can reach wins, and is approached to its edge: stop within one cell of it). For an object
    /// target whose surroundings the map holds as obstacles (a screen behind its stand, a plant
    /// in a corner): the approach ends at the nearest reachable ring around it;
    /// [`PlannerError::Unreachable`] when no disk up to that size can be reached. `0` (what
    /// [`LocalPlanner::plan`] passes) never widens and keeps SemExp's rule: an unreached agent
    /// reads as the largest distance reached + 1, so a goal enclosed by obstacles reads as
    /// reached (the navigator then drops such a frontier and looks around; an error there made
    /// it re-plan at once, every step, while the chosen frontiers stayed unreachable).
    pub fn plan_toward(
        &mut self,
        obstacles: &Grid<bool>,
        goal: &Grid<bool>,
        agent_m: [f64; 2],
        heading_rad: f64,
        widen_to_cells: usize,
    ) -> Result<PlanStep, PlannerError> {
        self.plan_toward_on(obstacles, goal, agent_m, heading_rad, widen_to_cells, None)
    }

    /// [`LocalPlanner::plan_toward`] with the goal disk (each widened one too) kept to the
    /// cells of `stand_on` (e.g. the floor the map has observed) when it holds any of them: an
    /// object against an outer wall has half its disk beyond the wall, in space the map has
    /// never seen and the planner treats as free, and the way there runs round the house
    /// through the unknown (a TV confirmed 1.9 m away led the agent away for 145 steps, the
    /// path growing with every wall it found). A disk with no such cell is kept whole.
    pub fn plan_toward_on(
        &mut self,
        obstacles: &Grid<bool>,
        goal: &Grid<bool>,
        agent_m: [f64; 2],
        heading_rad: f64,
        widen_to_cells: usize,
        stand_on: Option<&Grid<bool>>,
    ) -> Result<PlanStep, PlannerError> {
        obstacles.check_same_shape(goal, "goal")?;
        if let Some(m) = stand_on {
            obstacles.check_same_shape(m, "stand_on")?;
        }
        if !heading_rad.is_finite() {
            return Err(PlannerError::BadHeading(heading_rad));
        }
        let agent = obstacles.cell_at_m(agent_m).ok_or(PlannerError::AgentOutside { x: agent_m[0], y: agent_m[1] })?;
        if !goal.as_slice().iter().any(|&g| g) {
            return Err(PlannerError::NoGoal);
        }
        let mut blocked = match self.blocked.take() {
            Some(b) if b.same_shape(obstacles) && b.cell_size_m() == obstacles.cell_size_m() && b.origin_m() == obstacles.origin_m() => b,
            Some(b) => {
                self.blocked = Some(b);
                return Err(PlannerError::MapChanged);
            }
            None => obstacles.filled_like(false),
        };
        let mut collision_marked = false;
        if let Some((last_m, last_heading, Action::Forward)) = self.last {
            let moved_m = (agent_m[0] - last_m[0]).hypot(agent_m[1] - last_m[1]);
            if moved_m < self.config.collision_threshold_m {
                self.mark_collision(&mut blocked, last_m, last_heading, moved_m);
                collision_marked = true;
            } else {
                self.collision_width_cells = 1;
            }
        }
        let cfg = self.config;
        let all_obstacles = obstacles.with_cells(obstacles.as_slice().iter().zip(blocked.as_slice()).map(|(&o, &b)| o || b).collect());
        let (w, h) = (obstacles.width(), obstacles.height());
        let traversable_with = |dilation: usize| {
            let mut t = dilate_disk(&all_obstacles, dilation).map(|&o| !o);
            for r in agent.0.saturating_sub(1)..=(agent.0 + 1).min(h - 1) {
                for c in agent.1.saturating_sub(1)..=(agent.1 + 1).min(w - 1) {
                    if !blocked[(r, c)] {
                        t[(r, c)] = true;
                    }
                }
            }
            t
        };
        // The field from the goal grown by the configured disk; when the agent cannot reach it
        // (a goal whose surroundings are all obstacles, e.g. a TV screen behind its stand) and
        // `widen_to_cells` allows, from ever wider disks, each approached to its edge. Without
        // widening (frontier goals), SemExp's rule as it is: the agent cell reads as unreached
        // (largest distance + 1), which is a stop when nothing else was reached.
        let widened_field = |this: &Self, traversable: &Grid<bool>| -> Result<(Grid<f64>, f64, f64, usize), PlannerError> {
            let (mut dilation, mut stop_cells) = (cfg.goal_dilation_cells, cfg.stop_distance_cells);
            loop {
                let mut goal_cells = dilate_disk(goal, dilation);
                if let Some(m) = stand_on {
                    let kept: Vec<bool> = goal_cells.as_slice().iter().zip(m.as_slice()).map(|(&g, &k)| g && k).collect();
                    if kept.iter().any(|&k| k) {
                        goal_cells = goal_cells.with_cells(kept);
                    }
                }
                let (field, max_reached) = this.field_from(&all_obstacles, traversable, &goal_cells, agent)?;
                if field[agent].is_finite() || widen_to_cells == 0 || dilation >= widen_to_cells {
                    return Ok((field, max_reached, stop_cells, dilation));
                }
                dilation = (dilation + WIDEN_STEP_CELLS).min(widen_to_cells);
                stop_cells = 1.0;
            }
        };
        let mut planned = widened_field(self, &traversable_with(cfg.obstacle_dilation_cells));
        // A gap the agent can pass but the dilated map closes (splat blur plus the dilation,
        // e.g. a door half blocked by a plant) cuts the agent off from a goal the undilated
        // guidance trajectory reaches: with `relax_dilation_when_enclosed`, thinner dilations
        // down to none, the first that connects the agent to the goal winning.
        // Only where the goal lies in open space (the march got at least a step ring beyond the
        // goal disk): a goal enclosed by obstacles keeps SemExp's rule above.
        if cfg.relax_dilation_when_enclosed && planned.as_ref().is_ok_and(|p| !p.0[agent].is_finite() && p.1 >= cfg.step_ring_cells) {
            for thinner in (0..cfg.obstacle_dilation_cells).rev() {
                let relaxed = widened_field(self, &traversable_with(thinner));
                if relaxed.as_ref().is_ok_and(|p| p.0[agent].is_finite()) {
                    planned = relaxed;
                    break;
                }
            }
        }
        let (mut field, max_reached, stop_cells, goal_dilation_cells) = match planned {
            Ok(p) => p,
            Err(e) => {
                self.blocked = Some(blocked);
                return Err(e);
            }
        };
        if !field[agent].is_finite() && widen_to_cells > 0 {
            self.blocked = Some(blocked);
            return Err(PlannerError::Unreachable { goal_dilation_cells });
        }
        for d in field.as_mut_slice() {
            if !d.is_finite() {
                *d = max_reached + 1.0;
            }
        }
        let distance_cells = obstacles.with_cells(field.into_vec());
        self.blocked = Some(blocked);

        let finish = |this: &mut Self, action: Action, short_term_goal: Cell, heading_error_rad: f64, distance_cells: Grid<f64>| {
            this.last = Some((agent_m, heading_rad, action));
            Ok(PlanStep { action, short_term_goal, heading_error_rad, distance_cells, collision_marked })
        };
        if distance_cells[agent] < stop_cells {
            return finish(self, Action::Stop, agent, 0.0, distance_cells);
        }
        // Agent position in continuous cell coordinates (row, col).
        let origin = obstacles.origin_m();
        let cell = obstacles.cell_size_m();
        let (pr, pc) = ((agent_m[1] - origin[1]) / cell, (agent_m[0] - origin[0]) / cell);
        let ring = cfg.step_ring_cells;
        let reach = ring.ceil() as isize + 1;
        let mut best = (distance_cells[agent], agent);
        let outside = max_reached + 1.0;
        for dr in -reach..=reach {
            for dc in -reach..=reach {
                let (r, c) = (agent.0 as isize + dr, agent.1 as isize + dc);
                let (cr, cc) = (r as f64 + 0.5 - pr, c as f64 + 0.5 - pc);
                let d2 = cr * cr + cc * cc;
                if !(d2 <= ring * ring && d2 > (ring - 1.0) * (ring - 1.0)) {
                    continue;
                }
                let value = if r >= 0 && c >= 0 && (r as usize) < h && (c as usize) < w { distance_cells[(r as usize, c as usize)] } else { outside };
                let candidate = (value, (r.max(0) as usize, c.max(0) as usize));
                // Row-major first among equals: the scan is row-major, so keep strict improvements.
                if value < best.0 {
                    best = candidate;
                }
            }
        }
        let stg = best.1;
        if stg == agent {
            // A local minimum of the field on the ring: turn to look for a way out.
            return finish(self, Action::TurnLeft, stg, 0.0, distance_cells);
        }
        let angle = (stg.0 as f64 + 0.5 - pr).atan2(stg.1 as f64 + 0.5 - pc);
        let error = wrap_pi(angle - heading_rad);
        let half = cfg.turn_angle_deg.to_radians() / 2.0;
        let tolerance = cfg.forward_tolerance_deg.to_radians();
        // The forward step, sampled at half and full length: both points must be nearer the
        // goal than the agent (so reached, not obstacles; the cells the march stopped at the
        // agent also holds) and the full step must make the progress a step along the error
        // would in open space, less 10 %.
        // The field at continuous cell coordinates (row, col); off the map reads as unreached.
        let value_at =
            |r: f64, c: f64| if r < 0.0 || c < 0.0 || r as usize >= h || c as usize >= w { outside } else { distance_cells[(r as usize, c as usize)] };
        let lands_nearer = || {
            let here = distance_cells[agent];
            let (sr, sc) = (heading_rad.sin(), heading_rad.cos());
            let at = |t: f64| value_at(pr + t * ring * sr, pc + t * ring * sc);
            let (mid, end) = (at(0.5), at(1.0));
            mid < here && end <= here - 0.9 * error.cos() * ring
        };
        let lookahead = || -> Option<Action> {
            if cfg.lookahead_steps == 0 {
                return None;
            }
            let turn = cfg.turn_angle_deg.to_radians();
            // Turns from `heading` to the field's steepest descent at (r, c): toward the ring
            // point of least distance.
            let turns_off = |r: f64, c: f64, heading: f64| -> f64 {
                let mut best = (value_at(r, c), None);
                let samples = 24;
                for i in 0..samples {
                    let a = f64::from(i) * std::f64::consts::TAU / f64::from(samples);
                    let v = value_at(r + ring * a.sin(), c + ring * a.cos());
                    if v < best.0 {
                        best = (v, Some(a));
                    }
                }
                best.1.map_or(0.0, |a| wrap_pi(a - heading).abs() / turn)
            };
            let max_turns = (std::f64::consts::PI / turn).ceil() as i32;
            let mut best: Option<(f64, Action)> = None;
            for k in 0..=max_turns {
                for side in [1_i32, -1] {
                    if k == 0 && side == -1 {
                        continue;
                    }
                    let heading = heading_rad + f64::from(side * k) * turn;
                    let (sr, sc) = (heading.sin(), heading.cos());
                    for m in 1..=cfg.lookahead_steps {
                        // The walk so far, sampled every half step, must stay on reached cells.
                        let clear = (1..=2 * m).all(|j| value_at(pr + f64::from(j) * 0.5 * ring * sr, pc + f64::from(j) * 0.5 * ring * sc) < outside);
                        if !clear {
                            break;
                        }
                        let (er, ec) = (pr + f64::from(m) * ring * sr, pc + f64::from(m) * ring * sc);
                        let cost = f64::from(k) + f64::from(m) + value_at(er, ec) / ring + turns_off(er, ec, heading);
                        let first = match (k, side) {
                            (0, _) => Action::Forward,
                            (_, 1) => Action::TurnRight,
                            _ => Action::TurnLeft,
                        };
                        if best.is_none_or(|(b, _)| cost < b - 1e-9) {
                            best = Some((cost, first));
                        }
                    }
                }
            }
            best.map(|(_, a)| a)
        };
        let action = if let Some(a) = lookahead() {
            a
        } else if error.abs() > half && error.abs() <= tolerance && lands_nearer() {
            Action::Forward
        } else if error > half {
            Action::TurnRight
        } else if error < -half {
            Action::TurnLeft
        } else {
            Action::Forward
        };
        finish(self, action, stg, error, distance_cells)
    }
}
