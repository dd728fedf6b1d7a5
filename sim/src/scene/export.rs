//! Writing scenes: Wavefront OBJ + MTL, with mcnav's `NAME.semantic.json` beside them.

use super::{Scene, SceneError, NO_INSTANCE};
use std::fmt::Write as _;
use std::path::Path;

/// Write `path` (`.obj`), its `.mtl` and `NAME.semantic.json`. Each mesh becomes an object named
/// `instance_<id>` (or `mesh_<n>` for unannotated geometry) so the loader restores the instance ids.
/// Textures are not exported (base colours only).
pub fn write_obj(scene: &Scene, path: &Path) -> Result<(), SceneError> {
    let stem = super::scene_name(path);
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
