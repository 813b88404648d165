//! Symmetric 3×3 eigen-decomposition by cyclic Jacobi rotations.
//!
//! Robust where closed forms are not: repeated eigenvalues (umbilics), nearly flat regions
//! with tiny eigenvalue gaps, and matrices already diagonal. Converges quadratically; the
//! result is orthonormal to rounding.

use glam::{DMat3, DVec3};

/// Eigenvalues ascending and the matching unit eigenvectors (columns of an orthonormal basis).
pub fn sym_eigen(m: DMat3) -> ([f64; 3], [DVec3; 3]) {
    let mut a = [[0.0f64; 3]; 3];
    for (i, row) in a.iter_mut().enumerate() {
        for (j, x) in row.iter_mut().enumerate() {
            *x = 0.5 * (m.col(j)[i] + m.col(i)[j]);
        }
    }
    let mut v = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0f64]];
    for _sweep in 0..50 {
        let off = a[0][1] * a[0][1] + a[0][2] * a[0][2] + a[1][2] * a[1][2];
        let diag = a[0][0] * a[0][0] + a[1][1] * a[1][1] + a[2][2] * a[2][2];
        if off <= 1e-30 * diag || off == 0.0 {
            break;
        }
        for (p, q) in [(0, 1), (0, 2), (1, 2)] {
            if a[p][q] == 0.0 {
                continue;
            }
            let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
            let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
            let t = if theta == 0.0 { 1.0 } else { t };
            let c = 1.0 / (t * t + 1.0).sqrt();
            let s = t * c;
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
