//! `mcnav bench navmesh`: per bundled home, the Detour bake time against the voxel heightfield's, geodesic
//! distances of seeded point pairs drawn on the Detour main island, measured on both (median and p99 relative
//! difference where both reach; pairs only Detour connects, e.g. across its 0.2 m voxel steps; pairs Detour does not
//! connect), and the per-step cost of habitat-sim's `try_step` against the physics sweep on the same moves.

use anyhow::{bail, Result};
use glam::Vec3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sim::nav::{NavMesh, PathFinder};
use sim::physics::CollisionWorld;
use sim::simulator::SimConfig;
use std::path::Path;
use std::time::Instant;

pub struct NavmeshBench<'a> {
    pub scenes: &'a Path,
    pub pairs: usize,
    pub moves: usize,
    pub seed: u64,
}

fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

pub fn run(b: &NavmeshBench) -> Result<()> {
    let homes = bench::task::generate::find_scenes(b.scenes).map_err(anyhow::Error::msg)?;
    if homes.is_empty() {
        bail!("{}: no scenes", b.scenes.display());
    }
    let cfg = SimConfig::default();
    println!(
        "body: radius {} m, height {} m, max climb {} m; {} pairs and {} moves per home, seed {}",
        cfg.body.radius_m, cfg.body.height_m, cfg.body.max_climb_m, b.pairs, b.moves, b.seed
    );
    println!();
    println!("| home | triangles | Detour bake s | heightfield bake s | Detour polys / islands | pairs | median rel. diff | p99 rel. diff | reachable on Detour only | unreachable on Detour | try_step µs | physics µs | physics / try_step |");
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    let mut all_rel = Vec::new();
    let mut ratios = Vec::new();
    for h in &homes {
        let scene = sim::scene::load(&h.path).map_err(|e| anyhow::anyhow!("{e}"))?;
        let tris: Vec<[Vec3; 3]> = scene.triangles().collect();
        let t = Instant::now();
        let pf = PathFinder::build(&tris, &cfg.recast_settings()).map_err(anyhow::Error::msg)?;
        let bake_detour = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let hf = NavMesh::build(&tris, &cfg.navmesh_settings()).map_err(anyhow::Error::msg)?;
        let bake_hf = t.elapsed().as_secs_f64();
        let world = CollisionWorld::new(&scene).map_err(|e| anyhow::anyhow!("{e}"))?;
        let mut rng = ChaCha8Rng::seed_from_u64(b.seed);
        let main = pf.largest_island();
        // Pairs drawn on the Detour main island; the heightfield measures from the same points.
        let (mut rel, mut detour_only, mut other) = (Vec::new(), 0usize, 0usize);
        for _ in 0..b.pairs {
            let (Some(a), Some(c)) = (pf.random_navigable_point(&mut rng, main, 10), pf.random_navigable_point(&mut rng, main, 10)) else { continue };
            let d = pf.geodesic_distance(a, &[c]);
            let e = hf.geodesic_distance(a, &[c]);
            match (d.is_finite(), e.is_finite()) {
                (true, true) if d > 0.5 => rel.push(((e - d).abs() / d) as f64),
                (true, true) => {}
                (true, false) => detour_only += 1,
                (false, _) => other += 1,
            }
        }
        rel.sort_by(f64::total_cmp);
        all_rel.extend(rel.iter().copied());
        // The same forward moves from the same poses through both motion models.
        let moves: Vec<(Vec3, Vec3)> = (0..b.moves)
            .filter_map(|_| {
                let p = pf.random_navigable_point(&mut rng, main, 10)?;
                let yaw: f32 = rng.random_range(-std::f32::consts::PI..std::f32::consts::PI);
                Some((p, Vec3::new(-yaw.sin(), 0.0, -yaw.cos()) * cfg.body.forward_step_m))
            })
            .collect();
        let t = Instant::now();
        let mut sink = 0.0f32;
        for (p, d) in &moves {
            sink += pf.try_step(*p, *p + *d, cfg.body.sliding).x;
        }
        let try_us = t.elapsed().as_secs_f64() * 1e6 / moves.len().max(1) as f64;
        let shape = cfg.body.shape();
        let t = Instant::now();
        for (p, d) in &moves {
            sink += world.move_body(&shape, *p, *d, cfg.body.sliding).end.x;
        }
        let phys_us = t.elapsed().as_secs_f64() * 1e6 / moves.len().max(1) as f64;
        std::hint::black_box(sink);
        ratios.push(phys_us / try_us);
        println!(
            "| {} | {} | {:.2} | {:.2} | {} / {} | {} | {:.3} | {:.3} | {} | {} | {:.1} | {:.1} | {:.1} |",
            h.scene_id.split('/').next().unwrap_or(&h.scene_id),
            tris.len(),
            bake_detour,
            bake_hf,
            pf.polygon_count(),
            pf.island_count(),
            rel.len(),
            quantile(&rel, 0.5),
            quantile(&rel, 0.99),
            detour_only,
            other,
            try_us,
            phys_us,
            phys_us / try_us
        );
    }
    all_rel.sort_by(f64::total_cmp);
    println!();
    println!(
        "all homes: {} pairs (geodesic > 0.5 m), heightfield vs Detour relative difference median {:.3}, p99 {:.3}",
        all_rel.len(),
        quantile(&all_rel, 0.5),
        quantile(&all_rel, 0.99)
    );
    ratios.sort_by(f64::total_cmp);
    println!("geodesic_rel_diff_median={:.4}", quantile(&all_rel, 0.5));
    println!("physics_over_try_step_median={:.2}", quantile(&ratios, 0.5));
    Ok(())
}
