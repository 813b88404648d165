//! Brute-force reference moments: fine voxel sums straight from all triangles, with no tiling,
//! no CSR and no analytic z-integration. Slow and obviously correct; only tests use it.

use super::Moments;
use crate::occupancy::{crossings_to_intervals, for_each_crossing};
use glam::DVec3;

/// Moments of B(r, p) ∩ D (grid units, centred on p) by midpoint sums: columns every
/// `1/sub_xy` grid units in x and y (sub_xy = 1 uses the integer columns of the fast
/// integrators), samples every `1/sub_z` along z. `grid` holds the vertices in grid units.
pub fn ball_moments(grid: &[DVec3], triangles: &[[u32; 3]], p: DVec3, r: f64, sub_xy: usize, sub_z: usize) -> Moments {
    let s = sub_xy as f64;
    // Columns of the sub-grid sit at integer positions of the scaled coordinates.
    let scaled = |v: u32| {
        let g = grid[v as usize];
        DVec3::new(g.x * s, g.y * s, g.z)
    };
    let mut cols: std::collections::HashMap<(i64, i64), Vec<(f64, i8)>> = Default::default();
    for t in triangles {
        let [ga, gb, gc] = t.map(|v| grid[v as usize]);
        let (lo, hi) = (ga.min(gb).min(gc), ga.max(gb).max(gc));
        if lo.x > p.x + r + 1.0 || hi.x < p.x - r - 1.0 || lo.y > p.y + r + 1.0 || hi.y < p.y - r - 1.0 {
            continue;
        }
        let [a, b, c] = t.map(scaled);
        for_each_crossing(a, b, c, |i, j, z, d| cols.entry((i, j)).or_default().push((z, d)));
    }
    let cell = 1.0 / (s * s * sub_z as f64);
    let mut m = Moments::default();
    let mut iv = Vec::new();
    for (&(i, j), cr) in cols.iter_mut() {
        let (dx, dy) = (i as f64 / s - p.x, j as f64 / s - p.y);
        let rem = r * r - dx * dx - dy * dy;
        if rem < 0.0 {
            continue;
        }
        iv.clear();
        crossings_to_intervals(cr, &mut iv);
        let w = rem.sqrt();
        let k0 = ((p.z - w) * sub_z as f64).floor() as i64;
        let k1 = ((p.z + w) * sub_z as f64).ceil() as i64;
        for k in k0..=k1 {
            let z = (k as f64 + 0.5) / sub_z as f64;
            let dz = z - p.z;
            if dz * dz > rem || !iv.iter().any(|&[a, b]| z >= a && z < b) {
                continue;
            }
            m.v += cell;
            m.m1[0] += cell * dx;
            m.m1[1] += cell * dy;
            m.m1[2] += cell * dz;
            m.m2[0] += cell * dx * dx;
            m.m2[1] += cell * dy * dy;
            m.m2[2] += cell * dz * dz;
            m.m2[3] += cell * dx * dy;
            m.m2[4] += cell * dx * dz;
            m.m2[5] += cell * dy * dz;
        }
    }
    m
}
