//! Tile plan and binning: the xy extent of the mesh is cut into square tiles of columns, each
//! with a halo of at least the kernel radius; every vertex is owned by exactly one tile and
//! every triangle is binned to each tile whose extended range it may touch.
//!
//! Key concepts:
//! - [`GridFrame`]: world → grid (voxel) coordinates, `g = (p − origin)/h`. Columns stand at
//!   integer (i, j). The frame is global, so a column's content does not depend on the tiling and
//!   results are identical for any tile size.
//! - [`TilePlan`]: plain data (tile width, halo, tile counts), testable without running.
//! - [`Binning`]: CSR lists of the vertices each tile owns and the triangles it needs.
//!
//! Tiles span the whole z range of the mesh, so the inside/outside state of every column comes
//! from the complete column (see `occupancy`); bricks in z are cut later, by the FFT integrator.

use crate::mesh::MeshView;
use glam::DVec3;

/// ⌊x⌋ as an integer without a libm call (baseline x86-64 has no rounding instruction); x is
/// a grid coordinate, well inside the i64 range.
#[inline(always)]
pub fn floor_i(x: f64) -> i64 {
    let t = x as i64;
    t - ((t as f64) > x) as i64
}

/// ⌈x⌉ as an integer, see [`floor_i`].
#[inline(always)]
pub fn ceil_i(x: f64) -> i64 {
    let t = x as i64;
    t + ((t as f64) < x) as i64
}

/// World ↔ grid coordinates: `g = (p − origin) / h`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GridFrame {
    /// World position of grid point (0, 0, 0).
    pub origin: DVec3,
    /// Grid step in world units.
    pub h: f64,
}

impl GridFrame {
    /// Grid coordinates of a world point.
    #[inline]
    pub fn to_grid(&self, p: DVec3) -> DVec3 {
        (p - self.origin) / self.h
    }
}

/// Index of a tile in the plan's row-major tile grid.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct TileId(pub u32);

/// Half-open rectangle of column indices `[i0, i1) × [j0, j1)`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ColumnRect {
    /// First column along x.
    pub i0: i64,
    /// First column along y.
    pub j0: i64,
    /// One past the last column along x.
    pub i1: i64,
    /// One past the last column along y.
    pub j1: i64,
}

impl ColumnRect {
    /// Columns along x.
    pub fn nx(&self) -> usize {
        (self.i1 - self.i0) as usize
    }
    /// Columns along y.
    pub fn ny(&self) -> usize {
        (self.j1 - self.j0) as usize
    }
}

/// The tiling of one scale: plain data.
#[derive(Clone, Debug, PartialEq)]
pub struct TilePlan {
    /// The global grid frame.
    pub frame: GridFrame,
    /// Kernel radius in grid units.
    pub radius_vox: f64,
    /// Core width of a tile in columns.
    pub tile_cols: i64,
    /// Halo in columns on each side (≥ radius_vox + the integrator's stencil).
    pub halo_cols: i64,
    /// Number of tiles along x.
    pub ntx: i64,
    /// Number of tiles along y.
    pub nty: i64,
}

impl TilePlan {
    /// Plans the tiles of a mesh with bounding box `bbox` for a kernel of `radius_world` at grid step `h_world`.
    /// `extra_halo` is the integrator's stencil beyond the radius (1 for columns, 3 for FFT).
    pub fn new(bbox: (DVec3, DVec3), radius_world: f64, h_world: f64, tile_cols: i64, extra_halo: i64) -> TilePlan {
        let (lo, hi) = bbox;
        let radius_vox = radius_world / h_world;
        let halo_cols = radius_vox.ceil() as i64 + extra_halo;
        let margin = (halo_cols + 1) as f64 * h_world;
        let origin = DVec3::new(lo.x - margin, lo.y - margin, lo.z - margin);
        let frame = GridFrame { origin, h: h_world };
        let span = frame.to_grid(hi);
        let tile_cols = tile_cols.max(1);
        let ntx = (span.x.floor() as i64) / tile_cols + 1;
        let nty = (span.y.floor() as i64) / tile_cols + 1;
        TilePlan { frame, radius_vox, tile_cols, halo_cols, ntx, nty }
    }

    /// The tile that owns a vertex at grid position `g`.
    #[inline]
    pub fn owner(&self, g: DVec3) -> TileId {
        // Unreferenced vertices may lie anywhere (even 10³⁰ grid steps away): clamp first, so
        // that the integer conversion stays in range; they land in a border tile either way.
        let c = |x: f64| floor_i(x.clamp(-1e15, 1e15));
        let tx = (c(g.x) / self.tile_cols).clamp(0, self.ntx - 1);
        let ty = (c(g.y) / self.tile_cols).clamp(0, self.nty - 1);
        TileId((ty * self.ntx + tx) as u32)
    }

    /// The plan with a halo wider by `cols` columns, its grid frame and tiles unchanged: the
    /// columns integrator's one-sided balls read crossings along x and y up to
    /// `integrate::columns::REACH` beyond the radius, which must lie before a tile's last column.
    pub fn widened(mut self, cols: i64) -> TilePlan {
        self.halo_cols += cols;
        self
    }

    /// Columns owned by a tile (its core).
    pub fn core(&self, t: TileId) -> ColumnRect {
        let (tx, ty) = (t.0 as i64 % self.ntx, t.0 as i64 / self.ntx);
        ColumnRect { i0: tx * self.tile_cols, j0: ty * self.tile_cols, i1: (tx + 1) * self.tile_cols, j1: (ty + 1) * self.tile_cols }
    }

    /// Columns a tile needs: its core plus the halo.
    pub fn extended(&self, t: TileId) -> ColumnRect {
        let c = self.core(t);
        let h = self.halo_cols;
        ColumnRect { i0: c.i0 - h, j0: c.j0 - h, i1: c.i1 + h, j1: c.j1 + h }
    }

    /// Most tiles a plan may have (the binning keeps a word per tile).
    pub const MAX_TILES: usize = 1 << 24;

    /// Number of tiles, or `None` beyond [`TilePlan::MAX_TILES`].
    pub fn tile_count(&self) -> Option<usize> {
        (self.ntx as u128 * self.nty as u128).try_into().ok().filter(|&n: &usize| n <= Self::MAX_TILES)
    }

    /// Checks the plan's invariants; tests call it after each change.
    pub fn assert_well_formed(&self) {
        assert!(self.halo_cols as f64 >= self.radius_vox + 1.0, "halo {} below radius {} + 1", self.halo_cols, self.radius_vox);
        assert!(self.tile_cols >= 1 && self.ntx >= 1 && self.nty >= 1);
        assert!(self.frame.h > 0.0);
    }
}

/// A buffer of plain values (`u32`, `u64`) in anonymous memory or in a memory-mapped file of the
/// job directory.
pub enum Buf {
    /// Anonymous memory: `u64` words (so that any element type is aligned) and the length in bytes.
    Mem(Vec<u64>, usize),
    /// A writable file mapping (page aligned).
    Map(memmap2::MmapMut),
}

impl Buf {
    /// A zeroed anonymous buffer of `bytes` bytes.
    pub fn zeroed(bytes: usize) -> Buf {
        Buf::Mem(vec![0; bytes.div_ceil(8)], bytes)
    }

    /// The bytes.
    pub fn bytes(&self) -> &[u8] {
        match self {
            Buf::Mem(v, n) => &bytemuck::cast_slice(v)[..*n],
            Buf::Map(m) => m,
        }
    }

    fn bytes_mut(&mut self) -> &mut [u8] {
        match self {
            Buf::Mem(v, n) => &mut bytemuck::cast_slice_mut(v)[..*n],
            Buf::Map(m) => m,
        }
    }

    /// The values, or `None` when the length is not a whole number of them.
    pub fn typed<T: bytemuck::Pod>(&self) -> Option<&[T]> {
        // Both backings are aligned for any element type: u64 words, or page-aligned maps.
        bytemuck::try_cast_slice(self.bytes()).ok()
    }

    pub(crate) fn typed_mut<T: bytemuck::Pod>(&mut self) -> &mut [T] {
        bytemuck::try_cast_slice_mut(self.bytes_mut()).expect("buffers are made a whole number of values long")
    }

    /// Writes a mapped buffer through to its file (`msync`); a no-op in memory.
    pub fn flush(&self) -> std::io::Result<()> {
        match self {
            Buf::Map(m) => m.flush(),
            Buf::Mem(..) => Ok(()),
        }
    }
}

/// Makes a zeroed buffer of the given bytes, named by a file name in a job directory.
pub type Alloc<'a> = &'a (dyn Fn(&str, usize) -> std::io::Result<Buf> + Sync);

/// Anonymous-memory buffers, for in-memory runs.
pub fn mem_alloc(_: &str, bytes: usize) -> std::io::Result<Buf> {
    Ok(Buf::zeroed(bytes))
}

/// The buffers of a binning and their element sizes, in the order [`Binning::from_parts`]
/// takes them; a job directory stores each as `<name>.bin`.
pub const BIN_PARTS: [(&str, usize); 6] = [("tiles", 4), ("vert_start", 4), ("verts", 4), ("vert_slot", 4), ("tri_start", 8), ("tris", 4)];

/// Triangles per chunk of the parallel counting sort; the chunking does not change the result.
const CHUNK: usize = 1 << 20;

/// Which vertices each tile owns and which triangles it needs, in CSR form, built by counting
/// sorts that keep vertex and triangle order within each tile. Counts of triangle entries are
/// `u64` (a triangle is binned to every tile it may touch, so their sum can pass 2³²).
pub struct Binning {
    parts: [Buf; 6],
}

/// Why saved binning buffers were refused.
#[derive(Debug, thiserror::Error)]
#[error("the binning is inconsistent: {0}")]
pub struct BinningError(String);

impl Binning {
    /// Bins the vertices (those marked in `eval`, or all) and all triangles, into buffers from
    /// `alloc`. Two parallel passes over the triangles (count, fill) per chunk of 2²⁰ triangles at most.
    pub fn new(plan: &TilePlan, mesh: MeshView, eval: Option<&[bool]>, alloc: Alloc) -> std::io::Result<Binning> {
        use rayon::prelude::*;
        let nv = mesh.positions.len();
        let too_many = |what: &str| std::io::Error::other(format!("{what} do not fit 32-bit indices"));
        if nv >= u32::MAX as usize || mesh.triangles.len() >= u32::MAX as usize {
            return Err(too_many("the mesh's vertices or triangles"));
        }
        let nt = plan.tile_count().ok_or_else(|| too_many("the plan's tiles"))?;
        let grid = |v: u32| plan.frame.to_grid(mesh.positions[v as usize]);
        let wanted = |v: usize| eval.is_none_or(|e| e[v]);
        // Vertices: counting sort by owner tile (serial: one cheap pass).
        let mut count = vec![0u32; nt];
        for v in 0..nv {
            if wanted(v) {
                count[plan.owner(grid(v as u32)).0 as usize] += 1;
            }
        }
        let dense: Vec<u32> = (0..nt as u32).filter(|&t| count[t as usize] > 0).collect();
        let mut slot = vec![u32::MAX; nt];
        for (k, &t) in dense.iter().enumerate() {
            slot[t as usize] = k as u32;
        }
        let nd = dense.len();
        let mut tiles = alloc(BIN_PARTS[0].0, 4 * nd)?;
        tiles.typed_mut::<u32>().copy_from_slice(&dense);
        let mut vert_start = alloc(BIN_PARTS[1].0, 4 * (nd + 1))?;
        let vs = vert_start.typed_mut::<u32>();
        for (k, &t) in dense.iter().enumerate() {
            vs[k + 1] = vs[k] + count[t as usize];
        }
        drop(count);
        let mut fill: Vec<u32> = vs[..nd].to_vec();
        let mut verts = alloc(BIN_PARTS[2].0, 4 * vs[nd] as usize)?;
        let mut vert_slot = alloc(BIN_PARTS[3].0, 4 * nv)?;
        let (out, slots) = (verts.typed_mut::<u32>(), vert_slot.typed_mut::<u32>());
        for v in 0..nv {
            slots[v] = u32::MAX;
            if wanted(v) {
                let k = slot[plan.owner(grid(v as u32)).0 as usize] as usize;
                out[fill[k] as usize] = v as u32;
                slots[v] = fill[k];
                fill[k] += 1;
            }
        }
        // Triangles: every live tile whose extended rectangle overlaps the triangle's columns.
        let tiles_of = |t: &[u32; 3], f: &mut dyn FnMut(usize)| {
            let [a, b, c] = t.map(grid);
            // Whole-cell bounds: columns along x and y also cross triangles between z-columns.
            let (c0, c1) = (floor_i(a.x.min(b.x).min(c.x)), ceil_i(a.x.max(b.x).max(c.x)));
            let (r0, r1) = (floor_i(a.y.min(b.y).min(c.y)), ceil_i(a.y.max(b.y).max(c.y)));
            let (h, w) = (plan.halo_cols, plan.tile_cols);
            let tx0 = (c0 - h).div_euclid(w).max(0);
            let tx1 = (c1 + h).div_euclid(w).min(plan.ntx - 1);
            let ty0 = (r0 - h).div_euclid(w).max(0);
            let ty1 = (r1 + h).div_euclid(w).min(plan.nty - 1);
            for ty in ty0..=ty1 {
                for tx in tx0..=tx1 {
                    let k = slot[(ty * plan.ntx + tx) as usize];
                    if k != u32::MAX {
                        f(k as usize);
                    }
                }
            }
        };
        // Four chunks per thread at least (balance), at most CHUNK triangles each (the per-chunk
        // counts are nd words); the tiles' lists come out in global triangle order either way.
        let chunk = (mesh.triangles.len() / (4 * rayon::current_num_threads())).clamp(1 << 14, CHUNK);
        let chunks: Vec<&[[u32; 3]]> = mesh.triangles.chunks(chunk).collect();
        // Per chunk and tile counts, then each chunk's start inside each tile's list.
        let mut at: Vec<Vec<u64>> = chunks
            .par_iter()
            .map(|ch| {
                let mut c = vec![0u64; nd];
                for t in *ch {
                    tiles_of(t, &mut |k| c[k] += 1);
                }
                c
            })
            .collect();
        let mut tri_start = alloc(BIN_PARTS[4].0, 8 * (nd + 1))?;
        let mut total = 0u64;
        {
            let ts = tri_start.typed_mut::<u64>();
            for k in 0..nd {
                ts[k] = total;
                for c in at.iter_mut() {
                    let n = c[k];
                    c[k] = total;
                    total += n;
                }
            }
            ts[nd] = total;
        }
        let total =
            usize::try_from(total).ok().filter(|t| t.checked_mul(4).is_some()).ok_or_else(|| too_many("the binned triangle entries"))?;
        // Each chunk's range in tile k ends where the next chunk's begins (or the tile's list).
        let ends: Vec<Vec<u64>> = (0..chunks.len())
            .map(|ci| (0..nd).map(|k| if ci + 1 < chunks.len() { at[ci + 1][k] } else { tri_start.typed_mut::<u64>()[k + 1] }).collect())
            .collect();
        let mut tris = alloc(BIN_PARTS[5].0, 4 * total)?;
        let out = tris.typed_mut::<u32>();
        let out_len = out.len() as u64;
        let out = SharedU32(out.as_mut_ptr());
        chunks.par_iter().zip(at.par_iter_mut()).zip(&ends).enumerate().for_each(|(ci, ((ch, fill), end))| {
            for (i, t) in ch.iter().enumerate() {
                tiles_of(t, &mut |k| {
                    let at = fill[k];
                    // The write stays inside this chunk's own range of tile k, so threads never
                    // write the same slot, and inside the buffer: checked here, not assumed.
                    assert!(at < end[k] && end[k] <= out_len, "binning count and fill disagree");
                    // SAFETY: `at` is below the buffer's length (checked above) and inside the
                    // range [at[ci][k], end[k]) that only chunk `ci` writes.
                    unsafe { *out.get().add(at as usize) = (ci * chunk + i) as u32 };
                    fill[k] += 1;
                });
            }
        });
        Ok(Binning { parts: [tiles, vert_start, verts, vert_slot, tri_start, tris] })
    }

    /// A binning from buffers saved earlier, in [`BIN_PARTS`] order, checked for consistency
    /// against a mesh of `n_vertices` vertices and `n_triangles` triangles (so that damaged
    /// files are refused, not read out of bounds).
    pub fn from_parts(parts: [Buf; 6], n_vertices: usize, n_triangles: usize) -> Result<Binning, BinningError> {
        let bad = |what: String| Err(BinningError(what));
        for ((name, size), p) in BIN_PARTS.iter().zip(&parts) {
            if p.bytes().len() % size != 0 {
                return bad(format!("{name} has {} bytes, not a whole number of {size}-byte values", p.bytes().len()));
            }
        }
        let b = Binning { parts };
        let (nd, vs, ts) = (b.tiles_all().len(), b.vert_starts(), b.tri_starts());
        if vs.len() != nd + 1 || ts.len() != nd + 1 || vs[0] != 0 || ts[0] != 0 {
            return bad(format!("{nd} tiles but {} vertex and {} triangle offsets", vs.len(), ts.len()));
        }
        if !vs.is_sorted() || !ts.is_sorted() || !b.tiles_all().windows(2).all(|w| w[0] < w[1]) {
            return bad("offsets or tiles out of order".into());
        }
        if vs[nd] as usize != b.verts_all().len() || ts[nd] != b.tris_all().len() as u64 || b.slots().len() != n_vertices {
            return bad("list lengths do not match their offsets".into());
        }
        if b.verts_all().iter().any(|&v| v as usize >= n_vertices) || b.tris_all().iter().any(|&t| t as usize >= n_triangles) {
            return bad("an entry refers past the mesh".into());
        }
        if b.slots().iter().any(|&s| s != u32::MAX && (s as usize >= b.verts_all().len())) {
            return bad("a vertex slot refers past the vertex lists".into());
        }
        Ok(b)
    }

    /// The buffers, in [`BIN_PARTS`] order (to flush and checksum them when mapped).
    pub fn parts(&self) -> &[Buf; 6] {
        &self.parts
    }

    fn tiles_all(&self) -> &[u32] {
        self.parts[0].typed().unwrap_or(&[])
    }
    fn vert_starts(&self) -> &[u32] {
        self.parts[1].typed().unwrap_or(&[])
    }
    fn verts_all(&self) -> &[u32] {
        self.parts[2].typed().unwrap_or(&[])
    }
    fn slots(&self) -> &[u32] {
        self.parts[3].typed().unwrap_or(&[])
    }
    fn tri_starts(&self) -> &[u64] {
        self.parts[4].typed().unwrap_or(&[])
    }
    fn tris_all(&self) -> &[u32] {
        self.parts[5].typed().unwrap_or(&[])
    }

    /// Number of live tiles.
    pub fn len(&self) -> usize {
        self.tiles_all().len()
    }

    /// Whether no tile is live.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The plan's id of the `k`-th live tile.
    pub fn tile(&self, k: usize) -> TileId {
        TileId(self.tiles_all()[k])
    }

    /// Vertices owned by the `k`-th live tile, ascending.
    pub fn vertices(&self, k: usize) -> &[u32] {
        let s = self.vert_starts();
        &self.verts_all()[s[k] as usize..s[k + 1] as usize]
    }

    /// Triangles needed by the `k`-th live tile, ascending.
    pub fn triangles(&self, k: usize) -> &[u32] {
        let s = self.tri_starts();
        &self.tris_all()[s[k] as usize..s[k + 1] as usize]
    }

    /// The live tile that owns vertex `v` and the vertex's rank among its vertices; `None` for a
    /// vertex that was not binned.
    pub fn locate(&self, v: usize) -> Option<(usize, usize)> {
        let slot = *self.slots().get(v)?;
        if slot == u32::MAX {
            return None;
        }
        let k = self.vert_starts().partition_point(|&s| s <= slot) - 1;
        Some((k, (slot - self.vert_starts()[k]) as usize))
    }
}

/// A raw pointer that the parallel fill shares between threads writing disjoint slots.
#[derive(Clone, Copy)]
struct SharedU32(*mut u32);
// SAFETY: the fill gives every thread its own slots, checked at each write (`Binning::new`).
unsafe impl Send for SharedU32 {}
// SAFETY: as above; the pointer itself is only copied.
unsafe impl Sync for SharedU32 {}
impl SharedU32 {
    fn get(self) -> *mut u32 {
        self.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::shapes::Shape;

    #[test]
    fn every_vertex_owned_once_and_triangles_cover_halo() {
        let m = Shape::Torus { major: 1.0, minor: 0.3 }.mesh(0.05);
        for tile in [4, 16, 1000] {
            let plan = TilePlan::new(m.bbox(), 0.1, 0.1 / 8.0, tile, 1);
            plan.assert_well_formed();
            let grid: Vec<DVec3> = m.positions.iter().map(|p| plan.frame.to_grid(*p)).collect();
            let b = Binning::new(&plan, m.view(), None, &mem_alloc).unwrap();
            let mut seen = vec![0; grid.len()];
            for k in 0..b.len() {
                let core = plan.core(b.tile(k));
                for &v in b.vertices(k) {
                    seen[v as usize] += 1;
                    let g = grid[v as usize];
                    assert!(g.x >= core.i0 as f64 && g.x < core.i1 as f64 && g.y >= core.j0 as f64 && g.y < core.j1 as f64);
                }
                // Every triangle with a column in the extended rectangle is binned here.
                assert!(b.triangles(k).is_sorted() && b.vertices(k).is_sorted());
                let ext = plan.extended(b.tile(k));
                let have: std::collections::HashSet<u32> = b.triangles(k).iter().copied().collect();
                for (i, t) in m.triangles.iter().enumerate() {
                    let g = t.map(|v| grid[v as usize]);
                    let (c0, c1) = (g[0].x.min(g[1].x).min(g[2].x).ceil() as i64, g[0].x.max(g[1].x).max(g[2].x).floor() as i64);
                    let (r0, r1) = (g[0].y.min(g[1].y).min(g[2].y).ceil() as i64, g[0].y.max(g[1].y).max(g[2].y).floor() as i64);
                    if c0 <= c1 && r0 <= r1 && c0 < ext.i1 && c1 >= ext.i0 && r0 < ext.j1 && r1 >= ext.j0 {
                        assert!(have.contains(&(i as u32)), "tile {k} misses triangle {i}");
                    }
                }
            }
            assert!(seen.iter().all(|&s| s == 1));
        }
    }
}
