//! Writing principal curves: PLY polylines (a `vertex` element with x, y, z, family, scale, k1,
//! k2, the curve's index and its straightness, and an `edge` element of vertex pairs: only the
//! two elements that MeshLab and Blender read as line sets) or OBJ `l` lines.

use crate::curves::Curve;
use std::io::{self, Write};

/// Binary little-endian PLY of `curves` traced at scale `radius`.
pub fn write_ply<W: Write + ?Sized>(w: &mut W, curves: &[Curve], radius: f64, comments: &[String]) -> io::Result<()> {
    let nv: usize = curves.iter().map(|c| c.points.len()).sum();
    let ne: usize = curves.iter().map(|c| c.points.len() - 1 + c.closed as usize).sum();
    writeln!(w, "ply\nformat binary_little_endian 1.0")?;
    for c in comments {
        writeln!(w, "comment {c}")?;
    }
    writeln!(
        w,
        "element vertex {nv}\nproperty float x\nproperty float y\nproperty float z\nproperty uchar family\nproperty float scale\nproperty float k1\nproperty float k2\nproperty int curve\nproperty float straightness"
    )?;
    writeln!(w, "element edge {ne}\nproperty int vertex1\nproperty int vertex2\nend_header")?;
    for (i, c) in curves.iter().enumerate() {
        let straightness = c.straightness() as f32;
        for (p, k) in c.points.iter().zip(&c.k) {
            for x in [p.x as f32, p.y as f32, p.z as f32] {
                w.write_all(&x.to_le_bytes())?;
            }
            w.write_all(&[c.family.index()])?;
            for x in [radius as f32, k[0], k[1]] {
                w.write_all(&x.to_le_bytes())?;
            }
            w.write_all(&(i as i32).to_le_bytes())?;
            w.write_all(&straightness.to_le_bytes())?;
        }
    }
    let mut base = 0i32;
    for c in curves {
        let n = c.points.len() as i32;
        for j in 0..n - 1 + c.closed as i32 {
            w.write_all(&(base + j).to_le_bytes())?;
            w.write_all(&(base + (j + 1) % n).to_le_bytes())?;
        }
        base += n;
    }
    Ok(())
}

/// Wavefront OBJ: `v` lines, then one `l` line per curve (closed ones end on their first vertex).
pub fn write_obj<W: Write + ?Sized>(w: &mut W, curves: &[Curve], comments: &[String]) -> io::Result<()> {
    for c in comments {
        writeln!(w, "# {c}")?;
    }
    for c in curves {
        for p in &c.points {
            writeln!(w, "v {} {} {}", p.x, p.y, p.z)?;
        }
    }
    let mut base = 1usize;
    for c in curves {
        write!(w, "l")?;
        for j in 0..c.points.len() {
            write!(w, " {}", base + j)?;
        }
        if c.closed {
            write!(w, " {base}")?;
        }
        writeln!(w)?;
        base += c.points.len();
    }
    Ok(())
}
