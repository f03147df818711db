//! Kernels of the water's non-pressure forces.
//!
//! - Cohesion kernel `C(r)` of Akinci et al. (2013, eq. 2) and adhesion kernel `A(r)`
//!   (Akinci et al. 2013, eq. 7), both with support `h`.
//! - The regularised interfacial-tension weight of Iwasaki et al. (2010, eq. 9 as written
//!   in SPEC §4): `(x_j - x_i) / (|x_ij|^2 + eps^2)` times a smooth window that takes it to
//!   zero at the support, so the force is bounded at `r -> 0` and compact.

use std::f64::consts::PI;

/// Akinci et al. (2013, eq. 2) cohesion spline, 1/m^3:
/// `C(r) = 32/(pi h^9) * { (h - r)^3 r^3 for h/2 < r <= h; 2 (h - r)^3 r^3 - h^6/64 for
/// 0 < r <= h/2 }`, zero beyond `h`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CohesionKernel {
    h: f64,
    k: f64,
    c: f64,
}

impl CohesionKernel {
    /// The kernel of support `h`, m.
    pub fn new(h: f64) -> CohesionKernel {
        CohesionKernel {
            h,
            k: 32.0 / (PI * h.powi(9)),
            c: h.powi(6) / 64.0,
        }
    }

    /// `C(r)`, 1/m^3.
    #[inline]
    pub fn c(&self, r: f64) -> f64 {
        let h = self.h;
        if r >= h || r <= 0.0 {
            return 0.0;
        }
        let a = (h - r).powi(3) * r.powi(3);
        if 2.0 * r > h {
            self.k * a
        } else {
            self.k * (2.0 * a - self.c)
        }
    }

    /// `C(r) / r` for `0 < r < h`, 1/m^4, without branches (the two pieces are chosen by
    /// selects), so that a loop over a batch of distances vectorises; `r` must be in
    /// that range (the caller's pairs are within the support and apart).
    #[inline(always)]
    pub fn c_over_r(&self, r: f64) -> f64 {
        let u = self.h - r;
        let a = u * u * u * r * r * r;
        let inner = 2.0 * r <= self.h;
        let (m, c) = if inner { (2.0, self.c) } else { (1.0, 0.0) };
        self.k * (m * a - c) / r
    }
}

/// Akinci et al. (2013, eq. 7) adhesion spline, 1/m^3:
/// `A(r) = 0.007 / h^3.25 * (-4 r^2 / h + 6 r - 2 h)^(1/4)` for `h/2 < r <= h`, else 0.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AdhesionKernel {
    h: f64,
    k: f64,
}

impl AdhesionKernel {
    /// The kernel of support `h`, m.
    pub fn new(h: f64) -> AdhesionKernel {
        AdhesionKernel {
            h,
            k: 0.007 / h.powf(3.25),
        }
    }

    /// `A(r)`, 1/m^3.
    #[inline]
    pub fn a(&self, r: f64) -> f64 {
        let h = self.h;
        if r >= h || 2.0 * r <= h {
            return 0.0;
        }
        let s = -4.0 * r * r / h + 6.0 * r - 2.0 * h;
        if s <= 0.0 { 0.0 } else { self.k * s.powf(0.25) }
    }
}

/// Weight `w(r)` of the regularised Iwasaki et al. (2010) interfacial force
/// `f_i = sum_j k (x_j - x_i) w(|x_ij|)`: `w = (1 - (r/h)^2)^2 / (r^2 + eps^2)`, 1/m^2, with
/// `eps = d / 2`. The window makes it vanish smoothly at the support `h`; `eps` removes the
/// `1/r` singularity of the notes' formula.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct InterfacialWeight {
    h2: f64,
    eps2: f64,
}

impl InterfacialWeight {
    /// The weight for support `h` and spacing `d`, m.
    pub fn new(h: f64, d: f64) -> InterfacialWeight {
        InterfacialWeight {
            h2: h * h,
            eps2: 0.25 * d * d,
        }
    }

    /// `w` at squared distance `r2`, 1/m^2.
    #[inline]
    pub fn w(&self, r2: f64) -> f64 {
        if r2 >= self.h2 {
            return 0.0;
        }
        let s = 1.0 - r2 / self.h2;
        s * s / (r2 + self.eps2)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cohesion_is_continuous_and_its_batched_form_agrees() {
        let h = 0.0625;
        let c = CohesionKernel::new(h);
        // The two pieces meet at h / 2 and the kernel vanishes at h.
        let (below, above) = (c.c(0.5 * h * (1.0 - 1e-12)), c.c(0.5 * h * (1.0 + 1e-12)));
        assert!((below - above).abs() < 1e-9 * above.abs());
        assert!(c.c(h * (1.0 - 1e-9)).abs() < 1e-9 * above.abs());
        // Repulsive close in, attractive further out (Akinci et al. 2013, figure 2).
        assert!(c.c(0.1 * h) < 0.0 && c.c(0.75 * h) > 0.0);
        for e in 1..1000 {
            let r = h * e as f64 / 1000.0;
            let (want, got) = (c.c(r) / r, c.c_over_r(r));
            assert!(
                (want - got).abs() <= 1e-12 * want.abs().max(c.k * h.powi(5)),
                "r = {r}"
            );
        }
    }
}
