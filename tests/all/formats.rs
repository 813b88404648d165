//! Input formats through the one reader dispatch: OBJ, OFF and STL (binary and ASCII) written
//! from a mesh read back as the same mesh as its PLY (STL: the same triangles after welding),
//! gzip and zstd as the plain file, and malformed files named by file, element and line or byte.
use super::util::write_mesh;
use iicurv::mesh::shapes::Shape;
use iicurv::mesh::{Mesh, read_mesh};
use std::fmt::Write as _;
use std::io::Write as _;
use std::path::Path;

fn obj(m: &Mesh) -> String {
    let mut s = String::from("# written by the test\nmtllib x.mtl\no torus\n");
    for p in &m.positions {
        writeln!(s, "v {} {} {}", p.x, p.y, p.z).unwrap();
        writeln!(s, "vn 0 0 1").unwrap();
    }
    for (i, t) in m.triangles.iter().enumerate() {
        // Every index form: plain, with texture, with normal, both, and relative to the end.
        let n = m.positions.len() as i64;
        let w: Vec<String> = match i % 4 {
            0 => t.iter().map(|&v| format!("{}", v + 1)).collect(),
            1 => t.iter().map(|&v| format!("{}/1", v + 1)).collect(),
            2 => t.iter().map(|&v| format!("{}//1", v + 1)).collect(),
            _ => t.iter().map(|&v| format!("{}/1/1", v as i64 - n)).collect(),
        };
        writeln!(s, "f {}\r", w.join(" ")).unwrap();
    }
    s
}

fn off(m: &Mesh) -> String {
    let mut s = format!("OFF\n# a comment\n{} {} 0\n", m.positions.len(), m.triangles.len());
    for p in &m.positions {
        writeln!(s, "{} {} {}", p.x, p.y, p.z).unwrap();
    }
    for t in &m.triangles {
        writeln!(s, "3 {} {} {} 255 0 0", t[0], t[1], t[2]).unwrap();
    }
    s
}

fn stl_binary(m: &Mesh) -> Vec<u8> {
    let mut b = b"solid but binary".to_vec();
    b.resize(80, b' ');
    b.extend((m.triangles.len() as u32).to_le_bytes());
    for t in &m.triangles {
        b.extend([0u8; 12]);
        for &v in t {
            for c in m.positions[v as usize].to_array() {
                b.extend((c as f32).to_le_bytes());
            }
        }
        b.extend([0u8; 2]);
    }
    b
}

fn stl_ascii(m: &Mesh) -> String {
    let mut s = String::from("solid torus\n");
    for t in &m.triangles {
        s.push_str("  facet normal 0 0 1\n    outer loop\n");
        for &v in t {
            let p = m.positions[v as usize];
            writeln!(s, "      vertex {} {} {}", p.x as f32, p.y as f32, p.z as f32).unwrap();
        }
        s.push_str("    endloop\n  endfacet\n");
    }
    s + "endsolid torus\n"
}

fn write(dir: &Path, name: &str, bytes: &[u8]) -> std::path::PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

fn gz(b: &[u8]) -> Vec<u8> {
    let mut e = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
    e.write_all(b).unwrap();
    e.finish().unwrap()
}

#[test]
fn obj_off_stl_and_compressed_files_read_as_the_ply_does() {
    let dir = tempfile::tempdir().unwrap();
    let ply = dir.path().join("t.ply");
    write_mesh(&Shape::Torus { major: 1.0, minor: 0.4 }.mesh(0.08), &ply, false);
    let (m, st) = read_mesh(&ply).unwrap();
    assert_eq!(st.path_used, "mapped");
    let plain = std::fs::read(&ply).unwrap();
    let same = |p: &Path, used: &str| {
        let (r, st) = read_mesh(p).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(st.path_used, used, "{}", p.display());
        assert!(r.positions == m.positions && r.triangles == m.triangles, "{}: not the PLY's mesh", p.display());
        st
    };
    same(&write(dir.path(), "t.obj", obj(&m).as_bytes()), "obj");
    same(&write(dir.path(), "t.off", off(&m).as_bytes()), "off");
    let st = same(&write(dir.path(), "t.ply.gz", &gz(&plain)), "mapped");
    assert_eq!(st.compression, Some("gzip"));
    let st = same(&write(dir.path(), "t.ply.zst", &zstd::encode_all(&plain[..], 3).unwrap()), "mapped");
    assert_eq!(st.compression, Some("zstd"));
    same(&write(dir.path(), "any-name", &gz(obj(&m).as_bytes())), "obj");
    // STL: the triangles' corners, welded back into one vertex per position.
    for (name, bytes) in [("t.stl", stl_binary(&m)), ("ta.stl", stl_ascii(&m).into_bytes())] {
        let (r, st) = read_mesh(&write(dir.path(), name, &bytes)).unwrap();
        let w = st.welded.unwrap();
        assert_eq!((w.corners, w.vertices, r.positions.len()), (3 * m.triangles.len(), m.positions.len(), m.positions.len()), "{name}");
        let corners = |x: &Mesh| x.triangles.iter().map(|t| t.map(|v| x.positions[v as usize].to_array())).collect::<Vec<_>>();
        assert!(corners(&r) == corners(&m), "{name}: not the PLY's triangles");
        assert!(st.note().unwrap().contains("STL corners welded into"), "{name}");
    }
}

#[test]
fn malformed_files_name_the_file_element_and_line_or_byte() {
    let dir = tempfile::tempdir().unwrap();
    let m = Shape::Sphere { radius: 1.0 }.mesh(0.5);
    let text = obj(&m);
    let nv = m.positions.len();
    let off_lines: Vec<String> = off(&m).lines().map(String::from).collect();
    let short_off = off_lines[..off_lines.len() - 1].join("\n");
    let mut nan_off = off_lines.clone();
    nan_off[3] = "nan 0 0".into();
    let nan_off = nan_off.join("\n");
    for (name, bytes, want) in [
        (
            "bad-index.obj",
            format!("{text}f 1 2 {}\n", nv + 1).into_bytes(),
            format!("refers to vertex {} but the file has {nv} vertices", nv + 1),
        ),
        ("bad-number.obj", text.replacen("v ", "v 1.0x ", 1).into_bytes(), "line 4: '1.0x' is not a number".into()),
        ("short.off", short_off.into_bytes(), format!("ends before face {} of the {}", m.triangles.len() - 1, m.triangles.len())),
        ("zero.obj", format!("{text}f 0 1 2\n").into_bytes(), "refers to vertex 0".into()),
        ("nan.off", nan_off.into_bytes(), "vertex 0 (byte/line line 4) has a non-finite coordinate".into()),
        ("cut.stl", stl_binary(&m)[..200].to_vec(), "file ends at byte 200".into()),
        (
            "loop.stl",
            stl_ascii(&m).replacen("    endloop", "      vertex 0 0 0\n    endloop", 1).into_bytes(),
            "a loop of 4 vertices".into(),
        ),
        ("broken.ply.gz", gz(b"ply\nformat ascii 1.0\n")[..12].to_vec(), "gzip stream".into()),
    ] {
        let p = write(dir.path(), name, &bytes);
        let e = read_mesh(&p).map(|_| ()).unwrap_err().to_string();
        assert!(e.contains(name) && e.contains(&want), "{name}: {e}");
    }
    // A face line's error names its line.
    let p = write(dir.path(), "l.obj", format!("{text}f 1 2 x\n").as_bytes());
    let e = read_mesh(&p).map(|_| ()).unwrap_err().to_string();
    assert!(e.contains(&format!("line {}", text.lines().count() + 1)), "{e}");
}
