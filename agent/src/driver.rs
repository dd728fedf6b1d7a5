//! A minimal episode driver over a [`Simulator`] for the agent's own tests and benchmarks: it renders a frame,
//! turns it into an episode-frame [`Observation`] (habitat-lab's depth clipping, pose relative to the start,
//! optional oracle view with AABBs in the episode frame) and applies actions. The benchmark harness has its own
//! runner; this one exists so the agent can be exercised end to end without it.

use glam::{Quat, Vec3};
use sim::body::{Action, BodyState, StepOutcome};
use sim::harness::{Agent, AgentError, AgentPose, GoalSpec, Observation, OracleInstance, OracleView};
use sim::simulator::Simulator;

pub struct EpisodeDriver {
    pub sim: Simulator,
    pub start: BodyState,
    pub step: u32,
    rgb: Vec<u8>,
    depth: Vec<f32>,
    ids: Vec<u32>,
    instances: Vec<OracleInstance>,
    goal_ids: Vec<u32>,
    collided: bool,
    /// Whether observations carry the oracle view.
    pub oracle: bool,
}

/// World → episode frame: translate to the start, rotate by −start yaw.
pub fn to_episode(start: &BodyState, p: Vec3) -> Vec3 {
    Quat::from_rotation_y(-start.yaw_rad) * (p - start.position)
}

impl EpisodeDriver {
    /// Place the body at `position` with heading `yaw_rad` and start an episode there. `goal_category`'s
    /// instances become the oracle's goal ids.
    pub fn new(mut sim: Simulator, position: Vec3, yaw_rad: f32, goal_category: &str, oracle: bool) -> EpisodeDriver {
        sim.set_state(position, yaw_rad);
        let start = sim.state;
        let mut instances: Vec<OracleInstance> = sim
            .scene
            .semantics
            .instances
            .iter()
            .map(|i| {
                let (mut lo, mut hi) = (Vec3::splat(f32::MAX), Vec3::splat(f32::MIN));
                for k in 0..8 {
                    let p = Vec3::new(
                        if k & 1 == 0 { i.aabb.min.x } else { i.aabb.max.x },
                        if k & 2 == 0 { i.aabb.min.y } else { i.aabb.max.y },
                        if k & 4 == 0 { i.aabb.min.z } else { i.aabb.max.z },
                    );
                    let q = to_episode(&start, p);
                    lo = lo.min(q);
                    hi = hi.max(q);
                }
                OracleInstance {
                    id: i.id,
                    category: i.category.clone(),
                    name: i.name.clone(),
                    room: i.region.and_then(|r| sim.scene.semantics.region(r)).map(|r| r.name.clone()),
                    aabb_min: lo,
                    aabb_max: hi,
                    attributes: i.attributes.clone(),
                }
            })
            .collect();
        instances.sort_by_key(|i| i.id);
        let goal_ids = instances.iter().filter(|i| i.category == goal_category).map(|i| i.id).collect();
        EpisodeDriver { sim, start, step: 0, rgb: Vec::new(), depth: Vec::new(), ids: Vec::new(), instances, goal_ids, collided: false, oracle }
    }

    /// The body's pose in the episode frame.
    pub fn pose(&self) -> AgentPose {
        let s = &self.sim.state;
        AgentPose { position: to_episode(&self.start, s.position), yaw_rad: crate::planning::wrap_angle(s.yaw_rad - self.start.yaw_rad), pitch_rad: s.pitch_rad }
    }

    /// Render the current view into the driver's buffers.
    pub fn render(&mut self) -> Result<(), AgentError> {
        let spec = self.sim.config.sensor.clone();
        let f = self.sim.observe().map_err(|e| AgentError(format!("render: {e}")))?;
        self.rgb.clear();
        self.rgb.extend_from_slice(&f.rgb);
        self.depth.clear();
        self.depth.extend(f.depth.iter().map(|d| d.clamp(spec.min_depth_m, spec.max_depth_m)));
        self.ids.clear();
        self.ids.extend_from_slice(&f.instance);
        Ok(())
    }

    /// The observation of the last [`EpisodeDriver::render`].
    pub fn observation(&self) -> Observation<'_> {
        let spec = &self.sim.config.sensor;
        Observation {
            step: self.step,
            sensor: spec,
            width: spec.width,
            height: spec.height,
            rgb: &self.rgb,
            depth: &self.depth,
            pose: self.pose(),
            collided: self.collided,
            oracle: if self.oracle { Some(OracleView { instance_ids: &self.ids, instances: &self.instances, goal_ids: &self.goal_ids, follower: None }) } else { None },
        }
    }

    pub fn apply(&mut self, a: Action) -> StepOutcome {
        let out = self.sim.step(a);
        self.collided = out.collided;
        self.step += 1;
        out
    }

    /// Run `agent` until it stops or `max_steps`; returns the actions taken.
    pub fn run(&mut self, agent: &mut dyn Agent, goal: &GoalSpec, max_steps: u32) -> Result<Vec<Action>, AgentError> {
        agent.reset(goal)?;
        let mut actions = Vec::new();
        while self.step < max_steps {
            self.render()?;
            let a = agent.act(&self.observation())?;
            actions.push(a);
            if a == Action::Stop {
                break;
            }
            self.apply(a);
        }
        Ok(actions)
    }
}
