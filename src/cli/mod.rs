//! Command line: `iicurv curvature` and `iicurv demo`.
//!
//! [`Args`] is what the user typed (validated flag values, no I/O); [`resolve`] turns it into a
//! [`JobConfig`] with radii in world units. Each command is one documented function. Errors are
//! reported with their context chain on stderr and exit code 1; usage errors exit 2.

use crate::integrate::Integrator;
use crate::job::{self, JobConfig, ScaleReport};
use crate::mesh::shapes::Shape;
use crate::mesh::{ply_write, read_ply, Mesh};
use crate::store::output::{write_atomic, write_csv};
use crate::store::ResultStore;
use anyhow::{bail, Context, Result};
use clap::{Parser, Subcommand, ValueEnum};
use indicatif::{ProgressBar, ProgressStyle};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Default grid resolution, chosen from the accuracy/speed table in the README: at r/h = 16 the
/// columns integrator is within 1% RMS on the test shapes (0.2–0.9%) at 2.6× the speed of
/// r/h = 32 (0.1–0.6%) and 0.6× that of r/h = 8 (0.6–2.7%).
pub const DEFAULT_VOXELS_PER_RADIUS: f64 = 16.0;

#[derive(Parser, Debug)]
#[command(name = "iicurv", version, about = "Principal curvatures of large triangle meshes from integral invariants")]
pub struct Args {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Ball-neighbourhood curvature of a PLY mesh at one or more scales.
    Curvature(CurvatureArgs),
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
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Tile width in grid columns (columns integrator); results do not depend on it.
    #[arg(long, default_value_t = JobConfig::DEFAULT_TILE_COLS)]
    pub tile_columns: i64,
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
    if run.tile_columns < 1 {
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
    Ok(JobConfig { radii_world, voxels_per_radius: run.voxels_per_radius, integrator: run.integrator, tile_cols: run.tile_columns })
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
        Command::Curvature(a) => with_threads(a.run.threads, || curvature(&a)),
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

/// A progress bar over tiles on a terminal; silent otherwise.
fn run_with_progress(mesh: &Mesh, cfg: &JobConfig) -> (ResultStore, Vec<ScaleReport>) {
    let bar = if std::io::stderr().is_terminal() { ProgressBar::new(0) } else { ProgressBar::hidden() };
    bar.set_style(ProgressStyle::with_template("{prefix} [{bar:40}] {pos}/{len} tiles {per_sec} eta {eta}").unwrap().progress_chars("=> "));
    let cb = |s: usize, done: usize, total: usize| {
        bar.set_prefix(format!("scale {s}"));
        bar.set_length(total as u64);
        bar.set_position(done as u64);
    };
    let out = job::run(mesh, cfg, &cb);
    bar.finish_and_clear();
    out
}

fn header_comments(cfg: &JobConfig, reports: &[ScaleReport]) -> Vec<String> {
    let mut c = vec![
        format!("iicurv {} ball-neighbourhood curvature, integrator {:?}", env!("CARGO_PKG_VERSION"), cfg.integrator),
        "properties ball_<field>_r<scale>: k1>=k2 principal curvatures (convex positive), H=(k1+k2)/2, K=k1*k2, Hball eq.28, nx ny nz outward normal, d1x d1y d1z direction of k1 (d2 = n x d1); NaN = no value".to_owned(),
    ];
    for (s, r) in reports.iter().enumerate() {
        c.push(format!("scale {s} radius {} h {} voxels_per_radius {} radius_used_vox {}", r.radius_world, r.h_world, cfg.voxels_per_radius, r.radius_used_vox));
    }
    c
}

fn write_output(path: &Path, format: OutFormat, ascii: bool, mesh: &Mesh, store: &ResultStore, comments: &[String]) -> Result<()> {
    write_atomic(path, |w| match format {
        OutFormat::Ply => ply_write::write_ply(w, mesh, store, comments, ascii),
        OutFormat::Csv => write_csv(w, mesh, store),
    })
    .with_context(|| format!("writing {}", path.display()))
}

fn warn_nan(reports: &[ScaleReport], mesh: &Mesh) {
    let unref = mesh.referenced().iter().filter(|&&u| !u).count();
    for (s, r) in reports.iter().enumerate() {
        if r.nan > 0 {
            eprintln!("iicurv: warning: scale {s}: {} vertices have no value (NaN): {unref} unreferenced, {} degenerate balls", r.nan, r.nan.saturating_sub(unref));
        }
        if r.unbalanced_columns > 0 {
            eprintln!("iicurv: warning: scale {s}: {} grid columns cross an open surface (holes); the solid is taken as outside there", r.unbalanced_columns);
        }
    }
}

/// `iicurv curvature`: read, run every scale, write PLY or CSV.
pub fn curvature(a: &CurvatureArgs) -> Result<()> {
    let t0 = Instant::now();
    let (mesh, rs) = read_ply(&a.input)?;
    if rs.skipped_faces > 0 {
        eprintln!("iicurv: warning: {}: {} faces with fewer than 3 corners were skipped", a.input.display(), rs.skipped_faces);
    }
    if mesh.triangles.is_empty() {
        bail!("{}: the mesh has no faces, so it bounds no solid", a.input.display());
    }
    let cfg = resolve(&a.radius, &a.run, mesh.bbox_diagonal())?;
    let (store, reports) = run_with_progress(&mesh, &cfg);
    write_output(&a.output, a.format, a.ascii, &mesh, &store, &header_comments(&cfg, &reports))?;
    warn_nan(&reports, &mesh);
    let evaluated: usize = reports.iter().map(|r| r.evaluated).sum();
    eprintln!(
        "iicurv: {} vertices, {} scales, read {:.0} MB/s ({}), {evaluated} ball evaluations in {:.2} s, total {:.2} s -> {}",
        mesh.positions.len(),
        reports.len(),
        rs.mb_per_s(),
        rs.path_used,
        reports.iter().map(|r| r.seconds).sum::<f64>(),
        t0.elapsed().as_secs_f64(),
        a.output.display()
    );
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

/// `iicurv demo`: an ellipsoid (semi-axes 1, 0.7, 0.5) at r = 0.1, against its exact curvature.
pub fn demo(a: &DemoArgs) -> Result<()> {
    let shape = Shape::Ellipsoid { a: 1.0, b: 0.7, c: 0.5 };
    let mesh = shape.mesh(0.01);
    let cfg = resolve(&[RadiusSpec::World(0.1)], &a.run, mesh.bbox_diagonal())?;
    let t = Instant::now();
    let (store, reports) = run_with_progress(&mesh, &cfg);
    let secs = t.elapsed().as_secs_f64();
    let (e1, e2, n) = rms_error(&mesh, &store, 0, &shape, 0.0);
    write_output(&a.output, OutFormat::Ply, false, &mesh, &store, &header_comments(&cfg, &reports))?;
    println!("iicurv demo: ellipsoid 1 x 0.7 x 0.5, {} vertices, {} triangles", mesh.positions.len(), mesh.triangles.len());
    println!("  radius 0.1, r/h = {}, integrator {:?}, {} tiles, {} threads", cfg.voxels_per_radius, cfg.integrator, reports[0].tiles, rayon::current_num_threads());
    println!("  RMS error vs exact curvature (relative to max|k|): k1 {:.3}%, k2 {:.3}% over {n} vertices", 100.0 * e1, 100.0 * e2);
    println!("  {:.2} s, {:.0} vertices/s", secs, n as f64 / secs);
    println!("  wrote {}", a.output.display());
    warn_nan(&reports, &mesh);
    Ok(())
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
