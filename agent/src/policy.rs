//! [`McnavBase`]: the paper's base navigation system (§IV-B; ablation row a) as a [`api::Agent`].
//!
//! Per step: collision bookkeeping → depth integration into the semantic occupancy map → incremental
//! frontier update → detection (every `detect_every` steps) with the masks projected into the semantic
//! channels → decision → fast-marching plan → one discrete action.
//!
//! Decision, in order:
//! 1. the initial look-around (`initial_spin_steps` left turns);
//! 2. a goal candidate — detections of the goal category merged per object — overrides exploration once it is
//!    eligible: ON/TN by category (≥ `min_detections` frames, and the goal label is at least as frequent as
//!    other labels detected at that spot); IIN by category and
//!    then keypoint verification against the goal image (`accept_inliers` anywhere; within
//!    `verify_distance_m`, `reject_inliers` accepts at the stop distance and 3 close views below it reject).
//!    The agent plans to the cells within the stop distance of the candidate's mapped cells and stops there.
//!    The stop distance follows the task's success rule from the harness (`GoalSpec::success`: the success
//!    distance, plus the view-point radius when success is measured to view points) less `stop_margin_m`, and
//!    is never below half of it; with no rule given, `success_distance_m` stands in for it;
//! 3. stuck recovery (after `stuck_collisions` failed forward moves: a random earlier position ≥ 0.8 m away as
//!    a temporary goal, as UniGoal does);
//! 4. exploration: the long-term goal is the nearest frontier cluster by FMM path length (skipping those nearer
//!    than `min_goal_distance_m` when a farther one exists), re-chosen every `replan_interval_steps`, when
//!    reached, when its frontier vanished, or when unreachable; goals reached without clearing their frontier,
//!    unreachable, or without progress (counting only steps the base steered) are blacklisted. No frontier left →
//!    go to the best remaining candidate, else stop.
//!
//! **When exploration ends.** Exploration is exhausted when no frontier cluster is left that is not blacklisted,
//! and no frontier is left without a path (given up as `unreachable` or `no_step`, or with no path now): those may
//! be walled off by the agent's own collision marks, so the marks are cleared and they are retried first (`exploration_reopened`, at
//! most [`REOPENINGS`] times an episode). A frontier with a path but no step from the agent's cell gets a recovery
//! (`no_step`) before it is given up; one is `reached` only when the agent stands in its goal disk.
//! Only steps the base steered count against a frontier (`yield_control`): while the full agent's strategies
//! drive, the base's frontier keeps its no-progress clock.
//!
//! Events (drained by the harness into the episode record): `reset`, `goal_seen`, `goal_detection`,
//! `candidate_confirmed`, `candidate_rejected`, `long_term_goal`, `frontier_blacklisted`,
//! `stuck_recovery`, `no_step`, `exploration_reopened`, `goal_category`,
//! `stop` (with its `reason`: `goal_reached`, `goal_close_unreachable`, `best_candidate_after_exploration`,
//! `exploration_done`).

use crate::config::AgentConfig;
use crate::config::MatcherKind;
use crate::mapping::frontier::Frontiers;
use crate::mapping::SemanticMap;
use crate::perception::matcher::{build_matcher, MatchFeatures, Matcher};
use crate::perception::{build_detector, Detection, Detector};
use crate::planning::{action_toward, wrap_angle, yaw_of, Planner};
use api::Action;
use api::{Agent, AgentError, AgentPose, DebugViews, GoalSpec, Observation, OracleNeeds, OracleView, TaskKind};
use api::{DebugOverlay, MapFrame, OverlayBox};
use glam::Vec2;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::{json, Value};
use std::time::Instant;

/// Per-step wall time of the agent's stages (milliseconds).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StepTiming {
    pub map_ms: f64,
    pub frontier_ms: f64,
    pub detect_ms: f64,
    pub match_ms: f64,
    pub plan_ms: f64,
}

impl StepTiming {
    /// Map update + frontier update + plan (the navigation core, without perception).
    pub fn core_ms(&self) -> f64 {
        self.map_ms + self.frontier_ms + self.plan_ms
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Status {
    Pending,
    Confirmed,
    Rejected,
}

#[derive(Clone, Debug)]
struct Candidate {
    id: u32,
    cells: Vec<u32>,
    centroid: Vec2,
    detections: u32,
    best_score: f32,
    best_inliers: usize,
    close_views: u32,
    status: Status,
    unreachable_steps: u32,
    facing_attempts: u32,
    seen_step: Option<u32>,
    /// Where (and facing where) the matcher scored it from within the verify distance.
    matched_views: Vec<(Vec2, f32)>,
    /// Revisited after exploration ended with every candidate rejected (IIN); not rejected by keypoints again.
    revisit: bool,
    /// Detections of other categories at this candidate (label votes against it).
    other_detections: u32,
}

#[derive(Clone, Copy, Debug)]
struct LongTermGoal {
    cell: u32,
    /// When it was last (re)chosen: replanning counts from here.
    chosen_step: u32,
    /// Since when this cell has been the goal with the base steering: the no-progress watchdog counts from here.
    since_step: u32,
    /// Recoveries started because a path to it existed but no step from the agent's cell improved on it.
    no_step_recoveries: u8,
}

/// A frontier the planner has a path to but no step toward (the straight-line check of every ring cell fails, as
/// in a tight doorway seen at an angle) is not the frontier's fault: the agent backs off along its trajectory and
/// tries again, and only after this many such recoveries for one frontier is it blacklisted (`no_step`).
const NO_STEP_RECOVERIES: u8 = 2;

/// Exploration is not over while frontier clusters remain that no path leads to (given up for it, or unreachable
/// now) and no candidate is left to go to instead: the paths may be blocked by the agent's own collision marks (a bump in a doorway marks cells in front of it for
/// good). Then, up to this many times an episode, the marks are cleared and those frontiers retried
/// (`exploration_reopened`) before the episode can end with `exploration_done`.
const REOPENINGS: u8 = 2;

#[derive(Clone, Copy, Debug)]
struct Recovery {
    cell: u32,
    until_step: u32,
}

pub struct McnavBase {
    cfg: AgentConfig,
    map: SemanticMap,
    frontiers: Frontiers,
    planner: Planner,
    detector: Box<dyn Detector>,
    task: Option<TaskKind>,
    category: String,
    goal_features: Option<MatchFeatures>,
    /// The IIN instance matcher, loaded on the first IIN episode (LightGlue's models take a second).
    matcher: Option<Box<dyn Matcher>>,
    /// Seconds in the detector and the matcher since the last [`Agent::drain_stage_seconds`].
    perception_s: f64,
    candidates: Vec<Candidate>,
    ltg: Option<LongTermGoal>,
    /// Blacklisted frontier targets, and whether the cause may be the agent's own collision marks (`unreachable`,
    /// `no_step`: retried when exploration is reopened) rather than the frontier (`reached…`, no progress).
    blacklist: Vec<(Vec2, bool)>,
    /// How often exploration was reopened this episode (see [`REOPENINGS`]).
    reopened: u8,
    recovery: Option<Recovery>,
    events: Vec<Value>,
    last_pose: Option<AgentPose>,
    last_action: Option<Action>,
    consecutive_collisions: u32,
    collisions: u32,
    trajectory: Vec<Vec2>,
    spin_left: u32,
    step: u32,
    goal_seen: bool,
    rng: ChaCha8Rng,
    timings: Vec<StepTiming>,
    /// This step's detections, for the video overlay: (box, category, score, goal candidate index).
    frame_dets: Vec<([u32; 4], String, f32, Option<usize>)>,
    /// The candidate the last decision pursued (None: exploring, recovering or looking around).
    pursued: Option<usize>,
    /// How far from the goal object a stop still succeeds this episode: the task's rule when the harness gives it
    /// ([`api::SuccessSpec::object_reach_m`]), else `goal.success_distance_m`.
    success_reach_m: f32,
    /// The name its events and results carry (`mcnav-base`, or `mcnav` inside the full agent).
    name: &'static str,
}

fn fnv1a(bytes: impl IntoIterator<Item = u8>, mut h: u64) -> u64 {
    for b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x100_0000_01b3);
    }
    h
}

impl McnavBase {
    /// Build from a validated config; loads the detector (NanoDet: the ONNX model).
    pub fn new(cfg: AgentConfig) -> Result<McnavBase, AgentError> {
        cfg.validate().map_err(AgentError)?;
        let detector = build_detector(&cfg.perception)?;
        Ok(McnavBase::with_detector(cfg, detector))
    }

    /// Build with a given detector (tests, custom backends).
    pub fn with_detector(cfg: AgentConfig, detector: Box<dyn Detector>) -> McnavBase {
        let map = SemanticMap::new(&cfg.map);
        let frontiers = Frontiers::new(cfg.map.size_cells);
        let planner = Planner::new(cfg.map.size_cells, cfg.map.resolution_m, &cfg.planner);
        McnavBase {
            map,
            frontiers,
            planner,
            detector,
            task: None,
            category: String::new(),
            goal_features: None,
            matcher: None,
            perception_s: 0.0,
            candidates: Vec::new(),
            ltg: None,
            blacklist: Vec::new(),
            reopened: 0,
            recovery: None,
            events: Vec::new(),
            last_pose: None,
            last_action: None,
            consecutive_collisions: 0,
            collisions: 0,
            trajectory: Vec::new(),
            spin_left: cfg.initial_spin_steps,
            step: 0,
            goal_seen: false,
            rng: ChaCha8Rng::seed_from_u64(cfg.seed),
            timings: Vec::new(),
            frame_dets: Vec::new(),
            pursued: None,
            success_reach_m: cfg.goal.success_distance_m,
            name: "mcnav-base",
            cfg,
        }
    }

    pub fn config(&self) -> &AgentConfig {
        &self.cfg
    }
    /// The name its reset event carries (the full agent sets `mcnav`).
    pub fn set_name(&mut self, name: &'static str) {
        self.name = name;
    }
    pub fn map(&self) -> &SemanticMap {
        &self.map
    }
    pub fn frontiers(&self) -> &Frontiers {
        &self.frontiers
    }
    pub fn planner(&self) -> &Planner {
        &self.planner
    }
    /// Per-step timings of the current episode.
    pub fn timings(&self) -> &[StepTiming] {
        &self.timings
    }

    fn res(&self) -> f32 {
        self.map.resolution_m
    }

    fn emit(&mut self, v: Value) {
        self.events.push(v);
    }

    fn cell_xz(&self, cell: u32) -> Vec2 {
        let s = self.map.size as i32;
        self.map.cell_center(cell as i32 / s, cell as i32 % s)
    }

    fn cell_of_xz(&self, p: Vec2) -> Option<u32> {
        let (r, c) = self.map.cell_of(p.x, p.y);
        self.map.in_bounds(r, c).then(|| self.map.index(r, c) as u32)
    }

    fn nearest_cell_distance(&self, cand: &Candidate, p: Vec2) -> f32 {
        cand.cells.iter().map(|&c| (self.cell_xz(c) - p).length()).fold(f32::INFINITY, f32::min)
    }

    fn blacklisted(&self, p: Vec2) -> bool {
        let r = self.cfg.frontier.blacklist_radius_m;
        self.blacklist.iter().any(|(b, _)| (*b - p).length() <= r)
    }

    /// Merge one goal-category detection into the candidates; returns the candidate index (None: too few
    /// points, out of range, or on a rejected candidate).
    fn add_goal_detection(&mut self, det: &Detection, pts: &[Vec2], pose: &AgentPose, inliers: Option<usize>) -> Option<usize> {
        if pts.len() < 3 {
            return None;
        }
        let agent = Vec2::new(pose.position.x, pose.position.z);
        let centroid = pts.iter().copied().sum::<Vec2>() / pts.len() as f32;
        let near = pts.iter().map(|p| (*p - agent).length()).fold(f32::INFINITY, f32::min);
        if near > self.cfg.goal.max_candidate_distance_m {
            return None;
        }
        let md = self.cfg.goal.merge_distance_m;
        let hit = self.candidates.iter().position(|c| (c.centroid - centroid).length() <= md);
        if let Some(k) = hit {
            if self.candidates[k].status == Status::Rejected {
                return None;
            }
        }
        let mut cells: Vec<u32> = pts.iter().filter_map(|p| self.cell_of_xz(*p)).collect();
        let k = match hit {
            Some(k) => {
                let c = &mut self.candidates[k];
                let n = c.detections as f32;
                c.centroid = (c.centroid * n + centroid) / (n + 1.0);
                c.cells.append(&mut cells);
                c.cells.sort_unstable();
                c.cells.dedup();
                c.cells.truncate(4000);
                c.detections += 1;
                c.best_score = c.best_score.max(det.score);
                k
            }
            None => {
                cells.sort_unstable();
                cells.dedup();
                let id = self.candidates.len() as u32;
                self.candidates.push(Candidate {
                    id,
                    cells,
                    centroid,
                    detections: 1,
                    best_score: det.score,
                    best_inliers: 0,
                    close_views: 0,
                    matched_views: Vec::new(),
                    status: Status::Pending,
                    unreachable_steps: 0,
                    facing_attempts: 0,
                    seen_step: None,
                    revisit: false,
                    other_detections: 0,
                });
                self.candidates.len() - 1
            }
        };
        let step = self.step;
        let c = &mut self.candidates[k];
        c.seen_step = Some(step);
        let th = self.cfg.goal.matcher.thresholds();
        if let Some(inl) = inliers {
            c.best_inliers = c.best_inliers.max(inl);
            if near <= th.verify_distance_m {
                c.close_views += 1;
                if c.matched_views.len() < 16 {
                    c.matched_views.push((agent, pose.yaw_rad));
                }
            }
        }
        let cid = c.id;
        if !self.goal_seen {
            self.goal_seen = true;
            self.emit(json!({"event": "goal_seen", "step": step, "candidate": cid, "distance_m": near, "score": det.score}));
        }
        self.emit(json!({
            "event": "goal_detection", "step": step, "candidate": cid, "score": det.score, "distance_m": near,
            "inliers": inliers,
        }));
        // IIN verification.
        if self.task == Some(TaskKind::Iin) {
            let (accept, reject) = (th.accept_inliers, th.reject_inliers);
            let (status, inl, close) = (self.candidates[k].status, self.candidates[k].best_inliers, self.candidates[k].close_views);
            if status == Status::Pending && inl >= accept {
                self.candidates[k].status = Status::Confirmed;
                self.emit(json!({"event": "candidate_confirmed", "step": step, "candidate": cid, "inliers": inl}));
            } else if status == Status::Pending && close >= th.reject_after_views && inl < reject && !self.candidates[k].revisit {
                self.reject(k, "keypoints_below_threshold", json!(inl));
            }
        }
        Some(k)
    }

    fn reject(&mut self, k: usize, reason: &str, detail: Value) {
        self.candidates[k].status = Status::Rejected;
        let id = self.candidates[k].id;
        self.emit(json!({"event": "candidate_rejected", "step": self.step, "candidate": id, "reason": reason, "detail": detail}));
    }

    fn eligible(&self, c: &Candidate) -> bool {
        match c.status {
            Status::Rejected => false,
            Status::Confirmed => true,
            Status::Pending => match self.task {
                Some(TaskKind::Iin) => true, // go and verify
                // Enough frames, and the goal label is the majority label of that object.
                _ => c.detections >= self.cfg.goal.min_detections && c.detections >= c.other_detections,
            },
        }
    }

    fn select_candidate(&self, agent: Vec2) -> Option<usize> {
        let mut best: Option<(u8, f32, usize)> = None;
        for (k, c) in self.candidates.iter().enumerate() {
            if !self.eligible(c) {
                continue;
            }
            let rank = if c.status == Status::Confirmed { 0 } else { 1 };
            let d = self.nearest_cell_distance(c, agent);
            if best.is_none_or(|b| (rank, d) < (b.0, b.1)) {
                best = Some((rank, d, k));
            }
        }
        best.map(|b| b.2)
    }

    fn stop(&mut self, reason: &str, extra: Value) -> Action {
        let explored = self.map.explored.iter().filter(|&&e| e != 0).count() as f32 * self.res() * self.res();
        self.emit(json!({
            "event": "stop", "step": self.step, "reason": reason, "detail": extra, "goal_seen": self.goal_seen,
            "explored_m2": explored, "frontiers": self.frontiers.len(), "collisions": self.collisions,
            "candidates": self.candidates.len(),
        }));
        Action::Stop
    }

    /// The stop radius around the goal object: this episode's success reach less `goal.stop_margin_m` (the map's
    /// distance to an object is an estimate), but never below half the reach.
    pub fn stop_distance_m(&self) -> f32 {
        (self.success_reach_m - self.cfg.goal.stop_margin_m).max(0.5 * self.success_reach_m)
    }

    /// Go to candidate `k`; `None` when it cannot be pursued this step (rejected, or unreachable for now).
    fn pursue(&mut self, k: usize, pose: &AgentPose, final_fallback: bool) -> Option<Action> {
        let agent = Vec2::new(pose.position.x, pose.position.z);
        let stop_d = self.stop_distance_m();
        let d_near = self.nearest_cell_distance(&self.candidates[k], agent);
        let is_iin = self.task == Some(TaskKind::Iin);
        let cid = self.candidates[k].id;
        let final_fallback = final_fallback || self.candidates[k].revisit;
        if d_near <= stop_d {
            let c = &self.candidates[k];
            let kc = self.cfg.goal.matcher.thresholds();
            if !is_iin || c.status == Status::Confirmed || final_fallback {
                let reason = if final_fallback && c.status != Status::Confirmed && is_iin { "best_candidate_after_exploration" } else { "goal_reached" };
                return Some(self.stop(reason, json!({"candidate": cid, "distance_m": d_near, "detections": c.detections, "inliers": c.best_inliers})));
            }
            if c.best_inliers >= kc.reject_inliers {
                self.candidates[k].status = Status::Confirmed;
                let inl = self.candidates[k].best_inliers;
                self.emit(json!({"event": "candidate_confirmed", "step": self.step, "candidate": cid, "inliers": inl, "close": true}));
                return Some(self.stop("goal_reached", json!({"candidate": cid, "distance_m": d_near, "inliers": inl})));
            }
            // Face it to collect close views; give up after a few looks.
            let seen_now = c.seen_step == Some(self.step);
            let to = c.centroid - agent;
            let a = action_toward(pose.yaw_rad, yaw_of(to.x, to.y), self.cfg.turn_deg);
            if a == Action::MoveForward || seen_now {
                self.candidates[k].facing_attempts += 1;
            }
            if self.candidates[k].facing_attempts > 3 || self.candidates[k].close_views >= kc.reject_after_views {
                let inl = self.candidates[k].best_inliers;
                self.reject(k, "keypoints_below_threshold_at_goal", json!(inl));
                return None;
            }
            return Some(if a == Action::MoveForward { Action::TurnLeft } else { a });
        }
        let cells = self.candidates[k].cells.clone();
        let radius = stop_d / self.res();
        let plan = self.planner.plan(&self.map, pose, &cells, radius, self.cfg.turn_deg, &self.cfg.planner);
        // Unreachable, no improving step, or blocked right before it: close enough counts; else wait, then give
        // up.
        let accepted = !is_iin || self.candidates[k].status == Status::Confirmed || final_fallback;
        if accepted && d_near <= self.success_reach_m && (plan.action.is_none() || self.consecutive_collisions >= 2) {
            return Some(self.stop("goal_close_unreachable", json!({"candidate": cid, "distance_m": d_near})));
        }
        if let Some(a) = plan.action {
            self.candidates[k].unreachable_steps = 0;
            return Some(a);
        }
        self.candidates[k].unreachable_steps += 1;
        if self.candidates[k].unreachable_steps > self.cfg.goal.unreachable_patience_steps || final_fallback {
            self.reject(k, "unreachable", json!({"distance_m": d_near}));
        }
        None
    }

    /// A frontier target: for every cluster not blacklisted, its traversable cell nearest the centroid, with
    /// its FMM path length from the agent. Returns (cell, path length m).
    fn choose_frontier(&mut self, pose: &AgentPose) -> Option<(u32, f32)> {
        let mut cells = Vec::new();
        let mut owners = Vec::new();
        let clusters: Vec<_> = self.frontiers.clusters().map(|c| (c.centroid, c.cells.clone())).collect();
        for (k, (centroid, cl)) in clusters.iter().enumerate() {
            let s = self.map.size as i32;
            let cxz = self.map.cell_center(centroid.0.round() as i32, centroid.1.round() as i32);
            if self.blacklisted(cxz) {
                continue;
            }
            let _ = s;
            for &c in cl {
                cells.push(c);
                owners.push(k);
            }
        }
        if cells.is_empty() {
            return None;
        }
        let dist = self.planner.distances_from_agent(&self.map, pose, &cells, &self.cfg.planner);
        // Per cluster: the reachable cell nearest its centroid.
        let mut per: Vec<Option<(f32, u32, f32)>> = vec![None; clusters.len()]; // (dist to centroid, cell, path)
        for ((&c, &k), &d) in cells.iter().zip(&owners).zip(&dist) {
            if !d.is_finite() {
                continue;
            }
            let s = self.map.size as i32;
            let (r, col) = ((c as i32 / s) as f32, (c as i32 % s) as f32);
            let dc = ((r - clusters[k].0 .0).powi(2) + (col - clusters[k].0 .1).powi(2)).sqrt();
            if per[k].is_none_or(|p| dc < p.0) {
                per[k] = Some((dc, c, d));
            }
        }
        let min_d = self.cfg.frontier.min_goal_distance_m;
        let mut far: Option<(f32, u32)> = None;
        let mut near: Option<(f32, u32)> = None;
        for &(_, c, d) in per.iter().flatten() {
            let slot = if d >= min_d { &mut far } else { &mut near };
            if slot.is_none_or(|s| d < s.0) {
                *slot = Some((d, c));
            }
        }
        far.or(near).map(|(d, c)| (c, d))
    }

    fn ltg_valid(&self, cell: u32) -> bool {
        // Some frontier cell within 3 cells of the target.
        let s = self.map.size as i32;
        let (r, c) = (cell as i32 / s, cell as i32 % s);
        for dr in -3..=3 {
            for dc in -3..=3 {
                let (rr, cc) = (r + dr, c + dc);
                if self.map.in_bounds(rr, cc) && self.frontiers.flag[self.map.index(rr, cc)] != 0 {
                    return true;
                }
            }
        }
        false
    }

    fn blacklist_ltg(&mut self, reason: &str) {
        if let Some(g) = self.ltg.take() {
            let p = self.cell_xz(g.cell);
            self.blacklist.push((p, matches!(reason, "unreachable" | "no_step")));
            self.emit(json!({"event": "frontier_blacklisted", "step": self.step, "x": p.x, "z": p.y, "reason": reason}));
        }
    }

    fn explore(&mut self, pose: &AgentPose) -> Action {
        let agent = Vec2::new(pose.position.x, pose.position.z);
        for attempt in 0..3 {
            let need_new = match self.ltg {
                None => true,
                Some(g) => {
                    let reached = (self.cell_xz(g.cell) - agent).length() <= self.cfg.frontier.reached_distance_m;
                    if reached && self.ltg_valid(g.cell) {
                        self.blacklist_ltg("reached_but_not_cleared");
                        true
                    } else {
                        reached || self.step >= g.chosen_step + self.cfg.frontier.replan_interval_steps || !self.ltg_valid(g.cell)
                    }
                }
            };
            if need_new {
                match self.choose_frontier(pose) {
                    Some((cell, d)) => {
                        let p = self.cell_xz(cell);
                        let changed = self.ltg.is_none_or(|g| g.cell != cell);
                        let (since_step, no_step_recoveries) = match self.ltg {
                            Some(g) if !changed => (g.since_step, g.no_step_recoveries),
                            _ => (self.step, 0),
                        };
                        self.ltg = Some(LongTermGoal { cell, chosen_step: self.step, since_step, no_step_recoveries });
                        if changed {
                            let n = self.frontiers.len();
                            self.emit(json!({"event": "long_term_goal", "step": self.step, "x": p.x, "z": p.y, "path_m": d, "frontiers": n}));
                        }
                    }
                    None => {
                        self.ltg = None;
                        // Exploration is over: the best remaining candidate, else stop.
                        // (For IIN, when every candidate was rejected, the best-matching one is revisited:
                        // the keypoint check is the weakest link and the task is lost anyway otherwise.)
                        let rank = |c: &Candidate| (c.status != Status::Rejected, c.best_inliers, c.detections);
                        let best = self
                            .candidates
                            .iter()
                            .enumerate()
                            .filter(|(_, c)| c.status != Status::Rejected || (self.task == Some(TaskKind::Iin) && !c.revisit))
                            .max_by(|a, b| rank(a.1).cmp(&rank(b.1)))
                            .map(|(k, _)| k);
                        if let Some(k) = best {
                            if self.candidates[k].status == Status::Rejected {
                                self.candidates[k].status = Status::Pending;
                                self.candidates[k].revisit = true;
                                let id = self.candidates[k].id;
                                self.emit(json!({"event": "candidate_revisited", "step": self.step, "candidate": id}));
                            }
                            if let Some(a) = self.pursue(k, pose, true) {
                                self.pursued = Some(k);
                                return a;
                            }
                        }
                        // Nothing to go to: before the episode ends, frontiers without a path are retried.
                        let retryable = self.blacklist.iter().filter(|(_, r)| *r).count();
                        let marks = self.planner.collision.iter().filter(|&&c| c != 0).count();
                        if (retryable > 0 || marks > 0) && self.reopened < REOPENINGS && !self.frontiers.is_empty() {
                            self.reopened += 1;
                            self.planner.collision.fill(0);
                            self.blacklist.retain(|(_, r)| !*r);
                            self.emit(json!({"event": "exploration_reopened", "step": self.step, "frontiers": retryable, "collision_cells_cleared": marks}));
                            continue;
                        }
                        if best.is_some() {
                            continue;
                        }
                        return self.stop("exploration_done", json!({}));
                    }
                }
            }
            let g = self.ltg.unwrap();
            let plan = self.planner.plan(&self.map, pose, &[g.cell], 3.0, self.cfg.turn_deg, &self.cfg.planner);
            match plan.action {
                Some(a) => return a,
                // Inside the goal disk: reached.
                None if plan.distance_m <= self.map.resolution_m => self.blacklist_ltg("reached_no_step"),
                None if plan.distance_m.is_finite() && g.no_step_recoveries < NO_STEP_RECOVERIES => {
                    if let Some(l) = self.ltg.as_mut() {
                        l.no_step_recoveries += 1;
                    }
                    self.emit(json!({"event": "no_step", "step": self.step, "path_m": plan.distance_m}));
                    self.start_recovery(pose);
                    if let Some(a) = self.recovery_action(pose) {
                        return a;
                    }
                    return if self.rng.random::<bool>() { Action::TurnLeft } else { Action::TurnRight };
                }
                None if plan.distance_m.is_finite() => self.blacklist_ltg("no_step"),
                None => self.blacklist_ltg("unreachable"),
            }
            let _ = attempt;
        }
        Action::TurnLeft
    }

    fn recovery_action(&mut self, pose: &AgentPose) -> Option<Action> {
        let r = self.recovery?;
        let agent = Vec2::new(pose.position.x, pose.position.z);
        if self.step > r.until_step || (self.cell_xz(r.cell) - agent).length() < 0.15 {
            self.recovery = None;
            return None;
        }
        let plan = self.planner.plan(&self.map, pose, &[r.cell], 1.0, self.cfg.turn_deg, &self.cfg.planner);
        if plan.action.is_none() {
            self.recovery = None;
        }
        plan.action
    }

    fn start_recovery(&mut self, pose: &AgentPose) {
        let agent = Vec2::new(pose.position.x, pose.position.z);
        for _ in 0..100 {
            if self.trajectory.is_empty() {
                break;
            }
            let p = self.trajectory[self.rng.random_range(0..self.trajectory.len())];
            if (p - agent).length() >= 0.8 {
                if let Some(cell) = self.cell_of_xz(p) {
                    self.recovery = Some(Recovery { cell, until_step: self.step + 20 });
                    self.emit(json!({"event": "stuck_recovery", "step": self.step, "x": p.x, "z": p.y}));
                    return;
                }
            }
        }
        // Nowhere to go back to: turn away.
        self.emit(json!({"event": "stuck_recovery", "step": self.step, "x": null, "z": null}));
    }

    fn decide(&mut self, pose: &AgentPose) -> Action {
        self.pursued = None;
        if self.spin_left > 0 {
            self.spin_left -= 1;
            return Action::TurnLeft;
        }
        let agent = Vec2::new(pose.position.x, pose.position.z);
        if self.consecutive_collisions >= self.cfg.planner.stuck_collisions && self.recovery.is_none() {
            self.consecutive_collisions = 0;
            self.start_recovery(pose);
            if self.recovery.is_none() {
                return if self.rng.random::<bool>() { Action::TurnLeft } else { Action::TurnRight };
            }
        }
        if let Some(a) = self.recovery_action(pose) {
            return a;
        }
        for _ in 0..3 {
            let Some(k) = self.select_candidate(agent) else { break };
            match self.pursue(k, pose, false) {
                Some(a) => {
                    self.pursued = Some(k);
                    return a;
                }
                None => {
                    if self.candidates[k].status != Status::Rejected {
                        break; // unreachable for now: explore meanwhile
                    }
                }
            }
        }
        // No progress watchdog on the current frontier.
        let n = self.cfg.planner.no_progress_steps as usize;
        if self.ltg.is_some() && self.trajectory.len() > n {
            let past = self.trajectory[self.trajectory.len() - 1 - n];
            let moved = self.trajectory[self.trajectory.len() - n..].iter().map(|p| (*p - past).length()).fold(0.0f32, f32::max);
            let g = self.ltg.unwrap();
            if moved < self.cfg.planner.no_progress_m && self.step >= g.since_step + n as u32 {
                self.blacklist_ltg("no_progress");
            }
        }
        self.explore(pose)
    }

    fn episode_seed(&self, goal: &GoalSpec) -> u64 {
        let mut h = fnv1a(goal.category.bytes(), 0xcbf2_9ce4_8422_2325 ^ self.cfg.seed ^ goal.seed.rotate_left(17));
        if let Some(t) = &goal.text {
            h = fnv1a(t.bytes(), h);
        }
        if let Some(img) = &goal.image {
            h = fnv1a(img.rgb.iter().step_by(97).copied(), h);
        }
        if let Some(task) = goal.task {
            h = fnv1a(task.as_str().bytes(), h);
        }
        h
    }
}

/// What [`McnavBase::perceive`] saw on a detection step.
#[derive(Clone, Debug, Default)]
pub struct Perception {
    /// Every detection, of the base vocabulary and of the extra vocabulary asked for.
    pub detections: Vec<Detection>,
}

/// The base system's stages, in the order [`Agent::act`] runs them; the full agent ([`crate::mcnav::Mcnav`])
/// runs the same stages and adds its memory between them.
impl McnavBase {
    /// Start an episode (the [`Agent::reset`] of `mcnav-base`).
    ///
    /// IIN and TN goals come without a category unless the profile says otherwise (`agent.goal.category_from`):
    /// the agent infers it as the paper extracts `c` from the goal ([`infer_category`](Self::infer_category)).
    /// `goal_oracle` (the goal image's ground truth) reaches the detector only if it is the oracle detector.
    pub fn start_episode(&mut self, goal: &GoalSpec, goal_oracle: Option<&OracleView>) -> Result<(), AgentError> {
        let seed = self.episode_seed(goal);
        self.detector.reset(seed);
        self.events.clear();
        let inferred = if goal.category.is_empty() { Some(self.infer_category(goal, goal_oracle)?) } else { None };
        let category = inferred.as_ref().map(|(c, _)| c.clone()).unwrap_or_else(|| goal.category.clone());
        let base = self.cfg.map.semantic_categories.clone();
        self.map.reset(&base, Some(&category));
        self.frontiers.reset();
        self.planner.reset();
        self.rng = ChaCha8Rng::seed_from_u64(seed);
        self.task = goal.task;
        self.category = category;
        let t = Instant::now();
        self.goal_features = match (&goal.image, goal.task) {
            (Some(img), Some(TaskKind::Iin)) if img.width > 0 && img.height > 0 => Some(self.matcher()?.extract(&img.rgb, img.width, img.height)?),
            _ => None,
        };
        self.perception_s += t.elapsed().as_secs_f64();
        self.candidates.clear();
        self.ltg = None;
        self.blacklist.clear();
        self.reopened = 0;
        self.recovery = None;
        self.last_pose = None;
        self.last_action = None;
        self.consecutive_collisions = 0;
        self.collisions = 0;
        self.trajectory.clear();
        self.spin_left = self.cfg.initial_spin_steps;
        self.step = 0;
        self.goal_seen = false;
        self.timings.clear();
        self.frame_dets.clear();
        self.pursued = None;
        self.success_reach_m = goal.success.map(|s| s.object_reach_m()).unwrap_or(self.cfg.goal.success_distance_m);
        let kp = self.goal_features.as_ref().map(|f| f.len());
        let matcher = self.goal_features.as_ref().map(|_| self.cfg.goal.matcher.kind.as_str());
        self.emit(json!({
            "event": "reset", "agent": self.name, "task": goal.task.map(|t| t.as_str()), "category": self.category,
            "perception": self.cfg.perception.kind.as_str(), "matcher": matcher, "goal_image_keypoints": kp,
            "semantic_channels": self.map.categories,
            "stop_distance_m": self.stop_distance_m(),
        }));
        Ok(())
    }

    /// The goal category this episode (given, or inferred at reset).
    pub fn category(&self) -> &str {
        &self.category
    }

    /// The goal category of an IIN or TN goal that names none, and where it came from:
    /// - TN: the first category of the map's vocabulary the description names (`_` read as a space, plurals
    ///   accepted), as the paper's attribute extraction takes `c` from the text;
    /// - IIN: the detector on the goal image: the detection under the image centre with the largest box, else
    ///   the largest box.
    ///
    /// Emits `goal_category` (`category`, `from`). Nothing found: an empty category (the agent explores until the
    /// step limit) and `from: "none"`.
    pub fn infer_category(&mut self, goal: &GoalSpec, goal_oracle: Option<&OracleView>) -> Result<(String, &'static str), AgentError> {
        let vocab = self.cfg.map.semantic_categories.clone();
        let mut found: Option<(String, &'static str)> = None;
        if let Some(text) = &goal.text {
            found = crate::vlm::first_named(text, &vocab).map(|c| (c, "description"));
        }
        if found.is_none() {
            if let Some(img) = goal.image.as_ref().filter(|i| i.width > 0 && i.height > 0) {
                let n = (img.width * img.height) as usize;
                let sensor =
                    api::SensorSpec { width: img.width, height: img.height, hfov_deg: goal.image_hfov_deg.unwrap_or(79.0), ..api::SensorSpec::default() };
                // The goal image has no depth: a flat 1 m keeps every mask pixel valid (only the category is used).
                let depth = vec![1.0f32; n];
                let obs = Observation {
                    step: 0,
                    sensor: &sensor,
                    width: img.width,
                    height: img.height,
                    rgb: &img.rgb,
                    depth: &depth,
                    pose: AgentPose::default(),
                    collided: false,
                };
                let oracle = goal_oracle.filter(|_| self.detector.needs_oracle());
                let dets = self.detector.detect(&obs, oracle, &vocab)?;
                let (cx, cy) = (img.width / 2, img.height / 2);
                let area = |d: &Detection| (d.bbox[2] - d.bbox[0]) as u64 * (d.bbox[3] - d.bbox[1]) as u64;
                let centre = |d: &&Detection| d.bbox[0] <= cx && cx < d.bbox[2] && d.bbox[1] <= cy && cy < d.bbox[3];
                let best = dets.iter().filter(centre).max_by_key(|d| area(d)).or_else(|| dets.iter().max_by_key(|d| area(d)));
                found = best.map(|d| (d.category.clone(), "goal_image_detector"));
            }
        }
        let (category, from) = found.unwrap_or((String::new(), "none"));
        self.emit(json!({"event": "goal_category", "category": category, "from": from}));
        Ok((category, from))
    }

    /// Stage 1, every step: check the buffers, collision bookkeeping, depth into the map, frontier update.
    pub fn observe(&mut self, obs: &Observation) -> Result<(), AgentError> {
        let n = (obs.width * obs.height) as usize;
        if obs.depth.len() != n || obs.rgb.len() != 3 * n {
            return Err(AgentError(format!("observation buffers do not match {}x{}", obs.width, obs.height)));
        }
        self.step = obs.step;
        self.frame_dets.clear();
        let pose = obs.pose;
        let mut t = StepTiming::default();
        let t0 = Instant::now();
        // Collision map: a forward move that did not move.
        if let (Some(Action::MoveForward), Some(prev)) = (self.last_action, self.last_pose) {
            let moved = Vec2::new(pose.position.x - prev.position.x, pose.position.z - prev.position.z).length();
            if obs.collided || moved < self.cfg.planner.collision_threshold_m {
                self.consecutive_collisions += 1;
                self.collisions += 1;
                let width = (0.15 + 0.1 * (self.consecutive_collisions as f32 - 1.0)).min(0.35);
                self.planner.mark_collision(&self.map, &prev, self.cfg.body_radius_m, width, 0.1);
            } else {
                self.consecutive_collisions = 0;
            }
        }
        // Map.
        let stats = self.map.integrate_depth(obs.depth, obs.sensor, &pose, &self.cfg.map);
        self.planner.add_obstacles(&stats.new_obstacles);
        self.map.update_agent(&pose, self.cfg.body_radius_m);
        self.trajectory.push(Vec2::new(pose.position.x, pose.position.z));
        let t1 = Instant::now();
        t.map_ms = (t1 - t0).as_secs_f64() * 1e3;
        // Frontiers.
        let changed = self.map.take_changed();
        self.frontiers.update(&self.map, changed, &self.cfg.frontier);
        let t2 = Instant::now();
        t.frontier_ms = (t2 - t1).as_secs_f64() * 1e3;
        self.timings.push(t);
        Ok(())
    }

    /// Whether this step runs the detector (every `detect_every` steps).
    pub fn detects_at(&self, step: u32) -> bool {
        step.is_multiple_of(self.cfg.perception.detect_every)
    }

    /// Stage 2, on detection steps: run the detector on the base vocabulary ∪ `extra` (the full agent's C_cog).
    /// `oracle` reaches the detector only if it is the oracle detector.
    pub fn perceive(&mut self, obs: &Observation, oracle: Option<&OracleView>, extra: &[String]) -> Result<Perception, AgentError> {
        let t = Instant::now();
        let mut vocab = self.map.categories.clone();
        for c in extra {
            if !vocab.iter().any(|v| crate::vlm::norm_name(v) == crate::vlm::norm_name(c)) {
                vocab.push(c.clone());
            }
        }
        let oracle = oracle.filter(|_| self.detector.needs_oracle());
        let detections = self.detector.detect(obs, oracle, &vocab)?;
        self.perception_s += t.elapsed().as_secs_f64();
        if let Some(last) = self.timings.last_mut() {
            last.detect_ms = t.elapsed().as_secs_f64() * 1e3;
        }
        Ok(Perception { detections })
    }

    /// Stage 3: the base vocabulary's detections into the semantic map and the goal candidates (IIN: keypoint
    /// matching against the goal image).
    pub fn add_detections(&mut self, obs: &Observation, p: &Perception) -> Result<(), AgentError> {
        let pose = obs.pose;
        let base: std::collections::BTreeSet<String> = self.map.categories.iter().map(|c| crate::vlm::norm_name(c)).collect();
        let dets: Vec<&Detection> = p.detections.iter().filter(|d| base.contains(&crate::vlm::norm_name(&d.category))).collect();
        let mut match_ms = 0.0;
        {
            let mut view_feats: Option<MatchFeatures> = None;
            for det in dets {
                self.frame_dets.push((det.bbox, det.category.clone(), det.score, None));
                let pts = self.map.integrate_detection(&det.mask, &det.category, obs.depth, obs.sensor, &pose, &self.cfg.map, 2);
                if det.category != self.category || self.category.is_empty() {
                    // A vote against any goal candidate this object is (label confusions repeat over frames).
                    if !pts.is_empty() {
                        let c = pts.iter().copied().sum::<Vec2>() / pts.len() as f32;
                        let md = self.cfg.goal.merge_distance_m * 0.5;
                        for cand in &mut self.candidates {
                            if (cand.centroid - c).length() <= md {
                                cand.other_detections += 1;
                            }
                        }
                    }
                    continue;
                }
                let inliers = match self.goal_features.take() {
                    Some(gf) if self.worth_matching(&pts, &pose) => {
                        let tm = Instant::now();
                        let scored = self.match_view(&gf, &mut view_feats, obs, det.bbox);
                        self.goal_features = Some(gf);
                        match_ms += tm.elapsed().as_secs_f64() * 1e3;
                        Some(scored?.evidence)
                    }
                    gf => {
                        self.goal_features = gf;
                        None
                    }
                };
                let k = self.add_goal_detection(det, &pts, &pose, inliers);
                if let Some(last) = self.frame_dets.last_mut() {
                    last.3 = k;
                }
            }
        }
        self.perception_s += match_ms * 1e-3;
        if let Some(last) = self.timings.last_mut() {
            last.match_ms = match_ms;
        }
        Ok(())
    }

    /// The IIN matcher, loaded on first use.
    fn matcher(&mut self) -> Result<&mut Box<dyn Matcher>, AgentError> {
        if self.matcher.is_none() {
            self.matcher = Some(build_matcher(&self.cfg.goal.matcher)?);
        }
        Ok(self.matcher.as_mut().expect("just built"))
    }

    /// Whether the matcher scores a goal-category detection whose mapped points are `pts`: the keypoint matcher
    /// always; DISK + LightGlue (seconds a view) only within `verify_distance_m` of a still pending candidate,
    /// from a pose unlike its earlier matched views, at most `max_views_per_candidate` times.
    fn worth_matching(&self, pts: &[Vec2], pose: &AgentPose) -> bool {
        let m = &self.cfg.goal.matcher;
        if m.kind == MatcherKind::Keypoints {
            return true;
        }
        if pts.len() < 3 {
            return false;
        }
        let l = &m.lightglue;
        let agent = Vec2::new(pose.position.x, pose.position.z);
        let centroid = pts.iter().copied().sum::<Vec2>() / pts.len() as f32;
        let near = pts.iter().map(|p| (*p - agent).length()).fold(f32::INFINITY, f32::min);
        if near > l.verify_distance_m {
            return false;
        }
        let md = self.cfg.goal.merge_distance_m;
        let Some(c) = self.candidates.iter().find(|c| (c.centroid - centroid).length() <= md) else { return true };
        c.status == Status::Pending
            && c.matched_views.len() < l.max_views_per_candidate as usize
            && c.matched_views
                .iter()
                .all(|(p, yaw)| (*p - agent).length() >= l.min_view_change_m || angle_diff(*yaw, pose.yaw_rad).abs() >= l.min_view_change_deg.to_radians())
    }

    /// Score the detection box `bbox` (grown by 16 px) of this view against the goal image; the view's features
    /// are extracted once per frame (`view_feats`).
    fn match_view(
        &mut self,
        goal: &MatchFeatures,
        view_feats: &mut Option<MatchFeatures>,
        obs: &Observation,
        bbox: [u32; 4],
    ) -> Result<crate::perception::matcher::MatchScore, AgentError> {
        let m = self.matcher()?;
        if view_feats.is_none() {
            *view_feats = Some(m.extract(obs.rgb, obs.width, obs.height)?);
        }
        let pad = crate::perception::matcher::BOX_PAD_PX;
        let region = [bbox[0].saturating_sub(pad), bbox[1].saturating_sub(pad), (bbox[2] + pad).min(obs.width), (bbox[3] + pad).min(obs.height)];
        m.score(goal, view_feats.as_ref().expect("just extracted"), region)
    }

    /// The full agent took another action than [`decide_action`](Self::decide_action) returned this step (a
    /// memory strategy is driving): the base's bookkeeping follows the action really taken (a turn is not a
    /// failed forward move), and its current frontier's no-progress clock restarts, so steps it did not steer
    /// never count against a frontier (they would blacklist reachable frontiers and end exploration early).
    pub fn yield_control(&mut self, taken: Action) {
        self.last_action = Some(taken);
        if let Some(g) = &mut self.ltg {
            g.since_step = self.step + 1;
        }
    }

    /// Stage 4: decide and plan one action (look-around, goal candidate, stuck recovery, exploration).
    pub fn decide_action(&mut self, obs: &Observation) -> Action {
        let pose = obs.pose;
        let t4 = Instant::now();
        let action = self.decide(&pose);
        if let Some(last) = self.timings.last_mut() {
            last.plan_ms = t4.elapsed().as_secs_f64() * 1e3;
        }
        self.last_action = Some(action);
        self.last_pose = Some(pose);
        action
    }
}

impl Agent for McnavBase {
    fn name(&self) -> &str {
        self.name
    }
    fn oracle_needs(&self) -> OracleNeeds {
        OracleNeeds { perception: self.detector.needs_oracle(), vlm: false }
    }
    fn agent_reason(&self, events: &[Value]) -> Option<String> {
        crate::reason::agent_reason(events, false).map(str::to_string)
    }

    fn reset(&mut self, goal: &GoalSpec, goal_oracle: Option<&OracleView>) -> Result<(), AgentError> {
        self.start_episode(goal, goal_oracle)
    }

    fn act(&mut self, obs: &Observation, oracle: Option<&OracleView>) -> Result<Action, AgentError> {
        self.observe(obs)?;
        if self.detects_at(obs.step) {
            let p = self.perceive(obs, oracle, &[])?;
            self.add_detections(obs, &p)?;
        }
        Ok(self.decide_action(obs))
    }

    fn drain_events(&mut self) -> Vec<Value> {
        std::mem::take(&mut self.events)
    }

    /// `perception`: the detector and the IIN matcher (the goal image's features, at reset, included).
    fn drain_stage_seconds(&mut self) -> Vec<(&'static str, f64)> {
        vec![("perception", std::mem::take(&mut self.perception_s))]
    }

    fn debug_views(&self) -> Option<&dyn DebugViews> {
        Some(self)
    }
}

impl DebugViews for McnavBase {
    fn debug_map(&self) -> Option<api::RgbImage> {
        Some(self.map_image())
    }

    fn debug_overlay(&self) -> Option<DebugOverlay> {
        Some(self.overlay())
    }
}

/// The map image's colours ([`McnavBase::map_image`]).
pub mod map_colours {
    pub const UNKNOWN: [u8; 3] = [150, 150, 150];
    pub const FREE: [u8; 3] = [245, 245, 245];
    pub const OBSTACLE: [u8; 3] = [20, 20, 20];
    pub const COLLISION: [u8; 3] = [140, 90, 40];
    pub const FRONTIER: [u8; 3] = [40, 90, 230];
    /// Frontier cluster centroids (the paper's decision figure: red).
    pub const FRONTIER_CENTROID: [u8; 3] = [235, 20, 20];
    pub const TRAJECTORY: [u8; 3] = [0, 200, 220];
    pub const AGENT: [u8; 3] = [255, 225, 0];
    pub const CANDIDATE: [u8; 3] = [250, 150, 20];
    pub const REJECTED: [u8; 3] = [130, 60, 160];
    pub const LONG_TERM_GOAL: [u8; 3] = [230, 30, 200];
    /// Cognitive-map object nodes (the full agent; the paper's figure: green).
    pub const NODE: [u8; 3] = [20, 200, 40];
    /// Nodes not confirmed yet (fewer observations).
    pub const NODE_CANDIDATE: [u8; 3] = [120, 190, 120];
}

/// A dot on the map image in episode-frame (x, z), drawn as a disc of `radius_cells` (see
/// [`McnavBase::map_image_marked`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MapMark {
    pub xz: Vec2,
    pub colour: [u8; 3],
    pub radius_cells: f32,
}

impl McnavBase {
    /// The cells [`map_image`](Self::map_image) shows: the explored box plus a 10-cell margin.
    fn map_box(&self) -> crate::mapping::CellBox {
        if self.map.explored_box.is_empty() { crate::mapping::CellBox { r0: 350, c0: 350, r1: 370, c1: 370 } } else { self.map.explored_box }
            .expand(10, self.map.size)
    }

    /// How [`map_image`](Self::map_image)'s pixels relate to the episode frame: one pixel a cell, +x right, +z
    /// down, the origin at the centre cell's corner (the map's cell (size/2, size/2) starts at frame (0, 0)).
    pub fn map_frame(&self) -> MapFrame {
        let b = self.map_box();
        let (h, k) = ((self.map.size / 2) as f32, 1.0 / self.res());
        MapFrame { origin_px: [h - b.c0 as f32, h - b.r0 as f32], px_per_m_x: [k, 0.0], px_per_m_z: [0.0, k] }
    }

    /// Where episode-frame (x, z) falls in [`map_image`](Self::map_image) (pixel x, y; fractional); `None`
    /// outside the image.
    pub fn map_pixel(&self, xz: Vec2) -> Option<[f32; 2]> {
        let b = self.map_box();
        let [x, y] = self.map_frame().pixel(xz.x, xz.y);
        (x >= 0.0 && y >= 0.0 && x < b.cols() as f32 && y < b.rows() as f32).then_some([x, y])
    }

    /// The map around the explored area, one pixel a cell, north (−z) up. Colours ([`map_colours`]): unknown
    /// grey, free white, obstacles black, collision cells brown, frontier cells blue, frontier cluster centroids
    /// red dots, trajectory cyan, the agent yellow, goal-candidate cells orange (rejected: purple), the long-term
    /// goal a magenta ring.
    pub fn map_image(&self) -> api::RgbImage {
        self.map_image_marked(&[])
    }

    /// [`map_image`](Self::map_image) with extra dots (e.g. the full agent's cognitive-map nodes, green), drawn
    /// last.
    pub fn map_image_marked(&self, marks: &[MapMark]) -> api::RgbImage {
        use map_colours as k;
        let b = self.map_box();
        let (h, w) = (b.rows(), b.cols());
        let mut rgb = vec![0u8; w * h * 3];
        let mut put = |r: i32, c: i32, col: [u8; 3]| {
            if b.contains(r, c) {
                let i = ((r - b.r0) as usize * w + (c - b.c0) as usize) * 3;
                rgb[i..i + 3].copy_from_slice(&col);
            }
        };
        for r in b.r0..=b.r1 {
            for c in b.c0..=b.c1 {
                let i = self.map.index(r, c);
                let col = if self.map.current[i] != 0 {
                    k::AGENT
                } else if self.map.visited[i] != 0 {
                    k::TRAJECTORY
                } else if self.planner.collision[i] != 0 {
                    k::COLLISION
                } else if self.map.obstacle[i] != 0 {
                    k::OBSTACLE
                } else if self.frontiers.flag[i] != 0 {
                    k::FRONTIER
                } else if self.map.explored[i] != 0 {
                    k::FREE
                } else {
                    k::UNKNOWN
                };
                put(r, c, col);
            }
        }
        let s = self.map.size as i32;
        for cand in &self.candidates {
            let col = if cand.status == Status::Rejected { k::REJECTED } else { k::CANDIDATE };
            for &i in &cand.cells {
                put(i as i32 / s, i as i32 % s, col);
            }
        }
        // The long-term goal: a magenta ring (7 × 7 cells) around its cell and the cell itself, under the dots
        // (it sits next to its frontier's centroid).
        if let Some(g) = self.ltg {
            let (r, c) = (g.cell as i32 / s, g.cell as i32 % s);
            put(r, c, k::LONG_TERM_GOAL);
            for d in -3..=3 {
                for (dr, dc) in [(d, -3), (d, 3), (-3, d), (3, d)] {
                    put(r + dr, c + dc, k::LONG_TERM_GOAL);
                }
            }
        }
        let mut disc = |rc: (f32, f32), radius: f32, col: [u8; 3]| {
            let rr = radius.ceil() as i32;
            let (r0, c0) = (rc.0.floor() as i32, rc.1.floor() as i32);
            for dr in -rr..=rr {
                for dc in -rr..=rr {
                    let (cy, cx) = ((r0 + dr) as f32 + 0.5 - rc.0, (c0 + dc) as f32 + 0.5 - rc.1);
                    if cy * cy + cx * cx <= radius * radius + 0.5 {
                        put(r0 + dr, c0 + dc, col);
                    }
                }
            }
        };
        // Frontier cluster centroids: red dots.
        for cl in self.frontiers.clusters() {
            disc((cl.centroid.0 + 0.5, cl.centroid.1 + 0.5), 2.0, k::FRONTIER_CENTROID);
        }
        let h2 = (self.map.size / 2) as f32;
        for m in marks {
            disc((m.xz.y / self.res() + h2, m.xz.x / self.res() + h2), m.radius_cells, m.colour);
        }
        // Rows are +z downward already (row = z), so −z (the start's forward) is up.
        api::RgbImage { width: w as u32, height: h as u32, rgb }
    }

    /// The legend of [`map_image`](Self::map_image)'s colours, for the video.
    pub fn map_legend() -> Vec<([u8; 3], String)> {
        use map_colours as k;
        [
            (k::FRONTIER, "frontier"),
            (k::FRONTIER_CENTROID, "frontier centroid"),
            (k::TRAJECTORY, "trajectory"),
            (k::AGENT, "agent"),
            (k::CANDIDATE, "goal candidate"),
            (k::REJECTED, "rejected candidate"),
            (k::LONG_TERM_GOAL, "long-term goal"),
            (k::OBSTACLE, "obstacle"),
            (k::COLLISION, "collision"),
        ]
        .into_iter()
        .map(|(c, n)| (c, n.to_string()))
        .collect()
    }

    /// This step's detections (the pursued candidate's marked as the target), a line on what the policy is
    /// doing and the map image's [`map_frame`](Self::map_frame) (so the video draws the episode's goals and view
    /// points on it), for the video ([`Agent::debug_overlay`]).
    pub fn overlay(&self) -> DebugOverlay {
        let boxes = self
            .frame_dets
            .iter()
            .map(|(bbox, label, score, cand)| OverlayBox { bbox: *bbox, label: label.clone(), score: *score, target: cand.is_some() && *cand == self.pursued })
            .collect();
        let agent = self.last_pose.map(|p| Vec2::new(p.position.x, p.position.z));
        let text = if let Some(c) = self.pursued.and_then(|k| self.candidates.get(k)) {
            let d = agent.map(|a| format!(", {:.1} m", self.nearest_cell_distance(c, a))).unwrap_or_default();
            let st = match c.status {
                Status::Confirmed => ", confirmed",
                Status::Rejected => ", rejected",
                Status::Pending => "",
            };
            format!("target: {} candidate {} ({} detections{st}{d})", self.category, c.id, c.detections)
        } else if self.recovery.is_some() {
            "stuck: recovering to an earlier pose".to_string()
        } else if let Some(g) = self.ltg {
            let p = self.cell_xz(g.cell);
            format!("exploring: frontier at ({:.1}, {:.1}) m, {} frontiers", p.x, p.y, self.frontiers.len())
        } else if self.step < self.cfg.initial_spin_steps {
            "looking around".to_string()
        } else {
            format!("no target ({} candidates)", self.candidates.len())
        };
        DebugOverlay { boxes, text: Some(text), map_labels: Vec::new(), map_legend: Self::map_legend(), map_frame: Some(self.map_frame()) }
    }
}

/// Wrap an angle difference (re-exported for callers that turn toward things).
pub fn angle_diff(a: f32, b: f32) -> f32 {
    wrap_angle(a - b)
}

#[cfg(test)]
mod sim_tests;

// ---------------------------------------------------------------------------------------------------------------
// Hooks for the memory-aware agent (`crate::mcnav::Mcnav`, issue 7). Small, read-mostly accessors and a few
// explicit overrides; the base policy's own behaviour is unchanged when nobody calls them.

/// A goal candidate as the memory layer sees it.
#[derive(Clone, Debug, PartialEq)]
pub struct CandidateInfo {
    pub id: u32,
    pub centroid: Vec2,
    /// `pending`, `confirmed` or `rejected`.
    pub status: &'static str,
    pub detections: u32,
    pub best_inliers: usize,
}

impl McnavBase {
    fn info_of(c: &Candidate) -> CandidateInfo {
        let status = match c.status {
            Status::Pending => "pending",
            Status::Confirmed => "confirmed",
            Status::Rejected => "rejected",
        };
        CandidateInfo { id: c.id, centroid: c.centroid, status, detections: c.detections, best_inliers: c.best_inliers }
    }

    /// Still in the initial look-around.
    pub fn is_spinning(&self) -> bool {
        self.spin_left > 0
    }

    /// All goal candidates.
    pub fn candidate_infos(&self) -> Vec<CandidateInfo> {
        self.candidates.iter().map(Self::info_of).collect()
    }

    /// The candidate the decision rule pursues from `agent` (None: the base is exploring).
    pub fn pursued_candidate(&self, agent: Vec2) -> Option<CandidateInfo> {
        self.select_candidate(agent).map(|k| Self::info_of(&self.candidates[k]))
    }

    /// Reject candidate `id` (e.g. a failed double check); false if unknown or already rejected.
    pub fn reject_candidate(&mut self, id: u32, reason: &str, detail: Value) -> bool {
        match self.candidates.iter().position(|c| c.id == id) {
            Some(k) if self.candidates[k].status != Status::Rejected => {
                self.reject(k, reason, detail);
                true
            }
            _ => false,
        }
    }

    /// Confirm candidate `id` as the goal instance (e.g. the VLM verified it after a re-validation scan).
    pub fn confirm_candidate(&mut self, id: u32, reason: &str) -> bool {
        match self.candidates.iter().position(|c| c.id == id) {
            Some(k) => {
                self.candidates[k].status = Status::Confirmed;
                let step = self.step;
                self.emit(json!({"event": "candidate_confirmed", "step": step, "candidate": id, "reason": reason}));
                true
            }
            None => false,
        }
    }

    /// Re-open the rejected candidates within `radius_m` of `p` for a fresh match (goal re-validation's rematch):
    /// they become pending with their close-view and facing counters cleared. Returns their ids.
    pub fn reopen_candidates_near(&mut self, p: Vec2, radius_m: f32) -> Vec<u32> {
        let step = self.step;
        let mut ids = Vec::new();
        for c in self.candidates.iter_mut() {
            if c.status == Status::Rejected && (c.centroid - p).length() <= radius_m {
                c.status = Status::Pending;
                c.close_views = 0;
                c.facing_attempts = 0;
                c.unreachable_steps = 0;
                ids.push(c.id);
            }
        }
        if !ids.is_empty() {
            self.emit(json!({"event": "candidates_reopened", "step": step, "candidates": ids}));
        }
        ids
    }

    /// Run the decision rule again this step (after the memory layer changed a candidate).
    pub fn redecide(&mut self, pose: &AgentPose) -> Action {
        self.decide(pose)
    }

    /// One fast-marching step toward the cells within `radius_m` of `target` (episode-frame x, z). The plan's
    /// `action` is None with a finite distance once inside that disk, None with an infinite one if unreachable.
    pub fn plan_to_point(&mut self, pose: &AgentPose, target: Vec2, radius_m: f32) -> crate::planning::Plan {
        let cells: Vec<u32> = self.cell_of_xz(target).into_iter().collect();
        let r = radius_m / self.res();
        self.planner.plan(&self.map, pose, &cells, r, self.cfg.turn_deg, &self.cfg.planner)
    }

    /// The map vocabulary the detector is asked for.
    pub fn vocabulary(&self) -> &[String] {
        &self.map.categories
    }
}

#[cfg(test)]
mod overlay_tests {
    use super::*;
    use api::SensorSpec;

    /// Reports one `chair` over the central block of every frame.
    struct FixedChair;
    impl Detector for FixedChair {
        fn name(&self) -> &str {
            "fixed-chair"
        }
        fn reset(&mut self, _seed: u64) {}
        fn detect(&mut self, obs: &Observation, _oracle: Option<&OracleView>, _vocabulary: &[String]) -> Result<Vec<Detection>, AgentError> {
            let (x0, y0, x1, y1) = (obs.width * 2 / 5, obs.height * 2 / 5, obs.width * 3 / 5, obs.height * 3 / 5);
            let mask = (y0..y1).flat_map(|y| (x0..x1).map(move |x| y * obs.width + x)).collect();
            Ok(vec![Detection { category: "chair".into(), score: 0.8, bbox: [x0, y0, x1, y1], mask }])
        }
    }

    #[test]
    fn stop_distance_follows_the_success_rule() {
        use api::{MeasuredTo, SuccessSpec};
        let mut a = McnavBase::with_detector(AgentConfig::default(), Box::new(FixedChair));
        let mut at = |success: Option<SuccessSpec>| {
            a.reset(&GoalSpec { task: Some(TaskKind::On), category: "chair".into(), success, ..Default::default() }, None).unwrap();
            a.stop_distance_m()
        };
        let views = |d, r| Some(SuccessSpec { distance_m: d, measured_to: MeasuredTo::ViewPoints { radius_m: r } });
        let point = |d| Some(SuccessSpec { distance_m: d, measured_to: MeasuredTo::Point });
        // Reach less the 0.25 m margin; never below half the reach.
        for (s, want) in [(views(0.2, 1.0), 0.95), (views(1.0, 1.0), 1.75), (point(1.0), 0.75), (point(0.2), 0.1), (None, 0.75)] {
            assert!((at(s) - want).abs() < 1e-6, "{s:?}: {}", at(s));
        }
    }

    /// An agent with no look-around after `steps` turns in front of a flat wall 2 m away.
    fn agent_in_front_of_a_wall(steps: u32) -> McnavBase {
        let cfg = AgentConfig { initial_spin_steps: 0, ..AgentConfig::default() };
        let mut a = McnavBase::with_detector(cfg, Box::new(FixedChair));
        a.reset(&GoalSpec { task: Some(TaskKind::On), category: "chair".into(), ..Default::default() }, None).unwrap();
        let sensor = SensorSpec { width: 64, height: 48, ..SensorSpec::default() };
        let (rgb, depth) = (vec![100u8; 64 * 48 * 3], vec![2.0f32; 64 * 48]);
        for step in 0..steps {
            let obs = Observation { step, sensor: &sensor, width: 64, height: 48, rgb: &rgb, depth: &depth, pose: AgentPose::default(), collided: false };
            a.act(&obs, None).unwrap();
        }
        a
    }

    /// Sees nothing.
    struct Blind;
    impl Detector for Blind {
        fn name(&self) -> &str {
            "blind"
        }
        fn reset(&mut self, _seed: u64) {}
        fn detect(&mut self, _obs: &Observation, _oracle: Option<&OracleView>, _vocabulary: &[String]) -> Result<Vec<Detection>, AgentError> {
            Ok(Vec::new())
        }
    }

    /// Issue 20: while the full agent's memory layer drives (a re-validation scan: the body turns in place), the
    /// base's frontier must not be blacklisted for lack of progress, or reachable frontiers run out and the
    /// episode ends early. The same fixed pose with the base steering does trip its watchdog.
    /// A blind agent at a fixed pose for `windows` no-progress windows (turning in place when `yielded`, the
    /// memory layer steering): the no-progress blacklistings and every event.
    fn watchdog_run(yielded: bool, windows: u32) -> (usize, Vec<Value>) {
        let cfg = AgentConfig { initial_spin_steps: 0, ..AgentConfig::default() };
        let window = cfg.planner.no_progress_steps;
        let mut a = McnavBase::with_detector(cfg, Box::new(Blind));
        a.reset(&GoalSpec { task: Some(TaskKind::On), category: "chair".into(), ..Default::default() }, None).unwrap();
        let sensor = SensorSpec { width: 64, height: 48, ..SensorSpec::default() };
        let (rgb, depth) = (vec![100u8; 64 * 48 * 3], vec![3.0f32; 64 * 48]);
        let mut events = Vec::new();
        for step in 0..windows * window {
            let yaw = if yielded { step as f32 * 30f32.to_radians() } else { 0.0 };
            let pose = AgentPose { yaw_rad: crate::planning::wrap_angle(yaw), ..AgentPose::default() };
            let obs = Observation { step, sensor: &sensor, width: 64, height: 48, rgb: &rgb, depth: &depth, pose, collided: false };
            a.act(&obs, None).unwrap();
            if yielded {
                a.yield_control(Action::TurnLeft);
            }
            events.extend(a.drain_events());
        }
        (events.iter().filter(|e| e["event"] == "frontier_blacklisted" && e["reason"] == "no_progress").count(), events)
    }

    #[test]
    fn steps_the_base_did_not_steer_never_blacklist_its_frontier() {
        let run = |yielded: bool| watchdog_run(yielded, 3);
        assert!(run(false).0 > 0, "the base steering and getting nowhere gives its frontier up");
        assert_eq!(run(true).0, 0, "steps another strategy steered do not count against the base's frontier");
    }

    #[test]
    fn map_image_draws_frontier_centroids_red_and_the_agent_yellow() {
        let a = agent_in_front_of_a_wall(1);
        let clusters: Vec<(f32, f32)> = a.frontiers.clusters().map(|c| c.centroid).collect();
        assert!(!clusters.is_empty(), "the view cone's edges are frontiers");
        let img = a.map_image();
        let px = |x: u32, y: u32| -> [u8; 3] {
            let i = ((y * img.width + x) * 3) as usize;
            [img.rgb[i], img.rgb[i + 1], img.rgb[i + 2]]
        };
        let b = a.map_box();
        for (r, c) in &clusters {
            let (x, y) = ((c.round() as i32 - b.c0) as u32, (r.round() as i32 - b.r0) as u32);
            assert_eq!(px(x, y), map_colours::FRONTIER_CENTROID, "centroid ({r}, {c}) at pixel ({x}, {y})");
        }
        // Red only in small dots around centroids (within 5 × 5 cells each; the agent is yellow, not red).
        let red = (0..img.height).flat_map(|y| (0..img.width).map(move |x| (x, y))).filter(|&(x, y)| px(x, y) == map_colours::FRONTIER_CENTROID).count();
        assert!(red >= clusters.len() && red <= 25 * clusters.len(), "{red} red pixels for {} clusters", clusters.len());
        // The agent's cell is yellow, at the map pixel of its position.
        let [ax, ay] = a.map_pixel(Vec2::ZERO).unwrap();
        assert_eq!(px(ax as u32, ay as u32), map_colours::AGENT);
        assert!(!img.rgb.chunks(3).any(|p| p == [40, 170, 60]), "the old green trajectory is gone (green means nodes)");
        // A mark lands where map_pixel says.
        let p = Vec2::new(0.4, -1.0);
        let img = a.map_image_marked(&[MapMark { xz: p, colour: map_colours::NODE, radius_cells: 2.0 }]);
        let [mx, my] = a.map_pixel(p).unwrap();
        let i = ((my as u32 * img.width + mx as u32) * 3) as usize;
        assert_eq!(&img.rgb[i..i + 3], &map_colours::NODE);
        assert_eq!(a.map_pixel(Vec2::new(100.0, 0.0)), None);
    }

    #[test]
    fn overlay_map_frame_puts_episode_frame_points_on_their_map_cells() {
        let a = agent_in_front_of_a_wall(1);
        let mf = a.overlay().map_frame.expect("the base gives its map's frame");
        let img = a.map_image();
        let (b, res) = (a.map_box(), a.res());
        assert_eq!((mf.px_per_m_x, mf.px_per_m_z), ([1.0 / res, 0.0], [0.0, 1.0 / res]), "north up, one pixel a cell");
        // The start (the frame's origin) is the agent's cell, yellow.
        let [x, y] = mf.pixel(0.0, 0.0);
        let i = ((y as u32 * img.width + x as u32) * 3) as usize;
        assert_eq!(&img.rgb[i..i + 3], &map_colours::AGENT);
        // A point lands in the pixel of the map cell that holds it, where a mark drawn there is.
        for p in [Vec2::new(0.4, -1.0), Vec2::new(-0.73, 0.31), Vec2::new(0.12, -0.58)] {
            let (r, c) = a.map.cell_of(p.x, p.y);
            let [x, y] = mf.pixel(p.x, p.y);
            assert_eq!((x.floor() as i32, y.floor() as i32), (c - b.c0, r - b.r0), "{p}");
            let img = a.map_image_marked(&[MapMark { xz: p, colour: map_colours::NODE, radius_cells: 0.5 }]);
            let i = ((y as u32 * img.width + x as u32) * 3) as usize;
            assert_eq!(&img.rgb[i..i + 3], &map_colours::NODE, "{p}");
        }
        // The frame follows the image as the explored box grows: after more steps the origin moves with it.
        let a2 = agent_in_front_of_a_wall(6);
        let b2 = a2.map_box();
        let mf2 = a2.overlay().map_frame.unwrap();
        assert_eq!([mf2.origin_px[0] - mf.origin_px[0], mf2.origin_px[1] - mf.origin_px[1]], [(b.c0 - b2.c0) as f32, (b.r0 - b2.r0) as f32]);
    }

    #[test]
    fn overlay_reports_this_steps_detections_and_marks_the_pursued_one() {
        // First step: one detection, a fresh candidate (one detection: not yet eligible), so no target.
        let a = agent_in_front_of_a_wall(1);
        let o = a.overlay();
        assert_eq!(o.boxes.len(), 1);
        assert_eq!((o.boxes[0].bbox, o.boxes[0].label.as_str(), o.boxes[0].target), ([25, 19, 38, 28], "chair", false));
        assert!(o.text.as_deref().is_some_and(|t| !t.starts_with("target")), "{:?}", o.text);
        assert!(o.map_legend.iter().any(|(c, n)| *c == map_colours::FRONTIER_CENTROID && n == "frontier centroid"));
        // Second step: two detections of the same chair: the agent goes for it and the box is its target.
        let a = agent_in_front_of_a_wall(2);
        let o = a.overlay();
        assert_eq!(o.boxes.len(), 1);
        assert!(o.boxes[0].target, "{o:?}");
        assert!(o.text.as_deref().is_some_and(|t| t.starts_with("target: chair candidate 0")), "{:?}", o.text);
    }
}
