//! Wavefront OBJ input: `v x y z` vertices and `f` polygons (`i`, `i/t`, `i//n`, `i/t/n`,
//! 1-based or negative, relative to the vertices before the line). Everything else (normals,
//! texture coordinates, groups, materials, lines, points) is skipped.
//!
//! Read in three passes over the file in memory: a scan that counts vertices and faces (the
//! sink wants the counts first), the vertices, then the faces, so that a face may name a vertex
//! defined after it. Coordinates are parsed as `f64` and written back as `double`.

use super::text::{error, lines, point};
use super::{MeshError, MeshSink};
use std::path::Path;

/// The keyword of an OBJ line (its first word), if any.
fn keyword(line: &[u8]) -> &[u8] {
    let line = line.trim_ascii_start();
    &line[..line.iter().position(|b| b.is_ascii_whitespace()).unwrap_or(line.len())]
}

/// Streams the OBJ file `bytes` (named `path` in errors) into `sink`.
pub fn stream(path: &Path, bytes: &[u8], sink: &mut impl MeshSink) -> Result<(), MeshError> {
    let (mut nv, mut nf) = (0usize, 0usize);
    for (_, l) in lines(bytes) {
        match keyword(l) {
            b"v" => nv += 1,
            b"f" => nf += 1,
            _ => {}
        }
    }
    if nv > u32::MAX as usize {
        return Err(MeshError::Missing { path: path.to_owned(), msg: format!("{nv} vertices: more than iicurv indexes (2^32)") });
    }
    sink.begin(nv, nf, true);
    let mut v = 0;
    for (no, l) in lines(bytes) {
        if keyword(l) == b"v" {
            let mut w = super::text::words(l).skip(1);
            sink.vertex(point(path, "vertex", v, no, &mut w)?);
            v += 1;
        }
    }
    let (mut before, mut f) = (0i64, 0usize);
    let mut idx = Vec::new();
    for (no, l) in lines(bytes) {
        match keyword(l) {
            b"v" => before += 1,
            b"f" => {
                idx.clear();
                for w in super::text::words(l).skip(1) {
                    let head = &w[..w.iter().position(|&b| b == b'/').unwrap_or(w.len())];
                    let i: i64 = super::text::number(path, "face", no, Some(head))?;
                    let at = if i > 0 { i - 1 } else { before + i };
                    if i == 0 || !(0..nv as i64).contains(&at) {
                        return Err(MeshError::BadIndex {
                            path: path.to_owned(),
                            face: f,
                            location: format!("line {no}"),
                            vertex: i,
                            count: nv,
                        });
                    }
                    idx.push(at as u32);
                }
                if idx.is_empty() {
                    return Err(error(path, "face", no, "a face with no vertices"));
                }
                sink.polygon(&idx);
                f += 1;
            }
            _ => {}
        }
    }
    Ok(())
}

/// The polylines of an OBJ file's `l` lines (as `iicurv curves -o curves.obj` writes them), or
/// an error naming the line.
pub fn read_lines(path: &Path, bytes: &[u8]) -> Result<Vec<Vec<glam::DVec3>>, MeshError> {
    let mut v = Vec::new();
    let mut out = Vec::new();
    for (no, l) in lines(bytes) {
        let mut w = super::text::words(l);
        match w.next() {
            Some(b"v") => v.push(point(path, "vertex", v.len(), no, &mut w)?),
            Some(b"l") => {
                let line = w
                    .map(|x| {
                        let i: i64 =
                            super::text::number(path, "line", no, Some(&x[..x.iter().position(|&b| b == b'/').unwrap_or(x.len())]))?;
                        let at = if i > 0 { i - 1 } else { v.len() as i64 + i };
                        v.get(at as usize)
                            .copied()
                            .filter(|_| at >= 0)
                            .ok_or_else(|| error(path, "line", no, format!("vertex {i} is not defined before this line")))
                    })
                    .collect::<Result<Vec<_>, _>>()?;
                out.push(line);
            }
            _ => {}
        }
    }
    Ok(out)
}
