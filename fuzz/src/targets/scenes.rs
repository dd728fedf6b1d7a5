//! The scene targets: meshes (GLB, glTF, OBJ, MTL), semantic annotations, Sweet Home 3D homes and URDF bodies.

use super::{copy_beside, files, load_scene, read, seeds_of, use_scene, write, Env, Target};
use crate::mutate::{Kind, Mutator};
use std::io::{Read, Write};
use std::path::Path;

pub(super) struct Glb;
impl Target for Glb {
    fn name(&self) -> &'static str {
        "glb"
    }
    fn kind(&self) -> Kind {
        Kind::Binary
    }
    fn input_name(&self) -> &'static str {
        "scene.glb"
    }
    fn setup(&mut self, env: &Env, _dir: &Path) -> Result<Vec<(String, Vec<u8>)>, String> {
        let mut paths = Vec::new();
        for d in ["BoxTextured-glTF-Binary", "BoxBadNormals-glTF-Binary", "BoxWithInfinites-glTF-Binary"] {
            paths.extend(files(&env.assimp.join("glTF2").join(d), &[".glb"], 64 << 10)?);
        }
        seeds_of(&paths)
    }
    fn exec(&mut self, path: &Path) -> Result<(), String> {
        load_scene(path)
    }
}

pub(super) struct Gltf;
impl Target for Gltf {
    fn name(&self) -> &'static str {
        "gltf"
    }
    fn kind(&self) -> Kind {
        Kind::Text
    }
    fn input_name(&self) -> &'static str {
        "scene.gltf"
    }
    fn setup(&mut self, env: &Env, dir: &Path) -> Result<Vec<(String, Vec<u8>)>, String> {
        let gen = env.assimp.join("glTF2/glTF-Asset-Generator");
        let mut paths = Vec::new();
        for d in [gen.join("Mesh_PrimitiveMode"), gen.join("Mesh_PrimitivesUV"), env.assimp.join("glTF2/BoxTextured-glTF")] {
            if d.is_dir() {
                copy_beside(&d, &[".bin", ".png", ".jpg"], dir)?;
                paths.extend(files(&d, &[".gltf"], 64 << 10)?);
            }
        }
        seeds_of(&paths)
    }
    fn exec(&mut self, path: &Path) -> Result<(), String> {
        load_scene(path)
    }
}

pub(super) struct Obj;
impl Target for Obj {
    fn name(&self) -> &'static str {
        "obj"
    }
    fn kind(&self) -> Kind {
        Kind::Text
    }
    fn input_name(&self) -> &'static str {
        "scene.obj"
    }
    fn setup(&mut self, env: &Env, dir: &Path) -> Result<Vec<(String, Vec<u8>)>, String> {
        let d = env.assimp.join("OBJ");
        copy_beside(&d, &[".mtl"], dir)?;
        seeds_of(&files(&d, &[".obj"], 16 << 10)?)
    }
    fn exec(&mut self, path: &Path) -> Result<(), String> {
        load_scene(path)
    }
}

pub(super) struct Mtl;
impl Target for Mtl {
    fn name(&self) -> &'static str {
        "mtl"
    }
    fn kind(&self) -> Kind {
        Kind::Text
    }
    fn input_name(&self) -> &'static str {
        "scene.mtl"
    }
    fn setup(&mut self, env: &Env, dir: &Path) -> Result<Vec<(String, Vec<u8>)>, String> {
        let d = env.assimp.join("OBJ");
        let obj = String::from_utf8_lossy(&read(&d.join("cube_usemtl.obj"))?).into_owned();
        let obj: String = obj.lines().map(|l| if l.starts_with("mtllib") { "mtllib scene.mtl".to_string() } else { l.to_string() } + "\n").collect();
        write(&dir.join("scene.obj"), obj.as_bytes())?;
        let mut paths = files(&d, &[".mtl"], 16 << 10)?;
        paths.push(env.repo.join("scenes/synthetic_flat/synthetic_flat.mtl"));
        seeds_of(&paths)
    }
    fn exec(&mut self, path: &Path) -> Result<(), String> {
        load_scene(&path.with_extension("obj"))
    }
}

pub(super) struct SemanticJson;
impl Target for SemanticJson {
    fn name(&self) -> &'static str {
        "semantic-json"
    }
    fn kind(&self) -> Kind {
        Kind::Text
    }
    fn input_name(&self) -> &'static str {
        "scene.semantic.json"
    }
    fn setup(&mut self, env: &Env, dir: &Path) -> Result<Vec<(String, Vec<u8>)>, String> {
        // A small furnished flat for the geometry; the input replaces its semantics file.
        let scene = sim::authoring::synth::furnished_flat(600, 0);
        sim::authoring::export::write_obj(&scene, &dir.join("scene.obj")).map_err(|e| e.to_string())?;
        let scenes = env.repo.join("scenes");
        seeds_of(&[scenes.join("synthetic_flat/synthetic_flat.semantic.json"), scenes.join("Studio/Studio.semantic.json")])
    }
    fn exec(&mut self, path: &Path) -> Result<(), String> {
        let scene = sim::scene::load(&path.with_file_name("scene.obj")).map_err(|e| e.to_string())?;
        for i in &scene.semantics.instances {
            let _ = scene.semantics.instance(i.id).map(|x| x.aabb.center());
            let _ = i.region.and_then(|r| scene.semantics.region(r));
        }
        use_scene(&scene)
    }
}

pub(super) struct SemanticTxt;
impl Target for SemanticTxt {
    fn name(&self) -> &'static str {
        "semantic-txt"
    }
    fn kind(&self) -> Kind {
        Kind::Text
    }
    fn input_name(&self) -> &'static str {
        "scene.semantic.txt"
    }
    fn setup(&mut self, env: &Env, _dir: &Path) -> Result<Vec<(String, Vec<u8>)>, String> {
        // habitat-sim's HM3DSemanticScene.cpp format; categories and regions as HM3D writes them (quoted, with
        // commas and spaces inside), ids and colours from the bundled Studio's instances.
        let sem = std::fs::read_to_string(env.repo.join("scenes/Studio/Studio.semantic.json")).map_err(|e| e.to_string())?;
        let v: serde_json::Value = serde_json::from_str(&sem).map_err(|e| e.to_string())?;
        let mut text = String::from("HM3D Semantic Annotations\n");
        for (k, i) in v["instances"].as_array().into_iter().flatten().enumerate() {
            let cat = i["raw_category"].as_str().or(i["category"].as_str()).unwrap_or("object");
            text += &format!("{},{:06X},\"{cat}\",{}\n", i["id"], (k as u32 * 0x2f1b3d) & 0xffffff, i["region"].as_i64().unwrap_or(-1));
        }
        Ok(vec![
            ("HM3D format (Studio's instances)".into(), text.into_bytes()),
            (
                "HM3D format (habitat-sim lines)".into(),
                b"HM3D Semantic Annotations\n1,C9C373,\"door\",0\n16,00FF00,\"bed, double\",3\n7,000000,\"unknown\",-1\n".to_vec(),
            ),
        ])
    }
    fn exec(&mut self, path: &Path) -> Result<(), String> {
        let text = api::fsutil::read_text_capped(path, api::fsutil::MAX_TEXT_BYTES)?;
        let objs = sim::scene::hm3d::parse_semantic_txt(path, &text).map_err(|e| e.to_string())?;
        for o in &objs {
            let _ = sim::scene::categories::project_category(&o.category);
        }
        Ok(())
    }
}

/// Keep at most `keep` furniture pieces, lights and doors or windows of a Home.xml (each loads a catalog
/// model, which makes an import slow); walls, rooms, levels, staircases (a piece with a
/// `staircaseCutOutShape`: the multi-level import cuts floors with it and lays a flight surface over it) and
/// the rest stay as they are.
pub fn trim_furniture(xml: &str, keep: usize) -> String {
    let mut out = String::with_capacity(xml.len());
    let mut counts = std::collections::BTreeMap::new();
    let mut skipping: Option<&str> = None;
    for line in xml.lines() {
        let t = line.trim_start();
        if let Some(tag) = skipping {
            if t.starts_with(&format!("</{tag}>")) {
                skipping = None;
            }
            continue;
        }
        let staircase = t.contains("staircaseCutOutShape=");
        if let Some(tag) = ["pieceOfFurniture", "light", "doorOrWindow"].into_iter().find(|tag| !staircase && t.starts_with(&format!("<{tag} "))) {
            let n = counts.entry(tag).or_insert(0usize);
            *n += 1;
            if *n > keep {
                if !t.trim_end().ends_with("/>") {
                    skipping = Some(tag);
                }
                continue;
            }
        }
        out.push_str(line);
        out.push('\n');
    }
    out
}

pub(super) struct HomeXml {
    pub(super) zipped: bool,
}
impl Target for HomeXml {
    fn name(&self) -> &'static str {
        if self.zipped {
            "sh3d"
        } else {
            "home-xml"
        }
    }
    fn kind(&self) -> Kind {
        Kind::Text
    }
    fn input_name(&self) -> &'static str {
        if self.zipped {
            "home.sh3d"
        } else {
            "Home.xml"
        }
    }
    fn setup(&mut self, env: &Env, _dir: &Path) -> Result<Vec<(String, Vec<u8>)>, String> {
        let f = std::fs::File::open(&env.sh3d_jar).map_err(|e| format!("{}: {e} (apt-get install sweethome3d)", env.sh3d_jar.display()))?;
        let mut jar = zip::ZipArchive::new(f).map_err(|e| format!("{}: {e}", env.sh3d_jar.display()))?;
        let prefix = format!("{}/", sim::authoring::sh3d::archive::EXAMPLES_DIR);
        let mut names: Vec<String> = jar.file_names().filter(|n| n.starts_with(&prefix) && n.ends_with(".xml")).map(String::from).collect();
        names.sort();
        let mut seeds = Vec::new();
        for n in names {
            let mut s = String::new();
            jar.by_name(&n).map_err(|e| e.to_string())?.read_to_string(&mut s).map_err(|e| format!("{n}: {e}"))?;
            seeds.push((format!("{}!/{n} (furniture trimmed to 2 of each kind)", env.sh3d_jar.display()), trim_furniture(&s, 2).into_bytes()));
        }
        Ok(seeds)
    }
    fn encode(&self, m: &mut Mutator, v: Vec<u8>) -> Vec<u8> {
        if !self.zipped {
            return v;
        }
        let mut buf = std::io::Cursor::new(Vec::new());
        let mut z = zip::ZipWriter::new(&mut buf);
        // Deflated as Sweet Home 3D writes them, or stored (so byte edits of the archive reach the XML too).
        let method = if m.chance(0.5) { zip::CompressionMethod::Deflated } else { zip::CompressionMethod::Stored };
        let opts = zip::write::SimpleFileOptions::default().compression_method(method);
        let ok = z.start_file("Home.xml", opts).is_ok() && z.write_all(&v).is_ok();
        let _ = z.finish();
        let mut out = if ok { buf.into_inner() } else { v };
        // Sometimes the archive itself is damaged.
        if m.chance(0.1) && !out.is_empty() {
            let other = out.clone();
            out = m.mutate(&out, &other, Kind::Binary);
        }
        out
    }
    fn exec(&mut self, path: &Path) -> Result<(), String> {
        // Every level at once, as `mcnav scenes import` does: staircase cut-outs, flight surfaces and the
        // per-level rooms are fuzzed with the rest.
        let opts = sim::authoring::sh3d::ImportOptions { open_doors: false, ..Default::default() };
        let imported = sim::authoring::sh3d::import(&path.to_string_lossy(), &opts).map_err(|e| e.to_string())?;
        let _ = imported.scene.triangle_count();
        sim::scene::check_finite(&imported.scene)
    }
}

pub(super) struct Urdf;
impl Target for Urdf {
    fn name(&self) -> &'static str {
        "urdf"
    }
    fn kind(&self) -> Kind {
        Kind::Text
    }
    fn input_name(&self) -> &'static str {
        "robot.urdf"
    }
    fn setup(&mut self, env: &Env, dir: &Path) -> Result<Vec<(String, Vec<u8>)>, String> {
        let d = env.repo.join("fuzz/seeds/urdf");
        copy_beside(&d, &[".obj", ".stl"], dir)?;
        seeds_of(&files(&d, &[".urdf"], 1 << 20)?)
    }
    fn exec(&mut self, path: &Path) -> Result<(), String> {
        let text = std::fs::read_to_string(path).unwrap_or_default();
        // The camera link: the last link the file names (a missing one is a refusal too, but a shallow one).
        let link = text.rsplit("<link name=\"").next().and_then(|s| s.split('"').next()).unwrap_or("camera").to_string();
        let (spec, _pos, _pitch) = sim::body::BodySpec::from_urdf(path, &link).map_err(|e| e.to_string())?;
        spec.validate()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn furniture_is_trimmed_and_the_rest_kept() {
        let xml = "<home>\n  <wall id='w1'/>\n  <pieceOfFurniture name='a'/>\n  <pieceOfFurniture name='b'>\n    <property name='x'/>\n  </pieceOfFurniture>\n  <pieceOfFurniture name='c'/>\n  <doorOrWindow name='d'/>\n  <room id='r'/>\n</home>\n";
        let t = trim_furniture(xml, 1);
        assert!(t.contains("name='a'") && !t.contains("name='b'") && !t.contains("property") && !t.contains("name='c'"), "{t}");
        assert!(t.contains("wall") && t.contains("doorOrWindow") && t.contains("room") && t.ends_with("</home>\n"), "{t}");
    }

    #[test]
    fn staircases_survive_the_trim() {
        let xml = "<home>\n  <pieceOfFurniture name='a'/>\n  <pieceOfFurniture name='b'/>\n  <pieceOfFurniture name='s' staircaseCutOutShape='M0,0 L1,0 L1,1 z'/>\n</home>\n";
        let t = trim_furniture(xml, 1);
        assert!(t.contains("name='a'") && !t.contains("name='b'") && t.contains("staircaseCutOutShape"), "{t}");
    }
}
