//! Every agent `mcnav eval` can run, by name: the harness's own (`bench::agents`) and the MCNav agents
//! (`agent::registry`), built from one validated profile.

use agent::registry::{self, BodyParams};
use bench::agents::EvalAgent;
use bench::task::Profile;
use std::collections::BTreeMap;

fn body(profile: &Profile) -> BodyParams {
    BodyParams { forward_step_m: profile.body.forward_step_m, turn_deg: profile.body.turn_deg, radius_m: profile.body.radius_m }
}

/// All agent names, harness agents first.
pub fn names() -> Vec<&'static str> {
    let mut v: Vec<&str> = bench::agents::NAMES.to_vec();
    v.extend(registry::NAMES);
    v
}

/// Build an agent by name; `None` for an unknown name. An agent whose oracle needs the profile does not grant
/// is refused here, with the key to set.
pub fn make(name: &str, profile: &Profile) -> Option<Result<EvalAgent, String>> {
    if let Some(a) = bench::agents::by_name(name) {
        return Some(Ok(a));
    }
    let built = registry::build(name, &profile.agent, body(profile))?;
    Some(built.and_then(|a| {
        profile.oracle.grant(&a.oracle_needs()).map_err(|e| format!("{name}: {e}"))?;
        Ok(EvalAgent::Policy(a))
    }))
}

/// The base agent's config a profile asks for (calibration, benchmarks).
pub fn agent_config(profile: &Profile) -> Result<agent::config::AgentConfig, String> {
    registry::agent_config(&profile.agent, body(profile))
}

/// What backends an agent will use, for the run's record.
pub fn backends(name: &str, profile: &Profile) -> BTreeMap<String, String> {
    let mut m = registry::backends(name, &profile.agent, body(profile));
    m.insert("agent".to_string(), name.to_string());
    m
}

/// Statistics of a `mcnav` agent's VLM in this process.
pub fn vlm_stats(name: &str, profile: &Profile) -> Option<agent::vlm::stats::StatsSnapshot> {
    registry::vlm_stats(name, &profile.agent)
}
