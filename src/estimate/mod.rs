//! Curvature estimators from ball-neighbourhood moments (eqs. 3, 9–13, 27, 28; Thms 2–3).
//!
//! From the moments of N_b = B(r, p) ∩ D about p: V, barycenter offset s = ∫x / V, covariance
//! J = ∫x xᵀ − V s sᵀ (eq. 3, about the barycenter). J's eigenvector most aligned with s is the
//! normal (Thm 3), oriented outward (opposite s, since the barycenter lies inside D). The two
//! tangential eigenvalues M1 ≤ M2 give (eq. 27, from eqs. 11–12)
//!
//!   k1 = 6/(πr⁶)(M2 − 3M1) + 8/(5r) ≥ k2 = 6/(πr⁶)(M1 − 3M2) + 8/(5r),
//!
//! with d1 the eigenvector of M1 (the direction of k1) and d2 of M2. Check: with eqs. 11–12,
//! M2 − 3M1 = −4πr⁵/15 + πκ1 r⁶/6, so the first line returns κ1 up to O(r). On the unit sphere
//! at r = 0.1 the formula's own bias with exact integrals is −0.06% (exact lens integrals,
//! see the tests). H_ball = 4/(πr⁴)(2πr³/3 − V) (eq. 28), exact on a sphere.
//! Convex is positive, normals point outward. Units: moments in grid units, curvatures returned
//! in world units (1/world length).
//!
//! **Sphere neighbourhood** N_s = S(r, p) ∩ D (Thm 4, eqs. 18–22). Its area A_s, first moment and
//! second moments are the r-derivatives of the ball's (eq. 22), which the caller supplies. The
//! same PCA (covariance J_s = ∫x xᵀ − A_s s sᵀ) gives the tangential eigenvalues M_s1 ≤ M_s2, and
//! eqs. 19–20, M_s1 = 2πr⁴/3 − π(3κ1 + κ2)r⁵/8, M_s2 = 2πr⁴/3 − π(κ1 + 3κ2)r⁵/8, invert to
//!
//!   M_s2 − M_s1 = π(κ1 − κ2)r⁵/4,  M_s1 + M_s2 = 4πr⁴/3 − π(κ1 + κ2)r⁵/2
//!   ⇒ κ_s1 = (M_s2 − 3M_s1)/(πr⁵) + 4/(3r) ≥ κ_s2 = (M_s1 − 3M_s2)/(πr⁵) + 4/(3r).
//!
//! (Eqs. 19–20 are the r-derivatives of eqs. 11–12, as the proof of Thm 4 says; both check.)
//! The mean curvature from the area: A_s = dV_b/dr = 2πr² − πHr³ + O(r⁴), so
//! H_sphere = (2πr² − A_s)/(πr³), exact on a sphere (the cap of S(r) inside a ball of radius R
//! has area 2πr² − πr³/R).
//!
//! **Offset-robust ball** (`ballrobust`, beyond the paper). Eq. 27 assumes p on the surface. A
//! vertex at distance δ outside it (scanner noise) shifts the moments at first order,
//! V → V − πr²δ and M1 + M2 → M1 + M2 − πr⁴δ/2 (the disc where the surface cuts the ball), which
//! moves both eq. 27 curvatures by +3δ/r²: 130% of 1/R for δ = 0.017, r = 0.2 on the unit
//! sphere. The combination (M1 + M2) − (r²/2)V is free of δ to first order, and with eqs. 11–12
//! and V = 2πr³/3 − πHr⁴/4 (eq. 28) it equals −πr⁵/15 − πHr⁶/24, so
//!
//!   H_c = −24/(πr⁶)·(M1 + M2 − r²V/2 + πr⁵/15),  k1, k2 = H_c ± 12(M2 − M1)/(πr⁶)
//!
//! (M2 − M1 = π(κ1 − κ2)r⁶/24 does not move with δ), and δ = (2πr³/3 − πH_c r⁴/4 − V)/(πr²).
//! The flat cap's exact volume and trace, V_cap(δ) = π(2r³ − 3r²δ + δ³)/3 and a remainder
//! π(r²δ³/6 − δ⁵/10) of the combination, are solved for δ and H_c together (a few fixed-point
//! steps), since that δ³/r⁴ term alone is 64% of 1/R at δ = r/5 on the unit sphere. What
//! remains, measured on exact offset lenses: 6(δ/r)² + 2.8κδ relative (the curvature–offset
//! cross terms), against 3δ/(κr²) for eq. 27. On clean meshes its O(r) bias is
//! larger than eq. 27's (the ellipsoid at r/h = 16: 1.09/0.53% against 0.65/0.31%), so `ball`
//! stays the default. The sphere neighbourhood has no such combination: its area and trace move
//! with δ in the same ratio (r²) as with H.
//!
//! **Surface patch** N_p = B(r, p) ∩ Φ (Thm 6, eq. 26) and **intersection curve**
//! c_s = S(r, p) ∩ Φ (Thm 5, eqs. 23–25). Their moments come from the mesh itself (exact triangle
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
//! eigenvector most aligned with an outward reference, the ball neighbourhood's (the barycenter
//! of B(r, p) ∩ D lies inside D whatever the curvature's sign), since the barycenter of a patch or
//! curve lies outside D where κ1 + κ2 < 0. The record's fifth field (`Hbary`) is S/2.

pub mod eigen;

/// Which neighbourhood's PCA gives the curvature (output prefix `ball_` or `sphere_`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum, serde::Serialize, serde::Deserialize)]
pub enum Estimator {
    /// N_b = B(r, p) ∩ D: eq. 27, H_ball eq. 28.
    Ball,
    /// N_s = S(r, p) ∩ D: Thm 4 inverted, H_sphere; moments by eq. 22 from the ball's.
    Sphere,
    /// The same estimator with the paper's hierarchical sphere triangulation (Section 4.2).
    SphereTri,
    /// N_b with the vertex's offset from the surface eliminated (not in the paper): for noisy
    /// scans, where vertices lie off the surface that the scale r sees.
    BallRobust,
    /// N_p = B(r, p) ∩ Φ: Thm 6 with exact triangle clipping.
    Patch,
    /// c_s = S(r, p) ∩ Φ: Thm 5 on the exact arcs where the mesh meets the sphere.
    Curve,
}

impl Estimator {
    pub fn name(self) -> &'static str {
        match self {
            Estimator::Ball => "ball",
            Estimator::Sphere => "sphere",
            Estimator::SphereTri => "spheretri",
            Estimator::BallRobust => "ballrobust",
            Estimator::Patch => "patch",
            Estimator::Curve => "curve",
        }
    }

    /// Name of the record's fifth field: the mean curvature from the measure (volume, area) or,
    /// for the patch and the curve, from the barycenter; for `ballrobust` the vertex's offset.
    pub fn h_field(self) -> &'static str {
        match self {
            Estimator::Ball => "Hball",
            Estimator::Sphere | Estimator::SphereTri => "Hsphere",
            Estimator::Patch | Estimator::Curve => "Hbary",
            Estimator::BallRobust => "offset",
        }
    }

    /// Whether the estimator integrates the mesh surface (patch, curve) rather than the solid.
    pub fn on_surface(self) -> bool {
        matches!(self, Estimator::Patch | Estimator::Curve)
    }
}

use crate::integrate::Moments;
use glam::DVec3;
use std::f64::consts::PI;

/// Ball-neighbourhood curvature at one point, world units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BallCurvature {
    /// Principal curvatures, k1 ≥ k2 (eq. 27).
    pub k1: f64,
    pub k2: f64,
    /// Mean curvature from the volume (eq. 28).
    pub h_ball: f64,
    /// Outward unit normal.
    pub normal: DVec3,
    /// Unit direction of k1 (eigenvector of M1); d2 = normal × d1.
    pub d1: DVec3,
}

impl BallCurvature {
    /// Mean curvature (k1 + k2)/2.
    pub fn mean(&self) -> f64 {
        0.5 * (self.k1 + self.k2)
    }
    /// Gaussian curvature k1·k2.
    pub fn gauss(&self) -> f64 {
        self.k1 * self.k2
    }
    /// Direction of k2, completing (d1, d2, n) to a right-handed frame.
    pub fn d2(&self) -> DVec3 {
        self.normal.cross(self.d1)
    }
}

/// PCA of a neighbourhood (eq. 3, Thm 3).
struct Pca {
    /// Outward unit normal.
    normal: DVec3,
    /// Tangential eigenvalues M1 ≤ M2 and the eigenvalue along the normal.
    m1: f64,
    m2: f64,
    m3: f64,
    /// Unit eigenvectors of M1 and M2.
    t1: DVec3,
    t2: DVec3,
    /// Barycenter offset from p.
    s: DVec3,
}

impl Pca {
    /// PCA of moments `m` about p with measure `mass` (volume, area or length). The normal is the
    /// eigenvector most aligned with `outward` (Thm 3: with s − p for the ball and sphere,
    /// `outward` = p − s), pointed along it. `None` when `outward` is zero or not finite.
    fn new(m: &Moments, mass: f64, outward: impl FnOnce(DVec3) -> DVec3) -> Option<Pca> {
        let s = m.first() / mass;
        let out = outward(s);
        if !s.is_finite() || !out.is_finite() || out.length_squared() <= 0.0 {
            return None;
        }
        // eq. (3): covariance about the barycenter.
        let j = m.second() - glam::DMat3::from_cols(s * s.x, s * s.y, s * s.z) * mass;
        let (vals, vecs) = eigen::sym_eigen(j);
        let kn = (0..3).max_by(|&a, &b| vecs[a].dot(out).abs().total_cmp(&vecs[b].dot(out).abs())).unwrap();
        let normal = if vecs[kn].dot(out) < 0.0 { -vecs[kn] } else { vecs[kn] };
        let (a, b) = match kn {
            0 => (1, 2),
            1 => (0, 2),
            _ => (0, 1),
        };
        // Eigenvalues are ascending, so M1 ≤ M2.
        Some(Pca { normal, m1: vals[a], m2: vals[b], m3: vals[kn], t1: vecs[a], t2: vecs[b], s })
    }

    /// `d` with its sign fixed so that (d, n × d, n) is right-handed with `other` as n × d: a
    /// line field has no sign, this makes the output's deterministic.
    fn oriented(&self, d: DVec3, other: DVec3) -> DVec3 {
        if self.normal.cross(d).dot(other) < 0.0 { -d } else { d }
    }
}

fn curvature(k1: f64, k2: f64, h_star: f64, p: &Pca, d1: DVec3, other: DVec3, h_world: f64) -> BallCurvature {
    BallCurvature { k1: k1 / h_world, k2: k2 / h_world, h_ball: h_star / h_world, normal: p.normal, d1: p.oriented(d1, other) }
}

/// PCA of a ball neighbourhood of radius `r`; `None` when it is (nearly) empty or full.
fn ball_pca(m: &Moments, r: f64) -> Option<Pca> {
    let full = 4.0 / 3.0 * PI * r * r * r;
    if !(m.v > 1e-9 * full && m.v < full * (1.0 - 1e-9)) {
        return None;
    }
    Pca::new(m, m.v, |s| -s)
}

/// Estimates curvature from moments `m` (grid units, about p) of a ball of radius `radius_vox`
/// (grid units) on a grid of step `h_world`. `None` for a degenerate ball: empty, full, or with
/// the barycenter at p.
pub fn ball_curvature(m: &Moments, radius_vox: f64, h_world: f64) -> Option<BallCurvature> {
    let r = radius_vox;
    let p = ball_pca(m, r)?;
    let c = 6.0 / (PI * r.powi(6));
    let k1 = c * (p.m2 - 3.0 * p.m1) + 8.0 / (5.0 * r); // eq. (27)
    let k2 = c * (p.m1 - 3.0 * p.m2) + 8.0 / (5.0 * r); // eq. (27)
    let h_ball = 4.0 / (PI * r.powi(4)) * (2.0 * PI / 3.0 * r.powi(3) - m.v); // eq. (28)
    Some(curvature(k1, k2, h_ball, &p, p.t1, p.t2, h_world))
}

/// The ball estimator with the evaluation point's offset from the surface eliminated (module
/// doc, "offset"): k1, k2 = H_c ± 12(M2 − M1)/(πr⁶). The record's fifth field holds the offset δ
/// (world units, positive outside). `None` as for [`ball_curvature`].
pub fn ball_robust_curvature(m: &Moments, radius_vox: f64, h_world: f64) -> Option<BallCurvature> {
    let r = radius_vox;
    let p = ball_pca(m, r)?;
    let r6 = r.powi(6);
    // δ-free combination, with its exact flat-cap remainder G(δ) = π(r²δ³/6 − δ⁵/10).
    let comb = p.m1 + p.m2 - 0.5 * r * r * m.v + PI * r.powi(5) / 15.0;
    let (mut h, mut offset) = (-24.0 / (PI * r6) * comb, 0.0);
    for _ in 0..4 {
        // δ from V = V_cap(δ) − πHr⁴/4, V_cap(δ) = π(2r³ − 3r²δ + δ³)/3 (Newton), then H.
        let want = m.v + PI / 4.0 * h * r.powi(4);
        for _ in 0..3 {
            let f = PI * (2.0 * r.powi(3) - 3.0 * r * r * offset + offset.powi(3)) / 3.0 - want;
            offset -= f / (PI * (offset * offset - r * r));
        }
        offset = offset.clamp(-0.9 * r, 0.9 * r);
        let g = PI * (r * r * offset.powi(3) / 6.0 - offset.powi(5) / 10.0);
        h = -24.0 / (PI * r6) * (comb - g);
    }
    let half = 12.0 * (p.m2 - p.m1) / (PI * r6);
    Some(curvature(h + half, h - half, offset * h_world * h_world, &p, p.t1, p.t2, h_world))
}

/// Estimates curvature from the sphere-neighbourhood moments `ms` (grid units, about p: `ms.v`
/// is the area A_s) of the sphere of radius `radius_vox`, by the inversion of Thm 4 in the
/// module doc. The result's `h_ball` field holds H_sphere. `None` when the sphere is (nearly)
/// all inside or all outside, or the barycenter is at p.
pub fn sphere_curvature(ms: &Moments, radius_vox: f64, h_world: f64) -> Option<BallCurvature> {
    let r = radius_vox;
    let full = 4.0 * PI * r * r;
    if !(ms.v > 1e-6 * full && ms.v < full * (1.0 - 1e-6)) {
        return None;
    }
    let p = Pca::new(ms, ms.v, |s| -s)?;
    let c = 1.0 / (PI * r.powi(5));
    let k1 = c * (p.m2 - 3.0 * p.m1) + 4.0 / (3.0 * r); // eqs. (19)–(20) inverted
    let k2 = c * (p.m1 - 3.0 * p.m2) + 4.0 / (3.0 * r);
    let h_sphere = (2.0 * PI * r * r - ms.v) / (PI * r.powi(3));
    Some(curvature(k1, k2, h_sphere, &p, p.t1, p.t2, h_world))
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
    Some(curvature(0.5 * (sum + diff), 0.5 * (sum - diff), 0.5 * sum, &p, d1, other, h_world))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Exact lens moments of B(r, p) ∩ {unit ball}, p on the unit sphere at +z, by a fine
    /// Simpson rule along z (cross-sections are discs).
    fn lens(r: f64) -> Moments {
        lens_at(r, 1.0)
    }

    /// The same with p at (0, 0, zp).
    fn lens_at(r: f64, zp: f64) -> Moments {
        let rho2 = |z: f64| (1.0 - z * z).min(r * r - (z - zp) * (z - zp)).max(0.0);
        // Where the two spheres' cross-sections are equal: 1 − z² = r² − (z − zp)².
        let zc = (1.0 - r * r + zp * zp) / (2.0 * zp);
        let simpson = |f: &dyn Fn(f64) -> f64, a: f64, b: f64| {
            let n = 20000;
            let h = (b - a) / n as f64;
            (0..=n).map(|i| f(a + i as f64 * h) * if i == 0 || i == n { 1.0 } else if i % 2 == 1 { 4.0 } else { 2.0 }).sum::<f64>() * h / 3.0
        };
        let tot = |f: &dyn Fn(f64) -> f64| simpson(f, zp - r, zc) + simpson(f, zc, 1.0);
        let v = tot(&|z| PI * rho2(z));
        let mz = tot(&|z| PI * rho2(z) * (z - zp));
        let mzz = tot(&|z| PI * rho2(z) * (z - zp) * (z - zp));
        let mxx = tot(&|z| PI * rho2(z) * rho2(z) / 4.0);
        Moments { v, m1: [0.0, 0.0, mz], m2: [mxx, mxx, mzz, 0.0, 0.0, 0.0] }
    }

    #[test]
    fn exact_lens_gives_unit_curvature_up_to_the_formula_bias() {
        for r in [0.2, 0.1, 0.05] {
            let c = ball_curvature(&lens(r), r, 1.0).unwrap();
            // Bias of eq. 27 on a sphere is O(r²): measured −0.25%, −0.0625%, −0.016%.
            assert!((c.k1 - 1.0).abs() < 0.07 * r * r && (c.k2 - 1.0).abs() < 0.07 * r * r, "{r}: {c:?}");
            assert!((c.h_ball - 1.0).abs() < 1e-6, "{r}: {}", c.h_ball);
            assert!((c.normal - DVec3::Z).length() < 1e-9);
        }
    }

    /// The exact lens with p at distance δ outside the unit sphere: eq. 27 moves by +3δ/r², the
    /// offset-robust estimator by O(δ²/r²), and recovers δ.
    #[test]
    fn offset_robust_ball_on_exact_offset_lens() {
        for (r, d) in [(0.4, 0.02), (0.2, 0.01), (0.2, -0.01), (0.1, 0.01), (0.05, 0.005)] {
            let m = lens_at(r, 1.0 + d);
            let plain = ball_curvature(&m, r, 1.0).unwrap();
            let c = ball_robust_curvature(&m, r, 1.0).unwrap();
            assert!((plain.k1 - 1.0 - 3.0 * d / (r * r)).abs() < 0.2 * (3.0 * d / (r * r)).abs(), "{r} {d}: eq. 27 gives {}", plain.k1);
            // Measured: 6(δ/r)² + 2.8κδ + r²/4 (the module doc's remainders) within 10%.
            let bound = 1.1 * (6.0 * (d / r).powi(2) + 2.8 * d.abs() + r * r / 4.0);
            assert!((c.k1 - 1.0).abs() < bound && (c.k2 - 1.0).abs() < bound, "{r} {d}: {c:?} beyond {bound}");
            assert!((c.h_ball - d).abs() < 0.1 * d.abs() + r.powi(4) / 8.0, "{r} {d}: offset {}", c.h_ball);
        }
        // On the surface it agrees with eq. 27 to the formulas' O(r) bias.
        let c = ball_robust_curvature(&lens(0.1), 0.1, 1.0).unwrap();
        assert!((c.k1 - 1.0).abs() < 0.01 && c.h_ball.abs() < 1e-3, "{c:?}");
    }

    /// Sphere moments by eq. 22 from the exact lens: central differences in r.
    #[test]
    fn sphere_estimator_on_exact_lens() {
        for r in [0.2, 0.1, 0.05] {
            let d = 1e-4 * r;
            let ms = lens(r + d).add_scaled(&lens(r - d), -1.0);
            let ms = Moments::default().add_scaled(&ms, 1.0 / (2.0 * d));
            // Area of the cap of S(r) inside the unit ball: 2πr² − πr³.
            assert!((ms.v - (2.0 * PI * r * r - PI * r.powi(3))).abs() < 1e-6 * r * r, "{r}: area {}", ms.v);
            let c = sphere_curvature(&ms, r, 1.0).unwrap();
            // The remainder of eqs. 19–20 on a sphere, measured: −0.333%, −0.083%, −0.021% (−r²/12).
            assert!((c.k1 - 1.0).abs() < 0.1 * r * r && (c.k2 - 1.0).abs() < 0.1 * r * r, "{r}: {c:?}");
            assert!((c.h_ball - 1.0).abs() < 1e-5, "{r}: H_sphere {}", c.h_ball);
            assert!((c.normal - DVec3::Z).length() < 1e-9);
        }
    }

    /// Patch and curve moments about p = 0 on the exact paraboloid z = ½(k1x² + k2y²) with the
    /// sphere |x| = r, by quadrature in polar coordinates: the curve's ρ(φ) by Newton, Simpson in
    /// ρ, the periodic trapezoid rule in φ (spectrally accurate).
    fn paraboloid(k1: f64, k2: f64, r: f64) -> (Moments, Moments) {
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
                let wj = if j == 0 || j == nrho { 1.0 } else if j % 2 == 1 { 4.0 } else { 2.0 };
                let (x, y) = (t * cs, t * sn);
                let g2 = (k1 * x).powi(2) + (k2 * y).powi(2);
                add(&mut patch, DVec3::new(x, y, z(x, y)), (1.0 + g2).sqrt() * t * wj * rho / nrho as f64 / 3.0 * dphi);
            }
        }
        (patch, curve)
    }

    /// Covariance eigenvalues about the barycenter along x, y, z (the principal frame).
    fn axis_eigen(m: &Moments) -> [f64; 3] {
        let s = m.first() / m.v;
        [0, 1, 2].map(|k| m.m2[k] - m.v * s[k] * s[k])
    }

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
                assert!(rel((px - PI * r.powi(4) / 4.0) / r.powi(6), c6 * (k2 * k2 - 3.0 * k1 * k1 - 6.0 * k1 * k2)) < tol, "M_p1 {k1} {k2} {r}");
                assert!(rel((py - PI * r.powi(4) / 4.0) / r.powi(6), c6 * (k1 * k1 - 3.0 * k2 * k2 - 6.0 * k1 * k2)) < tol, "M_p2 {k1} {k2} {r}");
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
            let cap = Moments { v: PI * r * r, m1: [0.0, 0.0, -PI * r * r * h / 2.0], m2: [mxx, mxx, PI * r * r * h * h / 3.0, 0.0, 0.0, 0.0] };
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

    #[test]
    fn degenerate_balls_are_none() {
        let full = 4.0 / 3.0 * PI;
        assert!(ball_curvature(&Moments::default(), 1.0, 1.0).is_none());
        assert!(ball_curvature(&Moments { v: full, ..Default::default() }, 1.0, 1.0).is_none());
        assert!(ball_curvature(&Moments { v: 1.0, ..Default::default() }, 1.0, 1.0).is_none());
    }
}
