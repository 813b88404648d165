//! The automatic scale (`--radius auto`, beyond the paper): per vertex, the radius of a ladder
//! r₁ < … < rₘ up to which the estimates agree within their noise (after Lepski's method and
//! Katkovnik's intersection of confidence intervals). It reads only the data: the records at
//! every radius, the scan's noise level and its sampling density, never a truth.
//!
//! **The spread of an estimate at radius r.** Noise that moves the vertices off the surface by
//! N(0, σ²) moves a ball's volume and second moments by sums over the ≈ πr²/A vertices in its
//! disc (A: area per vertex), each ∝ σ; inverted (eq. 27, [`crate::estimate::lens`]) that is a
//! curvature spread C·σ·√(A/π)/r³. With the resolution of the grid and the facets, ε/r:
//!
//!   s(r) = C·σ·√(A/π)/r³ + ε/r,   C = [`NOISE_GAIN`], ε = [`FLOOR`].
//!
//! C was measured with `ball-surface` on noisy spheres (the spread of k1, k2 at σ = 0.5% and 2%
//! of the diagonal, r = 0.2–0.4; `tests/all/auto.rs`). σ is the scan's: 1.4826 × the median
//! |offset| (the fifth field of `ball-surface` or `ball-robust`: the vertex's distance from the
//! surface the ball sees) over the vertices, the median over the radii: at small radii the
//! surface the ball sees follows the noise (offsets too small), at radii near the surface's own
//! radii of curvature its shape moves them (too large). Measured on a sphere and a torus at
//! σ = 0.5% of the diagonal: 0.0169 for 0.0173, 0.0198 for 0.0202.
//!
//! **The rule.** From the first radius whose noise spread is below [`INFORMATIVE`]/r (below
//! it the noise moves the vertices by more than the ball averages, and the estimates have heavy
//! tails) up, each estimate is compared with the one before: they agree when k1 and k2 both
//! differ by at most [`GAMMA`] spreads of the difference. The chosen radius is the last that
//! agreed: below it the estimates agree within their noise, so the larger radius, less noisy,
//! is better; past it the bias has moved the estimate. Two disagreements in a row stop the walk
//! (one alone is an outlier at that radius, not the bias). A vertex without a value at the
//! first radius has none.

use crate::store::{RECORD, RecordColumns, Records, VertexValues, schema};

/// C of the spread's noise term (measured, module doc).
pub const NOISE_GAIN: f64 = 9.0;
/// ε of the spread's resolution term: k·r to 0.02% (the clean sphere's error at r/h = 16).
pub const FLOOR: f64 = 2e-4;
/// How many spreads of their difference two estimates may differ by and agree.
pub const GAMMA: f64 = 2.5;
/// The largest noise spread, times r, of a radius the choice starts from: below it the noise
/// moves the vertices by more than the ball can average (estimates with heavy tails).
pub const INFORMATIVE: f64 = 0.5;

/// What the choice reads, measured once for the whole scan.
#[derive(Clone, Debug)]
pub struct AutoScale {
    /// The ladder, world units, ascending.
    radii: Vec<f64>,
    /// The scan's noise level σ, world units.
    pub sigma: f64,
    /// Surface area per vertex A, world units².
    pub area_per_vertex: f64,
}

impl AutoScale {
    /// Measures the noise level from `records` at `radii` (world units, ascending, in scale
    /// order), whose estimators include one with offsets; `area_per_vertex` is the mesh's.
    pub fn new(records: &dyn Records, radii: &[f64], area_per_vertex: f64) -> AutoScale {
        let ne = records.estimators().len();
        let e = records.estimators().iter().position(|e| e.imp().fifth_field().name == "offset");
        let n = records.vertex_count();
        // At most 2²⁰ vertices, evenly spread.
        let stride = n.div_ceil(1 << 20).max(1);
        let sigma = e.map_or(0.0, |e| {
            let mut per_scale: Vec<f64> = (0..radii.len())
                .filter_map(|s| {
                    let mut off: Vec<f32> =
                        (0..n).step_by(stride).map(|v| records.record(v, s * ne + e)[4].abs()).filter(|x| x.is_finite()).collect();
                    if off.is_empty() {
                        return None;
                    }
                    let mid = off.len() / 2;
                    Some(1.4826 * *off.select_nth_unstable_by(mid, f32::total_cmp).1 as f64)
                })
                .collect();
            per_scale.sort_by(f64::total_cmp);
            per_scale.get(per_scale.len() / 2).copied().unwrap_or(0.0)
        });
        AutoScale { radii: radii.to_vec(), sigma: if sigma.is_finite() { sigma } else { 0.0 }, area_per_vertex }
    }

    /// The noise part of the spread at radius `r`, C·σ·√(A/π)/r³.
    fn noise(&self, r: f64) -> f64 {
        NOISE_GAIN * self.sigma * (self.area_per_vertex / std::f64::consts::PI).sqrt() / r.powi(3)
    }

    /// The spread s(r) of an estimate at radius `r` (module doc).
    pub fn spread(&self, r: f64) -> f64 {
        self.noise(r) + FLOOR / r
    }

    /// The scale chosen for vertex `v` and estimator slot `e` (within a scale) of `records`.
    pub fn choose(&self, records: &dyn Records, v: usize, e: usize) -> Option<usize> {
        let ne = records.estimators().len();
        let k = |s: usize| {
            let rec = records.record(v, s * ne + e);
            (!rec[0].is_nan()).then(|| [rec[0] as f64, rec[1] as f64])
        };
        // The first informative radius: its noise spread below 1/(2r).
        let j0 = self.radii.iter().position(|&r| self.noise(r) * r <= INFORMATIVE).unwrap_or(self.radii.len() - 1);
        let mut prev = k(j0)?;
        let mut chosen = j0;
        let mut strikes = 0;
        for j in j0 + 1..self.radii.len() {
            let Some(cur) = k(j) else { break };
            let t = GAMMA * (self.spread(self.radii[j]).powi(2) + self.spread(self.radii[j - 1]).powi(2)).sqrt();
            if (cur[0] - prev[0]).abs() > t || (cur[1] - prev[1]).abs() > t {
                strikes += 1;
                if strikes == 2 {
                    break;
                }
            } else {
                strikes = 0;
                chosen = j;
            }
            prev = cur;
        }
        Some(chosen)
    }
}

/// The record columns of a run followed by the automatic scale's ([`schema::auto_names`]).
pub struct AutoValues<'a> {
    cols: RecordColumns<'a>,
    records: &'a dyn Records,
    auto: AutoScale,
    names: Vec<String>,
}

impl<'a> AutoValues<'a> {
    /// The columns of `records` and their automatic scale.
    pub fn new(records: &'a dyn Records, auto: AutoScale) -> AutoValues<'a> {
        let cols = RecordColumns::new(records);
        let names = cols.names().iter().cloned().chain(schema::auto_names(records.estimators())).collect();
        AutoValues { cols, records, auto, names }
    }

    /// Fills `out` with the chosen record and radius of each estimator, from `record`.
    fn fill<T: Copy>(&self, v: usize, out: &mut [T], nan: T, radius: impl Fn(f64) -> T, record: impl Fn(usize) -> [T; RECORD]) {
        let ne = self.records.estimators().len();
        for (e, o) in out.chunks_exact_mut(RECORD + 1).enumerate() {
            match self.auto.choose(self.records, v, e) {
                Some(s) => {
                    o[..RECORD].copy_from_slice(&record(s * ne + e));
                    o[RECORD] = radius(self.auto.radii[s]);
                }
                None => o.fill(nan),
            }
        }
    }
}

impl VertexValues for AutoValues<'_> {
    fn names(&self) -> &[String] {
        &self.names
    }
    fn values(&self, v: usize, out: &mut [f32]) {
        let (rec, auto) = out.split_at_mut(self.cols.names().len());
        self.cols.values(v, rec);
        self.fill(v, auto, f32::NAN, |r| r as f32, |s| self.records.record(v, s));
    }
    fn values_f64(&self, v: usize, out: &mut [f64]) {
        let (rec, auto) = out.split_at_mut(self.cols.names().len());
        self.cols.values_f64(v, rec);
        self.fill(v, auto, f64::NAN, |r| r, |s| self.records.record_f64(v, s));
    }
    fn needs_double(&self) -> bool {
        self.cols.needs_double()
    }
}
