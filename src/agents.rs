//! The MCNav agents from the `agent` crate, by name, for `mcnav eval`.
//!
//! The agent's settings come from the profile's `[agent]` table (any key of `agent::config::AgentConfig`, e.g.
//! `--set agent.perception.kind=nanodet`); the body's step, turn and radius always come from the profile's
//! `[body]`, so the agent's model of its own motion matches the simulator's.

use agent::config::{AgentConfig, PerceptionKind};
use sim::harness::Agent;
use sim::task::Profile;
use std::collections::BTreeMap;

/// Agent names served by the `agent` crate.
pub const NAMES: [&str; 2] = ["mcnav-base", "mcnav"];

/// VLMs built in this process, by their config: every worker of a run (and every run of `mcnav ablate` with the
/// same `[agent.vlm]`) shares one, so an OpenAI backend's concurrency limit and response cache are global.
static VLMS: std::sync::Mutex<Vec<(String, std::sync::Arc<dyn agent::vlm::Vlm>)>> = std::sync::Mutex::new(Vec::new());

fn shared_vlm(cfg: &agent::vlm::VlmConfig) -> Result<std::sync::Arc<dyn agent::vlm::Vlm>, String> {
    let key = format!("{cfg:?}");
    let mut v = VLMS.lock().unwrap_or_else(|e| e.into_inner());
    if let Some((_, vlm)) = v.iter().find(|(k, _)| *k == key) {
        return Ok(vlm.clone());
    }
    let vlm = agent::vlm::build(cfg).map_err(|e| e.to_string())?;
    v.push((key, vlm.clone()));
    Ok(vlm)
}

/// Statistics of the VLM a profile's `mcnav` agent uses, if it has been built in this process (calls made by
/// this process only: a resumed run counts the episodes it ran).
pub fn vlm_stats(name: &str, profile: &Profile) -> Option<agent::vlm::stats::StatsSnapshot> {
    if name != "mcnav" {
        return None;
    }
    let key = format!("{:?}", vlm_config(profile).ok()?);
    let v = VLMS.lock().unwrap_or_else(|e| e.into_inner());
    v.iter().find(|(k, _)| *k == key).map(|(_, vlm)| vlm.stats())
}

/// `[agent.vlm]` → the VLM config (the oracle VLM unless the profile says otherwise).
fn vlm_config(profile: &Profile) -> Result<agent::vlm::VlmConfig, String> {
    let t = profile.agent.get("vlm").cloned().unwrap_or(toml::Value::Table(Default::default()));
    t.try_into().map_err(|e: toml::de::Error| format!("[agent.vlm]: {}", e.message()))
}

/// `[agent]` minus `vlm` → the full agent's config; body amounts from `[body]`.
fn mcnav_config(profile: &Profile) -> Result<agent::mcnav::McnavConfig, String> {
    let mut t = profile.agent.clone();
    t.remove("vlm");
    let mut cfg: agent::mcnav::McnavConfig = toml::Value::Table(t).try_into().map_err(|e: toml::de::Error| format!("[agent]: {}", e.message()))?;
    cfg.base.forward_step_m = profile.body.forward_step_m;
    cfg.base.turn_deg = profile.body.turn_deg;
    cfg.base.body_radius_m = profile.body.radius_m;
    Ok(cfg)
}

/// The agent config a profile asks for.
pub fn agent_config(profile: &Profile) -> Result<AgentConfig, String> {
    let mut cfg: AgentConfig = toml::Value::Table(profile.agent.clone()).try_into().map_err(|e: toml::de::Error| format!("[agent]: {}", e.message()))?;
    cfg.forward_step_m = profile.body.forward_step_m;
    cfg.turn_deg = profile.body.turn_deg;
    cfg.body_radius_m = profile.body.radius_m;
    cfg.validate().map_err(|e| format!("[agent]: {e}"))?;
    Ok(cfg)
}

/// Build an MCNav agent; `None` for an unknown name.
pub fn make(name: &str, profile: &Profile) -> Option<Result<Box<dyn Agent>, String>> {
    match name {
        "mcnav-base" => Some(agent_config(profile).and_then(|cfg| {
            if cfg.perception.kind == PerceptionKind::Oracle && !profile.oracle.sensor {
                return Err("mcnav-base with oracle perception needs the oracle sensor: add --set oracle.sensor=true (or use --set agent.perception.kind=nanodet)".into());
            }
            agent::policy::McnavBase::new(cfg).map(|a| Box::new(a) as Box<dyn Agent>).map_err(|e| e.0)
        })),
        "mcnav" => Some((|| {
            let cfg = mcnav_config(profile)?;
            let vcfg = vlm_config(profile)?;
            if !profile.oracle.sensor && (cfg.base.perception.kind == PerceptionKind::Oracle || vcfg.backend == agent::vlm::BackendKind::Oracle) {
                return Err("mcnav with oracle perception or the oracle VLM needs the oracle sensor: add --set oracle.sensor=true".into());
            }
            let vlm = shared_vlm(&vcfg)?;
            agent::mcnav::Mcnav::new(cfg, vlm).map(|a| Box::new(a) as Box<dyn Agent>).map_err(|e| e.0)
        })()),
        _ => None,
    }
}

/// What backends an agent will use (perception, VLM), for the run's record.
pub fn backends(name: &str, profile: &Profile) -> BTreeMap<String, String> {
    let mut m = BTreeMap::new();
    m.insert("agent".to_string(), name.to_string());
    if name == "mcnav-base" {
        if let Ok(cfg) = agent_config(profile) {
            m.insert("perception".to_string(), cfg.perception.kind.as_str().to_string());
        }
    }
    if name == "mcnav" {
        if let Ok(cfg) = mcnav_config(profile) {
            m.insert("perception".to_string(), cfg.base.perception.kind.as_str().to_string());
        }
        if let Ok(v) = vlm_config(profile) {
            m.insert("vlm".to_string(), format!("{:?}", v.backend).to_lowercase());
        }
    }
    m
}
