//! Furniture models: OBJ loading from the home's archive, normals, and placing a model as a piece.
//!
//! Placement follows Sweet Home 3D (`ModelManager.getPieceOfFurnitureNormalizedModelTransformation`): apply
//! `modelRotation`, centre the model's bounding box at the origin and scale it to the piece's width × height ×
//! depth, mirror X when `modelMirrored`, tilt by pitch/roll, rotate about +Y by −angle, and move the box centre to
//! (x, elevation + height/2, y).

use super::archive::{sibling, Archive};
use glam::{Mat3, Vec3};
use std::collections::HashMap;
use std::io::{BufReader, Cursor};

/// Name the default material library is requested under (answered from `OBJLoader.class`).
const DEFAULTS_MTL: &str = "__sweethome3d_default_materials__.mtl";

/// A material as a model's MTL (or Sweet Home 3D's default library) defines it.
#[derive(Clone, Debug)]
pub struct ObjMaterial {
    pub diffuse: [f32; 3],
    pub alpha: f32,
    /// Archive path of the diffuse texture.
    pub texture: Option<String>,
}

/// One OBJ group/material run, in model coordinates.
#[derive(Clone, Debug)]
pub struct ModelPart {
    pub group: String,
    pub positions: Vec<Vec3>,
    /// glTF-style UVs (v down), empty when the model has none.
    pub uvs: Vec<[f32; 2]>,
    pub indices: Vec<u32>,
    pub material: Option<String>,
}

#[derive(Clone, Debug)]
pub struct Model {
    pub parts: Vec<ModelPart>,
    pub materials: HashMap<String, ObjMaterial>,
}

/// Load an OBJ model named as the home names it. `default_mtl` is Sweet Home 3D's default material library
/// (empty when unavailable). Warnings (missing MTL files) are appended to `warnings`.
pub fn load_model(archive: &Archive, name: &str, default_mtl: &str, warnings: &mut Vec<String>) -> Result<Model, String> {
    let (bytes, from) = archive.read(name)?;
    let head = &bytes[..bytes.len().min(4)];
    if head.starts_with(b"PK") || head.starts_with(b"glTF") || head.starts_with(b"MM") {
        return Err(format!("{from}: only OBJ models are supported (this one is a zip, glTF or 3DS file)"));
    }
    let text = String::from_utf8_lossy(&bytes);
    let full = format!("mtllib {DEFAULTS_MTL}\n{text}");
    let missing = std::cell::RefCell::new(Vec::<String>::new());
    // Polygons are triangulated here (ear clipping in their plane): tobj's fans break concave faces such as the
    // Π-shaped front of a door frame, which would then close the doorway.
    let opts = tobj::LoadOptions { triangulate: false, single_index: true, ignore_points: true, ignore_lines: true };
    let loaded = crate::scene::quiet_panic::catch_quietly(|| {
        tobj::load_obj_buf(&mut BufReader::new(Cursor::new(full.as_bytes())), &opts, |p| {
            let p = p.to_string_lossy().to_string();
            let text = if p == DEFAULTS_MTL {
                default_mtl.to_string()
            } else {
                match archive.read(&sibling(name, &p)) {
                    Ok((b, _)) => String::from_utf8_lossy(&b).into_owned(),
                    Err(_) => {
                        missing.borrow_mut().push(p);
                        String::new()
                    }
                }
            };
            tobj::load_mtl_buf(&mut BufReader::new(Cursor::new(text.into_bytes())))
        })
    });
    let (models, mats) = match loaded {
        Ok(Ok(r)) => r,
        Ok(Err(e)) => return Err(format!("{from}: invalid OBJ: {e}")),
        Err(_) => return Err(format!("{from}: invalid OBJ (the decoder failed)")),
    };
    for m in missing.into_inner() {
        warnings.push(format!("{from}: material library '{m}' not found; its materials use defaults"));
    }
    let mats = mats.unwrap_or_default();
    let mut materials = HashMap::new();
    for m in &mats {
        let d = m.diffuse.unwrap_or([0.8, 0.8, 0.8]);
        materials.insert(
            m.name.clone(),
            ObjMaterial {
                diffuse: d.map(|c| c.clamp(0.0, 1.0)),
                alpha: m.dissolve.unwrap_or(1.0).clamp(0.0, 1.0),
                texture: m.diffuse_texture.as_ref().map(|t| sibling(name, t)),
            },
        );
    }
    let mut parts = Vec::new();
    for model in models {
        let mesh = model.mesh;
        if mesh.indices.len() < 3 {
            continue;
        }
        let n = mesh.positions.len() / 3;
        if let Some(bad) = mesh.indices.iter().find(|&&i| i as usize >= n) {
            return Err(format!("{from}: group '{}': index {bad} out of range ({n} vertices)", model.name));
        }
        let uvs = if mesh.texcoords.len() / 2 == n { mesh.texcoords.chunks_exact(2).map(|c| [c[0], 1.0 - c[1]]).collect() } else { Vec::new() };
        let positions: Vec<Vec3> = mesh.positions.chunks_exact(3).map(|c| Vec3::new(c[0], c[1], c[2])).collect();
        let indices = triangulate_faces(&positions, &mesh.indices, &mesh.face_arities);
        if indices.is_empty() {
            continue;
        }
        parts.push(ModelPart { group: model.name, positions, uvs, indices, material: mesh.material_id.and_then(|i| mats.get(i)).map(|m| m.name.clone()) });
    }
    if parts.is_empty() {
        return Err(format!("{from}: the model has no faces"));
    }
    Ok(Model { parts, materials })
}

/// Triangulate OBJ faces (`arities` empty = all triangles): each polygon is ear-clipped in the plane of its
/// Newell normal, keeping its winding.
pub fn triangulate_faces(positions: &[Vec3], indices: &[u32], arities: &[u32]) -> Vec<u32> {
    if arities.is_empty() {
        let mut v = indices.to_vec();
        v.truncate(v.len() / 3 * 3);
        return v;
    }
    let mut out = Vec::with_capacity(indices.len() * 2);
    let mut at = 0usize;
    for &n in arities {
        let n = n as usize;
        let Some(face) = indices.get(at..at + n) else { break };
        at += n;
        if n < 3 {
            continue;
        }
        if n == 3 {
            out.extend_from_slice(face);
            continue;
        }
        if n > super::geometry::MAX_POLYGON_POINTS {
            // Ear clipping is quadratic; a face this large is fanned (exact for convex faces).
            log::warn!("a model face with {n} vertices (over {}) is fanned, not ear-clipped", super::geometry::MAX_POLYGON_POINTS);
            out.extend((1..n - 1).flat_map(|k| [face[0], face[k], face[k + 1]]));
            continue;
        }
        let pts: Vec<Vec3> = face.iter().map(|&i| positions[i as usize]).collect();
        let mut normal = Vec3::ZERO;
        for k in 0..n {
            let (a, b) = (pts[k], pts[(k + 1) % n]);
            normal += Vec3::new((a.y - b.y) * (a.z + b.z), (a.z - b.z) * (a.x + b.x), (a.x - b.x) * (a.y + b.y));
        }
        let Some(nz) = normal.try_normalize() else {
            // Degenerate (all collinear): nothing to draw.
            continue;
        };
        let u = nz.any_orthonormal_vector();
        let v = nz.cross(u);
        let flat: Vec<glam::Vec2> = pts.iter().map(|p| glam::Vec2::new(p.dot(u), p.dot(v))).collect();
        for t in super::geometry::triangulate(&flat) {
            out.extend(t.map(|k| face[k]));
        }
    }
    out
}

/// A door or window sash (`<sash>`): hinge position as fractions of width and depth, opening angles (plan radians).
#[derive(Clone, Copy, Debug)]
pub struct Sash {
    pub x_axis: f32,
    pub y_axis: f32,
    pub start_angle: f32,
    pub end_angle: f32,
}

/// Where and how big a piece is (metres, radians).
#[derive(Clone, Debug)]
pub struct Placement {
    pub x: f32,
    pub y: f32,
    pub elevation: f32,
    pub angle: f32,
    pub pitch: f32,
    pub roll: f32,
    pub width: f32,
    pub depth: f32,
    pub height: f32,
    pub mirrored: bool,
    /// Row-major 3×3 `modelRotation`.
    pub model_rotation: Option<[f32; 9]>,
    /// Sashes to open (doors): parts named `sweethome3d_opening_on_hinge_N…` turn about sash N's hinge to its end
    /// angle; parts `…_on_rail_1…` slide over rail 2. Empty: the model is placed as modelled.
    pub open_sashes: Vec<Sash>,
    /// Leave the turning leaves out (a door whose open leaf would stand in another doorway: see
    /// [`super::leaves_blocking_doorways`]).
    pub without_leaves: bool,
}

/// A placed part: world-space triangles, ready for a mesh.
pub struct PlacedPart {
    pub positions: Vec<Vec3>,
    pub normals: Vec<Vec3>,
    pub uvs: Vec<[f32; 2]>,
    pub indices: Vec<u32>,
    pub material: Option<String>,
    /// A door leaf or window sash turned to its open position (a part that moved).
    pub leaf: bool,
}

/// `sweethome3d_opening_on_hinge_2_door` → ("hinge", 2).
fn opening_of(group: &str) -> Option<(&'static str, usize)> {
    for (prefix, kind) in [
        ("sweethome3d_opening_on_hinge_", "hinge"),
        ("sweethome3d_window_pane_on_hinge_", "hinge"),
        ("sweethome3d_opening_on_rail_", "rail"),
        ("sweethome3d_window_pane_on_rail_", "rail"),
    ] {
        if let Some(rest) = group.strip_prefix(prefix) {
            let digits: String = rest.chars().take_while(|c| c.is_ascii_digit()).collect();
            if let Ok(n) = digits.parse::<usize>() {
                return Some((kind, n));
            }
        }
    }
    None
}

/// Place `model` as the piece `p`. Returns the parts in world space (winding counter-clockwise outward as in the
/// model; flipped back when mirrored).
pub fn place(model: &Model, p: &Placement) -> Vec<PlacedPart> {
    let rot = p.model_rotation.map(|r| Mat3::from_cols_array(&r).transpose()).unwrap_or(Mat3::IDENTITY);
    let mut lo = Vec3::splat(f32::INFINITY);
    let mut hi = Vec3::splat(f32::NEG_INFINITY);
    for part in &model.parts {
        for &v in &part.positions {
            let r = rot * v;
            lo = lo.min(r);
            hi = hi.max(r);
        }
    }
    let centre = (lo + hi) * 0.5;
    let ext = hi - lo;
    let size = Vec3::new(p.width, p.height, p.depth);
    let scale = Vec3::new(
        if ext.x > 1e-9 { size.x / ext.x } else { 1.0 },
        if ext.y > 1e-9 { size.y / ext.y } else { 1.0 },
        if ext.z > 1e-9 { size.z / ext.z } else { 1.0 },
    );
    // Local (metres, centred) → world.
    let tilt = Mat3::from_rotation_x(p.pitch) * Mat3::from_rotation_z(p.roll);
    let mirror = Mat3::from_diagonal(Vec3::new(if p.mirrored { -1.0 } else { 1.0 }, 1.0, 1.0));
    let yaw = Mat3::from_rotation_y(-p.angle);
    let outer = yaw * tilt * mirror;
    // Height of the tilted box, for the vertical placement (Sweet Home 3D's heightInPlan).
    let h_in_plan = if p.pitch != 0.0 || p.roll != 0.0 {
        (tilt * Vec3::new(size.x, 0.0, 0.0)).y.abs() + (tilt * Vec3::new(0.0, size.y, 0.0)).y.abs() + (tilt * Vec3::new(0.0, 0.0, size.z)).y.abs()
    } else {
        size.y
    };
    let translate = Vec3::new(p.x, p.elevation + h_in_plan * 0.5, p.y);

    // Rail offsets: rail 1 slides onto rail 2 (x centres of their parts, in local metres).
    let local = |v: Vec3| (rot * v - centre) * scale;
    let mut rail_x: HashMap<usize, (f32, f32)> = HashMap::new();
    if !p.open_sashes.is_empty() {
        for part in &model.parts {
            if let Some(("rail", n)) = opening_of(&part.group) {
                let e = rail_x.entry(n).or_insert((f32::INFINITY, f32::NEG_INFINITY));
                for &v in &part.positions {
                    let x = local(v).x;
                    e.0 = e.0.min(x);
                    e.1 = e.1.max(x);
                }
            }
        }
    }
    // Sash angles follow Java2D's Arc2D in the plan (y down): angle θ points along (cos θ, −sin θ), which is a
    // rotation about +Y by θ in the world. A sash turns its parts from their modelled direction (closed for most
    // doors; `openDoor.obj` is modelled half open) to `endAngle`; the modelled direction is that of the part
    // point farthest from the hinge.
    let hinge_pivot = |s: &Sash| Vec3::new(-0.5 * size.x + s.x_axis * size.x, 0.0, -0.5 * size.z + s.y_axis * size.z);
    let mut hinge_turn: HashMap<usize, f32> = HashMap::new();
    if !p.open_sashes.is_empty() {
        let mut far: HashMap<usize, (f32, Vec3)> = HashMap::new();
        for part in &model.parts {
            if let Some(("hinge", n)) = opening_of(&part.group) {
                let Some(s) = p.open_sashes.get(n.wrapping_sub(1)) else { continue };
                let pivot = hinge_pivot(s);
                for &v in &part.positions {
                    let d = local(v) - pivot;
                    let r = d.x * d.x + d.z * d.z;
                    let e = far.entry(n).or_insert((-1.0, Vec3::X));
                    if r > e.0 {
                        *e = (r, d);
                    }
                }
            }
        }
        for (n, (_, d)) in far {
            let now = (-d.z).atan2(d.x);
            hinge_turn.insert(n, p.open_sashes[n - 1].end_angle - now);
        }
    }
    let rail_shift = match (rail_x.get(&1), rail_x.get(&2)) {
        (Some(a), Some(b)) => 0.5 * (b.0 + b.1) - 0.5 * (a.0 + a.1),
        _ => 0.0,
    };

    let flip = p.mirrored;
    let mut out = Vec::with_capacity(model.parts.len());
    for part in &model.parts {
        if p.without_leaves && matches!(opening_of(&part.group), Some(("hinge", _))) {
            continue;
        }
        // Opening motion of this part (local frame, before mirroring).
        let mut motion: Option<(Vec3, Mat3, Vec3)> = None; // (pivot, rotation, shift)
        if !p.open_sashes.is_empty() {
            match opening_of(&part.group) {
                Some(("hinge", n)) if hinge_turn.contains_key(&n) => {
                    let pivot = hinge_pivot(&p.open_sashes[n - 1]);
                    motion = Some((pivot, Mat3::from_rotation_y(hinge_turn[&n]), Vec3::ZERO));
                }
                Some(("rail", 1)) => motion = Some((Vec3::ZERO, Mat3::IDENTITY, Vec3::new(rail_shift, 0.0, 0.0))),
                _ => {}
            }
        }
        let positions: Vec<Vec3> = part
            .positions
            .iter()
            .map(|&v| {
                let mut l = local(v);
                if let Some((pivot, r, shift)) = motion {
                    l = r * (l - pivot) + pivot + shift;
                }
                // `+ 0.0` turns −0 into +0 so positions hash the same after a file round trip.
                (outer * l + translate) + Vec3::ZERO
            })
            .collect();
        let mut indices = part.indices.clone();
        if flip {
            for t in indices.chunks_exact_mut(3) {
                t.swap(1, 2);
            }
        }
        let (positions, normals, uvs, indices) = crease_normals(&positions, &part.uvs, &indices, 45f32.to_radians());
        out.push(PlacedPart { positions, normals, uvs, indices, material: part.material.clone(), leaf: motion.is_some() });
    }
    out
}

/// Normals for a model without any (all of Sweet Home 3D's catalog): faces whose normals differ by less than
/// `crease` share a smoothed vertex normal, others keep separate vertices (as Java 3D's NormalGenerator does).
pub fn crease_normals(positions: &[Vec3], uvs: &[[f32; 2]], indices: &[u32], crease: f32) -> (Vec<Vec3>, Vec<Vec3>, Vec<[f32; 2]>, Vec<u32>) {
    let ntri = indices.len() / 3;
    let face: Vec<Vec3> = (0..ntri)
        .map(|t| {
            let [a, b, c] = [0, 1, 2].map(|k| positions[indices[3 * t + k] as usize]);
            (b - a).cross(c - a)
        })
        .collect();
    // Faces around each vertex; welded by exact position so split OBJ vertices still smooth together.
    let mut key_of: HashMap<[u32; 3], u32> = HashMap::new();
    let pos_key: Vec<u32> = positions
        .iter()
        .map(|p| {
            let k = [p.x.to_bits(), p.y.to_bits(), p.z.to_bits()];
            let next = key_of.len() as u32;
            *key_of.entry(k).or_insert(next)
        })
        .collect();
    let mut around: Vec<Vec<u32>> = vec![Vec::new(); key_of.len()];
    for t in 0..ntri {
        for k in 0..3 {
            around[pos_key[indices[3 * t + k] as usize] as usize].push(t as u32);
        }
    }
    let cos_crease = crease.cos();
    let mut out_pos = Vec::new();
    let mut out_nrm = Vec::new();
    let mut out_uv = Vec::new();
    let mut out_idx = Vec::with_capacity(indices.len());
    let mut welded: HashMap<(u32, [u32; 3], [u32; 2]), u32> = HashMap::new();
    for t in 0..ntri {
        let fnorm = face[t].normalize_or_zero();
        for k in 0..3 {
            let vi = indices[3 * t + k] as usize;
            let mut n = Vec3::ZERO;
            for &o in &around[pos_key[vi] as usize] {
                let on = face[o as usize];
                if on.normalize_or_zero().dot(fnorm) >= cos_crease {
                    n += on;
                }
            }
            let n = n.normalize_or(if fnorm == Vec3::ZERO { Vec3::Y } else { fnorm });
            let uv = uvs.get(vi).copied().unwrap_or([0.0, 0.0]);
            let key = (vi as u32, [n.x.to_bits(), n.y.to_bits(), n.z.to_bits()], [uv[0].to_bits(), uv[1].to_bits()]);
            let next = out_pos.len() as u32;
            let id = *welded.entry(key).or_insert_with(|| {
                out_pos.push(positions[vi]);
                out_nrm.push(n);
                out_uv.push(uv);
                next
            });
            out_idx.push(id);
        }
    }
    (out_pos, out_nrm, out_uv, out_idx)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cube_model() -> Model {
        // A 2 × 4 × 6 box at an offset, as an OBJ would give it.
        let lo = Vec3::new(10.0, 0.0, -3.0);
        let hi = lo + Vec3::new(2.0, 4.0, 6.0);
        let m = crate::scene::shapes::box_mesh(lo, hi, 0, 0);
        Model {
            parts: vec![ModelPart {
                group: "body".into(),
                positions: m.positions.iter().map(|p| Vec3::from(*p)).collect(),
                uvs: Vec::new(),
                indices: m.indices.clone(),
                material: None,
            }],
            materials: HashMap::new(),
        }
    }

    fn placement() -> Placement {
        Placement {
            x: 1.0,
            y: 2.0,
            elevation: 0.4,
            angle: 0.0,
            pitch: 0.0,
            roll: 0.0,
            width: 0.5,
            depth: 0.3,
            height: 0.8,
            mirrored: false,
            model_rotation: None,
            open_sashes: Vec::new(),
            without_leaves: false,
        }
    }

    fn bounds(parts: &[PlacedPart]) -> (Vec3, Vec3) {
        let mut lo = Vec3::splat(f32::INFINITY);
        let mut hi = Vec3::splat(f32::NEG_INFINITY);
        for p in parts {
            for v in &p.positions {
                lo = lo.min(*v);
                hi = hi.max(*v);
            }
        }
        (lo, hi)
    }

    #[test]
    fn pieces_are_sized_placed_and_rotated() {
        let m = cube_model();
        let (lo, hi) = bounds(&place(&m, &placement()));
        assert!((lo - Vec3::new(0.75, 0.4, 1.85)).length() < 1e-5, "{lo}");
        assert!((hi - Vec3::new(1.25, 1.2, 2.15)).length() < 1e-5, "{hi}");
        // A quarter turn in the plan swaps width and depth.
        let mut p = placement();
        p.angle = std::f32::consts::FRAC_PI_2;
        let (lo, hi) = bounds(&place(&m, &p));
        assert!(((hi - lo) - Vec3::new(0.3, 0.8, 0.5)).length() < 1e-5, "{}", hi - lo);
        // Mirroring keeps the box but flips the winding back to outward.
        p.mirrored = true;
        for part in place(&m, &p) {
            let c = (part.positions.iter().copied().sum::<Vec3>()) / part.positions.len() as f32;
            for t in part.indices.chunks_exact(3) {
                let [a, b, cc] = [0, 1, 2].map(|k| part.positions[t[k] as usize]);
                let n = (b - a).cross(cc - a);
                assert!(n.dot((a + b + cc) / 3.0 - c) > 0.0, "faces point outward");
            }
        }
    }

    #[test]
    fn crease_normals_keep_box_edges_sharp() {
        let m = crate::scene::shapes::box_mesh(Vec3::ZERO, Vec3::ONE, 0, 0);
        // Weld the box's 24 vertices to 8 to mimic an OBJ without normals.
        let pos: Vec<Vec3> = m.positions.iter().map(|p| Vec3::from(*p)).collect();
        let (_, n, _, idx) = crease_normals(&pos, &[], &m.indices, 45f32.to_radians());
        assert_eq!(idx.len(), 36);
        for v in &n {
            assert!((v.abs().max_element() - 1.0).abs() < 1e-5, "axis-aligned normal {v}");
        }
    }

    #[test]
    fn concave_faces_are_ear_clipped() {
        // The Π-shaped front of a door frame, as door.obj has it: a fan from its first corner would cover the doorway.
        let p = [(-0.46, -1.02), (-0.41, -1.02), (-0.41, 1.02), (0.41, 1.02), (0.41, -1.02), (0.46, -1.02), (0.46, 1.06), (-0.46, 1.06)];
        let pos: Vec<Vec3> = p.iter().map(|&(x, y)| Vec3::new(x, y, 0.02)).collect();
        let idx: Vec<u32> = (0..8).collect();
        let tris = triangulate_faces(&pos, &idx, &[8]);
        let mut area = 0.0;
        for t in tris.chunks_exact(3) {
            let [a, b, c] = [0, 1, 2].map(|k| pos[t[k] as usize]);
            let n = (b - a).cross(c - a);
            assert!(n.z > 0.0, "winding kept");
            area += 0.5 * n.length();
            let centre = (a + b + c) / 3.0;
            assert!(!(centre.x.abs() < 0.4 && centre.y < 1.0), "no triangle inside the doorway: {centre}");
        }
        assert!((area - (0.92 * 2.08 - 0.82 * 2.04)).abs() < 1e-4, "{area}");
    }

    #[test]
    fn doors_open_to_their_sash_end_angle() {
        // A 1 m wide, 0.1 m deep door: frame posts at both ends, a leaf across the width hinged on the left.
        let part = |group: &str, lo: Vec3, hi: Vec3| {
            let m = crate::scene::shapes::box_mesh(lo, hi, 0, 0);
            ModelPart {
                group: group.into(),
                positions: m.positions.iter().map(|p| Vec3::from(*p)).collect(),
                uvs: Vec::new(),
                indices: m.indices,
                material: None,
            }
        };
        let model = Model {
            parts: vec![
                part("frame", Vec3::new(-0.5, 0.0, -0.05), Vec3::new(-0.45, 2.0, 0.05)),
                part("frame2", Vec3::new(0.45, 0.0, -0.05), Vec3::new(0.5, 2.0, 0.05)),
                part("sweethome3d_opening_on_hinge_1_door", Vec3::new(-0.45, 0.0, -0.02), Vec3::new(0.45, 2.0, 0.02)),
            ],
            materials: HashMap::new(),
        };
        let mut p = placement();
        (p.x, p.y, p.elevation, p.width, p.depth, p.height) = (0.0, 0.0, 0.0, 1.0, 0.1, 2.0);
        // Sweet Home 3D's door: sash angles 0 → −π/2, which Java2D's Arc2D draws towards +y in the plan (the front).
        p.open_sashes = vec![Sash { x_axis: 0.05, y_axis: 0.5, start_angle: 0.0, end_angle: -std::f32::consts::FRAC_PI_2 }];
        let parts = place(&model, &p);
        let (lo, hi) = bounds(&parts[2..]);
        assert!(hi.x < -0.35 && lo.x > -0.5, "the leaf turned about the left hinge: x {} .. {}", lo.x, hi.x);
        assert!(hi.z > 0.8 && lo.z > -0.1, "and stands towards the front (+z): z {} .. {}", lo.z, hi.z);
        // Frames stay.
        let (lo, _) = bounds(&parts[..1]);
        assert!((lo.x + 0.5).abs() < 1e-5);
    }

    #[test]
    fn opening_groups_are_recognised() {
        assert_eq!(opening_of("sweethome3d_opening_on_hinge_1_door"), Some(("hinge", 1)));
        assert_eq!(opening_of("sweethome3d_window_pane_on_hinge_2"), Some(("hinge", 2)));
        assert_eq!(opening_of("sweethome3d_opening_on_rail_1_edge1"), Some(("rail", 1)));
        assert_eq!(opening_of("frame"), None);
    }
}
