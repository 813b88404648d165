//! Mesh read throughput through the reader dispatch on a generated 2.6M-triangle sphere written
//! as PLY binary little-endian (mapped path), binary big-endian and ASCII (ply-rs-bw path), OBJ,
//! OFF, binary and ASCII STL (welded), and the little-endian PLY gzip- and zstd-compressed; and
//! on the shared meshes when present. Run by `scripts/bench.sh`.
use iicurv::mesh::read_mesh;
use iicurv::mesh::shapes::icosphere;
use std::io::Write;

fn main() {
    let mesh = icosphere(1.0, 9);
    let dir = tempfile::tempdir().unwrap();
    let le = dir.path().join("le.ply");
    let mut f = std::io::BufWriter::new(std::fs::File::create(&le).unwrap());
    iicurv::output::ply::write_mesh(&mut f, mesh.polygon_mesh(), false).unwrap();
    f.flush().unwrap();
    drop(f);
    // Big-endian copy of the same data, converted field by field.
    let bytes = std::fs::read(&le).unwrap();
    let hdr = bytes.windows(11).position(|w| w == b"end_header\n").unwrap() + 11;
    let mut be = String::from_utf8_lossy(&bytes[..hdr]).replace("binary_little_endian", "binary_big_endian").into_bytes();
    let nv = mesh.positions.len();
    for c in bytes[hdr..hdr + nv * 12].chunks(4) {
        be.extend(c.iter().rev());
    }
    for face in bytes[hdr + nv * 12..].chunks(13) {
        be.push(face[0]);
        for c in face[1..].chunks(4) {
            be.extend(c.iter().rev());
        }
    }
    let bep = dir.path().join("be.ply");
    std::fs::write(&bep, &be).unwrap();
    let asc = dir.path().join("ascii.ply");
    let mut f = std::io::BufWriter::new(std::fs::File::create(&asc).unwrap());
    iicurv::output::ply::write_mesh(&mut f, mesh.polygon_mesh(), true).unwrap();
    f.flush().unwrap();
    drop(f);
    let (mut obj, mut off) = (String::new(), format!("OFF\n{} {} 0\n", nv, mesh.triangles.len()));
    let mut stl = b"binary".to_vec();
    stl.resize(80, b' ');
    stl.extend((mesh.triangles.len() as u32).to_le_bytes());
    let mut stla = String::from("solid s\n");
    for p in &mesh.positions {
        let p = p.as_vec3();
        obj += &format!("v {} {} {}\n", p.x, p.y, p.z);
        off += &format!("{} {} {}\n", p.x, p.y, p.z);
    }
    for t in &mesh.triangles {
        obj += &format!("f {} {} {}\n", t[0] + 1, t[1] + 1, t[2] + 1);
        off += &format!("3 {} {} {}\n", t[0], t[1], t[2]);
        stl.extend([0u8; 12]);
        stla += "facet normal 0 0 0\nouter loop\n";
        for &v in t {
            let p = mesh.positions[v as usize].as_vec3();
            stl.extend(bytemuck::bytes_of(&p.to_array()));
            stla += &format!("vertex {} {} {}\n", p.x, p.y, p.z);
        }
        stl.extend([0u8; 2]);
        stla += "endloop\nendfacet\n";
    }
    let put = |name: &str, b: &[u8]| {
        let p = dir.path().join(name);
        std::fs::write(&p, b).unwrap();
        p
    };
    let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
    gz.write_all(&bytes).unwrap();
    println!("| file | MB | path | MB/s | M triangles/s |");
    println!("|---|---|---|---|---|");
    let mut files: Vec<(String, std::path::PathBuf)> = vec![
        ("generated, PLY binary LE".into(), le),
        ("generated, PLY binary BE".into(), bep),
        ("generated, PLY ASCII".into(), asc),
        ("generated, OBJ".into(), put("s.obj", obj.as_bytes())),
        ("generated, OFF".into(), put("s.off", off.as_bytes())),
        ("generated, STL binary".into(), put("s.stl", &stl)),
        ("generated, STL ASCII".into(), put("sa.stl", stla.as_bytes())),
        ("generated, PLY binary LE, gzip".into(), put("s.ply.gz", &gz.finish().unwrap())),
        ("generated, PLY binary LE, zstd".into(), put("s.ply.zst", &zstd::encode_all(&bytes[..], 3).unwrap())),
    ];
    let shared = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/meshes");
    for name in ["armadillo.ply", "rangescan-face000.ply", "raw/bunny-8k-ascii.ply", "raw/airplane-double-colour.ply"] {
        if shared.join(name).exists() {
            files.push((name.into(), shared.join(name)));
        }
    }
    for (name, p) in files {
        let (m, _) = read_mesh(&p).unwrap(); // warm the page cache
        let best = (0..3).map(|_| read_mesh(&p).unwrap().1).max_by(|a, b| a.mb_per_s().total_cmp(&b.mb_per_s())).unwrap();
        let path = match best.compression {
            Some(c) => format!("{}, {c}", best.path_used),
            None => best.path_used.to_owned(),
        };
        let mtps = m.triangles.len() as f64 / best.seconds / 1e6;
        println!("| {name} | {:.1} | {path} | {:.0} | {mtps:.1} |", best.bytes as f64 / 1e6, best.mb_per_s());
    }
}
