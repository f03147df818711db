//! Reductions whose result does not depend on the number of threads: the terms are summed
//! in fixed-size chunks in parallel, then the chunk sums in order.

use rayon::prelude::*;

/// Chunk length of [`deterministic_sum`].
const CHUNK: usize = 4096;

/// `sum_{i < n} f(i)` in an order fixed by `n` alone.
pub fn deterministic_sum(n: usize, f: impl Fn(usize) -> f64 + Sync) -> f64 {
    let chunks = n.div_ceil(CHUNK);
    let partial: Vec<f64> = (0..chunks)
        .into_par_iter()
        .map(|c| (c * CHUNK..((c + 1) * CHUNK).min(n)).map(&f).sum())
        .collect();
    partial.iter().sum()
}
