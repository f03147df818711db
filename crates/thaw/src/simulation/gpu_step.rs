//! [`Simulation::step`] on the GPU backend ([`crate::gpu`]): the heat stage and the
//! water's step run on the device; the step length, the thermal sub-steps' count, the
//! checks and the bookkeeping (the heat ledger in double precision) are the CPU path's,
//! and so are the moving bodies' integration and contacts, from per-body sums read back
//! from the device ([`Simulation::bodies_on_device`]). The particle arrays are brought
//! up to date at the step that ends at the caller's target time (a frame), and whenever
//! a check needs them.

use super::{DENSITY_ERROR_BLOWUP, HEAT_EVERY, Simulation, Stage, StepReport};
use crate::bodies::{Membership, Near, WaterLoad};
use crate::error::SimError;
use crate::fluid::FluidReport;
use crate::gpu::bodies::GpuBodies;
use crate::gpu::fluid::{
    FLAG_BAD, FLAG_BODIES, FLAG_FREEZE, FLAG_HEAT, FLAG_MELT, FLAG_OUTSIDE, FLAG_OVERFLOW,
    MAX_NEIGHBORS, SceneConstants,
};
use crate::gpu::{GpuDevice, GpuError, GpuFluid, heat_setup, unsupported};
use crate::thermal::PhaseChanges;
use glam::DVec3;
use std::time::Instant;

/// The smallest water-contact list of the moving bodies on the device, pairs.
const MIN_WATER_PAIRS: usize = 1024;

fn device_error(e: GpuError) -> SimError {
    SimError::Unstable(e.to_string())
}

impl Simulation {
    /// The centre the device's positions are relative to, m: the centre of the particles
    /// as the scene sets them up and of the container, rounded to a multiple of the
    /// particle spacing (a resumed run has the same).
    pub fn gpu_centre(&self) -> DVec3 {
        let d = self.scene.file.simulation.particle_spacing;
        // The particles' extent at the set-up, not now: a resumed run has the same centre.
        let mut ext = self.setup_extent;
        if let Some(c) = &self.scene.file.container {
            ext.include(DVec3::from_array(c.min));
            ext.include(DVec3::from_array(c.max));
        }
        let mid = if ext.min.is_finite() && ext.max.is_finite() {
            0.5 * (ext.min + ext.max)
        } else {
            DVec3::ZERO
        };
        // A multiple of the spacing: the walls' lattice `(k + 1/2) d` stays one.
        (mid / d).round() * d
    }

    /// Run the water's step of this simulation on `device` from now on. Refused
    /// ([`GpuError::Unsupported`], naming the scene key) for a scene the GPU backend does
    /// not run yet ([`crate::gpu::unsupported`]).
    pub fn attach_gpu(&mut self, device: GpuDevice) -> Result<(), GpuError> {
        if let Some((key, what)) = unsupported(self) {
            return Err(GpuError::Unsupported { key, what });
        }
        let consts = SceneConstants {
            centre: self.gpu_centre(),
            domain: self.domain,
            speed_bound: self.speed_bound,
        };
        let g = GpuFluid::new(device, &self.fluid, &heat_setup(self), consts)?;
        self.gpu = Some(Box::new(g));
        Ok(())
    }

    /// The water's solver on `device` with this simulation's particles on it, whatever
    /// the scene: for comparing the device's stages with the CPU's on the same particles
    /// (scenes the backend refuses included). A run goes on the device through
    /// [`Simulation::attach_gpu`] alone.
    pub fn device_fluid(&self, device: GpuDevice) -> Result<GpuFluid, GpuError> {
        let consts = SceneConstants {
            centre: self.gpu_centre(),
            domain: self.domain,
            speed_bound: self.speed_bound,
        };
        let mut g = GpuFluid::new(device, &self.fluid, &heat_setup(self), consts)?;
        let heat_on = !self.heat.in_equilibrium(&self.particles);
        let p = &self.particles;
        let heat: Vec<_> = (0..p.len())
            .map(|i| self.heat.particle_constants(p, i))
            .collect();
        g.upload(p, heat_on, &heat)?;
        Ok(g)
    }

    /// True when the water's step runs on a GPU.
    pub fn on_gpu(&self) -> bool {
        self.gpu.is_some()
    }

    /// The GPU solver, if attached (for tests comparing it with the CPU's).
    pub fn gpu(&self) -> Option<&GpuFluid> {
        self.gpu.as_deref()
    }

    /// Copy the device's state into the particle arrays (if the device holds it).
    pub(super) fn sync_from_gpu(&mut self) -> Result<(), SimError> {
        if let Some(g) = &self.gpu
            && g.is_uploaded()
        {
            g.read_back(&mut self.particles).map_err(device_error)?;
            self.derive_melted_fractions();
            self.positions_changed = true;
            self.densities_stale = false;
        }
        Ok(())
    }

    /// Each solid particle's melted fraction from its enthalpy read back from the
    /// device, by its enthalpy curve ([`crate::materials::EnthalpyCurve::temperature_beta`]),
    /// and on the melting plateau its temperature, the melting point exactly (the
    /// device's is the melting point in single precision, to which it uploads again).
    fn derive_melted_fractions(&mut self) {
        let freezing = self.scene.file.simulation.freezing;
        let p = &mut self.particles;
        for i in 0..p.len() {
            // Water keeps all its latent heat (beta = 1) unless it may freeze.
            if p.phase[i] == crate::materials::Phase::Water && !freezing {
                continue;
            }
            let c = self.heat.curve(p.phase[i], f64::from(p.snow_content[i]));
            let (t, beta) = c.temperature_beta(p.phase[i], p.enthalpy[i]);
            p.beta[i] = beta;
            if c.melts && t == c.melting_point {
                p.temperature[i] = t;
            }
        }
    }

    /// Read the device's state back into the particle arrays (see
    /// [`GpuFluid::read_back`]), the solids' melted fractions derived.
    fn read_back_from(&mut self, g: &GpuFluid) -> Result<(), SimError> {
        g.read_back(&mut self.particles).map_err(device_error)?;
        self.derive_melted_fractions();
        self.positions_changed = true;
        self.densities_stale = false;
        Ok(())
    }

    pub(super) fn step_gpu(&mut self, max_dt: f64) -> Result<StepReport, SimError> {
        let t0 = Instant::now();
        if self.gpu.as_ref().is_some_and(|g| !g.is_uploaded()) {
            // The arrays were set up or changed on the CPU: still a scene the device runs
            // (temperatures set between steps may put water at its melting point)?
            if let Some((key, what)) = unsupported(self) {
                return Err(SimError::Scene(crate::error::SceneError::Invalid {
                    origin: self.scene.origin.clone(),
                    key,
                    message: format!(
                        "{what} is not on the GPU backend yet; run this simulation on the CPU"
                    ),
                }));
            }
            if let Some(mut g) = self.gpu.take() {
                let r = self.upload_to(&mut g);
                self.gpu = Some(g);
                r?;
            }
        }
        // The step length by the CPU's rule, from the device's largest speed.
        let dt = self.step_dt(max_dt)?;
        let Some(mut g) = self.gpu.take() else {
            return self.step_cpu(max_dt, dt);
        };
        let result = self.step_on(&mut g, max_dt, dt);
        self.gpu = Some(g);
        self.device_seconds += t0.elapsed().as_secs_f64();
        result
    }

    /// Put the particle arrays on the device, each particle's heat constants from the heat
    /// model, and the moving bodies' membership onto the same particles
    /// ([`Simulation::upload_bodies`]). A scene in thermal equilibrium stays so: its heat
    /// stage never runs, as on the CPU.
    fn upload_to(&mut self, g: &mut GpuFluid) -> Result<(), SimError> {
        let heat_on = !self.heat.in_equilibrium(&self.particles);
        let p = &self.particles;
        let consts: Vec<_> = (0..p.len())
            .map(|i| self.heat.particle_constants(p, i))
            .collect();
        g.upload(p, heat_on, &consts).map_err(device_error)?;
        self.upload_bodies(g)
    }

    /// The moving bodies' membership (each particle's body, its place in the body's frame,
    /// the bodies' members and transforms) onto the water's step's particles on the
    /// device ([`GpuBodies::upload_into`]), the water-contact list as large as it grew;
    /// nothing without a moving body.
    fn upload_bodies(&mut self, g: &GpuFluid) -> Result<(), SimError> {
        if self.bodies.list().iter().all(|b| b.fixed) {
            self.gpu_bodies = None;
            return Ok(());
        }
        let mut gb = match self.gpu_bodies.take() {
            Some(gb) => gb,
            None => Box::new(GpuBodies::new(g.device(), self.gpu_centre()).map_err(device_error)?),
        };
        // Water stays about a spacing off a body's particles: pairs within the contact
        // reach are few, and a list that overflows is made larger and searched again.
        let solids = self.particles.body.iter().filter(|&&b| b >= 0).count();
        let cap = gb.pair_capacity().max(MIN_WATER_PAIRS).max(solids);
        let reach = self.bodies.water_reach();
        // The body particles placed from the transforms on the device, as every step
        // leaves them (not the host's positions in single precision): a run resumed from a
        // checkpoint has the same.
        let r = gb
            .upload_into(g, &self.particles, &self.bodies, reach, cap)
            .and_then(|()| gb.place(g.device(), &self.bodies));
        self.gpu_bodies = Some(gb);
        r.map_err(device_error)
    }

    /// The phase-change event of a heat stage on the device that melted ice or snow or
    /// froze water (`melted` and `frozen` particles, by the device's counts): the
    /// particles are read back, each takes the phase its enthalpy gives by the CPU's curve
    /// ([`crate::materials::EnthalpyCurve::phase_after`]), the thermal state is checked as
    /// the CPU checks it, the CPU's hand-over moves the melted ones from their bodies into
    /// the water and bonds the frozen ones into ice ([`Simulation::hand_over_phase_changes`]),
    /// and the particles go back onto the device with the bodies' membership. Returns the
    /// phase changes.
    fn phase_event(
        &mut self,
        g: &mut GpuFluid,
        (melted, frozen): (u32, u32),
        sub: f64,
        dt_th: f64,
    ) -> Result<PhaseChanges, SimError> {
        self.read_back_from(g)?;
        let mut changes = PhaseChanges::default();
        let p = &mut self.particles;
        for i in 0..p.len() {
            if p.has(i, crate::particles::flags::FIXED_TEMPERATURE) {
                continue;
            }
            let (phase, eta) = (p.phase[i], f64::from(p.snow_content[i]));
            let next = self
                .heat
                .curve(phase, eta)
                .phase_after(phase, p.enthalpy[i]);
            if next != phase {
                p.phase[i] = next;
                p.beta[i] = self
                    .heat
                    .curve(next, eta)
                    .temperature_beta(next, p.enthalpy[i])
                    .1;
                if next == crate::materials::Phase::Water {
                    changes.melted += 1;
                } else {
                    changes.frozen += 1;
                }
            }
        }
        if changes.melted != melted as usize || changes.frozen != frozen as usize {
            return Err(SimError::Unstable(format!(
                "at t = {:.6} s (step {}) the device melted {melted} and froze {frozen} \
                 particles and their enthalpies give {} melted and {} frozen",
                self.time,
                self.steps + 1,
                changes.melted,
                changes.frozen
            )));
        }
        self.heat.refresh_properties(&self.particles);
        self.check_thermal_state(sub, dt_th, changes)?;
        // The lists of the current positions, as a CPU step starts with, built afresh (a
        // function of the particles alone, so that a resumed run builds the same).
        self.verlet.reference.clear();
        self.positions_changed = true;
        self.update_neighbors();
        self.hand_over_phase_changes(changes);
        self.upload_to(g)?;
        Ok(changes)
    }

    /// The heat stage of a step on the device, as [`Simulation::step_cpu`] runs it: every
    /// [`HEAT_EVERY`] steps and at the caller's target time, over the time since the last
    /// one, from the positions at this step's start, sub-stepped to the stability limit
    /// from the device's largest rates. Returns the sub-steps taken and the phase changes
    /// (handed over, [`Simulation::phase_event`]).
    fn heat_on_device(
        &mut self,
        g: &mut GpuFluid,
        max_dt: f64,
        dt: f64,
    ) -> Result<(usize, PhaseChanges), SimError> {
        self.heat_pending += dt;
        let heat_due = dt == max_dt || (self.steps + 1).is_multiple_of(HEAT_EVERY);
        let none = PhaseChanges::default();
        if !heat_due {
            return Ok((0, none));
        }
        let interval = std::mem::take(&mut self.heat_pending);
        if !g.heat_on() {
            // In thermal equilibrium (every power exactly zero), as the CPU skips it.
            return Ok((0, none));
        }
        let t0 = Instant::now();
        if !self.bodies.list().is_empty() {
            // The exposed faces of a body's particles lie in its frame.
            g.set_body_frames(self.bodies.list().iter().map(|b| b.orientation))
                .map_err(device_error)?;
        }
        let rates = g.heat_rates().map_err(device_error)?;
        self.heat.set_rates_from_device(
            &self.particles,
            rates.conduction,
            rates.newton,
            rates.limiting,
        );
        let dt_th = self.check_time_step()?;
        let n_sub = (interval / dt_th).ceil().max(1.0) as usize;
        let sub = interval / n_sub as f64;
        let r = g.heat_substeps(n_sub, sub).map_err(device_error)?;
        // The ledger in double precision, sub-step by sub-step as the CPU adds it.
        let sdt = self.heat.params.thermal_time_scale * sub;
        let t = &mut self.heat.totals;
        for s in &r.sums {
            t.air += sdt * s[0];
            t.ground += sdt * s[1];
            t.container += sdt * s[2];
            t.sources += sdt * s[3];
            t.radiation += sdt * s[4];
        }
        self.stage_times.add(Stage::Heat, t0);
        if r.flags & (FLAG_MELT | FLAG_FREEZE) != 0 {
            let changes = self.phase_event(g, (r.melted, r.frozen), sub, dt_th)?;
            return Ok((n_sub, changes));
        }
        if r.flags & FLAG_HEAT != 0 {
            self.read_back_from(g)?;
            self.check_thermal_state(sub, dt_th, none)?;
        }
        Ok((n_sub, none))
    }

    fn step_on(&mut self, g: &mut GpuFluid, max_dt: f64, dt: f64) -> Result<StepReport, SimError> {
        let (n_sub, phase_changes) = self.heat_on_device(g, max_dt, dt)?;
        if !self.has_water() {
            return self.still_step_on(g, max_dt, dt, n_sub, phase_changes);
        }
        // The moving bodies' velocities are unknowns of the water's pressure solves
        // (strong coupling, `couple.wgsl`), as `Simulation::step_cpu` has them.
        if self.gpu_bodies.is_some() {
            self.bodies.coupled(dt, &mut self.coupled);
            g.set_coupled(&self.particles, &self.coupled)
                .map_err(device_error)?;
        }
        let ratio = self.fluid.warm_ratio(dt);
        let scale = self.fluid.previous_pressure_scale(dt);
        let r = g.step(dt, ratio, scale).map_err(device_error)?;
        let n = self.particles.len();
        let report = FluidReport {
            particles: n,
            density_iterations: r.density_iterations,
            divergence_iterations: r.divergence_iterations,
            density_error: r.density_error,
            max_speed: r.max_speed,
        };
        self.fluid.dt_prev = dt;
        self.fluid.max_acceleration = r.max_acceleration;
        self.fluid.wall_force = r.wall_force;
        self.fluid.last = report;
        if r.flags & FLAG_OVERFLOW != 0 {
            return Err(SimError::Unstable(format!(
                "at t = {:.6} s (step {}) a water particle has more than {MAX_NEIGHBORS} \
                 neighbours within the kernel support, more than the GPU backend holds \
                 (about twice the rest density): the water is compressed far beyond what \
                 the pressure solve allows; lower max_time_step, or run with --device cpu",
                self.time + dt,
                self.steps + 1
            )));
        }
        if r.flags & FLAG_BODIES != 0 {
            return Err(SimError::Unstable(format!(
                "at t = {:.6} s (step {}) a water particle touches more than 4 bodies coupled \
                 to the pressure solves, more than the GPU backend holds; run with --device cpu",
                self.time + dt,
                self.steps + 1
            )));
        }
        let frame = dt == max_dt;
        let check = r.flags & FLAG_BAD != 0 || r.density_error > DENSITY_ERROR_BLOWUP;
        if check {
            self.read_back_from(g)?;
            self.check_mechanics(&report, dt)?;
        }
        // The bodies stage on the CPU, from the device's per-body sums.
        let body_out = self.bodies_stage_on(g, dt, true)?;
        let outside = r.flags & FLAG_OUTSIDE != 0 || body_out;
        if frame || outside {
            self.read_back_from(g)?;
        }
        self.time += dt;
        self.steps += 1;
        self.thermal_substeps += n_sub as u64;
        if outside && self.retire_escaped() > 0 {
            g.invalidate();
        }
        let t = &mut self.solver_totals;
        t.fluid_steps += 1;
        t.density_iterations += u64::from(r.density_iterations);
        t.divergence_iterations += u64::from(r.divergence_iterations);
        Ok(StepReport {
            dt,
            thermal_substeps: n_sub,
            phase_changes,
            fluid: report,
        })
    }

    /// The moving bodies' stage of a step on the device, if there are any
    /// ([`Simulation::bodies_on_device`], with the water's forces when `water` flows).
    /// Returns true when a body that moved has a particle outside the domain (its body is
    /// then retired, as on the CPU, once the arrays are read back).
    fn bodies_stage_on(&mut self, g: &GpuFluid, dt: f64, water: bool) -> Result<bool, SimError> {
        let Some(mut gb) = self.gpu_bodies.take() else {
            return Ok(false);
        };
        let moved = self.bodies_on_device(g, &mut gb, dt, water);
        self.gpu_bodies = Some(gb);
        let (p, dom) = (&self.particles, &self.domain);
        Ok(moved? && (0..p.len()).any(|i| p.body[i] >= 0 && !super::inside(dom, p.position[i])))
    }

    /// The rest of a step on the device in which no water flows (`[fluid] flow = false`,
    /// or no water yet), as [`Simulation::step_cpu`] runs it: the step that ends at the
    /// caller's target time (a frame) computes every particle's SPH density for the output
    /// on the device from the positions at the step's start, the bodies move without the
    /// water's forces ([`Simulation::bodies_on_device`]), and at a frame the particle
    /// arrays are brought up to date.
    fn still_step_on(
        &mut self,
        g: &mut GpuFluid,
        max_dt: f64,
        dt: f64,
        n_sub: usize,
        phase_changes: PhaseChanges,
    ) -> Result<StepReport, SimError> {
        let frame = dt == max_dt;
        if frame {
            let flags = g.densities().map_err(device_error)?;
            if flags & FLAG_OVERFLOW != 0 {
                return Err(SimError::Unstable(format!(
                    "at t = {:.6} s (step {}) a particle has more than {MAX_NEIGHBORS} \
                     neighbours within the kernel support, more than the GPU backend holds; \
                     run with --device cpu",
                    self.time + dt,
                    self.steps + 1
                )));
            }
        }
        let body_out = self.bodies_stage_on(g, dt, false)?;
        if frame || body_out {
            self.read_back_from(g)?;
        }
        self.time += dt;
        self.steps += 1;
        self.thermal_substeps += n_sub as u64;
        if body_out && self.retire_escaped() > 0 {
            g.invalidate();
        }
        Ok(StepReport {
            dt,
            thermal_substeps: n_sub,
            phase_changes,
            fluid: FluidReport::default(),
        })
    }

    /// The melted fractions of the moving bodies' particles that may touch a wall or the
    /// ground this step ([`crate::bodies::Bodies::plane_candidates`]), from their
    /// enthalpies on the device (a word each), as the CPU's heat stage leaves them: their
    /// contact radii shrink as they melt. The other particles' are those of the last
    /// read-back, which nothing reads before the next.
    fn refresh_contact_fractions(&mut self, g: &GpuFluid) -> Result<(), SimError> {
        let which = self.bodies.plane_candidates(&self.particles);
        if which.is_empty() {
            return Ok(());
        }
        let e = g.solid_enthalpies(&which).map_err(device_error)?;
        let p = &mut self.particles;
        for (&i, &e) in which.iter().zip(&e) {
            let c = self.heat.curve(p.phase[i], f64::from(p.snow_content[i]));
            p.beta[i] = c.temperature_beta(p.phase[i], e).1;
        }
        Ok(())
    }

    /// The bodies stage of a step on the device, as [`Simulation::step_cpu`] runs it after
    /// the water's step: the water's force and torque on each body summed on the device
    /// (`body_sums`), the coupled bodies' pressure impulses and the water particles within
    /// the bodies' contact reach read back (per-body data and the few pairs), the bodies
    /// moved and their contacts solved on the CPU ([`crate::bodies::Bodies::step_near`]),
    /// and their particles placed from the new transforms in the water's own buffers
    /// (`body_place`). Returns whether a body moved.
    fn bodies_on_device(
        &mut self,
        g: &GpuFluid,
        gb: &mut GpuBodies,
        dt: f64,
        water: bool,
    ) -> Result<bool, SimError> {
        let t0 = Instant::now();
        let dev = g.device();
        let (force, torque) = if water {
            g.coupled_impulses(&mut self.coupled)
                .map_err(device_error)?;
            gb.sums_from(dev, g).map_err(device_error)?
        } else {
            (Vec::new(), Vec::new())
        };
        // No water, no water contacts (and no search over every particle).
        let mut pairs = if water {
            // From the grid of the positions after the water's step.
            g.rebuild_grid().map_err(device_error)?;
            gb.water_pairs(dev).map_err(device_error)?
        } else {
            crate::gpu::bodies::WaterPairs::default()
        };
        if pairs.overflow {
            // Rare: a list with room for them all, and the search again.
            let reach = self.bodies.water_reach();
            gb.upload_into(g, &self.particles, &self.bodies, reach, 2 * pairs.found)
                .map_err(device_error)?;
            pairs = gb.water_pairs(dev).map_err(device_error)?;
            if pairs.overflow {
                return Err(SimError::Unstable(format!(
                    "at t = {:.6} s (step {}) {} water particles are within the moving \
                     bodies' contact reach, more than the device's list holds",
                    self.time,
                    self.steps + 1,
                    pairs.found
                )));
            }
        }
        if g.heat_on() {
            self.refresh_contact_fractions(g)?;
        }
        let load = water.then_some(WaterLoad::PerBody {
            force: &force,
            torque: &torque,
        });
        let coupled: &[crate::fluid::CoupledBody] = if water { &self.coupled } else { &[] };
        let report = self
            .bodies
            .step_near(
                &mut self.particles,
                &self.neighbors,
                dt,
                load,
                coupled,
                Near::WaterPairs(&pairs.pairs),
            )
            .map_err(|m| super::bodies_failed(self.time, &m))?;
        if report.membership != Membership::default() {
            return Err(SimError::Unstable(format!(
                "at t = {:.6} s (step {}) the bodies' membership changed after the water's \
                 step on the device ({:?}); the GPU backend hands phase changes over before it",
                self.time,
                self.steps + 1,
                report.membership
            )));
        }
        gb.place(dev, &self.bodies).map_err(device_error)?;
        self.positions_changed |= report.moved;
        self.stage_times.add(Stage::Bodies, t0);
        Ok(report.moved)
    }
}
