//! `iicurv demo`: a generated closed ellipsoid (semi-axes 1, 0.7, 0.5) at r = 0.1 through the
//! same streaming job as `iicurv curvature` (ingest, binning, tiles, shard store, output),
//! compared with its exact curvature. The generated input and the job directory are temporary
//! files next to the output, removed however the run ends.

use crate::error::Error;
use crate::job::dir::{Job, JobOptions, OutputKind, OutputOptions, Shard};
use crate::job::params::{Params, Radius};
use crate::mesh::shapes::Shape;
use crate::output::{OutputFile, ply};
use crate::progress::Progress;
use crate::store::Records;
use crate::temp::TempPath;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// What the demo measured.
#[derive(Clone, Debug)]
pub struct DemoReport {
    /// Vertices and triangles of the ellipsoid.
    pub mesh: (usize, usize),
    /// The parameters it ran with.
    pub params: Params,
    /// Tiles of the job.
    pub tiles: usize,
    /// Worker threads.
    pub threads: usize,
    /// RMS errors of k1 and k2 relative to max |k|, and the vertices compared.
    pub error: (f64, f64, usize),
    /// Wall time of the job (ingest, binning, tiles, output), seconds.
    pub seconds: f64,
    /// The result file.
    pub output: PathBuf,
    /// Its PNG preview (H, [`crate::output::render`]).
    pub preview: PathBuf,
}

impl std::fmt::Display for DemoReport {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        let (e1, e2, n) = self.error;
        writeln!(f, "iicurv demo: ellipsoid 1 x 0.7 x 0.5, {} vertices, {} triangles", self.mesh.0, self.mesh.1)?;
        writeln!(
            f,
            "  radius 0.1, r/h = {}, integrator {}, {} tiles, {} threads",
            self.params.voxels_per_radius, self.params.integrator, self.tiles, self.threads
        )?;
        writeln!(f, "  RMS error vs exact curvature (relative to max|k|): k1 {:.3}%, k2 {:.3}% over {n} vertices", 100.0 * e1, 100.0 * e2)?;
        writeln!(
            f,
            "  {:.2} s for the whole job (ingest, binning, tiles, output), {:.0} vertices/s",
            self.seconds,
            n as f64 / self.seconds
        )?;
        writeln!(f, "  wrote {} and its preview {}", self.output.display(), self.preview.display())
    }
}

/// Runs the demo with `params` (its radius is replaced by 0.1) and `opts`, writing the result
/// PLY to `output` and its preview next to it (`.png`).
pub fn run(output: &Path, params: &Params, opts: &JobOptions, progress: &dyn Progress) -> Result<DemoReport, Error> {
    let params = Params { radii: vec![Radius::World(0.1)], ..params.clone() };
    params.validate()?;
    let out = OutputFile::create(output, &[])?;
    let preview = output.with_extension("png");
    let png = OutputFile::create(&preview, &[output])?;
    let shape = Shape::Ellipsoid { a: 1.0, b: 0.7, c: 0.5 };
    let mesh = shape.mesh(0.01);
    let (input, file) = TempPath::file_for(output).map_err(|cause| crate::output::OutputError::Io { path: output.to_owned(), cause })?;
    let io = |cause| crate::output::OutputError::Io { path: input.path().to_owned(), cause };
    let mut w = std::io::BufWriter::new(file);
    ply::write_mesh(&mut w, mesh.polygon_mesh(), false).map_err(io)?;
    w.into_inner().map_err(|e| io(e.into_error()))?;
    let job_dir = TempPath::dir_for(output).map_err(|cause| crate::output::OutputError::Io { path: output.to_owned(), cause })?;
    let t = Instant::now();
    let job = Job::create(job_dir.path(), input.path(), &params, opts)?;
    let run = job.run(Shard::ALL, progress)?;
    job.write_output(out, OutputKind::Records, OutputOptions::default(), progress)?;
    let seconds = t.elapsed().as_secs_f64();
    let img = crate::output::render::render_result(output, "H", None, 512)?;
    png.write(|w| img.write_png(w))?;
    let (records, ..) = job.records(progress)?;
    let error = shape.rms_error(
        &mesh.positions,
        |v| Some(records.record(v, 0)).filter(|r| !r[0].is_nan()).map(|r| (r[0] as f64, r[1] as f64)),
        0.0,
    );
    Ok(DemoReport {
        mesh: (mesh.positions.len(), mesh.triangles.len()),
        params,
        tiles: run.tiles_total,
        threads: rayon::current_num_threads(),
        error,
        seconds,
        output: output.to_owned(),
        preview,
    })
}
