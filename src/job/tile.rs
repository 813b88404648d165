//! One tile's work, in three steps: [`gather`] reads the tile's local mesh from the binning (the
//! pipeline's loader thread), [`prepare`] builds its column occupancy, and [`evaluate`]
//! integrates the ball moments at the tile's own vertices (parallel over vertices, or one FFT
//! brick set per tile), computes once each further moment set the chosen estimators request
//! ([`Request`]: balls at neighbouring radii, the sphere triangulation, the mesh's patch and
//! curve), and hands each estimator its inputs (the inversions are in `estimate`). Where closed
//! pieces overlap, the vertices that are not on the union's boundary are evaluated again, each
//! on its own piece ([`own_pieces`]).
//!
//! Everything a vertex's value depends on (its grid coordinates, its column axis, the columns
//! that its ball meets) is computed in the global grid frame from the triangles in global order,
//! so the value does not depend on the tile size, the thread count or where the mesh came from.

use crate::brick::{Binning, ColumnRect, TilePlan};
use crate::estimate::{Estimator, Inputs, Request, ball_surface};
use crate::integrate::columns::{Cover, Sheet};
use crate::integrate::{Integrator, Moments, columns, fft, surface::SurfaceIndex};
use crate::mesh::MeshView;
use crate::occupancy::axes::{self, SIGMA};
use crate::occupancy::{ColumnSet, Solid};
use crate::store::schema::COVERED;
use crate::store::{RECORD, Units};
use glam::DVec3;
use rayon::prelude::*;

/// A tile's local mesh and its owned vertices in evaluation order, read from the binning.
pub struct Gathered {
    k: usize,
    owned: usize,
    ext: ColumnRect,
    core: ColumnRect,
    /// How the mesh's solid is read.
    solid: Solid,
    counts: TileCounts,
    /// Area-weighted normal of each local vertex (grid frame, not normalized).
    normal: Vec<DVec3>,
    /// Whether a mesh boundary meets the column cylinder of radius r of each local vertex, and
    /// whether it does near the tangent plane (owned vertices only; [`near_boundary`]).
    open: Vec<[bool; 2]>,
    grid: Vec<DVec3>,
    tris: Vec<[u32; 3]>,
    order: [Vec<(u32, u32)>; 3],
    /// Each local vertex's connected piece of the mesh, on a closed surface whose pieces are
    /// known (else empty).
    piece: Vec<u32>,
}

/// A tile ready to evaluate: its owned vertices in evaluation order and the occupancy their
/// balls need, in local indices.
pub struct Prepared {
    /// Index of the tile among the binning's live tiles.
    pub k: usize,
    /// Number of vertices the tile owns.
    owned: usize,
    /// Owned vertices to evaluate: (rank among the owned vertices, local id), grouped by column
    /// axis, each group in Morton order so that consecutive balls share columns in cache. Owned
    /// vertices that no triangle uses are in no group: their records stay NaN.
    order: [Vec<(u32, u32)>; 3],
    /// Area-weighted normal of each local vertex (grid frame).
    normal: Vec<DVec3>,
    /// As in [`Gathered`].
    open: Vec<[bool; 2]>,
    /// Local grid coordinates in each axis' permuted frame (only the axes in use are filled).
    grids: [Vec<DVec3>; 3],
    /// Columns along each axis in use.
    cols: [Option<ColumnSet>; 3],
    /// The local triangles (in global order, duplicates dropped), for the patch and curve
    /// estimators.
    tris: Vec<[u32; 3]>,
    /// How the mesh's solid is read.
    solid: Solid,
    /// Local vertices that lie inside another piece of a closed surface ([`buried`]); empty
    /// where no column passes through overlapping pieces.
    buried: Vec<bool>,
    /// As in [`Gathered`].
    piece: Vec<u32>,
    /// Whether every ball leaves the sheets other than its own out, as in a thin wall.
    thin: bool,
    /// The tile's extended rectangle of columns.
    ext: ColumnRect,
    counts: TileCounts,
}

impl Prepared {
    /// Whether local vertex `l` lies inside another piece ([`buried`]).
    fn buried(&self, l: u32) -> bool {
        self.buried.get(l as usize).is_some_and(|&b| b)
    }
}

/// Which owned vertices (of `order`, local ids) lie inside another piece of the surface, where
/// pieces overlap: along each of the four columns around the vertex, the winding number 1.5
/// columns below and above it is at least 1, and along one of them 2 (inside both pieces), so
/// the vertex is not on the boundary of the solid (their union). Their balls see the solid all
/// around: [`evaluate`] reads them on their own piece ([`own_pieces`]; the FFT integrator flags
/// them). (On a surface without overlaps the winding number never reaches 2;
/// four columns, because the nearest one may pass beside a sharp edge's sheet.)
fn buried(order: &[Vec<(u32, u32)>; 3], grids: &[Vec<DVec3>; 3], cols: &[Option<ColumnSet>; 3], n: usize) -> Vec<bool> {
    let mut out = vec![false; n];
    for (axis, o) in order.iter().enumerate() {
        let Some(c) = cols[axis].as_ref() else { continue };
        for &(_, l) in o {
            let g = grids[axis][l as usize];
            let (i, j) = (g.x.floor() as i64, g.y.floor() as i64);
            let w: [[i32; 2]; 4] = std::array::from_fn(|k| {
                let (ci, cj) = (i + (k & 1) as i64, j + (k >> 1) as i64);
                let (a, b) = (c.winding_above(ci, cj, g.z - 1.5), c.winding_above(ci, cj, g.z + 1.5));
                [a.min(b), a.max(b)]
            });
            out[l as usize] = w.iter().all(|w| w[0] >= 1) && w.iter().any(|w| w[1] >= 2);
        }
    }
    out
}

/// What a tile found wrong with the surface, counted where the tile owns it (its core columns,
/// the faces whose lowest vertex it owns, its vertices), so that sums do not depend on the
/// tiling. (Boundary and non-manifold edges are counted once for the mesh: `mesh::topology`.)
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct TileCounts {
    /// Core columns that cross an open surface (an odd number of crossings).
    pub unbalanced: usize,
    /// Core columns through overlapping or nested pieces of the surface.
    pub overlapping: usize,
    /// Faces with the same three vertices as an earlier face, which were ignored.
    pub duplicate_faces: usize,
    /// Owned vertices whose ball's disc the sheet through them covers less than
    /// [`crate::store::schema::COVERED`] of (first scale estimator's ball).
    pub flagged: usize,
}

impl TileCounts {
    /// The counts in a fixed order (for the journal).
    pub fn to_array(&self) -> [usize; 4] {
        [self.unbalanced, self.overlapping, self.duplicate_faces, self.flagged]
    }

    /// The counts from [`TileCounts::to_array`]'s order.
    pub fn from_array([unbalanced, overlapping, duplicate_faces, flagged]: [usize; 4]) -> TileCounts {
        TileCounts { unbalanced, overlapping, duplicate_faces, flagged }
    }
}

/// The edges of a tile's local mesh with one face (the rims of holes and open sheets), among
/// those with an end inside the tile's extended rectangle (whose faces are all in the tile).
fn boundary_edges(tris: &[[u32; 3]], inside: impl Fn(u32) -> bool) -> Vec<[u32; 2]> {
    let mut keys: Vec<u64> =
        tris.iter().flat_map(|t| (0..3).map(move |k| (t[k].min(t[(k + 1) % 3]) as u64) << 32 | t[k].max(t[(k + 1) % 3]) as u64)).collect();
    keys.sort_unstable();
    keys.chunk_by(|x, y| x == y)
        .filter(|run| run.len() == 1)
        .map(|run| [(run[0] >> 32) as u32, run[0] as u32])
        .filter(|&[a, b]| inside(a) || inside(b))
        .collect()
}

/// Whether a `boundary` edge comes within the column cylinder of radius `r` (grid units) around
/// each point (local ids, grouped by the axis its columns run along, as in `order`), and whether
/// it does so within `window` of the point's tangent plane (normal `normal`) along the axis:
/// where the columns of its ball may pass through a hole, and where the sheet through the point
/// may end inside the disc, also when the ball itself does not reach the rim (a tilted sheet
/// ending above or below it). Along x or y only edges within r + [`columns::REACH`] of the point
/// count, as every tile holds them. A hash grid of cells of size r across the axis.
fn near_boundary(
    grid: &[DVec3],
    normal: &[DVec3],
    boundary: &[[u32; 2]],
    order: &[Vec<(u32, u32)>; 3],
    r: f64,
    window: f64,
    out: &mut [[bool; 2]],
) {
    if boundary.is_empty() {
        return;
    }
    let reach = r + columns::REACH;
    for (axis, points) in order.iter().enumerate().filter(|(_, o)| !o.is_empty()) {
        let [u, v, w] = SIGMA[axis];
        let flat = |p: DVec3| glam::DVec2::new(p[u], p[v]);
        let cell = |p: glam::DVec2| (p / r).floor().as_i64vec2().to_array();
        let mut map: std::collections::HashMap<[i64; 2], Vec<usize>> = Default::default();
        for (e, &[a, b]) in boundary.iter().enumerate() {
            let (pa, pb) = (flat(grid[a as usize]), flat(grid[b as usize]));
            let (lo, hi) = (cell(pa.min(pb)), cell(pa.max(pb)));
            for y in lo[1]..=hi[1] {
                for x in lo[0]..=hi[0] {
                    map.entry([x, y]).or_default().push(e);
                }
            }
        }
        for &(_, l) in points {
            let (p3, n) = (grid[l as usize], normal[l as usize]);
            let p = flat(p3);
            let c = cell(p);
            let mut hit = [false; 2];
            for k in 0..9 {
                for &e in map.get(&[c[0] + k % 3 - 1, c[1] + k / 3 - 1]).map_or(&[][..], |v| v.as_slice()) {
                    let [a, b] = boundary[e].map(|x| grid[x as usize]);
                    let (fa, fb) = (flat(a), flat(b));
                    let t = ((p - fa).dot(fb - fa) / (fb - fa).length_squared().max(f64::MIN_POSITIVE)).clamp(0.0, 1.0);
                    let q = a + (b - a) * t - p3;
                    // Along x or y, only as far from p as every tile holds (the columns of a
                    // tile end at its halo); along z the whole column, which every tile holds.
                    if glam::DVec2::new(q[u], q[v]).length_squared() < r * r && (axis == 2 || q[w].abs() <= reach) {
                        // Height above the tangent plane along the axis (the axis is the
                        // normal's largest component, so n[w] is not small).
                        hit = [true, hit[1] || (q.dot(n) / n[w]).abs() <= window];
                    }
                }
            }
            out[l as usize] = hit;
        }
    }
}

/// What a finished tile hands to the store.
pub struct TileResult {
    /// Index of the tile among the binning's live tiles.
    pub k: usize,
    /// The stored records of the tile's owned vertices (in the binning's order), each with one
    /// record per estimator: `(rank · estimators + e) · RECORD`; NaN where there is no value.
    pub block: Vec<f32>,
    /// Records that hold a value.
    pub evaluated: usize,
    /// Defects of the surface the tile found.
    pub counts: TileCounts,
}

/// The sheet of the ball at `g` (its axis' permuted grid frame) on the columns `cols` of `axis`:
/// the tangent plane of the vertex's normal `n` (grid frame), the side of the solid, and whether
/// the ball is open. The side comes from the parity of the nearest column when it has a crossing
/// near g (robust to the faces' orientation), else from the normal and the mesh's orientation.
fn sheet(cols: &ColumnSet, axis: usize, g: DVec3, n: DVec3, [rim, open]: [bool; 2], r: f64) -> Sheet {
    let s = SIGMA[axis];
    let np = DVec3::new(n[s[0]], n[s[1]], n[s[2]]);
    let window = columns::window(r);
    let mut below = cols.orient() as f64 * np.z > 0.0;
    let (i, j) = (g.x.round() as i64, g.y.round() as i64);
    if !cols.is_delta(i, j) {
        let mut best = window;
        cols.roles(i, j, |z, top| {
            if (z - g.z).abs() < best {
                (best, below) = ((z - g.z).abs(), top);
            }
        });
    }
    let (gx, gy) = if np.z.abs() > 1e-12 { (-np.x / np.z, -np.y / np.z) } else { (0.0, 0.0) };
    Sheet { gx, gy, window, below, open, rim, thin: false, partial: axis != 2 && cols.is_delta(i, j) }
}

/// `tris` without the faces whose three vertices (in any order) an earlier face already has,
/// and the number dropped among the faces whose lowest global vertex (`global(local)`) is in
/// `owned` (ascending global ids). Two copies of a face would count the surface twice in every
/// column through it, so one copy is kept: the first in global order, which is the order of
/// `tris` in every tile.
fn drop_duplicates(tris: Vec<[u32; 3]>, global: impl Fn(u32) -> u32, owned: &[u32]) -> (Vec<[u32; 3]>, usize) {
    // Each face's sorted corners and its index, sorted: copies end up next to each other, the
    // first in global order first (min, median by xor, max).
    let mut keys: Vec<[u32; 4]> = tris
        .iter()
        .enumerate()
        .map(|(i, t)| {
            let (lo, hi) = (t[0].min(t[1]).min(t[2]), t[0].max(t[1]).max(t[2]));
            [lo, t[0] ^ t[1] ^ t[2] ^ lo ^ hi, hi, i as u32]
        })
        .collect();
    keys.sort_unstable();
    let mut drop = vec![false; tris.len()];
    let mut any = false;
    for w in keys.windows(2) {
        if w[0][..3] == w[1][..3] {
            drop[w[1][3] as usize] = true;
            any = true;
        }
    }
    if !any {
        return (tris, 0);
    }
    let counted =
        tris.iter().zip(&drop).filter(|(t, d)| **d && owned.binary_search(&t.iter().map(|&l| global(l)).min().unwrap()).is_ok()).count();
    (tris.into_iter().zip(drop).filter(|(_, d)| !d).map(|(t, _)| t).collect(), counted)
}

/// Interleaves the bits of three 21-bit integers.
fn morton(x: u64, y: u64, z: u64) -> u64 {
    fn spread(mut v: u64) -> u64 {
        v &= 0x1f_ffff;
        v = (v | v << 32) & 0x1f_0000_0000_ffff;
        v = (v | v << 16) & 0x1f_0000_ff00_00ff;
        v = (v | v << 8) & 0x100f_00f0_0f00_f00f;
        v = (v | v << 4) & 0x10c3_0c30_c30c_30c3;
        (v | v << 2) & 0x1249_2492_4924_9249
    }
    spread(x) | spread(y) << 1 | spread(z) << 2
}

/// The sorted distinct values of `ids` and, for each entry of `ids`, the index of its value
/// there: an LSD radix sort of (value, position) pairs, 11 bits per pass, as many passes as the
/// largest value needs. Linear time: the gather is the one per-triangle serial step of a tile.
fn compact(ids: &[u32]) -> (Vec<u32>, Vec<u32>) {
    const BITS: u32 = 11;
    let max = ids.iter().copied().max().unwrap_or(0);
    let passes = (32 - max.leading_zeros()).div_ceil(BITS).max(1);
    let mut a: Vec<u64> = ids.iter().enumerate().map(|(i, &v)| (v as u64) << 32 | i as u64).collect();
    let mut b = vec![0u64; a.len()];
    for pass in 0..passes {
        let shift = 32 + BITS * pass;
        let digit = |x: u64| ((x >> shift) & ((1 << BITS) - 1)) as usize;
        let mut at = [0usize; 1 << BITS];
        for &x in &a {
            at[digit(x)] += 1;
        }
        let mut sum = 0;
        for c in at.iter_mut() {
            (*c, sum) = (sum, sum + *c);
        }
        for &x in &a {
            let d = digit(x);
            b[at[d]] = x;
            at[d] += 1;
        }
        std::mem::swap(&mut a, &mut b);
    }
    let mut distinct = Vec::new();
    let mut local = vec![0u32; ids.len()];
    for &x in &a {
        let v = (x >> 32) as u32;
        if distinct.last() != Some(&v) {
            distinct.push(v);
        }
        local[(x & 0xffff_ffff) as usize] = distinct.len() as u32 - 1;
    }
    (distinct, local)
}

/// Gathers tile `k`: its local mesh, and its owned vertices grouped by column axis. This is the
/// part that reads the (possibly memory-mapped) mesh; the pipeline's loader thread runs it.
pub fn gather(plan: &TilePlan, mesh: MeshView, bin: &Binning, k: usize, integ: Integrator, solid: Solid) -> Gathered {
    let gtris = bin.triangles(k);
    let owned = bin.vertices(k);
    // Local vertex ids: the sorted distinct vertices of the tile's triangles and owned vertices.
    let mut corners: Vec<u32> = Vec::with_capacity(3 * gtris.len() + owned.len());
    for &t in gtris {
        corners.extend_from_slice(&mesh.triangles[t as usize]);
    }
    corners.extend_from_slice(owned);
    let (ids, local_of) = compact(&corners);
    drop(corners);
    let grid: Vec<DVec3> = ids.iter().map(|&v| plan.frame.to_grid(mesh.positions[v as usize])).collect();
    let tris: Vec<[u32; 3]> = local_of[..3 * gtris.len()].chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
    let owned_local = &local_of[3 * gtris.len()..];
    let (tris, duplicates) = drop_duplicates(tris, |l| ids[l as usize], owned);
    // A range map's faces turned to face its scanner.
    let tris = match solid.viewpoint {
        Some(v) => {
            let eye = plan.frame.to_grid(v);
            tris.into_iter().map(|t| Solid::facing(t, &grid, eye)).collect()
        }
        None => tris,
    };
    let ext = plan.extended(bin.tile(k));
    let in_ext = |l: u32| {
        let g = grid[l as usize];
        g.x >= ext.i0 as f64 && g.x < ext.i1 as f64 && g.y >= ext.j0 as f64 && g.y < ext.j1 as f64
    };
    // Only a surface that is not closed has rims (none on the hot path of a closed one).
    let boundary = if solid.closed { Vec::new() } else { boundary_edges(&tris, in_ext) };
    // Area-weighted normals, summed in global triangle order, choose each vertex's column axis:
    // the one closest to the normal, so that columns are never nearly tangent to the surface.
    let mut normal = vec![DVec3::ZERO; grid.len()];
    let mut used = vec![false; grid.len()];
    for t in &tris {
        let [a, b, c] = t.map(|v| grid[v as usize]);
        let f = (b - a).cross(c - a);
        for &v in t {
            normal[v as usize] += f;
            used[v as usize] = true;
        }
    }
    let mut order: [Vec<(u32, u32)>; 3] = Default::default();
    for (rank, &l) in owned_local.iter().enumerate() {
        if !used[l as usize] {
            continue;
        }
        let a = normal[l as usize].abs();
        let axis = match integ {
            Integrator::Fft => 2,
            Integrator::Columns if a.z >= a.x && a.z >= a.y => 2,
            Integrator::Columns if a.x >= a.y => 0,
            Integrator::Columns => 1,
        };
        order[axis].push((rank as u32, l));
    }
    for o in &mut order {
        o.sort_by_cached_key(|&(_, l)| {
            let g = grid[l as usize].max(DVec3::ZERO);
            morton(g.x as u64 >> 2, g.y as u64 >> 2, g.z as u64 >> 2)
        });
    }
    let mut open = vec![[false; 2]; grid.len()];
    near_boundary(&grid, &normal, &boundary, &order, plan.radius_vox, columns::window(plan.radius_vox), &mut open);
    let counts = TileCounts { duplicate_faces: duplicates, ..Default::default() };
    let piece = if solid.closed && !mesh.pieces.is_empty() { ids.iter().map(|&v| mesh.pieces[v as usize]).collect() } else { Vec::new() };
    Gathered { k, owned: owned.len(), ext, core: plan.core(bin.tile(k)), solid, counts, normal, open, grid, tris, order, piece }
}

/// Builds the occupancy a gathered tile needs: z-columns over its extended rectangle, and
/// columns along x and y for the vertices that integrate along them.
pub fn prepare(g: Gathered, plan: &TilePlan) -> Prepared {
    let Gathered { k, owned, ext, core, solid, mut counts, normal, open, grid, tris, order, piece } = g;
    let all: Vec<u32> = (0..tris.len() as u32).collect();
    // Parity holds on a closed surface only; any other is read one-sided.
    let build = if solid.closed { ColumnSet::build } else { ColumnSet::build_one_sided };
    let zcols = build(&grid, &tris, &all, ext, solid.orient);
    let defects = zcols.defects_in(core);
    (counts.unbalanced, counts.overlapping) = (defects.odd, defects.overlapping);
    // Overlaps are read as the union on a closed surface only (one-sided, each sheet is read
    // alone). A point inside two pieces lies on a z-column of the tile through both, so tiles
    // without such a column need no test.
    let overlaps = solid.closed && zcols.overlaps();
    let (grids, cols) = columns(plan, ext, grid, &tris, &all, &order, zcols);
    let buried = if overlaps { buried(&order, &grids, &cols, normal.len()) } else { Vec::new() };
    Prepared { k, owned, order, normal, open, grids, cols, tris, solid, buried, piece, thin: false, ext, counts }
}

/// The vertices marked in `redo` read on their own pieces: for each connected piece of the mesh
/// they lie on, one [`Prepared`] of those vertices (owned in the order of `each`'s ranks) over
/// the piece's faces alone, on compact vertex ids, read one-sided with the other sheets left out.
/// A tile holds every face of a piece that comes within a ball's reach of its vertices, as it
/// does every face, so the reading does not depend on the tiling.
fn own_pieces(p: &Prepared, plan: &TilePlan, redo: &[bool], mut each: impl FnMut(&[u32], Prepared)) {
    let mut todo: Vec<(u32, usize, u32, u32)> = p
        .order
        .iter()
        .enumerate()
        .flat_map(|(a, o)| o.iter().map(move |&(rank, l)| (a, rank, l)))
        .filter(|&(_, _, l)| redo[l as usize])
        .map(|(a, rank, l)| (p.piece[l as usize], a, rank, l))
        .collect();
    todo.sort_unstable();
    // The faces by piece, each piece's in the tile's (global) order.
    let mut by_piece: Vec<(u32, u32)> = p.tris.iter().enumerate().map(|(f, t)| (p.piece[t[0] as usize], f as u32)).collect();
    by_piece.sort_unstable();
    for group in todo.chunk_by(|x, y| x.0 == y.0) {
        let piece = group[0].0;
        let from = by_piece.partition_point(|&(q, _)| q < piece);
        let to = from + by_piece[from..].partition_point(|&(q, _)| q == piece);
        let faces: Vec<[u32; 3]> = by_piece[from..to].iter().map(|&(_, f)| p.tris[f as usize]).collect();
        let mut ids: Vec<u32> = faces.iter().flatten().chain(group.iter().map(|x| &x.3)).copied().collect();
        ids.sort_unstable();
        ids.dedup();
        let id = |v: u32| ids.binary_search(&v).expect("a vertex of the piece") as u32;
        let tris: Vec<[u32; 3]> = faces.iter().map(|t| t.map(id)).collect();
        let mut order: [Vec<(u32, u32)>; 3] = Default::default();
        for (i, &(_, a, _, l)) in group.iter().enumerate() {
            order[a].push((i as u32, id(l)));
        }
        let pick = |v: &[DVec3]| ids.iter().map(|&i| v[i as usize]).collect::<Vec<DVec3>>();
        let (grid, normal, open) = (pick(&p.grids[2]), pick(&p.normal), ids.iter().map(|&i| p.open[i as usize]).collect());
        let all: Vec<u32> = (0..tris.len() as u32).collect();
        let zcols = ColumnSet::build_one_sided(&grid, &tris, &all, p.ext, p.solid.orient);
        let (grids, cols) = columns(plan, p.ext, grid, &tris, &all, &order, zcols);
        let ranks: Vec<u32> = group.iter().map(|x| x.2).collect();
        let solid = Solid { closed: false, ..p.solid };
        let (buried, piece, thin, counts) = (Vec::new(), Vec::new(), true, TileCounts::default());
        each(
            &ranks,
            Prepared { k: p.k, owned: group.len(), order, normal, open, grids, cols, tris, solid, buried, piece, thin, ext: p.ext, counts },
        );
    }
}

/// The grids and columns of the axes `order` uses: the z-columns `zcols` and, built from them
/// in parallel, the columns along x and y.
fn columns(
    plan: &TilePlan,
    ext: ColumnRect,
    grid: Vec<DVec3>,
    tris: &[[u32; 3]],
    all: &[u32],
    order: &[Vec<(u32, u32)>; 3],
    zcols: ColumnSet,
) -> ([Vec<DVec3>; 3], [Option<ColumnSet>; 3]) {
    let side = |axis: usize| -> (Vec<DVec3>, Option<ColumnSet>) {
        if order[axis].is_empty() {
            return (Vec::new(), None);
        }
        let s = SIGMA[axis];
        let pg: Vec<DVec3> = grid.iter().map(|g| DVec3::new(g[s[0]], g[s[1]], g[s[2]])).collect();
        let vs: Vec<u32> = order[axis].iter().map(|&(_, l)| l).collect();
        let c = axes::side_columns(axis, &vs, &pg, &zcols, ext, plan.halo_cols, tris, all);
        (pg, Some(c))
    };
    let ((g0, c0), (g1, c1)) = rayon::join(|| side(0), || side(1));
    ([g0, g1, grid], [c0, c1, Some(zcols)])
}

/// Evaluates a prepared tile: the ball moments, the moment sets the estimators `est` request,
/// then each estimator's record, stored in `units`.
pub fn evaluate(
    p: &Prepared,
    plan: &TilePlan,
    kernels: Option<&fft::FftKernels>,
    work: Option<&mut fft::BrickWork>,
    est: &[Estimator],
    units: Units,
) -> TileResult {
    // On a closed surface (columns integrator), the vertices inside another piece where pieces
    // overlap, and those whose ball lies wholly inside the solid (no value: a face inside it),
    // are read again on their own piece: the solid has no boundary there.
    let again = kernels.is_none() && p.solid.closed && !p.piece.is_empty();
    let buried = |l: u32| p.buried(l);
    let kept;
    let order = if again && p.buried.contains(&true) {
        kept = p.order.clone().map(|mut o| {
            o.retain(|&(_, l)| !buried(l));
            o
        });
        &kept
    } else {
        &p.order
    };
    let (mut block, mut status) = evaluate_points(p, order, plan, kernels, work, est, units);
    let n = est.len() * RECORD;
    if again {
        let mut redo: Vec<bool> = (0..p.normal.len() as u32).map(buried).collect();
        for &(rank, l) in p.order.iter().flatten() {
            redo[l as usize] |= status[rank as usize] & EVALUATED == 0;
        }
        if redo.contains(&true) {
            own_pieces(p, plan, &redo, |ranks, b| {
                let (sub, sub_status) = evaluate_points(&b, &b.order, plan, None, None, est, units);
                for (i, &rank) in ranks.iter().enumerate() {
                    block[rank as usize * n..][..n].copy_from_slice(&sub[i * n..][..n]);
                    status[rank as usize] = sub_status[i];
                }
            });
        }
    }
    let evaluated = status.iter().filter(|&&s| s & EVALUATED != 0).count();
    let counts = TileCounts { flagged: status.iter().filter(|&&s| s & FLAGGED != 0).count(), ..p.counts };
    TileResult { k: p.k, block, evaluated, counts }
}

/// A point's [`evaluate_points`] status: its first estimator gave a value.
const EVALUATED: u8 = 1;
/// A point's [`evaluate_points`] status: its cover is below [`COVERED`].
const FLAGGED: u8 = 2;

/// The records of the points `order` (of `p`'s) in the tile's block, and each owned vertex's
/// status ([`EVALUATED`], [`FLAGGED`]).
fn evaluate_points(
    p: &Prepared,
    order: &[Vec<(u32, u32)>; 3],
    plan: &TilePlan,
    kernels: Option<&fft::FftKernels>,
    work: Option<&mut fft::BrickWork>,
    est: &[Estimator],
    units: Units,
) -> (Vec<f32>, Vec<u8>) {
    let r = plan.radius_vox;
    // Every point in evaluation order: (axis, rank, local id).
    let points: Vec<(usize, u32, u32)> = (0..3).flat_map(|a| order[a].iter().map(move |&(rank, l)| (a, rank, l))).collect();
    // Each point's sheet (columns integrator): the one-sided solid's boundary through it.
    let sheets: [Vec<Sheet>; 3] = std::array::from_fn(|axis| match p.cols[axis].as_ref() {
        Some(cols) if kernels.is_none() => order[axis]
            .iter()
            .map(|&(_, l)| Sheet {
                thin: p.thin,
                ..sheet(cols, axis, p.grids[axis][l as usize], p.normal[l as usize], p.open[l as usize], r)
            })
            .collect(),
        _ => Vec::new(),
    });
    // The bias-corrected ball moments of each point's one-sided solid, unpermuted, and its
    // cover, with `kernel` (columns) or the FFT bricks. A ball's value does not depend on the
    // others in its batch, so the result is that of `order` whatever the thread count.
    // `moved`: each point's ball centre relative to its vertex (grid frame), in `points` order.
    let columns_moments_at = |kernel: &columns::BallKernel, moved: Option<&[DVec3]>| -> Vec<(Moments, Cover)> {
        let mut all = Vec::with_capacity(points.len());
        for axis in 0..3 {
            let (Some(cols), g) = (p.cols[axis].as_ref(), &p.grids[axis]) else { continue };
            let z = (axis != 2).then(|| columns::ZColumns { cols: p.cols[2].as_ref().expect("z-columns"), axis });
            let s = SIGMA[axis];
            let base = all.len();
            let part: Vec<(Moments, Cover)> = order[axis]
                .par_chunks(256)
                .zip(sheets[axis].par_chunks(256))
                .enumerate()
                .flat_map_iter(|(ci, (c, sh))| {
                    let at = |i: usize| moved.map_or(DVec3::ZERO, |d| d[base + ci * 256 + i]);
                    let pts: Vec<DVec3> = c
                        .iter()
                        .enumerate()
                        .map(|(i, &(_, l))| {
                            let d = at(i);
                            g[l as usize] + DVec3::new(d[s[0]], d[s[1]], d[s[2]])
                        })
                        .collect();
                    kernel.corrected_sheets(cols, z.as_ref(), &pts, sh).into_iter().map(move |(m, cv)| (m.unpermute(axis), cv))
                })
                .collect();
            all.extend(part);
        }
        all
    };
    let columns_moments = |kernel: &columns::BallKernel| columns_moments_at(kernel, None);
    let (ball, r_used): (Vec<(Moments, [f64; 2])>, f64) = match (kernels, work) {
        (Some(kern), Some(w)) => {
            let pts: Vec<DVec3> = order[2].iter().map(|&(_, l)| p.grids[2][l as usize]).collect();
            (
                fft::tile_moments(kern, p.cols[2].as_ref().unwrap(), &pts, w).into_iter().map(|m| (m, [f64::NAN; 2])).collect(),
                kern.radius_eff(),
            )
        }
        _ => (columns_moments(&columns::BallKernel::new(r)).into_iter().map(|(m, cv)| (m, cv.shares(r))).collect(), r),
    };
    // The distinct requests of the chosen estimators, each computed once.
    let mut requests: Vec<Request> = Vec::new();
    for e in est {
        for q in e.imp().requests() {
            if !requests.contains(q) {
                requests.push(*q);
            }
        }
    }
    // Thms 5–6: the mesh's own patch and curve in the ball, exactly, at the true radius, in one
    // pass for both.
    let (want_patch, want_curve) = (requests.contains(&Request::Patch), requests.contains(&Request::Curve));
    let surface: Vec<(Moments, Moments)> = if want_patch || want_curve {
        let index = SurfaceIndex::new(&p.grids[2], &p.tris, r);
        points.par_iter().with_min_len(64).map(|&(_, _, l)| index.moments(p.grids[2][l as usize], r, want_patch, want_curve)).collect()
    } else {
        Vec::new()
    };
    // Where the moments of `Request::OnSurface` were taken, relative to each vertex.
    let mut moved = vec![DVec3::ZERO; if requests.contains(&Request::OnSurface) { points.len() } else { 0 }];
    let extra: Vec<Vec<Moments>> = requests
        .iter()
        .map(|q| match *q {
            Request::BallAt { dr_vox } => columns_moments(&columns::BallKernel::new(r + dr_vox)).into_iter().map(|(m, _)| m).collect(),
            Request::SphereTriangulation => {
                let flat: Vec<&Sheet> = sheets.iter().flatten().collect();
                points
                    .par_iter()
                    .zip(flat)
                    .with_min_len(64)
                    .map(|(&(axis, _, l), sheet)| {
                        let z = (axis != 2).then(|| columns::ZColumns { cols: p.cols[2].as_ref().expect("z-columns"), axis });
                        let cols = p.cols[axis].as_ref().expect("columns of the point's axis");
                        crate::integrate::sphere_tri::sphere_moments(cols, z.as_ref(), sheet, p.grids[axis][l as usize], r).unpermute(axis)
                    })
                    .collect()
            }
            Request::Patch => surface.iter().map(|m| m.0).collect(),
            Request::Curve => surface.iter().map(|m| m.1).collect(),
            Request::OnSurface => {
                let kernel = columns::BallKernel::new(r);
                let mut at: Vec<Moments> = ball.iter().map(|b| b.0).collect();
                for _ in 0..ball_surface::STEPS {
                    for (d, m) in moved.iter_mut().zip(&at) {
                        if let Some(step) = ball_surface::step(m, r) {
                            *d = (*d + step).clamp_length_max(ball_surface::MAX_MOVE * r);
                        }
                    }
                    at = columns_moments_at(&kernel, Some(&moved)).into_iter().map(|(m, _)| m).collect();
                }
                at
            }
        })
        .collect();
    // Which requests each estimator reads, in its order.
    let reads: Vec<Vec<usize>> =
        est.iter().map(|e| e.imp().requests().iter().map(|q| requests.iter().position(|x| x == q).unwrap()).collect()).collect();
    let ne = est.len();
    let mut block = vec![f32::NAN; p.owned * ne * RECORD];
    let mut status = vec![0u8; p.owned];
    let mut ex: Vec<&Moments> = Vec::with_capacity(4);
    for (i, (&(_, rank, l), (m, rel))) in points.iter().zip(&ball).enumerate() {
        // A vertex inside another piece is not on the solid's boundary: no part of its disc is
        // covered by the surface of the solid (where it is not read on its own piece).
        let reliability = if p.buried(l) { [0.0, rel[1]] } else { *rel };
        status[rank as usize] |= if reliability[0] < COVERED { FLAGGED } else { 0 };
        // The surface's own outward side where it is read one-sided (unit, grid frame = world
        // axes).
        let surface_out = if p.solid.closed { DVec3::ZERO } else { (p.normal[l as usize] * p.solid.orient as f64).normalize_or_zero() };
        for (e, &kind) in est.iter().enumerate() {
            ex.clear();
            ex.extend(reads[e].iter().map(|&q| &extra[q][i]));
            let inputs = Inputs {
                ball: m,
                ball_radius_vox: r_used,
                radius_vox: r,
                extra: &ex,
                surface_out,
                moved: moved.get(i).copied().unwrap_or_default(),
            };
            if let Some(c) = kind.imp().estimate(&inputs, plan.frame.h) {
                status[rank as usize] |= if e == 0 { EVALUATED } else { 0 };
                let o = (rank as usize * ne + e) * RECORD;
                block[o..o + RECORD].copy_from_slice(&units.store(kind, &c, reliability));
            }
        }
    }
    (block, status)
}

#[cfg(test)]
mod tests {
    #[test]
    fn duplicate_faces_are_dropped_once_and_counted_by_their_owner() {
        let tris = vec![[0, 1, 2], [2, 3, 0], [2, 1, 0], [0, 2, 1], [4, 5, 6]];
        let (kept, n) = super::drop_duplicates(tris.clone(), |l| l + 10, &[10, 11]);
        assert_eq!(kept, vec![[0, 1, 2], [2, 3, 0], [4, 5, 6]]);
        assert_eq!(n, 2, "both copies of face (0, 1, 2), whose lowest vertex 10 is owned");
        assert_eq!(super::drop_duplicates(tris, |l| l + 10, &[12]).1, 0, "counted by another tile");
    }

    #[test]
    fn compact_maps_every_entry_to_its_distinct_value() {
        let mut rng = crate::mesh::shapes::SplitMix(3);
        for max in [1u32, 100, 5000, u32::MAX] {
            let ids: Vec<u32> = (0..10_000).map(|_| (rng.uniform() * max as f64) as u32).collect();
            let (distinct, local) = super::compact(&ids);
            let mut want = ids.clone();
            want.sort_unstable();
            want.dedup();
            assert_eq!(distinct, want);
            assert!(ids.iter().zip(&local).all(|(&v, &l)| distinct[l as usize] == v));
        }
    }
}
