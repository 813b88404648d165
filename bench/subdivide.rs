//! Scale-benchmark input generator (not a benchmark itself): Loop subdivision of a PLY mesh,
//! `levels` times, then seeded normal noise of `noise` × the mean edge length of the result (a
//! range scanner's noise is tied to its sampling step), written as
//! binary little-endian PLY. Used by `scripts/scale.sh`:
//! `cargo bench --bench subdivide -- IN OUT LEVELS NOISE SEED`.
//!
//! Loop's rules: an edge point is 3/8 (a + b) + 1/8 (c + d) on an edge with two faces, the
//! midpoint otherwise; an old vertex of valence n moves to (1 − nβ) v + β Σ neighbours with
//! β = 3/16 (n = 3) or 3/(8n), and stays put when it touches an edge with other than two faces.
use glam::DVec3;
use iicurv::mesh::{Mesh, read_ply};
use std::io::Write;

fn loop_subdivide(m: &Mesh) -> Mesh {
    let nv = m.positions.len();
    // Edges as sorted (lo, hi, opposite vertex) triples.
    let mut e: Vec<(u32, u32, u32)> = Vec::with_capacity(3 * m.triangles.len());
    for t in &m.triangles {
        for k in 0..3 {
            let (a, b, c) = (t[k], t[(k + 1) % 3], t[(k + 2) % 3]);
            e.push((a.min(b), a.max(b), c));
        }
    }
    e.sort_unstable();
    let mut edges: Vec<(u32, u32)> = Vec::new();
    let mut pos = m.positions.clone();
    let mut nsum = vec![DVec3::ZERO; nv];
    let mut val = vec![0u32; nv];
    let mut fixed = vec![false; nv];
    let mut i = 0;
    while i < e.len() {
        let mut j = i;
        while j < e.len() && (e[j].0, e[j].1) == (e[i].0, e[i].1) {
            j += 1;
        }
        let (a, b) = (e[i].0 as usize, e[i].1 as usize);
        let (pa, pb) = (m.positions[a], m.positions[b]);
        let p = if j - i == 2 {
            0.375 * (pa + pb) + 0.125 * (m.positions[e[i].2 as usize] + m.positions[e[i + 1].2 as usize])
        } else {
            fixed[a] = true;
            fixed[b] = true;
            0.5 * (pa + pb)
        };
        edges.push((e[i].0, e[i].1));
        pos.push(p);
        nsum[a] += pb;
        nsum[b] += pa;
        val[a] += 1;
        val[b] += 1;
        i = j;
    }
    for v in 0..nv {
        let n = val[v] as f64;
        if !fixed[v] && n >= 3.0 {
            let beta = if n == 3.0 { 3.0 / 16.0 } else { 3.0 / (8.0 * n) };
            pos[v] = (1.0 - n * beta) * m.positions[v] + beta * nsum[v];
        }
    }
    let mid = |a: u32, b: u32| (nv + edges.binary_search(&(a.min(b), a.max(b))).unwrap()) as u32;
    let mut tris = Vec::with_capacity(4 * m.triangles.len());
    for &[a, b, c] in &m.triangles {
        let (ab, bc, ca) = (mid(a, b), mid(b, c), mid(c, a));
        tris.extend([[a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca]]);
    }
    Mesh::from_triangles(pos, tris)
}

fn main() {
    let a: Vec<String> = std::env::args().filter(|s| s != "--bench").collect();
    if a.len() < 6 {
        eprintln!("usage: subdivide IN OUT LEVELS NOISE SEED");
        std::process::exit(2);
    }
    let (mut m, _) = read_ply(a[1].as_ref()).unwrap();
    m = Mesh::from_triangles(m.positions, m.triangles);
    for _ in 0..a[3].parse::<usize>().unwrap() {
        m = loop_subdivide(&m);
    }
    let mean_edge = m.triangles.iter().map(|t| (m.positions[t[0] as usize] - m.positions[t[1] as usize]).length()).sum::<f64>()
        / m.triangles.len() as f64;
    let sigma = a[4].parse::<f64>().unwrap() * mean_edge;
    m = m.with_normal_noise(sigma, a[5].parse().unwrap());
    let mut w = std::io::BufWriter::with_capacity(1 << 22, std::fs::File::create(&a[2]).unwrap());
    write!(w, "ply\nformat binary_little_endian 1.0\ncomment Loop subdivision x{} of {} with normal noise {}\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\nelement face {}\nproperty list uchar int vertex_indices\nend_header\n", a[3], a[1], a[4], m.positions.len(), m.triangles.len()).unwrap();
    for p in &m.positions {
        for c in p.to_array() {
            w.write_all(&(c as f32).to_le_bytes()).unwrap();
        }
    }
    for t in &m.triangles {
        w.write_all(&[3u8]).unwrap();
        for &i in t {
            w.write_all(&(i as i32).to_le_bytes()).unwrap();
        }
    }
    eprintln!("{}: {} vertices, {} triangles", a[2], m.positions.len(), m.triangles.len());
}
