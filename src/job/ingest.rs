//! Ingest: one streaming pass over the input PLY that writes the job directory's flat mesh
//! files, which every later stage memory-maps instead of holding the mesh in anonymous memory:
//!
//! - `positions.f64`: x y z per vertex, little-endian `f64` (what the grid is computed from);
//! - `triangles.u32`: the fan triangles, 3 × `u32` each (what occupancy and binning read);
//! - `polygons.u32`: the original polygons as `n i0 … i(n−1)` (what the output writes back).
//!
//! Writes go through buffered writers, so memory stays flat whatever the input size.

use crate::mesh::ply_read::{fan, stream_ply, MeshSink};
use crate::mesh::{MeshError, MeshView, ReadStats};
use glam::DVec3;
use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};

pub const POSITIONS: &str = "positions.f64";
pub const TRIANGLES: &str = "triangles.u32";
pub const POLYGONS: &str = "polygons.u32";

/// Counts recorded by the ingest, kept in the job manifest.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MeshInfo {
    pub vertices: usize,
    pub triangles: usize,
    /// Polygons with at least 3 corners (those written back to the output).
    pub polygons: usize,
    pub skipped_faces: usize,
    /// Vertices that no polygon of 3 or more corners uses.
    #[serde(default)]
    pub unreferenced: usize,
    pub double_precision: bool,
}

/// Records between two progress reports of the ingest.
const REPORT_EVERY: u64 = 1 << 20;

struct Writers<'a> {
    report: &'a dyn Fn(u64, u64),
    records: u64,
    total: u64,
    pos: BufWriter<File>,
    tri: BufWriter<File>,
    poly: BufWriter<File>,
    info: MeshInfo,
    /// One bit per vertex: used by a polygon (1 bit, so 6 MB at 50M vertices).
    used: Vec<u64>,
    err: Option<io::Error>,
}

impl Writers<'_> {
    fn tick(&mut self) {
        self.records += 1;
        if self.records.is_multiple_of(REPORT_EVERY) {
            (self.report)(self.records, self.total);
        }
    }
    fn keep(&mut self, r: io::Result<()>) {
        if let Err(e) = r {
            self.err.get_or_insert(e);
        }
    }
}

impl MeshSink for Writers<'_> {
    fn begin(&mut self, nv: usize, nf: usize, double: bool) {
        self.info.double_precision = double;
        self.total = (nv + nf) as u64;
        self.used = vec![0; nv.div_ceil(64)];
    }
    fn vertex(&mut self, p: DVec3) {
        self.tick();
        self.info.vertices += 1;
        let r = self.pos.write_all(bytemuck::bytes_of(&p.to_array()));
        self.keep(r);
    }
    fn polygon(&mut self, idx: &[u32]) {
        self.tick();
        if idx.len() < 3 {
            return;
        }
        self.info.polygons += 1;
        for &i in idx {
            self.used[i as usize / 64] |= 1 << (i % 64);
        }
        let r = self.poly.write_all(bytemuck::bytes_of(&(idx.len() as u32))).and_then(|_| self.poly.write_all(bytemuck::cast_slice(idx)));
        self.keep(r);
        let (tri, mut n) = (&mut self.tri, 0);
        let mut r = Ok(());
        fan(idx, |t| {
            n += 1;
            if r.is_ok() {
                r = tri.write_all(bytemuck::cast_slice(&t));
            }
        });
        self.info.triangles += n;
        self.keep(r);
    }
}

/// Why the ingest failed: the input (with its own located error) or the job directory.
#[derive(Debug, thiserror::Error)]
pub enum IngestError {
    #[error(transparent)]
    Mesh(#[from] MeshError),
    #[error("writing {path}: {source}")]
    Write { path: PathBuf, source: io::Error },
}

/// Streams `input` into the three flat files under `dir` (written under temporary names and
/// renamed when complete); `report(records done, records total)` is called every 2²⁰ records.
pub fn ingest(input: &Path, dir: &Path, report: &dyn Fn(u64, u64)) -> Result<(MeshInfo, ReadStats), IngestError> {
    let werr = |path: &Path| {
        let path = path.to_owned();
        move |source| IngestError::Write { path, source }
    };
    let tmp = |n: &str| dir.join(format!("{n}.tmp"));
    let open = |n: &str| File::create(tmp(n)).map(|f| BufWriter::with_capacity(1 << 20, f)).map_err(werr(&tmp(n)));
    let mut w = Writers { report, records: 0, total: 0, pos: open(POSITIONS)?, tri: open(TRIANGLES)?, poly: open(POLYGONS)?, info: MeshInfo::default(), used: Vec::new(), err: None };
    let stats = stream_ply(input, &mut w)?;
    w.info.skipped_faces = stats.skipped_faces;
    w.info.unreferenced = w.info.vertices - w.used.iter().map(|b| b.count_ones() as usize).sum::<usize>();
    if let Some(e) = w.err.take() {
        return Err(IngestError::Write { path: dir.to_owned(), source: e });
    }
    for (n, bw) in [(POSITIONS, w.pos), (TRIANGLES, w.tri), (POLYGONS, w.poly)] {
        bw.into_inner().map_err(|e| e.into_error()).and_then(|f| f.sync_all()).map_err(werr(&tmp(n)))?;
        std::fs::rename(tmp(n), dir.join(n)).map_err(werr(&dir.join(n)))?;
    }
    report(w.records, w.records);
    Ok((w.info, stats))
}

/// The ingested mesh, memory-mapped read-only.
pub struct MappedMesh {
    positions: Option<memmap2::Mmap>,
    triangles: Option<memmap2::Mmap>,
    polygons: Option<memmap2::Mmap>,
}

fn map(path: &Path) -> io::Result<Option<memmap2::Mmap>> {
    let f = File::open(path)?;
    if f.metadata()?.len() == 0 {
        return Ok(None);
    }
    // SAFETY: job files are written once by the ingest and only read afterwards; the job lock
    // keeps other iicurv processes from rewriting them while mapped.
    Ok(Some(unsafe { memmap2::Mmap::map(&f)? }))
}

impl MappedMesh {
    pub fn open(dir: &Path) -> io::Result<MappedMesh> {
        Ok(MappedMesh { positions: map(&dir.join(POSITIONS))?, triangles: map(&dir.join(TRIANGLES))?, polygons: map(&dir.join(POLYGONS))? })
    }

    pub fn view(&self) -> MeshView<'_> {
        fn bytes(m: &Option<memmap2::Mmap>) -> &[u8] {
            m.as_deref().unwrap_or(&[])
        }
        MeshView { positions: bytemuck::cast_slice(bytes(&self.positions)), triangles: bytemuck::cast_slice(bytes(&self.triangles)) }
    }

    /// The original polygons, in file order.
    pub fn polygons(&self) -> impl Iterator<Item = &[u32]> {
        let mut rest: &[u32] = bytemuck::cast_slice(self.polygons.as_deref().unwrap_or(&[]));
        std::iter::from_fn(move || {
            let (&n, tail) = rest.split_first()?;
            let (p, tail) = tail.split_at(n as usize);
            rest = tail;
            Some(p)
        })
    }
}
