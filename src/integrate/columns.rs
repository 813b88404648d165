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
//! `M(D) = M_disc(D) − M_disc(C) + M_exact(C)` with C = {x : (x − p)ᵀS(x − p) + 2 n·(x − p) ≤ 0}
//! ([`Control`]), the quadric tangent at p with principal curvatures k1, k2 along d1, d2:
//! S = k1 d1d1ᵀ + k2 d2d2ᵀ + H nnᵀ, H = (k1 + k2)/2, a ball of radius 1/H where k1 = k2. n is
//! the outward direction opposite the barycenter, H the volume's H_ball (eq. 28), k1 − k2 and
//! d1, d2 the tangential second moments' (eqs. 11–12); its exact moments are tabulated
//! ([`super::quadric`]). The same discrete rule is used for both terms, so its bias cancels to
//! first order in the deviation of D from C. Two passes below r/h = 32 (`passes`): the first
//! control is read from the raw moments, the second from the first's corrected ones, since the
//! raw moments' own lattice error shows as an anisotropy (on spheres). Measured on the sphere,
//! ellipsoid and torus at r = 0.1: the max RMS error of k1 and k2 at r/h = 8 went from
//! 1.19 / 1.09 / 2.69% with the sphere control to 0.40 / 0.59 / 0.43% (`tests/all/accuracy.rs`);
//! a whole `ball` job from 0.91 to 1.11 s (164k-vertex ellipsoid, one thread, r/h = 16). A
//! half-space control (κ = 0) leaves the rim jump κr²/2 of the lens between plane and surface,
//! which is why C is curved.
//!
//! **One-sided solid.** On a surface that is not closed, each ball integrates the solid bounded
//! by the sheet through p alone ([`Sheet`]), read from the crossings within r + h of p
//! ([`ColumnSet::near_intervals`]), which every tile holds; `docs/method.md` gives the rules
//! for columns without the sheet, near a rim and in thin walls.
//!
//! **Kernels.** Eight balls at a time, one per lane (`integrate::lanes`): every lane walks the same
//! list of column offsets from its cell, the [`DiscPattern`], so there is no per-ball row loop,
//! no ragged row end and no sum across lanes. A lane's result therefore does not depend on which
//! balls share its batch (nor would it on the lane width). Both passes run in `f32` with `f64`
//! sums (the precision argument is at [`DiscPattern`]), products that are summed at once fused
//! (one rounding, 6–15% off both passes, `cargo bench --bench columns`); the AVX2 and FMA version
//! is chosen at run time (compiled with AVX-512's 32 registers where the CPU has them, the same
//! operations), and the portable one runs the same operations in the same order, its fused
//! multiply-adds IEEE's as the instruction's are (tested bit for bit).

#[cfg(target_arch = "x86_64")]
use super::lanes::avx2::A8;
use super::lanes::{F8, P8, W4};
use super::{Moments, half_ball_exact};
use crate::brick::floor_i;
use crate::occupancy::{BIG, ColumnSet};
use glam::DVec3;

/// Control passes per ball of radius `r` (grid units): each builds its control from the moments
/// the one before corrected. The second pass removes the raw moments' lattice anisotropy from
/// the first control, which at r/h = 32 is below the estimators' own bias: measured max RMS of
/// k1, k2 (r = 0.1, `tests/all/accuracy.rs`) with one pass / two, sphere 0.39 / 0.29% at
/// r/h = 16, 0.30 / 0.28 at 24, 0.286 / 0.28 at 32; ellipsoid 0.58 / 0.58 and torus
/// 0.41–0.43 / 0.41 at all three. One pass from r/h = 32 on saves a third of the kernel there.
fn passes(r: f64) -> usize {
    if r >= 31.5 { 1 } else { 2 }
}

/// Balls evaluated together, one per lane.
pub const LANES: usize = 8;

/// Most pattern columns summed per lane in `f32` before the sums are widened to `f64`.
const WIDEN: usize = 16;

/// One column offset di of a [`DiscPattern`] row, with the `f32` values the kernels use.
#[derive(Clone, Copy)]
struct Offset {
    di: i32,
    x: f32,
    two_x: f32,
    /// r² − di² − dj², exact in `f64`, then rounded.
    r0: f32,
    /// Whether the column can lie in the inner disc ([`INNER`]) of a ball in the cell (with a
    /// voxel to spare).
    inner: bool,
}

/// A run of at most [`WIDEN`] offsets of one pattern row dj.
struct Run {
    dj: i32,
    y: f32,
    two_y: f32,
    offs: std::ops::Range<usize>,
}

/// The column offsets (di, dj) from the cell ⌊p⌋ that the disc of radius r around p can meet
/// for some p in that cell, in runs along rows. Columns of the pattern outside a given disc
/// have an empty chord and add exact zeros.
///
/// Precision: both passes run in `f32`. With f = p − ⌊p⌋ (exact to 6e-8), the chord's
/// r² − dx² − dy² is formed as r0 + 2di·f_x + (2dj·f_y − |f|²), whose terms near the rim are
/// O(r), so its error is about 8r·2⁻²⁴ (1e-4 voxel² at r = 256) rather than r²·2⁻²⁴; chord ends
/// relative to p have errors below 2e-5 voxel, and both passes compute the same chords with the
/// same operations. A lane sums one run, at most `WIDEN` = 16 terms, in `f32`; the runs are
/// widened to `f64` and weighted by dy there, so the sums lose less than 1e-6 relative. The
/// lattice errors the control cancels are of order one voxel³ in V, five orders above that.
/// (Measured: `f32_sums_match_f64` below.)
pub struct DiscPattern {
    r: f64,
    offs: Vec<Offset>,
    runs: Vec<Run>,
    /// Smallest and largest (di, dj).
    lo: (i64, i64),
    hi: (i64, i64),
}

impl DiscPattern {
    /// The pattern of balls of radius `r` (grid units).
    pub fn new(r: f64) -> DiscPattern {
        // Distance from the cell to the nearest point of column offset d.
        let near = |d: i32| if d >= 1 { (d - 1) as f64 } else { -d as f64 };
        let e = r.ceil() as i32 + 1;
        let (mut offs, mut runs) = (Vec::new(), Vec::new());
        let (mut lo, mut hi) = ((i64::MAX, i64::MAX), (i64::MIN, i64::MIN));
        for dj in -e..=e {
            let row: Vec<i32> = (-e..=e).filter(|&di| near(di).powi(2) + near(dj).powi(2) < r * r).collect();
            if row.is_empty() {
                continue;
            }
            (lo, hi) = ((lo.0.min(row[0] as i64), lo.1.min(dj as i64)), (hi.0.max(*row.last().unwrap() as i64), hi.1.max(dj as i64)));
            // Runs of balanced lengths.
            let n = row.len().div_ceil(WIDEN);
            for k in 0..n {
                let first = offs.len();
                for &di in &row[k * row.len() / n..(k + 1) * row.len() / n] {
                    let x = di as f32;
                    let r0 = (r * r - (di as f64).powi(2) - (dj as f64).powi(2)) as f32;
                    let inner = near(di).powi(2) + near(dj).powi(2) < (r * (1.0 - INNER * INNER).sqrt() + 1.0).powi(2);
                    offs.push(Offset { di, x, two_x: 2.0 * x, r0, inner });
                }
                runs.push(Run { dj, y: dj as f32, two_y: 2.0 * dj as f32, offs: first..offs.len() });
            }
        }
        DiscPattern { r, offs, runs, lo, hi }
    }
}

/// Per-lane cell data of a batch: ⌊p⌋, f = p − ⌊p⌋ in `f32` and |f|², and f_y in `f64`.
struct Cell<S: F8> {
    cx: [i64; LANES],
    cy: [i64; LANES],
    fx: S,
    fy: S,
    q: S,
    fy64: [S::W; 2],
}

#[inline(always)]
fn cell<S: F8>(pts: &[DVec3; LANES]) -> Cell<S> {
    let cx = pts.map(|p| floor_i(p.x));
    let cy = pts.map(|p| floor_i(p.y));
    let fx = S::from_array(std::array::from_fn(|l| (pts[l].x - cx[l] as f64) as f32));
    let fy = S::from_array(std::array::from_fn(|l| (pts[l].y - cy[l] as f64) as f32));
    Cell { cx, cy, fx, fy, q: fx.mul(fx).add(fy.mul(fy)), fy64: fy.widen().into() }
}

/// One run's per-lane values: dy, and the chord's row term 2dj·f_y − |f|².
#[inline(always)]
fn run_row<S: F8>(c: &Cell<S>, run: &Run) -> (S, S) {
    (S::splat(run.y).sub(c.fy), S::splat(run.two_y).mul(c.fy).sub(c.q))
}

/// A pattern column's offset dx from each lane's p, dx², and the ball's half-chord w there
/// (zero outside the disc).
#[inline(always)]
fn chord<S: F8>(c: &Cell<S>, row: S, o: &Offset) -> [S; 3] {
    let dx = S::splat(o.x).sub(c.fx);
    let rem = S::splat(o.two_x).mul_add(c.fx, S::splat(o.r0)).add(row);
    [dx, dx.mul(dx), rem.max(S::splat(0.0)).sqrt()]
}

/// Length, 2∫z and 3∫z² of the segment [lo, hi] (hi ≥ lo); the factors ½ and ⅓ are applied
/// to the final sums, [`Sums::moments`]. Factored, hi² − lo² = (hi − lo)(hi + lo) and
/// hi³ − lo³ = (hi − lo)(hi² + hi·lo + lo²), so that an empty segment adds exact zeros whatever
/// its ends (a ball's value then does not depend on how an empty column was read).
#[inline(always)]
fn segment<S: F8>(lo: S, hi: S) -> (S, S, S) {
    let len = hi.sub(lo);
    (len, len.mul(hi.add(lo)), len.mul(hi.mul_add(lo, hi.mul_add(hi, lo.mul(lo)))))
}

/// Adds one segment per lane to a run's six sums: ∫1, dx∫1, dx²∫1, ∫z, dx∫z, ∫z² (up to the
/// factors of [`segment`]).
#[inline(always)]
fn add_segment<S: F8>(acc: &mut [S; 6], [dx, dx2, _]: &[S; 3], (len, iz, izz): (S, S, S)) {
    acc[0] = acc[0].add(len);
    acc[1] = dx.mul_add(len, acc[1]);
    acc[2] = dx2.mul_add(len, acc[2]);
    acc[3] = acc[3].add(iz);
    acc[4] = dx.mul_add(iz, acc[4]);
    acc[5] = acc[5].add(izz);
}

/// Adds the intervals [a, b] clipped to the chords [−w, w] (empty when outside: lo = hi, both
/// within the chord, so that ends of ±[`BIG`] never reach the squares of [`segment`]).
#[inline(always)]
fn clip_add<S: F8>(acc: &mut [S; 6], ch: &[S; 3], a: S, b: S) {
    let w = ch[2];
    let lo = a.max(S::splat(0.0).sub(w)).min(w);
    add_segment(acc, ch, segment(lo, b.min(w).max(lo)));
}

/// No sheets (the even-odd solid), for tests.
#[cfg(test)]
const NO_SHEETS: [Sheet; LANES] = [Sheet::NONE; LANES];

/// Ends beyond this (in grid units) are the ±[`BIG`] of [`ColumnSet::single`].
const FAR: f32 = 1e29;

/// The sheet through a ball's centre p, which bounds its one-sided solid (module doc, "One-sided
/// solid"). Permuted frame, grid units, relative to p.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sheet {
    /// Slopes of the tangent plane, z = gx·dx + gy·dy.
    pub gx: f64,
    /// See `gx`.
    pub gy: f64,
    /// How far from the plane a crossing may lie to be the sheet's.
    pub window: f64,
    /// Whether the solid lies below the sheet (the outward normal points up the column).
    pub below: bool,
    /// Whether a mesh boundary meets the cylinder of the ball's columns: the sheet may end
    /// inside the disc, so columns without it take the tangent plane instead of being trusted.
    pub open: bool,
    /// Whether a mesh boundary meets the cylinder of the ball's columns (at any height along z,
    /// within [`REACH`] of the radius along x or y, as far as every tile holds them): a column
    /// where the plane crosses the chord but no crossing does may then pass through a hole, and
    /// has lost its sheet. (Without a boundary near, such a column is a surface curving away.)
    pub rim: bool,
    /// Whether to leave other sheets out where the even-odd solid has them (a thin wall):
    /// set by [`BallKernel::corrected_sheets`] for balls where they cover [`THIN_SHARE`] of the
    /// disc, so that the scattered folds of a noisy surface keep their even-odd solid.
    pub thin: bool,
    /// Whether the ball's columns run along x or y of a surface read one-sided: they span only
    /// their tile, so a column with no crossing within [`REACH`] of the ball (and no rim near)
    /// takes its state from the complete z-columns where they know it ([`ZColumns`]).
    pub partial: bool,
}

/// How far beyond the radius, along a column from p, the sheet is looked for (grid units): the
/// columns of every tile hold the crossings that far, whatever the tiling (`occupancy::axes`),
/// so that the one-sided solid does not depend on it.
pub const REACH: f64 = 1.0;

/// How far along a column from a ball's tangent plane a crossing may lie to be its sheet's
/// (grid units, for a ball of radius `r`): half the radius, and a step for the grid.
pub fn window(r: f64) -> f64 {
    0.5 * r + 1.0
}

impl Sheet {
    /// No sheet: the even-odd solid.
    pub const NONE: Sheet = Sheet { gx: 0.0, gy: 0.0, window: 0.0, below: true, open: false, rim: false, thin: false, partial: false };
}

/// A tile's complete z-columns, seen from its columns along `axis` (0 or 1, in the permuted
/// frame of `occupancy::axes::SIGMA`): z-columns span the whole mesh, so the state they give a
/// point is the same in every tiling.
pub struct ZColumns<'a> {
    /// The z-columns.
    pub cols: &'a ColumnSet,
    /// The axis the other columns run along.
    pub axis: usize,
}

impl ZColumns<'_> {
    /// Whether the grid point `c` along column (i, j) (permuted frame) lies inside (just above,
    /// as a column's perturbation sees it), when the z-column through it has a crossing within
    /// `reach` of it or is balanced ([`ColumnSet::balanced`]); else its state could come through
    /// a hole far off.
    fn state(&self, (i, j): (i64, i64), c: i64, reach: f64) -> Option<bool> {
        // Permuted (x, y, z) are grid (y, z, x) for axis 0 and (z, x, y) for axis 1.
        let (x, y, h) = if self.axis == 0 { (c, i, j as f64) } else { (j, c, i as f64) };
        (self.cols.balanced(x, y) || self.cols.crossings(x, y).any(|(z, _)| (z - h).abs() < reach)).then(|| self.cols.inside_above(x, y, h))
    }

    /// [`ZColumns::state`] at the first grid point of the chord `along` ± `w` that has one,
    /// from its centre outwards: the chord crosses no surface, so every point of it has the
    /// same state.
    fn chord_state(&self, col: (i64, i64), along: f64, w: f64, reach: f64) -> Option<bool> {
        let n = w.floor() as i64;
        let c = along.round() as i64;
        std::iter::once(0).chain((1..=n).flat_map(|k| [-k, k])).find_map(|k| self.state(col, c + k, reach))
    }
}

/// The share of a ball's inner disc (radius r/2, [`INNER`]) where other sheets must cross its
/// chord for the one-sided solid to leave them out: a thin wall, whose other face runs under
/// the sheet at a depth below r, rather than the folds of noise or the far side of a convex
/// surface curving round, which reach the chord only near the rim of the disc.
pub const THIN_SHARE: f64 = 0.5;

/// The share of a half ball that a ball's even-odd solid must stay below for the one-sided
/// solid to leave other sheets out: a wall thinner than about 0.4 r (a slab of thickness t
/// fills 1.5 t/r of it), where the folds of noise keep close to a half ball.
pub const THIN_VOLUME: f64 = 0.6;

/// Columns whose half-chord exceeds this share of r lie in the inner disc (radius r/2).
pub const INNER: f64 = 0.866_025_403_784_438_6;

/// What the one-sided solid of a ball found, in columns of its disc.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Cover {
    /// Columns where the sheet was missing and the tangent plane stood in for it.
    pub extrapolated: f32,
    /// Columns of the inner disc (radius r/2) where another sheet crossed the chord.
    pub other: f32,
}

impl Cover {
    /// `[cover, other]` as shares: of the disc of a ball of radius `r` (grid units) that the
    /// sheet covered, and of its inner disc where another sheet crossed the chord.
    pub fn shares(&self, r: f64) -> [f64; 2] {
        let disc = std::f64::consts::PI * r * r;
        [(1.0 - self.extrapolated as f64 / disc).max(0.0), (4.0 * self.other as f64 / disc).min(1.0)]
    }

    /// Whether a ball of radius `r` and volume `v` (grid units) is in a thin wall: another
    /// sheet crossed the chord over [`THIN_SHARE`] of the inner disc, and the solid fills less
    /// than [`THIN_VOLUME`] of a half ball.
    fn thin(&self, r: f64, v: f64) -> bool {
        self.shares(r)[1] >= THIN_SHARE && v < THIN_VOLUME * 2.0 / 3.0 * std::f64::consts::PI * r.powi(3)
    }
}

/// Per-lane constants of the sheet pass: slopes, window, the sign that makes the solid lie
/// below (−1 flips z), and whether the ball is open.
struct SheetLanes<S> {
    gx: S,
    gy: S,
    win: S,
    sgn: S,
    open: S,
    rim: S,
    thin: S,
    partial: S,
    /// The half-chord beyond which a column lies in the inner disc ([`INNER`]·r).
    inner: S,
    /// How far from p along a column the sheet is looked for ([`REACH`]).
    reach: S,
    /// Whether no lane is open, near a rim or thin (a closed surface, or an open one away
    /// from its rims): the columns keep their intervals.
    plain: bool,
    /// Whether some lane is partial.
    any_partial: bool,
}

impl<S: F8> SheetLanes<S> {
    /// The tangent plane's height at the column (dx, dy), in the flipped frame.
    #[inline(always)]
    fn plane(&self, dx: S, dy: S) -> S {
        self.gx.mul(dx).add(self.gy.mul(dy)).mul(self.sgn)
    }

    fn new(sh: &[Sheet; LANES], r: f64) -> Self {
        let f = |g: &dyn Fn(&Sheet) -> f32| S::from_array(std::array::from_fn(|l| g(&sh[l])));
        SheetLanes {
            gx: f(&|s| s.gx as f32),
            gy: f(&|s| s.gy as f32),
            win: f(&|s| s.window as f32),
            sgn: f(&|s| if s.below { 1.0 } else { -1.0 }),
            open: f(&|s| s.open as u8 as f32),
            rim: f(&|s| s.rim as u8 as f32),
            thin: f(&|s| s.thin as u8 as f32),
            partial: f(&|s| s.partial as u8 as f32),
            inner: S::splat((INNER * r) as f32),
            reach: S::splat((r + REACH) as f32),
            plain: sh.iter().all(|s| !(s.open || s.rim || s.thin)),
            any_partial: sh.iter().any(|s| s.partial),
        }
    }
}

/// The one-sided interval of a column, lane by lane ([a, b] relative to p as gathered from
/// [`ColumnSet::single`]), with the counters: in each lane's frame flipped so that the solid
/// lies below (`sgn`), the column's top b is the sheet when it lies within the window of the
/// tangent plane z0; then, in a thin ball, everything below it counts as inside (other sheets
/// left out). A column without the sheet keeps its interval (the sheet lies beyond the chord,
/// or curves away from the plane) unless the sheet is missing: in an open ball (a mesh boundary
/// meets its cylinder near the plane, so the sheet may have ended), or, with a boundary anywhere
/// in the cylinder, where the plane crosses the chord but no end of the interval does (a hole),
/// or where no end lies within the reach (the surface ended before the column). There the
/// tangent plane stands in, counted where it crosses the chord; in a thin ball it stands in
/// uncounted (the interval would bring the other wall back). `far` marks the lanes of a
/// partial column with no end within the reach otherwise: they take the z-columns' state, one
/// by one ([`far_segment`]). Unflipped afterwards.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn sheet_interval<S: F8, const DUAL: bool>(sh: &SheetLanes<S>, a: S, b: S, dx: S, dy: S, w: S) -> Sheeted<S> {
    let (zero, one) = (S::splat(0.0), S::splat(1.0));
    let (lo, hi) = flipped((a, b), sh.sgn);
    let z0 = sh.plane(dx, dy);
    // found: a top within the window of the plane and within the reach of p.
    let found = S::select_ge(sh.reach, abs(hi), S::select_ge(sh.win, abs(hi.sub(z0)), one, zero), zero);
    // Another sheet: the found interval's bottom inside the chord, in the inner disc.
    let other = found.mul(S::select_lt(zero.sub(w), lo, one, zero)).mul(S::select_lt(sh.inner, w, one, zero));
    let within = |h: S| within(lo, h).max(within(hi, h));
    let half = S::splat(0.5);
    // With `DUAL`, the reading of every lane as thin too (the same values as with `thin` set
    // below): everything below the sheet, or below the plane where the sheet is not found (so
    // no lane is `far`; the counters are the same).
    #[inline(always)]
    fn thin<S: F8, const DUAL: bool>(sgn: S, missing: S, found: S, z0: S, hi: S) -> (S, S) {
        if !DUAL {
            return (S::splat(0.0), S::splat(0.0));
        }
        let hi2 = S::select_ge(missing.max(S::splat(1.0).sub(found)), S::splat(0.5), z0, hi);
        flipped((S::splat(-BIG as f32), hi2), sgn)
    }
    let thin = |missing: S| thin::<S, DUAL>(sh.sgn, missing, found, z0, hi);
    if sh.plain {
        // No lane open, near a rim or thin: the plane never stands in (below, missing = plane
        // = 0), so the column keeps its interval, and only partial lanes can be `far`.
        let far = if sh.any_partial { one.sub(within(sh.reach)).mul(sh.partial) } else { zero };
        return Sheeted { ab: [(a.min(b), a.max(b)), thin(zero)], ext: zero, other, far };
    }
    // Where the plane crosses the chord but no end of the column's interval lies in it, the
    // sheet is missing (a hole): the column's interval comes from other parts of the surface.
    let crosses = S::select_lt(z0.max(zero.sub(z0)), w, one, zero);
    // Near a rim, a column with no crossing within the reach of p has lost its sheet too (the
    // surface ended before it), wherever the plane lies.
    let beyond = one.sub(within(sh.reach));
    let lost = crosses.mul(one.sub(within(w))).max(beyond);
    let missing = one.sub(found).mul(sh.open.max(sh.rim.mul(lost)));
    let plane = missing.max(one.sub(found).mul(sh.thin));
    // A partial column with no crossing within the reach, where the plane does not stand in:
    // it is read one by one, from the z-columns ([`far_segment`]).
    let far = one.sub(plane).mul(beyond).mul(sh.partial);
    // Extrapolated where the plane crosses the chord (elsewhere it only says which side of the
    // sheet the whole chord lies on).
    let ext = missing.mul(crosses);
    let lo2 = S::select_ge(found.mul(sh.thin).max(plane), half, S::splat(-BIG as f32), lo);
    let hi2 = S::select_ge(plane, half, z0, hi);
    // Back to the lane's frame.
    Sheeted { ab: [flipped((lo2, hi2), sh.sgn), thin(missing)], ext, other, far }
}

/// The segment (a, b) in the frame flipped by `sgn` (±1 per lane), ends in order: flipping
/// twice gives it back.
#[inline(always)]
fn flipped<S: F8>((a, b): (S, S), sgn: S) -> (S, S) {
    let (x, y) = (a.mul(sgn), b.mul(sgn));
    (x.min(y), x.max(y))
}

/// |x|, lane by lane (a function, not a closure, so that it inlines into the AVX2 kernels).
#[inline(always)]
fn abs<S: F8>(x: S) -> S {
    x.max(S::splat(0.0).sub(x))
}

/// 1 where −h < z < h, lane by lane, else 0.
#[inline(always)]
fn within<S: F8>(z: S, h: S) -> S {
    let (zero, one) = (S::splat(0.0), S::splat(1.0));
    S::select_lt(zero.sub(h), z, S::select_lt(z, h, one, zero), zero)
}

/// What [`sheet_interval`] gives a column, lane by lane.
struct Sheeted<S> {
    /// The one-sided interval, and (with `DUAL`) the thin reading's.
    ab: [(S, S); 2],
    /// 1 where the plane stood in for the sheet across the chord (either reading).
    ext: S,
    /// 1 where another sheet crossed the chord in the inner disc (either reading).
    other: S,
    /// 1 for a partial lane with no crossing within the reach (never in the thin reading).
    far: S,
}

/// Each lane's ten sums in `f64` (the order of [`Moments`]: V, ∫x, ∫y, ∫z, ∫x², ∫y², ∫z², ∫xy,
/// ∫xz, ∫yz, up to the factors of [`segment`]), in two halves of four lanes.
struct Sums<W>([[W; 10]; 2]);

impl<W: W4> Sums<W> {
    #[inline(always)]
    fn new() -> Self {
        Sums([[W::splat(0.0); 10]; 2])
    }

    /// Adds a run's six sums, at row offsets dy = dj − f_y (in `f64`).
    #[inline(always)]
    fn add<S: F8<W = W>>(&mut self, acc: &[S; 6], dj: i32, fy: &[W; 2]) {
        let wide = [acc[0].widen(), acc[1].widen(), acc[2].widen(), acc[3].widen(), acc[4].widen(), acc[5].widen()];
        for h in 0..2 {
            let [l, lx, lxx, z, zx, zz] = std::array::from_fn(|k| if h == 0 { wide[k].0 } else { wide[k].1 });
            let dy = W::splat(dj as f64).sub(fy[h]);
            let t = [l, lx, dy.mul(l), z, lxx, dy.mul(dy).mul(l), zz, dy.mul(lx), zx, dy.mul(z)];
            for k in 0..10 {
                self.0[h][k] = self.0[h][k].add(t[k]);
            }
        }
    }

    #[inline(always)]
    fn moments(&self) -> [Moments; LANES] {
        let scale = [1.0, 1.0, 1.0, 0.5, 1.0, 1.0, 1.0 / 3.0, 1.0, 0.5, 0.5];
        let mut out = [Moments::default(); LANES];
        for k in 0..10 {
            let (lo, hi) = (self.0[0][k].to_array(), self.0[1][k].to_array());
            for (l, m) in out.iter_mut().enumerate() {
                let x = scale[k] * if l < 4 { lo[l] } else { hi[l - 4] };
                match k {
                    0 => m.v = x,
                    1..=3 => m.m1[k - 1] = x,
                    _ => m.m2[k - 4] = x,
                }
            }
        }
        out
    }
}

/// Evaluates `body` with the lane type `S` of the best build for this CPU: AVX2 and FMA compiled
/// with AVX-512's 32 registers, AVX2 and FMA, or portable. Each runs the same operations in the
/// same order, so gives the same bits (tested); the SIMD builds are chosen by run-time detection,
/// which is what makes them sound. Returns from the calling function.
macro_rules! dispatch {
    ($(<$(const $c:ident: $ct:ty),*>)? ($($arg:ident: $ty:ty = $val:expr),*) -> $ret:ty, $S:ident => $body:expr) => {{
        #[cfg(target_arch = "x86_64")]
        {
            #[target_feature(enable = "avx2,fma,avx512f,avx512vl")]
            fn avx512$(<$(const $c: $ct),*>)?($($arg: $ty),*) -> $ret {
                type $S = A8;
                $body
            }
            #[target_feature(enable = "avx2,fma")]
            fn avx2$(<$(const $c: $ct),*>)?($($arg: $ty),*) -> $ret {
                type $S = A8;
                $body
            }
            if super::lanes::avx512_here() {
                // SAFETY: the features were detected at run time.
                return unsafe { avx512$(::<$($c),*>)?($($val),*) };
            }
            if super::lanes::avx2_here() {
                // SAFETY: the features were detected at run time.
                return unsafe { avx2$(::<$($c),*>)?($($val),*) };
            }
        }
        type $S = P8;
        $(let $arg: $ty = $val;)*
        $body
    }};
}

/// The columns integrator at one radius: the disc pattern, and the passes over it.
pub struct BallKernel {
    pat: DiscPattern,
}

impl BallKernel {
    /// For balls of radius `r` (grid units).
    pub fn new(r: f64) -> BallKernel {
        BallKernel { pat: DiscPattern::new(r) }
    }

    /// Bias-corrected moments `M_disc(D) − M_disc(C) + M_exact(C)` at each of `pts` (grid
    /// units; see the module doc), with the control C tangent at p with the raw normal and the
    /// raw volume's mean curvature (eq. 28). `cols` must cover the balls (the tile halo
    /// guarantees it).
    ///
    /// (A secant step on the fixed point κ = H_ball(V_corr(κ)), with C evaluated at two
    /// curvatures, was measured as well: with the per-vertex column axis it changed the RMS
    /// errors of the accuracy tests by less than 0.02 percentage points at r/h ≥ 16, at twice
    /// the cost.)
    pub fn corrected(&self, cols: &ColumnSet, pts: &[DVec3]) -> Vec<Moments> {
        self.corrected_any::<false>(cols, None, pts, &[]).into_iter().map(|(m, _)| m).collect()
    }

    /// [`BallKernel::corrected`] of each ball's one-sided solid: the solid bounded by the sheet
    /// through p only (`sheets`, one per point), with what each ball's disc covered.
    /// `z`: the tile's z-columns, for columns along x or y ([`Sheet::partial`]).
    pub fn corrected_sheets(&self, cols: &ColumnSet, z: Option<&ZColumns>, pts: &[DVec3], sheets: &[Sheet]) -> Vec<(Moments, Cover)> {
        self.corrected_any::<true>(cols, z, pts, sheets)
    }

    fn corrected_any<const SHEET: bool>(
        &self,
        cols: &ColumnSet,
        z: Option<&ZColumns>,
        pts: &[DVec3],
        sheets: &[Sheet],
    ) -> Vec<(Moments, Cover)> {
        let r = self.pat.r;
        let mut out = Vec::with_capacity(pts.len());
        let none = Sheet::NONE;
        // Whether the batch before had a ball in a thin wall: this one then reads its balls as
        // thin too in the same pass (walls run on; the readings are the same either way).
        let mut walls = false;
        for (ci, chunk) in pts.chunks(LANES).enumerate() {
            let batch: [DVec3; LANES] = std::array::from_fn(|l| chunk[l.min(chunk.len() - 1)]);
            let sh: [Sheet; LANES] = std::array::from_fn(|l| if SHEET { sheets[ci * LANES + l.min(chunk.len() - 1)] } else { none });
            let [(mut raw, mut cover), as_thin] = if SHEET && walls {
                self.raw_any::<SHEET, true>(cols, z, &batch, &sh)
            } else {
                self.raw_any::<SHEET, false>(cols, z, &batch, &sh)
            };
            // Balls in a thin wall: read with the other sheets left out.
            let thin: [bool; LANES] = std::array::from_fn(|l| SHEET && cover[l].thin(r, raw[l].v));
            if thin.iter().any(|&t| t) {
                let (raw2, cover2) = if walls {
                    as_thin
                } else {
                    let thin: [Sheet; LANES] = std::array::from_fn(|l| Sheet { thin: thin[l], ..sh[l] });
                    self.raw_any::<SHEET, false>(cols, z, &batch, &thin)[0]
                };
                for l in 0..LANES {
                    if thin[l] {
                        (raw[l], cover[l]) = (raw2[l], cover2[l]);
                    }
                }
            }
            walls = thin.contains(&true);
            let mut m = raw;
            for _ in 0..passes(r) {
                let ctl: [Option<(Control, Moments)>; LANES] = m.map(|m| control_of(&m, r));
                let disc = self.control(&batch, &ctl.map(|c| c.map_or(Control::sphere(DVec3::Z, 0.0), |c| c.0)));
                for l in 0..LANES {
                    m[l] = match &ctl[l] {
                        Some((_, exact)) => raw[l].add_scaled(&disc[l], -1.0).add_scaled(exact, 1.0),
                        None => raw[l],
                    };
                }
            }
            for l in 0..chunk.len() {
                let m = m[l];
                out.push((m, cover[l]));
            }
        }
        out
    }

    /// Raw discrete moments of B(r, p) ∩ D at eight points (grid units, centred on each p).
    pub fn raw(&self, cols: &ColumnSet, pts: &[DVec3; LANES]) -> [Moments; LANES] {
        let none = [Sheet::NONE; LANES];
        self.raw_any::<false, false>(cols, None, pts, &none)[0].0
    }

    /// The raw pass of [`raw_batch`].
    fn raw_any<const SHEET: bool, const DUAL: bool>(
        &self,
        cols: &ColumnSet,
        z: Option<&ZColumns>,
        pts: &[DVec3; LANES],
        sheets: &[Sheet; LANES],
    ) -> [([Moments; LANES], [Cover; LANES]); 2] {
        // AVX-512's registers: 3–4% faster at r/h = 16 and 32 in `bench/throughput.rs`, the same at 8.
        dispatch!(<const SHEET: bool, const DUAL: bool> (pat: &DiscPattern = &self.pat, cols: &ColumnSet = cols, z: Option<&ZColumns> = z,
            pts: &[DVec3; LANES] = pts, sheets: &[Sheet; LANES] = sheets) -> [([Moments; LANES], [Cover; LANES]); 2],
            S => raw_batch::<S, SHEET, DUAL>(pat, cols, z, pts, sheets))
    }

    /// Discrete moments, with the same columns and chords as [`BallKernel::raw`], of the
    /// control solids C = {x : (x − p)ᵀS(x − p) + 2 n·(x − p) ≤ 0} inside B(r, p), one
    /// [`Control`] per point (grid units).
    pub fn control(&self, pts: &[DVec3; LANES], ctl: &[Control; LANES]) -> [Moments; LANES] {
        // S_zz = 0 (a column meets C's surface once) is the limit of a tiny S_zz of either
        // sign; use the positive form.
        let ctl = ctl.map(|c| Control { s: [c.s[0], c.s[1], if c.s[2] == 0.0 { 1e-30 } else { c.s[2] }, c.s[3], c.s[4], c.s[5]], ..c });
        let outside = ctl.iter().any(|c| c.s[2] < 0.0);
        // AVX-512's registers: the per-lane coefficients stay in registers, 3% faster (`cargo bench
        // --bench columns`).
        dispatch!((pat: &DiscPattern = &self.pat, pts: &[DVec3; LANES] = pts, ctl: &[Control; LANES] = &ctl, outside: bool = outside)
            -> [Moments; LANES],
            S => if outside { control_batch::<S, true>(pat, pts, ctl) } else { control_batch::<S, false>(pat, pts, ctl) })
    }
}

/// A control solid C = {x : (x − p)ᵀS(x − p) + 2 n·(x − p) ≤ 0} (grid units): through p,
/// tangent there to the plane n·(x − p) = 0, with the curvatures of S across it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Control {
    /// Outward unit normal at p.
    pub n: DVec3,
    /// S: xx, yy, zz, xy, xz, yz.
    pub s: [f64; 6],
}

impl Control {
    /// The ball of radius 1/κ tangent at p (κ > 0, convex), its complement (κ < 0) or the
    /// half-space (κ = 0): S = κI.
    pub fn sphere(n: DVec3, kappa: f64) -> Control {
        Control { n, s: [kappa, kappa, kappa, 0.0, 0.0, 0.0] }
    }

    /// The quadric of [`quadric`](super::quadric) with curvatures k1 along d1 and k2 along d2
    /// (n, d1, d2 orthonormal): S = k1 d1d1ᵀ + k2 d2d2ᵀ + (k1 + k2)/2 nnᵀ.
    pub fn quadric(n: DVec3, d1: DVec3, d2: DVec3, k1: f64, k2: f64) -> Control {
        let h = (k1 + k2) / 2.0;
        let e = |a: usize, b: usize| k1 * d1[a] * d1[b] + k2 * d2[a] * d2[b] + h * n[a] * n[b];
        Control { n, s: [e(0, 0), e(1, 1), e(2, 2), e(0, 1), e(0, 2), e(1, 2)] }
    }
}

/// The raw pass: for each pattern column, the k-th interval of each lane's column clipped to
/// its chord. When every lane's column is one interval in [`ColumnSet::single`] (the common
/// case) the eight are gathered at once; otherwise they are read one by one, a missing interval
/// (or a column outside the rectangle) adding a zero-length segment, with the same values and so
/// the same results.
///
/// With `SHEET`, each lane integrates its ball's one-sided solid instead ([`sheet_interval`],
/// [`sheet_many`] for the columns read one by one) and counts its [`Cover`]; without, the
/// solid of the even-odd intervals (a column of one oriented crossing is then empty, as its
/// parity intervals are). The one-sided pass gathers every lane whose ball reaches one
/// interval of its column or none ([`ColumnSet::pairs`], then what
/// [`ColumnSet::near_intervals`] reads) and sheets the others, read one by one, together
/// (thin walls: the columns there have several intervals, of which a ball mostly reaches one;
/// on counter.ply 12% of the lanes' columns are read so, a third of them with five or more
/// intervals within the reach). With `DUAL` as well, the second result is
/// every lane read as thin ([`Sheet::thin`]) over the same columns in the same pass, where a
/// wall runs on from the batch before ([`BallKernel::corrected_sheets`]); else it is zero.
#[inline(always)]
fn raw_batch<S: F8, const SHEET: bool, const DUAL: bool>(
    pat: &DiscPattern,
    cols: &ColumnSet,
    z: Option<&ZColumns>,
    pts: &[DVec3; LANES],
    sheets: &[Sheet; LANES],
) -> [([Moments; LANES], [Cover; LANES]); 2] {
    let c = cell::<S>(pts);
    let single = cols.single();
    let rect = cols.rect;
    let nx = rect.nx() as i64;
    let pairs = cols.pairs();
    let inside = (0..LANES).all(|l| {
        c.cx[l] + pat.lo.0 >= rect.i0 && c.cx[l] + pat.hi.0 < rect.i1 && c.cy[l] + pat.lo.1 >= rect.j0 && c.cy[l] + pat.hi.1 < rect.j1
    });
    // Each lane's cell in `single` and in `pairs` (two entries a column), where every lane's
    // pattern lies inside the rectangle.
    let base = std::array::from_fn(|l| if inside { ((c.cy[l] - rect.j0) * nx + c.cx[l] - rect.i0) as usize } else { 0 });
    let (at1, at2): ([*const [f64; 2]; LANES], [*const [f64; 2]; LANES]) =
        (base.map(|b| single.as_ptr().wrapping_add(b)), base.map(|b| pairs.as_ptr().wrapping_add(2 * b)));
    let pz = pts.map(|p| p.z);
    let zs = S::heights(&pz);
    let sh = SheetLanes::<S>::new(sheets, pat.r);
    let reach = (pat.r + REACH) as f32;
    // Per reading: the counters, the sums, a run's sums.
    let (mut ext, mut other) = ([S::splat(0.0); 2], [S::splat(0.0); 2]);
    let mut sums = [Sums::<S::W>::new(), Sums::<S::W>::new()];
    let (far, nfar, big, nbig) = (S::splat(FAR), S::splat(-FAR), S::splat(BIG as f32), S::splat(-BIG as f32));
    let (zero, one, half, nan) = (S::splat(0.0), S::splat(1.0), S::splat(0.5), S::splat(f32::NAN));
    let (reach8, nreach) = (S::splat(reach), S::splat(-reach));
    // Each lane's intervals of a column read one by one ([`ColumnSet::near_intervals`]).
    let mut bufs: [Vec<[f64; 2]>; LANES] = Default::default();
    let near = |l: usize, (i, j): (i64, i64), buf: &mut Vec<[f64; 2]>| {
        cols.near_intervals(i, j, |z| (z - pz[l]) as f32, reach, !sheets[l].partial, buf)
    };
    // Their intervals across lanes, relative to p.
    let mut ivs: Vec<(S, S)> = Vec::new();
    for run in &pat.runs {
        let mut acc = [[S::splat(0.0); 6]; 2];
        let (dy, row) = run_row(&c, run);
        for o in &pat.offs[run.offs.clone()] {
            let ch = chord(&c, row, o);
            let col = |l: usize| (c.cx[l] + o.di as i64, c.cy[l] + run.dj as i64);
            // Lanes whose column is read one by one, per reading: every lane outside the
            // rectangle, else the lanes whose column the gathered values do not settle.
            let (mut need, mut gathered) = ([[true; LANES]; 2], [false; LANES]);
            if inside {
                // SAFETY: every lane's pattern lies inside the rectangle, so the column is in bounds.
                let k = run.dj as isize * nx as isize + o.di as isize;
                let (mut a, mut b) = unsafe { S::gather_ends(&at1, k, &zs) };
                if !SHEET {
                    if !a.any_nan() {
                        // A single oriented crossing has no even-odd interval.
                        clip_add(&mut acc[0], &ch, S::select_lt(a, nfar, big, a), S::select_ge(b, far, nbig, b));
                        continue;
                    }
                } else {
                    if a.any_nan() {
                        // Lanes of two intervals: the one the ball reaches, or none where it
                        // reaches neither ([`ColumnSet::pairs`]); NaN where it reaches both.
                        // SAFETY: as above, `pairs` holding two entries per column.
                        let (a0, b0) = unsafe { S::gather_ends(&at2, 2 * k, &zs) };
                        let (a1, b1) = unsafe { S::gather_ends(&at2, 2 * k + 1, &zs) };
                        let hits = |a: S, b: S| S::select_ge(b, nreach, S::select_ge(reach8, a, one, zero), zero);
                        let (h0, h1) = (hits(a0, b0), hits(a1, b1));
                        // NaN where the column has no pair (and so a0 is NaN).
                        let none = big.add(a0.sub(a0));
                        let pick = |x0: S, x1: S| {
                            S::select_ge(h0.mul(h1), half, nan, S::select_ge(h0, half, x0, S::select_ge(h1, half, x1, none)))
                        };
                        // `x >= x` fails on NaN alone.
                        (a, b) = (S::select_ge(a, a, a, pick(a0, a1)), S::select_ge(a, a, b, pick(b0, b1)));
                    }
                    if a.any_nan() {
                        // Lanes of more intervals: gathered all the same where the ball reaches
                        // one of them or none, as `near_intervals` reads them (kept in `bufs`
                        // for the lanes read one by one below), or as `near_one` does where it reads
                        // nothing of a partial one-sided column (no crossing within the reach:
                        // then at most one).
                        let (mut aa, mut bb) = (a.to_array(), b.to_array());
                        for l in 0..LANES {
                            if !aa[l].is_nan() {
                                continue;
                            }
                            let (i, j) = col(l);
                            near(l, col(l), &mut bufs[l]);
                            let one = if sheets[l].partial && bufs[l].is_empty() && cols.is_delta(i, j) {
                                cols.near_one(i, j, |z| (z - pz[l]) as f32, reach)
                            } else {
                                (bufs[l].len() <= 1).then(|| bufs[l].first().copied())
                            };
                            if let Some(v) = one {
                                let [x, y] = v.unwrap_or([BIG; 2]);
                                (aa[l], bb[l]) = ((x - pz[l]) as f32, (y - pz[l]) as f32);
                            }
                        }
                        (a, b) = (S::from_array(aa), S::from_array(bb));
                    }
                    // Lanes still NaN, and partial lanes with no crossing within the reach
                    // (`far`, never in the thin reading), are read one by one below, as an
                    // empty column here.
                    let unset = a.any_nan();
                    let set = S::select_ge(a, a, one, zero);
                    if unset {
                        (a, b) = (S::select_ge(a, a, a, big), S::select_ge(a, a, b, big));
                    }
                    let got = if !DUAL && sh.plain && !sh.any_partial && !o.inner {
                        // Nothing to count outside the inner disc: the column keeps its interval.
                        Sheeted { ab: [(a.min(b), a.max(b)); 2], ext: zero, other: zero, far: zero }
                    } else {
                        sheet_interval::<S, DUAL>(&sh, a, b, ch[0], dy, ch[2])
                    };
                    if !(unset || (sh.any_partial && got.far.to_array().iter().any(|&f| f > 0.5))) {
                        for k in 0..1 + DUAL as usize {
                            (ext[k], other[k]) = (ext[k].add(got.ext), other[k].add(got.other));
                            clip_add(&mut acc[k], &ch, got.ab[k].0, got.ab[k].1);
                        }
                        continue;
                    }
                    let keep = [set.mul(one.sub(got.far)), set];
                    for k in 0..1 + DUAL as usize {
                        ext[k] = S::select_ge(keep[k], half, ext[k].add(got.ext), ext[k]);
                        other[k] = S::select_ge(keep[k], half, other[k].add(got.other), other[k]);
                        let [a, b] = [got.ab[k].0, got.ab[k].1].map(|x| S::select_ge(keep[k], half, x, big));
                        clip_add(&mut acc[k], &ch, a, b);
                        let kept = keep[k].to_array();
                        need[k] = std::array::from_fn(|l| kept[l] < 0.5);
                    }
                    // Lanes gathered but `far` (one interval or none, no end within the reach).
                    let set = set.to_array();
                    gathered = std::array::from_fn(|l| set[l] > 0.5);
                    if !need[0].contains(&true) {
                        continue;
                    }
                }
            }
            if SHEET {
                let (dxs, dys, ws) = (ch[0].to_array(), dy.to_array(), ch[2].to_array());
                let (mut e, mut ot) = ([[0.0f32; LANES]; 2], [[0.0f32; LANES]; 2]);
                let (mut seg_a, mut seg_b) = ([[BIG as f32; LANES]; 2], [[BIG as f32; LANES]; 2]);
                // The lanes whose intervals are read, lane by lane, and then sheeted together.
                for l in (0..LANES).filter(|&l| need[0][l]) {
                    if gathered[l] {
                        // `far`: its one interval or none has no end within the reach, which is
                        // all [`sheet_many`] would find of it.
                        let (seg, [_, x]) = far_segment(col(l), pz[l], &sheets[l], dxs[l], dys[l], ws[l], reach, z);
                        (e[0][l], [seg_a[0][l], seg_b[0][l]]) = (x, seg);
                        continue;
                    }
                    debug_assert!(!DUAL || need[1][l], "a lane read one by one is read so in both readings");
                    // (Inside the rectangle, read already: the lanes its gathered values left.)
                    if !inside {
                        near(l, col(l), &mut bufs[l]);
                    }
                }
                let read: [bool; LANES] = std::array::from_fn(|l| need[0][l] && !gathered[l]);
                // Each read lane's intervals relative to p, padded with empty ones.
                let n = (0..LANES).filter(|&l| read[l]).map(|l| bufs[l].len()).max().unwrap_or(0);
                ivs.clear();
                for m in 0..n {
                    let (mut a, mut b) = ([BIG as f32; LANES], [BIG as f32; LANES]);
                    for l in (0..LANES).filter(|&l| read[l]) {
                        if let Some(&[x, y]) = bufs[l].get(m) {
                            (a[l], b[l]) = ((x - pz[l]) as f32, (y - pz[l]) as f32);
                        }
                    }
                    ivs.push((S::from_array(a), S::from_array(b)));
                }
                let mut whole = S::splat(0.0);
                if !DUAL && sh.plain && !sh.any_partial && !o.inner {
                    // As for the gathered lanes: the column keeps its intervals.
                    whole = S::from_array(read.map(|r| r as u8 as f32));
                } else if read.contains(&true) {
                    let got = sheet_many::<S, DUAL>(&sh, &ivs, ch[0], dy, ch[2]);
                    let (far_l, whole_l) = (got.far.to_array(), got.whole.to_array());
                    let (ext_l, other_l) = (got.ext.to_array(), got.other.to_array());
                    let segs = got.seg.map(|(a, b)| (a.to_array(), b.to_array()));
                    for l in (0..LANES).filter(|&l| read[l]) {
                        for k in 0..1 + DUAL as usize {
                            (e[k][l], ot[k][l]) = (ext_l[l], other_l[l]);
                            (seg_a[k][l], seg_b[k][l]) = (segs[k].0[l], segs[k].1[l]);
                        }
                        if far_l[l] > 0.5 {
                            let (seg, [_, x]) = far_segment(col(l), pz[l], &sheets[l], dxs[l], dys[l], ws[l], reach, z);
                            (e[0][l], [seg_a[0][l], seg_b[0][l]]) = (x, seg);
                        }
                        debug_assert!(whole_l[l] < 0.5 || far_l[l] < 0.5);
                    }
                    whole = S::from_array(std::array::from_fn(|l| if read[l] { whole_l[l] } else { 0.0 }));
                }
                for k in 0..1 + DUAL as usize {
                    ext[k] = ext[k].add(S::from_array(e[k]));
                    other[k] = other[k].add(S::from_array(ot[k]));
                    clip_add(&mut acc[k], &ch, S::from_array(seg_a[k]), S::from_array(seg_b[k]));
                }
                // Lanes whose one-sided solid is their intervals (never in the thin reading).
                if whole.to_array().iter().any(|&w| w > 0.5) {
                    for &(a, b) in ivs.iter() {
                        clip_add(&mut acc[0], &ch, S::select_ge(whole, half, a, big), S::select_ge(whole, half, b, big));
                    }
                }
                continue;
            }
            // Each lane's intervals (none outside the rectangle).
            let ivs: [&[[f64; 2]]; LANES] = std::array::from_fn(|l| cols.intervals(c.cx[l] + o.di as i64, c.cy[l] + run.dj as i64));
            for s in 0..ivs.iter().map(|v| v.len()).max().unwrap_or(0) {
                let (mut a, mut b) = ([0.0f32; LANES], [0.0f32; LANES]);
                for l in 0..LANES {
                    if let Some(&[x, y]) = ivs[l].get(s) {
                        (a[l], b[l]) = ((x - pz[l]) as f32, (y - pz[l]) as f32);
                    }
                }
                clip_add(&mut acc[0], &ch, S::from_array(a), S::from_array(b));
            }
        }
        for k in 0..1 + DUAL as usize {
            sums[k].add(&acc[k], run.dj, &c.fy64);
        }
    }
    std::array::from_fn(|k| {
        let (e, ot) = (ext[k].to_array(), other[k].to_array());
        (sums[k].moments(), std::array::from_fn(|l| Cover { extrapolated: e[l], other: ot[l] }))
    })
}

/// The one-sided solid of a column read one by one, lane by lane: `iv`, the intervals each
/// ball reads of it ([`ColumnSet::near_intervals`], relative to p in `f32`, padded with empty
/// [`BIG`] ones), and of these the top nearest the tangent plane within the window and the
/// reach as the sheet (in each lane's frame flipped so that the solid lies below). As
/// [`sheet_interval`] does for one interval: with the sheet found, a thin ball takes everything
/// below it (another sheet counted where the sheet's own interval ends inside the chord with
/// nothing solid just below it: a wall's other face, not the folds of a noisy surface, which
/// have more solid just below), any other ball its intervals (`whole`); without it, the tangent
/// plane stands in where the sheet is missing (an open ball; near a rim, where the plane
/// crosses the chord but no end does, or no end lies within the reach) and in a thin ball, and
/// a partial column with no end within the reach is `far` ([`far_segment`]); else the
/// intervals. (In `f32`, with the operations of [`sheet_interval`], so that a column gives the
/// same solid on either path: which path it takes depends on its neighbours, and so on the
/// tiling.)
#[inline(always)]
fn sheet_many<S: F8, const DUAL: bool>(sh: &SheetLanes<S>, iv: &[(S, S)], dx: S, dy: S, w: S) -> Many<S> {
    let (zero, one, half) = (S::splat(0.0), S::splat(1.0), S::splat(0.5));
    let (nw, nbig, inf, ninf) = (zero.sub(w), S::splat(-BIG as f32), S::splat(f32::INFINITY), S::splat(f32::NEG_INFINITY));
    let z0 = sh.plane(dx, dy);
    // The sheet's distance from the plane (∞ while none), top and bottom, and the top of the
    // interval just below it in the flipped frame (−∞ for none): the one before where the
    // solid lies below unflipped, the one after otherwise (padding flips below everything).
    let (mut best, mut top, mut bottom, mut under) = (inf, zero, zero, ninf);
    let (mut end_in, mut near, mut prev) = (zero, zero, ninf);
    for k in 0..iv.len() {
        let (lo, hi) = flipped(iv[k], sh.sgn);
        let next = if k + 1 < iv.len() { flipped(iv[k + 1], sh.sgn).1 } else { ninf };
        end_in = end_in.max(within(lo, w)).max(within(hi, w));
        near = near.max(within(lo, sh.reach)).max(within(hi, sh.reach));
        let d = abs(hi.sub(z0));
        let cand = S::select_ge(sh.reach, abs(hi), S::select_ge(sh.win, d, S::select_lt(d, best, one, zero), zero), zero);
        best = S::select_ge(cand, half, d, best);
        top = S::select_ge(cand, half, hi, top);
        bottom = S::select_ge(cand, half, lo, bottom);
        under = S::select_ge(cand, half, S::select_ge(sh.sgn, zero, prev, next), under);
        prev = hi;
    }
    let found = S::select_lt(best, inf, one, zero);
    // (An end at ±BIG is never inside the chord.)
    let wall = S::select_lt(nw, bottom, S::select_lt(nw, under, zero, one), zero);
    let other = found.mul(wall).mul(S::select_lt(sh.inner, w, one, zero));
    let crosses = S::select_lt(abs(z0), w, one, zero);
    let missing = one.sub(found).mul(sh.open.max(sh.rim.mul(crosses.mul(one.sub(end_in)).max(one.sub(near)))));
    let plane = missing.max(one.sub(found).mul(sh.thin));
    let far = one.sub(found).mul(one.sub(plane)).mul(sh.partial).mul(one.sub(near));
    let whole = one.sub(found.mul(sh.thin)).mul(one.sub(plane)).mul(one.sub(far));
    let (big, sheet) = (S::splat(BIG as f32), S::select_ge(found, half, top, z0));
    // Everything below the sheet, unflipped.
    let (a, b) = flipped((nbig, sheet), sh.sgn);
    let thin = if DUAL { (a, b) } else { (big, big) };
    let (a, b) = (S::select_ge(whole, half, big, a), S::select_ge(whole, half, big, b));
    Many { seg: [(a, b), thin], whole, ext: missing.mul(crosses), other, far }
}

/// What [`sheet_many`] gives a column, lane by lane.
struct Many<S> {
    /// The one-sided segment ([`BIG`, `BIG`] where `whole`), and (with `DUAL`) the thin reading's.
    seg: [(S, S); 2],
    /// 1 where the one-sided solid is the column's intervals.
    whole: S,
    /// 1 where the plane stood in for the sheet across the chord (either reading).
    ext: S,
    /// 1 where another sheet crossed the chord in the inner disc (either reading).
    other: S,
    /// 1 for a partial lane with no crossing within the reach, where the plane does not stand
    /// in (never in the thin reading).
    far: S,
}

/// [`sheet_many`] of a partial column with no crossing within the reach of p (`far`), where
/// the tangent plane does not stand in: the chord lies wholly on one side, which the complete
/// z-columns through it tell where one is trusted there; else the tangent plane tells it
/// (counted where it crosses the chord).
#[allow(clippy::too_many_arguments)]
fn far_segment(col: (i64, i64), pz: f64, sh: &Sheet, dx: f32, dy: f32, w: f32, reach: f32, z: Option<&ZColumns>) -> ([f32; 2], [f32; 2]) {
    let sgn: f32 = if sh.below { 1.0 } else { -1.0 };
    let z0 = (sh.gx as f32 * dx + sh.gy as f32 * dy) * sgn;
    let back = |lo: f32, hi: f32| {
        let (a, b) = (sgn * lo, sgn * hi);
        [a.min(b), a.max(b)]
    };
    match z.and_then(|z| z.chord_state(col, pz, w as f64, reach as f64)) {
        Some(true) => (back(-BIG as f32, BIG as f32), [0.0; 2]),
        Some(false) => ([0.0; 2], [0.0; 2]),
        None => (back(-BIG as f32, z0), [0.0, (z0.abs() < w) as u8 as f32]),
    }
}

/// Whether the point `x` (permuted grid frame) lies inside the one-sided solid that a ball at
/// `p` with sheet `sh` reads on the nearest column, as the raw pass reads a column: a one-sided
/// column from its crossings within `reach` of p ([`ColumnSet::near_intervals`], `buf` its
/// scratch), and where a partial one has none there, the z-columns' state at x, else the
/// tangent plane's side (`far_segment` for a whole chord). x must lie within r of p.
pub fn point_inside(cols: &ColumnSet, z: Option<&ZColumns>, sh: &Sheet, p: DVec3, x: DVec3, reach: f32, buf: &mut Vec<[f64; 2]>) -> bool {
    let (i, j) = (x.x.round() as i64, x.y.round() as i64);
    if !cols.is_delta(i, j) {
        // Its intervals near p are those `near_intervals` gives.
        return cols.inside(i, j, x.z);
    }
    cols.near_intervals(i, j, |h| (h - p.z) as f32, reach, !sh.partial, buf);
    if !buf.is_empty() || !sh.partial {
        return buf.iter().any(|&[a, b]| x.z > a && x.z < b);
    }
    z.and_then(|z| z.state((i, j), x.z.round() as i64, reach as f64)).unwrap_or_else(|| {
        let plane = sh.gx * (i as f64 - p.x) + sh.gy * (j as f64 - p.y);
        (x.z - p.z < plane) == sh.below
    })
}

/// The control pass: along each column, C is where q(z) = S_zz z² + 2b z + c ≤ 0 (b and c from
/// the column's dx, dy): between the roots clipped to the chord [−w, w] (S_zz > 0), or the rest
/// of the chord (S_zz < 0; only looked at when `OUTSIDE`, some lane has S_zz < 0).
#[inline(always)]
fn control_batch<S: F8, const OUTSIDE: bool>(pat: &DiscPattern, pts: &[DVec3; LANES], ctl: &[Control; LANES]) -> [Moments; LANES] {
    let c = cell::<S>(pts);
    let lanes = |f: fn(&Control) -> f64| S::from_array(ctl.map(|k| f(&k) as f32));
    let (szz, inv) = (lanes(|k| k.s[2]), lanes(|k| 1.0 / k.s[2]));
    let (sxx, syy, two_sxy, sxz, syz) =
        (lanes(|k| k.s[0]), lanes(|k| k.s[1]), lanes(|k| 2.0 * k.s[3]), lanes(|k| k.s[4]), lanes(|k| k.s[5]));
    let (two_nx, two_ny, nz) = (lanes(|k| 2.0 * k.n.x), lanes(|k| 2.0 * k.n.y), lanes(|k| k.n.z));
    let zero = S::splat(0.0);
    let nszz = zero.sub(szz);
    let mut sums = Sums::<S::W>::new();
    for run in &pat.runs {
        let mut acc = [zero; 6];
        let (dy, row) = run_row(&c, run);
        // c = S_xx dx² + (2S_xy dy + 2n_x) dx + (S_yy dy² + 2n_y dy), b = n_z + S_xz dx + S_yz dy:
        // the row's parts.
        let c_row = syy.mul(dy.mul(dy)).add(two_ny.mul(dy));
        let lin_row = two_nx.add(two_sxy.mul(dy));
        let b_row = nz.add(syz.mul(dy));
        for o in &pat.offs[run.offs.clone()] {
            let ch = chord(&c, row, o);
            let [dx, dx2, w] = ch;
            let neg_w = zero.sub(w);
            let cc = sxx.mul_add(dx2, lin_row.mul_add(dx, c_row));
            let b = sxz.mul_add(dx, b_row);
            let disc = nszz.mul_add(cc, b.mul(b));
            let sd = disc.max(zero).sqrt();
            // Roots without cancellation: t = −(b + sign(b)√D), z = t/S_zz and c/t.
            let t = zero.sub(b.add(sd.with_sign_of(b)));
            let (z1, z2) = (t.mul(inv), cc.div(t));
            let lo = z1.min(z2).max(neg_w);
            let hi = S::select_ge(disc, zero, z1.max(z2).min(w).max(lo), lo);
            let seg = segment(lo, hi);
            let seg = if OUTSIDE {
                // The rest of the chord: [−w, w] minus the segment, [−w, w] being (2w, 0, 2w³).
                let w2 = w.add(w);
                let pick = |f: S, s: S| S::select_lt(szz, zero, f.sub(s), s);
                (pick(w2, seg.0), pick(zero, seg.1), pick(w2.mul(w).mul(w), seg.2))
            } else {
                seg
            };
            add_segment(&mut acc, &ch, seg);
        }
        sums.add(&acc, run.dj, &c.fy64);
    }
    sums.moments()
}

/// Raw discrete moments of B(r, p) ∩ D at one point (grid units, centred on p); see
/// [`BallKernel::raw`] (which evaluates eight at a time: prefer it in loops).
pub fn ball_moments(cols: &ColumnSet, p: DVec3, r: f64) -> Moments {
    BallKernel::new(r).raw(cols, &[p; LANES])[0]
}

/// The control solid's discrete moments at one point; see [`BallKernel::control`].
pub fn control_moments(p: DVec3, r: f64, ctl: Control) -> Moments {
    BallKernel::new(r).control(&[p; LANES], &[ctl; LANES])[0]
}

/// Bias-corrected moments at one point; see [`BallKernel::corrected`].
pub fn corrected_ball_moments(cols: &ColumnSet, p: DVec3, r: f64) -> Moments {
    BallKernel::new(r).corrected(cols, &[p])[0]
}

/// Exact moments of B(r, p) ∩ C (the control solid of [`control_moments`]), centred on p.
///
/// In the frame with z along n, C is the ball of radius 1/κ centred at −n/κ (κ > 0). The two
/// spheres meet at z₀ = −κr²/2; below it the cross-section is the ball's disc, a² = r² − z²,
/// above it C's, a² = −z² − 2z/κ. Then V = ∫πa², ∫z = ∫πa²z, ∫z² = ∫πa²z², ∫x² = ∫πa⁴/4,
/// integrated in closed form piece by piece. For κ < 0, C is the complement of the mirrored
/// κ > 0 solid: full ball minus mirrored lens. κ = 0 gives the half ball
/// ([`half_ball_exact`]). Each term is O(1) as κ → 0 (no cancellation: u·z₀² = κr⁴/4).
pub fn control_exact(r: f64, n: DVec3, kappa: f64) -> Moments {
    let k = kappa.abs();
    let (v, mz, mzz, mxx) = if k == 0.0 {
        let h = half_ball_exact(r, DVec3::Z);
        (h.v, h.m1[2], h.m2[2], h.m2[0])
    } else {
        let pi = std::f64::consts::PI;
        let (r2, u, z) = (r * r, 1.0 / k, -k * r * r / 2.0);
        let (r3, r4, r5) = (r2 * r, r2 * r2, r2 * r2 * r);
        let (z2, z3, z4, z5) = (z * z, z * z * z, z * z * z * z, z * z * z * z * z);
        // Piece 1, a² = r² − z² on [−r, z₀]; piece 2, a² = −2uz − z² on [z₀, 0].
        let v = r2 * (z + r) - (z3 + r3) / 3.0 + u * z2 + z3 / 3.0;
        let mz = r2 * (z2 - r2) / 2.0 - (z4 - r4) / 4.0 + 2.0 * u * z3 / 3.0 + z4 / 4.0;
        let mzz = r2 * (z3 + r3) / 3.0 - (z5 + r5) / 5.0 + u * z4 / 2.0 + z5 / 5.0;
        let mxx = r4 * (z + r) - 2.0 * r2 * (z3 + r3) / 3.0 + (z5 + r5) / 5.0 - 4.0 * u * u * z3 / 3.0 - u * z4 - z5 / 5.0;
        let (v, mz, mzz, mxx) = (pi * v, pi * mz, pi * mzz, pi / 4.0 * mxx);
        if kappa > 0.0 {
            (v, mz, mzz, mxx)
        } else {
            let full_v = 4.0 / 3.0 * pi * r3;
            let full_2 = 4.0 / 15.0 * pi * r5;
            (full_v - v, mz, full_2 - mzz, full_2 - mxx)
        }
    };
    // Back to the grid frame: ∫x = Mz n, ∫xxᵀ = Mxx (I − nnᵀ) + Mzz nnᵀ.
    let t = |a: usize, b: usize| (mzz - mxx) * n[a] * n[b] + if a == b { mxx } else { 0.0 };
    Moments { v, m1: (n * mz).to_array(), m2: [t(0, 0), t(1, 1), t(2, 2), t(0, 1), t(0, 2), t(1, 2)] }
}

/// The control solid for the raw moments `m` of a ball of radius `r` and its exact moments: C
/// tangent at p with the raw normal ([`normal_from`]), the raw volume's mean curvature H_ball
/// (eq. 28) and the raw tangential anisotropy (eqs. 11–12: (k1 − k2)/2 = 12(λ2 − λ1)/(πr⁶), λ
/// the eigenvalues of the second moments across n, k1 along λ1's eigenvector), each curvature
/// clamped to |k| ≤ 1/r. `None` when there is no normal.
fn control_of(m: &Moments, r: f64) -> Option<(Control, Moments)> {
    let n = normal_from(m)?;
    let h = h_ball(m.v, r);
    let e1 = n.any_orthonormal_vector();
    let e2 = n.cross(e1);
    let j = m.second();
    let (a, b, c) = (e1.dot(j * e1), e1.dot(j * e2), e2.dot(j * e2));
    // The 2×2 eigen-decomposition: λ2 − λ1 = 2·half; λ2's eigenvector (λ2 − c, b) or
    // (b, λ2 − a), whichever is the longer (any direction where λ1 = λ2).
    let half = ((a - c) * (a - c) / 4.0 + b * b).sqrt();
    let l2 = (a + c) / 2.0 + half;
    let (x, y) = if a >= c { (l2 - c, b) } else { (b, l2 - a) };
    let len = (x * x + y * y).sqrt();
    let d2 = if len > 0.0 { (e1 * x + e2 * y) / len } else { e1 };
    let d1 = n.cross(d2);
    let g = 24.0 * half / (std::f64::consts::PI * r.powi(6));
    let (k1, k2) = ((h + g).clamp(-1.0 / r, 1.0 / r), (h - g).clamp(-1.0 / r, 1.0 / r));
    Some((Control::quadric(n, d1, d2, k1, k2), super::quadric::exact(r, n, d1, d2, k1, k2)))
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::brick::ColumnRect;
    use crate::mesh::shapes::{Shape, SplitMix, torus};

    /// A torus lying in the xz plane (so z-columns through it have one, two or no intervals), in
    /// grid units with r = 12 voxels, its columns, and points on it and off it.
    fn setup() -> (ColumnSet, Vec<DVec3>) {
        let mesh = torus(1.0, 0.4, 96, 48);
        let grid: Vec<DVec3> = mesh.positions.iter().map(|p| (DVec3::new(p.x, p.z, p.y) + DVec3::splat(1.6)) / 0.025).collect();
        let tris: Vec<u32> = (0..mesh.triangles.len() as u32).collect();
        let cols = ColumnSet::build(&grid, &mesh.triangles, &tris, ColumnRect { i0: 0, j0: 0, i1: 128, j1: 128 }, 1);
        let mut rng = SplitMix(4);
        let pts = (0..400)
            .map(|k| {
                if k % 4 == 0 {
                    DVec3::new(20.0 + 88.0 * rng.uniform(), 20.0 + 88.0 * rng.uniform(), 128.0 * rng.uniform())
                } else {
                    grid[(rng.uniform() * grid.len() as f64) as usize]
                }
            })
            .collect();
        (cols, pts)
    }

    /// AVX2 and portable passes give the same bits (and the passes compiled for AVX-512's
    /// registers), on one-, two- and no-interval columns, near the rectangle's edge, and for
    /// spheres and quadrics of either sign as controls.
    #[test]
    #[cfg(target_arch = "x86_64")]
    fn kernels_agree_bit_for_bit() {
        if !super::super::lanes::avx2_tested() {
            return;
        }
        #[target_feature(enable = "avx2,fma")]
        fn avx2(pat: &DiscPattern, cols: &ColumnSet, pts: &[DVec3; LANES], ctl: &[Control; LANES]) -> [[Moments; LANES]; 3] {
            [
                raw_batch::<A8, false, false>(pat, cols, None, pts, &NO_SHEETS)[0].0,
                control_batch::<A8, false>(pat, pts, ctl),
                control_batch::<A8, true>(pat, pts, ctl),
            ]
        }
        let (cols, pts) = setup();
        let mut rng = SplitMix(7);
        for (k, b) in pts.chunks_exact(LANES).enumerate() {
            let mut b: [DVec3; LANES] = b.try_into().unwrap();
            if k % 5 == 0 {
                b[3].x = 125.0 + rng.uniform() * 10.0; // the pattern crosses the rectangle's edge
            }
            let pat = DiscPattern::new(4.0 + 14.0 * rng.uniform());
            let ctl = std::array::from_fn(|l| {
                let n = DVec3::new(rng.normal(), rng.normal(), 2.0 + rng.uniform()).normalize();
                // Some facing down the column.
                let n = if l % 4 == 3 { -n } else { n };
                let (k1, k2) = (rng.normal() * 0.05, rng.normal() * 0.05);
                if l % 2 == 0 {
                    Control::sphere(n, k1)
                } else {
                    Control::quadric(n, n.any_orthonormal_vector(), n.cross(n.any_orthonormal_vector()), k1, k2)
                }
            });
            let portable = [
                raw_batch::<P8, false, false>(&pat, &cols, None, &b, &NO_SHEETS)[0].0,
                control_batch::<P8, false>(&pat, &b, &ctl),
                control_batch::<P8, true>(&pat, &b, &ctl),
            ];
            // SAFETY: AVX2 was detected above.
            let fast = unsafe { avx2(&pat, &cols, &b, &ctl) };
            assert_eq!(format!("{portable:?}"), format!("{fast:?}"));
            if super::super::lanes::avx512_here() {
                #[target_feature(enable = "avx2,fma,avx512f,avx512vl")]
                fn avx512(pat: &DiscPattern, cols: &ColumnSet, pts: &[DVec3; LANES], ctl: &[Control; LANES]) -> [[Moments; LANES]; 3] {
                    [
                        raw_batch::<A8, false, false>(pat, cols, None, pts, &NO_SHEETS)[0].0,
                        control_batch::<A8, false>(pat, pts, ctl),
                        control_batch::<A8, true>(pat, pts, ctl),
                    ]
                }
                // SAFETY: AVX-512 was detected.
                let wide = unsafe { avx512(&pat, &cols, &b, &ctl) };
                assert_eq!(format!("{portable:?}"), format!("{wide:?}"), "the passes compiled with AVX-512 registers");
            } else if k == 0 {
                eprintln!("SKIPPED: no AVX-512 here, the passes compiled for its registers are not compared");
            }
        }
    }

    /// A closed spherical shell 2.4 voxels thick (radii 1 and 0.94, h = 0.025) in grid units,
    /// its columns as a closed and as an open surface reads them, and balls of radius 12 on
    /// both walls with their tangent planes as sheets, some of them open, near a rim or partial.
    fn shell() -> ([ColumnSet; 2], Vec<DVec3>, Vec<Sheet>) {
        let (outer, inner) = (Shape::Sphere { radius: 1.0 }.mesh(0.05), Shape::Sphere { radius: 0.94 }.mesh(0.05));
        let n = outer.positions.len() as u32;
        let world: Vec<DVec3> = outer.positions.iter().chain(&inner.positions).copied().collect();
        let mut tris = outer.triangles.clone();
        tris.extend(inner.triangles.iter().map(|t| [t[0] + n, t[2] + n, t[1] + n]));
        let grid: Vec<DVec3> = world.iter().map(|&p| (p + DVec3::splat(1.6)) / 0.025).collect();
        let all: Vec<u32> = (0..tris.len() as u32).collect();
        let cols = ColumnSet::build(&grid, &tris, &all, ColumnRect { i0: 0, j0: 0, i1: 128, j1: 128 }, 1);
        let mut rng = SplitMix(9);
        let (mut pts, mut sheets) = (Vec::new(), Vec::new());
        for (v, p) in world.iter().enumerate().filter(|(_, p)| p.z > 0.75) {
            // The solid's outward normal: out of the outer sphere, into the inner one.
            let nrm = if v < n as usize { p.normalize() } else { -p.normalize() };
            let mut flag = |share: f64| rng.uniform() < share;
            let (open, rim, partial) = (flag(0.1), flag(0.2), flag(0.2));
            pts.push(grid[v]);
            sheets.push(Sheet {
                gx: -nrm.x / nrm.z,
                gy: -nrm.y / nrm.z,
                window: window(12.0),
                below: nrm.z > 0.0,
                open,
                rim,
                partial,
                thin: false,
            });
        }
        ([cols.clone(), cols.one_sided()], pts, sheets)
    }

    /// The thin reading taken in the same pass as the other (`DUAL`) is the thin pass's, bit
    /// for bit, and leaves the other reading as it is; portable, AVX2 and AVX-512 alike.
    #[test]
    fn thin_reading_in_the_same_pass_is_the_thin_pass() {
        let (cols, pts, sheets) = shell();
        #[allow(clippy::type_complexity)]
        fn passes<S: F8>(pat: &DiscPattern, cols: &ColumnSet, pts: &[DVec3; LANES], sh: &[Sheet; LANES]) -> String {
            let thin = sh.map(|s| Sheet { thin: true, ..s });
            let dual = raw_batch::<S, true, true>(pat, cols, None, pts, sh);
            let (one, as_thin) =
                (raw_batch::<S, true, false>(pat, cols, None, pts, sh)[0], raw_batch::<S, true, false>(pat, cols, None, pts, &thin)[0]);
            assert_eq!(format!("{:?}", dual[0]), format!("{one:?}"));
            assert_eq!(format!("{:?}", dual[1]), format!("{as_thin:?}"));
            format!("{dual:?}")
        }
        let pat = DiscPattern::new(12.0);
        let mut thin = 0;
        for cols in &cols {
            for (b, sh) in pts.chunks_exact(LANES).zip(sheets.chunks_exact(LANES)) {
                let (b, sh): (&[DVec3; LANES], &[Sheet; LANES]) = (b.try_into().unwrap(), sh.try_into().unwrap());
                let portable = passes::<P8>(&pat, cols, b, sh);
                #[cfg(target_arch = "x86_64")]
                if super::super::lanes::avx2_tested() {
                    #[target_feature(enable = "avx2,fma")]
                    fn avx2(pat: &DiscPattern, cols: &ColumnSet, b: &[DVec3; LANES], sh: &[Sheet; LANES]) -> String {
                        passes::<A8>(pat, cols, b, sh)
                    }
                    // SAFETY: AVX2 was detected.
                    assert_eq!(portable, unsafe { avx2(&pat, cols, b, sh) });
                    if super::super::lanes::avx512_here() {
                        #[target_feature(enable = "avx2,fma,avx512f,avx512vl")]
                        fn avx512(pat: &DiscPattern, cols: &ColumnSet, b: &[DVec3; LANES], sh: &[Sheet; LANES]) -> String {
                            passes::<A8>(pat, cols, b, sh)
                        }
                        // SAFETY: AVX-512 was detected.
                        assert_eq!(portable, unsafe { avx512(&pat, cols, b, sh) }, "with AVX-512 registers");
                    }
                }
                let [(m, c), _] = raw_batch::<P8, true, false>(&pat, cols, None, b, sh);
                thin += (0..LANES).filter(|&l| c[l].thin(12.0, m[l].v)).count();
            }
        }
        // The walls are read as thin (the case the one-pass reading is for).
        assert!(thin > pts.len(), "{thin} thin balls of {}", 2 * pts.len());
    }

    /// A ball's value does not depend on the other balls of its batch.
    #[test]
    fn lanes_are_independent() {
        let (cols, pts) = setup();
        let k = BallKernel::new(9.5);
        let together = k.corrected(&cols, &pts[..37]);
        let mut shuffled: Vec<DVec3> = pts[..37].to_vec();
        shuffled.reverse();
        let apart = k.corrected(&cols, &shuffled);
        for (i, m) in together.iter().enumerate() {
            assert_eq!(format!("{m:?}"), format!("{:?}", apart[36 - i]));
            assert_eq!(format!("{m:?}"), format!("{:?}", k.corrected(&cols, &pts[i..=i])[0]));
        }
    }

    /// The `f32` passes against the same sums in `f64`, column by column (the precision claim
    /// of [`DiscPattern`]), relative to the ball's scale r³, r⁴, r⁵.
    #[test]
    fn f32_sums_match_f64() {
        let (cols, pts) = setup();
        let mut worst = [0.0f64; 2];
        for &r in &[8.0, 24.0] {
            let k = BallKernel::new(r);
            for b in pts.chunks_exact(LANES).take(12) {
                let b: [DVec3; LANES] = b.try_into().unwrap();
                let (n, kap) = (DVec3::new(0.3, -0.2, 0.9).normalize(), 0.02);
                let (raw, ctl) = (k.raw(&cols, &b), k.control(&b, &[Control::sphere(n, kap); LANES]));
                for (l, p) in b.iter().enumerate() {
                    let (mut want_raw, mut want_ctl) = (Moments::default(), Moments::default());
                    for j in (p.y - r).floor() as i64..=(p.y + r).ceil() as i64 {
                        for i in (p.x - r).floor() as i64..=(p.x + r).ceil() as i64 {
                            let (dx, dy) = (i as f64 - p.x, j as f64 - p.y);
                            let w2 = r * r - dx * dx - dy * dy;
                            if w2 <= 0.0 {
                                continue;
                            }
                            let w = w2.sqrt();
                            let add = |m: &mut Moments, lo: f64, hi: f64| {
                                let (lo, hi) = (lo.max(-w), hi.min(w));
                                if hi > lo {
                                    let seg = Moments { v: hi - lo, m1: [0.0; 3], m2: [0.0; 6] };
                                    let (z1, z2) = ((hi * hi - lo * lo) / 2.0, (hi.powi(3) - lo.powi(3)) / 3.0);
                                    let t = Moments {
                                        v: seg.v,
                                        m1: [dx * seg.v, dy * seg.v, z1],
                                        m2: [dx * dx * seg.v, dy * dy * seg.v, z2, dx * dy * seg.v, dx * z1, dy * z1],
                                    };
                                    *m = m.add_scaled(&t, 1.0);
                                }
                            };
                            for &[a, bb] in cols.intervals(i, j) {
                                add(&mut want_raw, a - p.z, bb - p.z);
                            }
                            // C: κz² + 2n_z z + c ≤ 0 between the roots.
                            let c = kap * (dx * dx + dy * dy) + 2.0 * (n.x * dx + n.y * dy);
                            let disc = n.z * n.z - kap * c;
                            if disc >= 0.0 {
                                let (z1, z2) = ((-n.z - disc.sqrt()) / kap, (-n.z + disc.sqrt()) / kap);
                                add(&mut want_ctl, z1.min(z2), z1.max(z2));
                            }
                        }
                    }
                    worst[0] = worst[0].max(raw[l].rel_diff(&want_raw, r));
                    worst[1] = worst[1].max(ctl[l].rel_diff(&want_ctl, r));
                }
            }
        }
        println!("f32 against f64, relative to the ball's scale: raw {:.1e}, control {:.1e}", worst[0], worst[1]);
        assert!(worst[0] < 1e-6 && worst[1] < 1e-6, "{worst:?}");
    }
}
