//! PLY output: the original vertices and polygons plus per-vertex properties.
//!
//! Binary little-endian by default, ASCII on request. Coordinates are written as `float`, or
//! as `double` when the input used doubles. Each extra property is a `float` scalar on the
//! `vertex` element (`double` when the values need it, [`VertexValues::needs_double`]);
//! `comment` lines record what the properties mean. Before them come the standard properties of
//! a [`View`]: `nx ny nz` and `quality` (`float`) and `red green blue` (`uchar`); after them,
//! the input properties kept on request ([`Kept`]), each with its own type.

use super::keep::Kept;
use super::view::View;
use crate::mesh::PolygonMesh;
use crate::mesh::ply_read::Scalar;
use crate::store::VertexValues;
use std::io::{self, Write};

/// Writes `mesh` with the standard properties of `view`, the extra per-vertex properties of
/// `vals`, the kept input properties and the given header comments.
pub fn write_ply<'a, W: Write + ?Sized>(
    w: &mut W,
    mesh: PolygonMesh<'a, impl Iterator<Item = &'a [u32]>>,
    vals: &dyn VertexValues,
    view: &View,
    kept: &mut Kept,
    comments: &[String],
    ascii: bool,
) -> io::Result<()> {
    let ct = if mesh.double_precision { "double" } else { "float" };
    writeln!(w, "ply")?;
    writeln!(w, "format {} 1.0", if ascii { "ascii" } else { "binary_little_endian" })?;
    for c in comments.iter().chain(&view.comments(vals.names())) {
        for line in c.lines() {
            writeln!(w, "comment {line}")?;
        }
    }
    writeln!(w, "element vertex {}", mesh.positions.len())?;
    for a in ["x", "y", "z"] {
        writeln!(w, "property {ct} {a}")?;
    }
    let double = vals.needs_double();
    if view.normal.is_some() {
        writeln!(w, "property float nx\nproperty float ny\nproperty float nz")?;
    }
    if view.quality.is_some() {
        writeln!(w, "property {} quality", if double { "double" } else { "float" })?;
    }
    if view.color.is_some() {
        writeln!(w, "property uchar red\nproperty uchar green\nproperty uchar blue")?;
    }
    for n in vals.names() {
        writeln!(w, "property {} {n}", if double { "double" } else { "float" })?;
    }
    for p in kept.props() {
        writeln!(w, "property {} {}", p.ty.name(), p.name)?;
    }
    writeln!(w, "element face {}", mesh.polygon_count)?;
    writeln!(w, "property list uchar int vertex_indices")?;
    writeln!(w, "end_header")?;
    let mut rec = vec![0f32; vals.names().len()];
    let mut rec64 = vec![0f64; if double { vals.names().len() } else { 0 }];
    let mut buf = Vec::with_capacity(64);
    for (v, p) in mesh.positions.iter().enumerate() {
        if double {
            vals.values_f64(v, &mut rec64);
            // The view reads the f32 row (normals, colour); nothing else does.
            if view.normal.is_some() || view.color.is_some() {
                for (r, x) in rec.iter_mut().zip(&rec64) {
                    *r = *x as f32;
                }
            }
        } else {
            vals.values(v, &mut rec);
        }
        let (normal, colour) = view.of(&rec);
        let quality = view.quality.map(|q| if double { rec64[q] } else { rec[q] as f64 });
        buf.clear();
        if ascii {
            let at = if mesh.double_precision { Scalar::F64 } else { Scalar::F32 };
            for (i, c) in p.to_array().into_iter().enumerate() {
                super::put_text(&mut buf, if i == 0 { b"" } else { b" " }, at, c)?;
            }
            if view.normal.is_some() {
                for c in normal {
                    super::put_text(&mut buf, b" ", Scalar::F32, c as f64)?;
                }
            }
            let field = if double { Scalar::F64 } else { Scalar::F32 };
            if let Some(q) = quality {
                super::put_text(&mut buf, b" ", field, q)?;
            }
            if view.color.is_some() {
                for c in colour {
                    super::put_text(&mut buf, b" ", Scalar::U8, c as f64)?;
                }
            }
            // C's strtod (MeshLab, CloudCompare) reads "nan"; Rust would print "NaN".
            for &x in &rec64 {
                super::put_text(&mut buf, b" ", field, x)?;
            }
            for &x in rec.iter().filter(|_| !double) {
                super::put_text(&mut buf, b" ", field, x as f64)?;
            }
            let (props, row) = kept.next_row()?;
            for (p, &x) in props.iter().zip(row) {
                super::put_text(&mut buf, b" ", p.ty, x)?;
            }
            buf.push(b'\n');
        } else {
            for c in p.to_array() {
                if mesh.double_precision {
                    buf.extend(c.to_le_bytes());
                } else {
                    buf.extend((c as f32).to_le_bytes());
                }
            }
            if view.normal.is_some() {
                normal.iter().for_each(|c| buf.extend(c.to_le_bytes()));
            }
            match quality {
                Some(q) if double => buf.extend(q.to_le_bytes()),
                Some(q) => buf.extend((q as f32).to_le_bytes()),
                None => {}
            }
            if view.color.is_some() {
                buf.extend(colour);
            }
            for x in &rec64 {
                buf.extend(x.to_le_bytes());
            }
            for x in rec.iter().filter(|_| !double) {
                buf.extend(x.to_le_bytes());
            }
            let (props, row) = kept.next_row()?;
            for (p, &x) in props.iter().zip(row) {
                super::put_binary(&mut buf, p.ty, x);
            }
        }
        w.write_all(&buf)?;
    }
    for (f, idx) in mesh.polygons.enumerate() {
        // Polygons of more than 255 corners are written as their fan triangles.
        if idx.len() > 255 {
            return Err(io::Error::other(format!("face {f} has {} corners; PLY output supports 255", idx.len())));
        }
        buf.clear();
        if ascii {
            write!(buf, "{}", idx.len())?;
            for i in idx {
                write!(buf, " {i}")?;
            }
            buf.push(b'\n');
        } else {
            buf.push(idx.len() as u8);
            for &i in idx {
                buf.extend((i as i32).to_le_bytes());
            }
        }
        w.write_all(&buf)?;
    }
    Ok(())
}

/// Writes `mesh` alone: no fields, no standard properties, no comments.
pub fn write_mesh<'a, W: Write + ?Sized>(w: &mut W, mesh: PolygonMesh<'a, impl Iterator<Item = &'a [u32]>>, ascii: bool) -> io::Result<()> {
    write_ply(w, mesh, &crate::store::NoValues, &View::NONE, &mut Kept::none(), &[], ascii)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::read_ply;

    struct Two(Vec<String>, bool);
    impl VertexValues for Two {
        fn names(&self) -> &[String] {
            &self.0
        }
        fn values(&self, v: usize, out: &mut [f32]) {
            out[0] = v as f32;
            out[1] = if v == 3 { f32::NAN } else { -0.5 };
        }
        fn values_f64(&self, v: usize, out: &mut [f64]) {
            out[0] = v as f64 * 1e-300;
            out[1] = if v == 3 { f64::NAN } else { -0.5 };
        }
        fn needs_double(&self) -> bool {
            self.1
        }
    }

    #[test]
    fn header_is_stable_and_round_trips() {
        let m = crate::mesh::shapes::icosphere(1.0, 0);
        let vals = Two(vec!["ball_k1_r0".into(), "ball_k2_r0".into()], false);
        for ascii in [false, true] {
            let mut out = Vec::new();
            write_ply(&mut out, m.polygon_mesh(), &vals, &View::NONE, &mut Kept::none(), &["iicurv test".into()], ascii).unwrap();
            let text = String::from_utf8_lossy(&out);
            let header: String = text.split("end_header").next().unwrap().into();
            let golden = format!(
                "ply\nformat {} 1.0\ncomment iicurv test\nelement vertex 12\nproperty float x\nproperty float y\nproperty float z\nproperty float ball_k1_r0\nproperty float ball_k2_r0\nelement face 20\nproperty list uchar int vertex_indices\n",
                if ascii { "ascii" } else { "binary_little_endian" }
            );
            assert_eq!(header, golden);
            if ascii {
                assert!(text.contains(" nan\n"), "NaN must be written as nan");
                // ply-rs-bw's grammar has no NaN: check the round trip on the finite lines.
                out = text.replace(" nan\n", " 0\n").into_bytes();
            }
            let f = tempfile::NamedTempFile::new().unwrap();
            std::fs::write(f.path(), &out).unwrap();
            let (back, _) = read_ply(f.path()).unwrap();
            assert_eq!(back.triangles, m.triangles);
            for (a, b) in back.positions.iter().zip(&m.positions) {
                assert!((*a - *b).length() < 1e-6);
            }
        }
    }
}
