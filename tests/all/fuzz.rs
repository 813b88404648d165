//! The fuzz smoke test: the corpus that `scripts/fuzz.sh` grows with cargo-fuzz
//! (`tests/fuzz/corpus/`), replayed, and seeded mutations of it, through the mesh readers and the
//! whole curvature path (in memory and through a job directory); a few through the binary, whose
//! exit code must be 0 or 1 and which must leave nothing behind. Any panic fails the test.
use super::util::bin;
use iicurv::mesh::shapes::SplitMix;
use iicurv::{Curvature, Job, JobOptions, NoProgress, OutputKind, OutputOptions, Params, Radius, Shard};
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};

fn corpus(target: &str) -> Vec<(PathBuf, Vec<u8>)> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fuzz/corpus").join(target);
    let mut files: Vec<PathBuf> =
        std::fs::read_dir(&dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display())).map(|e| e.unwrap().path()).collect();
    files.sort();
    files.into_iter().map(|p| (p.clone(), std::fs::read(&p).unwrap())).collect()
}

/// One seeded mutation of `b`: bit flips, interesting bytes, a deleted, repeated or truncated
/// range, or a number of the header replaced by an extreme one.
fn mutate(b: &[u8], rng: &mut SplitMix) -> Vec<u8> {
    let mut out = b.to_vec();
    let mut pick = |n: usize| (rng.uniform() * n as f64) as usize % n.max(1);
    for _ in 0..1 + pick(4) {
        let n = out.len();
        match pick(7) {
            0 if n > 0 => {
                let i = pick(n);
                out[i] ^= 1 << pick(8);
            }
            1 if n > 0 => {
                let i = pick(n);
                out[i] = [0, 0xff, 0x7f, 0x80, b'\n', b' ', b'-'][pick(7)];
            }
            2 if n > 1 => {
                let (a, len) = (pick(n), 1 + pick(64));
                out.drain(a..(a + len).min(n));
            }
            3 if n > 1 => {
                let (a, len) = (pick(n), 1 + pick(64));
                let chunk = out[a..(a + len).min(n)].to_vec();
                let at = pick(out.len());
                out.splice(at..at, chunk);
            }
            4 => out.truncate(pick(n + 1)),
            _ => {
                // A number in the header.
                let end = out.windows(10).position(|w| w == b"end_header").unwrap_or(n.min(200));
                let digits: Vec<usize> = (0..end).filter(|&i| out[i].is_ascii_digit()).collect();
                if !digits.is_empty() {
                    let i = digits[pick(digits.len())];
                    let repl = ["0", "4294967295", "18446744073709551615", "99999999999999", "-1", "1e9"][pick(6)];
                    out.splice(i..i + 1, repl.bytes());
                }
            }
        }
    }
    out
}

/// The readers must give an error or a valid mesh (the format is told from the content).
fn read(b: &[u8]) -> Option<iicurv::Mesh> {
    let r = catch_unwind(|| iicurv::mesh::read_mesh_bytes(Path::new("fuzz"), b));
    let m = r.unwrap_or_else(|_| panic!("the reader panicked on {} bytes: {:?}", b.len(), String::from_utf8_lossy(&b[..b.len().min(300)])));
    let m = m.ok()?;
    let n = m.positions.len();
    assert!(m.triangles.iter().flatten().all(|&v| (v as usize) < n) && m.positions.iter().all(|p| p.is_finite()));
    Some(m)
}

/// The curvature path in memory and through a job directory in `dir`.
fn curvature(b: &[u8], mesh: &iicurv::Mesh, dir: &Path) {
    if mesh.positions.len() > 3000 || mesh.triangles.len() > 6000 {
        return;
    }
    let params = Params { voxels_per_radius: 4.0, ..Params::new(&[Radius::Diag(0.2)]) };
    let r = catch_unwind(AssertUnwindSafe(|| {
        if let Ok(field) = Curvature::new(mesh).radii(&params.radii).voxels_per_radius(4.0).run() {
            for v in 0..field.vertex_count() {
                if let Some(c) = field.get(v, 0, iicurv::Estimator::Ball) {
                    assert!(c.k1.is_finite() && c.k2.is_finite() && c.normal.is_finite(), "{c:?}");
                }
            }
        }
        let _ = std::fs::remove_dir_all(dir);
        std::fs::create_dir_all(dir).unwrap();
        let input = dir.join("in.ply");
        std::fs::write(&input, b).unwrap();
        let opts = JobOptions { memory: 256 << 20, ..JobOptions::default() };
        if let Ok(job) = Job::create(&dir.join("job"), &input, &params, &opts)
            && job.run(Shard::ALL, &NoProgress).is_ok()
        {
            let out = iicurv::output::OutputFile::create(&dir.join("out.ply"), &[&input]).unwrap();
            let _ = job.write_output(out, OutputKind::Records, OutputOptions::default(), &NoProgress);
        }
    }));
    assert!(r.is_ok(), "the curvature path panicked on {:?}", String::from_utf8_lossy(&b[..b.len().min(300)]));
}

#[test]
fn fuzz_corpus_and_mutations_never_panic() {
    let work = tempfile::tempdir().unwrap();
    let reader = corpus("read_mesh");
    let whole = corpus("curvature");
    assert!(reader.len() >= 10 && whole.len() >= 10, "the corpus is missing");
    for (_, b) in &reader {
        read(b);
    }
    for (_, b) in &whole {
        if let Some(m) = read(b) {
            curvature(b, &m, &work.path().join("c"));
        }
    }
    let mut rng = SplitMix(2026);
    let seeds: Vec<&Vec<u8>> = reader.iter().chain(&whole).map(|x| &x.1).filter(|b| b.len() < 1 << 16).collect();
    let mut pipeline = 0;
    for i in 0..20_000 {
        let b = mutate(seeds[i % seeds.len()], &mut rng);
        if let Some(m) = read(&b)
            && pipeline < 300
            && !m.triangles.is_empty()
        {
            pipeline += 1;
            curvature(&b, &m, &work.path().join("m"));
        }
    }
    eprintln!("fuzz smoke: {} + {} corpus files, 20000 mutations, {pipeline} through the whole path", reader.len(), whole.len());
}

#[test]
fn the_binary_on_mutated_input_exits_0_or_1_and_leaves_nothing() {
    let seeds = corpus("curvature");
    let mut rng = SplitMix(7);
    for i in 0..40 {
        let d = tempfile::tempdir().unwrap();
        let input = d.path().join("in.ply");
        std::fs::write(&input, mutate(&seeds[i % seeds.len()].1, &mut rng)).unwrap();
        let out = d.path().join("out.ply");
        let o = std::process::Command::new(bin())
            .arg("curvature")
            .arg(&input)
            .arg("-o")
            .arg(&out)
            .args(["--radius", "20%", "--voxels-per-radius", "4", "--progress", "none"])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        let code = o.status.code();
        assert!(matches!(code, Some(0 | 1)), "exit {:?}: {err}", o.status);
        assert!(!err.contains("internal error"), "{err}");
        if code == Some(1) {
            assert!(err.contains("in.ply") || err.contains("out.ply"), "errors name the file: {err}");
        }
        let mut names: Vec<String> =
            std::fs::read_dir(d.path()).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
        names.sort();
        let want: &[&str] = if code == Some(0) { &["in.ply", "out.ply"] } else { &["in.ply"] };
        assert_eq!(names, want, "{err}");
    }
}
