//! The NanoDet COCO-80 detector (`agent/models/nanodet-coco-416.onnx`, provenance beside it) run with rten
//! (the default) or tract-onnx (`perception.nanodet.runtime`), both pure Rust, on the calling thread. The
//! vendored model is compiled into the binary ([`EMBEDDED_MODEL`]), so a `mcnav` copied to a
//! cluster node needs no file from the build tree; `perception.nanodet.model` or `$MCNAV_NANODET` loads another.
//!
//! Input `[1, 3, 416, 416]` RGB in [0, 1] (the view is resized bilinearly, not letterboxed). Six outputs, two
//! per stride 32/16/8 (grids 13/26/52): class scores `[1, N, 80]` (already sigmoid) and side distributions
//! `[1, N, 44]` (generalized focal loss: 4 sides × 11 bins); each is picked by its shape. Decoding: softmax over
//! a side's bins, expected bin × stride = distance (input px) from the anchor-cell centre `((x + ½)·s, (y + ½)·s)`
//! to that side (left, top, right, bottom). Then COCO → project categories, per-category NMS, and a mask from
//! the box and the depth inside it ([`super::mask_from_box`]).

use super::{mask_from_box, Detection, Detector};
use crate::config::{NanodetConfig, NanodetRuntime};
use api::{AgentError, Observation, OracleView};
use std::path::PathBuf;
use tract_onnx::prelude::*;

pub const INPUT: usize = 416;
const BINS: usize = 11;

/// COCO-80 (zero-based) → project category. Other classes are ignored.
pub const COCO_TO_PROJECT: &[(usize, &str)] =
    &[(56, "chair"), (57, "sofa"), (58, "plant"), (59, "bed"), (60, "table"), (61, "toilet"), (62, "tv_monitor"), (71, "sink"), (72, "refrigerator")];

/// The loaded network in one of the two runtimes.
enum Model {
    Tract(std::sync::Arc<TypedRunnableModel>),
    /// rten's model with a one-thread pool of its own, so that a detector uses one core like tract's
    /// (`eval -j N` runs N detectors side by side).
    Rten {
        model: Box<rten::Model>,
        pool: std::sync::Arc<rten::ThreadPool>,
    },
}

pub struct NanodetDetector {
    cfg: NanodetConfig,
    model: Model,
    pub source: ModelSource,
    input: Vec<f32>,
    /// Seconds spent in the last [`raw_detect`](Self::raw_detect)'s stages: pre-processing, inference,
    /// decoding and NMS (`mcnav bench perception`).
    pub last_stage_seconds: [f64; 4],
}

/// The stages of [`NanodetDetector::last_stage_seconds`], in order.
pub const STAGES: [&str; 4] = ["preprocess", "inference", "decode", "nms"];

/// The vendored model's bytes, compiled in.
pub const EMBEDDED_MODEL: &[u8] = include_bytes!("../../models/nanodet-coco-416.onnx");
/// Its file name in the repository (`agent/models/`).
pub const EMBEDDED_NAME: &str = "nanodet-coco-416.onnx";

/// Where the detector's weights come from.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum ModelSource {
    /// [`EMBEDDED_MODEL`].
    Embedded,
    File(PathBuf),
}

impl ModelSource {
    /// For run records: `embedded nanodet-coco-416.onnx (15168664 bytes)` or the file's path.
    pub fn describe(&self) -> String {
        match self {
            ModelSource::Embedded => format!("embedded {EMBEDDED_NAME} ({} bytes)", EMBEDDED_MODEL.len()),
            ModelSource::File(p) => p.display().to_string(),
        }
    }
}

/// Where the model is: the config's path, else `$MCNAV_NANODET`, else the embedded copy.
pub fn model_source(cfg: &NanodetConfig) -> ModelSource {
    if let Some(p) = &cfg.model {
        return ModelSource::File(p.clone());
    }
    match std::env::var("MCNAV_NANODET") {
        Ok(p) if !p.is_empty() => ModelSource::File(PathBuf::from(p)),
        _ => ModelSource::Embedded,
    }
}

/// A raw decoded box before the project mapping: input-pixel box, COCO class, score.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RawBox {
    pub x0: f32,
    pub y0: f32,
    pub x1: f32,
    pub y1: f32,
    pub class: usize,
    pub score: f32,
}

fn iou(a: &RawBox, b: &RawBox) -> f32 {
    let iw = (a.x1.min(b.x1) - a.x0.max(b.x0)).max(0.0);
    let ih = (a.y1.min(b.y1) - a.y0.max(b.y0)).max(0.0);
    let inter = iw * ih;
    let ua = (a.x1 - a.x0) * (a.y1 - a.y0) + (b.x1 - b.x0) * (b.y1 - b.y0) - inter;
    if ua > 0.0 {
        inter / ua
    } else {
        0.0
    }
}

/// Greedy NMS within each class (boxes sorted by score, highest kept).
pub fn nms(mut boxes: Vec<RawBox>, iou_thr: f32) -> Vec<RawBox> {
    boxes.sort_by(|a, b| b.score.total_cmp(&a.score));
    let mut keep: Vec<RawBox> = Vec::new();
    for b in boxes {
        if keep.iter().all(|k| k.class != b.class || iou(k, &b) <= iou_thr) {
            keep.push(b);
        }
    }
    keep
}

/// Decode one stride level: `scores` `[N, 80]`, `dists` `[N, 44]`, grid side `g`. Keeps every (anchor, class)
/// of `classes` with score ≥ `thr`.
pub fn decode_level(scores: &[f32], dists: &[f32], g: usize, classes: &[usize], thr: f32, out: &mut Vec<RawBox>) {
    let stride = INPUT as f32 / g as f32;
    let n = g * g;
    for i in 0..n {
        let s = &scores[i * 80..(i + 1) * 80];
        let mut side = [f32::NAN; 4];
        for &cls in classes {
            let score = s[cls];
            if score < thr {
                continue;
            }
            if side[0].is_nan() {
                for (k, sd) in side.iter_mut().enumerate() {
                    let logits = &dists[i * 4 * BINS + k * BINS..i * 4 * BINS + (k + 1) * BINS];
                    let m = logits.iter().copied().fold(f32::MIN, f32::max);
                    let (mut z, mut e) = (0.0f32, 0.0f32);
                    for (j, &l) in logits.iter().enumerate() {
                        let p = (l - m).exp();
                        z += p;
                        e += p * j as f32;
                    }
                    *sd = e / z * stride;
                }
            }
            let cx = ((i % g) as f32 + 0.5) * stride;
            let cy = ((i / g) as f32 + 0.5) * stride;
            out.push(RawBox {
                x0: (cx - side[0]).max(0.0),
                y0: (cy - side[1]).max(0.0),
                x1: (cx + side[2]).min(INPUT as f32),
                y1: (cy + side[3]).min(INPUT as f32),
                class: cls,
                score,
            });
        }
    }
}

/// Bilinear resize of an RGB8 image to `INPUT × INPUT`, as planar CHW f32 in [0, 1].
pub fn preprocess(rgb: &[u8], w: usize, h: usize, out: &mut Vec<f32>) {
    out.clear();
    out.resize(3 * INPUT * INPUT, 0.0);
    let sx = w as f32 / INPUT as f32;
    let sy = h as f32 / INPUT as f32;
    for y in 0..INPUT {
        let fy = ((y as f32 + 0.5) * sy - 0.5).clamp(0.0, (h - 1) as f32);
        let y0 = fy.floor() as usize;
        let y1 = (y0 + 1).min(h - 1);
        let ty = fy - y0 as f32;
        for x in 0..INPUT {
            let fx = ((x as f32 + 0.5) * sx - 0.5).clamp(0.0, (w - 1) as f32);
            let x0 = fx.floor() as usize;
            let x1 = (x0 + 1).min(w - 1);
            let tx = fx - x0 as f32;
            for ch in 0..3 {
                let p = |xx: usize, yy: usize| rgb[(yy * w + xx) * 3 + ch] as f32;
                let v = (p(x0, y0) * (1.0 - tx) + p(x1, y0) * tx) * (1.0 - ty) + (p(x0, y1) * (1.0 - tx) + p(x1, y1) * tx) * ty;
                out[ch * INPUT * INPUT + y * INPUT + x] = v / 255.0;
            }
        }
    }
}

impl NanodetDetector {
    pub fn load(cfg: &NanodetConfig) -> Result<NanodetDetector, AgentError> {
        let source = model_source(cfg);
        let bytes = match &source {
            ModelSource::Embedded => EMBEDDED_MODEL.to_vec(),
            ModelSource::File(path) => {
                if !path.is_file() {
                    return Err(AgentError(format!("NanoDet model not found at {} (set perception.nanodet.model or $MCNAV_NANODET)", path.display())));
                }
                std::fs::read(path).map_err(|e| AgentError(format!("NanoDet model {}: {e}", path.display())))?
            }
        };
        let model = match cfg.runtime {
            NanodetRuntime::Tract => {
                let err = |e: TractError| AgentError(format!("NanoDet model {} (tract): {e:#}", source.describe()));
                let m = tract_onnx::onnx()
                    .model_for_read(&mut std::io::Cursor::new(bytes))
                    .map_err(err)?
                    .with_input_fact(0, f32::fact([1, 3, INPUT, INPUT]).into())
                    .map_err(err)?
                    .into_optimized()
                    .map_err(err)?
                    .into_runnable()
                    .map_err(err)?;
                Model::Tract(m)
            }
            NanodetRuntime::Rten => {
                let m = rten::Model::load(bytes).map_err(|e| AgentError(format!("NanoDet model {} (rten): {e}", source.describe())))?;
                Model::Rten { model: Box::new(m), pool: std::sync::Arc::new(rten::ThreadPool::with_num_threads(1)) }
            }
        };
        Ok(NanodetDetector { cfg: cfg.clone(), model, source, input: Vec::new(), last_stage_seconds: [0.0; 4] })
    }

    /// The network's outputs for `self.input`, as `(shape, values)` pairs in the model's output order.
    fn infer(&self) -> Result<Vec<(Vec<usize>, Vec<f32>)>, AgentError> {
        match &self.model {
            Model::Tract(m) => {
                let input = Tensor::from_shape(&[1, 3, INPUT, INPUT], &self.input).map_err(|e| AgentError(format!("nanodet input: {e}")))?;
                let outputs = m.run(tvec!(input.into())).map_err(|e| AgentError(format!("nanodet run: {e:#}")))?;
                outputs
                    .iter()
                    .map(|o| {
                        let v = o.try_as_plain_ram().and_then(|p| p.as_slice::<f32>()).map_err(|e| AgentError(format!("nanodet output: {e}")))?;
                        Ok((o.shape().to_vec(), v.to_vec()))
                    })
                    .collect()
            }
            Model::Rten { model, pool } => {
                use rten_tensor::prelude::*;
                let input = rten_tensor::TensorView::from_data(&[1, 3, INPUT, INPUT], &self.input[..]);
                let inputs = vec![(model.input_ids()[0], input.into())];
                let opts = rten::RunOptions::default().with_thread_pool(Some(pool.clone()));
                let outputs = model.run(inputs, model.output_ids(), Some(opts)).map_err(|e| AgentError(format!("nanodet run (rten): {e}")))?;
                outputs
                    .into_iter()
                    .map(|o| {
                        let t: rten_tensor::Tensor<f32> = o.try_into().map_err(|e| AgentError(format!("nanodet output (rten): {e:?}")))?;
                        Ok((t.shape().to_vec(), t.to_vec()))
                    })
                    .collect()
            }
        }
    }

    /// Raw boxes (input pixels) for an RGB8 image of `w × h`: classes of interest with score ≥ `thr`, after NMS.
    pub fn raw_detect(&mut self, rgb: &[u8], w: usize, h: usize, classes: &[usize], thr: f32) -> Result<Vec<RawBox>, AgentError> {
        let t = std::time::Instant::now();
        preprocess(rgb, w, h, &mut self.input);
        let t_pre = t.elapsed().as_secs_f64();
        let t = std::time::Instant::now();
        let outputs = self.infer()?;
        let t_infer = t.elapsed().as_secs_f64();
        let t = std::time::Instant::now();
        let mut boxes = Vec::new();
        for g in [13usize, 26, 52] {
            let n = g * g;
            let mut scores = None;
            let mut dists = None;
            for (shape, v) in outputs.iter() {
                let v = v.as_slice();
                if shape.len() == 3 && shape[1] == n {
                    if shape[2] == 80 {
                        scores = Some(v);
                    } else if shape[2] == 4 * BINS {
                        dists = Some(v);
                    }
                }
            }
            let (Some(s), Some(d)) = (scores, dists) else {
                return Err(AgentError(format!("nanodet: no [1, {n}, 80] / [1, {n}, 44] output pair")));
            };
            decode_level(s, d, g, classes, thr, &mut boxes);
        }
        let t_decode = t.elapsed().as_secs_f64();
        let t = std::time::Instant::now();
        let kept = nms(boxes, self.cfg.nms_iou);
        self.last_stage_seconds = [t_pre, t_infer, t_decode, t.elapsed().as_secs_f64()];
        Ok(kept)
    }

    /// The network's raw outputs for an RGB8 image (pre-processed as [`raw_detect`](Self::raw_detect) does),
    /// with the input tensor: for comparing runtimes (`mcnav bench perception --dump`).
    pub fn raw_outputs(&mut self, rgb: &[u8], w: usize, h: usize) -> Result<(Vec<f32>, Vec<(Vec<usize>, Vec<f32>)>), AgentError> {
        preprocess(rgb, w, h, &mut self.input);
        Ok((self.input.clone(), self.infer()?))
    }

    pub fn runtime(&self) -> NanodetRuntime {
        self.cfg.runtime
    }
}

impl Detector for NanodetDetector {
    fn name(&self) -> &str {
        "nanodet"
    }

    fn reset(&mut self, _seed: u64) {}

    fn detect(&mut self, obs: &Observation, _oracle: Option<&OracleView>, vocabulary: &[String]) -> Result<Vec<Detection>, AgentError> {
        let classes: Vec<usize> = COCO_TO_PROJECT.iter().filter(|(_, c)| vocabulary.iter().any(|v| v == c)).map(|(i, _)| *i).collect();
        if classes.is_empty() {
            return Ok(Vec::new());
        }
        let (w, h) = (obs.width as usize, obs.height as usize);
        let raw = self.raw_detect(obs.rgb, w, h, &classes, self.cfg.score_threshold)?;
        let (sx, sy) = (w as f32 / INPUT as f32, h as f32 / INPUT as f32);
        let mut out = Vec::new();
        for b in raw {
            let category = COCO_TO_PROJECT.iter().find(|(i, _)| *i == b.class).map(|(_, c)| c.to_string()).unwrap();
            let bbox = [
                ((b.x0 * sx).floor() as u32).min(obs.width - 1),
                ((b.y0 * sy).floor() as u32).min(obs.height - 1),
                ((b.x1 * sx).ceil() as u32).min(obs.width),
                ((b.y1 * sy).ceil() as u32).min(obs.height),
            ];
            if bbox[2] <= bbox[0] || bbox[3] <= bbox[1] {
                continue;
            }
            let mask = mask_from_box(bbox, obs.depth, obs.width, obs.sensor.min_depth_m, obs.sensor.max_depth_m, self.cfg.mask_depth_tolerance_m);
            if mask.is_empty() {
                continue;
            }
            out.push(Detection { category, score: b.score, bbox, mask });
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decode_one_anchor() {
        // Grid 13 (stride 32): anchor (2, 3), class 56 at 0.9, all sides peaked at bin 2 → 64 px each way.
        let g = 13;
        let mut scores = vec![0.0f32; g * g * 80];
        let mut dists = vec![-20.0f32; g * g * 44];
        let i = 3 * g + 2;
        scores[i * 80 + 56] = 0.9;
        for k in 0..4 {
            dists[i * 44 + k * 11 + 2] = 20.0;
        }
        let mut out = Vec::new();
        decode_level(&scores, &dists, g, &[56, 59], 0.5, &mut out);
        assert_eq!(out.len(), 1);
        let b = out[0];
        let (cx, cy) = (2.5 * 32.0, 3.5 * 32.0);
        assert!((b.x0 - (cx - 64.0)).abs() < 0.01 && (b.y1 - (cy + 64.0)).abs() < 0.01, "{b:?}");
    }

    #[test]
    fn nms_keeps_the_best_of_overlapping_boxes_per_class() {
        let b = |x: f32, class: usize, score: f32| RawBox { x0: x, y0: 0.0, x1: x + 10.0, y1: 10.0, class, score };
        let kept = nms(vec![b(0.0, 1, 0.5), b(1.0, 1, 0.9), b(1.0, 2, 0.4), b(30.0, 1, 0.3)], 0.5);
        assert_eq!(kept.len(), 3);
        assert_eq!(kept[0].score, 0.9);
    }
}
