//! The streaming job through the real binary: byte-identical output whatever the tiling, thread
//! count, memory budget or shard count; resume after `kill -9` at several points (faces turned by
//! the job included); concurrent
//! shards; locks; refusal of a changed input or parameter.
use super::util::{bin, write_mesh};
use iicurv::mesh::shapes::Shape;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

/// A torus PLY of ~30k vertices in `dir`.
fn torus(dir: &Path) -> PathBuf {
    let p = dir.join("torus.ply");
    write_mesh(&Shape::Torus { major: 1.0, minor: 0.3 }.mesh(0.02), &p, false);
    p
}

/// The torus of [`torus`] with a third of its faces wound the other way (seeded), which the job
/// turns back in its copy of the triangles.
fn mixed_torus(dir: &Path) -> PathBuf {
    let p = dir.join("mixed.ply");
    let mut m = Shape::Torus { major: 1.0, minor: 0.3 }.mesh(0.02);
    let mut rng = iicurv::mesh::shapes::SplitMix(7);
    m = iicurv::mesh::Mesh::from_triangles(
        m.positions,
        m.triangles.iter().map(|&t| if rng.uniform() < 1.0 / 3.0 { [t[0], t[2], t[1]] } else { t }).collect(),
    );
    write_mesh(&m, &p, false);
    p
}

/// `iicurv curvature` on `input` with a small grid and many tiles, plus `extra` flags.
fn cmd(input: &Path, out: &Path, extra: &[&str]) -> Command {
    let mut c = Command::new(bin());
    c.arg("curvature").arg(input).arg("-o").arg(out).args(["--radius", "0.1,4%", "--voxels-per-radius", "8"]).args(extra);
    c
}

fn ok(c: &mut Command) -> String {
    let o = c.output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(o.status.success(), "{err}");
    err
}

fn with_job<'a>(c: &'a mut Command, job: &Path) -> &'a mut Command {
    c.arg("--job").arg(job)
}

#[test]
fn output_does_not_depend_on_tiles_threads_or_memory() {
    let d = tempfile::tempdir().unwrap();
    let input = torus(d.path());
    let reference = d.path().join("ref.ply");
    ok(&mut cmd(&input, &reference, &["--threads", "2"]));
    let want = std::fs::read(&reference).unwrap();
    for (k, extra) in [
        &["--threads", "1", "--tile-columns", "16"][..],
        &["--threads", "2", "--memory", "200MiB"],
        &["--threads", "2", "--tile-columns", "7", "--progress", "json"],
    ]
    .iter()
    .enumerate()
    {
        let out = d.path().join(format!("o{k}.ply"));
        ok(&mut cmd(&input, &out, extra));
        assert!(std::fs::read(&out).unwrap() == want, "output differs with {extra:?}");
    }
    // No job directory or temporary file is left next to the outputs.
    let names: Vec<String> = std::fs::read_dir(d.path()).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    assert!(names.iter().all(|n| n.ends_with(".ply")), "{names:?}");
}

/// Runs `c` with JSON progress until `stop` accepts a progress line, then kills it with
/// SIGKILL. Returns whether the kill happened before the process finished by itself.
fn kill_when(c: &mut Command, stop: &dyn Fn(&serde_json::Value) -> bool) -> bool {
    let mut child: Child = c.args(["--progress", "json"]).stderr(Stdio::piped()).stdout(Stdio::null()).spawn().unwrap();
    let err = BufReader::new(child.stderr.take().unwrap());
    for line in err.lines() {
        let Ok(line) = line else { break };
        if serde_json::from_str::<serde_json::Value>(&line).is_ok_and(|v| stop(&v)) {
            child.kill().unwrap();
            let st = child.wait().unwrap();
            return !st.success();
        }
    }
    child.wait().unwrap();
    false
}

#[test]
fn resume_after_kill_is_byte_identical() {
    let d = tempfile::tempdir().unwrap();
    let input = mixed_torus(d.path());
    let reference = d.path().join("ref.ply");
    ok(&mut cmd(&input, &reference, &["--tile-columns", "12"]));
    let want = std::fs::read(&reference).unwrap();
    let stage = |name: &'static str, at: u64| move |v: &serde_json::Value| v["stage"] == name && v["done"].as_u64() >= Some(at);
    type Stop = Box<dyn Fn(&serde_json::Value) -> bool>;
    let points: Vec<(&str, Stop)> = vec![
        ("after ingest", Box::new(stage("ingest", 1))),
        ("after the first binning", Box::new(stage("bin", 1))),
        ("after 3 tiles", Box::new(stage("tiles", 3))),
        (
            "half way",
            Box::new(|v: &serde_json::Value| v["stage"] == "tiles" && v["done"].as_u64().unwrap() * 2 >= v["total"].as_u64().unwrap()),
        ),
        ("at output", Box::new(stage("output", 0))),
    ];
    let mut killed = 0;
    for (k, (name, stop)) in points.iter().enumerate() {
        let job = d.path().join(format!("job{k}"));
        let out = d.path().join(format!("out{k}.ply"));
        killed += kill_when(with_job(&mut cmd(&input, &out, &["--threads", "1", "--tile-columns", "12"]), &job), stop) as usize;
        // Kill a second time at the same kind of point during the resumed run, then finish.
        kill_when(with_job(&mut cmd(&input, &out, &["--threads", "1"]), &job), stop);
        let err = ok(with_job(&mut cmd(&input, &out, &[]), &job));
        assert!(std::fs::read(&out).unwrap() == want, "killed {name}: output differs from the uninterrupted run; {err}");
        assert!(err.contains("faces wound against the rest of the surface"), "{err}");
    }
    assert!(killed >= 4, "only {killed} of {} runs were killed before finishing", points.len());
}

#[test]
fn three_concurrent_shards_equal_one_process() {
    let d = tempfile::tempdir().unwrap();
    let input = torus(d.path());
    let reference = d.path().join("ref.ply");
    ok(&mut cmd(&input, &reference, &["--tile-columns", "20"]));

    let job = d.path().join("job");
    let out = d.path().join("sharded.ply");
    let children: Vec<Child> = (1..=3)
        .map(|k| {
            with_job(&mut cmd(&input, &out, &["--threads", "1", "--tile-columns", "20", "--shard", &format!("{k}/3")]), &job)
                .stderr(Stdio::piped())
                .spawn()
                .unwrap()
        })
        .collect();
    for c in children {
        let o = c.wait_with_output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    assert!(std::fs::read(&out).unwrap() == std::fs::read(&reference).unwrap(), "sharded output differs");
    // `merge` writes the same file again.
    let merged = d.path().join("merged.ply");
    let o = Command::new(bin()).args(["merge", "--job"]).arg(&job).arg("-o").arg(&merged).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(std::fs::read(&merged).unwrap() == std::fs::read(&reference).unwrap());
}

#[test]
fn a_second_process_on_the_same_shard_is_refused() {
    let d = tempfile::tempdir().unwrap();
    let input = torus(d.path());
    let job = d.path().join("job");
    let out = d.path().join("o.ply");
    let mut first = with_job(&mut cmd(&input, &out, &["--threads", "1", "--tile-columns", "8", "--progress", "json"]), &job)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(first.stderr.take().unwrap()).lines();
    // Wait until the first process is running tiles, then start a second one.
    assert!(lines.by_ref().map_while(Result::ok).any(|l| l.contains("\"tiles\"")));
    let o = with_job(&mut cmd(&input, &out, &[]), &job).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("already being run by another process") && err.contains("shard-1of1.lock"), "{err}");
    for _ in lines {}
    assert!(first.wait().unwrap().success());
    assert!(out.exists());
}

#[test]
fn changed_input_or_parameters_are_refused_unless_restart() {
    let d = tempfile::tempdir().unwrap();
    let input = torus(d.path());
    let job = d.path().join("job");
    let out = d.path().join("o.ply");
    ok(with_job(&mut cmd(&input, &out, &[]), &job));
    let first = std::fs::read(&out).unwrap();
    // Another radius.
    let o =
        with_job(Command::new(bin()).arg("curvature").arg(&input).arg("-o").arg(&out).args(["--radius", "0.2"]), &job).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1));
    assert!(err.contains("different job") && err.contains("radii") && err.contains("--restart"), "{err}");
    assert!(std::fs::read(&out).unwrap() == first, "a refused run must not touch the output");
    // Another viewpoint.
    let o = with_job(&mut cmd(&input, &out, &["--viewpoint", "0,0,5"]), &job).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.code() == Some(1) && err.contains("viewpoint none (now (0, 0, 5))"), "{err}");
    // Another input under the same name.
    write_mesh(&Shape::Torus { major: 1.0, minor: 0.35 }.mesh(0.02), &input, false);
    let o = with_job(&mut cmd(&input, &out, &[]), &job).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.code() == Some(1) && err.contains("input was"), "{err}");
    // --restart discards the job and computes the new input.
    ok(with_job(&mut cmd(&input, &out, &["--restart"]), &job));
    let fresh = d.path().join("fresh.ply");
    ok(&mut cmd(&input, &fresh, &[]));
    assert!(std::fs::read(&out).unwrap() == std::fs::read(&fresh).unwrap());
}

#[test]
fn plan_prints_without_running() {
    let d = tempfile::tempdir().unwrap();
    let input = torus(d.path());
    let out = d.path().join("o.ply");
    let o = cmd(&input, &out, &["--plan", "--memory", "1GiB"]).output().unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for want in ["scale 0", "scale 1", "tiles", "halo", "MiB per tile", "store", "estimated time"] {
        assert!(text.contains(want), "missing '{want}' in:\n{text}");
    }
    assert!(!out.exists());
}

/// Shards as they would run on separate cluster nodes: one after another, each its own
/// process with its own store file and journal, the output byte for byte a single run's.
#[test]
fn shards_write_separate_stores_and_equal_one_process() {
    let d = tempfile::tempdir().unwrap();
    let input = torus(d.path());
    let reference = d.path().join("ref.ply");
    ok(&mut cmd(&input, &reference, &["--tile-columns", "20"]));
    let job = d.path().join("job");
    let out = d.path().join("sharded.ply");
    for k in [3, 1, 2] {
        ok(with_job(&mut cmd(&input, &out, &["--tile-columns", "20", "--shard", &format!("{k}/3")]), &job));
        assert_eq!(out.exists(), k == 2, "only the last shard writes the output");
    }
    assert!(std::fs::read(&out).unwrap() == std::fs::read(&reference).unwrap(), "sharded output differs");
    for k in 1..=3 {
        let journal = std::fs::read_to_string(job.join(format!("journal-{k}of3.log"))).unwrap();
        let tiles: Vec<usize> = journal.lines().map(|l| l.split(' ').nth(2).unwrap().parse().unwrap()).collect();
        assert!(!tiles.is_empty() && tiles.iter().all(|t| t % 3 == k - 1), "shard {k} journalled {tiles:?}");
        let store = std::fs::metadata(job.join(format!("store-{k}of3.f32"))).unwrap().len();
        let want: u64 = journal.lines().map(|l| l.split(' ').nth(4).unwrap().parse::<u64>().unwrap()).sum();
        assert_eq!(store, 4 * want, "shard {k}'s store holds exactly its own blocks");
    }
    assert!(!job.join("store-1of1.f32").exists());
}
