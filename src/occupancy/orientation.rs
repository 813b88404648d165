//! The faces' orientation, decided once for the whole mesh: which way each face points, and
//! whether the faces point out of the solid (+1) or into it (−1, as `horse.ply`'s do). The
//! one-sided solid reads each crossing's role (a top, the solid below; or a bottom) from it, so a
//! tile must never decide it alone: each tile would take its own majority, and values would
//! depend on the tiling.
//!
//! The faces are first made to agree across every edge two of them share
//! ([`crate::mesh::topology::Patches`]), and each patch is then turned, as a whole, to point the
//! way the mesh's faces point:
//! - the crossings of a coarse grid's columns over the whole mesh (at most [`COLUMNS`]) vote: each
//!   column with an even number of crossings holds the solid between its first and second
//!   crossing, its third and fourth, and so on, and each crossing votes +1 for its patch when it
//!   enters (or leaves) where that says, −1 otherwise. Columns with an odd number (through a
//!   hole, or a range map's single sheet) do not vote.
//! - A closed patch that lies outside the others (most of its crossings have an even number of
//!   the others' below them) encloses solid: it points out when its signed volume is positive,
//!   which is exact whatever overlaps it, where its crossings' votes are not. Inside an odd
//!   number of others it bounds a cavity or a part inside another part, and only its faces tell
//!   which: it keeps the winding most of its faces have.
//! - Any other patch follows its crossings' votes; one none votes for keeps the winding most of
//!   its faces have.
//!
//! The way the mesh's faces point is the same vote over all faces as they are (two votes for a
//! column's consecutive pair that enters then leaves going up), +1 where none votes. A
//! consistently oriented mesh is therefore left as it is, and a piece, or a face, oriented against
//! the rest is turned to agree with it.

use glam::DVec3;
use rayon::prelude::*;

use super::for_each_crossing;
use crate::mesh::MeshView;
use crate::mesh::topology::{Patches, Topology};

/// Most columns of the voting grid (about 256 × 256 over a square bounding box).
pub const COLUMNS: f64 = 65536.0;

/// What turning the faces did, as the summary and the manifest report it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Turned {
    /// Faces turned (their winding reversed) to agree with the rest.
    pub faces: usize,
    /// Patches (faces joined across the edges two of them share) that had a face turned.
    pub patches: usize,
    /// Edges shared by two faces that cannot be made to agree (a Möbius band's).
    pub unorientable_edges: usize,
}

impl std::fmt::Display for Turned {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        write!(f, "{} faces in {} patches turned to agree with the rest", self.faces, self.patches)?;
        if self.unorientable_edges > 0 {
            write!(f, ", {} edges where two faces cannot agree (a non-orientable surface)", self.unorientable_edges)?;
        }
        Ok(())
    }
}

/// The orientation of a mesh's faces ([`orient`]).
#[derive(Clone, Debug, PartialEq)]
pub struct Oriented {
    /// +1 when the faces, as turned, point out of the solid they bound (or no column votes), −1
    /// when they point in.
    pub orient: i8,
    /// What was turned.
    pub turned: Turned,
    /// Per patch, whether its faces that agree with its first face are turned.
    turn: Vec<bool>,
}

/// The topology of `mesh` (world units), its faces' [`Patches`] and their orientation, the edge
/// passes using about `budget` bytes ([`Topology::with_patches`]).
pub fn orient(mesh: MeshView, budget: usize) -> (Topology, Patches, Oriented) {
    // The columns' crossings do not depend on the patches: found while the edges are matched.
    let (lo, hi) = mesh.bbox();
    let ((topology, patches), hits) = rayon::join(
        || Topology::with_patches(mesh.triangles, mesh.positions.len(), budget),
        || crossings(mesh.positions, mesh.triangles, lo, hi),
    );
    let oriented = Oriented::of(mesh, (lo, hi), &patches, &hits);
    (topology, patches, oriented)
}

impl Oriented {
    /// The orientation of `mesh`'s faces (bounding box `(lo, hi)`), whose [`Patches`] are
    /// `patches`, from the crossings of the voting grid's columns ([`crossings`]).
    fn of(mesh: MeshView, (lo, hi): (DVec3, DVec3), patches: &Patches, hits: &[(i64, f64, i8, u32)]) -> Oriented {
        let (positions, triangles) = (mesh.positions, mesh.triangles);
        let np = patches.closed.len();
        // Each crossing's vote, in its face's winding as it is (+1: as parity says), and whether
        // the other patches' crossings below it are odd in number (+1) or even (−1).
        let (mut votes, mut nested, mut all) = (vec![0i64; np], vec![0i64; np], 0i64);
        // Each crossing's patch and place along the column, sorted by patch: a crossing's rank
        // in its run is the number of its own patch's crossings below it.
        let mut own: Vec<(u32, usize)> = Vec::new();
        for col in hits.chunk_by(|x, y| x.0 == y.0).filter(|col| col.len() % 2 == 0) {
            own.clear();
            for (i, &(_, _, d, f)) in col.iter().enumerate() {
                let (p, v) = (patches.patch[f as usize], i64::from(d) * if i % 2 == 0 { 1 } else { -1 });
                all += v;
                votes[p as usize] += if patches.reversed[f as usize] { -v } else { v };
                own.push((p, i));
            }
            own.sort_unstable();
            for run in own.chunk_by(|x, y| x.0 == y.0) {
                for (below, &(p, i)) in run.iter().enumerate() {
                    nested[p as usize] += if (i - below) % 2 == 1 { 1 } else { -1 };
                }
            }
        }
        let orient = if all >= 0 { 1 } else { -1 };
        // Signed volumes of the closed patches (about the box's centre), and each patch's faces
        // that are reversed from its first, in its first face's winding.
        let centre = (lo + hi) / 2.0;
        let (mut volume, mut reversed, mut size) = (vec![0.0f64; np], vec![0usize; np], vec![0usize; np]);
        for (f, t) in triangles.iter().enumerate() {
            let (p, r) = (patches.patch[f] as usize, patches.reversed[f]);
            size[p] += 1;
            reversed[p] += usize::from(r);
            if patches.closed[p] {
                let [a, b, c] = t.map(|v| positions[v as usize] - centre);
                volume[p] += if r { -a.dot(b.cross(c)) } else { a.dot(b.cross(c)) };
            }
        }
        // Whether the patch's faces, in its first face's winding, point out of the solid (+1),
        // into it (−1), or nothing says (0).
        let out = |p: usize| match (patches.closed[p], volume[p] != 0.0) {
            // Inside an odd number of others it bounds a cavity or a part inside another: its
            // faces are the only evidence of which.
            (true, true) if nested[p] > 0 => 0,
            (true, true) => volume[p].signum() as i64,
            _ => votes[p].signum(),
        };
        let turn: Vec<bool> = (0..np)
            .map(|p| match out(p) {
                0 => 2 * reversed[p] > size[p],
                out => out != i64::from(orient),
            })
            .collect();
        let mut o = Oriented { orient, turned: Turned { unorientable_edges: patches.unorientable_edges, ..Turned::default() }, turn };
        let mut hit = vec![false; np];
        for f in 0..triangles.len() {
            if o.turns(patches, f) {
                o.turned.faces += 1;
                hit[patches.patch[f] as usize] = true;
            }
        }
        o.turned.patches = hit.iter().filter(|&&h| h).count();
        o
    }

    /// Whether face `f` is turned.
    pub fn turns(&self, patches: &Patches, f: usize) -> bool {
        patches.reversed[f] ^ self.turn[patches.patch[f] as usize]
    }

    /// Triangle `t` (face `f`) as turned.
    pub fn apply(&self, patches: &Patches, f: usize, t: [u32; 3]) -> [u32; 3] {
        if self.turns(patches, f) { [t[0], t[2], t[1]] } else { t }
    }
}

/// The crossings of the voting grid's columns (column, height, orientation as the face is, face),
/// sorted along each column.
fn crossings(positions: &[DVec3], triangles: &[[u32; 3]], lo: DVec3, hi: DVec3) -> Vec<(i64, f64, i8, u32)> {
    let span = hi - lo;
    let cell = (span.x * span.y / COLUMNS).sqrt().max(span.x.max(span.y) / COLUMNS.sqrt());
    if !(cell > 0.0 && cell.is_finite()) {
        return Vec::new();
    }
    // Columns at cell centres, off the bounding box's faces (CAD faces often lie on them).
    let nx = (span.x / cell).floor() as i64 + 1;
    let to = |p: DVec3| DVec3::new((p.x - lo.x) / cell - 0.5, (p.y - lo.y) / cell - 0.5, p.z);
    const CHUNK: usize = 1 << 16;
    let mut hits: Vec<(i64, f64, i8, u32)> = triangles
        .par_chunks(CHUNK)
        .enumerate()
        .flat_map_iter(|(k, chunk)| {
            let mut out = Vec::new();
            for (f, t) in chunk.iter().enumerate() {
                let [a, b, c] = t.map(|v| to(positions[v as usize]));
                let f = (k * CHUNK + f) as u32;
                for_each_crossing(a, b, c, |i, j, z, d| out.push((j * nx + i, z, d, f)));
            }
            out
        })
        .collect();
    hits.par_sort_unstable_by(|x, y| x.0.cmp(&y.0).then(x.1.total_cmp(&y.1)).then(x.2.cmp(&y.2)).then(x.3.cmp(&y.3)));
    hits
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::shapes::icosphere;

    /// The orientation of `triangles`, and the triangles as turned.
    fn turned(positions: &[DVec3], triangles: &[[u32; 3]]) -> (Oriented, Vec<[u32; 3]>) {
        let (_, patches, o) = orient(MeshView { positions, triangles, pieces: &[] }, 1 << 20);
        let t = triangles.iter().enumerate().map(|(f, &t)| o.apply(&patches, f, t)).collect();
        (o, t)
    }

    fn flip(t: [u32; 3]) -> [u32; 3] {
        [t[0], t[2], t[1]]
    }

    #[test]
    fn consistent_meshes_are_left_as_they_are() {
        let m = icosphere(1.0, 3);
        let (o, t) = turned(&m.positions, &m.triangles);
        assert_eq!((o.orient, o.turned, &t), (1, Turned::default(), &m.triangles));
        let inward: Vec<[u32; 3]> = m.triangles.iter().map(|&t| flip(t)).collect();
        let (o, t) = turned(&m.positions, &inward);
        assert_eq!((o.orient, o.turned, &t), (-1, Turned::default(), &inward));
        // An open sheet facing down (no column crosses twice): taken as it is.
        let sheet = [DVec3::ZERO, DVec3::X, DVec3::Y];
        let (o, t) = turned(&sheet, &[[0, 2, 1]]);
        assert_eq!((o.orient, o.turned.faces, t), (1, 0, vec![[0, 2, 1]]));
    }

    #[test]
    fn faces_and_pieces_against_the_rest_are_turned() {
        let m = icosphere(1.0, 3);
        // A third of the faces flipped: turned back, whichever way the rest points.
        let mixed: Vec<[u32; 3]> = m.triangles.iter().enumerate().map(|(k, &t)| if k % 3 == 0 { flip(t) } else { t }).collect();
        let (o, t) = turned(&m.positions, &mixed);
        assert_eq!((o.orient, o.turned.faces, o.turned.patches, &t), (1, m.triangles.len().div_ceil(3), 1, &m.triangles));
        let two_thirds: Vec<[u32; 3]> = mixed.iter().map(|&t| flip(t)).collect();
        let (o, t) = turned(&m.positions, &two_thirds);
        assert_eq!((o.orient, o.turned.faces), (-1, m.triangles.len().div_ceil(3)));
        assert!(t.iter().zip(&m.triangles).all(|(&a, &b)| a == flip(b)), "all inward, as most faces were");
        // Beside it, a smaller sphere pointing in, closed, and one with a hole pointing in (its
        // crossings vote): both turned to point out, as the larger one does.
        let s = icosphere(0.3, 2);
        let mut pos = m.positions.clone();
        let mut tris = m.triangles.clone();
        let mut want = m.triangles.clone();
        for (shift, skip) in [(DVec3::new(3.0, 0.0, 0.0), None), (DVec3::new(0.0, 3.0, 0.0), Some(5))] {
            let n = pos.len() as u32;
            pos.extend(s.positions.iter().map(|&p| p + shift));
            for (_, t) in s.triangles.iter().enumerate().filter(|&(k, _)| Some(k) != skip) {
                let t = t.map(|v| v + n);
                tris.push(flip(t));
                want.push(t);
            }
        }
        let (o, t) = turned(&pos, &tris);
        assert_eq!((o.orient, o.turned.faces, o.turned.patches), (1, 2 * s.triangles.len() - 1, 2));
        assert_eq!(t, want);
    }

    #[test]
    fn cavities_and_parts_inside_others_keep_their_winding() {
        // A hollow sphere (its cavity's faces pointing in, out of the solid), and the same wound
        // inward throughout, and a sphere with a part inside it (pointing out): all left as they are.
        let (outer, inner) = (icosphere(1.0, 3), icosphere(0.5, 2));
        let n = outer.positions.len() as u32;
        let pos: Vec<DVec3> = outer.positions.iter().chain(&inner.positions).copied().collect();
        let part: Vec<[u32; 3]> = outer.triangles.iter().copied().chain(inner.triangles.iter().map(|t| t.map(|v| v + n))).collect();
        let hollow: Vec<[u32; 3]> = outer.triangles.iter().copied().chain(inner.triangles.iter().map(|t| flip(t.map(|v| v + n)))).collect();
        let inward: Vec<[u32; 3]> = hollow.iter().map(|&t| flip(t)).collect();
        for (name, tris, orient) in [("a part inside", &part, 1), ("hollow", &hollow, 1), ("hollow, inward", &inward, -1)] {
            let (o, t) = turned(&pos, tris);
            assert_eq!((o.orient, o.turned.faces, &t), (orient, 0, tris), "{name}");
        }
    }

    #[test]
    fn a_moebius_band_is_counted() {
        // Six quads around a loop, the last joined to the first with a half twist.
        let n = 6;
        let pos: Vec<DVec3> = (0..n)
            .flat_map(|k| {
                let a = std::f64::consts::TAU * k as f64 / n as f64;
                let (c, s) = (a.cos(), a.sin());
                let w = DVec3::new(c * (a / 2.0).cos(), s * (a / 2.0).cos(), (a / 2.0).sin()) * 0.3;
                [DVec3::new(c, s, 0.0) + w, DVec3::new(c, s, 0.0) - w]
            })
            .collect();
        let mut tris = Vec::new();
        for k in 0..n as u32 {
            let (a, b) = (2 * k, 2 * k + 1);
            let (c, d) = if k + 1 < n as u32 { (a + 2, b + 2) } else { (1, 0) };
            tris.push([a, b, d]);
            tris.push([a, d, c]);
        }
        let (o, _) = turned(&pos, &tris);
        assert_eq!(o.turned.unorientable_edges, 1);
    }
}
