//! Any-angle geodesic distance fields (Lazy Theta* run as a multi-source Dijkstra over navmesh nodes).

use super::{MinItem, NavMesh, NodeId, DIRS, NONE};
use glam::Vec3;
use std::collections::BinaryHeap;

/// Geodesic distance from every navmesh node to the nearest of a set of target points.
///
/// Build once per target set (e.g. an episode's view points), then query many start points cheaply.
#[derive(Clone, Debug)]
pub struct DistanceField<'a> {
    nav: &'a NavMesh,
    /// Distance to the nearest target, per node (+∞ when unreachable).
    g: Vec<f32>,
    /// Parent node on the any-angle path toward the target; `NONE` for source nodes.
    parent: Vec<NodeId>,
    /// Anchor point of each node: its cell centre, or the projected target for source nodes.
    anchor: Vec<Vec3>,
    /// Whether any target projected onto the navmesh.
    any_source: bool,
}

impl<'a> DistanceField<'a> {
    /// Targets that do not project onto the navmesh are skipped, as habitat-sim's `find_path` does.
    pub fn new(nav: &'a NavMesh, targets: &[Vec3]) -> Self {
        let n = nav.node_count();
        let mut f = DistanceField {
            nav,
            g: vec![f32::INFINITY; n],
            parent: vec![NONE; n],
            anchor: (0..n as NodeId).map(|i| nav.node_pos(i)).collect(),
            any_source: false,
        };
        let mut heap = BinaryHeap::new();
        for t in targets {
            if let Some((node, q)) = nav.project(*t) {
                f.any_source = true;
                // Two targets in one cell: keep one (the first); both are within a cell of each other.
                if f.g[node as usize] > 0.0 {
                    f.g[node as usize] = 0.0;
                    f.anchor[node as usize] = q;
                    heap.push(MinItem(0.0, node));
                }
            }
        }
        let mut closed = vec![false; n];
        while let Some(MinItem(d, s)) = heap.pop() {
            let su = s as usize;
            if closed[su] || d > f.g[su] {
                continue;
            }
            // Lazy Theta*: verify the optimistic parent; fall back to the best closed neighbour.
            let p = f.parent[su];
            if p != NONE && !nav.line_of_sight(p, f.anchor[p as usize], s) {
                let mut best = (f32::INFINITY, NONE);
                for &b in &nav.links[su] {
                    if b != NONE && closed[b as usize] {
                        let c = f.g[b as usize] + f.anchor[b as usize].distance(f.anchor[su]);
                        if c < best.0 {
                            best = (c, b);
                        }
                    }
                }
                f.g[su] = best.0;
                f.parent[su] = best.1;
            }
            closed[su] = true;
            // Optimistic parent for neighbours: s's parent (or s itself for sources).
            let (pp, gp) = match f.parent[su] {
                NONE => (s, f.g[su]),
                p => (p, f.g[p as usize]),
            };
            for &b in &nav.links[su] {
                if b == NONE || closed[b as usize] {
                    continue;
                }
                let c = gp + f.anchor[pp as usize].distance(f.anchor[b as usize]);
                if c < f.g[b as usize] {
                    f.g[b as usize] = c;
                    f.parent[b as usize] = pp;
                    heap.push(MinItem(c, b));
                }
            }
        }
        f
    }

    /// Geodesic distance from `p` to the nearest target: +∞ when unreachable or when `p` does not project.
    pub fn distance(&self, p: Vec3) -> f32 {
        self.entry(p).map(|(d, _, _)| d).unwrap_or(f32::INFINITY)
    }

    /// `(distance, first node to head for, projected p)`.
    fn entry(&self, p: Vec3) -> Option<(f32, NodeId, Vec3)> {
        if !self.any_source {
            return None;
        }
        let (q, pp) = self.nav.project(p)?;
        let qu = q as usize;
        if !self.g[qu].is_finite() {
            return None;
        }
        let mut best = (pp.distance(self.anchor[qu]) + self.g[qu], q);
        let par = self.parent[qu];
        if par != NONE && self.nav.line_of_sight(q, pp, par) {
            let c = pp.distance(self.anchor[par as usize]) + self.g[par as usize];
            if c < best.0 {
                best = (c, par);
            }
        }
        Some((best.0, best.1, pp))
    }

    /// The any-angle path from the projection of `p` to the nearest target; `None` when unreachable.
    pub fn path(&self, p: Vec3) -> Option<Vec<Vec3>> {
        let (_, mut n, pp) = self.entry(p)?;
        let mut pts = vec![pp];
        let mut guard = 0;
        loop {
            let a = self.anchor[n as usize];
            if pts.last().is_none_or(|l| l.distance_squared(a) > 1e-10) {
                pts.push(a);
            }
            let par = self.parent[n as usize];
            if par == NONE || guard > self.nav.node_count() {
                break;
            }
            n = par;
            guard += 1;
        }
        Some(pts)
    }

    /// Distance at a node (for planners that walk the field).
    pub fn node_distance(&self, n: u32) -> f32 {
        self.g[n as usize]
    }
}

impl NavMesh {
    /// Whether the straight 2-D segment from `start_pt` (inside node `from`'s cell) to node `to`'s anchor crosses
    /// only linked cells (so it stays on the navmesh and on connected floors).
    pub(crate) fn line_of_sight(&self, from: NodeId, start_pt: Vec3, to: NodeId) -> bool {
        let cs = self.cs();
        let end = self.node_pos(to);
        let (mut cx, mut cz) = self.col_xz(self.node_col[from as usize]);
        let (tx, tz) = self.col_xz(self.node_col[to as usize]);
        let (ox, oz) = (self.origin[0], self.origin[1]);
        // Grid-space coordinates.
        let (sx, sz) = ((start_pt.x - ox) / cs, (start_pt.z - oz) / cs);
        let (ex, ez) = ((end.x - ox) / cs, (end.z - oz) / cs);
        let (dx, dz) = (ex - sx, ez - sz);
        let step_x: i32 = if dx > 0.0 { 1 } else { -1 };
        let step_z: i32 = if dz > 0.0 { 1 } else { -1 };
        let inv = |d: f32| if d.abs() < 1e-12 { f32::INFINITY } else { 1.0 / d.abs() };
        let (tdx, tdz) = (inv(dx), inv(dz));
        let frac = |s: f32, c: i32, step: i32| if step > 0 { (c + 1) as f32 - s } else { s - c as f32 };
        let mut t_max_x = if dx.abs() < 1e-12 { f32::INFINITY } else { frac(sx, cx, step_x) * tdx };
        let mut t_max_z = if dz.abs() < 1e-12 { f32::INFINITY } else { frac(sz, cz, step_z) * tdz };
        let dir_index = |ddx: i32, ddz: i32| DIRS.iter().position(|&d| d == (ddx, ddz)).unwrap();
        let mut node = from;
        let mut guard = 0;
        while (cx, cz) != (tx, tz) {
            guard += 1;
            if guard > (self.dims[0] + self.dims[1]) as i32 * 2 {
                return false;
            }
            let (mx, mz);
            if (t_max_x - t_max_z).abs() < 1e-6 {
                // Through a corner: a diagonal move needs the diagonal link (which implies both cardinals).
                mx = step_x;
                mz = step_z;
                t_max_x += tdx;
                t_max_z += tdz;
            } else if t_max_x < t_max_z {
                mx = step_x;
                mz = 0;
                t_max_x += tdx;
            } else {
                mx = 0;
                mz = step_z;
                t_max_z += tdz;
            }
            let next = self.links[node as usize][dir_index(mx, mz)];
            if next == NONE {
                return false;
            }
            node = next;
            cx += mx;
            cz += mz;
        }
        node == to
    }
}
