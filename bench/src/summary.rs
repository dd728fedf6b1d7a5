//! `summary.json` and `summary.md`: a run's aggregates (habitat-lab's plain means over episodes) with 95 %
//! intervals, breakdowns per category, scene, outcome and failure mode, the oracle label and the backends.

use crate::run_config::RunConfig;
use crate::runner::{EpisodeRecord, Outcome};
use api::TaskKind;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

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
    /// The render adapters the run used ([`RunConfig::renderers`]).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub renderers: Vec<String>,
    /// Episodes of the run that have no record (an interrupted run, a merge with `--partial`): the figures then
    /// cover the recorded episodes only.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub missing_episodes: usize,
    /// [`crate::eval::EvalOptions::backend_stats`] as of the end of the invocation that wrote this summary (they count that
    /// invocation's calls only: a resumed run's figures cover the episodes it ran).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub backend_stats: BTreeMap<String, serde_json::Value>,
    /// Wall time, steps/s and where the time went, for the invocation that wrote this summary (its episodes only:
    /// a resumed run's earlier episodes were timed by the invocation that ran them).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub throughput: Option<Throughput>,
}

/// [`Summary::throughput`].
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Throughput {
    /// Wall seconds of the invocation's episodes (from the first start to the last finish), episodes and steps
    /// it ran, worker threads.
    pub wall_s: f64,
    pub episodes: usize,
    pub steps: u64,
    pub jobs: usize,
    /// `steps / wall_s`: all workers together.
    pub steps_per_s: f64,
    /// Seconds per stage summed over the workers ([`crate::runner::StageTimes`]: `render`, `physics`, `agent`,
    /// the agent's own stages such as `perception` and `vlm`, `video`, `reset`; and `scene_load`: scene, navmesh
    /// and renderer set-up), and each stage's share of their sum.
    pub split_s: BTreeMap<String, f64>,
    pub split_share: BTreeMap<String, f64>,
}

impl Throughput {
    /// From the summed stage times of `episodes` episodes of `steps` steps run in `wall_s` on `jobs` workers.
    pub fn new(wall_s: f64, episodes: usize, steps: u64, jobs: usize, split: &crate::runner::StageTimes) -> Throughput {
        let total = split.total();
        Throughput {
            wall_s,
            episodes,
            steps,
            jobs,
            steps_per_s: if wall_s > 0.0 { steps as f64 / wall_s } else { 0.0 },
            split_s: split.0.clone(),
            split_share: split.0.iter().map(|(k, v)| (k.clone(), if total > 0.0 { v / total } else { 0.0 })).collect(),
        }
    }

    /// One line for `summary.md` and the console.
    pub fn line(&self) -> String {
        let mut parts: Vec<(&String, &f64)> = self.split_share.iter().collect();
        parts.sort_by(|a, b| b.1.total_cmp(a.1));
        let split: Vec<String> = parts.iter().map(|(k, v)| format!("{k} {:.0} %", **v * 100.0)).collect();
        format!(
            "{} steps of {} episodes in {:.1} s on {} worker(s): {:.1} steps/s; time: {}",
            self.steps,
            self.episodes,
            self.wall_s,
            self.jobs,
            self.steps_per_s,
            split.join(", ")
        )
    }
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
        renderers: cfg.renderers.clone(),
        missing_episodes: 0,
        backend_stats: BTreeMap::new(),
        throughput: None,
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
    if s.missing_episodes > 0 {
        md.push_str(&format!(
            "**Incomplete:** {} episodes of the run have no record; the figures cover the {} recorded.\n\n",
            s.missing_episodes, s.overall.num_episodes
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
    if !s.renderers.is_empty() {
        md.push_str(&format!("Renderer: {}\n\n", s.renderers.join("; ")));
    }
    if !s.measures.is_empty() {
        md.push_str("| measure | episodes | mean | 95 % |\n|---|---|---|---|\n");
        for (k, m) in &s.measures {
            md.push_str(&format!("| {k} | {} | {:.3} | [{:.3}, {:.3}] |\n", m.episodes, m.mean, m.ci95[0], m.ci95[1]));
        }
        md.push('\n');
    }
    // Per category and per scene, with the same intervals as the overall line (Wilson for SR, bootstrap for SPL).
    for (what, rows) in [("category", &s.per_category), ("scene", &s.per_scene)] {
        md.push_str(&format!("| {what} | episodes | SR | SR 95 % | SPL | SPL 95 % | SoftSPL |\n|---|---|---|---|---|---|---|\n"));
        for (c, a) in rows {
            md.push_str(&format!(
                "| {c} | {} | {} | {} | {} | {} | {:.3} |\n",
                a.num_episodes,
                pct(a.success),
                ci(a.success_ci95),
                pct(a.spl),
                ci(a.spl_ci95),
                a.soft_spl
            ));
        }
        md.push('\n');
    }
    md.push_str("| outcome | episodes |\n|---|---|\n");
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
    if let Some(t) = &s.throughput {
        md.push_str(&format!("\nThroughput (this invocation): {}\n", t.line()));
    }
    md
}

/// Write summary.json and summary.md for these records, keeping the `backend_stats` and `throughput` an earlier
/// summary.json in `dir` has (e.g. when `mcnav report` rewrites it).
pub fn write_summary(dir: &Path, cfg: &RunConfig, recs: &[EpisodeRecord]) -> Result<Summary, String> {
    let old = std::fs::read_to_string(dir.join("summary.json")).ok().and_then(|t| serde_json::from_str::<Summary>(&t).ok());
    let (stats, throughput) = old.map(|s| (s.backend_stats, s.throughput)).unwrap_or_default();
    let mut s = summarize(cfg, recs);
    s.backend_stats = stats;
    s.throughput = throughput;
    write_summary_file(dir, &s, recs)?;
    Ok(s)
}

/// [`write_summary`] with these backend statistics.
pub fn write_summary_with(dir: &Path, cfg: &RunConfig, recs: &[EpisodeRecord], backend_stats: BTreeMap<String, serde_json::Value>) -> Result<Summary, String> {
    let mut s = summarize(cfg, recs);
    s.backend_stats = backend_stats;
    write_summary_file(dir, &s, recs)?;
    Ok(s)
}

/// Write `s` as `summary.json` and `summary.md` (with links to the run's plots and videos), atomically.
pub fn write_summary_file(dir: &Path, s: &Summary, recs: &[EpisodeRecord]) -> Result<(), String> {
    let write = |name: &str, text: &str| {
        let p = dir.join(name);
        api::fsutil::write_atomic(&p, text.as_bytes()).map_err(|e| format!("{}: {e}", p.display()))
    };
    write("summary.json", &serde_json::to_string_pretty(s).map_err(|e| e.to_string())?)?;
    // Links to the run's plots and episode videos, when it has any (issue 8).
    write("summary.md", &(summary_markdown(s) + &links_markdown(dir, recs)))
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

fn is_zero(n: &usize) -> bool {
    *n == 0
}
