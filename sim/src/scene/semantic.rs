//! Semantic layer: instances and regions.
use super::{Aabb, Scene, SceneError};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// One annotated object.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Instance {
    /// Semantic id as rendered into the instance buffer (never 0).
    pub id: u32,
    /// Project category (e.g. `chair`, `tv_monitor`), mapped from `raw_category`.
    pub category: String,
    /// The category name as the source file gives it.
    pub raw_category: String,
    /// Unique name, Habitat style `<category>_<id>`.
    pub name: String,
    /// Region (room) id, if known.
    pub region: Option<u32>,
    pub aabb: Aabb,
    /// Optional intrinsic attributes (e.g. `color`, `material`).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub attributes: BTreeMap<String, String>,
}

/// A room or region.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Region {
    pub id: u32,
    /// Room name or category (e.g. `kitchen`); empty when the source has none (HM3D).
    pub name: String,
    pub aabb: Option<Aabb>,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SemanticScene {
    pub instances: Vec<Instance>,
    pub regions: Vec<Region>,
}

impl SemanticScene {
    pub fn instance(&self, id: u32) -> Option<&Instance> {
        self.instances.iter().find(|i| i.id == id)
    }
    pub fn region(&self, id: u32) -> Option<&Region> {
        self.regions.iter().find(|r| r.id == id)
    }
    /// Instance counts by project category.
    pub fn counts_by_category(&self) -> BTreeMap<String, usize> {
        let mut m = BTreeMap::new();
        for i in &self.instances {
            *m.entry(i.category.clone()).or_insert(0) += 1;
        }
        m
    }
}

/// Attach semantics found beside `path`:
/// - mcnav's own `NAME.semantic.json` (a serialised [`SemanticScene`]; ids already on the vertices), or
/// - HM3D's `NAME.semantic.txt` + `NAME.semantic.glb` (ids from the texture-painted semantic mesh).
///
/// `frame` is the stage's frame, which the semantic glb shares.
pub(super) fn attach(scene: &mut Scene, path: &Path, frame: super::AssetFrame) -> Result<(), SceneError> {
    let stem = super::scene_name(path);
    let json = path.with_file_name(format!("{stem}.semantic.json"));
    let txt = path.with_file_name(format!("{stem}.semantic.txt"));
    if json.is_file() {
        let text = api::fsutil::read_text_capped(&json, api::fsutil::MAX_TEXT_BYTES).map_err(|e| SceneError::new(&json, e))?;
        scene.semantics = serde_json::from_str(&text)
            .map_err(|e| SceneError::new(&json, format!("invalid semantic JSON at line {}, column {}: {e}", e.line(), e.column())))?;
        let mut seen = std::collections::BTreeMap::new();
        for i in &scene.semantics.instances {
            if i.id == super::NO_INSTANCE {
                return Err(SceneError::new(&json, format!("instance '{}' has id 0 (reserved for 'no instance')", i.name)));
            }
            if let Some(first) = seen.insert(i.id, i.name.clone()) {
                return Err(SceneError::new(&json, format!("instance id {} is used twice ('{first}' and '{}'); ids must be unique", i.id, i.name)));
            }
            let (lo, hi) = (i.aabb.min, i.aabb.max);
            // (The empty box, min +∞ and max −∞, marks an instance without geometry and is fine.)
            if lo.is_finite() && hi.is_finite() && i.aabb.is_empty() {
                return Err(SceneError::new(&json, format!("instance {} ('{}'): its box is inverted (min {lo} > max {hi} on some axis)", i.id, i.name)));
            }
        }
    } else if txt.is_file() {
        let sem_glb = path.with_file_name(format!("{stem}.semantic.glb"));
        super::hm3d::attach(scene, &txt, &sem_glb, frame)?;
    }
    Ok(())
}

/// Attach semantics where a scene-dataset config puts them ([`super::dataset_config::StageFiles`]). A config
/// that names a descriptor which does not exist loads the scene without semantics and says so in the warnings
/// (habitat-sim does the same); without a descriptor the sibling rules of [`attach`] apply.
pub(super) fn attach_configured(scene: &mut Scene, stage: &super::dataset_config::StageFiles) -> Result<(), SceneError> {
    match &stage.semantic_descriptor {
        Some(txt) if txt.is_file() => {
            let sem_glb = stage.semantic_asset.clone().unwrap_or_else(|| txt.with_file_name(format!("{}.semantic.glb", scene.name)));
            super::hm3d::attach(scene, txt, &sem_glb, stage.frame)
        }
        Some(txt) => {
            scene.warnings.push(format!("{} not found (named by the scene dataset config): no semantics", txt.display()));
            Ok(())
        }
        None => attach(scene, &scene.source.clone(), stage.frame),
    }
}
