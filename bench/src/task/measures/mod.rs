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
    /// How far from the object the dataset's view points reach (m): habitat's ObjectNav and IIN datasets sample
    /// them about 1 m from the object's surface. Not a measure setting: it is told to the agent with the success
    /// rule ([`api::SuccessSpec`]), so its stop distance follows the profile.
    #[serde(default = "default_view_point_radius")]
    pub view_point_radius_m: f32,
}

fn default_view_point_radius() -> f32 {
    1.0
}

impl MeasureConfig {
    /// The success rule an agent is told at reset.
    pub fn success_spec(&self) -> api::SuccessSpec {
        let measured_to = match self.distance_to {
            DistanceTo::ViewPoints => api::MeasuredTo::ViewPoints { radius_m: self.view_point_radius_m },
            DistanceTo::Point => api::MeasuredTo::Point,
        };
        api::SuccessSpec { distance_m: self.success_distance, measured_to }
    }
}

mod collisions;
mod distance_to_goal;
mod soft_spl;
mod spl;
mod success;

pub use collisions::Collisions;
pub use distance_to_goal::DistanceToGoal;
pub use soft_spl::SoftSpl;
pub use spl::Spl;
pub use success::Success;

/// The measures of a run, in habitat-lab's update order; each may read those before it. Adding a measure is one
/// file and one line here: records (`EpisodeRecord::measures`) and summaries (`Summary::measures`) carry every
/// measure of this list.
pub fn registered(config: &MeasureConfig) -> Vec<Box<dyn Measure>> {
    vec![
        Box::new(DistanceToGoal::default()),
        Box::new(Success::new(config.success_distance)),
        Box::new(Spl::default()),
        Box::new(SoftSpl::default()),
        Box::new(Collisions::default()),
    ]
}

/// The task state the measures read after each action (habitat-lab's env/task fields).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepState {
    /// The agent's position after the action (world frame).
    pub position: Vec3,
    /// Geodesic distance to the nearest goal target there, metres (+∞ when unreachable).
    pub distance_to_goal: f32,
    /// DistanceToGoal at the start pose, measured live at reset (SPL's `start_end_episode_distance`).
    pub start_distance: f32,
    /// 3-D path length so far (SPL's `agent_episode_distance`).
    pub path_length: f32,
    pub stop_called: bool,
    /// Whether this step's move collided.
    pub collided: bool,
    pub num_steps: u32,
}

/// The values of the measures updated before the one asking, by name.
pub struct Values<'a>(&'a [(&'static str, f64)]);

impl Values<'_> {
    /// A measure's value; its name must be listed in the asking measure's [`Measure::requires`].
    pub fn get(&self, name: &str) -> f64 {
        self.0.iter().find(|(n, _)| *n == name).map(|(_, v)| *v).unwrap_or(f64::NAN)
    }
}

/// One episode measure, as habitat-lab's `Measure` (`reset_metric`, `update_metric`, `get_metric`).
pub trait Measure: Send {
    /// The name records and summaries use.
    fn name(&self) -> &'static str;
    /// Measures that must come earlier in [`registered`] (checked when the list is built).
    fn requires(&self) -> &'static [&'static str] {
        &[]
    }
    /// At the start pose; by default an update.
    fn reset(&mut self, s: &StepState, earlier: &Values) {
        self.update(s, earlier);
    }
    /// After each action.
    fn update(&mut self, s: &StepState, earlier: &Values);
    fn value(&self) -> f64;
}

/// Running measures of one episode: the task state and the [`registered`] measures, updated in order.
pub struct Measures {
    pub state: StepState,
    list: Vec<Box<dyn Measure>>,
    values: Vec<(&'static str, f64)>,
}

impl Measures {
    /// `reset_metric` of every measure at the start pose, with the start's geodesic distance to the goals.
    pub fn reset(config: MeasureConfig, start: Vec3, distance_to_goal: f32) -> Measures {
        Self::with(registered(&config), start, distance_to_goal).expect("the registered measures are ordered by their dependencies")
    }

    /// [`reset`](Self::reset) with any list of measures; a measure listed before one it requires is an error.
    pub fn with(list: Vec<Box<dyn Measure>>, start: Vec3, distance_to_goal: f32) -> Result<Measures, String> {
        for (k, m) in list.iter().enumerate() {
            for r in m.requires() {
                if !list[..k].iter().any(|e| e.name() == *r) {
                    return Err(format!("measure '{}' requires '{r}' earlier in the list", m.name()));
                }
            }
        }
        let state = StepState {
            position: start,
            distance_to_goal,
            start_distance: distance_to_goal,
            path_length: 0.0,
            stop_called: false,
            collided: false,
            num_steps: 0,
        };
        let mut m = Measures { state, list, values: Vec::new() };
        m.run(true);
        Ok(m)
    }

    fn run(&mut self, reset: bool) {
        self.values.clear();
        for m in &mut self.list {
            let earlier = Values(&self.values);
            if reset {
                m.reset(&self.state, &earlier);
            } else {
                m.update(&self.state, &earlier);
            }
            self.values.push((m.name(), m.value()));
        }
    }

    /// Whether `DistanceToGoal` must be recomputed at `p`: habitat-lab skips it unless the agent moved more than
    /// `atol = 1e-4` (`np.allclose`).
    pub fn needs_distance(&self, p: Vec3) -> bool {
        !self.state.position.abs_diff_eq(p, 1e-4)
    }

    /// One step: the agent is now at `position` (after the action), `distance_to_goal` there (pass the previous
    /// value when [`needs_distance`](Self::needs_distance) is false), whether this action was STOP and whether
    /// the move collided.
    pub fn update(&mut self, position: Vec3, distance_to_goal: f32, stop_called: bool, collided: bool) {
        let s = &mut self.state;
        s.distance_to_goal = distance_to_goal;
        s.stop_called |= stop_called;
        s.collided = collided;
        s.path_length += position.distance(s.position);
        s.position = position;
        s.num_steps += 1;
        self.run(false);
    }

    /// Every measure's current value, in list order.
    pub fn values(&self) -> &[(&'static str, f64)] {
        &self.values
    }
    /// A measure's value by name (NaN for a name not in the list).
    pub fn get(&self, name: &str) -> f64 {
        Values(&self.values).get(name)
    }
    pub fn success(&self) -> f32 {
        self.get("success") as f32
    }
    pub fn spl(&self) -> f32 {
        self.get("spl") as f32
    }
    pub fn soft_spl(&self) -> f32 {
        self.get("soft_spl") as f32
    }
    pub fn distance_to_goal(&self) -> f32 {
        self.state.distance_to_goal
    }
    pub fn collisions(&self) -> u32 {
        self.get("collisions") as u32
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const CFG: MeasureConfig = MeasureConfig { success_distance: 0.2, distance_to: DistanceTo::ViewPoints, view_point_radius_m: 1.0 };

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
        assert_eq!(m.success(), 1.0);
        assert!((m.spl() - 1.0 / 0.9f32.max(1.0)).abs() < 1e-6, "d0 = 1, path 0.9 → SPL = 1");
        assert!((m.soft_spl() - 0.9).abs() < 1e-6, "soft = 1 − 0.1/1 = 0.9, ratio 1");
        assert_eq!(m.state.num_steps, 4);
    }

    #[test]
    fn stop_far_from_goal_fails_with_positive_soft_spl() {
        let m = walk(&[(0.25, 0.75), (0.5, 0.5)], true);
        assert_eq!(m.success(), 0.0);
        assert_eq!(m.spl(), 0.0);
        assert!((m.soft_spl() - 0.5).abs() < 1e-6);
    }

    #[test]
    fn no_stop_never_succeeds() {
        let m = walk(&[(0.25, 0.75), (0.5, 0.5), (0.75, 0.25), (0.9, 0.1)], false);
        assert_eq!(m.success(), 0.0);
        assert_eq!(m.spl(), 0.0);
        assert!(m.soft_spl() > 0.0);
    }

    #[test]
    fn threshold_is_strict_and_detours_lower_spl() {
        let mut m = Measures::reset(CFG, Vec3::ZERO, 1.0);
        m.update(Vec3::new(0.0, 0.0, 1.0), 1.0, false, true); // sideways, collided
        m.update(Vec3::new(0.0, 0.0, 0.0), 1.0, false, false); // back
        m.update(Vec3::new(0.8, 0.0, 0.0), 0.2, true, false); // exactly at the threshold
        assert_eq!(m.success(), 0.0, "0.2 is not < 0.2");
        assert_eq!(m.collisions(), 1);
        let mut m = Measures::reset(CFG, Vec3::ZERO, 1.0);
        m.update(Vec3::new(0.0, 0.0, 1.0), 1.0, false, false);
        m.update(Vec3::new(0.0, 0.0, 0.0), 1.0, false, false);
        m.update(Vec3::new(0.9, 0.0, 0.0), 0.1, true, false);
        assert_eq!(m.success(), 1.0);
        assert!((m.state.path_length - 2.9).abs() < 1e-5);
        assert!((m.spl() - 1.0 / 2.9).abs() < 1e-5, "SPL = d0 / max(d0, path) = 1/2.9");
    }

    #[test]
    fn path_length_is_3d_and_never_below_geodesic_in_ratio() {
        let mut m = Measures::reset(CFG, Vec3::ZERO, 0.5);
        m.update(Vec3::new(0.3, 0.4, 0.0), 0.1, true, false);
        assert!((m.state.path_length - 0.5).abs() < 1e-6, "includes the y change");
        assert!(m.spl() <= 1.0);
        // A path shorter than the geodesic cannot raise SPL above 1: max(d0, path) in the denominator.
        let mut m = Measures::reset(CFG, Vec3::ZERO, 2.0);
        m.update(Vec3::new(0.1, 0.0, 0.0), 0.1, true, false);
        assert_eq!(m.spl(), 1.0);
    }

    #[test]
    fn the_list_is_checked_for_order_and_every_measure_is_reported() {
        let m = Measures::reset(CFG, Vec3::ZERO, 1.0);
        let names: Vec<&str> = m.values().iter().map(|(n, _)| *n).collect();
        assert_eq!(names, ["distance_to_goal", "success", "spl", "soft_spl", "collisions"]);
        let wrong: Vec<Box<dyn Measure>> = vec![Box::new(Spl::default()), Box::new(Success::new(0.2))];
        let e = Measures::with(wrong, Vec3::ZERO, 1.0).err().unwrap();
        assert!(e.contains("'spl' requires 'success'"), "{e}");
        assert!(m.get("nope").is_nan());
    }

    #[test]
    fn unreachable_goal_scores_zero() {
        let mut m = Measures::reset(CFG, Vec3::ZERO, f32::INFINITY);
        m.update(Vec3::new(0.25, 0.0, 0.0), f32::INFINITY, true, false);
        assert_eq!((m.success(), m.spl(), m.soft_spl()), (0.0, 0.0, 0.0));
    }
}
