//! The levels of a home and the staircases between them.
//!
//! Sweet Home 3D stores each storey as a `<level>` (elevation, height, floor thickness, in cm); walls, rooms and
//! pieces name their level by id, and elements that name none belong to the first level. Every level is imported at
//! its elevation (or only the one [`super::ImportOptions::level`] chooses). A **staircase** is a piece with a
//! `staircaseCutOutShape` (an SVG path in the unit square of the piece's footprint): as in Sweet Home 3D's 3-D view,
//! it cuts a hole of that shape in every room floor and ceiling that lies strictly between its foot and its top, so
//! its flight leads through the ceiling below into the storey above.
//!
//! **The flight is walkable.** Sweet Home 3D's staircase models rise about 22 cm a step (12 steps to a 2.62 m
//! storey), more than habitat's default agent climbs (`agent_max_climb` 0.2 m). In HM3D, stairs are walkable
//! because habitat-sim's Recast bake (0.2 m voxels vertically) rounds the rises away. The importer instead adds
//! to each staircase a [`flight_surface`] that rises evenly across each tread to the next, in 2.5 cm steps, so the
//! navmesh, the collision body and the renderer all see the same walkable flight, and no step is higher than the
//! body climbs.

use super::furniture::Placement;
use super::geometry::{self, MeshSink};
use glam::Vec2;

/// One storey, in metres.
#[derive(Clone, Debug, PartialEq)]
pub struct Level {
    /// `id` attribute (`None` for a home without `<level>` elements).
    pub id: Option<String>,
    pub name: String,
    pub elevation_m: f32,
    /// Floor-to-ceiling height (the level's `height`, else the home's `wallHeight`).
    pub height_m: f32,
}

impl Level {
    pub fn ceiling_m(&self) -> f32 {
        self.elevation_m + self.height_m
    }
}

/// A staircase's cut-out: a convex plan polygon (counter-clockwise) and the heights its flight spans.
#[derive(Clone, Debug, PartialEq)]
pub struct Staircase {
    pub name: String,
    pub outline: Vec<Vec2>,
    pub bottom_m: f32,
    pub top_m: f32,
}

impl Staircase {
    /// Whether a floor or ceiling at height `y` lies within the flight (not at its foot).
    pub fn cuts(&self, y: f32) -> bool {
        y > self.bottom_m + 0.05 && y < self.top_m + 0.05
    }
}

/// Parse a `staircaseCutOutShape` path (SVG commands M, L, H, V, Z, absolute or relative) into its first closed
/// polygon, in the unit square. Curves are refused with a message naming the command.
pub fn parse_cut_out(path: &str) -> Result<Vec<Vec2>, String> {
    let mut tokens: Vec<String> = Vec::new();
    let mut num = String::new();
    let flush = |num: &mut String, tokens: &mut Vec<String>| {
        if !num.is_empty() {
            tokens.push(std::mem::take(num));
        }
    };
    for ch in path.chars() {
        if ch.is_ascii_alphabetic() && ch != 'e' && ch != 'E' {
            flush(&mut num, &mut tokens);
            tokens.push(ch.to_string());
        } else if ch == ',' || ch.is_whitespace() {
            flush(&mut num, &mut tokens);
        } else if ch == '-' && !num.is_empty() && !num.ends_with(['e', 'E']) {
            flush(&mut num, &mut tokens);
            num.push(ch);
        } else {
            num.push(ch);
        }
    }
    flush(&mut num, &mut tokens);
    let mut pts: Vec<Vec2> = Vec::new();
    let mut cur = Vec2::ZERO;
    let mut cmd = ' ';
    let mut i = 0;
    let take = |i: &mut usize| -> Result<f32, String> {
        let t = tokens.get(*i).ok_or_else(|| format!("path '{path}' ends inside a command"))?;
        *i += 1;
        t.parse::<f32>().ok().filter(|v| v.is_finite()).ok_or_else(|| format!("path '{path}': '{t}' is not a number"))
    };
    while i < tokens.len() {
        let t = tokens[i].clone();
        if t.chars().all(|c| c.is_ascii_alphabetic()) {
            cmd = t.chars().next().unwrap_or(' ');
            i += 1;
            if cmd == 'z' || cmd == 'Z' {
                break;
            }
            continue;
        }
        let rel = cmd.is_ascii_lowercase();
        let base = if rel { cur } else { Vec2::ZERO };
        cur = match cmd.to_ascii_uppercase() {
            'M' | 'L' => {
                let x = take(&mut i)?;
                let y = take(&mut i)?;
                base + Vec2::new(x, y)
            }
            'H' => Vec2::new(take(&mut i)? + if rel { cur.x } else { 0.0 }, cur.y),
            'V' => Vec2::new(cur.x, take(&mut i)? + if rel { cur.y } else { 0.0 }),
            c => return Err(format!("path '{path}': command '{c}' is not supported (only straight segments: M, L, H, V, Z)")),
        };
        pts.push(cur);
    }
    if pts.len() < 3 || geometry::signed_area(&pts).abs() < 1e-6 {
        return Err(format!("path '{path}' does not enclose an area"));
    }
    Ok(pts)
}

/// The cut-out in the plan: unit-square point (u, v) → the piece's footprint (u along its width, v along its
/// depth, mirrored with the model), turned by its angle about its centre, as [`super::furniture::place`] turns
/// the model. Returned as the convex hull, counter-clockwise (a concave cut-out is cut as its hull).
pub fn footprint(p: &Placement, unit: &[Vec2]) -> Vec<Vec2> {
    let (s, c) = p.angle.sin_cos();
    let pts: Vec<Vec2> = unit
        .iter()
        .map(|q| {
            let mut x = (q.x - 0.5) * p.width;
            let y = (q.y - 0.5) * p.depth;
            if p.mirrored {
                x = -x;
            }
            Vec2::new(p.x + x * c - y * s, p.y + x * s + y * c)
        })
        .collect();
    convex_hull(&pts)
}

fn cross(a: Vec2, b: Vec2) -> f32 {
    a.x * b.y - a.y * b.x
}

/// Convex hull (Andrew's monotone chain), counter-clockwise in (x, y).
pub fn convex_hull(pts: &[Vec2]) -> Vec<Vec2> {
    let mut p: Vec<Vec2> = pts.to_vec();
    p.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
    p.dedup_by(|a, b| (*a - *b).length() < 1e-7);
    if p.len() < 3 {
        return p;
    }
    let mut hull: Vec<Vec2> = Vec::new();
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &Vec2>> = if pass == 0 { Box::new(p.iter()) } else { Box::new(p.iter().rev()) };
        for &q in iter {
            while hull.len() >= start + 2 && cross(hull[hull.len() - 1] - hull[hull.len() - 2], q - hull[hull.len() - 2]) <= 0.0 {
                hull.pop();
            }
            hull.push(q);
        }
        hull.pop();
    }
    hull
}

/// The part of a convex polygon on the left of (or on) the directed line a → b (Sutherland–Hodgman step).
fn clip_left(poly: &[Vec2], a: Vec2, b: Vec2, keep_left: bool) -> Vec<Vec2> {
    let side = |p: Vec2| {
        let s = cross(b - a, p - a);
        if keep_left {
            s
        } else {
            -s
        }
    };
    let mut out = Vec::new();
    for i in 0..poly.len() {
        let (p, q) = (poly[i], poly[(i + 1) % poly.len()]);
        let (sp, sq) = (side(p), side(q));
        if sp >= 0.0 {
            out.push(p);
        }
        if (sp >= 0.0) != (sq >= 0.0) {
            out.push(p + (q - p) * (sp / (sp - sq)));
        }
    }
    // A vertex on the line is also where the polygon crosses it: drop the repeats.
    out.dedup_by(|a, b| (*a - *b).length() < 1e-6);
    while out.len() > 1 && (out[0] - out[out.len() - 1]).length() < 1e-6 {
        out.pop();
    }
    out
}

/// A convex polygon minus a convex hole (counter-clockwise): the convex pieces left, whose areas add up to the
/// polygon's area outside the hole.
pub fn subtract_convex(poly: &[Vec2], hole: &[Vec2]) -> Vec<Vec<Vec2>> {
    let mut out = Vec::new();
    let mut rest = poly.to_vec();
    for i in 0..hole.len() {
        let (a, b) = (hole[i], hole[(i + 1) % hole.len()]);
        let outside = clip_left(&rest, a, b, false);
        if outside.len() >= 3 && geometry::signed_area(&outside).abs() > 1e-8 {
            out.push(outside);
        }
        rest = clip_left(&rest, a, b, true);
        if rest.len() < 3 || geometry::signed_area(&rest).abs() <= 1e-8 {
            return out;
        }
    }
    out
}

/// A room floor (`up`) or ceiling at height `y` with the given convex holes cut out; without holes exactly
/// [`geometry::horizontal_polygon`].
pub fn horizontal_polygon_cut(sink: &mut MeshSink, material: usize, poly: &[Vec2], y: f32, up: bool, uv_scale: Option<[f32; 2]>, holes: &[&[Vec2]]) {
    let (lo, hi) = poly.iter().fold((Vec2::splat(f32::INFINITY), Vec2::splat(f32::NEG_INFINITY)), |(l, h), p| (l.min(*p), h.max(*p)));
    let overlapping: Vec<&[Vec2]> = holes
        .iter()
        .copied()
        .filter(|h| h.iter().any(|p| p.x > lo.x) && h.iter().any(|p| p.x < hi.x) && h.iter().any(|p| p.y > lo.y) && h.iter().any(|p| p.y < hi.y))
        .collect();
    if overlapping.is_empty() {
        geometry::horizontal_polygon(sink, material, poly, y, up, uv_scale);
        return;
    }
    let mut pieces: Vec<Vec<Vec2>> = geometry::triangulate(poly).into_iter().map(|t| t.iter().map(|&i| poly[i]).collect()).collect();
    for hole in overlapping {
        pieces = pieces.iter().flat_map(|p| subtract_convex(p, hole)).collect();
    }
    let m = sink.mesh(material);
    let n = if up { [0.0, 1.0, 0.0] } else { [0.0, -1.0, 0.0] };
    for piece in pieces {
        let base = m.positions.len() as u32;
        for p in &piece {
            m.positions.push([p.x, y, p.y]);
            m.normals.push(n);
            m.uvs.push(match uv_scale {
                Some([w, h]) => [p.x / w, p.y / h],
                None => [0.0, 0.0],
            });
        }
        // Pieces are counter-clockwise in plan (x, y), which faces down in world (x, z): see horizontal_polygon.
        for k in 1..piece.len() as u32 - 1 {
            let (a, b, c) = (base, base + k, base + k + 1);
            if cross(piece[k as usize] - piece[0], piece[k as usize + 1] - piece[0]).abs() < 1e-9 {
                continue;
            }
            if up {
                m.indices.extend([a, c, b]);
            } else {
                m.indices.extend([a, b, c]);
            }
        }
    }
}

/// In front of a flight's first tread the floor ramps up over this distance (metres).
const FOOT_RAMP_M: f32 = 0.5;
/// Grid spacing of a flight surface (metres).
const FLIGHT_GRID_M: f32 = 0.025;
/// A flight surface lies this far above the treads, so it is the top of every column it covers (a navmesh bake
/// merges a surface with the riser or tread just under it, and the topmost surface decides whether the column is
/// walkable).
pub const FLIGHT_LIFT_M: f32 = 0.02;
/// Tread faces: upward (normal y above this) …
const TREAD_NORMAL_Y: f32 = 0.95;
/// … grouped by height within this …
const TREAD_MERGE_M: f32 = 0.02;
/// … into treads of at least this area (m²); smaller upward faces (rail and baluster tops) are not treads.
const TREAD_MIN_AREA_M2: f32 = 0.03;

/// The walkable surface of a staircase's flight, as world triangles (counter-clockwise seen from above), from its
/// placed geometry (`tris`), its cut-out footprint and the height of its foot.
///
/// Treads are the model's upward faces, grouped by height into steps; patches smaller than [`TREAD_MIN_AREA_M2`]
/// (rail and baluster tops) are left out. Over step k (the highest tread right under a point, else the nearest
/// one) the surface rises from `h_k` at the previous step to `h_{k+1}` at the next, in proportion to the point's
/// distances to them: a continuous flight whose slope is each step's rise over its going there (43.7° on Sweet
/// Home 3D's straight flights; steeper at the narrow end of winders, which stays too steep to walk, as on real
/// winders). The first rise is spread over a ramp [`FOOT_RAMP_M`] long in front of the flight and the first tread
/// together (from the floor to the second step), because a flight often starts with a winder that is too narrow
/// to climb on its own. The surface is flat [`FLIGHT_GRID_M`] squares, [`FLIGHT_LIFT_M`] above that height: a
/// runner laid over the stairs in 2.5 cm steps, which a navmesh bake (habitat's Recast or the voxel heightfield)
/// and the collision body all climb.
pub fn flight_surface(tris: &[[glam::Vec3; 3]], footprint: &[Vec2], bottom_m: f32) -> Vec<[glam::Vec3; 3]> {
    use glam::Vec3;
    // Treads: upward faces, grouped by height.
    let mut up: Vec<(f32, [Vec2; 3])> = Vec::new();
    for t in tris {
        let n = (t[1] - t[0]).cross(t[2] - t[0]);
        let a = 0.5 * n.length();
        if a < 1e-9 || n.y / (2.0 * a) < TREAD_NORMAL_Y {
            continue;
        }
        let y = t.iter().map(|v| v.y).fold(f32::NEG_INFINITY, f32::max);
        if y < bottom_m + 0.05 {
            continue;
        }
        up.push((y, t.map(|v| Vec2::new(v.x, v.z))));
    }
    up.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut levels: Vec<(f32, Vec<[Vec2; 3]>)> = Vec::new();
    for (y, t) in up {
        match levels.last_mut() {
            Some((h, ts)) if y - *h <= TREAD_MERGE_M => {
                *h = y;
                ts.push(t);
            }
            _ => levels.push((y, vec![t])),
        }
    }
    // A step is the connected patches of a height level of at least TREAD_MIN_AREA_M2.
    let steps: Vec<(f32, Vec<[Vec2; 3]>)> = levels
        .into_iter()
        .map(|(y, ts)| (y, patches(ts).into_iter().filter(|(_, a)| *a >= TREAD_MIN_AREA_M2).flat_map(|(p, _)| p).collect::<Vec<_>>()))
        .filter(|(_, ts)| !ts.is_empty())
        .collect();
    if steps.is_empty() || footprint.len() < 3 {
        return Vec::new();
    }
    let g = FLIGHT_GRID_M;
    let margin = FOOT_RAMP_M;
    let (mut lo, mut hi) = (Vec2::splat(f32::INFINITY), Vec2::splat(f32::NEG_INFINITY));
    for p in footprint {
        lo = lo.min(*p - margin);
        hi = hi.max(*p + margin);
    }
    let (nx, nz) = (((hi.x - lo.x) / g).ceil() as usize, ((hi.y - lo.y) / g).ceil() as usize);
    let dist_fp = |p: Vec2| (0..footprint.len()).map(|i| segment_distance(p, footprint[i], footprint[(i + 1) % footprint.len()])).fold(f32::INFINITY, f32::min);
    let mut out = Vec::new();
    for k in 0..nz {
        for i in 0..nx {
            // The cell's centre.
            let p = Vec2::new(lo.x + (i as f32 + 0.5) * g, lo.y + (k as f32 + 0.5) * g);
            let inside = geometry::point_in_polygon(p, footprint);
            if !inside && dist_fp(p) > margin {
                continue;
            }
            let d: Vec<f32> = steps.iter().map(|(_, ts)| ts.iter().map(|t| triangle_distance(p, t)).fold(f32::INFINITY, f32::min)).collect();
            let nearest = (0..steps.len()).min_by(|&a, &b| d[a].total_cmp(&d[b])).unwrap_or(0);
            // Step k's surface runs from h_k at the previous step (the footprint's edge, for the first) to h_{k+1}
            // at the next one, in proportion to the distances to them.
            // The first step's surface runs from the floor, FOOT_RAMP_M out from the footprint, to the second step's
            // height at the second step (the first rise is spread over the ramp and the first tread together).
            let (top0, d_top0) = match steps.get(1) {
                Some((y1, _)) => (*y1, d[1]),
                None => (steps[0].0, d[0]),
            };
            let foot = |from_edge: f32| {
                let (a, b) = (from_edge, d_top0);
                if a + b > 1e-6 {
                    bottom_m + (top0 - bottom_m) * a / (a + b)
                } else {
                    top0
                }
            };
            // Step k's surface runs from h_k at the previous step to h_{k+1} at the next one, in proportion to the
            // distances to them.
            let across = |k: usize| {
                if k == 0 {
                    return foot(dist_fp(p) + margin).max(steps[0].0);
                }
                match steps.get(k + 1) {
                    Some((next, _)) => {
                        let (a, b) = (d[k - 1], d[k + 1]);
                        if a + b > 1e-6 {
                            steps[k].0 + (next - steps[k].0) * a / (a + b)
                        } else {
                            steps[k].0
                        }
                    }
                    None => steps[k].0,
                }
            };
            let on = (0..steps.len()).rev().find(|&j| d[j] <= 1e-6);
            let y = match on {
                Some(k) => across(k),
                None if inside && d[nearest] <= g => across(nearest),
                // In front of the first tread (beside it or the second), the floor ramps up to it.
                None if !inside && nearest <= 1 => {
                    let v = foot(margin - dist_fp(p));
                    if v <= bottom_m {
                        continue;
                    }
                    v
                }
                None => continue,
            } + FLIGHT_LIFT_M;
            // Corners from the grid indices, so neighbouring squares share their edges exactly.
            let (x0, z0, x1, z1) = (lo.x + i as f32 * g, lo.y + k as f32 * g, lo.x + (i + 1) as f32 * g, lo.y + (k + 1) as f32 * g);
            let v = [Vec3::new(x0, y, z0), Vec3::new(x1, y, z0), Vec3::new(x1, y, z1), Vec3::new(x0, y, z1)];
            // v0 (x0, z0), v1 (x1, z0), v2 (x1, z1), v3 (x0, z1): (v0, v3, v2) and (v0, v2, v1) face +y.
            out.push([v[0], v[3], v[2]]);
            out.push([v[0], v[2], v[1]]);
        }
    }
    out
}

/// Connected patches of triangles (sharing a corner within 1 mm), with their areas.
fn patches(tris: Vec<[Vec2; 3]>) -> Vec<(Vec<[Vec2; 3]>, f32)> {
    let n = tris.len();
    let mut parent: Vec<usize> = (0..n).collect();
    fn find(parent: &mut [usize], mut i: usize) -> usize {
        while parent[i] != i {
            parent[i] = parent[parent[i]];
            i = parent[i];
        }
        i
    }
    let mut by_corner: std::collections::HashMap<(i64, i64), usize> = std::collections::HashMap::new();
    for (i, t) in tris.iter().enumerate() {
        for v in t {
            let key = ((v.x * 1000.0).round() as i64, (v.y * 1000.0).round() as i64);
            match by_corner.get(&key) {
                Some(&j) => {
                    let (a, b) = (find(&mut parent, i), find(&mut parent, j));
                    parent[a] = b;
                }
                None => {
                    by_corner.insert(key, i);
                }
            }
        }
    }
    let mut groups: std::collections::BTreeMap<usize, (Vec<[Vec2; 3]>, f32)> = Default::default();
    for (i, t) in tris.into_iter().enumerate() {
        let r = find(&mut parent, i);
        let g = groups.entry(r).or_default();
        g.1 += 0.5 * cross(t[1] - t[0], t[2] - t[0]).abs();
        g.0.push(t);
    }
    groups.into_values().collect()
}

fn segment_distance(p: Vec2, a: Vec2, b: Vec2) -> f32 {
    let ab = b - a;
    let t = if ab.length_squared() > 0.0 { ((p - a).dot(ab) / ab.length_squared()).clamp(0.0, 1.0) } else { 0.0 };
    p.distance(a + ab * t)
}

/// Plan distance from `p` to a triangle (0 inside).
fn triangle_distance(p: Vec2, t: &[Vec2; 3]) -> f32 {
    let s = [cross(t[1] - t[0], p - t[0]), cross(t[2] - t[1], p - t[1]), cross(t[0] - t[2], p - t[2])];
    if s.iter().all(|&v| v >= 0.0) || s.iter().all(|&v| v <= 0.0) {
        return 0.0;
    }
    (0..3).map(|i| segment_distance(p, t[i], t[(i + 1) % 3])).fold(f32::INFINITY, f32::min)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn area(polys: &[Vec<Vec2>]) -> f32 {
        polys.iter().map(|p| geometry::signed_area(p).abs()).sum()
    }

    #[test]
    fn parses_sweet_home_3d_cut_out_paths() {
        let unit = parse_cut_out("M0,0 v1 h1 v-1 z").unwrap();
        assert_eq!(unit, vec![Vec2::new(0.0, 0.0), Vec2::new(0.0, 1.0), Vec2::new(1.0, 1.0), Vec2::new(1.0, 0.0)]);
        let abs = parse_cut_out("M 0 0 L 0.5 0 L 0.5 1 L 0 1 Z").unwrap();
        assert!((geometry::signed_area(&abs).abs() - 0.5).abs() < 1e-6);
        assert!(parse_cut_out("M0,0 C 1 1 2 2 3 3 z").unwrap_err().contains("'C' is not supported"));
        assert!(parse_cut_out("M0,0 h1 z").unwrap_err().contains("does not enclose"));
        assert!(parse_cut_out("M0,x").unwrap_err().contains("not a number"));
    }

    #[test]
    fn a_hole_removes_exactly_its_overlap() {
        let square = vec![Vec2::new(0.0, 0.0), Vec2::new(4.0, 0.0), Vec2::new(4.0, 4.0), Vec2::new(0.0, 4.0)];
        let hole = convex_hull(&[Vec2::new(1.0, 1.0), Vec2::new(2.0, 1.0), Vec2::new(2.0, 3.0), Vec2::new(1.0, 3.0)]);
        let left = subtract_convex(&square, &hole);
        assert!((area(&left) - 14.0).abs() < 1e-4, "{}", area(&left));
        for p in &left {
            let c = p.iter().copied().sum::<Vec2>() / p.len() as f32;
            assert!(!(c.x > 1.0 && c.x < 2.0 && c.y > 1.0 && c.y < 3.0), "a piece lies in the hole: {p:?}");
        }
        // A hole straddling the edge removes only the part inside the polygon; a disjoint one removes nothing.
        let edge = convex_hull(&[Vec2::new(3.0, 1.0), Vec2::new(5.0, 1.0), Vec2::new(5.0, 2.0), Vec2::new(3.0, 2.0)]);
        assert!((area(&subtract_convex(&square, &edge)) - 15.0).abs() < 1e-4);
        let far = convex_hull(&[Vec2::new(10.0, 10.0), Vec2::new(11.0, 10.0), Vec2::new(11.0, 11.0)]);
        assert!((area(&subtract_convex(&square, &far)) - 16.0).abs() < 1e-4);
    }

    #[test]
    fn a_cut_floor_keeps_its_area_outside_the_stairs() {
        let room = vec![Vec2::new(0.0, 0.0), Vec2::new(3.0, 0.0), Vec2::new(3.0, 2.0), Vec2::new(1.0, 2.0), Vec2::new(1.0, 3.0), Vec2::new(0.0, 3.0)];
        let p = Placement {
            x: 2.0,
            y: 1.0,
            elevation: 0.0,
            angle: std::f32::consts::FRAC_PI_2,
            pitch: 0.0,
            roll: 0.0,
            width: 1.0,
            depth: 0.5,
            height: 3.0,
            mirrored: true,
            model_rotation: None,
            open_sashes: Vec::new(),
            without_leaves: false,
        };
        let hole = footprint(&p, &parse_cut_out("M0,0 v1 h1 v-1 z").unwrap());
        // Turned a quarter: 0.5 m along x, 1 m along the plan's y.
        let (lo, hi) = hole.iter().fold((Vec2::splat(9.0), Vec2::splat(-9.0)), |(l, h), q| (l.min(*q), h.max(*q)));
        assert!((lo - Vec2::new(1.75, 0.5)).length() < 1e-5 && (hi - Vec2::new(2.25, 1.5)).length() < 1e-5, "{lo} {hi}");
        let mut sink = MeshSink::new(0);
        horizontal_polygon_cut(&mut sink, 0, &room, 1.0, true, None, &[&hole]);
        let meshes = sink.finish();
        let mut a = 0.0;
        for m in &meshes {
            for t in m.indices.chunks_exact(3) {
                let [p, q, r] = [0, 1, 2].map(|k| glam::Vec3::from(m.positions[t[k] as usize]));
                let n = (q - p).cross(r - p);
                assert!(n.y > 0.0, "a floor piece faces down: {p} {q} {r}");
                a += 0.5 * n.length();
            }
        }
        assert!((a - (7.0 - 0.5)).abs() < 1e-4, "{a}");
    }

    /// A straight flight of 12 steps, 22 cm rise and 23 cm going (Sweet Home 3D's staircase): the flight surface
    /// climbs it with no step above habitat's 20 cm climb and no slope above 45°.
    #[test]
    fn a_flight_surface_makes_steep_steps_climbable() {
        use glam::Vec3;
        let (rise, going, n) = (0.22f32, 0.23f32, 12);
        let mut tris = Vec::new();
        for k in 1..=n {
            let (z0, z1, y) = (-(k as f32) * going, -(k as f32 - 1.0) * going, k as f32 * rise);
            let (a, b, c, d) = (Vec3::new(0.0, y, z0), Vec3::new(0.9, y, z0), Vec3::new(0.9, y, z1), Vec3::new(0.0, y, z1));
            tris.push([a, d, c]);
            tris.push([a, c, b]);
            // The riser, facing +z (not a tread).
            tris.push([Vec3::new(0.0, y - rise, z1), Vec3::new(0.9, y - rise, z1), Vec3::new(0.9, y, z1)]);
        }
        // A baluster top: upward but tiny, not a tread, even at the height of one (at the top tread's height, far
        // from it: it would pull the surface up over the lower steps).
        tris.push([Vec3::new(0.0, 3.0, -1.0), Vec3::new(0.02, 3.0, -1.0), Vec3::new(0.02, 3.0, -0.98)]);
        let top = n as f32 * rise;
        tris.push([Vec3::new(0.0, top, -0.3), Vec3::new(0.02, top, -0.3), Vec3::new(0.02, top, -0.28)]);
        let footprint = convex_hull(&[Vec2::new(0.0, 0.0), Vec2::new(0.9, 0.0), Vec2::new(0.9, -(n as f32) * going), Vec2::new(0.0, -(n as f32) * going)]);
        let surface = flight_surface(&tris, &footprint, 0.0);
        assert!(!surface.is_empty());
        for t in &surface {
            let nrm = (t[1] - t[0]).cross(t[2] - t[0]).normalize();
            assert!(nrm.y >= 45f32.to_radians().cos() - 1e-4, "slope {:.1}° at {t:?}", nrm.y.acos().to_degrees());
            assert!(t.iter().all(|v| v.y <= n as f32 * rise + FLIGHT_LIFT_M + 1e-4), "above the top tread: {t:?}");
        }
        // Walk the centre line from 0.2 m before the foot to the top: the highest surface (floor, treads, flight)
        // never jumps more than 20 cm between points 1 cm apart.
        let mut all = tris.clone();
        all.extend(surface.iter().copied());
        let height_at = |z: f32| {
            let p = Vec2::new(0.45, z);
            let mut best = 0.0f32;
            for t in &all {
                let q = t.map(|v| Vec2::new(v.x, v.z));
                if triangle_distance(p, &q) == 0.0 {
                    // Height of the triangle's plane at p.
                    let nrm = (t[1] - t[0]).cross(t[2] - t[0]);
                    if nrm.y.abs() > 1e-6 && t.iter().map(|v| v.y).fold(f32::NEG_INFINITY, f32::max) < 2.9 {
                        best = best.max(t[0].y - (nrm.x * (p.x - t[0].x) + nrm.z * (p.y - t[0].z)) / nrm.y);
                    }
                }
            }
            best
        };
        let mut prev = height_at(0.2);
        let mut z = 0.2;
        while z > -(n as f32) * going + 0.01 {
            z -= 0.01;
            let h = height_at(z);
            assert!((h - prev).abs() <= 0.2, "a {:.2} m step at z = {z:.2}", h - prev);
            prev = h;
        }
        assert!((prev - n as f32 * rise).abs() < 0.02, "the walk ends at {prev}");
    }
}
