//! Benchmarks behind `mcnav bench fmm` (the agent's step timings behind `mcnav bench agent` come from
//! [`crate::policy::McnavBase::timings`] while the one episode runner runs it).
//!
//! - [`fmm_grid`]: the benchmark's 720 × 720 masked grid (rooms with doors, seeded clutter, a goal disk); written
//!   and read as binary PGM (0 obstacle, 255 free, 128 goal) so `agent/scripts/fmm_vs_skfmm.py` runs
//!   scikit-fmm on the very same grid.
//! - [`bench_fmm`]: median wall time of full-grid FMM solves from the goal.

use crate::planning::fmm::Fmm;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::io::Write;
use std::path::Path;
use std::time::Instant;

pub const GRID: usize = 720;

/// A grid: `mask[i]` 0 obstacle, 255 free, 128 goal.
#[derive(Clone, Debug, PartialEq)]
pub struct BenchGrid {
    pub width: usize,
    pub height: usize,
    pub cells: Vec<u8>,
}

impl BenchGrid {
    pub fn traversable(&self) -> Vec<u8> {
        self.cells.iter().map(|&c| (c != 0) as u8).collect()
    }
    pub fn goal_sources(&self) -> Vec<(u32, f32)> {
        self.cells.iter().enumerate().filter(|(_, &c)| c == 128).map(|(i, _)| (i as u32, 0.0)).collect()
    }
    pub fn write_pgm(&self, path: &Path) -> std::io::Result<()> {
        let mut f = std::fs::File::create(path)?;
        write!(f, "P5\n{} {}\n255\n", self.width, self.height)?;
        f.write_all(&self.cells)
    }
    pub fn read_pgm(path: &Path) -> Result<BenchGrid, String> {
        let bytes = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
        let err = || format!("{}: not a binary PGM (P5, maxval 255)", path.display());
        // Header: four whitespace-separated tokens.
        let mut tokens = Vec::new();
        let mut i = 0;
        while tokens.len() < 4 && i < bytes.len() {
            while i < bytes.len() && bytes[i].is_ascii_whitespace() {
                i += 1;
            }
            let s = i;
            while i < bytes.len() && !bytes[i].is_ascii_whitespace() {
                i += 1;
            }
            tokens.push(String::from_utf8_lossy(&bytes[s..i]).to_string());
        }
        if tokens.len() < 4 || tokens[0] != "P5" || tokens[3] != "255" {
            return Err(err());
        }
        let w: usize = tokens[1].parse().map_err(|_| err())?;
        let h: usize = tokens[2].parse().map_err(|_| err())?;
        let data = &bytes[i + 1..];
        if data.len() != w * h {
            return Err(format!("{}: {} data bytes for {w}x{h}", path.display(), data.len()));
        }
        Ok(BenchGrid { width: w, height: h, cells: data.to_vec() })
    }
}

/// The benchmark grid: a 6 × 6 block of 6 m rooms (walls 2 cells thick, a 1 m door in each wall), 300 seeded
/// furniture boxes, and a goal disk of radius 3 cells in a central room.
pub fn fmm_grid(seed: u64) -> BenchGrid {
    let n = GRID;
    let mut g = vec![255u8; n * n];
    let room = n / 6;
    for k in 0..=6 {
        let p = (k * room).min(n - 2);
        for t in 0..n {
            for d in 0..2 {
                g[t * n + p + d] = 0; // vertical wall
                g[(p + d) * n + t] = 0; // horizontal wall
            }
        }
    }
    // Doors in the middle of every wall segment between rooms.
    for k in 1..6 {
        let p = k * room;
        for seg in 0..6 {
            let mid = seg * room + room / 2;
            for t in mid - 10..mid + 10 {
                for d in 0..2 {
                    g[t * n + p + d] = 255;
                    g[(p + d) * n + t] = 255;
                }
            }
        }
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    for _ in 0..300 {
        let (w, h) = (rng.random_range(6..30), rng.random_range(6..30));
        let (x, y) = (rng.random_range(4..n - w - 4), rng.random_range(4..n - h - 4));
        for yy in y..y + h {
            for xx in x..x + w {
                g[yy * n + xx] = 0;
            }
        }
    }
    let (cx, cy) = (room * 3 - room / 2, room * 3 - room / 2);
    for dy in -6i32..=6 {
        for dx in -6i32..=6 {
            let i = (cy as i32 + dy) as usize * n + (cx as i32 + dx) as usize;
            if dx * dx + dy * dy <= 9 {
                g[i] = 128;
            } else if g[i] == 0 {
                g[i] = 255; // keep the goal's surroundings free
            }
        }
    }
    BenchGrid { width: n, height: n, cells: g }
}

/// Time `runs` full-grid solves (after one warm-up) and print a report; returns the median (ms). With
/// `write_field`, the last field is written as little-endian f32 (+∞ unreached).
pub fn bench_fmm(grid: &BenchGrid, runs: usize, order: u8, write_field: Option<&Path>) -> Result<f64, String> {
    let trav = grid.traversable();
    let src = grid.goal_sources();
    if src.is_empty() {
        return Err("grid has no goal cells (value 128)".into());
    }
    let mut fmm = Fmm::new();
    fmm.solve(grid.width, grid.height, &trav, &src, order, None);
    let mut times = Vec::with_capacity(runs);
    for _ in 0..runs.max(1) {
        let t = Instant::now();
        fmm.solve(grid.width, grid.height, &trav, &src, order, None);
        times.push(t.elapsed().as_secs_f64() * 1e3);
    }
    let field = fmm.field();
    let reached = field.iter().filter(|v| v.is_finite()).count();
    let free = trav.iter().filter(|&&t| t != 0).count();
    if let Some(p) = write_field {
        let bytes: Vec<u8> = field.iter().flat_map(|v| v.to_le_bytes()).collect();
        std::fs::write(p, bytes).map_err(|e| format!("{}: {e}", p.display()))?;
    }
    let q = |p: f64| api::math::percentile(&times, p).unwrap_or(f64::NAN);
    let med = q(0.5);
    println!("grid: {}x{} ({free} traversable cells, {} goal cells, {reached} reached)", grid.width, grid.height, src.len());
    println!("fmm: order {order}, bucket-queue narrow band, {} runs", times.len());
    println!("fmm_ms: min {:.2}  median {med:.2}  max {:.2}", q(0.0), q(1.0));
    println!("fmm_ms_median={med:.3}");
    Ok(med)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_round_trips_through_pgm_and_is_mostly_reachable() {
        let g = fmm_grid(0);
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("g.pgm");
        g.write_pgm(&p).unwrap();
        assert_eq!(BenchGrid::read_pgm(&p).unwrap(), g);
        let mut f = Fmm::new();
        let field = f.solve(g.width, g.height, &g.traversable(), &g.goal_sources(), 2, None);
        let free = g.cells.iter().filter(|&&c| c != 0).count();
        let reached = field.iter().filter(|v| v.is_finite()).count();
        assert!(reached as f32 > 0.9 * free as f32, "{reached} of {free}");
    }
}
