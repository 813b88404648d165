//! STL input, binary and ASCII. STL stores each triangle's three corners on their own, so the
//! corners are welded into shared vertices: corners that round to the same point of a grid of
//! step [`WELD`] × the bounding-box diagonal become one vertex, in order of first appearance.
//! [`Welded`] says how many corners became how many vertices. The facet normals are not used
//! (the solid is found from the faces' orientation, as for every format).
//!
//! A binary file is 80 header bytes, a `u32` triangle count and 50 bytes per triangle; one that
//! starts with `solid` is read as ASCII only when a `facet` follows in its first kilobyte (some
//! exporters begin binary headers with `solid`).

use super::text::{error, lines, point, words};
use super::{MeshError, MeshSink};
use glam::DVec3;
use rustc_hash::FxHashMap as HashMap;
use std::path::Path;

/// The welding grid's step, relative to the bounding-box diagonal.
pub const WELD: f64 = 1e-6;

/// How the corners were welded.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Welded {
    /// Corners read (3 per triangle).
    pub corners: usize,
    /// Vertices they became.
    pub vertices: usize,
    /// The grid step, world units.
    pub tolerance: f64,
}

/// Whether `bytes` is an ASCII STL file (see the module doc).
pub fn is_ascii(bytes: &[u8]) -> bool {
    let head = &bytes[..bytes.len().min(1024)];
    head.trim_ascii_start().starts_with(b"solid") && head.windows(5).any(|w| w == b"facet")
}

/// Whether `bytes` looks like a binary STL file: at least a header and a count, and `solid`
/// at its start only with no `facet` in its first kilobyte.
pub fn is_binary(bytes: &[u8]) -> bool {
    bytes.len() >= 84 && !is_ascii(bytes) && {
        let n = u32::from_le_bytes(bytes[80..84].try_into().expect("4 bytes")) as u64;
        bytes.len() as u64 == 84 + 50 * n
    }
}

/// The corners of a binary STL file, or an error naming the triangle and byte where it ends.
fn binary_corners(path: &Path, bytes: &[u8]) -> Result<Vec<DVec3>, MeshError> {
    if bytes.len() < 84 {
        return Err(MeshError::Truncated { path: path.to_owned(), element: "header".into(), index: 0, offset: bytes.len() });
    }
    let n = u32::from_le_bytes(bytes[80..84].try_into().expect("4 bytes")) as usize;
    let data = &bytes[84..];
    if data.len() < 50 * n {
        return Err(MeshError::Truncated {
            path: path.to_owned(),
            element: "triangle".into(),
            index: data.len() / 50,
            offset: bytes.len(),
        });
    }
    let f = |b: &[u8], k: usize| f32::from_le_bytes(b[4 * k..4 * k + 4].try_into().expect("4 bytes")) as f64;
    let mut out = Vec::with_capacity(3 * n);
    for (t, rec) in data.chunks_exact(50).take(n).enumerate() {
        for c in 0..3 {
            let p = DVec3::new(f(rec, 3 + 3 * c), f(rec, 4 + 3 * c), f(rec, 5 + 3 * c));
            if !p.is_finite() {
                return Err(MeshError::NonFinite {
                    path: path.to_owned(),
                    index: 3 * t + c,
                    location: format!("byte {}", 84 + 50 * t + 12 + 12 * c),
                });
            }
            out.push(p);
        }
    }
    Ok(out)
}

/// The corners of an ASCII STL file (a facet's `vertex` lines, three per `outer loop`).
fn ascii_corners(path: &Path, bytes: &[u8]) -> Result<Vec<DVec3>, MeshError> {
    let mut out = Vec::new();
    let mut in_loop = 0;
    for (no, l) in lines(bytes) {
        let mut w = words(l);
        match w.next() {
            Some(b"vertex") => {
                // STL is single precision: the value the text stands for as f32.
                out.push(point(path, "vertex", out.len(), no, &mut w)?.as_vec3().as_dvec3());
                in_loop += 1;
            }
            Some(b"endloop") => {
                if in_loop != 3 {
                    return Err(error(path, "facet", no, format!("a loop of {in_loop} vertices; STL facets are triangles")));
                }
                in_loop = 0;
            }
            _ => {}
        }
    }
    if in_loop != 0 {
        return Err(MeshError::Missing { path: path.to_owned(), msg: "the file ends inside a facet (truncated?)".into() });
    }
    Ok(out)
}

/// Streams the STL file `bytes` (named `path` in errors) into `sink`, welding its corners.
pub fn stream(path: &Path, bytes: &[u8], sink: &mut impl MeshSink) -> Result<Welded, MeshError> {
    let corners = if is_ascii(bytes) { ascii_corners(path, bytes)? } else { binary_corners(path, bytes)? };
    let (lo, hi) = corners.iter().fold((DVec3::INFINITY, DVec3::NEG_INFINITY), |(lo, hi), &p| (lo.min(p), hi.max(p)));
    let diag = if corners.is_empty() { 0.0 } else { (hi - lo).length() };
    let tolerance = if diag > 0.0 { WELD * diag } else { 1.0 };
    let mut cell: HashMap<[i64; 3], u32> = HashMap::default();
    let mut positions = Vec::new();
    let idx: Vec<u32> = corners
        .iter()
        .map(|&p| {
            let key = ((p - lo) / tolerance).round().as_i64vec3().to_array();
            *cell.entry(key).or_insert_with(|| {
                positions.push(p);
                (positions.len() - 1) as u32
            })
        })
        .collect();
    sink.begin(positions.len(), idx.len() / 3, false);
    for &p in &positions {
        sink.vertex(p);
    }
    for t in idx.chunks_exact(3) {
        sink.polygon(t);
    }
    Ok(Welded { corners: corners.len(), vertices: positions.len(), tolerance })
}
