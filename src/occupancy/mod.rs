//! Occupancy of the solid D as exact per-column z-intervals.
//!
//! For every grid column (i, j) of a tile's extended rectangle, the triangles whose xy
//! projection contains the column point give sorted z-crossings. The crossings along the whole
//! column give the inside intervals by the even-odd rule: a tile never guesses the state at its
//! bottom, because tiles span the full z range. Even-odd rather than the winding number makes
//! the solid independent of face orientation: `horse.ply` of the shared meshes is closed with
//! every face inward, and scans often mix orientations; for a consistently oriented closed mesh
//! both rules agree. (Each crossing still records its orientation, entering or leaving.)
//!
//! Robustness: the point-in-triangle test uses Shewchuk's exact `orient2d` (crate `robust`) and
//! symbolic perturbation of the column point by (ε, ε²). A column through a shared edge or
//! vertex is thus counted by exactly one of the triangles around it, never missed, never twice;
//! vertical triangles (zero projected area) are never hit. Only the columns within rounding of
//! a triangle's boundary need the test ([`for_each_crossing`]).
//!
//! Open meshes: when a column has an odd number of crossings (it passes through a hole), a point
//! counts as inside only if both the crossings below and those above it are odd in number; such
//! columns are counted in [`ColumnSet::unbalanced`] so that callers can warn.
//!
//! Overlapping pieces: the crossings' orientations give the winding number along a column;
//! where it reaches 2 and comes back to 0 the column passes through two consistently oriented
//! pieces that overlap (or one nested in another), which even-odd counts as outside there.
//! Each column's defects are kept as flags ([`ColumnSet::defects_in`]), so that a tile can
//! count those of its own core, the same whatever the tiling.

pub mod axes;
pub mod orientation;

use glam::DVec3;
use robust::{Coord, orient2d};

use crate::brick::{ColumnRect, ceil_i, floor_i};

/// How a whole mesh's solid is read, decided once for it so that no tile decides alone.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Solid {
    /// Closed, read by even-odd parity, or read one-sided
    /// ([`crate::mesh::topology::Topology::closed`]).
    pub closed: bool,
    /// The faces' orientation: +1 outward, −1 inward ([`orientation::Oriented`]).
    pub orient: i8,
    /// The scanner's viewpoint (world units) of a surface that is not closed: each face is
    /// turned to face it ([`Solid::facing`]), as a scanner sees the outside of what it scans.
    pub viewpoint: Option<DVec3>,
}

impl Solid {
    /// The reading of a mesh from its topology, its faces' orientation vote and its scanner's
    /// viewpoint (a range map's `camera` element), which decides each face's side instead of the
    /// vote on a surface that is not closed (a closed one keeps its faces).
    pub fn new(closed: bool, orient: i8, viewpoint: Option<DVec3>) -> Solid {
        match viewpoint {
            Some(v) if !closed => Solid { closed, orient: 1, viewpoint: Some(v) },
            _ => Solid { closed, orient, viewpoint: None },
        }
    }

    /// Triangle `t` (corners in `grid`, the viewpoint there `eye`) turned to face the viewpoint
    /// where it faces away; kept where the viewpoint lies in its plane.
    pub fn facing(t: [u32; 3], grid: &[DVec3], eye: DVec3) -> [u32; 3] {
        let [a, b, c] = t.map(|v| grid[v as usize]);
        if (b - a).cross(c - a).dot(eye - a) < 0.0 { [t[0], t[2], t[1]] } else { t }
    }
}

/// Where a column along x or y starts, read from the z-columns there ([`ColumnSet::build_clipped`]).
#[derive(Clone, Copy, Debug)]
pub struct Start {
    /// The start coordinate along the column.
    pub at: f64,
    /// The even-odd state there.
    pub inside: bool,
    /// The winding number there ([`ColumnSet::winding_above`]).
    pub winding: i32,
    /// Whether the state came from a z-column of even parity.
    pub trusted: bool,
}

/// Inside intervals of D for a rectangle of columns, in grid units.
#[derive(Clone, Debug)]
pub struct ColumnSet {
    /// The columns it covers.
    pub rect: ColumnRect,
    start: Vec<u32>,
    iv: Vec<[f64; 2]>,
    /// Row-major dense copy of each column as one interval where it can be ([`ColumnSet::single`]).
    single: Vec<[f64; 2]>,
    /// Row-major dense copy of each column as two intervals where it can be ([`ColumnSet::pairs`]).
    pairs: Vec<[f64; 2]>,
    /// Per column: [`ODD`], [`OVERLAP`] and [`DELTA`] flags.
    flags: Vec<u8>,
    /// Every column's crossings, sorted by z: CSR offsets, heights and orientations (+1 entering
    /// going up, −1 leaving).
    xstart: Vec<u32>,
    xz: Vec<f64>,
    xd: Vec<i8>,
    /// +1 when the crossings' orientations agree with parity (faces point out), −1 when they
    /// are reversed (faces point in).
    orient: i8,
    /// Columns along x or y: each column's start and the winding number there (from the
    /// z-columns); crossings at or below the start are not counted. Empty for z-columns, which
    /// start at −∞ with winding 0.
    wstart: Vec<(f64, i32)>,
    /// Columns whose crossings did not balance (open surface there).
    pub unbalanced: usize,
}

/// Column flag: the column's parity is not to be trusted (an odd number of crossings, or a
/// side column whose start state came from such a column): the one-sided solid reads the roles
/// of its crossings from their orientation instead ([`ColumnSet::roles`]).
pub const DELTA: u8 = 4;

/// The stand-in for infinity in [`ColumnSet::single`]: kernels square interval ends (after
/// clipping them to the chord), so they stay finite in `f32`.
pub const BIG: f64 = 1e30;

/// The inside intervals of a column read from its crossings' orientations alone (sorted by z,
/// `top` meaning the solid lies below), each stretch between two crossings decided by those two
/// only: inside when the crossing below it is a bottom or the one above it a top (below the
/// first crossing, from −[`BIG`], when it is a top; above the last, to [`BIG`], when it is a
/// bottom). On a closed, consistently oriented surface these are the even-odd intervals. Where
/// two neighbours disagree (a wall missing between them, as where a column passes through a
/// hole, or overlapping pieces) the stretch is inside, as each crossing keeps the side it faces;
/// a count of open bottoms would instead carry a missing wall along the whole column. Touching
/// intervals are merged.
fn orientation_intervals(crossings: impl Iterator<Item = (f64, bool)>, mut emit: impl FnMut([f64; 2])) {
    // The last interval, held back until the next one shows whether it touches it.
    let mut pending: Option<[f64; 2]> = None;
    let mut push = |a: f64, b: f64| match &mut pending {
        Some(last) if last[1] == a => last[1] = b,
        _ => {
            if let Some(done) = pending.replace([a, b]) {
                emit(done);
            }
        }
    };
    let mut prev: Option<(f64, bool)> = None;
    for (z, top) in crossings {
        let (from, after_bottom) = prev.map_or((-BIG, false), |(p, t)| (p, !t));
        if after_bottom || top {
            push(from, z);
        }
        prev = Some((z, top));
    }
    if let Some((z, false)) = prev {
        push(z, BIG);
    }
    if let Some(done) = pending {
        emit(done);
    }
}

/// Column flag: a [`DELTA`] column whose crossings do not alternate between bottoms and tops,
/// so that a stretch of it may be decided by one crossing alone: read one by one
/// ([`ColumnSet::near_intervals`]).
pub const TANGLED: u8 = 8;

/// Column flag: the crossings alternate from a bottom to a top ([`ColumnSet::balanced`]).
const BALANCED: u8 = 16;

/// Column flag: an odd number of crossings (the column passes through a hole).
pub const ODD: u8 = 1;
/// Column flag: the winding number reaches 2 and returns to 0 (overlapping or nested pieces).
pub const OVERLAP: u8 = 2;

/// Column defects counted over a rectangle.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Defects {
    /// Columns with an odd number of crossings.
    pub odd: usize,
    /// Columns through overlapping or nested pieces.
    pub overlapping: usize,
}

/// The flags of one column's crossings.
fn column_flags(cr: &[(f64, i8)]) -> u8 {
    let (mut w, mut most) = (0i32, 0i32);
    for &(_, d) in cr {
        w += d as i32;
        most = most.max(w.abs());
    }
    let mut f = 0;
    if cr.len() % 2 == 1 {
        f |= ODD;
    }
    if w == 0 && most >= 2 {
        f |= OVERLAP;
    }
    f
}

#[inline]
fn c(p: DVec3) -> Coord<f64> {
    Coord { x: p.x, y: p.y }
}

/// Sign of orient2d(a, b, q + (ε, ε²)) for infinitesimal ε: never zero unless a == b.
#[inline]
fn orient_perturbed(a: DVec3, b: DVec3, q: Coord<f64>) -> (f64, f64) {
    let o = orient2d(c(a), c(b), q);
    if o != 0.0 {
        return (o.signum(), o);
    }
    let s = a.y - b.y;
    if s != 0.0 {
        return (s.signum(), 0.0);
    }
    ((b.x - a.x).signum(), 0.0)
}

/// The height of a crossing from its barycentric weights `w` (which sum to `area`) and the
/// corners' heights `z`. Where the crossing lies on a horizontal edge or at a vertex (a weight
/// is zero and the other corners share a height) it is exactly that height, as it is on a
/// horizontal facet (the caller's `flat`): such facets often lie on grid planes (a CAD part's
/// faces on its bounding box), and a column along x or y running in that plane takes its start
/// state from the z-columns there, comparing its own height with these
/// ([`ColumnSet::inside_above`]). Interpolated, the height of a facet at z lies a few ulps above
/// or below z, and so would the state.
#[inline(always)]
fn height([wa, wb, wc]: [f64; 3], [za, zb, zc]: [f64; 3], area: f64) -> f64 {
    match (wa == 0.0, wb == 0.0, wc == 0.0) {
        (true, false, false) if zb == zc => zb,
        (false, true, false) if za == zc => za,
        (false, false, true) if za == zb => za,
        (false, true, true) => za,
        (true, false, true) => zb,
        (true, true, false) => zc,
        _ => (wa * za + wb * zb + wc * zc) / area,
    }
}

/// Calls `f(i, j, z, delta)` for every column (i, j) that the triangle (grid coordinates) crosses,
/// with `delta` = +1 entering, −1 leaving (bottom-up), row by row, by increasing i in a row.
///
/// A row strictly between the triangle's lowest and highest corner meets it in a segment whose
/// inner columns, those more than the ends' rounding away from them, are strictly inside: they
/// are emitted without tests, the height stepping along the row from that of the first one.
/// Columns farther than that outside it are not crossed. Every other column (within rounding of
/// an end, and along rows through a top or bottom corner, where the segment may be an edge)
/// takes the exact test (`orient2d` with symbolic perturbation).
#[inline]
pub fn for_each_crossing(a: DVec3, b: DVec3, cc: DVec3, f: impl FnMut(i64, i64, f64, i8)) {
    for_each_crossing_in(a, b, cc, ColumnRect { i0: i64::MIN, j0: i64::MIN, i1: i64::MAX, j1: i64::MAX }, f)
}

/// [`for_each_crossing`] for the columns of `clip` only.
#[inline]
pub fn for_each_crossing_in(a: DVec3, b: DVec3, cc: DVec3, clip: ColumnRect, mut f: impl FnMut(i64, i64, f64, i8)) {
    // The triangle's columns, and those of them in `clip`: each row's runs are found over the
    // former, so that a crossing's height does not depend on the clip (nor the tiling).
    let (i0, i1) = (ceil_i(a.x.min(b.x).min(cc.x)), floor_i(a.x.max(b.x).max(cc.x)));
    let (ci0, ci1) = (i0.max(clip.i0), i1.min(clip.i1 - 1));
    let (ylo, yhi) = (a.y.min(b.y).min(cc.y), a.y.max(b.y).max(cc.y));
    let (j0, j1) = (ceil_i(ylo).max(clip.j0), floor_i(yhi).min(clip.j1 - 1));
    // (Most triangles of a fine mesh cross no column.)
    if ci0 > ci1 || j0 > j1 {
        return;
    }
    let Some(t) = Tri::new(a, b, cc) else { return };
    // Counter-clockwise from above means an upward normal: leaving the solid going up.
    let delta: i8 = if t.s > 0.0 { -1 } else { 1 };
    // The height's step per column along a row: ∂z/∂x of the plane, from the weights' slopes
    // (the weight of corner a changes by b.y − c.y per column, and so on).
    let zx = if t.flat { 0.0 } else { ((cc.y - a.y) * (b.z - a.z) + (a.y - b.y) * (cc.z - a.z)) / t.area };
    // A bound on the rounding of a row's computed ends, far above the few ulps they carry.
    let tol = 1e-12 * (1.0 + a.x.abs().max(b.x.abs()).max(cc.x.abs()));
    let edges = [(a, b), (b, cc), (cc, a)].map(|(p, q)| (p, q, if p.y == q.y { 0.0 } else { (q.x - p.x) / (q.y - p.y) }));
    for j in j0..=j1 {
        // The triangle's x-extent on the line y = j.
        let y = j as f64;
        let (mut xl, mut xr) = (f64::INFINITY, f64::NEG_INFINITY);
        for &(p, q, slope) in &edges {
            if (p.y <= y && y <= q.y) || (q.y <= y && y <= p.y) {
                let (x, x2) = if p.y == q.y {
                    (p.x, q.x)
                } else {
                    let x = p.x + (y - p.y) * slope;
                    (x, x)
                };
                (xl, xr) = (xl.min(x.min(x2)), xr.max(x.max(x2)));
            }
        }
        if xl > xr {
            continue;
        }
        // Candidates: the columns within rounding of the extent or inside it.
        let (lo, hi) = (ceil_i(xl - tol).max(i0), floor_i(xr + tol).min(i1));
        let (mut in0, in1) = if y == ylo || y == yhi { (hi + 1, hi) } else { (ceil_i(xl + tol).max(lo), floor_i(xr - tol).min(hi)) };
        // The inner run's first height, from the same weights as the exact test's (where the
        // run meets the clip).
        let z0 = if in0.max(ci0) <= in1.min(ci1) { t.inner_height(Coord { x: in0 as f64, y }) } else { None };
        if z0.is_none() {
            in0 = hi + 1;
        }
        for i in lo.max(ci0)..in0.min(hi + 1).min(ci1 + 1) {
            if let Some(z) = t.exact_crossing(Coord { x: i as f64, y }) {
                f(i, j, z, delta);
            }
        }
        if let Some(z0) = z0 {
            for i in in0.max(ci0)..=in1.min(ci1) {
                f(i, j, z0 + zx * (i - in0) as f64, delta);
            }
        }
        for i in (in1 + 1).max(in0).max(ci0)..=hi.min(ci1) {
            if let Some(z) = t.exact_crossing(Coord { x: i as f64, y }) {
                f(i, j, z, delta);
            }
        }
    }
}

/// A triangle being rasterised ([`for_each_crossing`]): corners in grid coordinates, exact
/// projected area and its sign, and whether it is horizontal.
struct Tri {
    a: DVec3,
    b: DVec3,
    cc: DVec3,
    area: f64,
    s: f64,
    flat: bool,
}

impl Tri {
    /// The triangle (grid coordinates), or `None` if its projection has no area (a vertical
    /// triangle, which no column crosses).
    #[inline(always)]
    fn new(a: DVec3, b: DVec3, cc: DVec3) -> Option<Tri> {
        let area = orient2d(c(a), c(b), c(cc));
        (area != 0.0).then(|| Tri { a, b, cc, area, s: area.signum(), flat: a.z == b.z && b.z == cc.z })
    }

    /// The three orientations at column point `q` (opposite a, b and c) at `orient2d`'s
    /// floating-point stage (bit for bit, [`orient_filter`]), and whether all three are certain
    /// and nonzero.
    #[inline(always)]
    fn weights(&self, q: Coord<f64>) -> ([f64; 3], bool) {
        let (wa, ea) = orient_filter(self.b, self.cc, q);
        let (wb, eb) = orient_filter(self.cc, self.a, q);
        let (wc, ec) = orient_filter(self.a, self.b, q);
        ([wa, wb, wc], ea & eb & ec)
    }

    /// Whether weights `w` all have the triangle's sign.
    #[inline(always)]
    fn inside(&self, [wa, wb, wc]: [f64; 3]) -> bool {
        (wa * self.s > 0.0) & (wb * self.s > 0.0) & (wc * self.s > 0.0)
    }

    /// The crossing height at column point `q` if the column crosses the triangle, by the exact
    /// perturbed test: the certain floating-point weights decide where they can, else
    /// [`orient_perturbed`].
    #[inline(always)]
    fn exact_crossing(&self, q: Coord<f64>) -> Option<f64> {
        let (w, certain) = self.weights(q);
        if certain {
            return self.inside(w).then(|| self.height(w));
        }
        let s = self.s;
        let (sa, wa) = orient_perturbed(self.b, self.cc, q);
        let (sb, wb) = if sa == s { orient_perturbed(self.cc, self.a, q) } else { return None };
        let (sc, wc) = if sb == s { orient_perturbed(self.a, self.b, q) } else { return None };
        (sc == s).then(|| self.height([wa, wb, wc]))
    }

    /// The height at a column point that the caller knows strictly inside, from the weights the
    /// exact test would use; `None` if those are not all certain and of the triangle's sign
    /// (which rounding beyond the caller's bound would mean: the caller then tests each column).
    #[inline(always)]
    fn inner_height(&self, q: Coord<f64>) -> Option<f64> {
        let (w, certain) = self.weights(q);
        (certain && self.inside(w)).then(|| self.height(w))
    }

    #[inline(always)]
    fn height(&self, w: [f64; 3]) -> f64 {
        if self.flat { self.a.z } else { height(w, [self.a.z, self.b.z, self.cc.z], self.area) }
    }
}

/// The floating-point stage of `orient2d(a, b, q)` (`robust`'s, bit for bit): its value, and
/// whether that value is certain and nonzero (else the exact [`orient_perturbed`] decides).
#[inline(always)]
fn orient_filter(a: DVec3, b: DVec3, q: Coord<f64>) -> (f64, bool) {
    let left = (a.x - q.x) * (b.y - q.y);
    let right = (a.y - q.y) * (b.x - q.x);
    let det = left - right;
    // robust's THETA (Ozaki et al.'s bound).
    let bound = 3.3306690621773722e-16 * (left + right).abs();
    (det, (det > bound) | (-det > bound))
}

/// Turns one column's crossings into inside intervals; returns false if their number is odd
/// (the column passes through a hole).
pub fn crossings_to_intervals(cr: &mut [(f64, i8)], out: &mut Vec<[f64; 2]>) -> bool {
    let total = cr.len() as i32;
    parity_intervals(cr, 0, total, (f64::NEG_INFINITY, f64::INFINITY), out);
    total % 2 == 0
}

/// Sorts a column's crossings and appends the intervals of `range` where the count w of
/// crossings below (starting at `w0` at `range.0`) is odd, and so is `total` − w, the count
/// above (`total` = 0, even, for a column whose state at `range.0` is known).
fn parity_intervals(cr: &mut [(f64, i8)], w0: i32, total: i32, range: (f64, f64), out: &mut Vec<[f64; 2]>) {
    cr.sort_unstable_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
    runs(cr, w0, |_| 1, |w| w % 2 != 0 && (total - w) % 2 != 0, range, out);
}

/// Appends the intervals of `range` where the winding number w (the crossings' orientations
/// `orient`·d summed from `w0` at `range.0`; `cr` sorted by z) is at least 1: the union of
/// overlapping pieces, as the generalized winding number reads them (w > ½).
fn winding_intervals(cr: &[(f64, i8)], w0: i32, orient: i8, range: (f64, f64), out: &mut Vec<[f64; 2]>) {
    runs(cr, w0, |d| (d * orient) as i32, |w| w >= 1, range, out);
}

/// Appends the intervals of `range` where `inside(w)` holds, w counted from `w0` at `range.0`
/// and moved by `step(d)` at each crossing of `cr` (sorted by z); empty intervals are dropped.
fn runs(cr: &[(f64, i8)], w0: i32, step: impl Fn(i8) -> i32, inside: impl Fn(i32) -> bool, range: (f64, f64), out: &mut Vec<[f64; 2]>) {
    let mut w = w0;
    let mut open = inside(w).then_some(range.0);
    for &(z, d) in cr {
        w += step(d);
        match (open, inside(w)) {
            (None, true) => open = Some(z),
            (Some(z0), false) => {
                if z > z0 {
                    out.push([z0, z]);
                }
                open = None;
            }
            _ => {}
        }
    }
    if let Some(z0) = open {
        out.push([z0, range.1]);
    }
}

impl ColumnSet {
    /// Builds the intervals of every column in `rect` from the triangles `tris` (indices into
    /// `grid`, the vertices' grid coordinates), whose faces have the orientation `orient` (+1
    /// outward, −1 inward: [`orientation::Oriented`] of the whole mesh).
    pub fn build(grid: &[DVec3], triangles: &[[u32; 3]], tris: &[u32], rect: ColumnRect, orient: i8) -> ColumnSet {
        Self::build_as(grid, triangles, tris, rect, orient, false)
    }

    /// [`ColumnSet::build`] then [`ColumnSet::one_sided`], the intervals found once.
    pub fn build_one_sided(grid: &[DVec3], triangles: &[[u32; 3]], tris: &[u32], rect: ColumnRect, orient: i8) -> ColumnSet {
        Self::build_as(grid, triangles, tris, rect, orient, true)
    }

    fn build_as(grid: &[DVec3], triangles: &[[u32; 3]], tris: &[u32], rect: ColumnRect, orient: i8, one_sided: bool) -> ColumnSet {
        let mut unbalanced = 0;
        let mut cs = Self::from_crossings(grid, triangles, tris, rect, (f64::NEG_INFINITY, f64::INFINITY), |_, cr, iv| {
            if one_sided {
                // Every column's intervals come from its crossings' orientations ([`ColumnSet::finish`]).
                unbalanced += cr.len() % 2;
                return column_flags(cr) | DELTA;
            }
            let n0 = iv.len();
            let even = crossings_to_intervals(cr, iv);
            unbalanced += !even as usize;
            // Sorted by z, so the orientations give the winding.
            let flags = column_flags(cr);
            // Overlapping pieces: their union, not the even-odd lens between them.
            if flags & OVERLAP != 0 {
                iv.truncate(n0);
                winding_intervals(cr, 0, orient, (f64::NEG_INFINITY, f64::INFINITY), iv);
            }
            flags | if even { 0 } else { DELTA }
        });
        cs.unbalanced = unbalanced;
        cs.finish(orient);
        cs
    }

    /// The defects of the columns of `rect` (clipped to this set's rectangle).
    pub fn defects_in(&self, rect: ColumnRect) -> Defects {
        let r = &self.rect;
        let mut d = Defects::default();
        if self.flags.is_empty() {
            return d;
        }
        for j in rect.j0.max(r.j0)..rect.j1.min(r.j1) {
            for i in rect.i0.max(r.i0)..rect.i1.min(r.i1) {
                let f = self.flags[(j - r.j0) as usize * r.nx() + (i - r.i0) as usize];
                d.odd += (f & ODD != 0) as usize;
                d.overlapping += (f & OVERLAP != 0) as usize;
            }
        }
        d
    }

    /// Intervals of columns along one axis restricted to the range `z_range` (in the permuted
    /// frame whose third coordinate runs along the columns). `start(i, j)` gives each column's
    /// [`Start`]; crossings at or below it are ignored. The column is read by parity from the
    /// start's state, or, where its winding number reaches 2 (overlapping pieces) and never
    /// falls below 0, as the union (w ≥ 1), like a z-column through the same pieces. Used for
    /// columns along x and y, whose state at the start comes from the complete z-columns, whose
    /// crossing orientation `orient` they share. `grid` holds permuted grid coordinates.
    pub fn build_clipped(
        grid: &[DVec3],
        triangles: &[[u32; 3]],
        tris: &[u32],
        rect: ColumnRect,
        z_range: (f64, f64),
        orient: i8,
        start: impl Fn(i64, i64) -> Start,
    ) -> ColumnSet {
        let mut wstart = Vec::with_capacity(rect.nx() * rect.ny());
        let mut cs = Self::from_crossings(grid, triangles, tris, rect, z_range, |(i, j), cr, iv| {
            let st = start(i, j);
            wstart.push((st.at, st.winding));
            if !st.trusted {
                // Its intervals come from its crossings' orientations ([`ColumnSet::finish`]).
                return DELTA;
            }
            let first = cr.partition_point(|c| c.0 <= st.at);
            // (Sorted already, so that parity_intervals' sort leaves it as it is.)
            let kept = &mut cr[first..];
            let (mut w, mut lo, mut hi) = (st.winding, st.winding, st.winding);
            for &(_, d) in kept.iter() {
                w += (d * orient) as i32;
                (lo, hi) = (lo.min(w), hi.max(w));
            }
            if hi >= 2 && lo >= 0 {
                winding_intervals(kept, st.winding, orient, (st.at, z_range.1), iv);
            } else {
                parity_intervals(kept, st.inside as i32, 0, (st.at, z_range.1), iv);
            }
            0
        });
        cs.wstart = wstart;
        cs.finish(orient);
        cs
    }

    /// Gathers the crossings strictly inside `z_range` of every column in `rect`, groups them by
    /// column (counting sort), sorts each column's by z, and lets `close(column, crossings, out)`
    /// append its intervals and return its flags.
    fn from_crossings(
        grid: &[DVec3],
        triangles: &[[u32; 3]],
        tris: &[u32],
        rect: ColumnRect,
        z_range: (f64, f64),
        mut close: impl FnMut((i64, i64), &mut [(f64, i8)], &mut Vec<[f64; 2]>) -> u8,
    ) -> ColumnSet {
        let (nx, ny) = (rect.nx(), rect.ny());
        let mut hits: Vec<(u32, f64, i8)> = Vec::new();
        for &t in tris {
            let [a, b, cc] = triangles[t as usize].map(|v| grid[v as usize]);
            if a.z.max(b.z).max(cc.z) <= z_range.0 || a.z.min(b.z).min(cc.z) >= z_range.1 {
                continue;
            }
            for_each_crossing_in(a, b, cc, rect, |i, j, z, d| {
                if z > z_range.0 && z < z_range.1 {
                    hits.push((((j - rect.j0) as usize * nx + (i - rect.i0) as usize) as u32, z, d));
                }
            });
        }
        let mut cstart = vec![0u32; nx * ny + 1];
        for h in &hits {
            cstart[h.0 as usize + 1] += 1;
        }
        for k in 0..nx * ny {
            cstart[k + 1] += cstart[k];
        }
        let mut fill = cstart.clone();
        let mut sorted = vec![(0.0, 0i8); hits.len()];
        for h in &hits {
            sorted[fill[h.0 as usize] as usize] = (h.1, h.2);
            fill[h.0 as usize] += 1;
        }
        drop(hits);
        let mut start = Vec::with_capacity(nx * ny + 1);
        start.push(0u32);
        let mut iv = Vec::with_capacity(sorted.len() / 2);
        let mut flags = Vec::with_capacity(nx * ny);
        // Row-major: k = (j − j0)·nx + (i − i0).
        let mut k = 0;
        for j in rect.j0..rect.j1 {
            for i in rect.i0..rect.i1 {
                let cr = &mut sorted[cstart[k] as usize..cstart[k + 1] as usize];
                if cr.len() > 1 {
                    cr.sort_unstable_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
                }
                flags.push(close((i, j), cr, &mut iv));
                start.push(iv.len() as u32);
                k += 1;
            }
        }
        let (xz, xd) = sorted.into_iter().unzip();
        ColumnSet {
            rect,
            start,
            iv,
            single: Vec::new(),
            pairs: Vec::new(),
            flags,
            xstart: cstart,
            xz,
            xd,
            orient: 1,
            wstart: Vec::new(),
            unbalanced: 0,
        }
    }

    /// Records the orientation, replaces the intervals of [`DELTA`] columns by those their
    /// crossings' orientations give ([`orientation_intervals`]), and fills the dense copy
    /// [`ColumnSet::single`]: a column with one interval is that interval, one with none is
    /// [`BIG`, `BIG`], any other NaN.
    fn finish(&mut self, orient: i8) {
        self.orient = orient;
        let n = self.flags.len();
        if self.flags.iter().any(|f| f & DELTA != 0) {
            let (mut start, mut iv) = (Vec::with_capacity(n + 1), Vec::with_capacity(self.iv.len()));
            start.push(0u32);
            for k in 0..n {
                if self.flags[k] & DELTA != 0 {
                    orientation_intervals(self.crossings_at(k), |v| iv.push(v));
                } else {
                    iv.extend_from_slice(&self.iv[self.start[k] as usize..self.start[k + 1] as usize]);
                }
                start.push(iv.len() as u32);
            }
            (self.start, self.iv) = (start, iv);
        }
        // A one-sided column whose crossings do not alternate between bottoms and tops has a
        // stretch decided by one crossing alone, which may lie far from a ball: read one by one
        // ([`ColumnSet::near_intervals`]).
        let (mut single, mut pairs) = (Vec::with_capacity(n), Vec::with_capacity(2 * n));
        for k in 0..n {
            let xd = &self.xd[self.xrange(k)];
            let alternating = xd.windows(2).all(|w| w[0] != w[1]);
            let tangled = self.flags[k] & DELTA != 0 && !alternating;
            // Bottom, top, bottom, top...: `top` is d·orient < 0 ([`ColumnSet::crossings`]).
            let balanced = xd.len().is_multiple_of(2) && xd.iter().enumerate().all(|(m, &d)| (d * orient < 0) == (m % 2 == 1));
            let set = if tangled { TANGLED } else { 0 } | if balanced { BALANCED } else { 0 };
            self.flags[k] = (self.flags[k] & !(TANGLED | BALANCED)) | set;
            let iv = &self.iv[self.start[k] as usize..self.start[k + 1] as usize];
            single.push(match iv {
                _ if tangled => [f64::NAN; 2],
                [] => [BIG, BIG],
                [one] => *one,
                _ => [f64::NAN; 2],
            });
            pairs.extend_from_slice(&match iv {
                [a, b] if !tangled => [*a, *b],
                _ => [[f64::NAN; 2]; 2],
            });
        }
        (self.single, self.pairs) = (single, pairs);
    }

    /// The set with every column read one-sided ([`DELTA`]): for a surface that is not closed
    /// and manifold, where even-odd parity is wrong along any column through a hole, and the
    /// solid near a crossing is known only from its orientation.
    pub fn one_sided(mut self) -> ColumnSet {
        for f in &mut self.flags {
            *f |= DELTA;
        }
        self.finish(self.orient);
        self
    }

    /// Whether every column is read one-sided ([`DELTA`]).
    pub fn all_one_sided(&self) -> bool {
        self.flags.iter().all(|f| f & DELTA != 0)
    }

    /// The crossing orientation of this set's faces: +1 outward, −1 inward.
    pub fn orient(&self) -> i8 {
        self.orient
    }

    /// The flags of column (i, j) (0 outside the rect).
    #[inline]
    pub fn flags(&self, i: i64, j: i64) -> u8 {
        self.index(i, j).map_or(0, |k| self.flags[k])
    }

    #[inline]
    fn index(&self, i: i64, j: i64) -> Option<usize> {
        let r = &self.rect;
        (i >= r.i0 && i < r.i1 && j >= r.j0 && j < r.j1).then(|| (j - r.j0) as usize * r.nx() + (i - r.i0) as usize)
    }

    /// The ends of the inside intervals of column (i, j) with the side of each that the solid
    /// lies on, for the one-sided solid: `f(z, top)`, `top` meaning the solid lies below z (ends
    /// at ±[`BIG`] left out).
    pub fn roles(&self, i: i64, j: i64, mut f: impl FnMut(f64, bool)) {
        for &[a, b] in self.intervals(i, j) {
            if a > -BIG {
                f(a, false);
            }
            if b < BIG {
                f(b, true);
            }
        }
    }

    /// The crossings of column (i, j) in z order, `(z, top)`, `top` meaning that the solid lies
    /// below z by the crossing's orientation.
    pub fn crossings(&self, i: i64, j: i64) -> impl Iterator<Item = (f64, bool)> + '_ {
        self.index(i, j).into_iter().flat_map(|k| self.crossings_at(k))
    }

    /// The crossings of the column of row-major index `k`, as [`ColumnSet::crossings`].
    fn crossings_at(&self, k: usize) -> impl Iterator<Item = (f64, bool)> + '_ {
        let x = self.xrange(k);
        self.xz[x.clone()].iter().zip(&self.xd[x]).map(|(&z, &d)| (z, d * self.orient < 0))
    }

    /// The crossings of the column of row-major index `k` whose height relative to a ball's
    /// centre, `rel(z)`, lies within ±`reach`, in z order.
    fn window<'a>(&'a self, k: usize, rel: &'a impl Fn(f64) -> f32, reach: f32) -> impl Iterator<Item = (f64, bool)> + 'a {
        self.crossings_at(k).skip_while(move |&(z, _)| rel(z) < -reach).take_while(move |&(z, _)| rel(z) <= reach)
    }

    /// Where the crossings of the column of row-major index `k` lie in `xz` and `xd`.
    fn xrange(&self, k: usize) -> std::ops::Range<usize> {
        self.xstart[k] as usize..self.xstart[k + 1] as usize
    }

    /// The intervals of column (i, j) that a ball reads, in `out`, with `rel(z)` the height z
    /// relative to the ball's centre: a one-sided ([`DELTA`]) column read from its crossings
    /// within ±`reach` alone (each stretch decided by its two crossings, as in
    /// [`ColumnSet::one_sided`]), so that a ball reads only crossings
    /// that every tile holds, and not a far one that would decide a stretch through a missing
    /// wall (on a column whose crossings alternate between bottoms and tops these are its
    /// intervals there); where it has none there, nothing, or with `whole` its intervals.
    /// Otherwise (and then) the column's intervals less those wholly beyond ±`reach`.
    pub fn near_intervals(&self, i: i64, j: i64, rel: impl Fn(f64) -> f32, reach: f32, whole: bool, out: &mut Vec<[f64; 2]>) {
        out.clear();
        let Some(k) = self.index(i, j) else { return };
        if self.flags[k] & DELTA != 0 {
            orientation_intervals(self.window(k, &rel, reach), |v| out.push(v));
            // (Any crossing there gives at least one interval.)
            if !out.is_empty() || !whole {
                return;
            }
        }
        let iv = &self.iv[self.start[k] as usize..self.start[k + 1] as usize];
        // Sorted and disjoint: a run of them.
        let first = iv.iter().position(|&[_, b]| rel(b) >= -reach).unwrap_or(iv.len());
        let n = iv[first..].iter().take_while(|&&[a, _]| rel(a) <= reach).count();
        out.extend_from_slice(&iv[first..first + n]);
    }

    /// [`ColumnSet::near_intervals`] where it gives one interval or none (the same solid up to
    /// ends beyond the reach, as at [`ColumnSet::pairs`]): `Some(None)` for none, `None` where
    /// the ball reads several.
    pub fn near_one(&self, i: i64, j: i64, rel: impl Fn(f64) -> f32, reach: f32) -> Option<Option<[f64; 2]>> {
        let Some(k) = self.index(i, j) else { return Some(None) };
        if self.flags[k] & TANGLED != 0 {
            // The crossings within the reach, as `near_intervals` reads them.
            let mut window = self.window(k, &rel, reach).peekable();
            if window.peek().is_some() {
                let (mut first, mut count) = (None, 0);
                orientation_intervals(window, |v| {
                    first = first.or(Some(v));
                    count += 1;
                });
                return (count <= 1).then_some(first);
            }
        }
        let iv = &self.iv[self.start[k] as usize..self.start[k + 1] as usize];
        // Sorted and disjoint: the first interval that ends within or above the reach, and
        // the next, are the only ones it can meet alone.
        let first = iv.iter().position(|&[_, b]| rel(b) >= -reach).unwrap_or(iv.len());
        let hit = |n: usize| iv.get(n).filter(|&&[a, _]| rel(a) <= reach).copied();
        match (hit(first), hit(first + 1)) {
            (Some(_), Some(_)) => None,
            (one, _) => Some(one),
        }
    }

    /// Whether the crossings of column (i, j) alternate from a bottom to a top, as a column
    /// through a closed surface's solid does (also when it has none): its intervals hold
    /// whatever the surface does elsewhere.
    pub fn balanced(&self, i: i64, j: i64) -> bool {
        // (Found when the set is finished; a column outside the rectangle has no crossings.)
        self.index(i, j).is_none_or(|k| self.flags[k] & BALANCED != 0)
    }

    /// Whether column (i, j) reads its crossings' roles from their orientation ([`DELTA`]).
    #[inline]
    pub fn is_delta(&self, i: i64, j: i64) -> bool {
        self.flags(i, j) & DELTA != 0
    }

    /// Whether the point (i, j, z) lies inside D, from the intervals of column (i, j).
    pub fn inside(&self, i: i64, j: i64, z: f64) -> bool {
        self.intervals(i, j).iter().any(|&[a, b]| z > a && z < b)
    }

    /// Whether the point just above (i, j, z) lies inside D: intervals taken half-open [a, b),
    /// as a column along another axis through (i, j, z), perturbed upwards by its symbolic
    /// perturbation, sees it when it runs along a horizontal facet.
    pub fn inside_above(&self, i: i64, j: i64, z: f64) -> bool {
        self.intervals(i, j).iter().any(|&[a, b]| z >= a && z < b)
    }

    /// [`ColumnSet::near_surface`] (within `tol` < ½), [`ColumnSet::inside_above`] and
    /// [`ColumnSet::winding_above`] of column (i, j) at each integer height of `heights`, in one
    /// pass up the column: `f(height, near, inside, winding)`.
    pub fn states_above(&self, i: i64, j: i64, heights: std::ops::Range<i64>, tol: f64, mut f: impl FnMut(i64, bool, bool, i32)) {
        let iv = self.intervals(i, j);
        let (s, w0, xr) = match self.index(i, j) {
            Some(k) => {
                let (s, w0) = self.wstart.get(k).copied().unwrap_or((f64::NEG_INFINITY, 0));
                (s, w0, self.xrange(k))
            }
            None => (f64::NEG_INFINITY, 0, 0..0),
        };
        let (xz, xd) = (&self.xz[xr.clone()], &self.xd[xr]);
        // Interval ends in order (the intervals are sorted and disjoint); the first interval
        // not ended at or below the height; the crossings counted so far.
        let ends = |n: usize| iv[n / 2][n % 2];
        let (mut e, mut q, mut x) = (0usize, 0usize, xz.partition_point(|&c| c <= s));
        let mut w = w0;
        for h in heights {
            let z = h as f64;
            while e < 2 * iv.len() && ends(e) < z - 1.0 {
                e += 1;
            }
            let near = (e..2 * iv.len()).take_while(|&n| ends(n) <= z + 1.0).any(|n| (z - ends(n)).abs() <= tol);
            while q < iv.len() && iv[q][1] <= z {
                q += 1;
            }
            let inside = q < iv.len() && z >= iv[q][0] && z < iv[q][1];
            while x < xz.len() && xz[x] <= z {
                w += (xd[x] * self.orient) as i32;
                x += 1;
            }
            f(h, near, inside, w);
        }
    }

    /// The winding number just above (i, j, z), in the faces' orientation (so 1 inside one
    /// piece, 2 where two overlap): the crossings' orientations summed from the column's start.
    pub fn winding_above(&self, i: i64, j: i64, z: f64) -> i32 {
        let Some(k) = self.index(i, j) else { return 0 };
        let (s, w0) = self.wstart.get(k).copied().unwrap_or((f64::NEG_INFINITY, 0));
        // Sorted by z: the crossings in (s, z].
        let (xz, xd) = (&self.xz[self.xrange(k)], &self.xd[self.xrange(k)]);
        let (lo, hi) = (xz.partition_point(|&c| c <= s), xz.partition_point(|&c| c <= z));
        w0 + xd[lo..hi.max(lo)].iter().map(|&d| (d * self.orient) as i32).sum::<i32>()
    }

    /// Whether some column is flagged [`OVERLAP`].
    pub fn overlaps(&self) -> bool {
        self.flags.iter().any(|f| f & OVERLAP != 0)
    }

    /// Whether the point (i, j, z) is within `tol` of the surface along column (i, j), where
    /// [`ColumnSet::inside`] and another column family's perturbation could disagree.
    pub fn near_surface(&self, i: i64, j: i64, z: f64, tol: f64) -> bool {
        self.intervals(i, j).iter().any(|&[a, b]| (z - a).abs() <= tol || (z - b).abs() <= tol)
    }

    /// Inside intervals of column (i, j) (global indices), sorted, disjoint; empty outside the rect.
    #[inline]
    pub fn intervals(&self, i: i64, j: i64) -> &[[f64; 2]] {
        let r = &self.rect;
        if i < r.i0 || i >= r.i1 || j < r.j0 || j >= r.j1 {
            return &[];
        }
        let k = (j - r.j0) as usize * r.nx() + (i - r.i0) as usize;
        &self.iv[self.start[k] as usize..self.start[k + 1] as usize]
    }

    /// Each column as one interval where it can be (one parity interval; an empty column as
    /// [`BIG`, `BIG`]; one oriented crossing as [−`BIG`, z] or [z, `BIG`]), NaN otherwise and
    /// on a one-sided column whose crossings do not alternate, row-major over the rectangle:
    /// hot loops gather these and fall back to [`ColumnSet::near_intervals`].
    pub fn single(&self) -> &[[f64; 2]] {
        &self.single
    }

    /// Each column of two intervals (not one-sided with crossings that fail to alternate) as
    /// those two, at 2k and 2k + 1 for the row-major index k, NaN otherwise. Where a ball's
    /// reach meets one of them alone, [`ColumnSet::near_intervals`] reads that one (on a
    /// one-sided column, with ends beyond the reach moved to ±[`BIG`]); where it meets neither,
    /// none (or, on a one-sided column within an interval, possibly the interval): the same
    /// solid for any test of the ends against the reach and any chord within it.
    pub fn pairs(&self) -> &[[f64; 2]] {
        &self.pairs
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::shapes::icosphere;

    /// The rasteriser's untested inner runs against the exact test at every column of each
    /// triangle's box, on random triangles of every kind a mesh brings: corners on grid points
    /// and rows (edges along rows, rows through corners), horizontal and near-vertical facets,
    /// slivers, large coordinates. The same columns, and heights within rounding; clipped to a
    /// rectangle, the same crossings in it.
    #[test]
    fn inner_runs_are_the_exact_test() {
        let mut seed = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        let (mut rows, mut inner) = (0, 0);
        for k in 0..20_000 {
            let base = [0.0, 1e3, 1e6][k % 3];
            let size = [0.5, 4.0, 40.0][(k / 3) % 3];
            let mut pt = |snap: bool| {
                let v = DVec3::new(base + size * next(), base + size * next(), size * next());
                if snap { v.round() } else { v }
            };
            let snap = k % 4 == 0;
            let (a, mut b, mut cc) = (pt(snap), pt(snap), pt(snap));
            match k % 7 {
                1 => b.y = a.y,                                           // an edge along a row
                2 => (b.z, cc.z) = (a.z, a.z),                            // horizontal
                3 => cc = a + (b - a) * 0.5 + DVec3::new(1e-9, 0.0, 1.0), // near-vertical sliver
                4 => cc.y = a.y.round(),                                  // a corner on a row
                _ => {}
            }
            let Some(t) = Tri::new(a, b, cc) else { continue };
            let mut want = Vec::new();
            for j in ceil_i(a.y.min(b.y).min(cc.y))..=floor_i(a.y.max(b.y).max(cc.y)) {
                rows += 1;
                for i in ceil_i(a.x.min(b.x).min(cc.x))..=floor_i(a.x.max(b.x).max(cc.x)) {
                    if let Some(z) = t.exact_crossing(Coord { x: i as f64, y: j as f64 }) {
                        want.push((i, j, z));
                    }
                }
            }
            let mut got = Vec::new();
            for_each_crossing(a, b, cc, |i, j, z, _| got.push((i, j, z)));
            // Clipped to a rectangle through the triangle, the same crossings inside it.
            let m = (a + b + cc) / 3.0;
            let clip = ColumnRect { i0: m.x as i64, j0: m.y as i64 - 1, i1: m.x as i64 + 3, j1: m.y as i64 + 1 };
            let mut clipped = Vec::new();
            for_each_crossing_in(a, b, cc, clip, |i, j, z, _| clipped.push((i, j, z)));
            let inside = |&&(i, j, _): &&(i64, i64, f64)| i >= clip.i0 && i < clip.i1 && j >= clip.j0 && j < clip.j1;
            assert_eq!(clipped, got.iter().filter(inside).copied().collect::<Vec<_>>(), "{a} {b} {cc}");
            assert_eq!(got.len(), want.len(), "{a} {b} {cc}");
            for (g, w) in got.iter().zip(&want) {
                assert_eq!((g.0, g.1), (w.0, w.1), "{a} {b} {cc}");
                let scale = a.z.abs().max(b.z.abs()).max(cc.z.abs()) + (a.z - b.z).abs() + (a.z - cc.z).abs();
                assert!((g.2 - w.2).abs() <= 1e-12 * scale, "{a} {b} {cc}: {} against {}", g.2, w.2);
                inner += (g.2 != w.2) as usize;
            }
        }
        // Many columns took the inner runs: their stepped heights differ from the exact test's
        // in the last bits.
        assert!(rows > 50_000 && inner > 10_000, "{rows} rows, {inner} stepped heights");
    }

    /// A fan of triangles around a vertex placed exactly on a column, and edges along grid
    /// lines: the column through the shared vertex and the ones on shared edges are counted once.
    #[test]
    fn shared_vertex_and_edges_counted_exactly_once() {
        // Square pyramid: apex above (0,0), base corners on integer columns.
        let p = [
            DVec3::new(0.0, 0.0, 1.0),
            DVec3::new(-2.0, -2.0, 0.0),
            DVec3::new(2.0, -2.0, 0.0),
            DVec3::new(2.0, 2.0, 0.0),
            DVec3::new(-2.0, 2.0, 0.0),
        ];
        // Upper faces (normals up) and a two-triangle base (normal down) split along a diagonal
        // through column (0, 0).
        let tris = [[0, 1, 2], [0, 2, 3], [0, 3, 4], [0, 4, 1], [1, 3, 2], [1, 4, 3]];
        let mut count = std::collections::HashMap::new();
        for t in tris {
            let [a, b, c] = t.map(|v: usize| p[v]);
            for_each_crossing(a, b, c, |i, j, _, d| *count.entry((i, j)).or_insert(0) += d as i32 * 10 + 1);
        }
        // Every column strictly inside the base is hit once entering (+11) and once leaving (-9).
        for j in -1..=1 {
            for i in -1..=1 {
                assert_eq!(count.get(&(i, j)), Some(&2), "column {i},{j}");
            }
        }
        // Boundary columns of the base are hit by both layers or by neither: balanced.
        for (k, v) in &count {
            assert_eq!(*v, 2, "column {k:?}");
        }
    }

    #[test]
    fn sphere_columns_match_chord_lengths() {
        let m = icosphere(10.0, 5);
        let rect = ColumnRect { i0: -11, j0: -11, i1: 12, j1: 12 };
        let tris: Vec<u32> = (0..m.triangles.len() as u32).collect();
        let cs = ColumnSet::build(&m.positions, &m.triangles, &tris, rect, 1);
        assert_eq!(cs.unbalanced, 0);
        for j in -11..12 {
            for i in -11..12 {
                let d2 = (i * i + j * j) as f64;
                let iv = cs.intervals(i, j);
                if d2 < 9.5 * 9.5 {
                    assert_eq!(iv.len(), 1);
                    let half = (100.0 - d2).sqrt();
                    assert!((iv[0][1] - half).abs() < 0.03 && (iv[0][0] + half).abs() < 0.03, "{i},{j}: {iv:?}");
                } else if d2 > 100.0 {
                    assert!(iv.is_empty());
                }
            }
        }
    }

    /// [`ColumnSet::states_above`] gives what the three queries give one by one, at integer
    /// heights on and off the crossings, on nested spheres (parity and one-sided) and on layers
    /// at integer heights (every height touching one: `near`).
    #[test]
    fn states_above_are_the_queries_one_by_one() {
        let (outer, inner) = (icosphere(10.0, 4), icosphere(6.0, 4));
        let n = outer.positions.len() as u32;
        let pos: Vec<DVec3> = outer.positions.iter().chain(&inner.positions).copied().collect();
        let mut tris = outer.triangles.clone();
        tris.extend(inner.triangles.iter().map(|t| t.map(|v| v + n)));
        let all: Vec<u32> = (0..tris.len() as u32).collect();
        let rect = ColumnRect { i0: -11, j0: -11, i1: 12, j1: 12 };
        let shells = ColumnSet::build(&pos, &tris, &all, rect, 1);
        let layers = stacked_closed(&[(-2.0, true), (0.0, false), (1.0, true), (3.0, false)]);
        let (mut seen, mut near) = (0, 0);
        for cs in [shells.clone(), shells.one_sided(), layers] {
            for j in -12..13 {
                for i in -12..13 {
                    let mut h0 = -13;
                    cs.states_above(i, j, -13..14, 1e-6, |h, n, inside, w| {
                        assert_eq!(h, h0);
                        h0 += 1;
                        let z = h as f64;
                        assert_eq!(
                            (n, inside, w),
                            (cs.near_surface(i, j, z, 1e-6), cs.inside_above(i, j, z), cs.winding_above(i, j, z)),
                            "({i}, {j}, {h})"
                        );
                        (seen, near) = (seen + inside as usize, near + n as usize);
                    });
                    assert_eq!(h0, 14);
                }
            }
        }
        assert!(seen > 1000 && near > 10, "{seen} inside, {near} near");
    }

    #[test]
    fn overlapping_shells_are_flagged_and_flipped_faces_are_not() {
        assert_eq!(column_flags(&[(0.0, 1), (1.0, 1), (2.0, -1), (3.0, -1)]), OVERLAP);
        assert_eq!(column_flags(&[(0.0, 1), (1.0, -1), (2.0, 1), (3.0, -1)]), 0);
        // An inward-oriented closed mesh, and one face flipped: not overlaps.
        assert_eq!(column_flags(&[(0.0, -1), (1.0, 1)]), 0);
        assert_eq!(column_flags(&[(0.0, 1), (1.0, 1)]), 0);
        assert_eq!(column_flags(&[(0.0, 1), (1.0, -1), (2.0, 1)]), ODD);
        // Two spheres of radius 10 whose centres are 6 apart along x: the lens columns overlap.
        let mut m = icosphere(10.0, 5);
        let n = m.positions.len() as u32;
        let second: Vec<DVec3> = m.positions.iter().map(|p| *p + DVec3::new(6.0, 0.0, 0.0)).collect();
        m.positions.extend(second);
        let t2: Vec<[u32; 3]> = m.triangles.iter().map(|t| t.map(|v| v + n)).collect();
        m.triangles.extend(t2);
        let tris: Vec<u32> = (0..m.triangles.len() as u32).collect();
        let rect = ColumnRect { i0: -12, j0: -12, i1: 18, j1: 12 };
        let cs = ColumnSet::build(&m.positions, &m.triangles, &tris, rect, 1);
        let d = cs.defects_in(rect);
        assert!(d.overlapping > 150 && d.odd == 0, "{d:?}");
        assert_eq!(cs.defects_in(ColumnRect { i0: -12, j0: -12, i1: -5, j1: 12 }).overlapping, 0, "left of the lens");
    }

    /// Horizontal squares over column (0, 0) at the heights `z`, each facing up (`true`: a top,
    /// the solid below) or down, read one-sided.
    fn stacked(layers: &[(f64, bool)]) -> ColumnSet {
        stacked_closed(layers).one_sided()
    }

    /// [`stacked`] read as a closed surface's columns would be.
    fn stacked_closed(layers: &[(f64, bool)]) -> ColumnSet {
        let (mut pos, mut tris) = (Vec::new(), Vec::new());
        for &(z, up) in layers {
            let n = pos.len() as u32;
            pos.extend([(-2.0, -2.0), (2.0, -2.0), (2.0, 2.0), (-2.0, 2.0)].map(|(x, y)| DVec3::new(x + 0.3, y + 0.1, z)));
            let q = if up { [[0, 1, 2], [0, 2, 3]] } else { [[0, 2, 1], [0, 3, 2]] };
            tris.extend(q.map(|t| t.map(|v| v + n)));
        }
        let all: Vec<u32> = (0..tris.len() as u32).collect();
        ColumnSet::build(&pos, &tris, &all, ColumnRect { i0: -1, j0: -1, i1: 2, j1: 2 }, 1)
    }

    /// A ball reads a one-sided column from the crossings within its reach alone: two bottoms
    /// in a row (a missing wall between them) no longer make the stretch between them inside
    /// when the lower one lies beyond the reach, and a column of alternating crossings reads
    /// as its intervals there.
    #[test]
    fn near_intervals_read_the_crossings_near_the_ball() {
        let near = |cs: &ColumnSet, pz: f64, whole: bool| {
            let mut out = Vec::new();
            cs.near_intervals(0, 0, |z| (z - pz) as f32, 3.0, whole, &mut out);
            out
        };
        let missing = stacked(&[(0.0, false), (10.0, false), (20.0, true)]);
        assert_eq!(missing.intervals(0, 0), &[[0.0, 20.0]]);
        assert!(!missing.balanced(0, 0) && missing.single()[4][0].is_nan(), "read one by one");
        assert_eq!(near(&missing, 12.0, true), vec![[10.0, BIG]]);
        assert_eq!(near(&missing, 8.0, true), vec![[10.0, BIG]]);
        assert_eq!(near(&missing, 1.0, true), vec![[0.0, BIG]]);
        // No crossing within the reach: nothing, or the column's intervals that reach it.
        assert!(near(&missing, 5.0, false).is_empty());
        assert_eq!(near(&missing, 5.0, true), vec![[0.0, 20.0]]);
        let closed = stacked(&[(0.0, false), (5.0, true), (10.0, false), (20.0, true)]);
        assert!(closed.balanced(0, 0));
        assert_eq!(near(&closed, 12.0, true), vec![[10.0, BIG]]);
        assert_eq!(near(&closed, 7.5, true), vec![[-BIG, 5.0], [10.0, BIG]]);
        assert_eq!(near(&closed, 15.0, true), vec![[10.0, 20.0]]);
    }

    /// The shortcuts of the kernels read what [`ColumnSet::near_intervals`] reads: `near_one`
    /// its one interval or none (ends beyond the reach on the same side), or nothing where it
    /// reads several; `pairs` a column's two intervals.
    #[test]
    fn near_one_and_pairs_read_what_near_intervals_reads() {
        let reach = 3.0f32;
        let layers: [&[(f64, bool)]; 5] = [
            &[(0.0, false), (5.0, true), (10.0, false), (20.0, true)],
            &[(0.0, false), (2.0, true), (6.0, false), (8.0, true), (12.0, false), (13.0, true)],
            &[(0.0, false), (10.0, false), (20.0, true)],
            &[(0.0, true), (4.0, false), (5.0, false), (9.0, true), (15.0, true)],
            &[(3.0, true), (11.0, false)],
        ];
        for l in layers {
            for one_sided in [false, true] {
                let cs = if one_sided { stacked(l) } else { stacked_closed(l) };
                let iv = cs.intervals(0, 0).to_vec();
                let pair = &cs.pairs()[8..10];
                if iv.len() == 2 && cs.flags(0, 0) & TANGLED == 0 {
                    assert_eq!(pair, &iv[..]);
                } else {
                    assert!(pair[0][0].is_nan());
                }
                for step in -20..140 {
                    let pz = step as f64 * 0.25;
                    let rel = |z: f64| (z - pz) as f32;
                    let mut want = Vec::new();
                    cs.near_intervals(0, 0, rel, reach, true, &mut want);
                    let got = cs.near_one(0, 0, rel, reach);
                    let ends = |v: [f64; 2]| v.map(|e| if rel(e).abs() <= reach { e } else { (e - pz).signum() * f64::INFINITY });
                    match want.len() {
                        0 => assert_eq!(got, Some(None), "{l:?} at {pz}"),
                        1 => assert_eq!(got.flatten().map(ends), Some(ends(want[0])), "{l:?} at {pz}"),
                        _ => assert_eq!(got, None, "{l:?} at {pz}"),
                    }
                }
            }
        }
    }

    #[test]
    fn open_column_is_outside_and_counted() {
        let mut cr = vec![(0.0, 1i8), (1.0, -1), (2.0, 1)];
        let mut out = Vec::new();
        assert!(!crossings_to_intervals(&mut cr, &mut out));
        assert!(out.is_empty(), "{out:?}");
        let mut cr = vec![(3.0, -1i8), (0.0, 1), (2.0, 1), (1.0, -1)];
        out.clear();
        assert!(crossings_to_intervals(&mut cr, &mut out));
        assert_eq!(out, vec![[0.0, 1.0], [2.0, 3.0]]);
    }
}
