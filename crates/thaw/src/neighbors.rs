//! Neighbour search: a uniform grid of cells of edge half the search radius, filled by
//! counting sort, queried over the 5^3 cells around each particle (as 25 runs of adjacent
//! cells along z), in parallel. Sparse sets hash the grid's columns instead of storing
//! every cell. Neighbour lists are stored compressed, by blocks of rows as built.
//! Rebuilding reuses every buffer. Also the
//! Morton (Z-order) reordering that keeps particles that are close in space close in
//! memory.

use glam::DVec3;
use rayon::prelude::*;

/// Grid cells are stored densely while they number at most this many per particle (plus
/// a constant); sparser scenes (e.g. spray far from the rest) use a hashed table.
const DENSE_CELLS_PER_PARTICLE: usize = 16;

/// Most runs of candidates around a point: 5 x 5 rows of cells.
pub const MAX_RUNS: usize = 25;

/// A uniform grid over a set of points, with the points sorted by cell (counting sort).
/// [`CellGrid::rebuild`] reuses the grid's buffers, so rebuilding allocates nothing once
/// they have grown to the point set's size.
#[derive(Clone, Debug, Default)]
pub struct CellGrid {
    cell_size: f64,
    /// Cells searched on each side of a point's cell.
    reach: i64,
    origin: DVec3,
    dims: [i64; 3],
    /// Dense: `dims` product buckets, one per cell. Hashed: one per column `(x, y)` of
    /// cells modulo `columns`, so that the 5 x 5 columns around any cell fall in distinct
    /// buckets.
    buckets: usize,
    columns: [i64; 2],
    hashed: bool,
    /// `start[b]..start[b + 1]` indexes `sorted` for bucket `b`.
    start: Vec<u32>,
    /// Point indices, grouped by bucket (dense: ascending within a bucket; hashed: by
    /// z cell, then ascending).
    sorted: Vec<u32>,
    /// Hashed: the z cell of each entry of `sorted`.
    sorted_z: Vec<i64>,
    /// Hashed scratch: (z cell, index) of a bucket's points while they are sorted.
    pairs: Vec<(i64, u32)>,
    /// The points in the order of `sorted`, for contiguous scans.
    sorted_points: Vec<DVec3>,
    /// Scratch: each point's bucket.
    keys: Vec<u32>,
}

impl CellGrid {
    /// Sort `points` into cells of edge `cell_size`, searched one cell around.
    pub fn build(points: &[DVec3], cell_size: f64) -> CellGrid {
        debug_assert!(cell_size > 0.0);
        let mut grid = CellGrid::default();
        grid.rebuild(points, cell_size, 1);
        grid
    }

    /// Sort `points` into cells for a search `radius`, reusing this grid's buffers: cells
    /// of edge `radius / reach` searched `reach` cells around (`reach` is 1 or 2), stored
    /// densely if there are few enough of them, else hashed by column.
    pub fn rebuild(&mut self, points: &[DVec3], radius: f64, reach: usize) {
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
        let limit = (DENSE_CELLS_PER_PARTICLE * points.len() + 4096) as u128;
        let dims_for = |cell_size: f64| {
            let dims = [0, 1, 2].map(|k| ((hi[k] - lo[k]) / cell_size).floor() as i64 + 1);
            let cells = dims.iter().map(|&d| d.max(1) as u128).product::<u128>();
            (dims, cells)
        };
        let reach = reach.clamp(1, 2) as i64;
        let cell_size = radius / reach as f64;
        let (dims, dense_cells) = dims_for(cell_size);
        let hashed = dense_cells > limit;
        // Hashed: a periodic grid of columns, at least 5 (the widest search) each way.
        let side = ((2 * points.len()) as f64).sqrt().ceil().max(5.0) as i64;
        let columns = [side, side];
        let buckets = if hashed {
            (side * side) as usize
        } else {
            dense_cells as usize
        };
        self.cell_size = cell_size;
        self.reach = reach;
        self.origin = lo;
        self.dims = dims;
        self.buckets = buckets;
        self.columns = columns;
        self.hashed = hashed;
        let mut keys = std::mem::take(&mut self.keys);
        keys.clear();
        keys.resize(points.len(), 0);
        {
            let grid = &*self;
            keys.par_iter_mut()
                .zip(points.par_iter())
                .for_each(|(k, p)| *k = grid.bucket(grid.cell_of(*p)) as u32);
        }
        // Counting sort by bucket (stable: ascending point index within a bucket).
        let start = &mut self.start;
        start.clear();
        start.resize(buckets + 1, 0);
        for &k in &keys {
            start[k as usize + 1] += 1;
        }
        for b in 0..buckets {
            start[b + 1] += start[b];
        }
        self.sorted.clear();
        self.sorted.resize(points.len(), 0);
        // `start[b]` is used as the fill cursor of bucket `b` and restored afterwards.
        for (i, &k) in keys.iter().enumerate() {
            let slot = &mut start[k as usize];
            self.sorted[*slot as usize] = i as u32;
            *slot += 1;
        }
        for b in (1..=buckets).rev() {
            start[b] = start[b - 1];
        }
        start[0] = 0;
        self.sorted_z.clear();
        if hashed {
            // Within a column's bucket, order by z cell (then index) for range searches.
            let (oz, cs) = (lo.z, cell_size);
            let z_of = |i: u32| ((points[i as usize].z - oz) / cs).floor() as i64;
            self.pairs.clear();
            self.pairs.extend(self.sorted.iter().map(|&i| (z_of(i), i)));
            for b in 0..buckets {
                let (s, e) = (start[b] as usize, start[b + 1] as usize);
                if e - s > 1 {
                    self.pairs[s..e].sort_unstable();
                }
            }
            self.sorted.clear();
            self.sorted.extend(self.pairs.iter().map(|&(_, i)| i));
            self.sorted_z.extend(self.pairs.iter().map(|&(z, _)| z));
        } else {
            // A dense grid needs neither; a scene that was sparse for a while keeps them
            // no longer (24 bytes a particle).
            self.sorted_z = Vec::new();
            self.pairs = Vec::new();
        }
        // The cells of a dense grid follow the points' bounding box, which can shrink.
        release_slack(&mut self.start);
        self.sorted_points.clear();
        self.sorted_points
            .extend(self.sorted.iter().map(|&i| points[i as usize]));
        self.keys = keys;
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
            let [mx, my] = self.columns;
            (c[0].rem_euclid(mx) * my + c[1].rem_euclid(my)) as usize
        } else {
            ((c[0] * self.dims[1] + c[1]) * self.dims[2] + c[2]) as usize
        }
    }

    /// Call `f(j)` for every point in the cells around `p` (27, or 125 for a grid of half
    /// cells; no distance test), each once. In hashed mode, points of far columns that
    /// share a bucket come too.
    #[inline]
    pub fn for_each_candidate(&self, p: DVec3, mut f: impl FnMut(u32)) {
        self.for_each_range(p, |s, e| {
            for &j in &self.sorted[s..e] {
                f(j);
            }
        });
    }

    /// The runs of the grid's points that together hold every point in the cells around
    /// `p`, each once (the candidates of [`CellGrid::for_each_candidate`]): fills `runs`
    /// with ranges of [`CellGrid::sorted_indices`] and [`CellGrid::sorted_points`] and
    /// returns how many.
    #[inline]
    pub fn candidate_runs(&self, p: DVec3, runs: &mut [(u32, u32); MAX_RUNS]) -> usize {
        let mut n = 0;
        self.for_each_range(p, |s, e| {
            runs[n] = (s as u32, e as u32);
            n += 1;
        });
        n
    }

    /// The points' indices in the grid's order.
    #[inline]
    pub fn sorted_indices(&self) -> &[u32] {
        &self.sorted
    }

    /// The points in the grid's order.
    #[inline]
    pub fn sorted_points(&self) -> &[DVec3] {
        &self.sorted_points
    }

    /// Call `f(s, e)` for ranges `s..e` of `sorted` that together hold every point in the
    /// cells around `p`, each once. Dense grids give one range per row of cells along z
    /// (they are adjacent buckets).
    #[inline]
    fn for_each_range(&self, p: DVec3, mut f: impl FnMut(usize, usize)) {
        let c = self.cell_of(p);
        if !self.hashed {
            let [nx, ny, nz] = self.dims;
            let r = self.reach;
            let (z0, z1) = ((c[2] - r).max(0), (c[2] + r).min(nz - 1));
            if z0 > z1 {
                return;
            }
            for x in (c[0] - r).max(0)..=(c[0] + r).min(nx - 1) {
                for y in (c[1] - r).max(0)..=(c[1] + r).min(ny - 1) {
                    let b0 = self.bucket([x, y, z0]);
                    let b1 = self.bucket([x, y, z1]);
                    f(self.start[b0] as usize, self.start[b1 + 1] as usize);
                }
            }
            return;
        }
        // Hashed: the columns around `p` (distinct buckets), and in each the run of points
        // whose z cell is within reach.
        let r = self.reach;
        for x in c[0] - r..=c[0] + r {
            for y in c[1] - r..=c[1] + r {
                let b = self.bucket([x, y, 0]);
                let (s, e) = (self.start[b] as usize, self.start[b + 1] as usize);
                let z = &self.sorted_z[s..e];
                let lo = z.partition_point(|&v| v < c[2] - r);
                let hi = z.partition_point(|&v| v <= c[2] + r);
                if lo < hi {
                    f(s + lo, s + hi);
                }
            }
        }
    }

    /// Append to `out` every point `j != i` of the grid strictly closer than `sqrt(r2)` to
    /// `p` (point `i` of the set): first, in the grid's order, those closer than
    /// `sqrt(r2_in)` (`r2_in <= r2`), then the others in the grid's order. Returns how many
    /// of the first kind there are. `scratch` is scratch.
    #[inline(always)]
    fn gather_within(
        &self,
        i: u32,
        p: DVec3,
        r2_in: f64,
        r2: f64,
        out: &mut Vec<u32>,
        scratch: &mut RowScratch,
    ) -> usize {
        let (outer, dist) = scratch;
        // The runs of candidates (at most 5 x 5).
        let mut runs = [(0, 0); MAX_RUNS];
        let nruns = self.candidate_runs(p, &mut runs);
        let runs = runs.map(|(s, e)| (s as usize, e as usize));
        let total: usize = runs[..nruns].iter().map(|&(s, e)| e - s).sum();
        let start = out.len();
        reserve_growing_by_eighths(out, total);
        out.resize(start + total, 0);
        let mut n = start;
        // Branch-free: every candidate is written, and kept if it belongs (the test is
        // taken in a ragged pattern that branch prediction cannot follow).
        if r2_in >= r2 {
            for &(s, e) in &runs[..nruns] {
                for (&j, q) in self.sorted[s..e].iter().zip(&self.sorted_points[s..e]) {
                    out[n] = j;
                    n += usize::from((q.distance_squared(p) < r2) & (j != i));
                }
            }
            out.truncate(n);
            return n - start;
        }
        // With the distances of the kept ones, for the partition below.
        dist.clear();
        dist.resize(total, 0.0);
        for &(s, e) in &runs[..nruns] {
            for (&j, q) in self.sorted[s..e].iter().zip(&self.sorted_points[s..e]) {
                let d2 = q.distance_squared(p);
                out[n] = j;
                dist[n - start] = d2;
                n += usize::from((d2 < r2) & (j != i));
            }
        }
        out.truncate(n);
        // Stable partition of the row, branch-free as above: those within the inner
        // radius first.
        outer.clear();
        outer.resize(n - start, 0);
        let (mut k, mut m) = (start, 0);
        for e in start..n {
            let j = out[e];
            let near = dist[e - start] < r2_in;
            out[k] = j;
            outer[m] = j;
            k += usize::from(near);
            m += usize::from(!near);
        }
        out[k..n].copy_from_slice(&outer[..m]);
        k - start
    }
}

/// Make room for `extra` more items, growing by at least an eighth rather than doubling:
/// a buffer filled row by row then ends within about 1.125 times its contents (doubling
/// leaves it anywhere up to twice; the neighbour list is most of a large scene's memory).
#[inline]
pub(crate) fn reserve_growing_by_eighths<T>(v: &mut Vec<T>, extra: usize) {
    if v.len() + extra > v.capacity() {
        v.reserve_exact(extra.max(v.len() / 8));
    }
}

/// Give back a buffer's spare capacity when it is more than half as much again as its
/// length (it was grown for a larger list, such as a wider Verlet skin), keeping an eighth
/// spare so that a list that grows a little does not reallocate at once: kept buffers stay
/// within 1.5 times their contents.
pub(crate) fn release_slack<T>(v: &mut Vec<T>) {
    let len = v.len();
    if v.capacity() > len + len / 2 + 64 {
        v.shrink_to(len + len / 8 + 16);
    }
}

/// Scratch of a row's partition: the outer neighbours and the candidates' distances.
type RowScratch = (Vec<u32>, Vec<f64>);

/// Particles per parallel task of [`NeighborList::rebuild`].
const BUILD_BLOCK: usize = 256;

/// Neighbour lists of every particle within a radius (the particle itself excluded),
/// compressed ([`NeighborList::of`]), in an order that is a function of the points the list was built from (grid cells in a fixed
/// order, ascending index within a cell), whatever the number of threads.
///
/// A list built with a radius larger than a consumer's (a Verlet skin, see
/// [`crate::simulation`]) holds extra pairs; every consumer tests its own radius. Each row
/// holds first the neighbours within an inner radius (the water's kernel support, where
/// the heat's is larger), then the rest ([`NeighborList::within`]), so that a consumer of
/// the shorter radius scans only its part.
#[derive(Clone, Debug, Default)]
pub struct NeighborList {
    /// Search radius, m.
    pub radius: f64,
    /// Inner radius, m (at most `radius`).
    pub inner_radius: f64,
    /// Rows are stored by blocks of [`BUILD_BLOCK`] particles, as built (no copy into one
    /// array, which would hold the list twice): row `i` is
    /// `blocks[i / BUILD_BLOCK].0[start[i]..start[i] + counts[i]]`.
    blocks: Vec<(Vec<u32>, RowScratch)>,
    start: Vec<u32>,
    counts: Vec<u32>,
    /// Neighbours of each row within the inner radius (they come first).
    inner: Vec<u32>,
    total: usize,
    /// Number of points of the last build.
    points: usize,
    /// Whether the rows are built (else only the grid, [`NeighborList::rebuild_grid`]).
    has_rows: bool,
    /// The grid of the last build, sorted from its points.
    grid: CellGrid,
}

impl NeighborList {
    /// All pairs closer than `radius` (strictly), by a uniform grid of that cell size.
    pub fn build(points: &[DVec3], radius: f64) -> NeighborList {
        let mut nl = NeighborList::default();
        nl.rebuild(points, radius);
        nl
    }

    /// Rebuild for `points` and `radius`, reusing this list's buffers (no allocation once
    /// they have grown to size).
    pub fn rebuild(&mut self, points: &[DVec3], radius: f64) {
        self.rebuild_split(points, radius, radius);
    }

    /// [`NeighborList::rebuild`] with each row's neighbours within `inner_radius` (at most
    /// `radius`) first.
    pub fn rebuild_split(&mut self, points: &[DVec3], radius: f64, inner_radius: f64) {
        self.sort_grid(points, radius, inner_radius);
        self.build_rows(points);
    }

    /// The first half of [`NeighborList::rebuild_split`]: sort `points` into the grid and
    /// drop the rows (their memory too), which [`NeighborList::build_rows`] then builds
    /// when a consumer needs them. Meanwhile [`NeighborList::grid`] answers candidate
    /// queries, so a consumer that scans the grid itself (the water's pairs, built at
    /// every step) need not have the rows written and read back.
    pub fn rebuild_grid(&mut self, points: &[DVec3], radius: f64, inner_radius: f64) {
        self.sort_grid(points, radius, inner_radius);
        self.blocks = Vec::new();
        for v in [&mut self.start, &mut self.counts, &mut self.inner] {
            *v = Vec::new();
        }
        self.total = 0;
    }

    /// Sort the points into the grid; the rows are left stale.
    fn sort_grid(&mut self, points: &[DVec3], radius: f64, inner_radius: f64) {
        self.radius = radius;
        self.inner_radius = inner_radius.min(radius);
        self.grid.rebuild(points, radius, 2);
        self.points = points.len();
        self.has_rows = false;
    }

    /// Build the rows from the grid of the last [`NeighborList::rebuild_grid`], which
    /// must have sorted these very `points`.
    pub fn build_rows(&mut self, points: &[DVec3]) {
        assert_eq!(
            points.len(),
            self.points,
            "rows of the points the grid holds"
        );
        let r2 = self.radius * self.radius;
        let r2_in = self.inner_radius * self.inner_radius;
        let n = points.len();
        let nblocks = n.div_ceil(BUILD_BLOCK);
        self.blocks.resize_with(nblocks, Default::default);
        self.blocks.truncate(nblocks);
        for v in [&mut self.start, &mut self.counts, &mut self.inner] {
            v.clear();
            v.resize(n, 0);
        }
        let grid = &self.grid;
        self.blocks
            .par_iter_mut()
            .zip(self.start.par_chunks_mut(BUILD_BLOCK))
            .zip(self.counts.par_chunks_mut(BUILD_BLOCK))
            .zip(self.inner.par_chunks_mut(BUILD_BLOCK))
            .enumerate()
            .for_each(|(b, ((((out, scratch), start), counts), inner))| {
                out.clear();
                crate::simd::dispatch(
                    #[inline(always)]
                    || {
                        for k in 0..counts.len() {
                            let i = b * BUILD_BLOCK + k;
                            let before = out.len();
                            let m =
                                grid.gather_within(i as u32, points[i], r2_in, r2, out, scratch);
                            start[k] = before as u32;
                            counts[k] = (out.len() - before) as u32;
                            inner[k] = m as u32;
                        }
                    },
                );
                release_slack(out);
            });
        self.total = self.blocks.iter().map(|(b, _)| b.len()).sum();
        self.has_rows = true;
    }

    /// True when the rows are built (after [`NeighborList::rebuild_split`] or
    /// [`NeighborList::build_rows`]); [`NeighborList::of`] and
    /// [`NeighborList::within`] may be read only then.
    pub fn has_rows(&self) -> bool {
        self.has_rows
    }

    /// The grid of the last build: its candidates cover [`NeighborList::radius`] around
    /// any point.
    pub fn grid(&self) -> &CellGrid {
        &self.grid
    }

    /// Neighbours of particle `i`.
    #[inline]
    pub fn of(&self, i: usize) -> &[u32] {
        debug_assert!(self.has_rows, "rows read before they were built");
        let s = self.start[i] as usize;
        &self.blocks[i / BUILD_BLOCK].0[s..s + self.counts[i] as usize]
    }

    /// Neighbours of particle `i` within [`NeighborList::inner_radius`] (at the positions
    /// the list was built from), the first of [`NeighborList::of`].
    #[inline]
    pub fn within(&self, i: usize) -> &[u32] {
        debug_assert!(self.has_rows, "rows read before they were built");
        let s = self.start[i] as usize;
        &self.blocks[i / BUILD_BLOCK].0[s..s + self.inner[i] as usize]
    }

    /// Number of particles.
    pub fn len(&self) -> usize {
        self.points
    }

    /// True for no particles.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Total number of (directed) neighbour entries (zero while the rows are not built).
    pub fn total(&self) -> usize {
        self.total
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
