//! Triangle meshes: the in-memory mesh, the borrowed views the pipeline reads, reading mesh
//! files through one dispatch ([`read_mesh`], [`stream_mesh`]), and generated analytic shapes.
//!
//! A [`Mesh`] keeps the original polygons (for output) and their fan triangulation (for the
//! solid). Positions are `f64` world units whatever the file stored; `double_precision` says
//! whether the file used doubles so that output keeps them.
//!
//! **Input formats** plug in at [`MeshSink`]: a reader pushes the counts, the vertices and the
//! polygons into a sink, which builds a [`Mesh`] ([`read_mesh`]) or streams them into a job
//! directory (`job::ingest`). [`stream_mesh`] is the one place that picks the reader for a file:
//! PLY, OBJ, OFF or STL, told from the content, optionally gzip- or zstd-compressed.

pub mod compressed;
pub mod obj_read;
pub mod off_read;
pub mod ply_props;
pub mod ply_read;
pub mod shapes;
pub mod stl_read;
mod text;
pub mod topology;

use glam::DVec3;
use std::path::Path;

pub use ply_read::{MeshError, MeshSink, ReadStats, read_ply};

/// Opens an input for reading, refusing anything but a regular file (a FIFO would block, a
/// device never end). The check is made on the open handle, and the open itself cannot block.
pub fn open_input(path: &Path) -> Result<std::fs::File, MeshError> {
    use std::os::unix::fs::{FileTypeExt, OpenOptionsExt};
    let io = |cause| MeshError::Io { path: path.to_owned(), cause };
    let f = std::fs::OpenOptions::new().read(true).custom_flags(libc::O_NONBLOCK).open(path).map_err(io)?;
    let ft = f.metadata().map_err(io)?.file_type();
    if ft.is_file() {
        return Ok(f);
    }
    let kind = if ft.is_dir() {
        "directory"
    } else if ft.is_fifo() {
        "FIFO"
    } else if ft.is_socket() {
        "socket"
    } else if ft.is_block_device() || ft.is_char_device() {
        "device"
    } else {
        "special file"
    };
    Err(MeshError::NotRegular { path: path.to_owned(), kind })
}

/// Reads a mesh file into memory, with statistics about the read, through [`stream_mesh`].
pub fn read_mesh(path: &Path) -> Result<(Mesh, ReadStats), MeshError> {
    let mut bld = ply_read::Builder::default();
    let stats = stream_mesh(path, &mut bld)?;
    Ok((bld.mesh, stats))
}

/// The mesh formats iicurv reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Kind {
    Ply,
    Obj,
    Off,
    Stl,
}

impl Kind {
    /// The format of `bytes` from its content; the name `path` decides only for a file that
    /// is none of them (`.obj`, `.stl`: that reader's error; else the PLY reader's).
    fn of(path: &Path, bytes: &[u8]) -> Kind {
        let ext = stem_extension(path);
        if bytes.starts_with(b"ply") {
            return Kind::Ply;
        }
        if stl_read::is_ascii(bytes) || stl_read::is_binary(bytes) || ext.as_deref() == Some("stl") {
            return Kind::Stl;
        }
        // The first word of the first line that is not blank or a comment, within 64 KiB.
        let head = &bytes[..bytes.len().min(1 << 16)];
        let first = text::lines(head).map(|(_, l)| l.trim_ascii()).find(|l| !l.is_empty() && !l.starts_with(b"#")).unwrap_or_default();
        let word = text::words(first).next().unwrap_or_default();
        if off_read::is_keyword(word) {
            Kind::Off
        } else if matches!(word, b"v" | b"vn" | b"vt" | b"f" | b"o" | b"g" | b"s" | b"mtllib" | b"usemtl") || ext.as_deref() == Some("obj")
        {
            Kind::Obj
        } else {
            Kind::Ply
        }
    }
}

/// The extension of `path` in lower case, under a `.gz` or `.zst` one.
fn stem_extension(path: &Path) -> Option<String> {
    let e = path.extension()?.to_str()?.to_ascii_lowercase();
    if e == "gz" || e == "zst" {
        return stem_extension(Path::new(path.file_stem()?));
    }
    Some(e)
}

/// The bytes of input `path` mapped (decompressed first when it is gzip or zstd, see
/// [`compressed`]), with the file's size and its compression.
pub fn map_input(path: &Path) -> Result<(memmap2::Mmap, u64, Option<compressed::Compression>), MeshError> {
    let (map, size) = map_raw(path)?;
    Ok(match compressed::Compression::of(&map) {
        Some(c) => (compressed::decompress(path, &map, c)?, size, Some(c)),
        None => (map, size, None),
    })
}

/// The bytes of input `path` as they are on disk, mapped, and the file's size.
fn map_raw(path: &Path) -> Result<(memmap2::Mmap, u64), MeshError> {
    let io = |cause| MeshError::Io { path: path.to_owned(), cause };
    let file = open_input(path)?;
    let size = file.metadata().map_err(io)?.len();
    // SAFETY: the map is read-only and private to this call; a concurrent truncation of the
    // input by another process is outside what any reader can defend against.
    Ok((unsafe { memmap2::Mmap::map(&file) }.map_err(io)?, size))
}

/// The bytes of input `path` through its PLY header's `end_header` line at least: all of it
/// mapped when it is not compressed, else only as much as the header needs decompressed.
pub fn input_head(path: &Path) -> Result<Head, MeshError> {
    let (map, _) = map_raw(path)?;
    Ok(match compressed::Compression::of(&map) {
        Some(c) => Head::Read(compressed::decompress_head(path, &map, c, b"end_header")?),
        None => Head::Mapped(map),
    })
}

/// The start of an input ([`input_head`]).
pub enum Head {
    /// The whole input, mapped.
    Mapped(memmap2::Mmap),
    /// Its start, decompressed.
    Read(Vec<u8>),
}

impl std::ops::Deref for Head {
    type Target = [u8];
    fn deref(&self) -> &[u8] {
        match self {
            Head::Mapped(m) => m,
            Head::Read(v) => v,
        }
    }
}

/// Streams a mesh file into `sink` without building a mesh (see [`MeshSink`]): the one reader
/// dispatch every command goes through. The format is told from the content: PLY, OBJ, OFF or
/// STL (binary or ASCII), each optionally compressed with gzip or zstd ([`compressed`]).
pub fn stream_mesh(path: &Path, sink: &mut impl MeshSink) -> Result<ReadStats, MeshError> {
    let t0 = std::time::Instant::now();
    let (bytes, size, compression) = map_input(path)?;
    let mut stats = stream_bytes(path, &bytes, sink)?;
    (stats.bytes, stats.seconds, stats.compression) = (size, t0.elapsed().as_secs_f64(), compression.map(|c| c.name()));
    Ok(stats)
}

/// A mesh from the bytes of a mesh file in memory (uncompressed; any format [`stream_mesh`]
/// reads); `path` names it in errors and may decide the format (`.obj`, `.stl`).
pub fn read_mesh_bytes(path: &Path, bytes: &[u8]) -> Result<Mesh, MeshError> {
    let mut bld = ply_read::Builder::default();
    stream_bytes(path, bytes, &mut bld)?;
    Ok(bld.mesh)
}

/// The reader dispatch over a file's (uncompressed) bytes.
fn stream_bytes(path: &Path, bytes: &[u8], sink: &mut impl MeshSink) -> Result<ReadStats, MeshError> {
    let mut counted = ply_read::SkipCounter { inner: sink, skipped: 0 };
    let (path_used, welded) = match Kind::of(path, bytes) {
        // The PLY reader counts its own skipped faces.
        Kind::Ply => return ply_read::stream_ply_bytes(path, bytes, counted.inner),
        Kind::Obj => (obj_read::stream(path, bytes, &mut counted).map(|_| "obj")?, None),
        Kind::Off => (off_read::stream(path, bytes, &mut counted).map(|_| "off")?, None),
        Kind::Stl => ("stl", Some(stl_read::stream(path, bytes, &mut counted)?)),
    };
    Ok(ReadStats { path_used, welded, bytes: bytes.len() as u64, skipped_faces: counted.skipped, ..Default::default() })
}

/// A polygon mesh as output writers stream it: positions and the original polygons, held in
/// memory ([`Mesh::polygon_mesh`]) or mapped from a job directory.
pub struct PolygonMesh<'a, P: Iterator<Item = &'a [u32]>> {
    /// Vertex positions, world units.
    pub positions: &'a [DVec3],
    /// Whether coordinates are written as `double`.
    pub double_precision: bool,
    /// Number of polygons `polygons` yields.
    pub polygon_count: usize,
    /// The polygons, in file order.
    pub polygons: P,
}

/// Positions and triangles borrowed from memory or from memory-mapped job files: what the
/// pipeline needs of a mesh.
#[derive(Clone, Copy, Debug)]
pub struct MeshView<'a> {
    /// Vertex positions, world units.
    pub positions: &'a [DVec3],
    /// Fan triangles, indices into `positions`.
    pub triangles: &'a [[u32; 3]],
    /// Per vertex, its connected piece ([`topology::Patches::pieces`]); empty where not known.
    pub pieces: &'a [u32],
}

impl MeshView<'_> {
    /// Axis-aligned bounding box (world units) of the vertices referenced by a triangle
    /// (empty box, lo > hi, when there are none). Parallel; min and max make it exact in any order.
    pub fn bbox(&self) -> (DVec3, DVec3) {
        use rayon::prelude::*;
        let empty = || (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
        self.triangles
            .par_iter()
            .fold(empty, |(lo, hi), t| {
                t.iter().fold((lo, hi), |(lo, hi), &v| (lo.min(self.positions[v as usize]), hi.max(self.positions[v as usize])))
            })
            .reduce(empty, |a, b| (a.0.min(b.0), a.1.max(b.1)))
    }

    /// Marks the vertices that some triangle uses.
    pub fn referenced(&self) -> Vec<bool> {
        let mut used = vec![false; self.positions.len()];
        self.triangles.iter().flatten().for_each(|&v| used[v as usize] = true);
        used
    }

    /// The triangles' total area, world units²: summed in parallel over fixed runs of
    /// triangles, the runs' sums added in order, so that it is the same for any threads.
    pub fn area(&self) -> f64 {
        use rayon::prelude::*;
        let p = |i: u32| self.positions[i as usize];
        let runs: Vec<f64> = self
            .triangles
            .par_chunks(1 << 16)
            .map(|run| run.iter().map(|t| 0.5 * (p(t[1]) - p(t[0])).cross(p(t[2]) - p(t[0])).length()).sum())
            .collect();
        runs.iter().sum()
    }
}

/// A polygon mesh in world units.
#[derive(Clone, Debug, Default)]
pub struct Mesh {
    /// Vertex positions (world units).
    pub positions: Vec<DVec3>,
    /// Fan-triangulated faces: indices into `positions`, counter-clockwise seen from outside.
    pub triangles: Vec<[u32; 3]>,
    /// Original polygons in CSR form: polygon `f` is `poly_indices[poly_start[f]..poly_start[f+1]]`.
    pub poly_start: Vec<u32>,
    /// Vertex indices of all polygons, concatenated.
    pub poly_indices: Vec<u32>,
    /// Whether the source stored coordinates as `double`.
    pub double_precision: bool,
    /// The scanner's viewpoint of a range map (world units), from a PLY `camera` element.
    pub viewpoint: Option<DVec3>,
}

impl Mesh {
    /// Builds a mesh from triangles only (the polygons are the triangles).
    pub fn from_triangles(positions: Vec<DVec3>, triangles: Vec<[u32; 3]>) -> Mesh {
        let poly_start = (0..=triangles.len() as u32).map(|f| 3 * f).collect();
        let poly_indices = triangles.iter().flatten().copied().collect();
        Mesh { positions, triangles, poly_start, poly_indices, double_precision: false, viewpoint: None }
    }

    /// Number of original polygons.
    pub fn polygon_count(&self) -> usize {
        self.poly_start.len().saturating_sub(1)
    }

    /// The positions and triangles, as the pipeline reads them.
    pub fn view(&self) -> MeshView<'_> {
        MeshView { positions: &self.positions, triangles: &self.triangles, pieces: &[] }
    }

    /// Axis-aligned bounding box (world units) of the vertices referenced by a triangle.
    pub fn bbox(&self) -> (DVec3, DVec3) {
        self.view().bbox()
    }

    /// Length of the bounding-box diagonal (world units).
    pub fn bbox_diagonal(&self) -> f64 {
        let (lo, hi) = self.bbox();
        if lo.x > hi.x { 0.0 } else { (hi - lo).length() }
    }

    /// The mesh as output writers stream it.
    pub fn polygon_mesh(&self) -> PolygonMesh<'_, impl Iterator<Item = &[u32]>> {
        let polys = self.poly_start.windows(2).map(|w| &self.poly_indices[w[0] as usize..w[1] as usize]);
        PolygonMesh {
            positions: &self.positions,
            double_precision: self.double_precision,
            polygon_count: self.polygon_count(),
            polygons: polys,
        }
    }

    /// Marks the vertices that some triangle uses ([`MeshView::referenced`]).
    pub fn referenced(&self) -> Vec<bool> {
        self.view().referenced()
    }

    /// Area-weighted vertex normals (unit, outward for an outward-oriented mesh; zero for
    /// unreferenced vertices).
    pub fn vertex_normals(&self) -> Vec<DVec3> {
        let mut n = vec![DVec3::ZERO; self.positions.len()];
        for t in &self.triangles {
            let [a, b, c] = t.map(|v| self.positions[v as usize]);
            let f = (b - a).cross(c - a);
            for &v in t {
                n[v as usize] += f;
            }
        }
        n.iter().map(|x| x.normalize_or_zero()).collect()
    }

    /// The same mesh with each vertex moved along its normal by seeded Gaussian noise of
    /// standard deviation `sigma` (a range scanner's error is mostly along the line of sight).
    pub fn with_normal_noise(&self, sigma: f64, seed: u64) -> Mesh {
        let mut rng = shapes::SplitMix(seed);
        let mut m = self.clone();
        for (p, n) in m.positions.iter_mut().zip(self.vertex_normals()) {
            *p += n * (sigma * rng.normal());
        }
        m
    }

    /// The same mesh moved by `x -> rot * (s * x) + t`; used by invariance tests.
    pub fn transformed(&self, s: f64, rot: glam::DMat3, t: DVec3) -> Mesh {
        let mut m = self.clone();
        for p in &mut m.positions {
            *p = rot * (*p * s) + t;
        }
        m
    }
}
