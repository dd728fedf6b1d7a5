//! Harness agents: `shortest-path` (the upper bound that checks the harness), `random` and `forward`; and
//! [`EvalAgent`], what the runner runs: a policy behind `api::Agent`, or the privileged follower.

use api::{Action, Agent, AgentError, DebugOverlay, GoalSpec, Observation, OracleNeeds, OracleView, RgbImage};
use rand::{Rng, SeedableRng};

/// The names [`by_name`] knows.
pub const NAMES: [&str; 3] = ["shortest-path", "random", "forward"];

/// A harness agent by name.
pub fn by_name(name: &str) -> Option<EvalAgent> {
    match name {
        "shortest-path" => Some(EvalAgent::ShortestPath),
        "random" => Some(EvalAgent::Policy(Box::new(RandomAgent::default()))),
        "forward" => Some(EvalAgent::Policy(Box::new(ForwardAgent))),
        _ => None,
    }
}

/// What the episode runner runs.
pub enum EvalAgent {
    /// A policy: it sees observations only (and oracle views for the components it declares, when granted).
    Policy(Box<dyn Agent>),
    /// The privileged geodesic follower (habitat's `ShortestPathFollower`): the runner computes its action from
    /// the navmesh, so it needs `oracle.follower = true` and its results are an upper bound that checks the
    /// harness, not an agent's score.
    ShortestPath,
}

impl EvalAgent {
    pub fn name(&self) -> &str {
        match self {
            EvalAgent::Policy(a) => a.name(),
            EvalAgent::ShortestPath => "shortest-path",
        }
    }
    /// What the runner must grant before it runs this agent.
    pub fn oracle_needs(&self) -> OracleNeeds {
        match self {
            EvalAgent::Policy(a) => a.oracle_needs(),
            EvalAgent::ShortestPath => OracleNeeds::default(),
        }
    }
    /// Whether it reads the privileged follower.
    pub fn needs_follower(&self) -> bool {
        matches!(self, EvalAgent::ShortestPath)
    }
    pub fn reset(&mut self, goal: &GoalSpec, goal_oracle: Option<&OracleView>) -> Result<(), AgentError> {
        match self {
            EvalAgent::Policy(a) => a.reset(goal, goal_oracle),
            EvalAgent::ShortestPath => Ok(()),
        }
    }
    pub fn drain_stage_seconds(&mut self) -> Vec<(&'static str, f64)> {
        match self {
            EvalAgent::Policy(a) => a.drain_stage_seconds(),
            EvalAgent::ShortestPath => Vec::new(),
        }
    }
    pub fn drain_events(&mut self) -> Vec<serde_json::Value> {
        match self {
            EvalAgent::Policy(a) => a.drain_events(),
            EvalAgent::ShortestPath => Vec::new(),
        }
    }
    pub fn agent_reason(&self, events: &[serde_json::Value]) -> Option<String> {
        match self {
            EvalAgent::Policy(a) => a.agent_reason(events),
            EvalAgent::ShortestPath => None,
        }
    }
    /// The agent's map and overlay for a video frame.
    pub fn debug(&self) -> (Option<RgbImage>, Option<DebugOverlay>) {
        match self {
            EvalAgent::Policy(a) => a.debug_views().map(|d| (d.debug_map(), d.debug_overlay())).unwrap_or((None, None)),
            EvalAgent::ShortestPath => (None, None),
        }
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
    fn reset(&mut self, goal: &GoalSpec, _goal_oracle: Option<&OracleView>) -> Result<(), AgentError> {
        self.rng = rand_chacha::ChaCha8Rng::seed_from_u64(goal.seed);
        Ok(())
    }
    fn act(&mut self, _obs: &Observation, _oracle: Option<&OracleView>) -> Result<Action, AgentError> {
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
    fn reset(&mut self, _goal: &GoalSpec, _goal_oracle: Option<&OracleView>) -> Result<(), AgentError> {
        Ok(())
    }
    fn act(&mut self, _obs: &Observation, _oracle: Option<&OracleView>) -> Result<Action, AgentError> {
        Ok(Action::MoveForward)
    }
}
