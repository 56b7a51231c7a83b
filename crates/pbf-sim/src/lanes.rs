//! Several neighbours at a time: the pair loops of every pass on SIMD lanes of a width chosen
//! at run time (`simd::Simd`).
//!
//! A pass is written once, generic in its [`Lane`] type, and walks a particle's neighbour list
//! in groups of `L::WIDTH`; the last group is padded with a point far outside the kernel, whose
//! every term is exactly zero. The lane types:
//! - `glam::Vec4`: four lanes on SSE2 (x86-64's baseline; NEON on aarch64, plain scalar code
//!   elsewhere). Only add, multiply, divide and square root, each correctly rounded, and no
//!   fused multiply-add: the reference path, the same bits on every machine.
//! - `F8`: eight lanes of AVX2 with FMA, written with the intrinsics (`lanes/avx2.rs`).
//! - `F16`: sixteen lanes of AVX-512 F (`lanes/avx512.rs`).
//! - [`Wide<N>`]: N lanes as a plain array; `Wide<1>` is the scalar path (its `mul_add` fused
//!   in software where the CPU has no FMA). As `Wide<8>` under AVX2 the compiler made two SSE
//!   halves with spills, 1.5 times slower than SSE2: hence the intrinsics above.
//!
//! The wide paths' `mul_add` is fused, and their lane sums run in another order, so they
//! differ from the reference in the last bits; each is still bit-identical for any thread
//! count.

use std::ops::{Add, AddAssign, BitAnd, Div, Mul, MulAssign, Neg, Sub, SubAssign};

use glam::{BVec4A, Vec3A, Vec4};

use super::kernels::Kernels;

/// `+ - * /` and their assignments for a lane type wrapping one vector register, each one
/// intrinsic (the caller's module states why its `unsafe` is sound).
#[cfg(target_arch = "x86_64")]
macro_rules! intrinsic_ops {
    ($lane:ident, $add:ident, $sub:ident, $mul:ident, $div:ident) => {
        intrinsic_ops!(@one $lane, Add, add, AddAssign, add_assign, $add);
        intrinsic_ops!(@one $lane, Sub, sub, SubAssign, sub_assign, $sub);
        intrinsic_ops!(@one $lane, Mul, mul, MulAssign, mul_assign, $mul);
        intrinsic_ops!(@one $lane, Div, div, DivAssign, div_assign, $div);
    };
    (@one $lane:ident, $trait:ident, $method:ident, $assign:ident, $assign_method:ident, $intrinsic:ident) => {
        impl std::ops::$trait for $lane {
            type Output = Self;
            #[inline(always)]
            fn $method(self, other: Self) -> Self {
                // SAFETY: see the module documentation.
                $lane(unsafe { $intrinsic(self.0, other.0) })
            }
        }
        impl std::ops::$assign for $lane {
            #[inline(always)]
            fn $assign_method(&mut self, other: Self) {
                *self = std::ops::$trait::$method(*self, other);
            }
        }
    };
}

#[cfg(target_arch = "x86_64")]
mod avx2;
#[cfg(target_arch = "x86_64")]
mod avx512;
#[cfg(target_arch = "x86_64")]
pub(crate) use avx2::F8;
#[cfg(target_arch = "x86_64")]
pub(crate) use avx512::F16;

/// A vector of `WIDTH` f32 lanes with the operations the pair loops use.
pub(crate) trait Lane:
    Copy
    + Send
    + Sync
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + AddAssign
    + SubAssign
    + MulAssign
{
    /// Lanes per vector: the size of a neighbour group.
    const WIDTH: usize;
    /// One boolean per lane.
    type Mask: Copy + BitAnd<Output = Self::Mask>;
    /// All lanes 0.
    const ZERO: Self;
    /// All lanes 1.
    const ONE: Self;
    /// `value` in every lane.
    fn splat(value: f32) -> Self;
    /// Lane k is `f(k)`.
    fn from_fn(f: impl FnMut(usize) -> f32) -> Self;
    /// The first `WIDTH` values of `values`.
    fn load(values: &[f32]) -> Self;
    /// Appends the lanes to `out`, in order.
    fn append_to(self, out: &mut Vec<f32>);
    /// Writes the lanes to `out[..WIDTH]`, in order.
    fn store(self, out: &mut [f32]);

    /// Per lane maximum.
    fn max(self, other: Self) -> Self;
    /// Per lane square root (correctly rounded).
    fn sqrt(self) -> Self;
    /// `self * a + b`: fused (one rounding) on the wide paths, two roundings on `Vec4`.
    fn mul_add(self, a: Self, b: Self) -> Self;
    /// The sum of the lanes, in a fixed order.
    fn element_sum(self) -> f32;
    /// The sums of four vectors' lanes, each in a fixed order (not necessarily
    /// [`Lane::element_sum`]'s): a particle's sums at the end of its pair loop.
    #[inline(always)]
    fn element_sums(a: Self, b: Self, c: Self, d: Self) -> Vec4 {
        Vec4::new(
            a.element_sum(),
            b.element_sum(),
            c.element_sum(),
            d.element_sum(),
        )
    }
    /// The sums of three vectors' lanes as a vector: [`Lane::element_sums`] with a zero
    /// fourth.
    #[inline(always)]
    fn element_sums3(x: Self, y: Self, z: Self) -> Vec3A {
        Vec3A::from_vec4(Self::element_sums(x, y, z, Self::ZERO))
    }
    /// One sum per vector: lane k holds the sum of the lanes of `vectors[k]` (the first
    /// `WIDTH` vectors are read), each in a fixed order. The sums of a lane's width of
    /// particles, turned into lanes, so that what the particles compute from their sums runs
    /// once per `WIDTH` particles.
    #[inline(always)]
    fn transposed_sums(vectors: &[Self; MAX_WIDTH]) -> Self {
        let mut sums = [0.0f32; MAX_WIDTH];
        for (sum, vector) in sums.iter_mut().zip(vectors).take(Self::WIDTH) {
            *sum = vector.element_sum();
        }
        Self::load(&sums)
    }
    /// Per lane `self < other`.
    fn cmplt(self, other: Self) -> Self::Mask;
    /// Per lane `self > other`.
    fn cmpgt(self, other: Self) -> Self::Mask;
    /// Per lane `if mask { a } else { b }`.
    fn select(mask: Self::Mask, a: Self, b: Self) -> Self;
    /// Bit k set where lane k of `mask` is true.
    fn bitmask(mask: Self::Mask) -> u32;
    /// Writes `first + k` for every bit k set in `hits` (below `WIDTH`), in ascending order,
    /// to the front of `out`, and returns how many. `out` must hold at least `WIDTH` entries:
    /// all of them may be overwritten.
    ///
    /// Branch-free: every candidate is written and the count advances only on a hit. A loop
    /// over the set bits instead has a trip count the CPU cannot predict, and its misses cost
    /// more than the neighbour search's distance tests.
    #[inline(always)]
    fn write_hits(hits: u32, first: u32, out: &mut [u32]) -> usize {
        let out = &mut out[..Self::WIDTH];
        let mut written = 0usize;
        for k in 0..Self::WIDTH {
            // `written <= k < WIDTH`: in bounds.
            out[written.min(Self::WIDTH - 1)] = first + k as u32;
            written += ((hits >> k) & 1) as usize;
        }
        written
    }
    /// The x, y and z of the first `WIDTH` points, by coordinate.
    #[inline(always)]
    fn transpose(points: &[Vec3A; MAX_WIDTH]) -> [Self; 3] {
        [
            Self::from_fn(|k| points[k].x),
            Self::from_fn(|k| points[k].y),
            Self::from_fn(|k| points[k].z),
        ]
    }
    /// The x, y, z and w of the first `WIDTH` rows, by component.
    #[inline(always)]
    fn transpose4(rows: &[Vec4; MAX_WIDTH]) -> [Self; 4] {
        [
            Self::from_fn(|k| rows[k].x),
            Self::from_fn(|k| rows[k].y),
            Self::from_fn(|k| rows[k].z),
            Self::from_fn(|k| rows[k].w),
        ]
    }
}

impl Lane for Vec4 {
    const WIDTH: usize = 4;
    type Mask = BVec4A;
    const ZERO: Self = Vec4::ZERO;
    const ONE: Self = Vec4::ONE;

    #[inline(always)]
    fn splat(value: f32) -> Self {
        Vec4::splat(value)
    }

    #[inline(always)]
    fn from_fn(mut f: impl FnMut(usize) -> f32) -> Self {
        Vec4::new(f(0), f(1), f(2), f(3))
    }

    #[inline(always)]
    fn load(values: &[f32]) -> Self {
        Vec4::from_slice(values)
    }

    #[inline(always)]
    fn append_to(self, out: &mut Vec<f32>) {
        out.extend_from_slice(&self.to_array());
    }

    #[inline(always)]
    fn store(self, out: &mut [f32]) {
        self.write_to_slice(&mut out[..4]);
    }

    #[inline(always)]
    fn max(self, other: Self) -> Self {
        Vec4::max(self, other)
    }

    #[inline(always)]
    fn sqrt(self) -> Self {
        sqrt(self)
    }

    #[inline(always)]
    fn mul_add(self, a: Self, b: Self) -> Self {
        self * a + b
    }

    #[inline(always)]
    fn element_sum(self) -> f32 {
        Vec4::element_sum(self)
    }

    #[inline(always)]
    fn cmplt(self, other: Self) -> BVec4A {
        Vec4::cmplt(self, other)
    }

    #[inline(always)]
    fn cmpgt(self, other: Self) -> BVec4A {
        Vec4::cmpgt(self, other)
    }

    #[inline(always)]
    fn select(mask: BVec4A, a: Self, b: Self) -> Self {
        Vec4::select(mask, a, b)
    }

    #[inline(always)]
    fn bitmask(mask: BVec4A) -> u32 {
        mask.bitmask()
    }
}

/// N f32 lanes as an array; see the module documentation. Aligned so that a 16-lane vector is
/// one AVX-512 register load.
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C, align(64))]
pub(crate) struct Wide<const N: usize>(pub [f32; N]);

/// One boolean per lane of a [`Wide`].
#[derive(Clone, Copy, Debug)]
pub(crate) struct WideMask<const N: usize>([bool; N]);

impl<const N: usize> BitAnd for WideMask<N> {
    type Output = Self;
    #[inline(always)]
    fn bitand(self, other: Self) -> Self {
        WideMask(std::array::from_fn(|k| self.0[k] & other.0[k]))
    }
}

macro_rules! wide_binary {
    ($trait:ident, $method:ident, $assign:ident, $assign_method:ident, $op:tt) => {
        impl<const N: usize> $trait for Wide<N> {
            type Output = Self;
            #[inline(always)]
            fn $method(self, other: Self) -> Self {
                Wide(std::array::from_fn(|k| self.0[k] $op other.0[k]))
            }
        }
        impl<const N: usize> $assign for Wide<N> {
            #[inline(always)]
            fn $assign_method(&mut self, other: Self) {
                *self = *self $op other;
            }
        }
    };
}

wide_binary!(Add, add, AddAssign, add_assign, +);
wide_binary!(Sub, sub, SubAssign, sub_assign, -);
wide_binary!(Mul, mul, MulAssign, mul_assign, *);

impl<const N: usize> Div for Wide<N> {
    type Output = Self;
    #[inline(always)]
    fn div(self, other: Self) -> Self {
        Wide(std::array::from_fn(|k| self.0[k] / other.0[k]))
    }
}

impl<const N: usize> Neg for Wide<N> {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        Wide(self.0.map(|x| -x))
    }
}

impl<const N: usize> Lane for Wide<N> {
    const WIDTH: usize = N;
    type Mask = WideMask<N>;
    const ZERO: Self = Wide([0.0; N]);
    const ONE: Self = Wide([1.0; N]);

    #[inline(always)]
    fn splat(value: f32) -> Self {
        Wide([value; N])
    }

    #[inline(always)]
    fn from_fn(f: impl FnMut(usize) -> f32) -> Self {
        Wide(std::array::from_fn(f))
    }

    #[inline(always)]
    fn load(values: &[f32]) -> Self {
        Wide(std::array::from_fn(|k| values[k]))
    }

    #[inline(always)]
    fn append_to(self, out: &mut Vec<f32>) {
        out.extend_from_slice(&self.0);
    }

    #[inline(always)]
    fn store(self, out: &mut [f32]) {
        out[..N].copy_from_slice(&self.0);
    }

    #[inline(always)]
    fn max(self, other: Self) -> Self {
        // Not f32::max: its NaN rules cost a compare more per lane. The kernels' operands
        // are finite, where the two agree.
        Wide(std::array::from_fn(|k| {
            if self.0[k] > other.0[k] {
                self.0[k]
            } else {
                other.0[k]
            }
        }))
    }

    #[inline(always)]
    fn sqrt(self) -> Self {
        Wide(self.0.map(f32::sqrt))
    }

    #[inline(always)]
    fn mul_add(self, a: Self, b: Self) -> Self {
        Wide(std::array::from_fn(|k| self.0[k].mul_add(a.0[k], b.0[k])))
    }

    #[inline(always)]
    fn element_sum(self) -> f32 {
        // Halving: the vector instructions' natural order, fixed for a given N.
        let mut lanes = self.0;
        let mut width = N;
        while width > 1 {
            let half = width / 2;
            for k in 0..half {
                lanes[k] += lanes[k + half];
            }
            if width % 2 == 1 {
                lanes[0] += lanes[width - 1];
            }
            width = half;
        }
        lanes[0]
    }

    #[inline(always)]
    fn cmplt(self, other: Self) -> WideMask<N> {
        WideMask(std::array::from_fn(|k| self.0[k] < other.0[k]))
    }

    #[inline(always)]
    fn cmpgt(self, other: Self) -> WideMask<N> {
        WideMask(std::array::from_fn(|k| self.0[k] > other.0[k]))
    }

    #[inline(always)]
    fn select(mask: WideMask<N>, a: Self, b: Self) -> Self {
        Wide(std::array::from_fn(
            |k| if mask.0[k] { a.0[k] } else { b.0[k] },
        ))
    }

    #[inline(always)]
    fn bitmask(mask: WideMask<N>) -> u32 {
        (0..N).fold(0, |bits, k| bits | (u32::from(mask.0[k]) << k))
    }
}

/// The widest lane type: AVX-512's 16 f32.
pub(crate) const MAX_WIDTH: usize = 16;

/// Kernel constants splatted across the lanes.
#[derive(Clone, Copy)]
pub(crate) struct LaneKernels<L> {
    h: L,
    h2: L,
    poly6_norm: L,
    spiky_grad_norm: L,
    /// Offset of the padding point: outside the kernel on every axis.
    pad: Vec3A,
}

/// Offsets r = x_i - x_j of a group of neighbours, by coordinate, and their squared lengths.
#[derive(Clone, Copy)]
pub(crate) struct Offsets<L> {
    /// x components, m.
    pub x: L,
    /// y components, m.
    pub y: L,
    /// z components, m.
    pub z: L,
    /// Squared lengths, m².
    pub r2: L,
}

impl<L: Lane> LaneKernels<L> {
    /// The constants of `k` on the lanes.
    #[inline(always)]
    pub fn new(k: &Kernels) -> Self {
        Self {
            h: L::splat(k.h),
            h2: L::splat(k.h2),
            poly6_norm: L::splat(k.poly6_norm()),
            spiky_grad_norm: L::splat(k.spiky_grad_norm()),
            pad: Vec3A::splat(2.0 * k.h),
        }
    }

    /// The offsets from `p` to the neighbours `group` (1 to `L::WIDTH` indices) of `positions`.
    #[inline(always)]
    pub fn offsets(&self, p: Vec3A, positions: &[Vec3A], group: &[u32]) -> Offsets<L> {
        let [qx, qy, qz] = gather_points::<L>(positions, group, self.padding(p));
        self.offsets_to(p, qx, qy, qz)
    }

    /// The point the padding lanes of a group around `p` hold: outside the kernel.
    #[inline(always)]
    pub fn padding(&self, p: Vec3A) -> Vec3A {
        p + self.pad
    }

    /// The offsets from `p` to the points with coordinates `qx`, `qy`, `qz` (padding lanes
    /// at [`LaneKernels::padding`]).
    #[inline(always)]
    pub fn offsets_to(&self, p: Vec3A, qx: L, qy: L, qz: L) -> Offsets<L> {
        let (x, y, z) = (L::splat(p.x) - qx, L::splat(p.y) - qy, L::splat(p.z) - qz);
        Offsets {
            x,
            y,
            z,
            r2: x * x + y * y + z * z,
        }
    }

    /// poly6 of the squared lengths; 0 at and beyond h.
    #[inline(always)]
    pub fn poly6(&self, r2: L) -> L {
        let d = (self.h2 - r2).max(L::ZERO);
        self.poly6_norm * d * d * d
    }

    /// The factor f with grad spiky = f * r, for the offsets; 0 at r = 0 and beyond h.
    #[inline(always)]
    pub fn spiky_grad_factor(&self, r2: L) -> L {
        let inside = r2.cmplt(self.h2) & r2.cmpgt(L::ZERO);
        let len = r2.sqrt();
        let d = self.h - len;
        // Lanes outside the kernel divide by a harmless 1 and are then zeroed.
        let safe_len = L::select(inside, len, L::ONE);
        L::select(inside, -self.spiky_grad_norm * d * d / safe_len, L::ZERO)
    }
}

/// v_i - v_j for the neighbours `group`, by component (0 in padding lanes).
pub(crate) struct VelocityOffsets<L> {
    /// x components, m/s.
    pub x: L,
    /// y components, m/s.
    pub y: L,
    /// z components, m/s.
    pub z: L,
}

/// v_i - v_j for the neighbours `group` of a particle moving at `v`.
#[inline(always)]
pub(crate) fn velocity_offsets<L: Lane>(
    v: Vec3A,
    velocity: &[Vec3A],
    group: &[u32],
) -> VelocityOffsets<L> {
    // Padding lanes hold v itself: v - v is 0.
    let [qx, qy, qz] = gather_points::<L>(velocity, group, v);
    VelocityOffsets {
        x: L::splat(v.x) - qx,
        y: L::splat(v.y) - qy,
        z: L::splat(v.z) - qz,
    }
}

/// The x, y and z of `points[j]` for the indices `group` (1 to `L::WIDTH`), by coordinate;
/// lanes past the group hold `padding`.
///
/// Loaded a point at a time and transposed. The CPU's gather instructions, on the same array
/// or on separate coordinate columns, were measured slower on the dam break (the constraint
/// solve 25 % slower with AVX2 gathers of the positions, 3 % with a gather of the lambdas).
#[inline(always)]
pub(crate) fn gather_points<L: Lane>(points: &[Vec3A], group: &[u32], padding: Vec3A) -> [L; 3] {
    L::transpose(&load_group::<L, _>(points, group, padding))
}

/// The four components of `rows[j]` for the indices `group` (1 to `L::WIDTH`), by
/// component; lanes past the group hold `padding`. A point with a value in its fourth lane
/// (the lambda pass's output) comes in the loads of the point alone.
#[inline(always)]
pub(crate) fn gather_rows<L: Lane>(rows: &[Vec4], group: &[u32], padding: Vec4) -> [L; 4] {
    L::transpose4(&load_group::<L, _>(rows, group, padding))
}

/// `values[j]` for the indices `group`, then `padding` up to `L::WIDTH`.
#[inline(always)]
fn load_group<L: Lane, T: Copy + Default>(
    values: &[T],
    group: &[u32],
    padding: T,
) -> [T; MAX_WIDTH] {
    debug_assert!(group.len() <= L::WIDTH && L::WIDTH <= MAX_WIDTH);
    let mut loaded = [T::default(); MAX_WIDTH];
    // Sixteen lanes keep the per-lane form: the compiler turned the plain loop into the
    // CPU's gather instructions there, and the AVX-512 constraint solve 1.7 times slower.
    if L::WIDTH <= 8 && group.len() == L::WIDTH {
        // A full group (all but a particle's last): no lane asks whether it is padding.
        for (slot, &j) in loaded.iter_mut().zip(group) {
            *slot = values[j as usize];
        }
    } else {
        for (k, slot) in loaded.iter_mut().enumerate().take(L::WIDTH) {
            *slot = group.get(k).map_or(padding, |&j| values[j as usize]);
        }
    }
    loaded
}

/// A lane per neighbour of `group`: `value(j)` for neighbour j, 0 in padding lanes.
#[inline(always)]
pub(crate) fn gather<L: Lane>(group: &[u32], value: impl Fn(usize) -> f32) -> L {
    L::from_fn(|k| group.get(k).map_or(0.0, |&j| value(j as usize)))
}

/// Square root per lane (correctly rounded, as `f32::sqrt`).
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn sqrt(x: Vec4) -> Vec4 {
    // SAFETY: SSE is part of the x86-64 baseline: every x86-64 CPU has `sqrtps`.
    Vec4::from(unsafe { std::arch::x86_64::_mm_sqrt_ps(x.into()) })
}

/// Square root per lane (correctly rounded, as `f32::sqrt`).
#[cfg(not(target_arch = "x86_64"))]
#[inline(always)]
fn sqrt(x: Vec4) -> Vec4 {
    Vec4::from_array(x.to_array().map(f32::sqrt))
}
#[cfg(test)]
mod tests {
    use super::*;

    fn lanes_of<L: Lane>(x: L) -> Vec<f32> {
        let mut out = Vec::new();
        x.append_to(&mut out);
        out
    }

    /// Every lane type against the scalar kernels, with full and padded groups, and its lane
    /// sum and transpose against plain arithmetic.
    fn check<L: Lane>() {
        let k = Kernels::new(0.1);
        let lanes = LaneKernels::<L>::new(&k);
        let p = Vec3A::new(0.5, 0.5, 0.5);
        let positions: Vec<Vec3A> = (0..L::WIDTH + 3)
            .map(|j| match j % 4 {
                0 => Vec3A::new(0.52, 0.47, 0.51 + 0.001 * j as f32),
                1 => p,
                2 => Vec3A::new(0.58, 0.55, 0.5),
                _ => Vec3A::new(0.7, 0.5, 0.5),
            })
            .collect();
        let all: Vec<u32> = (0..L::WIDTH as u32).collect();
        let part: Vec<u32> = all
            .iter()
            .copied()
            .rev()
            .take(L::WIDTH.div_ceil(2))
            .collect();
        for group in [&all[..], &part[..]] {
            let r = lanes.offsets(p, &positions, group);
            let w = lanes_of(lanes.poly6(r.r2));
            let f = lanes_of(lanes.spiky_grad_factor(r.r2));
            let x = lanes_of(r.x);
            for lane in 0..L::WIDTH {
                let Some(&j) = group.get(lane) else {
                    assert_eq!((w[lane], f[lane]), (0.0, 0.0), "padding lane {lane}");
                    continue;
                };
                let offset = p - positions[j as usize];
                assert_eq!(x[lane], offset.x, "lane {lane}");
                let poly6 = k.poly6(offset.length_squared());
                assert!((w[lane] - poly6).abs() <= 1e-6 * poly6.abs().max(1.0));
                let grad = k.spiky_grad(offset, offset.length());
                let lane_grad = offset * f[lane];
                assert!((grad - lane_grad).length() <= 1e-6 * grad.length().max(1.0));
            }
        }
        let values = L::from_fn(|k| k as f32 + 0.5);
        let expected: f32 = (0..L::WIDTH).map(|k| k as f32 + 0.5).sum();
        assert_eq!(values.element_sum(), expected);
        // Small integers and halves: every order of summing gives the exact sum.
        let sums = L::element_sums(values, values * L::splat(2.0), L::ONE, -values);
        assert_eq!(
            sums,
            Vec4::new(expected, 2.0 * expected, L::WIDTH as f32, -expected)
        );
        let sums3 = L::element_sums3(values, L::ZERO, values);
        assert_eq!(sums3, Vec3A::new(expected, 0.0, expected));
        let mut vectors = [L::ZERO; MAX_WIDTH];
        for (m, vector) in vectors.iter_mut().enumerate().take(L::WIDTH) {
            *vector = values * L::splat(m as f32 + 1.0);
        }
        let by_lane: Vec<f32> = (0..L::WIDTH).map(|m| expected * (m as f32 + 1.0)).collect();
        assert_eq!(lanes_of(L::transposed_sums(&vectors)), by_lane);
        let fused = L::splat(3.0).mul_add(L::splat(2.0), L::ONE);
        assert_eq!(lanes_of(fused), vec![7.0; L::WIDTH]);
    }

    #[test]
    fn every_lane_type_agrees_with_the_scalar_kernels_and_pads_with_zeros() {
        check::<Vec4>();
        check::<Wide<1>>();
        #[cfg(target_arch = "x86_64")]
        for simd in super::super::simd::Simd::available() {
            // Outside their paths the intrinsics are called, not inlined: slow, still exact.
            match simd.name() {
                "avx2" => check::<F8>(),
                "avx512" => check::<F16>(),
                _ => {}
            }
        }
    }
}
