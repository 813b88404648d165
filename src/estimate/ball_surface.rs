//! The ball on the surface seen at scale r (`ball-surface`, beyond the paper).
//!
//! Two things bias eq. 27 on scans: the vertex lies off the surface the ball sees (noise, and
//! on a coarse mesh the vertices sit outside the inscribed facets), and the truncated series of
//! eqs. 27–28 leaves an O(r) bias. This estimator removes both:
//! - **The inversion.** The volume V and the tangential eigenvalues M1, M2 are inverted
//!   exactly for the surface whose principal sections are circles of curvatures k1, k2 (the
//!   sphere, the cylinder and the plane among them) and the centre's offset δ from it
//!   ([`sections`]), from the sphere fit of V and M1 + M2 ([`lens`]) and the leading-order
//!   anisotropy M2 − M1 = π(κ1 − κ2)r⁶/24 (eqs. 11–12); where the curvatures leave the table
//!   (max |k|·r near 1) that fit stands, and where Newton's method fails for it, the series
//!   solution of `ball-robust`.
//! - **The evaluation point.** The ball's centre is moved onto the surface it sees, by
//!   [`STEPS`] steps p ← p − δ·n from the vertex (each a ball evaluation, [`Request::OnSurface`]),
//!   so that the normal and the directions are read on the surface (each step takes δ from the
//!   sphere fit). The solid is not changed, so nothing shrinks. The fifth field is the vertex's
//!   offset outside that surface: the vertex moved by −offset·n lies on it (a denoised
//!   position).

use super::pca::Pca;
use super::{BallCurvature, Estimate, FifthField, Inputs, Request, ball_robust, lens, sections};
use crate::integrate::Moments;
use glam::DVec3;

/// Steps of the projection onto the surface seen at scale r.
pub const STEPS: usize = 2;
/// Largest offset left at the moved centre, in units of r, for its fit to be a surface's.
pub const LEFT_OFFSET: f64 = 0.25;

/// Whether the sphere fitted at the moved centre describes the surface the ball sees: the
/// steps converged, leaving less than [`LEFT_OFFSET`]·r. A feature thinner than r seen from its
/// tip (a spike, a blade's edge) leaves the centre far off whatever the steps, and a sphere
/// fitted there reads the convex tip as a far concave cap: eq. 27 at the vertex stands.
fn describes_surface(left: f64, r: f64) -> bool {
    left.abs() <= LEFT_OFFSET * r
}

/// Largest move of the ball centre from the vertex, in units of r (the tile halo covers it).
pub const MAX_MOVE: f64 = 0.5;

/// The `ball-surface` estimator.
pub struct BallSurface;

impl Estimate for BallSurface {
    fn prefix(&self) -> &'static str {
        "ballsurface"
    }
    /// The vertex's offset δ outside the surface seen at scale r, world units.
    fn fifth_field(&self) -> FifthField {
        FifthField { name: "offset", length_power: 1 }
    }
    fn requests(&self) -> &'static [Request] {
        &[Request::OnSurface]
    }
    fn extra_cost(&self) -> f64 {
        STEPS as f64
    }
    fn estimate(&self, inputs: &Inputs, h_world: f64) -> Option<BallCurvature> {
        let r = inputs.radius_vox;
        // Where the moved ball is full or empty (it left the surface: pieces overlap there), the
        // vertex's own.
        let (m, moved, p) = match Pca::of_ball(inputs.extra[0], r) {
            Some(p) => (inputs.extra[0], inputs.moved, p),
            None => (inputs.ball, DVec3::ZERO, Pca::of_ball(inputs.ball, r)?),
        };
        let (kappa, delta) = fit(m, &p, r);
        if !describes_surface(delta, r) {
            // Eq. 27 at the vertex, as `ball`, with no offset.
            let c = super::ball::ball_curvature(inputs.ball, inputs.ball_radius_vox, h_world)?;
            return Some(BallCurvature { h_ball: 0.0, ..c });
        }
        // Both curvatures and the offset for the surface of circular sections, else the
        // sphere's and the leading-order anisotropy (eqs. 11–12).
        let (k1, k2, delta) = sections::invert(r, m.v, &p, (kappa, delta)).unwrap_or_else(|| {
            let half = p.half_anisotropy(r);
            (kappa + half, kappa - half, delta)
        });
        let offset = delta - moved.dot(p.normal);
        Some(p.curvature(k1, k2, offset * h_world * h_world, p.t1, p.t2, h_world))
    }
}

/// The sphere curvature κ and offset δ (grid units) of ball moments `m` with PCA `p`: the exact
/// inversion, else the series.
fn fit(m: &Moments, p: &Pca, r: f64) -> (f64, f64) {
    lens::invert(r, m.v, p.m1 + p.m2).unwrap_or_else(|| ball_robust::offset_fit(m, p, r))
}

/// One projection step from the centre of ball moments `m` (radius `r`, grid units): the move
/// −δ·n onto the surface the ball sees. `None` for a degenerate ball.
pub fn step(m: &Moments, r: f64) -> Option<DVec3> {
    let p = Pca::of_ball(m, r)?;
    Some(-fit(m, &p, r).1 * p.normal)
}
