//! Which Detour navmesh a scene uses: a sibling `.navmesh` file (as habitat-lab ≤ 0.2.3 loads HM3D's shipped
//! `*.basis.navmesh`), or one baked for the body (habitat-lab ≥ 0.2.5's `default_agent_navmesh`), kept in a
//! cache folder in the same `.navmesh` format.

use super::{read_navmesh_file, write_navmesh_file, PathFinder, RecastSettings};
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};

/// `navmesh.source`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum NavmeshSource {
    /// Bake for the body (habitat-lab's `default_agent_navmesh = True`), ignoring any file beside the scene.
    #[default]
    Rebuild,
    /// Use the scene's sibling `NAME.navmesh` / `NAME.basis.navmesh` as it is, whatever body it was baked for;
    /// bake for the body when there is none.
    File,
}

/// The profile's `[navmesh]` table.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NavmeshConfig {
    pub source: NavmeshSource,
    /// habitat-sim's bake settings. `agent_radius`, `agent_height` and `agent_max_climb` come from the body
    /// (`body.radius_m`, `height_m`, `max_climb_m`) and must not be set here.
    pub settings: RecastSettings,
}

impl NavmeshConfig {
    pub fn validate(&self) -> Result<(), String> {
        let d = RecastSettings::default();
        for (name, v, dv, body) in [
            ("agent_radius", self.settings.agent_radius, d.agent_radius, "radius_m"),
            ("agent_height", self.settings.agent_height, d.agent_height, "height_m"),
            ("agent_max_climb", self.settings.agent_max_climb, d.agent_max_climb, "max_climb_m"),
        ] {
            if v != dv {
                return Err(format!("navmesh.settings.{name} is taken from the body: set body.{body} instead"));
            }
        }
        self.settings.validate()
    }

    /// The bake settings for a body.
    pub fn for_body(&self, radius_m: f32, height_m: f32, max_climb_m: f32) -> RecastSettings {
        RecastSettings { agent_radius: radius_m, agent_height: height_m, agent_max_climb: max_climb_m, ..self.settings.clone() }
    }
}

/// Where a simulator's navmesh came from (logged when the runner loads a scene).
#[derive(Clone, Debug, PartialEq)]
pub enum NavmeshOrigin {
    /// Read from the scene's sibling file.
    File(PathBuf),
    /// Read from the bake cache.
    Cache(PathBuf),
    /// Baked now.
    Baked,
}

impl std::fmt::Display for NavmeshOrigin {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            NavmeshOrigin::File(p) => write!(f, "file {}", p.display()),
            NavmeshOrigin::Cache(p) => write!(f, "cache {}", p.display()),
            NavmeshOrigin::Baked => write!(f, "baked"),
        }
    }
}

/// The `.navmesh` files that may sit beside a scene: `NAME.navmesh` and `NAME.basis.navmesh`, with NAME the
/// scene file's name less its extension and any `.basis` (HM3D: `TEEsavR23oF.basis.glb` →
/// `TEEsavR23oF.basis.navmesh`).
pub fn sibling_navmeshes(scene: &Path) -> Vec<PathBuf> {
    let Some(name) = scene.file_name().and_then(|n| n.to_str()) else { return Vec::new() };
    let stem = name.rsplit_once('.').map_or(name, |(s, _)| s);
    let base = stem.strip_suffix(".basis").unwrap_or(stem);
    [format!("{base}.basis.navmesh"), format!("{base}.navmesh")].iter().map(|n| scene.with_file_name(n)).collect()
}

fn cache_key(geometry_hash: &str, s: &RecastSettings) -> String {
    let mut h = Sha256::new();
    h.update(b"detour-1.6.0 ");
    h.update(geometry_hash.as_bytes());
    h.update(serde_json::to_string(s).unwrap_or_default().as_bytes());
    h.finalize().iter().take(12).map(|b| format!("{b:02x}")).collect()
}

impl PathFinder {
    /// The navmesh for a scene and body: the sibling file when `cfg.source` is `file` and one exists, else the
    /// cached bake for these settings in `cache_dir`, else a fresh bake (written to the cache). A sibling file
    /// that cannot be read is an error naming it; a damaged cache file is rebaked and overwritten.
    pub fn for_scene(
        scene: &crate::scene::Scene,
        cfg: &NavmeshConfig,
        settings: &RecastSettings,
        cache_dir: Option<&Path>,
    ) -> Result<(PathFinder, NavmeshOrigin), String> {
        settings.validate()?;
        if cfg.source == NavmeshSource::File {
            if let Some(p) = sibling_navmeshes(&scene.source).into_iter().find(|p| p.is_file()) {
                let pf = read_navmesh_file(&p)?;
                if !pf.settings().same_bake(settings) {
                    log::info!("{}: baked with other settings than this body's; used as it is (navmesh.source = \"file\")", p.display());
                }
                return Ok((pf, NavmeshOrigin::File(p)));
            }
        }
        let key = cache_key(&scene.geometry_hash(), settings);
        let cached = cache_dir.map(|d| d.join(format!("{key}.navmesh")));
        if let Some(path) = cached.as_ref().filter(|p| p.is_file()) {
            match read_navmesh_file(path) {
                Ok(pf) if pf.settings() == settings => return Ok((pf, NavmeshOrigin::Cache(path.clone()))),
                Ok(_) => log::warn!("{}: baked with other settings than its name says; rebaking", path.display()),
                Err(e) => log::warn!("{e}; rebaking"),
            }
        }
        let tris: Vec<_> = scene.triangles().collect();
        let pf = PathFinder::build(&tris, settings).map_err(|e| format!("{}: navmesh bake: {e}", scene.source.display()))?;
        if let (Some(dir), Some(path)) = (cache_dir, cached) {
            if let Err(e) = std::fs::create_dir_all(dir).map_err(|e| e.to_string()).and_then(|_| write_navmesh_file(&pf, &path)) {
                log::warn!("navmesh cache not written to {}: {e}", dir.display());
            }
        }
        Ok((pf, NavmeshOrigin::Baked))
    }
}
