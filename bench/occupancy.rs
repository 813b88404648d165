//! The occupancy builder alone, one core, best of five: nanoseconds per crossing of the
//! rasteriser (`for_each_crossing`) and of a whole `ColumnSet::build` (crossings, counting sort,
//! intervals, dense copies) over the tiles and triangle bins the job would use, along each of
//! the three axes, at r/h = 16 for r = 1% of the diagonal on armadillo
//! (../shared/meshes, skipped loudly when absent), whose triangles span many columns, and at
//! r = 0.1 on the 655k-vertex ellipsoid, whose triangles span less than one; and the cost of an
//! empty column, which a sparse mesh's tiles hold many of. Run by `scripts/bench.sh`.
use glam::DVec3;
use iicurv::brick::{Binning, ColumnRect, TilePlan, mem_alloc};
use iicurv::job::JobConfig;
use iicurv::mesh::shapes::Shape;
use iicurv::mesh::{Mesh, MeshView, read_ply};
use iicurv::occupancy::{ColumnSet, Start, axes::SIGMA, for_each_crossing};
use std::hint::black_box;
use std::time::Instant;

/// Best of five: seconds of `f`, and what it counted.
fn best(f: impl Fn() -> usize) -> (f64, usize) {
    let (mut secs, mut n) = (f64::INFINITY, 0);
    for _ in 0..5 {
        let t = Instant::now();
        n = black_box(f());
        secs = secs.min(t.elapsed().as_secs_f64());
    }
    (secs, n)
}

fn case(name: &str, mesh: &Mesh, r: f64) {
    for (axis, s) in SIGMA.iter().enumerate() {
        // The mesh in the frame where `axis` plays z, planned and binned as the job does its
        // z-columns (`job::ScalePlan`: halo r/h + 2).
        let positions: Vec<DVec3> = mesh.positions.iter().map(|p| DVec3::new(p[s[0]], p[s[1]], p[s[2]])).collect();
        let view = MeshView { positions: &positions, triangles: &mesh.triangles, pieces: &[] };
        let plan = TilePlan::new(view.bbox(), r, r / 16.0, JobConfig::DEFAULT_TILE_COLS, 1).widened(1);
        let bin = Binning::new(&plan, view, None, &mem_alloc).unwrap();
        let grid: Vec<DVec3> = positions.iter().map(|&p| plan.frame.to_grid(p)).collect();
        let tiles: Vec<(ColumnRect, &[u32])> = (0..bin.len()).map(|k| (plan.extended(bin.tile(k)), bin.triangles(k))).collect();
        let (t_cross, n) = best(|| {
            let mut n = 0;
            for &(_, tris) in &tiles {
                for &t in tris {
                    let [a, b, c] = mesh.triangles[t as usize].map(|v| grid[v as usize]);
                    for_each_crossing(a, b, c, |i, j, z, _| {
                        n += 1;
                        black_box((i, j, z));
                    });
                }
            }
            n
        });
        let (t_build, _) =
            best(|| tiles.iter().map(|&(rect, tris)| ColumnSet::build(&grid, &mesh.triangles, tris, rect, 1).pairs().len()).sum());
        let visits: usize = tiles.iter().map(|t| t.1.len()).sum();
        println!(
            "| {name} | {axis} | {visits} | {:.1} | {:.1} | {:.1} |",
            n as f64 / visits as f64,
            1e9 * t_cross / n as f64,
            1e9 * t_build / n as f64
        );
    }
}

fn main() {
    println!("| mesh | axis | triangle visits | crossings per visit | rasteriser ns/crossing | build ns/crossing |");
    println!("|---|---|---|---|---|---|");
    let arm = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/meshes/armadillo.ply");
    if arm.exists() {
        let mesh = read_ply(&arm).unwrap().0;
        case("armadillo 43k", &mesh, 0.01 * mesh.bbox_diagonal());
    } else {
        eprintln!("SKIPPED: {} is absent", arm.display());
    }
    case("ellipsoid 655k", &Shape::Ellipsoid { a: 1.0, b: 0.7, c: 0.5 }.mesh(0.005), 0.1);
    let rect = ColumnRect { i0: 0, j0: 0, i1: 1000, j1: 1000 };
    let start = Start { at: 0.0, inside: false, winding: 0, trusted: true };
    let (t_z, _) = best(|| ColumnSet::build(&[], &[], &[], rect, 1).pairs().len());
    let (t_side, _) = best(|| ColumnSet::build_clipped(&[], &[], &[], rect, (0.0, 10.0), 1, |_, _| start).pairs().len());
    println!();
    println!("empty column: {:.1} ns (z), {:.1} ns (along x or y)", 1e9 * t_z / 1e6, 1e9 * t_side / 1e6);
}
