//! Habitat episode and goal records, field for field as habitat-lab stores them.
//!
//! Floats are `f64` so a file read and written back is unchanged. Sources:
//! `habitat-lab/habitat/core/dataset.py` (Episode), `tasks/nav/nav.py` (NavigationGoal),
//! `tasks/nav/object_nav_task.py` (ObjectGoal, ObjectViewLocation), `tasks/nav/instance_image_nav_task.py`
//! (InstanceImageGoal, InstanceImageParameters).

use api::TaskKind;
use glam::{Quat, Vec3};
use serde::{Deserialize, Serialize};

/// `AgentState`: a position and an `[x, y, z, w]` rotation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AgentState {
    pub position: [f64; 3],
    pub rotation: [f64; 4],
}

/// `ObjectViewLocation`: a navigable pose from which the goal object is visible. `iou` is opaque (can exceed 1).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ViewPoint {
    pub agent_state: AgentState,
    #[serde(default)]
    pub iou: Option<f64>,
}

/// `InstanceImageParameters`: the camera that renders an IIN goal image.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ImageGoal {
    pub position: [f64; 3],
    /// `[x, y, z, w]`; may include pitch and roll.
    pub rotation: [f64; 4],
    /// Degrees.
    pub hfov: f64,
    /// habitat-sim order: `[height, width]`.
    pub image_dimensions: [u32; 2],
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub frame_coverage: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub object_coverage: Option<f64>,
}

/// `ObjectGoal` / `InstanceImageGoal`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ObjectGoal {
    pub position: [f64; 3],
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub radius: Option<f64>,
    pub object_id: u32,
    #[serde(default)]
    pub object_name: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub object_name_id: Option<serde_json::Value>,
    pub object_category: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub room_id: Option<serde_json::Value>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub room_name: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub object_surface_area: Option<f64>,
    #[serde(default)]
    pub view_points: Vec<ViewPoint>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub image_goals: Vec<ImageGoal>,
}

/// Text goal for TN (UniGoal's `attribute_data[goal_key]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TextGoal {
    pub intrinsic_attributes: String,
    pub extrinsic_attributes: String,
}

impl TextGoal {
    /// UniGoal's `Graph.set_text_goal`: `intrinsic + " " + extrinsic`.
    pub fn description(&self) -> String {
        format!("{} {}", self.intrinsic_attributes, self.extrinsic_attributes).trim().to_string()
    }
}

/// `info` of an episode.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct EpisodeInfo {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub geodesic_distance: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub euclidean_distance: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub closest_goal_object_id: Option<u32>,
}

/// An episode as stored in `content/<scene>.json.gz` (ObjectNav-v1 and InstanceImageNav-v1 share it).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Episode {
    pub episode_id: String,
    pub scene_id: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scene_dataset_config: Option<String>,
    #[serde(default)]
    pub additional_obj_config_paths: Vec<String>,
    pub start_position: [f64; 3],
    /// `[x, y, z, w]`.
    pub start_rotation: [f64; 4],
    #[serde(default)]
    pub info: EpisodeInfo,
    /// Filled at load time from `goals_by_category` (ObjectNav) or `goals[goal_key]` (IIN); empty on disk. Shared
    /// by the episodes with the same goals (one copy per scene and category, not one per episode: the goals with
    /// their view points are most of an episode's size).
    #[serde(default)]
    pub goals: std::sync::Arc<Vec<ObjectGoal>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start_room: Option<serde_json::Value>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shortest_paths: Option<serde_json::Value>,
    pub object_category: String,
    /// IIN: a string, as in the files.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub goal_object_id: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub goal_image_id: Option<usize>,
}

impl ImageGoal {
    /// The camera pose the goal image is rendered from.
    pub fn pose(&self) -> sim::sensor::Pose {
        sim::sensor::Pose::new(v3(self.position), quat(self.rotation))
    }
}

impl Episode {
    /// An IIN episode's goal image camera: `goals[0].image_goals[goal_image_id]`.
    pub fn image_goal(&self) -> Option<&ImageGoal> {
        self.goals.first().zip(self.goal_image_id).and_then(|(g, i)| g.image_goals.get(i))
    }

    /// Scene basename without `.glb`/`.basis` (habitat's key stem), e.g. `TEEsavR23oF`.
    pub fn scene_stem(&self) -> String {
        sim::scene::scene_name(std::path::Path::new(&self.scene_id))
    }
    /// IIN/TN goal key `<scene stem>_<goal_object_id>`.
    pub fn goal_key(&self) -> Option<String> {
        self.goal_object_id.as_ref().map(|id| format!("{}_{id}", self.scene_stem()))
    }
    /// The key that identifies an episode in results: `<scene stem>:<episode_id>`.
    pub fn key(&self) -> String {
        format!("{}:{}", self.scene_stem(), self.episode_id)
    }
    pub fn start_position(&self) -> Vec3 {
        v3(self.start_position)
    }
    /// Heading of the start rotation (yaw-only in every published file: `2·atan2(y, w)`).
    pub fn start_yaw(&self) -> f32 {
        yaw_of(self.start_rotation)
    }
    /// Goal points for habitat's `DistanceToGoal`: every view point of every goal (`VIEW_POINTS`), or the goal
    /// positions (`POINT`).
    pub fn goal_targets(&self, to: DistanceTo) -> Vec<Vec3> {
        match to {
            DistanceTo::ViewPoints => self.goals.iter().flat_map(|g| g.view_points.iter().map(|v| v3(v.agent_state.position))).collect(),
            DistanceTo::Point => self.goals.iter().map(|g| v3(g.position)).collect(),
        }
    }
    /// The task an episode belongs to, from its fields (IIN and TN share the layout; the dataset decides).
    pub fn is_instance_goal(&self) -> bool {
        self.goal_object_id.is_some()
    }
}

/// habitat-lab's `DistanceToGoal.distance_to`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DistanceTo {
    #[default]
    ViewPoints,
    Point,
}

pub fn v3(a: [f64; 3]) -> Vec3 {
    Vec3::new(a[0] as f32, a[1] as f32, a[2] as f32)
}

pub fn quat(q: [f64; 4]) -> Quat {
    Quat::from_xyzw(q[0] as f32, q[1] as f32, q[2] as f32, q[3] as f32).normalize()
}

/// Yaw of an `[x, y, z, w]` rotation about +Y: the angle of its rotated −Z axis, counter-clockwise from −Z.
pub fn yaw_of(q: [f64; 4]) -> f32 {
    let f = quat(q) * Vec3::NEG_Z;
    (-f.x).atan2(-f.z)
}

/// A yaw-only `[x, y, z, w]` rotation.
pub fn yaw_quat(yaw: f32) -> [f64; 4] {
    let q = Quat::from_rotation_y(yaw);
    [0.0, q.y as f64, 0.0, q.w as f64]
}

/// Task of a dataset, for readers and writers.
pub fn task_name(t: TaskKind) -> &'static str {
    match t {
        TaskKind::On => "ObjectNav-v1",
        TaskKind::Iin => "InstanceImageNav-v1",
        TaskKind::Tn => "InstanceImageNav-v1 + text goals",
    }
}
