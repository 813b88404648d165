//! Named scalar vertex properties of a PLY file, streamed in vertex order: the fields of a
//! result (`--from-result`, `render`) read as columns, and the input properties a job carries
//! into its output (`--keep`) read row by row while the output is written, so that neither
//! holds more than one record in memory beyond the (mapped) file.
//!
//! Any format (ASCII, binary of either endianness), any scalar types, the vertex element
//! anywhere among the elements, list properties on it stepped over. Errors name the file, the
//! property (with the ones there are), or the vertex record and its byte or line.

use super::ply_read::{Format, MeshError, PropDef, Scalar, parse_header, parse_header_of, step_property};
use std::path::{Path, PathBuf};

/// A scalar vertex property: its name and its PLY type.
#[derive(Clone, Debug, PartialEq)]
pub struct VertexProperty {
    /// The property's name.
    pub name: String,
    /// Its type.
    pub ty: Scalar,
}

/// The header comments, the vertex count and the scalar vertex properties of a PLY file, in
/// order, without reading its data.
pub fn vertex_properties(path: &Path) -> Result<(Vec<String>, usize, Vec<VertexProperty>), MeshError> {
    let b = super::input_head(path)?;
    let h = parse_header_of(path, &b, matches!(b, super::Head::Mapped(_)))?;
    let e = h.elements.iter().find(|e| e.name == "vertex").ok_or_else(|| no_vertex(path))?;
    let props = e.props.iter().filter(|p| p.list.is_none()).map(|p| VertexProperty { name: p.name.clone(), ty: p.ty }).collect();
    Ok((h.comments, e.count, props))
}

/// The header comments and the named scalar vertex properties of a PLY file, one column per
/// name, in vertex order (no names: the header only, without reading the data).
pub fn read_vertex_columns(path: &Path, names: &[String]) -> Result<(Vec<String>, Vec<Vec<f32>>), MeshError> {
    if names.is_empty() {
        return Ok((vertex_properties(path)?.0, Vec::new()));
    }
    let mut rows = VertexRows::open(path, names)?;
    let mut cols = vec![Vec::with_capacity(rows.len()); names.len()];
    let mut row = vec![0f64; names.len()];
    for _ in 0..rows.len() {
        rows.next_row(&mut row)?;
        for (c, x) in cols.iter_mut().zip(&row) {
            c.push(*x as f32);
        }
    }
    Ok((rows.comments, cols))
}

/// A cursor over the vertex records of a PLY file yielding the named properties of each.
pub struct VertexRows {
    path: PathBuf,
    bytes: memmap2::Mmap,
    format: Format,
    props: Vec<PropDef>,
    /// Indices in `props` of the names asked for.
    want: Vec<usize>,
    /// Byte offset and type of each wanted property within a record, when every property of
    /// the vertex element is a scalar (fixed-size records).
    fixed: Option<(usize, Vec<(usize, Scalar)>)>,
    /// The next record: its index, its byte offset and (ASCII) its line.
    index: usize,
    pos: usize,
    line: usize,
    count: usize,
    /// One record's values (all properties).
    vals: Vec<f64>,
    /// The file's header comments.
    pub comments: Vec<String>,
}

impl VertexRows {
    /// Opens `path` for the scalar vertex properties `names`; an error names a missing one
    /// with the ones there are.
    pub fn open(path: &Path, names: &[String]) -> Result<VertexRows, MeshError> {
        let (bytes, ..) = super::map_input(path)?;
        let h = parse_header(path, &bytes)?;
        let ve = h.elements.iter().position(|e| e.name == "vertex").ok_or_else(|| no_vertex(path))?;
        let e = &h.elements[ve];
        let want: Vec<usize> = names
            .iter()
            .map(|n| {
                e.props.iter().position(|p| &p.name == n && p.list.is_none()).ok_or_else(|| MeshError::Missing {
                    path: path.to_owned(),
                    msg: format!(
                        "no vertex property '{n}' (it has: {})",
                        e.props.iter().map(|p| p.name.as_str()).collect::<Vec<_>>().join(" ")
                    ),
                })
            })
            .collect::<Result<_, _>>()?;
        let be = h.format == Format::BinaryBe;
        let (mut pos, mut line) = (h.data_start, h.lines + 1);
        for el in &h.elements[..ve] {
            if h.format == Format::Ascii {
                for _ in 0..el.count {
                    pos = bytes[pos..].iter().position(|&c| c == b'\n').map_or(bytes.len(), |n| pos + n + 1);
                }
                line += el.count;
            } else {
                for i in 0..el.count {
                    let start = pos;
                    for p in &el.props {
                        step_property(&bytes, &mut pos, p, be).ok_or_else(|| MeshError::Truncated {
                            path: path.to_owned(),
                            element: el.name.clone(),
                            index: i,
                            offset: start,
                        })?;
                    }
                }
            }
        }
        let fixed = (h.format != Format::Ascii && e.props.iter().all(|p| p.list.is_none())).then(|| {
            let offset = |w: usize| e.props[..w].iter().map(|p| p.ty.size()).sum::<usize>();
            (offset(e.props.len()), want.iter().map(|&w| (offset(w), e.props[w].ty)).collect())
        });
        Ok(VertexRows {
            path: path.to_owned(),
            format: h.format,
            props: e.props.clone(),
            want,
            fixed,
            index: 0,
            pos,
            line,
            count: e.count,
            vals: vec![0.0; e.props.len()],
            comments: h.comments,
            bytes,
        })
    }

    /// The number of vertex records.
    pub fn len(&self) -> usize {
        self.count
    }

    /// The properties asked for, with their types, in the order they were named.
    pub fn properties(&self) -> Vec<VertexProperty> {
        self.want.iter().map(|&w| VertexProperty { name: self.props[w].name.clone(), ty: self.props[w].ty }).collect()
    }

    /// Whether the file has no vertex records.
    pub fn is_empty(&self) -> bool {
        self.count == 0
    }

    /// The wanted properties of the next record, in the order they were named.
    pub fn next_row(&mut self, out: &mut [f64]) -> Result<(), MeshError> {
        let i = self.index;
        if i >= self.count {
            return Err(MeshError::Missing { path: self.path.clone(), msg: format!("no vertex record {i}: the file has {}", self.count) });
        }
        let be = self.format == Format::BinaryBe;
        let b = &self.bytes[..];
        let truncated = |offset| MeshError::Truncated { path: self.path.clone(), element: "vertex".into(), index: i, offset };
        match (&self.fixed, self.format) {
            (Some((size, at)), _) => {
                let rec = b.get(self.pos..self.pos + size).ok_or_else(|| truncated(b.len()))?;
                for (o, &(off, ty)) in out.iter_mut().zip(at) {
                    *o = ty.read(&rec[off..off + ty.size()], be);
                }
                self.pos += size;
            }
            (None, Format::Ascii) => {
                let bad = || MeshError::Parse {
                    path: self.path.clone(),
                    element: "vertex".into(),
                    msg: format!("record {i} (line {}) is missing or not numbers", self.line),
                };
                let rest = b.get(self.pos..).ok_or_else(bad)?;
                let end = rest.iter().position(|&c| c == b'\n').unwrap_or(rest.len());
                let mut words = std::str::from_utf8(&rest[..end]).map_err(|_| bad())?.split_whitespace();
                for (v, p) in self.vals.iter_mut().zip(&self.props) {
                    *v = words.next().and_then(|w| w.parse().ok()).ok_or_else(bad)?;
                    if p.list.is_some() {
                        // A list is its count and that many items.
                        for _ in 0..*v as usize {
                            words.next().ok_or_else(bad)?;
                        }
                    }
                }
                self.pos += end + 1;
                self.line += 1;
                for (o, &w) in out.iter_mut().zip(&self.want) {
                    *o = self.vals[w];
                }
            }
            (None, _) => {
                let start = self.pos;
                for (v, p) in self.vals.iter_mut().zip(&self.props) {
                    *v = step_property(b, &mut self.pos, p, be).ok_or_else(|| truncated(start))?;
                }
                for (o, &w) in out.iter_mut().zip(&self.want) {
                    *o = self.vals[w];
                }
            }
        }
        self.index += 1;
        Ok(())
    }
}

fn no_vertex(path: &Path) -> MeshError {
    MeshError::Missing { path: path.to_owned(), msg: "no vertex element".into() }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    fn file(bytes: &[u8]) -> tempfile::NamedTempFile {
        let mut f = tempfile::NamedTempFile::new().unwrap();
        f.write_all(bytes).unwrap();
        f
    }

    /// A compressed file's header is read from its start alone: the same properties as the
    /// plain file's, with a fraction of the 8 MB behind it decompressed.
    #[test]
    fn headers_of_compressed_files_read_only_their_start() {
        let n = 1 << 20;
        let mut plain = format!("ply\nformat binary_little_endian 1.0\ncomment made by a test\nelement vertex {n}\nproperty double x\nproperty float quality\nend_header\n").into_bytes();
        let end = plain.len();
        plain.extend((0..n).flat_map(|v| [(v as f64).to_le_bytes().to_vec(), (v as f32).to_le_bytes().to_vec()].concat()));
        let want = vertex_properties(file(&plain).path()).unwrap();
        let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
        gz.write_all(&plain).unwrap();
        for packed in [zstd::encode_all(&plain[..], 3).unwrap(), gz.finish().unwrap()] {
            let f = file(&packed);
            let got = vertex_properties(f.path()).unwrap();
            assert_eq!(
                (&got.0, got.1, got.2.iter().map(|p| (&p.name, p.ty)).collect::<Vec<_>>()),
                (&want.0, want.1, want.2.iter().map(|p| (&p.name, p.ty)).collect::<Vec<_>>())
            );
            let head = crate::mesh::input_head(f.path()).unwrap();
            assert!(head.len() >= end && head.len() < plain.len() / 8, "{} bytes decompressed for a header of {end}", head.len());
        }
    }

    /// The same records read from ASCII, little- and big-endian files, with the vertex element
    /// after another element and a list property on it, give the same rows.
    #[test]
    fn rows_agree_across_encodings() {
        let rows = [(0.5f32, 200u8, -3i16, vec![1u8, 2]), (-1.25, 7, 300, vec![]), (2.0, 255, -32768, vec![9])];
        let head = |fmt: &str| {
            format!(
                "ply\nformat {fmt} 1.0\nelement camera 1\nproperty float view_px\nelement vertex 3\nproperty float x\nproperty uchar red\nproperty list uchar uchar tags\nproperty short confidence\nend_header\n"
            )
        };
        let mut ascii = head("ascii") + "9.5\n";
        for (x, r, c, t) in &rows {
            ascii += &format!("{x} {r} {} {} {c}\n", t.len(), t.iter().map(|v| v.to_string()).collect::<Vec<_>>().join(" "));
        }
        let bin = |be: bool| {
            let mut b = head(if be { "binary_big_endian" } else { "binary_little_endian" }).into_bytes();
            b.extend(if be { 9.5f32.to_be_bytes() } else { 9.5f32.to_le_bytes() });
            for (x, r, c, t) in &rows {
                b.extend(if be { x.to_be_bytes() } else { x.to_le_bytes() });
                b.push(*r);
                b.push(t.len() as u8);
                b.extend(t);
                b.extend(if be { c.to_be_bytes() } else { c.to_le_bytes() });
            }
            b
        };
        let names = ["confidence".to_owned(), "red".to_owned(), "x".to_owned()];
        for bytes in [ascii.into_bytes(), bin(false), bin(true)] {
            let f = file(&bytes);
            let mut r = VertexRows::open(f.path(), &names).unwrap();
            assert_eq!(r.len(), 3);
            let mut row = [0.0; 3];
            for (x, red, c, _) in &rows {
                r.next_row(&mut row).unwrap();
                assert_eq!(row, [*c as f64, *red as f64, *x as f64]);
            }
            assert!(r.next_row(&mut row).is_err());
        }
    }

    /// A missing property is named with the ones there are.
    #[test]
    fn a_missing_property_is_named_with_those_there_are() {
        let f = file(b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty list uchar uchar tags\nend_header\n1 0\n");
        let e = VertexRows::open(f.path(), &["red".into()]).err().unwrap().to_string();
        assert!(e.contains("no vertex property 'red' (it has: x tags)"), "{e}");
    }

    /// Vertex columns of fixed-size records (read at their offsets) are the values of the
    /// record-by-record walk (taken when a vertex property is a list), both endians, with an
    /// element before the vertices; a cut file names the vertex
    /// record, or the short element (fixed records are checked against the size up front).
    #[test]
    fn vertex_columns_fixed_records_match_the_walk() {
        for le in [true, false] {
            for list in [false, true] {
                let fmt = if le { "binary_little_endian" } else { "binary_big_endian" };
                let junk = if list { "property list uchar uchar junk\n" } else { "" };
                let mut b = format!("ply\nformat {fmt} 1.0\nelement camera 1\nproperty float view_px\nelement vertex 3\nproperty float x\nproperty uchar q\nproperty double k1\n{junk}property float k2\nend_header\n").into_bytes();
                b.extend(if le { 7f32.to_le_bytes() } else { 7f32.to_be_bytes() });
                for i in 0..3 {
                    let f = i as f32;
                    b.extend(if le { f.to_le_bytes() } else { f.to_be_bytes() });
                    b.push(200 + i);
                    b.extend(if le { (0.5 + f as f64).to_le_bytes() } else { (0.5 + f as f64).to_be_bytes() });
                    if list {
                        b.extend([1u8, 9]);
                    }
                    b.extend(if le { (-f).to_le_bytes() } else { (-f).to_be_bytes() });
                }
                let names: Vec<String> = ["k2", "q", "k1"].map(String::from).to_vec();
                let f = file(&b);
                let (_, cols) = read_vertex_columns(f.path(), &names).unwrap();
                assert_eq!(cols, vec![vec![0.0, -1.0, -2.0], vec![200.0, 201.0, 202.0], vec![0.5, 1.5, 2.5]], "le {le}, list {list}");
                let f = file(&b[..b.len() - 2]);
                let e = read_vertex_columns(f.path(), &names).unwrap_err().to_string();
                let at = if list { "vertex 2" } else { "'vertex' declares 3 records" };
                assert!(e.contains(at) && e.contains("truncated"), "le {le}, list {list}: {e}");
            }
        }
    }
}
