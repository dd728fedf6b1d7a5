//! The base system's decision rule (stage 4): goal candidates and their pursuit, frontier exploration with its
//! blacklists and retries, stuck recovery; see the parent module's docs for the order.

use super::*;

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

    pub(super) fn res(&self) -> f32 {
        self.map.resolution_m
    }

    pub(super) fn emit(&mut self, v: Value) {
        self.events.push(v);
    }

    pub(super) fn cell_xz(&self, cell: u32) -> Vec2 {
        let s = self.map.size as i32;
        self.map.cell_center(cell as i32 / s, cell as i32 % s)
    }

    pub(super) fn cell_of_xz(&self, p: Vec2) -> Option<u32> {
        let (r, c) = self.map.cell_of(p.x, p.y);
        self.map.in_bounds(r, c).then(|| self.map.index(r, c) as u32)
    }

    pub(super) fn nearest_cell_distance(&self, cand: &Candidate, p: Vec2) -> f32 {
        cand.cells.iter().map(|&c| (self.cell_xz(c) - p).length()).fold(f32::INFINITY, f32::min)
    }

    pub(super) fn blacklisted(&self, p: Vec2) -> bool {
        let r = self.cfg.frontier.blacklist_radius_m;
        self.blacklist.iter().any(|(b, _)| (*b - p).length() <= r)
    }

    /// Merge one goal-category detection into the candidates; returns the candidate index (None: too few
    /// points, out of range, or on a rejected candidate).
    pub(super) fn add_goal_detection(&mut self, det: &Detection, pts: &[Vec2], pose: &AgentPose, inliers: Option<usize>) -> Option<usize> {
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

    pub(super) fn reject(&mut self, k: usize, reason: &str, detail: Value) {
        self.candidates[k].status = Status::Rejected;
        let id = self.candidates[k].id;
        self.emit(json!({"event": "candidate_rejected", "step": self.step, "candidate": id, "reason": reason, "detail": detail}));
    }

    pub(super) fn eligible(&self, c: &Candidate) -> bool {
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

    pub(super) fn select_candidate(&self, agent: Vec2) -> Option<usize> {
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

    pub(super) fn stop(&mut self, reason: &str, extra: Value) -> Action {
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
    pub(super) fn pursue(&mut self, k: usize, pose: &AgentPose, final_fallback: bool) -> Option<Action> {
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
    pub(super) fn choose_frontier(&mut self, pose: &AgentPose) -> Option<(u32, f32)> {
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

    pub(super) fn ltg_valid(&self, cell: u32) -> bool {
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

    pub(super) fn blacklist_ltg(&mut self, reason: &str) {
        if let Some(g) = self.ltg.take() {
            let p = self.cell_xz(g.cell);
            self.blacklist.push((p, matches!(reason, "unreachable" | "no_step")));
            self.emit(json!({"event": "frontier_blacklisted", "step": self.step, "x": p.x, "z": p.y, "reason": reason}));
        }
    }

    pub(super) fn explore(&mut self, pose: &AgentPose) -> Action {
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

    pub(super) fn recovery_action(&mut self, pose: &AgentPose) -> Option<Action> {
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

    pub(super) fn start_recovery(&mut self, pose: &AgentPose) {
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

    pub(super) fn decide(&mut self, pose: &AgentPose) -> Action {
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

    pub(super) fn episode_seed(&self, goal: &GoalSpec) -> u64 {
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
