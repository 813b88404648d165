//! Exact moments of the mesh surface inside a ball, N_p = B(r, p) ∩ Φ (Thm 6), and of the curve
//! where the mesh meets the sphere, c_s = S(r, p) ∩ Φ (Thm 5), by clipping each triangle.
//!
//! In the plane of a triangle at distance d < r from p, the ball is a disc and the sphere a circle
//! of radius ρ = √(r² − d²) about the foot q of p. Both are integrated in closed form:
//!
//! - disc ∩ triangle is the sum, over the triangle's counter-clockwise edges AB, of the signed
//!   wedge (q, A, B) ∩ disc: a triangle (q, P, Q) where AB runs inside the circle, a circular
//!   sector where it runs outside;
//! - circle ∩ triangle is the set of arcs between the circle's crossings with the edges whose
//!   midpoints lie inside the triangle (on a mesh the curve is made of circular arcs, not chords).
//!
//! Moments (∫1, ∫x, ∫x xᵀ: area or length, first and second moments) are about p, in f64, with
//! coordinates centred on p. [`SurfaceIndex`] finds the triangles near a point and sums them in
//! an order that does not depend on the tiling.

use super::Moments;
use glam::{DVec2, DVec3};
use std::f64::consts::TAU;

/// Planar moments [∫1, ∫x, ∫y, ∫x², ∫y², ∫xy].
type Planar = [f64; 6];

fn add(a: &mut Planar, b: Planar) {
    a.iter_mut().zip(b).for_each(|(x, y)| *x += y);
}

/// Signed moments of the triangle (0, p, q).
fn origin_triangle(p: DVec2, q: DVec2) -> Planar {
    let a = 0.5 * p.perp_dot(q);
    let s = p + q;
    let c = a / 6.0;
    [
        a,
        a * s.x / 3.0,
        a * s.y / 3.0,
        c * (p.x * p.x + q.x * q.x + p.x * q.x),
        c * (p.y * p.y + q.y * q.y + p.y * q.y),
        c * (p.x * p.y + q.x * q.y + 0.5 * (p.x * q.y + q.x * p.y)),
    ]
}

/// Signed moments of the sector of radius ρ from the direction of `p` to that of `q` (the
/// shorter way round).
fn sector(p: DVec2, q: DVec2, rho: f64) -> Planar {
    let (u, v) = (p.normalize(), q.normalize());
    let t = u.perp_dot(v).atan2(u.dot(v));
    let (r2, r3, r4) = (rho * rho, rho * rho * rho, rho.powi(4));
    let ds2 = 2.0 * (v.x * v.y - u.x * u.y); // sin 2θ₂ − sin 2θ₁
    [
        0.5 * r2 * t,
        r3 / 3.0 * (v.y - u.y),
        r3 / 3.0 * (u.x - v.x),
        r4 / 4.0 * (t / 2.0 + ds2 / 4.0),
        r4 / 4.0 * (t / 2.0 - ds2 / 4.0),
        r4 / 8.0 * (v.y * v.y - u.y * u.y),
    ]
}

/// Parameters t ∈ ℝ where a + t(b − a) meets the circle of radius ρ about 0, if it does.
fn circle_roots(a: DVec2, b: DVec2, rho: f64) -> Option<(f64, f64)> {
    let d = b - a;
    let (qa, qb, qc) = (d.dot(d), a.dot(d), a.dot(a) - rho * rho);
    let disc = qb * qb - qa * qc;
    if qa <= 0.0 || disc <= 0.0 {
        return None;
    }
    let s = disc.sqrt();
    Some(((-qb - s) / qa, (-qb + s) / qa))
}

/// Signed moments of the wedge (0, a, b) ∩ disc(ρ).
fn wedge(a: DVec2, b: DVec2, rho: f64) -> Planar {
    let Some((t1, t2)) = circle_roots(a, b, rho).filter(|&(t1, t2)| t2 > 0.0 && t1 < 1.0) else {
        return sector(a, b, rho);
    };
    let (s1, s2) = (t1.max(0.0), t2.min(1.0));
    let (p, q) = (a + s1 * (b - a), a + s2 * (b - a));
    let mut m = origin_triangle(p, q);
    if s1 > 0.0 {
        add(&mut m, sector(a, p, rho));
    }
    if s2 < 1.0 {
        add(&mut m, sector(q, b, rho));
    }
    m
}

/// Moments of the arc of radius ρ from angle t1 to t2 (t2 ≥ t1), by arc length.
fn arc(t1: f64, t2: f64, rho: f64) -> Planar {
    let ((s1, c1), (s2, c2)) = (t1.sin_cos(), t2.sin_cos());
    let t = t2 - t1;
    let ds2 = 2.0 * (s2 * c2 - s1 * c1);
    let (r2, r3) = (rho * rho, rho * rho * rho);
    [rho * t, r2 * (s2 - s1), r2 * (c1 - c2), r3 * (t / 2.0 + ds2 / 4.0), r3 * (t / 2.0 - ds2 / 4.0), r3 / 2.0 * (s2 * s2 - s1 * s1)]
}

/// A triangle's plane, seen from p = 0: the foot q, an orthonormal basis (u, w) with the
/// triangle counter-clockwise, the corners in (u, w) coordinates about q, and ρ² = r² − d².
struct Plane {
    q: DVec3,
    u: DVec3,
    w: DVec3,
    c: [DVec2; 3],
    rho2: f64,
}

impl Plane {
    fn new(t: [DVec3; 3], r: f64) -> Option<Plane> {
        let n = (t[1] - t[0]).cross(t[2] - t[0]);
        let e = t[1] - t[0];
        if n.length_squared() <= 1e-30 * e.length_squared().powi(2) {
            return None;
        }
        let n = n.normalize();
        let d = t[0].dot(n);
        let rho2 = r * r - d * d;
        if rho2 <= 0.0 {
            return None;
        }
        let u = e.normalize();
        let w = n.cross(u);
        let q = d * n;
        let c = t.map(|x| DVec2::new((x - q).dot(u), (x - q).dot(w)));
        Some(Plane { q, u, w, c, rho2 })
    }

    /// Adds planar moments `m`, lifted to 3-D about p, to `out`.
    fn lift(&self, m: Planar, out: &mut Moments) {
        let [m0, mx, my, mxx, myy, mxy] = m;
        let (q, u, w) = (self.q, self.u, self.w);
        let f = mx * u + my * w;
        let first = m0 * q + f;
        let e = |i: usize, j: usize| {
            m0 * q[i] * q[j] + q[i] * f[j] + f[i] * q[j] + mxx * u[i] * u[j] + myy * w[i] * w[j] + mxy * (u[i] * w[j] + w[i] * u[j])
        };
        out.v += m0;
        for k in 0..3 {
            out.m1[k] += first[k];
        }
        for (k, (i, j)) in [(0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)].into_iter().enumerate() {
            out.m2[k] += e(i, j);
        }
    }
}

/// Adds the moments of triangle `t` (corners relative to p) ∩ B(r, p) to `out`.
pub fn add_patch(t: [DVec3; 3], r: f64, out: &mut Moments) {
    let r2 = r * r;
    if t.iter().all(|x| x.length_squared() <= r2) {
        // Entirely inside: ∫1 = A, ∫x = A·s/3, ∫x xᵀ = A/12 (Σ vᵢvᵢᵀ + s sᵀ), s = Σ vᵢ.
        let a = 0.5 * (t[1] - t[0]).cross(t[2] - t[0]).length();
        let s = t[0] + t[1] + t[2];
        let e = |i: usize, j: usize| a / 12.0 * (t.iter().map(|x| x[i] * x[j]).sum::<f64>() + s[i] * s[j]);
        out.v += a;
        for k in 0..3 {
            out.m1[k] += a * s[k] / 3.0;
        }
        for (k, (i, j)) in [(0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)].into_iter().enumerate() {
            out.m2[k] += e(i, j);
        }
        return;
    }
    let Some(pl) = Plane::new(t, r) else { return };
    let rho = pl.rho2.sqrt();
    let mut m = [0.0; 6];
    for i in 0..3 {
        add(&mut m, wedge(pl.c[i], pl.c[(i + 1) % 3], rho));
    }
    pl.lift(m, out);
}

/// Adds the moments of the arcs of S(r, p) ∩ triangle `t` (corners relative to p) to `out`.
pub fn add_curve(t: [DVec3; 3], r: f64, out: &mut Moments) {
    let r2 = r * r;
    if t.iter().all(|x| x.length_squared() <= r2) {
        return;
    }
    let Some(pl) = Plane::new(t, r) else { return };
    let rho = pl.rho2.sqrt();
    let mut angles = [0.0f64; 6];
    let mut n = 0;
    for i in 0..3 {
        let (a, b) = (pl.c[i], pl.c[(i + 1) % 3]);
        if let Some((t1, t2)) = circle_roots(a, b, rho) {
            for t in [t1, t2] {
                if (0.0..=1.0).contains(&t) {
                    let x = a + t * (b - a);
                    angles[n] = x.y.atan2(x.x);
                    n += 1;
                }
            }
        }
    }
    let c = pl.c;
    let contains = |x: DVec2| (0..3).all(|i| (c[(i + 1) % 3] - c[i]).perp_dot(x - c[i]) >= 0.0);
    let mut m = [0.0; 6];
    if n == 0 {
        if contains(DVec2::new(rho, 0.0)) {
            m = arc(0.0, TAU, rho);
        }
    } else {
        let angles = &mut angles[..n];
        angles.sort_unstable_by(f64::total_cmp);
        for i in 0..n {
            let (t1, t2) = (angles[i], if i + 1 < n { angles[i + 1] } else { angles[0] + TAU });
            if t2 - t1 > 1e-12 {
                let mid = 0.5 * (t1 + t2);
                if contains(rho * DVec2::new(mid.cos(), mid.sin())) {
                    add(&mut m, arc(t1, t2, rho));
                }
            }
        }
    }
    pl.lift(m, out);
}

/// The triangles of a tile bucketed by the cell (size r/2, anchored at the grid origin) of
/// their centroid, for the patch and curve moments at points of the tile.
///
/// A point's candidates are the cells within r + (the largest centroid-to-corner distance) of
/// it, visited in (z, y, x) cell order and, within a cell, in triangle order. Cells are anchored
/// in the global grid frame and a tile's triangles are in global order, so every triangle that
/// meets the ball is summed in the same order whatever the tiling, without sorting.
pub struct SurfaceIndex<'a> {
    pos: &'a [DVec3],
    tris: &'a [[u32; 3]],
    cell: f64,
    /// First cell (in global cell coordinates) and cells per axis.
    lo: [i64; 3],
    dims: [usize; 3],
    start: Vec<u32>,
    items: Vec<u32>,
    reach: f64,
}

impl<'a> SurfaceIndex<'a> {
    /// Buckets `tris` (corners in `pos`) for balls of radius `r`.
    pub fn new(pos: &'a [DVec3], tris: &'a [[u32; 3]], r: f64) -> SurfaceIndex<'a> {
        let cell = 0.5 * r;
        let mut reach = 0.0f64;
        let cells: Vec<[i64; 3]> = tris
            .iter()
            .map(|t| {
                let c = t.map(|v| pos[v as usize]);
                let m = (c[0] + c[1] + c[2]) / 3.0;
                reach = reach.max(c.iter().map(|x| (*x - m).length()).fold(0.0, f64::max));
                (m / cell).floor().as_i64vec3().to_array()
            })
            .collect();
        let lo = cells.iter().fold([i64::MAX; 3], |a, c| [0, 1, 2].map(|k| a[k].min(c[k])));
        let hi = cells.iter().fold([i64::MIN; 3], |a, c| [0, 1, 2].map(|k| a[k].max(c[k])));
        let (lo, dims) = if tris.is_empty() { ([0; 3], [1; 3]) } else { (lo, [0, 1, 2].map(|k| (hi[k] - lo[k] + 1) as usize)) };
        let mut idx =
            SurfaceIndex { pos, tris, cell, lo, dims, start: vec![0; dims[0] * dims[1] * dims[2] + 1], items: vec![0; tris.len()], reach };
        // Counting sort by cell, stable: triangles stay in order within a cell.
        let flat: Vec<usize> = cells.iter().map(|c| idx.flat([0, 1, 2].map(|k| (c[k] - lo[k]) as usize))).collect();
        for &f in &flat {
            idx.start[f + 1] += 1;
        }
        for c in 1..idx.start.len() {
            idx.start[c] += idx.start[c - 1];
        }
        let mut at = idx.start.clone();
        for (k, &f) in flat.iter().enumerate() {
            idx.items[at[f] as usize] = k as u32;
            at[f] += 1;
        }
        idx
    }

    fn flat(&self, c: [usize; 3]) -> usize {
        (c[2] * self.dims[1] + c[1]) * self.dims[0] + c[0]
    }

    /// Moments about p of the surface patch B(r, p) ∩ Φ and of the curve S(r, p) ∩ Φ (each only
    /// when asked for).
    pub fn moments(&self, p: DVec3, r: f64, patch: bool, curve: bool) -> (Moments, Moments) {
        let (mut mp, mut mc) = (Moments::default(), Moments::default());
        let reach = r + self.reach;
        let range = |k: usize| {
            let a = ((p[k] - reach) / self.cell).floor() as i64 - self.lo[k];
            let b = ((p[k] + reach) / self.cell).floor() as i64 - self.lo[k];
            (a.max(0) as usize, b.min(self.dims[k] as i64 - 1))
        };
        let ((x0, x1), (y0, y1), (z0, z1)) = (range(0), range(1), range(2));
        if x1 < x0 as i64 || y1 < y0 as i64 || z1 < z0 as i64 {
            return (mp, mc);
        }
        for z in z0..=z1 as usize {
            for y in y0..=y1 as usize {
                let (c0, c1) = (self.flat([x0, y, z]), self.flat([x1 as usize, y, z]));
                for &k in &self.items[self.start[c0] as usize..self.start[c1 + 1] as usize] {
                    let t = self.tris[k as usize].map(|v| self.pos[v as usize] - p);
                    let (lo, hi) = (t[0].min(t[1]).min(t[2]), t[0].max(t[1]).max(t[2]));
                    // Distance from p to the triangle's box: beyond r, it cannot meet the ball.
                    if (lo.max(DVec3::ZERO) - hi.min(DVec3::ZERO)).length_squared() > r * r {
                        continue;
                    }
                    if patch {
                        add_patch(t, r, &mut mp);
                    }
                    if curve {
                        add_curve(t, r, &mut mc);
                    }
                }
            }
        }
        (mp, mc)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::shapes::SplitMix;
    use std::f64::consts::PI;

    /// Planar moments of triangle ∩ disc(ρ) by fine polar quadrature about the disc centre: on
    /// each ray the triangle is an interval, integrated in closed form.
    fn polar_reference(c: [DVec2; 3], rho: f64, curve: bool) -> Planar {
        let n = 200_000;
        let mut m = [0.0; 6];
        for i in 0..n {
            let th = (i as f64 + 0.5) / n as f64 * TAU;
            let d = DVec2::new(th.cos(), th.sin());
            // Ray x = t d against the three edges' half-planes.
            let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
            for k in 0..3 {
                let (a, b) = (c[k], c[(k + 1) % 3]);
                let e = b - a;
                // e ⊥ (t d − a) ≥ 0  ⇔  t (e ⊥ d) ≥ e ⊥ a
                let (s, o) = (e.perp_dot(d), e.perp_dot(a));
                if s.abs() < 1e-300 {
                    if o > 0.0 {
                        t1 = -1.0;
                    }
                } else if s > 0.0 {
                    t0 = t0.max(o / s);
                } else {
                    t1 = t1.min(o / s);
                }
            }
            let dt = TAU / n as f64;
            if curve {
                if t0 <= rho && rho <= t1 {
                    let w = rho * dt;
                    let x = rho * d;
                    add(&mut m, [w, w * x.x, w * x.y, w * x.x * x.x, w * x.y * x.y, w * x.x * x.y]);
                }
                continue;
            }
            let t1 = t1.min(rho);
            if t1 > t0 {
                let p = |k: i32| (t1.powi(k) - t0.powi(k)) / k as f64 * dt;
                add(&mut m, [p(2), p(3) * d.x, p(3) * d.y, p(4) * d.x * d.x, p(4) * d.y * d.y, p(4) * d.x * d.y]);
            }
        }
        m
    }

    #[test]
    fn clipped_triangles_match_polar_quadrature() {
        let mut rng = SplitMix(7);
        for case in 0..40 {
            let c: [DVec2; 3] = std::array::from_fn(|_| DVec2::new(2.0 * rng.uniform() - 1.0, 2.0 * rng.uniform() - 1.0) * 1.5);
            let c = if (c[1] - c[0]).perp_dot(c[2] - c[0]) < 0.0 { [c[0], c[2], c[1]] } else { c };
            let rho = 0.3 + rng.uniform();
            // The same planar case through the 3-D entry points, in the plane z = 0.3.
            let t = c.map(|x| DVec3::new(x.x, x.y, 0.3));
            let r = (rho * rho + 0.09).sqrt();
            let (mut mp, mut mc) = (Moments::default(), Moments::default());
            add_patch(t, r, &mut mp);
            add_curve(t, r, &mut mc);
            for (curve, got) in [(false, &mp), (true, &mc)] {
                let want = polar_reference(c, rho, curve);
                let scale = if curve { rho } else { rho * rho };
                // The reference's sampled arc ends are good to 2π/n·ρ each: 1e-4 for curves.
                let tol = if curve { 1e-4 } else { 1e-6 };
                let close = |a: f64, b: f64, p: i32| (a - b).abs() <= tol * scale * rho.powi(p);
                assert!(
                    close(got.v, want[0], 0) && close(got.m1[0], want[1], 1) && close(got.m1[1], want[2], 1),
                    "case {case} curve {curve}: {got:?} vs {want:?}"
                );
                assert!(
                    close(got.m2[0], want[3], 2) && close(got.m2[1], want[4], 2) && close(got.m2[3], want[5], 2),
                    "case {case} curve {curve}: {got:?} vs {want:?}"
                );
                // Lifting to z = 0.3: ∫z = 0.3·∫1, ∫z² = 0.09·∫1.
                assert!((got.m1[2] - 0.3 * got.v).abs() < 1e-12 && (got.m2[2] - 0.09 * got.v).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn disc_inside_a_large_triangle_and_triangle_inside_the_ball() {
        let big = [DVec3::new(-10.0, -10.0, 0.0), DVec3::new(10.0, -10.0, 0.0), DVec3::new(0.0, 10.0, 0.0)];
        let (mut mp, mut mc) = (Moments::default(), Moments::default());
        add_patch(big, 1.0, &mut mp);
        add_curve(big, 1.0, &mut mc);
        assert!((mp.v - PI).abs() < 1e-12 && (mp.m2[0] - PI / 4.0).abs() < 1e-12 && mp.m1[0].abs() < 1e-12);
        assert!((mc.v - TAU).abs() < 1e-12 && (mc.m2[0] - PI).abs() < 1e-12);
        // A small triangle: the fast path and the wedge sum agree.
        let t = [DVec3::new(0.1, 0.0, 0.2), DVec3::new(0.3, 0.1, 0.1), DVec3::new(0.0, 0.4, 0.3)];
        let mut fast = Moments::default();
        add_patch(t, 1.0, &mut fast);
        let pl = Plane::new(t, 1.0).unwrap();
        let mut m = [0.0; 6];
        for i in 0..3 {
            add(&mut m, wedge(pl.c[i], pl.c[(i + 1) % 3], pl.rho2.sqrt()));
        }
        let mut slow = Moments::default();
        pl.lift(m, &mut slow);
        assert!(fast.rel_diff(&slow, 1.0) < 1e-14, "{fast:?} {slow:?}");
    }
}
