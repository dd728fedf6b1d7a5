//! habitat-sim's step filter, `try_step` (sliding) and `try_step_no_sliding`.
//!
//! Sliding is Detour's own `moveAlongSurface`. Without sliding, this follows the patched `moveAlongSurface` of
//! erikwijmans/recastnavigation @ 8eef00be, which habitat-sim used until February 2026 and so every published
//! HM3D benchmark ran with: a breadth-first walk from the start polygon that stops at the polygon containing the
//! target, crosses only portals the start → target segment crosses, and otherwise ends where that segment meets a
//! wall edge (the crossing nearest the target). habitat-sim HEAD (#2616) re-implemented no-sliding as a pass over
//! the wall edges of the polygons upstream Detour visited, regardless of whether the target lies inside one; a
//! body that has stopped on a wall edge then meets that edge again at t = 0 on every later step and cannot leave it
//! (`tests::the_body_moves_with_habitats_step_filter_and_collision_rule` checks that it can here).

use super::{ok, passes, poly_verts, project, tile_poly, Detour, PathFinder, PolyRef, MAX_POLYS};
use glam::{Vec2, Vec3};
use recastnavigation_sys as sys;

/// The fork's `MAX_STACK` and tiny node pool size.
const MAX_STACK: usize = 48;
const TINY_POOL: usize = 64;

impl PathFinder {
    /// habitat-sim's `try_step(start, end)` (`sliding`) or `try_step_no_sliding`: where a move from `start`
    /// toward `end` ends on the navmesh. Returns `start` when either end does not project or they are on
    /// different islands.
    pub fn try_step(&self, start: Vec3, end: Vec3, sliding: bool) -> Vec3 {
        let d = self.lock();
        let (Some((start_ref, path_start)), Some((end_ref, _))) = (project(&d, start), project(&d, end)) else { return start };
        if !self.connected(start_ref, end_ref) {
            return start;
        }
        let (mut end_point, visited) = if sliding {
            let mut polys = [0 as PolyRef; MAX_POLYS];
            let mut n = 0i32;
            let mut out = [0f32; 3];
            // SAFETY: buffers sized MAX_POLYS; query and filter live.
            unsafe {
                (*d.query).moveAlongSurface(
                    start_ref,
                    path_start.as_ref().as_ptr(),
                    end.as_ref().as_ptr(),
                    &d.filter,
                    out.as_mut_ptr(),
                    polys.as_mut_ptr(),
                    &mut n,
                    MAX_POLYS as i32,
                );
            }
            (Vec3::from_array(out), polys[..n.max(0) as usize].to_vec())
        } else {
            move_without_sliding(&d, start_ref, path_start, end)
        };
        let Some(&last) = visited.last() else { return start };
        let mut h = end_point.y;
        // SAFETY: `last` is a polygon the walk visited.
        if ok(unsafe { (*d.query).getPolyHeight(last, end_point.as_ref().as_ptr(), &mut h) }) {
            end_point.y = h;
        }
        // Thin walls: if the end projects onto another island, nudge it 0.1 mm toward the last polygon's centre.
        let end_island_ok = project(&d, end_point).is_some_and(|(r, _)| self.connected(start_ref, r));
        if !end_island_ok {
            let vs = poly_verts(&d, last);
            let c = vs.iter().copied().sum::<Vec3>() / vs.len().max(1) as f32;
            end_point += 1e-4 * (c - end_point).normalize_or_zero();
        }
        end_point
    }
}

/// The fork's `moveAlongSurface(..., allowSliding = false)`: the end point and the visited polygons, start first
/// (empty when the walk found no end: the body stays).
fn move_without_sliding(d: &Detour, start_ref: PolyRef, start: Vec3, end: Vec3) -> (Vec3, Vec<PolyRef>) {
    // Nodes: (polygon, parent index).
    let mut nodes: Vec<(PolyRef, Option<usize>)> = vec![(start_ref, None)];
    let mut stack: std::collections::VecDeque<usize> = [0].into();
    let mut best_pos = start;
    let mut best_dist = f32::MAX;
    let mut best: Option<usize> = None;
    let search = start.lerp(end, 0.5);
    let search_rad_sqr = (start.distance(end) / 2.0 + 0.001).powi(2);
    while let Some(cur) = stack.pop_front() {
        let cur_ref = nodes[cur].0;
        let (tile, poly) = tile_poly(d, cur_ref);
        let verts = poly_verts(d, cur_ref);
        if point_in_polygon(end, &verts) {
            best = Some(cur);
            best_pos = end;
            break;
        }
        let nv = verts.len();
        for i in 0..nv {
            let j = (i + nv - 1) % nv;
            let mut neis: Vec<PolyRef> = Vec::new();
            if poly.neis[j] & sys::DT_EXT_LINK != 0 {
                let mut l = poly.firstLink;
                while l != sys::DT_NULL_LINK {
                    // SAFETY: link indices come from the tile's own chain.
                    let link = unsafe { &*tile.links.add(l as usize) };
                    l = link.next;
                    if link.edge as usize == j && link.ref_ != 0 && passes(d, tile_poly(d, link.ref_).1) && neis.len() < 8 {
                        neis.push(link.ref_);
                    }
                }
            } else if poly.neis[j] != 0 {
                // SAFETY: the polygon's tile is live; its base reference plus an in-tile index is a valid reference.
                let r = unsafe { (*d.mesh).getPolyRefBase(tile) } | (poly.neis[j] as u32 - 1);
                if passes(d, tile_poly(d, r).1) {
                    neis.push(r);
                }
            }
            let (vj, vi) = (verts[j], verts[i]);
            if neis.is_empty() {
                // A wall edge: where the segment meets it.
                if let Some((s, t)) = intersect_seg_seg_2d(vj, vi, start, end) {
                    if (0.0..=1.0).contains(&t) && (0.0..=1.0).contains(&s) {
                        let p = vj.lerp(vi, s);
                        let d2 = Vec2::new(p.x - end.x, p.z - end.z).length_squared();
                        if d2 < best_dist {
                            best_pos = p;
                            best_dist = d2;
                            best = Some(cur);
                        }
                    }
                }
                continue;
            }
            for r in neis {
                if nodes.len() >= TINY_POOL || nodes.iter().any(|n| n.0 == r) {
                    continue;
                }
                if dist_pt_seg_sqr_2d(search, vj, vi) > search_rad_sqr {
                    continue;
                }
                let crosses = intersect_seg_seg_2d(vj, vi, start, end).is_some_and(|(s, t)| (0.0..=1.0).contains(&t) && (0.0..=1.0).contains(&s));
                if !crosses {
                    continue;
                }
                if stack.len() < MAX_STACK {
                    nodes.push((r, Some(cur)));
                    stack.push_back(nodes.len() - 1);
                }
            }
        }
    }
    let mut visited = Vec::new();
    let mut at = best;
    while let Some(k) = at {
        visited.push(nodes[k].0);
        at = nodes[k].1;
    }
    visited.reverse();
    (best_pos, visited)
}

/// Detour's `dtPointInPolygon` (x–z plane, even–odd rule).
fn point_in_polygon(p: Vec3, verts: &[Vec3]) -> bool {
    let mut c = false;
    let n = verts.len();
    for i in 0..n {
        let (vi, vj) = (verts[i], verts[(i + n - 1) % n]);
        if ((vi.z > p.z) != (vj.z > p.z)) && (p.x < (vj.x - vi.x) * (p.z - vi.z) / (vj.z - vi.z) + vi.x) {
            c = !c;
        }
    }
    c
}

/// Detour's `dtDistancePtSegSqr2D`.
fn dist_pt_seg_sqr_2d(pt: Vec3, p: Vec3, q: Vec3) -> f32 {
    let (pqx, pqz) = (q.x - p.x, q.z - p.z);
    let (dx, dz) = (pt.x - p.x, pt.z - p.z);
    let d = pqx * pqx + pqz * pqz;
    let mut t = pqx * dx + pqz * dz;
    if d > 0.0 {
        t /= d;
    }
    let t = t.clamp(0.0, 1.0);
    let (ex, ez) = (p.x + t * pqx - pt.x, p.z + t * pqz - pt.z);
    ex * ex + ez * ez
}

/// Detour's `dtIntersectSegSeg2D` (x–z plane): parameters `s` along a→b and `t` along c→d, `None` if parallel.
fn intersect_seg_seg_2d(ap: Vec3, aq: Vec3, bp: Vec3, bq: Vec3) -> Option<(f32, f32)> {
    let perp = |u: Vec3, v: Vec3| u.x * v.z - u.z * v.x;
    let (u, v, w) = (aq - ap, bq - bp, ap - bp);
    let dd = perp(u, v);
    if dd.abs() < 1e-6 {
        return None;
    }
    Some((perp(v, w) / dd, perp(u, w) / dd))
}
