//! Calibration of the IIN keypoint thresholds ([`KeypointConfig::accept_inliers`] and `reject_inliers`) on an
//! Instance-Image Nav dataset: for every episode, the goal image (rendered from its image-goal pose, as the
//! evaluator does) is matched against
//! - **positives**: views of the goal instance from the agent's sensor at the goal's view points, and
//! - **negatives**: views of the *other* instances of the goal's category in the same scene (from navigable
//!   points 1–2.5 m around them) — the confusions the threshold has to reject,
//!
//! each inside the instance's pixel box (grown by 16 px, as the policy grows a detection box), with the views'
//! distances inside the policy's verification range. `mcnav calibrate iin-keypoints` prints the inlier
//! distributions and the thresholds they give: accept = the smallest count that at most `max_fpr` of the
//! negatives reach; reject = the largest count at most `max_fnr` of the positives fall below (capped at accept).

use crate::config::KeypointConfig;
use crate::perception::keypoints::{self, Features, Gray};
use glam::Vec3;
use serde::Serialize;
use sim::scene::Instance;
use sim::simulator::{SimConfig, Simulator};
use sim::task::episode::v3;
use sim::task::{resolve_scene, Dataset, Profile};
use std::path::Path;

/// One matched (goal image, view) pair.
#[derive(Clone, Debug, Serialize)]
pub struct Pair {
    pub episode: String,
    pub goal_instance: u32,
    pub view_instance: u32,
    pub positive: bool,
    pub distance_m: f32,
    /// Share of the view's pixels on the instance.
    pub coverage: f32,
    pub matches: usize,
    pub inliers: usize,
}

/// The calibration result.
#[derive(Clone, Debug, Serialize)]
pub struct Calibration {
    pub pairs: Vec<Pair>,
    pub positives: usize,
    pub negatives: usize,
    pub accept_inliers: usize,
    pub reject_inliers: usize,
    /// Shares of positives ≥ accept (TPR) and of negatives ≥ accept (FPR).
    pub tpr_at_accept: f64,
    pub fpr_at_accept: f64,
    /// Share of positives below reject (false rejections per view).
    pub fnr_at_reject: f64,
    /// Area under the ROC of the inlier count (0.5: no discrimination).
    pub auc: f64,
}

/// Options of [`calibrate_iin`].
pub struct Options<'a> {
    pub profile: &'a Profile,
    pub keypoints: KeypointConfig,
    pub views_per_instance: usize,
    pub max_fpr: f64,
    pub max_fnr: f64,
    pub sim: SimConfig,
}

const MIN_COVERAGE: f32 = 0.01;
const PAD_PX: u32 = 16;

/// Run the calibration on `dataset` (an IIN split) with scenes under `scenes_root`.
pub fn calibrate_iin(dataset: &Path, scenes_root: &Path, o: &Options, log: &dyn Fn(&str)) -> Result<Calibration, String> {
    let ds = Dataset::load(dataset).map_err(|e| e.to_string())?;
    let mut by_scene: std::collections::BTreeMap<String, Vec<&sim::task::Episode>> = Default::default();
    for e in &ds.episodes {
        by_scene.entry(e.scene_id.clone()).or_default().push(e);
    }
    let mut pairs = Vec::new();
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
            let img = sim.render_view(&ig.pose(), w, h, ig.hfov as f32)?;
            let gf = keypoints::extract(&Gray::from_rgb(&img.rgb, w as usize, h as usize), &o.keypoints);
            let key = ep.key();
            // Positives: the goal's own view points.
            let goal_inst = sim.scene.semantics.instance(goal.object_id).cloned().ok_or_else(|| format!("{key}: goal instance {} not in the scene", goal.object_id))?;
            let vps: Vec<Vec3> = goal.view_points.iter().map(|v| v3(v.agent_state.position)).collect();
            let mut got = 0;
            for p in spread(&vps, 4 * o.views_per_instance) {
                if got >= o.views_per_instance {
                    break;
                }
                if let Some(pair) = view_pair(&mut sim, &gf, &goal_inst, p, &key, goal.object_id, true, o)? {
                    pairs.push(pair);
                    got += 1;
                }
            }
            // Negatives: the other instances of the category, from navigable points around them.
            let others: Vec<Instance> = sim.scene.semantics.instances.iter().filter(|i| i.category == goal_inst.category && i.id != goal_inst.id && !i.aabb.is_empty()).cloned().collect();
            for inst in &others {
                let ring = rings.get(&inst.id).cloned().unwrap_or_default();
                let mut got = 0;
                for p in spread(&ring, 4 * o.views_per_instance) {
                    if got >= o.views_per_instance {
                        break;
                    }
                    if let Some(pair) = view_pair(&mut sim, &gf, inst, p, &key, goal.object_id, false, o)? {
                        pairs.push(pair);
                        got += 1;
                    }
                }
            }
            log(&format!("{key}: {} goal keypoints, {} pairs so far", gf.keypoints.len(), pairs.len()));
        }
    }
    Ok(summarize(pairs, o))
}

/// Render the agent's view from `p` facing `inst` and match it against the goal features.
#[allow(clippy::too_many_arguments)]
fn view_pair(sim: &mut Simulator, gf: &Features, inst: &Instance, p: Vec3, key: &str, goal_id: u32, positive: bool, o: &Options) -> Result<Option<Pair>, String> {
    let c = inst.aabb.center();
    let d = Vec3::new(c.x - p.x, 0.0, c.z - p.z);
    let dist = d.length();
    if !(0.5..=3.0).contains(&dist) {
        return Ok(None);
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
        return Ok(None);
    }
    let vf = keypoints::extract(&Gray::from_rgb(&f.rgb, w as usize, h as usize), &o.keypoints);
    let region = [x0.saturating_sub(PAD_PX), y0.saturating_sub(PAD_PX), (x1 + 1 + PAD_PX).min(w), (y1 + 1 + PAD_PX).min(h)];
    let (matches, inliers) = keypoints::match_score(gf, &vf, Some(region), &o.keypoints);
    Ok(Some(Pair { episode: key.to_string(), goal_instance: goal_id, view_instance: inst.id, positive, distance_m: dist, coverage, matches, inliers }))
}

/// Up to `n` points spread over `pts` (every k-th).
fn spread(pts: &[Vec3], n: usize) -> Vec<Vec3> {
    if pts.len() <= n {
        return pts.to_vec();
    }
    let step = pts.len() as f32 / n as f32;
    (0..n).map(|k| pts[(k as f32 * step) as usize]).collect()
}

/// Thresholds from the pairs.
pub fn summarize(pairs: Vec<Pair>, o: &Options) -> Calibration {
    let pos: Vec<usize> = pairs.iter().filter(|p| p.positive).map(|p| p.inliers).collect();
    let neg: Vec<usize> = pairs.iter().filter(|p| !p.positive).map(|p| p.inliers).collect();
    let share = |v: &[usize], f: &dyn Fn(usize) -> bool| if v.is_empty() { 0.0 } else { v.iter().filter(|&&x| f(x)).count() as f64 / v.len() as f64 };
    let max = pos.iter().chain(&neg).copied().max().unwrap_or(0);
    // Accept: the smallest t (≥ 3, the fewest an affine fit needs) with FPR(t) ≤ max_fpr.
    let accept = (3..=max + 1).find(|&t| share(&neg, &|x| x >= t) <= o.max_fpr).unwrap_or(max + 1);
    // Reject: the largest r ≤ accept with FNR(r) = share of positives below r ≤ max_fnr.
    let reject = (0..=accept).rev().find(|&r| share(&pos, &|x| x < r) <= o.max_fnr).unwrap_or(0);
    // AUC by pair counting (ties count half).
    let mut auc = 0.0;
    for &p in &pos {
        for &n in &neg {
            auc += if p > n { 1.0 } else if p == n { 0.5 } else { 0.0 };
        }
    }
    let auc = if pos.is_empty() || neg.is_empty() { 0.5 } else { auc / (pos.len() * neg.len()) as f64 };
    Calibration {
        positives: pos.len(),
        negatives: neg.len(),
        accept_inliers: accept,
        reject_inliers: reject,
        tpr_at_accept: share(&pos, &|x| x >= accept),
        fpr_at_accept: share(&neg, &|x| x >= accept),
        fnr_at_reject: share(&pos, &|x| x < reject),
        auc,
        pairs,
    }
}

/// Nearest-rank percentiles of inlier counts, for the report ([`crate::vlm::stats::percentile`]; 0 for none).
pub fn percentiles(v: &[usize], qs: &[f64]) -> Vec<usize> {
    let f: Vec<f64> = v.iter().map(|&x| x as f64).collect();
    qs.iter().map(|&q| crate::vlm::stats::percentile(&f, q).map_or(0, |x| x as usize)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pair(positive: bool, inliers: usize) -> Pair {
        Pair { episode: String::new(), goal_instance: 1, view_instance: 1, positive, distance_m: 1.0, coverage: 0.1, matches: inliers, inliers }
    }

    #[test]
    fn thresholds_from_separated_and_overlapping_scores() {
        let profile = Profile::resolve("mcnav-iin", &[]).unwrap();
        let o = Options { profile: &profile, keypoints: KeypointConfig::default(), views_per_instance: 3, max_fpr: 0.1, max_fnr: 0.2, sim: SimConfig::default() };
        // Negatives 0..=9, positives 20..=39: accept just above the negatives, reject up to accept.
        let mut pairs: Vec<Pair> = (0..10).map(|i| pair(false, i)).collect();
        pairs.extend((20..40).map(|i| pair(true, i)));
        let c = summarize(pairs, &o);
        assert_eq!(c.accept_inliers, 9, "one negative in ten (9) may pass at max_fpr 0.1");
        assert!(c.fpr_at_accept <= 0.1 && c.tpr_at_accept == 1.0);
        assert_eq!(c.reject_inliers, 9);
        assert_eq!(c.auc, 1.0);
        // Identical distributions: AUC 0.5.
        let pairs: Vec<Pair> = (0..10).flat_map(|i| [pair(false, i), pair(true, i)]).collect();
        let c = summarize(pairs, &o);
        assert!((c.auc - 0.5).abs() < 1e-9, "{}", c.auc);
        assert_eq!(percentiles(&[5, 1, 3, 2, 4], &[0.5, 1.0]), vec![3, 5]);
    }
}
