//! Episode generation for any scene set: ObjectNav, InstanceImageNav and text-goal datasets in Habitat's
//! formats.
//!
//! - Points are drawn on the voxel heightfield (fast distance fields, clearance from obstacles) and then put on
//!   the Detour navmesh the harness measures on (habitat-sim's `snap_point`; a point that moves more than 5 cm
//!   sideways or lands off the main Detour island is dropped), so starts and view points lie on its surface as
//!   habitat's do.
//! - Starts: navigable points on the main island, clear of obstacles by the body radius, yaw-only rotations.
//! - Geodesic start → goal distance (Detour, as measured at reset) in `[min_geodesic_m, max_geodesic_m]`; episodes whose geodesic/euclidean
//!   ratio is ≤ `min_ratio` are kept only at the rate [`EasyKeep`] gives (by default habitat's pointnav generator's
//!   `20 (r − 0.98)²`). Starts and goals may be on different floors, as in HM3D's ObjectNav splits.
//! - With a [`DistanceTarget`] (a reference split's start distances), each episode's start distance is drawn from
//!   it first (see [`super::sampling`]).
//! - View points: navmesh points within `view_point_radius_m` of the object's bounding box, on the main island,
//!   from which the object covers at least `min_view_pixels` of a low-resolution render looking at it.
//! - IIN image goals: cameras at view points (height 0.8–1.5 m, hfov 60–90°) aimed at the object, kept when the
//!   object fills `frame_coverage ≥ 0.05` of the image and `object_coverage ≥ 0.5` of its unoccluded projection
//!   (both recorded, as Habitat does).
//! - TN descriptions: intrinsic attributes from the instance (colour, material, name), extrinsic from its room and
//!   the nearest other objects, in the style of the paper's examples.

use super::episode::{yaw_quat, AgentState, Episode, EpisodeInfo, ImageGoal, ObjectGoal, TextGoal, ViewPoint};
use super::sampling::TRIES_PER_BIN;
pub use super::sampling::{DistanceTarget, EasyKeep};
use super::Dataset;
use api::TaskKind;
use glam::Vec3;
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};
use sim::nav::{NavMesh, PathFinder};
use sim::render::{Backend, RenderContext, SceneRenderer, SensorTarget};
use sim::scene::{categories::OBJECTNAV_CATEGORIES, Instance, Scene};
use sim::sensor::{Pose, SensorSpec};
use sim::simulator::SimConfig;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct GenerateOptions {
    pub task: TaskKind,
    pub per_scene: usize,
    pub seed: u64,
    pub min_geodesic_m: f32,
    pub max_geodesic_m: f32,
    pub min_ratio: f32,
    /// How often episodes with a ratio ≤ `min_ratio` are kept.
    pub easy_keep: EasyKeep,
    /// Start distances to follow (none: whatever the home gives, within the limits).
    pub target: Option<DistanceTarget>,
    pub view_point_radius_m: f32,
    /// Spacing of candidate view points (metres).
    pub view_point_spacing_m: f32,
    pub min_view_pixels: usize,
    /// Goal categories (ON: the six ObjectNav classes).
    pub categories: Vec<String>,
    pub image_goals_per_goal: usize,
}

impl Default for GenerateOptions {
    fn default() -> Self {
        GenerateOptions {
            task: TaskKind::On,
            per_scene: 10,
            seed: 0,
            min_geodesic_m: 1.0,
            max_geodesic_m: 30.0,
            min_ratio: 1.1,
            easy_keep: EasyKeep::Habitat,
            target: None,
            view_point_radius_m: 1.0,
            view_point_spacing_m: 0.1,
            min_view_pixels: 40,
            categories: OBJECTNAV_CATEGORIES.iter().map(|s| s.to_string()).collect(),
            image_goals_per_goal: 2,
        }
    }
}

/// A scene to generate for: its file and its `scene_id` relative to the scenes root.
pub struct SceneEntry {
    pub path: PathBuf,
    pub scene_id: String,
}

/// Every loadable scene file directly inside the sub-folders of `root` (`root/NAME/NAME.{glb,obj}`).
pub fn find_scenes(root: &Path) -> Result<Vec<SceneEntry>, String> {
    let mut out = Vec::new();
    let mut dirs: Vec<PathBuf> =
        std::fs::read_dir(root).map_err(|e| format!("{}: {e}", root.display()))?.flatten().map(|e| e.path()).filter(|p| p.is_dir()).collect();
    dirs.sort();
    for d in dirs {
        let name = d.file_name().and_then(|n| n.to_str()).unwrap_or("").to_string();
        for ext in ["glb", "basis.glb", "obj", "gltf"] {
            let f = d.join(format!("{name}.{ext}"));
            if f.is_file() {
                out.push(SceneEntry { scene_id: format!("{name}/{name}.{ext}"), path: f });
                break;
            }
        }
    }
    Ok(out)
}

struct Ctx<'a> {
    scene: &'a Scene,
    nav: &'a NavMesh,
    pf: &'a PathFinder,
    ctx: &'a RenderContext,
    renderer: &'a SceneRenderer,
    small: SensorTarget,
    island: u32,
    camera_height: f32,
}

impl Ctx<'_> {
    /// Pixels of instance `id` seen from a camera at `eye` looking at `at`, in a 128×96 render.
    fn visible_pixels(&mut self, eye: Vec3, at: Vec3, id: u32) -> usize {
        let pose = look_at(eye, at);
        match self.renderer.render(self.ctx, &mut self.small, &pose) {
            Ok(f) => f.instance.iter().filter(|&&i| i == id).count(),
            Err(_) => 0,
        }
    }

    fn view_points(&mut self, inst: &Instance, opts: &GenerateOptions) -> Vec<ViewPoint> {
        let (lo, hi) = (inst.aabb.min, inst.aabb.max);
        let r = opts.view_point_radius_m;
        let step = opts.view_point_spacing_m.max(self.nav.settings.cell_size_m);
        let centre = inst.aabb.center();
        let mut out = Vec::new();
        let mut x = lo.x - r;
        while x <= hi.x + r {
            let mut z = lo.z - r;
            while z <= hi.z + r {
                let dx = (lo.x - x).max(0.0).max(x - hi.x);
                let dz = (lo.z - z).max(0.0).max(z - hi.z);
                if (dx * dx + dz * dz).sqrt() <= r && (dx > 0.0 || dz > 0.0) {
                    let p = Vec3::new(x, lo.y.min(centre.y), z);
                    if let Some(q) = self.nav.snap_point(p, Some(self.island)).and_then(|q| on_detour(self.pf, q)) {
                        if (q.x - x).abs() < 0.06 && (q.z - z).abs() < 0.06 && (q.y - lo.y).abs() < 1.5 {
                            let eye = q + Vec3::Y * self.camera_height;
                            let px = self.visible_pixels(eye, centre, inst.id);
                            if px >= opts.min_view_pixels {
                                let d = centre - q;
                                let yaw = (-d.x).atan2(-d.z);
                                out.push(ViewPoint {
                                    agent_state: AgentState { position: f64x3(q), rotation: yaw_quat(yaw) },
                                    iou: Some(round4(px as f64 / (128.0 * 96.0))),
                                });
                            }
                        }
                    }
                }
                z += step;
            }
            x += step;
        }
        out
    }
}

/// `p` put on the Detour navmesh's main island, when that moves it at most 5 cm sideways.
fn on_detour(pf: &PathFinder, p: Vec3) -> Option<Vec3> {
    let main = pf.largest_island()?;
    let q = pf.snap_point(p, Some(main))?;
    (glam::Vec2::new(q.x - p.x, q.z - p.z).length() <= 0.05).then_some(q)
}

fn round4(x: f64) -> f64 {
    (x * 1e4).round() / 1e4
}

fn f64x3(v: Vec3) -> [f64; 3] {
    [round4(v.x as f64), round4(v.y as f64), round4(v.z as f64)]
}

/// A camera pose at `eye` looking at `at` (yaw about +Y, then pitch; no roll).
pub fn look_at(eye: Vec3, at: Vec3) -> Pose {
    let d = at - eye;
    let yaw = (-d.x).atan2(-d.z);
    let pitch = d.y.atan2((d.x * d.x + d.z * d.z).sqrt());
    Pose::from_yaw_pitch(eye, yaw, pitch)
}

/// Generate a dataset for `scenes`. The navmesh is baked for the default body (radius 0.18 m, height 0.88 m).
pub fn generate(scenes: &[SceneEntry], opts: &GenerateOptions, backend: Backend, navmesh_cache: Option<&Path>, log: &dyn Fn(&str)) -> Result<Dataset, String> {
    let mut ds = Dataset { task: Some(opts.task), ..Default::default() };
    if opts.task == TaskKind::On {
        let ids: BTreeMap<String, u32> = OBJECTNAV_CATEGORIES.iter().enumerate().map(|(i, c)| (c.to_string(), i as u32)).collect();
        ds.category_to_task_category_id = Some(ids.clone());
        ds.category_to_scene_annotation_category_id = Some(ids);
    }
    let ctx = RenderContext::new(backend).map_err(|e| e.to_string())?;
    let cfg = SimConfig::default();
    for (si, entry) in scenes.iter().enumerate() {
        let scene = sim::scene::load(&entry.path).map_err(|e| e.to_string())?;
        let nav = NavMesh::for_scene(&scene, &cfg.navmesh_settings(), navmesh_cache)?;
        let (pf, _) = PathFinder::for_scene(&scene, &cfg.navmesh, &cfg.recast_settings(), navmesh_cache)?;
        let Some(island) = nav.main_island() else {
            log(&format!("{}: no navmesh, skipped", entry.scene_id));
            continue;
        };
        let renderer = SceneRenderer::new(&ctx, &scene).map_err(|e| e.to_string())?;
        let small = SensorTarget::new(&ctx, &SensorSpec { width: 128, height: 96, hfov_deg: 79.0, ..SensorSpec::default() }).map_err(|e| e.to_string())?;
        let mut c = Ctx { scene: &scene, nav: &nav, pf: &pf, ctx: &ctx, renderer: &renderer, small, island, camera_height: cfg.sensor.position[1] };
        // Wrapping, as release builds always did (a debug build panicked on the overflow from the second scene on).
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(opts.seed ^ (si as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15));
        // Goal objects with view points.
        let mut goals: Vec<(Instance, ObjectGoal)> = Vec::new();
        for inst in &scene.semantics.instances {
            if !opts.categories.contains(&inst.category) {
                continue;
            }
            let vps = c.view_points(inst, opts);
            if vps.is_empty() {
                continue;
            }
            let mut g = ObjectGoal {
                position: f64x3(inst.aabb.center()),
                radius: None,
                object_id: inst.id,
                object_name: Some(inst.name.clone()),
                object_name_id: None,
                object_category: inst.category.clone(),
                room_id: None,
                room_name: inst.region.and_then(|r| scene.semantics.region(r)).map(|r| r.name.clone()),
                object_surface_area: None,
                view_points: vps,
                image_goals: Vec::new(),
            };
            if opts.task != TaskKind::On {
                g.image_goals = image_goals(&mut c, inst, &g, opts, &mut rng)?;
                if g.image_goals.is_empty() {
                    continue;
                }
            }
            goals.push((inst.clone(), g));
        }
        log(&format!("{}: {} goal objects with view points", entry.scene_id, goals.len()));
        if goals.is_empty() {
            continue;
        }
        let stem = sim::scene::scene_name(&entry.path);
        let mut made = 0;
        let mut tries = 0;
        // ON: one distance field per category (all its instances); IIN/TN: one per goal instance.
        let mut fields: BTreeMap<String, (Vec<Vec3>, Vec<u32>)> = BTreeMap::new();
        for (inst, g) in &goals {
            let key = if opts.task == TaskKind::On { inst.category.clone() } else { inst.id.to_string() };
            let e = fields.entry(key).or_default();
            e.0.extend(g.view_points.iter().map(|v| super::episode::v3(v.agent_state.position)));
            e.1.push(inst.id);
        }
        let mut keys: Vec<String> = fields.keys().cloned().collect();
        // With a target: the distance bins each goal turned out not to have.
        let mut missing: BTreeMap<String, std::collections::BTreeSet<usize>> = BTreeMap::new();
        let budget = if opts.target.is_some() { opts.per_scene * 4000 } else { opts.per_scene * 200 };
        while made < opts.per_scene && tries < budget && !keys.is_empty() {
            let key = keys[made % keys.len()].clone();
            let bin = match &opts.target {
                None => None,
                Some(t) => match t.draw(&mut rng, missing.entry(key.clone()).or_default()) {
                    Some(b) => Some(b),
                    None => {
                        // No distance of the target is left for this goal: the others go on.
                        keys.retain(|k| *k != key);
                        continue;
                    }
                },
            };
            let attempts = if bin.is_some() { TRIES_PER_BIN } else { 1 };
            let mut found = None;
            let mut no_points = false;
            for _ in 0..attempts {
                tries += 1;
                let Some(start) = nav.random_point(&mut rng, Some(island)) else {
                    no_points = true;
                    break;
                };
                let Some(start) = on_detour(&pf, start) else { continue };
                let d = pf.geodesic_distance(start, &fields[&key].0);
                if !(d >= opts.min_geodesic_m && d <= opts.max_geodesic_m) {
                    continue;
                }
                if let (Some(b), Some(t)) = (bin, &opts.target) {
                    let (lo, hi) = t.bin_range(b);
                    if !(d >= lo && d < hi) {
                        continue;
                    }
                }
                let targets = &fields[&key].0;
                let euclid = targets.iter().map(|t| t.distance(start)).fold(f32::INFINITY, f32::min);
                let ratio = d / euclid.max(1e-3);
                if ratio <= opts.min_ratio && !rng.random_bool(opts.easy_keep.rate(ratio)) {
                    continue;
                }
                found = Some((start, d, euclid));
                break;
            }
            if no_points {
                break;
            }
            let Some((start, d, euclid)) = found else {
                if let Some(b) = bin {
                    missing.entry(key.clone()).or_default().insert(b);
                }
                continue;
            };
            let key = &key;
            let yaw = rng.random_range(-std::f32::consts::PI..std::f32::consts::PI);
            let scene_id = entry.scene_id.clone();
            let mut ep = Episode {
                episode_id: made.to_string(),
                scene_id,
                scene_dataset_config: None,
                additional_obj_config_paths: vec![],
                start_position: f64x3(start),
                start_rotation: yaw_quat(yaw),
                info: EpisodeInfo { geodesic_distance: Some(round4(d as f64)), euclidean_distance: Some(round4(euclid as f64)), closest_goal_object_id: None },
                goals: Default::default(),
                start_room: None,
                shortest_paths: None,
                object_category: String::new(),
                goal_object_id: None,
                goal_image_id: None,
            };
            if opts.task == TaskKind::On {
                ep.object_category = key.clone();
                ep.goals = std::sync::Arc::new(goals.iter().filter(|(i, _)| i.category == *key).map(|(_, g)| g.clone()).collect());
                ep.info.closest_goal_object_id = ep
                    .goals
                    .iter()
                    .min_by(|a, b| {
                        let d = |g: &ObjectGoal| {
                            pf.geodesic_distance(start, &g.view_points.iter().map(|v| super::episode::v3(v.agent_state.position)).collect::<Vec<_>>())
                        };
                        d(a).total_cmp(&d(b))
                    })
                    .map(|g| g.object_id);
            } else {
                let (inst, g) = goals.iter().find(|(i, _)| i.id.to_string() == *key).unwrap();
                ep.object_category = inst.category.clone();
                ep.goal_object_id = Some(inst.id.to_string());
                ep.goal_image_id = Some(rng.random_range(0..g.image_goals.len()));
                ep.goals = std::sync::Arc::new(vec![g.clone()]);
                if opts.task == TaskKind::Tn {
                    ds.text_goals.insert(format!("{stem}_{}", inst.id), describe(c.scene, inst));
                }
            }
            ds.episodes.push(ep);
            made += 1;
        }
        log(&format!("{}: {made} episodes ({tries} samples)", entry.scene_id));
    }
    Ok(ds)
}

fn image_goals(c: &mut Ctx, inst: &Instance, g: &ObjectGoal, opts: &GenerateOptions, rng: &mut impl Rng) -> Result<Vec<ImageGoal>, String> {
    // The object alone, to measure its unoccluded projection (object_coverage's denominator).
    let only = single_instance_scene(c.scene, inst.id);
    let alone = SceneRenderer::new(c.ctx, &only).map_err(|e| e.to_string())?;
    let mut out = Vec::new();
    let mut order: Vec<usize> = (0..g.view_points.len()).collect();
    for i in (1..order.len()).rev() {
        order.swap(i, rng.random_range(0..=i));
    }
    let centre = inst.aabb.center();
    for &k in order.iter().take(40) {
        if out.len() >= opts.image_goals_per_goal {
            break;
        }
        let base = super::episode::v3(g.view_points[k].agent_state.position);
        let eye = base + Vec3::Y * rng.random_range(0.8..1.5);
        let hfov = rng.random_range(60.0f32..90.0).round();
        let pose = look_at(eye, centre);
        let spec = SensorSpec { width: 128, height: 128, hfov_deg: hfov, ..SensorSpec::default() };
        let mut t = SensorTarget::new(c.ctx, &spec).map_err(|e| e.to_string())?;
        let seen = c.renderer.render(c.ctx, &mut t, &pose).map_err(|e| e.to_string())?.instance.iter().filter(|&&i| i == inst.id).count();
        let full = alone.render(c.ctx, &mut t, &pose).map_err(|e| e.to_string())?.instance.iter().filter(|&&i| i == inst.id).count();
        let frame_cov = seen as f64 / (128.0 * 128.0);
        let obj_cov = if full > 0 { seen as f64 / full as f64 } else { 0.0 };
        if frame_cov >= 0.05 && obj_cov >= 0.5 {
            let q = pose.rotation;
            out.push(ImageGoal {
                position: f64x3(eye),
                rotation: [round6(q.x), round6(q.y), round6(q.z), round6(q.w)],
                hfov: hfov as f64,
                image_dimensions: [512, 512],
                frame_coverage: Some(round4(frame_cov)),
                object_coverage: Some(round4(obj_cov.min(1.0))),
            });
        }
    }
    Ok(out)
}

fn round6(x: f32) -> f64 {
    (x as f64 * 1e6).round() / 1e6
}

/// A scene holding only one instance's geometry (same materials).
fn single_instance_scene(s: &Scene, id: u32) -> Scene {
    let meshes = s.meshes.iter().filter(|m| m.instance_ids.first() == Some(&id)).cloned().collect();
    Scene { name: format!("{}_{id}", s.name), meshes, materials: s.materials.clone(), textures: s.textures.clone(), ..Default::default() }
}

/// A TN description from ground truth, in the style of the paper's examples.
pub fn describe(scene: &Scene, inst: &Instance) -> TextGoal {
    let cat = inst.category.replace('_', " ");
    let colour = inst.attributes.get("color").cloned();
    let material = inst.attributes.get("material").cloned();
    let mut intrinsic = format!("The {cat}");
    match (colour, material) {
        (Some(c), Some(m)) => intrinsic.push_str(&format!(" is {c} and made of {m}.")),
        (Some(c), None) => intrinsic.push_str(&format!(" is {c}.")),
        (None, Some(m)) => intrinsic.push_str(&format!(" is made of {m}.")),
        (None, None) => intrinsic.push_str(&format!(" is a {} .", inst.raw_category).replace(" .", ".")),
    }
    let c = inst.aabb.center();
    let mut near: Vec<(f32, &Instance)> = scene
        .semantics
        .instances
        .iter()
        .filter(|o| o.id != inst.id && o.category != inst.category)
        .map(|o| (o.aabb.center().distance(c), o))
        .filter(|(d, _)| *d < 2.5)
        .collect();
    near.sort_by(|a, b| a.0.total_cmp(&b.0));
    let names: Vec<String> = near.iter().take(3).map(|(_, o)| format!("a {}", o.category.replace('_', " "))).collect();
    let room = inst.region.and_then(|r| scene.semantics.region(r)).map(|r| r.name.to_lowercase()).filter(|n| !n.is_empty());
    let mut extrinsic = String::new();
    if let Some(r) = room {
        extrinsic.push_str(&format!("It is in the {r}"));
    } else {
        extrinsic.push_str("It stands in the room");
    }
    if !names.is_empty() {
        let list = match names.len() {
            1 => names[0].clone(),
            _ => format!("{} and {}", names[..names.len() - 1].join(", "), names[names.len() - 1]),
        };
        extrinsic.push_str(&format!(", near {list}"));
    }
    extrinsic.push('.');
    TextGoal { intrinsic_attributes: intrinsic, extrinsic_attributes: extrinsic }
}
