//! Calibration of the IIN keypoint thresholds ([`KeypointConfig::accept_inliers`] and `reject_inliers`): the
//! matcher scores labelled (goal image, view) pairs that the harness renders from ground truth
//! (`bench::calibration`: views of the goal instance vs views of its same-category look-alikes, inside the
//! instance's box grown by 16 px), and [`summarize`] turns the inlier distributions into thresholds:
//! accept = the smallest count that at most `max_fpr` of the negatives reach; reject = the largest count at most
//! `max_fnr` of the positives fall below (capped at accept). `mcnav calibrate iin-keypoints` glues the two.

use crate::config::KeypointConfig;
use crate::perception::keypoints::{self, Features, Gray};
use api::RgbImage;
use serde::Serialize;

/// One matched (goal image, view) pair.
#[derive(Clone, Debug, Serialize, serde::Deserialize)]
pub struct Pair {
    pub episode: String,
    pub goal_instance: u32,
    pub view_instance: u32,
    pub positive: bool,
    pub distance_m: f32,
    /// Share of the view's pixels on the instance.
    pub coverage: f32,
    pub matches: usize,
    pub inliers: usize,
}

/// The calibration result.
#[derive(Clone, Debug, Serialize, serde::Deserialize)]
pub struct Calibration {
    pub pairs: Vec<Pair>,
    pub positives: usize,
    pub negatives: usize,
    pub accept_inliers: usize,
    pub reject_inliers: usize,
    /// Shares of positives ≥ accept (TPR) and of negatives ≥ accept (FPR).
    pub tpr_at_accept: f64,
    pub fpr_at_accept: f64,
    /// Share of positives below reject (false rejections per view).
    pub fnr_at_reject: f64,
    /// Area under the ROC of the inlier count (0.5: no discrimination).
    pub auc: f64,
}

/// Options of [`summarize`].
pub struct Options {
    pub keypoints: KeypointConfig,
    pub max_fpr: f64,
    pub max_fnr: f64,
}

/// Keypoint features of a goal image (extract once per episode and reuse for its pairs).
pub fn goal_features(goal: &RgbImage, cfg: &KeypointConfig) -> Features {
    keypoints::extract(&Gray::from_rgb(&goal.rgb, goal.width as usize, goal.height as usize), cfg)
}

/// Score one pair: the keypoint matches and RANSAC inliers of the view inside `region` against the goal.
pub fn score_pair(goal: &Features, view: &RgbImage, region: [u32; 4], cfg: &KeypointConfig) -> (usize, usize) {
    let vf = keypoints::extract(&Gray::from_rgb(&view.rgb, view.width as usize, view.height as usize), cfg);
    keypoints::match_score(goal, &vf, Some(region), cfg)
}

/// Thresholds from the pairs.
pub fn summarize(pairs: Vec<Pair>, o: &Options) -> Calibration {
    let pos: Vec<usize> = pairs.iter().filter(|p| p.positive).map(|p| p.inliers).collect();
    let neg: Vec<usize> = pairs.iter().filter(|p| !p.positive).map(|p| p.inliers).collect();
    let share = |v: &[usize], f: &dyn Fn(usize) -> bool| if v.is_empty() { 0.0 } else { v.iter().filter(|&&x| f(x)).count() as f64 / v.len() as f64 };
    let max = pos.iter().chain(&neg).copied().max().unwrap_or(0);
    // Accept: the smallest t (≥ 3, the fewest an affine fit needs) with FPR(t) ≤ max_fpr.
    let accept = (3..=max + 1).find(|&t| share(&neg, &|x| x >= t) <= o.max_fpr).unwrap_or(max + 1);
    // Reject: the largest r ≤ accept with FNR(r) = share of positives below r ≤ max_fnr.
    let reject = (0..=accept).rev().find(|&r| share(&pos, &|x| x < r) <= o.max_fnr).unwrap_or(0);
    // AUC by pair counting (ties count half).
    let mut auc = 0.0;
    for &p in &pos {
        for &n in &neg {
            auc += if p > n {
                1.0
            } else if p == n {
                0.5
            } else {
                0.0
            };
        }
    }
    let auc = if pos.is_empty() || neg.is_empty() { 0.5 } else { auc / (pos.len() * neg.len()) as f64 };
    Calibration {
        positives: pos.len(),
        negatives: neg.len(),
        accept_inliers: accept,
        reject_inliers: reject,
        tpr_at_accept: share(&pos, &|x| x >= accept),
        fpr_at_accept: share(&neg, &|x| x >= accept),
        fnr_at_reject: share(&pos, &|x| x < reject),
        auc,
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
        Pair { episode: String::new(), goal_instance: 1, view_instance: 1, positive, distance_m: 1.0, coverage: 0.1, matches: inliers, inliers }
    }

    #[test]
    fn thresholds_from_separated_and_overlapping_scores() {
        let o = Options { keypoints: KeypointConfig::default(), max_fpr: 0.1, max_fnr: 0.2 };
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
}
