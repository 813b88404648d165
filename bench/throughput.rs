//! Throughput and accuracy of both integrators at r/h = 8, 16, 32 on a generated ~655k-vertex
//! ellipsoid and on ../shared/meshes/armadillo.ply (when present), with a plain 3-D FFT figure
//! from the same run for reference. Run by `scripts/bench.sh`; prints a Markdown table.
//! Per-core figures divide by the worker threads used (all cores unless IICURV_BENCH_THREADS);
//! times are the best of three runs where a run takes under 5 s. IICURV_BENCH_N (r/h list),
//! IICURV_BENCH_INTEGRATORS (columns|fft) and IICURV_BENCH_TILE (tile width) narrow a run.
use iicurv::integrate::{Integrator, fft};
use iicurv::job::{JobConfig, run};
use iicurv::mesh::shapes::Shape;
use iicurv::mesh::{Mesh, read_ply};
use std::time::Instant;

#[allow(clippy::too_many_arguments)]
fn case(name: &str, mesh: &Mesh, shape: Option<&Shape>, radius: f64, integ: Integrator, n: f64, threads: usize, tile_cols: i64) {
    let cfg = JobConfig::ball(vec![radius], n, integ, tile_cols);
    // Best of up to three runs: this shared machine's speed varies by ±20% from run to run.
    let (mut secs, mut out) = (f64::INFINITY, None);
    for _ in 0..3 {
        let t = Instant::now();
        let o = run(mesh, &cfg, &|_, _, _| {});
        secs = secs.min(t.elapsed().as_secs_f64());
        out = Some(o);
        if secs > 5.0 {
            break;
        }
    }
    let (store, rep) = out.unwrap();
    let acc = shape.map_or("n/a".to_owned(), |s| {
        let (e1, e2, _) =
            s.rms_error(&mesh.positions, |v| Some(store.get(v, 0)).filter(|r| !r[0].is_nan()).map(|r| (r[0] as f64, r[1] as f64)), 0.0);
        format!("{:.2}% / {:.2}%", 100.0 * e1, 100.0 * e2)
    });
    let per_core = rep[0].evaluated as f64 / secs / threads as f64;
    eprintln!("{name} {integ:?} r/h {n}: serial set-up (plan, binning) {:.3} s of {:.3} s", rep[0].setup_seconds, rep[0].seconds);
    println!("| {name} | {integ:?} | {n} | {} | {secs:.2} | {:.0} | {acc} |", rep[0].evaluated, per_core);
}

fn main() {
    let threads: usize = std::env::var("IICURV_BENCH_THREADS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    rayon::ThreadPoolBuilder::new().num_threads(threads).build_global().unwrap();
    let ns: Vec<f64> =
        std::env::var("IICURV_BENCH_N").map(|s| s.split(',').map(|x| x.parse().unwrap()).collect()).unwrap_or(vec![8.0, 16.0, 32.0]);
    println!("plain 3-D real FFT (forward + inverse), n = 128: {:.1} Mvoxel/s on one core", fft::plain_fft_voxels_per_s(128, 3) / 1e6);
    println!();
    println!("| mesh | integrator | r/h | vertices | wall s | vertices/s/core | RMS k1 / k2 (% of max k) |");
    println!("|---|---|---|---|---|---|---|");
    let shape = Shape::Ellipsoid { a: 1.0, b: 0.7, c: 0.5 };
    let mesh = shape.mesh(0.005);
    let arm = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/meshes/armadillo.ply");
    let arm = if arm.exists() {
        Some(read_ply(&arm).unwrap().0)
    } else {
        eprintln!("SKIPPED: {} is absent", arm.display());
        None
    };
    let integs: Vec<Integrator> = match std::env::var("IICURV_BENCH_INTEGRATORS").as_deref() {
        Ok("columns") => vec![Integrator::Columns],
        Ok("fft") => vec![Integrator::Fft],
        _ => vec![Integrator::Columns, Integrator::Fft],
    };
    let tile_cols: i64 = std::env::var("IICURV_BENCH_TILE").ok().and_then(|s| s.parse().ok()).unwrap_or(JobConfig::DEFAULT_TILE_COLS);
    for integ in integs {
        for &n in &ns {
            case("ellipsoid 655k", &mesh, Some(&shape), 0.1, integ, n, threads, tile_cols);
            // The FFT on a sparse mesh costs minutes per run at r/h = 32 (see README): skipped.
            if let Some(a) = arm.as_ref().filter(|_| integ == Integrator::Columns || n <= 16.0) {
                case("armadillo 43k (r = 1% diag)", a, None, 0.01 * a.bbox_diagonal(), integ, n, threads, tile_cols);
            }
        }
    }
}
