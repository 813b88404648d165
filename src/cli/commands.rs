//! One function per command: turn the arguments into library parameters, call the library, and
//! print its summary and warnings.

use super::args::{
    CurvatureArgs, CurveFormat, CurvesArgs, DemoArgs, FamilyArg, FeaturesArgs, MergeArgs, OutputArgs, PlaceArg, ProgressMode, RenderArgs,
    SummaryMode,
};
use super::progress::Reporter;
use crate::curves::{self, Family};
use crate::error::with_threads;
use crate::estimate::Estimator;
use crate::job::budget;
use crate::job::dir::{Job, JobOptions, OutputKind, OutputOptions, OutputSummary, Shard};
use crate::job::plan::Plan;
use crate::output::view::{self, Pick};
use crate::output::{Format, OutputFile};
use crate::say;
use crate::temp::TempPath;
use anyhow::{Context, Result, bail};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The `--job` directory, or a temporary one next to `output` (removed when the guard drops).
fn job_dir(job: &Option<PathBuf>, output: &Path) -> Result<(PathBuf, Option<TempPath>)> {
    Ok(match job {
        Some(d) => (d.clone(), None),
        None => {
            let t =
                TempPath::dir_for(output).with_context(|| format!("creating a temporary job directory next to {}", output.display()))?;
            (t.path().to_owned(), Some(t))
        }
    })
}

/// The output options `a` asks for: the format from --format or the output's extension, and
/// the fields of the viewers' properties, checked against the output's `names` when known.
fn output_options(a: &OutputArgs, names: &[String], input: &Path) -> Result<OutputOptions> {
    let Some(format) = a.format.map(Format::from).or_else(|| Format::of_path(&a.output)) else {
        if a.output.is_dir() {
            return Err(crate::output::OutputError::IsDirectory { path: a.output.clone() }.into());
        }
        bail!("{}: cannot tell the output format from the name; end it in .ply or .csv, or give --format", a.output.display());
    };
    if format == Format::Csv && (a.quality.is_some() || a.color.is_some()) {
        bail!("--quality and --color are PLY properties; the CSV output has every field as a named column");
    }
    for (flag, pick) in [("quality", &a.quality), ("color", &a.color)] {
        if let Some(Pick::Field(f)) = pick {
            view::find(names, flag, f)?;
        }
    }
    let (quality, color) = (a.quality.clone().unwrap_or_default(), a.color.clone().unwrap_or_default());
    let keep = crate::output::keep::resolve(a.keep.as_ref(), input, names, &quality, &color)?;
    Ok(OutputOptions { format, ascii: a.ascii, quality, color, keep, scalar_prefix: a.scalar_prefix })
}

/// A warning on stderr: a line of text, or a JSON object.
fn warn(w: &str, json: bool) {
    if json {
        say!("{}", serde_json::json!({ "event": "warning", "message": w }));
    } else {
        say!("iicurv: warning: {w}");
    }
}

/// The warnings and the final summary on stderr: a line of text, or (`--summary json`) one
/// JSON object per warning and one for the summary, with per-scale percentiles of k1, k2 and H
/// (the first estimator's), NaN and flag counts, stage times and peak memory.
fn summary(s: &OutputSummary, t0: Instant, out: &Path, rep: &Reporter, json: bool, radii: &[f64]) {
    let (peak, _) = budget::memory_now();
    for w in s.warnings() {
        warn(&w, json);
    }
    if json {
        // serde_json's `From<f64>` gives null for NaN and infinities.
        let num = serde_json::Value::from;
        let scales: Vec<serde_json::Value> = (0..s.nan.len())
            .map(|k| {
                let mut o = serde_json::json!({ "radius": radii.get(k).copied().map_or(serde_json::Value::Null, num), "nan": s.nan[k], "flagged": s.flagged.get(k) });
                if let Some(p) = s.percentiles.get(k) {
                    for (f, name) in p.iter().zip(["k1", "k2", "H"]) {
                        let m: serde_json::Map<String, serde_json::Value> =
                            crate::job::dir::PERCENTILES.iter().zip(f).map(|(q, &x)| (format!("p{q}"), num(x))).collect();
                        o[name] = m.into();
                    }
                }
                o
            })
            .collect();
        let stages: serde_json::Map<String, serde_json::Value> =
            rep.stage_seconds().into_iter().map(|(n, t)| (n.to_owned(), num(t))).collect();
        say!(
            "{}",
            serde_json::json!({
                "event": "summary", "output": out.display().to_string(), "vertices": s.vertices, "unreferenced": s.unreferenced,
                "scales": scales, "stages_s": stages, "seconds": num(t0.elapsed().as_secs_f64()),
                "peak_resident_bytes": peak, "peak_anonymous_bytes": rep.peak_anonymous(),
                "closed": s.topology.closed(), "turned_faces": s.turned.faces, "warnings": s.warnings().len(),
                "auto_radius": s.auto_radius.map(|[a, b, c]| serde_json::json!({ "p10": num(a), "p50": num(b), "p90": num(c) })),
            })
        );
        return;
    }
    if let Some(r) = s.auto_radius {
        // Four significant digits, in model units.
        let [a, b, c] = r.map(|x| format!("{x:.*}", (3 - x.abs().log10().floor() as i64).clamp(0, 12) as usize));
        say!("iicurv: radius chosen per vertex: median {b} (10th–90th percentile {a}–{c}), model units");
    }
    say!(
        "iicurv: {} vertices, {} scales, NaN {:?}, flagged {:?}, {:.2} s, peak memory {} MiB resident, {} MiB anonymous -> {}",
        s.vertices,
        s.nan.len(),
        s.nan,
        s.flagged,
        t0.elapsed().as_secs_f64(),
        peak >> 20,
        rep.peak_anonymous() >> 20,
        out.display()
    );
}

/// The `--max-nan` check: an error when a scale has more than `limit` per cent of the vertices
/// without a value (the output is written either way, for inspection).
fn max_nan(s: &OutputSummary, limit: Option<f64>) -> Result<()> {
    let Some(limit) = limit else { return Ok(()) };
    for (k, &n) in s.nan.iter().enumerate() {
        let share = 100.0 * n as f64 / s.vertices.max(1) as f64;
        if share > limit {
            bail!(
                "scale {k}: {n} of {} vertices ({share:.2}%) have no value ({} of them used by no face), more than --max-nan {limit}%",
                s.vertices,
                s.unreferenced.min(n)
            );
        }
    }
    Ok(())
}

/// `iicurv curvature` (and, with `features` = Some(τ), `iicurv features`): create or resume the
/// job, run this shard's tiles, and when every tile is done write the output.
pub fn curvature(a: &CurvatureArgs, features: Option<f64>) -> Result<()> {
    let t0 = Instant::now();
    let (radii, auto) = crate::cli::args::radii(&a.radius).map_err(anyhow::Error::msg)?;
    if auto && features.is_some() {
        bail!("features take fixed radii: --radius auto or a range is for curvature");
    }
    let params = a.run.params(&radii, auto);
    params.validate()?;
    let opts = a.opts.job_options(a.run.tile_columns);
    let names = match features {
        Some(_) => crate::features::names(radii.len()),
        None => crate::store::schema::output_names(radii.len(), &params.estimators, auto),
    };
    let out_opts = output_options(&a.out, &names, &a.input)?;
    with_threads(a.run.threads.map(usize::from), || -> Result<()> {
        if a.plan {
            let plan = Plan::for_input(&a.input, &params, &opts, rayon::current_num_threads())?;
            let _ = write!(std::io::stdout(), "{plan}");
            return Ok(());
        }
        if a.shard.is_some() && a.opts.job.is_none() {
            bail!("--shard needs a shared --job directory");
        }
        let out = OutputFile::create(&a.out.output, &[&a.input])?;
        let rep = Reporter::new(a.opts.progress);
        let (dir, _temp) = job_dir(&a.opts.job, &a.out.output)?;
        let job = Job::create(&dir, &a.input, &params, &opts)?;
        let shard = a.shard.unwrap_or(Shard::ALL);
        let run = job.run(shard, &rep)?;
        if !run.complete {
            say!(
                "iicurv: shard {}/{}: ran {} tiles; {} of the job's {} tiles are not done yet, so the output waits for the other shards (or `iicurv merge --job {}`)",
                shard.k,
                shard.n,
                run.tiles_run,
                run.tiles_total - run.tiles_done,
                run.tiles_total,
                dir.display()
            );
            return Ok(());
        }
        let kind = features.map_or(OutputKind::Records, |tau| OutputKind::Features { tau });
        let s = job.write_output(out, kind, out_opts.clone(), &rep)?;
        summary(&s, t0, &a.out.output, &rep, a.out.summary == SummaryMode::Json, &job.config()?.radii_world);
        max_nan(&s, a.max_nan)
    })?
}

/// `iicurv features`: the curvature job, then the feature output (see [`crate::features`]).
pub fn features(a: &FeaturesArgs) -> Result<()> {
    if !(a.threshold.is_finite() && a.threshold > 0.0) {
        bail!("--threshold must be positive, got {}", a.threshold);
    }
    curvature(&a.job, Some(a.threshold))
}

/// `iicurv merge`: writes the output of a job whose shards have all finished.
pub fn merge(a: &MergeArgs) -> Result<()> {
    let t0 = Instant::now();
    let job = Job::open(&a.job, a.memory.unwrap_or_else(budget::default_budget))?;
    let input = job.input()?;
    let out_opts = output_options(&a.out, &job.output_names()?, &input)?;
    let out = OutputFile::create(&a.out.output, &[&input])?;
    let rep = Reporter::new(a.progress);
    let s = job.write_output(out, OutputKind::Records, out_opts, &rep)?;
    summary(&s, t0, &a.out.output, &rep, a.out.summary == SummaryMode::Json, &job.config()?.radii_world);
    Ok(())
}

/// `iicurv curves`: the curvature job at one scale with one estimator (default the
/// offset-robust ball: its directions are the ball's, its offsets put the curves on the surface
/// at scale r), or with `--from-result` the records of a result PLY; then the tracing pass,
/// then the output.
pub fn curves(a: &CurvesArgs) -> Result<()> {
    let t0 = Instant::now();
    let rep = Reporter::new(a.opts.progress);
    let memory = a.opts.memory.unwrap_or_else(budget::default_budget);
    let params = a.run.params_or(&[a.radius], false, Estimator::BallRobust);
    params.validate()?;
    if params.estimators.len() > 1 {
        bail!("curves traces the directions of one estimator; give one --estimator");
    }
    if a.from_result && !a.run.estimator.is_empty() {
        bail!("--estimator chooses the curvature job's estimator, which --from-result does not run (it traces the result's)");
    }
    let ext = crate::output::extension(&a.output);
    let format = match (a.format, ext.as_deref()) {
        (Some(f), _) => f,
        (None, Some("ply")) => CurveFormat::Ply,
        (None, Some("obj")) => CurveFormat::Obj,
        _ => bail!("{}: cannot tell the curves' format from the name; end it in .ply or .obj, or give --format", a.output.display()),
    };
    let out = OutputFile::create(&a.output, &[&a.input])?;
    let families = match a.family {
        FamilyArg::One => vec![Family::One],
        FamilyArg::Two => vec![Family::Two],
        FamilyArg::Both => vec![Family::One, Family::Two],
    };
    let smooth = a.on == PlaceArg::Smooth;
    if smooth && !a.from_result && params.estimators[0].imp().fifth_field().name != "offset" {
        bail!("--on smooth needs the offsets of --estimator ball-surface, normal-field or ball-robust, not {}", params.estimators[0]);
    }
    if !(0.0..=1.0).contains(&a.min_cover) {
        bail!("--min-cover must lie in [0, 1], got {}", a.min_cover);
    }
    with_threads(a.run.threads.map(usize::from), || -> Result<()> {
        let trace = |out: OutputFile,
                     mesh: crate::mesh::MeshView,
                     records: &dyn crate::store::Records,
                     r: f64,
                     denoise: bool,
                     alloc: Option<crate::brick::Alloc>|
         -> Result<()> {
            let (lo, hi) = mesh.bbox();
            let diag = (hi - lo).length();
            let p = curves::Params {
                radius: r,
                spacing: a.spacing.map_or(r, |s| s.world(diag)),
                max_length: a.max_length.map_or(4.0 * diag, |s| s.world(diag)),
                denoise,
                min_cover: a.min_cover,
            };
            let t_trace = Instant::now();
            let (all, p) = curves::trace_all(mesh, records, 0, p, &families, memory, alloc, &rep)?;
            let trace_s = t_trace.elapsed().as_secs_f64();
            let counts = curves::Stop::count(&all);
            let stops = curves::Stop::ALL
                .iter()
                .zip(counts)
                .filter(|&(_, n)| n > 0)
                .map(|(s, n)| format!("{n} {}", s.name()))
                .collect::<Vec<_>>()
                .join(", ");
            let comments = vec![
                format!(
                    "iicurv {} principal curves at scale r = {r}, spacing {}, max length {}, points {}",
                    env!("CARGO_PKG_VERSION"),
                    p.spacing,
                    p.max_length,
                    if denoise { "on the surface at scale r" } else { "on the mesh" }
                ),
                format!(
                    "stops: umbilic r*|k1-k2| < {}, singular (corner directions > 60 deg apart), no value, flagged (cover < {}), boundary (a piece's longest rim), hole, non-manifold edge, closed, within spacing/2 of another curve, stalled, reversed, max length",
                    curves::UMBILIC,
                    a.min_cover
                ),
                format!("stops counted: {stops}"),
                "vertex property straightness: the curve's largest distance from its chord / its length (NaN for closed curves)".to_owned(),
            ];
            out.write(|w| match format {
                CurveFormat::Ply => crate::output::curves::write_ply(w, &all, r, &comments),
                CurveFormat::Obj => crate::output::curves::write_obj(w, &all, &comments),
            })?;
            let flagged = counts[curves::Stop::Flagged as usize];
            let json = a.summary == SummaryMode::Json;
            if flagged > 0 {
                let w = format!(
                    "{flagged} curve ends stopped at vertices whose ball covered less than {} of its disc (near holes and rims, where the values are approximate); a lower --min-cover traces on there",
                    a.min_cover
                );
                warn(&w, json);
            }
            if all.is_empty() {
                // Seeds need a value and a trusted ball: say which the mesh lacked.
                let (n, min) = (mesh.positions.len(), a.min_cover);
                let (none, low) = (0..n).fold((0, 0), |(x, y), v| {
                    let rec = records.record(v, 0);
                    if rec[0].is_nan() { (x + 1, y) } else { (x, y + ((rec[11] as f64) < min) as usize) }
                });
                warn(
                    &format!(
                        "no curves traced: of {n} vertices {none} have no value and {low} are flagged (cover < {min}: their balls reach past holes or rims): try a smaller --radius or a lower --min-cover"
                    ),
                    json,
                );
            }
            let count = |f: Family| all.iter().filter(|c| c.family == f).count();
            // (+ 0.0: an empty sum is −0.)
            let length: f64 = all.iter().map(|c| c.length()).sum::<f64>() + 0.0;
            let (peak, anon) = budget::memory_now();
            if json {
                let ends: serde_json::Map<String, serde_json::Value> =
                    curves::Stop::ALL.iter().zip(counts).map(|(s, n)| (s.name().to_owned(), n.into())).collect();
                say!(
                    "{}",
                    serde_json::json!({
                        "event": "summary", "output": a.output.display().to_string(), "vertices": mesh.positions.len(),
                        "curves": all.len(), "family_1": count(Family::One), "family_2": count(Family::Two),
                        "closed": all.iter().filter(|c| c.closed).count(), "ends": ends, "total_length": length,
                        "tracing_s": trace_s, "seconds": t0.elapsed().as_secs_f64(), "stages_s": rep.stage_seconds().into_iter().map(|(n, t)| (n.to_owned(), t.into())).collect::<serde_json::Map<String, serde_json::Value>>(),
                        "peak_resident_bytes": peak, "anonymous_bytes_now": anon,
                    })
                );
                return Ok(());
            }
            say!(
                "iicurv: {} vertices, {} curves ({} of family 1, {} of family 2, {} closed), ends: {stops}; total length {length:.4}, tracing {trace_s:.2} s ({:.0} curves/s), {:.2} s in all, peak memory {} MiB resident, {} MiB anonymous now -> {}",
                mesh.positions.len(),
                all.len(),
                count(Family::One),
                count(Family::Two),
                all.iter().filter(|c| c.closed).count(),
                all.len() as f64 / trace_s.max(1e-9),
                t0.elapsed().as_secs_f64(),
                peak >> 20,
                anon >> 20,
                a.output.display()
            );
            Ok(())
        };
        if a.plan {
            if a.from_result {
                bail!("--plan plans the curvature job, which --from-result does not run");
            }
            let opts = JobOptions { tile_columns: a.run.tile_columns, memory, restart: a.opts.restart };
            let plan = Plan::for_input(&a.input, &params, &opts, rayon::current_num_threads())?;
            let (v, t) = (plan.counts.0, plan.counts.1);
            let (peak, kept) = curves::bytes(t, v, true);
            let mib = |b: f64| b / 1048576.0;
            let _ = writeln!(
                std::io::stdout(),
                "{plan}curves: edge adjacency {:.1} MiB in a file mapped from the job directory; anonymous memory at most {:.1} MiB (bucket starts, the field copy, and while boundary loops are classified two union-finds); the rest of half the budget holds about {:.3e} curve points ({} B each)",
                mib(12.0 * t as f64),
                mib(peak),
                ((memory as f64 / 2.0 - kept) / curves::BYTES_PER_POINT).max(0.0),
                curves::BYTES_PER_POINT
            );
            return Ok(());
        }
        if a.from_result {
            let f = crate::store::schema::read_result(&a.input, |d| a.radius.world(d))?;
            if smooth && f.estimator.imp().fifth_field().name != "offset" {
                bail!(
                    "{}: --on smooth needs the offsets of ballsurface, normalfield or ballrobust records; these are {}'s",
                    a.input.display(),
                    f.estimator.name()
                );
            }
            // The edge adjacency mapped next to the output.
            let map = |_: &str, bytes: usize| crate::job::dir::scratch_map(&a.output, bytes);
            return trace(out, f.mesh.view(), &f.store, f.radius_world, smooth, Some(&map));
        }
        let (dir, _temp) = job_dir(&a.opts.job, &a.output)?;
        let job = Job::create(&dir, &a.input, &params, &JobOptions { tile_columns: a.run.tile_columns, memory, restart: a.opts.restart })?;
        job.run(Shard::ALL, &rep)?;
        let (records, mesh, _) = job.records(&rep)?;
        let r = job.config()?.radii_world[0];
        // The edge adjacency mapped in the job directory.
        let map = |name: &str, bytes: usize| crate::job::dir::scratch_map(&dir.join(format!("curves-{name}.bin")), bytes);
        trace(out, mesh.view(), &records, r, smooth, Some(&map))
    })?
}

/// `iicurv demo`.
pub fn demo(a: &DemoArgs) -> Result<()> {
    let params = a.run.params(&[], false);
    let opts = JobOptions { tile_columns: a.run.tile_columns, ..JobOptions::default() };
    let report =
        with_threads(a.run.threads.map(usize::from), || crate::demo::run(&a.output, &params, &opts, &Reporter::new(ProgressMode::Auto)))??;
    let _ = write!(std::io::stdout(), "{report}");
    Ok(())
}

/// `iicurv render`: the PNG preview of a result ([`crate::output::render`]).
pub fn render(a: &RenderArgs) -> Result<()> {
    let t0 = Instant::now();
    if crate::output::extension(&a.output).as_deref() != Some("png") {
        bail!("{}: the preview is a PNG; end the name in .png", a.output.display());
    }
    let out = OutputFile::create(&a.output, &[&a.result])?;
    let img = crate::output::render::render_result(&a.result, &a.field, a.curves.as_deref(), a.size as usize)?;
    out.write(|w| img.write_png(w))?;
    say!("iicurv: rendered {} ({}x{}) in {:.2} s -> {}", a.field, img.width, img.height, t0.elapsed().as_secs_f64(), a.output.display());
    Ok(())
}
