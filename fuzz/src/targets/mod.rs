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
use std::path::{Path, PathBuf};

mod datasets;
mod scenes;

pub use datasets::first_episodes;
use datasets::{Episodes, EpisodesText, NavmeshFile, ProfileToml};
pub use scenes::trim_furniture;
use scenes::{Glb, Gltf, HomeXml, Mtl, Obj, SemanticJson, SemanticTxt, Urdf};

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
