//! Ingest: one streaming pass over the input PLY that writes the job directory's flat mesh
//! files, which every later stage memory-maps instead of holding the mesh in anonymous memory:
//!
//! - `positions.f64`: x y z per vertex, little-endian `f64` (what the grid is computed from);
//! - `triangles.u32`: the fan triangles, 3 × `u32` each (what occupancy and binning read);
//! - `polygons.u32`: the original polygons as `n i0 … i(n−1)` (what the output writes back).
//!
//! Writes go through buffered writers, so memory stays flat whatever the input size; each
//! file's checksum is computed from the bytes as they are written.

use super::manifest::FileSum;
use crate::mesh::ply_read::fan;
use crate::mesh::{MeshError, MeshSink, MeshView, ReadStats, stream_mesh};
use glam::DVec3;
use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};

/// The ingested positions.
pub const POSITIONS: &str = "positions.f64";
/// The ingested fan triangles.
pub const TRIANGLES: &str = "triangles.u32";
/// The ingested polygons.
pub const POLYGONS: &str = "polygons.u32";
/// Each vertex's connected piece, `u32` each: written with the faces' orientation, once the
/// topology is known (read where closed pieces overlap).
pub const PIECES: &str = "pieces.u32";
/// The three, in the order of [`ingest`]'s checksums.
pub const FILES: [&str; 3] = [POSITIONS, TRIANGLES, POLYGONS];

/// Counts recorded by the ingest, kept in the job manifest.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MeshInfo {
    /// Vertices.
    pub vertices: usize,
    /// Fan triangles.
    pub triangles: usize,
    /// Polygons with at least 3 corners (those written back to the output).
    pub polygons: usize,
    /// Faces of fewer than three corners, skipped.
    pub skipped_faces: usize,
    /// Vertices that no polygon of 3 or more corners uses.
    #[serde(default)]
    pub unreferenced: usize,
    /// Whether the input stored coordinates as `double`.
    pub double_precision: bool,
    /// The scanner's viewpoint (world units), from the input's `camera` element.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub viewpoint: Option<[f64; 3]>,
    /// How the input was read where that is worth telling: decompressed, STL corners welded.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub read_note: Option<String>,
}

/// A buffered file writer that hashes what it writes.
struct Hashed {
    w: BufWriter<File>,
    h: xxhash_rust::xxh3::Xxh3,
    n: u64,
}

impl Hashed {
    fn write_all(&mut self, b: &[u8]) -> io::Result<()> {
        self.h.update(b);
        self.n += b.len() as u64;
        self.w.write_all(b)
    }
}

/// Records between two progress reports of the ingest.
const REPORT_EVERY: u64 = 1 << 20;

struct Writers<'a> {
    report: &'a dyn Fn(u64, u64),
    records: u64,
    total: u64,
    pos: Hashed,
    tri: Hashed,
    poly: Hashed,
    info: MeshInfo,
    /// One bit per vertex: used by a polygon (1 bit, so 6 MB at 50M vertices).
    used: Vec<u64>,
    /// The first write error, and the file it happened in.
    err: Option<(&'static str, io::Error)>,
}

impl Writers<'_> {
    fn tick(&mut self) {
        self.records += 1;
        if self.records.is_multiple_of(REPORT_EVERY) {
            (self.report)(self.records, self.total);
        }
    }
    fn keep(&mut self, file: &'static str, r: io::Result<()>) {
        if let Err(e) = r {
            self.err.get_or_insert((file, e));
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
        self.keep(POSITIONS, r);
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
        self.keep(POLYGONS, r);
        let (tri, mut n) = (&mut self.tri, 0);
        let mut r = Ok(());
        fan(idx, |t| {
            n += 1;
            if r.is_ok() {
                r = tri.write_all(bytemuck::cast_slice(&t));
            }
        });
        // (The faces' patches keep a face's index in 31 bits: `mesh::topology`.)
        if self.info.triangles + n >= 1 << 31 {
            r = r.and(Err(io::Error::other("the mesh has more than 2³¹ − 1 triangles, which iicurv does not support")));
        }
        self.info.triangles += n;
        self.keep(TRIANGLES, r);
    }
    fn viewpoint(&mut self, p: DVec3) {
        self.info.viewpoint = Some(p.to_array());
    }
}

/// Why the ingest failed: the input (with its own located error) or the job directory.
#[derive(Debug, thiserror::Error)]
pub enum IngestError {
    /// The input could not be read.
    #[error(transparent)]
    Mesh(#[from] MeshError),
    /// A job file could not be written (a full disk, permissions).
    #[error("writing {path}: {cause}")]
    Write {
        /// The job file.
        path: PathBuf,
        /// The cause.
        cause: io::Error,
    },
}

/// The temporary name of a job file during its stage.
pub fn tmp_name(name: &str) -> String {
    format!("{name}.tmp")
}

/// Streams `input` into the three flat files under `dir` (written under [`tmp_name`]s and
/// renamed when complete), returning the counts, the files' checksums and the read's
/// statistics; `report(records done, records total)` is called every 2²⁰ records.
pub fn ingest(input: &Path, dir: &Path, report: &dyn Fn(u64, u64)) -> Result<(MeshInfo, Vec<FileSum>, ReadStats), IngestError> {
    let werr = |path: &Path| {
        let path = path.to_owned();
        move |cause| IngestError::Write { path, cause }
    };
    let tmp = |n: &str| dir.join(tmp_name(n));
    let open = |n: &str| {
        File::create(tmp(n))
            .map(|f| Hashed { w: BufWriter::with_capacity(1 << 20, f), h: xxhash_rust::xxh3::Xxh3::new(), n: 0 })
            .map_err(werr(&tmp(n)))
    };
    let mut w = Writers {
        report,
        records: 0,
        total: 0,
        pos: open(POSITIONS)?,
        tri: open(TRIANGLES)?,
        poly: open(POLYGONS)?,
        info: MeshInfo::default(),
        used: Vec::new(),
        err: None,
    };
    let stats = stream_mesh(input, &mut w)?;
    w.info.skipped_faces = stats.skipped_faces;
    w.info.read_note = stats.note();
    w.info.unreferenced = w.info.vertices - w.used.iter().map(|b| b.count_ones() as usize).sum::<usize>();
    if let Some((file, e)) = w.err.take() {
        return Err(IngestError::Write { path: tmp(file), cause: e });
    }
    let mut sums = Vec::new();
    for (n, hw) in [(POSITIONS, w.pos), (TRIANGLES, w.tri), (POLYGONS, w.poly)] {
        sums.push(FileSum { name: n.to_owned(), bytes: hw.n, xxh3: format!("{:016x}", hw.h.digest()) });
        hw.w.into_inner().map_err(|e| e.into_error()).and_then(|f| f.sync_all()).map_err(werr(&tmp(n)))?;
        std::fs::rename(tmp(n), dir.join(n)).map_err(werr(&dir.join(n)))?;
    }
    report(w.records, w.records);
    Ok((w.info, sums, stats))
}

/// Writes `dir`'s triangles again with those `turn` names turned (their winding reversed), and
/// returns the new file's checksum. The mapped `triangles`, the file's current contents, stay
/// valid.
pub fn turn_triangles(dir: &Path, triangles: &[[u32; 3]], turn: impl Fn(usize) -> bool) -> Result<FileSum, IngestError> {
    write_hashed(dir, TRIANGLES, |w| {
        for (f, &t) in triangles.iter().enumerate() {
            w.write_all(bytemuck::cast_slice(&if turn(f) { [t[0], t[2], t[1]] } else { t }))?;
        }
        Ok(())
    })
}

/// Writes each vertex's connected piece ([`crate::mesh::topology::Patches::pieces`]) to `dir`'s
/// [`PIECES`], and returns its checksum.
pub fn write_pieces(dir: &Path, pieces: &[u32]) -> Result<FileSum, IngestError> {
    write_hashed(dir, PIECES, |w| w.write_all(bytemuck::cast_slice(pieces)))
}

/// Writes `dir/name` with `fill`, under its [`tmp_name`] renamed when complete (removed on
/// failure), and returns its checksum.
fn write_hashed(dir: &Path, name: &str, fill: impl FnOnce(&mut Hashed) -> io::Result<()>) -> Result<FileSum, IngestError> {
    let (tmp, path) = (dir.join(tmp_name(name)), dir.join(name));
    let write = || -> io::Result<FileSum> {
        let mut w = Hashed { w: BufWriter::with_capacity(1 << 20, File::create(&tmp)?), h: xxhash_rust::xxh3::Xxh3::new(), n: 0 };
        fill(&mut w)?;
        let sum = FileSum { name: name.to_owned(), bytes: w.n, xxh3: format!("{:016x}", w.h.digest()) };
        w.w.into_inner().map_err(|e| e.into_error())?.sync_all()?;
        Ok(sum)
    };
    let sum = write().inspect_err(|_| drop(std::fs::remove_file(&tmp))).map_err(|cause| IngestError::Write { path: tmp.clone(), cause })?;
    std::fs::rename(&tmp, &path).map_err(|cause| IngestError::Write { path, cause })?;
    Ok(sum)
}

/// The ingested mesh, memory-mapped read-only. [`MappedMesh::open`] checks that the files have
/// whole records and that every index is in range, so that what the pipeline reads is a valid
/// mesh even if a file was damaged after its checksum was verified.
pub struct MappedMesh {
    positions: Option<memmap2::Mmap>,
    triangles: Option<memmap2::Mmap>,
    polygons: Option<memmap2::Mmap>,
    pieces: Option<memmap2::Mmap>,
}

fn map(path: &Path) -> io::Result<Option<memmap2::Mmap>> {
    let f = File::open(path)?;
    if f.metadata()?.len() == 0 {
        return Ok(None);
    }
    // SAFETY: job files are written once by the ingest (the triangles and pieces once more by
    // the orientation, under a temporary name renamed over them) and only read afterwards; the job lock
    // keeps other iicurv processes from rewriting them while mapped.
    Ok(Some(unsafe { memmap2::Mmap::map(&f)? }))
}

fn bytes(m: &Option<memmap2::Mmap>) -> &[u8] {
    m.as_deref().unwrap_or(&[])
}

/// `b` as values of `T`: empty for no bytes (an empty slice need not be aligned), `None` when the
/// length is not a whole number of values.
fn cast<T: bytemuck::Pod>(b: &[u8]) -> Option<&[T]> {
    if b.is_empty() { Some(&[]) } else { bytemuck::try_cast_slice(b).ok() }
}

impl MappedMesh {
    /// Maps the three files of `dir` and checks their structure.
    pub fn open(dir: &Path) -> io::Result<MappedMesh> {
        let m = MappedMesh {
            positions: map(&dir.join(POSITIONS))?,
            triangles: map(&dir.join(TRIANGLES))?,
            polygons: map(&dir.join(POLYGONS))?,
            pieces: match map(&dir.join(PIECES)) {
                Err(e) if e.kind() == io::ErrorKind::NotFound => None,
                m => m?,
            },
        };
        let bad = |what: &str| io::Error::other(format!("{}: {what}; the job directory is damaged (rerun with --restart)", dir.display()));
        let (Some(p), Some(t), Some(q)) =
            (cast::<[f64; 3]>(bytes(&m.positions)), cast::<[u32; 3]>(bytes(&m.triangles)), cast::<u32>(bytes(&m.polygons)))
        else {
            return Err(bad("a mesh file is not a whole number of records"));
        };
        let nv = p.len();
        if cast::<u32>(bytes(&m.pieces)).is_none_or(|c| !c.is_empty() && c.len() != nv) {
            return Err(bad("the pieces file does not have one record per vertex"));
        }
        if t.iter().flatten().any(|&v| v as usize >= nv) {
            return Err(bad("a triangle refers past the vertices"));
        }
        let mut rest = q;
        while let Some((&n, tail)) = rest.split_first() {
            if n as usize > tail.len() || tail[..n as usize].iter().any(|&v| v as usize >= nv) {
                return Err(bad("a polygon is cut short or refers past the vertices"));
            }
            rest = &tail[n as usize..];
        }
        Ok(m)
    }

    /// The positions, triangles and pieces.
    pub fn view(&self) -> MeshView<'_> {
        MeshView {
            positions: cast::<DVec3>(bytes(&self.positions)).unwrap_or(&[]),
            triangles: cast(bytes(&self.triangles)).unwrap_or(&[]),
            pieces: cast(bytes(&self.pieces)).unwrap_or(&[]),
        }
    }

    /// The original polygons, in file order.
    pub fn polygons(&self) -> impl Iterator<Item = &[u32]> {
        let mut rest: &[u32] = cast(bytes(&self.polygons)).unwrap_or(&[]);
        std::iter::from_fn(move || {
            let (&n, tail) = rest.split_first()?;
            let (p, tail) = tail.split_at(n as usize);
            rest = tail;
            Some(p)
        })
    }
}
