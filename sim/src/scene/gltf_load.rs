//! glTF 2.0 (`.gltf` / `.glb`) loading with the `gltf` crate.
//!
//! Node transforms are baked into world-space vertices. Nodes named `instance_<id>` (mcnav's own scenes) tag
//! their subtree's vertices with that instance id. HM3D files are Z-up (habitat-sim treats a `.glb` stage as
//! Z-up, +Y-front): see [`default_frame`] and [`AssetFrame`].

use super::{AssetFrame, Material, Mesh, Scene, SceneError, Texture, NO_INSTANCE};
use glam::{Mat3, Mat4, Vec3};
use std::path::Path;

/// Extensions whose data we cannot decode: loading fails with a clear message.
const UNSUPPORTED_REQUIRED: &[(&str, &str)] = &[
    ("KHR_draco_mesh_compression", "Draco-compressed meshes are not supported; decompress the file (e.g. `gltf-transform copy`)"),
    ("EXT_meshopt_compression", "meshopt-compressed buffers are not supported"),
    ("KHR_mesh_quantization", "quantized vertex attributes are not supported"),
];

/// The frame of a glb without a scene-dataset config: HM3D layout (`NAME.basis.glb`, or a sibling
/// `NAME.semantic.txt`) is Z-up ([`AssetFrame::HM3D`]); anything else follows the glTF spec (Y-up).
pub fn default_frame(path: &Path) -> AssetFrame {
    let file = path.file_name().and_then(|f| f.to_str()).unwrap_or("");
    let stem = super::scene_name(path);
    let txt = path.with_file_name(format!("{stem}.semantic.txt"));
    if file.ends_with(".basis.glb") || (file.ends_with(".glb") && !file.ends_with(".semantic.glb") && txt.is_file()) {
        AssetFrame::HM3D
    } else {
        AssetFrame::Y_UP
    }
}

/// `%20` and other percent escapes in a URI path, as the gltf crate decodes them.
fn percent_decode(uri: &str) -> String {
    let b = uri.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        if b[i] == b'%' && i + 2 < b.len() {
            if let Ok(v) = u8::from_str_radix(&uri[i + 1..i + 3], 16) {
                out.push(v);
                i += 3;
                continue;
            }
        }
        out.push(b[i]);
        i += 1;
    }
    String::from_utf8_lossy(&out).into_owned()
}

pub(crate) fn load(path: &Path, frame: AssetFrame) -> Result<Scene, SceneError> {
    let bytes = api::fsutil::read_capped(path, api::fsutil::MAX_ASSET_BYTES).map_err(|e| SceneError::new(path, e))?;
    // The gltf crate indexes buffers by accessor offsets; guard against malformed files that slip past validation.
    let is_glb = path.extension().is_some_and(|e| e.eq_ignore_ascii_case("glb"));
    if is_glb && !bytes.starts_with(b"glTF") {
        let head: String = bytes.iter().take(4).map(|b| if b.is_ascii_graphic() { *b as char } else { '.' }).collect();
        return Err(SceneError::new(path, format!("not a GLB file: it starts with '{head}', not the 'glTF' magic (truncated or another format?)")));
    }
    match super::quiet_panic::catch_quietly(|| load_bytes(path, &bytes, frame)) {
        Ok(r) => r,
        Err(msg) => Err(SceneError::new(path, format!("malformed glTF (decoder failed: {msg})"))),
    }
}

fn load_bytes(path: &Path, bytes: &[u8], frame: AssetFrame) -> Result<Scene, SceneError> {
    // Check required extensions before validation, which would only say "Missing data" for compressed buffers.
    if let Ok(raw) = gltf::Gltf::from_slice_without_validation(bytes) {
        for req in raw.document.extensions_required() {
            if let Some((_, why)) = UNSUPPORTED_REQUIRED.iter().find(|(n, _)| *n == req) {
                return Err(SceneError::new(path, format!("required extension {req}: {why}")));
            }
        }
    }
    let g = gltf::Gltf::from_slice(bytes).map_err(|e| SceneError::new(path, format!("invalid glTF: {}", shorten(&e.to_string()))))?;
    let doc = &g.document;
    let base = path.parent();
    // Files the document refers to are checked before the decoder reads them: regular files within the caps.
    // As the gltf crate resolves them: `data:` is inline, `file://` names a path, anything else is relative to the
    // document (an absolute path stays absolute), percent escapes decoded.
    let external =
        |uri: &str| (!uri.starts_with("data:")).then(|| base.unwrap_or(Path::new("")).join(percent_decode(uri.strip_prefix("file://").unwrap_or(uri))));
    for b in doc.buffers() {
        if let gltf::buffer::Source::Uri(uri) = b.source() {
            if let Some(p) = external(uri) {
                api::fsutil::check_regular(&p, api::fsutil::MAX_ASSET_BYTES)
                    .map_err(|e| SceneError::new(path, format!("buffer {} ('{uri}'): {e}", b.index())))?;
            }
        }
    }
    for img in doc.images() {
        if let gltf::image::Source::Uri { uri, .. } = img.source() {
            if let Some(p) = external(uri) {
                api::fsutil::check_regular(&p, api::fsutil::MAX_TEXT_BYTES)
                    .map_err(|e| SceneError::new(path, format!("image {} ('{uri}'): {e}", img.index())))?;
            }
        }
    }
    let buffers = gltf::import_buffers(doc, base, g.blob.clone()).map_err(|e| SceneError::new(path, format!("cannot load buffers: {e}")))?;

    let mut scene = Scene::default();
    // Textures: decode each image once; failures become warnings and untextured materials.
    let mut image_tex: Vec<Option<usize>> = Vec::new();
    for img in doc.images() {
        let idx = img.index();
        // Basis Universal (KTX2 or .basis, `KHR_texture_basisu`): decoded by the upstream transcoder.
        if let Some(raw) = basis_bytes(&img, base, &buffers) {
            match super::basis::decode(&raw) {
                Ok(t) => {
                    scene.textures.push(t);
                    image_tex.push(Some(scene.textures.len() - 1));
                }
                Err(e) => {
                    scene.warnings.push(format!("image {idx}: Basis texture not decoded ({e}); rendered untextured"));
                    image_tex.push(None);
                }
            }
            continue;
        }
        match gltf::image::Data::from_source(img.source(), base, &buffers) {
            Ok(data) => match to_rgba8(&data) {
                Some(t) => {
                    scene.textures.push(t);
                    image_tex.push(Some(scene.textures.len() - 1));
                }
                None => {
                    scene.warnings.push(format!("image {idx}: pixel format {:?} not supported; untextured", data.format));
                    image_tex.push(None);
                }
            },
            Err(e) => {
                scene.warnings.push(format!("image {idx}: cannot decode ({e}); rendered untextured"));
                image_tex.push(None);
            }
        }
    }
    for m in doc.materials() {
        let pbr = m.pbr_metallic_roughness();
        let tex = pbr.base_color_texture().and_then(|t| {
            // `KHR_texture_basisu` names its KTX2 image in the extension (the texture's own source, if any, is a
            // fallback in a common format); prefer the Basis image, as habitat-sim does.
            let basisu = t.texture().extension_value("KHR_texture_basisu").and_then(|e| e.get("source")).and_then(|s| s.as_u64()).map(|s| s as usize);
            let src = basisu.or_else(|| t.texture().source().map(|s| s.index()))?;
            image_tex.get(src).copied().flatten()
        });
        scene.materials.push(Material {
            name: m.name().unwrap_or("").to_string(),
            base_color: pbr.base_color_factor(),
            base_color_texture: tex,
            double_sided: m.double_sided(),
        });
    }
    let default_material = scene.materials.len();
    scene.materials.push(Material::default());

    let root = frame.matrix();
    let gscene = doc.default_scene().or_else(|| doc.scenes().next());
    let roots: Vec<gltf::Node> = match gscene {
        Some(s) => s.nodes().collect(),
        None => doc.nodes().collect(), // no scene: draw every node as a root is wrong for children; take parentless ones
    };
    // Depth-first in document order (the stack is popped from the end), so meshes come out in file order.
    let mut stack: Vec<(gltf::Node, Mat4, u32, usize)> = roots.into_iter().rev().map(|n| (n, root, NO_INSTANCE, 0)).collect();
    while let Some((node, parent, inst, depth)) = stack.pop() {
        if depth > 256 {
            return Err(SceneError::new(path, "node hierarchy deeper than 256 (cycle?)"));
        }
        let world = parent * Mat4::from_cols_array_2d(&node.transform().matrix());
        let inst = node.name().and_then(parse_instance_name).unwrap_or(inst);
        if let Some(mesh) = node.mesh() {
            for prim in mesh.primitives() {
                if let Some(m) = read_primitive(path, &prim, &buffers, world, inst, default_material, &mut scene.warnings)? {
                    scene.meshes.push(m);
                }
            }
        }
        let children: Vec<gltf::Node> = node.children().collect();
        for c in children.into_iter().rev() {
            stack.push((c, world, inst, depth + 1));
        }
    }
    Ok(scene)
}

/// `instance_12` or `instance_12_chair` → 12.
pub fn parse_instance_name(name: &str) -> Option<u32> {
    let rest = name.strip_prefix("instance_")?;
    let digits: String = rest.chars().take_while(|c| c.is_ascii_digit()).collect();
    digits.parse().ok().filter(|&id| id != NO_INSTANCE)
}

fn read_primitive(
    path: &Path,
    prim: &gltf::Primitive,
    buffers: &[gltf::buffer::Data],
    world: Mat4,
    inst: u32,
    default_material: usize,
    warnings: &mut Vec<String>,
) -> Result<Option<Mesh>, SceneError> {
    use gltf::mesh::Mode;
    let mode = prim.mode();
    if !matches!(mode, Mode::Triangles | Mode::TriangleStrip | Mode::TriangleFan) {
        warnings.push(format!("primitive with mode {mode:?} skipped (only triangles are rendered)"));
        return Ok(None);
    }
    let reader = prim.reader(|b| buffers.get(b.index()).map(|d| &d.0[..]));
    let Some(pos) = reader.read_positions() else {
        return Err(SceneError::new(path, format!("mesh primitive {} has no POSITION data", prim.index())));
    };
    let positions: Vec<Vec3> = pos.map(Vec3::from).collect();
    let n = positions.len();
    if let Some(a) = prim.get(&gltf::Semantic::Positions) {
        if a.count() != n {
            return Err(SceneError::new(
                path,
                format!("mesh primitive {}: POSITION accessor {} declares {} vertices but its data holds {n}", prim.index(), a.index(), a.count()),
            ));
        }
    }
    let normal_m = Mat3::from_mat4(world).inverse().transpose();
    let flip = Mat3::from_mat4(world).determinant() < 0.0;
    let mut m = Mesh {
        positions: positions.iter().map(|p| world.transform_point3(*p).into()).collect(),
        material: prim.material().index().unwrap_or(default_material),
        ..Default::default()
    };
    if let Some(nr) = reader.read_normals() {
        m.normals = nr.map(|v| (normal_m * Vec3::from(v)).normalize_or(Vec3::Y).into()).collect();
    }
    if let Some(tc) = reader.read_tex_coords(0) {
        m.uvs = tc.into_f32().collect();
    }
    if let Some(c) = reader.read_colors(0) {
        m.colors = c.into_rgba_u8().collect();
    }
    let raw: Vec<u32> = match (reader.read_indices(), prim.indices()) {
        (Some(i), Some(a)) => {
            let v: Vec<u32> = i.into_u32().collect();
            if v.len() != a.count() {
                return Err(SceneError::new(
                    path,
                    format!("mesh primitive {}: indices accessor {} declares {} indices but its data holds {}", prim.index(), a.index(), a.count(), v.len()),
                ));
            }
            v
        }
        (Some(i), None) => i.into_u32().collect(),
        // Declared indices that cannot be read (a count past its buffer view) must not turn into a non-indexed
        // primitive silently.
        (None, Some(a)) => {
            return Err(SceneError::new(
                path,
                format!("mesh primitive {}: indices accessor {} ({} indices) cannot be read from its buffer view", prim.index(), a.index(), a.count()),
            ))
        }
        (None, None) => (0..n as u32).collect(),
    };
    let tris: Vec<u32> = match mode {
        Mode::Triangles => raw,
        Mode::TriangleStrip => {
            (2..raw.len()).flat_map(|i| if i % 2 == 0 { [raw[i - 2], raw[i - 1], raw[i]] } else { [raw[i - 1], raw[i - 2], raw[i]] }).collect()
        }
        _ => (2..raw.len()).flat_map(|i| [raw[0], raw[i - 1], raw[i]]).collect(),
    };
    if let Some(bad) = tris.iter().find(|&&i| i as usize >= n) {
        return Err(SceneError::new(path, format!("mesh primitive {}: index {bad} out of range ({n} vertices)", prim.index())));
    }
    m.indices = tris;
    m.indices.truncate(m.indices.len() / 3 * 3);
    if flip {
        for t in m.indices.chunks_exact_mut(3) {
            t.swap(1, 2);
        }
    }
    for (name, len) in [("NORMAL", m.normals.len()), ("TEXCOORD_0", m.uvs.len()), ("COLOR_0", m.colors.len())] {
        if len != 0 && len != n {
            return Err(SceneError::new(path, format!("mesh primitive {}: {name} has {len} entries, POSITION has {n}", prim.index())));
        }
    }
    m.complete(inst);
    Ok(Some(m))
}

/// The bytes of an image that is Basis Universal data (mime type `image/ktx2` or `image/x-basis`, or their
/// signatures), from its buffer view or file; `None` for any other image.
fn basis_bytes(img: &gltf::Image, base: Option<&Path>, buffers: &[gltf::buffer::Data]) -> Option<Vec<u8>> {
    let is_basis_mime = |m: &str| m == "image/ktx2" || m == "image/x-basis";
    let bytes = match img.source() {
        gltf::image::Source::View { view, mime_type } => {
            let b = buffers.get(view.buffer().index())?;
            let data = b.get(view.offset()..view.offset() + view.length())?;
            (is_basis_mime(mime_type) || super::basis::is_ktx2(data) || super::basis::is_basis(data)).then(|| data.to_vec())?
        }
        gltf::image::Source::Uri { uri, mime_type } => {
            let by_name = uri.ends_with(".ktx2") || uri.ends_with(".basis") || mime_type.is_some_and(is_basis_mime);
            if !by_name || uri.starts_with("data:") {
                return None;
            }
            std::fs::read(base.unwrap_or(Path::new("")).join(percent_decode(uri.strip_prefix("file://").unwrap_or(uri)))).ok()?
        }
    };
    Some(bytes)
}

fn to_rgba8(d: &gltf::image::Data) -> Option<Texture> {
    use gltf::image::Format::*;
    let px = (d.width * d.height) as usize;
    let src = &d.pixels;
    let rgba: Vec<u8> = match d.format {
        R8 => src.iter().flat_map(|&r| [r, r, r, 255]).collect(),
        R8G8 => src.chunks_exact(2).flat_map(|c| [c[0], c[0], c[0], c[1]]).collect(),
        R8G8B8 => src.chunks_exact(3).flat_map(|c| [c[0], c[1], c[2], 255]).collect(),
        R8G8B8A8 => src.clone(),
        R16G16B16 => src.chunks_exact(6).flat_map(|c| [c[1], c[3], c[5], 255]).collect(),
        R16G16B16A16 => src.chunks_exact(8).flat_map(|c| [c[1], c[3], c[5], c[7]]).collect(),
        _ => return None,
    };
    (rgba.len() == px * 4).then_some(Texture { width: d.width, height: d.height, rgba })
}

/// Keep validation reports readable: the first few problems, then a count.
fn shorten(msg: &str) -> String {
    let parts: Vec<&str> = msg.split("; ").filter(|p| !p.is_empty()).collect();
    if parts.len() <= 3 {
        return msg.trim_end_matches("; ").to_string();
    }
    format!("{}; … and {} more problems", parts[..3].join("; "), parts.len() - 3)
}
