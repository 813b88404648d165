//! Error against the exact smooth curvature on analytic shapes, shrinking with refinement.
//!
//! Bounds: the measured errors with a margin, far inside the targets for r = 0.1 on the
//! unit sphere and the 1 × 0.7 × 0.5 ellipsoid (RMS of k1 and k2 ≤ 3% of max|k| at r/h = 16,
//! ≤ 1% at r/h = 32). With the anisotropic control of the `columns` integrator (measured, max
//! of k1 and k2 at r/h = 8 / 16 / 32): sphere 0.40 / 0.29 / 0.28%, ellipsoid 0.59 / 0.58 /
//! 0.58%, torus 0.43 / 0.41 / 0.41% (before it: 1.19 / 0.34 / 0.28, 1.09 / 0.65 / 0.59, 2.69 /
//! 0.88 / 0.48): the grid's error is below eq. 27's own bias from r/h = 8 on. Meshes have edges of 0.01 (sagitta 1.3e-5, far
//! below h/32 = 3e-3) so that the discretization of the kernel, not the facets, is measured.
use super::util::{rms_error, run, subset};
use iicurv::integrate::Integrator;
use iicurv::mesh::shapes::Shape;

fn table(shape: Shape, integrator: Integrator, ns: &[f64], bounds: &[f64], radius: f64, margin: f64) {
    let mesh = shape.mesh(0.01);
    let eval = subset(&mesh, 0.15, 11);
    let mut prev = f64::INFINITY;
    for (&n, &bound) in ns.iter().zip(bounds) {
        let store = run(&mesh, &eval, radius, n, integrator, 192);
        let (e1, e2, count) = rms_error(&mesh, &store, 0, &shape, margin);
        eprintln!("{shape:?} {integrator:?} r={radius} r/h={n}: RMS k1 {:.3}% k2 {:.3}% ({count} vertices)", 100.0 * e1, 100.0 * e2);
        assert!(count > 1000);
        assert!(e1 <= bound && e2 <= bound, "{shape:?} {integrator:?} r/h={n}: {e1} {e2} above {bound}");
        // Below 0.6% the floor is reached (eq. 27's own O(r) bias, 0.58% on the ellipsoid, and
        // the facets), so only errors above it must shrink.
        let e = e1.max(e2);
        assert!(e < prev || e < 0.006, "error must shrink with refinement: {e} after {prev}");
        prev = e;
    }
}

#[test]
fn sphere_columns_meets_targets() {
    table(Shape::Sphere { radius: 1.0 }, Integrator::Columns, &[8.0, 16.0, 32.0], &[0.006, 0.004, 0.004], 0.1, 0.0);
}

#[test]
fn ellipsoid_columns_meets_targets() {
    table(Shape::Ellipsoid { a: 1.0, b: 0.7, c: 0.5 }, Integrator::Columns, &[8.0, 16.0, 32.0], &[0.008, 0.008, 0.008], 0.1, 0.0);
}

#[test]
fn torus_columns_converges() {
    table(Shape::Torus { major: 1.0, minor: 0.4 }, Integrator::Columns, &[8.0, 16.0, 32.0], &[0.006, 0.006, 0.006], 0.1, 0.0);
}

#[test]
fn sphere_and_ellipsoid_fft_converge() {
    // The paper's method with exact sub-voxel kernel taps: measured sphere 14.2% / 4.7%,
    // ellipsoid 2.2% / 0.8%.
    table(Shape::Sphere { radius: 1.0 }, Integrator::Fft, &[8.0, 16.0], &[0.2, 0.07], 0.1, 0.0);
    table(Shape::Ellipsoid { a: 1.0, b: 0.7, c: 0.5 }, Integrator::Fft, &[8.0, 16.0], &[0.04, 0.015], 0.1, 0.0);
}

/// On a cylinder k1 = 1/R along the circle and k2 = 0 along the axis, away from the caps.
#[test]
fn cylinder_directions_and_values() {
    let (radius, length, r) = (0.5, 3.0, 0.1);
    let shape = Shape::Cylinder { radius, length };
    let mesh = shape.mesh(0.01);
    let eval = subset(&mesh, 0.2, 5);
    for n in [16.0, 32.0] {
        let store = run(&mesh, &eval, r, n, Integrator::Columns, 192);
        let (mut worst_dir, mut e1, mut e2, mut count) = (1.0f64, 0.0, 0.0, 0);
        for (v, p) in mesh.positions.iter().enumerate() {
            let Some((k1, k2, Some(t))) = shape.exact(*p, r + 0.05) else { continue };
            let rec = store.get(v, 0);
            if rec[0].is_nan() {
                continue;
            }
            let d1 = glam::DVec3::new(rec[8] as f64, rec[9] as f64, rec[10] as f64);
            let nrm = glam::DVec3::new(rec[5] as f64, rec[6] as f64, rec[7] as f64);
            worst_dir = worst_dir.min(d1.dot(t).abs());
            assert!(nrm.dot(glam::DVec3::new(p.x, p.y, 0.0).normalize()) > 0.999, "normal must point out");
            e1 += (rec[0] as f64 - k1).powi(2);
            e2 += (rec[1] as f64 - k2).powi(2);
            count += 1;
        }
        let (e1, e2) = ((e1 / count as f64).sqrt() * radius, (e2 / count as f64).sqrt() * radius);
        eprintln!(
            "cylinder r/h={n}: RMS k1 {:.3}% k2 {:.3}% of 1/R, worst |d1·t| {worst_dir:.5} ({count} vertices)",
            100.0 * e1,
            100.0 * e2
        );
        assert!(count > 1000);
        // Measured: 0.13% / 0.32% at r/h = 16 and 32.
        assert!(e1 < 0.005 && e2 < 0.005, "{e1} {e2}");
        assert!(worst_dir > 0.99, "d1 must follow the circle: {worst_dir}");
    }
}

/// The sphere neighbourhood (Thm 4 inverted) with both integrators, moments by eq. 22 from the
/// ball's and the paper's hierarchical sphere triangulation, on the same shapes: both converge
/// and they agree. Measured triangulation errors at r/h = 16 / 32: sphere 3.06/2.80% →
/// 1.42/1.18%, ellipsoid 1.06/0.61% → 0.85/0.30%, torus 1.12/0.96% → 0.51/0.55%.
#[test]
fn sphere_estimator_converges() {
    use super::util::run_ball_and_sphere;
    for (shape, bounds) in [
        // Measured at r/h = 16 / 32: sphere 2.12/2.16% → 0.42/0.45%, ellipsoid 1.05/0.46% →
        // 0.85/0.09%, torus 0.88/0.71% → 0.38/0.14% (the ball: 0.29/0.26% → 0.28/0.27% etc.).
        (Shape::Sphere { radius: 1.0 }, [0.025, 0.008]),
        (Shape::Ellipsoid { a: 1.0, b: 0.7, c: 0.5 }, [0.013, 0.01]),
        (Shape::Torus { major: 1.0, minor: 0.4 }, [0.011, 0.005]),
    ] {
        let mesh = shape.mesh(0.01);
        let eval = subset(&mesh, 0.1, 12);
        let mut prev = f64::INFINITY;
        for (n, bound) in [16.0, 32.0].into_iter().zip(bounds) {
            let store = run_ball_and_sphere(&mesh, &eval, 0.1, n);
            let (b1, b2, _) = rms_error(&mesh, &store, 0, &shape, 0.0);
            let (e1, e2, count) = rms_error(&mesh, &store, 1, &shape, 0.0);
            let (t1, t2, _) = rms_error(&mesh, &store, 2, &shape, 0.0);
            eprintln!(
                "{shape:?} sphere estimator r/h={n}: RMS k1 {:.3}% k2 {:.3}% (triangulation {:.3}% {:.3}%; ball {:.3}% {:.3}%, {count} vertices)",
                100.0 * e1,
                100.0 * e2,
                100.0 * t1,
                100.0 * t2,
                100.0 * b1,
                100.0 * b2
            );
            assert!(count > 1000);
            assert!(e1 <= bound && e2 <= bound, "{shape:?} r/h={n}: {e1} {e2} above {bound}");
            let e = e1.max(e2);
            assert!(e < prev || e < 0.005, "error must shrink with refinement: {e} after {prev}");
            prev = e;
            // The paper's triangulation integrator: within 2 × the bound, and agreeing with the
            // eq. 22 one to within the two errors (RMS of the difference, % of max|k|).
            assert!(t1 <= 2.0 * bound && t2 <= 2.0 * bound, "{shape:?} triangulation r/h={n}: {t1} {t2}");
            let (mut d2, mut kmax, mut cnt) = (0.0, 0.0f64, 0.0);
            for (v, p) in mesh.positions.iter().enumerate() {
                let (a, b) = (store.get(v, 1), store.get(v, 2));
                if a[0].is_nan() || b[0].is_nan() {
                    continue;
                }
                let (k1, k2, _) = shape.exact(*p, 0.0).unwrap();
                kmax = kmax.max(k1.abs()).max(k2.abs());
                d2 += ((a[0] - b[0]) as f64).powi(2) + ((a[1] - b[1]) as f64).powi(2);
                cnt += 2.0;
            }
            let diff = (d2 / cnt).sqrt() / kmax;
            eprintln!("  sphere integrators differ by {:.3}% RMS", 100.0 * diff);
            assert!(diff <= e1.max(e2) + t1.max(t2), "{shape:?} r/h={n}: the two sphere integrators differ by {diff}");
        }
    }
}

/// The surface patch (Thm 6) and intersection curve (Thm 5) estimators, on exact triangle
/// clipping, converge as r → 0 with the mesh refined. Their error has two parts: the O(r) term
/// the expansions drop (the surface's cubic terms), and the facets' O((e/r)²) for edges e (the
/// estimators measure the mesh as it is). With e = r/10 the second is constant, about 0.45% on
/// the sphere, so the error shrinks with r down to that floor; halving e at r = 0.1 then cuts
/// it. Measured (RMS k1/k2, % of max|k|), r = 0.2 / 0.1 / 0.05, e = r/10: patch sphere 0.45/0.45
/// flat, ellipsoid 2.05/0.80 → 0.50/0.28 → 0.14/0.22, torus 1.27/0.58 → 0.44/0.56 → 0.24/0.56;
/// curve sphere 0.31/0.14 flat, ellipsoid 2.18/0.49 → 0.56/0.15 → 0.14/0.07, torus 0.78/0.21 →
/// 0.25/0.19 → 0.16/0.19; at r = 0.1 with e = 0.005 the sphere drops to 0.11/0.11 (patch) and
/// 0.08/0.04 (curve).
fn surface_errors(shape: &Shape, r: f64, edge: f64) -> [(f64, f64); 2] {
    use iicurv::estimate::Estimator;
    let mesh = shape.mesh(edge);
    let eval = subset(&mesh, 3000.0 / mesh.positions.len() as f64, 13);
    let mut cfg = iicurv::job::JobConfig::ball(vec![r], 16.0, Integrator::Columns, 192);
    cfg.estimators = vec![Estimator::Patch, Estimator::Curve];
    let store = iicurv::job::run_at(&mesh, &cfg, &eval, &|_, _, _| {}).0;
    [0, 1].map(|slot| {
        let (e1, e2, count) = rms_error(&mesh, &store, slot, shape, 0.0);
        eprintln!(
            "{shape:?} {} r={r} edge={edge}: RMS k1 {:.3}% k2 {:.3}% ({count} vertices)",
            ["patch", "curve"][slot],
            100.0 * e1,
            100.0 * e2
        );
        assert!(count > 2000);
        (e1, e2)
    })
}

#[test]
fn patch_and_curve_converge() {
    for shape in [Shape::Sphere { radius: 1.0 }, Shape::Ellipsoid { a: 1.0, b: 0.7, c: 0.5 }, Shape::Torus { major: 1.0, minor: 0.4 }] {
        let mut prev = [f64::INFINITY; 2];
        let mut at_01 = [0.0; 2];
        for (r, bound) in [(0.2, 0.03), (0.1, 0.01), (0.05, 0.007)] {
            for (k, (e1, e2)) in surface_errors(&shape, r, r / 10.0).into_iter().enumerate() {
                let e = e1.max(e2);
                assert!(e <= bound, "{shape:?} estimator {k} r={r}: {e} above {bound}");
                assert!(
                    e < prev[k] || e < 0.006,
                    "{shape:?} estimator {k}: error must shrink with r to the facet floor: {e} after {}",
                    prev[k]
                );
                prev[k] = e;
                if r == 0.1 {
                    at_01[k] = e;
                }
            }
        }
        // The facet term: on the sphere, where the expansions are exact and the facets are all
        // the error, halving the edge at r = 0.1 cuts the error about 4×. (Elsewhere the O(r)
        // term dominates at r = 0.1, and the facet term partly cancels it.)
        if matches!(shape, Shape::Sphere { .. }) {
            for (k, (e1, e2)) in surface_errors(&shape, 0.1, 0.005).into_iter().enumerate() {
                let e = e1.max(e2);
                assert!(e <= 0.35 * at_01[k], "{shape:?} estimator {k}: edge 0.005 gives {e} against {} at 0.01", at_01[k]);
            }
        }
    }
}

/// The offset-robust ball on clean meshes: it converges too, with a larger O(r) bias than
/// eq. 27 (measured RMS k1/k2 at r/h = 16 → 32: sphere 0.20/0.31% → 0.24/0.26%, ellipsoid
/// 1.11/0.53% → 1.05/0.42%, torus 1.05/1.02% → 0.65/0.39%).
#[test]
fn ball_robust_converges() {
    use iicurv::estimate::Estimator;
    for (shape, bounds) in [
        // Measured at r/h = 16 and 32: sphere 0.26%, ellipsoid 1.05%, torus 0.61% (max of k1, k2).
        (Shape::Sphere { radius: 1.0 }, [0.004, 0.004]),
        (Shape::Ellipsoid { a: 1.0, b: 0.7, c: 0.5 }, [0.012, 0.012]),
        (Shape::Torus { major: 1.0, minor: 0.4 }, [0.008, 0.008]),
    ] {
        let mesh = shape.mesh(0.01);
        let eval = subset(&mesh, 0.1, 21);
        for (n, bound) in [16.0, 32.0].into_iter().zip(bounds) {
            let mut cfg = iicurv::job::JobConfig::ball(vec![0.1], n, Integrator::Columns, 192);
            cfg.estimators = vec![Estimator::BallRobust];
            let store = iicurv::job::run_at(&mesh, &cfg, &eval, &|_, _, _| {}).0;
            let (e1, e2, count) = rms_error(&mesh, &store, 0, &shape, 0.0);
            eprintln!("{shape:?} ballrobust r/h={n}: RMS k1 {:.3}% k2 {:.3}% ({count} vertices)", 100.0 * e1, 100.0 * e2);
            assert!(count > 1000 && e1 <= bound && e2 <= bound, "{shape:?} r/h={n}: {e1} {e2} above {bound}");
            // The vertices lie on the surface: the estimated offset is a small part of h.
            let h = 0.1 / n;
            let worst = (0..mesh.positions.len()).filter(|&v| eval[v]).map(|v| store.get(v, 0)[4].abs() as f64).fold(0.0, f64::max);
            assert!(worst < 0.1 * h, "{shape:?}: offset {worst} on a clean mesh");
        }
    }
}

/// The ball on the surface seen at scale r (`ball-surface`): exact on the sphere at every r < R,
/// so its error does not grow with r there, and unbiased on a coarse mesh, whose vertices sit
/// outside the inscribed facets. On a 50k-triangle mesh (edge 0.024), r/h = 16, measured RMS
/// k1/k2 (% of max|k|): sphere r = 0.1 (4 edges) 0.066 / 0.048, r = 0.2 0.023 / 0.018, r = 0.4
/// 0.010 / 0.004; ellipsoid 1 × 0.7 × 0.5 r = 0.05 0.14 / 0.04; torus 1, 0.4 r = 0.1 0.13 / 0.15
/// (before the anisotropic control: 0.13 / 0.06 / 0.03, 0.42, 0.82 / 1.00); torus r = 0.35
/// (k1·r = 0.875, the edge of the model's table) 1.34 / 1.58 (3.99 / 0.44 when the table
/// stopped at |H| + g = 1 and this fell back to the leading-order anisotropy).
#[test]
fn ball_surface_is_exact_on_spheres_and_coarse_meshes() {
    use iicurv::estimate::Estimator;
    for (shape, r, bound) in [
        (Shape::Sphere { radius: 1.0 }, 0.1, 0.001),
        (Shape::Sphere { radius: 1.0 }, 0.2, 0.0004),
        (Shape::Sphere { radius: 1.0 }, 0.4, 0.0002),
        (Shape::Ellipsoid { a: 1.0, b: 0.7, c: 0.5 }, 0.05, 0.002),
        (Shape::Torus { major: 1.0, minor: 0.4 }, 0.1, 0.002),
        (Shape::Torus { major: 1.0, minor: 0.4 }, 0.35, 0.017),
    ] {
        let mesh = shape.mesh(0.024);
        let eval = subset(&mesh, 3000.0 / mesh.positions.len() as f64, 31);
        let mut cfg = iicurv::job::JobConfig::ball(vec![r], 16.0, Integrator::Columns, 192);
        cfg.estimators = vec![Estimator::BallSurface];
        let store = iicurv::job::run_at(&mesh, &cfg, &eval, &|_, _, _| {}).0;
        let (e1, e2, count) = rms_error(&mesh, &store, 0, &shape, 0.0);
        eprintln!("{shape:?} ballsurface r={r}: RMS k1 {:.3}% k2 {:.3}% ({count} vertices)", 100.0 * e1, 100.0 * e2);
        assert!(count > 2000 && e1 <= bound && e2 <= bound, "{shape:?} r={r}: {e1} {e2} above {bound}");
    }
}
