//! The simulation: particles made from a scene, and the time loop that advances them
//! through the stages of a step.
//!
//! A step runs its stages in this order (SPEC, STYLE): neighbours → densities → heat and
//! phase change → forces → pressure → integration → bodies. The time step is the smallest
//! of the limits the stages report, the `max_time_step` and the time to the next frame.
//! The heat stage sub-steps itself when its stability limit is smaller than the step.
//!
//! Stages present today: neighbours, densities, heat and phase change, the water's
//! forces, pressure solve and integration ([`crate::fluid`]), and rigid bodies
//! ([`crate::bodies`]): solids fall, collide, rest, float and split as they melt, pushed by
//! the water's forces on their particles.
//!
//! The heat stage runs every [`HEAT_EVERY`] steps and in the step that ends at the
//! caller's target time, over the time since its last run.
//!
//! Neighbours are a Verlet list (Verlet 1967): built with the search radius plus a skin,
//! and rebuilt (with the Morton reordering) only once some particle has moved more than
//! half the skin since the build, so the list still holds every pair within the search
//! radius; each consumer tests its own radius. The skin is sized to last
//! [`SKIN_LIFETIME_STEPS`] steps at the speed particles moved since the last build, from
//! [`NEIGHBOR_SKIN_MIN`] to [`NEIGHBOR_SKIN`] spacings, while particles move slowly enough
//! for the largest to last [`SKIN_MIN_STEPS`] steps,
//! and zero otherwise (fast water, where a list with a skin would be rebuilt almost every
//! step anyway and only make every pass over it longer); a list without a skin holds only
//! the water's support, and conduction gets its own list at each heat stage
//! ([`Simulation::split_heat_list`]), and reorders every [`REORDER_EVERY`] steps. If no
//! body reads such a list, only its grid is built at each step, the water takes its pairs
//! from the grid, and the rows wait until something else needs them
//! ([`Simulation::ensure_neighbor_rows`]). The list is a function of the
//! positions it was built from, and those are part of a checkpoint ([`VerletState`]), so a
//! resumed run has the same list and rebuilds exactly when the interrupted one would have. In a step after particles moved, only what depends on
//! positions is updated (the heat model's exposed areas and rates); nothing is updated
//! in a step after nothing moved. SPH densities, which only the output reads, are computed
//! in the step that ends at the caller's target time (a frame).
//!
//! With the GPU backend attached ([`Simulation::attach_gpu`], cargo feature `gpu`), a
//! step runs the water and the heat stage on the device (`simulation/gpu_step.rs`,
//! [`crate::gpu`]); the step length, the checks, the bookkeeping and the moving bodies'
//! integration and contacts (from per-body sums) stay here, and the particle arrays are
//! brought up to date at each frame ([`Simulation::sync_device`] between frames).

use crate::bodies::{Bodies, BodyParams};
use crate::domain::{Retired, RetiredParticle, inside, scene_domain};
use crate::error::{SceneError, SimError};
use crate::fluid::{Fluid, FluidReport, FluidTimes};
use crate::geometry::{Aabb, Shape, TriMesh, VoxelGrid, voxelize_scene};
use crate::kernels::CubicSpline;
use crate::materials::Phase;
use crate::neighbors::{MAX_RUNS, NeighborList, morton_order};
use crate::output::checkpoint::{CheckpointError, CheckpointState, CheckpointView, WriterState};
use crate::particles::{Particles, flags};
use crate::scene::{Scene, ShapeKind};
use crate::stats::FrameStats;
use crate::thermal::{HeatModel, HeatParams, PhaseChanges};
use glam::DVec3;
use rayon::prelude::*;
use std::time::Instant;

/// Steps of flowing water no longer than this fraction of the clock (or of 1 s, early in
/// a run) are refused by [`Simulation::step`]: they are what rounding leaves short of a
/// frame time, and the run loop ([`crate::run`]) sets the clock to the frame instead.
pub const SLIVER: f64 = 1e-12;

/// Fraction by which a step that continues an equal division of the time to a frame may
/// exceed the stable limits ([`Simulation::max_step`]: CFL, gravity compression, the
/// bodies' travel), rather than re-divide. The water's pressure solve corrects its
/// remaining density error `e` within each step, at a speed of about `e d / dt`, so a step
/// shorter than the one before kicks it by `e d (1/dt - 1/dt_prev)`. Measured in a
/// resting column (d = 5 mm): the last step of a frame halved (1.92 to 0.96 ms) threw
/// particles near the walls to 7 cm/s; 1.8 to 1.4 ms, to 2 cm/s.
pub const STEP_SLACK: f64 = 0.05;

/// Default of [`SetupOptions::max_particles`].
pub const DEFAULT_MAX_PARTICLES: u64 = 20_000_000;

/// Options of setting up a simulation that are not part of the scene.
#[derive(Clone, Debug)]
pub struct SetupOptions {
    /// Refuse scenes that voxelise to more particles than this. Default 20 million.
    pub max_particles: u64,
}

impl Default for SetupOptions {
    fn default() -> Self {
        SetupOptions {
            max_particles: DEFAULT_MAX_PARTICLES,
        }
    }
}

/// A run ends at its last frame, the last multiple of `1 / frame_rate` up to `duration`
/// ([`crate::run::frame_count`]): the warning that says so when that is before
/// `duration`, naming the time the run ends at.
pub fn duration_warning(duration: f64, frame_rate: f64) -> Option<String> {
    let frames = crate::run::frame_count(duration, frame_rate);
    let end = (frames - 1) as f64 / frame_rate;
    if duration - end <= 1e-9 * duration.max(1.0 / frame_rate) {
        return None;
    }
    // Times to the nanosecond (1/30 s would print 17 digits).
    let ns = |t: f64| (t * 1e9).round() / 1e9;
    let interval = ns(1.0 / frame_rate);
    Some(if frames == 1 {
        format!(
            "simulation.duration = {duration} s is shorter than one frame (1 / frame_rate = \
             {} s): the run simulates nothing and writes only frame 0, the initial state; \
             make duration at least {} s or raise frame_rate",
            interval, interval
        )
    } else {
        format!(
            "simulation.duration = {duration} s is not a whole number of frames at \
             frame_rate = {frame_rate} per s: the run ends at its last frame, frame {} at \
             t = {} s",
            frames - 1,
            ns(end)
        )
    })
}

/// Totals of the water's pressure solves.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SolverTotals {
    /// Steps in which water flowed.
    pub fluid_steps: u64,
    /// Iterations of the density solve over those steps.
    pub density_iterations: u64,
    /// Iterations of the divergence solve over those steps.
    pub divergence_iterations: u64,
}

/// The stages of a step, in order.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stage {
    Neighbors,
    Densities,
    Heat,
    Forces,
    Pressure,
    Integration,
    Bodies,
}

impl Stage {
    /// All stages in execution order.
    pub const ALL: [Stage; 7] = [
        Stage::Neighbors,
        Stage::Densities,
        Stage::Heat,
        Stage::Forces,
        Stage::Pressure,
        Stage::Integration,
        Stage::Bodies,
    ];

    /// Name for reports.
    pub fn name(self) -> &'static str {
        match self {
            Stage::Neighbors => "neighbours",
            Stage::Densities => "densities",
            Stage::Heat => "heat and phase change",
            Stage::Forces => "forces",
            Stage::Pressure => "pressure",
            Stage::Integration => "integration",
            Stage::Bodies => "bodies",
        }
    }
}

/// Wall-clock seconds spent in each stage since the start.
#[derive(Clone, Debug, Default)]
pub struct StageTimes(pub [f64; 7]);

impl StageTimes {
    fn add(&mut self, s: Stage, since: Instant) {
        self.0[s as usize] += since.elapsed().as_secs_f64();
    }
}

/// What one step did.
#[derive(Clone, Copy, Debug, Default)]
pub struct StepReport {
    /// Mechanical time step, s.
    pub dt: f64,
    /// Thermal sub-steps taken.
    pub thermal_substeps: usize,
    pub phase_changes: PhaseChanges,
    /// The water's solve.
    pub fluid: FluidReport,
}

/// A running simulation.
pub struct Simulation {
    pub scene: Scene,
    pub particles: Particles,
    /// The neighbour list. While it is rebuilt at every step and only the water reads it,
    /// it holds just its grid (the water's pairs come from the grid's candidates) and its
    /// rows are built when something else needs them: call
    /// [`Simulation::ensure_neighbor_rows`] before reading them.
    pub neighbors: NeighborList,
    pub heat: HeatModel,
    /// The water solver.
    pub fluid: Fluid,
    /// Speed no particle of a sound run reaches, m/s ([`Simulation::speed_bound`]).
    speed_bound: f64,
    /// The rigid bodies of the solid particles.
    pub bodies: Bodies,
    /// Simulated (mechanical) time, s.
    pub time: f64,
    /// Steps taken.
    pub steps: u64,
    /// Thermal sub-steps taken.
    pub thermal_substeps: u64,
    /// Pressure-solver work since this `Simulation` was made (not checkpointed: a resumed
    /// run counts from its resumption).
    pub solver_totals: SolverTotals,
    /// The bodies as this step's water solves see them (kept from step to step).
    coupled: Vec<crate::fluid::CoupledBody>,
    pub stage_times: StageTimes,
    /// Warnings from setting up (overlapping objects, ...).
    pub warnings: Vec<String>,
    /// Particles per object at the start.
    pub per_object: Vec<u64>,
    /// The simulation domain, m ([`crate::domain`]): a particle that leaves it is retired.
    pub domain: Aabb,
    /// Every particle retired so far ([`crate::domain`]).
    pub retired: Retired,
    /// Particles at the start (the length of the arrays before any was retired; ids are
    /// below it).
    initial_particles: usize,
    density_kernel: CubicSpline,
    positions_changed: bool,
    /// What the neighbour list was built from.
    verlet: VerletState,
    /// Neighbour builds (with reordering) since the start or the restore.
    pub neighbor_builds: u64,
    /// True when positions changed after `particles.density` was computed.
    densities_stale: bool,
    /// Pairs within the heat support at the last heat stage's positions, for conduction,
    /// while the main list is built without a skin and so only to the water's support
    /// ([`Simulation::split_heat_list`]); empty otherwise.
    heat_neighbors: NeighborList,
    /// True when positions changed after the heat model's exposed areas were computed.
    heat_areas_stale: bool,
    /// Mechanical time since the last heat stage, s: the next one covers it.
    heat_pending: f64,
    /// The particles have been in thermal equilibrium ([`HeatModel::in_equilibrium`]:
    /// every particle, and the ground, at the air's temperature) since the start. No stage
    /// changes a temperature then, so a scene that starts so stays so, its heat stage
    /// never runs, and the neighbour lists need only the water's support
    /// ([`Simulation::search_radius`]). Only a caller that sets temperatures itself ends
    /// it; the next step then rebuilds the lists to the heat's support.
    equilibrium_since_start: bool,
    /// Why the run is on the CPU under `--device auto`: the scene key and feature the GPU
    /// backend does not run yet, for the log and run.json; `None` otherwise.
    pub device_note: Option<String>,
    /// Wall-clock seconds of the steps run on the GPU backend.
    pub device_seconds: f64,
    /// The water's solver on the GPU, when the simulation runs there
    /// ([`Simulation::attach_gpu`]).
    #[cfg(feature = "gpu")]
    gpu: Option<Box<crate::gpu::GpuFluid>>,
    /// The moving bodies' kernels on the GPU, bound to the water's step's particles
    /// (made at the first upload of a scene with a moving body).
    #[cfg(feature = "gpu")]
    gpu_bodies: Option<Box<crate::gpu::bodies::GpuBodies>>,
    /// The extent of the particles as the scene sets them up (before any step): the GPU
    /// backend's positions are relative to its centre, the same for a run resumed from a
    /// checkpoint (whose particles have moved).
    #[cfg(feature = "gpu")]
    setup_extent: crate::geometry::Aabb,
}

#[cfg(feature = "gpu")]
mod gpu_step;

/// The heat stage runs every this many steps (and in every step that ends at the caller's
/// target time, a frame), over the time since its last run, sub-stepped to its own
/// stability limit: heat and phase change evolve far more slowly than the water, whose
/// CFL step is typically 100 times shorter than the thermal limit. A particle's phase
/// change (and its hand-over to the water) comes at most `HEAT_EVERY - 1` steps late;
/// the energy it receives is the same.
pub const HEAT_EVERY: u64 = 4;

/// Largest Verlet skin of the neighbour list, in particle spacings.
pub const NEIGHBOR_SKIN: f64 = 0.5;

/// Smallest Verlet skin, in particle spacings: that of a list built while nothing moves
/// (the first build, solids at rest). Each 0.1 spacing of skin adds about 15 % to the
/// list at the default heat support of 3 spacings (4 bytes a neighbour): a 0.5 spacing
/// skin made the neighbour list 684 of a million-particle ice cube's 1,169 bytes a
/// particle, 0.1 makes it 500.
pub const NEIGHBOR_SKIN_MIN: f64 = 0.1;

/// A list with a skin is sized to last this many steps of the travel that particles'
/// velocities and accelerations since the last build predict (its half-skin covers that
/// many steps of the fastest motion), between [`NEIGHBOR_SKIN_MIN`] and [`NEIGHBOR_SKIN`].
pub const SKIN_LIFETIME_STEPS: f64 = 20.0;

/// Steps between Morton reorderings while the list is rebuilt every step (no skin):
/// measured on the reference dam break, reordering costs 1.5 ms a step, and particles that
/// moved less than a spacing since are still nearly in order.
pub const REORDER_EVERY: u64 = 8;

/// A list with a skin is built only if, by the travel that particles' velocities and
/// accelerations since the last build predict, it would last at least this many steps (measured on `ice-cube`: a build costs
/// about four steps' worth of the longer passes a skin brings).
pub const SKIN_MIN_STEPS: f64 = 4.0;

/// [`SKIN_MIN_STEPS`] for a scene without bodies, whose list without a skin keeps only
/// its grid (the water scans it for its pairs, and no rows are written).
pub const SKIN_MIN_STEPS_GRID: f64 = 8.0;

/// The state of the Verlet neighbour list that a checkpoint keeps: the list is rebuilt
/// from it on restore.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct VerletState {
    /// Positions at the last build, in the particles' order.
    pub reference: Vec<DVec3>,
    /// Skin of the list, m.
    pub skin: f64,
    /// Steps taken when the list was built.
    pub built_at_step: u64,
    /// Simulated time when the list was built, s.
    pub built_at_time: f64,
}

/// A mean density error of the water above this after the solve means it has blown up.
const DENSITY_ERROR_BLOWUP: f64 = 0.05;

/// Refuse particles inside the container's walls or below the ground: the water would be
/// crushed between wall particles, and solids would start interpenetrating them.
fn check_inside_walls(scene: &Scene, p: &Particles, fluid: &Fluid) -> Result<(), SimError> {
    let f = &scene.file;
    let ground = f.ground.as_ref().map(|g| g.height);
    let bad = |i: usize| {
        let x = p.position[i];
        fluid.walls().is_wall(x) || ground.is_some_and(|g| x.y < g)
    };
    let Some(i) = (0..p.len()).find(|&i| bad(i)) else {
        return Ok(());
    };
    let count = (0..p.len()).filter(|&i| bad(i)).count();
    let o = p.object[i] as usize;
    let x = p.position[i];
    let (key, what) = if ground.is_some_and(|g| x.y < g) {
        ("ground.height".to_string(), "below the ground".to_string())
    } else {
        let c = f
            .container
            .as_ref()
            .map(|c| (c.min, c.max))
            .unwrap_or_default();
        (
            "container".to_string(),
            format!(
                "inside the walls of the container (min {:?}, max {:?} m; the walls are two \
                 particle spacings thick outside it)",
                c.0, c.1
            ),
        )
    };
    Err(SimError::Scene(SceneError::Invalid {
        origin: scene.origin.clone(),
        key,
        message: format!(
            "{count} particles of {} lie {what}, the first at ({:.4}, {:.4}, {:.4}) m; move the \
             object inside the container and above the ground, or enlarge the container",
            scene.object_name(o),
            x.x,
            x.y,
            x.z
        ),
    }))
}

/// Refuse a domain (`[simulation] domain_min` / `domain_max`) that leaves particles out
/// at the start.
fn check_inside_domain(scene: &Scene, p: &Particles, domain: &Aabb) -> Result<(), SimError> {
    let out: Vec<usize> = (0..p.len())
        .filter(|&i| !inside(domain, p.position[i]))
        .collect();
    let Some(&i) = out.first() else {
        return Ok(());
    };
    let x = p.position[i];
    let s = &scene.file.simulation;
    let key = if s
        .domain_min
        .is_some_and(|m| x.cmplt(DVec3::from_array(m)).any())
    {
        "simulation.domain_min"
    } else {
        "simulation.domain_max"
    };
    Err(SimError::Scene(SceneError::Invalid {
        origin: scene.origin.clone(),
        key: key.to_string(),
        message: format!(
            "{} particles lie outside the domain (min {:?}, max {:?} m) at the start, the \
             first of {} at ({:.4}, {:.4}, {:.4}) m; the domain must hold every object: \
             enlarge it, or leave domain_min and domain_max out for the default",
            out.len(),
            domain.min.to_array(),
            domain.max.to_array(),
            scene.object_name(p.object[i] as usize),
            x.x,
            x.y,
            x.z
        ),
    }))
}

/// See [`Simulation::speed_bound`].
fn speed_bound(scene: &Scene, p: &Particles, mut extent: crate::geometry::Aabb) -> f64 {
    let f = &scene.file;
    if let Some(c) = &f.container {
        extent.include(DVec3::from_array(c.min));
        extent.include(DVec3::from_array(c.max));
    }
    if let Some(g) = &f.ground {
        extent.include(DVec3::new(extent.min.x, g.height, extent.min.z));
    }
    let g = DVec3::from_array(f.simulation.gravity).length();
    let height = extent
        .size()
        .max_element()
        .max(f.simulation.particle_spacing);
    let v0 = p.velocity.iter().map(|v| v.length()).fold(0.0, f64::max);
    5.0 * ((2.0 * g * height).sqrt() + v0) + 10.0
}

/// Build the shapes of a scene's objects (reading meshes).
pub fn scene_shapes(scene: &Scene) -> Result<Vec<Shape>, SceneError> {
    let v3 = |a: Option<[f64; 3]>| DVec3::from_array(a.unwrap_or([0.0; 3]));
    scene
        .file
        .objects
        .iter()
        .enumerate()
        .map(|(i, o)| {
            Ok(match o.shape {
                ShapeKind::Box => Shape::Box {
                    min: v3(o.min),
                    max: v3(o.max),
                },
                ShapeKind::Sphere => Shape::Sphere {
                    center: v3(o.center),
                    radius: o.radius.unwrap_or(0.0),
                },
                ShapeKind::Cylinder => Shape::Cylinder {
                    base: v3(o.base),
                    top: v3(o.top),
                    radius: o.radius.unwrap_or(0.0),
                    inner_radius: o.inner_radius.unwrap_or(0.0),
                },
                ShapeKind::Mesh => {
                    let rel = o.path.clone().unwrap_or_default();
                    let path = scene.base_dir.join(&rel);
                    let mesh = TriMesh::load(&path).map_err(|message| SceneError::Mesh {
                        origin: scene.origin.clone(),
                        key: format!("{}.path", scene.object_name(i)),
                        path: path.clone(),
                        message,
                    })?;
                    let scale = o.scale.unwrap_or(1.0);
                    let mesh = mesh.transformed(scale, v3(o.translation));
                    let limit = crate::scene::MAX_COORDINATE;
                    if let Some((k, v)) = mesh
                        .vertices
                        .iter()
                        .enumerate()
                        .find(|(_, v)| v.abs().max_element() > limit)
                    {
                        return Err(SceneError::Mesh {
                            origin: scene.origin.clone(),
                            key: format!("{}.path", scene.object_name(i)),
                            path,
                            message: format!(
                                "vertex {} is at ({:e}, {:e}, {:e}) m after scale = {scale} and \
                                 translation, outside the -{limit:e} to {limit:e} m every \
                                 coordinate must lie in; check the mesh's units and `scale`",
                                k + 1,
                                v.x,
                                v.y,
                                v.z
                            ),
                        });
                    }
                    Shape::Mesh(mesh)
                }
            })
        })
        .collect()
}

/// An upper estimate of the particle count of a scene, from the shapes' volumes.
pub fn estimate_particles(shapes: &[Shape], spacing: f64) -> u64 {
    let grid = VoxelGrid { spacing };
    shapes
        .iter()
        .map(|s| match s {
            Shape::Mesh(m) => grid.count_in(&m.bounds()),
            _ => ((s.volume_estimate() / spacing.powi(3)).ceil() as u64)
                .saturating_add(grid.count_in(&s.bounds()) / 8),
        })
        .fold(0u64, u64::saturating_add)
}

impl Simulation {
    /// Voxelise a scene into particles and prepare every stage.
    pub fn new(scene: Scene, options: &SetupOptions) -> Result<Simulation, SimError> {
        let d = scene.file.simulation.particle_spacing;
        let shapes = scene_shapes(&scene)?;
        let estimate = estimate_particles(&shapes, d);
        if estimate > options.max_particles {
            let suggested = d * (estimate as f64 / options.max_particles as f64).cbrt() * 1.01;
            return Err(SimError::TooManyParticles {
                count: estimate,
                limit: options.max_particles,
                suggested_spacing: suggested,
            });
        }
        let grid = VoxelGrid { spacing: d };
        let vox = voxelize_scene(&shapes, grid);
        let mut warnings = Vec::new();
        warnings.extend(duration_warning(
            scene.file.simulation.duration,
            scene.file.simulation.frame_rate,
        ));
        for &(a, b, n) in &vox.overlaps {
            warnings.push(format!(
                "{} and {} overlap in {n} voxels; the later, {}, takes them",
                scene.object_name(a),
                scene.object_name(b),
                scene.object_name(b)
            ));
        }
        for (i, &n) in vox.per_object.iter().enumerate() {
            if n == 0 {
                let o = &scene.file.objects[i];
                let key = format!("{}.shape", scene.object_name(i));
                let message = if vox.overlaps.iter().any(|&(a, _, _)| a == i) {
                    "every voxel of it is taken by later objects; it would have no particles"
                        .to_string()
                } else {
                    format!(
                        "contains no voxel centre at particle_spacing = {d} m; make it larger \
                         than the spacing or lower the spacing"
                    )
                };
                return Err(SimError::Scene(match o.shape {
                    ShapeKind::Mesh => SceneError::Mesh {
                        origin: scene.origin.clone(),
                        key,
                        path: scene.base_dir.join(o.path.clone().unwrap_or_default()),
                        message: format!("{message} (is the mesh closed, and is `scale` right?)"),
                    },
                    _ => SceneError::Invalid {
                        origin: scene.origin.clone(),
                        key,
                        message,
                    },
                }));
            }
        }

        let n = vox.cells.len();
        let mut p = Particles::default();
        p.reserve_exact(n);
        let mats = &scene.materials;
        for (k, (&cell, &obj)) in vox.cells.iter().zip(&vox.object).enumerate() {
            let o = &scene.file.objects[obj as usize];
            let eta = if o.material == Phase::Snow {
                o.snow_content.unwrap_or(1.0)
            } else {
                0.0
            };
            let props = mats.properties(o.material, eta);
            let vol = d * d * d;
            p.position.push(grid.center(cell));
            p.velocity
                .push(DVec3::from_array(o.velocity.unwrap_or([0.0; 3])));
            p.mass.push(props.density * vol);
            p.volume.push(vol);
            p.density.push(props.density);
            p.enthalpy.push(0.0);
            p.temperature.push(o.temperature);
            p.beta
                .push(if o.material == Phase::Water { 1.0 } else { 0.0 });
            p.phase.push(o.material);
            p.snow_content.push(eta as f32);
            p.body.push(-1);
            p.object.push(obj);
            let mut f = 0;
            if o.fixed {
                f |= flags::FIXED;
            }
            if o.fixed_temperature {
                f |= flags::FIXED_TEMPERATURE;
            }
            p.flags.push(f);
            p.id.push(k as u32);
            p.warm_density.push(0.0);
            p.warm_divergence.push(0.0);
            p.rest_excess.push(0.0);
        }
        debug_assert_eq!(p.len(), n);
        let per_object = vox.per_object.clone();
        drop(vox);

        let params = HeatParams::from_scene(&scene);
        let heat = HeatModel::new(params, scene.materials.clone());
        heat.init_enthalpy(&mut p);
        let bodies = Bodies::new(BodyParams::from_scene(&scene), &mut p);
        let mut extent = crate::geometry::Aabb::empty();
        for x in &p.position {
            extent.include(*x);
        }
        let fluid = Fluid::new(&scene);
        check_inside_walls(&scene, &p, &fluid)?;
        let domain = scene_domain(&scene, &p);
        check_inside_domain(&scene, &p, &domain)?;
        let initial_particles = p.len();
        let speed_bound = speed_bound(&scene, &p, extent);
        let equilibrium_since_start = heat.in_equilibrium(&p);
        let mut sim = Simulation {
            equilibrium_since_start,
            fluid,
            speed_bound,
            density_kernel: CubicSpline::new(2.0 * d),
            per_object,
            domain,
            retired: Retired::default(),
            initial_particles,
            scene,
            particles: p,
            neighbors: NeighborList::default(),
            heat,
            bodies,
            time: 0.0,
            steps: 0,
            thermal_substeps: 0,
            solver_totals: SolverTotals::default(),
            coupled: Vec::new(),
            stage_times: StageTimes::default(),
            warnings,
            positions_changed: true,
            verlet: VerletState::default(),
            neighbor_builds: 0,
            densities_stale: true,
            heat_neighbors: NeighborList::default(),
            heat_areas_stale: false,
            heat_pending: 0.0,
            device_note: None,
            device_seconds: 0.0,
            #[cfg(feature = "gpu")]
            gpu: None,
            #[cfg(feature = "gpu")]
            gpu_bodies: None,
            #[cfg(feature = "gpu")]
            setup_extent: extent,
        };
        sim.update_neighbors();
        sim.update_densities();
        sim.ensure_neighbor_rows();
        if sim.equilibrium_since_start {
            // The lists stop at the water's support; the thermal step that `thaw check`
            // reports and checks is that of the full conduction support, from a list that
            // is dropped before the first step.
            let s = &sim.scene.file.simulation;
            let heat_list =
                NeighborList::build(&sim.particles.position, s.heat_support * s.particle_spacing);
            sim.heat.compute_rates(&sim.particles, &heat_list);
            sim.heat.release_caches();
        } else {
            sim.heat.compute_rates(&sim.particles, &sim.neighbors);
        }
        Ok(sim)
    }

    /// Neighbour search radius, m: the larger of the heat support and the density kernel's,
    /// or the density kernel's alone in a scene that starts in thermal equilibrium (its
    /// heat stage never runs). Measured on the reference dam break (water at the air's
    /// temperature): the first steps' list with a skin held 109 to 157 neighbours a
    /// particle within the heat support, 436 to 627 bytes, alive next to the water's own
    /// pairs; within the water's support the set-up list holds 30.
    pub fn search_radius(&self) -> f64 {
        let s = &self.scene.file.simulation;
        let water = self.density_kernel.support();
        if self.equilibrium_since_start {
            water
        } else {
            (s.heat_support * s.particle_spacing).max(water)
        }
    }

    /// Radius the neighbour list is built with, m: the search radius plus the skin, or,
    /// for a list without a skin when the heat's support is the larger
    /// ([`Simulation::split_heat_list`]), the water's and densities' kernel support.
    pub fn list_radius(&self) -> f64 {
        if self.split_heat_list() {
            self.density_kernel.support()
        } else {
            self.search_radius() + self.verlet.skin
        }
    }

    /// True when conduction has a list of its own: when the main list has no skin (fast
    /// motion, rebuilt every step) and the heat's support is larger than the water's. Then
    /// the list rebuilt every step holds only the water's pairs (a third of the heat's at
    /// the default support of 3 spacings), and the heat's is built at each heat stage.
    pub fn split_heat_list(&self) -> bool {
        self.verlet.skin == 0.0 && self.search_radius() > self.density_kernel.support()
    }

    /// Bring what the heat stage reads up to the current positions (after
    /// [`Simulation::update_neighbors`]): the exposed areas, and with a split list the
    /// conduction list ([`Simulation::heat_neighbors`]). The heat stage does this itself.
    pub fn update_heat_inputs(&mut self) {
        if self.heat_areas_stale || !self.split_heat_list() {
            self.ensure_neighbor_rows();
        }
        if self.heat_areas_stale {
            self.heat
                .set_body_frames(self.bodies.list().iter().map(|b| b.rotation()));
            self.heat.moved(&self.particles, &self.neighbors);
            self.heat_areas_stale = false;
        }
        if self.split_heat_list() {
            self.heat_neighbors
                .rebuild(&self.particles.position, self.search_radius());
        }
    }

    /// Radius within which [`Simulation::neighbors`] holds every pair at the current
    /// positions (after [`Simulation::update_neighbors`]), m: the search radius, or the
    /// water's kernel support with a split list.
    pub fn list_search_radius(&self) -> f64 {
        if self.split_heat_list() {
            self.density_kernel.support()
        } else {
            self.search_radius()
        }
    }

    /// The list conduction uses: [`Simulation::neighbors`], or with a split list the one
    /// built at the last heat stage (then it holds every pair within the heat support at
    /// that stage's positions).
    pub fn heat_neighbors(&self) -> &NeighborList {
        if self.split_heat_list() {
            &self.heat_neighbors
        } else {
            &self.neighbors
        }
    }

    /// Neighbours stage (only when positions moved): rebuild the Verlet list, with the
    /// Morton reordering, if a particle moved more than half the skin since the last
    /// build (or there is none); then update the heat model's position-dependent caches.
    /// Each step does this first; afterwards [`Simulation::neighbors`] holds every pair
    /// closer than [`Simulation::search_radius`] at the current positions (and perhaps
    /// more, up to [`Simulation::list_radius`] at the build's).
    pub fn update_neighbors(&mut self) {
        if !self.positions_changed {
            return;
        }
        let t0 = Instant::now();
        let n = self.particles.len();
        let v = &self.verlet;
        let valid = self.neighbors.len() == n && v.reference.len() == n;
        // The largest displacement since the build, squared, and the largest travel over
        // the next `SKIN_MIN_STEPS` (`SKIN_MIN_STEPS_GRID` without bodies) and
        // `SKIN_LIFETIME_STEPS` steps (of the mean length
        // since the build) that each particle's velocity and its constant acceleration
        // since the build predict: from `x - x0 = v t - a t^2 / 2` over the time `t`
        // since the build, the travel over a further `T` is `|v T + (v t - (x - x0))
        // T^2 / t^2|`. Accelerating water (a column collapsing from rest) outruns a skin
        // sized from its past mean speed within a few steps.
        let steps = self.steps.saturating_sub(v.built_at_step).max(1) as f64;
        let since = self.time - v.built_at_time;
        let min_steps = if self.bodies.list().is_empty() {
            SKIN_MIN_STEPS_GRID
        } else {
            SKIN_MIN_STEPS
        };
        let (t_min, t_life) = (min_steps / steps, SKIN_LIFETIME_STEPS / steps);
        let (moved2, travel_min, travel_life) = if valid {
            self.particles
                .position
                .par_iter()
                .zip(v.reference.par_iter())
                .zip(self.particles.velocity.par_iter())
                .map(|((x, x0), vel)| {
                    let dx = *x - *x0;
                    if since > 0.0 {
                        // `v t` and the acceleration term, over the time since the build.
                        let vt = *vel * since;
                        let acc = vt - dx;
                        let travel = |f: f64| (vt * f + acc * (f * f)).length();
                        (dx.length_squared(), travel(t_min), travel(t_life))
                    } else {
                        // Moved without time passing: at the mean displacement per step.
                        let m = dx.length();
                        (m * m, m * t_min, m * t_life)
                    }
                })
                .reduce(
                    || (0.0, 0.0, 0.0),
                    |a, b| (a.0.max(b.0), a.1.max(b.1), a.2.max(b.2)),
                )
        } else {
            (f64::INFINITY, 0.0, 0.0)
        };
        // Half the skin, less a relative 1e-9 so that rounding in the displacement cannot
        // let a pair within the search radius slip out of the list.
        let limit = 0.5 * v.skin * (1.0 - 1e-9);
        if moved2 > limit * limit {
            let d = self.scene.file.simulation.particle_spacing;
            // Just enough skin to last the predicted travel over `SKIN_LIFETIME_STEPS`; if
            // even the largest lasts fewer than the minimum steps, none.
            let max = NEIGHBOR_SKIN * d;
            self.verlet.skin = if travel_min <= 0.5 * max {
                (2.0 * travel_life).clamp(NEIGHBOR_SKIN_MIN * d, max)
            } else {
                0.0
            };
            self.verlet.built_at_step = self.steps;
            self.verlet.built_at_time = self.time;
            // A list without a skin is rebuilt every step; particles drift out of Morton
            // order only slowly, so such lists reorder every `REORDER_EVERY` steps.
            let reorder =
                !valid || self.verlet.skin > 0.0 || self.steps.is_multiple_of(REORDER_EVERY);
            if reorder {
                let order = morton_order(&self.particles.position, self.list_radius());
                if order.iter().enumerate().any(|(k, &i)| i as usize != k) {
                    self.particles.permute(&order);
                }
            }
            self.verlet.reference.clone_from(&self.particles.position);
            if reorder {
                self.rebuild_neighbors_from_reference();
            } else {
                self.rebuild_list();
                self.heat_areas_stale = true;
            }
        } else {
            self.heat_areas_stale = true;
        }
        self.positions_changed = false;
        self.densities_stale = true;
        self.stage_times.add(Stage::Neighbors, t0);
    }

    /// Build the neighbour list from the reference positions and rebuild the heat model's
    /// caches for the current positions. The list is a function of the reference positions
    /// and the skin alone, so this gives back the very list the run had (after a restore).
    fn rebuild_neighbors_from_reference(&mut self) {
        self.rebuild_list();
        if self.equilibrium_since_start {
            // No heat stage will read the caches (released at set-up); the step that
            // ends the equilibrium rebuilds the list, and with it them.
            self.heat_areas_stale = true;
        } else if self.neighbors.has_rows() {
            self.heat
                .set_body_frames(self.bodies.list().iter().map(|b| b.rotation()));
            self.heat.refresh(&self.particles, &self.neighbors);
            self.heat_areas_stale = false;
        } else {
            // The exposed areas wait for the next heat stage, which may never come (in
            // thermal equilibrium), and so may the rows.
            self.heat.refresh_properties(&self.particles);
            self.heat_areas_stale = true;
        }
    }

    /// Build the neighbour list from the reference positions (the heat model's caches are
    /// left alone: the particles kept their order).
    fn rebuild_list(&mut self) {
        let r = self.list_radius();
        // The water's and the densities' kernel support (plus the skin) first in each row.
        let inner = self.density_kernel.support() + self.verlet.skin;
        // A list without a skin is rebuilt at every step. If no body reads it at every
        // step, its rows wait until something needs them (the water takes its pairs from
        // the grid): they are not written at every step only to be read once.
        if self.verlet.skin == 0.0 && self.bodies.list().is_empty() {
            self.neighbors
                .rebuild_grid(&self.verlet.reference, r, inner);
        } else {
            self.neighbors
                .rebuild_split(&self.verlet.reference, r, inner);
        }
        self.neighbor_builds += 1;
    }

    /// Build the neighbour list's rows if only its grid is built
    /// ([`Simulation::neighbors`]); afterwards they hold what
    /// [`Simulation::update_neighbors`] promises.
    pub fn ensure_neighbor_rows(&mut self) {
        if !self.neighbors.has_rows() {
            self.neighbors.build_rows(&self.verlet.reference);
        }
    }

    /// [`Simulation::ensure_neighbor_rows`], booked as neighbour work.
    fn ensure_neighbor_rows_timed(&mut self) {
        if !self.neighbors.has_rows() {
            let t0 = Instant::now();
            self.ensure_neighbor_rows();
            self.stage_times.add(Stage::Neighbors, t0);
        }
    }

    /// Compute [`Particles::density`] from the current positions now, whatever is stale
    /// (the neighbour list must be current: see [`Simulation::update_neighbors`]).
    pub fn refresh_densities(&mut self) {
        self.densities_stale = true;
        self.update_densities();
    }

    /// Densities stage: SPH density `rho_i = sum_j m_j W(r_ij)` with the cubic spline of
    /// support `2 d` (Monaghan 1992), for every particle, if positions changed since the
    /// last time.
    fn update_densities(&mut self) {
        if !self.densities_stale {
            return;
        }
        let t0 = Instant::now();
        let w = self.density_kernel;
        let h2 = w.support().powi(2);
        let p = &mut self.particles;
        let nl = &self.neighbors;
        let (position, mass) = (&p.position, &p.mass);
        p.density.resize(position.len(), 0.0);
        if nl.has_rows() {
            p.density.par_iter_mut().enumerate().for_each(|(i, rho)| {
                let xi = position[i];
                let mut s = mass[i] * w.w(0.0);
                for &j in nl.within(i) {
                    let r2 = xi.distance_squared(position[j as usize]);
                    if r2 < h2 {
                        s += mass[j as usize] * w.w(r2.sqrt());
                    }
                }
                *rho = s;
            });
        } else {
            // A list with only its grid was sorted from the current positions at this
            // step, with the kernel's support as its radius (no skin): its candidates,
            // in the grid's order, are the rows' neighbours in the rows' order, so the
            // sums are those of the branch above, without writing the rows for a frame.
            let grid = nl.grid();
            let (ids, pts) = (grid.sorted_indices(), grid.sorted_points());
            p.density.par_iter_mut().enumerate().for_each(|(i, rho)| {
                let xi = position[i];
                let mut s = mass[i] * w.w(0.0);
                let mut runs = [(0, 0); MAX_RUNS];
                let nruns = grid.candidate_runs(xi, &mut runs);
                for &(a, b) in &runs[..nruns] {
                    for t in a as usize..b as usize {
                        let j = ids[t] as usize;
                        let r2 = xi.distance_squared(pts[t]);
                        if r2 < h2 && j != i {
                            s += mass[j] * w.w(r2.sqrt());
                        }
                    }
                }
                *rho = s;
            });
        }
        self.densities_stale = false;
        self.stage_times.add(Stage::Densities, t0);
    }

    /// The largest step the stages allow now, s, before clipping to frame times: the
    /// scene's `max_time_step` and the bodies' travel limit (no particle of a moving body
    /// moves more than 0.4 d per step).
    pub fn max_step(&self) -> f64 {
        let s = self
            .scene
            .file
            .simulation
            .max_time_step
            .min(self.bodies.time_step_limit());
        if !self.has_water() {
            return s;
        }
        #[cfg(feature = "gpu")]
        if let Some(g) = &self.gpu {
            return s.min(self.fluid.time_step_limit_at(g.max_speed));
        }
        s.min(self.fluid.time_step_limit(&self.particles))
    }

    /// True while any particle is water and the water flows (`[fluid] flow`).
    pub fn has_water(&self) -> bool {
        self.scene.file.fluid.flow && self.particles.phase.contains(&Phase::Water)
    }

    /// The largest speed a sound run reaches, m/s: five times the free-fall speed over the
    /// scene's height (objects, container) plus its fastest initial velocity, and 10 m/s
    /// more. Faster particles mean the pressure solve has blown up.
    pub fn speed_bound(&self) -> f64 {
        self.speed_bound
    }

    /// Check that the thermal limit is not absurd; returns the thermal step, s.
    pub fn check_time_step(&self) -> Result<f64, SimError> {
        let lim = self.heat.time_step_limit();
        let min = self.scene.file.simulation.min_time_step;
        if lim.dt < min {
            return Err(SimError::TimeStep(format!(
                "{}: the stable thermal time step is {:.3e} s, below min_time_step = {:.1e} s. \
                 It is set by {}. Lower thermal_time_scale or raise particle_spacing (or lower \
                 min_time_step if you really want this many steps).",
                self.scene.origin, lim.dt, min, lim.cause
            )));
        }
        Ok(lim.dt)
    }

    /// Length of the next step towards a target `max_dt` ahead: `max_dt` itself if the
    /// limits allow ([`Simulation::max_step`]), else equal steps up to the target. Where
    /// that division would shorten the step, the step continues the division the previous
    /// step belonged to (the time left a whole multiple of that step) while that step stays
    /// within [`STEP_SLACK`] of the limits and within `max_time_step`: re-dividing whenever
    /// the limit (which follows the water's fastest particle and largest acceleration) dips
    /// by a hair turned the last step before a frame into two halves.
    fn step_length(&self, max_dt: f64) -> f64 {
        let limit = self.max_step();
        if max_dt <= limit {
            return max_dt;
        }
        let fresh = max_dt / (max_dt / limit).ceil();
        let prev = self.fluid.dt_prev;
        if self.has_water() && fresh < prev {
            let k = (max_dt / prev).round();
            if k >= 1.0
                && (max_dt - k * prev).abs() <= 1e-6 * prev
                && prev <= limit * (1.0 + STEP_SLACK)
                && prev <= self.scene.file.simulation.max_time_step
            {
                return max_dt / k;
            }
        }
        fresh
    }

    /// Advance by one step of at most `max_dt` seconds.
    pub fn step(&mut self, max_dt: f64) -> Result<StepReport, SimError> {
        #[cfg(feature = "gpu")]
        if self.gpu.is_some() {
            return self.step_gpu(max_dt);
        }
        let dt = self.step_dt(max_dt)?;
        self.step_cpu(max_dt, dt)
    }

    /// The length of the next step towards `max_dt` ahead ([`Simulation::step_length`]),
    /// or the error that no step may be taken.
    fn step_dt(&self, max_dt: f64) -> Result<f64, SimError> {
        // DFSPH removes the water's density error within one step, with velocities of
        // about the error over the step: a sliver of a step (the clock a rounding error
        // short of a frame time) would fling the water apart.
        let sliver = SLIVER * self.time.abs().max(1.0);
        if self.has_water() && (max_dt.is_nan() || max_dt <= sliver) {
            return Err(SimError::TimeStep(format!(
                "{}: at t = {:.6} s a step of {max_dt:.3e} s was asked for; flowing water \
                 takes no step of {sliver:.0e} s or less (a rounding error short of a frame \
                 time): its pressure solve would fling it apart. Set the clock to the frame \
                 time instead, as thaw's run loop does.",
                self.scene.origin, self.time
            )));
        }
        let mech_min = self.scene.file.simulation.min_time_step;
        // Equal steps up to the next frame time rather than a short last one: the water's
        // warm start scales with `dt / dt_prev` and must not see a sliver of a step.
        let dt = self.step_length(max_dt);
        if self.has_water() && dt < mech_min && dt < max_dt {
            return Err(SimError::TimeStep(format!(
                "{}: at t = {:.6} s the water's stable time step is {dt:.3e} s, below \
                 min_time_step = {mech_min:.1e} s (CFL with cfl_factor = {}, fastest water \
                 {:.3} m/s). The water is moving implausibly fast: check object velocities \
                 and gravity, or lower min_time_step.",
                self.scene.origin,
                self.time,
                self.scene.file.fluid.cfl_factor,
                self.fluid.last.max_speed
            )));
        }
        Ok(dt)
    }

    /// [`Simulation::step`] on the CPU, with the step length `dt` towards `max_dt`.
    fn step_cpu(&mut self, max_dt: f64, dt: f64) -> Result<StepReport, SimError> {
        if self.equilibrium_since_start && !self.heat.in_equilibrium(&self.particles) {
            // A caller set temperatures: conduction needs its support in the lists.
            self.equilibrium_since_start = false;
            self.verlet.reference.clear();
            self.positions_changed = true;
        }
        self.update_neighbors();
        // Only the output reads the SPH densities: compute them in the step that ends at
        // the caller's target time (a frame), from the positions at its start, as a run
        // that computed them every step would have written.
        if dt == max_dt {
            self.update_densities();
        }

        // Heat stage (every `HEAT_EVERY` steps and at the caller's target time), over the
        // time since the last one, from the positions at this step's start.
        self.heat_pending += dt;
        let mut changes = PhaseChanges::default();
        let mut n_sub = 0;
        let heat_due = dt == max_dt || (self.steps + 1).is_multiple_of(HEAT_EVERY);
        // In thermal equilibrium the stage would change nothing (every power is exactly
        // zero): it is skipped, with its conduction list and thermal step.
        if heat_due && self.heat.in_equilibrium(&self.particles) {
            self.heat_pending = 0.0;
        } else if heat_due {
            // The conduction list and exposed areas are neighbour work, booked as such.
            let t0 = Instant::now();
            self.update_heat_inputs();
            self.stage_times.add(Stage::Neighbors, t0);
            let t0 = Instant::now();
            let interval = std::mem::take(&mut self.heat_pending);
            let split = self.split_heat_list();
            let nl = if split {
                &self.heat_neighbors
            } else {
                &self.neighbors
            };
            self.heat.update_rates(&self.particles, nl);
            let dt_th = self.check_time_step()?;
            n_sub = (interval / dt_th).ceil().max(1.0) as usize;
            let sub = interval / n_sub as f64;
            let nl = if split {
                &self.heat_neighbors
            } else {
                &self.neighbors
            };
            for _ in 0..n_sub {
                let c = self.heat.substep(&mut self.particles, nl, sub);
                changes.melted += c.melted;
                changes.frozen += c.frozen;
            }
            self.stage_times.add(Stage::Heat, t0);
            self.check_thermal_state(sub, dt_th, changes)?;
        }

        self.hand_over_phase_changes(changes);

        let fluid = if self.has_water() {
            let before = self.fluid.times;
            // The moving bodies' velocities are unknowns of the water's pressure solves
            // (strong coupling, `fluid::coupling`).
            self.bodies.coupled(dt, &mut self.coupled);
            let r = self.fluid.step_coupled(
                &mut self.particles,
                &self.neighbors,
                dt,
                &mut self.coupled,
            );
            self.add_fluid_times(before);
            self.positions_changed = true;
            self.check_mechanics(&r, dt)?;
            r
        } else {
            FluidReport::default()
        };

        // Bodies stage, with the water's pressure, friction and adhesion on the solid
        // particles (Akinci et al. 2012).
        if !self.bodies.list().is_empty() {
            self.ensure_neighbor_rows_timed();
        }
        let t0 = Instant::now();
        let water_forces = fluid.particles > 0;
        let forces = water_forces.then_some(self.fluid.solid_force.as_slice());
        let coupled: &[crate::fluid::CoupledBody] = if water_forces { &self.coupled } else { &[] };
        let bodies = self
            .bodies
            .step_with(
                &mut self.particles,
                &self.neighbors,
                dt,
                forces.map(crate::bodies::WaterLoad::PerParticle),
                coupled,
            )
            .map_err(|m| bodies_failed(self.time, &m))?;
        self.positions_changed |= bodies.moved;
        self.stage_times.add(Stage::Bodies, t0);

        self.time += dt;
        self.steps += 1;
        self.thermal_substeps += n_sub as u64;
        // Particles that left the domain are retired (the neighbour list is rebuilt, and
        // booked, only when some did).
        self.retire_escaped();
        if fluid.particles > 0 {
            let t = &mut self.solver_totals;
            t.fluid_steps += 1;
            t.density_iterations += u64::from(fluid.density_iterations);
            t.divergence_iterations += u64::from(fluid.divergence_iterations);
        }
        Ok(StepReport {
            dt,
            thermal_substeps: n_sub,
            phase_changes: changes,
            fluid,
        })
    }

    /// Melting hand-over before the water moves: a particle that melted leaves its body
    /// with the body's velocity at its place and joins this step's fluid solve with it
    /// (handing it over after the fluid step threw away that step's pressure impulse);
    /// frozen ones join bodies ([`Bodies::update_membership`]). Nothing without changes.
    pub(crate) fn hand_over_phase_changes(&mut self, changes: PhaseChanges) {
        if changes.melted > 0 || changes.frozen > 0 {
            self.ensure_neighbor_rows_timed();
            let t0 = Instant::now();
            let m = self
                .bodies
                .update_membership(&mut self.particles, &self.neighbors);
            self.positions_changed |= m.joined > 0;
            if m.drained > 0 {
                // Meltwater moved out from under its body: the water's lists are rebuilt
                // before it moves.
                self.verlet.reference.clear();
                self.positions_changed = true;
                self.update_neighbors();
            }
            self.stage_times.add(Stage::Bodies, t0);
        }
    }

    /// Retire the particles outside [`Simulation::domain`] ([`crate::domain`]): water and
    /// other particles of no body one by one, a body once none of its particles is inside
    /// (a fixed body never). They are recorded in [`Simulation::retired`] and removed from
    /// the arrays; the neighbour list is rebuilt for those that remain. Returns how many
    /// left. Costs one pass over the positions when none did.
    pub fn retire_escaped(&mut self) -> usize {
        if !self.positions_changed {
            return 0;
        }
        let dom = self.domain;
        let p = &self.particles;
        let out = |i: usize| !inside(&dom, p.position[i]);
        if !(0..p.len()).into_par_iter().any(out) {
            return 0;
        }
        let bodies = self.bodies.list();
        let mut kept_body: Vec<bool> = bodies.iter().map(|b| b.fixed).collect();
        for i in 0..p.len() {
            if let Ok(b) = usize::try_from(p.body[i])
                && !out(i)
            {
                kept_body[b] = true;
            }
        }
        let leaves = |i: usize| match usize::try_from(p.body[i]) {
            Ok(b) => !kept_body[b],
            Err(_) => out(i),
        };
        let mut gone: Vec<usize> = (0..p.len()).filter(|&i| leaves(i)).collect();
        if gone.is_empty() {
            return 0;
        }
        gone.sort_unstable_by_key(|&i| p.id[i]);
        for &i in &gone {
            let melted = match p.phase[i] {
                Phase::Water => p.mass[i] * p.beta[i],
                Phase::Ice | Phase::Snow => p.mass[i] * p.beta[i],
                Phase::Rigid => 0.0,
            };
            self.retired.push(RetiredParticle {
                id: p.id[i],
                object: p.object[i],
                phase: p.phase[i],
                time: self.time,
                position: p.position[i],
                velocity: p.velocity[i],
                mass: p.mass[i],
                energy: if p.has(i, flags::FIXED_TEMPERATURE) {
                    0.0
                } else {
                    p.mass[i] * p.enthalpy[i]
                },
                melted_mass: melted,
            });
        }
        let keep: Vec<u32> = (0..p.len())
            .filter(|&i| !leaves(i))
            .map(|i| i as u32)
            .collect();
        let gone_bodies: Vec<bool> = kept_body.iter().map(|&k| !k).collect();
        self.particles.permute(&keep);
        self.bodies.retire(&mut self.particles, &gone_bodies);
        // Everything indexed by particle is rebuilt for the particles that remain.
        self.verlet.reference.clear();
        self.neighbors = NeighborList::default();
        self.positions_changed = true;
        self.update_neighbors();
        gone.len()
    }

    /// Book the fluid's time since `before` under the stages it belongs to.
    fn add_fluid_times(&mut self, before: FluidTimes) {
        let now = self.fluid.times;
        let t = &mut self.stage_times.0;
        t[Stage::Neighbors as usize] += now.neighbors - before.neighbors;
        t[Stage::Densities as usize] += now.densities - before.densities;
        t[Stage::Forces as usize] += now.forces - before.forces;
        t[Stage::Pressure as usize] += now.pressure - before.pressure;
        t[Stage::Integration as usize] += now.integration - before.integration;
    }

    /// Stop on a non-finite position or velocity, a speed beyond
    /// [`Simulation::speed_bound`], or a density error that exploded, naming the quantity,
    /// the particle and the likely cause.
    fn check_mechanics(&self, r: &FluidReport, dt: f64) -> Result<(), SimError> {
        let p = &self.particles;
        let bound = self.speed_bound;
        let dom = self.domain;
        // A particle outside the domain is retired at the end of this step, whatever its
        // speed (it left the scene: nothing there can hold it).
        let bad = |i: usize| {
            let (x, v) = (p.position[i], p.velocity[i]);
            !x.is_finite() || !v.is_finite() || (v.length() > bound && inside(&dom, x))
        };
        let spec = &self.scene.file.fluid;
        let advice = format!(
            "the pressure solve is not keeping up: lower max_time_step (now {} s) or \
             fluid.cfl_factor (now {}), or raise fluid.max_iterations (now {})",
            self.scene.file.simulation.max_time_step, spec.cfl_factor, spec.max_iterations
        );
        let t = self.time + dt;
        if let Some(i) = (0..p.len()).into_par_iter().find_first(|&i| bad(i)) {
            let (x, v) = (p.position[i], p.velocity[i]);
            let (quantity, value) = if !x.is_finite() {
                ("position", format!("{x:?} m"))
            } else if !v.is_finite() {
                ("velocity", format!("{v:?} m/s"))
            } else if self.isolated(i) {
                // Nothing within two spacings: no pressure acts on it, so it is falling (or
                // flying) freely, and only the domain can stop it.
                return Err(SimError::Unstable(format!(
                    "at t = {t:.6} s (step {}) particle {} ({} of {}) at ({:.4}, {:.4}, {:.4}) m \
                     moves at {:.3} m/s, beyond the {bound:.3} m/s this scene can plausibly \
                     reach, with no other particle within two spacings: it is in free flight \
                     far from the scene, not pushed by the water's pressure. The simulation \
                     domain (min {:?}, max {:?} m) is too large to retire it before then: \
                     shrink [simulation] domain_min / domain_max, or leave them out for the \
                     default",
                    self.steps + 1,
                    p.id[i],
                    p.phase[i].name(),
                    self.scene.object_name(p.object[i] as usize),
                    x.x,
                    x.y,
                    x.z,
                    v.length(),
                    dom.min.to_array(),
                    dom.max.to_array(),
                )));
            } else {
                (
                    "speed",
                    format!(
                        "{:.3} m/s, beyond the {bound:.3} m/s this scene can plausibly reach",
                        v.length()
                    ),
                )
            };
            return Err(SimError::Unstable(format!(
                "at t = {t:.6} s (step {}, dt = {dt:.3e} s) the {quantity} of particle {} ({} of \
                 {}) is {value}; likely cause: {advice}",
                self.steps + 1,
                p.id[i],
                p.phase[i].name(),
                self.scene.object_name(p.object[i] as usize),
            )));
        }
        if r.density_error > DENSITY_ERROR_BLOWUP {
            return Err(SimError::Unstable(format!(
                "at t = {t:.6} s (step {}, dt = {dt:.3e} s) the mean density error of the water \
                 is {:.2} % after {} iterations (tolerance {:.3} %); likely cause: {advice}",
                self.steps + 1,
                100.0 * r.density_error,
                r.density_iterations,
                100.0 * spec.max_density_error
            )));
        }
        Ok(())
    }

    /// True when no other particle lies within two particle spacings of particle `i` (a
    /// scan of every particle: for diagnostics only).
    fn isolated(&self, i: usize) -> bool {
        let p = &self.particles;
        let r2 = (2.0 * self.scene.file.simulation.particle_spacing).powi(2);
        let x = p.position[i];
        !(0..p.len())
            .into_par_iter()
            .any(|j| j != i && x.distance_squared(p.position[j]) < r2)
    }

    /// The temperatures a sound run stays within, K: those of the scene (air, ground,
    /// objects) widened on each side by ten times their spread, and by at least 100 K, and
    /// never below 0 K. Conduction and exchange move temperatures between the scene's (up to
    /// small overshoots of the explicit update), so a particle outside has blown up.
    pub fn temperature_bounds(&self) -> (f64, f64) {
        let f = &self.scene.file;
        let temps = f
            .objects
            .iter()
            .map(|o| o.temperature)
            .chain([f.air.temperature])
            .chain(f.ground.as_ref().map(|g| g.temperature));
        let (lo, hi) = temps.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), t| {
            (lo.min(t), hi.max(t))
        });
        let margin = (10.0 * (hi - lo)).max(100.0);
        ((lo - margin).max(0.0), hi + margin)
    }

    /// Stop on a non-finite enthalpy or temperature, or a temperature outside
    /// [`Simulation::temperature_bounds`], naming the quantity, the particle and the likely
    /// cause. `sub` is the thermal sub-step just taken, `limit` its stability limit at the
    /// start of the step, s, and `changes` the phase changes during the step.
    fn check_thermal_state(
        &self,
        sub: f64,
        limit: f64,
        changes: PhaseChanges,
    ) -> Result<(), SimError> {
        let p = &self.particles;
        let (lo, hi) = self.temperature_bounds();
        let bad = |i: usize| {
            let t = p.temperature[i];
            !p.enthalpy[i].is_finite() || !t.is_finite() || t < lo || t > hi
        };
        let Some(i) = (0..p.len()).into_par_iter().find_first(|&i| bad(i)) else {
            return Ok(());
        };
        let (quantity, value) = if !p.enthalpy[i].is_finite() {
            ("specific enthalpy", format!("{} J/kg", p.enthalpy[i]))
        } else if !p.temperature[i].is_finite() {
            ("temperature", format!("{} K", p.temperature[i]))
        } else {
            (
                "temperature",
                format!(
                    "{} K, outside the {lo:.2} to {hi:.2} K that heat exchange between the \
                     scene's temperatures can plausibly reach",
                    p.temperature[i]
                ),
            )
        };
        let x = p.position[i];
        let s = &self.scene.file.simulation;
        let cause = if sub > limit {
            format!(
                "the thermal step {sub:.3e} s exceeds the stable {limit:.3e} s; lower \
                 max_time_step or thermal_time_scale"
            )
        } else if changes.melted + changes.frozen > 0 {
            // The limit was computed for the phases at the start of the step; a particle
            // that froze (water to ice) conducts several times faster than before.
            format!(
                "{} particles froze and {} melted during this step, which changes their \
                 conduction rates, and the thermal sub-step {sub:.3e} s was sized for the \
                 phases before (stable limit then {limit:.3e} s); lower max_time_step or \
                 thermal_time_scale",
                changes.frozen, changes.melted
            )
        } else {
            format!(
                "the thermal step {sub:.3e} s was within its stability limit {limit:.3e} s, so \
                 an extreme parameter: thermal_time_scale = {}, air temperature {} K, ground \
                 temperature, or a [materials] override (conductivity, specific_heat, \
                 heat_transfer_coefficient)",
                s.thermal_time_scale, self.scene.file.air.temperature
            )
        };
        Err(SimError::Unstable(format!(
            "at the end of the step from t = {:.6} s the {quantity} of particle {} ({} of {}, \
             at ({:.4}, {:.4}, {:.4}) m) is {value}; likely cause: {cause}",
            self.time,
            p.id[i],
            p.phase[i].name(),
            self.scene.object_name(p.object[i] as usize),
            x.x,
            x.y,
            x.z
        )))
    }

    /// The state a checkpoint stores, with the writer's `writer` state.
    /// The state a checkpoint holds, borrowed (see [`CheckpointView`]).
    pub fn checkpoint_view<'a>(&'a self, writer: &'a WriterState) -> CheckpointView<'a> {
        CheckpointView {
            particles: &self.particles,
            time: self.time,
            steps: self.steps,
            thermal_substeps: self.thermal_substeps,
            heat_pending: self.heat_pending,
            heat_totals: self.heat.totals,
            fluid_dt_prev: self.fluid.dt_prev,
            fluid_max_acceleration: self.fluid.max_acceleration,
            bodies: self.bodies.state(),
            verlet: &self.verlet,
            retired: &self.retired,
            writer,
        }
    }

    /// Continue from a checkpoint of this scene: take its particles, clocks and heat totals,
    /// and rebuild the neighbour list from the positions of its last build (it holds them)
    /// and the caches from the particles, so the list is the one the interrupted run had
    /// and the next rebuild comes when it would have come: the next step is the one the
    /// interrupted run would have taken. Returns the writer's state.
    pub fn restore(&mut self, state: CheckpointState) -> Result<WriterState, CheckpointError> {
        let p = &state.particles;
        let n = p.len();
        let lengths = [
            p.velocity.len(),
            p.mass.len(),
            p.volume.len(),
            p.density.len(),
            p.enthalpy.len(),
            p.temperature.len(),
            p.beta.len(),
            p.phase.len(),
            p.snow_content.len(),
            p.body.len(),
            p.object.len(),
            p.flags.len(),
            p.id.len(),
            p.warm_density.len(),
            p.warm_divergence.len(),
            p.rest_excess.len(),
        ];
        let objects = self.scene.file.objects.len();
        let bodies = state.bodies.bodies.len();
        let initial = self.initial_particles;
        let retired = state.retired.particles.len();
        if n + retired != initial
            || lengths.iter().any(|&l| l != n)
            || p.object.iter().any(|&o| o as usize >= objects)
            || state.bodies.local.len() != initial
            || p.id.iter().any(|&i| i as usize >= initial)
            || p.body.iter().any(|&b| b >= 0 && b as usize >= bodies)
            || (state.verlet.reference.len() != n && !state.verlet.reference.is_empty())
            || !(state.verlet.skin >= 0.0 && state.verlet.skin.is_finite())
            || !(state.heat_pending >= 0.0 && state.heat_pending.is_finite())
        {
            return Err(CheckpointError::Inconsistent(format!(
                "it holds {n} particles and {retired} retired ones (or arrays of other \
                 lengths), {} makes {initial}",
                self.scene.origin,
            )));
        }
        self.particles = state.particles;
        self.time = state.time;
        self.steps = state.steps;
        self.thermal_substeps = state.thermal_substeps;
        self.heat_pending = state.heat_pending;
        self.heat.totals = state.heat_totals;
        self.fluid.dt_prev = state.fluid_dt_prev;
        self.fluid.max_acceleration = state.fluid_max_acceleration;
        self.bodies.set_state(state.bodies);
        self.verlet = state.verlet;
        self.retired = state.retired;
        // As the interrupted run had it (it ends only when temperatures were set).
        self.equilibrium_since_start &= self.heat.in_equilibrium(&self.particles);
        if self.verlet.reference.len() == n {
            self.rebuild_neighbors_from_reference();
        }
        // The next step checks the displacements since the build (its last step may have
        // moved particles), as the interrupted run would have; densities follow at the
        // next frame.
        self.positions_changed = true;
        self.densities_stale = true;
        #[cfg(feature = "gpu")]
        if let Some(g) = &mut self.gpu {
            g.invalidate();
        }
        Ok(state.writer)
    }

    /// The device the water's step runs on, for run.json: `"cpu"`, or the GPU adapter's
    /// name, backend, driver and type.
    pub fn device_json(&self) -> serde_json::Value {
        #[cfg(feature = "gpu")]
        if let Some(g) = &self.gpu {
            return g.device().describe();
        }
        serde_json::Value::from("cpu")
    }

    /// Before the particle arrays are changed between steps ([`crate::coupling`]): bring
    /// them up to the GPU backend's state, which takes them back from the arrays at the
    /// next step. Does nothing on the CPU backend.
    pub(crate) fn prepare_particle_change(&mut self) -> Result<(), SimError> {
        self.sync_device()?;
        #[cfg(feature = "gpu")]
        if let Some(g) = &mut self.gpu {
            g.invalidate();
        }
        Ok(())
    }

    /// Bring the CPU's particle arrays up to the device's state (the GPU backend keeps
    /// them there between frames): before reading them, or writing a checkpoint, between
    /// frames. Does nothing on the CPU backend.
    pub fn sync_device(&mut self) -> Result<(), SimError> {
        #[cfg(feature = "gpu")]
        self.sync_from_gpu()?;
        Ok(())
    }

    /// Statistics of the current state.
    pub fn stats(&self, frame: u64) -> FrameStats {
        FrameStats::compute(self, frame)
    }
}

/// The error of a bodies stage that failed at time `t`, s, with message `m` (both backends).
pub(crate) fn bodies_failed(t: f64, m: &str) -> SimError {
    SimError::Unstable(format!(
        "at t = {t:.6} s: {m}; likely cause: a time step too large for the forces (lower \
         max_time_step)"
    ))
}
