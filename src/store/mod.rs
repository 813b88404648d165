//! Per-vertex result store: fixed-size `f32` records indexed by vertex id and scale.
//!
//! Tile workers push records into the store as they finish; the output writers read from it.
//! A vertex that never receives a value (unreferenced, or a degenerate ball) stays NaN. The
//! records have a fixed size so that the streaming issue can back this store by a
//! memory-mapped file without changing its interface.

pub mod output;

use crate::estimate::BallCurvature;
use crate::mesh::ply_write::VertexValues;

/// Fields of one record, in order; output names are `ball_<field>_r<scale>`.
pub const FIELDS: [&str; 11] = ["k1", "k2", "H", "K", "Hball", "nx", "ny", "nz", "d1x", "d1y", "d1z"];
/// Number of `f32` values per vertex and scale.
pub const RECORD: usize = FIELDS.len();

/// One record from a curvature estimate.
pub fn record(c: &BallCurvature) -> [f32; RECORD] {
    [c.k1, c.k2, c.mean(), c.gauss(), c.h_ball, c.normal.x, c.normal.y, c.normal.z, c.d1.x, c.d1.y, c.d1.z].map(|x| x as f32)
}

/// Results for `n_vertices` vertices at `n_scales` scales.
#[derive(Clone, Debug)]
pub struct ResultStore {
    n_scales: usize,
    data: Vec<f32>,
    names: Vec<String>,
}

impl ResultStore {
    pub fn new(n_vertices: usize, n_scales: usize) -> ResultStore {
        let names = (0..n_scales).flat_map(|s| FIELDS.iter().map(move |f| format!("ball_{f}_r{s}"))).collect();
        ResultStore { n_scales, data: vec![f32::NAN; n_vertices * n_scales * RECORD], names }
    }

    /// Number of vertices.
    pub fn len(&self) -> usize {
        self.data.len() / (self.n_scales * RECORD).max(1)
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Stores the record of vertex `v` at scale `s`.
    pub fn put(&mut self, v: u32, s: usize, rec: &[f32; RECORD]) {
        let o = (v as usize * self.n_scales + s) * RECORD;
        self.data[o..o + RECORD].copy_from_slice(rec);
    }

    /// The record of vertex `v` at scale `s`.
    pub fn get(&self, v: usize, s: usize) -> &[f32] {
        let o = (v * self.n_scales + s) * RECORD;
        &self.data[o..o + RECORD]
    }

    /// Vertices whose record at scale `s` has no value.
    pub fn nan_count(&self, s: usize) -> usize {
        (0..self.len()).filter(|&v| self.get(v, s)[0].is_nan()).count()
    }
}

impl VertexValues for ResultStore {
    fn names(&self) -> &[String] {
        &self.names
    }
    fn values(&self, v: usize, out: &mut [f32]) {
        let o = v * self.n_scales * RECORD;
        out.copy_from_slice(&self.data[o..o + self.n_scales * RECORD]);
    }
}
