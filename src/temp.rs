//! Temporary files and directories that never outlive the process that made them.
//!
//! - [`TempPath`] is a guard: the path is removed when it drops, on every error path and while a
//!   panic unwinds, unless [`TempPath::persist`] renamed it into place.
//! - Every live temporary is also in a process-wide registry, so that a signal handler (the
//!   binary installs one for SIGINT, SIGTERM and SIGHUP) can remove them all with
//!   [`remove_all`] before it exits.
//! - After a SIGKILL nothing runs: [`remove_stale`] (called by the next run writing to the
//!   same directory) removes the temporaries whose owner is gone. A temporary is owned while an
//!   advisory lock on it is held (the file itself, or a directory's `job.lock`), which also
//!   holds across the nodes of a cluster file system, where process ids mean nothing.
//!
//! Names: `.<target>.iicurv-tmp-<pid>-<n>` for files and `.<target>.iicurv-job-<pid>-<n>` for
//! directories, next to the target; nothing else is ever removed.

use std::fs::{File, OpenOptions};
use std::io;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};

const FILE_TAG: &str = ".iicurv-tmp-";
const DIR_TAG: &str = ".iicurv-job-";

/// Live temporaries of this process.
static LIVE: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());
static COUNTER: AtomicU64 = AtomicU64::new(0);

fn register(p: &Path) {
    LIVE.lock().unwrap_or_else(|e| e.into_inner()).push(p.to_owned());
}

fn unregister(p: &Path) {
    let mut live = LIVE.lock().unwrap_or_else(|e| e.into_inner());
    if let Some(i) = live.iter().position(|x| x == p) {
        live.swap_remove(i);
    }
}

fn remove(p: &Path) {
    match std::fs::symlink_metadata(p) {
        Ok(m) if m.is_dir() => {
            // Workers may still be writing into it (a signal arrived): retry a few times.
            for _ in 0..5 {
                if std::fs::remove_dir_all(p).is_ok() || !p.exists() {
                    break;
                }
            }
        }
        Ok(_) => {
            let _ = std::fs::remove_file(p);
        }
        Err(_) => {}
    }
}

/// Removes every live temporary of this process (for a signal handler that is about to exit).
pub fn remove_all() {
    remove_live(|_| true);
}

/// Removes the live temporaries of this process that `which` selects.
fn remove_live(which: impl Fn(&Path) -> bool) {
    let picked: Vec<PathBuf> = {
        let mut live = LIVE.lock().unwrap_or_else(|e| e.into_inner());
        let (picked, kept) = std::mem::take(&mut *live).into_iter().partition(|p| which(p));
        *live = kept;
        picked
    };
    for p in picked {
        remove(&p);
    }
}

/// A temporary path next to a target, removed on drop unless persisted.
#[derive(Debug)]
pub struct TempPath {
    path: PathBuf,
    /// Held while the temporary is live (for a file, its own handle).
    lock: Option<File>,
}

/// `.<name>.<tag><pid>-<n>` next to `target`.
fn sibling(target: &Path, tag: &str) -> io::Result<PathBuf> {
    let name = target.file_name().ok_or_else(|| io::Error::other(format!("{}: the path has no file name", target.display())))?;
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    Ok(crate::output::dir_of(target).join(format!(".{}{tag}{}-{n}", name.to_string_lossy(), std::process::id())))
}

impl TempPath {
    /// Creates a new temporary file next to `target`, locked, and returns it with a handle open
    /// for writing.
    pub fn file_for(target: &Path) -> io::Result<(TempPath, File)> {
        loop {
            let path = sibling(target, FILE_TAG)?;
            match OpenOptions::new().write(true).create_new(true).open(&path) {
                Ok(f) => {
                    register(&path);
                    let guard = TempPath { path, lock: f.try_clone().ok() };
                    if let Some(l) = &guard.lock {
                        let _ = l.try_lock();
                    }
                    return Ok((guard, f));
                }
                Err(e) if e.kind() == io::ErrorKind::AlreadyExists => continue,
                Err(e) => return Err(e),
            }
        }
    }

    /// Creates a new empty temporary directory next to `target` (its owner is whoever holds
    /// the shared lock on its `job.lock`, see the module doc).
    pub fn dir_for(target: &Path) -> io::Result<TempPath> {
        loop {
            let path = sibling(target, DIR_TAG)?;
            match std::fs::create_dir(&path) {
                Ok(()) => {
                    register(&path);
                    return Ok(TempPath { path, lock: None });
                }
                Err(e) if e.kind() == io::ErrorKind::AlreadyExists => continue,
                Err(e) => return Err(e),
            }
        }
    }

    /// The temporary path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Renames the temporary onto `to` and stops guarding it.
    pub fn persist(mut self, to: &Path) -> io::Result<()> {
        std::fs::rename(&self.path, to)?;
        unregister(&self.path);
        self.lock = None;
        self.path = PathBuf::new();
        Ok(())
    }
}

impl Drop for TempPath {
    fn drop(&mut self) {
        if self.path.as_os_str().is_empty() {
            return;
        }
        self.lock = None;
        remove(&self.path);
        unregister(&self.path);
    }
}

/// Removes, from directory `dir`, the temporaries of iicurv processes that are gone: files
/// named `.*.iicurv-tmp-*` that nobody holds locked, and directories `.*.iicurv-job-*` whose
/// `job.lock` nobody holds (or, without one, older than a minute). Returns how many it removed.
pub fn remove_stale(dir: &Path) -> usize {
    let Ok(entries) = std::fs::read_dir(dir) else { return 0 };
    let mut removed = 0;
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        if !name.starts_with('.') {
            continue;
        }
        let p = e.path();
        let Ok(md) = std::fs::symlink_metadata(&p) else { continue };
        let stale = if name.contains(FILE_TAG) && md.is_file() {
            File::open(&p).is_ok_and(|f| f.try_lock().is_ok())
        } else if name.contains(DIR_TAG) && md.is_dir() {
            match File::open(p.join("job.lock")) {
                Ok(f) => f.try_lock().is_ok(),
                Err(_) => md.modified().ok().and_then(|t| t.elapsed().ok()).is_some_and(|age| age.as_secs() > 60),
            }
        } else {
            false
        };
        if stale {
            remove(&p);
            removed += 1;
        }
    }
    removed
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn guards_remove_their_paths_unless_persisted() {
        let d = tempfile::tempdir().unwrap();
        let target = d.path().join("out.ply");
        let (t, _) = TempPath::file_for(&target).unwrap();
        let p = t.path().to_owned();
        assert!(p.exists() && p.file_name().unwrap().to_string_lossy().starts_with(".out.ply.iicurv-tmp-"));
        drop(t);
        assert!(!p.exists());
        let (t, _) = TempPath::file_for(&target).unwrap();
        t.persist(&target).unwrap();
        assert!(target.exists());
        let dir = TempPath::dir_for(&target).unwrap();
        std::fs::write(dir.path().join("x"), b"1").unwrap();
        let dp = dir.path().to_owned();
        // Only this test's: other tests of this process have live temporaries too.
        remove_live(|p| p.starts_with(d.path()));
        assert!(!dp.exists(), "remove_all removes live temporaries");
        drop(dir);
        assert_eq!(std::fs::read_dir(d.path()).unwrap().count(), 1);
    }

    #[test]
    fn stale_temporaries_are_removed_live_ones_kept() {
        let d = tempfile::tempdir().unwrap();
        let target = d.path().join("o.ply");
        let (live, _f) = TempPath::file_for(&target).unwrap();
        // A file left by a killed process: same pattern, nobody holds its lock.
        let dead = d.path().join(".o.ply.iicurv-tmp-999999-0");
        std::fs::write(&dead, b"partial").unwrap();
        let dead_dir = d.path().join(".o.ply.iicurv-job-999999-0");
        std::fs::create_dir(&dead_dir).unwrap();
        std::fs::write(dead_dir.join("job.lock"), b"").unwrap();
        let user = d.path().join(".o.ply.notes");
        std::fs::write(&user, b"mine").unwrap();
        assert_eq!(remove_stale(d.path()), 2);
        assert!(live.path().exists() && user.exists() && !dead.exists() && !dead_dir.exists());
    }
}
