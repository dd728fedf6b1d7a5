//! Test support: run the agent end to end through the one episode runner (`bench::runner`) in a rendered
//! scene, as `mcnav eval` does, and render single observations for perception tests.

use api::{Action, Agent, AgentError, GoalSpec, Observation, OracleNeeds, OracleView, SensorSpec, TaskKind};
use bench::agents::EvalAgent;
use bench::runner::{run_episode, EpisodeRecord, EpisodeRun, SceneWorld};
use bench::task::{Episode, Profile};
use glam::Vec3;
use serde_json::json;
use sim::render::Backend;
use sim::scene::Scene;
use sim::simulator::SimConfig;
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex};

/// Lends an agent to the runner and gives it back afterwards (the runner owns what it runs).
struct Lent<A>(Arc<Mutex<A>>);

impl<A: Agent + 'static> Agent for Lent<A> {
    fn name(&self) -> &str {
        "lent"
    }
    fn oracle_needs(&self) -> OracleNeeds {
        self.0.lock().unwrap().oracle_needs()
    }
    fn reset(&mut self, goal: &GoalSpec, o: Option<&OracleView>) -> Result<(), AgentError> {
        self.0.lock().unwrap().reset(goal, o)
    }
    fn act(&mut self, obs: &Observation, o: Option<&OracleView>) -> Result<Action, AgentError> {
        self.0.lock().unwrap().act(obs, o)
    }
    fn drain_events(&mut self) -> Vec<serde_json::Value> {
        self.0.lock().unwrap().drain_events()
    }
}

/// A scene loaded for episodes, under the `mcnav-on` profile at `width`×`height` with oracle perception and
/// the oracle VLM granted, distances measured to the goal points the tests place (success within 1 m).
pub struct TestWorld {
    pub world: SceneWorld,
    pub profile: Profile,
}

impl TestWorld {
    pub fn new(scene: Scene, width: u32, height: u32) -> TestWorld {
        let overrides = [
            format!("sensor.width={width}"),
            format!("sensor.height={height}"),
            "oracle.perception=true".into(),
            "oracle.vlm=true".into(),
            "measures.distance_to=\"point\"".into(),
            "measures.success_distance=1.0".into(),
        ];
        let profile = Profile::resolve("mcnav-on", &overrides).unwrap();
        let sc = SimConfig { sensor: SensorSpec { width, height, ..SensorSpec::default() }, backend: Backend::Auto, ..SimConfig::default() };
        let world = SceneWorld::new(scene, &profile, sc).expect("renderer (lavapipe or llvmpipe) must be available");
        TestWorld { world, profile }
    }

    /// An episode starting at `start` facing `yaw_rad`, whose goals are the navigable points nearest the
    /// instances of `category` (IIN: `goal_id` only, with a goal image from `image_pose` = (eye, yaw)).
    pub fn episode(&mut self, _task: TaskKind, start: Vec3, yaw_rad: f32, category: &str, goal_id: Option<u32>, image_pose: Option<(Vec3, f32)>) -> Episode {
        let nav = self.world.sim.navmesh().unwrap().clone();
        let island = nav.main_island();
        let goals: Vec<serde_json::Value> = self
            .world
            .sim
            .scene
            .semantics
            .instances
            .iter()
            .filter(|i| i.category == category && goal_id.is_none_or(|g| g == i.id))
            .map(|i| {
                let c = i.aabb.center();
                let p = nav.snap_point(Vec3::new(c.x, i.aabb.min.y, c.z), island).unwrap_or(c);
                let mut g = json!({"position": [p.x, p.y, p.z], "object_id": i.id, "object_category": category, "view_points": []});
                if let Some((eye, yaw)) = image_pose {
                    let q = [0.0, (yaw * 0.5).sin() as f64, 0.0, (yaw * 0.5).cos() as f64];
                    g["image_goals"] = json!([{"position": [eye.x, eye.y, eye.z], "rotation": q, "hfov": 79.0, "image_dimensions": [self.profile.sensor.height, self.profile.sensor.width]}]);
                }
                g
            })
            .collect();
        let q = [0.0, (yaw_rad * 0.5).sin() as f64, 0.0, (yaw_rad * 0.5).cos() as f64];
        let mut ep = json!({"episode_id": "0", "scene_id": "test.glb", "start_position": [start.x, start.y, start.z], "start_rotation": q, "object_category": category, "goals": goals});
        if let Some(g) = goal_id {
            ep["goal_object_id"] = json!(g.to_string());
            ep["goal_image_id"] = json!(0);
        }
        serde_json::from_value(ep).unwrap()
    }

    /// Run one episode of `task` with `agent` through the runner; returns the record and the agent.
    pub fn run<A: Agent + 'static>(&mut self, agent: A, ep: &Episode, task: TaskKind, max_steps: u32, seed: u64) -> (EpisodeRecord, A) {
        self.run_text(agent, ep, task, max_steps, seed, None)
    }

    /// [`run`](Self::run) with a TN description.
    pub fn run_text<A: Agent + 'static>(
        &mut self,
        agent: A,
        ep: &Episode,
        task: TaskKind,
        max_steps: u32,
        seed: u64,
        text: Option<&str>,
    ) -> (EpisodeRecord, A) {
        let text = text.map(|t| bench::task::TextGoal { intrinsic_attributes: t.to_string(), extrinsic_attributes: String::new() });
        let mut profile = self.profile.clone();
        profile.task = task;
        profile.max_episode_steps = max_steps;
        profile.agent.insert("goal".into(), toml::Value::Table([("category_from".to_string(), toml::Value::String("dataset".into()))].into_iter().collect()));
        let shared = Arc::new(Mutex::new(agent));
        let mut runner_agent = EvalAgent::Policy(Box::new(Lent(shared.clone())));
        let interrupt = AtomicBool::new(false);
        let run = EpisodeRun { episode: ep, profile: &profile, text_goal: text.as_ref(), seed, interrupt: &interrupt, diagnose: true };
        let rec = run_episode(&mut self.world, &mut runner_agent, &run).unwrap();
        drop(runner_agent);
        let agent = Arc::try_unwrap(shared).ok().unwrap().into_inner().unwrap();
        (rec, agent)
    }

    /// Floor-plane distance from the body's current position to the nearest box of an instance of `category`.
    pub fn distance_to_nearest(&self, category: &str) -> f32 {
        let p = self.world.sim.state.position;
        let d = |b: &sim::scene::Aabb| {
            let dx = (b.min.x - p.x).max(0.0).max(p.x - b.max.x);
            let dz = (b.min.z - p.z).max(0.0).max(p.z - b.max.z);
            (dx * dx + dz * dz).sqrt()
        };
        self.world.sim.scene.semantics.instances.iter().filter(|i| i.category == category).map(|i| d(&i.aabb)).fold(f32::INFINITY, f32::min)
    }

    /// Render one observation from a pose: (RGB, depth clipped as the runner clips it, instance ids).
    pub fn observe(&mut self, position: Vec3, yaw_rad: f32) -> (Vec<u8>, Vec<f32>, Vec<u32>) {
        self.world.sim.set_state(position, yaw_rad);
        let f = self.world.sim.observe().unwrap().clone();
        let s = &self.profile.sensor;
        let depth = f.depth.iter().map(|d| d.clamp(s.min_depth_m, s.max_depth_m)).collect();
        (f.rgb, depth, f.instance)
    }

    /// The ground-truth view of an observation, as the runner would grant it.
    pub fn oracle_visible(&self, ids: &[u32], position: Vec3, yaw_rad: f32) -> Vec<api::VisibleInstance> {
        self.world.visible_instances(ids, &api::EpisodeFrame::new(position, yaw_rad))
    }
}
