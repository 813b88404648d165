//! Exact moments of the ball cut by the anisotropic control solid of the `columns` integrator:
//! C = {x : k1 x₁² + k2 x₂² + H x₃² + 2 x₃ ≤ 0} in the frame (d1, d2, n) at p, H = (k1 + k2)/2,
//! the quadric through p tangent to the plane n·x = 0 with principal curvatures k1 and k2 there.
//! For k1 = k2 = κ it is the ball of radius 1/κ (the lens of `columns::control_exact`).
//!
//! Inside the unit ball (|k1|, |k2| ≤ 1) C is the solid below the one sheet
//! x₃ = f(x₁, x₂) = −κρ² / (1 + √(1 − Hκρ²)), with κ = k1 cos²θ + k2 sin²θ in polar coordinates
//! (its other sheet lies beyond the ball). Its moments V, ∫x₃, ∫x₃², ∫x₁², ∫x₂² (the others
//! vanish by symmetry) have no closed form; they are tabulated, minus the lens at κ = H (which
//! they equal on the diagonal), over (k1 r, k2 r) ∈ [−1, 1]² at steps of 1/20 and interpolated
//! bicubically. The table (`quadric_table.rs`) is computed by Gauss–Legendre quadrature in θ
//! and in φ = asin ρ, split where the sheet leaves the ball's chord and where κ changes sign, so
//! that each piece is smooth (`quadrature`); it is stored rather than built at each run (30 ms
//! of one core), and a test checks it against the quadrature. To write it again:
//! `cargo test --release --lib write_the_quadric_table -- --ignored`.

use super::Moments;
use glam::DVec3;
use std::f64::consts::PI;

/// Table steps per unit of k·r.
const STEPS: usize = 20;
/// Table points along each axis, k·r from −1 to 1.
const N: usize = 2 * STEPS + 1;

/// Moments of the unit ball cut by C, in C's frame: V, ∫x₃, ∫x₃², ∫x₁², ∫x₂².
type Local = [f64; 5];

/// The lens (k1 = k2 = κ) in its frame, unit ball: see `columns::control_exact`.
fn lens(kappa: f64) -> Local {
    let m = super::columns::control_exact(1.0, DVec3::Z, kappa);
    [m.v, m.m1[2], m.m2[2], m.m2[0], m.m2[1]]
}

/// Gauss–Legendre nodes and weights on [−1, 1] (Newton on the Legendre recurrence).
pub(crate) fn gauss_legendre(n: usize) -> Vec<(f64, f64)> {
    (0..n)
        .map(|i| {
            let mut x = (PI * (i as f64 + 0.75) / (n as f64 + 0.5)).cos();
            let mut dp = 1.0;
            for _ in 0..100 {
                let (mut p0, mut p1) = (1.0, x);
                for k in 2..=n {
                    let k = k as f64;
                    (p0, p1) = (p1, ((2.0 * k - 1.0) * x * p1 - (k - 1.0) * p0) / k);
                }
                dp = n as f64 * (x * p1 - p0) / (x * x - 1.0);
                let dx = p1 / dp;
                x -= dx;
                if dx.abs() < 1e-16 {
                    break;
                }
            }
            (x, 2.0 / ((1.0 - x * x) * dp * dp))
        })
        .collect()
}

/// `f` integrated over [a, b] with the rule `gl`.
#[cfg(test)]
fn integrate(gl: &[(f64, f64)], a: f64, b: f64, mut f: impl FnMut(f64) -> Local) -> Local {
    let (m, h) = ((a + b) / 2.0, (b - a) / 2.0);
    let mut s = [0.0; 5];
    for &(x, w) in gl {
        let v = f(m + h * x);
        for k in 0..5 {
            s[k] += w * h * v[k];
        }
    }
    s
}

/// The moments of the unit ball cut by C, by quadrature.
#[cfg(test)]
fn quadrature(k1: f64, k2: f64, gl: &[(f64, f64)]) -> Local {
    let h = (k1 + k2) / 2.0;
    // Over a quarter of the disc (C is symmetric in x₁ and in x₂), split where κ(θ) = 0.
    let mut cuts = vec![0.0, PI / 2.0];
    if k1 * k2 < 0.0 {
        cuts.insert(1, (-k1 / k2).sqrt().atan());
    }
    let mut total = [0.0; 5];
    for piece in cuts.windows(2) {
        let part = integrate(gl, piece[0], piece[1], |th| {
            let (c2, s2) = (th.cos().powi(2), th.sin().powi(2));
            let kappa = k1 * c2 + k2 * s2;
            // The sheet's height over the column at ρ = sin φ, where the chord is ±cos φ.
            let f = |rho: f64| {
                let q = kappa * rho * rho;
                -q / (1.0 + (1.0 - h * q).max(0.0).sqrt())
            };
            // φ* where the sheet leaves the chord, cos φ* = |z*|: on the unit sphere ρ² = 1 − z²
            // turns the quadric into (H − κ)z² + 2z + κ = 0, whose root inside the ball is
            // z* = −κ / (1 + √(1 − κ(H − κ))) (κ(H − κ) ≤ ¼ for |k| ≤ 1).
            let exit = (kappa / (1.0 + (1.0 - kappa * (h - kappa)).sqrt())).abs().min(1.0).acos();
            // Inside: the chord from −w to the sheet, then (past φ*) empty for κ > 0 or the
            // whole chord for κ < 0. Per column: length, ∫z, ∫z², each × ρ dρ = sin φ cos φ dφ.
            let column = |phi: f64, top: Option<f64>| {
                let (rho, w) = (phi.sin(), phi.cos());
                let t = top.unwrap_or(w);
                let (len, z, zz) = (t + w, (t * t - w * w) / 2.0, (t * t * t + w * w * w) / 3.0);
                let a = rho * w;
                [a * len, a * z, a * zz, a * len * rho * rho * c2, a * len * rho * rho * s2]
            };
            let mut s = integrate(gl, 0.0, exit, |phi| column(phi, Some(f(phi.sin()))));
            if kappa < 0.0 {
                let tail = integrate(gl, exit, PI / 2.0, |phi| column(phi, None));
                for k in 0..5 {
                    s[k] += tail[k];
                }
            }
            s
        });
        for k in 0..5 {
            total[k] += 4.0 * part[k];
        }
    }
    total
}

/// The table of the quadric's moments minus the lens's at κ = H, unit ball, by quadrature:
/// row-major over (k1 r, k2 r) from −1 to 1 in steps of 1/[`STEPS`].
#[cfg(test)]
fn computed_table() -> Vec<Local> {
    use rayon::prelude::*;
    let gl = gauss_legendre(24);
    (0..N * N)
        .into_par_iter()
        .map(|ij| {
            let (k1, k2) = ((ij / N) as f64 / STEPS as f64 - 1.0, (ij % N) as f64 / STEPS as f64 - 1.0);
            let (q, l) = (quadrature(k1, k2, &gl), lens((k1 + k2) / 2.0));
            std::array::from_fn(|k| q[k] - l[k])
        })
        .collect()
}

/// The stored table (`computed_table`, by quadrature).
fn table() -> &'static [Local; N * N] {
    &super::quadric_table::TABLE
}

/// Catmull–Rom weights at t ∈ [0, 1] for the points −1, 0, 1, 2.
fn catmull_rom(t: f64) -> [f64; 4] {
    let (t2, t3) = (t * t, t * t * t);
    [(-t3 + 2.0 * t2 - t) / 2.0, (3.0 * t3 - 5.0 * t2 + 2.0) / 2.0, (-3.0 * t3 + 4.0 * t2 + t) / 2.0, (t3 - t2) / 2.0]
}

/// The unit ball's moments cut by C at (k1, k2) (k·r, clamped to [−1, 1]), in C's frame.
fn local(k1: f64, k2: f64) -> Local {
    let t = table();
    // Per axis: the first of the four table points and their weights. Beyond the table's ends
    // the missing point is extrapolated quadratically, 3p₀ − 3p₁ + p₂, which folds into the
    // weights of the points inside.
    let at = |k: f64| -> (usize, [f64; 4]) {
        let u = (k.clamp(-1.0, 1.0) + 1.0) * STEPS as f64;
        let i = (u.floor() as usize).min(N - 2);
        let w = catmull_rom(u - i as f64);
        match i {
            0 => (0, [w[1] + 3.0 * w[0], w[2] - 3.0 * w[0], w[3] + w[0], 0.0]),
            i if i == N - 2 => (N - 4, [0.0, w[0] + w[3], w[1] - 3.0 * w[3], w[2] + 3.0 * w[3]]),
            i => (i - 1, w),
        }
    };
    let ((i, wi), (j, wj)) = (at(k1), at(k2));
    let mut s = [0.0; 5];
    for (a, wa) in wi.iter().enumerate() {
        let row = &t[(i + a) * N + j..(i + a) * N + j + 4];
        for (v, wb) in row.iter().zip(wj) {
            let w = wa * wb;
            for k in 0..5 {
                s[k] += w * v[k];
            }
        }
    }
    let l = lens((k1.clamp(-1.0, 1.0) + k2.clamp(-1.0, 1.0)) / 2.0);
    std::array::from_fn(|k| s[k] + l[k])
}

/// Exact moments of B(r, p) ∩ C about p in the grid frame, for C's frame (d1, d2, n)
/// (orthonormal) and curvatures k1, k2 (grid units, |k|·r ≤ 1).
pub fn exact(r: f64, n: DVec3, d1: DVec3, d2: DVec3, k1: f64, k2: f64) -> Moments {
    let [v, mz, mzz, mxx, myy] = local(k1 * r, k2 * r);
    let (r3, r4, r5) = (r.powi(3), r.powi(4), r.powi(5));
    let m = |a: usize, b: usize| r5 * (mxx * d1[a] * d1[b] + myy * d2[a] * d2[b] + mzz * n[a] * n[b]);
    Moments { v: r3 * v, m1: (n * (r4 * mz)).to_array(), m2: [m(0, 0), m(1, 1), m(2, 2), m(0, 1), m(0, 2), m(1, 2)] }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The stored table is the quadrature's (to 1e-14; the quadrature's sines and cosines may
    /// round differently on another system's math library).
    #[test]
    fn the_stored_table_is_the_quadrature() {
        let worst = computed_table().iter().zip(table()).flat_map(|(a, b)| (0..5).map(move |k| (a[k] - b[k]).abs())).fold(0.0, f64::max);
        assert!(worst < 1e-14, "worst {worst:e}");
    }

    /// Writes `quadric_table.rs` from [`computed_table`] (run by hand, see the module doc).
    #[test]
    #[ignore]
    fn write_the_quadric_table() {
        use std::fmt::Write;
        let mut s = String::from(
            "//! The table of `quadric`: the moments V, ∫x₃, ∫x₃², ∫x₁², ∫x₂² of the unit ball cut by the\n\
             //! quadric control minus the lens's at κ = H, row-major over (k1 r, k2 r) from −1 to 1 in\n\
             //! steps of 1/20. Written by `cargo test --release --lib write_the_quadric_table -- --ignored`.\n\n\
             /// See the module doc.\n\
             pub(super) static TABLE: [[f64; 5]; 41 * 41] = [\n",
        );
        for row in computed_table() {
            writeln!(s, "    [{:?}, {:?}, {:?}, {:?}, {:?}],", row[0], row[1], row[2], row[3], row[4]).unwrap();
        }
        s.push_str("];\n");
        std::fs::write(concat!(env!("CARGO_MANIFEST_DIR"), "/src/integrate/quadric_table.rs"), s).unwrap();
    }

    /// On the diagonal the quadric is the lens, whose moments are closed-form: the quadrature
    /// meets them to 1e-12.
    #[test]
    fn quadrature_is_the_lens_on_the_diagonal() {
        let gl = gauss_legendre(24);
        for k in [-1.0, -0.6, -0.05, 0.0, 0.3, 0.95, 1.0] {
            let (q, l) = (quadrature(k, k, &gl), lens(k));
            for i in 0..5 {
                assert!((q[i] - l[i]).abs() < 1e-12, "k {k}, moment {i}: {} vs {}", q[i], l[i]);
            }
        }
    }

    /// Between the table's points the interpolation meets the quadrature to 1e-6 (the unit
    /// ball's volume is 4.19; about 3e-8 inside, 6e-7 at the corner (−0.99, 0.99)), and x₁ ↔ x₂
    /// swap with k1 ↔ k2.
    #[test]
    fn table_interpolates_the_quadrature() {
        let gl = gauss_legendre(24);
        let mut worst: f64 = 0.0;
        for (k1, k2) in [(0.33, -0.71), (0.97, 0.12), (-0.49, -0.88), (0.61, -0.61), (0.014, 0.026), (-0.99, 0.99), (0.5, 0.25)] {
            let (q, t) = (quadrature(k1, k2, &gl), local(k1, k2));
            for i in 0..5 {
                worst = worst.max((q[i] - t[i]).abs());
            }
            let s = local(k2, k1);
            assert!((s[3] - t[4]).abs() < 1e-12 && (s[0] - t[0]).abs() < 1e-12, "({k1}, {k2})");
        }
        assert!(worst < 1e-6, "worst {worst:e}");
    }

    /// The moments match a direct sum over a fine grid of cells of the unit ball.
    #[test]
    fn quadrature_matches_a_cell_sum() {
        let (k1, k2) = (0.8, -0.4);
        let h = (k1 + k2) / 2.0;
        let n = 200;
        let mut s = [0.0; 5];
        let d = 2.0 / n as f64;
        for i in 0..n {
            for j in 0..n {
                for k in 0..n {
                    let x = DVec3::new(-1.0 + (i as f64 + 0.5) * d, -1.0 + (j as f64 + 0.5) * d, -1.0 + (k as f64 + 0.5) * d);
                    if x.length_squared() <= 1.0 && k1 * x.x * x.x + k2 * x.y * x.y + h * x.z * x.z + 2.0 * x.z <= 0.0 {
                        for (m, v) in s.iter_mut().zip([1.0, x.z, x.z * x.z, x.x * x.x, x.y * x.y]) {
                            *m += v * d * d * d;
                        }
                    }
                }
            }
        }
        let q = quadrature(k1, k2, &gauss_legendre(24));
        for i in 0..5 {
            assert!((q[i] - s[i]).abs() < 2e-3, "moment {i}: {} vs {}", q[i], s[i]);
        }
    }
}
