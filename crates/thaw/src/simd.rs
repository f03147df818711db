//! Run-time selection of SIMD code paths.
//!
//! The default build is portable (x86-64's baseline SSE2), yet the hot loops (the
//! neighbour list's rows, the kernel batches of the water's pair gather, densities, the
//! DFSPH passes, the water's forces and XSPH, heat conduction) are written in batches
//! that vectorise, and they run twice as many lanes with AVX2. Each such kernel is compiled twice: its body is a closure passed to
//! [`dispatch`], which calls it either directly (the portable path) or through a thin
//! wrapper compiled with `#[target_feature(enable = "avx2,fma")]`, into which the body
//! is inlined and so compiled for AVX2 (the closures are `#[inline(always)]`, as is
//! everything they call that holds a loop). The choice is made once per process from
//! `is_x86_feature_detected!` and cached; other architectures, and x86-64 CPUs without
//! AVX2 and FMA, take the portable path.
//!
//! The two paths give **bit-identical results**. Rust never contracts `a * b + c` into a
//! fused multiply-add unless the code calls `mul_add` (the kernels do not), and LLVM
//! does not reassociate floating-point operations, so the AVX2 code performs the same
//! IEEE operations in the same order, only more of them per instruction (square roots and
//! divisions included, which are correctly rounded on every path). FMA is required and
//! enabled (CPUs with AVX2 have it nearly without exception) but unused: a fused result differs from the portable
//! path's in the last bit, and the project keeps one result per scene. Test
//! `simd_paths_are_bit_identical` runs scenes through both paths and compares them bit
//! for bit.
//!
//! The portable path can be forced: by the environment variable `THAW_SIMD=portable`
//! (read once, at the first kernel), or from the library with [`force_portable`].

use std::sync::atomic::{AtomicU8, Ordering};

/// A code path of the vectorised kernels.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Path {
    /// Compiled for the build's target (x86-64: SSE2).
    Portable,
    /// Compiled for AVX2 and FMA (x86-64 CPUs that have them).
    Avx2,
}

impl Path {
    /// `"portable"` or `"avx2"` (as in `run.json`).
    pub fn name(self) -> &'static str {
        match self {
            Path::Portable => "portable",
            Path::Avx2 => "avx2",
        }
    }
}

const UNSET: u8 = 0;
const PORTABLE: u8 = 1;
const AVX2: u8 = 2;

/// The path in use: [`UNSET`] until the first kernel or query.
static PATH: AtomicU8 = AtomicU8::new(UNSET);

/// The path this CPU supports, unless `THAW_SIMD=portable` asks for the portable one.
fn detect() -> u8 {
    if std::env::var_os("THAW_SIMD").is_some_and(|v| v == "portable") {
        return PORTABLE;
    }
    if supported() { AVX2 } else { PORTABLE }
}

/// True when this CPU runs the AVX2 path (whatever is forced).
pub fn supported() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

#[inline(always)]
fn current() -> u8 {
    match PATH.load(Ordering::Relaxed) {
        UNSET => {
            let p = detect();
            PATH.store(p, Ordering::Relaxed);
            p
        }
        p => p,
    }
}

/// The path the kernels take now.
pub fn path() -> Path {
    if current() == AVX2 {
        Path::Avx2
    } else {
        Path::Portable
    }
}

/// `true`: from now on the kernels take the portable path; `false`: they take the path
/// this CPU supports (AVX2 where detected). Process-wide, for comparisons and tests; a
/// kernel already running finishes on its path. Returns the path now in use.
pub fn force_portable(on: bool) -> Path {
    let p = if on || !supported() { PORTABLE } else { AVX2 };
    PATH.store(p, Ordering::Relaxed);
    path()
}

/// Run `f` on the selected path: compiled for AVX2 and FMA where the CPU has them (and
/// the portable path is not forced), else as built. `f` should be an `#[inline(always)]`
/// closure whose loops are in it or in `#[inline(always)]` functions, so that they are
/// compiled into each path (whatever is not inlined runs as built). Costs a relaxed
/// atomic load and, on the AVX2 path, a call: wrap a row or a block of rows, not a pair.
#[inline(always)]
pub fn dispatch<R>(f: impl FnOnce() -> R) -> R {
    #[cfg(target_arch = "x86_64")]
    if current() == AVX2 {
        // SAFETY: `current()` is AVX2 only when `supported()` found both AVX2 and FMA
        // on this CPU (`detect` and `force_portable` store AVX2 only then), which is
        // what `avx2_fma` requires.
        return unsafe { avx2_fma(f) };
    }
    f()
}

/// `f()`, compiled with AVX2 and FMA enabled; the caller must make sure the CPU has them.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn avx2_fma<R>(f: impl FnOnce() -> R) -> R {
    f()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A vectorisable batch (square roots and divisions) through [`dispatch`].
    fn batch(x: &[f64; 64]) -> [f64; 64] {
        dispatch(
            #[inline(always)]
            || {
                let mut out = [0.0; 64];
                for e in 0..64 {
                    out[e] = (x[e].sqrt() * 3.0 + 1.0) / (x[e] * x[e] + 0.5);
                }
                out
            },
        )
    }

    #[test]
    fn paths_give_the_same_bits() {
        let x: [f64; 64] = std::array::from_fn(|e| 1e-3 * (e as f64 + 0.37).powi(3));
        let before = path();
        force_portable(true);
        assert_eq!(path(), Path::Portable);
        let a = batch(&x);
        let p = force_portable(false);
        assert_eq!(p == Path::Avx2, supported());
        let b = batch(&x);
        assert_eq!(a.map(f64::to_bits), b.map(f64::to_bits));
        force_portable(before == Path::Portable);
    }
}
