//! [`Simulation::step`] on the GPU backend ([`crate::gpu`]): the water's step runs on the
//! device; the step length, the checks and the bookkeeping are the CPU path's. The
//! particle arrays are brought up to date at the step that ends at the caller's target
//! time (a frame), and whenever a check needs them.

use super::{DENSITY_ERROR_BLOWUP, Simulation, StepReport};
use crate::error::SimError;
use crate::fluid::FluidReport;
use crate::gpu::fluid::{FLAG_BAD, FLAG_OUTSIDE, FLAG_OVERFLOW, MAX_NEIGHBORS, SceneConstants};
use crate::gpu::{GpuDevice, GpuError, GpuFluid, unsupported};
use glam::DVec3;
use std::time::Instant;

fn device_error(e: GpuError) -> SimError {
    SimError::Unstable(e.to_string())
}

impl Simulation {
    /// Run the water's step of this simulation on `device` from now on. Refused
    /// ([`GpuError::Unsupported`], naming the scene key) for a scene the GPU backend does
    /// not run yet ([`crate::gpu::unsupported`]).
    pub fn attach_gpu(&mut self, device: GpuDevice) -> Result<(), GpuError> {
        if let Some((key, what)) = unsupported(self) {
            return Err(GpuError::Unsupported { key, what });
        }
        let d = self.scene.file.simulation.particle_spacing;
        let mut ext = crate::geometry::Aabb::empty();
        for x in &self.particles.position {
            ext.include(*x);
        }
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
        let centre = (mid / d).round() * d;
        let consts = SceneConstants {
            centre,
            domain: self.domain,
            speed_bound: self.speed_bound,
        };
        let g = GpuFluid::new(device, &self.fluid, consts)?;
        self.gpu = Some(Box::new(g));
        Ok(())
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
            self.positions_changed = true;
            self.densities_stale = false;
        }
        Ok(())
    }

    pub(super) fn step_gpu(&mut self, max_dt: f64) -> Result<StepReport, SimError> {
        let t0 = Instant::now();
        if self.gpu.as_ref().is_some_and(|g| !g.is_uploaded()) {
            // The arrays were set up or changed on the CPU: still a scene the device runs
            // (temperatures set between steps would need the heat stage)?
            if let Some((key, what)) = unsupported(self) {
                return Err(SimError::Scene(crate::error::SceneError::Invalid {
                    origin: self.scene.origin.clone(),
                    key,
                    message: format!(
                        "{what} is not on the GPU backend yet; run this simulation on the CPU"
                    ),
                }));
            }
            if let Some(g) = self.gpu.as_mut() {
                g.upload(&self.particles).map_err(device_error)?;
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

    fn step_on(&mut self, g: &mut GpuFluid, max_dt: f64, dt: f64) -> Result<StepReport, SimError> {
        let ratio = self.fluid.warm_ratio(dt);
        let r = g.step(dt, ratio).map_err(device_error)?;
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
        let frame = dt == max_dt;
        let check = r.flags & FLAG_BAD != 0 || r.density_error > DENSITY_ERROR_BLOWUP;
        if frame || check || r.flags & FLAG_OUTSIDE != 0 {
            g.read_back(&mut self.particles).map_err(device_error)?;
            self.positions_changed = true;
            self.densities_stale = false;
        }
        if check {
            self.check_mechanics(&report, dt)?;
        }
        self.time += dt;
        self.steps += 1;
        if r.flags & FLAG_OUTSIDE != 0 && self.retire_escaped() > 0 {
            g.invalidate();
        }
        let t = &mut self.solver_totals;
        t.fluid_steps += 1;
        t.density_iterations += u64::from(r.density_iterations);
        t.divergence_iterations += u64::from(r.divergence_iterations);
        Ok(StepReport {
            dt,
            thermal_substeps: 0,
            phase_changes: Default::default(),
            fluid: report,
        })
    }
}
