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
}
