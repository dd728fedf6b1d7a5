//! What an agent is told at the start of an episode.

use crate::observation::RgbImage;
use serde::{Deserialize, Serialize};

/// The task of an episode.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TaskKind {
    /// ObjectNav: find any instance of a category.
    On,
    /// Instance-Image Nav: find the instance shown in a goal image.
    Iin,
    /// Text-goal Nav: find the instance a description names.
    Tn,
}

impl TaskKind {
    pub fn as_str(self) -> &'static str {
        match self {
            TaskKind::On => "on",
            TaskKind::Iin => "iin",
            TaskKind::Tn => "tn",
        }
    }
}

impl std::str::FromStr for TaskKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s.to_ascii_lowercase().as_str() {
            "on" | "objectnav" => Ok(TaskKind::On),
            "iin" | "instance_imagenav" | "instanceimagenav" => Ok(TaskKind::Iin),
            "tn" | "textnav" | "text" => Ok(TaskKind::Tn),
            _ => Err(format!("unknown task '{s}' (expected on, iin or tn)")),
        }
    }
}

/// What the agent is told at reset: habitat's goal sensors.
#[derive(Clone, Debug, Default)]
pub struct GoalSpec {
    pub task: Option<TaskKind>,
    /// ObjectNav: the target category (habitat's `objectgoal` sensor). Instance-Image Nav and Text-goal Nav: empty,
    /// unless the profile sets `agent.goal.category_from = "dataset"` (a comparison setting, recorded in the run);
    /// the agent infers the category from the goal image or text.
    pub category: String,
    /// IIN: the goal image rendered from the dataset's image-goal pose.
    pub image: Option<RgbImage>,
    /// IIN: the goal camera's horizontal field of view in degrees.
    pub image_hfov_deg: Option<f32>,
    /// TN: the description text.
    pub text: Option<String>,
    /// Seed for the agent's randomness in this episode (derived from the run seed and the episode key).
    pub seed: u64,
    /// The task's success rule, from the profile (public task configuration, not ground truth); `None` when the
    /// harness does not say (the agent then uses its own `goal.success_distance_m`).
    pub success: Option<SuccessSpec>,
}

/// habitat-lab's success rule as an agent may know it: `Success.success_distance` and what
/// `DistanceToGoal.distance_to` measures to.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SuccessSpec {
    /// `success_distance`, metres.
    pub distance_m: f32,
    pub measured_to: MeasuredTo,
}

/// What the success distance is measured to.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MeasuredTo {
    /// `POINT`: the goal object's position.
    Point,
    /// `VIEW_POINTS`: the dataset's view points, sampled within `radius_m` of the object (habitat's ObjectNav and
    /// IIN datasets: about 1 m from the object's surface, `habitat-reference.md` §1e).
    ViewPoints { radius_m: f32 },
}

impl SuccessSpec {
    /// How far from the goal object (its nearest surface for view points, its position for `POINT`) a stop
    /// position still succeeds: the success distance, plus the view-point radius when success is measured to
    /// view points.
    pub fn object_reach_m(&self) -> f32 {
        match self.measured_to {
            MeasuredTo::Point => self.distance_m,
            MeasuredTo::ViewPoints { radius_m } => radius_m + self.distance_m,
        }
    }
}
