//! `mcnav replay`: rerun an episode's recorded actions through the simulator under the run's saved configuration,
//! and regenerate its video. Rendering and physics are deterministic, so the raw frames hash to the original
//! run's (checked against the original video's sidecar when there is one) and the replayed measures equal the
//! recorded ones.
//!
//! With a shadow agent ([`ShadowAgent`]: the run's own agent, rebuilt from its config by the caller, its VLM
//! answering from cache or the seeded oracle), every observation is also fed to that agent, so its map, overlays
//! and strategy are reproduced on the video; the recorded action is executed whatever it answers, and the first
//! step where it answers differently is reported ([`Divergence`]).

use super::recorder::{EpisodeVideo, VideoSidecar};
use super::video_file_name;
use api::{Action, Agent, AgentError, DebugViews, GoalSpec, Observation, OracleNeeds, OracleView};
use bench::agents::EvalAgent;
use bench::eval::{read_records, RunConfig};
use bench::runner::{run_episode_with, EpisodeRecord, EpisodeRun, FrameSink, Outcome, SceneWorld};
use bench::task::{resolve_scene, Dataset};
use sim::render::Backend;
use sim::simulator::SimConfig;
use std::path::PathBuf;
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex};
use std::time::Instant;

/// Plays back a recorded action string; errors when it runs out (as the original agent did, if it errored).
pub struct ReplayAgent {
    name: String,
    actions: Vec<Action>,
    next: usize,
}

impl ReplayAgent {
    pub fn new(rec: &EpisodeRecord) -> Result<ReplayAgent, String> {
        let actions = rec
            .actions
            .bytes()
            .map(|b| b.checked_sub(b'0').and_then(Action::from_id).ok_or_else(|| format!("{}: bad action digit '{}'", rec.key, b as char)))
            .collect::<Result<_, _>>()?;
        Ok(ReplayAgent { name: rec.agent.clone(), actions, next: 0 })
    }
}

impl Agent for ReplayAgent {
    fn name(&self) -> &str {
        &self.name
    }
    fn reset(&mut self, _goal: &GoalSpec, _goal_oracle: Option<&OracleView>) -> Result<(), AgentError> {
        self.next = 0;
        Ok(())
    }
    fn act(&mut self, _obs: &Observation, _oracle: Option<&OracleView>) -> Result<Action, AgentError> {
        let a = self.actions.get(self.next).copied().ok_or_else(|| AgentError("replay: the record has no more actions".into()))?;
        self.next += 1;
        Ok(a)
    }
}

/// The first step where the shadow agent did not answer the recorded action.
#[derive(Clone, Debug, PartialEq)]
pub struct Divergence {
    pub step: u32,
    /// The action executed (the record's).
    pub recorded: Action,
    /// What the agent answered: an action, or its error.
    pub agent: Result<Action, String>,
}

impl std::fmt::Display for Divergence {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match &self.agent {
            Ok(a) => write!(f, "step {}: the agent chose {} where the run recorded {}", self.step, a.name(), self.recorded.name()),
            Err(e) => write!(f, "step {}: the agent failed ({e}) where the run recorded {}", self.step, self.recorded.name()),
        }
    }
}

/// Executes the recorded actions while feeding every observation to the run's own agent (`inner`), whose events,
/// map and overlay the video shows. Once the agent fails it is not asked again (its last map and overlay stay).
pub struct ShadowAgent {
    inner: Box<dyn Agent>,
    replay: ReplayAgent,
    pub divergence: Option<Divergence>,
    failed: bool,
    /// The first divergence, for whoever holds [`ShadowAgent::divergence_handle`] once the runner owns the agent.
    reported: Arc<Mutex<Option<Divergence>>>,
}

impl ShadowAgent {
    pub fn new(inner: Box<dyn Agent>, rec: &EpisodeRecord) -> Result<ShadowAgent, String> {
        Ok(ShadowAgent { inner, replay: ReplayAgent::new(rec)?, divergence: None, failed: false, reported: Arc::default() })
    }
    /// Where the first divergence is reported while the runner holds the agent.
    pub fn divergence_handle(&self) -> Arc<Mutex<Option<Divergence>>> {
        self.reported.clone()
    }
    fn diverged(&mut self, step: u32, recorded: Action, agent: Result<Action, String>) {
        if self.divergence.is_none() {
            let d = Divergence { step, recorded, agent };
            *self.reported.lock().unwrap_or_else(|e| e.into_inner()) = Some(d.clone());
            self.divergence = Some(d);
        }
    }
}

impl Agent for ShadowAgent {
    fn name(&self) -> &str {
        self.replay.name()
    }
    fn oracle_needs(&self) -> OracleNeeds {
        self.inner.oracle_needs()
    }
    fn reset(&mut self, goal: &GoalSpec, goal_oracle: Option<&OracleView>) -> Result<(), AgentError> {
        self.replay.reset(goal, None)?;
        self.divergence = None;
        *self.reported.lock().unwrap_or_else(|e| e.into_inner()) = None;
        self.failed = false;
        if let Err(e) = self.inner.reset(goal, goal_oracle) {
            self.failed = true;
            let first = self.replay.actions.first().copied().unwrap_or(Action::Stop);
            self.diverged(0, first, Err(format!("reset: {e}")));
        }
        Ok(())
    }
    fn act(&mut self, obs: &Observation, oracle: Option<&OracleView>) -> Result<Action, AgentError> {
        let a = self.replay.act(obs, None)?;
        if !self.failed {
            // A panic in the agent is its failure here, not the replay's.
            match std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| self.inner.act(obs, oracle))) {
                Ok(Ok(b)) if b == a => {}
                Ok(Ok(b)) => self.diverged(obs.step, a, Ok(b)),
                Ok(Err(e)) => {
                    self.failed = true;
                    self.diverged(obs.step, a, Err(e.0));
                }
                Err(_) => {
                    self.failed = true;
                    self.diverged(obs.step, a, Err("panicked".into()));
                }
            }
        }
        Ok(a)
    }
    fn drain_events(&mut self) -> Vec<serde_json::Value> {
        self.inner.drain_events()
    }
    fn debug_views(&self) -> Option<&dyn DebugViews> {
        self.inner.debug_views()
    }
    fn agent_reason(&self, events: &[serde_json::Value]) -> Option<String> {
        self.inner.agent_reason(events)
    }
}

/// Builds the run's agent from its saved configuration (the CLI knows the agents; `sim` does not).
pub type AgentBuilder<'a> = &'a dyn Fn(&RunConfig) -> Result<EvalAgent, String>;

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
    /// Whether the run's agent shadowed the replay (its map and overlays are on the video).
    pub shadowed: bool,
    /// The first step where the shadow agent answered differently from the record.
    pub divergence: Option<Divergence>,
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
    for (n, a, b) in [
        ("success", orig.success, re.success),
        ("spl", orig.spl, re.spl),
        ("soft_spl", orig.soft_spl, re.soft_spl),
        ("path_length", orig.path_length, re.path_length),
    ] {
        if a.to_bits() != b.to_bits() {
            diffs.push(format!("{n}: {a} vs {b}"));
        }
    }
    if orig.distance_to_goal.map(f32::to_bits) != re.distance_to_goal.map(f32::to_bits) {
        diffs.push(format!("distance_to_goal: {:?} vs {:?}", orig.distance_to_goal, re.distance_to_goal));
    }
    if (orig.num_steps, orig.collisions, orig.stop_called) != (re.num_steps, re.collisions, re.stop_called) {
        diffs.push(format!(
            "steps/collisions/stop: {:?} vs {:?}",
            (orig.num_steps, orig.collisions, orig.stop_called),
            (re.num_steps, re.collisions, re.stop_called)
        ));
    }
    if diffs.is_empty() {
        Ok(())
    } else {
        Err(diffs.join("; "))
    }
}

/// The run's saved configuration (`RUN/config.toml`).
pub fn read_run_config(run_dir: &std::path::Path) -> Result<RunConfig, String> {
    let p = run_dir.join("config.toml");
    toml::from_str(&std::fs::read_to_string(&p).map_err(|e| format!("{}: {e}", p.display()))?).map_err(|e| format!("{}: {e}", p.display()))
}

/// Replay one episode of a run and write its video. With `shadow`, the run's agent is rebuilt by it and fed
/// every observation ([`ShadowAgent`]); without, only the recorded actions play (the harness map, no strategy).
pub fn replay(o: &ReplayOptions, shadow: Option<AgentBuilder>) -> Result<ReplayReport, String> {
    let t0 = Instant::now();
    let cfg = read_run_config(&o.run_dir)?;
    let recs = read_records(&o.run_dir.join("episodes.jsonl"))?;
    let rec = find_record(&recs, &o.episode)?.clone();
    let ds_path = o.episodes.clone().unwrap_or_else(|| PathBuf::from(&cfg.episodes));
    let ds = Dataset::load(&ds_path).map_err(|e| format!("{}: {e}", ds_path.display()))?;
    let ep = ds.episodes.iter().find(|e| e.key() == rec.key).ok_or_else(|| format!("{}: episode {} is not in the dataset", ds_path.display(), rec.key))?;
    let scenes = o.scenes.clone().unwrap_or_else(|| PathBuf::from(&cfg.scenes));
    let scene_path = resolve_scene(&scenes, &ep.scene_id)?;
    let scene = sim::scene::load(&scene_path).map_err(|e| format!("{}: {e}", scene_path.display()))?;
    let backend = o.backend.unwrap_or_else(|| cfg.backends.get("renderer_requested").and_then(|b| b.parse().ok()).unwrap_or_default());
    let sc = SimConfig { backend, navmesh_cache: o.navmesh_cache.clone(), ..Default::default() };
    let mut world = SceneWorld::new(scene, &cfg.profile, sc)?;
    let text = ep.goal_key().and_then(|k| ds.text_goals.get(&k));
    // The run's policy shadows the replay; the harness follower has no map or overlays to show.
    let inner = match shadow {
        Some(build) => match build(&cfg).map_err(|e| format!("rebuilding the run's agent '{}': {e}", cfg.agent))? {
            EvalAgent::Policy(a) => Some(a),
            EvalAgent::ShortestPath => None,
        },
        None => None,
    };
    let shadowed = inner.is_some();
    let (mut agent, divergence) = match inner {
        Some(a) => {
            let s = ShadowAgent::new(a, &rec)?;
            let h = s.divergence_handle();
            (EvalAgent::Policy(Box::new(s)), Some(h))
        }
        None => (EvalAgent::Policy(Box::new(ReplayAgent::new(&rec)?)), None),
    };
    let mut video = EpisodeVideo::new(&mut world, ep, &cfg.profile, text, &rec.agent)?;
    let last = rec.num_steps;
    video.keep_frames = Some(o.stills.iter().map(|(k, _)| if *k == u32::MAX { last } else { *k }).collect());
    let interrupt = AtomicBool::new(false);
    let run = EpisodeRun { episode: ep, profile: &cfg.profile, text_goal: text, seed: rec.seed, interrupt: &interrupt, diagnose: cfg.diagnosis };
    let re = run_episode_with(&mut world, &mut agent, &run, Some(&mut video as &mut dyn FrameSink)).ok_or("interrupted")?;
    let divergence = divergence.and_then(|h| h.lock().unwrap_or_else(|e| e.into_inner()).clone());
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
    Ok(ReplayReport { out, video: side, original, record_check, shadowed, divergence, wall_s: t0.elapsed().as_secs_f64() })
}

#[cfg(test)]
mod tests {
    use super::*;
    use bench::agents::ForwardAgent;
    use sim::sensor::SensorSpec;

    fn shadow(inner: Box<dyn Agent>, recorded: &[Action]) -> ShadowAgent {
        let replay = ReplayAgent { name: "forward".into(), actions: recorded.to_vec(), next: 0 };
        ShadowAgent { inner, replay, divergence: None, failed: false, reported: Arc::default() }
    }

    fn run(a: &mut ShadowAgent, steps: u32) -> Vec<Result<Action, String>> {
        let sensor = SensorSpec { width: 4, height: 2, ..SensorSpec::default() };
        let (rgb, depth) = (vec![0u8; 24], vec![1.0f32; 8]);
        a.reset(&GoalSpec::default(), None).unwrap();
        (0..steps)
            .map(|step| {
                let obs = Observation { step, sensor: &sensor, width: 4, height: 2, rgb: &rgb, depth: &depth, pose: Default::default(), collided: false };
                a.act(&obs, None).map_err(|e| e.0)
            })
            .collect()
    }

    #[test]
    fn shadow_executes_the_record_and_reports_the_first_divergence() {
        let (f, l) = (Action::MoveForward, Action::TurnLeft);
        // Agrees throughout.
        let mut a = shadow(Box::new(ForwardAgent), &[f, f, f]);
        assert_eq!(run(&mut a, 3), vec![Ok(f), Ok(f), Ok(f)]);
        assert_eq!(a.divergence, None);
        // Differs at steps 1 and 3: the recorded actions are executed, step 1 is reported.
        let mut a = shadow(Box::new(ForwardAgent), &[f, l, f, l]);
        assert_eq!(run(&mut a, 4), vec![Ok(f), Ok(l), Ok(f), Ok(l)]);
        assert_eq!(a.divergence, Some(Divergence { step: 1, recorded: l, agent: Ok(f) }));
        assert!(
            a.divergence.as_ref().unwrap().to_string().contains("step 1: the agent chose move_forward where the run recorded turn_left"),
            "{}",
            a.divergence.unwrap()
        );
        // Past the record: the replay's error, as when the original agent failed there.
        let mut a = shadow(Box::new(ForwardAgent), &[f]);
        let r = run(&mut a, 2);
        assert_eq!(r[0], Ok(f));
        assert!(r[1].as_ref().is_err_and(|e| e.contains("no more actions")), "{r:?}");
    }
}
