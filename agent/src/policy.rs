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

mod decide;
mod hooks;
mod views;

pub use hooks::CandidateInfo;
pub use views::{map_colours, MapMark};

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

/// Wrap an angle difference (re-exported for callers that turn toward things).
pub fn angle_diff(a: f32, b: f32) -> f32 {
    wrap_angle(a - b)
}

#[cfg(test)]
mod sim_tests;

#[cfg(test)]
mod overlay_tests;
