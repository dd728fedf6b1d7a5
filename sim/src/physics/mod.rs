//! Static collision world and kinematic body moves.
//!
//! The scene is one static triangle mesh (parry `TriMesh` with its BVH). The body is a vertical cylinder whose
//! bottom is the floor contact point. Moves are parry shape casts, not a physics step:
//!
//! * The part of the body below `max_climb_m` is never collided horizontally; only the *upper* cylinder
//!   (`[y + max_climb, y + height]`) is swept, keeping a [`SKIN_M`] gap to obstacles. Anything lower is a step.
//! * After (and during) the horizontal sweep a thin *foot* disk (half the body radius) is cast down from
//!   `y + max_climb` to find the floor: this climbs steps up to `max_climb_m`, follows floors and slopes down
//!   by up to `max_climb_m`, and snaps the body to the floor height.
//! * Walkable slopes (≤ [`MAX_SLOPE_DEG`]) hit by the upper cylinder are climbed along their plane.
//! * Walls: with sliding the remaining motion is projected along the wall (Detour's closest reachable point
//!   for a straight wall), without sliding the body stops at the first contact.
//! * A move that would end with no floor within `max_climb_m` below (a ledge or a hole) or inside geometry is
//!   cut back (bisection along the travelled path) to the last valid point.

use crate::scene::Scene;
use glam::Vec3;
use parry3d::bounding_volume::{Aabb, BoundingVolume};
use parry3d::math::Pose;
use parry3d::query::{DefaultQueryDispatcher, QueryDispatcher, Ray, RayCast, ShapeCastOptions};
use parry3d::shape::{Cylinder, Shape, TriMesh, TriMeshFlags, Triangle};
use serde::{Deserialize, Serialize};

/// Gap kept between the body's upper cylinder and obstacles after a horizontal sweep.
pub const SKIN_M: f32 = 0.005;
/// Steepest slope (from horizontal) climbed along its plane when hit by the upper cylinder (Habitat's max_slope).
pub const MAX_SLOPE_DEG: f32 = 45.0;
/// [`CollisionWorld::ground_height`] starts its ray this far above `near_y`.
pub const GROUND_PROBE_UP_M: f32 = 0.25;
/// [`CollisionWorld::ground_height`] looks at most this far below `near_y`.
pub const GROUND_PROBE_DOWN_M: f32 = 5.0;
/// [`CollisionWorld::place_body`] looks at most this far below the given point.
pub const PLACE_PROBE_DOWN_M: f32 = 2.0;

/// Half thickness of the foot disk cast down to find the floor.
const FOOT_HALF: f32 = 0.005;
/// Minimum height of the upper cylinder's bottom above the floor (also the effective minimum climb).
const MIN_CLEARANCE: f32 = 0.01;
/// Minimum height of the swept upper cylinder.
const MIN_UPPER: f32 = 0.04;
/// Hits whose normal is within this (cosine) of perpendicular to the motion are grazing and ignored: with a convex
/// triangle the gap can then shrink by at most `GRAZE × distance`.
const GRAZE: f32 = 1e-3;
/// Sweep iterations per move (wall slides, steps and slopes each take one).
const MAX_ITERS: usize = 8;
/// A floor this much higher than the current height under the foot counts as a step up during the sweep.
const RISE_EPS: f32 = 1e-3;
/// Upward nudge (per unit of horizontal motion) when sweeping along a slope plane, so it separates from it.
const SLOPE_NUDGE: f32 = 2e-3;
/// Tolerance added to the step-down search.
const DOWN_TOL: f32 = 1e-3;
/// Bisection steps when a move has to be cut back to the last valid point.
const BISECT_STEPS: usize = 10;
/// Extra step-down tolerance when deciding whether the start of a move is supported at all.
const START_SUPPORT_TOL: f32 = 0.05;

/// The body's collision cylinder. The bottom is the floor contact point.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BodyShape {
    pub radius_m: f32,
    pub height_m: f32,
    /// Highest step climbed (and deepest step descended) in one move.
    pub max_climb_m: f32,
}

impl Default for BodyShape {
    fn default() -> Self {
        BodyShape { radius_m: 0.18, height_m: 0.88, max_climb_m: 0.2 }
    }
}

/// Sanitised dimensions and the parry shapes of one body.
struct Dims {
    climb: f32,
    upper_half: f32,
    upper: Cylinder,
    foot: Cylinder,
}

impl BodyShape {
    /// Clamp to usable values (never panics; non-finite values fall back to the defaults).
    fn dims(&self) -> Dims {
        let def = BodyShape::default();
        let fin = |v: f32, d: f32| if v.is_finite() { v } else { d };
        let r = fin(self.radius_m, def.radius_m).max(0.01);
        let h = fin(self.height_m, def.height_m).max(MIN_CLEARANCE + MIN_UPPER);
        let climb = fin(self.max_climb_m, def.max_climb_m).clamp(MIN_CLEARANCE, h - MIN_UPPER);
        let upper_half = (h - climb) * 0.5;
        Dims { climb, upper_half, upper: Cylinder::new(upper_half, r), foot: Cylinder::new(FOOT_HALF, r * 0.5) }
    }
}

/// Result of [`CollisionWorld::move_body`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MoveResult {
    /// New floor contact point.
    pub end: Vec3,
    /// Habitat's rule on the horizontal displacement: `|end − start|² + 1e-5 < |desired|²`.
    pub collided: bool,
}

/// Why a collision world could not be built.
#[derive(Debug, thiserror::Error)]
pub enum PhysicsError {
    #[error("scene '{scene}' has no usable collision triangles ({total} triangles, {dropped} degenerate or invalid)")]
    NoGeometry { scene: String, total: usize, dropped: usize },
    #[error("scene '{scene}': cannot build the collision mesh: {message}")]
    Mesh { scene: String, message: String },
}

/// A blocking contact found by a sweep.
#[derive(Clone, Copy, Debug)]
struct Hit {
    toi: f32,
    /// Unit normal pointing from the obstacle towards the body.
    normal: Vec3,
}

/// The scene's static collision geometry.
pub struct CollisionWorld {
    mesh: TriMesh,
    dropped: usize,
}

impl std::fmt::Debug for CollisionWorld {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CollisionWorld").field("triangles", &self.mesh.indices().len()).field("dropped_triangles", &self.dropped).finish()
    }
}

/// Is this triangle usable for collision (finite, non-degenerate)?
fn good_triangle(a: Vec3, b: Vec3, c: Vec3) -> bool {
    const LIMIT: f32 = 1e6;
    if ![a, b, c].iter().all(|v| v.is_finite() && v.abs().max_element() < LIMIT) {
        return false;
    }
    let cross = (b - a).cross(c - a).length();
    let longest = (b - a).length_squared().max((c - b).length_squared()).max((a - c).length_squared());
    // Zero area, or a needle whose height is < 1e-6 of its longest edge.
    cross > 1e-12 && cross > 1e-6 * longest
}

impl CollisionWorld {
    /// One static trimesh from all of the scene's render meshes (world space). Degenerate, non-finite and
    /// out-of-range triangles are dropped (counted in [`Self::dropped_triangles`]).
    pub fn new(scene: &Scene) -> Result<Self, PhysicsError> {
        let (verts, tris) = scene.triangle_soup();
        Self::from_triangles(&scene.name, &verts, &tris)
    }

    /// As [`Self::new`] from a raw soup; `name` is only used in errors.
    pub fn from_triangles(name: &str, verts: &[Vec3], tris: &[[u32; 3]]) -> Result<Self, PhysicsError> {
        let mut remap = vec![u32::MAX; verts.len()];
        let mut out_verts: Vec<Vec3> = Vec::new();
        let mut out_tris: Vec<[u32; 3]> = Vec::with_capacity(tris.len());
        let mut dropped = 0;
        for t in tris {
            let idx = [t[0] as usize, t[1] as usize, t[2] as usize];
            if idx.iter().any(|&i| i >= verts.len()) || !good_triangle(verts[idx[0]], verts[idx[1]], verts[idx[2]]) {
                dropped += 1;
                continue;
            }
            let mut nt = [0u32; 3];
            for k in 0..3 {
                let i = idx[k];
                if remap[i] == u32::MAX {
                    remap[i] = out_verts.len() as u32;
                    out_verts.push(verts[i]);
                }
                nt[k] = remap[i];
            }
            out_tris.push(nt);
        }
        if out_tris.is_empty() {
            return Err(PhysicsError::NoGeometry { scene: name.to_string(), total: tris.len(), dropped });
        }
        let mesh = TriMesh::with_flags(out_verts, out_tris, TriMeshFlags::empty())
            .map_err(|e| PhysicsError::Mesh { scene: name.to_string(), message: e.to_string() })?;
        Ok(CollisionWorld { mesh, dropped })
    }

    /// Number of triangles in the collision mesh.
    pub fn triangle_count(&self) -> usize {
        self.mesh.indices().len()
    }

    /// Triangles of the scene that were dropped as degenerate or invalid.
    pub fn dropped_triangles(&self) -> usize {
        self.dropped
    }

    /// Move the body from floor contact point `start` by the horizontal `desired_delta` (its y is ignored).
    /// See the module docs for the rules. Never panics; non-finite input leaves the body where it is.
    pub fn move_body(&self, body: &BodyShape, start: Vec3, desired_delta: Vec3, sliding: bool) -> MoveResult {
        let desired = Vec3::new(desired_delta.x, 0.0, desired_delta.z);
        let want2 = desired.length_squared();
        if !start.is_finite() || !desired.is_finite() || want2 < 1e-12 {
            return MoveResult { end: start, collided: false };
        }
        let d = body.dims();
        let cos_slope = MAX_SLOPE_DEG.to_radians().cos();
        let origin = start;
        // A start inside geometry (e.g. a spawn point from a navmesh built for a thinner agent) is first pushed
        // out; otherwise walls made of many triangles would catch the body on their internal edges.
        let start = if self.upper_overlaps(&d, start) { self.depenetrate(&d, start) } else { start };

        let mut p = start;
        let mut rem = desired;
        let mut path: Vec<Vec3> = Vec::with_capacity(2 * MAX_ITERS + 2);
        path.push(p);
        let mut walls: Vec<Vec3> = Vec::with_capacity(MAX_ITERS);
        let mut slope: Option<Vec3> = None;

        for _ in 0..MAX_ITERS {
            let len_h = rem.length();
            if len_h < 1e-6 {
                break;
            }
            let mut v = rem;
            if let Some(n) = slope {
                v.y = (-rem.dot(n) / n.y).max(0.0) + SLOPE_NUDGE * len_h;
            }
            let dist = v.length();
            let dir = v / dist;
            let centre = p + Vec3::Y * (d.climb + d.upper_half);
            let Some(hit) = self.sweep(&d.upper, centre, dir, dist, SKIN_M) else {
                p += v;
                path.push(p);
                break;
            };
            // Back off so the next cast starts clearly outside the skin (casts starting exactly at the target
            // distance give unreliable normals and spurious hits when moving along a wall).
            let back = (SKIN_M / (-hit.normal.dot(dir)).max(0.2)).min(hit.toi);
            let frac = ((hit.toi - back) / dist).clamp(0.0, 1.0);
            p += v * frac;
            rem *= 1.0 - frac;
            path.push(p);

            // 1. The floor under the foot rose (a step or a ramp): stand on it and go on.
            if let Some(fy) = self.land(&d, p, 0.0) {
                let raised = Vec3::new(p.x, fy, p.z);
                if fy > p.y + RISE_EPS && !self.upper_overlaps(&d, raised) {
                    p = raised;
                    path.push(p);
                    slope = None;
                    continue;
                }
            }
            // 2. A walkable slope at the rim: climb along its plane.
            if hit.normal.y >= cos_slope && slope.is_none_or(|s| s.dot(hit.normal) < 1.0 - 1e-4) {
                slope = Some(hit.normal);
                continue;
            }
            // 3. A wall.
            slope = None;
            if !sliding {
                break;
            }
            let nh = Vec3::new(hit.normal.x, 0.0, hit.normal.z);
            let l = nh.length();
            if l < 1e-3 {
                break;
            }
            let nh = nh / l;
            let into = rem.dot(nh);
            if into < 0.0 {
                rem -= nh * into;
            }
            let rl = rem.length();
            if walls.iter().any(|w| rem.dot(*w) < -GRAZE * rl) {
                break; // A crease between two walls: no way along both.
            }
            walls.push(nh);
        }

        let end = self.finish(&d, start, &path);
        let moved = Vec3::new(end.x - origin.x, 0.0, end.z - origin.z);
        MoveResult { end, collided: moved.length_squared() + 1e-5 < want2 }
    }

    /// Land the end of `path`; if it is unsupported (ledge, hole) or inside geometry, cut it back to the last
    /// valid point along the path (less a margin of a quarter radius, so the foot rests clearly on the floor).
    /// A start that is itself unsupported may fall up to [`PLACE_PROBE_DOWN_M`]; a start inside geometry does
    /// not forbid ending inside geometry.
    fn finish(&self, d: &Dims, start: Vec3, path: &[Vec3]) -> Vec3 {
        let last = *path.last().unwrap_or(&start);
        let landed = |q: Vec3| self.land(d, q, d.climb + DOWN_TOL).map(|fy| Vec3::new(q.x, fy, q.z));
        if let Some(e) = landed(last) {
            if !self.upper_overlaps(d, e) {
                return e;
            }
        }
        // Slow path: decide which requirements apply, then bisect along the path.
        let need_support = self.land(d, start, d.climb + START_SUPPORT_TOL).is_some();
        let need_free = !self.upper_overlaps(d, start);
        let valid = |q: Vec3| -> Option<Vec3> {
            let e = match landed(q) {
                Some(e) => e,
                None if need_support => return None,
                None => self.land(d, q, PLACE_PROBE_DOWN_M).map_or(q, |fy| Vec3::new(q.x, fy, q.z)),
            };
            if need_free && self.upper_overlaps(d, e) {
                return None;
            }
            Some(e)
        };
        if let Some(e) = valid(last) {
            return e;
        }
        // Cumulative horizontal length along the path.
        let mut cum = Vec::with_capacity(path.len());
        let mut total = 0.0;
        cum.push(0.0);
        for w in path.windows(2) {
            total += Vec3::new(w[1].x - w[0].x, 0.0, w[1].z - w[0].z).length();
            cum.push(total);
        }
        let at = |s: f32| -> Vec3 {
            for i in 1..path.len() {
                if s <= cum[i] {
                    let seg = cum[i] - cum[i - 1];
                    let t = if seg > 0.0 { (s - cum[i - 1]) / seg } else { 1.0 };
                    return path[i - 1].lerp(path[i], t);
                }
            }
            last
        };
        let (mut lo, mut hi) = (0.0f32, total);
        let mut found = false;
        for _ in 0..BISECT_STEPS {
            let mid = 0.5 * (lo + hi);
            if valid(at(mid)).is_some() {
                lo = mid;
                found = true;
            } else {
                hi = mid;
            }
        }
        if !found {
            return start;
        }
        let margin = d.foot.radius * 0.5;
        valid(at((lo - margin).max(0.0))).or_else(|| valid(at(lo))).unwrap_or(start)
    }

    /// The nearest position (searched on rings up to the radius + 4 cm, 16 directions) where the upper cylinder
    /// of a body overlapping the scene at `p` is free, landed on the floor when there is one; `p` if none is.
    fn depenetrate(&self, d: &Dims, p: Vec3) -> Vec3 {
        const DIRS: usize = 16;
        const RING: f32 = 0.02;
        let rings = ((d.upper.radius + 0.04) / RING).ceil() as usize;
        for k in 1..=rings {
            let dist = RING * k as f32;
            for j in 0..DIRS {
                let a = std::f32::consts::TAU * j as f32 / DIRS as f32;
                let q = p + Vec3::new(a.cos(), 0.0, a.sin()) * dist;
                let q = self.land(d, q, d.climb + DOWN_TOL).map_or(q, |fy| Vec3::new(q.x, fy, q.z));
                if !self.upper_overlaps(d, q) {
                    return q;
                }
            }
        }
        p
    }

    /// Floor height under the foot of a body at `p`: the foot disk is cast down from `p.y + climb` by
    /// `climb + down`. `None` when there is no floor in that range.
    fn land(&self, d: &Dims, p: Vec3, down: f32) -> Option<f32> {
        let top = p.y + d.climb;
        let centre = Vec3::new(p.x, top + FOOT_HALF, p.z);
        let hit = self.sweep(&d.foot, centre, Vec3::NEG_Y, d.climb + down, 0.0)?;
        Some(top - hit.toi)
    }

    /// First blocking contact of `shape` (centred at `centre`) moving along the unit `dir` by at most
    /// `max_dist`, keeping `target` clearance. Triangles it starts in and moves out of, and grazing contacts,
    /// do not block.
    fn sweep(&self, shape: &Cylinder, centre: Vec3, dir: Vec3, max_dist: f32, target: f32) -> Option<Hit> {
        let pose = Pose::from_translation(centre);
        let a0 = shape.compute_aabb(&pose);
        let a1 = shape.compute_aabb(&Pose::from_translation(centre + dir * max_dist));
        let swept: Aabb = a0.merged(&a1).loosened(target + 1e-3);
        let options = ShapeCastOptions {
            max_time_of_impact: max_dist,
            target_distance: target,
            stop_at_penetration: false,
            compute_impact_geometry_on_penetration: true,
        };
        let mut best: Option<Hit> = None;
        for i in self.mesh.bvh().intersect_aabb(&swept) {
            let tri: Triangle = self.mesh.triangle(i);
            // The triangle is at the identity: pos12 is the body's pose, vel12 its velocity.
            let Ok(Some(h)) = DefaultQueryDispatcher.cast_shapes(&pose, dir, &tri, shape, options) else {
                continue;
            };
            let n = h.normal1;
            if !h.time_of_impact.is_finite() || !n.is_finite() || n.dot(dir) > -GRAZE {
                continue;
            }
            if best.is_none_or(|b| h.time_of_impact < b.toi) {
                best = Some(Hit { toi: h.time_of_impact.max(0.0), normal: n.normalize_or(-dir) });
            }
        }
        best
    }

    /// Does the upper cylinder of a body standing at `p` intersect the scene?
    fn upper_overlaps(&self, d: &Dims, p: Vec3) -> bool {
        let pose = Pose::from_translation(p + Vec3::Y * (d.climb + d.upper_half));
        let aabb = d.upper.compute_aabb(&pose);
        let hit = self.mesh.bvh().intersect_aabb(&aabb).any(|i| {
            let tri = self.mesh.triangle(i);
            DefaultQueryDispatcher.intersection_test(&pose, &tri, &d.upper).is_ok_and(|r| r.intersecting)
        });
        hit
    }

    /// Whether a body standing at floor contact point `pos` intersects the scene. Like the moves, only the part
    /// above `max_climb_m` counts (lower geometry is a step, not an obstacle).
    pub fn overlaps(&self, body: &BodyShape, pos: Vec3) -> bool {
        pos.is_finite() && self.upper_overlaps(&body.dims(), pos)
    }

    /// Height of the first surface hit by a ray cast straight down at (x, z) from `near_y + GROUND_PROBE_UP_M`,
    /// at most [`GROUND_PROBE_DOWN_M`] below `near_y`.
    pub fn ground_height(&self, x: f32, z: f32, near_y: f32) -> Option<f32> {
        let origin = Vec3::new(x, near_y + GROUND_PROBE_UP_M, z);
        if !origin.is_finite() {
            return None;
        }
        let ray = Ray::new(origin, Vec3::NEG_Y);
        let toi = self.mesh.cast_local_ray(&ray, GROUND_PROBE_UP_M + GROUND_PROBE_DOWN_M, true)?;
        Some(origin.y - toi)
    }

    /// Drop a body onto the floor under `pos` the way moves do (foot disk from `pos.y + max_climb_m`, down to
    /// [`PLACE_PROBE_DOWN_M`] below `pos.y`), then push it out of walls it overlaps (at most about its radius).
    /// `None` when there is no floor in range. Use it to spawn the body.
    pub fn place_body(&self, body: &BodyShape, pos: Vec3) -> Option<Vec3> {
        if !pos.is_finite() {
            return None;
        }
        let d = body.dims();
        let landed = self.land(&d, pos, PLACE_PROBE_DOWN_M).map(|fy| Vec3::new(pos.x, fy, pos.z))?;
        Some(if self.upper_overlaps(&d, landed) { self.depenetrate(&d, landed) } else { landed })
    }
}

/// Analytic test scenes shared with the body tests.
#[cfg(test)]
pub(crate) mod test_scenes;

#[cfg(test)]
mod tests;
