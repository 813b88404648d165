//! Running curvature jobs: the parameters ([`params`]), the memory budget and plan ([`budget`],
//! [`plan`]), the tiled evaluation shared by every run ([`run_tiles`]), the in-memory run
//! ([`run`]), and the out-of-core job directory ([`dir::Job`]: [`ingest`], [`manifest`],
//! [`journal`], [`store`]).
//!
//! The tiled run of every scale is one bounded pipeline: a loader thread gathers each tile's local
//! mesh (`tile::gather`), the rayon pool builds the next tiles' occupancy (`tile::prepare`)
//! while it evaluates the current ones (`tile::evaluate`), and a writer thread hands finished
//! tiles to a sink (the in-memory store for [`run`], the shard store and journal for a job).
//! The stages are joined by bounded crossbeam channels, so at most a few tiles are in memory
//! whatever the mesh size.
//!
//! Every vertex's value depends only on the global grid frame, so the result does not depend on
//! the tile size, the thread count, the order tiles finish in, or which process ran them.

pub mod budget;
pub mod dir;
pub mod ingest;
pub mod journal;
pub mod manifest;
pub mod params;
pub mod plan;
pub mod store;
mod tile;

pub use tile::{TileCounts, TileResult};

use crate::brick::{Binning, TilePlan, mem_alloc};
use crate::estimate::{Estimator, normal_field};
use crate::integrate::{Integrator, fft};
use crate::mesh::{Mesh, MeshView};
use crate::occupancy::Solid;
use crate::occupancy::orientation::orient;
use crate::store::{RECORD, Records, ResultStore, Units};
use glam::DVec3;
use rayon::prelude::*;
use std::time::Instant;

/// Resolved configuration of a curvature job: radii in world units, grid step per radius.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct JobConfig {
    /// Kernel radii, world units.
    pub radii_world: Vec<f64>,
    /// Grid steps per radius: h = r / voxels_per_radius.
    pub voxels_per_radius: f64,
    /// The moment integrator.
    pub integrator: Integrator,
    /// Tile core width in columns for the columns integrator (the FFT size fixes it for fft).
    pub tile_cols: i64,
    /// Neighbourhoods to estimate from, each at every radius.
    #[serde(default = "ball_only")]
    pub estimators: Vec<Estimator>,
    /// Most tiles evaluated at once (0: one per thread); set from the memory budget.
    #[serde(default)]
    pub max_batch: usize,
}

fn ball_only() -> Vec<Estimator> {
    vec![Estimator::Ball]
}

impl JobConfig {
    /// A ball-neighbourhood job.
    pub fn ball(radii_world: Vec<f64>, voxels_per_radius: f64, integrator: Integrator, tile_cols: i64) -> JobConfig {
        JobConfig { radii_world, voxels_per_radius, integrator, tile_cols, estimators: ball_only(), max_batch: 0 }
    }

    /// Default tile width for the columns integrator: wide enough that the halo costs little.
    pub const DEFAULT_TILE_COLS: i64 = 192;

    /// Grid columns beyond ⌈r⌉ and the stencil that the estimators' requests need.
    pub fn request_halo(&self) -> i64 {
        self.estimators.iter().flat_map(|e| e.imp().requests()).map(|q| q.halo_vox(self.voxels_per_radius)).max().unwrap_or(0)
    }
}

/// The tiling of one scale and, for the FFT integrator, its kernels.
pub struct ScalePlan {
    /// The tiles.
    pub plan: TilePlan,
    /// The FFT kernels (fft integrator only).
    pub kernels: Option<fft::FftKernels>,
}

impl ScalePlan {
    /// Plans scale `r` (world units) of `cfg` over a mesh with bounding box `bbox`.
    pub fn new(bbox: (DVec3, DVec3), r: f64, cfg: &JobConfig) -> ScalePlan {
        let h = r / cfg.voxels_per_radius;
        match cfg.integrator {
            // The columns kernel reads one column beyond its radius, estimators may request
            // balls of larger radii (the sphere's r + ½ for eq. 22), and one-sided balls read
            // one column further along x and y (`TilePlan::widened`).
            Integrator::Columns => {
                ScalePlan { plan: TilePlan::new(bbox, r, h, cfg.tile_cols, 1 + cfg.request_halo()).widened(1), kernels: None }
            }
            Integrator::Fft => {
                let k = fft::FftKernels::new(r / h);
                let tile = (k.fft.n - 2 * k.halo()) as i64;
                ScalePlan { plan: TilePlan::new(bbox, r, h, tile, 3), kernels: Some(k) }
            }
        }
    }

    /// Radius actually used by the estimator (grid units): r/h, or r_eff for fft.
    pub fn radius_used_vox(&self) -> f64 {
        self.kernels.as_ref().map_or(self.plan.radius_vox, |k| k.radius_eff())
    }
}

/// What a run measured, per scale.
#[derive(Clone, Debug, Default)]
pub struct ScaleReport {
    /// Kernel radius, world units.
    pub radius_world: f64,
    /// Grid step, world units.
    pub h_world: f64,
    /// Radius actually used by the estimator (grid units): r/h, or r_eff for fft.
    pub radius_used_vox: f64,
    /// Live tiles.
    pub tiles: usize,
    /// Vertices that got a value from the first estimator.
    pub evaluated: usize,
    /// Vertices that got no value at this scale (unreferenced or degenerate ball).
    pub nan: usize,
    /// Tile-core columns that cross an open surface (holes).
    pub unbalanced_columns: usize,
    /// Tile-core columns through overlapping or nested pieces (read as their union).
    pub overlapping_columns: usize,
    /// Wall time of the scale, seconds: its set-up, and the tiles from their start to its last
    /// (the scales' tiles run in one pipeline).
    pub seconds: f64,
    /// Wall time of its serial set-up (plan and binning), seconds.
    pub setup_seconds: f64,
}

/// Called after each finished tile with (its scale's index, tiles done, tiles total), the
/// counts over every scale (their tiles run in one pipeline).
pub type TileProgress<'a> = &'a (dyn Fn(usize, usize, usize) + Sync);

/// Runs the tiles `todo`, (scale, index into that scale's binning's live tiles), of the
/// scales `plans` and `bins` through one loader → evaluator → writer pipeline, so that a scale's
/// first tiles overlap the last ones of the scale before; `sink` receives each finished tile
/// with its scale on the writer thread, in completion order. A sink error stops the pipeline
/// and is returned.
///
/// The loader thread only reads (gathers local meshes from the possibly mapped binning); the
/// occupancy of the next tiles is built on the rayon pool alongside the current tiles' vertices,
/// so that the cores never wait for a serial stage. Tiles alive at once: a batch (one tile per
/// thread) evaluating, one being prepared, one in the channel, and the loader's: see `budget`.
/// `solid` says how the solid is read.
#[allow(clippy::too_many_arguments)]
pub fn run_tiles<E: Send>(
    plans: &[ScalePlan],
    mesh: MeshView,
    solid: Solid,
    bins: &[Binning],
    todo: &[(usize, usize)],
    cfg: &JobConfig,
    units: Units,
    mut sink: impl FnMut(usize, TileResult) -> Result<(), E> + Send,
) -> Result<(), E> {
    let integ = cfg.integrator;
    let est = &cfg.estimators;
    // As many tiles at a time as threads. Each thread then works mostly on its own tile's
    // columns: measured on the 655k ellipsoid at r/h = 16, 2.38 s against 3.2 s with both
    // threads on one tile's vertices (the vertices are still split when a tile finishes early).
    let threads = rayon::current_num_threads();
    let batch = if cfg.max_batch > 0 { threads.min(cfg.max_batch) } else { threads };
    // The first tile's gather and occupancy cannot overlap anything: start with the smallest.
    let mut order = todo.to_vec();
    if let Some(i) = (0..order.len()).min_by_key(|&i| bins[order[i].0].triangles(order[i].1).len()) {
        let first = order.remove(i);
        order.insert(0, first);
    }
    let todo = &order;
    std::thread::scope(|sc| {
        let (gtx, grx) = crossbeam_channel::bounded(batch);
        let (rtx, rrx) = crossbeam_channel::bounded::<(usize, TileResult)>(batch);
        sc.spawn(move || {
            for &(s, k) in todo {
                if gtx.send((s, tile::gather(&plans[s].plan, mesh, &bins[s], k, integ, solid))).is_err() {
                    break;
                }
            }
        });
        let writer = sc.spawn(move || {
            for (s, r) in rrx {
                sink(s, r)?;
            }
            Ok(())
        });
        let next_batch = || -> Vec<(usize, tile::Gathered)> { grx.iter().take(batch).collect() };
        let prepare = |g: Vec<(usize, tile::Gathered)>| -> Vec<(usize, tile::Prepared)> {
            g.into_par_iter().map(|(s, g)| (s, tile::prepare(g, &plans[s].plan))).collect()
        };
        let mut cur = prepare(next_batch());
        while !cur.is_empty() {
            // The next batch is received (the loader may still be gathering it) and prepared
            // while this one is evaluated: a thread waiting for the loader leaves the evaluation
            // to the others.
            let (next, done) = rayon::join(
                || prepare(next_batch()),
                || {
                    // Each thread's FFT work space, made for the scale of its tile.
                    cur.par_iter()
                        .map_init(
                            || None::<(usize, fft::BrickWork)>,
                            |w, (s, p)| {
                                let sp = &plans[*s];
                                if w.as_ref().is_none_or(|(ws, _)| ws != s) {
                                    *w = sp.kernels.as_ref().map(|k| (*s, fft::BrickWork::new(k)));
                                }
                                (*s, tile::evaluate(p, &sp.plan, sp.kernels.as_ref(), w.as_mut().map(|(_, w)| w), est, units))
                            },
                        )
                        .collect::<Vec<_>>()
                },
            );
            if done.into_iter().any(|r| rtx.send(r).is_err()) {
                break;
            }
            cur = next;
        }
        drop(rtx);
        drop(grx);
        writer.join().expect("writer thread panicked")
    })
}

/// Runs the job on every vertex of `mesh` in memory, returning the store and a report per
/// scale. Unreferenced vertices stay NaN.
pub fn run(mesh: &Mesh, cfg: &JobConfig, progress: TileProgress) -> (ResultStore, Vec<ScaleReport>) {
    run_inner(mesh, cfg, None, progress)
}

/// Runs the job on the vertices marked in `eval` only (the others stay NaN); on every vertex
/// where `cfg` has a derived estimator (`normal-field`), whose fit reads the neighbours' records.
pub fn run_at(mesh: &Mesh, cfg: &JobConfig, eval: &[bool], progress: TileProgress) -> (ResultStore, Vec<ScaleReport>) {
    run_inner(mesh, cfg, Some(eval).filter(|_| derived_slots(cfg).is_empty()), progress)
}

fn run_inner(mesh: &Mesh, cfg: &JobConfig, eval: Option<&[bool]>, progress: TileProgress) -> (ResultStore, Vec<ScaleReport>) {
    let units = Units::of_diagonal(mesh.bbox_diagonal());
    let mut store = ResultStore::new(mesh.positions.len(), cfg.radii_world.len(), &cfg.estimators, units);
    let ne = cfg.estimators.len();
    let bbox = mesh.bbox();
    // The plans and binnings (which read no face's winding) while the faces are oriented.
    let ((topology, patches, oriented), (plans, bins, mut reports)) = rayon::join(
        || orient(mesh.view(), usize::MAX),
        || {
            let (mut plans, mut bins, mut reports) = (Vec::new(), Vec::new(), Vec::new());
            for &r in &cfg.radii_world {
                let t = Instant::now();
                let sp = ScalePlan::new(bbox, r, cfg);
                let bin = Binning::new(&sp.plan, mesh.view(), eval, &mem_alloc).expect("anonymous buffers do not fail");
                reports.push(ScaleReport {
                    radius_world: r,
                    h_world: sp.plan.frame.h,
                    radius_used_vox: sp.radius_used_vox(),
                    tiles: bin.len(),
                    setup_seconds: t.elapsed().as_secs_f64(),
                    ..Default::default()
                });
                plans.push(sp);
                bins.push(bin);
            }
            (plans, bins, reports)
        },
    );
    let turned;
    let mesh = if oriented.turned.faces == 0 {
        mesh
    } else {
        let triangles = mesh.triangles.iter().enumerate().map(|(f, &t)| oriented.apply(&patches, f, t)).collect();
        turned = Mesh { triangles, ..mesh.clone() };
        &turned
    };
    let view = MeshView { pieces: &patches.pieces, ..mesh.view() };
    let solid = Solid::new(topology.closed(), oriented.orient, mesh.viewpoint);
    let t0 = Instant::now();
    let todo: Vec<(usize, usize)> = bins.iter().enumerate().flat_map(|(s, b)| (0..b.len()).map(move |k| (s, k))).collect();
    let (mut done, total) = (0, todo.len());
    let _ = run_tiles(&plans, view, solid, &bins, &todo, cfg, units, |s, t: TileResult| -> Result<(), ()> {
        for (rank, &v) in bins[s].vertices(t.k).iter().enumerate() {
            for e in 0..ne {
                let o = (rank * ne + e) * RECORD;
                store.put(v, s * ne + e, &t.block[o..o + RECORD]);
            }
        }
        let rep = &mut reports[s];
        rep.evaluated += t.evaluated;
        rep.unbalanced_columns += t.counts.unbalanced;
        rep.overlapping_columns += t.counts.overlapping;
        done += 1;
        // From the start of the tiles to the scale's last.
        rep.seconds = rep.setup_seconds + t0.elapsed().as_secs_f64();
        progress(s, done, total);
        Ok(())
    });
    for (slot, r) in derived_slots(cfg) {
        let mut out = vec![[f32::NAN; RECORD]; store.len()];
        derive(&mesh.positions, &store, slot, r, &mut out);
        for (v, rec) in out.iter().enumerate() {
            store.put(v as u32, slot, rec);
        }
    }
    for (s, rep) in reports.iter_mut().enumerate() {
        rep.nan = store.nan_count(s * ne);
    }
    (store, reports)
}

/// The slots of `cfg` whose records come from other vertices' records once every tile is done
/// (`normal-field`), with their radius (world units).
pub fn derived_slots(cfg: &JobConfig) -> Vec<(usize, f64)> {
    let ne = cfg.estimators.len();
    cfg.radii_world
        .iter()
        .enumerate()
        .flat_map(|(s, &r)| cfg.estimators.iter().enumerate().filter(|e| e.1.imp().derived()).map(move |(e, _)| (s * ne + e, r)))
        .collect()
}

/// The records of derived slot `slot` (radius `r`, world units) into `out` (stored units, one
/// per vertex), from the tile stage's records of that slot: `normal-field`'s fit of the ball
/// normals ([`normal_field::fit`]).
pub fn derive(positions: &[DVec3], records: &dyn Records, slot: usize, r: f64, out: &mut [[f32; RECORD]]) {
    let (units, e) = (records.units(), records.estimator_of(slot));
    let sample = |v: usize| {
        let rec = records.record_f64(v, slot);
        let n = DVec3::new(rec[5], rec[6], rec[7]);
        (rec[0].is_finite() && n.is_finite() && n != DVec3::ZERO)
            .then(|| normal_field::Sample { normal: n.normalize(), reliability: [rec[11], rec[12]] })
    };
    normal_field::fit(positions, r, sample, out, |o, f| *o = f.map_or([f32::NAN; RECORD], |f| units.store(e, &f.curvature, f.reliability)));
}
