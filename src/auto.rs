//! The automatic scale (`--radius auto`, beyond the paper): per vertex, the radius of a ladder
//! r₁ < … < rₘ (√2 apart) whose estimate has the least error as the data shows it, never past
//! the radius where the estimates stop agreeing within their noise. It reads only the records
//! at every radius, the scan's noise level and its sampling density, never a truth.
//!
//! **The error of an estimate at radius rⱼ** is its bias bⱼ and its noise. The bias of a smooth
//! surface's estimate grows as r² (the curvature's change across the ball), so from one radius
//! of the ladder to the next (q = (rⱼ₊₁/rⱼ)² = 2) it changes by (q − 1)·bⱼ: the change
//! Δⱼ = kⱼ₊₁ − kⱼ is the bias of kⱼ plus the difference of the two noises, mostly kⱼ's own (noise
//! falls as r⁻³). So E\[Δⱼ²\]/(q − 1)² estimates kⱼ's mean square error, bias and noise together
//! (k1 and k2 summed). At the largest radius there is no next one: its bias is q times the one
//! before (the noise taken out), its noise the model's below. The choice is the first minimum
//! going up the ladder.
//!
//! **Extrapolated to r → 0.** Where the bias grows as r², the estimates at rⱼ and rⱼ₊₁ give
//! one without it: Xⱼ = (q·kⱼ − kⱼ₊₁)/(q − 1) = 2kⱼ − kⱼ₊₁ (Richardson's extrapolation), whose
//! bias is the r⁴ term's and whose noise is [`EXTRAPOLATED_NOISE`] = 1.75 times kⱼ's. Its
//! bias shows in its change to the next: Xⱼ − Xⱼ₊₁ is (q² − 1) times it (from above), and
//! Xⱼ₋₁ − Xⱼ (q² − 1)/q² times it (from below), each with the noise of the change
//! ([`CHANGE_NOISE`] times kⱼ's, the model's, taken out). The one from above reads rⱼ₊₂: it
//! grows too fast where that ball is larger than the surface's features (the torus's tube), and
//! falls too low where the estimates saturate (a ball reading a whole limb); the smaller of the
//! two is taken, the one from below where the one from above is less than [`SATURATED`] of it
//! (saturation). Its noise is the model's. It is a candidate only where the surface is smooth
//! at that scale: where the extrapolation changed, its noise taken out, at most as much as the
//! estimate did from the scale below (under an r² bias it changes far less; at a crease, whose
//! estimate falls as 1/r, 1.3 times more: on the CAD part fandisk the extrapolation took the
//! median |k| difference from `ball` at a small radius from 0.17 to 0.36 without this check,
//! 0.20 with it), and where both balls are trusted unless the plain choice's is not. The
//! extrapolations' first minimum of estimated error replaces the plain choice where it is
//! smaller, within its own walk (below). Measured with
//! `normal-field` on the noisy shapes of `scripts/compare-peers` (σ = 0.5% of the diagonal): the
//! torus 2.40 → 1.41, the ellipsoid 2.28 → 1.84, the genus-2 surface 4.14 → 3.13 (% of max|k|;
//! `docs/method.md`). Its record is the scale below's but for k1 and k2 (the normal and d1 read
//! at the smaller ball are the more accurate), with the radius of the larger ball.
//!
//! **Pooled, not per vertex.** One vertex's Δⱼ is as noisy as its estimate; deciding per vertex
//! mixes radii at random. The squares are averaged over cells [`POOL`] × rₘ wide (estimates at
//! rₘ are correlated over rₘ, so a cell holds several independent ones) over the vertices whose
//! balls are trusted at both radii (`cover` ≥ [`COVERED`]), and interpolated trilinearly between
//! cell centres, so the choice follows the change of curvature and noise over the scan,
//! smoothly.
//!
//! **The walk's bound.** The r² growth fails where the surface has features smaller than the
//! ball: at a crease the estimate falls as 1/r, past a limb's size it reads the limb and stops
//! changing, and the squared changes fall again. So the choice never goes past the last radius
//! whose estimate agreed with the one before, per vertex (after Lepski's method): from the first
//! radius whose balls average the noise (it moves them by at most [`INFORMATIVE`]·r, whatever
//! the estimator that reads them; below it the estimates have heavy tails) up, k1 and k2 agree
//! with the previous radius's when both differ by at most [`GAMMA`] spreads of the difference, s(r) = C·σ·√(A/π)/r³ + ε/r (ε = [`FLOOR`], C the estimator's); two
//! disagreements in a row stop the walk (one alone is an outlier). The extrapolations walk
//! the same way, with their own spread, but stop at the first (a crease entering the balls
//! moves them once, and they settle again). Alone, the walk went past the
//! best radius on clean and noisy tori (1.4–2.5× its error); the pooled error alone chose 11% of
//! the diagonal on CAD parts and scans (`docs/method.md`).
//!
//! **The noise model**: moving the vertices off the surface by N(0, σ²) moves a ball's volume
//! and second moments by sums over the ≈ πr²/A vertices in its disc (A: area per vertex), each ∝
//! σ; inverted that is a curvature spread C·σ·√(A/π)/r³, C the estimator's
//! ([`crate::estimate::Estimate::noise_gain`]: [`NOISE_GAIN`] for `ball-surface`), measured on
//! noisy spheres (σ = 0.5% and 2% of the diagonal, r = 0.2–0.4; `tests/all/auto.rs`). σ is the
//! scan's: 1.4826 × the median |offset| (the fifth field of `ball-surface`, `normal-field` or
//! `ball-robust`: the vertex's distance from the surface seen at scale r) over the vertices,
//! the median over the radii: at small radii the surface seen follows the noise (offsets too
//! small), at radii near the surface's own radii of curvature its shape moves them (too large).
//! Measured on a sphere and a torus at σ = 0.5% of the diagonal: 0.0169 for 0.0173, 0.0198 for
//! 0.0202; heavy noise is read low (the torus at σ = 2%: 0.055 for 0.081), which the wide C of
//! `ball-surface`'s walk makes up for (`docs/method.md`).
//!
//! Where no trusted vertex is near, the walk alone chooses; a vertex without a value at the
//! walk's first radius takes the pooled choice, and one without a value at any radius has none.

use crate::store::schema::COVERED;
use crate::store::{RECORD, RecordColumns, Records, VertexValues, schema};
use glam::DVec3;
use rayon::prelude::*;
use std::collections::HashMap;

/// C of `ball-surface`'s and `ball-robust`'s noise spread: measured 4.6–7.7 on noisy spheres
/// (`tests/all/auto.rs`), set wider for the walk (module doc; at 6.75 it stopped one radius
/// short on the noisy sphere, 2.2× the best fixed radius's error).
pub const NOISE_GAIN: f64 = 9.0;
/// ε of the spread's resolution term: k·r to 0.02% (the clean sphere's error at r/h = 16).
pub const FLOOR: f64 = 2e-4;
/// How many spreads of their difference two estimates may differ by and agree.
pub const GAMMA: f64 = 2.5;
/// The largest share of r by which the noise, averaged over the ≈ πr²/A vertices of a ball's
/// disc, moves it (σ·√(A/π)/r) at a radius the walk starts from: above it the ball cannot
/// average the noise (estimates with heavy tails). At 1/18, 15 of the 24k vertices of the noisy
/// torus (σ = 0.5% of the diagonal) stopped at the start with `normal-field`, at errors near
/// 100% of max|k| (1.40× the best fixed radius, 1.01× at 1/36); `ball-surface` lost nothing at
/// 1/36 on the 9 shapes of `scripts/compare-peers`.
pub const INFORMATIVE: f64 = 1.0 / 36.0;
/// The width of a pooling cell in largest radii of the ladder. Measured with the rule replayed
/// on the records of the 50k-triangle analytic shapes of `scripts/compare-peers` (all 12
/// cases, against the best fixed radius, without the walk's bound): cells of 1 × rₘ reach 1.36×
/// on the noisy sphere, cells of 2 × rₘ at most 1.00×.
pub const POOL: f64 = 2.0;
/// The noise of an extrapolation from rⱼ and rⱼ₊₁ = √2·rⱼ in units of the estimate's at rⱼ:
/// √(4 + 2⁻³ − 4ρ·2^(−3/2)) = 1.75 for a correlation ρ = 0.75 of the two noises; measured
/// 1.66–1.81 with `normal-field` on the torus at σ = 0.5% and 2% of the diagonal (ρ 0.56–0.82).
pub const EXTRAPOLATED_NOISE: f64 = 1.75;
/// The noise of the change of the extrapolations Xⱼ − Xⱼ₊₁ in units of the estimate's at rⱼ:
/// measured 1.29–1.65 with `normal-field` on the torus at σ = 0.5% and 2% of the diagonal.
pub const CHANGE_NOISE: f64 = 1.4;
/// The least ratio of the squared biases of an extrapolation from above and from below before
/// the estimates are taken as saturated (module doc): a quarter of the bias. At 0 (the smaller
/// of the two always), a feature entering the balls drew the choice past it
/// (`tests::a_feature_past_the_best_radius_does_not_draw_the_choice_up`, 2.8× the best fixed
/// rung's error); the noisy shapes of `scripts/compare-peers` chose the same.
pub const SATURATED: f64 = 1.0 / 16.0;
/// The mark of an extrapolated choice in [`AutoScale`]'s scales.
const EXTRAPOLATED: u16 = 1 << 15;
/// Vertices per parallel run of the pooling: fixed, so that the sums are the same for any
/// number of threads.
const RUN: usize = 1 << 16;

/// Each cell's sums of squared changes Δⱼ² and of the extrapolations' (Xⱼ − Xⱼ₊₁)², and their
/// counts, per ladder step j, of one estimator.
struct Pool {
    cells: HashMap<[i64; 3], Vec<[f64; 4]>>,
}

/// What the choice reads, measured once for the whole scan, and the choice.
pub struct AutoScale {
    /// The ladder, world units, ascending.
    radii: Vec<f64>,
    /// The scan's noise level σ, world units.
    pub sigma: f64,
    /// Surface area per vertex A, world units².
    pub area_per_vertex: f64,
    /// Each estimator's noise gain C ([`crate::estimate::Estimate::noise_gain`]).
    gains: Vec<f64>,
    /// The chosen scale per vertex and estimator slot (vertex major), [`EXTRAPOLATED`] added
    /// where its estimate is extrapolated with the scale below; `u16::MAX`: none.
    chosen: Vec<u16>,
    slots: usize,
}

impl AutoScale {
    /// Measures the noise level from `records` at `radii` (world units, ascending, in scale
    /// order), whose estimators include one with offsets; `area_per_vertex` is the mesh's and
    /// `positions` its vertices'. Chooses every vertex's scale for every estimator.
    pub fn new(records: &dyn Records, radii: &[f64], area_per_vertex: f64, positions: &[DVec3]) -> AutoScale {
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
        let mut auto = AutoScale {
            radii: radii.to_vec(),
            sigma: if sigma.is_finite() { sigma } else { 0.0 },
            area_per_vertex,
            gains: records.estimators().iter().map(|e| e.imp().noise_gain()).collect(),
            chosen: Vec::new(),
            slots: ne,
        };
        let cell = POOL * radii.last().copied().unwrap_or(1.0);
        let pools: Vec<Pool> = (0..ne).map(|e| auto.pool(records, e, positions, cell)).collect();
        let mut chosen = vec![u16::MAX; n * ne];
        chosen.par_chunks_mut(ne).enumerate().for_each(|(v, out)| {
            for (e, o) in out.iter_mut().enumerate() {
                *o = match auto.pick(records, v, e, positions[v] / cell, &pools[e]) {
                    Some((j, true)) => (j + 1) as u16 | EXTRAPOLATED,
                    Some((s, false)) => s as u16,
                    None => u16::MAX,
                };
            }
        });
        auto.chosen = chosen;
        auto
    }

    /// The noise spread C·σ·√(A/π)/r³ of estimator slot `e` at radius `r`.
    fn noise(&self, r: f64, e: usize) -> f64 {
        self.gains[e] * self.sigma * (self.area_per_vertex / std::f64::consts::PI).sqrt() / r.powi(3)
    }

    /// The spread s(r) of estimator slot `e`'s estimate at radius `r`: the noise and the
    /// resolution (module doc).
    pub fn spread(&self, r: f64, e: usize) -> f64 {
        self.noise(r, e) + FLOOR / r
    }

    /// The walk's bounds for vertex `v`, estimator slot `e` (module doc): the last scale whose
    /// estimate agreed with the one before, and the last extrapolation Xⱼ (from rⱼ and rⱼ₊₁)
    /// that agreed with the one before (`None` with fewer than two scales); `None` without a
    /// value at the first scale.
    fn walk(&self, records: &dyn Records, v: usize, e: usize) -> Option<(usize, Option<usize>)> {
        let (ne, m) = (records.estimators().len(), self.radii.len());
        let k = |s: usize| {
            let rec = records.record(v, s * ne + e);
            (!rec[0].is_nan()).then(|| [rec[0] as f64, rec[1] as f64])
        };
        let x = |j: usize| Some(self.extrapolated(j, k(j)?, k(j + 1)?));
        // The first radius whose balls average the noise, whatever the estimator that reads them.
        let averaged = |r: f64| self.sigma * (self.area_per_vertex / std::f64::consts::PI).sqrt() / r <= INFORMATIVE * r;
        let j0 = self.radii.iter().position(|&r| averaged(r)).unwrap_or(m - 1);
        let spread = |j: usize| self.spread(self.radii[j], e);
        let plain = walk_from(j0, m, k, spread, 2)?;
        let extrapolated = walk_from(j0.min(m.saturating_sub(2)), m.saturating_sub(1), x, |j| EXTRAPOLATED_NOISE * spread(j), 1);
        Some((plain, extrapolated))
    }

    /// The squared changes of estimator slot `e` from each radius to the next, and of its
    /// extrapolations (module doc), summed over the trusted vertices of each cell (`cell` wide).
    fn pool(&self, records: &dyn Records, e: usize, positions: &[DVec3], cell: f64) -> Pool {
        let (ne, m) = (records.estimators().len(), self.radii.len());
        let steps = m.saturating_sub(1);
        let runs: Vec<HashMap<[i64; 3], Vec<[f64; 4]>>> = (0..records.vertex_count().div_ceil(RUN))
            .into_par_iter()
            .map(|run| {
                let trusted = |r: &[f32; RECORD]| r[0].is_finite() && r[1].is_finite() && r[11] as f64 >= COVERED;
                let mut cells: HashMap<[i64; 3], Vec<[f64; 4]>> = HashMap::new();
                let mut k: Vec<Option<[f64; 2]>> = vec![None; m];
                for v in run * RUN..((run + 1) * RUN).min(records.vertex_count()) {
                    let key = (positions[v] / cell).floor().as_i64vec3().to_array();
                    for (s, k) in k.iter_mut().enumerate() {
                        let r = records.record(v, s * ne + e);
                        *k = trusted(&r).then(|| [r[0] as f64, r[1] as f64]);
                    }
                    let sq = |a: [f64; 2], b: [f64; 2]| (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2);
                    for j in 0..steps {
                        let (Some(a), Some(b)) = (k[j], k[j + 1]) else { continue };
                        let sums = cells.entry(key).or_insert_with(|| vec![[0.0; 4]; steps]);
                        sums[j][0] += sq(a, b);
                        sums[j][1] += 1.0;
                        if let Some(c) = k.get(j + 2).copied().flatten() {
                            sums[j][2] += sq(self.extrapolated(j, a, b), self.extrapolated(j + 1, b, c));
                            sums[j][3] += 1.0;
                        }
                    }
                }
                cells
            })
            .collect();
        // Merged in the runs' order: the same sums for any number of threads.
        let mut cells: HashMap<[i64; 3], Vec<[f64; 4]>> = HashMap::new();
        for run in runs {
            for (key, sums) in run {
                let to = cells.entry(key).or_insert_with(|| vec![[0.0; 4]; steps]);
                for (t, s) in to.iter_mut().zip(sums) {
                    for (t, s) in t.iter_mut().zip(s) {
                        *t += s;
                    }
                }
            }
        }
        Pool { cells }
    }

    /// q = (rⱼ₊₁/rⱼ)².
    fn q(&self, j: usize) -> f64 {
        (self.radii[j + 1] / self.radii[j]).powi(2)
    }

    /// k1 and k2 extrapolated to r → 0 from `a` at rⱼ and `b` at rⱼ₊₁ (their r² terms cancel).
    fn extrapolated(&self, j: usize, a: [f64; 2], b: [f64; 2]) -> [f64; 2] {
        let q = self.q(j);
        [0, 1].map(|f| (q * a[f] - b[f]) / (q - 1.0))
    }

    /// The scale for vertex `v` at `g` (its position in cell units), and whether the estimate
    /// is extrapolated from it and the next: the first minimum of the estimated mean square
    /// error (module doc) among the scales where it has a value, at most the walk's bound;
    /// then the first minimum of the extrapolations' where it is smaller.
    fn pick(&self, records: &dyn Records, v: usize, e: usize, g: DVec3, pool: &Pool) -> Option<(usize, bool)> {
        let (ne, m) = (records.estimators().len(), self.radii.len());
        let has = |s: usize| !records.record(v, s * ne + e)[0].is_nan();
        let (bound, bound_x) = self.walk(records, v, e).map_or((None, None), |(b, x)| (Some(b), x));
        // Trilinear weights of the eight cell centres around g.
        let base = (g - 0.5).floor();
        let f = g - 0.5 - base;
        let mut sums = vec![[0.0; 4]; m.saturating_sub(1)];
        for c in 0..8 {
            let corner = DVec3::new((c & 1) as f64, (c >> 1 & 1) as f64, (c >> 2) as f64);
            let w = (corner * f + (DVec3::ONE - corner) * (DVec3::ONE - f)).element_product();
            if let Some(cell) = pool.cells.get(&(base + corner).as_i64vec3().to_array()) {
                for (t, s) in sums.iter_mut().zip(cell) {
                    for (t, s) in t.iter_mut().zip(s) {
                        *t += w * s;
                    }
                }
            }
        }
        let mean = |num: f64, den: f64, scale: f64| if den > 0.0 { num / den / scale } else { f64::INFINITY };
        let mut mse: Vec<f64> = sums.iter().enumerate().map(|(j, s)| mean(s[0], s[1], (self.q(j) - 1.0).powi(2))).collect();
        if m >= 2 {
            let (a, b) = (self.noise(self.radii[m - 2], e).powi(2), self.noise(self.radii[m - 1], e).powi(2));
            let qq = self.q(m - 2);
            let bias2 = (mse[m - 2] - (a + b) / (qq - 1.0).powi(2)).max(0.0);
            mse.push(qq * qq * bias2 + b);
        } else {
            mse.push(0.0);
        }
        // The extrapolation Xⱼ from rⱼ and rⱼ₊₁ (module doc): its squared bias from its change
        // to Xⱼ₊₁ (from above) or Xⱼ₋₁'s to it (from below), the noise of the change (the
        // model's) taken out; the smaller of the two (the one from above fails first, where rⱼ₊₂
        // is larger than the surface's features), but the one from below where the one from
        // above is far smaller (saturation). Its noise the model's.
        let noise = |j: usize| self.spread(self.radii[j], e);
        let bias_x = |j: usize| {
            let s: [f64; 4] = sums[j];
            let b2 = (s[2] / s[3] - (CHANGE_NOISE * noise(j)).powi(2)).max(0.0) / (self.q(j).powi(2) - 1.0).powi(2);
            if s[3] > 0.0 { b2 } else { f64::INFINITY }
        };
        let mse_x: Vec<f64> = (0..sums.len())
            .map(|j| {
                let below = if j > 0 { self.q(j - 1).powi(4) * bias_x(j - 1) } else { f64::INFINITY };
                let above = bias_x(j);
                let saturated = below.is_finite() && above < SATURATED * below;
                (if saturated { below } else { above.min(below) }) + (EXTRAPOLATED_NOISE * noise(j)).powi(2)
            })
            .collect();
        // The first minimum going up: past the surface's features the estimates stop changing
        // (a ball larger than a limb reads the limb), so later minima are the saturated bias.
        let first_min = |mse: &[f64], ok: &dyn Fn(usize) -> bool| {
            let known: Vec<usize> = (0..mse.len()).filter(|&s| ok(s) && mse[s].is_finite()).collect();
            known.windows(2).find(|w| mse[w[1]] >= mse[w[0]]).map(|w| w[0]).or(known.last().copied())
        };
        let plain = match (first_min(&mse, &has), bound) {
            (Some(f), Some(b)) => Some(f.min(b)),
            (f, b) => f.or(b).or_else(|| (0..m).find(|&s| has(s))),
        }?;
        // From the plain choice up: below it the noise, which extrapolating amplifies, is larger
        // than the plain choice's error (its noise 1.75 × 2.8 times the plain choice's).
        // A smooth surface at scale rⱼ (module doc): the extrapolation from below changed, its
        // noise taken out, at most as much as the estimate.
        let smooth = |j: usize| {
            j > 0 && {
                let s = sums[j - 1];
                s[3] > 0.0 && s[2] / s[3] - (CHANGE_NOISE * noise(j - 1)).powi(2) <= s[0] / s[1]
            }
        };
        // Never a flagged value for one that is not: both balls trusted, unless the plain choice's
        // is not (on the shared pig-nonmanifold, 8,182 of 8,642 vertices flagged without this
        // rule, 4,843 with the plain choice).
        let covered = |s: usize| records.record(v, s * ne + e)[11] as f64 >= COVERED;
        let trusted = |j: usize| !covered(plain) || (covered(j) && covered(j + 1));
        let x = first_min(&mse_x, &|j| j >= plain && smooth(j) && trusted(j) && has(j) && has(j + 1) && bound_x.is_some_and(|b| j <= b));
        Some(match x {
            Some(j) if mse_x[j] < mse[plain] => (j, true),
            _ => (plain, false),
        })
    }

    /// The 10th, 50th and 90th percentiles of the radius chosen for estimator slot `e` over
    /// the vertices with a choice (world units; NaN without any).
    pub fn chosen_radii(&self, e: usize) -> [f64; 3] {
        let mut count = vec![0usize; self.radii.len()];
        for c in self.chosen.iter().skip(e).step_by(self.slots.max(1)).filter(|&&c| c != u16::MAX) {
            count[(c & !EXTRAPOLATED) as usize] += 1;
        }
        let total: usize = count.iter().sum();
        [0.1, 0.5, 0.9].map(|q| {
            let rank = ((total as f64 - 1.0) * q).round() as usize;
            let mut seen = 0;
            count
                .iter()
                .position(|&c| {
                    seen += c;
                    seen > rank
                })
                .map_or(f64::NAN, |s| self.radii[s])
        })
    }

    /// The scale chosen for vertex `v` and estimator slot `e` (within a scale), and whether its
    /// estimate is extrapolated with the scale below; `None` where the vertex has a value at no
    /// radius.
    pub fn choose(&self, v: usize, e: usize) -> Option<(usize, bool)> {
        let s = self.chosen[v * self.slots + e];
        (s != u16::MAX).then_some(((s & !EXTRAPOLATED) as usize, s & EXTRAPOLATED != 0))
    }

    /// The record chosen for vertex `v` and estimator slot `e` (world units) and its radius:
    /// the record at the chosen scale, or where [`AutoScale::choose`] says it is extrapolated,
    /// k1 and k2 (and H, K) extrapolated from it and the scale below, the normal, fifth field
    /// and d1 the scale below's (measured on the torus at σ = 0.5% of the diagonal: d1 0.9–1.3°
    /// from the exact direction at the two scales below the largest, 3.1° at the largest), the
    /// cover the least and the other share the largest of the two; `None` as there.
    pub fn record(&self, records: &dyn Records, v: usize, e: usize) -> Option<([f64; RECORD], f64)> {
        let ne = records.estimators().len();
        let (s, extrapolated) = self.choose(v, e)?;
        let upper = records.record_f64(v, s * ne + e);
        if !extrapolated {
            return Some((upper, self.radii[s]));
        }
        let mut rec = records.record_f64(v, (s - 1) * ne + e);
        let [k1, k2] = self.extrapolated(s - 1, [rec[0], rec[1]], [upper[0], upper[1]]);
        let d1 = DVec3::new(rec[8], rec[9], rec[10]);
        // Past an umbilic the order can change: d1 is then the other direction.
        let (k1, k2, d1) = if k1 >= k2 { (k1, k2, d1) } else { (k2, k1, DVec3::new(rec[5], rec[6], rec[7]).cross(d1)) };
        rec[..4].copy_from_slice(&[k1, k2, 0.5 * (k1 + k2), k1 * k2]);
        rec[8..11].copy_from_slice(&d1.to_array());
        (rec[11], rec[12]) = (rec[11].min(upper[11]), rec[12].max(upper[12]));
        Some((rec, self.radii[s]))
    }
}

/// Lepski's walk over the estimates `k(j)` for j from `j0` below `m` with spreads `spread(j)`:
/// the last j whose estimate agreed with the one before (both of k1, k2 within [`GAMMA`]
/// spreads of their difference), stopping at `stop` disagreements in a row or a missing value;
/// `None` without a value at `j0`.
fn walk_from(j0: usize, m: usize, k: impl Fn(usize) -> Option<[f64; 2]>, spread: impl Fn(usize) -> f64, stop: usize) -> Option<usize> {
    let mut prev = k(j0)?;
    let (mut chosen, mut strikes) = (j0, 0);
    for j in j0 + 1..m {
        let Some(cur) = k(j) else { break };
        let t = GAMMA * (spread(j).powi(2) + spread(j - 1).powi(2)).sqrt();
        if (cur[0] - prev[0]).abs() > t || (cur[1] - prev[1]).abs() > t {
            strikes += 1;
            if strikes == stop {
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

    /// The chosen record and radius of estimator slot `e` at vertex `v` (world units; NaN
    /// without a choice).
    fn chosen(&self, v: usize, e: usize) -> [f64; RECORD + 1] {
        let mut o = [f64::NAN; RECORD + 1];
        if let Some((rec, r)) = self.auto.record(self.records, v, e) {
            o[..RECORD].copy_from_slice(&rec);
            o[RECORD] = r;
        }
        o
    }
}

impl VertexValues for AutoValues<'_> {
    fn names(&self) -> &[String] {
        &self.names
    }
    fn values(&self, v: usize, out: &mut [f32]) {
        let (rec, auto) = out.split_at_mut(self.cols.names().len());
        self.cols.values(v, rec);
        // The f64 record narrowed: the bits of the f32 one where nothing is extrapolated.
        for (e, o) in auto.chunks_exact_mut(RECORD + 1).enumerate() {
            for (o, w) in o.iter_mut().zip(self.chosen(v, e)) {
                *o = w as f32;
            }
        }
    }
    fn values_f64(&self, v: usize, out: &mut [f64]) {
        let (rec, auto) = out.split_at_mut(self.cols.names().len());
        self.cols.values_f64(v, rec);
        for (e, o) in auto.chunks_exact_mut(RECORD + 1).enumerate() {
            o.copy_from_slice(&self.chosen(v, e));
        }
    }
    fn needs_double(&self) -> bool {
        self.cols.needs_double()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::estimate::Estimator;
    use crate::mesh::shapes::SplitMix;
    use crate::store::{ResultStore, Units};

    /// Records on a flat patch whose estimates at radius r are k + b(r) + noise·s₀/r³ (k1 and
    /// k2 alike, independent per vertex, correlated 0.7 from one radius to the next), with the
    /// offsets of noise σ such that the model's spread is s₀/r³; the chosen scales (and whether
    /// extrapolated), the RMS error of the chosen records, and every fixed rung's and every
    /// fixed extrapolation's.
    fn choose_on(bias: impl Fn(f64) -> f64, s0: f64) -> Outcome {
        const RHO: f64 = 0.7;
        let (side, k) = (120usize, 1.0);
        let radii: Vec<f64> = (0..9).map(|j| 0.02 * 2f64.sqrt().powi(j)).collect();
        let n = side * side;
        let positions: Vec<DVec3> = (0..n).map(|v| DVec3::new((v % side) as f64, (v / side) as f64, 0.0) / side as f64).collect();
        let area = 1.0 / n as f64;
        let sigma = s0 / (NOISE_GAIN * (area / std::f64::consts::PI).sqrt());
        let mut store = ResultStore::new(n, radii.len(), &[Estimator::BallSurface], Units::of_diagonal(1.0));
        let mut rng = SplitMix(7);
        for v in 0..n {
            // Nested balls share most of their disc: the noise of neighbouring radii correlated.
            let mut z = [rng.normal(), rng.normal()];
            for (s, &r) in radii.iter().enumerate() {
                let mut rec = [0.0; RECORD];
                for f in 0..2 {
                    z[f] = RHO * z[f] + (1.0 - RHO * RHO).sqrt() * rng.normal();
                    rec[f] = k + bias(r) + z[f] * s0 / r.powi(3);
                }
                rec[4] = sigma * rng.normal();
                rec[11] = 1.0;
                store.put_world(v as u32, s, &rec);
            }
        }
        let auto = AutoScale::new(&store, &radii, area, &positions);
        let chosen: Vec<(usize, bool)> = (0..n).map(|v| auto.choose(v, 0).expect("a value")).collect();
        let rms = |k12: &dyn Fn(usize) -> [f64; 2]| {
            let sq: f64 = (0..n).map(|v| k12(v).iter().map(|x| (x - k).powi(2)).sum::<f64>()).sum();
            (sq / (2 * n) as f64).sqrt()
        };
        let at = |v: usize, s: usize| {
            let r = store.record_f64(v, s);
            [r[0], r[1]]
        };
        let fixed = (0..radii.len()).map(|s| rms(&|v| at(v, s))).collect();
        let fixed_x = (0..radii.len() - 1).map(|j| rms(&|v| auto.extrapolated(j, at(v, j), at(v, j + 1)))).collect();
        let err = rms(&|v| {
            let r = auto.record(&store, v, 0).expect("a value").0;
            [r[0], r[1]]
        });
        Outcome { chosen, err, fixed, fixed_x }
    }

    /// What [`choose_on`] measured.
    struct Outcome {
        chosen: Vec<(usize, bool)>,
        err: f64,
        fixed: Vec<f64>,
        fixed_x: Vec<f64>,
    }

    /// The least of errors.
    fn least(errors: &[f64]) -> f64 {
        errors.iter().copied().fold(f64::INFINITY, f64::min)
    }

    /// With a bias growing as r² the choice is within 1.3× of the best fixed rung, with r⁴ as
    /// well within 1.4× (at the heavier noise the pooled error, which assumes r², stops a rung
    /// short: 1.19×, and one vertex's walk stops at the second rung: 1.35×); where the bias is
    /// r² alone the extrapolation removes it: nearly every vertex takes it (98.6% at the
    /// heavier noise), and the choice is better than any fixed rung.
    #[test]
    fn the_choice_has_the_least_error_of_the_rungs_and_their_extrapolations() {
        for (c, c4, s0) in [(2.0, 0.0, 2e-6), (0.5, 0.0, 2e-6), (2.0, 0.0, 2e-5), (2.0, 40.0, 2e-6), (2.0, 40.0, 2e-5)] {
            let Outcome { chosen, err, fixed, fixed_x } = choose_on(|r| c * r * r + c4 * r.powi(4), s0);
            let mut hist = std::collections::BTreeMap::new();
            for c in &chosen {
                *hist.entry(*c).or_insert(0) += 1;
            }
            let extrapolated = chosen.iter().filter(|c| c.1).count() as f64 / chosen.len() as f64;
            let case = format!("c {c}, c4 {c4}, s0 {s0}: {err}, chosen {hist:?}; fixed {fixed:?}, extrapolated {fixed_x:?}");
            // (A few vertices whose walk stops early, at much noisier radii, cost the rest.)
            assert!(err <= if c4 == 0.0 { 1.3 } else { 1.4 } * least(&fixed), "{case}");
            if c4 == 0.0 {
                assert!(extrapolated > 0.98 && err <= 0.8 * least(&fixed), "{case}");
            }
        }
    }

    /// The bias grows as r² up to r = 0.1, where a feature entering the ball adds 0.02 (too
    /// little, at these spreads, for the walk to stop), and past it the estimate stops changing
    /// (the ball reads the whole feature): the squared changes fall to zero there, and the
    /// choice stays at the first minimum, below the feature. (The least of them would be the
    /// largest radius, 3× the best error: measured with that rule.)
    #[test]
    fn a_feature_past_the_best_radius_does_not_draw_the_choice_up() {
        let (c, s0) = (2.0, 2e-6);
        let Outcome { chosen, err, fixed, .. } =
            choose_on(|r| c * r.min(0.1).powi(2) + 0.02 * (1.0 - (-(r - 0.1).max(0.0) / 0.02).exp()), s0);
        assert!(err <= 1.3 * least(&fixed), "{err} against the best fixed {} ({fixed:?})", least(&fixed));
        assert!(chosen.iter().all(|&(s, _)| s <= 4), "a radius past the feature: {:?}", chosen.iter().max());
    }
}
