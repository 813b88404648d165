//! The tiled run: for each scale, plan tiles, bin, build each tile's column occupancy,
//! integrate the ball moments at the tile's own vertices and push records into the store.
//!
//! Tiles are independent and run in parallel (rayon); within a tile, vertices are visited in
//! Morton order so consecutive balls share columns in cache. Every vertex's value depends only
//! on the global grid frame, so the result does not depend on the tile size or thread count.

use crate::brick::{Binning, TilePlan};
use crate::estimate::ball_curvature;
use crate::integrate::{columns, fft, Integrator, Moments};
use crate::mesh::Mesh;
use crate::occupancy::ColumnSet;
use crate::store::{record, ResultStore, RECORD};
use glam::DVec3;
use rayon::prelude::*;
use std::time::Instant;

mod axes;
use axes::{unpermute, ColumnAxes};

/// Resolved configuration of a curvature job: radii in world units, grid step per radius.
#[derive(Clone, Debug)]
pub struct JobConfig {
    /// Kernel radii, world units.
    pub radii_world: Vec<f64>,
    /// Grid steps per radius: h = r / voxels_per_radius.
    pub voxels_per_radius: f64,
    pub integrator: Integrator,
    /// Tile core width in columns for the columns integrator (the FFT size fixes it for fft).
    pub tile_cols: i64,
}

impl JobConfig {
    /// Default tile width for the columns integrator: wide enough that the halo costs little.
    pub const DEFAULT_TILE_COLS: i64 = 192;
}

/// What a run measured, per scale.
#[derive(Clone, Debug)]
pub struct ScaleReport {
    pub radius_world: f64,
    pub h_world: f64,
    /// Radius actually used by the estimator (grid units): r/h, or r_eff for fft.
    pub radius_used_vox: f64,
    pub tiles: usize,
    pub evaluated: usize,
    /// Vertices that got no value at this scale (unreferenced or degenerate ball).
    pub nan: usize,
    /// Columns whose crossings did not balance (holes in the surface).
    pub unbalanced_columns: usize,
    /// Wall time of the scale, and of its serial set-up (grid, column axes, binning).
    pub seconds: f64,
    pub setup_seconds: f64,
}

/// Called after each finished tile with (scale index, tiles done, tiles total).
pub type Progress<'a> = &'a (dyn Fn(usize, usize, usize) + Sync);

/// Runs the job on every referenced vertex of `mesh`, returning the store and a report per scale.
pub fn run(mesh: &Mesh, cfg: &JobConfig, progress: Progress) -> (ResultStore, Vec<ScaleReport>) {
    run_at(mesh, cfg, &mesh.referenced(), progress)
}

/// Runs the job on the vertices marked in `eval` only (the others stay NaN).
pub fn run_at(mesh: &Mesh, cfg: &JobConfig, eval: &[bool], progress: Progress) -> (ResultStore, Vec<ScaleReport>) {
    let mut store = ResultStore::new(mesh.positions.len(), cfg.radii_world.len());
    let mut reports = Vec::new();
    for (s, &r) in cfg.radii_world.iter().enumerate() {
        let t0 = Instant::now();
        let h = r / cfg.voxels_per_radius;
        let (plan, kernels) = match cfg.integrator {
            Integrator::Columns => (TilePlan::new(mesh, r, h, cfg.tile_cols, 1), None),
            Integrator::Fft => {
                let k = fft::FftKernels::new(r / h);
                let tile = (k.fft.n - 2 * k.halo()) as i64;
                (TilePlan::new(mesh, r, h, tile, 3), Some(k))
            }
        };
        let grid: Vec<DVec3> = mesh.positions.par_iter().map(|p| plan.frame.to_grid(*p)).collect();
        let axes = ColumnAxes::new(mesh, &grid, cfg.integrator);
        let binning = Binning::new(&plan, mesh, &grid, eval);
        let setup_seconds = t0.elapsed().as_secs_f64();
        let done = std::sync::atomic::AtomicUsize::new(0);
        let ntiles = binning.tiles.len();
        let results: Vec<TileResult> = (0..ntiles)
            .into_par_iter()
            .map_init(
                || kernels.as_ref().map(fft::BrickWork::new),
                |work, k| {
                    let out = eval_tile(&plan, &binning, k, mesh, &axes, kernels.as_ref(), work.as_mut());
                    let d = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
                    progress(s, d, ntiles);
                    out
                },
            )
            .collect();
        let mut unbalanced = 0;
        let mut evaluated = 0;
        for (recs, ub) in &results {
            unbalanced += ub;
            evaluated += recs.len();
            for (v, rec) in recs {
                store.put(*v, s, rec);
            }
        }
        let radius_used_vox = kernels.as_ref().map_or(plan.radius_vox, |k| k.radius_eff());
        reports.push(ScaleReport { radius_world: r, h_world: h, radius_used_vox, tiles: ntiles, evaluated, nan: store.nan_count(s), unbalanced_columns: unbalanced, seconds: t0.elapsed().as_secs_f64(), setup_seconds });
    }
    (store, reports)
}

/// A tile's records (vertex id and record) and its count of unbalanced columns.
type TileResult = (Vec<(u32, [f32; RECORD])>, usize);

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

/// Evaluates one tile: returns the records of its vertices and its unbalanced column count.
fn eval_tile(plan: &TilePlan, b: &Binning, k: usize, mesh: &Mesh, axes: &ColumnAxes, kernels: Option<&fft::FftKernels>, work: Option<&mut fft::BrickWork>) -> TileResult {
    let tid = b.tiles[k];
    let grid = &axes.grids[2];
    let ext = plan.extended(tid);
    let zcols = ColumnSet::build(grid, &mesh.triangles, b.triangles(k), ext);
    let mut verts: Vec<u32> = b.vertices(k).to_vec();
    verts.sort_by_cached_key(|&v| {
        let g = grid[v as usize].max(DVec3::ZERO);
        (axes.axis[v as usize], morton(g.x as u64 >> 2, g.y as u64 >> 2, g.z as u64 >> 2))
    });
    let r = plan.radius_vox;
    let mut moments = Vec::with_capacity(verts.len());
    let r_used = match (kernels, work) {
        (Some(kern), Some(w)) => {
            let pts: Vec<DVec3> = verts.iter().map(|&v| grid[v as usize]).collect();
            moments = fft::tile_moments(kern, &zcols, &pts, w);
            kern.radius_eff()
        }
        _ => {
            for axis in 0..3 {
                let vs: Vec<u32> = verts.iter().copied().filter(|&v| axes.axis[v as usize] as usize == axis).collect();
                if vs.is_empty() {
                    continue;
                }
                let pg = &axes.grids[axis];
                let built;
                let cols = if axis == 2 {
                    &zcols
                } else {
                    built = axes::side_columns(axis, &vs, pg, &zcols, ext, r, &mesh.triangles, b.triangles(k));
                    &built
                };
                // Vertices in parallel too, so that a mesh with few tiles still uses every core;
                // the order (and so the result) is that of `vs` whatever the thread count.
                let part: Vec<Moments> = vs.par_iter().with_min_len(64).map(|&v| unpermute(&columns::corrected_ball_moments(cols, pg[v as usize], r), axis)).collect();
                moments.extend(part);
            }
            r
        }
    };
    // `moments` follows `verts` grouped by axis, the same order the sort produced.
    let recs = verts
        .iter()
        .zip(&moments)
        .filter_map(|(&v, m)| ball_curvature(m, r_used, plan.frame.h).map(|c| (v, record(&c))))
        .collect();
    (recs, zcols.unbalanced)
}

#[cfg(test)]
mod tests {
    use super::axes::{unpermute, SIGMA};
    use crate::integrate::Moments;

    #[test]
    fn unpermute_inverts_the_axis_permutations() {
        let m = Moments { v: 1.0, m1: [1.0, 2.0, 3.0], m2: [11.0, 22.0, 33.0, 12.0, 13.0, 23.0] };
        for axis in 0..3 {
            let s = SIGMA[axis];
            // Moments of the same region expressed in the permuted frame.
            let pair = |a: usize, b: usize| [[0, 3, 4], [3, 1, 5], [4, 5, 2]][a][b];
            let mut p = Moments { v: 1.0, ..Default::default() };
            for a in 0..3 {
                p.m1[a] = m.m1[s[a]];
                for b in a..3 {
                    p.m2[pair(a, b)] = m.m2[pair(s[a], s[b])];
                }
            }
            assert_eq!(unpermute(&p, axis), m, "axis {axis}");
        }
    }
}
