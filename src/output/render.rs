//! A PNG preview of one field of a result, rendered in software with no display: four
//! orthographic views (front, side, top, and an oblique one) of the mesh, each vertex coloured by
//! the diverging map of [`super::view`] (the same colours as the PLY's), Gouraud-interpolated and
//! shaded by a headlight; vertices with no value or flagged in the [`super::view::NEUTRAL`]
//! grey; curves (PLY or OBJ) drawn over the surface where it does not hide them; and a colour bar with the
//! field's name, unit and range.
//!
//! Each view rasterises every triangle once into its own depth buffer (the views in parallel), so
//! a mesh of millions of triangles takes well under a second per view and core (the 4.9M-triangle
//! torus: 0.8 s for the four views on two cores).

use super::view::{NEUTRAL, diverging};
use crate::mesh::MeshView;
use glam::{DVec2, DVec3};
use rayon::prelude::*;

/// What to draw: the mesh, a value per vertex (NaN: none), which vertices are flagged, the value
/// mapped to the colour map's ends, the colour bar's title, and polylines to draw over it.
pub struct Scene<'a> {
    /// The mesh.
    pub mesh: MeshView<'a>,
    /// One value per vertex (NaN where there is none).
    pub values: &'a [f32],
    /// Vertices drawn grey whatever their value.
    pub flagged: &'a [bool],
    /// |value| mapped to the map's ends.
    pub range: f32,
    /// The colour bar's title (the field and its unit).
    pub title: String,
    /// Polylines drawn over the surface.
    pub curves: &'a [Vec<DVec3>],
}

/// An RGB image, row major.
pub struct Image {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// Three bytes per pixel.
    pub rgb: Vec<u8>,
}

const BACKGROUND: [u8; 3] = [255, 255, 255];
const INK: [u8; 3] = [20, 20, 20];

impl Image {
    fn new(width: usize, height: usize) -> Image {
        Image { width, height, rgb: BACKGROUND.repeat(width * height) }
    }

    fn put(&mut self, x: usize, y: usize, c: [u8; 3]) {
        if x < self.width && y < self.height {
            let o = 3 * (y * self.width + x);
            self.rgb[o..o + 3].copy_from_slice(&c);
        }
    }

    /// The pixel at (x, y).
    pub fn get(&self, x: usize, y: usize) -> [u8; 3] {
        let o = 3 * (y * self.width + x);
        [self.rgb[o], self.rgb[o + 1], self.rgb[o + 2]]
    }

    /// `text` in the 8×8 font at `scale`, top left at (x, y).
    fn text(&mut self, x: usize, y: usize, text: &str, scale: usize) {
        for (i, ch) in text.chars().enumerate() {
            let glyph = font8x8::legacy::BASIC_LEGACY.get(ch as usize).copied().unwrap_or([0; 8]);
            for (r, bits) in glyph.iter().enumerate() {
                for c in 0..8 {
                    if bits >> c & 1 == 1 {
                        for (dy, dx) in (0..scale).flat_map(|a| (0..scale).map(move |b| (a, b))) {
                            self.put(x + (8 * i + c) * scale + dx, y + r * scale + dy, INK);
                        }
                    }
                }
            }
        }
    }

    /// Copies `src` with its top left at (x, y).
    fn blit(&mut self, src: &Image, x: usize, y: usize) {
        for r in 0..src.height {
            let (a, b) = (3 * ((y + r) * self.width + x), 3 * r * src.width);
            self.rgb[a..a + 3 * src.width].copy_from_slice(&src.rgb[b..b + 3 * src.width]);
        }
    }

    /// The image as PNG.
    pub fn write_png(&self, w: &mut dyn std::io::Write) -> std::io::Result<()> {
        let mut e = png::Encoder::new(w, self.width as u32, self.height as u32);
        e.set_color(png::ColorType::Rgb);
        e.set_depth(png::BitDepth::Eight);
        let mut w = e.write_header().map_err(std::io::Error::other)?;
        w.write_image_data(&self.rgb).map_err(std::io::Error::other)
    }
}

/// A view: the direction it looks along (from the eye into the scene), the screen's up, its name.
const VIEWS: [([f64; 3], [f64; 3], &str); 4] = [
    ([0.0, 1.0, 0.0], [0.0, 0.0, 1.0], "front"),
    ([-1.0, 0.0, 0.0], [0.0, 0.0, 1.0], "side"),
    ([0.0, 0.0, -1.0], [0.0, 1.0, 0.0], "top"),
    ([-1.0, 1.0, -1.0], [0.0, 0.0, 1.0], "oblique"),
];

/// One view of `scene` in a square of `size` pixels.
fn view(scene: &Scene, colours: &[[f32; 3]], dir: DVec3, up: DVec3, size: usize) -> Image {
    let f = dir.normalize();
    let right = f.cross(up).normalize();
    let up = right.cross(f);
    let (lo, hi) = scene.mesh.bbox();
    let centre = 0.5 * (lo + hi);
    let half = 0.5 * (hi - lo).length().max(f64::MIN_POSITIVE);
    // Screen coordinates: the bounding sphere fits the square with a small margin.
    let scale = 0.47 * size as f64 / half;
    let project = |p: DVec3| {
        let d = p - centre;
        (DVec2::new(0.5 * size as f64 + d.dot(right) * scale, 0.5 * size as f64 - d.dot(up) * scale), d.dot(f))
    };
    let mut img = Image::new(size, size);
    let mut depth = vec![f64::INFINITY; size * size];
    for tri in scene.mesh.triangles {
        let p = tri.map(|v| scene.mesh.positions[v as usize]);
        let n = (p[1] - p[0]).cross(p[2] - p[0]).normalize_or_zero();
        let shade = (0.3 + 0.7 * n.dot(f).abs()) as f32;
        let s = p.map(project);
        let area = (s[1].0 - s[0].0).perp_dot(s[2].0 - s[0].0);
        if area.abs() < 1e-12 {
            continue;
        }
        let (min, max) = (s[0].0.min(s[1].0).min(s[2].0), s[0].0.max(s[1].0).max(s[2].0));
        let (x0, y0) = (min.x.floor().max(0.0) as usize, min.y.floor().max(0.0) as usize);
        let (x1, y1) = ((max.x.ceil() as usize).min(size - 1), (max.y.ceil() as usize).min(size - 1));
        for y in y0..=y1 {
            for x in x0..=x1 {
                let q = DVec2::new(x as f64 + 0.5, y as f64 + 0.5);
                let w = [
                    (s[2].0 - s[1].0).perp_dot(q - s[1].0),
                    (s[0].0 - s[2].0).perp_dot(q - s[2].0),
                    (s[1].0 - s[0].0).perp_dot(q - s[0].0),
                ]
                .map(|e| e / area);
                if w.iter().any(|&b| b < 0.0) {
                    continue;
                }
                let z = w[0] * s[0].1 + w[1] * s[1].1 + w[2] * s[2].1;
                let at = y * size + x;
                if z < depth[at] {
                    depth[at] = z;
                    let c: [f32; 3] = std::array::from_fn(|k| {
                        (w[0] as f32 * colours[tri[0] as usize][k]
                            + w[1] as f32 * colours[tri[1] as usize][k]
                            + w[2] as f32 * colours[tri[2] as usize][k])
                            * shade
                    });
                    img.put(x, y, c.map(|v| v.round().clamp(0.0, 255.0) as u8));
                }
            }
        }
    }
    // Curves: drawn where they are not behind the surface (within 1% of the size).
    let tolerance = 0.02 * half;
    for curve in scene.curves {
        for seg in curve.windows(2) {
            let (a, b) = (project(seg[0]), project(seg[1]));
            let steps = (b.0 - a.0).length().ceil().max(1.0) as usize;
            for i in 0..=steps {
                let t = i as f64 / steps as f64;
                let (q, z) = (a.0.lerp(b.0, t), a.1 + t * (b.1 - a.1));
                let (x, y) = (q.x as usize, q.y as usize);
                if q.x >= 0.0 && q.y >= 0.0 && x < size && y < size && z <= depth[y * size + x] + tolerance {
                    img.put(x, y, INK);
                }
            }
        }
    }
    img
}

/// Renders `scene`: four views of `size` pixels each (at least 128) in a 2 × 2 grid, their
/// names, and the colour bar to their right.
pub fn render(scene: &Scene, size: usize) -> Image {
    let size = size.max(128);
    let colours: Vec<[f32; 3]> = scene
        .values
        .iter()
        .zip(scene.flagged)
        .map(|(&v, &f)| if f || v.is_nan() { NEUTRAL } else { diverging(v / scene.range) }.map(|c| c as f32))
        .collect();
    let views: Vec<Image> = VIEWS.par_iter().map(|&(d, u, _)| view(scene, &colours, DVec3::from(d), DVec3::from(u), size)).collect();
    let bar = 260;
    let mut out = Image::new(2 * size + bar, 2 * size);
    for (i, (v, (_, _, name))) in views.iter().zip(VIEWS).enumerate() {
        let (x, y) = ((i % 2) * size, (i / 2) * size);
        out.blit(v, x, y);
        out.text(x + 8, y + 8, name, 2);
    }
    // The colour bar: +range at the top, −range at the bottom, and the neutral swatch.
    let (bx, top) = (2 * size + 24, 48);
    let height = (2 * size).saturating_sub(top + 112).max(16);
    out.text(2 * size + 8, 16, &scene.title, 1);
    for y in 0..height {
        let t = 1.0 - 2.0 * y as f32 / (height - 1) as f32;
        for x in 0..32 {
            out.put(bx + x, top + y, diverging(t));
        }
    }
    let label = |x: f32| if (1e-3..1e4).contains(&x.abs()) { format!("{x:+.4}") } else { format!("{x:+.3e}") };
    for (t, label) in [(1.0f32, label(scene.range)), (0.0, "0".into()), (-1.0, label(-scene.range))] {
        let y = top + ((1.0 - t) / 2.0 * (height - 1) as f32) as usize;
        for x in 32..40 {
            out.put(bx + x, y, INK);
        }
        out.text(bx + 44, y.saturating_sub(4), &label, 1);
    }
    let sw = top + height + 40;
    for y in sw..sw + 20 {
        for x in 0..32 {
            out.put(bx + x, y, NEUTRAL);
        }
    }
    out.text(bx + 40, sw + 6, "no value / flagged", 1);
    out
}

/// The unit of a field, from its name in the result schema (curvatures 1/length, K 1/length²,
/// the offset a length; the rest have none).
pub fn unit(name: &str) -> &'static str {
    let field = name.split('_').nth(1).unwrap_or(name);
    match field {
        "k1" | "k2" | "H" | "Hball" | "Hsphere" | "Hbary" => "1/unit",
        "K" => "1/unit^2",
        "offset" => "unit",
        _ => "",
    }
}

/// Why a preview could not be made.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// The result or curves file could not be read.
    #[error(transparent)]
    Mesh(#[from] crate::mesh::MeshError),
    /// The field is not in the result.
    #[error(transparent)]
    Field(#[from] super::view::NoField),
}

/// Renders field `field` (an output name or a short one, [`super::view::column`]) of the result
/// file `result`, with the curves of the file `curves` (`iicurv curves` output, PLY or OBJ) over
/// it, in views of `size` pixels.
pub fn render_result(result: &std::path::Path, field: &str, curves: Option<&std::path::Path>, size: usize) -> Result<Image, RenderError> {
    let (props, names) = crate::store::schema::result_names(result)?;
    let name = names[super::view::find(&names, "field", field)?].clone();
    let cover = super::view::cover_of(&name).filter(|c| names.contains(c));
    let wanted: Vec<String> = std::iter::once(name.clone()).chain(cover.clone()).collect();
    let (_, cols) = crate::store::schema::result_columns(result, &props, &wanted)?;
    let flagged: Vec<bool> = match cols.get(1) {
        Some(c) => c.iter().map(|&x| (x as f64) < crate::store::schema::COVERED).collect(),
        None => vec![false; cols[0].len()],
    };
    let (mesh, _) = crate::mesh::read_mesh(result)?;
    let lines = match curves {
        Some(p) => super::curves::read_polylines(p)?,
        None => Vec::new(),
    };
    let range = super::view::symmetric_range(cols[0].iter().zip(&flagged).filter(|(_, f)| !**f).map(|(v, _)| *v));
    let u = unit(&name);
    let title = if u.is_empty() { name.clone() } else { format!("{name} [{u}]") };
    let scene = Scene { mesh: mesh.view(), values: &cols[0], flagged: &flagged, range, title, curves: &lines };
    Ok(render(&scene, size))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A triangle with no values and one flagged draw grey (equal channels, shaded), one with
    /// values the map's colour; the views are centred, the bar is at the right.
    #[test]
    fn missing_and_flagged_values_are_grey() {
        let positions = [DVec3::ZERO, DVec3::X, DVec3::Y, DVec3::new(1.0, 1.0, 0.0)];
        let triangles = [[0, 1, 2], [1, 3, 2]];
        let mesh = MeshView { positions: &positions, triangles: &triangles, pieces: &[] };
        for (values, flagged, grey) in [([f32::NAN; 4], [false; 4], true), ([1.0; 4], [true; 4], true), ([1.0; 4], [false; 4], false)] {
            let scene = Scene { mesh, values: &values, flagged: &flagged, range: 1.0, title: "t".into(), curves: &[] };
            let img = render(&scene, 128);
            assert_eq!((img.width, img.height), (2 * 128 + 260, 256));
            // The top view looks down on the square: its centre pixel is surface.
            let [r, g, b] = img.get(64, 128 + 64);
            assert_ne!([r, g, b], BACKGROUND);
            assert_eq!(r == g && g == b, grey, "{r} {g} {b}");
        }
    }
}
