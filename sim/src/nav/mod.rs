//! Navmesh and geodesics.
//!
//! The navmesh is a Recast-style walkable heightfield: the scene is voxelised into columns of solid spans
//! (cell size 5 cm like habitat-sim's default), walkable span tops with enough clearance for the body become
//! nodes, neighbouring nodes connect when the step between them is at most `max_climb_m`, and the walkable
//! area is eroded by the body radius. Geodesic distances are any-angle (Lazy Theta*) shortest paths over the
//! nodes, measured as 3-D polyline length, with +∞ for unreachable targets as habitat-sim's `find_path` gives.
//!
//! Why not Recast/Detour polygons: the only Rust port (`rerecast`) builds polygon meshes but has no Detour
//! queries; a heightfield graph answers every query the harness needs with the same voxelisation and erosion.

mod build;
mod cache;
pub mod detour;
mod field;
#[cfg(test)]
mod tests;

pub use detour::{read_navmesh_file, write_navmesh_file, FoundPath, MultiGoal, NavmeshConfig, NavmeshOrigin, NavmeshSource, PathFinder, RecastSettings};
pub use field::DistanceField;

use glam::Vec3;
use rand::Rng;
use serde::{Deserialize, Serialize};

/// Bake parameters (habitat-sim's `NavMeshSettings` names where they exist).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NavMeshSettings {
    /// Horizontal cell size (habitat-sim default 0.05 m).
    pub cell_size_m: f32,
    /// Vertical voxel resolution used when rasterising spans.
    pub cell_height_m: f32,
    pub agent_radius_m: f32,
    pub agent_height_m: f32,
    pub agent_max_climb_m: f32,
    pub agent_max_slope_deg: f32,
}

impl Default for NavMeshSettings {
    fn default() -> Self {
        NavMeshSettings {
            cell_size_m: 0.05,
            cell_height_m: 0.01,
            agent_radius_m: 0.18,
            agent_height_m: 0.88,
            agent_max_climb_m: 0.2,
            agent_max_slope_deg: 45.0,
        }
    }
}

impl NavMeshSettings {
    pub fn validate(&self) -> Result<(), String> {
        let pos = |v: f32, n: &str| if v > 0.0 && v.is_finite() { Ok(()) } else { Err(format!("navmesh {n} must be > 0 (got {v})")) };
        pos(self.cell_size_m, "cell_size_m")?;
        pos(self.cell_height_m, "cell_height_m")?;
        pos(self.agent_height_m, "agent_height_m")?;
        if !(self.agent_radius_m >= 0.0 && self.agent_max_climb_m >= 0.0) {
            return Err("navmesh agent_radius_m and agent_max_climb_m must be >= 0".into());
        }
        if !(self.agent_max_slope_deg > 0.0 && self.agent_max_slope_deg < 90.0) {
            return Err(format!("navmesh agent_max_slope_deg {} must be in (0, 90)", self.agent_max_slope_deg));
        }
        Ok(())
    }
}

/// Index of a node; `NONE` marks a missing neighbour.
pub(crate) type NodeId = u32;
pub(crate) const NONE: NodeId = u32::MAX;

/// Offsets of the 8 neighbours: E, N, W, S (cardinals first) then NE, NW, SW, SE. Grid x = world x, grid z = world z.
pub(crate) const DIRS: [(i32, i32); 8] = [(1, 0), (0, -1), (-1, 0), (0, 1), (1, -1), (-1, -1), (-1, 1), (1, 1)];

/// A baked navmesh.
#[derive(Clone, Debug)]
pub struct NavMesh {
    pub settings: NavMeshSettings,
    /// World x, z of the grid's corner (min x, min z).
    pub origin: [f32; 2],
    /// Grid columns along x and z.
    pub dims: [u32; 2],
    /// For each column (x + z·dims.x), the range of its nodes in `node_y`/`links`.
    pub(crate) col_start: Vec<u32>,
    /// Floor height of each node.
    pub(crate) node_y: Vec<f32>,
    /// Column of each node.
    pub(crate) node_col: Vec<u32>,
    /// 8 neighbour links per node (see [`DIRS`]).
    pub(crate) links: Vec<[NodeId; 8]>,
    /// Distance from each node's centre to the nearest walkable-area boundary before erosion (+∞ when far).
    pub(crate) node_clearance: Vec<f32>,
    /// Island (connected component) of each node; islands are numbered by decreasing area, 0 = largest.
    pub(crate) island: Vec<u32>,
    pub(crate) island_sizes: Vec<u32>,
}

/// Largest number of heightfield columns a bake may allocate: 16 M (a 200 m × 200 m floor plan at 5 cm cells, a few
/// hundred MB); HM3D's largest homes need about 2 M. A scene beyond it is refused before any allocation.
pub const MAX_CELLS: u64 = 16_000_000;

/// Refuse geometry whose horizontal extent needs more than [`MAX_CELLS`] columns at `cell_size_m`, naming the vertex
/// farthest from the median vertex (a single stray vertex far away is the usual cause).
pub fn check_extent(tris: &[[Vec3; 3]], settings: &NavMeshSettings) -> Result<(), String> {
    let finite = || tris.iter().flatten().filter(|v| v.is_finite());
    let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
    for v in finite() {
        lo = lo.min(*v);
        hi = hi.max(*v);
    }
    if !lo.is_finite() {
        return Ok(());
    }
    let cs = settings.cell_size_m as f64;
    let cells = (((hi.x - lo.x) as f64 / cs).ceil() + 4.0) * (((hi.z - lo.z) as f64 / cs).ceil() + 4.0);
    if cells <= MAX_CELLS as f64 {
        return Ok(());
    }
    let median = |f: fn(&Vec3) -> f32| {
        let mut v: Vec<f32> = finite().map(f).collect();
        v.sort_by(f32::total_cmp);
        v[v.len() / 2]
    };
    let m = Vec3::new(median(|v| v.x), median(|v| v.y), median(|v| v.z));
    let far = finite().max_by(|a, b| a.distance_squared(m).total_cmp(&b.distance_squared(m))).copied().unwrap_or(hi);
    Err(format!(
        "the geometry spans {:.0} m × {:.0} m, which needs {:.0} M navmesh cells at {} m (limit {} M); the vertex farthest from the others is ({:.1}, {:.1}, {:.1}), {:.0} m from the median vertex",
        hi.x - lo.x,
        hi.z - lo.z,
        cells / 1e6,
        settings.cell_size_m,
        MAX_CELLS / 1_000_000,
        far.x,
        far.y,
        far.z,
        far.distance(m)
    ))
}

impl NavMesh {
    /// Bake from world-space triangles.
    pub fn build(tris: &[[Vec3; 3]], settings: &NavMeshSettings) -> Result<NavMesh, String> {
        settings.validate()?;
        check_extent(tris, settings)?;
        Ok(build::build(tris, settings))
    }

    /// Read a navmesh cache file (as [`NavMesh::for_scene`] writes them) baked with `expect`; `Err` says why it
    /// cannot be used: unreadable, other settings or version, or damaged (checksum, lengths or indices).
    pub fn read_cache_file(path: &std::path::Path, expect: &NavMeshSettings) -> Result<NavMesh, String> {
        cache::read(path, expect).map_err(|e| format!("{}: {e}", path.display()))
    }

    /// Bake for a scene, using the on-disk cache in `cache_dir` when given (keyed by geometry hash + settings).
    pub fn for_scene(scene: &crate::scene::Scene, settings: &NavMeshSettings, cache_dir: Option<&std::path::Path>) -> Result<NavMesh, String> {
        settings.validate()?;
        let key = cache::key(&scene.geometry_hash(), settings);
        if let Some(dir) = cache_dir {
            if let Some(nm) = cache::load(&dir.join(format!("{key}.navcache")), settings) {
                return Ok(nm);
            }
        }
        let tris: Vec<[Vec3; 3]> = scene.triangles().collect();
        check_extent(&tris, settings).map_err(|e| format!("{}: {e}", scene.source.display()))?;
        let nm = build::build(&tris, settings);
        if let Some(dir) = cache_dir {
            if let Err(e) = cache::save(&nm, dir, &key) {
                log::warn!("navmesh cache not written to {}: {e}", dir.display());
            }
        }
        Ok(nm)
    }

    pub fn node_count(&self) -> usize {
        self.node_y.len()
    }
    pub fn island_count(&self) -> usize {
        self.island_sizes.len()
    }
    /// Navigable area in m², of one island or (None) of all.
    pub fn area_m2(&self, island: Option<u32>) -> f32 {
        let cells = match island {
            Some(i) => self.island_sizes.get(i as usize).copied().unwrap_or(0) as f32,
            None => self.node_count() as f32,
        };
        cells * self.settings.cell_size_m * self.settings.cell_size_m
    }
    /// The island with the largest area (0), if the navmesh is not empty.
    pub fn main_island(&self) -> Option<u32> {
        (!self.island_sizes.is_empty()).then_some(0)
    }

    pub(crate) fn cs(&self) -> f32 {
        self.settings.cell_size_m
    }
    /// The (x, z) cell of a column index.
    pub fn col_xz(&self, col: u32) -> (i32, i32) {
        ((col % self.dims[0]) as i32, (col / self.dims[0]) as i32)
    }
    /// The column index of cell (x, z), if it is on the grid.
    pub fn col_of(&self, x: i32, z: i32) -> Option<u32> {
        (x >= 0 && z >= 0 && (x as u32) < self.dims[0] && (z as u32) < self.dims[1]).then(|| z as u32 * self.dims[0] + x as u32)
    }
    /// Whether column `col` has a navigable node within `band_m` of height `y` (e.g. on one floor).
    pub fn col_has_node_near(&self, col: u32, y: f32, band_m: f32) -> bool {
        self.nodes_in_col(col).any(|n| (self.node_y[n as usize] - y).abs() < band_m)
    }
    /// World position of a node's cell centre on its floor.
    pub fn node_pos(&self, n: NodeId) -> Vec3 {
        let (x, z) = self.col_xz(self.node_col[n as usize]);
        let cs = self.cs();
        Vec3::new(self.origin[0] + (x as f32 + 0.5) * cs, self.node_y[n as usize], self.origin[1] + (z as f32 + 0.5) * cs)
    }
    pub(crate) fn cell_of(&self, p: Vec3) -> (i32, i32) {
        (((p.x - self.origin[0]) / self.cs()).floor() as i32, ((p.z - self.origin[1]) / self.cs()).floor() as i32)
    }
    fn nodes_in_col(&self, col: u32) -> std::ops::Range<u32> {
        self.col_start[col as usize]..self.col_start[col as usize + 1]
    }

    /// The node nearest to `p` within Detour's default search box (±2 m horizontally, ±4 m vertically), and the
    /// closest point on that node's cell. `None` when nothing is in the box (habitat-sim's NaN result).
    pub fn project(&self, p: Vec3) -> Option<(NodeId, Vec3)> {
        self.project_filtered(p, |_| true)
    }

    fn project_filtered(&self, p: Vec3, keep: impl Fn(NodeId) -> bool) -> Option<(NodeId, Vec3)> {
        if !p.is_finite() || self.node_count() == 0 {
            return None;
        }
        let cs = self.cs();
        let (cx, cz) = self.cell_of(p);
        let max_ring = (2.0 / cs).ceil() as i32;
        let mut best: Option<(f32, NodeId, Vec3)> = None;
        for ring in 0..=max_ring {
            // Every cell in this ring is at least (ring - 1) cells away horizontally.
            if let Some((d, _, _)) = best {
                if ((ring - 1).max(0) as f32 * cs).powi(2) > d {
                    break;
                }
            }
            for dz in -ring..=ring {
                for dx in -ring..=ring {
                    if dx.abs() != ring && dz.abs() != ring {
                        continue;
                    }
                    let Some(col) = self.col_of(cx + dx, cz + dz) else { continue };
                    for n in self.nodes_in_col(col) {
                        let y = self.node_y[n as usize];
                        if (y - p.y).abs() > 4.0 || !keep(n) {
                            continue;
                        }
                        let c = self.node_pos(n);
                        let q = Vec3::new(p.x.clamp(c.x - 0.5 * cs, c.x + 0.5 * cs), y, p.z.clamp(c.z - 0.5 * cs, c.z + 0.5 * cs));
                        let d = q.distance_squared(p);
                        if q.x.sub_abs(p.x) > 2.0 || q.z.sub_abs(p.z) > 2.0 {
                            continue;
                        }
                        if best.is_none_or(|(bd, _, _)| d < bd) {
                            best = Some((d, n, q));
                        }
                    }
                }
            }
        }
        best.map(|(_, n, q)| (n, q))
    }

    /// habitat-sim's `snap_point`: the projection of `p`, optionally restricted to one island; `None` on failure.
    pub fn snap_point(&self, p: Vec3, island: Option<u32>) -> Option<Vec3> {
        match island {
            Some(i) => self.project_filtered(p, |n| self.island[n as usize] == i),
            None => self.project(p),
        }
        .map(|(_, q)| q)
    }

    /// habitat-sim's `is_navigable(pt, max_y_delta = 0.5)`: projects, |Δy| ≤ 0.5 and horizontal offset ≤ 1 cm.
    pub fn is_navigable(&self, p: Vec3) -> bool {
        match self.project(p) {
            Some((_, q)) => (q.y - p.y).abs() <= 0.5 && glam::Vec2::new(q.x - p.x, q.z - p.z).length() <= 0.01,
            None => false,
        }
    }

    /// The island of the node `p` projects to.
    pub fn island_of(&self, p: Vec3) -> Option<u32> {
        self.project(p).map(|(n, _)| self.island[n as usize])
    }

    /// A uniformly random navigable point (uniform over area) on `island` (or anywhere when `None`), at least the
    /// agent radius from any obstacle so a body placed there does not touch one.
    pub fn random_point(&self, rng: &mut impl Rng, island: Option<u32>) -> Option<Vec3> {
        let safe = self.settings.agent_radius_m + 0.5 * self.cs();
        let ok = |n: usize| island.is_none_or(|i| self.island[n] == i) && self.node_clearance[n] >= safe;
        let candidates = (0..self.node_count()).filter(|&n| ok(n)).count();
        if candidates == 0 {
            return None;
        }
        let k = rng.random_range(0..candidates);
        let n = (0..self.node_count()).filter(|&n| ok(n)).nth(k)? as NodeId;
        let c = self.node_pos(n);
        let h = 0.5 * self.cs();
        Some(Vec3::new(c.x + rng.random_range(-h..h), c.y, c.z + rng.random_range(-h..h)))
    }

    /// Geodesic distance from `from` to the nearest of `to` (habitat-sim's `MultiGoalShortestPath`):
    /// +∞ when no target is reachable or nothing projects.
    pub fn geodesic_distance(&self, from: Vec3, to: &[Vec3]) -> f32 {
        DistanceField::new(self, to).distance(from)
    }

    /// Shortest path (polyline of world points, starting at the projection of `from`) to the nearest of `to`.
    pub fn shortest_path(&self, from: Vec3, to: &[Vec3]) -> Option<Vec<Vec3>> {
        DistanceField::new(self, to).path(from)
    }
}

/// A binary-heap entry ordered so the smallest distance pops first (ties by node id, for determinism).
#[derive(PartialEq)]
pub(crate) struct MinItem(pub f32, pub NodeId);
impl Eq for MinItem {}
impl PartialOrd for MinItem {
    fn partial_cmp(&self, o: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for MinItem {
    fn cmp(&self, o: &Self) -> std::cmp::Ordering {
        o.0.partial_cmp(&self.0).unwrap_or(std::cmp::Ordering::Equal).then(o.1.cmp(&self.1))
    }
}

trait SubAbs {
    fn sub_abs(self, o: f32) -> f32;
}
impl SubAbs for f32 {
    fn sub_abs(self, o: f32) -> f32 {
        (self - o).abs()
    }
}
