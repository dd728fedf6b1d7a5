//! Algorithm 1's memory-aware strategies: scoring the cognitive map's nodes for goal re-validation (ℓ_rev) and
//! missed-goal re-exploration (ℓ_ree), the decision point that chooses among them and the base's frontier, and
//! the temporary goal a chosen strategy drives (go to the node, 360° scan, rematch). The rules are in the
//! parent module's docs.

use super::{Mcnav, Phase, RevScore, TempGoal, TempKind};
use crate::memory::{s_spa, select, Scored, SelectParams, Strategy};
use crate::vlm::{norm_name, ReexplorationRequest, RevalidationRequest, VlmExt};
use api::{Action, Observation, TaskKind};
use glam::Vec2;
use serde_json::{json, Value};
use std::collections::BTreeSet;

impl Mcnav {
    pub(super) fn goal_nodes(&self) -> Vec<u32> {
        let step = self.step;
        self.cogmap
            .by_category(&self.goal.category)
            .map(|n| n.id)
            .filter(|id| !(self.cfg.bl && self.blacklist.blocked(*id)))
            .filter(|id| self.cooldown.get(id).is_none_or(|&t| step >= t))
            .filter(|id| !self.cogmap.node(*id).is_some_and(|n| n.views.is_empty()))
            .collect()
    }

    pub(super) fn related_nodes(&self) -> Vec<u32> {
        let llm: BTreeSet<String> = self.c_llm.iter().map(|c| norm_name(c)).collect();
        let goal = norm_name(&self.goal.category);
        let step = self.step;
        self.cogmap
            .nodes()
            .filter(|n| llm.contains(&norm_name(&n.category)) && norm_name(&n.category) != goal && !n.views.is_empty())
            .map(|n| n.id)
            .filter(|id| !self.reexplored.contains(id))
            .filter(|id| !(self.cfg.bl && self.blacklist.blocked(*id)))
            .filter(|id| self.cooldown.get(id).is_none_or(|&t| step >= t))
            .collect()
    }

    /// ℓ_rev for every candidate goal node (VLM asked again only when a node's top view changed).
    pub(super) fn score_revalidation(&mut self, detail: &mut Vec<Value>) -> Vec<Scored> {
        let mut out = Vec::new();
        for id in self.goal_nodes() {
            let node = self.cogmap.node(id).unwrap();
            let (version, top_q, anchor, view) = (node.top_view_version, node.top_quality(), node.anchor(), node.views[0].image.clone());
            let spa = s_spa(&self.cogmap.neighbour_categories(id, self.cfg.spatial_radius_m), &self.c_llm);
            let fresh = self.rev_cache.get(&id).is_none_or(|c| c.version != version);
            if fresh {
                let req = RevalidationRequest { goal: self.goal.clone(), views: vec![view] };
                let mut ctx = self.ctx();
                ctx.anchor = Some(anchor);
                let a = self.vlm.ask_or_fallback(&req, &ctx);
                self.vlm_error("revalidation", &a.error);
                self.rev_cache.insert(id, RevScore { version, s_int: a.answer.s_int, s_ext: a.answer.s_ext });
            }
            let r = self.rev_cache[&id];
            let l = crate::memory::l_rev(r.s_int, r.s_ext, spa);
            if fresh && self.cfg.bl {
                let ch = self.blacklist.record_revalidation(id, l > self.cfg.tau_rev, top_q);
                self.bl_change(ch);
            }
            detail.push(json!({"node": id, "s_spa": spa, "s_int": r.s_int, "s_ext": r.s_ext, "l_rev": l, "fresh": fresh}));
            if !(self.cfg.bl && self.blacklist.blocked(id)) {
                out.push(Scored { node: id, score: l });
            }
        }
        out
    }

    pub(super) fn score_reexploration(&mut self, detail: &mut Vec<Value>) -> Vec<Scored> {
        let mut out = Vec::new();
        for id in self.related_nodes() {
            let node = self.cogmap.node(id).unwrap();
            let version = node.views_version;
            let fresh = self.ree_cache.get(&id).is_none_or(|c| c.0 != version);
            if fresh {
                let req = ReexplorationRequest {
                    goal: self.goal.clone(),
                    anchor_category: node.category.clone(),
                    views: node.views.iter().map(|v| v.image.clone()).collect(),
                };
                let mut ctx = self.ctx();
                ctx.anchor = Some(node.anchor());
                let a = self.vlm.ask_or_fallback(&req, &ctx);
                self.vlm_error("reexploration", &a.error);
                self.ree_cache.insert(id, (version, a.answer.likelihood));
            }
            let l = self.ree_cache[&id].1;
            detail.push(json!({"node": id, "category": self.cogmap.node(id).unwrap().category, "l_ree": l, "fresh": fresh}));
            out.push(Scored { node: id, score: l });
        }
        out
    }

    /// A decision point: Algorithm 1's strategy choice. Starts a temporary goal when one is chosen.
    pub(super) fn decision_point(&mut self, why: &str) -> Strategy {
        self.last_decision = self.step;
        // Missed-goal re-exploration takes turns with the frontiers: when a temporary goal has just ended, only
        // goal re-validation may start another at once; re-exploration is considered again at the next interval
        // decision (after `decision_interval_steps` of default exploration), or at once when no frontier is left.
        let mgr = self.cfg.mgr && why != "temp_goal_ended";
        let params = SelectParams { gr: self.cfg.gr, mgr, tau_rev: self.cfg.tau_rev, tau_ree: self.cfg.tau_ree };
        let mut rev_detail = Vec::new();
        let mut ree_detail = Vec::new();
        let me = std::cell::RefCell::new(&mut *self);
        let (strategy, _, _) = select(params, || me.borrow_mut().score_revalidation(&mut rev_detail), || me.borrow_mut().score_reexploration(&mut ree_detail));
        let step = self.step;
        if !(rev_detail.is_empty() && ree_detail.is_empty() && strategy == Strategy::Default) {
            self.emit(json!({"event": "decision", "step": step, "why": why, "strategy": strategy.name(), "choice": strategy, "revalidation": rev_detail, "reexploration": ree_detail}));
        }
        if let Some(node) = strategy.node() {
            let target = self.cogmap.node(node).map(|n| n.center).unwrap_or_default();
            let (kind, score) = match strategy {
                Strategy::Revalidation { l_rev, .. } => (TempKind::Revalidation, l_rev),
                Strategy::Reexploration { l_ree, .. } => (TempKind::Reexploration, l_ree),
                Strategy::Default => unreachable!(),
            };
            self.temp = Some(TempGoal { kind, node, target, score, started: step, phase: Phase::Going });
            self.emit(
                json!({"event": "temp_goal", "step": step, "phase": "started", "kind": kind, "node": node, "x": target.x, "z": target.y, "score": score}),
            );
        }
        strategy
    }

    pub(super) fn end_temp(&mut self, phase: &str, extra: Value) {
        if let Some(t) = self.temp.take() {
            let step = self.step;
            self.emit(json!({"event": "temp_goal", "step": step, "phase": phase, "kind": t.kind, "node": t.node, "detail": extra}));
        }
    }

    /// Rematch at the end of a re-validation scan.
    pub(super) fn rematch(&mut self, obs: &Observation, t: TempGoal) -> bool {
        let center = self.cogmap.node(t.node).map(|n| n.center).unwrap_or(t.target);
        let reopened = self.base.reopen_candidates_near(center, self.cfg.rematch_radius_m);
        let near: Vec<(u32, f32)> = self
            .base
            .candidate_infos()
            .iter()
            .filter(|c| c.status != "rejected" && (c.centroid - center).length() <= self.cfg.rematch_radius_m)
            .map(|c| (c.id, (c.centroid - center).length()))
            .collect();
        for &(id, _) in &near {
            self.handed.insert(id, t.node);
        }
        let mut confirmed = false;
        if self.cfg.dc && matches!(self.task, Some(TaskKind::Iin) | Some(TaskKind::Tn)) {
            if let Some(&(id, _)) = near.iter().min_by(|a, b| a.1.total_cmp(&b.1)) {
                let view = self.cogmap.node(t.node).and_then(|n| {
                    n.views
                        .iter()
                        .find(|v| match t.phase {
                            Phase::Scanning { since, .. } => v.step >= since,
                            Phase::Going => true,
                        })
                        .map(|v| v.image.clone())
                });
                let img = view.unwrap_or_else(|| self.obs_image(obs));
                self.dc_done.insert(id);
                if self.vlm_double_check(img, self.cogmap.node(t.node).map(|n| n.anchor()), json!({"node": t.node, "candidate": id})) {
                    self.base.confirm_candidate(id, "revalidation_double_check");
                    confirmed = true;
                } else {
                    self.base.reject_candidate(id, "double_check_failed", json!({"node": t.node}));
                }
            }
        }
        let agent = Vec2::new(obs.pose.position.x, obs.pose.position.z);
        let pursued = self.base.pursued_candidate(agent).filter(|c| (c.centroid - center).length() <= self.cfg.rematch_radius_m);
        let ok = confirmed || pursued.is_some();
        let step = self.step;
        self.emit(json!({"event": "rematch", "step": step, "node": t.node, "reopened": reopened, "candidates": near.iter().map(|c| c.0).collect::<Vec<_>>(), "matched": ok}));
        ok
    }

    /// Drive the active temporary goal; None when it ended this step (or there is none).
    pub(super) fn drive_temp(&mut self, obs: &Observation) -> Option<Action> {
        let mut t = self.temp?;
        let pose = obs.pose;
        match t.phase {
            Phase::Going => {
                if self.step >= t.started + self.cfg.temp_goal_timeout_steps {
                    self.cooldown.insert(t.node, self.step + self.cfg.cooldown_steps);
                    self.end_temp("abandoned", json!({"reason": "timeout"}));
                    return None;
                }
                let plan = self.base.plan_to_point(&pose, t.target, self.cfg.arrive_radius_m);
                match plan.action {
                    Some(a) => Some(a),
                    None if plan.distance_m.is_finite() => {
                        t.phase = Phase::Scanning { left: self.scan_turns(), since: self.step };
                        self.temp = Some(t);
                        let step = self.step;
                        self.emit(json!({"event": "temp_goal", "step": step, "phase": "arrived", "kind": t.kind, "node": t.node}));
                        self.drive_temp(obs)
                    }
                    None => {
                        self.cooldown.insert(t.node, self.step + self.cfg.cooldown_steps);
                        self.end_temp("abandoned", json!({"reason": "unreachable"}));
                        None
                    }
                }
            }
            Phase::Scanning { left, since } => {
                if left > 0 {
                    t.phase = Phase::Scanning { left: left - 1, since };
                    self.temp = Some(t);
                    return Some(Action::TurnLeft);
                }
                match t.kind {
                    TempKind::Reexploration => {
                        // The scan covered the vicinity (N_j's radius) of every related node around where it was
                        // made: scanning there again for another of them would look at the same place.
                        let here = Vec2::new(pose.position.x, pose.position.z);
                        let r = self.cfg.spatial_radius_m;
                        let covered: Vec<u32> = self
                            .related_nodes()
                            .into_iter()
                            .filter(|&id| id != t.node && self.cogmap.node(id).is_some_and(|n| (n.center - here).length() <= r))
                            .collect();
                        self.reexplored.insert(t.node);
                        self.reexplored.extend(covered.iter().copied());
                        self.end_temp("done", json!({"covered": covered}));
                    }
                    TempKind::Revalidation => {
                        let ok = self.rematch(obs, t);
                        if !ok && self.cfg.bl {
                            let ch = self.blacklist.arrival_failed(t.node);
                            self.bl_change(ch);
                        }
                        if !ok && !self.cfg.bl {
                            // Without the blacklist nothing stops the same node from being chosen again.
                            self.rev_cache.remove(&t.node);
                        }
                        self.end_temp("done", json!({"matched": ok}));
                    }
                }
                None
            }
        }
    }
}
