//! [`AgentConfig`]: every tunable of the base navigation system, with documented defaults and validation.
//!
//! Loaded from JSON or TOML-as-JSON by serde (`#[serde(default)]` everywhere, unknown keys refused), so a profile
//! only names what it changes. Defaults follow the paper (§IV-B) and the ancestor code it cites (UniGoal,
//! ApexNav, SemExp/L3MVN; see `../shared/reference/agent-reference.md`); where we differ, the field says why.

use serde::{Deserialize, Serialize};
use std::path::PathBuf;

mod matcher;
pub use matcher::{KeypointConfig, LightGlueConfig, MatchThresholds, MatcherConfig, MatcherKind};

/// Which detector backend the policy runs (`--perception`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PerceptionKind {
    /// The simulator's instance sensor degraded by [`OracleNoise`]; needs the harness's oracle view.
    #[default]
    Oracle,
    /// The vendored NanoDet COCO detector run with tract-onnx.
    Nanodet,
}

impl std::str::FromStr for PerceptionKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s.to_ascii_lowercase().as_str() {
            "oracle" => Ok(PerceptionKind::Oracle),
            "nanodet" => Ok(PerceptionKind::Nanodet),
            _ => Err(format!("unknown perception '{s}' (expected oracle or nanodet)")),
        }
    }
}

impl PerceptionKind {
    pub fn as_str(self) -> &'static str {
        match self {
            PerceptionKind::Oracle => "oracle",
            PerceptionKind::Nanodet => "nanodet",
        }
    }
}

/// The whole agent.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AgentConfig {
    pub map: MapConfig,
    pub frontier: FrontierConfig,
    pub planner: PlannerConfig,
    pub perception: PerceptionConfig,
    pub goal: GoalConfig,
    /// Turn in place this many times at the start of an episode to look around (VLFM: 12 × 30° = one turn).
    /// 0 disables it.
    pub initial_spin_steps: u32,
    /// `move_forward` distance the body makes (m); must match the simulator's body (habitat: 0.25).
    pub forward_step_m: f32,
    /// `turn_left`/`turn_right` angle (degrees); must match the simulator's body (habitat ObjectNav: 30).
    pub turn_deg: f32,
    /// Body radius (m), used for the collision map and the near-agent free disk (habitat ObjectNav: 0.18).
    pub body_radius_m: f32,
    /// Seed of the detector noise and of the stuck-recovery sampling; mixed with a hash of each episode's goal.
    pub seed: u64,
}

impl Default for AgentConfig {
    fn default() -> Self {
        AgentConfig {
            map: MapConfig::default(),
            frontier: FrontierConfig::default(),
            planner: PlannerConfig::default(),
            perception: PerceptionConfig::default(),
            goal: GoalConfig::default(),
            initial_spin_steps: 12,
            forward_step_m: 0.25,
            turn_deg: 30.0,
            body_radius_m: 0.18,
            seed: 0,
        }
    }
}

/// The semantic occupancy map.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MapConfig {
    /// Cells per side (UniGoal: 3600 cm / 5 cm = 720). The episode origin is the centre cell.
    pub size_cells: usize,
    /// Cell size (m) (UniGoal/SemExp/ApexNav: 0.05).
    pub resolution_m: f32,
    /// Points whose height above the agent's floor is within `[obstacle_min_height_m, obstacle_max_height_m]`
    /// are obstacles. 0.2 m = the body's max climb (lower things are stepped over); SemExp uses 0.25, UniGoal 0.35.
    pub obstacle_min_height_m: f32,
    /// Upper end of the obstacle band: body height 0.88 m plus a margin (SemExp: camera height + 1 cm).
    pub obstacle_max_height_m: f32,
    /// Points lower than this above the floor (and not below `floor_min_height_m`) are floor: they mark cells
    /// free and free space is carved along the ray to them.
    pub floor_max_height_m: f32,
    /// Points below this (relative to the floor) are ignored (holes, stairs down).
    pub floor_min_height_m: f32,
    /// Perception range (m): depth beyond it is not mapped (SemExp/UniGoal `vision_range` 100 cells = 5 m).
    /// Clipped to the sensor's `max_depth_m`; pixels at the clip values carry no range and are skipped.
    pub max_range_m: f32,
    /// Use every n-th pixel in each direction (SemExp/UniGoal map from a frame downscaled by 4).
    pub pixel_stride: u32,
    /// Obstacle points a cell needs in one frame to become an obstacle (SemExp `map_pred_threshold` 1).
    pub obstacle_min_points: u8,
    /// Semantic categories of the map's C channels (the paper: C = 8). If an episode's goal category is not in
    /// the list it replaces the last channel for that episode.
    pub semantic_categories: Vec<String>,
}

impl Default for MapConfig {
    fn default() -> Self {
        MapConfig {
            size_cells: 720,
            resolution_m: 0.05,
            obstacle_min_height_m: 0.2,
            obstacle_max_height_m: 0.95,
            floor_max_height_m: 0.1,
            floor_min_height_m: -0.3,
            max_range_m: 5.0,
            pixel_stride: 4,
            obstacle_min_points: 1,
            semantic_categories: ["chair", "sofa", "plant", "bed", "toilet", "tv_monitor", "table", "sink"].iter().map(|s| s.to_string()).collect(),
        }
    }
}

/// Frontier detection and clustering (ApexNav's incremental frontier map, with the paper's free-next-to-unknown
/// cell rule).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FrontierConfig {
    /// Clusters with fewer cells are dropped (ApexNav `cluster_min` 2, UniGoal 20).
    pub min_cluster_cells: usize,
    /// A cluster with a cell farther than this from its centroid is split along its principal axis (ApexNav
    /// `cluster_size_xy` 0.65 m).
    pub max_cluster_radius_m: f32,
    /// Re-choose the long-term goal every this many steps (the paper: 20).
    pub replan_interval_steps: u32,
    /// Frontiers nearer than this by path are skipped when a farther one exists (UniGoal drops < 1.2 m).
    pub min_goal_distance_m: f32,
    /// The long-term goal counts as reached within this distance (UniGoal: 10 cells).
    pub reached_distance_m: f32,
    /// A frontier goal given up on (unreachable, no progress) blacklists frontiers within this radius.
    pub blacklist_radius_m: f32,
}

impl Default for FrontierConfig {
    fn default() -> Self {
        FrontierConfig {
            min_cluster_cells: 5,
            max_cluster_radius_m: 0.65,
            replan_interval_steps: 20,
            min_goal_distance_m: 1.0,
            reached_distance_m: 0.5,
            blacklist_radius_m: 0.5,
        }
    }
}

/// The fast-marching planner and local policy.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlannerConfig {
    /// Obstacles are inflated by a disk of this radius (m) before planning (UniGoal `disk(3)` = 0.15 m).
    pub inflation_m: f32,
    /// 1 = first-order Sethian upwind scheme, 2 = second-order where two upwind neighbours are known.
    pub fmm_order: u8,
    /// Radius (cells) of the ring the short-term goal is picked on (SemExp/UniGoal `step_size` 5).
    pub short_term_ring_cells: u32,
    /// Cells of margin around the explored area that the planner's window keeps.
    pub window_margin_cells: usize,
    /// A forward move shorter than this counts as a collision (UniGoal 0.20 m, L3MVN 0.10 m; our simulator also
    /// reports `collided`).
    pub collision_threshold_m: f32,
    /// Consecutive failed forward moves that trigger the stuck recovery (UniGoal: `col_width` reaching 7 ≈ 3).
    pub stuck_collisions: u32,
    /// If the agent moved less than `no_progress_m` in this many steps, the current frontier is given up.
    pub no_progress_steps: u32,
    pub no_progress_m: f32,
}

impl Default for PlannerConfig {
    fn default() -> Self {
        PlannerConfig {
            inflation_m: 0.15,
            fmm_order: 2,
            short_term_ring_cells: 5,
            window_margin_cells: 20,
            collision_threshold_m: 0.1,
            stuck_collisions: 3,
            no_progress_steps: 40,
            no_progress_m: 0.5,
        }
    }
}

/// Detection.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PerceptionConfig {
    pub kind: PerceptionKind,
    /// Run the detector every n-th step (1: every step).
    pub detect_every: u32,
    pub oracle: OracleNoise,
    pub nanodet: NanodetConfig,
}

impl Default for PerceptionConfig {
    fn default() -> Self {
        PerceptionConfig { kind: PerceptionKind::Oracle, detect_every: 1, oracle: OracleNoise::default(), nanodet: NanodetConfig::default() }
    }
}

/// The oracle detector's noise model. Each visible instance of a vocabulary category (≥ `min_pixels` pixels)
/// is detected with probability
/// `p = p_detect_near · exp(−max(0, d − near_m)/range_scale_m) · (1 − occlusion_weight · occlusion)`,
/// where `d` is its median depth and `occlusion` = 1 − visible pixels / pixels of its projected bounding box
/// (clipped to the image) divided by `full_fill` (a fully visible object fills about that fraction of its
/// box), clamped to [0, 1]. A detected instance's label is swapped for a confusable category with probability
/// `p_confusion`; each frame adds a false positive with probability `p_false_positive` (a vocabulary label on
/// another visible object, or on a random image box); masks are eroded by `mask_erosion_px` pixels.
/// Defaults: ~0.93 detection at ≤1.5 m for a fully visible object, ~0.4 at 5 m; 5 % label swaps; a false
/// positive in 3 % of frames — imperfect, like a real detector at its operating point.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OracleNoise {
    pub p_detect_near: f32,
    pub near_m: f32,
    pub range_scale_m: f32,
    pub occlusion_weight: f32,
    pub full_fill: f32,
    pub min_pixels: u32,
    pub p_confusion: f32,
    /// `[from, to]` pairs tried for a confusion; a category with no pair is confused with a random vocabulary
    /// category.
    pub confusions: Vec<[String; 2]>,
    pub p_false_positive: f32,
    pub mask_erosion_px: u32,
}

impl Default for OracleNoise {
    fn default() -> Self {
        let pairs = [
            ("chair", "sofa"),
            ("sofa", "chair"),
            ("sofa", "bed"),
            ("bed", "sofa"),
            ("table", "chair"),
            ("tv_monitor", "table"),
            ("plant", "chair"),
            ("toilet", "sink"),
            ("sink", "toilet"),
        ];
        OracleNoise {
            p_detect_near: 0.95,
            near_m: 1.5,
            range_scale_m: 4.0,
            occlusion_weight: 0.6,
            full_fill: 0.5,
            min_pixels: 60,
            p_confusion: 0.05,
            confusions: pairs.iter().map(|(a, b)| [a.to_string(), b.to_string()]).collect(),
            p_false_positive: 0.03,
            mask_erosion_px: 2,
        }
    }
}

/// The NanoDet backend.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NanodetConfig {
    /// ONNX file; `None`: `$MCNAV_NANODET`, else the vendored `agent/models/nanodet-coco-416.onnx`, compiled into
    /// the binary.
    pub model: Option<PathBuf>,
    /// Minimum class score (the scores are sigmoid outputs; PROVENANCE: true chairs/plants score 0.4–0.5 on
    /// flat renders, false toilet/bed hits ~0.35).
    pub score_threshold: f32,
    /// Per-class NMS IoU (NanoDet demo: 0.5–0.6).
    pub nms_iou: f32,
    /// Mask = box pixels whose depth is within this (m) of the box's central median depth.
    pub mask_depth_tolerance_m: f32,
    /// The ONNX runtime: `rten` (the default: inference 1.18× faster than tract's on the bundled homes' views,
    /// both within 4e-5 of ONNX Runtime's outputs; `BENCHMARKS.md`, issue 17) or `tract`. Both run on the
    /// calling thread.
    pub runtime: NanodetRuntime,
}

/// Which pure-Rust ONNX runtime runs NanoDet.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum NanodetRuntime {
    #[default]
    Rten,
    Tract,
}

impl NanodetRuntime {
    pub fn as_str(&self) -> &'static str {
        match self {
            NanodetRuntime::Rten => "rten",
            NanodetRuntime::Tract => "tract",
        }
    }
}

impl Default for NanodetConfig {
    fn default() -> Self {
        NanodetConfig { model: None, score_threshold: 0.4, nms_iou: 0.5, mask_depth_tolerance_m: 0.4, runtime: NanodetRuntime::Rten }
    }
}

/// Goal candidates and stopping.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GoalConfig {
    /// How far from the goal object a stop succeeds (m), used only when the harness gives no success rule
    /// (`GoalSpec::success`; mcnav's runner always gives the profile's).
    pub success_distance_m: f32,
    /// Stop when the nearest mapped cell of the goal object is within the success reach less this margin.
    pub stop_margin_m: f32,
    /// Detections (frames) of one candidate before ON/TN go for it (UniGoal `obj_min_detections` 3; 2 here:
    /// one-frame false positives are rejected, and a true object is seen in the next frame anyway).
    pub min_detections: u32,
    /// Detections of one object within this distance (m) of a candidate merge into it.
    pub merge_distance_m: f32,
    /// Candidates farther than this (m) are only noted, not pursued (detections at range are unreliable).
    pub max_candidate_distance_m: f32,
    /// Steps a candidate may stay unreachable before it is blacklisted.
    pub unreachable_patience_steps: u32,
    /// IIN instance matcher (goal image vs view).
    pub matcher: MatcherConfig,
}

impl Default for GoalConfig {
    fn default() -> Self {
        GoalConfig {
            success_distance_m: 1.0,
            stop_margin_m: 0.25,
            min_detections: 2,
            merge_distance_m: 1.0,
            max_candidate_distance_m: 5.0,
            unreachable_patience_steps: 30,
            matcher: MatcherConfig::default(),
        }
    }
}

impl AgentConfig {
    /// Parse JSON (missing keys take their defaults; unknown keys are errors), then validate.
    pub fn from_json(text: &str) -> Result<AgentConfig, String> {
        let c: AgentConfig = serde_json::from_str(text).map_err(|e| format!("agent config: {e}"))?;
        c.validate()?;
        Ok(c)
    }

    /// From a profile's `[agent]` table (same rules as [`AgentConfig::from_json`]).
    pub fn from_toml_table(t: &toml::Table) -> Result<AgentConfig, String> {
        let c: AgentConfig = toml::Value::Table(t.clone()).try_into().map_err(|e: toml::de::Error| format!("agent config: {}", e.message()))?;
        c.validate()?;
        Ok(c)
    }

    pub fn validate(&self) -> Result<(), String> {
        fn pos(name: &str, v: f32, max: f32) -> Result<(), String> {
            if v.is_finite() && v > 0.0 && v <= max {
                Ok(())
            } else {
                Err(format!("{name} = {v} must be in (0, {max}]"))
            }
        }
        fn unit(name: &str, v: f32) -> Result<(), String> {
            if (0.0..=1.0).contains(&v) {
                Ok(())
            } else {
                Err(format!("{name} = {v} must be in [0, 1]"))
            }
        }
        let m = &self.map;
        if !(16..=4096).contains(&m.size_cells) {
            return Err(format!("map.size_cells = {} must be in 16..=4096", m.size_cells));
        }
        pos("map.resolution_m", m.resolution_m, 1.0)?;
        pos("map.max_range_m", m.max_range_m, 100.0)?;
        if !(m.obstacle_min_height_m < m.obstacle_max_height_m) {
            return Err("map.obstacle_min_height_m must be below map.obstacle_max_height_m".into());
        }
        if !(m.floor_min_height_m < m.floor_max_height_m && m.floor_max_height_m <= m.obstacle_min_height_m) {
            return Err("need map.floor_min_height_m < map.floor_max_height_m <= map.obstacle_min_height_m".into());
        }
        if m.pixel_stride == 0 || m.pixel_stride > 64 {
            return Err(format!("map.pixel_stride = {} must be in 1..=64", m.pixel_stride));
        }
        if m.obstacle_min_points == 0 {
            return Err("map.obstacle_min_points must be ≥ 1".into());
        }
        if m.semantic_categories.is_empty() || m.semantic_categories.len() > 32 {
            return Err(format!("map.semantic_categories has {} entries; need 1..=32", m.semantic_categories.len()));
        }
        let f = &self.frontier;
        if f.min_cluster_cells == 0 {
            return Err("frontier.min_cluster_cells must be ≥ 1".into());
        }
        pos("frontier.max_cluster_radius_m", f.max_cluster_radius_m, 100.0)?;
        if f.replan_interval_steps == 0 {
            return Err("frontier.replan_interval_steps must be ≥ 1".into());
        }
        pos("frontier.reached_distance_m", f.reached_distance_m, 100.0)?;
        if !(f.min_goal_distance_m >= 0.0 && f.blacklist_radius_m >= 0.0) {
            return Err("frontier distances must be ≥ 0".into());
        }
        let p = &self.planner;
        if !(p.inflation_m >= 0.0 && p.inflation_m <= 2.0) {
            return Err(format!("planner.inflation_m = {} must be in [0, 2]", p.inflation_m));
        }
        if p.fmm_order != 1 && p.fmm_order != 2 {
            return Err(format!("planner.fmm_order = {} must be 1 or 2", p.fmm_order));
        }
        if !(1..=50).contains(&p.short_term_ring_cells) {
            return Err("planner.short_term_ring_cells must be in 1..=50".into());
        }
        pos("planner.collision_threshold_m", p.collision_threshold_m, 10.0)?;
        if p.stuck_collisions == 0 || p.no_progress_steps == 0 {
            return Err("planner.stuck_collisions and planner.no_progress_steps must be ≥ 1".into());
        }
        if self.perception.detect_every == 0 {
            return Err("perception.detect_every must be ≥ 1".into());
        }
        let o = &self.perception.oracle;
        for (n, v) in [
            ("p_detect_near", o.p_detect_near),
            ("occlusion_weight", o.occlusion_weight),
            ("p_confusion", o.p_confusion),
            ("p_false_positive", o.p_false_positive),
        ] {
            unit(&format!("perception.oracle.{n}"), v)?;
        }
        pos("perception.oracle.range_scale_m", o.range_scale_m, 1000.0)?;
        pos("perception.oracle.full_fill", o.full_fill, 1.0)?;
        if o.near_m < 0.0 {
            return Err("perception.oracle.near_m must be ≥ 0".into());
        }
        let n = &self.perception.nanodet;
        unit("perception.nanodet.score_threshold", n.score_threshold)?;
        unit("perception.nanodet.nms_iou", n.nms_iou)?;
        pos("perception.nanodet.mask_depth_tolerance_m", n.mask_depth_tolerance_m, 10.0)?;
        let g = &self.goal;
        pos("goal.success_distance_m", g.success_distance_m, 100.0)?;
        if !(g.stop_margin_m >= 0.0 && g.stop_margin_m < g.success_distance_m) {
            return Err("goal.stop_margin_m must be in [0, success_distance_m)".into());
        }
        if g.min_detections == 0 {
            return Err("goal.min_detections must be ≥ 1".into());
        }
        pos("goal.merge_distance_m", g.merge_distance_m, 100.0)?;
        pos("goal.max_candidate_distance_m", g.max_candidate_distance_m, 1000.0)?;
        let k = &g.matcher.keypoints;
        if k.max_keypoints < 8 || k.pyramid_levels == 0 || k.pyramid_levels > 8 {
            return Err("goal.matcher.keypoints: need max_keypoints ≥ 8 and pyramid_levels in 1..=8".into());
        }
        unit("goal.matcher.keypoints.ratio", k.ratio)?;
        pos("goal.matcher.keypoints.ransac_tolerance", k.ransac_tolerance, 1.0)?;
        if k.reject_inliers > k.accept_inliers {
            return Err("goal.matcher.keypoints.reject_inliers must not exceed accept_inliers".into());
        }
        let l = &g.matcher.lightglue;
        if !(8..=2048).contains(&l.max_keypoints) {
            return Err(format!("goal.matcher.lightglue.max_keypoints must be in 8..=2048 (DISK gives at most 2048), got {}", l.max_keypoints));
        }
        unit("goal.matcher.lightglue.min_match_score", l.min_match_score)?;
        pos("goal.matcher.lightglue.ransac_tolerance_px", l.ransac_tolerance_px, 100.0)?;
        pos("goal.matcher.lightglue.verify_distance_m", l.verify_distance_m, 100.0)?;
        if !(0.0..=1000.0).contains(&l.colour_weight) {
            return Err(format!("goal.matcher.lightglue.colour_weight must be in [0, 1000], got {}", l.colour_weight));
        }
        if l.reject_inliers > l.accept_inliers {
            return Err("goal.matcher.lightglue.reject_inliers must not exceed accept_inliers".into());
        }
        for (key, path) in [("disk_model", &l.disk_model), ("lightglue_model", &l.lightglue_model)] {
            if let Some(p) = path.as_ref().filter(|p| !p.is_file()) {
                return Err(format!("goal.matcher.lightglue.{key}: no file at {} (leave it unset for the bundled model)", p.display()));
            }
        }
        if l.max_views_per_candidate == 0 {
            return Err("goal.matcher.lightglue.max_views_per_candidate must be ≥ 1".into());
        }
        if !(l.min_view_change_m >= 0.0 && l.min_view_change_deg >= 0.0) {
            return Err("goal.matcher.lightglue.min_view_change_m and min_view_change_deg must be ≥ 0".into());
        }
        pos("forward_step_m", self.forward_step_m, 10.0)?;
        pos("turn_deg", self.turn_deg, 180.0)?;
        pos("body_radius_m", self.body_radius_m, 5.0)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matcher_settings_are_checked() {
        let mut c = AgentConfig::default();
        assert_eq!(c.goal.matcher.kind, MatcherKind::Lightglue, "LightGlue is the IIN default");
        c.goal.matcher.lightglue.disk_model = Some(PathBuf::from("/nonexistent/disk.onnx"));
        let e = c.validate().unwrap_err();
        assert!(e.contains("goal.matcher.lightglue.disk_model") && e.contains("/nonexistent/disk.onnx"), "{e}");
        let mut c = AgentConfig::default();
        c.goal.matcher.lightglue.reject_inliers = c.goal.matcher.lightglue.accept_inliers + 1;
        assert!(c.validate().unwrap_err().contains("reject_inliers"));
        let t = AgentConfig::from_json(r#"{"goal": {"matcher": {"kind": "keypoints"}}}"#).unwrap().goal.matcher.thresholds();
        assert_eq!((t.accept_inliers, t.reject_inliers, t.reject_after_views), (25, 12, 3));
        assert!(AgentConfig::from_json(r#"{"goal": {"matcher": {"kind": "sift"}}}"#).is_err());
    }

    #[test]
    fn defaults_validate_and_round_trip() {
        let c = AgentConfig::default();
        c.validate().unwrap();
        let j = serde_json::to_string(&c).unwrap();
        assert_eq!(AgentConfig::from_json(&j).unwrap(), c);
        let partial = AgentConfig::from_json(r#"{"planner": {"fmm_order": 1}, "perception": {"kind": "nanodet"}}"#).unwrap();
        assert_eq!(partial.planner.fmm_order, 1);
        assert_eq!(partial.perception.kind, PerceptionKind::Nanodet);
        assert_eq!(partial.map, MapConfig::default());
    }

    #[test]
    fn from_a_profile_table() {
        let t: toml::Table = toml::from_str("seed = 3\n[perception]\nkind = \"nanodet\"\n[goal]\nsuccess_distance_m = 0.5\nstop_margin_m = 0.1\n").unwrap();
        let c = AgentConfig::from_toml_table(&t).unwrap();
        assert_eq!((c.seed, c.perception.kind, c.goal.success_distance_m), (3, PerceptionKind::Nanodet, 0.5));
        assert!(AgentConfig::from_toml_table(&toml::from_str("[goal]\nstop_margin_m = 5.0\n").unwrap()).is_err());
    }

    #[test]
    fn invalid_values_are_refused() {
        assert!(AgentConfig::from_json(r#"{"planner": {"fmm_order": 3}}"#).unwrap_err().contains("fmm_order"));
        assert!(AgentConfig::from_json(r#"{"map": {"resolution_m": 0}}"#).unwrap_err().contains("resolution_m"));
        assert!(AgentConfig::from_json(r#"{"bogus": 1}"#).unwrap_err().contains("bogus"));
    }
}
