//! [`McnavConfig`]: the full agent's configuration (the `[agent]` table of an `mcnav` profile).

use crate::config::AgentConfig;
use crate::memory::MemoryConfig;
use serde::{Deserialize, Serialize};

/// The full agent's configuration: the base system's, the cognitive map's, the module switches and thresholds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct McnavConfig {
    pub base: AgentConfig,
    pub memory: MemoryConfig,
    /// Dynamic cognitive map (Table 2 "CMap"). Off: no memory; `gr`, `mgr`, `bl` and the ON map-consistency check
    /// have nothing to work on.
    pub cmap: bool,
    /// Goal re-validation ("GR").
    pub gr: bool,
    /// Missed-goal re-exploration ("MGR").
    pub mgr: bool,
    /// Blacklist ("BL").
    pub bl: bool,
    /// Double check ("DC").
    pub dc: bool,
    /// τ_rev: re-validation threshold on ℓ_rev (paper: 0.7).
    pub tau_rev: f64,
    /// τ_ree: re-exploration threshold on ℓ_ree (paper: 0.5).
    pub tau_ree: f64,
    /// τ_t: double-check confidence threshold (paper: 0.7).
    pub tau_t: f64,
    /// C_base: categories always kept in the cognitive map (the paper: chair, plant, sofa, bed, toilet, tv, table, …).
    pub c_base: Vec<String>,
    /// The names C_LLM may be chosen from (what the detector can find; the project categories).
    pub c_llm_vocabulary: Vec<String>,
    /// At most this many C_LLM objects.
    pub c_llm_max: usize,
    /// r of N_j for s_spa (m).
    pub spatial_radius_m: f32,
    /// Steps between decision points while the base explores (the paper's long-term goal interval: 20).
    pub decision_interval_steps: u32,
    /// A temporary goal is reached within this distance (m) of the node's centre.
    pub arrive_radius_m: f32,
    /// Left turns of the 360° scan; 0 = 360 / turn angle.
    pub scan_turns: u32,
    /// A temporary goal not reached in this many steps is abandoned.
    pub temp_goal_timeout_steps: u32,
    /// Failed re-validations in a row before a temporary blacklisting (paper: 3).
    pub bl_fail_limit: u32,
    /// "Significant new evidence" lifting a temporary blacklisting: a new top view better by this much.
    pub bl_lift_margin: f32,
    /// ON double check: half-size (m) of the map region around the candidate searched for goal-category nodes.
    pub dc_region_m: f32,
    /// ON double check: when the map has no confirmed goal-category node near the candidate yet, look at the
    /// candidate for up to this many steps before answering (0: answer at once). Default 8 = twice
    /// `memory.min_observations`: half the look's frames face the candidate, the others are one turn away.
    pub dc_look_steps: u32,
    /// Base candidates within this distance (m) of a node belong to it (rematch, hand-over).
    pub rematch_radius_m: f32,
    /// A node whose temporary goal was abandoned (unreachable, timeout) is not chosen again for this many steps.
    pub cooldown_steps: u32,
}

impl Default for McnavConfig {
    fn default() -> Self {
        let s = |v: &[&str]| v.iter().map(|x| x.to_string()).collect::<Vec<_>>();
        McnavConfig {
            base: AgentConfig::default(),
            memory: MemoryConfig::default(),
            cmap: true,
            gr: true,
            mgr: true,
            bl: true,
            dc: true,
            tau_rev: 0.7,
            tau_ree: 0.5,
            tau_t: 0.7,
            c_base: s(&[
                "chair",
                "sofa",
                "plant",
                "bed",
                "toilet",
                "tv_monitor",
                "table",
                "sink",
                "nightstand",
                "lamp",
                "bathtub",
                "cabinet",
                "desk",
                "refrigerator",
            ]),
            c_llm_vocabulary: s(&[
                "bathtub",
                "bed",
                "bench",
                "cabinet",
                "chair",
                "curtain",
                "desk",
                "dishwasher",
                "fireplace",
                "lamp",
                "laptop",
                "mirror",
                "nightstand",
                "oven",
                "piano",
                "picture",
                "plant",
                "refrigerator",
                "rug",
                "shelf",
                "shower",
                "sink",
                "sofa",
                "stove",
                "table",
                "toilet",
                "tv_monitor",
                "washing_machine",
            ]),
            c_llm_max: 5,
            spatial_radius_m: 1.5,
            decision_interval_steps: 20,
            arrive_radius_m: 1.0,
            scan_turns: 0,
            temp_goal_timeout_steps: 150,
            bl_fail_limit: 3,
            bl_lift_margin: 0.05,
            dc_region_m: 1.0,
            dc_look_steps: 8,
            rematch_radius_m: 1.5,
            cooldown_steps: 100,
        }
    }
}

impl McnavConfig {
    /// The base system alone (Table 2 row a).
    pub fn base_only() -> Self {
        McnavConfig { cmap: false, gr: false, mgr: false, bl: false, dc: false, ..Default::default() }
    }

    /// Table 2's rows a–f (CMap, GR, MGR, BL, DC) on top of `self`.
    pub fn ablation_row(&self, row: char) -> Option<Self> {
        let (cmap, gr, mgr, bl, dc) = match row {
            'a' => (false, false, false, false, false),
            'b' => (true, true, false, true, false),
            'c' => (true, true, true, true, false),
            'd' => (true, true, true, false, false),
            'e' => (true, false, false, false, true),
            'f' => (true, true, true, true, true),
            _ => return None,
        };
        Some(McnavConfig { cmap, gr, mgr, bl, dc, ..self.clone() })
    }

    pub fn from_json(text: &str) -> Result<Self, String> {
        let c: McnavConfig = serde_json::from_str(text).map_err(|e| format!("mcnav config: {e}"))?;
        c.validate()?;
        Ok(c)
    }

    pub fn validate(&self) -> Result<(), String> {
        self.base.validate()?;
        self.memory.validate()?;
        for (n, v) in [("tau_rev", self.tau_rev), ("tau_ree", self.tau_ree), ("tau_t", self.tau_t)] {
            if !(0.0..=1.0).contains(&v) {
                return Err(format!("{n} = {v} must be in [0, 1]"));
            }
        }
        if self.decision_interval_steps == 0 || self.bl_fail_limit == 0 {
            return Err("decision_interval_steps and bl_fail_limit must be ≥ 1".into());
        }
        for (n, v) in [
            ("spatial_radius_m", self.spatial_radius_m),
            ("arrive_radius_m", self.arrive_radius_m),
            ("dc_region_m", self.dc_region_m),
            ("rematch_radius_m", self.rematch_radius_m),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("{n} = {v} must be > 0"));
            }
        }
        Ok(())
    }
}
