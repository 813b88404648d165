//! Robustness under scanner noise (Section 3.3, after Yang et al.): on a sphere and a torus with
//! normal noise of σ = 0.5% and 2% of the bounding-box diagonal, the RMS error of the four
//! estimators at three radii, against the exact curvature of the clean surface at each vertex.
//! Evaluated at the noisy vertices themselves, as a user would.
//!
//! The table printed by this test (measured, RMS of k1 and k2 together, % of max|k|) is in the
//! docs/method.md. The asserted ordering, at every radius and noise level, with the margins measured
//! (smallest ratios in brackets): patch > 1.5 × max(ball, sphere) [2.0], patch > 1.25 × curve
//! [1.35], curve > 1.2 × sphere [1.47], sphere < ball [0.85]; and our offset-robust ball (not
//! in the paper, see `estimate`) beats them all: ballrobust < 0.6 × ball [0.51] and
//! < 0.85 × sphere [0.74].
use super::util::subset;
use iicurv::estimate::Estimator;
use iicurv::integrate::Integrator;
use iicurv::job::{self, JobConfig};
use iicurv::mesh::shapes::Shape;

const ESTIMATORS: [Estimator; 5] = [Estimator::Ball, Estimator::Sphere, Estimator::Patch, Estimator::Curve, Estimator::BallRobust];

/// RMS error (k1 and k2 pooled, relative to max|k|) of each estimator.
fn errors(shape: &Shape, sigma_frac: f64, r: f64) -> [f64; 5] {
    let clean = shape.mesh(0.02);
    let noisy = clean.with_normal_noise(sigma_frac * clean.bbox_diagonal(), 17);
    let eval = subset(&clean, 1500.0 / clean.positions.len() as f64, 4);
    let mut cfg = JobConfig::ball(vec![r], 16.0, Integrator::Columns, 192);
    cfg.estimators = ESTIMATORS.to_vec();
    let store = job::run_at(&noisy, &cfg, &eval, &|_, _, _| {}).0;
    std::array::from_fn(|e| {
        let (mut sum, mut kmax, mut n) = (0.0, 0.0f64, 0);
        for (v, p) in clean.positions.iter().enumerate() {
            let rec = store.get(v, e);
            if !eval[v] {
                continue;
            }
            let (k1, k2, _) = shape.exact(*p, 0.0).unwrap();
            kmax = kmax.max(k1.abs()).max(k2.abs());
            // A vertex without a value counts as an error of max|k|.
            let (a, b) = if rec[0].is_nan() { (k1 + kmax, k2 + kmax) } else { (rec[0] as f64, rec[1] as f64) };
            sum += (a - k1).powi(2) + (b - k2).powi(2);
            n += 2;
        }
        (sum / n as f64).sqrt() / kmax
    })
}

#[test]
fn patch_is_the_most_noise_sensitive() {
    for (shape, radii) in [(Shape::Sphere { radius: 1.0 }, [0.2, 0.35, 0.5]), (Shape::Torus { major: 1.0, minor: 0.4 }, [0.1, 0.15, 0.2])] {
        for sigma in [0.005, 0.02] {
            for r in radii {
                let [ball, sphere, patch, curve, robust] = errors(&shape, sigma, r);
                eprintln!(
                    "| {shape:?} | σ {:.1}% | r {r} | ball {:.2}% | sphere {:.2}% | patch {:.2}% | curve {:.2}% | ballrobust {:.2}% |",
                    100.0 * sigma,
                    100.0 * ball,
                    100.0 * sphere,
                    100.0 * patch,
                    100.0 * curve,
                    100.0 * robust
                );
                let row = format!("{shape:?} σ {sigma} r {r}: ball {ball} sphere {sphere} patch {patch} curve {curve} ballrobust {robust}");
                assert!(patch > 1.5 * ball.max(sphere), "patch must be the most sensitive: {row}");
                assert!(patch > 1.25 * curve, "patch must be worse than the curve: {row}");
                assert!(curve > 1.2 * sphere, "the curve must be worse than the sphere: {row}");
                assert!(sphere < ball, "the sphere must be better than the ball: {row}");
                assert!(robust < 0.6 * ball && robust < 0.85 * sphere, "the offset-robust ball must beat the others: {row}");
            }
        }
    }
}

/// The ball on the surface seen at scale r (`ball-surface`) under noise, on the issue's
/// 50k-triangle shapes (edge 0.024), at the noisy vertices: it leads the offset-robust ball by
/// more than 2×, and its fifth field denoises, the vertex moved by −offset·n lying closer to the
/// clean surface (RMS distance measured 1.7e-2 → 9.6e-4 on the sphere at σ 0.5%, 8.1e-2 → 1.3e-2 on
/// the torus at σ 2%). Measured RMS k1/k2 (% of max|k|), ball / ballrobust / ballsurface: sphere
/// σ 0.5% r 0.4 29.8 / 7.9 / 2.92, sphere σ 2% r 0.4 111 / 34 / 13.7, torus σ 0.5% r 0.3
/// 24.1 / 8.9 / 3.02 (3.77 with the sphere's inversion and the leading-order anisotropy; 2.98
/// while the model's table stopped at |H|r + |g|r = 1), torus σ 2% r 0.4 47.1 / 27.4 / 8.74
/// (10.3 then).
#[test]
fn ball_surface_leads_under_noise_and_denoises() {
    let ests = [Estimator::BallRobust, Estimator::BallSurface];
    let sphere = Shape::Sphere { radius: 1.0 };
    let torus = Shape::Torus { major: 1.0, minor: 0.4 };
    let distance = |shape: &Shape, p: glam::DVec3| match shape {
        Shape::Sphere { radius } => p.length() - radius,
        Shape::Torus { major, minor } => (glam::DVec2::new(p.x.hypot(p.y) - major, p.z)).length() - minor,
        _ => unreachable!(),
    };
    for (shape, sigma, r, bound) in
        [(&sphere, 0.005, 0.4, 0.04), (&sphere, 0.02, 0.4, 0.16), (&torus, 0.005, 0.3, 0.04), (&torus, 0.02, 0.4, 0.10)]
    {
        let clean = shape.mesh(0.024);
        let noisy = clean.with_normal_noise(sigma * clean.bbox_diagonal(), 17);
        let eval = subset(&clean, 3000.0 / clean.positions.len() as f64, 4);
        let mut cfg = JobConfig::ball(vec![r], 16.0, Integrator::Columns, 192);
        cfg.estimators = ests.to_vec();
        let store = job::run_at(&noisy, &cfg, &eval, &|_, _, _| {}).0;
        let [robust, surface] = [0, 1].map(|e| {
            let (e1, e2, count) =
                shape.rms_error(&clean.positions, |v| Some(store.get(v, e)).filter(|_| eval[v]).map(|r| (r[0] as f64, r[1] as f64)), 0.0);
            assert!(count > 2000 && !e1.is_nan() && !e2.is_nan(), "{shape:?}: {count} vertices");
            ((e1 * e1 + e2 * e2) / 2.0).sqrt()
        });
        let (mut before, mut after, mut n) = (0.0, 0.0, 0.0);
        for (v, p) in noisy.positions.iter().enumerate().filter(|&(v, _)| eval[v]) {
            let rec = store.get(v, 1);
            let moved = *p - rec[4] as f64 * glam::DVec3::new(rec[5] as f64, rec[6] as f64, rec[7] as f64);
            before += distance(shape, *p).powi(2);
            after += distance(shape, moved).powi(2);
            n += 1.0;
        }
        let (before, after) = ((before / n).sqrt(), (after / n).sqrt());
        eprintln!(
            "| {shape:?} | σ {:.1}% | r {r} | ballrobust {:.2}% | ballsurface {:.2}% | distance to the surface {before:.2e} → {after:.2e} |",
            100.0 * sigma,
            100.0 * robust,
            100.0 * surface
        );
        assert!(surface < 0.5 * robust && surface <= bound, "{shape:?} σ {sigma} r {r}: ballsurface {surface}, ballrobust {robust}");
        assert!(after < 0.25 * before, "{shape:?} σ {sigma}: the denoised vertices lie {after} from the surface, the noisy ones {before}");
    }
}
