//! `config.toml`: what a run is (profile, agent, dataset, seed, shard, backends), saved with the run, compared on
//! resume and on merge.

use crate::task::profile::toml_text;
use crate::task::Profile;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// What a run is, as saved in `config.toml`. Two runs with equal configs (shard and renderers aside) can be
/// merged.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunConfig {
    pub profile_name: String,
    pub agent: String,
    pub episodes: String,
    pub scenes: String,
    /// habitat-sim scene-dataset config for every scene (habitat-lab's `simulator.scene_dataset`); an episode's
    /// own `scene_dataset_config` overrides it, as in habitat-lab's `Env.reset`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scene_dataset: Option<String>,
    pub seed: u64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub limit: Option<usize>,
    /// `[index, count]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shard: Option<[usize; 2]>,
    /// The render adapters actually used by the invocations that wrote this run, as the driver names them (e.g.
    /// `gl: llvmpipe (LLVM 15.0.6, 256 bits) [Cpu; …]` or a GPU with its driver). A resumed or sharded run may
    /// add adapters (a requeued task lands on another node); they are a record, not part of what the run is.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub renderers: Vec<String>,
    /// Backends and models the agent uses (perception, VLM), as the agent reports them.
    #[serde(default)]
    pub backends: BTreeMap<String, String>,
    /// Whether failed episodes are diagnosed from ground truth (`failure_mode`, `diagnosis`; on by default,
    /// `eval --no-diagnosis` turns it off). The diagnosis reads every frame's instance ids; with it off, and
    /// no oracle or video reading them either, the renderer skips their readback.
    #[serde(default = "yes")]
    pub diagnosis: bool,
    pub profile: Profile,
}

fn yes() -> bool {
    true
}

impl RunConfig {
    /// The same run, shards aside: these can be merged.
    pub fn same_run_as(&self, o: &RunConfig) -> bool {
        let strip = |c: &RunConfig| RunConfig { shard: None, renderers: Vec::new(), ..c.clone() };
        strip(self) == strip(o)
    }

    /// The same run and shard: a folder holding `o` can be resumed with `self`.
    pub fn same_config(&self, o: &RunConfig) -> bool {
        self.shard == o.shard && self.same_run_as(o)
    }

    /// The keys whose values differ between two configs (renderers aside), as `key: old → new`, shard included.
    pub fn differences(&self, new: &RunConfig) -> Vec<String> {
        fn flat(v: &toml::Value, at: String, out: &mut std::collections::BTreeMap<String, String>) {
            match v {
                toml::Value::Table(t) => t.iter().for_each(|(k, v)| flat(v, if at.is_empty() { k.clone() } else { format!("{at}.{k}") }, out)),
                other => {
                    out.insert(at, other.to_string());
                }
            }
        }
        let map = |c: &RunConfig| {
            let mut m = std::collections::BTreeMap::new();
            if let Ok(v) = toml::Value::try_from(RunConfig { renderers: Vec::new(), ..c.clone() }) {
                flat(&v, String::new(), &mut m);
            }
            m
        };
        let (a, b) = (map(self), map(new));
        let keys: std::collections::BTreeSet<&String> = a.keys().chain(b.keys()).collect();
        let show = |v: Option<&String>| v.cloned().unwrap_or_else(|| "(unset)".into());
        keys.into_iter().filter(|k| a.get(*k) != b.get(*k)).map(|k| format!("{k}: {} → {}", show(a.get(k)), show(b.get(k)))).collect()
    }

    /// Record a renderer; whether it was new.
    pub fn add_renderer(&mut self, r: &str) -> bool {
        if self.renderers.iter().any(|x| x == r) {
            return false;
        }
        self.renderers.push(r.to_string());
        true
    }

    /// The TOML text, floats as written (`0.2`, not `0.20000000298023224`).
    pub fn to_toml(&self) -> Result<String, String> {
        toml_text(self)
    }

    pub fn load(path: &Path) -> Result<RunConfig, String> {
        let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
        toml::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))
    }

    /// Write `path` atomically.
    pub fn save(&self, path: &Path) -> Result<(), String> {
        api::fsutil::write_atomic(path, self.to_toml()?.as_bytes()).map_err(|e| format!("{}: {e}", path.display()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    pub(crate) fn config() -> RunConfig {
        RunConfig {
            profile_name: "mcnav-on".into(),
            agent: "a".into(),
            episodes: "e".into(),
            scenes: "s".into(),
            scene_dataset: None,
            seed: 0,
            limit: None,
            shard: None,
            renderers: Vec::new(),
            backends: Default::default(),
            diagnosis: true,
            profile: Profile::resolve("mcnav-on", &["measures.success_distance=0.2".into()]).unwrap(),
        }
    }

    #[test]
    fn floats_print_as_written_and_read_back_equal() {
        let c = config();
        let text = c.to_toml().unwrap();
        assert!(text.contains("success_distance = 0.2\n"), "{text}");
        assert!(!text.contains("0000000"), "no f32 widening noise in:\n{text}");
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("config.toml");
        c.save(&p).unwrap();
        assert_eq!(RunConfig::load(&p).unwrap(), c);
    }

    #[test]
    fn differences_name_the_keys_that_differ() {
        let a = config();
        let b = RunConfig {
            seed: 3,
            profile: Profile::resolve("mcnav-on", &["max_episode_steps=300".into(), "measures.success_distance=0.2".into()]).unwrap(),
            ..config()
        };
        assert_eq!(a.differences(&b), vec!["profile.max_episode_steps: 500 → 300".to_string(), "seed: 0 → 3".to_string()]);
        assert!(a.differences(&RunConfig { renderers: vec!["x".into()], ..config() }).is_empty());
    }

    #[test]
    fn renderers_are_a_record_not_part_of_the_run() {
        let mut a = config();
        let mut b = RunConfig { shard: Some([1, 3]), ..config() };
        assert!(a.add_renderer("gl: llvmpipe"));
        assert!(!a.add_renderer("gl: llvmpipe"));
        assert!(b.add_renderer("vulkan: NVIDIA H100"));
        assert!(a.same_run_as(&b));
        assert!(!a.same_config(&b), "another shard is another folder's run");
        b.shard = None;
        assert!(a.same_config(&b));
        b.seed = 1;
        assert!(!a.same_run_as(&b));
    }
}
