//! Exact moments of a ball cut by a sphere, and their inversion: the curvature κ of a sphere
//! and the ball centre's offset δ from it that give a measured volume and tangential trace
//! (not in the paper; it replaces the truncated series of eqs. 27–28 for the umbilic part).
//!
//! The solid lies below a sphere of signed curvature κ (convex > 0; κ < 0 a spherical cavity,
//! κ = 0 a half-space) whose top point is at z = −δ, with the ball B(r, 0): the centre is δ
//! outside the surface along the normal +z. Slicing along z, the region's cross-section is the
//! ball's disc, r² − z², below the height z₀ where the two spheres meet, and the sphere's,
//! ρ²(u) = u(2/κ − u) with u = −(z + δ), above it (for κ < 0 the sphere's slice is a hole in
//! the ball's, and the same signed integrals subtract it). With
//!
//!   u₀ = κ(r² − δ²)/(2(1 + κδ)),   a = u₀/κ = (r² − δ²)/(2(1 + κδ)),   z₀ = −δ − u₀,
//!
//! every moment is a polynomial in z₀, u₀, a and δ (no 1/κ, so κ = 0 is the flat cap):
//!
//!   V  = π(r²z₀ − z₀³/3 + 2r³/3) + π(a u₀ − u₀³/3)
//!   ∫z = π(r²z₀²/2 − z₀⁴/4 − r⁴/4) − π(δ(a u₀ − u₀³/3) + 2a u₀²/3 − u₀⁴/4)
//!   ∫z² = π(r²z₀³/3 − z₀⁵/5 + 2r⁵/15) + π(δ²(a u₀ − u₀³/3) + 2δ(2a u₀²/3 − u₀⁴/4) + a u₀³/2 − u₀⁵/5)
//!   ∫(x² + y²) = (π/2)(r⁴z₀ − 2r²z₀³/3 + z₀⁵/5 + 8r⁵/15) + (π/2)(4a²u₀/3 − a u₀³ + u₀⁵/5)
//!
//! valid for |κ|r < 1 and |δ| < r. On a sphere the barycenter lies on the axis, so the PCA's
//! tangential eigenvalues are M1 = M2 = ∫(x² + y²)/2: the volume and M1 + M2 are two equations
//! for (κ, δ), solved by Newton's method from the series solution. To first order they are
//! eq. 28 and the offset-free combination of `ball-robust`; unlike those, the solution is exact
//! on a sphere at every r < R and every offset (tested against the numerical lens).

use std::f64::consts::PI;

/// Exact moments about the ball centre: volume, ∫z, ∫z² and ∫(x² + y²).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LensMoments {
    /// Volume.
    pub v: f64,
    /// ∫ z (along the outward normal).
    pub z: f64,
    /// ∫ z².
    pub zz: f64,
    /// ∫ (x² + y²), the tangential trace.
    pub tan: f64,
}

/// The moments of B(r, 0) ∩ {below a sphere of curvature `kappa` whose top is at z = −`delta`}.
pub fn moments(r: f64, kappa: f64, delta: f64) -> LensMoments {
    let a = (r * r - delta * delta) / (2.0 * (1.0 + kappa * delta));
    let u = kappa * a;
    let z0 = -delta - u;
    let (r2, z2, u2) = (r * r, z0 * z0, u * u);
    let b0 = a * u - u2 * u / 3.0;
    let b1 = 2.0 * a * u2 / 3.0 - u2 * u2 / 4.0;
    LensMoments {
        v: PI * (r2 * z0 - z2 * z0 / 3.0 + 2.0 * r2 * r / 3.0) + PI * b0,
        z: PI * (r2 * z2 / 2.0 - z2 * z2 / 4.0 - r2 * r2 / 4.0) - PI * (delta * b0 + b1),
        zz: PI * (r2 * z2 * z0 / 3.0 - z2 * z2 * z0 / 5.0 + 2.0 * r2 * r2 * r / 15.0)
            + PI * (delta * delta * b0 + 2.0 * delta * b1 + a * u2 * u / 2.0 - u2 * u2 * u / 5.0),
        tan: PI / 2.0 * (r2 * r2 * z0 - 2.0 * r2 * z2 * z0 / 3.0 + z2 * z2 * z0 / 5.0 + 8.0 * r2 * r2 * r / 15.0)
            + PI / 2.0 * (4.0 * a * a * u / 3.0 - a * u2 * u + u2 * u2 * u / 5.0),
    }
}

/// The sphere curvature κ and offset δ (both in the units of `r`) whose lens has volume `v`
/// and tangential trace `tan` = M1 + M2; `None` when Newton's method leaves the region of
/// validity (|κ|r < 1, |δ| < r) or does not converge.
pub fn invert(r: f64, v: f64, tan: f64) -> Option<(f64, f64)> {
    // Dimensionless: r = 1. Start from the series (eq. 28 and the offset-free combination:
    // V = 2π/3 − πδ − πκ/4, tan = 4π/15 − πδ/2 − πκ/6 to first order).
    let (v, t) = (v / r.powi(3), tan / r.powi(5));
    let (dv, dt) = (v - 2.0 * PI / 3.0, t - 4.0 * PI / 15.0);
    // Solve [−π, −π/4; −π/2, −π/6]·(δ, κ) = (dv, dt).
    let det = PI * PI / 6.0 - PI * PI / 8.0;
    let mut delta = (-PI / 6.0 * dv + PI / 4.0 * dt) / det;
    let mut kappa = (PI / 2.0 * dv - PI * dt) / det;
    let residual = |k: f64, d: f64| {
        let m = moments(1.0, k, d);
        (m.v - v, m.tan - t)
    };
    for _ in 0..30 {
        if !(kappa.abs() < 0.999 && delta.abs() < 0.999) {
            return None;
        }
        let (f, g) = residual(kappa, delta);
        if f.abs() < 1e-15 && g.abs() < 1e-15 {
            break;
        }
        let e = 1e-7;
        let (fk, gk) = residual(kappa + e, delta);
        let (fd, gd) = residual(kappa, delta + e);
        let (a11, a12, a21, a22) = ((fk - f) / e, (fd - f) / e, (gk - g) / e, (gd - g) / e);
        let det = a11 * a22 - a12 * a21;
        let (sk, sd) = ((f * a22 - g * a12) / det, (a11 * g - a21 * f) / det);
        kappa -= sk;
        delta -= sd;
        if sk.abs() < 1e-13 && sd.abs() < 1e-13 {
            break;
        }
    }
    (kappa.is_finite() && delta.is_finite() && kappa.abs() < 0.999 && delta.abs() < 0.999).then_some((kappa / r, delta * r))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::estimate::exact::{axis_eigen, lens_at};

    /// The closed form against the numerical lens of the unit sphere (κ = 1, δ = zp − 1), and
    /// a cavity against the ball minus the numerical lens.
    #[test]
    fn closed_form_matches_the_numerical_lens() {
        for (r, d) in [(0.1, 0.0), (0.3, 0.05), (0.5, -0.2), (0.9, 0.1), (0.2, -0.15)] {
            let e = lens_at(r, 1.0 + d);
            let m = moments(r, 1.0, d);
            let rel = |a: f64, b: f64, p: i32| (a - b).abs() / r.powi(p);
            assert!(rel(m.v, e.v, 3) < 1e-9 && rel(m.z, e.m1[2], 4) < 1e-9, "{r} {d}: {m:?} vs {e:?}");
            assert!(rel(m.zz, e.m2[2], 5) < 1e-9 && rel(m.tan, 2.0 * e.m2[0], 5) < 1e-9, "{r} {d}: {m:?} vs {e:?}");
            // A cavity of curvature −1 with the centre δ outside the solid: the ball minus the
            // lens of the unit sphere whose surface is δ away on the other side.
            let c = moments(r, -1.0, d);
            let inner = lens_at(r, 1.0 - d);
            let ball_v = 4.0 * PI * r.powi(3) / 3.0;
            assert!(rel(c.v, ball_v - inner.v, 3) < 1e-9, "cavity {r} {d}: {} vs {}", c.v, ball_v - inner.v);
            assert!(rel(c.z, inner.m1[2], 4) < 1e-9, "cavity {r} {d}: {} vs {}", c.z, inner.m1[2]);
            assert!(rel(c.tan, 8.0 * PI * r.powi(5) / 15.0 - 2.0 * inner.m2[0], 5) < 1e-9, "cavity {r} {d}");
        }
        // κ = 0 is the flat cap, π(2r³ − 3r²δ + δ³)/3.
        let (r, d) = (1.0, 0.3);
        assert!((moments(r, 0.0, d).v - PI * (2.0 - 3.0 * d + d * d * d) / 3.0).abs() < 1e-12);
        assert!((moments(r, 1e-12, d).v - moments(r, -1e-12, d).v).abs() < 1e-10);
    }

    /// The inversion recovers κ and δ from the numerical lens at every r < R, to the
    /// quadrature's accuracy.
    #[test]
    fn inversion_is_exact_on_spheres() {
        for (r, d) in [(0.05, 0.0), (0.2, 0.02), (0.4, 0.0), (0.4, -0.08), (0.7, 0.15), (0.9, 0.0)] {
            let e = lens_at(r, 1.0 + d);
            let [m1, m2, _] = axis_eigen(&e);
            let (k, delta) = invert(r, e.v, m1 + m2).expect("converges");
            assert!((k - 1.0).abs() < 1e-7 && (delta - d).abs() < 1e-8 * r, "{r} {d}: κ {k} δ {delta}");
            let (k, delta) = invert(r, 4.0 * PI * r.powi(3) / 3.0 - e.v, 8.0 * PI * r.powi(5) / 15.0 - 2.0 * e.m2[0]).unwrap();
            assert!((k + 1.0).abs() < 1e-7 && (delta + d).abs() < 1e-8 * r, "cavity {r} {d}: κ {k} δ {delta}");
        }
    }
}
