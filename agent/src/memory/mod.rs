//! MCNav's memory (issue 7; paper §4.3–§4.5): the dynamic cognitive map ([`cogmap`]), object clouds
//! ([`cloud`]), and the memory-aware strategies and stability mechanisms ([`strategy`]). The agent that uses
//! them is [`crate::mcnav::Mcnav`].

pub mod bench;
pub mod cloud;
pub mod cogmap;
pub mod strategy;
pub mod synth;

#[cfg(test)]
mod tests;

pub use cogmap::{CognitiveMap, ObjectNode, UpdateReport, View};
pub use strategy::{l_rev, s_spa, select, BlChange, BlState, Blacklist, Scored, SelectParams, Strategy};

use serde::{Deserialize, Serialize};

/// The cognitive map's tunables. Defaults follow SG-Nav/UniGoal's fusion (`../shared/reference/agent-reference.md`
/// §4) scaled to 5 cm voxels (the occupancy map's cell size), and the paper (> 3 observations, 0.5/0.5 view score).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MemoryConfig {
    /// Voxel size (m) of the object clouds (SG-Nav 0.025; 0.05 keeps a sofa at ~2k voxels and the per-step cost low).
    pub voxel_m: f32,
    /// DBSCAN radius (m) (SG-Nav 0.1).
    pub dbscan_eps_m: f32,
    /// DBSCAN core-point count, itself included (SG-Nav 10 on 2.5 cm voxels; 4 on 5 cm voxels ≈ the same density).
    pub dbscan_min_points: usize,
    /// Use mask pixels whose x and y are multiples of this (a 640×480 mask has up to 300k pixels).
    pub pixel_step: u32,
    /// Depth beyond this (m) is not used for object clouds.
    pub max_range_m: f32,
    /// A detection needs this many valid mask points (SG-Nav `min_points_threshold` 16).
    pub min_points: usize,
    /// … and this many voxels after cleaning.
    pub min_voxels: usize,
    /// Same-category fusion: share of the new cloud's voxels next to a candidate's voxels (SG-Nav 0.01).
    pub fuse_overlap: f32,
    /// Fusion whatever the labels (a label swap on the same physical object).
    pub fuse_overlap_any_label: f32,
    /// A candidate becomes a node when observed in this many frames (the paper: "more than three times").
    pub min_observations: u32,
    /// K: views kept per node, best first (the VLM layer sends at most 4 images a request).
    pub views_per_node: usize,
}

impl Default for MemoryConfig {
    fn default() -> Self {
        MemoryConfig {
            voxel_m: 0.05,
            dbscan_eps_m: 0.1,
            dbscan_min_points: 4,
            pixel_step: 2,
            max_range_m: 5.0,
            min_points: 16,
            min_voxels: 5,
            fuse_overlap: 0.01,
            fuse_overlap_any_label: 0.5,
            min_observations: 4,
            views_per_node: 4,
        }
    }
}

impl MemoryConfig {
    pub fn validate(&self) -> Result<(), String> {
        let pos = |n: &str, v: f32| if v.is_finite() && v > 0.0 { Ok(()) } else { Err(format!("memory.{n} = {v} must be > 0")) };
        pos("voxel_m", self.voxel_m)?;
        pos("dbscan_eps_m", self.dbscan_eps_m)?;
        pos("max_range_m", self.max_range_m)?;
        for (n, v) in [("fuse_overlap", self.fuse_overlap), ("fuse_overlap_any_label", self.fuse_overlap_any_label)] {
            if !(0.0..=1.0).contains(&v) {
                return Err(format!("memory.{n} = {v} must be in [0, 1]"));
            }
        }
        if self.pixel_step == 0 || self.min_observations == 0 || self.views_per_node == 0 || self.dbscan_min_points == 0 {
            return Err("memory.pixel_step, min_observations, views_per_node and dbscan_min_points must be ≥ 1".into());
        }
        Ok(())
    }
}
