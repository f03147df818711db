//! The scene file, format version 1: its types, parsing, validation and the built-in
//! scenes. The keys, units, defaults and ranges are documented in `docs/scene-format.md`;
//! the doc comment on each field below says the same in one line.

mod builtin;
mod parse;
pub(crate) mod validate;

pub use builtin::{BUILTIN_SCENES, DEFAULT_SCENE, builtin_scene, builtin_scene_source};
pub use parse::{parse_scene_file, parse_scene_str};

use crate::materials::{MaterialTable, Phase, Preset};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// Largest absolute value of any coordinate of a scene, m: object geometry, meshes after
/// `scale` and `translation`, the container, the ground height and the camera.
pub const MAX_COORDINATE: f64 = validate::COORDINATE;

/// The scene format version this build reads and writes.
pub const FORMAT_VERSION: u32 = 1;

/// A scene as written in a file (format 1). Unknown keys are rejected.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SceneFile {
    /// Format version; must be 1.
    pub format: u32,
    #[serde(default)]
    pub simulation: SimulationSpec,
    #[serde(default)]
    pub air: AirSpec,
    /// The ground plane `y = height`; absent means no ground.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ground: Option<GroundSpec>,
    /// An open-top box of walls; absent means none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub container: Option<ContainerSpec>,
    /// Sunlight; absent means none. With `[sun]` or `[sky]` the particles exchange
    /// radiation ([`crate::thermal::radiation`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sun: Option<SunSpec>,
    /// The sky's longwave radiation; absent means none unless `[sun]` is given.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sky: Option<SkySpec>,
    /// The objects, in order; where two claim a voxel the later wins.
    #[serde(default, rename = "object")]
    pub objects: Vec<ObjectSpec>,
    /// Per-material overrides of the preset's properties.
    #[serde(default, skip_serializing_if = "MaterialOverrides::is_empty")]
    pub materials: MaterialOverrides,
    /// Camera of the pictures `thaw run` and `thaw render` draw.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub render: Option<RenderSpec>,
    /// The water: pressure solver, viscosity, surface tension, adhesion, time step.
    #[serde(default)]
    pub fluid: FluidSpec,
}

/// How heat diffuses between particles (SPEC §3.1).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum HeatFormulation {
    /// Pairwise, harmonic-mean conductivity (Cleary & Monaghan 1999): conserves energy.
    #[default]
    Conservative,
    /// The design notes' formula with a per-particle diffusivity (not conservative across
    /// interfaces of different materials).
    Seed,
}

/// `[simulation]`: spacing, duration, output rate, forces, the thermal model.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct SimulationSpec {
    /// Voxel edge `d`, m. Default 0.005; 1e-6 to 10.
    pub particle_spacing: f64,
    /// Simulated time, s. Default 2.0; > 0 and at most 1e7.
    pub duration: f64,
    /// Frames written per simulated second, 1/s. Default 30; 1e-6 to 1e6, and
    /// `duration * frame_rate` at most 1e6 frames.
    pub frame_rate: f64,
    /// Gravitational acceleration, m/s^2. Default [0, -9.81, 0]; magnitude at most 1e4.
    pub gravity: [f64; 3],
    /// `S_f`: the thermal clock runs this many times faster than the mechanical one.
    /// Default 1; 1e-6 to 1e12.
    pub thermal_time_scale: f64,
    /// Diffusion formulation. Default `conservative`.
    pub heat_formulation: HeatFormulation,
    /// Material property preset. Default `physical`.
    pub preset: Preset,
    /// Whether water that gives up its latent heat freezes into ice. Default false.
    pub freezing: bool,
    /// Heat kernel support radius `H_h` in particle spacings. Default 3; 1.5..=6.
    pub heat_support: f64,
    /// Largest time step, s. Default 0.005; 1e-9 to 1.
    pub max_time_step: f64,
    /// Smallest acceptable time step, s: parameters that need a smaller one are rejected
    /// with the parameter that causes it. Default 1e-6; 1e-9 to 1, at most `max_time_step`.
    pub min_time_step: f64,
    /// `thaw run` writes a checkpoint (`DIR/checkpoint.bin`) every this many frames, to
    /// resume from with `--resume`. Does not change results. Default 10; >= 1.
    pub checkpoint_every: u64,
    /// Lower corner of the simulation domain, m: a particle that leaves the domain is
    /// retired (counted in `stats.csv`'s `lost_*` columns and dropped from every stage and
    /// frame). Default: the scene's extent grown by a margin
    /// ([`crate::simulation::default_domain`]). Every coordinate within -1e6 to 1e6.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub domain_min: Option<[f64; 3]>,
    /// Upper corner of the simulation domain, m; each component above `domain_min`'s.
    /// Default: as `domain_min`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub domain_max: Option<[f64; 3]>,
}

impl Default for SimulationSpec {
    fn default() -> Self {
        SimulationSpec {
            particle_spacing: 0.005,
            duration: 2.0,
            frame_rate: 30.0,
            gravity: [0.0, -9.81, 0.0],
            thermal_time_scale: 1.0,
            heat_formulation: HeatFormulation::default(),
            preset: Preset::default(),
            freezing: false,
            heat_support: 3.0,
            max_time_step: 0.005,
            min_time_step: 1e-6,
            checkpoint_every: 10,
            domain_min: None,
            domain_max: None,
        }
    }
}

/// Default contact-line pinning of the ground and container walls, N/m: water's surface
/// tension 0.072 N/m times `cos theta_R - cos theta_A` of about 0.28, a contact-angle
/// hysteresis typical of water on everyday floors, tiles, wood and plastics (receding
/// 40 to 50 degrees, advancing 70 to 80; Furmidge 1962's retention force of a sliding
/// drop, de Gennes 1985 for the hysteresis of common surfaces). About 0.01 on clean glass,
/// up to 0.04 on rough paint. It holds a particle-sized bead of meltwater on a level floor
/// (without it the beads of a melting cube glide for metres); at the spacings of a dam
/// break (centimetres) its deceleration, `pin / (rho_0 d^2)`, is a few cm/s^2.
pub const DEFAULT_CONTACT_LINE_PINNING: f64 = 0.02;

/// `[fluid]`: the water, an incompressible SPH fluid solved with DFSPH (Bender & Koschier
/// 2017); see `docs/model.md` for the equations and `docs/scene-format.md` for each key.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct FluidSpec {
    /// Whether the water moves. `false` keeps every water particle where it is (heat
    /// transfer and phase change only, as in the validation cases of SPEC §3a). Default
    /// true.
    pub flow: bool,
    /// Largest mean relative density error after the density solve, dimensionless.
    /// Default 0.0005 (0.05 %); 1e-6..=0.1.
    pub max_density_error: f64,
    /// Largest mean relative density change per step left by the divergence solve,
    /// dimensionless. Default 0.001 (0.1 %); 1e-6..=0.1.
    pub max_divergence_error: f64,
    /// Iteration cap of each of the two solves. Default 100; 1..=10000.
    pub max_iterations: u32,
    /// Kinematic viscosity of the water, m^2/s. Default 1.0e-6 (water at 20 °C); 0..=1.
    pub viscosity: f64,
    /// Kinematic viscosity between water and solids, ground and walls (wall friction),
    /// m^2/s. Default 1.0e-6; 0..=1.
    pub boundary_viscosity: f64,
    /// Skin-friction coefficient `c_f` of the walls, ground and solids: the wall shear
    /// stress `rho c_f |v_t| v_t / 2` of the boundary layer the particles do not resolve
    /// (Dressler 1952's bed resistance of a dam-break wave), dimensionless. Default 0.005
    /// (turbulent flow over smooth walls); 0..=0.1.
    pub wall_friction: f64,
    /// Contact-line pinning of the ground and container walls, N/m: the retention force
    /// per length of contact line, `gamma_lv (cos theta_R - cos theta_A)` for the receding
    /// and advancing contact angles (Furmidge 1962, the retention force of a sliding
    /// drop). A water particle on the free surface within the kernel support of a wall
    /// holds a length `d` of contact line
    /// ([`crate::fluid`]'s `CONTACT_LINE_GRADIENT` tells the surface), so its tangential
    /// velocity along the wall loses up to `pin d / m` m/s^2 (Coulomb-like: it never
    /// reverses): beads and thin sheets come to rest on a level floor rather than glide
    /// away. Default 0.02 ([`DEFAULT_CONTACT_LINE_PINNING`]); 0 turns it off; 0..=1.
    pub contact_line_pinning: f64,
    /// XSPH velocity smoothing (Monaghan 1989), dimensionless, an artificial viscosity for
    /// stability. Default 0.1; 0..=1.
    pub xsph: f64,
    /// Surface tension coefficient `gamma` of Akinci et al. (2013): cohesion and curvature
    /// between water particles, N m^3/kg^2. Default 0.05; 0..=10.
    pub surface_tension: f64,
    /// Adhesion coefficient `beta` of Akinci et al. (2013) between water and the solid
    /// objects (ice, snow, rigid), N m^3/kg^2: meltwater clings to ice and runs down it.
    /// Default 1; 0..=100. (With 5, water wrapped over the top of floating cubes of a few
    /// particles per edge and sank them: `ice-in-water` at 6 mm, `ice-in-glass`.)
    pub adhesion: f64,
    /// Adhesion coefficient `beta` between water and the ground and container walls,
    /// N m^3/kg^2. Default 0 (water neither climbs the walls nor sticks to the floor);
    /// 0..=100.
    pub wall_adhesion: f64,
    /// Interfacial tension between water particles, `k_w` of Iwasaki et al. (2010), N m.
    /// Default 0 (off; Akinci's surface tension is the default model); 0..=1.
    pub interfacial_tension_water: f64,
    /// Interfacial tension between water and ice or snow, `k_ice` of Iwasaki et al.
    /// (2010), N m: meltwater clings to the ice when it exceeds `k_w`. Default 0 (off);
    /// 0..=1.
    pub interfacial_tension_ice: f64,
    /// CFL number: the step keeps `dt max|v| <= cfl_factor d`. Default 0.4; 0.01..=1.
    pub cfl_factor: f64,
}

impl Default for FluidSpec {
    fn default() -> Self {
        FluidSpec {
            flow: true,
            max_density_error: 0.0005,
            max_divergence_error: 0.001,
            max_iterations: 100,
            viscosity: 1.0e-6,
            boundary_viscosity: 1.0e-6,
            wall_friction: 0.005,
            contact_line_pinning: DEFAULT_CONTACT_LINE_PINNING,
            xsph: 0.1,
            surface_tension: 0.05,
            adhesion: 1.0,
            wall_adhesion: 0.0,
            interfacial_tension_water: 0.0,
            interfacial_tension_ice: 0.0,
            cfl_factor: 0.4,
        }
    }
}

/// `[air]`: the surrounding air.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct AirSpec {
    /// Air temperature, K. Default 293.15; 1 to 10000.
    pub temperature: f64,
    /// Heat transfer coefficient to air for every material, W/(m^2 K); overrides the
    /// materials' own. Default: each material's (preset). 0 to 1e6.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub heat_transfer_coefficient: Option<f64>,
}

impl Default for AirSpec {
    fn default() -> Self {
        AirSpec {
            temperature: 293.15,
            heat_transfer_coefficient: None,
        }
    }
}

/// `[ground]`: the plane `y = height`.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct GroundSpec {
    /// Height of the plane, m. Default 0; within -1e6 to 1e6.
    pub height: f64,
    /// Ground temperature, K. Default 283.15; 1 to 10000.
    pub temperature: f64,
    /// Heat transfer coefficient between a particle and the ground, W/(m^2 K).
    /// Default: 100 in the `physical` preset, the particle's material value in `seed`.
    /// 0 to 1e6.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub heat_transfer_coefficient: Option<f64>,
}

impl Default for GroundSpec {
    fn default() -> Self {
        GroundSpec {
            height: 0.0,
            temperature: 283.15,
            heat_transfer_coefficient: None,
        }
    }
}

/// `[sun]`: the sun's direction and irradiance. y is up.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct SunSpec {
    /// Elevation of the sun above the horizon, degrees. Default 45; 0..=90.
    pub elevation: f64,
    /// Azimuth of the sun, degrees, measured in the horizontal plane from +x towards +z.
    /// Default 0 (the sun in the +x direction); -360..=360.
    pub azimuth: f64,
    /// Shortwave irradiance on a surface facing the sun (direct beam plus diffuse sky),
    /// W/m^2. Default 800 (clear spring noon at mid latitudes); 0..=1e5.
    pub irradiance: f64,
    /// Fraction of `irradiance` that arrives as diffuse sky light, dimensionless. Default
    /// 0.15 (clear sky); 0..=1.
    pub diffuse_fraction: f64,
}

impl Default for SunSpec {
    fn default() -> Self {
        SunSpec {
            elevation: 45.0,
            azimuth: 0.0,
            irradiance: 800.0,
            diffuse_fraction: 0.15,
        }
    }
}

/// `[sky]`: the sky's effective longwave radiating temperature.
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct SkySpec {
    /// Effective sky temperature, K. Default: Swinbank's (1963) clear sky from the air's
    /// temperature, `0.0552 T_air^1.5`; 1 to 10000.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub temperature: Option<f64>,
}

/// `[container]`: an open-top box of walls, `min` to `max`, m. Its walls and floor are
/// adiabatic (no heat crosses them) unless `temperature` is given: then they exchange heat
/// with the particles that touch them by Newton's law, as the ground does.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ContainerSpec {
    /// Lower corner, m; every coordinate within -1e6 to 1e6.
    pub min: [f64; 3],
    /// Upper corner, m; each component > `min`'s, within -1e6 to 1e6.
    pub max: [f64; 3],
    /// Temperature of the walls and floor, K; 1 to 10000. Default: none (adiabatic walls).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub temperature: Option<f64>,
    /// Heat transfer coefficient between a particle and the walls or floor, W/(m^2 K);
    /// 0 to 1e6, only with `temperature`. Default: the ground's (100 in the `physical`
    /// preset, the particle's material value in `seed`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub heat_transfer_coefficient: Option<f64>,
}

/// The geometric primitive of an object.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ShapeKind {
    Box,
    Sphere,
    Cylinder,
    Mesh,
}

/// One `[[object]]`. Which geometric keys apply depends on `shape`; validation rejects
/// keys that do not belong to the shape. Every coordinate (corners, centres, mesh vertices
/// after scale and translation) lies within -1e6 to 1e6 m.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ObjectSpec {
    /// Name used in messages and statistics. Default `object N`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    /// `box`, `sphere`, `cylinder` or `mesh`.
    pub shape: ShapeKind,
    /// Box: lower corner, m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub min: Option<[f64; 3]>,
    /// Box: upper corner, m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max: Option<[f64; 3]>,
    /// Sphere: centre, m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub center: Option<[f64; 3]>,
    /// Sphere, cylinder: radius, m; > 0 and at most 1e6.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub radius: Option<f64>,
    /// Cylinder: radius of the hole along its axis, m (a tube: a glass's wall, a pipe).
    /// Default 0 (solid); at least 0 and below `radius`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub inner_radius: Option<f64>,
    /// Cylinder: centre of the bottom disc, m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub base: Option<[f64; 3]>,
    /// Cylinder: centre of the top disc, m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub top: Option<[f64; 3]>,
    /// Mesh: path of an `.obj` or `.stl` file, relative to the scene file.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub path: Option<PathBuf>,
    /// Mesh: uniform scale applied before translation. Default 1; 1e-9 to 1e9.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scale: Option<f64>,
    /// Mesh: translation applied after scaling, m. Default [0, 0, 0].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub translation: Option<[f64; 3]>,
    /// `ice`, `snow`, `water` or `rigid`.
    pub material: Phase,
    /// Initial temperature, K; 1 to 10000. Ice and snow: at most the melting point; water: at
    /// least it (unless freezing is off, which allows supercooled water).
    pub temperature: f64,
    /// Snow only: snow content `eta`, 0 = pure ice, 1 = pure snow. Default 1.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub snow_content: Option<f64>,
    /// Solids only: the object does not move. Default false.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub fixed: bool,
    /// Rigid only: the object is held at `temperature` (a heat source or sink).
    /// Default false.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub fixed_temperature: bool,
    /// Initial velocity, m/s. Default [0, 0, 0]; magnitude at most 1000.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub velocity: Option<[f64; 3]>,
    /// Solids only: Coulomb friction coefficient of the object's bodies against the
    /// ground, the container and other bodies (the geometric mean of both bodies').
    /// Default 0.5; 0..=10.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub friction: Option<f64>,
    /// Solids only: coefficient of restitution of the object's bodies (the larger of two
    /// bodies' applies). Default 0.1; 0..=1.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub restitution: Option<f64>,
    /// Solids only: objects with the same `body` name form rigid bodies together (each
    /// face-connected set of their particles is one body), so a body can be built of
    /// several primitives. Default: the object alone. All of them fixed or none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub body: Option<String>,
}

/// `[materials.NAME]`: overrides of the preset's properties of one material.
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct MaterialOverride {
    /// Rest density, kg/m^3; 1 to 1e5.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub density: Option<f64>,
    /// Specific heat capacity, J/(kg K); 1 to 1e5.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub specific_heat: Option<f64>,
    /// Thermal conductivity, W/(m K); 0 to 1e4.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub conductivity: Option<f64>,
    /// Heat transfer coefficient to air, W/(m^2 K); 0 to 1e6.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub heat_transfer_coefficient: Option<f64>,
    /// Ice only (applies to all water substance): latent heat of fusion, J/kg; 1 to 1e7.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub latent_heat: Option<f64>,
    /// Ice only (applies to all water substance): melting point, K; 1 to 10000.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub melting_point: Option<f64>,
    /// Thermal diffusivity for the `seed` formulation, m^2/s; 1e-12 to 10.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub thermal_diffusivity: Option<f64>,
    /// Shortwave albedo (reflected fraction of sunlight), dimensionless; 0 to 1.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub albedo: Option<f64>,
    /// Longwave emissivity (and absorptivity), dimensionless; 0 to 1.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub emissivity: Option<f64>,
}

/// `[materials]`: one optional table per material.
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct MaterialOverrides {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ice: Option<MaterialOverride>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub snow: Option<MaterialOverride>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub water: Option<MaterialOverride>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rigid: Option<MaterialOverride>,
}

impl MaterialOverrides {
    fn is_empty(&self) -> bool {
        self.ice.is_none() && self.snow.is_none() && self.water.is_none() && self.rigid.is_none()
    }
}

/// `[render]`: the camera of rendered pictures. Absent keys frame the scene automatically.
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RenderSpec {
    /// Camera position, m; every coordinate within -1e6 to 1e6.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub position: Option<[f64; 3]>,
    /// Point the camera looks at, m; every coordinate within -1e6 to 1e6.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub target: Option<[f64; 3]>,
    /// Vertical field of view, degrees; 1..=170. Default 35.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub field_of_view: Option<f64>,
}

/// A parsed and validated scene, ready to voxelise: the file's content plus where it came
/// from (for relative mesh paths and messages) and its resolved material table.
#[derive(Clone, Debug)]
pub struct Scene {
    /// The scene as written, defaults filled in.
    pub file: SceneFile,
    /// Where the scene came from: a path, or `builtin:NAME`.
    pub origin: String,
    /// Directory that relative mesh paths start from.
    pub base_dir: PathBuf,
    /// Material properties after preset and overrides.
    pub materials: MaterialTable,
}

impl Scene {
    /// The display name of object `index`.
    pub fn object_name(&self, index: usize) -> String {
        object_display_name(&self.file.objects[index], index)
    }

    /// The scene as TOML, with every default written out (for `DIR/scene.toml`).
    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(&self.file).unwrap_or_else(|e| format!("# cannot serialise: {e}\n"))
    }

    /// Heat transfer coefficient between a particle of the given material and the ground,
    /// W/(m^2 K).
    pub fn ground_heat_transfer(&self, material_htc: f64) -> f64 {
        let ground = self.file.ground.as_ref();
        match ground.and_then(|g| g.heat_transfer_coefficient) {
            Some(h) => h,
            None => match self.file.simulation.preset {
                Preset::Physical => 100.0,
                Preset::Seed => material_htc,
            },
        }
    }
}

pub(crate) fn object_display_name(o: &ObjectSpec, index: usize) -> String {
    match &o.name {
        Some(n) => format!("object '{n}'"),
        None => format!("object #{}", index + 1),
    }
}
