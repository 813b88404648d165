//! Triangle edge adjacency for tracing: for triangle t and edge k (corners k → k+1), the
//! triangle across it, or why there is none (a boundary edge of a rim or of a hole, or an edge
//! of three faces or more).
//!
//! The corners 3t + c are bucketed by vertex, in triangle order (a counting sort, each thread
//! taking a range of vertices); a neighbour is found when asked, among the corners at the
//! edge's lower vertex. Curves visit few of a big mesh's triangles, so nothing is computed per
//! edge up front, and only a surface whose curves reach a boundary has its boundary loops
//! classified (once, in parallel, when the first such curve is taken). The result is a function of the mesh alone, whatever the
//! threads. The buckets live in a buffer from an [`Alloc`]: anonymous memory, or a mapped file
//! (of a job directory), so that a big mesh's adjacency need not be anonymous memory.

use super::Stop;
use crate::brick::{Alloc, Buf};
use crate::mesh::MeshView;
use crate::mesh::topology::UnionFind;
use rayon::prelude::*;
use rustc_hash::FxHashMap as HashMap;
use std::sync::OnceLock;

/// No triangle (a boundary edge).
pub(super) const NONE: u32 = u32::MAX;
/// Across an edge with three faces or more.
const NON_MANIFOLD: u32 = u32::MAX - 1;

/// The edge adjacency of a mesh (see the module doc).
pub struct Adjacency {
    /// The corners 3t + c of each vertex, in triangle order: `corners[start[v]..start[v + 1]]`.
    corners: Buf,
    start: Vec<u32>,
    /// The half-edges 3t + k of boundary edges on holes, sorted: every boundary loop of a piece
    /// but its longest (a range map's or a cut part's outer rim). Found at the first boundary.
    holes: OnceLock<Vec<u32>>,
}

impl Adjacency {
    /// The adjacency of `mesh`'s triangles, in anonymous memory.
    pub fn new(mesh: MeshView) -> Adjacency {
        Adjacency::new_in(mesh, &crate::brick::mem_alloc).expect("anonymous memory")
    }

    /// The adjacency of `mesh`'s triangles, its buckets in the buffer `alloc` makes under the
    /// name `adjacency`.
    pub fn new_in(mesh: MeshView, alloc: Alloc) -> std::io::Result<Adjacency> {
        let (n, nt) = (mesh.positions.len(), mesh.triangles.len());
        assert!(3 * nt < NON_MANIFOLD as usize, "corners are numbered in u32");
        let parts = rayon::current_num_threads().clamp(1, n.max(1));
        let bounds: Vec<usize> = (0..=parts).map(|i| i * n / parts).collect();
        // Degrees, then bucket starts.
        let mut start = vec![0u32; n + 1];
        split(&mut start[1..], &bounds).into_par_iter().zip(bounds.par_windows(2)).for_each(|(count, r)| {
            for &v in mesh.triangles.as_flattened() {
                if (r[0]..r[1]).contains(&(v as usize)) {
                    count[v as usize - r[0]] += 1;
                }
            }
        });
        for v in 0..n {
            start[v + 1] += start[v];
        }
        let mut corners = alloc("adjacency", 12 * nt)?;
        let at: Vec<usize> = bounds.iter().map(|&v| start[v] as usize).collect();
        split(corners.typed_mut::<u32>(), &at).into_par_iter().zip(bounds.par_windows(2)).for_each(|(out, r)| {
            let base = start[r[0]];
            let mut next: Vec<u32> = start[r[0]..r[1]].iter().map(|&s| s - base).collect();
            for (i, &v) in mesh.triangles.as_flattened().iter().enumerate() {
                if (r[0]..r[1]).contains(&(v as usize)) {
                    let slot = &mut next[v as usize - r[0]];
                    out[*slot as usize] = i as u32;
                    *slot += 1;
                }
            }
        });
        Ok(Adjacency { corners, start, holes: OnceLock::new() })
    }

    /// Bytes the adjacency of `triangles` triangles over `vertices` vertices takes in anonymous
    /// memory at most (the bucket starts, 4 per vertex; the buckets, 12 per triangle, when they
    /// are anonymous; while holes are classified, two union-finds, 8 per vertex) and while it
    /// is only read (starts and, when anonymous, buckets).
    pub fn bytes(triangles: usize, vertices: usize, mapped: bool) -> (f64, f64) {
        let (t, v) = (triangles as f64, vertices as f64);
        let kept = 4.0 * v + if mapped { 0.0 } else { 12.0 * t };
        (kept + 8.0 * v, kept)
    }

    fn bucket(&self, v: u32) -> &[u32] {
        let c: &[u32] = self.corners.typed().expect("whole corners");
        &c[self.start[v as usize] as usize..self.start[v as usize + 1] as usize]
    }

    /// The first triangle of `v`, or none for an unreferenced vertex.
    pub fn incident(&self, v: usize) -> Option<u32> {
        self.bucket(v as u32).first().map(|&c| c / 3)
    }

    /// The triangle across edge k of triangle t of `tris`, [`NONE`] at a boundary edge, or
    /// `NON_MANIFOLD`: the half-edges {a, b} are counted once each, from the corner holding the
    /// lower vertex m (the edge out of it and, for a ≠ b, the edge into it).
    pub(super) fn across(&self, tris: &[[u32; 3]], t: u32, k: usize) -> u32 {
        let tri = tris[t as usize];
        let (a, b) = (tri[k], tri[(k + 1) % 3]);
        let (m, other) = (a.min(b), a.max(b));
        let (mut count, mut mate) = (0, NONE);
        let mut see = |h: u32| {
            count += 1;
            if h != 3 * t + k as u32 {
                mate = h / 3;
            }
        };
        for &corner in self.bucket(m) {
            let (u, c) = (corner / 3, corner % 3);
            let tri = tris[u as usize];
            if tri[(c as usize + 1) % 3] == other {
                see(corner);
            }
            if a != b && tri[(c as usize + 2) % 3] == other {
                see(3 * u + (c + 2) % 3);
            }
        }
        match count {
            1 => NONE,
            2 => mate,
            _ => NON_MANIFOLD,
        }
    }

    /// The triangle across edge k of triangle t of `tris`, or why there is none (a boundary
    /// edge is [`Stop::Boundary`] here; [`Adjacency::is_hole`] tells a hole's).
    pub(super) fn neighbour(&self, tris: &[[u32; 3]], t: u32, k: usize) -> Result<u32, Stop> {
        match self.across(tris, t, k) {
            NONE => Err(Stop::Boundary),
            NON_MANIFOLD => Err(Stop::NonManifold),
            next => Ok(next),
        }
    }

    /// Whether the boundary half-edge h = 3t + k of `mesh` lies on a hole rather than on its
    /// piece's rim. The first call classifies every boundary loop in parallel: it must not run
    /// inside a parallel section whose other jobs may call it too (a thread waiting on the
    /// classification's own parallel jobs could pick one of them up and wait on itself).
    pub(super) fn is_hole(&self, mesh: MeshView, h: u32) -> bool {
        self.holes.get_or_init(|| self.find_holes(mesh)).binary_search(&h).is_ok()
    }

    /// The boundary half-edges on holes, sorted: the boundary edges are chained into loops, and
    /// the longest loop of each piece (vertices joined by edges) is its rim.
    fn find_holes(&self, mesh: MeshView) -> Vec<u32> {
        let boundary: Vec<u32> = (0..3 * mesh.triangles.len() as u32)
            .into_par_iter()
            .filter(|&h| self.across(mesh.triangles, h / 3, h as usize % 3) == NONE)
            .collect();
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
}

/// `s` cut at the offsets `cuts` (increasing, from 0 to `s.len()`, as many pieces as gaps).
fn split<'a, T>(mut s: &'a mut [T], cuts: &[usize]) -> Vec<&'a mut [T]> {
    let mut out = Vec::with_capacity(cuts.len().saturating_sub(1));
    for w in cuts.windows(2) {
        let (head, tail) = std::mem::take(&mut s).split_at_mut(w[1] - w[0]);
        out.push(head);
        s = tail;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec3;

    /// Two triangles sharing an edge, a third on it (non-manifold), a fourth triangle's edge
    /// shared by two, a degenerate triangle and an unreferenced vertex: every neighbour as
    /// sorted edge keys give it, with any number of threads.
    #[test]
    fn neighbours_match_a_sort_of_the_edge_keys() {
        let positions: Vec<DVec3> = (0..10).map(|i| DVec3::new(i as f64, (i * i % 5) as f64, (i % 3) as f64)).collect();
        let triangles = vec![[0, 1, 2], [2, 1, 3], [4, 5, 6], [6, 5, 7], [5, 6, 8], [0, 0, 1], [1, 3, 3]];
        let mesh = MeshView { positions: &positions, triangles: &triangles, pieces: &[] };
        let mut keys: Vec<(u64, u32)> = Vec::new();
        for (t, tri) in triangles.iter().enumerate() {
            for k in 0..3 {
                let (a, b) = (tri[k], tri[(k + 1) % 3]);
                keys.push(((a.min(b) as u64) << 32 | a.max(b) as u64, (3 * t + k) as u32));
            }
        }
        for threads in [1, 2, 3] {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            let adj = pool.install(|| Adjacency::new(mesh));
            for &(key, h) in &keys {
                let same: Vec<u32> = keys.iter().filter(|k| k.0 == key).map(|k| k.1).collect();
                let want = match same.len() {
                    1 => NONE,
                    2 => same.iter().find(|&&o| o != h).map_or(h / 3, |o| o / 3),
                    _ => NON_MANIFOLD,
                };
                assert_eq!(adj.across(&triangles, h / 3, h as usize % 3), want, "half-edge {h}, {threads} threads");
            }
            let incident: Vec<Option<u32>> = (0..10).map(|v| adj.incident(v)).collect();
            assert_eq!(incident[..4], [Some(0), Some(0), Some(0), Some(1)]);
            assert_eq!(incident[9], None);
        }
    }
}
