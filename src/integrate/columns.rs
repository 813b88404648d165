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

/// Discrete moments, with the same columns (integer i, j) as [`ball_moments`], of the control
/// solid C = {x : κ|x − p|² + 2 n·(x − p) ≤ 0} inside B(r, p): a ball of radius 1/κ tangent to
/// the plane n·(x − p) = 0 at p (κ > 0, convex), its complement (κ < 0) or the half-space (κ = 0).
/// Only the fractional part of p matters. `kappa` is in grid units.
pub fn control_moments(p: DVec3, r: f64, n: DVec3, kappa: f64) -> Moments {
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
            // Along the column: κ z² + 2 n_z z + c ≤ 0 with c = κ(dx² + dy²) + 2(n_x dx + n_y dy).
            let c = kappa * (dx * dx + dy * dy) + 2.0 * (n.x * dx + n.y * dy);
            let mut seg = |a: f64, b: f64| {
                let (a, b) = (a.max(-w), b.min(w));
                if b > a {
                    add_segment(&mut row, dx, a, b);
                }
            };
            if kappa == 0.0 {
                if n.z > 0.0 {
                    seg(-w, -c / (2.0 * n.z));
                } else if n.z < 0.0 {
                    seg(-c / (2.0 * n.z), w);
                } else if c <= 0.0 {
                    seg(-w, w);
                }
                continue;
            }
            let disc = n.z * n.z - kappa * c;
            if disc < 0.0 {
                if kappa < 0.0 {
                    seg(-w, w);
                }
                continue;
            }
            // Roots without cancellation: t = −(b + sign(b)√D), z = t/κ and c/t.
            let t = -(n.z + if n.z >= 0.0 { disc.sqrt() } else { -disc.sqrt() });
            let (z1, z2) = if t == 0.0 { (0.0, 0.0) } else { (t / kappa, c / t) };
            let (lo, hi) = (z1.min(z2), z1.max(z2));
            if kappa > 0.0 {
                seg(lo, hi);
            } else {
                seg(-w, lo);
                seg(hi, w);
            }
        }
        add_row(&mut m, &row, dy);
    });
    m
}

/// ∫_a^b Σ c_k z^k dz.
fn poly_int(c: &[f64], a: f64, b: f64) -> f64 {
    c.iter().enumerate().map(|(k, ck)| ck * (b.powi(k as i32 + 1) - a.powi(k as i32 + 1)) / (k as f64 + 1.0)).sum()
}

/// Exact moments of B(r, p) ∩ C (the control solid of [`control_moments`]), centred on p.
///
/// In the frame with z along n, C is the ball of radius 1/κ centred at −n/κ (κ > 0). The two
/// spheres meet at z₀ = −κr²/2; below it the cross-section is the ball's disc, a² = r² − z²,
/// above it C's, a² = −z² − 2z/κ. Then V = ∫πa², ∫z = ∫πa²z, ∫z² = ∫πa²z², ∫x² = ∫πa⁴/4.
/// For κ < 0, C is the complement of the mirrored κ > 0 solid: full ball minus mirrored lens.
/// κ = 0 gives the half ball ([`half_ball_exact`]). Each term is O(1) as κ → 0 (no cancellation).
pub fn control_exact(r: f64, n: DVec3, kappa: f64) -> Moments {
    let k = kappa.abs();
    let (v, mz, mzz, mxx) = if k == 0.0 {
        let h = half_ball_exact(r, DVec3::Z);
        (h.v, h.m1[2], h.m2[2], h.m2[0])
    } else {
        let pi = std::f64::consts::PI;
        let z0 = -k * r * r / 2.0;
        let r2 = r * r;
        // Piece 1: a² = r² − z², a⁴ = r⁴ − 2r²z² + z⁴ on [−r, z0].
        let a2 = [r2, 0.0, -1.0];
        let a4 = [r2 * r2, 0.0, -2.0 * r2, 0.0, 1.0];
        // Piece 2: a² = −2z/κ − z², a⁴ = 4z²/κ² + 4z³/κ + z⁴ on [z0, 0].
        let b2 = [0.0, -2.0 / k, -1.0];
        let b4 = [0.0, 0.0, 4.0 / (k * k), 4.0 / k, 1.0];
        let shift = |c: &[f64]| -> Vec<f64> { std::iter::once(0.0).chain(c.iter().copied()).collect() };
        let both = |c1: &[f64], c2: &[f64]| poly_int(c1, -r, z0) + poly_int(c2, z0, 0.0);
        let v = pi * both(&a2, &b2);
        let mz = pi * both(&shift(&a2), &shift(&b2));
        let mzz = pi * both(&shift(&shift(&a2)), &shift(&shift(&b2)));
        let mxx = pi / 4.0 * both(&a4, &b4);
        if kappa > 0.0 {
            (v, mz, mzz, mxx)
        } else {
            let full_v = 4.0 / 3.0 * pi * r.powi(3);
            let full_2 = 4.0 / 15.0 * pi * r.powi(5);
            (full_v - v, mz, full_2 - mzz, full_2 - mxx)
        }
    };
    // Back to the grid frame: ∫x = Mz n, ∫xxᵀ = Mxx (I − nnᵀ) + Mzz nnᵀ.
    let t = |a: usize, b: usize| (mzz - mxx) * n[a] * n[b] + if a == b { mxx } else { 0.0 };
    Moments { v, m1: (n * mz).to_array(), m2: [t(0, 0), t(1, 1), t(2, 2), t(0, 1), t(0, 2), t(1, 2)] }
}

/// Outward unit normal guess from raw moments: opposite the barycenter offset; `None` when the
/// barycenter coincides with p (a ball entirely inside or outside, or degenerate).
pub fn normal_from(m: &Moments) -> Option<DVec3> {
    let s = m.first();
    (s.length_squared() > 0.0 && m.v > 0.0).then(|| -s.normalize())
}

/// Mean curvature (grid units) from a ball volume, eq. (28), clamped to |κ| ≤ 1/r.
fn h_ball(v: f64, r: f64) -> f64 {
    let pi = std::f64::consts::PI;
    (4.0 / (pi * r.powi(4)) * (2.0 * pi / 3.0 * r.powi(3) - v)).clamp(-1.0 / r, 1.0 / r)
}

/// Bias-corrected moments: `M_disc(D) − M_disc(C) + M_exact(C)` (see module doc).
///
/// The control C must follow D closely for the lattice errors to cancel, and C's curvature is
/// itself estimated from the corrected volume (eq. 28): a fixed point κ = H_ball(V_corr(κ)).
/// Plain iteration converges slowly (the slope is close to 1), so two passes are made, C₀ from
/// the raw moments and C₁ from the corrected ones, and the moments are extrapolated linearly
/// along C₀ → C₁ to the self-consistent κ (a secant step on the fixed point).
pub fn corrected_ball_moments(cols: &ColumnSet, p: DVec3, r: f64) -> Moments {
    let raw = ball_moments(cols, p, r);
    let correct = |m: &Moments| -> Option<(Moments, f64)> {
        let n = normal_from(m)?;
        let kappa = h_ball(m.v, r);
        Some((raw.add_scaled(&control_moments(p, r, n, kappa), -1.0).add_scaled(&control_exact(r, n, kappa), 1.0), kappa))
    };
    let Some((m0, k0)) = correct(&raw) else { return raw };
    let Some((m1, k1)) = correct(&m0) else { return m0 };
    // Along t: κ(t) = k0 + t(k1 − k0); the corrected moments give H(t) = k1 + t(h1 − k1).
    let h1 = h_ball(m1.v, r);
    let den = 2.0 * k1 - k0 - h1;
    let t = if den != 0.0 { (k1 - k0) / den } else { 1.0 };
    if !(0.0..=8.0).contains(&t) {
        return m1;
    }
    m0.add_scaled(&m1.add_scaled(&m0, -1.0), t)
}
