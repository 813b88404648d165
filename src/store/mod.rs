//! Per-vertex result store: fixed-size `f32` records indexed by vertex id and scale.
//!
//! Tile workers push records into the store as they finish; the output writers read from it.
//! A vertex without a value (unreferenced, or a degenerate ball) holds NaN. Records have a
//! fixed size; the store lives in memory or in a memory-mapped file of the job directory.

pub mod output;

use crate::estimate::{BallCurvature, Estimator};
use crate::mesh::ply_write::VertexValues;

/// Fields of one record, in order; output names are `<estimator>_<field>_r<scale>`, where the
/// fifth field is `Hball`, `Hsphere` or `Hbary` (the mean curvature from the volume, the area,
/// or the patch's or curve's barycenter).
pub const FIELDS: [&str; 11] = ["k1", "k2", "H", "K", "H*", "nx", "ny", "nz", "d1x", "d1y", "d1z"];
/// Number of `f32` values per vertex and scale.
pub const RECORD: usize = FIELDS.len();

/// One record from a curvature estimate.
pub fn record(c: &BallCurvature) -> [f32; RECORD] {
    [c.k1, c.k2, c.mean(), c.gauss(), c.h_ball, c.normal.x, c.normal.y, c.normal.z, c.d1.x, c.d1.y, c.d1.z].map(|x| x as f32)
}

/// Where the records live: anonymous memory, or a memory-mapped file shared by every process
/// working on a job (each writes only the vertices its tiles own).
#[derive(Debug)]
enum Backing {
    Mem(Vec<f32>),
    Map(memmap2::MmapMut),
}

/// Results for `n_vertices` vertices in `n_slots` slots (one per scale and estimator, scale
/// major: slot = scale × estimators + estimator).
#[derive(Debug)]
pub struct ResultStore {
    n_slots: usize,
    data: Backing,
    names: Vec<String>,
}

/// Bytes of a store file.
pub fn file_bytes(n_vertices: usize, n_slots: usize) -> u64 {
    (n_vertices * n_slots * RECORD * 4) as u64
}

impl ResultStore {
    /// An in-memory store, every record NaN, with one slot per scale and estimator.
    pub fn new(n_vertices: usize, n_slots: usize, estimators: &[Estimator]) -> ResultStore {
        let names = names(n_slots, estimators);
        let n = names.len() / RECORD;
        ResultStore { n_slots: n, data: Backing::Mem(vec![f32::NAN; n_vertices * n * RECORD]), names }
    }

    /// Maps the store file `path` (created zeroed, under a temporary name then renamed, when
    /// absent). Every record is written by the tile that owns its vertex before it is read.
    pub fn open_mapped(path: &std::path::Path, n_vertices: usize, n_slots: usize, estimators: &[Estimator]) -> std::io::Result<ResultStore> {
        let names = names(n_slots, estimators);
        let n_slots = names.len() / RECORD;
        let want = file_bytes(n_vertices, n_slots);
        if !path.exists() {
            let tmp = path.with_extension("tmp");
            std::fs::File::create(&tmp)?.set_len(want)?;
            std::fs::rename(&tmp, path)?;
        }
        let f = std::fs::OpenOptions::new().read(true).write(true).open(path)?;
        let len = f.metadata()?.len();
        if len != want {
            return Err(std::io::Error::other(format!("{} has {len} bytes, expected {want}: the job directory is damaged (use --restart)", path.display())));
        }
        let data = if want == 0 {
            Backing::Mem(Vec::new())
        } else {
            // SAFETY: the file has the expected size; processes sharing it write disjoint
            // records (the tiles own disjoint vertices), and nothing truncates it while mapped.
            Backing::Map(unsafe { memmap2::MmapMut::map_mut(&f)? })
        };
        Ok(ResultStore { n_slots, data, names })
    }

    fn slice(&self) -> &[f32] {
        match &self.data {
            Backing::Mem(v) => v,
            Backing::Map(m) => bytemuck::cast_slice(&m[..]),
        }
    }

    /// Writes the mapped records through to the file (`msync`); a no-op in memory.
    pub fn flush(&self) -> std::io::Result<()> {
        match &self.data {
            Backing::Map(m) => m.flush(),
            Backing::Mem(_) => Ok(()),
        }
    }

    /// Number of vertices.
    pub fn len(&self) -> usize {
        self.slice().len() / (self.n_slots * RECORD).max(1)
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Stores the record of vertex `v` in slot `s`.
    pub fn put(&mut self, v: u32, s: usize, rec: &[f32; RECORD]) {
        let o = (v as usize * self.n_slots + s) * RECORD;
        let data: &mut [f32] = match &mut self.data {
            Backing::Mem(v) => v,
            Backing::Map(m) => bytemuck::cast_slice_mut(&mut m[..]),
        };
        data[o..o + RECORD].copy_from_slice(rec);
    }

    /// The record of vertex `v` in slot `s`.
    pub fn get(&self, v: usize, s: usize) -> &[f32] {
        let o = (v * self.n_slots + s) * RECORD;
        &self.slice()[o..o + RECORD]
    }

    /// Vertices whose record in slot `s` has no value.
    pub fn nan_count(&self, s: usize) -> usize {
        (0..self.len()).filter(|&v| self.get(v, s)[0].is_nan()).count()
    }
}

/// Property names of every slot, scale major.
fn names(n_slots: usize, estimators: &[Estimator]) -> Vec<String> {
    let mut out = Vec::new();
    for s in 0..n_slots {
        for e in estimators {
            for f in FIELDS {
                let f = if f == "H*" { e.h_field() } else { f };
                out.push(format!("{}_{f}_r{s}", e.name()));
            }
        }
    }
    out
}

impl VertexValues for ResultStore {
    fn names(&self) -> &[String] {
        &self.names
    }
    fn values(&self, v: usize, out: &mut [f32]) {
        let o = v * self.n_slots * RECORD;
        out.copy_from_slice(&self.slice()[o..o + self.n_slots * RECORD]);
    }
}
