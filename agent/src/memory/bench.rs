//! `mcnav bench memory`: per-step cost of the cognitive-map update + strategy selection on a synthetic room
//! (ray-cast boxes at 640×480, see [`super::synth`]). Rendering and detection are excluded; the VLM is a
//! constant-answer stub (its own latency is the VLM layer's, recorded by its stats), and a decision is made at
//! every step (the agent makes one every 20 steps: a worst case).

use super::synth::{detections, look_at, render, SynthBox};
use super::{s_spa, select, CognitiveMap, MemoryConfig, Scored, SelectParams};
use crate::vlm::VlmImage;
use api::RgbImage;
use api::SensorSpec;
use glam::Vec3;
use std::time::Instant;

#[derive(Clone, Debug)]
pub struct MemoryBenchResult {
    pub steps: usize,
    pub median_ms: f64,
    pub p95_ms: f64,
    pub nodes: usize,
    pub candidates: usize,
}

fn room() -> Vec<SynthBox> {
    let b = |id: u32, c: &str, x: f32, z: f32, sx: f32, sy: f32, sz: f32| SynthBox {
        id,
        category: c.into(),
        min: Vec3::new(x - sx / 2.0, 0.0, z - sz / 2.0),
        max: Vec3::new(x + sx / 2.0, sy, z + sz / 2.0),
    };
    vec![
        b(1, "chair", -1.0, -3.0, 0.5, 0.9, 0.5),
        b(2, "chair", 0.0, -3.0, 0.5, 0.9, 0.5),
        b(3, "table", -0.5, -3.8, 1.6, 0.75, 0.9),
        b(4, "sofa", 2.5, -2.0, 0.9, 0.8, 2.0),
        b(5, "tv_monitor", -2.8, -1.5, 0.1, 1.2, 1.0),
        b(6, "plant", 2.5, -4.5, 0.4, 1.0, 0.4),
        b(7, "bed", -2.5, -5.0, 1.6, 0.6, 2.0),
        b(8, "lamp", 1.5, -5.2, 0.3, 1.5, 0.3),
        b(9, "nightstand", -1.3, -5.6, 0.5, 0.5, 0.4),
        b(10, "cabinet", 0.8, -0.2, 1.0, 1.0, 0.4),
    ]
}

/// Walk a circle around the room for `steps` frames; time update + selection per frame.
pub fn bench_memory(steps: usize) -> MemoryBenchResult {
    let sensor = SensorSpec::default();
    let boxes = room();
    let mut map = CognitiveMap::new(&MemoryConfig::default());
    map.reset(&[]);
    let img = VlmImage::new(RgbImage { width: sensor.width, height: sensor.height, rgb: vec![0; (sensor.width * sensor.height * 3) as usize] });
    let c_llm: Vec<String> = ["table", "chair", "tv_monitor"].iter().map(|s| s.to_string()).collect();
    let params = SelectParams { gr: true, mgr: true, tau_rev: 0.7, tau_ree: 0.5 };
    let mut times = Vec::with_capacity(steps);
    for k in 0..steps {
        let a = k as f32 / steps.max(1) as f32 * std::f32::consts::TAU * 2.0;
        let from = (0.2 * a.cos(), -2.8 + 0.2 * a.sin());
        let target = (3.0 * (a * 1.7).cos(), -2.8 + 3.0 * (a * 1.7).sin());
        let pose = look_at(from, target);
        let (depth, ids) = render(&boxes, &sensor, &pose);
        let dets = detections(&boxes, &ids, sensor.width, 60, 0.8);
        let t = Instant::now();
        map.update(&dets, &depth, &sensor, &pose, k as u32, &mut || img.clone());
        let rev = || {
            map.by_category("chair").map(|n| Scored { node: n.id, score: (0.5 + 0.5 + s_spa(&map.neighbour_categories(n.id, 1.5), &c_llm)) / 3.0 }).collect()
        };
        let ree = || map.nodes().filter(|n| c_llm.contains(&n.category)).map(|n| Scored { node: n.id, score: 0.4 }).collect();
        std::hint::black_box(select(params, rev, ree));
        times.push(t.elapsed().as_secs_f64() * 1e3);
    }
    let mut s = times.clone();
    s.sort_by(f64::total_cmp);
    let q = |p: f64| s.get(((s.len() as f64 - 1.0) * p).round() as usize).copied().unwrap_or(0.0);
    MemoryBenchResult { steps, median_ms: q(0.5), p95_ms: q(0.95), nodes: map.nodes().count(), candidates: map.candidates().len() }
}

#[cfg(test)]
mod tests {
    #[test]
    fn bench_runs_and_builds_the_room() {
        let r = super::bench_memory(24);
        assert!(r.nodes >= 5, "{r:?}");
    }
}
