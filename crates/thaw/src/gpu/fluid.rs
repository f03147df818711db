//! The water's step on the device: buffers, pipelines and the encoding of one step.
//!
//! The particle state (positions relative to the scene's centre, velocities, the solves'
//! warm starts) stays in device buffers between steps; a step reads back only its control
//! words (iterations, errors, the largest speed and acceleration, flags), and a frame the
//! particle arrays ([`GpuFluid::read_back`]). The stages and their shaders:
//!
//! | stage | shader | CPU counterpart |
//! | --- | --- | --- |
//! | counting sort by grid cell | `neighbors.wgsl` | [`crate::neighbors`] |
//! | densities, DFSPH factors, neighbour rows | `density.wgsl` | `Fluid::gather`, `Fluid::densities` |
//! | divergence and density solves | `dfsph.wgsl` | `Fluid::solve` |
//! | non-pressure forces, XSPH | `forces.wgsl` | `Fluid::accelerate`, `Fluid::smooth_velocities` |
//! | the water's force on each solid particle | `forces.wgsl` (`solid_reactions`) | `Fluid::solid_reactions` |
//! | moving bodies coupled to both solves | `couple.wgsl` | `fluid::coupling` (`Fluid::step_coupled`) |
//! | integration, confinement | `integrate.wgsl` | `Fluid::step`, `Fluid::confine` |
//! | fixed-order reductions | `reduce.wgsl` | [`crate::sum`] |
//! | heat: exposed faces, surface corrections, conduction, exchange, enthalpy | `heat.wgsl` | [`crate::thermal`] |
//!
//! The ground and container walls (`boundary.wgsl`) are the CPU's [`crate::fluid::boundary`].

use super::{GpuDevice, GpuError};
use crate::fluid::{self, CoupledBody};
use crate::materials::Phase;
use crate::particles::{Particles, flags};
use crate::thermal::{ParticleHeatConstants, WaterHeatConstants, exchange};
use glam::DVec3;
use wgpu::util::DeviceExt;

const COMMON: &str = include_str!("common.wgsl");
/// The grid's cell and bucket functions, shared with `bodies.wgsl`.
pub(crate) const HASH: &str = include_str!("hash.wgsl");
const BOUNDARY: &str = include_str!("boundary.wgsl");

/// Water neighbours a particle may have on the device (`MAXN` in `common.wgsl`); more
/// stops the run with an error naming it.
pub const MAX_NEIGHBORS: u64 = 64;
/// Scalar and vector fields of `common.wgsl` (`N_SCALAR_FIELDS`, `N_VECTOR_FIELDS`).
const SCALAR_FIELDS: u64 = 15;
const VECTOR_FIELDS: u64 = 21;
/// The solids' reactions (`V_SOLIDF` of `common.wgsl`).
const V_SOLIDF: u64 = 12;
const F_RHO: u64 = 0;
const F_ALPHA: u64 = 1;
const F_WDIV: u64 = 6;
const F_WDEN: u64 = 7;
const F_DOUT: u64 = 8;
const F_EXCESS: u64 = 14;
/// Heat fields (`N_HEAT_FIELDS`, `H_*` in `common.wgsl`).
const HEAT_FIELDS: u64 = 35;
const H_BODY: u64 = 27;
const H_ALB: u64 = 28;
const H_EMI: u64 = 29;
/// The first of the radiating areas `A_faces`, `A_sky`, `A_sun` (`H_RF .. H_RF + 2`).
const H_RF: u64 = 30;
const H_S: u64 = 0;
const H_T: u64 = 1;
const H_VOL: u64 = 2;
const H_FIXED: u64 = 3;
const H_KIND: u64 = 19;
const H_K: u64 = 20;
const H_C: u64 = 21;
const H_HA: u64 = 22;
const H_HG: u64 = 23;
const H_HC: u64 = 24;
const H_ALPHA: u64 = 25;
const H_RB: u64 = 26;
/// `KIND_*` of `common.wgsl`.
const KIND_WATER: f32 = 0.0;
const KIND_MELTS: f32 = 1.0;
const KIND_RIGID: f32 = 2.0;
/// Thermal sub-steps encoded per submission (their sums are read back after each).
const SUBSTEPS_PER_SUBMIT: usize = 64;
/// Words of one sub-step's sums (`SUM_WORDS` of `common.wgsl`): air, ground, container,
/// sources, radiation, and three unused.
const SUM_WORDS: usize = 8;
/// The sums of the ledger a sub-step reports (`GpuHeatReport::sums`).
pub const LEDGER_SUMS: usize = 5;
/// A second-moment tensor within this of the identity marks a full neighbourhood on the
/// device (the CPU's 1e-9 in double precision; the device's sums of a lattice
/// neighbourhood round to a few 1e-7).
const FULL_NEIGHBOURHOOD_TOLERANCE_F32: f32 = 1e-5;
/// Control words (`C_*` in `common.wgsl`).
const CONTROL_WORDS: usize = 26;
const C_FLAGS: usize = 7;
const C_HEAT_RC: usize = 11;
const C_HEAT_RN: usize = 12;
const C_HEAT_SUB: usize = 13;
const C_MELTED: usize = 14;
const C_RC_ARG: usize = 15;
const C_FROZEN: usize = 16;
/// The lower corner of the box of the occupied cells of radiation's grid (`C_OCC_LO`;
/// `C_OCC_HI` after it).
const C_OCC_LO: usize = 17;
const PH_DIV: u32 = 1;
const PH_DONE: u32 = 5;
/// Flags of the control word `C_FLAGS`.
pub const FLAG_BAD: u32 = 1;
pub const FLAG_OUTSIDE: u32 = 2;
pub const FLAG_OVERFLOW: u32 = 4;
/// A temperature non-finite or outside the plausible bounds after a heat stage.
pub const FLAG_HEAT: u32 = 8;
/// Water reached its melting point with freezing on (freezing is not on the device).
pub const FLAG_FREEZE: u32 = 16;
/// Ice or snow melted in a heat stage (`GpuHeatReport::melted` of them).
pub const FLAG_MELT: u32 = 32;
/// A water particle touched more coupled bodies than the device holds per particle (4).
pub const FLAG_BODIES: u32 = 64;
/// Vectors of a coupled body's record (`CB` of `common.wgsl`), and the impulse's
/// (`CB_P`, `CB_L` after it).
const CB: u64 = 17;
const CB_P: u64 = 10;
/// Iterations of an unfinished solve encoded per further submission. The first
/// submission of a step encodes one more iteration of each solve than the previous step
/// took (their counts change slowly): passes past a solve's end do nothing, and a solve
/// that needs more gets another submission.
const ITERATIONS_PER_SUBMIT: u32 = 4;

/// The uniform parameters of the shaders: `Params` of `common.wgsl`, field by field.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, bytemuck::Pod, bytemuck::Zeroable)]
struct Params {
    gravity: [f32; 4],
    cont_min: [f32; 4],
    cont_max: [f32; 4],
    dom_min: [f32; 4],
    dom_max: [f32; 4],
    n: u32,
    table_mask: u32,
    max_iterations: u32,
    has_container: u32,
    has_ground: u32,
    min_neighbors: u32,
    full_iters: u32,
    min_den_iters: u32,
    h: f32,
    d: f32,
    dt: f32,
    warm_ratio: f32,
    ground: f32,
    rest_density: f32,
    kernel_k: f32,
    kernel_l: f32,
    nu: f32,
    nub: f32,
    gamma: f32,
    beta_wall: f32,
    kw: f32,
    cf: f32,
    pin: f32,
    xsph: f32,
    tol_div: f32,
    tol_den: f32,
    alpha_eps: f32,
    speed_bound: f32,
    coh_k: f32,
    coh_c: f32,
    adh_k: f32,
    vb: f32,
    relax: f32,
    confine: f32,
    interf_eps2: f32,
    boundary_pressure: f32,
    heat_formulation: u32,
    heat_reach: u32,
    freezing: u32,
    has_cont_heat: u32,
    has_heat_ground: u32,
    hh: f32,
    lap_c: f32,
    lap_gamma: f32,
    sdt: f32,
    sf: f32,
    k_w: f32,
    c_w: f32,
    alpha_w: f32,
    h_air: f32,
    h_ground: f32,
    h_cont: f32,
    rate_bound: f32,
    t_air: f32,
    t_ground: f32,
    t_cont: f32,
    t_melt: f32,
    t_lo: f32,
    t_hi: f32,
    rc2: f32,
    rp2: f32,
    cone_cos: f32,
    ground_tol: f32,
    full_tol: f32,
    heat_ground: f32,
    k_ice: f32,
    c_ice: f32,
    alpha_ice: f32,
    hc_min: [f32; 4],
    hc_max: [f32; 4],
    ice_h: [f32; 4],
    n_water: u32,
    has_solids: u32,
    beta_solid: f32,
    kice: f32,
    latent: f32,
    c_prev_scale: f32,
    solid_bp: f32,
    melt_decay: f32,
    sun: [f32; 4],
    rad: [f32; 4],
    rad_mat: [f32; 4],
    rad_cmin: [f32; 4],
    rad_cmax: [f32; 4],
    has_radiation: u32,
    has_sun: u32,
    sky_is_air: u32,
    has_rad_walls: u32,
    heat_slots: u32,
    pad: [u32; 3],
}

// The uniform's layout of `common.wgsl` rounds its size to 16 bytes.
const _: () = assert!(std::mem::size_of::<Params>().is_multiple_of(16));

/// What one device step reported.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct GpuStepReport {
    pub divergence_iterations: u32,
    pub density_iterations: u32,
    /// Mean density error after the density solve.
    pub density_error: f64,
    /// Largest non-pressure acceleration, m/s^2.
    pub max_acceleration: f64,
    /// Largest speed after the step, m/s.
    pub max_speed: f64,
    /// `FLAG_*` bits.
    pub flags: u32,
    /// Force of the water on the ground and container walls, N ([`fluid::Fluid::wall_force`]).
    pub wall_force: DVec3,
}

/// What a heat stage's sub-steps reported.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct GpuHeatReport {
    /// Each sub-step's powers from the air, the ground, the container, the held
    /// particles and radiation, W, in the sub-steps' order.
    pub sums: Vec<[f64; LEDGER_SUMS]>,
    /// `FLAG_*` bits.
    pub flags: u32,
    /// Particles that melted (ice or snow that became water, `FLAG_MELT`).
    pub melted: u32,
    /// Particles that froze (water that became ice, `FLAG_FREEZE`).
    pub frozen: u32,
}

/// The largest stability rates of the particles not held at a fixed temperature, 1/s
/// (`S_f`-scaled, as [`crate::thermal::HeatModel::time_step_limit`] takes them).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct GpuHeatRates {
    pub conduction: f64,
    pub newton: f64,
    /// The first particle of the largest conduction rate (none when it is zero).
    pub limiting: Option<usize>,
}

/// The heat stage's scene-wide constants (the water's, also for particles that melt into
/// it), from the CPU's [`crate::thermal::HeatModel`].
#[derive(Clone, Copy, Debug)]
pub struct HeatSetup {
    pub water: WaterHeatConstants,
    /// Particle spacing, m.
    pub spacing: f64,
    /// The ground plane's height, m, if any.
    pub ground: Option<f64>,
    /// The container's corners, m, if any (its faces count, exchanging heat or not).
    pub container: Option<(DVec3, DVec3)>,
    /// Temperatures outside these stop the run (`Simulation::temperature_bounds`), K.
    pub temperature_bounds: (f64, f64),
    /// Sun, sky and the walls that shade, and the temperature of the stability rate's
    /// longwave coefficient (`HeatModel::radiation_reference_temperature`), K; `None`
    /// without `[sun]` and `[sky]`.
    pub radiation: Option<(crate::thermal::radiation::RadiationParams, f64)>,
}

/// The scene's constants of the water's step, as the CPU's [`fluid::Fluid`] has them.
#[derive(Clone, Copy, Debug)]
pub struct SceneConstants {
    /// The scene's centre, m, a multiple of the spacing: positions on the device are
    /// relative to it.
    pub centre: DVec3,
    /// Domain, m (particles outside are retired by the CPU).
    pub domain: crate::geometry::Aabb,
    /// Speed no particle of a sound run reaches, m/s.
    pub speed_bound: f64,
}

struct Buffers {
    n: u64,
    table: u64,
    /// Slots of each particle's rows in `nbj` and `nbf`: the water's neighbours and,
    /// with the heat stage on, its heat neighbours.
    slots: u64,
    pos: wgpu::Buffer,
    vel: wgpu::Buffer,
    sf: wgpu::Buffer,
    vf: wgpu::Buffer,
    ints: wgpu::Buffer,
    cells: wgpu::Buffer,
    ctl: wgpu::Buffer,
    ctl_staging: wgpu::Buffer,
    staging: wgpu::Buffer,
    hf: wgpu::Buffer,
    /// The coupled bodies' records (`cb`), at least one.
    cb: wgpu::Buffer,
    /// Every bound storage buffer in binding order (from 1), to bind a new `cb`.
    bound: Vec<wgpu::Buffer>,
    bind: wgpu::BindGroup,
}

struct Pipelines {
    map: Vec<(&'static str, wgpu::ComputePipeline)>,
}

impl Pipelines {
    fn get(&self, name: &str) -> &wgpu::ComputePipeline {
        // Every name used below is in STAGES: a missing one is a bug of this file.
        match self.map.iter().find(|(n, _)| *n == name) {
            Some((_, p)) => p,
            None => panic!("no compute pipeline {name}"),
        }
    }
}

/// Each stage's shader and its entry points.
const STAGES: [(&str, &str, &[&str]); 8] = [
    (
        "neighbors",
        include_str!("neighbors.wgsl"),
        &[
            "grid_count",
            "scan_blocks",
            "scan_top",
            "scan_add",
            "grid_scatter",
            "grid_sort",
        ],
    ),
    ("density", include_str!("density.wgsl"), &["densities"]),
    (
        "dfsph",
        include_str!("dfsph.wgsl"),
        &[
            "div_warm",
            "div_apply_total",
            "div_coef",
            "div_apply_iter",
            "den_warm",
            "den_apply_total",
            "den_coef",
            "den_apply_iter",
            "div_finish",
            "den_finish",
        ],
    ),
    (
        "forces",
        include_str!("forces.wgsl"),
        &[
            "copy_vs_vt",
            "copy_vt_vs",
            "forces",
            "xsph",
            "forces_done",
            "solid_reactions",
        ],
    ),
    ("integrate", include_str!("integrate.wgsl"), &["integrate"]),
    (
        "couple",
        include_str!("couple.wgsl"),
        &[
            "body_gain",
            "body_sum_divc",
            "body_sum_denc",
            "body_sum_c",
            "body_update_div_warm",
            "body_update_div",
            "body_update_den_warm",
            "body_update_den",
            "body_follow_div_warm",
            "body_follow_div",
            "body_follow_den_warm",
            "body_follow_den",
        ],
    ),
    (
        "reduce",
        include_str!("reduce.wgsl"),
        &[
            "reduce_err",
            "reduce_amag",
            "reduce_speed",
            "amax_finish",
            "vmax_finish",
            "reduce_wall_x",
            "reduce_wall_y",
            "reduce_wall_z",
            "wall_x_finish",
            "wall_y_finish",
            "wall_z_finish",
        ],
    ),
    (
        "heat",
        include_str!("heat.wgsl"),
        &[
            "heat_geometry",
            "heat_pairs",
            "heat_powers",
            "heat_update",
            "heat_reduce_rates",
            "heat_rates_finish",
            "heat_rate_argmax",
            "heat_reduce_sums",
            "heat_sums_finish",
            "occupancy_bounds",
            "radiation_geometry",
        ],
    ),
];

/// Bindings of `common.wgsl` (the storage buffers, one fewer, `need` of `gpu::open`).
pub(crate) const BINDINGS: u32 = 16;

/// The water's solver on the device.
pub struct GpuFluid {
    dev: GpuDevice,
    layout: wgpu::BindGroupLayout,
    pipelines: Pipelines,
    params_buf: wgpu::Buffer,
    params: Params,
    bufs: Option<Buffers>,
    consts: SceneConstants,
    /// False until the particles are on the device, and after [`GpuFluid::invalidate`].
    uploaded: bool,
    /// The largest water speed at the start of the next step, m/s (for its CFL limit).
    pub max_speed: f64,
    /// Iterations of the last step's solves (divergence, density).
    last_iterations: (u32, u32),
    /// True when the particles on the device are out of thermal equilibrium, so that the
    /// heat stage runs (set at the upload: a scene in equilibrium stays so).
    heat_on: bool,
    /// `L` of the water, J/kg: the device holds `e - L`.
    latent_heat: f64,
    /// `S_f`.
    thermal_time_scale: f64,
    /// `fluid`'s `MELT_RELAXATION_TIME`, s.
    melt_relaxation_time: f64,
    /// True when the grid was built from the current positions by a heat stage, so the
    /// step that follows it reuses it.
    grid_fresh: bool,
    /// The bodies' rotations as [`GpuFluid::set_body_frames`] uploads them (reused).
    frames_scratch: Vec<[f32; 4]>,
    /// Records of bodies coupled to the solves ([`GpuFluid::set_coupled`]); 0: none.
    coupled: u32,
    /// Which bodies the particles' coupling codes on the device are for (those that
    /// moved at the last [`GpuFluid::set_coupled`]); `None` after an upload, which resets
    /// the codes. Unchanged, the codes are not written again.
    coupled_codes: Option<Vec<bool>>,
}

/// Slots of each particle's list of heat neighbours (`heat_pairs`): the lattice's
/// neighbours within a heat support of `spacings` particle spacings, 1.4 times over (for
/// compressed or jittered water) and 8 more; none (every particle summed by a search of
/// the grid, the same sum) when that is more than 256, as for a support of 4 spacings
/// and more, whose lists would hold too few of the particles to pay.
fn heat_slots(spacings: f64) -> u32 {
    let r = spacings.ceil() as i64;
    let s2 = spacings * spacings;
    let mut lattice = 0u32;
    for i in -r..=r {
        for j in -r..=r {
            for k in -r..=r {
                let q = (i * i + j * j + k * k) as f64;
                if q > 0.0 && q < s2 {
                    lattice += 1;
                }
            }
        }
    }
    let slots = (1.4 * f64::from(lattice)).ceil() as u32 + 8;
    if slots > 256 { 0 } else { slots }
}

/// A particle's kind on the device (`H_KIND`).
fn kind_of(phase: Phase, c: &ParticleHeatConstants) -> f32 {
    match phase {
        Phase::Water => KIND_WATER,
        _ if c.melts => KIND_MELTS,
        _ => KIND_RIGID,
    }
}

fn ceil_div(a: u64, b: u64) -> u32 {
    a.div_ceil(b) as u32
}

impl GpuFluid {
    /// Compile the shaders and set the scene's constants (`fluid`'s parameters, the walls).
    pub fn new(
        dev: GpuDevice,
        fluid: &fluid::Fluid,
        heat: &HeatSetup,
        consts: SceneConstants,
    ) -> Result<GpuFluid, GpuError> {
        let device = &dev.device;
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let entries: Vec<wgpu::BindGroupLayoutEntry> = (0..BINDINGS)
            .map(|b| wgpu::BindGroupLayoutEntry {
                binding: b,
                visibility: wgpu::ShaderStages::COMPUTE,
                ty: wgpu::BindingType::Buffer {
                    ty: if b == 0 {
                        wgpu::BufferBindingType::Uniform
                    } else {
                        wgpu::BufferBindingType::Storage { read_only: false }
                    },
                    has_dynamic_offset: false,
                    min_binding_size: None,
                },
                count: None,
            })
            .collect();
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("thaw water"),
            entries: &entries,
        });
        let pl = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("thaw water"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let mut map = Vec::new();
        for (name, src, points) in STAGES {
            let source = format!("{HASH}\n{COMMON}\n{BOUNDARY}\n{src}");
            let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some(name),
                source: wgpu::ShaderSource::Wgsl(source.into()),
            });
            for &p in points {
                let pipe = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                    label: Some(p),
                    layout: Some(&pl),
                    module: &module,
                    entry_point: Some(p),
                    compilation_options: Default::default(),
                    cache: None,
                });
                map.push((p, pipe));
            }
        }
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(GpuError::Device(format!(
                "the water's compute shaders do not build on {}: {e}",
                dev.info.name
            )));
        }
        let mut params = Self::scene_params(fluid, &consts);
        Self::heat_params(&mut params, heat, &consts, fluid.gpu_constants().h);
        let params_buf = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("thaw params"),
            contents: bytemuck::bytes_of(&params),
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        });
        Ok(GpuFluid {
            dev,
            layout,
            pipelines: Pipelines { map },
            params_buf,
            params,
            bufs: None,
            consts,
            uploaded: false,
            max_speed: 0.0,
            last_iterations: (0, 0),
            heat_on: false,
            latent_heat: heat.water.latent_heat,
            thermal_time_scale: heat.water.thermal_time_scale,
            melt_relaxation_time: fluid.gpu_constants().melt_relaxation_time,
            grid_fresh: false,
            frames_scratch: Vec::new(),
            coupled: 0,
            coupled_codes: None,
        })
    }

    /// The adapter this runs on.
    pub fn device(&self) -> &GpuDevice {
        &self.dev
    }

    fn scene_params(f: &fluid::Fluid, c: &SceneConstants) -> Params {
        let k = f.gpu_constants();
        let rel = |x: DVec3| {
            let r = x - c.centre;
            [r.x as f32, r.y as f32, r.z as f32, 0.0]
        };
        let (cmin, cmax) = k
            .container
            .map(|b| (rel(b.min), rel(b.max)))
            .unwrap_or_default();
        let h = k.h;
        let pi = std::f64::consts::PI;
        let s = &f.spec;
        Params {
            gravity: [
                k.gravity.x as f32,
                k.gravity.y as f32,
                k.gravity.z as f32,
                0.0,
            ],
            cont_min: cmin,
            cont_max: cmax,
            dom_min: rel(c.domain.min),
            dom_max: rel(c.domain.max),
            n: 0,
            table_mask: 0,
            max_iterations: s.max_iterations,
            has_container: u32::from(k.container.is_some()),
            has_ground: u32::from(k.ground.is_some()),
            min_neighbors: k.min_neighbors as u32,
            full_iters: k.full_iterations,
            min_den_iters: k.min_density_iterations,
            h: h as f32,
            d: k.d as f32,
            dt: 0.0,
            warm_ratio: 0.0,
            ground: k.ground.map(|g| (g - c.centre.y) as f32).unwrap_or(0.0),
            rest_density: k.rest_density as f32,
            kernel_k: (8.0 / (pi * h * h * h)) as f32,
            kernel_l: (48.0 / (pi * h * h * h)) as f32,
            nu: s.viscosity as f32,
            nub: s.boundary_viscosity as f32,
            gamma: s.surface_tension as f32,
            beta_wall: s.wall_adhesion as f32,
            kw: s.interfacial_tension_water as f32,
            cf: s.wall_friction as f32,
            pin: s.contact_line_pinning as f32,
            xsph: s.xsph as f32,
            tol_div: s.max_divergence_error as f32,
            tol_den: s.max_density_error as f32,
            alpha_eps: (1e-9 / (k.d * k.d)) as f32,
            speed_bound: c.speed_bound as f32,
            coh_k: (32.0 / (pi * h.powi(9))) as f32,
            coh_c: (h.powi(6) / 64.0) as f32,
            adh_k: (0.007 / h.powf(3.25)) as f32,
            vb: fluid::boundary::boundary_volume(k.d) as f32,
            relax: k.relax as f32,
            confine: (k.confine * k.d) as f32,
            interf_eps2: (0.25 * k.d * k.d) as f32,
            boundary_pressure: k.boundary_pressure as f32,
            beta_solid: s.adhesion as f32,
            kice: s.interfacial_tension_ice as f32,
            solid_bp: k.solid_boundary_pressure as f32,
            ..Default::default()
        }
    }

    /// The heat stage's constants (`HeatModel::water_constants` and the scene's bounds).
    fn heat_params(p: &mut Params, h: &HeatSetup, c: &SceneConstants, water_support: f64) {
        let w = &h.water;
        let d = h.spacing;
        let rel = |x: DVec3| {
            let r = x - c.centre;
            [r.x as f32, r.y as f32, r.z as f32, 0.0]
        };
        p.heat_formulation = match w.formulation {
            crate::scene::HeatFormulation::Conservative => 0,
            crate::scene::HeatFormulation::Seed => 1,
        };
        // Cells of the water's support h: the heat support spans this many each way.
        p.heat_reach = (w.support / water_support).ceil().max(1.0) as u32;
        p.freezing = u32::from(w.freezing);
        p.has_cont_heat = u32::from(h.container.is_some());
        p.has_heat_ground = u32::from(h.ground.is_some());
        p.hh = w.support as f32;
        p.heat_slots = heat_slots(w.support / d);
        p.lap_c = w.laplacian as f32;
        p.lap_gamma = w.gamma as f32;
        p.sf = w.thermal_time_scale as f32;
        let m = &w.material;
        p.k_w = m.conductivity as f32;
        p.c_w = m.specific_heat as f32;
        p.alpha_w = m.diffusivity as f32;
        p.h_air = m.h_air as f32;
        p.h_ground = m.h_ground as f32;
        p.h_cont = m.h_container as f32;
        p.rate_bound = m.rate_bound as f32;
        let ice = &w.ice;
        p.k_ice = ice.conductivity as f32;
        p.c_ice = ice.specific_heat as f32;
        p.alpha_ice = ice.diffusivity as f32;
        p.ice_h = [
            ice.h_air as f32,
            ice.h_ground as f32,
            ice.h_container as f32,
            ice.rate_bound as f32,
        ];
        p.t_air = w.air_temperature as f32;
        p.t_ground = w.ground_temperature as f32;
        p.t_cont = w.container_temperature as f32;
        p.t_melt = w.melting_point as f32;
        p.latent = w.latent_heat as f32;
        p.t_lo = h.temperature_bounds.0 as f32;
        p.t_hi = h.temperature_bounds.1 as f32;
        p.rc2 = (exchange::CONTACT_RADIUS * d).powi(2) as f32;
        p.rp2 = (exchange::PARTIAL_RADIUS * d).powi(2) as f32;
        p.cone_cos = exchange::FACE_CONE_DEGREES.to_radians().cos() as f32;
        p.ground_tol = (exchange::GROUND_CONTACT_TOLERANCE * d) as f32;
        p.full_tol = FULL_NEIGHBOURHOOD_TOLERANCE_F32;
        p.heat_ground = h.ground.map(|g| (g - c.centre.y) as f32).unwrap_or(0.0);
        if let Some((lo, hi)) = h.container {
            p.hc_min = rel(lo);
            p.hc_max = rel(hi);
        }
        if let Some((r, t_ref)) = &h.radiation {
            p.has_radiation = 1;
            if let Some(sun) = r.sun {
                let s = sun.direction;
                p.has_sun = 1;
                p.sun = [s.x as f32, s.y as f32, s.z as f32, sun.direct as f32];
                p.rad[0] = sun.diffuse as f32;
            }
            p.rad[1] = r.sky_temperature as f32;
            p.rad[2] = *t_ref as f32;
            p.sky_is_air = u32::from(r.sky_temperature == w.air_temperature);
            p.rad_mat = [
                m.albedo as f32,
                m.emissivity as f32,
                ice.albedo as f32,
                ice.emissivity as f32,
            ];
            if let Some((lo, hi)) = r.container {
                p.has_rad_walls = 1;
                p.rad_cmin = rel(lo);
                p.rad_cmin[3] = (crate::fluid::boundary::WALL_LAYERS as f64 * d) as f32;
                p.rad_cmax = rel(hi);
            }
        }
    }

    /// True when the heat stage runs on the device (the particles uploaded out of thermal
    /// equilibrium).
    pub fn heat_on(&self) -> bool {
        self.heat_on
    }

    /// Mark the device's particles stale: the next step uploads them again (after the
    /// CPU changed the particle arrays: a restore, retired particles).
    pub fn invalidate(&mut self) {
        self.uploaded = false;
    }

    /// True while the device holds the particles.
    pub fn is_uploaded(&self) -> bool {
        self.uploaded
    }

    fn storage(&self, label: &str, size: u64, extra: wgpu::BufferUsages) -> wgpu::Buffer {
        self.dev.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size: size.max(16),
            usage: wgpu::BufferUsages::STORAGE
                | wgpu::BufferUsages::COPY_DST
                | wgpu::BufferUsages::COPY_SRC
                | extra,
            mapped_at_creation: false,
        })
    }

    /// Put the particles on the device (water, and solids that do not move), with their
    /// temperatures and enthalpies when `heat_on` (out of thermal equilibrium: the heat
    /// stage runs) and each particle's heat constants `heat` (from
    /// [`crate::thermal::HeatModel::particle_constants`]). Buffers are made for this
    /// count, and kept while it does not change.
    pub fn upload(
        &mut self,
        p: &Particles,
        heat_on: bool,
        heat: &[ParticleHeatConstants],
    ) -> Result<(), GpuError> {
        if heat.len() != p.len() {
            return Err(GpuError::Device(format!(
                "{} particles and {} particles' heat constants",
                p.len(),
                heat.len()
            )));
        }
        let n = p.len() as u64;
        let table = (2 * n).next_power_of_two().max(256);
        // Per-particle passes run 64 invocations a workgroup, the table's 256, in one
        // dimension of workgroups.
        let most = u64::from(
            self.dev
                .device
                .limits()
                .max_compute_workgroups_per_dimension,
        );
        if n.div_ceil(64) > most || table / 256 > most {
            return Err(GpuError::Device(format!(
                "{n} particles are more than the GPU backend dispatches on {} (at most {} particles); run with --device cpu",
                self.dev.info.name,
                64 * most
            )));
        }
        // The heat stage's neighbour lists share the water's rows (they are used at
        // different times within a step).
        let slots = if heat_on {
            MAX_NEIGHBORS.max(u64::from(self.params.heat_slots))
        } else {
            MAX_NEIGHBORS
        };
        // The largest buffers a shader binds: the vector fields, the rows, the heat
        // fields, the grid.
        let largest = (16 * VECTOR_FIELDS * n)
            .max(4 * slots * n)
            .max(4 * (HEAT_FIELDS * n + (SUM_WORDS * SUBSTEPS_PER_SUBMIT) as u64 + 4 * n))
            .max(4 * (3 * n + table + 1));
        let limits = self.dev.device.limits();
        let allowed = limits
            .max_storage_buffer_binding_size
            .min(limits.max_buffer_size);
        if largest > allowed {
            return Err(GpuError::Device(format!(
                "{n} particles need a buffer of {largest} bytes on the device, more than the \
                 {allowed} bytes {} binds; run with --device cpu",
                self.dev.info.name
            )));
        }
        if self
            .bufs
            .as_ref()
            .is_none_or(|b| b.n != n || b.slots != slots)
        {
            self.bufs = Some(self.make_buffers(n, table, slots));
        }
        let c = self.consts.centre;
        let pos: Vec<[f32; 4]> = (0..p.len())
            .map(|i| {
                let r = p.position[i] - c;
                [r.x as f32, r.y as f32, r.z as f32, p.mass[i] as f32]
            })
            .collect();
        let vel: Vec<[f32; 4]> = p
            .velocity
            .iter()
            .map(|v| [v.x as f32, v.y as f32, v.z as f32, 0.0])
            .collect();
        let mut sf = vec![0f32; (SCALAR_FIELDS * n) as usize];
        let nu = n as usize;
        for i in 0..nu {
            sf[F_WDIV as usize * nu + i] = p.warm_divergence[i] as f32;
            sf[F_WDEN as usize * nu + i] = p.warm_density[i] as f32;
            // A particle that just melted measures its rest excess at its first density.
            sf[F_EXCESS as usize * nu + i] = if p.has(i, flags::JUST_MELTED) {
                -1.0
            } else {
                p.rest_excess[i] as f32
            };
        }
        let Some(b) = &self.bufs else {
            return Err(GpuError::Device("no device buffers".into()));
        };
        let q = &self.dev.queue;
        q.write_buffer(&b.pos, 0, bytemuck::cast_slice(&pos));
        q.write_buffer(&b.vel, 0, bytemuck::cast_slice(&vel));
        q.write_buffer(&b.sf, 0, bytemuck::cast_slice(&sf));
        // Every solid's reactions take the mirroring weight of the solves' share until
        // `set_coupled` says otherwise.
        let reactions = vec![[0.0, 0.0, 0.0, self.params.solid_bp]; nu];
        q.write_buffer(&b.vf, 16 * V_SOLIDF * n, bytemuck::cast_slice(&reactions));
        let mut hf = vec![0f32; (HEAT_FIELDS * n) as usize];
        for (i, c) in heat.iter().enumerate() {
            let at = |f: u64| f as usize * nu + i;
            let kind = kind_of(p.phase[i], c);
            // Water holds e - L, finer in single precision; solids e.
            let offset = if kind == KIND_WATER {
                self.latent_heat
            } else {
                0.0
            };
            hf[at(H_S)] = (p.enthalpy[i] - offset) as f32;
            hf[at(H_T)] = p.temperature[i] as f32;
            hf[at(H_VOL)] = p.volume[i] as f32;
            hf[at(H_FIXED)] = f32::from(u8::from(p.has(i, flags::FIXED_TEMPERATURE)));
            hf[at(H_KIND)] = kind;
            hf[at(H_K)] = c.conductivity as f32;
            hf[at(H_C)] = c.specific_heat as f32;
            hf[at(H_HA)] = c.h_air as f32;
            hf[at(H_HG)] = c.h_ground as f32;
            hf[at(H_HC)] = c.h_container as f32;
            hf[at(H_ALPHA)] = c.diffusivity as f32;
            hf[at(H_RB)] = c.rate_bound as f32;
            hf[at(H_BODY)] = p.body[i] as f32;
            hf[at(H_ALB)] = c.albedo as f32;
            hf[at(H_EMI)] = c.emissivity as f32;
        }
        let n_water = p.phase.iter().filter(|&&ph| ph == Phase::Water).count();
        q.write_buffer(&b.hf, 0, bytemuck::cast_slice(&hf));
        self.heat_on = heat_on;
        self.grid_fresh = false;
        self.coupled = 0;
        self.coupled_codes = None;
        self.params.n = n as u32;
        self.params.n_water = n_water as u32;
        self.params.has_solids = u32::from(n_water < nu);
        self.params.table_mask = (table - 1) as u32;
        // As the integration pass computes it, in single precision, over the water.
        self.max_speed = vel
            .iter()
            .zip(&p.phase)
            .filter(|(_, ph)| **ph == Phase::Water)
            .map(|(v, _)| f64::from((v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()))
            .fold(0.0, f64::max);
        self.uploaded = true;
        Ok(())
    }

    fn make_buffers(&self, n: u64, table: u64, slots: u64) -> Buffers {
        let read = wgpu::BufferUsages::empty();
        let pos = self.storage("pos", 16 * n, read);
        let vel = self.storage("vel", 16 * n, read);
        let vs = self.storage("vs", 16 * n, read);
        let vt = self.storage("vt", 16 * n, read);
        let sf = self.storage("scalars", 4 * SCALAR_FIELDS * n, read);
        let vf = self.storage("vectors", 16 * VECTOR_FIELDS * n, read);
        let cells = self.storage("cells", 8 * table, read);
        let ints = self.storage("ints", 4 * (3 * n + table + 1), read);
        let nbj = self.storage("nbj", 4 * slots * n, read);
        let nbf = self.storage("nbf", 4 * slots * n, read);
        let ctl = self.storage("control", 4 * CONTROL_WORDS as u64, read);
        // Eight partial sums a workgroup (the heat stage's ledger).
        let partials = self.storage("partials", 32 * n.div_ceil(256), read);
        let hf = self.storage(
            "heat",
            // The fields, the sub-steps' sums, and a rotation per body (at most n).
            4 * (HEAT_FIELDS * n + (SUM_WORDS * SUBSTEPS_PER_SUBMIT) as u64 + 4 * n),
            read,
        );
        let blocks = self.storage("blocks", 4 * (table / 256), read);
        let ctl_staging = self.dev.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("control staging"),
            size: 4 * (CONTROL_WORDS + SUM_WORDS * SUBSTEPS_PER_SUBMIT) as u64,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let staging = self.dev.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("frame staging"),
            size: (16 + 16 + 4 * SCALAR_FIELDS + 4 + 12) * n.max(1),
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let cb = self.storage("coupled bodies", 16 * CB, read);
        let bound: Vec<wgpu::Buffer> = [
            &pos, &vel, &vs, &vt, &sf, &vf, &cells, &ints, &nbj, &nbf, &ctl, &partials, &blocks,
            &hf, &cb,
        ]
        .into_iter()
        .cloned()
        .collect();
        let bind = self.bind_group(&bound);
        Buffers {
            n,
            table,
            slots,
            pos,
            vel,
            sf,
            vf,
            ints,
            cells,
            ctl,
            ctl_staging,
            staging,
            hf,
            cb,
            bound,
            bind,
        }
    }

    /// The bind group of the parameters and `bound` (bindings 1, 2, ...).
    fn bind_group(&self, bound: &[wgpu::Buffer]) -> wgpu::BindGroup {
        let entries: Vec<wgpu::BindGroupEntry> = std::iter::once(&self.params_buf)
            .chain(bound)
            .enumerate()
            .map(|(i, b)| wgpu::BindGroupEntry {
                binding: i as u32,
                resource: b.as_entire_binding(),
            })
            .collect();
        self.dev
            .device
            .create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("thaw water"),
                layout: &self.layout,
                entries: &entries,
            })
    }

    /// One step of `dt` seconds; `warm_ratio` is the share of the previous coefficients
    /// the solves start from (the CPU's rule, [`fluid::Fluid::warm_ratio`]),
    /// `pressure_scale` the factor of the previous pressures the solids' hydrostatic
    /// part takes ([`fluid::Fluid::previous_pressure_scale`]).
    pub fn step(
        &mut self,
        dt: f64,
        warm_ratio: f64,
        pressure_scale: f64,
    ) -> Result<GpuStepReport, GpuError> {
        self.buffers()?;
        self.params.dt = dt as f32;
        self.params.warm_ratio = warm_ratio as f32;
        self.params.c_prev_scale = pressure_scale as f32;
        self.params.melt_decay = (-dt / self.melt_relaxation_time).exp() as f32;
        let (mut enc, grid) = self.open_pass("step")?;
        let b = self.buffers()?;
        let n = b.n;
        let pg = ceil_div(n, 64);
        {
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("neighbours and densities"),
                timestamp_writes: None,
            });
            pass.set_bind_group(0, &b.bind, &[]);
            if grid {
                self.encode_grid(&mut pass, b);
            }
            let mut run = |name: &str, groups: u32| {
                pass.set_pipeline(self.pipelines.get(name));
                pass.dispatch_workgroups(groups, 1, 1);
            };
            run("densities", pg);
            run("div_warm", pg);
            run("div_apply_total", pg);
            let nb = self.coupled;
            if nb > 0 {
                run("body_gain", nb);
                run("body_sum_divc", nb);
                run("body_update_div_warm", nb.div_ceil(64));
                run("body_follow_div_warm", pg);
            }
        }
        let (div, den) = self.last_iterations;
        let min_den = self.params.min_den_iters + 1;
        self.encode_tail(&mut enc, b, div + 1, (den + 1).max(min_den));
        let mut ctl = self.submit_and_read_control(enc, b)?;
        let mut rounds = 1u32;
        while ctl[0] != PH_DONE {
            // Each round runs at least ITERATIONS_PER_SUBMIT iterations of an unfinished
            // solve, and each solve ends at its iteration cap.
            let cap = 2 * self.params.max_iterations / ITERATIONS_PER_SUBMIT + 4;
            if rounds > cap {
                return Err(GpuError::Device(format!(
                    "the water's step did not finish on the device after {rounds} \
                     submissions (phase {})",
                    ctl[0]
                )));
            }
            let mut enc = self
                .dev
                .device
                .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                    label: Some("step"),
                });
            let k = ITERATIONS_PER_SUBMIT;
            self.encode_tail(&mut enc, b, k, k);
            ctl = self.submit_and_read_control(enc, b)?;
            rounds += 1;
        }
        let f = |w: u32| f64::from(f32::from_bits(w));
        let report = GpuStepReport {
            divergence_iterations: ctl[1],
            density_iterations: ctl[2],
            density_error: f(ctl[3]),
            max_acceleration: f(ctl[5]),
            max_speed: f(ctl[6]),
            flags: ctl[7],
            wall_force: DVec3::new(f(ctl[8]), f(ctl[9]), f(ctl[10])),
        };
        self.max_speed = report.max_speed;
        self.last_iterations = (report.divergence_iterations, report.density_iterations);
        Ok(report)
    }

    /// The densities pass alone, from the current positions, without a step: the output's
    /// SPH densities of every particle (and the pass's other sums) for a scene whose water
    /// does not flow (`[fluid] flow = false`), as the CPU computes them for its frames.
    /// Returns the pass's flags (`FLAG_OVERFLOW`).
    pub fn densities(&mut self) -> Result<u32, GpuError> {
        let (mut enc, grid) = self.open_pass("densities")?;
        let b = self.buffers()?;
        {
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("densities"),
                timestamp_writes: None,
            });
            pass.set_bind_group(0, &b.bind, &[]);
            if grid {
                self.encode_grid(&mut pass, b);
            }
            pass.set_pipeline(self.pipelines.get("densities"));
            pass.dispatch_workgroups(ceil_div(b.n, 64), 1, 1);
        }
        let ctl = self.submit_and_read_control(enc, b)?;
        Ok(ctl[7])
    }

    /// The opening of a pass from the current positions (a step's, or the densities
    /// alone): the parameters and the control words written (the step's first phase), and
    /// an encoder with the grid cleared, unless a heat stage sorted these very positions
    /// (its grid is reused); true when the pass must sort them.
    fn open_pass(&mut self, label: &str) -> Result<(wgpu::CommandEncoder, bool), GpuError> {
        let b = self.buffers()?;
        let q = &self.dev.queue;
        q.write_buffer(&self.params_buf, 0, bytemuck::bytes_of(&self.params));
        let mut ctl = [0u32; CONTROL_WORDS];
        ctl[0] = PH_DIV;
        q.write_buffer(&b.ctl, 0, bytemuck::cast_slice(&ctl));
        let mut enc = self
            .dev
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some(label) });
        let grid = !self.grid_fresh;
        if grid {
            enc.clear_buffer(&b.cells, 0, None);
        }
        self.grid_fresh = false;
        Ok((enc, grid))
    }

    /// Each body's rotation from its frame to the world (by body index, as
    /// [`Particles::body`] numbers them), for the exposed faces of its particles, which
    /// lie in its frame (`crate::thermal::exchange`; the heat stage's `heat_geometry`).
    /// Per-body data: called before each heat stage of a scene with bodies.
    pub fn set_body_frames(
        &mut self,
        rotations: impl Iterator<Item = glam::DQuat>,
    ) -> Result<(), GpuError> {
        let q = &mut self.frames_scratch;
        q.clear();
        q.extend(rotations.map(|r| [r.x as f32, r.y as f32, r.z as f32, r.w as f32]));
        let b = self.buffers()?;
        if self.frames_scratch.len() > b.n as usize {
            return Err(GpuError::Device(format!(
                "{} bodies, more than the {} particles",
                self.frames_scratch.len(),
                b.n
            )));
        }
        let at = 4 * (HEAT_FIELDS * b.n + (SUM_WORDS * SUBSTEPS_PER_SUBMIT) as u64);
        self.dev
            .queue
            .write_buffer(&b.hf, at, bytemuck::cast_slice(&self.frames_scratch));
        Ok(())
    }

    /// The neighbour search's counting sort into the grid (`cells` cleared before).
    fn encode_grid(&self, pass: &mut wgpu::ComputePass<'_>, b: &Buffers) {
        let pg = ceil_div(b.n, 64);
        let mut run = |name: &str, groups: u32| {
            pass.set_pipeline(self.pipelines.get(name));
            pass.dispatch_workgroups(groups, 1, 1);
        };
        run("grid_count", pg);
        run("scan_blocks", (b.table / 256) as u32);
        run("scan_top", 1);
        run("scan_add", (b.table / 256) as u32);
        run("grid_scatter", pg);
        run("grid_sort", ceil_div(b.table, 256));
    }

    fn buffers(&self) -> Result<&Buffers, GpuError> {
        match &self.bufs {
            Some(b) if self.uploaded => Ok(b),
            _ => Err(GpuError::Device(
                "the particles are not on the device".into(),
            )),
        }
    }

    /// The start of a heat stage, from the current positions (those of the step's start):
    /// the grid, each particle's exposed faces and surface correction, and the largest
    /// stability rates, from which the host sizes the sub-steps
    /// ([`crate::thermal::HeatModel::time_step_limit`]). The step that follows reuses the
    /// grid. The rates are those the CPU's `HeatModel::update_rates` computes.
    pub fn heat_rates(&mut self) -> Result<GpuHeatRates, GpuError> {
        let b = self.buffers()?;
        let mut params = self.params;
        params.sdt = 0.0;
        let q = &self.dev.queue;
        q.write_buffer(&self.params_buf, 0, bytemuck::bytes_of(&params));
        q.write_buffer(&b.ctl, 0, bytemuck::cast_slice(&[0u32; CONTROL_WORDS]));
        q.write_buffer(&b.ctl, 4 * C_RC_ARG as u64, bytemuck::bytes_of(&u32::MAX));
        // The occupied box starts empty (its lower corner above every cell).
        q.write_buffer(
            &b.ctl,
            4 * C_OCC_LO as u64,
            bytemuck::cast_slice(&[u32::MAX; 3]),
        );
        let pg = ceil_div(b.n, 64);
        let rg = ceil_div(b.n, 256);
        let mut enc = self
            .dev
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("heat rates"),
            });
        enc.clear_buffer(&b.cells, 0, None);
        {
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("heat geometry and rates"),
                timestamp_writes: None,
            });
            pass.set_bind_group(0, &b.bind, &[]);
            self.encode_grid(&mut pass, b);
            let mut run = |name: &str, groups: u32| {
                pass.set_pipeline(self.pipelines.get(name));
                pass.dispatch_workgroups(groups, 1, 1);
            };
            if self.params.has_radiation != 0 {
                run("occupancy_bounds", pg);
                run("radiation_geometry", pg);
            }
            run("heat_geometry", pg);
            run("heat_pairs", pg);
            run("heat_powers", pg);
            run("heat_reduce_rates", rg);
            run("heat_rates_finish", 1);
            run("heat_rate_argmax", pg);
        }
        let (ctl, _) = self.submit_and_read(enc, b, 0)?;
        self.grid_fresh = true;
        let f = |w: u32| f64::from(f32::from_bits(w));
        Ok(GpuHeatRates {
            conduction: f(ctl[C_HEAT_RC]),
            newton: f(ctl[C_HEAT_RN]),
            limiting: (ctl[C_RC_ARG] != u32::MAX).then_some(ctl[C_RC_ARG] as usize),
        })
    }

    /// `n_sub` thermal sub-steps of `sub` mechanical seconds each (`S_f sub` thermal
    /// seconds), after [`GpuFluid::heat_rates`] from the same positions: each computes
    /// the powers into every particle from the current temperatures, sums the ledger's
    /// powers in a fixed order, and advances the enthalpies and temperatures.
    pub fn heat_substeps(&mut self, n_sub: usize, sub: f64) -> Result<GpuHeatReport, GpuError> {
        let b = self.buffers()?;
        let mut params = self.params;
        params.sdt = (self.thermal_time_scale * sub) as f32;
        let q = &self.dev.queue;
        q.write_buffer(&self.params_buf, 0, bytemuck::bytes_of(&params));
        q.write_buffer(&b.ctl, 0, bytemuck::cast_slice(&[0u32; CONTROL_WORDS]));
        let pg = ceil_div(b.n, 64);
        let rg = ceil_div(b.n, 256);
        let mut report = GpuHeatReport::default();
        let mut left = n_sub;
        while left > 0 {
            let k = left.min(SUBSTEPS_PER_SUBMIT);
            left -= k;
            q.write_buffer(&b.ctl, 4 * C_HEAT_SUB as u64, bytemuck::bytes_of(&0u32));
            let mut enc = self
                .dev
                .device
                .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                    label: Some("heat sub-steps"),
                });
            {
                let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                    label: Some("heat sub-steps"),
                    timestamp_writes: None,
                });
                pass.set_bind_group(0, &b.bind, &[]);
                let mut run = |name: &str, groups: u32| {
                    pass.set_pipeline(self.pipelines.get(name));
                    pass.dispatch_workgroups(groups, 1, 1);
                };
                for _ in 0..k {
                    run("heat_powers", pg);
                    run("heat_reduce_sums", rg);
                    run("heat_sums_finish", 1);
                    run("heat_update", pg);
                }
            }
            let (ctl, sums) = self.submit_and_read(enc, b, k)?;
            report.flags |= ctl[C_FLAGS];
            report.melted = ctl[C_MELTED];
            report.frozen = ctl[C_FROZEN];
            report.sums.extend(sums);
        }
        Ok(report)
    }

    /// The solves (`div` and `den` iterations of each), forces and integration, each pass
    /// guarded by the step's phase.
    fn encode_tail(&self, enc: &mut wgpu::CommandEncoder, b: &Buffers, div: u32, den: u32) {
        let n = b.n;
        let pg = ceil_div(n, 64);
        let rg = ceil_div(n, 256);
        let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some("solves"),
            timestamp_writes: None,
        });
        pass.set_bind_group(0, &b.bind, &[]);
        let mut run = |name: &str, groups: u32| {
            pass.set_pipeline(self.pipelines.get(name));
            pass.dispatch_workgroups(groups, 1, 1);
        };
        let nb = self.coupled;
        let bg = nb.div_ceil(64);
        for _ in 0..div {
            run("div_coef", pg);
            run("reduce_err", rg);
            run("div_finish", 1);
            run("div_apply_iter", pg);
            if nb > 0 {
                run("body_sum_c", nb);
                run("body_update_div", bg);
                run("body_follow_div", pg);
            }
        }
        run("copy_vs_vt", pg);
        run("forces", pg);
        if self.params.xsph > 0.0 {
            run("xsph", pg);
            run("copy_vt_vs", pg);
        }
        run("reduce_amag", rg);
        run("amax_finish", 1);
        run("den_warm", pg);
        run("den_apply_total", pg);
        if nb > 0 {
            run("body_sum_denc", nb);
            run("body_update_den_warm", bg);
            run("body_follow_den_warm", pg);
        }
        run("forces_done", 1);
        for _ in 0..den {
            run("den_coef", pg);
            run("reduce_err", rg);
            run("den_finish", 1);
            run("den_apply_iter", pg);
            if nb > 0 {
                run("body_sum_c", nb);
                run("body_update_den", bg);
                run("body_follow_den", pg);
            }
        }
        if self.params.has_solids != 0 {
            run("solid_reactions", pg);
        }
        run("integrate", pg);
        for (reduce, finish) in [
            ("reduce_wall_x", "wall_x_finish"),
            ("reduce_wall_y", "wall_y_finish"),
            ("reduce_wall_z", "wall_z_finish"),
        ] {
            run(reduce, rg);
            run(finish, 1);
        }
        run("reduce_speed", rg);
        run("vmax_finish", 1);
    }

    fn submit_and_read_control(
        &self,
        enc: wgpu::CommandEncoder,
        b: &Buffers,
    ) -> Result<[u32; CONTROL_WORDS], GpuError> {
        self.submit_and_read(enc, b, 0).map(|(c, _)| c)
    }

    /// Submit `enc` and read back the control words and the first `sums` sub-steps' sums
    /// of the heat stage.
    fn submit_and_read(
        &self,
        mut enc: wgpu::CommandEncoder,
        b: &Buffers,
        sums: usize,
    ) -> Result<([u32; CONTROL_WORDS], Vec<[f64; LEDGER_SUMS]>), GpuError> {
        let cw = 4 * CONTROL_WORDS as u64;
        enc.copy_buffer_to_buffer(&b.ctl, 0, &b.ctl_staging, 0, cw);
        if sums > 0 {
            enc.copy_buffer_to_buffer(
                &b.hf,
                4 * HEAT_FIELDS * b.n,
                &b.ctl_staging,
                cw,
                (4 * SUM_WORDS * sums) as u64,
            );
        }
        self.dev.queue.submit([enc.finish()]);
        super::wait_map(&self.dev, &b.ctl_staging)?;
        let mut out = [0u32; CONTROL_WORDS];
        let mut list = Vec::with_capacity(sums);
        {
            let view = b
                .ctl_staging
                .get_mapped_range(..)
                .map_err(|e| GpuError::Device(format!("reading back from the device: {e}")))?;
            let words: &[u32] = bytemuck::cast_slice(&view);
            out.copy_from_slice(&words[..CONTROL_WORDS]);
            let f = |k: usize| f64::from(f32::from_bits(words[CONTROL_WORDS + k]));
            for s in 0..sums {
                list.push(std::array::from_fn(|k| f(SUM_WORDS * s + k)));
            }
        }
        b.ctl_staging.unmap();
        Ok((out, list))
    }

    /// Everything a frame (or a comparison) needs from the device.
    pub fn read_state(&self) -> Result<DeviceState, GpuError> {
        let Some(b) = &self.bufs else {
            return Err(GpuError::Device(
                "the particles are not on the device".into(),
            ));
        };
        let n = b.n;
        let mut enc = self
            .dev
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("read"),
            });
        let sfb = 4 * SCALAR_FIELDS * n;
        if n > 0 {
            enc.copy_buffer_to_buffer(&b.pos, 0, &b.staging, 0, 16 * n);
            enc.copy_buffer_to_buffer(&b.vel, 0, &b.staging, 16 * n, 16 * n);
            enc.copy_buffer_to_buffer(&b.sf, 0, &b.staging, 32 * n, sfb);
            // Neighbour counts: after keys, starts and sorted indices in `ints`.
            enc.copy_buffer_to_buffer(
                &b.ints,
                4 * (2 * n + b.table + 1),
                &b.staging,
                32 * n + sfb,
                4 * n,
            );
            // The heat stage's e - L and temperatures (fields H_S and H_T, adjacent).
            enc.copy_buffer_to_buffer(&b.hf, 0, &b.staging, 36 * n + sfb, 8 * n);
            enc.copy_buffer_to_buffer(&b.hf, 4 * H_KIND * n, &b.staging, 44 * n + sfb, 4 * n);
        }
        self.dev.queue.submit([enc.finish()]);
        super::wait_map(&self.dev, &b.staging)?;
        let nu = n as usize;
        let state = {
            let view = b
                .staging
                .get_mapped_range(..)
                .map_err(|e| GpuError::Device(format!("reading back from the device: {e}")))?;
            let words: &[u32] = bytemuck::cast_slice(&view);
            let fl = |k: usize| f32::from_bits(words[k]);
            let c = self.consts.centre;
            let v3 = |k: usize| DVec3::new(fl(k).into(), fl(k + 1).into(), fl(k + 2).into());
            let sfo = 8 * nu;
            let field = |f: u64, i: usize| f64::from(fl(sfo + f as usize * nu + i));
            let nbo = sfo + SCALAR_FIELDS as usize * nu;
            let hfo = nbo + nu;
            let heat = |f: u64, i: usize| f64::from(fl(hfo + f as usize * nu + i));
            let kind = |i: usize| fl(hfo + 2 * nu + i);
            let (temperature, enthalpy) = if self.heat_on {
                (
                    (0..nu).map(|i| heat(H_T, i)).collect(),
                    (0..nu)
                        .map(|i| {
                            let offset = if kind(i) == KIND_WATER {
                                self.latent_heat
                            } else {
                                0.0
                            };
                            offset + heat(H_S, i)
                        })
                        .collect(),
                )
            } else {
                (Vec::new(), Vec::new())
            };
            DeviceState {
                temperature,
                enthalpy,
                position: (0..nu).map(|i| c + v3(4 * i)).collect(),
                velocity: (0..nu).map(|i| v3(4 * nu + 4 * i)).collect(),
                density: (0..nu).map(|i| field(F_DOUT, i)).collect(),
                rho_hat: (0..nu).map(|i| field(F_RHO, i)).collect(),
                alpha: (0..nu).map(|i| field(F_ALPHA, i)).collect(),
                warm_divergence: (0..nu).map(|i| field(F_WDIV, i)).collect(),
                warm_density: (0..nu).map(|i| field(F_WDEN, i)).collect(),
                rest_excess: (0..nu).map(|i| field(F_EXCESS, i)).collect(),
                neighbors: (0..nu).map(|i| words[nbo + i]).collect(),
                water: (0..nu).map(|i| kind(i) == KIND_WATER).collect(),
            }
        };
        b.staging.unmap();
        Ok(state)
    }

    /// Copy the device's particle state into the CPU's arrays: the water's positions,
    /// velocities, solves' warm starts and rest excesses (the solids do not move on the
    /// device: theirs stay as they are), every particle's output SPH density, and, when
    /// the heat stage runs, every particle's temperature and enthalpy. A particle's phase
    /// and melted fraction are the caller's to set from the enthalpy (the device's own are
    /// in [`DeviceState::water`]).
    pub fn read_back(&self, p: &mut Particles) -> Result<(), GpuError> {
        let s = self.read_state()?;
        if s.position.len() != p.len() {
            return Err(GpuError::Device(format!(
                "the device holds {} particles, the simulation {}",
                s.position.len(),
                p.len()
            )));
        }
        p.density.copy_from_slice(&s.density);
        for i in 0..p.len() {
            if p.phase[i] != Phase::Water {
                continue;
            }
            p.position[i] = s.position[i];
            p.velocity[i] = s.velocity[i];
            p.warm_divergence[i] = s.warm_divergence[i];
            p.warm_density[i] = s.warm_density[i];
            // Negative: the particle has not been through a step since it melted.
            if s.rest_excess[i] >= 0.0 {
                p.rest_excess[i] = s.rest_excess[i];
                p.flags[i] &= !flags::JUST_MELTED;
            }
        }
        if self.heat_on {
            p.temperature.copy_from_slice(&s.temperature);
            p.enthalpy.copy_from_slice(&s.enthalpy);
        }
        Ok(())
    }
}

impl GpuFluid {
    /// Couple the moving bodies `bodies` (indexed as [`Particles::body`], those that
    /// [`CoupledBody::moves`]) strongly to the next steps' pressure solves
    /// (`couple.wgsl`, the CPU's [`fluid::Fluid::step_coupled`]): their velocities are
    /// unknowns of both solves, from their `predicted` motion, and their particles'
    /// reactions leave out the solves' share, which such a body takes as its impulse
    /// ([`GpuFluid::coupled_impulses`]). Every other solid's reaction has it, with the
    /// mirroring weight. No body that moves (or an empty slice) is the plain step. Holds
    /// until the next call or upload; call it before each step, with that step's motion.
    pub fn set_coupled(&mut self, p: &Particles, bodies: &[CoupledBody]) -> Result<(), GpuError> {
        let solid_bp = self.params.solid_bp;
        let centre = self.consts.centre;
        let Some(b) = self.bufs.as_mut().filter(|_| self.uploaded) else {
            return Err(GpuError::Device(
                "the particles are not on the device".into(),
            ));
        };
        if p.len() as u64 != b.n {
            return Err(GpuError::Device(format!(
                "the device holds {} particles, the simulation {}",
                b.n,
                p.len()
            )));
        }
        let active = bodies.iter().any(CoupledBody::moves);
        let mask: Vec<bool> = bodies.iter().map(|c| active && c.moves()).collect();
        let q = &self.dev.queue;
        // The codes are per particle: written only when the set of moving bodies changed
        // (the particles' bodies change only with an upload, which resets them).
        if self.coupled_codes.as_ref() != Some(&mask) {
            let code: Vec<[f32; 4]> = p
                .body
                .iter()
                .map(|&body| {
                    let coupled = usize::try_from(body)
                        .ok()
                        .filter(|&k| active && bodies.get(k).is_some_and(CoupledBody::moves));
                    // -(1 + B): the particle of coupled body B (exact in f32 below 2^24).
                    let w = match coupled {
                        Some(k) => -(1.0 + k as f32),
                        None => solid_bp,
                    };
                    [0.0, 0.0, 0.0, w]
                })
                .collect();
            if !code.is_empty() {
                q.write_buffer(&b.vf, 16 * V_SOLIDF * b.n, bytemuck::cast_slice(&code));
            }
        }
        self.coupled_codes = Some(mask);
        self.coupled = 0;
        if !active {
            return Ok(());
        }
        if bodies.len() >= 1 << 24 {
            return Err(GpuError::Device(format!(
                "{} bodies are more than the device couples",
                bodies.len()
            )));
        }
        let v4 = |v: DVec3, w: f64| [v.x as f32, v.y as f32, v.z as f32, w as f32];
        let mut rec: Vec<[f32; 4]> = Vec::with_capacity(CB as usize * bodies.len());
        for c in bodies {
            let i = c.inv_inertia;
            rec.extend([
                v4(c.com - centre, c.inv_mass),
                v4(i.x_axis, 0.0),
                v4(i.y_axis, 0.0),
                v4(i.z_axis, 0.0),
                v4(c.placed.0, 0.0),
                v4(c.placed.1, 0.0),
                v4(c.predicted.0, 0.0),
                v4(c.predicted.1, 0.0),
            ]);
            rec.resize(rec.len() + (CB as usize - 8), [0.0; 4]);
        }
        let size = 16 * rec.len() as u64;
        if b.cb.size() != size {
            let cb = self.dev.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("coupled bodies"),
                size,
                usage: wgpu::BufferUsages::STORAGE
                    | wgpu::BufferUsages::COPY_DST
                    | wgpu::BufferUsages::COPY_SRC,
                mapped_at_creation: false,
            });
            b.cb = cb.clone();
            if let Some(last) = b.bound.last_mut() {
                *last = cb;
            }
        }
        let bound = b.bound.clone();
        q.write_buffer(&b.cb, 0, bytemuck::cast_slice(&rec));
        let bind = self.bind_group(&bound);
        if let Some(b) = self.bufs.as_mut() {
            b.bind = bind;
        }
        self.coupled = bodies.len() as u32;
        Ok(())
    }

    /// The impulse (N s) and angular impulse about the centre of mass (N m s) of the last
    /// step's pressure solves on each coupled body, read back into `bodies` (those
    /// [`GpuFluid::set_coupled`] was given; per-body data only). Zero without coupling.
    pub fn coupled_impulses(&self, bodies: &mut [CoupledBody]) -> Result<(), GpuError> {
        let b = self.buffers()?;
        let nb = self.coupled as usize;
        if nb == 0 {
            for c in bodies.iter_mut() {
                c.impulse = (DVec3::ZERO, DVec3::ZERO);
            }
            return Ok(());
        }
        if bodies.len() != nb {
            return Err(GpuError::Device(format!(
                "{nb} coupled bodies on the device, {} given",
                bodies.len()
            )));
        }
        let enc = self
            .dev
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("coupled impulses"),
            });
        let f: Vec<f32> = super::read_back(&self.dev, enc, &[(&b.cb, 0, 16 * CB * nb as u64)])?;
        let v3 = |k: usize| DVec3::new(f[k].into(), f[k + 1].into(), f[k + 2].into());
        for (k, c) in bodies.iter_mut().enumerate() {
            let at = 4 * (CB as usize * k + CB_P as usize);
            c.impulse = if c.moves() {
                (v3(at), v3(at + 4))
            } else {
                (DVec3::ZERO, DVec3::ZERO)
            };
        }
        Ok(())
    }

    /// The enthalpies (J/kg) of the solid particles `which` on the device (a word each:
    /// the few that the host needs between read-backs, e.g. the moving bodies' particles
    /// near a wall, whose melted fractions set their contact radii).
    pub fn solid_enthalpies(&self, which: &[usize]) -> Result<Vec<f64>, GpuError> {
        let b = self.buffers()?;
        if let Some(&i) = which.iter().find(|&&i| i as u64 >= b.n) {
            return Err(GpuError::Device(format!(
                "particle {i} of {} asked for",
                b.n
            )));
        }
        let copies: Vec<(&wgpu::Buffer, u64, u64)> = which
            .iter()
            .map(|&i| (&b.hf, 4 * (H_S * b.n + i as u64), 4))
            .collect();
        let enc = self
            .dev
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("solid enthalpies"),
            });
        let e: Vec<f32> = super::read_back(&self.dev, enc, &copies)?;
        Ok(e.into_iter().map(f64::from).collect())
    }

    /// Each particle's radiating areas from the last heat stage's start, m^2, as the
    /// CPU's [`crate::thermal::radiation::RadiationGeometry`] has them (exposed faces
    /// `A_faces`, view-factor-weighted `A_sky`, sunlit and projected `A_sun`), read back
    /// for comparisons; zeros without radiation.
    pub fn radiating_areas(&self) -> Result<[Vec<f64>; 3], GpuError> {
        let b = self.buffers()?;
        let n = b.n;
        let enc = self
            .dev
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("radiating areas"),
            });
        let a: Vec<f32> = super::read_back(&self.dev, enc, &[(&b.hf, 4 * H_RF * n, 12 * n)])?;
        let nu = n as usize;
        Ok(std::array::from_fn(|k| {
            a[k * nu..(k + 1) * nu]
                .iter()
                .map(|&x| f64::from(x))
                .collect()
        }))
    }

    /// The neighbour search's grid (`ints`: keys, bucket starts from word `n`, the sorted
    /// particles after them), its bucket mask and cell size h (m), for the bodies' search
    /// of the water near their particles (`body_water_pairs`), after
    /// [`GpuFluid::rebuild_grid`].
    pub(crate) fn grid_buffer(&self) -> Result<(&wgpu::Buffer, u32, f32), GpuError> {
        let b = self.buffers()?;
        Ok((&b.ints, self.params.table_mask, self.params.h))
    }

    /// Sort the particles into the grid from their current positions (after a step,
    /// before the bodies' search of the water near their particles). The next step sorts
    /// them again (the bodies move in between): call it only after a step, whose own grid
    /// it replaces.
    pub fn rebuild_grid(&self) -> Result<(), GpuError> {
        let b = self.buffers()?;
        // The particle count and the table's (the last step's parameters, unchanged).
        self.dev
            .queue
            .write_buffer(&self.params_buf, 0, bytemuck::bytes_of(&self.params));
        let mut enc = self
            .dev
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("grid"),
            });
        enc.clear_buffer(&b.cells, 0, None);
        {
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("grid"),
                timestamp_writes: None,
            });
            pass.set_bind_group(0, &b.bind, &[]);
            self.encode_grid(&mut pass, b);
        }
        self.dev.queue.submit([enc.finish()]);
        Ok(())
    }

    /// The position and velocity buffers of the particles (`vec4<f32>` each, positions
    /// relative to the scene's centre with the mass in `w`) and their count, for the
    /// moving bodies' kernels to place the body particles in ([`super::bodies::GpuBodies::upload_into`]).
    pub(crate) fn particle_buffers(&self) -> Result<(&wgpu::Buffer, &wgpu::Buffer, u64), GpuError> {
        let b = self.buffers()?;
        Ok((&b.pos, &b.vel, b.n))
    }

    /// The buffer and byte offset of the last step's water force on each particle, one
    /// `vec4<f32>` a particle (xyz in N, zero for water), for the bodies' sums on the device
    /// ([`super::bodies::GpuBodies::sums_from`]).
    pub(crate) fn solid_force_buffer(&self) -> Result<(&wgpu::Buffer, u64, u64), GpuError> {
        let b = self.buffers()?;
        Ok((&b.vf, 16 * V_SOLIDF * b.n, b.n))
    }

    /// The last step's water force on each particle, N ([`fluid::Fluid::solid_force`] of
    /// the CPU; zero for water and for solids without water within the support), read
    /// back for comparisons.
    pub fn solid_forces(&self) -> Result<Vec<DVec3>, GpuError> {
        let b = self.buffers()?;
        let n = b.n;
        if n == 0 {
            return Ok(Vec::new());
        }
        let enc = self
            .dev
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("solid forces"),
            });
        let f: Vec<f32> = super::read_back(&self.dev, enc, &[(&b.vf, 16 * V_SOLIDF * n, 16 * n)])?;
        Ok(super::vec3s(&f))
    }
}

/// The particle state on the device, in the particles' order, in double precision.
#[derive(Clone, Debug, Default)]
pub struct DeviceState {
    /// m (absolute, the centre added back).
    pub position: Vec<DVec3>,
    /// m/s.
    pub velocity: Vec<DVec3>,
    /// SPH density `sum_j m_j W_ij` at the last step's start, kg/m^3.
    pub density: Vec<f64>,
    /// `rho / rho_0` with the walls, at the last step's start.
    pub rho_hat: Vec<f64>,
    /// DFSPH factors of the last step (volume form), m^2.
    pub alpha: Vec<f64>,
    pub warm_divergence: Vec<f64>,
    pub warm_density: Vec<f64>,
    /// Water neighbours within the kernel support at the last step's start.
    pub neighbors: Vec<u32>,
    /// The melting hand-over's rest excess (negative: not yet through a step).
    pub rest_excess: Vec<f64>,
    /// Whether each particle is water on the device (ice and snow melt there).
    pub water: Vec<bool>,
    /// K, J/kg: the heat stage's state (empty when it does not run, in thermal
    /// equilibrium).
    pub temperature: Vec<f64>,
    pub enthalpy: Vec<f64>,
}
