//! Eight lanes on AVX2 with FMA: one `__m256` per vector.
//!
//! These values exist only inside the AVX2 path (`dispatch`), which is entered after the CPU
//! said it has AVX2 and FMA (`simd`). That is the safety argument of every `unsafe` block
//! here: each wraps one intrinsic of those features, on values held in registers.

use std::arch::x86_64::*;
use std::ops::{BitAnd, Neg};

use glam::{Vec3A, Vec4};

use super::{Lane, MAX_WIDTH};

/// Eight f32 lanes.
#[derive(Clone, Copy)]
#[repr(transparent)]
pub(crate) struct F8(__m256);

/// One all-ones or all-zeros 32-bit pattern per lane.
#[derive(Clone, Copy)]
#[repr(transparent)]
pub(crate) struct Mask8(__m256);

intrinsic_ops!(
    F8,
    _mm256_add_ps,
    _mm256_sub_ps,
    _mm256_mul_ps,
    _mm256_div_ps
);

impl Neg for F8 {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        // SAFETY: see the module documentation. Flips the sign bits, as f32 negation does.
        F8(unsafe { _mm256_xor_ps(self.0, _mm256_set1_ps(-0.0)) })
    }
}

impl BitAnd for Mask8 {
    type Output = Self;
    #[inline(always)]
    fn bitand(self, other: Self) -> Self {
        // SAFETY: see the module documentation.
        Mask8(unsafe { _mm256_and_ps(self.0, other.0) })
    }
}

/// `values` as a vector; a const, so no instruction runs.
const fn from_array(values: [f32; 8]) -> F8 {
    // SAFETY: `__m256` is eight f32 with no invalid bit patterns.
    F8(unsafe { std::mem::transmute::<[f32; 8], __m256>(values) })
}

impl Lane for F8 {
    const WIDTH: usize = 8;
    type Mask = Mask8;
    const ZERO: Self = from_array([0.0; 8]);
    const ONE: Self = from_array([1.0; 8]);

    #[inline(always)]
    fn splat(value: f32) -> Self {
        // SAFETY: see the module documentation.
        F8(unsafe { _mm256_set1_ps(value) })
    }

    #[inline(always)]
    fn from_fn(f: impl FnMut(usize) -> f32) -> Self {
        let values: [f32; 8] = std::array::from_fn(f);
        // SAFETY: see the module documentation; the pointer is to eight f32.
        F8(unsafe { _mm256_loadu_ps(values.as_ptr()) })
    }

    #[inline(always)]
    fn load(values: &[f32]) -> Self {
        let values = &values[..8];
        // SAFETY: see the module documentation; the slice holds eight f32.
        F8(unsafe { _mm256_loadu_ps(values.as_ptr()) })
    }

    #[inline(always)]
    fn append_to(self, out: &mut Vec<f32>) {
        let mut values = [0.0f32; 8];
        // SAFETY: see the module documentation; the pointer is to eight f32.
        unsafe { _mm256_storeu_ps(values.as_mut_ptr(), self.0) };
        out.extend_from_slice(&values);
    }

    #[inline(always)]
    fn store(self, out: &mut [f32]) {
        let out = &mut out[..8];
        // SAFETY: see the module documentation; the slice holds eight f32.
        unsafe { _mm256_storeu_ps(out.as_mut_ptr(), self.0) };
    }

    #[inline(always)]
    fn max(self, other: Self) -> Self {
        // SAFETY: see the module documentation.
        F8(unsafe { _mm256_max_ps(self.0, other.0) })
    }

    #[inline(always)]
    fn sqrt(self) -> Self {
        // SAFETY: see the module documentation.
        F8(unsafe { _mm256_sqrt_ps(self.0) })
    }

    #[inline(always)]
    fn mul_add(self, a: Self, b: Self) -> Self {
        // SAFETY: see the module documentation.
        F8(unsafe { _mm256_fmadd_ps(self.0, a.0, b.0) })
    }

    #[inline(always)]
    fn element_sum(self) -> f32 {
        // SAFETY: see the module documentation. The halves, then pairs, then the last two: a
        // fixed order.
        unsafe {
            let half = _mm_add_ps(
                _mm256_castps256_ps128(self.0),
                _mm256_extractf128_ps::<1>(self.0),
            );
            let pairs = _mm_add_ps(half, _mm_movehl_ps(half, half));
            _mm_cvtss_f32(_mm_add_ss(pairs, _mm_movehdup_ps(pairs)))
        }
    }

    #[inline(always)]
    fn element_sums(a: Self, b: Self, c: Self, d: Self) -> Vec4 {
        // SAFETY: see the module documentation. Three horizontal adds leave each vector's
        // sum of lanes 0-3 in the low half and of lanes 4-7 in the high half: 11 operations
        // for four sums, where four element_sums take 24 (a fixed order, a different one).
        unsafe {
            let ab = _mm256_hadd_ps(a.0, b.0);
            let cd = _mm256_hadd_ps(c.0, d.0);
            let sums = _mm256_hadd_ps(ab, cd);
            Vec4::from(_mm_add_ps(
                _mm256_castps256_ps128(sums),
                _mm256_extractf128_ps::<1>(sums),
            ))
        }
    }

    #[inline(always)]
    fn transposed_sums(vectors: &[Self; MAX_WIDTH]) -> Self {
        // SAFETY: see the module documentation. Pairwise horizontal adds leave, in each
        // 128-bit half, four vectors' sums of lanes 0-3 (low half) or 4-7 (high half); the
        // halves are then regrouped and added: 9 operations for eight sums, where eight
        // element_sums take 48.
        unsafe {
            let v = vectors;
            let s01 = _mm256_hadd_ps(v[0].0, v[1].0);
            let s23 = _mm256_hadd_ps(v[2].0, v[3].0);
            let s45 = _mm256_hadd_ps(v[4].0, v[5].0);
            let s67 = _mm256_hadd_ps(v[6].0, v[7].0);
            let s0123 = _mm256_hadd_ps(s01, s23);
            let s4567 = _mm256_hadd_ps(s45, s67);
            let low = _mm256_permute2f128_ps::<0x20>(s0123, s4567);
            let high = _mm256_permute2f128_ps::<0x31>(s0123, s4567);
            F8(_mm256_add_ps(low, high))
        }
    }

    #[inline(always)]
    fn cmplt(self, other: Self) -> Mask8 {
        // SAFETY: see the module documentation.
        Mask8(unsafe { _mm256_cmp_ps::<_CMP_LT_OQ>(self.0, other.0) })
    }

    #[inline(always)]
    fn cmpgt(self, other: Self) -> Mask8 {
        // SAFETY: see the module documentation.
        Mask8(unsafe { _mm256_cmp_ps::<_CMP_GT_OQ>(self.0, other.0) })
    }

    #[inline(always)]
    fn select(mask: Mask8, a: Self, b: Self) -> Self {
        // SAFETY: see the module documentation.
        F8(unsafe { _mm256_blendv_ps(b.0, a.0, mask.0) })
    }

    #[inline(always)]
    fn bitmask(mask: Mask8) -> u32 {
        // SAFETY: see the module documentation.
        unsafe { _mm256_movemask_ps(mask.0) as u32 }
    }

    #[inline(always)]
    fn write_hits(hits: u32, first: u32, out: &mut [u32]) -> usize {
        let out = &mut out[..8];
        let packed = &PACKED_LANES[(hits & 0xff) as usize];
        // SAFETY: see the module documentation; `out` holds eight u32 and the table row is
        // eight i32, 32-byte aligned.
        unsafe {
            let lanes = _mm256_load_si256(packed.lanes.as_ptr().cast());
            let indices = _mm256_add_epi32(_mm256_set1_epi32(first as i32), lanes);
            _mm256_storeu_si256(out.as_mut_ptr().cast(), indices);
        }
        usize::from(packed.count)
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

/// Rows 0 to 7 (`row(k)`, four f32 each) by component: rows k and k + 4 share a register, and
/// within each 128-bit half this is the 4 x 4 transpose.
#[inline(always)]
fn transposed(row: impl Fn(usize) -> __m128) -> [F8; 4] {
    // SAFETY: see the module documentation.
    unsafe {
        let r0 = _mm256_set_m128(row(4), row(0));
        let r1 = _mm256_set_m128(row(5), row(1));
        let r2 = _mm256_set_m128(row(6), row(2));
        let r3 = _mm256_set_m128(row(7), row(3));
        let xy01 = _mm256_unpacklo_ps(r0, r1);
        let xy23 = _mm256_unpacklo_ps(r2, r3);
        let zw01 = _mm256_unpackhi_ps(r0, r1);
        let zw23 = _mm256_unpackhi_ps(r2, r3);
        [
            F8(_mm256_shuffle_ps::<0x44>(xy01, xy23)),
            F8(_mm256_shuffle_ps::<0xEE>(xy01, xy23)),
            F8(_mm256_shuffle_ps::<0x44>(zw01, zw23)),
            F8(_mm256_shuffle_ps::<0xEE>(zw01, zw23)),
        ]
    }
}

/// One row of [`PACKED_LANES`].
#[repr(C, align(32))]
struct PackedLanes {
    /// The set bits' lane numbers in ascending order, then zeros.
    lanes: [i32; 8],
    /// How many bits are set.
    count: u8,
}

/// For each 8-bit hit mask, its hit lanes packed to the front: AVX2 has no compress
/// instruction, and this table (256 rows of 64 bytes, in L1 cache while the search runs)
/// turns the search's hit writing into one load, one add and one store, where writing every
/// candidate took eight stores (the search of the 128k dam break on Zen 3: 37 to 28 ms per
/// 1/60 s step of two sub-steps).
static PACKED_LANES: [PackedLanes; 256] = packed_lanes();

const fn packed_lanes() -> [PackedLanes; 256] {
    let mut table = [const {
        PackedLanes {
            lanes: [0; 8],
            count: 0,
        }
    }; 256];
    let mut mask = 0;
    while mask < 256 {
        let mut lane = 0i32;
        let mut count = 0;
        while lane < 8 {
            if mask & (1 << lane) != 0 {
                table[mask].lanes[count] = lane;
                count += 1;
            }
            lane += 1;
        }
        table[mask].count = count as u8;
        mask += 1;
    }
    table
}
