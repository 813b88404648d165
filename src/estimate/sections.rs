//! Exact moments of a ball cut by a surface of two different principal curvatures, and their
//! inversion: k1, k2 and the ball centre's offset δ that give a measured volume and tangential
//! eigenvalues (not in the paper; it replaces the leading-order anisotropy of eqs. 11–12,
//! M2 − M1 = π(κ1 − κ2)r⁶/24, and the sphere model of [`lens`] where the curvatures differ).
//!
//! **The model.** In units of r (r = 1), with the surface through the origin, the outward normal
//! +z and the principal directions x (k1) and y (k2), the solid lies below
//!
//!   z = −(k1x² + k2y²) / (1 + √(1 − k1²x² − k2²y²)),
//!
//! cut by the ball B(1, (0, 0, δ)). Its curvatures at the origin are k1 and k2; its higher-order
//! terms, which one radius cannot measure, are chosen so that it is the sphere when k1 = k2,
//! the circular cylinder when one curvature is 0, the plane, and has circles of curvature k1
//! and k2 as its principal sections (a torus's at its equators). It is smooth, continuous in
//! (k1, k2) and odd under the complement (k1, k2 → −k2, −k1 with x ↔ y). Tried first and not
//! kept: the quadric k1x² + k2y² + cz² + 2z ≤ 0 with one c (the larger curvature), which
//! leaves the less curved section an ellipse: on the meshed torus (1, 0.4) at r = 0.2,
//! r/h = 32 it gave the inner equator +3.8% in k1 and the outer −0.6% in k2, where both of this
//! model's principal sections are the torus's.
//!
//! **The moments.** The solid is even in x and y, so the barycenter lies on the z-axis and
//! the covariance is diagonal: the tangential eigenvalues are M1 = ∫x², M2 = ∫y² about the
//! centre. Each column z ∈ [δ − s, δ + s] is cut at the surface ([`moments`]): in polar
//! coordinates, in θ with ρ = sin θ (s = cos θ is then smooth), Gauss–Legendre between the kinks
//! where the surface crosses a column end, and the midpoint rule in φ (the periodic trapezoid
//! rule on a quarter). At k1 = k2 this is the closed-form lens to 1e-12 for |k| ≤ 0.95 and
//! |δ| ≤ 0.3 (the sphere's far side is then out of the ball).
//!
//! **The inversion.** The model's volume and trace differ from the lens of curvature
//! H = (k1 + k2)/2 by terms of order g² (g = (k1 − k2)/2), and its M2 − M1 = g·A with A → π/12:
//! a table of ΔV, ΔT and A over (H, g, δ) ([`Table`], tricubic), added to the closed-form lens
//! at (H, δ), gives the three moments; the chord method solves V, M1 + M2, M2 − M1 for
//! (H, g, δ) from the lens fit and the leading-order anisotropy.

use super::lens;
use super::pca::Pca;
use glam::{DMat3, DVec3};
use std::f64::consts::PI;
use std::sync::OnceLock;

/// Moments about the ball centre of B(1, (0, 0, δ)) ∩ the model solid.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SectionMoments {
    /// Volume.
    pub v: f64,
    /// ∫ x² (along k1): M1.
    pub xx: f64,
    /// ∫ y² (along k2): M2.
    pub yy: f64,
}

/// Gauss–Legendre nodes and weights on [0, 1].
fn gauss(n: usize) -> Vec<(f64, f64)> {
    crate::integrate::quadric::gauss_legendre(n).into_iter().map(|(x, w)| ((1.0 - x) / 2.0, w / 2.0)).collect()
}

/// The model surface's height over the column at ρ in the direction of normal curvature
/// `kn` = k1cos²φ + k2sin²φ and `mu` = k1²cos²φ + k2²sin²φ (module doc).
fn height(rho: f64, kn: f64, mu: f64) -> f64 {
    let r2 = rho * rho;
    -kn * r2 / (1.0 + (1.0 - mu * r2).max(0.0).sqrt())
}

/// The moments of B(1, (0, 0, `d`)) ∩ the model solid of curvatures `k1`, `k2`
/// (max |k| ≤ 1) by quadrature with `nphi` angles on a quarter (module doc).
pub fn moments(k1: f64, k2: f64, d: f64, nphi: usize) -> SectionMoments {
    let nodes = gauss(12);
    let samples = 24;
    let mut out = SectionMoments::default();
    for i in 0..nphi {
        let phi = (i as f64 + 0.5) / nphi as f64 * PI / 2.0;
        let (sn, cs) = phi.sin_cos();
        let (kn, mu) = (k1 * cs * cs + k2 * sn * sn, k1 * k1 * cs * cs + k2 * k2 * sn * sn);
        // In θ (ρ = sin θ): the column [d − s, d + s] below the surface z.
        let ends = |t: f64| {
            let (z, s) = (height(t.sin(), kn, mu), t.cos());
            (z - (d - s), z - (d + s))
        };
        // Kinks: where the surface meets a column end.
        let mut cuts = vec![0.0, PI / 2.0];
        let h = PI / 2.0 / samples as f64;
        let end = |t: f64, k: usize| if k == 0 { ends(t).0 } else { ends(t).1 };
        for j in 0..samples {
            let (a, b) = (j as f64 * h, (j + 1) as f64 * h);
            for k in 0..2 {
                let fa = end(a, k);
                if (fa < 0.0) != (end(b, k) < 0.0) {
                    let (mut lo, mut hi) = (a, b);
                    for _ in 0..44 {
                        let m = 0.5 * (lo + hi);
                        if (end(m, k) < 0.0) == (fa < 0.0) {
                            lo = m;
                        } else {
                            hi = m;
                        }
                    }
                    cuts.push(0.5 * (lo + hi));
                }
            }
        }
        cuts.sort_by(f64::total_cmp);
        // Four quarters.
        let w_phi = 2.0 * PI / nphi as f64;
        for p in cuts.windows(2) {
            let (a, b) = (p[0], p[1]);
            for &(x, w) in &nodes {
                let t = a + (b - a) * x;
                let (rho, s) = (t.sin(), t.cos());
                let (below, above) = ends(t);
                // The length of the column below the surface.
                let len = below.max(0.0) - above.max(0.0);
                let wt = w * (b - a) * rho * s * w_phi * len;
                out.v += wt;
                out.xx += wt * rho * rho * cs * cs;
                out.yy += wt * rho * rho * sn * sn;
            }
        }
    }
    out
}

/// Table nodes: H and g in steps of [`STEP`] over [−1, 1] and [0, 1], δ in steps of
/// [`STEP_D`] over ±[`D_MAX`].
const STEP: f64 = 0.05;
const NH: usize = 41;
const NG: usize = 21;
const STEP_D: f64 = 0.1;
const D_MAX: f64 = 0.3;
const ND: usize = 7;
/// Angles per quarter of the table's quadrature (converged to 1e-11 at 8, `tests`).
const NPHI: usize = 8;
/// How far past |H| + g = 1 the nodes go: the model (its height clamped where a section would
/// turn vertical) continued smoothly, so the tricubic stencil of a result inside |H| + g < 1,
/// which reaches two steps up in H and g, finds no NaN node (without them the inversion gave
/// up from max|k|·r ≈ 0.75: the meshed torus (1, 0.4) at r = 0.33, k1·r = 0.83, read k1 2.5%
/// low all around the tube).
const EXTRA: f64 = 0.2;

/// The model's departure from the lens (module doc), per node (H, g, δ): ΔV, ΔT = Δ(M1 + M2)
/// and A = (M2 − M1)/g; NaN where |H| + g ≥ 1 + `EXTRA` or |H| ≥ 1 (r ≥ R for a curvature).
pub struct Table {
    nodes: Vec<[f64; 3]>,
}

impl Table {
    fn build() -> Table {
        use rayon::prelude::*;
        let nodes = (0..NH * NG * ND)
            .into_par_iter()
            .map(|i| {
                let h = -1.0 + (i / (NG * ND)) as f64 * STEP;
                let g = ((i / ND) % NG) as f64 * STEP;
                let d = -D_MAX + (i % ND) as f64 * STEP_D;
                if h.abs() + g >= 1.0 + EXTRA || h.abs() >= 1.0 {
                    return [f64::NAN; 3];
                }
                // At g = 0 the model is the lens, and A is the limit.
                let g = g.max(1e-4);
                let (k1, k2) = (h + g, h - g);
                let m = moments(k1, k2, d, NPHI);
                let l = lens::moments(1.0, h, d);
                let (dv, dt) = if g <= 1e-4 { (0.0, 0.0) } else { (m.v - l.v, m.xx + m.yy - l.tan) };
                [dv, dt, (m.yy - m.xx) / g]
            })
            .collect();
        Table { nodes }
    }

    /// The table, built on first use (6027 nodes, 3829 of them quadratures, in parallel).
    pub fn get() -> &'static Table {
        static T: OnceLock<Table> = OnceLock::new();
        T.get_or_init(Table::build)
    }

    /// ΔV, ΔT and A at (H, g, δ), tricubic (Catmull–Rom); `None` outside the table or next to
    /// a NaN node.
    fn at(&self, h: f64, g: f64, d: f64) -> Option<[f64; 3]> {
        let x = [(h + 1.0) / STEP, g / STEP, (d + D_MAX) / STEP_D];
        let n = [NH, NG, ND];
        if !(0..3).all(|k| x[k] >= 0.0 && x[k] <= (n[k] - 1) as f64) {
            return None;
        }
        let cell: [usize; 3] = std::array::from_fn(|k| (x[k] as usize).min(n[k] - 2));
        let weights = |t: f64| {
            let (t2, t3) = (t * t, t * t * t);
            [(-t3 + 2.0 * t2 - t) / 2.0, (3.0 * t3 - 5.0 * t2 + 2.0) / 2.0, (-3.0 * t3 + 4.0 * t2 + t) / 2.0, (t3 - t2) / 2.0]
        };
        let w: [[f64; 4]; 3] = std::array::from_fn(|k| weights(x[k] - cell[k] as f64));
        // The stencil i − 1 … i + 2, clamped at the table's edges.
        let index = |k: usize, a: usize| (cell[k] + a).saturating_sub(1).min(n[k] - 1);
        let mut out = [0.0; 3];
        for a in 0..4 {
            for b in 0..4 {
                let wab = w[0][a] * w[1][b];
                let row = (index(0, a) * NG + index(1, b)) * ND;
                for c in 0..4 {
                    let node = self.nodes[row + index(2, c)];
                    for k in 0..3 {
                        out[k] += wab * w[2][c] * node[k];
                    }
                }
            }
        }
        out.iter().all(|v| v.is_finite()).then_some(out)
    }
}

/// The curvatures k1 ≥ k2 and the centre's offset δ (units of `r`) whose model has volume `v`
/// and the tangential eigenvalues M1 ≤ M2 of `p` (along k1 and k2), starting from the sphere fit
/// (`kappa`, `delta`) of [`lens::invert`] and `p`'s leading-order anisotropy; `None` where the
/// iteration leaves the table, does not converge, or ends at |H| + g ≥ 1 (a curvature with
/// r ≥ R, where the model is only the table's continuation). The chord method: the Jacobian at
/// the start (finite differences), a few steps with it, since the g² terms change it little.
pub fn invert(r: f64, v: f64, p: &Pca, (kappa, delta): (f64, f64)) -> Option<(f64, f64, f64)> {
    let table = Table::get();
    // Dimensionless: r = 1; x = (H, g, δ).
    let want = DVec3::new(v / r.powi(3), (p.m1 + p.m2) / r.powi(5), (p.m2 - p.m1) / r.powi(5));
    let residual = |x: DVec3| -> Option<DVec3> {
        let [dv, dt, a] = table.at(x.x, x.y, x.z)?;
        let l = lens::moments(1.0, x.x, x.z);
        Some(DVec3::new(l.v + dv, l.tan + dt, x.y * a) - want)
    };
    let mut x = DVec3::new(kappa * r, p.half_anisotropy(r).max(0.0) * r, delta / r);
    let mut f = residual(x)?;
    let e = 1e-6;
    let col = |k: usize| -> Option<DVec3> {
        let mut y = x;
        y[k] += e;
        Some((residual(y)? - f) / e)
    };
    let inv = DMat3::from_cols(col(0)?, col(1)?, col(2)?).inverse();
    for _ in 0..10 {
        let step = inv * f;
        x -= step;
        x.y = x.y.abs();
        f = residual(x)?;
        if f.abs().max_element() < 1e-12 {
            break;
        }
    }
    (f.abs().max_element() < 1e-10 && x.x.abs() + x.y < 1.0).then_some(((x.x + x.y) / r, (x.x - x.y) / r, x.z * r))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The quadrature against the closed-form lens where the model is a sphere, and converged in
    /// the angles elsewhere (the table's against 64).
    #[test]
    fn quadrature_matches_the_lens_and_converges() {
        for (k, d) in [(0.5, 0.0), (0.3, 0.1), (-0.4, -0.1), (0.0, 0.2), (0.9, -0.05), (-0.9, 0.3)] {
            let m = moments(k, k, d, 16);
            let l = lens::moments(1.0, k, d);
            assert!(
                (m.v - l.v).abs() < 1e-12 && (m.xx + m.yy - l.tan).abs() < 1e-12 && (m.xx - m.yy).abs() < 1e-12,
                "{k} {d}: {m:?} {l:?}"
            );
        }
        for (k1, k2, d) in [(0.6, 0.16, 0.05), (0.6, -0.4, 0.0), (0.0, -0.7, -0.1), (0.3, -0.3, 0.0)] {
            let (a, b) = (moments(k1, k2, d, NPHI), moments(k1, k2, d, 64));
            assert!((a.v - b.v).abs() < 1e-10 && (a.xx - b.xx).abs() < 1e-10 && (a.yy - b.yy).abs() < 1e-10, "{k1} {k2} {d}: {a:?} {b:?}");
        }
    }

    /// The model surface is the sphere, the circular cylinder and the plane, and its principal
    /// sections are circles.
    #[test]
    fn the_model_is_the_sphere_the_cylinder_and_the_plane() {
        let at = |k1: f64, k2: f64, x: f64, y: f64| {
            let rho = x.hypot(y);
            let (cs, sn) = (x / rho, y / rho);
            height(rho, k1 * cs * cs + k2 * sn * sn, k1 * k1 * cs * cs + k2 * k2 * sn * sn)
        };
        for (x, y) in [(0.3, 0.4), (-0.7, 0.1), (0.05, -0.9)] {
            // Sphere of radius 2 centred at (0, 0, −2); cylinder of radius 2 along y; plane.
            let z = at(0.5, 0.5, x, y);
            assert!((x * x + y * y + (z + 2.0) * (z + 2.0) - 4.0).abs() < 1e-12, "sphere {x} {y}: {z}");
            let z = at(0.5, 0.0, x, y);
            assert!((x * x + (z + 2.0) * (z + 2.0) - 4.0).abs() < 1e-12, "cylinder {x} {y}: {z}");
            let z = at(0.0, -0.5, x, y);
            assert!((y * y + (z - 2.0) * (z - 2.0) - 4.0).abs() < 1e-12, "concave cylinder {x} {y}: {z}");
            assert_eq!(at(0.0, 0.0, x, y), 0.0);
            // The principal sections of a saddle: circles of radius 1/0.6 and 1/0.4.
            let (zx, zy) = (at(0.6, -0.4, x, 1e-300), at(0.6, -0.4, 1e-300, y));
            assert!((x * x + (zx + 1.0 / 0.6).powi(2) - (1.0 / 0.6f64).powi(2)).abs() < 1e-12, "section x {x}: {zx}");
            assert!((y * y + (zy - 2.5).powi(2) - 6.25).abs() < 1e-12, "section y {y}: {zy}");
        }
    }

    /// The inversion recovers k1, k2 and δ from the model's own moments (the quadrature, off the
    /// table's nodes), to the table's interpolation, and from moments in any units.
    #[test]
    fn inversion_recovers_the_model() {
        for (k1, k2, d, tol) in [
            (0.58, 0.16, 0.0, 2e-4),
            (0.23, 0.065, 0.0, 2e-5),
            (0.61, -0.41, 0.0, 2e-4),
            (0.3, -0.3, 0.0, 2e-4),
            (0.37, 0.0, 0.0, 2e-4),
            (-0.12, -0.45, 0.0, 2e-4),
            (0.58, 0.16, 0.02, 2e-4),
            (0.3, -0.2, -0.13, 2e-4),
            (-0.2, -0.5, 0.22, 5e-4),
            (0.83, 0.23, 0.0, 2e-4),
            (0.83, -0.5, 0.0, 2e-4),
            (0.9, 0.1, 0.01, 2e-4),
            (0.78, 0.3, 0.0, 2e-4),
            (0.93, -0.2, 0.0, 2e-4),
            (-0.1, -0.85, 0.0, 2e-4),
            (0.96, 0.5, 0.0, 2e-4),
            (0.95, 0.75, -0.05, 2e-4),
            (0.85, 0.2, 0.1, 2e-4),
        ] {
            let m = moments(k1, k2, d, 16);
            let start = lens::invert(1.0, m.v, m.xx + m.yy).unwrap();
            let half = 12.0 * (m.yy - m.xx) / PI;
            let lead = (start.0 + half - k1).abs().max((start.0 - half - k2).abs());
            for r in [1.0f64, 0.01] {
                let s = r.powi(5);
                let p = Pca { normal: DVec3::Z, m1: m.xx * s, m2: m.yy * s, m3: 0.0, t1: DVec3::X, t2: DVec3::Y, s: DVec3::ZERO };
                let (a, b, delta) = invert(r, m.v * r.powi(3), &p, (start.0 / r, start.1 * r)).expect("converges");
                let e = (a * r - k1).abs().max((b * r - k2).abs()).max((delta / r - d).abs());
                assert!(
                    e < tol && e < 0.2 * lead,
                    "{k1} {k2} {d} r {r}: {a} {b} {delta}, error {e:.2e} (the lens and leading order: {lead:.2e})"
                );
            }
        }
    }
}
