//! Columns along the other two axes: a vertex integrates along the coordinate axis closest to
//! its mesh normal, so that its columns are never nearly tangent to the surface (where the
//! column integrand has a square-root singularity inside the disc). [`SIGMA`] gives the
//! permuted frame in which that axis plays z; columns along x and y are built per tile over the
//! box of the vertices that use them, with their state at the box's start taken from the
//! complete z-columns ([`side_columns`]).

use super::{ColumnSet, Start};
use crate::brick::ColumnRect;
use glam::DVec3;

/// Cyclic permutations that bring each axis to z: coordinate a of the permuted frame is
/// coordinate `SIGMA[axis][a]` of the grid (rotations, so triangle orientation is kept).
pub const SIGMA: [[usize; 3]; 3] = [[1, 2, 0], [2, 0, 1], [0, 1, 2]];

/// Columns along x (`axis` 0) or y (1) for the vertices `vs` (in the permuted frame `pg`),
/// over their box plus `reach` and a column (`reach` the tile halo: the radius, the stencil,
/// and how far the estimators' balls move or grow, `Request::halo_vox`), clamped to the tile's
/// extended rectangle `ext` along grid x and y; the state at each column's start comes from
/// `zcols`.
#[allow(clippy::too_many_arguments)]
pub fn side_columns(
    axis: usize,
    vs: &[u32],
    pg: &[DVec3],
    zcols: &ColumnSet,
    ext: ColumnRect,
    reach: i64,
    triangles: &[[u32; 3]],
    tris: &[u32],
) -> ColumnSet {
    let (lo, hi) = vs.iter().fold((DVec3::INFINITY, DVec3::NEG_INFINITY), |(lo, hi), &v| (lo.min(pg[v as usize]), hi.max(pg[v as usize])));
    // The permuted frame's (x, y, z) are grid (y, z, x) for axis 0 and (z, x, y) for axis 1.
    let (ex, ey) = ((ext.i0, ext.i1 - 1), (ext.j0, ext.j1 - 1));
    let span = |l: f64, h: f64, clamp: Option<(i64, i64)>| {
        let (a, b) = (l.floor() as i64 - reach - 1, h.ceil() as i64 + reach + 1);
        clamp.map_or((a, b), |(c0, c1)| (a.max(c0), b.min(c1)))
    };
    let (cx, cy, along) = if axis == 0 { (Some(ey), None, ex) } else { (None, Some(ex), ey) };
    let (i0, i1) = span(lo.x, hi.x, cx);
    let (j0, j1) = span(lo.y, hi.y, cy);
    let (z0, z1) = span(lo.z, hi.z, Some(along));
    // Each column starts at the first of z0 + 1, z0, z0 − 1, … (within the tile; z0 + 1 still
    // lies below every ball) where the surface is not within 1e-6 of the start point, so that
    // the z-columns' state there is unambiguous. Where every candidate touches the surface (a
    // column running along a horizontal facet), the state just above is taken, which is what
    // the column's own upward perturbation sees.
    let zs = (z0 - 3).max(along.0);
    let rect = ColumnRect { i0, i1: i1 + 1, j0, j1: j1 + 1 };
    // Columns whose z-columns are all one-sided are read from their crossings' orientations
    // alone: their start state is not needed (nor the winding there, which only a closed
    // surface's buried vertices read).
    let one_sided = zcols.all_one_sided();
    let (nx, ny) = (rect.nx(), rect.ny());
    let untrusted = Start { at: (z0 + 1) as f64, inside: false, winding: 0, trusted: false };
    let mut starts = vec![untrusted; if one_sided { 0 } else { nx * ny }];
    if !one_sided {
        // Each z-column the starts read, swept once up the heights of the columns starting on
        // it (rather than read at each start: along x they lie a row of the z-columns apart).
        // Column (i, j) starts on z-column (c, i) at height j (axis 0) or (j, c) at height i (1).
        let (outer, heights) = if axis == 0 { (i0..i1 + 1, j0..j1 + 1) } else { (j0..j1 + 1, i0..i1 + 1) };
        let at = |o: i64, h: i64| {
            if axis == 0 { ((h - j0) as usize) * nx + (o - i0) as usize } else { ((o - j0) as usize) * nx + (h - i0) as usize }
        };
        let mut chosen = vec![false; heights.clone().count()];
        for o in outer {
            chosen.fill(false);
            for c in (zs..=z0 + 1).rev() {
                if c < z0 + 1 && !chosen.contains(&false) {
                    break;
                }
                let (x, y) = if axis == 0 { (c, o) } else { (o, c) };
                let trusted = !zcols.is_delta(x, y);
                zcols.states_above(x, y, heights.clone(), 1e-6, |h, near, inside, winding| {
                    let n = (h - heights.start) as usize;
                    // The first candidate away from the surface, else (all touching) z0 + 1.
                    if c == z0 + 1 || (!chosen[n] && !near) {
                        starts[at(o, h)] = Start { at: c as f64, inside, winding, trusted };
                    }
                    chosen[n] |= !near;
                });
            }
        }
    }
    let start = |i: i64, j: i64| if one_sided { untrusted } else { starts[(j - j0) as usize * nx + (i - i0) as usize] };
    ColumnSet::build_clipped(pg, triangles, tris, rect, (zs as f64, z1 as f64), zcols.orient(), start)
}
