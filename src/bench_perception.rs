//! `mcnav bench perception`: the NanoDet path (pre-processing, inference, decoding, NMS) per runtime, on views
//! of the bundled homes; `--dump DIR` writes the input tensors and the first runtime's raw outputs for
//! `agent/scripts/nanodet_vs_ort.py`, which times ONNX Runtime on the same inputs.

use agent::config::{NanodetConfig, NanodetRuntime};
use agent::perception::nanodet::{NanodetDetector, COCO_TO_PROJECT, INPUT, STAGES};
use anyhow::{bail, Context, Result};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sim::render::Backend;
use sim::simulator::{SimConfig, Simulator};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

pub struct PerceptionBench<'a> {
    pub scenes: &'a Path,
    pub views_per_home: usize,
    pub seed: u64,
    /// `rten`, `tract` or `both` (rten first).
    pub runtime: &'a str,
    pub repeats: usize,
    pub dump: Option<PathBuf>,
    pub backend: Backend,
}

/// The bundled homes: the `root/NAME/NAME.glb` scenes of [`bench::task::generate::find_scenes`].
fn homes(root: &Path) -> Result<Vec<PathBuf>> {
    let out: Vec<PathBuf> = bench::task::generate::find_scenes(root)
        .map_err(anyhow::Error::msg)?
        .into_iter()
        .map(|e| e.path)
        .filter(|p| p.extension().is_some_and(|x| x == "glb"))
        .collect();
    if out.is_empty() {
        bail!("{}: no <name>/<name>.glb homes", root.display());
    }
    Ok(out)
}

/// `views` 640×480 RGB frames of a home from seeded navigable points and headings.
fn views(path: &Path, views: usize, seed: u64, backend: Backend) -> Result<Vec<Vec<u8>>> {
    let scene = crate::load_scene(path)?;
    let mut sim = Simulator::new(scene, SimConfig { backend, ..Default::default() }).map_err(|e| anyhow::anyhow!("{e}"))?;
    sim.set_read_ids(false);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut out = Vec::with_capacity(views);
    for _ in 0..views {
        let p = {
            let nm = sim.navmesh().map_err(|e| anyhow::anyhow!("{e}"))?;
            nm.random_point(&mut rng, nm.main_island()).context("home has no navigable point")?
        };
        sim.set_state(p, rng.random_range(0.0..std::f32::consts::TAU));
        out.push(sim.observe().map_err(|e| anyhow::anyhow!("{e}"))?.rgb.clone());
    }
    Ok(out)
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    if v.is_empty() {
        0.0
    } else {
        v[v.len() / 2]
    }
}

pub fn run(b: &PerceptionBench) -> Result<()> {
    let runtimes: Vec<NanodetRuntime> = match b.runtime {
        "rten" => vec![NanodetRuntime::Rten],
        "tract" => vec![NanodetRuntime::Tract],
        "both" => vec![NanodetRuntime::Rten, NanodetRuntime::Tract],
        other => bail!("--runtime {other}: expected rten, tract or both"),
    };
    if b.views_per_home == 0 || b.repeats == 0 {
        bail!("--views and --repeats must be at least 1");
    }
    let mut frames = Vec::new();
    for (i, h) in homes(b.scenes)?.iter().enumerate() {
        let v = views(h, b.views_per_home, b.seed.wrapping_add(i as u64), b.backend)?;
        println!("home {}: {} views", h.display(), v.len());
        frames.extend(v);
    }
    let classes: Vec<usize> = COCO_TO_PROJECT.iter().map(|(i, _)| *i).collect();
    println!("frames: {} (640x480 RGB -> [1, 3, {INPUT}, {INPUT}]), each detected {} time(s), one thread", frames.len(), b.repeats);
    let mut totals = Vec::new();
    for (k, &rt) in runtimes.iter().enumerate() {
        let cfg = NanodetConfig { runtime: rt, ..Default::default() };
        let t = Instant::now();
        let mut det = NanodetDetector::load(&cfg).map_err(|e| anyhow::anyhow!("{}", e.0))?;
        let load_s = t.elapsed().as_secs_f64();
        // Warm-up outside the timing.
        det.raw_detect(&frames[0], 640, 480, &classes, cfg.score_threshold).map_err(|e| anyhow::anyhow!("{}", e.0))?;
        let mut stage_ms: Vec<Vec<f64>> = vec![Vec::new(); STAGES.len()];
        let mut total_ms = Vec::new();
        let mut boxes = 0usize;
        for _ in 0..b.repeats {
            for f in &frames {
                let t = Instant::now();
                boxes += det.raw_detect(f, 640, 480, &classes, cfg.score_threshold).map_err(|e| anyhow::anyhow!("{}", e.0))?.len();
                total_ms.push(1e3 * t.elapsed().as_secs_f64());
                for (s, v) in stage_ms.iter_mut().zip(det.last_stage_seconds) {
                    s.push(1e3 * v);
                }
            }
        }
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
        let stages: Vec<String> = STAGES.iter().zip(&stage_ms).map(|(n, v)| format!("{n} {:.2}", mean(v))).collect();
        let (m, med) = (mean(&total_ms), median(&mut total_ms.clone()));
        println!("{}: load {load_s:.2} s; ms/frame mean {m:.2} median {med:.2}; stages (mean ms): {}; boxes {boxes}", rt.as_str(), stages.join(", "));
        totals.push((rt, m));
        if k == 0 {
            if let Some(dir) = &b.dump {
                dump(dir, &mut det, &frames, rt, mean(&stage_ms[1]), mean(&stage_ms[0]))?;
            }
        }
    }
    if let [(a, ta), (bb, tb)] = totals[..] {
        println!("{}_over_{}={:.2}", bb.as_str(), a.as_str(), tb / ta);
    }
    println!("detect_ms_per_frame={:.2}", totals[0].1);
    Ok(())
}

/// `DIR/inputs.f32` (N × 3 × 416 × 416, little-endian), `DIR/outputs.f32` (each frame's six outputs in the
/// model's order, concatenated) and `DIR/meta.json` (shapes, the runtime and its mean inference time).
fn dump(dir: &Path, det: &mut NanodetDetector, frames: &[Vec<u8>], rt: NanodetRuntime, inference_ms: f64, preprocess_ms: f64) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| dir.display().to_string())?;
    let create = |name: &str| {
        let p = dir.join(name);
        std::fs::File::create(&p).map(std::io::BufWriter::new).with_context(|| p.display().to_string())
    };
    let (mut inputs, mut outputs) = (create("inputs.f32")?, create("outputs.f32")?);
    let mut shapes = Vec::new();
    for f in frames {
        let (x, outs) = det.raw_outputs(f, 640, 480).map_err(|e| anyhow::anyhow!("{}", e.0))?;
        for v in &x {
            inputs.write_all(&v.to_le_bytes())?;
        }
        shapes = outs.iter().map(|(s, _)| s.clone()).collect();
        for (_, v) in &outs {
            for x in v {
                outputs.write_all(&x.to_le_bytes())?;
            }
        }
    }
    inputs.flush()?;
    outputs.flush()?;
    let meta = serde_json::json!({
        "frames": frames.len(),
        "input_shape": [1, 3, INPUT, INPUT],
        "output_shapes": shapes,
        "runtime": rt.as_str(),
        "runtime_inference_ms_mean": inference_ms,
        "runtime_preprocess_ms_mean": preprocess_ms,
        "threads": 1,
    });
    let meta_path = dir.join("meta.json");
    std::fs::write(&meta_path, serde_json::to_string_pretty(&meta)?).with_context(|| meta_path.display().to_string())?;
    println!("dumped {} frames to {}", frames.len(), dir.display());
    Ok(())
}
