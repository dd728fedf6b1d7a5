//! Structure geometry of a home: walls (mitred joins, arcs, sloped tops, door and window openings), room floors
//! and ceilings. Plan coordinates are metres (x right, y down the plan); world = (x, height, y).

use crate::scene::Mesh;
use glam::{Vec2, Vec3};
use std::collections::HashMap;

/// World point of a plan point at a height.
pub fn world(p: Vec2, h: f32) -> Vec3 {
    Vec3::new(p.x, h, p.y)
}

/// Collects triangles per material for one node (an instance or the structure).
pub struct MeshSink {
    pub instance: u32,
    meshes: Vec<Mesh>,
    by_material: HashMap<usize, usize>,
}

impl MeshSink {
    pub fn new(instance: u32) -> Self {
        MeshSink { instance, meshes: Vec::new(), by_material: HashMap::new() }
    }
    pub fn mesh(&mut self, material: usize) -> &mut Mesh {
        let next = self.meshes.len();
        let i = *self.by_material.entry(material).or_insert(next);
        if i == next {
            self.meshes.push(Mesh { material, ..Default::default() });
        }
        &mut self.meshes[i]
    }
    /// A planar quad facing `facing` (the winding is chosen so the counter-clockwise normal points that way).
    /// Degenerate quads are skipped. `normals`: per-corner shading normals (default: `facing`).
    pub fn quad(&mut self, material: usize, p: [Vec3; 4], facing: Vec3, normals: Option<[Vec3; 4]>, uv: [[f32; 2]; 4]) {
        let area = (p[1] - p[0]).cross(p[2] - p[0]) + (p[2] - p[0]).cross(p[3] - p[0]);
        if area.length() < 1e-9 {
            return;
        }
        let nrm = normals.unwrap_or([facing; 4]);
        let m = self.mesh(material);
        let base = m.positions.len() as u32;
        for k in 0..4 {
            m.positions.push(p[k].into());
            m.normals.push(nrm[k].normalize_or(facing).into());
            m.uvs.push(uv[k]);
        }
        if area.dot(facing) >= 0.0 {
            m.indices.extend([base, base + 1, base + 2, base, base + 2, base + 3]);
        } else {
            m.indices.extend([base, base + 2, base + 1, base, base + 3, base + 2]);
        }
    }
    pub fn finish(self) -> Vec<Mesh> {
        let id = self.instance;
        self.meshes
            .into_iter()
            .filter(|m| !m.indices.is_empty())
            .map(|mut m| {
                m.complete(id);
                m
            })
            .collect()
    }
}

/// Materials of a wall's faces and their texture sizes in metres (`None`: untextured, zero UVs).
#[derive(Clone, Copy, Debug)]
pub struct WallLook {
    pub left: (usize, Option<[f32; 2]>),
    pub right: (usize, Option<[f32; 2]>),
    pub top: (usize, Option<[f32; 2]>),
}

/// A wall as the home describes it (metres).
#[derive(Clone, Debug)]
pub struct WallSpec {
    pub start: Vec2,
    pub end: Vec2,
    pub thickness: f32,
    pub height: f32,
    pub height_at_end: f32,
    /// Signed arc extent in radians (curved wall), Sweet Home 3D's `arcExtent`.
    pub arc_extent: Option<f32>,
    pub wall_at_start: Option<usize>,
    pub wall_at_end: Option<usize>,
}

#[derive(Clone, Debug)]
enum Centre {
    Straight { a: Vec2, dir: Vec2 },
    Arc { c: Vec2, r: f32, theta0: f32, delta: f32 },
}

/// A wall's centreline parametrised by arc length `s ∈ [0, length]`, with mitred end points.
#[derive(Clone, Debug)]
pub struct WallShape {
    centre: Centre,
    pub length: f32,
    pub thickness: f32,
    h0: f32,
    h1: f32,
    /// Left and right side points at the start and at the end, after joining with neighbouring walls.
    start_lr: [Vec2; 2],
    end_lr: [Vec2; 2],
}

fn cross(a: Vec2, b: Vec2) -> f32 {
    a.x * b.y - a.y * b.x
}

/// Sweet Home 3D's "left" of a direction in plan coordinates: (sin a, −cos a) for direction (cos a, sin a).
fn left_of(dir: Vec2) -> Vec2 {
    Vec2::new(dir.y, -dir.x)
}

impl WallShape {
    fn unjoined(w: &WallSpec) -> WallShape {
        let chord = w.end - w.start;
        let len = chord.length().max(1e-6);
        let centre = match w.arc_extent {
            Some(ext) if ext.abs() > 1e-3 && len > 1e-4 => {
                // Sweet Home 3D (Wall.getXArcCircleCenter): the centre lies on the chord's bisector, on the chord's
                // left for a positive extent, at tan((π − extent)/2) · chord/2 from its middle.
                let to_centre = if ext.abs() > std::f32::consts::PI { -(std::f32::consts::PI + ext) / 2.0 } else { (std::f32::consts::PI - ext) / 2.0 };
                let dist = to_centre.tan() * len / 2.0;
                let mid = (w.start + w.end) * 0.5;
                let angle = (w.start.x - w.end.x).atan2(w.end.y - w.start.y);
                let c = mid + dist * Vec2::new(angle.cos(), angle.sin());
                let r = (w.start - c).length();
                let theta0 = (w.start.y - c.y).atan2(w.start.x - c.x);
                // Sweep in the direction that ends at `end`.
                let at = |d: f32| c + r * Vec2::new((theta0 + d).cos(), (theta0 + d).sin());
                let delta = if (at(ext) - w.end).length() <= (at(-ext) - w.end).length() { ext } else { -ext };
                Centre::Arc { c, r, theta0, delta }
            }
            _ => Centre::Straight { a: w.start, dir: chord / len },
        };
        let length = match &centre {
            Centre::Straight { .. } => len,
            Centre::Arc { r, delta, .. } => r * delta.abs(),
        };
        let mut s = WallShape { centre, length, thickness: w.thickness, h0: w.height, h1: w.height_at_end, start_lr: [Vec2::ZERO; 2], end_lr: [Vec2::ZERO; 2] };
        s.start_lr = [s.offset(0.0, 1.0), s.offset(0.0, -1.0)];
        s.end_lr = [s.offset(s.length, 1.0), s.offset(s.length, -1.0)];
        s
    }

    pub fn centre_at(&self, s: f32) -> Vec2 {
        match &self.centre {
            Centre::Straight { a, dir } => *a + *dir * s,
            Centre::Arc { c, r, theta0, delta } => {
                let th = theta0 + delta * (s / self.length.max(1e-9));
                *c + *r * Vec2::new(th.cos(), th.sin())
            }
        }
    }
    pub fn tangent(&self, s: f32) -> Vec2 {
        match &self.centre {
            Centre::Straight { dir, .. } => *dir,
            Centre::Arc { theta0, delta, .. } => {
                let th = theta0 + delta * (s / self.length.max(1e-9));
                Vec2::new(-th.sin(), th.cos()) * delta.signum()
            }
        }
    }
    pub fn left_normal(&self, s: f32) -> Vec2 {
        left_of(self.tangent(s))
    }
    /// Unjoined side point: `side` = +1 left, −1 right.
    fn offset(&self, s: f32, side: f32) -> Vec2 {
        self.centre_at(s) + self.left_normal(s) * (side * self.thickness * 0.5)
    }
    /// Side point used for geometry: the mitred corner at the ends, the offset centreline inside.
    fn side(&self, s: f32, left: bool) -> Vec2 {
        let k = if left { 0 } else { 1 };
        if s <= 1e-5 {
            self.start_lr[k]
        } else if s >= self.length - 1e-5 {
            self.end_lr[k]
        } else {
            self.offset(s, if left { 1.0 } else { -1.0 })
        }
    }
    fn height_at(&self, s: f32) -> f32 {
        self.h0 + (self.h1 - self.h0) * (s / self.length.max(1e-9)).clamp(0.0, 1.0)
    }
    pub fn max_height(&self) -> f32 {
        self.h0.max(self.h1)
    }
    pub fn is_arc(&self) -> bool {
        matches!(self.centre, Centre::Arc { .. })
    }
    /// Arc length and signed left offset of a plan point's projection on the centreline.
    pub fn project(&self, p: Vec2) -> (f32, f32) {
        match &self.centre {
            Centre::Straight { a, dir } => ((p - *a).dot(*dir), (p - *a).dot(left_of(*dir))),
            Centre::Arc { c, theta0, delta, .. } => {
                let th = (p.y - c.y).atan2(p.x - c.x);
                let mut rel = th - theta0;
                while rel > std::f32::consts::PI {
                    rel -= std::f32::consts::TAU;
                }
                while rel < -std::f32::consts::PI {
                    rel += std::f32::consts::TAU;
                }
                let s = rel / delta * self.length;
                let sc = s.clamp(0.0, self.length);
                (s, (p - self.centre_at(sc)).dot(self.left_normal(sc)))
            }
        }
    }
    /// Side line (point, direction along the wall) at one end: `end` false = start.
    fn side_line(&self, end: bool, left: bool) -> (Vec2, Vec2) {
        let s = if end { self.length } else { 0.0 };
        (self.offset(s, if left { 1.0 } else { -1.0 }), self.tangent(s))
    }
}

fn intersect(p: Vec2, u: Vec2, q: Vec2, v: Vec2) -> Option<Vec2> {
    let d = cross(u, v);
    if d.abs() < 1e-6 {
        return None;
    }
    let a = cross(q - p, v) / d;
    Some(p + u * a)
}

/// Shapes of all walls with their joins mitred as Sweet Home 3D computes them (`Wall.getPoints`): each side line
/// is cut where it meets the matching side line of the wall joined at that end.
pub fn wall_shapes(walls: &[WallSpec]) -> Vec<WallShape> {
    let base: Vec<WallShape> = walls.iter().map(WallShape::unjoined).collect();
    let mut out = base.clone();
    for (i, w) in walls.iter().enumerate() {
        for end in [false, true] {
            let Some(j) = (if end { w.wall_at_end } else { w.wall_at_start }) else { continue };
            if j == i || j >= walls.len() {
                continue;
            }
            // Which end of the neighbour touches us.
            let other_end = if walls[j].wall_at_end == Some(i) {
                true
            } else if walls[j].wall_at_start == Some(i) {
                false
            } else {
                continue;
            };
            // Neighbour direction leaving the joint, to match sides: same orientation when our start meets its end
            // (or our end its start); reversed otherwise, which swaps left and right.
            let same = end != other_end;
            let limit = 2.0 * base[i].thickness.max(base[j].thickness);
            for left in [true, false] {
                let (p, u) = base[i].side_line(end, left);
                let (q, v) = base[j].side_line(other_end, if same { left } else { !left });
                let k = if left { 0 } else { 1 };
                let cur = if end { base[i].end_lr[k] } else { base[i].start_lr[k] };
                if let Some(x) = intersect(p, u, q, v) {
                    if (x - cur).length() < limit {
                        if end {
                            out[i].end_lr[k] = x;
                        } else {
                            out[i].start_lr[k] = x;
                        }
                    }
                }
            }
        }
    }
    out
}

/// A rectangular hole in a wall: arc-length span and height span (metres above the floor).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Opening {
    pub s0: f32,
    pub s1: f32,
    pub h0: f32,
    pub h1: f32,
}

/// Solid height intervals; `f32::INFINITY` as an upper bound means "up to the wall's top".
type Spans = Vec<(f32, f32)>;

fn subtract(spans: &Spans, hole: (f32, f32)) -> Spans {
    let mut out = Vec::new();
    for &(a, b) in spans {
        if hole.1 <= a || hole.0 >= b {
            out.push((a, b));
            continue;
        }
        if hole.0 > a {
            out.push((a, hole.0));
        }
        if hole.1 < b {
            out.push((hole.1, b));
        }
    }
    out.retain(|(a, b)| b - a > 1e-5);
    out
}

fn resolve_top(spans: &Spans, top: f32) -> Spans {
    spans.iter().map(|&(a, b)| (a, if b.is_infinite() { top } else { b })).filter(|(a, b)| b - a > 1e-5).collect()
}

fn minus(a: &Spans, b: &Spans) -> Spans {
    let mut out = a.clone();
    for &h in b {
        out = subtract(&out, h);
    }
    out
}

fn uv(scale: Option<[f32; 2]>, u: f32, v: f32) -> [f32; 2] {
    match scale {
        Some([w, h]) => [u / w, -v / h],
        None => [0.0, 0.0],
    }
}

/// Emit one wall's faces: both sides, top, end caps, and the sills, lintels and jambs of its openings.
pub fn build_wall(shape: &WallShape, openings: &[Opening], look: &WallLook, sink: &mut MeshSink) {
    let len = shape.length;
    if len < 1e-4 {
        return;
    }
    let mut breaks = vec![0.0, len];
    for o in openings {
        breaks.push(o.s0.clamp(0.0, len));
        breaks.push(o.s1.clamp(0.0, len));
    }
    if shape.is_arc() {
        let Centre::Arc { delta, .. } = shape.centre else { unreachable!() };
        let n = ((delta.abs() / 5f32.to_radians()).ceil() as usize).max(4);
        breaks.extend((1..n).map(|k| len * k as f32 / n as f32));
    }
    breaks.sort_by(f32::total_cmp);
    breaks.dedup_by(|a, b| (*a - *b).abs() < 1e-4);
    let n = breaks.len() - 1;
    // Solid spans of each interval between breaks.
    let solid: Vec<Spans> = (0..n)
        .map(|k| {
            let (sa, sb) = (breaks[k], breaks[k + 1]);
            let sm = 0.5 * (sa + sb);
            let top_min = shape.height_at(sa).min(shape.height_at(sb));
            let mut spans: Spans = vec![(0.0, f32::INFINITY)];
            for o in openings.iter().filter(|o| o.s0 <= sm && o.s1 >= sm) {
                let h1 = if o.h1 >= top_min - 1e-4 { f32::INFINITY } else { o.h1 };
                spans = subtract(&spans, (o.h0.max(0.0), h1));
            }
            spans
        })
        .collect();
    let pt = |s: f32, left: bool, h: f32| world(shape.side(s, left), h);
    let nrm = |s: f32, left: bool| {
        let n = shape.left_normal(s) * if left { 1.0 } else { -1.0 };
        Vec3::new(n.x, 0.0, n.y)
    };
    for k in 0..n {
        let (sa, sb) = (breaks[k], breaks[k + 1]);
        let (ta, tb) = (shape.height_at(sa), shape.height_at(sb));
        if solid[k].first().is_none_or(|&(a, _)| a > 1e-5) {
            // A door reaching the floor: a threshold across the wall's thickness, since room floors stop at the
            // wall sides and the gap would otherwise split the navmesh.
            let (mat, sc) = look.left;
            let q = [pt(sa, true, 0.0), pt(sb, true, 0.0), pt(sb, false, 0.0), pt(sa, false, 0.0)];
            sink.quad(mat, q, Vec3::Y, None, q.map(|p| uv(sc, p.x, p.z)));
        }
        for &(a, b) in &solid[k] {
            let (ba, bb) = if b.is_infinite() { (ta, tb) } else { (b, b) };
            for (left, (mat, sc)) in [(true, look.left), (false, look.right)] {
                let face = [pt(sa, left, a), pt(sb, left, a), pt(sb, left, bb), pt(sa, left, ba)];
                let ns = [nrm(sa, left), nrm(sb, left), nrm(sb, left), nrm(sa, left)];
                let facing = (ns[0] + ns[1]).normalize_or(ns[0]);
                let uvs = [uv(sc, sa, a), uv(sc, sb, a), uv(sc, sb, bb), uv(sc, sa, ba)];
                sink.quad(mat, face, facing, Some(ns), uvs);
            }
            // Top of the wall, or the sill under an opening.
            let (mat, sc) = if b.is_infinite() { look.top } else { look.left };
            let top = [pt(sa, true, ba), pt(sb, true, bb), pt(sb, false, bb), pt(sa, false, ba)];
            let tuv = |p: Vec3| uv(sc, p.x, p.z);
            sink.quad(mat, top, Vec3::Y, None, top.map(tuv));
            if a > 1e-5 {
                // Underside of a lintel.
                let bottom = [pt(sa, true, a), pt(sb, true, a), pt(sb, false, a), pt(sa, false, a)];
                sink.quad(look.left.0, bottom, Vec3::NEG_Y, None, bottom.map(|p| uv(look.left.1, p.x, p.z)));
            }
        }
    }
    // Jambs and end caps: at each break, faces where one side is solid and the other open.
    for k in 0..=n {
        let s = breaks[k];
        let top = shape.height_at(s);
        let before = if k == 0 { Vec::new() } else { resolve_top(&solid[k - 1], top) };
        let after = if k == n { Vec::new() } else { resolve_top(&solid[k], top) };
        let t = shape.tangent(s);
        let t3 = Vec3::new(t.x, 0.0, t.y);
        for (spans, facing) in [(minus(&before, &after), t3), (minus(&after, &before), -t3)] {
            for (a, b) in spans {
                let face = [pt(s, true, a), pt(s, false, a), pt(s, false, b), pt(s, true, b)];
                let (mat, sc) = look.left;
                let w = shape.thickness;
                sink.quad(mat, face, facing, None, [uv(sc, 0.0, a), uv(sc, w, a), uv(sc, w, b), uv(sc, 0.0, b)]);
            }
        }
    }
}

/// Signed area of a plan polygon (positive = counter-clockwise in x-right, y-up axes).
pub fn signed_area(poly: &[Vec2]) -> f32 {
    let n = poly.len();
    (0..n).map(|i| cross(poly[i], poly[(i + 1) % n])).sum::<f32>() * 0.5
}

/// Whether `p` is inside the polygon (even-odd rule).
pub fn point_in_polygon(p: Vec2, poly: &[Vec2]) -> bool {
    let mut inside = false;
    let n = poly.len();
    let mut j = n.wrapping_sub(1);
    for i in 0..n {
        let (a, b) = (poly[i], poly[j]);
        if (a.y > p.y) != (b.y > p.y) && p.x < (b.x - a.x) * (p.y - a.y) / (b.y - a.y) + a.x {
            inside = !inside;
        }
        j = i;
    }
    inside
}

/// Most points a room polygon may have (the importer refuses more, naming the room): ear clipping below is
/// O(n²) on typical polygons (each clip scans for the next ear, each ear test scans the ring), O(n³) in the
/// worst case; 8,000 points take ≈ 0.3 s, 20,000 ≈ 1 s (a circle or a star; release build).
pub const MAX_POLYGON_POINTS: usize = 20_000;

/// Ear-clipping triangulation of a simple polygon (either orientation); falls back to a fan when the polygon is
/// not simple. Returns index triples into `poly`, counter-clockwise in (x, y): n − 2 triangles for n distinct,
/// non-collinear points. Cost: see [`MAX_POLYGON_POINTS`].
pub fn triangulate(poly: &[Vec2]) -> Vec<[usize; 3]> {
    let mut idx: Vec<usize> = Vec::new();
    for (i, p) in poly.iter().enumerate() {
        if idx.last().is_none_or(|&l| (poly[l] - *p).length() > 1e-6) {
            idx.push(i);
        }
    }
    while idx.len() > 1 && (poly[idx[0]] - poly[*idx.last().unwrap()]).length() <= 1e-6 {
        idx.pop();
    }
    if idx.len() < 3 {
        return Vec::new();
    }
    let pts: Vec<Vec2> = idx.iter().map(|&i| poly[i]).collect();
    if signed_area(&pts) < 0.0 {
        idx.reverse();
    }
    let mut out = Vec::new();
    // Each pass clips an ear or drops a collinear point (the ring shrinks by one) or fans the rest and returns.
    while idx.len() > 3 {
        let m = idx.len();
        let mut clipped = false;
        for i in 0..m {
            let (ia, ib, ic) = (idx[(i + m - 1) % m], idx[i], idx[(i + 1) % m]);
            let (a, b, c) = (poly[ia], poly[ib], poly[ic]);
            let turn = cross(b - a, c - b);
            if turn <= 1e-9 {
                // Reflex or collinear: drop collinear points outright.
                if turn.abs() <= 1e-9 && cross(b - a, c - a).abs() <= 1e-9 {
                    idx.remove(i);
                    clipped = true;
                    break;
                }
                continue;
            }
            let inside = idx.iter().any(|&j| {
                if j == ia || j == ib || j == ic {
                    return false;
                }
                let p = poly[j];
                cross(b - a, p - a) >= -1e-9 && cross(c - b, p - b) >= -1e-9 && cross(a - c, p - c) >= -1e-9
            });
            if !inside {
                out.push([ia, ib, ic]);
                idx.remove(i);
                clipped = true;
                break;
            }
        }
        if !clipped {
            // Not simple: fan the rest.
            for k in 1..idx.len() - 1 {
                out.push([idx[0], idx[k], idx[k + 1]]);
            }
            return out;
        }
    }
    if idx.len() == 3 {
        out.push([idx[0], idx[1], idx[2]]);
    }
    out
}

/// A horizontal polygon at height `y`, facing up (floor) or down (ceiling). UVs are planar with `uv_scale`.
pub fn horizontal_polygon(sink: &mut MeshSink, material: usize, poly: &[Vec2], y: f32, up: bool, uv_scale: Option<[f32; 2]>) {
    let tris = triangulate(poly);
    if tris.is_empty() {
        return;
    }
    let m = sink.mesh(material);
    let base = m.positions.len() as u32;
    let n = if up { [0.0, 1.0, 0.0] } else { [0.0, -1.0, 0.0] };
    for p in poly {
        m.positions.push([p.x, y, p.y]);
        m.normals.push(n);
        m.uvs.push(match uv_scale {
            Some([w, h]) => [p.x / w, p.y / h],
            None => [0.0, 0.0],
        });
    }
    for t in tris {
        // Counter-clockwise in plan (x, y) is clockwise seen from above in world (x, z): (a, b, c) faces down.
        let [a, b, c] = t.map(|i| base + i as u32);
        if up {
            m.indices.extend([a, c, b]);
        } else {
            m.indices.extend([a, b, c]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tri_area(poly: &[Vec2], t: &[[usize; 3]]) -> f32 {
        t.iter().map(|[a, b, c]| 0.5 * cross(poly[*b] - poly[*a], poly[*c] - poly[*a])).sum()
    }

    #[test]
    fn triangulates_concave_polygons() {
        let l = [Vec2::new(0.0, 0.0), Vec2::new(2.0, 0.0), Vec2::new(2.0, 1.0), Vec2::new(1.0, 1.0), Vec2::new(1.0, 2.0), Vec2::new(0.0, 2.0)];
        let t = triangulate(&l);
        assert_eq!(t.len(), 4);
        assert!((tri_area(&l, &t) - 3.0).abs() < 1e-5);
        let mut rev = l;
        rev.reverse();
        let t = triangulate(&rev);
        assert!((tri_area(&rev, &t) - 3.0).abs() < 1e-5, "clockwise input comes out counter-clockwise");
        assert!(point_in_polygon(Vec2::new(0.5, 1.5), &l));
        assert!(!point_in_polygon(Vec2::new(1.5, 1.5), &l));
    }

    #[test]
    fn floor_faces_up_and_ceiling_down() {
        let sq = [Vec2::new(0.0, 0.0), Vec2::new(1.0, 0.0), Vec2::new(1.0, 1.0), Vec2::new(0.0, 1.0)];
        for up in [true, false] {
            let mut s = MeshSink::new(0);
            horizontal_polygon(&mut s, 0, &sq, 0.0, up, None);
            let m = &s.finish()[0];
            for t in m.indices.chunks_exact(3) {
                let p = |i: u32| Vec3::from(m.positions[i as usize]);
                let n = (p(t[1]) - p(t[0])).cross(p(t[2]) - p(t[0]));
                assert_eq!(n.y > 0.0, up);
            }
        }
    }

    fn wall(a: (f32, f32), b: (f32, f32), at_start: Option<usize>, at_end: Option<usize>) -> WallSpec {
        WallSpec {
            start: Vec2::new(a.0, a.1),
            end: Vec2::new(b.0, b.1),
            thickness: 0.2,
            height: 2.5,
            height_at_end: 2.5,
            arc_extent: None,
            wall_at_start: at_start,
            wall_at_end: at_end,
        }
    }

    #[test]
    fn joined_walls_meet_at_mitred_corners() {
        // An L: wall 0 along +x, wall 1 down the plan from its end.
        let walls = [wall((0.0, 0.0), (4.0, 0.0), None, Some(1)), wall((4.0, 0.0), (4.0, 3.0), Some(0), None)];
        let s = wall_shapes(&walls);
        // Wall 0's left side is y = -0.1 (left = (sin, -cos) = (0, -1)); it meets wall 1's left side x = 4.1.
        assert!((s[0].end_lr[0] - Vec2::new(4.1, -0.1)).length() < 1e-5, "{:?}", s[0].end_lr);
        assert!((s[1].start_lr[0] - Vec2::new(4.1, -0.1)).length() < 1e-5, "{:?}", s[1].start_lr);
        assert!((s[0].end_lr[1] - Vec2::new(3.9, 0.1)).length() < 1e-5);
    }

    #[test]
    fn openings_cut_holes_and_add_reveals() {
        let walls = [wall((0.0, 0.0), (4.0, 0.0), None, None)];
        let shapes = wall_shapes(&walls);
        let look = WallLook { left: (0, None), right: (1, None), top: (2, None) };
        let mut plain = MeshSink::new(0);
        build_wall(&shapes[0], &[], &look, &mut plain);
        let plain: usize = plain.finish().iter().map(|m| m.triangle_count()).sum();
        assert_eq!(plain, 10, "2 sides + top + 2 end caps, no bottom");
        let mut door = MeshSink::new(0);
        build_wall(&shapes[0], &[Opening { s0: 1.0, s1: 2.0, h0: 0.0, h1: 2.0 }], &look, &mut door);
        let meshes = door.finish();
        // Nothing may lie inside the hole (x in (1, 2), 0 < y < 2) but the threshold at the floor.
        let mut threshold = 0;
        for m in &meshes {
            for t in m.indices.chunks_exact(3) {
                let c = t.iter().map(|&i| Vec3::from(m.positions[i as usize])).sum::<Vec3>() / 3.0;
                if c.x > 1.001 && c.x < 1.999 && c.y.abs() < 1e-6 {
                    threshold += 1;
                    continue;
                }
                assert!(!(c.x > 1.001 && c.x < 1.999 && c.y < 1.999), "triangle centre {c} inside the door");
            }
        }
        assert_eq!(threshold, 2, "a threshold quad joins the floors on both sides");
        // Lintel underside faces down at 2 m.
        assert!(meshes.iter().any(|m| m.normals.iter().zip(&m.positions).any(|(n, p)| n[1] < -0.9 && (p[1] - 2.0).abs() < 1e-5)));
    }

    #[test]
    fn arc_walls_pass_through_both_ends() {
        let mut w = wall((0.0, 0.0), (4.0, 0.0), None, None);
        w.arc_extent = Some(0.7);
        let s = &wall_shapes(&[w])[0];
        assert!((s.centre_at(0.0) - Vec2::new(0.0, 0.0)).length() < 1e-4);
        assert!((s.centre_at(s.length) - Vec2::new(4.0, 0.0)).length() < 1e-4);
        assert!(s.length > 4.0);
        let (sp, off) = s.project(s.centre_at(1.3) + s.left_normal(1.3) * 0.05);
        assert!((sp - 1.3).abs() < 1e-3 && (off - 0.05).abs() < 1e-3, "{sp} {off}");
    }

    #[test]
    fn a_polygon_over_ten_thousand_points_is_triangulated_whole() {
        // Once cut off after 10,000 clips, silently dropping the rest of the floor.
        let n = 10_500;
        let circle: Vec<Vec2> = (0..n).map(|i| Vec2::from_angle(std::f32::consts::TAU * i as f32 / n as f32) * 3.0).collect();
        let t = triangulate(&circle);
        assert_eq!(t.len(), n - 2);
        let area: f32 = t.iter().map(|&[a, b, c]| 0.5 * cross(circle[b] - circle[a], circle[c] - circle[a])).sum();
        assert!((area - signed_area(&circle)).abs() < 1e-2, "{area}");
    }
}
