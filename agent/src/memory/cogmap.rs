//! The dynamic cognitive map M_cog (§4.3): per-detection object clouds fused across frames into candidates by
//! 3-D overlap; a candidate observed in more than three frames becomes an object node
//! O_j = ⟨c_j, P_j, (x_j, y_j), I_j⟩ with ranked views.
//!
//! **Fusion.** A detection's cloud (mask + depth, voxelised, DBSCAN-cleaned) is compared with every candidate
//! whose box (grown by one voxel) intersects its box. The overlap is SG-Nav's: the fraction of the detection's
//! voxels that have a candidate voxel among their 27 neighbours. It merges into the best candidate when the
//! categories agree and the overlap is ≥ `fuse_overlap` (SG-Nav 0.01), or whatever the labels say when the
//! overlap is ≥ `fuse_overlap_any_label` (a label swap of the same physical object); otherwise it starts a new
//! candidate. A candidate's category is the confidence-weighted vote of its detections. Observations are counted
//! once per frame.
//!
//! **Views.** Each observation offers the full frame as a view with quality
//! `0.5·confidence + 0.5·mask area / image area`; the best `views_per_node` are kept, best first.

use super::cloud::{largest_cluster, mask_points, voxel_downsample, voxel_key, VoxelKey};
use super::MemoryConfig;
use crate::perception::Detection;
use crate::vlm::{norm_name, VlmImage};
use api::AgentPose;
use api::SensorSpec;
use glam::{Vec2, Vec3};
use serde::Serialize;
use std::collections::{BTreeMap, BTreeSet, HashSet};

/// One stored view of an object.
#[derive(Clone, Debug)]
pub struct View {
    pub step: u32,
    pub quality: f32,
    pub confidence: f32,
    pub area_ratio: f32,
    pub pose: AgentPose,
    pub image: VlmImage,
}

/// A fused object hypothesis; it is an object node once `confirmed`.
#[derive(Clone, Debug)]
pub struct ObjectNode {
    pub id: u32,
    /// Category by confidence-weighted vote.
    pub category: String,
    votes: BTreeMap<String, f32>,
    voxels: HashSet<VoxelKey>,
    /// P_j: one point per voxel.
    pub points: Vec<Vec3>,
    pub aabb_min: Vec3,
    pub aabb_max: Vec3,
    /// (x_j, y_j): the floor-plane centre (episode-frame x, z).
    pub center: Vec2,
    /// Mean height of the points (for VLM anchors).
    pub center_y: f32,
    /// Frames in which the object was detected.
    pub observations: u32,
    pub first_step: u32,
    pub last_step: u32,
    pub confirmed: bool,
    /// I_j, best first.
    pub views: Vec<View>,
    /// Incremented whenever the top-ranked view changes (new evidence for re-validation / the blacklist).
    pub top_view_version: u32,
    /// Incremented whenever the view list changes.
    pub views_version: u32,
}

impl ObjectNode {
    pub fn anchor(&self) -> Vec3 {
        Vec3::new(self.center.x, self.center_y, self.center.y)
    }
    pub fn top_quality(&self) -> f32 {
        self.views.first().map_or(0.0, |v| v.quality)
    }
    /// The share of the category votes that went to `category` (0 when never detected as it).
    pub fn vote_share(&self, category: &str) -> f32 {
        let total: f32 = self.votes.values().sum();
        if total > 0.0 {
            self.votes.get(&norm_name(category)).copied().unwrap_or(0.0) / total
        } else {
            0.0
        }
    }
    /// Number of voxels in P_j.
    pub fn size(&self) -> usize {
        self.points.len()
    }
}

/// What one frame changed.
#[derive(Clone, Debug, Default, Serialize)]
pub struct UpdateReport {
    /// Detections turned into clouds (others had too few points).
    pub fused: usize,
    pub new_candidates: Vec<u32>,
    /// Candidates that became nodes this frame.
    pub confirmed: Vec<u32>,
    /// Nodes whose top-ranked view changed this frame.
    pub new_top_view: Vec<u32>,
}

/// The cognitive map: all candidates; the confirmed ones are M_cog's nodes.
#[derive(Clone, Debug, Default)]
pub struct CognitiveMap {
    cfg: MemoryConfig,
    objects: Vec<ObjectNode>,
    /// Categories (normalised) the map keeps (C_cog); empty = all.
    vocabulary: BTreeSet<String>,
}

impl CognitiveMap {
    pub fn new(cfg: &MemoryConfig) -> Self {
        CognitiveMap { cfg: cfg.clone(), objects: Vec::new(), vocabulary: BTreeSet::new() }
    }

    pub fn reset(&mut self, vocabulary: &[String]) {
        self.objects.clear();
        self.vocabulary = vocabulary.iter().map(|c| norm_name(c)).collect();
    }

    pub fn config(&self) -> &MemoryConfig {
        &self.cfg
    }

    /// Every candidate (confirmed or not).
    pub fn candidates(&self) -> &[ObjectNode] {
        &self.objects
    }

    /// M_cog: the confirmed object nodes.
    pub fn nodes(&self) -> impl Iterator<Item = &ObjectNode> {
        self.objects.iter().filter(|o| o.confirmed)
    }

    pub fn node(&self, id: u32) -> Option<&ObjectNode> {
        self.objects.get(id as usize).filter(|o| o.confirmed)
    }

    /// Confirmed nodes of a category.
    pub fn by_category<'a>(&'a self, category: &str) -> impl Iterator<Item = &'a ObjectNode> + 'a {
        let c = norm_name(category);
        self.nodes().filter(move |o| norm_name(&o.category) == c)
    }

    /// Confirmed nodes whose centre is within `r` (m, floor plane) of `p`.
    pub fn within_radius(&self, p: Vec2, r: f32) -> impl Iterator<Item = &ObjectNode> {
        self.nodes().filter(move |o| (o.center - p).length() <= r)
    }

    /// Confirmed nodes whose centre lies in the floor-plane rectangle `[min, max]` (x, z).
    pub fn in_region(&self, min: Vec2, max: Vec2) -> impl Iterator<Item = &ObjectNode> {
        self.nodes().filter(move |o| o.center.x >= min.x && o.center.x <= max.x && o.center.y >= min.y && o.center.y <= max.y)
    }

    /// Every object (confirmed or not) whose floor-plane centre lies in the box [min, max].
    pub fn candidates_in_region(&self, min: Vec2, max: Vec2) -> impl Iterator<Item = &ObjectNode> {
        self.objects.iter().filter(move |o| o.center.x >= min.x && o.center.x <= max.x && o.center.y >= min.y && o.center.y <= max.y)
    }

    /// N_j: the categories of the other confirmed nodes within `r` of node `id`.
    pub fn neighbour_categories(&self, id: u32, r: f32) -> BTreeSet<String> {
        let Some(n) = self.objects.get(id as usize) else { return BTreeSet::new() };
        self.within_radius(n.center, r).filter(|o| o.id != id).map(|o| norm_name(&o.category)).collect()
    }

    /// Fuse one frame's detections. `image` is called at most once, when some object keeps this frame as a view.
    pub fn update(
        &mut self,
        dets: &[Detection],
        depth: &[f32],
        sensor: &SensorSpec,
        pose: &AgentPose,
        step: u32,
        image: &mut dyn FnMut() -> VlmImage,
    ) -> UpdateReport {
        let mut rep = UpdateReport::default();
        let img_px = (sensor.width as f32 * sensor.height as f32).max(1.0);
        let mut frame_img: Option<VlmImage> = None;
        let mut seen_this_frame: BTreeMap<u32, (f32, f32)> = BTreeMap::new(); // id → (best quality, conf)
        let c = self.cfg.clone();
        for det in dets {
            if !self.vocabulary.is_empty() && !self.vocabulary.contains(&norm_name(&det.category)) {
                continue;
            }
            let pts = mask_points(&det.mask, depth, sensor, pose, c.pixel_step, c.max_range_m);
            if pts.len() < c.min_points {
                continue;
            }
            let vox = voxel_downsample(&pts, c.voxel_m);
            let vox = largest_cluster(vox, c.dbscan_eps_m, c.dbscan_min_points, 5);
            if vox.len() < c.min_voxels {
                continue;
            }
            rep.fused += 1;
            let (lo, hi) = bounds(vox.iter().map(|v| v.1));
            let grow = Vec3::splat(c.voxel_m);
            let cat = norm_name(&det.category);
            let mut best: Option<(f32, usize)> = None;
            for (k, o) in self.objects.iter().enumerate() {
                if !(lo - grow).cmple(o.aabb_max).all() || !(hi + grow).cmpge(o.aabb_min).all() {
                    continue;
                }
                let ov = overlap(&vox, &o.voxels);
                let same = norm_name(&o.category) == cat;
                let ok = (same && ov >= c.fuse_overlap) || ov >= c.fuse_overlap_any_label;
                if ok && best.is_none_or(|b| ov > b.0) {
                    best = Some((ov, k));
                }
            }
            let k = match best {
                Some((_, k)) => k,
                None => {
                    let id = self.objects.len() as u32;
                    self.objects.push(ObjectNode {
                        id,
                        category: cat.clone(),
                        votes: BTreeMap::new(),
                        voxels: HashSet::new(),
                        points: Vec::new(),
                        aabb_min: lo,
                        aabb_max: hi,
                        center: Vec2::ZERO,
                        center_y: 0.0,
                        observations: 0,
                        first_step: step,
                        last_step: step,
                        confirmed: false,
                        views: Vec::new(),
                        top_view_version: 0,
                        views_version: 0,
                    });
                    rep.new_candidates.push(id);
                    self.objects.len() - 1
                }
            };
            let o = &mut self.objects[k];
            *o.votes.entry(cat).or_default() += det.score.max(1e-3);
            for (key, p) in vox {
                if o.voxels.insert(key) {
                    o.points.push(p);
                }
            }
            o.category = o.votes.iter().max_by(|a, b| a.1.total_cmp(b.1).then(b.0.cmp(a.0))).map(|(c, _)| c.clone()).unwrap_or_default();
            let (lo, hi) = bounds(o.points.iter().copied());
            o.aabb_min = lo;
            o.aabb_max = hi;
            let n = o.points.len().max(1) as f32;
            let s: Vec3 = o.points.iter().copied().sum();
            o.center = Vec2::new(s.x / n, s.z / n);
            o.center_y = s.y / n;
            o.last_step = step;
            let area = det.mask.len() as f32 / img_px;
            let q = 0.5 * det.score + 0.5 * area;
            let e = seen_this_frame.entry(o.id).or_insert((f32::MIN, 0.0));
            if q > e.0 {
                *e = (q, det.score);
            }
        }
        for (id, (q, conf)) in seen_this_frame {
            let o = &mut self.objects[id as usize];
            o.observations += 1;
            if !o.confirmed && o.observations >= c.min_observations {
                o.confirmed = true;
                rep.confirmed.push(id);
            }
            // Ranked views: keep the top K.
            let k = c.views_per_node.max(1);
            if o.views.len() < k || o.views.last().is_some_and(|v| q > v.quality) {
                let img = frame_img.get_or_insert_with(&mut *image).clone();
                let area_ratio = ((q - 0.5 * conf) * 2.0).max(0.0);
                let pos = o.views.iter().position(|v| q > v.quality).unwrap_or(o.views.len());
                o.views.insert(pos, View { step, quality: q, confidence: conf, area_ratio, pose: *pose, image: img });
                o.views.truncate(k);
                o.views_version += 1;
                if pos == 0 {
                    o.top_view_version += 1;
                    if o.confirmed {
                        rep.new_top_view.push(id);
                    }
                }
            }
        }
        rep
    }

    /// Insert a confirmed node directly (tests, hand-made maps).
    pub fn insert_node(&mut self, category: &str, center: Vec2) -> u32 {
        let id = self.objects.len() as u32;
        let p = Vec3::new(center.x, 0.5, center.y);
        let mut voxels = HashSet::new();
        voxels.insert(voxel_key(p, self.cfg.voxel_m));
        let mut votes = BTreeMap::new();
        votes.insert(norm_name(category), 1.0);
        self.objects.push(ObjectNode {
            id,
            category: norm_name(category),
            votes,
            voxels,
            points: vec![p],
            aabb_min: p,
            aabb_max: p,
            center,
            center_y: 0.5,
            observations: self.cfg.min_observations,
            first_step: 0,
            last_step: 0,
            confirmed: true,
            views: Vec::new(),
            top_view_version: 0,
            views_version: 0,
        });
        id
    }

    /// Attach a view to a node (tests, hand-made maps).
    pub fn push_view(&mut self, id: u32, view: View) {
        if let Some(o) = self.objects.get_mut(id as usize) {
            let pos = o.views.iter().position(|v| view.quality > v.quality).unwrap_or(o.views.len());
            o.views.insert(pos, view);
            o.views.truncate(self.cfg.views_per_node.max(1));
            o.views_version += 1;
            if pos == 0 {
                o.top_view_version += 1;
            }
        }
    }
}

fn bounds(pts: impl Iterator<Item = Vec3>) -> (Vec3, Vec3) {
    pts.fold((Vec3::splat(f32::MAX), Vec3::splat(f32::MIN)), |(lo, hi), p| (lo.min(p), hi.max(p)))
}

/// Fraction of `new` voxels with a voxel of `old` among their 27 neighbours.
fn overlap(new: &[(VoxelKey, Vec3)], old: &HashSet<VoxelKey>) -> f32 {
    if new.is_empty() {
        return 0.0;
    }
    let mut hit = 0usize;
    for &((x, y, z), _) in new {
        'n: for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    if old.contains(&(x + dx, y + dy, z + dz)) {
                        hit += 1;
                        break 'n;
                    }
                }
            }
        }
    }
    hit as f32 / new.len() as f32
}
