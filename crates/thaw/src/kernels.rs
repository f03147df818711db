//! SPH smoothing kernels in 3D. Each takes the support radius `h` (m): the kernel is zero
//! for `r >= h`.

use glam::DVec3;
use std::f64::consts::PI;

/// Cubic B-spline kernel with support radius `h` (Monaghan 1992, written with compact
/// support `h` as in Bender & Koschier 2017, eq. 4 of their SPH tutorial):
/// `W = 8/(pi h^3) * {6(q^3 - q^2) + 1 for q <= 1/2; 2(1 - q)^3 for q <= 1}`, `q = r/h`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CubicSpline {
    h: f64,
    /// `1 / h`: the kernel multiplies rather than divides (divisions are the slow part of
    /// its evaluation in the solver's loops).
    inv_h: f64,
    k: f64,
    l: f64,
}

impl CubicSpline {
    /// Kernel of support radius `h`, m.
    pub fn new(h: f64) -> CubicSpline {
        CubicSpline {
            h,
            inv_h: 1.0 / h,
            k: 8.0 / (PI * h * h * h),
            l: 48.0 / (PI * h * h * h),
        }
    }

    /// Support radius, m.
    pub fn support(&self) -> f64 {
        self.h
    }

    /// `W(r)`, 1/m^3.
    #[inline]
    pub fn w(&self, r: f64) -> f64 {
        let q = r * self.inv_h;
        if q >= 1.0 {
            0.0
        } else if q <= 0.5 {
            self.k * (6.0 * q * q * (q - 1.0) + 1.0)
        } else {
            let a = 1.0 - q;
            self.k * 2.0 * a * a * a
        }
    }

    /// `W(r)` for `r` below the support, bit for bit [`CubicSpline::w`]: both pieces are
    /// evaluated and one is selected, without a branch (for loops over pairs already known
    /// to lie within the support, where the choice of piece is unpredictable).
    #[inline(always)]
    pub fn w_inside(&self, r: f64) -> f64 {
        let q = r * self.inv_h;
        let inner = self.k * (6.0 * q * q * (q - 1.0) + 1.0);
        let a = 1.0 - q;
        let outer = self.k * 2.0 * a * a * a;
        if q <= 0.5 { inner } else { outer }
    }

    /// [`CubicSpline::w_inside`] in single precision from the squared distance `r2` (below
    /// `h^2`), relative error below 1e-6: twice as many lanes of square roots per
    /// instruction, for sums whose terms need no more (XSPH's weights).
    #[inline(always)]
    pub fn w_inside_f32(&self, r2: f32) -> f32 {
        let q = r2.sqrt() * self.inv_h as f32;
        let k = self.k as f32;
        let inner = k * (6.0 * q * q * (q - 1.0) + 1.0);
        let a = 1.0 - q;
        let outer = k * 2.0 * a * a * a;
        if q <= 0.5 { inner } else { outer }
    }

    /// `(W(|r|), grad W(r))` at offset `r = x_i - x_j` with one square root: 1/m^3, 1/m^4.
    #[inline]
    pub fn w_grad(&self, r: DVec3) -> (f64, DVec3) {
        let rl = r.length();
        let q = rl * self.inv_h;
        if q >= 1.0 {
            return (0.0, DVec3::ZERO);
        }
        let (w, gq) = if q <= 0.5 {
            (
                self.k * (6.0 * q * q * (q - 1.0) + 1.0),
                q * (3.0 * q - 2.0),
            )
        } else {
            let a = 1.0 - q;
            (self.k * 2.0 * a * a * a, -a * a)
        };
        if rl <= 1e-12 * self.h {
            return (w, DVec3::ZERO);
        }
        (w, r * (self.l * self.inv_h * gq / rl))
    }

    /// [`CubicSpline::w_grad`] for a batch of squared distances `r2` (each below `h^2`;
    /// entries beyond a short batch may hold anything finite and non-negative): `w[e] =
    /// W(r_e)` and `s[e]` with `grad W(r_e) = r_e * s[e]`, bit for bit what `w_grad` gives.
    /// Both pieces of the spline are evaluated and one is selected, without a branch, so
    /// the compiler vectorises the square roots and divisions (pair by pair, their latency
    /// and the unpredictable choice of piece were most of the water's neighbour gather).
    /// Always inlined, so that it is compiled into both paths of [`crate::simd::dispatch`].
    #[inline(always)]
    pub fn w_grad_batch(
        &self,
        r2: &[f64; KERNEL_BATCH],
        w: &mut [f64; KERNEL_BATCH],
        s: &mut [f64; KERNEL_BATCH],
    ) {
        for e in 0..KERNEL_BATCH {
            let rl = r2[e].sqrt();
            let q = rl * self.inv_h;
            let a = 1.0 - q;
            let near = q <= 0.5;
            let w_near = self.k * (6.0 * q * q * (q - 1.0) + 1.0);
            let w_far = self.k * 2.0 * a * a * a;
            let gq = if near { q * (3.0 * q - 2.0) } else { -a * a };
            w[e] = if near { w_near } else { w_far };
            let g = self.l * self.inv_h * gq / rl;
            s[e] = if rl <= 1e-12 * self.h { 0.0 } else { g };
        }
    }

    /// `grad W` at offset `r = x_i - x_j`, 1/m^4.
    #[inline]
    pub fn grad(&self, r: DVec3) -> DVec3 {
        let rl = r.length();
        let q = rl * self.inv_h;
        if q >= 1.0 || rl <= 1e-12 * self.h {
            return DVec3::ZERO;
        }
        let gq = if q <= 0.5 {
            q * (3.0 * q - 2.0)
        } else {
            let a = 1.0 - q;
            -a * a
        };
        r * (self.l * self.inv_h * gq / rl)
    }
}

/// Pairs per batch of [`CubicSpline::w_grad_batch`].
pub const KERNEL_BATCH: usize = 16;

/// Laplacian of Müller et al.'s (2003, eq. 22) viscosity kernel, used for heat diffusion
/// (SPEC §3.1): `lapW(r, h) = 45/(pi h^6) (h - r)` for `r < h`, else 0, in 1/m^5.
///
/// Summed as `sum_j V_j (T_j - T_i) lapW(r_ij)` it is Brookshaw's (1985) Laplacian of the
/// kernel `15/(4 pi h^6) (h - r)^2 (h + 2r)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ViscosityLaplacian {
    h: f64,
    c: f64,
}

impl ViscosityLaplacian {
    /// Kernel of support radius `h`, m.
    pub fn new(h: f64) -> ViscosityLaplacian {
        ViscosityLaplacian {
            h,
            c: 45.0 / (PI * h.powi(6)),
        }
    }

    /// Support radius, m.
    pub fn support(&self) -> f64 {
        self.h
    }

    /// `lapW(r)`, 1/m^5.
    #[inline]
    pub fn lap(&self, r: f64) -> f64 {
        // `max` rather than a branch: zero from `r = h` on, without a jump.
        self.c * (self.h - r).max(0.0)
    }

    /// Factor that makes the Laplacian exact for a quadratic field on a full cubic lattice
    /// of spacing `d` (SPEC §3.1, "normalising the Laplacian weight on the initial lattice"):
    /// the continuous operator gives `lap |x|^2 = 6`; on the lattice the sum
    /// `sum_j d^3 r_j^2 lapW(r_j)` differs slightly, and this is 6 over that sum.
    pub fn lattice_normalization(&self, d: f64) -> f64 {
        let n = (self.h / d).ceil() as i64;
        let mut s = 0.0;
        for i in -n..=n {
            for j in -n..=n {
                for k in -n..=n {
                    let r2 = ((i * i + j * j + k * k) as f64) * d * d;
                    s += d.powi(3) * r2 * self.lap(r2.sqrt());
                }
            }
        }
        6.0 / s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lattice(d: f64, n: i64) -> Vec<DVec3> {
        let mut v = Vec::new();
        for i in -n..=n {
            for j in -n..=n {
                for k in -n..=n {
                    v.push(DVec3::new(i as f64, j as f64, k as f64) * d);
                }
            }
        }
        v
    }

    #[test]
    fn batched_kernel_matches_w_grad_bit_for_bit() {
        let h = 0.02;
        let w = CubicSpline::new(h);
        // Offsets across both pieces, at the joint q = 1/2, near the support and at 0.
        let mut offsets = vec![DVec3::ZERO, DVec3::new(0.5 * h, 0.0, 0.0)];
        let mut x: u64 = 12345;
        while offsets.len() < 5 * KERNEL_BATCH {
            let mut u = || {
                x = x
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                (x >> 11) as f64 / (1u64 << 53) as f64 - 0.5
            };
            let r = DVec3::new(u(), u(), u()) * (1.2 * h);
            if r.length_squared() < h * h {
                offsets.push(r);
            }
        }
        offsets.push(DVec3::new(0.0, 0.999_999 * h, 0.0));
        for chunk in offsets.chunks(KERNEL_BATCH) {
            let mut r2 = [0.0; KERNEL_BATCH];
            for (d, r) in r2.iter_mut().zip(chunk) {
                *d = r.length_squared();
            }
            let (mut wv, mut sv) = ([0.0; KERNEL_BATCH], [0.0; KERNEL_BATCH]);
            w.w_grad_batch(&r2, &mut wv, &mut sv);
            for (e, r) in chunk.iter().enumerate() {
                let (want_w, want_g) = w.w_grad(*r);
                assert_eq!(wv[e].to_bits(), want_w.to_bits(), "W at {r}");
                assert_eq!(*r * sv[e], want_g, "grad W at {r}");
            }
        }
    }

    #[test]
    fn branch_free_kernel_matches_w_bit_for_bit() {
        let w = CubicSpline::new(0.0625);
        for e in 0..10_000 {
            let r = 0.0625 * e as f64 / 10_000.0;
            assert_eq!(w.w_inside(r).to_bits(), w.w(r).to_bits(), "r = {r}");
        }
        assert_eq!(w.w_inside(0.03125), w.w(0.03125));
    }

    #[test]
    fn single_precision_kernel_is_within_a_millionth() {
        let w = CubicSpline::new(0.0625);
        let peak = w.w(0.0);
        for e in 0..10_000 {
            let r = 0.0625 * e as f64 / 10_000.0;
            let f = f64::from(w.w_inside_f32((r * r) as f32));
            assert!(
                (f - w.w(r)).abs() <= 1e-6 * peak,
                "r = {r}: {f} vs {}",
                w.w(r)
            );
        }
    }

    #[test]
    fn cubic_spline_partition_of_unity_and_zero_gradient_sum() {
        let d = 0.01;
        let w = CubicSpline::new(2.0 * d);
        let pts = lattice(d, 3);
        let v = d * d * d;
        let sum: f64 = pts.iter().map(|p| v * w.w(p.length())).sum();
        assert!((sum - 1.0).abs() < 0.01, "sum V W = {sum}");
        // Offset centre: still a partition of unity and zero gradient sum.
        let x = DVec3::new(0.3, 0.1, 0.2) * d;
        let sum: f64 = pts.iter().map(|p| v * w.w((x - *p).length())).sum();
        assert!((sum - 1.0).abs() < 0.02, "offset sum V W = {sum}");
        let g: DVec3 = pts.iter().map(|p| v * w.grad(DVec3::ZERO - *p)).sum();
        assert!(g.length() < 1e-9 / d, "sum V grad W = {g}");
    }

    #[test]
    fn cubic_spline_integrates_to_one() {
        let h = 1.0;
        let w = CubicSpline::new(h);
        let n = 20_000;
        let dr = h / n as f64;
        let s: f64 = (0..n)
            .map(|i| {
                let r = (i as f64 + 0.5) * dr;
                4.0 * PI * r * r * w.w(r) * dr
            })
            .sum();
        assert!((s - 1.0).abs() < 1e-6, "{s}");
    }

    #[test]
    fn kernels_are_nonnegative_symmetric_compact() {
        let w = CubicSpline::new(0.02);
        let l = ViscosityLaplacian::new(0.03);
        for i in 0..100 {
            let r = i as f64 * 0.0005;
            assert!(w.w(r) >= 0.0 && l.lap(r) >= 0.0);
            let x = DVec3::new(r, -0.5 * r, 0.25 * r);
            assert_eq!(w.grad(x), -w.grad(-x));
            // Gradient points towards the centre (kernel decreasing).
            assert!(w.grad(x).dot(x) <= 0.0);
        }
        assert_eq!(w.w(0.02), 0.0);
        assert_eq!(w.grad(DVec3::new(0.02, 0.0, 0.0)), DVec3::ZERO);
        assert_eq!(l.lap(0.03), 0.0);
        assert_eq!(l.lap(0.031), 0.0);
    }

    #[test]
    fn gradient_matches_finite_difference() {
        let w = CubicSpline::new(1.0);
        for &r in &[0.1, 0.3, 0.5, 0.7, 0.95] {
            let e = 1e-6;
            let fd = (w.w(r + e) - w.w(r - e)) / (2.0 * e);
            let g = w.grad(DVec3::new(r, 0.0, 0.0)).x;
            assert!((fd - g).abs() < 1e-5 * w.w(0.0), "r={r}: {fd} vs {g}");
        }
    }

    #[test]
    fn viscosity_laplacian_is_brookshaw_of_a_normalised_kernel() {
        // lapW = -2 W'(r)/r for W = 15/(4 pi h^6)(h-r)^2(h+2r), which integrates to one.
        let h: f64 = 1.0;
        let c = 15.0 / (4.0 * PI * h.powi(6));
        let wk = |r: f64| c * (h - r).powi(2) * (h + 2.0 * r);
        let l = ViscosityLaplacian::new(h);
        for &r in &[0.1, 0.4, 0.8] {
            let e = 1e-6;
            let dw = (wk(r + e) - wk(r - e)) / (2.0 * e);
            assert!((-2.0 * dw / r - l.lap(r)).abs() < 1e-6 * l.lap(0.0));
        }
        let n = 20_000;
        let s: f64 = (0..n)
            .map(|i| {
                let r = (i as f64 + 0.5) / n as f64;
                4.0 * PI * r * r * wk(r) / n as f64
            })
            .sum();
        assert!((s - 1.0).abs() < 1e-6);
    }

    #[test]
    fn lattice_normalization_makes_quadratic_laplacian_exact() {
        let d = 0.01;
        let l = ViscosityLaplacian::new(3.0 * d);
        let g = l.lattice_normalization(d);
        assert!(
            (g - 1.0).abs() < 0.2,
            "normalisation {g} should be a small correction"
        );
        // lap(x^2) = 2 on the lattice after normalisation.
        let pts = lattice(d, 3);
        let s: f64 = pts
            .iter()
            .map(|p| g * d.powi(3) * (p.x * p.x) * l.lap(p.length()))
            .sum();
        assert!((s - 2.0).abs() < 1e-9, "{s}");
    }
}
