//! Writing scenes: binary glTF (GLB, [`write_glb`]) or Wavefront OBJ + MTL ([`write_obj`]), each with mcnav's
//! `NAME.semantic.json` beside it.

use crate::scene::{Scene, SceneError, NO_INSTANCE};
use std::fmt::Write as _;
use std::path::Path;

/// Write `path` (`.obj`), its `.mtl` and `NAME.semantic.json`. Each mesh becomes an object named
/// `instance_<id>` (or `mesh_<n>` for unannotated geometry) so the loader restores the instance ids.
/// Textures are not exported (base colours only).
pub fn write_obj(scene: &Scene, path: &Path) -> Result<(), SceneError> {
    let stem = crate::scene::scene_name(path);
    let mtl_name = format!("{stem}.mtl");
    let mut obj = String::new();
    let mut mtl = String::new();
    let _ = writeln!(obj, "# mcnav scene '{}'\nmtllib {mtl_name}", scene.name);
    for (i, m) in scene.materials.iter().enumerate() {
        let c = m.base_color;
        let _ = writeln!(mtl, "newmtl m{i}\nKd {} {} {}\nd {}\n", c[0], c[1], c[2], c[3]);
    }
    let mut base = 1usize;
    for (k, m) in scene.meshes.iter().enumerate() {
        let id = m.instance_ids.first().copied().unwrap_or(NO_INSTANCE);
        if id != NO_INSTANCE {
            let _ = writeln!(obj, "o instance_{id}_{k}");
        } else {
            let _ = writeln!(obj, "o mesh_{k}");
        }
        let _ = writeln!(obj, "usemtl m{}", m.material);
        for p in &m.positions {
            let _ = writeln!(obj, "v {} {} {}", p[0], p[1], p[2]);
        }
        for n in &m.normals {
            let _ = writeln!(obj, "vn {} {} {}", n[0], n[1], n[2]);
        }
        for t in m.indices.chunks_exact(3) {
            let (a, b, c) = (t[0] as usize + base, t[1] as usize + base, t[2] as usize + base);
            let _ = writeln!(obj, "f {a}//{a} {b}//{b} {c}//{c}");
        }
        base += m.positions.len();
    }
    let io = |p: &Path, e: std::io::Error| SceneError::new(p, format!("cannot write: {e}"));
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(|e| io(dir, e))?;
    }
    std::fs::write(path, obj).map_err(|e| io(path, e))?;
    let mtl_path = path.with_file_name(mtl_name);
    std::fs::write(&mtl_path, mtl).map_err(|e| io(&mtl_path, e))?;
    let json_path = path.with_file_name(format!("{stem}.semantic.json"));
    let json = serde_json::to_string_pretty(&scene.semantics).map_err(|e| SceneError::new(&json_path, e.to_string()))?;
    std::fs::write(&json_path, json).map_err(|e| io(&json_path, e))
}

/// Write `path` (`.glb`, binary glTF 2.0) and `NAME.semantic.json` beside it.
///
/// Layout: consecutive meshes with the same instance id become one node named `instance_<id>` (or
/// `structure_<n>` for id 0), each mesh one primitive (POSITION, NORMAL, TEXCOORD_0 unless all zero, COLOR_0 as
/// normalised RGBA8 unless all white, u32 indices). Vertices are written in world space with identity node
/// transforms; materials carry `baseColorFactor` exactly as [`Material::base_color`](crate::scene::Material) holds it
/// (the project's sRGB-encoded convention, which the loader reads back unchanged), textures are embedded PNGs.
/// Loading the file with [`crate::scene::load`] gives the same meshes in the same order (so the same
/// [`Scene::geometry_hash`]), materials (plus the loader's trailing default), textures and semantics.
/// A mesh whose vertices carry several instance ids is split into one primitive per id.
pub fn write_glb(scene: &Scene, path: &Path) -> Result<(), SceneError> {
    let bytes = glb_bytes(scene).map_err(|e| SceneError::new(path, e))?;
    let io = |p: &Path, e: std::io::Error| SceneError::new(p, format!("cannot write: {e}"));
    if let Some(dir) = path.parent() {
        if !dir.as_os_str().is_empty() {
            std::fs::create_dir_all(dir).map_err(|e| io(dir, e))?;
        }
    }
    let stem = crate::scene::scene_name(path);
    let json_path = path.with_file_name(format!("{stem}.semantic.json"));
    let json = serde_json::to_string_pretty(&scene.semantics).map_err(|e| SceneError::new(&json_path, e.to_string()))?;
    write_atomically(path, &bytes).map_err(|e| io(path, e))?;
    write_atomically(&json_path, json.as_bytes()).map_err(|e| io(&json_path, e))
}

/// Write through a temporary file in the same folder, so a failed write leaves no partial file.
pub(crate) fn write_atomically(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let tmp = path.with_extension(format!("{}.tmp", path.extension().and_then(|e| e.to_str()).unwrap_or("")));
    std::fs::write(&tmp, bytes)?;
    std::fs::rename(&tmp, path).inspect_err(|_| {
        let _ = std::fs::remove_file(&tmp);
    })
}

/// Split a mesh with mixed per-vertex instance ids into one mesh per id (triangles go by their first vertex).
fn split_by_instance(m: &crate::scene::Mesh) -> Vec<std::borrow::Cow<'_, crate::scene::Mesh>> {
    use std::borrow::Cow;
    let first = m.instance_ids.first().copied().unwrap_or(NO_INSTANCE);
    if m.instance_ids.iter().all(|&i| i == first) {
        return vec![Cow::Borrowed(m)];
    }
    let mut ids: Vec<u32> = Vec::new();
    for t in m.indices.chunks_exact(3) {
        let id = m.instance_ids[t[0] as usize];
        if !ids.contains(&id) {
            ids.push(id);
        }
    }
    ids.into_iter()
        .map(|id| {
            let mut out = crate::scene::Mesh { material: m.material, ..Default::default() };
            let mut remap = std::collections::HashMap::new();
            for t in m.indices.chunks_exact(3).filter(|t| m.instance_ids[t[0] as usize] == id) {
                for &v in t {
                    let n = *remap.entry(v).or_insert_with(|| {
                        let v = v as usize;
                        out.positions.push(m.positions[v]);
                        out.normals.push(m.normals[v]);
                        out.uvs.push(m.uvs[v]);
                        out.colors.push(m.colors[v]);
                        out.instance_ids.push(id);
                        out.positions.len() as u32 - 1
                    });
                    out.indices.push(n);
                }
            }
            Cow::Owned(out)
        })
        .collect()
}

fn glb_bytes(scene: &Scene) -> Result<Vec<u8>, String> {
    use serde_json::{json, Value};
    let mut bin: Vec<u8> = Vec::new();
    let mut views: Vec<Value> = Vec::new();
    let mut accessors: Vec<Value> = Vec::new();
    let mut push_view = |bin: &mut Vec<u8>, data: &[u8], target: Option<u32>| -> usize {
        while !bin.len().is_multiple_of(4) {
            bin.push(0);
        }
        let mut v = json!({ "buffer": 0, "byteOffset": bin.len(), "byteLength": data.len() });
        if let Some(t) = target {
            v["target"] = json!(t);
        }
        bin.extend_from_slice(data);
        views.push(v);
        views.len() - 1
    };
    let f32_bytes = |v: &[f32]| v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>();

    // Images and textures (one texture per image, one shared sampler: linear, mipmapped, repeat).
    let mut images = Vec::new();
    for (i, t) in scene.textures.iter().enumerate() {
        let img = image::RgbaImage::from_raw(t.width, t.height, t.rgba.clone()).ok_or_else(|| format!("texture {i}: size does not match its pixels"))?;
        let mut png = Vec::new();
        img.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png).map_err(|e| format!("texture {i}: PNG encoding failed: {e}"))?;
        let view = push_view(&mut bin, &png, None);
        images.push(json!({ "bufferView": view, "mimeType": "image/png" }));
    }
    let textures: Vec<Value> = (0..scene.textures.len()).map(|i| json!({ "source": i, "sampler": 0 })).collect();
    let materials: Vec<Value> = scene
        .materials
        .iter()
        .map(|m| {
            let mut pbr = json!({ "baseColorFactor": m.base_color, "metallicFactor": 0.0, "roughnessFactor": 1.0 });
            if let Some(t) = m.base_color_texture.filter(|&t| t < scene.textures.len()) {
                pbr["baseColorTexture"] = json!({ "index": t });
            }
            json!({ "name": m.name, "pbrMetallicRoughness": pbr, "doubleSided": m.double_sided })
        })
        .collect();

    // Nodes: runs of meshes with one instance id.
    let mut nodes: Vec<Value> = Vec::new();
    let mut meshes: Vec<Value> = Vec::new();
    let mut structure = 0usize;
    let mut current: Option<(u32, Vec<Value>)> = None;
    let flush = |cur: Option<(u32, Vec<Value>)>, nodes: &mut Vec<Value>, meshes: &mut Vec<Value>, structure: &mut usize| {
        if let Some((id, prims)) = cur {
            let name = if id == NO_INSTANCE {
                *structure += 1;
                format!("structure_{}", *structure - 1)
            } else {
                format!("instance_{id}")
            };
            meshes.push(json!({ "name": name, "primitives": prims }));
            nodes.push(json!({ "name": name, "mesh": meshes.len() - 1 }));
        }
    };
    for m in &scene.meshes {
        let n = m.positions.len();
        if m.indices.len() < 3 || n == 0 {
            continue;
        }
        if m.normals.len() != n || m.uvs.len() != n || m.colors.len() != n || m.instance_ids.len() != n {
            return Err("a mesh's vertex arrays differ in length (call Mesh::complete)".into());
        }
        if let Some(bad) = m.indices.iter().find(|&&i| i as usize >= n) {
            return Err(format!("index {bad} out of range ({n} vertices)"));
        }
        if m.material >= scene.materials.len() {
            return Err(format!("material {} out of range ({} materials)", m.material, scene.materials.len()));
        }
        for part in split_by_instance(m) {
            let m = part.as_ref();
            let id = m.instance_ids[0];
            let n = m.positions.len();
            let mut lo = [f32::INFINITY; 3];
            let mut hi = [f32::NEG_INFINITY; 3];
            for p in &m.positions {
                for k in 0..3 {
                    lo[k] = lo[k].min(p[k]);
                    hi[k] = hi[k].max(p[k]);
                }
            }
            let flat: Vec<f32> = m.positions.iter().flatten().copied().collect();
            let v = push_view(&mut bin, &f32_bytes(&flat), Some(34962));
            accessors.push(json!({ "bufferView": v, "componentType": 5126, "count": n, "type": "VEC3", "min": lo, "max": hi }));
            let mut attributes = json!({ "POSITION": accessors.len() - 1 });
            let flat: Vec<f32> = m.normals.iter().flatten().copied().collect();
            let v = push_view(&mut bin, &f32_bytes(&flat), Some(34962));
            accessors.push(json!({ "bufferView": v, "componentType": 5126, "count": n, "type": "VEC3" }));
            attributes["NORMAL"] = json!(accessors.len() - 1);
            if m.uvs.iter().any(|uv| uv[0] != 0.0 || uv[1] != 0.0 || uv[0].is_sign_negative() || uv[1].is_sign_negative()) {
                let flat: Vec<f32> = m.uvs.iter().flatten().copied().collect();
                let v = push_view(&mut bin, &f32_bytes(&flat), Some(34962));
                accessors.push(json!({ "bufferView": v, "componentType": 5126, "count": n, "type": "VEC2" }));
                attributes["TEXCOORD_0"] = json!(accessors.len() - 1);
            }
            if m.colors.iter().any(|c| c != &[255; 4]) {
                let flat: Vec<u8> = m.colors.iter().flatten().copied().collect();
                let v = push_view(&mut bin, &flat, Some(34962));
                accessors.push(json!({ "bufferView": v, "componentType": 5121, "normalized": true, "count": n, "type": "VEC4" }));
                attributes["COLOR_0"] = json!(accessors.len() - 1);
            }
            let idx: Vec<u8> = m.indices[..m.indices.len() / 3 * 3].iter().flat_map(|i| i.to_le_bytes()).collect();
            let v = push_view(&mut bin, &idx, Some(34963));
            accessors.push(json!({ "bufferView": v, "componentType": 5125, "count": m.indices.len() / 3 * 3, "type": "SCALAR" }));
            let prim = json!({ "attributes": attributes, "indices": accessors.len() - 1, "material": m.material, "mode": 4 });
            match &mut current {
                Some((cid, prims)) if *cid == id => prims.push(prim),
                _ => {
                    flush(current.take(), &mut nodes, &mut meshes, &mut structure);
                    current = Some((id, vec![prim]));
                }
            }
        }
    }
    flush(current.take(), &mut nodes, &mut meshes, &mut structure);
    while !bin.len().is_multiple_of(4) {
        bin.push(0);
    }
    let mut doc = json!({
        "asset": { "version": "2.0", "generator": "mcnav sim::scene::export::write_glb" },
        "scene": 0,
        "scenes": [{ "name": scene.name, "nodes": (0..nodes.len()).collect::<Vec<_>>() }],
        "nodes": nodes,
        "meshes": meshes,
        "materials": materials,
        "accessors": accessors,
        "bufferViews": views,
        "buffers": [{ "byteLength": bin.len() }],
    });
    if !images.is_empty() {
        doc["images"] = json!(images);
        doc["textures"] = json!(textures);
        doc["samplers"] = json!([{ "magFilter": 9729, "minFilter": 9987, "wrapS": 10497, "wrapT": 10497 }]);
    }
    let mut json_bytes = serde_json::to_vec(&doc).map_err(|e| e.to_string())?;
    while json_bytes.len() % 4 != 0 {
        json_bytes.push(b' ');
    }
    let total = 12 + 8 + json_bytes.len() + 8 + bin.len();
    let total = u32::try_from(total).map_err(|_| "scene too large for one GLB (over 4 GiB)".to_string())?;
    let mut out = Vec::with_capacity(total as usize);
    out.extend_from_slice(b"glTF");
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&total.to_le_bytes());
    out.extend_from_slice(&(json_bytes.len() as u32).to_le_bytes());
    out.extend_from_slice(b"JSON");
    out.extend_from_slice(&json_bytes);
    out.extend_from_slice(&(bin.len() as u32).to_le_bytes());
    out.extend_from_slice(b"BIN\0");
    out.extend_from_slice(&bin);
    Ok(out)
}
