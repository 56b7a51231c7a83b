//! Neighbour lists, built once per sub-step from the grid and reused by every solver iteration
//! and the post passes.
//!
//! Particles are split into fixed chunks of [`CHUNK`] sorted particles; each chunk owns a flat
//! list. Fixed chunks make the work split independent of the thread count (determinism), need
//! no global prefix sum, and keep each chunk's lists in its own reused buffer.

use glam::{Vec3A, Vec4};
use rayon::prelude::*;

use super::grid::Grid;

/// Particles per chunk: the unit of parallel work of every per-particle pass.
pub const CHUNK: usize = 256;

/// One chunk's lists: particle k of the chunk has `indices[offsets[k]..offsets[k + 1]]`.
#[derive(Default, Debug, Clone)]
pub struct ChunkNeighbours {
    offsets: Vec<u32>,
    /// Neighbour indices (sorted order). Only the first `offsets[last]` entries are live; the
    /// rest is reused capacity, kept initialised so the build can write without checks.
    indices: Vec<u32>,
}

impl ChunkNeighbours {
    /// The neighbours of the chunk's `k`-th particle (excluding itself), in sorted order.
    #[inline(always)]
    pub fn of(&self, k: usize) -> &[u32] {
        &self.indices[self.offsets[k] as usize..self.offsets[k + 1] as usize]
    }

    /// Neighbour entries in this chunk.
    pub fn len(&self) -> usize {
        self.offsets.last().copied().unwrap_or(0) as usize
    }

    /// True when no particle of the chunk has a neighbour.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// The neighbour lists of all particles.
#[derive(Default, Debug)]
pub struct NeighbourLists {
    chunks: Vec<ChunkNeighbours>,
}

impl NeighbourLists {
    /// Finds, for every sorted particle, every other particle closer than `radius` (m).
    pub fn build(&mut self, grid: &Grid, positions: &[Vec3A], radius: f32) {
        let chunk_count = positions.len().div_ceil(CHUNK);
        self.chunks.resize_with(chunk_count, Default::default);
        let radius2 = Vec4::splat(radius * radius);
        self.chunks
            .par_iter_mut()
            .enumerate()
            .for_each(|(c, chunk)| {
                let first = c * CHUNK;
                let last = (first + CHUNK).min(positions.len());
                chunk.offsets.clear();
                chunk.offsets.push(0);
                let mut count = 0usize;
                for i in first..last {
                    let p = positions[i];
                    let pad = p + Vec3A::splat(2.0 * radius);
                    grid.for_each_neighbour_run(p, |start, end| {
                        let need = count + (end - start) + 4;
                        if chunk.indices.len() < need {
                            chunk.indices.resize(need.next_power_of_two(), 0);
                        }
                        // Four candidates at a time: one distance test for the four, then
                        // only the hits are visited (about one candidate in seven is one).
                        let slots = &mut chunk.indices[count..need];
                        let mut written = 0usize;
                        let mut j = start;
                        while j < end {
                            let take = (end - j).min(4);
                            let at = |k: usize| if k < take { positions[j + k] } else { pad };
                            let (a, b, c, d) = (p - at(0), p - at(1), p - at(2), p - at(3));
                            let x = Vec4::new(a.x, b.x, c.x, d.x);
                            let y = Vec4::new(a.y, b.y, c.y, d.y);
                            let z = Vec4::new(a.z, b.z, c.z, d.z);
                            let mut hits = (x * x + y * y + z * z).cmplt(radius2).bitmask();
                            if (j..j + take).contains(&i) {
                                hits &= !(1 << (i - j));
                            }
                            while hits != 0 {
                                slots[written] = (j + hits.trailing_zeros() as usize) as u32;
                                written += 1;
                                hits &= hits - 1;
                            }
                            j += take;
                        }
                        count += written;
                    });
                    chunk.offsets.push(count as u32);
                }
            });
    }

    /// The chunks, in order: chunk c holds sorted particles `c * CHUNK ..`.
    pub fn chunks(&self) -> &[ChunkNeighbours] {
        &self.chunks
    }

    /// Total neighbour entries (each pair counted twice).
    pub fn total(&self) -> usize {
        self.chunks.iter().map(ChunkNeighbours::len).sum()
    }
}
