//! Scene-set checks (`mcnav scenes validate DIR`): every scene loads, renders a frame, has a navmesh with one
//! main island and ObjectNav goal instances; rooms (from an import record) are checked for reachability, and a
//! room holding goal objects off the main island fails the scene, naming the room and the objects.

use glam::Vec3;
use serde::Serialize;
use sim::authoring::sh3d;
use sim::authoring::sh3d::reach::{room_reachability, RoomReach};
use sim::nav::{NavMesh, NavMeshSettings};
use sim::render::{RenderContext, SceneRenderer, SensorTarget};
use sim::scene::categories::OBJECTNAV_CATEGORIES;
use sim::sensor::{Pose, SensorSpec};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The main island must hold at least this share of the navigable area (the rest: bed and table tops, nooks).
pub const MIN_MAIN_ISLAND_SHARE: f32 = 0.5;

/// Scene files under `dir` (recursively): `.glb`, `.gltf` and `.obj`, not HM3D `*.semantic.glb`; sorted.
pub fn find_scenes(dir: &Path) -> Vec<PathBuf> {
    fn walk(d: &Path, out: &mut Vec<PathBuf>) {
        let Ok(rd) = std::fs::read_dir(d) else { return };
        let mut entries: Vec<PathBuf> = rd.flatten().map(|e| e.path()).collect();
        entries.sort();
        for p in entries {
            if p.is_dir() {
                walk(&p, out);
                continue;
            }
            let name = p.file_name().and_then(|f| f.to_str()).unwrap_or("").to_ascii_lowercase();
            if (name.ends_with(".glb") || name.ends_with(".gltf") || name.ends_with(".obj")) && !name.ends_with(".semantic.glb") {
                out.push(p);
            }
        }
    }
    let mut out = Vec::new();
    if dir.is_file() {
        out.push(dir.to_path_buf());
    } else {
        walk(dir, &mut out);
    }
    out
}

#[derive(Clone, Debug, Default, Serialize)]
pub struct SceneReport {
    pub path: PathBuf,
    pub name: String,
    pub triangles: usize,
    pub instances: usize,
    /// ObjectNav category → instance names.
    pub objectnav: BTreeMap<String, Vec<String>>,
    pub navigable_m2: f32,
    pub main_island_m2: f32,
    pub islands: usize,
    /// Share of the validation frame's pixels that hit geometry.
    pub frame_hit_share: f32,
    pub rooms: Vec<RoomReach>,
    /// Why the scene is not usable; empty = ok.
    pub reasons: Vec<String>,
    pub warnings: Vec<String>,
}

impl SceneReport {
    pub fn ok(&self) -> bool {
        self.reasons.is_empty()
    }
}

/// Check one scene file. `ctx` renders the frame; `cache` is the navmesh cache folder.
pub fn validate_scene(path: &Path, ctx: &RenderContext, settings: &NavMeshSettings, cache: Option<&Path>) -> SceneReport {
    let mut rep = SceneReport { path: path.to_path_buf(), name: sim::scene::scene_name(path), ..Default::default() };
    let scene = match sim::scene::load(path) {
        Ok(s) => s,
        Err(e) => {
            rep.reasons.push(format!("does not load: {}", e.message));
            return rep;
        }
    };
    rep.warnings = scene.warnings.clone();
    rep.triangles = scene.triangle_count();
    rep.instances = scene.semantics.instances.len();
    for i in &scene.semantics.instances {
        if OBJECTNAV_CATEGORIES.contains(&i.category.as_str()) {
            rep.objectnav.entry(i.category.clone()).or_default().push(i.name.clone());
        }
    }
    if rep.objectnav.is_empty() {
        rep.reasons.push(format!("no ObjectNav goal instances (categories {})", OBJECTNAV_CATEGORIES.join(", ")));
    }
    let record = match sh3d::read_record(path) {
        Some(Ok(r)) => Some(r),
        Some(Err(e)) => {
            rep.reasons.push(format!("import record unreadable: {}", e.message));
            None
        }
        None => None,
    };
    let nm = match NavMesh::for_scene(&scene, settings, cache) {
        Ok(nm) => Some(nm),
        Err(e) => {
            rep.reasons.push(format!("navmesh failed: {e}"));
            None
        }
    };
    if let Some(nm) = &nm {
        rep.navigable_m2 = nm.area_m2(None);
        rep.main_island_m2 = nm.area_m2(nm.main_island());
        rep.islands = nm.island_count();
        if nm.main_island().is_none() {
            rep.reasons.push("navmesh is empty (no walkable floor)".into());
        } else if rep.main_island_m2 < MIN_MAIN_ISLAND_SHARE * rep.navigable_m2 {
            rep.reasons.push(format!("no single main island: the largest holds {:.1} of {:.1} m² navigable", rep.main_island_m2, rep.navigable_m2));
        }
        if let Some(r) = &record {
            rep.rooms = room_reachability(&r.rooms, nm);
            // A goal object in a room the agent cannot enter makes episodes that no agent can finish.
            // Rooms the importer recorded as unreachable are reported, not failed: it found no way in.
            for room in rep.rooms.iter().filter(|x| !x.on_main_island && !r.unreachable_rooms.contains(&x.region)) {
                let goals: Vec<&str> = scene
                    .semantics
                    .instances
                    .iter()
                    .filter(|i| i.region == Some(room.region) && OBJECTNAV_CATEGORIES.contains(&i.category.as_str()))
                    .map(|i| i.name.as_str())
                    .collect();
                if !goals.is_empty() {
                    rep.reasons.push(format!("room '{}' holds goal objects ({}) but is off the main navigable island", room.name, goals.join(", ")));
                }
            }
        }
    }
    // One frame: from the first stored camera, else from a main-island point at eye height.
    let pose = match record.as_ref().and_then(|r| r.cameras.first()) {
        Some(c) => Some((c.pose(), c.hfov_deg)),
        None => nm.as_ref().and_then(|nm| {
            let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(0);
            nm.random_point(&mut rng, nm.main_island()).map(|p| (Pose::from_yaw_pitch(p + Vec3::Y * 1.25, 0.0, 0.0), 79.0))
        }),
    };
    let pose = pose.unwrap_or_else(|| {
        let b = scene.bounds();
        (Pose::from_yaw_pitch(b.center() + Vec3::new(0.0, 0.0, b.size().z), 0.0, 0.0), 79.0)
    });
    let spec = SensorSpec { width: 320, height: 240, hfov_deg: pose.1.clamp(10.0, 170.0), ..Default::default() };
    let frame = SceneRenderer::new(ctx, &scene).and_then(|r| SensorTarget::new(ctx, &spec).and_then(|mut t| r.render(ctx, &mut t, &pose.0)));
    match frame {
        Ok(f) => {
            let hit = f.depth.iter().filter(|d| **d > 0.0).count();
            rep.frame_hit_share = hit as f32 / f.depth.len().max(1) as f32;
            if rep.frame_hit_share < 0.01 {
                rep.reasons.push(format!("rendered frame is empty ({} of {} pixels hit)", hit, f.depth.len()));
            }
        }
        Err(e) => rep.reasons.push(format!("render failed: {e}")),
    }
    rep
}
