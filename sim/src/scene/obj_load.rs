//! Wavefront OBJ + MTL loading with `tobj` (polygons triangulated, one index per vertex).
//!
//! OBJ files are taken as Y-up metres. Objects or groups named `instance_<id>` tag their vertices with that id.

use super::{gltf_load::parse_instance_name, Material, Mesh, Scene, SceneError, Texture, NO_INSTANCE};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

pub(super) fn load(path: &Path) -> Result<Scene, SceneError> {
    match super::quiet_panic::catch_quietly(|| load_inner(path)) {
        Ok(r) => r,
        Err(msg) => Err(SceneError::new(path, format!("malformed OBJ (the OBJ decoder failed: {msg})"))),
    }
}

fn load_inner(path: &Path) -> Result<Scene, SceneError> {
    let opts = tobj::LoadOptions { triangulate: true, single_index: true, ignore_points: true, ignore_lines: true };
    let text = api::fsutil::read_capped(path, api::fsutil::MAX_ASSET_BYTES).map_err(|e| SceneError::new(path, e))?;
    let obj_dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
    // Material libraries are read here, with the same checks (`mtllib /dev/zero` is refused, not read forever).
    let (models, mats) = tobj::load_obj_buf(&mut std::io::BufReader::new(std::io::Cursor::new(text)), &opts, |p| {
        let full = obj_dir.join(p);
        match api::fsutil::read_capped(&full, api::fsutil::MAX_TEXT_BYTES) {
            Ok(bytes) => tobj::load_mtl_buf(&mut std::io::BufReader::new(std::io::Cursor::new(bytes))),
            Err(e) => {
                log::warn!("{}: material library {}: {e}", path.display(), full.display());
                Err(tobj::LoadError::OpenFileFailed)
            }
        }
    })
    .map_err(|e| SceneError::new(path, format!("invalid OBJ: {e}")))?;
    let mut scene = Scene::default();
    let mats = match mats {
        Ok(m) => m,
        Err(e) => {
            scene.warnings.push(format!("material library not loaded ({e}); using default materials"));
            Vec::new()
        }
    };
    let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
    let mut tex_cache: HashMap<PathBuf, Option<usize>> = HashMap::new();
    for m in &mats {
        let d = m.diffuse.unwrap_or([0.8, 0.8, 0.8]);
        let alpha = m.dissolve.unwrap_or(1.0);
        let tex = m.diffuse_texture.as_ref().and_then(|t| {
            let p = dir.join(t.replace('\\', "/"));
            *tex_cache.entry(p.clone()).or_insert_with(|| match load_texture(&p) {
                Ok(t) => {
                    scene.textures.push(t);
                    Some(scene.textures.len() - 1)
                }
                Err(e) => {
                    scene.warnings.push(format!("texture {}: {e}; untextured", p.display()));
                    None
                }
            })
        });
        // A textured MTL usually has Kd as a tint of 1; keep Kd as the multiplier like most viewers.
        scene.materials.push(Material {
            name: m.name.clone(),
            base_color: [mtl_unit(d[0]), mtl_unit(d[1]), mtl_unit(d[2]), alpha],
            base_color_texture: tex,
            double_sided: true,
        });
    }
    let default_material = scene.materials.len();
    scene.materials.push(Material::default());
    for model in models {
        let mesh = &model.mesh;
        if mesh.indices.is_empty() {
            continue;
        }
        let n = mesh.positions.len() / 3;
        if let Some(bad) = mesh.indices.iter().find(|&&i| i as usize >= n) {
            return Err(SceneError::new(path, format!("object '{}': index {bad} out of range ({n} vertices)", model.name)));
        }
        let mut m = Mesh {
            positions: mesh.positions.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect(),
            indices: mesh.indices.clone(),
            material: mesh.material_id.filter(|&i| i < default_material).unwrap_or(default_material),
            ..Default::default()
        };
        if mesh.normals.len() == mesh.positions.len() {
            m.normals = mesh.normals.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
        }
        if mesh.texcoords.len() / 2 == n {
            // OBJ v runs bottom to top; textures are stored top row first.
            m.uvs = mesh.texcoords.chunks_exact(2).map(|c| [c[0], 1.0 - c[1]]).collect();
        }
        if mesh.vertex_color.len() == mesh.positions.len() {
            m.colors = mesh.vertex_color.chunks_exact(3).map(|c| [to_u8(mtl_unit(c[0])), to_u8(mtl_unit(c[1])), to_u8(mtl_unit(c[2])), 255]).collect();
        }
        m.indices.truncate(m.indices.len() / 3 * 3);
        m.complete(parse_instance_name(&model.name).unwrap_or(NO_INSTANCE));
        scene.meshes.push(m);
    }
    Ok(scene)
}

fn load_texture(p: &Path) -> Result<Texture, String> {
    let bytes = api::fsutil::read_capped(p, api::fsutil::MAX_TEXT_BYTES)?;
    let img = image::load_from_memory(&bytes).map_err(|e| e.to_string())?.to_rgba8();
    Ok(Texture { width: img.width(), height: img.height(), rgba: img.into_raw() })
}

/// MTL colours are display (sRGB) values as viewers treat them: clamp to 0..1, no conversion.
fn mtl_unit(c: f32) -> f32 {
    c.clamp(0.0, 1.0)
}

fn to_u8(c: f32) -> u8 {
    (c.clamp(0.0, 1.0) * 255.0 + 0.5) as u8
}
