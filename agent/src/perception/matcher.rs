//! IIN instance matching behind one [`Matcher`] trait: is the object in this view's detection box the goal
//! image's instance? Two implementations, picked by `agent.goal.matcher.kind`:
//! - [`LightGlueMatcher`]: DISK keypoints + LightGlue matches ([`super::lightglue`]), verified by a
//!   fundamental-matrix RANSAC ([`super::epipolar`]) — the paper's and UniGoal's matcher;
//! - [`KeypointMatcher`]: FAST + BRIEF + affine RANSAC ([`super::keypoints`]), cheap, kept for comparison.
//!
//! Both score a (goal, view) pair as [`MatchScore`]: matches and inliers of the view's keypoints inside the
//! detection box (the evidence the policy thresholds), of the whole view (the goal image's surroundings matched
//! too), and the colour similarity of the goal image's centre and the box's core ([`super::colour`]), which
//! keypoint geometry cannot supply (one furniture model in another colour matches as well as the goal).

use super::colour::{self, ColourGrid};
use super::epipolar;
use super::keypoints::{self, Gray};
use super::lightglue::{DiskFeatures, DiskLightGlue};
use crate::config::{KeypointConfig, LightGlueConfig, MatcherConfig, MatcherKind};
use api::AgentError;

/// One image's keypoints, as the matcher that extracted them computes them.
#[derive(Clone, Debug)]
pub enum Points {
    Keypoints(keypoints::Features),
    Disk(DiskFeatures),
}

/// One image's features: its keypoints and its colours.
#[derive(Clone, Debug)]
pub struct MatchFeatures {
    pub points: Points,
    pub colours: ColourGrid,
}

impl MatchFeatures {
    /// Number of keypoints.
    pub fn len(&self) -> usize {
        match &self.points {
            Points::Keypoints(f) => f.keypoints.len(),
            Points::Disk(f) => f.len(),
        }
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// The score of a (goal image, view) pair.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct MatchScore {
    /// Matches whose view keypoint lies in the region, and how many of them the geometric model verifies.
    pub matches: usize,
    pub inliers: usize,
    /// Matches and verified inliers over the whole view (the surroundings included).
    pub matches_all: usize,
    pub inliers_all: usize,
    /// Colour histogram intersection of the goal image's centre and the box's core, in [0, 1].
    pub colour: f32,
    /// What the policy thresholds (`accept_inliers`, `reject_inliers`): the keypoint matcher's in-box inliers;
    /// LightGlue's in-box inliers + `colour_weight` × colour.
    pub evidence: usize,
}

/// The pad the policy grows a detection box by (removed again for the box's colour core).
pub const BOX_PAD_PX: u32 = 16;

fn colour_of(goal: &MatchFeatures, view: &MatchFeatures, region: [u32; 4]) -> f32 {
    let g = goal.colours.histogram(goal.colours.centre());
    let v = view.colours.histogram(colour::box_core(region, BOX_PAD_PX));
    colour::similarity(&g, &v)
}

/// An instance matcher.
pub trait Matcher: Send {
    fn kind(&self) -> MatcherKind;
    /// For run records: the method and its weights.
    fn describe(&self) -> String;
    /// Features of an RGB8 image of `w × h` (a goal image once per episode, a view once per frame).
    fn extract(&mut self, rgb: &[u8], w: u32, h: u32) -> Result<MatchFeatures, AgentError>;
    /// Score `view` against `goal`; `region` `[x0, y0, x1, y1]` is the detection box in the view.
    fn score(&mut self, goal: &MatchFeatures, view: &MatchFeatures, region: [u32; 4]) -> Result<MatchScore, AgentError>;
}

/// The matcher the config names (loads the models for `lightglue`).
pub fn build_matcher(cfg: &MatcherConfig) -> Result<Box<dyn Matcher>, AgentError> {
    Ok(match cfg.kind {
        MatcherKind::Keypoints => Box::new(KeypointMatcher { cfg: cfg.keypoints.clone() }),
        MatcherKind::Lightglue => Box::new(LightGlueMatcher::load(&cfg.lightglue)?),
    })
}

fn wrong_kind(what: &str) -> AgentError {
    AgentError(format!("{what} matcher given features another matcher extracted"))
}

fn inside(p: [f32; 2], r: [u32; 4]) -> bool {
    p[0] >= r[0] as f32 && p[1] >= r[1] as f32 && p[0] < r[2] as f32 && p[1] < r[3] as f32
}

/// FAST + BRIEF + affine RANSAC.
pub struct KeypointMatcher {
    pub cfg: KeypointConfig,
}

impl Matcher for KeypointMatcher {
    fn kind(&self) -> MatcherKind {
        MatcherKind::Keypoints
    }
    fn describe(&self) -> String {
        format!("keypoints (FAST-9 + BRIEF, {} keypoints, affine RANSAC)", self.cfg.max_keypoints)
    }
    fn extract(&mut self, rgb: &[u8], w: u32, h: u32) -> Result<MatchFeatures, AgentError> {
        let points = Points::Keypoints(keypoints::extract(&Gray::from_rgb(rgb, w as usize, h as usize), &self.cfg));
        Ok(MatchFeatures { points, colours: ColourGrid::new(rgb, w, h) })
    }
    fn score(&mut self, goal: &MatchFeatures, view: &MatchFeatures, region: [u32; 4]) -> Result<MatchScore, AgentError> {
        let (Points::Keypoints(g), Points::Keypoints(v)) = (&goal.points, &view.points) else { return Err(wrong_kind("keypoints")) };
        let (matches, inliers) = keypoints::match_score(g, v, Some(region), &self.cfg);
        let (matches_all, inliers_all) = keypoints::match_score(g, v, None, &self.cfg);
        Ok(MatchScore { matches, inliers, matches_all, inliers_all, colour: colour_of(goal, view, region), evidence: inliers })
    }
}

/// DISK + LightGlue + fundamental-matrix RANSAC.
pub struct LightGlueMatcher {
    pub cfg: LightGlueConfig,
    models: DiskLightGlue,
}

/// RANSAC iterations at most (stops early at 0.999 confidence) and its seed: deterministic scores.
const RANSAC_ITERATIONS: usize = 2000;
const RANSAC_SEED: u64 = 0;

impl LightGlueMatcher {
    pub fn load(cfg: &LightGlueConfig) -> Result<LightGlueMatcher, AgentError> {
        Ok(LightGlueMatcher { cfg: cfg.clone(), models: DiskLightGlue::load(cfg)? })
    }
    /// The models themselves (DISK features, raw LightGlue matches).
    pub fn models(&mut self) -> &mut DiskLightGlue {
        &mut self.models
    }
}

impl Matcher for LightGlueMatcher {
    fn kind(&self) -> MatcherKind {
        MatcherKind::Lightglue
    }
    fn describe(&self) -> String {
        format!("lightglue ({}, F-matrix RANSAC {} px)", self.models.describe(), self.cfg.ransac_tolerance_px)
    }
    fn extract(&mut self, rgb: &[u8], w: u32, h: u32) -> Result<MatchFeatures, AgentError> {
        Ok(MatchFeatures { points: Points::Disk(self.models.extract(rgb, w, h)?), colours: ColourGrid::new(rgb, w, h) })
    }
    fn score(&mut self, goal: &MatchFeatures, view: &MatchFeatures, region: [u32; 4]) -> Result<MatchScore, AgentError> {
        let (Points::Disk(g), Points::Disk(v)) = (&goal.points, &view.points) else { return Err(wrong_kind("lightglue")) };
        let m = self.models.match_features(g, v)?;
        let tol = self.cfg.ransac_tolerance_px;
        let pa: Vec<[f32; 2]> = m.iter().map(|x| g.keypoints[x.a]).collect();
        let pb: Vec<[f32; 2]> = m.iter().map(|x| v.keypoints[x.b]).collect();
        let all = epipolar::ransac_inliers(&pa, &pb, tol, RANSAC_ITERATIONS, RANSAC_SEED);
        // The box's own geometry: a model fitted to the matches inside it only.
        let in_box: Vec<usize> = (0..m.len()).filter(|&i| inside(pb[i], region)).collect();
        let ba: Vec<[f32; 2]> = in_box.iter().map(|&i| pa[i]).collect();
        let bb: Vec<[f32; 2]> = in_box.iter().map(|&i| pb[i]).collect();
        let boxed = epipolar::ransac_inliers(&ba, &bb, tol, RANSAC_ITERATIONS, RANSAC_SEED);
        let inliers = boxed.iter().filter(|&&x| x).count();
        let colour = colour_of(goal, view, region);
        Ok(MatchScore {
            matches: in_box.len(),
            inliers,
            matches_all: m.len(),
            inliers_all: all.iter().filter(|&&x| x).count(),
            colour,
            evidence: inliers + (self.cfg.colour_weight * colour).round() as usize,
        })
    }
}
