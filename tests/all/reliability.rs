//! The hostile and careless cases of `docs/reliability.md`, each through the real binary: the job
//! directory keeps what it did not make, damaged job files never reach the output, bad input and
//! legal-but-huge flags are clear errors with exit codes 0/1/2, temporaries never outlive a run,
//! extreme mesh scales give the scaled curvatures.
use super::util::{bin, write_mesh};
use iicurv::mesh::Mesh;
use iicurv::mesh::shapes::Shape;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

/// A sphere PLY of radius 1 (~2.5k vertices) in `dir`.
fn sphere(dir: &Path) -> PathBuf {
    let p = dir.join("sphere.ply");
    write_mesh(&Shape::Sphere { radius: 1.0 }.mesh(0.06), &p, false);
    p
}

/// `iicurv curvature` at r = 0.3, r/h = 8, no progress, unless `extra` says otherwise.
fn curvature(input: &Path, out: &Path, extra: &[&str]) -> Command {
    let mut c = Command::new(bin());
    c.arg("curvature").arg(input).arg("-o").arg(out);
    for (flag, default) in [("--radius", "0.3"), ("--voxels-per-radius", "8"), ("--progress", "none")] {
        if !extra.contains(&flag) {
            c.args([flag, default]);
        }
    }
    c.args(extra);
    c
}

/// Runs `c`: (exit code, stderr). A death by signal is a failure of the test.
fn run(c: &mut Command) -> (i32, String) {
    let o = c.output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    let code = o.status.code().unwrap_or_else(|| panic!("killed by a signal: {:?}\n{err}", o.status));
    (code, err)
}

fn ok(c: &mut Command) -> String {
    let (code, err) = run(c);
    assert_eq!(code, 0, "{err}");
    err
}

fn names(dir: &Path) -> Vec<String> {
    let mut n: Vec<String> = std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    n.sort();
    n
}

#[test]
fn a_job_directory_keeps_what_it_did_not_make() {
    let d = tempfile::tempdir().unwrap();
    let input = sphere(d.path());
    let out = d.path().join("o.ply");
    // A directory of the user's: refused, untouched.
    let user = d.path().join("user");
    std::fs::create_dir(&user).unwrap();
    for f in ["positions.xyz", "store.json", "journal-notes.log", "bins-s0"] {
        std::fs::write(user.join(f), b"mine").unwrap();
    }
    let (code, err) = run(curvature(&input, &out, &["--job"]).arg(&user));
    assert!(code == 1 && err.contains("not an iicurv job directory"), "{err}");
    assert_eq!(names(&user), ["bins-s0", "journal-notes.log", "positions.xyz", "store.json"]);
    assert!(!out.exists());
    // A job directory the user later put files into: --restart removes only the job's files.
    let job = d.path().join("job");
    ok(curvature(&input, &out, &["--job"]).arg(&job));
    for f in ["notes.txt", "positions.f64.bak", "store.f32"] {
        std::fs::write(job.join(f), b"mine").unwrap();
    }
    ok(curvature(&input, &out, &["--restart", "--radius", "0.25", "--job"]).arg(&job));
    for f in ["notes.txt", "positions.f64.bak", "store.f32"] {
        assert_eq!(std::fs::read(job.join(f)).unwrap(), b"mine", "{f}");
    }
}

#[test]
fn restart_is_refused_while_another_process_holds_the_job() {
    let d = tempfile::tempdir().unwrap();
    let input = d.path().join("torus.ply");
    write_mesh(&Shape::Torus { major: 1.0, minor: 0.3 }.mesh(0.02), &input, false);
    let (job, out) = (d.path().join("job"), d.path().join("o.ply"));
    let mut first = curvature(&input, &out, &["--threads", "1", "--tile-columns", "8", "--radius", "0.1", "--progress", "json", "--job"])
        .arg(&job)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(first.stderr.take().unwrap()).lines();
    assert!(lines.by_ref().map_while(Result::ok).any(|l| l.contains("\"tiles\"")));
    let (code, err) = run(curvature(&input, &out, &["--restart", "--radius", "0.2", "--job"]).arg(&job));
    assert!(code == 1 && err.contains("--restart needs it to itself"), "{err}");
    for _ in lines {}
    assert!(first.wait().unwrap().success(), "the first run finishes untouched");
    assert!(out.exists());
}

/// Damages the job directory `job` with `f`, then checks that `merge` writes `want`.
fn merge_after(job: &Path, out: &Path, want: &[u8], what: &str, f: impl FnOnce(&Path)) -> String {
    f(job);
    let mut c = Command::new(bin());
    let err = ok(c.args(["merge", "--job"]).arg(job).arg("-o").arg(out));
    assert!(std::fs::read(out).unwrap() == want, "{what}: the output differs from the undamaged job's\n{err}");
    err
}

fn flip(path: &Path, at: usize) {
    let mut b = std::fs::read(path).unwrap();
    let i = at.min(b.len() - 1);
    b[i] ^= 0x5a;
    std::fs::write(path, b).unwrap();
}

#[test]
fn damaged_job_files_are_recomputed_never_written_out() {
    let d = tempfile::tempdir().unwrap();
    let input = sphere(d.path());
    let (job, reference) = (d.path().join("job"), d.path().join("ref.ply"));
    ok(curvature(&input, &reference, &["--tile-columns", "12", "--job"]).arg(&job));
    let want = std::fs::read(&reference).unwrap();
    let out = d.path().join("m.ply");
    let store = job.join("store-1of1.f32");
    let err = merge_after(&job, &out, &want, "zeroed store", |_| {
        let n = std::fs::metadata(&store).unwrap().len();
        std::fs::write(&store, vec![0u8; n as usize]).unwrap();
    });
    assert!(err.contains("tiles were recomputed"), "{err}");
    merge_after(&job, &out, &want, "deleted stores", |j| {
        std::fs::remove_file(j.join("store-1of1.f32")).unwrap();
        std::fs::remove_file(j.join("store-repair.f32")).unwrap();
    });
    merge_after(&job, &out, &want, "a flipped store byte", |j| flip(&j.join("store-repair.f32"), 777));
    for f in ["positions.f64", "polygons.u32", "triangles.u32", "pieces.u32", "bins-s0/tris.bin", "bins-s0/vert_slot.bin"] {
        let err = merge_after(&job, &out, &want, f, |j| flip(&j.join(f), 1000));
        assert!(err.contains("damaged or missing"), "{f}: {err}");
    }
    merge_after(&job, &out, &want, "a deleted binning", |j| std::fs::remove_dir_all(j.join("bins-s0")).unwrap());
    // Forged, torn and duplicated journal lines.
    let journal = job.join("journal-repair.log");
    let err = merge_after(&job, &out, &want, "forged journal lines", |_| {
        let mut t = std::fs::read_to_string(&journal).unwrap();
        let first = t.lines().next().unwrap().to_owned();
        t.push_str("0 5 100 0\nt 0 0 0 44 0000000000000000 3 0 0 0 0123456789abcdef\n");
        t.push_str(&format!("{first}\n{first}\n"));
        t.push_str("t 0 3 1");
        std::fs::write(&journal, t).unwrap();
    });
    assert!(err.contains("journal lines were damaged"), "{err}");
    // A damaged manifest: refused with the way out, which --restart takes.
    flip(&job.join("iicurv-job.toml"), 300);
    let mut c = Command::new(bin());
    let (code, err) = run(c.args(["merge", "--job"]).arg(&job).arg("-o").arg(&out));
    assert!(code == 1 && err.contains("damaged") && err.contains("--restart"), "{err}");
    ok(curvature(&input, &out, &["--restart", "--tile-columns", "12", "--job"]).arg(&job));
    assert!(std::fs::read(&out).unwrap() == want);
}

#[test]
fn an_input_edited_in_place_is_noticed() {
    let d = tempfile::tempdir().unwrap();
    let input = sphere(d.path());
    let (job, out) = (d.path().join("job"), d.path().join("o.ply"));
    ok(curvature(&input, &out, &["--job"]).arg(&job));
    // One coordinate byte changed, size and mtime kept.
    let mtime = std::fs::metadata(&input).unwrap().modified().unwrap();
    flip(&input, 400);
    std::fs::File::options().write(true).open(&input).unwrap().set_modified(mtime).unwrap();
    let (code, err) = run(curvature(&input, &out, &["--job"]).arg(&job));
    assert!(code == 1 && err.contains("content changed") && err.contains("--restart"), "{err}");
}

#[test]
fn output_paths_are_checked_before_any_work() {
    let d = tempfile::tempdir().unwrap();
    let input = sphere(d.path());
    let before = std::fs::read(&input).unwrap();
    let (code, err) = run(&mut curvature(&input, &input, &[]));
    assert!(code == 1 && err.contains("would replace the input"), "{err}");
    assert!(std::fs::read(&input).unwrap() == before);
    let link = d.path().join("link.ply");
    std::os::unix::fs::symlink(&input, &link).unwrap();
    let (code, err) = run(&mut curvature(&input, &link, &[]));
    assert!(code == 1 && err.contains("would replace the input"), "{err}");
    let (code, err) = run(&mut curvature(&input, &d.path().join("missing/o.ply"), &[]));
    assert!(code == 1 && err.contains("does not exist") && !d.path().join("missing").exists(), "{err}");
    let (code, err) = run(&mut curvature(&input, d.path(), &[]));
    assert!(code == 1 && err.contains("is a directory"), "{err}");
    // A link to another file is written through: the link stays, its target is replaced.
    let target = d.path().join("target.ply");
    std::fs::write(&target, b"old").unwrap();
    let link2 = d.path().join("out-link.ply");
    std::os::unix::fs::symlink("target.ply", &link2).unwrap();
    ok(&mut curvature(&input, &link2, &[]));
    assert!(std::fs::symlink_metadata(&link2).unwrap().file_type().is_symlink());
    assert!(std::fs::read(&target).unwrap().starts_with(b"ply\n"));
    assert_eq!(names(d.path()), ["link.ply", "out-link.ply", "sphere.ply", "target.ply"], "no temporaries left");
}

/// (k1, K) of every vertex from a CSV result.
fn k1_and_gauss(csv: &Path) -> Vec<(f64, f64)> {
    let text = std::fs::read_to_string(csv).unwrap();
    let mut lines = text.lines();
    let h: Vec<&str> = lines.next().unwrap().split(',').collect();
    let (a, b) = (h.iter().position(|x| *x == "ball_k1_r0").unwrap(), h.iter().position(|x| *x == "ball_K_r0").unwrap());
    lines.map(|l| l.split(',').map(|x| x.parse::<f64>().unwrap()).collect::<Vec<_>>()).map(|f| (f[a], f[b])).collect()
}

#[test]
fn extreme_mesh_scales_give_the_scaled_curvatures() {
    let d = tempfile::tempdir().unwrap();
    let mesh = Shape::Sphere { radius: 1.0 }.mesh(0.06);
    let base = d.path().join("s1.ply");
    write_mesh(&mesh, &base, false);
    let out = d.path().join("s1.csv");
    ok(&mut curvature(&base, &out, &["--radius", "15%", "--format", "csv"]));
    let want = k1_and_gauss(&out);
    for s in [1e30, 1e-30] {
        let p = d.path().join("scaled.ply");
        let mut m: Mesh = mesh.transformed(s, glam::DMat3::IDENTITY, glam::DVec3::ZERO);
        m.double_precision = true;
        write_mesh(&m, &p, false);
        let o = d.path().join("scaled.csv");
        let err = ok(&mut curvature(&p, &o, &["--radius", "15%", "--format", "csv"]));
        assert!(err.contains("written as double"), "{err}");
        for ((k1, kk), (w1, wk)) in k1_and_gauss(&o).into_iter().zip(&want) {
            assert!(k1.is_finite() && kk.is_finite() && kk != 0.0, "scale {s}: k1 {k1} K {kk}");
            assert!(
                (k1 * s - w1).abs() < 1e-5 * w1.abs() && (kk * s * s - wk).abs() < 1e-5 * wk.abs(),
                "scale {s}: {k1} {kk} against {w1} {wk}"
            );
        }
    }
}

#[test]
fn duplicated_faces_are_dropped_and_overlaps_reported() {
    let d = tempfile::tempdir().unwrap();
    let mut mesh = Shape::Sphere { radius: 1.0 }.mesh(0.06);
    let clean = d.path().join("clean.ply");
    write_mesh(&mesh, &clean, false);
    let t = mesh.triangles[100];
    mesh.triangles.push([t[1], t[2], t[0]]);
    mesh.poly_indices.extend([t[1], t[2], t[0]]);
    mesh.poly_start.push(mesh.poly_indices.len() as u32);
    let dup = d.path().join("dup.ply");
    write_mesh(&mesh, &dup, false);
    let (a, b) = (d.path().join("a.csv"), d.path().join("b.csv"));
    ok(&mut curvature(&clean, &a, &["--format", "csv"]));
    let err = ok(&mut curvature(&dup, &b, &["--format", "csv"]));
    assert!(err.contains("1 duplicated faces"), "{err}");
    assert!(std::fs::read(&a).unwrap() == std::fs::read(&b).unwrap(), "the duplicate changes nothing");
    // Two overlapping spheres: flagged.
    let mut two = Shape::Sphere { radius: 1.0 }.mesh(0.06);
    let n = two.positions.len() as u32;
    let moved: Vec<glam::DVec3> = two.positions.iter().map(|p| *p + glam::DVec3::new(0.8, 0.0, 0.0)).collect();
    two.positions.extend(moved);
    let t2: Vec<[u32; 3]> = two.triangles.iter().map(|t| t.map(|v| v + n)).collect();
    two.triangles.extend(&t2);
    let two = Mesh::from_triangles(two.positions, two.triangles);
    let p = d.path().join("two.ply");
    write_mesh(&two, &p, false);
    let err = ok(&mut curvature(&p, &a, &[]));
    assert!(err.contains("overlapping or nested pieces"), "{err}");
}

#[test]
fn bad_input_is_a_clear_error_never_a_crash() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("o.ply");
    let cases: Vec<(&str, Vec<u8>, &str)> = vec![
        ("bomb.ply", b"ply\nformat binary_little_endian 1.0\nelement vertex 1000000000000\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n".iter().copied().chain([0u8; 6000]).collect(), "header line 3"),
        ("bomb-ascii.ply", b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 99999999999\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n".to_vec(), "header line 7"),
        ("cloud.ply", b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nend_header\n0 0 0\n1 0 0\n0 1 0\n".to_vec(), "no faces"),
        ("noface.ply", b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 0\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n".to_vec(), "no faces"),
        ("flat.ply", b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n0 0 0\n0 0 0\n3 0 1 2\n".to_vec(), "spans no volume"),
        ("empty.ply", Vec::new(), "not a PLY file"),
    ];
    for (name, bytes, want) in &cases {
        let p = d.path().join(name);
        std::fs::write(&p, bytes).unwrap();
        for plan in [false, true] {
            let (code, err) = run(curvature(&p, &out, &["--radius", "1%"]).args(plan.then_some("--plan")));
            assert!(
                code == 1 && err.contains(name) && err.contains(want) && err.lines().count() == 1,
                "{name} (plan {plan}): {code} {err}"
            );
        }
    }
    let fifo = d.path().join("fifo.ply");
    assert!(Command::new("mkfifo").arg(&fifo).status().unwrap().success());
    let (code, err) = run(&mut curvature(&fifo, &out, &[]));
    assert!(code == 1 && err.contains("not a regular file"), "{err}");
    let mut names = names(d.path());
    names.retain(|n| !cases.iter().any(|c| c.0 == n) && n != "fifo.ply");
    assert!(names.is_empty(), "left behind: {names:?}");
    // An I/O error names its cause once.
    let (_, err) = run(&mut curvature(d.path(), &out, &[]));
    assert_eq!(err.matches("directory").count(), 1, "{err}");
}

#[test]
fn legal_but_huge_flags_are_refused_within_the_budget() {
    let d = tempfile::tempdir().unwrap();
    let input = sphere(d.path());
    let out = d.path().join("o.ply");
    for (flags, want, code) in [
        (&["--integrator", "fft", "--voxels-per-radius", "256"][..], "up to 64", 1),
        (&["--radius", "256", "--voxels-per-radius", "256", "--tile-columns", "1"], "--tile-columns of at least", 1),
        (&["--estimator", "ball,patch,ball"], "given twice", 1),
        (&["--voxels-per-radius", "1"], "between 2 and 256", 1),
        (&["--memory", "20MiB"], "too small", 1),
        (&["--tile-columns", "100000", "--memory", "1GiB"], "above --memory", 1),
        (&["--integrator", "fft", "--voxels-per-radius", "64", "--memory", "300MiB"], "above --memory", 1),
    ] {
        let (c, err) = run(&mut curvature(&input, &out, flags));
        assert!(c == code && err.contains(want), "{flags:?}: {c} {err}");
    }
    let curves = |extra: &[&str]| {
        let mut c = Command::new(bin());
        c.arg("curves").arg(&input).arg("-o").arg(&out).args(["--radius", "0.3", "--progress", "none"]).args(extra);
        c
    };
    let (c, err) = run(&mut curves(&["--spacing", "1e-6"]));
    assert!(c == 1 && err.contains("beyond the memory budget"), "{err}");
    let t = std::time::Instant::now();
    ok(&mut curves(&["--max-length", "1e9"]));
    assert!(t.elapsed().as_secs() < 60, "a curve is at most twice the area over the spacing long");
    assert_eq!(names(d.path()), ["o.ply", "sphere.ply"]);
}

/// Starts `c` with JSON progress and returns it once it reports tiles.
fn start_until_tiles(c: &mut Command) -> std::process::Child {
    let mut child = c.stderr(Stdio::piped()).spawn().unwrap();
    let mut lines = BufReader::new(child.stderr.take().unwrap()).lines();
    assert!(lines.by_ref().map_while(Result::ok).any(|l| l.contains("\"tiles\"")));
    std::thread::spawn(move || for _ in lines {});
    child
}

#[test]
fn no_temporaries_outlive_a_run() {
    let d = tempfile::tempdir().unwrap();
    let input = d.path().join("torus.ply");
    write_mesh(&Shape::Torus { major: 1.0, minor: 0.3 }.mesh(0.02), &input, false);
    let out = d.path().join("o.ply");
    let slow = ["--threads", "1", "--tile-columns", "8", "--radius", "0.1", "--progress", "json"];
    // SIGTERM and SIGINT: the handler removes the temporary job directory and output.
    for sig in ["-TERM", "-INT"] {
        let mut child = start_until_tiles(&mut curvature(&input, &out, &slow));
        assert!(Command::new("kill").arg(sig).arg(child.id().to_string()).status().unwrap().success());
        let st = child.wait().unwrap();
        assert_eq!(st.code(), Some(1), "{sig}: {st:?}");
        assert_eq!(names(d.path()), ["torus.ply"], "{sig}");
    }
    // SIGKILL leaves them; the next run in the same place removes them.
    let mut child = start_until_tiles(&mut curvature(&input, &out, &slow));
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(names(d.path()).len() > 1, "a killed run leaves its temporaries");
    ok(&mut curvature(&input, &out, &[]));
    assert_eq!(names(d.path()), ["o.ply", "torus.ply"]);
    // A closed stderr is no reason to fail.
    let mut child = curvature(&input, &out, &["--progress", "json"]).stderr(Stdio::piped()).spawn().unwrap();
    drop(child.stderr.take());
    assert!(child.wait().unwrap().success());
}

#[test]
fn a_file_size_limit_is_an_error_and_the_job_resumes() {
    let d = tempfile::tempdir().unwrap();
    let input = d.path().join("torus.ply");
    write_mesh(&Shape::Torus { major: 1.0, minor: 0.3 }.mesh(0.02), &input, false);
    let (job, out, reference) = (d.path().join("job"), d.path().join("o.ply"), d.path().join("ref.ply"));
    ok(&mut curvature(&input, &reference, &["--radius", "0.1"]));
    // Files of at most 38 bytes per vertex: the ingest (polygons 32 B per vertex) fits, the
    // store (44 B) does not, so its writes fail as on a full disk. (`ulimit -f` counts blocks of
    // 512 bytes.)
    let vertices = iicurv::read_mesh(&input).unwrap().0.positions.len();
    let mut c = Command::new("sh");
    c.arg("-c").arg(format!(
        "ulimit -f {} && exec {} curvature {} -o {} --radius 0.1 --voxels-per-radius 8 --job {} --progress none",
        38 * vertices / 512,
        bin().display(),
        input.display(),
        out.display(),
        job.display()
    ));
    let (code, err) = run(&mut c);
    assert!(code == 1 && err.contains("File too large") && err.contains("store-1of1.f32"), "{code}: {err}");
    ok(curvature(&input, &out, &["--radius", "0.1", "--job"]).arg(&job));
    assert!(std::fs::read(&out).unwrap() == std::fs::read(&reference).unwrap(), "the resumed job's output is the uninterrupted one's");
}
