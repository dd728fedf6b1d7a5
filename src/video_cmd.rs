//! `mcnav replay`, `mcnav report` and `mcnav bench video`: glue over `sim::video`.

use anyhow::{anyhow, bail, Result};
use sim::harness::eval::{read_records, write_summary, RunConfig};
use sim::render::Backend;
use sim::video::replay::{replay as replay_episode, ReplayOptions};
use std::path::PathBuf;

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
}

fn parse_still(s: &str) -> Result<(u32, PathBuf)> {
    let (k, f) = s.split_once(':').ok_or_else(|| anyhow!("--still '{s}' must be K:FILE"))?;
    let k = if k == "last" { u32::MAX } else { k.parse().map_err(|_| anyhow!("--still '{s}': K must be a frame index or 'last'"))? };
    Ok((k, PathBuf::from(f)))
}

pub fn replay(a: ReplayArgs) -> Result<()> {
    let stills = a.stills.iter().map(|s| parse_still(s)).collect::<Result<Vec<_>>>()?;
    let o = ReplayOptions { run_dir: a.run, episode: a.episode, out: a.out, backend: a.backend, episodes: a.episodes, scenes: a.scenes, navmesh_cache: crate::cli_util::navmesh_cache_dir(), stills };
    let r = replay_episode(&o).map_err(|e| anyhow!(e))?;
    let v = &r.video;
    println!("wrote {} ({} frames, {}x{}, {:.0} KiB, {:.1} s)", r.out.display(), v.frames, v.width, v.height, v.bytes as f64 / 1024.0, r.wall_s);
    for (_, p) in &o.stills {
        println!("wrote {}", p.display());
    }
    println!("compose_ms_per_frame={:.2} encode_ms_per_frame={:.2}", v.compose_ms_per_frame, v.encode_ms_per_frame);
    match &r.record_check {
        Ok(()) => println!("record: replayed actions and measures equal the run's"),
        Err(e) => println!("record: DIFFERS from the run's: {e}"),
    }
    match r.frames_match() {
        Some(true) => println!("frames: identical to the original run's (raw_frames_xxh3 {})", v.raw_frames_xxh3),
        Some(false) => println!("frames: DIFFER from the original run's ({} vs {})", v.raw_frames_xxh3, r.original.as_ref().map(|o| o.raw_frames_xxh3.as_str()).unwrap_or("")),
        None => println!("frames: the run wrote no video of this episode to compare with (raw_frames_xxh3 {})", v.raw_frames_xxh3),
    }
    match r.stream_matches() {
        Some(true) => println!("video: encoded stream identical to the original's (video_stream_sha256 {})", v.video_stream_sha256),
        Some(false) => println!("video: encoded stream differs from the original's (the panels differ: the agent's map and strategy are not replayed, or the video code changed)"),
        None => {}
    }
    if r.record_check.is_err() || r.frames_match() == Some(false) {
        bail!("the replay does not reproduce the run");
    }
    Ok(())
}

pub fn report(run: &std::path::Path) -> Result<()> {
    let cfg_path = run.join("config.toml");
    let cfg: RunConfig = toml::from_str(&std::fs::read_to_string(&cfg_path).map_err(|e| anyhow!("{}: {e}", cfg_path.display()))?).map_err(|e| anyhow!("{}: {e}", cfg_path.display()))?;
    let recs = read_records(&run.join("episodes.jsonl")).map_err(|e| anyhow!(e))?;
    if recs.is_empty() {
        bail!("{}: no episode records", run.display());
    }
    for p in sim::video::report::write_plots(run, &recs).map_err(|e| anyhow!(e))? {
        println!("wrote {}", p.display());
    }
    write_summary(run, &cfg, &recs).map_err(|e| anyhow!(e))?;
    println!("wrote {} (links the plots and videos)", run.join("summary.md").display());
    Ok(())
}

pub fn bench(scene: sim::scene::Scene, cfg: sim::simulator::SimConfig, steps: usize, seed: u64, out: &std::path::Path) -> Result<()> {
    let b = sim::video::bench::bench_video(scene, cfg, steps, seed, out).map_err(|e| anyhow!(e))?;
    println!("renderer: {}", b.renderer);
    println!("observation: {}x{}  video frame: {}x{}  frames: {}", b.obs_size.0, b.obs_size.1, b.video_size.0, b.video_size.1, b.frames);
    println!("render_readback_ms_per_frame: {:.3}", b.render_ms);
    println!("compose_ms_per_frame: {:.3}  (map update, panels, text, raw frame hash)", b.compose_ms);
    println!("encode_ms_per_frame: {:.3}  (RGB->YUV + H.264)", b.encode_ms);
    println!("mux_ms_total: {:.2}  file: {} ({:.0} KiB)", b.mux_ms, out.display(), b.bytes as f64 / 1024.0);
    println!("video_over_render={:.3}", (b.compose_ms + b.encode_ms) / b.render_ms);
    Ok(())
}
