//! Goals: choosing one when there is none (look around, plan, retry a target given up on, or
//! turn in place with nothing left) and following it with the FMM local planner, giving it up
//! when it is reached, explored on the way, stalled or unreachable.

use super::events::{ActionCause, EventSink, NavEvent};
use super::memory::Goal;
use super::{NavError, Navigator, heading_of, timed};
use crate::action::Action;
use crate::active::plan_view;
use crate::observation::Observation;
use nalgebra::Vector3;

/// What [`Navigator::choose_goal`] came to.
pub(super) enum GoalChoice {
    /// Take this action now.
    Act(Action, ActionCause),
    /// Something changed (frontiers forgotten, a target retried): try again.
    Again,
    /// The planner chose a goal (or one was kept): follow it.
    Planned,
}

impl Navigator {
    /// With no goal: look around first when due, then plan; with nothing to explore, forget
    /// the frontiers given up on, retry a target given up on, or turn in place (STOP after a
    /// full turn).
    pub(super) fn choose_goal(&mut self, obs: &Observation, out: &mut dyn EventSink) -> Result<GoalChoice, NavError> {
        if self.mem.need_look_around {
            self.mem.need_look_around = false;
            if timed!(self.timings.active_perception_ms, self.look_around(obs, out))?
                && let Some(a) = self.mem.pending.pop_front()
            {
                return Ok(GoalChoice::Act(a, ActionCause::LookAround));
            }
        }
        let t_plan = web_time::Instant::now();
        let planned = self.plan(&obs.world_from_camera, out)?;
        self.timings.planning_step_ms.push(t_plan.elapsed().as_secs_f64() * 1e3);
        if !planned {
            // Nothing to explore: forget given-up frontiers and look around once
            // more (a full turn); with still nothing to explore, give up (STOP).
            if !self.mem.failed_frontiers.is_empty() {
                self.mem.failed_frontiers.clear();
                return Ok(GoalChoice::Again);
            }
            // A target given up on (no progress, or unreachable on the map of then)
            // is the last hope: walk to it again, on the map as it is now, the most
            // recent first (at most `target_retries` times an episode).
            if self.mem.target_retries < self.config.target_retries
                && let Some(centre) = self.mem.failed_targets.pop()
            {
                self.mem.target_retries += 1;
                out.emit(&NavEvent::TargetRetried { step: self.mem.steps, xz_m: centre });
                self.mem.target_centre_xz_m = Some(centre);
                self.mem.target_instance = None;
                self.set_goal(Some(Goal::Target { xz_m: centre }));
                return Ok(GoalChoice::Again);
            }
            self.mem.idle_turns += 1;
            let full_turn = (360.0 / self.config.local.turn_angle_deg).round() as u32;
            if self.mem.idle_turns > full_turn {
                return Ok(GoalChoice::Act(Action::Stop, ActionCause::NoGoal));
            }
            return Ok(GoalChoice::Act(Action::TurnLeft, ActionCause::NoGoal));
        }
        self.mem.idle_turns = 0;
        Ok(GoalChoice::Planned)
    }

    /// One try at following `goal` (the agent at `agent`): the action toward it, or `None`
    /// when it was dropped (reached, explored, stalled, unreachable) and another is needed.
    pub(super) fn follow_goal(
        &mut self,
        obs: &Observation,
        goal: Goal,
        agent: [f64; 2],
        out: &mut dyn EventSink,
    ) -> Result<Option<(Action, ActionCause)>, NavError> {
        let xz = match goal {
            Goal::Frontier { xz_m, .. } | Goal::Target { xz_m } | Goal::Sighting { xz_m } => xz_m,
        };
        let d = (agent[0] - xz[0]).hypot(agent[1] - xz[1]);
        if !self.config.stall_progress_along_path {
            self.note_progress(d);
        }
        if let Goal::Target { .. } = goal {
            if d <= f64::from(self.config.stop_distance_m) {
                return Ok(Some((Action::Stop, ActionCause::Target)));
            }
            // No progress toward a target in view: stop if it is close, else drop it.
            if self.mem.stalled_steps >= self.config.stall_steps {
                if d <= f64::from(self.config.stall_stop_distance_m) {
                    return Ok(Some((Action::Stop, ActionCause::Target)));
                }
                self.mem.failed_targets.push(self.mem.target_centre_xz_m.unwrap_or(xz));
                self.set_goal(None);
                return Ok(None);
            }
        } else if self.mem.stalled_steps >= self.config.stall_steps {
            if let Goal::Frontier { xz_m, .. } = goal {
                self.mem.failed_frontiers.push(xz_m);
            }
            self.set_goal(None);
            return Ok(None);
        }
        let feet = self.feet_y(&obs.world_from_camera);
        let Some(emap) = self.step_exploration_map(feet)? else { return Ok(None) };
        let mut goal_grid = emap.obstacles.filled_like(false);
        let Some(cell) = emap.obstacles.cell_at_m(xz) else {
            self.set_goal(None);
            return Ok(None);
        };
        if self.config.replan_interval_steps > 0
            && matches!(goal, Goal::Frontier { .. })
            && self.mem.steps >= self.mem.planned_at_step + self.config.replan_interval_steps
        {
            // Ask again on the way; the frontier is not given up, so it stays on offer.
            out.emit(&NavEvent::Replanned { step: self.mem.steps, xz_m: xz });
            self.set_goal(None);
            return Ok(None);
        }
        if self.config.replan_explored_frontiers
            && matches!(goal, Goal::Frontier { .. })
            && !emap.unknown_within(cell, self.config.frontiers.refine_radius_cells + 2)
        {
            // Seen on the way: nothing left to explore there; choose again (no look-around:
            // the agent has not arrived anywhere).
            self.mem.failed_frontiers.push(xz);
            self.mem.explored_goal_xz_m = Some(xz);
            out.emit(&NavEvent::FrontierExplored { step: self.mem.steps, xz_m: xz });
            self.set_goal(None);
            return Ok(None);
        }
        goal_grid[cell] = true;
        // An object target may stand where the map holds all its surroundings as obstacles:
        // approach the nearest reachable ring around it instead (frontiers are not widened).
        let widen = if matches!(goal, Goal::Target { .. }) { self.config.local.target_widen_cells } else { 0 };
        // An object target is approached to floor the map has seen (not to disk cells
        // beyond the wall it stands against): `target_goal_on_seen_floor`.
        let stand_on = (matches!(goal, Goal::Target { .. }) && self.config.target_goal_on_seen_floor).then_some(&emap.traversable);
        match timed!(
            self.timings.local_planner_ms,
            self.local.plan_toward_on(&emap.obstacles, &goal_grid, agent, heading_of(&obs.world_from_camera), widen, stand_on)
        ) {
            Ok(step) if step.action == Action::Stop => {
                if matches!(goal, Goal::Target { .. }) {
                    return Ok(Some((Action::Stop, ActionCause::Target)));
                }
                // Frontier reached: remember it (a frontier the agent stands on is not
                // offered again, or the planner can pick it forever), look around, plan.
                if let Goal::Frontier { xz_m, .. } = goal {
                    self.mem.failed_frontiers.push(xz_m);
                }
                self.set_goal(None);
                self.mem.need_look_around = true;
            }
            Ok(step) => {
                if self.config.stall_progress_along_path {
                    // Progress along the local planner's path (its field at the agent):
                    // a goal behind a wall is approached by walking away from it first.
                    let cell_m = emap.obstacles.cell_size_m();
                    let along = emap.obstacles.cell_at_m(agent).map_or(d, |c| step.distance_cells[c] * cell_m);
                    // A path the map lengthened (a wall seen where the planner assumed
                    // free space) is the new baseline: progress counts from there.
                    if self.mem.best_goal_distance_m.is_finite() && along > self.mem.best_goal_distance_m + 0.25 {
                        self.mem.best_goal_distance_m = along;
                    }
                    self.note_progress(along);
                }
                return Ok(Some((step.action, ActionCause::of(&goal))));
            }
            Err(_) => {
                // Unreachable on the current map: drop it and plan again.
                match goal {
                    Goal::Frontier { xz_m, .. } => self.mem.failed_frontiers.push(xz_m),
                    Goal::Target { xz_m } => self.mem.failed_targets.push(self.mem.target_centre_xz_m.unwrap_or(xz_m)),
                    Goal::Sighting { .. } => {}
                }
                self.set_goal(None);
            }
        }
        Ok(None)
    }

    /// Counts a step toward the goal now `distance_m` away: progress is 5 cm nearer than ever.
    pub(super) fn note_progress(&mut self, distance_m: f64) {
        if distance_m + 0.05 < self.mem.best_goal_distance_m {
            self.mem.best_goal_distance_m = distance_m;
            self.mem.stalled_steps = 0;
        } else {
            self.mem.stalled_steps += 1;
        }
    }

    pub(super) fn set_goal(&mut self, goal: Option<Goal>) {
        if goal.is_some() {
            // A new goal ends a turn in place for want of one.
            self.mem.idle_turns = 0;
        }
        if matches!(goal, Some(Goal::Target { .. } | Goal::Sighting { .. })) {
            // The search resumes elsewhere, if at all.
            self.mem.explored_goal_xz_m = None;
        }
        self.mem.goal = goal;
        self.mem.stalled_steps = 0;
        self.mem.best_goal_distance_m = f64::INFINITY;
        self.mem.target_refined_at_xz_m = None;
    }

    /// Turns toward the biggest unobserved region (active perception) or spins once.
    fn look_around(&mut self, obs: &Observation, out: &mut dyn EventSink) -> Result<bool, NavError> {
        if self.config.active_perception {
            let r = plan_view(&self.map.gaussians, &obs.world_from_camera, 0.0, &Vector3::y(), &self.config.active)?;
            let adjustment = r.adjustment;
            let unobserved_fraction = r.unobserved_fraction;
            if self.keep_observations {
                out.emit(&NavEvent::Panorama { step: self.mem.steps, perception: Box::new(r) });
            }
            let Some(adj) = adjustment else { return Ok(false) };
            out.emit(&NavEvent::ActivePerception {
                step: self.mem.steps,
                yaw_steps: adj.yaw_steps,
                pitch_steps: adj.pitch_steps,
                unobserved_share: unobserved_fraction,
            });
            for _ in 0..adj.yaw_steps.unsigned_abs() {
                self.mem.pending.push_back(if adj.yaw_steps > 0 { Action::TurnRight } else { Action::TurnLeft });
            }
            if self.config.active.execute_pitch && adj.pitch_steps != 0 {
                // Look toward the region, then back to level: the map keeps what the tilted
                // views saw, and the navigator moves and plans with a level camera.
                let (toward, back) = if adj.pitch_steps > 0 { (Action::LookUp, Action::LookDown) } else { (Action::LookDown, Action::LookUp) };
                let n = adj.pitch_steps.unsigned_abs() as usize;
                self.mem.pending.extend(std::iter::repeat_n(toward, n).chain(std::iter::repeat_n(back, n)));
            }
            Ok(!self.mem.pending.is_empty())
        } else {
            let turns = (360.0 / self.config.local.turn_angle_deg).round() as usize;
            self.mem.pending.extend(std::iter::repeat_n(Action::TurnLeft, turns));
            Ok(true)
        }
    }
}
