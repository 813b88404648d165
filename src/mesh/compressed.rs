//! Compressed input (`.gz`, `.zst`, recognised by their magic bytes whatever the name): the
//! stream is decompressed into an unnamed temporary file (in `TMPDIR`; the system removes it when
//! it is closed, on every exit path), which is then mapped and read like any mesh file.

use super::MeshError;
use std::io::{Read, Seek, Write};
use std::path::Path;

/// A compression iicurv reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Compression {
    /// gzip (RFC 1952), through flate2.
    Gzip,
    /// Zstandard, through zstd.
    Zstd,
}

impl Compression {
    /// The compression `bytes` start with, if any.
    pub fn of(bytes: &[u8]) -> Option<Compression> {
        if bytes.starts_with(&[0x1f, 0x8b]) {
            Some(Compression::Gzip)
        } else if bytes.starts_with(&[0x28, 0xb5, 0x2f, 0xfd]) {
            Some(Compression::Zstd)
        } else {
            None
        }
    }

    /// Its name in reports.
    pub fn name(self) -> &'static str {
        match self {
            Compression::Gzip => "gzip",
            Compression::Zstd => "zstd",
        }
    }
}

/// A reader of `bytes` decompressed with `c`.
fn decoder(bytes: &[u8], c: Compression) -> std::io::Result<Box<dyn Read + '_>> {
    Ok(match c {
        Compression::Gzip => Box::new(flate2::read::MultiGzDecoder::new(bytes)),
        Compression::Zstd => Box::new(zstd::stream::read::Decoder::with_buffer(bytes)?),
    })
}

/// The error of a `c` stream of `path` that does not decompress.
fn damaged(path: &Path, c: Compression, e: std::io::Error) -> MeshError {
    MeshError::Parse { path: path.to_owned(), element: format!("{} stream", c.name()), msg: format!("damaged or truncated: {e}") }
}

/// The start of `bytes` (of `path`, compressed with `c`) decompressed, through the first line
/// that starts with `end` (a PLY header's `end_header`) or all of it when there is none, so that
/// a header is read without decompressing the data behind it.
pub fn decompress_head(path: &Path, bytes: &[u8], c: Compression, end: &[u8]) -> Result<Vec<u8>, MeshError> {
    let mut r = decoder(bytes, c).map_err(|e| damaged(path, c, e))?;
    let (mut out, mut chunk) = (Vec::new(), vec![0u8; 1 << 16]);
    loop {
        let n = r.read(&mut chunk).map_err(|e| damaged(path, c, e))?;
        let from = out.len().saturating_sub(end.len() + 1);
        out.extend_from_slice(&chunk[..n]);
        let found = out[from..].windows(end.len() + 1).position(|w| w[0] == b'\n' && &w[1..] == end);
        if n == 0 || found.is_some_and(|k| out[from + k + 1..].contains(&b'\n')) {
            return Ok(out);
        }
    }
}

/// `bytes` (of `path`, compressed with `c`) decompressed into an unnamed temporary file, mapped.
pub fn decompress(path: &Path, bytes: &[u8], c: Compression) -> Result<memmap2::Mmap, MeshError> {
    let io = |cause| MeshError::Io { path: path.to_owned(), cause };
    let mut out = std::io::BufWriter::with_capacity(1 << 20, tempfile::tempfile().map_err(io)?);
    decoder(bytes, c).and_then(|mut d| std::io::copy(&mut d, &mut out)).map_err(|e| damaged(path, c, e))?;
    let mut file = out.into_inner().map_err(|e| io(e.into_error()))?;
    file.flush().map_err(io)?;
    file.rewind().map_err(io)?;
    // Read a byte so that an empty result maps as empty rather than failing.
    let mut probe = [0u8; 1];
    if file.read(&mut probe).map_err(io)? == 0 {
        return Err(MeshError::Missing { path: path.to_owned(), msg: format!("the {} stream holds no data", c.name()) });
    }
    // SAFETY: the file is unnamed and private to this process; nothing else can change it.
    unsafe { memmap2::Mmap::map(&file) }.map_err(io)
}
