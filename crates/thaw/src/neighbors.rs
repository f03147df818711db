//! Neighbour search: a uniform grid of cells of edge = search radius, filled by counting
//! sort, queried over the 27 cells around each particle, in parallel. Neighbour lists are
//! stored compressed (CSR). Also the Morton (Z-order) reordering that keeps particles
//! that are close in space close in memory.

use glam::DVec3;
use rayon::prelude::*;

/// Grid cells are stored densely while they number at most this many per particle (plus
/// a constant); sparser scenes (e.g. spray far from the rest) use a hashed table.
const DENSE_CELLS_PER_PARTICLE: usize = 16;

/// A uniform grid over a set of points, with the points sorted by cell (counting sort).
#[derive(Clone, Debug)]
pub struct CellGrid {
    cell_size: f64,
    origin: DVec3,
    dims: [i64; 3],
    /// Dense: `dims` product buckets. Hashed: a power of two.
    buckets: usize,
    hashed: bool,
    /// `start[b]..start[b + 1]` indexes `sorted` for bucket `b`.
    start: Vec<u32>,
    /// Point indices, grouped by bucket.
    sorted: Vec<u32>,
}

impl CellGrid {
    /// Sort `points` into cells of edge `cell_size`.
    pub fn build(points: &[DVec3], cell_size: f64) -> CellGrid {
        let mut lo = DVec3::splat(f64::INFINITY);
        let mut hi = DVec3::splat(f64::NEG_INFINITY);
        for p in points {
            lo = lo.min(*p);
            hi = hi.max(*p);
        }
        if points.is_empty() {
            lo = DVec3::ZERO;
            hi = DVec3::ZERO;
        }
        let dims = [0, 1, 2].map(|k| ((hi[k] - lo[k]) / cell_size).floor() as i64 + 1);
        let dense_cells = dims.iter().map(|&d| d.max(1) as u128).product::<u128>();
        let limit = (DENSE_CELLS_PER_PARTICLE * points.len() + 4096) as u128;
        let hashed = dense_cells > limit;
        let buckets = if hashed {
            (2 * points.len()).next_power_of_two().max(1024)
        } else {
            dense_cells as usize
        };
        let mut grid = CellGrid {
            cell_size,
            origin: lo,
            dims,
            buckets,
            hashed,
            start: Vec::new(),
            sorted: Vec::new(),
        };
        let keys: Vec<u32> = points
            .par_iter()
            .map(|p| grid.bucket(grid.cell_of(*p)) as u32)
            .collect();
        // Counting sort by bucket.
        let mut start = vec![0u32; buckets + 1];
        for &k in &keys {
            start[k as usize + 1] += 1;
        }
        for b in 0..buckets {
            start[b + 1] += start[b];
        }
        let mut fill = start.clone();
        let mut sorted = vec![0u32; points.len()];
        for (i, &k) in keys.iter().enumerate() {
            let slot = &mut fill[k as usize];
            sorted[*slot as usize] = i as u32;
            *slot += 1;
        }
        grid.start = start;
        grid.sorted = sorted;
        grid
    }

    /// True when the cells are kept in a hash table (sparse point sets) rather than a
    /// dense array.
    pub fn is_hashed(&self) -> bool {
        self.hashed
    }

    /// Integer cell coordinates of a point.
    pub fn cell_of(&self, p: DVec3) -> [i64; 3] {
        [0, 1, 2].map(|k| ((p[k] - self.origin[k]) / self.cell_size).floor() as i64)
    }

    fn bucket(&self, c: [i64; 3]) -> usize {
        if self.hashed {
            // Teschner et al. 2003 spatial hash.
            let h = (c[0].wrapping_mul(73_856_093))
                ^ (c[1].wrapping_mul(19_349_663))
                ^ (c[2].wrapping_mul(83_492_791));
            (h as u64 as usize) & (self.buckets - 1)
        } else {
            ((c[0] * self.dims[1] + c[1]) * self.dims[2] + c[2]) as usize
        }
    }

    /// Call `f(j)` for every point in the 27 cells around `p` (no distance test). In hashed
    /// mode, buckets shared by several of those cells are visited once.
    #[inline]
    pub fn for_each_candidate(&self, p: DVec3, mut f: impl FnMut(u32)) {
        let c = self.cell_of(p);
        let mut seen = [usize::MAX; 27];
        let mut nseen = 0;
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    let cc = [c[0] + dx, c[1] + dy, c[2] + dz];
                    if !self.hashed && (0..3).any(|k| cc[k] < 0 || cc[k] >= self.dims[k]) {
                        continue;
                    }
                    let b = self.bucket(cc);
                    if self.hashed {
                        if seen[..nseen].contains(&b) {
                            continue;
                        }
                        seen[nseen] = b;
                        nseen += 1;
                    }
                    let (s, e) = (self.start[b] as usize, self.start[b + 1] as usize);
                    for &j in &self.sorted[s..e] {
                        f(j);
                    }
                }
            }
        }
    }
}

/// Neighbour lists of every particle within a radius (the particle itself excluded),
/// compressed: the neighbours of `i` are `indices[offsets[i]..offsets[i + 1]]`.
#[derive(Clone, Debug, Default)]
pub struct NeighborList {
    /// Search radius, m.
    pub radius: f64,
    offsets: Vec<u32>,
    indices: Vec<u32>,
}

impl NeighborList {
    /// All pairs closer than `radius` (strictly), by a uniform grid of that cell size.
    pub fn build(points: &[DVec3], radius: f64) -> NeighborList {
        let grid = CellGrid::build(points, radius);
        let r2 = radius * radius;
        let counts: Vec<u32> = points
            .par_iter()
            .enumerate()
            .map(|(i, &p)| {
                let mut n = 0u32;
                grid.for_each_candidate(p, |j| {
                    if j as usize != i && points[j as usize].distance_squared(p) < r2 {
                        n += 1;
                    }
                });
                n
            })
            .collect();
        let mut offsets = Vec::with_capacity(points.len() + 1);
        offsets.push(0u32);
        let mut acc = 0u32;
        for c in &counts {
            acc += c;
            offsets.push(acc);
        }
        let mut indices = vec![0u32; acc as usize];
        // Split the flat array into one slice per particle and fill them in parallel.
        let mut slices: Vec<&mut [u32]> = Vec::with_capacity(points.len());
        let mut rest: &mut [u32] = &mut indices;
        for c in &counts {
            let (head, tail) = rest.split_at_mut(*c as usize);
            slices.push(head);
            rest = tail;
        }
        slices.into_par_iter().enumerate().for_each(|(i, out)| {
            let p = points[i];
            let mut n = 0;
            grid.for_each_candidate(p, |j| {
                if j as usize != i && points[j as usize].distance_squared(p) < r2 {
                    out[n] = j;
                    n += 1;
                }
            });
        });
        NeighborList {
            radius,
            offsets,
            indices,
        }
    }

    /// Neighbours of particle `i`.
    #[inline]
    pub fn of(&self, i: usize) -> &[u32] {
        &self.indices[self.offsets[i] as usize..self.offsets[i + 1] as usize]
    }

    /// Number of particles.
    pub fn len(&self) -> usize {
        self.offsets.len().saturating_sub(1)
    }

    /// True for no particles.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Total number of (directed) neighbour entries.
    pub fn total(&self) -> usize {
        self.indices.len()
    }
}

/// The O(N^2) reference: every `j != i` with `|x_i - x_j| < radius`, ascending. Only for
/// testing the grid search.
pub fn brute_force_neighbors(points: &[DVec3], radius: f64) -> Vec<Vec<u32>> {
    let r2 = radius * radius;
    (0..points.len())
        .map(|i| {
            (0..points.len())
                .filter(|&j| j != i && points[i].distance_squared(points[j]) < r2)
                .map(|j| j as u32)
                .collect()
        })
        .collect()
}

/// Spread the low 21 bits of `x` to every third bit.
fn spread_bits(mut x: u64) -> u64 {
    x &= 0x1f_ffff;
    x = (x | x << 32) & 0x001f_0000_0000_ffff;
    x = (x | x << 16) & 0x1f_0000_ff00_00ff;
    x = (x | x << 8) & 0x100f_00f0_0f00_f00f;
    x = (x | x << 4) & 0x10c3_0c30_c30c_30c3;
    x = (x | x << 2) & 0x1249_2492_4924_9249;
    x
}

/// Morton (Z-order) code of integer cell coordinates (21 bits each).
pub fn morton_code(c: [u64; 3]) -> u64 {
    spread_bits(c[0]) | spread_bits(c[1]) << 1 | spread_bits(c[2]) << 2
}

/// The permutation that sorts points along the Morton curve of cells of edge `cell_size`
/// (ties keep their order, so the result is deterministic).
pub fn morton_order(points: &[DVec3], cell_size: f64) -> Vec<u32> {
    let mut lo = DVec3::splat(f64::INFINITY);
    for p in points {
        lo = lo.min(*p);
    }
    let codes: Vec<u64> = points
        .par_iter()
        .map(|p| {
            let c = ((*p - lo) / cell_size).floor();
            morton_code([c.x as u64, c.y as u64, c.z as u64])
        })
        .collect();
    let mut order: Vec<u32> = (0..points.len() as u32).collect();
    order.par_sort_by_key(|&i| (codes[i as usize], i));
    order
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn morton_interleaves() {
        assert_eq!(morton_code([1, 0, 0]), 1);
        assert_eq!(morton_code([0, 1, 0]), 2);
        assert_eq!(morton_code([0, 0, 1]), 4);
        assert_eq!(morton_code([3, 3, 3]), 63);
        assert_eq!(morton_code([0x1f_ffff, 0, 0]), 0x1249_2492_4924_9249);
    }
}
