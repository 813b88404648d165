//! Test helpers: running the pipeline on a generated shape, vertex subsets, the binary.
use iicurv::estimate::Estimator;
use iicurv::integrate::Integrator;
use iicurv::job::{self, JobConfig};
use iicurv::mesh::Mesh;
use iicurv::mesh::shapes::SplitMix;
use iicurv::store::ResultStore;

/// Runs the ball estimator at one radius on the vertices marked in `eval`.
pub fn run(mesh: &Mesh, eval: &[bool], radius: f64, n: f64, integrator: Integrator, tile_cols: i64) -> ResultStore {
    run_estimators(mesh, eval, radius, n, integrator, tile_cols, &[Estimator::Ball])
}

/// [`run`] with the estimators `ests` instead (slot k of the store is `ests[k]`).
pub fn run_estimators(
    mesh: &Mesh,
    eval: &[bool],
    radius: f64,
    n: f64,
    integrator: Integrator,
    tile_cols: i64,
    ests: &[Estimator],
) -> ResultStore {
    let mut cfg = JobConfig::ball(vec![radius], n, integrator, tile_cols);
    cfg.estimators = ests.to_vec();
    job::run_at(mesh, &cfg, eval, &|_, _, _| {}).0
}

/// Runs the ball, sphere (eq. 22) and sphere-triangulation estimators at one radius (slots 0,
/// 1 and 2 of the store).
pub fn run_ball_and_sphere(mesh: &Mesh, eval: &[bool], radius: f64, n: f64) -> ResultStore {
    run_estimators(mesh, eval, radius, n, Integrator::Columns, 192, &[Estimator::Ball, Estimator::Sphere, Estimator::SphereTri])
}

/// A seeded random subset of about `frac` of the vertices.
pub fn subset(mesh: &Mesh, frac: f64, seed: u64) -> Vec<bool> {
    let mut rng = SplitMix(seed);
    (0..mesh.positions.len()).map(|_| rng.uniform() < frac).collect()
}

/// Path of the built `iicurv` binary.
pub fn bin() -> std::path::PathBuf {
    env!("CARGO_BIN_EXE_iicurv").into()
}

/// Runs the built `iicurv` binary with `args`, asserts that it succeeded (showing its stderr
/// otherwise), and returns its stdout and stderr.
pub fn iicurv(args: &[&dyn AsRef<std::ffi::OsStr>]) -> (String, String) {
    let o = std::process::Command::new(bin()).args(args.iter().map(|a| a.as_ref())).output().unwrap();
    let (out, err) = (String::from_utf8_lossy(&o.stdout).into_owned(), String::from_utf8_lossy(&o.stderr).into_owned());
    assert!(o.status.success(), "iicurv {:?}: {err}", args.iter().map(|a| a.as_ref()).collect::<Vec<_>>());
    (out, err)
}

/// The directory of the shared real meshes, or `None` (with a loud note) when it is absent.
pub fn shared_dir() -> Option<std::path::PathBuf> {
    let d = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/meshes");
    if d.is_dir() {
        Some(d)
    } else {
        use std::io::Write;
        let _ = writeln!(std::io::stderr(), "SKIPPED: {} is absent; real-mesh test not run", d.display());
        None
    }
}

/// The shared real meshes, or `None` (with a loud note) when they are not on this machine.
pub fn shared_mesh(name: &str) -> Option<std::path::PathBuf> {
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/meshes").join(name);
    if p.exists() {
        Some(p)
    } else {
        // Written to the stderr handle itself, which the test harness does not capture, so that
        // the skip shows in every run.
        use std::io::Write;
        let _ = writeln!(std::io::stderr(), "SKIPPED: {} is absent; real-mesh test not run", p.display());
        None
    }
}

/// Writes `mesh` as a plain PLY file.
pub fn write_mesh(mesh: &Mesh, path: &std::path::Path, ascii: bool) {
    let mut f = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    iicurv::output::ply::write_mesh(&mut f, mesh.polygon_mesh(), ascii).unwrap();
}

/// RMS errors of k1 and k2 in slot `slot` of `store` against a shape's exact curvature,
/// relative to max |k| over the compared vertices, and the number compared (the test oracle:
/// [`Shape::rms_error`] over the store's values).
pub fn rms_error(mesh: &Mesh, store: &ResultStore, slot: usize, shape: &iicurv::mesh::shapes::Shape, margin: f64) -> (f64, f64, usize) {
    shape.rms_error(&mesh.positions, |v| Some(store.get(v, slot)).filter(|r| !r[0].is_nan()).map(|r| (r[0] as f64, r[1] as f64)), margin)
}

/// The ends of the edges with one face (the rims of holes and open sheets), two per edge.
pub fn rim_vertices(mesh: &Mesh) -> Vec<glam::DVec3> {
    let mut keys: Vec<(u32, u32)> =
        mesh.triangles.iter().flat_map(|t| (0..3).map(move |k| (t[k].min(t[(k + 1) % 3]), t[k].max(t[(k + 1) % 3])))).collect();
    keys.sort_unstable();
    keys.chunk_by(|x, y| x == y)
        .filter(|run| run.len() == 1)
        .flat_map(|run| [mesh.positions[run[0].0 as usize], mesh.positions[run[0].1 as usize]])
        .collect()
}
