//! Heightfield voxelisation, walkable nodes, links, erosion and islands.

use super::{MinItem, NavMesh, NavMeshSettings, NodeId, DIRS, NONE};
use glam::Vec3;
use std::cmp::Ordering;
use std::collections::BinaryHeap;

#[derive(Clone, Copy, Debug)]
struct Span {
    ymin: f32,
    ymax: f32,
    walkable: bool,
}

pub(super) fn build(tris: &[[Vec3; 3]], s: &NavMeshSettings) -> NavMesh {
    let cs = s.cell_size_m;
    let mut lo = Vec3::splat(f32::INFINITY);
    let mut hi = Vec3::splat(f32::NEG_INFINITY);
    for t in tris {
        for v in t {
            if v.is_finite() {
                lo = lo.min(*v);
                hi = hi.max(*v);
            }
        }
    }
    if !lo.is_finite() {
        return empty(s);
    }
    let origin = [lo.x - cs, lo.z - cs];
    let dims = [((hi.x - origin[0]) / cs).ceil() as u32 + 2, ((hi.z - origin[1]) / cs).ceil() as u32 + 2];
    let ncols = dims[0] as usize * dims[1] as usize;
    let mut cols: Vec<Vec<Span>> = vec![Vec::new(); ncols];
    let walkable_ny = s.agent_max_slope_deg.to_radians().cos();

    // 1. Rasterise: clip each triangle to every cell column it overlaps; the clipped polygon's y range is a span.
    let mut row_poly = Vec::with_capacity(12);
    let mut cell_poly = Vec::with_capacity(12);
    let mut tmp = Vec::with_capacity(12);
    for t in tris {
        if !t.iter().all(|v| v.is_finite()) {
            continue;
        }
        let n = (t[1] - t[0]).cross(t[2] - t[0]);
        let len = n.length();
        if len < 1e-12 {
            continue;
        }
        // Recast: walkable when the counter-clockwise face normal points up within the max slope.
        let walkable = n.y / len >= walkable_ny;
        let tmin = t[0].min(t[1]).min(t[2]);
        let tmax = t[0].max(t[1]).max(t[2]);
        let x0 = (((tmin.x - origin[0]) / cs - 1e-3).floor() as i64).max(0) as u32;
        let x1 = (((tmax.x - origin[0]) / cs).floor() as i64).min(dims[0] as i64 - 1) as u32;
        let z0 = (((tmin.z - origin[1]) / cs - 1e-3).floor() as i64).max(0) as u32;
        let z1 = (((tmax.z - origin[1]) / cs).floor() as i64).min(dims[1] as i64 - 1) as u32;
        for z in z0..=z1 {
            let za = origin[1] + z as f32 * cs;
            row_poly.clear();
            row_poly.extend_from_slice(t);
            clip(&mut row_poly, &mut tmp, 2, za, true);
            clip(&mut row_poly, &mut tmp, 2, za + cs, false);
            // A face lying exactly on a cell boundary belongs to the cell on its solid (back) side.
            if row_poly.len() < 3 || on_boundary_wrong_side(&row_poly, 2, za, cs, n.z) {
                continue;
            }
            for x in x0..=x1 {
                let xa = origin[0] + x as f32 * cs;
                cell_poly.clear();
                cell_poly.extend_from_slice(&row_poly);
                clip(&mut cell_poly, &mut tmp, 0, xa, true);
                clip(&mut cell_poly, &mut tmp, 0, xa + cs, false);
                if cell_poly.len() < 3 || on_boundary_wrong_side(&cell_poly, 0, xa, cs, n.x) {
                    continue;
                }
                let (mut ymin, mut ymax) = (f32::INFINITY, f32::NEG_INFINITY);
                for v in &cell_poly {
                    ymin = ymin.min(v.y);
                    ymax = ymax.max(v.y);
                }
                cols[(z * dims[0] + x) as usize].push(Span { ymin, ymax, walkable });
            }
        }
    }

    // 2. Merge overlapping spans per column (Recast's addSpan flag rule) and drop low-hanging obstacles.
    let merge_gap = s.cell_height_m;
    let climb = s.agent_max_climb_m;
    for col in &mut cols {
        if col.is_empty() {
            continue;
        }
        col.sort_by(|a, b| a.ymin.partial_cmp(&b.ymin).unwrap_or(Ordering::Equal));
        let mut out: Vec<Span> = Vec::with_capacity(col.len());
        for sp in col.drain(..) {
            match out.last_mut() {
                Some(cur) if sp.ymin <= cur.ymax + merge_gap => {
                    if sp.ymax > cur.ymax {
                        if sp.ymax - cur.ymax <= merge_gap {
                            cur.walkable |= sp.walkable;
                        } else {
                            cur.walkable = sp.walkable;
                        }
                        cur.ymax = sp.ymax;
                    } else if cur.ymax - sp.ymax <= merge_gap {
                        cur.walkable |= sp.walkable;
                    }
                }
                _ => out.push(sp),
            }
        }
        // filterLowHangingWalkableObstacles: a non-walkable span just above a walkable one (≤ climb) is walkable.
        for i in 1..out.len() {
            if !out[i].walkable && out[i - 1].walkable && out[i].ymax - out[i - 1].ymax <= climb && out[i].ymin - out[i - 1].ymax <= merge_gap {
                out[i].walkable = true;
            }
        }
        *col = out;
    }

    // 3. Nodes: walkable span tops with clearance ≥ agent height up to the next span.
    let mut col_start = Vec::with_capacity(ncols + 1);
    let mut node_y = Vec::new();
    let mut node_ceil = Vec::new();
    let mut node_col = Vec::new();
    for (ci, col) in cols.iter().enumerate() {
        col_start.push(node_y.len() as u32);
        for (i, sp) in col.iter().enumerate() {
            let ceil = col.get(i + 1).map(|n| n.ymin).unwrap_or(f32::INFINITY);
            if sp.walkable && ceil - sp.ymax >= s.agent_height_m {
                node_y.push(sp.ymax);
                node_ceil.push(ceil);
                node_col.push(ci as u32);
            }
        }
    }
    col_start.push(node_y.len() as u32);
    drop(cols);

    let mut nm = NavMesh {
        settings: s.clone(),
        origin,
        dims,
        col_start,
        node_y,
        node_col,
        links: Vec::new(),
        node_clearance: Vec::new(),
        island: Vec::new(),
        island_sizes: Vec::new(),
    };
    nm.links = link(&nm, &node_ceil);

    // 4. Erode by the agent radius: drop nodes whose cell lies entirely within the radius of an unconnected
    //    edge (centre closer than radius − cs/2), so the walkable boundary is unbiased at cell resolution.
    let clearance = clearance(&nm, s.agent_radius_m + cs);
    let keep: Vec<bool> = clearance.iter().map(|&c| c >= s.agent_radius_m - 0.5 * cs + 1e-4).collect();
    let mut nm = compact(nm, &keep, &node_ceil);
    nm.node_clearance = clearance.iter().zip(&keep).filter(|(_, &k)| k).map(|(&c, _)| c).collect();
    label_islands(nm)
}

fn empty(s: &NavMeshSettings) -> NavMesh {
    NavMesh {
        settings: s.clone(),
        origin: [0.0, 0.0],
        dims: [1, 1],
        col_start: vec![0, 0],
        node_y: vec![],
        node_col: vec![],
        links: vec![],
        node_clearance: vec![],
        island: vec![],
        island_sizes: vec![],
    }
}

/// Whether a clipped polygon lies flat on the lower or upper boundary `lo`/`lo + cs` of a cell along `axis`,
/// with the face's front (normal component `n_axis`) pointing into this cell, so the solid is in the neighbour.
fn on_boundary_wrong_side(poly: &[Vec3], axis: usize, lo: f32, cs: f32, n_axis: f32) -> bool {
    let on_lower = poly.iter().all(|v| v[axis] - lo < 2e-5);
    let on_upper = poly.iter().all(|v| lo + cs - v[axis] < 2e-5);
    (on_lower && n_axis >= 0.0) || (on_upper && n_axis < 0.0)
}

/// Sutherland–Hodgman clip of a convex polygon against the half-space `v[axis] >= value` (`keep_greater`) or `<=`.
fn clip(poly: &mut Vec<Vec3>, tmp: &mut Vec<Vec3>, axis: usize, value: f32, keep_greater: bool) {
    tmp.clear();
    let n = poly.len();
    // A small tolerance keeps faces lying exactly on the clip plane (walls on cell boundaries).
    const EPS: f32 = 1e-5;
    let side = |v: &Vec3| if keep_greater { v[axis] - value + EPS } else { value - v[axis] + EPS };
    for i in 0..n {
        let a = poly[i];
        let b = poly[(i + 1) % n];
        let (da, db) = (side(&a), side(&b));
        if da >= 0.0 {
            tmp.push(a);
        }
        if (da >= 0.0) != (db >= 0.0) {
            let t = da / (da - db);
            tmp.push(a + (b - a) * t);
        }
    }
    std::mem::swap(poly, tmp);
}

/// Connect each node to the neighbour-column node it can step to (|Δy| ≤ climb, shared clearance ≥ height).
/// Diagonal links need both adjacent cardinal links (no corner cutting).
fn link(nm: &NavMesh, ceil: &[f32]) -> Vec<[NodeId; 8]> {
    let s = &nm.settings;
    let n = nm.node_count();
    let mut links = vec![[NONE; 8]; n];
    for a in 0..n {
        let (x, z) = nm.col_xz(nm.node_col[a]);
        let ya = nm.node_y[a];
        for (d, (dx, dz)) in DIRS.iter().enumerate().take(4) {
            let Some(col) = nm.col_of(x + dx, z + dz) else { continue };
            let mut best = NONE;
            let mut best_dy = f32::INFINITY;
            for b in nm.nodes_in_col(col) {
                let yb = nm.node_y[b as usize];
                let dy = (yb - ya).abs();
                let gap = ceil[a].min(ceil[b as usize]) - ya.max(yb);
                if dy <= s.agent_max_climb_m && gap >= s.agent_height_m && dy < best_dy {
                    best = b;
                    best_dy = dy;
                }
            }
            links[a][d] = best;
        }
    }
    for a in 0..n {
        for d in 4..8 {
            let (dx, dz) = DIRS[d];
            let cx = (0..4).find(|&c| DIRS[c] == (dx, 0)).unwrap();
            let cz = (0..4).find(|&c| DIRS[c] == (0, dz)).unwrap();
            let (via_x, via_z) = (links[a][cx], links[a][cz]);
            if via_x == NONE || via_z == NONE {
                continue;
            }
            let t1 = links[via_x as usize][cz];
            let t2 = links[via_z as usize][cx];
            if t1 != NONE && t1 == t2 {
                links[a][d] = t1;
            }
        }
    }
    links
}

/// Exact-seed Euclidean distance transform from the walkable boundary (edge midpoints of missing cardinal
/// links), computed up to `limit` (farther nodes get +∞).
fn clearance(nm: &NavMesh, limit: f32) -> Vec<f32> {
    let n = nm.node_count();
    let radius = limit;
    let cs = nm.cs();
    let mut seed: Vec<glam::Vec2> = vec![glam::Vec2::splat(f32::INFINITY); n];
    let mut dist = vec![f32::INFINITY; n];
    let mut heap = BinaryHeap::new();
    let xz = |a: usize| {
        let p = nm.node_pos(a as NodeId);
        glam::Vec2::new(p.x, p.z)
    };
    for a in 0..n {
        let c = xz(a);
        for d in 0..4 {
            if nm.links[a][d] == NONE {
                let e = c + glam::Vec2::new(DIRS[d].0 as f32, DIRS[d].1 as f32) * (0.5 * cs);
                let dd = c.distance(e);
                if dd < dist[a] {
                    dist[a] = dd;
                    seed[a] = e;
                }
            }
        }
        if dist[a].is_finite() {
            heap.push(MinItem(dist[a], a as NodeId));
        }
    }
    while let Some(MinItem(d, a)) = heap.pop() {
        let a = a as usize;
        if d > dist[a] || d >= radius {
            continue;
        }
        for &b in &nm.links[a] {
            if b == NONE {
                continue;
            }
            let b = b as usize;
            let nd = xz(b).distance(seed[a]);
            if nd < dist[b] {
                dist[b] = nd;
                seed[b] = seed[a];
                heap.push(MinItem(nd, b as NodeId));
            }
        }
    }
    dist
}

/// Drop removed nodes and relink.
fn compact(nm: NavMesh, keep: &[bool], ceil: &[f32]) -> NavMesh {
    let mut col_start = Vec::with_capacity(nm.col_start.len());
    let mut node_y = Vec::new();
    let mut node_col = Vec::new();
    let mut new_ceil = Vec::new();
    for col in 0..(nm.col_start.len() - 1) {
        col_start.push(node_y.len() as u32);
        for a in nm.nodes_in_col(col as u32) {
            if keep[a as usize] {
                node_y.push(nm.node_y[a as usize]);
                node_col.push(col as u32);
                new_ceil.push(ceil[a as usize]);
            }
        }
    }
    col_start.push(node_y.len() as u32);
    let mut out = NavMesh { col_start, node_y, node_col, links: vec![], ..nm };
    out.links = link(&out, &new_ceil);
    out
}

/// Connected components, renumbered by decreasing size.
fn label_islands(mut nm: NavMesh) -> NavMesh {
    let n = nm.node_count();
    let mut comp = vec![u32::MAX; n];
    let mut sizes: Vec<u32> = Vec::new();
    let mut stack = Vec::new();
    for s in 0..n {
        if comp[s] != u32::MAX {
            continue;
        }
        let id = sizes.len() as u32;
        let mut size = 0;
        comp[s] = id;
        stack.push(s);
        while let Some(a) = stack.pop() {
            size += 1;
            for &b in &nm.links[a] {
                if b != NONE && comp[b as usize] == u32::MAX {
                    comp[b as usize] = id;
                    stack.push(b as usize);
                }
            }
        }
        sizes.push(size);
    }
    let mut order: Vec<u32> = (0..sizes.len() as u32).collect();
    order.sort_by(|&a, &b| sizes[b as usize].cmp(&sizes[a as usize]).then(a.cmp(&b)));
    let mut rank = vec![0u32; sizes.len()];
    for (r, &c) in order.iter().enumerate() {
        rank[c as usize] = r as u32;
    }
    nm.island = comp.iter().map(|&c| rank[c as usize]).collect();
    nm.island_sizes = order.iter().map(|&c| sizes[c as usize]).collect();
    nm
}
