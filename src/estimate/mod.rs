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
}

impl Estimator {
    pub fn name(self) -> &'static str {
        match self {
            Estimator::Ball => "ball",
            Estimator::Sphere => "sphere",
            Estimator::SphereTri => "spheretri",
        }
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

/// PCA of a neighbourhood with measure `mass` (volume or area) and moments `m` about p (eq. 3,
/// Thm 3): the outward normal (the eigenvector most aligned with the barycenter offset, pointed
/// away from it), the tangential eigenvalues M1 ≤ M2 and the eigenvector d1 of M1, oriented so
/// that (d1, n × d1, n) is right-handed. `None` when the barycenter is at p.
fn pca(m: &Moments, mass: f64) -> Option<(DVec3, f64, f64, DVec3)> {
    let s = m.first() / mass;
    if !s.is_finite() || s.length_squared() <= 0.0 {
        return None;
    }
    // eq. (3): covariance about the barycenter.
    let j = m.second() - glam::DMat3::from_cols(s * s.x, s * s.y, s * s.z) * mass;
    let (vals, vecs) = eigen::sym_eigen(j);
    // Thm 3: the normal is the eigenvector most aligned with s − p.
    let kn = (0..3).max_by(|&a, &b| vecs[a].dot(s).abs().total_cmp(&vecs[b].dot(s).abs())).unwrap();
    let mut normal = vecs[kn];
    if normal.dot(s) > 0.0 {
        normal = -normal;
    }
    let tang: Vec<usize> = (0..3).filter(|&k| k != kn).collect();
    let (m1, m2) = (vals[tang[0]], vals[tang[1]]); // ascending, so M1 ≤ M2
    let mut d1 = vecs[tang[0]];
    // A right-handed (d1, d2, n) frame; d1's sign is arbitrary (a line field), fix it for output.
    if normal.cross(d1).dot(vecs[tang[1]]) < 0.0 {
        d1 = -d1;
    }
    Some((normal, m1, m2, d1))
}

/// Estimates curvature from moments `m` (grid units, about p) of a ball of radius `radius_vox`
/// (grid units) on a grid of step `h_world`. `None` for a degenerate ball: empty, full, or with
/// the barycenter at p.
pub fn ball_curvature(m: &Moments, radius_vox: f64, h_world: f64) -> Option<BallCurvature> {
    let r = radius_vox;
    let full = 4.0 / 3.0 * PI * r * r * r;
    if !(m.v > 1e-9 * full && m.v < full * (1.0 - 1e-9)) {
        return None;
    }
    let (normal, m1, m2, d1) = pca(m, m.v)?;
    let c = 6.0 / (PI * r.powi(6));
    let k1 = c * (m2 - 3.0 * m1) + 8.0 / (5.0 * r); // eq. (27)
    let k2 = c * (m1 - 3.0 * m2) + 8.0 / (5.0 * r); // eq. (27)
    let h_ball = 4.0 / (PI * r.powi(4)) * (2.0 * PI / 3.0 * r.powi(3) - m.v); // eq. (28)
    Some(BallCurvature { k1: k1 / h_world, k2: k2 / h_world, h_ball: h_ball / h_world, normal, d1 })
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
    let (normal, m1, m2, d1) = pca(ms, ms.v)?;
    let c = 1.0 / (PI * r.powi(5));
    let k1 = c * (m2 - 3.0 * m1) + 4.0 / (3.0 * r); // eqs. (19)–(20) inverted
    let k2 = c * (m1 - 3.0 * m2) + 4.0 / (3.0 * r);
    let h_sphere = (2.0 * PI * r * r - ms.v) / (PI * r.powi(3));
    Some(BallCurvature { k1: k1 / h_world, k2: k2 / h_world, h_ball: h_sphere / h_world, normal, d1 })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Exact lens moments of B(r, p) ∩ {unit ball}, p on the unit sphere at +z, by a fine
    /// Simpson rule along z (cross-sections are discs).
    fn lens(r: f64) -> Moments {
        let rho2 = |z: f64| (1.0 - z * z).min(r * r - (z - 1.0) * (z - 1.0)).max(0.0);
        let zc = (2.0 - r * r) / 2.0;
        let simpson = |f: &dyn Fn(f64) -> f64, a: f64, b: f64| {
            let n = 20000;
            let h = (b - a) / n as f64;
            (0..=n).map(|i| f(a + i as f64 * h) * if i == 0 || i == n { 1.0 } else if i % 2 == 1 { 4.0 } else { 2.0 }).sum::<f64>() * h / 3.0
        };
        let tot = |f: &dyn Fn(f64) -> f64| simpson(f, 1.0 - r, zc) + simpson(f, zc, 1.0);
        let v = tot(&|z| PI * rho2(z));
        let mz = tot(&|z| PI * rho2(z) * (z - 1.0));
        let mzz = tot(&|z| PI * rho2(z) * (z - 1.0) * (z - 1.0));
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

    #[test]
    fn degenerate_balls_are_none() {
        let full = 4.0 / 3.0 * PI;
        assert!(ball_curvature(&Moments::default(), 1.0, 1.0).is_none());
        assert!(ball_curvature(&Moments { v: full, ..Default::default() }, 1.0, 1.0).is_none());
        assert!(ball_curvature(&Moments { v: 1.0, ..Default::default() }, 1.0, 1.0).is_none());
    }
}
