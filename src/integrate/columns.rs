//! The `columns` integrator: moments of B(r, p) ∩ D from exact per-column z-intervals.
//!
//! For every column (i, j) in the disc of radius r around p, the ball's chord
//! [p_z − w, p_z + w], w = √(r² − dx² − dy²), is intersected with D's inside intervals and
//! 1, z, z² are integrated analytically along z, weighted by 1, dx, dy, dx², dy², dx·dy (column
//! area h² = 1 in grid units). Exact in z; a 2-D rectangle rule in xy, O((r/h)²) per point.
//!
//! **Control variate.** The xy rule's error comes mostly from the disc rim, where the chord
//! vanishes like a square root, and is nearly the same for D and for its tangent half-space
//! H = {x : n·(x − p) ≤ 0}. We therefore return
//! `M(D) = M_disc(D) − M_disc(H) + M_exact(H)`, with n the outward direction opposite the raw
//! barycenter and M_exact(H) the half-ball moments ([`super::half_ball_exact`]). The same
//! discrete kernel is used for both terms, so its bias cancels to first order in the deviation
//! of D from H; what remains is the xy rule's error on the curved part only.

use super::{half_ball_exact, Moments};
use crate::occupancy::ColumnSet;
use glam::DVec3;

/// Row sums of one column row, weighted by 1, dx, dx² (for l, ∫z, ∫z²) before the dy factors.
#[derive(Default)]
struct Row {
    l: f64,
    lx: f64,
    lxx: f64,
    z: f64,
    zx: f64,
    zz: f64,
}

#[inline]
fn add_row(m: &mut Moments, r: &Row, dy: f64) {
    m.v += r.l;
    m.m1[0] += r.lx;
    m.m1[1] += dy * r.l;
    m.m1[2] += r.z;
    m.m2[0] += r.lxx;
    m.m2[1] += dy * dy * r.l;
    m.m2[2] += r.zz;
    m.m2[3] += dy * r.lx;
    m.m2[4] += r.zx;
    m.m2[5] += dy * r.z;
}

#[inline]
fn add_segment(row: &mut Row, dx: f64, a: f64, b: f64) {
    let l = b - a;
    let iz = 0.5 * (b * b - a * a);
    let izz = (b * b * b - a * a * a) * (1.0 / 3.0);
    row.l += l;
    row.lx += dx * l;
    row.lxx += dx * dx * l;
    row.z += iz;
    row.zx += dx * iz;
    row.zz += izz;
}

/// Visits the disc's columns: `f(j, dy, rem, i_lo, i_hi)` for each row, rem = r² − dy².
#[inline]
fn for_each_row(p: DVec3, r: f64, mut f: impl FnMut(i64, f64, f64, i64, i64)) {
    let r2 = r * r;
    for j in (p.y - r).ceil() as i64..=(p.y + r).floor() as i64 {
        let dy = j as f64 - p.y;
        let rem = r2 - dy * dy;
        if rem < 0.0 {
            continue;
        }
        let hw = rem.sqrt();
        f(j, dy, rem, (p.x - hw).ceil() as i64, (p.x + hw).floor() as i64);
    }
}

/// Raw discrete moments of B(r, p) ∩ D (grid units, centred on p, no bias correction).
/// `p` and `r` are in grid units; `cols` must cover the disc (the tile halo guarantees it).
pub fn ball_moments(cols: &ColumnSet, p: DVec3, r: f64) -> Moments {
    let mut m = Moments::default();
    for_each_row(p, r, |j, dy, rem, ilo, ihi| {
        let Some((start, iv, i0)) = cols.row(j) else { return };
        let mut row = Row::default();
        let lo = (ilo - i0).max(0);
        let hi = (ihi - i0).min(start.len() as i64 - 2);
        for k in lo..=hi {
            let ivs = &iv[start[k as usize] as usize..start[k as usize + 1] as usize];
            if ivs.is_empty() {
                continue;
            }
            let dx = (k + i0) as f64 - p.x;
            let w2 = rem - dx * dx;
            if w2 < 0.0 {
                continue;
            }
            let w = w2.sqrt();
            for &[a, b] in ivs {
                let a = (a - p.z).max(-w);
                let b = (b - p.z).min(w);
                if b > a {
                    add_segment(&mut row, dx, a, b);
                }
            }
        }
        add_row(&mut m, &row, dy);
    });
    m
}

/// Discrete moments of the half-space {x : n·(x − p) ≤ 0} inside B(r, p), with the same
/// columns (integer i, j) as [`ball_moments`]; only the fractional part of p matters.
pub fn half_space_moments(p: DVec3, r: f64, n: DVec3) -> Moments {
    let mut m = Moments::default();
    for_each_row(p, r, |_j, dy, rem, ilo, ihi| {
        let mut row = Row::default();
        for i in ilo..=ihi {
            let dx = i as f64 - p.x;
            let w2 = rem - dx * dx;
            if w2 < 0.0 {
                continue;
            }
            let w = w2.sqrt();
            // n_z z ≤ c with c = −(n_x dx + n_y dy).
            let c = -(n.x * dx + n.y * dy);
            let (a, b) = if n.z > 0.0 {
                (-w, (c / n.z).min(w))
            } else if n.z < 0.0 {
                ((c / n.z).max(-w), w)
            } else if c >= 0.0 {
                (-w, w)
            } else {
                continue;
            };
            if b > a {
                add_segment(&mut row, dx, a, b);
            }
        }
        add_row(&mut m, &row, dy);
    });
    m
}

/// Outward unit normal guess from raw moments: opposite the barycenter offset; `None` when the
/// barycenter coincides with p (a ball entirely inside or outside, or degenerate).
pub fn normal_from(m: &Moments) -> Option<DVec3> {
    let s = m.first();
    (s.length_squared() > 0.0 && m.v > 0.0).then(|| -s.normalize())
}

/// Bias-corrected moments: `M_disc(D) − M_disc(H) + M_exact(H)` (see module doc).
pub fn corrected_ball_moments(cols: &ColumnSet, p: DVec3, r: f64) -> Moments {
    let raw = ball_moments(cols, p, r);
    let Some(n) = normal_from(&raw) else { return raw };
    raw.add_scaled(&half_space_moments(p, r, n), -1.0).add_scaled(&half_ball_exact(r, n), 1.0)
}
