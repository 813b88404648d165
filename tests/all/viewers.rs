//! What viewers and pipelines get: the PLY's standard properties (normals, quality, colours)
//! hold the named fields they come from, the format follows the output's extension, `-o -`
//! streams the CSV, and bad field names or extensions fail before any work.
use super::util::{bin, iicurv, write_mesh};
use iicurv::mesh::ply_props::read_vertex_columns;
use iicurv::mesh::shapes::Shape;
use std::process::Command;

/// Runs the binary with `args`, which must fail, and returns its stderr.
fn failing(args: &[&dyn AsRef<std::ffi::OsStr>]) -> String {
    let o = Command::new(bin()).args(args.iter().map(|a| a.as_ref())).output().unwrap();
    assert!(!o.status.success(), "{:?} succeeded", args.iter().map(|a| a.as_ref()).collect::<Vec<_>>());
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn columns(path: &std::path::Path, names: &[&str]) -> Vec<Vec<f32>> {
    read_vertex_columns(path, &names.iter().map(|s| s.to_string()).collect::<Vec<_>>()).unwrap().1
}

/// NaN-aware bitwise equality of two columns.
fn same(a: &[f32], b: &[f32]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits() || (x.is_nan() && y.is_nan()))
}

#[test]
fn ply_carries_normals_quality_and_colours_of_the_named_fields() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("torus.ply");
    write_mesh(&Shape::Torus { major: 1.0, minor: 0.7 }.mesh(0.05), &input, false);
    let out = dir.path().join("k.ply");
    iicurv(&[&"curvature", &input, &"-o", &out, &"--radius", &"0.2,0.3", &"--progress", &"none"]);
    let c = columns(&out, &["nx", "ny", "nz", "quality", "red", "green", "blue", "ball_nx_r0", "ball_ny_r0", "ball_nz_r0", "ball_H_r0"]);
    for k in 0..3 {
        assert!(same(&c[k], &c[7 + k]), "n{k} is the first scale's normal");
    }
    assert!(same(&c[3], &c[10]), "quality is H at the first scale");
    // This torus has H > 0 outside and H < 0 around the inner equator (k = 1/0.7 and -1/0.3):
    // red above 0, blue below.
    let (mut pos, mut neg) = (0, 0);
    for (v, ((&h, &r), &b)) in c[10].iter().zip(&c[4]).zip(&c[6]).enumerate() {
        if h > 0.3 {
            assert!(r > b, "vertex {v}: H {h}, red {r}, blue {b}");
            pos += 1;
        } else if h < -0.3 {
            assert!(b > r, "vertex {v}: H {h}, red {r}, blue {b}");
            neg += 1;
        }
    }
    assert!(pos > 100 && neg > 100, "{pos} convex, {neg} saddle vertices");
    // Other fields by short or full name, and none at all.
    let out2 = dir.path().join("k2.ply");
    iicurv(&[
        &"curvature",
        &input,
        &"-o",
        &out2,
        &"--radius",
        &"0.2,0.3",
        &"--quality",
        &"ball_K_r1",
        &"--color",
        &"none",
        &"--progress",
        &"none",
    ]);
    let c = columns(&out2, &["quality", "ball_K_r1"]);
    assert!(same(&c[0], &c[1]));
    let (header, _) = read_vertex_columns(&out2, &[]).unwrap();
    assert!(header.iter().any(|l| l == "quality: ball_K_r1"), "{header:?}");
    let e = read_vertex_columns(&out2, &["red".to_string()]).unwrap_err().to_string();
    assert!(e.contains("red"), "{e}");
}

#[test]
fn the_format_follows_the_extension_and_dash_streams_csv() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("s.ply");
    write_mesh(&Shape::Sphere { radius: 1.0 }.mesh(0.1), &input, false);
    let csv = dir.path().join("k.CSV");
    let args = ["--radius", "0.3", "--progress", "none"];
    iicurv(&[&"curvature", &input, &"-o", &csv, &args[0], &args[1], &args[2], &args[3]]);
    let text = std::fs::read_to_string(&csv).unwrap();
    assert!(text.starts_with("vertex,x,y,z,ball_k1_r0"), "{}", &text[..60]);
    let (stdout, _) = iicurv(&[&"curvature", &input, &"-o", &"-", &args[0], &args[1], &args[2], &args[3]]);
    assert_eq!(stdout, text, "-o - is the CSV on standard output");
    assert!(!dir.path().join("-").exists());
    // An unknown extension, a field that is not there, and view flags on CSV: refused up front.
    let bad = dir.path().join("k.xyz");
    for (out, extra, want) in [
        (&bad, &[][..], "cannot tell the output format"),
        (&dir.path().join("k.ply"), &["--quality", "k7"][..], "--quality k7: no such output field"),
        (&csv, &["--color", "H"][..], "--quality and --color are PLY properties"),
    ] {
        let mut a: Vec<&dyn AsRef<std::ffi::OsStr>> = vec![&"curvature", &input, &"-o", out, &args[0], &args[1]];
        a.extend(extra.iter().map(|s| s as &dyn AsRef<std::ffi::OsStr>));
        let err = failing(&a);
        assert!(err.contains(want), "{want}: {err}");
    }
    assert!(!bad.exists() && !dir.path().join("k.ply").exists());
    let obj = dir.path().join("c.obj");
    iicurv(&[&"curves", &input, &"-o", &obj, &"--radius", &"0.3", &"--progress", &"none"]);
    assert!(std::fs::read_to_string(&obj).unwrap().starts_with("# iicurv"), "curves -o c.obj writes OBJ");
}

/// `--summary json`: a warning object per warning and a summary whose percentiles of k1, k2 and
/// H are those of the output's own columns (every vertex is sampled below 2²⁰), with NaN and
/// flag counts, stage times and memory.
#[test]
fn json_summary_percentiles_are_the_outputs() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("e.ply");
    write_mesh(&Shape::Ellipsoid { a: 1.0, b: 0.7, c: 0.5 }.mesh(0.08), &input, false);
    let csv = dir.path().join("e.csv");
    let (_, err) = iicurv(&[&"curvature", &input, &"-o", &csv, &"--radius", &"0.2,0.3", &"--summary", &"json", &"--progress", &"none"]);
    let last: serde_json::Value = serde_json::from_str(err.lines().last().unwrap()).unwrap();
    assert_eq!(last["event"], "summary", "{err}");
    let text = std::fs::read_to_string(&csv).unwrap();
    let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    let rows: Vec<Vec<f64>> = text.lines().skip(1).map(|l| l.split(',').map(|x| x.parse().unwrap()).collect()).collect();
    assert_eq!(last["vertices"], rows.len());
    for (s, scale) in last["scales"].as_array().unwrap().iter().enumerate() {
        assert_eq!(scale["nan"], 0);
        for f in ["k1", "k2", "H"] {
            let c = header.iter().position(|h| *h == format!("ball_{f}_r{s}")).unwrap();
            let mut x: Vec<f64> = rows.iter().map(|r| r[c]).collect();
            x.sort_by(f64::total_cmp);
            for q in [1, 5, 25, 50, 75, 95, 99] {
                let want = x[((x.len() - 1) as f64 * q as f64 / 100.0).round() as usize];
                assert_eq!(scale[f][format!("p{q}")].as_f64().unwrap() as f32, want as f32, "scale {s} {f} p{q}");
            }
        }
    }
    assert!(last["stages_s"]["tiles"].as_f64().unwrap() > 0.0 && last["peak_resident_bytes"].as_u64().unwrap() > 0, "{last}");
    // The curves' summary: as many curves as the OBJ has lines, two ends each.
    let obj = dir.path().join("c.obj");
    let (_, err) = iicurv(&[&"curves", &input, &"-o", &obj, &"--radius", &"0.2", &"--summary", &"json", &"--progress", &"none"]);
    let last: serde_json::Value = serde_json::from_str(err.lines().last().unwrap()).unwrap();
    let lines = std::fs::read_to_string(&obj).unwrap().lines().filter(|l| l.starts_with("l ")).count();
    let ends: u64 = last["ends"].as_object().unwrap().values().map(|v| v.as_u64().unwrap()).sum();
    assert!(lines > 0 && last["curves"] == lines && ends == 2 * lines as u64, "{lines} lines: {last}");
}

/// `iicurv render`: a PNG of the stated size, red where K > 0 and blue where K < 0 on a torus;
/// unknown fields and names refused.
#[test]
fn render_colours_the_field_and_greys_missing_values() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("torus.ply");
    write_mesh(&Shape::Torus { major: 1.0, minor: 0.7 }.mesh(0.06), &input, false);
    let result = dir.path().join("k.ply");
    iicurv(&[&"curvature", &input, &"-o", &result, &"--radius", &"0.2", &"--progress", &"none"]);
    let png = dir.path().join("k.png");
    iicurv(&[&"render", &result, &"-o", &png, &"--field", &"K", &"--size", &"128"]);
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&png).unwrap()));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    assert_eq!((info.width, info.height), (2 * 128 + 260, 2 * 128));
    // The views only (the colour bar shows both colours by itself).
    let (mut red, mut blue) = (0, 0);
    for y in 0..256 {
        for x in 0..256 {
            let o = 3 * (y * info.width as usize + x);
            let [r, _, b] = [buf[o], buf[o + 1], buf[o + 2]];
            red += (r as i32 > b as i32 + 40) as usize;
            blue += (b as i32 > r as i32 + 40) as usize;
        }
    }
    assert!(red > 500 && blue > 500, "{red} red, {blue} blue pixels");
    for (args, want) in [(vec!["--field", "k7"], "--field k7: no such output field"), (vec!["-o", "x.jpg"], "end the name in .png")] {
        let mut a: Vec<&dyn AsRef<std::ffi::OsStr>> = vec![&"render", &result];
        if args[0] != "-o" {
            a.extend([&"-o" as &dyn AsRef<std::ffi::OsStr>, &png]);
        }
        a.extend(args.iter().map(|s| s as &dyn AsRef<std::ffi::OsStr>));
        let err = failing(&a);
        assert!(err.contains(want), "{want}: {err}");
    }
}

/// A PLY input with a scan's colours, a `ushort` confidence and a signed `int` beside `x y z`
/// (interleaved with them), binary or ASCII.
fn scan_with_properties(mesh: &iicurv::mesh::Mesh, path: &std::path::Path, ascii: bool) -> Vec<[f64; 5]> {
    use std::io::Write;
    let props: Vec<[f64; 5]> = (0..mesh.positions.len())
        .map(|v| [(v % 256) as f64, (v * 7 % 256) as f64, 255.0, (v * 13 % 65536) as f64, v as f64 - 5e4])
        .collect();
    let mut b = format!(
        "ply\nformat {} 1.0\nelement vertex {}\nproperty float x\nproperty uchar red\nproperty float y\nproperty uchar green\nproperty uchar blue\nproperty float z\nproperty ushort confidence\nproperty int id\nelement face {}\nproperty list uchar int vertex_indices\nend_header\n",
        if ascii { "ascii" } else { "binary_little_endian" },
        mesh.positions.len(),
        mesh.triangles.len()
    )
    .into_bytes();
    for (p, q) in mesh.positions.iter().zip(&props) {
        let (x, y, z) = (p.x as f32, p.y as f32, p.z as f32);
        if ascii {
            writeln!(b, "{x} {} {y} {} {} {z} {} {}", q[0], q[1], q[2], q[3], q[4]).unwrap();
        } else {
            b.extend(x.to_le_bytes());
            b.push(q[0] as u8);
            b.extend(y.to_le_bytes());
            b.extend([q[1] as u8, q[2] as u8]);
            b.extend(z.to_le_bytes());
            b.extend((q[3] as u16).to_le_bytes());
            b.extend((q[4] as i32).to_le_bytes());
        }
    }
    for t in &mesh.triangles {
        if ascii {
            writeln!(b, "3 {} {} {}", t[0], t[1], t[2]).unwrap();
        } else {
            b.push(3);
            t.iter().for_each(|&i| b.extend((i as i32).to_le_bytes()));
        }
    }
    std::fs::write(path, b).unwrap();
    props
}

#[test]
fn input_properties_are_kept_on_request() {
    let dir = tempfile::tempdir().unwrap();
    let mesh = Shape::Torus { major: 1.0, minor: 0.5 }.mesh(0.06);
    let header = |p: &std::path::Path| {
        let b = std::fs::read(p).unwrap();
        String::from_utf8_lossy(&b[..b.windows(10).position(|w| w == b"end_header").unwrap()]).into_owned()
    };
    for input_ascii in [false, true] {
        let input = dir.path().join(format!("scan-{input_ascii}.ply"));
        let want = scan_with_properties(&mesh, &input, input_ascii);
        for out in ["k.ply", "k-ascii.ply", "k.csv"] {
            let out = dir.path().join(out);
            let mut args: Vec<&dyn AsRef<std::ffi::OsStr>> =
                vec![&"curvature", &input, &"-o", &out, &"--radius", &"0.2", &"--progress", &"none", &"--keep", &"color,confidence,id"];
            if out.ends_with("k-ascii.ply") {
                args.push(&"--ascii");
            }
            iicurv(&args);
            let got: Vec<Vec<f32>> = if out.extension().unwrap() == "csv" {
                let text = std::fs::read_to_string(&out).unwrap();
                let mut lines = text.lines();
                let head: Vec<&str> = lines.next().unwrap().split(',').collect();
                assert_eq!(&head[head.len() - 5..], ["red", "green", "blue", "confidence", "id"], "kept columns last");
                let rows: Vec<Vec<f32>> = lines.map(|l| l.rsplitn(6, ',').take(5).map(|x| x.parse().unwrap()).collect()).collect();
                (0..5).map(|k| rows.iter().map(|r| r[4 - k]).collect()).collect()
            } else {
                let h = header(&out);
                for p in [
                    "property uchar red",
                    "property uchar green",
                    "property uchar blue",
                    "property ushort confidence",
                    "property int id",
                    "property float quality",
                ] {
                    assert_eq!(h.matches(p).count(), 1, "{p} once in\n{h}");
                }
                assert!(!h.contains("comment red green blue"), "the kept colours replace the colour map:\n{h}");
                columns(&out, &["red", "green", "blue", "confidence", "id"])
            };
            for (k, col) in got.iter().enumerate() {
                assert_eq!(col.len(), want.len());
                for (v, (&g, w)) in col.iter().zip(&want).enumerate() {
                    assert_eq!(g as f64, w[k], "{}: column {k} of vertex {v}", out.display());
                }
            }
        }
    }
    // `all` keeps every property but x y z; a name the input lacks, a kept colour against
    // --color, or a non-PLY input fail at once, naming the property or the file, with no
    // output and no job left behind.
    let input = dir.path().join("scan-false.ply");
    let out = dir.path().join("all.ply");
    iicurv(&[&"curvature", &input, &"-o", &out, &"--radius", &"0.2", &"--progress", &"none", &"--keep", &"all"]);
    let h = header(&out);
    assert_eq!(h.matches("property float x").count(), 1);
    assert!(h.contains("property ushort confidence\nproperty int id\nelement face"), "{h}");
    let before: Vec<_> = std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
    let bad = dir.path().join("bad.ply");
    let e = failing(&[&"curvature", &input, &"-o", &bad, &"--radius", &"0.2", &"--keep", &"color,intensity"]);
    assert!(e.contains("intensity") && e.contains(&input.display().to_string()) && e.contains("confidence id"), "{e}");
    let e = failing(&[&"curvature", &input, &"-o", &bad, &"--radius", &"0.2", &"--keep", &"color", &"--color", &"k1"]);
    assert!(e.contains("--color"), "{e}");
    let obj = dir.path().join("t.obj");
    let text: String = mesh.positions.iter().map(|p| format!("v {} {} {}\n", p.x, p.y, p.z)).collect::<String>()
        + &mesh.triangles.iter().map(|t| format!("f {} {} {}\n", t[0] + 1, t[1] + 1, t[2] + 1)).collect::<String>();
    std::fs::write(&obj, text).unwrap();
    let e = failing(&[&"curvature", &obj, &"-o", &bad, &"--radius", &"0.2", &"--keep", &"all"]);
    assert!(e.contains("PLY input") && e.contains("t.obj"), "{e}");
    let after: Vec<_> = std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert_eq!(before.len() + 1, after.len(), "only t.obj was added: {after:?}");
}

/// `--scalar-prefix` names every field `scalar_<name>` (what CloudCompare loads as a scalar
/// field) and nothing else; iicurv's own readers give the same curves and the same preview from
/// it as from the plain names.
#[test]
fn scalar_prefixed_results_read_back_as_the_plain_ones() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("torus.ply");
    write_mesh(&Shape::Torus { major: 1.0, minor: 0.5 }.mesh(0.06), &input, false);
    let (plain, prefixed) = (dir.path().join("k.ply"), dir.path().join("k-cc.ply"));
    for (out, extra) in [(&plain, None), (&prefixed, Some("--scalar-prefix"))] {
        let mut args: Vec<&dyn AsRef<std::ffi::OsStr>> =
            vec![&"curvature", &input, &"-o", out, &"--radius", &"0.25", &"--progress", &"none"];
        args.extend(extra.iter().map(|e| e as &dyn AsRef<std::ffi::OsStr>));
        iicurv(&args);
    }
    let names =
        |p: &std::path::Path| iicurv::mesh::ply_props::vertex_properties(p).unwrap().2.into_iter().map(|p| p.name).collect::<Vec<_>>();
    let (a, b) = (names(&plain), names(&prefixed));
    assert_eq!(a.len(), b.len());
    for (a, b) in a.iter().zip(&b) {
        let field = a.starts_with("ball_");
        assert_eq!(*b, if field { format!("scalar_{a}") } else { a.clone() }, "{a} / {b}");
    }
    assert!(same(&columns(&plain, &["ball_k1_r0"])[0], &columns(&prefixed, &["scalar_ball_k1_r0"])[0]));
    let mut outs = Vec::new();
    for r in [&plain, &prefixed] {
        let (c, png) = (dir.path().join("c.ply"), dir.path().join("v.png"));
        iicurv(&[&"curves", r, &"--from-result", &"--radius", &"0.25", &"-o", &c, &"--progress", &"none"]);
        iicurv(&[&"render", r, &"-o", &png, &"--field", &"k1"]);
        outs.push((std::fs::read(&c).unwrap(), std::fs::read(&png).unwrap()));
    }
    assert!(outs[0] == outs[1], "curves and preview differ between the plain and the prefixed result");
}
