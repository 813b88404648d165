//! Curvature estimators: from the moments of a neighbourhood of p to principal curvatures,
//! directions and the normal (Pottmann et al., Thms 2–6, eqs. 3, 9–28).
//!
//! Every estimator is one type implementing [`Estimate`], in its own file with its formulas,
//! their derivation (where the paper's text is misprinted) and its tests:
//!
//! | [`Estimator`] | type | neighbourhood | inversion |
//! |---|---|---|---|
//! | `ball` | [`ball::Ball`] | N_b = B(r, p) ∩ D | eq. 27, H from eq. 28 |
//! | `ball-robust` | [`ball_robust::BallRobust`] | N_b, the vertex's offset from the surface eliminated | beyond the paper |
//! | `ball-surface` | [`ball_surface::BallSurface`] | N_b centred on the surface seen at scale r | exact for spheres ([`lens`]) and surfaces of circular principal sections ([`sections`]), beyond the paper |
//! | `sphere` | [`sphere::Sphere`] | N_s = S(r, p) ∩ D, moments by eq. 22 | Thm 4 |
//! | `sphere-tri` | [`sphere::SphereTri`] | N_s on the paper's sphere triangulation | Thm 4 |
//! | `patch` | [`surface::Patch`] | B(r, p) ∩ Φ | Thm 6 |
//! | `curve` | [`surface::Curve`] | S(r, p) ∩ Φ | Thm 5 |
//! | `normal-field` | [`normal_field::NormalField`] | the normals of N_b at the vertices within √2·r | the normal field's derivative, beyond the paper |
//!
//! An estimator declares what it reads ([`Estimate::requests`]: ball moments at neighbouring
//! radii, the sphere triangulation, the mesh's patch or curve), its cost, and the name and
//! unit of the record's fifth field; the tile evaluation computes each requested moment set
//! once for all estimators that ask and never names an estimator. The ball moments at r are
//! always computed: every estimator gets them (the surface ones orient their normal by them).
//!
//! Conventions: moments are in grid units about p; curvatures come back in world units
//! (1/world length), k1 ≥ k2, convex is positive, normals point out of D. PCA (eq. 3, Thm 3) is
//! shared: [`pca`].

pub mod ball;
pub mod ball_robust;
pub mod ball_surface;
pub mod eigen;
#[cfg(test)]
pub(crate) mod exact;
pub mod lens;
pub mod normal_field;
pub mod pca;
pub mod sections;
pub mod sphere;
pub mod surface;

use crate::integrate::Moments;
use glam::DVec3;

/// Which estimator: the identifier users choose (`--estimator`, [`crate::Curvature`]) and jobs
/// record. [`Estimator::imp`] gives its implementation.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum Estimator {
    /// N_b = B(r, p) ∩ D: eq. 27, H_ball eq. 28 ([`ball::Ball`]).
    Ball,
    /// N_s = S(r, p) ∩ D: Thm 4 inverted, H_sphere; moments by eq. 22 from the ball's
    /// ([`sphere::Sphere`]).
    Sphere,
    /// The same estimator with the paper's hierarchical sphere triangulation (Section 4.2,
    /// [`sphere::SphereTri`]).
    SphereTri,
    /// N_b with the vertex's offset from the surface eliminated (not in the paper): for noisy
    /// scans, where vertices lie off the surface that the scale r sees
    /// ([`ball_robust::BallRobust`]).
    BallRobust,
    /// N_b inverted exactly for the sphere and the vertex's offset (not in the paper)
    /// ([`ball_surface::BallSurface`]).
    BallSurface,
    /// N_p = B(r, p) ∩ Φ: Thm 6 with exact triangle clipping ([`surface::Patch`]).
    Patch,
    /// c_s = S(r, p) ∩ Φ: Thm 5 on the exact arcs where the mesh meets the sphere
    /// ([`surface::Curve`]).
    Curve,
    /// The derivative of the ball's normal field over the vertices within √2·r (not in the
    /// paper): for noisy scans ([`normal_field::NormalField`]).
    NormalField,
}

impl Estimator {
    /// Every estimator, in the order `--help` lists them.
    pub const ALL: [Estimator; 8] = [
        Estimator::Ball,
        Estimator::Sphere,
        Estimator::SphereTri,
        Estimator::BallRobust,
        Estimator::BallSurface,
        Estimator::Patch,
        Estimator::Curve,
        Estimator::NormalField,
    ];

    /// Its implementation.
    pub fn imp(self) -> &'static dyn Estimate {
        match self {
            Estimator::Ball => &ball::Ball,
            Estimator::Sphere => &sphere::Sphere,
            Estimator::SphereTri => &sphere::SphereTri,
            Estimator::BallRobust => &ball_robust::BallRobust,
            Estimator::BallSurface => &ball_surface::BallSurface,
            Estimator::Patch => &surface::Patch,
            Estimator::Curve => &surface::Curve,
            Estimator::NormalField => &normal_field::NormalField,
        }
    }

    /// Prefix of its output properties (`ball`, `ballrobust`, …).
    pub fn name(self) -> &'static str {
        self.imp().prefix()
    }

    /// The name users type (`ball`, `ball-robust`, `sphere-tri`, …).
    pub fn cli_name(self) -> &'static str {
        match self {
            Estimator::Ball => "ball",
            Estimator::Sphere => "sphere",
            Estimator::SphereTri => "sphere-tri",
            Estimator::BallRobust => "ball-robust",
            Estimator::BallSurface => "ball-surface",
            Estimator::Patch => "patch",
            Estimator::Curve => "curve",
            Estimator::NormalField => "normal-field",
        }
    }
}

impl std::fmt::Display for Estimator {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.write_str(self.cli_name())
    }
}

impl std::str::FromStr for Estimator {
    type Err = String;
    /// Parses the name users type, or the output prefix (`ballrobust`).
    fn from_str(s: &str) -> Result<Estimator, String> {
        Estimator::ALL
            .into_iter()
            .find(|e| e.cli_name() == s || e.name() == s)
            .ok_or_else(|| format!("'{s}' is not an estimator (one of: {})", Estimator::ALL.map(|e| e.cli_name()).join(", ")))
    }
}

/// A set of moments an estimator reads besides the ball's at r, computed once per tile for every
/// estimator that asks for it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Request {
    /// The solid's bias-corrected ball moments at radius r + `dr_vox` grid steps (columns
    /// integrator).
    BallAt {
        /// Offset of the radius, grid units.
        dr_vox: f64,
    },
    /// The solid's sphere moments on the paper's hierarchical sphere triangulation (columns
    /// integrator).
    SphereTriangulation,
    /// The mesh's patch B(r, p) ∩ Φ, by exact triangle clipping (moment `v` is the area).
    Patch,
    /// The mesh's curve S(r, p) ∩ Φ, by exact arcs (moment `v` is the length).
    Curve,
    /// The solid's bias-corrected ball moments about the vertex moved onto the surface seen at
    /// scale r: [`ball_surface::STEPS`] steps of [`ball_surface::step`] from the vertex, each
    /// one ball evaluation, the move bounded by [`ball_surface::MAX_MOVE`]·r ([`Inputs::moved`]
    /// says where it ended; columns integrator).
    OnSurface,
}

impl Request {
    /// Grid columns the tile halo needs beyond ⌈r⌉ and the integrator's stencil, for a kernel
    /// of radius `r_vox` grid steps.
    pub fn halo_vox(&self, r_vox: f64) -> i64 {
        match self {
            Request::BallAt { dr_vox } => dr_vox.ceil().max(0.0) as i64,
            Request::OnSurface => (ball_surface::MAX_MOVE * r_vox).ceil() as i64,
            _ => 0,
        }
    }

    /// Whether it integrates on the column occupancy itself, which only the columns integrator
    /// keeps.
    pub fn needs_columns(&self) -> bool {
        matches!(self, Request::BallAt { .. } | Request::SphereTriangulation | Request::OnSurface)
    }
}

/// What an estimator reads at one point (grid units, about p).
pub struct Inputs<'a> {
    /// Bias-corrected moments of B(r, p) ∩ D.
    pub ball: &'a Moments,
    /// The radius those ball moments are for (grid units): r, or the FFT kernel's r_eff.
    pub ball_radius_vox: f64,
    /// The kernel radius r (grid units), which the surface moments are for.
    pub radius_vox: f64,
    /// The moments of [`Estimate::requests`], in that order.
    pub extra: &'a [&'a Moments],
    /// The outward side of the surface at p, from its own faces (their area-weighted normal, in
    /// the solid's orientation), on a surface that is not closed; zero on a closed one, whose
    /// side the ball's parity solid tells more robustly, or where the faces cancel.
    pub surface_out: DVec3,
    /// Where the moments of [`Request::OnSurface`] were taken, relative to the vertex (grid
    /// units); zero for the others.
    pub moved: DVec3,
}

impl Inputs<'_> {
    /// The outward reference of the surface estimators (`patch`, `curve`): the surface's own
    /// side where it is read one-sided ([`Inputs::surface_out`]), else the ball's (its
    /// barycenter lies inside D whatever the curvature's sign, so p − s points out).
    pub fn outward(&self) -> DVec3 {
        if self.surface_out != DVec3::ZERO { self.surface_out } else { -self.ball.first() }
    }
}

/// The record's fifth field: a name and its unit, a power of world length.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FifthField {
    /// Property name (`Hball`, `offset`, …).
    pub name: &'static str,
    /// Power of length of its unit: −1 for a curvature, +1 for a distance.
    pub length_power: i32,
}

/// One estimator: what it reads, what it writes, what it costs, and the inversion.
pub trait Estimate: Sync {
    /// Prefix of its output properties (`ball`, `ballrobust`, …).
    fn prefix(&self) -> &'static str;
    /// The record's fifth field (the first four are k1, k2, H, K; then the normal and d1).
    fn fifth_field(&self) -> FifthField;
    /// Moments it reads besides the ball's at r.
    fn requests(&self) -> &'static [Request] {
        &[]
    }
    /// Cost per vertex in ball evaluations beyond the shared ball at r, for `--plan`'s time
    /// estimate (measured with `cargo bench --bench estimators`).
    fn extra_cost(&self) -> f64 {
        0.0
    }
    /// The curvature at p from `inputs` (grid units) on a grid of step `h_world`; `None` where
    /// the neighbourhood is degenerate.
    fn estimate(&self, inputs: &Inputs, h_world: f64) -> Option<BallCurvature>;
    /// C of the automatic scale's noise model: the spread of its k1 and k2 on a scan whose
    /// vertices are off the surface by N(0, σ²) is C·σ·√(A/π)/r³ (A: area per vertex;
    /// [`crate::auto`]; measured in `tests/all/auto.rs`).
    fn noise_gain(&self) -> f64 {
        crate::auto::NOISE_GAIN
    }
    /// Whether its records are derived from the tile stage's records of other vertices once
    /// every tile is done (`job::derive`: [`normal_field`]).
    fn derived(&self) -> bool {
        false
    }
}

/// Curvature at one point, world units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BallCurvature {
    /// Principal curvatures, k1 ≥ k2.
    pub k1: f64,
    /// The smaller principal curvature.
    pub k2: f64,
    /// The record's fifth field: the mean curvature from the measure (eq. 28, the sphere area,
    /// the barycenter), or for `ball-robust` the vertex's offset (world units).
    pub h_ball: f64,
    /// Outward unit normal.
    pub normal: DVec3,
    /// Unit direction of k1; d2 = normal × d1.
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_parse_both_ways() {
        for e in Estimator::ALL {
            assert_eq!(e.cli_name().parse::<Estimator>(), Ok(e));
            assert_eq!(e.name().parse::<Estimator>(), Ok(e));
        }
        assert!("bal".parse::<Estimator>().unwrap_err().contains("ball-robust"));
    }
}
