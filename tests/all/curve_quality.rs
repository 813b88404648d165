//! Principal curves as a user gets them: no NaN, no zero-length segment, no turn back by more
//! than 90° between consecutive segments, and every point on the scanned mesh, on generated
//! shapes with holes (clean and noisy) and on the shared real meshes, whose figures are the
//! table in docs/real-scans.md (skipped loudly when the meshes are absent).
use super::util::shared_dir;
use glam::DVec3;
use iicurv::curves::{Adjacency, Curve, Family, Params, Stop, Tracer};
use iicurv::mesh::Mesh;
use iicurv::mesh::shapes::Shape;
use iicurv::progress::NoProgress;
use iicurv::store::schema::COVERED;
use iicurv::{Curvature, Estimator, Radius};
use std::collections::HashMap;

/// What a user would check of a set of curves.
#[derive(Debug, Default)]
struct Quality {
    curves: usize,
    length: f64,
    /// Points with a coordinate that is not finite.
    nonfinite: usize,
    /// Segments of zero length (closing segments of closed curves included).
    zero: usize,
    /// Consecutive segments turning back (negative dot product).
    reversals: usize,
    /// Largest distance of a point to the mesh, over the bounding-box diagonal.
    off_mesh: f64,
    /// Curve ends per reason, as [`Stop::ALL`].
    ends: [usize; Stop::ALL.len()],
}

/// The mesh's triangles bucketed by the cells of a grid (each in every cell its box meets).
struct TriangleGrid<'a> {
    mesh: &'a Mesh,
    cell: f64,
    map: HashMap<[i64; 3], Vec<u32>>,
}

impl<'a> TriangleGrid<'a> {
    fn new(mesh: &'a Mesh) -> Self {
        let cell = mesh.bbox_diagonal() / 64.0;
        let mut map: HashMap<[i64; 3], Vec<u32>> = HashMap::new();
        for (t, tri) in mesh.triangles.iter().enumerate() {
            let p = tri.map(|v| mesh.positions[v as usize]);
            let key = |x: DVec3| (x / cell).floor().as_i64vec3();
            let (lo, hi) = (key(p[0].min(p[1]).min(p[2])), key(p[0].max(p[1]).max(p[2])));
            for z in lo.z..=hi.z {
                for y in lo.y..=hi.y {
                    for x in lo.x..=hi.x {
                        map.entry([x, y, z]).or_default().push(t as u32);
                    }
                }
            }
        }
        TriangleGrid { mesh, cell, map }
    }

    /// The distance from `p` to the nearest triangle whose box meets p's cell or a neighbour (a
    /// point on the mesh lies in the box of its triangle), infinite when there is none.
    fn distance(&self, p: DVec3) -> f64 {
        let k = (p / self.cell).floor().as_i64vec3().to_array();
        // The neighbouring cells too: a point on a face lying in a grid plane may round to
        // either side of it.
        (0..27)
            .filter_map(|n| self.map.get(&[k[0] + n % 3 - 1, k[1] + n / 3 % 3 - 1, k[2] + n / 9 - 1]))
            .flatten()
            .map(|&t| closest_on_triangle(p, self.mesh.triangles[t as usize].map(|v| self.mesh.positions[v as usize])).distance(p))
            .fold(f64::INFINITY, f64::min)
    }
}

/// The point of triangle `[a, b, c]` closest to `p` (Ericson, Real-Time Collision Detection 5.1.5).
fn closest_on_triangle(p: DVec3, [a, b, c]: [DVec3; 3]) -> DVec3 {
    let (ab, ac, ap) = (b - a, c - a, p - a);
    let (d1, d2) = (ab.dot(ap), ac.dot(ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return a;
    }
    let bp = p - b;
    let (d3, d4) = (ab.dot(bp), ac.dot(bp));
    if d3 >= 0.0 && d4 <= d3 {
        return b;
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return a + ab * (d1 / (d1 - d3));
    }
    let cp = p - c;
    let (d5, d6) = (ab.dot(cp), ac.dot(cp));
    if d6 >= 0.0 && d5 <= d6 {
        return c;
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return a + ac * (d2 / (d2 - d6));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && d4 - d3 >= 0.0 && d5 - d6 >= 0.0 {
        return b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6)));
    }
    let den = 1.0 / (va + vb + vc);
    a + ab * (vb * den) + ac * (vc * den)
}

fn quality(mesh: &Mesh, curves: &[Curve]) -> Quality {
    let grid = TriangleGrid::new(mesh);
    let diag = mesh.bbox_diagonal();
    let mut q = Quality { curves: curves.len(), ends: Stop::count(curves), ..Quality::default() };
    for c in curves {
        q.length += c.length();
        q.nonfinite += c.points.iter().filter(|p| !p.is_finite()).count();
        let mut pts = c.points.clone();
        if c.closed {
            pts.push(pts[0]);
        }
        let segs: Vec<DVec3> = pts.windows(2).map(|w| w[1] - w[0]).collect();
        q.zero += segs.iter().filter(|s| s.length() == 0.0).count();
        q.reversals += segs.windows(2).filter(|w| w[0].dot(w[1]) < 0.0).count();
        for &p in &c.points {
            q.off_mesh = q.off_mesh.max(grid.distance(p) / diag);
        }
    }
    q
}

/// Both families of curves at scale `r` (world units) with the defaults of `iicurv curves`:
/// the offset-robust ball, spacing r, points on the mesh, stopping at flagged vertices.
fn curves(mesh: &Mesh, r: f64, min_cover: f64) -> Vec<Curve> {
    let field = Curvature::new(mesh).radii(&[Radius::World(r)]).estimators(&[Estimator::BallRobust]).run().unwrap();
    let adj = Adjacency::new(mesh.view());
    let p = Params { radius: r, spacing: r, max_length: 4.0 * mesh.bbox_diagonal(), denoise: false, min_cover };
    let tracer = Tracer::new(mesh.view(), &adj, field.records(), 0, p);
    [Family::One, Family::Two].into_iter().flat_map(|f| tracer.curves(f, &|_, _| {})).collect()
}

fn assert_clean(name: &str, q: &Quality) {
    assert_eq!(q.nonfinite, 0, "{name}: {q:?}");
    assert_eq!(q.zero, 0, "{name}: {q:?}");
    assert_eq!(q.reversals, 0, "{name}: {q:?}");
    assert!(q.off_mesh <= 1e-6, "{name}: {q:?}");
}

/// A torus with holes punched (faces whose centroid lies within 0.5r–2r of ten centres).
fn holed_torus(r: f64) -> Mesh {
    let torus = Shape::Torus { major: 1.0, minor: 0.4 }.mesh(0.02);
    let centres: Vec<(DVec3, f64)> = (0..10)
        .map(|i| {
            let (u, v) = (i as f64 * 0.628, i as f64 * 2.4);
            let p = DVec3::new((1.0 + 0.4 * v.cos()) * u.cos(), (1.0 + 0.4 * v.cos()) * u.sin(), 0.4 * v.sin());
            (p, r * (0.5 + 1.5 * i as f64 / 9.0))
        })
        .collect();
    let keep = |t: &&[u32; 3]| {
        let c = t.iter().map(|&v| torus.positions[v as usize]).sum::<DVec3>() / 3.0;
        centres.iter().all(|&(h, rh)| c.distance(h) > rh)
    };
    Mesh::from_triangles(torus.positions.clone(), torus.triangles.iter().filter(keep).copied().collect())
}

/// The holed torus, clean and with normal noise of 0.5% of the diagonal: clean curves, and
/// some end at the holes.
#[test]
fn curves_on_a_torus_with_holes_are_clean_and_end_at_the_holes() {
    let r = 0.1;
    let holed = holed_torus(r);
    let noisy = holed.with_normal_noise(0.005 * holed.bbox_diagonal(), 3);
    for (name, mesh) in [("holed torus", &holed), ("noisy holed torus", &noisy)] {
        // Stopping where the values are flagged (the default), and tracing on to the holes.
        for min_cover in [COVERED, 0.0] {
            let q = quality(mesh, &curves(mesh, r, min_cover));
            eprintln!("{name}, min cover {min_cover}: {q:?}");
            assert_clean(name, &q);
            assert!(q.curves >= 20, "{name}: {q:?}");
            let at = |s: Stop| q.ends[s as usize];
            if min_cover > 0.0 {
                assert!(at(Stop::Flagged) > 0, "{name}: no curve ends near a hole: {q:?}");
            } else {
                // The largest hole counts as the surface's rim, the other nine as holes.
                assert!(at(Stop::Flagged) == 0 && at(Stop::Hole) > 0 && at(Stop::Boundary) > 0, "{name}: {q:?}");
            }
        }
    }
}

/// Tracing in parallel rounds gives the sequential tracer's curves exactly, whatever the round
/// width and the threads: on the noisy holed torus (many short curves that meet), and on the
/// armadillo when the shared meshes are present.
#[test]
fn curves_are_the_same_for_any_round_width_and_thread_count() {
    let r = 0.1;
    let holed = holed_torus(r);
    let noisy = holed.with_normal_noise(0.005 * holed.bbox_diagonal(), 3);
    let mut meshes = vec![("noisy holed torus".to_owned(), noisy, r)];
    if let Some(dir) = shared_dir() {
        let (arm, _) = iicurv::mesh::ply_read::read_ply(&dir.join("armadillo.ply")).unwrap();
        let d = arm.bbox_diagonal();
        meshes.push(("armadillo".to_owned(), arm, 0.02 * d));
    }
    for (name, mesh, r) in &meshes {
        let field = Curvature::new(mesh).radii(&[Radius::World(*r)]).estimators(&[Estimator::BallRobust]).run().unwrap();
        let adj = Adjacency::new(mesh.view());
        let p = Params { radius: *r, spacing: *r, max_length: 4.0 * mesh.bbox_diagonal(), denoise: false, min_cover: COVERED };
        let run = |threads: usize, width: usize| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            pool.install(|| {
                let tracer = Tracer::new(mesh.view(), &adj, field.records(), 0, p).with_round_width(width);
                [Family::One, Family::Two].into_iter().flat_map(|f| tracer.curves(f, &|_, _| {})).collect::<Vec<Curve>>()
            })
        };
        let sequential = run(1, 1);
        assert!(sequential.len() > 20, "{name}: {} curves", sequential.len());
        for (threads, width) in [(2, 2), (2, 5), (1, 3), (2, 16)] {
            assert!(run(threads, width) == sequential, "{name}: {threads} threads, rounds of {width}: other curves");
        }
    }
}

/// Every shared mesh at r = 3% of the diagonal: clean curves on each (the table in docs/real-scans.md,
/// printed with `--nocapture`); at least the four meshes must be present.
#[test]
fn curves_on_the_shared_meshes_are_clean() {
    let Some(dir) = shared_dir() else { return };
    let mut names: Vec<String> =
        std::fs::read_dir(&dir).unwrap().filter_map(|e| e.ok()?.file_name().into_string().ok()).filter(|n| n.ends_with(".ply")).collect();
    names.sort();
    for must in ["fandisk.ply", "armadillo.ply", "elephant-with-holes.ply", "rangescan-face000.ply"] {
        assert!(names.iter().any(|n| n == must), "{must} missing from {}", dir.display());
    }
    println!(
        "| mesh | curves | total length / diagonal | zero-length segments | reversals | largest distance to the mesh / diagonal | ends: umbilic, singular, flagged, boundary, hole, near, other | time s |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    for name in names {
        let (mesh, _) = iicurv::mesh::read_mesh(&dir.join(&name)).unwrap();
        let diag = mesh.bbox_diagonal();
        let t0 = std::time::Instant::now();
        let all = curves(&mesh, 0.03 * diag, COVERED);
        let secs = t0.elapsed().as_secs_f64();
        let q = quality(&mesh, &all);
        let at = |s: Stop| q.ends[s as usize];
        let main = [Stop::Umbilic, Stop::Singular, Stop::Flagged, Stop::Boundary, Stop::Hole, Stop::Near];
        let other: usize = Stop::ALL.iter().filter(|s| !main.contains(s)).map(|&s| at(s)).sum();
        let ends: Vec<String> = main.iter().map(|&s| at(s).to_string()).chain([other.to_string()]).collect();
        println!(
            "| {} | {} | {:.2} | {} | {} | {:.1e} | {} | {secs:.2} |",
            name.trim_end_matches(".ply"),
            q.curves,
            q.length / diag,
            q.zero,
            q.reversals,
            q.off_mesh,
            ends.join(", ")
        );
        assert_clean(&name, &q);
    }
}

/// The curves' memory budget covers the edge adjacency: a budget too small for it while it is
/// built is refused with a message, and one just large enough is not.
#[test]
fn a_budget_too_small_for_the_adjacency_is_refused() {
    let mesh = Shape::Torus { major: 1.0, minor: 0.4 }.mesh(0.05);
    let r = 0.1;
    let field = Curvature::new(&mesh).radii(&[Radius::World(r)]).estimators(&[Estimator::BallRobust]).run().unwrap();
    let (peak, _) = iicurv::curves::bytes(mesh.triangles.len(), mesh.positions.len(), false);
    let p = Params { radius: r, spacing: 2.0 * r, max_length: 10.0, denoise: false, min_cover: COVERED };
    let run = |memory: f64| iicurv::curves::trace_all(mesh.view(), field.records(), 0, p, &[Family::One], memory as u64, None, &NoProgress);
    let err = run(1.9 * peak).unwrap_err().to_string();
    assert!(err.contains("adjacency") && err.contains("--memory"), "{err}");
    let (curves, _) = run(2.0 * peak + 1048576.0).unwrap();
    assert!(!curves.is_empty());
}
