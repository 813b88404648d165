//! The derivative of the scale-r normal field (`normal-field`, beyond the paper): curvature
//! from how the ball's normal turns across the neighbourhood, for noisy scans.
//!
//! Every vertex first gets the normal of its ball N_b = B(r, p) ∩ D (eq. 3, Thm 3: the PCA
//! normal, read by the tile stage like `ball`'s record). The shape operator at p is then the
//! weighted least-squares fit of the normals' change over the surface within ρ = [`SPAN`]·r:
//! in p's tangent frame (t1, t2, n_p), with u_j = (t1, t2)ᵀ(q_j − p) and v_j = (t1, t2)ᵀn_j,
//!
//!   v_j ≈ c + S u_j,   weights w_j = 1 − |q_j − p|²/ρ²,
//!
//! and k1 ≥ k2, d1 are S's (symmetrized) eigenvalues and eigenvector. On a sphere n = (q − o)/R
//! is affine in q, so S = I/R exactly in any frame; on a cylinder likewise in the frame of n_p.
//! No model of the surface's higher-order terms enters (which is what `ball-surface`'s bias at
//! large r comes from), and the normal, a first moment, carries less noise than the second
//! moments of eq. 27: measured on 50k-triangle analytic shapes with noise of 2% of the diagonal
//! along the normal (`docs/method.md`), this estimator at its best radius is 1.4–2.3× more
//! accurate than `ball-surface` at its own on the ellipsoid, torus and genus-2 surface, 5.7× on
//! the sphere. It smooths more than `ball`: features thinner than ρ vanish, and on clean meshes
//! other than spheres `ball-surface` is the more accurate.
//!
//! **Samples.** The fit reads the cells of a global lattice of step ρ/[`CELLS`]: each cell's
//! vertices facing one of six sides (the normal's largest component and its sign) give one
//! sample, their mean position and mean normal, weighted by their number. On a dense mesh that
//! is far fewer samples than vertices within ρ, with every vertex in one, and the same whatever
//! the tiling; the mean normal is left unnormalized, which keeps the fit exact on spheres.
//! Only samples whose normal faces p's side count, so the other side of a thin wall is left
//! out: p's side is its ball's normal, or where that disagrees with nearly all the samples (a
//! vertex the noise moved far off, whose ball tilted), their mean.
//! The record's `cover` and `other` are the samples', weighted as in the fit: the share of the
//! fit's weight from balls that found the surface, flagged below 0.999 as a ball is.
//!
//! **The offset.** The fit describes a surface too: where the normals' tangential parts are
//! c + S·u, its height over p's tangent plane is f₀ − c·u − ½uᵀS·u, whose f₀ the samples'
//! heights give. The fifth field is the vertex's offset −f₀ outside it (the vertex moved by
//! −offset·n lies on it: a denoised position, 9× closer to the clean surface than the noisy
//! vertex on the torus at σ = 0.5% of the diagonal and r = 6 edges), and `--radius auto` reads
//! the scan's noise level from it as from `ball-surface`'s.

use super::ball::ball_curvature;
use super::{BallCurvature, Estimate, FifthField, Inputs};
use glam::{DMat3, DVec2, DVec3};
use rayon::prelude::*;
use rustc_hash::FxHashMap;

/// The fit's radius ρ in units of the ball's r: measured best among 1, √2 and 1.5 on the noisy
/// torus, ellipsoid and genus-2 surface (`docs/method.md`).
pub const SPAN: f64 = std::f64::consts::SQRT_2;
/// C of the automatic scale's noise model ([`Estimate::noise_gain`]): measured 0.75–1.3, set
/// wider for the walk (at 1.2 it stopped short of the largest radius on the noisy sphere of
/// `scripts/compare-peers`, 0.51% against 0.22%).
pub const NOISE_GAIN: f64 = 1.5;
/// Sample cells per ρ: measured on those shapes, 8 changed the RMS error by −0.03 to +0.07 (of
/// 2.4–8.8% of max|k|) at four times the samples; one vertex per cell instead of the cells'
/// means lost up to 0.3 even at 16.
pub const CELLS: f64 = 4.0;
/// Fewest samples a fit takes (a flat disc of radius ρ meets about π·[`CELLS`]² ≈ 50 cells; a
/// mesh with vertices ρ/1.5 apart puts about six in it).
const MIN_SAMPLES: f64 = 6.0;
/// Least spread of the samples a fit takes: the smaller eigenvalue of their weighted
/// covariance in units of ρ², 1/6 over a whole disc, near 0 along a line. Measured on the
/// shared meshes at r = 2%: 0.02 left 319 of armadillo's vertices without a value, 0.01 none.
const MIN_SPREAD: f64 = 0.01;

/// The `normal-field` estimator: the tile stage stores the ball's record at r, whose normal
/// [`fit`] reads (`job` calls it once every tile is done).
pub struct NormalField;

impl Estimate for NormalField {
    fn prefix(&self) -> &'static str {
        "normalfield"
    }
    /// The vertex's offset δ outside the fitted surface, world units (module doc).
    fn fifth_field(&self) -> FifthField {
        FifthField { name: "offset", length_power: 1 }
    }
    /// The fit, against a whole `ball` run: 1.34× its time, the median of seven pairs on the
    /// 500k-triangle sphere at r/h = 16 (`docs/method.md`).
    fn extra_cost(&self) -> f64 {
        0.34
    }
    fn estimate(&self, inputs: &Inputs, h_world: f64) -> Option<BallCurvature> {
        ball_curvature(inputs.ball, inputs.ball_radius_vox, h_world)
    }
    /// Measured 0.75–1.3 on noisy spheres (σ = 0.5% and 2% of the diagonal, r = 0.2–0.4):
    /// the normals, first moments averaged again over ρ, carry a sixth of `ball-surface`'s
    /// noise.
    fn noise_gain(&self) -> f64 {
        NOISE_GAIN
    }
    fn derived(&self) -> bool {
        true
    }
}

/// A vertex's ball at r, as the tile stage recorded it: the unit normal and the ball's `cover`
/// and `other`.
#[derive(Clone, Copy, Debug)]
pub struct Sample {
    /// Outward unit normal.
    pub normal: DVec3,
    /// The ball's cover and other-sheet shares.
    pub reliability: [f64; 2],
}

/// Vertices of one sample cell: sums, or with [`Cell::mean`] means, of their positions, normals
/// and reliabilities, and their number; and the sum of their squared distances from the cell's
/// corner, or their mean squared distance from their mean position (their scatter).
#[derive(Clone, Copy, Debug, Default)]
struct Cell {
    q: DVec3,
    n: DVec3,
    reliability: [f64; 2],
    count: f64,
    scatter: f64,
}

impl Cell {
    fn add(&mut self, o: &Cell) {
        self.q += o.q;
        self.n += o.n;
        self.reliability = [self.reliability[0] + o.reliability[0], self.reliability[1] + o.reliability[1]];
        self.count += o.count;
        self.scatter += o.scatter;
    }

    /// The means, weighted by the count, of the sums of the cell with `corner`. The mean normal
    /// is not normalized: on a sphere it is the normal's affine function at the mean position,
    /// so the fit stays exact.
    fn mean(&self, corner: DVec3) -> Cell {
        let k = 1.0 / self.count;
        let q = self.q * k;
        let scatter = (self.scatter * k - (q - corner).length_squared()).max(0.0);
        Cell { q, n: self.n * k, reliability: self.reliability.map(|x| x * k), count: self.count, scatter }
    }
}

/// A sample cell: its lattice cell and the side its vertices face ([`side`]).
type CellKey = ([i64; 3], u8);

/// Which of six sides a normal faces: its largest component's axis and sign.
fn side(n: DVec3) -> u8 {
    let a = n.abs();
    let axis = if a.x >= a.y && a.x >= a.z {
        0
    } else if a.y >= a.z {
        1
    } else {
        2
    };
    2 * axis + (n[axis as usize] < 0.0) as u8
}

/// Vertices per chunk of the cells' sums.
const CHUNK: usize = 1 << 14;

/// The fitted curvature and the reliability of its samples.
#[derive(Clone, Copy, Debug)]
pub struct Fitted {
    /// k1 ≥ k2, the normal (p's ball normal, or its samples' where that disagrees with them),
    /// d1 and, as the fifth field, the vertex's offset outside the fitted surface, world units.
    pub curvature: BallCurvature,
    /// The samples' cover and other-sheet share, weighted as in the fit.
    pub reliability: [f64; 2],
}

/// The shape operator at every vertex from the ball normals `sample(v)` (world units; `None`
/// where the vertex has none) of the samples within ρ = [`SPAN`]·`r`: `put(out[v], fit)`
/// receives each vertex's fit, or `None` where it has no normal or too few samples. Parallel
/// over vertices; the result does not depend on the thread count.
pub fn fit<T: Send>(
    positions: &[DVec3],
    r: f64,
    sample: impl Fn(usize) -> Option<Sample> + Sync,
    out: &mut [T],
    put: impl Fn(&mut T, Option<Fitted>) + Sync,
) {
    let rho = SPAN * r;
    let cell = |p: DVec3, step: f64| (p / step).floor().as_i64vec3().to_array();
    // Each sample cell's vertices with a normal, per side (the normal's largest component and its
    // sign, so the two walls of a thin one stay apart), summed in vertex order within chunks
    // of fixed size merged in order: the same bits whatever the thread count.
    let step = rho / CELLS;
    let corner = |key: [i64; 3]| DVec3::from(key.map(|x| x as f64)) * step;
    let n = positions.len();
    let parts: Vec<FxHashMap<CellKey, Cell>> = (0..n.div_ceil(CHUNK))
        .into_par_iter()
        .map(|c| {
            let mut m = FxHashMap::<CellKey, Cell>::default();
            for v in c * CHUNK..n.min((c + 1) * CHUNK) {
                if let Some(s) = sample(v) {
                    let (q, key) = (positions[v], cell(positions[v], step));
                    m.entry((key, side(s.normal))).or_default().add(&Cell {
                        q,
                        n: s.normal,
                        reliability: s.reliability,
                        count: 1.0,
                        scatter: (q - corner(key)).length_squared(),
                    });
                }
            }
            m
        })
        .collect();
    let mut cells = FxHashMap::<CellKey, Cell>::default();
    for part in parts {
        for (k, c) in part {
            cells.entry(k).or_default().add(&c);
        }
    }
    // The cells' means, bucketed by cells of side ρ, in a fixed order.
    let mut samples: Vec<([i64; 3], CellKey, Cell)> = cells
        .into_iter()
        .map(|(k, c)| {
            let m = c.mean(corner(k.0));
            (cell(m.q, rho), k, m)
        })
        .collect();
    samples.par_sort_unstable_by_key(|s| (s.0, s.1));
    let mut buckets = FxHashMap::<[i64; 3], (usize, usize)>::default();
    for (i, (k, ..)) in samples.iter().enumerate() {
        buckets.entry(*k).and_modify(|b| b.1 = i + 1).or_insert((i, i + 1));
    }
    let at: Vec<Cell> = samples.into_iter().map(|s| s.2).collect();
    out.par_iter_mut().enumerate().with_min_len(256).for_each(|(v, o)| {
        let f = sample(v).and_then(|s| {
            let p = positions[v];
            let b = cell(p, rho);
            let near: [&[Cell]; 27] = std::array::from_fn(|k| {
                let k = k as i64;
                let key = [b[0] + k % 3 - 1, b[1] + k / 3 % 3 - 1, b[2] + k / 9 - 1];
                let (lo, hi) = buckets.get(&key).copied().unwrap_or((0, 0));
                &at[lo..hi]
            });
            fit_at(p, s, rho, &near)
        });
        put(o, f);
    });
}

/// The fit at `p` (with its sample `s`) over the samples of `near` within `rho`. Its frame is
/// p's own ball normal, unless the samples facing that side carry less than a quarter of the
/// weight (an outlier of the noise, whose ball tilted away): then their weighted mean, where
/// they agree on one.
fn fit_at(p: DVec3, s: Sample, rho: f64, near: &[&[Cell]]) -> Option<Fitted> {
    let first = Sums::of(p, s.normal, rho, near);
    if first.m.x_axis.x >= 0.25 * first.all {
        first.solve(rho)
    } else if first.sum.length() >= 0.8 * first.all {
        Sums::of(p, first.sum.normalize(), rho, near).solve(rho)
    } else {
        None
    }
}

/// The fit's sums in the tangent frame of normal `n`: Σ w·a·aᵀ, Σ w·a·vᵀ with a = (1, u/ρ)
/// (scaled, so that the spread test is unitless), Σ w·h of the heights h = n·(q − p) and the
/// weighted scatter over the samples facing `n`, and the weight and weighted normal of all
/// samples within ρ.
struct Sums {
    n: DVec3,
    frame: (DVec3, DVec3),
    m: DMat3,
    b: [DVec3; 2],
    h: f64,
    scatter: f64,
    count: usize,
    reliability: [f64; 2],
    all: f64,
    sum: DVec3,
}

impl Sums {
    fn of(p: DVec3, n: DVec3, rho: f64, near: &[&[Cell]]) -> Sums {
        let (t1, t2) = n.any_orthonormal_pair();
        let mut o = Sums {
            n,
            frame: (t1, t2),
            m: DMat3::ZERO,
            b: [DVec3::ZERO; 2],
            h: 0.0,
            scatter: 0.0,
            count: 0,
            reliability: [0.0; 2],
            all: 0.0,
            sum: DVec3::ZERO,
        };
        for sj in near.iter().flat_map(|b| b.iter()) {
            let d = sj.q - p;
            let w = sj.count * (1.0 - d.length_squared() / (rho * rho));
            if w <= 0.0 {
                continue;
            }
            o.all += w;
            o.sum += w * sj.n;
            if sj.n.dot(n) <= 0.0 {
                continue;
            }
            let a = DVec3::new(1.0, d.dot(t1) / rho, d.dot(t2) / rho);
            let vj = DVec2::new(sj.n.dot(t1), sj.n.dot(t2));
            let wa = w * a;
            // The upper triangle only (the matrix is symmetric: `solve` mirrors it).
            o.m.x_axis += wa;
            o.m.y_axis.y += wa.y * a.y;
            o.m.z_axis.y += wa.y * a.z;
            o.m.z_axis.z += wa.z * a.z;
            o.b[0] += wa * vj.x;
            o.b[1] += wa * vj.y;
            o.h += w * d.dot(n);
            o.scatter += w * sj.scatter;
            o.count += 1;
            o.reliability = [o.reliability[0] + w * sj.reliability[0], o.reliability[1] + w * sj.reliability[1]];
        }
        o
    }

    /// The symmetrized shape operator's principal curvatures and d1, and the vertex's offset;
    /// `None` for too few samples or samples along a line.
    ///
    /// The offset is the heights': where the normals' tangential parts are v = c + S·u, the
    /// surface's height over the tangent plane is f(u) = f₀ − c·u − ½uᵀS·u (v = −∇f to first
    /// order), so f₀ is the weighted mean of h + c·u + ½uᵀS·u over the samples, and the vertex
    /// lies −f₀ outside the surface: moved by −offset·n it lies on it (a denoised position). A
    /// sample's height is its vertices' mean, whose ½uᵀS·u exceeds its mean position's by
    /// ½tr(S·Σ) (Σ: their tangential covariance, taken as half the cell's scatter on each axis;
    /// without it the offset read 2% more on a sphere, r = 0.2, R = 2).
    fn solve(&self, rho: f64) -> Option<Fitted> {
        let (mut m, (t1, t2)) = (self.m, self.frame);
        (m.y_axis.x, m.z_axis.x, m.y_axis.z) = (m.x_axis.y, m.x_axis.z, m.z_axis.y);
        // The samples' spread in the tangent plane: the weighted covariance of u/ρ, whose
        // smaller eigenvalue is 1/6 over a whole disc and falls to 0 where they lie along a line
        // (the vertices of a CAD mesh, on its edges).
        let sw = m.x_axis.x;
        let (mx, my) = (m.x_axis.y / sw, m.x_axis.z / sw);
        let (cxx, cyy, cxy) = (m.y_axis.y / sw - mx * mx, m.z_axis.z / sw - my * my, m.y_axis.z / sw - mx * my);
        let spread = 0.5 * (cxx + cyy) - (0.25 * (cxx - cyy) * (cxx - cyy) + cxy * cxy).sqrt();
        if (self.count as f64) < MIN_SAMPLES || spread.is_nan() || spread < MIN_SPREAD {
            return None;
        }
        let inv = m.inverse();
        // Rows 1 and 2 of the solution: ∂v/∂u, i.e. S (scaled by 1/ρ back to world units).
        let (x0, x1) = (inv * self.b[0], inv * self.b[1]);
        let (a, c, off) = (x0.y / rho, x1.z / rho, 0.5 * (x0.z + x1.y) / rho);
        // Σ w·(c·u + ½uᵀS·u) from the sums of a = (1, u/ρ).
        let tilt = x0.x * m.x_axis.y + x1.x * m.x_axis.z;
        let bend = 0.5 * (x0.y * m.y_axis.y + (x0.z + x1.y) * m.z_axis.y + x1.z * m.z_axis.z);
        let offset = -(self.h + rho * (tilt + bend) + 0.25 * (a + c) * self.scatter) / sw;
        let (mean, half) = (0.5 * (a + c), (0.25 * (a - c) * (a - c) + off * off).sqrt());
        let theta = 0.5 * (2.0 * off).atan2(a - c);
        let d1 = t1 * theta.cos() + t2 * theta.sin();
        let curvature = BallCurvature { k1: mean + half, k2: mean - half, h_ball: offset, normal: self.n, d1 };
        Some(Fitted { curvature, reliability: self.reliability.map(|x| x / sw) })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Points of a surface patch around `p0` (a grid in two tangent coordinates, mapped by
    /// `at`), with their exact normals.
    fn patch(at: impl Fn(f64, f64) -> (DVec3, DVec3), step: f64, n: i32) -> (Vec<DVec3>, Vec<DVec3>) {
        let (mut ps, mut ns) = (vec![], vec![]);
        for i in -n..=n {
            for j in -n..=n {
                let (p, nn) = at(i as f64 * step + 0.013 * j as f64 * step, j as f64 * step);
                ps.push(p);
                ns.push(nn);
            }
        }
        (ps, ns)
    }

    fn run(ps: &[DVec3], ns: &[DVec3], r: f64) -> Vec<Option<Fitted>> {
        let mut out = vec![None; ps.len()];
        fit(ps, r, |v| Some(Sample { normal: ns[v], reliability: [1.0, 0.0] }), &mut out, |o, f| *o = f);
        out
    }

    /// Exact on spheres and cylinders (the normal is affine in the position), whatever the
    /// samples' layout, and a plane reads zero; the centre moved off them along the normal by
    /// ±0.01 reads that as its offset outside the fitted surface (less the vertex's own share
    /// of its cell).
    #[test]
    fn exact_on_spheres_cylinders_and_planes() {
        let big = 2.0;
        let sphere = |u: f64, v: f64| {
            let n = DVec3::new((u / big).sin() * (v / big).cos(), (v / big).sin(), (u / big).cos() * (v / big).cos());
            (n * big, n)
        };
        let cylinder = |u: f64, v: f64| {
            (DVec3::new(big * (u / big).sin(), v, big * (u / big).cos()), DVec3::new((u / big).sin(), 0.0, (u / big).cos()))
        };
        let plane = |u: f64, v: f64| (DVec3::new(u, v, 0.3 * u), DVec3::new(-0.3, 0.0, 1.0).normalize());
        for (name, at, k, d1) in [
            ("sphere", &sphere as &dyn Fn(f64, f64) -> (DVec3, DVec3), (0.5, 0.5), None),
            ("cylinder", &cylinder, (0.5, 0.0), Some(DVec3::X)),
            ("plane", &plane, (0.0, 0.0), None),
        ] {
            let (ps, ns) = patch(at, 0.011, 40);
            let out = run(&ps, &ns, 0.2);
            // The centre, far from the patch's edge.
            let c = out[ps.len() / 2].expect("enough samples").curvature;
            assert!((c.k1 - k.0).abs() < 1e-9 && (c.k2 - k.1).abs() < 1e-9, "{name}: {c:?}");
            assert!((c.normal - ns[ps.len() / 2]).length() < 1e-12, "{name}: the vertex's normal");
            if let Some(d) = d1 {
                assert!(c.d1.dot(d).abs() > 1.0 - 1e-9, "{name}: d1 {}", c.d1);
            }
            for delta in [0.01, -0.01] {
                let (mut moved, centre) = (ps.clone(), ps.len() / 2);
                moved[centre] += delta * ns[centre];
                let offset = run(&moved, &ns, 0.2)[centre].expect("enough samples").curvature.h_ball;
                // (Measured within 2.8e-5; 2.1e-4 on the sphere without the cells' scatter.)
                assert!((offset - delta).abs() < 5e-5, "{name}: offset {offset} for {delta}");
            }
        }
    }

    /// The other side of a thin wall (normals facing away) is left out, and a vertex without
    /// enough samples gets no value.
    #[test]
    fn the_other_side_of_a_wall_is_left_out() {
        let (mut ps, mut ns) = patch(|u, v| (DVec3::new(u, v, 0.0), DVec3::Z), 0.01, 20);
        let (qs, ms) = patch(|u, v| (DVec3::new(u, v, -0.02 + 0.5 * u * u), DVec3::new(-u, 0.0, -1.0).normalize()), 0.01, 20);
        ps.extend(qs);
        ns.extend(ms);
        let out = run(&ps, &ns, 0.1);
        let c = out[20 * 41 + 20].expect("the top wall's centre").curvature;
        assert!(c.k1.abs() < 1e-9 && c.k2.abs() < 1e-9, "the top wall is flat: {c:?}");
        let lone = run(&[DVec3::ZERO, DVec3::X], &[DVec3::Z, DVec3::Z], 0.1);
        assert!(lone.iter().all(Option::is_none));
    }
}
