//! The thermal stage (SPEC §3): diffusion between particles, exchange with air and ground,
//! latent heat through a per-particle specific enthalpy, and the phase change it drives.
//!
//! One call of [`HeatModel::substep`] advances every particle's enthalpy by `dt` of
//! mechanical time, i.e. `S_f dt` of thermal time:
//! 1. powers `P_i` (W) from neighbours ([`diffusion`]), air, ground and container
//!    ([`exchange`]);
//! 2. `e_i += S_f dt P_i / m_i` for particles not held at a fixed temperature;
//! 3. temperature, `beta` and phase from the enthalpy curve ([`crate::materials`]).
//!
//! Newton exchange is integrated exactly on the sensible branches of the enthalpy curve,
//! `Q = h A (T_ext - T) dt (1 - exp(-x))/x` with `x = S_f dt h A/(m c)`, and explicitly
//! on the melting plateau where `T` does not change; conduction is explicit (forward
//! Euler) under the stability limit of [`HeatModel::time_step_limit`].

pub mod diffusion;
pub mod exchange;
pub mod radiation;

use crate::kernels::ViscosityLaplacian;
use crate::materials::{EnthalpyCurve, MaterialProperties, MaterialTable, Phase, Preset};
use crate::neighbors::NeighborList;
use crate::particles::{Particles, flags};
use crate::scene::{HeatFormulation, Scene};
use crate::sum::{deterministic_sum, deterministic_sums};
use exchange::ExposedAreas;
use radiation::{RadiationGeometry, RadiationParams, STEFAN_BOLTZMANN};
use rayon::prelude::*;

/// Fraction of the conduction stability limit `1 / max_i D_i` used as the thermal step
/// (forward Euler stays monotone for `dt D_i <= 1`).
pub const CONDUCTION_SAFETY: f64 = 0.4;
/// Largest `x = S_f dt h A/(m c)` of the Newton exchange per thermal step.
pub const NEWTON_SAFETY: f64 = 0.25;

/// Cumulative heat, J, since t = 0 (thermal clock).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct HeatTotals {
    /// From the air into the particles.
    pub air: f64,
    /// From the ground into the particles.
    pub ground: f64,
    /// From the container's walls and floor into the particles (zero for adiabatic
    /// walls).
    #[serde(default)]
    pub container: f64,
    /// From fixed-temperature particles into the others.
    pub sources: f64,
    /// From radiation: absorbed sunlight plus net longwave exchange.
    #[serde(default)]
    pub radiation: f64,
}

/// Parameters of the thermal stage, resolved from a scene.
#[derive(Clone, Debug)]
pub struct HeatParams {
    pub formulation: HeatFormulation,
    /// `S_f`.
    pub thermal_time_scale: f64,
    /// Particle spacing `d`, m.
    pub spacing: f64,
    /// Heat kernel support `H_h`, m.
    pub support: f64,
    /// Air temperature, K.
    pub air_temperature: f64,
    /// Ground plane: height (m), temperature (K), heat transfer coefficient override.
    pub ground: Option<(f64, f64, Option<f64>)>,
    /// The container: corners (m), and its walls' temperature (K) and heat transfer
    /// coefficient override if they exchange heat (else adiabatic).
    pub container: Option<ContainerHeat>,
    pub freezing: bool,
    pub preset: Preset,
    /// Sun, sky and the walls that shade; `None` without `[sun]` and `[sky]`.
    pub radiation: Option<RadiationParams>,
}

impl HeatParams {
    /// Parameters of a scene.
    pub fn from_scene(scene: &Scene) -> HeatParams {
        let s = &scene.file.simulation;
        HeatParams {
            formulation: s.heat_formulation,
            thermal_time_scale: s.thermal_time_scale,
            spacing: s.particle_spacing,
            support: s.heat_support * s.particle_spacing,
            air_temperature: scene.file.air.temperature,
            ground: scene
                .file
                .ground
                .as_ref()
                .map(|g| (g.height, g.temperature, g.heat_transfer_coefficient)),
            container: scene.file.container.as_ref().map(|c| ContainerHeat {
                min: glam::DVec3::from_array(c.min),
                max: glam::DVec3::from_array(c.max),
                exchange: c.temperature.map(|t| (t, c.heat_transfer_coefficient)),
            }),
            freezing: s.freezing,
            preset: s.preset,
            radiation: (scene.file.sun.is_some() || scene.file.sky.is_some()).then(|| {
                let t_air = scene.file.air.temperature;
                RadiationParams {
                    sun: scene.file.sun.as_ref().map(|u| {
                        radiation::Sun::new(
                            u.elevation,
                            u.azimuth,
                            u.irradiance,
                            u.diffuse_fraction,
                        )
                    }),
                    sky_temperature: scene
                        .file
                        .sky
                        .as_ref()
                        .and_then(|k| k.temperature)
                        .unwrap_or_else(|| radiation::swinbank_sky_temperature(t_air)),
                    container: scene.file.container.as_ref().map(|c| {
                        (
                            glam::DVec3::from_array(c.min),
                            glam::DVec3::from_array(c.max),
                        )
                    }),
                }
            }),
        }
    }
}

/// The container's thermal boundary.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContainerHeat {
    /// Lower corner, m.
    pub min: glam::DVec3,
    /// Upper corner, m.
    pub max: glam::DVec3,
    /// The walls' and floor's temperature (K) and heat transfer coefficient override
    /// (W/(m^2 K)); `None`: adiabatic.
    pub exchange: Option<(f64, Option<f64>)>,
}

/// The heat stage's constants for water ([`HeatModel::water_constants`]).
#[derive(Clone, Copy, Debug)]
pub struct WaterHeatConstants {
    pub formulation: HeatFormulation,
    /// `S_f`.
    pub thermal_time_scale: f64,
    /// Heat kernel support `H_h`, m.
    pub support: f64,
    /// `45 / (pi H_h^6)` of the viscosity-kernel Laplacian, 1/m^6.
    pub laplacian: f64,
    /// Lattice normalisation of the Laplacian.
    pub gamma: f64,
    /// Water's own constants, as a water particle's ([`HeatModel::particle_constants`]):
    /// a solid that melts on the device takes them.
    pub material: ParticleHeatConstants,
    /// Ice's, as an ice particle's: water that freezes on the device takes them.
    pub ice: ParticleHeatConstants,
    /// K.
    pub air_temperature: f64,
    pub ground_temperature: f64,
    pub container_temperature: f64,
    /// The water's enthalpy curve: `T_m` (K) and `L` (J/kg).
    pub melting_point: f64,
    pub latent_heat: f64,
    pub freezing: bool,
}

/// One particle's heat constants ([`HeatModel::particle_constants`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ParticleHeatConstants {
    /// Its material's conductivity, W/(m K) (its entry of the conduction column is
    /// [`conduction_entry`] of it).
    pub conductivity: f64,
    /// J/(kg K): the solid's for a solid particle (its curve below the melting point).
    pub specific_heat: f64,
    /// m^2/s (the `seed` formulation's).
    pub diffusivity: f64,
    /// W/(m^2 K).
    pub h_air: f64,
    pub h_ground: f64,
    pub h_container: f64,
    /// [`HeatModel::freezing_rate_bound`].
    pub rate_bound: f64,
    /// Shortwave albedo and longwave emissivity (dimensionless, [`radiation`]).
    pub albedo: f64,
    pub emissivity: f64,
    /// False for rigid material.
    pub melts: bool,
}

/// What limits the thermal step, for messages.
#[derive(Clone, Debug)]
pub struct ThermalLimit {
    /// Largest stable thermal step in mechanical seconds.
    pub dt: f64,
    /// Human-readable cause: the process, the particle's material and the parameters.
    pub cause: String,
}

/// The thermal model and its per-particle caches.
#[derive(Clone, Debug)]
pub struct HeatModel {
    pub params: HeatParams,
    pub materials: MaterialTable,
    pub totals: HeatTotals,
    lap: ViscosityLaplacian,
    /// Lattice normalisation of the Laplacian.
    gamma: f64,
    // Per-particle caches, refreshed after reordering and phase changes. (The material
    // properties themselves are looked up from the phase and snow content when needed,
    // [`HeatModel::properties`]: a column of them took 48 bytes a particle.)
    /// Each particle's thermal conductivity, W/(m K), compact for the conduction loop.
    conductivity: Vec<f64>,
    h_ground: Vec<f64>,
    h_container: Vec<f64>,
    /// The rotation of each body (by index), set by [`HeatModel::set_body_frames`]: the
    /// frames in which its particles' faces are counted.
    body_frames: Vec<glam::DMat3>,
    areas: ExposedAreas,
    /// Each particle's surface correction `A_i` of the conduction sum
    /// ([`diffusion::surface_corrections_into`]), 48 bytes a particle.
    corrections: Vec<[f64; 6]>,
    /// True when `corrections` do not describe the current positions.
    corrections_stale: bool,
    /// Radiating areas (empty without radiation), 24 bytes a particle.
    radiation: RadiationGeometry,
    /// Scratch: conduction, air and ground power (W), rates (1/s).
    work: Vec<Powers>,
    /// Stability rates from the latest pass: max conduction rate, its particle; Newton.
    max_rates: (f64, usize, f64, usize),
    /// The material properties of the particle with the largest conduction rate.
    limit_properties: Option<MaterialProperties>,
    /// True when a phase changed or particles moved after `max_rates` were computed, so
    /// they no longer describe the current state.
    rates_stale: bool,
    /// True when `work`'s conduction terms were computed by [`HeatModel::update_rates`]
    /// from the current temperatures, positions and phases, so the next sub-step reuses
    /// them instead of recomputing the same values.
    conduction_fresh: bool,
}

/// Powers into one particle and its stability rates.
#[derive(Clone, Copy, Debug, Default)]
struct Powers {
    conduction: f64,
    air: f64,
    ground: f64,
    container: f64,
    radiation: f64,
    conduction_rate: f64,
    newton_rate: f64,
}

/// What a thermal step changed.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PhaseChanges {
    pub melted: usize,
    pub frozen: usize,
}

impl HeatModel {
    /// A model for the particles of a scene.
    pub fn new(params: HeatParams, materials: MaterialTable) -> HeatModel {
        let lap = ViscosityLaplacian::new(params.support);
        let gamma = lap.lattice_normalization(params.spacing);
        HeatModel {
            params,
            materials,
            totals: HeatTotals::default(),
            lap,
            gamma,
            conductivity: Vec::new(),
            h_ground: Vec::new(),
            h_container: Vec::new(),
            body_frames: Vec::new(),
            areas: ExposedAreas::default(),
            corrections: Vec::new(),
            corrections_stale: true,
            radiation: RadiationGeometry::default(),
            work: Vec::new(),
            max_rates: (0.0, 0, 0.0, 0),
            limit_properties: None,
            rates_stale: true,
            conduction_fresh: false,
        }
    }

    /// The material properties of particle `i` (from its phase and snow content).
    #[inline]
    pub fn properties(&self, p: &Particles, i: usize) -> MaterialProperties {
        self.materials
            .properties(p.phase[i], f64::from(p.snow_content[i]))
    }

    /// Particle `i`'s entry in the conduction loop's conductivity column, W/(m K), with
    /// `pr` its material properties (see [`conduction_entry`]): `+inf` for a particle held
    /// at a fixed temperature, `-k_solid` for a particle on its melting plateau (ice or
    /// snow at the melting point that has begun to melt; with `freezing = true`, water
    /// that has begun to freeze, whose solid is ice), else its material's `k`.
    #[inline]
    fn conductivity_of(&self, p: &Particles, i: usize, pr: &MaterialProperties) -> f64 {
        conduction_entry(
            p.has(i, flags::FIXED_TEMPERATURE),
            self.params.freezing,
            p.phase[i],
            p.beta[i],
            pr.conductivity,
            self.materials.ice.conductivity,
        )
    }

    /// The enthalpy curve of a particle in `phase` with snow content `eta`.
    pub fn curve(&self, phase: Phase, eta: f64) -> EnthalpyCurve {
        let origin = match phase {
            Phase::Snow => Phase::Snow,
            Phase::Rigid => Phase::Rigid,
            _ => Phase::Ice,
        };
        self.materials.curve(origin, eta, self.params.freezing)
    }

    /// Set enthalpy from temperature (and `beta`) for every particle: initial conditions.
    pub fn init_enthalpy(&self, p: &mut Particles) {
        for i in 0..p.len() {
            let c = self.curve(p.phase[i], p.snow_content[i] as f64);
            p.enthalpy[i] = c.enthalpy(p.phase[i], p.temperature[i], p.beta[i]);
            let (t, b) = c.temperature_beta(p.phase[i], p.enthalpy[i]);
            p.temperature[i] = t;
            p.beta[i] = b;
        }
    }

    /// Rebuild every per-particle cache (materials, exposed areas; the stability rates are
    /// marked for recomputation): after the particles were reordered or replaced. Reuses
    /// the caches' buffers.
    pub fn refresh(&mut self, p: &Particles, nl: &NeighborList) {
        self.refresh_properties(p);
        self.moved(p, nl);
    }

    /// Drop the per-particle caches (conductivities, ground and container coefficients,
    /// exposed areas, surface corrections and the powers' scratch, 152 bytes a particle)
    /// while no heat stage will read them (a
    /// scene in thermal equilibrium); the next computation of powers rebuilds them.
    pub fn release_caches(&mut self) {
        self.conductivity = Vec::new();
        self.h_ground = Vec::new();
        self.h_container = Vec::new();
        self.areas = ExposedAreas::default();
        self.corrections = Vec::new();
        self.corrections_stale = true;
        self.radiation = RadiationGeometry::default();
        self.work = Vec::new();
        self.rates_stale = true;
        self.conduction_fresh = false;
    }

    /// The part of [`HeatModel::refresh`] that needs no neighbours: the per-particle
    /// material properties (after a reordering or a phase change). The exposed areas must
    /// then be brought up to date by [`HeatModel::moved`] before the next heat stage.
    pub fn refresh_properties(&mut self, p: &Particles) {
        let mut conductivity = std::mem::take(&mut self.conductivity);
        let mut h_ground = std::mem::take(&mut self.h_ground);
        let mut h_container = std::mem::take(&mut self.h_container);
        conductivity.clear();
        h_ground.clear();
        h_container.clear();
        for i in 0..p.len() {
            let pr = self.properties(p, i);
            conductivity.push(self.conductivity_of(p, i, &pr));
            h_ground.push(self.ground_htc(&pr));
            h_container.push(self.container_htc(&pr));
        }
        self.conductivity = conductivity;
        self.h_ground = h_ground;
        self.h_container = h_container;
        self.corrections_stale = true;
        self.rates_stale = true;
        self.conduction_fresh = false;
    }

    /// Update what depends on positions (exposed areas; the stability rates are marked
    /// for recomputation) after particles moved without being reordered. `nl` must hold
    /// every pair within the heat support of the current positions.
    pub fn moved(&mut self, p: &Particles, nl: &NeighborList) {
        let frames = &self.body_frames;
        let body = &p.body;
        exchange::exposed_areas_into(
            &mut self.areas,
            &p.position,
            nl,
            self.params.spacing,
            exchange::Surroundings {
                ground: self.params.ground.map(|g| g.0),
                container: self.params.container.map(|c| (c.min, c.max)),
            },
            |i| {
                usize::try_from(body[i])
                    .ok()
                    .and_then(|b| frames.get(b).copied())
            },
        );
        if let Some(r) = &self.params.radiation {
            radiation::geometry_into(
                &mut self.radiation,
                &p.position,
                self.params.spacing,
                self.params.ground.map(|g| g.0),
                r,
            );
        }
        self.corrections_stale = true;
        self.rates_stale = true;
        self.conduction_fresh = false;
    }

    /// Set the bodies' rotations (by body index), in whose frames their particles' faces
    /// are counted by the next [`HeatModel::moved`]; reuses the buffer.
    pub fn set_body_frames(&mut self, frames: impl Iterator<Item = glam::DMat3>) {
        self.body_frames.clear();
        self.body_frames.extend(frames);
    }

    /// Recompute the stability rates behind [`HeatModel::time_step_limit`] if a phase
    /// changed or particles moved since they were computed. The rates depend only on the
    /// particles' materials, masses, volumes and positions, so afterwards they are exactly
    /// those of the current state, however it was reached (a resumed run picks the same
    /// thermal step). The conduction powers computed on the way are kept for the next
    /// [`HeatModel::substep`], which must follow before temperatures change.
    pub fn update_rates(&mut self, p: &Particles, nl: &NeighborList) {
        if self.rates_stale {
            self.compute_powers(p, nl, 0.0);
            self.conduction_fresh = true;
        }
    }

    fn ground_htc(&self, pr: &MaterialProperties) -> f64 {
        match self.params.ground {
            Some((_, _, Some(h))) => h,
            _ => self.default_contact_htc(pr),
        }
    }

    /// The heat transfer coefficient of a solid surface (ground, container) in contact
    /// with a particle when the scene gives none, W/(m^2 K): 100 in the `physical` preset,
    /// the particle's material value in `seed`.
    fn default_contact_htc(&self, pr: &MaterialProperties) -> f64 {
        match self.params.preset {
            Preset::Physical => 100.0,
            Preset::Seed => pr.heat_transfer_coefficient,
        }
    }

    /// The container's heat transfer coefficient with a particle, W/(m^2 K): zero for
    /// adiabatic walls.
    fn container_htc(&self, pr: &MaterialProperties) -> f64 {
        match self.params.container.and_then(|c| c.exchange) {
            None => 0.0,
            Some((_, Some(h))) => h,
            Some((_, None)) => self.default_contact_htc(pr),
        }
    }

    /// Exposed areas to air and ground of every particle, m^2 (valid after `refresh`).
    pub fn exposed(&self) -> &ExposedAreas {
        &self.areas
    }

    /// Each particle's surface correction tensor `Q_i` of the conduction sum,
    /// `[xx, yy, zz, xy, xz, yz]` ([`diffusion::surface_corrections_into`]; the identity
    /// for a particle with a full neighbourhood). Valid after a heat stage.
    pub fn surface_corrections(&self) -> &[[f64; 6]] {
        &self.corrections
    }

    /// Radiating areas of every particle, m^2 (valid after `refresh`; empty without
    /// `[sun]` and `[sky]`).
    pub fn radiating(&self) -> &RadiationGeometry {
        &self.radiation
    }

    /// Largest stable thermal step (mechanical seconds) and what sets it.
    pub fn time_step_limit(&self) -> ThermalLimit {
        let (dr, _, nr, _) = self.max_rates;
        let dt_c = if dr > 0.0 {
            CONDUCTION_SAFETY / dr
        } else {
            f64::INFINITY
        };
        let dt_n = if nr > 0.0 {
            NEWTON_SAFETY / nr
        } else {
            f64::INFINITY
        };
        let sf = self.params.thermal_time_scale;
        if dt_c <= dt_n {
            let what = self.limit_properties.map_or(String::new(), |pr| {
                format!(
                    " (conductivity {} W/(m K), density {} kg/m^3, specific heat {} J/(kg K))",
                    pr.conductivity, pr.density, pr.specific_heat
                )
            });
            ThermalLimit {
                dt: dt_c,
                cause: format!(
                    "heat conduction{what} with thermal_time_scale = {sf} and heat support \
                     {:.3e} m (particle_spacing = {} m): the step scales as spacing^2 / \
                     (thermal_time_scale * diffusivity)",
                    self.params.support, self.params.spacing
                ),
            }
        } else {
            ThermalLimit {
                dt: dt_n,
                cause: format!(
                    "heat exchange with air/ground/container (heat_transfer_coefficient) and \
                     longwave radiation with thermal_time_scale = {sf} and particle_spacing = {} m: the step scales as \
                     density * specific_heat * spacing / (thermal_time_scale * h)",
                    self.params.spacing
                ),
            }
        }
    }

    /// Compute the powers into every particle from the current temperatures. `dt` (s) is
    /// the step they will be applied over (0 to compute rates only).
    fn compute_powers(&mut self, p: &Particles, nl: &NeighborList, dt: f64) {
        self.ensure_caches(p, nl);
        self.work.resize(p.len(), Powers::default());
        let mut work = std::mem::take(&mut self.work);
        let this = &*self;
        let reuse = self.conduction_fresh;
        work.par_iter_mut()
            .enumerate()
            .for_each(|(i, w)| *w = this.powers_of(p, nl, i, dt, reuse.then_some(&*w)));
        let mut m = (0.0, 0, 0.0, 0);
        for (i, w) in work.iter().enumerate() {
            if p.has(i, flags::FIXED_TEMPERATURE) {
                continue;
            }
            if w.conduction_rate > m.0 {
                m.0 = w.conduction_rate;
                m.1 = i;
            }
            if w.newton_rate > m.2 {
                m.2 = w.newton_rate;
                m.3 = i;
            }
        }
        self.set_max_rates(p, m);
        self.work = work;
    }

    /// Compute the stability rates behind [`HeatModel::time_step_limit`] now (valid after
    /// [`HeatModel::refresh`]): the largest rates and their particles, as
    /// [`HeatModel::compute_powers`] finds them (the first particle of the largest rate),
    /// keeping nothing else (no per-particle powers).
    pub fn compute_rates(&mut self, p: &Particles, nl: &NeighborList) {
        self.ensure_caches(p, nl);
        let this = &*self;
        // The larger rate; of equal ones the first particle, as the serial scan takes.
        let pick = |a: (f64, usize), b: (f64, usize)| {
            if b.0 > a.0 || (b.0 == a.0 && b.1 < a.1) {
                b
            } else {
                a
            }
        };
        let (c, n) = (0..p.len())
            .into_par_iter()
            .filter(|&i| !p.has(i, flags::FIXED_TEMPERATURE))
            .map(|i| {
                let w = this.powers_of(p, nl, i, 0.0, None);
                ((w.conduction_rate, i), (w.newton_rate, i))
            })
            .reduce(
                || ((0.0, 0), (0.0, 0)),
                |a, b| (pick(a.0, b.0), pick(a.1, b.1)),
            );
        // The identity names particle 0 for a rate of zero, as the scan leaves it.
        self.set_max_rates(p, (c.0, c.1, n.0, n.1));
    }

    /// The caches that [`HeatModel::release_caches`] dropped (or that were never built).
    fn ensure_caches(&mut self, p: &Particles, nl: &NeighborList) {
        if self.conductivity.len() != p.len() {
            self.refresh_properties(p);
        }
        if self.areas.air.len() != p.len() {
            self.moved(p, nl);
        }
        if self.corrections_stale || self.corrections.len() != p.len() {
            diffusion::surface_corrections_into(
                &mut self.corrections,
                p,
                nl,
                &self.lap,
                self.gamma,
            );
            self.corrections_stale = false;
        }
    }

    fn set_max_rates(&mut self, p: &Particles, m: (f64, usize, f64, usize)) {
        self.max_rates = m;
        self.limit_properties = (m.0 > 0.0).then(|| self.properties(p, m.1));
        self.rates_stale = false;
        self.conduction_fresh = false;
    }

    /// Particle `i`'s powers over a step of `dt` mechanical seconds, with the conduction
    /// terms of `fresh` (those [`HeatModel::update_rates`] computed for these same
    /// temperatures) or new.
    #[inline]
    fn powers_of(
        &self,
        p: &Particles,
        nl: &NeighborList,
        i: usize,
        dt: f64,
        fresh: Option<&Powers>,
    ) -> Powers {
        let sf = self.params.thermal_time_scale;
        let t_air = self.params.air_temperature;
        let t_ground = self.params.ground.map_or(0.0, |g| g.1);
        let t_container = self
            .params
            .container
            .and_then(|c| c.exchange)
            .map_or(0.0, |e| e.0);
        let pr = self.properties(p, i);
        let (cond, conduction_rate) = match fresh {
            Some(w) => (w.conduction, w.conduction_rate),
            None => {
                let kernel = diffusion::Diffusion {
                    formulation: self.params.formulation,
                    lap: self.lap,
                    gamma: self.gamma,
                };
                let k_melt = self.materials.water.conductivity;
                let (cond, rate) = crate::simd::dispatch(
                    #[inline(always)]
                    || kernel.power(i, p, nl, &pr, &self.conductivity, k_melt, &self.corrections),
                );
                (cond, sf * rate * self.freezing_rate_bound(p.phase[i], &pr))
            }
        };
        let mc = p.mass[i] * pr.specific_heat;
        let ha = pr.heat_transfer_coefficient * self.areas.air[i];
        let hg = self.h_ground[i] * self.areas.ground[i];
        let hc = self.h_container[i] * self.areas.container[i];
        let curve = self.curve(p.phase[i], p.snow_content[i] as f64);
        let plateau = on_plateau(&curve, p.phase[i], p.enthalpy[i]);
        let t = p.temperature[i];
        // Exact relaxation factor on sensible branches; explicit on the plateau.
        let relax = |rate: f64| {
            let x = sf * dt * rate;
            if x > 1e-12 && !plateau {
                -(-x).exp_m1() / x
            } else {
                1.0
            }
        };
        let Some(rad) = &self.params.radiation else {
            let newton_rate = (ha + hg + hc) / mc;
            let phi = relax(newton_rate);
            return Powers {
                conduction: cond,
                air: ha * (t_air - t) * phi,
                ground: hg * (t_ground - t) * phi,
                container: hc * (t_container - t) * phi,
                radiation: 0.0,
                conduction_rate,
                newton_rate: sf * newton_rate,
            };
        };
        // Radiation (see [`radiation`]): absorbed sunlight, explicit, and longwave
        // exchange with the environment at `T_env`, `eps sigma A (T_env^4 - T^4) =
        // h_r A (T_env - T)` with `h_r = eps sigma (T_env^2 + T^2)(T_env + T)`, relaxed
        // with the Newton terms. `h_r` is taken at the step's midpoint temperature
        // predicted from its start (second order in the step).
        let g = &self.radiation;
        let (a_faces, a_sky) = (g.faces[i], g.sky[i]);
        let shortwave = rad.sun.map_or(0.0, |s| {
            (1.0 - pr.albedo) * (s.direct * g.sun[i] + s.diffuse * a_sky)
        });
        let (t_env, hr_area) = if a_faces > 0.0 && pr.emissivity > 0.0 {
            let sky4 = rad.sky_temperature.powi(4);
            let air4 = t_air.powi(4);
            // A sky at the air's temperature leaves the environment exactly at it.
            let t_env = if rad.sky_temperature == t_air {
                t_air
            } else {
                ((a_sky * sky4 + (a_faces - a_sky) * air4) / a_faces)
                    .sqrt()
                    .sqrt()
            };
            let hr = |tt: f64| {
                pr.emissivity * STEFAN_BOLTZMANN * (t_env * t_env + tt * tt) * (t_env + tt)
            };
            let hr0 = hr(t) * a_faces;
            let hr_area = if plateau || dt <= 0.0 {
                hr0
            } else {
                let phi0 = relax((ha + hg + hc + hr0) / mc);
                let gain = (ha * (t_air - t)
                    + hg * (t_ground - t)
                    + hc * (t_container - t)
                    + hr0 * (t_env - t))
                    * phi0
                    + shortwave;
                let t_mid = (t + 0.5 * sf * dt * gain / mc).max(0.5 * t);
                hr(t_mid) * a_faces
            };
            (t_env, hr_area)
        } else {
            (t, 0.0)
        };
        let phi = relax((ha + hg + hc + hr_area) / mc);
        // The stability rate takes `h_r` at a fixed temperature, the warmest of the
        // surroundings and the melting point, so that the thermal step depends on the
        // positions and materials alone (as without radiation).
        let t_ref = self.radiation_reference_temperature(rad);
        let hr_ref = 4.0 * pr.emissivity * STEFAN_BOLTZMANN * t_ref.powi(3) * a_faces;
        Powers {
            conduction: cond,
            air: ha * (t_air - t) * phi,
            ground: hg * (t_ground - t) * phi,
            container: hc * (t_container - t) * phi,
            radiation: shortwave + hr_area * (t_env - t) * phi,
            conduction_rate,
            newton_rate: sf * (ha + hg + hc + hr_ref) / mc,
        }
    }

    /// The temperature at which the stability rate takes the longwave coefficient `h_r`,
    /// K: the warmest of the sky, the air, the ground and the melting point, so that the
    /// thermal step depends on the positions and materials alone.
    pub fn radiation_reference_temperature(&self, rad: &RadiationParams) -> f64 {
        rad.sky_temperature
            .max(self.params.air_temperature)
            .max(self.materials.melting_point)
            .max(self.params.ground.map_or(0.0, |g| g.1))
    }

    /// Factor on a particle's conduction rate that bounds what it becomes while the step
    /// lasts: water that may freeze within it conducts and stores heat as ice
    /// (`k_ice / k c / c_ice`, at least 1; the harmonic pair mean grows by at most the
    /// ratio of one conductivity), so a thermal step chosen before the water froze stays
    /// stable after. 1 otherwise.
    #[inline]
    fn freezing_rate_bound(&self, phase: Phase, pr: &MaterialProperties) -> f64 {
        if !self.params.freezing || phase != Phase::Water {
            return 1.0;
        }
        let ice = &self.materials.ice;
        let k = (ice.conductivity / pr.conductivity).max(1.0);
        let c = (pr.specific_heat / ice.specific_heat).max(1.0);
        k * c
    }

    /// Advance the thermal state by `dt` mechanical seconds (`S_f dt` thermal seconds).
    pub fn substep(&mut self, p: &mut Particles, nl: &NeighborList, dt: f64) -> PhaseChanges {
        self.compute_powers(p, nl, dt);
        let sdt = self.params.thermal_time_scale * dt;
        // Heat totals, summed in a fixed order so results do not depend on threads.
        let work = &self.work;
        let held = &p.flags;
        let fixed = |i: usize| held[i] & flags::FIXED_TEMPERATURE != 0;
        let [air, ground, container, sources, radiation] = deterministic_sums(work.len(), |i| {
            if fixed(i) {
                [0.0, 0.0, 0.0, -work[i].conduction, 0.0]
            } else {
                [
                    work[i].air,
                    work[i].ground,
                    work[i].container,
                    0.0,
                    work[i].radiation,
                ]
            }
        });
        self.totals.air += sdt * air;
        self.totals.ground += sdt * ground;
        self.totals.container += sdt * container;
        self.totals.sources += sdt * sources;
        self.totals.radiation += sdt * radiation;

        let this = &*self;
        let changes: Vec<(usize, Option<Phase>)> = p
            .enthalpy
            .par_iter_mut()
            .zip(p.temperature.par_iter_mut())
            .zip(p.beta.par_iter_mut())
            .enumerate()
            .filter_map(|(i, ((e, t), b))| {
                if fixed(i) {
                    return None;
                }
                let w = &work[i];
                *e +=
                    sdt * (w.conduction + w.air + w.ground + w.container + w.radiation) / p.mass[i];
                let phase = p.phase[i];
                let eta = p.snow_content[i] as f64;
                let curve = this.curve(phase, eta);
                let next = curve.phase_after(phase, *e);
                let (tt, bb) = this.curve(next, eta).temperature_beta(next, *e);
                *t = tt;
                *b = bb;
                if next != phase {
                    return Some((i, Some(next)));
                }
                // A particle that entered or left its melting plateau conducts differently.
                let k = conduction_entry(
                    false,
                    this.params.freezing,
                    phase,
                    bb,
                    this.materials.properties(phase, eta).conductivity,
                    this.materials.ice.conductivity,
                );
                (k != this.conductivity[i]).then_some((i, None))
            })
            .collect();
        let mut report = PhaseChanges::default();
        for (i, next) in changes {
            if let Some(next) = next {
                if next == Phase::Water {
                    report.melted += 1;
                } else {
                    report.frozen += 1;
                }
                p.phase[i] = next;
                self.rates_stale = true;
            }
            let pr = self.properties(p, i);
            self.conductivity[i] = self.conductivity_of(p, i, &pr);
            self.h_ground[i] = self.ground_htc(&pr);
            self.h_container[i] = self.container_htc(&pr);
        }
        report
    }

    /// True when the particles are in thermal equilibrium with their surroundings: every
    /// particle (those held at a fixed temperature too) at exactly the air's temperature,
    /// the ground and a container that exchanges heat, if any, at it as well, no sunlight
    /// and a sky (with radiation) at the air's temperature. Then every power of
    /// [`HeatModel::substep`] is exactly zero (conduction's `T_j - T_i`, the air's
    /// `T_air - T_i`, the ground's `T_ground - T_i` and the container's all vanish), no
    /// enthalpy changes, and a sub-step would change
    /// nothing: the stage can be skipped with the same result. A scene of water at the
    /// air's temperature (a dam break) stays so for ever.
    pub fn in_equilibrium(&self, p: &Particles) -> bool {
        let t = self.params.air_temperature;
        if self.params.ground.is_some_and(|g| g.1 != t) {
            return false;
        }
        if self
            .params
            .container
            .and_then(|c| c.exchange)
            .is_some_and(|e| e.0 != t)
        {
            return false;
        }
        // Sunlight heats; a sky colder or warmer than the air exchanges longwave.
        if let Some(r) = &self.params.radiation
            && (r.sky_temperature != t || r.sun.is_some_and(|s| s.direct + s.diffuse > 0.0))
        {
            return false;
        }
        // Serial: a scene out of equilibrium answers at its first particle, and a scan of
        // every particle costs less than handing it to the thread pool.
        p.temperature.iter().all(|&ti| ti == t)
    }

    /// The constants of the heat stage for water particles, as this model computes them,
    /// for the GPU backend ([`crate::gpu`], which runs the heat stage of water and fixed
    /// solids): the water's properties, its coefficients with air, ground and container, the rate
    /// bound of [`HeatModel::freezing_rate_bound`], ice's constants (which water that
    /// freezes takes), the kernel and its lattice normalisation.
    pub fn water_constants(&self) -> WaterHeatConstants {
        let pr = self.materials.properties(Phase::Water, 0.0);
        let curve = self.curve(Phase::Water, 0.0);
        let ice = self.materials.properties(Phase::Ice, 0.0);
        WaterHeatConstants {
            formulation: self.params.formulation,
            thermal_time_scale: self.params.thermal_time_scale,
            support: self.lap.support(),
            laplacian: 45.0 / (std::f64::consts::PI * self.lap.support().powi(6)),
            gamma: self.gamma,
            material: self.material_constants(Phase::Water, &pr, curve.melts),
            ice: self.material_constants(Phase::Ice, &ice, true),
            air_temperature: self.params.air_temperature,
            ground_temperature: self.params.ground.map_or(0.0, |g| g.1),
            container_temperature: self
                .params
                .container
                .and_then(|c| c.exchange)
                .map_or(0.0, |e| e.0),
            melting_point: curve.melting_point,
            latent_heat: curve.latent_heat,
            freezing: self.params.freezing,
        }
    }

    /// Particle `i`'s own heat constants, as this model takes them, for the GPU backend
    /// ([`crate::gpu`]): its material's conductivity, specific heat and diffusivity, its
    /// coefficients with the air, the ground and the container, and whether its material
    /// melts (its enthalpy curve is [`HeatModel::curve`]'s).
    pub fn particle_constants(&self, p: &Particles, i: usize) -> ParticleHeatConstants {
        let pr = self.properties(p, i);
        let curve = self.curve(p.phase[i], f64::from(p.snow_content[i]));
        self.material_constants(p.phase[i], &pr, curve.melts)
    }

    /// The heat constants of a particle of `phase` with properties `pr`.
    fn material_constants(
        &self,
        phase: Phase,
        pr: &crate::materials::MaterialProperties,
        melts: bool,
    ) -> ParticleHeatConstants {
        ParticleHeatConstants {
            conductivity: pr.conductivity,
            specific_heat: pr.specific_heat,
            diffusivity: pr.diffusivity(),
            h_air: pr.heat_transfer_coefficient,
            h_ground: self.ground_htc(pr),
            h_container: self.container_htc(pr),
            rate_bound: self.freezing_rate_bound(phase, pr),
            albedo: pr.albedo,
            emissivity: pr.emissivity,
            melts,
        }
    }

    /// Set the stability rates behind [`HeatModel::time_step_limit`] from the largest
    /// conduction and Newton rates the GPU backend found (1/s, of the particles not held at
    /// a fixed temperature) and the first particle of the largest conduction rate, if the
    /// device names it (its material is the limit's, in messages).
    pub fn set_rates_from_device(
        &mut self,
        p: &Particles,
        conduction: f64,
        newton: f64,
        limiting: Option<usize>,
    ) {
        let i = limiting.filter(|&i| i < p.len()).unwrap_or_else(|| {
            (0..p.len())
                .find(|&i| !p.has(i, flags::FIXED_TEMPERATURE))
                .unwrap_or(0)
        });
        self.max_rates = (conduction, i, newton, i);
        self.limit_properties = (conduction > 0.0 && i < p.len()).then(|| self.properties(p, i));
        self.rates_stale = false;
        self.conduction_fresh = false;
    }

    /// Total thermal energy `sum m e` of the particles not held at a fixed temperature, J,
    /// relative to solid ice at the melting point.
    pub fn energy(&self, p: &Particles) -> f64 {
        deterministic_sum(p.len(), |i| {
            if p.has(i, flags::FIXED_TEMPERATURE) {
                0.0
            } else {
                p.mass[i] * p.enthalpy[i]
            }
        })
    }
}

/// A particle's entry in the conduction loop's conductivity column
/// ([`diffusion::Diffusion::power`]), W/(m K), from whether it is held at a fixed
/// temperature, the scene's `freezing`, its phase, its melted fraction `beta`, its
/// material's conductivity `k` and ice's `k_ice`:
///
/// - `+inf` for a particle held at a fixed temperature: it is held at its temperature
///   throughout, to its surface, as a perfect conductor is, so that a pair with it
///   conducts `2 k_j` (the harmonic mean's limit) and the isotherm it imposes lies on the
///   object's surface, not half a spacing inside at its particles' centres (at the
///   particles' centres, a one-phase Stefan front on a plate held at -10 °C trailed
///   Neumann's by 0.6 d: 8 % at 8 d);
/// - `-k_solid` for a particle with both phases in it: ice or snow that has begun to melt
///   (`0 < beta < 1`; its solid is its own material), and, with `freezing = true`, water
///   that has begun to freeze (`beta < 1`; its solid is ice). Its melt lies on the side
///   its heat comes from and its solid on the side its heat leaves by, so toward a warmer
///   neighbour it conducts as water and toward a colder one as its solid. Over the time
///   a particle takes to change phase this gives the conductance of the two half cells
///   between the centres exactly: the front crosses the particle at a distance
///   `(1/2 + f) d` from its neighbour's centre, `f` the fraction of it changed, whose
///   conductance `k / (1/2 + f)` averages (as a resistance, over `f` from 0 to 1) to `k`;
/// - else `k`.
#[inline]
pub(crate) fn conduction_entry(
    fixed: bool,
    freezing: bool,
    phase: Phase,
    beta: f64,
    k: f64,
    k_ice: f64,
) -> f64 {
    if fixed {
        return f64::INFINITY;
    }
    match phase {
        Phase::Water if freezing && beta < 1.0 => -k_ice,
        Phase::Ice | Phase::Snow if beta > 0.0 && beta < 1.0 => -k,
        _ => k,
    }
}

/// True when the particle sits on the melting plateau of its curve (`T = T_m`, `beta`
/// between 0 and 1), where heat changes `beta` and not `T`.
fn on_plateau(curve: &EnthalpyCurve, phase: Phase, e: f64) -> bool {
    if !curve.melts {
        return false;
    }
    match phase {
        Phase::Water => curve.freezing && e > 0.0 && e <= curve.latent_heat,
        _ => e >= 0.0 && e < curve.latent_heat,
    }
}
