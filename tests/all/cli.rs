//! The real binary: demo, curvature on a written mesh, CSV, and bad input.
use super::util::{bin, write_mesh};
use iicurv::mesh::shapes::Shape;
use std::process::Command;

#[test]
fn demo_runs_and_reports_error() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("demo.ply");
    let o = Command::new(bin()).args(["demo", "-o"]).arg(&out).output().unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{text}{}", String::from_utf8_lossy(&o.stderr));
    assert!(text.contains("RMS error") && out.exists(), "{text}");
    // The demo's own figure must be within the r/h = 16 target.
    let pct: Vec<f64> = text.split("k1 ").nth(1).unwrap().split('%').next().map(|s| s.trim().parse().unwrap()).into_iter().collect();
    assert!(pct[0] < 3.0, "{text}");
}

#[test]
fn curvature_csv_on_a_sphere_with_percent_radius() {
    let dir = tempfile::tempdir().unwrap();
    for ascii in [false, true] {
        let input = dir.path().join(if ascii { "s-ascii.ply" } else { "s.ply" });
        write_mesh(&Shape::Sphere { radius: 2.0 }.mesh(0.04), &input, ascii);
        let out = dir.path().join("k.csv");
        // 2.5% of the diagonal (4√3) is r ≈ 0.173 on a sphere of radius 2.
        let o = Command::new(bin())
            .arg("curvature")
            .arg(&input)
            .arg("-o")
            .arg(&out)
            .args(["--radius", "2.5%,0.3", "--format", "csv", "--voxels-per-radius", "12"])
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let csv = std::fs::read_to_string(&out).unwrap();
        let mut lines = csv.lines();
        let header: Vec<&str> = lines.next().unwrap().split(',').collect();
        assert_eq!(&header[..6], &["vertex", "x", "y", "z", "ball_k1_r0", "ball_k2_r0"]);
        let c1 = header.iter().position(|h| *h == "ball_k1_r1").unwrap();
        for l in lines {
            let f: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
            // 5% of 1/R: this checks the command-line path; on this coarse mesh (edge 0.04, r/h
            // = 12) the facets dominate the error, and accuracy is tested in `accuracy`.
            assert!((f[4] - 0.5).abs() < 0.025 && (f[c1] - 0.5).abs() < 0.025, "{l}");
        }
    }
}

#[test]
fn bad_input_names_the_file_and_leaves_no_output() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.ply");
    std::fs::write(&bad, "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 5\n").unwrap();
    let out = dir.path().join("out.ply");
    let o = Command::new(bin()).arg("curvature").arg(&bad).arg("-o").arg(&out).args(["--radius", "1"]).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("bad.ply") && err.contains("face 0") && err.contains("vertex 5") && err.contains("line 13"), "{err}");
    assert!(!out.exists());
    assert!(std::fs::read_dir(dir.path()).unwrap().count() == 1, "no temporary files may remain");
    // A usage error exits 2.
    let o = Command::new(bin()).arg("curvature").arg(&bad).args(["-o", "x.ply", "--radius", "-3"]).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    let o =
        Command::new(bin()).arg("curvature").arg(dir.path().join("missing.ply")).args(["-o", "x.ply", "--radius", "1"]).output().unwrap();
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("missing.ply"));
}

#[test]
fn ball_and_sphere_estimators_in_one_run() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("s.ply");
    write_mesh(&Shape::Sphere { radius: 2.0 }.mesh(0.02), &input, false);
    let out = dir.path().join("k.csv");
    let o = Command::new(bin())
        .arg("curvature")
        .arg(&input)
        .arg("-o")
        .arg(&out)
        .args(["--radius", "0.3,0.5", "--estimator", "ball,sphere", "--format", "csv"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let csv = std::fs::read_to_string(&out).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |n: &str| header.iter().position(|h| *h == n).unwrap_or_else(|| panic!("no column {n} in {header:?}"));
    let (b0, s0, s1, hs) = (col("ball_k1_r0"), col("sphere_k1_r0"), col("sphere_k2_r1"), col("sphere_Hsphere_r1"));
    assert_eq!(s0, b0 + iicurv::store::RECORD, "slots are scale major, estimators in the order given");
    // The ball estimator per vertex; the sphere one (a derivative, noisier) in RMS.
    let (mut sq, mut n) = ([0.0; 3], 0.0);
    for l in lines {
        let f: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
        assert!((f[b0] - 0.5).abs() < 0.03, "{l}");
        for (k, c) in [s0, s1, hs].into_iter().enumerate() {
            sq[k] += (f[c] - 0.5).powi(2);
        }
        n += 1.0;
    }
    for (k, c) in [s0, s1, hs].into_iter().enumerate() {
        let rms = (sq[k] / n).sqrt();
        assert!(rms < 0.015, "{}: RMS error {rms} of 1/R = 0.5", header[c]);
    }
    let o = Command::new(bin())
        .arg("curvature")
        .arg(&input)
        .arg("-o")
        .arg(&out)
        .args(["--radius", "0.3", "--estimator", "sphere", "--integrator", "fft"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.code() == Some(1) && err.contains("need --integrator columns"), "{err}");
}

/// `--max-nan`: the output is written, and the run fails when a scale has more vertices without
/// a value than allowed; an open surface is described in the summary, and refused by the FFT
/// integrator; files without faces are refused by name.
#[test]
fn max_nan_fails_the_run() {
    let dir = tempfile::tempdir().unwrap();
    let mut m = Shape::Sphere { radius: 1.0 }.mesh(0.1);
    let n = m.positions.len();
    // A tenth as many vertices again, used by no face (no value), and a hole.
    m.positions.extend((0..n / 10).map(|i| glam::DVec3::new(i as f64 * 1e-3, 0.0, 0.0)));
    m.triangles.remove(0);
    let m = iicurv::mesh::Mesh::from_triangles(m.positions, m.triangles);
    let input = dir.path().join("holed.ply");
    write_mesh(&m, &input, false);
    let out = dir.path().join("o.ply");
    let run = |extra: &[&str]| {
        Command::new(bin()).arg("curvature").arg(&input).arg("-o").arg(&out).args(["--radius", "0.3"]).args(extra).output().unwrap()
    };
    let o = run(&["--max-nan", "5"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("more than --max-nan 5%") && out.exists(), "{err}");
    assert!(err.contains("3 boundary edges in 1 loops") && err.contains("1 pieces") && err.contains("flagged"), "{err}");
    let o = run(&["--max-nan", "10"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // The FFT integrator reads parity, so it refuses a surface that is not closed, and leaves
    // no output and no temporary behind.
    std::fs::remove_file(&out).unwrap();
    let o = run(&["--integrator", "fft"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("holed.ply") && err.contains("not closed") && err.contains("--integrator columns"), "{err}");
    let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert_eq!(left, [std::ffi::OsString::from("holed.ply")], "{err}");
    for (name, body) in [("cloud.ply", ""), ("face0.ply", "element face 0\nproperty list uchar int vertex_indices\n")] {
        let p = dir.path().join(name);
        std::fs::write(&p, format!("ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n{body}end_header\n0 0 0\n1 0 0\n0 1 0\n")).unwrap();
        let o = Command::new(bin())
            .arg("curvature")
            .arg(&p)
            .args(["-o"])
            .arg(dir.path().join("x.ply"))
            .args(["--radius", "1"])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{err}");
        assert!(err.contains(name) && err.contains("no faces"), "{err}");
    }
}

/// The man page and the completion scripts cover every command.
#[test]
fn man_page_and_completions_name_every_command() {
    let man = Command::new(bin()).arg("man").output().unwrap();
    let text = String::from_utf8_lossy(&man.stdout);
    assert!(man.status.success() && text.contains(".TH iicurv 1"), "{text}");
    for shell in ["bash", "zsh", "fish"] {
        let o = Command::new(bin()).args(["completions", shell]).output().unwrap();
        let text = String::from_utf8_lossy(&o.stdout);
        for c in ["curvature", "features", "curves", "merge", "demo"] {
            assert!(o.status.success() && text.contains(c), "{shell}: {c}");
        }
    }
}
