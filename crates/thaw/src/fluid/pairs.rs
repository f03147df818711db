//! The water's per-step neighbour pairs: compressed rows with one cached value per pair,
//! built in parallel by blocks of rows into buffers that are kept from step to step, so a
//! step allocates nothing once they have grown.

use glam::DVec3;
use rayon::prelude::*;

use crate::neighbors::release_slack;

/// Rows per parallel task of [`Rows3::build`].
const BLOCK: usize = 512;

/// A water neighbour `j` (local index) of a water particle `k` with `V_j F(r_kj)`, 1/m^5,
/// where the kernel gradient is `grad W_kj = F(r_kj) (x_k - x_j)` (`F = W'(r) / r`): 8
/// bytes a pair, one stream for the solver's loops. The kernel values `V_j W_kj` are not
/// kept: the density needs only their sum ([`Rows3::sum`]), and XSPH recomputes them;
/// keeping them took 4 bytes a pair, 116 of the reference dam break's bytes a particle.
/// [`WaterPair::grad`] rebuilds `V_j grad W_kj` from the
/// positions the pairs were gathered at, which the solver's loops read anyway for their
/// neighbours' values; storing the gradient itself took 16 bytes a pair, 443 of the
/// reference dam break's 1,425 bytes a particle. The offset is negated exactly
/// (`x_j - x_k = -(x_k - x_j)` in floating point) and `F` is the same for both orders,
/// so the pair `(j, k)` gives the negated value scaled by `V_k / V_j`, which keeps the
/// pressure forces between water particles equal and opposite. `F` is rounded to single
/// precision, a relative 6e-8, far below every tolerance.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[repr(C)]
pub struct WaterPair {
    /// Local water index of the neighbour.
    pub j: u32,
    f: f32,
}

impl WaterPair {
    /// The pair with neighbour `j` and `V_j F(r_kj) = f`, 1/m^5.
    #[inline]
    pub fn new(j: u32, f: f64) -> WaterPair {
        WaterPair { j, f: f as f32 }
    }

    /// `V_j grad W_kj`, 1/m, for `x_k = xk` and the water's positions `x` (those the pair
    /// was gathered at).
    #[inline(always)]
    pub fn grad(&self, xk: DVec3, x: &[DVec3]) -> DVec3 {
        self.grad_of(xk - x[self.j as usize])
    }

    /// `V_j F(r_kj)`, 1/m^5.
    #[inline(always)]
    pub fn factor(&self) -> f64 {
        f64::from(self.f)
    }

    /// `V_j grad W_kj`, 1/m, for the offset `r = x_k - x_j`.
    #[inline(always)]
    pub fn grad_of(&self, r: DVec3) -> DVec3 {
        r * f64::from(self.f)
    }
}

/// A solid neighbour `b` (particle index) of a water particle with `W_kb` (1/m^3, single
/// precision) and `grad W_kb` (1/m^4, double precision: the bodies' buoyancy is a small
/// difference of these).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SolidPair {
    /// Particle index of the solid.
    pub b: u32,
    /// `W_kb`, 1/m^3.
    pub w: f32,
    /// `grad W_kb`, 1/m^4.
    pub g: DVec3,
}

/// Rows of values, stored by blocks of [`BLOCK`] consecutive rows: row `k` is
/// `blocks[k / BLOCK][offsets[i]..offsets[i + 1]]` with `i = k + k / BLOCK` (each block
/// has its rows' starts and its end: 4 bytes a row).
#[derive(Clone, Debug, Default)]
pub struct PairList<T> {
    blocks: Vec<Vec<T>>,
    offsets: Vec<u32>,
}

impl<T> PairList<T> {
    /// The offsets of row `k`'s start and end in its block.
    #[inline(always)]
    fn bounds(&self, k: usize) -> (usize, usize) {
        let i = k + k / BLOCK;
        (self.offsets[i] as usize, self.offsets[i + 1] as usize)
    }

    /// Row `k`.
    #[inline]
    pub fn row(&self, k: usize) -> &[T] {
        let (s, e) = self.bounds(k);
        &self.blocks[k / BLOCK][s..e]
    }

    /// Length of row `k`.
    #[inline]
    pub fn count(&self, k: usize) -> usize {
        let (s, e) = self.bounds(k);
        e - s
    }

    /// True when no row has an item.
    pub fn is_empty(&self) -> bool {
        self.blocks.iter().all(Vec::is_empty)
    }

    /// Every row's items, in row order.
    pub fn items(&self) -> impl Iterator<Item = &T> {
        self.blocks.iter().flatten()
    }
}

/// Three row lists built together (the water's water, solid and wall neighbours), with a
/// value per row that the filling computed (the density sum over the row of `a`).
#[derive(Clone, Debug, Default)]
pub struct Rows3<A, B, C> {
    pub a: PairList<A>,
    sum: Vec<f64>,
    pub b: PairList<B>,
    pub c: PairList<C>,
}

impl<A, B, C> Rows3<A, B, C>
where
    A: Send + Sync,
    B: Send + Sync,
    C: Send + Sync,
{
    /// The value that the filling returned for row `k`.
    #[inline]
    pub fn sum(&self, k: usize) -> f64 {
        self.sum[k]
    }

    /// Rebuild `n` rows: `fill(k, a, b, c)` pushes row `k`'s items onto the three lists
    /// and returns the row's value ([`Rows3::sum`]).
    /// Blocks of rows are filled in parallel into buffers kept from the last build; the
    /// result does not depend on the number of threads.
    pub fn build(
        &mut self,
        n: usize,
        fill: impl Fn(usize, &mut Vec<A>, &mut Vec<B>, &mut Vec<C>) -> f64 + Sync,
    ) {
        let nblocks = n.div_ceil(BLOCK);
        for list in [
            &mut self.a.offsets,
            &mut self.b.offsets,
            &mut self.c.offsets,
        ] {
            list.clear();
            list.resize(n + nblocks, 0);
        }
        self.a.blocks.resize_with(nblocks, Vec::new);
        self.sum.clear();
        self.sum.resize(n, 0.0);
        self.b.blocks.resize_with(nblocks, Vec::new);
        self.c.blocks.resize_with(nblocks, Vec::new);
        // Block `b`'s rows and their `BLOCK + 1` offsets (fewer for the last block).
        let offsets = self
            .a
            .offsets
            .par_chunks_mut(BLOCK + 1)
            .zip(self.b.offsets.par_chunks_mut(BLOCK + 1))
            .zip(self.c.offsets.par_chunks_mut(BLOCK + 1))
            .zip(self.sum.par_chunks_mut(BLOCK));
        self.a
            .blocks
            .par_iter_mut()
            .zip(self.b.blocks.par_iter_mut())
            .zip(self.c.blocks.par_iter_mut())
            .zip(offsets)
            .enumerate()
            .for_each(|(blk, (((va, vb), vc), (((oa, ob), oc), sums)))| {
                va.clear();
                vb.clear();
                vc.clear();
                for r in 0..sums.len() {
                    (oa[r], ob[r], oc[r]) = (va.len() as u32, vb.len() as u32, vc.len() as u32);
                    sums[r] = fill(blk * BLOCK + r, va, vb, vc);
                }
                let m = sums.len();
                (oa[m], ob[m], oc[m]) = (va.len() as u32, vb.len() as u32, vc.len() as u32);
                release_slack(va);
                release_slack(vb);
                release_slack(vc);
            });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_hold_what_fill_wrote() {
        let mut r: Rows3<u32, u64, u8> = Rows3::default();
        for n in [0, 1, 7, 2 * BLOCK + 3] {
            r.build(n, |k, a, b, c| {
                a.extend((0..k % 3).map(|e| (k * 10 + e) as u32));
                b.extend(std::iter::repeat_n(k as u64, k % 5));
                c.extend(std::iter::repeat_n(1, k % 2));
                k as f64 * 0.5
            });
            for k in 0..n {
                let want: Vec<u32> = (0..k % 3).map(|e| (k * 10 + e) as u32).collect();
                assert_eq!(r.a.row(k), want.as_slice());
                assert_eq!(r.sum(k), k as f64 * 0.5);
                assert_eq!(r.b.row(k), vec![k as u64; k % 5].as_slice());
                assert_eq!(r.c.count(k), k % 2);
            }
            let all: Vec<u64> = r.b.items().copied().collect();
            let want: Vec<u64> = (0..n)
                .flat_map(|k| std::iter::repeat_n(k as u64, k % 5))
                .collect();
            assert_eq!(all, want);
        }
    }

    #[test]
    fn water_pair_gradients_are_exactly_opposite() {
        let x = [
            DVec3::new(0.123456789, -7.5e-3, 1.0 / 3.0),
            DVec3::new(0.1, 0.0, 0.3),
        ];
        let f = -1.234567891e9;
        let (kj, jk) = (WaterPair::new(1, f), WaterPair::new(0, f));
        assert_eq!(kj.grad(x[0], &x), -jk.grad(x[1], &x));
        let exact = (x[0] - x[1]) * f;
        assert!((kj.grad(x[0], &x) - exact).length() <= 1e-7 * exact.length());
    }
}
