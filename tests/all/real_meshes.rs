//! The shared real meshes end to end: finite output on every referenced vertex. Skipped, with
//! a note on stderr, when `../shared/meshes` is absent.
use super::util::{bin, iicurv, shared_mesh};
use std::process::Command;

#[test]
fn real_meshes_run_end_to_end_with_finite_output() {
    for name in ["bunny-closed-cgal.ply", "armadillo.ply", "fandisk.ply"] {
        let Some(input) = shared_mesh(name) else { continue };
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("out.csv");
        let o = Command::new(bin())
            .arg("curvature")
            .arg(&input)
            .arg("-o")
            .arg(&out)
            .args(["--radius", "1%,3%", "--format", "csv"])
            .output()
            .unwrap();
        assert!(o.status.success(), "{name}: {}", String::from_utf8_lossy(&o.stderr));
        let (mesh, _) = iicurv::mesh::read_ply(&input).unwrap();
        let used = mesh.referenced();
        let csv = std::fs::read_to_string(&out).unwrap();
        let mut n = 0;
        for (v, l) in csv.lines().skip(1).enumerate() {
            if used[v] {
                assert!(l.split(',').skip(4).all(|x| x.parse::<f64>().unwrap().is_finite()), "{name}: vertex {v}: {l}");
                n += 1;
            }
        }
        eprintln!("{name}: {n} referenced vertices, all finite at 1% and 3% of the diagonal");
        assert_eq!(n, used.iter().filter(|&&u| u).count());
    }
}

/// Every shared mesh gives the same output file, byte for byte, with tiles of 192 and of 24
/// columns: a ball reads only crossings and rims that every tile holds, a horizontal facet's
/// crossings lie exactly at its height, and the faces' orientation is voted once for the whole
/// mesh. (Before, 579 of bunny's 35,947 vertices differed, 14 of armadillo's, 178 of
/// featuretype's 1,722 on its faces on grid planes, and soup-100's, whose faces are not
/// consistently oriented, with each tile's own vote.) The same for `ball-surface`, whose balls
/// move off the vertex: at 2% and 6%, 1 to 1,848 vertices of 24 of the 25 shared mesh files differed while
/// the columns along x and y covered the radius alone.
#[test]
fn shared_meshes_do_not_depend_on_the_tiling() {
    let Some(dir) = super::util::shared_dir() else { return };
    let mut names: Vec<String> =
        std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().file_name().into_string().unwrap()).filter(|n| n.ends_with(".ply")).collect();
    names.sort();
    assert!(names.len() >= 20, "{names:?}");
    for name in &names {
        let input = dir.join(name);
        let dir = tempfile::tempdir().unwrap();
        for (est, radii) in [("ball", "1%,3%"), ("ball-surface", "3%"), ("normal-field", "3%")] {
            let outs: Vec<Vec<u8>> = ["192", "24"]
                .iter()
                .map(|t| {
                    let out = dir.path().join(format!("out{t}.ply"));
                    iicurv(&[
                        &"curvature",
                        &input,
                        &"-o",
                        &out,
                        &"--estimator",
                        &est,
                        &"--radius",
                        &radii,
                        &"--tile-columns",
                        t,
                        &"--progress",
                        &"none",
                    ]);
                    std::fs::read(&out).unwrap()
                })
                .collect();
            assert!(outs[0] == outs[1], "{name}, {est}: tiles of 192 and 24 columns give different output");
            eprintln!("{name}, {est}: tiles of 192 and 24 columns give the same {} bytes", outs[0].len());
        }
    }
}

/// Vertices on the convex hull: each extreme in one of `n` directions spread over the sphere.
fn hull_vertices(mesh: &iicurv::mesh::Mesh, used: &[bool], n: usize) -> Vec<usize> {
    let mut hull: Vec<usize> = (0..n)
        .map(|i| {
            let z = 1.0 - (2.0 * i as f64 + 1.0) / n as f64;
            let phi = i as f64 * std::f64::consts::PI * (3.0 - 5f64.sqrt());
            let d = glam::DVec3::new((1.0 - z * z).sqrt() * phi.cos(), (1.0 - z * z).sqrt() * phi.sin(), z);
            (0..mesh.positions.len())
                .filter(|&v| used[v])
                .max_by(|&a, &b| mesh.positions[a].dot(d).total_cmp(&mesh.positions[b].dot(d)))
                .unwrap()
        })
        .collect();
    hull.sort_unstable();
    hull.dedup();
    hull
}

fn median(mut x: Vec<f64>) -> f64 {
    if x.is_empty() {
        return f64::NAN;
    }
    x.sort_by(f64::total_cmp);
    x[x.len() / 2]
}

/// What the table measures on one mesh, at radii of 1% and 3% of the diagonal (`ball`):
/// NaN and flagged shares of the referenced vertices, the share of trusted convex-hull vertices
/// with H < 0 at 3%, and the median max(|k1|, |k2|)·r at 3% of trusted vertices within 3% of the
/// diagonal of a boundary and elsewhere.
struct Row {
    nan: [f64; 2],
    flagged: [f64; 2],
    hull_concave: f64,
    near: f64,
    /// Trusted vertices near a boundary.
    near_n: usize,
    interior: f64,
    /// Whether the mesh has no boundary edge.
    closed: bool,
}

/// The estimators measured: the default and the one for scans.
const ESTIMATORS: [iicurv::Estimator; 2] = [iicurv::Estimator::Ball, iicurv::Estimator::BallSurface];

fn measure(input: &std::path::Path) -> [Row; 2] {
    use iicurv::{Curvature, Radius};
    let (mesh, _) = iicurv::mesh::read_mesh(input).unwrap();
    let used = mesh.referenced();
    let n_used = used.iter().filter(|&&u| u).count() as f64;
    let diag = mesh.bbox_diagonal();
    let field = Curvature::new(&mesh).radii(&[Radius::Diag(0.01), Radius::Diag(0.03)]).estimators(&ESTIMATORS).run().unwrap();
    let rim = super::util::rim_vertices(&mesh);
    // Near a boundary: within 3% of the diagonal of a rim vertex (hash grid of that cell size).
    let cell = 0.03 * diag;
    let key = |p: glam::DVec3| (p / cell).floor().as_i64vec3().to_array();
    let mut grid: std::collections::HashMap<[i64; 3], Vec<glam::DVec3>> = Default::default();
    for &p in &rim {
        grid.entry(key(p)).or_default().push(p);
    }
    let near: Vec<bool> = mesh
        .positions
        .iter()
        .map(|&p| {
            let c = key(p);
            (0..27).any(|k| {
                let q = [c[0] + k % 3 - 1, c[1] + k / 3 % 3 - 1, c[2] + k / 9 - 1];
                grid.get(&q).is_some_and(|ps| ps.iter().any(|&b| b.distance(p) < cell))
            })
        })
        .collect();
    let hull = hull_vertices(&mesh, &used, 4000);
    ESTIMATORS.map(|est| {
        let mut row =
            Row { nan: [0.0; 2], flagged: [0.0; 2], hull_concave: 0.0, near: 0.0, near_n: 0, interior: 0.0, closed: rim.is_empty() };
        for s in 0..2 {
            let r = field.scales()[s].radius_world;
            let (mut nan, mut flagged, mut kn, mut ki) = (0, 0, Vec::new(), Vec::new());
            for v in (0..mesh.positions.len()).filter(|&v| used[v]) {
                match field.get(v, s, est) {
                    None => nan += 1,
                    Some(c) if c.cover < iicurv::store::schema::COVERED => flagged += 1,
                    Some(c) => {
                        let k = c.k1.abs().max(c.k2.abs()) * r;
                        if near[v] { kn.push(k) } else { ki.push(k) }
                    }
                }
            }
            row.nan[s] = nan as f64 / n_used;
            row.flagged[s] = flagged as f64 / n_used;
            if s == 1 {
                (row.near_n, row.near, row.interior) = (kn.len(), median(kn), median(ki));
            }
        }
        let trusted: Vec<_> =
            hull.iter().filter_map(|&v| field.get(v, 1, est)).filter(|c| c.cover >= iicurv::store::schema::COVERED).collect();
        row.hull_concave = trusted.iter().filter(|c| c.mean < 0.0).count() as f64 / trusted.len().max(1) as f64;
        row
    })
}

/// The table, asserted: every shared mesh has a value at (nearly) every vertex, no
/// trusted (unflagged) convex-hull vertex reads concave at 3% of the diagonal, and trusted values
/// within 3% of the diagonal of a boundary are not inflated against the rest (the ball sees the
/// boundary there; untrusted ones are flagged, which closed meshes never are: vertices inside
/// another piece, where pieces overlap, are read on their own piece). For `ball` and for `ball-surface`; the
/// latter fits a sphere on the surface seen at scale r, which features thinner than r do not
/// have (blade edges, thin fins and spikes of CAD parts and fine scans), and reads some of
/// their convex tips as nearly flat or concave: measured up to 6.1% of the trusted hull
/// vertices (counter 6.10%, turbine 4.24%, snowden 3.70%, lucy 2.50%, pig 2.47%, cycloidal
/// 1.21%; `ball` at most 0.19%), bounded here by 7% (`docs/real-scans.md`).
#[test]
fn shared_meshes_have_values_or_flags() {
    let Some(dir) = super::util::shared_dir() else { return };
    let mut names: Vec<String> =
        std::fs::read_dir(dir).unwrap().filter_map(|e| e.ok()?.file_name().into_string().ok()).filter(|n| n.ends_with(".ply")).collect();
    names.sort();
    eprintln!(
        "| mesh | estimator | NaN 1% / 3% | flagged 1% / 3% | hull H < 0 at 3% | median max abs k·r at 3%, near a boundary (trusted vertices there) / elsewhere |"
    );
    eprintln!("|---|---|---|---|---|---|");
    for name in names {
        let Some(input) = shared_mesh(&name) else { continue };
        for (r, est) in measure(&input).into_iter().zip(ESTIMATORS) {
            let pc = |x: f64| format!("{:.2}%", 100.0 * x);
            eprintln!(
                "| {name} | {est} | {} / {} | {} / {} | {} | {:.2} ({}) / {:.2} |",
                pc(r.nan[0]),
                pc(r.nan[1]),
                pc(r.flagged[0]),
                pc(r.flagged[1]),
                pc(r.hull_concave),
                r.near,
                r.near_n,
                r.interior
            );
            let name = format!("{name} ({est})");
            assert!(r.nan.iter().all(|&x| x <= 0.001), "{name}: NaN share {:?}", r.nan);
            assert!(
                r.hull_concave <= if est == iicurv::Estimator::Ball { 0.02 } else { 0.07 },
                "{name}: {} of the trusted convex-hull vertices have H < 0",
                pc(r.hull_concave)
            );
            // A median of fewer than 50 trusted vertices near a boundary (where nearly all are
            // flagged) says nothing; NaN where a mesh has no boundary or nothing else.
            if r.near_n >= 50 && !r.interior.is_nan() {
                assert!(r.near <= 1.3 * r.interior, "{name}: near a boundary {:.2}, elsewhere {:.2}", r.near, r.interior);
            }
            if r.closed {
                assert_eq!(r.flagged, [0.0; 2], "{name}: a closed mesh has flagged vertices");
            }
        }
    }
}
