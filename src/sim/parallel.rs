//! The one parallel pattern of the solver: every particle computes its own value from its
//! neighbours (gather only). Work is split in the neighbour lists' fixed chunks, so the result
//! is bit-identical for any number of threads.

use rayon::prelude::*;

use super::neighbours::{NeighbourLists, CHUNK};

/// `out[i] = value(i, neighbours of i)` for every particle, in parallel.
#[inline]
pub(crate) fn map_particles<T, F>(out: &mut [T], lists: &NeighbourLists, value: F)
where
    T: Send,
    F: Fn(usize, &[u32]) -> T + Sync,
{
    out.par_chunks_mut(CHUNK)
        .zip(lists.chunks().par_iter())
        .enumerate()
        .for_each(|(c, (slots, chunk))| {
            let first = c * CHUNK;
            for (k, slot) in slots.iter_mut().enumerate() {
                *slot = value(first + k, chunk.of(k));
            }
        });
}
