//! The fuzz targets: one per loader, each with its real seed files and the public entry point a user's input
//! goes through (a file on disk, read by the same function `mcnav` calls).
//!
//! | target | loader | seeds |
//! |---|---|---|
//! | `glb` | `sim::scene::load` (binary glTF) + navmesh extent check and bake | assimp's glTF2 test GLBs |
//! | `gltf` | `sim::scene::load` (JSON glTF with buffers beside it) | assimp's glTF-Asset-Generator files |
//! | `obj` | `sim::scene::load` (OBJ, with the MTLs beside it) | assimp's OBJ test models |
//! | `mtl` | the OBJ loader's material library | assimp's MTLs, `scenes/synthetic_flat` |
//! | `semantic-json` | `NAME.semantic.json` beside a scene | the bundled homes' files |
//! | `semantic-txt` | HM3D `semantic.txt` | the HM3D format's lines (habitat-sim) |
//! | `home-xml` | Sweet Home 3D `Home.xml` import | Debian's example homes (furniture trimmed to a few pieces) |
//! | `sh3d` | `.sh3d` archive import | the same homes, zipped as `.sh3d` |
//! | `urdf` | `BodySpec::from_urdf` | `fuzz/seeds/urdf/` |
//! | `episodes` | `bench::task::Dataset::load` (`json.gz`) | the Habitat ON v1/v2 and IIN v3 files (first episodes), the bundled ON/IIN sets |
//! | `episodes-text` | the TN `*_text.json.gz` beside a split | the bundled TN set |
//! | `navmesh` | `NavMesh::read_cache_file` + queries | a bundled home's baked navmesh |
//! | `profile` | `bench::task::Profile::resolve` + the agent's config checks | the bundled profiles |

use crate::mutate::{Kind, Mutator};
use std::io::{Read, Write};
use std::path::{Path, PathBuf};

/// Where the real seed data lives.
#[derive(Clone, Debug)]
pub struct Env {
    /// The repository (bundled scenes, episodes, profiles, `fuzz/seeds`).
    pub repo: PathBuf,
    /// `../shared` (the Habitat episode files).
    pub shared: PathBuf,
    /// assimp's test models (`assimp-testmodels`).
    pub assimp: PathBuf,
    /// Sweet Home 3D's jar (`sweethome3d`).
    pub sh3d_jar: PathBuf,
}

/// A fuzz target.
pub trait Target {
    fn name(&self) -> &'static str;
    fn kind(&self) -> Kind;
    /// The input's file name in the work folder (kept there when the process dies on it).
    fn input_name(&self) -> &'static str;
    /// Lay out the work folder `dir` (files the input sits beside) and return the seeds (label, bytes).
    fn setup(&mut self, env: &Env, dir: &Path) -> Result<Vec<(String, Vec<u8>)>, String>;
    /// The file's bytes from a mutated seed (compress, archive, fix a checksum); most targets write it as is.
    fn encode(&self, _m: &mut Mutator, v: Vec<u8>) -> Vec<u8> {
        v
    }
    /// Run the loader on the input file `path` (already written). `Err`: a clean refusal, as a user sees it.
    fn exec(&mut self, path: &Path) -> Result<(), String>;
}

/// Every target, in the order `mcnav-fuzz run` takes them.
pub fn all() -> Vec<Box<dyn Target>> {
    vec![
        Box::new(Glb),
        Box::new(Gltf),
        Box::new(Obj),
        Box::new(Mtl),
        Box::new(SemanticJson),
        Box::new(SemanticTxt),
        Box::new(HomeXml { zipped: false }),
        Box::new(HomeXml { zipped: true }),
        Box::new(Urdf),
        Box::new(Episodes),
        Box::new(EpisodesText),
        Box::new(NavmeshFile { settings: coarse() }),
        Box::new(ProfileToml),
    ]
}

/// A target by name; also the self-test targets that prove the harness catches panics, aborts and allocations
/// past the memory cap.
pub fn by_name(name: &str) -> Option<Box<dyn Target>> {
    match name {
        "selftest-panic" => Some(Box::new(SelfTest { mode: SelfTestMode::Panic })),
        "selftest-abort" => Some(Box::new(SelfTest { mode: SelfTestMode::Abort })),
        "selftest-alloc" => Some(Box::new(SelfTest { mode: SelfTestMode::Alloc })),
        _ => all().into_iter().find(|t| t.name() == name),
    }
}

fn read(p: &Path) -> Result<Vec<u8>, String> {
    std::fs::read(p).map_err(|e| format!("{}: {e}", p.display()))
}

fn write(p: &Path, bytes: &[u8]) -> Result<(), String> {
    std::fs::write(p, bytes).map_err(|e| format!("{}: {e}", p.display()))
}

/// Files in `dir` whose names end with one of `exts` and are at most `max_bytes` long, sorted.
fn files(dir: &Path, exts: &[&str], max_bytes: u64) -> Result<Vec<PathBuf>, String> {
    let rd = std::fs::read_dir(dir).map_err(|e| format!("{}: {e} (install the package that provides it)", dir.display()))?;
    let mut v: Vec<PathBuf> = rd
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.is_file() && exts.iter().any(|x| p.to_string_lossy().to_ascii_lowercase().ends_with(x)))
        .filter(|p| p.metadata().map(|m| m.len() <= max_bytes).unwrap_or(false))
        .collect();
    v.sort();
    Ok(v)
}

fn seeds_of(paths: &[PathBuf]) -> Result<Vec<(String, Vec<u8>)>, String> {
    paths.iter().map(|p| Ok((p.display().to_string(), read(p)?))).collect()
}

/// Copy every file of `from` whose name ends with one of `exts` into `dir` (first one wins on a name clash).
fn copy_beside(from: &Path, exts: &[&str], dir: &Path) -> Result<(), String> {
    for p in files(from, exts, u64::MAX)? {
        let to = dir.join(p.file_name().unwrap_or_default());
        if !to.exists() {
            std::fs::copy(&p, &to).map_err(|e| format!("{}: {e}", p.display()))?;
        }
    }
    Ok(())
}

/// Coarse navmesh settings: fast bakes, small cache files.
fn coarse() -> sim::nav::NavMeshSettings {
    sim::nav::NavMeshSettings { cell_size_m: 0.25, cell_height_m: 0.05, ..Default::default() }
}

/// What a loaded scene must survive: the extent check, and a coarse bake when it is small enough to be quick.
fn use_scene(scene: &sim::scene::Scene) -> Result<(), String> {
    let tris: Vec<[glam::Vec3; 3]> = scene.triangles().collect();
    let s = coarse();
    sim::nav::check_extent(&tris, &s)?;
    let size = scene.bounds().size();
    if tris.len() < 50_000 && size.x * size.z / (s.cell_size_m * s.cell_size_m) < 100_000.0 {
        let nm = sim::nav::NavMesh::build(&tris, &s)?;
        let _ = nm.area_m2(nm.main_island());
    }
    let _ = scene.semantics.counts_by_category();
    Ok(())
}

fn load_scene(path: &Path) -> Result<(), String> {
    let scene = sim::scene::load(path).map_err(|e| e.to_string())?;
    use_scene(&scene)
}

struct Glb;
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

struct Gltf;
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

struct Obj;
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

struct Mtl;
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

struct SemanticJson;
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

struct SemanticTxt;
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

struct HomeXml {
    zipped: bool,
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

struct Urdf;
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

/// A Habitat episode file's first `n` episodes, with only the goals they use (and at most 8 view points each).
pub fn first_episodes(json: &serde_json::Value, n: usize) -> serde_json::Value {
    let mut v = json.clone();
    let eps: Vec<serde_json::Value> = json["episodes"].as_array().map(|a| a.iter().take(n).cloned().collect()).unwrap_or_default();
    let trim_goal = |g: &mut serde_json::Value| {
        if let Some(vp) = g.get_mut("view_points").and_then(|x| x.as_array_mut()) {
            vp.truncate(8);
        }
        if let Some(ig) = g.get_mut("image_goals").and_then(|x| x.as_array_mut()) {
            ig.truncate(2);
        }
    };
    if let Some(map) = v.get_mut("goals_by_category").and_then(|g| g.as_object_mut()) {
        let used: Vec<String> = eps
            .iter()
            .map(|e| {
                let scene = e["scene_id"].as_str().unwrap_or("").rsplit('/').next().unwrap_or("").to_string();
                format!("{scene}_{}", e["object_category"].as_str().unwrap_or(""))
            })
            .collect();
        map.retain(|k, _| used.contains(k));
        for goals in map.values_mut().filter_map(|g| g.as_array_mut()) {
            goals.truncate(3);
            goals.iter_mut().for_each(trim_goal);
        }
    }
    if let Some(map) = v.get_mut("goals").and_then(|g| g.as_object_mut()) {
        // Instance goals are keyed `<scene stem>_<goal_object_id>`.
        let used: Vec<(String, String)> = eps
            .iter()
            .map(|e| {
                let base = e["scene_id"].as_str().unwrap_or("").rsplit('/').next().unwrap_or("");
                (base.split('.').next().unwrap_or("").to_string(), format!("_{}", e["goal_object_id"].as_str().unwrap_or("")))
            })
            .collect();
        map.retain(|k, _| used.iter().any(|(stem, id)| k.starts_with(stem.as_str()) && k.ends_with(id.as_str())));
        map.values_mut().for_each(trim_goal);
    }
    v["episodes"] = serde_json::Value::Array(eps);
    v
}

fn gunzip(p: &Path) -> Result<Vec<u8>, String> {
    let mut out = Vec::new();
    flate2::read::GzDecoder::new(std::fs::File::open(p).map_err(|e| format!("{}: {e}", p.display()))?)
        .read_to_end(&mut out)
        .map_err(|e| format!("{}: {e}", p.display()))?;
    Ok(out)
}

fn gzip_mutated(m: &mut Mutator, v: Vec<u8>) -> Vec<u8> {
    let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
    let _ = gz.write_all(&v);
    let mut out = gz.finish().unwrap_or(v);
    if m.chance(0.1) {
        let other = out.clone();
        out = m.mutate(&out, &other, Kind::Binary);
    }
    out
}

struct Episodes;
impl Target for Episodes {
    fn name(&self) -> &'static str {
        "episodes"
    }
    fn kind(&self) -> Kind {
        Kind::Text
    }
    fn input_name(&self) -> &'static str {
        "fuzz.json.gz"
    }
    fn setup(&mut self, env: &Env, _dir: &Path) -> Result<Vec<(String, Vec<u8>)>, String> {
        let mut paths = Vec::new();
        let habitat = env.shared.join("data/habitat-episodes");
        for v in ["objectnav_hm3d_v1", "objectnav_hm3d_v2", "instance_imagenav_hm3d_v3"] {
            paths.extend(files(&habitat.join(v).join("val_mini/content"), &[".json.gz"], 1 << 30)?.into_iter().take(1));
        }
        for t in ["on", "iin"] {
            paths.extend(files(&env.repo.join("episodes").join(t).join("val/content"), &[".json.gz"], 1 << 30)?.into_iter().take(1));
        }
        let mut seeds = Vec::new();
        for p in paths {
            let v: serde_json::Value = serde_json::from_slice(&gunzip(&p)?).map_err(|e| format!("{}: {e}", p.display()))?;
            seeds.push((format!("{} (first 3 episodes)", p.display()), serde_json::to_vec_pretty(&first_episodes(&v, 3)).map_err(|e| e.to_string())?));
        }
        Ok(seeds)
    }
    fn encode(&self, m: &mut Mutator, v: Vec<u8>) -> Vec<u8> {
        gzip_mutated(m, v)
    }
    fn exec(&mut self, path: &Path) -> Result<(), String> {
        let ds = bench::task::Dataset::load(path).map_err(|e| e.to_string())?;
        for e in &ds.episodes {
            let _ = (e.goals.len(), e.goal_key());
        }
        Ok(())
    }
}

struct EpisodesText;
impl Target for EpisodesText {
    fn name(&self) -> &'static str {
        "episodes-text"
    }
    fn kind(&self) -> Kind {
        Kind::Text
    }
    fn input_name(&self) -> &'static str {
        "val/val_text.json.gz"
    }
    fn setup(&mut self, env: &Env, dir: &Path) -> Result<Vec<(String, Vec<u8>)>, String> {
        // The bundled TN split cut to its first content file's first 3 episodes (and their text goals).
        let src = env.repo.join("episodes/tn/val_mini");
        let to = dir.join("val");
        std::fs::create_dir_all(to.join("content")).map_err(|e| e.to_string())?;
        std::fs::copy(src.join("val_mini.json.gz"), to.join("val.json.gz")).map_err(|e| e.to_string())?;
        let content = files(&src.join("content"), &[".json.gz"], 1 << 30)?.into_iter().next().ok_or("episodes/tn/val_mini/content is empty")?;
        let v: serde_json::Value = serde_json::from_slice(&gunzip(&content)?).map_err(|e| format!("{}: {e}", content.display()))?;
        bench::task::dataset::write_json_gz(&to.join("content").join(content.file_name().unwrap_or_default()), &first_episodes(&v, 3))
            .map_err(|e| e.to_string())?;
        let keys: Vec<String> =
            bench::task::Dataset::load(&to.join("val.json.gz")).map_err(|e| e.to_string())?.episodes.iter().filter_map(|e| e.goal_key()).collect();
        let p = src.join("val_mini_text.json.gz");
        let mut v: serde_json::Value = serde_json::from_slice(&gunzip(&p)?).map_err(|e| format!("{}: {e}", p.display()))?;
        if let Some(m) = v.get_mut("attribute_data").and_then(|a| a.as_object_mut()) {
            m.retain(|k, _| keys.contains(k));
        }
        Ok(vec![(format!("{} (the 3 episodes' goals)", p.display()), serde_json::to_vec_pretty(&v).map_err(|e| e.to_string())?)])
    }
    fn encode(&self, m: &mut Mutator, v: Vec<u8>) -> Vec<u8> {
        gzip_mutated(m, v)
    }
    fn exec(&mut self, path: &Path) -> Result<(), String> {
        let ds = bench::task::Dataset::load(&path.with_file_name("val.json.gz")).map_err(|e| e.to_string())?;
        let _ = ds.text_goals.len();
        Ok(())
    }
}

struct NavmeshFile {
    settings: sim::nav::NavMeshSettings,
}
impl Target for NavmeshFile {
    fn name(&self) -> &'static str {
        "navmesh"
    }
    fn kind(&self) -> Kind {
        Kind::Binary
    }
    fn input_name(&self) -> &'static str {
        "scene.navcache"
    }
    fn setup(&mut self, env: &Env, dir: &Path) -> Result<Vec<(String, Vec<u8>)>, String> {
        let glb = env.repo.join("scenes/Studio/Studio.glb");
        let scene = sim::scene::load(&glb).map_err(|e| e.to_string())?;
        let cache = dir.join("bake");
        sim::nav::NavMesh::for_scene(&scene, &self.settings, Some(&cache))?;
        let file = files(&cache, &[".navcache"], u64::MAX)?.into_iter().next().ok_or("the bake wrote no cache file")?;
        Ok(vec![(format!("{} baked at cell size {} m", glb.display(), self.settings.cell_size_m), read(&file)?)])
    }
    fn encode(&self, m: &mut Mutator, mut v: Vec<u8>) -> Vec<u8> {
        // Mostly with a valid checksum, so the structure checks behind it are reached.
        if v.len() >= 40 && m.chance(0.9) {
            use sha2::Digest;
            let n = v.len() - 32;
            let sum = sha2::Sha256::digest(&v[..n]);
            v[n..].copy_from_slice(&sum);
        }
        v
    }
    fn exec(&mut self, path: &Path) -> Result<(), String> {
        let nm = sim::nav::NavMesh::read_cache_file(path, &self.settings)?;
        // Queries a loaded file must survive: seeded from the file's length so they vary.
        use rand::SeedableRng;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(nm.node_count() as u64);
        let island = nm.main_island();
        let _ = (nm.area_m2(None), nm.island_count());
        for _ in 0..3 {
            let (Some(a), Some(b)) = (nm.random_point(&mut rng, island), nm.random_point(&mut rng, None)) else { break };
            let _ = nm.geodesic_distance(a, &[b]);
            let _ = nm.shortest_path(a, &[b]);
            let _ = (nm.snap_point(b + glam::Vec3::new(0.3, 0.5, -0.2), island), nm.island_of(a), nm.is_navigable(b));
        }
        Ok(())
    }
}

struct ProfileToml;
impl Target for ProfileToml {
    fn name(&self) -> &'static str {
        "profile"
    }
    fn kind(&self) -> Kind {
        Kind::Text
    }
    fn input_name(&self) -> &'static str {
        "profile.toml"
    }
    fn setup(&mut self, env: &Env, _dir: &Path) -> Result<Vec<(String, Vec<u8>)>, String> {
        seeds_of(&files(&env.repo.join("bench/profiles"), &[".toml"], 1 << 20)?)
    }
    fn exec(&mut self, path: &Path) -> Result<(), String> {
        let p = bench::task::Profile::resolve(&path.to_string_lossy(), &[])?;
        let body = agent::registry::BodyParams { forward_step_m: p.body.forward_step_m, turn_deg: p.body.turn_deg, radius_m: p.body.radius_m };
        let _ = agent::registry::agent_config(&p.agent, body);
        let _ = agent::registry::mcnav_config(&p.agent, body);
        let _ = agent::registry::vlm_config(&p.agent);
        let _ = p.to_toml();
        Ok(())
    }
}

/// Self-tests of the harness: on any input that contains `nan`, panic, abort the process, or allocate and touch
/// 8 GiB (which the memory cap turns into an allocation-failure abort).
#[derive(Clone, Copy, PartialEq, Eq)]
enum SelfTestMode {
    Panic,
    Abort,
    Alloc,
}

struct SelfTest {
    mode: SelfTestMode,
}
impl Target for SelfTest {
    fn name(&self) -> &'static str {
        match self.mode {
            SelfTestMode::Panic => "selftest-panic",
            SelfTestMode::Abort => "selftest-abort",
            SelfTestMode::Alloc => "selftest-alloc",
        }
    }
    fn kind(&self) -> Kind {
        Kind::Text
    }
    fn input_name(&self) -> &'static str {
        "input.txt"
    }
    fn setup(&mut self, _env: &Env, _dir: &Path) -> Result<Vec<(String, Vec<u8>)>, String> {
        Ok(vec![("inline".into(), b"size 12 of 7\n".to_vec())])
    }
    fn exec(&mut self, path: &Path) -> Result<(), String> {
        let v = read(path)?;
        if v.windows(3).any(|w| w == b"nan") {
            match self.mode {
                SelfTestMode::Panic => panic!("selftest: nan in the input"),
                SelfTestMode::Abort => std::process::abort(),
                SelfTestMode::Alloc => {
                    let mut big = vec![0u8; 8 << 30];
                    big.iter_mut().step_by(4096).for_each(|b| *b = 1);
                    return Err(format!("allocated {} bytes", big.len()));
                }
            }
        }
        Ok(())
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

    #[test]
    fn first_episodes_keeps_the_goals_they_use() {
        let on = serde_json::json!({
            "episodes": [{"scene_id": "hm3d/x/ABC.basis.glb", "object_category": "bed"}, {"scene_id": "hm3d/x/ABC.basis.glb", "object_category": "sofa"}],
            "goals_by_category": {"ABC.basis.glb_bed": [{"view_points": [1, 2, 3, 4, 5, 6, 7, 8, 9, 10]}], "ABC.basis.glb_sofa": [], "ABC.basis.glb_tv": []}
        });
        let t = first_episodes(&on, 1);
        assert_eq!(t["episodes"].as_array().unwrap().len(), 1);
        let g = t["goals_by_category"].as_object().unwrap();
        assert_eq!(g.keys().collect::<Vec<_>>(), vec!["ABC.basis.glb_bed"]);
        assert_eq!(g["ABC.basis.glb_bed"][0]["view_points"].as_array().unwrap().len(), 8);
        let iin = serde_json::json!({
            "episodes": [{"scene_id": "hm3d/x/ABC.basis.glb", "goal_object_id": "7"}],
            "goals": {"ABC.basis.glb_7": {"image_goals": [1, 2, 3]}, "ABC.basis.glb_8": {}}
        });
        let g = first_episodes(&iin, 5)["goals"].as_object().unwrap().clone();
        assert_eq!(g.keys().collect::<Vec<_>>(), vec!["ABC.basis.glb_7"]);
        assert_eq!(g["ABC.basis.glb_7"]["image_goals"].as_array().unwrap().len(), 2);
    }
}
