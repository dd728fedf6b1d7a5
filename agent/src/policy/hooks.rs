//! The base system's hooks for the memory-aware agent (`crate::mcnav::Mcnav`).

use super::*;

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
    pub(super) fn info_of(c: &Candidate) -> CandidateInfo {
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
