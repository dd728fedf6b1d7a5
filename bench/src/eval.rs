//! The evaluation runner: a dataset × a profile × an agent → `results/<run>/`.
//!
//! Writes `config.toml` (the configuration in force), `episodes.jsonl` (one record per finished episode,
//! appended and flushed, so a rerun resumes; rewritten sorted by episode key at the end, so the file does not
//! depend on the thread count), `summary.json` and `summary.md`. Episodes run in parallel, grouped by scene so
//! each worker loads a scene once per group. An agent that errors or panics fails that episode only.

use crate::agents::EvalAgent;
use crate::runner::{run_episode_with, EpisodeRecord, EpisodeRun, FrameSink, Outcome, SceneWorld};
use crate::task::{resolve_scene, Dataset, Episode, Profile};
use api::TaskKind;
use serde::{Deserialize, Serialize};
use sim::render::Backend;
use sim::simulator::SimConfig;
use std::collections::{BTreeMap, BTreeSet};
use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::Instant;

/// What a run is, as saved in `config.toml`. Two runs with equal configs (shard aside) can be merged.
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
    /// Backends and models the agent uses (perception, VLM), as the agent reports them.
    #[serde(default)]
    pub backends: BTreeMap<String, String>,
    pub profile: Profile,
}

impl RunConfig {
    pub fn same_run_as(&self, o: &RunConfig) -> bool {
        let strip = |c: &RunConfig| RunConfig { shard: None, ..c.clone() };
        strip(self) == strip(o)
    }
}

/// Everything `evaluate` needs besides the agent factory.
pub struct EvalOptions {
    pub config: RunConfig,
    pub out_dir: PathBuf,
    pub jobs: usize,
    pub backend: Backend,
    pub navmesh_cache: Option<PathBuf>,
    /// Statistics of the run's shared backends (e.g. the VLM's calls, cache hits, failures, latency), asked for
    /// when the summary is written and put in `summary.json` under `backend_stats`.
    pub backend_stats: Option<BackendStatsFn>,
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

/// Aggregates: plain means over episodes (habitat-lab `benchmark.py`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Aggregate {
    pub num_episodes: usize,
    pub success: f64,
    pub spl: f64,
    pub soft_spl: f64,
    /// Mean over episodes whose final distance is finite.
    pub distance_to_goal: f64,
    /// 95 % intervals ([`crate::intervals`]): Wilson for SR, seeded bootstrap over episodes for SPL and SoftSPL.
    #[serde(default)]
    pub success_ci95: [f64; 2],
    #[serde(default)]
    pub spl_ci95: [f64; 2],
    #[serde(default)]
    pub soft_spl_ci95: [f64; 2],
}

/// One measure over a run's episodes: the mean over the episodes where it is finite, with a 95 % bootstrap interval.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MeasureSummary {
    pub episodes: usize,
    pub mean: f64,
    pub ci95: [f64; 2],
}

/// Every measure the records carry ([`crate::task::measures::registered`]), by name.
pub fn measure_summaries<'a>(recs: impl Iterator<Item = &'a EpisodeRecord>) -> BTreeMap<String, MeasureSummary> {
    let mut by: BTreeMap<String, Vec<f64>> = BTreeMap::new();
    for r in recs {
        for (k, v) in &r.measures {
            let e = by.entry(k.clone()).or_default();
            if let Some(v) = v {
                e.push(*v);
            }
        }
    }
    by.into_iter()
        .map(|(k, v)| {
            let mean = if v.is_empty() { 0.0 } else { v.iter().sum::<f64>() / v.len() as f64 };
            (k, MeasureSummary { episodes: v.len(), mean, ci95: crate::intervals::bootstrap_mean(&v, 2) })
        })
        .collect()
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    pub task: Option<TaskKind>,
    pub agent: String,
    pub profile: String,
    #[serde(flatten)]
    pub overall: Aggregate,
    /// Every measure of the run's list, from the records ([`measure_summaries`]).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub measures: BTreeMap<String, MeasureSummary>,
    pub per_category: BTreeMap<String, Aggregate>,
    pub per_scene: BTreeMap<String, Aggregate>,
    pub outcomes: BTreeMap<String, usize>,
    /// Failed episodes by their record's ground-truth `failure_mode` ([`crate::diagnosis`]).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub failure_modes: BTreeMap<String, usize>,
    /// Failed episodes by the agent's own `agent_reason` (`none` when it gave none).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub agent_reasons: BTreeMap<String, usize>,
    /// Whether any component had ground truth (`oracle.*` on): the figures are then an upper bound.
    #[serde(default)]
    pub upper_bound: bool,
    /// The components the profile granted ground truth to (`perception`, `vlm`, `follower`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub oracle: Vec<String>,
    pub backends: BTreeMap<String, String>,
    /// [`EvalOptions::backend_stats`] as of the end of the invocation that wrote this summary (they count that
    /// invocation's calls only: a resumed run's figures cover the episodes it ran).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub backend_stats: BTreeMap<String, serde_json::Value>,
}

pub fn aggregate<'a>(recs: impl Iterator<Item = &'a EpisodeRecord>) -> Aggregate {
    let mut a = Aggregate::default();
    let mut dn = 0usize;
    let (mut wins, mut spls, mut soft) = (0usize, Vec::new(), Vec::new());
    for r in recs {
        wins += (r.success > 0.0) as usize;
        spls.push(r.spl as f64);
        soft.push(r.soft_spl as f64);
        a.num_episodes += 1;
        a.success += r.success as f64;
        a.spl += r.spl as f64;
        a.soft_spl += r.soft_spl as f64;
        if let Some(d) = r.distance_to_goal {
            a.distance_to_goal += d as f64;
            dn += 1;
        }
    }
    if a.num_episodes > 0 {
        let n = a.num_episodes as f64;
        a.success /= n;
        a.spl /= n;
        a.soft_spl /= n;
    }
    if dn > 0 {
        a.distance_to_goal /= dn as f64;
    }
    a.success_ci95 = crate::intervals::wilson(wins, a.num_episodes);
    a.spl_ci95 = crate::intervals::bootstrap_mean(&spls, 0);
    a.soft_spl_ci95 = crate::intervals::bootstrap_mean(&soft, 1);
    a
}

pub fn summarize(cfg: &RunConfig, recs: &[EpisodeRecord]) -> Summary {
    let mut by_cat: BTreeMap<String, Vec<&EpisodeRecord>> = BTreeMap::new();
    let mut by_scene: BTreeMap<String, Vec<&EpisodeRecord>> = BTreeMap::new();
    let mut outcomes = BTreeMap::new();
    let mut failure_modes = BTreeMap::new();
    let mut agent_reasons = BTreeMap::new();
    for r in recs {
        if r.outcome != Outcome::Success {
            let mode = r.failure_mode.map(|m| m.as_str().to_string()).unwrap_or_else(|| "unknown".into());
            *failure_modes.entry(mode).or_insert(0) += 1;
            *agent_reasons.entry(r.agent_reason.clone().unwrap_or_else(|| "none".into())).or_insert(0) += 1;
        }
        by_cat.entry(r.object_category.clone()).or_default().push(r);
        by_scene.entry(r.key.split(':').next().unwrap_or("").to_string()).or_default().push(r);
        *outcomes.entry(serde_json::to_value(r.outcome).ok().and_then(|v| v.as_str().map(String::from)).unwrap_or_default()).or_insert(0) += 1;
    }
    Summary {
        task: Some(cfg.profile.task),
        agent: cfg.agent.clone(),
        profile: cfg.profile_name.clone(),
        overall: aggregate(recs.iter()),
        measures: measure_summaries(recs.iter()),
        per_category: by_cat.into_iter().map(|(k, v)| (k, aggregate(v.into_iter()))).collect(),
        per_scene: by_scene.into_iter().map(|(k, v)| (k, aggregate(v.into_iter()))).collect(),
        outcomes,
        failure_modes,
        agent_reasons: if agent_reasons.keys().all(|k| k == "none") { BTreeMap::new() } else { agent_reasons },
        upper_bound: cfg.profile.oracle.any(),
        oracle: cfg.profile.oracle.granted().into_iter().map(String::from).collect(),
        backends: cfg.backends.clone(),
        backend_stats: BTreeMap::new(),
    }
}

/// `summary.md`: the paper's Table 1 layout (SR and SPL per task, in percent), then breakdowns.
pub fn summary_markdown(s: &Summary) -> String {
    let mut md = String::new();
    let pct = |x: f64| format!("{:.1}", 100.0 * x);
    let (mut cols, task) = (["–", "–", "–", "–", "–", "–"].map(String::from), s.task.unwrap_or(TaskKind::On));
    let k = match task {
        TaskKind::Iin => 0,
        TaskKind::Tn => 2,
        TaskKind::On => 4,
    };
    cols[k] = pct(s.overall.success);
    cols[k + 1] = pct(s.overall.spl);
    md.push_str(&format!("# {} on {} ({} episodes)\n\n", s.agent, s.profile, s.overall.num_episodes));
    if s.upper_bound {
        md.push_str(&format!(
            "**Upper bound (oracle {}):** these components were given ground truth (`oracle.*` in `config.toml`), so the figures are not an agent's score.\n\n",
            s.oracle.join(", ")
        ));
    }
    md.push_str("| Method | IIN SR | IIN SPL | TN SR | TN SPL | ON SR | ON SPL |\n|---|---|---|---|---|---|---|\n");
    md.push_str(&format!("| {} | {} |\n\n", s.agent, cols.join(" | ")));
    let ci = |c: [f64; 2]| format!("[{:.1}, {:.1}]", 100.0 * c[0], 100.0 * c[1]);
    md.push_str(&format!("95 % intervals: SR {} (Wilson), SPL {} (bootstrap over episodes).\n\n", ci(s.overall.success_ci95), ci(s.overall.spl_ci95)));
    md.push_str(&format!(
        "SoftSPL {:.3}, mean final distance to goal {:.2} m.\n\nBackends: {}\n\n",
        s.overall.soft_spl,
        s.overall.distance_to_goal,
        s.backends.iter().map(|(k, v)| format!("{k} = {v}")).collect::<Vec<_>>().join("; ")
    ));
    if !s.measures.is_empty() {
        md.push_str("| measure | episodes | mean | 95 % |\n|---|---|---|---|\n");
        for (k, m) in &s.measures {
            md.push_str(&format!("| {k} | {} | {:.3} | [{:.3}, {:.3}] |\n", m.episodes, m.mean, m.ci95[0], m.ci95[1]));
        }
        md.push('\n');
    }
    md.push_str("| category | episodes | SR | SR 95 % | SPL | SoftSPL |\n|---|---|---|---|---|---|\n");
    for (c, a) in &s.per_category {
        md.push_str(&format!("| {c} | {} | {} | {} | {} | {:.3} |\n", a.num_episodes, pct(a.success), ci(a.success_ci95), pct(a.spl), a.soft_spl));
    }
    md.push_str("\n| scene | episodes | SR | SPL |\n|---|---|---|---|\n");
    for (c, a) in &s.per_scene {
        md.push_str(&format!("| {c} | {} | {} | {} |\n", a.num_episodes, pct(a.success), pct(a.spl)));
    }
    md.push_str("\n| outcome | episodes |\n|---|---|\n");
    for (o, n) in &s.outcomes {
        md.push_str(&format!("| {o} | {n} |\n"));
    }
    if !s.failure_modes.is_empty() {
        md.push_str("\n| failure mode (ground truth) | episodes |\n|---|---|\n");
        for (o, n) in &s.failure_modes {
            md.push_str(&format!("| {o} | {n} |\n"));
        }
    }
    if !s.agent_reasons.is_empty() {
        md.push_str("\n| agent's reason | episodes |\n|---|---|\n");
        for (o, n) in &s.agent_reasons {
            md.push_str(&format!("| {o} | {n} |\n"));
        }
    }
    for (k, v) in &s.backend_stats {
        if let Some(line) = v.get("line").and_then(|l| l.as_str()) {
            md.push_str(&format!("\n{k} — {line} (this invocation)\n"));
        }
    }
    md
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
    let tmp = path.with_extension("jsonl.tmp");
    std::fs::write(&tmp, text).map_err(|e| format!("{}: {e}", tmp.display()))?;
    std::fs::rename(&tmp, path).map_err(|e| format!("{}: {e}", path.display()))
}

/// Write summary.json and summary.md for these records, keeping the `backend_stats` an earlier summary.json in
/// `dir` has (e.g. when `mcnav report` rewrites it).
pub fn write_summary(dir: &Path, cfg: &RunConfig, recs: &[EpisodeRecord]) -> Result<Summary, String> {
    let old = std::fs::read_to_string(dir.join("summary.json")).ok().and_then(|t| serde_json::from_str::<Summary>(&t).ok());
    write_summary_with(dir, cfg, recs, old.map(|s| s.backend_stats).unwrap_or_default())
}

/// [`write_summary`] with these backend statistics.
pub fn write_summary_with(dir: &Path, cfg: &RunConfig, recs: &[EpisodeRecord], backend_stats: BTreeMap<String, serde_json::Value>) -> Result<Summary, String> {
    let mut s = summarize(cfg, recs);
    s.backend_stats = backend_stats;
    std::fs::write(dir.join("summary.json"), serde_json::to_string_pretty(&s).map_err(|e| e.to_string())?).map_err(|e| e.to_string())?;
    // Links to the run's plots and episode videos, when it has any (issue 8).
    let md = summary_markdown(&s) + &links_markdown(dir, recs);
    std::fs::write(dir.join("summary.md"), md).map_err(|e| e.to_string())?;
    Ok(s)
}

/// `<scene>_<episode>.mp4` for an episode key `<scene>:<episode>` (characters other than `A-Za-z0-9._-` become `_`).
pub fn video_file_name(key: &str) -> String {
    let s: String = key.chars().map(|c| if c.is_ascii_alphanumeric() || matches!(c, '.' | '-' | '_') { c } else { '_' }).collect();
    format!("{s}.mp4")
}

/// The plot files `mcnav report` makes under `plots/`, with their captions.
pub const PLOTS: [(&str, &str); 3] = [
    ("sr_spl_per_category.png", "SR and SPL per category"),
    ("success_vs_distance.png", "Success vs geodesic start distance"),
    ("outcomes.png", "Episode outcomes"),
];

/// The `summary.md` section linking the run's plots and each episode's video, when there are any.
pub fn links_markdown(dir: &Path, recs: &[EpisodeRecord]) -> String {
    let mut md = String::new();
    let plots: Vec<_> = PLOTS.iter().filter(|(f, _)| dir.join("plots").join(f).is_file()).collect();
    if !plots.is_empty() {
        md.push_str("\n## Plots\n\n");
        for (f, cap) in plots {
            md.push_str(&format!("![{cap}](plots/{f})\n\n"));
        }
    }
    let vids: Vec<(&EpisodeRecord, String)> = recs.iter().map(|r| (r, video_file_name(&r.key))).filter(|(_, f)| dir.join("videos").join(f).is_file()).collect();
    if !vids.is_empty() {
        md.push_str("\n## Videos\n\n| episode | category | outcome | steps | video |\n|---|---|---|---|---|\n");
        for (r, f) in vids {
            let o = serde_json::to_value(r.outcome).ok().and_then(|v| v.as_str().map(String::from)).unwrap_or_default();
            md.push_str(&format!("| {} | {} | {o} | {} | [{f}](videos/{f}) |\n", r.key, r.object_category, r.num_steps));
        }
    }
    md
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
    let ds = Dataset::load(Path::new(&cfg.episodes)).map_err(|e| e.to_string())?;
    check_task(&ds, cfg.profile.task, &cfg.episodes)?;
    let episodes = select_episodes(&ds, cfg.limit, cfg.shard);
    let dir = &opts.out_dir;
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let cfg_path = dir.join("config.toml");
    if cfg_path.is_file() {
        let old: RunConfig =
            toml::from_str(&std::fs::read_to_string(&cfg_path).map_err(|e| e.to_string())?).map_err(|e| format!("{}: {e}", cfg_path.display()))?;
        if old != *cfg {
            return Err(format!("{} holds a run with another configuration; resume only with the same options, or choose a new --out", dir.display()));
        }
    } else {
        std::fs::write(&cfg_path, toml::to_string_pretty(cfg).map_err(|e| e.to_string())?).map_err(|e| e.to_string())?;
    }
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
                    let world = resolve_scene(&scenes_root, &scene_id).and_then(|p| {
                        let dataset = scene_dataset_for(&scenes_root, cfg.scene_dataset.as_deref(), eps[0].scene_dataset_config.as_deref())?;
                        let scene = sim::scene::load_with(&p, dataset.as_ref()).map_err(|e| e.to_string())?;
                        let sc = SimConfig { backend: opts.backend, navmesh_cache: opts.navmesh_cache.clone(), ..Default::default() };
                        SceneWorld::new(scene, &cfg.profile, sc)
                    });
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
                                let run = EpisodeRun { episode: ep, profile: &cfg.profile, text_goal: text, seed, interrupt };
                                let mut sink = sinks.and_then(|f| f.open(w, &run, agent.name()));
                                let Some(r) = run_episode_with(w, &mut agent, &run, sink.as_deref_mut().map(|s| s as &mut dyn FrameSink)) else { return };
                                if let Some(s) = sink {
                                    s.finish(&r);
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
                        let mut st = stats.lock().unwrap();
                        st.0 += 1;
                        st.1 .0 += rec.success as f64;
                        st.1 .1 += rec.spl as f64;
                        let left = total.saturating_sub(st.0);
                        let eta = started.elapsed().as_secs_f64() / fd as f64 * left as f64 / opts.jobs.max(1) as f64;
                        on_progress(&Progress { done: st.0, total, record: &rec, success_rate: st.1 .0 / st.0 as f64, spl: st.1 .1 / st.0 as f64, eta_s: eta });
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
    write_summary_with(dir, cfg, &recs, opts.backend_stats.as_ref().map(|f| f()).unwrap_or_default())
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

/// Combine shard runs into one: configs must agree (shard aside) and no episode may appear twice. Each shard's
/// `backend_stats` are kept under `"<name> (<shard folder>)"`.
pub fn merge(runs: &[PathBuf], out: &Path) -> Result<Summary, String> {
    let mut cfg: Option<RunConfig> = None;
    let mut recs: Vec<EpisodeRecord> = Vec::new();
    let mut backend_stats = BTreeMap::new();
    let mut seen = BTreeSet::new();
    for r in runs {
        let p = r.join("config.toml");
        let c: RunConfig =
            toml::from_str(&std::fs::read_to_string(&p).map_err(|e| format!("{}: {e}", p.display()))?).map_err(|e| format!("{}: {e}", p.display()))?;
        match &cfg {
            Some(c0) if !c0.same_run_as(&c) => {
                return Err(format!("{}: configuration differs from {} (only --shard may differ)", p.display(), runs[0].display()))
            }
            _ => {}
        }
        cfg.get_or_insert(c);
        // Each shard's backend statistics, kept apart (latency percentiles do not add up).
        if let Some(sum) = std::fs::read_to_string(r.join("summary.json")).ok().and_then(|t| serde_json::from_str::<Summary>(&t).ok()) {
            let shard = r.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
            for (k, v) in sum.backend_stats {
                backend_stats.insert(format!("{k} ({shard})"), v);
            }
        }
        for rec in read_records(&r.join("episodes.jsonl"))? {
            if !seen.insert(rec.key.clone()) {
                return Err(format!("episode {} appears in more than one run", rec.key));
            }
            recs.push(rec);
        }
    }
    let mut cfg = cfg.ok_or("merge needs at least one run")?;
    cfg.shard = None;
    std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
    std::fs::write(out.join("config.toml"), toml::to_string_pretty(&cfg).map_err(|e| e.to_string())?).map_err(|e| e.to_string())?;
    write_records_sorted(&out.join("episodes.jsonl"), &mut recs)?;
    write_summary_with(out, &cfg, &recs, backend_stats)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn merge_keeps_each_shards_backend_stats_apart() {
        let dir = tempfile::tempdir().unwrap();
        let profile = Profile::resolve("mcnav-on", &[]).unwrap();
        let cfg = RunConfig {
            profile_name: "mcnav-on".into(),
            agent: "a".into(),
            episodes: "e".into(),
            scenes: "s".into(),
            scene_dataset: None,
            seed: 0,
            limit: None,
            shard: None,
            backends: Default::default(),
            profile,
        };
        let mut runs = Vec::new();
        for (i, calls) in [(0, 3), (1, 5)] {
            let r = dir.path().join(format!("shard{i}"));
            std::fs::create_dir_all(&r).unwrap();
            let c = RunConfig { shard: Some([i, 2]), ..cfg.clone() };
            std::fs::write(r.join("config.toml"), toml::to_string_pretty(&c).unwrap()).unwrap();
            std::fs::write(r.join("episodes.jsonl"), "").unwrap();
            let stats = BTreeMap::from([("vlm".to_string(), serde_json::json!({"total": {"calls": calls}}))]);
            write_summary_with(&r, &c, &[], stats).unwrap();
            runs.push(r);
        }
        let s = merge(&runs, &dir.path().join("merged")).unwrap();
        assert_eq!(s.backend_stats.len(), 2);
        assert_eq!(s.backend_stats["vlm (shard0)"]["total"]["calls"], 3);
        assert_eq!(s.backend_stats["vlm (shard1)"]["total"]["calls"], 5);
    }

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
