//! The one parallel pattern of the solver: every particle computes its own value from its
//! neighbours (gather only). Work is split in the neighbour lists' fixed chunks, so the result
//! is bit-identical for any number of threads.
//!
//! A pass is a [`ParticleKernel`], generic in its lane type, run on the SIMD path of the
//! caller's choice through `dispatch`.

use rayon::prelude::*;

use super::dispatch::{for_each_chunk, ChunkKernel};
use super::lanes::Lane;
use super::neighbours::{ChunkNeighbours, NeighbourLists, CHUNK};
use super::simd::Simd;

/// One particle's value from its neighbours.
pub(crate) trait ParticleKernel: Sync {
    /// What each particle gets.
    type Value: Send;
    /// Particle `i`'s value. Implementations must be `#[inline(always)]`.
    fn value<L: Lane>(&self, i: usize, neighbours: &[u32]) -> Self::Value;
}

/// `out[i] = kernel.value(i, neighbours of i)` for every particle, in parallel.
pub(crate) fn map_particles<K: ParticleKernel>(
    simd: Simd,
    out: &mut [K::Value],
    lists: &NeighbourLists,
    kernel: &K,
) {
    let items = out.par_chunks_mut(CHUNK).zip(lists.chunks().par_iter());
    for_each_chunk(simd, items, &PerParticle(kernel));
}

/// A [`ParticleKernel`] as a [`ChunkKernel`]: the chunk's particles one after the other.
struct PerParticle<'k, K>(&'k K);

impl<'a, K: ParticleKernel> ChunkKernel<(&'a mut [K::Value], &'a ChunkNeighbours)>
    for PerParticle<'_, K>
{
    #[inline(always)]
    fn chunk<L: Lane>(&self, c: usize, (slots, chunk): (&'a mut [K::Value], &'a ChunkNeighbours)) {
        let first = c * CHUNK;
        for (k, slot) in slots.iter_mut().enumerate() {
            *slot = self.0.value::<L>(first + k, chunk.of(k));
        }
    }
}
