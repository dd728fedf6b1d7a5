//! The policy interface every agent implements.

use crate::action::Action;
use crate::debug::DebugOverlay;
use crate::goal::GoalSpec;
use crate::observation::{Observation, RgbImage};
use crate::oracle::{OracleNeeds, OracleView};

/// A policy failure on one episode; the runner records the episode as failed with this reason and goes on.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct AgentError(pub String);

/// A navigation policy. One instance runs one episode at a time; the runner builds one per worker.
///
/// The harness calls [`reset`](Agent::reset) once per episode, then [`act`](Agent::act) once per step until the
/// agent returns [`Action::Stop`] or the step limit is reached, draining [`drain_events`](Agent::drain_events)
/// after every call into the episode record.
pub trait Agent: Send {
    /// Short name recorded in results (e.g. `mcnav`, `mcnav-base`).
    fn name(&self) -> &str;
    /// Which of this agent's components want ground truth. The runner refuses to run an agent whose needs the
    /// profile's `oracle.*` keys do not grant, and passes an [`OracleView`] to `reset`/`act` only when some need
    /// is granted. Default: none.
    fn oracle_needs(&self) -> OracleNeeds {
        OracleNeeds::default()
    }
    /// Start a new episode. `goal_oracle`: ground truth of the IIN goal image (only with a granted need).
    fn reset(&mut self, goal: &GoalSpec, goal_oracle: Option<&OracleView>) -> Result<(), AgentError>;
    /// Choose the next action. `oracle`: ground truth of this observation's image (only with a granted need);
    /// route it to the components that declared the need and to no other.
    fn act(&mut self, obs: &Observation, oracle: Option<&OracleView>) -> Result<Action, AgentError>;
    /// Decisions and diagnostics since the last call (strategy chosen, VLM scores, …), appended to the episode
    /// record in order.
    /// Seconds spent in named stages of `reset`/`act` since the last call (e.g. `perception`, `vlm`), for the run's
    /// time split; the runner counts the rest of `act` as `agent`. Default: none.
    fn drain_stage_seconds(&mut self) -> Vec<(&'static str, f64)> {
        Vec::new()
    }
    fn drain_events(&mut self) -> Vec<serde_json::Value> {
        Vec::new()
    }
    /// The agent's own account of why a finished episode failed, from its recorded events (its view, not the
    /// ground truth; the harness diagnoses failures from ground truth separately). Goes into the record's
    /// `agent_reason`.
    fn agent_reason(&self, events: &[serde_json::Value]) -> Option<String> {
        let _ = events;
        None
    }
    /// The agent's views for episode videos, if it has any.
    fn debug_views(&self) -> Option<&dyn DebugViews> {
        None
    }
}

/// What an agent shows on episode videos; asked once a step, and only while a video is recorded.
pub trait DebugViews {
    /// The agent's top-down map (obstacles, explored area, frontiers, nodes, goal), drawn as it likes.
    /// `None`: the video draws the harness map.
    fn debug_map(&self) -> Option<RgbImage> {
        None
    }
    /// The agent's detections and decision for the frame it just acted on ([`DebugOverlay`]).
    fn debug_overlay(&self) -> Option<DebugOverlay> {
        None
    }
}
