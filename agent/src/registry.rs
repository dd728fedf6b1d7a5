//! The MCNav agents by name, built from a profile's `[agent]` table.
//!
//! Any key of [`AgentConfig`] (for `mcnav-base`) or [`McnavConfig`] (for `mcnav`; the base's keys then sit under
//! `base`, as in the bundled profiles' `[agent]` tables) can be set, e.g. `--set agent.perception.kind=nanodet`;
//! `[agent.vlm]` configures the full agent's VLM. The body's step, turn and radius always come from the caller
//! ([`BodyParams`], the profile's `[body]`), so the agent's model of its own motion matches the simulator's.

use crate::config::AgentConfig;
use crate::mcnav::{Mcnav, McnavConfig};
use crate::policy::McnavBase;
use crate::vlm::{self, stats::StatsSnapshot, Vlm, VlmConfig};
use api::Agent;
use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};

/// Agent names this crate serves.
pub const NAMES: [&str; 2] = ["mcnav-base", "mcnav"];

/// The body amounts the agent must agree with (the profile's `[body]`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BodyParams {
    pub forward_step_m: f32,
    pub turn_deg: f32,
    pub radius_m: f32,
}

/// VLMs built in this process, by their config: every worker of a run (and every run of `mcnav ablate` with the
/// same `[agent.vlm]`) shares one, so an OpenAI backend's concurrency limit and response cache are global.
static VLMS: Mutex<Vec<(String, Arc<dyn Vlm>)>> = Mutex::new(Vec::new());

fn shared_vlm(cfg: &VlmConfig) -> Result<Arc<dyn Vlm>, String> {
    let key = format!("{cfg:?}");
    let mut v = VLMS.lock().unwrap_or_else(|e| e.into_inner());
    if let Some((_, vlm)) = v.iter().find(|(k, _)| *k == key) {
        return Ok(vlm.clone());
    }
    let vlm = vlm::build(cfg).map_err(|e| e.to_string())?;
    v.push((key, vlm.clone()));
    Ok(vlm)
}

/// Statistics of the VLM a `mcnav` agent with this `[agent]` table uses, if it has been built in this process
/// (calls made by this process only: a resumed run counts the episodes it ran).
pub fn vlm_stats(name: &str, table: &toml::Table) -> Option<StatsSnapshot> {
    if name != "mcnav" {
        return None;
    }
    let key = format!("{:?}", vlm_config(table).ok()?);
    let v = VLMS.lock().unwrap_or_else(|e| e.into_inner());
    v.iter().find(|(k, _)| *k == key).map(|(_, vlm)| vlm.stats())
}

/// `[agent.vlm]` → the VLM config (the oracle VLM unless the table says otherwise).
pub fn vlm_config(table: &toml::Table) -> Result<VlmConfig, String> {
    let t = table.get("vlm").cloned().unwrap_or(toml::Value::Table(Default::default()));
    t.try_into().map_err(|e: toml::de::Error| format!("[agent.vlm]: {}", e.message()))
}

/// `[agent]` without the keys the harness reads (`goal.category_from`: whether the runner tells IIN/TN agents
/// the goal category; the agent infers it when the goal spec carries none).
fn agent_keys(table: &toml::Table) -> toml::Table {
    let mut t = table.clone();
    if let Some(toml::Value::Table(g)) = t.get_mut("goal") {
        g.remove("category_from");
        if g.is_empty() {
            t.remove("goal");
        }
    }
    t
}

/// `[agent]` minus `vlm` → the full agent's config, with the body's amounts.
pub fn mcnav_config(table: &toml::Table, body: BodyParams) -> Result<McnavConfig, String> {
    let mut t = agent_keys(table);
    t.remove("vlm");
    let mut cfg: McnavConfig = toml::Value::Table(t).try_into().map_err(|e: toml::de::Error| format!("[agent]: {}", e.message()))?;
    cfg.base.forward_step_m = body.forward_step_m;
    cfg.base.turn_deg = body.turn_deg;
    cfg.base.body_radius_m = body.radius_m;
    cfg.validate().map_err(|e| format!("[agent]: {e}"))?;
    Ok(cfg)
}

/// `[agent]` → the base agent's config, with the body's amounts.
pub fn agent_config(table: &toml::Table, body: BodyParams) -> Result<AgentConfig, String> {
    let mut cfg: AgentConfig = toml::Value::Table(agent_keys(table)).try_into().map_err(|e: toml::de::Error| format!("[agent]: {}", e.message()))?;
    cfg.forward_step_m = body.forward_step_m;
    cfg.turn_deg = body.turn_deg;
    cfg.body_radius_m = body.radius_m;
    cfg.validate().map_err(|e| format!("[agent]: {e}"))?;
    Ok(cfg)
}

/// Build an MCNav agent; `None` for a name this crate does not serve.
pub fn build(name: &str, table: &toml::Table, body: BodyParams) -> Option<Result<Box<dyn Agent>, String>> {
    match name {
        "mcnav-base" => Some(agent_config(table, body).and_then(|cfg| McnavBase::new(cfg).map(|a| Box::new(a) as Box<dyn Agent>).map_err(|e| e.0))),
        "mcnav" => Some((|| {
            let cfg = mcnav_config(table, body)?;
            let vlm = shared_vlm(&vlm_config(table)?)?;
            Mcnav::new(cfg, vlm).map(|a| Box::new(a) as Box<dyn Agent>).map_err(|e| e.0)
        })()),
        _ => None,
    }
}

/// What backends an agent will use (perception, VLM with its description), for the run's record.
/// The detector for run records, with the weights it loads: `nanodet (rten, embedded nanodet-coco-416.onnx (… bytes))`.
fn perception_name(p: &crate::config::PerceptionConfig) -> String {
    match p.kind {
        crate::config::PerceptionKind::Nanodet => {
            format!("nanodet ({}, {})", p.nanodet.runtime.as_str(), crate::perception::nanodet::model_source(&p.nanodet).describe())
        }
        k => k.as_str().to_string(),
    }
}

/// The IIN matcher for run records, with the weights it loads (used on IIN episodes only).
fn matcher_name(m: &crate::config::MatcherConfig) -> String {
    let file = |p: &Option<std::path::PathBuf>, name: &str| p.as_ref().map_or_else(|| format!("embedded {name}"), |p| p.display().to_string());
    match m.kind {
        crate::config::MatcherKind::Lightglue => {
            let l = &m.lightglue;
            format!(
                "lightglue (DISK {} + LightGlue {}, {} keypoints)",
                file(&l.disk_model, "disk-top2048.onnx"),
                file(&l.lightglue_model, "disk-lightglue.onnx"),
                l.max_keypoints
            )
        }
        k => k.as_str().to_string(),
    }
}

pub fn backends(name: &str, table: &toml::Table, body: BodyParams) -> BTreeMap<String, String> {
    let mut m = BTreeMap::new();
    m.insert("agent".to_string(), name.to_string());
    if name == "mcnav-base" {
        if let Ok(cfg) = agent_config(table, body) {
            m.insert("perception".to_string(), perception_name(&cfg.perception));
            m.insert("matcher".to_string(), matcher_name(&cfg.goal.matcher));
        }
    }
    if name == "mcnav" {
        if let Ok(cfg) = mcnav_config(table, body) {
            m.insert("perception".to_string(), perception_name(&cfg.base.perception));
            m.insert("matcher".to_string(), matcher_name(&cfg.base.goal.matcher));
        }
        if let Ok(v) = vlm_config(table) {
            m.insert("vlm".to_string(), v.describe());
        }
    }
    m
}
