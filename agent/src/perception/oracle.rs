//! The oracle detector: the per-pixel instance ids of the runner's [`OracleView`] of each observation (given
//! only when the profile sets `oracle.perception = true`) turned into detections, degraded by the seeded noise model documented on
//! [`OracleNoise`](crate::config::OracleNoise): distance- and occlusion-dependent misses, category
//! confusions, false positives and mask erosion.

use super::{erode, mask_from_box, mask_median_depth, Detection, Detector};
use crate::config::OracleNoise;
use crate::mapping::camera_pose;
use api::{AgentError, Observation, OracleView};
use glam::Vec3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::BTreeMap;

pub struct OracleDetector {
    cfg: OracleNoise,
    rng: ChaCha8Rng,
}

#[derive(Clone, Copy)]
struct Acc {
    count: u32,
    x0: u32,
    y0: u32,
    x1: u32,
    y1: u32,
}

impl OracleDetector {
    pub fn new(cfg: OracleNoise) -> OracleDetector {
        OracleDetector { cfg, rng: ChaCha8Rng::seed_from_u64(0) }
    }

    fn confuse(&mut self, category: &str, vocabulary: &[String]) -> String {
        let pairs: Vec<&String> = self.cfg.confusions.iter().filter(|p| p[0] == category && vocabulary.contains(&p[1])).map(|p| &p[1]).collect();
        if !pairs.is_empty() {
            return pairs[self.rng.random_range(0..pairs.len())].clone();
        }
        let others: Vec<&String> = vocabulary.iter().filter(|c| c.as_str() != category).collect();
        if others.is_empty() {
            category.to_string()
        } else {
            others[self.rng.random_range(0..others.len())].clone()
        }
    }
}

/// Area (px²) of the image-clipped projection of an episode-frame AABB (the whole image if a corner is behind
/// the camera).
fn projected_box_area(obs: &Observation, min: Vec3, max: Vec3) -> f32 {
    let (cam, rot) = camera_pose(&obs.pose, obs.sensor);
    let inv = rot.inverse();
    let k = obs.sensor.intrinsics();
    let (w, h) = (obs.width as f32, obs.height as f32);
    let (mut u0, mut v0, mut u1, mut v1) = (f32::MAX, f32::MAX, f32::MIN, f32::MIN);
    for i in 0..8 {
        let p = Vec3::new(if i & 1 == 0 { min.x } else { max.x }, if i & 2 == 0 { min.y } else { max.y }, if i & 4 == 0 { min.z } else { max.z });
        let q = inv * (p - cam);
        if q.z > -0.05 {
            return w * h;
        }
        let u = k.fx * q.x / -q.z + k.cx;
        let v = -k.fy * q.y / -q.z + k.cy;
        u0 = u0.min(u);
        u1 = u1.max(u);
        v0 = v0.min(v);
        v1 = v1.max(v);
    }
    let (u0, u1, v0, v1) = (u0.clamp(0.0, w), u1.clamp(0.0, w), v0.clamp(0.0, h), v1.clamp(0.0, h));
    ((u1 - u0) * (v1 - v0)).max(1.0)
}

impl Detector for OracleDetector {
    fn name(&self) -> &str {
        "oracle"
    }

    fn reset(&mut self, seed: u64) {
        self.rng = ChaCha8Rng::seed_from_u64(seed ^ 0x6f72_6163_6c65);
    }

    fn needs_oracle(&self) -> bool {
        true
    }

    fn detect(&mut self, obs: &Observation, oracle: Option<&OracleView>, vocabulary: &[String]) -> Result<Vec<Detection>, AgentError> {
        let oracle = oracle.ok_or_else(|| {
            AgentError(
                "perception 'oracle' needs the runner's oracle view: set oracle.perception = true in the profile, or use agent.perception.kind = nanodet"
                    .into(),
            )
        })?;
        let (w, h) = (obs.width, obs.height);
        let ids = oracle.instance_ids;
        if ids.len() != (w * h) as usize {
            return Err(AgentError(format!("oracle instance ids have {} pixels, expected {}", ids.len(), w * h)));
        }
        // Pixel counts and boxes per instance (BTreeMap: deterministic order for the RNG).
        let mut accs: BTreeMap<u32, Acc> = BTreeMap::new();
        for y in 0..h {
            let row = &ids[(y * w) as usize..((y + 1) * w) as usize];
            for (x, &id) in row.iter().enumerate() {
                if id == 0 {
                    continue;
                }
                let x = x as u32;
                let a = accs.entry(id).or_insert(Acc { count: 0, x0: x, y0: y, x1: x + 1, y1: y + 1 });
                a.count += 1;
                a.x0 = a.x0.min(x);
                a.x1 = a.x1.max(x + 1);
                a.y0 = a.y0.min(y);
                a.y1 = a.y1.max(y + 1);
            }
        }
        let c = self.cfg.clone();
        let c = &c;
        let (min_d, max_d) = (obs.sensor.min_depth_m, obs.sensor.max_depth_m);
        let mut dets = Vec::new();
        let mut hosts: Vec<(u32, Acc, String)> = Vec::new();
        for (&id, &acc) in &accs {
            let Some(inst) = oracle.instance(id) else { continue };
            if acc.count < c.min_pixels || api::is_structural(&inst.category) {
                continue;
            }
            hosts.push((id, acc, inst.category.clone()));
            if !vocabulary.iter().any(|v| v == &inst.category) {
                continue;
            }
            let (bw, bh) = ((acc.x1 - acc.x0) as usize, (acc.y1 - acc.y0) as usize);
            let mut grid = vec![false; bw * bh];
            let mut pix = Vec::with_capacity(acc.count as usize);
            for y in acc.y0..acc.y1 {
                for x in acc.x0..acc.x1 {
                    let i = (y * w + x) as usize;
                    if ids[i] == id {
                        grid[(y - acc.y0) as usize * bw + (x - acc.x0) as usize] = true;
                        pix.push(i as u32);
                    }
                }
            }
            let Some(dist) = mask_median_depth(&pix, obs.depth, min_d, max_d) else { continue };
            let area = projected_box_area(obs, inst.aabb_min, inst.aabb_max);
            let occlusion = (1.0 - (acc.count as f32 / area) / c.full_fill).clamp(0.0, 1.0);
            let p = c.p_detect_near * (-(dist - c.near_m).max(0.0) / c.range_scale_m).exp() * (1.0 - c.occlusion_weight * occlusion);
            let draw: f32 = self.rng.random();
            if draw >= p {
                continue;
            }
            let mut category = inst.category.clone();
            if self.rng.random::<f32>() < c.p_confusion {
                category = self.confuse(&category, vocabulary);
            }
            erode(&mut grid, bw, bh, c.mask_erosion_px);
            let mask: Vec<u32> = (0..bw * bh).filter(|&k| grid[k]).map(|k| (acc.y0 + (k / bw) as u32) * w + acc.x0 + (k % bw) as u32).collect();
            if mask.is_empty() {
                continue;
            }
            let score = (p * (0.85 + 0.15 * self.rng.random::<f32>())).clamp(0.05, 1.0);
            dets.push(Detection { category, score, bbox: [acc.x0, acc.y0, acc.x1, acc.y1], mask });
        }
        // False positive: a vocabulary label on another visible object, or on a random box.
        if self.rng.random::<f32>() < c.p_false_positive && !vocabulary.is_empty() {
            let host = if hosts.is_empty() { None } else { Some(hosts[self.rng.random_range(0..hosts.len())].clone()) };
            let (bbox, mask, own) = match host {
                Some((id, acc, cat)) => {
                    let mask: Vec<u32> = (acc.y0..acc.y1).flat_map(|y| (acc.x0..acc.x1).map(move |x| y * w + x)).filter(|&i| ids[i as usize] == id).collect();
                    ([acc.x0, acc.y0, acc.x1, acc.y1], mask, cat)
                }
                None => {
                    let bw = self.rng.random_range(w / 10..=w / 4).max(2);
                    let bh = self.rng.random_range(h / 10..=h / 4).max(2);
                    let x0 = self.rng.random_range(0..w - bw);
                    let y0 = self.rng.random_range(0..h - bh);
                    let b = [x0, y0, x0 + bw, y0 + bh];
                    (b, mask_from_box(b, obs.depth, w, min_d, max_d, 0.3), String::new())
                }
            };
            let cands: Vec<&String> = vocabulary.iter().filter(|v| **v != own).collect();
            if !mask.is_empty() && !cands.is_empty() {
                let category = cands[self.rng.random_range(0..cands.len())].clone();
                let score = self.rng.random_range(0.3..0.6);
                dets.push(Detection { category, score, bbox, mask });
            }
        }
        Ok(dets)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use api::SensorSpec;
    use api::{AgentPose, OracleView, VisibleInstance};

    /// A 64×48 view: a chair (id 1) as a 16×16 block whose depth is `d`, background (wall, id 2) at 4.9 m.
    fn view(d: f32) -> (SensorSpec, Vec<u8>, Vec<f32>, Vec<u32>, Vec<VisibleInstance>) {
        let sensor = SensorSpec { width: 64, height: 48, ..SensorSpec::default() };
        let mut depth = vec![4.9f32; 64 * 48];
        let mut ids = vec![2u32; 64 * 48];
        for y in 16..32 {
            for x in 24..40 {
                depth[y * 64 + x] = d;
                ids[y * 64 + x] = 1;
            }
        }
        // The chair's AABB projects to about its visible block (a cube facing the camera, 0.5 m at distance d).
        let half = 8.0 / sensor.intrinsics().fx * d;
        let inst = |id: u32, cat: &str, min: Vec3, max: Vec3| VisibleInstance {
            id,
            category: cat.into(),
            room: None,
            aabb_min: min,
            aabb_max: max,
            attributes: Default::default(),
            pixels: ids.iter().filter(|&&i| i == id).count() as u32,
        };
        let cam_y = 0.88;
        let instances = vec![
            inst(1, "chair", Vec3::new(-half, cam_y - half, -d - 2.0 * half), Vec3::new(half, cam_y + half, -d)),
            inst(2, "wall", Vec3::new(-9.0, 0.0, -5.0), Vec3::new(9.0, 3.0, -4.9)),
        ];
        (sensor, vec![0; 64 * 48 * 3], depth, ids, instances)
    }

    /// Whether a detection's mask lies on the chair (instance 1).
    fn on_chair(d: &Detection, ids: &[u32]) -> bool {
        !d.mask.is_empty() && d.mask.iter().all(|&i| ids[i as usize] == 1)
    }

    #[test]
    fn without_an_oracle_view_it_says_which_key_to_set() {
        let (sensor, rgb, depth, _, _) = view(1.0);
        let obs = Observation { step: 0, sensor: &sensor, width: 64, height: 48, rgb: &rgb, depth: &depth, pose: AgentPose::default(), collided: false };
        let e = OracleDetector::new(OracleNoise::default()).detect(&obs, None, &["chair".to_string()]).unwrap_err();
        assert!(e.0.contains("oracle.perception"), "{}", e.0);
    }

    fn detect_rate(cfg: &OracleNoise, d: f32, trials: u64) -> (f32, Vec<Detection>) {
        let (sensor, rgb, depth, ids, instances) = view(d);
        let obs = Observation { step: 0, sensor: &sensor, width: 64, height: 48, rgb: &rgb, depth: &depth, pose: AgentPose::default(), collided: false };
        let oracle = OracleView { scene: "test", width: 64, height: 48, instance_ids: &ids, visible: &instances };
        let vocab = vec!["chair".to_string(), "sofa".to_string(), "bed".to_string()];
        let mut det = OracleDetector::new(cfg.clone());
        let mut hits = 0;
        let mut last = Vec::new();
        for s in 0..trials {
            det.reset(s);
            let d = det.detect(&obs, Some(&oracle), &vocab).unwrap();
            if d.iter().any(|x| on_chair(x, &ids) && x.category == "chair") {
                hits += 1;
            }
            last = d;
        }
        (hits as f32 / trials as f32, last)
    }

    #[test]
    fn noise_free_config_reports_the_exact_mask() {
        let cfg = OracleNoise {
            p_detect_near: 1.0,
            occlusion_weight: 0.0,
            p_confusion: 0.0,
            p_false_positive: 0.0,
            mask_erosion_px: 0,
            min_pixels: 10,
            ..Default::default()
        };
        let (rate, dets) = detect_rate(&cfg, 1.0, 5);
        assert_eq!(rate, 1.0);
        assert_eq!(dets.len(), 1);
        assert_eq!(dets[0].mask.len(), 256);
        assert_eq!(dets[0].bbox, [24, 16, 40, 32]);
    }

    #[test]
    fn misses_grow_with_distance_and_masks_are_eroded() {
        let cfg = OracleNoise { min_pixels: 10, ..Default::default() };
        let (near, dets) = detect_rate(&cfg, 1.0, 300);
        let (far, _) = detect_rate(&cfg, 4.5, 300);
        assert!(near > 0.8 && near < 1.0, "near detection rate {near}");
        assert!(far < near - 0.3, "far {far} vs near {near}");
        // Erosion by 2 px: a 16×16 block keeps 12×12.
        let ids = view(1.0).3;
        if let Some(d) = dets.iter().find(|d| on_chair(d, &ids) && d.category == "chair") {
            assert_eq!(d.mask.len(), 144);
        }
    }

    #[test]
    fn confusions_and_false_positives_happen_at_their_rates() {
        let cfg = OracleNoise { p_detect_near: 1.0, occlusion_weight: 0.0, p_confusion: 1.0, p_false_positive: 0.0, min_pixels: 10, ..Default::default() };
        let (rate, dets) = detect_rate(&cfg, 1.0, 20);
        assert_eq!(rate, 0.0, "always confused");
        assert_eq!(dets[0].category, "sofa", "the configured confusion pair");
        let cfg = OracleNoise { p_detect_near: 0.0, p_false_positive: 1.0, min_pixels: 10, ..Default::default() };
        let (_, dets) = detect_rate(&cfg, 1.0, 1);
        assert_eq!(dets.len(), 1, "one false positive per frame");
        let ids = view(1.0).3;
        assert_ne!((dets[0].category.as_str(), on_chair(&dets[0], &ids)), ("chair", true));
    }
}
