//! Exact moments of analytic neighbourhoods, for the estimators' tests: lenses of a ball cut
//! by the unit sphere (Simpson in z) and the patch and curve on exact paraboloids (quadrature
//! in polar coordinates).

use crate::integrate::Moments;
use glam::DVec3;
use std::f64::consts::PI;

/// Exact lens moments of B(r, p) ∩ {unit ball}, p on the unit sphere at +z, by a fine
/// Simpson rule along z (cross-sections are discs).
pub fn lens(r: f64) -> Moments {
    lens_at(r, 1.0)
}

/// The same with p at (0, 0, zp).
pub fn lens_at(r: f64, zp: f64) -> Moments {
    let rho2 = |z: f64| (1.0 - z * z).min(r * r - (z - zp) * (z - zp)).max(0.0);
    // Where the two spheres' cross-sections are equal: 1 − z² = r² − (z − zp)².
    let zc = (1.0 - r * r + zp * zp) / (2.0 * zp);
    let simpson = |f: &dyn Fn(f64) -> f64, a: f64, b: f64| {
        let n = 20000;
        let h = (b - a) / n as f64;
        (0..=n)
            .map(|i| {
                f(a + i as f64 * h)
                    * if i == 0 || i == n {
                        1.0
                    } else if i % 2 == 1 {
                        4.0
                    } else {
                        2.0
                    }
            })
            .sum::<f64>()
            * h
            / 3.0
    };
    let tot = |f: &dyn Fn(f64) -> f64| simpson(f, zp - r, zc) + simpson(f, zc, 1.0);
    let v = tot(&|z| PI * rho2(z));
    let mz = tot(&|z| PI * rho2(z) * (z - zp));
    let mzz = tot(&|z| PI * rho2(z) * (z - zp) * (z - zp));
    let mxx = tot(&|z| PI * rho2(z) * rho2(z) / 4.0);
    Moments { v, m1: [0.0, 0.0, mz], m2: [mxx, mxx, mzz, 0.0, 0.0, 0.0] }
}

/// Patch and curve moments about p = 0 on the exact paraboloid z = ½(k1x² + k2y²) with the
/// sphere |x| = r, by quadrature in polar coordinates: the curve's ρ(φ) by Newton, Simpson in
/// ρ, the periodic trapezoid rule in φ (spectrally accurate).
pub fn paraboloid(k1: f64, k2: f64, r: f64) -> (Moments, Moments) {
    let z = |x: f64, y: f64| 0.5 * (k1 * x * x + k2 * y * y);
    let add = |m: &mut Moments, x: DVec3, w: f64| {
        m.v += w;
        for k in 0..3 {
            m.m1[k] += w * x[k];
        }
        for (k, (i, j)) in [(0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)].into_iter().enumerate() {
            m.m2[k] += w * x[i] * x[j];
        }
    };
    let (mut patch, mut curve) = (Moments::default(), Moments::default());
    let (nphi, nrho) = (720, 400);
    for i in 0..nphi {
        let phi = i as f64 / nphi as f64 * 2.0 * PI;
        let (sn, cs) = phi.sin_cos();
        let kn = k1 * cs * cs + k2 * sn * sn;
        // ρ² + (½κ_n ρ²)² = r²
        let mut rho = r;
        for _ in 0..50 {
            let zz = 0.5 * kn * rho * rho;
            rho -= (rho * rho + zz * zz - r * r) / (2.0 * rho + 2.0 * zz * kn * rho);
        }
        let dphi = 2.0 * PI / nphi as f64;
        // Curve: x(φ) = (ρc, ρs, z), ds = |x'(φ)| dφ with ρ'(φ) from the implicit equation.
        let zc = 0.5 * kn * rho * rho;
        let (z_rho, z_phi) = (kn * rho, rho * rho * (k2 - k1) * sn * cs);
        let drho = -(2.0 * zc * z_phi) / (2.0 * rho + 2.0 * zc * z_rho);
        let dx = DVec3::new(drho * cs - rho * sn, drho * sn + rho * cs, z_rho * drho + z_phi);
        add(&mut curve, DVec3::new(rho * cs, rho * sn, zc), dx.length() * dphi);
        // Patch: dA = √(1 + |∇z|²) t dt dφ.
        for j in 0..=nrho {
            let t = rho * j as f64 / nrho as f64;
            let wj = if j == 0 || j == nrho {
                1.0
            } else if j % 2 == 1 {
                4.0
            } else {
                2.0
            };
            let (x, y) = (t * cs, t * sn);
            let g2 = (k1 * x).powi(2) + (k2 * y).powi(2);
            add(&mut patch, DVec3::new(x, y, z(x, y)), (1.0 + g2).sqrt() * t * wj * rho / nrho as f64 / 3.0 * dphi);
        }
    }
    (patch, curve)
}

/// Covariance eigenvalues about the barycenter along x, y, z (the principal frame).
pub fn axis_eigen(m: &Moments) -> [f64; 3] {
    let s = m.first() / m.v;
    [0, 1, 2].map(|k| m.m2[k] - m.v * s[k] * s[k])
}
