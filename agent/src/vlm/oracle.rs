//! The oracle VLM (`--vlm oracle`, the offline default): a stand-in for *a perfect eye with commonsense*. It
//! answers every typed prompt from what that prompt shows and says, and nothing else:
//!
//! - the **images in the prompt**, through the [`OracleImage`] each carries when the runner granted the VLM
//!   ground truth (`oracle.vlm = true`): the instance id of every pixel and the annotated attributes (category,
//!   colour, material, room) and box of the instances visible in that image;
//! - the **prompt's text** (the goal description, the goal's extracted attributes G, the room list, the
//!   vocabulary);
//! - **commonsense priors learned from other scenes** ([`super::priors`]): room-level category co-occurrence and
//!   room-type statistics, counted leave-one-scene-out, so an answer in scene S uses no statistics of S.
//!
//! It never knows the episode's goal, the scene's instance table or anything out of view: two scenes that differ
//! only in where the goal stands out of view get the same answers. A prompt it cannot answer from these (an image
//! without an oracle view, a prior-based question with no priors loaded) is [`VlmError::Unanswerable`], and the
//! agent uses the prompt's fallback.
//!
//! An instance is *visible* when it covers at least `min_visible_frac` of an image. The goal image's *target* is
//! the visible non-structural instance under the image centre (else the largest). A view's *candidate* for a
//! category is the visible instance of it nearest [`CallContext::anchor`] (else the largest).
//!
//! **Noise.** Every answer is a pure function of (seed, [`CallContext::seed`], prompt kind, rendered prompt, images
//! and their id buffers, anchor): draws come from a ChaCha8 stream seeded with a SHA-256 of these, so runs are
//! reproducible whatever the episode order or parallelism. Answers are rendered as text in the prompt's answer
//! format and go through the same parsing and validation as a real model's.
//!
//! | prompt | oracle answer |
//! |---|---|
//! | goal_room | goal image: the target's room; text: a listed room the text names; else P(category in room) from the priors, normalised over the listed rooms; + N(0, σ), with `room_error` a wrong room first |
//! | observation_room | room of the visible instances (by pixels); with `room_error` another listed room |
//! | target_category | goal image: the target's category; description: the first listed category it names |
//! | instance_verification | the goal image's target visible in the view → true w.p. `tp_rate`; another instance of its category → w.p. `fp_rate` + (`tp_rate` − `fp_rate`)·½·(attribute agreement); else `fp_rate_other` |
//! | double_check | candidate of G's category: score s = 0.6·intrinsic match + 0.4·extrinsic match of G's text against what the view shows (0 when either is 0: a stated attribute or room the view contradicts); confidence 0.2 + 0.7·s + N(0, σ), match iff ≥ 0.5; no candidate: match w.p. `fp_rate_other` |
//! | object_detection | candidates of a visible category, each missed w.p. `detection_miss`; others added w.p. `fp_rate_other` |
//! | key_landmarks | categories visible in the image by area (minus the target), each dropped w.p. `attribute_dropout` |
//! | attribute_extraction | image: the target's annotated attributes (intrinsic) and its room and the other visible categories (extrinsic); text: the description itself; items dropped w.p. `attribute_dropout` |
//! | candidate_similarity, revalidation | candidate of the category in the views: s_int = 0.1 + 0.8·intrinsic match, s_ext = 0.1 + 0.8·extrinsic match of the goal text; none: 0.05; each + N(0, σ) |
//! | presence_inference, reexploration | the goal category visible → 0.9; else the strongest prior evidence in the views: max over visible categories c of P(goal ∣ c in the room) and over their rooms of P(goal ∣ room) (the base rate when the views show nothing the priors know); + N(0, σ) |
//! | cooccurring_objects | the priors' categories most often in a room with the category |
//! | description_objects | the vocabulary's names (else the priors' categories) that occur in the text, each missed w.p. `detection_miss` |
//!
//! *Intrinsic match*: over the candidate's describable attributes (colour, material, type; not ids or sizes)
//! that G's intrinsic text constrains (names a value of that kind), the share it agrees with (names a word of
//! the candidate's value); 0.5 when it constrains none. An attribute the text leaves unmentioned is no
//! evidence either way. *Extrinsic match*: the mean over the rooms and categories G's extrinsic text names (from
//! the priors' and the view's vocabularies) of 1 when the view shows it and ½ when it does not (one view does
//! not show everything near an object); 0 when the text names a room and the candidate stands in another; 0.5
//! when it names none.

use super::priors::{room_type, PriorSet, Priors};
use super::prompts::{match_allowed, norm_name, Goal, Rendered, BACKGROUND};
use super::stats::{CallRecord, Stats};
use super::{Answer, CallContext, Request, StatsSnapshot, Vlm, VlmError, VlmImage, VlmInfo};
use api::VisibleInstance;
use glam::Vec3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use serde_json::json;
use sha2::{Digest, Sha256};
use std::collections::{BTreeMap, BTreeSet};
use std::path::PathBuf;
use std::time::Instant;

/// Seed, noise and priors of the oracle VLM. Defaults make it good but fallible.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OracleConfig {
    pub seed: u64,
    /// P(match = true | the goal image's target is visible).
    pub tp_rate: f64,
    /// P(match = true | another instance of the target's category, with no attribute in common, is visible).
    pub fp_rate: f64,
    /// P(match = true | no instance of the category is visible); also the per-candidate false-detection rate.
    pub fp_rate_other: f64,
    /// σ of the Gaussian noise added to every score and probability (then clamped to [0, 1]).
    pub score_noise: f64,
    /// P(an attribute, a neighbour or a landmark is left out).
    pub attribute_dropout: f64,
    /// P(a visible candidate object, or an object named in a description, is missed).
    pub detection_miss: f64,
    /// P(a room answer names a wrong room).
    pub room_error: f64,
    /// An instance is visible when it covers at least this fraction of the image.
    pub min_visible_frac: f64,
    /// The priors file (`mcnav vlm priors`); `None`: the bundled priors of the bundled homes.
    pub priors: Option<PathBuf>,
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
            priors: None,
        }
    }
}

impl OracleConfig {
    /// `oracle (image-grounded, seed 0, noise tp 0.9 fp 0.1 σ 0.1, priors bundled)`, as runs record it.
    pub fn describe(&self) -> String {
        let priors = self.priors.as_ref().map(|p| p.display().to_string()).unwrap_or_else(|| "bundled".into());
        format!(
            "oracle (image-grounded, seed {}, noise tp {} fp {} fp_other {} σ {} dropout {} miss {} room_error {}, priors {priors})",
            self.seed, self.tp_rate, self.fp_rate, self.fp_rate_other, self.score_noise, self.attribute_dropout, self.detection_miss, self.room_error
        )
    }
}

/// The priors bundled with the binary: counted over `scenes/` by `mcnav vlm priors` (leave-one-scene-out).
pub const BUNDLED_PRIORS: &str = include_str!("../../data/priors.json");

pub struct OracleVlm {
    cfg: OracleConfig,
    priors: PriorSet,
    stats: Stats,
}

impl OracleVlm {
    /// Build with the configured priors (the bundled ones when none is named).
    pub fn new(cfg: OracleConfig) -> Result<Self, VlmError> {
        let priors = match &cfg.priors {
            Some(p) => PriorSet::load(p).map_err(VlmError::Config)?,
            None => serde_json::from_str(BUNDLED_PRIORS).map_err(|e| VlmError::Config(format!("bundled priors: {e}")))?,
        };
        Ok(OracleVlm { cfg, priors, stats: Stats::default() })
    }

    /// Build with these priors.
    pub fn with_priors(cfg: OracleConfig, priors: PriorSet) -> Self {
        OracleVlm { cfg, priors, stats: Stats::default() }
    }

    pub fn config(&self) -> &OracleConfig {
        &self.cfg
    }

    fn rng(&self, req: Request<'_>, r: &Rendered<'_>, ctx: &CallContext) -> ChaCha8Rng {
        let mut h = Sha256::new();
        h.update(self.cfg.seed.to_le_bytes());
        h.update(ctx.seed.to_le_bytes());
        h.update(req.kind().as_str().as_bytes());
        h.update((r.text.len() as u64).to_le_bytes());
        h.update(r.text.as_bytes());
        for img in &r.images {
            h.update([img.rgb.width, img.rgb.height].map(u32::to_le_bytes).concat());
            h.update(&img.rgb.rgb);
            if let Some(o) = &img.oracle {
                h.update(o.instance_ids.iter().flat_map(|i| i.to_le_bytes()).collect::<Vec<u8>>());
            }
        }
        if let Some(a) = ctx.anchor {
            for c in a.to_array() {
                h.update(c.to_le_bytes());
            }
        }
        ChaCha8Rng::from_seed(h.finalize().into())
    }

    /// The priors for the scene the prompt's images come from (leave-one-scene-out).
    fn priors_for(&self, imgs: &[&VlmImage]) -> &Priors {
        match imgs.iter().find_map(|i| i.oracle.as_ref()) {
            Some(o) => self.priors.for_scene(&o.scene),
            None => &self.priors.all,
        }
    }

    /// Visible instances of the images (pooled), most pixels first.
    fn visible<'a>(&self, imgs: &[&'a VlmImage]) -> Vec<(&'a VisibleInstance, u32)> {
        let mut out: BTreeMap<u32, (&VisibleInstance, u32)> = BTreeMap::new();
        for img in imgs {
            let Some(o) = &img.oracle else { continue };
            let min_px = ((self.cfg.min_visible_frac * o.instance_ids.len() as f64).ceil() as u32).max(1);
            for v in o.visible.iter().filter(|v| v.pixels >= min_px) {
                out.entry(v.id).or_insert((v, 0)).1 += v.pixels;
            }
        }
        let mut v: Vec<(&VisibleInstance, u32)> = out.into_values().collect();
        v.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.id.cmp(&b.0.id)));
        v
    }

    fn need_oracle(imgs: &[&VlmImage]) -> Result<(), VlmError> {
        if imgs.iter().any(|i| i.oracle.is_some()) {
            Ok(())
        } else {
            Err(VlmError::Unanswerable("no image carries an oracle view (the run grants the VLM no ground truth)".into()))
        }
    }

    /// The goal image's target: the visible non-structural instance under the centre pixel (of `category` when
    /// given), else the largest.
    fn target<'a>(&self, img: &'a VlmImage, category: Option<&str>) -> Option<&'a VisibleInstance> {
        let o = img.oracle.as_ref()?;
        let ok = |v: &VisibleInstance| {
            !is_background(&v.category) && !api::is_structural(&v.category) && category.is_none_or(|c| c.is_empty() || same_name(&v.category, c))
        };
        let centre = o.instance_ids.get((o.height / 2 * o.width + o.width / 2) as usize).copied().unwrap_or(0);
        o.visible.iter().find(|v| v.id == centre && ok(v)).or_else(|| o.visible.iter().filter(|v| ok(v)).max_by_key(|v| (v.pixels, std::cmp::Reverse(v.id))))
    }

    /// The candidate of `category` in the views: nearest the anchor, else the largest.
    fn candidate<'a>(&self, vis: &[(&'a VisibleInstance, u32)], category: &str, anchor: Option<Vec3>) -> Option<&'a VisibleInstance> {
        let c: Vec<&VisibleInstance> = vis.iter().map(|(v, _)| *v).filter(|v| same_name(&v.category, category)).collect();
        match anchor {
            Some(a) => c.into_iter().min_by(|x, y| point_box_dist(a, x).total_cmp(&point_box_dist(a, y))),
            None => c.into_iter().next(),
        }
    }

    /// How well a goal text's intrinsic part fits the candidate's annotated attributes, in [0, 1]: over the
    /// candidate's describable attributes (colour, material, type, …; not ids or sizes) that the text
    /// constrains, the share it agrees with (0.5 when it constrains none). The text constrains an attribute when
    /// it names a value of that kind (a colour or material word, or a value some visible instance has, other than
    /// a category's name); it agrees when it names a word of the candidate's own value. An attribute the text
    /// does not mention is no evidence either way.
    fn intrinsic_match(text: Option<&str>, cand: &VisibleInstance, vis: &[(&VisibleInstance, u32)], priors: &Priors) -> f64 {
        let Some(t) = text.filter(|t| !t.trim().is_empty() && t.trim() != "unknown") else { return 0.5 };
        let w = words(t);
        let names: BTreeSet<String> =
            priors.categories().into_iter().chain(vis.iter().map(|(v, _)| norm_name(&v.category))).flat_map(|c| words(&c.replace('_', " "))).collect();
        let (mut constrained, mut agree) = (0usize, 0usize);
        for (key, value) in &cand.attributes {
            let k = key.to_lowercase();
            if k.ends_with("_id") || k.ends_with("_m") || k == "id" {
                continue;
            }
            let lexicon: &[&str] = match k.as_str() {
                "color" | "colour" => COLOUR_WORDS,
                "material" => MATERIAL_WORDS,
                _ => &[],
            };
            let kind: BTreeSet<String> = lexicon
                .iter()
                .map(|x| x.to_string())
                .chain(vis.iter().filter_map(|(v, _)| v.attributes.get(key)).flat_map(|x| words(x)))
                .filter(|x| !MODIFIER_WORDS.contains(&x.as_str()) && !names.contains(x))
                .collect();
            let named: BTreeSet<&String> = w.iter().filter(|x| kind.contains(*x)).collect();
            if named.is_empty() {
                continue;
            }
            constrained += 1;
            let own = words(value);
            if named.iter().any(|x| own.contains(*x)) {
                agree += 1;
            }
        }
        if constrained == 0 {
            0.5
        } else {
            agree as f64 / constrained as f64
        }
    }

    /// How well what a goal text's extrinsic part names (rooms, categories) fits the view, in [0, 1]: the mean
    /// over the named items of 1 (shown), ½ (not in this view: one view does not show everything near an
    /// object) — and 0 when the text names a room and the candidate stands in another (0.5 when it names none).
    fn extrinsic_match(text: Option<&str>, cand: Option<&VisibleInstance>, vis: &[(&VisibleInstance, u32)], priors: &Priors, category: &str) -> f64 {
        let Some(t) = text.filter(|t| !t.trim().is_empty() && t.trim() != "unknown") else { return 0.5 };
        let nt = norm_text(t);
        let shown_cats: BTreeSet<String> = vis.iter().map(|(v, _)| norm_name(&v.category)).collect();
        let shown_rooms: BTreeSet<String> = vis.iter().filter_map(|(v, _)| v.room.as_deref().map(room_type)).collect();
        let mut vocab: BTreeSet<String> = priors.categories().into_iter().chain(shown_cats.iter().cloned()).collect();
        vocab.remove(&norm_name(category));
        vocab.retain(|c| !is_background(c) && !api::is_structural(c));
        let rooms: BTreeSet<String> = priors.room_types.keys().cloned().chain(shown_rooms.iter().cloned()).collect();
        let named_cats: Vec<&String> = vocab.iter().filter(|c| mentions(&nt, c)).collect();
        let named_rooms: Vec<&String> = rooms.iter().filter(|r| mentions(&nt, r)).collect();
        let named = named_cats.len() + named_rooms.len();
        if named == 0 {
            return 0.5;
        }
        let own_room = cand.and_then(|c| c.room.as_deref()).map(room_type);
        if let Some(own) = &own_room {
            if !named_rooms.is_empty() && !named_rooms.contains(&own) {
                return 0.0;
            }
        }
        let shown = |yes: bool| if yes { 1.0 } else { 0.5 };
        let score: f64 = named_cats.iter().map(|c| shown(shown_cats.contains(*c))).sum::<f64>()
            + named_rooms.iter().map(|r| shown(own_room.as_deref() == Some(r.as_str()) || shown_rooms.contains(*r))).sum::<f64>();
        score / named as f64
    }

    fn similarity(
        &self,
        rng: &mut ChaCha8Rng,
        imgs: &[&VlmImage],
        category: &str,
        intrinsic: Option<&str>,
        extrinsic: Option<&str>,
        anchor: Option<Vec3>,
    ) -> Result<String, VlmError> {
        Self::need_oracle(imgs)?;
        let vis = self.visible(imgs);
        let priors = self.priors_for(imgs);
        let (s_int, s_ext, why) = match self.candidate(&vis, category, anchor) {
            Some(c) => {
                let i = Self::intrinsic_match(intrinsic, c, &vis, priors);
                let e = Self::extrinsic_match(extrinsic, Some(c), &vis, priors, category);
                (0.1 + 0.8 * i, 0.1 + 0.8 * e, format!("a {category} in view: intrinsic match {i:.2}, extrinsic match {e:.2}"))
            }
            None => (0.05, 0.05, format!("no {category} in the views")),
        };
        let s_int = noisy(rng, s_int, self.cfg.score_noise);
        let s_ext = noisy(rng, s_ext, self.cfg.score_noise);
        Ok(json!({"s_int": round3(s_int), "s_ext": round3(s_ext), "reason": format!("oracle: {why}")}).to_string())
    }

    fn presence(&self, rng: &mut ChaCha8Rng, imgs: &[&VlmImage], goal: &Goal) -> Result<String, VlmError> {
        Self::need_oracle(imgs)?;
        let vis = self.visible(imgs);
        let priors = self.priors_for(imgs);
        if priors.rooms == 0 {
            return Err(VlmError::Unanswerable("no priors counted (empty priors file)".into()));
        }
        let (l, why) = if vis.iter().any(|(v, _)| same_name(&v.category, &goal.category)) {
            (0.9, format!("a {} is in view", goal.category))
        } else {
            // The strongest evidence the views give; the base rate only when they show nothing the priors know.
            let mut best = (-1.0f64, String::new());
            for (v, _) in &vis {
                if is_background(&v.category) || api::is_structural(&v.category) {
                    continue;
                }
                if let Some(p) = priors.p_with(&goal.category, &v.category) {
                    if p > best.0 {
                        best = (p, format!("{} in view", v.category));
                    }
                }
                if let Some(p) = v.room.as_deref().and_then(|r| priors.p_in_room(&goal.category, r)) {
                    if p > best.0 {
                        best = (p, format!("in a {}", v.room.as_deref().unwrap_or_default()));
                    }
                }
            }
            if best.0 < 0.0 {
                best = (priors.p_any(&goal.category), "base rate".to_string());
            }
            best
        };
        let l = noisy(rng, l, self.cfg.score_noise);
        Ok(json!({"likelihood": round3(l), "reason": format!("oracle: {why}")}).to_string())
    }

    fn answer(&self, req: Request<'_>, ctx: &CallContext) -> Result<Answer, VlmError> {
        let rendered = req.render()?;
        let mut rng = self.rng(req, &rendered, ctx);
        let c = &self.cfg;
        let text: String = match req {
            Request::GoalRoom(r) => {
                let mut probs: BTreeMap<&String, f64> = BTreeMap::new();
                if let Some(t) = r.image.as_ref().and_then(|i| self.target(i, Some(&r.category))) {
                    if let Some(room) = t.room.as_deref().and_then(|rm| match_allowed(rm, &r.rooms)) {
                        probs.insert(room, 0.95);
                    }
                } else if let Some(t) = &r.text {
                    let nt = norm_text(t);
                    for room in r.rooms.iter().filter(|rm| mentions(&nt, rm)) {
                        probs.insert(room, 0.9);
                    }
                }
                if probs.is_empty() {
                    let priors = self.priors_for(&r.image.iter().collect::<Vec<_>>());
                    let p: Vec<(&String, f64)> = r.rooms.iter().filter_map(|rm| priors.p_in_room(&r.category, rm).map(|p| (rm, p))).collect();
                    let total: f64 = p.iter().map(|x| x.1).sum();
                    if total <= 0.0 {
                        return Err(VlmError::Unanswerable(format!("no listed room is in the priors for {}", r.category)));
                    }
                    for (rm, x) in p {
                        probs.insert(rm, 0.95 * x / total);
                    }
                }
                let mut list: Vec<serde_json::Value> = Vec::new();
                let mut best = 0.0f64;
                for (room, p) in &probs {
                    let p = noisy(&mut rng, *p, c.score_noise).max(0.05);
                    best = best.max(p);
                    list.push(json!({"room": room, "probability": round3(p)}));
                }
                if rng.random_bool(c.room_error.clamp(0.0, 1.0)) {
                    let others: Vec<&String> = r.rooms.iter().filter(|x| !probs.contains_key(x)).collect();
                    if !others.is_empty() {
                        let wrong = others[rng.random_range(0..others.len())];
                        list.push(json!({"room": wrong, "probability": round3((best + 0.05).min(1.0))}));
                    }
                }
                serde_json::Value::Array(list).to_string()
            }
            Request::TargetCategory(r) => {
                let found = match (&r.image, &r.text) {
                    (Some(img), _) => {
                        Self::need_oracle(&[img])?;
                        self.target(img, None).and_then(|t| match_allowed(&t.category, &r.categories)).cloned()
                    }
                    (None, Some(t)) => super::prompts::first_named(t, &r.categories),
                    (None, None) => None,
                };
                found.ok_or_else(|| VlmError::Unanswerable("the goal names none of the listed categories".into()))?
            }
            Request::ObservationRoom(r) => {
                Self::need_oracle(&[&r.image])?;
                let mut by_room: BTreeMap<&String, u32> = BTreeMap::new();
                for (v, px) in self.visible(&[&r.image]) {
                    if let Some(room) = v.room.as_deref().and_then(|rm| match_allowed(rm, &r.rooms)) {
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
                Self::need_oracle(&[&r.goal_image, &r.observation])?;
                let target =
                    self.target(&r.goal_image, Some(&r.category)).ok_or_else(|| VlmError::Unanswerable("the goal image shows no target instance".into()))?;
                let vis = self.visible(&[&r.observation]);
                let p = if vis.iter().any(|(v, _)| v.id == target.id) {
                    c.tp_rate
                } else if let Some(other) = vis.iter().map(|(v, _)| *v).find(|v| same_name(&v.category, &target.category)) {
                    c.fp_rate + (c.tp_rate - c.fp_rate) * 0.5 * attr_agreement(other, target)
                } else {
                    c.fp_rate_other
                };
                json!({"is_match": rng.random_bool(p.clamp(0.0, 1.0))}).to_string()
            }
            Request::DoubleCheck(r) => {
                Self::need_oracle(&[&r.observation])?;
                let vis = self.visible(&[&r.observation]);
                let (m, conf) = match self.candidate(&vis, &r.goal.category, ctx.anchor) {
                    Some(cand) => {
                        let priors = self.priors_for(&[&r.observation]);
                        let i = Self::intrinsic_match(r.goal.intrinsic.as_deref(), cand, &vis, priors);
                        let e = Self::extrinsic_match(r.goal.extrinsic.as_deref(), Some(cand), &vis, priors, &r.goal.category);
                        // A stated attribute or room that the view contradicts is a clear no, however well the
                        // rest fits.
                        let s = if i == 0.0 || e == 0.0 { 0.0 } else { 0.6 * i + 0.4 * e };
                        let conf = noisy(&mut rng, 0.2 + 0.7 * s, c.score_noise);
                        (conf >= 0.5, conf)
                    }
                    None => {
                        let m = rng.random_bool(c.fp_rate_other.clamp(0.0, 1.0));
                        (m, noisy(&mut rng, if m { 0.6 } else { 0.1 }, c.score_noise))
                    }
                };
                json!({"is_match": m, "confidence": round3(conf)}).to_string()
            }
            Request::ObjectDetection(r) => {
                Self::need_oracle(&[&r.image])?;
                let vis_cats: Vec<String> = self.visible(&[&r.image]).iter().map(|(v, _)| norm_name(&v.category)).collect();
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
                Self::need_oracle(&[&r.image])?;
                let target = self.target(&r.image, r.target.as_deref()).map(|t| t.id);
                let mut cats: Vec<String> = self.visible(&[&r.image]).iter().filter(|(v, _)| Some(v.id) != target).map(|(v, _)| v.category.clone()).collect();
                if let Some(t) = &r.target {
                    cats.retain(|x| norm_name(x) != norm_name(t));
                }
                cats.retain(|x| !is_background(x) && !api::is_structural(x));
                if let Some(vocab) = &r.vocabulary {
                    cats.retain(|x| match_allowed(x, vocab).is_some());
                }
                dedup(&mut cats);
                let kept = drop_some(&mut rng, cats, c.attribute_dropout, true);
                json!({"key_objects": kept.into_iter().take(super::prompts::MAX_KEY_LANDMARKS).collect::<Vec<_>>()}).to_string()
            }
            Request::AttributeExtraction(r) => match (&r.image, &r.text) {
                (Some(img), _) => {
                    Self::need_oracle(&[img])?;
                    let g = self.target(img, Some(&r.target)).ok_or_else(|| VlmError::Unanswerable("the goal image shows no target instance".into()))?;
                    let attrs: Vec<String> = g.attributes.iter().map(|(k, v)| format!("{k}: {v}")).collect();
                    let attrs = drop_some(&mut rng, attrs, c.attribute_dropout, false);
                    let intrinsic = if attrs.is_empty() { "unknown".to_string() } else { format!("{} ({})", attrs.join(", "), g.category.replace('_', " ")) };
                    let mut parts = Vec::new();
                    if let Some(room) = &g.room {
                        if !rng.random_bool(c.attribute_dropout.clamp(0.0, 1.0)) {
                            parts.push(format!("in the {room}"));
                        }
                    }
                    let mut near: Vec<String> = self
                        .visible(&[img])
                        .iter()
                        .map(|(v, _)| *v)
                        .filter(|v| v.id != g.id && !is_background(&v.category) && !api::is_structural(&v.category))
                        .map(|v| v.category.replace('_', " "))
                        .collect();
                    dedup(&mut near);
                    let near = drop_some(&mut rng, near, c.attribute_dropout, false);
                    if !near.is_empty() {
                        parts.push(format!("near {}", near.into_iter().take(4).collect::<Vec<_>>().join(", ")));
                    }
                    let extrinsic = if parts.is_empty() { "unknown".to_string() } else { parts.join("; ") };
                    json!({"intrinsic_attributes": intrinsic, "extrinsic_attributes": extrinsic}).to_string()
                }
                (None, Some(t)) => json!({"intrinsic_attributes": t, "extrinsic_attributes": t}).to_string(),
                (None, None) => return Err(VlmError::InvalidRequest("attribute extraction needs an image or a text".into())),
            },
            Request::CandidateSimilarity(r) => {
                let imgs: Vec<&VlmImage> = r.views.iter().collect();
                self.similarity(&mut rng, &imgs, &r.category, Some(&r.goal_text), Some(&r.goal_text), ctx.anchor)?
            }
            Request::Revalidation(r) => {
                let imgs: Vec<&VlmImage> = r.views.iter().collect();
                self.similarity(&mut rng, &imgs, &r.goal.category, r.goal.intrinsic.as_deref(), r.goal.extrinsic.as_deref(), ctx.anchor)?
            }
            Request::PresenceInference(r) => self.presence(&mut rng, &r.views.iter().collect::<Vec<_>>(), &r.goal)?,
            Request::Reexploration(r) => self.presence(&mut rng, &r.views.iter().collect::<Vec<_>>(), &r.goal)?,
            Request::CooccurringObjects(r) => {
                let names = self.priors.all.cooccurring(&r.category, r.vocabulary.as_deref());
                if names.is_empty() {
                    return Err(VlmError::Unanswerable(format!("the priors have no room with a {}", r.category)));
                }
                let names: Vec<String> = names.into_iter().filter(|n| !is_background(n) && !api::is_structural(n)).collect();
                json!({"objects": names.into_iter().take(r.max_objects.max(1)).collect::<Vec<_>>()}).to_string()
            }
            Request::DescriptionObjects(r) => {
                let hay = norm_text(&r.text);
                let mut names: Vec<String> = r.vocabulary.clone().unwrap_or_else(|| self.priors.all.categories());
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
        VlmInfo { backend: "oracle".into(), model: "image-grounded".into(), url: None, oracle: Some(self.cfg.clone()), cache_dir: None, offline: false }
    }
    fn call(&self, req: Request<'_>, ctx: &CallContext) -> Result<Answer, VlmError> {
        let t = Instant::now();
        let out = self.answer(req, ctx);
        self.stats.record(req.kind(), CallRecord { latency: t.elapsed(), error: out.as_ref().err().map(VlmError::code), ..Default::default() });
        out
    }
    fn stats(&self) -> StatsSnapshot {
        self.stats.snapshot(&self.info().label())
    }
}

/// Colour words a reader recognises as a colour attribute in a goal description.
const COLOUR_WORDS: &[&str] =
    &["red", "green", "blue", "yellow", "white", "black", "grey", "gray", "brown", "beige", "orange", "pink", "purple", "silver", "gold", "golden", "cream"];

/// Material words a reader recognises as a material attribute.
const MATERIAL_WORDS: &[&str] = &[
    "wood", "wooden", "metal", "metallic", "fabric", "leather", "glass", "plastic", "stone", "marble", "velvet", "wicker", "steel", "chrome", "ceramic",
    "cotton",
];

/// Words that qualify a value without naming one ("dark" blue).
const MODIFIER_WORDS: &[&str] = &["dark", "light", "pale", "bright", "deep"];

/// Share of the target's annotated attributes the other instance has with the same value (0.5 when it has none).
fn attr_agreement(c: &VisibleInstance, g: &VisibleInstance) -> f64 {
    if g.attributes.is_empty() {
        return 0.5;
    }
    let same = g.attributes.iter().filter(|(k, v)| c.attributes.get(*k).is_some_and(|cv| norm_name(cv) == norm_name(v))).count();
    same as f64 / g.attributes.len() as f64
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

/// Distance on the floor plane (x, z) from a point to an instance's box (0 inside).
fn point_box_dist(p: Vec3, i: &VisibleInstance) -> f32 {
    let dx = (i.aabb_min.x - p.x).max(p.x - i.aabb_max.x).max(0.0);
    let dz = (i.aabb_min.z - p.z).max(p.z - i.aabb_max.z).max(0.0);
    (dx * dx + dz * dz).sqrt()
}

/// Lower-case words of a text (letters, digits, `_`).
fn words(text: &str) -> BTreeSet<String> {
    text.to_lowercase().split(|c: char| !c.is_alphanumeric() && c != '_').filter(|w| !w.is_empty()).map(String::from).collect()
}

/// Whether a text names `name` (a category or room, `_` read as a space; plural `s`/`es` accepted).
fn mentions(text_norm: &str, name: &str) -> bool {
    let k = norm_name(name);
    if k.is_empty() {
        return false;
    }
    [format!(" {k} "), format!(" {k}s "), format!(" {k}es ")].iter().any(|p| text_norm.contains(p.as_str()))
}

/// A text normalised for [`mentions`]: lower case, separators as single spaces, padded.
fn norm_text(text: &str) -> String {
    format!(" {} ", norm_name(&text.replace(|ch: char| !ch.is_alphanumeric() && ch != '_' && ch != '-', " ")))
}
