//! Scene loaders against real files: Debian's `assimp-testmodels` (installed by `.ci/run`), and round trips.

use sim::scene;
use std::path::{Path, PathBuf};

const ASSIMP: &str = "/usr/share/assimp/models";

fn assimp(rel: &str) -> PathBuf {
    let root = Path::new(ASSIMP);
    assert!(root.is_dir(), "{ASSIMP} missing: install Debian's assimp-testmodels (.ci/run does)");
    root.join(rel)
}

fn files_under(dir: &Path, exts: &[&str], out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap().flatten() {
        let p = e.path();
        if p.is_dir() {
            files_under(&p, exts, out);
        } else if p.extension().and_then(|x| x.to_str()).is_some_and(|x| exts.contains(&x)) {
            out.push(p);
        }
    }
}

#[test]
fn every_assimp_obj_and_gltf_loads_or_fails_cleanly() {
    let mut files = Vec::new();
    for d in ["OBJ", "glTF", "glTF2"] {
        files_under(&assimp(d), &["obj", "gltf", "glb"], &mut files);
    }
    assert!(files.len() > 60, "expected the assimp test corpus, found {} files", files.len());
    let (mut ok, mut err) = (0, 0);
    for f in &files {
        match scene::load(f) {
            Ok(s) => {
                ok += 1;
                assert!(s.triangle_count() > 0);
                for m in &s.meshes {
                    let n = m.positions.len();
                    assert!(m.normals.len() == n && m.uvs.len() == n && m.colors.len() == n && m.instance_ids.len() == n);
                    assert!(m.indices.iter().all(|&i| (i as usize) < n), "{}", f.display());
                    assert!(m.material < s.materials.len());
                }
            }
            Err(e) => {
                err += 1;
                let msg = e.to_string();
                assert!(msg.starts_with(&f.display().to_string()), "error must name the file: {msg}");
            }
        }
    }
    eprintln!("{ok} loaded, {err} refused with a message");
    assert!(ok >= 30, "only {ok} of {} files loaded", files.len());
}

#[test]
fn specific_assimp_cases() {
    let s = scene::load(&assimp("glTF2/BoxTextured-glTF-Binary/BoxTextured.glb")).unwrap();
    assert_eq!(s.triangle_count(), 12);
    assert_eq!(s.textures.len(), 1, "embedded PNG texture decoded");
    assert!(s.materials.iter().any(|m| m.base_color_texture.is_some()));
    let s = scene::load(&assimp("glTF2/BoxTextured-glTF-Embedded/BoxTextured.gltf")).unwrap();
    assert_eq!(s.textures.len(), 1, "data-URI texture decoded");
    let s = scene::load(&assimp("glTF2/BoxTextured-glTF/BoxTextured.gltf")).unwrap();
    assert_eq!(s.textures.len(), 1, "external texture file decoded");

    let e = scene::load(&assimp("glTF2/draco/2CylinderEngine.gltf")).unwrap_err().to_string();
    assert!(e.contains("Draco"), "{e}");
    let e = scene::load(&assimp("glTF2/MissingBin/BoxTextured.gltf")).unwrap_err().to_string();
    assert!(e.contains("buffer"), "{e}");
    let e = scene::load(&assimp("glTF2/IndexOutOfRange/IndexOutOfRange.gltf")).unwrap_err().to_string();
    assert!(e.contains("out of range") || e.contains("invalid"), "{e}");
    let e = scene::load(&assimp("glTF2/wrongTypes/badNumber.gltf")).unwrap_err().to_string();
    assert!(e.contains("invalid glTF"), "{e}");
    assert!(scene::load(&assimp("glTF/TwoBoxes/TwoBoxes.gltf")).is_err(), "glTF 1.0 is refused");

    let s = scene::load(&assimp("OBJ/box.obj")).unwrap();
    assert_eq!(s.triangle_count(), 12);
    let s = scene::load(&assimp("OBJ/spider.obj")).unwrap();
    assert!(!s.textures.is_empty(), "spider's MTL textures load");
    let s = scene::load(&assimp("OBJ/cube_with_vertexcolors.obj")).unwrap();
    assert!(s.meshes.iter().any(|m| m.colors.iter().any(|c| c != &[255, 255, 255, 255])), "vertex colours kept");
    let e = scene::load(&assimp("OBJ/point_cloud.obj")).unwrap_err().to_string();
    assert!(e.contains("no triangles"), "{e}");
    let e = scene::load(Path::new("/nonexistent/x.glb")).unwrap_err().to_string();
    assert!(e.contains("no such file"), "{e}");
}

#[test]
fn synthetic_flat_round_trips_through_obj_with_instances() {
    let s = sim::authoring::synth::furnished_flat(5_000, 1);
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("flat.obj");
    sim::authoring::export::write_obj(&s, &p).unwrap();
    let l = scene::load(&p).unwrap();
    assert_eq!(l.triangle_count(), s.triangle_count());
    assert_eq!(l.semantics, s.semantics);
    assert_eq!(l.bounds(), s.bounds());
    let ids = |sc: &scene::Scene| {
        let mut v: Vec<u32> = sc.meshes.iter().flat_map(|m| m.instance_ids.iter().copied()).collect();
        v.sort();
        v.dedup();
        v
    };
    assert_eq!(ids(&l), ids(&s));
}

#[test]
fn hm3d_semantic_txt_parses_and_rejects_bad_lines() {
    use scene::hm3d::parse_semantic_txt;
    let p = Path::new("x.semantic.txt");
    let ok = "HM3D Semantic Annotations\n1,C9C373,\"door\",0\n16,00FF00,\"bed, double\",3\n";
    let objs = parse_semantic_txt(p, ok).unwrap();
    assert_eq!(objs.len(), 2);
    assert_eq!(objs[1].category, "bed, double");
    assert_eq!(objs[1].color, 0x00FF00);
    let e = parse_semantic_txt(p, "nope\n").unwrap_err().to_string();
    assert!(e.contains("line 1"), "{e}");
    let e = parse_semantic_txt(p, "HM3D Semantic Annotations\n1,XYZ,\"door\",0\n").unwrap_err().to_string();
    assert!(e.contains("line 2") && e.contains("RRGGBB"), "{e}");
}

/// A GLB holding one 2 m × 2 m floor quad (y = 0, UV 0–1) whose base colour texture is `image`, given as a
/// `KHR_texture_basisu` texture (KTX2 in a buffer view, no fallback source) or, with `None`, no texture at all.
fn basis_quad_glb(image: Option<&[u8]>) -> Vec<u8> {
    let pos: [f32; 12] = [-1.0, 0.0, -1.0, 1.0, 0.0, -1.0, 1.0, 0.0, 1.0, -1.0, 0.0, 1.0];
    let uv: [f32; 8] = [0.0, 0.0, 1.0, 0.0, 1.0, 1.0, 0.0, 1.0];
    let idx: [u16; 6] = [0, 2, 1, 0, 3, 2];
    let mut bin: Vec<u8> = pos.iter().chain(&uv).flat_map(|f| f.to_le_bytes()).collect();
    bin.extend(idx.iter().flat_map(|i| i.to_le_bytes()));
    let img_at = bin.len();
    if let Some(img) = image {
        bin.extend_from_slice(img);
    }
    while !bin.len().is_multiple_of(4) {
        bin.push(0);
    }
    let mut views = serde_json::json!([
        {"buffer": 0, "byteOffset": 0, "byteLength": 48},
        {"buffer": 0, "byteOffset": 48, "byteLength": 32},
        {"buffer": 0, "byteOffset": 80, "byteLength": 12}
    ]);
    let mut doc = serde_json::json!({
        "asset": {"version": "2.0"},
        "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "TEXCOORD_0": 1}, "indices": 2, "material": 0}]}],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3", "min": [-1.0, 0.0, -1.0], "max": [1.0, 0.0, 1.0]},
            {"bufferView": 1, "componentType": 5126, "count": 4, "type": "VEC2"},
            {"bufferView": 2, "componentType": 5123, "count": 6, "type": "SCALAR"}
        ],
        "materials": [{"pbrMetallicRoughness": {"baseColorFactor": [1.0, 1.0, 1.0, 1.0]}, "doubleSided": true}],
        "buffers": [{"byteLength": bin.len()}]
    });
    if let Some(img) = image {
        views.as_array_mut().unwrap().push(serde_json::json!({"buffer": 0, "byteOffset": img_at, "byteLength": img.len()}));
        doc["materials"][0]["pbrMetallicRoughness"]["baseColorTexture"] = serde_json::json!({"index": 0});
        doc["textures"] = serde_json::json!([{"extensions": {"KHR_texture_basisu": {"source": 0}}}]);
        doc["images"] = serde_json::json!([{"bufferView": 3, "mimeType": "image/ktx2"}]);
        doc["extensionsUsed"] = serde_json::json!(["KHR_texture_basisu"]);
        doc["extensionsRequired"] = serde_json::json!(["KHR_texture_basisu"]);
    }
    doc["bufferViews"] = views;
    let mut json = serde_json::to_vec(&doc).unwrap();
    while !json.len().is_multiple_of(4) {
        json.push(b' ');
    }
    let mut glb = Vec::new();
    glb.extend(b"glTF");
    glb.extend(2u32.to_le_bytes());
    glb.extend(((12 + 8 + json.len() + 8 + bin.len()) as u32).to_le_bytes());
    glb.extend((json.len() as u32).to_le_bytes());
    glb.extend(b"JSON");
    glb.extend(json);
    glb.extend((bin.len() as u32).to_le_bytes());
    glb.extend(b"BIN\0");
    glb.extend(bin);
    glb
}

#[test]
fn a_basis_textured_glb_renders_its_texture() {
    use sim::render::{Backend, RenderContext, SceneRenderer, SensorTarget};
    use sim::sensor::{Pose, SensorSpec};
    // KTX2 (ETC1S, BasisLZ) made by upstream basisu from assimp's CWALL02.jpg (sim/scripts/make_basis_test_data.py).
    let ktx2 = std::fs::read(Path::new(env!("CARGO_MANIFEST_DIR")).join("sim/tests/data/basis/texture_etc1s.ktx2")).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let ctx = RenderContext::new(Backend::Auto).expect("a software renderer");
    let spec = SensorSpec { width: 64, height: 48, hfov_deg: 60.0, ..Default::default() };
    // Straight down from 1 m: the view lies inside the quad.
    let pose = Pose::from_yaw_pitch(glam::Vec3::new(0.0, 1.0, 0.0), 0.0, -std::f32::consts::FRAC_PI_2);
    let shot = |image: Option<&[u8]>, name: &str| {
        let path = dir.path().join(name);
        std::fs::write(&path, basis_quad_glb(image)).unwrap();
        let s = scene::load(&path).unwrap();
        let r = SceneRenderer::new(&ctx, &s).unwrap();
        let mut t = SensorTarget::new(&ctx, &spec).unwrap();
        (s, r.render(&ctx, &mut t, &pose).unwrap().rgb)
    };
    let (textured, rgb) = shot(Some(&ktx2), "textured.glb");
    assert_eq!(textured.textures.len(), 1, "warnings: {:?}", textured.warnings);
    assert_eq!((textured.textures[0].width, textured.textures[0].height), (64, 64));
    assert!(textured.warnings.iter().all(|w| !w.contains("Basis")), "{:?}", textured.warnings);
    let (_, plain) = shot(None, "plain.glb");
    let luma = |v: &[u8]| v.chunks(3).map(|p| 0.299 * p[0] as f64 + 0.587 * p[1] as f64 + 0.114 * p[2] as f64).collect::<Vec<_>>();
    let sd = |v: &[f64]| {
        let m = v.iter().sum::<f64>() / v.len() as f64;
        (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / v.len() as f64).sqrt()
    };
    let (tex_sd, plain_sd) = (sd(&luma(&rgb)), sd(&luma(&plain)));
    assert!(tex_sd > 8.0 && plain_sd < 2.0, "textured luminance sd {tex_sd}, untextured {plain_sd}");
    // The rendered colour is the texture's, up to shading: the same channel ratios as the decoded texture.
    let mean = |v: &[u8], stride: usize| (0..3).map(|c| v.chunks(stride).map(|p| p[c] as f64).sum::<f64>() / (v.len() / stride) as f64).collect::<Vec<_>>();
    let (m_r, m_t) = (mean(&rgb, 3), mean(&textured.textures[0].rgba, 4));
    for c in [0, 2] {
        let (a, b) = (m_r[c] / m_r[1], m_t[c] / m_t[1]);
        assert!((a - b).abs() / b < 0.12, "channel {c}/green: rendered {a:.3}, texture {b:.3}");
    }
}
