//! `normal-field`, the derivative of the ball's normal field (`estimate::normal_field`): exact
//! up to the normals' own error on spheres, clean and coarse; ahead of `ball-surface` at the
//! same radius under noise; and the same records whatever the tiling and whichever path (in
//! memory, a job directory, shards) computed them.
use super::util::{bin, rms_error, write_mesh};
use iicurv::estimate::Estimator;
use iicurv::integrate::Integrator;
use iicurv::job::{self, JobConfig};
use iicurv::mesh::Mesh;
use iicurv::mesh::shapes::Shape;
use iicurv::store::ResultStore;

fn run(mesh: &Mesh, r: f64, ests: &[Estimator], tile: i64) -> ResultStore {
    let mut cfg = JobConfig::ball(vec![r], 16.0, Integrator::Columns, tile);
    cfg.estimators = ests.to_vec();
    job::run(mesh, &cfg, &|_, _, _| {}).0
}

/// RMS of k1 and k2 together against the exact curvature at the `clean` positions, relative to
/// max|k|, and the vertices without a value.
fn error(shape: &Shape, clean: &Mesh, store: &ResultStore, slot: usize) -> (f64, usize) {
    let (e1, e2, count) = rms_error(clean, store, slot, shape, 0.0);
    (((e1 * e1 + e2 * e2) / 2.0).sqrt(), clean.positions.len() - count)
}

/// On spheres the ball's normal is exact by symmetry and the fit is exact for exact normals:
/// what remains is the facets' (edge 0.024: 4 edges at r = 0.1) and the grid's. Elsewhere the
/// normal field's own change across ρ. Measured RMS (% of max|k|): sphere r = 0.1 / 0.2 / 0.4
/// 0.022 / 0.007 / 0.001; ellipsoid 1 × 0.7 × 0.5 r = 0.05 0.31, torus 1, 0.4 r = 0.1 0.36
/// (`ball-surface`: 0.066 / 0.023 / 0.010, 0.14, 0.13).
#[test]
fn nearly_exact_on_clean_and_coarse_spheres() {
    for (shape, r, bound) in [
        (Shape::Sphere { radius: 1.0 }, 0.1, 0.0004),
        (Shape::Sphere { radius: 1.0 }, 0.2, 0.00015),
        (Shape::Sphere { radius: 1.0 }, 0.4, 0.00005),
        (Shape::Ellipsoid { a: 1.0, b: 0.7, c: 0.5 }, 0.05, 0.004),
        (Shape::Torus { major: 1.0, minor: 0.4 }, 0.1, 0.0045),
    ] {
        let mesh = shape.mesh(0.024);
        let store = run(&mesh, r, &[Estimator::NormalField], 192);
        let (e, nan) = error(&shape, &mesh, &store, 0);
        eprintln!("{shape:?} normal-field r={r}: RMS {:.3}%, {nan} without a value", 100.0 * e);
        assert!(nan == 0 && e <= bound, "{shape:?} r={r}: {e} above {bound}, {nan} NaN");
    }
}

/// Noise along the normal of 0.5% and 2% of the diagonal (the compare-peers shapes' levels), at
/// the noisy vertices: the normal field's fit is more than twice as accurate as `ball-surface`
/// at the same radius, and every vertex has a value. Measured RMS (% of max|k|), normal-field /
/// ball-surface: sphere σ 2% r 0.4 1.91 / 13.0, torus σ 0.5% r 0.23 2.12 / 5.78, torus σ 2%
/// r 0.33 4.83 / 14.4 (with one vertex per sample cell instead of the cell's means, 2.17, 2.35
/// and 5.82; with the vertex's own ball normal as the frame everywhere, 26 and 12 vertices of
/// the σ 2% meshes had no value).
#[test]
fn ahead_of_ball_surface_under_noise() {
    let sphere = Shape::Sphere { radius: 1.0 };
    let torus = Shape::Torus { major: 1.0, minor: 0.4 };
    for (shape, sigma, r, bound) in [(&sphere, 0.02, 0.4, 0.023), (&torus, 0.005, 0.23, 0.026), (&torus, 0.02, 0.33, 0.058)] {
        let clean = shape.mesh(0.024);
        let noisy = clean.with_normal_noise(sigma * clean.bbox_diagonal(), 17);
        let store = run(&noisy, r, &[Estimator::NormalField, Estimator::BallSurface], 192);
        let ((field, nan), (surface, _)) = (error(shape, &clean, &store, 0), error(shape, &clean, &store, 1));
        eprintln!(
            "{shape:?} σ {:.1}% r {r}: normal-field {:.2}% ({nan} without a value), ball-surface {:.2}%",
            100.0 * sigma,
            100.0 * field,
            100.0 * surface
        );
        assert!(field <= bound && field < 0.5 * surface, "{shape:?} σ {sigma} r {r}: {field} against {surface}");
        assert_eq!(nan, 0, "vertices without a value");
    }
}

/// Tiles of 24 columns give the records of tiles of 192, bit for bit.
#[test]
fn the_tiling_changes_no_bit() {
    let clean = Shape::Torus { major: 1.0, minor: 0.4 }.mesh(0.03);
    let noisy = clean.with_normal_noise(0.005 * clean.bbox_diagonal(), 5);
    let (a, b) = (run(&noisy, 0.2, &[Estimator::NormalField], 192), run(&noisy, 0.2, &[Estimator::NormalField], 24));
    let differ =
        (0..noisy.positions.len()).filter(|&v| a.get(v, 0).iter().zip(b.get(v, 0)).any(|(x, y)| x.to_bits() != y.to_bits())).count();
    assert_eq!(differ, 0, "vertices that differ with tiles of 24 columns");
}

/// The job directory's records (the command line, in one process and in two shards and a
/// merge) are the in-memory run's, value for value.
#[test]
fn a_job_directory_and_shards_give_the_in_memory_records() {
    let d = tempfile::tempdir().unwrap();
    let clean = Shape::Torus { major: 1.0, minor: 0.4 }.mesh(0.03);
    let noisy = clean.with_normal_noise(0.005 * clean.bbox_diagonal(), 5);
    let input = d.path().join("torus.ply");
    write_mesh(&noisy, &input, false);
    let (r, one, sharded) = (0.2, d.path().join("one.csv"), d.path().join("sharded.csv"));
    let curvature = |out: &std::path::Path, extra: &[&str]| {
        let o = std::process::Command::new(bin())
            .arg("curvature")
            .arg(&input)
            .arg("-o")
            .arg(out)
            .args(["--radius", &r.to_string(), "--estimator", "normal-field", "--tile-columns", "40"])
            .args(extra)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    };
    curvature(&one, &[]);
    let job = d.path().join("job");
    let job = job.to_str().unwrap();
    curvature(&sharded, &["--job", job, "--shard", "1/2"]);
    curvature(&sharded, &["--job", job, "--shard", "2/2"]);
    assert_eq!(std::fs::read(&one).unwrap(), std::fs::read(&sharded).unwrap(), "two shards and one process");
    // The mesh as the command line read it (the file holds `f32` positions).
    let (read, _) = iicurv::read_mesh(&input).unwrap();
    let store = run(&read, r, &[Estimator::NormalField], 192);
    let text = std::fs::read_to_string(&one).unwrap();
    let mut rows = 0;
    for line in text.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        let v: usize = f[0].parse().unwrap();
        let rec = store.get(v, 0);
        for (k, value) in f[4..].iter().enumerate() {
            let x: f32 = value.parse().unwrap();
            assert!(x.to_bits() == rec[k].to_bits() || (x.is_nan() && rec[k].is_nan()), "vertex {v} field {k}: {x} against {}", rec[k]);
        }
        rows += 1;
    }
    assert_eq!(rows, noisy.positions.len());
}
