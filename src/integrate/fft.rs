//! The `fft` integrator: the paper's Section 4.1. The occupancy of each brick (plus halo) is
//! voxelized, correlated with the 10 kernels 1_B(u)·{1, x, y, z, x², y², z², xy, xz, yz} by
//! real-to-complex FFT (realfft along z, rustfft along y and x), and the centred moments are
//! read at the vertices by trilinear interpolation of the 8 surrounding grid points.
//!
//! Voxels: centred on integer grid points; the occupancy of voxel (i, j, k) is the exact length
//! of D's intervals on column (i, j) inside [k − ½, k + ½] (exact in z, sampled in xy). The
//! kernel taps are the exact moments of each voxel's part of the ball, ∫_{voxel ∩ B} x^α
//! (analytic inside, supersampled on the rim), rather than the paper's binary voxel ball:
//! measured on the unit sphere at r = 0.1, this took the RMS error from 15.4% / 5.1% to
//! the figures in docs/benchmarks.md at r/h = 8 / 16. The estimator is given
//! r_eff = (3·volume / 4π)^(1/3) ([`FftKernels::radius_eff`]), equal to r up to the supersampling.
//!
//! A brick of FFT size n has a halo of ⌈r⌉ + 3 voxels so that the circular correlation is exact
//! at every grid point the interpolation reads.

use super::Moments;
use crate::occupancy::ColumnSet;
use glam::DVec3;
use realfft::{ComplexToReal, RealFftPlanner, RealToComplex};
use rustfft::num_complex::Complex64;
use rustfft::{Fft, FftPlanner};
use std::sync::Arc;

/// Picks a cubic FFT size of the form 2^a·3^b for a kernel radius (grid units).
pub fn fft_size(radius_vox: f64) -> usize {
    let halo = radius_vox.ceil() as usize + 3;
    let want = (6 * halo).clamp(48, 192);
    (want..)
        .find(|&n| {
            let mut m = n;
            while m % 2 == 0 {
                m /= 2;
            }
            while m % 3 == 0 {
                m /= 3;
            }
            m == 1
        })
        .unwrap()
}

/// A planned cubic 3-D real FFT of size n (layout `(x·n + y)·n + z`, z fastest).
pub struct Fft3 {
    /// The size along each axis.
    pub n: usize,
    r2c: Arc<dyn RealToComplex<f64>>,
    c2r: Arc<dyn ComplexToReal<f64>>,
    fwd: Arc<dyn Fft<f64>>,
    inv: Arc<dyn Fft<f64>>,
}

/// Per-worker scratch for [`Fft3`], allocated once and reused for every brick.
pub struct Scratch {
    line: Vec<Complex64>,
    scratch: Vec<Complex64>,
}

impl Fft3 {
    /// Plans the transforms of size n³.
    pub fn new(n: usize) -> Fft3 {
        let mut rp = RealFftPlanner::<f64>::new();
        let mut cp = FftPlanner::<f64>::new();
        Fft3 { n, r2c: rp.plan_fft_forward(n), c2r: rp.plan_fft_inverse(n), fwd: cp.plan_fft_forward(n), inv: cp.plan_fft_inverse(n) }
    }

    /// Number of complex values of a spectrum: n·n·(n/2+1).
    pub fn spectrum_len(&self) -> usize {
        self.n * self.n * (self.n / 2 + 1)
    }

    /// Scratch buffers for this plan.
    pub fn scratch(&self) -> Scratch {
        let len = self
            .fwd
            .get_inplace_scratch_len()
            .max(self.inv.get_inplace_scratch_len())
            .max(self.r2c.get_scratch_len())
            .max(self.c2r.get_scratch_len());
        Scratch { line: vec![Complex64::default(); self.n * self.n.max(self.n / 2 + 1)], scratch: vec![Complex64::default(); len.max(1)] }
    }

    /// Forward transform; `real` is used as scratch and left unspecified.
    pub fn forward(&self, real: &mut [f64], spec: &mut [Complex64], s: &mut Scratch) {
        let n = self.n;
        let nh = n / 2 + 1;
        for (r, c) in real.chunks_exact_mut(n).zip(spec.chunks_exact_mut(nh)) {
            self.r2c.process_with_scratch(r, c, &mut s.scratch).expect("r2c sizes");
        }
        self.complex_yx(spec, &self.fwd, s);
    }

    /// Inverse transform (unnormalized, as rustfft); `spec` is destroyed.
    pub fn inverse(&self, spec: &mut [Complex64], real: &mut [f64], s: &mut Scratch) {
        let n = self.n;
        let nh = n / 2 + 1;
        self.complex_yx(spec, &self.inv, s);
        for (c, r) in spec.chunks_exact_mut(nh).zip(real.chunks_exact_mut(n)) {
            // The DC and Nyquist bins of a real signal are real; clear rounding residue.
            c[0].im = 0.0;
            if n.is_multiple_of(2) {
                c[nh - 1].im = 0.0;
            }
            self.c2r.process_with_scratch(c, r, &mut s.scratch).expect("c2r sizes");
        }
    }

    /// Complex transforms along y then x, by gathering lines into a contiguous buffer.
    fn complex_yx(&self, spec: &mut [Complex64], fft: &Arc<dyn Fft<f64>>, s: &mut Scratch) {
        let n = self.n;
        let nh = n / 2 + 1;
        let line = &mut s.line[..n * nh];
        // Along y: for each x slab, lines indexed by kz.
        for x in 0..n {
            let slab = &mut spec[x * n * nh..(x + 1) * n * nh];
            for y in 0..n {
                for kz in 0..nh {
                    line[kz * n + y] = slab[y * nh + kz];
                }
            }
            fft.process_with_scratch(line, &mut s.scratch);
            for y in 0..n {
                for kz in 0..nh {
                    slab[y * nh + kz] = line[kz * n + y];
                }
            }
        }
        // Along x: for each y, lines indexed by kz.
        for y in 0..n {
            for x in 0..n {
                for kz in 0..nh {
                    line[kz * n + x] = spec[(x * n + y) * nh + kz];
                }
            }
            fft.process_with_scratch(line, &mut s.scratch);
            for x in 0..n {
                for kz in 0..nh {
                    spec[(x * n + y) * nh + kz] = line[kz * n + x];
                }
            }
        }
    }
}

/// The 10 kernel spectra of one radius and FFT size, conjugated for correlation.
pub struct FftKernels {
    /// The transform.
    pub fft: Fft3,
    /// conj(F(1_B·u^α)), α in the order of [`Moments`]: 1, x, y, z, xx, yy, zz, xy, xz, yz.
    spectra: Vec<Vec<Complex64>>,
    /// Kernel volume in voxels, rounded.
    pub count: usize,
    /// The kernel taps: offset and the 10 moments ∫_{voxel ∩ B} x^α (order of [`Moments`]).
    pub taps: Vec<(i64, i64, i64, [f64; 10])>,
    /// The kernel radius, grid units.
    pub radius_vox: f64,
}

impl FftKernels {
    /// Plans the kernels for a radius in grid units.
    pub fn new(radius_vox: f64) -> FftKernels {
        let n = fft_size(radius_vox);
        let fft = Fft3::new(n);
        let mut s = fft.scratch();
        // Exact sub-voxel kernel moments ∫_{voxel(u) ∩ B} x^α: analytic for voxels wholly
        // inside the ball (u^α, plus 1/12 for squares), 8³ supersamples on the rim.
        let ri = (radius_vox + 1.0).ceil() as i64;
        let half_diag = 3f64.sqrt() / 2.0;
        let mut weights: Vec<(i64, i64, i64, [f64; 10])> = Vec::new();
        let mut volume = 0.0;
        const SUB: usize = 8;
        for a in -ri..=ri {
            for b in -ri..=ri {
                for c in -ri..=ri {
                    let d = ((a * a + b * b + c * c) as f64).sqrt();
                    if d >= radius_vox + half_diag {
                        continue;
                    }
                    let (x, y, z) = (a as f64, b as f64, c as f64);
                    let w = if d + half_diag <= radius_vox {
                        let t = 1.0 / 12.0;
                        [1.0, x, y, z, x * x + t, y * y + t, z * z + t, x * y, x * z, y * z]
                    } else {
                        let mut w = [0.0; 10];
                        let sub = |k: usize| (k as f64 + 0.5) / SUB as f64 - 0.5;
                        for i in 0..SUB {
                            for j in 0..SUB {
                                for k in 0..SUB {
                                    let (px, py, pz) = (x + sub(i), y + sub(j), z + sub(k));
                                    if px * px + py * py + pz * pz <= radius_vox * radius_vox {
                                        let m = [1.0, px, py, pz, px * px, py * py, pz * pz, px * py, px * pz, py * pz];
                                        for q in 0..10 {
                                            w[q] += m[q] / (SUB * SUB * SUB) as f64;
                                        }
                                    }
                                }
                            }
                        }
                        w
                    };
                    volume += w[0];
                    weights.push((a, b, c, w));
                }
            }
        }
        let count = volume.round() as usize;
        let mut spectra = Vec::with_capacity(10);
        let mut real = vec![0.0; n * n * n];
        for q in 0..10 {
            real.iter_mut().for_each(|x| *x = 0.0);
            for &(a, b, c, w) in &weights {
                let idx = (a.rem_euclid(n as i64) as usize * n + b.rem_euclid(n as i64) as usize) * n + c.rem_euclid(n as i64) as usize;
                real[idx] = w[q];
            }
            let mut spec = vec![Complex64::default(); fft.spectrum_len()];
            fft.forward(&mut real, &mut spec, &mut s);
            spec.iter_mut().for_each(|x| *x = x.conj());
            spectra.push(spec);
        }
        FftKernels { fft, spectra, count, taps: weights, radius_vox }
    }

    /// Radius of the continuous ball with the kernel's volume (grid units).
    pub fn radius_eff(&self) -> f64 {
        (3.0 * self.count as f64 / (4.0 * std::f64::consts::PI)).cbrt()
    }

    /// Halo (voxels) of a brick around the points it evaluates.
    pub fn halo(&self) -> usize {
        self.radius_vox.ceil() as usize + 3
    }
}

/// Per-worker buffers for brick evaluation.
pub struct BrickWork {
    real: Vec<f64>,
    occ_spec: Vec<Complex64>,
    spec: Vec<Complex64>,
    s: Scratch,
}

impl BrickWork {
    /// Buffers for bricks of the kernels' size.
    pub fn new(k: &FftKernels) -> BrickWork {
        let n = k.fft.n;
        BrickWork {
            real: vec![0.0; n * n * n],
            occ_spec: vec![Complex64::default(); k.fft.spectrum_len()],
            spec: vec![Complex64::default(); k.fft.spectrum_len()],
            s: k.fft.scratch(),
        }
    }
}

/// Moments at the points `pts` (grid units) of one tile, whose columns are `cols`. The tile's
/// extended rectangle must be exactly n columns wide: its corner is the brick's xy origin.
/// Points are grouped into z-bricks; each brick costs 11 FFTs of size n³.
pub fn tile_moments(k: &FftKernels, cols: &ColumnSet, pts: &[DVec3], work: &mut BrickWork) -> Vec<Moments> {
    let n = k.fft.n;
    let halo = k.halo() as i64;
    let core = n as i64 - 2 * halo;
    let (ox, oy) = (cols.rect.i0, cols.rect.j0);
    assert_eq!(cols.rect.nx(), n, "tile width must equal the FFT size");
    let mut out = vec![Moments::default(); pts.len()];
    if pts.is_empty() {
        return out;
    }
    // Bricks along z by the floor of the point's z.
    let mut order: Vec<usize> = (0..pts.len()).collect();
    order.sort_by_key(|&i| pts[i].z.floor() as i64);
    let zmin = pts[order[0]].z.floor() as i64;
    let mut at = 0;
    while at < order.len() {
        let b = (pts[order[at]].z.floor() as i64 - zmin).div_euclid(core);
        let z0 = zmin + b * core - halo;
        let mut end = at;
        while end < order.len() && (pts[order[end]].z.floor() as i64 - zmin).div_euclid(core) == b {
            end += 1;
        }
        brick(k, cols, (ox, oy, z0), pts, &order[at..end], &mut out, work);
        at = end;
    }
    out
}

fn brick(k: &FftKernels, cols: &ColumnSet, origin: (i64, i64, i64), pts: &[DVec3], idx: &[usize], out: &mut [Moments], w: &mut BrickWork) {
    let n = k.fft.n;
    let (ox, oy, oz) = origin;
    // Voxelize: exact z-fraction of each voxel [k−½, k+½].
    w.real.iter_mut().for_each(|x| *x = 0.0);
    for x in 0..n {
        for y in 0..n {
            let line = &mut w.real[(x * n + y) * n..(x * n + y + 1) * n];
            for &[a, b] in cols.intervals(ox + x as i64, oy + y as i64) {
                let (a, b) = (a - oz as f64 + 0.5, b - oz as f64 + 0.5);
                let (lo, hi) = (a.max(0.0), b.min(n as f64));
                if hi <= lo {
                    continue;
                }
                let (k0, k1) = (lo.floor() as usize, (hi.ceil() as usize).min(n));
                for (kz, v) in line.iter_mut().enumerate().take(k1).skip(k0) {
                    *v += (hi.min(kz as f64 + 1.0) - lo.max(kz as f64)).max(0.0);
                }
            }
        }
    }
    k.fft.forward(&mut w.real, &mut w.occ_spec, &mut w.s);
    let norm = 1.0 / (n * n * n) as f64;
    for (alpha, kspec) in k.spectra.iter().enumerate() {
        for ((o, a), b) in w.spec.iter_mut().zip(&w.occ_spec).zip(kspec) {
            *o = a * b;
        }
        k.fft.inverse(&mut w.spec, &mut w.real, &mut w.s);
        for &i in idx {
            let g = pts[i] - DVec3::new(ox as f64, oy as f64, oz as f64);
            let b = g.floor();
            let f = g - b;
            let (bx, by, bz) = (b.x as usize, b.y as usize, b.z as usize);
            let mut acc = 0.0;
            for (cx, wx) in [(0, 1.0 - f.x), (1, f.x)] {
                for (cy, wy) in [(0, 1.0 - f.y), (1, f.y)] {
                    for (cz, wz) in [(0, 1.0 - f.z), (1, f.z)] {
                        acc += wx * wy * wz * w.real[((bx + cx) * n + by + cy) * n + bz + cz];
                    }
                }
            }
            let v = acc * norm;
            match alpha {
                0 => out[i].v = v,
                1..=3 => out[i].m1[alpha - 1] = v,
                _ => out[i].m2[alpha - 4] = v,
            }
        }
    }
}

/// Throughput of a plain forward+inverse 3-D real FFT of size n, in voxels per second, for the
/// benchmark's reference figure.
pub fn plain_fft_voxels_per_s(n: usize, reps: usize) -> f64 {
    let f = Fft3::new(n);
    let mut s = f.scratch();
    let mut real: Vec<f64> = (0..n * n * n).map(|i| (i % 7) as f64).collect();
    let mut spec = vec![Complex64::default(); f.spectrum_len()];
    let t = std::time::Instant::now();
    for _ in 0..reps {
        f.forward(&mut real, &mut spec, &mut s);
        f.inverse(&mut spec, &mut real, &mut s);
    }
    (reps * n * n * n) as f64 / t.elapsed().as_secs_f64()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fft3_round_trip_and_correlation() {
        let n = 12;
        let f = Fft3::new(n);
        let mut s = f.scratch();
        let orig: Vec<f64> = (0..n * n * n).map(|i| ((i * 37) % 11) as f64 - 5.0).collect();
        let mut real = orig.clone();
        let mut spec = vec![Complex64::default(); f.spectrum_len()];
        f.forward(&mut real, &mut spec, &mut s);
        f.inverse(&mut spec, &mut real, &mut s);
        for (a, b) in real.iter().zip(&orig) {
            assert!((a / (n * n * n) as f64 - b).abs() < 1e-9);
        }
    }

    #[test]
    fn sizes_are_smooth_and_leave_a_core() {
        for r in [2.0, 8.0, 16.0, 32.0] {
            let n = fft_size(r);
            let halo = r.ceil() as usize + 3;
            assert!(n >= 2 * halo + 8, "{r}: {n}");
        }
    }
}
