//! The shared real meshes end to end: finite output on every referenced vertex. Skipped, with
//! a note on stderr, when `../shared/meshes` is absent.
use super::util::{bin, shared_mesh};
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
