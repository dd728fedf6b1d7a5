//! `mcnav eval`, `mcnav merge`, `mcnav profiles`, `mcnav episodes generate`: glue over `bench::eval` and
//! `bench::task`.

use anyhow::{anyhow, bail, Result};
use api::TaskKind;
use bench::agents::EvalAgent;
use bench::eval::{evaluate, merge, EvalOptions, Progress, RunConfig};
use bench::task::generate::{find_scenes, generate, DistanceTarget, EasyKeep, GenerateOptions};
use bench::task::{profile, Profile};
use sim::render::Backend;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};

static INTERRUPT: AtomicBool = AtomicBool::new(false);

/// What an evaluation runs: profile, dataset, scenes and how (shared by `mcnav eval` and `mcnav ablate`).
#[derive(clap::Args, Clone)]
pub struct RunArgs {
    /// Bundled profile name (`mcnav profiles`) or a TOML file.
    #[arg(long)]
    pub profile: String,
    /// Dataset split folder or split file (`…/val/` or `…/val/val.json.gz`).
    #[arg(long)]
    pub episodes: PathBuf,
    /// Root that episodes' `scene_id`s resolve under.
    #[arg(long, default_value = "scenes")]
    pub scenes: PathBuf,
    /// Run only the first N episodes (sorted by key).
    #[arg(long, value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..))]
    pub limit: Option<usize>,
    /// Parallel episodes.
    #[arg(short = 'j', long, default_value_t = 1, value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..))]
    pub jobs: usize,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Override a profile key: `--set body.sliding=true` (repeatable; values in TOML syntax).
    #[arg(long = "set")]
    pub overrides: Vec<String>,
    #[arg(long, default_value = "auto")]
    pub backend: Backend,
    #[command(flatten)]
    pub vlm: crate::vlm_cmd::VlmOpts,
}

#[derive(clap::Args, Clone)]
pub struct EvalArgs {
    #[command(flatten)]
    pub run: RunArgs,
    /// Agent: shortest-path, random, forward (harness agents) or an MCNav agent.
    #[arg(long)]
    pub agent: String,
    /// Output folder `results/RUN`; rerunning with the same options resumes it.
    #[arg(long)]
    pub out: PathBuf,
    /// `I/N`: run every N-th episode starting at I (combine shards with `mcnav merge`). `auto`: I and N from a
    /// Slurm array task's environment; `auto/N`: I from a Kubernetes Indexed Job's `JOB_COMPLETION_INDEX`.
    #[arg(long, value_parser = crate::cluster::parse_shard)]
    pub shard: Option<crate::cluster::ShardSpec>,
    /// Print the summary table when done (on by default).
    #[arg(long, default_value_t = false)]
    pub quiet: bool,
    /// Episode videos: none, failures (episodes that did not succeed) or all, to OUT/videos/<scene>_<episode>.mp4.
    #[arg(long, default_value = "none")]
    pub video: video::VideoMode,
    /// habitat-sim scene-dataset config for every scene (e.g. HM3D's
    /// `hm3d_annotated_basis.scene_dataset_config.json`); an episode's `scene_dataset_config` overrides it.
    #[arg(long)]
    pub scene_dataset: Option<PathBuf>,
    /// Do not diagnose failed episodes from ground truth (no `failure_mode`): the renderer then reads the
    /// instance ids back only when an oracle or a video needs them. Recorded as `diagnosis = false`.
    #[arg(long, default_value_t = false)]
    pub no_diagnosis: bool,
    /// Render the `-j` workers' views in shared GPU submissions: auto (when the adapter is a GPU and `-j` > 1),
    /// on, or off. The records are the same either way.
    #[arg(long, default_value = "auto", value_parser = ["auto", "on", "off"])]
    pub batch_render: String,
}

/// Build agents by name: the harness agents, or the MCNav agents from the `agent` crate.
pub fn make_agent(name: &str, profile: &Profile) -> Result<EvalAgent, String> {
    crate::agents::make(name, profile).ok_or_else(|| format!("unknown agent '{name}' (known: {})", crate::agents::names().join(", ")))?
}

pub fn eval(a: EvalArgs) -> Result<()> {
    let s = run_eval(&a)?;
    if !a.quiet {
        print!("{}", bench::eval::summary_markdown(&s));
    }
    Ok(())
}

/// Whether Ctrl-C stopped the last [`run_eval`].
pub fn interrupted() -> bool {
    INTERRUPT.load(Ordering::SeqCst)
}

/// Run (or resume) one evaluation and return its summary.
pub fn run_eval(a: &EvalArgs) -> Result<bench::eval::Summary> {
    let mut overrides = a.run.overrides.clone();
    if !a.run.vlm.is_empty() && a.agent != "mcnav" {
        bail!("the --vlm… flags configure the full agent's VLM: they need --agent mcnav (got '{}')", a.agent);
    }
    overrides.extend(a.run.vlm.overrides());
    if a.agent == "shortest-path" {
        // The follower is privileged: it reads the navmesh, and the saved config says so.
        overrides.push("oracle.follower=true".into());
    }
    let profile = Profile::resolve(&a.run.profile, &overrides).map_err(|e| anyhow!(e))?;
    let shard = a.shard.map(|s| s.resolve(&|k| std::env::var(k).ok())).transpose().map_err(|e| anyhow!(e))?;
    // Fail early on an unknown agent or a bad agent config.
    let probe = make_agent(&a.agent, &profile).map_err(|e| anyhow!(e))?;
    let mut backends = crate::agents::backends(&a.agent, &profile);
    backends.insert("oracle".into(), if profile.oracle.any() { format!("{} (upper bound)", profile.oracle.granted().join(", ")) } else { "none".into() });
    // Which of the agent's components receive ground truth (its declared needs, all granted or it was refused).
    let received: Vec<&str> = if probe.needs_follower() { vec!["follower"] } else { probe.oracle_needs().names() };
    backends.insert("oracle_received".into(), if received.is_empty() { "none".into() } else { received.join(", ") });
    backends.insert("renderer_requested".into(), a.run.backend.as_str().into());
    let source = match profile.navmesh.source {
        sim::nav::NavmeshSource::Rebuild => "baked for the body",
        sim::nav::NavmeshSource::File => "the scene's .navmesh file, else baked for the body",
    };
    let motion = match profile.body.motion {
        sim::body::Motion::Navmesh => "navmesh step filter",
        sim::body::Motion::Physics => "physics sweep",
    };
    backends.insert("navmesh".into(), format!("recast/detour 1.6.0 ({source}); motion: {motion}"));
    drop(probe);
    let config = RunConfig {
        profile_name: a.run.profile.clone(),
        agent: a.agent.clone(),
        episodes: a.run.episodes.display().to_string(),
        scenes: a.run.scenes.display().to_string(),
        scene_dataset: a.scene_dataset.as_ref().map(|p| p.display().to_string()),
        seed: a.run.seed,
        limit: a.run.limit,
        shard,
        renderers: Vec::new(),
        backends,
        diagnosis: !a.no_diagnosis,
        profile: profile.clone(),
    };
    if let Some(p) = &a.scene_dataset {
        sim::scene::SceneDatasetConfig::load(p).map_err(|e| anyhow!(e))?;
    }
    let (stats_agent, stats_profile) = (a.agent.clone(), profile.clone());
    let vlm_stats = move || crate::agents::vlm_stats(&stats_agent, &stats_profile);
    let backend_stats: bench::eval::BackendStatsFn = {
        let vlm_stats = vlm_stats.clone();
        std::sync::Arc::new(move || {
            let mut m = std::collections::BTreeMap::new();
            if let Some(s) = vlm_stats() {
                let mut v = serde_json::to_value(&s).unwrap_or_default();
                v["line"] = serde_json::Value::String(s.progress_line());
                m.insert("vlm".to_string(), v);
            }
            m
        })
    };
    let opts = EvalOptions {
        config,
        out_dir: a.out.clone(),
        jobs: a.run.jobs.max(1),
        backend: a.run.backend,
        navmesh_cache: crate::cli_util::navmesh_cache_dir(),
        batch_render: a.batch_render.parse().map_err(|e: String| anyhow!(e))?,
        backend_stats: Some(backend_stats),
    };
    // Ctrl-C, and SIGTERM (what Slurm and Kubernetes send before they stop or requeue a task): stop starting
    // episodes, keep every finished one; a second signal quits at once.
    let _ = ctrlc::set_handler(|| {
        if INTERRUPT.swap(true, Ordering::SeqCst) {
            std::process::exit(130);
        }
        eprintln!("\ninterrupt: finishing the episodes in flight is skipped; finished episodes are saved. Interrupt again to quit at once.");
    });
    let name = a.agent.clone();
    let progress = |p: &Progress| {
        let r = p.record;
        let vlm = vlm_stats().map(|s| format!(" | {}", s.progress_line())).unwrap_or_default();
        eprintln!(
            "[{}/{}] SR {:.3} SPL {:.3} ETA {:.0}s {:.1} steps/s | {} {:?} steps {} d={}{vlm}",
            p.done,
            p.total,
            p.success_rate,
            p.spl,
            p.eta_s,
            p.steps_per_s,
            r.key,
            r.outcome,
            r.num_steps,
            r.distance_to_goal.map(|d| format!("{d:.2}")).unwrap_or("inf".into())
        );
    };
    let factory = |profile: &Profile| make_agent(&name, profile);
    let sinks = video::VideoSinks { mode: a.video, dir: a.out.join("videos") };
    let sinks = (a.video != video::VideoMode::None).then_some(&sinks as &dyn bench::eval::SinkFactory);
    let s = evaluate(&opts, &|| factory(&profile), sinks, &INTERRUPT, &progress).map_err(|e| anyhow!(e))?;
    if INTERRUPT.load(Ordering::SeqCst) {
        eprintln!("interrupted: rerun the same command to resume {}", a.out.display());
    }
    Ok(s)
}

pub fn merge_cmd(runs: &[PathBuf], out: &std::path::Path, partial: bool) -> Result<()> {
    let s = merge(runs, out, partial).map_err(|e| anyhow!(e))?;
    print!("{}", bench::eval::summary_markdown(&s));
    Ok(())
}

pub fn profiles() {
    for (name, text) in profile::BUNDLED {
        let p = Profile::resolve(name, &[]).expect("bundled profiles are valid");
        let _ = text;
        println!("{name:<16} {:<4} {}", p.task.as_str(), p.description);
    }
}

#[derive(clap::Args)]
pub struct GenerateArgs {
    #[arg(long)]
    pub task: TaskKind,
    /// Folder of scenes (`DIR/NAME/NAME.glb` or `.obj`).
    #[arg(long)]
    pub scenes: PathBuf,
    #[arg(long, default_value_t = 10)]
    pub per_scene: usize,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Output split folder, e.g. `episodes/on/val` (its name is the split).
    #[arg(long)]
    pub out: PathBuf,
    #[arg(long, default_value = "auto")]
    pub backend: Backend,
    /// How often near-straight-line episodes (geodesic/euclidean ratio ≤ 1.1) are kept: `habitat` (habitat-lab's
    /// `20 (r − 0.98)²`) or a fixed probability.
    #[arg(long, default_value = "habitat", value_parser = parse_easy_keep)]
    pub easy_keep: EasyKeep,
    /// A Habitat split whose start distances (`info.geodesic_distance`) the new split follows, e.g.
    /// `../shared/data/habitat-episodes/objectnav_hm3d_v1/val_mini` (see `bench/src/task/sampling.rs`).
    #[arg(long)]
    pub target_distances: Option<PathBuf>,
    /// Shortest and longest geodesic start distance (habitat's generator: 1 and 30 m).
    #[arg(long, default_value_t = 1.0)]
    pub min_geodesic_m: f32,
    #[arg(long, default_value_t = 30.0)]
    pub max_geodesic_m: f32,
}

fn parse_easy_keep(s: &str) -> Result<EasyKeep, String> {
    EasyKeep::parse(s)
}

/// What `episodes generate` writes beside a split as `generation.json`: the options (target included) and the
/// start distances it reached, so a split says how it was made.
#[derive(serde::Serialize)]
struct GenerationRecord<'a> {
    command: String,
    options: &'a GenerateOptions,
    scenes: Vec<String>,
    episodes: usize,
    /// Per target bin: its lower edge (m), the share of the split's episodes in it, the target's weight.
    #[serde(skip_serializing_if = "Option::is_none")]
    reached: Option<Vec<(f32, f64, f64)>>,
}

pub fn generate_cmd(a: GenerateArgs) -> Result<()> {
    let scenes = find_scenes(&a.scenes).map_err(|e| anyhow!(e))?;
    if scenes.is_empty() {
        bail!("{}: no scenes (expected NAME/NAME.glb or NAME/NAME.obj folders)", a.scenes.display());
    }
    if !(a.min_geodesic_m > 0.0 && a.max_geodesic_m > a.min_geodesic_m) {
        bail!("--min-geodesic-m {} and --max-geodesic-m {}: expected 0 < min < max", a.min_geodesic_m, a.max_geodesic_m);
    }
    let target = match &a.target_distances {
        Some(p) => Some(DistanceTarget::from_split(p, a.max_geodesic_m).map_err(|e| anyhow!("--target-distances: {e}"))?),
        None => None,
    };
    let opts = GenerateOptions {
        task: a.task,
        per_scene: a.per_scene,
        seed: a.seed,
        easy_keep: a.easy_keep.clone(),
        target,
        min_geodesic_m: a.min_geodesic_m,
        max_geodesic_m: a.max_geodesic_m,
        ..Default::default()
    };
    let ds = generate(&scenes, &opts, a.backend, crate::cli_util::navmesh_cache_dir().as_deref(), &|m| eprintln!("{m}")).map_err(|e| anyhow!(e))?;
    ds.save(&a.out).map_err(|e| anyhow!(e.to_string()))?;
    let reached = opts.target.as_ref().map(|t| {
        let n = ds.episodes.len().max(1) as f64;
        (0..t.weights.len())
            .map(|i| {
                let (lo, hi) = t.bin_range(i);
                let k = ds.episodes.iter().filter(|e| e.info.geodesic_distance.is_some_and(|d| d as f32 >= lo && (d as f32) < hi)).count();
                (lo, k as f64 / n, t.weights[i])
            })
            .collect()
    });
    let rec = GenerationRecord {
        command: std::iter::once("mcnav".to_string()).chain(std::env::args().skip(1)).collect::<Vec<_>>().join(" "),
        options: &opts,
        scenes: scenes.iter().map(|s| s.scene_id.clone()).collect(),
        episodes: ds.episodes.len(),
        reached,
    };
    let path = a.out.join("generation.json");
    std::fs::write(&path, serde_json::to_string_pretty(&rec)?).map_err(|e| anyhow!("{}: {e}", path.display()))?;
    println!("wrote {} {} episodes to {}", ds.episodes.len(), a.task.as_str(), a.out.display());
    Ok(())
}
