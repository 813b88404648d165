//! The job manifest `iicurv-job.toml`: the first file a job writes, which marks the directory as
//! a job directory and records everything the job is and has made.
//!
//! - the input's identity ([`InputId`]: path, size, mtime and an xxh3-128 hash of every byte);
//! - the parameters that change results, the tool version and the job format;
//! - every file and directory the job created ([`Manifest::files`], registered *before* it is
//!   created), which is exactly what `--restart` removes;
//! - once made, the ingested mesh's counts and the checksums of its files, the bounding box,
//!   the resolved configuration, and each scale's plan and binning checksums.
//!
//! The manifest is written under a temporary name and renamed; its first line is an xxh3
//! checksum of the rest, so a damaged manifest is recognised as such ([`ManifestError::Damaged`]).

use super::JobConfig;
use super::ingest::MeshInfo;
use super::params::Params;
use crate::mesh::MeshError;
use crate::store::Units;
use serde::{Deserialize, Serialize};
use std::io::{self, Read};
use std::path::{Path, PathBuf};

/// File name of the manifest.
pub const MANIFEST: &str = "iicurv-job.toml";
/// Version of the job directory layout; a directory of another version is refused.
pub const FORMAT: u32 = 1;

/// Why the manifest could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum ManifestError {
    /// Reading or writing it failed.
    #[error("{path}: {cause}")]
    Io {
        /// The manifest.
        path: PathBuf,
        /// The cause.
        cause: io::Error,
    },
    /// Its checksum does not match or it does not parse.
    #[error("{path} is damaged ({what}); rerun with --restart to discard the job")]
    Damaged {
        /// The manifest.
        path: PathBuf,
        /// What is wrong.
        what: String,
    },
}

/// The checksum of a file the job wrote: its size and xxh3-64.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct FileSum {
    /// Name relative to the job directory.
    pub name: String,
    /// Size in bytes.
    pub bytes: u64,
    /// xxh3-64 of the content, hex.
    pub xxh3: String,
}

/// Streams `f` through xxh3-64 in 1 MiB blocks.
pub fn hash_file(path: &Path) -> io::Result<(u64, u64)> {
    let mut f = std::fs::File::open(path)?;
    let mut h = xxhash_rust::xxh3::Xxh3::new();
    let mut buf = vec![0u8; 1 << 20];
    let mut n = 0u64;
    loop {
        let k = f.read(&mut buf)?;
        if k == 0 {
            break;
        }
        h.update(&buf[..k]);
        n += k as u64;
    }
    Ok((n, h.digest()))
}

impl FileSum {
    /// The checksum of `dir/name` as it is now.
    pub fn of(dir: &Path, name: &str) -> io::Result<FileSum> {
        let (bytes, h) = hash_file(&dir.join(name))?;
        Ok(FileSum { name: name.to_owned(), bytes, xxh3: format!("{h:016x}") })
    }

    /// Whether `dir/name` still has this checksum (false when it is missing or unreadable).
    pub fn matches(&self, dir: &Path) -> bool {
        FileSum::of(dir, &self.name).is_ok_and(|now| now == *self)
    }
}

/// Identity of an input file: enough to notice any change between runs.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct InputId {
    /// Canonical path.
    pub path: PathBuf,
    /// Size in bytes.
    pub size: u64,
    /// Modification time: seconds and nanoseconds since the epoch.
    pub mtime: [u64; 2],
    /// xxh3-128 of every byte, hex.
    pub xxh3_128: String,
}

impl InputId {
    /// The identity of `path` now: one pass over every byte.
    pub fn of(path: &Path) -> Result<InputId, MeshError> {
        let io = |cause| MeshError::Io { path: path.to_owned(), cause };
        let mut f = crate::mesh::open_input(path)?;
        let md = f.metadata().map_err(io)?;
        let mtime = md
            .modified()
            .ok()
            .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok())
            .map_or([0, 0], |d| [d.as_secs(), d.subsec_nanos() as u64]);
        let mut h = xxhash_rust::xxh3::Xxh3::new();
        let mut buf = vec![0u8; 1 << 20];
        loop {
            let k = f.read(&mut buf).map_err(io)?;
            if k == 0 {
                break;
            }
            h.update(&buf[..k]);
        }
        let path = std::fs::canonicalize(path).unwrap_or_else(|_| path.to_owned());
        Ok(InputId { path, size: md.len(), mtime, xxh3_128: format!("{:032x}", h.digest128()) })
    }
}

/// One scale's plan, recorded once its binning exists.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ScaleInfo {
    /// Kernel radius, world units.
    pub radius_world: f64,
    /// Grid step, world units.
    pub h_world: f64,
    /// Radius the estimator uses, grid units.
    pub radius_used_vox: f64,
    /// Live tiles.
    pub tiles: usize,
    /// Checksums of the binning's files.
    pub bins: Vec<FileSum>,
}

/// The ingested mesh: counts and the checksums of its files.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MeshRecord {
    /// Counts from the ingest.
    pub info: MeshInfo,
    /// Checksums of `positions.f64`, `triangles.u32`, `polygons.u32`.
    pub files: Vec<FileSum>,
}

/// The manifest (see the module doc).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// Job directory layout version ([`FORMAT`]).
    pub format: u32,
    /// The iicurv version that made the job.
    pub tool_version: String,
    /// Every file and directory the job created (names relative to the directory).
    pub files: Vec<String>,
    /// The input.
    pub input: InputId,
    /// The parameters.
    pub params: Params,
    /// The tile width asked for (none: chosen from the memory budget).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tile_columns: Option<i64>,
    /// The ingested mesh, once ingested.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mesh: Option<MeshRecord>,
    /// Bounding box of the referenced vertices, world units.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bbox: Option<[[f64; 3]; 2]>,
    /// The units records are stored in.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub units: Option<Units>,
    /// The surface's topology, which decides how the solid is read.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub topology: Option<crate::mesh::topology::Topology>,
    /// The faces' orientation (+1 outward, −1 inward), voted once for the whole mesh.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub orientation: Option<i8>,
    /// The faces turned to agree with the rest when the orientation was decided, in the
    /// ingested triangles (the output keeps the input's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub turned: Option<crate::occupancy::orientation::Turned>,
    /// The resolved configuration, fixed when the job is planned.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub config: Option<JobConfig>,
    /// Each binned scale.
    #[serde(default)]
    pub scales: Vec<ScaleInfo>,
}

impl Manifest {
    /// The scanner's viewpoint ([`Params::viewpoint_over`] the input's `camera` element).
    pub fn viewpoint(&self) -> Option<([f64; 3], bool)> {
        self.params.viewpoint_over(self.mesh.as_ref().and_then(|r| r.info.viewpoint))
    }

    /// The manifest of `dir`: `None` when there is none.
    pub fn read(dir: &Path) -> Result<Option<Manifest>, ManifestError> {
        let path = dir.join(MANIFEST);
        let text = match std::fs::read(&path) {
            Ok(t) => t,
            Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(None),
            Err(cause) => return Err(ManifestError::Io { path, cause }),
        };
        let damaged = |what: String| ManifestError::Damaged { path: path.clone(), what };
        let text = String::from_utf8(text).map_err(|_| damaged("not text".into()))?;
        let (first, body) = text.split_once('\n').ok_or_else(|| damaged("no checksum line".into()))?;
        let want = first.strip_prefix("# xxh3 ").ok_or_else(|| damaged("no checksum line".into()))?;
        if want != format!("{:016x}", xxhash_rust::xxh3::xxh3_64(body.as_bytes())) {
            return Err(damaged("checksum mismatch".into()));
        }
        let m: Manifest = toml::from_str(body).map_err(|e| damaged(e.to_string()))?;
        Ok(Some(m))
    }

    /// Writes the manifest into `dir` (temporary name, then rename).
    pub fn write(&self, dir: &Path) -> Result<(), ManifestError> {
        let path = dir.join(MANIFEST);
        let body = format!(
            "# iicurv job directory: made and used by iicurv; do not edit (rerun with --restart to discard it)\n{}",
            toml::to_string(self).expect("the manifest serializes")
        );
        let text = format!("# xxh3 {:016x}\n{body}", xxhash_rust::xxh3::xxh3_64(body.as_bytes()));
        // A name of this process's own: processes creating one job at once each rename theirs.
        static N: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
        let tmp = dir.join(format!("{MANIFEST}.tmp-{}-{}", std::process::id(), N.fetch_add(1, std::sync::atomic::Ordering::Relaxed)));
        let io = |cause| ManifestError::Io { path: path.clone(), cause };
        (|| {
            use std::io::Write;
            let mut f = std::fs::File::create(&tmp)?;
            f.write_all(text.as_bytes())?;
            f.sync_all()?;
            std::fs::rename(&tmp, &path)
        })()
        .map_err(|e| {
            let _ = std::fs::remove_file(&tmp);
            io(e)
        })
    }

    /// Records that the job is about to create `name` (a no-op when it already has).
    pub fn register(&mut self, name: &str) -> bool {
        if self.files.iter().any(|f| f == name) {
            return false;
        }
        self.files.push(name.to_owned());
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::job::params::Radius;

    fn sample() -> Manifest {
        Manifest {
            format: FORMAT,
            tool_version: "0.1.0".into(),
            files: vec![MANIFEST.into(), "job.lock".into()],
            input: InputId { path: "/a/b.ply".into(), size: 12, mtime: [1, 2], xxh3_128: "00".repeat(16) },
            params: Params::new(&[Radius::World(0.1), Radius::Diag(0.02)]),
            tile_columns: None,
            mesh: None,
            bbox: Some([[-1.0, -0.123_456_789_012_345_68, 1e-300], [1.0, 2.0 / 3.0, 1e300]]),
            units: Some(Units { exp: -3 }),
            topology: None,
            orientation: None,
            turned: None,
            config: None,
            scales: vec![],
        }
    }

    #[test]
    fn round_trips_exactly_and_detects_damage() {
        let d = tempfile::tempdir().unwrap();
        let m = sample();
        m.write(d.path()).unwrap();
        assert_eq!(Manifest::read(d.path()).unwrap(), Some(m));
        let p = d.path().join(MANIFEST);
        let mut bytes = std::fs::read(&p).unwrap();
        let n = bytes.len();
        bytes[n - 5] ^= 1;
        std::fs::write(&p, &bytes).unwrap();
        assert!(matches!(Manifest::read(d.path()), Err(ManifestError::Damaged { .. })));
        std::fs::remove_file(&p).unwrap();
        assert_eq!(Manifest::read(d.path()).unwrap(), None);
    }

    #[test]
    fn inputs_must_be_regular_files() {
        let d = tempfile::tempdir().unwrap();
        assert!(matches!(InputId::of(d.path()), Err(MeshError::NotRegular { kind: "directory", .. })));
        let fifo = d.path().join("fifo");
        let c = std::ffi::CString::new(fifo.to_str().unwrap()).unwrap();
        // SAFETY: a valid NUL-terminated path.
        assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
        assert!(matches!(InputId::of(&fifo), Err(MeshError::NotRegular { kind: "FIFO", .. })), "a FIFO is refused without blocking");
        let f = d.path().join("m.ply");
        std::fs::write(&f, b"ply\n").unwrap();
        let a = InputId::of(&f).unwrap();
        // Same size and mtime, one byte changed: another identity.
        let mtime = std::fs::metadata(&f).unwrap().modified().unwrap();
        std::fs::write(&f, b"plz\n").unwrap();
        std::fs::File::options().write(true).open(&f).unwrap().set_modified(mtime).unwrap();
        let b = InputId::of(&f).unwrap();
        assert_eq!((a.size, a.mtime), (b.size, b.mtime));
        assert_ne!(a, b);
    }
}
