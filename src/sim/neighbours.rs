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
    /// The positions by coordinate, padded with four far points: a run of candidates is then
    /// four plain loads per coordinate, with no shuffling.
    xs: Vec<f32>,
    ys: Vec<f32>,
    zs: Vec<f32>,
}

/// Coordinate columns read past the last particle by up to this many entries.
const PADDING: usize = 4;

impl NeighbourLists {
    /// Finds, for every sorted particle, every other particle closer than `radius` (m).
    pub fn build(&mut self, grid: &Grid, positions: &[Vec3A], radius: f32) {
        let n = positions.len();
        let chunk_count = n.div_ceil(CHUNK);
        self.chunks.resize_with(chunk_count, Default::default);
        for (column, axis) in [(&mut self.xs, 0), (&mut self.ys, 1), (&mut self.zs, 2)] {
            column.resize(n + PADDING, f32::MAX);
            column[..n]
                .par_iter_mut()
                .zip(positions.par_iter())
                .with_min_len(4096)
                .for_each(|(c, p)| *c = p[axis]);
            // Far beyond any kernel (f32::MAX squared is infinity: never a hit).
            column[n..].fill(f32::MAX);
        }
        let (xs, ys, zs) = (&self.xs[..], &self.ys[..], &self.zs[..]);
        let radius2 = Vec4::splat(radius * radius);
        self.chunks
            .par_iter_mut()
            .enumerate()
            .for_each(|(c, chunk)| {
                let first = c * CHUNK;
                let last = (first + CHUNK).min(n);
                chunk.offsets.clear();
                chunk.offsets.push(0);
                let mut count = 0usize;
                for (i, &p) in positions.iter().enumerate().take(last).skip(first) {
                    let (px, py, pz) = (Vec4::splat(p.x), Vec4::splat(p.y), Vec4::splat(p.z));
                    grid.for_each_neighbour_run(p, |start, end| {
                        let need = count + (end - start) + PADDING;
                        if chunk.indices.len() < need {
                            chunk.indices.resize(need.next_power_of_two(), 0);
                        }
                        // Four candidates at a time: one distance test for the four, then
                        // only the hits are visited (about one candidate in seven is one).
                        let slots = &mut chunk.indices[count..need];
                        let mut written = 0usize;
                        let mut j = start;
                        while j < end {
                            let x = Vec4::from_slice(&xs[j..j + 4]) - px;
                            let y = Vec4::from_slice(&ys[j..j + 4]) - py;
                            let z = Vec4::from_slice(&zs[j..j + 4]) - pz;
                            let mut hits = (x * x + y * y + z * z).cmplt(radius2).bitmask();
                            // Only candidates of this run, and never the particle itself.
                            let take = (end - j).min(4);
                            hits &= (1 << take) - 1;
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
