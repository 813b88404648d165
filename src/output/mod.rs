//! The last stage: writing results. [`OutputFile`] checks the path before any work and writes
//! through a temporary sibling that is renamed over the target only when complete; [`ply`],
//! [`csv`] and [`curves`] are the writers, [`view`] the standard properties viewers read, [`keep`]
//! the input properties carried along, [`render`] the PNG preview.
//!
//! An output path is refused when its directory does not exist (it is never created), when it
//! is a directory, or when it is the input itself. A symbolic link is written through: the
//! file it points to is replaced and the link is kept. The path `-` is standard output; a path
//! ending in `.zst` is written zstd-compressed.
//! [`Format::of_path`] tells a format from a file name.

pub mod csv;
pub mod curves;
pub mod keep;
pub mod ply;
pub mod render;
pub mod view;

use crate::mesh::ply_read::Scalar;
use crate::temp::TempPath;
use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};

/// Output formats of per-vertex results.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Format {
    /// PLY with the mesh and the values as vertex properties.
    #[default]
    Ply,
    /// A CSV table `vertex,x,y,z,<values>`.
    Csv,
}

impl Format {
    /// The format a file name asks for: `.ply` or `.csv` (any case, also under `.zst`), CSV for
    /// `-` (standard output); `None` for any other name.
    pub fn of_path(path: &Path) -> Option<Format> {
        if path == Path::new("-") {
            return Some(Format::Csv);
        }
        match extension(path)?.as_str() {
            "ply" => Some(Format::Ply),
            "csv" => Some(Format::Csv),
            _ => None,
        }
    }
}

/// The extension of `path` in lower case, under a `.zst` one.
pub fn extension(path: &Path) -> Option<String> {
    if is_zst(path) {
        return extension(Path::new(path.file_stem()?));
    }
    Some(path.extension()?.to_str()?.to_ascii_lowercase())
}

/// Why an output could not be written. Each names the path.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// The directory the output would go in does not exist.
    #[error("{path}: the output directory {dir} does not exist")]
    NoDirectory {
        /// The output path.
        path: PathBuf,
        /// Its directory.
        dir: PathBuf,
    },
    /// The output path is a directory.
    #[error("{path}: the output path is a directory; give a file name")]
    IsDirectory {
        /// The output path.
        path: PathBuf,
    },
    /// The output would replace the input.
    #[error("{path}: the output would replace the input {input}; choose another output name")]
    IsInput {
        /// The output path.
        path: PathBuf,
        /// The input it is the same file as.
        input: PathBuf,
    },
    /// Creating or writing the file failed.
    #[error("writing {path}: {cause}")]
    Io {
        /// The output path.
        path: PathBuf,
        /// The cause.
        cause: io::Error,
    },
}

/// Whether `path` ends in `.zst` (any case): its output is written zstd-compressed.
pub fn is_zst(path: &Path) -> bool {
    path.extension().and_then(|e| e.to_str()).is_some_and(|e| e.eq_ignore_ascii_case("zst"))
}

/// The directory a file path is in (`.` for a bare file name).
pub fn dir_of(path: &Path) -> &Path {
    path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."))
}

/// The file a path names, following symbolic links (also dangling ones) up to 40 levels.
fn resolve_links(path: &Path) -> PathBuf {
    let mut p = path.to_owned();
    for _ in 0..40 {
        match std::fs::read_link(&p) {
            Ok(t) => p = if t.is_absolute() { t } else { dir_of(&p).join(t) },
            Err(_) => break,
        }
    }
    p
}

/// Whether `a` and `b` are the same existing file.
fn same_file(a: &Path, b: &Path) -> bool {
    use std::os::unix::fs::MetadataExt;
    match (std::fs::metadata(a), std::fs::metadata(b)) {
        (Ok(x), Ok(y)) => x.dev() == y.dev() && x.ino() == y.ino(),
        _ => false,
    }
}

/// An output being written: the target (symbolic links resolved) and its temporary, or
/// standard output.
#[derive(Debug)]
pub struct OutputFile {
    path: PathBuf,
    file: Option<(PathBuf, TempPath, File)>,
}

impl OutputFile {
    /// Checks `path` and creates its temporary, so that an unusable output is found before any
    /// work; `inputs` are files it must not replace. Removes stale temporaries of killed runs
    /// from the directory.
    pub fn create(path: &Path, inputs: &[&Path]) -> Result<OutputFile, OutputError> {
        if path == Path::new("-") {
            return Ok(OutputFile { path: path.to_owned(), file: None });
        }
        let target = resolve_links(path);
        let dir = dir_of(&target);
        if !dir.is_dir() {
            return Err(OutputError::NoDirectory { path: path.to_owned(), dir: dir.to_owned() });
        }
        if target.is_dir() {
            return Err(OutputError::IsDirectory { path: path.to_owned() });
        }
        if let Some(input) = inputs.iter().find(|i| same_file(i, &target)) {
            return Err(OutputError::IsInput { path: path.to_owned(), input: input.to_path_buf() });
        }
        crate::temp::remove_stale(dir);
        let (temp, file) = TempPath::file_for(&target).map_err(|cause| OutputError::Io { path: path.to_owned(), cause })?;
        Ok(OutputFile { path: path.to_owned(), file: Some((target, temp, file)) })
    }

    /// The path as given.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Writes the content through `f`, syncs it and renames it over the target (or writes it to
    /// standard output).
    pub fn write(self, f: impl FnOnce(&mut dyn Write) -> io::Result<()>) -> Result<(), OutputError> {
        let OutputFile { path, file } = self;
        let io = |cause| OutputError::Io { path: path.clone(), cause };
        let Some((target, temp, file)) = file else {
            // A reader that stops early (`| head`) closes the pipe: the output ends there.
            let mut w = BufWriter::with_capacity(1 << 20, io::stdout().lock());
            return match f(&mut w).and_then(|_| w.flush()) {
                Err(e) if e.kind() == io::ErrorKind::BrokenPipe => Ok(()),
                r => r.map_err(io),
            };
        };
        let mut w = BufWriter::with_capacity(1 << 20, file);
        if is_zst(&target) {
            let mut z = zstd::Encoder::new(&mut w, 3).map_err(io)?;
            f(&mut z).map_err(io)?;
            z.finish().map_err(io)?;
        } else {
            f(&mut w).map_err(io)?;
        }
        w.flush().map_err(io)?;
        w.into_inner().map_err(|e| io(e.into_error()))?.sync_all().map_err(io)?;
        temp.persist(&target).map_err(io)
    }
}

/// Writes `path` through `f` into a temporary sibling, then renames it into place.
pub fn write_atomic(path: &Path, f: impl FnOnce(&mut dyn Write) -> io::Result<()>) -> Result<(), OutputError> {
    OutputFile::create(path, &[])?.write(f)
}

/// Writes `v` as a binary little-endian value of type `ty` (exact where `v` was read as one:
/// the kept input properties).
pub fn put_binary(buf: &mut Vec<u8>, ty: Scalar, v: f64) {
    match ty {
        Scalar::I8 => buf.push(v as i8 as u8),
        Scalar::U8 => buf.push(v as u8),
        Scalar::I16 => buf.extend((v as i16).to_le_bytes()),
        Scalar::U16 => buf.extend((v as u16).to_le_bytes()),
        Scalar::I32 => buf.extend((v as i32).to_le_bytes()),
        Scalar::U32 => buf.extend((v as u32).to_le_bytes()),
        Scalar::F32 => buf.extend((v as f32).to_le_bytes()),
        Scalar::F64 => buf.extend(v.to_le_bytes()),
    }
}

/// A whole number's shortest text without its `.0`, as Rust prints it.
fn whole(text: &str) -> &str {
    text.strip_suffix(".0").unwrap_or(text)
}

/// Writes `v` as text for type `ty`, `sep` (ASCII, may be empty) before it: integers as
/// integers, floats by shortest round trip (zmij: `1e-7`, whole numbers without `.0`), NaN as
/// `nan` (C's strtod reads it; Rust would print `NaN`). The writers use it for every field
/// value of the ASCII PLY and the CSV, kept or computed.
pub fn put_text<W: Write + ?Sized>(w: &mut W, sep: &[u8], ty: Scalar, v: f64) -> io::Result<()> {
    let (mut line, mut float, mut int) = ([0u8; 48], zmij::Buffer::new(), itoa::Buffer::new());
    line[..sep.len()].copy_from_slice(sep);
    let text = match ty {
        _ if v.is_nan() => "nan",
        Scalar::F32 => whole(float.format(v as f32)),
        Scalar::F64 => whole(float.format(v)),
        _ => int.format(v as i64),
    };
    let end = sep.len() + text.len();
    debug_assert!(end <= line.len());
    line[sep.len()..end].copy_from_slice(text.as_bytes());
    w.write_all(&line[..end])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn text_values_read_back_exactly() {
        let text = |ty, v| {
            let mut b = Vec::new();
            put_text(&mut b, b",", ty, v).unwrap();
            String::from_utf8(b).unwrap()
        };
        assert_eq!(text(Scalar::F32, f64::NAN), ",nan");
        assert_eq!(text(Scalar::F64, 1.0), ",1");
        assert_eq!(text(Scalar::F32, -0.0), ",-0");
        assert_eq!(text(Scalar::I32, -7.0), ",-7");
        assert_eq!(text(Scalar::F64, f64::INFINITY), ",inf");
        let mut x = 0x9e37_79b9_7f4a_7c15u64;
        for _ in 0..100_000 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let (d, f) = (f64::from_bits(x), f32::from_bits((x >> 32) as u32));
            for (ty, v, back) in [(Scalar::F64, d, d), (Scalar::F32, f as f64, f as f64)] {
                if v.is_finite() {
                    let t = text(ty, v);
                    let read = if ty == Scalar::F64 { t[1..].parse::<f64>().unwrap() } else { t[1..].parse::<f32>().unwrap() as f64 };
                    assert_eq!(read.to_bits(), back.to_bits(), "{t}");
                }
            }
        }
    }

    #[test]
    fn refuses_missing_dirs_directories_and_the_input_and_writes_through_links() {
        let d = tempfile::tempdir().unwrap();
        let input = d.path().join("in.ply");
        std::fs::write(&input, b"mesh").unwrap();
        assert!(matches!(OutputFile::create(&d.path().join("no/such/out.ply"), &[]), Err(OutputError::NoDirectory { .. })));
        assert!(!d.path().join("no").exists(), "the output directory is never created");
        assert!(matches!(OutputFile::create(d.path(), &[]), Err(OutputError::IsDirectory { .. })));
        assert!(matches!(OutputFile::create(&input, &[&input]), Err(OutputError::IsInput { .. })));
        let link = d.path().join("link.ply");
        std::os::unix::fs::symlink(&input, &link).unwrap();
        assert!(matches!(OutputFile::create(&link, &[&input]), Err(OutputError::IsInput { .. })), "a link to the input is the input");
        let real = d.path().join("real.ply");
        std::fs::write(&real, b"old").unwrap();
        let link2 = d.path().join("link2.ply");
        std::os::unix::fs::symlink("real.ply", &link2).unwrap();
        write_atomic(&link2, |w| w.write_all(b"new")).unwrap();
        assert!(std::fs::symlink_metadata(&link2).unwrap().file_type().is_symlink(), "the link is kept");
        assert_eq!(std::fs::read(&real).unwrap(), b"new");
        // A failed write leaves nothing behind.
        let r = write_atomic(&d.path().join("x.ply"), |_| Err(io::Error::other("boom")));
        assert!(r.is_err());
        let mut names: Vec<_> = std::fs::read_dir(d.path()).unwrap().map(|e| e.unwrap().file_name().into_string().unwrap()).collect();
        names.sort();
        assert_eq!(names, ["in.ply", "link.ply", "link2.ply", "real.ply"]);
    }
}
