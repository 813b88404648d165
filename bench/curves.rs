//! Principal-curve tracing through the streaming job, within a memory budget of 1 GiB: on a
//! generated torus of about 5M triangles and on ../shared/meshes/armadillo.ply (when present),
//! both families at r = 2% of the diagonal, spacing r. `iicurv curves` prints the tracing time
//! and curves/s on its summary line. Run by `scripts/bench.sh`, or
//! `cargo bench --bench curves`.
use clap::Parser;
use iicurv::cli::args::{Args, Command};
use iicurv::mesh::shapes::Shape;
use iicurv::output::ply::write_ply;
use iicurv::store::NoValues;

fn run(input: &std::path::Path, out: &std::path::Path) {
    let args = Args::parse_from([
        "iicurv",
        "curves",
        input.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--radius",
        "2%",
        "--memory",
        "1GiB",
        "--progress",
        "none",
    ]);
    let Command::Curves(a) = args.command else { unreachable!() };
    let t = std::time::Instant::now();
    iicurv::cli::commands::curves(&a).unwrap();
    println!("{}: {:.2} s in all", input.display(), t.elapsed().as_secs_f64());
}

fn main() {
    let dir = tempfile::tempdir().unwrap();
    let torus = dir.path().join("torus-5M.ply");
    let mesh = Shape::Torus { major: 1.0, minor: 0.4 }.mesh(0.003);
    println!("torus: {} vertices, {} triangles", mesh.positions.len(), mesh.triangles.len());
    let mut w = std::io::BufWriter::new(std::fs::File::create(&torus).unwrap());
    write_ply(&mut w, mesh.polygon_mesh(), &NoValues, &[], false).unwrap();
    drop(w);
    drop(mesh);
    run(&torus, &dir.path().join("torus-curves.ply"));
    let arm = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/meshes/armadillo.ply");
    if arm.exists() {
        run(&arm, &dir.path().join("armadillo-curves.ply"));
    } else {
        eprintln!("SKIPPED: {} is absent", arm.display());
    }
}
