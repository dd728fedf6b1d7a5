//! `mcnav bench video`: per-frame cost of composing and encoding a video frame against rendering the observation,
//! on a random walk (the same walk as `mcnav bench sim`).

use super::canvas::Canvas;
use super::compose::{Compositor, EpisodeInfo};
use super::encode::{write_mp4, H264Encoder};
use super::map::HarnessMap;
use bench::runner::StepFrame;
use rand::{Rng, SeedableRng};
use sim::body::Action;
use sim::scene::Scene;
use sim::simulator::{SimConfig, Simulator};
use std::path::Path;
use std::time::Instant;

#[derive(Clone, Debug)]
pub struct VideoBench {
    pub frames: usize,
    pub obs_size: (u32, u32),
    pub video_size: (u32, u32),
    pub renderer: String,
    /// Render + readback of RGB, depth and ids, per frame.
    pub render_ms: f64,
    /// Map update + panel composition + frame hash, per frame.
    pub compose_ms: f64,
    /// RGB→YUV + H.264 encode, per frame.
    pub encode_ms: f64,
    pub mux_ms: f64,
    pub bytes: u64,
}

pub fn bench_video(scene: Scene, cfg: SimConfig, steps: usize, seed: u64, out: &Path) -> Result<VideoBench, String> {
    let sensor = cfg.sensor.clone();
    let mut sim = Simulator::new(scene, cfg).map_err(|e| e.to_string())?;
    let start = {
        let nm = sim.navmesh().map_err(|e| e.to_string())?;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        nm.random_point(&mut rng, nm.main_island()).ok_or("scene has no navigable point")?
    };
    sim.set_state(start, 0.0);
    let comp = Compositor::new(sensor.width, sensor.height);
    let l = comp.layout;
    let pos = sim.state.position;
    let mut map = HarnessMap::new(sim.navmesh().map_err(|e| e.to_string())?, pos, &[], &[], l.map.w.min(l.map.h), l.map.h);
    let info = EpisodeInfo {
        key: "bench:0".into(),
        agent: "random-walk".into(),
        task: "ON".into(),
        goal: "chair".into(),
        max_steps: steps as u32,
        success_distance: 0.1,
        depth_range: (sensor.min_depth_m, sensor.max_depth_m),
        ..Default::default()
    };
    let mut enc = H264Encoder::new(l.width, l.height)?;
    let mut canvas = Canvas::new(l.width, l.height, [0, 0, 0]);
    let goal_ids: Vec<u32> = sim.scene.semantics.instances.iter().filter(|i| i.category == "chair").map(|i| i.id).collect();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    sim.observe().map_err(|e| e.to_string())?; // warm-up (shader compilation)
    let (mut tr, mut tc, mut te) = (0.0f64, 0.0f64, 0.0f64);
    for k in 0..steps {
        let t = Instant::now();
        let frame = sim.observe().map_err(|e| e.to_string())?.clone();
        let t1 = Instant::now();
        tr += (t1 - t).as_secs_f64();
        let a = match rng.random_range(0..10) {
            0..=5 => Action::MoveForward,
            6 | 7 => Action::TurnLeft,
            _ => Action::TurnRight,
        };
        let sf = StepFrame {
            step: k as u32,
            frame: &frame,
            state: sim.state,
            action: Some(a),
            distance_to_goal: 3.0,
            collided: false,
            collisions: 0,
            path_length: 0.0,
            goal_ids: &goal_ids,
            events: &[],
            agent_map: None,
            agent_overlay: None,
            outcome: None,
        };
        map.observe(&sim.state, &frame, &sensor);
        comp.compose(&mut canvas, &sf, &info, &map, Some("explore"));
        let mut h = xxhash_rust::xxh3::Xxh3::new();
        super::recorder::hash_raw(&mut h, &frame);
        let t2 = Instant::now();
        tc += (t2 - t1).as_secs_f64();
        enc.encode_rgb(&canvas.rgb)?;
        te += t2.elapsed().as_secs_f64();
        sim.step(a).map_err(|e| e.to_string())?;
    }
    let t = Instant::now();
    let bytes = write_mp4(out, &enc.finish())?;
    let n = steps.max(1) as f64;
    Ok(VideoBench {
        frames: steps,
        obs_size: (sensor.width, sensor.height),
        video_size: (l.width, l.height),
        renderer: sim.ctx.describe(),
        render_ms: tr * 1e3 / n,
        compose_ms: tc * 1e3 / n,
        encode_ms: te * 1e3 / n,
        mux_ms: t.elapsed().as_secs_f64() * 1e3,
        bytes,
    })
}
