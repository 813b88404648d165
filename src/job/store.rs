//! The records of a job: per-shard store files written by appending, and the verified view of
//! all of them that output and curves read ([`JobRecords`]).
//!
//! Each shard process appends the block of every tile it finishes (the tile's owned vertices in
//! the binning's order, one record per estimator: `tile::TileResult::block`) to its own file
//! `store-<K>of<N>.f32`, syncs it, and then journals the block's place and checksum
//! (`journal`). No two processes ever write the same file, so shards on different nodes of a
//! cluster file system cannot overwrite each other's pages, and a full disk is an error on a
//! write, never a SIGBUS on a mapped page.
//!
//! Reading: for each tile of each scale, the first journalled block (over the shards' journals
//! in name order) whose bytes match its checksum is used; a tile with none is damaged or missing
//! and is recomputed before anything is read ([`super::dir::Job::records`]).

use super::JobConfig;
use super::journal::Entry;
use crate::brick::{Alloc, Binning, Buf};
use crate::estimate::Estimator;
use crate::store::{RECORD, Records, Units};
use glam::DVec3;
use std::fs::{File, OpenOptions};
use std::io::{self, Seek, Write};
use std::path::Path;

/// xxh3-64 of a block's bytes.
pub fn block_hash(block: &[f32]) -> u64 {
    xxhash_rust::xxh3::xxh3_64(bytemuck::cast_slice(block))
}

/// The appending side of one shard's store file.
pub struct ShardStore {
    file: io::BufWriter<File>,
    /// Length of the file in `f32` values.
    len: u64,
}

impl ShardStore {
    /// Opens `path` for appending after `keep` values (the end of the last journalled block):
    /// anything beyond was written by a run killed before journalling it and is cut off. The
    /// caller holds the shard's lock.
    pub fn open(path: &Path, keep: u64) -> io::Result<ShardStore> {
        let mut f = OpenOptions::new().create(true).read(true).write(true).truncate(false).open(path)?;
        let have = f.metadata()?.len() / 4;
        if have > keep {
            f.set_len(4 * keep)?;
        }
        let len = have.min(keep);
        f.seek(io::SeekFrom::Start(4 * len))?;
        Ok(ShardStore { file: io::BufWriter::with_capacity(1 << 20, f), len })
    }

    /// Appends `block`, returning its offset in `f32` values.
    pub fn append(&mut self, block: &[f32]) -> io::Result<u64> {
        let at = self.len;
        self.file.write_all(bytemuck::cast_slice(block))?;
        self.len += block.len() as u64;
        Ok(at)
    }

    /// Writes the appended blocks through to the disk.
    pub fn sync(&mut self) -> io::Result<()> {
        self.file.flush()?;
        self.file.get_ref().sync_data()
    }
}

/// A store file mapped read-only (or absent: deleted, or never written).
struct Mapped(Option<memmap2::Mmap>);

impl Mapped {
    fn open(path: &Path) -> io::Result<Mapped> {
        let f = match File::open(path) {
            Ok(f) => f,
            Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(Mapped(None)),
            Err(e) => return Err(e),
        };
        if f.metadata()?.len() == 0 {
            return Ok(Mapped(None));
        }
        // SAFETY: store files are only appended to by the shard that owns them, never truncated
        // below a journalled block while mapped, and read here only within the file's length at
        // mapping time (checked by `block`).
        Ok(Mapped(Some(unsafe { memmap2::Mmap::map(&f)? })))
    }

    /// The block at `offset`, `len` values, when it lies inside the file.
    fn block(&self, offset: u64, len: u64) -> Option<&[f32]> {
        let m = self.0.as_ref()?;
        let all: &[f32] = bytemuck::try_cast_slice(&m[..m.len() / 4 * 4]).ok()?;
        let end = offset.checked_add(len)?;
        all.get(usize::try_from(offset).ok()?..usize::try_from(end).ok()?)
    }
}

/// Where the block of one tile is: the store and the entry.
#[derive(Clone, Copy)]
struct Located {
    store: usize,
    offset: u64,
}

/// The verified records of a job (see the module doc): a [`Records`] over the shard stores.
pub struct JobRecords {
    stores: Vec<Mapped>,
    /// Per scale, per live tile: where its block is.
    blocks: Vec<Vec<Option<Located>>>,
    bins: Vec<Binning>,
    estimators: Vec<Estimator>,
    units: Units,
    n_vertices: usize,
    /// The chosen entry of every (scale, tile), for the run's totals.
    pub entries: Vec<Vec<Option<Entry>>>,
    /// Per slot, the records of a derived one ([`super::derive`]), one per vertex, in place of
    /// the tile stage's; empty without derived slots.
    derived: Vec<Option<Buf>>,
}

impl JobRecords {
    /// Opens the store files `stores` (names in the job directory `dir`, with their journals'
    /// entries) and picks, for each tile of each scale of `bins`, the first entry whose block
    /// is in its file and matches its checksum. Blocks are checked in parallel.
    pub fn open(
        dir: &Path,
        stores: &[(String, Vec<Entry>)],
        bins: Vec<Binning>,
        estimators: &[Estimator],
        units: Units,
        n_vertices: usize,
    ) -> io::Result<JobRecords> {
        use rayon::prelude::*;
        let mapped: Vec<Mapped> = stores.iter().map(|(name, _)| Mapped::open(&dir.join(name))).collect::<io::Result<_>>()?;
        let ne = estimators.len();
        let mut blocks: Vec<Vec<Option<Located>>> = bins.iter().map(|b| vec![None; b.len()]).collect();
        let mut entries: Vec<Vec<Option<Entry>>> = bins.iter().map(|b| vec![None; b.len()]).collect();
        for (si, (_, es)) in stores.iter().enumerate() {
            let ok: Vec<bool> = es
                .par_iter()
                .map(|e| {
                    let Some(b) = bins.get(e.scale) else { return false };
                    let want = (e.tile < b.len()).then(|| (b.vertices(e.tile).len() * ne * RECORD) as u64);
                    want == Some(e.len) && mapped[si].block(e.offset, e.len).is_some_and(|blk| block_hash(blk) == e.hash)
                })
                .collect();
            for (e, ok) in es.iter().zip(ok) {
                if ok && blocks[e.scale][e.tile].is_none() {
                    blocks[e.scale][e.tile] = Some(Located { store: si, offset: e.offset });
                    entries[e.scale][e.tile] = Some(*e);
                }
            }
        }
        Ok(JobRecords { stores: mapped, blocks, bins, estimators: estimators.to_vec(), units, n_vertices, entries, derived: Vec::new() })
    }

    /// Computes the records of the derived slots of `cfg` into buffers from `alloc` (named
    /// `derived-<slot>`), which then stand in for the tile stage's records of those slots.
    pub fn derive(&mut self, positions: &[DVec3], cfg: &JobConfig, alloc: Alloc) -> io::Result<()> {
        for (slot, r) in super::derived_slots(cfg) {
            let mut buf = alloc(&format!("derived-{slot}"), self.n_vertices * RECORD * 4)?;
            super::derive(positions, self, slot, r, bytemuck::cast_slice_mut(buf.typed_mut::<f32>()));
            self.derived.resize_with(self.derived.len().max(slot + 1), || None);
            self.derived[slot] = Some(buf);
        }
        Ok(())
    }

    /// The (scale, tile) pairs without a verified block.
    pub fn missing(&self) -> Vec<(usize, usize)> {
        self.blocks
            .iter()
            .enumerate()
            .flat_map(|(s, b)| b.iter().enumerate().filter(|(_, l)| l.is_none()).map(move |(k, _)| (s, k)))
            .collect()
    }
}

const NAN_RECORD: [f32; RECORD] = [f32::NAN; RECORD];

impl Records for JobRecords {
    fn vertex_count(&self) -> usize {
        self.n_vertices
    }
    fn estimators(&self) -> &[Estimator] {
        &self.estimators
    }
    fn slot_count(&self) -> usize {
        self.bins.len() * self.estimators.len()
    }
    fn units(&self) -> Units {
        self.units
    }
    fn stored(&self, v: usize, s: usize) -> &[f32] {
        if let Some(b) = self.derived.get(s).and_then(Option::as_ref) {
            return &b.typed::<f32>().expect("whole records")[v * RECORD..][..RECORD];
        }
        let ne = self.estimators.len();
        let (scale, e) = (s / ne, s % ne);
        let Some((k, rank)) = self.bins[scale].locate(v) else { return &NAN_RECORD };
        let Some(at) = self.blocks[scale][k] else { return &NAN_RECORD };
        let o = at.offset + ((rank * ne + e) * RECORD) as u64;
        self.stores[at.store].block(o, RECORD as u64).unwrap_or(&NAN_RECORD)
    }
}
