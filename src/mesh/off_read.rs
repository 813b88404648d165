//! OFF input (Geomview's Object File Format, as CGAL, Meshlab and Princeton's shape benchmark
//! write it): the keyword `OFF` (or `COFF`, `NOFF`, `CNOFF`, `STOFF`, … with colours, normals
//! or texture coordinates after each vertex's coordinates, which are skipped), the counts
//! `vertices faces edges`, a vertex per line, then a face per line (`n i0 … in-1`, colours after
//! it skipped). `#` starts a comment. Binary OFF and 4D variants are refused.

use super::text::{error, lines, number, point, words};
use super::{MeshError, MeshSink};
use std::path::Path;

/// Whether `word` is an OFF keyword iicurv reads.
pub fn is_keyword(word: &[u8]) -> bool {
    word.strip_suffix(b"OFF").is_some_and(|p| matches!(p, b"" | b"C" | b"N" | b"CN" | b"NC" | b"ST" | b"STC" | b"STN" | b"STCN" | b"STNC"))
}

/// Streams the OFF file `bytes` (named `path` in errors) into `sink`.
pub fn stream(path: &Path, bytes: &[u8], sink: &mut impl MeshSink) -> Result<(), MeshError> {
    // Lines with content, comments removed.
    let mut data = lines(bytes)
        .map(|(no, l)| (no, &l[..l.iter().position(|&b| b == b'#').unwrap_or(l.len())]))
        .filter(|(_, l)| words(l).next().is_some());
    let (no, first) = data.next().ok_or_else(|| MeshError::Missing { path: path.to_owned(), msg: "an empty OFF file".into() })?;
    let mut w = words(first);
    let key = w.next().unwrap_or_default();
    if !is_keyword(key) {
        return Err(error(
            path,
            "header",
            no,
            format!("'{}' is not an OFF keyword iicurv reads (OFF, COFF, NOFF, CNOFF, STOFF)", String::from_utf8_lossy(key)),
        ));
    }
    if w.clone().next() == Some(b"BINARY") {
        return Err(error(path, "header", no, "binary OFF is not supported; convert it to ASCII OFF or PLY"));
    }
    // The counts may follow the keyword on its line.
    let (no, counts) = match w.clone().next() {
        Some(_) => (no, w.collect::<Vec<_>>()),
        None => data.next().map(|(n, l)| (n, words(l).collect())).ok_or_else(|| error(path, "header", no, "the counts line is missing"))?,
    };
    let mut c = counts.into_iter();
    let nv: usize = number(path, "header", no, c.next())?;
    let nf: usize = number(path, "header", no, c.next())?;
    if nv > u32::MAX as usize {
        return Err(error(path, "header", no, format!("{nv} vertices: more than iicurv indexes (2^32)")));
    }
    // A vertex line has at least 6 bytes ("0 0 0\n") and a face line 2: checked before the
    // counts size anything.
    if nv.saturating_mul(6).saturating_add(nf.saturating_mul(2)) > bytes.len() {
        return Err(error(
            path,
            "header",
            no,
            format!("{nv} vertices and {nf} faces cannot fit in the file's {} bytes (truncated file?)", bytes.len()),
        ));
    }
    sink.begin(nv, nf, true);
    let end = |what: &str, i: usize| MeshError::Missing {
        path: path.to_owned(),
        msg: format!("the file ends before {what} {i} of the {} the header declares", if what == "vertex" { nv } else { nf }),
    };
    for i in 0..nv {
        let (no, l) = data.next().ok_or_else(|| end("vertex", i))?;
        sink.vertex(point(path, "vertex", i, no, &mut words(l))?);
    }
    let mut idx = Vec::new();
    for f in 0..nf {
        let (no, l) = data.next().ok_or_else(|| end("face", f))?;
        let mut w = words(l);
        let n: usize = number(path, "face", no, w.next())?;
        idx.clear();
        for _ in 0..n {
            let i: i64 = number(path, "face", no, w.next())?;
            if !(0..nv as i64).contains(&i) {
                return Err(MeshError::BadIndex { path: path.to_owned(), face: f, location: format!("line {no}"), vertex: i, count: nv });
            }
            idx.push(i as u32);
        }
        sink.polygon(&idx);
    }
    Ok(())
}
