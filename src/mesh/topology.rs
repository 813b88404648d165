//! The mesh's topology as a surface: boundary edges and loops, non-manifold edges, connected
//! pieces. It decides how the solid is read (`occupancy`): a closed mesh (no boundary edge)
//! bounds a solid whose even-odd parity is exact, any other surface is read one-sided from the
//! orientation of its crossings. Computed once per mesh, with memory bounded by a budget: edges are counted in
//! passes over ranges of their lower vertex, each pass sorting the keys of its range. Faces with
//! the same three corners count once, as in the occupancy.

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
        let mut pieces = UnionFind::new(vertices);
        let mut used = vec![false; vertices];
        for t in triangles {
            for &v in t {
                used[v as usize] = true;
            }
            pieces.union(t[0], t[1]);
            pieces.union(t[0], t[2]);
        }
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
            // occupancy drops) is counted once.
            let mut keys: Vec<(u64, u32)> = Vec::with_capacity(n);
            for t in triangles {
                for k in 0..3 {
                    let (a, b) = (t[k].min(t[(k + 1) % 3]), t[k].max(t[(k + 1) % 3]));
                    if (lo..hi).contains(&(a as usize)) {
                        keys.push(((a as u64) << 32 | b as u64, t[(k + 2) % 3]));
                    }
                }
            }
            keys.sort_unstable();
            keys.dedup();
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
            }
            lo = hi;
        }
        let roots = |uf: &mut UnionFind, keep: &[bool]| (0..vertices as u32).filter(|&v| keep[v as usize] && uf.find(v) == v).count();
        Topology { boundary_edges, boundary_loops: roots(&mut rims, &on_rim), nonmanifold_edges, pieces: roots(&mut pieces, &used) }
    }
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
    }
}
