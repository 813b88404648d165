//! Symmetric 3×3 eigen-decomposition by cyclic Jacobi rotations.
//!
//! Robust where closed forms are not: repeated eigenvalues (umbilics), nearly flat regions
//! with tiny eigenvalue gaps, and matrices already diagonal. Converges quadratically; the
//! result is orthonormal to rounding. The rotations start from a frame in which the matrix is
//! nearly block-diagonal, the eigenvector of its most isolated eigenvalue from the closed form
//! (Cardano's, whose eigenvalues are inaccurate only where two nearly coincide) and any two
//! directions across it: the rotations then converge in one or two sweeps rather than three or
//! four (the PCA of every vertex runs this).

use glam::{DMat3, DVec3};

/// Eigenvalues ascending and the matching unit eigenvectors (columns of an orthonormal basis).
pub fn sym_eigen(m: DMat3) -> ([f64; 3], [DVec3; 3]) {
    let mut a = [[0.0f64; 3]; 3];
    for (i, row) in a.iter_mut().enumerate() {
        for (j, x) in row.iter_mut().enumerate() {
            *x = 0.5 * (m.col(j)[i] + m.col(i)[j]);
        }
    }
    // The start frame, its vectors as the columns of v; a becomes vᵀ a v.
    let mut v = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0f64]];
    if let Some(n) = isolated_vector(&a) {
        let e1 = n.any_orthonormal_vector();
        let q = [e1, n.cross(e1), n];
        let am = DMat3::from_cols_array_2d(&a);
        let aq = q.map(|v| am * v);
        a = std::array::from_fn(|i| std::array::from_fn(|j| q[i].dot(aq[j])));
        v = std::array::from_fn(|r| std::array::from_fn(|c| q[c][r]));
    }
    for _sweep in 0..50 {
        let off = a[0][1] * a[0][1] + a[0][2] * a[0][2] + a[1][2] * a[1][2];
        let diag = a[0][0] * a[0][0] + a[1][1] * a[1][1] + a[2][2] * a[2][2];
        if off <= 1e-24 * diag || off == 0.0 {
            break;
        }
        for (p, q) in [(0, 1), (0, 2), (1, 2)] {
            if a[p][q] == 0.0 {
                continue;
            }
            let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
            // Small angles (the last sweeps): t = 1/(2θ) and c = 1 to rounding, without the
            // square roots.
            let (c, s) = if theta.abs() > 1e8 {
                (1.0, 0.5 / theta)
            } else {
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let t = if theta == 0.0 { 1.0 } else { t };
                let c = 1.0 / (t * t + 1.0).sqrt();
                (c, t * c)
            };
            for k in 0..3 {
                let (akp, akq) = (a[k][p], a[k][q]);
                a[k][p] = c * akp - s * akq;
                a[k][q] = s * akp + c * akq;
            }
            for k in 0..3 {
                let (apk, aqk) = (a[p][k], a[q][k]);
                a[p][k] = c * apk - s * aqk;
                a[q][k] = s * apk + c * aqk;
            }
            for row in &mut v {
                let (vp, vq) = (row[p], row[q]);
                row[p] = c * vp - s * vq;
                row[q] = s * vp + c * vq;
            }
        }
    }
    let mut idx = [0usize, 1, 2];
    idx.sort_by(|&i, &j| a[i][i].total_cmp(&a[j][j]));
    let vals = idx.map(|i| a[i][i]);
    let vecs = idx.map(|i| DVec3::new(v[0][i], v[1][i], v[2][i]).normalize());
    (vals, vecs)
}

/// The unit eigenvector of the eigenvalue of `a` farthest from the other two, by the closed
/// form and the cross product of two rows of a − λI; `None` unless its gap exceeds 1e-6 of the
/// spread (then the start frame gains nothing) and the rows are independent.
fn isolated_vector(a: &[[f64; 3]; 3]) -> Option<DVec3> {
    let p1 = a[0][1] * a[0][1] + a[0][2] * a[0][2] + a[1][2] * a[1][2];
    let q = (a[0][0] + a[1][1] + a[2][2]) / 3.0;
    let d = [a[0][0] - q, a[1][1] - q, a[2][2] - q];
    let p = ((d[0] * d[0] + d[1] * d[1] + d[2] * d[2] + 2.0 * p1) / 6.0).sqrt();
    if !(p.is_finite() && p > 0.0) {
        return None;
    }
    // det((a − qI)/p) / 2 = cos 3φ.
    let b = |i: usize, j: usize| if i == j { d[i] / p } else { a[i][j] / p };
    let det = b(0, 0) * (b(1, 1) * b(2, 2) - b(1, 2) * b(1, 2)) - b(0, 1) * (b(0, 1) * b(2, 2) - b(1, 2) * b(0, 2))
        + b(0, 2) * (b(0, 1) * b(1, 2) - b(1, 1) * b(0, 2));
    let phi = (det / 2.0).clamp(-1.0, 1.0).acos() / 3.0;
    // cos(φ + 2π/3) = −(cos φ + √3 sin φ)/2, with sin φ ≥ 0 for φ in [0, π/3].
    let (s, c) = phi.sin_cos();
    let hi = q + 2.0 * p * c;
    let lo = q - p * (c + 3f64.sqrt() * s);
    let mid = 3.0 * q - hi - lo;
    let lambda = if hi - mid >= mid - lo { hi } else { lo };
    if (hi - mid).max(mid - lo) <= 1e-6 * (hi - lo) {
        return None;
    }
    let row = |i: usize| {
        let mut r = DVec3::from_array(a[i]);
        r[i] -= lambda;
        r
    };
    let (r0, r1, r2) = (row(0), row(1), row(2));
    let crosses = [r0.cross(r1), r0.cross(r2), r1.cross(r2)];
    let best = crosses.into_iter().max_by(|x, y| x.length_squared().total_cmp(&y.length_squared()))?;
    (best.length_squared() > 0.0 && best.is_finite()).then(|| best.normalize())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::shapes::SplitMix;

    #[test]
    fn random_and_degenerate_matrices() {
        let mut rng = SplitMix(7);
        for case in 0..2000 {
            // Random rotation from a random unit quaternion; eigenvalues with forced repeats.
            let q = glam::DQuat::from_xyzw(rng.normal(), rng.normal(), rng.normal(), rng.normal()).normalize();
            let r = DMat3::from_quat(q);
            let mut ev = [rng.normal(), rng.normal(), rng.normal()];
            match case % 4 {
                1 => ev[1] = ev[0],
                2 => ev = [ev[0]; 3],
                3 => ev[2] = ev[1] * (1.0 + 1e-12),
                _ => {}
            }
            let m = r * DMat3::from_diagonal(DVec3::from(ev)) * r.transpose();
            let (vals, vecs) = sym_eigen(m);
            let mut sorted = ev;
            sorted.sort_by(f64::total_cmp);
            for k in 0..3 {
                assert!((vals[k] - sorted[k]).abs() < 1e-12 * (1.0 + sorted[2].abs()), "{case}: {vals:?} vs {sorted:?}");
                let res = m * vecs[k] - vecs[k] * vals[k];
                assert!(res.length() < 1e-11 * (1.0 + sorted[2].abs()), "{case}: residual {res:?}");
                for j in 0..k {
                    assert!(vecs[k].dot(vecs[j]).abs() < 1e-10);
                }
            }
        }
    }
}
