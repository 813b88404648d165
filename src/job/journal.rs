//! The journal of a shard: one line per finished tile, appended after the tile's block is synced
//! into the shard's store file (`job::store`).
//!
//! A line is `t <scale> <tile> <offset> <len> <block xxh3> <evaluated> <counts…> <line xxh3>`:
//! where the block is in the store file (offset and length in `f32` values), its checksum, the
//! tile's counts (`TileCounts::to_array`), and a checksum of the line itself. Only complete lines whose checksum matches
//! count; a line that does not (a torn write, a flipped byte, a line typed by hand) is ignored
//! and counted. Before a process appends, it cuts a torn last line off (it holds the shard's
//! lock, so it is the journal's only writer), so an append never glues onto a partial line.

use super::TileCounts;
use std::fs::{File, OpenOptions};
use std::io::{self, Read, Seek, Write};
use std::path::{Path, PathBuf};

/// One finished tile.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Entry {
    /// Scale index.
    pub scale: usize,
    /// Index of the tile among the scale's live tiles.
    pub tile: usize,
    /// Where its block starts in the shard's store file, in `f32` values.
    pub offset: u64,
    /// The block's length in `f32` values.
    pub len: u64,
    /// xxh3-64 of the block's bytes.
    pub hash: u64,
    /// Vertices that got a value from the first estimator.
    pub evaluated: usize,
    /// What the tile found wrong with the surface.
    pub counts: TileCounts,
}

impl Entry {
    fn line(&self) -> String {
        let c = self.counts.to_array().map(|x| x.to_string()).join(" ");
        let body = format!("t {} {} {} {} {:016x} {} {c}", self.scale, self.tile, self.offset, self.len, self.hash, self.evaluated);
        format!("{body} {:016x}\n", xxhash_rust::xxh3::xxh3_64(body.as_bytes()))
    }

    fn parse(line: &str) -> Option<Entry> {
        let (body, sum) = line.rsplit_once(' ')?;
        if u64::from_str_radix(sum, 16).ok()? != xxhash_rust::xxh3::xxh3_64(body.as_bytes()) {
            return None;
        }
        let w: Vec<&str> = body.split(' ').collect();
        let [tag, s, k, o, l, h, ev, ref c @ ..] = w[..] else { return None };
        let mut n = [0usize; 4];
        (tag == "t" && c.len() == n.len()).then_some(())?;
        for (x, t) in n.iter_mut().zip(c) {
            *x = t.parse().ok()?;
        }
        let counts = TileCounts::from_array(n);
        Some(Entry {
            scale: s.parse().ok()?,
            tile: k.parse().ok()?,
            offset: o.parse().ok()?,
            len: l.parse().ok()?,
            hash: u64::from_str_radix(h, 16).ok()?,
            evaluated: ev.parse().ok()?,
            counts,
        })
    }
}

/// A journal as read: its valid entries in file order, and what was not valid.
#[derive(Debug, Default)]
pub struct Contents {
    /// Valid entries, in file order.
    pub entries: Vec<Entry>,
    /// Complete lines that were not valid.
    pub bad_lines: usize,
    /// Bytes up to the end of the last complete line.
    pub complete_len: u64,
}

/// Reads the journal at `path` (empty when it does not exist).
pub fn read(path: &Path) -> io::Result<Contents> {
    let mut bytes = Vec::new();
    match File::open(path) {
        Ok(mut f) => {
            f.read_to_end(&mut bytes)?;
        }
        Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(Contents::default()),
        Err(e) => return Err(e),
    }
    let complete = bytes.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
    let mut out = Contents { complete_len: complete as u64, ..Default::default() };
    for line in bytes[..complete].split(|&b| b == b'\n').filter(|l| !l.is_empty()) {
        match std::str::from_utf8(line).ok().and_then(Entry::parse) {
            Some(e) => out.entries.push(e),
            None => out.bad_lines += 1,
        }
    }
    Ok(out)
}

/// The appending side of one shard's journal.
pub struct Writer {
    file: File,
    path: PathBuf,
    pending: String,
}

impl Writer {
    /// Opens `path` for appending, first cutting off a torn last line. The caller holds the
    /// shard's lock.
    pub fn open(path: &Path) -> io::Result<Writer> {
        let complete = read(path)?.complete_len;
        let mut file = OpenOptions::new().create(true).read(true).write(true).truncate(false).open(path)?;
        if file.metadata()?.len() != complete {
            file.set_len(complete)?;
            file.sync_data()?;
        }
        file.seek(io::SeekFrom::End(0))?;
        Ok(Writer { file, path: path.to_owned(), pending: String::new() })
    }

    /// Queues a finished tile's line.
    pub fn push(&mut self, e: &Entry) {
        self.pending.push_str(&e.line());
    }

    /// Appends and syncs the queued lines. The caller syncs the store first, so that a
    /// journalled block is on disk.
    pub fn commit(&mut self) -> io::Result<()> {
        if self.pending.is_empty() {
            return Ok(());
        }
        self.file.write_all(self.pending.as_bytes())?;
        self.file.sync_data()?;
        self.pending.clear();
        Ok(())
    }

    /// The journal's path.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn entry(k: usize) -> Entry {
        Entry {
            scale: 1,
            tile: k,
            offset: 44 * k as u64,
            len: 44,
            hash: 0xdead_beef_0000 + k as u64,
            evaluated: 88,
            counts: TileCounts { overlapping: k, duplicate_faces: 1, ..Default::default() },
        }
    }

    #[test]
    fn torn_and_forged_lines_are_ignored_and_appends_never_glue() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("journal-1of1.log");
        let mut w = Writer::open(&p).unwrap();
        w.push(&entry(0));
        w.push(&entry(1));
        w.commit().unwrap();
        drop(w);
        // A forged line, a flipped digit, and a torn last line.
        let mut text = std::fs::read_to_string(&p).unwrap();
        text.push_str("0 5 100 0\n");
        let good = entry(2).line();
        text.push_str(&good.replacen(" 88 ", " 89 ", 1));
        text.push_str(&entry(3).line()[..20]);
        std::fs::write(&p, &text).unwrap();
        let r = read(&p).unwrap();
        assert_eq!(r.entries, vec![entry(0), entry(1)]);
        assert_eq!(r.bad_lines, 2);
        let mut w = Writer::open(&p).unwrap();
        w.push(&entry(4));
        w.commit().unwrap();
        let r = read(&p).unwrap();
        assert_eq!(r.entries, vec![entry(0), entry(1), entry(4)], "the torn line was cut off, not glued to");
    }
}
