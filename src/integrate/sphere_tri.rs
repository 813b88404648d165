//! The paper's sphere-neighbourhood integrator (Section 4.2): moments of S(r, p) ∩ D over a
//! hierarchical triangulation of the sphere.
//!
//! The coarsest level is the icosahedron split twice (320 nearly equal faces). A face whose
//! three corners agree on inside/outside is taken whole or dropped; otherwise it is split into
//! four (midpoints pushed onto the sphere), down to [`LEVELS`] splits, where the face's centre
//! decides. Inside tests read the column occupancy at the nearest column, which is the voxel
//! resolution the paper works at, and the one-sided solid the balls read there
//! ([`super::columns::point_inside`]): only crossings that every tile holds, so that the result
//! does not depend on the tiling.
//!
//! Beyond the paper: each face adds its *exact* area, first and second moments on the unit
//! sphere (from a table built once by integrating every face of every level on a 4³-times finer
//! split), so the only error left is where the boundary of D ∩ S is resolved.

use super::Moments;
use super::columns::{REACH, Sheet, ZColumns, point_inside};
use crate::occupancy::ColumnSet;
use glam::DVec3;
use std::sync::OnceLock;

/// Splits below the coarsest level.
pub const LEVELS: usize = 4;
/// Extra splits used to integrate each face when the table is built.
const QUAD_LEVELS: usize = 3;

/// A face of the hierarchy: its three corners on the unit sphere.
type Face = [DVec3; 3];

struct Table {
    base: Vec<Face>,
    /// Unit-sphere moments (area, ∫u, ∫uuᵀ) of every face, level by level: level L holds
    /// 320·4^L faces, face f's children are 4f .. 4f + 3 of the next level.
    moments: Vec<Vec<Moments>>,
}

fn split(f: &Face) -> [Face; 4] {
    let [a, b, c] = *f;
    let (ab, bc, ca) = ((a + b).normalize(), (b + c).normalize(), (c + a).normalize());
    [[a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca]]
}

/// Unit-sphere moments of a face by the centre rule on its 4^QUAD_LEVELS sub-faces, each
/// weighted by its exact spherical area (Van Oosterom–Strackee).
fn face_moments(f: &Face) -> Moments {
    let mut m = Moments::default();
    let mut stack = vec![(*f, 0)];
    while let Some((g, l)) = stack.pop() {
        if l < QUAD_LEVELS {
            stack.extend(split(&g).map(|s| (s, l + 1)));
            continue;
        }
        let [a, b, c] = g;
        let area = 2.0 * a.dot(b.cross(c)).abs().atan2(1.0 + a.dot(b) + b.dot(c) + c.dot(a));
        let u = (a + b + c).normalize();
        m.v += area;
        for k in 0..3 {
            m.m1[k] += area * u[k];
        }
        let uu = [u.x * u.x, u.y * u.y, u.z * u.z, u.x * u.y, u.x * u.z, u.y * u.z];
        for (acc, x) in m.m2.iter_mut().zip(uu) {
            *acc += area * x;
        }
    }
    m
}

fn table() -> &'static Table {
    static T: OnceLock<Table> = OnceLock::new();
    T.get_or_init(|| {
        use rayon::prelude::*;
        let ico = crate::mesh::shapes::icosphere(1.0, 2);
        let base: Vec<Face> = ico.triangles.iter().map(|t| t.map(|v| ico.positions[v as usize].normalize())).collect();
        let mut faces = base.clone();
        let mut moments = Vec::new();
        for l in 0..=LEVELS {
            moments.push(faces.par_iter().map(face_moments).collect());
            if l < LEVELS {
                faces = faces.iter().flat_map(split).collect();
            }
        }
        Table { base, moments }
    })
}

/// Moments of S(r, p) ∩ D about p (grid units: `v` is the area), with inside tests on `cols`
/// (the point's columns, in their permuted frame), `sheet` the point's (for columns along x or
/// y, [`Sheet::partial`], with the tile's z-columns `z`).
pub fn sphere_moments(cols: &ColumnSet, z: Option<&ZColumns>, sheet: &Sheet, p: DVec3, r: f64) -> Moments {
    let t = table();
    let reach = (r + REACH) as f32;
    let mut near = Vec::new();
    let mut inside = |u: DVec3| point_inside(cols, z, sheet, p, p + u * r, reach, &mut near);
    let mut unit = Moments::default();
    let mut stack: Vec<(Face, usize, usize, [bool; 3])> = Vec::with_capacity(64);
    for (f, face) in t.base.iter().enumerate() {
        stack.push((*face, 0, f, face.map(&mut inside)));
        while let Some((g, l, id, ins)) = stack.pop() {
            let take = if ins[0] == ins[1] && ins[1] == ins[2] {
                ins[0]
            } else if l == LEVELS {
                inside((g[0] + g[1] + g[2]).normalize())
            } else {
                let kids = split(&g);
                let [a, b, c] = ins;
                let [ab, bc, ca] = kids[3].map(&mut inside);
                let corners = [[a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca]];
                for (k, kid) in kids.iter().enumerate() {
                    stack.push((*kid, l + 1, 4 * id + k, corners[k]));
                }
                false
            };
            if take {
                unit = unit.add_scaled(&t.moments[l][id], 1.0);
            }
        }
    }
    // Scale from the unit sphere about p: area r², first moment r³, second moment r⁴.
    let mut m = unit;
    m.v *= r * r;
    for k in 0..3 {
        m.m1[k] *= r * r * r;
    }
    for k in 0..6 {
        m.m2[k] *= r.powi(4);
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    /// The table integrates the whole unit sphere: area 4π, ∫u = 0, ∫uuᵀ = 4π/3 I.
    #[test]
    fn table_integrates_the_unit_sphere() {
        let t = table();
        for l in 0..=LEVELS {
            let m = t.moments[l].iter().fold(Moments::default(), |a, b| a.add_scaled(b, 1.0));
            assert!((m.v - 4.0 * PI).abs() < 1e-9, "level {l}: area {}", m.v);
            assert!(m.m1.iter().all(|x| x.abs() < 1e-9));
            assert!(m.m2[..3].iter().all(|x| (x - 4.0 * PI / 3.0).abs() < 1e-5), "{:?}", m.m2);
        }
    }
}
