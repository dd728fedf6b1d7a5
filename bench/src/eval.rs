//! The evaluation runner: a dataset × a profile × an agent → `results/<run>/`.
//!
//! Writes `config.toml` (the configuration in force), `episodes.jsonl` (one record per finished episode,
//! appended and flushed, so a rerun resumes; rewritten sorted by episode key at the end, so the file does not
//! depend on the thread count), `summary.json` and `summary.md`. Episodes run in parallel, grouped by scene so
//! each worker loads a scene once per group. An agent that errors or panics fails that episode only.

pub use crate::merge::merge;
pub use crate::run_config::RunConfig;
pub use crate::summary::*;

use crate::agents::EvalAgent;
use crate::runner::{run_episode_with, EpisodeRecord, EpisodeRun, FrameSink, SceneWorld};
use crate::task::{resolve_scene, Dataset, Episode, Profile};
use api::TaskKind;
use sim::render::Backend;
use sim::simulator::SimConfig;
use std::collections::{BTreeMap, BTreeSet};
use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::Instant;

/// Everything `evaluate` needs besides the agent factory.
pub struct EvalOptions {
    pub config: RunConfig,
    pub out_dir: PathBuf,
    pub jobs: usize,
    pub backend: Backend,
    pub navmesh_cache: Option<PathBuf>,
    /// Render the workers' views in shared submissions on one device ([`sim::batch::RenderBatcher`]): `Auto`
    /// does when the adapter is a GPU (one environment per submission cannot fill one), not on a software
    /// rasteriser. The records are the same either way.
    pub batch_render: BatchRender,
    /// Statistics of the run's shared backends (e.g. the VLM's calls, cache hits, failures, latency), asked for
    /// when the summary is written and put in `summary.json` under `backend_stats`.
    pub backend_stats: Option<BackendStatsFn>,
}

/// See [`EvalOptions::batch_render`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum BatchRender {
    #[default]
    Auto,
    On,
    Off,
}

impl std::str::FromStr for BatchRender {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "auto" => Ok(BatchRender::Auto),
            "on" => Ok(BatchRender::On),
            "off" => Ok(BatchRender::Off),
            _ => Err(format!("batch render '{s}': expected auto, on or off")),
        }
    }
}

/// How long a worker's view waits for the other workers' before its batch is rendered without them.
pub const BATCH_MAX_WAIT: std::time::Duration = std::time::Duration::from_millis(10);

/// A worker's membership of the batcher, for the time its scene is loaded (left on drop, early returns too).
struct Member<'a>(Option<&'a sim::batch::RenderBatcher>);

impl<'a> Member<'a> {
    fn join(b: Option<&'a sim::batch::RenderBatcher>) -> Member<'a> {
        if let Some(b) = b {
            b.join();
        }
        Member(b)
    }
}

impl Drop for Member<'_> {
    fn drop(&mut self) {
        if let Some(b) = self.0 {
            b.leave();
        }
    }
}

/// See [`EvalOptions::backend_stats`]: backend name → a JSON object; a `"line"` string in it is shown in
/// `summary.md`.
pub type BackendStatsFn = std::sync::Arc<dyn Fn() -> BTreeMap<String, serde_json::Value> + Send + Sync>;

/// The scene-dataset config for a scene's episodes: the episode's `scene_dataset_config` (resolved under the
/// scenes root like a `scene_id`), else the run's `--scene-dataset` (a path as given). An episode naming a config
/// that is not on disk falls back to the run's, then to none (the loader's own HM3D defaults, which are HM3D's
/// config values), with a warning: HM3D downloads often lack the config files.
fn scene_dataset_for(scenes_root: &Path, run: Option<&str>, episode: Option<&str>) -> Result<Option<sim::scene::SceneDatasetConfig>, String> {
    let load = |p: &Path| sim::scene::SceneDatasetConfig::load(p).map(Some).map_err(|e| e.to_string());
    if let Some(ep) = episode.filter(|s| !s.is_empty() && *s != "default") {
        let p = resolve_scene(scenes_root, ep)?;
        if p.is_file() {
            return load(&p);
        }
        log::warn!(
            "scene dataset config {} (from the episode's scene_dataset_config) not found; using {}",
            p.display(),
            run.unwrap_or("the loader's defaults")
        );
    }
    match run {
        Some(r) => load(Path::new(r)),
        None => Ok(None),
    }
}

/// Read `episodes.jsonl`, ignoring a truncated last line (a run killed mid-write).
pub fn read_records(path: &Path) -> Result<Vec<EpisodeRecord>, String> {
    let Ok(f) = std::fs::File::open(path) else { return Ok(Vec::new()) };
    let mut out = Vec::new();
    let lines: Vec<String> = std::io::BufReader::new(f).lines().map_while(Result::ok).collect();
    let n = lines.len();
    for (i, l) in lines.into_iter().enumerate() {
        if l.trim().is_empty() {
            continue;
        }
        match serde_json::from_str::<EpisodeRecord>(&l) {
            Ok(r) => out.push(r),
            Err(_) if i + 1 == n => {} // torn last line: that episode reruns
            Err(e) => return Err(format!("{}: line {}: {e}", path.display(), i + 1)),
        }
    }
    Ok(out)
}

/// Write records sorted by key, atomically.
pub fn write_records_sorted(path: &Path, recs: &mut [EpisodeRecord]) -> Result<(), String> {
    recs.sort_by(|a, b| a.key.cmp(&b.key));
    let mut text = String::new();
    for r in recs.iter() {
        text.push_str(&serde_json::to_string(r).map_err(|e| e.to_string())?);
        text.push('\n');
    }
    api::fsutil::write_atomic(path, text.as_bytes()).map_err(|e| format!("{}: {e}", path.display()))
}

/// Seed of one episode: a hash of the run seed and the episode key.
pub fn episode_seed(run_seed: u64, key: &str) -> u64 {
    use sha2::{Digest, Sha256};
    let d = Sha256::new().chain_update(run_seed.to_le_bytes()).chain_update(key.as_bytes()).finalize();
    u64::from_le_bytes(d[..8].try_into().unwrap())
}

/// The episodes of a run, in order: sorted by key, then `limit`, then the shard's share (every N-th).
pub fn select_episodes(ds: &Dataset, limit: Option<usize>, shard: Option<[usize; 2]>) -> Vec<Episode> {
    let mut eps = ds.episodes.clone();
    eps.sort_by_key(Episode::key);
    if let Some(l) = limit {
        eps.truncate(l);
    }
    if let Some([i, n]) = shard {
        eps = eps.into_iter().enumerate().filter(|(k, _)| k % n == i).map(|(_, e)| e).collect();
    }
    eps
}

/// A progress report after each finished episode.
pub struct Progress<'a> {
    pub done: usize,
    pub total: usize,
    pub record: &'a EpisodeRecord,
    pub success_rate: f64,
    pub spl: f64,
    pub eta_s: f64,
    /// Steps of this invocation's finished episodes per wall second so far (all workers).
    pub steps_per_s: f64,
}

/// A per-episode frame sink the runner feeds (e.g. the `video` crate's recorder), finished with the record.
pub trait EpisodeSink: FrameSink {
    /// The episode ended with `rec`; the sink may write its output (a failing sink is logged, never fatal).
    fn finish(self: Box<Self>, rec: &EpisodeRecord);
}

/// Makes an [`EpisodeSink`] for an episode, or none (then no sink code runs for it).
pub trait SinkFactory: Sync {
    fn open(&self, world: &mut SceneWorld, run: &EpisodeRun, agent: &str) -> Option<Box<dyn EpisodeSink>>;
}

/// What builds one agent per worker.
pub type AgentFactory<'a> = &'a (dyn Fn() -> Result<EvalAgent, String> + Sync);

/// Run (or resume) an evaluation. `make_agent` builds one agent per worker; `sinks`, when given, gets every
/// episode's frames (episode videos). Sinks are outputs, not configuration: they do not enter `config.toml`.
pub fn evaluate(
    opts: &EvalOptions,
    make_agent: AgentFactory,
    sinks: Option<&dyn SinkFactory>,
    interrupt: &AtomicBool,
    on_progress: &(dyn Fn(&Progress) + Sync),
) -> Result<Summary, String> {
    let cfg = &opts.config;
    // Only the run's episodes are loaded (a first pass reads the keys), in run order.
    let ds = Dataset::load_for_run(Path::new(&cfg.episodes), cfg.limit, cfg.shard).map_err(|e| e.to_string())?;
    check_task(&ds, cfg.profile.task, &cfg.episodes)?;
    let episodes = ds.episodes.clone();
    let dir = &opts.out_dir;
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let _lock = crate::run_lock::RunLock::acquire(dir)?;
    // The adapter this invocation renders with, as the driver names it (opened once here, so a machine without
    // a renderer fails before any episode; each scene opens its own).
    let probe = sim::render::RenderContext::new(opts.backend).map_err(|e| format!("renderer ({}): {e}", opts.backend.as_str()))?;
    let renderer = probe.describe();
    let batched = match opts.batch_render {
        BatchRender::On => true,
        BatchRender::Off => false,
        BatchRender::Auto => !probe.is_cpu() && opts.jobs > 1,
    };
    // With batching, every worker's scenes live on this one device and their views share submissions.
    let batcher = batched.then(|| sim::batch::RenderBatcher::new(std::sync::Arc::new(probe), BATCH_MAX_WAIT));
    if batched {
        log::info!("rendering the {} workers' views in shared submissions on {renderer}", opts.jobs.max(1));
    }
    let cfg_path = dir.join("config.toml");
    let mut saved = cfg.clone();
    if cfg_path.is_file() {
        let old = RunConfig::load(&cfg_path)?;
        if !old.same_config(cfg) {
            let diff = old.differences(cfg);
            return Err(format!(
                "{} holds a run with another configuration ({}); resume only with the same options, or choose a new --out",
                dir.display(),
                diff.iter().take(5).cloned().collect::<Vec<_>>().join("; ") + if diff.len() > 5 { "; …" } else { "" }
            ));
        }
        saved = old;
    }
    if saved.add_renderer(&renderer) || !cfg_path.is_file() {
        saved.save(&cfg_path)?;
    }
    let cfg = &saved;
    let jsonl = dir.join("episodes.jsonl");
    let mut done_recs = read_records(&jsonl)?;
    let wanted: BTreeSet<String> = episodes.iter().map(Episode::key).collect();
    done_recs.retain(|r| wanted.contains(&r.key));
    let mut seen = BTreeSet::new();
    done_recs.retain(|r| seen.insert(r.key.clone()));
    // Rewrite without a torn last line before appending.
    write_records_sorted(&jsonl, &mut done_recs)?;
    let todo: Vec<&Episode> = episodes.iter().filter(|e| !seen.contains(&e.key())).collect();
    let mut groups: BTreeMap<String, Vec<&Episode>> = BTreeMap::new();
    for e in todo {
        groups.entry(e.scene_id.clone()).or_default().push(e);
    }
    let queue = Mutex::new(groups.into_iter().rev().collect::<Vec<_>>());
    let writer = Mutex::new(std::fs::OpenOptions::new().append(true).open(&jsonl).map_err(|e| format!("{}: {e}", jsonl.display()))?);
    let stats = Mutex::new((done_recs.len(), done_recs.iter().map(|r| (r.success as f64, r.spl as f64)).fold((0.0, 0.0), |a, b| (a.0 + b.0, a.1 + b.1))));
    let total = episodes.len();
    let started = Instant::now();
    let fresh_done = AtomicUsize::new(0);
    let first_error: Mutex<Option<String>> = Mutex::new(None);
    // This invocation's episodes: summed stage times, steps, and when the last one finished.
    let timed = Mutex::new((crate::runner::StageTimes::default(), 0u64, 0usize, 0f64));
    let scenes_root = PathBuf::from(&cfg.scenes);

    std::thread::scope(|s| {
        for _ in 0..opts.jobs.max(1) {
            s.spawn(|| {
                let mut agent = match make_agent() {
                    Ok(a) => a,
                    Err(e) => {
                        first_error.lock().unwrap().get_or_insert(format!("agent: {e}"));
                        interrupt.store(true, Ordering::Relaxed);
                        return;
                    }
                };
                loop {
                    if interrupt.load(Ordering::Relaxed) {
                        return;
                    }
                    let Some((scene_id, eps)) = queue.lock().unwrap().pop() else { return };
                    let t_load = Instant::now();
                    let world = resolve_scene(&scenes_root, &scene_id).and_then(|p| {
                        let dataset = scene_dataset_for(&scenes_root, cfg.scene_dataset.as_deref(), eps[0].scene_dataset_config.as_deref())?;
                        let scene = sim::scene::load_with(&p, dataset.as_ref()).map_err(|e| e.to_string())?;
                        let sc = SimConfig { backend: opts.backend, navmesh_cache: opts.navmesh_cache.clone(), ..Default::default() };
                        SceneWorld::new_batched(scene, &cfg.profile, sc, batcher.as_ref())
                    });
                    let _member = Member::join(batcher.as_deref().filter(|_| world.is_ok()));
                    timed.lock().unwrap().0.add("scene_load", t_load.elapsed().as_secs_f64());
                    let (mut world, scene_error) = match world {
                        Ok(w) => (Some(w), String::new()),
                        Err(e) => {
                            log::error!("scene {scene_id}: {e}");
                            (None, format!("scene failed to load: {e}"))
                        }
                    };
                    for ep in eps {
                        let key = ep.key();
                        let seed = episode_seed(cfg.seed, &key);
                        let rec = match world.as_mut() {
                            Some(w) => {
                                let text = ep.goal_key().and_then(|k| ds.text_goals.get(&k));
                                let run = EpisodeRun { episode: ep, profile: &cfg.profile, text_goal: text, seed, interrupt, diagnose: cfg.diagnosis };
                                let mut sink = sinks.and_then(|f| f.open(w, &run, agent.name()));
                                let Some(mut r) = run_episode_with(w, &mut agent, &run, sink.as_deref_mut().map(|s| s as &mut dyn FrameSink)) else { return };
                                if let Some(s) = sink {
                                    let t = Instant::now();
                                    s.finish(&r);
                                    r.timing.add("video", t.elapsed().as_secs_f64());
                                }
                                r
                            }
                            None => failed_record(ep, &cfg.profile, agent.name(), seed, &scene_error),
                        };
                        let line = serde_json::to_string(&rec).unwrap_or_default();
                        {
                            let mut w = writer.lock().unwrap();
                            if let Err(e) = writeln!(w, "{line}").and_then(|_| w.flush()) {
                                first_error.lock().unwrap().get_or_insert(format!("{}: {e}", jsonl.display()));
                                interrupt.store(true, Ordering::Relaxed);
                                return;
                            }
                        }
                        let fd = fresh_done.fetch_add(1, Ordering::Relaxed) + 1;
                        let steps_per_s = {
                            let mut t = timed.lock().unwrap();
                            t.0.merge(&rec.timing);
                            t.1 += rec.num_steps as u64;
                            t.2 += 1;
                            t.3 = started.elapsed().as_secs_f64();
                            t.1 as f64 / t.3.max(1e-9)
                        };
                        let mut st = stats.lock().unwrap();
                        st.0 += 1;
                        st.1 .0 += rec.success as f64;
                        st.1 .1 += rec.spl as f64;
                        let left = total.saturating_sub(st.0);
                        let eta = started.elapsed().as_secs_f64() / fd as f64 * left as f64 / opts.jobs.max(1) as f64;
                        on_progress(&Progress {
                            done: st.0,
                            total,
                            record: &rec,
                            success_rate: st.1 .0 / st.0 as f64,
                            spl: st.1 .1 / st.0 as f64,
                            eta_s: eta,
                            steps_per_s,
                        });
                    }
                }
            });
        }
    });
    if let Some(e) = first_error.into_inner().unwrap() {
        return Err(e);
    }
    let mut recs = read_records(&jsonl)?;
    let mut seen = BTreeSet::new();
    recs.retain(|r| wanted.contains(&r.key) && seen.insert(r.key.clone()));
    write_records_sorted(&jsonl, &mut recs)?;
    let mut s = summarize(cfg, &recs);
    s.missing_episodes = total.saturating_sub(recs.len());
    s.backend_stats = opts.backend_stats.as_ref().map(|f| f()).unwrap_or_default();
    let (split, steps, eps, wall) = timed.into_inner().unwrap();
    if eps > 0 {
        s.throughput = Some(crate::summary::Throughput::new(wall, eps, steps, opts.jobs.max(1), &split));
    }
    write_summary_file(dir, &s, &recs)?;
    Ok(s)
}

fn failed_record(ep: &Episode, profile: &Profile, agent: &str, seed: u64, why: &str) -> EpisodeRecord {
    EpisodeRecord { error: Some(why.into()), ..EpisodeRecord::unstarted(ep, profile.task, agent, seed) }
}

fn check_task(ds: &Dataset, task: TaskKind, path: &str) -> Result<(), String> {
    let ok = matches!(
        (ds.task, task),
        (Some(TaskKind::On), TaskKind::On) | (Some(TaskKind::Iin) | Some(TaskKind::Tn), TaskKind::Iin) | (Some(TaskKind::Tn), TaskKind::Tn)
    );
    if ok {
        Ok(())
    } else {
        Err(format!("{path}: a {:?} dataset cannot run under a {} profile", ds.task.map(|t| t.as_str()).unwrap_or("empty"), task.as_str()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn episode_scene_dataset_config_overrides_the_runs() {
        let dir = tempfile::tempdir().unwrap();
        let root = dir.path();
        std::fs::create_dir_all(root.join("hm3d")).unwrap();
        let ep_cfg = root.join("hm3d/hm3d_annotated_basis.scene_dataset_config.json");
        std::fs::write(&ep_cfg, r#"{"stages": {"default_attributes": {"up": [0,0,1], "front": [0,1,0]}}}"#).unwrap();
        let run_cfg = root.join("run.scene_dataset_config.json");
        std::fs::write(&run_cfg, "{}").unwrap();
        let run = Some(run_cfg.to_str().unwrap());
        // habitat-lab's spelling of the episode field resolves under the scenes root, like a scene_id.
        let got = scene_dataset_for(root, run, Some("./data/scene_datasets/hm3d/hm3d_annotated_basis.scene_dataset_config.json")).unwrap().unwrap();
        assert_eq!(got.path, ep_cfg);
        assert_eq!(got.stage.frame, sim::scene::AssetFrame::HM3D);
        // Missing on disk: the run's config; neither: none.
        assert_eq!(scene_dataset_for(root, run, Some("hm3d/absent.json")).unwrap().unwrap().path, run_cfg);
        assert!(scene_dataset_for(root, None, Some("hm3d/absent.json")).unwrap().is_none());
        assert!(scene_dataset_for(root, None, None).unwrap().is_none());
        // A run config that is not there is an error naming it.
        let e = scene_dataset_for(root, Some("/nope/x.json"), None).unwrap_err();
        assert!(e.contains("/nope/x.json"), "{e}");
    }
}
