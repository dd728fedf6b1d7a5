//! Frontiers: free cells with an unknown 4-neighbour (the paper's and UniGoal's rule), kept incrementally as
//! ApexNav's frontier map does (`frontier_map2d.cpp`):
//!
//! 1. the frontier flag is recomputed only inside the region the last map update changed (grown by one cell);
//! 2. every cluster touching that region is dissolved, and its cells plus the region's unclustered frontier
//!    cells seed an 8-connected BFS that regrows clusters;
//! 3. grown clusters smaller than `min_cluster_cells` are dropped (their cells stay flagged and unclustered,
//!    to be regrown once they connect to more);
//! 4. a cluster with a cell farther than `max_cluster_radius_m` from its centroid is split recursively along
//!    its principal axis (PCA of the cell offsets), by the sign of the projection.
//!
//! Each cluster keeps its cells, centroid and bounding box; its navigation target (a reachable cell near the
//! centroid) is chosen by the planner, which knows the inflated obstacle map.

use super::{CellBox, SemanticMap};
use crate::config::FrontierConfig;

pub const NO_CLUSTER: u32 = u32::MAX;

#[derive(Clone, Debug)]
pub struct Cluster {
    pub id: u32,
    pub cells: Vec<u32>,
    /// Centroid (row, col), fractional.
    pub centroid: (f32, f32),
    pub bbox: CellBox,
}

pub struct Frontiers {
    size: usize,
    /// 1 where the cell is a frontier cell.
    pub flag: Vec<u8>,
    /// Cluster id per cell (`NO_CLUSTER` when none).
    pub cluster_of: Vec<u32>,
    clusters: Vec<Option<Cluster>>,
    free_ids: Vec<u32>,
    queue: Vec<u32>,
}

impl Frontiers {
    pub fn new(size: usize) -> Frontiers {
        Frontiers { size, flag: vec![0; size * size], cluster_of: vec![NO_CLUSTER; size * size], clusters: Vec::new(), free_ids: Vec::new(), queue: Vec::new() }
    }

    pub fn reset(&mut self) {
        self.flag.fill(0);
        self.cluster_of.fill(NO_CLUSTER);
        self.clusters.clear();
        self.free_ids.clear();
    }

    pub fn clusters(&self) -> impl Iterator<Item = &Cluster> {
        self.clusters.iter().flatten()
    }
    pub fn cluster(&self, id: u32) -> Option<&Cluster> {
        self.clusters.get(id as usize).and_then(|c| c.as_ref())
    }
    pub fn len(&self) -> usize {
        self.clusters().count()
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    #[inline]
    fn is_frontier_cell(map: &SemanticMap, r: i32, c: i32) -> bool {
        let s = map.size as i32;
        let i = map.index(r, c);
        if !map.is_free(i) {
            return false;
        }
        let unknown = |rr: i32, cc: i32| rr >= 0 && cc >= 0 && rr < s && cc < s && map.explored[map.index(rr, cc)] == 0;
        unknown(r - 1, c) || unknown(r + 1, c) || unknown(r, c - 1) || unknown(r, c + 1)
    }

    /// Update after a map change in `changed` (from [`SemanticMap::take_changed`]). Returns the region rescanned.
    pub fn update(&mut self, map: &SemanticMap, changed: CellBox, cfg: &FrontierConfig) -> CellBox {
        if changed.is_empty() {
            return changed;
        }
        let region = changed.expand(1, self.size);
        // 1. Recompute flags in the region.
        for r in region.r0..=region.r1 {
            for c in region.c0..=region.c1 {
                let i = map.index(r, c);
                self.flag[i] = Self::is_frontier_cell(map, r, c) as u8;
            }
        }
        // 2. Dissolve clusters touching the region (their bbox grown by one so that new neighbours merge).
        let mut seeds: Vec<u32> = Vec::new();
        for slot in 0..self.clusters.len() {
            let touch = matches!(&self.clusters[slot], Some(cl) if cl.bbox.expand(1, self.size).intersects(&region));
            if touch {
                let cl = self.clusters[slot].take().unwrap();
                for &i in &cl.cells {
                    self.cluster_of[i as usize] = NO_CLUSTER;
                    if self.flag[i as usize] != 0 {
                        seeds.push(i);
                    }
                }
                self.free_ids.push(slot as u32);
            }
        }
        for r in region.r0..=region.r1 {
            for c in region.c0..=region.c1 {
                let i = map.index(r, c);
                if self.flag[i] != 0 && self.cluster_of[i] == NO_CLUSTER {
                    seeds.push(i as u32);
                } else if self.flag[i] == 0 && self.cluster_of[i] != NO_CLUSTER {
                    // Should not happen (its cluster touched the region), but keep the invariant.
                    self.cluster_of[i] = NO_CLUSTER;
                }
            }
        }
        // 3. Regrow by 8-connected BFS over unclustered frontier cells.
        const GROWING: u32 = NO_CLUSTER - 1;
        let s = self.size as i32;
        for seed in seeds {
            if self.cluster_of[seed as usize] != NO_CLUSTER || self.flag[seed as usize] == 0 {
                continue;
            }
            self.queue.clear();
            self.queue.push(seed);
            self.cluster_of[seed as usize] = GROWING;
            let mut head = 0;
            while head < self.queue.len() {
                let i = self.queue[head] as i32;
                head += 1;
                let (r, c) = (i / s, i % s);
                for dr in -1..=1 {
                    for dc in -1..=1 {
                        let (rr, cc) = (r + dr, c + dc);
                        if (dr, dc) != (0, 0) && rr >= 0 && cc >= 0 && rr < s && cc < s {
                            let j = (rr * s + cc) as usize;
                            if self.flag[j] != 0 && self.cluster_of[j] == NO_CLUSTER {
                                self.cluster_of[j] = GROWING;
                                self.queue.push(j as u32);
                            }
                        }
                    }
                }
            }
            let cells = std::mem::take(&mut self.queue);
            if cells.len() < cfg.min_cluster_cells {
                for &i in &cells {
                    self.cluster_of[i as usize] = NO_CLUSTER;
                }
                self.queue = cells;
                continue;
            }
            let max_r = cfg.max_cluster_radius_m / map.resolution_m;
            let mut parts = Vec::new();
            split_pca(cells.clone(), self.size, max_r, &mut parts);
            for part in parts {
                self.add_cluster(part);
            }
            self.queue = cells;
        }
        region
    }

    fn add_cluster(&mut self, cells: Vec<u32>) {
        let id = self.free_ids.pop().unwrap_or_else(|| {
            self.clusters.push(None);
            (self.clusters.len() - 1) as u32
        });
        let s = self.size as u32;
        let mut bbox = CellBox::EMPTY;
        let (mut sr, mut sc) = (0.0f64, 0.0f64);
        for &i in &cells {
            self.cluster_of[i as usize] = id;
            let (r, c) = ((i / s) as i32, (i % s) as i32);
            bbox.add(r, c);
            sr += r as f64;
            sc += c as f64;
        }
        let n = cells.len() as f64;
        self.clusters[id as usize] = Some(Cluster { id, centroid: ((sr / n) as f32, (sc / n) as f32), bbox, cells });
    }

    /// All clusters, recomputed from scratch (for tests: must agree with the incremental result).
    pub fn full_rebuild(&mut self, map: &SemanticMap, cfg: &FrontierConfig) {
        self.reset();
        let all = CellBox { r0: 0, c0: 0, r1: self.size as i32 - 1, c1: self.size as i32 - 1 };
        self.update(map, all, cfg);
    }
}

/// Split `cells` recursively along the principal axis until every part's cells lie within `max_r` of its
/// centroid (ApexNav `splitHorizontally`).
pub fn split_pca(cells: Vec<u32>, size: usize, max_r: f32, out: &mut Vec<Vec<u32>>) {
    let s = size as u32;
    let n = cells.len() as f64;
    let (mut mr, mut mc) = (0.0f64, 0.0f64);
    for &i in &cells {
        mr += (i / s) as f64;
        mc += (i % s) as f64;
    }
    mr /= n;
    mc /= n;
    let too_big = cells.iter().any(|&i| {
        let (dr, dc) = ((i / s) as f64 - mr, (i % s) as f64 - mc);
        dr * dr + dc * dc > (max_r as f64).powi(2)
    });
    if !too_big || cells.len() < 2 {
        out.push(cells);
        return;
    }
    let (mut srr, mut scc, mut src) = (0.0f64, 0.0f64, 0.0f64);
    for &i in &cells {
        let (dr, dc) = ((i / s) as f64 - mr, (i % s) as f64 - mc);
        srr += dr * dr;
        scc += dc * dc;
        src += dr * dc;
    }
    // Largest eigenvector of [[srr, src], [src, scc]].
    let tr = srr + scc;
    let det = srr * scc - src * src;
    let l1 = tr / 2.0 + ((tr * tr / 4.0 - det).max(0.0)).sqrt();
    let (er, ec) = if src.abs() > 1e-12 {
        (l1 - scc, src)
    } else if srr >= scc {
        (1.0, 0.0)
    } else {
        (0.0, 1.0)
    };
    let (mut a, mut b) = (Vec::new(), Vec::new());
    for &i in &cells {
        let (dr, dc) = ((i / s) as f64 - mr, (i % s) as f64 - mc);
        if dr * er + dc * ec >= 0.0 {
            a.push(i);
        } else {
            b.push(i);
        }
    }
    if a.is_empty() || b.is_empty() {
        out.push(cells);
        return;
    }
    split_pca(a, size, max_r, out);
    split_pca(b, size, max_r, out);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::MapConfig;

    fn small_map(size: usize) -> SemanticMap {
        SemanticMap::new(&MapConfig { size_cells: size, ..MapConfig::default() })
    }

    fn set_free(m: &mut SemanticMap, r0: i32, c0: i32, r1: i32, c1: i32, changed: &mut CellBox) {
        for r in r0..=r1 {
            for c in c0..=c1 {
                let i = m.index(r, c);
                m.explored[i] = 1;
                changed.add(r, c);
            }
        }
    }

    fn sorted_cluster_cells(f: &Frontiers) -> Vec<Vec<u32>> {
        let mut v: Vec<Vec<u32>> = f
            .clusters()
            .map(|c| {
                let mut x = c.cells.clone();
                x.sort();
                x
            })
            .collect();
        v.sort();
        v
    }

    #[test]
    fn hand_made_map_clusters() {
        // 60×60 map: a free room rows 10..=30, cols 10..=20 (11 wide, 21 tall) with walls on three sides;
        // the open side (col 20's right, col 21 unknown) forms one frontier line of 21 cells.
        let mut m = small_map(60);
        let mut ch = CellBox::EMPTY;
        set_free(&mut m, 10, 10, 30, 20, &mut ch);
        for r in 9..=31 {
            for c in 9..=20 {
                if r == 9 || r == 31 || c == 9 {
                    let i = m.index(r, c);
                    m.explored[i] = 1;
                    m.obstacle[i] = 1;
                    ch.add(r, c);
                }
            }
        }
        let cfg = FrontierConfig { max_cluster_radius_m: 0.65, min_cluster_cells: 3, ..Default::default() };
        let mut f = Frontiers::new(60);
        f.update(&m, ch, &cfg);
        let total: usize = f.clusters().map(|c| c.cells.len()).sum();
        assert_eq!(total, 21, "the open side's 21 cells are frontier");
        assert!(f.clusters().all(|c| c.cells.iter().all(|&i| i % 60 == 20)));
        // 21 cells = 1.05 m long > 2·0.65 m? No: the radius from the centroid is 0.5 m < 0.65: one cluster.
        assert_eq!(f.len(), 1);
        let c = f.clusters().next().unwrap();
        assert!((c.centroid.0 - 20.0).abs() < 1e-4 && (c.centroid.1 - 20.0).abs() < 1e-4, "{:?}", c.centroid);

        // A tighter split radius (0.2 m = 4 cells) splits the 21-cell line along its axis, twice: 4 parts.
        let cfg2 = FrontierConfig { max_cluster_radius_m: 0.2, min_cluster_cells: 3, ..Default::default() };
        let mut f2 = Frontiers::new(60);
        f2.full_rebuild(&m, &cfg2);
        assert_eq!(f2.len(), 4, "{:?}", sorted_cluster_cells(&f2));
        for cl in f2.clusters() {
            assert!(cl.cells.iter().all(|&i| ((i / 60) as f32 - cl.centroid.0).abs() <= 4.0));
        }

        // Open a second, separate gap in the bottom wall: cols 13..=15 of row 31 become free with unknown below.
        let mut ch2 = CellBox::EMPTY;
        for c in 13..=15 {
            let i = m.index(31, c);
            m.obstacle[i] = 0;
            ch2.add(31, c);
        }
        f.update(&m, ch2, &cfg);
        assert_eq!(f.len(), 2);
        let mut full = Frontiers::new(60);
        full.full_rebuild(&m, &cfg);
        assert_eq!(sorted_cluster_cells(&f), sorted_cluster_cells(&full), "incremental == full rebuild");

        // Exploring the unknown strip beyond the open side (cols 21..=22, fenced by walls) removes that frontier.
        let mut ch3 = CellBox::EMPTY;
        for r in 9..=31 {
            for c in 21..=22 {
                let i = m.index(r, c);
                m.explored[i] = 1;
                if c == 22 || r == 9 || r == 31 {
                    m.obstacle[i] = 1;
                }
                ch3.add(r, c);
            }
        }
        f.update(&m, ch3, &cfg);
        assert_eq!(f.len(), 1, "{:?}", sorted_cluster_cells(&f));
        assert!(f.clusters().next().unwrap().cells.iter().all(|&i| i / 60 == 31));
        full.full_rebuild(&m, &cfg);
        assert_eq!(sorted_cluster_cells(&f), sorted_cluster_cells(&full));
    }

    #[test]
    fn small_components_are_dropped() {
        let mut m = small_map(40);
        let mut ch = CellBox::EMPTY;
        set_free(&mut m, 20, 20, 20, 20, &mut ch); // one isolated free cell: 1-cell frontier
        let mut f = Frontiers::new(40);
        f.update(&m, ch, &FrontierConfig { min_cluster_cells: 2, ..Default::default() });
        assert!(f.is_empty());
        assert_eq!(f.flag[m.index(20, 20)], 1, "still flagged, just not clustered");
    }

    #[test]
    fn pca_split_of_an_l_shape() {
        let size = 100;
        let mut cells = Vec::new();
        for c in 10..40 {
            cells.push((10 * size + c) as u32);
        }
        for r in 11..40 {
            cells.push((r * size + 10) as u32);
        }
        let mut out = Vec::new();
        split_pca(cells.clone(), size, 8.0, &mut out);
        assert!(out.len() >= 4);
        assert_eq!(out.iter().map(|p| p.len()).sum::<usize>(), cells.len());
    }
}
