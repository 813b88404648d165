//! The mesh's topology as a surface: boundary edges and loops, non-manifold edges, connected
//! pieces, and the patches its faces form across edges shared by exactly two of them. It decides
//! how the solid is read (`occupancy`): a closed mesh (no boundary edge) bounds a solid whose
//! even-odd parity is exact, any other surface is read one-sided from the orientation of its
//! crossings, which the patches let `occupancy::orientation` make consistent. Computed once per
//! mesh, with memory bounded by a budget: edges are counted in passes over ranges of their lower
//! vertex, each pass sorting the keys of its range. Faces with the same three corners count once,
//! as in the occupancy.

/// What the surface is, counted over the whole mesh.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Topology {
    /// Edges with one face: the rims of holes and of open sheets.
    pub boundary_edges: usize,
    /// Closed chains of boundary edges (connected groups of them): holes and open rims.
    pub boundary_loops: usize,
    /// Edges with three faces or more.
    pub nonmanifold_edges: usize,
    /// Connected pieces (by shared vertices) of the faces.
    pub pieces: usize,
}

impl Topology {
    /// Whether the surface is closed: no boundary edge, so that it bounds a solid whose even-odd
    /// parity along a line is exact (non-manifold edges where closed pieces touch keep it so).
    pub fn closed(&self) -> bool {
        self.boundary_edges == 0
    }

    /// The topology of `triangles` over `vertices` vertices, using about `budget` bytes for the
    /// edge keys beyond three words per vertex.
    pub fn of(triangles: &[[u32; 3]], vertices: usize, budget: usize) -> Topology {
        scan(triangles, vertices, budget, None).0
    }

    /// The topology and the faces' [`Patches`] (five more bytes per face; fewer than 2³¹ faces,
    /// as the ingest allows).
    pub fn with_patches(triangles: &[[u32; 3]], vertices: usize, budget: usize) -> (Topology, Patches) {
        assert!(triangles.len() < 1 << 31, "{} faces: the patches keep a face's index in 31 bits", triangles.len());
        let mut sets = FaceSets::new(triangles.len());
        let (t, pieces) = scan(triangles, vertices, budget, Some(&mut sets));
        (t, sets.patches(pieces))
    }
}

/// The faces joined across every edge that exactly two of them share, each with its winding
/// relative to the first face of its patch: through such an edge the two faces agree when they
/// run along it in opposite directions. Where sheets touch along a non-manifold edge, as many
/// of its faces running along it one way as the other, they are joined as they are.
#[derive(Clone, Debug, PartialEq)]
pub struct Patches {
    /// Per face, its patch (numbered in the order of their first faces).
    pub patch: Vec<u32>,
    /// Per face, whether its winding is the reverse of its patch's first face's.
    pub reversed: Vec<bool>,
    /// Per patch, whether it is a closed surface on its own: no edge of its faces is a boundary
    /// or non-manifold edge. Faces that repeat an earlier face (ignored everywhere) are patches
    /// of their own, not closed.
    pub closed: Vec<bool>,
    /// Edges shared by two faces that cannot be made to agree (a Möbius band's).
    pub unorientable_edges: usize,
    /// Per vertex, its connected piece (by shared vertices): the piece's lowest vertex.
    pub pieces: Vec<u32>,
}

/// Sets of faces with their parity to the set's root (union by lower index, path compression).
struct FaceSets {
    parent: Vec<u32>,
    /// Per face: [`ODD`] (parity to the parent), [`OPEN`], [`SEEN`].
    flags: Vec<u8>,
    conflicts: usize,
}

const ODD: u8 = 1;
/// An edge of the face is a boundary or non-manifold edge.
const OPEN: u8 = 2;
/// An edge of the face survived the removal of repeated faces.
const SEEN: u8 = 4;

impl FaceSets {
    fn new(n: usize) -> Self {
        FaceSets { parent: (0..n as u32).collect(), flags: vec![0; n], conflicts: 0 }
    }

    /// The root of `f` and the parity of `f` to it.
    fn find(&mut self, f: u32) -> (u32, u8) {
        let (mut r, mut p) = (f, 0);
        while self.parent[r as usize] != r {
            p ^= self.flags[r as usize] & ODD;
            r = self.parent[r as usize];
        }
        let (mut x, mut px) = (f, p);
        while self.parent[x as usize] != x {
            let (next, nx) = (self.parent[x as usize], px ^ (self.flags[x as usize] & ODD));
            self.parent[x as usize] = r;
            self.flags[x as usize] = (self.flags[x as usize] & !ODD) | px;
            (x, px) = (next, nx);
        }
        (r, p)
    }

    /// Joins `a` and `b` with parity `odd` between them (counted as a conflict when they are
    /// joined already with the other parity).
    fn join(&mut self, a: u32, b: u32, odd: u8) {
        let ((ra, pa), (rb, pb)) = (self.find(a), self.find(b));
        if ra == rb {
            self.conflicts += usize::from(pa ^ pb != odd);
        } else {
            let (lo, hi) = (ra.min(rb), ra.max(rb));
            self.parent[hi as usize] = lo;
            self.flags[hi as usize] = (self.flags[hi as usize] & !ODD) | (pa ^ pb ^ odd);
        }
    }

    /// The patches, with the vertices' `pieces`.
    fn patches(mut self, pieces: Vec<u32>) -> Patches {
        let n = self.parent.len();
        let mut reversed = vec![false; n];
        for f in 0..n {
            reversed[f] = self.find(f as u32).1 == ODD;
        }
        // Every face now points at its root, which is no higher: number the roots in order.
        let mut closed: Vec<bool> = Vec::new();
        for f in 0..n {
            let (r, open) = (self.parent[f] as usize, self.flags[f] & OPEN != 0 || self.flags[f] & SEEN == 0);
            if r == f {
                self.parent[f] = closed.len() as u32;
                closed.push(!open);
            } else {
                self.parent[f] = self.parent[r];
                closed[self.parent[f] as usize] &= !open;
            }
        }
        Patches { patch: self.parent, reversed, closed, unorientable_edges: self.conflicts, pieces }
    }
}

/// The counts of [`Topology`], and `sets` joined across the manifold edges; with `sets`, also
/// each vertex's piece ([`Patches::pieces`]).
fn scan(triangles: &[[u32; 3]], vertices: usize, budget: usize, sets: Option<&mut FaceSets>) -> (Topology, Vec<u32>) {
    let sets_wanted = sets.is_some();
    // The pieces (by shared vertices) are joined while the edges are matched.
    let ((mut pieces, used), (mut rims, on_rim, boundary_edges, nonmanifold_edges)) = rayon::join(
        || {
            let mut pieces = UnionFind::new(vertices);
            let mut used = vec![false; vertices];
            for t in triangles {
                for &v in t {
                    used[v as usize] = true;
                }
                pieces.union(t[0], t[1]);
                pieces.union(t[0], t[2]);
            }
            (pieces, used)
        },
        || edges(triangles, vertices, budget, sets),
    );
    let roots = |uf: &mut UnionFind, keep: &[bool]| (0..vertices as u32).filter(|&v| keep[v as usize] && uf.find(v) == v).count();
    let t = Topology { boundary_edges, boundary_loops: roots(&mut rims, &on_rim), nonmanifold_edges, pieces: roots(&mut pieces, &used) };
    let of = if sets_wanted { (0..vertices as u32).map(|v| pieces.find(v)).collect() } else { Vec::new() };
    (t, of)
}

/// The edges of [`scan`]: the rims joined across the boundary edges, which vertices lie on one,
/// the boundary and non-manifold edges counted, and `sets` joined across the manifold edges.
fn edges(triangles: &[[u32; 3]], vertices: usize, budget: usize, mut sets: Option<&mut FaceSets>) -> (UnionFind, Vec<bool>, usize, usize) {
    let mut rims = UnionFind::new(vertices);
    let mut on_rim = vec![false; vertices];
    let (mut boundary_edges, mut nonmanifold_edges) = (0, 0);
    // Edges per lower vertex, to size the ranges.
    let mut degree = vec![0u32; vertices];
    for t in triangles {
        for k in 0..3 {
            degree[t[k].min(t[(k + 1) % 3]) as usize] += 1;
        }
    }
    let per_pass = (budget / 16).max(1 << 16);
    let mut lo = 0;
    while lo < vertices {
        let (mut hi, mut n) = (lo, 0usize);
        while hi < vertices && (n == 0 || n + (degree[hi] as usize) <= per_pass) {
            n += degree[hi] as usize;
            hi += 1;
        }
        // Each edge with its face's third corner, so that a duplicated face (which the
        // occupancy drops) is counted once, and with the face (its top bit: the face runs along
        // the edge from the higher corner to the lower).
        // Sorted: bucketed by the lower corner (the degrees are the buckets' sizes), then each
        // bucket by the rest, which is a full sort's order (the keys are distinct).
        let mut at: Vec<usize> = Vec::with_capacity(hi - lo + 1);
        at.push(0);
        for v in lo..hi {
            at.push(at[v - lo] + degree[v] as usize);
        }
        let mut keys: Vec<(u64, u32, u32)> = vec![(0, 0, 0); n];
        let mut fill = at[..hi - lo].to_vec();
        for (f, t) in triangles.iter().enumerate() {
            for k in 0..3 {
                let (a, b) = (t[k].min(t[(k + 1) % 3]), t[k].max(t[(k + 1) % 3]));
                if (lo..hi).contains(&(a as usize)) {
                    let back = u32::from(t[k] > t[(k + 1) % 3]) << 31;
                    let slot = &mut fill[a as usize - lo];
                    keys[*slot] = ((a as u64) << 32 | b as u64, t[(k + 2) % 3], f as u32 | back);
                    *slot += 1;
                }
            }
        }
        for w in at.windows(2) {
            keys[w[0]..w[1]].sort_unstable();
        }
        keys.dedup_by_key(|k| (k.0, k.1));
        for run in keys.chunk_by(|x, y| x.0 == y.0) {
            let (a, b) = ((run[0].0 >> 32) as u32, run[0].0 as u32);
            match run.len() {
                1 => {
                    boundary_edges += 1;
                    rims.union(a, b);
                    on_rim[a as usize] = true;
                    on_rim[b as usize] = true;
                }
                2 => {}
                _ => nonmanifold_edges += 1,
            }
            if let Some(s) = sets.as_deref_mut() {
                const FACE: u32 = (1 << 31) - 1;
                for k in run {
                    s.flags[(k.2 & FACE) as usize] |= SEEN | if run.len() == 2 { 0 } else { OPEN };
                }
                if let [x, y] = run {
                    // Running along the edge the same way, the two faces disagree.
                    s.join(x.2 & FACE, y.2 & FACE, u8::from(x.2 >> 31 == y.2 >> 31));
                } else if run.len() > 2 {
                    // Sheets that touch along the edge, as many running along it each way,
                    // agree as they are: each face running one way joins one running the other.
                    let (back, ahead): (Vec<_>, Vec<_>) = run.iter().map(|k| k.2).partition(|f| f >> 31 == 1);
                    if back.len() == ahead.len() {
                        for (x, y) in back.iter().zip(&ahead) {
                            s.join(x & FACE, y & FACE, 0);
                        }
                    }
                }
            }
        }
        lo = hi;
    }
    (rims, on_rim, boundary_edges, nonmanifold_edges)
}

impl std::fmt::Display for Topology {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        let what =
            if self.closed() { "closed (read by even-odd parity)" } else { "not closed (read one-sided from the faces' orientation)" };
        write!(
            f,
            "{what}: {} boundary edges in {} loops, {} non-manifold edges, {} pieces",
            self.boundary_edges, self.boundary_loops, self.nonmanifold_edges, self.pieces
        )
    }
}

/// Disjoint sets of vertices (path halving, union by index).
pub(crate) struct UnionFind(Vec<u32>);

impl UnionFind {
    pub(crate) fn new(n: usize) -> Self {
        UnionFind((0..n as u32).collect())
    }
    pub(crate) fn find(&mut self, mut v: u32) -> u32 {
        while self.0[v as usize] != v {
            let p = self.0[self.0[v as usize] as usize];
            self.0[v as usize] = p;
            v = p;
        }
        v
    }
    pub(crate) fn union(&mut self, a: u32, b: u32) {
        let (a, b) = (self.find(a), self.find(b));
        if a != b {
            self.0[a.max(b) as usize] = a.min(b);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::shapes::icosphere;

    #[test]
    fn counts_holes_pieces_and_fins_in_any_number_of_passes() {
        let s = icosphere(1.0, 3);
        let n = s.positions.len() as u32;
        assert_eq!(Topology::of(&s.triangles, s.positions.len(), 1 << 20), Topology { pieces: 1, ..Default::default() });
        // Two spheres, the second with two faces apart removed (two holes), and a fin on an
        // edge of the first (three faces on that edge; its two free edges make a third rim), and
        // a face repeated (counted once).
        let mut all = s.triangles.clone();
        all.extend(s.triangles.iter().enumerate().filter(|(i, _)| *i != 0 && *i != 500).map(|(_, x)| x.map(|v| v + n)));
        let [a, b, _] = s.triangles[7];
        all.push([a, b, 2 * n]);
        all.push(all[9]);
        let want = Topology::of(&all, 2 * n as usize + 1, 1 << 30);
        assert_eq!(want, Topology { boundary_edges: 8, boundary_loops: 3, nonmanifold_edges: 1, pieces: 2 });
        assert_eq!(Topology::of(&all, 2 * n as usize + 1, 1), want, "one pass per vertex range gives the same counts");
        let (_, patches) = Topology::with_patches(&all, 2 * n as usize + 1, 1 << 30);
        assert_eq!(Topology::with_patches(&all, 2 * n as usize + 1, 1).1, patches, "and the same patches");
        // The first sphere is cut by the fin's edge (non-manifold) but stays one patch through
        // its other edges; the second, the fin and the repeated face are patches of their own.
        assert_eq!(patches.closed, [false, false, false, false]);
        assert_eq!(patches.patch[9], 0);
        assert_eq!((patches.patch[all.len() - 2], patches.patch[all.len() - 1]), (2, 3));
        assert!(patches.reversed.iter().all(|&r| !r), "{:?}", patches.reversed.iter().filter(|&&r| r).count());
        assert_eq!(patches.unorientable_edges, 0);
    }
}
