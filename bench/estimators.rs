//! Time and accuracy of each estimator through the same tiled pipeline, on a generated ellipsoid
//! (semi-axes 1, 0.7, 0.5, edge 0.01: ~164k vertices) at r = 0.1, r/h = 16, and on the same
//! ellipsoid with normal noise of 0.5% of the bounding-box diagonal. The moments of the solid
//! are shared: `ball` and `ballrobust` cost one ball integration, `sphere` two more, the
//! surface estimators clip the mesh's triangles. Run by `scripts/bench.sh`; prints Markdown.
use iicurv::estimate::Estimator;
use iicurv::integrate::Integrator;
use iicurv::job::{JobConfig, run};
use iicurv::mesh::shapes::Shape;
use std::time::Instant;

fn main() {
    let shape = Shape::Ellipsoid { a: 1.0, b: 0.7, c: 0.5 };
    let clean = shape.mesh(0.01);
    let noisy = clean.with_normal_noise(0.005 * clean.bbox_diagonal(), 5);
    let threads = rayon::current_num_threads();
    println!("| estimator | vertices | wall s | vertices/s/core | RMS k1 / k2 clean | RMS k1 / k2 noisy σ 0.5% diag |");
    println!("|---|---|---|---|---|---|");
    for e in [
        Estimator::Ball,
        Estimator::BallRobust,
        Estimator::BallSurface,
        Estimator::Sphere,
        Estimator::SphereTri,
        Estimator::Patch,
        Estimator::Curve,
    ] {
        let mut cfg = JobConfig::ball(vec![0.1], 16.0, Integrator::Columns, JobConfig::DEFAULT_TILE_COLS);
        cfg.estimators = vec![e];
        let t = Instant::now();
        let (store, rep) = run(&clean, &cfg, &|_, _, _| {});
        let secs = t.elapsed().as_secs_f64();
        let (c1, c2, _) = shape.rms_error(
            &clean.positions,
            |v| Some(store.get(v, 0)).filter(|r| !r[0].is_nan()).map(|r| (r[0] as f64, r[1] as f64)),
            0.0,
        );
        let (noisy_store, _) = run(&noisy, &cfg, &|_, _, _| {});
        // Errors at the noisy vertices against the clean surface's curvature there.
        let (mut s1, mut s2, mut kmax, mut n) = (0.0, 0.0, 0.0f64, 0);
        for (v, p) in clean.positions.iter().enumerate() {
            let rec = noisy_store.get(v, 0);
            let (k1, k2, _) = shape.exact(*p, 0.0).unwrap();
            kmax = kmax.max(k1.abs());
            if rec[0].is_finite() {
                s1 += (rec[0] as f64 - k1).powi(2);
                s2 += (rec[1] as f64 - k2).powi(2);
                n += 1;
            }
        }
        let (n1, n2) = ((s1 / n as f64).sqrt() / kmax, (s2 / n as f64).sqrt() / kmax);
        println!(
            "| {} | {} | {secs:.2} | {:.0} | {:.2}% / {:.2}% | {:.1}% / {:.1}% |",
            e.name(),
            rep[0].evaluated,
            rep[0].evaluated as f64 / secs / threads as f64,
            100.0 * c1,
            100.0 * c2,
            100.0 * n1,
            100.0 * n2
        );
    }
}
