//! The automatic scale (`--radius auto`, `iicurv::auto`): per vertex, a radius of the ladder
//! chosen from the data alone, against the best fixed radius of the same ladder picked by the
//! truth; the noise level it reads; and the command line's ranges and `_auto` columns.
use super::util::{iicurv, subset, write_mesh};
use iicurv::auto::AutoScale;
use iicurv::estimate::Estimator;
use iicurv::integrate::Integrator;
use iicurv::job::{self, JobConfig, params};
use iicurv::mesh::shapes::Shape;

/// RMS of k1 and k2 together (% of max|k|) of `k(v)` against the clean shape, over `eval`, and
/// how many of `eval`'s vertices have no value.
fn rms(shape: &Shape, clean: &iicurv::mesh::Mesh, eval: &[bool], k: impl Fn(usize) -> Option<(f64, f64)>) -> (f64, usize) {
    let (e1, e2, count) = shape.rms_error(&clean.positions, |v| if eval[v] { k(v) } else { None }, 0.0);
    (100.0 * ((e1 * e1 + e2 * e2) / 2.0).sqrt(), eval.iter().filter(|&&b| b).count() - count)
}

/// On the 50k-triangle shapes, `ball-surface` and `normal-field` over the default ladder
/// (1%..16% of the diagonal): the automatic choice is near the best fixed radius of the same
/// ladder (picked by the truth), and it reads the noise level. Measured here (auto / best fixed,
/// RMS %), `ball-surface`: sphere σ 0.5% 1.35 / 1.35, ellipsoid clean 0.07 / 0.07, torus σ 0.5%
/// 2.65 / 2.65, torus σ 2% 11.03 / 8.88 (1.24×; before the pooled error, the walk alone, 1.20×,
/// 5.0×, 1.92×, 1.25×); `normal-field`: 0.22 / 0.22, 0.10 / 0.10, 1.36 / 2.08 (0.66×: the
/// extrapolation to r → 0 from two radii; 1.00× without it), 5.65 / 4.72 (1.20×; 1.47×
/// without it: past 0.32, near the tube's radius 0.4, the bias grows faster than r²).
/// Where `ball-surface` misses, the walk's bound stops it: heavy noise is read low (0.055 for
/// 0.081), which narrows the walk's intervals.
#[test]
fn auto_scale_is_near_the_best_radius_and_reads_the_noise() {
    let (a, b) = params::AUTO_RANGE;
    for (shape, sigma, bounds) in [
        (Shape::Sphere { radius: 1.0 }, 0.005, [1.05, 1.05]),
        (Shape::Ellipsoid { a: 1.0, b: 0.7, c: 0.5 }, 0.0, [1.05, 1.05]),
        (Shape::Torus { major: 1.0, minor: 0.4 }, 0.005, [1.05, 0.75]),
        (Shape::Torus { major: 1.0, minor: 0.4 }, 0.02, [1.25, 1.25]),
    ] {
        let clean = shape.mesh(0.024);
        let diag = clean.bbox_diagonal();
        let mesh = if sigma > 0.0 { clean.with_normal_noise(sigma * diag, 17) } else { clean.clone() };
        let radii: Vec<f64> = params::ladder(a, b).unwrap().iter().map(|r| r.world(diag)).collect();
        let eval = subset(&clean, 3000.0 / clean.positions.len() as f64, 8);
        let mut cfg = JobConfig::ball(radii.clone(), 16.0, Integrator::Columns, 192);
        cfg.estimators = vec![Estimator::BallSurface, Estimator::NormalField];
        let store = job::run_at(&mesh, &cfg, &eval, &|_, _, _| {}).0;
        let area = mesh.view().area();
        let auto = AutoScale::new(&store, &radii, area / mesh.positions.len() as f64, &mesh.positions);
        for (e, bound) in bounds.into_iter().enumerate() {
            let at = |v: usize, s: usize| Some(store.get(v, s * 2 + e)).filter(|r| !r[0].is_nan()).map(|r| (r[0] as f64, r[1] as f64));
            // (A radius where vertices have no value is no candidate.)
            let fixed: Vec<f64> = (0..radii.len())
                .map(|s| match rms(&shape, &clean, &eval, |v| at(v, s)) {
                    (e, 0) => e,
                    _ => f64::INFINITY,
                })
                .collect();
            let best = fixed.iter().copied().fold(f64::INFINITY, f64::min);
            let chosen = |v: usize| auto.record(&store, v, e).map(|(r, _)| (r[0], r[1])).filter(|k| !k.0.is_nan());
            let (err, missing) = rms(&shape, &clean, &eval, chosen);
            let est = cfg.estimators[e];
            eprintln!(
                "{est} {shape:?} σ {sigma}: auto {err:.2}% against the best fixed {best:.2}% ({:.2}×); fixed {}; noise read {:.4} for {:.4}",
                err / best,
                fixed.iter().map(|e| format!("{e:.2}")).collect::<Vec<_>>().join(" "),
                auto.sigma,
                sigma * diag
            );
            assert!(err <= bound * best, "{est} {shape:?} σ {sigma}: auto {err} against the best {best}");
            assert!(sigma > 0.0 || err < [0.10, 0.11][e], "{est} {shape:?} clean: auto {err}%");
            assert_eq!(missing, 0, "{est} {shape:?} σ {sigma}: every evaluated vertex has a choice");
        }
        // The noise level read is near the one put in (heavy noise is read low: the surface
        // seen at the smaller radii follows part of it).
        assert!(
            (auto.sigma - sigma * diag).abs() <= 0.4 * sigma * diag + 1e-3 * diag,
            "{shape:?}: noise {} for {}",
            auto.sigma,
            sigma * diag
        );
    }
}

/// `--radius 4%..16%` is a ladder of five radii √2 apart with the chosen one written per vertex
/// as the `_auto` columns, the same as the library's `Curvature::radius_range`; a range with
/// fixed radii, or without an offset estimator, is refused.
#[test]
fn radius_ranges_on_the_command_line() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("s.ply");
    write_mesh(&Shape::Sphere { radius: 1.0 }.mesh(0.05).with_normal_noise(0.005, 3), &input, false);
    let out = dir.path().join("o.csv");
    let (_, err) = iicurv(&[&"curvature", &input, &"-o", &out, &"--radius", &"4%..16%", &"--progress", &"none", &"--summary", &"json"]);
    let text = std::fs::read_to_string(&out).unwrap();
    let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    assert!(header.contains(&"ballsurface_k1_r4") && !header.contains(&"ballsurface_k1_r5"), "five scales: {header:?}");
    let col = header.iter().position(|&h| h == "ballsurface_radius_auto").expect("the chosen radius");
    let k1 = header.iter().position(|&h| h == "ballsurface_k1_auto").unwrap();
    let diag = 2.0 * 3f64.sqrt() * 1.0;
    let ladder: Vec<f64> = (0..5).map(|i| 0.04 * 2f64.powf(i as f64 / 2.0)).collect();
    let mut chosen = Vec::new();
    for line in text.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        let r: f64 = f[col].parse().unwrap();
        assert!(ladder.iter().any(|&x| (r / (x * diag) - 1.0).abs() < 0.02), "radius {r} is not one of the ladder's");
        assert!((f[k1].parse::<f64>().unwrap() - 1.0).abs() < 0.2, "{line}");
        chosen.push(r);
    }
    // The summary's percentiles of the chosen radius are the columns'.
    chosen.sort_by(f64::total_cmp);
    let summary: serde_json::Value = serde_json::from_str(err.lines().last().unwrap()).unwrap();
    for (q, name) in [(0.1, "p10"), (0.5, "p50"), (0.9, "p90")] {
        let want = chosen[((chosen.len() - 1) as f64 * q).round() as usize];
        let got = summary["auto_radius"][name].as_f64().unwrap();
        assert!((got / want - 1.0).abs() < 1e-6, "{name}: summary {got}, columns {want}");
    }
    // The library's range gives the same choice and values as the command line's columns.
    let (mesh, _) = iicurv::read_mesh(&input).unwrap();
    let field = iicurv::Curvature::new(&mesh).radius_range(iicurv::Radius::Diag(0.04), iicurv::Radius::Diag(0.16)).unwrap().run().unwrap();
    for (v, line) in text.lines().skip(1).enumerate() {
        let f: Vec<&str> = line.split(',').collect();
        let (c, r) = field.get_auto(v, Estimator::BallSurface).expect("a value at every vertex");
        let (k, rr): (f64, f64) = (f[k1].parse().unwrap(), f[col].parse().unwrap());
        assert!((c.k1 - k).abs() <= 1e-6 * k.abs() && (r - rr).abs() <= 1e-6 * rr, "vertex {v}: library {} at {r}, CLI {k} at {rr}", c.k1);
    }
    assert!(field.get_auto(0, Estimator::Ball).is_none(), "an estimator not run has no value");
    for (radius, est, says) in
        [("1%,4%..16%", "ball-surface", "stands alone"), ("auto", "ball", "ball-surface"), ("4%..1%", "ball-surface", "larger")]
    {
        let o = std::process::Command::new(super::util::bin())
            .args([
                "curvature".as_ref(),
                input.as_os_str(),
                "-o".as_ref(),
                out.as_os_str(),
                "--radius".as_ref(),
                radius.as_ref(),
                "--estimator".as_ref(),
                est.as_ref(),
            ])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && err.contains(says), "--radius {radius} --estimator {est}: {err}");
    }
}

/// The noise model's spread C·σ·√(A/π)/r³ against the RMS error measured on noisy spheres, and
/// the noise level read from the offsets, for each estimator that gives them (its gain C is
/// its own): within 0.45–1.1× of it (the model errs wide, which widens the walk's intervals).
/// Measured: `ball-surface` 0.51–0.85×, `normal-field` 0.50–0.86× (at σ = 2% of the diagonal the
/// lower).
#[test]
fn the_noise_model_matches_the_measured_spread() {
    let shape = Shape::Sphere { radius: 1.0 };
    let clean = shape.mesh(0.024);
    let diag = clean.bbox_diagonal();
    let eval = subset(&clean, 3000.0 / clean.positions.len() as f64, 5);
    for est in [Estimator::BallSurface, Estimator::NormalField] {
        for sigma in [0.005, 0.02] {
            let mesh = clean.with_normal_noise(sigma * diag, 23);
            let area = mesh.view().area() / mesh.positions.len() as f64;
            let radii = vec![0.2, 0.283, 0.4];
            let mut cfg = JobConfig::ball(radii.clone(), 16.0, Integrator::Columns, 192);
            cfg.estimators = vec![est];
            let store = job::run_at(&mesh, &cfg, &eval, &|_, _, _| {}).0;
            for (s, &r) in radii.iter().enumerate() {
                let (e1, e2, _) =
                    shape.rms_error(&clean.positions, |v| eval[v].then(|| store.get(v, s)).map(|r| (r[0] as f64, r[1] as f64)), 0.0);
                let measured = ((e1 * e1 + e2 * e2) / 2.0).sqrt();
                let unit = sigma * diag * (area / std::f64::consts::PI).sqrt() / r.powi(3);
                let ratio = measured / (est.imp().noise_gain() * unit);
                eprintln!("{est} σ {sigma} r {r}: spread {measured:.4}, gain {:.2}, {ratio:.2}× the model's", measured / unit);
                assert!((0.45..=1.1).contains(&ratio), "{est} σ {sigma} r {r}: the spread is {ratio:.2}× the model's");
                // The offsets, whose spread the noise level is read from: measured 0.98–1.00× at
                // σ 0.5%; at σ 2% `ball-surface` 0.91–1.00×, `normal-field` 0.79–0.95× (at r = 3σ
                // the surface seen follows part of the noise).
                let mut off: Vec<f64> = (0..mesh.positions.len()).filter(|&v| eval[v]).map(|v| (store.get(v, s)[4] as f64).abs()).collect();
                off.sort_by(f64::total_cmp);
                let read = 1.4826 * off[off.len() / 2] / (sigma * diag);
                eprintln!("{est} σ {sigma} r {r}: noise read {read:.3}× the one put in");
                assert!((0.75..=1.1).contains(&read), "{est} σ {sigma} r {r}: noise read {read:.3}× the one put in");
            }
        }
    }
}
