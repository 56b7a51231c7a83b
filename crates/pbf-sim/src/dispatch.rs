//! Where the SIMD path is entered: [`for_each_chunk`] runs a pass, generic in its lane type,
//! on the lanes of the [`Simd`] path asked for.
//!
//! The wide paths run inside functions marked `#[target_feature]`: the closure that calls the
//! kernel is written in them, so it inherits their features (closures do; functions they call
//! do not, which is why every kernel and lane operation is `#[inline(always)]`).

use glam::Vec4;
use rayon::prelude::*;

use super::lanes::{Lane, Wide as Scalar};
#[cfg(target_arch = "x86_64")]
use super::lanes::{F16, F8};
use super::simd::{Path, Simd};

/// Work on one chunk of particles (chunk `c` holds sorted particles `c * CHUNK ..`), given
/// the chunk's `Item`: its slices of the pass's outputs and inputs.
pub(crate) trait ChunkKernel<Item>: Sync {
    /// Does the chunk's work with lanes `L`. Implementations must be `#[inline(always)]`.
    fn chunk<L: Lane>(&self, c: usize, item: Item);
}

/// Runs `kernel` on every chunk, in parallel, with `items` (one per chunk) on the lanes of
/// `simd`.
pub(crate) fn for_each_chunk<Item, I, K>(simd: Simd, items: I, kernel: &K)
where
    Item: Send,
    I: IndexedParallelIterator<Item = Item>,
    K: ChunkKernel<Item>,
{
    match simd.path() {
        Path::Scalar => items
            .enumerate()
            .for_each(|(c, item)| kernel.chunk::<Scalar<1>>(c, item)),
        #[cfg(target_arch = "x86_64")]
        // SAFETY: a `Simd` of this path is only made once the CPU has said it has AVX2 and
        // FMA (`simd::Path::is_available`).
        Path::Avx2 => unsafe {
            if has_avx512vl() {
                avx2_with_avx512vl(items, kernel)
            } else {
                avx2(items, kernel)
            }
        },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: as above, for AVX-512 F, AVX2 and FMA.
        Path::Avx512 => unsafe { avx512(items, kernel) },
        _ => items
            .enumerate()
            .for_each(|(c, item)| kernel.chunk::<Vec4>(c, item)),
    }
}

/// A wide path's entry: the closure that calls the kernel is written here, inside the
/// feature-marked function, so it inherits the features (see the module documentation).
macro_rules! wide_path {
    ($name:ident, $features:literal, $lane:ty) => {
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = $features)]
        unsafe fn $name<Item, I, K>(items: I, kernel: &K)
        where
            Item: Send,
            I: IndexedParallelIterator<Item = Item>,
            K: ChunkKernel<Item>,
        {
            items
                .enumerate()
                .for_each(|(c, item)| kernel.chunk::<$lane>(c, item));
        }
    };
}

wide_path!(avx2, "avx2,fma", F8);
// The same eight-lane kernels where the CPU also has AVX-512 VL: the compiler may then use
// 32 vector registers instead of 16 (the pair loops' constants no longer spill to the stack)
// and the EVEX forms of the same instructions. The operations, and so the bits, are the
// AVX2 path's (checked below); measured 5 % faster on the constraint solve.
wide_path!(avx2_with_avx512vl, "avx512f,avx512vl,avx2,fma", F8);

/// Whether this CPU has AVX-512 F and VL (std caches the answer).
#[cfg(target_arch = "x86_64")]
fn has_avx512vl() -> bool {
    std::arch::is_x86_feature_detected!("avx512f")
        && std::arch::is_x86_feature_detected!("avx512vl")
}
wide_path!(avx512, "avx512f,avx2,fma", F16);

#[cfg(all(test, target_arch = "x86_64"))]
mod tests {
    use super::*;
    use crate::kernels::Kernels;
    use crate::lanes::{Lane, LaneKernels};
    use glam::Vec3A;

    /// Every kernel of the pair loops on eight lanes, written out per chunk of points.
    struct Terms<'a>(&'a [Vec3A]);

    impl<'a> ChunkKernel<&'a mut Vec<f32>> for Terms<'_> {
        #[inline(always)]
        fn chunk<L: Lane>(&self, c: usize, out: &'a mut Vec<f32>) {
            let k = Kernels::new(0.1);
            let lanes = LaneKernels::<L>::new(&k);
            let group: Vec<u32> = (0..self.0.len() as u32).collect();
            for group in group.chunks(L::WIDTH) {
                let r = lanes.offsets(self.0[c], self.0, group);
                lanes.poly6(r.r2).append_to(out);
                lanes.spiky_grad_factor(r.r2).append_to(out);
                out.push(r.x.mul_add(r.y, r.z).element_sum());
            }
        }
    }

    /// The AVX2 path entered with AVX-512 VL enabled computes the same bits as without it.
    #[test]
    fn the_avx2_path_gives_the_same_bits_with_and_without_avx512vl() {
        if !(crate::simd::Path::Avx2.is_available() && has_avx512vl()) {
            return;
        }
        let points: Vec<Vec3A> = (0..37)
            .map(|j| {
                let t = j as f32 * 0.37;
                Vec3A::new(t.sin(), t.cos(), (1.7 * t).sin()) * 0.06
            })
            .collect();
        let run = |with_vl: bool| {
            let mut outs = vec![Vec::new(); points.len()];
            let items = outs.par_iter_mut();
            // SAFETY: both entries' features were checked above.
            unsafe {
                if with_vl {
                    avx2_with_avx512vl(items, &Terms(&points));
                } else {
                    avx2(items, &Terms(&points));
                }
            }
            outs.concat()
                .iter()
                .map(|x| x.to_bits())
                .collect::<Vec<u32>>()
        };
        assert_eq!(run(false), run(true));
    }
}
