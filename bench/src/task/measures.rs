//! Episode measures, following habitat-lab `habitat/tasks/nav/nav.py` to the letter.
//!
//! Per step, `Env.step` applies the action, then updates the measures, then counts the step and ends the episode
//! when STOP was called or the step limit is reached (`habitat/core/env.py`). So a STOP issued as the last allowed
//! action is still scored, and success can never become 1 after the step on which STOP was called.

use super::DistanceTo;
use glam::Vec3;
use serde::{Deserialize, Serialize};

/// Settings of the success and distance measures.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MeasureConfig {
    /// `Success.success_distance`, metres (strict `<`).
    pub success_distance: f32,
    /// `DistanceToGoal.distance_to`.
    pub distance_to: DistanceTo,
}

/// Running measures of one episode.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Measures {
    /// `DistanceToGoal`, metres (geodesic, +∞ when unreachable).
    pub distance_to_goal: f32,
    pub success: f32,
    pub spl: f32,
    pub soft_spl: f32,
    /// `Collisions.count`.
    pub collisions: u32,
    pub num_steps: u32,
    /// SPL's `start_end_episode_distance`: DistanceToGoal at the start pose, measured live at reset.
    pub start_distance: f32,
    /// SPL's `agent_episode_distance`: 3-D path length.
    pub path_length: f32,
    pub stop_called: bool,
    #[serde(skip)]
    prev_position: Vec3,
    #[serde(skip)]
    config: Option<MeasureConfig>,
}

impl Measures {
    /// `reset_metric` of every measure at the start pose, with the start's geodesic distance to the goals.
    pub fn reset(config: MeasureConfig, start: Vec3, distance_to_goal: f32) -> Measures {
        let mut m = Measures {
            distance_to_goal,
            success: 0.0,
            spl: 0.0,
            soft_spl: 0.0,
            collisions: 0,
            num_steps: 0,
            start_distance: distance_to_goal,
            path_length: 0.0,
            stop_called: false,
            prev_position: start,
            config: Some(config),
        };
        m.update_scores();
        m
    }

    /// Whether `DistanceToGoal` must be recomputed at `p`: habitat-lab skips it unless the agent moved more than
    /// `atol = 1e-4` (`np.allclose`).
    pub fn needs_distance(&self, p: Vec3) -> bool {
        !self.prev_position.abs_diff_eq(p, 1e-4)
    }

    /// One step: the agent is now at `position` (after the action), `distance_to_goal` there (pass the previous
    /// value when [`needs_distance`](Self::needs_distance) is false), whether this action was STOP and whether
    /// the move collided.
    pub fn update(&mut self, position: Vec3, distance_to_goal: f32, stop_called: bool, collided: bool) {
        self.distance_to_goal = distance_to_goal;
        self.stop_called |= stop_called;
        if collided {
            self.collisions += 1;
        }
        self.path_length += position.distance(self.prev_position);
        self.prev_position = position;
        self.num_steps += 1;
        self.update_scores();
    }

    fn update_scores(&mut self) {
        let c = self.config.expect("measures are created by reset");
        // Success: STOP called and distance strictly below the threshold.
        self.success = if self.stop_called && self.distance_to_goal < c.success_distance { 1.0 } else { 0.0 };
        let d0 = self.start_distance;
        if d0.is_finite() {
            let denom = d0.max(self.path_length);
            let ratio = if denom > 0.0 { d0 / denom } else { 1.0 };
            self.spl = self.success * ratio;
            // SoftSPL: max(0, 1 − dtg/d0) · d0 / max(d0, path).
            let soft = if d0 > 0.0 { (1.0 - self.distance_to_goal / d0).max(0.0) } else { 1.0 };
            self.soft_spl = if self.distance_to_goal.is_finite() { soft * ratio } else { 0.0 };
        } else {
            self.spl = 0.0;
            self.soft_spl = 0.0;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const CFG: MeasureConfig = MeasureConfig { success_distance: 0.2, distance_to: DistanceTo::ViewPoints };

    /// Walk a straight line toward a goal 1 m away: positions and distances by hand.
    fn walk(steps: &[(f32, f32)], stop_last: bool) -> Measures {
        let mut m = Measures::reset(CFG, Vec3::ZERO, 1.0);
        for (i, &(x, d)) in steps.iter().enumerate() {
            m.update(Vec3::new(x, 0.0, 0.0), d, stop_last && i + 1 == steps.len(), false);
        }
        m
    }

    #[test]
    fn stop_at_goal_scores_full_spl() {
        let m = walk(&[(0.25, 0.75), (0.5, 0.5), (0.75, 0.25), (0.9, 0.1)], true);
        assert_eq!(m.success, 1.0);
        assert!((m.spl - 1.0 / 0.9f32.max(1.0)).abs() < 1e-6, "d0 = 1, path 0.9 → SPL = 1");
        assert!((m.soft_spl - 0.9).abs() < 1e-6, "soft = 1 − 0.1/1 = 0.9, ratio 1");
        assert_eq!(m.num_steps, 4);
    }

    #[test]
    fn stop_far_from_goal_fails_with_positive_soft_spl() {
        let m = walk(&[(0.25, 0.75), (0.5, 0.5)], true);
        assert_eq!(m.success, 0.0);
        assert_eq!(m.spl, 0.0);
        assert!((m.soft_spl - 0.5).abs() < 1e-6);
    }

    #[test]
    fn no_stop_never_succeeds() {
        let m = walk(&[(0.25, 0.75), (0.5, 0.5), (0.75, 0.25), (0.9, 0.1)], false);
        assert_eq!(m.success, 0.0);
        assert_eq!(m.spl, 0.0);
        assert!(m.soft_spl > 0.0);
    }

    #[test]
    fn threshold_is_strict_and_detours_lower_spl() {
        let mut m = Measures::reset(CFG, Vec3::ZERO, 1.0);
        m.update(Vec3::new(0.0, 0.0, 1.0), 1.0, false, true); // sideways, collided
        m.update(Vec3::new(0.0, 0.0, 0.0), 1.0, false, false); // back
        m.update(Vec3::new(0.8, 0.0, 0.0), 0.2, true, false); // exactly at the threshold
        assert_eq!(m.success, 0.0, "0.2 is not < 0.2");
        assert_eq!(m.collisions, 1);
        let mut m = Measures::reset(CFG, Vec3::ZERO, 1.0);
        m.update(Vec3::new(0.0, 0.0, 1.0), 1.0, false, false);
        m.update(Vec3::new(0.0, 0.0, 0.0), 1.0, false, false);
        m.update(Vec3::new(0.9, 0.0, 0.0), 0.1, true, false);
        assert_eq!(m.success, 1.0);
        assert!((m.path_length - 2.9).abs() < 1e-5);
        assert!((m.spl - 1.0 / 2.9).abs() < 1e-5, "SPL = d0 / max(d0, path) = 1/2.9");
    }

    #[test]
    fn path_length_is_3d_and_never_below_geodesic_in_ratio() {
        let mut m = Measures::reset(CFG, Vec3::ZERO, 0.5);
        m.update(Vec3::new(0.3, 0.4, 0.0), 0.1, true, false);
        assert!((m.path_length - 0.5).abs() < 1e-6, "includes the y change");
        assert!(m.spl <= 1.0);
        // A path shorter than the geodesic cannot raise SPL above 1: max(d0, path) in the denominator.
        let mut m = Measures::reset(CFG, Vec3::ZERO, 2.0);
        m.update(Vec3::new(0.1, 0.0, 0.0), 0.1, true, false);
        assert_eq!(m.spl, 1.0);
    }

    #[test]
    fn unreachable_goal_scores_zero() {
        let mut m = Measures::reset(CFG, Vec3::ZERO, f32::INFINITY);
        m.update(Vec3::new(0.25, 0.0, 0.0), f32::INFINITY, true, false);
        assert_eq!((m.success, m.spl, m.soft_spl), (0.0, 0.0, 0.0));
    }
}
