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

/// `N` sums `sum_{i < n} f(i)[c]` in one parallel pass, each in the order of
/// [`deterministic_sum`] (so each equals what it would give alone, bit for bit): one pass
/// over the particles and one fork-join instead of `N`.
pub fn deterministic_sums<const N: usize>(
    n: usize,
    f: impl Fn(usize) -> [f64; N] + Sync,
) -> [f64; N] {
    let chunks = n.div_ceil(CHUNK);
    let partial: Vec<[f64; N]> = (0..chunks)
        .into_par_iter()
        .map(|c| {
            let mut s = [0.0; N];
            for i in c * CHUNK..((c + 1) * CHUNK).min(n) {
                for (acc, v) in s.iter_mut().zip(f(i)) {
                    *acc += v;
                }
            }
            s
        })
        .collect();
    let mut total = [0.0; N];
    for s in &partial {
        for (acc, v) in total.iter_mut().zip(s) {
            *acc += v;
        }
    }
    total
}

/// Fill `out[i]` with the first of `f(i)` and return the sum of the second over all `i`,
/// in the order of [`deterministic_sum`] (bit for bit what it gives for the second), in
/// one parallel pass and without a column for the terms.
pub fn fill_and_sum<T: Send>(out: &mut [T], f: impl Fn(usize) -> (T, f64) + Sync) -> f64 {
    let partial: Vec<f64> = out
        .par_chunks_mut(CHUNK)
        .enumerate()
        .map(|(c, chunk)| {
            let mut s = 0.0;
            for (e, o) in chunk.iter_mut().enumerate() {
                let (v, term) = f(c * CHUNK + e);
                *o = v;
                s += term;
            }
            s
        })
        .collect();
    partial.iter().sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn joint_sums_equal_separate_sums_bit_for_bit() {
        // Terms of mixed sizes and signs over several chunks, where the order matters.
        let n = 3 * CHUNK + 17;
        let f = |i: usize| {
            let x = (i as f64 * 0.618_033_988_75).fract();
            [x * 1e-3, (x - 0.5) * 1e8, 1.0 / (1.0 + i as f64)]
        };
        let joint = deterministic_sums(n, f);
        for (c, &got) in joint.iter().enumerate() {
            let alone = deterministic_sum(n, |i| f(i)[c]);
            assert_eq!(got.to_bits(), alone.to_bits(), "component {c}");
        }
        assert_eq!(deterministic_sums(0, f), [0.0; 3]);
    }

    #[test]
    fn filling_sums_as_deterministic_sum_does() {
        let n = 2 * CHUNK + 5;
        let term = |i: usize| ((i as f64 * 0.754_877_666).fract() - 0.3) * 1e6;
        let mut out = vec![0u32; n];
        let s = fill_and_sum(&mut out, |i| (i as u32 * 3, term(i)));
        assert_eq!(s.to_bits(), deterministic_sum(n, term).to_bits());
        assert!(out.iter().enumerate().all(|(i, &o)| o == i as u32 * 3));
        assert_eq!(fill_and_sum(&mut [0u8; 0], |_| (0, 1.0)), 0.0);
    }
}
