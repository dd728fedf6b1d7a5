//! The oracle VLM (`--vlm oracle`, the offline default): answers every typed prompt from the scene's ground truth
//! with seeded noise, so that memory and double checking matter. It is named `oracle` in every result.
//!
//! **Ground truth.** The request's [`CallContext::oracle`] gives the episode's instances (category, room, AABB,
//! attributes in the episode frame) and goal ids; each [`VlmImage`] may carry the instance-id buffer of its view.
//! An instance is *visible* in an image when it covers at least `min_visible_frac` of its pixels.
//! [`CallContext::anchor`] (a node's centre) picks the candidate instance and the place a presence question is
//! about. Without the oracle context every call is [`VlmError::Unanswerable`] (the agent then uses the fallback).
//!
//! **Noise.** Every answer is a pure function of (seed, [`CallContext::seed`], prompt kind, rendered prompt, images and their id
//! buffers, goal ids, anchor): the draws come from a ChaCha8 stream seeded with a SHA-256 of these, so runs are
//! reproducible whatever the episode order or parallelism, while a new view (a double check from another pose)
//! is an independent draw. See [`OracleConfig`] for the rates. Oracle answers are rendered as text in the
//! prompt's answer format and go through the same parsing and validation as a real model's.
//!
//! | prompt | oracle answer |
//! |---|---|
//! | goal_room | rooms of the goal instances (share of instances), probability + N(0, σ); with `room_error` a wrong room first |
//! | observation_room | room of the visible instances (by pixel count); with `room_error` another listed room |
//! | instance_verification, double_check | goal instance visible → true w.p. `tp_rate`; else another instance of the goal category visible → true w.p. `fp_rate`; else true w.p. `fp_rate_other`. Double-check confidence 0.9 (match) or 0.2, + N(0, σ) |
//! | object_detection | candidates of a visible category, each missed w.p. `detection_miss`; others added w.p. `fp_rate_other`; the target always |
//! | key_landmarks | categories visible in the image by area (or, for a goal image without ids, the goal's neighbours within `near_radius_m`), each dropped w.p. `attribute_dropout` |
//! | attribute_extraction | intrinsic: the goal's annotated attributes; extrinsic: its room and neighbours; each item dropped w.p. `attribute_dropout` |
//! | candidate_similarity, revalidation | candidate = visible instance of the goal category (nearest the anchor, else largest). Goal: s_int 0.9, s_ext 0.85; another instance: s_int 0.15 + 0.45·(attribute agreement), s_ext 0.1 + 0.45·Jaccard(neighbour categories) + 0.15·(same room); none: 0.05; each + N(0, σ) |
//! | presence_inference, reexploration | d = distance from the anchor (else the visible instances) to the nearest goal AABB (floor plane); exp(−d / `presence_length_m`), × `room_penalty` in another room, + N(0, σ) |
//! | cooccurring_objects | categories within `near_radius_m` of the scene's instances of the category, most frequent first, each dropped w.p. `attribute_dropout` |
//! | description_objects | the vocabulary's names (else the scene's categories) that occur in the text, each missed w.p. `detection_miss` |

use super::prompts::{match_allowed, norm_name, Rendered, BACKGROUND};
use super::stats::{CallRecord, Stats};
use super::{Answer, CallContext, OracleScene, Request, StatsSnapshot, Vlm, VlmError, VlmImage, VlmInfo};
use glam::Vec3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use serde_json::json;
use sha2::{Digest, Sha256};
use sim::harness::OracleInstance;
use std::collections::BTreeMap;
use std::time::Instant;

/// Seed and noise of the oracle VLM. Defaults make it good but fallible.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct OracleConfig {
    pub seed: u64,
    /// P(match = true | the goal instance is visible).
    pub tp_rate: f64,
    /// P(match = true | the goal is not visible but another instance of its category is).
    pub fp_rate: f64,
    /// P(match = true | no instance of the goal category is visible); also the per-candidate false-detection rate.
    pub fp_rate_other: f64,
    /// σ of the Gaussian noise added to every score and probability (then clamped to [0, 1]).
    pub score_noise: f64,
    /// P(an attribute, a neighbour, a landmark or a co-occurring object is left out).
    pub attribute_dropout: f64,
    /// P(a visible candidate object, or an object named in a description, is missed).
    pub detection_miss: f64,
    /// P(a room answer names a wrong room).
    pub room_error: f64,
    /// An instance is visible when it covers at least this fraction of the image.
    pub min_visible_frac: f64,
    /// "Nearby" for extrinsic attributes, landmarks and co-occurrence (gap between AABBs on the floor plane, m).
    pub near_radius_m: f64,
    /// Presence likelihood = exp(−d / presence_length_m).
    pub presence_length_m: f64,
    /// Factor on the presence likelihood when the evidence is in another room than the goal.
    pub room_penalty: f64,
}

impl Default for OracleConfig {
    fn default() -> Self {
        OracleConfig {
            seed: 0,
            tp_rate: 0.9,
            fp_rate: 0.1,
            fp_rate_other: 0.01,
            score_noise: 0.1,
            attribute_dropout: 0.3,
            detection_miss: 0.1,
            room_error: 0.1,
            min_visible_frac: 0.002,
            near_radius_m: 1.5,
            presence_length_m: 3.0,
            room_penalty: 0.5,
        }
    }
}

pub struct OracleVlm {
    cfg: OracleConfig,
    stats: Stats,
}

impl OracleVlm {
    pub fn new(cfg: OracleConfig) -> Self {
        OracleVlm { cfg, stats: Stats::default() }
    }

    pub fn config(&self) -> &OracleConfig {
        &self.cfg
    }

    fn rng(&self, req: Request<'_>, r: &Rendered<'_>, scene: &OracleScene, ctx: &CallContext<'_>) -> ChaCha8Rng {
        let mut h = Sha256::new();
        h.update(self.cfg.seed.to_le_bytes());
        h.update(ctx.seed.to_le_bytes());
        h.update(req.kind().as_str().as_bytes());
        h.update((r.text.len() as u64).to_le_bytes());
        h.update(r.text.as_bytes());
        for img in &r.images {
            h.update([img.rgb.width, img.rgb.height].map(u32::to_le_bytes).concat());
            h.update(&img.rgb.rgb);
            if let Some(ids) = &img.instance_ids {
                h.update(ids.iter().flat_map(|i| i.to_le_bytes()).collect::<Vec<u8>>());
            }
        }
        for g in &scene.goal_ids {
            h.update(g.to_le_bytes());
        }
        if let Some(a) = ctx.anchor {
            for c in a.to_array() {
                h.update(c.to_le_bytes());
            }
        }
        ChaCha8Rng::from_seed(h.finalize().into())
    }

    /// Visible instances of an image, most pixels first.
    fn visible(&self, imgs: &[&VlmImage]) -> Vec<(u32, usize)> {
        let mut counts: BTreeMap<u32, usize> = BTreeMap::new();
        for img in imgs {
            let Some(ids) = &img.instance_ids else { continue };
            let mut c: BTreeMap<u32, usize> = BTreeMap::new();
            for &id in ids.iter() {
                if id != 0 {
                    *c.entry(id).or_default() += 1;
                }
            }
            let min_px = ((self.cfg.min_visible_frac * ids.len() as f64).ceil() as usize).max(1);
            for (id, n) in c {
                if n >= min_px {
                    *counts.entry(id).or_default() += n;
                }
            }
        }
        let mut v: Vec<(u32, usize)> = counts.into_iter().collect();
        v.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
        v
    }

    fn answer(&self, req: Request<'_>, ctx: &CallContext<'_>) -> Result<Answer, VlmError> {
        let scene = ctx.oracle.ok_or_else(|| VlmError::Unanswerable("no ground truth given (CallContext::oracle is None)".into()))?;
        let rendered = req.render()?;
        let mut rng = self.rng(req, &rendered, scene, ctx);
        let c = &self.cfg;
        let o = Oracle { cfg: c, scene };
        let text: String = match req {
            Request::GoalRoom(r) => {
                let goals = o.goals();
                if goals.is_empty() {
                    return Err(VlmError::Unanswerable("the episode has no goal instance".into()));
                }
                let mut counts: BTreeMap<&String, usize> = BTreeMap::new();
                for g in &goals {
                    if let Some(room) = g.room.as_deref().and_then(|rm| match_allowed(rm, &r.rooms)) {
                        *counts.entry(room).or_default() += 1;
                    }
                }
                let total: usize = counts.values().sum();
                if total == 0 {
                    return Err(VlmError::Unanswerable(format!("the goal's room ({:?}) is not in the room list", goals[0].room)));
                }
                let mut list: Vec<serde_json::Value> = Vec::new();
                let mut best = 0.0f64;
                for (room, n) in &counts {
                    let p = noisy(&mut rng, 0.95 * *n as f64 / total as f64, c.score_noise).max(0.05);
                    best = best.max(p);
                    list.push(json!({"room": room, "probability": round3(p)}));
                }
                if rng.random_bool(c.room_error.clamp(0.0, 1.0)) {
                    let others: Vec<&String> = r.rooms.iter().filter(|x| !counts.contains_key(x)).collect();
                    if !others.is_empty() {
                        let wrong = others[rng.random_range(0..others.len())];
                        list.push(json!({"room": wrong, "probability": round3((best + 0.05).min(1.0))}));
                    }
                }
                serde_json::Value::Array(list).to_string()
            }
            Request::ObservationRoom(r) => {
                let mut by_room: BTreeMap<&String, usize> = BTreeMap::new();
                for (id, px) in self.visible(&[&r.image]) {
                    if let Some(room) = scene.instance(id).and_then(|i| i.room.as_deref()).and_then(|rm| match_allowed(rm, &r.rooms)) {
                        *by_room.entry(room).or_default() += px;
                    }
                }
                let Some((&truth, _)) = by_room.iter().max_by(|a, b| a.1.cmp(b.1).then(b.0.cmp(a.0))) else {
                    return Err(VlmError::Unanswerable("no visible instance with a listed room".into()));
                };
                let others: Vec<&String> = r.rooms.iter().filter(|x| *x != truth).collect();
                if !others.is_empty() && rng.random_bool(c.room_error.clamp(0.0, 1.0)) {
                    others[rng.random_range(0..others.len())].clone()
                } else {
                    truth.clone()
                }
            }
            Request::InstanceVerification(r) => {
                let m = o.verify(&mut rng, &self.visible(&[&r.observation]), &r.category);
                json!({"is_match": m}).to_string()
            }
            Request::DoubleCheck(r) => {
                let m = o.verify(&mut rng, &self.visible(&[&r.observation]), &r.goal.category);
                let conf = noisy(&mut rng, if m { 0.9 } else { 0.2 }, c.score_noise);
                json!({"is_match": m, "confidence": round3(conf)}).to_string()
            }
            Request::ObjectDetection(r) => {
                let vis_cats: Vec<String> = self.visible(&[&r.image]).iter().filter_map(|(id, _)| scene.instance(*id)).map(|i| norm_name(&i.category)).collect();
                let mut objects = Vec::new();
                for cand in &r.candidates {
                    let seen = vis_cats.iter().any(|v| match_allowed(v, std::slice::from_ref(cand)).is_some());
                    let keep = if seen { !rng.random_bool(c.detection_miss.clamp(0.0, 1.0)) } else { rng.random_bool(c.fp_rate_other.clamp(0.0, 1.0)) };
                    if keep {
                        objects.push(cand.clone());
                    }
                }
                json!({"objects": objects}).to_string()
            }
            Request::KeyLandmarks(r) => {
                let vis = self.visible(&[&r.image]);
                let mut cats: Vec<String> = if r.image.instance_ids.is_some() {
                    vis.iter().filter_map(|(id, _)| scene.instance(*id)).map(|i| i.category.clone()).collect()
                } else {
                    let g = o.goal_for(ctx.anchor).ok_or_else(|| VlmError::Unanswerable("no instance ids and no goal instance".into()))?;
                    o.neighbours(g).into_iter().map(|i| i.category.clone()).collect()
                };
                if let Some(t) = &r.target {
                    cats.retain(|x| norm_name(x) != norm_name(t));
                }
                cats.retain(|x| !is_background(x));
                dedup(&mut cats);
                let kept = drop_some(&mut rng, cats, c.attribute_dropout, true);
                json!({"key_objects": kept.into_iter().take(super::prompts::MAX_KEY_LANDMARKS).collect::<Vec<_>>()}).to_string()
            }
            Request::AttributeExtraction(r) => {
                let vis = r.image.as_ref().map(|i| self.visible(&[i])).unwrap_or_default();
                let g = vis
                    .iter()
                    .filter_map(|(id, _)| scene.instance(*id))
                    .find(|i| scene.goal_ids.contains(&i.id))
                    .or_else(|| o.goal_for(ctx.anchor))
                    .ok_or_else(|| VlmError::Unanswerable("the episode has no goal instance".into()))?;
                let attrs: Vec<String> = g.attributes.iter().map(|(k, v)| format!("{k}: {v}")).collect();
                let attrs = drop_some(&mut rng, attrs, c.attribute_dropout, false);
                let intrinsic = if attrs.is_empty() { "unknown".to_string() } else { format!("{} ({})", attrs.join(", "), g.category.replace('_', " ")) };
                let mut parts = Vec::new();
                if let Some(room) = &g.room {
                    if !rng.random_bool(c.attribute_dropout.clamp(0.0, 1.0)) {
                        parts.push(format!("in the {room}"));
                    }
                }
                let mut near: Vec<String> = o.neighbours(g).into_iter().map(|i| i.category.replace('_', " ")).collect();
                dedup(&mut near);
                let near = drop_some(&mut rng, near, c.attribute_dropout, false);
                if !near.is_empty() {
                    parts.push(format!("near {}", near.into_iter().take(4).collect::<Vec<_>>().join(", ")));
                }
                let extrinsic = if parts.is_empty() { "unknown".to_string() } else { parts.join("; ") };
                json!({"intrinsic_attributes": intrinsic, "extrinsic_attributes": extrinsic}).to_string()
            }
            Request::CandidateSimilarity(r) => o.similarity(&mut rng, &self.visible(&r.views.iter().collect::<Vec<_>>()), &r.category, ctx.anchor),
            Request::Revalidation(r) => o.similarity(&mut rng, &self.visible(&r.views.iter().collect::<Vec<_>>()), &r.goal.category, ctx.anchor),
            Request::PresenceInference(r) => o.presence(&mut rng, &self.visible(&r.views.iter().collect::<Vec<_>>()), ctx.anchor)?,
            Request::Reexploration(r) => o.presence(&mut rng, &self.visible(&r.views.iter().collect::<Vec<_>>()), ctx.anchor)?,
            Request::CooccurringObjects(r) => {
                let mut freq: BTreeMap<String, usize> = BTreeMap::new();
                for i in scene.instances.iter().filter(|i| same_name(&i.category, &r.category)) {
                    let mut cats: Vec<String> = o.neighbours(i).into_iter().map(|n| n.category.clone()).filter(|x| !same_name(x, &r.category) && !is_background(x)).collect();
                    dedup(&mut cats);
                    for x in cats {
                        *freq.entry(x).or_default() += 1;
                    }
                }
                let mut ranked: Vec<(String, usize)> = freq.into_iter().collect();
                ranked.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
                let names: Vec<String> = ranked.into_iter().map(|(n, _)| n).collect();
                let kept = drop_some(&mut rng, names, c.attribute_dropout, false);
                json!({"objects": kept}).to_string()
            }
            Request::DescriptionObjects(r) => {
                let hay = format!(" {} ", norm_name(&r.text.replace(|ch: char| !ch.is_alphanumeric() && ch != '_' && ch != '-', " ")));
                // The allowed names when a vocabulary is given, else the scene's categories.
                let mut names: Vec<String> = r.vocabulary.clone().unwrap_or_else(|| scene.instances.iter().map(|i| i.category.clone()).collect());
                dedup(&mut names);
                let mut found: Vec<(usize, String)> = names
                    .into_iter()
                    .filter(|n| !same_name(n, &r.category) && !is_background(n))
                    .filter_map(|n| {
                        let k = norm_name(&n);
                        let pos = [format!(" {k} "), format!(" {k}s "), format!(" {k}es ")].iter().filter_map(|p| hay.find(p.as_str())).min()?;
                        Some((pos, n))
                    })
                    .collect();
                found.sort();
                let names: Vec<String> = found.into_iter().map(|(_, n)| n).collect();
                let kept = drop_some(&mut rng, names, c.detection_miss, false);
                json!({"objects": kept}).to_string()
            }
        };
        req.parse(&text).map_err(|e| VlmError::BadAnswer { kind: req.kind(), error: e, snippet: text.chars().take(160).collect() })
    }
}

impl Vlm for OracleVlm {
    fn info(&self) -> VlmInfo {
        VlmInfo { backend: "oracle".into(), model: "ground-truth".into(), url: None, oracle: Some(self.cfg.clone()), cache_dir: None, offline: false }
    }
    fn call(&self, req: Request<'_>, ctx: &CallContext<'_>) -> Result<Answer, VlmError> {
        let t = Instant::now();
        let out = self.answer(req, ctx);
        self.stats.record(req.kind(), CallRecord { latency: t.elapsed(), error: out.as_ref().err().map(VlmError::code), ..Default::default() });
        out
    }
    fn stats(&self) -> StatsSnapshot {
        self.stats.snapshot(&self.info().label())
    }
}

struct Oracle<'a> {
    cfg: &'a OracleConfig,
    scene: &'a OracleScene,
}

impl<'a> Oracle<'a> {
    fn goals(&self) -> Vec<&'a OracleInstance> {
        self.scene.goal_ids.iter().filter_map(|id| self.scene.instance(*id)).collect()
    }

    /// The goal instance nearest the anchor (or the first).
    fn goal_for(&self, anchor: Option<Vec3>) -> Option<&'a OracleInstance> {
        let goals = self.goals();
        match anchor {
            Some(a) => goals.into_iter().min_by(|x, y| point_box_dist(a, x).total_cmp(&point_box_dist(a, y))),
            None => goals.into_iter().next(),
        }
    }

    /// Other instances within `near_radius_m` of `inst`, nearest first.
    fn neighbours(&self, inst: &OracleInstance) -> Vec<&'a OracleInstance> {
        let mut v: Vec<(f32, &OracleInstance)> =
            self.scene.instances.iter().filter(|o| o.id != inst.id).map(|o| (box_gap(inst, o), o)).filter(|(d, _)| *d as f64 <= self.cfg.near_radius_m).collect();
        v.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.id.cmp(&b.1.id)));
        v.into_iter().map(|(_, o)| o).collect()
    }

    fn verify(&self, rng: &mut ChaCha8Rng, vis: &[(u32, usize)], category: &str) -> bool {
        let goal_cat = self.goals().first().map(|g| g.category.clone()).unwrap_or_else(|| category.to_string());
        let goal_visible = vis.iter().any(|(id, _)| self.scene.goal_ids.contains(id));
        let same_cat_visible = vis.iter().filter_map(|(id, _)| self.scene.instance(*id)).any(|i| same_name(&i.category, &goal_cat));
        let p = if goal_visible {
            self.cfg.tp_rate
        } else if same_cat_visible {
            self.cfg.fp_rate
        } else {
            self.cfg.fp_rate_other
        };
        rng.random_bool(p.clamp(0.0, 1.0))
    }

    fn similarity(&self, rng: &mut ChaCha8Rng, vis: &[(u32, usize)], category: &str, anchor: Option<Vec3>) -> String {
        let cands: Vec<&OracleInstance> = vis.iter().filter_map(|(id, _)| self.scene.instance(*id)).filter(|i| same_name(&i.category, category)).collect();
        let cand = match anchor {
            Some(a) => cands.iter().copied().min_by(|x, y| point_box_dist(a, x).total_cmp(&point_box_dist(a, y))).or_else(|| {
                self.scene
                    .instances
                    .iter()
                    .filter(|i| same_name(&i.category, category))
                    .map(|i| (point_box_dist(a, i), i))
                    .filter(|(d, _)| *d <= 1.5)
                    .min_by(|x, y| x.0.total_cmp(&y.0))
                    .map(|(_, i)| i)
            }),
            None => cands.first().copied(),
        };
        let (s_int, s_ext, why) = match cand {
            Some(c) if self.scene.goal_ids.contains(&c.id) => (0.9, 0.85, "the candidate is the goal instance".to_string()),
            Some(c) => {
                let g = self.goal_for(Some(center(c)));
                let (agree, jac, same_room) = match g {
                    Some(g) => (attr_agreement(c, g), jaccard(&self.neighbour_cats(c), &self.neighbour_cats(g)), (c.room.is_some() && c.room == g.room) as u8 as f64),
                    None => (0.0, 0.0, 0.0),
                };
                (0.15 + 0.45 * agree, 0.1 + 0.45 * jac + 0.15 * same_room, format!("another {category}: attribute agreement {agree:.2}, context overlap {jac:.2}"))
            }
            None => (0.05, 0.05, format!("no {category} in the views")),
        };
        let s_int = noisy(rng, s_int, self.cfg.score_noise);
        let s_ext = noisy(rng, s_ext, self.cfg.score_noise);
        json!({"s_int": round3(s_int), "s_ext": round3(s_ext), "reason": format!("oracle: {why}")}).to_string()
    }

    fn neighbour_cats(&self, i: &OracleInstance) -> Vec<String> {
        let mut v: Vec<String> = self.neighbours(i).into_iter().map(|n| norm_name(&n.category)).filter(|c| !is_background(c)).collect();
        dedup(&mut v);
        v
    }

    fn presence(&self, rng: &mut ChaCha8Rng, vis: &[(u32, usize)], anchor: Option<Vec3>) -> Result<String, VlmError> {
        let goals = self.goals();
        if goals.is_empty() {
            return Err(VlmError::Unanswerable("the episode has no goal instance".into()));
        }
        // Evidence: the anchor (with the room of the instance nearest it) or the visible instances.
        let evidence: Vec<(Vec3, Option<&String>)> = match anchor {
            Some(a) => {
                let room = self.scene.instances.iter().min_by(|x, y| point_box_dist(a, x).total_cmp(&point_box_dist(a, y))).and_then(|i| i.room.as_ref());
                vec![(a, room)]
            }
            None => vis.iter().filter_map(|(id, _)| self.scene.instance(*id)).filter(|i| !is_background(&i.category)).map(|i| (center(i), i.room.as_ref())).collect(),
        };
        if evidence.is_empty() {
            return Err(VlmError::Unanswerable("presence needs CallContext::anchor or views with instance ids".into()));
        }
        let len = self.cfg.presence_length_m.max(1e-6);
        let (mut l, mut dist) = (0.0f64, f32::INFINITY);
        for (p, room) in &evidence {
            for g in &goals {
                let d = point_box_dist(*p, g);
                let factor = match (room, &g.room) {
                    (Some(a), Some(b)) if a.as_str() != b.as_str() => self.cfg.room_penalty,
                    _ => 1.0,
                };
                let score = (-(d as f64) / len).exp() * factor;
                if score > l {
                    (l, dist) = (score, d);
                }
            }
        }
        let l = noisy(rng, l, self.cfg.score_noise);
        Ok(json!({"likelihood": round3(l), "reason": format!("oracle: goal {dist:.1} m away")}).to_string())
    }
}

fn noisy(rng: &mut ChaCha8Rng, x: f64, sigma: f64) -> f64 {
    (x + sigma * gauss(rng)).clamp(0.0, 1.0)
}

/// Standard normal (Box–Muller).
fn gauss(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = rng.random::<f64>().max(1e-12);
    let u2: f64 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

fn round3(x: f64) -> f64 {
    (x * 1000.0).round() / 1000.0
}

fn same_name(a: &str, b: &str) -> bool {
    match_allowed(a, &[b.to_string()]).is_some()
}

fn is_background(n: &str) -> bool {
    let n = norm_name(n);
    BACKGROUND.iter().any(|b| n == *b)
}

fn dedup(v: &mut Vec<String>) {
    let mut seen = std::collections::BTreeSet::new();
    v.retain(|x| seen.insert(norm_name(x)));
}

/// Each item dropped with probability `p`; with `keep_one`, the first survives if all would be dropped.
fn drop_some(rng: &mut ChaCha8Rng, items: Vec<String>, p: f64, keep_one: bool) -> Vec<String> {
    let first = items.first().cloned();
    let kept: Vec<String> = items.into_iter().filter(|_| !rng.random_bool(p.clamp(0.0, 1.0))).collect();
    match (kept.is_empty(), keep_one, first) {
        (true, true, Some(f)) => vec![f],
        _ => kept,
    }
}

fn center(i: &OracleInstance) -> Vec3 {
    (i.aabb_min + i.aabb_max) * 0.5
}

/// Distance on the floor plane (x, z) from a point to an AABB (0 inside).
fn point_box_dist(p: Vec3, i: &OracleInstance) -> f32 {
    let dx = (i.aabb_min.x - p.x).max(p.x - i.aabb_max.x).max(0.0);
    let dz = (i.aabb_min.z - p.z).max(p.z - i.aabb_max.z).max(0.0);
    (dx * dx + dz * dz).sqrt()
}

/// Gap between two AABBs on the floor plane (0 when they overlap).
fn box_gap(a: &OracleInstance, b: &OracleInstance) -> f32 {
    let dx = (a.aabb_min.x - b.aabb_max.x).max(b.aabb_min.x - a.aabb_max.x).max(0.0);
    let dz = (a.aabb_min.z - b.aabb_max.z).max(b.aabb_min.z - a.aabb_max.z).max(0.0);
    (dx * dx + dz * dz).sqrt()
}

/// Share of the goal's annotated attributes the candidate has with the same value (0.5 when the goal has none).
fn attr_agreement(c: &OracleInstance, g: &OracleInstance) -> f64 {
    if g.attributes.is_empty() {
        return 0.5;
    }
    let same = g.attributes.iter().filter(|(k, v)| c.attributes.get(*k).is_some_and(|cv| norm_name(cv) == norm_name(v))).count();
    same as f64 / g.attributes.len() as f64
}

fn jaccard(a: &[String], b: &[String]) -> f64 {
    if a.is_empty() && b.is_empty() {
        return 0.0;
    }
    let inter = a.iter().filter(|x| b.contains(x)).count();
    let union = a.len() + b.len() - inter;
    inter as f64 / union as f64
}
