//! Per-vertex result records: the in-memory store of a run, the [`Records`] view every consumer
//! reads (features, curves, output), and the [`VertexValues`] columns that output writers take.
//!
//! A record is [`RECORD`] `f32` values per vertex and slot (one slot per scale and estimator,
//! scale major), laid out by [`schema`]; a vertex without a value (unreferenced, or a degenerate
//! neighbourhood) holds NaN. Out-of-core jobs keep their records in the job directory
//! (`job::store`), behind the same [`Records`] trait.

pub mod schema;

pub use schema::{FIELDS, RECORD, Units};

use crate::estimate::Estimator;

/// Read access to result records: what features, curves and output read, whether the records
/// live in memory ([`ResultStore`]) or in a job directory.
pub trait Records: Sync {
    /// Number of vertices.
    fn vertex_count(&self) -> usize;
    /// Estimators, in slot order within a scale.
    fn estimators(&self) -> &[Estimator];
    /// Number of slots (scales × estimators).
    fn slot_count(&self) -> usize;
    /// The units records are stored in.
    fn units(&self) -> Units;
    /// The stored record of vertex `v` in slot `s` (relative to [`Records::units`]).
    fn stored(&self, v: usize, s: usize) -> &[f32];

    /// The record of vertex `v` in slot `s`, world units, as `f32` (see [`Units::world_f32`]).
    fn record(&self, v: usize, s: usize) -> [f32; RECORD] {
        self.units().world_f32(self.estimator_of(s), self.stored(v, s))
    }
    /// The record of vertex `v` in slot `s`, world units, exactly.
    fn record_f64(&self, v: usize, s: usize) -> [f64; RECORD] {
        self.units().world(self.estimator_of(s), self.stored(v, s))
    }
    /// The estimator of slot `s`.
    fn estimator_of(&self, s: usize) -> Estimator {
        let e = self.estimators();
        e[s % e.len()]
    }
}

/// Named per-vertex `f32` columns: the records of a store, or values derived from them
/// (features). Output writers take them.
pub trait VertexValues {
    /// Property names, in column order.
    fn names(&self) -> &[String];
    /// Fills `out` (length `names().len()`) with the values of vertex `v`.
    fn values(&self, v: usize, out: &mut [f32]);
    /// Fills `out` with the values of vertex `v` in `f64`, exactly where [`VertexValues::values`]
    /// would leave the `f32` range; the default widens those.
    fn values_f64(&self, v: usize, out: &mut [f64]) {
        let mut tmp = vec![0f32; out.len()];
        self.values(v, &mut tmp);
        for (o, t) in out.iter_mut().zip(tmp) {
            *o = t as f64;
        }
    }
    /// Whether the values need `double` properties ([`Units::needs_double`]).
    fn needs_double(&self) -> bool {
        false
    }
}

/// No columns: for writing a plain mesh.
pub struct NoValues;

impl VertexValues for NoValues {
    fn names(&self) -> &[String] {
        &[]
    }
    fn values(&self, _: usize, _: &mut [f32]) {}
}

/// Every record of a [`Records`] as output columns, scale major.
pub struct RecordColumns<'a> {
    records: &'a dyn Records,
    names: Vec<String>,
}

impl<'a> RecordColumns<'a> {
    /// The columns of `records`.
    pub fn new(records: &'a dyn Records) -> RecordColumns<'a> {
        let ne = records.estimators().len();
        RecordColumns { records, names: schema::property_names(records.slot_count() / ne.max(1), records.estimators()) }
    }
}

impl VertexValues for RecordColumns<'_> {
    fn names(&self) -> &[String] {
        &self.names
    }
    fn values(&self, v: usize, out: &mut [f32]) {
        for (s, o) in out.chunks_exact_mut(RECORD).enumerate() {
            o.copy_from_slice(&self.records.record(v, s));
        }
    }
    fn values_f64(&self, v: usize, out: &mut [f64]) {
        for (s, o) in out.chunks_exact_mut(RECORD).enumerate() {
            o.copy_from_slice(&self.records.record_f64(v, s));
        }
    }
    fn needs_double(&self) -> bool {
        self.records.units().needs_double()
    }
}

/// Results for `n_vertices` vertices in memory: one slot per scale and estimator (scale major:
/// slot = scale × estimators + estimator), every record NaN until put.
#[derive(Debug, Clone)]
pub struct ResultStore {
    n_slots: usize,
    estimators: Vec<Estimator>,
    units: Units,
    data: Vec<f32>,
}

impl ResultStore {
    /// A store of `n_scales` × `estimators` slots in `units`, every record NaN.
    pub fn new(n_vertices: usize, n_scales: usize, estimators: &[Estimator], units: Units) -> ResultStore {
        let n_slots = n_scales * estimators.len();
        ResultStore { n_slots, estimators: estimators.to_vec(), units, data: vec![f32::NAN; n_vertices * n_slots * RECORD] }
    }

    /// Number of vertices.
    pub fn len(&self) -> usize {
        self.data.len() / (self.n_slots * RECORD).max(1)
    }

    /// Whether the store has no vertices.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Stores the stored-units record `rec` of vertex `v` in slot `s`.
    pub fn put(&mut self, v: u32, s: usize, rec: &[f32]) {
        let o = (v as usize * self.n_slots + s) * RECORD;
        self.data[o..o + RECORD].copy_from_slice(rec);
    }

    /// Stores a world-unit record of vertex `v` in slot `s`.
    pub fn put_world(&mut self, v: u32, s: usize, world: &[f64; RECORD]) {
        let rec = self.units.store_world(self.estimator_of(s), world);
        self.put(v, s, &rec);
    }

    /// The record of vertex `v` in slot `s`, world units (see [`Records::record`]).
    pub fn get(&self, v: usize, s: usize) -> [f32; RECORD] {
        self.record(v, s)
    }

    /// Vertices whose record in slot `s` has no value.
    pub fn nan_count(&self, s: usize) -> usize {
        (0..self.len()).filter(|&v| self.stored(v, s)[0].is_nan()).count()
    }
}

impl Records for ResultStore {
    fn vertex_count(&self) -> usize {
        self.len()
    }
    fn estimators(&self) -> &[Estimator] {
        &self.estimators
    }
    fn slot_count(&self) -> usize {
        self.n_slots
    }
    fn units(&self) -> Units {
        self.units
    }
    fn stored(&self, v: usize, s: usize) -> &[f32] {
        let o = (v * self.n_slots + s) * RECORD;
        &self.data[o..o + RECORD]
    }
}
