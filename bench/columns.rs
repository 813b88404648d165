//! The columns integrator's hot loop alone: per-vertex time of the raw disc pass, the control
//! pass and the whole corrected moments, on one 64×64-column tile of the 655k-vertex ellipsoid
//! at r/h = 8, 16, 32 (vertices in row-blocked order, eight per batch, one core), and the
//! corrected moments of the one-sided solid as a closed mesh reads it (`corrected_sheets`, every
//! sheet without a rim, the tangent plane from the ellipsoid's normal). Run by `scripts/bench.sh`.
use glam::DVec3;
use iicurv::brick::ColumnRect;
use iicurv::integrate::columns::{BallKernel, LANES, Sheet, window};
use iicurv::mesh::shapes::Shape;
use iicurv::occupancy::ColumnSet;
use std::hint::black_box;
use std::time::Instant;

/// Best of fifteen: nanoseconds per point of `f` over `pts` in batches of eight.
fn time(pts: &[DVec3], f: impl Fn(&[DVec3; LANES]) -> f64) -> f64 {
    let mut best = f64::INFINITY;
    for _ in 0..15 {
        let t = Instant::now();
        let mut s = 0.0;
        for c in pts.chunks_exact(LANES) {
            s += f(c.try_into().unwrap());
        }
        black_box(s);
        best = best.min(t.elapsed().as_secs_f64());
    }
    1e9 * best / (pts.len() / LANES * LANES) as f64
}

fn main() {
    let mesh = Shape::Ellipsoid { a: 1.0, b: 0.7, c: 0.5 }.mesh(0.005);
    println!("| r/h | raw pass ns | control pass ns | corrected ns | vertices/s (one core) | one-sided corrected ns |");
    println!("|---|---|---|---|---|---|");
    for n in [8.0, 16.0, 32.0] {
        let r = 0.1;
        let h = r / n;
        let grid: Vec<DVec3> = mesh.positions.iter().map(|&p| (p + DVec3::splat(1.2)) / h).collect();
        // A tile on the upper side of the ellipsoid, where z is the column axis.
        let (cx, cy) = ((1.2 + 0.3) / h, (1.2 + 0.1) / h);
        let half = 32.0;
        let rect = ColumnRect {
            i0: (cx - half - n - 2.0) as i64,
            j0: (cy - half - n - 2.0) as i64,
            i1: (cx + half + n + 2.0) as i64,
            j1: (cy + half + n + 2.0) as i64,
        };
        let tris: Vec<[u32; 3]> = mesh.triangles.clone();
        let all: Vec<u32> = (0..tris.len() as u32).collect();
        let cols = ColumnSet::build(&grid, &tris, &all, rect, 1);
        let mut pts: Vec<DVec3> =
            grid.iter().copied().filter(|g| (g.x - cx).abs() < half && (g.y - cy).abs() < half && g.z > 1.2 / h).collect();
        pts.sort_by_key(|g| ((g.y as i64 / 4) << 20) + g.x as i64 / 4);
        let k = BallKernel::new(n);
        let raw = time(&pts, |b| k.raw(&cols, b)[0].v);
        let ctl = time(&pts, |b| {
            k.control(b, &[iicurv::integrate::columns::Control::sphere(DVec3::new(0.3, 0.2, 0.93).normalize(), 0.5 / n); LANES])[0].v
        });
        let cor = time(&pts, |b| k.corrected(&cols, b)[0].v);
        // The sheet through each point: the tangent plane z = gx·dx + gy·dy of the ellipsoid
        // (x/a)² + (y/b)² + (z/c)² = 1, whose solid lies below on its upper side.
        let sheet = |g: &DVec3| {
            let q = *g * h - DVec3::splat(1.2);
            let nrm = DVec3::new(q.x, q.y / 0.49, q.z / 0.25);
            Sheet { gx: -nrm.x / nrm.z, gy: -nrm.y / nrm.z, window: window(n), ..Sheet::NONE }
        };
        let one_sided = time(&pts, |b| k.corrected_sheets(&cols, None, b, &b.each_ref().map(sheet))[0].0.v);
        println!("| {n} | {raw:.0} | {ctl:.0} | {cor:.0} | {:.0} | {one_sided:.0} |", 1e9 / cor);
    }
}
