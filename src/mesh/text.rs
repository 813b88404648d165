//! What the line-based readers (OBJ, OFF, ASCII STL) share: lines with their 1-based numbers,
//! whitespace-separated words, numbers parsed with errors that name the file, the element and
//! the line.

use super::MeshError;
use std::path::Path;

/// The lines of `bytes` with their 1-based numbers, without the line ending (`\n` or `\r\n`).
pub fn lines(bytes: &[u8]) -> impl Iterator<Item = (usize, &[u8])> {
    bytes.split(|&b| b == b'\n').enumerate().map(|(i, l)| (i + 1, l.strip_suffix(b"\r").unwrap_or(l)))
}

/// The whitespace-separated words of a line.
pub fn words(line: &[u8]) -> impl Iterator<Item = &[u8]> + Clone {
    line.split(|b| b.is_ascii_whitespace()).filter(|w| !w.is_empty())
}

/// A parse error at `line` of `path` in `element`.
pub fn error(path: &Path, element: &str, line: usize, msg: impl std::fmt::Display) -> MeshError {
    MeshError::Parse { path: path.to_owned(), element: element.to_owned(), msg: format!("line {line}: {msg}") }
}

/// `word` as a number of type `T`, or an error naming the line.
pub fn number<T: std::str::FromStr>(path: &Path, element: &str, line: usize, word: Option<&[u8]>) -> Result<T, MeshError> {
    let w = word.ok_or_else(|| error(path, element, line, "a number is missing"))?;
    std::str::from_utf8(w)
        .ok()
        .and_then(|s| s.parse().ok())
        .ok_or_else(|| error(path, element, line, format!("'{}' is not a number", String::from_utf8_lossy(&w[..w.len().min(40)]))))
}

/// Three coordinates from `words`, finite, or an error naming the vertex and line.
pub fn point<'a>(
    path: &Path,
    element: &str,
    index: usize,
    line: usize,
    words: &mut impl Iterator<Item = &'a [u8]>,
) -> Result<glam::DVec3, MeshError> {
    let p = glam::DVec3::new(
        number(path, element, line, words.next())?,
        number(path, element, line, words.next())?,
        number(path, element, line, words.next())?,
    );
    if !p.is_finite() {
        return Err(MeshError::NonFinite { path: path.to_owned(), index, location: format!("line {line}") });
    }
    Ok(p)
}
