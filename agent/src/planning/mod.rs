//! The deterministic local policy (paper §IV-B, after UniGoal/SemExp): fast marching ([`fmm`]) from the goal
//! over the inflated obstacle map gives a distance field; the short-term goal is the lowest-valued cell on a
//! ring of `short_term_ring_cells` around the agent that it can see in a straight line; the action turns toward
//! it when it is more than half a turn off the heading, else moves forward.
//!
//! The planner keeps two layers beside the map: `inflated` (obstacles grown by a disk of `inflation_m`,
//! stamped as obstacles appear; obstacles are never cleared so neither is this) and `collision` (cells blocked
//! after failed forward moves, UniGoal's collision map). Traversable = (not inflated, or visited by the body)
//! and not collision; the agent's own 3×3 cells always are. Unknown cells are traversable (optimistic
//! planning). Each solve runs on a window: the explored bounding box plus the agent and goal, grown by
//! `window_margin_cells`.

pub mod fmm;

use crate::config::PlannerConfig;
use crate::mapping::{CellBox, SemanticMap};
use api::Action;
use api::AgentPose;
use fmm::{Fmm, StopAt};
use glam::Vec2;

/// Wrap an angle into (−π, π] (the workspace's one definition).
pub use api::math::wrap_angle;

/// The heading (yaw, CCW from −Z) of a horizontal direction `(dx, dz)`.
pub fn yaw_of(dx: f32, dz: f32) -> f32 {
    (-dx).atan2(-dz)
}

/// The discrete action that turns toward (or moves along) a heading.
pub fn action_toward(yaw_now: f32, yaw_goal: f32, turn_deg: f32) -> Action {
    let rel = wrap_angle(yaw_goal - yaw_now);
    let half = (turn_deg * 0.5).to_radians();
    if rel > half {
        Action::TurnLeft
    } else if rel < -half {
        Action::TurnRight
    } else {
        Action::MoveForward
    }
}

/// The outcome of one planning call.
#[derive(Clone, Debug, PartialEq)]
pub struct Plan {
    /// `None` when no step improves on the agent's distance (unreachable or blocked).
    pub action: Option<Action>,
    /// FMM distance (m) from the agent to the goal set (+∞ when unreachable).
    pub distance_m: f32,
    /// The short-term goal (episode frame x, z).
    pub short_term_goal: Option<Vec2>,
}

pub struct Planner {
    size: usize,
    res: f32,
    pub inflated: Vec<u8>,
    pub collision: Vec<u8>,
    disk: Vec<(i32, i32)>,
    fmm: Fmm,
    trav: Vec<u8>,
    sources: Vec<(u32, f32)>,
    mark: Vec<u32>,
    mark_gen: u32,
    /// The window of the last solve.
    pub window: CellBox,
}

fn disk_offsets(radius_cells: f32) -> Vec<(i32, i32)> {
    let r = radius_cells.floor() as i32;
    let mut v = Vec::new();
    for dr in -r..=r {
        for dc in -r..=r {
            if ((dr * dr + dc * dc) as f32) <= radius_cells * radius_cells + 1e-3 {
                v.push((dr, dc));
            }
        }
    }
    v
}

impl Planner {
    pub fn new(size: usize, resolution_m: f32, cfg: &PlannerConfig) -> Planner {
        Planner {
            size,
            res: resolution_m,
            inflated: vec![0; size * size],
            collision: vec![0; size * size],
            disk: disk_offsets(cfg.inflation_m / resolution_m),
            fmm: Fmm::new(),
            trav: Vec::new(),
            sources: Vec::new(),
            mark: Vec::new(),
            mark_gen: 0,
            window: CellBox::EMPTY,
        }
    }

    pub fn reset(&mut self) {
        self.inflated.fill(0);
        self.collision.fill(0);
        self.window = CellBox::EMPTY;
    }

    /// Stamp the inflation disk of new obstacle cells.
    pub fn add_obstacles(&mut self, cells: &[u32]) {
        let s = self.size as i32;
        for &i in cells {
            let (r, c) = (i as i32 / s, i as i32 % s);
            for &(dr, dc) in &self.disk {
                let (rr, cc) = (r + dr, c + dc);
                if rr >= 0 && cc >= 0 && rr < s && cc < s {
                    self.inflated[(rr * s + cc) as usize] = 1;
                }
            }
        }
    }

    /// Block the cells just ahead of the body after a failed forward move: a `width_m` wide strip from
    /// `radius_m` to `radius_m + depth_m` in front of the body centre (UniGoal marks a length × col_width block
    /// 4 cells ahead). Returns how many cells were newly blocked.
    pub fn mark_collision(&mut self, map: &SemanticMap, pose: &AgentPose, radius_m: f32, width_m: f32, depth_m: f32) -> usize {
        let fwd = Vec2::new(-pose.yaw_rad.sin(), -pose.yaw_rad.cos());
        let right = Vec2::new(-fwd.y, fwd.x);
        let p0 = Vec2::new(pose.position.x, pose.position.z);
        let step = self.res * 0.5;
        let mut n = 0;
        let mut d = radius_m;
        while d <= radius_m + depth_m + 1e-4 {
            let mut l = -width_m * 0.5;
            while l <= width_m * 0.5 + 1e-4 {
                let p = p0 + fwd * d + right * l;
                let (r, c) = map.cell_of(p.x, p.y);
                if map.in_bounds(r, c) {
                    let i = map.index(r, c);
                    if self.collision[i] == 0 {
                        self.collision[i] = 1;
                        n += 1;
                    }
                }
                l += step;
            }
            d += step;
        }
        n
    }

    /// The solve window: the explored area, the agent and the extra cells, grown by the margin.
    fn window_for(&self, map: &SemanticMap, agent: (i32, i32), extra: &[u32], margin: usize) -> CellBox {
        let mut b = map.explored_box;
        b.add(agent.0, agent.1);
        let s = self.size as i32;
        for &i in extra {
            b.add(i as i32 / s, i as i32 % s);
        }
        b.expand(margin as i32, self.size)
    }

    /// Fill the traversable mask of `window` (window-local row-major).
    fn build_traversable(&mut self, map: &SemanticMap, window: CellBox, agent: (i32, i32)) {
        let (rows, cols) = (window.rows(), window.cols());
        self.trav.clear();
        self.trav.resize(rows * cols, 0);
        for r in 0..rows {
            let gr = window.r0 as usize + r;
            let base = gr * self.size + window.c0 as usize;
            let row = &mut self.trav[r * cols..(r + 1) * cols];
            for c in 0..cols {
                let i = base + c;
                row[c] = ((self.inflated[i] == 0 || map.visited[i] != 0) && self.collision[i] == 0) as u8;
            }
        }
        for dr in -1..=1 {
            for dc in -1..=1 {
                let (r, c) = (agent.0 + dr, agent.1 + dc);
                if window.contains(r, c) {
                    self.trav[(r - window.r0) as usize * cols + (c - window.c0) as usize] = 1;
                }
            }
        }
    }

    #[inline]
    fn local(&self, w: &CellBox, r: i32, c: i32) -> usize {
        (r - w.r0) as usize * w.cols() + (c - w.c0) as usize
    }

    /// Is map cell `i` traversable in the last built mask (false outside the window)?
    pub fn traversable(&self, i: u32) -> bool {
        let s = self.size as i32;
        let (r, c) = (i as i32 / s, i as i32 % s);
        self.window.contains(r, c) && self.trav[self.local(&self.window, r, c)] != 0
    }

    /// Geodesic distances (m) from the agent to `targets` (map cells), one FMM solve over the window; +∞ for
    /// unreachable targets. Stops once every target is settled.
    pub fn distances_from_agent(&mut self, map: &SemanticMap, pose: &AgentPose, targets: &[u32], cfg: &PlannerConfig) -> Vec<f32> {
        let agent = map.cell_of(pose.position.x, pose.position.z);
        let w = self.window_for(map, agent, targets, cfg.window_margin_cells);
        self.window = w;
        self.build_traversable(map, w, agent);
        if !w.contains(agent.0, agent.1) {
            return vec![f32::INFINITY; targets.len()];
        }
        let src = [(self.local(&w, agent.0, agent.1) as u32, 0.0)];
        let field = self.fmm.solve(w.cols(), w.rows(), &self.trav, &src, cfg.fmm_order, None);
        let s = self.size as i32;
        targets
            .iter()
            .map(|&t| {
                let (r, c) = (t as i32 / s, t as i32 % s);
                if w.contains(r, c) {
                    field[(r - w.r0) as usize * w.cols() + (c - w.c0) as usize] * self.res
                } else {
                    f32::INFINITY
                }
            })
            .collect()
    }

    /// Plan one step toward the set of cells within `radius_cells` of any of `goal_cells` (only traversable
    /// ones count). `turn_deg` is the body's turn angle.
    pub fn plan(&mut self, map: &SemanticMap, pose: &AgentPose, goal_cells: &[u32], radius_cells: f32, turn_deg: f32, cfg: &PlannerConfig) -> Plan {
        let none = Plan { action: None, distance_m: f32::INFINITY, short_term_goal: None };
        let agent = map.cell_of(pose.position.x, pose.position.z);
        let w = self.window_for(map, agent, goal_cells, cfg.window_margin_cells + radius_cells.ceil() as usize);
        self.window = w;
        if goal_cells.is_empty() || !w.contains(agent.0, agent.1) {
            return none;
        }
        self.build_traversable(map, w, agent);
        // Goal set: traversable cells within the radius of a goal cell (deduplicated with a generation mark).
        let n = w.rows() * w.cols();
        if self.mark.len() < n {
            self.mark.resize(n, 0);
        }
        self.mark_gen = self.mark_gen.wrapping_add(1);
        if self.mark_gen == 0 {
            self.mark.fill(0);
            self.mark_gen = 1;
        }
        let disk = disk_offsets(radius_cells);
        self.sources.clear();
        let s = self.size as i32;
        for &g in goal_cells {
            let (r, c) = (g as i32 / s, g as i32 % s);
            for &(dr, dc) in &disk {
                let (rr, cc) = (r + dr, c + dc);
                if w.contains(rr, cc) {
                    let li = self.local(&w, rr, cc);
                    if self.mark[li] != self.mark_gen {
                        self.mark[li] = self.mark_gen;
                        if self.trav[li] != 0 {
                            self.sources.push((li as u32, 0.0));
                        }
                    }
                }
            }
        }
        if self.sources.is_empty() {
            return none;
        }
        let ring = cfg.short_term_ring_cells as i32;
        let a_local = self.local(&w, agent.0, agent.1) as u32;
        let sources = std::mem::take(&mut self.sources);
        self.fmm.solve(w.cols(), w.rows(), &self.trav, &sources, cfg.fmm_order, Some(StopAt { cell: a_local, extra: ring as f32 * 1.5 + 2.0 }));
        self.sources = sources;
        let field = self.fmm.field();
        let d_agent = field[a_local as usize];
        if !d_agent.is_finite() {
            return none;
        }
        let distance_m = d_agent * self.res;
        let agent_xz = Vec2::new(pose.position.x, pose.position.z);
        // Rings: a whole forward step whose segment is clear, then the same toward a 2-cell ring; last, in a
        // bend too tight for any clear straight step (a doorway entered at an angle), the best 2-cell neighbour
        // whose own short segment is clear: the body's collision handling slides it along (without this the
        // agent stood still with a path in front of it, and gave up its frontiers one after another).
        for (radius, whole_step) in [(ring, true), (2, true), (2, false)] {
            let mut best: Option<(f32, i32, i32)> = None;
            let r2_in = ((radius - 1) * (radius - 1)) as f32;
            let r2_out = (radius * radius) as f32 + 1e-3;
            for dr in -radius..=radius {
                for dc in -radius..=radius {
                    let d2 = (dr * dr + dc * dc) as f32;
                    if d2 <= r2_in || d2 > r2_out {
                        continue;
                    }
                    let (r, c) = (agent.0 + dr, agent.1 + dc);
                    if !w.contains(r, c) {
                        continue;
                    }
                    let v = field[self.local(&w, r, c)];
                    // The body moves a whole ring radius (one forward step): the segment that long toward
                    // the cell must be clear, also for the small fallback ring.
                    let reach = (ring as f32 / (d2.sqrt())).max(1.0);
                    let far = (agent.0 + (dr as f32 * reach).round() as i32, agent.1 + (dc as f32 * reach).round() as i32);
                    if v.is_finite() && best.is_none_or(|b| v < b.0) && self.line_clear(&w, agent, (r, c)) && (!whole_step || self.line_clear(&w, agent, far)) {
                        best = Some((v, r, c));
                    }
                }
            }
            if let Some((v, r, c)) = best {
                if v < d_agent - 1e-3 {
                    let stg = map.cell_center(r, c);
                    let d = stg - agent_xz;
                    let action = action_toward(pose.yaw_rad, yaw_of(d.x, d.y), turn_deg);
                    return Plan { action: Some(action), distance_m, short_term_goal: Some(stg) };
                }
            }
        }
        // The agent is in the goal set (distance 0) or no ring cell improves.
        Plan { action: None, distance_m, short_term_goal: None }
    }

    /// All cells on the segment between two cells are traversable.
    fn line_clear(&self, w: &CellBox, a: (i32, i32), b: (i32, i32)) -> bool {
        let n = (b.0 - a.0).abs().max((b.1 - a.1).abs());
        for s in 1..=n {
            let r = a.0 + ((b.0 - a.0) as f32 * s as f32 / n as f32).round() as i32;
            let c = a.1 + ((b.1 - a.1) as f32 * s as f32 / n as f32).round() as i32;
            if !w.contains(r, c) || self.trav[self.local(w, r, c)] == 0 {
                return false;
            }
        }
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::MapConfig;
    use glam::Vec3;

    #[test]
    fn turn_and_forward_decisions() {
        // Facing −Z (yaw 0): a goal straight ahead → forward; to the left (−X) → turn left; right → right.
        assert_eq!(action_toward(0.0, yaw_of(0.0, -1.0), 30.0), Action::MoveForward);
        assert_eq!(action_toward(0.0, yaw_of(-1.0, 0.0), 30.0), Action::TurnLeft);
        assert_eq!(action_toward(0.0, yaw_of(1.0, 0.0), 30.0), Action::TurnRight);
        assert_eq!(action_toward(0.0, yaw_of(0.1, -1.0), 30.0), Action::MoveForward);
    }

    #[test]
    fn plans_around_a_wall_on_the_map() {
        let cfg = MapConfig { size_cells: 200, ..MapConfig::default() };
        let mut map = SemanticMap::new(&cfg);
        let pc = PlannerConfig::default();
        let mut pl = Planner::new(200, 0.05, &pc);
        // Known free area, with a wall 1 m ahead of the agent from x = −2 to x = 0.5.
        let mut obst = Vec::new();
        for r in 60..140 {
            for c in 60..140 {
                let i = map.index(r, c);
                map.explored[i] = 1;
            }
        }
        map.explored_box = CellBox { r0: 60, c0: 60, r1: 139, c1: 139 };
        let (wr, _) = map.cell_of(0.0, -1.0);
        let (_, c0) = map.cell_of(-2.0, 0.0);
        let (_, c1) = map.cell_of(0.5, 0.0);
        for c in c0..=c1 {
            let i = map.index(wr, c);
            map.obstacle[i] = 1;
            obst.push(i as u32);
        }
        pl.add_obstacles(&obst);
        let pose = AgentPose { position: Vec3::new(0.0, 0.0, 0.0), yaw_rad: 0.0, pitch_rad: 0.0 };
        let (gr, gc) = map.cell_of(0.0, -2.0);
        let goal = [map.index(gr, gc) as u32];
        let plan = pl.plan(&map, &pose, &goal, 1.0, 30.0, &pc);
        // Straight line 2 m; around the wall's right end (x = 0.5 + inflation) it is longer.
        assert!(plan.distance_m > 2.2 && plan.distance_m < 3.2, "{plan:?}");
        let stg = plan.short_term_goal.unwrap();
        assert!(stg.x > 0.05, "short-term goal should head right, around the wall end: {stg:?}");
        assert_eq!(plan.action, Some(Action::TurnRight));
        let d = pl.distances_from_agent(&map, &pose, &goal, &pc);
        assert!((d[0] - plan.distance_m).abs() < 0.15, "{d:?} vs {}", plan.distance_m);
    }
}
