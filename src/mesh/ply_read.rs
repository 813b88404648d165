//! PLY input: ASCII, binary little- and big-endian, any scalar types, any face-list types.
//!
//! Two paths share one header parser (ours, so that every error can name a line or a byte):
//! - **mapped** (binary, either endianness): the file is memory-mapped and each element is
//!   walked in place, reading `x y z` (any scalar type) and the face lists straight from the
//!   mapping with no intermediate copy, with fast paths for little-endian `float` vertices and
//!   `uchar`-count triangle lists; unknown elements and properties are stepped over.
//! - **ply-rs-bw** (ASCII): the maintained `ply-rs-bw` crate with our own `PropertyAccess`
//!   structs (never its map-per-element default type); figures in docs/benchmarks.md.
//!
//! Polygons are fan-triangulated; faces with fewer than 3 corners are skipped and counted.
//! Malformed input yields a [`MeshError`] naming the file, element, index and byte offset or line.

use super::Mesh;
use glam::DVec3;
use ply_rs_bw::ply::{Property, PropertyAccess, PropertyAccessResult};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Why a mesh file could not be read. Every variant names the file and, where there is one,
/// the element, the record and its byte offset (binary) or line (ASCII).
#[derive(Debug, thiserror::Error)]
pub enum MeshError {
    /// The file could not be opened or mapped: check the path and permissions.
    #[error("{path}: {cause}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        cause: std::io::Error,
    },
    /// The path is not a regular file (a directory, a FIFO, a device): it is not read.
    #[error("{path}: not a regular file (a {kind}); give a mesh file")]
    NotRegular {
        /// The file.
        path: PathBuf,
        /// What it is.
        kind: &'static str,
    },
    /// The header is not valid PLY, or declares more than the file holds; the line says where.
    #[error("{path}: header line {line}: {msg}")]
    Header {
        /// The file.
        path: PathBuf,
        /// The header line, 1-based.
        line: usize,
        /// What is wrong.
        msg: String,
    },
    /// The data ended before an element record was complete: the file is truncated.
    #[error("{path}: {element} {index}: file ends at byte {offset} inside this record (truncated file?)")]
    Truncated {
        /// The file.
        path: PathBuf,
        /// The element.
        element: String,
        /// The record, 0-based.
        index: usize,
        /// Where the file ends.
        offset: usize,
    },
    /// A face refers to a vertex that does not exist.
    #[error("{path}: face {face} (byte/line {location}) refers to vertex {vertex} but the file has {count} vertices")]
    BadIndex {
        /// The file.
        path: PathBuf,
        /// The face, 0-based.
        face: usize,
        /// `byte N` or `line N`.
        location: String,
        /// The index it holds.
        vertex: i64,
        /// The number of vertices.
        count: usize,
    },
    /// A vertex coordinate is NaN or infinite.
    #[error("{path}: vertex {index} (byte/line {location}) has a non-finite coordinate")]
    NonFinite {
        /// The file.
        path: PathBuf,
        /// The vertex, 0-based.
        index: usize,
        /// `byte N` or `line N`.
        location: String,
    },
    /// A record could not be parsed by the ASCII reader; its message says where.
    #[error("{path}: element '{element}': {msg}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// The element.
        element: String,
        /// What is wrong, and where.
        msg: String,
    },
    /// The file has no usable vertex or face element.
    #[error("{path}: {msg}")]
    Missing {
        /// The file.
        path: PathBuf,
        /// What is missing.
        msg: String,
    },
}

/// How a file was read, for reports and the throughput figures of docs/benchmarks.md.
#[derive(Clone, Debug, Default)]
pub struct ReadStats {
    /// `"mapped"` or `"ply-rs-bw"` (PLY), `"obj"`, `"off"` or `"stl"`.
    pub path_used: &'static str,
    /// The compression the file was read through (`"gzip"`, `"zstd"`), if any.
    pub compression: Option<&'static str>,
    /// How an STL file's corners were welded into vertices.
    pub welded: Option<super::stl_read::Welded>,
    /// Size of the file in bytes.
    pub bytes: u64,
    /// Wall time of the read in seconds.
    pub seconds: f64,
    /// Faces with fewer than three corners that were skipped.
    pub skipped_faces: usize,
}

impl ReadStats {
    /// How the file was read where that is worth telling: decompressed, STL corners welded.
    pub fn note(&self) -> Option<String> {
        let mut n = Vec::new();
        if let Some(c) = self.compression {
            n.push(format!("decompressed ({c})"));
        }
        if let Some(w) = self.welded {
            n.push(format!(
                "{} STL corners welded into {} vertices (corners rounding to the same point of a {:.3e} grid)",
                w.corners, w.vertices, w.tolerance
            ));
        }
        (!n.is_empty()).then(|| format!("input {}", n.join(", ")))
    }

    /// Read throughput in MB/s (10⁶ bytes).
    pub fn mb_per_s(&self) -> f64 {
        self.bytes as f64 / 1e6 / self.seconds.max(1e-9)
    }
}

/// A PLY scalar type.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Scalar {
    /// `char`, `int8`.
    I8,
    /// `uchar`, `uint8`.
    U8,
    /// `short`, `int16`.
    I16,
    /// `ushort`, `uint16`.
    U16,
    /// `int`, `int32`.
    I32,
    /// `uint`, `uint32`.
    U32,
    /// `float`, `float32`.
    F32,
    /// `double`, `float64`.
    F64,
}

impl Scalar {
    /// The type's PLY name, as written in a header.
    pub fn name(self) -> &'static str {
        match self {
            Scalar::I8 => "char",
            Scalar::U8 => "uchar",
            Scalar::I16 => "short",
            Scalar::U16 => "ushort",
            Scalar::I32 => "int",
            Scalar::U32 => "uint",
            Scalar::F32 => "float",
            Scalar::F64 => "double",
        }
    }
    fn parse(s: &str) -> Option<Scalar> {
        Some(match s {
            "char" | "int8" => Scalar::I8,
            "uchar" | "uint8" => Scalar::U8,
            "short" | "int16" => Scalar::I16,
            "ushort" | "uint16" => Scalar::U16,
            "int" | "int32" => Scalar::I32,
            "uint" | "uint32" => Scalar::U32,
            "float" | "float32" => Scalar::F32,
            "double" | "float64" => Scalar::F64,
            _ => return None,
        })
    }
    /// Bytes per value.
    pub fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::F64 => 8,
        }
    }
    /// Reads one value, big-endian if `be`; the caller has checked the bounds.
    #[inline]
    pub fn read(self, b: &[u8], be: bool) -> f64 {
        macro_rules! get {
            ($t:ty, $n:expr) => {{
                let a: [u8; $n] = b[..$n].try_into().unwrap();
                (if be { <$t>::from_be_bytes(a) } else { <$t>::from_le_bytes(a) }) as f64
            }};
        }
        match self {
            Scalar::I8 => b[0] as i8 as f64,
            Scalar::U8 => b[0] as f64,
            Scalar::I16 => get!(i16, 2),
            Scalar::U16 => get!(u16, 2),
            Scalar::I32 => get!(i32, 4),
            Scalar::U32 => get!(u32, 4),
            Scalar::F32 => get!(f32, 4),
            Scalar::F64 => get!(f64, 8),
        }
    }
}

#[derive(Clone, Debug)]
pub(super) struct PropDef {
    pub(super) name: String,
    /// `Some(count type)` for a list property.
    pub(super) list: Option<Scalar>,
    pub(super) ty: Scalar,
}

#[derive(Clone, Debug)]
pub(super) struct ElemDef {
    pub(super) name: String,
    pub(super) count: usize,
    pub(super) props: Vec<PropDef>,
    /// The header line that declares it.
    line: usize,
}

impl ElemDef {
    /// The fewest bytes a record can take: binary, each scalar's size and each list's count
    /// (lists may be empty); ASCII, one character and one separator per property.
    fn min_record_bytes(&self, ascii: bool) -> usize {
        if ascii { 2 * self.props.len() } else { self.props.iter().map(|p| p.list.map_or(p.ty.size(), Scalar::size)).sum() }
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum Format {
    Ascii,
    BinaryLe,
    BinaryBe,
}

pub(super) struct Header {
    pub(super) format: Format,
    /// `comment` lines, without the keyword.
    pub(super) comments: Vec<String>,
    pub(super) elements: Vec<ElemDef>,
    /// Byte offset of the first data byte.
    pub(super) data_start: usize,
    /// Number of header lines (the data's first line in ASCII is `lines + 1`).
    pub(super) lines: usize,
}

pub(super) fn parse_header(path: &Path, bytes: &[u8]) -> Result<Header, MeshError> {
    parse_header_of(path, bytes, true)
}

/// [`parse_header`], where `whole` says whether `bytes` hold the whole file (else its start:
/// the counts are then not checked against the data, which is not there).
pub(super) fn parse_header_of(path: &Path, bytes: &[u8], whole: bool) -> Result<Header, MeshError> {
    let err = |line: usize, msg: String| MeshError::Header { path: path.to_owned(), line, msg };
    let mut pos = 0usize;
    let mut line_no = 0usize;
    let mut format = None;
    let mut elements: Vec<ElemDef> = Vec::new();
    let mut comments = Vec::new();
    loop {
        let Some(nl) = bytes[pos..].iter().position(|&b| b == b'\n') else {
            return Err(err(line_no + 1, "no 'end_header' line: not a PLY file, or truncated header".into()));
        };
        line_no += 1;
        let raw = &bytes[pos..pos + nl];
        pos += nl + 1;
        let line = std::str::from_utf8(raw).map_err(|_| err(line_no, "header line is not text".into()))?;
        let line = line.trim_end_matches('\r');
        let mut words = line.split_whitespace();
        let first = words.next().unwrap_or("");
        if line_no == 1 {
            if first != "ply" {
                return Err(err(1, format!("expected 'ply', found '{}': not a PLY file", line.chars().take(40).collect::<String>())));
            }
            continue;
        }
        match first {
            "format" if format.is_some() => return Err(err(line_no, "a second 'format' line".into())),
            "format" => {
                format = Some(match words.next() {
                    Some("ascii") => Format::Ascii,
                    Some("binary_little_endian") => Format::BinaryLe,
                    Some("binary_big_endian") => Format::BinaryBe,
                    other => return Err(err(line_no, format!("unknown format {:?}", other.unwrap_or("")))),
                })
            }
            "comment" => comments.push(line.trim_start()["comment".len()..].trim().to_owned()),
            "obj_info" | "" => {}
            "element" => {
                let name = words.next().ok_or_else(|| err(line_no, "element without a name".into()))?;
                if elements.iter().any(|e| e.name == name) {
                    return Err(err(line_no, format!("element '{name}' is declared twice")));
                }
                let count = words
                    .next()
                    .and_then(|c| c.parse::<usize>().ok())
                    .ok_or_else(|| err(line_no, format!("element '{name}' has no valid count")))?;
                elements.push(ElemDef { name: name.to_owned(), count, props: Vec::new(), line: line_no });
            }
            "property" => {
                let elem = elements.last_mut().ok_or_else(|| err(line_no, "property before any element".into()))?;
                let t = words.next().unwrap_or("");
                let prop = if t == "list" {
                    let ct = words.next().and_then(Scalar::parse);
                    let it = words.next().and_then(Scalar::parse);
                    let name = words.next();
                    match (ct, it, name) {
                        (Some(ct), Some(it), Some(n)) => PropDef { name: n.to_owned(), list: Some(ct), ty: it },
                        _ => return Err(err(line_no, format!("bad list property '{line}'"))),
                    }
                } else {
                    let ty = Scalar::parse(t).ok_or_else(|| err(line_no, format!("unknown property type '{t}'")))?;
                    let name = words.next().ok_or_else(|| err(line_no, "property without a name".into()))?;
                    PropDef { name: name.to_owned(), list: None, ty }
                };
                elem.props.push(prop);
            }
            "end_header" => break,
            other => return Err(err(line_no, format!("unknown header keyword '{other}'"))),
        }
    }
    let format = format.ok_or_else(|| err(line_no, "no 'format' line".into()))?;
    // No count may promise more records than the file can hold: every allocation sized from a
    // count is then bounded by the file's length.
    let mut need = 0usize;
    let data = if whole { bytes.len() - pos } else { usize::MAX };
    for e in &elements {
        let min = e.min_record_bytes(format == Format::Ascii);
        need = e.count.checked_mul(min).and_then(|b| need.checked_add(b)).filter(|&n| n <= data).ok_or_else(|| {
            err(
                e.line,
                format!(
                    "element '{}' declares {} records of at least {min} bytes each, but only {data} bytes follow the header (truncated file?)",
                    e.name, e.count
                ),
            )
        })?;
        if min == 0 && e.count > data.max(1 << 20) {
            return Err(err(e.line, format!("element '{}' declares {} records without properties", e.name, e.count)));
        }
        if e.name == "vertex" && e.count >= u32::MAX as usize {
            return Err(err(e.line, format!("{} vertices: iicurv supports up to 2³² − 2", e.count)));
        }
    }
    Ok(Header { format, comments, elements, data_start: pos, lines: line_no })
}

/// Reads a PLY file into a [`Mesh`], with statistics about the read.
///
/// Errors name the file, the element and record index, and the byte offset (binary) or the
/// line (ASCII). The file is never modified.
pub fn read_ply(path: &Path) -> Result<(Mesh, ReadStats), MeshError> {
    let mut bld = Builder::default();
    let stats = stream_ply(path, &mut bld)?;
    Ok((bld.mesh, stats))
}

/// Receives a mesh as it is read: the counts first, then vertices in file order and validated
/// polygons in file order (the face element may come before the vertex element).
pub trait MeshSink {
    /// Called once before any record, with the header's counts.
    fn begin(&mut self, vertices: usize, faces: usize, double_precision: bool);
    /// A vertex, world units.
    fn vertex(&mut self, p: DVec3);
    /// A polygon whose indices are all below the vertex count; it may have fewer than 3 corners.
    fn polygon(&mut self, idx: &[u32]);
    /// The scanner's viewpoint, world units, when the file has one ([`VIEW`]).
    fn viewpoint(&mut self, _p: DVec3) {}
}

/// The vertex position properties.
const XYZ: [&str; 3] = ["x", "y", "z"];

/// The properties of a `camera` element that give the scanner's viewpoint of a range map (as
/// Stanford's range scans and MeshLab's range maps carry it); its first record is read.
pub const VIEW: [&str; 3] = ["view_px", "view_py", "view_pz"];

/// Whether element `e` is a camera with a viewpoint.
fn is_camera(e: &ElemDef) -> bool {
    e.name == "camera" && e.count > 0 && VIEW.iter().all(|n| e.props.iter().any(|p| p.name == *n && p.list.is_none()))
}

/// The viewpoint read from a camera's first record, or an error naming it if not finite.
fn checked_view(path: &Path, v: [f64; 3], location: String) -> Result<DVec3, MeshError> {
    let v = DVec3::from(v);
    if v.is_finite() {
        return Ok(v);
    }
    Err(MeshError::Parse {
        path: path.to_owned(),
        element: "camera".into(),
        msg: format!("record 0 at {location}: the viewpoint {v} is not finite"),
    })
}

/// Streams a PLY file into `sink` without building a mesh: binary files are walked in place
/// over a memory map, so memory stays flat whatever the size; ASCII goes through ply-rs-bw,
/// which holds one element's records at a time.
pub fn stream_ply(path: &Path, sink: &mut impl MeshSink) -> Result<ReadStats, MeshError> {
    let t0 = Instant::now();
    let io = |cause| MeshError::Io { path: path.to_owned(), cause };
    let file = super::open_input(path)?;
    // SAFETY: the map is read-only and private to this call; a concurrent truncation of the
    // input by another process is outside what any reader can defend against.
    let map = unsafe { memmap2::Mmap::map(&file) }.map_err(io)?;
    let mut stats = stream_ply_bytes(path, &map, sink)?;
    stats.seconds = t0.elapsed().as_secs_f64();
    Ok(stats)
}

/// [`stream_ply`] over the bytes of a file already in memory; `path` only names it in errors.
pub fn stream_ply_bytes(path: &Path, bytes: &[u8], sink: &mut impl MeshSink) -> Result<ReadStats, MeshError> {
    let header = parse_header(path, bytes)?;
    let mut counted = SkipCounter { inner: sink, skipped: 0 };
    let used = match header.format {
        Format::BinaryLe | Format::BinaryBe => {
            read_mapped(path, bytes, &header, header.format == Format::BinaryBe, &mut counted)?;
            "mapped"
        }
        _ => {
            read_with_crate(path, bytes, &header, &mut counted)?;
            "ply-rs-bw"
        }
    };
    Ok(ReadStats { path_used: used, bytes: bytes.len() as u64, skipped_faces: counted.skipped, ..Default::default() })
}

/// A mesh from the bytes of a PLY file in memory; `path` only names it in errors.
pub fn read_ply_bytes(path: &Path, bytes: &[u8]) -> Result<Mesh, MeshError> {
    let mut bld = Builder::default();
    stream_ply_bytes(path, bytes, &mut bld)?;
    Ok(bld.mesh)
}

/// Counts the polygons of fewer than 3 corners on their way to the sink.
pub(super) struct SkipCounter<'a, S> {
    pub(super) inner: &'a mut S,
    pub(super) skipped: usize,
}

impl<S: MeshSink> MeshSink for SkipCounter<'_, S> {
    fn begin(&mut self, v: usize, f: usize, d: bool) {
        self.inner.begin(v, f, d)
    }
    fn vertex(&mut self, p: DVec3) {
        self.inner.vertex(p)
    }
    fn polygon(&mut self, idx: &[u32]) {
        self.skipped += (idx.len() < 3) as usize;
        self.inner.polygon(idx)
    }
    fn viewpoint(&mut self, p: DVec3) {
        self.inner.viewpoint(p)
    }
}

/// Accumulates vertices and polygons and fan-triangulates them.
#[derive(Default)]
pub(super) struct Builder {
    pub(super) mesh: Mesh,
}

impl MeshSink for Builder {
    fn begin(&mut self, nv: usize, nf: usize, double: bool) {
        let m = &mut self.mesh;
        m.positions.reserve(nv);
        m.poly_start = Vec::with_capacity(nf + 1);
        m.poly_start.push(0);
        m.poly_indices.reserve(3 * nf);
        m.triangles.reserve(nf);
        m.double_precision = double;
    }
    fn vertex(&mut self, p: DVec3) {
        self.mesh.positions.push(p);
    }
    fn polygon(&mut self, idx: &[u32]) {
        if idx.len() < 3 {
            return;
        }
        let m = &mut self.mesh;
        m.poly_indices.extend_from_slice(idx);
        m.poly_start.push(m.poly_indices.len() as u32);
        fan(idx, |t| m.triangles.push(t));
    }
    fn viewpoint(&mut self, p: DVec3) {
        self.mesh.viewpoint = Some(p);
    }
}

/// The fan triangles of a polygon.
#[inline]
pub fn fan(idx: &[u32], mut f: impl FnMut([u32; 3])) {
    for k in 1..idx.len().saturating_sub(1) {
        f([idx[0], idx[k], idx[k + 1]]);
    }
}

fn xyz_props(path: &Path, e: &ElemDef) -> Result<[usize; 3], MeshError> {
    let find = |n: &str| {
        e.props
            .iter()
            .position(|p| p.name == n && p.list.is_none())
            .ok_or_else(|| MeshError::Missing { path: path.to_owned(), msg: format!("element 'vertex' has no scalar property '{n}'") })
    };
    Ok([find(XYZ[0])?, find(XYZ[1])?, find(XYZ[2])?])
}

fn face_list_prop(e: &ElemDef) -> Option<usize> {
    e.props.iter().position(|p| p.list.is_some() && (p.name == "vertex_indices" || p.name == "vertex_index"))
}

fn check_elements<'a>(path: &Path, h: &'a Header) -> Result<(&'a ElemDef, Option<&'a ElemDef>), MeshError> {
    let v = h
        .elements
        .iter()
        .find(|e| e.name == "vertex")
        .ok_or_else(|| MeshError::Missing { path: path.to_owned(), msg: "no 'vertex' element".into() })?;
    let f = h.elements.iter().find(|e| is_faces(&e.name));
    if let Some(f) = f.filter(|f| face_list_prop(f).is_none()) {
        return Err(MeshError::Missing {
            path: path.to_owned(),
            msg: format!("element '{}' has no list property 'vertex_indices'", f.name),
        });
    }
    Ok((v, f))
}

/// The elements that hold faces: `face` (polygons) and `tristrips` (triangle strips).
fn is_faces(name: &str) -> bool {
    name == "face" || name == "tristrips"
}

/// The restart marker of a triangle strip (−1 in the file).
const RESTART: u32 = u32::MAX;

/// Hands one record of a face element to the sink: a `face` record is a polygon; a `tristrips`
/// record is strips separated by [`RESTART`], whose k-th triangle is (v_k, v_k+1, v_k+2) with
/// every other one reversed so that all keep the strip's winding; triangles with a repeated
/// vertex (which strips use to turn) are dropped.
fn emit(strip: bool, idx: &[u32], bld: &mut impl MeshSink) {
    if !strip {
        bld.polygon(idx);
        return;
    }
    for run in idx.split(|&v| v == RESTART) {
        for (k, t) in run.windows(3).enumerate() {
            if t[0] != t[1] && t[1] != t[2] && t[0] != t[2] {
                bld.polygon(&if k % 2 == 0 { [t[0], t[1], t[2]] } else { [t[1], t[0], t[2]] });
            }
        }
    }
}

fn read_mapped(path: &Path, b: &[u8], h: &Header, be: bool, bld: &mut impl MeshSink) -> Result<(), MeshError> {
    let (ve, fe) = check_elements(path, h)?;
    let nv = ve.count;
    let double = xyz_props(path, ve)?.iter().any(|&i| ve.props[i].ty == Scalar::F64);
    bld.begin(nv, fe.map_or(0, |f| f.count), double);
    let mut pos = h.data_start;
    let mut idx: Vec<u32> = Vec::with_capacity(16);
    for e in &h.elements {
        let truncated =
            |index: usize, offset: usize| MeshError::Truncated { path: path.to_owned(), element: e.name.clone(), index, offset };
        let fixed: Option<usize> = e.props.iter().map(|p| p.list.is_none().then_some(p.ty.size())).sum();
        if e.name == "vertex" {
            let xyz = xyz_props(path, e)?;
            // Offsets of x, y, z inside a record, when the record has a fixed size.
            let mut offs = [0usize; 3];
            if let Some(stride) = fixed {
                for (k, &pi) in xyz.iter().enumerate() {
                    offs[k] = e.props[..pi].iter().map(|p| p.ty.size()).sum();
                }
                let end = stride.checked_mul(e.count).and_then(|n| pos.checked_add(n)).filter(|&end| end <= b.len());
                if end.is_none() {
                    let i = (b.len() - pos) / stride.max(1);
                    return Err(truncated(i, b.len()));
                }
                let all_f32 = !be && xyz.iter().all(|&pi| e.props[pi].ty == Scalar::F32);
                for i in 0..e.count {
                    let r = &b[pos + i * stride..pos + (i + 1) * stride];
                    let p = if all_f32 {
                        let f = |o: usize| f32::from_le_bytes(r[o..o + 4].try_into().unwrap()) as f64;
                        DVec3::new(f(offs[0]), f(offs[1]), f(offs[2]))
                    } else {
                        DVec3::new(
                            e.props[xyz[0]].ty.read(&r[offs[0]..], be),
                            e.props[xyz[1]].ty.read(&r[offs[1]..], be),
                            e.props[xyz[2]].ty.read(&r[offs[2]..], be),
                        )
                    };
                    if !p.is_finite() {
                        return Err(MeshError::NonFinite {
                            path: path.to_owned(),
                            index: i,
                            location: format!("byte {}", pos + i * stride),
                        });
                    }
                    bld.vertex(p);
                }
                pos += stride * e.count;
            } else {
                for i in 0..e.count {
                    let start = pos;
                    let mut p = [0.0f64; 3];
                    for (pi, pd) in e.props.iter().enumerate() {
                        let n = step_property(b, &mut pos, pd, be).ok_or_else(|| truncated(i, b.len()))?;
                        if let Some(k) = xyz.iter().position(|&x| x == pi) {
                            p[k] = n;
                        }
                    }
                    let p = DVec3::from(p);
                    if !p.is_finite() {
                        return Err(MeshError::NonFinite { path: path.to_owned(), index: i, location: format!("byte {start}") });
                    }
                    bld.vertex(p);
                }
            }
        } else if is_faces(&e.name) {
            let strip = e.name == "tristrips";
            let lp = face_list_prop(e).unwrap();
            let pd = &e.props[lp];
            // Fast path for the common layout (uchar count, 32-bit indices, nothing else):
            // triangles are copied straight from the mapping; anything else, including every
            // error, takes the general loop below from the first face it cannot handle.
            let mut f0 = 0;
            if !strip && !be && e.props.len() == 1 && pd.list == Some(Scalar::U8) && matches!(pd.ty, Scalar::I32 | Scalar::U32) {
                while f0 < e.count && pos + 13 <= b.len() && b[pos] == 3 {
                    let r = &b[pos + 1..pos + 13];
                    let t = [0, 4, 8].map(|o| u32::from_le_bytes(r[o..o + 4].try_into().unwrap()));
                    if t.iter().any(|&v| v as usize >= nv) {
                        break;
                    }
                    bld.polygon(&t);
                    pos += 13;
                    f0 += 1;
                }
            }
            for f in f0..e.count {
                let start = pos;
                for (pi, pd) in e.props.iter().enumerate() {
                    if pi != lp {
                        step_property(b, &mut pos, pd, be).ok_or_else(|| truncated(f, b.len()))?;
                        continue;
                    }
                    let ct = pd.list.unwrap();
                    if pos + ct.size() > b.len() {
                        return Err(truncated(f, b.len()));
                    }
                    let n = ct.read(&b[pos..], be);
                    pos += ct.size();
                    if !(0.0..=1e6).contains(&n) {
                        return Err(MeshError::Parse {
                            path: path.to_owned(),
                            element: "face".into(),
                            msg: format!("face {f} at byte {start} has corner count {n}"),
                        });
                    }
                    let n = n as usize;
                    let sz = pd.ty.size();
                    if pos + n * sz > b.len() {
                        return Err(truncated(f, b.len()));
                    }
                    idx.clear();
                    for k in 0..n {
                        let v = pd.ty.read(&b[pos + k * sz..], be);
                        if strip && v == -1.0 {
                            idx.push(RESTART);
                            continue;
                        }
                        if !(v >= 0.0 && (v as usize) < nv) {
                            return Err(MeshError::BadIndex {
                                path: path.to_owned(),
                                face: f,
                                location: format!("byte {start}"),
                                vertex: v as i64,
                                count: nv,
                            });
                        }
                        idx.push(v as u32);
                    }
                    pos += n * sz;
                }
                emit(strip, &idx, bld);
            }
        } else if is_camera(e) {
            let (start, mut v) = (pos, [0.0; 3]);
            for i in 0..e.count {
                for pd in &e.props {
                    let x = step_property(b, &mut pos, pd, be).ok_or_else(|| truncated(i, b.len()))?;
                    if let Some(k) = VIEW.iter().position(|n| *n == pd.name).filter(|_| i == 0) {
                        v[k] = x;
                    }
                }
            }
            bld.viewpoint(checked_view(path, v, format!("byte {start}"))?);
        } else if let Some(stride) = fixed {
            match stride.checked_mul(e.count).and_then(|n| pos.checked_add(n)).filter(|&end| end <= b.len()) {
                Some(end) => pos = end,
                None => return Err(truncated(b.len().saturating_sub(pos) / stride.max(1), b.len())),
            }
        } else {
            for i in 0..e.count {
                for pd in &e.props {
                    step_property(b, &mut pos, pd, be).ok_or_else(|| truncated(i, b.len()))?;
                }
            }
        }
    }
    Ok(())
}

/// Steps over one (scalar or list) property at `pos`, returning the scalar value or the list
/// length; `None` when the data ends first.
pub(super) fn step_property(b: &[u8], pos: &mut usize, p: &PropDef, be: bool) -> Option<f64> {
    match p.list {
        None => {
            let v = p.ty.read(b.get(*pos..*pos + p.ty.size())?, be);
            *pos += p.ty.size();
            Some(v)
        }
        Some(ct) => {
            let n = ct.read(b.get(*pos..*pos + ct.size())?, be);
            if n < 0.0 {
                return None;
            }
            let end = (n as usize).checked_mul(p.ty.size())?.checked_add(*pos + ct.size())?;
            if end > b.len() {
                return None;
            }
            *pos = end;
            Some(n)
        }
    }
}

// --- The ply-rs-bw path (ASCII) -----------------------------------------------------------

/// Three scalar properties of a record, by name: a vertex's `x`, `y`, `z` ([`XYZ`]) or a
/// camera's viewpoint ([`VIEW`]).
struct Scalars3<const CAMERA: bool> {
    p: [f64; 3],
}

impl<const CAMERA: bool> PropertyAccess for Scalars3<CAMERA> {
    fn new() -> Self {
        Scalars3 { p: [0.0; 3] }
    }
    fn set_property(&mut self, name: &str, prop: Property) -> PropertyAccessResult {
        let names = if CAMERA { VIEW } else { XYZ };
        let Some(k) = names.iter().position(|n| *n == name) else { return PropertyAccessResult::Ignored };
        match scalar(prop) {
            Some(v) => self.p[k] = v,
            None => return PropertyAccessResult::UnsupportedType,
        }
        PropertyAccessResult::Set
    }
}

/// A scalar property's value; `None` for a list.
fn scalar(prop: Property) -> Option<f64> {
    Some(match prop {
        Property::Char(v) => v as f64,
        Property::UChar(v) => v as f64,
        Property::Short(v) => v as f64,
        Property::UShort(v) => v as f64,
        Property::Int(v) => v as f64,
        Property::UInt(v) => v as f64,
        Property::Float(v) => v as f64,
        Property::Double(v) => v,
        _ => return None,
    })
}

#[derive(Default)]
struct FaceRec {
    /// Indices as i64 so that negative values are caught by our own check.
    idx: Vec<i64>,
}

impl PropertyAccess for FaceRec {
    fn new() -> Self {
        Self::default()
    }
    fn set_property(&mut self, name: &str, prop: Property) -> PropertyAccessResult {
        if name != "vertex_indices" && name != "vertex_index" {
            return PropertyAccessResult::Ignored;
        }
        self.idx = match prop {
            Property::ListChar(v) => v.into_iter().map(i64::from).collect(),
            Property::ListUChar(v) => v.into_iter().map(i64::from).collect(),
            Property::ListShort(v) => v.into_iter().map(i64::from).collect(),
            Property::ListUShort(v) => v.into_iter().map(i64::from).collect(),
            Property::ListInt(v) => v.into_iter().map(i64::from).collect(),
            Property::ListUInt(v) => v.into_iter().map(i64::from).collect(),
            _ => return PropertyAccessResult::UnsupportedType,
        };
        PropertyAccessResult::Set
    }
}

/// Elements we do not use: every property is ignored.
struct Skip;

impl PropertyAccess for Skip {
    fn new() -> Self {
        Skip
    }
}

fn read_with_crate(path: &Path, b: &[u8], h: &Header, bld: &mut impl MeshSink) -> Result<(), MeshError> {
    use ply_rs_bw::parser::{Parser, Reader};
    let (ve, fe) = check_elements(path, h)?;
    xyz_props(path, ve)?;
    let double = ve.props.iter().any(|p| XYZ.contains(&p.name.as_str()) && p.ty == Scalar::F64);
    let mut reader = Reader::new(std::io::BufReader::new(b));
    let vp = Parser::<Scalars3<false>>::new();
    let header = vp.read_header(&mut reader).map_err(|e| MeshError::Header {
        path: path.to_owned(),
        line: e.line().unwrap_or(0),
        msg: e.to_string(),
    })?;
    let nv = ve.count;
    bld.begin(nv, fe.map_or(0, |f| f.count), double);
    // First line of each element's records (ASCII: one record per line).
    let mut first_line = h.lines + 1;
    let perr = |name: &str, e: ply_rs_bw::parser::ParseError| MeshError::Parse {
        path: path.to_owned(),
        element: name.to_owned(),
        msg: e.to_string(),
    };
    for (name, def) in &header.elements {
        match name.as_str() {
            "vertex" => {
                let recs = vp.read_payload_for_element(&mut reader, def, &header).map_err(|e| perr(name, e))?;
                for (i, r) in recs.iter().enumerate() {
                    let p = DVec3::from(r.p);
                    if !p.is_finite() {
                        return Err(MeshError::NonFinite { path: path.to_owned(), index: i, location: record_location(first_line, i) });
                    }
                    bld.vertex(p);
                }
            }
            "face" | "tristrips" => {
                let strip = name == "tristrips";
                let fp = Parser::<FaceRec>::new();
                let recs = fp.read_payload_for_element(&mut reader, def, &header).map_err(|e| perr(name, e))?;
                let mut idx = Vec::new();
                for (f, r) in recs.iter().enumerate() {
                    idx.clear();
                    for &v in &r.idx {
                        if strip && v == -1 {
                            idx.push(RESTART);
                            continue;
                        }
                        if v < 0 || v as usize >= nv {
                            return Err(MeshError::BadIndex {
                                path: path.to_owned(),
                                face: f,
                                location: record_location(first_line, f),
                                vertex: v,
                                count: nv,
                            });
                        }
                        idx.push(v as u32);
                    }
                    emit(strip, &idx, bld);
                }
            }
            "camera" if h.elements.iter().find(|e| e.name == "camera").is_some_and(is_camera) => {
                let recs =
                    Parser::<Scalars3<true>>::new().read_payload_for_element(&mut reader, def, &header).map_err(|e| perr(name, e))?;
                if let Some(r) = recs.first() {
                    bld.viewpoint(checked_view(path, r.p, record_location(first_line, 0))?);
                }
            }
            _ => {
                Parser::<Skip>::new().read_payload_for_element(&mut reader, def, &header).map_err(|e| perr(name, e))?;
            }
        }
        first_line += def.count;
    }
    Ok(())
}

/// ASCII PLY has one record per line.
fn record_location(first_line: usize, i: usize) -> String {
    format!("line {}", first_line + i)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    fn write_tmp(bytes: &[u8]) -> tempfile::NamedTempFile {
        let mut f = tempfile::NamedTempFile::new().unwrap();
        f.write_all(bytes).unwrap();
        f
    }

    const TETRA_ASCII: &str = "ply\nformat ascii 1.0\ncomment test\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\nelement face 2\nproperty list uchar int vertex_indices\nelement camera 1\nproperty float view_px\nend_header\n0 0 0 1\n1 0 0 2\n0 1 0 3\n0 0 1 4\n3 0 2 1\n4 0 1 3 2\n7\n";

    /// Triangle strips (Stanford's originals store faces so): restarts at −1, alternating
    /// corners, turns through repeated vertices dropped; ASCII and binary alike, every triangle
    /// facing +z as the strip does.
    #[test]
    fn tristrips_decode_with_restarts_and_winding() {
        // A 4 × 2 grid of vertices; strip 0 4 1 5 2 6 3 7 covers it with six triangles facing
        // +z; after the restart, 0 4 4 1 is a turn (two degenerate triangles, dropped).
        let verts = "0 1 0\n1 1 0\n2 1 0\n3 1 0\n0 0 0\n1 0 0\n2 0 0\n3 0 0\n";
        let strip = [0i32, 4, 1, 5, 2, 6, 3, 7, -1, 0, 4, 4, 1];
        let head = |fmt: &str| {
            format!(
                "ply\nformat {fmt} 1.0\nelement vertex 8\nproperty float x\nproperty float y\nproperty float z\nelement tristrips 1\nproperty list int int vertex_indices\nend_header\n"
            )
        };
        let ascii = format!("{}{verts}{} {}\n", head("ascii"), strip.len(), strip.map(|v| v.to_string()).join(" "));
        let mut bin = head("binary_little_endian").into_bytes();
        for l in verts.lines() {
            for x in l.split(' ') {
                bin.extend(x.parse::<f32>().unwrap().to_le_bytes());
            }
        }
        bin.extend((strip.len() as i32).to_le_bytes());
        for v in strip {
            bin.extend(v.to_le_bytes());
        }
        for bytes in [ascii.into_bytes(), bin] {
            let f = write_tmp(&bytes);
            let m = read_ply_bytes(f.path(), &bytes).unwrap();
            assert_eq!(m.triangles.len(), 6, "{:?}", m.triangles);
            for t in &m.triangles {
                let [a, b, c] = t.map(|v| m.positions[v as usize]);
                assert!((b - a).cross(c - a).z > 0.0, "triangle {t:?} is reversed");
            }
        }
    }

    /// A range map's `camera` element gives the scanner's viewpoint (its first record; other
    /// properties, such as Stanford's axes and scales, stepped over), in ASCII and binary files,
    /// before or after the faces; a camera without the three view_p properties is ignored, and a
    /// non-finite viewpoint is an error naming the element.
    #[test]
    fn camera_element_gives_the_viewpoint() {
        let head = |fmt: &str, cam: &str| {
            format!(
                "ply\nformat {fmt} 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n{cam}element face 1\nproperty list uchar int vertex_indices\nend_header\n"
            )
        };
        let cam = "element camera 2\nproperty float view_px\nproperty float view_py\nproperty list uchar float extra\nproperty double view_pz\nproperty float scale\n";
        let ascii = format!("{}0 0 0\n1 0 0\n0 1 0\n1.5 -2 2 7 8 3.25 1\n9 9 0 9 9\n3 0 1 2\n", head("ascii", cam));
        let mut bin = head("binary_little_endian", cam).into_bytes();
        for x in [0f32, 0., 0., 1., 0., 0., 0., 1., 0.] {
            bin.extend(x.to_le_bytes());
        }
        for (p, q, z) in [(1.5f32, -2f32, 3.25f64), (9., 9., 9.)] {
            bin.extend(p.to_le_bytes());
            bin.extend(q.to_le_bytes());
            bin.extend([2u8]);
            bin.extend(7f32.to_le_bytes());
            bin.extend(8f32.to_le_bytes());
            bin.extend(z.to_le_bytes());
            bin.extend(1f32.to_le_bytes());
        }
        bin.push(3);
        for v in [0i32, 1, 2] {
            bin.extend(v.to_le_bytes());
        }
        let mut bad = bin.clone();
        let at = head("binary_little_endian", cam).len() + 36;
        bad[at..at + 4].copy_from_slice(&f32::NAN.to_le_bytes());
        for bytes in [ascii.into_bytes(), bin] {
            let m = read_ply_bytes(Path::new("cam.ply"), &bytes).unwrap();
            assert_eq!(m.viewpoint, Some(DVec3::new(1.5, -2.0, 3.25)));
            assert_eq!(m.triangles, vec![[0, 1, 2]]);
        }
        let m = read_ply_bytes(Path::new("t.ply"), TETRA_ASCII.as_bytes()).unwrap();
        assert_eq!(m.viewpoint, None, "a camera with view_px alone");
        let e = read_ply_bytes(Path::new("bad.ply"), &bad).unwrap_err().to_string();
        assert!(e.contains("bad.ply") && e.contains("camera") && e.contains("byte") && e.contains("not finite"), "{e}");
    }

    #[test]
    fn ascii_with_quad_and_unknown_element() {
        let f = write_tmp(TETRA_ASCII.as_bytes());
        let (m, st) = read_ply(f.path()).unwrap();
        assert_eq!(st.path_used, "ply-rs-bw");
        assert_eq!(m.positions.len(), 4);
        assert_eq!(m.triangles, vec![[0, 2, 1], [0, 1, 3], [0, 3, 2]]);
        assert_eq!(m.polygon_count(), 2);
    }

    fn binary(le: bool, double: bool, bad_index: bool, truncate: usize) -> Vec<u8> {
        let fmt = if le { "binary_little_endian" } else { "binary_big_endian" };
        let t = if double { "double" } else { "float" };
        let mut b = format!("ply\nformat {fmt} 1.0\nelement vertex 3\nproperty {t} x\nproperty {t} y\nproperty {t} z\nproperty list uchar uchar junk\nelement face 1\nproperty uchar flags\nproperty list ushort uint vertex_indices\nend_header\n").into_bytes();
        for v in [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.5]] {
            for c in v {
                if double {
                    b.extend(if le { f64::to_le_bytes(c) } else { f64::to_be_bytes(c) });
                } else {
                    b.extend(if le { f32::to_le_bytes(c as f32) } else { f32::to_be_bytes(c as f32) });
                }
            }
            b.extend([2u8, 9, 9]);
        }
        b.push(0);
        b.extend(if le { 3u16.to_le_bytes() } else { 3u16.to_be_bytes() });
        for i in [0u32, 1, if bad_index { 7 } else { 2 }] {
            b.extend(if le { i.to_le_bytes() } else { i.to_be_bytes() });
        }
        b.truncate(b.len() - truncate);
        b
    }

    #[test]
    fn binary_both_endians_and_precisions_agree() {
        for le in [true, false] {
            for double in [true, false] {
                let f = write_tmp(&binary(le, double, false, 0));
                let (m, st) = read_ply(f.path()).unwrap();
                assert_eq!(st.path_used, "mapped");
                assert_eq!(m.triangles, vec![[0, 1, 2]]);
                assert_eq!(m.positions[2], DVec3::new(0.0, 1.0, 0.5));
                assert_eq!(m.double_precision, double);
            }
        }
    }

    #[test]
    fn bad_index_names_face_and_vertex() {
        for le in [true, false] {
            let f = write_tmp(&binary(le, false, true, 0));
            let e = read_ply(f.path()).unwrap_err().to_string();
            assert!(e.contains("face 0") && e.contains("vertex 7") && e.contains("3 vertices") && e.contains("byte"), "{e}");
        }
        let f = write_tmp(TETRA_ASCII.replace("4 0 1 3 2", "4 0 1 3 9").as_bytes());
        let e = read_ply(f.path()).unwrap_err().to_string();
        assert!(e.contains("face 1") && e.contains("vertex 9") && e.contains("line 19"), "{e}");
    }

    #[test]
    fn truncated_file_is_an_error_not_a_panic() {
        let full = binary(true, false, false, 0);
        for cut in 1..30 {
            let f = write_tmp(&binary(true, false, false, cut));
            let e = read_ply(f.path()).unwrap_err().to_string();
            assert!(e.contains("truncated") || e.contains("corner count"), "cut {cut}: {e}");
        }
        let f = write_tmp(&full[..40]);
        assert!(read_ply(f.path()).is_err());
        let e = read_ply(write_tmp(&binary(false, false, false, 5)).path()).unwrap_err().to_string();
        assert!(e.contains("face 0") && e.contains("truncated"), "{e}");
        let f = write_tmp(TETRA_ASCII.replace("0 0 1 4\n", "0 0\n").as_bytes());
        assert!(read_ply(f.path()).is_err());
    }

    /// The mapped fast path (uchar count, int indices) hands every problem to the general loop.
    #[test]
    fn fast_path_errors_name_face_and_byte() {
        let m = crate::mesh::shapes::icosphere(1.0, 1);
        let mut b = Vec::new();
        crate::output::ply::write_mesh(&mut b, m.polygon_mesh(), false).unwrap();
        let (back, _) = read_ply(write_tmp(&b).path()).unwrap();
        assert_eq!(back.triangles, m.triangles);
        let hdr = b.windows(11).position(|w| w == b"end_header\n").unwrap() + 11;
        let face7 = hdr + m.positions.len() * 12 + 7 * 13;
        let mut bad = b.clone();
        bad[face7 + 5..face7 + 9].copy_from_slice(&1000i32.to_le_bytes());
        let e = read_ply(write_tmp(&bad).path()).unwrap_err().to_string();
        assert!(e.contains("face 7") && e.contains("vertex 1000") && e.contains(&format!("byte {face7}")), "{e}");
        let e = read_ply(write_tmp(&b[..b.len() - 3]).path()).unwrap_err().to_string();
        assert!(e.contains(&format!("face {}", m.triangles.len() - 1)) && e.contains("truncated"), "{e}");
    }

    #[test]
    fn garbage_headers() {
        for h in [
            "",
            "obj\n",
            "ply\nformat ascii 1.0\n",
            "ply\nformat foo 1.0\nend_header\n",
            "ply\nformat ascii 1.0\nproperty float x\nend_header\n",
            "ply\nformat ascii 1.0\nelement vertex x\nend_header\n",
        ] {
            let f = write_tmp(h.as_bytes());
            let e = read_ply(f.path()).unwrap_err();
            assert!(matches!(e, MeshError::Header { .. } | MeshError::Missing { .. }), "{h:?}: {e}");
        }
    }
}
