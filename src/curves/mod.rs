//! Principal curves at scale r (Section 3.2): integral curves of the principal direction fields
//! d1 (family 1) and d2 = n × d1 (family 2) at scale r, traced on the mesh.
//!
//! - **Field.** Per-vertex directions from the curvature store. Inside a triangle the corners'
//!   directions are sign-aligned with the current travel direction (a line field has no sign),
//!   interpolated barycentrically and projected onto the triangle's plane.
//! - **Integration.** RK2 (midpoint) steps of length r/8 that stay inside the current triangle:
//!   a step that would leave it is cut exactly where it crosses an edge, and the curve continues
//!   from that point in the neighbour across the edge (edge adjacency from [`Adjacency`]).
//! - **Points.** The path runs on the mesh; a point is kept every half step of it (`KEEP`) and
//!   where it leaves the surface, so that no segment has zero length and the folds of a noisy
//!   scan's facets, which the path follows, do not read as turns. A chord that turns back by
//!   more than 90° along the surface (in the tangent plane at scale r) ends the curve; one that
//!   turns back only across it is passed over for a longer one. Points stay on the mesh, or
//!   with `denoise` move onto the surface at scale r.
//! - **Stops** ([`Stop`], counted per curve end): at an umbilic, where the interpolated
//!   anisotropy r·|k1 − k2| falls below [`UMBILIC`] (the directions are then undefined:
//!   spheres, planes, noise); where a triangle's corner directions differ by more than 60°
//!   ([`SINGULAR`]) or it has no area; at a vertex without a value, or flagged (its ball's
//!   `cover` below [`Params::min_cover`]); at a boundary edge (the longest boundary loop of its
//!   piece counts as its rim, the others as holes) or a non-manifold one; when the curve closes
//!   on itself (it comes back within a step of its seed after at least two spacings), when it
//!   comes within half the spacing of another curve of its family (Jobard–Lefer's d_test), when
//!   it stalls (16 moves without progress in a row, `IDLE`), turns back, or reaches the maximum
//!   length.
//! - **Seeding** (Jobard–Lefer): each finished curve proposes seeds at one spacing on both sides,
//!   found by tracing the other family's field for that distance from every half-spacing of
//!   arc length; a seed is taken when no curve of its family is within the spacing. When no
//!   proposal is left, the mesh vertices are tried in order, so every region is covered.
//!
//! - **Parallel rounds** ([`Tracer::try_curves`]): seeds are traced several at once, and the
//!   curves are exactly those of the sequential seed order, whatever the threads. The two
//!   families, which never meet, are traced at once ([`trace_all`]): one's rounds fill the
//!   other's idle threads.
//!
//! Tracing runs over the whole (memory-mapped) mesh and the per-vertex field, which the tiled
//! job computes bit-identically whatever the tiling, so there are no seams: a curve crosses tile
//! borders like any other edge, and the curves do not depend on the tiles.

mod adjacency;

use crate::mesh::MeshView;
use crate::store::Records;
pub use adjacency::Adjacency;
use adjacency::NONE;
use glam::{DVec3, Vec3};
use rayon::prelude::*;
use rustc_hash::FxHashMap as HashMap;
use std::collections::VecDeque;

/// Anisotropy r·|k1 − k2| below which a point counts as umbilic and tracing stops.
pub const UMBILIC: f64 = 0.02;
/// Cosine of the largest angle between a triangle's corner directions that the field may turn
/// by inside it (60°); beyond it tracing stops as at an umbilic.
pub const SINGULAR: f64 = 0.5;
/// Near-developable points: |k2| ≤ DEVELOPABLE·|k1|, among the non-umbilic ones.
pub const DEVELOPABLE: f64 = 0.1;

/// Whether curvatures k1 ≥ k2 at scale r flag a near-developable point (|k2| ≤ ε|k1| with
/// ε = [`DEVELOPABLE`], and not umbilic, so that planes and spheres are not flagged).
pub fn developable(k1: f64, k2: f64, r: f64) -> bool {
    r * (k1 - k2).abs() >= UMBILIC && k2.abs() <= DEVELOPABLE * k1.abs()
}

/// Why one end of a curve stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stop {
    /// The anisotropy r·|k1 − k2| fell below [`UMBILIC`].
    Umbilic,
    /// A triangle's corner directions more than 60° apart ([`SINGULAR`]), or a triangle of no area.
    Singular,
    /// A corner without a value.
    NoValue,
    /// A corner flagged unreliable (its ball's `cover` below [`Params::min_cover`]: near a rim
    /// or a hole).
    Flagged,
    /// The outer rim of an open piece: its longest boundary loop.
    Boundary,
    /// Any other boundary loop.
    Hole,
    /// An edge of three faces or more.
    NonManifold,
    /// The curve came back to its seed.
    Closed,
    /// Within half the spacing of another curve of its family.
    Near,
    /// No progress: the field holds the point at a corner or between two faces.
    Stalled,
    /// The next chord would turn back by more than 90° along the surface.
    Reversed,
    /// The maximum length.
    Length,
}

impl Stop {
    /// Every reason, in the order the summary lists them (`s as usize` is its index).
    pub const ALL: [Stop; 12] = [
        Stop::Umbilic,
        Stop::Singular,
        Stop::NoValue,
        Stop::Flagged,
        Stop::Boundary,
        Stop::Hole,
        Stop::NonManifold,
        Stop::Closed,
        Stop::Near,
        Stop::Stalled,
        Stop::Reversed,
        Stop::Length,
    ];

    /// The name the summary uses.
    pub fn name(self) -> &'static str {
        match self {
            Stop::Umbilic => "umbilic",
            Stop::Singular => "singular",
            Stop::NoValue => "no value",
            Stop::Flagged => "flagged",
            Stop::Boundary => "boundary",
            Stop::Hole => "hole",
            Stop::NonManifold => "non-manifold edge",
            Stop::Closed => "closed",
            Stop::Near => "near another curve",
            Stop::Stalled => "stalled",
            Stop::Reversed => "reversed",
            Stop::Length => "maximum length",
        }
    }

    /// How many curve ends of `curves` stopped for each reason of [`Stop::ALL`].
    pub fn count(curves: &[Curve]) -> [usize; Stop::ALL.len()] {
        let mut n = [0; Stop::ALL.len()];
        for e in curves.iter().flat_map(|c| c.ends) {
            n[e as usize] += 1;
        }
        n
    }
}

/// Which principal direction a curve follows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Family {
    /// d1, the direction of k1.
    One,
    /// d2 = n × d1.
    Two,
}

impl Family {
    /// 1 or 2.
    pub fn index(self) -> u8 {
        match self {
            Family::One => 1,
            Family::Two => 2,
        }
    }
    fn other(self) -> Family {
        match self {
            Family::One => Family::Two,
            Family::Two => Family::One,
        }
    }
}

/// Tracing parameters, world units.
#[derive(Clone, Copy, Debug)]
pub struct Params {
    /// The scale r of the field.
    pub radius: f64,
    /// Separation distance between curves of a family.
    pub spacing: f64,
    /// Longest curve.
    pub max_length: f64,
    /// The records have offsets (`ballsurface`, `ballrobust`): place the curve points on the surface seen at scale r,
    /// x − δ·n with the vertex offsets δ (the records' fifth field) interpolated, instead of on
    /// the (noisy) mesh.
    pub denoise: bool,
    /// A curve stops at a vertex whose ball's `cover` is below this (1 traces only where the
    /// values are exact; [`crate::store::schema::COVERED`] is the flag of the curvature output).
    pub min_cover: f64,
}

/// One traced curve.
#[derive(Clone, Debug, PartialEq)]
pub struct Curve {
    /// Which field it follows.
    pub family: Family,
    /// Its points, world units.
    pub points: Vec<DVec3>,
    /// k1, k2 interpolated at each point.
    pub k: Vec<[f32; 2]>,
    /// The last point joins the first.
    pub closed: bool,
    /// Why its first and its last point end it (both [`Stop::Closed`] for a closed curve).
    pub ends: [Stop; 2],
}

impl Curve {
    /// Its length, world units (closed curves include the closing segment).
    pub fn length(&self) -> f64 {
        self.points.windows(2).map(|w| (w[1] - w[0]).length()).sum::<f64>()
            + if self.closed { (self.points[0] - *self.points.last().unwrap()).length() } else { 0.0 }
    }

    /// Largest distance of a point from the chord (first to last point) over the length: 0 for
    /// a straight curve; NaN for a closed one.
    pub fn straightness(&self) -> f64 {
        let (a, b) = (self.points[0], *self.points.last().unwrap());
        let len = self.length();
        if self.closed || len <= 0.0 {
            return f64::NAN;
        }
        let u = (b - a).normalize_or_zero();
        self.points
            .iter()
            .map(|&p| {
                let d = p - a;
                (d - u * d.dot(u)).length()
            })
            .fold(0.0, f64::max)
            / len
    }
}

/// Why a one-sided trace ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum End {
    Stop(Stop),
    /// The point budget ran out.
    Budget,
}

/// A curve keeps a point once it has run this many steps along the mesh since the last one
/// kept (and where it leaves the surface): its segments are chords of at least half a step,
/// so that the folds of a noisy scan's facets, which the path follows, do not read as turns.
const KEEP: f64 = 0.5;

/// Moves shorter than this many steps make no progress; after [`IDLE`] of them in a row the
/// curve counts as stalled.
const MIN_MOVE: f64 = 1e-3;

/// Moves without progress ([`MIN_MOVE`]) after which a curve counts as stalled.
const IDLE: usize = 16;

/// Anonymous bytes per curve point: the point, its k and triangle, and its sample, with room
/// for the vectors' growth.
pub const BYTES_PER_POINT: f64 = 192.0;

/// Anonymous bytes per vertex of the tracer's copy of the field (k1, k2, offset, n, d1, state).
pub const BYTES_PER_VERTEX: f64 = 40.0;

/// Why curves could not be traced.
#[derive(Debug, thiserror::Error)]
pub enum CurvesError {
    /// The curves would not fit the memory budget.
    #[error("{0}")]
    Memory(String),
    /// The adjacency's file in the job directory could not be made.
    #[error("the edge adjacency's file: {0}")]
    Io(#[from] std::io::Error),
}

/// A point on the mesh: triangle and position.
#[derive(Clone, Copy, Debug)]
struct Loc {
    t: u32,
    x: DVec3,
}

/// Accepted curve points of one family, bucketed by cells of the spacing.
struct Samples {
    cell: f64,
    map: HashMap<[i64; 3], Vec<DVec3>>,
}

impl Samples {
    fn new(cell: f64) -> Samples {
        Samples { cell, map: HashMap::default() }
    }
    fn key(&self, p: DVec3) -> [i64; 3] {
        (p / self.cell).floor().as_i64vec3().to_array()
    }
    fn add(&mut self, p: DVec3) {
        let k = self.key(p);
        self.map.entry(k).or_default().push(p);
    }
    /// Whether a sample lies within `d` (≤ the cell size) of `p`: only the cells that the box
    /// p ± d meets are looked at.
    fn near(&self, p: DVec3, d: f64) -> bool {
        self.near_hint(p, d, &mut None)
    }

    /// [`Samples::near`], trying `hint` first and leaving there the sample found: a run of
    /// nearby queries (the vertices of a mesh in order) mostly ends at the first try.
    fn near_hint(&self, p: DVec3, d: f64, hint: &mut Option<DVec3>) -> bool {
        if hint.is_some_and(|q| (q - p).length_squared() < d * d) {
            return true;
        }
        if self.map.is_empty() {
            return false;
        }
        let (lo, hi) = (self.key(p - DVec3::splat(d)), self.key(p + DVec3::splat(d)));
        for z in lo[2]..=hi[2] {
            for y in lo[1]..=hi[1] {
                for x in lo[0]..=hi[0] {
                    if let Some(q) = self.map.get(&[x, y, z]).and_then(|v| v.iter().find(|q| (**q - p).length_squared() < d * d)) {
                        *hint = Some(*q);
                        return true;
                    }
                }
            }
        }
        false
    }
}

/// The points a one-sided trace keeps.
struct Path {
    pts: Vec<DVec3>,
    ks: Vec<[f64; 2]>,
    tris: Vec<u32>,
    /// The last point kept (at first the start), the chord that led to it (at first the start
    /// direction), and the path length there.
    last: DVec3,
    heading: DVec3,
    at: f64,
    /// The path length between points kept ([`KEEP`] steps), and the shortest chord kept
    /// ([`MIN_MOVE`] steps: a last point closer than that is left out).
    every: f64,
    min: f64,
}

impl Path {
    /// Keeps x (in triangle t, with k and the normal n at scale r there, at path length `len`)
    /// as the next point once the path has run [`KEEP`] steps since the last one, or with `end`
    /// (where the curve leaves the surface) unless it is that point. `Err` where the chord to
    /// it turns back along the surface (in the tangent plane of n); where it turns back only
    /// across it (the folds of a noisy scan), x is passed over for a longer chord.
    fn keep(&mut self, x: DVec3, k: [f64; 2], t: u32, n: DVec3, len: f64, end: bool) -> Result<(), Stop> {
        let chord = x - self.last;
        if (!end && len - self.at < self.every) || chord.length() < self.min {
            return Ok(());
        }
        if chord.dot(self.heading) < 0.0 {
            let along = |v: DVec3| v - n * v.dot(n);
            return if along(chord).dot(along(self.heading)) < 0.0 { Err(Stop::Reversed) } else { Ok(()) };
        }
        (self.last, self.heading, self.at) = (x, chord, len);
        self.pts.push(x);
        self.ks.push(k);
        self.tris.push(t);
        Ok(())
    }
}

/// A one-sided trace: the points after the start, their k and triangles, why it ended and
/// where; the positions at which it looked for other curves (`probes`), the point count at its
/// last look at the point budget, and the boundary half-edge it left the surface by (or NONE).
struct Run {
    pts: Vec<DVec3>,
    ks: Vec<[f64; 2]>,
    tris: Vec<u32>,
    end: End,
    at: Loc,
    probes: Vec<DVec3>,
    counted: usize,
    rim: u32,
}

/// A vertex's field as the tracer reads it: k1, k2, the offset of `denoise`, the normal and d1
/// at scale r (world units, the records' `f32` values), and whether it has a value
/// ([`VertexField::state`]).
#[derive(Clone, Copy)]
struct VertexField {
    k: [f32; 2],
    offset: f32,
    n: Vec3,
    d1: Vec3,
    /// `None` when usable, else why not ([`Stop::NoValue`] or [`Stop::Flagged`]).
    state: Option<Stop>,
}

/// What tracing one seed gives: nothing (no field there, or no step), a curve with the seeds
/// it proposes, or the point budget's end.
enum Grown {
    Nothing,
    Budget,
    Curve(Box<Grew>),
}

/// A curve traced from a seed, the seeds it proposes, the positions where its traces looked
/// for other curves, and each trace's point count at its last look at the budget.
struct Grew {
    curve: Curve,
    on_mesh: Vec<DVec3>,
    /// Each with its side (0 or 1).
    proposals: Vec<(Loc, u64)>,
    probes: Vec<DVec3>,
    counted: [usize; 2],
    /// The boundary half-edge each end left the surface by (or NONE): a hole's or the rim's
    /// is told when the curve is taken.
    rims: [u32; 2],
}

/// A seed of a round: where, its vertex (for vertex seeds), its tag (the proposing curve and
/// side; unique for a vertex), and whether it is traced in parallel.
#[derive(Clone, Copy)]
struct Seed {
    at: Loc,
    vertex: Option<usize>,
    tag: u64,
    traced: bool,
}

/// The seeds of a round in order, and the positions and tags of those traced in parallel:
/// every vertex seed, and each proposal at least `apart` from every seed traced before it in
/// the round and of another tag (the proposals of one side of a curve mostly lie on one next
/// curve).
struct Round {
    seeds: Vec<Seed>,
    traced: Vec<(DVec3, u64)>,
    apart: f64,
}

impl Round {
    fn push(&mut self, at: Loc, vertex: Option<usize>, tag: u64) {
        let traced = vertex.is_some() || self.traced.iter().all(|&(q, t)| t != tag && (q - at.x).length() > self.apart);
        if traced {
            self.traced.push((at.x, tag));
        }
        self.seeds.push(Seed { at, vertex, tag, traced });
    }
}

/// A vertex's direction of one family, anisotropy, k1, k2 and normal ([`Tracer::vertex`]), or
/// why it has none.
type VertexDir = Result<(DVec3, f64, [f64; 2], DVec3), Stop>;

/// A triangle as the steps inside it read it: corners, unit normal (zero when it has no
/// area), the edges from corner 0 with their dot products and the determinant that give
/// barycentric coordinates, and each corner's field ([`Tracer::vertex`]).
struct Tri {
    t: u32,
    c: [DVec3; 3],
    n: DVec3,
    e: [DVec3; 2],
    /// e0·e0, e0·e1, e1·e1 and e0·e0 e1·e1 − (e0·e1)².
    d: [f64; 4],
    v: [VertexDir; 3],
}

impl Tri {
    /// Barycentric coordinates of `x` (in the triangle's plane).
    fn bary(&self, x: DVec3) -> [f64; 3] {
        let [d00, d01, d11, den] = self.d;
        let v2 = x - self.c[0];
        let (d20, d21) = (v2.dot(self.e[0]), v2.dot(self.e[1]));
        let (u, v) = ((d11 * d20 - d01 * d21) / den, (d00 * d21 - d01 * d20) / den);
        [1.0 - u - v, u, v]
    }
}

/// The tracer over a mesh and the curvature records of one scale.
pub struct Tracer<'a> {
    mesh: MeshView<'a>,
    adj: &'a Adjacency,
    field: Vec<VertexField>,
    p: Params,
    step: f64,
    /// Curve points that may be made in all (the memory budget).
    budget: usize,
    /// Seeds traced at once in a round (see [`Tracer::try_curves`]).
    width: usize,
}

impl<'a> Tracer<'a> {
    /// A tracer reading records from `slot` of `store` (fields k1, k2, n, d1, and `cover`),
    /// copied once ([`BYTES_PER_VERTEX`] each); rounds as wide as the threads.
    pub fn new(mesh: MeshView<'a>, adj: &'a Adjacency, store: &dyn Records, slot: usize, p: Params) -> Tracer<'a> {
        Tracer::with_field(mesh, adj, field_of(mesh, store, slot, p), p)
    }

    /// A tracer over the copy of the field `field` ([`field_of`]).
    fn with_field(mesh: MeshView<'a>, adj: &'a Adjacency, field: Vec<VertexField>, p: Params) -> Tracer<'a> {
        let width = rayon::current_num_threads();
        Tracer { mesh, adj, field, p, step: p.radius / 8.0, budget: usize::MAX, width }
    }

    /// Limits the points of all curves traced to `points` (see [`trace_all`]).
    pub fn with_point_budget(self, points: usize) -> Tracer<'a> {
        Tracer { budget: points, ..self }
    }

    /// Traces `width` seeds at once in each round (at least 1). The curves do not depend on it.
    pub fn with_round_width(self, width: usize) -> Tracer<'a> {
        Tracer { width: width.max(1), ..self }
    }

    fn corners(&self, t: u32) -> [DVec3; 3] {
        self.mesh.triangles[t as usize].map(|v| self.mesh.positions[v as usize])
    }

    /// Triangle `t` as the steps inside it read it, with its corners' fields of `family`.
    fn tri(&self, t: u32, family: Family) -> Tri {
        let c = self.corners(t);
        let (e0, e1) = (c[1] - c[0], c[2] - c[0]);
        let (d00, d01, d11) = (e0.dot(e0), e0.dot(e1), e1.dot(e1));
        Tri {
            t,
            c,
            n: e0.cross(e1).normalize_or_zero(),
            e: [e0, e1],
            d: [d00, d01, d11, d00 * d11 - d01 * d01],
            v: self.mesh.triangles[t as usize].map(|v| self.vertex(v, family)),
        }
    }

    /// Barycentric coordinates of `x` (in the triangle's plane) in triangle `t`.
    fn bary(&self, t: u32, x: DVec3) -> [f64; 3] {
        self.tri(t, Family::One).bary(x)
    }

    /// Direction of `family`, the anisotropy r|k1 − k2|, k1, k2 and the normal at scale r at
    /// vertex `v`, or why there is none there: no value, or flagged (`cover` below
    /// [`Params::min_cover`]).
    fn vertex(&self, v: u32, family: Family) -> VertexDir {
        let f = &self.field[v as usize];
        if let Some(s) = f.state {
            return Err(s);
        }
        let (n, d1) = (f.n.as_dvec3(), f.d1.as_dvec3());
        let d = if family == Family::One { d1 } else { n.cross(d1) };
        let k = [f.k[0] as f64, f.k[1] as f64];
        Ok((d, self.p.radius * (k[0] - k[1]).abs(), k, n))
    }

    /// The field at `x` in triangle `t`, sign-aligned with `reference`, with k1, k2 and the
    /// normal at scale r there, or why there is none.
    fn field(&self, tri: &Tri, x: DVec3, reference: DVec3) -> Result<(DVec3, [f64; 2], DVec3), Stop> {
        let n = tri.n;
        if n == DVec3::ZERO {
            return Err(Stop::Singular);
        }
        let b = tri.bary(x).map(|w| w.clamp(0.0, 1.0));
        let sum: f64 = b.iter().sum();
        let (mut d, mut aniso, mut k, mut nr) = (DVec3::ZERO, 0.0, [0.0; 2], DVec3::ZERO);
        let mut corner = [DVec3::ZERO; 3];
        for i in 0..3 {
            let (di, ai, ki, ni) = tri.v[i]?;
            let w = b[i] / sum;
            corner[i] = if di.dot(reference) < 0.0 { -di } else { di };
            d += w * corner[i];
            aniso += w * ai;
            k = [k[0] + w * ki[0], k[1] + w * ki[1]];
            nr += w * ni;
        }
        if aniso < UMBILIC {
            return Err(Stop::Umbilic);
        }
        // Corners more than 60° apart: the field turns within the triangle (a singularity, or
        // where the two families swap at a crease's end), so there is no curve to follow.
        if (0..3).any(|i| corner[i].dot(corner[(i + 1) % 3]) < SINGULAR) {
            return Err(Stop::Singular);
        }
        // A unit tangent of the surface at scale r (normal nr), carried onto the triangle's plane
        // along nr: the path's shadow on the smooth surface follows the field even where a noisy
        // mesh's facets are steeply tilted (an orthogonal projection onto a tilted facet turns
        // the direction within the surface). Nearly perpendicular facets fall back to it.
        let nr = nr.normalize_or_zero();
        let d = (d - nr * d.dot(nr)).normalize_or_zero();
        let along = nr.dot(n);
        let v = if along.abs() > 0.3 { d - nr * (d.dot(n) / along) } else { (d - n * d.dot(n)).normalize_or_zero() };
        if d == DVec3::ZERO || v == DVec3::ZERO || !v.is_finite() {
            return Err(Stop::Singular);
        }
        Ok((v, k, nr))
    }

    /// Where a curve point on the mesh at `x` in triangle `t` is output: `x`, or with `denoise`
    /// moved onto the surface at scale r.
    fn place(&self, t: u32, x: DVec3) -> DVec3 {
        if !self.p.denoise {
            return x;
        }
        let b = self.bary(t, x).map(|w| w.clamp(0.0, 1.0));
        let sum: f64 = b.iter().sum();
        let mut shift = DVec3::ZERO;
        for (i, &v) in self.mesh.triangles[t as usize].iter().enumerate() {
            let f = &self.field[v as usize];
            shift += b[i] / sum * f.offset as f64 * f.n.as_dvec3();
        }
        x - shift
    }

    /// The field at `x` in triangle `t` with the sign of the triangle's first corner (for a
    /// start, where there is no travel direction yet).
    fn field_at_start(&self, t: u32, x: DVec3, family: Family) -> Option<(DVec3, [f64; 2])> {
        let tri = self.tri(t, family);
        let (d0, ..) = tri.v[0].ok()?;
        self.field(&tri, x, d0).ok().map(|(v, k, _)| (v, k))
    }

    /// Traces from `start` along `family`, first direction `dir`, for at most `limit`, stopping
    /// near `samples` (when given) or when it has `left` points. Points are kept every [`KEEP`]
    /// steps of path, and the chords between them never turn back by more than 90° (the curve
    /// stops instead).
    fn trace(&self, start: Loc, dir: DVec3, family: Family, limit: f64, samples: Option<&Samples>, left: usize) -> Run {
        let mut path = Path {
            pts: Vec::new(),
            ks: Vec::new(),
            tris: Vec::new(),
            last: start.x,
            heading: dir,
            at: 0.0,
            every: KEEP * self.step,
            min: MIN_MOVE * self.step,
        };
        let mut probes = Vec::new();
        let mut counted = 0;
        let mut rim = NONE;
        let mut idle = 0;
        let (mut t, mut x, mut reference) = (start.t, start.x, dir);
        let mut tri = self.tri(t, family);
        let mut len = 0.0;
        let mut came_from = NONE;
        let h = self.step;
        let mut iterations = 0usize;
        let cap = 20 * (limit / h) as usize + 1000;
        let end = loop {
            iterations += 1;
            if len >= limit {
                break End::Stop(Stop::Length);
            }
            if iterations > cap {
                break End::Stop(Stop::Stalled);
            }
            if tri.t != t {
                tri = self.tri(t, family);
            }
            let (v1, ..) = match self.field(&tri, x, reference) {
                Ok(f) => f,
                Err(s) => break End::Stop(s),
            };
            let (v2, k, normal) = match self.field(&tri, x + 0.5 * h * v1, v1) {
                Ok(f) => f,
                Err(s) => break End::Stop(s),
            };
            let step = h.min(limit - len);
            let xn = x + step * v2;
            let (b0, bn) = (tri.bary(x), tri.bary(xn));
            // Leave through the edge whose barycentric coordinate reaches 0 first.
            let exit =
                (0..3).filter(|&i| bn[i] < 0.0).map(|i| (b0[i].max(0.0) / (b0[i].max(0.0) - bn[i]), i)).min_by(|a, b| a.0.total_cmp(&b.0));
            let moved = match exit {
                None => {
                    x = xn;
                    step
                }
                // The field, in this triangle's plane, points straight back across the edge the
                // point came in by (the two planes fold against the field): slide along it.
                Some((s, i)) if s * step < 1e-9 * h && self.adj.across(self.mesh.triangles, t, (i + 1) % 3) == came_from => {
                    let c = tri.c;
                    let (a, b) = (c[(i + 1) % 3], c[(i + 2) % 3]);
                    let e = (b - a).normalize();
                    let (dir, to) = if v2.dot(e) >= 0.0 { (e, b) } else { (-e, a) };
                    let run = step.min((to - x).length());
                    x += run * dir;
                    run
                }
                Some((s, i)) => {
                    x += s * (xn - x);
                    match self.adj.neighbour(self.mesh.triangles, t, (i + 1) % 3) {
                        Ok(next) => {
                            came_from = t;
                            t = next;
                        }
                        Err(stop) => {
                            rim = 3 * t + ((i + 1) % 3) as u32;
                            // The point where the curve leaves the surface, kept.
                            break End::Stop(path.keep(x, k, t, normal, len + s * step, true).err().unwrap_or(stop));
                        }
                    }
                    s * step
                }
            };
            if moved < MIN_MOVE * h {
                idle += 1;
                if idle > IDLE {
                    break End::Stop(Stop::Stalled);
                }
            } else {
                idle = 0;
            }
            if moved < 1e-9 * h {
                // Stuck on a corner: nudge the point a little into the current triangle.
                let c = self.corners(t);
                x += 1e-4 * ((c[0] + c[1] + c[2]) / 3.0 - x);
                continue;
            }
            len += moved;
            reference = v2;
            if let Err(stop) = path.keep(x, k, t, normal, len, false) {
                break End::Stop(stop);
            }
            if len > 2.0 * self.p.spacing && (x - start.x).length() < h.max(0.1 * self.p.spacing) {
                break End::Stop(Stop::Closed);
            }
            if let Some(s) = samples {
                probes.push(x);
                if s.near(x, 0.5 * self.p.spacing) {
                    break End::Stop(Stop::Near);
                }
            }
            counted = path.pts.len();
            if counted >= left {
                break End::Budget;
            }
        };
        Run { pts: path.pts, ks: path.ks, tris: path.tris, end, at: Loc { t, x }, probes, counted, rim }
    }

    /// The curve of `family` through `seed`, traced both ways against `samples` with at most
    /// `left` points per trace, and the seeds it proposes: at one spacing on both sides, every
    /// half spacing along it (the other family's field traced for that distance).
    fn grow(&self, seed: Loc, family: Family, samples: &Samples, left: usize) -> Grown {
        let Some((d, k0)) = self.field_at_start(seed.t, seed.x, family) else { return Grown::Nothing };
        let fwd = self.trace(seed, d, family, self.p.max_length, Some(samples), left);
        if fwd.end == End::Budget {
            return Grown::Budget;
        }
        let closed = fwd.end == End::Stop(Stop::Closed);
        let fwd_len: f64 = std::iter::once(&seed.x).chain(&fwd.pts).zip(&fwd.pts).map(|(a, b)| (*b - *a).length()).sum();
        let back = if closed {
            Run {
                pts: Vec::new(),
                ks: Vec::new(),
                tris: Vec::new(),
                end: End::Stop(Stop::Closed),
                at: seed,
                probes: Vec::new(),
                counted: 0,
                rim: NONE,
            }
        } else {
            // Backwards from the first step actually taken, so that the curve does not turn
            // back at its seed either.
            let back_dir = fwd.pts.first().map_or(-d, |&f| seed.x - f);
            self.trace(seed, back_dir, family, self.p.max_length - fwd_len, Some(samples), left)
        };
        if back.end == End::Budget {
            return Grown::Budget;
        }
        if fwd.pts.is_empty() && back.pts.is_empty() {
            return Grown::Nothing;
        }
        let mut on_mesh: Vec<DVec3> = back.pts.iter().rev().copied().collect();
        let mut k: Vec<[f64; 2]> = back.ks.iter().rev().copied().collect();
        let mut tris: Vec<u32> = back.tris.iter().rev().copied().collect();
        on_mesh.push(seed.x);
        k.push(k0);
        tris.push(seed.t);
        on_mesh.extend(&fwd.pts);
        k.extend(&fwd.ks);
        tris.extend(&fwd.tris);
        if closed {
            // The last point is within a step of the seed: the loop closes there.
            on_mesh.pop();
            k.pop();
            tris.pop();
        }
        let points: Vec<DVec3> = on_mesh.iter().zip(&tris).map(|(&x, &t)| self.place(t, x)).collect();
        let stop = |e: End| if let End::Stop(s) = e { s } else { unreachable!("the budget returns above") };
        let ends = [stop(back.end), stop(fwd.end)];
        let curve = Curve { family, points, k: k.iter().map(|k| [k[0] as f32, k[1] as f32]).collect(), closed, ends };
        let mut since = f64::INFINITY;
        let from: Vec<usize> = (0..on_mesh.len())
            .filter(|&i| {
                if i > 0 {
                    since += (on_mesh[i] - on_mesh[i - 1]).length();
                }
                let due = since >= 0.5 * self.p.spacing;
                if due {
                    since = 0.0;
                }
                due
            })
            .collect();
        // Traced in parallel (most of the tracing's work), collected in order.
        let proposals: Vec<(Loc, u64)> = from
            .par_iter()
            .flat_map_iter(|&i| {
                let at = Loc { t: tris[i], x: on_mesh[i] };
                let Some((o, _)) = self.field_at_start(at.t, at.x, family.other()) else { return Vec::new() };
                // The side: left or right of the curve's direction on the triangle's face.
                let [a, b, c] = self.corners(at.t);
                let along = on_mesh[(i + 1).min(on_mesh.len() - 1)] - on_mesh[i.saturating_sub(1)];
                let left = (b - a).cross(c - a).cross(along);
                [o, -o]
                    .into_iter()
                    .filter_map(|dir| {
                        let run = self.trace(at, dir, family.other(), self.p.spacing, None, usize::MAX);
                        (run.end == End::Stop(Stop::Length)).then_some((run.at, (dir.dot(left) < 0.0) as u64))
                    })
                    .collect()
            })
            .collect();
        let mut probes = back.probes;
        probes.extend(fwd.probes);
        Grown::Curve(Box::new(Grew { curve, on_mesh, proposals, probes, counted: [fwd.counted, back.counted], rims: [back.rim, fwd.rim] }))
    }

    /// Traces every curve of `family` (Jobard–Lefer seeding, see the module doc); `progress`
    /// gets (vertices tried as seeds, vertices) now and then. Stops early, with what it has,
    /// when the point budget runs out.
    pub fn curves(&self, family: Family, progress: &dyn Fn(u64, u64)) -> Vec<Curve> {
        self.try_curves(family, progress).unwrap_or_else(|(c, _)| c)
    }

    /// [`Tracer::curves`], or the curves so far and the error when the point budget ran out.
    ///
    /// The seeds are taken in a fixed order (the proposals first in, first out, then the mesh
    /// vertices in order), each tried against the curves accepted before it. To trace in
    /// parallel and still give exactly that sequence, the seeds are traced in rounds: up to
    /// [`Tracer::with_round_width`] seeds from the front of the order, at least 1.5 spacings
    /// apart, are traced at once against the curves accepted before the round, then taken in
    /// order. A seed is taken as traced when its curve never came within reach of the round's
    /// curves accepted before it (none of the positions where its traces looked for other
    /// curves is within half the spacing of them), so that tracing it after them would have
    /// given the same curve; the round ends at the first seed that cannot be decided so (it
    /// leads the next round), and at an accepted vertex seed (its proposals come next).
    #[allow(clippy::type_complexity)]
    pub fn try_curves(&self, family: Family, progress: &dyn Fn(u64, u64)) -> Result<Vec<Curve>, (Vec<Curve>, CurvesError)> {
        let sp = self.p.spacing;
        let mut samples = Samples::new(sp);
        let mut out = Vec::new();
        // Proposals with a tag: the proposing curve's number and side.
        let mut queue: VecDeque<(Loc, u64)> = VecDeque::new();
        // Vertices not yet tried, and vertices found free of curves but not yet taken.
        let mut next_vertex = 0usize;
        let mut free: VecDeque<usize> = VecDeque::new();
        let mut left = self.budget;
        let n = self.mesh.positions.len();
        loop {
            // The round: seeds in order, the ones to trace marked. A seed within 0.9 spacings
            // of an accepted curve is dropped (0.9: a proposal one spacing away along the
            // surface is a little closer in space).
            let mut round = Round { seeds: Vec::new(), traced: Vec::new(), apart: 1.5 * sp };
            if !queue.is_empty() {
                let mut looked = 0;
                while round.traced.len() < self.width && looked < 256 * self.width {
                    let Some((seed, tag)) = queue.pop_front() else { break };
                    looked += 1;
                    if !samples.near(seed.x, 0.9 * sp) {
                        round.push(seed, None, tag);
                    }
                }
            } else {
                // The next vertices with a triangle, tried as seeds: found free in parallel
                // chunks, and tried again when taken (the samples only grow).
                while round.traced.len() < self.width {
                    if free.is_empty() {
                        if next_vertex == n {
                            break;
                        }
                        let end = (next_vertex + (1 << 14)).min(n);
                        free.extend(
                            (next_vertex..end)
                                .into_par_iter()
                                .with_min_len(256)
                                .map_init(
                                    || None,
                                    |hint, v| {
                                        let p = self.mesh.positions[v];
                                        (self.adj.incident(v).is_some() && !samples.near_hint(p, 0.9 * sp, hint)).then_some(v)
                                    },
                                )
                                .flatten()
                                .collect::<Vec<usize>>(),
                        );
                        if next_vertex >> 16 != end >> 16 || end == n {
                            progress(end as u64, n as u64);
                        }
                        next_vertex = end;
                        continue;
                    }
                    let v = free.pop_front().expect("not empty");
                    if !samples.near(self.mesh.positions[v], 0.9 * sp) {
                        let t = self.adj.incident(v).expect("free vertices have a triangle");
                        round.push(Loc { t, x: self.mesh.positions[v] }, Some(v), u64::MAX - v as u64);
                    }
                }
                if round.seeds.is_empty() {
                    break;
                }
            }
            let grown: Vec<Option<Grown>> =
                round.seeds.par_iter().map(|s| s.traced.then(|| self.grow(s.at, family, &samples, left))).collect();
            // Taken in order against the round's accepted curves.
            let mut fresh = Samples::new(sp);
            let mut taken = 0;
            for (seed, g) in round.seeds.iter().zip(grown) {
                if fresh.near(seed.at.x, 0.9 * sp) {
                    taken += 1;
                    continue;
                }
                // A seed left out of the parallel tracing is traced now, against every curve so far.
                let inline = g.is_none();
                let g = match g.unwrap_or_else(|| self.grow(seed.at, family, &samples, left)) {
                    Grown::Budget => return Err((out, self.budget_error())),
                    Grown::Nothing => {
                        taken += 1;
                        continue;
                    }
                    Grown::Curve(g) => g,
                };
                if g.counted.iter().any(|&c| c >= left) {
                    return Err((out, self.budget_error()));
                }
                if !inline && g.probes.iter().any(|&p| fresh.near(p, 0.5 * sp)) {
                    break;
                }
                taken += 1;
                for &p in &g.on_mesh {
                    fresh.add(p);
                    samples.add(p);
                }
                left = left.saturating_sub(g.on_mesh.len());
                let number = (out.len() as u64) << 1;
                queue.extend(g.proposals.into_iter().map(|(l, side)| (l, number | side)));
                let mut curve = g.curve;
                for (end, h) in curve.ends.iter_mut().zip(g.rims) {
                    if *end == Stop::Boundary && self.adj.is_hole(self.mesh, h) {
                        *end = Stop::Hole;
                    }
                }
                out.push(curve);
                if seed.vertex.is_some() {
                    break;
                }
            }
            // The seeds not taken lead the next round.
            let rest = &round.seeds[taken..];
            for seed in rest.iter().rev() {
                match seed.vertex {
                    Some(v) => free.push_front(v),
                    None => queue.push_front((seed.at, seed.tag)),
                }
            }
        }
        Ok(out)
    }

    fn budget_error(&self) -> CurvesError {
        CurvesError::Memory(format!(
            "the curves reached the memory budget's limit on curve points; give a larger --spacing (now {}), a smaller --max-length (now {}) or a larger --memory",
            self.p.spacing, self.p.max_length
        ))
    }
}

/// Traces the `families` over `mesh` with the records of `slot` of `store`, within `memory`
/// bytes, half of which go to the edge adjacency ([`Adjacency::bytes`]), the tracer's copy of
/// the field ([`BYTES_PER_VERTEX`]) and the curve points: refused up front when the adjacency
/// would not fit while built, or the surface area at this spacing would need more points than
/// fit beside them ([`BYTES_PER_POINT`] each, one curve per spacing across the surface, a point
/// per step of r/8), and stopped with an error should the curves grow past it anyway. The
/// adjacency's neighbours go to a buffer from `alloc` when given (a mapped file of the job
/// directory), else to anonymous memory. A curve is at most twice the area over the spacing
/// long: longer, it must have come back within the spacing of itself (`p.max_length` is
/// lowered to that; the returned parameters say so). The families are traced at once (their
/// curves never meet), and returned in the order of `families`.
#[allow(clippy::too_many_arguments)]
pub fn trace_all(
    mesh: MeshView,
    store: &dyn Records,
    slot: usize,
    p: Params,
    families: &[Family],
    memory: u64,
    alloc: Option<crate::brick::Alloc>,
    progress: &dyn crate::progress::Progress,
) -> Result<(Vec<Curve>, Params), CurvesError> {
    let area = mesh.area();
    let p = Params { max_length: p.max_length.min(2.0 * area / p.spacing), ..p };
    let (peak, kept) = bytes(mesh.triangles.len(), mesh.positions.len(), alloc.is_some());
    let half = memory as f64 / 2.0;
    if peak > half {
        return Err(CurvesError::Memory(format!(
            "the edge adjacency of {} triangles needs {:.0} MiB while it is built, beyond half the memory budget of {} MiB; give a larger --memory",
            mesh.triangles.len(),
            peak / 1048576.0,
            memory >> 20
        )));
    }
    let want = families.len() as f64 * area / p.spacing.max(f64::MIN_POSITIVE) / (p.radius / 8.0);
    let budget = ((half - kept) / BYTES_PER_POINT).max(1e4);
    if want > budget {
        return Err(CurvesError::Memory(format!(
            "at spacing {} the curves would have about {:.3e} points ({:.0} MiB), beyond the memory budget of {} MiB; give a larger --spacing or --memory",
            p.spacing,
            want,
            want * BYTES_PER_POINT / 1048576.0,
            memory >> 20
        )));
    }
    // The adjacency (whose scatter does not scale with threads) built beside the field's copy.
    let (adj, field) = rayon::join(
        || match alloc {
            Some(a) => Adjacency::new_in(mesh, a),
            None => Ok(Adjacency::new(mesh)),
        },
        || field_of(mesh, store, slot, p),
    );
    let adj = adj?;
    let tracer = Tracer::with_field(mesh, &adj, field, p).with_point_budget(budget as usize);
    let n = mesh.positions.len() as u64;
    // The families at once (their curves never meet), kept in order.
    let traced: Vec<Result<Vec<Curve>, CurvesError>> = families
        .par_iter()
        .with_max_len(1)
        .map(|&f| {
            let stage = if f == Family::One { crate::progress::Stage::Curves1 } else { crate::progress::Stage::Curves2 };
            let curves = tracer.try_curves(f, &|d, t| progress.report(stage, d, t)).map_err(|(_, e)| e)?;
            progress.report(stage, n, n);
            Ok(curves)
        })
        .collect();
    let mut all = Vec::new();
    for t in traced {
        all.extend(t?);
    }
    Ok((all, p))
}

/// The tracer's copy of the field: each vertex's record from `slot` of `store` (fields k1, k2,
/// n, d1 and `cover`), [`BYTES_PER_VERTEX`] each.
fn field_of(mesh: MeshView, store: &dyn Records, slot: usize, p: Params) -> Vec<VertexField> {
    (0..mesh.positions.len())
        .into_par_iter()
        .map(|v| {
            let rec = store.record(v, slot);
            // k1, k2, H, K, the fifth field (the offset of `denoise`), n, d1, cover; records
            // without a cover (NaN) are not flagged.
            let state = if rec[..11].iter().any(|x| x.is_nan()) {
                Some(Stop::NoValue)
            } else if (rec[11] as f64) < p.min_cover {
                Some(Stop::Flagged)
            } else {
                None
            };
            VertexField {
                k: [rec[0], rec[1]],
                offset: rec[4],
                n: Vec3::new(rec[5], rec[6], rec[7]),
                d1: Vec3::new(rec[8], rec[9], rec[10]),
                state,
            }
        })
        .collect()
}

/// Anonymous bytes of tracing over `triangles` triangles and `vertices` vertices before the
/// curve points, while the adjacency is built (beside the tracer's copy of the field) and once
/// it is ([`Adjacency::bytes`], its neighbours `mapped` or not), with the field.
pub fn bytes(triangles: usize, vertices: usize, mapped: bool) -> (f64, f64) {
    let (peak, kept) = Adjacency::bytes(triangles, vertices, mapped);
    let field = BYTES_PER_VERTEX * vertices as f64;
    (peak + field, kept + field)
}

#[cfg(test)]
mod tests {
    use super::Stop;

    /// [`Stop::count`] indexes by the discriminant: [`Stop::ALL`] must list the reasons in order.
    #[test]
    fn stops_are_listed_in_order() {
        assert!(Stop::ALL.iter().enumerate().all(|(i, &s)| s as usize == i));
    }

    /// The tracer's copy of a vertex's field is as large as [`super::BYTES_PER_VERTEX`] says.
    #[test]
    fn the_field_copy_is_as_large_as_counted() {
        assert_eq!(std::mem::size_of::<super::VertexField>() as f64, super::BYTES_PER_VERTEX);
    }
}
