//! The double check (paper §4.5, "Double check mechanism"), on the base system's own goal decisions.
//!
//! - IIN: when the base confirms a candidate by keypoints, the VLM's double_check on the current view.
//! - TN: when the base starts pursuing a candidate (category match), the same VLM check.
//! - ON: map consistency when the base is about to stop at a candidate: a confirmed node of the goal category
//!   within `dc_region_m` of it. The map confirms a node only after `memory.min_observations` frames, and the
//!   base may stop after fewer (`goal.min_detections`), so when no node is there yet the check first **looks**
//!   at the candidate (`double_check_looking`): for up to `dc_look_steps` steps the agent faces it and turns
//!   away and back by one turn, each frame fusing into the map, and it answers as soon as a node is confirmed
//!   there or when the look ends. Only then does a failed check count as evidence against the candidate: the
//!   candidate is rejected and set aside (`double_check_deferred`), and re-opened once the map confirms a
//!   goal-category node in its region (`double_check_evidence`). When the base finds no frontier left
//!   (`exploration_done`) while candidates are still set aside, the check is waived for the rest of the episode
//!   (`double_check_waived`): they are re-opened and the base goes to the best of them, as it falls back to its
//!   best candidate for IIN; the evidence the base had for them is then the best there is. Before the look, a true object seen twice was
//!   rejected and the agent walked away from it (issue 20: the full agent's ObjectNav losses to its base with
//!   NanoDet). A candidate is looked at once; a candidate the base stops at again is answered from the map.
//!
//! A failed check rejects the candidate and the base decides again (`stop_overridden`).

use super::{last_stop, DcLook, Mcnav};
use crate::planning::{action_toward, yaw_of};
use crate::vlm::{norm_name, DoubleCheckRequest, VlmExt, VlmImage};
use api::{Action, Agent, Observation, TaskKind};
use glam::{Vec2, Vec3};
use serde_json::{json, Value};

impl Mcnav {
    /// VLM double check of `image` against G.
    pub(super) fn vlm_double_check(&mut self, image: VlmImage, anchor: Option<Vec3>, what: Value) -> bool {
        let req = DoubleCheckRequest { goal: self.goal.clone(), observation: image };
        let mut ctx = self.ctx();
        ctx.anchor = anchor;
        let a = self.vlm.ask_or_fallback(&req, &ctx);
        self.vlm_error("double_check", &a.error);
        let conf = a.answer.confidence.unwrap_or(0.0);
        let passed = a.answer.is_match && conf >= self.cfg.tau_t;
        let step = self.step;
        self.emit(
            json!({"event": "double_check", "step": step, "kind": "vlm", "target": what, "is_match": a.answer.is_match, "confidence": conf, "passed": passed}),
        );
        passed
    }

    /// The confirmed goal-category nodes of the cognitive map in the ON check's region around `p`.
    pub(super) fn goal_nodes_near(&self, p: Vec2) -> Vec<u32> {
        let h = Vec2::splat(self.cfg.dc_region_m);
        let c = norm_name(&self.goal.category);
        self.cogmap.in_region(p - h, p + h).filter(|n| norm_name(&n.category) == c).map(|n| n.id).collect()
    }

    /// ON map consistency: a confirmed goal-category node in the region around `p` (the `double_check` event).
    pub(super) fn map_consistent(&mut self, candidate: u32, p: Vec2, looked_steps: u32) -> bool {
        let nodes = self.goal_nodes_near(p);
        let passed = !nodes.is_empty();
        let step = self.step;
        // What the map holds there (for diagnosis): every object, confirmed or not, with its goal-vote share.
        let h = Vec2::splat(self.cfg.dc_region_m);
        let region: Vec<Value> = self
            .cogmap
            .candidates_in_region(p - h, p + h)
            .map(|o| json!({"id": o.id, "category": o.category, "confirmed": o.confirmed, "observations": o.observations, "goal_share": o.vote_share(&self.goal.category)}))
            .collect();
        self.emit(
            json!({"event": "double_check", "step": step, "kind": "map_consistency", "target": {"candidate": candidate, "x": p.x, "z": p.y}, "nodes": nodes,
            "region": region, "passed": passed, "looked_steps": looked_steps}),
        );
        passed
    }

    /// One step of the ON check's look at a candidate: turn to face it, and once facing it turn away by one
    /// turn (the next step faces it again), so it stays in view while the cognitive map fuses new frames.
    pub(super) fn look_at(&self, pose: &api::AgentPose, p: Vec2) -> Action {
        let to = p - Vec2::new(pose.position.x, pose.position.z);
        match action_toward(pose.yaw_rad, yaw_of(to.x, to.y), self.cfg.base.turn_deg) {
            Action::MoveForward => Action::TurnLeft,
            a => a,
        }
    }

    /// ON: the base is about to stop at candidate `id`. Returns the action to take instead while the check
    /// is still looking, or `None` once it has answered (`true`: passed).
    pub(super) fn on_stop_check(&mut self, pose: &api::AgentPose, id: u32, centroid: Vec2) -> Result<bool, Action> {
        if self.dc_waived {
            let step = self.step;
            self.emit(json!({"event": "double_check", "step": step, "kind": "map_consistency", "target": {"candidate": id}, "passed": true, "waived": true}));
            return Ok(true);
        }
        let looking = self.dc_look.filter(|l| l.candidate == id);
        if looking.is_none() && !self.goal_nodes_near(centroid).is_empty() {
            return Ok(self.map_consistent(id, centroid, 0));
        }
        let step = self.step;
        match looking {
            None if self.cfg.dc_look_steps > 0 && self.dc_looked.insert(id) => {
                // No confirmed node there yet: the map confirms a node only after `memory.min_observations`
                // frames, and the base may stop after fewer. Look at the candidate first.
                self.dc_look = Some(DcLook { candidate: id, started: step });
                self.emit(json!({"event": "double_check_looking", "step": step, "candidate": id, "max_steps": self.cfg.dc_look_steps}));
                self.emit(json!({"event": "stop_overridden", "step": step, "reason": "double_check_looking"}));
                Err(self.look_at(pose, centroid))
            }
            Some(l) => {
                let looked = step - l.started;
                if !self.goal_nodes_near(centroid).is_empty() || looked >= self.cfg.dc_look_steps {
                    self.dc_look = None;
                    return Ok(self.map_consistent(id, centroid, looked));
                }
                self.emit(json!({"event": "stop_overridden", "step": step, "reason": "double_check_looking"}));
                Err(self.look_at(pose, centroid))
            }
            None => Ok(self.map_consistent(id, centroid, 0)),
        }
    }

    /// The double checks on the base's own goal decisions; returns the (possibly re-decided) action.
    pub(super) fn double_check_base(&mut self, obs: &Observation, base_events: &[Value], mut action: Action) -> Action {
        if !self.cfg.dc {
            return action;
        }
        let pose = obs.pose;
        let agent = Vec2::new(pose.position.x, pose.position.z);
        let task = self.task;
        let mut rejected = false;
        match task {
            Some(TaskKind::Iin) => {
                for e in base_events.iter().filter(|e| e["event"] == "candidate_confirmed" && e.get("reason").is_none()) {
                    let Some(id) = e["candidate"].as_u64().map(|x| x as u32) else { continue };
                    if !self.dc_done.insert(id) {
                        continue;
                    }
                    let centroid = self.base.candidate_infos().iter().find(|c| c.id == id).map(|c| c.centroid);
                    let anchor = centroid.map(|c| Vec3::new(c.x, 0.5, c.y));
                    if !self.vlm_double_check(self.obs_image(obs), anchor, json!({"candidate": id})) {
                        self.base.reject_candidate(id, "double_check_failed", json!({"tau_t": self.cfg.tau_t}));
                        rejected = true;
                    }
                }
            }
            Some(TaskKind::Tn) => {
                if let Some(c) = self.base.pursued_candidate(agent) {
                    if c.status != "rejected" && self.dc_done.insert(c.id) {
                        let anchor = Some(Vec3::new(c.centroid.x, 0.5, c.centroid.y));
                        if !self.vlm_double_check(self.obs_image(obs), anchor, json!({"candidate": c.id})) {
                            self.base.reject_candidate(c.id, "double_check_failed", json!({"tau_t": self.cfg.tau_t}));
                            rejected = true;
                        }
                    }
                }
            }
            _ => {
                // Set-aside candidates whose region now holds a confirmed goal-category node: the check would
                // pass, so they are pursued again.
                if self.cfg.cmap && !self.dc_pending.is_empty() {
                    let pending = std::mem::take(&mut self.dc_pending);
                    for (id, p) in pending {
                        let nodes = self.goal_nodes_near(p);
                        if nodes.is_empty() {
                            self.dc_pending.push((id, p));
                        } else {
                            let step = self.step;
                            self.emit(json!({"event": "double_check_evidence", "step": step, "candidate": id, "nodes": nodes}));
                            self.base.reopen_candidates_near(p, 0.05);
                        }
                    }
                }
                // Exploration is over and candidates the check set aside are still waiting: the check is waived
                // for them (the base's evidence is the best left), once an episode.
                let stop = (self.cfg.cmap && action == Action::Stop).then(|| last_stop(base_events)).flatten();
                let exhausted = stop.is_some_and(|e| e["reason"] == "exploration_done");
                if exhausted && !self.dc_waived && !self.dc_pending.is_empty() {
                    self.dc_waived = true;
                    let pending = std::mem::take(&mut self.dc_pending);
                    let mut reopened = Vec::new();
                    for (_, p) in &pending {
                        reopened.extend(self.base.reopen_candidates_near(*p, 0.05));
                    }
                    let step = self.step;
                    self.emit(json!({"event": "double_check_waived", "step": step, "kind": "map_consistency", "candidates": reopened, "why": "exploration_exhausted"}));
                    self.emit(json!({"event": "stop_overridden", "step": step, "reason": "double_check_waived"}));
                    let action = self.base.redecide(&pose);
                    let more = self.base.drain_events();
                    self.events.extend(more);
                    return action;
                }
                let stop_at = stop
                    .filter(|e| e["reason"] == "goal_reached" || e["reason"] == "best_candidate_after_exploration")
                    .and_then(|e| e["detail"]["candidate"].as_u64())
                    .map(|x| x as u32);
                if stop_at.is_none_or(|id| self.dc_look.is_some_and(|l| l.candidate != id)) {
                    // The base no longer stops at the candidate being looked at: the look ends unanswered.
                    self.dc_look = None;
                }
                if let Some(id) = stop_at {
                    let centroid = self.base.candidate_infos().iter().find(|c| c.id == id).map(|c| c.centroid).unwrap_or(agent);
                    match self.on_stop_check(&pose, id, centroid) {
                        Err(look) => return look,
                        Ok(true) => {}
                        Ok(false) => {
                            // Still no confirmed goal node there: the candidate is set aside, and re-opened if
                            // the map later confirms a goal-category node in its region.
                            if self.dc_deferred.insert(id) {
                                let step = self.step;
                                self.emit(json!({"event": "double_check_deferred", "step": step, "kind": "map_consistency", "candidate": id}));
                                self.dc_pending.push((id, centroid));
                            }
                            self.base.reject_candidate(id, "double_check_failed", json!({"kind": "map_consistency"}));
                            rejected = true;
                        }
                    }
                }
            }
        }
        if rejected {
            let step = self.step;
            if action == Action::Stop {
                self.emit(json!({"event": "stop_overridden", "step": step, "reason": "double_check_failed"}));
            }
            action = self.base.redecide(&pose);
            let more = self.base.drain_events();
            self.events.extend(more);
        }
        action
    }
}
