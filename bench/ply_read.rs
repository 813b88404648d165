//! PLY read throughput of both reader paths on a generated 2.6M-triangle sphere written as
//! binary little-endian (mapped path), binary big-endian and ASCII (ply-rs-bw path), and on
//! the shared meshes when present. Run by `scripts/bench.sh`.
use iicurv::mesh::read_ply;
use iicurv::mesh::shapes::icosphere;
use iicurv::output::ply::write_ply;
use iicurv::store::NoValues;
use std::io::Write;

fn main() {
    let mesh = icosphere(1.0, 9);
    let dir = tempfile::tempdir().unwrap();
    let le = dir.path().join("le.ply");
    let mut f = std::io::BufWriter::new(std::fs::File::create(&le).unwrap());
    write_ply(&mut f, mesh.polygon_mesh(), &NoValues, &iicurv::output::view::View::NONE, &[], false).unwrap();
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
    write_ply(&mut f, mesh.polygon_mesh(), &NoValues, &iicurv::output::view::View::NONE, &[], true).unwrap();
    f.flush().unwrap();
    drop(f);
    println!("| file | MB | path | MB/s |");
    println!("|---|---|---|---|");
    let mut files: Vec<(String, std::path::PathBuf)> =
        vec![("generated, binary LE".into(), le), ("generated, binary BE".into(), bep), ("generated, ASCII".into(), asc)];
    let shared = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/meshes");
    for name in ["armadillo.ply", "rangescan-face000.ply", "raw/bunny-8k-ascii.ply", "raw/airplane-double-colour.ply"] {
        if shared.join(name).exists() {
            files.push((name.into(), shared.join(name)));
        }
    }
    for (name, p) in files {
        let _ = read_ply(&p).unwrap(); // warm the page cache
        let best = (0..3).map(|_| read_ply(&p).unwrap().1).max_by(|a, b| a.mb_per_s().total_cmp(&b.mb_per_s())).unwrap();
        println!("| {name} | {:.1} | {} | {:.0} |", best.bytes as f64 / 1e6, best.path_used, best.mb_per_s());
    }
}
