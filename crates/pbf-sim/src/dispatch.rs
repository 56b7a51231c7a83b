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
        Path::Avx2 => unsafe { avx2(items, kernel) },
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
wide_path!(avx512, "avx512f,avx2,fma", F16);
