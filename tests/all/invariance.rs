//! Results under rigid motions, scaling and tiling.
use super::util::{run, subset};
use glam::{DMat3, DVec3};
use iicurv::integrate::Integrator;
use iicurv::mesh::shapes::Shape;

fn k_of(store: &iicurv::store::ResultStore, v: usize) -> (f64, f64) {
    let r = store.get(v, 0);
    (r[0] as f64, r[1] as f64)
}

#[test]
fn translation_and_scale_change_nothing_but_units() {
    let mesh = Shape::Torus { major: 1.0, minor: 0.35 }.mesh(0.03);
    let eval = subset(&mesh, 0.2, 1);
    let base = run(&mesh, &eval, 0.12, 12.0, Integrator::Columns, 64);
    for (s, t) in [(1.0, DVec3::new(123.25, -7.5, 1e3)), (2.5, DVec3::ZERO), (0.01, DVec3::new(-4.0, 2.0, 9.0))] {
        let m2 = mesh.transformed(s, DMat3::IDENTITY, t);
        let other = run(&m2, &eval, 0.12 * s, 12.0, Integrator::Columns, 64);
        for v in (0..mesh.positions.len()).filter(|&v| eval[v]) {
            let (a1, a2) = k_of(&base, v);
            let (b1, b2) = k_of(&other, v);
            // Same grid coordinates up to rounding of the transform: agreement far below the
            // discretization error.
            assert!(
                (b1 * s - a1).abs() < 1e-3 * a1.abs().max(1.0) && (b2 * s - a2).abs() < 1e-3 * a1.abs().max(1.0),
                "s={s} v={v}: {a1} {a2} vs {b1} {b2}"
            );
        }
    }
}

#[test]
fn rotation_changes_results_only_by_the_discretization_error() {
    let shape = Shape::Ellipsoid { a: 1.0, b: 0.7, c: 0.5 };
    let mesh = shape.mesh(0.015);
    let eval = subset(&mesh, 0.1, 2);
    let rot = DMat3::from_euler(glam::EulerRot::XYZ, 0.3, -1.1, 2.0);
    let a = run(&mesh, &eval, 0.1, 16.0, Integrator::Columns, 192);
    let b = run(&mesh.transformed(1.0, rot, DVec3::new(0.1, 0.2, 0.3)), &eval, 0.1, 16.0, Integrator::Columns, 192);
    let (mut d, mut n) = (0.0, 0);
    for v in (0..mesh.positions.len()).filter(|&v| eval[v]) {
        let (a1, a2) = k_of(&a, v);
        let (b1, b2) = k_of(&b, v);
        d += (a1 - b1).powi(2) + (a2 - b2).powi(2);
        n += 2;
        // Normals rotate with the mesh.
        let ra = a.get(v, 0);
        let rb = b.get(v, 0);
        let na = rot * DVec3::new(ra[5] as f64, ra[6] as f64, ra[7] as f64);
        assert!(na.dot(DVec3::new(rb[5] as f64, rb[6] as f64, rb[7] as f64)) > 0.999);
    }
    let kmax = 1.0 / (0.5f64 * 0.5 / 1.0); // largest curvature of the ellipsoid, a/c²
    let rms = (d / n as f64).sqrt() / kmax;
    eprintln!("rotation: RMS change of k {:.3}% of max|k|", 100.0 * rms);
    assert!(rms < 0.015, "{rms}");
}

#[test]
fn one_tile_or_many_gives_identical_bits() {
    let mesh = Shape::Torus { major: 1.0, minor: 0.4 }.mesh(0.03);
    let eval = subset(&mesh, 0.3, 3);
    // r/h = 10 at r = 0.1: the torus spans ~300 columns; 1000 gives one tile, 40 gives 64.
    // Every estimator: the solid's (ball, sphere) and the surface's (patch, curve).
    use iicurv::estimate::Estimator;
    let run_all = |tile: i64| {
        let mut cfg = iicurv::job::JobConfig::ball(vec![0.1], 10.0, Integrator::Columns, tile);
        cfg.estimators = vec![Estimator::Ball, Estimator::Sphere, Estimator::Patch, Estimator::Curve];
        iicurv::job::run_at(&mesh, &cfg, &eval, &|_, _, _| {}).0
    };
    let (one, many) = (run_all(1000), run_all(40));
    for v in 0..mesh.positions.len() {
        for slot in 0..4 {
            let (a, b) = (one.get(v, slot), many.get(v, slot));
            assert!(a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits()), "vertex {v} slot {slot}: {a:?} vs {b:?}");
        }
    }
}

/// Regression: `ball-surface` moves its balls by up to half the radius, and the sphere
/// estimator reads a larger ball; the columns along x and y a tile builds must cover those
/// balls too (they covered the radius alone, and 27 vertices of this noisy torus differed
/// between tiles of 1000 and 40 columns).
#[test]
fn moved_and_grown_balls_do_not_depend_on_the_tiling() {
    use iicurv::estimate::Estimator;
    let clean = Shape::Torus { major: 1.0, minor: 0.4 }.mesh(0.03);
    let noisy = clean.with_normal_noise(0.02 * clean.bbox_diagonal(), 17);
    let eval = subset(&noisy, 0.5, 4);
    let ests = [Estimator::BallSurface, Estimator::Sphere];
    let one = super::util::run_estimators(&noisy, &eval, 0.3, 12.0, Integrator::Columns, 1000, &ests);
    for tile in [40, 24] {
        let many = super::util::run_estimators(&noisy, &eval, 0.3, 12.0, Integrator::Columns, tile, &ests);
        for (slot, est) in ests.iter().enumerate() {
            let differ = (0..noisy.positions.len())
                .filter(|&v| one.get(v, slot).iter().zip(many.get(v, slot)).any(|(x, y)| x.to_bits() != y.to_bits()))
                .count();
            assert_eq!(differ, 0, "{est:?}, tiles of {tile} columns: {differ} vertices differ from one tile");
        }
    }
}

/// Regression: with the torus scaled by 2.5 its lowest ring of vertices lies exactly on a grid
/// plane, and a column along y that ran along those facets took a wrong inside state at a tile
/// edge from the z-columns (k1 off by 2% at one vertex, only with 64-column tiles).
#[test]
fn regression_side_column_start_on_a_horizontal_facet() {
    let mesh = Shape::Torus { major: 1.0, minor: 0.35 }.mesh(0.03).transformed(2.5, DMat3::IDENTITY, DVec3::ZERO);
    let eval = subset(&mesh, 0.2, 1);
    let a = run(&mesh, &eval, 0.3, 12.0, Integrator::Columns, 64);
    let b = run(&mesh, &eval, 0.3, 12.0, Integrator::Columns, 1000);
    for v in 0..mesh.positions.len() {
        assert!(a.get(v, 0).iter().zip(b.get(v, 0)).all(|(x, y)| x.to_bits() == y.to_bits()), "vertex {v}");
    }
}

/// Flat faces on grid planes: the faces of a part that bound its bounding box always lie on
/// grid planes (the grid starts a whole number of steps below the box), and a column along x or
/// y then runs in a face's plane. Its start state, read from the z-columns at a point on the
/// face, must be the one just above the face (the column's own perturbation), although the
/// face's crossings there lie a few ulps above or below it. (Read by `z >= a`, the shared
/// `featuretype` differed at 178 of 1,722 vertices between tiles of 192 and 24 columns.)
#[test]
fn flat_faces_on_grid_planes_do_not_depend_on_the_tiling() {
    for shape in [Shape::RoundedCube { half: 0.5, radius: 0.2 }, Shape::Cylinder { radius: 0.5, length: 1.5 }] {
        let mesh = shape.mesh(0.03);
        let eval = subset(&mesh, 0.5, 2);
        let one = run(&mesh, &eval, 0.1, 12.0, Integrator::Columns, 1000);
        for tile in [48, 24] {
            let many = run(&mesh, &eval, 0.1, 12.0, Integrator::Columns, tile);
            let differ = (0..mesh.positions.len())
                .filter(|&v| one.get(v, 0).iter().zip(many.get(v, 0)).any(|(x, y)| x.to_bits() != y.to_bits()))
                .count();
            assert_eq!(differ, 0, "{shape:?}, tiles of {tile} columns: {differ} vertices differ from one tile");
        }
    }
}

/// Face orientation does not matter (even-odd occupancy): a mesh with every face inward, like
/// the shared `horse.ply`, gives the same results as the outward one (to the rounding of the
/// crossing heights, whose sum runs over the corners in another order), normals still outward.
#[test]
fn inverted_faces_give_identical_results() {
    let mesh = Shape::Ellipsoid { a: 1.0, b: 0.7, c: 0.5 }.mesh(0.03);
    let mut inv = mesh.clone();
    for t in &mut inv.triangles {
        t.swap(1, 2);
    }
    let eval = subset(&mesh, 0.3, 6);
    let a = run(&mesh, &eval, 0.1, 10.0, Integrator::Columns, 192);
    let b = run(&inv, &eval, 0.1, 10.0, Integrator::Columns, 192);
    for v in (0..mesh.positions.len()).filter(|&v| eval[v]) {
        assert!(
            a.get(v, 0).iter().zip(b.get(v, 0)).all(|(x, y)| (x - y).abs() <= 1e-4 * x.abs().max(1.0)),
            "vertex {v}: {:?} vs {:?}",
            a.get(v, 0),
            b.get(v, 0)
        );
        let r = a.get(v, 0);
        assert!(DVec3::new(r[5] as f64, r[6] as f64, r[7] as f64).dot(mesh.positions[v]) > 0.0);
    }
}
