//! Scenes: world-space triangle meshes with materials, plus the semantic layer (instances, regions).
//!
//! Coordinates follow Habitat: metres, Y up, −Z forward, +X right. Loaders bake node transforms into the
//! vertices, so every [`Mesh`] is in world space.

mod basis;
pub mod categories;
pub mod dataset_config;
mod gltf_load;
pub mod hm3d;
mod obj_load;
pub(crate) mod quiet_panic;
mod semantic;
pub mod shapes;

pub use dataset_config::{AssetFrame, SceneDatasetConfig};
pub use semantic::{Instance, Region, SemanticScene};

use glam::Vec3;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Instance id 0 means "no instance" (walls, floors, unannotated geometry).
pub const NO_INSTANCE: u32 = 0;

/// An axis-aligned box in world coordinates.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Aabb {
    pub min: Vec3,
    pub max: Vec3,
}

impl Aabb {
    /// The empty box: extending it by any point gives that point.
    pub const EMPTY: Aabb = Aabb { min: Vec3::splat(f32::INFINITY), max: Vec3::splat(f32::NEG_INFINITY) };

    pub fn is_empty(&self) -> bool {
        self.min.x > self.max.x || self.min.y > self.max.y || self.min.z > self.max.z
    }
    pub fn extend(&mut self, p: Vec3) {
        self.min = self.min.min(p);
        self.max = self.max.max(p);
    }
    pub fn union(&self, o: &Aabb) -> Aabb {
        Aabb { min: self.min.min(o.min), max: self.max.max(o.max) }
    }
    pub fn center(&self) -> Vec3 {
        (self.min + self.max) * 0.5
    }
    pub fn size(&self) -> Vec3 {
        self.max - self.min
    }
    pub fn contains(&self, p: Vec3) -> bool {
        p.cmpge(self.min).all() && p.cmple(self.max).all()
    }
}

/// An RGBA8 texture, rows top to bottom.
#[derive(Clone, Debug)]
pub struct Texture {
    pub width: u32,
    pub height: u32,
    pub rgba: Vec<u8>,
}

/// Surface appearance: base colour (linear multiplier of the texture and vertex colours).
#[derive(Clone, Debug)]
pub struct Material {
    pub name: String,
    /// RGBA in 0..1, sRGB-encoded as stored in the file.
    pub base_color: [f32; 4],
    /// Index into [`Scene::textures`].
    pub base_color_texture: Option<usize>,
    pub double_sided: bool,
}

impl Default for Material {
    fn default() -> Self {
        Material { name: "default".into(), base_color: [0.8, 0.8, 0.8, 1.0], base_color_texture: None, double_sided: true }
    }
}

/// A world-space indexed triangle mesh. All per-vertex arrays have the same length.
#[derive(Clone, Debug, Default)]
pub struct Mesh {
    pub positions: Vec<[f32; 3]>,
    pub normals: Vec<[f32; 3]>,
    pub uvs: Vec<[f32; 2]>,
    /// Vertex colours (sRGB RGBA8); white when the file has none.
    pub colors: Vec<[u8; 4]>,
    /// Semantic instance id per vertex ([`NO_INSTANCE`] for none).
    pub instance_ids: Vec<u32>,
    pub indices: Vec<u32>,
    /// Index into [`Scene::materials`].
    pub material: usize,
}

impl Mesh {
    pub fn triangle_count(&self) -> usize {
        self.indices.len() / 3
    }
    /// Fill missing normals (flat, from faces), uvs, colours and instance ids so all arrays line up.
    pub fn complete(&mut self, instance_id: u32) {
        let n = self.positions.len();
        if self.normals.len() != n {
            self.normals = vec![[0.0; 3]; n];
            for t in self.indices.chunks_exact(3) {
                let [a, b, c] = [t[0] as usize, t[1] as usize, t[2] as usize];
                let (pa, pb, pc) = (Vec3::from(self.positions[a]), Vec3::from(self.positions[b]), Vec3::from(self.positions[c]));
                let fnorm = (pb - pa).cross(pc - pa);
                for i in [a, b, c] {
                    let v = Vec3::from(self.normals[i]) + fnorm;
                    self.normals[i] = v.into();
                }
            }
            for nrm in &mut self.normals {
                *nrm = Vec3::from(*nrm).normalize_or(Vec3::Y).into();
            }
        }
        if self.uvs.len() != n {
            self.uvs = vec![[0.0; 2]; n];
        }
        if self.colors.len() != n {
            self.colors = vec![[255; 4]; n];
        }
        if self.instance_ids.len() != n {
            self.instance_ids = vec![instance_id; n];
        }
    }
    /// Append another mesh's geometry (same material assumed by the caller).
    pub fn append(&mut self, o: &Mesh) {
        let base = self.positions.len() as u32;
        self.positions.extend_from_slice(&o.positions);
        self.normals.extend_from_slice(&o.normals);
        self.uvs.extend_from_slice(&o.uvs);
        self.colors.extend_from_slice(&o.colors);
        self.instance_ids.extend_from_slice(&o.instance_ids);
        self.indices.extend(o.indices.iter().map(|i| i + base));
    }
}

/// An instance-id texture: one id per texel, sampled with nearest filtering (HM3D paints ids into textures).
#[derive(Clone, Debug)]
pub struct IdTexture {
    pub width: u32,
    pub height: u32,
    pub ids: Vec<u32>,
}

/// Geometry that only carries instance ids (HM3D `NAME.semantic.glb`), drawn into the id buffer only.
#[derive(Clone, Debug, Default)]
pub struct SemanticMeshes {
    /// `Mesh::material` indexes `id_textures` when `Mesh::material < id_textures.len()`; otherwise the per-vertex
    /// `instance_ids` are used. Colours and normals are ignored.
    pub meshes: Vec<Mesh>,
    pub id_textures: Vec<IdTexture>,
}

/// A loaded scene: render geometry and semantics.
#[derive(Clone, Debug, Default)]
pub struct Scene {
    /// Short name (file stem without `.basis`/`.glb`).
    pub name: String,
    /// The file it was loaded from.
    pub source: PathBuf,
    pub meshes: Vec<Mesh>,
    pub materials: Vec<Material>,
    pub textures: Vec<Texture>,
    pub semantics: SemanticScene,
    /// HM3D-style separate semantic geometry; when present, instance ids are rendered from it instead of
    /// from [`Mesh::instance_ids`] of the render meshes.
    pub semantic_meshes: Option<SemanticMeshes>,
    /// Problems that did not stop loading (e.g. Basis textures rendered untextured).
    pub warnings: Vec<String>,
}

impl Scene {
    pub fn triangle_count(&self) -> usize {
        self.meshes.iter().map(Mesh::triangle_count).sum()
    }
    pub fn bounds(&self) -> Aabb {
        let mut b = Aabb::EMPTY;
        for m in &self.meshes {
            for p in &m.positions {
                b.extend(Vec3::from(*p));
            }
        }
        b
    }
    /// Iterate world-space triangles as vertex triples.
    pub fn triangles(&self) -> impl Iterator<Item = [Vec3; 3]> + '_ {
        self.meshes.iter().flat_map(|m| {
            m.indices
                .chunks_exact(3)
                .map(move |t| [Vec3::from(m.positions[t[0] as usize]), Vec3::from(m.positions[t[1] as usize]), Vec3::from(m.positions[t[2] as usize])])
        })
    }
    /// All vertices and indices merged into one soup (for collision and navmesh building).
    pub fn triangle_soup(&self) -> (Vec<Vec3>, Vec<[u32; 3]>) {
        let mut verts = Vec::new();
        let mut tris = Vec::new();
        for m in &self.meshes {
            let base = verts.len() as u32;
            verts.extend(m.positions.iter().map(|p| Vec3::from(*p)));
            tris.extend(m.indices.chunks_exact(3).map(|t| [t[0] + base, t[1] + base, t[2] + base]));
        }
        (verts, tris)
    }
    /// Apply a rigid transform to every render vertex and normal (the semantic meshes, instance boxes and regions
    /// are left alone: call before attaching semantics).
    pub fn transform(&mut self, m: glam::Mat4) {
        for mesh in &mut self.meshes {
            for p in &mut mesh.positions {
                *p = m.transform_point3(Vec3::from(*p)).into();
            }
            for n in &mut mesh.normals {
                *n = m.transform_vector3(Vec3::from(*n)).normalize_or_zero().into();
            }
        }
    }
    /// A stable hash of the geometry (positions and indices), for cache keys and reproducibility checks.
    pub fn geometry_hash(&self) -> String {
        use sha2::{Digest, Sha256};
        let mut h = Sha256::new();
        for m in &self.meshes {
            h.update((m.positions.len() as u64).to_le_bytes());
            for p in &m.positions {
                for c in p {
                    h.update(c.to_le_bytes());
                }
            }
            for i in &m.indices {
                h.update(i.to_le_bytes());
            }
        }
        let d = h.finalize();
        d.iter().take(16).map(|b| format!("{b:02x}")).collect()
    }
}

/// First hit of a ray (`o` + t·`d`, t > 0.1 mm, `d` of unit length for t in metres) against the meshes' triangles
/// (Möller–Trumbore): distance and the hit triangle's instance id.
pub fn first_hit(meshes: &[Mesh], o: Vec3, d: Vec3) -> Option<(f32, u32)> {
    let mut best: Option<(f32, u32)> = None;
    for m in meshes {
        for t in m.indices.chunks_exact(3) {
            let [a, b, c] = [0, 1, 2].map(|k| Vec3::from(m.positions[t[k] as usize]));
            let (e1, e2) = (b - a, c - a);
            let p = d.cross(e2);
            let det = e1.dot(p);
            if det.abs() < 1e-12 {
                continue;
            }
            let inv = 1.0 / det;
            let s = o - a;
            let u = s.dot(p) * inv;
            if !(0.0..=1.0).contains(&u) {
                continue;
            }
            let q = s.cross(e1);
            let v = d.dot(q) * inv;
            if v < 0.0 || u + v > 1.0 {
                continue;
            }
            let dist = e2.dot(q) * inv;
            if dist > 1e-4 && best.is_none_or(|(bd, _)| dist < bd) {
                best = Some((dist, m.instance_ids.get(t[0] as usize).copied().unwrap_or(0)));
            }
        }
    }
    best
}

/// Why a scene failed to load. Always names the file.
#[derive(Debug, thiserror::Error)]
#[error("{path}: {message}")]
pub struct SceneError {
    pub path: PathBuf,
    pub message: String,
}

impl SceneError {
    pub fn new(path: &Path, message: impl Into<String>) -> Self {
        SceneError { path: path.to_path_buf(), message: message.into() }
    }
}

/// Load a scene by extension: `.glb`/`.gltf` (with HM3D or mcnav semantic side files when present) or `.obj`.
pub fn load(path: &Path) -> Result<Scene, SceneError> {
    load_with(path, None)
}

/// [`load`] under a habitat-sim scene-dataset config (the episode's `scene_dataset_config`, or the run's
/// `--scene-dataset`): the config's stage frame replaces the default one ([`gltf_load::default_frame`] for
/// glTF, Y-up for OBJ) and its semantic file names replace the `NAME.semantic.*` siblings.
pub fn load_with(path: &Path, dataset: Option<&SceneDatasetConfig>) -> Result<Scene, SceneError> {
    let ext = path.extension().and_then(|e| e.to_str()).map(|e| e.to_ascii_lowercase()).unwrap_or_default();
    if !path.is_file() {
        return Err(SceneError::new(path, "no such file"));
    }
    let stage = dataset.map(|d| d.stage_files(path));
    let frame = match &stage {
        Some(s) => s.frame,
        None if ext == "obj" => AssetFrame::Y_UP,
        None => gltf_load::default_frame(path),
    };
    let mut scene = match ext.as_str() {
        "glb" | "gltf" => gltf_load::load(path, frame)?,
        "obj" => {
            let mut s = obj_load::load(path)?;
            if !frame.is_identity() {
                s.transform(frame.matrix());
            }
            s
        }
        other => return Err(SceneError::new(path, format!("unsupported scene format '.{other}' (expected .glb, .gltf or .obj)"))),
    };
    scene.name = scene_name(path);
    scene.source = path.to_path_buf();
    match &stage {
        Some(st) => semantic::attach_configured(&mut scene, st)?,
        None => semantic::attach(&mut scene, path, frame)?,
    }
    if scene.triangle_count() == 0 {
        return Err(SceneError::new(path, "scene has no triangles"));
    }
    check_finite(&scene).map_err(|e| SceneError::new(path, e))?;
    Ok(scene)
}

/// Every vertex position and instance box must be finite: one `v nan nan nan` in an OBJ would otherwise shrink the
/// navmesh silently (NaN compares false everywhere). Names the mesh, the vertex and the value.
pub fn check_finite(scene: &Scene) -> Result<(), String> {
    for (mi, m) in scene.meshes.iter().enumerate() {
        if let Some((vi, p)) = m.positions.iter().enumerate().find(|(_, p)| !p.iter().all(|c| c.is_finite())) {
            return Err(format!("mesh {mi}: vertex {vi} is ({}, {}, {}); coordinates must be finite numbers", p[0], p[1], p[2]));
        }
    }
    for i in &scene.semantics.instances {
        if !(i.aabb.is_empty() || i.aabb.min.is_finite() && i.aabb.max.is_finite()) {
            return Err(format!("instance {} ({}): its box {:?} is not finite", i.id, i.name, i.aabb));
        }
    }
    Ok(())
}

/// The scene's short name, from its file name.
///
/// ```
/// use std::path::Path;
/// assert_eq!(sim::scene::scene_name(Path::new("hm3d/00800-TEEsavR23oF/TEEsavR23oF.basis.glb")), "TEEsavR23oF");
/// assert_eq!(sim::scene::scene_name(Path::new("room.obj")), "room");
/// ```
pub fn scene_name(path: &Path) -> String {
    let file = path.file_name().and_then(|f| f.to_str()).unwrap_or("scene");
    let mut s = file;
    for suffix in [".glb", ".gltf", ".obj", ".GLB", ".OBJ"] {
        if let Some(x) = s.strip_suffix(suffix) {
            s = x;
            break;
        }
    }
    s.strip_suffix(".basis").unwrap_or(s).to_string()
}
