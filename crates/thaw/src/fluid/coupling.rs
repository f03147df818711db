//! Strong coupling of the water's pressure solves with the moving rigid bodies it
//! touches: each body's velocity is an unknown of both DFSPH solves. At every Jacobi
//! iteration the body takes the pressure impulse the water's coefficients give it so far
//! and the water's divergence sees the velocity that gives it, so the water under a body
//! carries the body's weight within the step instead of being run over by it and thrown
//! out one step later. This is the interlinked fluid-rigid iteration of Gissler et al.
//! (2019, "Interlinked SPH pressure solvers for strong fluid-rigid coupling", ACM TOG
//! 38(1), sec. 4: the rigid velocities updated inside the fluid's pressure iterations),
//! with the bodies' contacts with one another left to the bodies stage after the water.
//!
//! A body's velocity moves by `lambda_B` of the way to the one its impulse so far gives
//! it, with `lambda_B = 1 / (1 + s_B)` and `s_B = sum_k alpha_k w_b m_k (|G_kB|^2 / M_B +
//! T_kB . I_B^-1 T_kB)` the gain of the Jacobi iteration in the body's own mode (each
//! water neighbour answers the body's motion as if nothing else did): a heavy body takes
//! its full answer (`s_B` near 0), a light chip among many water particles an answer the
//! iteration cannot over-shoot.

use glam::{DMat3, DVec3};

use super::pairs::{PairList, SolidPair};
use crate::particles::Particles;

/// A rigid body as the water's pressure solves see it (filled by
/// [`crate::bodies::Bodies::coupled`] before the step, read back by the bodies stage).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CoupledBody {
    /// 1/kg: 0 for a body the solves do not move (fixed, asleep): its particles are
    /// boundary particles of their placed velocity, and the water's pressure on it goes
    /// to [`crate::fluid::Fluid::solid_force`] as for every other solid.
    pub inv_mass: f64,
    /// Inverse inertia tensor in world axes, 1/(kg m^2).
    pub inv_inertia: DMat3,
    /// Centre of mass, m.
    pub com: DVec3,
    /// Velocity and angular velocity the body's particles carry (`Particles::velocity`),
    /// m/s and rad/s.
    pub placed: (DVec3, DVec3),
    /// Velocity and angular velocity the body would have at the step's end without the
    /// water's pressure (gravity and the other forces of the previous step), m/s, rad/s.
    pub predicted: (DVec3, DVec3),
    /// Out: the impulse of the water's pressure solves on the body over the step, N s,
    /// and its angular impulse about the centre of mass, N m s (the exact sums of what
    /// the water lost to the body's particles).
    pub impulse: (DVec3, DVec3),
}

impl CoupledBody {
    /// Whether the solves move this body.
    pub fn moves(&self) -> bool {
        self.inv_mass > 0.0
    }
}

/// One water particle's sums toward one coupled body: `G = sum_b V_b grad W_kb` and
/// `T = sum_b (x_b - c_B) x V_b grad W_kb` over the body's particles `b` in its support,
/// so that the body's motion `(U, W)` gives `sum_b V_b v_b . grad W_kb = U . G + W . T`
/// and a coefficient `c_k` gives the body the impulse `w_b m_k c_k (G, T)`.
#[derive(Clone, Copy, Debug)]
struct Pair {
    k: u32,
    body: u32,
    g: DVec3,
    t: DVec3,
}

/// A coupled body's state within one step's solves.
#[derive(Clone, Copy, Debug, Default)]
struct InSolve {
    /// Its velocity and angular velocity now.
    v: DVec3,
    w: DVec3,
    /// Impulse and angular impulse so far.
    p: DVec3,
    l: DVec3,
    /// `lambda_B`.
    lambda: f64,
    /// Jacobi gain `s_B` (summed while building).
    gain: f64,
    /// The change of velocity and angular velocity of the last answer.
    dv: DVec3,
    dw: DVec3,
}

/// The coupling of one fluid step: the water-body sums and each body's state in the
/// solves. Kept by the fluid from step to step (no allocation once grown).
#[derive(Clone, Debug, Default)]
pub(super) struct Coupling {
    pairs: Vec<Pair>,
    bodies: Vec<InSolve>,
}

impl Coupling {
    /// Whether the step couples any body.
    pub fn is_active(&self) -> bool {
        !self.pairs.is_empty()
    }

    /// Build the sums of each water particle (rows `rows`, water particle `k` is row `k`)
    /// toward the moving bodies of `bodies`, each body's Jacobi relaxation from the water's
    /// DFSPH factors `alpha` and masses `mass`, and add to `bdiv` the change of
    /// `sum_b V_b v_b . grad W_kb` from the placed to the predicted motion. `vb` is a
    /// solid particle's volume, m^3, and `weight` its pressure weight.
    #[allow(clippy::too_many_arguments)]
    pub fn build(
        &mut self,
        rows: &PairList<SolidPair>,
        p: &Particles,
        bodies: &[CoupledBody],
        alpha: &[f64],
        mass: &[f64],
        vb: f64,
        weight: f64,
        bdiv: &mut [f64],
    ) {
        self.pairs.clear();
        self.bodies.clear();
        if !bodies.iter().any(CoupledBody::moves) {
            return;
        }
        self.bodies.extend(bodies.iter().map(|b| InSolve {
            v: b.predicted.0,
            w: b.predicted.1,
            ..InSolve::default()
        }));
        for (k, bd) in bdiv.iter_mut().enumerate() {
            let start = self.pairs.len();
            for q in rows.row(k) {
                let i = q.b as usize;
                let Ok(body) = u32::try_from(p.body[i]) else {
                    continue;
                };
                // A body past the slice's end is not coupled.
                let Some(cb) = bodies.get(body as usize).filter(|b| b.moves()) else {
                    continue;
                };
                let g = q.g * vb;
                let t = (p.position[i] - cb.com).cross(g);
                match self.pairs[start..].iter_mut().find(|e| e.body == body) {
                    Some(e) => {
                        e.g += g;
                        e.t += t;
                    }
                    None => self.pairs.push(Pair {
                        k: k as u32,
                        body,
                        g,
                        t,
                    }),
                }
            }
            for e in &self.pairs[start..] {
                let cb = &bodies[e.body as usize];
                *bd +=
                    e.g.dot(cb.predicted.0 - cb.placed.0) + e.t.dot(cb.predicted.1 - cb.placed.1);
                let s = &mut self.bodies[e.body as usize];
                s.gain += alpha[k]
                    * weight
                    * mass[k]
                    * (e.g.length_squared() * cb.inv_mass + e.t.dot(cb.inv_inertia * e.t));
            }
        }
        for s in &mut self.bodies {
            s.lambda = 1.0 / (1.0 + s.gain);
        }
    }

    /// The bodies' answer to coefficient increments `c` (m^2/s, one per water particle)
    /// that the water has just taken: their impulses grow by `weight m_k c_k (G, T)`, each
    /// body's velocity moves `lambda_B` of the way to the one its impulse gives it, and
    /// `bdiv` follows the bodies' change of velocity.
    pub fn answer(
        &mut self,
        c: &[f64],
        mass: &[f64],
        weight: f64,
        bodies: &[CoupledBody],
        bdiv: &mut [f64],
    ) {
        if !self.is_active() {
            return;
        }
        for e in &self.pairs {
            let k = e.k as usize;
            let s = &mut self.bodies[e.body as usize];
            let j = weight * mass[k] * c[k];
            s.p += e.g * j;
            s.l += e.t * j;
        }
        for (s, b) in self.bodies.iter_mut().zip(bodies) {
            if !b.moves() {
                continue;
            }
            let target_v = b.predicted.0 + s.p * b.inv_mass;
            let target_w = b.predicted.1 + b.inv_inertia * s.l;
            s.dv = (target_v - s.v) * s.lambda;
            s.dw = (target_w - s.w) * s.lambda;
            s.v += s.dv;
            s.w += s.dw;
        }
        for e in &self.pairs {
            let s = &self.bodies[e.body as usize];
            bdiv[e.k as usize] += e.g.dot(s.dv) + e.t.dot(s.dw);
        }
    }

    /// Write each body's impulse over the step into `bodies`.
    pub fn finish(&self, bodies: &mut [CoupledBody]) {
        for (s, b) in self.bodies.iter().zip(bodies.iter_mut()) {
            b.impulse = (s.p, s.l);
        }
    }
}
