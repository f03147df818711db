//! The water: an incompressible SPH fluid solved with Divergence-Free SPH (Bender &
//! Koschier 2015, 2017), bounded by boundary particles (Akinci et al. 2012) of the ground,
//! the container and every solid particle, with Akinci et al. (2013) surface tension and
//! adhesion and the Iwasaki et al. (2010) interfacial tension between water and ice.
//!
//! # Volume form
//! Densities are normalised by the rest density of water `rho_0`, `rho^_i = rho_i / rho_0`,
//! and a water particle has the volume `V_i = m_i / rho_0`. Water melted from snow (a
//! smaller mass per voxel) simply has a smaller volume, so particles of different masses
//! form one consistent fluid and no mass ratio enters the solver's stiffness; a particle
//! that melts inside ice sees the ice as boundary of volume `d^3` on the same lattice and
//! starts at `rho^ <= 1`, so it joins the water without a pressure shock. Boundaries have
//! `V_b = d^3` ([`boundary::boundary_volume`], which explains why not Akinci's eq. 4).
//!
//! - `rho^_i = V_i W(0) + sum_j V_j W_ij + sum_b V_b W_ib` (water `j`, boundary `b`);
//! - DFSPH factor (Bender & Koschier 2017, eq. 8, in volume form):
//!   `alpha_i = 1 / (|sum_j V_j grad W_ij + sum_b V_b grad W_ib|^2 + V_i sum_j V_j |grad W_ij|^2)`;
//! - coefficients `c` change velocities by `dv_i = -sum_j V_j (c_i + c_j) grad W_ij -
//!   sum_b V_b c_i grad W_ib` (Bender & Koschier 2017, eqs. 9 and 12), which conserves
//!   momentum between water particles (`m_i V_j = m_j V_i`); the boundary's share is the
//!   force on the solids (their reaction, Akinci et al. 2012, eq. 11);
//! - divergence solve: `c_i = alpha_i max(D rho^_i/Dt, 0)` until the mean divergence times
//!   `dt` is below `max_divergence_error`;
//! - density solve: `c_i = alpha_i max(rho^*_i - 1, 0) / dt` with the predicted density
//!   `rho^*_i = rho^_i + dt D rho^_i/Dt`, until the mean error is below `max_density_error`.
//!   Both are warm-started with the previous step's coefficients scaled by `dt / dt_prev`,
//!   kept per particle in [`Particles::warm_divergence`] and [`Particles::warm_density`].
//!   The first [`FULL_STEP_ITERATIONS`] updates of each solve are full Jacobi steps, the
//!   later ones relaxed by [`RELAX`].
//!
//! # Non-pressure forces
//! - viscosity, Monaghan (1992, eq. 4.8) in the form of Akinci et al. (2012, eq. 13):
//!   `a_i = 10 nu sum_j V_j (v_ij . x_ij) / (|x_ij|^2 + 0.01 h^2) grad W_ij` with the
//!   physical kinematic viscosity `nu`, and the same with the boundary (`boundary_viscosity`,
//!   wall friction); optional XSPH smoothing (Monaghan 1989, eq. 2.4) for stability;
//! - surface tension, Akinci et al. (2013, eqs. 1–5): cohesion
//!   `-gamma m_i m_j C(r) x^_ij` and curvature `-gamma m_i (n_i - n_j)` with
//!   `n_i = h sum_j V_j grad W_ij`, both scaled by `K_ij = 2 / (rho^_i + rho^_j)`;
//! - adhesion, Akinci et al. (2013, eq. 6): `-beta m_i rho_0 V_b A(r) x^_ib`, with one
//!   `beta` for the solids (`adhesion`) and one for the ground and container (`wall_adhesion`);
//! - interfacial tension, Iwasaki et al. (2010), regularised ([`forces::InterfacialWeight`]):
//!   `f_i = sum_j k_w (x_j - x_i) w_ij + sum_b k_ice (x_b - x_i) w_ib` (ice and snow `b`).
//!
//! Every force between water and a solid particle is applied to the solid with the opposite
//! sign ([`Fluid::solid_force`]), so the bodies feel buoyancy, drag, adhesion and the pull
//! of the meltwater.

pub mod boundary;
mod coupling;
pub mod forces;
mod pairs;

pub use coupling::CoupledBody;

use crate::geometry::Aabb;
use crate::kernels::{CubicSpline, KERNEL_BATCH};
use crate::materials::Phase;
use crate::neighbors::{MAX_RUNS, NeighborList, reserve_growing_by_eighths};
use crate::particles::Particles;
use crate::particles::flags::{JUST_FROZEN, JUST_MELTED};
use crate::scene::{FluidSpec, Scene};
use crate::simd;
use crate::sum::{deterministic_sums, fill_and_sum};
use boundary::{Walls, boundary_volume};
use coupling::Coupling;
use forces::{AdhesionKernel, CohesionKernel, InterfacialWeight};
use glam::{DVec3, Vec3};
use pairs::{Rows3, SolidPair, WaterPair};
use rayon::prelude::*;
use std::time::Instant;

/// Fewer neighbours than this (water and boundary) mark a particle at a free surface or in
/// spray; it takes no part in the divergence solve (Bender & Koschier 2017, section 4.2).
const MIN_NEIGHBORS_FOR_DIVERGENCE: usize = 20;

/// Largest compression per step from gravity alone (see [`Fluid::time_step_limit`]).
pub const GRAVITY_COMPRESSION: f64 = 0.01;

/// Weight of the boundary term of the pressure force: 1 is Akinci et al. (2012, eq. 10),
/// `-m_i V_b rho_0 p_i / rho_i^2 grad W_ib`, i.e. `p_b = 0` in the symmetric SPH pressure
/// force. Pressure mirroring (`p_b = p_i`, weight 2) gives a smoother first-layer pressure
/// but, measured in a resting column, three times the velocity noise at the walls; with
/// weight 1 the first water layer carries about 20 % more pressure than hydrostatics and
/// the second 10 % less, while the pressure gradient above is hydrostatic.
const BOUNDARY_PRESSURE: f64 = 1.0;

/// Weight of the boundary term for solid particles (ice, snow, rigid objects, fixed or
/// not): pressure mirroring (`p_b = p_i`), to which [`Fluid::hydrostatic`] adds the
/// hydrostatic difference between the particles. A body floats on the pressure its
/// particles receive; with weight 1 a smooth pressure field would have to vanish at the
/// solid's face (in a stack of layers the balance of the first one reads
/// `(w - 2) c_1 = c_1 - c_2`, which for a deep layer asks `w = 2`): a lattice sum for an
/// exact hydrostatic field gives a submerged cube 61 % of its buoyancy (it sank), and water
/// standing on a fixed solid sank 0.4 spacings into it. The ground and container keep
/// weight 1 and their confinement.
const SOLID_BOUNDARY_PRESSURE: f64 = 2.0;

/// Distance from the ground and container planes, in spacings, inside which a water
/// particle is put back (a safety net only: the walls' particles hold the water about half a
/// spacing away).
const CONFINE: f64 = 0.5;

/// Relaxation of the Jacobi updates of both solves after their first
/// [`FULL_STEP_ITERATIONS`]. Measured in a resting column: with 1 throughout (Bender &
/// Koschier's choice) the over-shooting updates, which the positive-only pressure cannot
/// take back, leave 1.4 cm/s of velocity noise after 3 s; with 0.5, 0.2 cm/s, at about
/// twice the iterations.
const RELAX: f64 = 0.5;

/// Iterations of each solve that take full Jacobi steps (relaxation 1) before [`RELAX`]:
/// they remove most of a large error (the dam break's collapse), and the under-relaxed
/// ones after them damp what they over-shot. Measured: the reference dam break takes 5.2
/// iterations per step rather than 7.0 with 0.5 throughout, the resting column keeps
/// 0.2 cm/s of noise and the Martin & Moyce front is unchanged (mean error 11.2 %).
const FULL_STEP_ITERATIONS: u32 = 2;

/// A water particle whose kernel-gradient sum over all its neighbours (water, walls,
/// solids) is at least this times `1/h` lies on the free surface: the sum vanishes in a
/// full support and is 1.02/h for a particle of a flat surface layer on the lattice (0 one
/// layer below). Only such wall particles hold a contact line
/// ([`FluidSpec::contact_line_pinning`]).
const CONTACT_LINE_GRADIENT: f64 = 0.5;

/// Pairs per batch of [`Fluid::water_forces`] (a row of about 30 water neighbours is two).
const FORCE_BATCH: usize = 16;

/// Share of the previous step's solver coefficients a step starts from.
const WARM_START: f64 = 0.5;

/// Time constant, s, over which a freshly melted particle's initial overlap with its
/// neighbours ([`Particles::rest_excess`]) is let go: its excess density relaxes as
/// `exp(-t / tau)`, so the water pushes it out at about `excess d / tau` (5 mm/s for a
/// 5 % overlap at d = 1 cm) rather than within one step (3 to 4 m/s measured).
const MELT_RELAXATION_TIME: f64 = 0.1;

/// Fewest iterations of the density solve (Bender & Koschier 2017, algorithm 2).
const MIN_DENSITY_ITERATIONS: u32 = 2;

/// The constants of [`Fluid`] the GPU backend's shaders take ([`Fluid::gpu_constants`]).
#[derive(Clone, Copy, Debug)]
pub struct GpuConstants {
    /// Kernel support `2 d`, m.
    pub h: f64,
    /// Particle spacing, m.
    pub d: f64,
    /// Rest density of water, kg/m^3.
    pub rest_density: f64,
    /// m/s^2.
    pub gravity: DVec3,
    /// Ground height, m.
    pub ground: Option<f64>,
    /// The container, m.
    pub container: Option<Aabb>,
    /// `MIN_NEIGHBORS_FOR_DIVERGENCE`.
    pub min_neighbors: usize,
    /// `FULL_STEP_ITERATIONS`.
    pub full_iterations: u32,
    /// `MIN_DENSITY_ITERATIONS`.
    pub min_density_iterations: u32,
    /// `RELAX`.
    pub relax: f64,
    /// `CONFINE`, in spacings.
    pub confine: f64,
    /// `BOUNDARY_PRESSURE`.
    pub boundary_pressure: f64,
    /// `SOLID_BOUNDARY_PRESSURE`.
    pub solid_boundary_pressure: f64,
    /// `MELT_RELAXATION_TIME`, s.
    pub melt_relaxation_time: f64,
}

/// What the last fluid step did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FluidReport {
    /// Water particles.
    pub particles: usize,
    /// Iterations of the density solve.
    pub density_iterations: u32,
    /// Iterations of the divergence solve.
    pub divergence_iterations: u32,
    /// Mean relative density error of the water after the density solve.
    pub density_error: f64,
    /// Largest water speed after the step, m/s.
    pub max_speed: f64,
}

/// Wall-clock seconds of the fluid's parts, since the start.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FluidTimes {
    /// Gathering neighbours and caching kernel gradients.
    pub neighbors: f64,
    /// Densities and DFSPH factors.
    pub densities: f64,
    /// Non-pressure forces.
    pub forces: f64,
    /// Both pressure solves.
    pub pressure: f64,
    /// Integration and the solid reactions.
    pub integration: f64,
}

/// Candidates kept before their kernels are evaluated, in [`Fluid::gather`]'s scan of
/// the grid.
const GRID_SLOTS: usize = 64;

/// Scratch of [`Fluid::solve`]: each iteration's coefficients and errors.
#[derive(Clone, Debug, Default)]
struct SolveScratch {
    c: Vec<f64>,
}

/// `sum_q f(q)` over a row with four running sums, so that consecutive terms do not wait
/// on each other's addition (a single sum makes the solver's passes latency-bound: one
/// floating-point add, 4 cycles, per pair). For vector (`DVec3`) and scalar terms.
#[inline(always)]
fn sum4<T, S>(row: &[T], f: impl Fn(&T) -> S) -> S
where
    S: Copy + Default + std::ops::Add<Output = S>,
{
    let mut acc = [S::default(); 4];
    let mut chunks = row.chunks_exact(4);
    for c in &mut chunks {
        for (a, q) in acc.iter_mut().zip(c) {
            *a = *a + f(q);
        }
    }
    for (a, q) in acc.iter_mut().zip(chunks.remainder()) {
        *a = *a + f(q);
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3])
}

/// Per-step arrays of [`Fluid::step`], kept from step to step.
#[derive(Clone, Debug, Default)]
struct StepBuffers {
    /// The velocities being solved for.
    v: Vec<DVec3>,
    /// Whether each water particle takes part in the divergence solve.
    ok: Vec<bool>,
    /// Accumulated coefficients of the divergence and density solves.
    div_c: Vec<f64>,
    den_c: Vec<f64>,
    /// Skin-friction force and boundary share.
    shear: Vec<(DVec3, f64)>,
    /// XSPH-smoothed velocities, in a step with solid neighbours (see [`Fluid::step`]).
    xsph: Vec<DVec3>,
}

/// The water solver and its per-step data.
#[derive(Clone, Debug)]
pub struct Fluid {
    /// The `[fluid]` parameters.
    pub spec: FluidSpec,
    kernel: CubicSpline,
    cohesion: CohesionKernel,
    adhesion: AdhesionKernel,
    interfacial: InterfacialWeight,
    spacing: f64,
    rest_density: f64,
    gravity: DVec3,
    ground: Option<f64>,
    container: Option<Aabb>,
    walls: Walls,
    /// Water particles this step (local index `k` -> particle index).
    water: Vec<u32>,
    /// Particle index -> local water index, `u32::MAX` for solids.
    local: Vec<u32>,
    /// Each water particle's neighbours: `a`, water (local indices) with `V_j grad W_kj`;
    /// `b`, solids (particle indices) with `grad W_kb` (times nothing: `V_b = d^3`); `c`,
    /// walls, the offsets `x_k - x_b` (single precision: within the support, their
    /// rounding is a relative 6e-8).
    rows: Rows3<WaterPair, SolidPair, Vec3>,
    x: Vec<DVec3>,
    v: Vec<DVec3>,
    vol: Vec<f64>,
    mass: Vec<f64>,
    rho: Vec<f64>,
    alpha: Vec<f64>,
    /// `sum_b V_b grad W_kb` over all boundary neighbours.
    bgrad: Vec<DVec3>,
    /// `sum_b w_b V_b grad W_kb`, with each boundary particle's pressure weight `w_b`
    /// ([`BOUNDARY_PRESSURE`] for walls, [`SOLID_BOUNDARY_PRESSURE`] for solids).
    bgrad_p: Vec<DVec3>,
    /// `sum_b V_b v_b . grad W_kb`.
    bdiv: Vec<f64>,
    /// `sum_j V_j grad W_kj` over the water neighbours (`-1/h` times the Akinci et al.
    /// 2013 surface normal), 1/m, in single precision (it only shapes surface tension).
    wgrad: Vec<Vec3>,
    /// The previous step's pressure of each water particle as a coefficient of this step,
    /// `dt p_k / rho_0`, m^2/s (for the solids' hydrostatic correction, [`Fluid::hydrostatic`]);
    /// empty in a step without solid neighbours.
    c_prev: Vec<f64>,
    /// Each water particle's [`Particles::rest_excess`] this step; empty when all are zero.
    excess: Vec<f64>,
    /// Each water particle's liquid fraction `beta` this step; empty when all are 1 (no
    /// water is freezing). Only the liquid fraction adheres to solids and walls: the
    /// adhesion of water that is freezing shrinks with what is left of its liquid, so it
    /// is gone by the time the particle joins the ice (at full strength toward ice it
    /// squeezed the last of the liquid out from between ice particles at 0.07 m/s).
    liquid: Vec<f64>,
    /// Scratch of the solves.
    work: SolveScratch,
    /// The moving bodies' part in the solves ([`Fluid::step_coupled`]).
    coupling: Coupling,
    /// Scratch of the solids' reactions: solids with water within the support.
    touched: Vec<bool>,
    /// Buffers of one step, kept so that a step allocates nothing once they have grown.
    buf: StepBuffers,
    /// Step length of the previous fluid step, s (warm starts scale by `dt / dt_prev`).
    pub dt_prev: f64,
    /// Largest non-pressure acceleration of a water particle in the last step, m/s^2.
    pub max_acceleration: f64,
    /// Force of the water on each particle (non-zero on solids only), N, from the last step;
    /// empty (all zero) when no solid particle had water within the kernel's support.
    pub solid_force: Vec<DVec3>,
    /// Whether any water particle has a solid neighbour this step. Without one the
    /// boundary's pressure sum is the walls' alone, `bgrad_p == bgrad` bit for bit
    /// ([`BOUNDARY_PRESSURE`] is 1), and nothing needs the solids' reactions: `bgrad_p`,
    /// the friction shares and [`Fluid::solid_force`] stay empty (72 bytes a water
    /// particle in a water scene).
    solid_pairs: bool,
    /// Force of the water on the ground and container walls in the last step (their
    /// particles' share of the pressure solve plus the contact of the confinement), N: the
    /// load a scale under the container would show, less the container's weight.
    pub wall_force: DVec3,
    /// The last step's report.
    pub last: FluidReport,
    /// Time spent, s.
    pub times: FluidTimes,
}

impl Fluid {
    /// The fluid of a scene.
    pub fn new(scene: &Scene) -> Fluid {
        let s = &scene.file.simulation;
        let d = s.particle_spacing;
        let ground = scene.file.ground.as_ref().map(|g| g.height);
        let container = scene.file.container.as_ref().map(|c| Aabb {
            min: DVec3::from_array(c.min),
            max: DVec3::from_array(c.max),
        });
        let walls = Walls::new(ground, container, d);
        let h = 2.0 * d;
        Fluid {
            spec: scene.file.fluid.clone(),
            kernel: CubicSpline::new(h),
            cohesion: CohesionKernel::new(h),
            adhesion: AdhesionKernel::new(h),
            interfacial: InterfacialWeight::new(h, d),
            spacing: d,
            rest_density: scene.materials.water.density,
            gravity: DVec3::from_array(s.gravity),
            ground,
            container,
            walls,
            water: Vec::new(),
            local: Vec::new(),
            rows: Rows3::default(),
            x: Vec::new(),
            v: Vec::new(),
            vol: Vec::new(),
            mass: Vec::new(),
            rho: Vec::new(),
            alpha: Vec::new(),
            bgrad: Vec::new(),
            bgrad_p: Vec::new(),
            c_prev: Vec::new(),
            excess: Vec::new(),
            liquid: Vec::new(),
            work: SolveScratch::default(),
            coupling: Coupling::default(),
            buf: StepBuffers::default(),
            touched: Vec::new(),
            bdiv: Vec::new(),
            wgrad: Vec::new(),
            dt_prev: 0.0,
            max_acceleration: 0.0,
            solid_force: Vec::new(),
            solid_pairs: false,
            wall_force: DVec3::ZERO,
            last: FluidReport::default(),
            times: FluidTimes::default(),
        }
    }

    /// Pressure of water particle `i` from the last density solve, Pa: the solve's
    /// coefficient is `c_i = dt p_i / rho_0` (its velocity change `-dt sum_j V_j (p_i +
    /// p_j) / rho_0 grad W_ij` is the SPH pressure acceleration). Zero for solids.
    pub fn pressure(&self, p: &Particles, i: usize) -> f64 {
        if self.dt_prev > 0.0 {
            self.rest_density * p.warm_density[i] / self.dt_prev
        } else {
            0.0
        }
    }

    /// The ground and container walls.
    pub fn walls(&self) -> &Walls {
        &self.walls
    }

    /// Kernel support of the water, m (`2 d`).
    pub fn support(&self) -> f64 {
        self.kernel.support()
    }

    /// The largest step the water allows, s: the CFL condition `dt max|v| <= cfl_factor d`
    /// (over water particles) joined with the gravity-compression limit.
    pub fn time_step_limit(&self, p: &Particles) -> f64 {
        let vmax = (0..p.len())
            .into_par_iter()
            .filter(|&i| p.phase[i] == Phase::Water)
            .map(|i| p.velocity[i].length())
            .reduce(|| 0.0, f64::max);
        self.time_step_limit_at(vmax)
    }

    /// [`Fluid::time_step_limit`] for the fastest water particle's speed `vmax`, m/s (the
    /// rule both backends use).
    pub fn time_step_limit_at(&self, vmax: f64) -> f64 {
        let cfl = if vmax > 0.0 {
            self.spec.cfl_factor * self.spacing / vmax
        } else {
            f64::INFINITY
        };
        cfl.min(self.gravity_limit())
    }

    /// Gravity compresses the water by about `|g| dt^2 / d` per step before the pressure
    /// solve corrects it; keeping that below [`GRAVITY_COMPRESSION`] keeps the Jacobi
    /// iterations of the density solve in their convergent range: `dt <= sqrt(c d / |g|)`.
    /// The same holds for the other forces: `a` is the largest of gravity, the last step's
    /// largest non-pressure acceleration of any water particle and 9.81 m/s^2 (so that a
    /// first step in zero gravity, before any force is known, is not unbounded).
    pub fn gravity_limit(&self) -> f64 {
        let a = self.gravity.length().max(self.max_acceleration).max(9.81);
        (GRAVITY_COMPRESSION * self.spacing / a).sqrt()
    }

    /// Share of the previous step's coefficients the solves of a step of `dt` start from:
    /// half of them (as Bender & Koschier's reference implementation does), scaled to
    /// this step's length, never enlarged; none in a first step.
    pub fn warm_ratio(&self, dt: f64) -> f64 {
        if self.dt_prev > 0.0 {
            WARM_START * (dt / self.dt_prev).min(1.0)
        } else {
            0.0
        }
    }

    /// The constants of the water's step that the GPU backend's shaders take
    /// ([`crate::gpu`]), from the one place they are defined.
    pub fn gpu_constants(&self) -> GpuConstants {
        GpuConstants {
            h: self.kernel.support(),
            d: self.spacing,
            rest_density: self.rest_density,
            gravity: self.gravity,
            ground: self.ground,
            container: self.container,
            min_neighbors: MIN_NEIGHBORS_FOR_DIVERGENCE,
            full_iterations: FULL_STEP_ITERATIONS,
            min_density_iterations: MIN_DENSITY_ITERATIONS,
            relax: RELAX,
            confine: CONFINE,
            boundary_pressure: BOUNDARY_PRESSURE,
            solid_boundary_pressure: SOLID_BOUNDARY_PRESSURE,
            melt_relaxation_time: MELT_RELAXATION_TIME,
        }
    }

    /// The factor `dt / dt_prev` (0 in a first step) that turns the previous step's
    /// coefficients into this step's `c_prev` ([`Fluid::hydrostatic`]).
    pub fn previous_pressure_scale(&self, dt: f64) -> f64 {
        if self.dt_prev > 0.0 {
            dt / self.dt_prev
        } else {
            0.0
        }
    }

    /// Gather this step's water, solid and wall neighbours and cache the kernel gradients.
    /// `nl.within` must hold every pair within at least the kernel support; or `nl` has
    /// no rows ([`NeighborList::has_rows`]) and its grid was sorted from the current
    /// positions.
    fn gather(&mut self, p: &Particles, nl: &NeighborList) {
        let h = self.kernel.support();
        let h2 = h * h;
        let w = self.kernel;
        self.water.clear();
        self.water
            .extend((0..p.len() as u32).filter(|&i| p.phase[i as usize] == Phase::Water));
        self.local.clear();
        self.local.resize(p.len(), u32::MAX);
        for (k, &i) in self.water.iter().enumerate() {
            self.local[i as usize] = k as u32;
        }
        let rho0 = self.rest_density;
        self.vol.clear();
        self.vol
            .extend(self.water.iter().map(|&i| p.mass[i as usize] / rho0));
        self.mass.clear();
        self.mass
            .extend(self.water.iter().map(|&i| p.mass[i as usize]));
        self.x.clear();
        self.x
            .extend(self.water.iter().map(|&i| p.position[i as usize]));
        self.v.clear();
        self.v
            .extend(self.water.iter().map(|&i| p.velocity[i as usize]));
        self.liquid.clear();
        if self.water.iter().any(|&i| p.beta[i as usize] < 1.0) {
            self.liquid
                .extend(self.water.iter().map(|&i| p.beta[i as usize]));
        }

        let (local, vol, walls) = (&self.local, &self.vol, &self.walls);
        let x = &self.x;
        let water = &self.water;
        // A batch of pairs within the support (offsets, squared distances, neighbours):
        // their kernels together (vectorised, [`CubicSpline::w_grad_batch`]), then the
        // rows. Slots from `m` on are computed and not used. Returns the batch's share of
        // the density, `sum_j V_j W_kj` over its water neighbours.
        let flush = |m: usize,
                     off: &[DVec3; KERNEL_BATCH],
                     r2: &[f64; KERNEL_BATCH],
                     near: &[u32; KERNEL_BATCH],
                     fr: &mut Vec<WaterPair>,
                     sr: &mut Vec<SolidPair>| {
            let (mut wv, mut sv) = ([0.0; KERNEL_BATCH], [0.0; KERNEL_BATCH]);
            // The square roots and divisions of the batch, on the path of [`simd::dispatch`].
            simd::dispatch(
                #[inline(always)]
                || w.w_grad_batch(r2, &mut wv, &mut sv),
            );
            reserve_growing_by_eighths(fr, m);
            reserve_growing_by_eighths(sr, m);
            let mut rho = 0.0;
            for e in 0..m {
                let j = near[e];
                let (wk, g) = (wv[e], off[e] * sv[e]);
                let l = local[j as usize];
                if l != u32::MAX {
                    let vj = vol[l as usize];
                    fr.push(WaterPair::new(l, sv[e] * vj));
                    rho += vj * wk;
                } else {
                    sr.push(SolidPair {
                        b: j,
                        w: wk as f32,
                        g,
                    });
                }
            }
            rho
        };
        if nl.has_rows() {
            self.rows.build(water.len(), |k, fr, sr, wr| {
                let (xi, i) = (x[k], water[k] as usize);
                let row = nl.within(i);
                let mut rho = 0.0;
                for batch in row.chunks(KERNEL_BATCH) {
                    let mut off = [DVec3::ZERO; KERNEL_BATCH];
                    let mut r2 = [0.0; KERNEL_BATCH];
                    let mut near = [0u32; KERNEL_BATCH];
                    let mut m = 0;
                    for &j in batch {
                        let r = xi - p.position[j as usize];
                        let d2 = r.length_squared();
                        (off[m], r2[m], near[m]) = (r, d2, j);
                        m += usize::from(d2 < h2);
                    }
                    rho += flush(m, &off, &r2, &near, fr, sr);
                }
                walls.for_each_near(xi, h, |r| wr.push(r.as_vec3()));
                rho
            });
        } else {
            // No rows (the list is rebuilt at every step and nothing else reads it): the
            // pairs straight from the grid's candidates, which are the current positions.
            // They come in the grid's order, as the rows would hold them, so the pairs are
            // the very ones the rows give.
            let grid = nl.grid();
            let (ids, pts) = (grid.sorted_indices(), grid.sorted_points());
            debug_assert_eq!(nl.len(), p.len());
            self.rows.build(water.len(), |k, fr, sr, wr| {
                let (xi, i) = (x[k], water[k]);
                let mut rho = 0.0;
                let mut runs = [(0, 0); MAX_RUNS];
                let nruns = grid.candidate_runs(xi, &mut runs);
                // Candidates within the support, by their place in the grid's order
                // (branch-free: every one is written, and kept if it belongs), then in
                // batches their offsets and kernels.
                let mut slot = [0u32; GRID_SLOTS];
                let mut m = 0;
                let mut drain = |m: usize, slot: &[u32; GRID_SLOTS]| {
                    let mut rho = 0.0;
                    for chunk in slot[..m].chunks(KERNEL_BATCH) {
                        let mut off = [DVec3::ZERO; KERNEL_BATCH];
                        let mut r2 = [0.0; KERNEL_BATCH];
                        let mut near = [0u32; KERNEL_BATCH];
                        for (e, &t) in chunk.iter().enumerate() {
                            let t = t as usize;
                            off[e] = xi - pts[t];
                            r2[e] = off[e].length_squared();
                            near[e] = ids[t];
                        }
                        rho += flush(chunk.len(), &off, &r2, &near, fr, sr);
                    }
                    rho
                };
                for &(s, e) in &runs[..nruns] {
                    let mut t = s;
                    while t < e {
                        if m + (e - t) as usize > GRID_SLOTS {
                            rho += drain(m, &slot);
                            m = 0;
                        }
                        let stop = e.min(t + GRID_SLOTS as u32);
                        for u in t..stop {
                            let q = pts[u as usize];
                            slot[m] = u;
                            m +=
                                usize::from((q.distance_squared(xi) < h2) & (ids[u as usize] != i));
                        }
                        t = stop;
                    }
                }
                rho += drain(m, &slot);
                walls.for_each_near(xi, h, |r| wr.push(r.as_vec3()));
                rho
            });
        }
        self.solid_pairs = !self.rows.b.is_empty();
    }

    /// Densities `rho^`, DFSPH factors `alpha` and the boundary sums of each water particle.
    fn densities(&mut self, p: &Particles) {
        let w = self.kernel;
        let vb = boundary_volume(self.spacing);
        let n = self.water.len();
        let eps = 1e-9 / (self.spacing * self.spacing);
        let mut cols = (
            std::mem::take(&mut self.rho),
            std::mem::take(&mut self.alpha),
            std::mem::take(&mut self.bgrad),
            std::mem::take(&mut self.bgrad_p),
            std::mem::take(&mut self.bdiv),
            std::mem::take(&mut self.wgrad),
        );
        cols.0.resize(n, 0.0);
        cols.1.resize(n, 0.0);
        cols.2.resize(n, DVec3::ZERO);
        if self.solid_pairs {
            cols.3.resize(n, DVec3::ZERO);
        } else {
            cols.3 = Vec::new();
        }
        cols.4.resize(n, 0.0);
        cols.5.resize(n, Vec3::ZERO);
        // Inlined into both paths of [`simd::dispatch`].
        let row = {
            #[inline(always)]
            |k: usize| {
                let mut rho = self.vol[k] * w.w(0.0) + self.rows.sum(k);
                let mut g = DVec3::ZERO;
                let mut s2 = 0.0;
                let xk = self.x[k];
                for q in self.rows.a.row(k) {
                    let j = q.j as usize;
                    let gv = q.grad(xk, &self.x);
                    g += gv;
                    s2 += gv.length_squared() / self.vol[j];
                }
                let mut bg = DVec3::ZERO;
                let mut bgp = DVec3::ZERO;
                let mut bd = 0.0;
                let mut sb2 = 0.0;
                for q in self.rows.b.row(k) {
                    let b = q.b as usize;
                    rho += vb * f64::from(q.w);
                    let gv = q.g * vb;
                    bg += gv;
                    bgp += gv * SOLID_BOUNDARY_PRESSURE;
                    sb2 += gv.length_squared() / vb;
                    bd += p.velocity[b].dot(gv);
                }
                for r in self.rows.c.row(k) {
                    let r = r.as_dvec3();
                    let (wr, gr) = w.w_grad(r);
                    rho += vb * wr;
                    let gv = gr * vb;
                    bg += gv;
                    bgp += gv * BOUNDARY_PRESSURE;
                    sb2 += gv.length_squared() / vb;
                }
                // The diagonal of the solve is `(g + bg) . (g + sum_b w_b V_b grad W) +
                // V_k s2` for boundary weights `w_b`; its cross term can be negative next
                // to a wall, which would make `alpha` overshoot, so only its positive part
                // is kept.
                let gt = g + bg;
                let cross = gt.dot(bgp - bg);
                // The boundary's own `|grad W|^2` sum is added too (as if it could move): it
                // changes nothing in the bulk, where the water's sum dominates, but keeps
                // `alpha` bounded for a lone particle among solids, whose gradient sum can
                // nearly cancel (a melted voxel in a notch of ice).
                let denom = gt.length_squared() + cross.max(0.0) + self.vol[k] * (s2 + sb2);
                let alpha = if denom > eps { 1.0 / denom } else { 0.0 };
                (rho, alpha, bg, bgp, bd, g.as_vec3())
            }
        };
        if self.solid_pairs {
            (
                cols.0.par_iter_mut(),
                cols.1.par_iter_mut(),
                cols.2.par_iter_mut(),
                cols.3.par_iter_mut(),
                cols.4.par_iter_mut(),
                cols.5.par_iter_mut(),
            )
                .into_par_iter()
                .enumerate()
                .for_each(|(k, out)| {
                    (*out.0, *out.1, *out.2, *out.3, *out.4, *out.5) = simd::dispatch(
                        #[inline(always)]
                        || row(k),
                    );
                });
        } else {
            (
                cols.0.par_iter_mut(),
                cols.1.par_iter_mut(),
                cols.2.par_iter_mut(),
                cols.4.par_iter_mut(),
                cols.5.par_iter_mut(),
            )
                .into_par_iter()
                .enumerate()
                .for_each(|(k, out)| {
                    let (rho, alpha, bg, _, bd, g) = simd::dispatch(
                        #[inline(always)]
                        || row(k),
                    );
                    (*out.0, *out.1, *out.2, *out.3, *out.4) = (rho, alpha, bg, bd, g);
                });
        }
        (
            self.rho,
            self.alpha,
            self.bgrad,
            self.bgrad_p,
            self.bdiv,
            self.wgrad,
        ) = cols;
    }

    /// `D rho^_k / Dt = sum_j V_j (v_k - v_j) . grad W_kj + sum_b V_b (v_k - v_b) . grad W_kb`.
    #[inline(always)]
    fn divergence(&self, k: usize, v: &[DVec3], bdiv: &[f64]) -> f64 {
        // Slices of one length, so that one bounds check per pair covers both.
        let n = self.x.len();
        let (v, x) = (&v[..n], &self.x[..n]);
        let (vk, xk) = (v[k], x[k]);
        // `(v_k - v_j) . V_j grad W_kj = F_kj (v_k - v_j) . (x_k - x_j)`: scalar sums,
        // which leave the registers free that vector sums spilled.
        let s = sum4(self.rows.a.row(k), |q| {
            let j = q.j as usize;
            (vk - v[j]).dot(xk - x[j]) * q.factor()
        });
        vk.dot(self.bgrad[k]) - bdiv[k] + s
    }

    /// Apply coefficients `c`, in place (the change of `v_k` depends on `c` alone):
    /// `dv_k = -sum_j V_j (c_k + c_j) grad W_kj - c_k sum_b V_b grad W_kb`.
    fn apply(&self, v: &mut [DVec3], c: &[f64]) {
        v.par_iter_mut().enumerate().for_each(|(k, vk)| {
            *vk -= simd::dispatch(
                #[inline(always)]
                || self.apply_row(k, c),
            )
        });
    }

    /// The change of `v_k` in [`Fluid::apply`], negated (inlined into both paths of
    /// [`simd::dispatch`]).
    #[inline(always)]
    fn apply_row(&self, k: usize, c: &[f64]) -> DVec3 {
        // Slices of one length, so that one bounds check per pair covers both.
        let n = self.x.len();
        let (c, x) = (&c[..n], &self.x[..n]);
        let (ck, xk) = (c[k], x[k]);
        let s = sum4(self.rows.a.row(k), |q| {
            q.grad(xk, x) * (ck + c[q.j as usize])
        });
        let bgrad_p = if self.solid_pairs {
            self.bgrad_p[k]
        } else {
            self.bgrad[k]
        };
        bgrad_p * ck + s
    }

    /// The Jacobi iteration shared by both solves. `coef(k, div_k, relaxation)` returns particle `k`'s
    /// coefficient increment and error. `total` holds the warm start on entry and the
    /// accumulated coefficients on return; `work` is scratch. Returns the iterations and
    /// the final mean error.
    #[allow(clippy::too_many_arguments)]
    fn solve(
        &self,
        work: &mut SolveScratch,
        v: &mut [DVec3],
        total: &mut [f64],
        coef: impl Fn(usize, f64, f64) -> (f64, f64) + Sync,
        tolerance: f64,
        min_iterations: u32,
        bodies: (&mut Coupling, &[CoupledBody], &mut [f64]),
    ) -> (u32, f64) {
        let (coupling, coupled, bdiv) = bodies;
        let n = v.len();
        if total.iter().any(|&c| c != 0.0) {
            self.apply(v, total);
            coupling.answer(total, &self.mass, SOLID_BOUNDARY_PRESSURE, coupled, bdiv);
        }
        let c = &mut work.c;
        c.clear();
        c.resize(n, 0.0);
        let mut iters = 0;
        loop {
            let relax = if iters < FULL_STEP_ITERATIONS {
                1.0
            } else {
                RELAX
            };
            let mean = self.coefficients(v, c, &coef, relax, bdiv);
            if (mean <= tolerance && iters >= min_iterations) || iters >= self.spec.max_iterations {
                return (iters, mean);
            }
            self.apply(v, c);
            coupling.answer(c, &self.mass, SOLID_BOUNDARY_PRESSURE, coupled, bdiv);
            total
                .par_iter_mut()
                .zip(c.par_iter())
                .for_each(|(t, ci)| *t += ci);
            iters += 1;
        }
    }

    /// The divergence pass of a Jacobi iteration: each particle's coefficient increment
    /// from `coef(k, div_k, relaxation)` into `c`; returns the mean of the errors it gives.
    fn coefficients(
        &self,
        v: &[DVec3],
        c: &mut [f64],
        coef: &(impl Fn(usize, f64, f64) -> (f64, f64) + Sync),
        relax: f64,
        bdiv: &[f64],
    ) -> f64 {
        let n = c.len();
        fill_and_sum(c, |k| {
            simd::dispatch(
                #[inline(always)]
                || coef(k, self.divergence(k, v, bdiv), relax),
            )
        }) / n.max(1) as f64
    }

    /// The density solve's coefficient increment and error of water particle `k` from its
    /// `D rho^_k / Dt`: `c = relax alpha_k max(rho^*_k - 1, 0) / dt` with the predicted
    /// density `rho^*_k = rho^_k + dt D rho^_k/Dt` less the particle's melting excess.
    #[inline]
    fn density_coefficient(&self, k: usize, div: f64, relax: f64, dt: f64) -> (f64, f64) {
        let excess = self.excess.get(k).copied().unwrap_or(0.0);
        let err = (self.rho[k] + dt * div - 1.0 - excess).max(0.0);
        (relax * self.alpha[k] * err / dt, err)
    }

    /// One Jacobi iteration of the density solve (a divergence pass and an apply pass,
    /// relaxed by [`RELAX`]) on the pairs and factors of the last [`Fluid::step`], changing
    /// `v` (one velocity per water particle, in the fluid's order: [`Fluid::water_velocities`]);
    /// returns the mean density error before the update. `scratch` (the coefficients) is
    /// reused. For benchmarking the solver's inner loop: [`Fluid::step`] runs these within
    /// its solves.
    pub fn density_iteration(&self, v: &mut [DVec3], dt: f64, scratch: &mut Vec<f64>) -> f64 {
        let n = self.water.len();
        assert_eq!(v.len(), n, "one velocity per water particle");
        let c = scratch;
        c.resize(n, 0.0);
        let coef = |k: usize, div: f64, relax: f64| self.density_coefficient(k, div, relax, dt);
        let mean = self.coefficients(v, c, &coef, RELAX, &self.bdiv);
        self.apply(v, c);
        mean
    }

    /// The velocities of the water particles that the last [`Fluid::step`]'s forces saw
    /// (after its divergence solve), in the fluid's order (see
    /// [`Fluid::density_iteration`]), m/s; in a step without solid neighbours and with
    /// XSPH, those after the forces, before XSPH (its buffer is this one then).
    pub fn water_velocities(&self) -> &[DVec3] {
        &self.v
    }

    /// XSPH velocity smoothing (Monaghan 1989) of `v` into `out`: `v_k + eps sum_j 2 V_j W_kj
    /// / (rho_k + rho_j) (v_j - v_k)` with `eps` = [`FluidSpec::xsph`]. The kernel values
    /// are recomputed from the distances (the pairs keep none, [`WaterPair`]).
    fn smooth_velocities(&self, v: &[DVec3], out: &mut Vec<DVec3>) {
        let eps = self.spec.xsph;
        let w = self.kernel;
        out.clear();
        out.par_extend(v.par_iter().enumerate().map(|(k, &vk)| {
            simd::dispatch(
                #[inline(always)]
                || {
                    let (xk, rhok) = (self.x[k], self.rho[k]);
                    let mut dv = DVec3::ZERO;
                    // In batches, as in [`Fluid::water_forces`]: the distances, then the square
                    // roots, kernels and divisions in a loop the compiler vectorises, then the sums.
                    let mut r2 = [0.0f32; FORCE_BATCH];
                    let mut c = [0.0; FORCE_BATCH];
                    for batch in self.rows.a.row(k).chunks(FORCE_BATCH) {
                        for (e, q) in batch.iter().enumerate() {
                            let j = q.j as usize;
                            r2[e] = (xk - self.x[j]).length_squared() as f32;
                            c[e] = self.vol[j] / (rhok + self.rho[j]);
                        }
                        let mut wk = [0.0f32; FORCE_BATCH];
                        for e in 0..FORCE_BATCH {
                            wk[e] = w.w_inside_f32(r2[e]);
                        }
                        for e in 0..FORCE_BATCH {
                            c[e] *= 2.0 * f64::from(wk[e]);
                        }
                        for (e, q) in batch.iter().enumerate() {
                            dv += (v[q.j as usize] - vk) * c[e];
                        }
                    }
                    vk + eps * dv
                },
            )
        }));
    }

    /// Apply the non-pressure accelerations of the water over `dt` to `v` (the velocities
    /// the forces see, [`Fluid::v`], on entry): gravity, viscosity, wall friction, surface
    /// tension, adhesion and interfacial tension. Returns the largest acceleration, m/s^2,
    /// and fills, per water particle, its skin-friction force (N) and boundary share
    /// `sum_b V_b W_kb`, for the reaction on the solids.
    fn accelerate(
        &self,
        p: &Particles,
        dt: f64,
        v: &mut [DVec3],
        shear_out: &mut Vec<(DVec3, f64)>,
    ) -> f64 {
        let w = self.kernel;
        let cf = self.spec.wall_friction;
        let d = self.spacing;
        let h = w.support();
        let reg = 0.01 * h * h;
        let nu = self.spec.viscosity;
        let nub = self.spec.boundary_viscosity;
        let gamma = self.spec.surface_tension;
        let beta = self.spec.adhesion;
        let beta_wall = self.spec.wall_adhesion;
        let pin = self.spec.contact_line_pinning;
        let (kw, kice) = (
            self.spec.interfacial_tension_water,
            self.spec.interfacial_tension_ice,
        );
        let vb = boundary_volume(self.spacing);
        let rho0 = self.rest_density;
        let n = self.water.len();
        debug_assert_eq!(v.len(), n);
        // Inlined into both paths of [`simd::dispatch`].
        let step = {
            #[inline(always)]
            |k: usize, v_k: &mut DVec3| {
                let (xk, vk, mk) = (self.x[k], self.v[k], self.mass[k]);
                let lk = self.liquid_fraction(k);
                let (visc, mut f) = self.water_forces(k, reg, gamma, kw);
                let mut fric = DVec3::ZERO;
                let (mut wsum, mut wvel) = (0.0, DVec3::ZERO);
                for q in self.rows.b.row(k) {
                    let b = q.b as usize;
                    let r = xk - p.position[b];
                    let r2 = r.length_squared();
                    let wb = vb * f64::from(q.w);
                    wsum += wb;
                    wvel += p.velocity[b] * wb;
                    fric += q.g * (vb * (vk - p.velocity[b]).dot(r) / (r2 + reg));
                    f += self.boundary_pull(r, r2, mk, lk * beta, vb, rho0);
                    if kice != 0.0 && p.phase[b].melts() {
                        f -= r * (lk * kice * self.interfacial.w(r2));
                    }
                    f -= q.g * (mk * vb * self.hydrostatic(p, k, b) / dt);
                }
                for r in self.rows.c.row(k) {
                    let r = r.as_dvec3();
                    let r2 = r.length_squared();
                    let (wr, gr) = w.w_grad(r);
                    wsum += vb * wr;
                    fric += gr * (vb * vk.dot(r) / (r2 + reg));
                    f += self.boundary_pull(r, r2, mk, lk * beta_wall, vb, rho0);
                }
                // Skin friction of the unresolved (turbulent) boundary layer: the wall shear
                // stress tau = rho c_f |v_t| v_t / 2 (Dressler 1952's bed resistance) acts on
                // the wall area ~ d^2 of a first-layer particle, whose boundary share is
                // about 1/2: a = -c_f |v_t| v_t (sum_b V_b W_kb) / d. Limited so that it
                // never reverses the tangential velocity within a step.
                let mut shear = DVec3::ZERO;
                if cf > 0.0 && wsum > 0.0 {
                    let n = -self.bgrad[k].normalize_or_zero();
                    let vr = vk - wvel / wsum;
                    let vt = vr - n * vr.dot(n);
                    let f_t = (dt * cf * vt.length() * wsum / d).min(1.0);
                    shear = -vt * (f_t / dt);
                }
                let mut a = self.gravity + 10.0 * nu * visc + 10.0 * nub * fric + shear + f / mk;
                // Contact-line pinning (Furmidge 1962): a wall particle on the free surface
                // holds a length `d` of contact line, whose retention force `pin d` takes up to
                // `pin d / m_k` off the tangential velocity along the wall, never reversing it.
                if pin > 0.0
                    && self.rows.c.count(k) > 0
                    && (self.wgrad[k].as_dvec3() + self.bgrad[k]).length() * h
                        >= CONTACT_LINE_GRADIENT
                {
                    let n = -self.bgrad[k].normalize_or_zero();
                    let v_new = vk + dt * a;
                    let vt = v_new - n * v_new.dot(n);
                    let cut = (pin * d / mk * dt).min(vt.length());
                    a -= vt.normalize_or_zero() * (cut / dt);
                }
                *v_k += dt * a;
                (a.length(), (shear * mk, wsum))
            }
        };
        if self.solid_pairs {
            shear_out.clear();
            shear_out.resize(n, (DVec3::ZERO, 0.0));
            v.par_iter_mut()
                .zip(shear_out.par_iter_mut())
                .enumerate()
                .map(|(k, (v_k, shear_k))| {
                    let (a, s) = simd::dispatch(
                        #[inline(always)]
                        || step(k, v_k),
                    );
                    *shear_k = s;
                    a
                })
                .reduce(|| 0.0, f64::max)
        } else {
            // No solid feels the friction: no shares to keep.
            *shear_out = Vec::new();
            v.par_iter_mut()
                .enumerate()
                .map(|(k, v_k)| {
                    simd::dispatch(
                        #[inline(always)]
                        || step(k, v_k).0,
                    )
                })
                .reduce(|| 0.0, f64::max)
        }
    }

    /// The water neighbours' share of water particle `k`'s non-pressure forces: the
    /// viscosity sum `sum_j V_j (v_kj . x_kj) / (|x_kj|^2 + reg) grad W_kj` (1/s) and the
    /// force of surface tension (coefficient `gamma`) and interfacial tension between water
    /// particles (`kw`), N. Akinci et al. (2013, eq. 3) surface normals
    /// `n_k = -h sum_j V_j grad W_kj` are the sums the densities pass kept ([`Fluid::wgrad`]).
    ///
    /// The row is taken in batches of [`FORCE_BATCH`] pairs: first the distances, then,
    /// in a loop without branches that the compiler vectorises, the square roots and the
    /// three divisions of each pair, then the sums. Pair by pair, the divisions and the
    /// square root and the cohesion kernel's unpredictable choice of piece made up most of
    /// the time of this pass.
    #[inline(always)]
    fn water_forces(&self, k: usize, reg: f64, gamma: f64, kw: f64) -> (DVec3, DVec3) {
        let (xk, vk, mk, rhok) = (self.x[k], self.v[k], self.mass[k], self.rho[k]);
        let h = self.kernel.support();
        let nk = self.wgrad[k].as_dvec3();
        let (mut visc, mut f) = (DVec3::ZERO, DVec3::ZERO);
        // Lanes past a batch's end keep values that are harmless to compute with.
        let mut r2 = [0.25 * h * h; FORCE_BATCH];
        let mut rho_sum = [2.0; FORCE_BATCH];
        let mut inv_visc = [0.0; FORCE_BATCH];
        let mut coh = [0.0; FORCE_BATCH];
        let mut kij = [0.0; FORCE_BATCH];
        for batch in self.rows.a.row(k).chunks(FORCE_BATCH) {
            for (e, q) in batch.iter().enumerate() {
                let j = q.j as usize;
                r2[e] = (xk - self.x[j]).length_squared();
                rho_sum[e] = rhok + self.rho[j];
            }
            for e in 0..FORCE_BATCH {
                inv_visc[e] = 1.0 / (r2[e] + reg);
            }
            if gamma != 0.0 {
                for e in 0..FORCE_BATCH {
                    // Coincident particles (r = 0) feel no surface tension from each other.
                    let apart = r2[e] > 0.0;
                    let rl = r2[e].max(1e-24 * h * h).sqrt();
                    coh[e] = self.cohesion.c_over_r(rl);
                    kij[e] = if apart { 2.0 / rho_sum[e] } else { 0.0 };
                }
            }
            for (e, q) in batch.iter().enumerate() {
                let j = q.j as usize;
                let r = xk - self.x[j];
                visc += q.grad_of(r) * ((vk - self.v[j]).dot(r) * inv_visc[e]);
                if gamma != 0.0 {
                    // Cohesion `-gamma m_k m_j C(r) x^_kj` and curvature
                    // `-gamma m_k (n_k - n_j)` with `n = -h wgrad`, times `K_kj`.
                    let cohesion = r * (-gamma * mk * self.mass[j] * coh[e]);
                    let curvature = (nk - self.wgrad[j].as_dvec3()) * (gamma * mk * h);
                    f += (cohesion + curvature) * kij[e];
                }
                if kw != 0.0 {
                    f -= r * (kw * self.interfacial.w(r2[e]));
                }
            }
        }
        (visc, f)
    }

    /// Hydrostatic part `delta_kb` of the mirrored pressure of solid particle `b` seen by
    /// water particle `k`, as a coefficient (`dt p / rho_0`, m^2/s): Adami et al. (2012,
    /// eq. 27) extrapolate the wall pressure `p_b = p_k + rho_0 g . (x_b - x_k)` (a body's
    /// own acceleration neglected), never below zero, with `p_k` from the previous step.
    /// Without it a body receives the pressure at the first water layer rather than at its
    /// face, half a spacing of water too much (mirroring alone floats a cube half a spacing
    /// too high; with it, a lattice sum for an exact hydrostatic field gives 102 % of the
    /// buoyancy).
    #[inline]
    fn hydrostatic(&self, p: &Particles, k: usize, b: usize) -> f64 {
        let dt = self.dt_prev;
        let delta = dt * self.gravity.dot(p.position[b] - self.x[k]);
        delta.max(-self.c_prev[k])
    }

    /// Liquid fraction `beta` of water particle `k` ([`Fluid::liquid`]): 1 unless it is
    /// freezing.
    #[inline(always)]
    fn liquid_fraction(&self, k: usize) -> f64 {
        self.liquid.get(k).copied().unwrap_or(1.0)
    }

    /// Akinci et al. (2013, eq. 6) adhesion of water particle `k` (mass `mk`) to a boundary
    /// particle at offset `r = x_k - x_b`, N.
    #[inline]
    fn boundary_pull(&self, r: DVec3, r2: f64, mk: f64, beta: f64, vb: f64, rho0: f64) -> DVec3 {
        if beta == 0.0 || r2 <= 0.0 {
            return DVec3::ZERO;
        }
        let rl = r2.sqrt();
        r * (-beta * mk * rho0 * vb * self.adhesion.a(rl) / rl)
    }

    /// One fluid step of `dt` seconds: divergence solve, non-pressure forces, density
    /// solve, integration. Moves the water particles, leaves the solids where they are and
    /// fills [`Fluid::solid_force`] with the water's force on each solid particle.
    pub fn step(&mut self, p: &mut Particles, nl: &NeighborList, dt: f64) -> FluidReport {
        self.step_coupled(p, nl, dt, &mut [])
    }

    /// [`Fluid::step`] with the moving rigid bodies `bodies` (indexed as
    /// [`Particles::body`]) strongly coupled to both pressure solves (`fluid/coupling.rs`): their
    /// velocities are unknowns of the solves, starting from their `predicted` motion, and
    /// each body's pressure impulse over the step is written to its `impulse`. The solids
    /// of a moving body keep the other forces of the water in [`Fluid::solid_force`] (its
    /// pressure solves' share is in the impulse). An empty slice, or bodies that do not
    /// move, is [`Fluid::step`].
    pub fn step_coupled(
        &mut self,
        p: &mut Particles,
        nl: &NeighborList,
        dt: f64,
        bodies: &mut [CoupledBody],
    ) -> FluidReport {
        let t0 = Instant::now();
        self.gather(p, nl);
        self.times.neighbors += t0.elapsed().as_secs_f64();
        let n = self.water.len();
        self.solid_force.clear();
        if n == 0 {
            self.last = FluidReport::default();
            return self.last;
        }
        let t0 = Instant::now();
        self.densities(p);
        // Melting hand-over without a pressure shock: a particle that just melted keeps the
        // overlap it has with its neighbours as its own excess density, which decays. So
        // does water next to a particle that just froze: frozen where it stood, the new ice
        // may overlap it (the water's own jostling, to 0.75 spacings), and a boundary
        // pushes it out alone, at twice the speed two water particles part with.
        let decay = (-dt / MELT_RELAXATION_TIME).exp();
        let mut any_excess = false;
        let fresh_ice = p.flags.iter().any(|&f| f & JUST_FROZEN != 0);
        for (k, &i) in self.water.iter().enumerate() {
            let i = i as usize;
            let near_fresh_ice = fresh_ice
                && self
                    .rows
                    .b
                    .row(k)
                    .iter()
                    .any(|q| p.has(q.b as usize, JUST_FROZEN));
            if p.has(i, JUST_MELTED) {
                p.flags[i] &= !JUST_MELTED;
                p.rest_excess[i] = (self.rho[k] - 1.0).max(0.0);
            } else if near_fresh_ice {
                p.rest_excess[i] = (self.rho[k] - 1.0).max(p.rest_excess[i] * decay).max(0.0);
            } else {
                p.rest_excess[i] *= decay;
                if p.rest_excess[i] < 1e-9 {
                    p.rest_excess[i] = 0.0;
                }
            }
            any_excess |= p.rest_excess[i] != 0.0;
        }
        if fresh_ice {
            for f in &mut p.flags {
                *f &= !JUST_FROZEN;
            }
        }
        self.excess.clear();
        if any_excess {
            self.excess
                .extend(self.water.iter().map(|&i| p.rest_excess[i as usize]));
        } else {
            self.excess = Vec::new();
        }
        self.times.densities += t0.elapsed().as_secs_f64();

        let ratio = self.warm_ratio(dt);
        let scale = self.previous_pressure_scale(dt);
        // The previous pressures are only read for the solids' mirrored pressure.
        self.c_prev.clear();
        if self.solid_pairs {
            self.c_prev.extend(self.water.iter().map(|&i| {
                let i = i as usize;
                scale * (p.warm_density[i] + p.warm_divergence[i])
            }));
        } else {
            self.c_prev = Vec::new();
        }
        self.dt_prev = dt;
        let mut buf = std::mem::take(&mut self.buf);
        let StepBuffers {
            v,
            ok,
            div_c,
            den_c,
            shear,
            xsph,
        } = &mut buf;
        v.clone_from(&self.v);

        // Divergence-free solve on the current velocities, warm-started.
        let t0 = Instant::now();
        ok.clear();
        ok.extend((0..n).map(|k| {
            self.rows.a.count(k) + self.rows.b.count(k) + self.rows.c.count(k)
                >= MIN_NEIGHBORS_FOR_DIVERGENCE
        }));
        let warm = |c: &mut Vec<f64>, of: &[f64]| {
            c.clear();
            c.extend(
                self.water.iter().zip(ok.iter()).map(
                    |(&i, &ok)| {
                        if ok { ratio * of[i as usize] } else { 0.0 }
                    },
                ),
            );
        };
        warm(div_c, &p.warm_divergence);
        let mut work = std::mem::take(&mut self.work);
        let mut bdiv = std::mem::take(&mut self.bdiv);
        let mut coupling = std::mem::take(&mut self.coupling);
        coupling.build(
            &self.rows.b,
            p,
            bodies,
            &self.alpha,
            &self.mass,
            boundary_volume(self.spacing),
            SOLID_BOUNDARY_PRESSURE,
            &mut bdiv,
        );
        let ok = &*ok;
        let (div_iters, _) = self.solve(
            &mut work,
            v,
            div_c,
            |k, div, relax| {
                if !ok[k] {
                    return (0.0, 0.0);
                }
                let d = div.max(0.0);
                (relax * self.alpha[k] * d, d * dt)
            },
            self.spec.max_divergence_error,
            0,
            (&mut coupling, bodies, &mut bdiv),
        );
        self.times.pressure += t0.elapsed().as_secs_f64();

        // Non-pressure forces.
        let t0 = Instant::now();
        // `self.v` keeps the velocities the forces saw, for the solids' friction reaction.
        self.v.clone_from(v);
        self.max_acceleration = self.accelerate(p, dt, v, shear);
        if self.spec.xsph > 0.0 {
            // The smoothed velocities go to a buffer of their own; without solid
            // neighbours, `self.v` (which then has no further reader this step) is it.
            let out = if self.solid_pairs {
                &mut *xsph
            } else {
                &mut self.v
            };
            let mut smoothed = std::mem::take(out);
            self.smooth_velocities(v, &mut smoothed);
            std::mem::swap(v, &mut smoothed);
            if self.solid_pairs {
                *xsph = smoothed;
            } else {
                self.v = smoothed;
            }
        }
        self.times.forces += t0.elapsed().as_secs_f64();

        // Density solve on the predicted velocities, warm-started.
        let t0 = Instant::now();
        warm(den_c, &p.warm_density);
        let (den_iters, den_err) = self.solve(
            &mut work,
            v,
            den_c,
            |k, div, relax| self.density_coefficient(k, div, relax, dt),
            self.spec.max_density_error,
            MIN_DENSITY_ITERATIONS,
            (&mut coupling, bodies, &mut bdiv),
        );
        self.work = work;
        self.bdiv = bdiv;
        coupling.finish(bodies);
        self.times.pressure += t0.elapsed().as_secs_f64();

        // Reactions on the solids, integration, confinement.
        let t0 = Instant::now();
        self.solid_reactions(p, nl, (div_c, den_c), shear, dt, bodies);
        self.coupling = coupling;
        let vb = boundary_volume(self.spacing);
        let wall = |k: usize| {
            let g: DVec3 = self
                .rows
                .c
                .row(k)
                .iter()
                .map(|r| self.kernel.grad(r.as_dvec3()))
                .sum();
            g * (BOUNDARY_PRESSURE * self.mass[k] * vb * (div_c[k] + den_c[k]) / dt)
        };
        self.wall_force = DVec3::from_array(deterministic_sums(n, |k| wall(k).to_array()));
        let mut vmax: f64 = 0.0;
        for k in 0..n {
            let i = self.water[k] as usize;
            let mut xn = self.x[k] + dt * v[k];
            let mut vn = v[k];
            self.confine(self.x[k], &mut xn, &mut vn);
            // The momentum the confinement took is the walls' contact force.
            self.wall_force += (v[k] - vn) * (self.mass[k] / dt);
            p.position[i] = xn;
            p.velocity[i] = vn;
            p.warm_divergence[i] = div_c[k];
            p.warm_density[i] = den_c[k];
            vmax = vmax.max(vn.length());
        }
        self.buf = buf;
        self.times.integration += t0.elapsed().as_secs_f64();
        self.last = FluidReport {
            particles: n,
            density_iterations: den_iters,
            divergence_iterations: div_iters,
            density_error: den_err,
            max_speed: vmax,
        };
        self.last
    }

    /// The water's force on each solid particle, N: the boundary share of both pressure
    /// solves, wall friction, adhesion and interfacial tension, each with the sign opposite
    /// to its action on the water. Gathered per solid (in parallel, deterministic).
    fn solid_reactions(
        &mut self,
        p: &Particles,
        nl: &NeighborList,
        (div_c, den_c): (&[f64], &[f64]),
        shear: &[(DVec3, f64)],
        dt: f64,
        bodies: &[CoupledBody],
    ) {
        if !self.solid_pairs {
            // No solid has water within the support: no forces (an empty list).
            self.solid_force = Vec::new();
            self.touched = Vec::new();
            return;
        }
        let mut out = std::mem::take(&mut self.solid_force);
        let mut touched = std::mem::take(&mut self.touched);
        let w = self.kernel;
        let h = w.support();
        let h2 = h * h;
        let reg = 0.01 * h2;
        let vb = boundary_volume(self.spacing);
        let rho0 = self.rest_density;
        let nub = self.spec.boundary_viscosity;
        let beta = self.spec.adhesion;
        let kice = self.spec.interfacial_tension_ice;
        let local = &self.local;
        let me = &*self;
        // Only solids with water within the support feel it: those in the solid pairs.
        touched.clear();
        touched.resize(p.len(), false);
        for q in me.rows.b.items() {
            touched[q.b as usize] = true;
        }
        let seen = &*touched;
        (0..p.len())
            .into_par_iter()
            .map(|b| {
                if !seen[b] {
                    return DVec3::ZERO;
                }
                let xb = p.position[b];
                // A moving coupled body took its solves' share as an impulse.
                let took_impulse = usize::try_from(p.body[b])
                    .ok()
                    .and_then(|body| bodies.get(body))
                    .is_some_and(CoupledBody::moves);
                let w_solve = if took_impulse {
                    0.0
                } else {
                    SOLID_BOUNDARY_PRESSURE
                };
                let mut f = DVec3::ZERO;
                for &i in nl.within(b) {
                    let k = local[i as usize];
                    if k == u32::MAX {
                        continue;
                    }
                    let k = k as usize;
                    let r = me.x[k] - xb;
                    let r2 = r.length_squared();
                    if r2 >= h2 {
                        continue;
                    }
                    let mk = me.mass[k];
                    let g = w.grad(r);
                    // Pressure: the water lost (w_b c_k + delta_kb) m_k V_b grad W_kb / dt
                    // of momentum to b.
                    let c = w_solve * (div_c[k] + den_c[k]) + me.hydrostatic(p, k, b);
                    f += g * (c * mk * vb / dt);
                    // Friction (the viscous term's boundary share, Akinci et al. 2012, eq. 14).
                    let vkb = me.v[k] - p.velocity[b];
                    f -= g * (mk * 10.0 * nub * vb * vkb.dot(r) / (r2 + reg));
                    let lk = me.liquid_fraction(k);
                    f -= me.boundary_pull(r, r2, mk, lk * beta, vb, rho0);
                    let (fs, ws) = shear[k];
                    if ws > 0.0 {
                        f -= fs * (vb * w.w(r2.sqrt()) / ws);
                    }
                    if kice != 0.0 && p.phase[b].melts() {
                        f += r * (lk * kice * me.interfacial.w(r2));
                    }
                }
                f
            })
            .collect_into_vec(&mut out);
        self.solid_force = out;
        self.touched = touched;
    }

    /// Project a position back inside the ground and container (a safety net: their
    /// particles keep the water half a spacing away), removing the velocity into the wall.
    /// The container holds what was inside its footprint (`from`, the position before the
    /// step) below its rim, where its walls are; water outside it or above the rim is left
    /// to the walls' particles (a container's walls have an outside too).
    fn confine(&self, from: DVec3, x: &mut DVec3, v: &mut DVec3) {
        let r = CONFINE * self.spacing;
        if let Some(g) = self.ground
            && x.y < g + r
        {
            x.y = g + r;
            v.y = v.y.max(0.0);
        }
        if let Some(c) = self.container {
            let held =
                |p: DVec3| p.x >= c.min.x && p.x <= c.max.x && p.z >= c.min.z && p.z <= c.max.z;
            if !held(from) || x.y > c.max.y || from.y < c.min.y {
                return;
            }
            for a in 0..3 {
                if x[a] < c.min[a] + r {
                    x[a] = c.min[a] + r;
                    v[a] = v[a].max(0.0);
                }
                if a != 1 && x[a] > c.max[a] - r {
                    x[a] = c.max[a] - r;
                    v[a] = v[a].min(0.0);
                }
            }
        }
    }
}
