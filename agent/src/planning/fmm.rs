//! Sethian's Fast Marching Method on a 4-connected grid with unit speed and unit cell size: the arrival time
//! `T` of a front started at the source cells solves `|∇T| = 1` (so `T` is the distance in cells) on the
//! traversable cells; the others are masked (never entered, left at +∞).
//!
//! - First order: the standard upwind quadratic `Σ_d (T − T_d)² = 1` over the dimensions whose upwind
//!   neighbour is accepted, falling back to the 1-D update when the causality condition `T ≥ T_d` fails.
//! - Second order (Sethian 1999 §8.2): in a dimension whose two upwind cells are accepted and monotone
//!   (`T_2 ≤ T_1`), the one-sided difference `(3T − 4T_1 + T_2)/2` replaces `T − T_1`, i.e. the term
//!   `9/4 (T − (4T_1 − T_2)/3)²`; otherwise that dimension stays first order.
//!
//! Sources are set to their given value
//! (0 for a goal region: distances are then measured from goal cell centres, whereas scikit-fmm's zero level set
//! lies half a cell outside them — a constant 0.5-cell offset).

//! Implementation: the grid is copied into a buffer padded by two masked cells on every side, so the stencil
//! needs no bounds checks; each cell holds its accepted value (+∞ until accepted) beside its tentative value, so
//! an upwind lookup is a plain load and the update is written without data-dependent branches. The narrow band is a bucket queue ([`BucketQueue`]: O(1) push and pop, the "untidy"
//! priority queue of Yatziv et al., which makes FMM O(N)); stale entries are skipped on pop (lazy deletion).

/// When to stop marching early.
#[derive(Clone, Copy, Debug)]
pub struct StopAt {
    /// Stop once this cell is accepted and the front has moved `extra` cells past its value.
    pub cell: u32,
    pub extra: f32,
}

const PAD: usize = 2;

/// The narrow band: an untidy priority queue (Yatziv, Bartesaghi & Sapiro 2006) — a ring of buckets of width
/// `DELTA` cells, popped bucket by bucket (any order inside a bucket). Every key pushed lies within
/// `[current, current + span]`, so the ring covers it.
struct BucketQueue {
    ring: Vec<Vec<u32>>,
    /// Absolute bucket index of the current bucket.
    cur: u64,
    len: usize,
}

/// Bucket width (cells). Two cells popped out of order differ by less than this, which bounds the error an
/// inversion can add; at 1/64 cell it is far below the scheme's own discretisation error.
const DELTA: f32 = 1.0 / 64.0;

impl Default for BucketQueue {
    fn default() -> Self {
        BucketQueue { ring: Vec::new(), cur: 0, len: 0 }
    }
}

impl BucketQueue {
    /// Empty the queue for keys starting at `start` and spanning at most `span` cells past the current pop.
    fn reset(&mut self, start: f32, span: f32) {
        let nb = ((span / DELTA).ceil() as usize + 4).next_power_of_two();
        if self.ring.len() != nb {
            self.ring = (0..nb).map(|_| Vec::new()).collect();
        } else {
            for b in &mut self.ring {
                b.clear();
            }
        }
        self.cur = Self::bucket_of(start.max(0.0));
        self.len = 0;
    }
    #[inline]
    fn bucket_of(key: f32) -> u64 {
        (key * (1.0 / DELTA)) as u64
    }
    #[inline]
    fn push(&mut self, key: f32, item: u32) {
        let b = Self::bucket_of(key).max(self.cur);
        let m = self.ring.len() - 1;
        self.ring[(b as usize) & m].push(item);
        self.len += 1;
    }
    #[inline]
    fn pop(&mut self) -> Option<u32> {
        if self.len == 0 {
            return None;
        }
        let m = self.ring.len() - 1;
        loop {
            if let Some(e) = self.ring[(self.cur as usize) & m].pop() {
                self.len -= 1;
                return Some(e);
            }
            self.cur += 1;
        }
    }
}

/// Reusable FMM solver (its buffers are kept between calls, so repeated solves do not allocate).
#[derive(Default)]
pub struct Fmm {
    width: usize,
    height: usize,
    /// Padded width (`width + 4`).
    pw: usize,
    /// Per padded cell: `[accepted value (+∞ until accepted), tentative value]`. The tentative value is NaN on
    /// masked cells and −1 once accepted, so one comparison (`new < tentative`) decides a push.
    cells: Vec<[f32; 2]>,
    heap: BucketQueue,
    /// Unpadded output.
    field: Vec<f32>,
    /// Cells accepted by the last solve.
    pub accepted: usize,
}

impl Fmm {
    pub fn new() -> Fmm {
        Fmm::default()
    }

    /// The field of the last solve (`width × height`, row-major; +∞ where not reached).
    pub fn field(&self) -> &[f32] {
        &self.field
    }
    pub fn width(&self) -> usize {
        self.width
    }
    pub fn height(&self) -> usize {
        self.height
    }

    #[inline]
    fn padded(&self, i: usize) -> usize {
        (i / self.width + PAD) * self.pw + i % self.width + PAD
    }

    /// Solve on a `width × height` grid. `traversable[i] != 0` marks cells the front may enter; `sources` are
    /// `(cell, value ≥ 0)` pairs that start accepted (a source on a masked cell is still used). `order` is 1 or 2.
    pub fn solve(&mut self, width: usize, height: usize, traversable: &[u8], sources: &[(u32, f32)], order: u8, stop: Option<StopAt>) -> &[f32] {
        assert_eq!(traversable.len(), width * height, "traversable mask has the wrong size");
        self.width = width;
        self.height = height;
        let pw = width + 2 * PAD;
        let ph = height + 2 * PAD;
        self.pw = pw;
        let pn = pw * ph;
        self.cells.clear();
        self.cells.resize(pn, [f32::INFINITY, f32::NAN]);
        for y in 0..height {
            let d = (y + PAD) * pw + PAD;
            for (c, &t) in self.cells[d..d + width].iter_mut().zip(&traversable[y * width..(y + 1) * width]) {
                if t != 0 {
                    c[1] = f32::INFINITY;
                }
            }
        }
        self.accepted = 0;
        let second = order >= 2;
        // Keys never exceed (the largest source value, or the current pop) + 1 cell.
        let (lo, hi) = sources.iter().fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), &(_, v)| (lo.min(v), hi.max(v)));
        let (lo, hi) = if lo.is_finite() { (lo, hi) } else { (0.0, 0.0) };
        self.heap.reset(lo, hi - lo + 2.0);
        let mut src_p = Vec::with_capacity(sources.len());
        for &(c, v) in sources {
            if (c as usize) < width * height {
                let p = self.padded(c as usize);
                if v < self.cells[p][0] {
                    self.cells[p] = [v.max(0.0), -1.0];
                }
                src_p.push(p);
            }
        }
        for &p in &src_p {
            self.push_neighbours(p, second);
        }
        let stop_p = stop.map(|s| (self.padded(s.cell as usize), s.extra));
        let mut stop_value = f32::INFINITY;
        while let Some(i) = self.heap.pop() {
            let i = i as usize;
            // The queue holds cells, not keys: a cell's value is its current tentative value (a cell is pushed
            // again only when its value moves to an earlier bucket, so an entry in a later bucket whose cell was
            // accepted meanwhile reads −1 and is skipped).
            let t = self.cells[i][1];
            if t < 0.0 {
                continue;
            }
            if t > stop_value {
                break;
            }
            self.cells[i] = [t, -1.0];
            self.accepted += 1;
            if let Some((sp, extra)) = stop_p {
                if sp == i {
                    stop_value = t + extra;
                }
            }
            self.push_neighbours(i, second);
        }
        self.field.clear();
        self.field.reserve(width * height);
        for y in 0..height {
            let d = (y + PAD) * pw + PAD;
            self.field.extend(self.cells[d..d + width].iter().map(|c| c[0]));
        }
        &self.field
    }

    #[inline(always)]
    fn push_neighbours(&mut self, i: usize, second: bool) {
        let pw = self.pw;
        self.update(i - 1, second);
        self.update(i + 1, second);
        self.update(i - pw, second);
        self.update(i + pw, second);
    }

    /// `(a, c)` of one axis' term `a·(T − c)²` (a = 0: no accepted upwind neighbour), written to compile
    /// without branches.
    #[inline(always)]
    fn axis(&self, i: usize, step: usize, second: bool) -> (f32, f32) {
        // SAFETY: `i` is a cell of the padded grid at least PAD cells from its edge or a masked border cell
        // next to an accepted cell (PAD = 2 keeps `i ± 2·step` in bounds; border cells are never accepted, so
        // their neighbours' updates never reach past the buffer).
        debug_assert!(i >= 2 * step && i + 2 * step < self.cells.len());
        let k = |j: usize| unsafe { self.cells.get_unchecked(j)[0] };
        let (a, b) = (k(i - step), k(i + step));
        let left = a <= b;
        let t1 = if left { a } else { b };
        let present = t1 < f32::INFINITY;
        let (w, c) = if second {
            let t2 = k(if left { i - 2 * step } else { i + 2 * step });
            if t2 <= t1 { (2.25, (4.0 * t1 - t2) * (1.0 / 3.0)) } else { (1.0, t1) }
        } else {
            (1.0, t1)
        };
        if present { (w, c) } else { (0.0, 0.0) }
    }

    #[inline(always)]
    fn update(&mut self, i: usize, second: bool) {
        // SAFETY: see `axis`; `i` is a 4-neighbour of an accepted cell.
        let tent = unsafe { self.cells.get_unchecked(i)[1] };
        // Masked (NaN) and accepted (−1) cells never improve; skip them before the arithmetic.
        if !(tent > 0.0) {
            return;
        }
        let (a1, c1) = self.axis(i, 1, second);
        let (a2, c2) = self.axis(i, self.pw, second);
        // With an absent axis (a = 0) the quadratic reduces to the 1-D update of the other.
        let inv = |a: f32| if a > 1.5 { 2.0 / 3.0 } else { 1.0 };
        let s1 = if a1 > 0.0 { c1 + inv(a1) } else { f32::INFINITY };
        let s2 = if a2 > 0.0 { c2 + inv(a2) } else { f32::INFINITY };
        let one_d = s1.min(s2);
        let qa = a1 + a2;
        let qb = -2.0 * (a1 * c1 + a2 * c2);
        let qc = a1 * c1 * c1 + a2 * c2 * c2 - 1.0;
        let disc = qb * qb - 4.0 * qa * qc;
        let t2d = (-qb + disc.max(0.0).sqrt()) / (2.0 * qa);
        let t_new = if disc >= 0.0 && t2d >= c1.max(c2) { t2d.min(one_d) } else { one_d };
        if t_new < tent {
            unsafe { self.cells.get_unchecked_mut(i)[1] = t_new };
            // Already queued in this bucket (or one not yet reached that we now precede)? Only a move to an
            // earlier bucket needs a new entry.
            if BucketQueue::bucket_of(t_new) < BucketQueue::bucket_of(tent) {
                self.heap.push(t_new, i as u32);
            }
        }
    }
}

/// Sources for a point source at `(x, y)` (cell coordinates, may be fractional) with the exact Euclidean
/// distance set on the traversable cells within `radius` cells — the usual initialisation that removes FMM's
/// large relative error next to a point source.
pub fn point_source(width: usize, height: usize, traversable: &[u8], x: f32, y: f32, radius: f32) -> Vec<(u32, f32)> {
    let r = radius.ceil() as i64;
    let (cx, cy) = (x.round() as i64, y.round() as i64);
    let mut out = Vec::new();
    for yy in (cy - r).max(0)..=(cy + r).min(height as i64 - 1) {
        for xx in (cx - r).max(0)..=(cx + r).min(width as i64 - 1) {
            let d = ((xx as f32 - x).powi(2) + (yy as f32 - y).powi(2)).sqrt();
            let i = yy as usize * width + xx as usize;
            if d <= radius && (traversable[i] != 0 || (xx == cx && yy == cy)) {
                out.push((i as u32, d));
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn max_rel_err(order: u8) -> f32 {
        let (w, h) = (201, 201);
        let trav = vec![1u8; w * h];
        let src = point_source(w, h, &trav, 100.0, 100.0, INIT_R);
        let mut f = Fmm::new();
        let field = f.solve(w, h, &trav, &src, order, None).to_vec();
        let mut worst = 0.0f32;
        for y in 0..h {
            for x in 0..w {
                let d = ((x as f32 - 100.0).powi(2) + (y as f32 - 100.0).powi(2)).sqrt();
                if d >= MIN_D {
                    worst = worst.max((field[y * w + x] - d).abs() / d);
                }
            }
        }
        worst
    }

    const INIT_R: f32 = 3.0;
    const MIN_D: f32 = 10.0;

    #[test]
    fn empty_grid_matches_euclidean_within_2_percent() {
        let e2 = max_rel_err(2);
        let e1 = max_rel_err(1);
        eprintln!("max relative error: first order {e1}, second order {e2}");
        assert!(e2 < 0.02, "second order: max relative error {e2}");
        assert!(e1 < 0.05, "first order: max relative error {e1}");
        assert!(e2 < e1, "second order ({e2}) should beat first order ({e1})");
    }

    #[test]
    fn routes_around_an_obstacle() {
        // A wall at x = 50 from y = 0 to y = 80 (of 101); source at (20, 20), target at (80, 20).
        let (w, h) = (101, 101);
        let mut trav = vec![1u8; w * h];
        for y in 0..=80 {
            trav[y * w + 50] = 0;
        }
        let src = point_source(w, h, &trav, 20.0, 20.0, 2.0);
        let mut f = Fmm::new();
        let field = f.solve(w, h, &trav, &src, 2, None);
        let d = field[20 * w + 80];
        // Shortest path: (20,20) → corner (50, 81) → (80, 20).
        let expect = 2.0 * ((30.0f32).powi(2) + (61.0f32).powi(2)).sqrt();
        assert!((d - expect).abs() / expect < 0.03, "distance {d} vs {expect}");
        assert!(d > 60.0 * 1.5, "must not pass through the wall");
        assert!(field[40 * w + 50].is_infinite(), "masked cells stay unreached");
    }

    #[test]
    fn unreachable_region_is_infinite_and_early_stop_settles_target() {
        let (w, h) = (50, 50);
        let mut trav = vec![1u8; w * h];
        for y in 0..h {
            trav[y * w + 25] = 0;
        }
        let mut f = Fmm::new();
        let field = f.solve(w, h, &trav, &[(10 * w as u32 + 10, 0.0)], 1, None);
        assert!(field[10 * w + 40].is_infinite());
        let full = f.accepted;
        let target = (12 * w + 12) as u32;
        let v = f.solve(w, h, &trav, &[(10 * w as u32 + 10, 0.0)], 1, Some(StopAt { cell: target, extra: 1.0 }))[target as usize];
        assert!((v - 8f32.sqrt() * 1.0).abs() < 0.5, "{v}");
        assert!(f.accepted < full / 4, "early stop accepted {} of {full}", f.accepted);
    }
}
