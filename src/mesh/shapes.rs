//! Generated closed surfaces with known exact curvature: sphere, ellipsoid, torus, capped
//! cylinder. Vertices lie exactly on the smooth surface (up to `f64` rounding); faces are
//! oriented with outward normals. Used by `iicurv demo`, the tests and the benchmarks.

use super::Mesh;
use glam::DVec3;
use std::collections::HashMap;
use std::f64::consts::PI;

/// An analytic closed surface.
#[derive(Clone, Copy, Debug)]
pub enum Shape {
    /// Sphere of the given radius centred at the origin.
    Sphere {
        /// Radius.
        radius: f64,
    },
    /// Ellipsoid x²/a² + y²/b² + z²/c² = 1.
    Ellipsoid {
        /// Semi-axis along x.
        a: f64,
        /// Semi-axis along y.
        b: f64,
        /// Semi-axis along z.
        c: f64,
    },
    /// Torus around the z axis.
    Torus {
        /// Distance from the axis to the tube centre.
        major: f64,
        /// Tube radius.
        minor: f64,
    },
    /// Cylinder around the z axis for |z| ≤ length/2, closed by flat caps.
    Cylinder {
        /// Radius.
        radius: f64,
        /// Length along z.
        length: f64,
    },
    /// The cube [−half, half]³ grown by `radius` (its Minkowski sum with a ball): flat faces,
    /// edges rounded to cylinders of `radius`, corners to spheres; for feature detection.
    RoundedCube {
        /// Half the inner cube's side.
        half: f64,
        /// Radius of the rounding.
        radius: f64,
    },
}

impl Shape {
    /// Triangulates the surface with edges of about `edge` world units.
    pub fn mesh(&self, edge: f64) -> Mesh {
        match *self {
            Shape::Sphere { radius } => icosphere(radius, ico_level(radius, edge)),
            Shape::Ellipsoid { a, b, c } => {
                let mut m = icosphere(1.0, ico_level(a.max(b).max(c), edge));
                for p in &mut m.positions {
                    *p *= DVec3::new(a, b, c);
                }
                m
            }
            Shape::Torus { major, minor } => {
                torus(major, minor, (2.0 * PI * (major + minor) / edge).ceil() as usize, (2.0 * PI * minor / edge).ceil() as usize)
            }
            Shape::Cylinder { radius, length } => capped_cylinder(
                radius,
                length,
                (2.0 * PI * radius / edge).ceil() as usize,
                (length / edge).ceil() as usize,
                (radius / edge).ceil() as usize,
            ),
            Shape::RoundedCube { half, radius } => rounded_cube(half, radius, edge),
        }
    }

    /// Exact principal curvatures (k1 ≥ k2, convex positive) at a point `p` on the surface, and
    /// the unit direction of k1 where it is defined. `None` where curvature is undefined (the
    /// cylinder's cap rims) or for points within `margin` of such places.
    pub fn exact(&self, p: DVec3, margin: f64) -> Option<(f64, f64, Option<DVec3>)> {
        match *self {
            Shape::Sphere { radius } => Some((1.0 / radius, 1.0 / radius, None)),
            Shape::Ellipsoid { a, b, c } => {
                // Gaussian and mean curvature of an ellipsoid (outward normal, convex positive):
                // K = 1/(a²b²c² q²), H = (a²+b²+c²−|p|²)/(2a²b²c² q^{3/2}), q = Σ x_i²/a_i⁴.
                let (a2, b2, c2) = (a * a, b * b, c * c);
                let q = p.x * p.x / (a2 * a2) + p.y * p.y / (b2 * b2) + p.z * p.z / (c2 * c2);
                let k = 1.0 / (a2 * b2 * c2 * q * q);
                let h = (a2 + b2 + c2 - p.length_squared()) / (2.0 * a2 * b2 * c2 * q.powf(1.5));
                let d = (h * h - k).max(0.0).sqrt();
                Some((h + d, h - d, None))
            }
            Shape::Torus { major, minor } => {
                let rho = (p.x * p.x + p.y * p.y).sqrt();
                let cos_v = (rho - major) / minor;
                // Tube direction (around the tube) has 1/minor; the other cos v/(R + a cos v).
                let u = DVec3::new(-p.y, p.x, 0.0) / rho;
                let radial = DVec3::new(p.x, p.y, 0.0) / rho;
                let n = (radial * (rho - major) + DVec3::Z * p.z) / minor;
                let d1 = n.cross(u).normalize();
                Some((1.0 / minor, cos_v / (major + minor * cos_v), Some(d1)))
            }
            Shape::Cylinder { radius, length } => {
                if p.z.abs() > length / 2.0 - margin {
                    return None;
                }
                let t = DVec3::new(-p.y, p.x, 0.0).normalize();
                Some((1.0 / radius, 0.0, Some(t)))
            }
            Shape::RoundedCube { half, radius } => {
                // Undefined where a face meets a rounded edge (|p_i| = half for some i).
                if (0..3).any(|i| (p[i].abs() - half).abs() < margin) {
                    return None;
                }
                let out: Vec<usize> = (0..3).filter(|&i| p[i].abs() > half).collect();
                match out.len() {
                    1 => Some((0.0, 0.0, None)),
                    2 => {
                        let axis = (0..3).find(|i| !out.contains(i)).unwrap();
                        let n = (p - p.clamp(DVec3::splat(-half), DVec3::splat(half))).normalize();
                        let mut e = DVec3::ZERO;
                        e[axis] = 1.0;
                        Some((1.0 / radius, 0.0, Some(n.cross(e))))
                    }
                    _ => Some((1.0 / radius, 1.0 / radius, None)),
                }
            }
        }
    }

    /// RMS errors of k1 and k2 against the exact curvature at `positions`, relative to the
    /// largest |k| over the compared points, and the number compared. `k(v)` gives the
    /// estimate at point v (`None`: no value, not compared); points within `margin` of a place
    /// where the curvature is undefined are left out.
    pub fn rms_error(&self, positions: &[DVec3], k: impl Fn(usize) -> Option<(f64, f64)>, margin: f64) -> (f64, f64, usize) {
        let (mut e1, mut e2, mut kmax, mut n) = (0.0, 0.0, 0.0f64, 0usize);
        for (v, p) in positions.iter().enumerate() {
            let Some((k1, k2, _)) = self.exact(*p, margin) else { continue };
            let Some((a, b)) = k(v) else { continue };
            e1 += (a - k1).powi(2);
            e2 += (b - k2).powi(2);
            kmax = kmax.max(k1.abs()).max(k2.abs());
            n += 1;
        }
        let n1 = n.max(1) as f64;
        ((e1 / n1).sqrt() / kmax, (e2 / n1).sqrt() / kmax, n)
    }

    /// For a rounded cube: the distance from `p` to the nearest edge of the inner cube (the axis
    /// of a rounded edge), and whether `p` is within `corner` of an inner corner. `None` for
    /// other shapes.
    pub fn crease_distance(&self, p: DVec3, corner: f64) -> Option<(f64, bool)> {
        let Shape::RoundedCube { half, .. } = *self else { return None };
        let near_corner = (p.abs() - DVec3::splat(half)).length() < corner;
        // The nearest inner edge: the two largest |p_i| pushed to ±half, the third clamped.
        let a = p.abs();
        let mut d = f64::INFINITY;
        for axis in 0..3 {
            let (i, j) = ((axis + 1) % 3, (axis + 2) % 3);
            let along = (a[axis] - half).max(0.0);
            d = d.min(((a[i] - half).powi(2) + (a[j] - half).powi(2) + along * along).sqrt());
        }
        Some((d, near_corner))
    }
}

fn ico_level(radius: f64, edge: f64) -> u32 {
    ((1.05 * radius / edge).log2().ceil().max(0.0)) as u32
}

/// Subdivided icosahedron on a sphere of `radius`: 10·4^level + 2 vertices.
pub fn icosphere(radius: f64, level: u32) -> Mesh {
    let t = (1.0 + 5f64.sqrt()) / 2.0;
    let mut pos: Vec<DVec3> = [
        [-1.0, t, 0.0],
        [1.0, t, 0.0],
        [-1.0, -t, 0.0],
        [1.0, -t, 0.0],
        [0.0, -1.0, t],
        [0.0, 1.0, t],
        [0.0, -1.0, -t],
        [0.0, 1.0, -t],
        [t, 0.0, -1.0],
        [t, 0.0, 1.0],
        [-t, 0.0, -1.0],
        [-t, 0.0, 1.0],
    ]
    .iter()
    .map(|v| DVec3::from(*v).normalize())
    .collect();
    let mut tris: Vec<[u32; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    for _ in 0..level {
        let mut mid: HashMap<(u32, u32), u32> = HashMap::new();
        let mut next = Vec::with_capacity(tris.len() * 4);
        let mut m = |a: u32, b: u32, pos: &mut Vec<DVec3>| {
            *mid.entry((a.min(b), a.max(b))).or_insert_with(|| {
                pos.push(((pos[a as usize] + pos[b as usize]) * 0.5).normalize());
                pos.len() as u32 - 1
            })
        };
        for [a, b, c] in tris {
            let ab = m(a, b, &mut pos);
            let bc = m(b, c, &mut pos);
            let ca = m(c, a, &mut pos);
            next.extend([[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
        }
        tris = next;
    }
    for p in &mut pos {
        *p *= radius;
    }
    orient_outward(&pos, &mut tris);
    Mesh::from_triangles(pos, tris)
}

/// Torus around z with `nu` segments around the axis and `nv` around the tube.
pub fn torus(major: f64, minor: f64, nu: usize, nv: usize) -> Mesh {
    let mut pos = Vec::with_capacity(nu * nv);
    for i in 0..nu {
        let u = 2.0 * PI * i as f64 / nu as f64;
        for j in 0..nv {
            let v = 2.0 * PI * j as f64 / nv as f64;
            let rho = major + minor * v.cos();
            pos.push(DVec3::new(rho * u.cos(), rho * u.sin(), minor * v.sin()));
        }
    }
    let id = |i: usize, j: usize| ((i % nu) * nv + (j % nv)) as u32;
    let mut tris = Vec::with_capacity(2 * nu * nv);
    for i in 0..nu {
        for j in 0..nv {
            tris.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
            tris.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
        }
    }
    // Orientation by the tube: the normal must point away from the tube's centre line.
    for t in &mut tris {
        let [a, b, c] = t.map(|v| pos[v as usize]);
        let cen = (a + b + c) / 3.0;
        let rho = (cen.x * cen.x + cen.y * cen.y).sqrt();
        let axis = DVec3::new(cen.x, cen.y, 0.0) * (major / rho);
        if (b - a).cross(c - a).dot(cen - axis) < 0.0 {
            t.swap(1, 2);
        }
    }
    Mesh::from_triangles(pos, tris)
}

/// Cylinder of `radius`, |z| ≤ length/2, with flat caps of concentric rings.
pub fn capped_cylinder(radius: f64, length: f64, nt: usize, nz: usize, nr: usize) -> Mesh {
    capped_frustum(radius, radius, length, nt, nz, nr)
}

/// Truncated cone around z, radius `r0` at z = −length/2 and `r1` at +length/2, |z| ≤ length/2,
/// with flat caps of concentric rings (`r0 = r1`: a cylinder). Its rulings are straight lines.
pub fn capped_frustum(r0: f64, r1: f64, length: f64, nt: usize, nz: usize, nr: usize) -> Mesh {
    let nr = nr.max(1);
    let mut pos = Vec::new();
    let ring = |pos: &mut Vec<DVec3>, rad: f64, z: f64| -> u32 {
        let start = pos.len() as u32;
        for i in 0..nt {
            let a = 2.0 * PI * i as f64 / nt as f64;
            pos.push(DVec3::new(rad * a.cos(), rad * a.sin(), z));
        }
        start
    };
    let mut tris = Vec::new();
    let quad = |tris: &mut Vec<[u32; 3]>, r0: u32, r1: u32| {
        for i in 0..nt as u32 {
            let j = (i + 1) % nt as u32;
            tris.push([r0 + i, r0 + j, r1 + j]);
            tris.push([r0 + i, r1 + j, r1 + i]);
        }
    };
    // Rings from the bottom centre, out along the bottom cap, up the side, in along the top.
    let bottom_centre = pos.len() as u32;
    pos.push(DVec3::new(0.0, 0.0, -length / 2.0));
    let mut rings = Vec::new();
    for k in 1..=nr {
        rings.push(ring(&mut pos, r0 * k as f64 / nr as f64, -length / 2.0));
    }
    for k in 1..=nz {
        let f = k as f64 / nz as f64;
        rings.push(ring(&mut pos, r0 + (r1 - r0) * f, -length / 2.0 + length * f));
    }
    for k in (1..nr).rev() {
        rings.push(ring(&mut pos, r1 * k as f64 / nr as f64, length / 2.0));
    }
    let top_centre = pos.len() as u32;
    pos.push(DVec3::new(0.0, 0.0, length / 2.0));
    for i in 0..nt as u32 {
        let j = (i + 1) % nt as u32;
        tris.push([bottom_centre, rings[0] + i, rings[0] + j]);
        tris.push([top_centre, rings[rings.len() - 1] + j, rings[rings.len() - 1] + i]);
    }
    for w in rings.windows(2) {
        quad(&mut tris, w[0], w[1]);
    }
    orient_outward(&pos, &mut tris);
    Mesh::from_triangles(pos, tris)
}

/// The rounded cube of [`Shape::RoundedCube`]: a grid on each face of the cube of half-size
/// half + radius, with lines at ±half so that no triangle straddles a face and a rounded edge,
/// each point x moved to c + radius·(x − c)/|x − c| with c = clamp(x, −half, half).
pub fn rounded_cube(half: f64, radius: f64, edge: f64) -> Mesh {
    let (nb, nf) = ((PI / 2.0 * radius / edge).ceil() as usize, (2.0 * half / edge).ceil() as usize);
    let mut coord = Vec::new();
    coord.extend((0..nb).map(|k| -half - radius + radius * k as f64 / nb as f64));
    coord.extend((0..nf).map(|k| -half + 2.0 * half * k as f64 / nf as f64));
    coord.extend((0..=nb).map(|k| half + radius * k as f64 / nb as f64));
    let last = coord.len() - 1;
    let mut ids: HashMap<[usize; 3], u32> = HashMap::new();
    let mut pos = Vec::new();
    let mut tris = Vec::new();
    let lo = DVec3::splat(-half);
    let hi = DVec3::splat(half);
    let mut vertex = |g: [usize; 3], pos: &mut Vec<DVec3>| {
        *ids.entry(g).or_insert_with(|| {
            let x = DVec3::new(coord[g[0]], coord[g[1]], coord[g[2]]);
            let c = x.clamp(lo, hi);
            pos.push(c + (x - c).normalize() * radius);
            pos.len() as u32 - 1
        })
    };
    for axis in 0..3 {
        for side in [0, last] {
            let (i, j) = ((axis + 1) % 3, (axis + 2) % 3);
            for a in 0..last {
                for b in 0..last {
                    let g = |da: usize, db: usize| {
                        let mut g = [0; 3];
                        g[axis] = side;
                        g[i] = a + da;
                        g[j] = b + db;
                        g
                    };
                    let q = [g(0, 0), g(1, 0), g(1, 1), g(0, 1)].map(|g| vertex(g, &mut pos));
                    tris.push([q[0], q[1], q[2]]);
                    tris.push([q[0], q[2], q[3]]);
                }
            }
        }
    }
    orient_outward(&pos, &mut tris);
    Mesh::from_triangles(pos, tris)
}

/// Flips faces whose normal points towards the origin (valid for star-shaped, convex surfaces).
fn orient_outward(pos: &[DVec3], tris: &mut [[u32; 3]]) {
    for t in tris {
        let [a, b, c] = t.map(|v| pos[v as usize]);
        if (b - a).cross(c - a).dot(a + b + c) < 0.0 {
            t.swap(1, 2);
        }
    }
}

/// A small seeded generator (SplitMix64) for reproducible noise without a dependency.
#[derive(Clone, Debug)]
pub struct SplitMix(pub u64);

impl SplitMix {
    /// Next uniform value in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
    /// Next standard normal value (Box–Muller).
    pub fn normal(&mut self) -> f64 {
        let u = self.uniform().max(1e-300);
        let v = self.uniform();
        (-2.0 * u.ln()).sqrt() * (2.0 * PI * v).cos()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Signed volume by the divergence theorem: positive iff the faces point outward.
    fn volume(m: &Mesh) -> f64 {
        m.triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|v| m.positions[v as usize]);
                a.dot(b.cross(c)) / 6.0
            })
            .sum()
    }

    /// Every edge is used exactly twice, in opposite directions (closed, oriented, manifold).
    fn closed(m: &Mesh) -> bool {
        let mut e: HashMap<(u32, u32), i32> = HashMap::new();
        for t in &m.triangles {
            for k in 0..3 {
                *e.entry((t[k], t[(k + 1) % 3])).or_default() += 1;
            }
        }
        e.iter().all(|(&(a, b), &n)| n == 1 && e.get(&(b, a)) == Some(&1))
    }

    #[test]
    fn shapes_are_closed_and_outward_with_the_right_volume() {
        let cases = [
            (Shape::Sphere { radius: 1.0 }, 4.0 / 3.0 * PI),
            (Shape::Ellipsoid { a: 1.0, b: 0.7, c: 0.5 }, 4.0 / 3.0 * PI * 0.35),
            (Shape::Torus { major: 1.0, minor: 0.4 }, 2.0 * PI * PI * 0.16),
            (Shape::Cylinder { radius: 0.5, length: 2.0 }, PI * 0.25 * 2.0),
            // Cube 2³, six slabs 4 × 0.1, twelve quarter cylinders, one ball.
            (Shape::RoundedCube { half: 1.0, radius: 0.1 }, 8.0 + 6.0 * 4.0 * 0.1 + 3.0 * 2.0 * PI * 0.01 + 4.0 / 3.0 * PI * 1e-3),
        ];
        for (s, exact) in cases {
            let m = s.mesh(0.02);
            assert!(closed(&m), "{s:?}");
            let v = volume(&m);
            assert!((v - exact).abs() < 2e-3 * exact, "{s:?}: {v} vs {exact}");
        }
    }
}
