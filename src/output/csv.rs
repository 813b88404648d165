//! The per-vertex CSV table: `vertex,x,y,z,<names…>,<kept input properties…>`, one line per
//! vertex; NaN is written as `nan`.

use super::keep::Kept;
use crate::mesh::ply_read::Scalar;
use crate::store::VertexValues;
use glam::DVec3;
use std::io::{self, Write};

/// Writes the table of `vals` and the kept input properties at `positions`.
pub fn write_csv<W: Write + ?Sized>(w: &mut W, positions: &[DVec3], vals: &dyn VertexValues, kept: &mut Kept) -> io::Result<()> {
    write!(w, "vertex,x,y,z")?;
    for n in vals.names().iter().chain(kept.props().iter().map(|p| &p.name)) {
        write!(w, ",{n}")?;
    }
    writeln!(w)?;
    let double = vals.needs_double();
    let mut rec = vec![0f32; vals.names().len()];
    let mut rec64 = vec![0f64; vals.names().len()];
    for (v, p) in positions.iter().enumerate() {
        super::put_text(w, b"", Scalar::U32, v as f64)?;
        for c in p.to_array() {
            super::put_text(w, b",", Scalar::F64, c)?;
        }
        if double {
            vals.values_f64(v, &mut rec64);
            for &x in &rec64 {
                super::put_text(w, b",", Scalar::F64, x)?;
            }
        } else {
            vals.values(v, &mut rec);
            for &x in &rec {
                super::put_text(w, b",", Scalar::F32, x as f64)?;
            }
        }
        let (props, row) = kept.next_row()?;
        for (p, &x) in props.iter().zip(row) {
            super::put_text(w, b",", p.ty, x)?;
        }
        writeln!(w)?;
    }
    Ok(())
}
