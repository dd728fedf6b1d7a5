//! IIN goal matching by keypoints: an ORB-style pipeline written here (the paper uses LightGlue; this is the
//! offline stand-in).
//!
//! - FAST-9 corners (threshold `fast_threshold`, score = sum of the circle's excess contrast, 3×3 non-maximum
//!   suppression) on a 1/1.4-scale pyramid, the strongest `max_keypoints` kept with per-level quotas;
//! - orientation by the intensity centroid in a radius-15 disk;
//! - 256-bit steered BRIEF on a 5×5 box-smoothed image, with a fixed seeded Gaussian pattern in a radius-13
//!   disk;
//! - brute-force Hamming matching with Lowe's ratio test, a distance cap and a mutual-best check;
//! - geometric verification: RANSAC over 2-D affine maps (3-point samples, non-degenerate, orientation
//!   preserving, scale in [1/8, 8]); the score is the inlier count.
//!
//! Acceptance thresholds on the inlier count live in [`KeypointConfig`].

use crate::config::KeypointConfig;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::sync::OnceLock;

/// An 8-bit grey image.
#[derive(Clone, Debug)]
pub struct Gray {
    pub w: usize,
    pub h: usize,
    pub px: Vec<u8>,
}

impl Gray {
    pub fn from_rgb(rgb: &[u8], w: usize, h: usize) -> Gray {
        let px = rgb.chunks_exact(3).take(w * h).map(|p| ((77 * p[0] as u32 + 150 * p[1] as u32 + 29 * p[2] as u32) >> 8) as u8).collect();
        Gray { w, h, px }
    }
    #[inline]
    fn at(&self, x: usize, y: usize) -> u8 {
        self.px[y * self.w + x]
    }
    /// Bilinear downscale by `f` (> 1).
    pub fn downscale(&self, f: f32) -> Gray {
        let w = ((self.w as f32 / f).round() as usize).max(1);
        let h = ((self.h as f32 / f).round() as usize).max(1);
        let mut px = vec![0u8; w * h];
        for y in 0..h {
            let fy = ((y as f32 + 0.5) * f - 0.5).clamp(0.0, (self.h - 1) as f32);
            let y0 = fy as usize;
            let y1 = (y0 + 1).min(self.h - 1);
            let ty = fy - y0 as f32;
            for x in 0..w {
                let fx = ((x as f32 + 0.5) * f - 0.5).clamp(0.0, (self.w - 1) as f32);
                let x0 = fx as usize;
                let x1 = (x0 + 1).min(self.w - 1);
                let tx = fx - x0 as f32;
                let v = (self.at(x0, y0) as f32 * (1.0 - tx) + self.at(x1, y0) as f32 * tx) * (1.0 - ty)
                    + (self.at(x0, y1) as f32 * (1.0 - tx) + self.at(x1, y1) as f32 * tx) * ty;
                px[y * w + x] = v.round() as u8;
            }
        }
        Gray { w, h, px }
    }
    /// 5×5 box blur (edges clamped) via an integral image.
    fn box5(&self) -> Gray {
        let (w, h) = (self.w, self.h);
        let mut ii = vec![0u32; (w + 1) * (h + 1)];
        for y in 0..h {
            let mut row = 0u32;
            for x in 0..w {
                row += self.at(x, y) as u32;
                ii[(y + 1) * (w + 1) + x + 1] = ii[y * (w + 1) + x + 1] + row;
            }
        }
        let mut px = vec![0u8; w * h];
        for y in 0..h {
            let (y0, y1) = (y.saturating_sub(2), (y + 3).min(h));
            for x in 0..w {
                let (x0, x1) = (x.saturating_sub(2), (x + 3).min(w));
                let s = ii[y1 * (w + 1) + x1] + ii[y0 * (w + 1) + x0] - ii[y0 * (w + 1) + x1] - ii[y1 * (w + 1) + x0];
                px[y * w + x] = (s / ((y1 - y0) * (x1 - x0)) as u32) as u8;
            }
        }
        Gray { w, h, px }
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Keypoint {
    /// Position in level-0 (full image) pixels.
    pub x: f32,
    pub y: f32,
    pub level: u8,
    pub score: f32,
    pub angle: f32,
}

pub type Descriptor = [u64; 4];

#[derive(Clone, Debug, Default)]
pub struct Features {
    pub width: usize,
    pub height: usize,
    pub keypoints: Vec<Keypoint>,
    pub descriptors: Vec<Descriptor>,
}

const CIRCLE: [(i32, i32); 16] =
    [(0, -3), (1, -3), (2, -2), (3, -1), (3, 0), (3, 1), (2, 2), (1, 3), (0, 3), (-1, 3), (-2, 2), (-3, 1), (-3, 0), (-3, -1), (-2, -2), (-1, -3)];
const BORDER: usize = 16;
const SCALE: f32 = 1.4;

fn pattern() -> &'static [[(f32, f32); 2]; 256] {
    static P: OnceLock<[[(f32, f32); 2]; 256]> = OnceLock::new();
    P.get_or_init(|| {
        let mut rng = ChaCha8Rng::seed_from_u64(0x0b_e1ef);
        let mut p = [[(0.0, 0.0); 2]; 256];
        let mut gauss = || loop {
            // Box–Muller, σ = 31/5, inside the radius-13 disk.
            let (u1, u2): (f32, f32) = (rng.random::<f32>().max(1e-7), rng.random());
            let r = (-2.0 * u1.ln()).sqrt() * 6.2;
            let (x, y) = (r * (std::f32::consts::TAU * u2).cos(), r * (std::f32::consts::TAU * u2).sin());
            if x * x + y * y <= 13.0 * 13.0 {
                return (x, y);
            }
        };
        for pair in p.iter_mut() {
            *pair = [gauss(), gauss()];
        }
        p
    })
}

/// FAST-9 corners of one image with their scores (after 3×3 non-maximum suppression).
pub fn fast9(img: &Gray, threshold: u8) -> Vec<(usize, usize, f32)> {
    let (w, h) = (img.w, img.h);
    if w <= 2 * BORDER || h <= 2 * BORDER {
        return Vec::new();
    }
    let t = threshold as i32;
    let offs: Vec<isize> = CIRCLE.iter().map(|&(dx, dy)| dy as isize * w as isize + dx as isize).collect();
    let mut score = vec![0f32; w * h];
    let mut cands = Vec::new();
    for y in BORDER..h - BORDER {
        for x in BORDER..w - BORDER {
            let i = y * w + x;
            let p = img.px[i] as i32;
            let v = |k: usize| img.px[(i as isize + offs[k]) as usize] as i32;
            // Quick rejection: an arc of 9 covers ≥ 2 of the 4 compass points.
            let (a, b, c, d) = (v(0), v(4), v(8), v(12));
            let bright = (a > p + t) as u8 + (b > p + t) as u8 + (c > p + t) as u8 + (d > p + t) as u8;
            let dark = (a < p - t) as u8 + (b < p - t) as u8 + (c < p - t) as u8 + (d < p - t) as u8;
            if bright < 2 && dark < 2 {
                continue;
            }
            let mut bm = 0u32;
            let mut dm = 0u32;
            let mut s = 0i32;
            for k in 0..16 {
                let q = v(k);
                if q > p + t {
                    bm |= 1 << k;
                    s += q - p - t;
                } else if q < p - t {
                    dm |= 1 << k;
                    s += p - t - q;
                }
            }
            let arc = |m: u32| {
                let mm = m | (m << 16);
                let mut run = 0;
                for k in 0..32 {
                    if mm & (1 << k) != 0 {
                        run += 1;
                        if run >= 9 {
                            return true;
                        }
                    } else {
                        run = 0;
                    }
                }
                false
            };
            if arc(bm) || arc(dm) {
                score[i] = s as f32;
                cands.push(i);
            }
        }
    }
    cands
        .into_iter()
        .filter(|&i| {
            let s = score[i];
            [i - w - 1, i - w, i - w + 1, i - 1, i + 1, i + w - 1, i + w, i + w + 1].iter().all(|&j| score[j] < s || (score[j] == s && j > i))
        })
        .map(|i| (i % w, i / w, score[i]))
        .collect()
}

fn orientation(img: &Gray, x: usize, y: usize) -> f32 {
    let (mut m10, mut m01) = (0i64, 0i64);
    for dy in -15i32..=15 {
        let span = ((225 - dy * dy) as f32).sqrt() as i32;
        for dx in -span..=span {
            let v = img.at((x as i32 + dx) as usize, (y as i32 + dy) as usize) as i64;
            m10 += dx as i64 * v;
            m01 += dy as i64 * v;
        }
    }
    (m01 as f32).atan2(m10 as f32)
}

fn describe(smooth: &Gray, x: usize, y: usize, angle: f32) -> Descriptor {
    let (s, c) = angle.sin_cos();
    let mut d = [0u64; 4];
    for (k, pair) in pattern().iter().enumerate() {
        let sample = |(px, py): (f32, f32)| {
            let rx = (c * px - s * py).round() as i32;
            let ry = (s * px + c * py).round() as i32;
            smooth.at((x as i32 + rx) as usize, (y as i32 + ry) as usize)
        };
        if sample(pair[0]) < sample(pair[1]) {
            d[k / 64] |= 1 << (k % 64);
        }
    }
    d
}

/// Keypoints and descriptors of a grey image.
pub fn extract(img: &Gray, cfg: &KeypointConfig) -> Features {
    let mut feats = Features { width: img.w, height: img.h, ..Default::default() };
    let levels = cfg.pyramid_levels.max(1);
    let weights: Vec<f32> = (0..levels).map(|l| SCALE.powi(-2 * l as i32)).collect();
    let wsum: f32 = weights.iter().sum();
    let mut level_img = img.clone();
    for (l, &wt) in weights.iter().enumerate() {
        let scale = SCALE.powi(l as i32);
        if l > 0 {
            level_img = img.downscale(scale);
        }
        let quota = ((cfg.max_keypoints as f32 * wt / wsum).ceil() as usize).max(1);
        let mut corners = fast9(&level_img, cfg.fast_threshold);
        corners.sort_by(|a, b| b.2.total_cmp(&a.2));
        corners.truncate(quota);
        if corners.is_empty() {
            continue;
        }
        let smooth = level_img.box5();
        for (x, y, sc) in corners {
            let angle = orientation(&level_img, x, y);
            feats.keypoints.push(Keypoint { x: (x as f32 + 0.5) * scale - 0.5, y: (y as f32 + 0.5) * scale - 0.5, level: l as u8, score: sc, angle });
            feats.descriptors.push(describe(&smooth, x, y, angle));
        }
    }
    feats
}

#[inline]
fn hamming(a: &Descriptor, b: &Descriptor) -> u32 {
    (a[0] ^ b[0]).count_ones() + (a[1] ^ b[1]).count_ones() + (a[2] ^ b[2]).count_ones() + (a[3] ^ b[3]).count_ones()
}

/// Matches `(i in a, j in b)`: ratio test, distance cap, mutual best. `region` restricts `b`'s keypoints to a
/// pixel box `[x0, y0, x1, y1]`.
pub fn match_features(a: &Features, b: &Features, region: Option<[u32; 4]>, cfg: &KeypointConfig) -> Vec<(usize, usize)> {
    let bidx: Vec<usize> = (0..b.keypoints.len())
        .filter(|&j| {
            region.is_none_or(|[x0, y0, x1, y1]| {
                let k = &b.keypoints[j];
                k.x >= x0 as f32 && k.x < x1 as f32 && k.y >= y0 as f32 && k.y < y1 as f32
            })
        })
        .collect();
    if bidx.len() < 2 || a.keypoints.len() < 2 {
        return Vec::new();
    }
    // Best of b for each a (with the ratio test), and best of a for each b (for the mutual check).
    let mut best_b_for_a = vec![(u32::MAX, usize::MAX, u32::MAX); a.descriptors.len()];
    let mut best_a_for_b = vec![(u32::MAX, usize::MAX); bidx.len()];
    for (i, da) in a.descriptors.iter().enumerate() {
        let (mut d1, mut j1, mut d2) = (u32::MAX, usize::MAX, u32::MAX);
        for (jj, &j) in bidx.iter().enumerate() {
            let d = hamming(da, &b.descriptors[j]);
            if d < d1 {
                d2 = d1;
                d1 = d;
                j1 = jj;
            } else if d < d2 {
                d2 = d;
            }
            if d < best_a_for_b[jj].0 {
                best_a_for_b[jj] = (d, i);
            }
        }
        best_b_for_a[i] = (d1, j1, d2);
    }
    let mut out = Vec::new();
    for (i, &(d1, jj, d2)) in best_b_for_a.iter().enumerate() {
        if jj == usize::MAX || d1 > cfg.max_hamming || (d1 as f32) > cfg.ratio * d2 as f32 {
            continue;
        }
        if best_a_for_b[jj].1 == i {
            out.push((i, bidx[jj]));
        }
    }
    out
}

/// Solve the affine map taking `p[k]` to `q[k]` (k = 0..3): `[a b tx; c d ty]`.
fn affine3(p: [(f32, f32); 3], q: [(f32, f32); 3]) -> Option<[f32; 6]> {
    let (x1, y1) = (p[1].0 - p[0].0, p[1].1 - p[0].1);
    let (x2, y2) = (p[2].0 - p[0].0, p[2].1 - p[0].1);
    let det = x1 * y2 - x2 * y1;
    if det.abs() < 25.0 {
        return None; // (near-)collinear sample
    }
    let (u1, v1) = (q[1].0 - q[0].0, q[1].1 - q[0].1);
    let (u2, v2) = (q[2].0 - q[0].0, q[2].1 - q[0].1);
    let a = (u1 * y2 - u2 * y1) / det;
    let b = (x1 * u2 - x2 * u1) / det;
    let c = (v1 * y2 - v2 * y1) / det;
    let d = (x1 * v2 - x2 * v1) / det;
    let jac = a * d - b * c;
    if !(1.0 / 64.0..=64.0).contains(&jac) {
        return None; // reflection, collapse or absurd scale
    }
    let tx = q[0].0 - a * p[0].0 - b * p[0].1;
    let ty = q[0].1 - c * p[0].0 - d * p[0].1;
    Some([a, b, tx, c, d, ty])
}

/// RANSAC affine verification: the largest number of matches consistent with one affine map within `tol_px`.
pub fn verify_affine(a: &Features, b: &Features, matches: &[(usize, usize)], tol_px: f32, iterations: usize, seed: u64) -> usize {
    if matches.len() < 3 {
        return 0;
    }
    let pa: Vec<(f32, f32)> = matches.iter().map(|&(i, _)| (a.keypoints[i].x, a.keypoints[i].y)).collect();
    let pb: Vec<(f32, f32)> = matches.iter().map(|&(_, j)| (b.keypoints[j].x, b.keypoints[j].y)).collect();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let n = matches.len();
    let tol2 = tol_px * tol_px;
    let mut best = 0;
    for _ in 0..iterations {
        let i0 = rng.random_range(0..n);
        let i1 = rng.random_range(0..n);
        let i2 = rng.random_range(0..n);
        if i0 == i1 || i1 == i2 || i0 == i2 {
            continue;
        }
        let Some(m) = affine3([pa[i0], pa[i1], pa[i2]], [pb[i0], pb[i1], pb[i2]]) else { continue };
        let inl = (0..n)
            .filter(|&k| {
                let (x, y) = pa[k];
                let (u, v) = (m[0] * x + m[1] * y + m[2], m[3] * x + m[4] * y + m[5]);
                (u - pb[k].0).powi(2) + (v - pb[k].1).powi(2) <= tol2
            })
            .count();
        best = best.max(inl);
    }
    best
}

/// Match score between a goal image's features and a view's: `(tentative matches, verified inliers)`.
pub fn match_score(goal: &Features, view: &Features, region: Option<[u32; 4]>, cfg: &KeypointConfig) -> (usize, usize) {
    let m = match_features(goal, view, region, cfg);
    let tol = cfg.ransac_tolerance * view.width as f32;
    let inl = verify_affine(goal, view, &m, tol, 300, 7);
    (m.len(), inl)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A textured test image: random rectangles of random grey on a noisy background.
    fn texture(w: usize, h: usize, seed: u64) -> Gray {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut px = vec![0u8; w * h];
        for p in px.iter_mut() {
            *p = rng.random_range(100..130);
        }
        for _ in 0..120 {
            let (x0, y0) = (rng.random_range(0..w), rng.random_range(0..h));
            let (bw, bh) = (rng.random_range(4..40), rng.random_range(4..40));
            let v: u8 = rng.random();
            for y in y0..(y0 + bh).min(h) {
                for x in x0..(x0 + bw).min(w) {
                    px[y * w + x] = v;
                }
            }
        }
        Gray { w, h, px }
    }

    /// Warp by a similarity (scale s, rotation th about the centre, shift), nearest neighbour.
    fn warp(src: &Gray, s: f32, th: f32, shift: (f32, f32)) -> Gray {
        let (w, h) = (src.w, src.h);
        let (cx, cy) = (w as f32 / 2.0, h as f32 / 2.0);
        let (sn, cs) = th.sin_cos();
        let mut px = vec![115u8; w * h];
        for y in 0..h {
            for x in 0..w {
                // Inverse map: dst → src.
                let (dx, dy) = (x as f32 - cx - shift.0, y as f32 - cy - shift.1);
                let (sx, sy) = ((cs * dx + sn * dy) / s + cx, (-sn * dx + cs * dy) / s + cy);
                if sx >= 0.0 && sy >= 0.0 && (sx as usize) < w && (sy as usize) < h {
                    px[y * w + x] = src.at(sx as usize, sy as usize);
                }
            }
        }
        Gray { w, h, px }
    }

    #[test]
    fn same_scene_under_similarity_matches_different_scene_does_not() {
        let cfg = KeypointConfig::default();
        let a = texture(320, 240, 1);
        let b = warp(&a, 0.85, 0.15, (10.0, -6.0));
        let c = texture(320, 240, 2);
        let fa = extract(&a, &cfg);
        let fb = extract(&b, &cfg);
        let fc = extract(&c, &cfg);
        assert!(fa.keypoints.len() > 100, "{} keypoints", fa.keypoints.len());
        let (_, same) = match_score(&fa, &fb, None, &cfg);
        let (_, diff) = match_score(&fa, &fc, None, &cfg);
        eprintln!("keypoints {}/{}/{}; inliers: same scene {same}, different scene {diff}", fa.keypoints.len(), fb.keypoints.len(), fc.keypoints.len());
        assert!(same >= cfg.accept_inliers, "same scene: {same} inliers");
        assert!(diff < cfg.reject_inliers, "different scene: {diff} inliers");
    }

    #[test]
    fn flat_image_has_no_keypoints() {
        let g = Gray { w: 100, h: 100, px: vec![128; 10_000] };
        assert!(extract(&g, &KeypointConfig::default()).keypoints.is_empty());
    }
}
