//! The fast integrators against the brute-force reference and against each other.
use glam::DVec3;
use iicurv::brick::ColumnRect;
use iicurv::integrate::{Moments, brute, columns, fft};
use iicurv::mesh::shapes::{Shape, SplitMix};
use iicurv::occupancy::ColumnSet;

/// An ellipsoid in grid units (h = 0.025, so r = 0.2 is 8 voxels) with all its columns.
fn setup() -> (Vec<DVec3>, Vec<[u32; 3]>, ColumnSet) {
    let mesh = Shape::Ellipsoid { a: 1.0, b: 0.7, c: 0.5 }.mesh(0.04);
    let grid: Vec<DVec3> = mesh.positions.iter().map(|p| (*p + DVec3::splat(1.3)) / 0.025).collect();
    let tris: Vec<u32> = (0..mesh.triangles.len() as u32).collect();
    let cols = ColumnSet::build(&grid, &mesh.triangles, &tris, ColumnRect { i0: 0, j0: 0, i1: 104, j1: 104 }, 1);
    assert_eq!(cols.unbalanced, 0);
    (grid, mesh.triangles, cols)
}

fn sample(grid: &[DVec3], n: usize, seed: u64, keep: impl Fn(DVec3) -> bool) -> Vec<DVec3> {
    let mut rng = SplitMix(seed);
    let mut out = Vec::new();
    while out.len() < n {
        let p = grid[(rng.uniform() * grid.len() as f64) as usize];
        if keep(p) {
            out.push(p);
        }
    }
    out
}

#[test]
fn columns_raw_equals_brute_force_on_the_same_columns() {
    let (grid, tris, cols) = setup();
    for p in sample(&grid, 40, 3, |_| true) {
        let fast = columns::ball_moments(&cols, p, 8.0);
        let slow = brute::ball_moments(&grid, &tris, p, 8.0, 1, 512);
        // Only the brute force's z-midpoint rule differs: O(1/512) per column end.
        let d = fast.rel_diff(&slow, 8.0);
        assert!(d < 2e-3, "{p}: {d}\n{fast:?}\n{slow:?}");
    }
}

/// The r/h = 8 FFT kernels and the columns of one brick (n × n columns centred on the shape).
fn fft_brick(grid: &[DVec3], tris: &[[u32; 3]]) -> (fft::FftKernels, ColumnSet) {
    let kern = fft::FftKernels::new(8.0);
    let n = kern.fft.n as i64;
    let (i0, j0) = (52 - n / 2, 52 - n / 2);
    let cols = ColumnSet::build(grid, tris, &(0..tris.len() as u32).collect::<Vec<_>>(), ColumnRect { i0, j0, i1: i0 + n, j1: j0 + n }, 1);
    (kern, cols)
}

#[test]
fn corrected_columns_and_fft_agree_with_fine_reference() {
    let (grid, tris, cols) = setup();
    let (kern, fcols) = fft_brick(&grid, &tris);
    let (r, halo) = (fcols.rect, kern.halo() as f64);
    let in_core = |p: DVec3| p.x >= r.i0 as f64 + halo && p.x < r.i1 as f64 - halo && p.y >= r.j0 as f64 + halo && p.y < r.j1 as f64 - halo;
    let pts = sample(&grid, 30, 9, in_core);
    let mut work = fft::BrickWork::new(&kern);
    let fm = fft::tile_moments(&kern, &fcols, &pts, &mut work);
    let (mut worst_c, mut worst_f) = (0.0f64, 0.0f64);
    for (p, f) in pts.iter().zip(&fm) {
        let fine = brute::ball_moments(&grid, &tris, *p, 8.0, 6, 96);
        worst_c = worst_c.max(columns::corrected_ball_moments(&cols, *p, 8.0).rel_diff(&fine, 8.0));
        worst_f = worst_f.max(f.rel_diff(&fine, 8.0));
    }
    eprintln!("r/h = 8: worst relative moment difference to the fine reference: columns {worst_c:.2e}, fft {worst_f:.2e}");
    assert!(worst_c < 1e-2, "columns {worst_c}");
    assert!(worst_f < 1.5e-2, "fft {worst_f}");
}

/// At grid points the FFT correlation must equal the direct voxel sum to rounding.
#[test]
fn fft_at_grid_points_equals_direct_voxel_sum() {
    let (grid, tris, _) = setup();
    let (kern, cols) = fft_brick(&grid, &tris);
    let pts: Vec<DVec3> =
        sample(&grid, 12, 4, |p| (p.x - 52.0).abs() < 15.0 && (p.y - 52.0).abs() < 15.0).iter().map(|p| p.round()).collect();
    let mut work = fft::BrickWork::new(&kern);
    let fm = fft::tile_moments(&kern, &cols, &pts, &mut work);
    let occ = |i: i64, j: i64, k: i64| -> f64 {
        cols.intervals(i, j).iter().map(|&[a, b]| (b.min(k as f64 + 0.5) - a.max(k as f64 - 0.5)).max(0.0)).sum()
    };
    for (p, f) in pts.iter().zip(&fm) {
        let mut d = Moments::default();
        let (gx, gy, gz) = (p.x as i64, p.y as i64, p.z as i64);
        for &(a, b, c, w) in &kern.taps {
            let o = occ(gx + a, gy + b, gz + c);
            d = d.add_scaled(&Moments { v: w[0], m1: [w[1], w[2], w[3]], m2: [w[4], w[5], w[6], w[7], w[8], w[9]] }, o);
        }
        assert!(f.rel_diff(&d, 8.0) < 1e-10, "{p}: {f:?} vs {d:?}");
    }
}

/// On a closed surface the one-sided solid is the even-odd one: every ball's moments through
/// the sheet pass equal the parity pass's bit for bit, and no column is extrapolated (the
/// ellipsoid's exact normals give the sheets; z-columns, so points where the normal is nearest z).
#[test]
fn one_sided_equals_parity_on_a_closed_surface() {
    let (grid, _, cols) = setup();
    let (a, b, c) = (1.0, 0.7, 0.5);
    let world = |g: DVec3| g * 0.025 - DVec3::splat(1.3);
    let normal = |g: DVec3| {
        let p = world(g);
        DVec3::new(p.x / (a * a), p.y / (b * b), p.z / (c * c)).normalize()
    };
    let pts = sample(&grid, 400, 9, |g| normal(g).z.abs() > 0.6);
    let sheets: Vec<columns::Sheet> = pts
        .iter()
        .map(|&g| {
            let n = normal(g);
            columns::Sheet { gx: -n.x / n.z, gy: -n.y / n.z, window: columns::window(8.0), below: n.z > 0.0, ..columns::Sheet::NONE }
        })
        .collect();
    let kernel = columns::BallKernel::new(8.0);
    let parity = kernel.corrected(&cols, &pts);
    let one_sided = kernel.corrected_sheets(&cols, None, &pts, &sheets);
    for (k, (m, (s, cover))) in parity.iter().zip(&one_sided).enumerate() {
        assert_eq!(format!("{m:?}"), format!("{s:?}"), "ball {k} at {}", pts[k]);
        assert_eq!(cover.extrapolated, 0.0, "ball {k}");
    }
}
