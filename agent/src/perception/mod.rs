//! Object detection behind one [`Detector`] trait, with two backends: [`oracle::OracleDetector`] (the
//! runner's oracle view of the observation degraded by a seeded noise model) and [`nanodet::NanodetDetector`] (a real COCO
//! detector run with tract-onnx); and IIN instance matching behind one [`matcher::Matcher`] trait (DISK +
//! LightGlue, [`lightglue`], or keypoints, [`keypoints`]).

pub mod colour;
pub mod epipolar;
pub mod keypoints;
pub mod lightglue;
pub mod matcher;
pub mod nanodet;
pub mod oracle;

use crate::config::{PerceptionConfig, PerceptionKind};
use api::{AgentError, Observation, OracleView};

/// One detected object in the current view.
#[derive(Clone, Debug, PartialEq)]
pub struct Detection {
    /// Project category (`chair`, `sofa`, `plant`, `bed`, `toilet`, `tv_monitor`, `table`, …).
    pub category: String,
    pub score: f32,
    /// Pixel box `[x0, y0, x1, y1]` (inclusive-exclusive).
    pub bbox: [u32; 4],
    /// Pixel indices (`y · width + x`) of the mask, ascending.
    pub mask: Vec<u32>,
}

/// A detector backend.
pub trait Detector: Send {
    fn name(&self) -> &str;
    /// New episode (`seed` drives any randomness).
    fn reset(&mut self, seed: u64);
    /// Whether it reads ground truth (the oracle detector): the policy hands it the runner's [`OracleView`]
    /// and declares the need ([`api::Agent::oracle_needs`]); other detectors never receive one.
    fn needs_oracle(&self) -> bool {
        false
    }
    /// `vocabulary`: the project categories to report. `oracle`: the observation's ground truth, given only to
    /// a detector that [needs it](Detector::needs_oracle).
    fn detect(&mut self, obs: &Observation, oracle: Option<&OracleView>, vocabulary: &[String]) -> Result<Vec<Detection>, AgentError>;
}

/// The detector named by the config.
pub fn build_detector(cfg: &PerceptionConfig) -> Result<Box<dyn Detector>, AgentError> {
    Ok(match cfg.kind {
        PerceptionKind::Oracle => Box::new(oracle::OracleDetector::new(cfg.oracle.clone())),
        PerceptionKind::Nanodet => Box::new(nanodet::NanodetDetector::load(&cfg.nanodet)?),
    })
}

/// Erode a mask given as a boolean grid (`w × h`) by `iterations` 4-neighbour steps (off-grid counts as
/// outside).
pub fn erode(grid: &mut [bool], w: usize, h: usize, iterations: u32) {
    let mut prev = grid.to_vec();
    for _ in 0..iterations {
        prev.copy_from_slice(grid);
        for y in 0..h {
            for x in 0..w {
                let i = y * w + x;
                if prev[i] && (x == 0 || y == 0 || x + 1 == w || y + 1 == h || !prev[i - 1] || !prev[i + 1] || !prev[i - w] || !prev[i + w]) {
                    grid[i] = false;
                }
            }
        }
    }
}

/// A mask from a box and the depth inside it: the pixels of the box whose (valid) depth is within `tol` of the
/// median depth of the box's central half (the object, not what is behind it). Empty if the centre has no
/// valid depth.
pub fn mask_from_box(bbox: [u32; 4], depth: &[f32], width: u32, min_d: f32, max_d: f32, tol: f32) -> Vec<u32> {
    let [x0, y0, x1, y1] = bbox;
    let w = width as usize;
    let valid = |d: f32| d > min_d + 1e-4 && d < max_d - 1e-4;
    let (cx0, cx1) = (x0 + (x1 - x0) / 4, x1 - (x1 - x0) / 4);
    let (cy0, cy1) = (y0 + (y1 - y0) / 4, y1 - (y1 - y0) / 4);
    let mut central: Vec<f32> = Vec::new();
    for y in cy0..cy1.max(cy0 + 1) {
        for x in cx0..cx1.max(cx0 + 1) {
            if let Some(&d) = depth.get(y as usize * w + x as usize) {
                if valid(d) {
                    central.push(d);
                }
            }
        }
    }
    if central.is_empty() {
        return Vec::new();
    }
    let mid = central.len() / 2;
    let med = *central.select_nth_unstable_by(mid, |a, b| a.total_cmp(b)).1;
    let mut out = Vec::new();
    for y in y0..y1 {
        for x in x0..x1 {
            let i = y as usize * w + x as usize;
            if let Some(&d) = depth.get(i) {
                if valid(d) && (d - med).abs() <= tol {
                    out.push(i as u32);
                }
            }
        }
    }
    out
}

/// Median of the valid depths of a mask (`None` if none).
pub fn mask_median_depth(mask: &[u32], depth: &[f32], min_d: f32, max_d: f32) -> Option<f32> {
    let mut v: Vec<f32> = mask.iter().filter_map(|&i| depth.get(i as usize).copied()).filter(|&d| d > min_d + 1e-4 && d < max_d - 1e-4).collect();
    if v.is_empty() {
        return None;
    }
    let mid = v.len() / 2;
    Some(*v.select_nth_unstable_by(mid, |a, b| a.total_cmp(b)).1)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mask_from_box_keeps_the_object_not_the_background() {
        // 20×10 image: background at 4 m, an object at 1.5 m in x 5..12, y 2..8.
        let (w, h) = (20u32, 10u32);
        let mut d = vec![4.0f32; (w * h) as usize];
        for y in 2..8 {
            for x in 5..12 {
                d[(y * w + x) as usize] = 1.5;
            }
        }
        let m = mask_from_box([3, 1, 14, 9], &d, w, 0.5, 5.0, 0.3);
        assert_eq!(m.len(), 7 * 6);
        assert!(m.iter().all(|&i| d[i as usize] == 1.5));
    }

    #[test]
    fn erosion_shrinks_by_one_pixel_per_iteration() {
        let (w, h) = (10, 10);
        let mut g = vec![false; w * h];
        for y in 2..8 {
            for x in 2..8 {
                g[y * w + x] = true;
            }
        }
        erode(&mut g, w, h, 1);
        assert_eq!(g.iter().filter(|&&b| b).count(), 16);
        erode(&mut g, w, h, 2);
        assert_eq!(g.iter().filter(|&&b| b).count(), 0);
    }
}
