//! The surface neighbourhoods: the patch N_p = B(r, p) ∩ Φ (Thm 6, eq. 26) and the intersection
//! curve c_s = S(r, p) ∩ Φ (Thm 5, eqs. 23–25).
//!
//! Their moments come from the mesh itself (exact triangle
//! clipping, `integrate::surface`); the covariance is again about the barycenter and not divided
//! by the measure (the printed "J_c = (1/L_c)∫…" would make M_c1 ≈ r²/2, not πr³). Re-derived in
//! the principal frame of z = ½(κ1x² + κ2y²), with κ_n(φ) = κ1cos²φ + κ2sin²φ, and checked by
//! quadrature on exact paraboloids and spheres (tests below):
//!
//! - curve: ρ(φ) = r − κ_n²r³/8, z(φ) = κ_n r²/2 (eq. 24 prints κ_n²r², and eq. 23's text
//!   ½κ_n(φ)²ρ², both typos for ½κ_nρ²); L_c as eq. 25; s_c = [0, 0, (κ1+κ2)r²/4] as printed;
//!   along d1 (the κ1 direction) M = πr³ + π/64((κ1−κ2)² − 12κ1(κ1+κ2))r⁵ (Thm 5 prints κ2 in
//!   the last factor of M_c1: the index is swapped), along d2 the same with 1 ↔ 2, and
//!   M_c3 = π(κ1−κ2)²r⁵/16 as printed;
//! - patch: A_p as eq. 26, s_p = [0, 0, (κ1+κ2)r²/8], M_p1 (along d1) and M_p3 as printed in
//!   Thm 6: M_p1 = πr⁴/4 + π/192(κ2² − 3κ1² − 6κ1κ2)r⁶, M_p3 = π/192(3κ1² + 3κ2² − 2κ1κ2)r⁶.
//!
//! The tangential eigenvalues depend on the curvatures quadratically (their difference is
//! −(3π/16)(κ1−κ2)(κ1+κ2)r⁵ for the curve, −(π/48)(κ1−κ2)(κ1+κ2)r⁶ for the patch), so the
//! estimators take the sum from the barycenter and the difference from the normal eigenvalue:
//!
//!   S = κ1 + κ2 = c·δ/r² with δ = (p − s)·n the barycenter's depth below p (c = 4 curve, 8 patch),
//!   D = κ1 − κ2 = √(16M_c3/(πr⁵)) (curve), √(max(0, 192M_p3/(πr⁶) − S²)/2) (patch),
//!   κ1 = (S + D)/2 ≥ κ2 = (S − D)/2,
//!
//! and d1 is the tangential eigenvector of the smaller eigenvalue when S ≥ 0, of the larger when
//! S < 0 (the sign of the difference above). On a sphere both are exact. The normal is the
//! eigenvector most aligned with an outward reference ([`super::Inputs::outward`]): on a surface
//! read one-sided, the surface's own faces' normal, so that these estimators need no ball; on a
//! closed one the ball neighbourhood's (the barycenter of B(r, p) ∩ D lies inside D whatever the
//! curvature's sign), since the barycenter of a patch or curve lies outside D where κ1 + κ2 < 0.
//! The record's fifth field (`Hbary`) is S/2.

use super::pca::Pca;
use super::{BallCurvature, Estimate, FifthField, Inputs, Request};
use crate::integrate::Moments;
use glam::DVec3;
use std::f64::consts::PI;

const H_BARY: FifthField = FifthField { name: "Hbary", length_power: -1 };

/// The `patch` estimator (Thm 6).
pub struct Patch;

impl Estimate for Patch {
    fn prefix(&self) -> &'static str {
        "patch"
    }
    fn fifth_field(&self) -> FifthField {
        H_BARY
    }
    fn requests(&self) -> &'static [Request] {
        &[Request::Patch]
    }
    fn extra_cost(&self) -> f64 {
        14.0
    }
    fn estimate(&self, inputs: &Inputs, h_world: f64) -> Option<BallCurvature> {
        surface_curvature(SurfaceKind::Patch, inputs.extra.first()?, inputs.outward(), inputs.radius_vox, h_world)
    }
}

/// The `curve` estimator (Thm 5).
pub struct Curve;

impl Estimate for Curve {
    fn prefix(&self) -> &'static str {
        "curve"
    }
    fn fifth_field(&self) -> FifthField {
        H_BARY
    }
    fn requests(&self) -> &'static [Request] {
        &[Request::Curve]
    }
    fn extra_cost(&self) -> f64 {
        11.0
    }
    fn estimate(&self, inputs: &Inputs, h_world: f64) -> Option<BallCurvature> {
        surface_curvature(SurfaceKind::Curve, inputs.extra.first()?, inputs.outward(), inputs.radius_vox, h_world)
    }
}

/// Which surface neighbourhood [`surface_curvature`] reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SurfaceKind {
    /// B(r, p) ∩ Φ, moments with `v` the area.
    Patch,
    /// S(r, p) ∩ Φ, moments with `v` the length.
    Curve,
}

/// Estimates curvature from the patch or curve moments `m` (grid units, about p) at radius
/// `radius_vox`, by the inversion of Thms 5–6 in the module doc. `outward` points out of D (the
/// ball neighbourhood's p − s). `None` when the neighbourhood is (nearly) empty.
pub fn surface_curvature(kind: SurfaceKind, m: &Moments, outward: DVec3, radius_vox: f64, h_world: f64) -> Option<BallCurvature> {
    let r = radius_vox;
    let small = match kind {
        SurfaceKind::Patch => 1e-3 * PI * r * r,
        SurfaceKind::Curve => 1e-3 * 2.0 * PI * r,
    };
    if m.v.is_nan() || m.v <= small {
        return None;
    }
    let p = Pca::new(m, m.v, |_| outward)?;
    let depth = -p.s.dot(p.normal);
    let (sum, diff) = match kind {
        // Thm 6: s_p = (κ1+κ2)r²/8, M_p3 = π/192(2(κ1−κ2)² + (κ1+κ2)²)r⁶.
        SurfaceKind::Patch => {
            let sum = 8.0 * depth / (r * r);
            (sum, (0.5 * (192.0 * p.m3 / (PI * r.powi(6)) - sum * sum)).max(0.0).sqrt())
        }
        // Thm 5: s_c = (κ1+κ2)r²/4, M_c3 = π(κ1−κ2)²r⁵/16.
        SurfaceKind::Curve => (4.0 * depth / (r * r), (16.0 * p.m3.max(0.0) / (PI * r.powi(5))).sqrt()),
    };
    // The κ1 direction has the smaller tangential eigenvalue when κ1 + κ2 > 0.
    let (d1, other) = if sum >= 0.0 { (p.t1, p.t2) } else { (p.t2, p.t1) };
    Some(p.curvature(0.5 * (sum + diff), 0.5 * (sum - diff), 0.5 * sum, d1, other, h_world))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::estimate::exact::{axis_eigen, paraboloid};

    /// Thms 5 and 6 (as corrected in the module doc) against quadrature on exact paraboloids:
    /// the measured r⁴/r⁵/r⁶ coefficients match the expansions to within O(r²).
    #[test]
    fn patch_and_curve_expansions_match_quadrature() {
        for (k1, k2) in [(1.0, 0.3), (0.8, -0.5), (-0.2, -0.9)] {
            for r in [0.1, 0.05] {
                let (mp, mc) = paraboloid(k1, k2, r);
                let rel = |got: f64, want: f64| (got - want).abs() / want.abs().max(0.1);
                let (s, d) = (k1 + k2, k1 - k2);
                let tol = 2.0 * r * r;
                // Curve: eq. 25, Thm 5 (M along x with κ1, as corrected).
                let [cx, cy, cz] = axis_eigen(&mc);
                let c5 = PI / 64.0;
                assert!(rel((mc.v - 2.0 * PI * r) / r.powi(3), PI / 32.0 * (k1 * k1 - 10.0 * k1 * k2 + k2 * k2)) < tol, "L {k1} {k2} {r}");
                assert!(rel(mc.m1[2] / mc.v / (r * r), s / 4.0) < tol, "s_c {k1} {k2} {r}");
                assert!(rel((cx - PI * r.powi(3)) / r.powi(5), c5 * (d * d - 12.0 * k1 * s)) < tol, "M_c1 {k1} {k2} {r}");
                assert!(rel((cy - PI * r.powi(3)) / r.powi(5), c5 * (d * d - 12.0 * k2 * s)) < tol, "M_c2 {k1} {k2} {r}");
                assert!(rel(cz / r.powi(5), PI / 16.0 * d * d) < tol, "M_c3 {k1} {k2} {r}");
                // Patch: eq. 26, Thm 6.
                let [px, py, pz] = axis_eigen(&mp);
                let c6 = PI / 192.0;
                assert!(rel((mp.v - PI * r * r) / r.powi(4), PI / 32.0 * d * d) < tol, "A_p {k1} {k2} {r}");
                assert!(rel(mp.m1[2] / mp.v / (r * r), s / 8.0) < tol, "s_p {k1} {k2} {r}");
                assert!(
                    rel((px - PI * r.powi(4) / 4.0) / r.powi(6), c6 * (k2 * k2 - 3.0 * k1 * k1 - 6.0 * k1 * k2)) < tol,
                    "M_p1 {k1} {k2} {r}"
                );
                assert!(
                    rel((py - PI * r.powi(4) / 4.0) / r.powi(6), c6 * (k1 * k1 - 3.0 * k2 * k2 - 6.0 * k1 * k2)) < tol,
                    "M_p2 {k1} {k2} {r}"
                );
                assert!(rel(pz / r.powi(6), c6 * (3.0 * k1 * k1 + 3.0 * k2 * k2 - 2.0 * k1 * k2)) < tol, "M_p3 {k1} {k2} {r}");
                // The estimators invert them: κ1, κ2 and d1 = x, with the normal along −z
                // (the paraboloid's solid lies above it, z > ½(k1x² + k2y²)).
                for kind in [SurfaceKind::Patch, SurfaceKind::Curve] {
                    let m = if kind == SurfaceKind::Patch { &mp } else { &mc };
                    let c = surface_curvature(kind, m, -DVec3::Z, r, 1.0).unwrap();
                    assert!((c.k1 - k1).abs() < 0.05 * r && (c.k2 - k2).abs() < 0.05 * r, "{kind:?} {k1} {k2} {r}: {c:?}");
                    assert!(c.d1.x.abs() > 0.999 && (c.normal + DVec3::Z).length() < 1e-9, "{kind:?} {k1} {k2} {r}: {c:?}");
                }
            }
        }
    }

    /// On a sphere the patch (a cap: area πr², depth uniform on [0, r²/2]) and the curve (a
    /// circle of radius r√(1 − r²/4) at depth r²/2) give the curvature exactly, and their
    /// tangential eigenvalues have the leading terms of Thms 5–6 in sign and size.
    #[test]
    fn patch_and_curve_on_exact_sphere_caps() {
        for r in [0.4, 0.1, 0.02] {
            let h = r * r / 2.0;
            // Cap about p = (0, 0, 0) on the unit sphere centred at (0, 0, −1).
            let mxx = PI * (h * h - h * h * h / 3.0);
            let cap =
                Moments { v: PI * r * r, m1: [0.0, 0.0, -PI * r * r * h / 2.0], m2: [mxx, mxx, PI * r * r * h * h / 3.0, 0.0, 0.0, 0.0] };
            let rho = r * (1.0 - r * r / 4.0).sqrt();
            let l = 2.0 * PI * rho;
            let circle = Moments { v: l, m1: [0.0, 0.0, -l * h], m2: [PI * rho.powi(3), PI * rho.powi(3), l * h * h, 0.0, 0.0, 0.0] };
            for (kind, m) in [(SurfaceKind::Patch, &cap), (SurfaceKind::Curve, &circle)] {
                let c = surface_curvature(kind, m, DVec3::Z, r, 1.0).unwrap();
                // D = √(cancelling difference): rounding of 1e-16 shows as 1e-8.
                assert!((c.k1 - 1.0).abs() < 1e-6 && (c.k2 - 1.0).abs() < 1e-6, "{kind:?} {r}: {c:?}");
                assert!((c.normal - DVec3::Z).length() < 1e-12);
            }
            // Leading bias terms: −πr⁶/24 (patch, Thm 6 with κ = 1) and −3πr⁵/8 (curve, Thm 5).
            let [px, ..] = axis_eigen(&cap);
            let [cx, ..] = axis_eigen(&circle);
            assert!(((px - PI * r.powi(4) / 4.0) / (-PI * r.powi(6) / 24.0) - 1.0).abs() < 1e-12);
            assert!(((cx - PI * r.powi(3)) / (-3.0 * PI * r.powi(5) / 8.0) - 1.0).abs() < 0.2 * r * r);
        }
    }
}
