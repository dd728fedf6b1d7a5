//! `mcnav bench sim`: steps/s of physics + render + readback for random-walk bodies in one scene, with the
//! renderer's options as baselines (culling, id readback) and batched environments (`--envs N`).

use anyhow::{bail, Context, Result};
use api::Action;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sim::batch::BatchSimulator;
use sim::render::{Backend, RenderContext};
use sim::simulator::{SimConfig, Simulator};
use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

pub struct SimBench<'a> {
    pub scene: &'a Path,
    pub steps: usize,
    pub seed: u64,
    /// `on`, `off` or `both` (off then on).
    pub cull: &'a str,
    /// `on`, `off` or `both` (on then off).
    pub ids: &'a str,
    pub envs: usize,
    pub backend: Backend,
    pub config: SimConfig,
}

/// Most environments one bench opens (each separate environment of the baseline has its own device).
const MAX_ENVS: usize = 64;

/// The walk's action for one step: 60 % forward, 40 % turns.
fn walk_action(rng: &mut ChaCha8Rng) -> Action {
    match rng.random_range(0..10) {
        0..=5 => Action::MoveForward,
        6 | 7 => Action::TurnLeft,
        _ => Action::TurnRight,
    }
}

/// Environment `i`'s start (a navigable point drawn from the seed and `i`) and its walk's random generator.
fn env_start(sim: &mut Simulator, seed: u64, i: usize) -> Result<(glam::Vec3, ChaCha8Rng)> {
    let nm = sim.navmesh().map_err(|e| anyhow::anyhow!("{e}"))?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed.wrapping_add(i as u64 * 7919));
    let p = nm.random_point(&mut rng, nm.main_island()).context("scene has no navigable point")?;
    Ok((p, ChaCha8Rng::seed_from_u64(seed.wrapping_add(i as u64))))
}

fn modes(flag: &str, first: bool) -> Vec<bool> {
    match flag {
        "both" => vec![first, !first],
        "off" => vec![false],
        _ => vec![true],
    }
}

pub fn run(b: &SimBench) -> Result<()> {
    if b.envs == 0 || b.envs > MAX_ENVS {
        bail!("--envs {}: must be within 1..={MAX_ENVS} (the baseline opens one device per environment)", b.envs);
    }
    if b.steps == 0 {
        bail!("--steps must be at least 1");
    }
    let s = crate::load_scene(b.scene)?;
    let tris = s.triangle_count();
    println!("scene: {} ({tris} triangles)", b.scene.display());
    if b.envs == 1 {
        single(b, s)
    } else {
        batched(b, Arc::new(s))
    }
}

/// One environment; every combination of the `--cull` and `--ids` modes on the same walk.
fn single(b: &SimBench, s: sim::scene::Scene) -> Result<()> {
    let mut sim = Simulator::new(s, b.config.clone()).map_err(|e| anyhow::anyhow!("{e}"))?;
    let (start, _) = env_start(&mut sim, b.seed, 0)?;
    println!("draws before culling: {}", sim.renderer.draw_count());
    println!("renderer: {}", sim.ctx.describe());
    println!("sensor: {}x{} rgb+depth(+instance ids when read)", sim.config.sensor.width, sim.config.sensor.height);
    let mut rates = Vec::new();
    for cull in modes(b.cull, false) {
        for ids in modes(b.ids, true) {
            let r = sim.renderer_mut().context("the renderer is shared")?;
            r.cull = cull;
            r.front_to_back = cull;
            sim.set_read_ids(ids);
            sim.set_state(start, 0.0);
            let mut rng = ChaCha8Rng::seed_from_u64(b.seed);
            // Warm-up frame (shader JIT on llvmpipe) outside the timing.
            sim.observe().map_err(|e| anyhow::anyhow!("{e}"))?;
            let (mut t_phys, mut t_render, mut t_count) = (0.0f64, 0.0f64, 0.0f64);
            let (mut collisions, mut drawn_tris) = (0, 0usize);
            let t0 = Instant::now();
            for _ in 0..b.steps {
                let a = walk_action(&mut rng);
                let t = Instant::now();
                if sim.step(a).map_err(|e| anyhow::anyhow!("{e}"))?.collided {
                    collisions += 1;
                }
                t_phys += t.elapsed().as_secs_f64();
                let t = Instant::now();
                sim.observe().map_err(|e| anyhow::anyhow!("{e}"))?;
                t_render += t.elapsed().as_secs_f64();
                let t = Instant::now();
                drawn_tris += sim.renderer.drawn(&sim.target, &sim.camera_pose()).1;
                t_count += t.elapsed().as_secs_f64();
            }
            // The triangle count is bookkeeping for this report, not part of a step.
            let secs = t0.elapsed().as_secs_f64() - t_count;
            let on_off = |v: bool| if v { "on" } else { "off" };
            println!(
                "cull {} ids {}: steps: {}  collisions: {collisions}  seconds: {secs:.3}  triangles_drawn_per_step: {}",
                on_off(cull),
                on_off(ids),
                b.steps,
                drawn_tris / b.steps
            );
            println!("  physics_ms_per_step: {:.3}  render_readback_ms_per_step: {:.3}", 1e3 * t_phys / b.steps as f64, 1e3 * t_render / b.steps as f64);
            rates.push((cull, ids, b.steps as f64 / secs));
        }
    }
    // Each pair of runs that differ in one setting: its ratio, tagged with the other setting when that varies.
    let rate = |c: bool, i: bool| rates.iter().find(|r| r.0 == c && r.1 == i).map(|r| r.2);
    let tag = |name: &str, v: bool, varies: bool| if varies { format!(" ({name} {})", if v { "on" } else { "off" }) } else { String::new() };
    for &(_, ids, r) in rates.iter().filter(|r| b.cull == "both" && r.0) {
        if let Some(off) = rate(false, ids) {
            println!("cull_on_over_off={:.2}{}", r / off, tag("ids", ids, b.ids == "both"));
        }
    }
    for &(cull, _, r) in rates.iter().filter(|r| b.ids == "both" && !r.1) {
        if let Some(on) = rate(cull, true) {
            println!("ids_off_over_on={:.2}{}", r / on, tag("cull", cull, b.cull == "both"));
        }
    }
    println!("steps_per_s={:.1}", rates.last().map(|r| r.2).unwrap_or(0.0));
    Ok(())
}

/// `--envs N`: N separate simulators (each its own device and submission) against one [`BatchSimulator`],
/// the same N walks, culling on; `--ids` as given (`both` is refused here).
fn batched(b: &SimBench, scene: Arc<sim::scene::Scene>) -> Result<()> {
    if b.cull != "on" || b.ids == "both" {
        bail!("--envs N compares separate and batched environments with culling on and one --ids mode (on or off)");
    }
    let ids = b.ids != "off";
    let n = b.envs;
    let mut separate = Vec::with_capacity(n);
    for _ in 0..n {
        let ctx = Arc::new(RenderContext::new(b.backend).map_err(|e| anyhow::anyhow!("{e}"))?);
        separate.push(Simulator::on_device(scene.clone(), b.config.clone(), ctx, None).map_err(|e| anyhow::anyhow!("{e}"))?);
    }
    let envs: Vec<_> = (0..n).map(|_| (scene.clone(), b.config.clone())).collect();
    let mut batch = BatchSimulator::new(b.backend, &envs).map_err(|e| anyhow::anyhow!("{e}"))?;
    println!("renderer: {}", batch.context().describe());
    println!("environments: {n} (batched: {} scene upload(s) shared, one submission a step)", batch.uploads());
    let mut starts = Vec::with_capacity(n);
    for (i, sim) in separate.iter_mut().enumerate() {
        starts.push(env_start(sim, b.seed, i)?);
    }
    // Separate environments: one after another, each its own submission and wait.
    for (sim, (p, _)) in separate.iter_mut().zip(&starts) {
        sim.set_read_ids(ids);
        sim.set_state(*p, 0.0);
        sim.observe().map_err(|e| anyhow::anyhow!("{e}"))?;
    }
    let mut rngs: Vec<ChaCha8Rng> = starts.iter().map(|s| s.1.clone()).collect();
    let t0 = Instant::now();
    for _ in 0..b.steps {
        for (sim, rng) in separate.iter_mut().zip(&mut rngs) {
            sim.step(walk_action(rng)).map_err(|e| anyhow::anyhow!("{e}"))?;
            sim.observe().map_err(|e| anyhow::anyhow!("{e}"))?;
        }
    }
    let sep_s = t0.elapsed().as_secs_f64();
    // Batched: the same walks, all rendered in one submission per step.
    for (sim, (p, _)) in batch.envs.iter_mut().zip(&starts) {
        sim.set_read_ids(ids);
        sim.set_state(*p, 0.0);
    }
    batch.observe().map_err(|e| anyhow::anyhow!("{e}"))?;
    let mut rngs: Vec<ChaCha8Rng> = starts.iter().map(|s| s.1.clone()).collect();
    let t0 = Instant::now();
    for _ in 0..b.steps {
        let actions: Vec<Option<Action>> = rngs.iter_mut().map(|r| Some(walk_action(r))).collect();
        batch.step(&actions).map_err(anyhow::Error::msg)?;
        batch.observe().map_err(|e| anyhow::anyhow!("{e}"))?;
    }
    let batch_s = t0.elapsed().as_secs_f64();
    let same = separate.iter().zip(&batch.envs).all(|(a, b)| a.frame() == b.frame());
    let total = (n * b.steps) as f64;
    for (name, secs) in [("separate", sep_s), ("batched", batch_s)] {
        println!(
            "{name}: {n} envs x {} steps in {secs:.3} s: aggregate_steps_per_s {:.1}  per_env_step_latency_ms {:.2}",
            b.steps,
            total / secs,
            1e3 * secs / b.steps as f64
        );
    }
    println!("last frames identical (separate vs batched): {same}");
    println!("batched_over_separate={:.2}", sep_s / batch_s);
    println!("steps_per_s={:.1}", total / batch_s);
    Ok(())
}
