//! Surfaces that do not bound a solid, against the exact curvature (`ball`, and `ball-surface`
//! where named): spheres and tori with holes
//! punched, an open hemisphere, an open paraboloid height field, and a shell thinner than the
//! ball. Holes are punched by removing the faces whose centroid is within the hole radius of a
//! centre; "flagged" means a `cover` below [`COVERED`].
use super::util::{iicurv, run, run_estimators, subset};
use glam::DVec3;
use iicurv::estimate::Estimator;
use iicurv::integrate::Integrator;
use iicurv::mesh::Mesh;
use iicurv::mesh::shapes::Shape;
use iicurv::store::ResultStore;
use iicurv::store::schema::COVERED;

/// `mesh` without the faces whose centroid lies within `radius[i]` of `centre[i]`.
fn punch(mesh: &Mesh, holes: &[(DVec3, f64)]) -> Mesh {
    let keep = |t: &&[u32; 3]| {
        let c = t.iter().map(|&v| mesh.positions[v as usize]).sum::<DVec3>() / 3.0;
        holes.iter().all(|&(h, r)| c.distance(h) > r)
    };
    Mesh::from_triangles(mesh.positions.clone(), mesh.triangles.iter().filter(keep).copied().collect())
}

/// Ten hole centres spread over the surface of `shape` (a Fibonacci spiral projected onto it),
/// with radii from 0.5 r to 2 r.
fn holes(mesh: &Mesh, r: f64) -> Vec<(DVec3, f64)> {
    (0..10)
        .map(|i| {
            let z = 1.0 - (2.0 * i as f64 + 1.0) / 10.0;
            let phi = i as f64 * std::f64::consts::PI * (3.0 - 5f64.sqrt());
            let d = DVec3::new((1.0 - z * z).sqrt() * phi.cos(), (1.0 - z * z).sqrt() * phi.sin(), z);
            let v = mesh.positions.iter().copied().max_by(|a, b| a.normalize().dot(d).total_cmp(&b.normalize().dot(d))).unwrap();
            (v, r * (0.5 + 1.5 * i as f64 / 9.0))
        })
        .collect()
}

/// k1, k2 and cover of vertex `v` (slot 0), `None` without a value.
fn value(store: &ResultStore, v: usize) -> Option<(f64, f64, f64)> {
    let r = store.get(v, 0);
    (!r[0].is_nan()).then(|| (r[0] as f64, r[1] as f64, r[11] as f64))
}

/// RMS of the k1 and k2 errors over `vs`, relative to `kmax`.
fn rms(vs: &[(f64, f64, f64, f64)], kmax: f64) -> f64 {
    let s: f64 = vs.iter().map(|&(a, b, e1, e2)| (a - e1).powi(2) + (b - e2).powi(2)).sum();
    (s / (2 * vs.len().max(1)) as f64).sqrt() / kmax
}

/// Vertices among `eval` whose records (slot 0) differ between two stores, bit for bit.
fn differing(a: &ResultStore, b: &ResultStore, eval: &[bool]) -> usize {
    (0..eval.len()).filter(|&v| eval[v] && a.get(v, 0).map(f32::to_bits) != b.get(v, 0).map(f32::to_bits)).count()
}

/// Distance from each vertex to the nearest vertex of a boundary edge (brute force over the rim).
fn rim_distance(mesh: &Mesh) -> Vec<f64> {
    let rim = super::util::rim_vertices(mesh);
    mesh.positions.iter().map(|p| rim.iter().map(|q| q.distance(*p)).fold(f64::INFINITY, f64::min)).collect()
}

/// Holes punched in a closed shape: far from the holes the values of `est` are the closed
/// mesh's (within its own error against the truth), near them every value is either flagged or
/// close to the truth, and none depends on the tiling.
fn holed(shape: Shape, r: f64, est: Estimator) {
    let closed = shape.mesh(0.01);
    let hs = holes(&closed, r);
    let open = punch(&closed, &hs);
    let eval = subset(&closed, 0.3, 3);
    let run = |m: &Mesh, tile: i64| run_estimators(m, &eval, r, 16.0, Integrator::Columns, tile, &[est]);
    let (a, b) = (run(&closed, 192), run(&open, 192));
    // Tiles of 24 columns (the halo then holds most of each tile) give the same records.
    let fine = run(&open, 24);
    assert_eq!(differing(&b, &fine, &eval), 0, "{shape:?}: vertices that differ with tiles of 24 columns");
    let used = open.referenced();
    let dist = rim_distance(&open);
    let (mut far_closed, mut far_open, mut near, mut flagged, mut far_flagged, mut kmax) = (vec![], vec![], vec![], 0, 0, 0.0f64);
    for v in (0..closed.positions.len()).filter(|&v| eval[v] && used[v]) {
        let (e1, e2, _) = shape.exact(closed.positions[v], 0.0).unwrap();
        kmax = kmax.max(e1.abs()).max(e2.abs());
        let (c, o) = (value(&a, v).unwrap(), value(&b, v).expect("every vertex of the holed mesh has a value"));
        if dist[v] > (reach(est) + 1.0) * r {
            far_closed.push((c.0, c.1, e1, e2));
            far_open.push((o.0, o.1, e1, e2));
            far_flagged += (o.2 < COVERED) as usize;
        } else if dist[v] < r {
            if o.2 < COVERED {
                flagged += 1;
            } else {
                near.push((o.0, o.1, e1, e2));
            }
        }
    }
    let (ec, eo, en) = (rms(&far_closed, kmax), rms(&far_open, kmax), rms(&near, kmax));
    eprintln!(
        "{est:?}, {shape:?} with 10 holes, r = {r}: far from the holes {} vertices, RMS {:.3}% (closed {:.3}%); within r: {} flagged, {} trusted with RMS {:.2}%",
        far_open.len(),
        100.0 * eo,
        100.0 * ec,
        flagged,
        near.len(),
        100.0 * en
    );
    assert!(far_open.len() > 1000 && flagged > 100);
    assert!(far_flagged * 200 <= far_open.len(), "{far_flagged} vertices far from the holes are flagged");
    assert!(eo <= ec * 1.02 + 1e-4, "far from the holes: {eo} against the closed mesh's {ec}");
    // Trusted values near a hole are as good as the closed mesh's (its RMS is below 1%).
    assert!(en <= 0.015, "trusted values within r of a hole: RMS {en}");
    for &(k1, k2, e1, e2) in &near {
        assert!((k1 - e1).abs().max((k2 - e2).abs()) <= 0.1 * kmax, "unflagged wild value near a hole: {k1} {k2} vs {e1} {e2}");
    }
}

/// How far from a vertex (units of r) the balls its value reads reach: its own, and for
/// `normal-field` those of its samples within √2·r.
fn reach(est: Estimator) -> f64 {
    if est == Estimator::NormalField { 1.1 + iicurv::estimate::normal_field::SPAN } else { 1.0 }
}

#[test]
fn sphere_with_holes() {
    for est in [Estimator::Ball, Estimator::BallSurface, Estimator::NormalField] {
        holed(Shape::Sphere { radius: 1.0 }, 0.15, est);
    }
}

#[test]
fn torus_with_holes() {
    for est in [Estimator::Ball, Estimator::BallSurface, Estimator::NormalField] {
        holed(Shape::Torus { major: 1.0, minor: 0.4 }, 0.1, est);
    }
}

/// An open surface's interior (farther than r from its rim) meets the closed shapes' accuracy
/// target with `est` (RMS of k1 and k2 ≤ `bound` of max |k| at r/h = 16; 3% is
/// `tests/all/accuracy.rs`'s target).
fn interior_accuracy(name: &str, mesh: &Mesh, r: f64, est: Estimator, bound: f64, exact: impl Fn(DVec3) -> (f64, f64)) -> f64 {
    let eval = subset(mesh, 0.3, 5);
    let store = run_estimators(mesh, &eval, r, 16.0, Integrator::Columns, 192, &[est]);
    let dist = rim_distance(mesh);
    let used = mesh.referenced();
    let (mut vs, mut kmax, mut nan) = (vec![], 0.0f64, 0);
    for v in (0..mesh.positions.len()).filter(|&v| eval[v] && used[v]) {
        let Some((k1, k2, cover)) = value(&store, v) else {
            nan += 1;
            continue;
        };
        if dist[v] > reach(est) * r {
            let (e1, e2) = exact(mesh.positions[v]);
            kmax = kmax.max(e1.abs()).max(e2.abs());
            assert!(cover >= COVERED, "{name}: interior vertex {v} flagged (cover {cover})");
            vs.push((k1, k2, e1, e2));
        }
    }
    let e = rms(&vs, kmax);
    eprintln!("{name}, {est:?}, r = {r}: {} interior vertices, RMS {:.3}%, {nan} without a value", vs.len(), 100.0 * e);
    assert_eq!(nan, 0, "{name}: every vertex has a value");
    assert!(vs.len() > 1000 && e <= bound, "{name}: RMS {e}");
    e
}

#[test]
fn open_hemisphere_interior_is_accurate() {
    let sphere = Shape::Sphere { radius: 1.0 }.mesh(0.01);
    let upper = punch(&sphere, &[(DVec3::new(0.0, 0.0, -1.0), 2f64.sqrt())]);
    // Measured 0.27%, 0.020% and 0.007% (`normal-field`, farther than (1 + √2)·r from the rim).
    for (est, bound) in [(Estimator::Ball, 0.005), (Estimator::BallSurface, 0.0005), (Estimator::NormalField, 0.0002)] {
        interior_accuracy("open hemisphere", &upper, 0.1, est, bound, |_| (1.0, 1.0));
    }
}

/// A curved open surface whose rim lies far below the balls: the sphere of `tests/all/noise.rs`
/// (edge 0.024, r = 0.4) without its lower half, clean and with noise of σ = 0.5% of the
/// diagonal along the normal. The trusted interior vertices (farther than r from the rim) read
/// as the closed sphere reads them. Many are flagged although their balls stay far from the
/// rim: where a ball's columns reach beyond the sphere's outline the surface curves away from
/// the tangent plane, and with a rim anywhere along those columns that reads as a possible hole
/// (`docs/method.md`, "Columns without the sheet"). Measured 1,158 of 6,139 flagged clean and
/// 1,966 of 6,015 noisy; the bounds hold that, to tighten when the rule tells the two apart.
#[test]
fn open_hemisphere_trusted_far_from_its_rim_read_as_closed() {
    let clean = Shape::Sphere { radius: 1.0 }.mesh(0.024);
    let (eval, r) = (subset(&clean, 0.5, 6), 0.4);
    for (sigma, share) in [(0.0, 0.2), (0.005, 0.35)] {
        let closed = clean.with_normal_noise(sigma * clean.bbox_diagonal(), 17);
        let open = punch(&closed, &[(DVec3::new(0.0, 0.0, -1.0), 2f64.sqrt())]);
        let run = |m: &Mesh| run_estimators(m, &eval, r, 16.0, Integrator::Columns, 192, &[Estimator::BallSurface]);
        let (a, b) = (run(&closed), run(&open));
        let (dist, used) = (rim_distance(&open), open.referenced());
        let (mut on_closed, mut on_open, mut interior) = (vec![], vec![], 0);
        for v in (0..clean.positions.len()).filter(|&v| eval[v] && used[v] && dist[v] > r) {
            let (c, o) = (value(&a, v).unwrap(), value(&b, v).expect("an interior vertex has a value"));
            interior += 1;
            if o.2 >= COVERED {
                on_closed.push((c.0, c.1, 1.0, 1.0));
                on_open.push((o.0, o.1, 1.0, 1.0));
            }
        }
        let (ec, eo, flagged) = (rms(&on_closed, 1.0), rms(&on_open, 1.0), interior - on_open.len());
        eprintln!(
            "open hemisphere, σ {sigma}, r = {r}: {flagged} of {interior} interior vertices flagged; trusted RMS {:.2}% (closed {:.2}%)",
            100.0 * eo,
            100.0 * ec
        );
        assert!(interior > 5000 && flagged as f64 <= share * interior as f64, "σ {sigma}: {flagged} of {interior} flagged");
        assert!(eo <= 1.1 * ec, "σ {sigma}: trusted RMS {eo} against the closed sphere's {ec}");
    }
}

/// The height field z = (a x² + b y²)/2 over [−1, 1]² on an n × n grid, faces facing up.
fn paraboloid(a: f64, b: f64, n: usize) -> Mesh {
    let at = |i: usize| -1.0 + 2.0 * i as f64 / n as f64;
    let positions: Vec<DVec3> =
        (0..=n).flat_map(|j| (0..=n).map(move |i| (at(i), at(j)))).map(|(x, y)| DVec3::new(x, y, (a * x * x + b * y * y) / 2.0)).collect();
    let id = |i: usize, j: usize| (j * (n + 1) + i) as u32;
    let triangles = (0..n)
        .flat_map(|j| (0..n).flat_map(move |i| [[id(i, j), id(i + 1, j), id(i + 1, j + 1)], [id(i, j), id(i + 1, j + 1), id(i, j + 1)]]))
        .collect();
    Mesh::from_triangles(positions, triangles)
}

/// A range map whose faces are not consistently oriented (a third flipped at random), or all
/// facing away from the scanner, with the scanner's viewpoint (a PLY `camera` element): each face
/// is turned to face it, and the values are those of the consistently oriented map, bit for bit.
/// Without the viewpoint, the randomly flipped map reads most of its vertices wrong.
#[test]
fn a_range_maps_viewpoint_orients_its_faces() {
    let good = paraboloid(1.0, 0.4, 120);
    let eval = subset(&good, 0.3, 9);
    let r = 0.1;
    let want = run(&good, &eval, r, 16.0, Integrator::Columns, 192);
    let mixed = a_third_flipped(&good);
    let away = away_of(&good);
    let without = differing(&want, &run(&mixed, &eval, r, 16.0, Integrator::Columns, 192), &eval);
    for (name, mut m) in [("a third flipped", mixed), ("all facing away", away)] {
        m.viewpoint = Some(DVec3::new(0.2, -0.1, 10.0));
        let got = run(&m, &eval, r, 16.0, Integrator::Columns, 192);
        assert_eq!(differing(&want, &got, &eval), 0, "{name}, seen from the scanner");
    }
    // Without it, the flipped faces are turned back to agree with their neighbours.
    assert_eq!(without, 0, "a third flipped, without the viewpoint");
    // The same through a PLY file and a job directory: the camera element is read, kept in the
    // job and reported.
    let d = tempfile::tempdir().unwrap();
    let ply = |m: &Mesh, camera: bool| ascii_ply(m, camera.then_some("0.2 -0.1 10"));
    let outs: Vec<(Vec<u8>, String)> = [(ply(&good, false), "good"), (ply(&a_third_flipped(&good), true), "mixed")]
        .into_iter()
        .map(|(text, name)| {
            let (input, out) = (d.path().join(format!("{name}.ply")), d.path().join(format!("{name}.csv")));
            std::fs::write(&input, text).unwrap();
            let (_, err) = iicurv(&[&"curvature", &input, &"-o", &out, &"--radius", &"0.1", &"--format", &"csv", &"--progress", &"none"]);
            (std::fs::read(&out).unwrap(), err)
        })
        .collect();
    assert!(outs[1].1.contains("scanner's viewpoint (0.2"), "{}", outs[1].1);
    assert!(outs[0].0 == outs[1].0, "the viewpoint turns the flipped faces back");
    let (text, _) = iicurv(&[&"curvature", &d.path().join("mixed.ply"), &"-o", &d.path().join("plan.csv"), &"--radius", &"0.1", &"--plan"]);
    assert!(text.contains("scanner's viewpoint (camera element): (0.2"), "{text}");
    // A range map facing away as a whole, without a camera element: read from the other side
    // unless `--viewpoint` gives the scanner's side, which then gives the good map's values.
    let (input, out) = (d.path().join("away.ply"), d.path().join("away.csv"));
    std::fs::write(&input, ply(&away_of(&good), false)).unwrap();
    let base: [&dyn AsRef<std::ffi::OsStr>; 10] =
        [&"curvature", &input, &"-o", &out, &"--radius", &"0.1", &"--format", &"csv", &"--progress", &"none"];
    iicurv(&base);
    assert!(std::fs::read(&out).unwrap() != outs[0].0, "facing away, the other side is read");
    let (_, err) = iicurv(&[&base[..], &[&"--viewpoint", &"0.2,-0.1,10"]].concat());
    assert!(std::fs::read(&out).unwrap() == outs[0].0, "--viewpoint turns every face back");
    assert!(err.contains("scanner's viewpoint (0.2, -0.1, 10) of --viewpoint"), "{err}");
    let (text, _) = iicurv(&[&base[..6], &[&"--viewpoint", &"0.2,-0.1,10", &"--plan"]].concat());
    assert!(text.contains("scanner's viewpoint (--viewpoint): (0.2"), "{text}");
}

/// `m` with every face wound the other way.
fn away_of(m: &Mesh) -> Mesh {
    Mesh::from_triangles(m.positions.clone(), m.triangles.iter().map(|&t| [t[0], t[2], t[1]]).collect())
}

/// `m` as an ASCII PLY, with a `camera` element of viewpoint `camera` ("x y z") when given.
fn ascii_ply(m: &Mesh, camera: Option<&str>) -> String {
    let mut t =
        format!("ply\nformat ascii 1.0\nelement vertex {}\nproperty double x\nproperty double y\nproperty double z\n", m.positions.len());
    if camera.is_some() {
        t += "element camera 1\nproperty float view_px\nproperty float view_py\nproperty float view_pz\n";
    }
    t += &format!("element face {}\nproperty list uchar int vertex_indices\nend_header\n", m.triangles.len());
    for p in &m.positions {
        t += &format!("{} {} {}\n", p.x, p.y, p.z);
    }
    if let Some(c) = camera {
        t += &format!("{c}\n");
    }
    for f in &m.triangles {
        t += &format!("3 {} {} {}\n", f[0], f[1], f[2]);
    }
    t
}

/// Faces and pieces wound against the rest, with no scanner's viewpoint to turn them: a unit
/// sphere with ten holes, a third of its faces flipped at random, beside a smaller holed sphere
/// wound inward throughout. Both are read as the consistently oriented pair is, bit for bit, in
/// memory and through a job directory, which reports the faces it turned.
#[test]
fn faces_and_pieces_wound_against_the_rest_are_turned() {
    let r = 0.15;
    let holed = |radius: f64, shift: DVec3| {
        let m = Shape::Sphere { radius }.mesh(0.02);
        let mut m = punch(&m, &holes(&m, r));
        m.positions.iter_mut().for_each(|p| *p += shift);
        m
    };
    let join = |a: &Mesh, b: &Mesh| {
        let n = a.positions.len() as u32;
        let positions = a.positions.iter().chain(&b.positions).copied().collect();
        Mesh::from_triangles(positions, a.triangles.iter().copied().chain(b.triangles.iter().map(|t| t.map(|v| v + n))).collect())
    };
    let (big, small) = (holed(1.0, DVec3::ZERO), holed(0.6, DVec3::new(2.5, 0.0, 0.0)));
    let inward = Mesh::from_triangles(small.positions.clone(), small.triangles.iter().map(|&t| [t[0], t[2], t[1]]).collect());
    let (good, bad) = (join(&big, &small), join(&a_third_flipped(&big), &inward));
    let eval = subset(&good, 0.3, 5);
    let want = run(&good, &eval, r, 16.0, Integrator::Columns, 192);
    let got = run(&bad, &eval, r, 16.0, Integrator::Columns, 192);
    let n = eval.iter().filter(|&&e| e).count();
    assert_eq!(differing(&want, &got, &eval), 0, "of {n} vertices");
    assert_eq!(differing(&got, &run(&bad, &eval, r, 16.0, Integrator::Columns, 24), &eval), 0, "tiles of 24 columns");
    // The small sphere's trusted vertices read 1/0.6, convex.
    let small_k: Vec<f64> = (big.positions.len()..good.positions.len())
        .filter(|&v| eval[v])
        .filter_map(|v| value(&got, v))
        .filter(|o| o.2 >= COVERED)
        .map(|o| (o.0 + o.1) / 2.0)
        .collect();
    let worst = small_k.iter().map(|k| (k * 0.6 - 1.0).abs()).fold(0.0, f64::max);
    assert!(
        small_k.len() > 100 && worst < 0.02,
        "{} trusted vertices of the small sphere, worst mean curvature error {worst}",
        small_k.len()
    );
    let d = tempfile::tempdir().unwrap();
    let outs: Vec<(Vec<u8>, String)> = [(&good, "good"), (&bad, "bad")]
        .into_iter()
        .map(|(m, name)| {
            let (input, out) = (d.path().join(format!("{name}.ply")), d.path().join(format!("{name}.csv")));
            std::fs::write(&input, ascii_ply(m, None)).unwrap();
            let (_, err) = iicurv(&[&"curvature", &input, &"-o", &out, &"--radius", &"0.15", &"--format", &"csv", &"--progress", &"none"]);
            (std::fs::read(&out).unwrap(), err)
        })
        .collect();
    assert!(!outs[0].1.contains("wound against"), "{}", outs[0].1);
    let turned = good.triangles.iter().zip(&bad.triangles).filter(|(a, b)| a != b).count();
    let said = format!("faces wound against the rest of the surface: {turned} faces in 2 patches turned");
    assert!(outs[1].1.contains(&said), "{}", outs[1].1);
    // --plan says so before any work.
    let (text, _) = iicurv(&[&"curvature", &d.path().join("bad.ply"), &"-o", &d.path().join("plan.csv"), &"--radius", &"0.15", &"--plan"]);
    assert!(text.contains(&said), "{text}");
    assert!(outs[0].0 == outs[1].0, "the job directory reads the turned faces as the good ones");
}

/// `good` with a third of its faces flipped at random (seeded).
fn a_third_flipped(good: &Mesh) -> Mesh {
    let mut rng = iicurv::mesh::shapes::SplitMix(3);
    Mesh::from_triangles(
        good.positions.clone(),
        good.triangles.iter().map(|&t| if rng.uniform() < 1.0 / 3.0 { [t[0], t[2], t[1]] } else { t }).collect(),
    )
}

/// The height field z = (a x² + b y²)/2 over [−1, 1]², faces facing up: seen from above it is
/// concave, so with the solid below k = −(principal curvatures of the graph).
#[test]
fn open_paraboloid_interior_is_accurate() {
    let (a, b) = (1.0, 0.4);
    let mesh = paraboloid(a, b, 200);
    // Measured 0.28%, 0.066% and 0.25%.
    for (est, bound) in [(Estimator::Ball, 0.005), (Estimator::BallSurface, 0.0015), (Estimator::NormalField, 0.004)] {
        interior_accuracy("open paraboloid", &mesh, 0.1, est, bound, |p| paraboloid_exact(a, b, p));
    }
}

/// The exact curvatures of [`paraboloid`] at p with the solid below: −(the graph's principal
/// curvatures, from H and K of its first and second fundamental forms).
fn paraboloid_exact(a: f64, b: f64, p: DVec3) -> (f64, f64) {
    let (fx, fy) = (a * p.x, b * p.y);
    let w = 1.0 + fx * fx + fy * fy;
    let k = a * b / (w * w);
    let h = ((1.0 + fy * fy) * a + (1.0 + fx * fx) * b) / (2.0 * w.powf(1.5));
    let d = (h * h - k).max(0.0).sqrt();
    (-(h - d), -(h + d))
}

/// `patch` and `curve` on an open sheet take its side from its own faces, not from the ball:
/// on the open paraboloid every interior vertex (farther than r from the rim) has a value, within
/// the closed shapes' bound at r = 0.1 and edge r/10 (1% RMS, `accuracy::patch_and_curve_converge`).
#[test]
fn patch_and_curve_on_an_open_sheet() {
    let (a, b, r) = (1.0, 0.4, 0.1);
    let mesh = paraboloid(a, b, 200);
    let eval = subset(&mesh, 0.2, 6);
    let store = run_estimators(&mesh, &eval, r, 16.0, Integrator::Columns, 192, &[Estimator::Patch, Estimator::Curve]);
    let dist = rim_distance(&mesh);
    for (slot, name) in ["patch", "curve"].into_iter().enumerate() {
        let (mut vs, mut kmax) = (Vec::new(), 0.0f64);
        for v in (0..mesh.positions.len()).filter(|&v| eval[v] && dist[v] > r) {
            let rec = store.get(v, slot);
            assert!(!rec[0].is_nan(), "{name}: interior vertex {v} has no value");
            let (e1, e2) = paraboloid_exact(a, b, mesh.positions[v]);
            kmax = kmax.max(e1.abs()).max(e2.abs());
            vs.push((rec[0] as f64, rec[1] as f64, e1, e2));
        }
        let e = rms(&vs, kmax);
        eprintln!("open paraboloid, {name}, r = {r}: {} interior vertices, RMS {:.3}%", vs.len(), 100.0 * e);
        assert!(vs.len() > 3000 && e <= 0.01, "{name}: RMS {e}");
    }
}

/// A closed spherical shell thinner than the ball (0.2 r): the outer surface reads as the sphere
/// it bounds (k = 1/R_out) and the inner one as the cavity (k = −1/R_in), within 3%.
#[test]
fn thin_shell_reads_each_wall() {
    let (r, r_out) = (0.1, 1.0);
    let r_in = r_out - 0.2 * r;
    let outer = Shape::Sphere { radius: r_out }.mesh(0.01);
    let inner = Shape::Sphere { radius: r_in }.mesh(0.01);
    let no = outer.positions.len() as u32;
    let mut positions = outer.positions.clone();
    positions.extend(&inner.positions);
    let mut triangles = outer.triangles.clone();
    triangles.extend(inner.triangles.iter().map(|t| [t[0] + no, t[2] + no, t[1] + no]));
    let mesh = Mesh::from_triangles(positions, triangles);
    let eval = subset(&mesh, 0.2, 9);
    let store = run(&mesh, &eval, r, 16.0, Integrator::Columns, 192);
    for (wall, range, want) in [("outer", 0..no as usize, 1.0 / r_out), ("inner", no as usize..mesh.positions.len(), -1.0 / r_in)] {
        let vs: Vec<(f64, f64, f64, f64)> =
            range.filter(|&v| eval[v]).map(|v| value(&store, v).expect("a value")).map(|(k1, k2, _)| (k1, k2, want, want)).collect();
        let e = rms(&vs, want.abs());
        let worst = vs.iter().map(|&(k1, k2, _, _)| ((k1 - want).abs()).max((k2 - want).abs()) / want.abs()).fold(0.0, f64::max);
        eprintln!("shell of thickness 0.2 r, {wall} wall: {} vertices, RMS {:.2}%, worst {:.2}%", vs.len(), 100.0 * e, 100.0 * worst);
        assert!(vs.len() > 1000 && e <= 0.03, "{wall} wall: RMS {e}");
    }
}

/// Records of `shape` with holes (radius r), with one tile and with tiles of 96 down to 12
/// columns (the halo then holds most of each tile), compared bit for bit: `(tile, differing
/// vertices)` for each tiling, after checking that the holes flag vertices.
fn tiling_differences(shape: Shape, h: f64, r: f64) -> Vec<(i64, usize)> {
    let closed = shape.mesh(h);
    let open = punch(&closed, &holes(&closed, r));
    let eval = subset(&open, 0.5, 4);
    let one = run(&open, &eval, r, 8.0, Integrator::Columns, 192);
    let flagged = (0..open.positions.len()).filter(|&v| eval[v] && value(&one, v).is_some_and(|x| x.2 < COVERED)).count();
    assert!(flagged > 100, "{shape:?}: the holes flag vertices ({flagged})");
    [96, 48, 24, 12].into_iter().map(|tile| (tile, differing(&one, &run(&open, &eval, r, 8.0, Integrator::Columns, tile), &eval))).collect()
}

/// The one-sided solid of a sphere with holes does not depend on the tiling. A column along x
/// or y spans only its tile; one with no crossing near the ball takes its state from the
/// complete z-columns (`integrate::columns::ZColumns`), not from crossings the tile may lack.
#[test]
fn open_sphere_is_tiling_independent() {
    let d = tiling_differences(Shape::Sphere { radius: 1.0 }, 0.03, 0.2);
    assert!(d.iter().all(|&(_, n)| n == 0), "differing vertices per tile width: {d:?}");
}

/// Nor that of a torus with holes, where a column along x or y through the inner ring passes
/// the torus's other wall, and holes in it, beyond its tile: each ball reads the crossings near
/// it alone (`occupancy::ColumnSet::near_intervals`). (Read from all the crossings its tile held,
/// 338 to 548 of its 27,586 vertices differed from one tile, some unflagged and wrong.)
#[test]
fn open_torus_is_tiling_independent() {
    let d = tiling_differences(Shape::Torus { major: 1.0, minor: 0.4 }, 0.02, 0.12);
    assert!(d.iter().all(|&(_, n)| n == 0), "differing vertices per tile width: {d:?}");
}

/// The paper's sphere triangulation (`sphere-tri`) on the torus with holes: its inside tests
/// read the same one-sided solid as the balls, so it does not depend on the tiling either.
/// (Reading each column's intervals whole, from the crossings its tile held, 775 to 938
/// vertices differed from one tile here, and 2 to 7,569 on 14 of the 25 shared mesh files at 3%.)
#[test]
fn open_torus_sphere_triangulation_is_tiling_independent() {
    let closed = Shape::Torus { major: 1.0, minor: 0.4 }.mesh(0.02);
    let open = punch(&closed, &holes(&closed, 0.12));
    let eval = subset(&open, 0.3, 4);
    let tri = |tile| run_estimators(&open, &eval, 0.12, 8.0, Integrator::Columns, tile, &[Estimator::SphereTri]);
    let one = tri(192);
    let d: Vec<(i64, usize)> = [48, 24, 12].into_iter().map(|tile| (tile, differing(&one, &tri(tile), &eval))).collect();
    assert!(d.iter().all(|&(_, n)| n == 0), "differing vertices per tile width: {d:?}");
}

/// The lower half of a cylinder of radius R = 1 (axis along y, 171° of arc), faces towards the
/// axis: an open concave trough, k1 = 0 and k2 = −1. Interior vertices (farther than r from the
/// rim) that are not flagged are within 1.5% RMS and 5% worst, up to r = 0.5 R. The balls of
/// the steep sides reach below the trough's bottom, where columns along x cross no surface: the
/// z-columns say they lie inside. (Read from the columns alone, they were outside: worst 33% at
/// r = 0.35 R and k2 = −0.29 at r = 0.5 R, unflagged.)
#[test]
fn open_trough_reads_concave() {
    let (nt, ny) = (400usize, 200usize);
    let arc = 0.95 * std::f64::consts::PI;
    let th = |i: usize| -arc / 2.0 + arc * i as f64 / nt as f64;
    let positions: Vec<DVec3> = (0..=ny)
        .flat_map(|j| (0..=nt).map(move |i| (th(i), -1.0 + 2.0 * j as f64 / ny as f64)))
        .map(|(t, y)| DVec3::new(t.sin(), y, 1.0 - t.cos()))
        .collect();
    let id = |i: usize, j: usize| (j * (nt + 1) + i) as u32;
    let triangles = (0..ny)
        .flat_map(|j| (0..nt).flat_map(move |i| [[id(i, j), id(i + 1, j), id(i + 1, j + 1)], [id(i, j), id(i + 1, j + 1), id(i, j + 1)]]))
        .collect();
    let mesh = Mesh::from_triangles(positions, triangles);
    let dist = rim_distance(&mesh);
    let eval = subset(&mesh, 0.3, 5);
    for r in [0.2, 0.35, 0.5] {
        let store = run(&mesh, &eval, r, 16.0, Integrator::Columns, 192);
        let (mut vs, mut flagged) = (vec![], 0);
        for v in (0..mesh.positions.len()).filter(|&v| eval[v] && dist[v] > r) {
            let (k1, k2, cover) = value(&store, v).expect("a value");
            if cover < COVERED {
                flagged += 1;
            } else {
                vs.push((k1, k2, 0.0, -1.0));
            }
        }
        let (e, worst) = (rms(&vs, 1.0), vs.iter().map(|&(k1, k2, _, _)| k1.abs().max((k2 + 1.0).abs())).fold(0.0, f64::max));
        eprintln!(
            "open trough, r = {r}: {} trusted interior vertices, RMS {:.2}%, worst {:.2}%; {flagged} flagged",
            vs.len(),
            100.0 * e,
            100.0 * worst
        );
        assert!(vs.len() > 1000 && e <= 0.015 && worst <= 0.05, "r = {r}: RMS {e}, worst {worst}");
    }
}

/// The FFT integrator reads parity, so the library refuses it on a surface that is not closed
/// (the CLI does too, `cli::max_nan_fails_the_run`), and accepts it on a closed one.
#[test]
fn fft_refuses_an_open_surface() {
    let closed = Shape::Sphere { radius: 1.0 }.mesh(0.05);
    let open = punch(&closed, &holes(&closed, 0.2));
    let run = |m: &Mesh| iicurv::Curvature::new(m).radii(&[iicurv::Radius::World(0.3)]).integrator(Integrator::Fft).run();
    let err = run(&open).err().expect("refused").to_string();
    assert!(err.contains("closed surface") && err.contains("boundary edges"), "{err}");
    assert!(run(&closed).is_ok());
}

/// Two closed unit spheres overlapping (centres 0.8 apart), read as their union, as the
/// generalized winding number reads them (w ≥ 1), not the even-odd lens between them:
/// - every vertex inside the other sphere (by more than 2h), which is not on the solid's
///   boundary, reads its own sphere (k1 = k2 = 1), within the accuracy far from the crease;
/// - every other vertex's H* (eq. 28, from the ball's volume) is that of the union's exact
///   volume in its ball (a 48³ quadrature), within 0.015/r, also where the ball reaches the
///   crease between the spheres. (By parity the lens was outside: off by up to 1.08/r there.)
#[test]
fn overlapping_spheres_read_as_their_union() {
    let (r, n) = (0.15, 16.0);
    let one = Shape::Sphere { radius: 1.0 }.mesh(0.03);
    let c2 = DVec3::new(0.8, 0.0, 0.0);
    let k = one.positions.len();
    let mut pos = one.positions.clone();
    pos.extend(one.positions.iter().map(|&p| p + c2));
    let mut tris = one.triangles.clone();
    tris.extend(one.triangles.iter().map(|t| t.map(|v| v + k as u32)));
    let mesh = Mesh::from_triangles(pos, tris);
    let eval = subset(&mesh, 0.25, 7);
    let store = run(&mesh, &eval, r, n, Integrator::Columns, 192);
    // The vertices read on their own sphere as the others, whatever the tiling.
    assert_eq!(differing(&store, &run(&mesh, &eval, r, n, Integrator::Columns, 24), &eval), 0, "tiles of 24 columns");
    let inside = |q: DVec3| q.length() <= 1.0 || q.distance(c2) <= 1.0;
    let m = 48;
    let cell = 2.0 * r / m as f64;
    let (mut buried, mut crease, mut worst, mut far) = (0, 0, 0.0f64, Vec::new());
    let (mut deep, mut shallow, mut deep_nan, mut deep_flagged) = (Vec::new(), Vec::new(), 0, 0);
    for v in (0..mesh.positions.len()).filter(|&v| eval[v]) {
        let p = mesh.positions[v];
        // Signed distance to the other sphere (negative inside it).
        let other = if v < k { p.distance(c2) - 1.0 } else { p.length() - 1.0 };
        let rec = store.get(v, 0);
        let flagged = rec[0].is_nan() || (rec[11] as f64) < COVERED;
        if other < -2.0 * r / n {
            // On its own sphere, read with the other left out.
            if rec[0].is_nan() {
                deep_nan += 1;
            } else if !flagged {
                if other < -r {
                    deep.push((rec[0] as f64, rec[1] as f64, 1.0, 1.0))
                } else {
                    shallow.push((rec[0] as f64, rec[1] as f64, 1.0, 1.0))
                }
            } else {
                deep_flagged += 1;
            }
            buried += 1;
            continue;
        }
        if other < 0.0 || flagged {
            continue;
        }
        if other > r {
            far.push((rec[0] as f64, rec[1] as f64, 1.0, 1.0));
            continue;
        }
        let mut vol = 0.0;
        for a in 0..m {
            for b in 0..m {
                for c in 0..m {
                    let d = DVec3::new(a as f64 + 0.5, b as f64 + 0.5, c as f64 + 0.5) * cell - DVec3::splat(r);
                    if d.length_squared() <= r * r && inside(p + d) {
                        vol += cell.powi(3);
                    }
                }
            }
        }
        let pi = std::f64::consts::PI;
        let truth = 4.0 / (pi * r.powi(4)) * (2.0 * pi / 3.0 * r.powi(3) - vol);
        let e = (rec[4] as f64 - truth).abs() * r;
        worst = worst.max(e);
        crease += 1;
    }
    let rms_far = rms(&far, 1.0);
    let worst_in = deep.iter().chain(&shallow).map(|&(a, b, _, _)| (a - 1.0).abs().max((b - 1.0).abs())).fold(0.0, f64::max);
    let (rms_deep, rms_shallow) = (rms(&deep, 1.0), rms(&shallow, 1.0));
    eprintln!(
        "two spheres: {crease} near the crease, worst |H* - truth|·r {worst:.4}; far from it RMS {rms_far:.4}; {buried} inside the other: {} deeper than r RMS {rms_deep:.4}, {} within r RMS {rms_shallow:.4}, worst {worst_in:.4}; {deep_nan} NaN, {deep_flagged} flagged",
        deep.len(),
        shallow.len()
    );
    assert!(buried > 500 && crease > 300 && far.len() > 2000, "{buried} {crease} {}", far.len());
    assert!(worst <= 0.015, "worst {worst}");
    assert!(rms_far <= 0.01, "far RMS {rms_far}");
    // Inside the other sphere, each vertex reads its own, as accurately as far from the crease.
    assert_eq!((deep_nan, deep_flagged), (0, 0));
    assert!(rms_deep.max(rms_shallow) <= 0.01 && worst_in <= 0.01, "inside the other: RMS {rms_deep} / {rms_shallow}, worst {worst_in}");
}
