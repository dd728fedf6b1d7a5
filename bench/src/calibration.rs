//! Labelled view pairs for calibrating an IIN instance matcher, rendered from ground truth: for every episode
//! of an Instance-Image Nav dataset, the goal image (rendered from its image-goal pose, as the runner does) with
//! - **positives**: views of the goal instance from the agent's sensor at the goal's view points, and
//! - **negatives**: views of the *other* instances of the goal's category in the same scene (from navigable
//!   points 1.2–2.3 m around them), the confusions a matcher has to reject,
//!
//! each negative labelled by [`look_alike_kind`] (another model, the same model in another colour, the same model
//! and colour), each with the instance's pixel box grown by 16 px (as a policy grows a detection box), at distances inside
//! 0.5–3 m. The harness labels the pairs; the matcher under test (`agent::calibrate`) only scores them, so no
//! ground truth reaches the agent's code.

use crate::task::episode::v3;
use crate::task::{resolve_scene, Dataset, Profile};
use api::RgbImage;
use glam::Vec3;
use sim::scene::Instance;
use sim::simulator::{SimConfig, Simulator};
use std::path::Path;

/// One labelled (goal image, view) pair, handed to the scorer.
pub struct ViewPair<'a> {
    /// Episode key; the goal image is the same for every pair of one episode.
    pub episode: &'a str,
    pub goal_image: &'a RgbImage,
    pub view: &'a RgbImage,
    /// The viewed instance's pixel box grown by 16 px, `[x0, y0, x1, y1]`.
    pub region: [u32; 4],
    pub goal_instance: u32,
    pub view_instance: u32,
    pub positive: bool,
    /// `same_instance`, or the look-alike's kind ([`look_alike_kind`]).
    pub kind: &'static str,
    pub distance_m: f32,
    /// Share of the view's pixels on the instance.
    pub coverage: f32,
}

/// Options of [`iin_view_pairs`].
pub struct PairOptions<'a> {
    pub profile: &'a Profile,
    pub views_per_instance: usize,
    pub sim: SimConfig,
}

const MIN_COVERAGE: f32 = 0.01;
const PAD_PX: u32 = 16;

/// Render every labelled pair of `dataset` (an IIN split, scenes under `scenes_root`) and hand each to `visit`.
pub fn iin_view_pairs(
    dataset: &Path,
    scenes_root: &Path,
    o: &PairOptions,
    visit: &mut dyn FnMut(&ViewPair) -> Result<(), String>,
    log: &dyn Fn(&str),
) -> Result<(), String> {
    let ds = Dataset::load(dataset).map_err(|e| e.to_string())?;
    let mut by_scene: std::collections::BTreeMap<String, Vec<&crate::task::Episode>> = Default::default();
    for e in &ds.episodes {
        by_scene.entry(e.scene_id.clone()).or_default().push(e);
    }
    let mut count = 0usize;
    for (scene_id, eps) in by_scene {
        let path = resolve_scene(scenes_root, &scene_id)?;
        let scene = sim::scene::load(&path).map_err(|e| e.to_string())?;
        let cfg = SimConfig { sensor: o.profile.sensor.clone(), body: o.profile.body.clone(), ..o.sim.clone() };
        let mut sim = Simulator::new(scene, cfg).map_err(|e| e.to_string())?;
        // Navigable points 1.2–2.3 m around every instance of a goal category (the negatives' viewpoints).
        let cats: std::collections::BTreeSet<&str> = eps.iter().filter_map(|e| e.goals.first()).map(|g| g.object_category.as_str()).collect();
        let mut rings: std::collections::BTreeMap<u32, Vec<Vec3>> = Default::default();
        {
            let instances: Vec<Instance> = sim.scene.semantics.instances.iter().filter(|i| !i.aabb.is_empty()).cloned().collect();
            let nav = sim.navmesh().map_err(|e| e.to_string())?;
            let island = nav.main_island();
            for inst in instances.iter().filter(|i| cats.iter().any(|c| sim::scene::categories::project_category(c) == i.category || *c == i.category)) {
                let c = inst.aabb.center();
                let mut ring = Vec::new();
                for r in [1.2f32, 1.7, 2.3] {
                    for k in 0..12 {
                        let a = k as f32 * std::f32::consts::TAU / 12.0;
                        let p = Vec3::new(c.x + r * a.cos(), inst.aabb.min.y, c.z + r * a.sin());
                        if let Some(s) = nav.snap_point(p, island).filter(|s| (*s - p).length() < 0.3) {
                            ring.push(s);
                        }
                    }
                }
                rings.insert(inst.id, ring);
            }
        }
        for ep in eps {
            let (Some(goal), Some(ig)) = (ep.goals.first(), ep.image_goal()) else { continue };
            let [h, w] = ig.image_dimensions;
            let f = sim.render_view(&ig.pose(), w, h, ig.hfov as f32)?;
            let goal_image = RgbImage { width: w, height: h, rgb: f.rgb };
            let key = ep.key();
            // Positives: the goal's own view points.
            let goal_inst =
                sim.scene.semantics.instance(goal.object_id).cloned().ok_or_else(|| format!("{key}: goal instance {} not in the scene", goal.object_id))?;
            let vps: Vec<Vec3> = goal.view_points.iter().map(|v| v3(v.agent_state.position)).collect();
            let mut got = 0;
            for p in spread(&vps, 4 * o.views_per_instance) {
                if got >= o.views_per_instance {
                    break;
                }
                if view_pair(&mut sim, &goal_image, &goal_inst, p, &key, goal.object_id, "same_instance", visit)? {
                    count += 1;
                    got += 1;
                }
            }
            // Negatives: the other instances of the category, from navigable points around them.
            let others: Vec<Instance> = sim
                .scene
                .semantics
                .instances
                .iter()
                .filter(|i| i.category == goal_inst.category && i.id != goal_inst.id && !i.aabb.is_empty())
                .cloned()
                .collect();
            for inst in &others {
                let kind = look_alike_kind(&goal_inst, inst);
                let ring = rings.get(&inst.id).cloned().unwrap_or_default();
                let mut got = 0;
                for p in spread(&ring, 4 * o.views_per_instance) {
                    if got >= o.views_per_instance {
                        break;
                    }
                    if view_pair(&mut sim, &goal_image, inst, p, &key, goal.object_id, kind, visit)? {
                        count += 1;
                        got += 1;
                    }
                }
            }
            log(&format!("{key}: {count} pairs so far"));
        }
    }
    Ok(())
}

/// How a look-alike differs from the goal instance, from the scene's instance attributes (Sweet Home 3D homes
/// record the furniture's `catalog_id` and `color`): `other_model`, `same_model_other_colour`,
/// `same_model_same_colour`, or `unknown` when the scene records no model (HM3D).
pub fn look_alike_kind(goal: &Instance, other: &Instance) -> &'static str {
    let attr = |i: &Instance, k: &str| i.attributes.get(k).cloned();
    match (attr(goal, "catalog_id"), attr(other, "catalog_id")) {
        (Some(a), Some(b)) if a != b => "other_model",
        (Some(_), Some(_)) => {
            if attr(goal, "color") == attr(other, "color") {
                "same_model_same_colour"
            } else {
                "same_model_other_colour"
            }
        }
        _ => "unknown",
    }
}

/// Render the agent's view from `p` facing `inst` and hand the pair to `visit` if the instance covers enough of it.
#[allow(clippy::too_many_arguments)]
fn view_pair(
    sim: &mut Simulator,
    goal_image: &RgbImage,
    inst: &Instance,
    p: Vec3,
    key: &str,
    goal_id: u32,
    kind: &'static str,
    visit: &mut dyn FnMut(&ViewPair) -> Result<(), String>,
) -> Result<bool, String> {
    let c = inst.aabb.center();
    let d = Vec3::new(c.x - p.x, 0.0, c.z - p.z);
    let dist = d.length();
    if !(0.5..=3.0).contains(&dist) {
        return Ok(false);
    }
    // Habitat yaw: forward = (−sin θ, 0, −cos θ).
    sim.set_state(p, (-d.x).atan2(-d.z));
    let f = sim.observe().map_err(|e| e.to_string())?;
    let (w, h) = (f.width, f.height);
    let (mut x0, mut y0, mut x1, mut y1, mut n) = (u32::MAX, u32::MAX, 0, 0, 0usize);
    for (i, &id) in f.instance.iter().enumerate() {
        if id == inst.id {
            let (x, y) = (i as u32 % w, i as u32 / w);
            (x0, y0, x1, y1) = (x0.min(x), y0.min(y), x1.max(x), y1.max(y));
            n += 1;
        }
    }
    let coverage = n as f32 / (w * h) as f32;
    if coverage < MIN_COVERAGE {
        return Ok(false);
    }
    let region = [x0.saturating_sub(PAD_PX), y0.saturating_sub(PAD_PX), (x1 + 1 + PAD_PX).min(w), (y1 + 1 + PAD_PX).min(h)];
    let view = RgbImage { width: w, height: h, rgb: f.rgb.clone() };
    let positive = inst.id == goal_id;
    visit(&ViewPair {
        episode: key,
        goal_image,
        view: &view,
        region,
        goal_instance: goal_id,
        view_instance: inst.id,
        positive,
        kind,
        distance_m: dist,
        coverage,
    })?;
    Ok(true)
}

/// Up to `n` points spread over `pts` (every k-th).
fn spread(pts: &[Vec3], n: usize) -> Vec<Vec3> {
    if pts.len() <= n {
        return pts.to_vec();
    }
    let step = pts.len() as f32 / n as f32;
    (0..n).map(|k| pts[(k as f32 * step) as usize]).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// On a bundled Sweet Home 3D home: its dining chairs are one model in one colour, its bedroom chairs the
    /// same model in orange, and its armchair another model.
    #[test]
    fn look_alikes_are_labelled_from_the_home_s_models_and_colours() {
        let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes/2BedroomApartment/2BedroomApartment.semantic.json");
        let sem: sim::scene::SemanticScene = serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
        let by_id = |id: u32| sem.instances.iter().find(|i| i.id == id).unwrap().clone();
        let (dining, other_dining, orange, armchair) = (by_id(2), by_id(12), by_id(26), by_id(6));
        assert_eq!(look_alike_kind(&dining, &other_dining), "same_model_same_colour");
        assert_eq!(look_alike_kind(&dining, &orange), "same_model_other_colour");
        assert_eq!(look_alike_kind(&dining, &armchair), "other_model");
        let mut bare = armchair.clone();
        bare.attributes.clear();
        assert_eq!(look_alike_kind(&dining, &bare), "unknown");
    }
}
