//! Geometric verification of point matches between two views of a 3-D scene: a fundamental matrix fitted by
//! RANSAC over normalised 8-point samples (Hartley), inliers by OpenCV's `FM_RANSAC` rule — a match is an inlier
//! when its distance to the epipolar line in *both* images is at most `tol_px`. Used by the DISK + LightGlue
//! matcher ([`super::lightglue`]) the way the reference (`cv2.findFundamentalMat(FM_RANSAC, 1 px, 0.999)`) does.
//!
//! With fewer than 8 matches no model exists and nothing is an inlier; with few more than 8 a fit to chance
//! correspondences is easy, so small counts are weak evidence (the matcher's thresholds are calibrated).

use nalgebra::{Matrix3, SMatrix, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The smallest sample of the 8-point algorithm.
pub const MIN_MATCHES: usize = 8;

/// Hartley normalisation of a point set: centroid to the origin, mean distance √2.
fn normaliser(p: &[[f64; 2]]) -> Matrix3<f64> {
    let n = p.len().max(1) as f64;
    let (cx, cy) = p.iter().fold((0.0, 0.0), |a, q| (a.0 + q[0], a.1 + q[1]));
    let (cx, cy) = (cx / n, cy / n);
    let d = p.iter().map(|q| ((q[0] - cx).powi(2) + (q[1] - cy).powi(2)).sqrt()).sum::<f64>() / n;
    let s = if d > 1e-12 { std::f64::consts::SQRT_2 / d } else { 1.0 };
    Matrix3::new(s, 0.0, -s * cx, 0.0, s, -s * cy, 0.0, 0.0, 1.0)
}

/// Normalised 8-point fundamental matrix from `a[k] ↔ b[k]` (at least 8), rank 2 enforced; `x_bᵀ F x_a = 0`.
pub fn eight_point(a: &[[f64; 2]], b: &[[f64; 2]]) -> Option<Matrix3<f64>> {
    if a.len() < MIN_MATCHES || a.len() != b.len() {
        return None;
    }
    let (ta, tb) = (normaliser(a), normaliser(b));
    // Normal equations AᵀA of the linear system (9 × 9); its least eigenvector is F's entries.
    let mut ata = SMatrix::<f64, 9, 9>::zeros();
    for (p, q) in a.iter().zip(b) {
        let x = ta * Vector3::new(p[0], p[1], 1.0);
        let y = tb * Vector3::new(q[0], q[1], 1.0);
        let row = [y[0] * x[0], y[0] * x[1], y[0], y[1] * x[0], y[1] * x[1], y[1], x[0], x[1], 1.0];
        for i in 0..9 {
            for j in 0..9 {
                ata[(i, j)] += row[i] * row[j];
            }
        }
    }
    let eig = ata.symmetric_eigen();
    let k = (0..9).min_by(|&i, &j| eig.eigenvalues[i].total_cmp(&eig.eigenvalues[j]))?;
    let f = eig.eigenvectors.column(k);
    let fm = Matrix3::new(f[0], f[1], f[2], f[3], f[4], f[5], f[6], f[7], f[8]);
    // Rank 2: zero the smallest singular value.
    let svd = fm.svd(true, true);
    let (u, vt) = (svd.u?, svd.v_t?);
    let mut s = svd.singular_values;
    let m = (0..3).min_by(|&i, &j| s[i].total_cmp(&s[j]))?;
    s[m] = 0.0;
    let f2 = u * Matrix3::from_diagonal(&s) * vt;
    let f = tb.transpose() * f2 * ta;
    let norm = f.norm();
    (norm.is_finite() && norm > 1e-15).then(|| f / norm)
}

/// Squared distances of `q` to the epipolar line of `p` in image b and of `p` to that of `q` in image a; the
/// larger one (OpenCV's `FM_RANSAC` error).
fn epipolar_error2(f: &Matrix3<f64>, p: [f64; 2], q: [f64; 2]) -> f64 {
    let x = Vector3::new(p[0], p[1], 1.0);
    let y = Vector3::new(q[0], q[1], 1.0);
    let l2 = f * x; // line in b
    let l1 = f.transpose() * y; // line in a
    let s = y.dot(&l2);
    let d2 = s * s / (l2[0] * l2[0] + l2[1] * l2[1]).max(1e-300);
    let d1 = s * s / (l1[0] * l1[0] + l1[1] * l1[1]).max(1e-300);
    d1.max(d2)
}

/// RANSAC fundamental-matrix fit: the inlier flags of the best model (all false with fewer than 8 matches or
/// no model). `iterations` samples at most, stopping early at confidence 0.999; seeded, so deterministic.
pub fn ransac_inliers(a: &[[f32; 2]], b: &[[f32; 2]], tol_px: f32, iterations: usize, seed: u64) -> Vec<bool> {
    let n = a.len().min(b.len());
    let mut best = vec![false; n];
    if n < MIN_MATCHES {
        return best;
    }
    let pa: Vec<[f64; 2]> = a[..n].iter().map(|p| [p[0] as f64, p[1] as f64]).collect();
    let pb: Vec<[f64; 2]> = b[..n].iter().map(|p| [p[0] as f64, p[1] as f64]).collect();
    let tol2 = (tol_px as f64).powi(2);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut best_count = 0usize;
    let mut needed = iterations;
    let mut it = 0;
    let mut sample = [0usize; MIN_MATCHES];
    while it < needed.min(iterations) {
        it += 1;
        // Eight distinct indices.
        let mut k = 0;
        while k < MIN_MATCHES {
            let i = rng.random_range(0..n);
            if !sample[..k].contains(&i) {
                sample[k] = i;
                k += 1;
            }
        }
        let sa: Vec<[f64; 2]> = sample.iter().map(|&i| pa[i]).collect();
        let sb: Vec<[f64; 2]> = sample.iter().map(|&i| pb[i]).collect();
        let Some(f) = eight_point(&sa, &sb) else { continue };
        let flags: Vec<bool> = (0..n).map(|i| epipolar_error2(&f, pa[i], pb[i]) <= tol2).collect();
        let count = flags.iter().filter(|&&x| x).count();
        if count > best_count {
            best_count = count;
            best = flags;
            // Samples needed for 0.999 confidence at this inlier ratio.
            let w = (count as f64 / n as f64).powi(MIN_MATCHES as i32);
            if w >= 1.0 - 1e-12 {
                break;
            }
            let k = (1.0f64 - 0.999).ln() / (1.0 - w).ln();
            if k.is_finite() && k >= 0.0 {
                needed = (k.ceil() as usize).max(it);
            }
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two pinhole cameras looking at random 3-D points: the projections satisfy one epipolar geometry.
    fn two_views(n: usize, seed: u64) -> (Vec<[f32; 2]>, Vec<[f32; 2]>) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let (f, cx, cy) = (400.0f64, 320.0, 240.0);
        let (th, t) = (0.2f64, [0.6f64, 0.05, 0.1]);
        let (s, c) = th.sin_cos();
        let mut a = Vec::new();
        let mut b = Vec::new();
        for _ in 0..n {
            let p = [rng.random_range(-2.0..2.0), rng.random_range(-1.5..1.5), rng.random_range(3.0..8.0)];
            a.push([(f * p[0] / p[2] + cx) as f32, (f * p[1] / p[2] + cy) as f32]);
            // Camera b: rotated about y by th, then shifted.
            let q = [c * p[0] + s * p[2] + t[0], p[1] + t[1], -s * p[0] + c * p[2] + t[2]];
            b.push([(f * q[0] / q[2] + cx) as f32, (f * q[1] / q[2] + cy) as f32]);
        }
        (a, b)
    }

    #[test]
    fn true_correspondences_are_inliers_and_random_ones_are_not() {
        let (a, mut b) = two_views(60, 1);
        // 20 outliers: b points replaced by random pixels.
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        for p in b.iter_mut().skip(40) {
            *p = [rng.random_range(0.0..640.0), rng.random_range(0.0..480.0)];
        }
        let flags = ransac_inliers(&a, &b, 1.0, 2000, 3);
        let true_in = flags[..40].iter().filter(|&&x| x).count();
        let false_in = flags[40..].iter().filter(|&&x| x).count();
        assert!(true_in >= 38, "{true_in} of 40 true matches are inliers");
        assert!(false_in <= 3, "{false_in} of 20 random matches are inliers");
        // Same seed, same answer.
        assert_eq!(flags, ransac_inliers(&a, &b, 1.0, 2000, 3));
    }

    #[test]
    fn fewer_than_eight_matches_give_no_inliers() {
        let (a, b) = two_views(7, 2);
        assert!(ransac_inliers(&a, &b, 1.0, 100, 1).iter().all(|&x| !x));
        assert!(eight_point(&[[0.0, 0.0]; 3], &[[0.0, 0.0]; 3]).is_none());
    }
}
