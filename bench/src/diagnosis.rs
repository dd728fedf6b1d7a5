//! Failure diagnosis from ground truth, computed by the runner the same way for every agent.
//!
//! The runner feeds [`GoalSighting`] every observation's instance ids and the body's position, and every
//! action's collision flag; at the end of a failed episode it gives a [`Diagnosis`] whose [`FailureMode`] goes
//! into the record's `failure_mode`. The agent's own explanation is kept apart, as `agent_reason`.
//!
//! Rules, in order, with the thresholds below:
//! - **stopped** (STOP called outside the success distance):
//!   - within [`NEAR_M`] of a goal target (view point, or object position when the profile measures to it) →
//!     `stopped_near_goal`;
//!   - else, the goal was seen at some step → `stopped_at_wrong_object` (the record names the category of the
//!     nearest non-structural instance visible at the stop, `stop_object`);
//!   - else → `never_saw_goal`.
//! - **timed out** (step limit reached):
//!   - in the last [`STUCK_WINDOW`] steps the body stayed within [`STUCK_RADIUS_M`] of its final position and at
//!     least [`STUCK_MIN_COLLISIONS`] moves collided → `collision_stuck`;
//!   - else, seen and at some step within [`NEAR_M`] of a goal target → `timeout_after_seeing`;
//!   - else, seen → `saw_goal_never_reached`;
//!   - else → `timeout_exploring`.
//! - the agent failed (error or panic) → `agent_error`; the harness could not run it → `harness_error`; no goal
//!   reachable → `unreachable_goal`.
//!
//! "Seen" means at least [`SEEN_MIN_FRACTION`] of an observation's pixels show a goal instance (ON: any instance
//! of the category).

use crate::runner::Outcome;
use glam::Vec3;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, VecDeque};

/// A goal counts as seen in an observation when it covers at least this fraction of the image (0.1 %: 307
/// pixels of a 640×480 frame).
pub const SEEN_MIN_FRACTION: f64 = 0.001;
/// "Near a goal": within this straight-line distance (metres) of one of its targets.
pub const NEAR_M: f32 = 1.0;
/// Steps looked back for `collision_stuck`.
pub const STUCK_WINDOW: usize = 100;
/// The body moved no farther than this from its final position over the window (metres).
pub const STUCK_RADIUS_M: f32 = 0.5;
/// Collided moves within the window.
pub const STUCK_MIN_COLLISIONS: usize = 10;

/// Why a failed episode failed (ground truth).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FailureMode {
    NeverSawGoal,
    SawGoalNeverReached,
    StoppedAtWrongObject,
    StoppedNearGoal,
    TimeoutAfterSeeing,
    TimeoutExploring,
    CollisionStuck,
    AgentError,
    HarnessError,
    UnreachableGoal,
}

impl FailureMode {
    pub const ALL: [FailureMode; 10] = [
        FailureMode::NeverSawGoal,
        FailureMode::SawGoalNeverReached,
        FailureMode::StoppedAtWrongObject,
        FailureMode::StoppedNearGoal,
        FailureMode::TimeoutAfterSeeing,
        FailureMode::TimeoutExploring,
        FailureMode::CollisionStuck,
        FailureMode::AgentError,
        FailureMode::HarnessError,
        FailureMode::UnreachableGoal,
    ];
    pub fn as_str(self) -> &'static str {
        match self {
            FailureMode::NeverSawGoal => "never_saw_goal",
            FailureMode::SawGoalNeverReached => "saw_goal_never_reached",
            FailureMode::StoppedAtWrongObject => "stopped_at_wrong_object",
            FailureMode::StoppedNearGoal => "stopped_near_goal",
            FailureMode::TimeoutAfterSeeing => "timeout_after_seeing",
            FailureMode::TimeoutExploring => "timeout_exploring",
            FailureMode::CollisionStuck => "collision_stuck",
            FailureMode::AgentError => "agent_error",
            FailureMode::HarnessError => "harness_error",
            FailureMode::UnreachableGoal => "unreachable_goal",
        }
    }
}

impl std::fmt::Display for FailureMode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// The facts behind a [`FailureMode`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Diagnosis {
    pub mode: FailureMode,
    /// First step at which the goal was seen.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub goal_first_seen_step: Option<u32>,
    /// Most goal pixels in one observation.
    pub max_goal_pixels: u32,
    /// Closest straight-line approach to a goal target over the episode (metres; `null` with no targets).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub closest_m: Option<f32>,
    /// Straight-line distance to the nearest goal target at the end.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub final_m: Option<f32>,
    /// A stopped episode: the category of the nearest non-structural instance in the final view.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stop_object: Option<String>,
}

/// Goal visibility and approach over one episode.
pub struct GoalSighting<'a> {
    goal_ids: Vec<u32>,
    targets: &'a [Vec3],
    first_seen: Option<u32>,
    max_goal_pixels: u32,
    closest_m: f32,
    last_m: f32,
    near: bool,
    /// (position at the observation, the following action collided).
    recent: VecDeque<(Vec3, bool)>,
    pending: Option<Vec3>,
}

impl<'a> GoalSighting<'a> {
    pub fn new(goal_ids: &[u32], targets: &'a [Vec3]) -> Self {
        let mut g = goal_ids.to_vec();
        g.sort_unstable();
        GoalSighting {
            goal_ids: g,
            targets,
            first_seen: None,
            max_goal_pixels: 0,
            closest_m: f32::INFINITY,
            last_m: f32::INFINITY,
            near: false,
            recent: VecDeque::new(),
            pending: None,
        }
    }

    /// One observation at `step`: its instance ids and the body's world position.
    pub fn observe(&mut self, step: u32, instance_ids: &[u32], position: Vec3) {
        let mut n = 0u32;
        let mut last = (0u32, false);
        for &id in instance_ids {
            if id == 0 {
                continue;
            }
            if id != last.0 {
                last = (id, self.goal_ids.binary_search(&id).is_ok());
            }
            n += last.1 as u32;
        }
        self.max_goal_pixels = self.max_goal_pixels.max(n);
        if self.first_seen.is_none() && !instance_ids.is_empty() && n as f64 >= SEEN_MIN_FRACTION * instance_ids.len() as f64 {
            self.first_seen = Some(step);
        }
        let d = self.targets.iter().map(|t| t.distance(position)).fold(f32::INFINITY, f32::min);
        self.closest_m = self.closest_m.min(d);
        self.last_m = d;
        self.near |= d <= NEAR_M;
        self.pending = Some(position);
    }

    /// The action after the last observation: whether it collided.
    pub fn acted(&mut self, collided: bool) {
        if let Some(p) = self.pending.take() {
            self.recent.push_back((p, collided));
            if self.recent.len() > STUCK_WINDOW {
                self.recent.pop_front();
            }
        }
    }

    fn stuck(&self) -> bool {
        let Some(&(end, _)) = self.recent.back() else { return false };
        self.recent.len() >= STUCK_WINDOW
            && self.recent.iter().all(|(p, _)| p.distance(end) <= STUCK_RADIUS_M)
            && self.recent.iter().filter(|(_, c)| *c).count() >= STUCK_MIN_COLLISIONS
    }

    /// The diagnosis of a failed episode. `stop_view`: the final observation's instance ids and planar depth;
    /// `category_of`: an instance's category.
    pub fn diagnose<'c>(&self, outcome: Outcome, stop_view: Option<(&[u32], &[f32])>, category_of: impl Fn(u32) -> Option<&'c str>) -> Diagnosis {
        let seen = self.first_seen.is_some();
        let final_near = self.last_m <= NEAR_M;
        let mut stop_object = None;
        let mode = match outcome {
            Outcome::StoppedFar => {
                stop_object = stop_view.and_then(|(ids, depth)| nearest_object(ids, depth, &category_of));
                if final_near {
                    FailureMode::StoppedNearGoal
                } else if seen {
                    FailureMode::StoppedAtWrongObject
                } else {
                    FailureMode::NeverSawGoal
                }
            }
            Outcome::Timeout | Outcome::TimeLimit => {
                if self.stuck() {
                    FailureMode::CollisionStuck
                } else if seen && self.near {
                    FailureMode::TimeoutAfterSeeing
                } else if seen {
                    FailureMode::SawGoalNeverReached
                } else {
                    FailureMode::TimeoutExploring
                }
            }
            Outcome::AgentError => FailureMode::AgentError,
            Outcome::UnreachableGoal => FailureMode::UnreachableGoal,
            Outcome::HarnessError | Outcome::Success => FailureMode::HarnessError,
        };
        let fin = |d: f32| d.is_finite().then_some(d);
        Diagnosis {
            mode,
            goal_first_seen_step: self.first_seen,
            max_goal_pixels: self.max_goal_pixels,
            closest_m: fin(self.closest_m),
            final_m: fin(self.last_m),
            stop_object,
        }
    }
}

/// The category of the nearest non-structural instance covering at least [`SEEN_MIN_FRACTION`] of the view
/// (nearest by its median planar depth).
fn nearest_object<'c>(ids: &[u32], depth: &[f32], category_of: &impl Fn(u32) -> Option<&'c str>) -> Option<String> {
    let mut per: BTreeMap<u32, Vec<f32>> = BTreeMap::new();
    for (&id, &d) in ids.iter().zip(depth) {
        if id != 0 && d > 0.0 {
            per.entry(id).or_default().push(d);
        }
    }
    let min_px = (SEEN_MIN_FRACTION * ids.len() as f64).ceil() as usize;
    per.into_iter()
        .filter(|(_, v)| v.len() >= min_px.max(1))
        .filter_map(|(id, mut v)| {
            let c = category_of(id)?;
            if api::is_structural(c) {
                return None;
            }
            let mid = v.len() / 2;
            let med = *v.select_nth_unstable_by(mid, f32::total_cmp).1;
            Some((med, c.to_string()))
        })
        .min_by(|a, b| a.0.total_cmp(&b.0))
        .map(|(_, c)| c)
}

#[cfg(test)]
mod tests {
    use super::*;

    const W: usize = 100 * 100;

    fn view(goal_px: usize, goal: u32, other: u32) -> Vec<u32> {
        let mut v = vec![other; W];
        for p in v.iter_mut().take(goal_px) {
            *p = goal;
        }
        v
    }

    #[test]
    fn a_goal_below_the_pixel_threshold_is_not_seen() {
        let t = [Vec3::new(10.0, 0.0, 0.0)];
        let mut g = GoalSighting::new(&[7], &t);
        g.observe(0, &view(9, 7, 3), Vec3::ZERO); // 9 < 10 = 0.1 % of 10,000
        g.acted(false);
        let cats = |id: u32| Some(if id == 7 { "chair" } else { "table" });
        let d = g.diagnose(Outcome::StoppedFar, Some((&view(0, 7, 3), &vec![1.0; W])), cats);
        assert_eq!(d.mode, FailureMode::NeverSawGoal);
        assert_eq!(d.max_goal_pixels, 9);
        assert_eq!(d.stop_object.as_deref(), Some("table"));
        g.observe(1, &view(10, 7, 3), Vec3::ZERO);
        let d = g.diagnose(Outcome::StoppedFar, None, cats);
        assert_eq!((d.mode, d.goal_first_seen_step), (FailureMode::StoppedAtWrongObject, Some(1)));
    }

    #[test]
    fn stops_and_timeouts_by_distance_and_sighting() {
        let t = [Vec3::new(2.0, 0.0, 0.0)];
        let cats = |_: u32| Some("chair");
        let mut g = GoalSighting::new(&[7], &t);
        g.observe(0, &view(500, 7, 0), Vec3::new(1.2, 0.0, 0.0)); // seen, 0.8 m away
        g.acted(false);
        assert_eq!(g.diagnose(Outcome::StoppedFar, None, cats).mode, FailureMode::StoppedNearGoal);
        assert_eq!(g.diagnose(Outcome::Timeout, None, cats).mode, FailureMode::TimeoutAfterSeeing);
        g.observe(1, &view(0, 7, 0), Vec3::new(-3.0, 0.0, 0.0));
        assert_eq!(g.diagnose(Outcome::StoppedFar, None, cats).mode, FailureMode::StoppedAtWrongObject);
        let mut far = GoalSighting::new(&[7], &t);
        far.observe(0, &view(500, 7, 0), Vec3::new(-3.0, 0.0, 0.0));
        assert_eq!(far.diagnose(Outcome::Timeout, None, cats).mode, FailureMode::SawGoalNeverReached);
        let mut blind = GoalSighting::new(&[7], &t);
        blind.observe(0, &view(0, 7, 0), Vec3::new(-3.0, 0.0, 0.0));
        assert_eq!(blind.diagnose(Outcome::Timeout, None, cats).mode, FailureMode::TimeoutExploring);
    }

    #[test]
    fn pinned_against_a_wall_is_collision_stuck() {
        let t = [Vec3::new(20.0, 0.0, 0.0)];
        let cats = |_: u32| Some("chair");
        let mut g = GoalSighting::new(&[7], &t);
        for s in 0..STUCK_WINDOW as u32 {
            g.observe(s, &view(0, 7, 0), Vec3::new(0.001 * s as f32, 0.0, 0.0));
            g.acted(s % 5 == 0); // 20 collisions in 100 steps
        }
        assert_eq!(g.diagnose(Outcome::Timeout, None, cats).mode, FailureMode::CollisionStuck);
        // Moving on afterwards: not stuck.
        for s in 0..10u32 {
            g.observe(100 + s, &view(0, 7, 0), Vec3::new(0.25 * s as f32, 0.0, 0.0));
            g.acted(false);
        }
        assert_eq!(g.diagnose(Outcome::Timeout, None, cats).mode, FailureMode::TimeoutExploring);
    }

    #[test]
    fn the_stop_object_ignores_walls_and_picks_the_nearest() {
        let ids = [1u32, 1, 2, 2, 3, 3, 0, 0];
        let depth = [0.5f32, 0.5, 2.0, 2.0, 1.0, 1.0, 0.0, 0.0];
        let cats = |id: u32| {
            Some(match id {
                1 => "wall",
                2 => "sofa",
                _ => "tv_monitor",
            })
        };
        assert_eq!(nearest_object(&ids, &depth, &cats).as_deref(), Some("tv_monitor"));
    }
}
