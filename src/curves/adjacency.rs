//! Triangle edge adjacency for tracing: for triangle t and edge k (corners k → k+1), the
//! triangle across it, or why there is none (a boundary edge of a rim or of a hole, or an edge
//! of three faces or more).
//!
//! Built without sorting: the corners are bucketed by vertex (a counting sort, in triangle
//! order), then each triangle finds, in parallel, the half-edges that share each of its edges
//! among the corners at the edge's lower vertex. The result is a function of the mesh alone,
//! whatever the threads. The neighbours live in a buffer from an [`Alloc`]: anonymous memory,
//! or a mapped file (of a job directory), so that a big mesh's adjacency need not be anonymous
//! memory.

use crate::brick::{Alloc, Buf};
use crate::mesh::MeshView;
use crate::mesh::topology::UnionFind;
use rayon::prelude::*;
use rustc_hash::FxHashMap as HashMap;

/// No triangle (a boundary edge; an unreferenced vertex).
pub(super) const NONE: u32 = u32::MAX;
/// `across` of an edge with three faces or more.
const NON_MANIFOLD: u32 = u32::MAX - 1;

/// The edge adjacency of a mesh (see the module doc).
pub struct Adjacency {
    /// `[u32; 3]` per triangle: the triangle across each edge, [`NONE`] or `NON_MANIFOLD`.
    across: Buf,
    /// One triangle incident to each vertex, the first in triangle order (`u32::MAX` for
    /// unreferenced vertices).
    pub incident: Vec<u32>,
    /// The half-edges 3t + k of boundary edges on holes, sorted: every boundary loop of a piece
    /// but its longest (a range map's or a cut part's outer rim).
    holes: Vec<u32>,
}

impl Adjacency {
    /// The adjacency of `mesh`'s triangles, in anonymous memory.
    pub fn new(mesh: MeshView) -> Adjacency {
        Adjacency::new_in(mesh, &crate::brick::mem_alloc).expect("anonymous memory")
    }

    /// The adjacency of `mesh`'s triangles, its neighbours in the buffer `alloc` makes under the
    /// name `adjacency`.
    pub fn new_in(mesh: MeshView, alloc: Alloc) -> std::io::Result<Adjacency> {
        let (n, nt) = (mesh.positions.len(), mesh.triangles.len());
        assert!(3 * nt < NON_MANIFOLD as usize, "half-edges are numbered in u32");
        // Corners 3t + c bucketed by vertex, in triangle order (a counting sort).
        let mut start = vec![0u32; n + 1];
        for tri in mesh.triangles {
            for &v in tri {
                start[v as usize + 1] += 1;
            }
        }
        for v in 0..n {
            start[v + 1] += start[v];
        }
        let mut corners = vec![0u32; 3 * nt];
        let mut next = start.clone();
        for (t, tri) in mesh.triangles.iter().enumerate() {
            for (c, &v) in tri.iter().enumerate() {
                corners[next[v as usize] as usize] = (3 * t + c) as u32;
                next[v as usize] += 1;
            }
        }
        drop(next);
        let bucket = |v: usize| &corners[start[v] as usize..start[v + 1] as usize];
        let incident: Vec<u32> = (0..n).into_par_iter().map(|v| bucket(v).first().map_or(NONE, |&c| c / 3)).collect();
        let mut across = alloc("adjacency", 12 * nt)?;
        let tris = mesh.triangles;
        across.typed_mut::<[u32; 3]>().par_chunks_mut(1 << 12).enumerate().for_each(|(chunk, out)| {
            for (i, o) in out.iter_mut().enumerate() {
                let t = (chunk << 12) + i;
                for (k, slot) in o.iter_mut().enumerate() {
                    let (a, b) = (tris[t][k], tris[t][(k + 1) % 3]);
                    let (m, other) = (a.min(b), a.max(b));
                    // Every half-edge {a, b} once: from the corner holding m, the edge out of it
                    // (and, for a ≠ b, the edge into it).
                    let (mut count, mut mate) = (0, NONE);
                    for &cid in bucket(m as usize) {
                        let (u, c) = (cid / 3, (cid % 3) as usize);
                        let tri = tris[u as usize];
                        let mut see = |h: u32| {
                            count += 1;
                            if h != (3 * t + k) as u32 {
                                mate = h / 3;
                            }
                        };
                        if tri[(c + 1) % 3] == other {
                            see(3 * u + c as u32);
                        }
                        if a != b && tri[(c + 2) % 3] == other {
                            see(3 * u + ((c + 2) % 3) as u32);
                        }
                    }
                    *slot = match count {
                        1 => NONE,
                        2 => mate,
                        _ => NON_MANIFOLD,
                    };
                }
            }
        });
        drop(corners);
        drop(start);
        let holes = holes(mesh, across.typed::<[u32; 3]>().expect("whole triangles"));
        Ok(Adjacency { across, incident, holes })
    }

    /// Bytes the adjacency of `triangles` triangles over `vertices` vertices takes in anonymous
    /// memory while it is built (the corners by vertex, 12 per triangle, and their starts; the
    /// incident triangles and, with boundaries, two union-finds: 16 per vertex; the neighbours,
    /// 12 per triangle, when they are anonymous) and once built (the incident triangles, and
    /// the neighbours when anonymous; the holes' half-edges are few).
    pub fn bytes(triangles: usize, vertices: usize, mapped: bool) -> (f64, f64) {
        let (t, v) = (triangles as f64, vertices as f64);
        let across = if mapped { 0.0 } else { 12.0 * t };
        (12.0 * t + 16.0 * v + across, 4.0 * v + across)
    }

    /// The neighbours of each triangle.
    pub(super) fn across(&self) -> &[[u32; 3]] {
        self.across.typed().expect("whole triangles")
    }

    /// The triangle across edge k of triangle t, or why there is none.
    pub(super) fn neighbour(&self, t: u32, k: usize) -> Result<u32, super::Stop> {
        match self.across()[t as usize][k] {
            NONE if self.holes.binary_search(&(3 * t + k as u32)).is_ok() => Err(super::Stop::Hole),
            NONE => Err(super::Stop::Boundary),
            NON_MANIFOLD => Err(super::Stop::NonManifold),
            next => Ok(next),
        }
    }
}

/// The boundary half-edges on holes, sorted: the boundary edges are chained into loops, and the
/// longest loop of each piece (vertices joined by edges) is its rim.
fn holes(mesh: MeshView, across: &[[u32; 3]]) -> Vec<u32> {
    let boundary: Vec<u32> =
        (0..3 * across.len() as u32).into_par_iter().filter(|&h| across[h as usize / 3][h as usize % 3] == NONE).collect();
    if boundary.is_empty() {
        return boundary;
    }
    let n = mesh.positions.len();
    let mut pieces = UnionFind::new(n);
    for tri in mesh.triangles {
        pieces.union(tri[0], tri[1]);
        pieces.union(tri[0], tri[2]);
    }
    let ends = |h: u32| {
        let tri = mesh.triangles[h as usize / 3];
        (tri[h as usize % 3], tri[(h as usize % 3 + 1) % 3])
    };
    let mut loops = UnionFind::new(n);
    for &h in &boundary {
        let (a, b) = ends(h);
        loops.union(a, b);
    }
    let mut length: HashMap<u32, f64> = HashMap::default();
    for &h in &boundary {
        let (a, b) = ends(h);
        *length.entry(loops.find(a)).or_default() += (mesh.positions[b as usize] - mesh.positions[a as usize]).length();
    }
    let mut rim: HashMap<u32, (f64, u32)> = HashMap::default();
    let mut by_loop: Vec<(u32, f64)> = length.into_iter().collect();
    by_loop.sort_unstable_by_key(|l| l.0);
    for &(l, len) in &by_loop {
        let e = rim.entry(pieces.find(l)).or_insert((len, l));
        if len > e.0 {
            *e = (len, l);
        }
    }
    boundary
        .into_iter()
        .filter(|&h| {
            let l = loops.find(ends(h).0);
            rim[&pieces.find(l)].1 != l
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec3;

    /// Two triangles sharing an edge, a third on it (non-manifold), and a separate square with
    /// a degenerate triangle: every neighbour as the sorted edge keys would give it.
    #[test]
    fn neighbours_match_a_sort_of_the_edge_keys() {
        let positions: Vec<DVec3> = (0..9).map(|i| DVec3::new(i as f64, (i * i % 5) as f64, (i % 3) as f64)).collect();
        let triangles = vec![[0, 1, 2], [2, 1, 3], [4, 5, 6], [6, 5, 7], [5, 6, 8], [0, 0, 1], [1, 3, 3]];
        let mesh = MeshView { positions: &positions, triangles: &triangles };
        let adj = Adjacency::new(mesh);
        let mut keys: Vec<(u64, u32)> = Vec::new();
        for (t, tri) in triangles.iter().enumerate() {
            for k in 0..3 {
                let (a, b) = (tri[k], tri[(k + 1) % 3]);
                keys.push(((a.min(b) as u64) << 32 | a.max(b) as u64, (3 * t + k) as u32));
            }
        }
        for &(key, h) in &keys {
            let same: Vec<u32> = keys.iter().filter(|k| k.0 == key).map(|k| k.1).collect();
            let want = match same.len() {
                1 => NONE,
                2 => same.iter().find(|&&o| o != h).map_or(h / 3, |o| o / 3),
                _ => NON_MANIFOLD,
            };
            assert_eq!(adj.across()[h as usize / 3][h as usize % 3], want, "half-edge {h}");
        }
        assert_eq!(adj.incident[..4], [0, 0, 0, 1]);
    }
}
