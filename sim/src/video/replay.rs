//! `mcnav replay`: rerun an episode's recorded actions through the simulator (no agent, no VLM) under the run's
//! saved configuration, and regenerate its video. Rendering and physics are deterministic, so the raw frames hash
//! to the original run's (checked against the original video's sidecar when there is one) and the replayed
//! measures equal the recorded ones.

use super::recorder::{EpisodeVideo, VideoSidecar};
use super::video_file_name;
use crate::body::Action;
use crate::harness::eval::{read_records, RunConfig};
use crate::harness::runner::{run_episode_with, EpisodeRecord, EpisodeRun, FrameSink, Outcome, SceneWorld};
use crate::harness::{Agent, AgentError, GoalSpec, Observation};
use crate::render::Backend;
use crate::simulator::SimConfig;
use crate::task::{resolve_scene, Dataset};
use std::path::PathBuf;
use std::sync::atomic::AtomicBool;
use std::time::Instant;

/// Plays back a recorded action string; errors when it runs out (as the original agent did, if it errored).
pub struct ReplayAgent {
    name: String,
    actions: Vec<Action>,
    next: usize,
}

impl ReplayAgent {
    pub fn new(rec: &EpisodeRecord) -> Result<ReplayAgent, String> {
        let actions = rec.actions.bytes().map(|b| b.checked_sub(b'0').and_then(Action::from_id).ok_or_else(|| format!("{}: bad action digit '{}'", rec.key, b as char))).collect::<Result<_, _>>()?;
        Ok(ReplayAgent { name: rec.agent.clone(), actions, next: 0 })
    }
}

impl Agent for ReplayAgent {
    fn name(&self) -> &str {
        &self.name
    }
    fn reset(&mut self, _goal: &GoalSpec) -> Result<(), AgentError> {
        self.next = 0;
        Ok(())
    }
    fn act(&mut self, _obs: &Observation) -> Result<Action, AgentError> {
        let a = self.actions.get(self.next).copied().ok_or_else(|| AgentError("replay: the record has no more actions".into()))?;
        self.next += 1;
        Ok(a)
    }
}

#[derive(Clone, Debug, Default)]
pub struct ReplayOptions {
    pub run_dir: PathBuf,
    /// Episode key `<scene>:<episode_id>`, or an episode id that is unique in the run.
    pub episode: String,
    /// Output MP4; default `RUN/videos/<scene>_<episode>.mp4`.
    pub out: Option<PathBuf>,
    /// Renderer; default: the one the run requested (`renderer_requested` in its config).
    pub backend: Option<Backend>,
    /// Override where the run's dataset and scenes are (paths in `config.toml` are relative to where it ran).
    pub episodes: Option<PathBuf>,
    pub scenes: Option<PathBuf>,
    pub navmesh_cache: Option<PathBuf>,
    /// Also write these composed frames as PNG: (frame index, path). Index `u32::MAX` = the last frame.
    pub stills: Vec<(u32, PathBuf)>,
}

#[derive(Clone, Debug)]
pub struct ReplayReport {
    pub out: PathBuf,
    pub video: VideoSidecar,
    /// The sidecar of the video the run wrote, read before it was replaced.
    pub original: Option<VideoSidecar>,
    /// `Ok` when the replayed measures and actions equal the record's; else what differs.
    pub record_check: Result<(), String>,
    pub wall_s: f64,
}

impl ReplayReport {
    /// Whether the raw frames hash as the original run's (`None`: the run wrote no video to compare with).
    pub fn frames_match(&self) -> Option<bool> {
        self.original.as_ref().map(|o| o.raw_frames_xxh3 == self.video.raw_frames_xxh3 && o.frames == self.video.frames)
    }
    /// Whether the encoded video stream is byte-identical to the original's (same composed frames).
    pub fn stream_matches(&self) -> Option<bool> {
        self.original.as_ref().map(|o| o.video_stream_sha256 == self.video.video_stream_sha256)
    }
}

/// Find a record by key or unique episode id.
pub fn find_record<'a>(recs: &'a [EpisodeRecord], id: &str) -> Result<&'a EpisodeRecord, String> {
    if let Some(r) = recs.iter().find(|r| r.key == id) {
        return Ok(r);
    }
    let m: Vec<_> = recs.iter().filter(|r| r.episode_id == id).collect();
    match m.as_slice() {
        [r] => Ok(r),
        [] => Err(format!("no episode '{id}' in the run (keys look like {})", recs.first().map(|r| r.key.as_str()).unwrap_or("<scene>:<id>"))),
        _ => Err(format!("episode id '{id}' is in several scenes; give the key <scene>:{id}")),
    }
}

/// Compare the replayed record with the original (events and error messages aside).
pub fn compare_records(orig: &EpisodeRecord, re: &EpisodeRecord) -> Result<(), String> {
    let mut diffs = Vec::new();
    if orig.actions != re.actions {
        diffs.push(format!("actions: {} recorded, {} replayed", orig.actions.len(), re.actions.len()));
    }
    // An agent error ends both the same way; the message differs.
    if orig.outcome != re.outcome && !(orig.outcome == Outcome::AgentError && re.outcome == Outcome::AgentError) {
        diffs.push(format!("outcome: {:?} vs {:?}", orig.outcome, re.outcome));
    }
    for (n, a, b) in [("success", orig.success, re.success), ("spl", orig.spl, re.spl), ("soft_spl", orig.soft_spl, re.soft_spl), ("path_length", orig.path_length, re.path_length)] {
        if a.to_bits() != b.to_bits() {
            diffs.push(format!("{n}: {a} vs {b}"));
        }
    }
    if orig.distance_to_goal.map(f32::to_bits) != re.distance_to_goal.map(f32::to_bits) {
        diffs.push(format!("distance_to_goal: {:?} vs {:?}", orig.distance_to_goal, re.distance_to_goal));
    }
    if (orig.num_steps, orig.collisions, orig.stop_called) != (re.num_steps, re.collisions, re.stop_called) {
        diffs.push(format!("steps/collisions/stop: {:?} vs {:?}", (orig.num_steps, orig.collisions, orig.stop_called), (re.num_steps, re.collisions, re.stop_called)));
    }
    if diffs.is_empty() {
        Ok(())
    } else {
        Err(diffs.join("; "))
    }
}

/// Replay one episode of a run and write its video.
pub fn replay(o: &ReplayOptions) -> Result<ReplayReport, String> {
    let t0 = Instant::now();
    let cfg_path = o.run_dir.join("config.toml");
    let cfg: RunConfig = toml::from_str(&std::fs::read_to_string(&cfg_path).map_err(|e| format!("{}: {e}", cfg_path.display()))?).map_err(|e| format!("{}: {e}", cfg_path.display()))?;
    let recs = read_records(&o.run_dir.join("episodes.jsonl"))?;
    let rec = find_record(&recs, &o.episode)?.clone();
    let ds_path = o.episodes.clone().unwrap_or_else(|| PathBuf::from(&cfg.episodes));
    let ds = Dataset::load(&ds_path).map_err(|e| format!("{}: {e}", ds_path.display()))?;
    let ep = ds.episodes.iter().find(|e| e.key() == rec.key).ok_or_else(|| format!("{}: episode {} is not in the dataset", ds_path.display(), rec.key))?;
    let scenes = o.scenes.clone().unwrap_or_else(|| PathBuf::from(&cfg.scenes));
    let scene_path = resolve_scene(&scenes, &ep.scene_id)?;
    let scene = crate::scene::load(&scene_path).map_err(|e| format!("{}: {e}", scene_path.display()))?;
    let backend = o.backend.unwrap_or_else(|| cfg.backends.get("renderer_requested").and_then(|b| b.parse().ok()).unwrap_or_default());
    let sc = SimConfig { backend, navmesh_cache: o.navmesh_cache.clone(), ..Default::default() };
    let mut world = SceneWorld::new(scene, &cfg.profile, sc)?;
    let text = ep.goal_key().and_then(|k| ds.text_goals.get(&k));
    let mut agent = ReplayAgent::new(&rec)?;
    let mut video = EpisodeVideo::new(&mut world, ep, &cfg.profile, text, &rec.agent)?;
    let last = rec.num_steps;
    video.keep_frames = Some(o.stills.iter().map(|(k, _)| if *k == u32::MAX { last } else { *k }).collect());
    let interrupt = AtomicBool::new(false);
    let run = EpisodeRun { episode: ep, profile: &cfg.profile, text_goal: text, seed: rec.seed, interrupt: &interrupt };
    let re = run_episode_with(&mut world, &mut agent, &run, Some(&mut video as &mut dyn FrameSink)).ok_or("interrupted")?;
    if video.frames() == 0 {
        return Err(format!("{}: the episode has no frames ({:?}: {})", rec.key, rec.outcome, rec.error.as_deref().unwrap_or("")));
    }
    let record_check = compare_records(&rec, &re);
    let out = o.out.clone().unwrap_or_else(|| o.run_dir.join("videos").join(video_file_name(&rec.key)));
    let original = VideoSidecar::read(&o.run_dir.join("videos").join(video_file_name(&rec.key)).with_extension("json"));
    for (k, p) in &o.stills {
        let k = if *k == u32::MAX { last } else { *k };
        let c = video.kept.iter().find(|(i, _)| *i == k).map(|(_, c)| c).ok_or_else(|| format!("frame {k} is past the last frame ({last})"))?;
        if let Some(d) = p.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(d).map_err(|e| format!("{}: {e}", d.display()))?;
        }
        c.save_png(p)?;
    }
    let side = video.finish(&rec, &out, "replay")?;
    Ok(ReplayReport { out, video: side, original, record_check, wall_s: t0.elapsed().as_secs_f64() })
}
