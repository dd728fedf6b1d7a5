//! The IIN instance matcher's settings (`agent.goal.matcher`): its kind, DISK + LightGlue and keypoint settings,
//! and the thresholds the policy applies to inlier counts.

use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// Which instance matcher verifies IIN candidates (`agent.goal.matcher.kind`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum MatcherKind {
    /// DISK keypoints + LightGlue matches + fundamental-matrix RANSAC (the paper's and UniGoal's matcher).
    #[default]
    Lightglue,
    /// FAST + BRIEF + affine RANSAC (cheap; kept for comparison).
    Keypoints,
}

impl MatcherKind {
    pub fn as_str(self) -> &'static str {
        match self {
            MatcherKind::Lightglue => "lightglue",
            MatcherKind::Keypoints => "keypoints",
        }
    }
}

impl std::str::FromStr for MatcherKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s.to_ascii_lowercase().as_str() {
            "lightglue" => Ok(MatcherKind::Lightglue),
            "keypoints" => Ok(MatcherKind::Keypoints),
            _ => Err(format!("unknown matcher '{s}' (expected lightglue or keypoints)")),
        }
    }
}

/// The IIN instance matcher: its kind and each kind's settings and thresholds (`agent.goal.matcher`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MatcherConfig {
    pub kind: MatcherKind,
    pub keypoints: KeypointConfig,
    pub lightglue: LightGlueConfig,
}

/// The thresholds the policy applies to a matcher's inlier counts.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MatchThresholds {
    pub accept_inliers: usize,
    pub reject_inliers: usize,
    pub verify_distance_m: f32,
    /// Close views below `reject_inliers` that reject a candidate.
    pub reject_after_views: u32,
}

impl MatcherConfig {
    /// The active matcher's thresholds.
    pub fn thresholds(&self) -> MatchThresholds {
        match self.kind {
            MatcherKind::Keypoints => {
                let k = &self.keypoints;
                MatchThresholds {
                    accept_inliers: k.accept_inliers,
                    reject_inliers: k.reject_inliers,
                    verify_distance_m: k.verify_distance_m,
                    reject_after_views: 3,
                }
            }
            MatcherKind::Lightglue => {
                let l = &self.lightglue;
                MatchThresholds {
                    accept_inliers: l.accept_inliers,
                    reject_inliers: l.reject_inliers,
                    verify_distance_m: l.verify_distance_m,
                    reject_after_views: l.max_views_per_candidate,
                }
            }
        }
    }
}

/// DISK + LightGlue (`agent/models/lightglue/`, `perception::lightglue`). DISK costs seconds per image on a
/// CPU, so a view is matched only when a goal-category detection's candidate is within `verify_distance_m`,
/// from a pose `min_view_change_m` / `min_view_change_deg` away from the candidate's earlier verified views,
/// and at most `max_views_per_candidate` times; the goal image's features are computed once per episode.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LightGlueConfig {
    /// ONNX files; `None`: the vendored models compiled into the binary.
    pub disk_model: Option<PathBuf>,
    pub lightglue_model: Option<PathBuf>,
    /// DISK keypoints per image given to LightGlue (strongest first; the reference uses 512).
    pub max_keypoints: usize,
    /// Matches below this probability are dropped (the model already drops those ≤ 0.1).
    pub min_match_score: f32,
    /// Epipolar distance (px) of a fundamental-matrix inlier (the reference: 1 px).
    pub ransac_tolerance_px: f32,
    /// Evidence = fundamental-matrix inliers of the matches inside the detection box (grown by 16 px) +
    /// `colour_weight` × the colour similarity (0–1) of the goal image's centre and the box's core: one furniture
    /// model in another colour matches as well as the goal instance, so geometry alone cannot reject it.
    pub colour_weight: f32,
    /// Evidence that accepts the candidate.
    pub accept_inliers: usize,
    /// Evidence below this over `max_views_per_candidate` close views rejects it.
    pub reject_inliers: usize,
    /// Distance (m) within which a candidate is matched.
    pub verify_distance_m: f32,
    pub max_views_per_candidate: u32,
    pub min_view_change_m: f32,
    pub min_view_change_deg: f32,
}

impl Default for LightGlueConfig {
    fn default() -> Self {
        LightGlueConfig {
            disk_model: None,
            lightglue_model: None,
            max_keypoints: 512,
            min_match_score: 0.1,
            ransac_tolerance_px: 1.0,
            colour_weight: 100.0,
            // `mcnav calibrate iin-matcher --matcher lightglue --views 3` on the bundled IIN episodes
            // (agent/README.md): accept at 5 % FPR per view, reject below what 80 % of positive views reach.
            accept_inliers: 83,
            reject_inliers: 59,
            verify_distance_m: 3.0,
            max_views_per_candidate: 3,
            min_view_change_m: 0.5,
            min_view_change_deg: 25.0,
        }
    }
}

/// IIN keypoint matching (FAST + oriented BRIEF, ratio + mutual test, RANSAC affine verification), the offline
/// stand-in for DISK + LightGlue. Thresholds are counts of geometrically verified inliers.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct KeypointConfig {
    /// Keypoints kept per image (strongest by Harris response).
    pub max_keypoints: usize,
    /// FAST-9 intensity threshold (0–255).
    pub fast_threshold: u8,
    /// Pyramid levels (scale 1/1.4 each).
    pub pyramid_levels: usize,
    /// Lowe ratio test on Hamming distances.
    pub ratio: f32,
    /// Largest Hamming distance of a match (of 256 bits).
    pub max_hamming: u32,
    /// RANSAC inlier tolerance as a fraction of the view's width.
    pub ransac_tolerance: f32,
    /// Accept the candidate as the goal instance with at least this many inliers (UniGoal's LightGlue: 100).
    pub accept_inliers: usize,
    /// Reject it when seen from within `verify_distance_m` with fewer inliers than this (UniGoal: 80/90).
    pub reject_inliers: usize,
    /// Distance (m) within which a candidate must be verified or rejected.
    pub verify_distance_m: f32,
}

impl Default for KeypointConfig {
    fn default() -> Self {
        KeypointConfig {
            max_keypoints: 600,
            fast_threshold: 20,
            pyramid_levels: 4,
            ratio: 0.8,
            max_hamming: 64,
            ransac_tolerance: 0.03,
            accept_inliers: 25,
            reject_inliers: 12,
            verify_distance_m: 2.0,
        }
    }
}
