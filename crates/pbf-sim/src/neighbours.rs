//! Neighbour lists, built once per sub-step from the grid and reused by every solver iteration
//! and the post passes.
//!
//! Particles are split into fixed chunks of [`CHUNK`] sorted particles; each chunk owns a flat
//! list. Fixed chunks make the work split independent of the thread count (determinism), need
//! no global prefix sum, and keep each chunk's lists in its own reused buffer.

use glam::Vec3A;
use rayon::prelude::*;

use super::dispatch::{for_each_chunk, ChunkKernel};
use super::grid::Grid;
use super::lanes::Lane;
use super::simd::Simd;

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
    /// The positions by coordinate, padded with far points: a run of candidates is then one
    /// plain lane load per coordinate, with no shuffling.
    xs: Vec<f32>,
    ys: Vec<f32>,
    zs: Vec<f32>,
}

/// Coordinate columns read past the last particle by up to this many entries: the widest
/// lane type's width.
const PADDING: usize = 16;

impl NeighbourLists {
    /// Finds, for every sorted particle, every other particle closer than `radius` (m),
    /// testing a lane's width of candidates at a time on the lanes of `simd` (or wider ones
    /// that give the same lists: `Simd::for_search`).
    pub fn build(&mut self, grid: &Grid, positions: &[Vec3A], radius: f32, simd: Simd) {
        self.build_on(grid, positions, radius, simd.for_search());
    }

    /// [`NeighbourLists::build`] on exactly the lanes of `simd`.
    fn build_on(&mut self, grid: &Grid, positions: &[Vec3A], radius: f32, simd: Simd) {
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
        let search = Search {
            grid,
            positions,
            xs: &self.xs,
            ys: &self.ys,
            zs: &self.zs,
            radius2: radius * radius,
        };
        for_each_chunk(simd, self.chunks.par_iter_mut(), &search);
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

/// The search of one chunk's lists.
struct Search<'a> {
    grid: &'a Grid,
    positions: &'a [Vec3A],
    /// The positions by coordinate, padded: see [`NeighbourLists`].
    xs: &'a [f32],
    ys: &'a [f32],
    zs: &'a [f32],
    /// The search radius squared, m².
    radius2: f32,
}

impl<'a> ChunkKernel<&'a mut ChunkNeighbours> for Search<'_> {
    #[inline(always)]
    fn chunk<L: Lane>(&self, c: usize, chunk: &'a mut ChunkNeighbours) {
        let (xs, ys, zs) = (self.xs, self.ys, self.zs);
        let width = L::WIDTH;
        let radius2 = L::splat(self.radius2);
        let n = self.positions.len();
        let first = c * CHUNK;
        let last = (first + CHUNK).min(n);
        chunk.offsets.clear();
        chunk.offsets.push(0);
        let mut count = 0usize;
        for (i, &p) in self.positions.iter().enumerate().take(last).skip(first) {
            let (px, py, pz) = (L::splat(p.x), L::splat(p.y), L::splat(p.z));
            for (start, end) in self.grid.neighbour_runs(p).iter() {
                let need = count + (end - start) + PADDING;
                if chunk.indices.len() < need {
                    chunk.indices.resize(need.next_power_of_two(), 0);
                }
                // A lane's width of candidates at a time: one distance test for all, then
                // only the hits are visited (about one candidate in seven is one).
                let slots = &mut chunk.indices[count..need];
                let mut written = 0usize;
                let mut j = start;
                while j < end {
                    let x = L::load(&xs[j..]) - px;
                    let y = L::load(&ys[j..]) - py;
                    let z = L::load(&zs[j..]) - pz;
                    let mut hits = L::bitmask(z.mul_add(z, x.mul_add(x, y * y)).cmplt(radius2));
                    // Only candidates of this run, and never the particle itself.
                    let take = (end - j).min(width);
                    hits &= ((1u64 << take) - 1) as u32;
                    if (j..j + take).contains(&i) {
                        hits &= !(1 << (i - j));
                    }
                    written += L::write_hits(hits, j as u32, &mut slots[written..]);
                    j += take;
                }
                count += written;
            }
            chunk.offsets.push(count as u32);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every path finds exactly the pairs a brute-force search finds, in the same order:
    /// which is what lets the search run on a wider path than the pair loops.
    #[test]
    fn every_simd_path_finds_the_brute_force_neighbours() {
        // A jittered lattice (a fixed LCG: the same points every run), 2 spacings of search.
        let mut state = 12345u32;
        let mut jitter = || {
            state = state.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            (state >> 8) as f32 / (1u32 << 24) as f32 * 0.6 - 0.3
        };
        let mut positions = Vec::new();
        for x in 0..14 {
            for y in 0..14 {
                for z in 0..14 {
                    let lattice = Vec3A::new(x as f32, y as f32, z as f32);
                    positions.push((lattice + Vec3A::new(jitter(), jitter(), jitter())) * 0.01);
                }
            }
        }
        let h = 0.02;
        let mut grid = Grid::default();
        grid.build(&positions, h);
        let sorted: Vec<Vec3A> = grid
            .order()
            .iter()
            .map(|&i| positions[i as usize])
            .collect();
        grid.build(&sorted, h);
        let expected: Vec<Vec<u32>> = sorted
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let mut near: Vec<u32> = (0..sorted.len() as u32)
                    .filter(|&j| j as usize != i && p.distance_squared(sorted[j as usize]) < h * h)
                    .collect();
                near.sort_unstable();
                near
            })
            .collect();
        for simd in Simd::available() {
            let mut lists = NeighbourLists::default();
            lists.build_on(&grid, &sorted, h, simd);
            for (i, want) in expected.iter().enumerate() {
                // In ascending order too: the runs come in cell order.
                let got = lists.chunks()[i / CHUNK].of(i % CHUNK);
                assert_eq!(got, &want[..], "{simd}: particle {i}");
            }
        }
    }
}
