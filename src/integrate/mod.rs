//! Moment integrators of the ball neighbourhood B(r, p) ∩ D: volume, first and second moments
//! (10 numbers, eq. 3's ingredients), in grid units and centred on p.
//!
//! - [`columns`]: exact-in-z column sums, O((r/h)²) per point, with a curved control variate
//!   that cancels the discrete rule's bias (default); [`quadric`]: the exact moments of its
//!   anisotropic control solid.
//! - [`fft`]: the paper's Section 4.1: 10 convolutions of the voxel occupancy by FFT, read at the
//!   vertices by trilinear interpolation, with exact sub-voxel kernel taps.
//! - [`brute`]: slow fine-voxel sums straight from the triangles, used only by tests.
//!
//! Precision: coordinates are centred on p and sums are `f64` (the columns passes compute
//! per-column terms and short runs of sums in `f32`, see `columns::DiscPattern`). Eq. 27 cancels terms that differ by a factor of about
//! 1/(κr), so moment errors are amplified by that much.

pub mod brute;
pub mod columns;
pub mod fft;
mod lanes;
pub mod quadric;
mod quadric_table;
pub mod sphere_tri;
pub mod surface;

use crate::occupancy::axes::SIGMA;
use glam::{DMat3, DVec3};
use std::f64::consts::PI;

/// Volume, first and second moments of a region, about a centre p (grid units).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Moments {
    /// ∫ 1
    pub v: f64,
    /// ∫ x, ∫ y, ∫ z (relative to p)
    pub m1: [f64; 3],
    /// ∫ x², ∫ y², ∫ z², ∫ xy, ∫ xz, ∫ yz (relative to p)
    pub m2: [f64; 6],
}

impl Moments {
    /// First moment as a vector.
    pub fn first(&self) -> DVec3 {
        DVec3::from(self.m1)
    }

    /// Second-moment matrix ∫ x xᵀ.
    pub fn second(&self) -> DMat3 {
        let [xx, yy, zz, xy, xz, yz] = self.m2;
        DMat3::from_cols(DVec3::new(xx, xy, xz), DVec3::new(xy, yy, yz), DVec3::new(xz, yz, zz))
    }

    /// `self + s·o`, component-wise.
    pub fn add_scaled(&self, o: &Moments, s: f64) -> Moments {
        let mut r = *self;
        r.v += s * o.v;
        for k in 0..3 {
            r.m1[k] += s * o.m1[k];
        }
        for k in 0..6 {
            r.m2[k] += s * o.m2[k];
        }
        r
    }

    /// Component-wise scaling to world units for a grid step `h`: V·h³, m1·h⁴, m2·h⁵.
    pub fn to_world(&self, h: f64) -> Moments {
        let mut r = *self;
        r.v *= h * h * h;
        r.m1.iter_mut().for_each(|x| *x *= h.powi(4));
        r.m2.iter_mut().for_each(|x| *x *= h.powi(5));
        r
    }

    /// Moments computed in the permuted frame of [`SIGMA`]`[axis]` (where the column axis plays
    /// z), expressed back in grid axes: a permutation of the components, no arithmetic.
    pub fn unpermute(&self, axis: usize) -> Moments {
        let s = SIGMA[axis];
        let pair = |a: usize, b: usize| match (a.min(b), a.max(b)) {
            (0, 0) => 0,
            (1, 1) => 1,
            (2, 2) => 2,
            (0, 1) => 3,
            (0, 2) => 4,
            _ => 5,
        };
        let mut out = Moments { v: self.v, ..Default::default() };
        for a in 0..3 {
            out.m1[s[a]] = self.m1[a];
            for b in a..3 {
                out.m2[pair(s[a], s[b])] = self.m2[pair(a, b)];
            }
        }
        out
    }

    /// Largest component-wise difference, each family relative to the ball's own scale
    /// (V to r³, m1 to r⁴, m2 to r⁵), for comparisons in tests.
    pub fn rel_diff(&self, o: &Moments, radius: f64) -> f64 {
        let mut d = ((self.v - o.v) / radius.powi(3)).abs();
        for k in 0..3 {
            d = d.max(((self.m1[k] - o.m1[k]) / radius.powi(4)).abs());
        }
        for k in 0..6 {
            d = d.max(((self.m2[k] - o.m2[k]) / radius.powi(5)).abs());
        }
        d
    }
}

/// Exact moments of the half ball B(r, 0) ∩ {x : n·x ≤ 0} (n unit): V = 2πr³/3,
/// ∫x = −(πr⁴/4) n (barycenter at −3r/8 n), ∫x xᵀ = (2πr⁵/15) I (half the full ball's).
pub fn half_ball_exact(radius: f64, n: DVec3) -> Moments {
    let m1 = n * (-PI * radius.powi(4) / 4.0);
    let s = 2.0 * PI * radius.powi(5) / 15.0;
    Moments { v: 2.0 * PI * radius.powi(3) / 3.0, m1: m1.to_array(), m2: [s, s, s, 0.0, 0.0, 0.0] }
}

/// Which moment integrator to run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default, serde::Serialize, serde::Deserialize)]
pub enum Integrator {
    /// Exact-in-z column sums with the control variate (default).
    #[default]
    Columns,
    /// The paper's FFT convolution of the voxelized occupancy.
    Fft,
}

impl Integrator {
    /// Every integrator.
    pub const ALL: [Integrator; 2] = [Integrator::Columns, Integrator::Fft];

    /// The name users type (`columns`, `fft`).
    pub fn name(self) -> &'static str {
        match self {
            Integrator::Columns => "columns",
            Integrator::Fft => "fft",
        }
    }
}

impl std::fmt::Display for Integrator {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Integrator {
    type Err = String;
    fn from_str(s: &str) -> Result<Integrator, String> {
        Integrator::ALL.into_iter().find(|i| i.name() == s).ok_or_else(|| format!("'{s}' is not an integrator (columns or fft)"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn half_ball_by_columns_quadrature_converges_to_exact() {
        // Integrate the half ball numerically with fine columns and compare.
        let n = DVec3::new(0.3, -0.4, 0.8).normalize();
        let r = 1.0;
        let e = half_ball_exact(r, n);
        let m = columns::control_moments(DVec3::ZERO, r * 400.0, columns::Control::sphere(n, 0.0)).to_world(1.0 / 400.0);
        assert!(m.rel_diff(&e, r) < 1e-4, "{m:?} vs {e:?}");
    }

    #[test]
    fn control_solids_exact_moments_match_fine_quadrature() {
        let n = DVec3::new(-0.5, 0.2, 0.6).normalize();
        for kappa in [0.9, 0.3, 1e-4, 0.0, -1e-4, -0.4, -0.95] {
            let e = columns::control_exact(1.0, n, kappa);
            let m = columns::control_moments(DVec3::ZERO, 500.0, columns::Control::sphere(n, kappa / 500.0)).to_world(1.0 / 500.0);
            assert!(m.rel_diff(&e, 1.0) < 1e-4, "{kappa}: {m:?} vs {e:?}");
        }
        // κ → 0 is continuous with the half ball.
        assert!(columns::control_exact(1.0, n, 1e-9).rel_diff(&half_ball_exact(1.0, n), 1.0) < 1e-8);
        assert!(columns::control_exact(1.0, n, -1e-9).rel_diff(&half_ball_exact(1.0, n), 1.0) < 1e-8);
    }

    /// The anisotropic control's discrete moments (the kernel's roots of the quadric along each
    /// column) converge to its tabulated exact ones, in a frame tilted against the grid.
    #[test]
    fn quadric_controls_exact_moments_match_fine_quadrature() {
        let n = DVec3::new(-0.5, 0.2, 0.6).normalize();
        let d1 = n.cross(DVec3::new(0.3, 1.0, -0.2)).normalize();
        let d2 = n.cross(d1);
        for (k1, k2) in [(0.9, 0.2), (0.6, -0.5), (-0.3, -0.8), (0.05, -0.02), (-0.9, 0.9)] {
            let e = quadric::exact(1.0, n, d1, d2, k1, k2);
            let m = columns::control_moments(DVec3::ZERO, 500.0, columns::Control::quadric(n, d1, d2, k1 / 500.0, k2 / 500.0))
                .to_world(1.0 / 500.0);
            assert!(m.rel_diff(&e, 1.0) < 1e-4, "({k1}, {k2}): {m:?} vs {e:?}");
        }
    }

    #[test]
    fn unpermute_inverts_the_axis_permutations() {
        let m = Moments { v: 1.0, m1: [1.0, 2.0, 3.0], m2: [11.0, 22.0, 33.0, 12.0, 13.0, 23.0] };
        for axis in 0..3 {
            let s = SIGMA[axis];
            // Moments of the same region expressed in the permuted frame.
            let pair = |a: usize, b: usize| [[0, 3, 4], [3, 1, 5], [4, 5, 2]][a][b];
            let mut p = Moments { v: 1.0, ..Default::default() };
            for a in 0..3 {
                p.m1[a] = m.m1[s[a]];
                for b in a..3 {
                    p.m2[pair(a, b)] = m.m2[pair(s[a], s[b])];
                }
            }
            assert_eq!(p.unpermute(axis), m, "axis {axis}");
        }
    }
}
