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
