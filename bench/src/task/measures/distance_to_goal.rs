//! habitat-lab `DistanceToGoal` (`tasks/nav/nav.py`): the geodesic distance from the agent to the nearest goal
//! target (view points, or goal positions with `distance_to = "point"`), +∞ when unreachable. The runner
//! computes the geodesic (habitat-lab skips it unless the agent moved, [`super::Measures::needs_distance`]).

use super::{Measure, StepState, Values};

pub struct DistanceToGoal(f64);

impl Default for DistanceToGoal {
    fn default() -> Self {
        DistanceToGoal(f64::INFINITY)
    }
}

impl Measure for DistanceToGoal {
    fn name(&self) -> &'static str {
        "distance_to_goal"
    }
    fn update(&mut self, s: &StepState, _: &Values) {
        self.0 = s.distance_to_goal as f64;
    }
    fn value(&self) -> f64 {
        self.0
    }
}
