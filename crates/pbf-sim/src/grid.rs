//! Uniform grid with cell size h over the particles' bounding box, built by a stable counting
//! sort. The sort order is linear in the cells (x fastest), so particles of one grid row are
//! contiguous: a neighbour query reads 9 contiguous runs instead of 27 cells.
//!
//! Cell coordinates are clamped into the grid. Clamping is 1-Lipschitz, so two particles closer
//! than h still land in the same or adjacent cells: a grid capped in size (a particle flung far
//! above an open box) stays correct, only slower for the far particles.

use glam::Vec3A;
use rayon::prelude::*;

/// At most this many cells per particle (plus a floor), so the grid's memory is bounded.
const CELLS_PER_PARTICLE: usize = 8;
const MIN_CELL_BUDGET: usize = 1 << 16;

/// The grid and the counting sort that orders particles by cell. Buffers are reused: after the
/// first build, a rebuild allocates nothing unless the particle count grows.
#[derive(Default, Debug)]
pub struct Grid {
    origin: Vec3A,
    inverse_cell: f32,
    dims: [usize; 3],
    /// Cell of each particle, in the input order.
    cell_of: Vec<u32>,
    /// For each cell, the index of its first particle in sorted order; one extra entry at the
    /// end holds the particle count.
    cell_start: Vec<u32>,
    /// Sorted position -> input index.
    order: Vec<u32>,
}

impl Grid {
    /// Sorts `positions` into cells of size `cell` (m). Afterwards [`Grid::order`] gives the
    /// permutation to apply to the particle arrays, and queries refer to sorted indices.
    pub fn build(&mut self, positions: &[Vec3A], cell: f32) {
        let n = positions.len();
        let (lo, hi) = bounding_box(positions);
        self.origin = lo;
        self.inverse_cell = 1.0 / cell;
        let extent = ((hi - lo) * self.inverse_cell).max(Vec3A::ZERO);
        let mut dims = [0usize; 3];
        for (a, d) in dims.iter_mut().enumerate() {
            let cells = extent[a].min(1e6) as usize + 1;
            *d = cells;
        }
        let budget = (n * CELLS_PER_PARTICLE).max(MIN_CELL_BUDGET);
        // Shrink the longest axes until the grid fits the budget.
        while dims[0] * dims[1] * dims[2] > budget {
            let longest = (0..3).max_by_key(|&a| dims[a]).unwrap_or(1);
            dims[longest] = (dims[longest] / 2).max(1);
        }
        self.dims = dims;
        let cells = dims[0] * dims[1] * dims[2];

        self.cell_of.resize(n, 0);
        let (origin, inverse, d) = (self.origin, self.inverse_cell, self.dims);
        self.cell_of
            .par_iter_mut()
            .zip(positions.par_iter())
            .with_min_len(4096)
            .for_each(|(key, &p)| *key = linear(cell_coords(p, origin, inverse, d), d) as u32);

        self.cell_start.clear();
        // Reserve for the largest grid this particle count allows, once: the box grows as the
        // fluid splashes, and growing the cells then would allocate during a step.
        self.cell_start.reserve(budget + 1);
        self.cell_start.resize(cells + 1, 0);
        for &key in &self.cell_of {
            self.cell_start[key as usize + 1] += 1;
        }
        for c in 0..cells {
            self.cell_start[c + 1] += self.cell_start[c];
        }
        self.order.resize(n, 0);
        // Stable scatter: equal keys keep their input order, so the result is deterministic.
        // `cursor` reuses the counts of the first pass, shifted by one cell.
        let mut cursor = std::mem::take(&mut self.order);
        {
            let starts = &mut self.cell_start;
            for (i, &key) in self.cell_of.iter().enumerate() {
                let slot = &mut starts[key as usize];
                cursor[*slot as usize] = i as u32;
                *slot += 1;
            }
            // Each start now holds the next cell's start: shift back.
            for c in (1..=cells).rev() {
                starts[c] = starts[c - 1];
            }
            starts[0] = 0;
        }
        self.order = cursor;
    }

    /// Sorted position -> index in the positions given to [`Grid::build`].
    pub fn order(&self) -> &[u32] {
        &self.order
    }

    /// Cells per axis.
    pub fn dims(&self) -> [usize; 3] {
        self.dims
    }

    /// The runs of sorted particles in the up to 27 cells around `p`: up to 9 half-open
    /// ranges `(start, end)`, one per (y, z) row, each spanning up to three cells in x; rows
    /// with no particle are left out.
    ///
    /// The runs are returned rather than handed to a closure: a closure written in a pair
    /// loop is a function of its own, compiled without the SIMD path's target features, so
    /// its lane operations would be calls instead of instructions (the AVX2 search ran 7
    /// times slower so on a Zen 3 CPU).
    #[inline(always)]
    pub fn neighbour_runs(&self, p: Vec3A) -> NeighbourRuns {
        let [cx, cy, cz] = cell_coords(p, self.origin, self.inverse_cell, self.dims);
        let [nx, ny, nz] = self.dims;
        let (x0, x1) = (cx.saturating_sub(1), (cx + 1).min(nx - 1));
        let mut runs = NeighbourRuns {
            runs: [(0, 0); 9],
            len: 0,
        };
        for z in cz.saturating_sub(1)..=(cz + 1).min(nz - 1) {
            for y in cy.saturating_sub(1)..=(cy + 1).min(ny - 1) {
                let row = (z * ny + y) * nx;
                let start = self.cell_start[row + x0];
                let end = self.cell_start[row + x1 + 1];
                if start < end {
                    runs.runs[runs.len] = (start, end);
                    runs.len += 1;
                }
            }
        }
        runs
    }
}

/// Up to 9 runs of sorted particles around a point ([`Grid::neighbour_runs`]), in cell order.
#[derive(Clone, Copy, Debug)]
pub struct NeighbourRuns {
    /// `(start, end)` of each run, sorted particle indices; the first `len` are filled.
    runs: [(u32, u32); 9],
    len: usize,
}

impl NeighbourRuns {
    /// The runs as `start..end` index ranges, in cell order.
    #[inline(always)]
    pub fn iter(&self) -> impl Iterator<Item = (usize, usize)> + '_ {
        self.runs[..self.len]
            .iter()
            .map(|&(start, end)| (start as usize, end as usize))
    }
}

#[inline(always)]
fn cell_coords(p: Vec3A, origin: Vec3A, inverse_cell: f32, dims: [usize; 3]) -> [usize; 3] {
    let c = (p - origin) * inverse_cell;
    // `as usize` saturates: negative and NaN give 0; then clamp to the last cell.
    [
        (c.x as usize).min(dims[0] - 1),
        (c.y as usize).min(dims[1] - 1),
        (c.z as usize).min(dims[2] - 1),
    ]
}

#[inline(always)]
fn linear([x, y, z]: [usize; 3], dims: [usize; 3]) -> usize {
    (z * dims[1] + y) * dims[0] + x
}

/// Componentwise min and max of finite positions (NaN coordinates are ignored; an empty or
/// all-NaN set gives a zero box).
fn bounding_box(positions: &[Vec3A]) -> (Vec3A, Vec3A) {
    let (lo, hi) = positions
        .par_iter()
        .with_min_len(4096)
        .fold(
            || (Vec3A::splat(f32::INFINITY), Vec3A::splat(f32::NEG_INFINITY)),
            |(lo, hi), &p| (lo.min(p), hi.max(p)),
        )
        .reduce(
            || (Vec3A::splat(f32::INFINITY), Vec3A::splat(f32::NEG_INFINITY)),
            |a, b| (a.0.min(b.0), a.1.max(b.1)),
        );
    if lo.is_finite() && hi.is_finite() {
        (lo, hi)
    } else {
        let lo = Vec3A::select(lo.cmple(hi), lo, Vec3A::ZERO);
        let hi = Vec3A::select(lo.cmple(hi), hi, Vec3A::ZERO);
        (
            lo.clamp(Vec3A::splat(-1e6), Vec3A::splat(1e6)),
            hi.clamp(Vec3A::splat(-1e6), Vec3A::splat(1e6)),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_pair_closer_than_a_cell_is_visited() {
        let mut points = Vec::new();
        let mut state = 1u32;
        for _ in 0..2000 {
            let mut next = || {
                state = state.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                (state >> 8) as f32 / (1 << 24) as f32
            };
            points.push(Vec3A::new(next(), next() * 3.0, next()));
        }
        // One particle far away: the capped grid must still find pairs.
        points.push(Vec3A::new(0.5, 5000.0, 0.5));
        points.push(Vec3A::new(0.52, 5000.0, 0.5));
        let mut grid = Grid::default();
        let h = 0.1;
        grid.build(&points, h);
        let sorted: Vec<Vec3A> = grid.order().iter().map(|&i| points[i as usize]).collect();
        for (i, &p) in sorted.iter().enumerate() {
            let mut found = Vec::new();
            for (s, e) in grid.neighbour_runs(p).iter() {
                found.extend(s..e);
            }
            let brute = sorted
                .iter()
                .enumerate()
                .filter(|(_, q)| (p - **q).length_squared() < h * h)
                .count();
            let via_grid = found
                .iter()
                .filter(|&&j| (p - sorted[j]).length_squared() < h * h)
                .count();
            assert_eq!(brute, via_grid, "particle {i}");
        }
    }
}
