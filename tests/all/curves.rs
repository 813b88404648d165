//! Principal curves at scale r on generated shapes: straight rulings on a cylinder and a cone,
//! tube circles on a torus, nothing on a sphere, the scale effect on a noisy cylinder, the same
//! curves whatever the tiling, and `iicurv curves` end to end.
use super::util::{bin, iicurv, write_mesh};
use glam::{DMat3, DVec2, DVec3};
use iicurv::curves::{Adjacency, Curve, Family, Params, Tracer};
use iicurv::integrate::Integrator;
use iicurv::job::{self, JobConfig};
use iicurv::mesh::Mesh;
use iicurv::mesh::shapes::{Shape, capped_frustum};
use std::process::Command;

/// Curves of `family` at scale `r` (the offset-robust ball, as `iicurv curves` uses, r/h = 16,
/// tiles of `tile` columns), placed on the surface at scale r.
fn trace(mesh: &Mesh, r: f64, spacing: f64, family: Family, tile: i64) -> Vec<Curve> {
    let mut cfg = JobConfig::ball(vec![r], 16.0, Integrator::Columns, tile);
    cfg.estimators = vec![iicurv::estimate::Estimator::BallRobust];
    let store = job::run(mesh, &cfg, &|_, _, _| {}).0;
    let adj = Adjacency::new(mesh.view());
    let tracer = Tracer::new(
        mesh.view(),
        &adj,
        &store,
        0,
        Params { radius: r, spacing, max_length: 4.0 * mesh.bbox_diagonal(), denoise: true, min_cover: 0.999 },
    );
    tracer.curves(family, &|_, _| {})
}

/// The rulings among the family-2 curves of a solid of revolution around z: the open curves
/// longer than `min_len` that run along the axis (their chord rises by more than half their
/// length; near the rims, at scale r, family 2 runs around them instead): (count, worst
/// straightness).
fn rulings(curves: &[Curve], min_len: f64) -> (usize, f64) {
    let side: Vec<&Curve> = curves
        .iter()
        .filter(|c| !c.closed && c.length() > min_len && (c.points[0].z - c.points.last().unwrap().z).abs() > 0.5 * c.length())
        .collect();
    (side.len(), side.iter().map(|c| c.straightness()).fold(0.0, f64::max))
}

#[test]
fn cylinder_and_cone_rulings_are_straight() {
    let (r, spacing) = (0.1, 0.2);
    for (name, mesh, rim_radius) in [
        ("cylinder", Shape::Cylinder { radius: 0.5, length: 3.0 }.mesh(0.02), 0.5),
        ("cone", capped_frustum(0.7, 0.3, 2.0, 160, 100, 30), 0.3),
    ] {
        let half = mesh.bbox().1.z;
        // Every vertex of the side, away from the rims, is flagged near-developable.
        let mut cfg = JobConfig::ball(vec![r], 16.0, Integrator::Columns, 192);
        cfg.estimators = vec![iicurv::estimate::Estimator::BallRobust];
        let store = job::run(&mesh, &cfg, &|_, _, _| {}).0;
        let side: Vec<usize> = (0..mesh.positions.len())
            .filter(|&v| {
                let p = mesh.positions[v];
                p.z.abs() < half - r && (p.x * p.x + p.y * p.y).sqrt() > rim_radius * 0.5
            })
            .collect();
        let flagged = side
            .iter()
            .filter(|&&v| {
                let x = store.get(v, 0);
                iicurv::curves::developable(x[0] as f64, x[1] as f64, r)
            })
            .count();
        eprintln!("{name}: {flagged} of {} side vertices near-developable", side.len());
        assert!(flagged == side.len(), "{name}: {flagged} of {} side vertices flagged", side.len());
        let curves = trace(&mesh, r, spacing, Family::Two, 192);
        let (n, worst) = rulings(&curves, 0.5);
        eprintln!(
            "{name}: {} family-2 curves, {n} rulings on the side, worst deviation from the chord {:.4}% of the length",
            curves.len(),
            100.0 * worst
        );
        // About one ruling per spacing around the narrowest rim.
        assert!(n as f64 >= 0.7 * std::f64::consts::TAU * rim_radius / spacing, "{name}: only {n} rulings");
        // Even seeding: around the circle z = 0, neighbouring rulings are between half a
        // spacing (Jobard–Lefer's d_test) and two spacings apart.
        let mut at: Vec<f64> =
            curves.iter().filter_map(|c| c.points.windows(2).find(|w| w[0].z * w[1].z <= 0.0).map(|w| w[0].y.atan2(w[0].x))).collect();
        at.sort_by(f64::total_cmp);
        let gaps: Vec<f64> =
            (0..at.len()).map(|i| if i + 1 < at.len() { at[i + 1] - at[i] } else { at[0] + std::f64::consts::TAU - at[i] }).collect();
        let radius_at_0 = mesh.positions.iter().filter(|p| p.z.abs() < 0.02).map(|p| (p.x * p.x + p.y * p.y).sqrt()).fold(0.0, f64::max);
        let (lo, hi) = gaps.iter().fold((f64::INFINITY, 0.0f64), |(a, b), &g| (a.min(g * radius_at_0), b.max(g * radius_at_0)));
        eprintln!("{name}: {} curves cross z = 0, neighbours {lo:.3} to {hi:.3} apart (spacing {spacing})", at.len());
        assert!(lo >= 0.5 * spacing && hi <= 2.0 * spacing, "{name}: gaps {lo} .. {hi}");
        assert!(worst < 0.01, "{name}: a ruling deviates by {worst} of its length");
    }
}

/// Radius of the least-squares circle through `pts` in their best plane.
fn circle_radius(pts: &[DVec3]) -> f64 {
    let c = pts.iter().copied().sum::<DVec3>() / pts.len() as f64;
    let cov = pts.iter().fold(DMat3::ZERO, |m, p| {
        let d = *p - c;
        m + DMat3::from_cols(d * d.x, d * d.y, d * d.z)
    });
    let (_, v) = iicurv::estimate::eigen::sym_eigen(cov);
    let (u, w) = (v[2], v[1]);
    // Kåsa fit: x² + y² + Dx + Ey + F = 0 in the plane (u, w).
    let q: Vec<DVec2> = pts.iter().map(|p| DVec2::new((*p - c).dot(u), (*p - c).dot(w))).collect();
    let (mut a, mut b) = (DMat3::ZERO, DVec3::ZERO);
    for p in &q {
        let row = DVec3::new(p.x, p.y, 1.0);
        a += DMat3::from_cols(row * row.x, row * row.y, row * row.z);
        b += row * -(p.x * p.x + p.y * p.y);
    }
    let s = a.inverse() * b;
    (s.x * s.x / 4.0 + s.y * s.y / 4.0 - s.z).sqrt()
}

#[test]
fn torus_tube_curves_are_circles() {
    let minor = 0.4;
    let mesh = Shape::Torus { major: 1.0, minor }.mesh(0.02);
    let curves = trace(&mesh, 0.1, 0.2, Family::One, 192);
    let closed: Vec<&Curve> = curves.iter().filter(|c| c.closed).collect();
    let worst = curves.iter().filter(|c| c.length() > 0.5).map(|c| (circle_radius(&c.points) / minor - 1.0).abs()).fold(0.0, f64::max);
    let worst_len = closed.iter().map(|c| (c.length() / (std::f64::consts::TAU * minor) - 1.0).abs()).fold(0.0, f64::max);
    eprintln!(
        "torus: {} family-1 curves, {} closed; worst circle radius error {:.3}%, worst closed length error {:.3}%",
        curves.len(),
        closed.len(),
        100.0 * worst,
        100.0 * worst_len
    );
    // Tube circles converge towards the hole, so most stop where they come within half a
    // spacing of a neighbour (Jobard–Lefer); the first closes.
    assert!(!closed.is_empty() && curves.iter().filter(|c| c.length() > 0.5).count() >= 20, "{} closed tube circles", closed.len());
    assert!(worst < 0.01 && worst_len < 0.01, "{worst} {worst_len}");
}

#[test]
fn sphere_has_no_curves_and_no_developable_points() {
    let mesh = Shape::Sphere { radius: 1.0 }.mesh(0.02);
    for family in [Family::One, Family::Two] {
        let curves = trace(&mesh, 0.2, 0.2, family, 192);
        let len: f64 = curves.iter().map(Curve::length).sum();
        eprintln!("sphere: {} curves of {family:?}, total length {len}", curves.len());
        assert!(curves.is_empty(), "umbilic everywhere: tracing must stop at once");
    }
    let cfg = JobConfig::ball(vec![0.2], 16.0, Integrator::Columns, 192);
    let store = job::run(&mesh, &cfg, &|_, _, _| {}).0;
    let flagged = (0..mesh.positions.len())
        .filter(|&v| {
            let r = store.get(v, 0);
            iicurv::curves::developable(r[0] as f64, r[1] as f64, 0.2)
        })
        .count();
    assert_eq!(flagged, 0);
}

/// The paper's point about scale: on a cylinder with normal noise of 0.5% of the diagonal, the
/// rulings are straight at a coarse scale and not at a fine one.
#[test]
fn noisy_cylinder_rulings_depend_on_scale() {
    let clean = Shape::Cylinder { radius: 0.5, length: 3.0 }.mesh(0.02);
    let mesh = clean.with_normal_noise(0.005 * clean.bbox_diagonal(), 9);
    let mut figures = Vec::new();
    for (r, spacing) in [(0.4, 0.25), (0.05, 0.25)] {
        let curves = trace(&mesh, r, spacing, Family::Two, 192);
        let side: Vec<&Curve> =
            curves.iter().filter(|c| c.points.iter().all(|p| p.z.abs() < 1.5 - 0.5 * r) && c.length() > spacing).collect();
        let worst = side.iter().map(|c| c.straightness()).fold(0.0, f64::max);
        let mut each: Vec<f64> = side.iter().map(|c| c.straightness()).collect();
        each.sort_by(f64::total_cmp);
        let median = each.get(each.len() / 2).copied().unwrap_or(f64::INFINITY);
        // Length of axial rulings traced, against the ~16 × 2.4 that straight rulings cover.
        let axial: f64 = side.iter().map(|c| (c.points[0].z - c.points.last().unwrap().z).abs()).sum();
        for c in &side {
            eprintln!(
                "   length {:.3}, straightness {:.4}, z {:.3} -> {:.3} {:?}",
                c.length(),
                c.straightness(),
                c.points[0].z,
                c.points.last().unwrap().z,
                c.ends
            );
        }
        eprintln!(
            "noisy cylinder r = {r}: {} curves on the side, worst straightness {:.2}%, axial extent {axial:.2}",
            side.len(),
            100.0 * worst
        );
        figures.push((worst, axial, median));
    }
    // Coarse: the rulings straight (measured: median 1.0%, worst of 12 2.9%; 1.1% and 1.9% with
    // the sphere control, the noisy directions moving within their noise) and long.
    assert!(figures[0].2 < 0.015 && figures[0].0 < 0.03 && figures[0].1 > 25.0, "coarse scale: {:?}", figures[0]);
    assert!(figures[1].0 > 0.02 || figures[1].1 < 0.5 * figures[0].1, "fine scale: {:?}", figures[1]);
}

#[test]
fn one_tile_or_many_gives_the_same_curves() {
    let mesh = Shape::Torus { major: 1.0, minor: 0.4 }.mesh(0.03);
    for family in [Family::One, Family::Two] {
        let one = trace(&mesh, 0.1, 0.2, family, 1000);
        let many = trace(&mesh, 0.1, 0.2, family, 40);
        assert!(!one.is_empty());
        assert!(one == many, "{family:?}: curves differ between 1 and 64 tiles");
    }
}

/// `iicurv curves` end to end: PLY polylines whose size matches the header, and OBJ lines whose
/// indices are in range; the run flags shared with `curvature`; bad arguments fail with a
/// message.
#[test]
fn curves_command_writes_ply_and_obj() {
    let d = tempfile::tempdir().unwrap();
    let input = d.path().join("cyl.ply");
    write_mesh(&Shape::Cylinder { radius: 0.5, length: 3.0 }.mesh(0.03), &input, false);
    let ply = d.path().join("c.ply");
    let out = Command::new(bin())
        .arg("curves")
        .arg(&input)
        .arg("-o")
        .arg(&ply)
        .args(["--radius", "0.1", "--spacing", "0.2", "--progress", "none"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    // The summary counts why the curves ended.
    assert!(String::from_utf8_lossy(&out.stderr).contains("ends: "), "{}", String::from_utf8_lossy(&out.stderr));
    let bytes = std::fs::read(&ply).unwrap();
    let end = bytes.windows(11).position(|w| w == b"end_header\n").unwrap() + 11;
    let header = String::from_utf8_lossy(&bytes[..end]).into_owned();
    let count = |el: &str| header.lines().find_map(|l| l.strip_prefix(&format!("element {el} "))).unwrap().parse::<usize>().unwrap();
    let (nv, ne) = (count("vertex"), count("edge"));
    assert_eq!(bytes.len() - end, nv * 33 + ne * 8, "body size");
    // Both families were traced: family bytes at offset 12 of each vertex record; the curve
    // index at 25; an open curve has one edge fewer than points.
    let fams: std::collections::BTreeSet<u8> = (0..nv).map(|i| bytes[end + 33 * i + 12]).collect();
    assert_eq!(fams, [1u8, 2].into_iter().collect());
    let nc = i32::from_le_bytes(bytes[end + 33 * (nv - 1) + 25..][..4].try_into().unwrap()) as usize + 1;
    // No edge of zero length in the `f32` output.
    let xyz = |i: usize| &bytes[end + 33 * i..][..12];
    let edges = &bytes[end + 33 * nv..];
    let zero = (0..ne).filter(|&e| {
        let v = |k: usize| i32::from_le_bytes(edges[8 * e + 4 * k..][..4].try_into().unwrap()) as usize;
        xyz(v(0)) == xyz(v(1))
    });
    assert_eq!(zero.count(), 0, "zero-length edges");
    assert!(nc >= 10 && ne >= nv - nc && ne <= nv, "{nv} {ne} {nc}");
    // `--plan` prints the job's plan and the tracing's memory, and writes nothing.
    let planned = d.path().join("planned.ply");
    let out = Command::new(bin()).arg("curves").arg(&input).arg("-o").arg(&planned).args(["--radius", "0.1", "--plan"]).output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success() && text.contains("tiles") && text.contains("curves: edge adjacency"), "{text}");
    assert!(!planned.exists());
    let obj = d.path().join("c.obj");
    let out = Command::new(bin())
        .arg("curves")
        .arg(&input)
        .arg("-o")
        .arg(&obj)
        .args(["--radius", "0.1", "--spacing", "0.2", "--family", "2", "--format", "obj", "--progress", "none"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = std::fs::read_to_string(&obj).unwrap();
    let nv = text.lines().filter(|l| l.starts_with("v ")).count();
    let lines: Vec<&str> = text.lines().filter(|l| l.starts_with("l ")).collect();
    assert!(lines.len() >= 10);
    assert!(lines.iter().all(|l| l.split_whitespace().skip(1).all(|i| (1..=nv).contains(&i.parse::<usize>().unwrap()))));
    // From a result PLY of `iicurv curvature` (the same records): the same curves.
    let result = d.path().join("r.ply");
    let st = Command::new(bin())
        .arg("curvature")
        .arg(&input)
        .arg("-o")
        .arg(&result)
        .args(["--radius", "0.1", "--estimator", "ball,ball-robust", "--progress", "none"])
        .status()
        .unwrap();
    assert!(st.success());
    let again = d.path().join("c2.ply");
    let out = Command::new(bin())
        .arg("curves")
        .arg(&result)
        .arg("-o")
        .arg(&again)
        .args(["--from-result", "--radius", "0.1", "--spacing", "0.2", "--progress", "none"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let b2 = std::fs::read(&again).unwrap();
    let end2 = b2.windows(11).position(|w| w == b"end_header\n").unwrap() + 11;
    assert!(b2[end2..] == bytes[end..], "curves from the result PLY differ");
    // The families are traced at once: one thread or three give the same bytes.
    for threads in ["1", "3"] {
        let out = Command::new(bin())
            .arg("curves")
            .arg(&result)
            .arg("-o")
            .arg(&again)
            .args(["--from-result", "--radius", "0.1", "--spacing", "0.2", "--progress", "none", "--threads", threads])
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        assert!(std::fs::read(&again).unwrap() == b2, "curves with {threads} threads differ");
    }
    let wrong =
        Command::new(bin()).arg("curves").arg(&result).arg("-o").arg(&again).args(["--from-result", "--radius", "0.2"]).output().unwrap();
    assert!(!wrong.status.success() && String::from_utf8_lossy(&wrong.stderr).contains("no scale of radius"));
    let bad =
        Command::new(bin()).arg("curves").arg(&input).arg("-o").arg(&obj).args(["--radius", "0.1", "--family", "3"]).output().unwrap();
    assert!(!bad.status.success());
    let bad =
        Command::new(bin()).arg("curves").arg(&input).arg("-o").arg(&obj).args(["--radius", "0.1", "--min-cover", "2"]).output().unwrap();
    assert!(!bad.status.success() && String::from_utf8_lossy(&bad.stderr).contains("--min-cover"));
    let missing =
        Command::new(bin()).arg("curves").arg(d.path().join("none.ply")).arg("-o").arg(&obj).args(["--radius", "0.1"]).output().unwrap();
    assert!(!missing.status.success() && String::from_utf8_lossy(&missing.stderr).contains("none.ply"));
    // The run flags are those of `curvature`: the default spelled out gives the same curves,
    // another estimator traces its own field, and what cannot work is refused.
    let run = |out: &std::path::Path, extra: &[&str]| {
        Command::new(bin())
            .arg("curves")
            .arg(&input)
            .arg("-o")
            .arg(out)
            .args(["--radius", "0.1", "--spacing", "0.2", "--progress", "none"])
            .args(extra)
            .output()
            .unwrap()
    };
    let same = d.path().join("c3.ply");
    let o = run(&same, &["--estimator", "ball-robust", "--integrator", "columns", "--voxels-per-radius", "16", "--threads", "1"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(std::fs::read(&same).unwrap() == bytes, "the default spelled out changed the curves");
    for est in ["ball-surface", "normal-field"] {
        let o = run(&same, &["--estimator", est, "--on", "smooth"]);
        let said = String::from_utf8_lossy(&o.stdout) + String::from_utf8_lossy(&o.stderr);
        assert!(o.status.success() && !said.contains(" 0 curves"), "{est}: {said}");
    }
    // A patch smaller than the ball: every vertex is flagged, and the run says so.
    let at = |i: u32| -0.1 + 0.02 * i as f64;
    let patch = iicurv::mesh::Mesh::from_triangles(
        (0..=10).flat_map(|j| (0..=10).map(move |i| glam::DVec3::new(at(i), at(j), 0.0))).collect(),
        (0..10)
            .flat_map(|j| {
                (0..10).flat_map(move |i| [[j * 11 + i, j * 11 + i + 1, j * 11 + i + 12], [j * 11 + i, j * 11 + i + 12, j * 11 + i + 11]])
            })
            .collect(),
    );
    let small = d.path().join("patch.ply");
    write_mesh(&patch, &small, false);
    let (_, err) = iicurv(&[&"curves", &small, &"-o", &same, &"--radius", &"0.2", &"--progress", &"none"]);
    assert!(err.contains("no curves traced") && err.contains("121 are flagged"), "{err}");
    for (extra, says) in [
        (&["--estimator", "ball", "--on", "smooth"][..], "--on smooth needs the offsets"),
        (&["--estimator", "ball,ball-robust"][..], "one --estimator"),
    ] {
        let o = run(&same, extra);
        assert!(
            !o.status.success() && String::from_utf8_lossy(&o.stderr).contains(says),
            "{extra:?}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
    }
}
