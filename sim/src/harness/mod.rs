//! The evaluation harness: what an agent sees ([`Observation`]), what it is told ([`GoalSpec`]), the [`Agent`]
//! trait every policy implements, and the episode runner and results recorder.
//!
//! Agents see the world only through observations. Ground truth (instance ids and attributes) reaches them only
//! through [`OracleView`], which the harness fills in only when the run's configuration enables the oracle
//! sensor; the run records that it did.

pub mod agents;
pub mod eval;
pub mod runner;

use crate::body::Action;
use crate::sensor::SensorSpec;
use glam::Vec3;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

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

/// An RGB image (3 bytes a pixel, rows from the top).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RgbImage {
    pub width: u32,
    pub height: u32,
    pub rgb: Vec<u8>,
}

/// One of the agent's own detections on the frame it just acted on, for the video's RGB panel.
#[derive(Clone, Debug, PartialEq)]
pub struct OverlayBox {
    /// Pixel box `[x0, y0, x1, y1]` in the observation (inclusive-exclusive).
    pub bbox: [u32; 4],
    /// Category (or any short name).
    pub label: String,
    pub score: f32,
    /// Whether this detection belongs to the object the agent is heading for now.
    pub target: bool,
}

/// A labelled point on the agent's map image ([`Agent::debug_map`]), drawn by the video at panel scale.
#[derive(Clone, Debug, PartialEq)]
pub struct MapLabel {
    /// Pixel position in the map image (x right, y down; fractional).
    pub xy: [f32; 2],
    pub text: String,
    pub colour: [u8; 3],
}

/// What an agent shows on the video besides its map: its detections on this frame, the current target, a line
/// of text about its decision and the legend of its map's colours. Agent-agnostic: any policy can fill it.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct DebugOverlay {
    /// Detections on the observation the agent just acted on (empty when it did not detect this step).
    pub boxes: Vec<OverlayBox>,
    /// One line about the decision (strategy, target), shown in the text strip.
    pub text: Option<String>,
    /// Labels on the map image (e.g. cognitive-map nodes' categories).
    pub map_labels: Vec<MapLabel>,
    /// The colours of the map image and what they mean.
    pub map_legend: Vec<([u8; 3], String)>,
    /// How the map image's pixels relate to the observation frame ([`AgentPose`]); with it the video draws the
    /// episode's ground-truth goals and view points on the agent's map. `None`: no truth on the agent's map.
    pub map_frame: Option<MapFrame>,
}

/// Where the episode frame ([`AgentPose`]: x right, −z forward of the start) lies on the agent's map image
/// ([`Agent::debug_map`]): an affine map from frame (x, z) in metres to image pixels (x right, y down,
/// fractional; pixel `i` spans `[i, i + 1)`). Any rotation or flip is expressible; a north-up map with one
/// pixel a cell of `r` metres has `px_per_m_x = [1/r, 0]`, `px_per_m_z = [0, 1/r]`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct MapFrame {
    /// Image pixel of the frame's origin (the episode's start position).
    pub origin_px: [f32; 2],
    /// Image pixels moved per metre along the frame's +x.
    pub px_per_m_x: [f32; 2],
    /// Image pixels moved per metre along the frame's +z (backward of the start).
    pub px_per_m_z: [f32; 2],
}

impl MapFrame {
    /// The image pixel of episode-frame `(x, z)`.
    pub fn pixel(&self, x: f32, z: f32) -> [f32; 2] {
        [
            self.origin_px[0] + x * self.px_per_m_x[0] + z * self.px_per_m_z[0],
            self.origin_px[1] + x * self.px_per_m_x[1] + z * self.px_per_m_z[1],
        ]
    }
}

/// What the agent is told at reset.
#[derive(Clone, Debug, Default)]
pub struct GoalSpec {
    pub task: Option<TaskKind>,
    /// Goal category (ON: the target; IIN/TN: the goal instance's category, as habitat's IIN gives `object_category`).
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

/// The agent's pose in the episode frame: the start pose is the origin facing −Z (habitat's GPS + compass,
/// as a 3-D position: x right, y up, −z forward of the start).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct AgentPose {
    pub position: Vec3,
    /// Heading relative to the start, counter-clockwise seen from above.
    pub yaw_rad: f32,
    /// Camera tilt (positive looks up).
    pub pitch_rad: f32,
}

/// One annotated instance as the oracle sensor reports it (positions in the episode frame).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct OracleInstance {
    pub id: u32,
    pub category: String,
    pub name: String,
    pub room: Option<String>,
    pub aabb_min: Vec3,
    pub aabb_max: Vec3,
    #[serde(default)]
    pub attributes: BTreeMap<String, String>,
}

/// Ground truth for oracle perception and the oracle VLM; present only when the profile enables it.
#[derive(Clone, Copy)]
pub struct OracleView<'a> {
    /// Instance id per pixel (0 = none), same layout as the depth image.
    pub instance_ids: &'a [u32],
    /// All instances of the scene, sorted by id.
    pub instances: &'a [OracleInstance],
    /// The episode's goal instance ids (IIN/TN: one; ON: every instance of the category).
    pub goal_ids: &'a [u32],
    /// The geodesic shortest-path action from here (habitat's `ShortestPathFollower`).
    pub follower: Option<&'a dyn runner::NextAction>,
}

impl OracleView<'_> {
    pub fn instance(&self, id: u32) -> Option<&OracleInstance> {
        self.instances.binary_search_by_key(&id, |i| i.id).ok().map(|k| &self.instances[k])
    }
}

/// Everything the agent sees at one step.
#[derive(Clone, Copy)]
pub struct Observation<'a> {
    /// Steps taken so far in this episode (0 at reset).
    pub step: u32,
    pub sensor: &'a SensorSpec,
    pub width: u32,
    pub height: u32,
    /// 8-bit RGB, 3 bytes a pixel.
    pub rgb: &'a [u8],
    /// Planar depth in metres, clipped to the sensor's `[min_depth_m, max_depth_m]` as habitat-lab does
    /// (a pixel that hit nothing reads `min_depth_m`).
    pub depth: &'a [f32],
    pub pose: AgentPose,
    /// Whether the previous action collided.
    pub collided: bool,
    pub oracle: Option<OracleView<'a>>,
}

/// A policy failure on one episode; the runner records the episode as failed with this reason and goes on.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct AgentError(pub String);

/// A navigation policy. One instance runs one episode at a time; the runner builds one per worker.
pub trait Agent: Send {
    /// Short name recorded in results (e.g. `mcnav`, `shortest-path`).
    fn name(&self) -> &str;
    /// Start a new episode.
    fn reset(&mut self, goal: &GoalSpec) -> Result<(), AgentError>;
    /// Choose the next action.
    fn act(&mut self, obs: &Observation) -> Result<Action, AgentError>;
    /// Decisions and diagnostics since the last call (strategy chosen, VLM scores, …), appended to the episode
    /// record in order.
    fn drain_events(&mut self) -> Vec<serde_json::Value> {
        Vec::new()
    }
    /// Why an episode failed, from its recorded events, once it has ended (`None` on success or when the agent
    /// cannot tell). `goal_ids` are the episode's goal instances, which the evaluator knows and the agent did
    /// not. Goes into the record's `failure_reason` and is counted in `summary.md`.
    fn failure_reason(&self, events: &[serde_json::Value], success: bool, goal_ids: &[u32]) -> Option<String> {
        let _ = (events, success, goal_ids);
        None
    }
    /// The agent's top-down map for episode videos (obstacles, explored area, frontiers, nodes, goal), drawn as
    /// it likes; asked once a step only while a video is recorded. `None`: the video draws the harness map.
    fn debug_map(&self) -> Option<RgbImage> {
        None
    }
    /// The agent's detections and decision for the frame it just acted on ([`DebugOverlay`]), asked once a step
    /// only while a video is recorded. `None`: the RGB panel shows only the ground-truth goal boxes.
    fn debug_overlay(&self) -> Option<DebugOverlay> {
        None
    }
}
