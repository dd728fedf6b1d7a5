//! `mcnav replay`, `mcnav report` and `mcnav bench video`: glue over the `video` crate.

use anyhow::{anyhow, bail, Result};
use bench::agents::EvalAgent;
use bench::eval::{read_records, write_summary, RunConfig};
use sim::render::Backend;
use std::path::PathBuf;
use video::replay::{replay as replay_episode, ReplayOptions};

#[derive(clap::Args)]
pub struct ReplayArgs {
    /// The run folder (`results/RUN`).
    pub run: PathBuf,
    /// Episode key `<scene>:<episode_id>`, or an episode id unique in the run.
    #[arg(long)]
    pub episode: String,
    /// Output MP4 (default `RUN/videos/<scene>_<episode>.mp4`).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Renderer (default: the one the run requested).
    #[arg(long)]
    pub backend: Option<Backend>,
    /// Dataset path, when the run's `episodes` path does not resolve from here.
    #[arg(long)]
    pub episodes: Option<PathBuf>,
    /// Scenes root, when the run's `scenes` path does not resolve from here.
    #[arg(long)]
    pub scenes: Option<PathBuf>,
    /// Also save video frame K as PNG: `K:FILE` (K a frame index or `last`); repeatable.
    #[arg(long = "still")]
    pub stills: Vec<String>,
    /// Play the recorded actions only, without the run's agent (the harness map, no detections or strategy).
    #[arg(long)]
    pub no_agent: bool,
    /// VLM response cache to answer from (offline), when the run used the OpenAI backend; default: the run's
    /// `agent.vlm.cache_dir`.
    #[arg(long = "vlm-cache")]
    pub vlm_cache: Option<PathBuf>,
}

/// The run's agent, rebuilt from its saved config, for the replay to shadow. The VLM must not be asked again:
/// an OpenAI backend answers from the run's response cache in offline mode (a miss is the agent's VLM failure,
/// handled as in the run), the oracle VLM is a pure function of its seed.
fn shadow_agent(cfg: &RunConfig, vlm_cache: Option<&PathBuf>) -> Result<EvalAgent, String> {
    let mut profile = cfg.profile.clone();
    if let Some(toml::Value::Table(v)) = profile.agent.get_mut("vlm") {
        let openai = v.get("backend").and_then(|b| b.as_str()).is_some_and(|b| b.parse::<agent::vlm::BackendKind>() == Ok(agent::vlm::BackendKind::Openai));
        if openai {
            if let Some(d) = vlm_cache {
                v.insert("cache_dir".into(), toml::Value::String(d.display().to_string()));
            }
            match v.get("cache_dir").and_then(|d| d.as_str()) {
                Some(d) if std::path::Path::new(d).is_dir() => {}
                Some(d) => return Err(format!("the run's VLM cache {d} is not a directory here: pass --vlm-cache DIR (or --no-agent)")),
                None => {
                    return Err(
                        "the run used the OpenAI VLM without a response cache, so its answers cannot be replayed offline: pass --vlm-cache DIR or --no-agent"
                            .into(),
                    )
                }
            }
            v.insert("offline".into(), toml::Value::Boolean(true));
        }
    }
    crate::eval_cmd::make_agent(&cfg.agent, &profile)
}

fn parse_still(s: &str) -> Result<(u32, PathBuf)> {
    let (k, f) = s.split_once(':').ok_or_else(|| anyhow!("--still '{s}' must be K:FILE"))?;
    let k = if k == "last" { u32::MAX } else { k.parse().map_err(|_| anyhow!("--still '{s}': K must be a frame index or 'last'"))? };
    Ok((k, PathBuf::from(f)))
}

pub fn replay(a: ReplayArgs) -> Result<()> {
    let stills = a.stills.iter().map(|s| parse_still(s)).collect::<Result<Vec<_>>>()?;
    let o = ReplayOptions {
        run_dir: a.run,
        episode: a.episode,
        out: a.out,
        backend: a.backend,
        episodes: a.episodes,
        scenes: a.scenes,
        navmesh_cache: crate::cli_util::navmesh_cache_dir(),
        stills,
    };
    let vlm_cache = a.vlm_cache.clone();
    let build = move |cfg: &RunConfig| shadow_agent(cfg, vlm_cache.as_ref());
    let r = replay_episode(&o, if a.no_agent { None } else { Some(&build) }).map_err(|e| anyhow!(e))?;
    let v = &r.video;
    println!("wrote {} ({} frames, {}x{}, {:.0} KiB, {:.1} s)", r.out.display(), v.frames, v.width, v.height, v.bytes as f64 / 1024.0, r.wall_s);
    for (_, p) in &o.stills {
        println!("wrote {}", p.display());
    }
    println!("compose_ms_per_frame={:.2} encode_ms_per_frame={:.2}", v.compose_ms_per_frame, v.encode_ms_per_frame);
    match (&r.divergence, r.shadowed) {
        (Some(d), _) => eprintln!("warning: the run's agent diverged from the record at {d}; the recorded actions were executed, its map and overlays after that step are not the run's"),
        (None, true) => println!("agent: the run's agent chose every recorded action (its map and overlays are the run's)"),
        (None, false) => println!("agent: not replayed (--no-agent): the harness map, no detections or strategy"),
    }
    match &r.record_check {
        Ok(()) => println!("record: replayed actions and measures equal the run's"),
        Err(e) => println!("record: DIFFERS from the run's: {e}"),
    }
    match r.frames_match() {
        Some(true) => println!("frames: identical to the original run's (raw_frames_xxh3 {})", v.raw_frames_xxh3),
        Some(false) => println!(
            "frames: DIFFER from the original run's ({} vs {})",
            v.raw_frames_xxh3,
            r.original.as_ref().map(|o| o.raw_frames_xxh3.as_str()).unwrap_or("")
        ),
        None => println!("frames: the run wrote no video of this episode to compare with (raw_frames_xxh3 {})", v.raw_frames_xxh3),
    }
    match r.stream_matches() {
        Some(true) => println!("video: encoded stream identical to the original's (video_stream_sha256 {})", v.video_stream_sha256),
        Some(false) => println!(
            "video: encoded stream differs from the original's (the panels differ: {})",
            if r.divergence.is_some() {
                "the agent diverged"
            } else if r.shadowed {
                "the video code changed since the run"
            } else {
                "--no-agent shows the harness map and no overlays"
            }
        ),
        None => {}
    }
    if r.record_check.is_err() || r.frames_match() == Some(false) {
        bail!("the replay does not reproduce the run");
    }
    Ok(())
}

pub fn report(run: &std::path::Path) -> Result<()> {
    let cfg_path = run.join("config.toml");
    let cfg: RunConfig = toml::from_str(&std::fs::read_to_string(&cfg_path).map_err(|e| anyhow!("{}: {e}", cfg_path.display()))?)
        .map_err(|e| anyhow!("{}: {e}", cfg_path.display()))?;
    let recs = read_records(&run.join("episodes.jsonl")).map_err(|e| anyhow!(e))?;
    if recs.is_empty() {
        bail!("{}: no episode records", run.display());
    }
    for p in video::report::write_plots(run, &recs).map_err(|e| anyhow!(e))? {
        println!("wrote {}", p.display());
    }
    write_summary(run, &cfg, &recs).map_err(|e| anyhow!(e))?;
    println!("wrote {} (links the plots and videos)", run.join("summary.md").display());
    Ok(())
}

pub fn bench(scene: sim::scene::Scene, cfg: sim::simulator::SimConfig, steps: usize, seed: u64, out: &std::path::Path) -> Result<()> {
    let b = video::bench_video::bench_video(scene, cfg, steps, seed, out).map_err(|e| anyhow!(e))?;
    println!("renderer: {}", b.renderer);
    println!("observation: {}x{}  video frame: {}x{}  frames: {}", b.obs_size.0, b.obs_size.1, b.video_size.0, b.video_size.1, b.frames);
    println!("render_readback_ms_per_frame: {:.3}", b.render_ms);
    println!("compose_ms_per_frame: {:.3}  (map update, panels, text, raw frame hash)", b.compose_ms);
    println!("encode_ms_per_frame: {:.3}  (RGB->YUV + H.264)", b.encode_ms);
    println!("mux_ms_total: {:.2}  file: {} ({:.0} KiB)", b.mux_ms, out.display(), b.bytes as f64 / 1024.0);
    println!("video_over_render={:.3}", (b.compose_ms + b.encode_ms) / b.render_ms);
    Ok(())
}
