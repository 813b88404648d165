//! The offset-robust ball (`ball-robust`, beyond the paper).
//!
//! Eq. 27 assumes p on the surface. A vertex at distance δ outside it (scanner noise) shifts the moments at first order,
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

use super::pca::Pca;
use super::{BallCurvature, Estimate, FifthField, Inputs};
use crate::integrate::Moments;
use std::f64::consts::PI;

/// The `ball-robust` estimator: eq. 27 with the evaluation point's offset eliminated.
pub struct BallRobust;

impl Estimate for BallRobust {
    fn prefix(&self) -> &'static str {
        "ballrobust"
    }
    /// The vertex's offset δ outside the surface seen at scale r, world units.
    fn fifth_field(&self) -> FifthField {
        FifthField { name: "offset", length_power: 1 }
    }
    fn estimate(&self, inputs: &Inputs, h_world: f64) -> Option<BallCurvature> {
        ball_robust_curvature(inputs.ball, inputs.ball_radius_vox, h_world)
    }
}

/// The ball estimator with the evaluation point's offset from the surface eliminated (module
/// doc, "offset"): k1, k2 = H_c ± 12(M2 − M1)/(πr⁶). The record's fifth field holds the offset δ
/// (world units, positive outside). `None` as for [`ball_curvature`](super::ball::ball_curvature).
pub fn ball_robust_curvature(m: &Moments, radius_vox: f64, h_world: f64) -> Option<BallCurvature> {
    let r = radius_vox;
    let p = Pca::of_ball(m, r)?;
    let (h, offset) = offset_fit(m, &p, r);
    let half = p.half_anisotropy(r);
    Some(p.curvature(h + half, h - half, offset * h_world * h_world, p.t1, p.t2, h_world))
}

/// The mean curvature H_c and the offset δ (grid units) of the ball moments `m` with PCA `p`
/// (module doc).
pub(crate) fn offset_fit(m: &Moments, p: &Pca, r: f64) -> (f64, f64) {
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
    (h, offset)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::estimate::ball::ball_curvature;
    use crate::estimate::exact::{lens, lens_at};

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
}
