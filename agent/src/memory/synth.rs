//! A tiny ray caster for tests and the memory benchmark: axis-aligned boxes (episode frame) rendered into planar
//! depth and an instance mask from an agent pose, with the sensor model the agent uses (`mapping::camera_pose`,
//! `SensorSpec::intrinsics`).

use crate::mapping::camera_pose;
use crate::perception::Detection;
use api::AgentPose;
use api::SensorSpec;
use glam::Vec3;

#[derive(Clone, Debug)]
pub struct SynthBox {
    pub id: u32,
    pub category: String,
    pub min: Vec3,
    pub max: Vec3,
}

/// Planar depth (metres, `min_depth_m` where nothing is hit, clipped to the sensor range) and instance ids.
pub fn render(boxes: &[SynthBox], sensor: &SensorSpec, pose: &AgentPose) -> (Vec<f32>, Vec<u32>) {
    let k = sensor.intrinsics();
    let (cam, rot) = camera_pose(pose, sensor);
    let (w, h) = (sensor.width as usize, sensor.height as usize);
    let mut depth = vec![sensor.min_depth_m; w * h];
    let mut ids = vec![0u32; w * h];
    for v in 0..h {
        for u in 0..w {
            let dir_cam = k.unproject(u as f32 + 0.5, v as f32 + 0.5, 1.0); // planar depth 1
            let dir = rot * dir_cam;
            let mut best = (f32::INFINITY, 0u32);
            for b in boxes {
                if let Some(t) = ray_box(cam, dir, b.min, b.max) {
                    if t < best.0 {
                        best = (t, b.id);
                    }
                }
            }
            if best.0.is_finite() {
                // t is in units of planar depth (dir has camera-z = −1).
                depth[v * w + u] = best.0.clamp(sensor.min_depth_m, sensor.max_depth_m);
                ids[v * w + u] = best.1;
            }
        }
    }
    (depth, ids)
}

fn ray_box(o: Vec3, d: Vec3, lo: Vec3, hi: Vec3) -> Option<f32> {
    let mut t0 = 0.0f32;
    let mut t1 = f32::INFINITY;
    for a in 0..3 {
        let (oa, da, la, ha) = (o[a], d[a], lo[a], hi[a]);
        if da.abs() < 1e-9 {
            if oa < la || oa > ha {
                return None;
            }
        } else {
            let (mut ta, mut tb) = ((la - oa) / da, (ha - oa) / da);
            if ta > tb {
                std::mem::swap(&mut ta, &mut tb);
            }
            t0 = t0.max(ta);
            t1 = t1.min(tb);
            if t0 > t1 {
                return None;
            }
        }
    }
    (t0 > 1e-4).then_some(t0)
}

/// One detection per visible box with at least `min_pixels` pixels (score `score`).
pub fn detections(boxes: &[SynthBox], ids: &[u32], width: u32, min_pixels: usize, score: f32) -> Vec<Detection> {
    let mut out = Vec::new();
    for b in boxes {
        let mask: Vec<u32> = ids.iter().enumerate().filter(|(_, &i)| i == b.id).map(|(k, _)| k as u32).collect();
        if mask.len() < min_pixels {
            continue;
        }
        let (mut x0, mut y0, mut x1, mut y1) = (u32::MAX, u32::MAX, 0, 0);
        for &p in &mask {
            let (x, y) = (p % width, p / width);
            x0 = x0.min(x);
            y0 = y0.min(y);
            x1 = x1.max(x + 1);
            y1 = y1.max(y + 1);
        }
        out.push(Detection { category: b.category.clone(), score, bbox: [x0, y0, x1, y1], mask });
    }
    out
}

/// A pose at floor height looking at `target` (x, z) from `from` (x, z).
pub fn look_at(from: (f32, f32), target: (f32, f32)) -> AgentPose {
    let (dx, dz) = (target.0 - from.0, target.1 - from.1);
    // yaw 0 faces −Z; counter-clockwise seen from above: forward = (−sin yaw, −cos yaw).
    let yaw = (-dx).atan2(-dz);
    AgentPose { position: Vec3::new(from.0, 0.0, from.1), yaw_rad: yaw, pitch_rad: 0.0 }
}
