//! Heat diffusion between neighbouring particles (SPEC §3.1), with Müller et al.'s (2003)
//! viscosity-kernel Laplacian `lapW(r, H) = 45/(pi H^6) (H - r)` scaled by the lattice
//! normalisation `gamma`.
//!
//! - `conservative` (Cleary & Monaghan 1999, eq. 22, with the Brookshaw kernel Laplacian):
//!   `P_i = sum_j V_i V_j kbar_ij (T_j - T_i) gamma lapW(r_ij)`,
//!   `kbar_ij = 2 k_i k_j / (k_i + k_j)`, each particle's `k` the one it presents to the
//!   other ([`facing`]: a particle changing phase conducts as its melt toward a warmer
//!   neighbour and as its solid toward a colder one; one held at a fixed temperature is a
//!   perfect conductor, `kbar_ij = 2 k_j`). The pair term is evaluated with operands in a
//!   symmetric order, so `P_ij = -P_ji` bit for bit: each pair's flux leaves one particle
//!   exactly as it enters the other and total energy is conserved to round-off.
//! - `seed` (the design notes' §1): `dT_i/dt = alpha_i sum_j (m_j/rho_j) (T_j - T_i)
//!   gamma lapW(r_ij)` with the particle's own diffusivity, i.e. power
//!   `P_i = m_i c_i dT_i/dt`. Not conservative across interfaces of unequal materials.
//!
//! `V_j = m_j / rho_0,j` is the particle's rest volume.
//!
//! Surface correction. The lattice normalisation `gamma` makes the sum exact for a
//! quadratic field only where a particle has its full set of neighbours. At a free surface
//! or in a thin feature the missing neighbours take their share of every second moment
//! away, and heat flows along a bar a few particles across up to 30 % too slowly. Each
//! particle's second-moment tensor `M_i = (gamma/2) sum_j V_j lapW(r_ij) r_ij (x) r_ij`
//! (the identity on a full lattice) measures what the particle's actual neighbours
//! contribute. The correction is a normalisation in the sense of Randles & Libersky
//! (1996), who divide a kernel sum by the moment of the neighbours a particle has, applied
//! to the second moment the Laplacian's accuracy rests on (the moment Fatehi & Manzari
//! 2011 correct in their second-derivative scheme), and built so that the pair weight
//! stays symmetric. Each particle solves for a symmetric tensor `Q_i` that makes its own
//! sum exact for every quadratic field,
//! `(gamma/2) sum_j V_j lapW(r_ij) (e_ij . Q_i e_ij) r_ij (x) r_ij = I`
//! (six linear equations in the fourth moments of its neighbours, `G_i q = e`; `Q_i = I`
//! on a full lattice, `Q_xx = 1/M_xx` for a chain along x), and a pair is weighted by
//! `c_ij = (e_ij . (Q_i + Q_j) e_ij) / 2`. `c_ij` is symmetric in `i` and `j` bit for
//! bit, so the pair flux stays exactly antisymmetric and energy is conserved to
//! round-off; it is exactly 1 between particles with full neighbourhoods (where `Q_i` is
//! set to the identity) and clamped to `[0, SURFACE_CORRECTION_MAX]`.
//! Heat that flows along a bar then flows along its edge particles nearly as along its
//! core (to the symmetrisation's error: `c_ij` averages the two particles' tensors).

use crate::kernels::ViscosityLaplacian;
use crate::materials::MaterialProperties;
use crate::neighbors::NeighborList;
use crate::particles::Particles;
use crate::scene::HeatFormulation;
use glam::DVec3;

/// The diffusion operator.
#[derive(Clone, Copy, Debug)]
pub struct Diffusion {
    pub formulation: HeatFormulation,
    pub lap: ViscosityLaplacian,
    pub gamma: f64,
}

/// Harmonic-mean pair conductivity `2 k_i k_j / (k_i + k_j)`, symmetric in its arguments
/// bit for bit (0 when both are 0). Equal conductivities (most pairs: one material) give
/// their common value without a division, which was the slowest operation of the
/// conduction loop.
#[inline]
pub fn pair_conductivity(ki: f64, kj: f64) -> f64 {
    if ki == kj {
        // Two perfect conductors (particles held at fixed temperatures) exchange nothing.
        return if ki.is_finite() { ki } else { 0.0 };
    }
    let s = ki + kj;
    if s.is_infinite() {
        // A perfect conductor against `k`: the limit `2 k` of the harmonic mean.
        2.0 * ki.min(kj)
    } else if s > 0.0 {
        2.0 * (ki * kj) / s
    } else {
        0.0
    }
}

/// The conductivity particle `j` presents to a neighbour, from its entry `k` of the
/// conductivity column ([`crate::thermal::conduction_entry`]): a particle with both
/// phases in it (entry `-k_solid`) conducts as its melt (`k_melt`, water's) toward a
/// neighbour warmer than itself and as its solid otherwise; every other entry is its own
/// conductivity (`+inf` for a perfect conductor).
#[inline(always)]
pub fn facing(k: f64, neighbour_warmer: bool, k_melt: f64) -> f64 {
    if k < 0.0 {
        if neighbour_warmer { k_melt } else { -k }
    } else {
        k
    }
}

/// The largest conductivity particle `j` may present to any neighbour, from its entry
/// `k` of the conductivity column: for the stability rate, which must hold whichever
/// side its neighbours come to lie on within a step.
#[inline(always)]
pub fn largest_facing(k: f64, k_melt: f64) -> f64 {
    if k < 0.0 { (-k).max(k_melt) } else { k }
}

/// `eps` of the surface correction's regularised system `(G_i + eps I) q = e + eps e`,
/// dimensionless: directions without neighbours (a chain, a sheet) keep the identity.
pub const SURFACE_REGULARISATION: f64 = 1e-6;

/// Largest surface correction `c_ij`: a straight chain of single particles needs 8.1 at
/// the default support of 3 spacings (a sheet one particle thick 2.7).
pub const SURFACE_CORRECTION_MAX: f64 = 10.0;

/// A particle whose `M_i` is within this of the identity (largest entry of `M_i - I`) has
/// a full neighbourhood: its `Q_i` is set to the identity exactly.
const FULL_NEIGHBOURHOOD_TOLERANCE: f64 = 1e-9;

/// The identity, in the order `[xx, yy, zz, xy, xz, yz]` of [`surface_corrections_into`].
pub const IDENTITY: [f64; 6] = [1.0, 1.0, 1.0, 0.0, 0.0, 0.0];

/// Each particle's correction tensor `Q_i` (see the module notes) into `out`, as
/// `[xx, yy, zz, xy, xz, yz]`. `nl` must hold every pair within the kernel's support.
pub fn surface_corrections_into(
    out: &mut Vec<[f64; 6]>,
    p: &Particles,
    nl: &NeighborList,
    lap: &ViscosityLaplacian,
    gamma: f64,
) {
    use rayon::prelude::*;
    let h = lap.support();
    let h2 = h * h;
    out.resize(p.len(), IDENTITY);
    out.par_iter_mut().enumerate().for_each(|(i, q)| {
        let xi = p.position[i];
        // The second moments `M_i` and the system `G q = e` of the module notes.
        let mut m = [0.0; 6];
        let mut g = [[0.0; 6]; 6];
        for &j in nl.of(i) {
            let j = j as usize;
            let r = p.position[j] - xi;
            let r2 = r.length_squared();
            if r2 >= h2 || j == i {
                continue;
            }
            let w = 0.5 * gamma * p.volume[j] * lap.lap(r2.sqrt()) * r2;
            let u = r / r2.sqrt();
            let phi = [
                u.x * u.x,
                u.y * u.y,
                u.z * u.z,
                u.x * u.y,
                u.x * u.z,
                u.y * u.z,
            ];
            for (k, row) in g.iter_mut().enumerate() {
                m[k] += w * phi[k];
                for (l, x) in row.iter_mut().enumerate() {
                    *x += w * phi[k] * phi[l] * MULTIPLICITY[l];
                }
            }
        }
        let full = m
            .iter()
            .zip(IDENTITY)
            .all(|(&x, y)| (x - y).abs() <= FULL_NEIGHBOURHOOD_TOLERANCE);
        *q = if full {
            IDENTITY
        } else {
            // Tikhonov towards the identity: directions without neighbours keep it.
            let e = SURFACE_REGULARISATION;
            let mut b = IDENTITY;
            for (k, (row, bk)) in g.iter_mut().zip(b.iter_mut()).enumerate() {
                row[k] += e;
                *bk += e * IDENTITY[k];
            }
            solve6(g, b).unwrap_or(IDENTITY)
        };
    });
}

/// How often each entry of `[xx, yy, zz, xy, xz, yz]` occurs in a symmetric 3x3 matrix.
const MULTIPLICITY: [f64; 6] = [1.0, 1.0, 1.0, 2.0, 2.0, 2.0];

/// Solve `a x = b` by Gaussian elimination with partial pivoting; `None` if singular.
#[allow(clippy::needless_range_loop)] // rows and columns of two arrays at once
fn solve6(mut a: [[f64; 6]; 6], mut b: [f64; 6]) -> Option<[f64; 6]> {
    for col in 0..6 {
        let pivot = (col..6).max_by(|&r, &s| a[r][col].abs().total_cmp(&a[s][col].abs()))?;
        if a[pivot][col].is_nan() || a[pivot][col].abs() <= 1e-300 {
            return None;
        }
        a.swap(col, pivot);
        b.swap(col, pivot);
        for r in col + 1..6 {
            let f = a[r][col] / a[col][col];
            for c in col..6 {
                a[r][c] -= f * a[col][c];
            }
            b[r] -= f * b[col];
        }
    }
    let mut x = [0.0; 6];
    for r in (0..6).rev() {
        let mut s = b[r];
        for c in r + 1..6 {
            s -= a[r][c] * x[c];
        }
        x[r] = s / a[r][r];
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

/// The surface correction `c_ij` of a pair `r = x_j - x_i` with `|r|^2 = r2`, from the
/// sum `s = Q_i + Q_j` (symmetric in `i` and `j` bit for bit: the sum commutes, and the
/// quadratic form is even in `r`). Exactly 1 for `s = 2 I`; 0 for `r2 = 0`.
#[inline(always)]
fn correction(s: &[f64; 6], r: DVec3, r2: f64) -> f64 {
    let q = s[0] * (r.x * r.x)
        + s[1] * (r.y * r.y)
        + s[2] * (r.z * r.z)
        + 2.0 * (s[3] * (r.x * r.y) + s[4] * (r.x * r.z) + s[5] * (r.y * r.z));
    if r2 > 0.0 {
        (0.5 * q / r2).clamp(0.0, SURFACE_CORRECTION_MAX)
    } else {
        0.0
    }
}

/// `Q_i + Q_j`.
#[inline(always)]
fn pair_sum(a: &[f64; 6], b: &[f64; 6]) -> [f64; 6] {
    [
        a[0] + b[0],
        a[1] + b[1],
        a[2] + b[2],
        a[3] + b[3],
        a[4] + b[4],
        a[5] + b[5],
    ]
}

/// Neighbours per batch of [`Diffusion::power`].
const BATCH: usize = 16;

/// 1 for a pair within the support (`r^2 < h^2`), else 0: pairs of the neighbour list
/// beyond the support (its skin) weigh zero, without a branch (which the ragged pattern
/// of such pairs makes unpredictable). A zero weight adds exactly nothing to a sum.
#[inline]
fn inside(r2: f64, h2: f64) -> f64 {
    f64::from(u8::from(r2 < h2))
}

impl Diffusion {
    /// Power into particle `i` from its neighbours, W, and its conduction rate
    /// `sum |dP/dT_i| / (m_i c_i)`, 1/s (for the stability limit). `props` are particle
    /// `i`'s material properties, `conductivity[j]` each particle's entry of the
    /// conductivity column ([`crate::thermal::conduction_entry`]; read by [`facing`] with
    /// `k_melt` the melt's conductivity) and `corrections[j]` its `Q_j`
    /// ([`surface_corrections_into`]). The rate takes each pair at the largest
    /// conductivity its particles may present ([`largest_facing`]). Always inlined, so
    /// that it is compiled into both paths of [`crate::simd::dispatch`].
    #[inline(always)]
    #[allow(clippy::too_many_arguments)] // the row's inputs, all read in the hot loop
    pub fn power(
        &self,
        i: usize,
        p: &Particles,
        nl: &NeighborList,
        props: &MaterialProperties,
        conductivity: &[f64],
        k_melt: f64,
        corrections: &[[f64; 6]],
    ) -> (f64, f64) {
        let h = self.lap.support();
        let h2 = h * h;
        let xi = p.position[i];
        let ti = p.temperature[i];
        let vi = p.volume[i];
        let mut power = 0.0;
        let mut diag = 0.0;
        // The row by batches: the distances, then the kernel (its square root) in a loop
        // that vectorises, then the sums, in the order of the row (bit for bit the sums
        // of a loop pair by pair).
        let mut r2 = [h2; BATCH];
        let mut w = [0.0; BATCH];
        let row = nl.of(i);
        let ai = &corrections[i];
        // The pair weight's surface correction, exactly 1 between full neighbourhoods.
        let c = |j: usize| {
            let aj = &corrections[j];
            if *ai == IDENTITY && *aj == IDENTITY {
                1.0
            } else {
                let r = p.position[j] - xi;
                correction(&pair_sum(ai, aj), r, r.length_squared())
            }
        };
        match self.formulation {
            HeatFormulation::Conservative => {
                let ki = conductivity[i];
                let ki_max = largest_facing(ki, k_melt);
                for batch in row.chunks(BATCH) {
                    self.weights(xi, batch, p, &mut r2, &mut w);
                    for (&j, &w) in batch.iter().zip(&w) {
                        let j = j as usize;
                        let (kj, tj) = (conductivity[j], p.temperature[j]);
                        let vw = (vi * p.volume[j]) * (w * c(j));
                        // Both entries non-negative (a pair without a particle changing
                        // phase, nearly every pair): one conductivity each way.
                        let (k, k_max) = if ki >= 0.0 && kj >= 0.0 {
                            let k = pair_conductivity(ki, kj);
                            (k, k)
                        } else {
                            (
                                pair_conductivity(
                                    facing(ki, tj > ti, k_melt),
                                    facing(kj, ti > tj, k_melt),
                                ),
                                pair_conductivity(ki_max, largest_facing(kj, k_melt)),
                            )
                        };
                        power += (vw * k) * (tj - ti);
                        diag += vw * k_max;
                    }
                }
                let mc = p.mass[i] * props.specific_heat;
                (power, diag / mc)
            }
            HeatFormulation::Seed => {
                let alpha = props.diffusivity();
                for batch in row.chunks(BATCH) {
                    self.weights(xi, batch, p, &mut r2, &mut w);
                    for (&j, &w) in batch.iter().zip(&w) {
                        let j = j as usize;
                        let w = (w * c(j)) * p.volume[j];
                        power += w * (p.temperature[j] - ti);
                        diag += w;
                    }
                }
                let mc = p.mass[i] * props.specific_heat;
                (mc * alpha * power, alpha * diag)
            }
        }
    }

    /// `gamma lapW(r_ij)` for the neighbours `batch` of a particle at `xi` (zero beyond the
    /// support) into `w`, the squared distances into `r2` (lanes past the batch's end are
    /// left as they were).
    #[inline(always)]
    fn weights(
        &self,
        xi: DVec3,
        batch: &[u32],
        p: &Particles,
        r2: &mut [f64; BATCH],
        w: &mut [f64; BATCH],
    ) {
        let h2 = self.lap.support() * self.lap.support();
        for (r2, &j) in r2.iter_mut().zip(batch) {
            *r2 = xi.distance_squared(p.position[j as usize]);
        }
        for (w, &r2) in w.iter_mut().zip(r2.iter()) {
            *w = self.gamma * self.lap.lap(r2.sqrt()) * inside(r2, h2);
        }
    }
}
