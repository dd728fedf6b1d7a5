//! 95 % intervals for a run's means: Wilson for the success rate, a seeded percentile bootstrap over episodes for
//! SPL and SoftSPL. One episode is 1/n of SR, so a comparison of agents (or of a nightly run with the last) reads
//! the intervals, not the point values.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// z for a two-sided 95 % interval.
const Z95: f64 = 1.959_963_984_540_054;
/// Bootstrap resamples.
pub const BOOTSTRAP_RESAMPLES: usize = 2000;

/// Wilson score interval of `k` successes in `n` trials (`[0, 0]` for no trials).
pub fn wilson(k: usize, n: usize) -> [f64; 2] {
    if n == 0 {
        return [0.0, 0.0];
    }
    let (n, p) = (n as f64, k as f64 / n as f64);
    let z2 = Z95 * Z95;
    let centre = (p + z2 / (2.0 * n)) / (1.0 + z2 / n);
    let half = Z95 / (1.0 + z2 / n) * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt();
    [(centre - half).max(0.0), (centre + half).min(1.0)]
}

/// Percentile bootstrap interval of the mean of `v` (seeded, so a summary is reproducible).
pub fn bootstrap_mean(v: &[f64], seed: u64) -> [f64; 2] {
    if v.is_empty() {
        return [0.0, 0.0];
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let n = v.len();
    let mut means: Vec<f64> = (0..BOOTSTRAP_RESAMPLES).map(|_| (0..n).map(|_| v[rng.random_range(0..n)]).sum::<f64>() / n as f64).collect();
    means.sort_by(f64::total_cmp);
    let at = |q: f64| means[((q * (means.len() - 1) as f64).round() as usize).min(means.len() - 1)];
    [at(0.025), at(0.975)]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wilson_matches_the_textbook_values() {
        // 10 of 20: 0.299–0.701 (Wilson 1927, as every statistics package gives it).
        let [lo, hi] = wilson(10, 20);
        assert!((lo - 0.2993).abs() < 1e-3 && (hi - 0.7007).abs() < 1e-3, "{lo} {hi}");
        // 0 of 20 still has an upper bound; 20 of 20 a lower one.
        assert_eq!(wilson(0, 20)[0], 0.0);
        assert!((wilson(0, 20)[1] - 0.1611).abs() < 1e-3);
        assert!((wilson(20, 20)[0] - 0.8389).abs() < 1e-3);
        assert_eq!(wilson(0, 0), [0.0, 0.0]);
    }

    #[test]
    fn bootstrap_brackets_the_mean_and_narrows_with_more_episodes() {
        let small: Vec<f64> = (0..20).map(|i| (i % 4) as f64 / 3.0).collect();
        let big: Vec<f64> = (0..400).map(|i| (i % 4) as f64 / 3.0).collect();
        let mean = 0.5;
        let [a, b] = bootstrap_mean(&small, 0);
        let [c, d] = bootstrap_mean(&big, 0);
        assert!(a < mean && mean < b && c < mean && mean < d);
        assert!(d - c < (b - a) / 2.0, "{a} {b} vs {c} {d}");
        assert_eq!(bootstrap_mean(&small, 0), bootstrap_mean(&small, 0));
        assert_eq!(bootstrap_mean(&[0.3], 1), [0.3, 0.3]);
    }
}
