//! Command line: `iicurv curvature`, `iicurv features`, `iicurv curves`, `iicurv merge` and
//! `iicurv demo`.
//!
//! [`Args`] is what the user typed (validated flag values, no I/O); [`resolve`] turns it into a
//! [`JobConfig`] with radii in world units. Each command is one documented function. Errors are
//! reported with their context chain on stderr and exit code 1; usage errors exit 2.

pub mod progress;

use crate::integrate::Integrator;
use crate::job::dir::{self, JobDir, Params, RunSpec, Shard};
use crate::job::ingest::MappedMesh;
use crate::job::{self, budget, JobConfig};
use crate::mesh::ply_write::{self, PlySource, VertexValues};
use crate::mesh::shapes::Shape;
use crate::mesh::Mesh;
use crate::store::output::{dir_of, write_atomic, write_csv};
use crate::store::{ResultStore, RECORD};
use anyhow::{bail, Context, Result};
use clap::{Parser, Subcommand, ValueEnum};
use glam::DVec3;
use progress::{ProgressMode, Reporter};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Default grid resolution, chosen from the accuracy/speed table in the README: at r/h = 16 the
/// columns integrator is within 1% RMS on the test shapes (0.2–0.9%) at 2.6× the speed of
/// r/h = 32 (0.1–0.6%) and 0.6× that of r/h = 8 (0.6–2.7%).
pub const DEFAULT_VOXELS_PER_RADIUS: f64 = 16.0;

#[derive(Parser, Debug)]
#[command(name = "iicurv", version, about = "Principal curvatures, features and principal curves of large triangle meshes from integral invariants")]
pub struct Args {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Principal curvatures of a PLY mesh at one or more scales from the ball, sphere, patch or
    /// curve neighbourhoods (streaming, resumable, shardable).
    Curvature(CurvatureArgs),
    /// Writes the output of a job directory whose tiles are all done (after `--shard` runs).
    Merge(MergeArgs),
    /// Ridges and ravines at several scales and their persistence (Section 3.1): the curvature
    /// job, then a per-vertex classification relative to 1/r.
    Features(FeaturesArgs),
    /// Principal curves at scale r (Section 3.2): the curvature job with the offset-robust
    /// ball, then curves of d1 and/or d2 traced on the mesh, as PLY polylines or OBJ lines.
    Curves(CurvesArgs),
    /// Generates a closed test surface, runs the whole pipeline and reports the error against
    /// the exact curvature.
    Demo(DemoArgs),
}

/// A kernel radius as typed: world units, or a percentage of the bounding-box diagonal.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum RadiusSpec {
    World(f64),
    PercentOfDiagonal(f64),
}

impl std::fmt::Display for RadiusSpec {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        match self {
            RadiusSpec::World(v) => write!(f, "{v}"),
            RadiusSpec::PercentOfDiagonal(v) => write!(f, "{v}%"),
        }
    }
}

fn parse_shard(s: &str) -> Result<Shard, String> {
    let bad = || format!("'{s}' is not a shard: use K/N with 1 <= K <= N, e.g. 2/8");
    let (k, n) = s.split_once('/').ok_or_else(bad)?;
    let (k, n): (usize, usize) = (k.trim().parse().map_err(|_| bad())?, n.trim().parse().map_err(|_| bad())?);
    if k == 0 || k > n {
        return Err(bad());
    }
    Ok(Shard { k, n })
}

fn parse_radius(s: &str) -> Result<RadiusSpec, String> {
    let (num, pct) = match s.strip_suffix('%') {
        Some(n) => (n, true),
        None => (s, false),
    };
    let v: f64 = num.trim().parse().map_err(|_| format!("'{s}' is not a radius (a number, or a percentage such as 2%)"))?;
    if !(v.is_finite() && v > 0.0) {
        return Err(format!("radius '{s}' must be positive"));
    }
    Ok(if pct { RadiusSpec::PercentOfDiagonal(v) } else { RadiusSpec::World(v) })
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum OutFormat {
    Ply,
    Csv,
}

#[derive(clap::Args, Debug, Clone)]
pub struct RunArgs {
    /// Grid steps per radius: h = r / N. Larger is more accurate and slower (cost ∝ N² for columns).
    #[arg(long, default_value_t = DEFAULT_VOXELS_PER_RADIUS)]
    pub voxels_per_radius: f64,
    /// Moment integrator.
    #[arg(long, value_enum, default_value_t = Integrator::Columns)]
    pub integrator: Integrator,
    /// Neighbourhoods, comma separated: ball (eq. 27), ball-robust (eq. 27 with the vertex's
    /// offset from the surface eliminated, for noisy scans), sphere (Thm 4, moments by eq. 22),
    /// sphere-tri (Thm 4 on the paper's hierarchical sphere triangulation), patch (Thm 6, the
    /// mesh inside the ball) and curve (Thm 5, where the mesh meets the sphere); the sphere ones
    /// need the columns integrator.
    #[arg(long, value_enum, value_delimiter = ',', default_value = "ball")]
    pub estimator: Vec<crate::estimate::Estimator>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Tile width in grid columns (columns integrator; default: the widest up to 192 that fits
    /// --memory). Results do not depend on it.
    #[arg(long)]
    pub tile_columns: Option<i64>,
}

#[derive(clap::Args, Debug)]
pub struct CurvatureArgs {
    /// Input mesh (PLY: ASCII or binary, any endianness).
    pub input: PathBuf,
    /// Output file.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Kernel radii, comma separated: world units, or a percentage of the bounding-box diagonal (2%).
    #[arg(long, value_delimiter = ',', required = true, value_parser = parse_radius)]
    pub radius: Vec<RadiusSpec>,
    /// Output format.
    #[arg(long, value_enum, default_value_t = OutFormat::Ply)]
    pub format: OutFormat,
    /// Write ASCII PLY instead of binary little-endian.
    #[arg(long)]
    pub ascii: bool,
    #[command(flatten)]
    pub run: RunArgs,
    #[command(flatten)]
    pub opts: JobOpts,
    /// Print the plan (grid, tiles, bytes per stage, time estimate) and exit without running.
    #[arg(long)]
    pub plan: bool,
    /// Run only shard K of N (tiles K-1 mod N) in the shared --job directory; the last shard to
    /// finish writes the output (or run `iicurv merge`).
    #[arg(long, value_parser = parse_shard)]
    pub shard: Option<Shard>,
}

/// How a command runs its curvature job: directory, restart, memory, progress.
#[derive(clap::Args, Debug)]
pub struct JobOpts {
    /// Job directory: makes the run resumable (rerun the same command after a kill) and
    /// shardable. Without it a temporary job directory next to the output is used and removed.
    #[arg(long)]
    pub job: Option<PathBuf>,
    /// Discard an existing job directory made for another input or other parameters.
    #[arg(long)]
    pub restart: bool,
    /// Memory budget (e.g. 1GiB, 800MiB); sets the tile size. Default: half the available RAM.
    #[arg(long, value_parser = budget::parse_size)]
    pub memory: Option<u64>,
    /// Progress: bars on a terminal (auto), JSON lines on stderr (json), or none.
    #[arg(long, value_enum, default_value_t = ProgressMode::Auto)]
    pub progress: ProgressMode,
}

impl JobOpts {
    fn memory(&self) -> u64 {
        self.memory.unwrap_or_else(budget::default_budget)
    }

    /// Runs `f` in the `--job` directory, or in a private one next to `output` that is removed
    /// afterwards.
    fn in_job_dir<T>(&self, output: &Path, f: impl FnOnce(&JobDir) -> Result<T>) -> Result<T> {
        let temp = self.job.is_none().then(|| temp_job_dir(output));
        let path = self.job.clone().or(temp.clone()).unwrap();
        let result = JobDir::open(&path).map_err(Into::into).and_then(|job| f(&job));
        if let Some(t) = temp {
            let _ = std::fs::remove_dir_all(t);
        }
        result
    }
}

#[derive(clap::Args, Debug)]
pub struct FeaturesArgs {
    #[command(flatten)]
    pub job: CurvatureArgs,
    /// Threshold τ on the dimensionless strengths r·(k1 − max(k2, 0)) (ridge) and
    /// r·(min(k1, 0) − k2) (ravine); the first --estimator gives k1, k2.
    #[arg(long, default_value_t = crate::features::DEFAULT_THRESHOLD)]
    pub threshold: f64,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum FamilyArg {
    /// Curves along d1, the direction of k1.
    #[value(name = "1")]
    One,
    /// Curves along d2 (the rulings of a developable surface).
    #[value(name = "2")]
    Two,
    Both,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum CurveFormat {
    /// Binary PLY: vertex (x, y, z, family, scale, k1, k2, curve, straightness) and edge elements.
    Ply,
    /// Wavefront OBJ `l` lines.
    Obj,
}

#[derive(clap::Args, Debug)]
pub struct CurvesArgs {
    /// Input mesh (PLY: ASCII or binary, any endianness).
    pub input: PathBuf,
    /// Output file.
    #[arg(short, long)]
    pub output: PathBuf,
    /// The scale r: world units, or a percentage of the bounding-box diagonal (2%).
    #[arg(long, value_parser = parse_radius)]
    pub radius: RadiusSpec,
    /// Which principal direction field to trace.
    #[arg(long, value_enum, default_value_t = FamilyArg::Both)]
    pub family: FamilyArg,
    /// Separation between neighbouring curves of a family (world units or %); default r.
    #[arg(long, value_parser = parse_radius)]
    pub spacing: Option<RadiusSpec>,
    /// Longest curve (world units or %); default 4 × the bounding-box diagonal.
    #[arg(long, value_parser = parse_radius)]
    pub max_length: Option<RadiusSpec>,
    #[arg(long, value_enum, default_value_t = CurveFormat::Ply)]
    pub format: CurveFormat,
    /// Grid steps per radius for the curvature job.
    #[arg(long, default_value_t = DEFAULT_VOXELS_PER_RADIUS)]
    pub voxels_per_radius: f64,
    /// Worker threads for the curvature job (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    #[command(flatten)]
    pub opts: JobOpts,
    /// The input is a result PLY of `iicurv curvature`: trace its records at the scale whose
    /// radius is --radius instead of running the curvature job.
    #[arg(long)]
    pub from_result: bool,
}

#[derive(clap::Args, Debug)]
pub struct MergeArgs {
    /// The job directory shared by the shards.
    #[arg(long)]
    pub job: PathBuf,
    /// Output file.
    #[arg(short, long)]
    pub output: PathBuf,
    #[arg(long, value_enum, default_value_t = OutFormat::Ply)]
    pub format: OutFormat,
    #[arg(long)]
    pub ascii: bool,
}

#[derive(clap::Args, Debug)]
pub struct DemoArgs {
    /// Where to write the result PLY.
    #[arg(short, long, default_value = "iicurv-demo.ply")]
    pub output: PathBuf,
    #[command(flatten)]
    pub run: RunArgs,
}

/// Turns typed arguments into a job configuration for a mesh with bounding-box diagonal `diag`.
pub fn resolve(radii: &[RadiusSpec], run: &RunArgs, diag: f64) -> Result<JobConfig> {
    if !(run.voxels_per_radius.is_finite() && run.voxels_per_radius >= 2.0 && run.voxels_per_radius <= 256.0) {
        bail!("--voxels-per-radius must be between 2 and 256, got {}", run.voxels_per_radius);
    }
    if run.tile_columns.is_some_and(|t| t < 1) {
        bail!("--tile-columns must be at least 1");
    }
    let radii_world = radii
        .iter()
        .map(|r| match *r {
            RadiusSpec::World(v) => v,
            RadiusSpec::PercentOfDiagonal(p) => p / 100.0 * diag,
        })
        .collect::<Vec<_>>();
    for &r in &radii_world {
        // A grid over the whole box must fit 21-bit Morton keys and i64 tiles comfortably.
        if diag / (r / run.voxels_per_radius) > 1.0e6 {
            bail!("radius {r} is too small for this mesh (diagonal {diag}): the grid would exceed 10⁶ steps per axis");
        }
    }
    let mut estimators = run.estimator.clone();
    estimators.dedup();
    use crate::estimate::Estimator;
    if run.integrator == Integrator::Fft && estimators.iter().any(|e| matches!(e, Estimator::Sphere | Estimator::SphereTri)) {
        bail!("--estimator sphere and sphere-tri need --integrator columns (they integrate on the column occupancy)");
    }
    Ok(JobConfig { radii_world, voxels_per_radius: run.voxels_per_radius, integrator: run.integrator, tile_cols: run.tile_columns.unwrap_or(JobConfig::DEFAULT_TILE_COLS), estimators, max_batch: 0 })
}

/// Entry point of the binary: returns the process exit code.
pub fn main() -> i32 {
    let args = match Args::try_parse() {
        Ok(a) => a,
        Err(e) => {
            let _ = e.print();
            return if e.use_stderr() { 2 } else { 0 };
        }
    };
    let result = match args.command {
        Command::Curvature(a) => with_threads(a.run.threads, || curvature(&a, None)),
        Command::Features(a) => with_threads(a.job.run.threads, || features(&a)),
        Command::Curves(a) => with_threads(a.threads, || curves(&a)),
        Command::Merge(a) => merge(&a),
        Command::Demo(a) => with_threads(a.run.threads, || demo(&a)),
    };
    match result {
        Ok(()) => 0,
        Err(e) => {
            eprintln!("iicurv: error: {e:#}");
            1
        }
    }
}

fn with_threads(threads: Option<usize>, f: impl FnOnce() -> Result<()> + Send) -> Result<()> {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads.unwrap_or(0)).build().context("starting the worker threads")?;
    pool.install(f)
}

fn header_comments(cfg: &JobConfig, scales: &[(f64, f64, f64)], features: Option<f64>) -> Vec<String> {
    let mut c = vec![
        format!("iicurv {} integral-invariant curvature, estimators {}, integrator {:?}", env!("CARGO_PKG_VERSION"), cfg.estimators.iter().map(|e| e.name()).collect::<Vec<_>>().join(","), cfg.integrator),
        "properties <ball|ballrobust|sphere|spheretri|patch|curve>_<field>_r<scale>: k1>=k2 principal curvatures (convex positive), H=(k1+k2)/2, K=k1*k2, Hball eq.28, Hsphere from the sphere area, Hbary from the patch or curve barycenter, or offset (ballrobust: the vertex's distance outside the surface), nx ny nz outward normal, d1x d1y d1z direction of k1 (d2 = n x d1); NaN = no value".to_owned(),
    ];
    if let Some(tau) = features {
        c[1] = format!("properties feature_r<scale>: +1 ridge, -1 ravine, 0 neither, NaN no value, from {} k1>=k2: ridge if r*(k1-max(k2,0)) >= tau and >= r*(min(k1,0)-k2), ravine likewise; strength_r<scale>: the larger of the two (ravine negative); developable_r<scale>: 1 if |k2| <= {}*|k1| and r*|k1-k2| >= {}; ridge_persistence, ravine_persistence: number of scales; tau {tau}", cfg.estimators[0].name(), crate::curves::DEVELOPABLE, crate::curves::UMBILIC);
    }
    for (s, (r, h, used)) in scales.iter().enumerate() {
        c.push(format!("scale {s} radius {r} h {h} voxels_per_radius {} radius_used_vox {used}", cfg.voxels_per_radius));
    }
    c
}

/// Output values (the store's, or features from it), reporting output progress every 2²⁰
/// vertices and counting, per scale, the vertices without a value (NaN in the scale's first
/// field), so that the output pass is the only read of the store.
struct Reporting<'a> {
    inner: &'a dyn VertexValues,
    rep: &'a Reporter,
    n: u64,
    /// Offset of each scale's first k1 in a vertex's values.
    first_field: Vec<usize>,
    nan: Vec<std::cell::Cell<usize>>,
}

impl VertexValues for Reporting<'_> {
    fn names(&self) -> &[String] {
        self.inner.names()
    }
    fn values(&self, v: usize, out: &mut [f32]) {
        self.inner.values(v, out);
        for (n, &o) in self.nan.iter().zip(&self.first_field) {
            n.set(n.get() + out[o].is_nan() as usize);
        }
        if v > 0 && v.is_multiple_of(1 << 20) {
            self.rep.report("output", v as u64, self.n, "vertices");
        }
    }
}

fn write_output<'a>(path: &Path, format: OutFormat, ascii: bool, mesh: PlySource<'a, impl Iterator<Item = &'a [u32]>>, store: &dyn VertexValues, comments: &[String]) -> Result<()> {
    write_atomic(path, |w| match format {
        OutFormat::Ply => ply_write::write_ply(w, mesh, store, comments, ascii),
        OutFormat::Csv => write_csv(w, mesh.positions, store),
    })
    .with_context(|| format!("writing {}", path.display()))
}

/// Warnings about vertices without values and open surfaces, per scale.
fn warn_nan(nan: &[usize], unreferenced: usize, unbalanced: &[usize]) {
    for (s, (&n, &ub)) in nan.iter().zip(unbalanced).enumerate() {
        if n > 0 {
            eprintln!("iicurv: warning: scale {s}: {n} vertices have no value (NaN): {unreferenced} unreferenced, {} degenerate balls", n.saturating_sub(unreferenced));
        }
        if ub > 0 {
            eprintln!("iicurv: warning: scale {s}: {ub} grid columns cross an open surface (holes); the solid is taken as outside there");
        }
    }
}

/// Writes the output of a complete job (the curvature records, or with `features` = Some(τ)
/// the ridge/ravine classification) and returns the NaN count per scale.
fn write_job_output(job: &JobDir, path: &Path, format: OutFormat, ascii: bool, features: Option<f64>, rep: &Reporter) -> Result<Vec<usize>> {
    let _merge = job.lock("merge.lock", true, "merge")?;
    let m = job.read_manifest()?.with_context(|| format!("{} is not a job directory (no manifest)", job.dir.display()))?;
    let (Some(info), Some(cfg)) = (m.mesh.as_ref(), m.config.as_ref()) else { bail!("job directory {} has not finished its set-up; rerun the curvature command", job.dir.display()) };
    let total: usize = m.scales.iter().map(|s| s.tiles).sum();
    let done = job.journal()?.len();
    if m.scales.len() != cfg.radii_world.len() || done < total {
        bail!("job directory {}: {done} of {total} tiles are done; run the remaining shards first", job.dir.display());
    }
    let mesh = MappedMesh::open(&job.dir).with_context(|| format!("opening the mesh files in {}", job.dir.display()))?;
    let store = job.store(info.vertices, cfg)?;
    let scales: Vec<(f64, f64, f64)> = m.scales.iter().map(|s| (s.radius_world, s.h_world, s.radius_used_vox)).collect();
    let n = info.vertices as u64;
    rep.report("output", 0, n, "vertices");
    let src = PlySource { positions: mesh.view().positions, double_precision: info.double_precision, polygon_count: info.polygons, polygons: mesh.polygons() };
    let ns = cfg.radii_world.len();
    let feats = features.map(|tau| crate::features::FeatureValues::new(&store, &cfg.radii_world, 0, cfg.estimators.len(), tau));
    let (inner, first_field): (&dyn VertexValues, Vec<usize>) = match &feats {
        None => (&store, (0..ns).map(|s| s * cfg.estimators.len() * RECORD).collect()),
        Some(f) => (f, (0..ns).map(|s| 3 * s).collect()),
    };
    let vals = Reporting { inner, rep, n, first_field, nan: vec![Default::default(); ns] };
    write_output(path, format, ascii, src, &vals, &header_comments(cfg, &scales, features))?;
    rep.report("output", n, n, "vertices");
    let nan: Vec<usize> = vals.nan.iter().map(std::cell::Cell::get).collect();
    let unbalanced: Vec<usize> = dir::totals(job, cfg.radii_world.len())?.iter().map(|t| t.1).collect();
    warn_nan(&nan, info.unreferenced, &unbalanced);
    Ok(nan)
}

/// `iicurv curvature --plan`: reads the input once (nothing is written) and prints the plan.
fn print_plan(a: &CurvatureArgs, memory: u64) -> Result<()> {
    struct Scan {
        n: usize,
        lo: DVec3,
        hi: DVec3,
        tris: usize,
        polys: usize,
    }
    impl crate::mesh::ply_read::MeshSink for Scan {
        fn begin(&mut self, _: usize, _: usize, _: bool) {}
        fn vertex(&mut self, p: DVec3) {
            self.n += 1;
            self.lo = self.lo.min(p);
            self.hi = self.hi.max(p);
        }
        fn polygon(&mut self, idx: &[u32]) {
            self.polys += (idx.len() >= 3) as usize;
            self.tris += idx.len().saturating_sub(2);
        }
    }
    let mut sc = Scan { n: 0, lo: DVec3::INFINITY, hi: DVec3::NEG_INFINITY, tris: 0, polys: 0 };
    crate::mesh::ply_read::stream_ply(&a.input, &mut sc)?;
    let bbox = (sc.lo, sc.hi);
    let cfg = resolve(&a.radius, &a.run, (sc.hi - sc.lo).length())?;
    let size = budget::MeshSize { vertices: sc.n, triangles: sc.tris, bbox };
    let threads = rayon::current_num_threads();
    println!("iicurv plan for {} (vertex bbox; the run uses the bbox of referenced vertices)", a.input.display());
    println!("  mesh: {} vertices, {} triangles ({} polygons), bbox diagonal {:.6}", sc.n, sc.tris, sc.polys, (sc.hi - sc.lo).length());
    println!("  memory budget {} MiB, {} threads, integrator {:?}, r/h = {}", memory >> 20, threads, cfg.integrator, cfg.voxels_per_radius);
    // The tile width and batch the run would choose (the same call as `job::dir::run`).
    let (cols, batch) = match a.run.tile_columns {
        Some(t) => (t, threads),
        None => budget::plan_job(memory, &size, &cfg, threads).unwrap_or((8, 1)),
    };
    let in_flight = budget::tiles_in_flight(batch);
    let mut tile_bytes = 0f64;
    let sized = JobConfig { tile_cols: cols, ..cfg.clone() };
    for (s, &r) in cfg.radii_world.iter().enumerate() {
        let h = r / cfg.voxels_per_radius;
        let plan = job::ScalePlan::new(bbox, r, &sized).plan;
        let tc = plan.tile_cols;
        let tb = budget::tile_bytes(&size, tc, plan.halo_cols, h);
        tile_bytes = tile_bytes.max(tb);
        println!("  scale {s}: radius {r:.6}, h {h:.6}, tiles {} x {} of {tc} columns, halo {} columns, ~{:.0} MiB per tile", plan.ntx, plan.nty, plan.halo_cols, tb / 1048576.0);
    }
    let mib = |b: f64| b / 1048576.0;
    let (v, t, f, ns) = (sc.n as f64, sc.tris as f64, sc.polys as f64, cfg.radii_world.len() as f64);
    println!("  disk: ingest {:.0} MiB (positions, triangles, polygons), bins ~{:.0} MiB per scale, store {:.0} MiB",
        mib(24.0 * v + 12.0 * t + 4.0 * (f + 3.0 * f)), mib(4.0 * (v + 1.5 * t)), mib(44.0 * ns * v));
    println!("  anonymous memory: ~{:.0} MiB ({} tiles in flight + {} MiB fixed), budget {} MiB",
        mib(in_flight * tile_bytes) + mib(budget::FIXED_BYTES as f64), in_flight, budget::FIXED_BYTES >> 20, memory >> 20);
    println!("  estimated time: {:.0} s on {threads} threads", budget::est_seconds(sc.n, cfg.voxels_per_radius, cfg.integrator, &cfg.estimators, cfg.radii_world.len(), threads));
    Ok(())
}

/// `iicurv features`: the curvature job, then the feature output (see [`crate::features`]).
pub fn features(a: &FeaturesArgs) -> Result<()> {
    if !(a.threshold.is_finite() && a.threshold > 0.0) {
        bail!("--threshold must be positive, got {}", a.threshold);
    }
    curvature(&a.job, Some(a.threshold))
}

/// A private job directory next to `output`, for a run without `--job`.
fn temp_job_dir(output: &Path) -> PathBuf {
    dir_of(output).join(format!(".{}.iicurv-job-{}", output.file_name().map_or("out".into(), |n| n.to_string_lossy()), std::process::id()))
}

/// `iicurv curves`: the curvature job at one scale with the offset-robust ball (its directions
/// are the ball's, its offsets put the curves on the surface at scale r), or with
/// `--from-result` the records of a result PLY; then the tracing pass over the mesh and the
/// field (see [`crate::curves`]), then the output.
pub fn curves(a: &CurvesArgs) -> Result<()> {
    let t0 = Instant::now();
    let rep = Reporter::new(a.opts.progress);
    if a.from_result {
        let (mesh, _) = crate::mesh::ply_read::read_ply(&a.input)?;
        let (store, r, denoise) = result_field(a, &mesh)?;
        return trace_and_write(a, mesh.view(), &store, r, denoise, &rep, t0);
    }
    let run = RunArgs { voxels_per_radius: a.voxels_per_radius, integrator: Integrator::Columns, estimator: vec![crate::estimate::Estimator::BallRobust], threads: a.threads, tile_columns: None };
    a.opts.in_job_dir(&a.output, |job| {
        run_job(job, &a.input, &[a.radius], &run, a.opts.memory(), a.opts.restart, Shard::ALL, &rep)?;
        let m = job.read_manifest()?.context("the job directory lost its manifest")?;
        let (Some(info), Some(cfg)) = (m.mesh.as_ref(), m.config.as_ref()) else { bail!("job directory {} has not finished its set-up", job.dir.display()) };
        let mesh = MappedMesh::open(&job.dir).with_context(|| format!("opening the mesh files in {}", job.dir.display()))?;
        let store = job.store(info.vertices, cfg)?;
        trace_and_write(a, mesh.view(), &store, cfg.radii_world[0], true, &rep, t0)
    })
}

/// The field of a result PLY written by `iicurv curvature`: the scale whose header radius is
/// `--radius`, and the first estimator with directions among ballrobust (then the curves are
/// placed on the surface at scale r), ball, sphere, spheretri, patch, curve.
fn result_field(a: &CurvesArgs, mesh: &Mesh) -> Result<(ResultStore, f64, bool)> {
    use crate::estimate::Estimator;
    let (comments, _) = crate::mesh::ply_read::read_vertex_columns(&a.input, &[])?;
    let want = match a.radius {
        RadiusSpec::World(v) => v,
        RadiusSpec::PercentOfDiagonal(p) => p / 100.0 * mesh.bbox_diagonal(),
    };
    let scales: Vec<(usize, f64)> = comments.iter().filter_map(|c| { let w: Vec<&str> = c.split_whitespace().collect(); (w.len() >= 4 && w[0] == "scale" && w[2] == "radius").then(|| Some((w[1].parse().ok()?, w[3].parse().ok()?))).flatten() }).collect();
    let Some(&(s, r)) = scales.iter().find(|(_, r)| (r - want).abs() <= 1e-6 * want) else {
        bail!("{}: no scale of radius {want} in the header (it has {:?}); pass one of those to --radius", a.input.display(), scales.iter().map(|x| x.1).collect::<Vec<_>>());
    };
    for est in [Estimator::BallRobust, Estimator::Ball, Estimator::Sphere, Estimator::SphereTri, Estimator::Patch, Estimator::Curve] {
        let names: Vec<String> = crate::store::FIELDS.iter().map(|f| format!("{}_{}_r{s}", est.name(), if *f == "H*" { est.h_field() } else { f })).collect();
        let Ok((_, cols)) = crate::mesh::ply_read::read_vertex_columns(&a.input, &names) else { continue };
        let mut store = ResultStore::new(mesh.positions.len(), 1, &[est]);
        for v in 0..mesh.positions.len() {
            store.put(v as u32, 0, &std::array::from_fn(|k| cols[k][v]));
        }
        return Ok((store, r, est == Estimator::BallRobust));
    }
    bail!("{}: no curvature records (k1, k2, normal, d1) at scale {s}: write it with `iicurv curvature`", a.input.display())
}

/// Traces the families asked for on `mesh` with the records of `store` at scale `r` and writes
/// them; prints the summary line.
fn trace_and_write(a: &CurvesArgs, mesh: crate::mesh::MeshView, store: &ResultStore, r: f64, denoise: bool, rep: &Reporter, t0: Instant) -> Result<()> {
    use crate::curves::{write, Adjacency, Family, Params, Tracer};
    let (lo, hi) = mesh.bbox();
    let diag = (hi - lo).length();
    let world = |s: RadiusSpec| match s {
        RadiusSpec::World(v) => v,
        RadiusSpec::PercentOfDiagonal(p) => p / 100.0 * diag,
    };
    let p = Params { radius: r, spacing: a.spacing.map_or(r, world), max_length: a.max_length.map_or(4.0 * diag, world), denoise };
    let adj = Adjacency::new(mesh);
    let tracer = Tracer::new(mesh, &adj, store, 0, p);
    let families = match a.family {
        FamilyArg::One => vec![Family::One],
        FamilyArg::Two => vec![Family::Two],
        FamilyArg::Both => vec![Family::One, Family::Two],
    };
    let n = mesh.positions.len() as u64;
    let t_trace = Instant::now();
    let mut all = Vec::new();
    for f in families {
        let stage = if f == Family::One { "curves-1" } else { "curves-2" };
        all.extend(tracer.curves(f, &|d, t| rep.report(stage, d, t, "vertices")));
        rep.report(stage, n, n, "vertices");
    }
    let trace_s = t_trace.elapsed().as_secs_f64();
    let comments = vec![
        format!("iicurv {} principal curves at scale r = {r}, spacing {}, max length {}, points {}", env!("CARGO_PKG_VERSION"), p.spacing, p.max_length, if denoise { "on the surface at scale r" } else { "on the mesh" }),
        format!("stops: umbilic r*|k1-k2| < {}, corner directions > 60 deg apart, boundary, closed, within spacing/2 of another curve, max length", crate::curves::UMBILIC),
        "vertex property straightness: the curve's largest distance from its chord / its length (NaN for closed curves)".to_owned(),
    ];
    write_atomic(&a.output, |w| match a.format {
        CurveFormat::Ply => write::write_ply(w, &all, r, &comments),
        CurveFormat::Obj => write::write_obj(w, &all, &comments),
    })
    .with_context(|| format!("writing {}", a.output.display()))?;
    let count = |f: Family| all.iter().filter(|c| c.family == f).count();
    let length: f64 = all.iter().map(|c| c.length()).sum();
    let (peak, anon) = budget::memory_now();
    eprintln!(
        "iicurv: {n} vertices, {} curves ({} of family 1, {} of family 2, {} closed), total length {length:.4}, tracing {trace_s:.2} s ({:.0} curves/s), {:.2} s in all, peak memory {} MiB resident, {} MiB anonymous now -> {}",
        all.len(),
        count(Family::One),
        count(Family::Two),
        all.iter().filter(|c| c.closed).count(),
        all.len() as f64 / trace_s.max(1e-9),
        t0.elapsed().as_secs_f64(),
        peak >> 20,
        anon >> 20,
        a.output.display()
    );
    Ok(())
}

/// `iicurv curvature`: ingest, plan and bin, run this shard's tiles through the streaming
/// pipeline into the mapped store, then (when every tile is done) stream the output: the
/// curvature records, or with `features` = Some(τ) the feature classification.
pub fn curvature(a: &CurvatureArgs, features: Option<f64>) -> Result<()> {
    let t0 = Instant::now();
    let memory = a.opts.memory();
    if a.plan {
        return print_plan(a, memory);
    }
    if a.shard.is_some() && a.opts.job.is_none() {
        bail!("--shard needs a shared --job directory");
    }
    a.opts.in_job_dir(&a.output, |job| {
        let shard = a.shard.unwrap_or(Shard::ALL);
        let rep = Reporter::new(a.opts.progress);
        let (out, peak_anon) = run_job(job, &a.input, &a.radius, &a.run, memory, a.opts.restart, shard, &rep)?;
        if !out.complete {
            eprintln!("iicurv: shard {}/{}: ran {} tiles; {} of the job's {} tiles are not done yet, so the output waits for the other shards (or `iicurv merge --job {}`)", shard.k, shard.n, out.tiles_run, out.tiles_total - job.journal()?.len(), out.tiles_total, job.dir.display());
            return Ok(());
        }
        let nan = write_job_output(job, &a.output, a.format, a.ascii, features, &rep)?;
        summary(out.vertices, &nan, t0, &a.output, peak_anon.max(budget::memory_now().1));
        Ok(())
    })
}

/// Runs (or resumes) the curvature job in `job` on `input`, reporting progress to `rep`;
/// returns what it did and the peak anonymous memory sampled at every progress event.
#[allow(clippy::too_many_arguments)]
fn run_job(job: &JobDir, input: &Path, radii: &[RadiusSpec], run: &RunArgs, memory: u64, restart: bool, shard: Shard, rep: &Reporter) -> Result<(dir::RunOutcome, u64)> {
    let params = Params { radii: radii.iter().map(|r| r.to_string()).collect(), estimators: run.estimator.clone(), voxels_per_radius: run.voxels_per_radius, integrator: run.integrator };
    let resolve = |diag: f64| resolve(radii, run, diag).map_err(|e| format!("{e:#}"));
    let spec = RunSpec { input, params, resolve: &resolve, tile_cols: run.tile_columns, memory, restart, shard };
    let peak_anon = std::sync::atomic::AtomicU64::new(0);
    let out = dir::run(job, &spec, &|st, d, t, u| {
        rep.report(st, d, t, u);
        peak_anon.fetch_max(budget::memory_now().1, std::sync::atomic::Ordering::Relaxed);
    })?;
    Ok((out, peak_anon.into_inner()))
}

/// The final one-line summary on stderr.
fn summary(vertices: usize, nan: &[usize], t0: Instant, out: &Path, peak_anon: u64) {
    let (peak, _) = budget::memory_now();
    eprintln!(
        "iicurv: {vertices} vertices, {} scales, NaN {:?}, {:.2} s, peak memory {} MiB resident, {} MiB anonymous -> {}",
        nan.len(),
        nan,
        t0.elapsed().as_secs_f64(),
        peak >> 20,
        peak_anon >> 20,
        out.display()
    );
}

/// `iicurv merge`: writes the output of a job whose shards have all finished.
pub fn merge(a: &MergeArgs) -> Result<()> {
    let t0 = Instant::now();
    let job = JobDir::open(&a.job)?;
    let nan = write_job_output(&job, &a.output, a.format, a.ascii, None, &Reporter::new(ProgressMode::Auto))?;
    let m = job.read_manifest()?.unwrap();
    summary(m.mesh.map_or(0, |i| i.vertices), &nan, t0, &a.output, budget::memory_now().1);
    Ok(())
}

/// RMS errors of k1 and k2 against a shape's exact curvature, relative to max |k| over the
/// compared vertices, and the number compared. Vertices within `margin` of a place where the
/// curvature is undefined are left out.
pub fn rms_error(mesh: &Mesh, store: &ResultStore, scale: usize, shape: &Shape, margin: f64) -> (f64, f64, usize) {
    let (mut e1, mut e2, mut kmax, mut n) = (0.0, 0.0, 0.0f64, 0usize);
    for (v, p) in mesh.positions.iter().enumerate() {
        let rec = store.get(v, scale);
        let Some((k1, k2, _)) = shape.exact(*p, margin) else { continue };
        if rec[0].is_nan() {
            continue;
        }
        e1 += (rec[0] as f64 - k1).powi(2);
        e2 += (rec[1] as f64 - k2).powi(2);
        kmax = kmax.max(k1.abs()).max(k2.abs());
        n += 1;
    }
    let n1 = n.max(1) as f64;
    ((e1 / n1).sqrt() / kmax, (e2 / n1).sqrt() / kmax, n)
}

/// `iicurv demo`: an ellipsoid (semi-axes 1, 0.7, 0.5) at r = 0.1 through the same streaming
/// job as `curvature` (ingest, binning, tiles, mapped store, output), against its exact
/// curvature. The generated input and the job directory are temporary files next to the output.
pub fn demo(a: &DemoArgs) -> Result<()> {
    let shape = Shape::Ellipsoid { a: 1.0, b: 0.7, c: 0.5 };
    let mesh = shape.mesh(0.01);
    let dir = dir_of(&a.output);
    let input = dir.join(format!(".iicurv-demo-input-{}.ply", std::process::id()));
    let job_path = dir.join(format!(".iicurv-demo-job-{}", std::process::id()));
    let result = (|| -> Result<()> {
        let none: Vec<String> = Vec::new();
        struct NoValues<'a>(&'a [String]);
        impl VertexValues for NoValues<'_> {
            fn names(&self) -> &[String] {
                self.0
            }
            fn values(&self, _: usize, _: &mut [f32]) {}
        }
        write_atomic(&input, |w| ply_write::write_ply(w, mesh.ply_source(), &NoValues(&none), &[], false)).with_context(|| format!("writing {}", input.display()))?;
        let radius = [RadiusSpec::World(0.1)];
        let cfg = resolve(&radius, &a.run, mesh.bbox_diagonal())?;
        let job = JobDir::open(&job_path)?;
        let rep = Reporter::new(ProgressMode::Auto);
        let t = Instant::now();
        let (out, _) = run_job(&job, &input, &radius, &a.run, budget::default_budget(), false, Shard::ALL, &rep)?;
        write_job_output(&job, &a.output, OutFormat::Ply, false, None, &rep)?;
        let secs = t.elapsed().as_secs_f64();
        let store = job.store(mesh.positions.len(), &cfg)?;
        let (e1, e2, n) = rms_error(&mesh, &store, 0, &shape, 0.0);
        println!("iicurv demo: ellipsoid 1 x 0.7 x 0.5, {} vertices, {} triangles", mesh.positions.len(), mesh.triangles.len());
        println!("  radius 0.1, r/h = {}, integrator {:?}, {} tiles, {} threads", cfg.voxels_per_radius, cfg.integrator, out.tiles_total, rayon::current_num_threads());
        println!("  RMS error vs exact curvature (relative to max|k|): k1 {:.3}%, k2 {:.3}% over {n} vertices", 100.0 * e1, 100.0 * e2);
        println!("  {:.2} s for the whole job (ingest, binning, tiles, output), {:.0} vertices/s", secs, n as f64 / secs);
        println!("  wrote {}", a.output.display());
        Ok(())
    })();
    let _ = std::fs::remove_file(&input);
    let _ = std::fs::remove_dir_all(&job_path);
    result
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn radius_parsing() {
        assert_eq!(parse_radius("2%"), Ok(RadiusSpec::PercentOfDiagonal(2.0)));
        assert_eq!(parse_radius("0.25"), Ok(RadiusSpec::World(0.25)));
        assert!(parse_radius("-1").is_err() && parse_radius("abc").is_err() && parse_radius("0%").is_err());
    }
}
