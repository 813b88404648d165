//! Writing principal curves: PLY polylines (a `vertex` element with x, y, z, family, scale, k1,
//! k2, the curve's index and its straightness, and an `edge` element of vertex pairs: only the
//! two elements that MeshLab and Blender read as line sets) or OBJ `l` lines; and reading
//! either back as polylines ([`read_polylines`], for `iicurv render`).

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

/// The polylines of a curves file written by [`write_ply`] or [`write_obj`] (closed curves end
/// on their first point), or an error naming the file.
pub fn read_polylines(path: &std::path::Path) -> Result<Vec<Vec<glam::DVec3>>, crate::mesh::MeshError> {
    let (bytes, ..) = crate::mesh::map_input(path)?;
    if !bytes.starts_with(b"ply") {
        return crate::mesh::obj_read::read_lines(path, &bytes);
    }
    // The vertices come curve by curve; a closed curve's straightness is NaN.
    let names = ["x", "y", "z", "curve", "straightness"].map(String::from);
    let (_, c) = crate::mesh::ply_props::read_vertex_columns(path, &names)?;
    let mut out: Vec<Vec<glam::DVec3>> = Vec::new();
    for v in 0..c[0].len() {
        let p = glam::DVec3::new(c[0][v] as f64, c[1][v] as f64, c[2][v] as f64);
        match out.last_mut() {
            Some(line) if v > 0 && c[3][v] == c[3][v - 1] => line.push(p),
            _ => out.push(vec![p]),
        }
        if (v + 1 == c[0].len() || c[3][v + 1] != c[3][v]) && c[4][v].is_nan() {
            let first = out.last().expect("pushed")[0];
            out.last_mut().expect("pushed").push(first);
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::curves::{Family, Stop};
    use glam::DVec3;

    /// PLY and OBJ curves read back as the same polylines (PLY in `f32`), closed ones closed.
    #[test]
    fn ply_and_obj_read_back_as_the_same_polylines() {
        let curve = |n: usize, closed: bool, z: f64| Curve {
            family: Family::One,
            points: (0..n).map(|i| DVec3::new((i as f64 * 0.7).cos(), (i as f64 * 0.7).sin(), z)).collect(),
            k: vec![[1.0, 0.0]; n],
            closed,
            ends: [if closed { Stop::Closed } else { Stop::Umbilic }; 2],
        };
        let curves = [curve(5, false, 0.0), curve(9, true, 0.5), curve(2, false, 1.25)];
        let dir = tempfile::tempdir().unwrap();
        let (ply, obj) = (dir.path().join("c.ply"), dir.path().join("c.obj"));
        let mut b = Vec::new();
        write_ply(&mut b, &curves, 0.1, &[]).unwrap();
        std::fs::write(&ply, b).unwrap();
        let mut b = Vec::new();
        write_obj(&mut b, &curves, &[]).unwrap();
        std::fs::write(&obj, b).unwrap();
        let (a, o) = (read_polylines(&ply).unwrap(), read_polylines(&obj).unwrap());
        assert_eq!(a.iter().map(Vec::len).collect::<Vec<_>>(), [5, 10, 2]);
        assert_eq!(o.iter().map(Vec::len).collect::<Vec<_>>(), [5, 10, 2]);
        for (x, y) in a.iter().flatten().zip(o.iter().flatten()) {
            assert!((*x - *y).length() < 1e-6, "{x} {y}");
        }
    }
}
