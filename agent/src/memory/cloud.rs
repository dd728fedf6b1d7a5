//! Object point clouds: mask + depth → episode-frame points, voxel downsampling, and DBSCAN cleaning that keeps
//! the largest cluster (SG-Nav's `process_pcd`: voxel 0.025, DBSCAN eps 0.1 / min_points 10; here on 5 cm voxels
//! by default, see [`super::MemoryConfig`]).
//!
//! DBSCAN runs on a uniform hash grid with cell = eps, so a neighbour query looks at 27 cells: exact, O(n·k) on
//! voxelised clouds of a few hundred to a few thousand points, deterministic (points are visited in voxel-key
//! order) and dependency-free. (`kiddo`/`petal-clustering` would do the same job; a kd-tree buys nothing at this
//! size and the workspace avoids the extra dependency.)

use crate::mapping::camera_pose;
use api::AgentPose;
use api::SensorSpec;
use glam::Vec3;
use std::collections::HashMap;

pub type VoxelKey = (i32, i32, i32);

pub fn voxel_key(p: Vec3, size: f32) -> VoxelKey {
    ((p.x / size).floor() as i32, (p.y / size).floor() as i32, (p.z / size).floor() as i32)
}

/// Unproject the mask pixels (pixel indices `y·w + x`) whose coordinates are multiples of `pixel_step`, with valid
/// depth (strictly inside the sensor's clip range) no farther than `max_range_m`, into the episode frame.
pub fn mask_points(mask: &[u32], depth: &[f32], sensor: &SensorSpec, pose: &AgentPose, pixel_step: u32, max_range_m: f32) -> Vec<Vec3> {
    let k = sensor.intrinsics();
    let (cam, rot) = camera_pose(pose, sensor);
    let w = sensor.width.max(1);
    let s = pixel_step.max(1);
    let lo = sensor.min_depth_m + 1e-4;
    let hi = (sensor.max_depth_m - 1e-4).min(max_range_m);
    let mut out = Vec::with_capacity(mask.len() / (s * s) as usize + 1);
    for &pix in mask {
        let (u, v) = (pix % w, pix / w);
        if u % s != 0 || v % s != 0 {
            continue;
        }
        let Some(&d) = depth.get(pix as usize) else { continue };
        if !(d > lo && d < hi) {
            continue;
        }
        out.push(cam + rot * k.unproject(u as f32 + 0.5, v as f32 + 0.5, d));
    }
    out
}

/// Voxel downsampling: one point per occupied voxel, the mean of its points (Open3D `voxel_down_sample`; voxels
/// are keyed from the origin, not the cloud's min bound). Output sorted by voxel key (deterministic).
pub fn voxel_downsample(points: &[Vec3], size: f32) -> Vec<(VoxelKey, Vec3)> {
    let mut acc: HashMap<VoxelKey, (Vec3, u32)> = HashMap::with_capacity(points.len() / 2 + 1);
    for &p in points {
        let e = acc.entry(voxel_key(p, size)).or_insert((Vec3::ZERO, 0));
        e.0 += p;
        e.1 += 1;
    }
    let mut v: Vec<(VoxelKey, Vec3)> = acc.into_iter().map(|(k, (s, n))| (k, s / n as f32)).collect();
    v.sort_unstable_by_key(|e| e.0);
    v
}

/// DBSCAN labels (`None` = noise) and the number of clusters. A point is core when at least `min_points` points
/// (itself included) lie within `eps`.
pub fn dbscan(points: &[Vec3], eps: f32, min_points: usize) -> (Vec<Option<u32>>, u32) {
    let n = points.len();
    let mut labels: Vec<Option<u32>> = vec![None; n];
    if n == 0 {
        return (labels, 0);
    }
    let mut grid: HashMap<VoxelKey, Vec<u32>> = HashMap::with_capacity(n);
    for (i, &p) in points.iter().enumerate() {
        grid.entry(voxel_key(p, eps)).or_default().push(i as u32);
    }
    let eps2 = eps * eps;
    let neighbours = |i: usize, out: &mut Vec<u32>| {
        out.clear();
        let p = points[i];
        let (x, y, z) = voxel_key(p, eps);
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    if let Some(c) = grid.get(&(x + dx, y + dy, z + dz)) {
                        out.extend(c.iter().copied().filter(|&j| (points[j as usize] - p).length_squared() <= eps2));
                    }
                }
            }
        }
    };
    let mut visited = vec![false; n];
    let mut nb = Vec::new();
    let mut nb2 = Vec::new();
    let mut cluster = 0u32;
    for i in 0..n {
        if visited[i] {
            continue;
        }
        visited[i] = true;
        neighbours(i, &mut nb);
        if nb.len() < min_points {
            continue; // noise (may still become a border point of a later cluster)
        }
        labels[i] = Some(cluster);
        let mut queue: Vec<u32> = nb.clone();
        while let Some(j) = queue.pop() {
            let j = j as usize;
            if labels[j].is_none() {
                labels[j] = Some(cluster);
            }
            if visited[j] {
                continue;
            }
            visited[j] = true;
            neighbours(j, &mut nb2);
            if nb2.len() >= min_points {
                queue.extend(nb2.iter().copied().filter(|&k| !visited[k as usize] || labels[k as usize].is_none()));
            }
        }
        cluster += 1;
    }
    (labels, cluster)
}

/// Keep the largest DBSCAN cluster (ties: the lowest label). If it has fewer than `min_keep` points the cloud is
/// returned unchanged (SG-Nav's `pcd_denoise_dbscan`).
pub fn largest_cluster(voxels: Vec<(VoxelKey, Vec3)>, eps: f32, min_points: usize, min_keep: usize) -> Vec<(VoxelKey, Vec3)> {
    let pts: Vec<Vec3> = voxels.iter().map(|v| v.1).collect();
    let (labels, n) = dbscan(&pts, eps, min_points);
    if n == 0 {
        return voxels;
    }
    let mut counts = vec![0usize; n as usize];
    for l in labels.iter().flatten() {
        counts[*l as usize] += 1;
    }
    let (best, &size) = counts.iter().enumerate().max_by(|a, b| a.1.cmp(b.1).then(b.0.cmp(&a.0))).unwrap();
    if size < min_keep {
        return voxels;
    }
    voxels.into_iter().zip(labels).filter(|(_, l)| *l == Some(best as u32)).map(|(v, _)| v).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dbscan_separates_blobs_and_marks_noise() {
        let mut pts = Vec::new();
        for i in 0..5 {
            for j in 0..5 {
                pts.push(Vec3::new(i as f32 * 0.05, 0.0, j as f32 * 0.05));
                pts.push(Vec3::new(3.0 + i as f32 * 0.05, 0.0, j as f32 * 0.05));
            }
        }
        pts.push(Vec3::new(10.0, 0.0, 0.0));
        let (labels, n) = dbscan(&pts, 0.1, 4);
        assert_eq!(n, 2);
        assert_eq!(labels[50], None);
        assert_ne!(labels[0], labels[1]);
        let vox = voxel_downsample(&pts, 0.05);
        let kept = largest_cluster(vox, 0.1, 4, 5);
        assert_eq!(kept.len(), 25);
    }

    #[test]
    fn voxel_downsample_averages_per_voxel() {
        let pts = [Vec3::new(0.01, 0.01, 0.01), Vec3::new(0.03, 0.03, 0.03), Vec3::new(0.2, 0.0, 0.0)];
        let v = voxel_downsample(&pts, 0.05);
        assert_eq!(v.len(), 2);
        assert!((v[0].1 - Vec3::splat(0.02)).length() < 1e-6);
    }
}
