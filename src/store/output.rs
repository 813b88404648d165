//! Writing results: atomic file replacement and the CSV table.
//!
//! Every output is written to a temporary file next to the target and renamed over it only
//! when complete, so an interrupted run never leaves a partial file under the final name.

use crate::mesh::ply_write::VertexValues;
use glam::DVec3;
use std::io::{self, BufWriter, Write};
use std::path::Path;

/// The directory a file path is in (`.` for a bare file name).
pub fn dir_of(path: &Path) -> &Path {
    path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."))
}

/// Writes `path` through `f` into a temporary sibling, then renames it into place.
pub fn write_atomic(path: &Path, f: impl FnOnce(&mut BufWriter<std::fs::File>) -> io::Result<()>) -> io::Result<()> {
    let dir = dir_of(path);
    let name = path.file_name().ok_or_else(|| io::Error::other("output path has no file name"))?;
    let tmp = dir.join(format!(".{}.tmp-{}", name.to_string_lossy(), std::process::id()));
    let result = (|| {
        let mut w = BufWriter::with_capacity(1 << 20, std::fs::File::create(&tmp)?);
        f(&mut w)?;
        w.into_inner().map_err(|e| e.into_error())?.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// Per-vertex CSV table: `vertex,x,y,z,<names...>`; NaN is written as `nan`.
pub fn write_csv<W: Write>(w: &mut W, positions: &[DVec3], vals: &dyn VertexValues) -> io::Result<()> {
    write!(w, "vertex,x,y,z")?;
    for n in vals.names() {
        write!(w, ",{n}")?;
    }
    writeln!(w)?;
    let mut rec = vec![0f32; vals.names().len()];
    for (v, p) in positions.iter().enumerate() {
        vals.values(v, &mut rec);
        write!(w, "{v},{},{},{}", p.x, p.y, p.z)?;
        for x in &rec {
            if x.is_nan() {
                write!(w, ",nan")?;
            } else {
                write!(w, ",{x}")?;
            }
        }
        writeln!(w)?;
    }
    Ok(())
}
