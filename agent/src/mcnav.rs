//! [`Mcnav`]: the full MCNav agent (paper §4, Algorithm 1) as a [`api::Agent`]: the base navigation
//! system ([`McnavBase`]) + the dynamic cognitive map + memory-aware exploration + blacklist + double check, each
//! switchable ([`McnavConfig`]: `cmap`, `gr`, `mgr`, `bl`, `dc`; thresholds `tau_rev`, `tau_ree`, `tau_t`) so the
//! ablation rows of Tables 2 and 3 can be rerun.
//!
//! Per step:
//! 1. the first step extracts G = {c, a_int, a_ext} and C_LLM with the VLM (ON: co-occurring objects; IIN:
//!    attributes and key landmarks of the goal image; TN: attributes and objects named in the text), and
//!    C_cog = C_base ∪ C_LLM becomes the extra detector vocabulary;
//! 2. the base system's stages run in turn ([`McnavBase::observe`], [`McnavBase::perceive`] with C_cog as extra
//!    vocabulary, [`McnavBase::add_detections`], [`McnavBase::decide_action`]); the perception they return is
//!    the memory layer's input;
//! 3. the cognitive map fuses the step's detections (`cmap`);
//! 4. double check before committing to a goal (`dc`): IIN when the base confirms a candidate by keypoints, TN
//!    when the base starts pursuing a candidate (category match): the VLM's double_check on the current view,
//!    pass iff `is_match` and confidence ≥ `tau_t`; ON when the base is about to stop at a candidate: map
//!    consistency (a confirmed node of the goal category within `dc_region_m` of the candidate), after looking
//!    at the candidate for up to `dc_look_steps` steps when the map has no node there yet. A failed check
//!    rejects the candidate and the base decides again; an ON candidate so rejected is re-opened if the map
//!    later confirms a goal-category node in its region. Details in [`double_check`];
//! 5. a base candidate being pursued has priority (the goal is matched). Otherwise an active temporary goal is
//!    driven (go to the node, 360° scan, rematch); otherwise, at a decision point (every
//!    `decision_interval_steps`, when a temporary goal ends, or when the base has no frontier left), Algorithm 1:
//!    goal re-validation over the goal-category nodes (ℓ_rev > `tau_rev`), else missed-goal re-exploration over
//!    C_LLM nodes (ℓ_ree > `tau_ree`), else the base's frontier.
//!
//! **Exploration rule (issue 20).** The memory layer recovers missed goals; it never ends the search:
//! - only the base system issues STOP (at a matched goal, or with `exploration_done` once no reachable frontier
//!   is left after its retries), and the memory layer may only override one (`stop_overridden`);
//! - missed-goal re-exploration takes turns with frontier exploration: the decision point at the end of a
//!   temporary goal considers goal re-validation only, so after a re-exploration scan the base's frontiers get
//!   at least `decision_interval_steps` before the next one, unless no frontier is left (`exploration_exhausted`,
//!   where both strategies are considered). Without this, nodes of the many co-occurring categories (C_LLM) with
//!   ℓ_ree > τ_ree chain one scan after another until the step budget is spent with frontiers unexplored;
//! - a re-exploration scan counts for every related node within `spatial_radius_m` of where it was made
//!   (`temp_goal` done, `covered`): they are not scanned again from the same place;
//! - goal re-validation may chain (its nodes are the goal category's, bounded by the blacklist).
//!
//! **Rematch after a re-validation scan.** The base candidates near the node are re-opened for the base's own
//! matching (keypoints for IIN, category for ON/TN); with `dc` on and IIN/TN the VLM double check of the node's
//! best view from the scan may also confirm the nearest base candidate. If no base candidate near the node ends up
//! pursued, the node failed verification on arrival → permanent blacklist (`bl`); likewise when a re-opened
//! candidate is rejected again.
//!
//! Events (besides the base's): `memory_init`, `node_confirmed`, `decision` (strategy, per-node s_spa/s_int/s_ext/
//! ℓ_rev and ℓ_ree), `temp_goal` (started / arrived / abandoned / done / handed_over), `blacklist` (from, to,
//! reason), `double_check` (kind, candidate, passed, confidence; ON: nodes, looked_steps), `double_check_looking`,
//! `double_check_deferred`, `double_check_evidence`, `double_check_waived`,
//! `vlm_error`. [`crate::reason`] derives the
//! agent's own reason for a failed episode from them.

mod config;
mod double_check;
mod strategies;

pub use config::McnavConfig;

use crate::memory::{Blacklist, CognitiveMap, Strategy};
use crate::perception::{build_detector, Detector};
use crate::policy::McnavBase;
use crate::vlm::{
    norm_name, AttributeExtractionRequest, CallContext, CooccurringObjectsRequest, DescriptionObjectsRequest, Goal, KeyLandmarksRequest, TargetCategoryRequest,
    Vlm, VlmError, VlmExt, VlmImage,
};
use api::Action;
use api::{Agent, AgentError, DebugViews, GoalSpec, Observation, OracleImage, OracleNeeds, OracleView, TaskKind};
use glam::Vec2;
use serde::Serialize;
use serde_json::{json, Value};
use std::collections::{BTreeMap, BTreeSet};
use std::sync::Arc;
use std::time::Instant;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
enum TempKind {
    Revalidation,
    Reexploration,
}

#[derive(Clone, Copy, Debug)]
enum Phase {
    Going,
    Scanning { left: u32, since: u32 },
}

#[derive(Clone, Copy, Debug)]
struct TempGoal {
    kind: TempKind,
    node: u32,
    target: Vec2,
    /// ℓ_rev or ℓ_ree that chose it.
    #[allow(dead_code)]
    score: f64,
    started: u32,
    phase: Phase,
}

/// The ON double check looking at a candidate before it answers.
#[derive(Clone, Copy, Debug)]
struct DcLook {
    candidate: u32,
    started: u32,
}

#[derive(Clone, Copy, Debug)]
struct RevScore {
    version: u32,
    s_int: f64,
    s_ext: f64,
}

pub struct Mcnav {
    cfg: McnavConfig,
    base: McnavBase,
    vlm: Arc<dyn Vlm>,
    /// The same backend, timed (the `vlm` stage of the run's time split).
    vlm_timer: Arc<crate::vlm::TimedVlm>,
    /// The detector's extra vocabulary this episode (C_cog when `cmap` is on).
    extra_vocabulary: Vec<String>,
    /// Whether the VLM is the oracle (it then gets each image's oracle view, when the run grants it).
    vlm_is_oracle: bool,
    /// This step's and the goal image's oracle views, for the oracle VLM's images.
    frame_oracle: Option<Arc<OracleImage>>,
    goal_oracle: Option<Arc<OracleImage>>,
    cogmap: CognitiveMap,
    blacklist: Blacklist,
    events: Vec<Value>,
    // episode
    task: Option<TaskKind>,
    goal_spec: GoalSpec,
    goal: Goal,
    c_llm: Vec<String>,
    initialised: bool,
    temp: Option<TempGoal>,
    last_decision: u32,
    rev_cache: BTreeMap<u32, RevScore>,
    ree_cache: BTreeMap<u32, (u32, f64)>,
    reexplored: BTreeSet<u32>,
    cooldown: BTreeMap<u32, u32>,
    /// Base candidate → the node whose re-validation re-opened or confirmed it.
    handed: BTreeMap<u32, u32>,
    dc_done: BTreeSet<u32>,
    /// ON candidates whose map-consistency check failed for want of a confirmed node (each is set aside once; a
    /// second failure is final).
    dc_deferred: BTreeSet<u32>,
    /// Of those, the ones still waiting for map evidence: (candidate, centroid).
    dc_pending: Vec<(u32, Vec2)>,
    /// The ON check's look in progress, and the candidates it has looked at.
    dc_look: Option<DcLook>,
    dc_looked: BTreeSet<u32>,
    /// The ON check was waived: exploration ended with candidates it had set aside.
    dc_waived: bool,
    last_pursued: Option<u32>,
    step: u32,
    /// Per-step wall time (ms) of the memory layer (cognitive-map update + double check + strategy selection,
    /// VLM calls included).
    pub memory_ms: Vec<f64>,
}

impl Mcnav {
    /// Build from a validated config and a VLM backend; loads the detector.
    pub fn new(cfg: McnavConfig, vlm: Arc<dyn Vlm>) -> Result<Mcnav, AgentError> {
        cfg.validate().map_err(AgentError)?;
        let det = build_detector(&cfg.base.perception)?;
        Ok(Self::with_detector(cfg, vlm, det))
    }

    pub fn with_detector(cfg: McnavConfig, vlm: Arc<dyn Vlm>, detector: Box<dyn Detector>) -> Mcnav {
        let mut base = McnavBase::with_detector(cfg.base.clone(), detector);
        base.set_name("mcnav");
        let vlm_is_oracle = vlm.info().backend == "oracle";
        let vlm_timer = crate::vlm::TimedVlm::new(vlm);
        let vlm: Arc<dyn Vlm> = vlm_timer.clone();
        Mcnav {
            cogmap: CognitiveMap::new(&cfg.memory),
            blacklist: Blacklist::new(cfg.bl_fail_limit, cfg.bl_lift_margin),
            base,
            vlm,
            vlm_timer,
            extra_vocabulary: Vec::new(),
            vlm_is_oracle,
            frame_oracle: None,
            goal_oracle: None,
            events: Vec::new(),
            task: None,
            goal_spec: GoalSpec::default(),
            goal: Goal::default(),
            c_llm: Vec::new(),
            initialised: false,
            temp: None,
            last_decision: 0,
            rev_cache: BTreeMap::new(),
            ree_cache: BTreeMap::new(),
            reexplored: BTreeSet::new(),
            cooldown: BTreeMap::new(),
            handed: BTreeMap::new(),
            dc_done: BTreeSet::new(),
            dc_deferred: BTreeSet::new(),
            dc_pending: Vec::new(),
            dc_look: None,
            dc_looked: BTreeSet::new(),
            dc_waived: false,
            last_pursued: None,
            step: 0,
            memory_ms: Vec::new(),
            cfg,
        }
    }

    pub fn config(&self) -> &McnavConfig {
        &self.cfg
    }
    pub fn base(&self) -> &McnavBase {
        &self.base
    }
    pub fn cognitive_map(&self) -> &CognitiveMap {
        &self.cogmap
    }
    pub fn blacklist(&self) -> &Blacklist {
        &self.blacklist
    }
    pub fn goal(&self) -> &Goal {
        &self.goal
    }
    pub fn c_llm(&self) -> &[String] {
        &self.c_llm
    }

    fn emit(&mut self, v: Value) {
        self.events.push(v);
    }

    fn ctx(&self) -> CallContext {
        CallContext::seeded(self.goal_spec.seed)
    }

    /// The current observation as a VLM image, with its oracle view when the oracle VLM was granted one.
    fn obs_image(&self, obs: &Observation) -> VlmImage {
        VlmImage { rgb: Arc::new(obs.rgb_image()), oracle: self.frame_oracle.clone() }
    }

    fn vlm_error(&mut self, prompt: &str, e: &Option<VlmError>) {
        if let Some(e) = e {
            let step = self.step;
            self.emit(json!({"event": "vlm_error", "step": step, "prompt": prompt, "code": e.code(), "error": e.to_string()}));
        }
    }

    /// G and C_LLM, on the first step.
    fn init_goal(&mut self) {
        let c = self.goal_spec.category.clone();
        let vocab = Some(self.cfg.c_llm_vocabulary.clone());
        let goal_img = self.goal_spec.image.clone().map(|img| VlmImage { rgb: Arc::new(img), oracle: self.goal_oracle.clone() });
        let text = self.goal_spec.text.clone();
        self.goal = Goal::category(&c);
        let need_vlm = self.cfg.cmap || self.cfg.dc;
        if need_vlm && matches!(self.task, Some(TaskKind::Iin) | Some(TaskKind::Tn)) {
            let req = AttributeExtractionRequest {
                target: c.clone(),
                image: if self.task == Some(TaskKind::Iin) { goal_img.clone() } else { None },
                text: text.clone(),
            };
            if req.image.is_some() || req.text.is_some() {
                let a = self.vlm.ask_or_fallback(&req, &self.ctx());
                self.vlm_error("attribute_extraction", &a.error);
                let some = |s: String| (!s.trim().is_empty()).then_some(s);
                self.goal.intrinsic = some(a.answer.intrinsic);
                self.goal.extrinsic = some(a.answer.extrinsic);
            }
        }
        self.c_llm.clear();
        if self.cfg.cmap {
            let ans = match (self.task, &goal_img, &text) {
                (Some(TaskKind::Iin), Some(img), _) => {
                    let a =
                        self.vlm.ask_or_fallback(&KeyLandmarksRequest { image: img.clone(), target: Some(c.clone()), vocabulary: vocab.clone() }, &self.ctx());
                    self.vlm_error("key_landmarks", &a.error);
                    Some(a.answer)
                }
                (Some(TaskKind::Tn), _, Some(t)) => {
                    let a =
                        self.vlm.ask_or_fallback(&DescriptionObjectsRequest { category: c.clone(), text: t.clone(), vocabulary: vocab.clone() }, &self.ctx());
                    self.vlm_error("description_objects", &a.error);
                    Some(a.answer)
                }
                _ => {
                    let a = self.vlm.ask_or_fallback(
                        &CooccurringObjectsRequest { category: c.clone(), max_objects: self.cfg.c_llm_max, vocabulary: vocab.clone() },
                        &self.ctx(),
                    );
                    self.vlm_error("cooccurring_objects", &a.error);
                    Some(a.answer)
                }
            };
            if let Some(a) = ans {
                self.c_llm = a.objects.into_iter().filter(|o| norm_name(o) != norm_name(&c)).take(self.cfg.c_llm_max.max(1)).collect();
            }
        }
        let mut c_cog: Vec<String> = self.cfg.c_base.clone();
        for x in self.c_llm.iter().chain(std::iter::once(&c)) {
            if !c_cog.iter().any(|y| norm_name(y) == norm_name(x)) {
                c_cog.push(x.clone());
            }
        }
        self.cogmap.reset(&c_cog);
        self.extra_vocabulary = if self.cfg.cmap { c_cog.clone() } else { Vec::new() };
        let step = self.step;
        self.emit(json!({"event": "memory_init", "step": step, "goal": self.goal, "c_llm": self.c_llm, "c_cog": c_cog,
            "switches": {"cmap": self.cfg.cmap, "gr": self.cfg.gr, "mgr": self.cfg.mgr, "bl": self.cfg.bl, "dc": self.cfg.dc},
            "tau_rev": self.cfg.tau_rev, "tau_ree": self.cfg.tau_ree, "tau_t": self.cfg.tau_t}));
    }

    fn scan_turns(&self) -> u32 {
        if self.cfg.scan_turns > 0 {
            self.cfg.scan_turns
        } else {
            (360.0 / self.cfg.base.turn_deg).round().max(1.0) as u32
        }
    }

    fn bl_change(&mut self, ch: Option<crate::memory::BlChange>) {
        if let Some(ch) = ch {
            let step = self.step;
            self.emit(json!({"event": "blacklist", "step": step, "node": ch.node, "from": ch.from, "to": ch.to, "reason": ch.reason}));
        }
    }

    fn memory_step(&mut self, obs: &Observation, base_action: Action, base_events: &[Value]) -> Action {
        let pose = obs.pose;
        let agent = Vec2::new(pose.position.x, pose.position.z);
        let mut action = self.double_check_base(obs, base_events, base_action);
        // Re-opened candidates rejected again: their node failed verification on arrival.
        let rejected: Vec<u32> = self
            .events
            .iter()
            .filter(|e| e["event"] == "candidate_rejected" && e["step"] == self.step)
            .filter_map(|e| e["candidate"].as_u64().map(|x| x as u32))
            .collect();
        for id in rejected {
            if let Some(node) = self.handed.remove(&id) {
                if self.cfg.bl {
                    let ch = self.blacklist.arrival_failed(node);
                    self.bl_change(ch);
                }
            }
        }
        if !self.cfg.cmap || !(self.cfg.gr || self.cfg.mgr) {
            return action;
        }
        // A matched goal has priority.
        let pursued = self.base.pursued_candidate(agent);
        if pursued.is_some() && action != Action::Stop {
            if self.temp.is_some() {
                let id = pursued.as_ref().map(|c| c.id);
                if let (Some(t), Some(id)) = (self.temp, id) {
                    if t.kind == TempKind::Revalidation {
                        self.handed.insert(id, t.node);
                    }
                }
                self.end_temp("handed_over", json!({"candidate": id}));
            }
            self.last_pursued = id_of(&pursued);
            return action;
        }
        if action == Action::Stop && self.base_stop_reason(base_events).is_some_and(|r| r != "exploration_done") {
            return action; // committed to a matched goal
        }
        let exhausted = action == Action::Stop;
        let mut why = None;
        if self.temp.is_some() {
            if let Some(a) = self.drive_temp(obs) {
                return a;
            }
            why = Some("temp_goal_ended");
        }
        if self.base.is_spinning() {
            return action;
        }
        if why.is_none() && exhausted {
            why = Some("exploration_exhausted");
        }
        if why.is_none() && self.step >= self.last_decision + self.cfg.decision_interval_steps {
            why = Some("interval");
        }
        if let Some(w) = why {
            if self.decision_point(w) != Strategy::Default {
                if let Some(a) = self.drive_temp(obs) {
                    if exhausted {
                        let step = self.step;
                        self.emit(json!({"event": "stop_overridden", "step": step, "reason": "memory_goal"}));
                    }
                    return a;
                }
            }
            if why == Some("temp_goal_ended") && !exhausted {
                // The base's action this step was computed before the temporary goal ended; it is still valid.
                action = self.base.redecide(&pose);
                let more = self.base.drain_events();
                self.events.extend(more);
            }
        }
        action
    }

    fn base_stop_reason<'a>(&self, base_events: &'a [Value]) -> Option<&'a str> {
        last_stop(base_events).and_then(|e| e["reason"].as_str())
    }
}

/// The base's last `stop` event of this step's events.
fn last_stop(base_events: &[Value]) -> Option<&Value> {
    base_events.iter().rev().find(|e| e["event"] == "stop")
}

fn id_of(c: &Option<crate::policy::CandidateInfo>) -> Option<u32> {
    c.as_ref().map(|c| c.id)
}

impl Mcnav {
    /// The cognitive map on the base's map image (videos): confirmed object nodes as green dots labelled with
    /// their category's first letter, unconfirmed objects as small pale-green dots, the temporary goal of a
    /// re-validation / re-exploration in the long-term goal's magenta.
    fn video_marks(&self) -> (Vec<crate::policy::MapMark>, Vec<api::MapLabel>) {
        use crate::policy::{map_colours as k, MapMark};
        let (mut marks, mut labels) = (Vec::new(), Vec::new());
        for n in self.cogmap.candidates() {
            let (colour, radius_cells) = if n.confirmed { (k::NODE, 2.5) } else { (k::NODE_CANDIDATE, 1.5) };
            marks.push(MapMark { xz: n.center, colour, radius_cells });
            if let (true, Some(xy)) = (n.confirmed, self.base.map_pixel(n.center)) {
                let text = n.category.chars().next().map(|c| c.to_ascii_uppercase().to_string()).unwrap_or_default();
                labels.push(api::MapLabel { xy, text, colour: k::NODE });
            }
        }
        if let Some(t) = &self.temp {
            marks.push(MapMark { xz: t.target, colour: k::LONG_TERM_GOAL, radius_cells: 2.5 });
        }
        (marks, labels)
    }
}

impl Agent for Mcnav {
    fn name(&self) -> &str {
        "mcnav"
    }
    fn oracle_needs(&self) -> OracleNeeds {
        OracleNeeds { perception: self.base.oracle_needs().perception, vlm: self.vlm_is_oracle && (self.cfg.cmap || self.cfg.dc) }
    }
    fn agent_reason(&self, events: &[Value]) -> Option<String> {
        crate::reason::agent_reason(events, false).map(str::to_string)
    }
    fn debug_views(&self) -> Option<&dyn DebugViews> {
        Some(self)
    }

    fn reset(&mut self, goal: &GoalSpec, goal_oracle: Option<&OracleView>) -> Result<(), AgentError> {
        self.goal_oracle = goal_oracle.filter(|_| self.vlm_is_oracle).map(|v| Arc::new(v.to_owned_image()));
        // An IIN/TN goal without a category: the VLM reads `c` from the goal image or description (G's category);
        // if it cannot, the base infers it (detector on the goal image, or the description's first category).
        let mut from_vlm = None;
        if goal.category.is_empty() && (self.cfg.cmap || self.cfg.dc) && (goal.image.is_some() || goal.text.is_some()) {
            let image = goal.image.clone().map(|img| VlmImage { rgb: Arc::new(img), oracle: self.goal_oracle.clone() });
            let req = TargetCategoryRequest { image, text: goal.text.clone(), categories: self.cfg.base.map.semantic_categories.clone() };
            let a = self.vlm.ask_or_fallback(&req, &CallContext::seeded(goal.seed));
            from_vlm = Some((a.answer.category, a.error));
        }
        let given = match from_vlm.as_ref().and_then(|(c, _)| c.clone()) {
            Some(c) => GoalSpec { category: c, ..goal.clone() },
            None => goal.clone(),
        };
        self.base.start_episode(&given, goal_oracle)?;
        self.frame_oracle = None;
        self.extra_vocabulary.clear();
        self.events.clear();
        if let Some((c, e)) = from_vlm {
            if let Some(c) = c {
                self.events.push(json!({"event": "goal_category", "category": c, "from": "vlm"}));
            }
            self.step = 0;
            self.vlm_error("target_category", &e);
        }
        self.events.extend(self.base.drain_events());
        self.task = goal.task;
        // The category the base was given or inferred (IIN/TN goals name none by default).
        self.goal_spec = GoalSpec { category: self.base.category().to_string(), ..goal.clone() };
        self.goal = Goal::category(&self.goal_spec.category);
        self.c_llm.clear();
        self.initialised = false;
        self.temp = None;
        self.last_decision = 0;
        self.rev_cache.clear();
        self.ree_cache.clear();
        self.reexplored.clear();
        self.cooldown.clear();
        self.handed.clear();
        self.dc_done.clear();
        self.dc_deferred.clear();
        self.dc_pending.clear();
        self.dc_look = None;
        self.dc_looked.clear();
        self.dc_waived = false;
        self.last_pursued = None;
        self.blacklist = Blacklist::new(self.cfg.bl_fail_limit, self.cfg.bl_lift_margin);
        self.cogmap.reset(&self.cfg.c_base);
        self.step = 0;
        self.memory_ms.clear();
        Ok(())
    }

    fn act(&mut self, obs: &Observation, oracle: Option<&OracleView>) -> Result<Action, AgentError> {
        self.step = obs.step;
        self.frame_oracle = oracle.filter(|_| self.vlm_is_oracle).map(|v| Arc::new(v.to_owned_image()));
        if !self.initialised {
            self.initialised = true;
            self.init_goal();
        }
        // The base's stages, with the detector asked for C_cog as well: its detections feed the cognitive map.
        self.base.observe(obs)?;
        let dets = if self.base.detects_at(obs.step) {
            let p = self.base.perceive(obs, oracle, &self.extra_vocabulary)?;
            self.base.add_detections(obs, &p)?;
            p.detections
        } else {
            Vec::new()
        };
        let base_action = self.base.decide_action(obs);
        let base_events = self.base.drain_events();
        self.events.extend(base_events.iter().cloned());
        let t0 = Instant::now();
        if self.cfg.cmap && !dets.is_empty() {
            let frame_oracle = self.frame_oracle.clone();
            let mut make = || VlmImage { rgb: Arc::new(obs.rgb_image()), oracle: frame_oracle.clone() };
            let rep = self.cogmap.update(&dets, obs.depth, obs.sensor, &obs.pose, obs.step, &mut make);
            for id in &rep.confirmed {
                let n = self.cogmap.node(*id).unwrap();
                let ev = json!({"event": "node_confirmed", "step": obs.step, "node": id, "category": n.category, "x": n.center.x, "z": n.center.y});
                self.events.push(ev);
            }
            if self.cfg.bl {
                for id in rep.new_top_view {
                    let q = self.cogmap.node(id).map_or(0.0, |n| n.top_quality());
                    let ch = self.blacklist.new_evidence(id, q);
                    self.bl_change(ch);
                }
            }
        }
        let action = self.memory_step(obs, base_action, &base_events);
        if action != base_action {
            self.base.yield_control(action);
        }
        self.memory_ms.push(t0.elapsed().as_secs_f64() * 1e3);
        Ok(action)
    }

    fn drain_events(&mut self) -> Vec<Value> {
        std::mem::take(&mut self.events)
    }

    fn drain_stage_seconds(&mut self) -> Vec<(&'static str, f64)> {
        let mut v = self.base.drain_stage_seconds();
        v.push(("vlm", self.vlm_timer.take_seconds()));
        v
    }
}

impl DebugViews for Mcnav {
    fn debug_map(&self) -> Option<api::RgbImage> {
        Some(self.base.map_image_marked(&self.video_marks().0))
    }

    /// The base's detections, map legend and map frame (its image is the base's, marked), plus the cognitive
    /// map's node labels; while a temporary goal
    /// (re-validation / re-exploration) overrides the base, it is the target and no detection box is.
    fn debug_overlay(&self) -> Option<api::DebugOverlay> {
        let mut o = self.base.overlay();
        o.map_labels = self.video_marks().1;
        o.map_legend.push((crate::policy::map_colours::NODE, "map node (letter: category)".into()));
        o.map_legend.push((crate::policy::map_colours::NODE_CANDIDATE, "unconfirmed object".into()));
        if let Some(t) = &self.temp {
            for b in &mut o.boxes {
                b.target = false;
            }
            let cat = self.cogmap.node(t.node).map(|n| n.category.as_str()).unwrap_or("?");
            let kind = match t.kind {
                TempKind::Revalidation => "re-validating",
                TempKind::Reexploration => "re-exploring around",
            };
            let phase = match t.phase {
                Phase::Going => "going",
                Phase::Scanning { .. } => "scanning",
            };
            o.text = Some(format!("{kind} node {} ({cat}) at ({:.1}, {:.1}) m: {phase}", t.node, t.target.x, t.target.y));
        }
        Some(o)
    }
}

#[cfg(test)]
mod tests;
