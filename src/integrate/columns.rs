//! The `columns` integrator: moments of B(r, p) ∩ D from exact per-column z-intervals.
//!
//! For every column (i, j) in the disc of radius r around p, the ball's chord
//! [p_z − w, p_z + w], w = √(r² − dx² − dy²), is intersected with D's inside intervals and
//! 1, z, z² are integrated analytically along z, weighted by 1, dx, dy, dx², dy², dx·dy (column
//! area h² = 1 in grid units). Exact in z; a 2-D rectangle rule in xy, O((r/h)²) per point.
//! (The caller picks, per vertex, the axis that plays "z"; see `job::axes`.)
//!
//! **Control variate.** The xy rule's error comes mostly from the disc rim, where the chord
//! vanishes like a square root (a lattice, Gauss-circle, error), and is nearly the same for D and
//! for a control solid C that follows D near p. We return
//! `M(D) = M_disc(D) − M_disc(C) + M_exact(C)` with C = {x : κ|x − p|² + 2 n·(x − p) ≤ 0}, the
//! ball of radius 1/κ tangent at p (its complement for κ < 0, the half-space for κ = 0), n the
//! outward direction opposite the raw barycenter and κ the raw volume's H_ball (eq. 28). The
//! same discrete rule is used for both terms, so its bias cancels to first order in the
//! deviation of D from C. A half-space control (κ = 0) leaves the rim jump κr²/2 of the lens
//! between plane and surface, which is why C is curved.
//!
//! **Kernels.** Both passes run on rows of columns: the raw pass in `f64` on 4 lanes, the control
//! pass in `f32` on 8 lanes with `f64` row sums (`ControlRow` gives the precision argument);
//! AVX2 versions are chosen at run time, and the portable versions run the same operations in
//! the same order, so results do not depend on the processor (tested bit for bit).

use super::{half_ball_exact, Moments};
use crate::occupancy::ColumnSet;
use glam::DVec3;

/// Row sums of one column row, weighted by 1, dx, dx² (for l, ∫z, ∫z²) before the dy factors.
#[derive(Default)]
struct Row {
    l: f64,
    lx: f64,
    lxx: f64,
    z: f64,
    zx: f64,
    zz: f64,
}

#[inline]
fn add_row(m: &mut Moments, r: &Row, dy: f64) {
    m.v += r.l;
    m.m1[0] += r.lx;
    m.m1[1] += dy * r.l;
    m.m1[2] += r.z;
    m.m2[0] += r.lxx;
    m.m2[1] += dy * dy * r.l;
    m.m2[2] += r.zz;
    m.m2[3] += dy * r.lx;
    m.m2[4] += r.zx;
    m.m2[5] += dy * r.z;
}

/// Visits the disc's columns: `f(j, dy, rem, i_lo, i_hi)` for each row, rem = r² − dy².
#[inline]
fn for_each_row(p: DVec3, r: f64, mut f: impl FnMut(i64, f64, f64, i64, i64)) {
    let r2 = r * r;
    for j in ceil_i(p.y - r)..=floor_i(p.y + r) {
        let dy = j as f64 - p.y;
        let rem = r2 - dy * dy;
        if rem < 0.0 {
            continue;
        }
        let hw = rem.sqrt();
        f(j, dy, rem, ceil_i(p.x - hw), floor_i(p.x + hw));
    }
}

/// ⌊x⌋ as an integer without a libm call (baseline x86-64 has no rounding instruction).
#[inline(always)]
fn floor_i(x: f64) -> i64 {
    let t = x as i64;
    t - ((t as f64) > x) as i64
}

/// ⌈x⌉ as an integer, see [`floor_i`].
#[inline(always)]
fn ceil_i(x: f64) -> i64 {
    let t = x as i64;
    t + ((t as f64) < x) as i64
}

/// Raw discrete moments of B(r, p) ∩ D (grid units, centred on p, no bias correction).
/// `p` and `r` are in grid units; `cols` must cover the disc (the tile halo guarantees it).
pub fn ball_moments(cols: &ColumnSet, p: DVec3, r: f64) -> Moments {
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx2") {
        // SAFETY: the feature was detected at run time.
        return unsafe { ball_disc_avx2(cols, p, r) };
    }
    ball_disc::<false>(cols, p, r)
}

/// The raw pass over the rows of the disc, with the AVX2 row kernel when `AVX` (only called so
/// from [`ball_disc_avx2`], where the kernel inlines).
#[inline(always)]
fn ball_disc<const AVX: bool>(cols: &ColumnSet, p: DVec3, r: f64) -> Moments {
    let mut m = Moments::default();
    for_each_row(p, r, |j, dy, rem, ilo, ihi| {
        let Some((start, iv, i0)) = cols.row(j) else { return };
        let lo = (ilo - i0).max(0);
        let hi = (ihi - i0).min(start.len() as i64 - 2);
        if hi >= lo {
            let (st, dx0) = (&start[lo as usize..hi as usize + 2], (lo + i0) as f64 - p.x);
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `AVX` is set only by `ball_disc_avx2`, which runs with AVX2 enabled.
            let row = if AVX { unsafe { ball_row_avx2(st, iv, dx0, rem, p.z) } } else { ball_row_body(st, iv, dx0, rem, p.z) };
            #[cfg(not(target_arch = "x86_64"))]
            let row = ball_row_body(st, iv, dx0, rem, p.z);
            add_row(&mut m, &row, dy);
        }
    });
    m
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn ball_disc_avx2(cols: &ColumnSet, p: DVec3, r: f64) -> Moments {
    ball_disc::<true>(cols, p, r)
}

/// One row of the raw pass: the columns whose CSR offsets are `start` (one more than columns),
/// the first at offset `dx0`. Lanes of four columns; within a lane group, the k-th interval of
/// each column is clipped to its chord in turn, so the arithmetic runs on vectors.
#[inline(always)]
fn ball_row_body(start: &[u32], iv: &[[f64; 2]], dx0: f64, rem: f64, pz: f64) -> Row {
    let count = start.len() - 1;
    let mut acc = [[0.0f64; LANES]; 6];
    let mut k = 0;
    while k < count {
        let (st, n, most) = lane_offsets(start, k, count);
        if most > 0 {
            let mut dx = [0.0; LANES];
            let mut w = [0.0; LANES];
            for l in 0..LANES {
                dx[l] = (dx0 + k as f64) + l as f64;
                w[l] = (rem - dx[l] * dx[l]).max(0.0).sqrt();
            }
            for s in 0..most {
                let (a, b) = gather_lanes(iv, &st, &n, s, pz);
                for l in 0..LANES {
                    // Branch-free clip: an interval outside the chord adds a zero-length segment.
                    let lo = a[l].max(0.0 - w[l]);
                    let hi = b[l].min(w[l]).max(lo);
                    let len = hi - lo;
                    let (h2, l2) = (hi * hi, lo * lo);
                    let iz = 0.5 * (h2 - l2);
                    let izz = (h2 * hi - l2 * lo) * (1.0 / 3.0);
                    acc[0][l] += len;
                    acc[1][l] += dx[l] * len;
                    acc[2][l] += (dx[l] * dx[l]) * len;
                    acc[3][l] += iz;
                    acc[4][l] += dx[l] * iz;
                    acc[5][l] += izz;
                }
            }
        }
        k += LANES;
    }
    let sum = |x: [f64; LANES]| (x[0] + x[1]) + (x[2] + x[3]);
    Row { l: sum(acc[0]), lx: sum(acc[1]), lxx: sum(acc[2]), z: sum(acc[3]), zx: sum(acc[4]), zz: sum(acc[5]) }
}

/// Whether the four columns from `k` all exist and hold exactly one interval each (the common
/// case away from thin parts): their intervals are then consecutive in memory, which the AVX2
/// kernel loads with two vector loads (the values, and so the results, are those of the
/// portable kernel's lane-by-lane loads).
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn single_intervals(start: &[u32], k: usize, count: usize) -> bool {
    k + LANES <= count && {
        let s0 = start[k];
        start[k + 1] == s0 + 1 && start[k + 2] == s0 + 2 && start[k + 3] == s0 + 3 && start[k + 4] == s0 + 4
    }
}

/// CSR offsets and interval counts of the four columns from `k` (zero past the row's end), and
/// the largest count.
#[inline(always)]
fn lane_offsets(start: &[u32], k: usize, count: usize) -> ([usize; LANES], [usize; LANES], usize) {
    let mut st = [0usize; LANES];
    let mut n = [0usize; LANES];
    for l in 0..LANES {
        if k + l < count {
            st[l] = start[k + l] as usize;
            n[l] = start[k + l + 1] as usize - st[l];
        }
    }
    (st, n, n.iter().copied().max().unwrap_or(0))
}

/// The s-th interval of each lane's column, relative to `pz` (zero-length past a column's
/// last interval).
#[inline(always)]
fn gather_lanes(iv: &[[f64; 2]], st: &[usize; LANES], n: &[usize; LANES], s: usize, pz: f64) -> ([f64; LANES], [f64; LANES]) {
    let (mut a, mut b) = ([0.0; LANES], [0.0; LANES]);
    for l in 0..LANES {
        if s < n[l] {
            let [x, y] = iv[st[l] + s];
            a[l] = x - pz;
            b[l] = y - pz;
        }
    }
    (a, b)
}

/// AVX2 version of [`ball_row_body`]: the same operations in the same order on 4-lane vectors.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn ball_row_avx2(start: &[u32], iv: &[[f64; 2]], dx0: f64, rem: f64, pz: f64) -> Row {
    use std::arch::x86_64::*;
    let count = start.len() - 1;
    let zero = _mm256_setzero_pd();
    let half = _mm256_set1_pd(0.5);
    let third = _mm256_set1_pd(1.0 / 3.0);
    let remv = _mm256_set1_pd(rem);
    let lane = _mm256_set_pd(3.0, 2.0, 1.0, 0.0);
    let mut acc = [zero; 6];
    let mut k = 0;
    let pzv = _mm256_set1_pd(pz);
    while k < count {
        let single = single_intervals(start, k, count);
        let (st, n, most) = if single { ([0; LANES], [1; LANES], 1) } else { lane_offsets(start, k, count) };
        if most > 0 {
            let dx = _mm256_add_pd(_mm256_set1_pd(dx0 + k as f64), lane);
            let dx2 = _mm256_mul_pd(dx, dx);
            let w = _mm256_sqrt_pd(_mm256_max_pd(_mm256_sub_pd(remv, dx2), zero));
            let neg_w = _mm256_sub_pd(zero, w);
            for s in 0..most {
                let (av, bv) = if single {
                    // Four consecutive [a, b] pairs: two loads, then de-interleave.
                    let p = iv[start[k] as usize..start[k] as usize + LANES].as_ptr() as *const f64;
                    // SAFETY: the slice above holds the eight values.
                    let (v0, v1) = unsafe { (_mm256_loadu_pd(p), _mm256_loadu_pd(p.add(4))) };
                    let (lo, hi) = (_mm256_unpacklo_pd(v0, v1), _mm256_unpackhi_pd(v0, v1));
                    (_mm256_sub_pd(_mm256_permute4x64_pd::<0b11_01_10_00>(lo), pzv), _mm256_sub_pd(_mm256_permute4x64_pd::<0b11_01_10_00>(hi), pzv))
                } else {
                    let (a, b) = gather_lanes(iv, &st, &n, s, pz);
                    // SAFETY: the arrays hold four lanes each.
                    unsafe { (_mm256_loadu_pd(a.as_ptr()), _mm256_loadu_pd(b.as_ptr())) }
                };
                let lo = _mm256_max_pd(av, neg_w);
                let hi = _mm256_max_pd(_mm256_min_pd(bv, w), lo);
                let len = _mm256_sub_pd(hi, lo);
                let h2 = _mm256_mul_pd(hi, hi);
                let l2 = _mm256_mul_pd(lo, lo);
                let iz = _mm256_mul_pd(half, _mm256_sub_pd(h2, l2));
                let izz = _mm256_mul_pd(_mm256_sub_pd(_mm256_mul_pd(h2, hi), _mm256_mul_pd(l2, lo)), third);
                acc[0] = _mm256_add_pd(acc[0], len);
                acc[1] = _mm256_add_pd(acc[1], _mm256_mul_pd(dx, len));
                acc[2] = _mm256_add_pd(acc[2], _mm256_mul_pd(dx2, len));
                acc[3] = _mm256_add_pd(acc[3], iz);
                acc[4] = _mm256_add_pd(acc[4], _mm256_mul_pd(dx, iz));
                acc[5] = _mm256_add_pd(acc[5], izz);
            }
        }
        k += LANES;
    }
    let sum = |v: __m256d| {
        let mut x = [0.0f64; 4];
        // SAFETY: `x` has room for the four lanes.
        unsafe { _mm256_storeu_pd(x.as_mut_ptr(), v) };
        (x[0] + x[1]) + (x[2] + x[3])
    };
    Row { l: sum(acc[0]), lx: sum(acc[1]), lxx: sum(acc[2]), z: sum(acc[3]), zx: sum(acc[4]), zz: sum(acc[5]) }
}


/// Segment of C_κ's column chord between the roots of κz² + 2n_z z + c = 0, clipped to [−w, w],
/// as (a, b) with b ≥ a (empty: b = a). Branch-free, in the operation order of the AVX2 path.
#[inline(always)]
fn root_segment(kappa: f32, inv_kappa: f32, nz: f32, nz2: f32, c: f32, w: f32) -> (f32, f32) {
    let disc = nz2 - kappa * c;
    let sd = disc.max(0.0).sqrt();
    // Roots without cancellation: t = −(n_z + sign(n_z)√D), z = t/κ and c/t.
    let t = 0.0 - (nz + sd.copysign(nz));
    let (z1, z2) = (t * inv_kappa, c / t);
    let a = z1.min(z2).max(0.0 - w);
    let b = z1.max(z2).min(w).max(a);
    let b = if disc >= 0.0 { b } else { a };
    (a, b)
}

/// Lane width of the f64 raw-pass kernel and of the f32 control kernel.
const LANES: usize = 4;
const LANES32: usize = 8;

/// Per-row parameters of the control kernel, in `f32`.
///
/// Precision: the control pass runs in `f32` with per-row sums widened to `f64`. Chord ends are
/// relative to p (|z| ≤ r ≤ 256 voxels), so their error is below 1e-5 voxel; a row has at most
/// ⌈(2r+1)/8⌉ lane groups, so the row sums lose less than 1e-6 relative. The lattice errors the
/// control cancels are of order 1 voxel in V, five orders above that.
#[derive(Clone, Copy)]
struct ControlRow {
    dx0: f32,
    count: usize,
    rem: f32,
    base: f32,
    kap: f32,
    inv: f32,
    two_nx: f32,
    nz: f32,
    nz2: f32,
}

/// Widens eight `f32` lane sums to one `f64`, in a fixed order.
#[inline(always)]
fn widen_sum(x: [f32; LANES32]) -> f64 {
    let x = x.map(f64::from);
    ((x[0] + x[1]) + (x[2] + x[3])) + ((x[4] + x[5]) + (x[6] + x[7]))
}

/// One row of the control pass for the two chords (full ball, C): the six sums of [`Row`] for
/// each. Portable version of [`control_row_avx2`], same operations.
#[inline(always)]
fn control_row_body<const FULL: bool>(q: &ControlRow) -> [Row; 2] {
    let mut acc = [[[0.0f32; LANES32]; 6]; 2];
    let mut k = 0;
    while k < q.count {
        for l in 0..LANES32 {
            let dx = (q.dx0 + k as f32) + l as f32;
            let dx2 = dx * dx;
            let w2 = if ((k as f32) + l as f32) < q.count as f32 { q.rem - dx2 } else { 0.0 };
            let w = w2.max(0.0).sqrt();
            let c = (q.base + q.kap * dx2) + q.two_nx * dx;
            let seg = [(0.0 - w, w), root_segment(q.kap, q.inv, q.nz, q.nz2, c, w)];
            for (t, &(lo, hi)) in seg.iter().enumerate().skip(if FULL { 0 } else { 1 }) {
                let len = hi - lo;
                let (h2, l2) = (hi * hi, lo * lo);
                let iz = 0.5 * (h2 - l2);
                let izz = (h2 * hi - l2 * lo) * (1.0 / 3.0);
                let a = &mut acc[t];
                a[0][l] += len;
                a[1][l] += dx * len;
                a[2][l] += dx2 * len;
                a[3][l] += iz;
                a[4][l] += dx * iz;
                a[5][l] += izz;
            }
        }
        k += LANES32;
    }
    let row = |a: &[[f32; LANES32]; 6]| Row { l: widen_sum(a[0]), lx: widen_sum(a[1]), lxx: widen_sum(a[2]), z: widen_sum(a[3]), zx: widen_sum(a[4]), zz: widen_sum(a[5]) };
    [if FULL { row(&acc[0]) } else { Row::default() }, row(&acc[1])]
}

/// AVX2 version of [`control_row_body`]: the same `f32` operations in the same order on
/// 8-lane vectors (no fused multiply-add), so its results equal the portable version's.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn control_row_avx2<const FULL: bool>(q: &ControlRow) -> [Row; 2] {
    use std::arch::x86_64::*;
    let zero = _mm256_setzero_ps();
    let half = _mm256_set1_ps(0.5);
    let third = _mm256_set1_ps(1.0 / 3.0);
    let two_nx = _mm256_set1_ps(q.two_nx);
    let nz = _mm256_set1_ps(q.nz);
    let nz2 = _mm256_set1_ps(q.nz2);
    let nz_sign = _mm256_and_ps(nz, _mm256_set1_ps(-0.0));
    let remv = _mm256_set1_ps(q.rem);
    let countv = _mm256_set1_ps(q.count as f32);
    let lane = _mm256_set_ps(7.0, 6.0, 5.0, 4.0, 3.0, 2.0, 1.0, 0.0);
    let kv = _mm256_set1_ps(q.kap);
    let basev = _mm256_set1_ps(q.base);
    let invv = _mm256_set1_ps(q.inv);
    let mut acc = [[zero; 6]; 2];
    let mut k = 0;
    while k < q.count {
        let kf = _mm256_set1_ps(k as f32);
        let dx = _mm256_add_ps(_mm256_set1_ps(q.dx0 + k as f32), lane);
        let dx2 = _mm256_mul_ps(dx, dx);
        let w2 = _mm256_blendv_ps(zero, _mm256_sub_ps(remv, dx2), _mm256_cmp_ps::<_CMP_LT_OQ>(_mm256_add_ps(kf, lane), countv));
        let w = _mm256_sqrt_ps(_mm256_max_ps(w2, zero));
        let neg_w = _mm256_sub_ps(zero, w);
        let c = _mm256_add_ps(_mm256_add_ps(basev, _mm256_mul_ps(kv, dx2)), _mm256_mul_ps(two_nx, dx));
        let disc = _mm256_sub_ps(nz2, _mm256_mul_ps(kv, c));
        let sd = _mm256_sqrt_ps(_mm256_max_ps(disc, zero));
        // copysign(sd, n_z): sd is non-negative, so OR in n_z's sign bit.
        let t = _mm256_sub_ps(zero, _mm256_add_ps(nz, _mm256_or_ps(sd, nz_sign)));
        let z1 = _mm256_mul_ps(t, invv);
        let z2 = _mm256_div_ps(c, t);
        let lo = _mm256_max_ps(_mm256_min_ps(z1, z2), neg_w);
        let hi = _mm256_max_ps(_mm256_min_ps(_mm256_max_ps(z1, z2), w), lo);
        let hi = _mm256_blendv_ps(lo, hi, _mm256_cmp_ps::<_CMP_GE_OQ>(disc, zero));
        let segs = [(neg_w, w), (lo, hi)];
        for (t, &(lo, hi)) in segs.iter().enumerate().skip(if FULL { 0 } else { 1 }) {
            let len = _mm256_sub_ps(hi, lo);
            let h2 = _mm256_mul_ps(hi, hi);
            let l2 = _mm256_mul_ps(lo, lo);
            let iz = _mm256_mul_ps(half, _mm256_sub_ps(h2, l2));
            let izz = _mm256_mul_ps(_mm256_sub_ps(_mm256_mul_ps(h2, hi), _mm256_mul_ps(l2, lo)), third);
            let a = &mut acc[t];
            a[0] = _mm256_add_ps(a[0], len);
            a[1] = _mm256_add_ps(a[1], _mm256_mul_ps(dx, len));
            a[2] = _mm256_add_ps(a[2], _mm256_mul_ps(dx2, len));
            a[3] = _mm256_add_ps(a[3], iz);
            a[4] = _mm256_add_ps(a[4], _mm256_mul_ps(dx, iz));
            a[5] = _mm256_add_ps(a[5], izz);
        }
        k += LANES32;
    }
    let sum = |v: __m256| {
        let mut x = [0.0f32; LANES32];
        // SAFETY: `x` has room for the eight lanes.
        unsafe { _mm256_storeu_ps(x.as_mut_ptr(), v) };
        widen_sum(x)
    };
    let row = |a: &[__m256; 6]| Row { l: sum(a[0]), lx: sum(a[1]), lxx: sum(a[2]), z: sum(a[3]), zx: sum(a[4]), zz: sum(a[5]) };
    [if FULL { row(&acc[0]) } else { Row::default() }, row(&acc[1])]
}

/// Discrete moments, with the same columns (integer i, j) as [`ball_moments`], of the control
/// solid C = {x : κ|x − p|² + 2 n·(x − p) ≤ 0} inside B(r, p): a ball of radius 1/κ tangent to
/// the plane n·(x − p) = 0 at p (κ > 0, convex), its complement (κ < 0) or the half-space (κ = 0).
/// Only the fractional part of p matters. `kappa` is in grid units.
pub fn control_moments(p: DVec3, r: f64, n: DVec3, kappa: f64) -> Moments {
    // κ = 0 (the half-space) is the limit of tiny κ of either sign; use the κ > 0 form.
    let kap = if kappa == 0.0 { 1e-30 } else { kappa };
    // The full-ball chord is needed only for κ < 0.
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx2") {
        // SAFETY: the feature was detected at run time.
        return unsafe { if kap < 0.0 { control_disc_avx2::<true>(p, r, n, kap) } else { control_disc_avx2::<false>(p, r, n, kap) } };
    }
    if kap < 0.0 { control_disc::<false, true>(p, r, n, kap) } else { control_disc::<false, false>(p, r, n, kap) }
}

/// The control pass over the rows of the disc (see [`control_moments`]), with the AVX2 row
/// kernel when `AVX` (only called so from [`control_disc_avx2`], where the kernel inlines).
#[inline(always)]
fn control_disc<const AVX: bool, const FULL: bool>(p: DVec3, r: f64, n: DVec3, kap: f64) -> Moments {
    let mut out = Moments::default();
    let mut full = Moments::default();
    for_each_row(p, r, |_j, dy, rem, ilo, ihi| {
        if ihi < ilo {
            return;
        }
        let q = ControlRow {
            dx0: (ilo as f64 - p.x) as f32,
            count: (ihi - ilo + 1) as usize,
            rem: rem as f32,
            base: (kap * dy * dy + 2.0 * n.y * dy) as f32,
            kap: kap as f32,
            inv: (1.0 / kap) as f32,
            two_nx: (2.0 * n.x) as f32,
            nz: n.z as f32,
            nz2: (n.z * n.z) as f32,
        };
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `AVX` is set only by `control_disc_avx2`, which runs with AVX2 enabled.
        let rows = if AVX { unsafe { control_row_avx2::<FULL>(&q) } } else { control_row_body::<FULL>(&q) };
        #[cfg(not(target_arch = "x86_64"))]
        let rows = control_row_body::<FULL>(&q);
        if FULL {
            add_row(&mut full, &rows[0], dy);
        }
        add_row(&mut out, &rows[1], dy);
    });
    // Inside C: between the roots for κ > 0, outside them for κ < 0.
    if kap < 0.0 { full.add_scaled(&out, -1.0) } else { out }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn control_disc_avx2<const FULL: bool>(p: DVec3, r: f64, n: DVec3, kap: f64) -> Moments {
    control_disc::<true, FULL>(p, r, n, kap)
}

/// ∫_a^b z^m Σ c_k z^k dz.
fn poly_int(c: &[f64], m: i32, a: f64, b: f64) -> f64 {
    c.iter().enumerate().map(|(k, ck)| {
        let e = k as i32 + m + 1;
        ck * (b.powi(e) - a.powi(e)) / e as f64
    }).sum()
}

/// Exact moments of B(r, p) ∩ C (the control solid of [`control_moments`]), centred on p.
///
/// In the frame with z along n, C is the ball of radius 1/κ centred at −n/κ (κ > 0). The two
/// spheres meet at z₀ = −κr²/2; below it the cross-section is the ball's disc, a² = r² − z²,
/// above it C's, a² = −z² − 2z/κ. Then V = ∫πa², ∫z = ∫πa²z, ∫z² = ∫πa²z², ∫x² = ∫πa⁴/4.
/// For κ < 0, C is the complement of the mirrored κ > 0 solid: full ball minus mirrored lens.
/// κ = 0 gives the half ball ([`half_ball_exact`]). Each term is O(1) as κ → 0 (no cancellation).
pub fn control_exact(r: f64, n: DVec3, kappa: f64) -> Moments {
    let k = kappa.abs();
    let (v, mz, mzz, mxx) = if k == 0.0 {
        let h = half_ball_exact(r, DVec3::Z);
        (h.v, h.m1[2], h.m2[2], h.m2[0])
    } else {
        let pi = std::f64::consts::PI;
        let z0 = -k * r * r / 2.0;
        let r2 = r * r;
        // Piece 1: a² = r² − z², a⁴ = r⁴ − 2r²z² + z⁴ on [−r, z0].
        let a2 = [r2, 0.0, -1.0];
        let a4 = [r2 * r2, 0.0, -2.0 * r2, 0.0, 1.0];
        // Piece 2: a² = −2z/κ − z², a⁴ = 4z²/κ² + 4z³/κ + z⁴ on [z0, 0].
        let b2 = [0.0, -2.0 / k, -1.0];
        let b4 = [0.0, 0.0, 4.0 / (k * k), 4.0 / k, 1.0];
        let both = |c1: &[f64], c2: &[f64], m: i32| poly_int(c1, m, -r, z0) + poly_int(c2, m, z0, 0.0);
        let v = pi * both(&a2, &b2, 0);
        let mz = pi * both(&a2, &b2, 1);
        let mzz = pi * both(&a2, &b2, 2);
        let mxx = pi / 4.0 * both(&a4, &b4, 0);
        if kappa > 0.0 {
            (v, mz, mzz, mxx)
        } else {
            let full_v = 4.0 / 3.0 * pi * r.powi(3);
            let full_2 = 4.0 / 15.0 * pi * r.powi(5);
            (full_v - v, mz, full_2 - mzz, full_2 - mxx)
        }
    };
    // Back to the grid frame: ∫x = Mz n, ∫xxᵀ = Mxx (I − nnᵀ) + Mzz nnᵀ.
    let t = |a: usize, b: usize| (mzz - mxx) * n[a] * n[b] + if a == b { mxx } else { 0.0 };
    Moments { v, m1: (n * mz).to_array(), m2: [t(0, 0), t(1, 1), t(2, 2), t(0, 1), t(0, 2), t(1, 2)] }
}

/// Outward unit normal guess from raw moments: opposite the barycenter offset; `None` when the
/// barycenter coincides with p (a ball entirely inside or outside, or degenerate).
pub fn normal_from(m: &Moments) -> Option<DVec3> {
    let s = m.first();
    (s.length_squared() > 0.0 && m.v > 0.0).then(|| -s.normalize())
}

/// Mean curvature (grid units) from a ball volume, eq. (28), clamped to |κ| ≤ 1/r.
fn h_ball(v: f64, r: f64) -> f64 {
    let pi = std::f64::consts::PI;
    (4.0 / (pi * r.powi(4)) * (2.0 * pi / 3.0 * r.powi(3) - v)).clamp(-1.0 / r, 1.0 / r)
}

/// Bias-corrected moments: `M_disc(D) − M_disc(C) + M_exact(C)` (see module doc), with the
/// control C tangent at p with the raw normal and the raw volume's mean curvature (eq. 28).
///
/// (A secant step on the fixed point κ = H_ball(V_corr(κ)), with C evaluated at two
/// curvatures, was measured as well: with the per-vertex column axis it changed the RMS errors
/// of the accuracy tests by less than 0.02 percentage points at r/h ≥ 16, at twice the cost.)
pub fn corrected_ball_moments(cols: &ColumnSet, p: DVec3, r: f64) -> Moments {
    let raw = ball_moments(cols, p, r);
    let Some(n) = normal_from(&raw) else { return raw };
    let kappa = h_ball(raw.v, r);
    raw.add_scaled(&control_moments(p, r, n, kappa), -1.0).add_scaled(&control_exact(r, n, kappa), 1.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::shapes::SplitMix;

    /// The AVX2 and portable raw-pass kernels give the same bits on random rows.
    #[test]
    fn ball_kernels_agree_bit_for_bit() {
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx2") {
            let mut rng = SplitMix(9);
            for _ in 0..2000 {
                let ncol = 1 + (rng.uniform() * 21.0) as usize;
                let mut start = vec![0u32];
                let mut iv = Vec::new();
                for _ in 0..ncol {
                    let mut z = rng.normal() * 10.0;
                    for _ in 0..(rng.uniform() * 3.5) as usize {
                        let z1 = z + rng.uniform() * 8.0;
                        iv.push([z, z1]);
                        z = z1 + rng.uniform() * 4.0;
                    }
                    start.push(iv.len() as u32);
                }
                let (dx0, rem, pz) = (-10.0 * rng.uniform(), 100.0 * rng.uniform(), rng.normal());
                let a = ball_row_body(&start, &iv, dx0, rem, pz);
                // SAFETY: AVX2 was detected above.
                let b = unsafe { ball_row_avx2(&start, &iv, dx0, rem, pz) };
                for (u, v) in [(a.l, b.l), (a.lx, b.lx), (a.lxx, b.lxx), (a.z, b.z), (a.zx, b.zx), (a.zz, b.zz)] {
                    assert_eq!(u.to_bits(), v.to_bits(), "{u} vs {v}");
                }
            }
        }
    }

    /// The AVX2 and portable control kernels give the same bits on random rows.
    #[test]
    fn control_kernels_agree_bit_for_bit() {
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx2") {
            let mut rng = SplitMix(5);
            for _ in 0..2000 {
                let n = DVec3::new(rng.normal(), rng.normal(), rng.normal()).normalize();
                let kap = rng.normal() as f32 * 0.05;
                let q = ControlRow {
                    dx0: -10.0 * rng.uniform() as f32,
                    count: (rng.uniform() * 23.0) as usize,
                    rem: 100.0 * rng.uniform() as f32,
                    base: rng.normal() as f32,
                    kap,
                    inv: 1.0 / kap,
                    two_nx: 2.0 * n.x as f32,
                    nz: n.z as f32,
                    nz2: (n.z * n.z) as f32,
                };
                let a = control_row_body::<true>(&q);
                // SAFETY: AVX2 was detected above.
                let b = unsafe { control_row_avx2::<true>(&q) };
                for (x, y) in a.iter().zip(&b) {
                    for (u, v) in [(x.l, y.l), (x.lx, y.lx), (x.lxx, y.lxx), (x.z, y.z), (x.zx, y.zx), (x.zz, y.zz)] {
                        assert_eq!(u.to_bits(), v.to_bits(), "{u} vs {v}");
                    }
                }
            }
        }
    }
}
