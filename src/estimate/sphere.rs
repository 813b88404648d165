//! The sphere neighbourhood N_s = S(r, p) ∩ D (Thm 4, eqs. 18–22), two ways.
//!
//! Its area A_s, first moment and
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
//!
//! - [`Sphere`]: the moments of N_s are the r-derivatives of the ball's (eq. 22), taken as a
//!   central difference of the bias-corrected ball moments at r ± [`SPHERE_DR`] grid steps.
//! - [`SphereTri`]: the paper's hierarchical sphere triangulation (Section 4.2,
//!   `integrate::sphere_tri`).

use super::pca::Pca;
use super::{BallCurvature, Estimate, FifthField, Inputs, Request};
use crate::integrate::Moments;
use std::f64::consts::PI;

/// Half-width, in grid steps, of the central difference in r that gives the sphere
/// neighbourhood's moments from the ball's (eq. 22). Its O(δ²) error is below the grid's.
pub const SPHERE_DR: f64 = 0.5;

const H_SPHERE: FifthField = FifthField { name: "Hsphere", length_power: -1 };

/// The `sphere` estimator: Thm 4 on moments by eq. 22.
pub struct Sphere;

impl Estimate for Sphere {
    fn prefix(&self) -> &'static str {
        "sphere"
    }
    fn fifth_field(&self) -> FifthField {
        H_SPHERE
    }
    fn requests(&self) -> &'static [Request] {
        &[Request::BallAt { dr_vox: SPHERE_DR }, Request::BallAt { dr_vox: -SPHERE_DR }]
    }
    fn extra_cost(&self) -> f64 {
        1.7
    }
    fn estimate(&self, inputs: &Inputs, h_world: f64) -> Option<BallCurvature> {
        let [hi, lo] = inputs.extra else { return None };
        // eq. (22): the sphere's moments are the r-derivative of the ball's.
        let ms = Moments::default().add_scaled(&hi.add_scaled(lo, -1.0), 0.5 / SPHERE_DR);
        sphere_curvature(&ms, inputs.ball_radius_vox, h_world)
    }
}

/// The `sphere-tri` estimator: Thm 4 on the sphere triangulation's moments.
pub struct SphereTri;

impl Estimate for SphereTri {
    fn prefix(&self) -> &'static str {
        "spheretri"
    }
    fn fifth_field(&self) -> FifthField {
        H_SPHERE
    }
    fn requests(&self) -> &'static [Request] {
        &[Request::SphereTriangulation]
    }
    fn extra_cost(&self) -> f64 {
        15.0
    }
    fn estimate(&self, inputs: &Inputs, h_world: f64) -> Option<BallCurvature> {
        sphere_curvature(inputs.extra.first()?, inputs.ball_radius_vox, h_world)
    }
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
    Some(p.curvature(k1, k2, h_sphere, p.t1, p.t2, h_world))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::estimate::exact::lens;
    use glam::DVec3;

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
}
