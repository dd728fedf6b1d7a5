//! The semantic occupancy map `M_occ ∈ R^{M×M×C}` (paper §IV-B) built from depth and pose by inverse
//! projection, and its frontiers ([`frontier`]).
//!
//! Layout (SemExp/UniGoal's channel order): structural layers `obstacle`, `explored`, `current` (the agent's
//! footprint now), `visited` (its trajectory), then C semantic layers (counts of detection points per cell, one
//! per [`MapConfig::semantic_categories`] entry). The map is `size × size` cells of `resolution_m`, in the
//! episode frame: the start pose is the centre cell, column = x (right), row = z (backward of the start).
//!
//! Free space: a cell is *explored* when a depth point with height in `[floor_min, obstacle_max]` above the
//! agent's floor lands in it, or when it lies on the 2-D ray from the camera to the farthest floor point of
//! an image column (free-space carving; the floor right in front of the robot is below the camera's field of
//! view). A cell is an *obstacle* once `obstacle_min_points` obstacle-band points land in it in one frame;
//! obstacles are never cleared (SemExp fuses by max). *Free* = explored and not obstacle.

pub mod frontier;

use crate::config::MapConfig;
use api::AgentPose;
use api::SensorSpec;
use glam::{Quat, Vec2, Vec3};

/// An inclusive cell rectangle (rows `r0..=r1`, columns `c0..=c1`); empty when `r0 > r1`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CellBox {
    pub r0: i32,
    pub c0: i32,
    pub r1: i32,
    pub c1: i32,
}

impl CellBox {
    pub const EMPTY: CellBox = CellBox { r0: i32::MAX, c0: i32::MAX, r1: i32::MIN, c1: i32::MIN };
    pub fn is_empty(&self) -> bool {
        self.r0 > self.r1 || self.c0 > self.c1
    }
    pub fn add(&mut self, r: i32, c: i32) {
        self.r0 = self.r0.min(r);
        self.r1 = self.r1.max(r);
        self.c0 = self.c0.min(c);
        self.c1 = self.c1.max(c);
    }
    pub fn union(&self, o: &CellBox) -> CellBox {
        CellBox { r0: self.r0.min(o.r0), c0: self.c0.min(o.c0), r1: self.r1.max(o.r1), c1: self.c1.max(o.c1) }
    }
    /// Grown by `m` cells and clamped to a `size × size` grid.
    pub fn expand(&self, m: i32, size: usize) -> CellBox {
        if self.is_empty() {
            return *self;
        }
        let s = size as i32 - 1;
        CellBox { r0: (self.r0 - m).max(0), c0: (self.c0 - m).max(0), r1: (self.r1 + m).min(s), c1: (self.c1 + m).min(s) }
    }
    pub fn intersects(&self, o: &CellBox) -> bool {
        !(self.is_empty() || o.is_empty() || self.r1 < o.r0 || o.r1 < self.r0 || self.c1 < o.c0 || o.c1 < self.c0)
    }
    pub fn contains(&self, r: i32, c: i32) -> bool {
        r >= self.r0 && r <= self.r1 && c >= self.c0 && c <= self.c1
    }
    pub fn rows(&self) -> usize {
        if self.is_empty() {
            0
        } else {
            (self.r1 - self.r0 + 1) as usize
        }
    }
    pub fn cols(&self) -> usize {
        if self.is_empty() {
            0
        } else {
            (self.c1 - self.c0 + 1) as usize
        }
    }
}

/// The camera's pose in the episode frame for an agent pose and sensor mount.
pub fn camera_pose(pose: &AgentPose, sensor: &SensorSpec) -> (Vec3, Quat) {
    let body = Quat::from_rotation_y(pose.yaw_rad);
    (pose.position + body * Vec3::from(sensor.position), body * Quat::from_rotation_x(pose.pitch_rad))
}

/// What one depth integration did.
#[derive(Clone, Debug, Default)]
pub struct IntegrateStats {
    pub points: usize,
    pub obstacle_points: usize,
    pub new_explored: usize,
    /// Cells that became obstacles in this frame.
    pub new_obstacles: Vec<u32>,
}

pub struct SemanticMap {
    pub size: usize,
    pub resolution_m: f32,
    pub obstacle: Vec<u8>,
    pub explored: Vec<u8>,
    pub current: Vec<u8>,
    pub visited: Vec<u8>,
    /// `semantic[k][cell]`: detection points of category `categories[k]` (saturating count).
    pub semantic: Vec<Vec<u8>>,
    pub categories: Vec<String>,
    /// Cells changed (explored or obstacle) since [`SemanticMap::take_changed`].
    changed: CellBox,
    /// Bounding box of everything explored so far.
    pub explored_box: CellBox,
    last_agent_cell: Option<(i32, i32)>,
    current_cells: Vec<u32>,
    // Per-frame scratch: obstacle point counts and the cells they touched.
    scratch_count: Vec<u8>,
    scratch_cells: Vec<u32>,
    column_buf: Vec<(f32, Vec3)>,
}

impl SemanticMap {
    pub fn new(cfg: &MapConfig) -> SemanticMap {
        let n = cfg.size_cells * cfg.size_cells;
        SemanticMap {
            size: cfg.size_cells,
            resolution_m: cfg.resolution_m,
            obstacle: vec![0; n],
            explored: vec![0; n],
            current: vec![0; n],
            visited: vec![0; n],
            semantic: vec![vec![0; n]; cfg.semantic_categories.len()],
            categories: cfg.semantic_categories.clone(),
            changed: CellBox::EMPTY,
            explored_box: CellBox::EMPTY,
            last_agent_cell: None,
            current_cells: Vec::new(),
            scratch_count: vec![0; n],
            scratch_cells: Vec::new(),
            column_buf: Vec::new(),
        }
    }

    /// Clear everything (new episode). `goal_category` takes the last semantic channel when not listed.
    pub fn reset(&mut self, base_categories: &[String], goal_category: Option<&str>) {
        for v in [&mut self.obstacle, &mut self.explored, &mut self.current, &mut self.visited] {
            v.fill(0);
        }
        for s in &mut self.semantic {
            s.fill(0);
        }
        self.categories = base_categories.to_vec();
        if let Some(g) = goal_category {
            if !g.is_empty() && !self.categories.iter().any(|c| c == g) {
                *self.categories.last_mut().unwrap() = g.to_string();
            }
        }
        self.changed = CellBox::EMPTY;
        self.explored_box = CellBox::EMPTY;
        self.last_agent_cell = None;
        self.current_cells.clear();
    }

    pub fn channel_of(&self, category: &str) -> Option<usize> {
        self.categories.iter().position(|c| c == category)
    }

    #[inline]
    pub fn index(&self, r: i32, c: i32) -> usize {
        r as usize * self.size + c as usize
    }
    #[inline]
    pub fn in_bounds(&self, r: i32, c: i32) -> bool {
        r >= 0 && c >= 0 && (r as usize) < self.size && (c as usize) < self.size
    }
    /// Cell (row, col) of an episode-frame point (x, z).
    #[inline]
    pub fn cell_of(&self, x: f32, z: f32) -> (i32, i32) {
        let h = (self.size / 2) as i32;
        ((z / self.resolution_m).floor() as i32 + h, (x / self.resolution_m).floor() as i32 + h)
    }
    /// Episode-frame (x, z) of a cell centre.
    #[inline]
    pub fn cell_center(&self, r: i32, c: i32) -> Vec2 {
        let h = (self.size / 2) as i32;
        Vec2::new((c - h) as f32 + 0.5, (r - h) as f32 + 0.5) * self.resolution_m
    }
    #[inline]
    pub fn is_free(&self, i: usize) -> bool {
        self.explored[i] != 0 && self.obstacle[i] == 0
    }

    /// The changed region since the last call, and reset it.
    pub fn take_changed(&mut self) -> CellBox {
        std::mem::replace(&mut self.changed, CellBox::EMPTY)
    }

    #[inline]
    fn mark_explored(&mut self, r: i32, c: i32, stats: &mut IntegrateStats) {
        if self.in_bounds(r, c) {
            let i = self.index(r, c);
            if self.explored[i] == 0 {
                self.explored[i] = 1;
                self.changed.add(r, c);
                self.explored_box.add(r, c);
                stats.new_explored += 1;
            }
        }
    }

    /// Free-space carving along the 2-D segment between two cells (Bresenham), endpoints included.
    fn carve(&mut self, a: (i32, i32), b: (i32, i32), stats: &mut IntegrateStats) {
        let (mut r, mut c) = a;
        let dr = (b.0 - a.0).abs();
        let dc = (b.1 - a.1).abs();
        let sr = if b.0 >= a.0 { 1 } else { -1 };
        let sc = if b.1 >= a.1 { 1 } else { -1 };
        let mut err = dc - dr;
        loop {
            self.mark_explored(r, c, stats);
            if (r, c) == b {
                break;
            }
            let e2 = 2 * err;
            if e2 > -dr {
                err -= dr;
                c += sc;
            }
            if e2 < dc {
                err += dc;
                r += sr;
            }
        }
    }

    /// Integrate one depth frame (planar metres, clipped as habitat-lab clips) taken at `pose`.
    pub fn integrate_depth(&mut self, depth: &[f32], sensor: &SensorSpec, pose: &AgentPose, cfg: &MapConfig) -> IntegrateStats {
        let mut stats = IntegrateStats::default();
        let (w, h) = (sensor.width as usize, sensor.height as usize);
        if depth.len() != w * h {
            return stats;
        }
        let k = sensor.intrinsics();
        let (cam, rot) = camera_pose(pose, sensor);
        let floor_y = pose.position.y;
        let range = cfg.max_range_m.min(sensor.max_depth_m);
        // Clipped pixels carry no range: habitat-lab writes min_depth for "no hit" and max_depth beyond range.
        let lo = sensor.min_depth_m + 1e-4;
        let hi = sensor.max_depth_m - 1e-4;
        let cam_cell = self.cell_of(cam.x, cam.z);
        let stride = cfg.pixel_stride as usize;
        let off = stride / 2;
        let mut col_buf = std::mem::take(&mut self.column_buf);
        for u in (off..w).step_by(stride) {
            col_buf.clear();
            for v in (off..h).step_by(stride) {
                let d = depth[v * w + u];
                if !(d > lo && d < hi) || d > range {
                    continue;
                }
                let p = cam + rot * k.unproject(u as f32 + 0.5, v as f32 + 0.5, d);
                let height = p.y - floor_y;
                if height < cfg.floor_min_height_m || height > cfg.obstacle_max_height_m {
                    continue;
                }
                stats.points += 1;
                let (r, c) = self.cell_of(p.x, p.z);
                if !self.in_bounds(r, c) {
                    continue;
                }
                self.mark_explored(r, c, &mut stats);
                if height >= cfg.obstacle_min_height_m {
                    stats.obstacle_points += 1;
                    let i = self.index(r, c);
                    if self.scratch_count[i] == 0 {
                        self.scratch_cells.push(i as u32);
                    }
                    self.scratch_count[i] = self.scratch_count[i].saturating_add(1);
                } else if height <= cfg.floor_max_height_m {
                    let hd = Vec2::new(p.x - cam.x, p.z - cam.z).length();
                    col_buf.push((hd, p));
                }
            }
            // Carve to the farthest floor point of this column.
            if let Some(&(_, p)) = col_buf.iter().max_by(|a, b| a.0.total_cmp(&b.0)) {
                let end = self.cell_of(p.x, p.z);
                self.carve(cam_cell, end, &mut stats);
            }
        }
        self.column_buf = col_buf;
        for &i in &self.scratch_cells {
            let i = i as usize;
            if self.scratch_count[i] >= cfg.obstacle_min_points && self.obstacle[i] == 0 {
                self.obstacle[i] = 1;
                let (r, c) = ((i / self.size) as i32, (i % self.size) as i32);
                self.changed.add(r, c);
                stats.new_obstacles.push(i as u32);
            }
            self.scratch_count[i] = 0;
        }
        self.scratch_cells.clear();
        stats
    }

    /// Mark the agent's footprint (a disk of `radius_m`) as current and explored, and its trajectory as visited.
    pub fn update_agent(&mut self, pose: &AgentPose, radius_m: f32) {
        let mut stats = IntegrateStats::default();
        for &i in &self.current_cells {
            self.current[i as usize] = 0;
        }
        self.current_cells.clear();
        let (r0, c0) = self.cell_of(pose.position.x, pose.position.z);
        let rad = (radius_m / self.resolution_m).ceil() as i32;
        for dr in -rad..=rad {
            for dc in -rad..=rad {
                if dr * dr + dc * dc <= rad * rad {
                    let (r, c) = (r0 + dr, c0 + dc);
                    if self.in_bounds(r, c) {
                        let i = self.index(r, c);
                        self.current[i] = 1;
                        self.current_cells.push(i as u32);
                        self.mark_explored(r, c, &mut stats);
                    }
                }
            }
        }
        let from = self.last_agent_cell.unwrap_or((r0, c0));
        // Visited: the segment since the last step.
        let (mut r, mut c) = from;
        let n = (r0 - r).abs().max((c0 - c).abs()).max(1);
        for s in 0..=n {
            r = from.0 + (r0 - from.0) * s / n;
            c = from.1 + (c0 - from.1) * s / n;
            if self.in_bounds(r, c) {
                let i = self.index(r, c);
                self.visited[i] = 1;
            }
        }
        self.last_agent_cell = Some((r0, c0));
    }

    /// Project the pixels of a detection mask (pixel indices) with valid depth into the map: bump the
    /// category's semantic channel (if mapped) and return the episode-frame points (x, z) of every `step`-th pixel.
    pub fn integrate_detection(
        &mut self,
        mask: &[u32],
        category: &str,
        depth: &[f32],
        sensor: &SensorSpec,
        pose: &AgentPose,
        cfg: &MapConfig,
        step: usize,
    ) -> Vec<Vec2> {
        let k = sensor.intrinsics();
        let (cam, rot) = camera_pose(pose, sensor);
        let w = sensor.width as usize;
        let lo = sensor.min_depth_m + 1e-4;
        let hi = sensor.max_depth_m - 1e-4;
        let range = cfg.max_range_m.min(sensor.max_depth_m);
        let ch = self.channel_of(category);
        let mut pts = Vec::new();
        for &pix in mask.iter().step_by(step.max(1)) {
            let pix = pix as usize;
            let Some(&d) = depth.get(pix) else { continue };
            if !(d > lo && d < hi) || d > range {
                continue;
            }
            let (u, v) = (pix % w, pix / w);
            let p = cam + rot * k.unproject(u as f32 + 0.5, v as f32 + 0.5, d);
            let (r, c) = self.cell_of(p.x, p.z);
            if !self.in_bounds(r, c) {
                continue;
            }
            if let Some(ch) = ch {
                let i = self.index(r, c);
                self.semantic[ch][i] = self.semantic[ch][i].saturating_add(1);
            }
            pts.push(Vec2::new(p.x, p.z));
        }
        pts
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A synthetic planar-depth image of a wall (the plane z = −wall_z in the camera's frame, i.e. facing the
    /// camera) above a floor, seen from a level camera at `cam_h`.
    fn wall_depth(sensor: &SensorSpec, wall_dist: f32, cam_h: f32) -> Vec<f32> {
        let k = sensor.intrinsics();
        let (w, h) = (sensor.width as usize, sensor.height as usize);
        let mut d = vec![sensor.min_depth_m; w * h];
        for v in 0..h {
            for u in 0..w {
                let ray = k.unproject(u as f32 + 0.5, v as f32 + 0.5, 1.0); // planar depth 1
                                                                            // Floor hit: height cam_h + ray.y·t = 0 → t = cam_h / −ray.y (planar depth t).
                let t_floor = if ray.y < 0.0 { cam_h / -ray.y } else { f32::INFINITY };
                let t = t_floor.min(wall_dist);
                d[v * w + u] = t.clamp(sensor.min_depth_m, sensor.max_depth_m);
            }
        }
        d
    }

    #[test]
    fn wall_lands_on_the_right_cells() {
        let sensor = SensorSpec::default();
        let cfg = MapConfig::default();
        let mut m = SemanticMap::new(&cfg);
        // Agent at (1.0, 0, 0.5) facing −Z (yaw 0); a wall 3 m ahead → plane z = 0.5 − 3 = −2.5.
        let pose = AgentPose { position: Vec3::new(1.0, 0.0, 0.5), yaw_rad: 0.0, pitch_rad: 0.0 };
        let depth = wall_depth(&sensor, 3.0, 0.88);
        let st = m.integrate_depth(&depth, &sensor, &pose, &cfg);
        assert!(st.obstacle_points > 100, "{st:?}");
        let wall_row = m.cell_of(0.0, -2.5 - 0.001).0; // the wall plane is the cell boundary; points sit on it
        let mut obst_rows = std::collections::BTreeMap::new();
        for i in 0..m.obstacle.len() {
            if m.obstacle[i] != 0 {
                *obst_rows.entry((i / m.size) as i32).or_insert(0) += 1;
            }
        }
        let rows: Vec<_> = obst_rows.keys().copied().collect();
        assert!(rows.iter().all(|&r| (r - wall_row).abs() <= 1), "obstacle rows {rows:?}, wall row {wall_row}");
        // The wall spans the horizontal FOV: half-width 3·tan(39.5°) = 2.47 m around x = 1.
        let cols: Vec<i32> = (0..m.obstacle.len()).filter(|&i| m.obstacle[i] != 0).map(|i| (i % m.size) as i32).collect();
        let (cmin, cmax) = (*cols.iter().min().unwrap(), *cols.iter().max().unwrap());
        let half = 3.0 * (39.5f32).to_radians().tan();
        assert!((m.cell_of(1.0 - half, 0.0).1 - cmin).abs() <= 2, "{cmin}");
        assert!((m.cell_of(1.0 + half, 0.0).1 - cmax).abs() <= 2, "{cmax}");
        // Floor between the camera and the wall is explored and free; behind the wall unknown.
        let (r, c) = m.cell_of(1.0, -1.0);
        assert!(m.is_free(m.index(r, c)));
        let (r, c) = m.cell_of(1.0, 0.0); // below the camera's view but carved
        assert!(m.is_free(m.index(r, c)));
        let (r, c) = m.cell_of(1.0, -3.5);
        assert_eq!(m.explored[m.index(r, c)], 0);
        // Behind the agent: unknown.
        let (r, c) = m.cell_of(1.0, 1.5);
        assert_eq!(m.explored[m.index(r, c)], 0);
    }

    #[test]
    fn rotated_pose_rotates_the_projection() {
        let sensor = SensorSpec::default();
        let cfg = MapConfig::default();
        let mut m = SemanticMap::new(&cfg);
        // Yaw +90° (CCW from above): facing −X. The wall 2 m ahead is the plane x = −2.
        let pose = AgentPose { position: Vec3::ZERO, yaw_rad: std::f32::consts::FRAC_PI_2, pitch_rad: 0.0 };
        m.integrate_depth(&wall_depth(&sensor, 2.0, 0.88), &sensor, &pose, &cfg);
        let wall_col = m.cell_of(-2.0 - 0.001, 0.0).1;
        for i in 0..m.obstacle.len() {
            if m.obstacle[i] != 0 {
                assert!(((i % m.size) as i32 - wall_col).abs() <= 1);
            }
        }
        let (r, c) = m.cell_of(-1.0, 0.0);
        assert!(m.is_free(m.index(r, c)));
    }
}
