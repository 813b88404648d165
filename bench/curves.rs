//! Principal-curve tracing rate, one thread against two in one run: on a generated torus of
//! about 5M triangles and on ../shared/meshes/armadillo.ply (when present), the curvature job
//! once (the offset-robust ball at r = 2% of the diagonal, `--memory 1GiB`), then
//! `iicurv curves --from-result` on its result, both families, spacing r, with `--threads 1`
//! and `--threads 2`, three times each, alternating (take the best of each). `iicurv curves`
//! prints the tracing time and curves/s on its summary line; all outputs must be the same
//! bytes. Run by `scripts/bench.sh`, or
//! `cargo bench --bench curves`.
use clap::Parser;
use iicurv::cli::args::Args;
use iicurv::mesh::shapes::Shape;
use std::path::Path;

fn run(argv: &[&str]) {
    iicurv::cli::run(Args::parse_from(argv)).unwrap();
}

fn bench(input: &Path, dir: &Path) {
    let s = |p: &Path| p.to_str().unwrap().to_owned();
    let result = dir.join("result.ply");
    run(&[
        "iicurv",
        "curvature",
        &s(input),
        "-o",
        &s(&result),
        "--radius",
        "2%",
        "--estimator",
        "ball-robust",
        "--memory",
        "1GiB",
        "--progress",
        "none",
    ]);
    let mut outputs = Vec::new();
    for round in 1..=3 {
        for threads in ["1", "2"] {
            let out = dir.join(format!("curves-{threads}.ply"));
            println!("{}, {threads} thread(s), run {round} of 3:", input.display());
            let (res, o) = (s(&result), s(&out));
            run(&[
                "iicurv",
                "curves",
                &res,
                "--from-result",
                "-o",
                &o,
                "--radius",
                "2%",
                "--memory",
                "1GiB",
                "--progress",
                "none",
                "--threads",
                threads,
            ]);
            outputs.push(std::fs::read(&out).unwrap());
        }
    }
    assert!(outputs.iter().all(|o| *o == outputs[0]), "{}: the curves differ between runs or thread counts", input.display());
}

fn main() {
    let dir = tempfile::tempdir().unwrap();
    let torus = dir.path().join("torus-5M.ply");
    let mesh = Shape::Torus { major: 1.0, minor: 0.4 }.mesh(0.003);
    println!("torus: {} vertices, {} triangles", mesh.positions.len(), mesh.triangles.len());
    let mut w = std::io::BufWriter::new(std::fs::File::create(&torus).unwrap());
    iicurv::output::ply::write_mesh(&mut w, mesh.polygon_mesh(), false).unwrap();
    drop(w);
    drop(mesh);
    bench(&torus, dir.path());
    let arm = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/meshes/armadillo.ply");
    if arm.exists() {
        bench(&arm, dir.path());
    } else {
        eprintln!("SKIPPED: {} is absent", arm.display());
    }
}
