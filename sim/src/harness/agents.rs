//! Harness agents: `shortest-path` (the upper bound that checks the harness), `random` and `forward`.

use super::{Agent, AgentError, GoalSpec, Observation};
use crate::body::Action;
use rand::{Rng, SeedableRng};

/// The names [`by_name`] knows.
pub const NAMES: [&str; 3] = ["shortest-path", "random", "forward"];

/// A harness agent by name.
pub fn by_name(name: &str) -> Option<Box<dyn Agent>> {
    match name {
        "shortest-path" => Some(Box::new(ShortestPathAgent)),
        "random" => Some(Box::new(RandomAgent::default())),
        "forward" => Some(Box::new(ForwardAgent)),
        _ => None,
    }
}

/// Follows the geodesic shortest path with discrete actions and stops within the success distance. It reads the
/// follower from the oracle sensor, so it needs `oracle.sensor = true` (the eval command sets it and records it).
pub struct ShortestPathAgent;

impl Agent for ShortestPathAgent {
    fn name(&self) -> &str {
        "shortest-path"
    }
    fn reset(&mut self, _goal: &GoalSpec) -> Result<(), AgentError> {
        Ok(())
    }
    fn act(&mut self, obs: &Observation) -> Result<Action, AgentError> {
        let f = obs.oracle.and_then(|o| o.follower).ok_or_else(|| AgentError("shortest-path needs the oracle sensor (oracle.sensor = true)".into()))?;
        Ok(f.next_action())
    }
}

/// Uniform over move_forward / turn_left / turn_right, calling STOP with probability `stop_probability` per step.
pub struct RandomAgent {
    pub stop_probability: f64,
    rng: rand_chacha::ChaCha8Rng,
}

impl Default for RandomAgent {
    fn default() -> Self {
        RandomAgent { stop_probability: 0.01, rng: rand_chacha::ChaCha8Rng::seed_from_u64(0) }
    }
}

impl Agent for RandomAgent {
    fn name(&self) -> &str {
        "random"
    }
    fn reset(&mut self, goal: &GoalSpec) -> Result<(), AgentError> {
        self.rng = rand_chacha::ChaCha8Rng::seed_from_u64(goal.seed);
        Ok(())
    }
    fn act(&mut self, _obs: &Observation) -> Result<Action, AgentError> {
        if self.rng.random_bool(self.stop_probability) {
            return Ok(Action::Stop);
        }
        Ok([Action::MoveForward, Action::TurnLeft, Action::TurnRight][self.rng.random_range(0..3)])
    }
}

/// Always moves forward (never stops).
pub struct ForwardAgent;

impl Agent for ForwardAgent {
    fn name(&self) -> &str {
        "forward"
    }
    fn reset(&mut self, _goal: &GoalSpec) -> Result<(), AgentError> {
        Ok(())
    }
    fn act(&mut self, _obs: &Observation) -> Result<Action, AgentError> {
        Ok(Action::MoveForward)
    }
}
