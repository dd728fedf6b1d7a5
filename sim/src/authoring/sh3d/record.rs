//! What an import writes beside the scene (`NAME.sh3d.json`): provenance, stored cameras, room polygons, levels,
//! and how to find and read it.

use super::geometry;
use crate::scene::{Scene, SceneError};
use crate::sensor::Pose;
use glam::{Vec2, Vec3};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// A named viewpoint stored in the home (`<observerCamera attribute='storedCamera'>`), in Habitat's world frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StoredCamera {
    pub name: String,
    /// Eye position (metres).
    pub position: [f32; 3],
    /// Heading, counter-clockwise from −Z seen from above (as [`Pose::from_yaw_pitch`]).
    pub yaw_rad: f32,
    /// Tilt, positive looks up.
    pub pitch_rad: f32,
    /// Horizontal field of view.
    pub hfov_deg: f32,
    /// Set when the home's camera stood outside every room (e.g. just behind an outer wall, looking in): it was
    /// moved this far forward along its heading, 0.3 m into the room it looks at.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub moved_m: Option<f32>,
    /// Set when the first surface straight ahead is nearer than [`BLOCKED_VIEW_M`] (typically a door leaf: the
    /// home's designer saw doors closed, they are imported open): the instance name (or `structure`) and distance.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub blocked_by: Option<String>,
}

/// A stored camera whose centre ray hits something nearer than this is marked [`StoredCamera::blocked_by`].
pub const BLOCKED_VIEW_M: f32 = 0.6;

impl StoredCamera {
    pub fn pose(&self) -> Pose {
        Pose::from_yaw_pitch(Vec3::from(self.position), self.yaw_rad, self.pitch_rad)
    }
}

/// A room's floor polygon (world x, z) and its region id.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RoomRecord {
    pub region: u32,
    pub name: String,
    pub polygon: Vec<[f32; 2]>,
    pub floor_y: f32,
    pub area_m2: f32,
    pub floor_visible: bool,
    /// The room's level, in a multi-level home.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub level: Option<String>,
}

impl RoomRecord {
    /// Area centroid of the polygon (x, z).
    pub fn centroid(&self) -> Vec2 {
        let pts: Vec<Vec2> = self.polygon.iter().map(|p| Vec2::from(*p)).collect();
        let a = geometry::signed_area(&pts);
        if a.abs() < 1e-9 {
            return pts.iter().copied().sum::<Vec2>() / pts.len().max(1) as f32;
        }
        let n = pts.len();
        let mut c = Vec2::ZERO;
        for i in 0..n {
            let (p, q) = (pts[i], pts[(i + 1) % n]);
            c += (p + q) * (p.x * q.y - q.x * p.y);
        }
        c / (6.0 * a)
    }
    pub fn contains(&self, x: f32, z: f32) -> bool {
        let pts: Vec<Vec2> = self.polygon.iter().map(|p| Vec2::from(*p)).collect();
        geometry::point_in_polygon(Vec2::new(x, z), &pts)
    }
}

/// What an import produced besides the scene, written as `NAME.sh3d.json`: provenance, licence terms, stored
/// cameras, room polygons and the geometry hash the re-import test compares.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ImportRecord {
    pub importer: String,
    pub source: String,
    /// The home's `<property>` entries (Author, Copyright, License).
    pub properties: BTreeMap<String, String>,
    pub cameras: Vec<StoredCamera>,
    pub rooms: Vec<RoomRecord>,
    pub triangles: usize,
    pub instances: usize,
    pub geometry_hash: String,
    /// Rooms (regions) that the importer could not connect to the main navigable area (with habitat's default
    /// agent, every door open): an agent cannot enter them, so their objects get no view points. `scenes validate`
    /// reports them without failing the home.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub unreachable_rooms: Vec<u32>,
    /// The levels of a multi-level home (empty for one level).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub levels: Vec<LevelRecord>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub warnings: Vec<String>,
}

/// A level of a multi-level home: elevation and height (metres), and the staircases that cut its floor.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LevelRecord {
    pub name: String,
    pub elevation_m: f32,
    pub height_m: f32,
    /// Staircases whose flight passes through this level's floor (their cut-outs are holes in it).
    pub stairs_up_to_here: Vec<String>,
}

pub struct Imported {
    pub scene: Scene,
    pub record: ImportRecord,
    /// Opened doors: (piece index, name, Home.xml line).
    pub opened_doors: Vec<(usize, String, usize)>,
}

/// `scenes/Studio/Studio.glb` → `scenes/Studio/Studio.sh3d.json`.
pub fn record_path(scene_path: &Path) -> PathBuf {
    scene_path.with_file_name(format!("{}.sh3d.json", crate::scene::scene_name(scene_path)))
}

/// The import record beside a scene file, if there is one.
pub fn read_record(scene_path: &Path) -> Option<Result<ImportRecord, SceneError>> {
    let p = record_path(scene_path);
    if !p.is_file() {
        return None;
    }
    Some(
        std::fs::read_to_string(&p)
            .map_err(|e| SceneError::new(&p, format!("cannot read: {e}")))
            .and_then(|t| serde_json::from_str(&t).map_err(|e| SceneError::new(&p, format!("invalid import record: {e}")))),
    )
}
