//! Range and consistency checks of a parsed scene, and resolution of its material table.

use super::{MaterialOverride, ObjectSpec, Scene, SceneFile, ShapeKind, object_display_name};
use crate::error::SceneError;
use crate::materials::{MaterialProperties, MaterialTable, Phase, sturm_snow_conductivity};
use std::path::Path;

/// The most frames a scene may write (`duration * frame_rate`); each is a file.
const MAX_FRAMES: f64 = 1e6;

// The ranges of absurd-but-finite values (docs/scene-format.md, "Ranges"). Values outside
// them are typing mistakes or unit errors (a temperature in °C, a size in mm), and some
// would overflow or stall the numerics (a specific heat of 1e300 makes the enthalpy
// infinite). Every range is wide enough for any physical scene.

/// Temperatures (objects, air, ground, melting point), K.
const TEMPERATURE: (f64, f64) = (1.0, 10_000.0);
/// `particle_spacing`, m.
const SPACING: (f64, f64) = (1e-6, 10.0);
/// Largest absolute value of any coordinate (object geometry, meshes after scale and
/// translation, container, ground height, camera), m.
pub(crate) const COORDINATE: f64 = 1e6;
/// Largest radius, m.
const RADIUS: f64 = 1e6;
/// `duration`, s.
const DURATION: f64 = 1e7;
/// `frame_rate`, 1/s.
const FRAME_RATE: (f64, f64) = (1e-6, 1e6);
/// Largest magnitude of `gravity`, m/s^2 (about 1000 g).
const GRAVITY: f64 = 1e4;
/// Largest magnitude of an object's initial `velocity`, m/s.
const SPEED: f64 = 1e3;
/// `thermal_time_scale`, dimensionless.
const THERMAL_TIME_SCALE: (f64, f64) = (1e-6, 1e12);
/// `max_time_step` and `min_time_step`, s.
const TIME_STEP: (f64, f64) = (1e-9, 1.0);
/// Rest density, kg/m^3.
const DENSITY: (f64, f64) = (1.0, 1e5);
/// Specific heat capacity, J/(kg K).
const SPECIFIC_HEAT: (f64, f64) = (1.0, 1e5);
/// Thermal conductivity, W/(m K).
const CONDUCTIVITY: f64 = 1e4;
/// Heat transfer coefficient (air, ground, materials), W/(m^2 K).
const HEAT_TRANSFER: f64 = 1e6;
/// Thermal diffusivity of the `seed` formulation, m^2/s.
const DIFFUSIVITY: (f64, f64) = (1e-12, 10.0);
/// Latent heat of fusion, J/kg.
const LATENT_HEAT: (f64, f64) = (1.0, 1e7);
/// `[sun] irradiance`, W/m^2 (the solar constant is 1361).
const IRRADIANCE: f64 = 1e5;
/// Mesh `scale`, dimensionless.
const MESH_SCALE: (f64, f64) = (1e-9, 1e9);

/// A number as messages write it: plain for ordinary magnitudes, `1e-6` style otherwise.
fn num(x: f64) -> String {
    let a = x.abs();
    if a != 0.0 && a.is_finite() && !(1e-3..1e5).contains(&a) {
        format!("{x:e}")
    } else {
        format!("{x}")
    }
}

struct Checker<'a> {
    origin: &'a str,
}

impl Checker<'_> {
    fn err(&self, key: impl Into<String>, message: impl Into<String>) -> SceneError {
        SceneError::Invalid {
            origin: self.origin.to_string(),
            key: key.into(),
            message: message.into(),
        }
    }

    fn positive(&self, key: &str, v: f64, unit: &str) -> Result<(), SceneError> {
        if v.is_finite() && v > 0.0 {
            Ok(())
        } else {
            Err(self.err(
                key,
                format!("{v} is not valid; expected a finite value > 0 {unit}"),
            ))
        }
    }

    fn finite3(&self, key: &str, v: [f64; 3]) -> Result<(), SceneError> {
        if v.iter().all(|x| x.is_finite()) {
            Ok(())
        } else {
            Err(self.err(
                key,
                format!("{v:?} is not valid; expected three finite numbers"),
            ))
        }
    }

    fn range(&self, key: &str, v: f64, lo: f64, hi: f64, unit: &str) -> Result<(), SceneError> {
        if v.is_finite() && (lo..=hi).contains(&v) {
            Ok(())
        } else {
            let unit = if unit.is_empty() {
                String::new()
            } else {
                format!(" {unit}")
            };
            Err(self.err(
                key,
                format!(
                    "{} is out of range; expected {} to {}{unit}",
                    num(v),
                    num(lo),
                    num(hi)
                ),
            ))
        }
    }

    /// `0 < v <= hi`.
    fn positive_max(&self, key: &str, v: f64, hi: f64, unit: &str) -> Result<(), SceneError> {
        if v.is_finite() && v > 0.0 && v <= hi {
            Ok(())
        } else {
            Err(self.err(
                key,
                format!(
                    "{} is not valid; expected a finite value > 0 and at most {} {unit}",
                    num(v),
                    num(hi)
                ),
            ))
        }
    }

    /// `0 <= v <= hi`.
    fn non_negative_max(&self, key: &str, v: f64, hi: f64, unit: &str) -> Result<(), SceneError> {
        if v.is_finite() && (0.0..=hi).contains(&v) {
            Ok(())
        } else {
            Err(self.err(
                key,
                format!(
                    "{} is not valid; expected a finite value >= 0 and at most {} {unit}",
                    num(v),
                    num(hi)
                ),
            ))
        }
    }

    /// A temperature within [`TEMPERATURE`].
    fn temperature(&self, key: &str, v: f64) -> Result<(), SceneError> {
        self.range(key, v, TEMPERATURE.0, TEMPERATURE.1, "K")
    }

    /// Three finite coordinates within +-[`COORDINATE`] m.
    fn point(&self, key: &str, v: [f64; 3]) -> Result<(), SceneError> {
        self.finite3(key, v)?;
        match v.iter().position(|x| x.abs() > COORDINATE) {
            None => Ok(()),
            Some(k) => Err(self.err(
                key,
                format!(
                    "{v:?} is out of range: {axis} = {} m; every coordinate must be within \
                     -{c} to {c} m",
                    num(v[k]),
                    axis = ["x", "y", "z"][k],
                    c = num(COORDINATE)
                ),
            )),
        }
    }

    /// Three finite components whose vector length is at most `max`.
    fn magnitude(&self, key: &str, v: [f64; 3], max: f64, unit: &str) -> Result<(), SceneError> {
        self.finite3(key, v)?;
        // Scaled by the largest component, so that 1e300 does not overflow to inf.
        let big = v.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        let len = if big > 0.0 {
            big * v.iter().map(|x| (x / big).powi(2)).sum::<f64>().sqrt()
        } else {
            0.0
        };
        if len <= max {
            Ok(())
        } else {
            Err(self.err(
                key,
                format!(
                    "{v:?} has magnitude {} {unit}; at most {} {unit} is allowed",
                    num(len),
                    num(max)
                ),
            ))
        }
    }

    fn min_below_max(&self, key: &str, min: [f64; 3], max: [f64; 3]) -> Result<(), SceneError> {
        self.point(&format!("{key}.min"), min)?;
        self.point(&format!("{key}.max"), max)?;
        match (0..3).find(|&k| min[k] >= max[k]) {
            None => Ok(()),
            Some(k) => Err(self.err(
                format!("{key}.min"),
                format!(
                    "min = {min:?} must be below max = {max:?} in every component, but \
                     {axis}: {} is not below {}",
                    min[k],
                    max[k],
                    axis = ["x", "y", "z"][k]
                ),
            )),
        }
    }
}

/// `[fluid]`: every key within its documented range.
fn validate_fluid(c: &Checker<'_>, f: &super::FluidSpec) -> Result<(), SceneError> {
    c.range(
        "fluid.max_density_error",
        f.max_density_error,
        1e-6,
        0.1,
        "",
    )?;
    c.range(
        "fluid.max_divergence_error",
        f.max_divergence_error,
        1e-6,
        0.1,
        "",
    )?;
    c.range(
        "fluid.max_iterations",
        f64::from(f.max_iterations),
        1.0,
        10000.0,
        "iterations",
    )?;
    c.range("fluid.viscosity", f.viscosity, 0.0, 1.0, "m^2/s")?;
    c.range(
        "fluid.boundary_viscosity",
        f.boundary_viscosity,
        0.0,
        1.0,
        "m^2/s",
    )?;
    c.range("fluid.wall_friction", f.wall_friction, 0.0, 0.1, "")?;
    c.range(
        "fluid.contact_line_pinning",
        f.contact_line_pinning,
        0.0,
        1.0,
        "N/m",
    )?;
    c.range("fluid.xsph", f.xsph, 0.0, 1.0, "")?;
    c.range(
        "fluid.surface_tension",
        f.surface_tension,
        0.0,
        10.0,
        "N m^3/kg^2",
    )?;
    c.range("fluid.adhesion", f.adhesion, 0.0, 100.0, "N m^3/kg^2")?;
    c.range(
        "fluid.wall_adhesion",
        f.wall_adhesion,
        0.0,
        100.0,
        "N m^3/kg^2",
    )?;
    c.range(
        "fluid.interfacial_tension_water",
        f.interfacial_tension_water,
        0.0,
        1.0,
        "N m",
    )?;
    c.range(
        "fluid.interfacial_tension_ice",
        f.interfacial_tension_ice,
        0.0,
        1.0,
        "N m",
    )?;
    c.range("fluid.cfl_factor", f.cfl_factor, 0.01, 1.0, "")?;
    Ok(())
}

pub(super) fn validate(
    file: SceneFile,
    origin: &str,
    base_dir: &Path,
) -> Result<Scene, SceneError> {
    let c = Checker { origin };
    let s = &file.simulation;
    c.range(
        "simulation.particle_spacing",
        s.particle_spacing,
        SPACING.0,
        SPACING.1,
        "m",
    )?;
    c.positive_max("simulation.duration", s.duration, DURATION, "s")?;
    c.range(
        "simulation.frame_rate",
        s.frame_rate,
        FRAME_RATE.0,
        FRAME_RATE.1,
        "frames per second",
    )?;
    c.magnitude("simulation.gravity", s.gravity, GRAVITY, "m/s^2")?;
    c.range(
        "simulation.thermal_time_scale",
        s.thermal_time_scale,
        THERMAL_TIME_SCALE.0,
        THERMAL_TIME_SCALE.1,
        "(dimensionless)",
    )?;
    c.range(
        "simulation.heat_support",
        s.heat_support,
        1.5,
        6.0,
        "particle spacings",
    )?;
    c.range(
        "simulation.max_time_step",
        s.max_time_step,
        TIME_STEP.0,
        TIME_STEP.1,
        "s",
    )?;
    c.range(
        "simulation.min_time_step",
        s.min_time_step,
        TIME_STEP.0,
        TIME_STEP.1,
        "s",
    )?;
    if s.min_time_step > s.max_time_step {
        return Err(c.err(
            "simulation.min_time_step",
            format!(
                "{} s exceeds max_time_step = {} s; it must not",
                s.min_time_step, s.max_time_step
            ),
        ));
    }
    if s.checkpoint_every < 1 {
        return Err(c.err(
            "simulation.checkpoint_every",
            "must be at least 1 (frames between checkpoints)",
        ));
    }
    for (key, v) in [
        ("simulation.domain_min", s.domain_min),
        ("simulation.domain_max", s.domain_max),
    ] {
        if let Some(v) = v {
            c.point(key, v)?;
        }
    }
    if let (Some(min), Some(max)) = (s.domain_min, s.domain_max)
        && let Some(k) = (0..3).find(|&k| min[k] >= max[k])
    {
        return Err(c.err(
            "simulation.domain_min",
            format!(
                "domain_min = {min:?} must be below domain_max = {max:?} in every component, \
                 but {axis}: {} is not below {}",
                min[k],
                max[k],
                axis = ["x", "y", "z"][k]
            ),
        ));
    }
    validate_fluid(&c, &file.fluid)?;
    let frames = s.duration * s.frame_rate;
    if frames > MAX_FRAMES {
        return Err(c.err(
            "simulation.frame_rate",
            format!(
                "duration = {} s at frame_rate = {} would write {frames:.3e} frames; at most \
                 {MAX_FRAMES:.0} are allowed: lower frame_rate or duration",
                s.duration, s.frame_rate
            ),
        ));
    }
    c.temperature("air.temperature", file.air.temperature)?;
    if let Some(h) = file.air.heat_transfer_coefficient {
        c.non_negative_max(
            "air.heat_transfer_coefficient",
            h,
            HEAT_TRANSFER,
            "W/(m^2 K)",
        )?;
    }
    if let Some(g) = &file.ground {
        if !g.height.is_finite() || g.height.abs() > COORDINATE {
            return Err(c.err(
                "ground.height",
                format!(
                    "{} is not valid; expected a finite height within -{m} to {m} m",
                    num(g.height),
                    m = num(COORDINATE)
                ),
            ));
        }
        c.temperature("ground.temperature", g.temperature)?;
        if let Some(h) = g.heat_transfer_coefficient {
            c.non_negative_max(
                "ground.heat_transfer_coefficient",
                h,
                HEAT_TRANSFER,
                "W/(m^2 K)",
            )?;
        }
    }
    if let Some(ct) = &file.container {
        c.min_below_max("container", ct.min, ct.max)?;
        if let Some(t) = ct.temperature {
            c.temperature("container.temperature", t)?;
        }
        if let Some(h) = ct.heat_transfer_coefficient {
            c.non_negative_max(
                "container.heat_transfer_coefficient",
                h,
                HEAT_TRANSFER,
                "W/(m^2 K)",
            )?;
            if ct.temperature.is_none() {
                return Err(c.err(
                    "container.heat_transfer_coefficient",
                    format!(
                        "{} W/(m^2 K) is given without container.temperature; give the \
                         walls' temperature too (K), or leave both out for adiabatic walls",
                        num(h)
                    ),
                ));
            }
        }
    }
    if let Some(sun) = &file.sun {
        c.range(
            "sun.elevation",
            sun.elevation,
            0.0,
            90.0,
            "degrees above the horizon",
        )?;
        c.range(
            "sun.azimuth",
            sun.azimuth,
            -360.0,
            360.0,
            "degrees from +x towards +z",
        )?;
        c.non_negative_max("sun.irradiance", sun.irradiance, IRRADIANCE, "W/m^2")?;
        c.range(
            "sun.diffuse_fraction",
            sun.diffuse_fraction,
            0.0,
            1.0,
            "(fraction of the irradiance)",
        )?;
    }
    if let Some(t) = file.sky.as_ref().and_then(|s| s.temperature) {
        c.temperature("sky.temperature", t)?;
    }
    if let Some(r) = &file.render {
        if let Some(p) = r.position {
            c.point("render.position", p)?;
        }
        if let Some(t) = r.target {
            c.point("render.target", t)?;
        }
        if let Some(f) = r.field_of_view {
            c.range("render.field_of_view", f, 1.0, 170.0, "degrees")?;
        }
        if let (Some(p), Some(t)) = (r.position, r.target)
            && p == t
        {
            return Err(c.err("render.target", "must differ from render.position"));
        }
    }

    let materials = resolve_materials(&c, &file)?;

    if file.objects.is_empty() {
        return Err(c.err(
            "object",
            "the scene has no [[object]]; add at least one (shape = box | sphere | cylinder | mesh)",
        ));
    }
    for (i, o) in file.objects.iter().enumerate() {
        validate_object(&c, o, i, &file, &materials, base_dir)?;
    }

    Ok(Scene {
        file,
        origin: origin.to_string(),
        base_dir: base_dir.to_path_buf(),
        materials,
    })
}

fn validate_object(
    c: &Checker,
    o: &ObjectSpec,
    index: usize,
    file: &SceneFile,
    materials: &MaterialTable,
    base_dir: &Path,
) -> Result<(), SceneError> {
    let who = object_display_name(o, index);
    let key = |k: &str| format!("{who}.{k}");
    // Which geometric keys each shape takes.
    let present: [(&str, bool); 10] = [
        ("min", o.min.is_some()),
        ("max", o.max.is_some()),
        ("center", o.center.is_some()),
        ("radius", o.radius.is_some()),
        ("inner_radius", o.inner_radius.is_some()),
        ("base", o.base.is_some()),
        ("top", o.top.is_some()),
        ("path", o.path.is_some()),
        ("scale", o.scale.is_some()),
        ("translation", o.translation.is_some()),
    ];
    let (required, optional): (&[&str], &[&str]) = match o.shape {
        ShapeKind::Box => (&["min", "max"], &[]),
        ShapeKind::Sphere => (&["center", "radius"], &[]),
        ShapeKind::Cylinder => (&["base", "top", "radius"], &["inner_radius"]),
        ShapeKind::Mesh => (&["path"], &["scale", "translation"]),
    };
    let shape_name = format!("{:?}", o.shape).to_lowercase();
    for (name, is_set) in present {
        let allowed = required.contains(&name) || optional.contains(&name);
        if is_set && !allowed {
            return Err(c.err(
                key(name),
                format!(
                    "not a key of shape = \"{shape_name}\"; it takes {}",
                    required
                        .iter()
                        .chain(optional)
                        .map(|k| format!("`{k}`"))
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            ));
        }
        if !is_set && required.contains(&name) {
            return Err(c.err(
                key(name),
                format!("missing; shape = \"{shape_name}\" needs it"),
            ));
        }
    }
    match o.shape {
        ShapeKind::Box => {
            if let (Some(min), Some(max)) = (o.min, o.max) {
                c.min_below_max(&who, min, max)?;
            }
        }
        ShapeKind::Sphere => {
            if let Some(ctr) = o.center {
                c.point(&key("center"), ctr)?;
            }
        }
        ShapeKind::Cylinder => {
            if let (Some(b), Some(t)) = (o.base, o.top) {
                c.point(&key("base"), b)?;
                c.point(&key("top"), t)?;
                if b == t {
                    return Err(c.err(
                        key("top"),
                        "must differ from `base` (the axis has no length)",
                    ));
                }
            }
            if let (Some(ri), Some(r)) = (o.inner_radius, o.radius)
                && !(ri.is_finite() && ri >= 0.0 && ri < r)
            {
                return Err(c.err(
                    key("inner_radius"),
                    format!(
                        "is {ri} m; it must be at least 0 and below `radius` = {r} m (0 makes \
                         the cylinder solid)"
                    ),
                ));
            }
        }
        ShapeKind::Mesh => {
            if let Some(s) = o.scale {
                if !(s.is_finite() && s > 0.0) {
                    c.positive(&key("scale"), s, "(dimensionless)")?;
                }
                c.range(
                    &key("scale"),
                    s,
                    MESH_SCALE.0,
                    MESH_SCALE.1,
                    "(dimensionless)",
                )?;
            }
            if let Some(t) = o.translation {
                c.point(&key("translation"), t)?;
            }
            if let Some(p) = &o.path {
                let full = base_dir.join(p);
                let problem = if full.is_dir() {
                    Some("is a folder, not a mesh file")
                } else if !full.is_file() {
                    Some("file not found")
                } else {
                    None
                };
                if let Some(problem) = problem {
                    let hint = if p.is_relative() {
                        " (a relative path starts at the scene file's folder)"
                    } else {
                        ""
                    };
                    return Err(SceneError::Mesh {
                        origin: c.origin.to_string(),
                        key: key("path"),
                        path: full,
                        message: format!("{problem}{hint}"),
                    });
                }
            }
        }
    }
    if let Some(r) = o.radius {
        c.positive_max(&key("radius"), r, RADIUS, "m")?;
    }
    c.temperature(&key("temperature"), o.temperature)?;
    let tm = materials.melting_point;
    match o.material {
        Phase::Ice | Phase::Snow if o.temperature > tm => {
            return Err(c.err(
                key("temperature"),
                format!(
                    "{} K is above the melting point {tm} K; {} must start at or below it",
                    o.temperature,
                    o.material.name()
                ),
            ));
        }
        Phase::Water if file.simulation.freezing && o.temperature < tm => {
            return Err(c.err(
                key("temperature"),
                format!(
                    "{} K is below the melting point {tm} K and freezing is on; water must start at or above it",
                    o.temperature
                ),
            ));
        }
        _ => {}
    }
    match (o.material, o.snow_content) {
        (Phase::Snow, Some(eta)) => c.range(&key("snow_content"), eta, 0.0, 1.0, "")?,
        (m, Some(_)) if m != Phase::Snow => {
            return Err(c.err(
                key("snow_content"),
                format!("only snow objects take it; this one is {}", m.name()),
            ));
        }
        _ => {}
    }
    if o.fixed && o.material == Phase::Water {
        return Err(c.err(
            key("fixed"),
            "water cannot be fixed; only solids (ice, snow, rigid)",
        ));
    }
    if o.fixed_temperature && o.material != Phase::Rigid {
        return Err(c.err(
            key("fixed_temperature"),
            format!(
                "only rigid objects can be held at a temperature; this one is {}",
                o.material.name()
            ),
        ));
    }
    if let Some(v) = o.velocity {
        c.magnitude(&key("velocity"), v, SPEED, "m/s")?;
    }
    for (name, value, hi) in [
        ("friction", o.friction, 10.0),
        ("restitution", o.restitution, 1.0),
    ] {
        if let Some(v) = value {
            if o.material == Phase::Water {
                return Err(c.err(
                    key(name),
                    "water has no friction or restitution; only solids (ice, snow, rigid)",
                ));
            }
            c.range(&key(name), v, 0.0, hi, "")?;
        }
    }
    if let Some(name) = &o.body {
        if o.material == Phase::Water {
            return Err(c.err(
                key("body"),
                "water is not part of a rigid body; only solids (ice, snow, rigid)",
            ));
        }
        if name.is_empty() {
            return Err(c.err(key("body"), "must be a non-empty name"));
        }
        if let Some((j, other)) = file
            .objects
            .iter()
            .enumerate()
            .take(index)
            .find(|(_, p)| p.body.as_ref() == Some(name) && p.fixed != o.fixed)
        {
            return Err(c.err(
                key("fixed"),
                format!(
                    "{} is of body \"{name}\" too but has fixed = {}; the objects of one body \
                     are all fixed or none",
                    object_display_name(other, j),
                    other.fixed
                ),
            ));
        }
    }
    Ok(())
}

fn resolve_materials(c: &Checker, file: &SceneFile) -> Result<MaterialTable, SceneError> {
    let mut t = MaterialTable::preset(file.simulation.preset);
    let m = &file.materials;
    let entries: [(&str, &Option<MaterialOverride>); 4] = [
        ("ice", &m.ice),
        ("snow", &m.snow),
        ("water", &m.water),
        ("rigid", &m.rigid),
    ];
    for (name, over) in entries {
        let Some(over) = over else { continue };
        let key = |k: &str| format!("materials.{name}.{k}");
        if let Some(v) = over.density {
            c.range(&key("density"), v, DENSITY.0, DENSITY.1, "kg/m^3")?;
        }
        if let Some(v) = over.specific_heat {
            c.range(
                &key("specific_heat"),
                v,
                SPECIFIC_HEAT.0,
                SPECIFIC_HEAT.1,
                "J/(kg K)",
            )?;
        }
        if let Some(v) = over.conductivity {
            c.non_negative_max(&key("conductivity"), v, CONDUCTIVITY, "W/(m K)")?;
        }
        if let Some(v) = over.heat_transfer_coefficient {
            c.non_negative_max(
                &key("heat_transfer_coefficient"),
                v,
                HEAT_TRANSFER,
                "W/(m^2 K)",
            )?;
        }
        if let Some(v) = over.thermal_diffusivity {
            c.range(
                &key("thermal_diffusivity"),
                v,
                DIFFUSIVITY.0,
                DIFFUSIVITY.1,
                "m^2/s",
            )?;
        }
        for (k, v) in [("albedo", over.albedo), ("emissivity", over.emissivity)] {
            if let Some(v) = v {
                c.range(&key(k), v, 0.0, 1.0, "(dimensionless fraction)")?;
            }
        }
        for (k, v) in [
            ("latent_heat", over.latent_heat),
            ("melting_point", over.melting_point),
        ] {
            if let Some(v) = v {
                if name != "ice" {
                    return Err(c.err(
                        key(k),
                        "set it under [materials.ice]; it applies to ice, snow and water alike",
                    ));
                }
                if k == "latent_heat" {
                    c.range(&key(k), v, LATENT_HEAT.0, LATENT_HEAT.1, "J/kg")?;
                } else {
                    c.temperature(&key(k), v)?;
                }
            }
        }
        let target: &mut MaterialProperties = match name {
            "ice" => &mut t.ice,
            "snow" => &mut t.snow,
            "water" => &mut t.water,
            _ => &mut t.rigid,
        };
        if let Some(v) = over.density {
            target.density = v;
            if name == "snow" && over.conductivity.is_none() {
                target.conductivity = sturm_snow_conductivity(v);
            }
        }
        if let Some(v) = over.specific_heat {
            target.specific_heat = v;
        }
        if let Some(v) = over.conductivity {
            target.conductivity = v;
        }
        if let Some(v) = over.heat_transfer_coefficient {
            target.heat_transfer_coefficient = v;
        }
        if over.thermal_diffusivity.is_some() {
            target.thermal_diffusivity = over.thermal_diffusivity;
        }
        if let Some(v) = over.albedo {
            target.albedo = v;
        }
        if let Some(v) = over.emissivity {
            target.emissivity = v;
        }
        if name == "ice" {
            if let Some(v) = over.latent_heat {
                t.latent_heat = v;
            }
            if let Some(v) = over.melting_point {
                t.melting_point = v;
            }
        }
    }
    if let Some(h) = file.air.heat_transfer_coefficient {
        for p in [&mut t.ice, &mut t.snow, &mut t.water, &mut t.rigid] {
            p.heat_transfer_coefficient = h;
        }
    }
    Ok(t)
}

/// The scene file's check of a temperature (K), for values set from outside a scene file
/// ([`crate::coupling`]): the same range and message.
pub(crate) fn check_temperature(origin: &str, key: &str, v: f64) -> Result<(), SceneError> {
    Checker { origin }.temperature(key, v)
}

/// The scene file's check of an object's `velocity` (m/s), for values set from outside a
/// scene file ([`crate::coupling`]).
pub(crate) fn check_velocity(origin: &str, key: &str, v: [f64; 3]) -> Result<(), SceneError> {
    Checker { origin }.magnitude(key, v, SPEED, "m/s")
}
