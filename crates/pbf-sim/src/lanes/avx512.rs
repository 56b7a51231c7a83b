//! Sixteen lanes on AVX-512 F: one `__m512` per vector, `__mmask16` masks.
//!
//! These values exist only inside the AVX-512 path (`dispatch`), which is entered after the
//! CPU said it has AVX-512 F, AVX2 and FMA (`simd`). That is the safety argument of every
//! `unsafe` block here: each wraps intrinsics of those features, on values held in registers.
//! Only AVX-512 F is used (no DQ), so the sign flip and the upper half go through integer and
//! double casts.

use std::arch::x86_64::*;
use std::ops::{BitAnd, Neg};

use glam::{Vec3A, Vec4};

use super::{Lane, MAX_WIDTH};

/// Sixteen f32 lanes.
#[derive(Clone, Copy)]
#[repr(transparent)]
pub(crate) struct F16(__m512);

/// One bit per lane.
#[derive(Clone, Copy)]
pub(crate) struct Mask16(__mmask16);

intrinsic_ops!(
    F16,
    _mm512_add_ps,
    _mm512_sub_ps,
    _mm512_mul_ps,
    _mm512_div_ps
);

impl Neg for F16 {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        // SAFETY: see the module documentation. Flips the sign bits, as f32 negation does.
        F16(unsafe {
            let sign = _mm512_set1_epi32(i32::MIN);
            _mm512_castsi512_ps(_mm512_xor_si512(_mm512_castps_si512(self.0), sign))
        })
    }
}

impl BitAnd for Mask16 {
    type Output = Self;
    #[inline(always)]
    fn bitand(self, other: Self) -> Self {
        Mask16(self.0 & other.0)
    }
}

/// `values` as a vector; a const, so no instruction runs.
const fn from_array(values: [f32; 16]) -> F16 {
    // SAFETY: `__m512` is sixteen f32 with no invalid bit patterns.
    F16(unsafe { std::mem::transmute::<[f32; 16], __m512>(values) })
}

impl Lane for F16 {
    const WIDTH: usize = 16;
    type Mask = Mask16;
    const ZERO: Self = from_array([0.0; 16]);
    const ONE: Self = from_array([1.0; 16]);

    #[inline(always)]
    fn splat(value: f32) -> Self {
        // SAFETY: see the module documentation.
        F16(unsafe { _mm512_set1_ps(value) })
    }

    #[inline(always)]
    fn from_fn(f: impl FnMut(usize) -> f32) -> Self {
        let values: [f32; 16] = std::array::from_fn(f);
        // SAFETY: see the module documentation; the pointer is to sixteen f32.
        F16(unsafe { _mm512_loadu_ps(values.as_ptr()) })
    }

    #[inline(always)]
    fn load(values: &[f32]) -> Self {
        let values = &values[..16];
        // SAFETY: see the module documentation; the slice holds sixteen f32.
        F16(unsafe { _mm512_loadu_ps(values.as_ptr()) })
    }

    #[inline(always)]
    fn append_to(self, out: &mut Vec<f32>) {
        let mut values = [0.0f32; 16];
        // SAFETY: see the module documentation; the pointer is to sixteen f32.
        unsafe { _mm512_storeu_ps(values.as_mut_ptr(), self.0) };
        out.extend_from_slice(&values);
    }

    #[inline(always)]
    fn store(self, out: &mut [f32]) {
        let out = &mut out[..16];
        // SAFETY: see the module documentation; the slice holds sixteen f32.
        unsafe { _mm512_storeu_ps(out.as_mut_ptr(), self.0) };
    }

    #[inline(always)]
    fn max(self, other: Self) -> Self {
        // SAFETY: see the module documentation.
        F16(unsafe { _mm512_max_ps(self.0, other.0) })
    }

    #[inline(always)]
    fn sqrt(self) -> Self {
        // SAFETY: see the module documentation.
        F16(unsafe { _mm512_sqrt_ps(self.0) })
    }

    #[inline(always)]
    fn mul_add(self, a: Self, b: Self) -> Self {
        // SAFETY: see the module documentation.
        F16(unsafe { _mm512_fmadd_ps(self.0, a.0, b.0) })
    }

    #[inline(always)]
    fn element_sum(self) -> f32 {
        // SAFETY: see the module documentation. Halves down to one lane: a fixed order.
        unsafe {
            let low = _mm512_castps512_ps256(self.0);
            let high = _mm256_castpd_ps(_mm512_extractf64x4_pd::<1>(_mm512_castps_pd(self.0)));
            let eight = _mm256_add_ps(low, high);
            let four = _mm_add_ps(
                _mm256_castps256_ps128(eight),
                _mm256_extractf128_ps::<1>(eight),
            );
            let two = _mm_add_ps(four, _mm_movehl_ps(four, four));
            _mm_cvtss_f32(_mm_add_ss(two, _mm_movehdup_ps(two)))
        }
    }

    #[inline(always)]
    fn cmplt(self, other: Self) -> Mask16 {
        // SAFETY: see the module documentation.
        Mask16(unsafe { _mm512_cmp_ps_mask::<_CMP_LT_OQ>(self.0, other.0) })
    }

    #[inline(always)]
    fn cmpgt(self, other: Self) -> Mask16 {
        // SAFETY: see the module documentation.
        Mask16(unsafe { _mm512_cmp_ps_mask::<_CMP_GT_OQ>(self.0, other.0) })
    }

    #[inline(always)]
    fn select(mask: Mask16, a: Self, b: Self) -> Self {
        // SAFETY: see the module documentation. The blend takes its second operand where the
        // mask is set.
        F16(unsafe { _mm512_mask_blend_ps(mask.0, b.0, a.0) })
    }

    #[inline(always)]
    fn bitmask(mask: Mask16) -> u32 {
        u32::from(mask.0)
    }

    #[inline(always)]
    fn write_hits(hits: u32, first: u32, out: &mut [u32]) -> usize {
        let out = &mut out[..16];
        // SAFETY: see the module documentation; `out` holds sixteen u32. The compress packs
        // the hit lanes' indices to the front, in lane order.
        unsafe {
            let lanes = _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
            let indices = _mm512_add_epi32(_mm512_set1_epi32(first as i32), lanes);
            let packed = _mm512_maskz_compress_epi32(hits as __mmask16, indices);
            _mm512_storeu_si512(out.as_mut_ptr().cast(), packed);
        }
        (hits & 0xffff).count_ones() as usize
    }

    #[inline(always)]
    fn transpose4(rows: &[Vec4; MAX_WIDTH]) -> [Self; 4] {
        transposed(|k| rows[k].into())
    }

    #[inline(always)]
    fn transpose(points: &[Vec3A; MAX_WIDTH]) -> [Self; 3] {
        // The w row is computed and dropped: the compiler leaves its shuffle out.
        let [x, y, z, _] = transposed(|k| points[k].into());
        [x, y, z]
    }
}

/// Rows 0 to 15 (`part(k)`, four f32 each) by component: register k holds rows k, k + 4,
/// k + 8 and k + 12 in its four 128-bit parts, and within each part this is the 4 x 4
/// transpose, so lane m of x is row m's x.
#[inline(always)]
fn transposed(part: impl Fn(usize) -> __m128) -> [F16; 4] {
    // SAFETY: see the module documentation.
    unsafe {
        let row = |k: usize| {
            let r = _mm512_castps128_ps512(part(k));
            let r = _mm512_insertf32x4::<1>(r, part(k + 4));
            let r = _mm512_insertf32x4::<2>(r, part(k + 8));
            _mm512_insertf32x4::<3>(r, part(k + 12))
        };
        let (r0, r1, r2, r3) = (row(0), row(1), row(2), row(3));
        let xy01 = _mm512_unpacklo_ps(r0, r1);
        let xy23 = _mm512_unpacklo_ps(r2, r3);
        let zw01 = _mm512_unpackhi_ps(r0, r1);
        let zw23 = _mm512_unpackhi_ps(r2, r3);
        [
            F16(_mm512_shuffle_ps::<0x44>(xy01, xy23)),
            F16(_mm512_shuffle_ps::<0xEE>(xy01, xy23)),
            F16(_mm512_shuffle_ps::<0x44>(zw01, zw23)),
            F16(_mm512_shuffle_ps::<0xEE>(zw01, zw23)),
        ]
    }
}
