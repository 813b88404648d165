//! One tile's work, in three steps: [`gather`] reads the tile's local mesh from the binning (the
//! pipeline's loader thread), [`prepare`] builds its column occupancy, and [`evaluate`]
//! integrates the moments at the tile's own vertices (parallel over vertices, or one FFT brick
//! set per tile), clips the tile's triangles for the patch and curve neighbourhoods, and turns
//! them into records (eqs. 3, 22, 27, 28 and Thms 4–6 in `estimate`).
//!
//! Everything a vertex's value depends on (its grid coordinates, its column axis, the columns
//! that its ball meets) is computed in the global grid frame from the triangles in global order,
//! so the value does not depend on the tile size, the thread count or where the mesh came from.

use super::axes::{self, unpermute, SIGMA};
use crate::brick::{Binning, ColumnRect, TilePlan};
use crate::estimate::{ball_curvature, ball_robust_curvature, sphere_curvature, surface_curvature, Estimator, SurfaceKind};
use crate::integrate::{columns, fft, surface::SurfaceIndex, Integrator, Moments};
use crate::mesh::MeshView;
use crate::occupancy::ColumnSet;
use crate::store::{record, RECORD};
use glam::DVec3;
use rayon::prelude::*;

/// A tile's local mesh and its owned vertices in evaluation order, read from the binning.
pub struct Gathered {
    k: usize,
    ext: ColumnRect,
    grid: Vec<DVec3>,
    tris: Vec<[u32; 3]>,
    order: [Vec<(u32, u32)>; 3],
    unused: Vec<u32>,
}

/// A tile ready to evaluate: its owned vertices in evaluation order and the occupancy their
/// balls need, in local indices.
pub struct Prepared {
    /// Index of the tile among the binning's live tiles.
    pub k: usize,
    /// Owned vertices to evaluate: (global id, local id), grouped by column axis, each group in
    /// Morton order so that consecutive balls share columns in cache.
    order: [Vec<(u32, u32)>; 3],
    /// Owned vertices that no triangle uses: they get NaN records.
    unused: Vec<u32>,
    /// Local grid coordinates in each axis' permuted frame (only the axes in use are filled).
    grids: [Vec<DVec3>; 3],
    /// Columns along each axis in use.
    cols: [Option<ColumnSet>; 3],
    /// The local triangles (in global order), for the patch and curve estimators.
    tris: Vec<[u32; 3]>,
    unbalanced: usize,
}

/// What a finished tile hands to the store.
pub struct TileResult {
    pub k: usize,
    /// One record per owned vertex and estimator (NaN where there is no value): global id,
    /// index into the job's estimators, record.
    pub recs: Vec<(u32, u8, [f32; RECORD])>,
    /// Records that hold a value.
    pub evaluated: usize,
    /// Columns whose crossings did not balance (holes in the surface).
    pub unbalanced: usize,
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
pub fn gather(plan: &TilePlan, mesh: MeshView, bin: &Binning, k: usize, integ: Integrator) -> Gathered {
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
    let mut unused = Vec::new();
    for (&v, &l) in owned.iter().zip(owned_local) {
        if !used[l as usize] {
            unused.push(v);
            continue;
        }
        let a = normal[l as usize].abs();
        let axis = match integ {
            Integrator::Fft => 2,
            Integrator::Columns if a.z >= a.x && a.z >= a.y => 2,
            Integrator::Columns if a.x >= a.y => 0,
            Integrator::Columns => 1,
        };
        order[axis].push((v, l));
    }
    for o in &mut order {
        o.sort_by_cached_key(|&(_, l)| {
            let g = grid[l as usize].max(DVec3::ZERO);
            morton(g.x as u64 >> 2, g.y as u64 >> 2, g.z as u64 >> 2)
        });
    }
    Gathered { k, ext: plan.extended(bin.tile(k)), grid, tris, order, unused }
}

/// Builds the occupancy a gathered tile needs: z-columns over its extended rectangle, and
/// columns along x and y for the vertices that integrate along them.
pub fn prepare(g: Gathered, plan: &TilePlan) -> Prepared {
    let Gathered { k, ext, grid, tris, order, unused } = g;
    let all: Vec<u32> = (0..tris.len() as u32).collect();
    let zcols = ColumnSet::build(&grid, &tris, &all, ext);
    let unbalanced = zcols.unbalanced;
    // The two side frames are independent: built in parallel.
    let side = |axis: usize| -> (Vec<DVec3>, Option<ColumnSet>) {
        if order[axis].is_empty() {
            return (Vec::new(), None);
        }
        let s = SIGMA[axis];
        let pg: Vec<DVec3> = grid.iter().map(|g| DVec3::new(g[s[0]], g[s[1]], g[s[2]])).collect();
        let vs: Vec<u32> = order[axis].iter().map(|&(_, l)| l).collect();
        let c = axes::side_columns(axis, &vs, &pg, &zcols, ext, plan.radius_vox, &tris, &all);
        (pg, Some(c))
    };
    let ((g0, c0), (g1, c1)) = rayon::join(|| side(0), || side(1));
    let mut grids = [g0, g1, Vec::new()];
    let mut cols = [c0, c1, None];
    grids[2] = grid;
    cols[2] = Some(zcols);
    Prepared { k, order, unused, grids, cols, tris, unbalanced }
}

/// Half-width, in grid steps, of the central difference in r that gives the sphere
/// neighbourhood's moments from the ball's (eq. 22). Its O(δ²) error is below the grid's.
pub const SPHERE_DR: f64 = 0.5;

/// Evaluates a prepared tile: moments, then curvature records for each estimator.
pub fn evaluate(p: &Prepared, plan: &TilePlan, kernels: Option<&fft::FftKernels>, work: Option<&mut fft::BrickWork>, est: &[Estimator]) -> TileResult {
    let r = plan.radius_vox;
    let mut sphere = Vec::new();
    let mut sphere_tri = Vec::new();
    let (moments, r_used): (Vec<Moments>, f64) = match (kernels, work) {
        (Some(kern), Some(w)) => {
            let pts: Vec<DVec3> = p.order[2].iter().map(|&(_, l)| p.grids[2][l as usize]).collect();
            (fft::tile_moments(kern, p.cols[2].as_ref().unwrap(), &pts, w), kern.radius_eff())
        }
        _ => {
            let mut all = Vec::with_capacity(p.order.iter().map(Vec::len).sum());
            // Each ball's value is independent of the others in its batch, so the result is
            // that of `order` whatever the thread count.
            let kernel = columns::BallKernel::new(r);
            let d = SPHERE_DR;
            let sphere_kernels = est.contains(&Estimator::Sphere).then(|| (columns::BallKernel::new(r + d), columns::BallKernel::new(r - d)));
            for axis in 0..3 {
                let (Some(cols), g) = (p.cols[axis].as_ref(), &p.grids[axis]) else { continue };
                let chunks = || p.order[axis].par_chunks(256).map(|c| c.iter().map(|&(_, l)| g[l as usize]).collect::<Vec<DVec3>>());
                let part: Vec<Moments> = chunks().flat_map_iter(|pts| kernel.corrected(cols, &pts).into_iter().map(|m| unpermute(&m, axis))).collect();
                all.extend(part);
                if let Some((hi, lo)) = &sphere_kernels {
                    // eq. (22): the sphere's moments are the r-derivative of the ball's.
                    let sph: Vec<Moments> = chunks()
                        .flat_map_iter(|pts| {
                            let (h, l) = (hi.corrected(cols, &pts), lo.corrected(cols, &pts));
                            h.into_iter().zip(l).map(|(h, l)| unpermute(&Moments::default().add_scaled(&h.add_scaled(&l, -1.0), 0.5 / d), axis)).collect::<Vec<_>>()
                        })
                        .collect();
                    sphere.extend(sph);
                }
                if est.contains(&Estimator::SphereTri) {
                    let sph: Vec<Moments> = p.order[axis].par_iter().with_min_len(64).map(|&(_, l)| unpermute(&crate::integrate::sphere_tri::sphere_moments(cols, g[l as usize], r), axis)).collect();
                    sphere_tri.extend(sph);
                }
            }
            (all, r)
        }
    };
    // Thms 5–6: the mesh's own patch and curve in the ball, exactly, at the true radius.
    let (want_patch, want_curve) = (est.contains(&Estimator::Patch), est.contains(&Estimator::Curve));
    let surface: Vec<(Moments, Moments)> = if want_patch || want_curve {
        let index = SurfaceIndex::new(&p.grids[2], &p.tris, r);
        let pts: Vec<u32> = p.order.iter().flatten().map(|&(_, l)| l).collect();
        pts.par_iter().with_min_len(64).map(|&l| index.moments(p.grids[2][l as usize], r, want_patch, want_curve)).collect()
    } else {
        Vec::new()
    };
    let mut recs = Vec::with_capacity((moments.len() + p.unused.len()) * est.len());
    let mut evaluated = 0;
    let rec = |c: Option<crate::estimate::BallCurvature>| c.map_or([f32::NAN; RECORD], |c| record(&c));
    for (i, (&(v, _), m)) in p.order.iter().flatten().zip(&moments).enumerate() {
        for (e, &kind) in est.iter().enumerate() {
            let c = match kind {
                Estimator::Ball => ball_curvature(m, r_used, plan.frame.h),
                Estimator::BallRobust => ball_robust_curvature(m, r_used, plan.frame.h),
                Estimator::Sphere => sphere.get(i).and_then(|ms| sphere_curvature(ms, r_used, plan.frame.h)),
                Estimator::SphereTri => sphere_tri.get(i).and_then(|ms| sphere_curvature(ms, r_used, plan.frame.h)),
                // The ball's barycenter lies inside D: p − s points out whatever the curvature.
                Estimator::Patch => surface_curvature(SurfaceKind::Patch, &surface[i].0, -m.first(), r, plan.frame.h),
                Estimator::Curve => surface_curvature(SurfaceKind::Curve, &surface[i].1, -m.first(), r, plan.frame.h),
            };
            evaluated += (e == 0 && c.is_some()) as usize;
            recs.push((v, e as u8, rec(c)));
        }
    }
    for &v in &p.unused {
        recs.extend((0..est.len()).map(|e| (v, e as u8, [f32::NAN; RECORD])));
    }
    TileResult { k: p.k, recs, evaluated, unbalanced: p.unbalanced }
}

#[cfg(test)]
mod tests {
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
