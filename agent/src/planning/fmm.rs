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
//!
//! Implementation (single-threaded, deterministic; the same field on every code path):
//! - Two arrays padded by two masked cells on every side (so the stencil needs no bounds checks): accepted
//!   values, where a cell not (yet) accepted reads as a huge finite value (so a missing upwind neighbour needs
//!   no special case, and masked cells are told from open ones by that value), and tentative values.
//! - The narrow band is an untidy priority queue (Yatziv, Bartesaghi & Sapiro 2006), which makes FMM O(N): a
//!   ring of buckets [`DELTA`] = 1/16 cell wide in one flat array; a cell is queued again only when its value
//!   moves to an earlier bucket, and stale entries drop out when met (lazy deletion).
//! - Buckets are accepted whole, in increasing order (so the field does not depend on the order of the cells
//!   within a bucket): (1) the bucket's cells are accepted, (2) their neighbours not yet accepted are listed,
//!   (3) those are updated from the accepted values (fixed meanwhile) and (4) queued. The passes avoid data-dependent branches, and (3) runs four or eight cells at a time in
//!   SSE2 or AVX2 (runtime-detected) lanes on x86-64, with the same arithmetic as the portable version. The
//!   quadratic is solved relative to one axis (discriminant `a1 + a2 − a1·a2·(c1 − c2)²`), which avoids
//!   cancellation between large terms.

/// When to stop marching early.
#[derive(Clone, Copy, Debug)]
pub struct StopAt {
    /// Stop once this cell is accepted and the front has moved `extra` cells past its value.
    pub cell: u32,
    pub extra: f32,
}

const PAD: usize = 2;

/// "Accepted value" of a masked cell: finite, so an update needs no special case for a missing upwind
/// neighbour (its term never yields a causal 2-D solution, and its 1-D candidate is never the smallest), and
/// small enough that the arithmetic on it stays finite.
const BIG: f32 = 1e18;
/// "Accepted value" of a traversable cell not yet accepted: as good as [`BIG`] for the arithmetic, and above
/// [`OPEN_MIN`], which tells the two apart.
const OPEN: f32 = 2e18;
const OPEN_MIN: f32 = 1.5e18;
/// Accepted values are below this.
const DONE_MAX: f32 = 1e17;

/// Bucket width (cells). Cells of one bucket are accepted together, so values accepted out of order differ
/// by less than this; at 1/16 cell the field matches finer buckets (1/64) to within 0.01 cells on the
/// benchmark grid, far below the scheme's own discretisation error.
pub const DELTA: f32 = 1.0 / 16.0;

/// The narrow band: an untidy priority queue — a ring of `lens.len()` buckets, each a fixed-capacity slice of
/// `data` (`1 << shift` entries; all grow together when one fills up). Every key pushed lies within
/// `[current, current + span]`, so the ring covers it.
#[derive(Default)]
struct BucketQueue {
    data: Vec<u32>,
    lens: Vec<u32>,
    shift: u32,
    /// Absolute bucket index of the current bucket.
    cur: u32,
    /// Entries queued in all buckets.
    queued: usize,
    /// Scratch: `[bucket, cell]` to queue.
    pend: Vec<[u32; 2]>,
    /// The same for the AVX2 path, as two arrays (bucket, cell).
    pend_b: Vec<u32>,
    pend_j: Vec<u32>,
}

impl BucketQueue {
    fn reset(&mut self, start: f32, span: f32) {
        let nb = ((span / DELTA).ceil() as usize + 4).next_power_of_two();
        if self.lens.len() != nb {
            self.shift = 8;
            self.lens = vec![0; nb];
            self.data = vec![0; nb << self.shift];
        } else {
            self.lens.iter_mut().for_each(|l| *l = 0);
        }
        self.cur = bucket_of(start.max(0.0)) as u32;
        self.queued = 0;
    }

    /// Double every bucket's capacity.
    #[cold]
    #[inline(never)]
    fn grow(&mut self) {
        let (old, s) = (self.shift, self.shift + 1);
        let mut data = vec![0; self.lens.len() << s];
        for (b, &l) in self.lens.iter().enumerate() {
            data[b << s..(b << s) + l as usize].copy_from_slice(&self.data[b << old..(b << old) + l as usize]);
        }
        self.data = data;
        self.shift = s;
    }

    /// Queue `item` in bucket `b` (absolute) if `cond`, without a data-dependent branch.
    #[inline(always)]
    fn push_if(&mut self, b: u32, item: u32, cond: bool) {
        let s = (b.max(self.cur) as usize) & (self.lens.len() - 1);
        // SAFETY: `s` is masked into the ring; a bucket always keeps a free slot (it grows when it has one
        // left), so the unconditional write stays inside it.
        unsafe {
            let l = *self.lens.get_unchecked(s) as usize;
            *self.data.get_unchecked_mut((s << self.shift) + l) = item;
            *self.lens.get_unchecked_mut(s) = (l + cond as usize) as u32;
            if l + 2 > 1 << self.shift {
                self.grow();
            }
        }
        self.queued += cond as usize;
    }
}

/// Bucket of a key (never NaN; +∞, a far cell's tentative value, maps to 2·10⁹).
#[inline(always)]
fn bucket_of(key: f32) -> i32 {
    let k = (key * (1.0 / DELTA)).clamp(-1.0, 2.0e9);
    // SAFETY: finite after the clamp and within i32's range.
    unsafe { k.to_int_unchecked::<i32>() }
}

/// Reusable FMM solver (its buffers are kept between calls, so repeated solves do not allocate).
#[derive(Default)]
pub struct Fmm {
    width: usize,
    height: usize,
    /// Padded width (`width + 4`).
    pw: usize,
    /// Per padded cell: accepted value ([`OPEN`] until accepted, [`BIG`] on masked cells).
    acc: Vec<f32>,
    /// Per padded cell: tentative value (+∞ far; only read on cells not yet accepted).
    tent: Vec<f32>,
    queue: BucketQueue,
    /// Scratch: the newly accepted cells, and their neighbours to update.
    news: Vec<u32>,
    cand: Vec<u32>,
    /// Unpadded output.
    field: Vec<f32>,
    /// Cells accepted by the last solve.
    pub accepted: usize,
    /// Tests: force the SSE2 (1) or portable (2) update instead of the best available.
    #[cfg(test)]
    path: u8,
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
        self.acc.clear();
        self.acc.reserve(pn);
        self.acc.resize(PAD * pw + PAD, BIG);
        for row in traversable.chunks_exact(width.max(1)).take(height) {
            self.acc.extend(row.iter().map(|&t| if t != 0 { OPEN } else { BIG }));
            self.acc.resize(self.acc.len() + 2 * PAD, BIG);
        }
        self.acc.resize(pn, BIG);
        self.tent.clear();
        self.tent.resize(pn, f32::INFINITY);
        self.accepted = 0;
        // Keys never exceed (the largest source value, or the current bucket) + 1 cell.
        let (lo, hi) = sources.iter().fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), &(_, v)| (lo.min(v), hi.max(v)));
        let (lo, hi) = if lo.is_finite() { (lo, hi) } else { (0.0, 0.0) };
        self.queue.reset(lo, hi - lo + 2.0);
        self.news.clear();
        for &(c, v) in sources {
            if (c as usize) < width * height {
                let p = self.padded(c as usize);
                if v < self.acc[p] {
                    self.acc[p] = v.max(0.0);
                    self.tent[p] = v.max(0.0);
                }
                self.news.push(p as u32);
            }
        }
        let stop_p = stop.map(|s| (self.padded(s.cell as usize), s.extra));
        if self.news.is_empty() {
            // No source on the grid: nothing is reached.
        } else if order >= 2 {
            self.march::<true>(stop_p);
        } else {
            self.march::<false>(stop_p);
        }
        self.field.clear();
        self.field.reserve(width * height);
        for y in 0..height {
            let d = (y + PAD) * pw + PAD;
            self.field.extend(self.acc[d..d + width].iter().map(|&v| if v < DONE_MAX { v } else { f32::INFINITY }));
        }
        &self.field
    }

    /// March from the accepted cells in `self.news` (the sources; at least one, so the grid is at least 1 × 1).
    fn march<const SECOND: bool>(&mut self, stop_p: Option<(usize, f32)>) {
        let pw = self.pw;
        assert!(self.acc.len() == self.tent.len() && self.acc.len() >= (2 * PAD + 1) * pw);
        let acc = self.acc.as_mut_ptr();
        let tent = self.tent.as_mut_ptr();
        let mut stop_value = f32::INFINITY;
        #[cfg(not(test))]
        let path = 0u8;
        #[cfg(test)]
        let path = self.path;
        #[cfg(target_arch = "x86_64")]
        let avx2 = path == 0 && std::arch::is_x86_feature_detected!("avx2");
        loop {
            if let Some((sp, extra)) = stop_p {
                // SAFETY: `sp` is a cell of the padded grid.
                let v = unsafe { *acc.add(sp) };
                if v < DONE_MAX && stop_value == f32::INFINITY {
                    stop_value = v + extra;
                }
            }
            // Neighbours of the newly accepted cells still in the band or far. SAFETY (here and below): every
            // accepted cell is a source or was queued, and only traversable cells (never the masked border)
            // are queued; their 4-neighbours and the neighbours' ±2 stencils stay inside the padded buffer.
            self.cand.clear();
            self.cand.reserve(4 * self.news.len() + 8);
            let cp = self.cand.as_mut_ptr();
            let mut n_cand = 0;
            for &i in &self.news {
                let i = i as usize;
                for j in [i - 1, i + 1, i - pw, i + pw] {
                    unsafe {
                        *cp.add(n_cand) = j as u32;
                        n_cand += (*acc.add(j) > OPEN_MIN) as usize;
                    }
                }
            }
            // Update them from the accepted values, which stay fixed meanwhile (a cell listed twice gets the
            // same value twice), and queue those whose bucket moved earlier.
            let q = &mut self.queue;
            #[cfg(target_arch = "x86_64")]
            unsafe {
                if avx2 {
                    update_all_avx2::<SECOND>(acc, tent, pw, q, cp, n_cand)
                } else if path != 2 {
                    update_all_sse2::<SECOND>(acc, tent, pw, q, cp, n_cand)
                } else {
                    #[cfg(test)]
                    update_all_portable::<SECOND>(acc, tent, pw, q, cp, n_cand)
                }
            };
            #[cfg(not(target_arch = "x86_64"))]
            unsafe {
                update_all_portable::<SECOND>(acc, tent, pw, q, cp, n_cand)
            };
            // Take the next non-empty bucket whole.
            let q = &mut self.queue;
            if q.queued == 0 {
                break;
            }
            let mask = q.lens.len() - 1;
            let s = loop {
                let s = q.cur as usize & mask;
                if q.lens[s] > 0 {
                    break s;
                }
                q.cur += 1;
            };
            let len = q.lens[s] as usize;
            q.lens[s] = 0;
            q.queued -= len;
            // Its entries stay in place until the next pushes, which come after this pass.
            let batch = &q.data[s << q.shift..(s << q.shift) + len];
            // Accept its cells (stale entries, cells accepted from an earlier bucket, drop out).
            self.news.clear();
            self.news.reserve(len);
            let np = self.news.as_mut_ptr();
            let mut n_acc = 0;
            let mut stopped = false;
            for &i in batch {
                let i = i as usize;
                unsafe {
                    let t = *tent.add(i);
                    let a = acc.add(i);
                    let old = *a;
                    let fresh = old > OPEN_MIN;
                    if t > stop_value && fresh {
                        stopped = true;
                        break;
                    }
                    *a = if fresh { t } else { old };
                    *np.add(n_acc) = i as u32;
                    n_acc += fresh as usize;
                }
            }
            // SAFETY: the first `n_acc` entries were written above, within the reserved capacity.
            unsafe { self.news.set_len(n_acc) };
            self.accepted += n_acc;
            if stopped {
                break;
            }
        }
    }
}

/// One axis of the update at `j` (step 1: x, `pw`: y): `(a, c, 1/√a)` of its term `a·(T − c)²` — first order
/// `(1, T_1)`, second order `(9/4, (4T_1 − T_2)/3)` where the two upwind cells are monotone.
#[cfg(any(test, not(target_arch = "x86_64")))]
#[inline(always)]
unsafe fn axis<const SECOND: bool>(acc: *const f32, j: usize, step: usize) -> (f32, f32, f32) {
    let (a, b) = (*acc.add(j - step), *acc.add(j + step));
    let t1 = if a < b { a } else { b };
    if SECOND {
        let t2 = if a <= b { *acc.add(j - 2 * step) } else { *acc.add(j + 2 * step) };
        if t2 <= t1 {
            (2.25, t1 + (t1 - t2) * (1.0 / 3.0), 2.0 / 3.0)
        } else {
            (1.0, t1, 1.0)
        }
    } else {
        (1.0, t1, 1.0)
    }
}

/// Update the `n` band or far cells listed at `cp` from the accepted values and queue those whose bucket moved
/// earlier (portable version).
#[cfg(any(test, not(target_arch = "x86_64")))]
#[inline(always)]
unsafe fn update_all_portable<const SECOND: bool>(acc: *const f32, tent: *mut f32, pw: usize, q: &mut BucketQueue, cp: *mut u32, n: usize) {
    for k in 0..n {
        let j = *cp.add(k) as usize;
        let (a1, c1, i1) = axis::<SECOND>(acc, j, 1);
        let (a2, c2, i2) = axis::<SECOND>(acc, j, pw);
        let d = c1 - c2;
        let t_new = if SECOND {
            let (s1, s2) = (c1 + i1, c2 + i2);
            let one_d = if s1 < s2 { s1 } else { s2 };
            // a1 (T − c1)² + a2 (T − c2)² = 1, its root written relative to c2.
            let qa = a1 + a2;
            let disc = qa - (a1 * a2) * (d * d);
            let t2d = c2 + (a1 * d + disc.sqrt()) / qa;
            let cmax = if c1 > c2 { c1 } else { c2 };
            // The 2-D solution where causal (NaN, for disc < 0, fails the comparison), else the 1-D one.
            let t2d = if t2d >= cmax { t2d } else { BIG };
            if t2d < one_d {
                t2d
            } else {
                one_d
            }
        } else {
            let lo = if c1 < c2 { c1 } else { c2 };
            let t2d = 0.5 * (c1 + c2 + (2.0 - d * d).sqrt());
            if d * d < 1.0 {
                t2d
            } else {
                lo + 1.0
            }
        };
        let t = *tent.add(j);
        *tent.add(j) = if t_new < t { t_new } else { t };
        let nb = bucket_of(t_new);
        q.push_if(nb as u32, j as u32, nb < bucket_of(t));
    }
}

/// Update the `n` band or far cells listed at `cp` (the list has room for 3 more entries) from the accepted
/// values and queue those whose bucket moved earlier: four cells at a time in SSE2 lanes, the same arithmetic as
/// the portable version.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
unsafe fn update_all_sse2<const SECOND: bool>(acc: *const f32, tent: *mut f32, pw: usize, q: &mut BucketQueue, cp: *mut u32, n: usize) {
    use std::arch::x86_64::*;
    if n == 0 {
        return;
    }
    // Pad to a multiple of 4 with copies of the last cell (computing a cell twice is harmless: same value).
    let last = *cp.add(n - 1);
    for k in n..(n + 3) & !3 {
        *cp.add(k) = last;
    }
    let k = |j: usize| *acc.add(j);
    let gather = |j: &[usize; 4], off: isize| {
        _mm_set_ps(k(j[3].wrapping_add_signed(off)), k(j[2].wrapping_add_signed(off)), k(j[1].wrapping_add_signed(off)), k(j[0].wrapping_add_signed(off)))
    };
    let sel = |m: __m128, a: __m128, b: __m128| _mm_or_ps(_mm_and_ps(m, a), _mm_andnot_ps(m, b));
    let one = _mm_set1_ps(1.0);
    q.pend.clear();
    q.pend.reserve(n + 4);
    let pp = q.pend.as_mut_ptr();
    let mut n_pend = 0;
    let mut c = 0;
    while c < n {
        let j = [*cp.add(c) as usize, *cp.add(c + 1) as usize, *cp.add(c + 2) as usize, *cp.add(c + 3) as usize];
        let axis = |step: isize| {
            let a = gather(&j, -step);
            let b = gather(&j, step);
            let t1 = _mm_min_ps(a, b);
            if SECOND {
                let left = _mm_cmple_ps(a, b);
                let t2 = sel(left, gather(&j, -2 * step), gather(&j, 2 * step));
                let mono = _mm_cmple_ps(t2, t1);
                let w = sel(mono, _mm_set1_ps(2.25), one);
                let cc = _mm_add_ps(t1, _mm_and_ps(mono, _mm_mul_ps(_mm_sub_ps(t1, t2), _mm_set1_ps(1.0 / 3.0))));
                let inv = sel(mono, _mm_set1_ps(2.0 / 3.0), one);
                (w, cc, inv)
            } else {
                (one, t1, one)
            }
        };
        let (a1, c1, i1) = axis(1);
        let (a2, c2, i2) = axis(pw as isize);
        let d = _mm_sub_ps(c1, c2);
        let t_new = if SECOND {
            let one_d = _mm_min_ps(_mm_add_ps(c1, i1), _mm_add_ps(c2, i2));
            let qa = _mm_add_ps(a1, a2);
            let disc = _mm_sub_ps(qa, _mm_mul_ps(_mm_mul_ps(a1, a2), _mm_mul_ps(d, d)));
            let t2d = _mm_add_ps(c2, _mm_div_ps(_mm_add_ps(_mm_mul_ps(a1, d), _mm_sqrt_ps(disc)), qa));
            let ok = _mm_cmpge_ps(t2d, _mm_max_ps(c1, c2)); // false for NaN (disc < 0)
            _mm_min_ps(sel(ok, t2d, _mm_set1_ps(BIG)), one_d)
        } else {
            let dd = _mm_mul_ps(d, d);
            let t2d = _mm_mul_ps(_mm_set1_ps(0.5), _mm_add_ps(_mm_add_ps(c1, c2), _mm_sqrt_ps(_mm_sub_ps(_mm_set1_ps(2.0), dd))));
            sel(_mm_cmplt_ps(dd, one), t2d, _mm_add_ps(_mm_min_ps(c1, c2), one))
        };
        let t = _mm_set_ps(*tent.add(j[3]), *tent.add(j[2]), *tent.add(j[1]), *tent.add(j[0]));
        let bucket = |v: __m128| _mm_cvttps_epi32(_mm_min_ps(_mm_max_ps(_mm_mul_ps(v, _mm_set1_ps(1.0 / DELTA)), _mm_set1_ps(-1.0)), _mm_set1_ps(2.0e9)));
        let nb = bucket(t_new);
        let push = _mm_movemask_ps(_mm_castsi128_ps(_mm_cmplt_epi32(nb, bucket(t))));
        let mut nt = [0f32; 4];
        let mut bs = [0u32; 4];
        _mm_storeu_ps(nt.as_mut_ptr(), _mm_min_ps(t_new, t));
        _mm_storeu_si128(bs.as_mut_ptr() as *mut __m128i, nb);
        for l in 0..4 {
            *tent.add(j[l]) = nt[l];
            *pp.add(n_pend) = [bs[l], j[l] as u32];
            n_pend += ((push >> l) & 1) as usize;
        }
        c += 4;
    }
    // Queue them in a separate pass, so the updates above carry no dependency through the buckets' lengths.
    for k in 0..n_pend {
        let [b, j] = *pp.add(k);
        q.push_if(b, j, true);
    }
}

/// For each 8-bit lane mask, the indices of its set lanes, first (a permutation that packs them).
#[cfg(target_arch = "x86_64")]
static COMPRESS: [[u32; 8]; 256] = {
    let mut t = [[0u32; 8]; 256];
    let mut m = 0;
    while m < 256 {
        let (mut k, mut l) = (0, 0);
        while l < 8 {
            if m >> l & 1 != 0 {
                t[m][k] = l as u32;
                k += 1;
            }
            l += 1;
        }
        m += 1;
    }
    t
};

/// [`update_all_sse2`] eight cells at a time in AVX2 lanes (the list has room for 7 more entries); the same
/// arithmetic, so the same results.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn update_all_avx2<const SECOND: bool>(acc: *const f32, tent: *mut f32, pw: usize, q: &mut BucketQueue, cp: *mut u32, n: usize) {
    use std::arch::x86_64::*;
    if n == 0 {
        return;
    }
    let last = *cp.add(n - 1);
    for k in n..(n + 7) & !7 {
        *cp.add(k) = last;
    }
    macro_rules! sel {
        ($m:expr, $a:expr, $b:expr) => {
            _mm256_blendv_ps($b, $a, $m)
        };
    }
    macro_rules! gather {
        ($jv:expr, $off:expr) => {
            _mm256_i32gather_ps::<4>(acc, _mm256_add_epi32($jv, _mm256_set1_epi32($off)))
        };
    }
    let one = _mm256_set1_ps(1.0);
    q.pend_b.clear();
    q.pend_b.reserve(n + 8);
    q.pend_j.clear();
    q.pend_j.reserve(n + 8);
    let (pb, pj) = (q.pend_b.as_mut_ptr(), q.pend_j.as_mut_ptr());
    let mut n_pend = 0;
    let pwi = pw as i32;
    let mut c = 0;
    while c < n {
        let jv = _mm256_loadu_si256(cp.add(c) as *const __m256i);
        macro_rules! axis {
            ($step:expr) => {{
                let a = gather!(jv, -$step);
                let b = gather!(jv, $step);
                let t1 = _mm256_min_ps(a, b);
                if SECOND {
                    let left = _mm256_cmp_ps::<_CMP_LE_OQ>(a, b);
                    let t2 = sel!(left, gather!(jv, -2 * $step), gather!(jv, 2 * $step));
                    let mono = _mm256_cmp_ps::<_CMP_LE_OQ>(t2, t1);
                    let w = sel!(mono, _mm256_set1_ps(2.25), one);
                    let cc = _mm256_add_ps(t1, _mm256_and_ps(mono, _mm256_mul_ps(_mm256_sub_ps(t1, t2), _mm256_set1_ps(1.0 / 3.0))));
                    let inv = sel!(mono, _mm256_set1_ps(2.0 / 3.0), one);
                    (w, cc, inv)
                } else {
                    (one, t1, one)
                }
            }};
        }
        let (a1, c1, i1) = axis!(1);
        let (a2, c2, i2) = axis!(pwi);
        let d = _mm256_sub_ps(c1, c2);
        let t_new = if SECOND {
            let one_d = _mm256_min_ps(_mm256_add_ps(c1, i1), _mm256_add_ps(c2, i2));
            let qa = _mm256_add_ps(a1, a2);
            let disc = _mm256_sub_ps(qa, _mm256_mul_ps(_mm256_mul_ps(a1, a2), _mm256_mul_ps(d, d)));
            let t2d = _mm256_add_ps(c2, _mm256_div_ps(_mm256_add_ps(_mm256_mul_ps(a1, d), _mm256_sqrt_ps(disc)), qa));
            let ok = _mm256_cmp_ps::<_CMP_GE_OQ>(t2d, _mm256_max_ps(c1, c2));
            _mm256_min_ps(sel!(ok, t2d, _mm256_set1_ps(BIG)), one_d)
        } else {
            let dd = _mm256_mul_ps(d, d);
            let t2d = _mm256_mul_ps(_mm256_set1_ps(0.5), _mm256_add_ps(_mm256_add_ps(c1, c2), _mm256_sqrt_ps(_mm256_sub_ps(_mm256_set1_ps(2.0), dd))));
            sel!(_mm256_cmp_ps::<_CMP_LT_OQ>(dd, one), t2d, _mm256_add_ps(_mm256_min_ps(c1, c2), one))
        };
        let t = _mm256_i32gather_ps::<4>(tent, jv);
        macro_rules! bucket {
            ($v:expr) => {
                _mm256_cvttps_epi32(_mm256_min_ps(_mm256_max_ps(_mm256_mul_ps($v, _mm256_set1_ps(1.0 / DELTA)), _mm256_set1_ps(-1.0)), _mm256_set1_ps(2.0e9)))
            };
        }
        let nb = bucket!(t_new);
        let push = _mm256_movemask_ps(_mm256_castsi256_ps(_mm256_cmpgt_epi32(bucket!(t), nb)));
        let mut nt = [0f32; 8];
        _mm256_storeu_ps(nt.as_mut_ptr(), _mm256_min_ps(t_new, t));
        for l in 0..8 {
            *tent.add(*cp.add(c + l) as usize) = nt[l];
        }
        // The lanes to queue, packed to the front (the rest of the 8 written are overwritten next).
        let perm = _mm256_loadu_si256(COMPRESS[push as usize].as_ptr() as *const __m256i);
        _mm256_storeu_si256(pb.add(n_pend) as *mut __m256i, _mm256_permutevar8x32_epi32(nb, perm));
        _mm256_storeu_si256(pj.add(n_pend) as *mut __m256i, _mm256_permutevar8x32_epi32(jv, perm));
        n_pend += (push as u32).count_ones() as usize;
        c += 8;
    }
    for k in 0..n_pend {
        q.push_if(*pb.add(k), *pj.add(k), true);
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
    fn every_code_path_gives_the_same_field() {
        // A cluttered grid (seeded boxes), two sources, both orders.
        let (w, h) = (157, 123);
        let mut trav = vec![1u8; w * h];
        let mut r = 12345u32;
        let mut rnd = |n: u32| {
            r = r.wrapping_mul(1664525).wrapping_add(1013904223);
            (r >> 8) % n
        };
        for _ in 0..60 {
            let (bw, bh) = (rnd(12) as usize + 1, rnd(12) as usize + 1);
            let (x, y) = (rnd((w - bw) as u32) as usize, rnd((h - bh) as u32) as usize);
            for yy in y..y + bh {
                trav[yy * w + x..yy * w + x + bw].fill(0);
            }
        }
        let src = [((60 * w + 70) as u32, 0.0), ((5 * w + 3) as u32, 2.5)];
        for order in [1, 2] {
            let mut fields = Vec::new();
            for path in [0u8, 1, 2] {
                let mut f = Fmm::new();
                f.path = path;
                fields.push((f.solve(w, h, &trav, &src, order, None).to_vec(), f.accepted));
            }
            assert!(fields[0].1 > w * h / 2, "{}", fields[0].1);
            for p in 1..3 {
                assert_eq!(fields[p].1, fields[0].1, "order {order}, path {p}: accepted");
                let same = fields[p].0.iter().zip(&fields[0].0).all(|(a, b)| a.to_bits() == b.to_bits());
                assert!(same, "order {order}: path {p} differs from path 0");
            }
        }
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
