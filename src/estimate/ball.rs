//! The ball neighbourhood N_b = B(r, p) ∩ D: principal curvatures by eq. 27, the mean curvature
//! by eq. 28.
//!
//! From the PCA of N_b ([`Pca`]), the two tangential eigenvalues M1 ≤ M2 give (eq. 27, from
//! eqs. 11–12)
//!
//!   k1 = 6/(πr⁶)(M2 − 3M1) + 8/(5r) ≥ k2 = 6/(πr⁶)(M1 − 3M2) + 8/(5r),
//!
//! with d1 the eigenvector of M1 (the direction of k1) and d2 of M2. Check: with eqs. 11–12,
//! M2 − 3M1 = −4πr⁵/15 + πκ1 r⁶/6, so the first line returns κ1 up to O(r). On the unit sphere
//! at r = 0.1 the formula's own bias with exact integrals is −0.06% (exact lens integrals, see
//! the tests). H_ball = 4/(πr⁴)(2πr³/3 − V) (eq. 28), exact on a sphere.

use super::pca::Pca;
use super::{BallCurvature, Estimate, FifthField, Inputs};
use crate::integrate::Moments;
use std::f64::consts::PI;

/// The `ball` estimator (eqs. 27, 28).
pub struct Ball;

impl Estimate for Ball {
    fn prefix(&self) -> &'static str {
        "ball"
    }
    fn fifth_field(&self) -> FifthField {
        FifthField { name: "Hball", length_power: -1 }
    }
    fn estimate(&self, inputs: &Inputs, h_world: f64) -> Option<BallCurvature> {
        ball_curvature(inputs.ball, inputs.ball_radius_vox, h_world)
    }
}

/// Curvature from moments `m` (grid units, about p) of a ball of radius `radius_vox` (grid
/// units) on a grid of step `h_world`. `None` for a degenerate ball: empty, full, or with the
/// barycenter at p.
pub fn ball_curvature(m: &Moments, radius_vox: f64, h_world: f64) -> Option<BallCurvature> {
    let r = radius_vox;
    let p = Pca::of_ball(m, r)?;
    let c = 6.0 / (PI * r.powi(6));
    let k1 = c * (p.m2 - 3.0 * p.m1) + 8.0 / (5.0 * r); // eq. (27)
    let k2 = c * (p.m1 - 3.0 * p.m2) + 8.0 / (5.0 * r); // eq. (27)
    let h_ball = 4.0 / (PI * r.powi(4)) * (2.0 * PI / 3.0 * r.powi(3) - m.v); // eq. (28)
    Some(p.curvature(k1, k2, h_ball, p.t1, p.t2, h_world))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::estimate::exact::lens;
    use glam::DVec3;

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

    #[test]
    fn degenerate_balls_are_none() {
        let full = 4.0 / 3.0 * PI;
        assert!(ball_curvature(&Moments::default(), 1.0, 1.0).is_none());
        assert!(ball_curvature(&Moments { v: full, ..Default::default() }, 1.0, 1.0).is_none());
        assert!(ball_curvature(&Moments { v: 1.0, ..Default::default() }, 1.0, 1.0).is_none());
    }
}
