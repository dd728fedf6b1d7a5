//! Running one episode: reset, the observe → act → step loop, measures, and the episode record.

use super::{Agent, AgentPose, GoalSpec, Observation, OracleInstance, OracleView, DebugOverlay, RgbImage, TaskKind};
use crate::body::{Action, BodyState};
use crate::nav::{DistanceField, NavMesh, NavMeshSettings};
use crate::scene::Scene;
use crate::sensor::Pose;
use crate::simulator::{SimConfig, Simulator};
use crate::task::{Episode, Measures, Profile, TextGoal};
use glam::{Quat, Vec3};
use serde::{Deserialize, Serialize};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicBool, Ordering};

/// Extra clearance of the privileged shortest-path follower's navmesh over the body radius, so its paths keep
/// the collision cylinder off walls at corners.
pub const FOLLOWER_MARGIN_M: f32 = 0.05;

/// How an episode ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    Success,
    /// STOP called farther than the success distance.
    StoppedFar,
    /// The step limit was reached without STOP.
    Timeout,
    /// The agent returned an error or panicked; the episode counts as failed.
    AgentError,
    /// No goal is reachable from the start on the navmesh.
    UnreachableGoal,
    /// The harness could not run the episode (scene failed to load, render error).
    HarnessError,
}

/// One finished episode, as a line of `episodes.jsonl`. Deterministic for a config and seed (no timings).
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
    /// [`Agent::failure_reason`] of a failed episode.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub failure_reason: Option<String>,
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
            failure_reason: None,
        }
    }
}

/// A loaded scene ready to run episodes: simulator, privileged follower navmesh and the oracle instance table.
pub struct SceneWorld {
    pub sim: Simulator,
    follower_nav: NavMesh,
    instances_world: Vec<OracleInstance>,
}

impl SceneWorld {
    pub fn new(scene: Scene, profile: &Profile, sim_config: SimConfig) -> Result<SceneWorld, String> {
        let mut cfg = sim_config;
        cfg.sensor = profile.sensor.clone();
        cfg.body = profile.body.clone();
        let mut instances_world: Vec<OracleInstance> = scene
            .semantics
            .instances
            .iter()
            .map(|i| OracleInstance {
                id: i.id,
                category: i.category.clone(),
                name: i.name.clone(),
                room: i.region.and_then(|r| scene.semantics.region(r)).map(|r| r.name.clone()).filter(|n| !n.is_empty()),
                aabb_min: i.aabb.min,
                aabb_max: i.aabb.max,
                attributes: i.attributes.clone(),
            })
            .collect();
        instances_world.sort_by_key(|i| i.id);
        let mut sim = Simulator::new(scene, cfg.clone()).map_err(|e| e.to_string())?;
        sim.navmesh().map_err(|e| e.to_string())?;
        let fs = NavMeshSettings { agent_radius_m: cfg.body.radius_m + FOLLOWER_MARGIN_M, ..cfg.navmesh_settings() };
        let follower_nav = NavMesh::for_scene(&sim.scene, &fs, cfg.navmesh_cache.as_deref())?;
        Ok(SceneWorld { sim, follower_nav, instances_world })
    }

    /// Render an RGB image from a world camera pose with its own size and field of view (IIN goal images).
    pub fn render_view(&self, pose: &Pose, width: u32, height: u32, hfov_deg: f32) -> Result<RgbImage, String> {
        let f = self.sim.render_view(pose, width, height, hfov_deg)?;
        Ok(RgbImage { width, height, rgb: f.rgb })
    }
}

/// What the privileged follower needs at one step.
struct Follower<'a> {
    field: &'a DistanceField<'a>,
    fallback: &'a DistanceField<'a>,
    world: &'a crate::physics::CollisionWorld,
    body: &'a crate::body::BodySpec,
    position: Vec3,
    yaw: f32,
    distance_to_goal: f32,
    success_distance: f32,
}

/// A source of the geodesic shortest-path action (habitat's `ShortestPathFollower`), offered to agents only
/// through the oracle sensor.
pub trait NextAction {
    fn next_action(&self) -> Action;
}

impl Follower<'_> {
    /// Follower distance at a position (falling back to the body-radius navmesh, penalised, off the margin one).
    fn dist(&self, p: Vec3) -> f32 {
        self.field.distance(p).min(self.fallback.distance(p) + 1.0)
    }

    /// Smallest distance reachable within `depth` more actions from (`pos`, `yaw`), with physics; `last` is the
    /// previous turn (a turn straight back is pointless).
    fn search(&self, pos: Vec3, yaw: f32, depth: u32, last: Option<Action>) -> f32 {
        let here = self.dist(pos);
        if depth == 0 {
            return here;
        }
        let turn = self.body.turn_deg.to_radians();
        let mut best = here;
        let dir = Vec3::new(-yaw.sin(), 0.0, -yaw.cos());
        let m = self.world.move_body(&self.body.shape(), pos, dir * self.body.forward_step_m, self.body.sliding);
        if m.end.distance(pos) > 0.02 {
            best = best.min(self.search(m.end, yaw, depth - 1, None));
        }
        if last != Some(Action::TurnRight) {
            best = best.min(self.search(pos, yaw + turn, depth - 1, Some(Action::TurnLeft)));
        }
        if last != Some(Action::TurnLeft) {
            best = best.min(self.search(pos, yaw - turn, depth - 1, Some(Action::TurnRight)));
        }
        best
    }
}

impl NextAction for Follower<'_> {
    /// Greedy on the geodesic with lookahead, like habitat-sim's `GreedyGeodesicFollower`: simulate every action
    /// sequence of length 4 (forward / left / right, with collisions) and take the first action of the one that
    /// ends closest to the goal, preferring forward on ties. Stops within the success distance.
    fn next_action(&self) -> Action {
        if self.distance_to_goal < self.success_distance {
            return Action::Stop;
        }
        const DEPTH: u32 = 4;
        let turn = self.body.turn_deg.to_radians();
        let (pos, yaw) = (self.position, self.yaw);
        let dir = Vec3::new(-yaw.sin(), 0.0, -yaw.cos());
        let m = self.world.move_body(&self.body.shape(), pos, dir * self.body.forward_step_m, self.body.sliding);
        let fwd = if m.end.distance(pos) > 0.02 { self.search(m.end, yaw, DEPTH - 1, None) } else { f32::INFINITY };
        let left = self.search(pos, yaw + turn, DEPTH - 1, Some(Action::TurnLeft));
        let right = self.search(pos, yaw - turn, DEPTH - 1, Some(Action::TurnRight));
        let now = self.dist(pos);
        let best = fwd.min(left).min(right);
        if best < now - 0.02 {
            // Ties (within 1 cm) go to forward, then to the turn toward the path.
            if fwd <= best + 0.01 {
                return Action::MoveForward;
            }
            return if left <= right { Action::TurnLeft } else { Action::TurnRight };
        }
        // No progress within the lookahead: turn toward the path's next waypoint.
        let path = self.field.path(pos).or_else(|| self.fallback.path(pos));
        let flat = |a: Vec3, b: Vec3| glam::Vec2::new(b.x - a.x, b.z - a.z);
        match path.as_ref().and_then(|p| p.iter().find(|w| flat(pos, **w).length() > 0.1)) {
            Some(t) => {
                let d = flat(pos, *t);
                if wrap((-d.x).atan2(-d.y) - yaw) >= 0.0 {
                    Action::TurnLeft
                } else {
                    Action::TurnRight
                }
            }
            None => Action::Stop,
        }
    }
}

fn wrap(a: f32) -> f32 {
    let t = std::f32::consts::TAU;
    (a + std::f32::consts::PI).rem_euclid(t) - std::f32::consts::PI
}

/// The episode frame: start position at the origin, start heading along −Z.
/// The episode frame ([`AgentPose`]) in the world: the start position (placed on the floor) is its origin and
/// the start heading its −z. Observations' poses and the oracle's instances are given in it.
#[derive(Clone, Copy, Debug)]
pub struct EpisodeFrame {
    origin: Vec3,
    inv_rot: Quat,
    yaw0: f32,
}

impl EpisodeFrame {
    /// The frame of an episode starting at `origin` (the body's placed start position) with heading `start_yaw`.
    pub fn new(origin: Vec3, start_yaw: f32) -> EpisodeFrame {
        EpisodeFrame { origin, inv_rot: Quat::from_rotation_y(-start_yaw), yaw0: start_yaw }
    }
    /// A world point in the episode frame.
    pub fn point(&self, p: Vec3) -> Vec3 {
        self.inv_rot * (p - self.origin)
    }
    /// A body's pose in the episode frame, as observations give it.
    pub fn pose(&self, s: &BodyState) -> AgentPose {
        AgentPose { position: self.point(s.position), yaw_rad: wrap(s.yaw_rad - self.yaw0), pitch_rad: s.pitch_rad }
    }
    fn instance(&self, i: &OracleInstance) -> OracleInstance {
        let mut lo = Vec3::splat(f32::INFINITY);
        let mut hi = Vec3::splat(f32::NEG_INFINITY);
        for k in 0..8 {
            let c = Vec3::new(
                if k & 1 == 0 { i.aabb_min.x } else { i.aabb_max.x },
                if k & 2 == 0 { i.aabb_min.y } else { i.aabb_max.y },
                if k & 4 == 0 { i.aabb_min.z } else { i.aabb_max.z },
            );
            let p = self.point(c);
            lo = lo.min(p);
            hi = hi.max(p);
        }
        OracleInstance { aabb_min: lo, aabb_max: hi, ..i.clone() }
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
}

// --- Frame sink hook (episode videos, issue 8) -------------------------------------------------------------

/// What a [`FrameSink`] sees at one step: the observation the agent acted on (before the action), the action
/// it chose and the measures at that moment. After the episode ends the sink gets one more frame, rendered at
/// the final pose with `action: None` and the outcome, so a recording has `num_steps + 1` frames.
pub struct StepFrame<'a> {
    /// Steps taken before this observation (0 at reset).
    pub step: u32,
    /// The rendered observation: RGB, planar depth in metres (0 = no hit, unclipped), instance ids.
    pub frame: &'a crate::sensor::Frame,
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
    /// The agent's own top-down map ([`Agent::debug_map`]).
    pub agent_map: Option<RgbImage>,
    /// The agent's detections and decision on this observation ([`Agent::debug_overlay`]); on the final frame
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
pub fn run_episode(world: &mut SceneWorld, agent: &mut dyn Agent, run: &EpisodeRun) -> Option<EpisodeRecord> {
    run_episode_with(world, agent, run, None)
}

/// [`run_episode`], reporting each step to `sink` when given (the record is the same with or without one).
pub fn run_episode_with(world: &mut SceneWorld, agent: &mut dyn Agent, run: &EpisodeRun, mut sink: Option<&mut dyn FrameSink>) -> Option<EpisodeRecord> {
    let ep = run.episode;
    let profile = run.profile;
    let mut rec = EpisodeRecord::unstarted(ep, profile.task, agent.name(), run.seed);

    // Reset: place the body, measure d₀ live (habitat-lab's SPL does not read info.geodesic_distance).
    world.sim.set_state(ep.start_position(), ep.start_yaw());
    let start = world.sim.state.position;
    let frame = EpisodeFrame::new(start, ep.start_yaw());
    let targets = ep.goal_targets(profile.measures.distance_to);
    let nav = match world.sim.navmesh() {
        Ok(n) => n.clone(),
        Err(e) => {
            rec.error = Some(format!("navmesh: {e}"));
            return Some(rec);
        }
    };
    let field = DistanceField::new(&nav, &targets);
    let follower_field = DistanceField::new(&world.follower_nav, &targets);
    let d0 = field.distance(start);
    let mut m = Measures::reset(profile.measures, start, d0);
    rec.start_distance = d0.is_finite().then_some(d0);
    if !d0.is_finite() {
        rec.outcome = Outcome::UnreachableGoal;
        rec.error = Some(format!("no goal is reachable from the start ({} goal points)", targets.len()));
        return Some(rec);
    }

    let goal = match goal_spec(world, ep, profile, run) {
        Ok(g) => g,
        Err(e) => {
            rec.error = Some(e);
            return Some(rec);
        }
    };
    let oracle_on = profile.oracle.sensor;
    let instances: Vec<OracleInstance> = if oracle_on { world.instances_world.iter().map(|i| frame.instance(i)).collect() } else { Vec::new() };
    let goal_ids: Vec<u32> = match profile.task {
        TaskKind::On => world.instances_world.iter().filter(|i| i.category == ep.object_category).map(|i| i.id).collect(),
        _ => ep.goal_object_id.as_deref().and_then(|s| s.parse().ok()).into_iter().collect(),
    };
    if let Err(e) = guarded(|| agent.reset(&goal)) {
        rec.outcome = Outcome::AgentError;
        rec.error = Some(format!("reset: {e}"));
        return Some(rec);
    }

    let (min_d, max_d) = (profile.sensor.min_depth_m, profile.sensor.max_depth_m);
    let mut depth = Vec::new();
    let mut collided = false;
    let mut dtg = d0;
    loop {
        if run.interrupt.load(Ordering::Relaxed) {
            return None;
        }
        let frame_obs = match world.sim.observe() {
            Ok(f) => f.clone(),
            Err(e) => {
                rec.error = Some(format!("render: {e}"));
                rec.outcome = Outcome::HarnessError;
                break;
            }
        };
        depth.clear();
        depth.extend(frame_obs.depth.iter().map(|d| d.clamp(min_d, max_d)));
        let follower = Follower {
            field: &follower_field,
            fallback: &field,
            world: &world.sim.world,
            body: &profile.body,
            position: world.sim.state.position,
            yaw: world.sim.state.yaw_rad,
            distance_to_goal: dtg,
            success_distance: profile.measures.success_distance,
        };
        let obs = Observation {
            step: m.num_steps,
            sensor: &profile.sensor,
            width: frame_obs.width,
            height: frame_obs.height,
            rgb: &frame_obs.rgb,
            depth: &depth,
            pose: frame.pose(&world.sim.state),
            collided,
            oracle: oracle_on.then_some(OracleView { instance_ids: &frame_obs.instance, instances: &instances, goal_ids: &goal_ids, follower: Some(&follower) }),
        };
        let action = match guarded(|| agent.act(&obs)) {
            Ok(a) => a,
            Err(e) => {
                rec.outcome = Outcome::AgentError;
                rec.error = Some(format!("step {}: {e}", m.num_steps));
                break;
            }
        };
        rec.actions.push(char::from(b'0' + action.id()));
        let before = (m.num_steps, world.sim.state, dtg, collided, m.collisions, m.path_length);
        let stop = action == Action::Stop;
        collided = if stop { false } else { world.sim.step(action).collided };
        let p = world.sim.state.position;
        if m.needs_distance(p) {
            dtg = field.distance(p);
        }
        m.update(p, dtg, stop, collided);
        let events = agent.drain_events();
        if let Some(s) = sink.as_deref_mut() {
            let (step, state, distance_to_goal, collided, collisions, path_length) = before;
            let (agent_map, agent_overlay) = (agent.debug_map(), agent.debug_overlay());
            s.frame(&StepFrame { step, frame: &frame_obs, state, action: Some(action), distance_to_goal, collided, collisions, path_length, goal_ids: &goal_ids, events: &events, agent_map, agent_overlay, outcome: None });
        }
        rec.events.extend(events);
        if stop || m.num_steps >= profile.max_episode_steps {
            rec.outcome = if m.success > 0.0 {
                Outcome::Success
            } else if stop {
                Outcome::StoppedFar
            } else {
                Outcome::Timeout
            };
            break;
        }
    }
    let events = agent.drain_events();
    if let Some(s) = sink {
        // The final frame: the pose the episode ended in, with its outcome.
        let agent_map = agent.debug_map();
        let agent_overlay = agent.debug_overlay().map(|o| DebugOverlay { boxes: Vec::new(), ..o });
        let state = world.sim.state;
        if let Ok(f) = world.sim.observe() {
            s.frame(&StepFrame { step: m.num_steps, frame: f, state, action: None, distance_to_goal: dtg, collided, collisions: m.collisions, path_length: m.path_length, goal_ids: &goal_ids, events: &events, agent_map, agent_overlay, outcome: Some(rec.outcome) });
        }
    }
    rec.events.extend(events);
    rec.success = m.success;
    rec.spl = m.spl;
    rec.soft_spl = m.soft_spl;
    rec.distance_to_goal = m.distance_to_goal.is_finite().then_some(m.distance_to_goal);
    rec.path_length = m.path_length;
    rec.num_steps = m.num_steps;
    rec.collisions = m.collisions;
    rec.stop_called = m.stop_called;
    rec.failure_reason = agent.failure_reason(&rec.events, m.success > 0.0, &goal_ids);
    Some(rec)
}

/// Call into the agent, turning a panic into an error.
fn guarded<T>(f: impl FnOnce() -> Result<T, super::AgentError>) -> Result<T, String> {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(Ok(v)) => Ok(v),
        Ok(Err(e)) => Err(e.0),
        Err(p) => {
            let msg = p.downcast_ref::<String>().cloned().or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string())).unwrap_or_default();
            Err(format!("agent panicked: {msg}"))
        }
    }
}

/// The goal sensors: ON → category; IIN → the goal image rendered from `image_goals[goal_image_id]`;
/// TN → the description.
fn goal_spec(world: &SceneWorld, ep: &Episode, profile: &Profile, run: &EpisodeRun) -> Result<GoalSpec, String> {
    let mut g = GoalSpec { task: Some(profile.task), category: ep.object_category.clone(), seed: run.seed, ..Default::default() };
    match profile.task {
        TaskKind::On => {}
        TaskKind::Iin => {
            let ig = ep.image_goal().ok_or("IIN episode without a goal or a goal_image_id")?;
            let [h, w] = ig.image_dimensions;
            g.image = Some(world.render_view(&ig.pose(), w, h, ig.hfov as f32)?);
            g.image_hfov_deg = Some(ig.hfov as f32);
        }
        TaskKind::Tn => {
            let t = run.text_goal.ok_or_else(|| format!("TN episode {}: no text goal for '{}'", ep.episode_id, ep.goal_key().unwrap_or_default()))?;
            g.text = Some(t.description());
        }
    }
    Ok(g)
}
