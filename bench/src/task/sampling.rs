//! How the episode generator accepts start positions: habitat's rule for near-straight-line episodes, and an
//! optional target distribution of start distances taken from a reference split.
//!
//! habitat-lab's generator (`habitat/datasets/pointnav/pointnav_generator.py`, `is_compatible_episode`) keeps
//! episodes whose geodesic start distance is in `[1, 30]` m, and an episode whose geodesic/euclidean ratio `r` is
//! below 1.1 only with probability `_ratio_sample_rate(r) = 20 (r − 0.98)²` (0.008 at r = 1, 0.29 at r = 1.1). It
//! rejects starts and targets more than 0.5 m apart in height for PointNav; HM3D's ObjectNav splits do cross
//! floors (8 of the 30 episodes of v1 val_mini), so this generator does not.
//!
//! A [`DistanceTarget`] makes the split's start distances follow a reference split's (HM3D val): each episode
//! first draws a distance bin from the target, then samples starts until one lands in it. A home too small for a
//! bin (no start found in [`TRIES_PER_BIN`] samples) has that bin removed for that goal and the draw is repeated, so
//! each home follows the target over the distances it has.

use super::Dataset;
use rand::Rng;
use serde::{Deserialize, Serialize};
use std::collections::BTreeSet;
use std::path::Path;

/// How often near-straight-line episodes (ratio below the threshold) are kept.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EasyKeep {
    /// habitat-lab's `_ratio_sample_rate`: `20 (r − 0.98)²`.
    Habitat,
    /// A fixed probability.
    Probability(f64),
}

impl EasyKeep {
    /// Probability of keeping an episode of ratio `r` below the threshold.
    pub fn rate(&self, r: f32) -> f64 {
        match self {
            EasyKeep::Habitat => (20.0 * (r as f64 - 0.98).powi(2)).clamp(0.0, 1.0),
            EasyKeep::Probability(p) => p.clamp(0.0, 1.0),
        }
    }

    /// `habitat` or a probability in [0, 1].
    pub fn parse(s: &str) -> Result<EasyKeep, String> {
        if s == "habitat" {
            return Ok(EasyKeep::Habitat);
        }
        match s.parse::<f64>() {
            Ok(p) if (0.0..=1.0).contains(&p) => Ok(EasyKeep::Probability(p)),
            _ => Err(format!("easy-episode keep rate '{s}': expected 'habitat' or a probability in [0, 1]")),
        }
    }
}

/// Samples tried for one distance bin before the bin is given up for that goal.
pub const TRIES_PER_BIN: usize = 80;

/// A target distribution of geodesic start distances over bins of `bin_m` from 0: a reference split's distances,
/// smoothed with a Gaussian kernel of `bandwidth_m` (a val_mini split has 30–50 episodes).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DistanceTarget {
    /// Where the distances came from.
    pub source: String,
    pub episodes: usize,
    pub bin_m: f32,
    pub bandwidth_m: f32,
    /// Probability of each bin (sums to 1).
    pub weights: Vec<f64>,
}

impl DistanceTarget {
    pub fn from_distances(source: &str, d: &[f32], bin_m: f32, bandwidth_m: f32, max_m: f32) -> Result<DistanceTarget, String> {
        let d: Vec<f32> = d.iter().copied().filter(|x| x.is_finite() && *x > 0.0).collect();
        if d.is_empty() {
            return Err(format!("{source}: no finite geodesic distances to take a target from"));
        }
        if !(bin_m > 0.0 && bandwidth_m > 0.0 && max_m > bin_m) {
            return Err(format!("target bins: bin {bin_m} m, bandwidth {bandwidth_m} m, max {max_m} m must be positive, max > bin"));
        }
        let n = (max_m / bin_m).ceil() as usize;
        let mut w = vec![0.0f64; n];
        for (i, wi) in w.iter_mut().enumerate() {
            let c = (i as f32 + 0.5) * bin_m;
            *wi = d.iter().map(|x| (-0.5 * ((c - x) / bandwidth_m).powi(2)).exp() as f64).sum();
        }
        let total: f64 = w.iter().sum();
        for wi in &mut w {
            *wi /= total;
        }
        Ok(DistanceTarget { source: source.to_string(), episodes: d.len(), bin_m, bandwidth_m, weights: w })
    }

    /// The start distances of a Habitat split (`info.geodesic_distance` of each episode), as a target.
    pub fn from_split(path: &Path, max_m: f32) -> Result<DistanceTarget, String> {
        let ds = Dataset::load(path).map_err(|e| e.to_string())?;
        let d: Vec<f32> = ds.episodes.iter().filter_map(|e| e.info.geodesic_distance).map(|x| x as f32).collect();
        if d.len() < ds.episodes.len() {
            return Err(format!("{}: {} of {} episodes have no info.geodesic_distance", path.display(), ds.episodes.len() - d.len(), ds.episodes.len()));
        }
        DistanceTarget::from_distances(&path.display().to_string(), &d, 0.5, 1.0, max_m)
    }

    pub fn bin_range(&self, i: usize) -> (f32, f32) {
        (i as f32 * self.bin_m, (i + 1) as f32 * self.bin_m)
    }

    /// A bin drawn from the target without the `excluded` ones, `None` when nothing is left.
    pub fn draw(&self, rng: &mut impl Rng, excluded: &BTreeSet<usize>) -> Option<usize> {
        let total: f64 = self.weights.iter().enumerate().filter(|(i, _)| !excluded.contains(i)).map(|(_, w)| w).sum();
        if total <= 1e-12 {
            return None;
        }
        let mut u = rng.random_range(0.0..total);
        for (i, w) in self.weights.iter().enumerate() {
            if excluded.contains(&i) {
                continue;
            }
            if u < *w {
                return Some(i);
            }
            u -= w;
        }
        (0..self.weights.len()).rev().find(|i| !excluded.contains(i))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn habitat_keeps_straight_episodes_at_its_ratio_sample_rate() {
        // 0.008 at r = 1 as its docstring says; 0.288 at 1.1 (the docstring's 0.144 is half what the formula gives).
        assert!((EasyKeep::Habitat.rate(1.0) - 0.008).abs() < 1e-6);
        assert!((EasyKeep::Habitat.rate(1.1) - 0.288).abs() < 1e-5);
        assert_eq!(EasyKeep::Probability(0.3).rate(1.0), 0.3);
        assert_eq!(EasyKeep::parse("habitat").unwrap(), EasyKeep::Habitat);
        assert_eq!(EasyKeep::parse("0.25").unwrap(), EasyKeep::Probability(0.25));
        assert!(EasyKeep::parse("1.5").unwrap_err().contains("expected 'habitat' or a probability"));
    }

    #[test]
    fn draws_follow_the_target_and_skip_excluded_bins() {
        let t = DistanceTarget::from_distances("test", &[2.0, 2.2, 6.0], 0.5, 0.3, 10.0).unwrap();
        assert!((t.weights.iter().sum::<f64>() - 1.0).abs() < 1e-9);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let mut near = 0;
        for _ in 0..3000 {
            let b = t.draw(&mut rng, &BTreeSet::new()).unwrap();
            let (lo, hi) = t.bin_range(b);
            assert!(hi <= 10.0 + 1e-6);
            if lo < 4.0 {
                near += 1;
            }
        }
        // Two thirds of the mass is near 2 m.
        assert!((near as f64 / 3000.0 - 2.0 / 3.0).abs() < 0.05, "{near}");
        let far: BTreeSet<usize> = (0..t.weights.len()).filter(|&i| t.bin_range(i).0 >= 4.0).collect();
        for _ in 0..200 {
            assert!(t.bin_range(t.draw(&mut rng, &far).unwrap()).0 < 4.0);
        }
        let all: BTreeSet<usize> = (0..t.weights.len()).collect();
        assert_eq!(t.draw(&mut rng, &all), None);
        assert!(DistanceTarget::from_distances("empty", &[f32::INFINITY], 0.5, 1.0, 10.0).unwrap_err().contains("no finite"));
    }
}
