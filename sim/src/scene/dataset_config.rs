//! habitat-sim scene-dataset configs (`*.scene_dataset_config.json`), the part that decides how a stage asset
//! loads: its frame (`up`, `front`, `origin`) and where its semantics live (`semantic_asset`,
//! `semantic_descriptor_filename`, `has_semantic_textures`).
//!
//! HM3D's `hm3d_annotated_basis.scene_dataset_config.json` gives, as stage `default_attributes`,
//! `up: [0,0,1]`, `front: [0,1,0]`, `origin: [0,0,0]`, `semantic_asset:
//! "%%CONFIG_NAME_AS_ASSET_FILENAME%%.semantic.glb"` and `semantic_descriptor_filename:
//! "%%CONFIG_NAME_AS_ASSET_FILENAME%%.semantic.txt"` (habitat-reference §3). The tag expands to the stage's name
//! (its file name without `.glb` / `.basis.glb`, see [`super::scene_name`]), and relative file names are taken
//! from the stage asset's folder, as habitat-sim does for `TEEsavR23oF.basis.glb` →
//! `TEEsavR23oF.semantic.glb` beside it. Per-stage `configs` entries and the other sections (objects, lights,
//! navmeshes) do not change what mcnav loads and are ignored.

use super::SceneError;
use glam::{Mat4, Vec3};
use serde_json::Value;
use std::path::{Path, PathBuf};

/// The placeholder habitat-sim replaces with the stage's name.
pub const NAME_TAG: &str = "%%CONFIG_NAME_AS_ASSET_FILENAME%%";

/// How an asset's own axes map to the world (Habitat: Y up, −Z front): the asset's `up` goes to +Y and its
/// `front` to −Z, then `origin` (in asset units) is subtracted first, as habitat-sim's stage attributes do.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AssetFrame {
    pub up: Vec3,
    pub front: Vec3,
    pub origin: Vec3,
}

impl AssetFrame {
    /// glTF's own convention (and habitat's world): no change.
    pub const Y_UP: AssetFrame = AssetFrame { up: Vec3::Y, front: Vec3::NEG_Z, origin: Vec3::ZERO };
    /// HM3D's stage frame (and habitat-sim's default for any `.glb` stage): Z up, +Y front, so
    /// world = (x, z, −y) of a file vertex.
    pub const HM3D: AssetFrame = AssetFrame { up: Vec3::Z, front: Vec3::Y, origin: Vec3::ZERO };

    /// A frame from `up` and `front`; they must be non-zero and perpendicular.
    pub fn new(up: Vec3, front: Vec3, origin: Vec3) -> Result<AssetFrame, String> {
        let (u, f) = (up.normalize_or_zero(), front.normalize_or_zero());
        if u == Vec3::ZERO || f == Vec3::ZERO {
            return Err(format!("up {up:?} and front {front:?} must be non-zero"));
        }
        if u.dot(f).abs() > 1e-4 {
            return Err(format!("up {up:?} and front {front:?} must be perpendicular"));
        }
        Ok(AssetFrame { up: u, front: f, origin })
    }

    /// The asset → world transform.
    pub fn matrix(&self) -> Mat4 {
        // Right-handed bases: right = front × up in both frames.
        let (wf, wu) = (Vec3::NEG_Z, Vec3::Y);
        let world = glam::Mat3::from_cols(wf.cross(wu), wu, wf);
        let asset = glam::Mat3::from_cols(self.front.cross(self.up), self.up, self.front);
        Mat4::from_mat3(world * asset.transpose()) * Mat4::from_translation(-self.origin)
    }

    pub fn is_identity(&self) -> bool {
        self.matrix().abs_diff_eq(Mat4::IDENTITY, 1e-6)
    }
}

/// Stage defaults of a scene-dataset config.
#[derive(Clone, Debug, PartialEq)]
pub struct StageDefaults {
    pub frame: AssetFrame,
    /// Semantic mesh file name pattern (may contain [`NAME_TAG`]).
    pub semantic_asset: Option<String>,
    /// `semantic.txt` file name pattern (may contain [`NAME_TAG`]).
    pub semantic_descriptor: Option<String>,
    pub has_semantic_textures: bool,
}

/// A parsed `*.scene_dataset_config.json`.
#[derive(Clone, Debug, PartialEq)]
pub struct SceneDatasetConfig {
    pub path: PathBuf,
    pub stage: StageDefaults,
    /// `stages.paths[".glb"]`: stage globs relative to the config's folder (e.g. `val/*/*.basis.glb`).
    pub stage_globs: Vec<String>,
}

/// Where one stage's files are, after applying a config.
#[derive(Clone, Debug, PartialEq)]
pub struct StageFiles {
    pub frame: AssetFrame,
    pub semantic_descriptor: Option<PathBuf>,
    pub semantic_asset: Option<PathBuf>,
}

impl SceneDatasetConfig {
    pub fn load(path: &Path) -> Result<SceneDatasetConfig, SceneError> {
        let text = api::fsutil::read_text_capped(path, api::fsutil::MAX_TEXT_BYTES)
            .map_err(|e| SceneError::new(path, format!("cannot read scene dataset config: {e}")))?;
        Self::parse(path, &text)
    }

    pub fn parse(path: &Path, text: &str) -> Result<SceneDatasetConfig, SceneError> {
        let err = |m: String| SceneError::new(path, m);
        let root: Value = serde_json::from_str(text).map_err(|e| err(format!("invalid JSON at line {}, column {}: {e}", e.line(), e.column())))?;
        let root = root.as_object().ok_or_else(|| err("expected a JSON object at the top level".into()))?;
        let stages = match root.get("stages") {
            None => None,
            Some(Value::Object(s)) => Some(s),
            Some(_) => return Err(err("'stages' must be an object".into())),
        };
        let defaults = match stages.and_then(|s| s.get("default_attributes")) {
            None => None,
            Some(Value::Object(d)) => Some(d),
            Some(_) => return Err(err("'stages.default_attributes' must be an object".into())),
        };
        let vec3 = |key: &str, default: Vec3| -> Result<Vec3, SceneError> {
            match defaults.and_then(|d| d.get(key)) {
                None => Ok(default),
                Some(v) => {
                    let a: Option<Vec<f32>> = v.as_array().and_then(|a| a.iter().map(|x| x.as_f64().map(|f| f as f32)).collect());
                    match a.as_deref() {
                        Some([x, y, z]) if x.is_finite() && y.is_finite() && z.is_finite() => Ok(Vec3::new(*x, *y, *z)),
                        _ => Err(err(format!("'stages.default_attributes.{key}' must be an array of 3 numbers, got {v}"))),
                    }
                }
            }
        };
        let string = |key: &str| -> Result<Option<String>, SceneError> {
            match defaults.and_then(|d| d.get(key)) {
                None => Ok(None),
                Some(Value::String(s)) if !s.is_empty() => Ok(Some(s.clone())),
                Some(Value::String(_)) => Ok(None),
                Some(v) => Err(err(format!("'stages.default_attributes.{key}' must be a string, got {v}"))),
            }
        };
        // habitat-sim's defaults when a config leaves them out: Y up, −Z front.
        let up = vec3("up", Vec3::Y)?;
        let front = vec3("front", Vec3::NEG_Z)?;
        let origin = vec3("origin", Vec3::ZERO)?;
        let frame = AssetFrame::new(up, front, origin).map_err(|m| err(format!("stages.default_attributes: {m}")))?;
        let has_semantic_textures = match defaults.and_then(|d| d.get("has_semantic_textures")) {
            None => false,
            Some(Value::Bool(b)) => *b,
            Some(v) => return Err(err(format!("'stages.default_attributes.has_semantic_textures' must be true or false, got {v}"))),
        };
        let stage = StageDefaults {
            frame,
            semantic_asset: string("semantic_asset")?,
            semantic_descriptor: string("semantic_descriptor_filename")?,
            has_semantic_textures,
        };
        let stage_globs = match stages.and_then(|s| s.get("paths")).and_then(|p| p.get(".glb")) {
            None => Vec::new(),
            Some(Value::Array(a)) => a
                .iter()
                .map(|g| g.as_str().map(str::to_string).ok_or_else(|| err(format!("'stages.paths[\".glb\"]' entries must be strings, got {g}"))))
                .collect::<Result<_, _>>()?,
            Some(v) => return Err(err(format!("'stages.paths[\".glb\"]' must be an array, got {v}"))),
        };
        Ok(SceneDatasetConfig { path: path.to_path_buf(), stage, stage_globs })
    }

    /// The files and frame the config gives the stage asset at `asset`.
    pub fn stage_files(&self, asset: &Path) -> StageFiles {
        let name = super::scene_name(asset);
        let dir = asset.parent().unwrap_or(Path::new(""));
        let resolve = |pattern: &Option<String>| pattern.as_ref().map(|p| dir.join(p.replace(NAME_TAG, &name)));
        StageFiles {
            frame: self.stage.frame,
            semantic_descriptor: resolve(&self.stage.semantic_descriptor),
            semantic_asset: resolve(&self.stage.semantic_asset),
        }
    }

    /// Whether `asset` is one of the stages the config lists (`stages.paths[".glb"]`, globs with `*` and `?`
    /// relative to the config's folder).
    pub fn lists(&self, asset: &Path) -> bool {
        let base = self.path.parent().unwrap_or(Path::new(""));
        let Ok(rel) = asset.strip_prefix(base) else { return false };
        let rel = rel.to_string_lossy().replace('\\', "/");
        self.stage_globs.iter().any(|g| glob_match(g.trim_start_matches("./"), &rel))
    }
}

/// `*` matches within one path component, `?` one character (habitat-sim's stage globs).
fn glob_match(pattern: &str, text: &str) -> bool {
    let (p, t): (Vec<char>, Vec<char>) = (pattern.chars().collect(), text.chars().collect());
    fn go(p: &[char], t: &[char]) -> bool {
        match p.first() {
            None => t.is_empty(),
            Some('*') => (0..=t.len()).take_while(|&k| k == 0 || t[k - 1] != '/').any(|k| go(&p[1..], &t[k..])),
            Some('?') => !t.is_empty() && t[0] != '/' && go(&p[1..], &t[1..]),
            Some(c) => t.first() == Some(c) && go(&p[1..], &t[1..]),
        }
    }
    go(&p, &t)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The stage defaults of HM3D's `hm3d_annotated_basis.scene_dataset_config.json` (habitat-reference §3).
    const HM3D: &str = r#"{
        "stages": {
            "default_attributes": {
                "shader_type": "flat", "up": [0,0,1], "front": [0,1,0], "origin": [0,0,0],
                "semantic_descriptor_filename": "%%CONFIG_NAME_AS_ASSET_FILENAME%%.semantic.txt",
                "semantic_asset": "%%CONFIG_NAME_AS_ASSET_FILENAME%%.semantic.glb",
                "has_semantic_textures": true
            },
            "paths": {".glb": ["val/*/*.basis.glb", "minival/*/*.basis.glb"]}
        },
        "scene_instances": {"default_attributes": {"default_lighting": "no_lights"}}
    }"#;

    #[test]
    fn hm3d_config_expands_the_name_tag_beside_the_stage() {
        let c = SceneDatasetConfig::parse(Path::new("/d/hm3d/hm3d_annotated_basis.scene_dataset_config.json"), HM3D).unwrap();
        assert_eq!(c.stage.frame, AssetFrame::HM3D);
        assert!(c.stage.has_semantic_textures);
        let asset = Path::new("/d/hm3d/val/00800-TEEsavR23oF/TEEsavR23oF.basis.glb");
        let f = c.stage_files(asset);
        assert_eq!(f.semantic_asset.unwrap(), Path::new("/d/hm3d/val/00800-TEEsavR23oF/TEEsavR23oF.semantic.glb"));
        assert_eq!(f.semantic_descriptor.unwrap(), Path::new("/d/hm3d/val/00800-TEEsavR23oF/TEEsavR23oF.semantic.txt"));
        assert!(c.lists(asset));
        assert!(!c.lists(Path::new("/d/hm3d/train/00000-x/x.basis.glb")));
        assert!(!c.lists(Path::new("/d/hm3d/val/a/b/x.basis.glb")), "* does not cross folders");
    }

    #[test]
    fn frames_map_up_to_y_and_front_to_minus_z() {
        let m = AssetFrame::HM3D.matrix();
        assert!(m.transform_point3(Vec3::new(1.0, 2.0, 3.0)).abs_diff_eq(Vec3::new(1.0, 3.0, -2.0), 1e-6), "world = (x, z, −y)");
        assert!(AssetFrame::Y_UP.is_identity());
        let x_up = AssetFrame::new(Vec3::X, Vec3::Y, Vec3::new(0.0, 0.0, 1.0)).unwrap().matrix();
        assert!(x_up.transform_vector3(Vec3::X).abs_diff_eq(Vec3::Y, 1e-6));
        assert!(x_up.transform_vector3(Vec3::Y).abs_diff_eq(Vec3::NEG_Z, 1e-6));
        assert!(x_up.transform_point3(Vec3::new(0.0, 0.0, 1.0)).abs_diff_eq(Vec3::ZERO, 1e-6), "origin moves to 0");
        let d = x_up.determinant();
        assert!((d - 1.0).abs() < 1e-5, "a rotation, not a reflection: det {d}");
    }

    #[test]
    fn bad_configs_name_the_field() {
        let p = Path::new("c.json");
        let e = |t: &str| SceneDatasetConfig::parse(p, t).unwrap_err().to_string();
        assert!(e("{").contains("invalid JSON at line 1"), "{}", e("{"));
        assert!(e(r#"{"stages": {"default_attributes": {"up": [0,1]}}}"#).contains("'stages.default_attributes.up' must be an array of 3 numbers"));
        assert!(e(r#"{"stages": {"default_attributes": {"up": [0,0,1], "front": [0,0,1]}}}"#).contains("perpendicular"));
        assert!(e(r#"{"stages": {"default_attributes": {"semantic_asset": 3}}}"#).contains("semantic_asset' must be a string"));
        assert!(e(r#"{"stages": {"paths": {".glb": "x"}}}"#).contains("must be an array"));
        assert!(e("[]").contains("expected a JSON object"));
        // Absent fields take habitat-sim's defaults.
        let c = SceneDatasetConfig::parse(p, "{}").unwrap();
        assert_eq!(c.stage.frame, AssetFrame::Y_UP);
        assert_eq!(c.stage.semantic_asset, None);
    }
}
