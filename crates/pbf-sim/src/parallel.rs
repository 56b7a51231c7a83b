//! The one parallel pattern of the solver: every particle computes its own value from its
//! neighbours (gather only). Work is split in the neighbour lists' fixed chunks, so the result
//! is bit-identical for any number of threads.
//!
//! A pass is a [`ParticleKernel`], generic in its lane type, run on the SIMD path of the
//! caller's choice through `dispatch`.

use rayon::prelude::*;

use super::dispatch::{for_each_chunk, ChunkKernel};
use super::lanes::{Lane, MAX_WIDTH};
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

/// A pass in two parts: every particle sums `K` terms over its neighbours (the pair loop),
/// then computes its value from those sums. The second part runs once per lane's width of
/// particles, on lanes: [`Lane::transposed_sums`] turns the particles' sums into lanes.
///
/// Why: with about 30 neighbours a particle's pair loop is four groups of eight, and what it
/// did after them one particle at a time (the sums of its lanes, the walls, the constraint,
/// a square root and divisions) cost as much as a group: the constraint solve's time
/// measured as 17 ms fixed per step plus 0.7 ms per neighbour at 32k (one thread).
pub(crate) trait SummingKernel<const K: usize>: Sync {
    /// What each particle gets.
    type Value: Send;
    /// Particle `i`'s `K` sums, each still spread over the lanes. Implementations must be
    /// `#[inline(always)]`.
    fn sums<L: Lane>(&self, i: usize, neighbours: &[u32]) -> [L; K];
    /// The values of particles `first ..` (`out.len()`, at most `L::WIDTH`) from their
    /// sums: lane k of `sums[q]` is particle `first + k`'s sum q (lanes past `out.len()`
    /// hold zeros). Implementations must be `#[inline(always)]`.
    fn finish<L: Lane>(&self, first: usize, sums: &[L; K], out: &mut [Self::Value]);
}

/// `out[i]` from the sums over the neighbours of i, for every particle, in parallel.
pub(crate) fn map_summing<const K: usize, S: SummingKernel<K>>(
    simd: Simd,
    out: &mut [S::Value],
    lists: &NeighbourLists,
    kernel: &S,
) {
    let items = out.par_chunks_mut(CHUNK).zip(lists.chunks().par_iter());
    for_each_chunk(simd, items, &PerBlock::<K, S>(kernel));
}

/// A [`SummingKernel`] as a [`ChunkKernel`]: a lane's width of particles at a time.
struct PerBlock<'k, const K: usize, S>(&'k S);

impl<'a, const K: usize, S: SummingKernel<K>> ChunkKernel<(&'a mut [S::Value], &'a ChunkNeighbours)>
    for PerBlock<'_, K, S>
{
    #[inline(always)]
    fn chunk<L: Lane>(&self, c: usize, (slots, chunk): (&'a mut [S::Value], &'a ChunkNeighbours)) {
        let first = c * CHUNK;
        // Once per chunk, not per block: zeroing it is 80 stores on eight lanes. (No closures
        // in this loop: one would be compiled without the SIMD path's features, see
        // `dispatch`.)
        let mut by_quantity = [[L::ZERO; MAX_WIDTH]; K];
        for (b, block) in slots.chunks_mut(L::WIDTH).enumerate() {
            let start = b * L::WIDTH;
            for k in 0..L::WIDTH {
                // A partial block (the world's last) sums zeros for its missing particles.
                let sums = if k < block.len() {
                    self.0.sums::<L>(first + start + k, chunk.of(start + k))
                } else {
                    [L::ZERO; K]
                };
                for (quantity, sum) in by_quantity.iter_mut().zip(sums) {
                    quantity[k] = sum;
                }
            }
            let mut sums = [L::ZERO; K];
            for (sum, quantity) in sums.iter_mut().zip(&by_quantity) {
                *sum = L::transposed_sums(quantity);
            }
            self.0.finish::<L>(first + start, &sums, block);
        }
    }
}
