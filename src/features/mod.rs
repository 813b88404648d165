//! Multi-scale features (Section 3.1, Figure 1): each vertex at each scale r is a ridge, a
//! ravine or neither, from the principal curvatures at that scale, and its persistence is the
//! number of scales at which it is a feature of each kind.
//!
//! The rule is dimensionless, relative to 1/r. A ridge is where the larger curvature stands out
//! above the other one's convex part, a ravine the mirror image:
//!
//!   ridge strength  s⁺ = r·(k1 − max(k2, 0)),   ravine strength  s⁻ = r·(min(k1, 0) − k2),
//!
//! and the vertex is a ridge when s⁺ ≥ τ and s⁺ ≥ s⁻, a ravine when s⁻ ≥ τ and s⁻ > s⁺. An
//! umbilic (a sphere, a spherical cavity, a plane) has s⁺ = s⁻ = 0 at every scale, so nothing is
//! found on a sphere whatever its radius, and a cylinder of radius R is a ridge at the scales
//! r ≥ τR: a crease is a curvature radius small against the scale. At a sharp 90° edge the ball
//! estimator gives s⁺ ≈ 1.9 on the edge, falling to 0 where the ball no longer reaches it;
//! τ = [`DEFAULT_THRESHOLD`] keeps the band of found vertices within about r/2 of the edge.

use crate::store::{Records, VertexValues};

/// Default τ (measured on rounded cubes, see the module doc and the tests).
pub const DEFAULT_THRESHOLD: f64 = 0.5;

/// What a vertex is at one scale.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Feature {
    /// Neither a ridge nor a ravine.
    Neither,
    /// A ridge: the larger curvature stands out.
    Ridge,
    /// A ravine: the smaller curvature stands out (downwards).
    Ravine,
}

/// Ridge and ravine strengths s⁺, s⁻ at scale `r` (see the module doc).
pub fn strengths(k1: f64, k2: f64, r: f64) -> (f64, f64) {
    (r * (k1 - k2.max(0.0)), r * (k1.min(0.0) - k2))
}

/// Classifies curvatures k1 ≥ k2 at scale `r` with threshold `tau`; `None` without a value.
pub fn classify(k1: f64, k2: f64, r: f64, tau: f64) -> Option<Feature> {
    if k1.is_nan() || k2.is_nan() {
        return None;
    }
    let (up, down) = strengths(k1, k2, r);
    Some(if up >= tau && up >= down {
        Feature::Ridge
    } else if down >= tau && down > up {
        Feature::Ravine
    } else {
        Feature::Neither
    })
}

/// The feature output of a curvature store: per scale `feature_r<s>` (+1 ridge, −1 ravine,
/// 0 neither, NaN no value), `strength_r<s>` (s⁺ where the vertex leans to a ridge, −s⁻ where
/// it leans to a ravine) and `developable_r<s>` (1 where near-developable, see
/// [`crate::curves::developable`]), then `ridge_persistence` and `ravine_persistence` (scale
/// counts).
pub struct FeatureValues<'a> {
    store: &'a dyn Records,
    /// Radius (world units) and store slot of each scale.
    scales: Vec<(f64, usize)>,
    tau: f64,
    names: Vec<String>,
}

/// The output names of the features at `n_scales` scales.
pub fn names(n_scales: usize) -> Vec<String> {
    let mut names: Vec<String> =
        (0..n_scales).flat_map(|s| [format!("feature_r{s}"), format!("strength_r{s}"), format!("developable_r{s}")]).collect();
    names.extend(["ridge_persistence".to_owned(), "ravine_persistence".to_owned()]);
    names
}

impl<'a> FeatureValues<'a> {
    /// Features from the estimator at index `est` of `n_est` in `store`, at radii `radii`.
    pub fn new(store: &'a dyn Records, radii: &[f64], est: usize, n_est: usize, tau: f64) -> FeatureValues<'a> {
        let scales: Vec<(f64, usize)> = radii.iter().enumerate().map(|(s, &r)| (r, s * n_est + est)).collect();
        FeatureValues { store, scales, tau, names: names(radii.len()) }
    }

    /// The classification of vertex `v` at every scale.
    pub fn classes(&self, v: usize) -> impl Iterator<Item = Option<Feature>> + '_ {
        self.scales.iter().map(move |&(r, slot)| {
            let rec = self.store.record(v, slot);
            classify(rec[0] as f64, rec[1] as f64, r, self.tau)
        })
    }
}

impl VertexValues for FeatureValues<'_> {
    fn names(&self) -> &[String] {
        &self.names
    }

    fn values(&self, v: usize, out: &mut [f32]) {
        let (mut ridge, mut ravine) = (0, 0);
        for (s, &(r, slot)) in self.scales.iter().enumerate() {
            let rec = self.store.record(v, slot);
            let (k1, k2) = (rec[0] as f64, rec[1] as f64);
            let class = classify(k1, k2, r, self.tau);
            let (up, down) = strengths(k1, k2, r);
            out[3 * s] = match class {
                None => f32::NAN,
                Some(Feature::Ridge) => 1.0,
                Some(Feature::Ravine) => -1.0,
                Some(Feature::Neither) => 0.0,
            };
            out[3 * s + 1] = if up >= down { up as f32 } else { -down as f32 };
            out[3 * s + 2] = if class.is_none() { f32::NAN } else { crate::curves::developable(k1, k2, r) as u8 as f32 };
            ridge += (class == Some(Feature::Ridge)) as u32;
            ravine += (class == Some(Feature::Ravine)) as u32;
        }
        let n = 3 * self.scales.len();
        out[n] = ridge as f32;
        out[n + 1] = ravine as f32;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn umbilics_are_never_features_and_creases_are() {
        for r in [0.01, 0.3, 10.0] {
            for k in [-5.0, 0.0, 0.2, 7.0] {
                assert_eq!(classify(k, k, r, DEFAULT_THRESHOLD), Some(Feature::Neither), "k {k} r {r}");
            }
        }
        // A cylinder of radius R: a ridge from r = τR on, its inside (a tunnel) a ravine.
        let big_r = 0.1;
        assert_eq!(classify(1.0 / big_r, 0.0, 0.04, 0.5), Some(Feature::Neither));
        assert_eq!(classify(1.0 / big_r, 0.0, 0.06, 0.5), Some(Feature::Ridge));
        assert_eq!(classify(0.0, -1.0 / big_r, 0.06, 0.5), Some(Feature::Ravine));
        // A saddle leans to its larger curvature.
        assert_eq!(classify(20.0, -5.0, 0.1, 0.5), Some(Feature::Ridge));
        assert_eq!(classify(5.0, -20.0, 0.1, 0.5), Some(Feature::Ravine));
        assert_eq!(classify(f64::NAN, 0.0, 0.1, 0.5), None);
    }
}
