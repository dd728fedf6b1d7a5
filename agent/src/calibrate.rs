//! Calibration of an IIN instance matcher's thresholds (`accept_inliers` and `reject_inliers` of
//! `agent.goal.matcher.<kind>`): the matcher scores labelled (goal image, view) pairs that the harness renders
//! from ground truth (`bench::calibration`: views of the goal instance vs views of its same-category
//! look-alikes, inside the instance's box grown by 16 px, each look-alike labelled by kind — another model, the
//! same model in another colour, the same model and colour elsewhere), and [`summarize`] turns the inlier
//! distributions into thresholds: accept = the smallest count that at most `max_fpr` of the negatives reach;
//! reject = the largest count at most `max_fnr` of the positives fall below (capped at accept), and into AUCs
//! overall and per look-alike kind — of the evidence the policy thresholds, and of its parts (geometric inliers,
//! colour) alone. `mcnav calibrate iin-matcher` glues the two.

use crate::perception::matcher::{MatchFeatures, MatchScore, Matcher};
use api::{AgentError, RgbImage};
use serde::Serialize;

/// Look-alike kinds of a negative pair (from the scene's instance attributes `catalog_id` and `color`).
pub const SAME_INSTANCE: &str = "same_instance";
pub const OTHER_MODEL: &str = "other_model";
pub const SAME_MODEL_OTHER_COLOUR: &str = "same_model_other_colour";
pub const SAME_MODEL_SAME_COLOUR: &str = "same_model_same_colour";
/// A look-alike whose model or colour the scene does not record (HM3D).
pub const UNKNOWN: &str = "unknown";

/// One matched (goal image, view) pair.
#[derive(Clone, Debug, Serialize, serde::Deserialize)]
pub struct Pair {
    pub episode: String,
    pub goal_instance: u32,
    pub view_instance: u32,
    pub positive: bool,
    /// [`SAME_INSTANCE`] for positives; a look-alike kind for negatives.
    pub kind: String,
    pub distance_m: f32,
    /// Share of the view's pixels on the instance.
    pub coverage: f32,
    /// Matches and inliers inside the instance's box (the evidence thresholded), and over the whole view.
    pub matches: usize,
    pub inliers: usize,
    pub matches_all: usize,
    pub inliers_all: usize,
    /// Colour similarity of the goal image's centre and the box's core, in [0, 1].
    #[serde(default)]
    pub colour: f32,
    /// What the policy thresholds ([`MatchScore::evidence`]).
    #[serde(default)]
    pub evidence: usize,
}

/// The calibration result.
#[derive(Clone, Debug, Serialize, serde::Deserialize)]
pub struct Calibration {
    /// The matcher's description (method and weights).
    pub matcher: String,
    pub pairs: Vec<Pair>,
    pub positives: usize,
    pub negatives: usize,
    /// Negatives per look-alike kind.
    pub negatives_by_kind: std::collections::BTreeMap<String, usize>,
    /// Thresholds on the evidence (the matcher's `accept_inliers` / `reject_inliers`).
    pub accept_inliers: usize,
    pub reject_inliers: usize,
    /// Shares of positives ≥ accept (TPR) and of negatives ≥ accept (FPR).
    pub tpr_at_accept: f64,
    pub fpr_at_accept: f64,
    /// Share of positives below reject (false rejections per view).
    pub fnr_at_reject: f64,
    /// Area under the ROC of the evidence against every look-alike (0.5: no discrimination).
    pub auc: f64,
    /// Against look-alikes of another model or another colour (`other_model`, `same_model_other_colour`).
    pub auc_distinct: f64,
    /// Against look-alikes of the same model and colour.
    pub auc_identical: f64,
    /// AUC per look-alike kind.
    pub auc_by_kind: std::collections::BTreeMap<String, f64>,
    /// AUC of the in-box inlier count alone (geometry, no colour), against every look-alike, distinct, identical.
    pub auc_inliers: f64,
    pub auc_inliers_distinct: f64,
    pub auc_inliers_identical: f64,
    /// AUC of the whole-view inlier count (the goal image's surroundings matched too), against every look-alike.
    pub auc_whole_view: f64,
    /// AUC of the colour similarity alone (in 1/100 steps), against every look-alike, distinct, identical.
    pub auc_colour: f64,
    pub auc_colour_distinct: f64,
    pub auc_colour_identical: f64,
}

/// Options of [`summarize`].
pub struct Options {
    pub max_fpr: f64,
    pub max_fnr: f64,
}

/// A matcher's features of a goal image (extract once per episode and reuse for its pairs).
pub fn goal_features(m: &mut dyn Matcher, goal: &RgbImage) -> Result<MatchFeatures, AgentError> {
    m.extract(&goal.rgb, goal.width, goal.height)
}

/// Score one pair: matches and verified inliers of the view (inside `region`, and whole) against the goal.
pub fn score_pair(m: &mut dyn Matcher, goal: &MatchFeatures, view: &RgbImage, region: [u32; 4]) -> Result<MatchScore, AgentError> {
    let vf = m.extract(&view.rgb, view.width, view.height)?;
    m.score(goal, &vf, region)
}

/// AUC by pair counting (ties count half); 0.5 when either side is empty.
pub fn auc(pos: &[usize], neg: &[usize]) -> f64 {
    if pos.is_empty() || neg.is_empty() {
        return 0.5;
    }
    let mut a = 0.0;
    for &p in pos {
        for &n in neg {
            a += match p.cmp(&n) {
                std::cmp::Ordering::Greater => 1.0,
                std::cmp::Ordering::Equal => 0.5,
                std::cmp::Ordering::Less => 0.0,
            };
        }
    }
    a / (pos.len() * neg.len()) as f64
}

/// Thresholds from the pairs.
pub fn summarize(pairs: Vec<Pair>, o: &Options) -> Calibration {
    let pos: Vec<usize> = pairs.iter().filter(|p| p.positive).map(|p| p.evidence).collect();
    let neg: Vec<usize> = pairs.iter().filter(|p| !p.positive).map(|p| p.evidence).collect();
    let share = |v: &[usize], f: &dyn Fn(usize) -> bool| if v.is_empty() { 0.0 } else { v.iter().filter(|&&x| f(x)).count() as f64 / v.len() as f64 };
    let max = pos.iter().chain(&neg).copied().max().unwrap_or(0);
    // Accept: the smallest t (≥ 3, the fewest an affine fit needs) with FPR(t) ≤ max_fpr.
    let accept = (3..=max + 1).find(|&t| share(&neg, &|x| x >= t) <= o.max_fpr).unwrap_or(max + 1);
    // Reject: the largest r ≤ accept with FNR(r) = share of positives below r ≤ max_fnr.
    let reject = (0..=accept).rev().find(|&r| share(&pos, &|x| x < r) <= o.max_fnr).unwrap_or(0);
    let neg_of = |kinds: &[&str], f: &dyn Fn(&Pair) -> usize| -> Vec<usize> {
        pairs.iter().filter(|p| !p.positive && kinds.contains(&p.kind.as_str())).map(f).collect()
    };
    let all_kinds = [OTHER_MODEL, SAME_MODEL_OTHER_COLOUR, SAME_MODEL_SAME_COLOUR, UNKNOWN];
    let by_kind = all_kinds
        .iter()
        .filter(|k| pairs.iter().any(|p| !p.positive && p.kind == **k))
        .map(|k| (k.to_string(), auc(&pos, &neg_of(&[k], &|p| p.evidence))))
        .collect();
    let negatives_by_kind = all_kinds.iter().map(|k| (k.to_string(), neg_of(&[k], &|p| p.inliers).len())).filter(|(_, n)| *n > 0).collect();
    let pos_all: Vec<usize> = pairs.iter().filter(|p| p.positive).map(|p| p.inliers_all).collect();
    let pos_inl: Vec<usize> = pairs.iter().filter(|p| p.positive).map(|p| p.inliers).collect();
    let pct = |p: &Pair| (p.colour.clamp(0.0, 1.0) * 100.0).round() as usize;
    let pos_col: Vec<usize> = pairs.iter().filter(|p| p.positive).map(pct).collect();
    Calibration {
        matcher: String::new(),
        auc: auc(&pos, &neg),
        auc_distinct: auc(&pos, &neg_of(&[OTHER_MODEL, SAME_MODEL_OTHER_COLOUR], &|p| p.evidence)),
        auc_identical: auc(&pos, &neg_of(&[SAME_MODEL_SAME_COLOUR], &|p| p.evidence)),
        auc_inliers: auc(&pos_inl, &neg_of(&all_kinds, &|p| p.inliers)),
        auc_inliers_distinct: auc(&pos_inl, &neg_of(&[OTHER_MODEL, SAME_MODEL_OTHER_COLOUR], &|p| p.inliers)),
        auc_inliers_identical: auc(&pos_inl, &neg_of(&[SAME_MODEL_SAME_COLOUR], &|p| p.inliers)),
        auc_by_kind: by_kind,
        auc_whole_view: auc(&pos_all, &neg_of(&all_kinds, &|p| p.inliers_all)),
        auc_colour: auc(&pos_col, &neg_of(&all_kinds, &pct)),
        auc_colour_distinct: auc(&pos_col, &neg_of(&[OTHER_MODEL, SAME_MODEL_OTHER_COLOUR], &pct)),
        auc_colour_identical: auc(&pos_col, &neg_of(&[SAME_MODEL_SAME_COLOUR], &pct)),
        negatives_by_kind,
        positives: pos.len(),
        negatives: neg.len(),
        accept_inliers: accept,
        reject_inliers: reject,
        tpr_at_accept: share(&pos, &|x| x >= accept),
        fpr_at_accept: share(&neg, &|x| x >= accept),
        fnr_at_reject: share(&pos, &|x| x < reject),
        pairs,
    }
}

/// Nearest-rank percentiles of inlier counts, for the report ([`api::math::percentile`]; 0 for none).
pub fn percentiles(v: &[usize], qs: &[f64]) -> Vec<usize> {
    let f: Vec<f64> = v.iter().map(|&x| x as f64).collect();
    qs.iter().map(|&q| api::math::percentile(&f, q).map_or(0, |x| x as usize)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pair(positive: bool, inliers: usize) -> Pair {
        let kind = if positive { SAME_INSTANCE } else { OTHER_MODEL }.to_string();
        Pair {
            episode: String::new(),
            goal_instance: 1,
            view_instance: 1,
            positive,
            kind,
            distance_m: 1.0,
            coverage: 0.1,
            matches: inliers,
            inliers,
            matches_all: 0,
            inliers_all: 0,
            colour: 0.0,
            evidence: inliers,
        }
    }

    #[test]
    fn thresholds_from_separated_and_overlapping_scores() {
        let o = Options { max_fpr: 0.1, max_fnr: 0.2 };
        // Negatives 0..=9, positives 20..=39: accept just above the negatives, reject up to accept.
        let mut pairs: Vec<Pair> = (0..10).map(|i| pair(false, i)).collect();
        pairs.extend((20..40).map(|i| pair(true, i)));
        let c = summarize(pairs, &o);
        assert_eq!(c.accept_inliers, 9, "one negative in ten (9) may pass at max_fpr 0.1");
        assert!(c.fpr_at_accept <= 0.1 && c.tpr_at_accept == 1.0);
        assert_eq!(c.reject_inliers, 9);
        assert_eq!(c.auc, 1.0);
        // Identical distributions: AUC 0.5.
        let pairs: Vec<Pair> = (0..10).flat_map(|i| [pair(false, i), pair(true, i)]).collect();
        let c = summarize(pairs, &o);
        assert!((c.auc - 0.5).abs() < 1e-9, "{}", c.auc);
        assert_eq!(percentiles(&[5, 1, 3, 2, 4], &[0.5, 1.0]), vec![3, 5]);
    }

    #[test]
    fn aucs_are_split_by_look_alike_kind() {
        // Other models score low, identical copies as high as the goal instance itself.
        let mut pairs: Vec<Pair> = (20..30).map(|i| pair(true, i)).collect();
        pairs.extend((0..10).map(|i| pair(false, i)));
        for i in 20..30 {
            let mut p = pair(false, i);
            p.kind = SAME_MODEL_SAME_COLOUR.into();
            p.inliers_all = 1;
            p.inliers = 0;
            pairs.push(p);
        }
        for p in pairs.iter_mut().filter(|p| p.positive) {
            p.inliers_all = 5;
        }
        let c = summarize(pairs, &Options { max_fpr: 0.05, max_fnr: 0.2 });
        assert_eq!(c.auc_distinct, 1.0);
        assert!((c.auc_identical - 0.5).abs() < 1e-9, "{}", c.auc_identical);
        assert!((c.auc - 0.75).abs() < 1e-9, "{}", c.auc);
        assert_eq!(c.auc_by_kind.len(), 2);
        // Geometry alone (the in-box inliers, zero for the copies here) is reported beside the evidence.
        assert_eq!(c.auc_inliers_identical, 1.0);
        assert_eq!(c.negatives_by_kind[OTHER_MODEL], 10);
        // The whole-view counts separate what the box counts cannot.
        assert!(c.auc_whole_view > 0.9, "{}", c.auc_whole_view);
    }
}
