//! habitat-sim's `PathFinder` on upstream Recast/Detour (`recastnavigation-sys`, Recast 1.6.0, zlib licence).
//!
//! Everything here follows `src/esp/nav/PathFinder.cpp` of habitat-sim: the bake ([`bake`]), the island system
//! (connected components of polygons, in discovery order, with their radius and area; zero-area polygons
//! disabled), the projection (`findNearestPoly` with half-extents 2, 4, 2 m), `snap_point`, `is_navigable`,
//! `find_path` (multi-goal, `MAX_POLYS` = 256, a status other than exactly `DT_SUCCESS` is no path, length of the
//! straight path from the raw start to the raw end), `get_random_navigable_point` (Detour's `findRandomPoint`,
//! seeded from the caller's generator), and `try_step` with and without sliding, with its thin-wall nudge ([`step`]:
//! without sliding as the habitat-sim releases behind the published benchmarks do it).
//! [`mesh`] reads tiles, polygons and islands; [`file`] reads and writes habitat-sim's `.navmesh` container. Facts and citations:
//! `habitat-reference.md` §5.

mod bake;
mod file;
mod mesh;
mod source;
mod step;
#[cfg(test)]
mod tests;

pub use file::{read_navmesh_file, write_navmesh_file};
pub use source::{sibling_navmeshes, NavmeshConfig, NavmeshOrigin, NavmeshSource};

use bake::{POLYFLAGS_OFF_ISLAND, POLYFLAGS_WALK};
use glam::{Vec2, Vec3};
use mesh::{island_system, passes, poly_triangles, poly_verts, tile_poly};
use rand::{Rng, SeedableRng};
use recastnavigation_sys as sys;
use serde::{Deserialize, Serialize};
use std::cell::RefCell;
use std::collections::HashMap;
use std::sync::Mutex;

/// habitat-sim's `NavMeshSettings` (`src/esp/nav/PathFinder.h`), same fields, meanings and defaults; the agent
/// fields are taken from the body when mcnav bakes for one. Units: metres, degrees; region sizes in cells;
/// `detail_sample_dist` in cells, `detail_sample_max_error` in cell heights, as in Recast.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RecastSettings {
    pub cell_size: f32,
    pub cell_height: f32,
    pub agent_height: f32,
    pub agent_radius: f32,
    pub agent_max_climb: f32,
    pub agent_max_slope: f32,
    pub region_min_size: f32,
    pub region_merge_size: f32,
    pub edge_max_len: f32,
    pub edge_max_error: f32,
    pub verts_per_poly: f32,
    pub detail_sample_dist: f32,
    pub detail_sample_max_error: f32,
    pub filter_low_hanging_obstacles: bool,
    pub filter_ledge_spans: bool,
    pub filter_walkable_low_height_spans: bool,
    pub include_static_objects: bool,
}

impl Default for RecastSettings {
    /// `NavMeshSettings::setDefaults`.
    fn default() -> Self {
        RecastSettings {
            cell_size: 0.05,
            cell_height: 0.2,
            agent_height: 1.5,
            agent_radius: 0.1,
            agent_max_climb: 0.2,
            agent_max_slope: 45.0,
            region_min_size: 20.0,
            region_merge_size: 20.0,
            edge_max_len: 12.0,
            edge_max_error: 1.3,
            verts_per_poly: 6.0,
            detail_sample_dist: 6.0,
            detail_sample_max_error: 1.0,
            filter_low_hanging_obstacles: true,
            filter_ledge_spans: true,
            filter_walkable_low_height_spans: true,
            include_static_objects: false,
        }
    }
}

impl RecastSettings {
    pub fn validate(&self) -> Result<(), String> {
        let pos = |v: f32, n: &str| if v > 0.0 && v.is_finite() { Ok(()) } else { Err(format!("navmesh.{n} must be > 0 (got {v})")) };
        pos(self.cell_size, "cell_size")?;
        pos(self.cell_height, "cell_height")?;
        pos(self.agent_height, "agent_height")?;
        pos(self.edge_max_len, "edge_max_len")?;
        for (v, n) in [
            (self.agent_radius, "agent_radius"),
            (self.agent_max_climb, "agent_max_climb"),
            (self.region_min_size, "region_min_size"),
            (self.region_merge_size, "region_merge_size"),
            (self.edge_max_error, "edge_max_error"),
            (self.detail_sample_dist, "detail_sample_dist"),
            (self.detail_sample_max_error, "detail_sample_max_error"),
        ] {
            if !(v >= 0.0 && v.is_finite()) {
                return Err(format!("navmesh.{n} must be ≥ 0 (got {v})"));
            }
        }
        if !(self.agent_max_slope > 0.0 && self.agent_max_slope < 90.0) {
            return Err(format!("navmesh.agent_max_slope {} must be in (0, 90) degrees", self.agent_max_slope));
        }
        if !(3.0..=6.0).contains(&self.verts_per_poly) || self.verts_per_poly.fract() != 0.0 {
            return Err(format!("navmesh.verts_per_poly {} must be a whole number in [3, 6] (Detour's limit)", self.verts_per_poly));
        }
        Ok(())
    }

    /// Whether two settings bake the same navmesh (habitat-sim's `NavMeshSettings::operator==`, which compares
    /// every field; `include_static_objects` matters only with objects, which mcnav scenes do not have).
    pub fn same_bake(&self, o: &RecastSettings) -> bool {
        RecastSettings { include_static_objects: false, ..self.clone() } == RecastSettings { include_static_objects: false, ..o.clone() }
    }
}

/// A Detour polygon reference (32-bit, as habitat-sim builds Detour).
pub type PolyRef = u32;

/// habitat-sim's projection search box half-extents (`projectToPoly`, `polyPickExt`).
const POLY_PICK_EXT: [f32; 3] = [2.0, 4.0, 2.0];
/// `MAX_POLYS` of habitat-sim's `findPathInternal` and `tryStep`.
const MAX_POLYS: usize = 256;
/// The node pool of habitat-sim's query (`navQuery_->init(navMesh_, 2048)`).
const MAX_NODES: i32 = 2048;

/// The Detour objects, behind [`PathFinder`]'s lock: a query keeps a node pool, and island-restricted queries set
/// polygon flags, so one query runs at a time.
struct Detour {
    mesh: *mut sys::dtNavMesh,
    query: *mut sys::dtNavMeshQuery,
    filter: sys::dtQueryFilter,
}

// SAFETY: the Detour objects are owned exclusively by this value (freed in Drop) and only used under the Mutex.
unsafe impl Send for Detour {}

impl Drop for Detour {
    fn drop(&mut self) {
        // SAFETY: both were allocated by Detour's allocators and are freed once; the mesh frees its tiles
        // (added with DT_TILE_FREE_DATA).
        unsafe {
            if !self.query.is_null() {
                sys::dtFreeNavMeshQuery(self.query);
            }
            if !self.mesh.is_null() {
                sys::dtFreeNavMesh(self.mesh);
            }
        }
    }
}

/// Connected components of the polygons (habitat-sim's `impl::IslandSystem`).
#[derive(Clone, Debug, Default)]
struct Islands {
    poly_island: HashMap<PolyRef, u32>,
    island_polys: Vec<Vec<PolyRef>>,
    radius: Vec<f32>,
    area: Vec<f32>,
}

/// A baked or loaded Detour navmesh with habitat-sim's queries.
pub struct PathFinder {
    detour: Mutex<Detour>,
    islands: Islands,
    settings: RecastSettings,
    bounds: (Vec3, Vec3),
    polygons: usize,
}

impl std::fmt::Debug for PathFinder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PathFinder").field("polygons", &self.polygons).field("islands", &self.islands.radius.len()).field("settings", &self.settings).finish()
    }
}

impl Clone for PathFinder {
    /// A copy through habitat-sim's file layout (the tile data is copied, the queries are new).
    fn clone(&self) -> Self {
        let bytes = self.to_navmesh_bytes();
        PathFinder::from_navmesh_bytes(&bytes).expect("a navmesh re-reads its own bytes")
    }
}

/// A multi-goal query with habitat-sim's cache (`MultiGoalShortestPath`): the ends' projections and lower bounds
/// on their distances persist between calls from a moving start, so the per-step distance to many view points
/// runs few path searches.
#[derive(Clone, Debug)]
pub struct MultiGoal {
    ends: Vec<Vec3>,
    /// (poly, projected point) of each end; `None` when it does not project. Filled on first use.
    projected: Option<Vec<Option<(PolyRef, Vec3)>>>,
    min_dist: Vec<f32>,
    prev_start: Vec3,
}

impl MultiGoal {
    pub fn new(ends: &[Vec3]) -> MultiGoal {
        MultiGoal { ends: ends.to_vec(), projected: None, min_dist: vec![0.0; ends.len()], prev_start: Vec3::ZERO }
    }
}

/// A found path: its length (sum of 3-D segment lengths), its corner points, and which end it reaches.
#[derive(Clone, Debug, PartialEq)]
pub struct FoundPath {
    pub length_m: f32,
    pub points: Vec<Vec3>,
    pub end_index: usize,
}

thread_local! {
    /// The generator Detour's `findRandomPoint` draws from (it takes a bare `float (*)()`).
    static DETOUR_RNG: RefCell<Option<rand_chacha::ChaCha8Rng>> = const { RefCell::new(None) };
}

unsafe extern "C" fn detour_frand() -> f32 {
    DETOUR_RNG.with(|r| r.borrow_mut().as_mut().map(|g| g.random::<f32>()).unwrap_or(0.5))
}

fn v3(a: [f32; 3]) -> Vec3 {
    Vec3::from_array(a)
}

fn ok(status: u32) -> bool {
    status & sys::DT_FAILURE == 0
}

impl PathFinder {
    /// Bake from world-space triangles (habitat-sim's `PathFinder::build`).
    pub fn build(tris: &[[Vec3; 3]], settings: &RecastSettings) -> Result<PathFinder, String> {
        settings.validate()?;
        let tile = bake::bake(tris, settings)?;
        // SAFETY: the tile was made by dtCreateNavMeshData; on success the mesh owns it (DT_TILE_FREE_DATA).
        unsafe {
            let mesh = sys::dtAllocNavMesh();
            if mesh.is_null() {
                sys::dtFree(tile.data as *mut _);
                return Err("could not allocate the Detour navmesh".into());
            }
            let status = (*mesh).init1(tile.data, tile.size, sys::dtTileFlags_DT_TILE_FREE_DATA as i32);
            if !ok(status) {
                sys::dtFree(tile.data as *mut _);
                sys::dtFreeNavMesh(mesh);
                return Err(format!("Detour refused the baked tile (status {status:#x})"));
            }
            PathFinder::with_mesh(mesh, settings.clone())
        }
    }

    /// Wrap an initialised mesh: make the query, the island system, and disable zero-area polygons.
    ///
    /// # Safety
    /// `mesh` must be an initialised Detour navmesh this call takes ownership of.
    unsafe fn with_mesh(mesh: *mut sys::dtNavMesh, settings: RecastSettings) -> Result<PathFinder, String> {
        let query = sys::dtAllocNavMeshQuery();
        let mut filter = sys::dtQueryFilter::new();
        filter.m_includeFlags = POLYFLAGS_WALK;
        filter.m_excludeFlags = 0;
        let detour = Detour { mesh, query, filter };
        if query.is_null() || !ok((*query).init(mesh, MAX_NODES)) {
            return Err("could not initialise the Detour query".into());
        }
        let (islands, bounds, polygons) = island_system(&detour);
        Ok(PathFinder { detour: Mutex::new(detour), islands, settings, bounds, polygons })
    }

    pub fn settings(&self) -> &RecastSettings {
        &self.settings
    }
    /// The tiles' bounding box (min, max).
    pub fn bounds(&self) -> (Vec3, Vec3) {
        self.bounds
    }
    pub fn polygon_count(&self) -> usize {
        self.polygons
    }
    pub fn island_count(&self) -> usize {
        self.islands.radius.len()
    }
    /// habitat-sim's `island_radius(island)`: the largest distance of the island's polygon vertices from their
    /// mean.
    pub fn island_radius(&self, island: u32) -> Option<f32> {
        self.islands.radius.get(island as usize).copied()
    }
    /// habitat-sim's `navigable_area(island)`: the area of the island's walkable polygons, or of all (`None`).
    pub fn navigable_area(&self, island: Option<u32>) -> f32 {
        match island {
            Some(i) => self.islands.area.get(i as usize).copied().unwrap_or(0.0),
            None => self.islands.area.iter().sum(),
        }
    }
    /// The island with the largest navigable area (ties: the lower id).
    pub fn largest_island(&self) -> Option<u32> {
        let a = &self.islands.area;
        (0..a.len()).max_by(|&i, &j| a[i].total_cmp(&a[j]).then(j.cmp(&i))).map(|i| i as u32)
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Detour> {
        self.detour.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// habitat-sim's `projectToPoly`: the nearest polygon within the search box and the nearest point on it.
    pub fn project(&self, p: Vec3) -> Option<(PolyRef, Vec3)> {
        project(&self.lock(), p)
    }

    /// habitat-sim's `snap_point`, optionally restricted to one island; `None` for its NaN result.
    pub fn snap_point(&self, p: Vec3, island: Option<u32>) -> Option<Vec3> {
        let mut d = self.lock();
        self.with_island(&mut d, island, |d| project(d, p)).map(|(_, q)| q)
    }

    /// habitat-sim's `is_navigable(pt, max_y_delta)`: projects, |Δy| ≤ `max_y_delta`, horizontal offset < 1 cm.
    pub fn is_navigable(&self, p: Vec3, max_y_delta: f32) -> bool {
        match self.project(p) {
            Some((_, q)) => (q.y - p.y).abs() <= max_y_delta && Vec2::new(p.x - q.x, p.z - q.z).length() <= 0.01,
            None => false,
        }
    }

    /// habitat-sim's `get_island(pt)`.
    pub fn island_of(&self, p: Vec3) -> Option<u32> {
        self.project(p).and_then(|(r, _)| self.islands.poly_island.get(&r).copied())
    }

    /// habitat-sim's `get_random_navigable_point(max_tries = 10, island)`: Detour's `findRandomPoint` (a polygon
    /// by area, then a point in it), drawing from a generator seeded by `rng`; `None` after `max_tries` failures.
    pub fn random_navigable_point(&self, rng: &mut impl Rng, island: Option<u32>, max_tries: u32) -> Option<Vec3> {
        if self.navigable_area(island) <= 0.0 {
            return None;
        }
        let seed: u64 = rng.random();
        let mut d = self.lock();
        DETOUR_RNG.with(|r| *r.borrow_mut() = Some(rand_chacha::ChaCha8Rng::seed_from_u64(seed)));
        let found = self.with_island(&mut d, island, |d| {
            (0..max_tries).find_map(|_| {
                let (mut r, mut pt) = (0 as PolyRef, [f32::NAN; 3]);
                // SAFETY: the query and filter are live; the outputs are local.
                let status = unsafe { (*d.query).findRandomPoint(&d.filter, Some(detour_frand), &mut r, pt.as_mut_ptr()) };
                (ok(status) && r != 0 && pt[0].is_finite()).then(|| v3(pt))
            })
        });
        DETOUR_RNG.with(|r| *r.borrow_mut() = None);
        found
    }

    /// Run `f` with every polygon off `island` excluded (habitat-sim's `POLYFLAGS_OFF_ISLAND` dance).
    fn with_island<T>(&self, d: &mut Detour, island: Option<u32>, f: impl FnOnce(&mut Detour) -> T) -> T {
        let Some(i) = island else { return f(d) };
        self.set_off_island(d, i, true);
        d.filter.m_excludeFlags |= POLYFLAGS_OFF_ISLAND;
        let out = f(d);
        self.set_off_island(d, i, false);
        d.filter.m_excludeFlags &= !POLYFLAGS_OFF_ISLAND;
        out
    }

    fn set_off_island(&self, d: &mut Detour, island: u32, set: bool) {
        for (k, polys) in self.islands.island_polys.iter().enumerate() {
            if k as u32 == island {
                continue;
            }
            for &r in polys {
                let mut f = 0u16;
                // SAFETY: r is a valid reference of this mesh (from the island system).
                unsafe {
                    (*d.mesh).getPolyFlags(r, &mut f);
                    (*d.mesh).setPolyFlags(r, if set { f | POLYFLAGS_OFF_ISLAND } else { f & !POLYFLAGS_OFF_ISLAND });
                }
            }
        }
    }

    fn connected(&self, a: PolyRef, b: PolyRef) -> bool {
        match (self.islands.poly_island.get(&a), self.islands.poly_island.get(&b)) {
            (Some(x), Some(y)) => x == y,
            _ => false,
        }
    }

    /// Geodesic distance from `start` to the nearest of `ends` (habitat-lab's `sim.geodesic_distance`): +∞ when
    /// none is reachable or nothing projects.
    pub fn geodesic_distance(&self, start: Vec3, ends: &[Vec3]) -> f32 {
        self.find_path(&mut MultiGoal::new(ends), start).map_or(f32::INFINITY, |p| p.length_m)
    }

    /// habitat-sim's `find_path(MultiGoalShortestPath)`: the shortest of the paths from `start` to each end,
    /// searching the ends in order of their lower bound and skipping those that cannot beat the best so far.
    pub fn find_path(&self, goal: &mut MultiGoal, start: Vec3) -> Option<FoundPath> {
        let d = self.lock();
        let (start_ref, path_start) = project(&d, start)?;
        if goal.projected.is_none() {
            goal.projected = Some(goal.ends.iter().map(|&e| project(&d, e)).collect());
        }
        let projected = goal.projected.clone().unwrap_or_default();
        if projected.iter().all(Option::is_none) {
            return None;
        }
        if goal.ends.len() > 1 {
            let moved = path_between(self, &d, start, goal.prev_start).map_or(f32::INFINITY, |p| p.0);
            for (i, e) in goal.ends.iter().enumerate() {
                goal.min_dist[i] = (goal.min_dist[i] - moved).max((*e - start).length());
            }
            goal.prev_start = start;
        }
        let mut order: Vec<usize> = (0..goal.ends.len()).collect();
        order.sort_by(|&a, &b| goal.min_dist[a].total_cmp(&goal.min_dist[b]));
        let mut best: Option<FoundPath> = None;
        for i in order {
            let Some((end_ref, path_end)) = projected[i] else { continue };
            if goal.min_dist[i] > best.as_ref().map_or(f32::INFINITY, |b| b.length_m) {
                continue;
            }
            if let Some((len, pts)) = self.path_internal(&d, start, start_ref, path_start, goal.ends[i], end_ref, path_end) {
                if len < best.as_ref().map_or(f32::INFINITY, |b| b.length_m) {
                    goal.min_dist[i] = len;
                    best = Some(FoundPath { length_m: len, points: pts, end_index: i });
                }
            }
        }
        best
    }

    /// habitat-sim's `findPathInternal`.
    fn path_internal(
        &self,
        d: &Detour,
        start: Vec3,
        start_ref: PolyRef,
        path_start: Vec3,
        end: Vec3,
        end_ref: PolyRef,
        path_end: Vec3,
    ) -> Option<(f32, Vec<Vec3>)> {
        if path_start == path_end {
            return Some((0.0, vec![path_start, path_end]));
        }
        if !self.connected(start_ref, end_ref) {
            return None;
        }
        let mut polys = [0 as PolyRef; MAX_POLYS];
        let mut npolys = 0i32;
        // SAFETY: buffers sized MAX_POLYS; query and filter live.
        let status = unsafe {
            (*d.query).findPath(
                start_ref,
                end_ref,
                path_start.as_ref().as_ptr(),
                path_end.as_ref().as_ptr(),
                &d.filter,
                polys.as_mut_ptr(),
                &mut npolys,
                MAX_POLYS as i32,
            )
        };
        if status != sys::DT_SUCCESS || npolys == 0 {
            return None;
        }
        let mut pts = vec![0f32; 3 * MAX_POLYS];
        let mut npts = 0i32;
        // SAFETY: as above; the straight path buffer holds MAX_POLYS points.
        let status = unsafe {
            (*d.query).findStraightPath(
                start.as_ref().as_ptr(),
                end.as_ref().as_ptr(),
                polys.as_ptr(),
                npolys,
                pts.as_mut_ptr(),
                std::ptr::null_mut(),
                std::ptr::null_mut(),
                &mut npts,
                MAX_POLYS as i32,
                0,
            )
        };
        if status != sys::DT_SUCCESS || npts == 0 {
            return None;
        }
        let points: Vec<Vec3> = pts[..3 * npts as usize].chunks(3).map(|c| Vec3::new(c[0], c[1], c[2])).collect();
        let len = points.windows(2).map(|w| (w[1] - w[0]).length()).sum();
        Some((len, points))
    }

    /// The navmesh's polygons as triangles (detail mesh), for drawing and tests: (vertices, island of each).
    pub fn triangles(&self) -> Vec<([Vec3; 3], u32)> {
        let d = self.lock();
        let mut out = Vec::new();
        for (island, polys) in self.islands.island_polys.iter().enumerate() {
            for &r in polys {
                for t in poly_triangles(&d, r) {
                    out.push((t, island as u32));
                }
            }
        }
        out
    }
}

/// The distance between two points on the navmesh (the single-goal path), for the multi-goal bound update.
fn path_between(pf: &PathFinder, d: &Detour, a: Vec3, b: Vec3) -> Option<(f32, Vec<Vec3>)> {
    let (ar, ap) = project(d, a)?;
    let (br, bp) = project(d, b)?;
    pf.path_internal(d, a, ar, ap, b, br, bp)
}

fn project(d: &Detour, p: Vec3) -> Option<(PolyRef, Vec3)> {
    if !p.is_finite() {
        return None;
    }
    let mut r: PolyRef = 0;
    let mut q = [f32::NAN; 3];
    // SAFETY: the query and filter are live; the outputs are local.
    let status = unsafe { (*d.query).findNearestPoly(p.as_ref().as_ptr(), POLY_PICK_EXT.as_ptr(), &d.filter, &mut r, q.as_mut_ptr()) };
    (status == sys::DT_SUCCESS && r != 0 && !q[0].is_nan()).then(|| (r, v3(q)))
}
