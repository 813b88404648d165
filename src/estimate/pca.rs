//! Principal component analysis of a neighbourhood (eq. 3, Thm 3), shared by every estimator.
//!
//! From the moments of a region about p with measure m (volume, area or length): barycenter
//! offset s = ∫x / m and covariance J = ∫x xᵀ − m s sᵀ about the barycenter (eq. 3). The
//! eigenvector of J most aligned with an outward reference is the normal (Thm 3: for the ball and
//! the sphere, the direction opposite s, since the barycenter lies inside D); the other two
//! eigenvalues M1 ≤ M2 are the tangential ones the inversions read.

use super::{BallCurvature, eigen};
use crate::integrate::Moments;
use glam::DVec3;
use std::f64::consts::PI;

/// The PCA of one neighbourhood (grid units).
pub struct Pca {
    /// Outward unit normal.
    pub normal: DVec3,
    /// The smaller tangential eigenvalue.
    pub m1: f64,
    /// The larger tangential eigenvalue.
    pub m2: f64,
    /// The eigenvalue along the normal.
    pub m3: f64,
    /// Unit eigenvector of M1.
    pub t1: DVec3,
    /// Unit eigenvector of M2.
    pub t2: DVec3,
    /// Barycenter offset from p.
    pub s: DVec3,
}

impl Pca {
    /// PCA of moments `m` about p with measure `mass` (volume, area or length). The normal is the
    /// eigenvector most aligned with `outward(s)` (Thm 3: for the ball and sphere, `outward` =
    /// p − s), pointed along it. `None` when that reference is zero or not finite.
    pub fn new(m: &Moments, mass: f64, outward: impl FnOnce(DVec3) -> DVec3) -> Option<Pca> {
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

    /// PCA of a ball neighbourhood of radius `r` (grid units); `None` when it is (nearly) empty
    /// or full.
    pub fn of_ball(m: &Moments, r: f64) -> Option<Pca> {
        let full = 4.0 / 3.0 * PI * r * r * r;
        if !(m.v > 1e-9 * full && m.v < full * (1.0 - 1e-9)) {
            return None;
        }
        Pca::new(m, m.v, |s| -s)
    }

    /// Half the curvature difference of a ball neighbourhood of radius `r` (grid units) to
    /// leading order, (κ1 − κ2)/2 = 12(M2 − M1)/(πr⁶) (eqs. 11–12).
    pub fn half_anisotropy(&self, r: f64) -> f64 {
        12.0 * (self.m2 - self.m1) / (PI * r.powi(6))
    }

    /// `d` with its sign fixed so that (d, n × d, n) is right-handed with `other` as n × d: a
    /// line field has no sign, this makes the output's deterministic.
    fn oriented(&self, d: DVec3, other: DVec3) -> DVec3 {
        if self.normal.cross(d).dot(other) < 0.0 { -d } else { d }
    }

    /// The result in world units: curvatures `k1` ≥ `k2` and the fifth field `h_star` (grid
    /// units, divided by `h_world`), the normal, and `d1` oriented against `other` (the
    /// direction of k2).
    pub fn curvature(&self, k1: f64, k2: f64, h_star: f64, d1: DVec3, other: DVec3, h_world: f64) -> BallCurvature {
        BallCurvature { k1: k1 / h_world, k2: k2 / h_world, h_ball: h_star / h_world, normal: self.normal, d1: self.oriented(d1, other) }
    }
}
