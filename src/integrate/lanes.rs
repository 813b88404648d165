//! Eight-lane `f32` and four-lane `f64` arithmetic for the column kernels, written once against
//! the [`F8`] trait and instantiated twice: on plain arrays (any processor) and on AVX2 vectors
//! with FMA (chosen at run time). Every operation is lane-wise and IEEE-exact (the fused
//! multiply-add rounds once, in both) or defined the way the AVX2 instruction defines it
//! (`min`/`max` return the second operand unless the first is strictly smaller/larger), so both
//! instantiations give the same bits, lane by lane.

/// Eight `f32` lanes.
pub trait F8: Copy {
    /// Four `f64` lanes, for sums widened from these lanes.
    type W: W4;
    /// Each lane's height, as [`F8::gather_ends`] subtracts it.
    type Z: Copy;
    fn splat(x: f32) -> Self;
    fn from_array(a: [f32; 8]) -> Self;
    fn to_array(self) -> [f32; 8];
    fn add(self, o: Self) -> Self;
    fn sub(self, o: Self) -> Self;
    fn mul(self, o: Self) -> Self;
    fn div(self, o: Self) -> Self;
    fn sqrt(self) -> Self;
    /// `self · a + b`, rounded once (fused).
    fn mul_add(self, a: Self, b: Self) -> Self;
    /// `if self < o { self } else { o }`, lane by lane.
    fn min(self, o: Self) -> Self;
    /// `if self > o { self } else { o }`, lane by lane.
    fn max(self, o: Self) -> Self;
    /// |self| with the sign of `s` (self must be non-negative: its sign bit is OR-ed).
    fn with_sign_of(self, s: Self) -> Self;
    /// `if a < b { t } else { f }`, lane by lane.
    fn select_lt(a: Self, b: Self, t: Self, f: Self) -> Self;
    /// `if a >= b { t } else { f }`, lane by lane.
    fn select_ge(a: Self, b: Self, t: Self, f: Self) -> Self;
    /// Whether any lane is NaN.
    fn any_nan(self) -> bool;
    /// Lanes 0–3 and 4–7 in `f64`.
    fn widen(self) -> (Self::W, Self::W);
    /// The heights `pz` as [`F8::gather_ends`] takes them.
    fn heights(pz: &[f64; 8]) -> Self::Z;
    /// `(x[l][0] − pz[l], x[l][1] − pz[l])` rounded to `f32` (to nearest, as `as f32` does), for
    /// x[l] = `*at[l].offset(k)`: each lane's pointer into its columns, all moved by one offset.
    ///
    /// # Safety
    /// Every `at[l].offset(k)` must lie in the slice `at[l]` points into.
    unsafe fn gather_ends(at: &[*const [f64; 2]; 8], k: isize, pz: &Self::Z) -> (Self, Self);
}

/// Four `f64` lanes.
pub trait W4: Copy {
    fn splat(x: f64) -> Self;
    fn add(self, o: Self) -> Self;
    fn sub(self, o: Self) -> Self;
    fn mul(self, o: Self) -> Self;
    fn to_array(self) -> [f64; 4];
}

/// The portable instantiation.
#[derive(Clone, Copy)]
pub struct P8([f32; 8]);
#[derive(Clone, Copy)]
pub struct P4([f64; 4]);

#[inline(always)]
fn zip8(a: P8, b: P8, f: impl Fn(f32, f32) -> f32) -> P8 {
    P8(std::array::from_fn(|l| f(a.0[l], b.0[l])))
}

impl F8 for P8 {
    type W = P4;
    type Z = [f64; 8];
    #[inline(always)]
    fn splat(x: f32) -> Self {
        P8([x; 8])
    }
    #[inline(always)]
    fn from_array(a: [f32; 8]) -> Self {
        P8(a)
    }
    #[inline(always)]
    fn to_array(self) -> [f32; 8] {
        self.0
    }
    #[inline(always)]
    fn add(self, o: Self) -> Self {
        zip8(self, o, |a, b| a + b)
    }
    #[inline(always)]
    fn sub(self, o: Self) -> Self {
        zip8(self, o, |a, b| a - b)
    }
    #[inline(always)]
    fn mul(self, o: Self) -> Self {
        zip8(self, o, |a, b| a * b)
    }
    #[inline(always)]
    fn div(self, o: Self) -> Self {
        zip8(self, o, |a, b| a / b)
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        P8(self.0.map(f32::sqrt))
    }
    #[inline(always)]
    fn mul_add(self, a: Self, b: Self) -> Self {
        P8(std::array::from_fn(|l| self.0[l].mul_add(a.0[l], b.0[l])))
    }
    #[inline(always)]
    fn min(self, o: Self) -> Self {
        zip8(self, o, |a, b| if a < b { a } else { b })
    }
    #[inline(always)]
    fn max(self, o: Self) -> Self {
        zip8(self, o, |a, b| if a > b { a } else { b })
    }
    #[inline(always)]
    fn with_sign_of(self, s: Self) -> Self {
        zip8(self, s, |a, s| f32::from_bits(a.to_bits() | (s.to_bits() & 0x8000_0000)))
    }
    #[inline(always)]
    fn select_lt(a: Self, b: Self, t: Self, f: Self) -> Self {
        P8(std::array::from_fn(|l| if a.0[l] < b.0[l] { t.0[l] } else { f.0[l] }))
    }
    #[inline(always)]
    fn select_ge(a: Self, b: Self, t: Self, f: Self) -> Self {
        P8(std::array::from_fn(|l| if a.0[l] >= b.0[l] { t.0[l] } else { f.0[l] }))
    }
    #[inline(always)]
    fn any_nan(self) -> bool {
        self.0.iter().any(|x| x.is_nan())
    }
    #[inline(always)]
    fn widen(self) -> (P4, P4) {
        (P4(std::array::from_fn(|l| self.0[l] as f64)), P4(std::array::from_fn(|l| self.0[l + 4] as f64)))
    }
    #[inline(always)]
    fn heights(pz: &[f64; 8]) -> [f64; 8] {
        *pz
    }
    #[inline(always)]
    unsafe fn gather_ends(at: &[*const [f64; 2]; 8], k: isize, pz: &[f64; 8]) -> (Self, Self) {
        let (mut a, mut b) = ([0.0; 8], [0.0; 8]);
        for l in 0..8 {
            // SAFETY: the caller guarantees the bounds.
            let [x, y] = unsafe { *at[l].offset(k) };
            a[l] = (x - pz[l]) as f32;
            b[l] = (y - pz[l]) as f32;
        }
        (P8(a), P8(b))
    }
}

impl W4 for P4 {
    #[inline(always)]
    fn splat(x: f64) -> Self {
        P4([x; 4])
    }
    #[inline(always)]
    fn add(self, o: Self) -> Self {
        P4(std::array::from_fn(|l| self.0[l] + o.0[l]))
    }
    #[inline(always)]
    fn sub(self, o: Self) -> Self {
        P4(std::array::from_fn(|l| self.0[l] - o.0[l]))
    }
    #[inline(always)]
    fn mul(self, o: Self) -> Self {
        P4(std::array::from_fn(|l| self.0[l] * o.0[l]))
    }
    #[inline(always)]
    fn to_array(self) -> [f64; 4] {
        self.0
    }
}

/// The AVX2 instantiation. Values of these types are only made inside functions compiled with
/// AVX2 enabled and called after run-time detection, which is what makes the intrinsics sound.
#[cfg(target_arch = "x86_64")]
pub mod avx2 {
    use super::{F8, W4};
    use std::arch::x86_64::*;

    #[derive(Clone, Copy)]
    pub struct A8(__m256);
    #[derive(Clone, Copy)]
    pub struct A4(__m256d);

    /// Wraps an intrinsic call. SAFETY (for every use): see the module doc; AVX2 is enabled.
    macro_rules! avx {
        ($e:expr) => {
            unsafe { $e }
        };
    }

    /// Two-operand methods that are one intrinsic each.
    macro_rules! lanewise {
        ($t:ident: $($name:ident $op:ident),*) => {
            $(
                #[inline(always)]
                fn $name(self, o: Self) -> Self {
                    $t(avx!($op(self.0, o.0)))
                }
            )*
        };
    }

    impl F8 for A8 {
        type W = A4;
        /// [pz_l pz_l pz_l+1 pz_l+1] for l = 0, 2, 4, 6.
        type Z = [__m256d; 4];
        #[inline(always)]
        fn splat(x: f32) -> Self {
            A8(avx!(_mm256_set1_ps(x)))
        }
        #[inline(always)]
        fn from_array(a: [f32; 8]) -> Self {
            A8(avx!(_mm256_loadu_ps(a.as_ptr())))
        }
        #[inline(always)]
        fn to_array(self) -> [f32; 8] {
            let mut a = [0f32; 8];
            avx!(_mm256_storeu_ps(a.as_mut_ptr(), self.0));
            a
        }
        lanewise!(A8: add _mm256_add_ps, sub _mm256_sub_ps, mul _mm256_mul_ps, div _mm256_div_ps, min _mm256_min_ps, max _mm256_max_ps);
        #[inline(always)]
        fn sqrt(self) -> Self {
            A8(avx!(_mm256_sqrt_ps(self.0)))
        }
        #[inline(always)]
        fn mul_add(self, a: Self, b: Self) -> Self {
            A8(avx!(_mm256_fmadd_ps(self.0, a.0, b.0)))
        }
        #[inline(always)]
        fn with_sign_of(self, s: Self) -> Self {
            A8(avx!(_mm256_or_ps(self.0, _mm256_and_ps(s.0, _mm256_set1_ps(-0.0)))))
        }
        #[inline(always)]
        fn select_lt(a: Self, b: Self, t: Self, f: Self) -> Self {
            A8(avx!(_mm256_blendv_ps(f.0, t.0, _mm256_cmp_ps::<_CMP_LT_OQ>(a.0, b.0))))
        }
        #[inline(always)]
        fn select_ge(a: Self, b: Self, t: Self, f: Self) -> Self {
            A8(avx!(_mm256_blendv_ps(f.0, t.0, _mm256_cmp_ps::<_CMP_GE_OQ>(a.0, b.0))))
        }
        #[inline(always)]
        fn any_nan(self) -> bool {
            avx!(_mm256_movemask_ps(_mm256_cmp_ps::<_CMP_UNORD_Q>(self.0, self.0)) != 0)
        }
        #[inline(always)]
        fn widen(self) -> (A4, A4) {
            avx!((A4(_mm256_cvtps_pd(_mm256_castps256_ps128(self.0))), A4(_mm256_cvtps_pd(_mm256_extractf128_ps::<1>(self.0)))))
        }
        #[inline(always)]
        fn heights(pz: &[f64; 8]) -> [__m256d; 4] {
            std::array::from_fn(|m| avx!(_mm256_set_pd(pz[2 * m + 1], pz[2 * m + 1], pz[2 * m], pz[2 * m])))
        }
        /// One 16-byte load of each lane's [a, b] pair through the lane's own pointer, pairs of
        /// lanes joined, the subtraction in `f64` of heights paired once per batch, rounding to
        /// `f32`, then a de-interleave. Plain loads are faster here than four `vgatherdpd`, and
        /// per-lane pointers than an index vector unpacked at every column (the raw pass 22–26%
        /// faster: `cargo bench --bench columns`).
        #[inline(always)]
        unsafe fn gather_ends(at: &[*const [f64; 2]; 8], k: isize, pz: &[__m256d; 4]) -> (Self, Self) {
            // SAFETY: the caller guarantees the bounds.
            unsafe {
                let pair = |l: usize| {
                    let lo = _mm_loadu_pd(at[l].offset(k) as *const f64);
                    let both = _mm256_insertf128_pd::<1>(_mm256_castpd128_pd256(lo), _mm_loadu_pd(at[l + 1].offset(k) as *const f64));
                    _mm256_cvtpd_ps(_mm256_sub_pd(both, pz[l / 2]))
                };
                let lo = _mm256_set_m128(pair(2), pair(0)); // a0 b0 a1 b1 | a2 b2 a3 b3
                let hi = _mm256_set_m128(pair(6), pair(4)); // a4 b4 a5 b5 | a6 b6 a7 b7
                // Per 128-bit half: [a0 a1 a4 a5] | [a2 a3 a6 a7]; then restore the order.
                let order = _mm256_set_epi32(7, 6, 3, 2, 5, 4, 1, 0);
                let a = _mm256_permutevar8x32_ps(_mm256_shuffle_ps::<0b10_00_10_00>(lo, hi), order);
                let b = _mm256_permutevar8x32_ps(_mm256_shuffle_ps::<0b11_01_11_01>(lo, hi), order);
                (A8(a), A8(b))
            }
        }
    }

    impl W4 for A4 {
        #[inline(always)]
        fn splat(x: f64) -> Self {
            A4(avx!(_mm256_set1_pd(x)))
        }
        lanewise!(A4: add _mm256_add_pd, sub _mm256_sub_pd, mul _mm256_mul_pd);
        #[inline(always)]
        fn to_array(self) -> [f64; 4] {
            let mut x = [0.0; 4];
            avx!(_mm256_storeu_pd(x.as_mut_ptr(), self.0));
            x
        }
    }
}

/// Whether this CPU runs the [`avx2`] lanes: AVX2 and FMA.
#[cfg(target_arch = "x86_64")]
pub fn avx2_here() -> bool {
    std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma")
}

/// Whether this CPU runs them compiled with AVX-512's 32 registers as well: every feature that
/// build enables (AVX2, FMA, AVX-512F and VL).
#[cfg(target_arch = "x86_64")]
pub fn avx512_here() -> bool {
    avx2_here() && std::is_x86_feature_detected!("avx512f") && std::is_x86_feature_detected!("avx512vl")
}

/// Whether the AVX2 side of a bit-for-bit test can run here; says so loudly when it cannot.
#[cfg(test)]
pub fn avx2_tested() -> bool {
    #[cfg(target_arch = "x86_64")]
    if avx2_here() {
        return true;
    }
    eprintln!("SKIPPED: no AVX2 and FMA here");
    false
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::shapes::SplitMix;

    /// Every operation, including the special cases (±0, equal operands), agrees bit for bit.
    #[test]
    #[cfg(target_arch = "x86_64")]
    fn portable_and_avx2_agree() {
        if !avx2_tested() {
            return;
        }
        #[target_feature(enable = "avx2,fma")]
        fn run<S: F8>(a: [f32; 8], b: [f32; 8], iv: &[[f64; 2]], idx: [i32; 8], pz: &[f64; 8], nan_at: usize) -> Vec<u64> {
            let (x, y) = (S::from_array(a), S::from_array(b));
            let ops = [
                x.add(y),
                x.sub(y),
                x.mul(y),
                x.div(y),
                x.mul_add(y, S::splat(0.1)),
                x.max(S::splat(0.0)).sqrt(),
                x.min(y),
                x.max(y),
                y.max(S::splat(0.0)).with_sign_of(x),
                S::select_lt(x, y, x, y),
                S::select_ge(x, y, x, y),
            ];
            // SAFETY: the indices are in bounds (the caller draws them so).
            let at: [*const [f64; 2]; 8] = std::array::from_fn(|l| iv[idx[l] as usize..].as_ptr());
            let (la, lb) = unsafe { S::gather_ends(&at, 1, &S::heights(pz)) };
            let mut out: Vec<u64> = Vec::new();
            for v in ops.iter().chain([la, lb].iter()) {
                let (lo, hi) = v.widen();
                out.extend(lo.to_array().iter().chain(&hi.to_array()).map(|x| x.to_bits()));
            }
            let mut c = a;
            if nan_at < 8 {
                c[nan_at] = f32::NAN;
            }
            out.push(S::from_array(c).any_nan() as u64);
            out.extend(x.widen().0.add(S::W::splat(1.5)).mul(y.widen().1).sub(S::W::splat(0.25)).to_array().map(f64::to_bits));
            out
        }
        let mut rng = SplitMix(11);
        let special = [0.0f32, -0.0, 1.0, -1.0, 3.0];
        for _ in 0..500 {
            let mut v = || if rng.uniform() < 0.3 { special[(rng.uniform() * 5.0) as usize] } else { (rng.normal() * 10.0) as f32 };
            let a: [f32; 8] = std::array::from_fn(|_| v());
            let b: [f32; 8] = std::array::from_fn(|_| v());
            let iv: Vec<[f64; 2]> = (0..20).map(|_| [rng.normal() * 1e3, rng.normal() * 1e3]).collect();
            let idx: [i32; 8] = std::array::from_fn(|_| (rng.uniform() * 19.0) as i32);
            let pz: [f64; 8] = std::array::from_fn(|_| rng.normal() * 1e3);
            let nan_at = (rng.uniform() * 16.0) as usize;
            // SAFETY: AVX2 was detected above.
            let (p, q) = unsafe { (run::<P8>(a, b, &iv, idx, &pz, nan_at), run::<avx2::A8>(a, b, &iv, idx, &pz, nan_at)) };
            assert_eq!(p, q);
        }
    }
}
