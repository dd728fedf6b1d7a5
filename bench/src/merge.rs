//! `mcnav merge`: shard runs (`--shard I/N`, e.g. the tasks of a Slurm array or a Kubernetes Indexed Job)
//! combined into one run.
//!
//! Refuses runs whose configurations differ (shard and renderers aside), a shard index given twice, an episode in
//! two runs, and an episode that is not the run's dataset. Checks completeness against the dataset the configs
//! name: every shard `0..N` present and every episode of the run (after `limit`) recorded exactly once; what is
//! missing is named. `allow_partial` merges an incomplete set anyway: the summary then says how many episodes
//! are missing.

use crate::eval::{read_records, summarize, write_records_sorted, write_summary_file, RunConfig, Summary};
use crate::runner::EpisodeRecord;
use crate::task::Dataset;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// Up to `n` names, then how many more.
fn list(names: &[String], n: usize) -> String {
    let mut s = names.iter().take(n).cloned().collect::<Vec<_>>().join(", ");
    if names.len() > n {
        s.push_str(&format!(" and {} more", names.len() - n));
    }
    s
}

/// Combine `runs` into `out` (see the module docs). Each shard's `backend_stats` are kept under
/// `"<name> (<shard folder>)"`.
pub fn merge(runs: &[PathBuf], out: &Path, allow_partial: bool) -> Result<Summary, String> {
    let mut cfg: Option<RunConfig> = None;
    let mut recs: Vec<EpisodeRecord> = Vec::new();
    let mut backend_stats = BTreeMap::new();
    let mut seen: BTreeMap<String, PathBuf> = BTreeMap::new();
    let mut shards: BTreeMap<usize, &PathBuf> = BTreeMap::new();
    let mut counts = BTreeSet::new();
    for r in runs {
        let p = r.join("config.toml");
        let c = RunConfig::load(&p)?;
        if let Some(c0) = &cfg {
            if !c0.same_run_as(&c) {
                let diff: Vec<String> = c0.differences(&c).into_iter().filter(|d| !d.starts_with("shard")).take(5).collect();
                return Err(format!(
                    "{}: configuration differs from {} (only --shard may differ): {}",
                    p.display(),
                    runs[0].join("config.toml").display(),
                    diff.join("; ")
                ));
            }
        }
        match c.shard {
            Some([i, n]) => {
                counts.insert(n);
                if let Some(other) = shards.insert(i, r) {
                    return Err(format!("shard {i}/{n} is given twice: {} and {}", other.display(), r.display()));
                }
            }
            None => {
                counts.insert(0);
            }
        }
        if counts.len() > 1 {
            return Err(format!("{}: shard counts differ between runs (or a whole run is mixed with shards): merge the shards of one split", p.display()));
        }
        match &mut cfg {
            Some(c0) => c.renderers.iter().for_each(|x| {
                c0.add_renderer(x);
            }),
            None => cfg = Some(c.clone()),
        }
        // Each shard's backend statistics, kept apart (latency percentiles do not add up).
        if let Some(sum) = std::fs::read_to_string(r.join("summary.json")).ok().and_then(|t| serde_json::from_str::<Summary>(&t).ok()) {
            let shard = r.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
            for (k, v) in sum.backend_stats {
                backend_stats.insert(format!("{k} ({shard})"), v);
            }
        }
        for rec in read_records(&r.join("episodes.jsonl"))? {
            if let Some(first) = seen.insert(rec.key.clone(), r.clone()) {
                return Err(format!("episode {} appears in more than one run: {} and {}", rec.key, first.display(), r.display()));
            }
            recs.push(rec);
        }
    }
    let mut cfg = cfg.ok_or("merge needs at least one run")?;
    let count = cfg.shard.map(|s| s[1]);
    cfg.shard = None;

    let mut problems = Vec::new();
    if let Some(n) = count {
        let missing: Vec<String> = (0..n).filter(|i| !shards.contains_key(i)).map(|i| format!("{i}/{n}")).collect();
        if !missing.is_empty() {
            problems.push(format!("{} of {n} shards missing: {}", missing.len(), list(&missing, 10)));
        }
    }
    let ds = Dataset::load_for_run(Path::new(&cfg.episodes), cfg.limit, None).map_err(|e| {
        format!("cannot check that the merge is complete: the runs' dataset does not load ({e}); run merge where `episodes` in config.toml resolves")
    })?;
    let wanted: BTreeSet<String> = ds.episodes.iter().map(|e| e.key()).collect();
    let foreign: Vec<String> = seen.keys().filter(|k| !wanted.contains(*k)).cloned().collect();
    if !foreign.is_empty() {
        return Err(format!("{} recorded episodes are not in {} (limit {:?}): {}", foreign.len(), cfg.episodes, cfg.limit, list(&foreign, 5)));
    }
    let missing: Vec<String> = wanted.iter().filter(|k| !seen.contains_key(*k)).cloned().collect();
    if !missing.is_empty() {
        problems.push(format!("{} of {} episodes missing: {}", missing.len(), wanted.len(), list(&missing, 10)));
    }
    if !problems.is_empty() {
        let what = problems.join("; ");
        if !allow_partial {
            return Err(format!("incomplete merge: {what} (rerun the missing shards, which resume, or pass --partial)"));
        }
        log::warn!("merging an incomplete set: {what}");
    }

    std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
    cfg.save(&out.join("config.toml"))?;
    write_records_sorted(&out.join("episodes.jsonl"), &mut recs)?;
    let mut s = summarize(&cfg, &recs);
    s.missing_episodes = missing.len();
    s.backend_stats = backend_stats;
    write_summary_file(out, &s, &recs)?;
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval::write_summary_with;
    use crate::task::Profile;

    /// A two-episode ON split written into `dir`, and a run config over it.
    fn split(dir: &Path) -> (RunConfig, Vec<EpisodeRecord>) {
        let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("../episodes/on/val_mini");
        let ds = Dataset::load(&src).unwrap();
        let recs: Vec<EpisodeRecord> =
            crate::eval::select_episodes(&ds, Some(4), None).iter().map(|e| EpisodeRecord::unstarted(e, api::TaskKind::On, "a", 0)).collect();
        let cfg = RunConfig {
            profile_name: "mcnav-on".into(),
            agent: "a".into(),
            episodes: src.display().to_string(),
            scenes: dir.display().to_string(),
            scene_dataset: None,
            seed: 0,
            limit: Some(4),
            shard: None,
            renderers: Vec::new(),
            backends: Default::default(),
            diagnosis: true,
            profile: Profile::resolve("mcnav-on", &[]).unwrap(),
        };
        (cfg, recs)
    }

    fn shard_run(dir: &Path, cfg: &RunConfig, recs: &[EpisodeRecord], i: usize, n: usize, calls: u32) -> PathBuf {
        let r = dir.join(format!("shard{i}"));
        std::fs::create_dir_all(&r).unwrap();
        let c = RunConfig { shard: Some([i, n]), renderers: vec![format!("gl: node{i}")], ..cfg.clone() };
        c.save(&r.join("config.toml")).unwrap();
        let mut mine: Vec<EpisodeRecord> = recs.iter().enumerate().filter(|(k, _)| k % n == i).map(|(_, r)| r.clone()).collect();
        write_records_sorted(&r.join("episodes.jsonl"), &mut mine).unwrap();
        let stats = BTreeMap::from([("vlm".to_string(), serde_json::json!({"total": {"calls": calls}}))]);
        write_summary_with(&r, &c, &mine, stats).unwrap();
        r
    }

    #[test]
    fn merge_keeps_each_shards_backend_stats_apart_and_unions_renderers() {
        let dir = tempfile::tempdir().unwrap();
        let (cfg, recs) = split(dir.path());
        let runs = vec![shard_run(dir.path(), &cfg, &recs, 0, 2, 3), shard_run(dir.path(), &cfg, &recs, 1, 2, 5)];
        let s = merge(&runs, &dir.path().join("merged"), false).unwrap();
        assert_eq!(s.overall.num_episodes, 4);
        assert_eq!(s.missing_episodes, 0);
        assert_eq!(s.backend_stats.len(), 2);
        assert_eq!(s.backend_stats["vlm (shard0)"]["total"]["calls"], 3);
        assert_eq!(s.backend_stats["vlm (shard1)"]["total"]["calls"], 5);
        let merged = RunConfig::load(&dir.path().join("merged/config.toml")).unwrap();
        assert_eq!(merged.renderers, vec!["gl: node0".to_string(), "gl: node1".to_string()]);
        assert_eq!(merged.shard, None);
    }

    #[test]
    fn merge_names_missing_shards_and_episodes_and_refuses_duplicates() {
        let dir = tempfile::tempdir().unwrap();
        let (cfg, recs) = split(dir.path());
        let s0 = shard_run(dir.path(), &cfg, &recs, 0, 3, 1);
        let s2 = shard_run(dir.path(), &cfg, &recs, 2, 3, 1);
        let e = merge(&[s0.clone(), s2.clone()], &dir.path().join("m"), false).unwrap_err();
        assert!(e.contains("1 of 3 shards missing: 1/3"), "{e}");
        assert!(e.contains(&format!("1 of 4 episodes missing: {}", recs[1].key)), "{e}");
        assert!(!dir.path().join("m").exists(), "nothing written for a refused merge");
        let s = merge(&[s0.clone(), s2.clone()], &dir.path().join("m"), true).unwrap();
        assert_eq!((s.overall.num_episodes, s.missing_episodes), (3, 1));
        assert!(std::fs::read_to_string(dir.path().join("m/summary.md")).unwrap().contains("Incomplete"));

        // The same shard twice, and an episode in two runs.
        let e = merge(&[s0.clone(), s0.clone()], &dir.path().join("m2"), true).unwrap_err();
        assert!(e.contains("shard 0/3 is given twice"), "{e}");
        let s1 = shard_run(dir.path(), &cfg, &recs, 1, 3, 1);
        let mut extra = read_records(&s1.join("episodes.jsonl")).unwrap();
        extra.push(recs[0].clone());
        write_records_sorted(&s1.join("episodes.jsonl"), &mut extra).unwrap();
        let e = merge(&[s0, s1, s2], &dir.path().join("m3"), true).unwrap_err();
        assert!(e.contains(&format!("episode {} appears in more than one run", recs[0].key)), "{e}");
    }

    #[test]
    fn merge_refuses_other_configurations_and_mixed_shard_counts() {
        let dir = tempfile::tempdir().unwrap();
        let (cfg, recs) = split(dir.path());
        let a = shard_run(dir.path(), &cfg, &recs, 0, 2, 1);
        let b = shard_run(dir.path(), &RunConfig { seed: 9, ..cfg.clone() }, &recs, 1, 2, 1);
        assert!(merge(&[a.clone(), b], &dir.path().join("m"), true).unwrap_err().contains("configuration differs"));
        let c = shard_run(dir.path(), &cfg, &recs, 1, 3, 1);
        assert!(merge(&[a, c], &dir.path().join("m"), true).unwrap_err().contains("shard counts differ"));
    }
}
