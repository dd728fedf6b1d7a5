//! Reading and writing Habitat episode datasets (`.json.gz`).
//!
//! Layout (`habitat-lab/habitat/datasets/pointnav/pointnav_dataset.py`): a split file `{split}/{split}.json.gz`,
//! and when `{split}/content/` exists, one `content/{scene}.json.gz` per scene holding that scene's episodes and
//! goals. ObjectNav-v1 content has `goals_by_category` keyed `<scene basename>_<category>`
//! (`object_nav_dataset.py`); InstanceImageNav-v1 content has `goals` keyed `<scene stem>_<goal_object_id>`
//! (`instance_image_nav_dataset.py`). A Text-goal (TN) dataset is an IIN dataset plus UniGoal's attribute file
//! `{split}/{split}_text.json.gz` (`attribute_data[goal_key] = {intrinsic_attributes, extrinsic_attributes}`).
//!
//! Like habitat-lab, the ObjectNav reader overwrites `episode_id` with the episode's index within its file; the
//! IIN reader keeps the stored id.

use super::episode::{Episode, ObjectGoal, TextGoal};
use super::json_stream::FileHead;
use api::TaskKind;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::io::{Read, Write};
use std::path::{Component, Path, PathBuf};

/// Why a dataset could not be read or written: names the file, and the episode and field where known.
#[derive(Debug, thiserror::Error)]
#[error("{path}: {message}")]
pub struct DatasetError {
    pub path: PathBuf,
    pub message: String,
}

fn err(path: &Path, m: impl Into<String>) -> DatasetError {
    DatasetError { path: path.to_path_buf(), message: m.into() }
}

/// A loaded dataset: episodes with their goals attached.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Dataset {
    pub task: Option<TaskKind>,
    pub episodes: Vec<Episode>,
    pub category_to_task_category_id: Option<BTreeMap<String, u32>>,
    pub category_to_scene_annotation_category_id: Option<BTreeMap<String, u32>>,
    /// TN descriptions by goal key.
    pub text_goals: BTreeMap<String, TextGoal>,
}

#[derive(Serialize, Deserialize, Default)]
struct RawFile {
    #[serde(default)]
    episodes: Vec<serde_json::Value>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    goals_by_category: Option<BTreeMap<String, Vec<ObjectGoal>>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    goals: Option<BTreeMap<String, ObjectGoal>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    category_to_task_category_id: Option<BTreeMap<String, u32>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    category_to_scene_annotation_category_id: Option<BTreeMap<String, u32>>,
}

#[derive(Serialize, Deserialize)]
struct RawText {
    attribute_data: BTreeMap<String, TextGoal>,
    #[serde(default)]
    episodes: Vec<serde_json::Value>,
}

pub fn read_json_gz<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T, DatasetError> {
    let cap = api::fsutil::MAX_TEXT_BYTES;
    api::fsutil::check_regular(path, cap).map_err(|e| err(path, e))?;
    let f = std::fs::File::open(path).map_err(|e| err(path, format!("cannot open: {e}")))?;
    let mut s = String::new();
    let gz = path.extension().is_some_and(|e| e == "gz");
    // At most `cap` bytes of JSON, also after decompression (a small gzip can expand without bound).
    if gz {
        flate2::read::GzDecoder::new(f).take(cap + 1).read_to_string(&mut s).map_err(|e| err(path, format!("not a valid gzip'd JSON file: {e}")))?;
    } else {
        std::io::BufReader::new(f).take(cap + 1).read_to_string(&mut s).map_err(|e| err(path, format!("cannot read: {e}")))?;
    }
    if s.len() as u64 > cap {
        return Err(err(path, format!("more than {cap} bytes of JSON (after decompression); split the dataset into content files")));
    }
    serde_json::from_str(&s).map_err(|e| err(path, format!("invalid JSON at line {}, column {}: {e}", e.line(), e.column())))
}

pub fn write_json_gz<T: Serialize>(path: &Path, v: &T) -> Result<(), DatasetError> {
    if let Some(d) = path.parent() {
        std::fs::create_dir_all(d).map_err(|e| err(d, format!("cannot create: {e}")))?;
    }
    let json = serde_json::to_vec(v).map_err(|e| err(path, e.to_string()))?;
    let tmp = path.with_extension("gz.tmp");
    let f = std::fs::File::create(&tmp).map_err(|e| err(&tmp, format!("cannot create: {e}")))?;
    // Fixed mtime (0) in the gzip header: the same dataset always writes the same bytes.
    let mut gz = flate2::GzBuilder::new().mtime(0).write(f, flate2::Compression::default());
    gz.write_all(&json).and_then(|_| gz.finish().map(|_| ())).map_err(|e| err(&tmp, format!("cannot write: {e}")))?;
    std::fs::rename(&tmp, path).map_err(|e| err(path, format!("cannot write: {e}")))
}

/// Which episodes of a dataset to load.
enum Want<'a> {
    All,
    /// Only those with these keys ([`Episode::key`]).
    Keys(&'a std::collections::BTreeSet<String>),
}

/// An episode's key when its file turns out to be ObjectNav (`episode_id` = index in the file) or IIN (stored id).
fn keys_of(e: &Episode, i: usize) -> (String, String) {
    (format!("{}:{i}", e.scene_stem()), e.key())
}

impl Dataset {
    /// Load a split: `path` is the split file (`…/val/val.json.gz`) or its folder (`…/val/`). Files are
    /// streamed one at a time ([`super::json_stream`]).
    pub fn load(path: &Path) -> Result<Dataset, DatasetError> {
        Self::load_wanted(path, Want::All)
    }

    /// Load only the episodes a run takes, in the run's order: sorted by key, the first `limit`, then every
    /// N-th from I for shard `[I, N]` (as [`crate::eval::select_episodes`] picks them from a full load). A first
    /// pass reads only the episodes' keys (goal tables skipped unread); the second keeps the chosen episodes
    /// and their goals. Memory grows with the episodes run, not with the dataset.
    pub fn load_for_run(path: &Path, limit: Option<usize>, shard: Option<[usize; 2]>) -> Result<Dataset, DatasetError> {
        if limit.is_none() && shard.is_none() {
            let mut ds = Self::load(path)?;
            ds.episodes.sort_by_key(Episode::key);
            return Ok(ds);
        }
        let (split_file, files) = Self::files(path)?;
        let mut keys = Vec::new();
        for p in &files {
            let mut file_eps: Vec<(String, String, bool)> = Vec::new();
            let head = stream(p, false, &mut |i, v| {
                let e = parse_episode(p, i, v)?;
                let (on, iin) = keys_of(&e, i);
                file_eps.push((on, iin, e.goal_object_id.is_some()));
                Ok(())
            })?;
            keys.extend(file_eps.into_iter().map(|(on, iin, has_goal_id)| if head.has_goals || has_goal_id { iin } else { on }));
        }
        keys.sort();
        if let Some(l) = limit {
            keys.truncate(l);
        }
        if let Some([i, n]) = shard {
            keys = keys.into_iter().enumerate().filter(|(k, _)| k % n == i).map(|(_, k)| k).collect();
        }
        let wanted: std::collections::BTreeSet<String> = keys.into_iter().collect();
        let mut ds = Self::load_wanted(&split_file, Want::Keys(&wanted))?;
        ds.episodes.sort_by_key(Episode::key);
        Ok(ds)
    }

    /// The split file and every file to read (the split file first, then `content/*.json.gz` sorted).
    fn files(path: &Path) -> Result<(PathBuf, Vec<PathBuf>), DatasetError> {
        let split_file = if path.is_dir() {
            let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("");
            let f = path.join(format!("{name}.json.gz"));
            if !f.is_file() {
                return Err(err(path, format!("no split file {name}.json.gz in this folder")));
            }
            f
        } else {
            path.to_path_buf()
        };
        let dir = split_file.parent().unwrap_or(Path::new(".")).to_path_buf();
        let mut files = vec![split_file.clone()];
        let content = dir.join("content");
        if content.is_dir() {
            let mut paths: Vec<PathBuf> = std::fs::read_dir(&content)
                .map_err(|e| err(&content, format!("cannot list: {e}")))?
                .flatten()
                .map(|e| e.path())
                .filter(|p| p.to_string_lossy().ends_with(".json.gz"))
                .collect();
            paths.sort();
            files.extend(paths);
        }
        Ok((split_file, files))
    }

    fn load_wanted(path: &Path, want: Want) -> Result<Dataset, DatasetError> {
        let (split_file, files) = Self::files(path)?;
        let dir = split_file.parent().unwrap_or(Path::new(".")).to_path_buf();
        let mut ds = Dataset::default();
        for (k, p) in files.iter().enumerate() {
            let mut kept: Vec<(usize, Episode)> = Vec::new();
            let (mut any, mut any_goal_id) = (false, false);
            let head = stream(p, true, &mut |i, v| {
                let e = parse_episode(p, i, v)?;
                any = true;
                any_goal_id |= e.goal_object_id.is_some();
                let keep = match want {
                    Want::All => true,
                    Want::Keys(w) => {
                        let (on, iin) = keys_of(&e, i);
                        w.contains(&on) || w.contains(&iin)
                    }
                };
                if keep {
                    kept.push((i, e));
                }
                Ok(())
            })?;
            if k == 0 {
                ds.category_to_task_category_id = head.category_to_task_category_id.clone();
                ds.category_to_scene_annotation_category_id = head.category_to_scene_annotation_category_id.clone();
            }
            if any {
                ds.task.get_or_insert(if head.has_goals || any_goal_id { TaskKind::Iin } else { TaskKind::On });
            }
            ds.absorb(p, head, kept, &want)?;
        }
        let stem = split_file.file_name().and_then(|n| n.to_str()).unwrap_or("").trim_end_matches(".json.gz").to_string();
        let text = dir.join(format!("{stem}_text.json.gz"));
        if text.is_file() {
            let t: RawText = read_json_gz(&text)?;
            ds.text_goals = t.attribute_data;
            for e in &ds.episodes {
                let key = e.goal_key().ok_or_else(|| err(&text, format!("episode {}: text goals need goal_object_id", e.episode_id)))?;
                if !ds.text_goals.contains_key(&key) {
                    return Err(err(&text, format!("episode {} (scene {}): no attribute_data entry '{key}'", e.episode_id, e.scene_id)));
                }
            }
            ds.task = Some(TaskKind::Tn);
        }
        Ok(ds)
    }

    /// Attach goals to one file's episodes (those kept, with their index in the file) and add them.
    fn absorb(&mut self, path: &Path, head: FileHead, episodes: Vec<(usize, Episode)>, want: &Want) -> Result<(), DatasetError> {
        let is_iin = head.has_goals;
        // One shared copy of each goal list (per goal key / per scene and category).
        let mut shared: BTreeMap<String, std::sync::Arc<Vec<ObjectGoal>>> = BTreeMap::new();
        for (i, mut e) in episodes {
            if is_iin || e.goal_object_id.is_some() {
                if let Want::Keys(w) = want {
                    if !w.contains(&e.key()) {
                        continue;
                    }
                }
                let key = e.goal_key().ok_or_else(|| err(path, format!("episode {}: missing field goal_object_id", e.episode_id)))?;
                let g =
                    head.goals.as_ref().and_then(|g| g.get(&key)).ok_or_else(|| err(path, format!("episode {}: goal '{key}' not in `goals`", e.episode_id)))?;
                if let Some(gi) = e.goal_image_id {
                    if gi >= g.image_goals.len() {
                        return Err(err(
                            path,
                            format!("episode {}: goal_image_id {gi} but goal '{key}' has {} image_goals", e.episode_id, g.image_goals.len()),
                        ));
                    }
                }
                e.goals = shared.entry(format!("iin:{key}")).or_insert_with(|| std::sync::Arc::new(vec![g.clone()])).clone();
            } else {
                // ObjectNav: habitat-lab resets episode_id to the index within the file.
                e.episode_id = i.to_string();
                if let Want::Keys(w) = want {
                    if !w.contains(&e.key()) {
                        continue;
                    }
                }
                let base = Path::new(&e.scene_id).file_name().and_then(|f| f.to_str()).unwrap_or("").to_string();
                let key = format!("{base}_{}", e.object_category);
                if e.goals.is_empty() {
                    let g = head
                        .goals_by_category
                        .as_ref()
                        .and_then(|g| g.get(&key))
                        .ok_or_else(|| err(path, format!("episode {}: no goals_by_category entry '{key}'", e.episode_id)))?;
                    e.goals = shared.entry(format!("on:{key}")).or_insert_with(|| std::sync::Arc::new(g.clone())).clone();
                }
            }
            self.episodes.push(e);
        }
        Ok(())
    }

    /// Write as `{dir}/{split}.json.gz` (no episodes) + `{dir}/content/{scene}.json.gz`, plus
    /// `{dir}/{split}_text.json.gz` when there are text goals. Content files group episodes by scene stem.
    pub fn save(&self, dir: &Path) -> Result<(), DatasetError> {
        let split = dir.file_name().and_then(|n| n.to_str()).ok_or_else(|| err(dir, "output folder needs a name (the split)"))?;
        let is_on = self.task == Some(TaskKind::On);
        write_json_gz(
            &dir.join(format!("{split}.json.gz")),
            &RawFile {
                category_to_task_category_id: self.category_to_task_category_id.clone(),
                category_to_scene_annotation_category_id: self.category_to_scene_annotation_category_id.clone(),
                ..Default::default()
            },
        )?;
        let mut by_scene: BTreeMap<String, Vec<&Episode>> = BTreeMap::new();
        for e in &self.episodes {
            by_scene.entry(e.scene_stem()).or_default().push(e);
        }
        for (stem, eps) in by_scene {
            let mut raw = RawFile { category_to_task_category_id: self.category_to_task_category_id.clone(), ..Default::default() };
            if is_on {
                let mut gbc: BTreeMap<String, Vec<ObjectGoal>> = BTreeMap::new();
                for e in &eps {
                    let base = Path::new(&e.scene_id).file_name().and_then(|f| f.to_str()).unwrap_or("").to_string();
                    gbc.entry(format!("{base}_{}", e.object_category)).or_insert_with(|| e.goals.as_ref().clone());
                }
                raw.goals_by_category = Some(gbc);
                raw.category_to_scene_annotation_category_id = self.category_to_scene_annotation_category_id.clone();
            } else {
                let mut goals = BTreeMap::new();
                for e in &eps {
                    if let (Some(k), Some(g)) = (e.goal_key(), e.goals.first()) {
                        goals.insert(k, g.clone());
                    }
                }
                raw.goals = Some(goals);
            }
            for e in eps {
                let mut e = e.clone();
                e.goals = Default::default();
                raw.episodes.push(serde_json::to_value(&e).map_err(|x| err(dir, x.to_string()))?);
            }
            write_json_gz(&dir.join("content").join(format!("{stem}.json.gz")), &raw)?;
        }
        if !self.text_goals.is_empty() {
            write_json_gz(&dir.join(format!("{split}_text.json.gz")), &RawText { attribute_data: self.text_goals.clone(), episodes: vec![] })?;
        }
        Ok(())
    }
}

/// Stream one file ([`super::json_stream::stream_file`]); errors name it.
fn stream(path: &Path, keep_goals: bool, each: super::json_stream::EachEpisode) -> Result<FileHead, DatasetError> {
    super::json_stream::stream_file(path, api::fsutil::MAX_TEXT_BYTES, keep_goals, each).map_err(|e| err(path, e))
}

/// One episode's JSON, parsed and checked (`Err` is a message without the file, which [`stream`] adds).
fn parse_episode(path: &Path, i: usize, v: serde_json::Value) -> Result<Episode, String> {
    let e: Episode = serde_json::from_value(v).map_err(|e| format!("episode #{i}: {e}"))?;
    check_episode(path, i, &e).map_err(|e| e.message)?;
    Ok(e)
}

fn check_episode(path: &Path, i: usize, e: &Episode) -> Result<(), DatasetError> {
    let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
    if !finite(&e.start_position) {
        return Err(err(path, format!("episode {} (#{i}): start_position is not finite", e.episode_id)));
    }
    let n: f64 = e.start_rotation.iter().map(|x| x * x).sum::<f64>().sqrt();
    if !finite(&e.start_rotation) || (n - 1.0).abs() > 1e-2 {
        return Err(err(path, format!("episode {} (#{i}): start_rotation {:?} is not a unit [x,y,z,w] quaternion", e.episode_id, e.start_rotation)));
    }
    Ok(())
}

/// Resolve a dataset `scene_id` under `scenes_root`, as habitat-lab does (the `data/scene_datasets/` prefix is
/// stripped). The result may not escape the root: absolute paths and `..` components are refused.
pub fn resolve_scene(scenes_root: &Path, scene_id: &str) -> Result<PathBuf, String> {
    let rel = scene_id.trim_start_matches("./").trim_start_matches("data/scene_datasets/");
    let p = Path::new(rel);
    if p.is_absolute() || p.components().any(|c| !matches!(c, Component::Normal(_))) {
        return Err(format!("scene_id '{scene_id}' must be a relative path inside the scenes root (no '..' or absolute paths)"));
    }
    Ok(scenes_root.join(p))
}
