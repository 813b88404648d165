//! The out-of-core job: a directory that makes a run resumable, shardable and safe to kill, and
//! that never touches what it did not make.
//!
//! Layout of a job directory:
//! - `iicurv-job.toml`: the manifest (`manifest`), written first: it marks the directory as a
//!   job's and lists every file the job creates, before it creates it;
//! - `job.lock` (held shared by every process using the job, exclusively by `--restart`),
//!   `setup.lock`, `merge.lock`, `shard-<K>of<N>.lock`: advisory locks (flock);
//! - `positions.f64`, `triangles.u32`, `polygons.u32`: the ingested mesh (`ingest`), its
//!   triangles turned where they are wound against the rest (`occupancy::orientation`), and
//!   `pieces.u32`, each vertex's connected piece;
//! - `bins-s<scale>/`: each scale's binning as mapped files;
//! - `store-<K>of<N>.f32` and `journal-<K>of<N>.log`: each shard's records and journal
//!   (`store`, `journal`); `store-repair.f32` and `journal-repair.log` for tiles recomputed
//!   when writing the output.
//!
//! Safety: a job is created only in a new or empty directory; `--restart` removes exactly the
//! files the manifest lists, and only when no other process holds the job. Every stage writes
//! under temporary names and renames when complete; every file has a checksum in the manifest or
//! the journal, checked before use: a damaged ingest or binning is redone from the input, a
//! damaged or missing tile block is recomputed, so damaged files never reach the output. A
//! `kill -9` at any moment leaves finished stages and journalled tiles, and a redone tile writes
//! the same bytes, so a resumed run's output is byte-identical to an uninterrupted one's.

use super::budget;
use super::ingest::{self, MappedMesh};
use super::journal::{self, Entry};
use super::manifest::{FORMAT, FileSum, InputId, MANIFEST, Manifest, ManifestError, MeshRecord, ScaleInfo};
use super::params::{ParamError, Params};
use super::store::{JobRecords, ShardStore, block_hash};
use super::{JobConfig, ScalePlan, TileResult, run_tiles};
use crate::brick::{BIN_PARTS, Binning, Buf, TilePlan};
use crate::mesh::topology::Topology;
use crate::occupancy::Solid;
use crate::occupancy::orientation;
use crate::output::view::{Pick, View};
use crate::output::{Format, OutputError, OutputFile, csv, ply};
use crate::progress::{Progress, Stage};
use crate::store::schema::{COVERED, ResultHeader, ScaleHeader};
use crate::store::{RECORD, RecordColumns, Records, Units, VertexValues};
use glam::DVec3;
use std::fs::{File, OpenOptions};
use std::io;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};

/// Why a job could not run. Each variant names the file or the parameter concerned.
#[derive(Debug, thiserror::Error)]
pub enum JobError {
    /// A job file could not be read or written.
    #[error("{path}: {cause}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        cause: io::Error,
    },
    /// The input is not usable.
    #[error(transparent)]
    Input(#[from] crate::mesh::MeshError),
    /// The input could not be read, or a job file not written, during the ingest.
    #[error(transparent)]
    Ingest(#[from] ingest::IngestError),
    /// The manifest is damaged or cannot be written.
    #[error(transparent)]
    Manifest(#[from] ManifestError),
    /// The parameters were refused.
    #[error(transparent)]
    Param(#[from] ParamError),
    /// The output could not be written.
    #[error(transparent)]
    Output(#[from] OutputError),
    /// A field asked for the viewers' properties is not in the output.
    #[error(transparent)]
    Field(#[from] crate::output::view::NoField),
    /// An input property to keep cannot be.
    #[error(transparent)]
    Keep(#[from] crate::output::keep::KeepError),
    /// The directory has other files and no manifest: it is not a job's, and iicurv never
    /// writes into such a directory.
    #[error("{dir} is not empty and is not an iicurv job directory (it has no {MANIFEST}); give --job a new or empty directory")]
    NotAJob {
        /// The directory.
        dir: PathBuf,
    },
    /// There is no job in the directory.
    #[error("{dir} is not an iicurv job directory (it has no {MANIFEST})")]
    NoJob {
        /// The directory.
        dir: PathBuf,
    },
    /// The job was made for another input or other parameters.
    #[error("job directory {dir} was made for a different job: {what}; rerun with --restart to discard it, or use another --job directory")]
    Mismatch {
        /// The directory.
        dir: PathBuf,
        /// What differs.
        what: String,
    },
    /// Another process holds a lock that this operation needs.
    #[error("job directory {dir}: {what} is already being run by another process (lock {lock})")]
    Locked {
        /// The directory.
        dir: PathBuf,
        /// What is being run.
        what: String,
        /// The lock file.
        lock: PathBuf,
    },
    /// The job is not far enough along for what was asked.
    #[error("job directory {dir}: {what}")]
    Incomplete {
        /// The directory.
        dir: PathBuf,
        /// What is missing.
        what: String,
    },
    /// The mesh has no faces, so it bounds no solid.
    #[error("{path}: the mesh has no faces (a point cloud?); iicurv needs a triangle or polygon mesh")]
    NoFaces {
        /// The input.
        path: PathBuf,
    },
    /// The referenced vertices span no volume (all on one point).
    #[error("{path}: the mesh spans no volume (bounding-box diagonal {diagonal})")]
    NoVolume {
        /// The input.
        path: PathBuf,
        /// The diagonal.
        diagonal: f64,
    },
    /// The FFT integrator convolves one even-odd occupancy grid, which only a closed surface
    /// bounds: on any other its values would be wrong, so it is refused.
    #[error(
        "{path}: the surface is not closed ({boundary_edges} boundary edges in {boundary_loops} loops), and --integrator fft reads the solid by even-odd parity, which needs a closed one; use --integrator columns (the default), which reads an open surface one-sided"
    )]
    FftOpen {
        /// The input.
        path: PathBuf,
        /// Its boundary edges.
        boundary_edges: usize,
        /// Their loops.
        boundary_loops: usize,
    },
    /// The memory budget is too small for what was asked.
    #[error("{what}")]
    Memory {
        /// What does not fit.
        what: String,
    },
    /// A job file is damaged and cannot be remade.
    #[error("job directory {dir}: {what}")]
    Damaged {
        /// The directory.
        dir: PathBuf,
        /// What is damaged.
        what: String,
    },
}

fn io_at(path: &Path) -> impl FnOnce(io::Error) -> JobError + '_ {
    move |cause| JobError::Io { path: path.to_owned(), cause }
}

/// `K/N`: a process runs the tiles whose index is K − 1 modulo N (1 ≤ K ≤ N).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    /// This shard, 1-based.
    pub k: usize,
    /// The number of shards.
    pub n: usize,
}

impl Shard {
    /// The whole job in one process.
    pub const ALL: Shard = Shard { k: 1, n: 1 };

    /// Whether tile `tile` belongs to this shard.
    pub fn owns(&self, tile: usize) -> bool {
        tile % self.n == self.k - 1
    }

    fn tag(&self) -> String {
        format!("{}of{}", self.k, self.n)
    }
}

impl std::str::FromStr for Shard {
    type Err = String;
    /// Parses `K/N` with 1 ≤ K ≤ N.
    fn from_str(s: &str) -> Result<Shard, String> {
        let bad = || format!("'{s}' is not a shard: use K/N with 1 <= K <= N, e.g. 2/8");
        let (k, n) = s.split_once('/').ok_or_else(bad)?;
        let (k, n): (usize, usize) = (k.trim().parse().map_err(|_| bad())?, n.trim().parse().map_err(|_| bad())?);
        if k == 0 || k > n {
            return Err(bad());
        }
        Ok(Shard { k, n })
    }
}

/// How a job is created and run.
#[derive(Clone, Debug)]
pub struct JobOptions {
    /// Tile width in grid columns for a new job (none: the widest that fits `memory`). Results
    /// do not depend on it; a resumed job keeps its own.
    pub tile_columns: Option<i64>,
    /// Memory budget in bytes: sets the tile size and bounds every allocation that grows with
    /// the parameters.
    pub memory: u64,
    /// Discard a job made for another input or other parameters (or a damaged one).
    pub restart: bool,
}

impl Default for JobOptions {
    fn default() -> JobOptions {
        JobOptions { tile_columns: None, memory: budget::default_budget(), restart: false }
    }
}

/// What a run did.
#[derive(Debug, Default, Clone)]
pub struct RunOutcome {
    /// Tiles this process evaluated.
    pub tiles_run: usize,
    /// Tiles of the job (all scales).
    pub tiles_total: usize,
    /// Tiles journalled by any process.
    pub tiles_done: usize,
    /// Whether every tile is journalled (the output can be written).
    pub complete: bool,
    /// Vertices of the mesh.
    pub vertices: usize,
    /// Journal lines ignored as damaged.
    pub bad_journal_lines: usize,
}

/// What to write.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum OutputKind {
    /// The curvature records.
    Records,
    /// The ridge/ravine classification with threshold τ (`features`).
    Features {
        /// The threshold τ.
        tau: f64,
    },
}

/// How to write it.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct OutputOptions {
    /// File format.
    pub format: Format,
    /// ASCII PLY instead of binary little-endian.
    pub ascii: bool,
    /// The fields of the PLY's `quality` and `red green blue` ([`crate::output::view`]).
    pub quality: Pick,
    /// See `quality`.
    pub color: Pick,
    /// Input vertex properties written after the fields ([`crate::output::keep::resolve`]).
    pub keep: Vec<crate::mesh::ply_props::VertexProperty>,
    /// Field names begin with [`crate::store::schema::SCALAR_PREFIX`] (for CloudCompare).
    pub scalar_prefix: bool,
}

/// What the output pass found.
#[derive(Debug, Clone, Default)]
pub struct OutputSummary {
    /// Vertices written.
    pub vertices: usize,
    /// Vertices without a value, per scale.
    pub nan: Vec<usize>,
    /// Vertices that no polygon uses.
    pub unreferenced: usize,
    /// Columns crossing an open surface, per scale (tile cores).
    pub unbalanced: Vec<usize>,
    /// Vertices whose ball's disc the sheet through them did not cover (`cover` below
    /// [`crate::store::schema::COVERED`]), per scale.
    pub flagged: Vec<usize>,
    /// The surface's topology.
    pub topology: Topology,
    /// The faces turned to agree with the rest.
    pub turned: crate::occupancy::orientation::Turned,
    /// The scanner's viewpoint, and whether `--viewpoint` gave it (else the input's `camera`
    /// element).
    pub viewpoint: Option<([f64; 3], bool)>,
    /// How the input was read where that is worth telling ([`crate::mesh::ReadStats::note`]).
    pub read_note: Option<String>,
    /// Columns through overlapping or nested pieces, per scale.
    pub overlapping: Vec<usize>,
    /// Faces with the same three vertices as an earlier face (ignored).
    pub duplicate_faces: usize,
    /// Tiles recomputed because their block was damaged or missing.
    pub tiles_recomputed: usize,
    /// Journal lines ignored as damaged.
    pub bad_journal_lines: usize,
    /// Whether the values were written as `double` (an extreme mesh scale).
    pub double: bool,
    /// Job files found damaged and remade.
    pub remade: Vec<String>,
    /// With `--radius auto` or a range: the 10th, 50th and 90th percentiles of the radius chosen
    /// for the first estimator (world units).
    pub auto_radius: Option<[f64; 3]>,
    /// Per scale, the [`PERCENTILES`] of the first estimator's k1, k2 and H over the vertices
    /// with a value (up to 2²⁰ of them at a fixed stride; world units); empty for features.
    pub percentiles: Vec<[[f64; PERCENTILES.len()]; 3]>,
}

/// The percentiles of the summary's [`OutputSummary::percentiles`].
pub const PERCENTILES: [f64; 7] = [1.0, 5.0, 25.0, 50.0, 75.0, 95.0, 99.0];

/// The [`PERCENTILES`] of `x` (NaN when empty).
fn percentiles(mut x: Vec<f64>) -> [f64; PERCENTILES.len()] {
    x.sort_unstable_by(f64::total_cmp);
    PERCENTILES.map(|p| if x.is_empty() { f64::NAN } else { x[((x.len() - 1) as f64 * p / 100.0).round() as usize] })
}

impl OutputSummary {
    /// The warnings a user should see, one sentence each.
    pub fn warnings(&self) -> Vec<String> {
        let mut w: Vec<String> = self.read_note.iter().cloned().collect();
        let t = &self.topology;
        if !t.closed() {
            let side = match self.viewpoint {
                Some(([x, y, z], given)) => {
                    let from = if given { "--viewpoint" } else { "the camera element" };
                    format!("from the scanner's viewpoint ({x}, {y}, {z}) of {from}, each face turned to face it")
                }
                None => "from the faces' orientation".into(),
            };
            w.push(format!(
                "the surface is not closed: {} boundary edges in {} loops (holes, open rims), {} non-manifold edges, {} pieces; the solid is read one-sided, {side}",
                t.boundary_edges, t.boundary_loops, t.nonmanifold_edges, t.pieces
            ));
        }
        if self.turned != Default::default() {
            w.push(format!("faces wound against the rest of the surface: {}; the solid is read from the faces as turned (the output keeps the input's)", self.turned));
        }
        for (s, &n) in self.nan.iter().enumerate() {
            if n > 0 {
                w.push(format!(
                    "scale {s}: {n} vertices have no value (NaN): {} unreferenced, {} with a degenerate ball or (normal-field) too few samples around them",
                    self.unreferenced,
                    n.saturating_sub(self.unreferenced)
                ));
            }
            if let Some(&f) = self.flagged.get(s).filter(|&&f| f > 0) {
                w.push(format!(
                    "scale {s}: {f} vertices ({:.1}%) are flagged (field cover < {}): their ball reaches past a rim of the surface, where the tangent plane stood in, or they lie inside another piece of it; mask them out for exact values",
                    100.0 * f as f64 / self.vertices.max(1) as f64,
                    crate::store::schema::COVERED
                ));
            }
            // An open surface is read one-sided, which leaves overlaps alone.
            if let Some(&ov) = self.overlapping.get(s).filter(|&&ov| ov > 0 && t.closed()) {
                w.push(format!("scale {s}: {ov} grid columns pass through overlapping or nested pieces of the surface, read as their union (winding number at least 1); vertices inside another piece are read on their own piece"));
            }
        }
        if self.duplicate_faces > 0 {
            w.push(format!("{} duplicated faces (the same three vertices as an earlier face) were ignored", self.duplicate_faces));
        }
        for r in &self.remade {
            w.push(format!("job directory: {r}"));
        }
        if self.tiles_recomputed > 0 {
            w.push(format!("{} tiles were recomputed: their records in the job directory were damaged or missing", self.tiles_recomputed));
        }
        if self.bad_journal_lines > 0 {
            w.push(format!("{} journal lines were damaged and ignored", self.bad_journal_lines));
        }
        if self.double {
            w.push("the mesh's scale is extreme (bounding-box diagonal beyond 10^±6): the values are written as double".into());
        }
        w
    }
}

/// An open job directory (see the module doc).
pub struct Job {
    dir: PathBuf,
    /// The input and parameters this process was asked for (`None` when opened to merge).
    expect: Option<(PathBuf, InputId, Params, Option<i64>)>,
    memory: u64,
    /// Held shared while the job is open.
    _use_lock: File,
    /// Whether this process has checked the ingest and binning files.
    verified: AtomicBool,
    /// Job files this process found damaged and remade.
    remade: std::sync::Mutex<Vec<String>>,
}

const JOB_LOCK: &str = "job.lock";
const SETUP_LOCK: &str = "setup.lock";
const MERGE_LOCK: &str = "merge.lock";
const REPAIR: &str = "repair";

/// Finished tiles are journalled in batches at most this far apart: one sync of the store per
/// batch instead of per tile.
const COMMIT_EVERY: std::time::Duration = std::time::Duration::from_secs(2);

/// The names iicurv itself gives job files: what `--restart` removes when the manifest that
/// lists them is damaged (the directory is known to be a job's by the manifest's name).
fn is_own_name(name: &str) -> bool {
    let shard_tag = |rest: &str| rest.split_once("of").is_some_and(|(k, n)| k.parse::<usize>().is_ok() && n.parse::<usize>().is_ok());
    let tagged = |prefix: &str, suffix: &str| {
        name.strip_prefix(prefix).and_then(|r| r.strip_suffix(suffix)).is_some_and(|r| shard_tag(r) || r == REPAIR)
    };
    let plain = [JOB_LOCK, SETUP_LOCK, MERGE_LOCK, ingest::POSITIONS, ingest::TRIANGLES, ingest::POLYGONS, ingest::PIECES];
    let base = name.strip_suffix(".tmp").unwrap_or(name);
    plain.contains(&base)
        || base.strip_prefix("bins-s").is_some_and(|r| r.parse::<usize>().is_ok())
        || tagged("store-", ".f32")
        || tagged("journal-", ".log")
        || name.strip_prefix("shard-").and_then(|r| r.strip_suffix(".lock")).is_some_and(shard_tag)
        || name.starts_with(&format!("{MANIFEST}.tmp"))
}

/// Why a job made with manifest `old` cannot continue with input `id` and `params`, or `None`.
fn mismatch(old: &Manifest, id: &InputId, params: &Params) -> Option<String> {
    if old.tool_version != env!("CARGO_PKG_VERSION") {
        return Some(format!("made by iicurv {}, this is {}", old.tool_version, env!("CARGO_PKG_VERSION")));
    }
    if old.input != *id {
        let what = if old.input.path != id.path {
            "path"
        } else if old.input.size != id.size {
            "size"
        } else {
            "content"
        };
        return Some(format!(
            "input was {} ({} bytes, hash {}), now {} ({} bytes, hash {}): its {what} changed",
            old.input.path.display(),
            old.input.size,
            &old.input.xxh3_128[..16],
            id.path.display(),
            id.size,
            &id.xxh3_128[..16]
        ));
    }
    let (o, n) = (&old.params, params);
    let mut d = Vec::new();
    if o.radii != n.radii {
        let show = |r: &[super::params::Radius]| r.iter().map(|x| x.to_string()).collect::<Vec<_>>().join(",");
        d.push(format!("radii {} (now {})", show(&o.radii), show(&n.radii)));
    }
    if o.voxels_per_radius != n.voxels_per_radius {
        d.push(format!("voxels per radius {} (now {})", o.voxels_per_radius, n.voxels_per_radius));
    }
    if o.estimators != n.estimators {
        let show = |e: &[crate::estimate::Estimator]| e.iter().map(|x| x.cli_name()).collect::<Vec<_>>().join(",");
        d.push(format!("estimators {} (now {})", show(&o.estimators), show(&n.estimators)));
    }
    if o.integrator != n.integrator {
        d.push(format!("integrator {} (now {})", o.integrator, n.integrator));
    }
    if o.auto != n.auto {
        d.push(format!("automatic scale {} (now {})", o.auto, n.auto));
    }
    if o.viewpoint != n.viewpoint {
        let show = |v: Option<[f64; 3]>| v.map_or("none".into(), |[x, y, z]| format!("({x}, {y}, {z})"));
        d.push(format!("viewpoint {} (now {})", show(o.viewpoint), show(n.viewpoint)));
    }
    (!d.is_empty()).then(|| format!("it was made with {}", d.join(", ")))
}

/// Opens (creating) a lock file.
fn lock_file(path: &Path) -> Result<File, JobError> {
    OpenOptions::new().create(true).truncate(false).write(true).open(path).map_err(io_at(path))
}

/// Creates a zero-filled file of `bytes` bytes with every block allocated, so that writing it
/// through a mapping can never meet a full disk (which would be a SIGBUS, not an error).
fn allocate(path: &Path, bytes: usize) -> io::Result<File> {
    use std::os::fd::AsRawFd;
    let f = OpenOptions::new().read(true).write(true).create(true).truncate(true).open(path)?;
    if bytes == 0 {
        return Ok(f);
    }
    // SAFETY: a valid open file descriptor and a non-negative range.
    let r = unsafe { libc::posix_fallocate(f.as_raw_fd(), 0, bytes as libc::off_t) };
    match r {
        0 => Ok(f),
        libc::EOPNOTSUPP | libc::EINVAL => {
            // The file system cannot preallocate: write the zeros.
            use std::io::Write;
            let mut w = io::BufWriter::with_capacity(1 << 20, &f);
            let zeros = vec![0u8; 1 << 20];
            let mut left = bytes;
            while left > 0 {
                let n = left.min(zeros.len());
                w.write_all(&zeros[..n])?;
                left -= n;
            }
            w.flush()?;
            drop(w);
            Ok(f)
        }
        e => Err(io::Error::from_raw_os_error(e)),
    }
}

/// A zeroed buffer of `bytes` bytes in a file mapped read-write, made next to `target` under a
/// temporary name that is removed at once (the mapping keeps the file until it drops): memory
/// backed by the job directory's disk rather than anonymous, which leaves nothing behind.
pub fn scratch_map(target: &Path, bytes: usize) -> io::Result<Buf> {
    let named = |e: io::Error| io::Error::new(e.kind(), format!("{}: {e}", target.display()));
    let (name, _) = crate::temp::TempPath::file_for(target).map_err(named)?;
    map_part(name.path(), Some(bytes)).map_err(named)
}

/// Maps a binning part file read-write (creating it, allocated, with `bytes` when given).
fn map_part(path: &Path, bytes: Option<usize>) -> io::Result<Buf> {
    let f = match bytes {
        Some(n) => allocate(path, n)?,
        None => OpenOptions::new().read(true).write(true).open(path)?,
    };
    let len = f.metadata()?.len() as usize;
    if len == 0 {
        return Ok(Buf::zeroed(0));
    }
    // SAFETY: binning files belong to the job: they are written once under the setup lock
    // (every block allocated first, so writes cannot fault), renamed into place, and only read
    // afterwards; lengths and contents are checked by `Binning::from_parts` before use.
    Ok(Buf::Map(unsafe { memmap2::MmapMut::map_mut(&f)? }))
}

impl Job {
    /// Creates the job for `input` with `params` in `dir` (made when missing), or opens the job
    /// already there to resume it, after checking that it was made for the same input (every
    /// byte of it) and parameters. Refuses a non-empty directory that is not a job's. With
    /// `opts.restart`, an existing job is discarded first: the files it recorded are removed,
    /// nothing else, and only when no other process uses it.
    pub fn create(dir: &Path, input: &Path, params: &Params, opts: &JobOptions) -> Result<Job, JobError> {
        params.validate()?;
        let id = InputId::of(input)?;
        std::fs::create_dir_all(dir).map_err(io_at(dir))?;
        let existing = match Manifest::read(dir) {
            Ok(m) => m.map(Ok),
            Err(e @ ManifestError::Damaged { .. }) => Some(Err(e)),
            Err(e) => return Err(e.into()),
        };
        if existing.is_none() {
            let foreign = std::fs::read_dir(dir)
                .map_err(io_at(dir))?
                .flatten()
                .any(|e| !e.file_name().to_string_lossy().starts_with(&format!("{MANIFEST}.tmp")));
            if foreign {
                return Err(JobError::NotAJob { dir: dir.to_owned() });
            }
        }
        let fresh = || Manifest {
            format: FORMAT,
            tool_version: env!("CARGO_PKG_VERSION").into(),
            files: vec![MANIFEST.into(), JOB_LOCK.into(), SETUP_LOCK.into(), MERGE_LOCK.into()],
            input: id.clone(),
            params: params.clone(),
            tile_columns: opts.tile_columns,
            mesh: None,
            bbox: None,
            units: None,
            topology: None,
            orientation: None,
            turned: None,
            config: None,
            scales: Vec::new(),
        };
        let lock_path = dir.join(JOB_LOCK);
        let use_lock = match existing {
            None => {
                fresh().write(dir)?;
                let l = lock_file(&lock_path)?;
                l.lock_shared().map_err(io_at(&lock_path))?;
                l
            }
            Some(old) if opts.restart => {
                let l = lock_file(&lock_path)?;
                if l.try_lock().is_err() {
                    return Err(JobError::Locked {
                        dir: dir.to_owned(),
                        what: "this job (--restart needs it to itself)".into(),
                        lock: lock_path,
                    });
                }
                Job::wipe(dir, old.ok().as_ref())?;
                fresh().write(dir)?;
                l.lock_shared().map_err(io_at(&lock_path))?;
                l
            }
            Some(Err(e)) => return Err(e.into()),
            Some(Ok(old)) => {
                if old.format != FORMAT {
                    return Err(JobError::Mismatch {
                        dir: dir.to_owned(),
                        what: format!("it has job format {} (this iicurv writes {FORMAT})", old.format),
                    });
                }
                if let Some(what) = mismatch(&old, &id, params) {
                    return Err(JobError::Mismatch { dir: dir.to_owned(), what });
                }
                let l = lock_file(&lock_path)?;
                l.lock_shared().map_err(io_at(&lock_path))?;
                l
            }
        };
        Ok(Job {
            dir: dir.to_owned(),
            expect: Some((input.to_owned(), id, params.clone(), opts.tile_columns)),
            memory: opts.memory,
            _use_lock: use_lock,
            verified: AtomicBool::new(false),
            remade: Default::default(),
        })
    }

    /// Opens the job in `dir` as it is (to merge its shards' results or read its records).
    pub fn open(dir: &Path, memory: u64) -> Result<Job, JobError> {
        if Manifest::read(dir)?.is_none() {
            return Err(JobError::NoJob { dir: dir.to_owned() });
        }
        let lock_path = dir.join(JOB_LOCK);
        let l = lock_file(&lock_path)?;
        l.lock_shared().map_err(io_at(&lock_path))?;
        Ok(Job { dir: dir.to_owned(), expect: None, memory, _use_lock: l, verified: AtomicBool::new(false), remade: Default::default() })
    }

    fn note(&self, what: String) {
        self.remade.lock().unwrap_or_else(|e| e.into_inner()).push(what);
    }

    /// The job files this process found damaged and remade so far.
    pub fn remade(&self) -> Vec<String> {
        self.remade.lock().unwrap_or_else(|e| e.into_inner()).clone()
    }

    /// The job directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The input the job was made for.
    pub fn input(&self) -> Result<PathBuf, JobError> {
        Ok(self.manifest()?.input.path)
    }

    /// The names of the fields of the job's curvature output.
    pub fn output_names(&self) -> Result<Vec<String>, JobError> {
        let m = self.manifest()?;
        let cfg = self.config()?;
        Ok(crate::store::schema::output_names(cfg.radii_world.len(), &cfg.estimators, m.params.auto))
    }

    /// The resolved configuration, once the job is planned.
    pub fn config(&self) -> Result<JobConfig, JobError> {
        self.manifest()?.config.ok_or_else(|| JobError::Incomplete {
            dir: self.dir.clone(),
            what: "the job has not finished its set-up; run the curvature command".into(),
        })
    }

    /// Removes the files a job recorded (or, when its manifest is damaged, the files iicurv
    /// names), except the manifest and the job lock, which the caller rewrites and holds.
    fn wipe(dir: &Path, m: Option<&Manifest>) -> Result<(), JobError> {
        let names: Vec<String> = match m {
            Some(m) => m.files.clone(),
            None => std::fs::read_dir(dir)
                .map_err(io_at(dir))?
                .flatten()
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .filter(|n| is_own_name(n))
                .collect(),
        };
        for name in names.iter().filter(|n| *n != MANIFEST && *n != JOB_LOCK) {
            if name.contains('/') || name.contains("..") {
                continue;
            }
            let p = dir.join(name);
            let r = match std::fs::symlink_metadata(&p) {
                Ok(md) if md.is_dir() => std::fs::remove_dir_all(&p),
                Ok(_) => std::fs::remove_file(&p),
                Err(_) => continue,
            };
            r.map_err(io_at(&p))?;
        }
        // Manifests left half-written by killed processes (no other process holds the job).
        for e in std::fs::read_dir(dir).map_err(io_at(dir))?.flatten() {
            if e.file_name().to_string_lossy().starts_with(&format!("{MANIFEST}.tmp")) {
                let _ = std::fs::remove_file(e.path());
            }
        }
        Ok(())
    }

    fn path(&self, name: &str) -> PathBuf {
        self.dir.join(name)
    }

    fn manifest(&self) -> Result<Manifest, JobError> {
        Manifest::read(&self.dir)?.ok_or_else(|| JobError::NoJob { dir: self.dir.clone() })
    }

    /// Takes lock `name`: waiting for it (`wait`), or refusing when another process holds it.
    fn lock(&self, name: &str, wait: bool, what: &str) -> Result<File, JobError> {
        let p = self.path(name);
        let f = lock_file(&p)?;
        if wait {
            f.lock().map_err(io_at(&p))?;
        } else if let Err(e) = f.try_lock() {
            return Err(match e {
                std::fs::TryLockError::WouldBlock => JobError::Locked { dir: self.dir.clone(), what: what.to_owned(), lock: p },
                std::fs::TryLockError::Error(e) => JobError::Io { path: p, cause: e },
            });
        }
        Ok(f)
    }

    /// Registers `names` in the manifest (written at once when any is new).
    fn register(&self, m: &mut Manifest, names: &[&str]) -> Result<(), JobError> {
        let mut new = false;
        for n in names {
            new |= m.register(n);
        }
        if new {
            m.write(&self.dir)?;
        }
        Ok(())
    }

    /// Brings the ingest, plan and binning up to date and checks them (under the setup lock):
    /// returns the manifest, the mapped mesh, the scale plans and the binnings.
    fn setup(&self, m: &mut Manifest, progress: &dyn Progress) -> Result<(MappedMesh, Vec<ScalePlan>, Vec<Binning>), JobError> {
        if let Some((_, id, params, _)) = &self.expect
            && let Some(what) = mismatch(m, id, params)
        {
            return Err(JobError::Mismatch { dir: self.dir.clone(), what });
        }
        let verify = !self.verified.load(Ordering::Relaxed);
        // The ingest: kept when every file matches its checksum, else (re)done from the input.
        let good = m.mesh.as_ref().is_some_and(|r| !verify || r.files.iter().all(|f| f.matches(&self.dir)));
        if !good {
            if let Some(r) = &m.mesh {
                let bad: Vec<&str> = r.files.iter().filter(|f| !f.matches(&self.dir)).map(|f| f.name.as_str()).collect();
                self.note(format!("{} damaged or missing: the mesh was ingested again", bad.join(", ")));
            }
            let input = match &self.expect {
                Some((p, ..)) => p.clone(),
                None => {
                    let p = m.input.path.clone();
                    if InputId::of(&p).ok().as_ref() != Some(&m.input) {
                        return Err(JobError::Damaged {
                            dir: self.dir.clone(),
                            what: format!(
                                "the ingested mesh is damaged or missing and the input {} has changed since; rerun the curvature command with --restart",
                                p.display()
                            ),
                        });
                    }
                    p
                }
            };
            let names: Vec<String> = ingest::FILES.iter().flat_map(|n| [n.to_string(), ingest::tmp_name(n)]).collect();
            self.register(m, &names.iter().map(String::as_str).collect::<Vec<_>>())?;
            let (info, files, _) = ingest::ingest(&input, &self.dir, &|d, t| progress.report(Stage::Ingest, d, t))?;
            m.mesh = Some(MeshRecord { info, files });
            // The faces are as the input has them again: turned again below.
            (m.orientation, m.turned) = (None, None);
            let _ = std::fs::remove_file(self.dir.join(ingest::PIECES));
            m.write(&self.dir)?;
        }
        let mut mapped = MappedMesh::open(&self.dir).map_err(io_at(&self.dir))?;
        if m.orientation.is_none() && !mapped.view().triangles.is_empty() {
            let mesh = mapped.view();
            let (topology, patches, o) = orientation::orient(mesh, self.memory as usize);
            self.register(m, &[ingest::PIECES, &ingest::tmp_name(ingest::PIECES)])?;
            let mut sums = vec![ingest::write_pieces(&self.dir, &patches.pieces)?];
            if o.turned.faces > 0 {
                sums.push(ingest::turn_triangles(&self.dir, mesh.triangles, |f| o.turns(&patches, f))?);
            }
            let files = &mut m.mesh.as_mut().expect("ingested above").files;
            files.retain(|f| sums.iter().all(|s| s.name != f.name));
            files.extend(sums);
            mapped = MappedMesh::open(&self.dir).map_err(io_at(&self.dir))?;
            (m.topology, m.orientation, m.turned) = (Some(topology), Some(o.orient), Some(o.turned));
            m.write(&self.dir)?;
        }
        let mesh = mapped.view();
        if mesh.triangles.is_empty() {
            return Err(JobError::NoFaces { path: m.input.path.clone() });
        }
        let bbox = match m.bbox {
            Some([lo, hi]) => (DVec3::from(lo), DVec3::from(hi)),
            None => {
                let b = mesh.bbox();
                m.bbox = Some([b.0.to_array(), b.1.to_array()]);
                b
            }
        };
        let diag = (bbox.1 - bbox.0).length();
        if !(diag.is_finite() && diag > 0.0) {
            return Err(JobError::NoVolume { path: m.input.path.clone(), diagonal: diag });
        }
        m.units.get_or_insert(Units::of_diagonal(diag));
        if let Some(t) = m.topology.filter(|t| !t.closed() && m.params.integrator == crate::integrate::Integrator::Fft) {
            return Err(JobError::FftOpen {
                path: m.input.path.clone(),
                boundary_edges: t.boundary_edges,
                boundary_loops: t.boundary_loops,
            });
        }
        // The tile width is fixed when the job is planned and kept on resume: it does not
        // change results, but the binning and the journal refer to it.
        let cfg = match &m.config {
            Some(c) => c.clone(),
            None => {
                let c = plan_config(
                    &m.params,
                    m.tile_columns,
                    diag,
                    &budget::MeshSize { vertices: mesh.positions.len(), triangles: mesh.triangles.len(), bbox },
                    self.memory,
                )?;
                m.config = Some(c.clone());
                c
            }
        };
        // Recorded before any binning, so that bins on disk always belong to the recorded plan.
        m.write(&self.dir)?;
        let mut plans = Vec::new();
        let mut bins = Vec::new();
        for (s, &r) in cfg.radii_world.iter().enumerate() {
            let sp = ScalePlan::new(bbox, r, &cfg);
            let name = format!("bins-s{s}");
            let kept = m.scales.get(s).filter(|info| !verify || info.bins.iter().all(|f| f.matches(&self.path(&name))));
            let b = match kept.and_then(|_| self.open_bins(&name, &mesh).ok()) {
                Some(b) => b,
                None => {
                    if s < m.scales.len() {
                        self.note(format!("{name} damaged or missing: binned again"));
                    }
                    let (b, sums) = self.build_bins(m, &name, &sp.plan, mesh)?;
                    let info = ScaleInfo {
                        radius_world: r,
                        h_world: sp.plan.frame.h,
                        radius_used_vox: sp.radius_used_vox(),
                        tiles: b.len(),
                        bins: sums,
                    };
                    if s < m.scales.len() {
                        m.scales[s] = info;
                    } else {
                        m.scales.push(info);
                    }
                    m.write(&self.dir)?;
                    b
                }
            };
            if verify {
                progress.report(Stage::Bin, s as u64 + 1, cfg.radii_world.len() as u64);
            }
            plans.push(sp);
            bins.push(b);
        }
        self.verified.store(true, Ordering::Relaxed);
        Ok((mapped, plans, bins))
    }

    /// Builds a scale's binning into mapped files under a temporary directory that is renamed
    /// when complete, and returns it with its checksums.
    fn build_bins(
        &self,
        m: &mut Manifest,
        name: &str,
        plan: &TilePlan,
        mesh: crate::mesh::MeshView,
    ) -> Result<(Binning, Vec<FileSum>), JobError> {
        let tmp_name = ingest::tmp_name(name);
        self.register(m, &[name, &tmp_name])?;
        let (dir, tmp) = (self.path(name), self.path(&tmp_name));
        let _ = std::fs::remove_dir_all(&tmp);
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&tmp).map_err(io_at(&tmp))?;
        let alloc = |part: &str, bytes: usize| -> io::Result<Buf> { map_part(&tmp.join(format!("{part}.bin")), Some(bytes)) };
        let b = Binning::new(plan, mesh, None, &alloc).map_err(io_at(&tmp))?;
        for p in b.parts() {
            p.flush().map_err(io_at(&tmp))?;
        }
        let sums: Vec<FileSum> = BIN_PARTS
            .iter()
            .zip(b.parts())
            .map(|((part, _), buf)| FileSum {
                name: format!("{part}.bin"),
                bytes: buf.bytes().len() as u64,
                xxh3: format!("{:016x}", xxhash_rust::xxh3::xxh3_64(buf.bytes())),
            })
            .collect();
        drop(b);
        std::fs::rename(&tmp, &dir).map_err(io_at(&dir))?;
        let b = self.open_bins(name, &mesh).map_err(|e| JobError::Damaged { dir: self.dir.clone(), what: format!("{name}: {e}") })?;
        Ok((b, sums))
    }

    fn open_bins(&self, name: &str, mesh: &crate::mesh::MeshView) -> Result<Binning, String> {
        let dir = self.path(name);
        let parts: Vec<Buf> = BIN_PARTS
            .iter()
            .map(|(p, _)| map_part(&dir.join(format!("{p}.bin")), None).map_err(|e| e.to_string()))
            .collect::<Result<_, _>>()?;
        let parts: [Buf; 6] = parts.try_into().map_err(|_| "parts".to_string())?;
        Binning::from_parts(parts, mesh.positions.len(), mesh.triangles.len()).map_err(|e| e.to_string())
    }

    /// Runs (or resumes) this shard's part of the job: set-up under the setup lock, then every
    /// tile of the shard that no journal lists, into the shard's own store and journal.
    pub fn run(&self, shard: Shard, progress: &dyn Progress) -> Result<RunOutcome, JobError> {
        let tag = shard.tag();
        let (store_name, journal_name, lock_name) = (format!("store-{tag}.f32"), format!("journal-{tag}.log"), format!("shard-{tag}.lock"));
        let setup_lock = self.lock(SETUP_LOCK, true, "setup")?;
        let mut m = self.manifest()?;
        let (mapped, plans, bins) = self.setup(&mut m, progress)?;
        self.register(&mut m, &[&lock_name, &store_name, &journal_name])?;
        drop(setup_lock);
        let _shard = self.lock(&lock_name, false, &format!("shard {}/{}", shard.k, shard.n))?;
        let cfg = m.config.clone().expect("set-up records the configuration");
        let (done, bad_lines) = self.journalled(&m, &bins)?;
        let total: usize = bins.iter().map(Binning::len).sum();
        let mut out =
            RunOutcome { tiles_total: total, vertices: mapped.view().positions.len(), bad_journal_lines: bad_lines, ..Default::default() };
        let todo: Vec<(usize, usize)> = bins
            .iter()
            .enumerate()
            .flat_map(|(s, b)| (0..b.len()).map(move |k| (s, k)))
            .filter(|&(s, k)| shard.owns(k) && !done.contains(&(s, k)))
            .collect();
        out.tiles_run = self.compute(&m, &cfg, &mapped, &plans, &bins, &todo, &store_name, &journal_name, done.len(), progress)?;
        // Other shards may have registered their journals since this process read the manifest.
        out.tiles_done = self.journalled(&self.manifest()?, &bins)?.0.len();
        out.complete = out.tiles_done == total;
        Ok(out)
    }

    /// The (scale, tile) pairs some journal lists, and the number of damaged journal lines.
    fn journalled(&self, m: &Manifest, bins: &[Binning]) -> Result<(std::collections::HashSet<(usize, usize)>, usize), JobError> {
        let mut done = std::collections::HashSet::new();
        let mut bad = 0;
        for (_, j) in self.journals(m)? {
            bad += j.bad_lines;
            for e in j.entries {
                if bins.get(e.scale).is_some_and(|b| e.tile < b.len()) {
                    done.insert((e.scale, e.tile));
                }
            }
        }
        Ok((done, bad))
    }

    /// Every journal the manifest lists, with the store file it belongs to, in name order.
    fn journals(&self, m: &Manifest) -> Result<Vec<(String, journal::Contents)>, JobError> {
        let mut names: Vec<&String> = m.files.iter().filter(|n| n.starts_with("journal-") && n.ends_with(".log")).collect();
        names.sort();
        names
            .into_iter()
            .map(|n| {
                let store = format!("store-{}.f32", &n["journal-".len()..n.len() - ".log".len()]);
                journal::read(&self.path(n)).map(|c| (store, c)).map_err(io_at(&self.path(n)))
            })
            .collect()
    }

    /// Evaluates the tiles `todo` ((scale, tile) pairs) into store `store_name` and journal
    /// `journal_name` (registered, and locked by the caller); returns how many it ran.
    #[allow(clippy::too_many_arguments)]
    fn compute(
        &self,
        m: &Manifest,
        cfg: &JobConfig,
        mapped: &MappedMesh,
        plans: &[ScalePlan],
        bins: &[Binning],
        todo: &[(usize, usize)],
        store_name: &str,
        journal_name: &str,
        done_before: usize,
        progress: &dyn Progress,
    ) -> Result<usize, JobError> {
        let units = m.units.unwrap_or_default();
        let viewpoint = m.viewpoint().map(|(v, _)| DVec3::from(v));
        let solid = Solid::new(m.topology.is_some_and(|t| t.closed()), m.orientation.unwrap_or(1), viewpoint);
        let (jpath, spath) = (self.path(journal_name), self.path(store_name));
        let mut journal = journal::Writer::open(&jpath).map_err(io_at(&jpath))?;
        let own = journal::read(&jpath).map_err(io_at(&jpath))?;
        let keep = own.entries.iter().map(|e| e.offset + e.len).max().unwrap_or(0);
        let mut store = ShardStore::open(&spath, keep).map_err(io_at(&spath))?;
        let total: usize = bins.iter().map(Binning::len).sum();
        let mut finished = done_before as u64;
        let mut ran = 0;
        let mut last = std::time::Instant::now();
        let commit = |store: &mut ShardStore, journal: &mut journal::Writer| -> Result<(), JobError> {
            store.sync().map_err(io_at(&spath))?;
            journal.commit().map_err(io_at(&jpath))
        };
        progress.report(Stage::Tiles, finished, total as u64);
        run_tiles(plans, mapped.view(), solid, bins, todo, cfg, units, |s, t: TileResult| -> Result<(), JobError> {
            let offset = store.append(&t.block).map_err(io_at(&spath))?;
            journal.push(&Entry {
                scale: s,
                tile: t.k,
                offset,
                len: t.block.len() as u64,
                hash: block_hash(&t.block),
                evaluated: t.evaluated,
                counts: t.counts,
            });
            if last.elapsed() >= COMMIT_EVERY {
                commit(&mut store, &mut journal)?;
                last = std::time::Instant::now();
            }
            finished += 1;
            ran += 1;
            progress.report(Stage::Tiles, finished, total as u64);
            Ok(())
        })?;
        commit(&mut store, &mut journal)?;
        Ok(ran)
    }

    /// The job's verified records: every tile's block checked against its checksum, damaged
    /// or missing blocks of journalled tiles recomputed first. Refuses a job whose tiles are
    /// not all done. Holds the merge lock while it repairs.
    pub fn records(&self, progress: &dyn Progress) -> Result<(JobRecords, MappedMesh, OutputSummary), JobError> {
        let _merge = self.lock(MERGE_LOCK, true, "merge")?;
        let setup_lock = self.lock(SETUP_LOCK, true, "setup")?;
        let mut m = self.manifest()?;
        if m.config.is_none() {
            return Err(JobError::Incomplete {
                dir: self.dir.clone(),
                what: "the job has not finished its set-up; run the curvature command".into(),
            });
        }
        let (mapped, plans, bins) = self.setup(&mut m, progress)?;
        let (store_name, journal_name) = (format!("store-{REPAIR}.f32"), format!("journal-{REPAIR}.log"));
        self.register(&mut m, &[&store_name, &journal_name])?;
        drop(setup_lock);
        let (done, bad_lines) = self.journalled(&m, &bins)?;
        let total: usize = bins.iter().map(Binning::len).sum();
        if done.len() < total {
            return Err(JobError::Incomplete {
                dir: self.dir.clone(),
                what: format!("{} of {total} tiles are done; run the remaining shards first", done.len()),
            });
        }
        let cfg = m.config.clone().expect("checked above");
        let units = m.units.unwrap_or_default();
        let open = |bins: Vec<Binning>| -> Result<JobRecords, JobError> {
            let stores: Vec<(String, Vec<Entry>)> = self.journals(&m)?.into_iter().map(|(s, c)| (s, c.entries)).collect();
            JobRecords::open(&self.dir, &stores, bins, &cfg.estimators, units, mapped.view().positions.len()).map_err(io_at(&self.dir))
        };
        let mut records = open(bins)?;
        let missing = records.missing();
        if !missing.is_empty() {
            // Rebuilt bins (the records own the first ones) for the recomputation.
            let bins2: Vec<Binning> = (0..plans.len())
                .map(|s| {
                    self.open_bins(&format!("bins-s{s}"), &mapped.view()).map_err(|e| JobError::Damaged { dir: self.dir.clone(), what: e })
                })
                .collect::<Result<_, _>>()?;
            self.compute(&m, &cfg, &mapped, &plans, &bins2, &missing, &store_name, &journal_name, total - missing.len(), progress)?;
            records = open(bins2)?;
            if !records.missing().is_empty() {
                return Err(JobError::Damaged {
                    dir: self.dir.clone(),
                    what: format!("{} tiles could not be recomputed", records.missing().len()),
                });
            }
        }
        records.derive(mapped.view().positions, &cfg, &|name, bytes| scratch_map(&self.dir.join(name), bytes)).map_err(io_at(&self.dir))?;
        let info = &m.mesh.as_ref().expect("set-up ingests").info;
        let mut summary = OutputSummary {
            vertices: info.vertices,
            unreferenced: info.unreferenced,
            tiles_recomputed: missing.len(),
            bad_journal_lines: bad_lines,
            double: units.needs_double(),
            remade: self.remade(),
            ..Default::default()
        };
        let per_scale = |f: fn(&Entry) -> usize| records.entries.iter().map(|es| es.iter().flatten().map(f).sum()).collect::<Vec<usize>>();
        summary.unbalanced = per_scale(|e| e.counts.unbalanced);
        summary.flagged = per_scale(|e| e.counts.flagged);
        // A derived first estimator's cover is its own (its samples'), not the tile stage's.
        let ne = cfg.estimators.len();
        for (slot, _) in super::derived_slots(&cfg).into_iter().filter(|(slot, _)| slot % ne == 0) {
            let flagged = (0..records.vertex_count()).filter(|&v| (records.stored(v, slot)[11] as f64) < COVERED).count();
            summary.flagged[slot / ne] = flagged;
        }
        summary.topology = m.topology.unwrap_or_default();
        summary.turned = m.turned.unwrap_or_default();
        summary.viewpoint = m.viewpoint();
        summary.read_note = m.mesh.as_ref().and_then(|r| r.info.read_note.clone());
        summary.overlapping = per_scale(|e| e.counts.overlapping);
        summary.duplicate_faces = per_scale(|e| e.counts.duplicate_faces).first().copied().unwrap_or(0);
        Ok((records, mapped, summary))
    }

    /// Writes the output of a complete job to `out`: the curvature records or the features,
    /// after verifying (and where needed recomputing) every record; returns what it found.
    pub fn write_output(
        &self,
        out: OutputFile,
        kind: OutputKind,
        opts: OutputOptions,
        progress: &dyn Progress,
    ) -> Result<OutputSummary, JobError> {
        let (records, mapped, mut summary) = self.records(progress)?;
        let m = self.manifest()?;
        let cfg = m.config.as_ref().expect("records checks the set-up");
        let info = &m.mesh.as_ref().expect("records checks the set-up").info;
        let ns = cfg.radii_world.len();
        let n = info.vertices as u64;
        progress.report(Stage::Output, 0, n);
        let feats = match kind {
            OutputKind::Features { tau } => {
                Some(crate::features::FeatureValues::new(&records, &cfg.radii_world, 0, cfg.estimators.len(), tau))
            }
            OutputKind::Records => None,
        };
        let cols = RecordColumns::new(&records);
        let auto = (m.params.auto && feats.is_none()).then(|| {
            let used = (info.vertices - info.unreferenced).max(1) as f64;
            let view = mapped.view();
            crate::auto::AutoScale::new(&records, &cfg.radii_world, view.area() / used, view.positions)
        });
        summary.auto_radius = auto.as_ref().map(|a| a.chosen_radii(0));
        let auto = auto.map(|a| crate::auto::AutoValues::new(&records, a));
        let (inner, first_field): (&dyn VertexValues, Vec<usize>) = match (&feats, &auto) {
            (Some(f), _) => (f, (0..ns).map(|s| 3 * s).collect()),
            (None, Some(a)) => (a, (0..ns).map(|s| s * cfg.estimators.len() * RECORD).collect()),
            (None, None) => (&cols, (0..ns).map(|s| s * cfg.estimators.len() * RECORD).collect()),
        };
        let view = match opts.format {
            Format::Ply => {
                let default = if feats.is_some() { "feature" } else { "H" };
                let view = View::new(inner, n as usize, opts.quality.name(default), opts.color.name(default))?;
                crate::output::keep::without_kept(view, &opts.keep)
            }
            Format::Csv => View::NONE,
        };
        let mut kept = crate::output::keep::Kept::open(&m.input.path, opts.keep, info.vertices)?;
        let sample = feats.is_none().then(|| (n as usize).div_ceil(1 << 20).max(1));
        let prefix = if opts.scalar_prefix { crate::store::schema::SCALAR_PREFIX } else { "" };
        let names = inner.names().iter().map(|n| format!("{prefix}{n}")).collect();
        let vals =
            Reporting { inner, names, progress, n, first_field, nan: vec![Default::default(); ns], sample, samples: Default::default() };
        let header = ResultHeader {
            estimators: cfg.estimators.clone(),
            integrator: cfg.integrator,
            voxels_per_radius: cfg.voxels_per_radius,
            scales: m
                .scales
                .iter()
                .map(|s| ScaleHeader { radius_world: s.radius_world, h_world: s.h_world, radius_used_vox: s.radius_used_vox })
                .collect(),
            features: match kind {
                OutputKind::Features { tau } => Some(tau),
                OutputKind::Records => None,
            },
        };
        let src = crate::mesh::PolygonMesh {
            positions: mapped.view().positions,
            double_precision: info.double_precision,
            polygon_count: info.polygons,
            polygons: mapped.polygons(),
        };
        out.write(|w| match opts.format {
            Format::Ply => ply::write_ply(w, src, &vals, &view, &mut kept, &header.comments(), opts.ascii),
            Format::Csv => csv::write_csv(w, src.positions, &vals, &mut kept),
        })?;
        progress.report(Stage::Output, n, n);
        summary.nan = vals.nan.iter().map(std::cell::Cell::get).collect();
        summary.percentiles = vals.samples.take().into_iter().map(|k| k.map(percentiles)).collect();
        Ok(summary)
    }
}

/// Most tiles a triangle may be binned to (a tile of 8 columns with a halo of 18 is about 32).
const MAX_TILES_PER_TRIANGLE: f64 = 256.0;

/// The configuration of a new job: parameters resolved for a mesh of diagonal `diag`, and a tile
/// width and batch that fit `memory` (or the width asked for, if it fits).
fn plan_config(params: &Params, tile_columns: Option<i64>, diag: f64, size: &budget::MeshSize, memory: u64) -> Result<JobConfig, JobError> {
    let threads = rayon::current_num_threads();
    let mut c = params.resolve(diag, tile_columns.unwrap_or(JobConfig::DEFAULT_TILE_COLS))?;
    let mib = |b: f64| (b / 1048576.0).ceil();
    if c.integrator == crate::integrate::Integrator::Fft {
        let need = budget::FIXED_BYTES as f64 + budget::fft_bytes(c.voxels_per_radius, threads);
        if need > memory as f64 {
            return Err(JobError::Memory {
                what: format!(
                    "--integrator fft at r/h = {} needs about {} MiB for its kernels and bricks, above --memory {} MiB; use --integrator columns or a smaller --voxels-per-radius",
                    c.voxels_per_radius,
                    mib(need),
                    memory >> 20
                ),
            });
        }
    }
    (c.tile_cols, c.max_batch) = match tile_columns {
        Some(t) => {
            let halo = c.voxels_per_radius.ceil() as i64 + 2;
            let r = c.radii_world.iter().copied().fold(0.0, f64::max);
            let need =
                budget::FIXED_BYTES as f64 + budget::tiles_in_flight(threads) * budget::tile_bytes(size, t, halo, r / c.voxels_per_radius);
            if need > memory as f64 {
                return Err(JobError::Memory {
                    what: format!(
                        "--tile-columns {t} needs about {} MiB with {threads} threads, above --memory {} MiB; give a smaller --tile-columns or leave it out",
                        mib(need),
                        memory >> 20
                    ),
                });
            }
            (t, 0)
        }
        None => budget::plan_job(memory, size, &c, threads).ok_or_else(|| JobError::Memory {
            what: format!(
                "--memory {} MiB is too small for this mesh at r/h = {}: even 8-column tiles need more (see --plan)",
                memory >> 20,
                c.voxels_per_radius
            ),
        })?,
    };
    for &r in &c.radii_world {
        let plan = ScalePlan::new(size.bbox, r, &c).plan;
        if plan.tile_count().is_none() {
            return Err(JobError::Memory {
                what: format!(
                    "tiles of {} columns cut this mesh into {} x {} tiles at radius {r}, more than {}; give a larger --tile-columns",
                    plan.tile_cols,
                    plan.ntx,
                    plan.nty,
                    TilePlan::MAX_TILES
                ),
            });
        }
        // Every triangle is binned to each tile whose extended rectangle it meets: about
        // ((w + 2·halo + 1)/w)² tiles, which tiles much narrower than their halo multiply.
        let per_triangle =
            ((plan.tile_cols + 2 * plan.halo_cols + 1) as f64 / plan.tile_cols as f64).powi(2).min((plan.ntx * plan.nty) as f64);
        if per_triangle > MAX_TILES_PER_TRIANGLE {
            return Err(JobError::Memory {
                what: format!(
                    "tiles of {} columns with halos of {} bin each triangle into about {per_triangle:.0} tiles ({:.0} MiB of bins at radius {r}); give a --tile-columns of at least {} or leave it out",
                    plan.tile_cols,
                    plan.halo_cols,
                    4.0 * per_triangle * size.triangles as f64 / 1048576.0,
                    plan.halo_cols / 4
                ),
            });
        }
    }
    Ok(c)
}

/// Output values (the records, or features from them), reporting output progress every 2²⁰
/// vertices and counting, per scale, the vertices without a value (NaN in the scale's first
/// field), so that the output pass is the only read of the records.
struct Reporting<'a> {
    inner: &'a dyn VertexValues,
    /// The names written: the inner ones, with the prefix asked for.
    names: Vec<String>,
    progress: &'a dyn Progress,
    n: u64,
    /// Offset of each scale's first k1 in a vertex's values.
    first_field: Vec<usize>,
    nan: Vec<std::cell::Cell<usize>>,
    /// The stride at which k1, k2 and H are sampled for the summary's percentiles (records only).
    sample: Option<usize>,
    samples: std::cell::RefCell<Vec<[Vec<f64>; 3]>>,
}

impl Reporting<'_> {
    /// Counts vertex `v`'s NaN scales (`value(o)` is its value at offset o) and samples it.
    fn count(&self, v: usize, value: impl Fn(usize) -> f64) {
        for (n, &o) in self.nan.iter().zip(&self.first_field) {
            n.set(n.get() + value(o).is_nan() as usize);
        }
        if self.sample.is_some_and(|s| v.is_multiple_of(s)) {
            let mut samples = self.samples.borrow_mut();
            samples.resize_with(self.first_field.len(), Default::default);
            for (k, &o) in samples.iter_mut().zip(&self.first_field) {
                // k1, k2 and H are the record's first three fields.
                for (f, x) in k.iter_mut().enumerate() {
                    let y = value(o + f);
                    if !y.is_nan() {
                        x.push(y);
                    }
                }
            }
        }
        if v > 0 && v.is_multiple_of(1 << 20) {
            self.progress.report(Stage::Output, v as u64, self.n);
        }
    }
}

impl VertexValues for Reporting<'_> {
    fn names(&self) -> &[String] {
        &self.names
    }
    fn values(&self, v: usize, out: &mut [f32]) {
        self.inner.values(v, out);
        self.count(v, |o| out[o] as f64);
    }
    fn values_f64(&self, v: usize, out: &mut [f64]) {
        self.inner.values_f64(v, out);
        self.count(v, |o| out[o]);
    }
    fn needs_double(&self) -> bool {
        self.inner.needs_double()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn own_names_are_exact() {
        for n in [
            "positions.f64",
            "positions.f64.tmp",
            "pieces.u32",
            "bins-s0",
            "bins-s12.tmp",
            "store-2of8.f32",
            "journal-1of1.log",
            "store-repair.f32",
            "shard-3of4.lock",
            "job.lock",
            "iicurv-job.toml.tmp",
        ] {
            assert!(is_own_name(n), "{n}");
        }
        for n in ["positions.xyz", "store.json", "bins-sx", "journal-notes.log", "store-1of.f32", "positions.f64.bak", "my-job.lock"] {
            assert!(!is_own_name(n), "{n}");
        }
    }

    #[test]
    fn shards_parse() {
        assert_eq!("2/8".parse(), Ok(Shard { k: 2, n: 8 }));
        assert!("0/3".parse::<Shard>().is_err() && "4/3".parse::<Shard>().is_err() && "x".parse::<Shard>().is_err());
    }
}
