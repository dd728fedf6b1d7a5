//! Running one episode: reset, the observe → act → step loop, measures, and the episode record.

use crate::agents::EvalAgent;
use crate::diagnosis::{Diagnosis, FailureMode, GoalSighting};
use crate::follower::Follower;
pub use crate::follower::FOLLOWER_MARGIN_M;
use crate::task::{Episode, Measures, Profile, TextGoal};
use api::{Action, AgentError, DebugOverlay, EpisodeFrame, GoalSpec, Observation, OracleView, RgbImage, TaskKind, VisibleInstance};
use glam::Vec3;
use serde::{Deserialize, Serialize};
use sim::body::BodyState;
use sim::nav::{DistanceField, NavMesh, NavMeshSettings};
use sim::scene::Scene;
use sim::sensor::Pose;
use sim::simulator::{SimConfig, Simulator};
use std::collections::BTreeMap;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// How an episode ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    Success,
    /// STOP called farther than the success distance.
    StoppedFar,
    /// The step limit was reached without STOP.
    Timeout,
    /// The profile's wall-clock limit (`max_episode_seconds`) was reached without STOP.
    TimeLimit,
    /// The agent returned an error or panicked; the episode counts as failed.
    AgentError,
    /// No goal is reachable from the start on the navmesh.
    UnreachableGoal,
    /// The harness could not run the episode (scene failed to load, render error).
    HarnessError,
}

/// One finished episode, as a line of `episodes.jsonl`. Deterministic for a config and seed (its `timing` is not
/// serialised).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpisodeRecord {
    /// `<scene stem>:<episode_id>`: unique within a dataset; records are sorted by it.
    pub key: String,
    pub episode_id: String,
    pub scene_id: String,
    pub task: TaskKind,
    pub object_category: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub goal_object_id: Option<String>,
    pub agent: String,
    pub seed: u64,
    pub outcome: Outcome,
    pub success: f32,
    pub spl: f32,
    pub soft_spl: f32,
    /// Final geodesic distance to the goal (metres); `null` when unreachable.
    pub distance_to_goal: Option<f32>,
    /// Geodesic distance at the start (SPL's d₀); `null` when unreachable.
    pub start_distance: Option<f32>,
    pub path_length: f32,
    pub num_steps: u32,
    pub collisions: u32,
    pub stop_called: bool,
    /// Habitat action ids, one digit a step (0 stop, 1 forward, 2 left, 3 right, 4 look up, 5 look down).
    pub actions: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    /// The agent's decisions and diagnostics, in order.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub events: Vec<serde_json::Value>,
    /// Every measure of the run's list ([`crate::task::measures::registered`]) at the end, by name (`null` when not
    /// finite, e.g. the distance to an unreachable goal).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub measures: BTreeMap<String, Option<f64>>,
    /// Why a failed episode failed, diagnosed from ground truth the same way for every agent
    /// ([`crate::diagnosis`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub failure_mode: Option<FailureMode>,
    /// The facts behind `failure_mode` (first step the goal was seen, closest approach, what the agent stopped at).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub diagnosis: Option<Diagnosis>,
    /// The agent's own account of a failure ([`api::Agent::agent_reason`]): its view, not the ground truth.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub agent_reason: Option<String>,
    /// Where the episode's wall time went (not serialised).
    #[serde(skip)]
    pub timing: StageTimes,
}

impl EpisodeRecord {
    /// A record for an episode that has not run yet: no steps, zero measures, outcome `HarnessError` until set.
    pub fn unstarted(ep: &Episode, task: TaskKind, agent: &str, seed: u64) -> EpisodeRecord {
        EpisodeRecord {
            key: ep.key(),
            episode_id: ep.episode_id.clone(),
            scene_id: ep.scene_id.clone(),
            task,
            object_category: ep.object_category.clone(),
            goal_object_id: ep.goal_object_id.clone(),
            agent: agent.to_string(),
            seed,
            outcome: Outcome::HarnessError,
            success: 0.0,
            spl: 0.0,
            soft_spl: 0.0,
            distance_to_goal: None,
            start_distance: None,
            path_length: 0.0,
            num_steps: 0,
            collisions: 0,
            stop_called: false,
            actions: String::new(),
            error: None,
            events: Vec::new(),
            measures: BTreeMap::new(),
            failure_mode: None,
            diagnosis: None,
            agent_reason: None,
            timing: StageTimes::default(),
        }
    }
}

/// Wall seconds an episode spent per stage: `reset`, `render` (observations), `physics` (body step and
/// measures), `agent` (its `act`, minus the stages it reports itself: e.g. `perception`, `vlm`), `video` (the
/// frame sink). Timing is not part of the record's JSON (same config and seed, same `episodes.jsonl`), and
/// never makes two records unequal: wall time is not part of an episode's result.
#[derive(Clone, Debug, Default)]
pub struct StageTimes(pub BTreeMap<String, f64>);

impl PartialEq for StageTimes {
    fn eq(&self, _: &StageTimes) -> bool {
        true
    }
}

impl StageTimes {
    pub fn add(&mut self, stage: &str, seconds: f64) {
        *self.0.entry(stage.to_string()).or_default() += seconds;
    }
    pub fn merge(&mut self, other: &StageTimes) {
        for (k, v) in &other.0 {
            self.add(k, *v);
        }
    }
    pub fn total(&self) -> f64 {
        self.0.values().sum()
    }
}

/// One annotated instance as the harness knows it (world frame); agents see at most the visible ones, through
/// [`OracleView`], in the episode frame.
#[derive(Clone, Debug)]
pub struct InstanceTruth {
    pub id: u32,
    pub category: String,
    pub room: Option<String>,
    pub attributes: BTreeMap<String, String>,
    pub aabb_min: Vec3,
    pub aabb_max: Vec3,
}

/// A loaded scene ready to run episodes: simulator, privileged follower navmesh and the ground-truth instance
/// table (sorted by id).
pub struct SceneWorld {
    pub sim: Simulator,
    follower_nav: NavMesh,
    instances: Vec<InstanceTruth>,
}

impl SceneWorld {
    pub fn new(scene: Scene, profile: &Profile, sim_config: SimConfig) -> Result<SceneWorld, String> {
        SceneWorld::new_batched(scene, profile, sim_config, None)
    }

    /// [`new`](Self::new), rendering through `batcher` (on its device) when given.
    pub fn new_batched(
        scene: Scene,
        profile: &Profile,
        sim_config: SimConfig,
        batcher: Option<&std::sync::Arc<sim::batch::RenderBatcher>>,
    ) -> Result<SceneWorld, String> {
        let mut cfg = sim_config;
        cfg.sensor = profile.sensor.clone();
        cfg.body = profile.body.clone();
        cfg.navmesh = profile.navmesh.clone();
        let mut instances: Vec<InstanceTruth> = scene
            .semantics
            .instances
            .iter()
            .map(|i| InstanceTruth {
                id: i.id,
                category: i.category.clone(),
                room: i.region.and_then(|r| scene.semantics.region(r)).map(|r| r.name.clone()).filter(|n| !n.is_empty()),
                attributes: i.attributes.clone(),
                aabb_min: i.aabb.min,
                aabb_max: i.aabb.max,
            })
            .collect();
        instances.sort_by_key(|i| i.id);
        let mut sim = match batcher {
            Some(b) => {
                let mut sim = Simulator::on_device(std::sync::Arc::new(scene), cfg.clone(), b.context().clone(), None).map_err(|e| e.to_string())?;
                sim.attach_batcher(Some(b.clone()))?;
                sim
            }
            None => Simulator::new(scene, cfg.clone()).map_err(|e| e.to_string())?,
        };
        sim.navmesh().map_err(|e| e.to_string())?;
        // The Detour navmesh is loaded with the scene, so a bad `.navmesh` fails the scene, and its source is logged.
        sim.pathfinder().map_err(|e| e.to_string())?;
        if let Some(origin) = sim.pathfinder_origin() {
            let asked_file = cfg.navmesh.source == sim::nav::NavmeshSource::File;
            if asked_file && !matches!(origin, sim::nav::NavmeshOrigin::File(_)) {
                log::warn!(
                    "{}: navmesh.source = \"file\" but no .navmesh beside the scene; using one baked for the body ({origin})",
                    sim.scene.source.display()
                );
            } else {
                log::info!("{}: navmesh {origin}", sim.scene.source.display());
            }
        }
        let fs = NavMeshSettings { agent_radius_m: cfg.body.radius_m + FOLLOWER_MARGIN_M, ..cfg.navmesh_settings() };
        let follower_nav = NavMesh::for_scene(&sim.scene, &fs, cfg.navmesh_cache.as_deref())?;
        Ok(SceneWorld { sim, follower_nav, instances })
    }

    pub fn instance(&self, id: u32) -> Option<&InstanceTruth> {
        self.instances.binary_search_by_key(&id, |i| i.id).ok().map(|k| &self.instances[k])
    }

    /// The episode's goal instances: IIN/TN the goal object; ON every instance of the category.
    pub fn goal_ids(&self, ep: &Episode, task: TaskKind) -> Vec<u32> {
        match task {
            TaskKind::On => self.instances.iter().filter(|i| i.category == ep.object_category).map(|i| i.id).collect(),
            _ => ep.goal_object_id.as_deref().and_then(|s| s.parse().ok()).into_iter().collect(),
        }
    }

    /// The instances an image shows (≥ 1 pixel), sorted by id, with their boxes in the episode frame: the only
    /// ground truth an [`OracleView`] carries.
    pub fn visible_instances(&self, instance_ids: &[u32], frame: &EpisodeFrame) -> Vec<VisibleInstance> {
        let mut counts: BTreeMap<u32, u32> = BTreeMap::new();
        let mut last = (0u32, 0usize);
        for &id in instance_ids {
            if id == 0 {
                continue;
            }
            // Runs of one id are common: count them without a map lookup per pixel.
            if id == last.0 {
                last.1 += 1;
                continue;
            }
            if last.1 > 0 {
                *counts.entry(last.0).or_insert(0) += last.1 as u32;
            }
            last = (id, 1);
        }
        if last.1 > 0 {
            *counts.entry(last.0).or_insert(0) += last.1 as u32;
        }
        counts
            .into_iter()
            .filter_map(|(id, pixels)| {
                let t = self.instance(id)?;
                let (aabb_min, aabb_max) = frame.aabb(t.aabb_min, t.aabb_max);
                Some(VisibleInstance { id, category: t.category.clone(), room: t.room.clone(), attributes: t.attributes.clone(), aabb_min, aabb_max, pixels })
            })
            .collect()
    }

    /// Render an RGB image from a world camera pose with its own size and field of view (IIN goal images).
    pub fn render_view(&self, pose: &Pose, width: u32, height: u32, hfov_deg: f32) -> Result<RgbImage, String> {
        let f = self.sim.render_view(pose, width, height, hfov_deg)?;
        Ok(RgbImage { width, height, rgb: f.rgb })
    }
}

/// Inputs of one episode beyond the world and the agent.
pub struct EpisodeRun<'a> {
    pub episode: &'a Episode,
    pub profile: &'a Profile,
    pub text_goal: Option<&'a TextGoal>,
    pub seed: u64,
    /// Set by Ctrl-C: the episode stops early and is not recorded (`None` is returned).
    pub interrupt: &'a AtomicBool,
    /// Diagnose a failure from ground truth ([`crate::diagnosis`]; the run's `diagnosis`). It reads every
    /// frame's instance ids; when it is off and neither an oracle nor a frame sink reads them, the renderer
    /// skips their readback and `failure_mode` stays unset.
    pub diagnose: bool,
}

// --- Frame sink hook (episode videos, issue 8) -------------------------------------------------------------

/// What a [`FrameSink`] sees at one step: the observation the agent acted on (before the action), the action
/// it chose and the measures at that moment. After the episode ends the sink gets one more frame, rendered at
/// the final pose with `action: None` and the outcome, so a recording has `num_steps + 1` frames.
pub struct StepFrame<'a> {
    /// Steps taken before this observation (0 at reset).
    pub step: u32,
    /// The rendered observation: RGB, planar depth in metres (0 = no hit, unclipped), instance ids.
    pub frame: &'a sim::sensor::Frame,
    /// World pose of the body at this observation.
    pub state: BodyState,
    /// The action chosen from this observation; `None` on the final frame.
    pub action: Option<Action>,
    /// Geodesic distance to the goal at this observation (metres; +∞ when unreachable).
    pub distance_to_goal: f32,
    /// Whether the action before this observation collided.
    pub collided: bool,
    pub collisions: u32,
    pub path_length: f32,
    /// The episode's goal instance ids (ON: every instance of the category).
    pub goal_ids: &'a [u32],
    /// Events the agent emitted for this decision.
    pub events: &'a [serde_json::Value],
    /// The agent's own top-down map ([`api::DebugViews::debug_map`]).
    pub agent_map: Option<RgbImage>,
    /// The agent's detections and decision on this observation ([`api::DebugViews::debug_overlay`]); on the final frame
    /// its text and map labels only (its boxes belong to the previous observation).
    pub agent_overlay: Option<DebugOverlay>,
    /// The outcome, on the final frame only.
    pub outcome: Option<Outcome>,
}

/// Receives every step of an episode (e.g. a video recorder). It only observes: it cannot change the episode.
pub trait FrameSink {
    fn frame(&mut self, f: &StepFrame);
}

/// Run one episode to the end. Returns `None` only when interrupted.
pub fn run_episode(world: &mut SceneWorld, agent: &mut EvalAgent, run: &EpisodeRun) -> Option<EpisodeRecord> {
    run_episode_with(world, agent, run, None)
}

/// [`run_episode`], reporting each step to `sink` when given (the record is the same with or without one).
pub fn run_episode_with(world: &mut SceneWorld, agent: &mut EvalAgent, run: &EpisodeRun, mut sink: Option<&mut dyn FrameSink>) -> Option<EpisodeRecord> {
    let ep = run.episode;
    let profile = run.profile;
    let mut rec = EpisodeRecord::unstarted(ep, profile.task, agent.name(), run.seed);

    // Reset: place the body, measure d₀ live (habitat-lab's SPL does not read info.geodesic_distance).
    world.sim.set_state(ep.start_position(), ep.start_yaw());
    let start = world.sim.state.position;
    let frame = EpisodeFrame::new(start, ep.start_yaw());
    let targets = ep.goal_targets(profile.measures.distance_to);
    // The privileged follower also needs the voxel heightfield, for its distance fields.
    let follower = matches!(agent, EvalAgent::ShortestPath);
    let (pf, nav) = match world.sim.pathfinder().and_then(|pf| Ok((pf, if follower { Some(world.sim.navmesh()?.clone()) } else { None }))) {
        Ok(n) => n,
        Err(e) => {
            rec.error = Some(format!("navmesh: {e}"));
            return Some(rec);
        }
    };
    // DistanceToGoal: habitat-sim's multi-goal path on the Detour navmesh, its bounds cached across steps as
    // habitat-lab caches the episode's `MultiGoalShortestPath`.
    // A physics body stands on the mesh floor, up to one cell height below the navmesh surface the goals lie on:
    // it is measured from its projection onto the navmesh.
    let mut goal_paths = sim::nav::MultiGoal::new(&targets);
    let physics = profile.body.motion == sim::body::Motion::Physics;
    let mut geodesic = |p: Vec3| {
        let at = if physics { pf.snap_point(p, None).unwrap_or(p) } else { p };
        pf.find_path(&mut goal_paths, at).map_or(f32::INFINITY, |f| f.length_m)
    };
    // The privileged follower's fields, on the voxel heightfield (body radius, and with a margin).
    let fields = nav.as_ref().map(|nav| (DistanceField::new(nav, &targets), DistanceField::new(&world.follower_nav, &targets)));
    let d0 = geodesic(start);
    let mut m = Measures::reset(profile.measures, start, d0);
    rec.start_distance = d0.is_finite().then_some(d0);
    if !d0.is_finite() {
        rec.outcome = Outcome::UnreachableGoal;
        rec.error = Some(format!("no goal is reachable from the start ({} goal points)", targets.len()));
        return Some(rec);
    }
    // Ground truth goes to the agent's oracle components only when the profile grants every need.
    let needs = agent.oracle_needs();
    if let Err(e) = profile.oracle.grant(&needs) {
        rec.error = Some(e);
        return Some(rec);
    }
    if agent.needs_follower() && !profile.oracle.follower {
        rec.error = Some("the shortest-path follower reads the navmesh: it needs oracle.follower = true".into());
        return Some(rec);
    }
    let oracle_on = needs.any();
    world.sim.set_read_ids(oracle_on || run.diagnose || sink.is_some());

    let (goal, goal_frame) = match goal_spec(world, ep, profile, run) {
        Ok(g) => g,
        Err(e) => {
            rec.error = Some(e);
            return Some(rec);
        }
    };
    let goal_ids = world.goal_ids(ep, profile.task);
    let scene_name = ep.key().split(':').next().unwrap_or_default().to_string();
    let goal_visible = goal_frame.as_ref().filter(|_| oracle_on).map(|f| world.visible_instances(&f.instance, &frame));
    let goal_oracle = goal_frame.as_ref().zip(goal_visible.as_ref()).map(|(f, v)| OracleView {
        scene: &scene_name,
        width: f.width,
        height: f.height,
        instance_ids: &f.instance,
        visible: v,
    });
    let t_reset = Instant::now();
    let reset = guarded(|| agent.reset(&goal, goal_oracle.as_ref()));
    let mut reset_s = t_reset.elapsed().as_secs_f64();
    for (stage, s) in agent.drain_stage_seconds() {
        rec.timing.add(stage, s);
        reset_s -= s;
    }
    rec.timing.add("reset", reset_s.max(0.0));
    if let Err(e) = reset {
        rec.outcome = Outcome::AgentError;
        rec.error = Some(format!("reset: {e}"));
        return Some(rec);
    }

    let (min_d, max_d) = (profile.sensor.min_depth_m, profile.sensor.max_depth_m);
    let mut sighting = GoalSighting::new(&goal_ids, &targets);
    let mut depth = Vec::new();
    let mut collided = false;
    let mut dtg = d0;
    // habitat-lab's `_elapsed_seconds` counts from the end of reset.
    let episode_clock = Instant::now();
    loop {
        if run.interrupt.load(Ordering::Relaxed) {
            return None;
        }
        let t_render = Instant::now();
        let observed = world.sim.observe().cloned();
        rec.timing.add("render", t_render.elapsed().as_secs_f64());
        let frame_obs = match observed {
            Ok(f) => f,
            Err(e) => {
                rec.error = Some(format!("render: {e}"));
                rec.outcome = Outcome::HarnessError;
                break;
            }
        };
        if run.diagnose {
            sighting.observe(m.state.num_steps, &frame_obs.instance, world.sim.state.position);
        }
        depth.clear();
        depth.extend(frame_obs.depth.iter().map(|d| d.clamp(min_d, max_d)));
        let state = world.sim.state;
        let obs = Observation {
            step: m.state.num_steps,
            sensor: &profile.sensor,
            width: frame_obs.width,
            height: frame_obs.height,
            rgb: &frame_obs.rgb,
            depth: &depth,
            pose: frame.pose(state.position, state.yaw_rad, state.pitch_rad),
            collided,
        };
        let t_agent = Instant::now();
        let chosen = match agent {
            EvalAgent::ShortestPath => match &fields {
                Some((field, follower_field)) => Ok(Follower {
                    field: follower_field,
                    fallback: field,
                    world: &world.sim.world,
                    step_filter: (profile.body.motion == sim::body::Motion::Navmesh).then_some(&*pf),
                    body: &profile.body,
                    position: state.position,
                    yaw: state.yaw_rad,
                    distance_to_goal: dtg,
                    success_distance: profile.measures.success_distance,
                }
                .next_action()),
                None => Err("the follower's distance fields were not built".to_string()),
            },
            EvalAgent::Policy(a) => {
                let visible = if oracle_on { world.visible_instances(&frame_obs.instance, &frame) } else { Vec::new() };
                let view = oracle_on.then_some(OracleView {
                    scene: &scene_name,
                    width: frame_obs.width,
                    height: frame_obs.height,
                    instance_ids: &frame_obs.instance,
                    visible: &visible,
                });
                guarded(|| a.act(&obs, view.as_ref()))
            }
        };
        let mut agent_s = t_agent.elapsed().as_secs_f64();
        for (stage, s) in agent.drain_stage_seconds() {
            rec.timing.add(stage, s);
            agent_s -= s;
        }
        rec.timing.add("agent", agent_s.max(0.0));
        let action = match chosen {
            Ok(a) => a,
            Err(e) => {
                rec.outcome = Outcome::AgentError;
                rec.error = Some(format!("step {}: {e}", m.state.num_steps));
                break;
            }
        };
        rec.actions.push(char::from(b'0' + action.id()));
        let before = (m.state.num_steps, world.sim.state, dtg, collided, m.collisions(), m.state.path_length);
        let stop = action == Action::Stop;
        let t_physics = Instant::now();
        collided = match stop {
            true => false,
            false => match world.sim.step(action) {
                Ok(o) => o.collided,
                Err(e) => {
                    rec.outcome = Outcome::HarnessError;
                    rec.error = Some(format!("step {}: {e}", m.state.num_steps));
                    break;
                }
            },
        };
        sighting.acted(collided);
        let p = world.sim.state.position;
        if m.needs_distance(p) {
            dtg = geodesic(p);
        }
        m.update(p, dtg, stop, collided);
        rec.timing.add("physics", t_physics.elapsed().as_secs_f64());
        let events = agent.drain_events();
        if let Some(s) = sink.as_deref_mut() {
            let t_video = Instant::now();
            let (step, state, distance_to_goal, collided, collisions, path_length) = before;
            let (agent_map, agent_overlay) = agent.debug();
            s.frame(&StepFrame {
                step,
                frame: &frame_obs,
                state,
                action: Some(action),
                distance_to_goal,
                collided,
                collisions,
                path_length,
                goal_ids: &goal_ids,
                events: &events,
                agent_map,
                agent_overlay,
                outcome: None,
            });
            rec.timing.add("video", t_video.elapsed().as_secs_f64());
        }
        rec.events.extend(events);
        let out_of_time = profile.max_episode_seconds.is_some_and(|t| episode_clock.elapsed().as_secs_f64() >= t);
        if stop || m.state.num_steps >= profile.max_episode_steps || out_of_time {
            rec.outcome = if m.success() > 0.0 {
                Outcome::Success
            } else if stop {
                Outcome::StoppedFar
            } else if m.state.num_steps >= profile.max_episode_steps {
                Outcome::Timeout
            } else {
                Outcome::TimeLimit
            };
            break;
        }
    }
    let events = agent.drain_events();
    let end_state = world.sim.state;
    let final_frame = world.sim.observe().ok().cloned();
    if let Some(f) = final_frame.as_ref().filter(|_| run.diagnose) {
        sighting.observe(m.state.num_steps, &f.instance, end_state.position);
    }
    if let Some(s) = sink {
        // The final frame: the pose the episode ended in, with its outcome.
        let (agent_map, agent_overlay) = agent.debug();
        let agent_overlay = agent_overlay.map(|o| DebugOverlay { boxes: Vec::new(), ..o });
        if let Some(f) = &final_frame {
            s.frame(&StepFrame {
                step: m.state.num_steps,
                frame: f,
                state: end_state,
                action: None,
                distance_to_goal: dtg,
                collided,
                collisions: m.collisions(),
                path_length: m.state.path_length,
                goal_ids: &goal_ids,
                events: &events,
                agent_map,
                agent_overlay,
                outcome: Some(rec.outcome),
            });
        }
    }
    rec.events.extend(events);
    rec.success = m.success();
    rec.spl = m.spl();
    rec.soft_spl = m.soft_spl();
    rec.distance_to_goal = m.distance_to_goal().is_finite().then_some(m.distance_to_goal());
    rec.measures = m.values().iter().map(|(n, v)| (n.to_string(), v.is_finite().then_some(*v))).collect();
    rec.path_length = m.state.path_length;
    rec.num_steps = m.state.num_steps;
    rec.collisions = m.collisions();
    rec.stop_called = m.state.stop_called;
    if rec.outcome != Outcome::Success {
        if run.diagnose {
            let stop_view = final_frame.as_ref().map(|f| (f.instance.as_slice(), f.depth.as_slice()));
            let d = sighting.diagnose(rec.outcome, stop_view, |id| world.instance(id).map(|i| i.category.as_str()));
            rec.failure_mode = Some(d.mode);
            rec.diagnosis = Some(d);
        }
        rec.agent_reason = agent.agent_reason(&rec.events);
    }
    Some(rec)
}

/// Call into the agent, turning a panic into an error.
fn guarded<T>(f: impl FnOnce() -> Result<T, AgentError>) -> Result<T, String> {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(Ok(v)) => Ok(v),
        Ok(Err(e)) => Err(e.0),
        Err(p) => {
            let msg = p.downcast_ref::<String>().cloned().or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string())).unwrap_or_default();
            Err(format!("agent panicked: {msg}"))
        }
    }
}

/// The goal sensors: ON → category; IIN → the goal image rendered from `image_goals[goal_image_id]` (with its
/// rendered frame, for the goal image's oracle view); TN → the description. IIN and TN give no category unless
/// the profile says `agent.goal.category_from = "dataset"` (the agent infers it from the image or text).
fn goal_spec(world: &SceneWorld, ep: &Episode, profile: &Profile, run: &EpisodeRun) -> Result<(GoalSpec, Option<sim::sensor::Frame>), String> {
    let category = match profile.task {
        TaskKind::On => ep.object_category.clone(),
        _ if profile.category_from_dataset() => ep.object_category.clone(),
        _ => String::new(),
    };
    let success = Some(profile.measures.success_spec());
    let mut g = GoalSpec { task: Some(profile.task), category, seed: run.seed, success, ..Default::default() };
    let mut goal_frame = None;
    match profile.task {
        TaskKind::On => {}
        TaskKind::Iin => {
            let ig = ep.image_goal().ok_or("IIN episode without a goal or a goal_image_id")?;
            let [h, w] = ig.image_dimensions;
            let f = world.sim.render_view(&ig.pose(), w, h, ig.hfov as f32)?;
            g.image = Some(RgbImage { width: w, height: h, rgb: f.rgb.clone() });
            g.image_hfov_deg = Some(ig.hfov as f32);
            goal_frame = Some(f);
        }
        TaskKind::Tn => {
            let t = run.text_goal.ok_or_else(|| format!("TN episode {}: no text goal for '{}'", ep.episode_id, ep.goal_key().unwrap_or_default()))?;
            g.text = Some(t.description());
        }
    }
    Ok((g, goal_frame))
}
