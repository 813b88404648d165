//! The plan of a job without running it (`iicurv curvature --plan`): one read of the input,
//! then the grid, tiles, halo, bytes per stage and a time estimate, as plain data ([`Plan`])
//! printed by its `Display`.

use super::budget::{self, MeshSize};
use super::dir::JobOptions;
use super::params::Params;
use super::{JobConfig, ScalePlan};
use crate::integrate::Integrator;
use crate::mesh::MeshView;
use crate::mesh::topology::Topology;
use crate::mesh::{MeshError, MeshSink};
use crate::occupancy::orientation::{Turned, orient};
use crate::store::RECORD;
use glam::DVec3;
use std::path::{Path, PathBuf};

/// One scale of a plan.
#[derive(Clone, Debug, PartialEq)]
pub struct ScaleLine {
    /// Kernel radius, world units.
    pub radius_world: f64,
    /// Grid step, world units.
    pub h_world: f64,
    /// Tiles along x and y.
    pub tiles: (i64, i64),
    /// Tile width in columns.
    pub tile_cols: i64,
    /// Halo in columns.
    pub halo_cols: i64,
    /// Estimated anonymous bytes of one tile.
    pub tile_bytes: f64,
}

/// A job's plan (see the module doc).
#[derive(Clone, Debug, PartialEq)]
pub struct Plan {
    /// The input.
    pub input: PathBuf,
    /// Vertices, triangles and polygons of the input.
    pub counts: (usize, usize, usize),
    /// The surface's topology and the faces the run would turn (`None` when the mesh does not
    /// fit in half the budget: the run counts them).
    pub surface: Option<(Topology, Turned)>,
    /// The scanner's viewpoint (`--viewpoint`'s, else the input's `camera` element's), and
    /// whether `--viewpoint` gave it.
    pub viewpoint: Option<(DVec3, bool)>,
    /// Diagonal of the vertices' bounding box, world units.
    pub diagonal: f64,
    /// Memory budget, bytes.
    pub memory: u64,
    /// Worker threads.
    pub threads: usize,
    /// The configuration the run would use.
    pub config: JobConfig,
    /// Each scale.
    pub scales: Vec<ScaleLine>,
    /// Disk bytes: the ingested mesh, the binning of one scale, the stores.
    pub disk: (f64, f64, f64),
    /// Tiles in flight and the anonymous bytes they and the fixed overhead take.
    pub in_flight: (f64, f64),
    /// Estimated wall time, seconds.
    pub seconds: f64,
}

/// Counts and bounding box of a mesh file, read without keeping it.
#[derive(Default)]
struct Scan {
    n: usize,
    lo: DVec3,
    hi: DVec3,
    tris: usize,
    polys: usize,
    /// The fan triangles and the positions, kept while they fit in `keep` triangles and `keep`
    /// vertices (for the topology and the faces' orientation).
    triangles: Vec<[u32; 3]>,
    positions: Vec<DVec3>,
    keep: usize,
    viewpoint: Option<DVec3>,
}

impl MeshSink for Scan {
    fn begin(&mut self, _: usize, _: usize, _: bool) {
        (self.lo, self.hi) = (DVec3::INFINITY, DVec3::NEG_INFINITY);
    }
    fn vertex(&mut self, p: DVec3) {
        self.n += 1;
        self.lo = self.lo.min(p);
        self.hi = self.hi.max(p);
        if self.n <= self.keep {
            self.positions.push(p);
        } else {
            self.positions = Vec::new();
        }
    }
    fn polygon(&mut self, idx: &[u32]) {
        self.polys += (idx.len() >= 3) as usize;
        self.tris += idx.len().saturating_sub(2);
        if self.tris <= self.keep {
            crate::mesh::ply_read::fan(idx, |t| self.triangles.push(t));
        } else {
            self.triangles = Vec::new();
        }
    }
    fn viewpoint(&mut self, p: DVec3) {
        self.viewpoint = Some(p);
    }
}

/// Why a plan could not be made.
#[derive(Debug, thiserror::Error)]
pub enum PlanError {
    /// The input could not be read.
    #[error(transparent)]
    Mesh(#[from] MeshError),
    /// The parameters were refused.
    #[error(transparent)]
    Param(#[from] super::params::ParamError),
    /// The vertices span no volume.
    #[error("{path}: the mesh spans no volume (bounding-box diagonal {diagonal})")]
    NoVolume {
        /// The input.
        path: PathBuf,
        /// The diagonal.
        diagonal: f64,
    },
    /// The mesh has no faces.
    #[error("{path}: the mesh has no faces (a point cloud?); iicurv needs a triangle or polygon mesh")]
    NoFaces {
        /// The input.
        path: PathBuf,
    },
}

impl Plan {
    /// Reads `input` once (nothing is written) and plans the job `params` with `opts` on
    /// `threads` worker threads, the same way [`super::dir::Job::run`] does.
    pub fn for_input(input: &Path, params: &Params, opts: &JobOptions, threads: usize) -> Result<Plan, PlanError> {
        params.validate()?;
        // The triangles and positions are kept for the topology while they take at most half
        // the budget (12 and 24 bytes, and the topology's ~20 per triangle).
        let mut sc = Scan { keep: (opts.memory / 2 / 56) as usize, ..Default::default() };
        crate::mesh::stream_mesh(input, &mut sc)?;
        if sc.tris == 0 {
            return Err(PlanError::NoFaces { path: input.to_owned() });
        }
        let bbox = (sc.lo, sc.hi);
        let diagonal = if sc.n > 0 { (sc.hi - sc.lo).length() } else { 0.0 };
        if !(diagonal.is_finite() && diagonal > 0.0) {
            return Err(PlanError::NoVolume { path: input.to_owned(), diagonal });
        }
        let cfg = params.resolve(diagonal, JobConfig::DEFAULT_TILE_COLS)?;
        let size = MeshSize { vertices: sc.n, triangles: sc.tris, bbox };
        let (cols, batch) = match opts.tile_columns {
            Some(t) => (t, threads),
            None => budget::plan_job(opts.memory, &size, &cfg, threads).unwrap_or((8, 1)),
        };
        let config = JobConfig { tile_cols: cols, max_batch: batch, ..cfg };
        let scales: Vec<ScaleLine> = config
            .radii_world
            .iter()
            .map(|&r| {
                let plan = ScalePlan::new(bbox, r, &config).plan;
                let h = r / config.voxels_per_radius;
                ScaleLine {
                    radius_world: r,
                    h_world: h,
                    tiles: (plan.ntx, plan.nty),
                    tile_cols: plan.tile_cols,
                    halo_cols: plan.halo_cols,
                    tile_bytes: budget::tile_bytes(&size, plan.tile_cols, plan.halo_cols, h),
                }
            })
            .collect();
        let (v, t, f) = (sc.n as f64, sc.tris as f64, sc.polys as f64);
        let slots = (config.radii_world.len() * config.estimators.len()) as f64;
        // positions (24 B) and pieces (4 B) per vertex, triangles (12 B), polygons (a count and
        // three corners, 16 B); per scale: tiles, vertex lists and slots, offsets, ~1.5 triangle
        // entries per triangle.
        let disk = (28.0 * v + 12.0 * t + 16.0 * f, 8.0 * v + 6.0 * t, 4.0 * RECORD as f64 * slots * v);
        let in_flight = budget::tiles_in_flight(batch);
        let tile_max = scales.iter().map(|s| s.tile_bytes).fold(0.0, f64::max);
        let mut anon = in_flight * tile_max + budget::FIXED_BYTES as f64;
        if config.integrator == Integrator::Fft {
            anon += budget::fft_bytes(config.voxels_per_radius, threads);
        }
        let seconds = budget::est_seconds(&size, &config, threads);
        Ok(Plan {
            input: input.to_owned(),
            counts: (sc.n, sc.tris, sc.polys),
            surface: (sc.tris <= sc.keep && sc.n <= sc.keep).then(|| {
                let (t, _, o) =
                    orient(MeshView { positions: &sc.positions, triangles: &sc.triangles, pieces: &[] }, (opts.memory / 4) as usize);
                (t, o.turned)
            }),
            viewpoint: params.viewpoint_over(sc.viewpoint.map(|v| v.to_array())).map(|(v, given)| (DVec3::from(v), given)),
            diagonal,
            memory: opts.memory,
            threads,
            config,
            scales,
            disk,
            in_flight: (in_flight, anon),
            seconds,
        })
    }
}

impl std::fmt::Display for Plan {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        let mib = |b: f64| b / 1048576.0;
        let c = &self.config;
        writeln!(f, "iicurv plan for {} (vertex bbox; the run uses the bbox of referenced vertices)", self.input.display())?;
        writeln!(
            f,
            "  mesh: {} vertices, {} triangles ({} polygons), bbox diagonal {:.6}",
            self.counts.0, self.counts.1, self.counts.2, self.diagonal
        )?;
        match &self.surface {
            Some((t, turned)) => {
                writeln!(f, "  surface: {t}")?;
                if *turned != Turned::default() {
                    writeln!(f, "  faces wound against the rest of the surface: {turned}")?;
                }
            }
            None => writeln!(f, "  surface: not counted here (the triangles exceed half the memory budget); the run reports it")?,
        }
        if let Some((v, given)) = self.viewpoint {
            writeln!(
                f,
                "  scanner's viewpoint ({}): ({}, {}, {}); on a surface that is not closed every face is turned to face it",
                if given { "--viewpoint" } else { "camera element" },
                v.x,
                v.y,
                v.z
            )?;
        }
        writeln!(
            f,
            "  memory budget {} MiB, {} threads, integrator {}, r/h = {}",
            self.memory >> 20,
            self.threads,
            c.integrator,
            c.voxels_per_radius
        )?;
        if c.integrator == Integrator::Fft && self.surface.is_some_and(|(t, _)| !t.closed()) {
            writeln!(f, "  the run will refuse --integrator fft: it needs a closed surface; use --integrator columns")?;
        }
        for (s, l) in self.scales.iter().enumerate() {
            writeln!(
                f,
                "  scale {s}: radius {:.6}, h {:.6}, tiles {} x {} of {} columns, halo {} columns, ~{:.0} MiB per tile",
                l.radius_world,
                l.h_world,
                l.tiles.0,
                l.tiles.1,
                l.tile_cols,
                l.halo_cols,
                mib(l.tile_bytes)
            )?;
        }
        writeln!(
            f,
            "  disk: ingest {:.0} MiB (positions, triangles, polygons), bins ~{:.0} MiB per scale, store {:.0} MiB",
            mib(self.disk.0),
            mib(self.disk.1),
            mib(self.disk.2)
        )?;
        writeln!(
            f,
            "  anonymous memory: ~{:.0} MiB ({} tiles in flight + {} MiB fixed), budget {} MiB",
            mib(self.in_flight.1),
            self.in_flight.0,
            budget::FIXED_BYTES >> 20,
            self.memory >> 20
        )?;
        writeln!(f, "  estimated time: {:.1} s on {} threads (the tile stage; an estimate within about 2x)", self.seconds, self.threads)
    }
}
