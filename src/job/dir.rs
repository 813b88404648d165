//! The job directory: what makes a run resumable, shardable and safe to kill.
//!
//! Layout of `--job DIR`:
//! - `manifest.json`: the input's identity (path, size, mtime, xxh3 of the header and sampled
//!   blocks), every parameter that changes results, the tool version, the mesh counts and, once
//!   planned, each scale's plan. A rerun with another input or parameter is refused unless
//!   `--restart`.
//! - `positions.f64`, `triangles.u32`, `polygons.u32`: the ingested mesh (see `ingest`).
//! - `bins-s<scale>/`: the scale's binning as memory-mapped `u32` files (counting sorts).
//! - `store.f32`: the memory-mapped per-vertex result store.
//! - `journal-<K>of<N>.log`: one line per finished tile (`scale tile evaluated unbalanced`),
//!   appended after the tile's records are flushed to the store.
//! - `setup.lock`, `merge.lock`, `shard-<K>of<N>.lock`: advisory locks (flock).
//!
//! Every stage writes under temporary names and renames when complete, so a `kill -9` at any
//! moment leaves either a finished stage or one that is redone; tiles are redone unless
//! journalled, and a redone tile writes the same bytes. The output is therefore byte-identical
//! to an uninterrupted run's.

use super::budget;
use super::ingest::{self, MappedMesh, MeshInfo};
use super::{run_tiles, JobConfig, ScalePlan, TileResult};
use crate::brick::{Binning, TilePlan, U32Buf, BIN_PARTS};
use crate::integrate::Integrator;
use crate::store::ResultStore;
use glam::DVec3;
use serde::{Deserialize, Serialize};
use std::collections::HashSet;
use std::fs::{File, OpenOptions};
use std::io::{self, Read, Seek, Write};
use std::path::{Path, PathBuf};

/// Why a job could not run. Each variant names the file or the parameter concerned.
#[derive(Debug, thiserror::Error)]
pub enum JobError {
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: io::Error },
    #[error(transparent)]
    Ingest(#[from] ingest::IngestError),
    #[error("job directory {dir} was made for a different job: {what}; rerun with --restart to discard it, or use another --job directory")]
    Mismatch { dir: PathBuf, what: String },
    #[error("job directory {dir}: {what} is already being run by another process (lock {lock})")]
    Locked { dir: PathBuf, what: String, lock: PathBuf },
    #[error("job directory {dir}: {what}")]
    Incomplete { dir: PathBuf, what: String },
    #[error("{what}")]
    Parameter { what: String },
    #[error("{path}: the mesh has no faces, so it bounds no solid")]
    NoFaces { path: PathBuf },
}

fn io_at(path: &Path) -> impl FnOnce(io::Error) -> JobError + '_ {
    move |source| JobError::Io { path: path.to_owned(), source }
}

/// Identity of an input file: enough to notice that it changed between runs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct InputId {
    pub path: PathBuf,
    pub size: u64,
    pub mtime_ns: u128,
    /// xxh3-64 of the first 64 KiB, 16 evenly spaced 4 KiB blocks and the last 4 KiB.
    pub sample_hash: String,
}

impl InputId {
    pub fn of(path: &Path) -> Result<InputId, JobError> {
        let mut f = File::open(path).map_err(io_at(path))?;
        let md = f.metadata().map_err(io_at(path))?;
        let size = md.len();
        let mtime_ns = md.modified().ok().and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok()).map_or(0, |d| d.as_nanos());
        let mut h = xxhash_rust::xxh3::Xxh3::new();
        let mut buf = vec![0u8; 64 << 10];
        let mut block = |f: &mut File, at: u64, len: usize| -> io::Result<()> {
            f.seek(io::SeekFrom::Start(at))?;
            let n = f.take(len as u64).read(&mut buf[..len])?;
            h.update(&buf[..n]);
            Ok(())
        };
        let r = (|| {
            block(&mut f, 0, 64 << 10)?;
            for i in 1..=16 {
                block(&mut f, size / 17 * i, 4096)?;
            }
            block(&mut f, size.saturating_sub(4096), 4096)
        })();
        r.map_err(io_at(path))?;
        let path = std::fs::canonicalize(path).unwrap_or_else(|_| path.to_owned());
        Ok(InputId { path, size, mtime_ns, sample_hash: format!("{:016x}", h.digest()) })
    }
}

/// The parameters that change results, as the user gave them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Params {
    /// Radii as typed (`0.1`, `2%`).
    pub radii: Vec<String>,
    pub estimators: Vec<crate::estimate::Estimator>,
    pub voxels_per_radius: f64,
    pub integrator: Integrator,
}

/// One scale's plan, recorded once its binning exists.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ScaleInfo {
    pub radius_world: f64,
    pub h_world: f64,
    pub radius_used_vox: f64,
    pub tiles: usize,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    pub tool_version: String,
    pub input: InputId,
    pub params: Params,
    pub mesh: Option<MeshInfo>,
    pub bbox: Option<[[f64; 3]; 2]>,
    pub config: Option<JobConfig>,
    pub scales: Vec<ScaleInfo>,
}

/// `K/N`: this process runs the tiles whose index is K − 1 modulo N (1 ≤ K ≤ N).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    pub k: usize,
    pub n: usize,
}

impl Shard {
    pub const ALL: Shard = Shard { k: 1, n: 1 };
    pub fn owns(&self, tile: usize) -> bool {
        tile % self.n == self.k - 1
    }
}

/// Progress of a stage: (stage, done, total, unit). `total` 0 means unknown.
pub type Report<'a> = &'a (dyn Fn(&str, u64, u64, &str) + Sync);

/// A job directory, opened by one process.
pub struct JobDir {
    pub dir: PathBuf,
}

const MANIFEST: &str = "manifest.json";
const STORE: &str = "store.f32";

/// Files and directories a job creates; `--restart` removes exactly these.
fn is_job_file(name: &str) -> bool {
    name == MANIFEST || name == STORE || name.starts_with("positions.") || name.starts_with("triangles.") || name.starts_with("polygons.") || name.starts_with("bins-s") || name.starts_with("journal-") || name.starts_with("store.")
}

/// An exclusive advisory lock held until dropped.
pub struct Lock(#[allow(dead_code)] File);

impl JobDir {
    pub fn open(dir: &Path) -> Result<JobDir, JobError> {
        std::fs::create_dir_all(dir).map_err(io_at(dir))?;
        Ok(JobDir { dir: dir.to_owned() })
    }

    fn path(&self, name: &str) -> PathBuf {
        self.dir.join(name)
    }

    /// Takes lock `name`: waiting for it (`wait`), or refusing when another process holds it.
    pub fn lock(&self, name: &str, wait: bool, what: &str) -> Result<Lock, JobError> {
        let p = self.path(name);
        let f = OpenOptions::new().create(true).truncate(false).write(true).open(&p).map_err(io_at(&p))?;
        if wait {
            f.lock().map_err(io_at(&p))?;
        } else if let Err(e) = f.try_lock() {
            return Err(match e {
                std::fs::TryLockError::WouldBlock => JobError::Locked { dir: self.dir.clone(), what: what.to_owned(), lock: p },
                std::fs::TryLockError::Error(e) => JobError::Io { path: p, source: e },
            });
        }
        Ok(Lock(f))
    }

    pub fn read_manifest(&self) -> Result<Option<Manifest>, JobError> {
        let p = self.path(MANIFEST);
        match std::fs::read(&p) {
            Ok(b) => serde_json::from_slice(&b).map(Some).map_err(|e| JobError::Io { path: p, source: e.into() }),
            Err(e) if e.kind() == io::ErrorKind::NotFound => Ok(None),
            Err(e) => Err(JobError::Io { path: p, source: e }),
        }
    }

    pub fn write_manifest(&self, m: &Manifest) -> Result<(), JobError> {
        let p = self.path(MANIFEST);
        let json = serde_json::to_vec_pretty(m).expect("manifest serializes");
        crate::store::output::write_atomic(&p, |w| w.write_all(&json)).map_err(io_at(&p))
    }

    /// Removes every file the job made (and nothing else).
    pub fn wipe(&self) -> Result<(), JobError> {
        for e in std::fs::read_dir(&self.dir).map_err(io_at(&self.dir))? {
            let e = e.map_err(io_at(&self.dir))?;
            let name = e.file_name().to_string_lossy().into_owned();
            if is_job_file(&name) {
                let p = e.path();
                let r = if p.is_dir() { std::fs::remove_dir_all(&p) } else { std::fs::remove_file(&p) };
                r.map_err(io_at(&p))?;
            }
        }
        Ok(())
    }

    fn bins_dir(&self, s: usize) -> PathBuf {
        self.path(&format!("bins-s{s}"))
    }

    /// The binning of scale `s`, built into mapped files under a temporary directory that is
    /// renamed when complete, or opened when it exists.
    pub fn binning(&self, s: usize, plan: &TilePlan, mesh: crate::mesh::MeshView) -> Result<Binning, JobError> {
        let dir = self.bins_dir(s);
        if !dir.exists() {
            let tmp = self.path(&format!("bins-s{s}.tmp"));
            let _ = std::fs::remove_dir_all(&tmp);
            std::fs::create_dir_all(&tmp).map_err(io_at(&tmp))?;
            let alloc = |name: &str, len: usize| -> io::Result<U32Buf> { map_u32(&tmp.join(format!("{name}.u32")), Some(len)) };
            let b = Binning::new(plan, mesh, None, &alloc).map_err(io_at(&tmp))?;
            for part in b.parts() {
                if let U32Buf::Map(m) = part {
                    m.flush().map_err(io_at(&tmp))?;
                }
            }
            drop(b);
            std::fs::rename(&tmp, &dir).map_err(io_at(&dir))?;
        }
        let part = |name: &str| map_u32(&dir.join(format!("{name}.u32")), None).map_err(io_at(&dir));
        Ok(Binning::from_parts([part(BIN_PARTS[0])?, part(BIN_PARTS[1])?, part(BIN_PARTS[2])?, part(BIN_PARTS[3])?, part(BIN_PARTS[4])?]))
    }

    pub fn store(&self, n_vertices: usize, cfg: &JobConfig) -> Result<ResultStore, JobError> {
        let p = self.path(STORE);
        ResultStore::open_mapped(&p, n_vertices, cfg.radii_world.len(), &cfg.estimators).map_err(io_at(&p))
    }

    /// Every journalled (scale, tile), with its evaluated and unbalanced counts, from all shards.
    pub fn journal(&self) -> Result<Vec<(usize, usize, usize, usize)>, JobError> {
        let mut out = Vec::new();
        for e in std::fs::read_dir(&self.dir).map_err(io_at(&self.dir))? {
            let p = e.map_err(io_at(&self.dir))?.path();
            if !p.file_name().is_some_and(|n| n.to_string_lossy().starts_with("journal-")) {
                continue;
            }
            let text = std::fs::read_to_string(&p).map_err(io_at(&p))?;
            // Only complete lines count: a kill during an append leaves a torn last line.
            for line in text.split_inclusive('\n').filter(|l| l.ends_with('\n')) {
                let f: Vec<usize> = line.split_whitespace().filter_map(|x| x.parse().ok()).collect();
                if let [s, k, ev, ub] = f[..] {
                    out.push((s, k, ev, ub));
                }
            }
        }
        out.sort_unstable();
        out.dedup_by_key(|e| (e.0, e.1));
        Ok(out)
    }

    fn journal_file(&self, shard: Shard) -> Result<(File, PathBuf), JobError> {
        let p = self.path(&format!("journal-{}of{}.log", shard.k, shard.n));
        let f = OpenOptions::new().create(true).append(true).open(&p).map_err(io_at(&p))?;
        Ok((f, p))
    }
}

/// Maps a `u32` file read-write, creating it with `len` entries when `len` is given.
fn map_u32(path: &Path, len: Option<usize>) -> io::Result<U32Buf> {
    let f = OpenOptions::new().read(true).write(true).create(len.is_some()).truncate(len.is_some()).open(path)?;
    if let Some(len) = len {
        f.set_len(4 * len as u64)?;
    }
    if f.metadata()?.len() == 0 {
        return Ok(U32Buf::Mem(Vec::new()));
    }
    // SAFETY: binning files belong to the job; after they are renamed into place they are only
    // read, and the setup lock serializes their creation.
    Ok(U32Buf::Map(unsafe { memmap2::MmapMut::map_mut(&f)? }))
}

/// What one process was asked to do.
pub struct RunSpec<'a> {
    pub input: &'a Path,
    pub params: Params,
    /// Resolves the typed radii against the bounding-box diagonal.
    pub resolve: &'a dyn Fn(f64) -> Result<JobConfig, String>,
    /// Tile width for a new job: given, or the widest that fits the memory budget (bytes).
    pub tile_cols: Option<i64>,
    pub memory: u64,
    pub restart: bool,
    pub shard: Shard,
}

/// What a process did.
#[derive(Debug, Default)]
pub struct RunOutcome {
    pub tiles_run: usize,
    pub tiles_total: usize,
    /// Whether every tile of every scale is journalled (the output can be written).
    pub complete: bool,
    pub vertices: usize,
}

/// Why a job directory made with manifest `old` cannot continue with input `id` and `params`,
/// or `None` when it can.
fn mismatch(old: &Manifest, id: &InputId, params: &Params) -> Option<String> {
    if old.tool_version != env!("CARGO_PKG_VERSION") {
        return Some(format!("made by iicurv {}, this is {}", old.tool_version, env!("CARGO_PKG_VERSION")));
    }
    if old.input != *id {
        return Some(format!("input was {} ({} bytes, hash {}), now {} ({} bytes, hash {})", old.input.path.display(), old.input.size, old.input.sample_hash, id.path.display(), id.size, id.sample_hash));
    }
    let (o, n) = (&old.params, params);
    let mut d = Vec::new();
    if o.radii != n.radii {
        d.push(format!("radii {} (now {})", o.radii.join(","), n.radii.join(",")));
    }
    if o.voxels_per_radius != n.voxels_per_radius {
        d.push(format!("voxels per radius {} (now {})", o.voxels_per_radius, n.voxels_per_radius));
    }
    if o.estimators != n.estimators {
        d.push(format!("estimators {:?} (now {:?})", o.estimators, n.estimators));
    }
    if o.integrator != n.integrator {
        d.push(format!("integrator {:?} (now {:?})", o.integrator, n.integrator));
    }
    (!d.is_empty()).then(|| format!("it was made with {}", d.join(", ")))
}

/// Checks or creates the manifest, ingests, plans and bins every scale, creates the store
/// (all under the setup lock), then runs this shard's unfinished tiles.
pub fn run(job: &JobDir, spec: &RunSpec, report: Report) -> Result<RunOutcome, JobError> {
    let setup = job.lock("setup.lock", true, "setup")?;
    let id = InputId::of(spec.input)?;
    let mut m = match job.read_manifest()? {
        Some(old) if !spec.restart => {
            if let Some(what) = mismatch(&old, &id, &spec.params) {
                return Err(JobError::Mismatch { dir: job.dir.clone(), what });
            }
            old
        }
        // A new job, a restart, or files left by a run killed before its manifest: start clean.
        _ => {
            job.wipe()?;
            Manifest { tool_version: env!("CARGO_PKG_VERSION").into(), input: id, params: spec.params.clone(), mesh: None, bbox: None, config: None, scales: Vec::new() }
        }
    };
    job.write_manifest(&m)?;
    if m.mesh.is_none() {
        let (info, _) = ingest::ingest(spec.input, &job.dir, &|d, t| report("ingest", d, t, "records"))?;
        m.mesh = Some(info);
        job.write_manifest(&m)?;
    }
    let mapped = MappedMesh::open(&job.dir).map_err(io_at(&job.dir))?;
    let mesh = mapped.view();
    if mesh.triangles.is_empty() {
        return Err(JobError::NoFaces { path: spec.input.to_owned() });
    }
    let bbox = match m.bbox {
        Some([lo, hi]) => (DVec3::from(lo), DVec3::from(hi)),
        None => {
            let b = mesh.bbox();
            m.bbox = Some([b.0.to_array(), b.1.to_array()]);
            b
        }
    };
    // The tile width is fixed when the job is created and kept on resume: it does not change
    // results, but the binning and the journal refer to it.
    let cfg = match &m.config {
        Some(c) => c.clone(),
        None => {
            let mut c = (spec.resolve)((bbox.1 - bbox.0).length()).map_err(|what| JobError::Parameter { what })?;
            (c.tile_cols, c.max_batch) = match spec.tile_cols {
                Some(t) => (t, 0),
                None => {
                    let size = budget::MeshSize { vertices: mesh.positions.len(), triangles: mesh.triangles.len(), bbox };
                    budget::plan_job(spec.memory, &size, &c, rayon::current_num_threads()).ok_or_else(|| JobError::Parameter {
                        what: format!("--memory {} MiB is too small for this mesh at r/h = {}: even 8-column tiles need more (see --plan)", spec.memory >> 20, c.voxels_per_radius),
                    })?
                }
            };
            c
        }
    };
    // Recorded before any binning, so that bins on disk always belong to the recorded plan.
    if m.config.is_none() {
        m.config = Some(cfg.clone());
        job.write_manifest(&m)?;
    }
    let mut plans = Vec::new();
    let mut bins = Vec::new();
    for (s, &r) in cfg.radii_world.iter().enumerate() {
        let sp = ScalePlan::new(bbox, r, &cfg);
        let b = job.binning(s, &sp.plan, mesh)?;
        report("bin", s as u64 + 1, cfg.radii_world.len() as u64, "scales");
        if m.scales.len() == s {
            m.scales.push(ScaleInfo { radius_world: r, h_world: sp.plan.frame.h, radius_used_vox: sp.radius_used_vox(), tiles: b.len() });
        }
        plans.push(sp);
        bins.push(b);
    }
    job.write_manifest(&m)?;
    let mut store = job.store(mesh.positions.len(), &cfg)?;
    let ne = cfg.estimators.len();
    drop(setup);

    let shard_lock = format!("shard-{}of{}.lock", spec.shard.k, spec.shard.n);
    let _shard = job.lock(&shard_lock, false, &format!("shard {}/{}", spec.shard.k, spec.shard.n))?;
    let done: HashSet<(usize, usize)> = job.journal()?.iter().map(|e| (e.0, e.1)).collect();
    let (file, path) = job.journal_file(spec.shard)?;
    let mut journal = Journal { file, path, pending: String::new(), last: std::time::Instant::now() };
    let total: usize = bins.iter().map(Binning::len).sum();
    let mut out = RunOutcome { tiles_total: total, vertices: mesh.positions.len(), ..Default::default() };
    let mut finished = done.len() as u64;
    for (s, (sp, b)) in plans.iter().zip(&bins).enumerate() {
        let todo: Vec<usize> = (0..b.len()).filter(|&k| spec.shard.owns(k) && !done.contains(&(s, k))).collect();
        report("tiles", finished, total as u64, "tiles");
        run_tiles(sp, mesh, b, &todo, &cfg, |t: TileResult| -> Result<(), JobError> {
            for (v, e, rec) in &t.recs {
                store.put(*v, s * ne + *e as usize, rec);
            }
            journal.pending.push_str(&format!("{s} {} {} {}\n", t.k, t.evaluated, t.unbalanced));
            if journal.last.elapsed() >= COMMIT_EVERY {
                journal.commit(&store, &job.dir)?;
            }
            finished += 1;
            out.tiles_run += 1;
            report("tiles", finished, total as u64, "tiles");
            Ok(())
        })?;
        journal.commit(&store, &job.dir)?;
    }
    out.complete = job.journal()?.len() == total;
    Ok(out)
}

/// Finished tiles are journalled in batches at most this far apart: one `msync` of the store
/// per batch instead of per tile (a store page holds records of many tiles when vertex ids are
/// not spatially ordered, and each `msync` would write it again).
const COMMIT_EVERY: std::time::Duration = std::time::Duration::from_secs(2);

/// This process's journal file and the lines of finished tiles not yet committed.
struct Journal {
    file: File,
    path: PathBuf,
    pending: String,
    last: std::time::Instant,
}

impl Journal {
    /// Flushes the store, then appends and syncs the pending lines: a journalled tile's records
    /// are on disk. A kill before this only costs the pending tiles being run again.
    fn commit(&mut self, store: &ResultStore, dir: &Path) -> Result<(), JobError> {
        self.last = std::time::Instant::now();
        if self.pending.is_empty() {
            return Ok(());
        }
        store.flush().map_err(io_at(&dir.join(STORE)))?;
        self.file.write_all(self.pending.as_bytes()).and_then(|_| self.file.sync_data()).map_err(io_at(&self.path))?;
        self.pending.clear();
        Ok(())
    }
}

/// Per-scale totals from the journal: (evaluated vertices, unbalanced columns).
pub fn totals(job: &JobDir, n_scales: usize) -> Result<Vec<(usize, usize)>, JobError> {
    let mut t = vec![(0, 0); n_scales];
    for (s, _, ev, ub) in job.journal()? {
        if s < n_scales {
            t[s].0 += ev;
            t[s].1 += ub;
        }
    }
    Ok(t)
}
